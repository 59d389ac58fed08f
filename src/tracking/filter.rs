//! A constant turn rate and velocity (CTRV) extended Kalman filter on the ground, and its
//! Rauch-Tung-Striebel smoother. Pure math.
//!
//! State `[x, y, v, psi, omega]`: position (m), speed along the heading (m/s, signed), heading
//! (rad, counter-clockwise from x), yaw rate (rad/s). Constant velocity is the `omega = 0` case
//! of the same model, so a road user driving straight and one turning at an intersection need no
//! model switch (an interacting-multiple-model filter would mix CV and CT; CTRV with a yaw-
//! acceleration noise covers both at a fraction of the cost).
//!
//! Process noise: white longitudinal acceleration (`sigma_accel`), lateral acceleration
//! (`sigma_lateral`: pedestrians step sideways, vehicles change lanes) and yaw acceleration
//! (`sigma_yaw_accel`), each integrated over the step (the piecewise-constant white-noise model
//! of Bar-Shalom).

use nalgebra::{Matrix2, Matrix5, SMatrix, Vector2, Vector5};
use std::f64::consts::PI;

/// The CTRV state: x, y (m), speed (m/s), heading (rad), yaw rate (rad/s).
pub type State = Vector5<f64>;
/// The state's covariance.
pub type Cov = Matrix5<f64>;

/// Index of x in the state.
pub const X: usize = 0;
/// Index of y.
pub const Y: usize = 1;
/// Index of the speed along the heading.
pub const V: usize = 2;
/// Index of the heading.
pub const PSI: usize = 3;
/// Index of the yaw rate.
pub const OMEGA: usize = 4;

/// Wraps an angle to (-pi, pi].
pub fn wrap_angle(a: f64) -> f64 {
    let w = (a + PI).rem_euclid(2.0 * PI) - PI;
    if w <= -PI {
        w + 2.0 * PI
    } else {
        w
    }
}

/// Wraps the difference of two axis directions (each taken modulo pi) to [-pi/2, pi/2].
pub fn wrap_axis_angle(a: f64) -> f64 {
    let w = wrap_angle(a);
    if w.abs() > PI / 2.0 {
        wrap_angle(w + PI)
    } else {
        w
    }
}

/// Process noise spectral densities.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MotionNoise {
    /// Longitudinal acceleration, m/s^2 (1 sigma).
    pub sigma_accel: f64,
    /// Lateral acceleration, m/s^2.
    pub sigma_lateral: f64,
    /// Yaw acceleration, rad/s^2.
    pub sigma_yaw_accel: f64,
}

/// The filter's estimate.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Estimate {
    /// The state.
    pub x: State,
    /// Its covariance.
    pub p: Cov,
}

/// One prediction: the predicted estimate and the transition's Jacobian (for the smoother).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Prediction {
    /// The predicted estimate.
    pub estimate: Estimate,
    /// The transition's Jacobian.
    pub f: Cov,
}

impl Estimate {
    /// The position (x, y), m.
    pub fn position(&self) -> Vector2<f64> {
        Vector2::new(self.x[X], self.x[Y])
    }

    /// The position's covariance, m^2.
    pub fn position_cov(&self) -> Matrix2<f64> {
        self.p.fixed_view::<2, 2>(0, 0).into_owned()
    }

    /// Velocity vector on the ground, m/s.
    pub fn velocity(&self) -> Vector2<f64> {
        Vector2::new(self.x[PSI].cos(), self.x[PSI].sin()) * self.x[V]
    }

    /// The estimate `dt_s` later (negative `dt_s` is allowed for a few milliseconds of clock
    /// jitter between cameras, and handled the same way).
    pub fn predict(&self, dt_s: f64, noise: &MotionNoise) -> Prediction {
        let (x, f) = transition(&self.x, dt_s);
        let (s, c) = self.x[PSI].sin_cos();
        let h2 = dt_s * dt_s / 2.0;
        // Noise input matrix: [longitudinal accel, lateral accel, yaw accel].
        let g = SMatrix::<f64, 5, 3>::from_row_slice(&[
            h2 * c,
            -h2 * s,
            0.0,
            h2 * s,
            h2 * c,
            0.0,
            dt_s,
            0.0,
            0.0,
            0.0,
            0.0,
            h2,
            0.0,
            0.0,
            dt_s,
        ]);
        let q = nalgebra::Matrix3::from_diagonal(&nalgebra::Vector3::new(
            noise.sigma_accel.powi(2),
            noise.sigma_lateral.powi(2),
            noise.sigma_yaw_accel.powi(2),
        ));
        let p = f * self.p * f.transpose() + g * q * g.transpose();
        Prediction {
            estimate: Estimate {
                x,
                p: (p + p.transpose()) * 0.5,
            },
            f,
        }
    }

    /// Squared Mahalanobis distance of a position measurement and its innovation covariance.
    pub fn position_distance2(&self, z: &Vector2<f64>, r: &Matrix2<f64>) -> f64 {
        let s = self.position_cov() + r;
        let d = z - self.position();
        match s.try_inverse() {
            Some(si) => (d.transpose() * si * d)[0],
            None => f64::INFINITY,
        }
    }

    /// Kalman update with a position measurement `z` of covariance `r` (Joseph form).
    pub fn update_position(&mut self, z: &Vector2<f64>, r: &Matrix2<f64>) {
        let mut h = SMatrix::<f64, 2, 5>::zeros();
        h[(0, X)] = 1.0;
        h[(1, Y)] = 1.0;
        let innov = z - self.position();
        self.update(&h, &innov, r);
    }

    /// Kalman update with a heading measurement (rad) of standard deviation `sigma_rad`. A
    /// heading is known up to its direction for some shapes: the measurement is taken modulo pi
    /// when `modulo_pi`.
    pub fn update_heading(&mut self, psi: f64, sigma_rad: f64, modulo_pi: bool) {
        let innov = if modulo_pi {
            wrap_axis_angle(psi - self.x[PSI])
        } else {
            wrap_angle(psi - self.x[PSI])
        };
        let mut h = SMatrix::<f64, 1, 5>::zeros();
        h[(0, PSI)] = 1.0;
        self.update(
            &h,
            &nalgebra::Vector1::new(innov),
            &nalgebra::Matrix1::new(sigma_rad * sigma_rad),
        );
    }

    fn update<const M: usize>(
        &mut self,
        h: &SMatrix<f64, M, 5>,
        innov: &SMatrix<f64, M, 1>,
        r: &SMatrix<f64, M, M>,
    ) {
        let s = h * self.p * h.transpose() + r;
        let Some(si) = s.try_inverse() else {
            return;
        };
        let k = self.p * h.transpose() * si;
        self.x += k * innov;
        self.x[PSI] = wrap_angle(self.x[PSI]);
        let ikh = Cov::identity() - k * h;
        let p = ikh * self.p * ikh.transpose() + k * r * k.transpose();
        self.p = (p + p.transpose()) * 0.5;
    }

    /// Turns the state around (heading + pi, speed negated): the same motion, described from
    /// the other end. Used when a road user's speed comes out negative.
    pub fn flip(&mut self) {
        self.x[V] = -self.x[V];
        self.x[PSI] = wrap_angle(self.x[PSI] + PI);
        let mut j = Cov::identity();
        j[(V, V)] = -1.0;
        self.p = j * self.p * j;
    }
}

/// The CTRV transition and its Jacobian.
pub fn transition(x: &State, dt: f64) -> (State, Cov) {
    let (px, py, v, psi, w) = (x[X], x[Y], x[V], x[PSI], x[OMEGA]);
    let (s0, c0) = psi.sin_cos();
    let mut f = Cov::identity();
    let mut out = *x;
    if w.abs() > 1e-4 {
        let (s1, c1) = (psi + w * dt).sin_cos();
        out[X] = px + v / w * (s1 - s0);
        out[Y] = py + v / w * (c0 - c1);
        f[(X, V)] = (s1 - s0) / w;
        f[(X, PSI)] = v / w * (c1 - c0);
        f[(X, OMEGA)] = v * c1 * dt / w - v * (s1 - s0) / (w * w);
        f[(Y, V)] = (c0 - c1) / w;
        f[(Y, PSI)] = v / w * (s1 - s0);
        f[(Y, OMEGA)] = v * s1 * dt / w - v * (c0 - c1) / (w * w);
    } else {
        // The limit omega -> 0, to second order in omega (continuous with the branch above).
        out[X] = px + v * dt * c0 - v * w * dt * dt / 2.0 * s0;
        out[Y] = py + v * dt * s0 + v * w * dt * dt / 2.0 * c0;
        f[(X, V)] = c0 * dt;
        f[(X, PSI)] = -v * s0 * dt;
        f[(X, OMEGA)] = -v * s0 * dt * dt / 2.0;
        f[(Y, V)] = s0 * dt;
        f[(Y, PSI)] = v * c0 * dt;
        f[(Y, OMEGA)] = v * c0 * dt * dt / 2.0;
    }
    out[PSI] = wrap_angle(psi + w * dt);
    f[(PSI, OMEGA)] = dt;
    (out, f)
}

/// One step of a filtered sequence, as the smoother needs it: the filtered estimate at this
/// step, and the prediction into this step from the previous one (`None` at the first step).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FilteredStep {
    /// The estimate after this step.
    pub filtered: Estimate,
    /// The prediction into this step (`None` at the first).
    pub predicted: Option<Prediction>,
}

/// What a detection told the filter at one step: its footprint centre with that centre's
/// covariance, and its heading with the heading's standard deviation (taken modulo pi).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Measurement {
    /// The footprint centre, m.
    pub position: Vector2<f64>,
    /// Its covariance, m^2.
    pub position_cov: Matrix2<f64>,
    /// The heading (rad, modulo pi) and its standard deviation, when measured.
    pub heading: Option<(f64, f64)>,
    /// The road user's motion as its recent measurements show it, when it contradicts the
    /// state's: the kinematics restart from it ([`Estimate::restart_motion`]).
    pub motion: Option<Motion>,
}

/// A direction and speed of motion measured from two positions of a road user (not from the
/// filter): direction (rad, counter-clockwise from x) and speed (m/s), each with its standard
/// deviation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Motion {
    /// Direction of motion, rad counter-clockwise from x.
    pub direction_rad: f64,
    /// Its standard deviation, rad.
    pub direction_sigma_rad: f64,
    /// Speed, m/s.
    pub speed_mps: f64,
    /// Its standard deviation, m/s.
    pub speed_sigma_mps: f64,
}

impl Motion {
    /// The motion of `to` seen from `from` over `dt_s` (`from`'s and `to`'s covariances
    /// `from_cov`, `to_cov`); `None` for no displacement or no time.
    pub fn between(
        from: &Vector2<f64>,
        from_cov: &Matrix2<f64>,
        to: &Vector2<f64>,
        to_cov: &Matrix2<f64>,
        dt_s: f64,
    ) -> Option<Motion> {
        let d = to - from;
        let dist_m = d.norm();
        if dist_m <= 0.0 || dt_s <= 0.0 {
            return None;
        }
        let along = d / dist_m;
        let across = Vector2::new(-along.y, along.x);
        let cov = from_cov + to_cov;
        let var = |u: &Vector2<f64>| (u.transpose() * cov * u)[0];
        Some(Motion {
            direction_rad: d.y.atan2(d.x),
            direction_sigma_rad: (var(&across).sqrt() / dist_m).atan(),
            speed_mps: dist_m / dt_s,
            speed_sigma_mps: var(&along).sqrt() / dt_s,
        })
    }
}

impl Estimate {
    /// The update with one detection: position, then heading, then the state turned around
    /// if its speed came out negative (the convention that the heading is the direction of
    /// motion).
    pub fn apply(&mut self, m: &Measurement) {
        if let Some(motion) = &m.motion {
            self.restart_motion(motion);
        }
        self.update_position(&m.position, &m.position_cov);
        if let Some((psi, sigma)) = m.heading {
            self.update_heading(psi, sigma, true);
        }
        if self.x[V] < 0.0 {
            self.flip();
        }
    }

    /// The kinematics (speed, heading, yaw rate) replaced by a measured motion, uncorrelated
    /// with the position: what a filter whose heading a wrong measurement pinned (it can only
    /// move along its heading) needs to follow the road user again. The position stays.
    pub fn restart_motion(&mut self, motion: &Motion) {
        self.x[V] = motion.speed_mps;
        self.x[PSI] = wrap_angle(motion.direction_rad);
        self.x[OMEGA] = 0.0;
        let yaw_rate_var = self.p[(OMEGA, OMEGA)];
        for i in V..=OMEGA {
            for j in 0..5 {
                self.p[(i, j)] = 0.0;
                self.p[(j, i)] = 0.0;
            }
        }
        self.p[(V, V)] = motion.speed_sigma_mps.powi(2);
        self.p[(PSI, PSI)] = motion.direction_sigma_rad.powi(2);
        self.p[(OMEGA, OMEGA)] = yaw_rate_var;
    }

    /// Log-likelihood of a position measurement `z` of covariance `r` before the update
    /// (Gaussian, 2 dof, `ln(2 pi)` left out); `None` when the innovation covariance is
    /// singular.
    pub fn position_log_likelihood(&self, z: &Vector2<f64>, r: &Matrix2<f64>) -> Option<f64> {
        innovation_log_likelihood(&(z - self.position()), &(self.position_cov() + r))
    }
}

/// Log-likelihood of a 2-D innovation `d` of covariance `s` (Gaussian, `ln(2 pi)` left out);
/// `None` when `s` is singular or not positive definite.
pub fn innovation_log_likelihood(d: &Vector2<f64>, s: &Matrix2<f64>) -> Option<f64> {
    let det = s.determinant();
    let si = s.try_inverse()?;
    let d2 = (d.transpose() * si * d)[0];
    (d2.is_finite() && det > 0.0).then(|| -0.5 * (d2 + det.ln()))
}

/// One step of a track for [`refilter`]: its time, the prediction's noise into it, and the
/// detection that updated it (`None`: the prediction bridged a gap).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepInput {
    /// The step's time, s.
    pub time_s: f64,
    /// The process noise of the prediction into it.
    pub noise: MotionNoise,
    /// The detection that updated it (`None`: the prediction bridged a gap).
    pub measurement: Option<Measurement>,
}

/// The filter run again from `initial` (the estimate at the first step) over the later steps,
/// with every step's longitudinal acceleration noise scaled by `accel_scale` and its lateral
/// and yaw-acceleration noise by `turn_scale`: the filtered sequence (for [`rts_smooth`]) and
/// each step's position innovation log-likelihood (0 where nothing was measured), the
/// evidence for that noise level.
pub fn refilter(
    initial: Estimate,
    steps: &[StepInput],
    accel_scale: f64,
    turn_scale: f64,
) -> (Vec<FilteredStep>, Vec<f64>) {
    let mut out = Vec::with_capacity(steps.len());
    let mut log_likelihoods = Vec::with_capacity(steps.len());
    out.push(FilteredStep {
        filtered: initial,
        predicted: None,
    });
    log_likelihoods.push(0.0);
    let mut est = initial;
    for w in steps.windows(2) {
        let noise = MotionNoise {
            sigma_accel: w[1].noise.sigma_accel * accel_scale,
            sigma_lateral: w[1].noise.sigma_lateral * turn_scale,
            sigma_yaw_accel: w[1].noise.sigma_yaw_accel * turn_scale,
        };
        let pred = est.predict(w[1].time_s - w[0].time_s, &noise);
        est = pred.estimate;
        let mut log_likelihood = 0.0;
        if let Some(m) = &w[1].measurement {
            log_likelihood = est
                .position_log_likelihood(&m.position, &m.position_cov)
                .unwrap_or(0.0);
            est.apply(m);
        }
        log_likelihoods.push(log_likelihood);
        out.push(FilteredStep {
            filtered: est,
            predicted: Some(pred),
        });
    }
    (out, log_likelihoods)
}

/// The Rauch-Tung-Striebel smoother over a filtered sequence (extended form: the transition's
/// Jacobians linearise it; angle differences are wrapped). Returns one smoothed estimate per
/// step; the last one is the filter's own.
pub fn rts_smooth(steps: &[FilteredStep]) -> Vec<Estimate> {
    let n = steps.len();
    let mut out: Vec<Estimate> = steps.iter().map(|s| s.filtered).collect();
    if n < 2 {
        return out;
    }
    for k in (0..n - 1).rev() {
        let Some(pred) = steps[k + 1].predicted else {
            continue;
        };
        let pf = steps[k].filtered.p;
        let Some(pp_inv) = pred.estimate.p.try_inverse() else {
            continue;
        };
        let c = pf * pred.f.transpose() * pp_inv;
        let mut dx = out[k + 1].x - pred.estimate.x;
        dx[PSI] = wrap_angle(dx[PSI]);
        let mut x = steps[k].filtered.x + c * dx;
        x[PSI] = wrap_angle(x[PSI]);
        let p = pf + c * (out[k + 1].p - pred.estimate.p) * c.transpose();
        out[k] = Estimate {
            x,
            p: (p + p.transpose()) * 0.5,
        };
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};

    fn noise() -> MotionNoise {
        MotionNoise {
            sigma_accel: 1.0,
            sigma_lateral: 0.2,
            sigma_yaw_accel: 0.3,
        }
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        for &(v, w) in &[(10.0, 0.3), (5.0, 0.0), (8.0, 5e-5), (-3.0, -0.7)] {
            let x = State::new(3.0, -2.0, v, 0.7, w);
            let dt = 0.1;
            let (_, f) = transition(&x, dt);
            for j in 0..5 {
                let h = 1e-6;
                let mut a = x;
                let mut b = x;
                a[j] += h;
                b[j] -= h;
                let (fa, _) = transition(&a, dt);
                let (fb, _) = transition(&b, dt);
                for i in 0..5 {
                    let mut d = fa[i] - fb[i];
                    if i == PSI {
                        d = wrap_angle(d);
                    }
                    let num = d / (2.0 * h);
                    assert!(
                        (num - f[(i, j)]).abs() < 1e-5,
                        "v {v} w {w}: F[{i},{j}] {} vs {num}",
                        f[(i, j)]
                    );
                }
            }
        }
    }

    #[test]
    fn a_circle_is_followed_exactly() {
        // Exact CTRV motion: one prediction lands on the circle.
        let x = State::new(0.0, 0.0, 10.0, 0.0, 0.5);
        let (y, _) = transition(&x, PI / 0.5);
        // Half a turn of radius 20 m: at (0, 40), heading pi.
        assert!((y[X]).abs() < 1e-9 && (y[Y] - 40.0).abs() < 1e-9, "{y}");
        assert!((wrap_angle(y[PSI]) - PI).abs() < 1e-9);
    }

    /// Turning at constant speed and yaw rate with noisy positions at 30 Hz: the filter finds
    /// the speed and the yaw rate, and the smoother halves the filter's position error.
    #[test]
    fn filter_and_smoother_on_a_turn() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let sigma = 0.15;
        let nd = Normal::new(0.0, sigma).unwrap();
        let truth = |t: f64| {
            let (v, w) = (8.0, 0.4);
            transition(&State::new(0.0, 0.0, v, 0.2, w), t).0
        };
        let r = Matrix2::identity() * sigma * sigma;
        let dt = 1.0 / 30.0;
        let mut est = Estimate {
            x: State::new(0.0, 0.0, 0.0, 0.2, 0.0),
            p: Cov::from_diagonal(&Vector5::new(1.0, 1.0, 100.0, 0.3, 1.0)),
        };
        let mut steps = Vec::new();
        let mut truths = Vec::new();
        for k in 0..150 {
            let t = k as f64 * dt;
            let pred = if k == 0 {
                None
            } else {
                let p = est.predict(dt, &noise());
                est = p.estimate;
                Some(p)
            };
            let tr = truth(t);
            let z = Vector2::new(tr[X] + nd.sample(&mut rng), tr[Y] + nd.sample(&mut rng));
            est.update_position(&z, &r);
            steps.push(FilteredStep {
                filtered: est,
                predicted: pred,
            });
            truths.push(tr);
        }
        let smoothed = rts_smooth(&steps);
        let rms =
            |e: &dyn Fn(usize) -> f64| ((60..150).map(|k| e(k).powi(2)).sum::<f64>() / 90.0).sqrt();
        let pos_f = rms(&|k| {
            (steps[k].filtered.position() - Vector2::new(truths[k][X], truths[k][Y])).norm()
        });
        let pos_s =
            rms(&|k| (smoothed[k].position() - Vector2::new(truths[k][X], truths[k][Y])).norm());
        let v_s = rms(&|k| smoothed[k].x[V] - 8.0);
        let w_s = rms(&|k| smoothed[k].x[OMEGA] - 0.4);
        assert!(
            pos_s < pos_f * 0.8 && pos_s < 0.06,
            "filtered {pos_f} smoothed {pos_s}"
        );
        assert!(v_s < 0.1, "speed rms {v_s}");
        assert!(w_s < 0.05, "yaw rate rms {w_s}");
    }

    #[test]
    fn refilter_at_scale_one_is_the_live_filter() {
        use rand::SeedableRng;
        let mut rng = rand::rngs::StdRng::seed_from_u64(3);
        let n = Normal::new(0.0, 0.2).unwrap();
        let initial = Estimate {
            x: State::new(0.0, 0.0, 0.0, 0.2, 0.0),
            p: Cov::from_diagonal(&Vector5::new(0.04, 0.04, 100.0, 0.1, 0.09)),
        };
        let mut inputs = vec![StepInput {
            time_s: 0.0,
            noise: noise(),
            measurement: None,
        }];
        let (mut est, mut live, mut ll) = (initial, vec![initial], 0.0);
        for k in 1..40 {
            let t = k as f64 / 15.0;
            // Every fourth step bridged; headings on every other one.
            let measurement = (k % 4 != 0).then(|| Measurement {
                position: Vector2::new(8.0 * t + n.sample(&mut rng), 1.5 * t + n.sample(&mut rng)),
                position_cov: Matrix2::identity() * 0.04,
                heading: (k % 2 == 0).then_some((0.19, 0.1)),
                motion: None,
            });
            est = est.predict(1.0 / 15.0, &noise()).estimate;
            if let Some(m) = &measurement {
                ll += est
                    .position_log_likelihood(&m.position, &m.position_cov)
                    .unwrap();
                est.apply(m);
            }
            live.push(est);
            inputs.push(StepInput {
                time_s: t,
                noise: noise(),
                measurement,
            });
        }
        let (again, log_likelihoods) = refilter(initial, &inputs, 1.0, 1.0);
        let log_likelihood: f64 = log_likelihoods.iter().sum();
        for (a, b) in again.iter().zip(&live) {
            assert!((a.filtered.x - b.x).norm() < 1e-9 && (a.filtered.p - b.p).norm() < 1e-9);
        }
        assert!((log_likelihood - ll).abs() < 1e-6, "{log_likelihood} {ll}");
        // A smaller acceleration noise is more likely for this constant-velocity motion.
        assert!(refilter(initial, &inputs, 0.3, 1.0).1.iter().sum::<f64>() > log_likelihood);
    }

    #[test]
    fn a_measured_motion_restarts_the_kinematics_and_keeps_the_position() {
        // 2 m along -y in 0.25 s, each end 0.1 m (across) and 0.3 m (along) uncertain.
        let cov = Matrix2::new(0.01, 0.0, 0.0, 0.09);
        let m = Motion::between(
            &Vector2::new(1.0, 2.0),
            &cov,
            &Vector2::new(1.0, 0.0),
            &cov,
            0.25,
        )
        .unwrap();
        assert!((m.direction_rad + PI / 2.0).abs() < 1e-12);
        assert!((m.speed_mps - 8.0).abs() < 1e-12);
        assert!((m.speed_sigma_mps - 0.18f64.sqrt() / 0.25).abs() < 1e-12);
        assert!((m.direction_sigma_rad - (0.02f64.sqrt() / 2.0).atan()).abs() < 1e-12);
        let mut e = Estimate {
            x: State::new(1.0, 0.0, 2.0, 2.27, 0.1),
            p: Cov::identity() * 0.5,
        };
        e.restart_motion(&m);
        assert_eq!(e.position(), Vector2::new(1.0, 0.0));
        assert!((e.velocity() - Vector2::new(0.0, -8.0)).norm() < 1e-12);
        assert_eq!(e.x[OMEGA], 0.0);
        assert_eq!(e.p[(X, X)], 0.5);
        assert_eq!(e.p[(X, V)], 0.0);
        assert!((e.p[(V, V)] - m.speed_sigma_mps.powi(2)).abs() < 1e-12);
        assert!(Motion::between(&Vector2::zeros(), &cov, &Vector2::zeros(), &cov, 0.25).is_none());
    }

    #[test]
    fn flip_keeps_the_motion() {
        let mut e = Estimate {
            x: State::new(1.0, 2.0, -5.0, 0.3, 0.1),
            p: Cov::identity(),
        };
        let before = e.predict(0.5, &noise()).estimate.position();
        e.flip();
        let after = e.predict(0.5, &noise()).estimate.position();
        assert!((before - after).norm() < 1e-12);
        assert!(e.x[V] > 0.0);
    }
}
