//! `roadtwin eval SCENE`: a run's `tracks.csv` against the scene's ground truth (the headline
//! table: tracking, the paper's Tables 4 and 5, 1-second speeds), written to
//! `<out>/eval/report.md` and `report.json`.

use anyhow::Context;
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
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let bundle = SceneBundle::open(&args.scene)
        .with_context(|| format!("opening scene {}", args.scene.display()))?;
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| super::default_out(&bundle.config.name));
    let root = args.root.clone().unwrap_or_else(|| out.clone());
    let run_json = out.join("run.json");
    let run: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&run_json).with_context(|| {
            format!("reading {} (run `roadtwin run` first)", run_json.display())
        })?)
        .with_context(|| format!("parsing {}", run_json.display()))?;
    // Frames per camera, by name, as the run processed them.
    let frames: Vec<u32> = bundle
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
        .collect();
    let acc = roadtwin::eval::twin::evaluate_bundle(
        &bundle,
        &root,
        &out,
        &frames,
        &roadtwin::tracking::TrackerOptions::default(),
    )
    .with_context(|| format!("evaluating {}", out.join("tracks.csv").display()))?;
    let text = acc.to_text();
    let dir = out.join("eval");
    roadtwin::formats::atomic::write_bytes(
        &dir.join("report.json"),
        serde_json::to_string_pretty(&acc).expect("json").as_bytes(),
    )?;
    roadtwin::formats::atomic::write_bytes(
        &dir.join("report.md"),
        format!(
            "# {}: the twin against its ground truth\n\n```text\n{text}```\n",
            bundle.config.name
        )
        .as_bytes(),
    )?;
    print!("{text}");
    println!("wrote {}/report.md and report.json", dir.display());
    Ok(ExitCode::SUCCESS)
}
