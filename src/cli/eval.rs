//! `roadtwin eval SCENE`: a run's `tracks.csv` against ground truth (the bundle's, or a UAV
//! table with `--gt`): the headline table (tracking, detection, the paper's Tables 3, 4 and 5,
//! 1-second speeds, error against distance), written with the plots to `<out>/eval/`.

use anyhow::Context;
use roadtwin::eval::twin::{EvalOptions, TimeOffset};
use roadtwin::scene::SceneBundle;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(clap::Args)]
pub struct Args {
    /// The scene: a folder with a scene.toml, or the scene.toml itself.
    pub scene: PathBuf,
    /// The run's output folder (with tracks.csv and run.json) [default: out/<scene>].
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Folder under which calib/<scene>/ is read [default: the output folder].
    #[arg(long)]
    pub root: Option<PathBuf>,
    /// Ground truth instead of the bundle's: a CSV in the bundle's layout
    /// (time_s,id,class,x1,y1,...,z,height_m) or a geo-trax drone table (Vehicle_ID, Timestamp,
    /// Latitude, Longitude, ...; lat/lon converted through the scene's CRS).
    #[arg(long, value_name = "FILE")]
    pub gt: Option<PathBuf>,
    /// For a geo-trax table: the drone's timestamp at scene time 0, "YYYY-MM-DD HH:MM:SS.fff"
    /// [default: the table's first timestamp].
    #[arg(long, value_name = "TIMESTAMP")]
    pub clock_origin: Option<String>,
    /// Seconds added to the truth's times, or "auto" to estimate the offset (reported).
    #[arg(long, default_value = "0", value_name = "SECONDS|auto")]
    pub time_offset: String,
    /// The window searched by --time-offset auto, +- seconds.
    #[arg(long, default_value_t = 1.0)]
    pub offset_window_s: f64,
    /// Distance within which a track matches a road user, m.
    #[arg(long, default_value_t = 2.0)]
    pub max_distance_m: f64,
}

/// `--time-offset`'s value.
pub fn time_offset(text: &str, window_s: f64) -> anyhow::Result<TimeOffset> {
    if text == "auto" {
        anyhow::ensure!(
            window_s > 0.0 && window_s <= 60.0,
            "--offset-window-s {window_s} must be in (0, 60]"
        );
        return Ok(TimeOffset::Estimate { window_s });
    }
    let v: f64 = text
        .parse()
        .ok()
        .filter(|v: &f64| v.is_finite())
        .with_context(|| {
            format!("--time-offset '{text}' is neither a number of seconds nor 'auto'")
        })?;
    Ok(TimeOffset::Fixed(v))
}

/// Frames per camera, by name, as a run processed them (its run.json).
pub fn run_frames(bundle: &SceneBundle, out: &std::path::Path) -> anyhow::Result<Vec<u32>> {
    let run_json = out.join("run.json");
    let run: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&run_json).with_context(|| {
            format!("reading {} (run `roadtwin run` first)", run_json.display())
        })?)
        .with_context(|| format!("parsing {}", run_json.display()))?;
    Ok(bundle
        .config
        .cameras
        .iter()
        .map(|c| {
            run["cameras"]
                .as_array()
                .and_then(|a| a.iter().find(|x| x["camera"] == c.name.as_str()))
                .and_then(|x| x["frames"].as_u64())
                .unwrap_or(0) as u32
        })
        .collect())
}

/// Evaluates, writes `<out>/eval/` and prints the table and the files.
pub fn evaluate_and_report(
    bundle: &SceneBundle,
    root: &std::path::Path,
    out: &std::path::Path,
    frames: &[u32],
    opts: &EvalOptions,
) -> anyhow::Result<roadtwin::eval::twin::Evaluation> {
    anyhow::ensure!(
        opts.max_distance_m > 0.0 && opts.max_distance_m.is_finite(),
        "--max-distance-m {} must be positive",
        opts.max_distance_m
    );
    let ev = roadtwin::eval::twin::evaluate_bundle(bundle, root, out, frames, opts)
        .with_context(|| format!("evaluating {}", out.join("tracks.csv").display()))?;
    let dir = out.join("eval");
    let cloud = roadtwin::eval::report::cloud_on_ground(out, 30_000);
    let files = roadtwin::eval::report::write(&dir, &bundle.config.name, &ev, &cloud)
        .with_context(|| format!("writing {}", dir.display()))?;
    print!("{}", ev.accuracy.to_text());
    println!(
        "wrote {}",
        files
            .iter()
            .map(|f| f.display().to_string())
            .collect::<Vec<_>>()
            .join(", ")
    );
    Ok(ev)
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let bundle = SceneBundle::open(&args.scene)
        .with_context(|| format!("opening scene {}", args.scene.display()))?;
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| super::default_out(&bundle.config.name));
    let root = args.root.clone().unwrap_or_else(|| out.clone());
    let frames = run_frames(&bundle, &out)?;
    let opts = EvalOptions {
        gt: args.gt.clone(),
        clock_origin: args.clock_origin.clone(),
        time_offset: time_offset(&args.time_offset, args.offset_window_s)?,
        max_distance_m: args.max_distance_m,
        ..Default::default()
    };
    evaluate_and_report(&bundle, &root, &out, &frames, &opts)?;
    Ok(ExitCode::SUCCESS)
}
