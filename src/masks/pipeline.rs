//! `roadtwin masks` for one camera: frames from the video through a [`MaskSource`] and the
//! [`InstanceFilter`], written as COCO results JSON (`masks/<scene>/<camera>.json`, category 0 for
//! road users of unknown class), with a summary and, on request, the debug overlay video.

use super::{FrameRef, Instance, InstanceFilter, MaskError, MaskSource, Provenance};
use crate::domain::FrameIdx;
use crate::formats::atomic::AtomicFile;
use crate::formats::coco::{CocoWriter, MaskAnnotation, Segmentation};
use crate::formats::video::{VideoSink, VideoSource};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Settings of [`run`].
#[derive(Clone, Debug, Default)]
pub struct RunOptions {
    /// Stop after this many frames.
    pub max_frames: Option<u32>,
    /// Write the overlay video here (Motion-JPEG AVI).
    pub debug_video: Option<PathBuf>,
}

/// What a run did.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct RunSummary {
    /// The mask source's name.
    pub source: String,
    /// Frames processed.
    pub frames: u32,
    /// Frame width, pixels.
    pub width_px: u32,
    /// Frame height, pixels.
    pub height_px: u32,
    /// Instances written.
    pub instances: u64,
    /// Instances that are parts of split blobs.
    pub split_parts: u64,
    /// Blobs that looked like several road users but could not be split.
    pub unsplit: u64,
    /// Riders merged from a person and a bicycle or motorcycle.
    pub riders: u64,
    /// Seconds spent in the source and the filter (video decoding and writing excluded).
    pub masks_s: f64,
}

/// The COCO results record of an instance.
pub fn annotation(frame: FrameIdx, inst: &Instance, width: u32, height: u32) -> MaskAnnotation {
    let b = inst.bbox();
    MaskAnnotation {
        frame,
        category_id: inst.class.map_or(0, |c| c.coco_category_id()),
        score: inst.score as f64,
        segmentation: Segmentation::Rle(inst.mask.to_rle(height, width)),
        bbox: Some([
            b.x0 as f64,
            b.y0 as f64,
            (b.x1 - b.x0 + 1) as f64,
            (b.y1 - b.y0 + 1) as f64,
        ]),
        track_id: inst.track_id,
        visible_fraction: None,
        truncated: None,
    }
}

/// Runs `source` over the video and writes the instances to `out` (COCO results JSON, atomic).
/// `on_frame` sees each frame (its pixels are empty when the source needs none and no overlay
/// is written) and its instances.
pub fn run(
    video: &Path,
    source: &mut dyn MaskSource,
    filter: &InstanceFilter,
    out: &Path,
    opts: &RunOptions,
    mut on_frame: impl FnMut(&FrameRef, &[Instance]),
) -> Result<RunSummary, MaskError> {
    let mut src = VideoSource::open(video)?;
    let (w, h) = (src.info.width_px, src.info.height_px);
    let mut file = AtomicFile::create(out)?;
    let werr = |e: std::io::Error| MaskError::File {
        path: out.to_path_buf(),
        message: e.to_string(),
    };
    let mut coco = CocoWriter::new(&mut file).map_err(werr)?;
    let mut sink = match &opts.debug_video {
        Some(p) => Some(VideoSink::create(p, src.info.fps.max(1.0), w, h, 85)?),
        None => None,
    };
    let mut summary = RunSummary {
        source: source.describe(),
        width_px: w,
        height_px: h,
        ..Default::default()
    };
    let blank: Vec<u8> = Vec::new();
    let skip_decoding = !source.needs_pixels() && sink.is_none() && src.info.frame_count > 0;
    let mut f = 0u32;
    loop {
        if opts.max_frames.is_some_and(|m| f >= m) {
            break;
        }
        let bgr: &[u8] = if skip_decoding {
            if f as u64 >= src.info.frame_count {
                break;
            }
            &blank
        } else {
            match src.next_bgr()? {
                Some(b) => b,
                None => break,
            }
        };
        let frame = FrameRef {
            index: FrameIdx(f),
            width: w,
            height: h,
            bgr,
            half_bgr: None,
        };
        let t0 = Instant::now();
        let instances = filter.apply(&frame, source.instances(&frame)?)?;
        summary.masks_s += t0.elapsed().as_secs_f64();
        for inst in &instances {
            coco.write(&annotation(frame.index, inst, w, h))
                .map_err(werr)?;
            match inst.provenance {
                Provenance::Split { .. } => summary.split_parts += 1,
                Provenance::Unsplit => summary.unsplit += 1,
                Provenance::Rider => summary.riders += 1,
                Provenance::Single => {}
            }
        }
        summary.instances += instances.len() as u64;
        if let Some(s) = &mut sink {
            s.write_bgr(&super::debug::overlay(bgr, w, h, &instances))?;
        }
        on_frame(&frame, &instances);
        f += 1;
    }
    summary.frames = f;
    coco.finish().map_err(werr)?;
    file.commit()?;
    if let Some(s) = sink {
        s.finish()?;
    }
    Ok(summary)
}

/// Which source `roadtwin masks` uses.
#[derive(Clone, Debug)]
pub enum SourceSpec {
    /// The background model (the default).
    Background(super::background::BackgroundOptions),
    /// A YOLO segmentation model (or a detector, whose boxes become the masks).
    Onnx {
        /// The ONNX model.
        model: PathBuf,
        /// Its settings.
        options: super::onnx::YoloOptions,
    },
    /// A detector's classes and boxes with the background model's silhouettes.
    DetectorWithBackground {
        /// The ONNX detector.
        model: PathBuf,
        /// Its settings.
        options: super::onnx::YoloOptions,
        /// The background model's settings.
        background: super::background::BackgroundOptions,
    },
    /// COCO results JSON (absent: the camera's `masks` file in scene.toml).
    Coco {
        /// The file.
        file: Option<PathBuf>,
        /// Its categories mapped to the road-user classes.
        classes: super::ClassMap,
    },
    /// PNG instance-id maps (`dir/%06d.png`).
    IdMaps {
        /// The path, `{camera}` standing for the camera's name.
        pattern: String,
        /// How the pixel values encode instances.
        encoding: super::files::IdEncoding,
    },
}

/// Settings of [`run_bundle`].
#[derive(Clone, Debug)]
pub struct BundleOptions {
    /// The mask source.
    pub source: SourceSpec,
    /// The filter; its `roi` is replaced per camera when `roi` is given.
    pub filter: InstanceFilter,
    /// Region-of-interest PNG per camera: a path in which `{camera}` stands for the camera's name
    /// (relative paths against the bundle).
    pub roi: Option<String>,
    /// What each camera's run writes and reports.
    pub run: RunOptions,
    /// Calibration file; absent: `<root>/calib/<scene>/<camera>.toml` when it exists.
    pub calibration: Option<PathBuf>,
    /// Start the background model from the camera's reference image.
    pub seed_from_reference: bool,
    /// Write the overlay video `<camera>.debug.avi` beside the masks.
    pub debug_video: bool,
}

/// One camera's result.
#[derive(Clone, Debug, serde::Serialize)]
pub struct CameraMasks {
    /// The camera's name.
    pub camera: String,
    /// Its masks file.
    pub masks_path: PathBuf,
    /// The calibration file used, if any.
    pub calibration: Option<PathBuf>,
    /// What the run did.
    pub summary: RunSummary,
}

impl CameraMasks {
    /// One line for the terminal.
    pub fn summary_line(&self) -> String {
        let s = &self.summary;
        format!(
            "{}: {} instances in {} frames ({:.1} per frame), {} split parts, {} unsplit, {} riders; {:.1} ms per frame in the source -> {}",
            self.camera,
            s.instances,
            s.frames,
            s.instances as f64 / s.frames.max(1) as f64,
            s.split_parts,
            s.unsplit,
            s.riders,
            1e3 * s.masks_s / s.frames.max(1) as f64,
            self.masks_path.display()
        )
    }
}

fn background_model(
    w: u32,
    h: u32,
    cal: Option<&crate::calibration::Calibration>,
    opts: &super::background::BackgroundOptions,
    fps: f64,
    reference: Option<&Path>,
) -> Result<super::background::BackgroundModel, MaskError> {
    let mut m = super::background::BackgroundModel::new(
        w,
        h,
        cal,
        super::background::BackgroundOptions {
            fps,
            ..opts.clone()
        },
    )?;
    if let Some(p) = reference {
        let img = image::open(p).map_err(|e| MaskError::File {
            path: p.to_path_buf(),
            message: format!("cannot read the reference image: {e}"),
        })?;
        let rgb = img.to_rgb8();
        if rgb.dimensions() == (w, h) {
            let bgr: Vec<u8> = rgb
                .pixels()
                .flat_map(|p| [p.0[2], p.0[1], p.0[0]])
                .collect();
            m.seed(&bgr)?;
        } else {
            tracing::warn!(
                "{}: the reference image is {}x{}, the video {w}x{h}: not used as the starting background",
                p.display(),
                rgb.width(),
                rgb.height()
            );
        }
    }
    Ok(m)
}

impl SourceSpec {
    /// The same source with each background model's MOG2 on `threads` threads, where its options
    /// leave the count to the model (`mog2_threads` 0): for cameras that run at once, each
    /// model's share of the cores.
    pub fn with_mog2_threads(&self, threads: usize) -> SourceSpec {
        let mut s = self.clone();
        match &mut s {
            SourceSpec::Background(b)
            | SourceSpec::DetectorWithBackground { background: b, .. }
                if b.mog2_threads == 0 =>
            {
                b.mog2_threads = threads.max(1);
            }
            _ => {}
        }
        s
    }
}

/// Opens a camera's mask source (`cam` of `bundle`, its video `w` x `h` at `fps`).
pub fn open_source(
    bundle: &crate::scene::SceneBundle,
    cam: &crate::formats::scene_toml::CameraSection,
    source: &SourceSpec,
    (w, h): (u32, u32),
    fps: f64,
    cal: Option<&crate::calibration::Calibration>,
    reference: Option<&Path>,
) -> Result<Box<dyn MaskSource>, MaskError> {
    Ok(match source {
        SourceSpec::Background(b) => Box::new(background_model(w, h, cal, b, fps, reference)?),
        SourceSpec::Onnx { model, options } => {
            Box::new(super::onnx::YoloSeg::open(model, options.clone())?)
        }
        SourceSpec::DetectorWithBackground {
            model,
            options,
            background,
        } => Box::new(super::onnx::DetectorWithBackground {
            detector: super::onnx::YoloSeg::open(model, options.clone())?,
            background: background_model(w, h, cal, background, fps, reference)?,
        }),
        SourceSpec::Coco { file, classes } => {
            let path = match (file, &cam.masks) {
                (Some(f), _) => f.clone(),
                (None, Some(m)) => bundle.resolve(m),
                (None, None) => {
                    return Err(MaskError::Config(format!(
                        "camera '{}' has no masks file in scene.toml: give one with --file",
                        cam.name
                    )))
                }
            };
            Box::new(super::files::CocoSource::open(&path, classes.clone())?)
        }
        SourceSpec::IdMaps { pattern, encoding } => {
            let pattern = pattern.replace("{camera}", &cam.name);
            let resolved = bundle.resolve(&pattern);
            Box::new(super::files::IdMapSource::new(
                &resolved.to_string_lossy(),
                *encoding,
            )?)
        }
    })
}

/// A camera's calibration for `roadtwin masks`: the file given, or the saved one when there
/// is one (only some mask sources need it).
fn optional_calibration(
    bundle: &crate::scene::SceneBundle,
    root: &Path,
    camera: &str,
    given: Option<&PathBuf>,
) -> Result<Option<crate::calibration::Loaded>, MaskError> {
    use crate::calibration::{load, LoadError, Policy};
    let policy = given.map_or(Policy::Saved, |p| Policy::File(p.clone()));
    match load(bundle, root, camera, &policy) {
        Ok(l) => Ok(Some(l)),
        Err(LoadError::Missing { .. }) if given.is_none() => Ok(None),
        Err(e) => Err(Box::new(e).into()),
    }
}

/// `roadtwin masks` on a bundle: every camera (or the one named) through the source, written to
/// `<root>/masks/<scene>/<camera>.json` and `<camera>.summary.json`.
pub fn run_bundle(
    bundle: &crate::scene::SceneBundle,
    only: Option<&str>,
    opts: &BundleOptions,
    root: &Path,
) -> Result<Vec<CameraMasks>, MaskError> {
    let cfg = &bundle.config;
    let names: Vec<&str> = cfg.cameras.iter().map(|c| c.name.as_str()).collect();
    if let Some(n) = only {
        if !names.contains(&n) {
            return Err(MaskError::Config(format!(
                "no camera named '{n}' in the scene (cameras: {})",
                names.join(", ")
            )));
        }
    }
    let out_dir = root.join("masks").join(&cfg.name);
    let mut results = Vec::new();
    for cam in cfg
        .cameras
        .iter()
        .filter(|c| only.is_none_or(|n| n == c.name))
    {
        let video = bundle.resolve(&cam.video);
        let info = VideoSource::open(&video)?.info;
        let (w, h) = (info.width_px, info.height_px);
        let fps = cam
            .fps
            .unwrap_or_else(|| crate::formats::video::stated_or_default_fps(&info));
        let loaded = optional_calibration(bundle, root, &cam.name, opts.calibration.as_ref())?;
        let cal_path = loaded.as_ref().and_then(|l| match &l.origin {
            crate::calibration::Origin::File(p) => Some(p.clone()),
            crate::calibration::Origin::Calibrated => None,
        });
        let cal = loaded.map(|l| l.calibration);
        let reference = opts
            .seed_from_reference
            .then(|| bundle.resolve(&cam.image))
            .filter(|p| p.exists());
        let mut source = open_source(
            bundle,
            cam,
            &opts.source,
            (w, h),
            fps,
            cal.as_ref(),
            reference.as_deref(),
        )?;
        let mut filter = opts.filter.clone();
        if let Some(pattern) = &opts.roi {
            let p = bundle.resolve(&pattern.replace("{camera}", &cam.name));
            filter.roi = Some(super::Roi::read(&p)?);
        }
        let masks_path = out_dir.join(format!("{}.json", cam.name));
        let mut run_opts = opts.run.clone();
        if opts.debug_video {
            run_opts.debug_video = Some(out_dir.join(format!("{}.debug.avi", cam.name)));
        }
        let summary = run(
            &video,
            source.as_mut(),
            &filter,
            &masks_path,
            &run_opts,
            |_, _| {},
        )?;
        let result = CameraMasks {
            camera: cam.name.clone(),
            masks_path: masks_path.clone(),
            calibration: cal_path,
            summary,
        };
        let text = serde_json::to_string_pretty(&result).expect("json");
        crate::formats::atomic::write_bytes(
            &out_dir.join(format!("{}.summary.json", cam.name)),
            text.as_bytes(),
        )?;
        results.push(result);
    }
    Ok(results)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::masks::background::BackgroundOptions;

    fn threads(s: &SourceSpec) -> Option<usize> {
        match s {
            SourceSpec::Background(b)
            | SourceSpec::DetectorWithBackground { background: b, .. } => Some(b.mog2_threads),
            _ => None,
        }
    }

    #[test]
    fn cameras_share_the_cores_unless_the_options_say_otherwise() {
        let auto = SourceSpec::Background(BackgroundOptions::default());
        assert_eq!(threads(&auto), Some(0));
        assert_eq!(threads(&auto.with_mog2_threads(2)), Some(2));
        assert_eq!(threads(&auto.with_mog2_threads(0)), Some(1));
        let fixed = SourceSpec::Background(BackgroundOptions {
            mog2_threads: 3,
            ..Default::default()
        });
        assert_eq!(threads(&fixed.with_mog2_threads(1)), Some(3));
        let detector = SourceSpec::DetectorWithBackground {
            model: PathBuf::from("m.onnx"),
            options: Default::default(),
            background: BackgroundOptions::default(),
        };
        assert_eq!(threads(&detector.with_mog2_threads(1)), Some(1));
        let coco = SourceSpec::Coco {
            file: None,
            classes: Default::default(),
        };
        assert_eq!(threads(&coco.with_mog2_threads(1)), None);
    }
}
