//! `roadtwin fit-scales SCENE`: the rectification scales of the box stage fitted from ground
//! truth by least squares (Lu & Dai 2023 calibrated their Table 1 from field tests the same
//! way), written into the scene's `scene.toml` under `[boxes.scales]`.

use anyhow::{bail, Context};
use roadtwin::boxes::truth::{fit_scales, measure_bundle, GroundSource, HeadingSource, Truth};
use roadtwin::boxes::BoxOptions;
use roadtwin::calibration::pipeline::PipelineOptions;
use roadtwin::calibration::{load, Calibration, Origin, Policy};
use roadtwin::formats::gt_tracks;
use roadtwin::formats::scene_toml::{set_box_scales, ScalesEntry};
use roadtwin::scene::SceneBundle;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(clap::Args)]
pub struct Args {
    /// The scene: a folder with a scene.toml, or the scene.toml itself. It needs
    /// `[ground_truth] tracks` and, per camera, a masks file whose instances carry the truth's
    /// track ids.
    pub scene: PathBuf,
    /// Folder under which calib/<scene>/<camera>.toml is read (from `roadtwin calibrate`);
    /// cameras without one are calibrated from their GCPs.
    #[arg(long, default_value = ".")]
    pub root: PathBuf,
    /// Use every n-th frame.
    #[arg(long, default_value_t = 1)]
    pub step: u32,
    /// Only road users within this ground distance of the camera, metres.
    #[arg(long, default_value_t = 40.0)]
    pub max_range_m: f64,
    /// Fewest clean boxes for a class to be fitted (others keep their scales).
    #[arg(long, default_value_t = 10)]
    pub min_samples: usize,
    /// Print the fit without writing scene.toml.
    #[arg(long)]
    pub dry_run: bool,
}

fn calibration(
    bundle: &SceneBundle,
    root: &std::path::Path,
    cam: &str,
) -> anyhow::Result<Calibration> {
    let policy = Policy::SavedOrCalibrated(PipelineOptions {
        use_video: false,
        ..Default::default()
    });
    let loaded = load(bundle, root, cam, &policy).with_context(|| format!("camera {cam}"))?;
    match &loaded.origin {
        Origin::File(p) => println!("  {cam}: calibration from {}", p.display()),
        Origin::Calibrated => println!(
            "  {cam}: no calibration file (run `roadtwin calibrate`): calibrated from the GCPs"
        ),
    }
    Ok(loaded.calibration)
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let bundle = SceneBundle::open(&args.scene)?;
    let cfg = &bundle.config;
    let Some(tracks) = cfg.ground_truth.as_ref().and_then(|g| g.tracks.as_ref()) else {
        bail!(
            "{}: no [ground_truth] tracks: fit-scales needs ground-truth footprints",
            bundle.toml_path.display()
        );
    };
    let truth = Truth::new(&gt_tracks::read(&bundle.resolve(tracks))?);
    // Sizes are measured as constructed; the scales are what this command fits.
    let opts = BoxOptions::default().with_scene(cfg);
    let mut cals = Vec::new();
    for cam in &cfg.cameras {
        if cam.masks.is_none() {
            println!("  {}: no masks file in scene.toml: skipped", cam.name);
            cals.push(None);
        } else {
            cals.push(Some(calibration(&bundle, &args.root, &cam.name)?));
        }
    }
    let measured: Vec<_> = measure_bundle(
        &bundle,
        &cals.iter().map(Option::as_ref).collect::<Vec<_>>(),
        &truth,
        args.step,
        HeadingSource::Truth,
        0.0,
        GroundSource::Truth,
        &opts,
    )?
    .into_iter()
    .filter(|m| m.range_m <= args.max_range_m)
    .collect();
    for (ci, cam) in cfg.cameras.iter().enumerate() {
        println!(
            "  {}: {} road-user boxes within {} m matched to the truth",
            cam.name,
            measured.iter().filter(|m| m.camera == ci).count(),
            args.max_range_m
        );
    }
    let fitted = fit_scales(&measured, args.min_samples);
    if fitted.is_empty() {
        bail!(
            "no class has {} clean boxes matched to the truth: do the masks' track ids match the ground truth's?",
            args.min_samples
        );
    }
    println!(
        "class         samples  length  width   mean |error| length, width: constructed -> fitted"
    );
    let mut entries = BTreeMap::new();
    for f in &fitted {
        println!(
            "{:<13} {:>7}  {:>6.3} {:>6.3}   {:>5.1} % -> {:>4.1} %, {:>5.1} % -> {:>4.1} %",
            f.class.name(),
            f.samples,
            f.scales.length,
            f.scales.width,
            100.0 * f.rel_error_before[0],
            100.0 * f.rel_error_after[0],
            100.0 * f.rel_error_before[1],
            100.0 * f.rel_error_after[1]
        );
        entries.insert(
            f.class.name().to_string(),
            ScalesEntry {
                length: f.scales.length,
                width: f.scales.width,
            },
        );
    }
    if args.dry_run {
        println!("--dry-run: {} not changed", bundle.toml_path.display());
    } else {
        set_box_scales(&bundle.toml_path, &entries)?;
        println!(
            "wrote [boxes.scales] for {} classes into {}",
            entries.len(),
            bundle.toml_path.display()
        );
    }
    Ok(ExitCode::SUCCESS)
}
