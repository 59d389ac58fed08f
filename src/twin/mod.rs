//! `roadtwin run`: the whole pipeline on a scene bundle, streamed. The static stage once per
//! site (the georegistered cloud and the ground model the boxes are lifted onto; kept in
//! `<out>/static/` and reused while its inputs do not change, see `static_stage::cache`), each camera's
//! calibration (read from `<root>/calib/<scene>/` when it is there and newer than the bundle,
//! computed and written otherwise), then every camera's video decoded and cut into instance
//! masks on its own thread, the frames merged on the scene clock, boxes, tracking, and the
//! outputs written as they come: `tracks.csv` as tracks end, `scene.rrd` frame by frame; the
//! summary tables, `tracks.geojson`, `scenario.xosc` and `scene.glb` at the end (they need whole
//! trajectories, which are small). No frame is kept once it is processed, so memory does not
//! grow with the video's length (apart from the trajectories themselves).
//!
//! Every output is written to a temporary file and renamed when complete: an interrupted run
//! leaves the previous outputs intact. A video that ends early or has an unreadable frame
//! ends that camera with a warning; the scene is shorter, the run completes.

use crate::boxes::{BoxOptions, GroundHeight, Scenery};
use crate::calibration::Calibration;
use crate::export::{self, ExportError, SceneInfo};
use crate::formats::video::VideoSource;
use crate::masks::pipeline::SourceSpec;
use crate::masks::{FrameRef, Instance, InstanceFilter};
use crate::scene::SceneBundle;
use crate::tracking::kinematics::{trajectory, Smoothing, Trajectory};
use crate::tracking::pipeline::DynamicStage;
use crate::tracking::TrackerOptions;
use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::time::Instant;
use thiserror::Error;

#[derive(Debug, Error)]
pub enum TwinError {
    #[error(transparent)]
    Static(#[from] crate::static_stage::pipeline::StaticError),
    #[error(transparent)]
    Calibration(#[from] crate::calibration::pipeline::PipelineError),
    #[error(transparent)]
    Masks(#[from] crate::masks::MaskError),
    #[error(transparent)]
    Format(#[from] crate::formats::FormatError),
    #[error(transparent)]
    Export(#[from] ExportError),
    #[error(transparent)]
    Crs(#[from] crate::static_stage::crs::CrsError),
    #[error("camera {camera}: {message}")]
    Camera { camera: String, message: String },
}

/// Settings of [`run`].
#[derive(Clone, Debug)]
pub struct TwinOptions {
    pub masks: SourceSpec,
    pub filter: InstanceFilter,
    /// Start the background model from each camera's reference image.
    pub seed_from_reference: bool,
    /// The box stage's settings (absent: the defaults with the scene's `[boxes.scales]`).
    pub boxes: Option<BoxOptions>,
    pub tracker: TrackerOptions,
    /// A re-identification model (ONNX) whose embeddings of each instance's crop enter the
    /// tracker's association ([`crate::tracking::appearance`]; with the tracker's appearance
    /// options, or their defaults when it has none). `None`: no appearance term.
    pub reid: Option<(PathBuf, crate::masks::reid::ReidOptions)>,
    /// Silhouettes cut by the site's structures (the registered cloud's points above the
    /// ground: poles, signs) are partly hidden ([`crate::boxes::scenery`]).
    pub scenery: bool,
    pub smoothing: Smoothing,
    /// Stop each camera after this many frames.
    pub max_frames: Option<u32>,
    pub static_stage: crate::static_stage::pipeline::StaticOptions,
    pub calibration: crate::calibration::pipeline::PipelineOptions,
    /// Write `scene.rrd` (its `save` is set to `<out>/scene.rrd` when this is true).
    pub rrd: Option<export::rrd::RrdOptions>,
    pub glb: export::glb::GlbOptions,
    pub xosc: export::xosc::XoscOptions,
    /// Frames a camera's thread may run ahead of the tracker (bounds the memory).
    pub queue_frames: usize,
    /// Show a progress bar per camera.
    pub progress: bool,
}

impl Default for TwinOptions {
    fn default() -> Self {
        TwinOptions {
            masks: SourceSpec::Background(Default::default()),
            filter: InstanceFilter::default(),
            seed_from_reference: true,
            boxes: None,
            tracker: TrackerOptions::default(),
            reid: None,
            scenery: true,
            smoothing: Smoothing::Rts,
            max_frames: None,
            static_stage: Default::default(),
            calibration: Default::default(),
            rrd: Some(Default::default()),
            glb: Default::default(),
            xosc: Default::default(),
            queue_frames: 4,
            progress: false,
        }
    }
}

/// Seconds spent per stage.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct StageTimes {
    /// Video decoding (camera threads).
    pub decode_s: f64,
    /// Mask source and filter, and the re-identification model's embeddings when one is
    /// given (camera threads).
    pub masks_s: f64,
    /// Reduced JPEG frames for the recording (camera threads).
    pub preview_s: f64,
    /// Boxes and the tracker (main thread).
    pub boxes_tracking_s: f64,
    /// Rerun logging and the trajectory table (main thread).
    pub outputs_s: f64,
}

/// One camera's figures.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct CameraFigures {
    pub camera: String,
    pub frames: u32,
    pub instances: u64,
    pub boxes: u64,
    /// Pixels where the site's structures are seen (see [`TwinOptions::scenery`]), of the
    /// image's.
    pub scenery_px: usize,
    pub image_px: usize,
    pub times: StageTimes,
    pub warnings: Vec<String>,
}

/// What a run did and wrote.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct TwinSummary {
    pub scene: String,
    pub cameras: Vec<CameraFigures>,
    pub road_users: usize,
    pub track_rows: u64,
    pub static_s: f64,
    /// The static stage's result came from `<out>/static/cache.json` (inputs unchanged).
    pub static_cached: bool,
    pub calibration_s: f64,
    /// Wall time of the dynamic stage (first frame to last), s.
    pub dynamic_wall_s: f64,
    /// Wall time of the final outputs (summary, GeoJSON, OpenSCENARIO, glTF, Rerun flush), s.
    pub final_outputs_s: f64,
    pub outputs: Vec<PathBuf>,
    pub glb: Option<GlbFigures>,
    pub cached_calibrations: Vec<String>,
    pub box_stats: crate::tracking::pipeline::BoxStats,
}

#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct GlbFigures {
    pub points: usize,
    pub nodes: usize,
    pub road_users: usize,
    pub duration_s: f64,
    pub bytes: usize,
}

impl TwinSummary {
    /// Frames per second per camera over the dynamic stage's wall time (every camera's
    /// frames through decoding, masks, boxes, tracking and the streamed outputs).
    pub fn fps_per_camera(&self) -> f64 {
        let frames: u32 = self.cameras.iter().map(|c| c.frames).max().unwrap_or(0);
        frames as f64 / self.dynamic_wall_s.max(1e-9)
    }

    /// The terminal summary.
    pub fn to_text(&self) -> String {
        let mut s = String::new();
        use std::fmt::Write;
        let _ = writeln!(
            s,
            "{}: {} road users, {} rows in tracks.csv; static stage {:.1} s{}, calibration {:.1} s, dynamic stage {:.1} s ({:.1} frames/s per camera), final outputs {:.1} s",
            self.scene,
            self.road_users,
            self.track_rows,
            self.static_s,
            if self.static_cached { " (cached)" } else { "" },
            self.calibration_s,
            self.dynamic_wall_s,
            self.fps_per_camera(),
            self.final_outputs_s
        );
        for c in &self.cameras {
            let n = c.frames.max(1) as f64;
            let t = &c.times;
            let _ = writeln!(
                s,
                "  {}: {} frames, {} instances, {} boxes, structures on {:.1} % of the image; ms per frame: decode {:.1}, masks {:.1}, preview {:.1} (camera thread); boxes+tracking {:.1}, outputs {:.1} (main)",
                c.camera,
                c.frames,
                c.instances,
                c.boxes,
                100.0 * c.scenery_px as f64 / c.image_px.max(1) as f64,
                1e3 * t.decode_s / n,
                1e3 * t.masks_s / n,
                1e3 * t.preview_s / n,
                1e3 * t.boxes_tracking_s / n,
                1e3 * t.outputs_s / n
            );
            for w in &c.warnings {
                let _ = writeln!(s, "    warning: {w}");
            }
        }
        s
    }
}

/// A camera thread's message.
enum CamMsg {
    Frame {
        frame: u32,
        instances: Vec<Instance>,
        jpeg: Option<Vec<u8>>,
        decode_s: f64,
        masks_s: f64,
        preview_s: f64,
    },
    Warning(String),
    Failed(String),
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
    reid: Option<(PathBuf, crate::masks::reid::ReidOptions)>,
}

fn camera_thread(job: CamJob, tx: mpsc::SyncSender<CamMsg>) {
    let cam = &job.bundle.config.cameras[job.index];
    let fail = |m: String| {
        let _ = tx.send(CamMsg::Failed(m));
    };
    // Motion-JPEG AVI is decoded by libjpeg-turbo (at half size straight from the DCT when
    // the mask source works at half size and the preview is no larger); anything else by
    // OpenCV.
    let mut video = match crate::formats::avi::MjpegAvi::open(&job.video) {
        Ok(Some(m)) => Decoder::Mjpeg(m),
        Ok(None) => match VideoSource::open(&job.video) {
            Ok(v) => Decoder::Cv(v),
            Err(e) => return fail(e.to_string()),
        },
        Err(e) => return fail(e.to_string()),
    };
    let info = video.info().clone();
    let (w, h) = (info.width_px, info.height_px);
    let i = &job.calibration.camera.intrinsics;
    if (w, h) != (i.width_px, i.height_px) {
        return fail(format!(
            "the video is {w}x{h}, the calibration {}x{}",
            i.width_px, i.height_px
        ));
    }
    let mut source = match crate::masks::pipeline::open_source(
        &job.bundle,
        cam,
        &job.spec,
        (w, h),
        job.fps,
        Some(&job.calibration),
        job.reference.as_deref(),
    ) {
        Ok(s) => s,
        Err(e) => return fail(e.to_string()),
    };
    let mut reid = match &job.reid {
        Some((path, o)) => match crate::masks::reid::ReidModel::open(path, o.clone()) {
            Ok(m) => Some(m),
            Err(e) => return fail(e.to_string()),
        },
        None => None,
    };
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
            Err(e) => return fail(format!("frame {f}: {e}")),
        };
        let masks_s = t1.elapsed().as_secs_f64();
        let t2 = Instant::now();
        let jpeg = job.preview.and_then(|(s, q)| {
            crate::formats::video::reduced_jpeg(pixels, pw, ph, s * w as f64 / pw as f64, q)
                .ok()
                .flatten()
        });
        let preview_s = t2.elapsed().as_secs_f64();
        if tx
            .send(CamMsg::Frame {
                frame: f,
                instances,
                jpeg,
                decode_s,
                masks_s,
                preview_s,
            })
            .is_err()
        {
            return; // the main thread stopped
        }
        f += 1;
    }
}

/// A camera's video reader.
enum Decoder {
    Cv(VideoSource),
    Mjpeg(crate::formats::avi::MjpegAvi),
}

impl Decoder {
    fn info(&self) -> &crate::formats::video::VideoInfo {
        match self {
            Decoder::Cv(v) => &v.info,
            Decoder::Mjpeg(m) => &m.info,
        }
    }
}

/// A camera's calibration: `<root>/calib/<scene>/<camera>.toml` when it exists and is newer
/// than scene.toml; `None` otherwise.
fn cached_calibration(bundle: &SceneBundle, root: &Path, camera: &str) -> Option<Calibration> {
    let p = crate::calibration::pipeline::calibration_path(root, &bundle.config.name, camera);
    let modified = |p: &Path| std::fs::metadata(p).and_then(|m| m.modified()).ok();
    let scene_toml = bundle.dir.join("scene.toml");
    match (modified(&p), modified(&scene_toml)) {
        (Some(c), Some(s)) if c >= s => crate::formats::calib_toml::read(&p).ok(),
        _ => None,
    }
}

/// The live confirmed road users of the tracker, for the recording.
fn live_road_users(stage: &DynamicStage, time_s: f64) -> Vec<export::rrd::LiveRoadUser> {
    use crate::tracking::filter::{transition, PSI, V, X, Y};
    stage
        .tracker
        .live()
        .iter()
        .filter_map(|t| {
            let id = t.id?;
            if time_s - t.last_measured_s > 0.5 {
                return None; // coasting unseen: not drawn
            }
            let (x, _) = transition(&t.estimate.x, time_s - t.last_time_s);
            Some(export::rrd::LiveRoadUser {
                id: id.0,
                class: t.class(),
                center_crs: [x[X], x[Y], t.z],
                heading_rad: x[PSI],
                size_m: t.size_m(),
                velocity_mps: [x[V] * x[PSI].cos(), x[V] * x[PSI].sin()],
            })
        })
        .collect()
}

/// Runs the whole pipeline on `bundle` and writes `out/` (the calibrations go to / come from
/// `<root>/calib/<scene>/`). `on_frame(camera, frames_done)` is called after each frame.
pub fn run(
    bundle: &SceneBundle,
    root: &Path,
    out: &Path,
    opts: &TwinOptions,
    on_frame: &mut dyn FnMut(usize, u32),
) -> Result<TwinSummary, TwinError> {
    let cfg = &bundle.config;
    let mut summary = TwinSummary {
        scene: cfg.name.clone(),
        ..Default::default()
    };
    // The static stage.
    let t0 = Instant::now();
    let (st, cached) = crate::static_stage::cache::run_cached(bundle, out, &opts.static_stage)?;
    summary.static_cached = cached;
    summary.static_s = t0.elapsed().as_secs_f64();

    // Calibrations.
    let t0 = Instant::now();
    let mut cals: Vec<Option<Calibration>> = cfg
        .cameras
        .iter()
        .map(|c| cached_calibration(bundle, root, &c.name))
        .collect();
    for (c, cal) in cfg.cameras.iter().zip(&cals) {
        if cal.is_some() {
            summary.cached_calibrations.push(c.name.clone());
        }
    }
    if cals.iter().any(Option::is_none) {
        let fresh = crate::calibration::pipeline::run(bundle, None, &opts.calibration)?;
        crate::calibration::pipeline::write(&fresh, &cfg.name, root)?;
        for (slot, r) in cals.iter_mut().zip(fresh) {
            if slot.is_none() {
                *slot = Some(r.calibration);
            }
        }
    }
    let cals: Vec<Calibration> = cals.into_iter().map(|c| c.expect("calibrated")).collect();
    summary.calibration_s = t0.elapsed().as_secs_f64();

    let camera_names: Vec<String> = cfg.cameras.iter().map(|c| c.name.clone()).collect();
    let fps: Vec<f64> = cfg.cameras.iter().map(|c| bundle.camera_fps(c)).collect();
    let start_s = cfg
        .cameras
        .iter()
        .map(|c| c.start_s)
        .fold(f64::INFINITY, f64::min);
    let start_s = if start_s.is_finite() { start_s } else { 0.0 };
    let mut scene = SceneInfo {
        name: &cfg.name,
        frame: &st.frame,
        camera_names: &camera_names,
        start_s,
        end_s: start_s,
    };

    // The recording's static part.
    let mut rrd = match &opts.rrd {
        Some(r) => {
            let mut r = r.clone();
            r.save = Some(export::rrd::rrd_path(out));
            let mut w = export::rrd::RrdWriter::create(&scene, &r)?;
            w.log_static_scene(Some(&st.cloud_enu), &st.registration.gcps, &scene)?;
            for (c, cal) in cfg.cameras.iter().zip(&cals) {
                let reference = image::open(bundle.resolve(&c.image))
                    .ok()
                    .map(|i| i.to_rgb8());
                w.add_camera(
                    &c.name,
                    cal,
                    &export::enu_from_camera(cal, &st.frame)?,
                    reference.as_ref(),
                )?;
            }
            Some(w)
        }
        None => None,
    };

    // Camera threads.
    let preview = opts
        .rrd
        .as_ref()
        .filter(|r| r.image_scale > 0.0)
        .map(|r| (r.image_scale, r.jpeg_quality));
    let mut rxs = Vec::new();
    let mut handles = Vec::new();
    // The cameras run at once: each background model's MOG2 gets its share of the cores.
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let spec = opts
        .masks
        .with_mog2_threads((cores / cfg.cameras.len().max(1)).max(1));
    for (k, c) in cfg.cameras.iter().enumerate() {
        let (tx, rx) = mpsc::sync_channel(opts.queue_frames.max(1));
        let job = CamJob {
            index: k,
            bundle: bundle.clone(),
            video: bundle.resolve(&c.video),
            fps: fps[k],
            calibration: cals[k].clone(),
            reference: opts
                .seed_from_reference
                .then(|| bundle.resolve(&c.image))
                .filter(|p| p.exists()),
            spec: spec.clone(),
            filter: opts.filter.clone(),
            max_frames: opts.max_frames,
            preview,
            reid: opts.reid.clone(),
        };
        handles.push(
            std::thread::Builder::new()
                .name(format!("camera {}", c.name))
                .spawn(move || camera_thread(job, tx))
                .expect("thread"),
        );
        rxs.push(rx);
        summary.cameras.push(CameraFigures {
            camera: c.name.clone(),
            ..Default::default()
        });
    }

    // The dynamic stage on the scene clock.
    let field = |x: f64, y: f64| st.ground_height_in_crs(x, y);
    let box_options = opts
        .boxes
        .clone()
        .unwrap_or_else(|| BoxOptions::default().with_scene(cfg));
    let structures = if opts.scenery {
        st.structure_points_in_crs(crate::boxes::scenery::MIN_HEIGHT_M)
    } else {
        Vec::new()
    };
    let scenery: Vec<Option<Scenery>> = cals
        .iter()
        .map(|cal| (!structures.is_empty()).then(|| Scenery::from_points_in_crs(cal, &structures)))
        .collect();
    for (figures, (s, cal)) in summary.cameras.iter_mut().zip(scenery.iter().zip(&cals)) {
        let k = &cal.camera.intrinsics;
        figures.image_px = k.width_px as usize * k.height_px as usize;
        figures.scenery_px = s.as_ref().map_or(0, Scenery::covered_px);
    }
    let mut tracker_options = opts.tracker.clone();
    if opts.reid.is_some() && tracker_options.appearance.is_none() {
        tracker_options.appearance = Some(Default::default());
    }
    let mut stage = DynamicStage::new(
        cals.iter().collect(),
        GroundHeight::Field(&field),
        box_options,
        tracker_options,
    )
    .with_scenery(scenery.iter().map(Option::as_ref).collect());
    let tracks_path = out.join("tracks.csv");
    let mut tracks = export::tracks::TracksWriter::create(&tracks_path)?;
    let mut trajectories: Vec<Trajectory> = Vec::new();
    let n = cfg.cameras.len();
    let mut pending: Vec<Option<CamMsg>> = (0..n).map(|_| None).collect();
    let mut done = vec![false; n];
    let t_dyn = Instant::now();
    loop {
        // Every open camera's next frame (waits for its thread).
        for c in 0..n {
            while pending[c].is_none() && !done[c] {
                match rxs[c].recv() {
                    Ok(CamMsg::Warning(w)) => {
                        tracing::warn!("{}: {w}", camera_names[c]);
                        summary.cameras[c].warnings.push(w);
                    }
                    Ok(CamMsg::Failed(m)) => {
                        return Err(TwinError::Camera {
                            camera: camera_names[c].clone(),
                            message: m,
                        })
                    }
                    Ok(m) => pending[c] = Some(m),
                    Err(_) => done[c] = true,
                }
            }
        }
        let time_of = |c: usize, f: u32| cfg.cameras[c].start_s + f as f64 / fps[c];
        let next = (0..n)
            .filter_map(|c| match &pending[c] {
                Some(CamMsg::Frame { frame, .. }) => Some((c, time_of(c, *frame))),
                _ => None,
            })
            .min_by(|a, b| a.1.total_cmp(&b.1));
        let Some((c, t)) = next else { break };
        let Some(CamMsg::Frame {
            frame,
            instances,
            jpeg,
            decode_s,
            masks_s,
            preview_s,
        }) = pending[c].take()
        else {
            unreachable!()
        };
        let fig = &mut summary.cameras[c];
        fig.times.decode_s += decode_s;
        fig.times.masks_s += masks_s;
        fig.times.preview_s += preview_s;
        fig.frames = frame + 1;
        fig.instances += instances.len() as u64;
        let tb = Instant::now();
        let fo = stage.frame(c, frame, t, &instances);
        let fig = &mut summary.cameras[c];
        fig.times.boxes_tracking_s += tb.elapsed().as_secs_f64();
        fig.boxes += fo.boxes.iter().filter(|b| b.is_ok()).count() as u64;
        scene.end_s = scene.end_s.max(t);
        let to = Instant::now();
        if let Some(w) = &mut rrd {
            let track_of = |i: usize| {
                fo.assignments
                    .iter()
                    .find(|a| a.instance == i)
                    .and_then(|a| a.track)
                    .map(|id| id.0)
            };
            let log = export::rrd::FrameLog {
                camera: c,
                frame,
                time_s: t,
                image_jpeg: jpeg,
                outlines_px: instances
                    .iter()
                    .enumerate()
                    .map(|(i, inst)| (export::rrd::mask_outline(&inst.mask, 2), track_of(i)))
                    .collect(),
                boxes: fo
                    .boxes
                    .iter()
                    .enumerate()
                    .filter_map(|(i, b)| {
                        b.as_ref()
                            .ok()
                            .map(|b| (b.ground_box, b.class, track_of(i)))
                    })
                    .collect(),
                road_users: live_road_users(&stage, t),
            };
            w.log_frame(&log, &scene)?;
        }
        for t in stage.tracker.take_finished() {
            if let Some(tr) = trajectory(&t, opts.smoothing) {
                tracks.write(&tr, &scene)?;
                trajectories.push(tr);
            }
        }
        summary.cameras[c].times.outputs_s += to.elapsed().as_secs_f64();
        on_frame(c, frame + 1);
    }
    for h in handles {
        let _ = h.join();
    }
    summary.box_stats = stage.stats;
    for tr in stage.finish(opts.smoothing) {
        tracks.write(&tr, &scene)?;
        trajectories.push(tr);
    }
    summary.dynamic_wall_s = t_dyn.elapsed().as_secs_f64();

    // Final outputs.
    let t0 = Instant::now();
    trajectories.sort_by_key(|t| t.id);
    summary.road_users = trajectories.len();
    summary.track_rows = tracks.rows;
    tracks.commit()?;
    summary.outputs.push(tracks_path);
    let rows: Vec<_> = trajectories
        .iter()
        .map(|t| export::tracks::summary(t, &camera_names))
        .collect();
    let p = out.join("tracks_summary.csv");
    export::tracks::write_summary(&p, &rows)?;
    summary.outputs.push(p);
    let p = out.join("tracks.geojson");
    export::tracks::write_geojson(&p, &trajectories, &scene, 0.5)?;
    summary.outputs.push(p);
    let p = out.join("scenario.xosc");
    export::xosc::write(&p, &trajectories, &scene, &opts.xosc)?;
    summary.outputs.push(p);
    let glb_cams: Vec<export::glb::GlbCamera> = cals
        .iter()
        .zip(&camera_names)
        .map(|(cal, name)| {
            Ok(export::glb::GlbCamera {
                name,
                enu_from_camera: export::enu_from_camera(cal, &st.frame)?,
                intrinsics: &cal.camera.intrinsics,
            })
        })
        .collect::<Result<_, crate::static_stage::crs::CrsError>>()?;
    let p = out.join("scene.glb");
    let g = export::glb::write(
        &p,
        &trajectories,
        Some(&st.cloud_enu),
        &glb_cams,
        &scene,
        &opts.glb,
    )?;
    summary.glb = Some(GlbFigures {
        points: g.points,
        nodes: g.nodes,
        road_users: g.road_users,
        duration_s: g.duration_s,
        bytes: g.bytes,
    });
    summary.outputs.push(p);
    if let Some(mut w) = rrd {
        w.log_trajectories(&trajectories, &scene)?;
        if let Some(p) = w.finish()? {
            summary.outputs.push(p);
        }
    }
    summary.final_outputs_s = t0.elapsed().as_secs_f64();
    let text = serde_json::to_string_pretty(&summary).expect("json");
    crate::formats::atomic::write_bytes(&out.join("run.json"), text.as_bytes())?;
    Ok(summary)
}
