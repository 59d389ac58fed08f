//! Each camera's video decoded and cut into instance masks on a thread of its own, a bounded
//! queue of frames ahead of the tracker. Motion-JPEG AVI is decoded by libjpeg-turbo (at half
//! size straight from the DCT when the mask source works at half size and the preview is no
//! larger); anything else by OpenCV.

use crate::calibration::Calibration;
use crate::formats::avi::MjpegAvi;
use crate::formats::video::{VideoInfo, VideoSource};
use crate::formats::FormatError;
use crate::masks::pipeline::SourceSpec;
use crate::masks::reid::{ReidModel, ReidOptions};
use crate::masks::{FrameRef, Instance, InstanceFilter, MaskError};
use crate::scene::SceneBundle;
use std::path::PathBuf;
use std::sync::mpsc;
use std::time::Instant;

/// Why a camera's thread stopped before its video ended.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum StreamError {
    /// The video cannot be opened.
    #[error(transparent)]
    Video(#[from] FormatError),
    /// The mask source or the re-identification model cannot be opened.
    #[error(transparent)]
    Masks(#[from] MaskError),
    /// The video's frame size is not the calibration's.
    #[error(
        "the video is {}x{}, the calibration {}x{}",
        .video_px.0, .video_px.1, .calibration_px.0, .calibration_px.1
    )]
    Size {
        /// Width and height of the video, pixels.
        video_px: (u32, u32),
        /// Width and height of the calibration, pixels.
        calibration_px: (u32, u32),
    },
    /// The mask source failed on a frame.
    #[error("frame {frame}: {source}")]
    Frame {
        /// The frame's index.
        frame: u32,
        /// What failed.
        source: MaskError,
    },
}

/// One camera frame, cut into instances on its camera's thread.
pub struct CameraFrame {
    /// The frame's index in the camera's video.
    pub frame: u32,
    /// The road users' instance masks (filtered, with embeddings when a re-identification
    /// model is given).
    pub instances: Vec<Instance>,
    /// The reduced JPEG frame for the recording, when one is asked for.
    pub jpeg: Option<Vec<u8>>,
    /// Seconds spent decoding the frame.
    pub decode_s: f64,
    /// Seconds spent on the mask source, the filter and the embeddings.
    pub masks_s: f64,
    /// Seconds spent on the reduced JPEG frame.
    pub preview_s: f64,
}

/// A camera thread's message.
pub(crate) enum CamMsg {
    Frame(CameraFrame),
    Warning(String),
    Failed(StreamError),
}

/// What every camera's thread is given.
#[derive(Clone, Debug)]
pub struct CameraSettings {
    /// The mask source.
    pub spec: SourceSpec,
    /// The instance filter.
    pub filter: InstanceFilter,
    /// Start the background model from each camera's reference image.
    pub seed_from_reference: bool,
    /// Stop each camera after this many frames.
    pub max_frames: Option<u32>,
    /// Reduced JPEG frames for the recording: the scale and the JPEG quality.
    pub preview: Option<(f64, u8)>,
    /// A re-identification model whose embeddings go with each instance.
    pub reid: Option<(PathBuf, ReidOptions)>,
    /// Frames a camera's thread may run ahead of the tracker (bounds the memory).
    pub queue_frames: usize,
}

/// Everything one camera needs on its thread.
struct CamJob {
    index: usize,
    bundle: SceneBundle,
    video: PathBuf,
    fps: f64,
    calibration: Calibration,
    reference: Option<PathBuf>,
    spec: SourceSpec,
    filter: InstanceFilter,
    max_frames: Option<u32>,
    preview: Option<(f64, u8)>,
    reid: Option<(PathBuf, ReidOptions)>,
}

/// A camera's thread: its frames come through the receiver.
pub(crate) type CameraThread = (mpsc::Receiver<CamMsg>, std::thread::JoinHandle<()>);

/// Starts one thread per camera of `bundle` (calibrated by `cals`, at `fps`, in the bundle's
/// order). The cameras run at once, so each background model's MOG2 gets its share of the
/// cores.
pub(crate) fn spawn(
    bundle: &SceneBundle,
    cals: &[Calibration],
    fps: &[f64],
    settings: &CameraSettings,
) -> Vec<CameraThread> {
    let cfg = &bundle.config;
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let spec = settings
        .spec
        .with_mog2_threads((cores / cfg.cameras.len().max(1)).max(1));
    let mut threads = Vec::new();
    for (k, c) in cfg.cameras.iter().enumerate() {
        let (tx, rx) = mpsc::sync_channel(settings.queue_frames.max(1));
        let job = CamJob {
            index: k,
            bundle: bundle.clone(),
            video: bundle.resolve(&c.video),
            fps: fps[k],
            calibration: cals[k].clone(),
            reference: settings
                .seed_from_reference
                .then(|| bundle.resolve(&c.image))
                .filter(|p| p.exists()),
            spec: spec.clone(),
            filter: settings.filter.clone(),
            max_frames: settings.max_frames,
            preview: settings.preview,
            reid: settings.reid.clone(),
        };
        let handle = std::thread::Builder::new()
            .name(format!("camera {}", c.name))
            .spawn(move || camera_thread(job, tx))
            .expect("a thread for each camera");
        threads.push((rx, handle));
    }
    threads
}

/// A camera's video reader.
enum Decoder {
    Cv(VideoSource),
    Mjpeg(MjpegAvi),
}

impl Decoder {
    fn open(path: &std::path::Path) -> Result<Decoder, FormatError> {
        Ok(match MjpegAvi::open(path)? {
            Some(m) => Decoder::Mjpeg(m),
            None => Decoder::Cv(VideoSource::open(path)?),
        })
    }

    fn info(&self) -> &VideoInfo {
        match self {
            Decoder::Cv(v) => &v.info,
            Decoder::Mjpeg(m) => &m.info,
        }
    }
}

/// A job's video, mask source and re-identification model, opened.
type Opened = (
    Decoder,
    Box<dyn crate::masks::MaskSource>,
    Option<ReidModel>,
);

/// The video, the mask source and the re-identification model of a job, opened.
fn open_job(job: &CamJob) -> Result<Opened, StreamError> {
    let cam = &job.bundle.config.cameras[job.index];
    let video = Decoder::open(&job.video)?;
    let info = video.info();
    let (w, h) = (info.width_px, info.height_px);
    let i = &job.calibration.camera.intrinsics;
    if (w, h) != (i.width_px, i.height_px) {
        return Err(StreamError::Size {
            video_px: (w, h),
            calibration_px: (i.width_px, i.height_px),
        });
    }
    let source = crate::masks::pipeline::open_source(
        &job.bundle,
        cam,
        &job.spec,
        (w, h),
        job.fps,
        Some(&job.calibration),
        job.reference.as_deref(),
    )?;
    let reid = match &job.reid {
        Some((path, o)) => Some(ReidModel::open(path, o.clone())?),
        None => None,
    };
    Ok((video, source, reid))
}

fn camera_thread(job: CamJob, tx: mpsc::SyncSender<CamMsg>) {
    let (mut video, mut source, mut reid) = match open_job(&job) {
        Ok(opened) => opened,
        Err(e) => {
            let _ = tx.send(CamMsg::Failed(e));
            return;
        }
    };
    let info = video.info().clone();
    let (w, h) = (info.width_px, info.height_px);
    let half = matches!(video, Decoder::Mjpeg(_))
        && source.half_frames_suffice()
        && job.preview.is_none_or(|(s, _)| s <= 0.5);
    let expected = info.frame_count;
    let mut f = 0u32;
    loop {
        if job.max_frames.is_some_and(|m| f >= m) {
            break;
        }
        let t0 = Instant::now();
        let decoded = match &mut video {
            Decoder::Cv(v) => v.next_bgr().map(|o| o.map(|b| (b, w, h))),
            Decoder::Mjpeg(m) => m.next_bgr(if half { 2 } else { 1 }),
        };
        let (pixels, pw, ph) = match decoded {
            Ok(Some(b)) => b,
            Ok(None) => {
                if expected > 0 && (f as u64) < expected {
                    let _ = tx.send(CamMsg::Warning(format!(
                        "{}: the video ended after {f} of the {expected} frames its container states",
                        job.video.display()
                    )));
                }
                break;
            }
            Err(e) => {
                let _ = tx.send(CamMsg::Warning(format!(
                    "frame {f} cannot be read ({e}): the camera stops there"
                )));
                break;
            }
        };
        let decode_s = t0.elapsed().as_secs_f64();
        let frame = FrameRef {
            index: crate::domain::FrameIdx(f),
            width: w,
            height: h,
            bgr: if half { &[] } else { pixels },
            half_bgr: half.then_some(pixels),
        };
        let t1 = Instant::now();
        let instances = match source
            .instances(&frame)
            .and_then(|v| job.filter.apply(&frame, v))
            .and_then(|mut v| {
                if let Some(m) = &mut reid {
                    m.embed(&frame, &mut v)?;
                }
                Ok(v)
            }) {
            Ok(v) => v,
            Err(source) => {
                let _ = tx.send(CamMsg::Failed(StreamError::Frame { frame: f, source }));
                return;
            }
        };
        let masks_s = t1.elapsed().as_secs_f64();
        let t2 = Instant::now();
        let jpeg = job.preview.and_then(|(s, q)| {
            crate::formats::video::reduced_jpeg(pixels, pw, ph, s * w as f64 / pw as f64, q)
                .ok()
                .flatten()
        });
        let preview_s = t2.elapsed().as_secs_f64();
        let msg = CamMsg::Frame(CameraFrame {
            frame: f,
            instances,
            jpeg,
            decode_s,
            masks_s,
            preview_s,
        });
        if tx.send(msg).is_err() {
            return; // the main thread stopped
        }
        f += 1;
    }
}
