//! `roadtwin simulate`: writes a scene bundle and its truth.

use anyhow::Context;
use indicatif::{MultiProgress, ProgressBar, ProgressStyle};
use roadtwin::sim::{self, bundle::BundleSummary, Preset, SimConfig};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(clap::Args)]
pub struct Args {
    /// Output folder of the bundle [default: out/sim-<preset>-<seed>/]
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Simulator settings as TOML (any field of SimConfig); flags below override it.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Seed of every random choice; the same seed writes the same bytes.
    #[arg(long)]
    pub seed: Option<u64>,
    #[arg(long, value_enum)]
    pub preset: Option<Preset>,
    /// Scene length, seconds.
    #[arg(long)]
    pub duration_s: Option<f64>,
    /// Image scale (1 = 1920x1080; 0.5 for quick looks).
    #[arg(long)]
    pub scale: Option<f64>,
    /// Radial distortion k1 of the cameras.
    #[arg(long)]
    pub distortion_k1: Option<f64>,
    /// Number of points in the cloud.
    #[arg(long)]
    pub cloud_points: Option<usize>,
    /// Sun elevation, degrees (10 for long shadows).
    #[arg(long)]
    pub sun_elevation_deg: Option<f64>,
    /// Traffic density multiplier.
    #[arg(long)]
    pub traffic_density: Option<f64>,
    /// No noise anywhere: observations are exact projections of the truth.
    #[arg(long)]
    pub noise_free: bool,
    /// The catalogue of bodies: `standard`, or `varied` (SUVs, vans, pickups, tankers,
    /// semi-trailers, coaches, bags, mirrors; not the shapes the box stage fits).
    #[arg(long, value_enum)]
    pub bodies: Option<roadtwin::sim::shapes::BodyFamily>,
}

impl Args {
    /// Resolves flags and the optional config file into one validated config.
    pub fn config(&self) -> anyhow::Result<SimConfig> {
        let mut cfg = match &self.config {
            Some(p) => {
                let text = std::fs::read_to_string(p)
                    .with_context(|| format!("reading {}", p.display()))?;
                toml::from_str::<SimConfig>(&text)
                    .with_context(|| format!("parsing simulator settings {}", p.display()))?
            }
            None => SimConfig::default(),
        };
        if let Some(v) = self.seed {
            cfg.seed = v;
        }
        if let Some(v) = self.preset {
            cfg.preset = v;
        }
        if let Some(v) = self.duration_s {
            cfg.duration_s = v;
        }
        if let Some(f) = self.scale {
            anyhow::ensure!(
                f.is_finite() && f > 0.0 && f <= 4.0,
                "--scale {f} must be in (0, 4]"
            );
            cfg = cfg.scaled(f);
        }
        if let Some(v) = self.distortion_k1 {
            cfg.distortion_k1 = v;
        }
        if let Some(v) = self.cloud_points {
            cfg.cloud_points = v;
        }
        if let Some(v) = self.sun_elevation_deg {
            cfg.sun_elevation_deg = v;
        }
        if let Some(v) = self.traffic_density {
            cfg.traffic_density = v;
        }
        if let Some(v) = self.bodies {
            cfg.bodies = v;
        }
        if self.noise_free {
            cfg = cfg.noise_free();
        }
        cfg.validate()?;
        Ok(cfg)
    }
}

/// Simulates and writes a bundle with progress bars; shared with `demo`.
pub fn simulate_into(cfg: &SimConfig, out: &Path) -> anyhow::Result<BundleSummary> {
    eprintln!(
        "simulating {} (seed {}, {:.1} s, {}x{}) into {}",
        cfg.preset.name(),
        cfg.seed,
        cfg.duration_s,
        cfg.width_px,
        cfg.height_px,
        out.display()
    );
    let (scene, views) = sim::simulate(cfg)?;
    let multi = MultiProgress::new();
    let style = ProgressStyle::with_template(
        "{prefix:>5} [{bar:40}] {pos}/{len} frames {per_sec} eta {eta}",
    )
    .expect("valid template")
    .progress_chars("=> ");
    let bars: Vec<ProgressBar> = scene
        .cameras
        .iter()
        .map(|c| {
            let b = multi.add(ProgressBar::new(c.frame_count as u64));
            b.set_style(style.clone());
            b.set_prefix(c.name.clone());
            b
        })
        .collect();
    let summary = sim::bundle::write_bundle(&scene, &views, out, &|ci, done, _| {
        bars[ci].set_position(done as u64)
    })
    .with_context(|| format!("writing the bundle into {}", out.display()))?;
    for b in &bars {
        b.finish();
    }
    Ok(summary)
}

pub fn print_summary(s: &BundleSummary, out: &Path) {
    println!("wrote scene bundle '{}' to {}", s.scene_name, out.display());
    println!(
        "  road users: {}, ground-truth rows: {}",
        s.road_users, s.gt_rows
    );
    println!(
        "  cloud: {} points, GCPs: {} (observations per camera: {:?})",
        s.cloud_points, s.gcps, s.gcp_observations
    );
    println!(
        "  frames per camera: {:?}, mask instances per camera: {:?}",
        s.frames_per_camera, s.mask_annotations
    );
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let cfg = args.config()?;
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| super::default_out(&cfg.scene_name()));
    let summary = simulate_into(&cfg, &out)?;
    print_summary(&summary, &out);
    Ok(ExitCode::SUCCESS)
}
