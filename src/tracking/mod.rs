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
pub mod filter;
pub mod kinematics;
pub mod linear;
pub mod pipeline;

use crate::domain::{RoadUserClass, TrackId};
use crate::geometry::assignment::{self, CostMatrix};
use crate::geometry::polygon::convex_iou;
use filter::{Cov, Estimate, FilteredStep, Measurement, Motion, MotionNoise, Prediction, State};
use nalgebra::{Matrix2, Matrix3, Vector2, Vector3, Vector5};
use std::f64::consts::PI;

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
    pub max_jump_growth_mps: f64,
    /// A detection overlapping a live track's predicted footprint by more than this IoU does
    /// not start a track.
    pub new_track_max_iou: f64,
    /// Two confirmed tracks, one's centre inside the other's footprint grown by this (m) on
    /// every side, at speeds within `merge_max_speed_diff_mps` for `merge_steps` steps in a
    /// row are one road user: the younger is merged into the older (see the module comment
    /// for when they are not).
    pub merge_min_distance_m: f64,
    pub merge_max_speed_diff_mps: f64,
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
    pub vehicle: ClassSettings,
    pub two_wheeler: ClassSettings,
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
    pub fn settings(&self, class: RoadUserClass) -> &ClassSettings {
        match class {
            RoadUserClass::Pedestrian => &self.pedestrian,
            RoadUserClass::Bicyclist | RoadUserClass::Motorcyclist => &self.two_wheeler,
            _ => &self.vehicle,
        }
    }
}

/// The covariance (m^2) of a ground point's position measured in an image through the ground
/// homography `image_from_ground` (ideal pixels from calibration-frame ground x, y) with
/// isotropic pixel noise `sigma_px`: `J^-1 (sigma^2 I) J^-T` with `J` the homography's Jacobian
/// at the point, plus a floor `min_sigma_m^2 I`.
pub fn position_covariance(
    image_from_ground: &Matrix3<f64>,
    ground_xy: Vector2<f64>,
    sigma_px: f64,
    min_sigma_m: f64,
) -> Matrix2<f64> {
    let h = image_from_ground;
    let p = h * Vector3::new(ground_xy.x, ground_xy.y, 1.0);
    let floor = Matrix2::identity() * min_sigma_m * min_sigma_m;
    if p.z.abs() < 1e-12 {
        return floor * 1e6;
    }
    let (u, v) = (p.x / p.z, p.y / p.z);
    // d(u)/d(x, y) = (h0j - u h2j) / w.
    let j = Matrix2::new(
        (h[(0, 0)] - u * h[(2, 0)]) / p.z,
        (h[(0, 1)] - u * h[(2, 1)]) / p.z,
        (h[(1, 0)] - v * h[(2, 0)]) / p.z,
        (h[(1, 1)] - v * h[(2, 1)]) / p.z,
    );
    match j.try_inverse() {
        Some(ji) => ji * ji.transpose() * sigma_px * sigma_px + floor,
        None => floor * 1e6,
    }
}

/// The covariance (m^2) that a box whose ground contact is hidden (its silhouette's bottom
/// cut by a nearer road user or the image border) adds along the camera's view: its range then
/// comes from its apparent size against the class's size prior, so it is uncertain by the
/// range times the prior's relative spread, of the best known of length and width
/// (`sigma / mean`) and of the height seen from above (`sigma_h / (camera height - h)`: the
/// roof's image row at a height one sigma off). From a camera 5.5 m up, a bus 40 m away
/// (width 2.55 +- 0.1 m) is 1.6 m uncertain along the view, a car (height 1.5 +- 0.2 m) 2.0 m,
/// a pedestrian (breadth 0.55 +- 0.1 m) 7.3 m. (The tracking test's stopped bus, its bottom
/// hidden, was boxed 2.5 m nearer than it stood.) `ray_xy` points from the camera to the box
/// on the ground.
pub fn hidden_contact_covariance(
    ray_xy: Vector2<f64>,
    camera_height_m: f64,
    size_m: [f64; 3],
    prior: &crate::geometry::box3d::SizePrior,
) -> Matrix2<f64> {
    let range = ray_xy.norm();
    if range < 1e-9 {
        return Matrix2::zeros();
    }
    let mut rel = f64::INFINITY;
    for k in 0..2 {
        if prior.mean_m[k] > 0.0 {
            rel = rel.min(prior.sigma_m[k] / prior.mean_m[k]);
        }
    }
    let above = camera_height_m - size_m[2];
    if above > 0.5 {
        rel = rel.min(prior.sigma_m[2] / above);
    }
    let sigma = (range * rel).min(50.0);
    let u = ray_xy / range;
    u * u.transpose() * sigma * sigma
}

/// A track's class is settled for [`kinds_differ`] once it has this many votes (a mask
/// source's detection is one vote).
pub const KIND_GATE_MIN_VOTES: f64 = 3.0;

/// Whether a detection is of the other kind than a track, pedestrian against car, bus or
/// truck, where both classes are evidence: the detection's from the mask source (a
/// segmentation model tells a person from a car; a class from the box's size does not) and the
/// track's settled ([`KIND_GATE_MIN_VOTES`]). Such a pair is never associated. (The tracking
/// test's car, hidden for a few frames while it passed a pedestrian on the crossing, took the
/// pedestrian's detections against the class cost and left with a speed 10 km/h off.)
/// Two-wheelers are of neither kind: a rider whose vehicle is hidden is a person to a
/// segmentation model.
/// `track_class` is the track's [`Track::class`], `settled` whether it has
/// [`KIND_GATE_MIN_VOTES`].
fn kinds_differ(det: &Detection, track_class: RoadUserClass, settled: bool) -> bool {
    use RoadUserClass::*;
    let vehicle = |c: RoadUserClass| matches!(c, Car | Bus | Truck);
    let tc = track_class;
    det.class_weight >= 1.0
        && settled
        && ((det.class == Pedestrian && vehicle(tc)) || (vehicle(det.class) && tc == Pedestrian))
}

/// The standard deviation along the major axis of a 2D covariance.
pub fn largest_sigma_m(cov: &Matrix2<f64>) -> f64 {
    let (a, b, c) = (cov[(0, 0)], cov[(0, 1)], cov[(1, 1)]);
    let l = (a + c) / 2.0 + (((a - c) / 2.0).powi(2) + b * b).sqrt();
    l.max(0.0).sqrt()
}

/// How many of a track's latest sizes its median is taken over (a bounded cost per detection
/// however long the track).
pub const SIZE_SAMPLES: usize = 61;

/// Lifecycle state of a track.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TrackState {
    Tentative,
    Confirmed,
}

/// One step of a track's history: at one camera frame, measured or predicted.
#[derive(Clone, Debug, PartialEq)]
pub struct TrackStep {
    pub time_s: f64,
    pub camera: usize,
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
    pub state: TrackState,
    pub estimate: Estimate,
    pub last_time_s: f64,
    pub last_measured_s: f64,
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
    pub z: f64,
    pub steps: Vec<TrackStep>,
    /// Cameras that measured the track, by index.
    pub cameras: Vec<usize>,
    /// Started by a partial view beyond the partial range (see
    /// [`TrackerOptions::far_partial_confirm_s`]).
    far_start: bool,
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

    /// Length, width, height: the median of the latest whole views' sizes (of the partial
    /// views' when there is none).
    pub fn size_m(&self) -> [f64; 3] {
        self.size_median
    }

    /// The track's size when its whole views measure it: at least [`ANCHOR_MIN_WHOLE_VIEWS`]
    /// of them, agreeing on their length ([`whole_lengths_agree`]; a looser 5 % gave the
    /// tracking test's speeds 0.515 km/h against 0.504, on a first version of the hint). The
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
/// stays put. (On highway seed 2 a truck driving away from the second camera, whole in every
/// frame, was boxed 8.6 m long shrinking to 6.2 m over a second, its centre 0.6 m then 1.7 m
/// short of the truth, and its track's speed read 2.7 km/h low.) A whole view of a road user
/// with a length axis that is shorter than its track's length (the median of the track's whole
/// views) is re-centred on its near end: the centre moves along the box's axis, away from the
/// camera, by half the missing length, weighted by how far the axis points along the view
/// (|cos| of the angle between the axis and the view on the ground: seen broadside a road user
/// shows its length, and neither end is the near one).
///
/// Only shorter boxes, and by at most [`ANCHOR_MAX_MISSING`] of the length: end-on the top
/// face's strip is what gets lost (re-centring longer boxes too, towards the camera, gave
/// 0.66 km/h against 0.62 on the tracking test's seeds 1-3). Only tracks whose whole views
/// agree on their length ([`whole_lengths_agree`]). A partial view keeps its centre (its near
/// end may be the hidden one: re-centring those towards the end nearer the prediction made
/// highway seed 2's speeds 1.15 km/h against 1.01), as does a box turned away from the
/// track's heading or one of a track with too few whole views.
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
/// steadily (highway seed 2's truck, 6.54 m long, was boxed 6.1-6.4 m by the camera behind it
/// and 6.8 m by the one ahead), and a track seen by both would otherwise never count as
/// measured (pooled, that truck's cut views took the class's prior and its speed read
/// 4.3 km/h slow in its last second; the tracking test's speeds were 0.506 km/h on seeds 1-3
/// against 0.476 now, and 0.601 against 0.605 on seeds 4-6). A camera with under
/// [`ANCHOR_MIN_CAMERA_VIEWS`] whole views deviates from the track's length: the median of
/// one view is that view (the same figures to the digit as against its own median).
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
/// fraction of it. On the end-to-end test's scene (background model) 0.03 let tracks of merged
/// blobs re-centre their boxes and took MOTA from 54.0 % to 46.1 %, 0.02 left it at 54.7 %.
/// It is not a bound the exact masks' boxes keep: counted on the tracking test's seeds 1-3 (a
/// temporary counter, not kept), of 3867 whole views with a heading 366 came from tracks with
/// under [`ANCHOR_MIN_WHOLE_VIEWS`] whole views, 16 were turned away from the track, 2051 were
/// not shorter than it, none lacked more than [`ANCHOR_MAX_MISSING`], 672 were left out by this
/// guard and 762 re-centred: of the short boxes it leaves out about half on the highways and a
/// quarter at the intersections, at no cost in speeds there (without the guard the speeds'
/// RMSE was the same 0.62 km/h); seeds 4-6 alike (779 left out, 781 re-centred).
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
/// given by the track, is the traffic direction's vanishing point: a road user crossing the
/// traffic (held-out intersection seed 4: a motorcyclist braking across the road, boxed 40
/// degrees off its motion in every frame) had its filter's heading pinned there, its speed
/// along that heading could not follow it, its prediction fell a metre behind within six
/// frames, and its track broke five times. The restart only for tentative tracks, the motion
/// only from whole views, significant ([`MOTION_MIN_SPEED_SIGMAS`],
/// [`MOTION_MAX_DIRECTION_SIGMA_RAD`]) and contradicting the box's heading: a first version
/// without these conditions restarted any track whose state's direction the motion contradicted
/// and gave held-out highway seed 4 138 more false positives (MOTA 95.3 % against 96.9 % over
/// seeds 4-6); for tentative tracks only, a far pedestrian restarted at 10 m/s on two boxes'
/// noise (highway seed 6's speeds 1.50 km/h against 0.62). Replacing only
/// tentative tracks' headings gave the same figures but 0.558 km/h on seeds 1-3 against 0.564;
/// kept for every track, so that a track whose boxes stay turned (the box stage's hint
/// rejected) does not break once confirmed (`boxes_at_a_wrong_heading_do_not_pin_the_track`).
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
    pub instance: usize,
    /// The track's identity, `None` while it is tentative.
    pub track: Option<TrackId>,
}

/// The multi-camera tracker.
#[derive(Clone)]
pub struct Tracker {
    pub options: TrackerOptions,
    live: Vec<Track>,
    finished: Vec<Track>,
    next_id: u32,
    /// Steps in a row that pairs of confirmed tracks (identities, older first) moved together.
    together: std::collections::HashMap<(u32, u32), u32>,
}

impl Tracker {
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
        let opts = self.options.clone();
        let noises: Vec<MotionNoise> = self
            .live
            .iter()
            .map(|t| opts.settings(t.class()).motion)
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

        let mut track_det: Vec<Option<usize>> = vec![None; self.live.len()];
        // Beyond the camera's measurement range a detection is left out altogether.
        let mut det_taken: Vec<bool> = detections
            .iter()
            .map(|d| largest_sigma_m(&d.position_cov) > opts.max_position_sigma_m)
            .collect();
        // Confident detections start tracks and match lost ones. Partly hidden or truncated
        // ones beyond `max_partial_sigma_m` are not: there their boxes are metres off as
        // often as not, so they only update recent confirmed tracks (as a poor fit does).
        let confident: Vec<bool> = detections
            .iter()
            .map(|d| {
                d.quality.confident()
                    && (d.quality == DetectionQuality::Clean
                        || largest_sigma_m(&d.position_cov) <= opts.max_partial_sigma_m)
            })
            .collect();
        let recent: Vec<bool> = self
            .live
            .iter()
            .map(|t| time_s - t.last_measured_s <= opts.recent_s)
            .collect();
        // The cascade: confident detections to recently measured tracks, then to tracks lost
        // for a while (their gates are wide: they must not take a detection a recent track
        // explains), then the low-confidence detections to recent confirmed tracks only.
        // (confident detections?, recent tracks?, confirmed tracks only?, gate)
        let passes = [
            (true, true, false, opts.gate_chi2),
            (true, false, true, opts.gate_chi2),
            (false, true, true, opts.low_confidence_gate_chi2),
        ];
        for (want_confident, want_recent, confirmed_only, gate) in passes {
            let track_ok = |t: usize| {
                let tr = &self.live[t];
                recent[t] == want_recent
                    && (!confirmed_only || tr.state == TrackState::Confirmed || tr.far_start)
            };
            let dets: Vec<usize> = (0..detections.len())
                .filter(|&d| !det_taken[d] && confident[d] == want_confident)
                .collect();
            let tracks: Vec<usize> = (0..self.live.len())
                .filter(|&t| track_det[t].is_none() && track_ok(t))
                .collect();
            if dets.is_empty() || tracks.is_empty() {
                continue;
            }
            let mut m = CostMatrix::forbidden(tracks.len(), dets.len());
            // Each detection's gate noise and the widening of the distance cap by its own
            // noise (far away a footprint is metres uncertain along the viewing ray), and the
            // detections by x, so that each track looks only at those within the widest reach
            // any of them allows (the same pairs as looking at all: 200 x 200 pairs a frame
            // were most of the tracker's time).
            let noise: Vec<(Matrix2<f64>, f64)> = dets
                .iter()
                .map(|&d| {
                    let det = &detections[d];
                    let r0 = &det.position_cov;
                    (
                        self.gate_noise_of(det),
                        3.0 * (r0[(0, 0)] + r0[(1, 1)]).sqrt(),
                    )
                })
                .collect();
            let (most_r, most_widen) = noise.iter().fold((0.0f64, 0.0f64), |(a, b), (r, w)| {
                (a.max(r[(0, 0)] + r[(1, 1)]), b.max(*w))
            });
            let mut by_x: Vec<(f64, usize)> = dets
                .iter()
                .enumerate()
                .map(|(di, &d)| (detections[d].center_xy.x, di))
                .collect();
            by_x.sort_unstable_by(|a, b| a.0.total_cmp(&b.0));
            for (ti, &t) in tracks.iter().enumerate() {
                let track_class = self.live[t].class();
                let settled = self.live[t].class_votes[track_class.index()] >= KIND_GATE_MIN_VOTES;
                let pred = &preds[t].estimate;
                let (px, py) = (pred.x[0], pred.x[1]);
                let pc = pred.position_cov();
                let since = time_s - self.live[t].last_measured_s;
                let cap = opts.max_jump_m + opts.max_jump_growth_mps * since;
                let reach_most = (gate * (pc[(0, 0)] + pc[(1, 1)] + most_r))
                    .sqrt()
                    .min(cap + most_widen);
                let first = by_x.partition_point(|&(x, _)| x < px - reach_most);
                for &(x, di) in &by_x[first..] {
                    if x > px + reach_most {
                        break;
                    }
                    let det = &detections[dets[di]];
                    let (r, widen) = noise[di];
                    // Cheap pre-gate: the gate's extent, and the distance cap.
                    let cap_d = cap + widen;
                    let reach2 = (gate * (pc[(0, 0)] + pc[(1, 1)] + r[(0, 0)] + r[(1, 1)]))
                        .min(cap_d * cap_d);
                    let dx = det.center_xy.x - px;
                    let dy = det.center_xy.y - py;
                    if dx * dx + dy * dy > reach2 {
                        continue;
                    }
                    let d2 = pred.position_distance2(&det.center_xy, &r);
                    if d2 > gate {
                        continue;
                    }
                    if kinds_differ(det, track_class, settled) {
                        continue;
                    }
                    let iou = convex_iou(&footprints[t], &det.footprint_xy);
                    let mut cost = d2 / gate + opts.iou_weight * (1.0 - iou);
                    if det.class != track_class {
                        cost += opts.class_mismatch_cost * det.class_weight.min(1.0);
                    }
                    if let Some(a) = &opts.appearance {
                        let d = self.live[t].appearance.distance(det.embedding.as_deref());
                        if d.is_some_and(|d| d > a.max_distance) {
                            continue;
                        }
                        cost += a.weight * d.unwrap_or(0.0);
                    }
                    m.set(ti, di, cost);
                }
            }
            for (ti, a) in assignment::solve(&m).into_iter().enumerate() {
                if let Some(di) = a {
                    track_det[tracks[ti]] = Some(dets[di]);
                    det_taken[dets[di]] = true;
                }
            }
        }
        // A confident detection left over (in range, not a poor fit) starts a track unless it
        // overlaps a tracked road user's predicted footprint (a second detection of the same
        // road user).
        let far_partial = |d: usize| {
            opts.far_partial_confirm_s.is_some()
                && !confident[d]
                && detections[d].quality == DetectionQuality::Partial
                && !detections[d].ground_contact_hidden
        };
        let starts: Vec<bool> = detections
            .iter()
            .enumerate()
            .map(|(d, det)| {
                !det_taken[d]
                    && (confident[d] || far_partial(d))
                    && footprints
                        .iter()
                        .all(|f| convex_iou(f, &det.footprint_xy) <= opts.new_track_max_iou)
            })
            .collect();

        let mut out = Vec::new();
        let mut keep = vec![true; self.live.len()];
        for (t, pred) in preds.into_iter().enumerate() {
            match track_det[t] {
                Some(d) => {
                    let det = &detections[d];
                    let r = self.noise_of(det);
                    let track = &mut self.live[t];
                    track.estimate = pred.estimate;
                    let settings = opts.settings(track.class());
                    let heading = match (det.heading_rad, settings.heading_sigma_rad) {
                        (Some(h), Some(sigma)) if det.quality == DetectionQuality::Clean => {
                            Some((h, sigma))
                        }
                        (Some(h), Some(sigma)) => Some((h, sigma * opts.uncertain_noise_factor)),
                        _ => None,
                    };
                    let position = anchored_center(track, det);
                    // A box turned from the road user's measured motion measures the motion's
                    // direction, and a state moving elsewhere restarts from the motion.
                    let tentative = track.state == TrackState::Tentative;
                    let motion = heading
                        .filter(|_| det.quality == DetectionQuality::Clean)
                        .and_then(|h| {
                            measured_motion(track, camera, time_s, &position, &r)
                                .filter(|m| contradicts(m, h.0, true))
                        });
                    let heading = match (heading, &motion) {
                        (Some(h), Some(m)) => {
                            Some((m.direction_rad, m.direction_sigma_rad.max(h.1)))
                        }
                        (h, _) => h,
                    };
                    let x = &track.estimate.x;
                    let moving_rad = x[filter::PSI] + if x[filter::V] < 0.0 { PI } else { 0.0 };
                    let measurement = Measurement {
                        position,
                        position_cov: r,
                        heading,
                        motion: motion.filter(|m| tentative && contradicts(m, moving_rad, false)),
                    };
                    track.estimate.apply(&measurement);
                    track.z = det.z;
                    track.last_time_s = time_s;
                    track.last_measured_s = time_s;
                    track.hits += 1;
                    track.misses = 0;
                    track.class_votes[det.class.index()] += det.class_weight;
                    track.add_size(det, camera);
                    if let (Some(a), Some(e)) = (&opts.appearance, &det.embedding) {
                        track.appearance.update(e, a.ema_keep);
                    }
                    if !track.cameras.contains(&camera) {
                        track.cameras.push(camera);
                    }
                    track.steps.push(TrackStep {
                        time_s,
                        camera,
                        frame,
                        filtered: FilteredStep {
                            filtered: track.estimate,
                            predicted: Some(pred),
                        },
                        measured: true,
                        instance: Some(det.instance),
                        noise: noises[t],
                        measurement: Some(measurement),
                    });
                    let lasted = match (track.far_start, opts.far_partial_confirm_s) {
                        (true, Some(min_s)) => time_s - track.steps[0].time_s >= min_s,
                        _ => true,
                    };
                    if track.hits >= opts.confirm_hits && lasted {
                        confirm(track, &mut self.next_id);
                    }
                    out.push(Assignment {
                        instance: det.instance,
                        track: track.id,
                    });
                }
                None => {
                    let track = &mut self.live[t];
                    if !sees(pred.estimate.position()) {
                        continue;
                    }
                    track.misses += 1;
                    match track.state {
                        TrackState::Tentative => {
                            if track.misses >= opts.tentative_max_misses {
                                keep[t] = false;
                            }
                        }
                        TrackState::Confirmed => {
                            // The prediction bridges the gap (the smoother refines it later).
                            track.estimate = pred.estimate;
                            track.last_time_s = time_s;
                            track.steps.push(TrackStep {
                                time_s,
                                camera,
                                frame,
                                filtered: FilteredStep {
                                    filtered: pred.estimate,
                                    predicted: Some(pred),
                                },
                                measured: false,
                                instance: None,
                                noise: noises[t],
                                measurement: None,
                            });
                        }
                    }
                }
            }
        }
        // Two confirmed tracks on one road user (each camera's boxes made their own before
        // they met, or a partly hidden box started a second): merged into the older once they
        // have moved together for `merge_steps` steps.
        self.merge_duplicates(time_s, &mut keep);
        // Age: confirmed tracks unmeasured for too long end; tentative ones are dropped.
        for (t, track) in self.live.iter().enumerate() {
            if time_s - track.last_measured_s > opts.max_age_s {
                keep[t] = false;
            }
        }
        let old = std::mem::take(&mut self.live);
        for (k, track) in old.into_iter().enumerate() {
            if keep[k] {
                self.live.push(track);
            } else if track.state == TrackState::Confirmed {
                self.finished.push(track);
            }
        }
        // New tracks from the confident detections left.
        for (d, det) in detections.iter().enumerate() {
            if !starts[d] {
                continue;
            }
            let settings = opts.settings(det.class);
            let r = self.noise_of(det);
            let psi = det.heading_rad.unwrap_or(0.0);
            let psi_sigma = match (det.heading_rad, settings.heading_sigma_rad) {
                (Some(_), Some(s)) => s * 2.0,
                _ => std::f64::consts::PI,
            };
            let mut p = Cov::zeros();
            p.fixed_view_mut::<2, 2>(0, 0).copy_from(&r);
            p[(2, 2)] = settings.initial_speed_sigma.powi(2);
            p[(3, 3)] = psi_sigma.powi(2);
            p[(4, 4)] = 0.3f64.powi(2);
            let estimate = Estimate {
                x: State::from(Vector5::new(
                    det.center_xy.x,
                    det.center_xy.y,
                    0.0,
                    psi,
                    0.0,
                )),
                p,
            };
            let mut votes = [0.0; 6];
            votes[det.class.index()] = det.class_weight;
            let mut track = Track {
                id: None,
                state: TrackState::Tentative,
                estimate,
                last_time_s: time_s,
                last_measured_s: time_s,
                hits: 1,
                misses: 0,
                class_votes: votes,
                sizes: Default::default(),
                sizes_uncertain: Default::default(),
                size_median: [0.0; 3],
                appearance: Default::default(),
                z: det.z,
                steps: vec![TrackStep {
                    time_s,
                    camera,
                    frame,
                    filtered: FilteredStep {
                        filtered: estimate,
                        predicted: None,
                    },
                    measured: true,
                    instance: Some(det.instance),
                    noise: settings.motion,
                    measurement: None,
                }],
                cameras: vec![camera],
                far_start: !confident[d],
            };
            track.add_size(det, camera);
            if let (Some(a), Some(e)) = (&opts.appearance, &det.embedding) {
                track.appearance.update(e, a.ema_keep);
            }
            if opts.confirm_hits <= 1 {
                confirm(&mut track, &mut self.next_id);
            }
            out.push(Assignment {
                instance: det.instance,
                track: track.id,
            });
            self.live.push(track);
        }
        out
    }

    /// Counts, per pair of confirmed tracks (one of them measured recently), the steps in a row
    /// they moved together (the module comment's item 5); at `merge_steps` the younger is
    /// dropped (`keep[t] = false`, not kept as finished). A track that stopped being measured
    /// because its road user's detections went to the other is still merged while it coasts
    /// beside it.
    fn merge_duplicates(&mut self, time_s: f64, keep: &mut [bool]) {
        let opts = &self.options;
        let idx: Vec<usize> = (0..self.live.len())
            .filter(|&t| {
                let tr = &self.live[t];
                keep[t] && tr.state == TrackState::Confirmed
            })
            .collect();
        struct Info {
            center: Vector2<f64>,
            velocity: Vector2<f64>,
            heading_rad: f64,
            /// The heading's sine and cosine.
            sin_cos: (f64, f64),
            /// The half-diagonal of the footprint grown by `merge_min_distance_m`: no centre
            /// farther than this is inside it.
            reach_m: f64,
            size_m: [f64; 3],
            pedestrian: bool,
            measured_now: bool,
            recent: bool,
            id: u32,
        }
        let mut info: Vec<Info> = idx
            .iter()
            .map(|&t| {
                let tr = &self.live[t];
                let size_m = tr.size_m();
                let heading_rad = tr.estimate.x[filter::PSI];
                Info {
                    center: tr.estimate.position(),
                    velocity: tr.estimate.velocity(),
                    heading_rad,
                    sin_cos: heading_rad.sin_cos(),
                    reach_m: (size_m[0] / 2.0 + opts.merge_min_distance_m)
                        .hypot(size_m[1] / 2.0 + opts.merge_min_distance_m),
                    size_m,
                    pedestrian: tr.class() == RoadUserClass::Pedestrian,
                    measured_now: tr.last_measured_s == time_s,
                    recent: time_s - tr.last_measured_s <= opts.recent_s,
                    id: tr.id.map_or(0, |i| i.0),
                }
            })
            .collect();
        // Whether `p` lies in `o`'s footprint grown by `merge_min_distance_m` on every side.
        let inside = |p: Vector2<f64>, o: &Info| {
            let (s, c) = o.sin_cos;
            let d = p - o.center;
            let along = d.x * c + d.y * s;
            let across = -d.x * s + d.y * c;
            along.abs() <= o.size_m[0] / 2.0 + opts.merge_min_distance_m
                && across.abs() <= o.size_m[1] / 2.0 + opts.merge_min_distance_m
        };
        // Swept by x: a pair farther apart in x than the widest reach is never together.
        info.sort_unstable_by(|a, b| a.center.x.total_cmp(&b.center.x));
        let widest_m = info.iter().fold(0.0f64, |w, i| w.max(i.reach_m));
        let mut close = std::collections::HashMap::new();
        for (k, a) in info.iter().enumerate() {
            for b in &info[k + 1..] {
                if b.center.x - a.center.x > widest_m {
                    break;
                }
                // One centre inside the other's footprint (two cars queued nose to tail, or a
                // pedestrian beside a bus, are two road users); a pedestrian and a vehicle
                // only when each centre is inside the other's (a pedestrian walking past a
                // stopped car moves within the speed tolerance of it).
                let (ab, ba) = (inside(a.center, b), inside(b.center, a));
                let together = if a.pedestrian == b.pedestrian {
                    ab || ba
                } else {
                    ab && ba
                };
                // Two pedestrians measured in this frame are two instances of one camera frame:
                // two people walking abreast, unless their footprints overlap more than people
                // can. (Not for vehicles: a background model's blob of one vehicle split in two
                // by a pole gives two boxes in one frame, which must merge.)
                let two_instances = a.pedestrian
                    && b.pedestrian
                    && a.measured_now
                    && b.measured_now
                    && convex_iou(
                        &footprint(a.center, a.heading_rad, a.size_m),
                        &footprint(b.center, b.heading_rad, b.size_m),
                    ) < MERGE_SAME_FRAME_MIN_IOU;
                if !together || two_instances || !(a.recent || b.recent) {
                    continue;
                }
                if (a.velocity - b.velocity).norm() <= opts.merge_max_speed_diff_mps {
                    let key = (a.id.min(b.id), a.id.max(b.id));
                    let n = self.together.get(&key).copied().unwrap_or(0) + 1;
                    close.insert(key, n);
                }
            }
        }
        self.together = close;
        let mut dropped = Vec::new();
        for (&(older, younger), &n) in &self.together {
            if n >= opts.merge_steps {
                dropped.push((older, younger));
            }
        }
        dropped.sort_unstable();
        for (older, younger) in dropped {
            let Some(y) = self
                .live
                .iter()
                .position(|t| t.id == Some(TrackId(younger)))
            else {
                continue;
            };
            let Some(o) = self.live.iter().position(|t| t.id == Some(TrackId(older))) else {
                continue;
            };
            if !keep[o] || !keep[y] {
                continue;
            }
            keep[y] = false;
            // The younger's class votes and sizes count for the older (and its appearance,
            // when the older has none).
            let (votes, sizes, uncertain, cams, looks) = {
                let t = &mut self.live[y];
                t.state = TrackState::Tentative;
                (
                    t.class_votes,
                    std::mem::take(&mut t.sizes),
                    std::mem::take(&mut t.sizes_uncertain),
                    t.cameras.clone(),
                    std::mem::take(&mut t.appearance),
                )
            };
            let t = &mut self.live[o];
            if t.appearance.mean().is_none() {
                t.appearance = looks;
            }
            for (v, w) in t.class_votes.iter_mut().zip(votes) {
                *v += w;
            }
            t.sizes.extend(sizes);
            t.sizes_uncertain.extend(uncertain);
            while t.sizes.len() > SIZE_SAMPLES {
                t.sizes.pop_front();
            }
            while t.sizes_uncertain.len() > SIZE_SAMPLES {
                t.sizes_uncertain.pop_front();
            }
            t.update_size();
            for c in cams {
                if !t.cameras.contains(&c) {
                    t.cameras.push(c);
                }
            }
        }
    }

    /// A detection's measurement noise in the gates: its pixel noise, scaled by its quality.
    /// A box whose ground contact is hidden keeps this gate (its uncertainty along the view
    /// would let a box metres off into other tracks' gates).
    fn gate_noise_of(&self, det: &Detection) -> Matrix2<f64> {
        let f = match det.quality {
            DetectionQuality::Clean => 1.0,
            DetectionQuality::Partial => self.options.uncertain_noise_factor,
            DetectionQuality::PoorFit => self.options.low_confidence_noise_factor,
        };
        det.position_cov * f * f
    }

    /// A detection's measurement noise in the filter: the gate's, plus the uncertainty along
    /// the view of a box whose ground contact is hidden (it moves its track little along the
    /// view).
    fn noise_of(&self, det: &Detection) -> Matrix2<f64> {
        self.gate_noise_of(det) + det.hidden_contact_cov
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
mod tests {
    use super::*;

    #[test]
    fn position_noise_grows_with_range_and_along_the_ray() {
        // A camera 6 m up at the origin looking along +x, f = 1000 px: ground (x, y) at range x.
        let cam = crate::geometry::camera::Camera::look_at(
            crate::geometry::camera::Intrinsics {
                width_px: 1920,
                height_px: 1080,
                fx_px: 1000.0,
                fy_px: 1000.0,
                cx_px: 960.0,
                cy_px: 540.0,
                distortion: Default::default(),
            },
            nalgebra::Point3::new(0.0, 0.0, 6.0),
            nalgebra::Point3::new(30.0, 0.0, 0.0),
            0.0,
        );
        let h = crate::geometry::resection::projection_matrix(&cam);
        let hg = Matrix3::from_columns(&[
            h.column(0).into_owned(),
            h.column(1).into_owned(),
            h.column(3).into_owned(),
        ]);
        let near = position_covariance(&hg, Vector2::new(10.0, 0.0), 1.0, 0.0);
        let far = position_covariance(&hg, Vector2::new(40.0, 0.0), 1.0, 0.0);
        // Along the ray (x) the ground sample distance grows with range^2 / height: 16x from
        // 10 m to 40 m in sigma; across (y) with the range: 4x.
        let ratio_x = (far[(0, 0)] / near[(0, 0)]).sqrt();
        let ratio_y = (far[(1, 1)] / near[(1, 1)]).sqrt();
        assert!(ratio_x > 12.0 && ratio_x < 18.0, "{ratio_x}");
        assert!(ratio_y > 3.5 && ratio_y < 4.5, "{ratio_y}");
        assert!(far[(0, 0)] > far[(1, 1)] * 10.0);
    }
}

#[cfg(test)]
mod hidden_contact_tests {
    use super::*;
    use crate::boxes::default_prior;

    #[test]
    fn hidden_contact_noise_lies_along_the_view_and_grows_with_range() {
        let sigma = |class, ray: Vector2<f64>, size: [f64; 3]| {
            let c = hidden_contact_covariance(ray, 5.5, size, &default_prior(class).unwrap());
            // Nothing across the view (here y).
            assert!(c[(1, 1)].abs() < 1e-12 && c[(0, 1)].abs() < 1e-12, "{c}");
            c[(0, 0)].sqrt()
        };
        let x = |d: f64| Vector2::new(d, 0.0);
        // Bus: its width's 0.1 / 2.52 beats its height's 0.3 / (5.5 - 3.1).
        let bus = sigma(RoadUserClass::Bus, x(40.0), [11.75, 2.52, 3.1]);
        assert!((bus - 40.0 * 0.1 / 2.52).abs() < 1e-9, "{bus}");
        assert!((sigma(RoadUserClass::Bus, x(20.0), [11.75, 2.52, 3.1]) - bus / 2.0).abs() < 1e-9);
        // Car: its height's 0.2 / (5.5 - 1.5) beats its width's 0.15 / 1.8.
        let car = sigma(RoadUserClass::Car, x(40.0), [4.5, 1.8, 1.5]);
        assert!((car - 40.0 * 0.2 / 4.0).abs() < 1e-9, "{car}");
        // Pedestrians: the breadth (0.1 / 0.55); their height prior says nothing.
        let ped = sigma(RoadUserClass::Pedestrian, x(40.0), [0.3, 0.55, 1.7]);
        assert!((ped - 40.0 * 0.1 / 0.55).abs() < 1e-9, "{ped}");
        // A diagonal view: the same sigma along the ray.
        let c = hidden_contact_covariance(
            Vector2::new(30.0, 30.0),
            5.5,
            [4.5, 1.8, 1.5],
            &default_prior(RoadUserClass::Car).unwrap(),
        );
        let u = Vector2::new(1.0, 1.0).normalize();
        let v = Vector2::new(-1.0, 1.0).normalize();
        let along = (u.transpose() * c * u)[0].sqrt();
        assert!(
            (along - 30.0 * 2f64.sqrt() * 0.2 / 4.0).abs() < 1e-9,
            "{along}"
        );
        assert!((v.transpose() * c * v)[0].abs() < 1e-9);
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
