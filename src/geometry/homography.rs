//! Plane-to-plane homographies `x' ~ H x` from point correspondences: the normalised direct
//! linear transform (Hartley 1997), then Levenberg-Marquardt on the reprojection error in the
//! destination.
//!
//! Why normalise: with 1080p pixels and UTM metres the DLT's design matrix mixes entries of ~1 with
//! products of ~1e6 (pixels squared) or ~1e13 (northings times pixels), and its smallest singular
//! vector drowns in rounding. Translating each point set to its centroid and scaling it to mean
//! distance sqrt(2) makes every entry O(1); the result is denormalised after the SVD
//! (`H = T'^-1 H_n T`).

use nalgebra::{DMatrix, Matrix3, SMatrix, SVector, Vector2, Vector3};
use thiserror::Error;

/// Errors of homography estimation.
#[derive(Debug, Error, PartialEq)]
#[non_exhaustive]
pub enum HomographyError {
    /// Fewer points than the fit needs.
    #[error("too few correspondences: got {got}, a homography needs at least {required}")]
    TooFewPoints {
        /// Points given.
        got: usize,
        /// Points needed.
        required: usize,
    },
    /// The two point lists differ in length.
    #[error("{src} source points but {dst} destination points")]
    LengthMismatch {
        /// Source points.
        src: usize,
        /// Destination points.
        dst: usize,
    },
    /// The points are (nearly) collinear.
    #[error("the points are collinear or nearly so (conditioning {ratio:.2e}); a homography is undetermined")]
    Degenerate {
        /// Their spread ratio.
        ratio: f64,
    },
    /// No sample gathered enough inliers.
    #[error("no consensus: at best {best} of {n} correspondences agree within {threshold} px")]
    NoConsensus {
        /// The most inliers of any sample.
        best: usize,
        /// Points.
        n: usize,
        /// The inlier threshold, pixels.
        threshold: f64,
    },
}

fn normalizer(p: &[Vector2<f64>]) -> Matrix3<f64> {
    let n = p.len() as f64;
    let c = p.iter().sum::<Vector2<f64>>() / n;
    let mean_d = p.iter().map(|q| (q - c).norm()).sum::<f64>() / n;
    let s = if mean_d > 0.0 {
        std::f64::consts::SQRT_2 / mean_d
    } else {
        1.0
    };
    Matrix3::new(s, 0.0, -s * c.x, 0.0, s, -s * c.y, 0.0, 0.0, 1.0)
}

fn apply(h: &Matrix3<f64>, p: &Vector2<f64>) -> Vector2<f64> {
    let q = h * Vector3::new(p.x, p.y, 1.0);
    Vector2::new(q.x / q.z, q.y / q.z)
}

/// Normalised DLT: `dst ~ H src`, scaled so that `H[(2, 2)] = 1` when possible.
pub fn dlt(src: &[Vector2<f64>], dst: &[Vector2<f64>]) -> Result<Matrix3<f64>, HomographyError> {
    if src.len() != dst.len() {
        return Err(HomographyError::LengthMismatch {
            src: src.len(),
            dst: dst.len(),
        });
    }
    if src.len() < 4 {
        return Err(HomographyError::TooFewPoints {
            got: src.len(),
            required: 4,
        });
    }
    let (ts, td) = (normalizer(src), normalizer(dst));
    let mut a = DMatrix::<f64>::zeros(2 * src.len().max(5), 9);
    for (i, (s, d)) in src.iter().zip(dst).enumerate() {
        let s = ts * Vector3::new(s.x, s.y, 1.0);
        let d = td * Vector3::new(d.x, d.y, 1.0);
        let (x, y, u, v) = (s.x, s.y, d.x / d.z, d.y / d.z);
        let r0 = [-x, -y, -1.0, 0.0, 0.0, 0.0, u * x, u * y, u];
        let r1 = [0.0, 0.0, 0.0, -x, -y, -1.0, v * x, v * y, v];
        for k in 0..9 {
            a[(2 * i, k)] = r0[k];
            a[(2 * i + 1, k)] = r1[k];
        }
    }
    let svd = a.svd(false, true);
    let v_t = svd.v_t.expect("v_t requested");
    let sv = &svd.singular_values;
    // With exact data the 9th singular value is 0; a second (near) zero means collinear points.
    let mut sorted: Vec<f64> = sv.iter().copied().collect();
    sorted.sort_by(|a, b| b.total_cmp(a));
    let ratio = sorted[7] / sorted[0];
    if ratio < 1e-9 {
        return Err(HomographyError::Degenerate { ratio });
    }
    let k = (0..sv.len())
        .min_by(|&i, &j| sv[i].total_cmp(&sv[j]))
        .expect("nine values");
    let h = v_t.row(k);
    let hn = Matrix3::new(h[0], h[1], h[2], h[3], h[4], h[5], h[6], h[7], h[8]);
    let hm = td.try_inverse().expect("invertible normaliser") * hn * ts;
    Ok(if hm[(2, 2)].abs() > 1e-12 {
        hm / hm[(2, 2)]
    } else {
        hm / hm.norm()
    })
}

/// Levenberg-Marquardt on the sum of squared destination residuals, from `h0` (eight parameters,
/// `H[(2, 2)]` fixed to 1; the DLT starting point makes that safe for ground homographies).
pub fn refine(h0: &Matrix3<f64>, src: &[Vector2<f64>], dst: &[Vector2<f64>]) -> Matrix3<f64> {
    let to_m =
        |p: &SVector<f64, 8>| Matrix3::new(p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7], 1.0);
    // The eight free entries of H, row by row, with H[(2, 2)] scaled to 1.
    let mut p = SVector::<f64, 8>::zeros();
    for r in 0..3 {
        for c in 0..3 {
            if r * 3 + c < 8 {
                p[r * 3 + c] = h0[(r, c)] / h0[(2, 2)];
            }
        }
    }
    let cost = |p: &SVector<f64, 8>| -> f64 {
        src.iter()
            .zip(dst)
            .map(|(s, d)| (apply(&to_m(p), s) - d).norm_squared())
            .sum()
    };
    let mut lambda = 1e-3;
    let mut c = cost(&p);
    for _ in 0..100 {
        let h = to_m(&p);
        let mut jtj = SMatrix::<f64, 8, 8>::zeros();
        let mut jtr = SVector::<f64, 8>::zeros();
        for (s, d) in src.iter().zip(dst) {
            let q = h * Vector3::new(s.x, s.y, 1.0);
            let (u, v, w) = (q.x / q.z, q.y / q.z, q.z);
            let r = Vector2::new(u - d.x, v - d.y);
            let mut jac = SMatrix::<f64, 2, 8>::zeros();
            let xs = [s.x, s.y, 1.0];
            for k in 0..3 {
                jac[(0, k)] = xs[k] / w;
                jac[(1, 3 + k)] = xs[k] / w;
            }
            for k in 0..2 {
                jac[(0, 6 + k)] = -u * xs[k] / w;
                jac[(1, 6 + k)] = -v * xs[k] / w;
            }
            jtj += jac.transpose() * jac;
            jtr += jac.transpose() * r;
        }
        let mut damped = jtj;
        for k in 0..8 {
            damped[(k, k)] *= 1.0 + lambda;
        }
        let Some(step) = damped.lu().solve(&(-jtr)) else {
            break;
        };
        let trial = p + step;
        let ct = cost(&trial);
        if ct < c {
            let done = (c - ct) < 1e-15 * c.max(1e-300);
            p = trial;
            c = ct;
            lambda = (lambda / 10.0).max(1e-12);
            if done || step.norm() < 1e-14 * p.norm() {
                break;
            }
        } else {
            lambda *= 10.0;
            if lambda > 1e12 {
                break;
            }
        }
    }
    to_m(&p)
}

/// Maps a point through a homography; `None` when it maps to infinity.
pub fn map_point(h: &Matrix3<f64>, p: &Vector2<f64>) -> Option<Vector2<f64>> {
    let q = h * Vector3::new(p.x, p.y, 1.0);
    (q.z.abs() > 1e-12 * q.norm()).then(|| Vector2::new(q.x / q.z, q.y / q.z))
}

/// Spread of a planar point set: the ratio of the smaller to the larger standard deviation
/// along the principal axes (0 for collinear points, 1 for an isotropic spread).
pub fn spread_ratio(p: &[Vector2<f64>]) -> f64 {
    let n = p.len().max(1) as f64;
    let c = p.iter().sum::<Vector2<f64>>() / n;
    let mut m = nalgebra::Matrix2::<f64>::zeros();
    for q in p {
        let d = q - c;
        m += d * d.transpose();
    }
    let e = m.symmetric_eigenvalues();
    let (lo, hi) = (e.min(), e.max());
    if hi <= 0.0 {
        0.0
    } else {
        (lo.max(0.0) / hi).sqrt()
    }
}

/// Settings of [`fit_robust`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RobustOptions {
    /// A correspondence is an inlier when its destination residual is below this (pixels).
    pub threshold: f64,
    /// Random minimal samples (every 4-subset is tried when there are fewer).
    pub iterations: usize,
    /// Seed of the random samples.
    pub seed: u64,
}

impl Default for RobustOptions {
    fn default() -> Self {
        RobustOptions {
            threshold: 3.0,
            iterations: 1000,
            seed: 0,
        }
    }
}

/// A robust homography: DLT + LM on the consensus set, with the inlier flags.
#[derive(Clone, Debug, PartialEq)]
pub struct RobustHomography {
    /// The homography, destination from source.
    pub h: Matrix3<f64>,
    /// Per point, whether it is an inlier.
    pub inliers: Vec<bool>,
}

fn residual(h: &Matrix3<f64>, s: &Vector2<f64>, d: &Vector2<f64>) -> f64 {
    map_point(h, s).map_or(f64::INFINITY, |q| (q - d).norm())
}

/// DLT + LM on all points when there are exactly four; otherwise [`super::ransac`] over minimal
/// samples (those with three nearly collinear points skipped) with DLT + LM refits.
pub fn fit_robust(
    src: &[Vector2<f64>],
    dst: &[Vector2<f64>],
    opts: &RobustOptions,
) -> Result<RobustHomography, HomographyError> {
    let h_all = refine(&dlt(src, dst)?, src, dst);
    let n = src.len();
    if n == 4 {
        return Ok(RobustHomography {
            h: h_all,
            inliers: vec![true; 4],
        });
    }
    let collinear = |idx: &[usize]| {
        for a in 0..4 {
            for b in a + 1..4 {
                for c in b + 1..4 {
                    let (p, q, r) = (src[idx[a]], src[idx[b]], src[idx[c]]);
                    let area = ((q - p).perp(&(r - p))).abs();
                    let scale = (q - p).norm().max((r - p).norm()).powi(2);
                    if area <= 1e-3 * scale {
                        return true;
                    }
                }
            }
        }
        false
    };
    let pick = |idx: &[usize]| -> (Vec<Vector2<f64>>, Vec<Vector2<f64>>) {
        idx.iter().map(|&i| (src[i], dst[i])).unzip()
    };
    let (h, inliers) = super::ransac::consensus(
        &super::ransac::Problem {
            n,
            k: 4,
            threshold: opts.threshold,
            iterations: opts.iterations,
            seed: opts.seed,
        },
        h_all,
        |idx| {
            if collinear(idx) {
                return None;
            }
            let (s, d) = pick(idx);
            dlt(&s, &d).ok()
        },
        |idx| {
            let (s, d) = pick(idx);
            Ok(refine(&dlt(&s, &d)?, &s, &d))
        },
        |h| {
            src.iter()
                .zip(dst)
                .map(|(s, d)| residual(h, s, d))
                .collect()
        },
    )
    .map_err(|e| match e {
        super::ransac::ConsensusError::TooFew { best } => HomographyError::NoConsensus {
            best,
            n,
            threshold: opts.threshold,
        },
        super::ransac::ConsensusError::Fit(e) => e,
    })?;
    Ok(RobustHomography { h, inliers })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    #[test]
    fn recovers_ground_homographies_of_random_cameras() -> Result<(), HomographyError> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        for _ in 0..100 {
            // A camera 4-12 m up looking at the road: image_from_ground = K [r1 r2 t].
            let cam = crate::geometry::Camera::look_at(
                crate::geometry::Intrinsics {
                    width_px: 1920,
                    height_px: 1080,
                    fx_px: rng.gen_range(900.0..2500.0),
                    fy_px: 0.0,
                    cx_px: 959.5,
                    cy_px: 539.5,
                    distortion: Default::default(),
                },
                nalgebra::Point3::new(
                    rng.gen_range(-5.0..5.0),
                    rng.gen_range(-5.0..5.0),
                    rng.gen_range(4.0..12.0),
                ),
                nalgebra::Point3::new(rng.gen_range(10.0..30.0), rng.gen_range(-10.0..10.0), 0.0),
                rng.gen_range(-0.05..0.05),
            );
            let mut cam = cam;
            cam.intrinsics.fy_px = cam.intrinsics.fx_px;
            let ground: Vec<Vector2<f64>> = (0..8)
                .map(|_| Vector2::new(rng.gen_range(8.0..35.0), rng.gen_range(-12.0..12.0)))
                .collect();
            let image: Vec<Vector2<f64>> = ground
                .iter()
                .map(|g| {
                    cam.project(&nalgebra::Point3::new(g.x, g.y, 0.0))
                        .expect("in front")
                })
                .collect();
            let h = dlt(&ground, &image)?;
            for (g, i) in ground.iter().zip(&image) {
                assert!((apply(&h, g) - i).norm() < 1e-6);
            }
            // Ground -> image -> ground round trip through the inverse.
            let hi = h.try_inverse().expect("invertible");
            for (g, i) in ground.iter().zip(&image) {
                assert!((apply(&hi, i) - g).norm() < 1e-6);
            }
            // LM from a perturbed start converges back.
            let mut h0 = h;
            h0[(0, 2)] += 5.0;
            h0[(1, 1)] *= 1.01;
            let r = refine(&h0, &ground, &image);
            for (g, i) in ground.iter().zip(&image) {
                assert!(
                    (apply(&r, g) - i).norm() < 1e-6,
                    "{}",
                    (apply(&r, g) - i).norm()
                );
            }
        }
        Ok(())
    }

    #[test]
    fn degenerate_inputs_are_errors() {
        let line: Vec<Vector2<f64>> = (0..6)
            .map(|i| Vector2::new(i as f64, 2.0 * i as f64))
            .collect();
        assert!(matches!(
            dlt(&line, &line),
            Err(HomographyError::Degenerate { .. })
        ));
        assert_eq!(
            dlt(&line[..3], &line[..3]),
            Err(HomographyError::TooFewPoints {
                got: 3,
                required: 4
            })
        );
    }
}
