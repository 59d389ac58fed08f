//! `roadtwin demo`: simulates the default scene and runs every stage on it, ending with
//! `roadtwin run`'s twin (scene.rrd, scene.glb, tracks.csv, scenario.xosc).

use roadtwin::scene::{validate::validate, SceneBundle};
use roadtwin::sim::SimConfig;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(clap::Args)]
pub struct Args {
    /// Output folder: the bundle goes to <out>/bundle/, stage outputs beside it.
    #[arg(long, default_value = "out/demo")]
    pub out: PathBuf,
    /// Scene length, seconds.
    #[arg(long, default_value_t = SimConfig::default().duration_s)]
    pub duration_s: f64,
    /// Image scale (1 = 1920x1080).
    #[arg(long, default_value_t = 1.0)]
    pub scale: f64,
    #[arg(long, default_value_t = SimConfig::default().seed)]
    pub seed: u64,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    anyhow::ensure!(
        args.scale.is_finite() && args.scale > 0.0 && args.scale <= 4.0,
        "--scale {} must be in (0, 4]",
        args.scale
    );
    let mut cfg = SimConfig {
        seed: args.seed,
        duration_s: args.duration_s,
        ..SimConfig::default()
    }
    .scaled(args.scale);
    if args.scale == 1.0 {
        cfg.width_px = 1920;
        cfg.height_px = 1080;
    }
    cfg.validate()?;
    let bundle_dir = args.out.join("bundle");
    println!("[1/6] simulate: the default scene with exact ground truth");
    let summary = super::simulate::simulate_into(&cfg, &bundle_dir)?;
    super::simulate::print_summary(&summary, &bundle_dir);
    println!("[2/6] validate: {}", bundle_dir.display());
    let bundle = SceneBundle::open(&bundle_dir)?;
    let report = validate(&bundle);
    print!("{}", report.to_text());
    if report.errors() > 0 {
        return Ok(ExitCode::from(1));
    }
    println!("[3/6] georegister: the static stage");
    let opts = roadtwin::static_stage::pipeline::StaticOptions::default();
    let result = roadtwin::static_stage::pipeline::run(&bundle, &opts)?;
    print!(
        "{}",
        roadtwin::static_stage::pipeline::write(&result, &bundle, &args.out, &opts)?
    );
    roadtwin::static_stage::cache::store(&result, &bundle, &args.out, &opts)?;
    println!("[4/6] calibrate: ground homography, camera model, vanishing points (GCPs and video)");
    let cal = roadtwin::calibration::pipeline::run(&bundle, None, &Default::default())?;
    print!(
        "{}",
        roadtwin::calibration::pipeline::write(&cal, &bundle.config.name, &args.out)?
    );
    println!(
        "[5/6] masks: road users in every frame by the background model (calibrated area prior)"
    );
    let masks = roadtwin::masks::pipeline::run_bundle(
        &bundle,
        None,
        &roadtwin::masks::pipeline::BundleOptions {
            source: roadtwin::masks::pipeline::SourceSpec::Background(Default::default()),
            filter: Default::default(),
            roi: None,
            run: Default::default(),
            calibration: None,
            seed_from_reference: true,
            debug_video: true,
        },
        &args.out,
    )?;
    for m in &masks {
        println!("  {}", m.summary_line());
    }
    println!("[6/6] run: static stage, masks, boxes, tracking and the twin's outputs");
    let twin = super::run::run_scene(
        &bundle,
        &args.out,
        &args.out,
        &roadtwin::twin::TwinOptions::default(),
        true,
    )?;
    print!("{}", twin.to_text());
    let frames: Vec<u32> = twin.cameras.iter().map(|c| c.frames).collect();
    println!();
    let ev = super::eval::evaluate_and_report(
        &bundle,
        &args.out,
        &args.out,
        &frames,
        &roadtwin::eval::twin::EvalOptions::default(),
    )?;
    roadtwin::formats::atomic::write_bytes(
        &args.out.join("accuracy.json"),
        serde_json::to_string_pretty(&ev.accuracy)
            .expect("json")
            .as_bytes(),
    )?;
    println!();
    println!("Done. Open the results:");
    println!(
        "  videos:       {}/cam1.avi, cam2.avi (any video player, e.g. `ffplay` or VLC)",
        bundle_dir.display()
    );
    println!(
        "  masks:        {}/masks/cam1.json (exact, COCO results with RLE); {}/masks/{}/cam1.json and cam1.debug.avi (the background model's, and its overlay video)",
        bundle_dir.display(),
        args.out.display(),
        bundle.config.name
    );
    println!(
        "  point cloud:  {}/static/cloud_enu.ply and cloud_viewer.ply, georegistered in local ENU (CloudCompare, MeshLab)",
        args.out.display()
    );
    println!(
        "  registration: {}/static/georegistration.json (transform, GCP residuals, ground model, Table 3)",
        args.out.display()
    );
    println!(
        "  calibration:  {}/calib/{}/cam1.toml, .report.json, .overlay.png (GCPs, grid, horizon, vanishing lines)",
        args.out.display(),
        bundle.config.name
    );
    println!(
        "  ground truth: {}/gt/uav_tracks.csv and truth.json",
        bundle_dir.display()
    );
    super::run::print_outputs(&args.out, false);
    println!(
        "  accuracy.json      the accuracy table above (tracks.csv against the simulator's truth)"
    );
    println!(
        "  eval/              report.md (the table, the plots, each metric's definition), report.json, error_histograms.png, error_vs_distance.png, speeds.png, birds_eye.png (any image viewer)"
    );
    Ok(ExitCode::SUCCESS)
}
