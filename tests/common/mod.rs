//! Helpers shared by the integration tests.

use std::path::PathBuf;

/// `../shared/fixtures`, or `None` (with a note) where it is absent; in CI (CI set) a missing
/// folder fails the test instead.
#[allow(dead_code)]
pub fn fixtures() -> Option<PathBuf> {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/fixtures");
    if p.is_dir() {
        Some(p)
    } else if std::env::var_os("CI").is_some() {
        panic!(
            "{} is missing, and CI must run the fixture tests",
            p.display()
        );
    } else {
        eprintln!(
            "skipping: {} not found (fixture tests run where ../shared is present)",
            p.display()
        );
        None
    }
}

/// A simulated scene written as a bundle in a temporary folder (removed on drop), calibrated
/// from its GCPs, with its ground truth and the static stage's result (the height field).
#[allow(dead_code)]
pub struct Simulated {
    pub dir: PathBuf,
    pub scene: roadtwin::sim::SimScene,
    pub bundle: roadtwin::scene::SceneBundle,
    pub cals: Vec<roadtwin::calibration::pipeline::CameraResult>,
    pub truth: roadtwin::boxes::truth::Truth,
    pub static_result: roadtwin::static_stage::pipeline::StaticResult,
}

#[allow(dead_code)]
impl Simulated {
    /// The box and tracking tests' scene: `duration_s` at `fps`, 1080p, default noise, a
    /// 100 000-point cloud, 16 GCPs surveyed within 18 m of each camera.
    pub fn accuracy_scene(
        tag: &str,
        preset: roadtwin::sim::Preset,
        seed: u64,
        duration_s: f64,
        fps: f64,
    ) -> Simulated {
        Simulated::new(
            tag,
            &roadtwin::sim::SimConfig {
                seed,
                preset,
                duration_s,
                fps,
                cloud_points: 100_000,
                gcp_count: 16,
                gcp_max_depth_m: 18.0,
                ..roadtwin::sim::SimConfig::default()
            },
        )
    }

    /// Simulates `cfg` into `<tmp>/roadtwin-<tag>-<pid>-<seed>-<preset>`.
    pub fn new(tag: &str, cfg: &roadtwin::sim::SimConfig) -> Simulated {
        use roadtwin::calibration::pipeline::{run as calibrate, PipelineOptions};
        let dir = std::env::temp_dir().join(format!(
            "roadtwin-{tag}-{}-{}-{:?}",
            std::process::id(),
            cfg.seed,
            cfg.preset
        ));
        let _ = std::fs::remove_dir_all(&dir);
        let (scene, views) = roadtwin::sim::simulate(cfg).unwrap();
        roadtwin::sim::bundle::write_bundle(&scene, &views, &dir, &|_, _, _| {}).unwrap();
        let bundle = roadtwin::scene::SceneBundle::open(&dir).unwrap();
        let cals = calibrate(
            &bundle,
            None,
            &PipelineOptions {
                use_video: false,
                ..Default::default()
            },
        )
        .unwrap();
        let gt = bundle.resolve(
            bundle
                .config
                .ground_truth
                .as_ref()
                .and_then(|g| g.tracks.as_ref())
                .expect("the simulator writes ground-truth tracks"),
        );
        let truth =
            roadtwin::boxes::truth::Truth::new(&roadtwin::formats::gt_tracks::read(&gt).unwrap());
        let static_result = roadtwin::static_stage::pipeline::run(
            &bundle,
            &roadtwin::static_stage::pipeline::StaticOptions::default(),
        )
        .unwrap();
        Simulated {
            dir,
            scene,
            bundle,
            cals,
            truth,
            static_result,
        }
    }
}

impl Drop for Simulated {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

/// MOTA and IDF1 of `frames` by py-motmetrics 1.4.0 (tools/motmetrics_check.py, ignored
/// objects removed first as ours are) within 0.1 point of `ours`; skipped where
/// ROADTWIN_PYTHON is not set.
#[allow(dead_code)]
pub fn cross_check_with_motmetrics(
    frames: &[roadtwin::eval::mot::MotFrame],
    ours: &roadtwin::eval::mot::MotSummary,
    ours_hota: &roadtwin::eval::hota::Hota,
    max_distance_m: f64,
) {
    let Some(python) = std::env::var_os("ROADTWIN_PYTHON") else {
        eprintln!("skipping the py-motmetrics cross-check: ROADTWIN_PYTHON is not set (tools/setup.sh --test)");
        return;
    };
    let kept = roadtwin::eval::mot::remove_ignored(frames, max_distance_m);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("mot.csv");
    let mut w = csv::Writer::from_path(&path).unwrap();
    w.write_record(["frame", "kind", "id", "x", "y"]).unwrap();
    for (k, f) in kept.iter().enumerate() {
        for (kind, objs) in [("gt", &f.gt), ("hyp", &f.hyp)] {
            for o in objs {
                w.write_record([
                    k.to_string(),
                    kind.to_string(),
                    o.id.to_string(),
                    format!("{:.6}", o.xy[0]),
                    format!("{:.6}", o.xy[1]),
                ])
                .unwrap();
            }
        }
    }
    w.flush().unwrap();
    let script = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tools/motmetrics_check.py");
    let out = std::process::Command::new(python)
        .arg(&script)
        .arg(&path)
        .arg(max_distance_m.to_string())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "py-motmetrics failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let (mota, idf1) = (v["mota"].as_f64().unwrap(), v["idf1"].as_f64().unwrap());
    println!(
        "py-motmetrics: MOTA {:.3} % IDF1 {:.3} % switches {} (ours {:.3} % {:.3} % {})",
        mota * 100.0,
        idf1 * 100.0,
        v["num_switches"],
        ours.mota * 100.0,
        ours.idf1 * 100.0,
        ours.id_switches
    );
    assert!(
        (mota - ours.mota).abs() * 100.0 <= 0.1,
        "MOTA {mota} vs {}",
        ours.mota
    );
    assert!(
        (idf1 - ours.idf1).abs() * 100.0 <= 0.1,
        "IDF1 {idf1} vs {}",
        ours.idf1
    );
    // TrackEval's HOTA (tools/setup.sh --test installs it; CI always has it).
    let Some(hota) = v["hota"].as_f64() else {
        panic!(
            "trackeval is not installed in ROADTWIN_PYTHON's environment (tools/setup.sh --test)"
        );
    };
    println!(
        "TrackEval: HOTA {:.3} % DetA {:.3} % AssA {:.3} % (ours {:.3} % {:.3} % {:.3} %)",
        hota * 100.0,
        v["deta"].as_f64().unwrap() * 100.0,
        v["assa"].as_f64().unwrap() * 100.0,
        ours_hota.hota * 100.0,
        ours_hota.deta * 100.0,
        ours_hota.assa * 100.0
    );
    for (name, theirs, ours) in [
        ("HOTA", hota, ours_hota.hota),
        ("DetA", v["deta"].as_f64().unwrap(), ours_hota.deta),
        ("AssA", v["assa"].as_f64().unwrap(), ours_hota.assa),
    ] {
        assert!(
            (theirs - ours).abs() * 100.0 <= 0.1,
            "{name} {theirs} vs {ours}"
        );
    }
}

/// A simulated scene's bundle written to `dir`: the default scene of `seed`, `duration_s`
/// long, with a cloud of `cloud_points`, cameras and video scaled by `scale`; the simulation
/// (with its truth) and the bundle opened.
#[allow(dead_code)]
pub fn simulated_bundle(
    dir: &std::path::Path,
    seed: u64,
    duration_s: f64,
    cloud_points: usize,
    scale: f64,
) -> (roadtwin::sim::SimScene, roadtwin::scene::SceneBundle) {
    let cfg = roadtwin::sim::SimConfig {
        seed,
        duration_s,
        cloud_points,
        ..roadtwin::sim::SimConfig::default()
    }
    .scaled(scale);
    let (sim, views) = roadtwin::sim::simulate(&cfg).unwrap();
    roadtwin::sim::bundle::write_bundle(&sim, &views, dir, &|_, _, _| {}).unwrap();
    let bundle = roadtwin::scene::SceneBundle::open(dir).unwrap();
    (sim, bundle)
}
