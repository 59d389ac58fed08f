//! `roadtwin calibrate SCENE` and `roadtwin calibrate-vps FILE`: camera calibration.

use anyhow::Context;
use roadtwin::calibration::brno::calibrate_from_vps;
use roadtwin::calibration::pipeline::{run as run_calibration, write, PipelineOptions};
use roadtwin::formats::{atomic, brno_json};
use roadtwin::scene::SceneBundle;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(clap::Args)]
pub struct Args {
    /// The scene: a folder with a scene.toml, or the scene.toml itself.
    pub scene: PathBuf,
    /// Calibrate only this camera.
    #[arg(long)]
    pub camera: Option<String>,
    /// Folder under which calib/<scene>/ is written.
    #[arg(long, default_value = ".")]
    pub root: PathBuf,
    /// Estimate the focal length from the GCPs even when an intrinsics file gives one (its
    /// principal point is kept).
    #[arg(long)]
    pub estimate_focal: bool,
    /// Dominant traffic direction for v1, degrees counter-clockwise from east [default: measured
    /// from the video].
    #[arg(long)]
    pub traffic_heading_deg: Option<f64>,
    /// Skip the video (no route-2 vanishing points; give --traffic-heading-deg).
    #[arg(long)]
    pub no_video: bool,
    /// RANSAC inlier threshold of the ground homography, pixels.
    #[arg(long, default_value_t = 3.0)]
    pub threshold_px: f64,
    /// Seed of RANSAC.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Frames of the video read for route 2.
    #[arg(long, default_value_t = 900)]
    pub max_frames: usize,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    anyhow::ensure!(
        args.threshold_px.is_finite() && args.threshold_px > 0.0,
        "--threshold-px {} must be positive",
        args.threshold_px
    );
    if let Some(h) = args.traffic_heading_deg {
        anyhow::ensure!(h.is_finite(), "--traffic-heading-deg {h} must be a number");
    }
    let bundle = SceneBundle::open(&args.scene)
        .with_context(|| format!("opening scene {}", args.scene.display()))?;
    let mut opts = PipelineOptions {
        estimate_focal: args.estimate_focal,
        traffic_heading_rad: args.traffic_heading_deg.map(f64::to_radians),
        use_video: !args.no_video,
        ..Default::default()
    };
    opts.calibration.ransac.threshold = args.threshold_px;
    opts.calibration.ransac.seed = args.seed;
    opts.video.seed = args.seed;
    opts.video.max_frames = args.max_frames;
    let results = run_calibration(&bundle, args.camera.as_deref(), &opts)
        .with_context(|| format!("calibrating the cameras of {}", bundle.dir.display()))?;
    let text = write(&results, &bundle.config.name, &args.root)
        .with_context(|| format!("writing {}", args.root.join("calib").display()))?;
    print!("{text}");
    Ok(ExitCode::SUCCESS)
}

#[derive(clap::Args)]
pub struct VpArgs {
    /// BrnoCompSpeed-style JSON: vp1, vp2, pp and scale (or known_distance).
    pub file: PathBuf,
    /// Output calibration TOML.
    #[arg(long)]
    pub out: PathBuf,
    /// Camera name written into the file [default: the output file's stem].
    #[arg(long)]
    pub name: Option<String>,
    /// Image width, pixels, when the file does not say.
    #[arg(long)]
    pub width: Option<u32>,
    /// Image height, pixels, when the file does not say.
    #[arg(long)]
    pub height: Option<u32>,
}

pub fn run_vps(args: VpArgs) -> anyhow::Result<ExitCode> {
    let size = match (args.width, args.height) {
        (Some(w), Some(h)) => Some((w, h)),
        (None, None) => None,
        _ => anyhow::bail!("give both --width and --height, or neither"),
    };
    let v = brno_json::read(&args.file, size)?;
    let name = args.name.clone().unwrap_or_else(|| {
        args.out
            .file_stem()
            .map(|s| s.to_string_lossy().to_string())
            .unwrap_or_else(|| "camera".into())
    });
    let c = calibrate_from_vps(&name, &v)
        .with_context(|| format!("calibrating from {}", args.file.display()))?;
    if let Some(dir) = args.out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let text = roadtwin::calibration::file::to_string(&c, "local");
    atomic::write_bytes(&args.out, text.as_bytes())?;
    println!(
        "{name}: focal {:.1} px from vp1 and vp2, camera height {:.3} m; wrote {}",
        c.camera.intrinsics.fx_px,
        c.camera_height_m,
        args.out.display()
    );
    Ok(ExitCode::SUCCESS)
}
