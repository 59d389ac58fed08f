//! A track's life: updated by its detection or coasting on its prediction, started from a
//! detection left over, merged into an older track of the same road user, and ended once it
//! goes unmeasured for too long.

use super::filter::{
    self, Cov, Estimate, FilteredStep, Measurement, MotionNoise, Prediction, State,
};
use super::{
    anchored_center, confirm, contradicts, footprint, measured_motion, Assignment, Detection,
    DetectionQuality, Track, TrackState, TrackStep, Tracker, MERGE_SAME_FRAME_MIN_IOU,
    SIZE_SAMPLES,
};
use crate::domain::{RoadUserClass, TrackId};
use crate::geometry::polygon::convex_iou;
use nalgebra::{Vector2, Vector5};
use std::f64::consts::PI;

/// Where a step happens: the camera, its frame and the scene-clock time.
#[derive(Clone, Copy)]
pub(super) struct At {
    pub camera: usize,
    pub frame: u32,
    pub time_s: f64,
}

impl Tracker {
    /// Live track `t`, predicted as `pred` with `noise`, updated by `det`; confirmed once it
    /// has `confirm_hits` measurements (a far start only once it has lasted
    /// `far_partial_confirm_s`).
    pub(super) fn update(
        &mut self,
        t: usize,
        pred: Prediction,
        noise: MotionNoise,
        det: &Detection,
        At {
            camera,
            frame,
            time_s,
        }: At,
    ) -> Assignment {
        let opts = &self.options;
        let r = self.noise_of(det);
        let track = &mut self.live[t];
        track.estimate = pred.estimate;
        let settings = opts.settings(track.class());
        let heading = match (det.heading_rad, settings.heading_sigma_rad) {
            (Some(h), Some(sigma)) if det.quality == DetectionQuality::Clean => Some((h, sigma)),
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
            (Some(h), Some(m)) => Some((m.direction_rad, m.direction_sigma_rad.max(h.1))),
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
        track.add_body_evidence(det);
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
            noise,
            measurement: Some(measurement),
        });
        let lasted = match (track.far_start, opts.far_partial_confirm_s) {
            (true, Some(min_s)) => time_s - track.steps[0].time_s >= min_s,
            _ => true,
        };
        if track.hits >= opts.confirm_hits && lasted {
            confirm(track, &mut self.next_id);
        }
        Assignment {
            instance: det.instance,
            track: track.id,
        }
    }

    /// Live track `t` without a detection where the camera sees its prediction: a tentative
    /// track is dropped after `tentative_max_misses` (returns false), a confirmed one bridges
    /// the gap on its prediction (the smoother refines it later).
    pub(super) fn coast(
        &mut self,
        t: usize,
        pred: Prediction,
        noise: MotionNoise,
        At {
            camera,
            frame,
            time_s,
        }: At,
    ) -> bool {
        let opts = &self.options;
        let track = &mut self.live[t];
        track.misses += 1;
        match track.state {
            TrackState::Tentative => track.misses < opts.tentative_max_misses,
            TrackState::Confirmed => {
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
                    noise,
                    measurement: None,
                });
                true
            }
        }
    }

    /// A tentative track from a detection left over (`far_start`: a partial view beyond the
    /// partial range, confirmed only once it lasts).
    pub(super) fn spawn(
        &mut self,
        det: &Detection,
        far_start: bool,
        At {
            camera,
            frame,
            time_s,
        }: At,
    ) -> Assignment {
        let opts = &self.options;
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
            body: None,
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
            far_start,
        };
        track.add_size(det, camera);
        if let (Some(a), Some(e)) = (&opts.appearance, &det.embedding) {
            track.appearance.update(e, a.ema_keep);
        }
        if opts.confirm_hits <= 1 {
            confirm(&mut track, &mut self.next_id);
        }
        let assignment = Assignment {
            instance: det.instance,
            track: track.id,
        };
        self.live.push(track);
        assignment
    }

    /// Ages the tracks: a track unmeasured for `max_age_s` ends; the tracks not kept leave the
    /// live ones, the confirmed among them as finished.
    pub(super) fn age(&mut self, time_s: f64, keep: &mut [bool]) {
        for (t, track) in self.live.iter().enumerate() {
            if time_s - track.last_measured_s > self.options.max_age_s {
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
    }

    /// Counts, per pair of confirmed tracks (one of them measured recently), the steps in a row
    /// they moved together (the module comment's item 5); at `merge_steps` the younger is
    /// dropped (`keep[t] = false`, not kept as finished). A track that stopped being measured
    /// because its road user's detections went to the other is still merged while it coasts
    /// beside it.
    pub(super) fn merge_duplicates(&mut self, time_s: f64, keep: &mut [bool]) {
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
            let (votes, sizes, uncertain, cams, looks, body) = {
                let t = &mut self.live[y];
                t.state = TrackState::Tentative;
                (
                    t.class_votes,
                    std::mem::take(&mut t.sizes),
                    std::mem::take(&mut t.sizes_uncertain),
                    t.cameras.clone(),
                    std::mem::take(&mut t.appearance),
                    t.body,
                )
            };
            let t = &mut self.live[o];
            // The belief of more views stands.
            if body.is_some_and(|b| t.body.is_none_or(|a| b.views > a.views)) {
                t.body = body;
            }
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
}
