//! `roadtwin masks SCENE`: instance masks of road users per camera and frame.

use anyhow::Context;
use roadtwin::masks::background::{BackgroundOptions, ProcessingScale};
use roadtwin::masks::files::IdEncoding;
use roadtwin::masks::onnx::YoloOptions;
use roadtwin::masks::pipeline::{run_bundle, BundleOptions, RunOptions, SourceSpec};
use roadtwin::masks::{ClassMap, InstanceFilter};
use roadtwin::scene::SceneBundle;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Source {
    /// Background model (MOG2): no model needed.
    Background,
    /// A YOLOv8/YOLO11 segmentation (or detection) ONNX export (--model).
    Onnx,
    /// A YOLO detector's classes and boxes with the background model's silhouettes (--model).
    Detector,
    /// COCO results JSON (--file, default: the camera's masks file in scene.toml).
    Coco,
    /// PNG instance-id maps (--file with %06d for the frame and {camera} for the camera).
    Ids,
}

/// Where the masks come from: shared by `masks` and `run`.
#[derive(clap::Args)]
pub struct SourceArgs {
    /// Where the masks come from.
    #[arg(long, value_enum, default_value_t = Source::Background)]
    pub source: Source,
    /// ONNX model for --source onnx / detector.
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Mask file (coco) or id-map pattern (ids).
    #[arg(long)]
    pub file: Option<PathBuf>,
    /// Id-map values are KITTI MOTS's class*1000+instance (--source ids).
    #[arg(long)]
    pub mots: bool,
    /// Background-model processing resolution: full, half or quarter.
    #[arg(long, default_value = "half")]
    pub scale: String,
    /// Background model: keep blobs of road users that overlap in the image whole instead of
    /// splitting them by the silhouettes of class-sized boxes (faster; queues stay one blob).
    #[arg(long)]
    pub no_overlap_split: bool,
    /// Background model: keep the masks' edges as the processing resolution gives them
    /// instead of deciding them again at full resolution (then `roadtwin run` decodes
    /// Motion-JPEG at half size: faster, outlines a pixel too fat).
    #[arg(long)]
    pub no_edge_refinement: bool,
    /// Background model: keep the boundaries between the parts of a split blob where the
    /// road users' shapes put them instead of deciding them again by the parts' colours
    /// (slightly faster; the masks' outlines a little worse, the tracks as good).
    #[arg(long)]
    pub no_colour_boundaries: bool,
    /// Model confidence threshold.
    #[arg(long, default_value_t = 0.25)]
    pub conf: f32,
    /// Model NMS IoU threshold.
    #[arg(long, default_value_t = 0.7)]
    pub iou: f32,
    /// Run the model on the CPU even when ONNX Runtime has the CUDA execution provider.
    #[arg(long)]
    pub cpu: bool,
    /// Map a model's or a file's label to a road-user class: NAME=CLASS (or NAME=ignore); repeatable.
    #[arg(long = "class-map")]
    pub class_map: Vec<String>,
}

impl SourceArgs {
    /// The validated source.
    pub fn spec(&self) -> anyhow::Result<SourceSpec> {
        let scale = ProcessingScale::parse(&self.scale)?;
        let mut classes = ClassMap::default();
        for m in &self.class_map {
            classes.add(m)?;
        }
        anyhow::ensure!(
            (0.0..=1.0).contains(&self.conf) && (0.0..=1.0).contains(&self.iou),
            "--conf {} and --iou {} must be in [0, 1]",
            self.conf,
            self.iou
        );
        let yolo = YoloOptions {
            conf_threshold: self.conf,
            iou_threshold: self.iou,
            classes: classes.clone(),
            cuda: !self.cpu,
            ..Default::default()
        };
        let background = BackgroundOptions {
            scale,
            decompose_blobs: !self.no_overlap_split,
            refine_edges: !self.no_edge_refinement,
            colour_boundaries: !self.no_colour_boundaries,
            ..Default::default()
        };
        let need_model = || {
            self.model.clone().ok_or_else(|| {
                anyhow::anyhow!("--source {:?} needs --model MODEL.onnx", self.source)
            })
        };
        Ok(match self.source {
            Source::Background => SourceSpec::Background(background),
            Source::Onnx => SourceSpec::Onnx {
                model: need_model()?,
                options: yolo,
            },
            Source::Detector => SourceSpec::DetectorWithBackground {
                model: need_model()?,
                options: yolo,
                background,
            },
            Source::Coco => SourceSpec::Coco {
                file: self.file.clone(),
                classes,
            },
            Source::Ids => SourceSpec::IdMaps {
                pattern: self
                    .file
                    .as_ref()
                    .ok_or_else(|| {
                        anyhow::anyhow!("--source ids needs --file 'dir/{{camera}}/%06d.png'")
                    })?
                    .to_string_lossy()
                    .to_string(),
                encoding: if self.mots {
                    IdEncoding::Mots
                } else {
                    IdEncoding::Plain
                },
            },
        })
    }
}

#[derive(clap::Args)]
pub struct Args {
    /// The scene: a folder with a scene.toml, or the scene.toml itself.
    pub scene: PathBuf,
    /// Only this camera.
    #[arg(long)]
    pub camera: Option<String>,
    #[command(flatten)]
    pub source: SourceArgs,
    /// Folder under which masks/<scene>/ is written (and calib/<scene>/ is read).
    #[arg(long, default_value = ".")]
    pub root: PathBuf,
    /// Calibration TOML for the area prior [default: <root>/calib/<scene>/<camera>.toml when it exists].
    #[arg(long)]
    pub calib: Option<PathBuf>,
    /// Do not start the background model from the camera's reference image.
    #[arg(long)]
    pub no_seed: bool,
    /// Region of interest PNG, the frame's size: zero pixels are ignored; {camera} in the path
    /// stands for the camera's name (relative to the scene folder).
    #[arg(long)]
    pub roi: Option<String>,
    /// Smallest instance, pixels.
    #[arg(long, default_value_t = 0)]
    pub min_area_px: u64,
    /// Largest instance, pixels.
    #[arg(long)]
    pub max_area_px: Option<u64>,
    /// Stop after this many frames.
    #[arg(long)]
    pub max_frames: Option<u32>,
    /// Write an overlay video of the masks on the frames (<camera>.debug.avi beside the masks).
    #[arg(long)]
    pub debug_masks: bool,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let bundle = SceneBundle::open(&args.scene)
        .with_context(|| format!("opening scene {}", args.scene.display()))?;
    let source = args.source.spec()?;
    let opts = BundleOptions {
        source,
        roi: args.roi.clone(),
        filter: InstanceFilter {
            roi: None,
            min_area_px: args.min_area_px,
            max_area_px: args.max_area_px,
            min_score: 0.0,
        },
        run: RunOptions {
            max_frames: args.max_frames,
            debug_video: None,
        },
        calibration: args.calib.clone(),
        seed_from_reference: !args.no_seed,
        debug_video: args.debug_masks,
    };
    let results = run_bundle(&bundle, args.camera.as_deref(), &opts, &args.root)
        .with_context(|| format!("masks for {}", bundle.dir.display()))?;
    for r in &results {
        println!("{}", r.summary_line());
        match &r.calibration {
            Some(c) => println!("  area prior from {}", c.display()),
            None if args.source.source == Source::Background || args.source.source == Source::Detector => println!(
                "  no calibration found (run `roadtwin calibrate` first, or give --calib): fixed minimum area instead of the calibrated prior"
            ),
            None => {}
        }
    }
    Ok(ExitCode::SUCCESS)
}
