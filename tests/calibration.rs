//! Camera calibration against the simulator's exact truth and against real roadside
//! calibrations (TUM Traffic, `../shared/fixtures/calib/`).
#![allow(clippy::unwrap_used)] // tests and benchmarks may panic on a failed step

use nalgebra::{Matrix3, Matrix3x4, Vector3};
use roadtwin::calibration::file as calib_file;
use roadtwin::calibration::pipeline::{run, write, PipelineOptions};
use roadtwin::geometry::resection::decompose_projection;
use roadtwin::geometry::vanishing::ray_angle_rad;
use roadtwin::geometry::HPoint2;
use roadtwin::scene::SceneBundle;
use roadtwin::sim::{self, Preset, SimConfig};
use serde_json::Value;
use std::path::{Path, PathBuf};

mod common;
use common::fixtures;

fn simulate(cfg: &SimConfig, dir: &Path) -> Value {
    let (scene, views) = sim::simulate(cfg).expect("simulate");
    sim::bundle::write_bundle(&scene, &views, dir, &|_, _, _| {}).expect("bundle");
    serde_json::from_str(&std::fs::read_to_string(dir.join("truth.json")).unwrap()).unwrap()
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("roadtwin-calib-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// The accuracy targets with default noise, three seeds, full-size images, GCPs surveyed
/// within 18 m of depth (16 in all): ground error
/// at the GCPs <= 2 cm RMS, leave-one-out <= 5 cm RMS, focal within 1 %, camera height within
/// 2 cm (figures printed with --nocapture).
#[test]
fn gcp_calibration_meets_the_accuracy_targets_on_three_seeds() {
    for seed in 1..=3 {
        let dir = tmp(&format!("gcp{seed}"));
        let cfg = SimConfig {
            seed,
            preset: Preset::Intersection,
            duration_s: 0.1,
            cloud_points: 10_000,
            // GCP targets where a pixel covers a few cm of road (near field), and more of them.
            gcp_count: 16,
            gcp_max_depth_m: 18.0,
            ..SimConfig::default()
        };
        let truth = simulate(&cfg, &dir);
        let bundle = SceneBundle::open(&dir).unwrap();
        for estimate_focal in [false, true] {
            let opts = PipelineOptions {
                estimate_focal,
                use_video: false,
                traffic_heading_rad: Some(0.0),
                ..Default::default()
            };
            let results = run(&bundle, None, &opts).expect("calibrate");
            for (r, t) in results.iter().zip(truth["cameras"].as_array().unwrap()) {
                let c = &r.calibration;
                let s = c.summary();
                let f_err = c.camera.intrinsics.fx_px / t["fx"].as_f64().unwrap() - 1.0;
                let h_err = c.camera_height_m - t["camera_height_m"].as_f64().unwrap();
                println!(
                    "seed {seed} {} estimate_focal={estimate_focal}: ground {:.2} cm RMS, LOO {:.2} cm RMS ({:.2} max), focal {:+.3} %, height {:+.2} cm, {} GCPs",
                    c.camera_name, s.homography_ground_rms_cm, s.loo_ground_rms_cm, s.loo_ground_max_cm, 100.0 * f_err, 100.0 * h_err, s.gcp_count
                );
                assert!(s.homography_ground_rms_cm <= 2.0, "{s:?}");
                assert!(s.camera_ground_rms_cm <= 2.0, "{s:?}");
                assert!(s.loo_ground_rms_cm <= 5.0, "{s:?}");
                assert!(f_err.abs() <= 0.01, "focal error {f_err}");
                assert!(h_err.abs() <= 0.02, "height error {h_err} m");
                // Route-1 v3 is the true vertical vanishing point within 0.5 degrees.
                let p: Vec<f64> = t["image_from_world"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|v| v.as_f64().unwrap())
                    .collect();
                let v3_true = HPoint2(Vector3::new(p[2], p[6], p[10]));
                let k = c.camera.intrinsics.k();
                assert!(ray_angle_rad(&k, &c.vps.vp3, &v3_true).to_degrees() < 0.5);
            }
            if !estimate_focal {
                // Files: the TOML reads back to the same camera; the report and overlay exist.
                let root = dir.join("out");
                write(&results, &bundle.config.name, &root).unwrap();
                let cal = root.join("calib").join(&bundle.config.name);
                for r in &results {
                    let name = &r.calibration.camera_name;
                    let back = calib_file::read(&cal.join(format!("{name}.toml"))).unwrap();
                    assert!(
                        (back.camera.center_in_world() - r.calibration.camera.center_in_world())
                            .norm()
                            < 1e-9
                    );
                    let rep: Value = serde_json::from_str(
                        &std::fs::read_to_string(cal.join(format!("{name}.report.json"))).unwrap(),
                    )
                    .unwrap();
                    assert!(rep["gcps"].as_array().unwrap().len() >= 4);
                    let png = image::open(cal.join(format!("{name}.overlay.png"))).unwrap();
                    assert_eq!(png.width(), 1920);
                }
            }
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
}

/// Route 2 (video alone) against route 1 (GCP calibration), three seeds: every vanishing point
/// within 1 degree as a direction from the camera centre. 20 s of traffic at half size: the
/// dominant flow needs many road users, not many pixels.
#[test]
fn video_vanishing_points_agree_with_the_calibration() {
    for seed in 1..=3 {
        let dir = tmp(&format!("vid{seed}"));
        let cfg = SimConfig {
            seed,
            preset: Preset::Intersection,
            duration_s: 20.0,
            cloud_points: 10_000,
            ..SimConfig::default()
        }
        .scaled(0.5);
        simulate(&cfg, &dir);
        let bundle = SceneBundle::open(&dir).unwrap();
        let results = run(&bundle, None, &PipelineOptions::default()).expect("calibrate");
        for r in &results {
            let a = r
                .vp_agreement_deg
                .unwrap_or_else(|| panic!("route 2 failed: {:?}", r.video));
            println!(
                "seed {seed} {}: route 1 vs 2: v1 {:.3}, v2 {:.3}, v3 {:.3} deg",
                r.calibration.camera_name, a[0], a[1], a[2]
            );
            assert!(a.iter().all(|d| *d < 1.0), "{a:?}");
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
}

fn mat(v: &Value) -> Vec<Vec<f64>> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|r| match r.as_array() {
            Some(a) => a.iter().map(|x| x.as_f64().unwrap()).collect(),
            None => vec![r.as_f64().unwrap()],
        })
        .collect()
}

/// Real roadside cameras (TUM Traffic s110 south1/south2, whose projection matrices are
/// `K [R | t]`): the vanishing points and the ground homography taken from `P`'s columns agree
/// with `K R e_i` and `K [r1 r2 t]`, and our RQ decomposition of `P` gives back K and R.
#[test]
fn tum_traffic_projection_matrices_give_the_direct_vanishing_points_and_homography() {
    let Some(fx) = fixtures() else { return };
    for name in [
        "s110_camera_basler_south1_8mm.json",
        "s110_camera_basler_south2_8mm.json",
    ] {
        let path = fx.join("calib/tum_traffic").join(name);
        assert!(path.exists(), "fixture {} is missing", path.display());
        let j: Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
        let p = mat(&j["projection_matrix"]);
        let p = Matrix3x4::from_fn(|r, c| p[r][c]);
        let k = mat(&j["calibrated_intrinsic_camera_matrix"]);
        let k = Matrix3::from_fn(|r, c| k[r][c]);
        let r = mat(&j["rotation_matrix"]);
        let r = Matrix3::from_fn(|a, b| r[a][b]);
        let t = mat(&j["translation_matrix"]);
        let t = Vector3::new(t[0][0], t[1][0], t[2][0]);
        for i in 0..3 {
            let from_p = HPoint2(p.column(i).into_owned());
            let direct = HPoint2(k * r.column(i));
            let ang = ray_angle_rad(&k, &from_p, &direct);
            assert!(ang < 1e-9, "{name}: vp{} differs by {ang} rad", i + 1);
        }
        let h_p = Matrix3::from_columns(&[
            p.column(0).into_owned(),
            p.column(1).into_owned(),
            p.column(3).into_owned(),
        ]);
        let h_direct =
            k * Matrix3::from_columns(&[r.column(0).into_owned(), r.column(1).into_owned(), t]);
        let rel = (h_p / h_p.norm() - h_direct / h_direct.norm()).norm();
        assert!(rel < 1e-9, "{name}: homography differs by {rel}");
        let (k_rq, cfw) = decompose_projection(&p);
        assert!((k_rq - k).norm() < 1e-6 * k.norm(), "{name}: K {k_rq}");
        let r_rq = cfw.rotation.to_rotation_matrix().into_inner();
        assert!((r_rq - r).norm() < 1e-9, "{name}: R differs");
        assert!(
            (cfw.translation.vector - t).norm() < 1e-6,
            "{name}: t differs"
        );
        // The horizon of the world's z = 0 plane passes through both ground vanishing points.
        let horizon = HPoint2(p.column(0).into_owned()).join(&HPoint2(p.column(1).into_owned()));
        let v3 = p.column(2).into_owned();
        assert!(horizon.0.dot(&p.column(0)).abs() < 1e-6 * horizon.0.norm() * p.column(0).norm());
        assert!(horizon.0.dot(&v3).abs() > 1e-3 * horizon.0.norm() * v3.norm());
    }
}
