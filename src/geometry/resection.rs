//! Camera resection: intrinsics and pose from a ground homography or from 3D-2D correspondences.
//!
//! Model: `x ~ K [R | t] X` with `K = [[f, 0, cx], [0, f, cy], [0, 0, 1]]` (square pixels) for
//! the estimated case. For points on the ground plane `z = z0` the projection collapses to the
//! homography `H ~ K [r1 r2 (t + z0 r3)]` (Zhang 2000; Hartley & Zisserman 2004, section 8.8),
//! from which
//!
//! - the focal length follows from the two constraints that `K^-1 h1` and `K^-1 h2` are
//!   orthogonal and of equal length (two equations in `1/f^2`, solved in least squares);
//! - the pose follows from `[r1 r2 t'] = K^-1 H / |K^-1 h1|`, with the sign that puts the ground in
//!   front of the camera and the rotation snapped to SO(3) by SVD.
//!
//! Both are then refined by Levenberg-Marquardt on the reprojection error of all 3D points (so a
//! road that is not exactly planar is handled: this is PnP started from the homography). When the
//! points are far from coplanar, a DLT resection (`P` from six or more points, RQ-decomposed into
//! `K R`) gives a second start; the refinement keeps whichever converges lower.
//!
//! ```text
//!            camera centre C = -R^T t
//!                 *
//!                /|\         rays x ~ K [R | t] X
//!               / | \
//!   ground ----X--+--X---- z = z0     image_from_ground = K [r1 r2 t + z0 r3]
//! ```

use super::camera::{Camera, Distortion, Intrinsics};
use nalgebra::{
    DMatrix, Isometry3, Matrix3, Matrix3x4, Point3, Rotation3, Translation3, UnitQuaternion,
    Vector2, Vector3,
};
use thiserror::Error;

/// Errors of camera resection.
#[derive(Debug, Error, PartialEq)]
#[non_exhaustive]
pub enum ResectionError {
    /// The focal length cannot be determined.
    #[error("the focal length cannot be estimated from this homography ({reason})")]
    FocalUndetermined {
        /// Why.
        reason: &'static str,
    },
    /// Fewer points than the resection needs.
    #[error("too few points for resection: got {got}, needs {required}")]
    TooFewPoints {
        /// Points given.
        got: usize,
        /// Points needed.
        required: usize,
    },
    /// The points are (nearly) degenerate.
    #[error("the points are degenerate for a DLT resection (conditioning {ratio:.2e})")]
    Degenerate {
        /// Their spread ratio.
        ratio: f64,
    },
    /// The points are behind the camera.
    #[error("the ground is behind the camera for every point: the homography is inconsistent")]
    BehindCamera,
}

/// Focal length (square pixels) from a ground homography and a known principal point.
///
/// With `H' = T_c^-1 H` (principal point moved to the origin), `K^-1 h_i = (h'_1i / f, h'_2i / f,
/// h'_3i)`; orthogonality and equal norm of the first two columns give
/// `a A_k + B_k = 0` with `a = 1 / f^2`:
/// `A_1 = h11 h12 + h21 h22`, `B_1 = h31 h32`, `A_2 = h11^2 + h21^2 - h12^2 - h22^2`,
/// `B_2 = h31^2 - h32^2`. A camera looking straight down (`h31 = h32 = 0`) leaves `f` free.
pub fn focal_from_homography(
    image_from_ground: &Matrix3<f64>,
    principal_point_px: Vector2<f64>,
) -> Result<f64, ResectionError> {
    let t_inv = Matrix3::new(
        1.0,
        0.0,
        -principal_point_px.x,
        0.0,
        1.0,
        -principal_point_px.y,
        0.0,
        0.0,
        1.0,
    );
    let h = t_inv * image_from_ground;
    let h = h / h.norm();
    let a1 = h[(0, 0)] * h[(0, 1)] + h[(1, 0)] * h[(1, 1)];
    let b1 = h[(2, 0)] * h[(2, 1)];
    let a2 = h[(0, 0)].powi(2) + h[(1, 0)].powi(2) - h[(0, 1)].powi(2) - h[(1, 1)].powi(2);
    let b2 = h[(2, 0)].powi(2) - h[(2, 1)].powi(2);
    let den = a1 * a1 + a2 * a2;
    // |B| relative to |A| ~ 1/f^2 (~1e-6 for f ~ 1000 px); zero means a nadir view.
    let b_norm = (b1 * b1 + b2 * b2).sqrt();
    if den <= 0.0 || b_norm <= 1e-14 {
        return Err(ResectionError::FocalUndetermined {
            reason: "the image plane is parallel to the ground (a nadir view)",
        });
    }
    let a = -(a1 * b1 + a2 * b2) / den;
    if a.is_nan() || a <= 0.0 {
        return Err(ResectionError::FocalUndetermined {
            reason: "the homography implies an imaginary focal length (noisy or inconsistent GCPs)",
        });
    }
    Ok(1.0 / a.sqrt())
}

/// Pose from a ground homography and known intrinsics (no distortion: `H` maps ground x, y on the
/// plane `z = ground_z` to ideal pixels). `visible_xy` is a ground point known to be in front of
/// the camera (the GCPs' centroid); it fixes the sign of the homography's scale. Returns
/// `world_from_camera`.
pub fn pose_from_homography(
    image_from_ground: &Matrix3<f64>,
    k: &Matrix3<f64>,
    ground_z: f64,
    visible_xy: Vector2<f64>,
) -> Result<Isometry3<f64>, ResectionError> {
    let m = k.try_inverse().expect("K is invertible") * image_from_ground;
    let (m1, m2, m3) = (
        m.column(0).into_owned(),
        m.column(1).into_owned(),
        m.column(2).into_owned(),
    );
    let scale = 2.0 / (m1.norm() + m2.norm());
    // The visible point's depth is scale * (m [x y 1]).z; it must be positive.
    let depth = (m * Vector3::new(visible_xy.x, visible_xy.y, 1.0)).z;
    let sign = if depth >= 0.0 { 1.0 } else { -1.0 };
    let s = sign * scale;
    let r1 = m1 * s;
    let r2 = m2 * s;
    let r3 = r1.cross(&r2);
    let r = Matrix3::from_columns(&[r1, r2, r3]);
    let svd = r.svd(true, true);
    let (u, v_t) = (svd.u.expect("u"), svd.v_t.expect("v_t"));
    let mut rot = u * v_t;
    if rot.determinant() < 0.0 {
        return Err(ResectionError::BehindCamera);
    }
    rot = Rotation3::from_matrix_unchecked(rot).into_inner();
    // X_c = R (X - (0, 0, z0)) + t'  =>  translation = t' - z0 R e_z.
    let t_prime = m3 * s;
    let t = t_prime - ground_z * rot.column(2);
    let camera_from_world = Isometry3::from_parts(
        Translation3::from(t),
        UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(rot)),
    );
    Ok(camera_from_world.inverse())
}

/// The ideal projection `K [R | t]` of a pinhole camera (distortion ignored).
pub fn projection_matrix(camera: &Camera) -> Matrix3x4<f64> {
    camera.image_from_world(&Vector3::zeros())
}

/// Settings of [`refine_camera`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RefineOptions {
    /// Also refine the focal length (square pixels kept: `fx = fy`).
    pub refine_focal: bool,
    /// Most Levenberg-Marquardt iterations.
    pub max_iterations: usize,
}

impl Default for RefineOptions {
    fn default() -> Self {
        RefineOptions {
            refine_focal: false,
            max_iterations: 100,
        }
    }
}

fn ideal_project(k: &Intrinsics, cfw: &Isometry3<f64>, p: &Point3<f64>) -> Vector2<f64> {
    let c = cfw * p;
    Vector2::new(k.fx_px * c.x / c.z + k.cx_px, k.fy_px * c.y / c.z + k.cy_px)
}

/// Sum of squared ideal reprojection errors (pixels must already be undistorted).
pub fn reprojection_cost(camera: &Camera, world: &[Point3<f64>], px: &[Vector2<f64>]) -> f64 {
    let cfw = camera.camera_from_world();
    world
        .iter()
        .zip(px)
        .map(|(w, x)| (ideal_project(&camera.intrinsics, &cfw, w) - x).norm_squared())
        .sum()
}

/// Levenberg-Marquardt on the ideal reprojection error (`px` undistorted, distortion of the
/// camera untouched). Parameters: a rotation increment (axis-angle, applied on the left of
/// `camera_from_world`), the translation of `camera_from_world`, and optionally the focal length.
/// The Jacobian is by central differences: seven parameters and tens of points make that cheap,
/// and it cannot be wrong the way a hand-derived one can.
pub fn refine_camera(
    camera: &Camera,
    world: &[Point3<f64>],
    px: &[Vector2<f64>],
    opts: &RefineOptions,
) -> Camera {
    let n_par = if opts.refine_focal { 7 } else { 6 };
    let apply = |base: &Camera, d: &[f64]| -> Camera {
        let cfw = base.camera_from_world();
        let dr = UnitQuaternion::from_scaled_axis(Vector3::new(d[0], d[1], d[2]));
        let rot = dr * cfw.rotation;
        let t = dr * cfw.translation.vector + Vector3::new(d[3], d[4], d[5]);
        let mut intrinsics = base.intrinsics;
        if n_par == 7 {
            let f = intrinsics.fx_px * d[6].exp();
            intrinsics.fx_px = f;
            intrinsics.fy_px = f;
        }
        Camera {
            intrinsics,
            world_from_camera: Isometry3::from_parts(Translation3::from(t), rot).inverse(),
        }
    };
    let residuals = |c: &Camera| -> Vec<f64> {
        let cfw = c.camera_from_world();
        world
            .iter()
            .zip(px)
            .flat_map(|(w, x)| {
                let r = ideal_project(&c.intrinsics, &cfw, w) - x;
                [r.x, r.y]
            })
            .collect()
    };
    let mut cur = camera.clone();
    let mut r = residuals(&cur);
    let mut cost: f64 = r.iter().map(|v| v * v).sum();
    let mut lambda = 1e-3;
    for _ in 0..opts.max_iterations {
        let m = r.len();
        let mut jac = DMatrix::<f64>::zeros(m, n_par);
        // Steps: ~1e-7 rad, ~1e-6 of the camera distance, 1e-7 relative focal.
        let dist = cur.camera_from_world().translation.vector.norm().max(1.0);
        for j in 0..n_par {
            let h = if (3..6).contains(&j) {
                1e-6 * dist
            } else {
                1e-7
            };
            let mut d = vec![0.0; n_par];
            d[j] = h;
            let rp = residuals(&apply(&cur, &d));
            d[j] = -h;
            let rm = residuals(&apply(&cur, &d));
            for i in 0..m {
                jac[(i, j)] = (rp[i] - rm[i]) / (2.0 * h);
            }
        }
        let rv = nalgebra::DVector::from_vec(r.clone());
        let jtj = jac.transpose() * &jac;
        let jtr = jac.transpose() * rv;
        let mut damped = jtj.clone();
        for k in 0..n_par {
            damped[(k, k)] += lambda * jtj[(k, k)].max(1e-12);
        }
        let Some(step) = damped.lu().solve(&(-jtr)) else {
            break;
        };
        let trial = apply(&cur, step.as_slice());
        let rt = residuals(&trial);
        let ct: f64 = rt.iter().map(|v| v * v).sum();
        if ct.is_finite() && ct < cost {
            let done = (cost - ct) <= 1e-14 * cost.max(1e-300);
            cur = trial;
            r = rt;
            cost = ct;
            lambda = (lambda / 10.0).max(1e-12);
            if done {
                break;
            }
        } else {
            lambda *= 10.0;
            if lambda > 1e10 {
                break;
            }
        }
    }
    cur
}

/// DLT resection: the 3x4 projection `P` with `x ~ P X` from six or more points in general
/// position (not coplanar), with Hartley normalisation of both sides.
pub fn dlt_resection(
    world: &[Point3<f64>],
    px: &[Vector2<f64>],
) -> Result<Matrix3x4<f64>, ResectionError> {
    let n = world.len();
    if n < 6 || px.len() != n {
        return Err(ResectionError::TooFewPoints {
            got: n.min(px.len()),
            required: 6,
        });
    }
    let cw = world.iter().map(|p| p.coords).sum::<Vector3<f64>>() / n as f64;
    let sw = (3f64).sqrt()
        / (world.iter().map(|p| (p.coords - cw).norm()).sum::<f64>() / n as f64).max(1e-300);
    let ci = px.iter().sum::<Vector2<f64>>() / n as f64;
    let si =
        (2f64).sqrt() / (px.iter().map(|p| (p - ci).norm()).sum::<f64>() / n as f64).max(1e-300);
    let mut a = DMatrix::<f64>::zeros(2 * n.max(6), 12);
    for i in 0..n {
        let x = (world[i].coords - cw) * sw;
        let u = (px[i] - ci) * si;
        let xh = [x.x, x.y, x.z, 1.0];
        for k in 0..4 {
            a[(2 * i, 4 + k)] = -xh[k];
            a[(2 * i, 8 + k)] = u.y * xh[k];
            a[(2 * i + 1, k)] = xh[k];
            a[(2 * i + 1, 8 + k)] = -u.x * xh[k];
        }
    }
    let svd = a.svd(false, true);
    let v_t = svd.v_t.expect("v_t");
    let sv = &svd.singular_values;
    let mut sorted: Vec<f64> = sv.iter().copied().collect();
    sorted.sort_by(|a, b| b.total_cmp(a));
    let ratio = sorted[10] / sorted[0];
    if ratio < 1e-7 {
        return Err(ResectionError::Degenerate { ratio });
    }
    let kmin = (0..sv.len())
        .min_by(|&i, &j| sv[i].total_cmp(&sv[j]))
        .expect("12 values");
    let p = v_t.row(kmin);
    let pn = Matrix3x4::from_fn(|r, c| p[r * 4 + c]);
    let t_img_inv = Matrix3::new(1.0 / si, 0.0, ci.x, 0.0, 1.0 / si, ci.y, 0.0, 0.0, 1.0);
    let mut t_w = nalgebra::Matrix4::<f64>::identity() * sw;
    t_w[(3, 3)] = 1.0;
    for k in 0..3 {
        t_w[(k, 3)] = -sw * cw[k];
    }
    Ok(t_img_inv * pn * t_w)
}

/// Decomposes `P ~ K [R | t]` (RQ of the left 3x3 block), with `K` having a positive diagonal and
/// `det R = +1`. Returns `(K normalised to K[2][2] = 1, camera_from_world)`.
pub fn decompose_projection(p: &Matrix3x4<f64>) -> (Matrix3<f64>, Isometry3<f64>) {
    let mut p = *p;
    let m = p.fixed_view::<3, 3>(0, 0).into_owned();
    if m.determinant() < 0.0 {
        p = -p;
    }
    let m = p.fixed_view::<3, 3>(0, 0).into_owned();
    // RQ via QR of the row-reversed transpose.
    let flip = Matrix3::new(0.0, 0.0, 1.0, 0.0, 1.0, 0.0, 1.0, 0.0, 0.0);
    let qr = (flip * m).transpose().qr();
    let (q, r) = (qr.q(), qr.r());
    let mut k = flip * r.transpose() * flip;
    let mut rot = flip * q.transpose();
    // Make K's diagonal positive: K D, D R with D = diag(sign).
    let d = Matrix3::from_diagonal(&Vector3::new(
        k[(0, 0)].signum(),
        k[(1, 1)].signum(),
        k[(2, 2)].signum(),
    ));
    k *= d;
    rot = d * rot;
    let t = k.try_inverse().expect("K invertible") * p.column(3);
    let s = k[(2, 2)];
    let rot = Rotation3::from_matrix_unchecked(rot);
    (
        k / s,
        Isometry3::from_parts(
            Translation3::from(t.into_owned()),
            UnitQuaternion::from_rotation_matrix(&rot),
        ),
    )
}

/// A pinhole camera (no distortion) with square pixels.
pub fn pinhole(
    width_px: u32,
    height_px: u32,
    focal_px: f64,
    principal_px: Vector2<f64>,
) -> Intrinsics {
    Intrinsics {
        width_px,
        height_px,
        fx_px: focal_px,
        fy_px: focal_px,
        cx_px: principal_px.x,
        cy_px: principal_px.y,
        distortion: Distortion::default(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    fn random_camera(rng: &mut impl Rng) -> Camera {
        let k = pinhole(
            1920,
            1080,
            rng.gen_range(900.0..2500.0),
            Vector2::new(
                959.5 + rng.gen_range(-20.0..20.0),
                539.5 + rng.gen_range(-20.0..20.0),
            ),
        );
        Camera::look_at(
            k,
            Point3::new(
                rng.gen_range(-5.0..5.0),
                rng.gen_range(-5.0..5.0),
                rng.gen_range(4.0..12.0),
            ),
            Point3::new(rng.gen_range(10.0..30.0), rng.gen_range(-10.0..10.0), 0.0),
            rng.gen_range(-0.05..0.05),
        )
    }

    fn ground_h(cam: &Camera, z0: f64) -> Matrix3<f64> {
        let p = projection_matrix(cam);
        Matrix3::from_columns(&[
            p.column(0).into_owned(),
            p.column(1).into_owned(),
            p.column(3) + z0 * p.column(2),
        ])
    }

    #[test]
    fn focal_and_pose_from_exact_homographies() -> Result<(), ResectionError> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(31);
        for _ in 0..200 {
            let cam = random_camera(&mut rng);
            let z0 = rng.gen_range(-2.0..2.0);
            let h = ground_h(&cam, z0) * rng.gen_range(-3.0..3.0);
            let k = &cam.intrinsics;
            let f = focal_from_homography(&h, Vector2::new(k.cx_px, k.cy_px))?;
            assert!((f / k.fx_px - 1.0).abs() < 1e-9, "{f} vs {}", k.fx_px);
            let target =
                cam.center_in_world() + cam.world_from_camera.rotation * Vector3::z() * 10.0;
            let wfc = pose_from_homography(&h, &k.k(), z0, Vector2::new(target.x, target.y))?;
            let c = wfc.translation.vector - cam.world_from_camera.translation.vector;
            assert!(c.norm() < 1e-8, "{c}");
            assert!(wfc.rotation.angle_to(&cam.world_from_camera.rotation) < 1e-10);
        }
        Ok(())
    }

    #[test]
    fn a_nadir_view_leaves_the_focal_free() {
        let k = pinhole(1920, 1080, 1500.0, Vector2::new(959.5, 539.5));
        let h = k.k() * Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 30.0);
        assert!(matches!(
            focal_from_homography(&h, Vector2::new(959.5, 539.5)),
            Err(ResectionError::FocalUndetermined { .. })
        ));
    }

    #[test]
    fn lm_recovers_pose_and_focal_from_a_perturbed_start() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        for _ in 0..30 {
            let cam = random_camera(&mut rng);
            let world: Vec<Point3<f64>> = (0..10)
                .map(|_| {
                    Point3::new(
                        rng.gen_range(8.0..35.0),
                        rng.gen_range(-12.0..12.0),
                        rng.gen_range(-0.3..0.3),
                    )
                })
                .collect();
            let px: Vec<Vector2<f64>> = world.iter().map(|w| cam.project(w).unwrap()).collect();
            let mut start = cam.clone();
            start.intrinsics.fx_px *= 1.05;
            start.intrinsics.fy_px = start.intrinsics.fx_px;
            start.world_from_camera.translation.vector += Vector3::new(0.3, -0.2, 0.1);
            start.world_from_camera.rotation =
                UnitQuaternion::from_scaled_axis(Vector3::new(0.01, -0.02, 0.01))
                    * start.world_from_camera.rotation;
            let got = refine_camera(
                &start,
                &world,
                &px,
                &RefineOptions {
                    refine_focal: true,
                    ..Default::default()
                },
            );
            assert!((got.intrinsics.fx_px / cam.intrinsics.fx_px - 1.0).abs() < 1e-7);
            assert!((got.center_in_world() - cam.center_in_world()).norm() < 1e-6);
        }
    }

    #[test]
    fn dlt_resection_and_rq_recover_k_r_t() -> Result<(), ResectionError> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(77);
        for _ in 0..50 {
            let cam = random_camera(&mut rng);
            let world: Vec<Point3<f64>> = (0..12)
                .map(|_| {
                    Point3::new(
                        rng.gen_range(8.0..35.0),
                        rng.gen_range(-12.0..12.0),
                        rng.gen_range(0.0..6.0),
                    )
                })
                .collect();
            let px: Vec<Vector2<f64>> = world.iter().map(|w| cam.project(w).unwrap()).collect();
            let p = dlt_resection(&world, &px)?;
            let (k, cfw) = decompose_projection(&p);
            assert!(
                (k - cam.intrinsics.k()).norm() < 1e-5 * cam.intrinsics.fx_px,
                "{k}"
            );
            let c = cfw.inverse().translation.vector - cam.center_in_world().coords;
            assert!(c.norm() < 1e-7, "{c}");
        }
        Ok(())
    }

    #[test]
    fn coplanar_points_are_degenerate_for_dlt_resection() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
        let cam = random_camera(&mut rng);
        let world: Vec<Point3<f64>> = (0..10)
            .map(|_| Point3::new(rng.gen_range(8.0..35.0), rng.gen_range(-12.0..12.0), 0.0))
            .collect();
        let px: Vec<Vector2<f64>> = world.iter().map(|w| cam.project(w).unwrap()).collect();
        assert!(matches!(
            dlt_resection(&world, &px),
            Err(ResectionError::Degenerate { .. })
        ));
    }
}
