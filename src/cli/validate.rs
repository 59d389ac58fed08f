//! `roadtwin validate SCENE`.

use anyhow::Context;
use roadtwin::scene::{validate::validate, SceneBundle};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(clap::Args)]
pub struct Args {
    /// The scene: a folder with a scene.toml, or the scene.toml itself.
    pub scene: PathBuf,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let bundle = SceneBundle::open(&args.scene)
        .with_context(|| format!("opening scene {}", args.scene.display()))?;
    let report = validate(&bundle);
    print!("{}", report.to_text());
    Ok(if report.errors() == 0 {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}
