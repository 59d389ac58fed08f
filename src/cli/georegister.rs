//! `roadtwin georegister SCENE`: the static stage.

use anyhow::Context;
use roadtwin::scene::SceneBundle;
use roadtwin::static_stage::pipeline::{run as run_static, write, StaticOptions};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(clap::Args)]
pub struct Args {
    /// The scene: a folder with a scene.toml, or the scene.toml itself.
    pub scene: PathBuf,
    /// Output folder [default: out/<scene>/]; files go to <out>/static/.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// GCP inlier threshold on the world residual, metres.
    #[arg(long, default_value_t = 0.25)]
    pub threshold_m: f64,
    /// Point budget of the viewer copy (cloud_viewer.ply).
    #[arg(long, default_value_t = 500_000)]
    pub viewer_points: usize,
    /// Height-field cell size, metres.
    #[arg(long, default_value_t = 1.0)]
    pub cell_m: f64,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    anyhow::ensure!(
        args.threshold_m.is_finite() && args.threshold_m > 0.0,
        "--threshold-m {} must be positive",
        args.threshold_m
    );
    anyhow::ensure!(
        args.cell_m.is_finite() && args.cell_m >= 0.05,
        "--cell-m {} must be at least 0.05",
        args.cell_m
    );
    anyhow::ensure!(
        args.viewer_points >= 1000,
        "--viewer-points {} must be at least 1000",
        args.viewer_points
    );
    let bundle = SceneBundle::open(&args.scene)
        .with_context(|| format!("opening scene {}", args.scene.display()))?;
    let mut opts = StaticOptions {
        viewer_points: args.viewer_points,
        ..StaticOptions::default()
    };
    opts.register.threshold_m = args.threshold_m;
    opts.ground.cell_m = args.cell_m;
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| super::default_out(&bundle.config.name));
    let result = run_static(&bundle, &opts)
        .with_context(|| format!("georegistering {}", bundle.dir.display()))?;
    let summary = write(&result, &bundle, &out, &opts)
        .with_context(|| format!("writing {}", out.join("static").display()))?;
    // `roadtwin run` with the same options reuses it.
    roadtwin::static_stage::cache::store(&result, &bundle, &out, &opts)?;
    print!("{summary}");
    Ok(ExitCode::SUCCESS)
}
