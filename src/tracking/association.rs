//! Association of one camera frame's detections with the live tracks: the gates (the
//! Mahalanobis distance of the footprint centre, a distance cap, the kinds), the cascade of
//! passes (confident detections to recent tracks, to lost tracks, then the low-confidence
//! ones to recent confirmed tracks) and the Hungarian assignment on each pass's costs.

use super::filter::Prediction;
use super::{Detection, DetectionQuality, TrackState, Tracker, TrackerOptions};
use crate::domain::RoadUserClass;
use crate::geometry::assignment::{self, CostMatrix};
use crate::geometry::polygon::convex_iou;
use nalgebra::{Matrix2, Vector2};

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

/// One pass of the cascade: which detections, which tracks, and the gate.
struct Pass {
    /// Confident detections (else the low-confidence ones).
    confident: bool,
    /// Recently measured tracks (else those lost for a while).
    recent: bool,
    /// Confirmed tracks only (and the tentative ones far partial views started).
    confirmed_only: bool,
    /// The chi-square gate on the footprint centre's Mahalanobis distance.
    gate: f64,
}

/// What association knows of one frame: the detections, which are confident, and every live
/// track's prediction and predicted footprint.
pub(super) struct Frame<'a> {
    pub time_s: f64,
    pub detections: &'a [Detection],
    pub confident: &'a [bool],
    pub preds: &'a [Prediction],
    pub footprints: &'a [[Vector2<f64>; 4]],
}

/// Whether a detection starts tracks and matches lost ones: a confident quality, and a partly
/// hidden or truncated one only within `max_partial_sigma_m` (beyond, its box is metres off as
/// often as not, so it only updates recent confirmed tracks, as a poor fit does).
pub(super) fn is_confident(d: &Detection, opts: &TrackerOptions) -> bool {
    d.quality.confident()
        && (d.quality == DetectionQuality::Clean
            || super::largest_sigma_m(&d.position_cov) <= opts.max_partial_sigma_m)
}

impl Tracker {
    /// The cascade: confident detections to recently measured tracks, then to tracks lost for
    /// a while (their gates are wide: they must not take a detection a recent track explains),
    /// then the low-confidence detections to recent confirmed tracks only. Detections beyond
    /// the camera's measurement range are left out. Returns each live track's detection, and
    /// which detections were taken (or left out).
    pub(super) fn associate(&self, f: &Frame) -> (Vec<Option<usize>>, Vec<bool>) {
        let opts = &self.options;
        let mut track_det: Vec<Option<usize>> = vec![None; self.live.len()];
        let mut det_taken: Vec<bool> = f
            .detections
            .iter()
            .map(|d| super::largest_sigma_m(&d.position_cov) > opts.max_position_sigma_m)
            .collect();
        let recent: Vec<bool> = self
            .live
            .iter()
            .map(|t| f.time_s - t.last_measured_s <= opts.recent_s)
            .collect();
        let passes = [
            Pass {
                confident: true,
                recent: true,
                confirmed_only: false,
                gate: opts.gate_chi2,
            },
            Pass {
                confident: true,
                recent: false,
                confirmed_only: true,
                gate: opts.gate_chi2,
            },
            Pass {
                confident: false,
                recent: true,
                confirmed_only: true,
                gate: opts.low_confidence_gate_chi2,
            },
        ];
        for pass in passes {
            let track_ok = |t: usize| {
                let tr = &self.live[t];
                recent[t] == pass.recent
                    && (!pass.confirmed_only || tr.state == TrackState::Confirmed || tr.far_start)
            };
            let dets: Vec<usize> = (0..f.detections.len())
                .filter(|&d| !det_taken[d] && f.confident[d] == pass.confident)
                .collect();
            let tracks: Vec<usize> = (0..self.live.len())
                .filter(|&t| track_det[t].is_none() && track_ok(t))
                .collect();
            if dets.is_empty() || tracks.is_empty() {
                continue;
            }
            let m = self.pass_costs(f, &tracks, &dets, pass.gate);
            for (ti, a) in assignment::solve(&m).into_iter().enumerate() {
                if let Some(di) = a {
                    track_det[tracks[ti]] = Some(dets[di]);
                    det_taken[dets[di]] = true;
                }
            }
        }
        (track_det, det_taken)
    }

    /// The costs of one pass between `tracks` and `dets` (indices into the live tracks and the
    /// frame's detections): `d^2 / gate + iou_weight (1 - IoU)` of the predicted and the
    /// detected footprints, plus the class-disagreement and appearance costs, for the pairs
    /// inside the gates.
    fn pass_costs(&self, f: &Frame, tracks: &[usize], dets: &[usize], gate: f64) -> CostMatrix {
        let opts = &self.options;
        let (time_s, detections, preds, footprints) =
            (f.time_s, f.detections, f.preds, f.footprints);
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
                let reach2 =
                    (gate * (pc[(0, 0)] + pc[(1, 1)] + r[(0, 0)] + r[(1, 1)])).min(cap_d * cap_d);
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
        m
    }
}
