//! Command-line verbs, one file each. Raw arguments are resolved into validated configs here,
//! before the library sees them.

mod calibrate;
mod demo;
mod eval;
mod fit_scales;
mod georegister;
mod masks;
mod run;
mod simulate;
mod validate;

use clap::{Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "roadtwin",
    version,
    about = "Georegistered 3D digital twins of traffic scenes from roadside surveillance video",
    long_about = "Georegistered 3D digital twins of traffic scenes from roadside surveillance video.\n\n\
                  Start with `roadtwin demo`: it simulates a scene with exact ground truth and runs every stage on it."
)]
struct Cli {
    #[command(subcommand)]
    verb: Verb,
}

#[derive(Subcommand)]
enum Verb {
    /// Simulate a complete scene bundle with exact ground truth.
    #[command(
        after_help = "Example:\n  roadtwin simulate --out out/sim-a --seed 7 --preset highway --duration-s 10"
    )]
    Simulate(simulate::Args),
    /// Check a scene bundle (files, GCP names, observations per camera, image sizes) and summarise it.
    #[command(after_help = "Example:\n  roadtwin validate out/demo/bundle")]
    Validate(validate::Args),
    /// Register the site's point cloud to the world with GCPs and model its ground.
    #[command(after_help = "Example:\n  roadtwin georegister out/demo/bundle --out out/demo")]
    Georegister(georegister::Args),
    /// Calibrate each camera: ground homography, camera model, three vanishing points.
    #[command(
        after_help = "Example:\n  roadtwin calibrate out/demo/bundle --root out/demo\n  (writes out/demo/calib/<scene>/<camera>.toml, .report.json and .overlay.png)"
    )]
    Calibrate(calibrate::Args),
    /// Calibrate a camera from two vanishing points and a scale (BrnoCompSpeed style).
    #[command(
        after_help = "Example:\n  roadtwin calibrate-vps session0_center.json --width 1920 --height 1080 --out calib/brno/session0_center.toml"
    )]
    CalibrateVps(calibrate::VpArgs),
    /// Instance masks of road users per camera and frame (background model, ONNX model or mask files).
    #[command(
        after_help = "Examples:\n  roadtwin masks out/demo/bundle --root out/demo --debug-masks\n  roadtwin masks scene/ --source onnx --model yolo11n-seg.onnx --class-map tuktuk=car\n  (writes <root>/masks/<scene>/<camera>.json, COCO results with RLE masks, and .summary.json)"
    )]
    Masks(masks::Args),
    /// Fit the box stage's rectification scales per class from ground truth (into scene.toml).
    #[command(
        after_help = "Example:\n  roadtwin fit-scales out/demo/bundle --root out/demo\n  (needs [ground_truth] tracks and masks with the truth's track ids; writes [boxes.scales] into scene.toml)"
    )]
    FitScales(fit_scales::Args),
    /// Run the whole pipeline on a scene and write the twin: scene.rrd, scene.glb, tracks.csv, scenario.xosc.
    #[command(
        after_help = "Example:\n  roadtwin run out/demo/bundle --out out/demo\n  (static stage, calibration (read from <root>/calib/<scene>/ when there), masks, boxes, tracking; progress per camera)"
    )]
    Run(run::Args),
    /// A run's tracks.csv against the scene's ground truth: tracking, localization and size errors (the paper's Tables 4 and 5), speeds.
    #[command(
        after_help = "Examples:\n  roadtwin eval out/demo/bundle --out out/demo\n  roadtwin eval site/ --gt drone/U_video_cut.csv --clock-origin \"2022-10-07 17:52:13.500\" --time-offset auto\n  (writes <out>/eval/report.md, report.json and the plots: error_histograms.png, error_vs_distance.png, speeds.png, birds_eye.png)"
    )]
    Eval(eval::Args),
    /// Simulate the default scene into out/demo/ and run every stage on it.
    #[command(after_help = "Example:\n  roadtwin demo --out out/demo")]
    Demo(demo::Args),
}

/// Default output folder of a verb that writes: `out/<scene>/` under the current folder.
pub(crate) fn default_out(scene: &str) -> PathBuf {
    PathBuf::from("out").join(scene)
}

pub fn run() -> anyhow::Result<ExitCode> {
    let cli = Cli::parse();
    match cli.verb {
        Verb::Simulate(a) => simulate::run(a),
        Verb::Validate(a) => validate::run(a),
        Verb::Georegister(a) => georegister::run(a),
        Verb::Calibrate(a) => calibrate::run(a),
        Verb::CalibrateVps(a) => calibrate::run_vps(a),
        Verb::Masks(a) => masks::run(a),
        Verb::FitScales(a) => fit_scales::run(a),
        Verb::Run(a) => run::run(a),
        Verb::Eval(a) => eval::run(a),
        Verb::Demo(a) => demo::run(a),
    }
}
