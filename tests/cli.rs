//! The command line as a user meets it: help with examples, simulate, validate, and clear errors
//! on broken bundles.
#![allow(clippy::unwrap_used)] // tests and benchmarks may panic on a failed step

use std::path::Path;
use std::process::Command;

fn roadtwin(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_roadtwin"))
        .args(args)
        .output()
        .expect("run roadtwin")
}

fn text(o: &std::process::Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

#[test]
fn every_verb_has_an_example() {
    for verb in [
        "simulate",
        "validate",
        "georegister",
        "calibrate",
        "calibrate-vps",
        "masks",
        "fit-scales",
        "run",
        "eval",
        "demo",
    ] {
        let o = roadtwin(&[verb, "--help"]);
        assert!(o.status.success());
        assert!(
            text(&o).contains("Example:\n  roadtwin ")
                || text(&o).contains("Examples:\n  roadtwin "),
            "{verb}: {}",
            text(&o)
        );
    }
}

fn simulate(dir: &Path) {
    let o = roadtwin(&[
        "simulate",
        "--out",
        dir.to_str().unwrap(),
        "--seed",
        "5",
        "--scale",
        "0.25",
        "--duration-s",
        "0.5",
        "--cloud-points",
        "5000",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(
        text(&o).contains("wrote scene bundle 'sim-intersection-5'"),
        "{}",
        text(&o)
    );
}

#[test]
fn simulate_then_validate_and_catch_broken_bundles() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("scene");
    simulate(&dir);
    let o = roadtwin(&["validate", dir.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o));
    let t = text(&o);
    assert!(
        t.contains("0 error(s)")
            && t.contains("camera cam1: 480x270")
            && t.contains("ground truth:"),
        "{t}"
    );

    // The static stage on it.
    let out = tmp.path().join("out");
    let o = roadtwin(&[
        "georegister",
        dir.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(
        text(&o).contains("GCP RMS (inliers)") && text(&o).contains("checking points (Table 3)"),
        "{}",
        text(&o)
    );
    for f in ["cloud_enu.ply", "cloud_viewer.ply", "georegistration.json"] {
        assert!(out.join("static").join(f).exists(), "{f}");
    }

    // Too few GCP observations for one camera.
    let gcp = dir.join("gcp_list.txt");
    let original = std::fs::read_to_string(&gcp).unwrap();
    let mut kept = 0;
    let pruned: String = original
        .lines()
        .filter(|l| {
            if l.contains(" cam2.png ") {
                kept += 1;
                kept <= 3
            } else {
                true
            }
        })
        .map(|l| format!("{l}\n"))
        .collect();
    std::fs::write(&gcp, pruned).unwrap();
    let o = roadtwin(&["validate", dir.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        text(&o).contains("camera cam2: 3 GCP observation(s) of image 'cam2.png'"),
        "{}",
        text(&o)
    );
    std::fs::write(&gcp, &original).unwrap();

    // Intrinsics for another image size, and a malformed GCP row.
    let k = dir.join("calib/cam1.toml");
    let kt = std::fs::read_to_string(&k).unwrap();
    std::fs::write(&k, kt.replace("width = 480", "width = 640")).unwrap();
    std::fs::write(&gcp, format!("{original}1 2 three 4 5 cam1.png gcpX\n")).unwrap();
    let o = roadtwin(&["validate", dir.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    let t = text(&o);
    assert!(
        t.contains("camera cam1: intrinsics are for 640x270 but the image is 480x270"),
        "{t}"
    );
    assert!(
        t.contains("geo_z = 'three' is not a number") && t.contains("gcp_list.txt"),
        "{t}"
    );

    // Not a bundle at all.
    let o = roadtwin(&["validate", tmp.path().to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).contains("no scene.toml here"), "{}", text(&o));
}

#[test]
fn bad_settings_are_rejected_before_anything_is_written() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("x");
    let o = roadtwin(&[
        "simulate",
        "--out",
        dir.to_str().unwrap(),
        "--duration-s=-1",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).contains("duration_s = -1"), "{}", text(&o));
    assert!(!dir.exists());
}

#[test]
fn run_refuses_a_missing_re_identification_model_before_writing() {
    let tmp = tempfile::tempdir().unwrap();
    let bundle = tmp.path().join("bundle");
    simulate(&bundle);
    let out = tmp.path().join("out");
    let model = tmp.path().join("osnet.onnx");
    let args = [
        "run",
        bundle.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--reid",
        model.to_str().unwrap(),
    ];
    let o = roadtwin(&args);
    assert!(!o.status.success());
    assert!(
        text(&o).contains("osnet.onnx: the re-identification model does not exist"),
        "{}",
        text(&o)
    );
    assert!(!out.exists());
    // Its settings need it.
    let o = roadtwin(&["run", bundle.to_str().unwrap(), "--reid-weight", "2"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).contains("--reid <MODEL.onnx>"), "{}", text(&o));
}

/// A calibration file that exists but does not parse stops the run with an error naming it;
/// it is neither recomputed nor overwritten.
#[test]
fn run_names_a_broken_calibration_file_and_leaves_it_alone() {
    let tmp = tempfile::tempdir().unwrap();
    let bundle = tmp.path().join("bundle");
    simulate(&bundle);
    let root = tmp.path().join("root");
    let calib = root.join("calib").join("sim-intersection-5");
    std::fs::create_dir_all(&calib).unwrap();
    let broken = calib.join("cam1.toml");
    std::fs::write(&broken, "camera = \"cam1\"\nwidth = \"wide\"\n").unwrap();
    let out = tmp.path().join("out");
    let o = roadtwin(&[
        "run",
        bundle.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--root",
        root.to_str().unwrap(),
        "--max-frames",
        "1",
        "--no-rrd",
    ]);
    assert!(!o.status.success(), "{}", text(&o));
    assert!(text(&o).contains(broken.to_str().unwrap()), "{}", text(&o));
    assert_eq!(
        std::fs::read_to_string(&broken).unwrap(),
        "camera = \"cam1\"\nwidth = \"wide\"\n"
    );
    assert!(!out.join("tracks.csv").exists());
}

#[test]
fn masks_from_the_background_model_and_from_files() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("scene");
    simulate(&dir);
    let root = tmp.path().join("out");
    let (d, r) = (dir.to_str().unwrap(), root.to_str().unwrap());
    // The background model, with the overlay video; no calibration yet, so it says so.
    let o = roadtwin(&["masks", d, "--root", r, "--camera", "cam1", "--debug-masks"]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("no calibration found"), "{}", text(&o));
    let out = root.join("masks/sim-intersection-5");
    for f in ["cam1.json", "cam1.summary.json", "cam1.debug.avi"] {
        assert!(out.join(f).exists(), "{f} missing");
    }
    // The bundle's own mask files, through the same writer.
    let o = roadtwin(&["masks", d, "--root", r, "--source", "coco"]);
    assert!(o.status.success(), "{}", text(&o));
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("cam2.summary.json")).unwrap())
            .unwrap();
    assert!(summary["summary"]["instances"].as_u64().unwrap() > 0);
    // A region of interest per camera: the left half only.
    for cam in ["cam1", "cam2"] {
        let img = image::GrayImage::from_fn(480, 270, |x, _| {
            image::Luma([if x < 240 { 255 } else { 0 }])
        });
        img.save(dir.join(format!("roi-{cam}.png"))).unwrap();
    }
    let o = roadtwin(&[
        "masks",
        d,
        "--root",
        r,
        "--source",
        "coco",
        "--roi",
        "roi-{camera}.png",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let kept: Vec<serde_json::Value> =
        serde_json::from_str(&std::fs::read_to_string(out.join("cam1.json")).unwrap()).unwrap();
    assert!(kept.iter().all(|a| a["bbox"][0].as_f64().unwrap() < 240.0));
    // Clear errors, and nothing already written is touched.
    let before = std::fs::read(out.join("cam1.json")).unwrap();
    for (args, needle) in [
        (vec!["--source", "onnx"], "needs --model"),
        (vec!["--camera", "nope"], "no camera named 'nope'"),
        (vec!["--scale", "double"], "expected full, half or quarter"),
        (vec!["--class-map", "van"], "expected NAME=CLASS"),
        (
            vec!["--source", "coco", "--file", "/nonexistent/m.json"],
            "/nonexistent/m.json",
        ),
    ] {
        let mut a = vec!["masks", d, "--root", r];
        a.extend(args);
        let o = roadtwin(&a);
        assert!(!o.status.success(), "{a:?} should fail");
        assert!(text(&o).contains(needle), "{a:?}: {}", text(&o));
    }
    assert_eq!(std::fs::read(out.join("cam1.json")).unwrap(), before);
}

#[test]
fn fit_scales_writes_the_scene_config_and_needs_ground_truth() {
    let dir = std::env::temp_dir().join(format!("roadtwin-cli-fit-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    simulate(&dir);
    let d = dir.to_str().unwrap();
    let root = dir.join("out");
    let o = roadtwin(&[
        "fit-scales",
        d,
        "--root",
        root.to_str().unwrap(),
        "--min-samples",
        "2",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("wrote [boxes.scales]"), "{}", text(&o));
    let toml = std::fs::read_to_string(dir.join("scene.toml")).unwrap();
    assert!(
        toml.starts_with("# Simulated by roadtwin"),
        "comments kept: {toml}"
    );
    let cfg = roadtwin::formats::scene_toml::parse(&toml, &dir.join("scene.toml")).unwrap();
    let scales = cfg.boxes.unwrap().scales;
    assert!(!scales.is_empty());
    for s in scales.values() {
        assert!(
            (0.7..1.5).contains(&s.length) && (0.7..1.5).contains(&s.width),
            "{s:?}"
        );
    }
    let o = roadtwin(&["validate", d]);
    assert!(o.status.success(), "{}", text(&o));
    // Without ground truth: a clear error, scene.toml untouched.
    let no_gt = toml.replace("[ground_truth]\ntracks = \"gt/uav_tracks.csv\"\n", "");
    std::fs::write(dir.join("scene.toml"), &no_gt).unwrap();
    let o = roadtwin(&["fit-scales", d, "--root", root.to_str().unwrap()]);
    assert!(!o.status.success());
    assert!(
        text(&o).contains("no [ground_truth] tracks"),
        "{}",
        text(&o)
    );
    assert_eq!(
        std::fs::read_to_string(dir.join("scene.toml")).unwrap(),
        no_gt
    );
    let _ = std::fs::remove_dir_all(&dir);
}
