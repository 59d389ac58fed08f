//! A finished track's motion: the smoothed (offline) or filtered (live) state at every step,
//! speed, acceleration, heading and yaw rate, and the 1-second speed samples of Chen et al.
//! (2023): the per-frame speeds of each whole second averaged, signed along its direction of
//! travel.

use super::filter::{refilter, rts_smooth, Estimate, FilteredStep, StepInput, OMEGA, PSI, V};
use super::linear::{smooth as linear_smooth, CaCov, CaSmoothed, CaState, CaStep};
use super::Track;
use crate::domain::{RoadUserClass, TrackId};
use nalgebra::Vector2;

/// Offline (smoothed over the whole track) or live (the causal filter's estimates).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Smoothing {
    /// Rauch-Tung-Striebel over the whole track.
    #[default]
    Rts,
    /// The filter's estimate at each step, as a live system has it.
    Causal,
}

/// One road user at one camera frame.
#[derive(Clone, Debug, PartialEq)]
pub struct TrackPoint {
    /// Scene-clock time, s.
    pub time_s: f64,
    /// The camera whose frame gave the point.
    pub camera: usize,
    /// That camera's frame.
    pub frame: u32,
    /// Footprint centre, world x, y.
    pub center_xy: Vector2<f64>,
    /// Height of the ground under the road user, m.
    pub z: f64,
    /// Direction of travel (the box's length axis when standing), rad counter-clockwise from x.
    pub heading_rad: f64,
    /// Speed, m/s (a magnitude).
    pub speed_mps: f64,
    /// Acceleration along the direction of travel, m/s^2.
    pub accel_mps2: f64,
    /// Yaw rate, rad/s.
    pub yaw_rate_rad_s: f64,
    /// No detection here: the motion model bridged a gap.
    pub interpolated: bool,
    /// The detection's instance in its frame, when measured.
    pub instance: Option<usize>,
}

/// km/h per m/s.
pub const KMH_PER_MPS: f64 = 3.6;

impl TrackPoint {
    /// The speed in km/h.
    pub fn speed_kmh(&self) -> f64 {
        KMH_PER_MPS * self.speed_mps
    }
}

/// A road user's whole trajectory.
#[derive(Clone, Debug, PartialEq)]
pub struct Trajectory {
    /// The track's identity.
    pub id: TrackId,
    /// The track's class (its vote).
    pub class: RoadUserClass,
    /// Length, width, height, m.
    pub size_m: [f64; 3],
    /// Cameras that measured it, by index, in order of first measurement.
    pub cameras: Vec<usize>,
    /// One point per camera frame the track was in.
    pub points: Vec<TrackPoint>,
}

impl Trajectory {
    /// The footprint centre at scene time `t_s`, linearly interpolated between the two points
    /// around it (points of several cameras interleave); `None` outside the trajectory.
    pub fn center_at(&self, t_s: f64) -> Option<Vector2<f64>> {
        let p = &self.points;
        let k = p.partition_point(|q| q.time_s < t_s);
        if k < p.len() && (p[k].time_s - t_s).abs() < 1e-9 {
            return Some(p[k].center_xy);
        }
        if k == 0 || k == p.len() {
            return None;
        }
        let (a, b) = (&p[k - 1], &p[k]);
        let f = (t_s - a.time_s) / (b.time_s - a.time_s);
        Some(a.center_xy + (b.center_xy - a.center_xy) * f)
    }

    /// Path length along the footprint centres, m.
    pub fn path_length_m(&self) -> f64 {
        self.points
            .windows(2)
            .map(|w| (w[1].center_xy - w[0].center_xy).norm())
            .sum()
    }
}

/// Half-width of the window over which acceleration is the slope of the speed, s.
pub const ACCEL_HALF_WINDOW_S: f64 = 0.25;

/// The trajectory of a confirmed track: steps after its last measurement are dropped (the
/// prediction into nowhere after a road user left), gaps inside are kept and marked
/// `interpolated`.
pub fn trajectory(track: &Track, smoothing: Smoothing) -> Option<Trajectory> {
    let id = track.id?;
    let last = track.steps.iter().rposition(|s| s.measured)?;
    let steps = &track.steps[..=last];
    let mut est = match smoothing {
        Smoothing::Rts => smooth_offline(steps),
        Smoothing::Causal => steps.iter().map(|s| s.filtered.filtered).collect(),
    };
    // Speeds are reported as magnitudes, the heading as the direction of motion (the filter's
    // convention after each update): the smoother can come out with a negative speed along
    // the opposite heading (a pedestrian, whose heading is not measured; a stop), the same
    // motion described from the other end.
    for e in est.iter_mut().filter(|e| e.x[V] < 0.0) {
        e.flip();
    }
    let times: Vec<f64> = steps.iter().map(|s| s.time_s).collect();
    let speeds: Vec<f64> = est.iter().map(|e| e.x[V]).collect();
    let mut points = Vec::with_capacity(steps.len());
    for (k, (s, e)) in steps.iter().zip(&est).enumerate() {
        let accel = slope(&times, &speeds, k, ACCEL_HALF_WINDOW_S, smoothing);
        points.push(TrackPoint {
            time_s: s.time_s,
            camera: s.camera,
            frame: s.frame,
            center_xy: e.position(),
            z: track.z,
            heading_rad: e.x[PSI],
            speed_mps: e.x[V],
            accel_mps2: accel,
            yaw_rate_rad_s: e.x[OMEGA],
            interpolated: !s.measured,
            instance: s.instance,
        });
    }
    Some(Trajectory {
        id,
        class: track.class(),
        size_m: track.size_m(),
        cameras: track.cameras.clone(),
        points,
    })
}

/// Scales of the live filter's longitudinal acceleration noise that the offline smoother
/// chooses from, per track.
pub const ACCEL_NOISE_SCALES: [f64; 6] = [0.2, 0.3, 0.45, 0.7, 1.0, 1.5];
/// Scales of its lateral and yaw-acceleration noise, chosen with them.
pub const TURN_NOISE_SCALES: [f64; 2] = [1.0, 2.0];

/// The track's measurements filtered again with the live filter's process noise scaled by
/// each pair of [`ACCEL_NOISE_SCALES`] and [`TURN_NOISE_SCALES`], the most likely kept (the
/// pair maximising the position innovations' likelihood: maximum-likelihood process noise,
/// per track). The live filter's noise has to admit the hardest braking and the quickest
/// turn-in of any road user; a car cruising along the highway or standing at a signal moves
/// far more steadily, and a smoother held to that noise reads the boxes' centre jitter as
/// changes of speed (a car stopped all scene long read 0.7-1.5 km/h). On the tracking test
/// (seeds 1-3) the choice took the 1-second speeds' RMSE from 0.70 to 0.63 km/h and MOTA
/// from 96.1 to 96.3 % (the smoothed positions are the ones evaluated); on seeds 4-6 MOTA
/// from 93.1 to 94.6 % but the speeds from 0.82 to 0.96 km/h (their MAE 0.39 to 0.38): a car
/// that stops at the signal, smoothed at its whole track's most likely noise, reads 9.4 km/h
/// in the second it stands at 1.5. A grid reaching 0.1 and 2.0 for acceleration chose its
/// ends for most tracks and gave 0.68 km/h, turn scales up to 4 gave 0.81 km/h (runs of
/// biased boxes explained as swerves); the most likely scales per step over a window of
/// +-1 s or +-2.5 s, 0.75 and 0.65 km/h.
///
/// The offline smoother's first pass ([`smooth_offline`] smooths with a linear model along its
/// direction of travel).
///
/// Returns the filtered steps and the chosen (acceleration, turn) scales.
pub(crate) fn most_likely_filter(steps: &[super::TrackStep]) -> (Vec<FilteredStep>, [f64; 2]) {
    let Some(first) = steps.first() else {
        return (Vec::new(), [1.0, 1.0]);
    };
    let inputs: Vec<StepInput> = steps
        .iter()
        .map(|s| StepInput {
            time_s: s.time_s,
            noise: s.noise,
            measurement: s.measurement,
        })
        .collect();
    let mut best: Option<(f64, Vec<FilteredStep>, [f64; 2])> = None;
    for turn in TURN_NOISE_SCALES {
        for accel in ACCEL_NOISE_SCALES {
            let (filtered, log_likelihoods) =
                refilter(first.filtered.filtered, &inputs, accel, turn);
            let log_likelihood: f64 = log_likelihoods.iter().sum();
            if best.as_ref().is_none_or(|b| log_likelihood > b.0) {
                best = Some((log_likelihood, filtered, [accel, turn]));
            }
        }
    }
    let (_, filtered, scales) = best.expect("the scale grids are not empty");
    (filtered, scales)
}

/// Jerk spectral densities along the direction of travel that the offline smoother chooses
/// from, per track, as fractions of the square of the class's `sigma_accel` (m^2/s^5).
pub const JERK_SCALES: [f64; 5] = [0.01, 0.03, 0.1, 0.3, 1.0];
/// Scales of the jerk across the direction of travel, chosen with them, as multiples of the
/// along-track density times `(sigma_lateral / sigma_accel)^2`.
pub const ACROSS_JERK_SCALES: [f64; 2] = [0.5, 2.0];
/// Standard deviation of a track's acceleration at its first step, m/s^2.
pub const INITIAL_ACCEL_SIGMA_MPS2: f64 = 0.5;
/// Speeds below this leave the heading to the CTRV pass, m/s (the velocity's direction is
/// noise there).
const HEADING_MIN_SPEED_MPS: f64 = 0.3;

/// The offline smoother: a linear constant-acceleration Rauch-Tung-Striebel smoother over the
/// track's measurements ([`super::linear`]), its white-jerk noise oriented along the direction
/// of travel of a first CTRV pass ([`most_likely_filter`], smoothed) and its level the most
/// likely of [`JERK_SCALES`] x [`ACROSS_JERK_SCALES`] per track; each box's heading is a
/// pseudo-measurement of no velocity across it. The CTRV smoother linearises about its own
/// filtered states, which are poor for a track's first steps (it starts at zero speed; a
/// pedestrian's heading is not measured at all, so its track starts at an arbitrary heading
/// that the filter turns only as the speed grows), and it has no acceleration, so it lags a
/// road user that speeds up or slows down where the data are one-sided, at a track's ends.
/// The linear model has neither problem: its smoother is exact for its model.
///
/// On the tracking test (`cargo test --release --test tracking -- --nocapture`), seeds 1-3:
/// the 1-second speeds' RMSE 0.62 -> 0.53 km/h (intersection seeds 0.54 / 0.41 / 0.63 ->
/// 0.39 / 0.32 / 0.39, highway seeds 0.68 / 0.89 / 0.63 -> 0.75 / 0.87 / 0.52), MOTA 96.84 ->
/// 97.07 % (the smoothed positions are the ones evaluated); held-out seeds 4-6 0.65 -> 0.62
/// km/h, MOTA 95.69 -> 96.40 %. An initial acceleration sigma of 2 m/s^2: the same on seeds
/// 1-3, 0.64 km/h on 4-6; a jerk grid reaching 0.001: 0.63 on 4-6; per track the more likely of
/// this and the CTRV smoother: 0.58 on 1-3. The heading, where the speed is below
/// [`HEADING_MIN_SPEED_MPS`], and the yaw rate below 1 m/s are the CTRV pass's. Cost: a 10 s,
/// 300-step track smooths in 5.8 ms against 1.9 ms for the CTRV pass alone
/// (`cargo bench --bench tracking -- smooth_trajectory`, both measured on a loaded machine).
fn smooth_offline(steps: &[super::TrackStep]) -> Vec<Estimate> {
    let mut est = rts_smooth(&most_likely_filter(steps).0);
    if steps.len() < 3 {
        return est;
    }
    for e in est.iter_mut().filter(|e| e.x[V] < 0.0) {
        e.flip();
    }
    let first = steps[0].filtered.filtered;
    let mut x0 = CaState::zeros();
    x0[0] = first.x[0];
    x0[1] = first.x[1];
    let mut p0 = CaCov::zeros();
    p0.fixed_view_mut::<2, 2>(0, 0)
        .copy_from(&first.p.fixed_view::<2, 2>(0, 0));
    let speed_var = first.p[(V, V)];
    let accel_var = INITIAL_ACCEL_SIGMA_MPS2.powi(2);
    for (i, var) in [
        (2, speed_var),
        (3, speed_var),
        (4, accel_var),
        (5, accel_var),
    ] {
        p0[(i, i)] = var;
    }
    // Everything but the noise level is the same at every grid point.
    let mut inputs: Vec<CaStep> = steps
        .iter()
        .zip(&est)
        .map(|(s, e)| CaStep {
            time_s: s.time_s,
            position: s.measurement.map(|m| (m.position, m.position_cov)),
            // Across the heading the velocity is zero, to the heading's sigma times the speed
            // (at least 0.5 m/s: standing, it says little).
            heading: s
                .measurement
                .and_then(|m| m.heading)
                .map(|(psi, sigma)| (psi, (e.x[V].abs().max(0.5) * sigma).powi(2))),
            along: Vector2::new(e.x[PSI].cos(), e.x[PSI].sin()),
            q_along: 0.0,
            q_across: 0.0,
        })
        .collect();
    let mut best: Option<CaSmoothed> = None;
    for across in ACROSS_JERK_SCALES {
        for jerk in JERK_SCALES {
            for (c, s) in inputs.iter_mut().zip(steps) {
                let (sa, sl) = (s.noise.sigma_accel, s.noise.sigma_lateral);
                c.q_along = sa * sa * jerk;
                c.q_across = c.q_along * (sl / sa).powi(2) * across;
            }
            let r = linear_smooth((x0, p0), &inputs);
            if best
                .as_ref()
                .is_none_or(|b| r.log_likelihood > b.log_likelihood)
            {
                best = Some(r);
            }
        }
    }
    let best = best.expect("the scale grids are not empty");
    for (e, (x, p)) in est.iter_mut().zip(&best.states) {
        let v = Vector2::new(x[2], x[3]);
        let a = Vector2::new(x[4], x[5]);
        let speed = v.norm();
        e.x[0] = x[0];
        e.x[1] = x[1];
        e.x[V] = speed;
        if speed > HEADING_MIN_SPEED_MPS {
            e.x[PSI] = v.y.atan2(v.x);
        }
        if speed > 1.0 {
            e.x[OMEGA] = (v.x * a.y - v.y * a.x) / (speed * speed);
        }
        e.p.fixed_view_mut::<2, 2>(0, 0)
            .copy_from(&p.fixed_view::<2, 2>(0, 0));
    }
    est
}

/// Least-squares slope of `y` over `t` in a window around `k` (before and after it offline,
/// before it only when live).
fn slope(t: &[f64], y: &[f64], k: usize, half_s: f64, smoothing: Smoothing) -> f64 {
    let hi = match smoothing {
        Smoothing::Rts => t[k] + half_s,
        Smoothing::Causal => t[k],
    };
    let lo = match smoothing {
        Smoothing::Rts => t[k] - half_s,
        Smoothing::Causal => t[k] - 2.0 * half_s,
    };
    let idx: Vec<usize> = (0..t.len()).filter(|&i| t[i] >= lo && t[i] <= hi).collect();
    if idx.len() < 2 {
        return 0.0;
    }
    let n = idx.len() as f64;
    let mt = idx.iter().map(|&i| t[i]).sum::<f64>() / n;
    let my = idx.iter().map(|&i| y[i]).sum::<f64>() / n;
    let (mut sty, mut stt) = (0.0, 0.0);
    for &i in &idx {
        sty += (t[i] - mt) * (y[i] - my);
        stt += (t[i] - mt).powi(2);
    }
    if stt > 0.0 {
        sty / stt
    } else {
        0.0
    }
}

/// One second of a road user's speed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SecondSample {
    /// The second `[start_s, start_s + 1)` on the scene clock (whole seconds).
    pub start_s: f64,
    /// Mean speed over the second, m/s.
    pub speed_mps: f64,
    /// Steps averaged.
    pub count: usize,
}

impl SecondSample {
    /// The speed in km/h (Chen et al. report theirs so).
    pub fn speed_kmh(&self) -> f64 {
        KMH_PER_MPS * self.speed_mps
    }
}

/// Chen et al.'s 1-second speeds of a trajectory (see [`second_speeds`]).
pub fn one_second_speeds(points: &[TrackPoint]) -> Vec<SecondSample> {
    let samples: Vec<(f64, Vector2<f64>)> = points
        .iter()
        .map(|p| (p.time_s, velocity(p.speed_mps, p.heading_rad)))
        .collect();
    second_speeds(&samples)
}

/// The velocity vector of a speed along a heading, m/s.
pub fn velocity(speed_mps: f64, heading_rad: f64) -> Vector2<f64> {
    Vector2::new(heading_rad.cos(), heading_rad.sin()) * speed_mps
}

/// Chen et al.'s 1-second speeds from `(time_s, velocity)` samples in time order: in each
/// whole second of the scene clock that the samples cover from its first tenth to its last
/// tenth (a second only partly seen is left out), the mean of the per-step speeds.
///
/// Each step's speed counts with the sign of its velocity along the second's net direction of
/// travel (the sum of the velocities): a road user standing still has an estimated speed that
/// jitters around zero, its direction flipping with the sign, and the mean of the magnitudes
/// would read that jitter as motion. (On the tracking test this changed the RMSE by under
/// 0.01 km/h: the car stopped all scene long that read 0.7-1.5 km/h drifted one way within
/// each second; `most_likely_filter`'s lower noise is what steadied it.) The signed mean is
/// the rate of displacement along the direction of travel, the same as the mean speed
/// wherever the road user does not turn back within the second; a turn within the second
/// keeps every step's sign (a 90-degree turn puts the ends 45 degrees off the net
/// direction).
pub fn second_speeds(samples: &[(f64, Vector2<f64>)]) -> Vec<SecondSample> {
    let (Some(first), Some(last)) = (samples.first(), samples.last()) else {
        return Vec::new();
    };
    let (t0, t1) = (first.0, last.0);
    let mut out = Vec::new();
    let mut s = t0.floor();
    while s + 1.0 <= t1 + 0.1 {
        let covered = t0 <= s + 0.1 && t1 >= s + 0.9;
        let inside: Vec<Vector2<f64>> = if covered {
            samples
                .iter()
                .filter(|(t, _)| *t >= s && *t < s + 1.0)
                .map(|(_, v)| *v)
                .collect()
        } else {
            Vec::new()
        };
        if !inside.is_empty() {
            let net: Vector2<f64> = inside.iter().sum();
            let signed: f64 = inside
                .iter()
                .map(|v| {
                    if v.dot(&net) < 0.0 {
                        -v.norm()
                    } else {
                        v.norm()
                    }
                })
                .sum();
            out.push(SecondSample {
                start_s: s,
                speed_mps: (signed / inside.len() as f64).max(0.0),
                count: inside.len(),
            });
        }
        s += 1.0;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pt(t: f64, v: f64) -> TrackPoint {
        TrackPoint {
            time_s: t,
            camera: 0,
            frame: 0,
            center_xy: Vector2::zeros(),
            z: 0.0,
            heading_rad: 0.0,
            speed_mps: v,
            accel_mps2: 0.0,
            yaw_rate_rad_s: 0.0,
            interpolated: false,
            instance: None,
        }
    }

    #[test]
    fn one_second_samples_average_whole_seconds() {
        // 10 Hz from 0.35 s to 3.05 s, speed = 2 t: the second [0, 1) is only partly seen.
        let pts: Vec<TrackPoint> = (0..28)
            .map(|k| 0.35 + k as f64 * 0.1)
            .map(|t| pt(t, 2.0 * t))
            .collect();
        let s = one_second_speeds(&pts);
        let starts: Vec<f64> = s.iter().map(|x| x.start_s).collect();
        assert_eq!(starts, vec![1.0, 2.0]);
        // Mean of 2 t over t = 1.05 .. 1.95: 3.0.
        assert!((s[0].speed_mps - 3.0).abs() < 1e-9, "{:?}", s[0]);
        assert_eq!(s[0].count, 10);
    }

    #[test]
    fn one_second_samples_of_a_road_user_standing_still_are_near_zero() {
        // Speed magnitudes 0.3 m/s, the direction flipping every step: no net motion.
        let pts: Vec<TrackPoint> = (0..20)
            .map(|k| {
                let mut p = pt(k as f64 * 0.05, 0.3);
                p.heading_rad = if k % 2 == 0 {
                    0.5
                } else {
                    0.5 + std::f64::consts::PI
                };
                p
            })
            .collect();
        let s = one_second_speeds(&pts);
        assert_eq!(s.len(), 1);
        assert!(s[0].speed_mps.abs() < 1e-9, "{:?}", s[0]);
        // Three steps forward for one back: half the magnitude.
        let pts: Vec<TrackPoint> = (0..20)
            .map(|k| {
                let mut p = pt(k as f64 * 0.05, 0.4);
                p.heading_rad = if k % 4 == 3 {
                    std::f64::consts::PI
                } else {
                    0.0
                };
                p
            })
            .collect();
        assert!((one_second_speeds(&pts)[0].speed_mps - 0.2).abs() < 1e-9);
    }

    #[test]
    fn one_second_samples_of_a_turn_are_the_mean_speed() {
        // A quarter turn within the second at 5 m/s.
        let pts: Vec<TrackPoint> = (0..10)
            .map(|k| {
                let mut p = pt(k as f64 * 0.1, 5.0);
                p.heading_rad = k as f64 * 0.1 * std::f64::consts::FRAC_PI_2;
                p
            })
            .collect();
        assert!((one_second_speeds(&pts)[0].speed_mps - 5.0).abs() < 1e-9);
    }

    #[test]
    fn slope_of_a_line() {
        let t: Vec<f64> = (0..20).map(|k| k as f64 * 0.05).collect();
        let y: Vec<f64> = t.iter().map(|t| 3.0 - 1.5 * t).collect();
        for k in [0, 10, 19] {
            assert!((slope(&t, &y, k, 0.25, Smoothing::Rts) + 1.5).abs() < 1e-9);
            assert!(k == 0 || (slope(&t, &y, k, 0.25, Smoothing::Causal) + 1.5).abs() < 1e-9);
        }
    }
}
