//! `roadtwin run SCENE`: the whole pipeline (static stage, calibration, masks, boxes,
//! tracking) and every output (`scene.rrd`, `scene.glb`, `tracks.csv`, `tracks_summary.csv`,
//! `tracks.geojson`, `scenario.xosc`, `run.json`) in `out/<scene>/`.

use anyhow::Context;
use indicatif::{MultiProgress, ProgressBar, ProgressStyle};
use roadtwin::export::rrd::RrdOptions;
use roadtwin::scene::SceneBundle;
use roadtwin::tracking::kinematics::Smoothing;
use roadtwin::twin::{TwinOptions, TwinSummary};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(clap::Args)]
pub struct Args {
    /// The scene: a folder with a scene.toml, or the scene.toml itself.
    pub scene: PathBuf,
    /// Output folder [default: out/<scene>].
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Folder under which calib/<scene>/ is read (or written when missing) [default: the output folder].
    #[arg(long)]
    pub root: Option<PathBuf>,
    /// Only this camera (repeatable; default every camera of the scene).
    #[arg(long)]
    pub camera: Vec<String>,
    #[command(flatten)]
    pub source: super::masks::SourceArgs,
    /// Do not start the background model from the camera's reference image.
    #[arg(long)]
    pub no_seed: bool,
    /// Stop each camera after this many frames.
    #[arg(long)]
    pub max_frames: Option<u32>,
    /// Leave the site's structures out of the box stage: silhouettes that poles and signs
    /// (the cloud's points above the ground) cut are then taken whole.
    #[arg(long)]
    pub no_scenery: bool,
    /// Trajectories as a live system has them (the causal filter) instead of smoothed.
    #[arg(long)]
    pub causal: bool,
    /// Do not write scene.rrd.
    #[arg(long)]
    pub no_rrd: bool,
    /// Spawn a Rerun viewer (`rerun` on PATH, rerun-sdk 0.36.3) and stream to it as well.
    #[arg(long)]
    pub spawn: bool,
    /// Stream to a running Rerun viewer as well, e.g. rerun+http://127.0.0.1:9876/proxy.
    #[arg(long)]
    pub connect: Option<String>,
    /// Camera frames in scene.rrd at this fraction of their size (0: none).
    #[arg(long, default_value_t = 0.25)]
    pub rrd_image_scale: f64,
    /// At most this many cloud points in scene.glb and scene.rrd.
    #[arg(long, default_value_t = 500_000)]
    pub points: usize,
    /// A re-identification model (ONNX, [N, 3, H, W] RGB crops normalised as torchreid's,
    /// e.g. an OSNet export): its embeddings of each road user's crop gate and weigh the
    /// tracker's association (off without it).
    #[arg(long, value_name = "MODEL.onnx")]
    pub reid: Option<PathBuf>,
    /// With --reid: pairs farther apart than this cosine distance are never associated.
    #[arg(long, default_value_t = 0.4, requires = "reid")]
    pub reid_max_distance: f64,
    /// With --reid: weight of the cosine distance in the association cost.
    #[arg(long, default_value_t = 1.0, requires = "reid")]
    pub reid_weight: f64,
    /// Fit each class's default body only, without choosing a body type per road user
    /// (sedans, box trucks, city buses), for comparison.
    #[arg(long)]
    pub one_body_per_class: bool,
    /// No progress bars.
    #[arg(long)]
    pub quiet: bool,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let mut bundle = SceneBundle::open(&args.scene)
        .with_context(|| format!("opening scene {}", args.scene.display()))?;
    if !args.camera.is_empty() {
        let names: Vec<String> = bundle
            .config
            .cameras
            .iter()
            .map(|c| c.name.clone())
            .collect();
        for n in &args.camera {
            anyhow::ensure!(
                names.contains(n),
                "no camera named '{n}' in the scene (cameras: {})",
                names.join(", ")
            );
        }
        bundle
            .config
            .cameras
            .retain(|c| args.camera.contains(&c.name));
    }
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| super::default_out(&bundle.config.name));
    let root = args.root.clone().unwrap_or_else(|| out.clone());
    anyhow::ensure!(
        args.rrd_image_scale.is_finite() && (0.0..=1.0).contains(&args.rrd_image_scale),
        "--rrd-image-scale {} must be in [0, 1]",
        args.rrd_image_scale
    );
    anyhow::ensure!(args.points > 0, "--points must be positive");
    anyhow::ensure!(
        args.reid_max_distance.is_finite() && (0.0..=2.0).contains(&args.reid_max_distance),
        "--reid-max-distance {} must be a cosine distance, in [0, 2]",
        args.reid_max_distance
    );
    anyhow::ensure!(
        args.reid_weight.is_finite() && args.reid_weight >= 0.0,
        "--reid-weight {} must be at least 0",
        args.reid_weight
    );
    if let Some(p) = &args.reid {
        anyhow::ensure!(
            p.is_file(),
            "--reid {}: the re-identification model does not exist",
            p.display()
        );
    }
    let mut tracker = roadtwin::tracking::TrackerOptions::default();
    if args.reid.is_some() {
        tracker.appearance = Some(roadtwin::tracking::appearance::AppearanceOptions {
            weight: args.reid_weight,
            max_distance: args.reid_max_distance,
            ..Default::default()
        });
    }
    let opts = TwinOptions {
        masks: args.source.spec()?,
        seed_from_reference: !args.no_seed,
        scenery: !args.no_scenery,
        one_body_per_class: args.one_body_per_class,
        tracker,
        reid: args.reid.clone().map(|p| (p, Default::default())),
        max_frames: args.max_frames,
        smoothing: if args.causal {
            Smoothing::Causal
        } else {
            Smoothing::Rts
        },
        rrd: (!args.no_rrd || args.spawn || args.connect.is_some()).then(|| RrdOptions {
            spawn: args.spawn,
            connect: args.connect.clone(),
            image_scale: args.rrd_image_scale,
            point_budget: args.points,
            ..Default::default()
        }),
        glb: roadtwin::export::glb::GlbOptions {
            point_budget: args.points,
            ..Default::default()
        },
        ..Default::default()
    };
    let summary = run_scene(&bundle, &root, &out, &opts, !args.quiet)?;
    print!("{}", summary.to_text());
    print_outputs(&out, args.no_rrd);
    Ok(ExitCode::SUCCESS)
}

/// Runs the pipeline with a progress bar per camera (when `progress`).
pub fn run_scene(
    bundle: &SceneBundle,
    root: &Path,
    out: &Path,
    opts: &TwinOptions,
    progress: bool,
) -> anyhow::Result<TwinSummary> {
    let multi = MultiProgress::new();
    if !progress {
        multi.set_draw_target(indicatif::ProgressDrawTarget::hidden());
    }
    let style = ProgressStyle::with_template(
        "  {prefix:>8} [{bar:40}] {pos}/{len} frames  {per_sec}  eta {eta}",
    )
    .expect("template")
    .progress_chars("=> ");
    let bars: Vec<ProgressBar> = bundle
        .config
        .cameras
        .iter()
        .map(|c| {
            let n = roadtwin::formats::video::VideoSource::open(&bundle.resolve(&c.video))
                .map(|v| v.info.frame_count)
                .unwrap_or(0);
            let n = opts.max_frames.map_or(n, |m| n.min(m as u64));
            let b = multi.add(ProgressBar::new(n));
            b.set_style(style.clone());
            b.set_prefix(c.name.clone());
            b
        })
        .collect();
    let summary = roadtwin::twin::run(bundle, root, out, opts, &mut |c, f| {
        bars[c].set_position(f as u64)
    })
    .with_context(|| format!("running {}", bundle.dir.display()))?;
    for b in bars {
        b.finish();
    }
    Ok(summary)
}

/// How to open each output.
pub fn print_outputs(out: &Path, no_rrd: bool) {
    let d = out.display();
    println!("Outputs in {d}/:");
    if !no_rrd {
        println!(
            "  scene.rrd          Rerun recording: `pip install rerun-sdk==0.36.3 && rerun {d}/scene.rrd` (3D view, camera views, map view)"
        );
    }
    println!("  scene.glb          glTF 2.0 binary with the cloud and the animated road users (checked with the Khronos glTF Validator and trimesh; open it in a glTF 2.0 viewer)");
    println!("  tracks.csv         one row per road user per camera frame (scene CRS, WGS 84); tracks_summary.csv one per road user");
    println!("  tracks.geojson     WGS 84 LineStrings for GIS (QGIS: drag and drop)");
    println!("  scenario.xosc      OpenSCENARIO 1.2 replay, valid against ASAM's XSD (e.g. esmini: `esmini --window 60 60 800 400 --osc {d}/scenario.xosc`; not run here)");
    println!("  static/            the georegistered cloud and the ground model; run.json, this run's figures");
}
