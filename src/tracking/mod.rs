//! Tracking road users on the ground, in world coordinates, across frames and cameras.
//!
//! Every camera's boxes come in on one scene clock (cameras have their own start and frame
//! rate); each frame of each camera is one [`Tracker::step`]: the tracks are predicted to the
//! frame's time with a CTRV Kalman filter ([`filter`]), associated with the frame's detections,
//! and updated. A road user seen by two cameras is one track: the second camera's detections
//! fall into the gate of the track the first camera made (centralised fusion of the cameras'
//! measurements, one after the other in time order).
//!
//! Measurement noise: the footprint centre's pixel noise carried to the ground through the
//! calibration (it grows with range, most along the view), scaled up for partial views and
//! poor fits; the gates use that. The filter's update adds, for a box whose ground contact is
//! hidden, the size prior's uncertainty along the view ([`hidden_contact_covariance`]): such a
//! box is placed by its apparent size, metres off along the view at range, and should move its
//! track across the view only. A whole view boxed shorter than its track (seen end-on, the
//! length is what a box gets wrong) measures the centre from its near end with the track's
//! length ([`anchored_center`]).
//!
//! Association (one frame), a cascade:
//!
//! 0. Detections beyond the camera's measurement range are left out: those whose footprint
//!    centre's noise, predicted by the calibration, exceeds `max_position_sigma_m` (0.6 m,
//!    about 58 m along the view of the simulator's cameras, 6 m up with f = 1330-1450 px;
//!    partly hidden ones beyond `max_partial_sigma_m` only take part in pass 3).
//! 1. Confident detections (whole silhouettes, and partly hidden or truncated ones fitted with
//!    one-sided lines) against the recently measured tracks: a gate on the Mahalanobis
//!    distance of the footprint centre (chi-square, 2 dof), a distance cap, then Hungarian
//!    assignment ([`crate::geometry::assignment`]) on `d^2 / gate + (1 - IoU)` of the
//!    predicted and the detected footprints, plus a class-disagreement cost. In every pass a
//!    pedestrian's detection never goes to a car's, bus's or truck's track, nor the other way,
//!    where both classes are evidence ([`kinds_differ`]).
//! 2. The confident detections left against tracks lost for a while (DeepSORT's matching
//!    cascade: their wide gates must not take a detection a recent track explains).
//! 3. Low-confidence detections (a poor fit, or a partial view beyond `max_partial_sigma_m`)
//!    against the recent confirmed tracks left (and the tentative tracks such partial views
//!    started), with a tighter gate, as ByteTrack's second pass.
//! 4. A confident detection left over starts a tentative track unless it overlaps a live
//!    track's predicted footprint; so does a partial view beyond the partial range whose
//!    ground contact is seen, but its track is confirmed only once it has lasted
//!    `far_partial_confirm_s` (a road user stopped behind another for the whole scene is
//!    never seen whole).
//! 5. Two confirmed tracks that move together for five steps (one's centre inside the other's
//!    footprint grown by 0.6 m, speeds within 1.5 m/s) are one road user: the younger is
//!    merged into the older (each camera may have started its own before they met). Not two
//!    pedestrians measured in the same camera frame with footprints that barely overlap (two
//!    instances: people walking abreast), nor a pedestrian and a vehicle unless each centre is
//!    inside the other's footprint (a pedestrian walking past a stopped car).
//!
//! Lifecycle (DeepSORT / ByteTrack style, in seconds rather than frames because the cameras'
//! rates differ): a track is confirmed after `confirm_hits` measurements (the seed papers use
//! 3-10 frames), a tentative one is dropped after `tentative_max_misses` expected observations
//! without a measurement (an expected observation: the track's prediction lies inside a camera's
//! view at that camera's frame), and a confirmed one is kept on its prediction for
//! `max_age_s` without a measurement (DeepSORT: 70 frames, 2.3 s at 30 fps; ByteTrack: 30
//! frames), through an occlusion, and picked up again when a detection falls into its gate
//! (the gate grows with the prediction's covariance). Identities are given at confirmation,
//! so tentative tracks do not use up numbers.
//!
//! Measurement noise: each detection's footprint-centre covariance is the camera's pixel noise
//! carried through the inverse of the ground homography's Jacobian at that point
//! ([`position_covariance`]): it grows with the distance from the camera, faster along the
//! viewing ray than across it, as the calibration predicts.
//!
//! Only footprints reach the filter, never image boxes: the image box's centre jumps when the
//! visible face of a vehicle changes (the failure the seed papers report); the footprint of the
//! rectified 3D box does not.

pub mod appearance;
mod association;
pub mod filter;
pub mod kinematics;
mod lifecycle;
pub(crate) mod linear;
mod noise;

pub use association::KIND_GATE_MIN_VOTES;
pub use noise::{hidden_contact_covariance, largest_sigma_m, position_covariance};

use crate::bodies::BodyBelief;
use crate::domain::{RoadUserClass, TrackId};
use crate::geometry::polygon::convex_iou;
use filter::{Estimate, FilteredStep, Measurement, Motion, MotionNoise, Prediction};
use nalgebra::{Matrix2, Vector2};

/// One road user detected in one camera frame, on the ground in world (scene CRS) coordinates.
#[derive(Clone, Debug, PartialEq)]
pub struct Detection {
    /// Footprint centre, world x, y (m).
    pub center_xy: Vector2<f64>,
    /// Ground height under it, world z (m).
    pub z: f64,
    /// Footprint corners, counter-clockwise seen from above.
    pub footprint_xy: [Vector2<f64>; 4],
    /// Heading of the box's length axis, rad counter-clockwise from x (`None`: not measured,
    /// e.g. a pedestrian whose box heading is its body's, not its walking direction).
    pub heading_rad: Option<f64>,
    /// Length, width, height, m.
    pub size_m: [f64; 3],
    /// The detection's class.
    pub class: RoadUserClass,
    /// Weight of the class in the track's vote: 1 for a class from the mask source, less for
    /// a class from the box's size.
    pub class_weight: f64,
    /// Covariance of the footprint centre from the pixel noise, m^2 (what the measurement
    /// range is judged by).
    pub position_cov: Matrix2<f64>,
    /// Covariance added along the view when the box's ground contact is hidden, m^2 (zero
    /// otherwise): see [`hidden_contact_covariance`].
    pub hidden_contact_cov: Matrix2<f64>,
    /// The silhouette's lowest point was hidden ([`crate::boxes::RoadUserBox`]'s).
    pub ground_contact_hidden: bool,
    /// Unit direction on the ground from the camera to the footprint centre (`None`: not
    /// known); what tells the box's near end from its far one ([`anchored_center`]).
    pub view_xy: Option<Vector2<f64>>,
    /// How far the box can be trusted.
    pub quality: DetectionQuality,
    /// Index of the instance in its frame (for the caller's bookkeeping).
    pub instance: usize,
    /// The instance's appearance embedding, unit length, when a re-identification model gave
    /// one ([`appearance`]).
    pub embedding: Option<std::sync::Arc<[f32]>>,
    /// Each body type's log-likelihood when the box stage chose among them (a whole
    /// silhouette; `crate::boxes::RoadUserBox::body_log_lik`): what updates the track's
    /// [`BodyBelief`].
    pub body_log_lik: Option<[f64; crate::bodies::MAX_ENTRIES]>,
}

/// How far a detection's box can be trusted, from the box stage's flags.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum DetectionQuality {
    /// No flag: a whole silhouette, well fitted.
    Clean,
    /// Partly hidden by a road user nearer the camera or cut by the image border: fitted with
    /// one-sided lines where the silhouette was cut, less certain.
    Partial,
    /// No box explains the silhouette well (outline far off), or the box's size is no single
    /// road user's ([`crate::boxes::size_is_one_road_users`]).
    PoorFit,
}

impl DetectionQuality {
    /// Confident detections start tracks and match lost ones; the others only update recent
    /// tracks (ByteTrack's second pass).
    pub fn confident(self) -> bool {
        self != DetectionQuality::PoorFit
    }
}

/// Noise and lifecycle settings of one kind of road user.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClassSettings {
    /// Process noise of the motion model.
    pub motion: MotionNoise,
    /// Heading measurement standard deviation, rad (`None`: headings not used).
    pub heading_sigma_rad: Option<f64>,
    /// Initial speed standard deviation, m/s.
    pub initial_speed_sigma: f64,
}

/// Everything the tracker can be told.
#[derive(Clone, Debug, PartialEq)]
pub struct TrackerOptions {
    /// Chi-square gate on the footprint centre's Mahalanobis distance (2 dof; 13.8 = 99.9 %).
    pub gate_chi2: f64,
    /// The gate for low-confidence detections (chi-square, 2 dof; 6.0 = 95 %).
    pub low_confidence_gate_chi2: f64,
    /// Tracks measured within this time are matched first, s.
    pub recent_s: f64,
    /// A detection farther than `max_jump_m + max_jump_growth_mps x (time since the track's
    /// last measurement) + 3 sigma` (the detection's own noise) from a track's prediction is
    /// never its own, whatever the track's covariance.
    pub max_jump_m: f64,
    /// ... its growth per second since that measurement, m/s.
    pub max_jump_growth_mps: f64,
    /// A detection overlapping a live track's predicted footprint by more than this IoU does
    /// not start a track.
    pub new_track_max_iou: f64,
    /// Two confirmed tracks, one's centre inside the other's footprint grown by this (m) on
    /// every side, at speeds within `merge_max_speed_diff_mps` for `merge_steps` steps in a
    /// row are one road user: the younger is merged into the older (see the module comment
    /// for when they are not).
    pub merge_min_distance_m: f64,
    /// ... the speed difference allowed, m/s.
    pub merge_max_speed_diff_mps: f64,
    /// ... the steps in a row.
    pub merge_steps: u32,
    /// Weight of `1 - IoU` in the association cost (the distance term has weight 1).
    pub iou_weight: f64,
    /// Cost added when the detection's class differs from the track's vote.
    pub class_mismatch_cost: f64,
    /// Measurements, from any camera, to confirm a track (6: about three frames of each of two
    /// overlapping cameras; the seed papers use 3-10 frames).
    pub confirm_hits: u32,
    /// A tentative track is dropped after this many expected observations in a row without a
    /// measurement.
    pub tentative_max_misses: u32,
    /// A confirmed track is deleted this long after its last measurement, s.
    pub max_age_s: f64,
    /// Pixel noise of a footprint centre, px (1 sigma), carried to the ground per detection.
    pub pixel_sigma_px: f64,
    /// Detections whose footprint-centre noise (the larger axis of its covariance, from
    /// `pixel_sigma_px` through the ground homography) exceeds this are beyond the camera's
    /// measurement range and left out, m. 0.6 m with 1.5 px is about 58 m along the view of
    /// a camera 6 m up with a 1400 px focal length; farther, boxes are metres off too often
    /// and a track following them jumps between road users.
    pub max_position_sigma_m: f64,
    /// Partly hidden or truncated detections noisier than this (m) neither start tracks nor
    /// match lost ones (their boxes are metres off as often as not there); they update recent
    /// confirmed tracks only, as a poor fit does (left out altogether, the frames of a tracked
    /// road user seen partly hidden at range are lost).
    pub max_partial_sigma_m: f64,
    /// Partial views beyond `max_partial_sigma_m` whose ground contact is seen may start a
    /// track of their own when none explains them (a car stopped for the whole scene behind
    /// another, a bus cut by the image's edge: boxed within a metre, but never whole), which
    /// they then update while it is tentative; it is confirmed only after `confirm_hits`
    /// measurements over at least this long, s (a metres-off box of a moment does not last
    /// that long). `None`: they never start one. On the tracking test 1 s gave MOTA 91.3 %,
    /// IDF1 95.1 %, 4 switches (without: 87.5 %, 93.2 %, 3); 0.5 s 90.3 %, 94.4 %, 7 switches;
    /// 2 s 90.7 %, 94.9 %, 3 switches. Views whose contact is hidden, allowed too, started
    /// tracks metres off barely visible road users (MOTA 88.2 %).
    pub far_partial_confirm_s: Option<f64>,
    /// Floor of the footprint centre's noise on the ground, m.
    pub min_position_sigma_m: f64,
    /// Measurement noise multiplier of occluded detections (and of their heading's).
    pub uncertain_noise_factor: f64,
    /// Measurement noise multiplier of low-confidence detections (truncated, poorly fitted).
    pub low_confidence_noise_factor: f64,
    /// Settings of cars, buses and trucks.
    pub vehicle: ClassSettings,
    /// Settings of bicyclists and motorcyclists.
    pub two_wheeler: ClassSettings,
    /// Settings of pedestrians.
    pub pedestrian: ClassSettings,
    /// The appearance term of the association ([`appearance`]): `None` (the default), or how
    /// the embeddings of detections that carry one gate and weigh their pairs.
    pub appearance: Option<appearance::AppearanceOptions>,
}

impl Default for TrackerOptions {
    fn default() -> Self {
        TrackerOptions {
            gate_chi2: 13.8,
            low_confidence_gate_chi2: 6.0,
            recent_s: 0.25,
            max_jump_m: 2.5,
            max_jump_growth_mps: 3.0,
            new_track_max_iou: 0.05,
            merge_min_distance_m: 0.6,
            merge_max_speed_diff_mps: 1.5,
            merge_steps: 5,
            iou_weight: 1.0,
            class_mismatch_cost: 0.5,
            confirm_hits: 6,
            tentative_max_misses: 2,
            max_age_s: 2.0,
            pixel_sigma_px: 1.5,
            min_position_sigma_m: 0.08,
            far_partial_confirm_s: Some(1.0),
            max_position_sigma_m: 0.6,
            max_partial_sigma_m: 0.35,
            uncertain_noise_factor: 3.0,
            low_confidence_noise_factor: 6.0,
            vehicle: ClassSettings {
                motion: MotionNoise {
                    sigma_accel: 3.0,
                    sigma_lateral: 0.5,
                    sigma_yaw_accel: 0.8,
                },
                heading_sigma_rad: Some(6f64.to_radians()),
                initial_speed_sigma: 12.0,
            },
            two_wheeler: ClassSettings {
                motion: MotionNoise {
                    sigma_accel: 3.0,
                    sigma_lateral: 0.8,
                    sigma_yaw_accel: 1.5,
                },
                heading_sigma_rad: Some(12f64.to_radians()),
                initial_speed_sigma: 6.0,
            },
            pedestrian: ClassSettings {
                motion: MotionNoise {
                    sigma_accel: 1.5,
                    sigma_lateral: 1.0,
                    sigma_yaw_accel: 3.0,
                },
                heading_sigma_rad: None,
                initial_speed_sigma: 1.5,
            },
            appearance: None,
        }
    }
}

impl TrackerOptions {
    /// The settings of a class's kind.
    pub fn settings(&self, class: RoadUserClass) -> &ClassSettings {
        match class {
            RoadUserClass::Pedestrian => &self.pedestrian,
            RoadUserClass::Bicyclist | RoadUserClass::Motorcyclist => &self.two_wheeler,
            _ => &self.vehicle,
        }
    }
}

/// How many of a track's latest sizes its median is taken over (a bounded cost per detection
/// however long the track).
pub const SIZE_SAMPLES: usize = 61;

/// Lifecycle state of a track.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TrackState {
    /// Started, not yet confirmed (no identity).
    Tentative,
    /// Confirmed: it has an identity and is reported.
    Confirmed,
}

/// One step of a track's history: at one camera frame, measured or predicted.
#[derive(Clone, Debug, PartialEq)]
pub struct TrackStep {
    /// Scene-clock time, s.
    pub time_s: f64,
    /// The camera whose frame this is.
    pub camera: usize,
    /// That camera's frame.
    pub frame: u32,
    /// The filter's estimate after this step and the prediction into it.
    pub filtered: FilteredStep,
    /// Whether a detection updated the track here (`false`: the prediction bridged a gap).
    pub measured: bool,
    /// The detection's instance index in its frame, when measured.
    pub instance: Option<usize>,
    /// The process noise of the prediction into this step.
    pub noise: MotionNoise,
    /// What the detection told the filter (`None` where the prediction bridged a gap, and at
    /// a track's first step, whose estimate the detection started).
    pub measurement: Option<Measurement>,
}

/// One view's box size (length, width, height) and the camera that saw it.
#[derive(Clone, Copy, Debug, PartialEq)]
struct SizeSample {
    size_m: [f64; 3],
    camera: usize,
}

/// A road user's track.
#[derive(Clone, Debug, PartialEq)]
pub struct Track {
    /// Given at confirmation; `None` while tentative.
    pub id: Option<TrackId>,
    /// Tentative or confirmed.
    pub state: TrackState,
    /// The filter's current estimate.
    pub estimate: Estimate,
    /// Time of the estimate, s.
    pub last_time_s: f64,
    /// Time of the last measurement, s.
    pub last_measured_s: f64,
    /// Measurements so far.
    pub hits: u32,
    misses: u32,
    class_votes: [f64; 6],
    /// The latest [`SIZE_SAMPLES`] sizes of whole and of partial views, and their median.
    sizes: std::collections::VecDeque<SizeSample>,
    sizes_uncertain: std::collections::VecDeque<SizeSample>,
    size_median: [f64; 3],
    /// The running average of its detections' embeddings ([`appearance`]; empty when none
    /// carried one).
    pub appearance: appearance::Appearance,
    /// Height of the ground under it at the last measurement, m.
    pub z: f64,
    /// Its history, one step per camera frame it was in.
    pub steps: Vec<TrackStep>,
    /// Cameras that measured the track, by index.
    pub cameras: Vec<usize>,
    /// Started by a partial view beyond the partial range (see
    /// [`TrackerOptions::far_partial_confirm_s`]).
    far_start: bool,
    /// Its belief over its class's body types, from its whole views.
    body: Option<BodyBelief>,
}

impl Track {
    /// The class with the most votes.
    pub fn class(&self) -> RoadUserClass {
        let mut best = 0;
        for (i, v) in self.class_votes.iter().enumerate() {
            if *v > self.class_votes[best] {
                best = i;
            }
        }
        RoadUserClass::ALL[best]
    }

    /// Its belief over its class's body types ([`BodyBelief`]), once a whole view has
    /// updated it.
    pub fn body_belief(&self) -> Option<BodyBelief> {
        self.body.filter(|b| b.class == self.class())
    }

    /// Updates the body-type belief with a whole view of the track's class.
    fn add_body_evidence(&mut self, det: &Detection) {
        let Some(ll) = det.body_log_lik else {
            return;
        };
        if det.class != self.class() {
            return;
        }
        let b = match &mut self.body {
            Some(b) if b.class == det.class => b,
            other => other.insert(BodyBelief::prior(det.class)),
        };
        b.update(&ll);
    }

    /// Length, width, height: the median of the latest whole views' sizes (of the partial
    /// views' when there is none).
    pub fn size_m(&self) -> [f64; 3] {
        self.size_median
    }

    /// The track's size when its whole views measure it: at least [`ANCHOR_MIN_WHOLE_VIEWS`]
    /// of them, agreeing on their length ([`whole_lengths_agree`]). The
    /// length whole views are re-centred on ([`anchored_center`]) and the size the box stage
    /// fits a partly hidden silhouette of the road user with ([`crate::boxes::TrackHint`]).
    pub fn whole_size_m(&self) -> Option<[f64; 3]> {
        (self.sizes.len() >= ANCHOR_MIN_WHOLE_VIEWS && whole_lengths_agree(self))
            .then_some(self.size_median)
    }

    /// A detection's size, among the trusted ones when its silhouette was whole.
    fn add_size(&mut self, det: &Detection, camera: usize) {
        let v = if det.quality == DetectionQuality::Clean {
            &mut self.sizes
        } else {
            &mut self.sizes_uncertain
        };
        v.push_back(SizeSample {
            size_m: det.size_m,
            camera,
        });
        if v.len() > SIZE_SAMPLES {
            v.pop_front();
        }
        self.update_size();
    }

    fn update_size(&mut self) {
        let src = if self.sizes.is_empty() {
            &self.sizes_uncertain
        } else {
            &self.sizes
        };
        let mut v: Vec<f64> = Vec::with_capacity(src.len());
        for (k, o) in self.size_median.iter_mut().enumerate() {
            v.clear();
            v.extend(src.iter().map(|s| s.size_m[k]));
            // By selection, not a sort: every update of every track comes here.
            *o = crate::geometry::median(&mut v).unwrap_or(0.0);
        }
    }

    /// The footprint of an estimate with the track's size, counter-clockwise.
    pub fn footprint(&self, e: &Estimate) -> [Vector2<f64>; 4] {
        footprint(e.position(), e.x[filter::PSI], self.size_m())
    }
}

/// The footprint centre a detection measures for its track. A box's length along the view is
/// its least certain dimension: a vehicle seen from behind (or ahead) shows its length only as
/// the thin strip of its top face, and a box fitted short moves its centre back along the view
/// by half of what it lost, while its near end (the face whose ground contact the image shows)
/// stays put. A whole view of a road user with a length axis that is shorter than its track's
/// length (the median of the track's whole views) is re-centred on its near end: the centre
/// moves along the box's axis, away from the camera, by half the missing length, weighted by
/// how far the axis points along the view (|cos| of the angle between the axis and the view on
/// the ground: seen broadside a road user shows its length, and neither end is the near one).
///
/// Only shorter boxes (end-on the top face's strip is what gets lost), by at most
/// [`ANCHOR_MAX_MISSING`] of the length, of tracks whose whole views agree on their length
/// ([`whole_lengths_agree`]). A partial view keeps its centre (its near end may be the hidden
/// one), as does a box turned away from the track's heading or one of a track with too few
/// whole views.
fn anchored_center(track: &Track, det: &Detection) -> Vector2<f64> {
    let (Some(h), Some(view)) = (det.heading_rad, det.view_xy) else {
        return det.center_xy;
    };
    if det.quality != DetectionQuality::Clean {
        return det.center_xy;
    }
    if (h - track.estimate.x[filter::PSI]).sin().abs() > ANCHOR_MAX_TURN_RAD.sin() {
        return det.center_xy;
    }
    let Some([length_m, _, _]) = track.whole_size_m() else {
        return det.center_xy;
    };
    let missing_m = length_m - det.size_m[0];
    if missing_m <= 0.0 || missing_m > ANCHOR_MAX_MISSING * length_m {
        return det.center_xy;
    }
    // The box's axis, pointing away from the camera.
    let mut u = Vector2::new(h.cos(), h.sin());
    if u.dot(&view) < 0.0 {
        u = -u;
    }
    det.center_xy + u * (u.dot(&view) * missing_m / 2.0)
}

/// Whether a track's whole views agree on their length: the median absolute deviation of
/// each camera's views from that camera's median within [`ANCHOR_MAX_LENGTH_SPREAD`] of the
/// track's length. With the background model's masks a "whole" silhouette may be a blob of two
/// road users one frame and a fragment the next, and such a track has no length to re-centre
/// boxes on. Each camera against itself: two cameras foreshorten a road user differently, each
/// steadily, and a track seen by both would otherwise never count as measured. A camera with
/// under [`ANCHOR_MIN_CAMERA_VIEWS`] whole views deviates from the track's length.
fn whole_lengths_agree(track: &Track) -> bool {
    let length_m = track.size_m()[0];
    let mut dev: Vec<f64> = Vec::with_capacity(track.sizes.len());
    let mut lengths: Vec<f64> = Vec::with_capacity(track.sizes.len());
    for &camera in &track.cameras {
        lengths.clear();
        lengths.extend(
            track
                .sizes
                .iter()
                .filter(|s| s.camera == camera)
                .map(|s| s.size_m[0]),
        );
        // A camera's median of one or two views is those views: they deviate from the
        // track's length instead.
        let m = if lengths.len() >= ANCHOR_MIN_CAMERA_VIEWS {
            crate::geometry::median(&mut lengths).unwrap_or(length_m)
        } else {
            length_m
        };
        dev.extend(lengths.iter().map(|l| (l - m).abs()));
    }
    crate::geometry::median(&mut dev).is_some_and(|d| d <= ANCHOR_MAX_LENGTH_SPREAD * length_m)
}

/// Whole views a track needs before its length re-centres its boxes ([`anchored_center`]).
const ANCHOR_MIN_WHOLE_VIEWS: usize = 5;
/// Whole views of one camera before their own median is what they deviate from.
const ANCHOR_MIN_CAMERA_VIEWS: usize = 3;
/// The most of its track's length a box may lack and be re-centred: a box half as long is
/// another road user's, or a fragment, not a foreshortened view (the truck of highway seed 2
/// lacked 28 %).
const ANCHOR_MAX_MISSING: f64 = 0.35;
/// How far a track's whole views may disagree on its length ([`whole_lengths_agree`]), as a
/// fraction of it: 0.03 let tracks of the background model's merged blobs re-centre their boxes
/// (the end-to-end test's MOTA 54.0 -> 46.1 %, 54.7 % at 0.02), at no cost in the exact masks'
/// speeds.
const ANCHOR_MAX_LENGTH_SPREAD: f64 = 0.02;
/// A box turned further than this from its track's heading keeps its centre.
const ANCHOR_MAX_TURN_RAD: f64 = 0.35;

/// How a track has moved over the last [`MOTION_WINDOW_S`] or more as one camera measured it
/// (from its measurement there to `position`, this camera's new one, of covariance `r`);
/// `None` when it has moved less than [`MOTION_MIN_DISPLACEMENT_M`] or too little for its noise
/// ([`MOTION_MIN_SPEED_SIGMAS`], [`MOTION_MAX_DIRECTION_SIGMA_RAD`]), or when this camera's last
/// measurement that old is more than twice [`MOTION_WINDOW_S`] back. One camera's: two cameras'
/// boxes of one road user may be offset from each other by their fits.
fn measured_motion(
    track: &Track,
    camera: usize,
    time_s: f64,
    position: &Vector2<f64>,
    r: &Matrix2<f64>,
) -> Option<Motion> {
    // Back through the steps no further than twice the window (the other camera's may lie
    // between this one's).
    let then = track
        .steps
        .iter()
        .rev()
        .take_while(|s| s.time_s >= time_s - 2.0 * MOTION_WINDOW_S)
        .find(|s| s.camera == camera && s.measured && s.time_s <= time_s - MOTION_WINDOW_S)?;
    // A track's first step holds no measurement: its estimate is the detection's.
    let (then_xy, then_cov) = match &then.measurement {
        Some(m) => (m.position, m.position_cov),
        None => (
            then.filtered.filtered.position(),
            then.filtered.filtered.position_cov(),
        ),
    };
    if (position - then_xy).norm() < MOTION_MIN_DISPLACEMENT_M {
        return None;
    }
    Motion::between(&then_xy, &then_cov, position, r, time_s - then.time_s).filter(|m| {
        m.speed_mps >= MOTION_MIN_SPEED_SIGMAS * m.speed_sigma_mps
            && m.direction_sigma_rad <= MOTION_MAX_DIRECTION_SIGMA_RAD
    })
}

/// Whether a measured motion contradicts a direction (rad; modulo pi for an axis): turned from
/// it by more than [`MOTION_MAX_DISAGREEMENT_RAD`] and 2.5 of its standard deviations.
fn contradicts(motion: &Motion, direction_rad: f64, modulo_pi: bool) -> bool {
    let diff = if modulo_pi {
        filter::wrap_axis_angle(direction_rad - motion.direction_rad)
    } else {
        filter::wrap_angle(direction_rad - motion.direction_rad)
    };
    diff.abs() > MOTION_MAX_DISAGREEMENT_RAD.max(2.5 * motion.direction_sigma_rad)
}

/// How far back a track's motion is measured ([`measured_motion`]), s.
const MOTION_WINDOW_S: f64 = 0.15;
/// The least displacement that tells a track's direction of motion, m, the least speed in its
/// standard deviations, and the largest standard deviation of the direction, rad.
const MOTION_MIN_DISPLACEMENT_M: f64 = 1.0;
const MOTION_MIN_SPEED_SIGMAS: f64 = 2.0;
const MOTION_MAX_DIRECTION_SIGMA_RAD: f64 = 0.2;
/// A whole view's box whose axis is turned further than this (and than 2.5 standard deviations
/// of the direction) from its track's measured motion ([`measured_motion`]) measures the
/// motion's direction instead of its own heading; a tentative track whose state moves in a
/// direction turned as far from it restarts from the motion ([`Estimate::restart_motion`],
/// replayed by the offline smoother's filter). The box stage's heading, unless searched or
/// given by the track, is the traffic direction's: a road user crossing the traffic would have
/// its filter's heading pinned there, its prediction falling behind and its track breaking.
/// The restart only for tentative tracks, the motion only from whole views, significant
/// ([`MOTION_MIN_SPEED_SIGMAS`], [`MOTION_MAX_DIRECTION_SIGMA_RAD`]) and contradicting the box's
/// heading (without these conditions, held-out highway seed 4 had 138 more false positives);
/// the heading for every track, so that a track whose boxes stay turned does not break once
/// confirmed (`boxes_at_a_wrong_heading_do_not_pin_the_track`).
const MOTION_MAX_DISAGREEMENT_RAD: f64 = 0.5;

/// Two pedestrian tracks measured in the same camera frame are one pedestrian only when their
/// footprints overlap by more than this IoU (side-by-side pedestrians' boxes overlap by about
/// 0.25).
const MERGE_SAME_FRAME_MIN_IOU: f64 = 0.4;

/// A tentative track becomes confirmed and gets the next identity.
fn confirm(track: &mut Track, next_id: &mut u32) {
    if track.state == TrackState::Tentative {
        track.state = TrackState::Confirmed;
        track.id = Some(TrackId(*next_id));
        *next_id += 1;
    }
}

/// Footprint corners counter-clockwise from rear-right (as [`crate::geometry::box3d::GroundBox`]).
pub fn footprint(center: Vector2<f64>, heading_rad: f64, size_m: [f64; 3]) -> [Vector2<f64>; 4] {
    let (s, c) = heading_rad.sin_cos();
    let u = Vector2::new(c, s) * (size_m[0] / 2.0);
    let v = Vector2::new(-s, c) * (size_m[1] / 2.0);
    [
        center - u - v,
        center + u - v,
        center + u + v,
        center - u + v,
    ]
}

/// Which detection went to which track in one step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Assignment {
    /// The detection's instance in its frame.
    pub instance: usize,
    /// The track's identity, `None` while it is tentative.
    pub track: Option<TrackId>,
}

/// The multi-camera tracker.
#[derive(Clone)]
pub struct Tracker {
    /// The tracker's settings.
    pub options: TrackerOptions,
    live: Vec<Track>,
    finished: Vec<Track>,
    next_id: u32,
    /// Steps in a row that pairs of confirmed tracks (identities, older first) moved together.
    together: std::collections::HashMap<(u32, u32), u32>,
}

impl Tracker {
    /// An empty tracker.
    pub fn new(options: TrackerOptions) -> Tracker {
        Tracker {
            options,
            live: Vec::new(),
            finished: Vec::new(),
            next_id: 1,
            together: std::collections::HashMap::new(),
        }
    }

    /// Live tracks (tentative and confirmed).
    pub fn live(&self) -> &[Track] {
        &self.live
    }

    /// One camera frame: predict every track to `time_s`, associate `detections`, update,
    /// start tracks, age and delete. `sees(xy)` says whether a ground point is inside this
    /// camera's view (a track there without a detection counts as missed). Frames must come
    /// in time order across cameras (a few milliseconds out of order are tolerated).
    pub fn step(
        &mut self,
        camera: usize,
        frame: u32,
        time_s: f64,
        detections: &[Detection],
        sees: &dyn Fn(Vector2<f64>) -> bool,
    ) -> Vec<Assignment> {
        let at = lifecycle::At {
            camera,
            frame,
            time_s,
        };
        let noises: Vec<MotionNoise> = self
            .live
            .iter()
            .map(|t| self.options.settings(t.class()).motion)
            .collect();
        let preds: Vec<Prediction> = self
            .live
            .iter()
            .zip(&noises)
            .map(|(t, noise)| t.estimate.predict(time_s - t.last_time_s, noise))
            .collect();
        let footprints: Vec<[Vector2<f64>; 4]> = self
            .live
            .iter()
            .zip(&preds)
            .map(|(t, p)| t.footprint(&p.estimate))
            .collect();
        let confident: Vec<bool> = detections
            .iter()
            .map(|d| association::is_confident(d, &self.options))
            .collect();
        let (track_det, det_taken) = self.associate(&association::Frame {
            time_s,
            detections,
            confident: &confident,
            preds: &preds,
            footprints: &footprints,
        });
        let starts = self.starts(detections, &confident, &det_taken, &footprints);

        let mut out = Vec::new();
        let mut keep = vec![true; self.live.len()];
        for (t, pred) in preds.into_iter().enumerate() {
            match track_det[t] {
                Some(d) => out.push(self.update(t, pred, noises[t], &detections[d], at)),
                None if sees(pred.estimate.position()) => {
                    keep[t] = self.coast(t, pred, noises[t], at);
                }
                None => {}
            }
        }
        // Two confirmed tracks on one road user (each camera's boxes made their own before
        // they met, or a partly hidden box started a second): merged into the older once they
        // have moved together for `merge_steps` steps.
        self.merge_duplicates(time_s, &mut keep);
        self.age(time_s, &mut keep);
        for (d, det) in detections.iter().enumerate() {
            if starts[d] {
                out.push(self.spawn(det, !confident[d], at));
            }
        }
        out
    }

    /// Which detections start tracks: a confident detection left over (in range, not a poor
    /// fit), or a far partial view whose ground contact is seen, unless it overlaps a tracked
    /// road user's predicted footprint (a second detection of the same road user).
    fn starts(
        &self,
        detections: &[Detection],
        confident: &[bool],
        det_taken: &[bool],
        footprints: &[[Vector2<f64>; 4]],
    ) -> Vec<bool> {
        let opts = &self.options;
        let far_partial = |d: usize| {
            opts.far_partial_confirm_s.is_some()
                && !confident[d]
                && detections[d].quality == DetectionQuality::Partial
                && !detections[d].ground_contact_hidden
        };
        detections
            .iter()
            .enumerate()
            .map(|(d, det)| {
                !det_taken[d]
                    && (confident[d] || far_partial(d))
                    && footprints
                        .iter()
                        .all(|f| convex_iou(f, &det.footprint_xy) <= opts.new_track_max_iou)
            })
            .collect()
    }

    /// Confirmed tracks that have ended (deleted after `max_age_s`), taken out: a long video's
    /// tracks can be written as they end instead of all at the end.
    pub fn take_finished(&mut self) -> Vec<Track> {
        std::mem::take(&mut self.finished)
    }

    /// Ends every live track: the confirmed ones (with those already finished and not taken),
    /// in order of identity.
    pub fn finish(mut self) -> Vec<Track> {
        let mut out = std::mem::take(&mut self.finished);
        out.extend(
            self.live
                .drain(..)
                .filter(|t| t.state == TrackState::Confirmed),
        );
        out.sort_by_key(|t| t.id);
        out
    }
}

#[cfg(test)]
mod tracker_tests {
    use super::kinematics::Smoothing;
    use super::*;

    /// A detection at (x, y) with a 5 cm position noise.
    fn det(x: f64, y: f64, size_m: [f64; 3], class: RoadUserClass, instance: usize) -> Detection {
        let center = Vector2::new(x, y);
        Detection {
            center_xy: center,
            z: 0.0,
            footprint_xy: footprint(center, 0.0, size_m),
            heading_rad: (class != RoadUserClass::Pedestrian).then_some(0.0),
            size_m,
            class,
            class_weight: 1.0,
            position_cov: Matrix2::identity() * 0.05f64.powi(2),
            hidden_contact_cov: Matrix2::zeros(),
            view_xy: None,
            ground_contact_hidden: false,
            quality: DetectionQuality::Clean,
            instance,
            embedding: None,
            body_log_lik: None,
        }
    }

    const PEDESTRIAN: [f64; 3] = [0.3, 0.6, 1.7];
    const CAR: [f64; 3] = [4.5, 1.8, 1.5];

    /// Two cameras at 15 fps each, interleaved: `at(camera, t)` gives the frame's detections.
    fn run(seconds: f64, at: &dyn Fn(usize, f64) -> Vec<Detection>) -> Vec<Track> {
        run_with(TrackerOptions::default(), seconds, at)
    }

    /// [`run`] with these options.
    fn run_with(
        options: TrackerOptions,
        seconds: f64,
        at: &dyn Fn(usize, f64) -> Vec<Detection>,
    ) -> Vec<Track> {
        let mut tracker = Tracker::new(options);
        let frames = (seconds * 15.0) as u32;
        for f in 0..frames {
            for camera in 0..2 {
                let t = f as f64 / 15.0 + camera as f64 / 30.0;
                tracker.step(camera, f, t, &at(camera, t), &|_| true);
            }
        }
        tracker.finish()
    }

    /// The one track of a car along x at `x(t)` over 6 s, seen by camera 0 with `sigma_m` of
    /// Gaussian position noise (per axis, seeded by `seed`), its boxes saying so.
    fn noisy_car_track(seed: u64, sigma_m: f64, x: &dyn Fn(f64) -> f64) -> Track {
        use rand::SeedableRng;
        use rand_distr::{Distribution, Normal};
        let rng = std::cell::RefCell::new(rand::rngs::StdRng::seed_from_u64(seed));
        let normal = Normal::new(0.0, sigma_m).unwrap();
        let mut tracks = run(6.0, &|camera, t| {
            if camera != 0 {
                return Vec::new();
            }
            let mut rng = rng.borrow_mut();
            let (dx, dy) = (normal.sample(&mut *rng), normal.sample(&mut *rng));
            let mut d = det(x(t) + dx, dy, CAR, RoadUserClass::Car, 0);
            d.position_cov = Matrix2::identity() * sigma_m.powi(2);
            vec![d]
        });
        assert_eq!(tracks.len(), 1);
        tracks.remove(0)
    }

    /// A car along x at `speed(t)` (m/s, integrated to `x(t)` by the caller), seen by camera 0
    /// with 15 cm of seeded Gaussian position noise; returns the track and the RMS error of its
    /// smoothed speeds between 1 s and 5 s, with the chosen noise scales and (the same
    /// measurements smoothed at the live filter's noise) without.
    fn noisy_car(x: &dyn Fn(f64) -> f64, speed: &dyn Fn(f64) -> f64) -> ([f64; 2], f64, f64) {
        let track = &noisy_car_track(7, 0.15, x);
        let (chosen, scales) = super::kinematics::most_likely_filter(&track.steps);
        let rms = |est: &[Estimate]| {
            let e: Vec<f64> = track
                .steps
                .iter()
                .zip(est)
                .filter(|(s, _)| (1.0..5.0).contains(&s.time_s))
                .map(|(s, e)| (e.velocity().norm() - speed(s.time_s)).powi(2))
                .collect();
            (e.iter().sum::<f64>() / e.len() as f64).sqrt()
        };
        let recorded: Vec<FilteredStep> = track.steps.iter().map(|s| s.filtered).collect();
        (
            scales,
            rms(&filter::rts_smooth(&chosen)),
            rms(&filter::rts_smooth(&recorded)),
        )
    }

    #[test]
    fn short_whole_boxes_seen_end_on_are_recentred_on_their_near_end() {
        // A car along x at 10 m/s: whole 4.5 m boxes for 2 s, then for 1 s boxes 1 m short
        // whose far end was lost (their centres 0.5 m nearer the camera), seen along the view
        // driving away or towards the camera, broadside, or partly hidden. A 30 cm noise lets
        // the short boxes into the track's gate. Returns each measured centre's offset from the
        // truth.
        let measured = |view: Vector2<f64>, quality: DetectionQuality| {
            let tracks = run(3.0, &|camera, t| {
                if camera != 0 {
                    return Vec::new();
                }
                let x = 10.0 * t;
                let mut d = if t < 2.0 {
                    det(x, 0.0, CAR, RoadUserClass::Car, 0)
                } else {
                    let c = Vector2::new(x, 0.0) - view * 0.5;
                    let mut d = det(c.x, c.y, [3.5, 1.8, 1.5], RoadUserClass::Car, 0);
                    d.quality = quality;
                    d
                };
                d.view_xy = Some(view);
                d.position_cov = Matrix2::identity() * 0.3f64.powi(2);
                vec![d]
            });
            assert_eq!(tracks.len(), 1);
            let offsets: Vec<Vector2<f64>> = tracks[0]
                .steps
                .iter()
                .filter(|s| s.time_s >= 2.0)
                .filter_map(|s| Some(s.measurement?.position - Vector2::new(10.0 * s.time_s, 0.0)))
                .collect();
            assert_eq!(offsets.len(), 15);
            offsets
        };
        let near = |o: &[Vector2<f64>], x: f64, y: f64| {
            o.iter().all(|e| (e - Vector2::new(x, y)).norm() < 1e-9)
        };
        let away = measured(Vector2::new(1.0, 0.0), DetectionQuality::Clean);
        assert!(near(&away, 0.0, 0.0), "{away:?}");
        let towards = measured(Vector2::new(-1.0, 0.0), DetectionQuality::Clean);
        assert!(near(&towards, 0.0, 0.0), "{towards:?}");
        // Broadside the box's centre stands: its length is seen, neither end is the near one.
        let broadside = measured(Vector2::new(0.0, 1.0), DetectionQuality::Clean);
        assert!(near(&broadside, 0.0, -0.5), "{broadside:?}");
        // A partial view keeps its centre: its near end may be the one hidden.
        let partial = measured(Vector2::new(1.0, 0.0), DetectionQuality::Partial);
        assert!(near(&partial, -0.5, 0.0), "{partial:?}");
    }

    #[test]
    fn offline_smoothing_chooses_the_noise_the_motion_has() {
        // Cruising at 12 m/s: a low acceleration noise, and steadier speeds than the live
        // filter's noise gives (0.2 chosen: 0.027 m/s RMS against 0.077).
        let (scales, chosen, live) = noisy_car(&|t| 12.0 * t, &|_| 12.0);
        assert!(scales[0] <= 0.45, "{scales:?}");
        assert!(chosen < 0.7 * live, "{chosen} vs {live}");
        // Braking at 3 m/s^2 from 15 m/s between 2 s and 4 s: the live filter's noise or more,
        // and speeds about as good as its.
        let speed = |t: f64| 15.0 - 3.0 * (t - 2.0).clamp(0.0, 2.0);
        let x = |t: f64| {
            let b = (t - 2.0).clamp(0.0, 2.0);
            15.0 * t - 1.5 * b * b - 6.0 * (t - 4.0).max(0.0)
        };
        let (scales, chosen, live) = noisy_car(&x, &speed);
        assert!(scales[0] >= 1.0, "{scales:?}");
        // (1.5 chosen: 0.130 m/s against 0.123 at the live filter's noise.)
        assert!(chosen <= live * 1.15, "{chosen} vs {live}");
    }

    #[test]
    fn offline_speeds_follow_an_accelerating_car_to_its_track_ends() {
        // From 5 m/s at 1.5 m/s^2 along x for 6 s, seen by one camera with 30 cm of seeded
        // Gaussian position noise. The trajectory's 1-second speeds against the truth's mean
        // speed of each second: every second within 0.4 m/s, the first and last (data on one
        // side only) included; the CTRV smoother alone, with no acceleration in its state, lags
        // in the last second (seeds 1-5: 0.33 / 0.21 / 0.17 / 0.11 / 0.04 m/s off against its
        // 0.53 / 0.35 / 0.40 / 0.36 / 0.11; the first seconds alike, 0.01-0.33 against
        // 0.00-0.35).
        let (mut ours_last, mut ctrv_last) = (0.0, 0.0);
        for seed in 1..=5u64 {
            let track = noisy_car_track(seed, 0.3, &|t| 5.0 * t + 0.75 * t * t);
            let truth = |s: f64| 5.0 + 1.5 * (s + 0.5);
            let errors = |samples: &[super::kinematics::SecondSample]| -> Vec<f64> {
                samples
                    .iter()
                    .map(|s| (s.speed_mps - truth(s.start_s)).abs())
                    .collect()
            };
            let traj = super::kinematics::trajectory(&track, Smoothing::Rts).unwrap();
            let ours = errors(&super::kinematics::one_second_speeds(&traj.points));
            let steps = &track.steps;
            let ctrv = filter::rts_smooth(&super::kinematics::most_likely_filter(steps).0);
            let velocities: Vec<(f64, Vector2<f64>)> = steps
                .iter()
                .zip(&ctrv)
                .map(|(s, e)| (s.time_s, e.velocity()))
                .collect();
            let theirs = errors(&super::kinematics::second_speeds(&velocities));
            assert_eq!(ours.len(), 6, "{ours:?}");
            assert_eq!(theirs.len(), 6, "{theirs:?}");
            assert!(ours.iter().all(|e| *e < 0.4), "seed {seed}: {ours:?}");
            ours_last += ours[5] * ours[5];
            ctrv_last += theirs[5] * theirs[5];
        }
        assert!(
            ours_last < 0.5 * ctrv_last,
            "last seconds' squared error {ours_last} against the CTRV smoother's {ctrv_last}"
        );
    }

    #[test]
    fn trajectories_report_speeds_as_magnitudes() {
        // A pedestrian walking towards -x. The same track with every state described from the
        // other end (heading + pi, speed negated: what the smoother can give near a stop) must
        // give the same trajectory: speeds >= 0, the heading the direction of motion.
        let tracks = run(3.0, &|camera, t| {
            if camera != 0 {
                return Vec::new();
            }
            vec![det(-1.4 * t, 0.0, PEDESTRIAN, RoadUserClass::Pedestrian, 0)]
        });
        assert_eq!(tracks.len(), 1);
        let mut flipped = tracks[0].clone();
        for s in &mut flipped.steps {
            s.filtered.filtered.flip();
        }
        for smoothing in [Smoothing::Rts, Smoothing::Causal] {
            let a = super::kinematics::trajectory(&tracks[0], smoothing).unwrap();
            let b = super::kinematics::trajectory(&flipped, Smoothing::Causal).unwrap();
            for tr in [&a, &b] {
                assert!(
                    tr.points.iter().all(|p| p.speed_mps >= 0.0),
                    "{smoothing:?}"
                );
                let last = tr.points.last().unwrap();
                assert!((last.speed_mps - 1.4).abs() < 0.2, "{}", last.speed_mps);
                assert!(filter::wrap_angle(last.heading_rad - std::f64::consts::PI).abs() < 0.2);
            }
        }
    }

    #[test]
    fn each_camera_s_whole_views_agree_on_a_length_with_themselves() {
        // A truck driving along +x at 8 m/s, whole in both cameras: the first boxes it
        // 6.2 m long, the second 6.8 m (each foreshortens it its own way, steadily, as highway
        // seed 2's cameras did), each within 2 cm. Its length is measured (the median, 6.2 or
        // 6.8 m: the cameras' views alternate); pooled, the views' deviations from it are
        // 0.3 m, 5 % of it, and the track would never count as measured. A blob that is one
        // truck one frame and two the next, 5 m and 8 m long in one camera, has no length.
        let truck = |length_m: f64| [length_m, 2.4, 3.2];
        let jitter = |t: f64| 0.02 * (7.0 * t).sin();
        let tracks = run(2.0, &|camera, t| {
            let length_m = if camera == 0 { 6.2 } else { 6.8 } + jitter(t);
            vec![det(8.0 * t, 0.0, truck(length_m), RoadUserClass::Truck, 0)]
        });
        assert_eq!(tracks.len(), 1);
        assert_eq!(tracks[0].cameras.len(), 2);
        let [length_m, _, _] = tracks[0].whole_size_m().expect("a measured length");
        assert!((6.1..=6.9).contains(&length_m), "{length_m}");

        let tracks = run(2.0, &|camera, t| {
            if camera != 0 {
                return Vec::new();
            }
            let f = (t * 15.0).round() as u32;
            let length_m = if f.is_multiple_of(2) { 5.0 } else { 8.0 } + jitter(t);
            vec![det(8.0 * t, 0.0, truck(length_m), RoadUserClass::Truck, 0)]
        });
        assert_eq!(tracks.len(), 1);
        assert_eq!(tracks[0].whole_size_m(), None);
    }

    #[test]
    fn appearance_keeps_two_cars_that_swap_lanes_unseen_apart() {
        // Two cars side by side at 10 m/s, a red one in the lane at y = 0 and a blue one at
        // y = 3.5 m, both hidden from 1 s to 2 s (behind a truck), during which they swap
        // lanes. Seen again, each stands where the other's track predicts it: the geometry
        // alone swaps their identities (both tracks measure both cars); with the appearance
        // term (the embeddings a re-identification model would give) they do not.
        let red: std::sync::Arc<[f32]> = vec![1.0, 0.0, 0.0].into();
        let blue: std::sync::Arc<[f32]> = vec![0.0, 0.0, 1.0].into();
        let at = |camera: usize, t: f64| {
            if camera != 0 || (1.0..2.0).contains(&t) {
                return Vec::new();
            }
            let (y_red, y_blue) = if t < 1.0 { (0.0, 3.5) } else { (3.5, 0.0) };
            let mut a = det(10.0 * t, y_red, CAR, RoadUserClass::Car, 0);
            a.embedding = Some(red.clone());
            let mut b = det(10.0 * t, y_blue, CAR, RoadUserClass::Car, 1);
            b.embedding = Some(blue.clone());
            vec![a, b]
        };
        // Which cars (instance 0 red, 1 blue) each confirmed track measured.
        let cars = |tracks: &[Track]| -> Vec<std::collections::BTreeSet<usize>> {
            tracks
                .iter()
                .filter(|t| t.id.is_some())
                .map(|t| t.steps.iter().filter_map(|s| s.instance).collect())
                .collect()
        };
        let without = cars(&run(3.0, &at));
        assert!(
            without.iter().any(|c| c.len() == 2),
            "the geometry alone swaps them: {without:?}"
        );
        let options = TrackerOptions {
            appearance: Some(Default::default()),
            ..Default::default()
        };
        // Each track takes its own car back (the gap's growth of the covariance lets a lane
        // away into the gate): two tracks, one car each.
        let mut with = cars(&run_with(options, 3.0, &at));
        with.sort();
        assert_eq!(with, vec![[0].into(), [1].into()]);
    }

    #[test]
    fn a_pedestrian_detection_never_feeds_a_car_track() {
        // A car driving along +x at 5 m/s is hidden from 1 s to 1.5 s; then a pedestrian
        // steps out where the car's prediction passes. The car's track coasts and picks the
        // car up again; the pedestrian gets its own track, and the car's track never takes it.
        let tracks = run(3.0, &|camera, t| {
            if camera != 0 {
                return Vec::new();
            }
            let mut d = Vec::new();
            if t >= 1.0 {
                d.push(det(5.1, 0.0, PEDESTRIAN, RoadUserClass::Pedestrian, 1));
            }
            if !(1.0..1.5).contains(&t) {
                d.push(det(5.0 * t, 0.0, CAR, RoadUserClass::Car, 0));
            }
            d
        });
        assert_eq!(tracks.len(), 2, "{} tracks", tracks.len());
        for tr in &tracks {
            let instances: std::collections::BTreeSet<usize> =
                tr.steps.iter().filter_map(|s| s.instance).collect();
            assert_eq!(instances.len(), 1, "{:?} fed by {instances:?}", tr.class());
        }
    }

    #[test]
    fn partial_views_at_range_start_tracks_confirmed_only_when_they_last() {
        // A car stopped behind another at range, seen only partly hidden (noise beyond
        // `max_partial_sigma_m`): its track is confirmed after `far_partial_confirm_s`, not
        // after `confirm_hits` measurements; a view whose ground contact is hidden never
        // starts one, nor does a partial view when the option is off.
        let far = |hidden: bool| {
            let mut d = det(40.0, 0.0, CAR, RoadUserClass::Car, 0);
            d.position_cov = Matrix2::identity() * 0.45f64.powi(2);
            d.quality = DetectionQuality::Partial;
            d.ground_contact_hidden = hidden;
            d
        };
        let opts = TrackerOptions::default();
        let wait_s = opts.far_partial_confirm_s.unwrap();
        let run_with = |opts: &TrackerOptions, hidden: bool| {
            let mut tracker = Tracker::new(opts.clone());
            let mut confirmed_at = None;
            for f in 0..45u32 {
                let t = f as f64 / 15.0;
                tracker.step(0, f, t, &[far(hidden)], &|_| true);
                if confirmed_at.is_none() && tracker.live().iter().any(|t| t.id.is_some()) {
                    confirmed_at = Some(t);
                }
            }
            confirmed_at
        };
        let at = run_with(&opts, false).expect("confirmed");
        assert!(
            at >= wait_s && at < wait_s + 0.1,
            "confirmed at {at} s, not after {wait_s} s"
        );
        assert_eq!(run_with(&opts, true), None);
        let off = TrackerOptions {
            far_partial_confirm_s: None,
            ..opts.clone()
        };
        assert_eq!(run_with(&off, false), None);
        // A clean view there is confirmed after `confirm_hits` frames.
        let mut tracker = Tracker::new(opts.clone());
        for f in 0..opts.confirm_hits {
            let mut d = far(false);
            d.quality = DetectionQuality::Clean;
            tracker.step(0, f, f as f64 / 15.0, &[d], &|_| true);
        }
        assert!(tracker.live().iter().any(|t| t.id.is_some()));
    }

    #[test]
    fn pedestrians_walking_side_by_side_stay_two() {
        // 0.35 m apart (shoulder to shoulder), both seen by camera 0 in every frame.
        let tracks = run(4.0, &|camera, t| {
            if camera != 0 {
                return Vec::new();
            }
            let x = 1.4 * t;
            vec![
                det(x, 0.0, PEDESTRIAN, RoadUserClass::Pedestrian, 0),
                det(x, 0.35, PEDESTRIAN, RoadUserClass::Pedestrian, 1),
            ]
        });
        assert_eq!(
            tracks.len(),
            2,
            "{:?}",
            tracks.iter().map(|t| t.id).collect::<Vec<_>>()
        );
        assert!(
            tracks.iter().all(|t| t.hits >= 55),
            "{:?}",
            tracks.iter().map(|t| t.hits).collect::<Vec<_>>()
        );
    }

    #[test]
    fn a_pedestrian_walking_past_a_stopped_car_is_not_merged_into_it() {
        // The car is seen by camera 1 only and the pedestrian by camera 0 only (never in the same
        // frame); the pedestrian walks at 1.2 m/s along the car's side, 0.3 m from it.
        let tracks = run(4.0, &|camera, t| match camera {
            0 => vec![det(
                -3.0 + 1.2 * t,
                1.35,
                PEDESTRIAN,
                RoadUserClass::Pedestrian,
                0,
            )],
            _ => vec![det(0.0, 0.0, CAR, RoadUserClass::Car, 0)],
        });
        let classes: Vec<_> = tracks.iter().map(|t| t.class()).collect();
        assert_eq!(classes.len(), 2, "{classes:?}");
        assert!(classes.contains(&RoadUserClass::Pedestrian), "{classes:?}");
    }

    #[test]
    fn one_car_tracked_by_each_camera_becomes_one_track() {
        // Camera 1's boxes start 6 m ahead of camera 0's (no footprint overlap: it starts its
        // own track) and come within 1 m of them after 2 s (the cameras' calibrations disagree
        // by more than the tracks' gates there).
        let tracks = run(5.0, &|camera, t| {
            let x = 10.0 * t;
            let off = if camera == 1 {
                (6.0 - 2.5 * t).max(1.0)
            } else {
                0.0
            };
            vec![det(x + off, 0.0, CAR, RoadUserClass::Car, 0)]
        });
        assert_eq!(
            tracks.len(),
            1,
            "{:?}",
            tracks.iter().map(|t| (t.id, t.hits)).collect::<Vec<_>>()
        );
        assert_eq!(tracks[0].cameras.len(), 2);
    }
}

#[cfg(test)]
mod motion_tests {
    use super::*;

    /// A motorcyclist crossing the traffic at 8 m/s along -y, seen by one camera, its boxes
    /// at the traffic direction's heading (130 degrees, 40 off its motion modulo pi) in every
    /// frame, 0.15 m uncertain across the motion and 0.45 m along it (it moves along the
    /// view; the positions themselves exact): one track, moving the way it does. Without the
    /// motion check six tracks; with it for tentative tracks only, the track breaks once
    /// confirmed.
    #[test]
    fn boxes_at_a_wrong_heading_do_not_pin_the_track() {
        let size = [1.5, 0.5, 1.5];
        let heading = 130f64.to_radians();
        let mut tracker = Tracker::new(TrackerOptions::default());
        for f in 0..45u32 {
            let t = f as f64 / 15.0;
            let center = Vector2::new(0.0, -8.0 * t);
            let det = Detection {
                center_xy: center,
                z: 0.0,
                footprint_xy: footprint(center, heading, size),
                heading_rad: Some(heading),
                size_m: size,
                class: RoadUserClass::Motorcyclist,
                class_weight: 1.0,
                position_cov: Matrix2::new(0.15f64.powi(2), 0.0, 0.0, 0.45f64.powi(2)),
                hidden_contact_cov: Matrix2::zeros(),
                view_xy: Some(Vector2::new(0.0, -1.0)),
                ground_contact_hidden: false,
                quality: DetectionQuality::Clean,
                instance: 0,
                embedding: None,
                body_log_lik: None,
            };
            tracker.step(0, f, t, &[det], &|_| true);
        }
        let tracks = tracker.finish();
        assert_eq!(
            tracks.len(),
            1,
            "{:?}",
            tracks.iter().map(|t| (t.id, t.hits)).collect::<Vec<_>>()
        );
        let v = tracks[0].estimate.velocity();
        assert!((v - Vector2::new(0.0, -8.0)).norm() < 0.5, "velocity {v:?}");
    }
}
