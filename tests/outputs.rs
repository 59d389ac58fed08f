//! The twin's outputs read back by the programs users open them with: tracks.csv by a CSV
//! reader, scene.glb by the Khronos glTF Validator and trimesh, scenario.xosc by an XSD
//! validator against ASAM's OpenSCENARIO 1.2 schema, scene.rrd by `rerun rrd verify` and the
//! Rerun SDK's dataframe API. First on known trajectories (every value checked), then on a
//! short simulated scene through `roadtwin run`'s pipeline.
#![allow(clippy::unwrap_used)] // tests and benchmarks may panic on a failed step

mod common;

use nalgebra::Vector2;
use roadtwin::domain::{PointCloud, RoadUserClass, TrackId};
use roadtwin::export::{self, SceneInfo};
use roadtwin::static_stage::crs::WorldFrame;
use roadtwin::tracking::kinematics::{TrackPoint, Trajectory};
use serde_json::json;
use std::path::{Path, PathBuf};
use std::process::Command;

/// A tool the checks need, or `None` (skip, with a note) outside CI; in CI a missing tool fails.
fn tool(env: &str, what: &str) -> Option<PathBuf> {
    match std::env::var_os(env) {
        Some(p) => Some(PathBuf::from(p)),
        None if std::env::var_os("CI").is_some() => {
            panic!("{env} is not set: CI must run the {what} check (tools/setup.sh --test)")
        }
        None => {
            eprintln!("skipping the {what} check: {env} is not set (. tools/env.sh after tools/setup.sh --test)");
            None
        }
    }
}

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Runs tools/check_outputs.py; panics with its mismatches.
fn check(kind: &str, args: &[&Path], expect: &serde_json::Value) -> Option<serde_json::Value> {
    let python = tool("ROADTWIN_PYTHON", kind)?;
    let dir = tempfile::tempdir().unwrap();
    let e = dir.path().join("expect.json");
    std::fs::write(&e, serde_json::to_vec(expect).unwrap()).unwrap();
    let out = Command::new(python)
        .arg(repo().join("tools/check_outputs.py"))
        .arg(kind)
        .args(args)
        .arg(&e)
        .env("RERUN_ANALYTICS", "0")
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{kind} check failed:\n{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let found: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    println!("{kind}: {found}");
    Some(found)
}

/// Runs `tools/<script> <path>` with node and parses its JSON output; `None` (with a note) where
/// node or `tools/node_modules/<package>` is missing outside CI (in CI that fails).
fn node_tool(script: &str, package: &str, path: &Path) -> Option<serde_json::Value> {
    let node_ok = Command::new("node")
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success());
    let package_ok = repo().join("tools/node_modules").join(package).is_dir();
    if !(node_ok && package_ok) {
        assert!(
            std::env::var_os("CI").is_none(),
            "node or tools/node_modules/{package} is missing: CI must run {script}"
        );
        eprintln!("skipping {script}: node or tools/node_modules/{package} is missing (run tools/setup.sh)");
        return None;
    }
    let out = Command::new("node")
        .arg(repo().join("tools").join(script))
        .arg(path)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    Some(serde_json::from_slice(&out.stdout).unwrap())
}

/// What three.js's GLTFLoader builds from a .glb (tools/three_load.mjs).
fn load_with_three(path: &Path) -> Option<serde_json::Value> {
    let r = node_tool("three_load.mjs", "three", path)?;
    println!("three.js GLTFLoader: {r}");
    Some(r)
}

/// The Khronos validator's report (errors, warnings, infos, hints).
fn validate_gltf(path: &Path) -> Option<serde_json::Value> {
    let r = node_tool("gltf_validate.js", "gltf-validator", path)?;
    assert_eq!(
        (r["errors"].as_u64(), r["warnings"].as_u64()),
        (Some(0), Some(0)),
        "glTF validator: {}",
        r["messages"]
    );
    println!(
        "glTF validator: 0 errors, 0 warnings, {} infos, {} hints",
        r["infos"], r["hints"]
    );
    Some(r)
}

fn xsd() -> Option<PathBuf> {
    common::fixtures().map(|f| f.join("openscenario/schema/OpenSCENARIOv1.2.xsd"))
}

/// A trajectory from a function of time (centre, heading) at 10 Hz over [t0, t1].
fn synthetic(
    id: u32,
    class: RoadUserClass,
    size_m: [f64; 3],
    (t0, t1): (f64, f64),
    at: impl Fn(f64) -> (Vector2<f64>, f64, f64),
) -> Trajectory {
    let n = ((t1 - t0) * 10.0).round() as u32;
    Trajectory {
        id: TrackId(id),
        class,
        size_m,
        cameras: vec![0],
        points: (0..=n)
            .map(|k| {
                let t = t0 + k as f64 / 10.0;
                let (c, h, v) = at(t);
                TrackPoint {
                    time_s: t,
                    camera: 0,
                    frame: (t * 10.0).round() as u32,
                    center_xy: c,
                    z: 0.0,
                    heading_rad: h,
                    speed_mps: v,
                    accel_mps2: 0.0,
                    yaw_rate_rad_s: 0.0,
                    interpolated: k == 3,
                    instance: Some(0),
                }
            })
            .collect(),
    }
}

fn scene_trajectories() -> Vec<Trajectory> {
    let wrap = |a: f64| {
        (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
    };
    vec![
        synthetic(1, RoadUserClass::Car, [4.5, 1.8, 1.5], (0.0, 3.0), |t| {
            (Vector2::new(10.0 + 10.0 * t, 20.0), 0.0, 10.0)
        }),
        synthetic(
            2,
            RoadUserClass::Pedestrian,
            [0.5, 0.6, 1.7],
            (1.0, 2.5),
            |t| {
                (
                    Vector2::new(5.0, 1.4 * (t - 1.0)),
                    std::f64::consts::FRAC_PI_2,
                    1.4,
                )
            },
        ),
        // A bus turning through the +-pi wrap of the heading.
        synthetic(3, RoadUserClass::Bus, [12.0, 2.5, 3.2], (0.0, 4.0), |t| {
            let a = std::f64::consts::FRAC_PI_4 * (1.0 + t / 2.0);
            (
                Vector2::new(15.0 * a.cos(), 15.0 * a.sin()),
                wrap(a + std::f64::consts::FRAC_PI_2),
                15.0 * std::f64::consts::FRAC_PI_4 / 2.0,
            )
        }),
    ]
}

#[test]
fn exporters_on_known_trajectories() {
    let frame = WorldFrame::local(Some([48.2, 16.37, 180.0])).unwrap();
    let names = vec!["cam1".to_string()];
    let scene = SceneInfo {
        name: "synthetic",
        frame: &frame,
        camera_names: &names,
        start_s: 0.0,
        end_s: 4.0,
    };
    let trajectories = scene_trajectories();
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();

    // tracks.csv: the contract's columns, every value.
    let mut w = export::tracks::TracksWriter::create(&d.join("tracks.csv")).unwrap();
    for t in &trajectories {
        w.write(t, &scene).unwrap();
    }
    let rows_written = w.rows;
    w.commit().unwrap();
    let mut r = csv::Reader::from_path(d.join("tracks.csv")).unwrap();
    let header: Vec<String> = r.headers().unwrap().iter().map(String::from).collect();
    assert_eq!(
        header.join(","),
        "time_s,frame,camera,id,class,x,y,z,heading_rad,length_m,width_m,height_m,speed_mps,accel_mps2,x1,y1,x2,y2,x3,y3,x4,y4,lat_deg,lon_deg,interpolated"
    );
    let rows: Vec<csv::StringRecord> = r.records().map(Result::unwrap).collect();
    assert_eq!(rows.len() as u64, rows_written);
    assert_eq!(rows.len(), 31 + 16 + 41);
    let col = |name: &str| header.iter().position(|h| h == name).unwrap();
    let car_at_1s = rows
        .iter()
        .find(|r| &r[col("id")] == "1" && &r[col("time_s")] == "1.000000")
        .unwrap();
    let num = |r: &csv::StringRecord, c: &str| r[col(c)].parse::<f64>().unwrap();
    assert_eq!(&car_at_1s[col("class")], "car");
    assert_eq!(&car_at_1s[col("camera")], "cam1");
    assert_eq!(&car_at_1s[col("frame")], "10");
    assert_eq!((num(car_at_1s, "x"), num(car_at_1s, "y")), (20.0, 20.0));
    // Counter-clockwise from front-left: the car heads east.
    let corners: Vec<f64> = ["x1", "y1", "x2", "y2", "x3", "y3", "x4", "y4"]
        .iter()
        .map(|c| num(car_at_1s, c))
        .collect();
    assert_eq!(
        corners,
        vec![22.25, 20.9, 17.75, 20.9, 17.75, 19.1, 22.25, 19.1]
    );
    let (lat, lon) = (num(car_at_1s, "lat_deg"), num(car_at_1s, "lon_deg"));
    let back = frame
        .crs_from_geodetic(&roadtwin::geometry::geodesy::Geodetic {
            lat_deg: lat,
            lon_deg: lon,
            h_m: 0.0,
        })
        .unwrap();
    assert!(
        (back[0] - 20.0).abs() < 2e-3 && (back[1] - 20.0).abs() < 2e-3,
        "{back:?}"
    );
    assert!(rows
        .iter()
        .filter(|r| &r[col("interpolated")] == "1")
        .all(|r| r[col("time_s")].ends_with("00000")));
    assert_eq!(
        rows.iter()
            .filter(|r| &r[col("interpolated")] == "1")
            .count(),
        3
    );

    // tracks_summary.csv and tracks.geojson.
    let sums: Vec<_> = trajectories
        .iter()
        .map(|t| export::tracks::summary(t, &names))
        .collect();
    assert!((sums[0].path_length_m - 30.0).abs() < 1e-9);
    assert!((sums[0].mean_speed_mps - 10.0).abs() < 1e-9);
    export::tracks::write_summary(&d.join("tracks_summary.csv"), &sums).unwrap();
    let text = std::fs::read_to_string(d.join("tracks_summary.csv")).unwrap();
    assert!(text.starts_with("id,class,first_time_s,last_time_s,length_m,width_m,height_m,mean_speed_mps,max_speed_mps,path_length_m,points,measured_points,cameras\n1,car,0.000000,3.000000,4.500,1.800,1.500,10.000,10.000,30.000,31,30,cam1\n"), "{text}");
    export::tracks::write_geojson(&d.join("tracks.geojson"), &trajectories, &scene, 0.5).unwrap();
    let gj: serde_json::Value =
        serde_json::from_slice(&std::fs::read(d.join("tracks.geojson")).unwrap()).unwrap();
    assert_eq!(gj["features"].as_array().unwrap().len(), 3);
    let c0 = &gj["features"][0]["geometry"]["coordinates"][0];
    let first = frame.geodetic_from_crs([10.0, 20.0, 0.0]).unwrap();
    assert!((c0[0].as_f64().unwrap() - first.lon_deg).abs() < 1e-8);
    assert!((c0[1].as_f64().unwrap() - first.lat_deg).abs() < 1e-8);

    // scenario.xosc: the XSD, then the values.
    let xosc = d.join("scenario.xosc");
    let n = export::xosc::write(&xosc, &trajectories, &scene, &Default::default()).unwrap();
    assert_eq!(n, 3);
    // A road user seen for half a second at 30 fps is kept (frames 6 and 21: in floating point
    // 0.49999999999999994 s apart), another for 14 frames is not.
    let mut seen = trajectories.clone();
    for (id, last) in [(4, 21.0), (5, 20.0)] {
        let mut t = trajectories[1].clone();
        t.id = TrackId(id);
        t.points.truncate(2);
        t.points[0].time_s = 6.0 / 30.0;
        t.points[1].time_s = last / 30.0;
        seen.push(t);
    }
    let n = export::xosc::write(&d.join("half.xosc"), &seen, &scene, &Default::default());
    assert_eq!(n.unwrap(), 4);
    if let Some(xsd) = xsd() {
        let expect = json!({
            "entities": 3,
            "entity_checks": [
                {"name": "car_1", "category": "car", "dimensions": [4.5, 1.8, 1.5],
                 "first_time_s": 0.0, "last_time_s": 3.0, "first_xyh": [10.0, 20.0, 0.0]},
                {"name": "pedestrian_2", "category": "pedestrian", "dimensions": [0.5, 0.6, 1.7],
                 "first_time_s": 1.0, "last_time_s": 2.5, "first_xyh": [5.0, 0.0, std::f64::consts::FRAC_PI_2]},
                {"name": "bus_3", "category": "bus", "dimensions": [12.0, 2.5, 3.2],
                 "first_time_s": 0.0, "last_time_s": 4.0,
                 "first_xyh": [15.0 * std::f64::consts::FRAC_PI_4.cos(), 15.0 * std::f64::consts::FRAC_PI_4.sin(), 3.0 * std::f64::consts::FRAC_PI_4]},
            ]
        });
        check("xosc", &[&xosc, &xsd], &expect);
        // The validator does fail: a scenario without its Storyboard is caught.
        let text = std::fs::read_to_string(&xosc).unwrap();
        let a = text.find("<Storyboard>").unwrap();
        let b = text.find("</Storyboard>").unwrap() + "</Storyboard>".len();
        let broken = d.join("broken.xosc");
        std::fs::write(&broken, format!("{}{}", &text[..a], &text[b..])).unwrap();
        if let Some(python) = std::env::var_os("ROADTWIN_PYTHON") {
            let e = d.join("e.json");
            std::fs::write(&e, b"{\"entities\": 3}").unwrap();
            let out = Command::new(python)
                .arg(repo().join("tools/check_outputs.py"))
                .args([
                    "xosc".as_ref(),
                    broken.as_os_str(),
                    xsd.as_os_str(),
                    e.as_os_str(),
                ])
                .output()
                .unwrap();
            assert!(
                !out.status.success(),
                "a scenario without a Storyboard passed the XSD"
            );
        }
    }

    // scene.glb: a 1000-point cloud within a 300-point budget, three animated road users.
    let cloud = PointCloud {
        positions: (0..1000)
            .map(|k| [k as f64 * 0.05, (k % 10) as f64, 0.0])
            .collect(),
        colors: Some((0..1000).map(|k| [(k % 255) as u8, 100, 50]).collect()),
        normals: None,
        labels: Some((0..1000).map(|k| (k % 3) as u8).collect()),
    };
    let glb = d.join("scene.glb");
    let g = export::glb::write(
        &glb,
        &trajectories,
        Some(&cloud),
        &[],
        &scene,
        &export::glb::GlbOptions {
            point_budget: 300,
            key_interval_s: 0.1,
        },
    )
    .unwrap();
    assert_eq!((g.points, g.road_users, g.cameras, g.nodes), (300, 3, 0, 5));
    let doc = gltf::Gltf::open(&glb).unwrap();
    assert_eq!(doc.animations().count(), 1);
    assert_eq!(doc.nodes().count(), 5);
    validate_gltf(&glb);
    check(
        "glb",
        &[&glb],
        &json!({"nodes": 5, "points": 300, "duration_s": 4.001, "crs": "local",
                "origin_lat_lon": [48.2, 16.37], "node_names": ["cloud", "car_1", "pedestrian_2", "bus_3"]}),
    );

    // scene.rrd: frames of the road users as the tracker would have them, read back.
    let rrd = d.join("scene.rrd");
    let mut rec = export::rrd::RrdWriter::create(
        &scene,
        &export::rrd::RrdOptions {
            save: Some(rrd.clone()),
            point_budget: 300,
            ..Default::default()
        },
    )
    .unwrap();
    let gcps = vec![
        roadtwin::static_stage::register::GcpResidual {
            name: "G1".into(),
            point_in_world: [1.0, 2.0, 0.0],
            predicted_in_world: [1.01, 2.0, 0.0],
            residual_m: 0.01,
            inlier: true,
            leave_one_out_m: None,
        },
        roadtwin::static_stage::register::GcpResidual {
            name: "G2".into(),
            point_in_world: [3.0, 2.0, 0.0],
            predicted_in_world: [3.25, 2.0, 0.0],
            residual_m: 0.25,
            inlier: false,
            leave_one_out_m: None,
        },
    ];
    rec.log_static_scene(Some(&cloud), &gcps, &scene).unwrap();
    let mut frames = Vec::new();
    for k in 0..=40u32 {
        let t = k as f64 / 10.0;
        let live: Vec<export::rrd::LiveRoadUser> = trajectories
            .iter()
            .filter_map(|tr| {
                let p = tr.points.iter().find(|p| (p.time_s - t).abs() < 1e-9)?;
                Some(export::rrd::LiveRoadUser {
                    id: tr.id.0,
                    class: tr.class,
                    center_crs: [p.center_xy.x, p.center_xy.y, p.z],
                    heading_rad: p.heading_rad,
                    size_m: tr.size_m,
                    velocity_mps: [
                        p.speed_mps * p.heading_rad.cos(),
                        p.speed_mps * p.heading_rad.sin(),
                    ],
                })
            })
            .collect();
        if k % 10 == 5 {
            frames.push(json!({
                "frame": k,
                "time_s": t,
                "labels": live.iter().map(|r| format!("{} {}", r.class.name(), r.id)).collect::<Vec<_>>(),
                "centers": live.iter().map(|r| [r.center_crs[0], r.center_crs[1], r.size_m[2] / 2.0]).collect::<Vec<_>>(),
                "half_sizes": live.iter().map(|r| [r.size_m[0] / 2.0, r.size_m[1] / 2.0, r.size_m[2] / 2.0]).collect::<Vec<_>>(),
                "lat_lon": live.iter().map(|r| {
                    let g = frame.geodetic_from_crs(r.center_crs).unwrap();
                    [g.lat_deg, g.lon_deg]
                }).collect::<Vec<_>>(),
            }));
        }
        rec.log_frame(
            &export::rrd::FrameLog {
                camera: 0,
                frame: k,
                time_s: t,
                image_jpeg: None,
                outlines_px: vec![],
                boxes: vec![],
                road_users: live,
            },
            &scene,
        )
        .unwrap();
    }
    rec.log_trajectories(&trajectories, &scene).unwrap();
    assert_eq!(rec.finish().unwrap().as_deref(), Some(rrd.as_path()));
    let leftovers: Vec<_> = std::fs::read_dir(d)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().contains(".tmp-"))
        .collect();
    assert!(leftovers.is_empty(), "temporary files left: {leftovers:?}");
    check(
        "rrd",
        &[&rrd],
        &json!({
            "cloud_points": 300,
            "cloud_classes": [0, 1, 2],
            "gcp_labels": ["G1: 1.0 cm", "G2: 25.0 cm (outlier)"],
            "cameras": [],
            "frames": frames,
            "trajectories": 3,
        }),
    );
}

/// Files under `dir` whose names mark them as unfinished temporary outputs.
fn temporaries(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).unwrap().flatten() {
        let p = e.path();
        if p.is_dir() {
            out.extend(temporaries(&p));
        } else if e.file_name().to_string_lossy().contains(".tmp-") {
            out.push(p);
        }
    }
    out
}

#[test]
fn run_writes_a_twin_its_consumers_read() {
    use roadtwin::twin::{run, TwinOptions};
    let dir = tempfile::tempdir().unwrap();
    let bundle_dir = dir.path().join("bundle");
    let (sim, bundle) = common::simulated_bundle(&bundle_dir, 5, 3.0, 100_000, 0.5);
    let out = dir.path().join("out");
    let opts = TwinOptions {
        calibration: roadtwin::calibration::pipeline::PipelineOptions {
            use_video: false,
            ..Default::default()
        },
        ..Default::default()
    };
    let s = run(&bundle, &out, &out, &opts, &mut |_, _| {}).unwrap();
    print!("{}", s.to_text());
    assert!(!s.static_cached);
    let frames = sim.cameras[0].frame_count;
    assert!(s
        .cameras
        .iter()
        .all(|c| c.frames == frames && c.warnings.is_empty()));
    assert!(s.road_users >= 3, "{} road users", s.road_users);
    for f in [
        "tracks.csv",
        "tracks_summary.csv",
        "tracks.geojson",
        "scenario.xosc",
        "scene.glb",
        "scene.rrd",
        "run.json",
        "static/georegistration.json",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    assert!(temporaries(&out).is_empty(), "{:?}", temporaries(&out));

    // tracks.csv: the contract's header, one row per road user per frame it was tracked in.
    let mut r = csv::Reader::from_path(out.join("tracks.csv")).unwrap();
    assert_eq!(
        r.headers().unwrap().iter().collect::<Vec<_>>(),
        export::tracks::TRACKS_COLUMNS.to_vec()
    );
    let rows: Vec<csv::StringRecord> = r.records().map(Result::unwrap).collect();
    assert_eq!(rows.len() as u64, s.track_rows);
    let ids: std::collections::BTreeSet<&str> = rows.iter().map(|r| &r[3]).collect();
    assert_eq!(ids.len(), s.road_users);
    assert!(rows.iter().all(|r| &r[2] == "cam1" || &r[2] == "cam2"));
    let summary_rows = csv::Reader::from_path(out.join("tracks_summary.csv"))
        .unwrap()
        .records()
        .count();
    assert_eq!(summary_rows, s.road_users);

    // The evaluation of tracks.csv against the truth: MOTA and IDF1 as py-motmetrics has them,
    // HOTA as TrackEval has it; the report and its plots.
    let run_frames: Vec<u32> = s.cameras.iter().map(|c| c.frames).collect();
    let ev = roadtwin::eval::twin::evaluate_bundle(
        &bundle,
        &out,
        &out,
        &run_frames,
        &Default::default(),
    )
    .unwrap();
    let acc = &ev.accuracy;
    print!("{}", acc.to_text());
    assert_eq!(acc.camera_frames, 2 * frames as usize);
    assert!(acc.mot.matches > 0);
    assert!(
        acc.check_points.is_some(),
        "Table 3 from georegistration.json"
    );
    assert_eq!(
        acc.error_by_distance.iter().map(|b| b.n).sum::<usize>(),
        acc.matches.len()
    );
    common::cross_check_with_motmetrics(&acc.frames, &acc.mot, &acc.hota, acc.max_distance_m);
    let files = roadtwin::eval::report::write(
        &out.join("eval"),
        "test",
        &ev,
        &roadtwin::eval::report::cloud_on_ground(&out, 5000),
    )
    .unwrap();
    for f in &files {
        if f.extension().is_some_and(|e| e == "png") {
            let img = image::open(f).unwrap().to_rgb8();
            // Drawn on: more than the white background.
            let inked = img.pixels().filter(|p| p.0 != [255, 255, 255]).count();
            assert!(inked > 10_000, "{} has {inked} drawn pixels", f.display());
        }
    }
    let md = std::fs::read_to_string(out.join("eval/report.md")).unwrap();
    assert!(md.contains("HOTA") && md.contains("## Definitions") && md.contains("birds_eye.png"));

    // The same truth as a drone table (geo-trax layout: lat/lon, vehicles only, its own clock
    // 0.1 s behind the cameras'): the offset is found, visibility comes from projecting the
    // truth's boxes, and the vehicles' figures stay close to the masks' evaluation.
    let uav = dir.path().join("uav.csv");
    let frame = roadtwin::static_stage::crs::WorldFrame::epsg(
        &bundle.config.crs,
        [ev.cameras_xy[0][0], ev.cameras_xy[0][1], 0.0],
    )
    .unwrap();
    let samples =
        roadtwin::formats::gt_tracks::read(&bundle_dir.join("gt/uav_tracks.csv")).unwrap();
    let epoch = roadtwin::formats::geotrax::parse_timestamp_s("2026-06-01 08:00:00.000").unwrap();
    let table: Vec<roadtwin::formats::geotrax::GeoTraxRow> = samples
        .iter()
        .map(|x| {
            let c = x.center_xy();
            let g = frame.geodetic_from_crs([c[0], c[1], x.z]).unwrap();
            let (l, w) = roadtwin::boxes::truth::size(x);
            roadtwin::formats::geotrax::GeoTraxRow {
                id: x.id.0 as u64,
                timestamp_s: epoch + x.time_s + 0.1,
                frame: None,
                lat_deg: g.lat_deg,
                lon_deg: g.lon_deg,
                local_xy: Some(c),
                length_m: Some(l),
                width_m: Some(w),
                class: x.class,
                speed_kmh: None,
            }
        })
        .collect();
    let dropped = roadtwin::formats::geotrax::write(&uav, &table).unwrap();
    println!(
        "geo-trax table: {} rows, {dropped} pedestrian and bicyclist rows left out",
        table.len() - dropped
    );
    let uav_opts = roadtwin::eval::twin::EvalOptions {
        gt: Some(uav.clone()),
        clock_origin: Some("2026-06-01 08:00:00.000".into()),
        time_offset: roadtwin::eval::twin::TimeOffset::Estimate { window_s: 0.5 },
        ..Default::default()
    };
    // A twin made from the truth, at every camera frame: judged against the drone table, the
    // offset comes out, every road user is tracked, and the errors are those of the table's
    // missing headings (taken from the motion) only.
    let truth = roadtwin::boxes::truth::Truth::new(&samples);
    let perfect = dir.path().join("perfect");
    // Per-frame speed: the path over the frame's own interval.
    let speed = |id, t: f64| {
        truth
            .path_length_m(id, t - 1.0 / 60.0, t + 1.0 / 60.0)
            .map_or(0.0, |l| l * 30.0)
    };
    {
        std::fs::create_dir_all(&perfect).unwrap();
        let mut w = csv::Writer::from_path(perfect.join("tracks.csv")).unwrap();
        w.write_record(export::tracks::TRACKS_COLUMNS).unwrap();
        for (c, cam) in bundle.config.cameras.iter().enumerate() {
            for f in 0..run_frames[c] {
                let t = cam.start_s + f as f64 / bundle.camera_fps(cam);
                for id in truth.ids() {
                    let Some(x) = truth.at(id, t) else { continue };
                    let cc = x.center_xy();
                    let (l, wd) = roadtwin::boxes::truth::size(&x);
                    let k = x.corners_xy;
                    let v = [
                        format!("{t}"),
                        f.to_string(),
                        cam.name.clone(),
                        (id.0 + 500).to_string(),
                        x.class.name().to_string(),
                        cc[0].to_string(),
                        cc[1].to_string(),
                        x.z.to_string(),
                        roadtwin::boxes::truth::heading(&x).to_string(),
                        l.to_string(),
                        wd.to_string(),
                        x.height_m.to_string(),
                        speed(id, t).to_string(),
                        "0".into(),
                        k[0][0].to_string(),
                        k[0][1].to_string(),
                        k[1][0].to_string(),
                        k[1][1].to_string(),
                        k[2][0].to_string(),
                        k[2][1].to_string(),
                        k[3][0].to_string(),
                        k[3][1].to_string(),
                        "0".into(),
                        "0".into(),
                        "0".into(),
                    ];
                    w.write_record(&v).unwrap();
                }
            }
        }
        w.flush().unwrap();
    }
    let p = roadtwin::eval::twin::evaluate_bundle(&bundle, &out, &perfect, &run_frames, &uav_opts)
        .unwrap()
        .accuracy;
    print!("{}", p.to_text());
    assert!(
        (p.truth.time_offset_s + 0.1).abs() < 0.01,
        "offset {} s, applied -0.1 s",
        p.truth.time_offset_s
    );
    assert!(p.truth.visibility.contains("projected"));
    // (The table rounds sizes to the centimetre: 0.1 % of a car.)
    assert!(p.mot.objects > 100);
    // (The estimate is off by a fraction of a millisecond: a track's first row can fall just
    // before its road user's first sample.)
    assert!(p.mot.mota > 0.99 && p.mot.idf1 > 0.99, "{:?}", p.mot);
    assert!(p.speed_kmh.rmse < 0.2, "{:?}", p.speed_kmh);
    assert!(
        p.localization.iter().all(|l| l.mean_cm < 5.0),
        "{:?}",
        p.localization
    );
    assert!(
        p.dimensions
            .iter()
            .all(|d| d.length_pct < 0.2 && d.width_pct < 0.2),
        "{:?}",
        p.dimensions
    );
    // The run's own tracks against the drone table.
    let by_uav = roadtwin::eval::twin::evaluate_bundle(&bundle, &out, &out, &run_frames, &uav_opts)
        .unwrap()
        .accuracy;
    print!("{}", by_uav.to_text());
    assert!(by_uav.mot.objects > 0 && by_uav.mot.matches > 0);

    // Who counts as an object: the truth's boxes projected against the exact masks, per camera
    // frame and road user.
    let (mut agree, mut total) = (0usize, 0usize);
    for (c, cam) in bundle.config.cameras.iter().enumerate() {
        let cal =
            roadtwin::calibration::file::read(&roadtwin::calibration::pipeline::calibration_path(
                &out,
                &bundle.config.name,
                &cam.name,
            ))
            .unwrap();
        let anns =
            roadtwin::formats::coco::read(&bundle.resolve(cam.masks.as_ref().unwrap())).unwrap();
        let clock = (cam.start_s, bundle.camera_fps(cam), run_frames[c]);
        let rule = roadtwin::eval::truth::ObjectRule::default();
        let tracker = roadtwin::tracking::TrackerOptions::default();
        let mut lo = Default::default();
        let by_masks = roadtwin::eval::truth::frames_from_masks(
            c, &anns, &cal, &truth, clock, &tracker, &rule, &mut lo,
        );
        let by_boxes = roadtwin::eval::uav::frames_from_projection(
            c, &cal, &truth, clock, &tracker, &rule, &mut lo,
        );
        for (a, b) in by_masks.iter().zip(&by_boxes) {
            for (id, ok) in &a.shown {
                let theirs = b.shown.iter().find(|x| x.0 == *id).is_some_and(|x| x.1);
                total += 1;
                agree += usize::from(*ok == theirs);
            }
        }
    }
    let share = agree as f64 / total as f64;
    println!(
        "objects by projected boxes agree with the exact masks in {:.1} % of {total} decisions",
        100.0 * share
    );
    assert!(share > 0.85, "{share}");

    // scene.glb: the validator, then trimesh: a node per road user, camera, the cloud, the root.
    let g = s.glb.as_ref().unwrap();
    assert_eq!(g.nodes, g.road_users + 2 + 1 + 1);
    validate_gltf(&out.join("scene.glb"));
    // three.js's GLTFLoader (what three.js-based viewers use) builds the same scene.
    if let Some(t) = load_with_three(&out.join("scene.glb")) {
        assert_eq!(t["meshes"].as_u64(), Some(g.road_users as u64), "{t}");
        assert_eq!(t["points"].as_u64(), Some(g.points as u64), "{t}");
        assert_eq!(t["cameras"].as_u64(), Some(2), "{t}");
        assert_eq!(t["animations"].as_array().map(Vec::len), Some(1), "{t}");
        assert!(
            t["animations"][0]["duration"].as_f64().unwrap() > 2.0,
            "{t}"
        );
        assert!(t["extras"]
            .as_array()
            .unwrap()
            .iter()
            .any(|k| k == "georeference"));
    }
    let st = roadtwin::static_stage::pipeline::run(&bundle, &Default::default()).unwrap();
    let o = st.frame.enu.origin;
    // The static stage's cache gives the computed result back exactly.
    let cached = roadtwin::static_stage::cache::load(&bundle, &out, &Default::default()).unwrap();
    // (Two computations of the registration agree to the last few bits, not all of them.)
    let (a, b) = (&cached.registration, &st.registration);
    assert!((a.world_from_cloud.scale - b.world_from_cloud.scale).abs() < 1e-12);
    assert!(
        a.world_from_cloud
            .rotation
            .angle_to(&b.world_from_cloud.rotation)
            < 1e-12
    );
    assert!((a.world_from_cloud.translation - b.world_from_cloud.translation).norm() < 1e-6);
    assert_eq!(a.gcps.len(), b.gcps.len());
    for (x, y) in a.gcps.iter().zip(&b.gcps) {
        assert_eq!((&x.name, x.inlier), (&y.name, y.inlier));
        assert!((x.residual_m - y.residual_m).abs() < 1e-9);
    }
    assert_eq!(cached.cloud_enu.len(), st.cloud_enu.len());
    assert!(cached
        .cloud_enu
        .positions
        .iter()
        .zip(&st.cloud_enu.positions)
        .all(|(p, q)| (0..3).all(|k| (p[k] - q[k]).abs() < 1e-6)));
    assert_eq!(cached.cloud_enu.labels, st.cloud_enu.labels);
    assert!((0..3)
        .all(|k| (cached.frame.enu_origin_in_crs[k] - st.frame.enu_origin_in_crs[k]).abs() < 1e-6));
    assert!((cached.ground.plane.normal - st.ground.plane.normal).norm() < 1e-9);
    let same = |a: f64, b: f64| (a - b).abs() < 1e-6 || (a.is_nan() && b.is_nan());
    assert!(cached
        .ground
        .field
        .heights
        .iter()
        .zip(&st.ground.field.heights)
        .all(|(a, b)| same(*a, *b)));
    assert_eq!(
        cached.ground.field.heights.len(),
        st.ground.field.heights.len()
    );
    check(
        "glb",
        &[&out.join("scene.glb")],
        &json!({"nodes": g.nodes, "points": st.cloud_enu.len().min(500_000), "duration_s": g.duration_s,
                "crs": st.frame.crs, "origin_lat_lon": [o.lat_deg, o.lon_deg], "node_names": ["cam1", "cam2", "cloud"]}),
    );

    // scenario.xosc: the XSD; an entity per road user seen for at least half a second.
    if let Some(xsd) = xsd() {
        let long = csv::Reader::from_path(out.join("tracks_summary.csv"))
            .unwrap()
            .records()
            .map(Result::unwrap)
            .filter(|r| r[3].parse::<f64>().unwrap() - r[2].parse::<f64>().unwrap() >= 0.5)
            .count();
        check(
            "xosc",
            &[&out.join("scenario.xosc"), &xsd],
            &json!({"entities": long}),
        );
    }

    // scene.rrd: verify, the static scene, the cameras where the calibration puts them.
    let cameras: Vec<serde_json::Value> = bundle
        .config
        .cameras
        .iter()
        .map(|c| {
            let cal = roadtwin::calibration::file::read(
                &roadtwin::calibration::pipeline::calibration_path(&out, &bundle.config.name, &c.name),
            )
            .unwrap();
            let t = export::enu_from_camera(&cal, &st.frame).unwrap().translation.vector;
            let i = &cal.camera.intrinsics;
            json!({"name": c.name, "resolution": [(i.width_px as f64 * 0.25).round(), (i.height_px as f64 * 0.25).round()],
                   "position": [t.x, t.y, t.z]})
        })
        .collect();
    let gcp_labels: Vec<String> = st
        .registration
        .gcps
        .iter()
        .map(|g| {
            format!(
                "{}: {:.1} cm{}",
                g.name,
                100.0 * g.residual_m,
                if g.inlier { "" } else { " (outlier)" }
            )
        })
        .collect();
    let found = check(
        "rrd",
        &[&out.join("scene.rrd")],
        &json!({"cloud_points": st.cloud_enu.len().min(500_000), "gcp_labels": gcp_labels,
                "cameras": cameras, "frames": [], "trajectories": s.road_users}),
    );
    if let Some(f) = found {
        assert_eq!(f["box_frames"].as_u64(), Some(frames as u64));
    }

    // A failed run (a camera's video gone) leaves the previous outputs as they were.
    let before = std::fs::read(out.join("tracks.csv")).unwrap();
    let rrd_before = std::fs::read(out.join("scene.rrd")).unwrap();
    let video = bundle_dir.join("cam2.avi");
    let saved = dir.path().join("cam2.avi");
    std::fs::rename(&video, &saved).unwrap();
    let err = run(&bundle, &out, &out, &opts, &mut |_, _| {}).unwrap_err();
    assert!(err.to_string().contains("cam2"), "{err}");
    assert_eq!(std::fs::read(out.join("tracks.csv")).unwrap(), before);
    assert_eq!(std::fs::read(out.join("scene.rrd")).unwrap(), rrd_before);
    assert!(temporaries(&out).is_empty(), "{:?}", temporaries(&out));

    // A video that ends early: a warning and a shorter scene, not a failure.
    let bytes = std::fs::read(&saved).unwrap();
    std::fs::write(&video, &bytes[..bytes.len() / 2]).unwrap();
    let s2 = run(&bundle, &out, &out, &opts, &mut |_, _| {}).unwrap();
    assert!(
        s2.static_cached,
        "the static stage ran again on unchanged inputs"
    );
    let cam2 = &s2.cameras[1];
    assert!(
        cam2.frames < frames && cam2.frames > 0,
        "{} frames",
        cam2.frames
    );
    assert!(
        cam2.warnings.iter().any(|w| w.contains("ended after")),
        "{:?}",
        cam2.warnings
    );
    assert_eq!(s2.cameras[0].frames, frames);
    // A changed input (the GCP list rewritten) computes the static stage again.
    let gcp = bundle.resolve(&bundle.config.static_.gcp);
    let text = std::fs::read(&gcp).unwrap();
    std::thread::sleep(std::time::Duration::from_millis(20));
    std::fs::write(&gcp, &text).unwrap();
    assert!(roadtwin::static_stage::cache::load(&bundle, &out, &Default::default()).is_none());
}
