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
use crate::calibration::{Calibration, Origin, Policy};
use crate::dynamic::cameras::{CameraFrame, CameraSettings};
use crate::dynamic::clock::{CameraFailed, ClockFrame, SceneClock};
use crate::dynamic::{BoxStats, DynamicStage, FrameOutput};
use crate::export::{self, ExportError, SceneInfo};
use crate::masks::pipeline::SourceSpec;
use crate::masks::InstanceFilter;
use crate::scene::SceneBundle;
use crate::static_stage::pipeline::StaticResult;
use crate::tracking::kinematics::{trajectory, Smoothing, Trajectory};
use crate::tracking::TrackerOptions;
use std::path::{Path, PathBuf};
use std::time::Instant;
use thiserror::Error;

/// Why a run failed.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum TwinError {
    /// The static stage failed.
    #[error(transparent)]
    Static(#[from] crate::static_stage::pipeline::StaticError),
    /// A camera's calibration cannot be loaded or made.
    #[error(transparent)]
    Calibration(#[from] crate::calibration::LoadError),
    /// A mask source failed.
    #[error(transparent)]
    Masks(#[from] crate::masks::MaskError),
    /// A file that cannot be read or written.
    #[error(transparent)]
    Format(#[from] crate::formats::FormatError),
    /// An output cannot be written.
    #[error(transparent)]
    Export(#[from] ExportError),
    /// A CRS conversion failed.
    #[error(transparent)]
    Crs(#[from] crate::static_stage::crs::CrsError),
    /// A camera's thread stopped.
    #[error("camera {camera}: {source}")]
    Camera {
        /// The camera's name.
        camera: String,
        /// Why.
        source: crate::dynamic::cameras::StreamError,
    },
}

/// Settings of [`run`].
#[derive(Clone, Debug)]
pub struct TwinOptions {
    /// The mask source.
    pub masks: SourceSpec,
    /// The instance filter.
    pub filter: InstanceFilter,
    /// Start the background model from each camera's reference image.
    pub seed_from_reference: bool,
    /// The box stage's settings (absent: the defaults with the scene's `[boxes.scales]`).
    pub boxes: Option<BoxOptions>,
    /// Fit each class's default body only ([`BoxOptions::one_body_per_class`]).
    pub one_body_per_class: bool,
    /// The tracker's settings.
    pub tracker: TrackerOptions,
    /// A re-identification model (ONNX) whose embeddings of each instance's crop enter the
    /// tracker's association ([`crate::tracking::appearance`]; with the tracker's appearance
    /// options, or their defaults when it has none). `None`: no appearance term.
    pub reid: Option<(PathBuf, crate::masks::reid::ReidOptions)>,
    /// Silhouettes cut by the site's structures (the registered cloud's points above the
    /// ground: poles, signs) are partly hidden ([`crate::boxes::scenery`]).
    pub scenery: bool,
    /// How the trajectories are smoothed (offline RTS, or the live filter's).
    pub smoothing: Smoothing,
    /// Stop each camera after this many frames.
    pub max_frames: Option<u32>,
    /// The static stage's settings.
    pub static_stage: crate::static_stage::pipeline::StaticOptions,
    /// The calibration's settings (for cameras calibrated now).
    pub calibration: crate::calibration::pipeline::PipelineOptions,
    /// Write `scene.rrd` (its `save` is set to `<out>/scene.rrd` when this is true).
    pub rrd: Option<export::rrd::RrdOptions>,
    /// The glTF scene's settings.
    pub glb: export::glb::GlbOptions,
    /// The OpenSCENARIO replay's settings.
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
            one_body_per_class: false,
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
    /// The camera's name.
    pub camera: String,
    /// Frames processed.
    pub frames: u32,
    /// Instances found.
    pub instances: u64,
    /// Boxes fitted.
    pub boxes: u64,
    /// Pixels where the site's structures are seen (see [`TwinOptions::scenery`]), of the
    /// image's.
    pub scenery_px: usize,
    /// The image's pixels.
    pub image_px: usize,
    /// Seconds per stage.
    pub times: StageTimes,
    /// What went wrong without stopping the run (a video that ended early).
    pub warnings: Vec<String>,
}

/// What a run did and wrote.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct TwinSummary {
    /// The scene's name.
    pub scene: String,
    /// Per camera, its figures.
    pub cameras: Vec<CameraFigures>,
    /// Road users in the twin.
    pub road_users: usize,
    /// Rows of `tracks.csv`.
    pub track_rows: u64,
    /// Wall time of the static stage, s.
    pub static_s: f64,
    /// The static stage's result came from `<out>/static/cache.json` (inputs unchanged).
    pub static_cached: bool,
    /// Wall time of the calibrations, s.
    pub calibration_s: f64,
    /// Wall time of the dynamic stage (first frame to last), s.
    pub dynamic_wall_s: f64,
    /// Wall time of the final outputs (summary, GeoJSON, OpenSCENARIO, glTF, Rerun flush), s.
    pub final_outputs_s: f64,
    /// The files written.
    pub outputs: Vec<PathBuf>,
    /// The glTF scene's figures.
    pub glb: Option<GlbFigures>,
    /// Cameras whose calibration came from their file.
    pub cached_calibrations: Vec<String>,
    /// How the box stage was used.
    pub box_stats: BoxStats,
}

/// The glTF scene's figures.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct GlbFigures {
    /// Cloud points.
    pub points: usize,
    /// Nodes.
    pub nodes: usize,
    /// Road users.
    pub road_users: usize,
    /// The animation's length, s.
    pub duration_s: f64,
    /// The file's size, bytes.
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

/// What every step of a run reads.
struct Context<'a> {
    bundle: &'a SceneBundle,
    out: &'a Path,
    opts: &'a TwinOptions,
    st: &'a StaticResult,
    cals: &'a [Calibration],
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
    let t0 = Instant::now();
    let (st, cached) = crate::static_stage::cache::run_cached(bundle, out, &opts.static_stage)?;
    summary.static_cached = cached;
    summary.static_s = t0.elapsed().as_secs_f64();

    let t0 = Instant::now();
    let cals = calibrations(bundle, root, &opts.calibration, &mut summary)?;
    summary.calibration_s = t0.elapsed().as_secs_f64();

    let cx = Context {
        bundle,
        out,
        opts,
        st: &st,
        cals: &cals,
    };
    let camera_names: Vec<String> = cfg.cameras.iter().map(|c| c.name.clone()).collect();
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
    let mut rrd = open_recording(&cx, &scene)?;

    let t0 = Instant::now();
    let (trajectories, tracks) = dynamic(&cx, &mut scene, rrd.as_mut(), &mut summary, on_frame)?;
    summary.dynamic_wall_s = t0.elapsed().as_secs_f64();

    let t0 = Instant::now();
    write_outputs(&cx, trajectories, tracks, &scene, rrd, &mut summary)?;
    summary.final_outputs_s = t0.elapsed().as_secs_f64();
    let text = serde_json::to_string_pretty(&summary).expect("the summary serialises");
    crate::formats::atomic::write_bytes(&out.join("run.json"), text.as_bytes())?;
    Ok(summary)
}

/// Every camera's calibration: its file when it is at least as new as scene.toml, made now
/// and written otherwise ([`Policy::Fresh`]).
fn calibrations(
    bundle: &SceneBundle,
    root: &Path,
    options: &crate::calibration::pipeline::PipelineOptions,
    summary: &mut TwinSummary,
) -> Result<Vec<Calibration>, TwinError> {
    let policy = Policy::Fresh(options.clone());
    let mut cals = Vec::new();
    for c in &bundle.config.cameras {
        let loaded = crate::calibration::load(bundle, root, &c.name, &policy)?;
        if matches!(loaded.origin, Origin::File(_)) {
            summary.cached_calibrations.push(c.name.clone());
        }
        cals.push(loaded.calibration);
    }
    Ok(cals)
}

/// The recording's writer with the static scene (the cloud, the GCPs, every camera with its
/// reference image) logged, when a recording is asked for.
fn open_recording(
    cx: &Context,
    scene: &SceneInfo,
) -> Result<Option<export::rrd::RrdWriter>, TwinError> {
    let Some(r) = &cx.opts.rrd else {
        return Ok(None);
    };
    let mut r = r.clone();
    r.save = Some(export::rrd::rrd_path(cx.out));
    let mut w = export::rrd::RrdWriter::create(scene, &r)?;
    w.log_static_scene(Some(&cx.st.cloud_enu), &cx.st.registration.gcps, scene)?;
    for (c, cal) in cx.bundle.config.cameras.iter().zip(cx.cals) {
        let reference = image::open(cx.bundle.resolve(&c.image))
            .ok()
            .map(|i| i.to_rgb8());
        w.add_camera(
            &c.name,
            cal,
            &export::enu_from_camera(cal, &cx.st.frame)?,
            reference.as_ref(),
        )?;
    }
    Ok(Some(w))
}

/// What the camera threads are given, from the run's options.
fn camera_settings(opts: &TwinOptions) -> CameraSettings {
    CameraSettings {
        spec: opts.masks.clone(),
        filter: opts.filter.clone(),
        seed_from_reference: opts.seed_from_reference,
        max_frames: opts.max_frames,
        preview: opts
            .rrd
            .as_ref()
            .filter(|r| r.image_scale > 0.0)
            .map(|r| (r.image_scale, r.jpeg_quality)),
        reid: opts.reid.clone(),
        queue_frames: opts.queue_frames,
    }
}

/// Per camera, the site's structures as it sees them (none when the run leaves them out or
/// the cloud has none), with their share of the image in the camera's figures.
fn scenery_of(cx: &Context, summary: &mut TwinSummary) -> Vec<Option<Scenery>> {
    let structures = if cx.opts.scenery {
        cx.st
            .structure_points_in_crs(crate::boxes::scenery::MIN_HEIGHT_M)
    } else {
        Vec::new()
    };
    let scenery: Vec<Option<Scenery>> = cx
        .cals
        .iter()
        .map(|cal| (!structures.is_empty()).then(|| Scenery::from_points_in_crs(cal, &structures)))
        .collect();
    for (figures, (s, cal)) in summary.cameras.iter_mut().zip(scenery.iter().zip(cx.cals)) {
        let k = &cal.camera.intrinsics;
        figures.image_px = k.width_px as usize * k.height_px as usize;
        figures.scenery_px = s.as_ref().map_or(0, Scenery::covered_px);
    }
    scenery
}

/// The dynamic stage on the scene clock: every camera's frames through boxes and tracking,
/// `tracks.csv` written as tracks end and the recording frame by frame.
fn dynamic(
    cx: &Context,
    scene: &mut SceneInfo,
    mut rrd: Option<&mut export::rrd::RrdWriter>,
    summary: &mut TwinSummary,
    on_frame: &mut dyn FnMut(usize, u32),
) -> Result<(Vec<Trajectory>, export::tracks::TracksWriter), TwinError> {
    let cfg = &cx.bundle.config;
    let mut clock = SceneClock::start(cx.bundle, cx.cals, &camera_settings(cx.opts));
    summary.cameras = cfg
        .cameras
        .iter()
        .map(|c| CameraFigures {
            camera: c.name.clone(),
            ..Default::default()
        })
        .collect();
    let field = |x: f64, y: f64| cx.st.ground_height_in_crs(x, y);
    let box_options = cx
        .opts
        .boxes
        .clone()
        .unwrap_or_else(|| BoxOptions::default().with_scene(cfg));
    let box_options = if cx.opts.one_body_per_class {
        box_options.one_body_per_class()
    } else {
        box_options
    };
    let scenery = scenery_of(cx, summary);
    let mut tracker_options = cx.opts.tracker.clone();
    if cx.opts.reid.is_some() && tracker_options.appearance.is_none() {
        tracker_options.appearance = Some(Default::default());
    }
    let mut stage = DynamicStage::new(
        cx.cals.iter().collect(),
        GroundHeight::Field(&field),
        box_options,
        tracker_options,
    )
    .with_scenery(scenery.iter().map(Option::as_ref).collect());
    let mut tracks = export::tracks::TracksWriter::create(&cx.out.join("tracks.csv"))?;
    let mut trajectories: Vec<Trajectory> = Vec::new();
    loop {
        let next = clock.next(&mut |c, w| {
            tracing::warn!("{}: {w}", cfg.cameras[c].name);
            summary.cameras[c].warnings.push(w);
        });
        let next = next.map_err(|CameraFailed { camera, source }| TwinError::Camera {
            camera: cfg.cameras[camera].name.clone(),
            source,
        })?;
        let Some(ClockFrame {
            camera: c,
            time_s: t,
            frame: cf,
        }) = next
        else {
            break;
        };
        let fig = &mut summary.cameras[c];
        fig.times.decode_s += cf.decode_s;
        fig.times.masks_s += cf.masks_s;
        fig.times.preview_s += cf.preview_s;
        fig.frames = cf.frame + 1;
        fig.instances += cf.instances.len() as u64;
        let tb = Instant::now();
        let fo = stage.frame(c, cf.frame, t, &cf.instances);
        let fig = &mut summary.cameras[c];
        fig.times.boxes_tracking_s += tb.elapsed().as_secs_f64();
        fig.boxes += fo.boxes.iter().filter(|b| b.is_ok()).count() as u64;
        scene.end_s = scene.end_s.max(t);
        let to = Instant::now();
        let frame = cf.frame;
        if let Some(w) = rrd.as_deref_mut() {
            w.log_frame(&frame_log(&stage, cf, &fo), scene)?;
        }
        for t in stage.tracker.take_finished() {
            if let Some(tr) = trajectory(&t, cx.opts.smoothing) {
                tracks.write(&tr, scene)?;
                trajectories.push(tr);
            }
        }
        summary.cameras[c].times.outputs_s += to.elapsed().as_secs_f64();
        on_frame(c, frame + 1);
    }
    clock.join();
    summary.box_stats = stage.stats;
    for tr in stage.finish(cx.opts.smoothing) {
        tracks.write(&tr, scene)?;
        trajectories.push(tr);
    }
    Ok((trajectories, tracks))
}

/// One camera frame for the recording: its image, every instance's outline and box with the
/// track it went to, and the live road users.
fn frame_log(stage: &DynamicStage, cf: CameraFrame, fo: &FrameOutput) -> export::rrd::FrameLog {
    let track_of = |i: usize| {
        fo.assignments
            .iter()
            .find(|a| a.instance == i)
            .and_then(|a| a.track)
            .map(|id| id.0)
    };
    export::rrd::FrameLog {
        camera: fo.camera,
        frame: fo.frame,
        time_s: fo.time_s,
        image_jpeg: cf.jpeg,
        outlines_px: cf
            .instances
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
        road_users: live_road_users(stage, fo.time_s),
    }
}

/// The outputs that need whole trajectories: `tracks.csv` committed, the summary table,
/// GeoJSON, OpenSCENARIO, glTF, and the recording's trajectories.
fn write_outputs(
    cx: &Context,
    mut trajectories: Vec<Trajectory>,
    tracks: export::tracks::TracksWriter,
    scene: &SceneInfo,
    rrd: Option<export::rrd::RrdWriter>,
    summary: &mut TwinSummary,
) -> Result<(), TwinError> {
    let out = cx.out;
    trajectories.sort_by_key(|t| t.id);
    summary.road_users = trajectories.len();
    summary.track_rows = tracks.rows;
    tracks.commit()?;
    summary.outputs.push(out.join("tracks.csv"));
    let rows: Vec<_> = trajectories
        .iter()
        .map(|t| export::tracks::summary(t, scene.camera_names))
        .collect();
    let p = out.join("tracks_summary.csv");
    export::tracks::write_summary(&p, &rows)?;
    summary.outputs.push(p);
    let p = out.join("tracks.geojson");
    export::tracks::write_geojson(&p, &trajectories, scene, 0.5)?;
    summary.outputs.push(p);
    let p = out.join("scenario.xosc");
    export::xosc::write(&p, &trajectories, scene, &cx.opts.xosc)?;
    summary.outputs.push(p);
    let glb_cams: Vec<export::glb::GlbCamera> = cx
        .cals
        .iter()
        .zip(scene.camera_names)
        .map(|(cal, name)| {
            Ok(export::glb::GlbCamera {
                name,
                enu_from_camera: export::enu_from_camera(cal, &cx.st.frame)?,
                intrinsics: &cal.camera.intrinsics,
            })
        })
        .collect::<Result<_, crate::static_stage::crs::CrsError>>()?;
    let p = out.join("scene.glb");
    let g = export::glb::write(
        &p,
        &trajectories,
        Some(&cx.st.cloud_enu),
        &glb_cams,
        scene,
        &cx.opts.glb,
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
        w.log_trajectories(&trajectories, scene)?;
        if let Some(p) = w.finish()? {
            summary.outputs.push(p);
        }
    }
    Ok(())
}
