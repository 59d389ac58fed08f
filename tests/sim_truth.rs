//! The simulator's truth checks: every observation it writes is the stated projection of the
//! stated truth. Each check reads the files back through independent code (its own PLY reader,
//! projection, undistortion and ray casting), not through the simulator's renderer.
#![allow(clippy::unwrap_used)] // tests and benchmarks may panic on a failed step

use nalgebra::{Matrix3, Matrix4, Point3, Vector2, Vector3};
use roadtwin::formats::coco::{self, Segmentation};
use roadtwin::formats::{gcp_list, gt_tracks, points_csv};
use roadtwin::geometry::mesh::Triangle;
use roadtwin::scene::{validate::validate, SceneBundle};
use roadtwin::sim::{self, Preset, SimConfig};
use serde_json::Value;
use std::path::Path;

fn small(preset: Preset, seed: u64) -> SimConfig {
    SimConfig {
        seed,
        preset,
        duration_s: 1.5,
        cloud_points: 20_000,
        ..SimConfig::default()
    }
    .scaled(0.25)
}

fn write(cfg: &SimConfig, dir: &Path) -> sim::SimScene {
    let (scene, views) = sim::simulate(cfg).expect("simulate");
    sim::bundle::write_bundle(&scene, &views, dir, &|_, _, _| {}).expect("write bundle");
    scene
}

fn truth(dir: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("truth.json")).expect("truth.json"))
        .expect("json")
}

fn f64s(v: &Value) -> Vec<f64> {
    v.as_array()
        .expect("array")
        .iter()
        .map(|x| x.as_f64().expect("number"))
        .collect()
}

/// The truth camera, parsed independently of the library's camera type.
struct TruthCamera {
    k: Matrix3<f64>,
    dist: [f64; 5],
    world_from_camera: Matrix4<f64>,
    width: u32,
    height: u32,
}

impl TruthCamera {
    fn from(v: &Value) -> Self {
        let d = f64s(&v["distortion"]);
        let m = f64s(&v["world_from_camera"]);
        TruthCamera {
            k: Matrix3::new(
                v["fx"].as_f64().unwrap(),
                0.0,
                v["cx"].as_f64().unwrap(),
                0.0,
                v["fy"].as_f64().unwrap(),
                v["cy"].as_f64().unwrap(),
                0.0,
                0.0,
                1.0,
            ),
            dist: [d[0], d[1], d[2], d[3], d[4]],
            world_from_camera: Matrix4::from_row_slice(&m),
            width: v["width"].as_u64().unwrap() as u32,
            height: v["height"].as_u64().unwrap() as u32,
        }
    }
    fn distort(&self, x: f64, y: f64) -> (f64, f64) {
        let [k1, k2, p1, p2, k3] = self.dist;
        let r2 = x * x + y * y;
        let radial = 1.0 + k1 * r2 + k2 * r2 * r2 + k3 * r2 * r2 * r2;
        (
            x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x),
            y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y,
        )
    }
    fn project(&self, p: &Point3<f64>) -> Vector2<f64> {
        let cw = self.world_from_camera.try_inverse().unwrap();
        let q = cw * p.to_homogeneous();
        let (xd, yd) = self.distort(q.x / q.z, q.y / q.z);
        Vector2::new(
            self.k[(0, 0)] * xd + self.k[(0, 2)],
            self.k[(1, 1)] * yd + self.k[(1, 2)],
        )
    }
    /// World ray of a pixel centre; undistortion by OpenCV's fixed-point iteration.
    fn ray(&self, u: f64, v: f64) -> (Point3<f64>, Vector3<f64>) {
        let (xd, yd) = (
            (u - self.k[(0, 2)]) / self.k[(0, 0)],
            (v - self.k[(1, 2)]) / self.k[(1, 1)],
        );
        let (mut x, mut y) = (xd, yd);
        for _ in 0..200 {
            let (dx, dy) = self.distort(x, y);
            x += xd - dx;
            y += yd - dy;
        }
        let r = self.world_from_camera.fixed_view::<3, 3>(0, 0);
        let c = self.world_from_camera.fixed_view::<3, 1>(0, 3);
        (
            Point3::from(c.into_owned()),
            (r * Vector3::new(x, y, 1.0)).normalize(),
        )
    }
}

fn ray_hits(o: &Point3<f64>, d: &Vector3<f64>, t: &Triangle, offset: &Vector3<f64>) -> bool {
    // Moller-Trumbore, edges inclusive.
    let [a, b, c] = t.vertices.map(|v| v + offset);
    let (e1, e2) = (b - a, c - a);
    let p = d.cross(&e2);
    let det = e1.dot(&p);
    if det.abs() < 1e-15 {
        return false;
    }
    let s = o - a;
    let u = s.dot(&p) / det;
    let q = s.cross(&e1);
    let v = d.dot(&q) / det;
    let t = e2.dot(&q) / det;
    u >= 0.0 && v >= 0.0 && u + v <= 1.0 && t > 0.0
}

/// Reads the simulator's PLY (binary little endian, double xyz, uchar rgb, uchar class).
fn read_cloud(path: &Path) -> (Vec<[f64; 3]>, Vec<u8>) {
    let bytes = std::fs::read(path).expect("cloud");
    let end = bytes
        .windows(11)
        .position(|w| w == b"end_header\n")
        .expect("header")
        + 11;
    let header = std::str::from_utf8(&bytes[..end]).unwrap();
    assert!(header.contains("property double x\nproperty double y\nproperty double z\nproperty uchar red\nproperty uchar green\nproperty uchar blue\nproperty uchar class\n"));
    let n: usize = header
        .lines()
        .find_map(|l| l.strip_prefix("element vertex "))
        .unwrap()
        .parse()
        .unwrap();
    assert_eq!(bytes.len() - end, n * 28, "body is exactly n records");
    let mut pts = Vec::with_capacity(n);
    let mut labels = Vec::with_capacity(n);
    for r in bytes[end..].chunks_exact(28) {
        let f = |i: usize| f64::from_le_bytes(r[i * 8..i * 8 + 8].try_into().unwrap());
        pts.push([f(0), f(1), f(2)]);
        labels.push(r[27]);
    }
    (pts, labels)
}

fn world_from_cloud(t: &Value) -> Matrix4<f64> {
    Matrix4::from_row_slice(&f64s(&t["world_from_cloud"]))
}

fn apply(m: &Matrix4<f64>, p: [f64; 3]) -> Point3<f64> {
    Point3::from_homogeneous(m * Point3::new(p[0], p[1], p[2]).to_homogeneous()).unwrap()
}

/// Both presets, three seeds (one of each with lens distortion): every output is the stated
/// projection of the truth.
#[test]
fn noise_free_observations_are_exact_projections_of_the_truth() {
    for (preset, seed) in [
        (Preset::Intersection, 1),
        (Preset::Intersection, 2),
        (Preset::Intersection, 3),
        (Preset::Highway, 1),
        (Preset::Highway, 2),
        (Preset::Highway, 3),
    ] {
        let dir = tempfile::tempdir().unwrap();
        let mut cfg = small(preset, seed).noise_free();
        cfg.distortion_k1 = if seed == 2 { -0.1 } else { 0.0 };
        let scene = write(&cfg, dir.path());
        check_masks(dir.path(), &scene);
        check_ground_truth(dir.path());
        let t = truth(dir.path());
        let off = f64s(&t["world_offset"]);
        let m = world_from_cloud(&t);
        // The 3x3 block is a scaled rotation with the stated scale.
        let sr = m.fixed_view::<3, 3>(0, 0).into_owned();
        let s = sr.determinant().cbrt();
        let r = sr / s;
        assert!((r.transpose() * r - Matrix3::identity()).norm() < 1e-12);
        assert!((s - 1.0 / t["cloud_from_world"]["scale"].as_f64().unwrap()).abs() < 1e-12 * s);
        // Cloud points land exactly on the site's surfaces: ground at the road or sidewalk level.
        let (pts, labels) = read_cloud(&dir.path().join("static/cloud.ply"));
        let mut ground = 0;
        for (p, l) in pts.iter().zip(&labels) {
            let w = apply(&m, *p);
            let dz = w.z - off[2];
            if *l <= 4 || *l == 8 {
                ground += 1;
                assert!(
                    dz.abs() < 1e-6 || (dz - 0.15).abs() < 1e-6,
                    "{preset:?}/{seed}: ground point at height {dz}"
                );
            } else {
                assert!((-1e-6..8.2).contains(&dz), "furniture point at height {dz}");
            }
        }
        assert!(ground > pts.len() / 2);
        // GCP picks map exactly onto the world GCPs.
        let world: Vec<_> = t["gcps"]
            .as_array()
            .unwrap()
            .iter()
            .map(|g| {
                (
                    g["name"].as_str().unwrap().to_string(),
                    [
                        g["x"].as_f64().unwrap(),
                        g["y"].as_f64().unwrap(),
                        g["z"].as_f64().unwrap(),
                    ],
                )
            })
            .collect();
        assert!(world.len() >= 11);
        let picks = points_csv::read(&dir.path().join("static/cloud_gcp.csv")).unwrap();
        assert_eq!(picks.len(), world.len());
        for p in &picks {
            let (_, w) = world.iter().find(|(n, _)| *n == p.name).unwrap();
            let q = apply(&m, p.xyz);
            assert!(
                (q - Point3::from(*w)).norm() < 1e-6,
                "{}: {q} vs {w:?}",
                p.name
            );
        }
        // GCP pixels are exact projections.
        let gl = gcp_list::read(&dir.path().join("gcp_list.txt")).unwrap();
        assert_eq!(gl.crs, "EPSG:32617");
        for cam in t["cameras"].as_array().unwrap() {
            let tc = TruthCamera::from(cam);
            let image = cam["image"].as_str().unwrap();
            let obs: Vec<_> = gl.in_image(image).collect();
            assert!(obs.len() >= 4, "{image}: {} observations", obs.len());
            for o in obs {
                let px = tc.project(&Point3::from(o.point_in_world));
                let d = (px - Vector2::from(o.px_in_image)).norm();
                assert!(d < 1e-6, "{image} {:?}: {d} px", o.gcp_name);
            }
        }
    }
}

#[test]
fn noisy_observations_carry_the_stated_noise() {
    let (mut px_sq, mut px_n, mut pick_sq, mut pick_n) = (0.0, 0, 0.0, 0);
    for seed in 1..=3 {
        let dir = tempfile::tempdir().unwrap();
        let cfg = SimConfig {
            gcp_px_sigma: 1.0,
            gcp_pick_sigma_m: 0.02,
            ..small(Preset::Intersection, seed)
        };
        write(&cfg, dir.path());
        let t = truth(dir.path());
        let m = world_from_cloud(&t);
        let gl = gcp_list::read(&dir.path().join("gcp_list.txt")).unwrap();
        for cam in t["cameras"].as_array().unwrap() {
            let tc = TruthCamera::from(cam);
            for o in gl.in_image(cam["image"].as_str().unwrap()) {
                let d = tc.project(&Point3::from(o.point_in_world)) - Vector2::from(o.px_in_image);
                px_sq += d.norm_squared();
                px_n += 2;
            }
        }
        for p in points_csv::read(&dir.path().join("static/cloud_gcp.csv")).unwrap() {
            let g = t["gcps"]
                .as_array()
                .unwrap()
                .iter()
                .find(|g| g["name"] == p.name.as_str())
                .unwrap();
            let w = Point3::new(
                g["x"].as_f64().unwrap(),
                g["y"].as_f64().unwrap(),
                g["z"].as_f64().unwrap(),
            );
            pick_sq += (apply(&m, p.xyz) - w).norm_squared();
            pick_n += 3;
        }
    }
    let px_rms = (px_sq / px_n as f64).sqrt();
    let pick_rms = (pick_sq / pick_n as f64).sqrt();
    assert!(
        (0.7..1.3).contains(&px_rms),
        "pixel noise RMS {px_rms} for sigma 1.0 over {px_n} values"
    );
    assert!(
        (0.014..0.026).contains(&pick_rms),
        "pick noise RMS {pick_rms} for sigma 0.02 over {pick_n} values"
    );
}

/// Rendered masks against ray casting of the true shapes through the true cameras.
fn check_masks(dir: &Path, scene: &sim::SimScene) {
    let (preset, seed, k1) = (
        scene.config.preset,
        scene.config.seed,
        scene.config.distortion_k1,
    );
    {
        let t = truth(dir);
        let off = Vector3::from_column_slice(&f64s(&t["world_offset"]));
        let (mut checked, mut worst) = (0, 1.0f64);
        for (ci, cam) in t["cameras"].as_array().unwrap().iter().enumerate() {
            let tc = TruthCamera::from(cam);
            let (fps, start) = (
                cam["fps"].as_f64().unwrap(),
                cam["start_s"].as_f64().unwrap(),
            );
            let anns = coco::read(&dir.join(format!("masks/cam{}.json", ci + 1))).unwrap();
            for a in anns.iter().filter(|a| a.frame.0 % 15 == 7) {
                let Segmentation::Rle(rle) = &a.segmentation else {
                    panic!("RLE expected")
                };
                assert_eq!((rle.width, rle.height), (tc.width, tc.height));
                let k = a.track_id.expect("track id").0 as usize - 1;
                let time = start + a.frame.0 as f64 / fps;
                let mesh = scene.mesh_at(k, time).expect("present at its frame");
                let mask = rle.to_row_major();
                let bb = rle.bbox().unwrap();
                let (x0, y0) = (bb.x0.saturating_sub(3), bb.y0.saturating_sub(3));
                let (x1, y1) = (
                    (bb.x1 + 3).min(tc.width - 1),
                    (bb.y1 + 3).min(tc.height - 1),
                );
                let (mut inter, mut union, mut in_mask) = (0u64, 0u64, 0u64);
                for y in y0..=y1 {
                    for x in x0..=x1 {
                        let (o, d) = tc.ray(x as f64, y as f64);
                        let hit = mesh.triangles.iter().any(|tri| ray_hits(&o, &d, tri, &off));
                        let m = mask[(y * tc.width + x) as usize];
                        inter += (hit && m) as u64;
                        union += (hit || m) as u64;
                        in_mask += m as u64;
                    }
                }
                assert_eq!(in_mask, rle.area(), "the mask lies inside its own bbox");
                // Visible pixels are always pixels of the shape.
                let precision = inter as f64 / in_mask.max(1) as f64;
                assert!(
                    precision >= 0.98 || in_mask < 20,
                    "{preset:?}/{seed} cam{} frame {} id {}: precision {precision}",
                    ci + 1,
                    a.frame,
                    k + 1
                );
                if a.visible_fraction == Some(1.0) && a.truncated == Some(false) && rle.area() >= 40
                {
                    let iou = inter as f64 / union as f64;
                    worst = worst.min(iou);
                    assert!(
                        iou >= 0.98,
                        "{preset:?}/{seed} cam{} frame {} id {}: IoU {iou}",
                        ci + 1,
                        a.frame,
                        k + 1
                    );
                    checked += 1;
                }
            }
        }
        assert!(
            checked >= 5,
            "{preset:?}/{seed}: only {checked} unoccluded instances checked"
        );
        eprintln!("{preset:?}/{seed} k1={k1}: {checked} instances, worst IoU {worst:.4}");
    }
}

/// Ground truth rows against truth.json, and the bundle against `validate`.
fn check_ground_truth(dir: &Path) {
    {
        let t = truth(dir);
        let off = f64s(&t["world_offset"]);
        let gt = gt_tracks::read(&dir.join("gt/uav_tracks.csv")).unwrap();
        assert!(!gt.is_empty());
        let users = t["road_users"].as_array().unwrap();
        for g in &gt {
            let k = (g.time_s * 25.0).round();
            assert!((g.time_s - k / 25.0).abs() < 1e-6, "UAV rate: {}", g.time_s);
            let c = &g.corners_xy;
            let area2: f64 = (0..4)
                .map(|i| c[i][0] * c[(i + 1) % 4][1] - c[(i + 1) % 4][0] * c[i][1])
                .sum();
            assert!(area2 > 0.0, "corners counter-clockwise");
            let u = users
                .iter()
                .find(|u| u["id"].as_u64() == Some(g.id.0 as u64))
                .unwrap();
            assert_eq!(u["class"].as_str(), Some(g.class.name()));
            let len = ((c[0][0] - c[1][0]).powi(2) + (c[0][1] - c[1][1]).powi(2)).sqrt();
            let wid = ((c[1][0] - c[2][0]).powi(2) + (c[1][1] - c[2][1]).powi(2)).sqrt();
            assert!((len - u["length_m"].as_f64().unwrap()).abs() < 1e-6);
            assert!((wid - u["width_m"].as_f64().unwrap()).abs() < 1e-6);
            assert!((g.height_m - u["height_m"].as_f64().unwrap()).abs() < 1e-9);
            let dz = g.z - off[2];
            assert!(dz.abs() < 1e-9 || (dz - 0.15).abs() < 1e-9);
        }
        let report = validate(&SceneBundle::open(dir).unwrap());
        assert_eq!(report.errors(), 0, "{}", report.to_text());
    }
}

#[test]
fn the_same_seed_writes_the_same_bytes() {
    let a = tempfile::tempdir().unwrap();
    let b = tempfile::tempdir().unwrap();
    let cfg = SimConfig {
        duration_s: 0.5,
        cloud_points: 5000,
        ..small(Preset::Highway, 9)
    };
    write(&cfg, a.path());
    write(&cfg, b.path());
    let mut files = Vec::new();
    let mut stack = vec![a.path().to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                files.push(p.strip_prefix(a.path()).unwrap().to_path_buf());
            }
        }
    }
    files.sort();
    assert!(files.len() >= 14, "{files:?}");
    for f in &files {
        let (x, y) = (
            std::fs::read(a.path().join(f)).unwrap(),
            std::fs::read(b.path().join(f)).unwrap(),
        );
        assert!(
            x == y,
            "{} differs between two runs with the same seed",
            f.display()
        );
    }
    // A different seed gives a different scene.
    let c = tempfile::tempdir().unwrap();
    write(&SimConfig { seed: 10, ..cfg }, c.path());
    assert_ne!(
        std::fs::read(a.path().join("gcp_list.txt")).unwrap(),
        std::fs::read(c.path().join("gcp_list.txt")).unwrap()
    );
}
