//! The dynamic stage after the masks: per camera frame, the box of every instance, the
//! detections on the ground, and the tracker; cameras merged on the scene clock.

use super::kinematics::{trajectory, Smoothing, Trajectory};
use super::{
    position_covariance, Assignment, Detection, DetectionQuality, Tracker, TrackerOptions,
};
use crate::boxes::{
    box_of, box_of_hinted, BoxFlag, BoxOptions, ClassSource, GroundHeight, RoadUserBox, Scenery,
    TrackHint,
};
use crate::calibration::Calibration;
use crate::domain::RoadUserClass;
use crate::masks::{FrameRef, Instance, MaskError, MaskSource};
use nalgebra::{Matrix2, Point3, Vector2};

/// A confirmed track's heading is given to the box stage when it moves at least this fast, m/s
/// (slower, the direction of travel is noise).
pub const HINT_MIN_SPEED_MPS: f64 = 1.5;
/// ... and when its predicted footprint centre is within this distance of where the
/// instance's lowest point meets the ground, m.
pub const HINT_MAX_DISTANCE_M: f64 = 4.0;

/// A box fitted at its track's heading whose size is more than this far from its class's size
/// prior ([`RoadUserBox::size_misfit_sigma`], RMS sigmas) is fitted again at the box stage's
/// own heading, and the box nearer the prior is kept. A road user seen end-on shows its length
/// only by its roof's far edge, so a heading a little off is taken up by the length and the
/// height: in the tracking test a car 4.5 m long, its track's heading 10-16 degrees off, was
/// boxed 2.3 m long and 1.9 m high for two seconds, 1 m off (and, fitted at that heading, the
/// box kept its track's heading wrong). With the check: MOTA 91.3 -> 92.7 %, IDF1 95.1 ->
/// 96.3 % (0.5 and 2 sigma gave 92.3 and 92.4 %).
pub const HINT_MAX_SIZE_MISFIT: f64 = 1.0;

/// The detection of a road user's box, with the camera's measurement noise (the size prior
/// the box was fitted with places a box whose ground contact is hidden). A box whose size no
/// single road user has ([`crate::boxes::size_is_one_road_users`]: the background model's
/// merged blobs, a queue of cars boxed as one 7-18 m "truck" under 2 m high) is not confident,
/// as a poorly fitted one is: it may update a recent track but starts none. Over the twelve
/// eval scenes (`tools/eval_scenes.sh`, background-model masks) mean MOTA 42.6 -> 44.4 %, HOTA
/// 59.5 -> 60.6 %, IDF1 72.1 -> 72.2 %, false positives 9047 -> 8281, misses 5201 -> 5577 (per
/// scene -15.7 to +16.4 points, eight of the twelve up: a merged box's track had sat within the
/// 2 m matching distance of one of its cars); on the tracking test's exact masks no figure
/// moved (one partly hidden car boxed 6.28 m long and 1.24 m high is the only box it takes).
/// Counting a cut box's width too (no road user is wider than 3.2 m) gave 44.9 % over the
/// scenes but cost the exact masks' highway seed 1 14 frames (partly hidden trucks boxed
/// 3.2-4.1 m wide); boxes under 2.2 m high counted long from 7.5 m instead of 6.2 m, 42.6 %.
pub fn detection_of(
    b: &RoadUserBox,
    cal: &Calibration,
    instance: usize,
    opts: &TrackerOptions,
) -> Detection {
    let f = &b.footprint_world;
    let center = Vector2::new(
        (f[0][0] + f[1][0] + f[2][0] + f[3][0]) / 4.0,
        (f[0][1] + f[1][1] + f[2][1] + f[3][1]) / 4.0,
    );
    let z = (f[0][2] + f[1][2] + f[2][2] + f[3][2]) / 4.0;
    let g = &b.ground_box;
    let one_road_user =
        crate::boxes::size_is_one_road_users(g.length_m, g.width_m, g.height_m, b.silhouette_cut);
    let quality = if is_poor(b) || !one_road_user {
        DetectionQuality::PoorFit
    } else if b.flags.is_empty() {
        DetectionQuality::Clean
    } else {
        DetectionQuality::Partial
    };
    let size_m = [g.length_m, g.width_m, g.height_m];
    // The view on the ground, from the camera to the footprint centre.
    let cam = cal.camera.center_in_world();
    let off = &cal.world_offset;
    let ray = Vector2::new(center.x - off.x - cam.x, center.y - off.y - cam.y);
    let hidden_contact_cov = match (b.ground_contact_hidden, &b.prior) {
        (true, Some(prior)) => {
            super::hidden_contact_covariance(ray, cam.z - (z - off.z), size_m, prior)
        }
        _ => Matrix2::zeros(),
    };
    Detection {
        center_xy: center,
        z,
        footprint_xy: [0, 1, 2, 3].map(|k| Vector2::new(f[k][0], f[k][1])),
        heading_rad: (b.class != RoadUserClass::Pedestrian).then_some(g.heading_rad),
        size_m,
        class: b.class,
        class_weight: match b.class_source {
            ClassSource::MaskSource => 1.0,
            ClassSource::Size => 0.5,
        },
        position_cov: position_covariance(
            &cal.image_from_ground,
            g.center,
            opts.pixel_sigma_px,
            opts.min_position_sigma_m,
        ),
        hidden_contact_cov,
        ground_contact_hidden: b.ground_contact_hidden,
        view_xy: ray.try_normalize(1e-9),
        quality,
        instance,
        embedding: None,
    }
}

/// Whether a world ground point is inside a camera's image.
pub fn camera_sees(cal: &Calibration, xy: Vector2<f64>, z: f64) -> bool {
    let o = cal.world_offset;
    let p = Point3::new(xy.x - o.x, xy.y - o.y, z - o.z);
    cal.camera
        .project(&p)
        .is_some_and(|px| cal.camera.intrinsics.contains(px))
}

fn is_poor(b: &RoadUserBox) -> bool {
    b.flags.iter().any(|f| matches!(f, BoxFlag::PoorFit { .. }))
}

/// A confirmed track where it is predicted at a frame's time (state only, no covariance).
struct PredictedTrack {
    centre: Vector2<f64>,
    half_length_m: f64,
    /// When it moves at least [`HINT_MIN_SPEED_MPS`].
    heading_rad: Option<f64>,
    /// Its size when its whole views measure it ([`super::Track::whole_size_m`]).
    whole_size_m: Option<[f64; 3]>,
    class: RoadUserClass,
}

/// What the box stage should know of an instance's road user, from the confirmed track
/// predicted nearest to where the instance's lowest pixel meets the ground (within
/// [`HINT_MAX_DISTANCE_M`] of its footprint's near end): its heading, when it moves, and its
/// size, when its whole views measure it and the instance's class is the track's (a partly
/// hidden silhouette is fitted with it, [`crate::boxes::TrackHint`]). `tracks` as
/// [`DynamicStage::predicted_tracks`] gives them.
fn track_hint(
    cal: &Calibration,
    inst: &Instance,
    tracks: &[PredictedTrack],
    opts: &BoxOptions,
) -> TrackHint {
    let Some(t) = nearest_track(cal, inst, tracks) else {
        return TrackHint::default();
    };
    TrackHint {
        heading_rad: t.heading_rad,
        size_prior: t
            .whole_size_m
            .filter(|_| inst.class == Some(t.class))
            .map(|s| opts.known_size_prior(t.class, s)),
    }
}

/// The track of [`track_hint`].
fn nearest_track<'t>(
    cal: &Calibration,
    inst: &Instance,
    tracks: &'t [PredictedTrack],
) -> Option<&'t PredictedTrack> {
    let bb = inst.bbox();
    let px = Vector2::new((bb.x0 + bb.x1) as f64 / 2.0, bb.y1 as f64);
    let g = cal.ground_from_ideal_px(cal.camera.intrinsics.ideal_from_px(px).ok()?)?;
    let ground = Vector2::new(g.x + cal.world_offset.x, g.y + cal.world_offset.y);
    let mut best: Option<(f64, &PredictedTrack)> = None;
    for t in tracks {
        // The lowest pixel is the near end of the footprint: allow half the length.
        let d = (t.centre - ground).norm() - t.half_length_m;
        if d < HINT_MAX_DISTANCE_M && best.is_none_or(|(bd, _)| d < bd) {
            best = Some((d, t));
        }
    }
    best.map(|(_, t)| t)
}

/// One camera frame through the dynamic stage.
#[derive(Clone, Debug)]
pub struct FrameOutput {
    pub camera: usize,
    pub frame: u32,
    pub time_s: f64,
    /// Per instance, its box (or why there is none).
    pub boxes: Vec<Result<RoadUserBox, String>>,
    /// Which instance went to which track.
    pub assignments: Vec<Assignment>,
    /// Per instance, the track id its source gave it (mask files from a tracker or the
    /// simulator): for evaluation, never used for tracking.
    pub source_ids: Vec<Option<crate::domain::TrackId>>,
}

/// Boxes and tracking over the frames of several cameras (give them in time order; [`run`]
/// merges cameras for you).
pub struct DynamicStage<'a> {
    cals: Vec<&'a Calibration>,
    /// Per camera, the site's structures as it sees them (see [`DynamicStage::with_scenery`]).
    scenery: Vec<Option<&'a Scenery>>,
    ground: GroundHeight<'a>,
    box_options: BoxOptions,
    pub tracker: Tracker,
    /// How the box stage was used.
    pub stats: BoxStats,
}

/// Counts of the box stage's work in a [`DynamicStage`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct BoxStats {
    /// Instances fitted.
    pub fits: u64,
    /// ... of them with a track's heading.
    pub hinted: u64,
    /// ... of them partly hidden and fitted with their track's size.
    pub size_hinted: u64,
    /// ... fitted again without it (the hint did not explain the silhouette).
    pub refits: u64,
    /// ... fitted again without it because the hint gave a size implausible for the class
    /// ([`HINT_MAX_SIZE_MISFIT`]).
    pub size_refits: u64,
    /// ... of them whose box without the hint was kept.
    pub size_refits_kept: u64,
    /// Boxes whose heading was searched (the outline or the size was off at the traffic or
    /// the track's direction).
    pub searched: u64,
}

impl<'a> DynamicStage<'a> {
    pub fn new(
        cals: Vec<&'a Calibration>,
        ground: GroundHeight<'a>,
        box_options: BoxOptions,
        tracker_options: TrackerOptions,
    ) -> DynamicStage<'a> {
        DynamicStage {
            scenery: vec![None; cals.len()],
            cals,
            ground,
            box_options,
            tracker: Tracker::new(tracker_options),
            stats: BoxStats::default(),
        }
    }

    /// The site's structures as each camera sees them (by camera index; `None`: none known):
    /// silhouettes they cut are partly hidden ([`crate::boxes::scenery`]).
    pub fn with_scenery(mut self, scenery: Vec<Option<&'a Scenery>>) -> DynamicStage<'a> {
        assert_eq!(
            scenery.len(),
            self.cals.len(),
            "one scenery entry per camera"
        );
        self.scenery = scenery;
        self
    }

    /// Where the confirmed tracks are predicted at `time_s`, for [`track_hint`].
    fn predicted_tracks(&self, time_s: f64) -> Vec<PredictedTrack> {
        self.tracker
            .live()
            .iter()
            .filter(|t| t.id.is_some())
            .map(|t| {
                let (x, _) = super::filter::transition(&t.estimate.x, time_s - t.last_time_s);
                let moving = x[super::filter::V] >= HINT_MIN_SPEED_MPS;
                PredictedTrack {
                    centre: Vector2::new(x[super::filter::X], x[super::filter::Y]),
                    half_length_m: t.size_m()[0] / 2.0,
                    heading_rad: moving.then_some(x[super::filter::PSI]),
                    whole_size_m: t.whole_size_m(),
                    class: t.class(),
                }
            })
            .collect()
    }

    /// One camera frame's instances.
    pub fn frame(
        &mut self,
        camera: usize,
        frame: u32,
        time_s: f64,
        instances: &[Instance],
    ) -> FrameOutput {
        let cal = self.cals[camera];
        let scenery = self.scenery[camera];
        let tracks = self.predicted_tracks(time_s);
        let mut boxes = Vec::with_capacity(instances.len());
        let mut dets = Vec::with_capacity(instances.len());
        for i in 0..instances.len() {
            let hint = track_hint(cal, &instances[i], &tracks, &self.box_options);
            let heading = hint.heading_rad;
            let mut b = box_of_hinted(
                instances,
                i,
                cal,
                scenery,
                hint,
                self.ground,
                &self.box_options,
            );
            self.stats.fits += 1;
            self.stats.hinted += heading.is_some() as u64;
            self.stats.size_hinted +=
                (hint.size_prior.is_some() && b.as_ref().is_ok_and(|b| b.silhouette_cut)) as u64;
            // A hint that does not explain the silhouette (a wrong neighbour's track, a road
            // user turning on the spot) gives way to the box stage's own heading (and size
            // prior: the track may be another road user's). One that
            // explains it with a size implausible for the class is checked against it: the
            // box nearer the class's size prior is kept.
            let hinted_misfit = b
                .as_ref()
                .ok()
                .filter(|b| !is_poor(b))
                .map(|b| b.size_misfit_sigma().unwrap_or(0.0));
            let implausible = hinted_misfit.is_some_and(|m| m > HINT_MAX_SIZE_MISFIT);
            if heading.is_some() && (hinted_misfit.is_none() || implausible) {
                let own = box_of(
                    instances,
                    i,
                    cal,
                    scenery,
                    None,
                    self.ground,
                    &self.box_options,
                );
                if implausible {
                    self.stats.size_refits += 1;
                    let nearer = own.as_ref().is_ok_and(|o| {
                        !is_poor(o)
                            && o.size_misfit_sigma().unwrap_or(0.0) < hinted_misfit.unwrap_or(0.0)
                    });
                    if nearer {
                        self.stats.size_refits_kept += 1;
                        b = own;
                    }
                } else {
                    self.stats.refits += 1;
                    b = own;
                }
            }
            self.stats.searched += b.as_ref().is_ok_and(|b| b.heading_searched) as u64;
            match b {
                Ok(b) => {
                    let mut d = detection_of(&b, cal, i, &self.tracker.options);
                    d.embedding = instances[i].embedding.clone();
                    dets.push(d);
                    boxes.push(Ok(b));
                }
                Err(e) => boxes.push(Err(e.to_string())),
            }
        }
        let sees = |xy: Vector2<f64>| camera_sees(cal, xy, cal.world_offset.z);
        let assignments = self.tracker.step(camera, frame, time_s, &dets, &sees);
        FrameOutput {
            camera,
            frame,
            time_s,
            boxes,
            assignments,
            source_ids: instances.iter().map(|i| i.track_id).collect(),
        }
    }

    /// Every confirmed track's trajectory.
    pub fn finish(self, smoothing: Smoothing) -> Vec<Trajectory> {
        self.tracker
            .finish()
            .iter()
            .filter_map(|t| trajectory(t, smoothing))
            .collect()
    }
}

/// One camera's input.
pub struct CameraFeed<'a> {
    pub calibration: &'a Calibration,
    /// The site's structures as this camera sees them, when known.
    pub scenery: Option<&'a Scenery>,
    /// Scene-clock time of frame 0, s.
    pub start_s: f64,
    pub fps: f64,
    pub frame_count: u32,
    /// A source that does not need pixels (mask files); sources that do are fed by the video
    /// route of `roadtwin run`.
    pub source: Box<dyn MaskSource + 'a>,
}

/// Runs the dynamic stage over every camera's frames in scene-clock order; `on_frame` sees each
/// frame's output.
pub fn run(
    feeds: Vec<CameraFeed>,
    ground: GroundHeight,
    box_options: BoxOptions,
    tracker_options: TrackerOptions,
    smoothing: Smoothing,
    on_frame: &mut dyn FnMut(&FrameOutput),
) -> Result<Vec<Trajectory>, MaskError> {
    let cals: Vec<&Calibration> = feeds.iter().map(|f| f.calibration).collect();
    let scenery = feeds.iter().map(|f| f.scenery).collect();
    let mut stage =
        DynamicStage::new(cals, ground, box_options, tracker_options).with_scenery(scenery);
    let mut feeds = feeds;
    let mut next = vec![0u32; feeds.len()];
    // The next frame on the scene clock, over every camera.
    let next_frame = |feeds: &[CameraFeed], next: &[u32]| {
        feeds
            .iter()
            .enumerate()
            .filter(|(c, f)| next[*c] < f.frame_count)
            .map(|(c, f)| (c, f.start_s + next[c] as f64 / f.fps))
            .min_by(|a, b| a.1.total_cmp(&b.1))
    };
    while let Some((c, t)) = next_frame(&feeds, &next) {
        let f = next[c];
        next[c] += 1;
        let feed = &mut feeds[c];
        let (w, h) = (
            feed.calibration.camera.intrinsics.width_px,
            feed.calibration.camera.intrinsics.height_px,
        );
        let instances = feed.source.instances(&FrameRef {
            index: crate::domain::FrameIdx(f),
            width: w,
            height: h,
            bgr: &[],
            half_bgr: None,
        })?;
        let out = stage.frame(c, f, t, &instances);
        on_frame(&out);
    }
    Ok(stage.finish(smoothing))
}
