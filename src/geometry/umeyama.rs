//! Similarity estimation from point correspondences: Umeyama's closed form, a robust wrapper
//! (RANSAC on minimal 3-point samples with a threshold in metres, then a refit on the inliers), and
//! leave-one-out checks.
//!
//! Model: `dst_i ~ s R src_i + t`. With centred points `x_i = src_i - mu_src`,
//! `y_i = dst_i - mu_dst`, the cross-covariance `Sigma = 1/n sum y_i x_i^T = U D V^T` gives
//!
//! ```text
//!   R = U S V^T,  S = diag(1, 1, det(U) det(V)),  s = tr(D S) / (1/n sum |x_i|^2),  t = mu_dst - s R mu_src
//! ```
//!
//! (Umeyama 1991, "Least-squares estimation of transformation parameters between two point
//! patterns", IEEE TPAMI 13(4)). `S` guards against a reflection when the points are nearly
//! planar or noisy. Points are centred before anything is multiplied: UTM northings are ~4.4e6 m,
//! and their squares would lose the centimetres we are after.

use super::ransac;
use super::Similarity3;
use nalgebra::{Matrix3, Point3, Rotation3, UnitQuaternion, Vector3};
use thiserror::Error;

/// Errors of similarity estimation.
#[derive(Debug, Error, PartialEq)]
#[non_exhaustive]
pub enum FitError {
    /// Fewer points than the fit needs.
    #[error("too few correspondences: got {got}, a similarity needs at least {required}")]
    TooFewPoints {
        /// Points given.
        got: usize,
        /// Points needed.
        required: usize,
    },
    /// The points are (nearly) collinear.
    #[error("the {n} source points are collinear or coincident (spread ratio {ratio:.2e}); rotation about their line is undetermined")]
    Degenerate {
        /// Points.
        n: usize,
        /// Their spread ratio.
        ratio: f64,
    },
    /// The two point lists differ in length.
    #[error("{src} source points but {dst} destination points")]
    LengthMismatch {
        /// Source points.
        src: usize,
        /// Destination points.
        dst: usize,
    },
    #[error(
        "no 3-point sample explains more than {best} of {n} correspondences within {threshold_m} m"
    )]
    /// No sample gathered enough inliers.
    NoConsensus {
        /// The most inliers of any sample.
        best: usize,
        /// Points.
        n: usize,
        /// The inlier threshold, m.
        threshold_m: f64,
    },
}

/// Ratio of the second to the first principal spread under which points count as collinear.
const COLLINEAR_RATIO: f64 = 1e-8;

/// Least-squares similarity `dst ~ s R src + t` (Umeyama). Needs >= 3 non-collinear points.
pub fn umeyama(src: &[Point3<f64>], dst: &[Point3<f64>]) -> Result<Similarity3, FitError> {
    if src.len() != dst.len() {
        return Err(FitError::LengthMismatch {
            src: src.len(),
            dst: dst.len(),
        });
    }
    let n = src.len();
    if n < 3 {
        return Err(FitError::TooFewPoints {
            got: n,
            required: 3,
        });
    }
    let nf = n as f64;
    let mu_s = src.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / nf;
    let mu_d = dst.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / nf;
    let mut sigma = Matrix3::zeros();
    let mut cov_s = Matrix3::zeros();
    let mut var_s = 0.0;
    for (s, d) in src.iter().zip(dst) {
        let x = s.coords - mu_s;
        let y = d.coords - mu_d;
        sigma += y * x.transpose();
        cov_s += x * x.transpose();
        var_s += x.norm_squared();
    }
    sigma /= nf;
    cov_s /= nf;
    var_s /= nf;
    let mut ev: Vec<f64> = cov_s.symmetric_eigenvalues().iter().copied().collect();
    ev.sort_by(|a, b| b.total_cmp(a));
    let ratio = if ev[0] > 0.0 { ev[1] / ev[0] } else { 0.0 };
    if ev[0] <= 0.0 || ratio < COLLINEAR_RATIO {
        return Err(FitError::Degenerate { n, ratio });
    }
    let svd = sigma.svd(true, true);
    let (u, v_t) = (svd.u.expect("u requested"), svd.v_t.expect("v_t requested"));
    let mut s_diag = Vector3::new(1.0, 1.0, 1.0);
    if u.determinant() * v_t.determinant() < 0.0 {
        s_diag.z = -1.0;
    }
    let r = u * Matrix3::from_diagonal(&s_diag) * v_t;
    let scale = svd.singular_values.dot(&s_diag) / var_s;
    let rotation = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
    let translation = mu_d - scale * (rotation * mu_s);
    Similarity3::new(scale, rotation, translation).map_err(|_| FitError::Degenerate { n, ratio })
}

/// Settings of [`fit_robust`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RobustOptions {
    /// A correspondence is an inlier when its residual in the destination frame is below this.
    pub threshold_m: f64,
    /// Number of random minimal samples (all triples are tried when there are fewer).
    pub iterations: usize,
    /// Seed of the random samples.
    pub seed: u64,
}

impl Default for RobustOptions {
    fn default() -> Self {
        RobustOptions {
            threshold_m: 0.25,
            iterations: 500,
            seed: 0,
        }
    }
}

/// A robust fit: the transform refitted on the inliers, and each correspondence's residual.
#[derive(Clone, Debug, PartialEq)]
pub struct RobustFit {
    /// The fitted similarity, destination from source.
    pub transform: Similarity3,
    /// Per point, whether it is an inlier.
    pub inliers: Vec<bool>,
    /// |dst_i - T(src_i)| in the destination frame's units, for every correspondence.
    pub residuals_m: Vec<f64>,
}

impl RobustFit {
    /// Root mean square residual over the inliers.
    pub fn rms_m(&self) -> f64 {
        let (s, n) = self
            .residuals_m
            .iter()
            .zip(&self.inliers)
            .filter(|(_, i)| **i)
            .fold((0.0, 0usize), |(s, n), (r, _)| (s + r * r, n + 1));
        (s / n.max(1) as f64).sqrt()
    }
}

fn residuals(t: &Similarity3, src: &[Point3<f64>], dst: &[Point3<f64>]) -> Vec<f64> {
    src.iter()
        .zip(dst)
        .map(|(s, d)| (t.transform_point(s) - d).norm())
        .collect()
}

/// RANSAC over minimal triples ([`super::ransac`]), then Umeyama on the largest consensus set (ties
/// to the smaller truncated residual sum), iterated until the inlier set is stable.
pub fn fit_robust(
    src: &[Point3<f64>],
    dst: &[Point3<f64>],
    opts: &RobustOptions,
) -> Result<RobustFit, FitError> {
    let all = umeyama(src, dst)?; // validates sizes and degeneracy of the whole set
    let n = src.len();
    let pick = |idx: &[usize]| -> (Vec<Point3<f64>>, Vec<Point3<f64>>) {
        idx.iter().map(|&i| (src[i], dst[i])).unzip()
    };
    let (transform, inliers) = ransac::consensus(
        &ransac::Problem {
            n,
            k: 3,
            threshold: opts.threshold_m,
            iterations: opts.iterations,
            seed: opts.seed,
        },
        all,
        |idx| {
            let (s, d) = pick(idx);
            umeyama(&s, &d).ok()
        },
        |idx| {
            let (s, d) = pick(idx);
            umeyama(&s, &d)
        },
        |t| residuals(t, src, dst),
    )
    .map_err(|e| match e {
        ransac::ConsensusError::TooFew { best } => FitError::NoConsensus {
            best,
            n,
            threshold_m: opts.threshold_m,
        },
        ransac::ConsensusError::Fit(e) => e,
    })?;
    Ok(RobustFit {
        residuals_m: residuals(&transform, src, dst),
        transform,
        inliers,
    })
}

/// Leave-one-out check: for each inlier i, the error of predicting `dst_i` from a fit on the other
/// inliers; `None` for outliers and when the others cannot determine a fit.
pub fn leave_one_out(
    src: &[Point3<f64>],
    dst: &[Point3<f64>],
    inliers: &[bool],
) -> Vec<Option<f64>> {
    (0..src.len())
        .map(|i| {
            if !inliers[i] {
                return None;
            }
            let (s, d): (Vec<_>, Vec<_>) = (0..src.len())
                .filter(|&j| j != i && inliers[j])
                .map(|j| (src[j], dst[j]))
                .unzip();
            umeyama(&s, &d)
                .ok()
                .map(|t| (t.transform_point(&src[i]) - dst[i]).norm())
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_distr::{Distribution, Normal};

    fn random_similarity(rng: &mut impl Rng) -> Similarity3 {
        let q = nalgebra::Quaternion::new(
            rng.gen_range(-1.0..1.0),
            rng.gen_range(-1.0..1.0),
            rng.gen_range(-1.0..1.0),
            rng.gen_range(-1.0..1.0),
        );
        Similarity3::new(
            10f64.powf(rng.gen_range(-1.5..1.5)),
            UnitQuaternion::from_quaternion(q),
            Vector3::new(
                587_000.0 + rng.gen_range(-1e3..1e3),
                4_389_000.0 + rng.gen_range(-1e3..1e3),
                rng.gen_range(0.0..500.0),
            ),
        )
        .expect("positive scale")
    }

    #[test]
    fn recovers_random_similarities_exactly() -> Result<(), FitError> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(42);
        for _ in 0..200 {
            let t = random_similarity(&mut rng);
            let n = rng.gen_range(3..30);
            let src: Vec<_> = (0..n)
                .map(|_| {
                    Point3::new(
                        rng.gen_range(-50.0..50.0),
                        rng.gen_range(-50.0..50.0),
                        rng.gen_range(-2.0..2.0),
                    )
                })
                .collect();
            let dst: Vec<_> = src.iter().map(|p| t.transform_point(p)).collect();
            let f = umeyama(&src, &dst)?;
            assert!(
                (f.scale / t.scale - 1.0).abs() < 1e-10,
                "{} vs {}",
                f.scale,
                t.scale
            );
            assert!(f.rotation.angle_to(&t.rotation) < 1e-9);
            for (s, d) in src.iter().zip(&dst) {
                assert!((f.transform_point(s) - d).norm() < 1e-6);
            }
        }
        Ok(())
    }

    #[test]
    fn flags_a_moved_point_and_keeps_the_fit() -> Result<(), FitError> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let noise = Normal::new(0.0, 0.01).unwrap();
        for trial in 0..20 {
            let t = random_similarity(&mut rng);
            let inv = t.inverse();
            let world: Vec<Point3<f64>> = (0..11)
                .map(|_| {
                    Point3::new(
                        587_000.0 + rng.gen_range(-30.0..30.0),
                        4_389_000.0 + rng.gen_range(-30.0..30.0),
                        290.0 + rng.gen_range(-0.3..0.3),
                    )
                })
                .collect();
            let mut cloud: Vec<Point3<f64>> = world
                .iter()
                .map(|w| {
                    inv.transform_point(
                        &(w + Vector3::new(
                            noise.sample(&mut rng),
                            noise.sample(&mut rng),
                            noise.sample(&mut rng),
                        )),
                    )
                })
                .collect();
            let clean = fit_robust(&cloud, &world, &RobustOptions::default())?;
            let bad = trial % 11;
            cloud[bad] = inv.transform_point(&(world[bad] + Vector3::new(2.0, 0.0, 0.0)));
            let fit = fit_robust(
                &cloud,
                &world,
                &RobustOptions {
                    seed: trial as u64,
                    ..Default::default()
                },
            )?;
            assert!(!fit.inliers[bad], "the moved pick is an outlier");
            assert_eq!(fit.inliers.iter().filter(|b| **b).count(), 10);
            assert!(fit.residuals_m[bad] > 1.5);
            // The fit is the one without the moved point (it is left out exactly).
            let (s, d): (Vec<_>, Vec<_>) = (0..11)
                .filter(|&i| i != bad)
                .map(|i| (cloud[i], world[i]))
                .unzip();
            let ref_fit = umeyama(&s, &d)?;
            assert!(fit.transform.rotation.angle_to(&ref_fit.rotation) < 1e-12);
            assert!(fit.rms_m() < 0.03 && clean.rms_m() < 0.03);
            let loo = leave_one_out(&cloud, &world, &fit.inliers);
            assert!(loo[bad].is_none() && loo.iter().flatten().all(|e| *e < 0.1));
        }
        Ok(())
    }

    #[test]
    fn degenerate_inputs_are_errors() {
        let p = |x: f64| Point3::new(x, 2.0 * x, 3.0 * x);
        assert_eq!(
            umeyama(&[p(0.0), p(1.0)], &[p(0.0), p(1.0)]),
            Err(FitError::TooFewPoints {
                got: 2,
                required: 3
            })
        );
        assert!(matches!(
            umeyama(&[p(0.0), p(1.0), p(2.0)], &[p(0.0), p(1.0), p(2.0)]),
            Err(FitError::Degenerate { .. })
        ));
        assert!(matches!(
            umeyama(&[p(0.0); 3], &[p(0.0); 3]),
            Err(FitError::Degenerate { .. })
        ));
        assert!(matches!(
            umeyama(&[p(0.0); 3], &[p(0.0); 4]),
            Err(FitError::LengthMismatch { .. })
        ));
    }
}
