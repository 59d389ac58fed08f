//! A linear constant-acceleration (CA) Kalman filter and Rauch-Tung-Striebel smoother on the
//! ground, in Cartesian coordinates: state `[x, y, vx, vy, ax, ay]`. Pure math.
//!
//! The offline smoother's model ([`super::kinematics`]): no linearisation anywhere (the CTRV
//! smoother linearises about its own filtered states, which are poor at a track's start) and
//! acceleration in the state (the CTRV smoother lags a road user that speeds up or slows down
//! at a track's ends). The white-jerk process noise (continuous, Bar-Shalom's discretisation)
//! is oriented along and across a given direction of travel per step (from a first CTRV
//! pass), so the model stays linear and still knows that vehicles do not slide sideways. A
//! box's heading is a linear pseudo-measurement: the velocity across it is zero.

use super::filter::innovation_log_likelihood;
use nalgebra::{Matrix2, SMatrix, SVector, Vector2};

/// The constant-acceleration state: position, velocity, acceleration in x and y.
pub type CaState = SVector<f64, 6>;
/// Its covariance.
pub type CaCov = SMatrix<f64, 6, 6>;

/// One step's input.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CaStep {
    /// The step's time, s.
    pub time_s: f64,
    /// Footprint centre and its covariance, when measured.
    pub position: Option<(Vector2<f64>, Matrix2<f64>)>,
    /// A measured heading (rad, modulo pi) and the variance of the velocity across it, m^2/s^2.
    pub heading: Option<(f64, f64)>,
    /// Unit direction of travel that orients the process noise.
    pub along: Vector2<f64>,
    /// Jerk spectral densities along and across `along`, m^2/s^5.
    pub q_along: f64,
    /// ... and across it.
    pub q_across: f64,
}

/// Filtered and smoothed estimates, and the position innovations' log-likelihood.
pub struct CaSmoothed {
    /// Per step, the smoothed state and covariance.
    pub states: Vec<(CaState, CaCov)>,
    /// Log-likelihood of the position innovations of the forward filter.
    pub log_likelihood: f64,
}

fn transition(dt: f64) -> CaCov {
    let mut f = CaCov::identity();
    for a in 0..2 {
        f[(a, 2 + a)] = dt;
        f[(a, 4 + a)] = dt * dt / 2.0;
        f[(2 + a, 4 + a)] = dt;
    }
    f
}

fn process_noise(dt: f64, along: &Vector2<f64>, q_along: f64, q_across: f64) -> CaCov {
    let n = Vector2::new(-along.y, along.x);
    let sigma: Matrix2<f64> = along * along.transpose() * q_along + n * n.transpose() * q_across;
    let dt = dt.abs();
    let k = [
        [dt.powi(5) / 20.0, dt.powi(4) / 8.0, dt.powi(3) / 6.0],
        [dt.powi(4) / 8.0, dt.powi(3) / 3.0, dt.powi(2) / 2.0],
        [dt.powi(3) / 6.0, dt.powi(2) / 2.0, dt],
    ];
    let mut q = CaCov::zeros();
    for (i, row) in k.iter().enumerate() {
        for (j, kij) in row.iter().enumerate() {
            q.fixed_view_mut::<2, 2>(2 * i, 2 * j)
                .copy_from(&(sigma * *kij));
        }
    }
    q
}

fn update<const M: usize>(
    x: &mut CaState,
    p: &mut CaCov,
    h: &SMatrix<f64, M, 6>,
    innov: &SVector<f64, M>,
    r: &SMatrix<f64, M, M>,
) {
    let s = h * *p * h.transpose() + r;
    let Some(si) = s.try_inverse() else {
        return;
    };
    let k = *p * h.transpose() * si;
    *x += k * innov;
    let ikh = CaCov::identity() - k * h;
    let np = ikh * *p * ikh.transpose() + k * r * k.transpose();
    *p = (np + np.transpose()) * 0.5;
}

/// Filters `steps` from `initial` (the estimate at the first step, which is not measured
/// again) and smooths the result.
pub fn smooth(initial: (CaState, CaCov), steps: &[CaStep]) -> CaSmoothed {
    let n = steps.len();
    let mut filtered: Vec<(CaState, CaCov)> = Vec::with_capacity(n);
    let mut predicted: Vec<Option<(CaState, CaCov, CaCov)>> = Vec::with_capacity(n);
    let (mut x, mut p) = initial;
    filtered.push((x, p));
    predicted.push(None);
    let mut log_likelihood = 0.0;
    for w in steps.windows(2) {
        let dt = w[1].time_s - w[0].time_s;
        let f = transition(dt);
        x = f * x;
        let q = process_noise(dt, &w[0].along, w[1].q_along, w[1].q_across);
        p = f * p * f.transpose() + q;
        p = (p + p.transpose()) * 0.5;
        predicted.push(Some((x, p, f)));
        if let Some((z, r)) = w[1].position {
            let mut h = SMatrix::<f64, 2, 6>::zeros();
            h[(0, 0)] = 1.0;
            h[(1, 1)] = 1.0;
            let innov = z - Vector2::new(x[0], x[1]);
            let s = p.fixed_view::<2, 2>(0, 0) + r;
            log_likelihood += innovation_log_likelihood(&innov, &s).unwrap_or(0.0);
            update(&mut x, &mut p, &h, &innov, &r);
        }
        if let Some((psi, var)) = w[1].heading {
            let mut h = SMatrix::<f64, 1, 6>::zeros();
            h[(0, 2)] = -psi.sin();
            h[(0, 3)] = psi.cos();
            let innov = nalgebra::Vector1::new(-(h * x)[0]);
            update(&mut x, &mut p, &h, &innov, &nalgebra::Matrix1::new(var));
        }
        filtered.push((x, p));
    }
    let mut out = filtered.clone();
    for k in (0..n.saturating_sub(1)).rev() {
        let Some((xp, pp, f)) = predicted[k + 1] else {
            continue;
        };
        let Some(pp_inv) = pp.try_inverse() else {
            continue;
        };
        let (xf, pf) = filtered[k];
        let c = pf * f.transpose() * pp_inv;
        let xs = xf + c * (out[k + 1].0 - xp);
        let ps = pf + c * (out[k + 1].1 - pp) * c.transpose();
        out[k] = (xs, (ps + ps.transpose()) * 0.5);
    }
    CaSmoothed {
        states: out,
        log_likelihood,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};

    /// A road user accelerating at 1.5 m/s^2 along x from 5 m/s, 15 Hz for 4 s.
    fn truth(t: f64) -> (Vector2<f64>, Vector2<f64>) {
        let (v0, a) = (5.0, 1.5);
        (
            Vector2::new(v0 * t + a * t * t / 2.0, 2.0),
            Vector2::new(v0 + a * t, 0.0),
        )
    }

    fn steps(noise_m: f64, seed: u64) -> Vec<CaStep> {
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
        let n = Normal::new(0.0, noise_m.max(1e-12)).unwrap();
        (0..60)
            .map(|k| {
                let t = k as f64 / 15.0;
                let (p, _) = truth(t);
                let z = if noise_m > 0.0 {
                    p + Vector2::new(n.sample(&mut rng), n.sample(&mut rng))
                } else {
                    p
                };
                CaStep {
                    time_s: t,
                    position: Some((z, Matrix2::identity() * noise_m.max(1e-3).powi(2))),
                    heading: Some((0.0, 0.05f64.powi(2))),
                    along: Vector2::new(1.0, 0.0),
                    q_along: 0.1,
                    q_across: 0.01,
                }
            })
            .collect()
    }

    /// The prior at the first step: its measurement (of `noise_m` per axis), any velocity.
    fn initial(z: Vector2<f64>, noise_m: f64) -> (CaState, CaCov) {
        let mut x = CaState::zeros();
        x[0] = z.x;
        x[1] = z.y;
        let r = noise_m.max(1e-3).powi(2);
        let p = CaCov::from_diagonal(&SVector::<f64, 6>::from_row_slice(&[
            r, r, 100.0, 100.0, 4.0, 4.0,
        ]));
        (x, p)
    }

    #[test]
    fn exact_measurements_of_constant_acceleration_are_smoothed_exactly() {
        let s = steps(0.0, 1);
        let out = smooth(initial(truth(0.0).0, 0.0), &s);
        for (k, (x, _)) in out.states.iter().enumerate().skip(5) {
            let (p, v) = truth(s[k].time_s);
            assert!((Vector2::new(x[0], x[1]) - p).norm() < 1e-3, "step {k}");
            assert!(
                (Vector2::new(x[2], x[3]) - v).norm() < 0.02,
                "step {k}: {x:?}"
            );
            assert!((x[4] - 1.5).abs() < 0.05, "step {k}: accel {}", x[4]);
        }
    }

    #[test]
    fn noisy_measurements_give_the_speed_within_its_covariance() {
        // 0.3 m of position noise per axis: the smoothed velocity's error, at the ends (one-sided
        // data) and in the middle, is what the smoother's covariance says (normalised errors'
        // RMS near 1, none beyond 3.5 sigma), and the middle is better than the ends; seeds
        // fixed.
        let (mut z2, mut n, mut worst) = (0.0, 0, 0.0f64);
        let (mut ends, mut middle) = (0.0, 0.0);
        for seed in 1..=20 {
            let s = steps(0.3, seed);
            let out = smooth(initial(s[0].position.unwrap().0, 0.3), &s);
            for k in [3, 30, 56] {
                let (_, v) = truth(s[k].time_s);
                let (x, p) = &out.states[k];
                let err = x[2] - v.x;
                let z = err / p[(2, 2)].sqrt();
                worst = worst.max(z.abs());
                z2 += z * z;
                n += 1;
                if k == 30 {
                    middle += err * err;
                } else {
                    ends += err * err / 2.0;
                }
            }
            assert!(out.log_likelihood.is_finite());
        }
        let rms = (z2 / n as f64).sqrt();
        assert!((0.5..1.5).contains(&rms), "normalised RMS {rms}");
        assert!(worst < 3.5, "worst {worst} sigma");
        assert!(middle < ends, "middle {middle} vs ends {ends}");
        assert!(
            (middle / 20.0).sqrt() < 0.3,
            "middle RMS {} m/s",
            (middle / 20.0).sqrt()
        );
    }

    #[test]
    fn the_likelihood_prefers_the_jerk_that_fits() {
        // Constant acceleration needs little jerk: a far larger density fits the noise and
        // loses likelihood, as does one too small for a road user that changes acceleration.
        let s = steps(0.3, 7);
        let at = |q: f64| {
            let mut s = s.clone();
            for c in &mut s {
                c.q_along = q;
            }
            smooth(initial(s[0].position.unwrap().0, 0.3), &s).log_likelihood
        };
        assert!(at(0.1) > at(100.0), "{} vs {}", at(0.1), at(100.0));
    }

    #[test]
    fn a_heading_keeps_the_velocity_along_it() {
        let s = steps(0.3, 3);
        let out = smooth(initial(s[0].position.unwrap().0, 0.3), &s);
        let mut without = s.clone();
        for c in &mut without {
            c.heading = None;
            c.q_across = 0.1;
        }
        let free = smooth(initial(s[0].position.unwrap().0, 0.3), &without);
        let lateral = |o: &CaSmoothed| {
            (o.states.iter().map(|(x, _)| x[3] * x[3]).sum::<f64>() / o.states.len() as f64).sqrt()
        };
        assert!(lateral(&out) < 0.05, "{}", lateral(&out));
        assert!(
            lateral(&out) < lateral(&free) / 2.0,
            "{} vs {}",
            lateral(&out),
            lateral(&free)
        );
    }
}
