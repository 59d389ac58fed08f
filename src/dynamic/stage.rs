//! Per camera frame: the box of every instance (fitted with what its track says of it), its
//! detection on the ground, and the tracker's step.

use super::detection::{camera_sees, detection_of, is_poor};
use crate::boxes::{
    box_of, box_of_hinted, BoxOptions, GroundHeight, RoadUserBox, Scenery, TrackHint,
};
use crate::calibration::Calibration;
use crate::domain::RoadUserClass;
use crate::geometry::box3d::BoxError;
use crate::masks::Instance;
use crate::tracking::filter::{transition, PSI, V, X, Y};
use crate::tracking::kinematics::{trajectory, Smoothing, Trajectory};
use crate::tracking::{Assignment, Tracker, TrackerOptions};
use nalgebra::Vector2;

/// A confirmed track's heading is given to the box stage when it moves at least this fast, m/s
/// (slower, the direction of travel is noise).
pub const HINT_MIN_SPEED_MPS: f64 = 1.5;
/// ... and when its predicted footprint centre is within this distance of where the
/// instance's lowest point meets the ground, m.
pub const HINT_MAX_DISTANCE_M: f64 = 4.0;

/// A box fitted at its track's heading whose size is more than this far from its class's size
/// prior ([`RoadUserBox::size_misfit_sigma`], RMS sigmas) is fitted again at the box stage's
/// own heading, and the box nearer the prior is kept: seen end-on, a heading a little off is
/// taken up by the length and the height. 1 sigma: tracking test MOTA 91.3 -> 92.7 % (0.5 and
/// 2 sigma: 92.3 and 92.4 %).
pub const HINT_MAX_SIZE_MISFIT: f64 = 1.0;

/// A confirmed track where it is predicted at a frame's time (state only, no covariance).
struct PredictedTrack {
    centre: Vector2<f64>,
    half_length_m: f64,
    /// When it moves at least [`HINT_MIN_SPEED_MPS`].
    heading_rad: Option<f64>,
    /// Its size when its whole views measure it ([`crate::tracking::Track::whole_size_m`]).
    whole_size_m: Option<[f64; 3]>,
    class: RoadUserClass,
    /// Its belief over its class's body types.
    body: Option<crate::bodies::BodyBelief>,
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
        body: t.body,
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
    /// The camera's index.
    pub camera: usize,
    /// The camera's frame.
    pub frame: u32,
    /// Scene-clock time, s.
    pub time_s: f64,
    /// Per instance, its box (or why there is none).
    pub boxes: Vec<Result<RoadUserBox, BoxError>>,
    /// Which instance went to which track.
    pub assignments: Vec<Assignment>,
    /// Per instance, the track id its source gave it (mask files from a tracker or the
    /// simulator): for evaluation, never used for tracking.
    pub source_ids: Vec<Option<crate::domain::TrackId>>,
}

/// Boxes and tracking over the frames of several cameras (give them in time order;
/// [`super::feeds::run`] and [`super::clock::SceneClock`] merge cameras for you).
pub struct DynamicStage<'a> {
    cals: Vec<&'a Calibration>,
    /// Per camera, the site's structures as it sees them (see [`DynamicStage::with_scenery`]).
    scenery: Vec<Option<&'a Scenery>>,
    ground: GroundHeight<'a>,
    box_options: BoxOptions,
    /// The multi-camera tracker.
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
    /// A stage over cameras calibrated by `cals` (by camera index), the ground given by `ground`.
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
                let (x, _) = transition(&t.estimate.x, time_s - t.last_time_s);
                let moving = x[V] >= HINT_MIN_SPEED_MPS;
                PredictedTrack {
                    centre: Vector2::new(x[X], x[Y]),
                    half_length_m: t.size_m()[0] / 2.0,
                    heading_rad: moving.then_some(x[PSI]),
                    whole_size_m: t.whole_size_m(),
                    class: t.class(),
                    body: t.body_belief(),
                }
            })
            .collect()
    }

    /// Instance `i`'s box, fitted with its track's hint ([`track_hint`]); a hint that does not
    /// explain the silhouette (a wrong neighbour's track, a road user turning on the spot)
    /// gives way to the box stage's own heading and size prior, and one that explains it with
    /// a size implausible for the class ([`HINT_MAX_SIZE_MISFIT`]) is checked against it: the
    /// box nearer the class's size prior is kept.
    fn box_with_hint(
        &mut self,
        cal: &Calibration,
        scenery: Option<&Scenery>,
        instances: &[Instance],
        i: usize,
        tracks: &[PredictedTrack],
    ) -> Result<RoadUserBox, BoxError> {
        let hint = track_hint(cal, &instances[i], tracks, &self.box_options);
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
        b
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
            let b = self.box_with_hint(cal, scenery, instances, i, &tracks);
            self.stats.searched += b.as_ref().is_ok_and(|b| b.heading_searched) as u64;
            match b {
                Ok(b) => {
                    let mut d = detection_of(&b, cal, i, &self.tracker.options);
                    d.embedding = instances[i].embedding.clone();
                    dets.push(d);
                    boxes.push(Ok(b));
                }
                Err(e) => boxes.push(Err(e)),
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
