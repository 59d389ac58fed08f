//! The pinhole camera with OpenCV (Brown-Conrady) distortion.
//!
//! ```text
//!   X_cam = camera_from_world * X_world              (rigid, metres)
//!   x_n   = (X/Z, Y/Z)                               (normalised image coordinates)
//!   x_d   = x_n (1 + k1 r^2 + k2 r^4 + k3 r^6) + tangential(p1, p2),   r^2 = |x_n|^2
//!   u     = fx x_d + cx,   v = fy y_d + cy           (pixels, origin at the top-left pixel centre)
//! ```
//!
//! Without distortion this is `x ~ K [R | t] X`. Undistortion has no closed form; it is solved by
//! Newton's method on the 2x2 Jacobian of the distortion map (quadratic convergence, 1e-12 in a
//! handful of iterations for roadside lenses), which unlike OpenCV's fixed-point iteration also
//! reports when the map is not invertible (beyond the radius where barrel distortion folds over).

use nalgebra::{Isometry3, Matrix2, Matrix3, Matrix3x4, Point3, Vector2, Vector3};
use thiserror::Error;

/// Errors of the camera model.
#[derive(Debug, Error, PartialEq)]
#[non_exhaustive]
pub enum CameraError {
    /// An intrinsic parameter out of its range.
    #[error("invalid intrinsics: {what} = {value}")]
    InvalidIntrinsics {
        /// Which parameter.
        what: &'static str,
        /// Its value.
        value: f64,
    },
    /// The iterative undistortion did not converge.
    #[error("undistortion did not converge at normalised point ({x}, {y})")]
    UndistortionDiverged {
        /// Normalised x of the point.
        x: f64,
        /// Normalised y of the point.
        y: f64,
    },
}

/// OpenCV distortion coefficients `[k1, k2, p1, p2, k3]` (radial k, tangential p).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Distortion {
    /// Radial, r^2.
    pub k1: f64,
    /// Radial, r^4.
    pub k2: f64,
    /// Tangential, first.
    pub p1: f64,
    /// Tangential, second.
    pub p2: f64,
    /// Radial, r^6.
    pub k3: f64,
}

impl Distortion {
    /// From OpenCV's order `[k1, k2, p1, p2, k3]`.
    pub fn from_opencv(c: [f64; 5]) -> Self {
        Distortion {
            k1: c[0],
            k2: c[1],
            p1: c[2],
            p2: c[3],
            k3: c[4],
        }
    }

    /// OpenCV's order `[k1, k2, p1, p2, k3]`.
    pub fn to_opencv(&self) -> [f64; 5] {
        [self.k1, self.k2, self.p1, self.p2, self.k3]
    }

    /// Whether there is no distortion at all.
    pub fn is_zero(&self) -> bool {
        self.to_opencv().iter().all(|c| *c == 0.0)
    }

    /// Distorted normalised coordinates of an ideal normalised point.
    pub fn distort(&self, p: Vector2<f64>) -> Vector2<f64> {
        let (x, y) = (p.x, p.y);
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
        Vector2::new(
            x * radial + 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x),
            y * radial + self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y,
        )
    }

    /// Jacobian of [`Self::distort`] at `p`.
    fn jacobian(&self, p: Vector2<f64>) -> Matrix2<f64> {
        let (x, y) = (p.x, p.y);
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
        // d radial / d r2
        let dradial = self.k1 + r2 * (2.0 * self.k2 + 3.0 * r2 * self.k3);
        let dxx = radial + x * dradial * 2.0 * x + 2.0 * self.p1 * y + self.p2 * 6.0 * x;
        let dxy = x * dradial * 2.0 * y + 2.0 * self.p1 * x + self.p2 * 2.0 * y;
        let dyx = y * dradial * 2.0 * x + self.p1 * 2.0 * x + 2.0 * self.p2 * y;
        let dyy = radial + y * dradial * 2.0 * y + self.p1 * 6.0 * y + 2.0 * self.p2 * x;
        Matrix2::new(dxx, dxy, dyx, dyy)
    }

    /// Ideal normalised coordinates whose distortion is `d` (Newton's method).
    pub fn undistort(&self, d: Vector2<f64>) -> Result<Vector2<f64>, CameraError> {
        if self.is_zero() {
            return Ok(d);
        }
        let mut p = d;
        for _ in 0..50 {
            let r = self.distort(p) - d;
            if r.norm() < 1e-14 {
                return Ok(p);
            }
            let j = self.jacobian(p);
            let step = j
                .try_inverse()
                .ok_or(CameraError::UndistortionDiverged { x: d.x, y: d.y })?
                * r;
            p -= step;
            if !p.x.is_finite() || !p.y.is_finite() {
                break;
            }
        }
        if (self.distort(p) - d).norm() < 1e-10 && self.jacobian(p).determinant() > 0.0 {
            Ok(p)
        } else {
            Err(CameraError::UndistortionDiverged { x: d.x, y: d.y })
        }
    }

    /// The largest normalised radius up to which purely radial distortion is monotonic (the image
    /// of the lens does not fold over); `f64::INFINITY` when it never folds.
    pub fn monotonic_radius(&self) -> f64 {
        // d/dr [r (1 + k1 r^2 + k2 r^4 + k3 r^6)] = 1 + 3 k1 r^2 + 5 k2 r^4 + 7 k3 r^6 > 0.
        let mut r = 0.0;
        let step = 0.005;
        while r < 10.0 {
            let r2 = r * r;
            if 1.0 + 3.0 * self.k1 * r2 + 5.0 * self.k2 * r2 * r2 + 7.0 * self.k3 * r2 * r2 * r2
                <= 0.0
            {
                return r;
            }
            r += step;
        }
        f64::INFINITY
    }
}

/// Intrinsic parameters of a camera image: size, focal lengths and principal point in pixels.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Intrinsics {
    /// Image width, pixels.
    pub width_px: u32,
    /// Image height, pixels.
    pub height_px: u32,
    /// Focal length along x, pixels.
    pub fx_px: f64,
    /// Focal length along y, pixels.
    pub fy_px: f64,
    /// Principal point x, pixels (origin at the centre of the top-left pixel).
    pub cx_px: f64,
    /// Principal point y, pixels.
    pub cy_px: f64,
    /// The lens distortion (OpenCV's model).
    pub distortion: Distortion,
}

impl Intrinsics {
    /// Checks that sizes and focal lengths are positive and everything is finite.
    pub fn validate(&self) -> Result<(), CameraError> {
        let checks = [
            ("width", self.width_px as f64, self.width_px > 0),
            ("height", self.height_px as f64, self.height_px > 0),
            ("fx", self.fx_px, self.fx_px.is_finite() && self.fx_px > 0.0),
            ("fy", self.fy_px, self.fy_px.is_finite() && self.fy_px > 0.0),
            ("cx", self.cx_px, self.cx_px.is_finite()),
            ("cy", self.cy_px, self.cy_px.is_finite()),
        ];
        for (what, value, ok) in checks {
            if !ok {
                return Err(CameraError::InvalidIntrinsics { what, value });
            }
        }
        for (what, value) in ["k1", "k2", "p1", "p2", "k3"]
            .into_iter()
            .zip(self.distortion.to_opencv())
        {
            if !value.is_finite() {
                return Err(CameraError::InvalidIntrinsics { what, value });
            }
        }
        Ok(())
    }

    /// The calibration matrix K.
    pub fn k(&self) -> Matrix3<f64> {
        Matrix3::new(
            self.fx_px, 0.0, self.cx_px, 0.0, self.fy_px, self.cy_px, 0.0, 0.0, 1.0,
        )
    }

    /// Pixel of an ideal normalised point, distortion applied.
    pub fn px_from_normalized(&self, p: Vector2<f64>) -> Vector2<f64> {
        let d = self.distortion.distort(p);
        Vector2::new(self.fx_px * d.x + self.cx_px, self.fy_px * d.y + self.cy_px)
    }

    /// The ideal (undistorted) pixel of an observed one: the pixel a distortion-free camera with
    /// the same `K` sees it at.
    pub fn ideal_from_px(&self, px: Vector2<f64>) -> Result<Vector2<f64>, CameraError> {
        let n = self.normalized_from_px(px)?;
        Ok(Vector2::new(
            self.fx_px * n.x + self.cx_px,
            self.fy_px * n.y + self.cy_px,
        ))
    }

    /// The observed pixel of an ideal one (the inverse of [`Intrinsics::ideal_from_px`]).
    pub fn px_from_ideal(&self, ideal: Vector2<f64>) -> Vector2<f64> {
        self.px_from_normalized(Vector2::new(
            (ideal.x - self.cx_px) / self.fx_px,
            (ideal.y - self.cy_px) / self.fy_px,
        ))
    }

    /// Ideal normalised point of a pixel, distortion removed.
    pub fn normalized_from_px(&self, px: Vector2<f64>) -> Result<Vector2<f64>, CameraError> {
        let d = Vector2::new(
            (px.x - self.cx_px) / self.fx_px,
            (px.y - self.cy_px) / self.fy_px,
        );
        self.distortion.undistort(d)
    }

    /// Whether a pixel position lies inside the image (pixel centres from 0 to size - 1, so the
    /// covered area is `[-0.5, size - 0.5]`).
    pub fn contains(&self, px: Vector2<f64>) -> bool {
        px.x >= -0.5
            && px.y >= -0.5
            && px.x <= self.width_px as f64 - 0.5
            && px.y <= self.height_px as f64 - 0.5
    }
}

/// A calibrated camera: intrinsics and pose.
#[derive(Clone, Debug, PartialEq)]
pub struct Camera {
    /// The intrinsics.
    pub intrinsics: Intrinsics,
    /// Pose of the camera in the world: maps camera coordinates to world coordinates.
    pub world_from_camera: Isometry3<f64>,
}

impl Camera {
    /// A camera at `eye` looking at `target`, with world z up and a roll about the optical axis
    /// (radians, positive turns the image clockwise). `eye` and `target` must not be vertically
    /// aligned.
    pub fn look_at(
        intrinsics: Intrinsics,
        eye: Point3<f64>,
        target: Point3<f64>,
        roll_rad: f64,
    ) -> Camera {
        let z = (target - eye).normalize();
        let x = z.cross(&Vector3::z()).normalize();
        let y = z.cross(&x);
        let world_from_camera_rot = Matrix3::from_columns(&[x, y, z]);
        let rot = nalgebra::Rotation3::from_matrix_unchecked(world_from_camera_rot)
            * nalgebra::Rotation3::from_axis_angle(&Vector3::z_axis(), roll_rad);
        Camera {
            intrinsics,
            world_from_camera: Isometry3::from_parts(
                nalgebra::Translation3::from(eye.coords),
                nalgebra::UnitQuaternion::from_rotation_matrix(&rot),
            ),
        }
    }

    /// The inverse pose: camera from world.
    pub fn camera_from_world(&self) -> Isometry3<f64> {
        self.world_from_camera.inverse()
    }

    /// Camera centre in the world.
    pub fn center_in_world(&self) -> Point3<f64> {
        Point3::from(self.world_from_camera.translation.vector)
    }

    /// Pixel of a world point with distortion; `None` when the point is not in front of the
    /// camera (camera z <= 1 mm).
    pub fn project(&self, point_in_world: &Point3<f64>) -> Option<Vector2<f64>> {
        let p = self.camera_from_world() * point_in_world;
        if p.z <= 1e-3 {
            return None;
        }
        Some(
            self.intrinsics
                .px_from_normalized(Vector2::new(p.x / p.z, p.y / p.z)),
        )
    }

    /// Direction in the world (not unit: `z = 1` in the camera) of the ray through an ideal
    /// (undistorted) pixel.
    pub fn ray_from_ideal_px(&self, px: Vector2<f64>) -> Vector3<f64> {
        let k = &self.intrinsics;
        self.world_from_camera.rotation
            * Vector3::new((px.x - k.cx_px) / k.fx_px, (px.y - k.cy_px) / k.fy_px, 1.0)
    }

    /// Unit direction in the world of the ray through a pixel.
    pub fn ray_in_world(&self, px: Vector2<f64>) -> Result<Vector3<f64>, CameraError> {
        let n = self.intrinsics.normalized_from_px(px)?;
        Ok(self.world_from_camera.rotation * Vector3::new(n.x, n.y, 1.0).normalize())
    }

    /// Vanishing point of a world direction: `v ~ K R d` (R = camera_from_world's rotation), at
    /// infinity when the direction is parallel to the image plane. Distortion is not applied:
    /// vanishing points live in the ideal (undistorted) image.
    pub fn vanishing_point(&self, dir_in_world: &Vector3<f64>) -> super::HPoint2 {
        let d = self.camera_from_world().rotation * dir_in_world;
        super::HPoint2(self.intrinsics.k() * d)
    }

    /// The horizon: the image of the line at infinity of planes with normal `normal_in_world`
    /// (the ground: +z), `l ~ K^-T R n`; every ground direction's vanishing point lies on it.
    pub fn horizon(&self, normal_in_world: &Vector3<f64>) -> super::HLine2 {
        let n = self.camera_from_world().rotation * normal_in_world;
        let k_inv_t = self
            .intrinsics
            .k()
            .try_inverse()
            .expect("fx, fy > 0")
            .transpose();
        super::HLine2(k_inv_t * n)
    }

    /// The image of the absolute conic, `w = K^-T K^-1`: orthogonal directions have vanishing
    /// points with `v_i^T w v_j = 0`.
    pub fn image_of_absolute_conic(&self) -> Matrix3<f64> {
        let k_inv = self.intrinsics.k().try_inverse().expect("fx, fy > 0");
        k_inv.transpose() * k_inv
    }

    /// The ideal (distortion-free) projection matrix `P = K [R | t]` with `world_offset`
    /// subtracted from world points first (`x ~ P (X - offset)`), row-major 3x4.
    pub fn image_from_world(&self, world_offset: &Vector3<f64>) -> Matrix3x4<f64> {
        let cw = self.camera_from_world();
        let r = cw.rotation.to_rotation_matrix().into_inner();
        // camera_from_world applied to (X_local + offset) = R X_local + (R offset + t).
        let t = r * world_offset + cw.translation.vector;
        let mut rt = Matrix3x4::zeros();
        rt.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
        rt.set_column(3, &t);
        self.intrinsics.k() * rt
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn intrinsics(d: Distortion) -> Intrinsics {
        Intrinsics {
            width_px: 1920,
            height_px: 1080,
            fx_px: 1400.0,
            fy_px: 1400.0,
            cx_px: 959.5,
            cy_px: 539.5,
            distortion: d,
        }
    }

    #[test]
    fn undistort_inverts_distort_over_the_image() -> Result<(), CameraError> {
        let k = intrinsics(Distortion::from_opencv([-0.12, 0.03, 0.001, -0.0005, 0.0]));
        for v in (0..1080).step_by(97) {
            for u in (0..1920).step_by(131) {
                let px = Vector2::new(u as f64, v as f64);
                let n = k.normalized_from_px(px)?;
                assert!((k.px_from_normalized(n) - px).norm() < 1e-9);
            }
        }
        Ok(())
    }

    #[test]
    fn projection_matrix_agrees_with_project() {
        let cam = Camera::look_at(
            intrinsics(Distortion::default()),
            Point3::new(587_000.0, 4_389_000.0, 300.0),
            Point3::new(587_020.0, 4_389_030.0, 294.0),
            0.05,
        );
        let offset = Vector3::new(586_990.0, 4_389_010.0, 294.0);
        let p = cam.image_from_world(&offset);
        let x = Point3::new(587_010.0, 4_389_020.0, 294.0);
        let px = cam.project(&x).expect("in front");
        assert!(cam.intrinsics.contains(px));
        let h = p * (x.coords - offset).push(1.0);
        let px2 = Vector2::new(h.x / h.z, h.y / h.z);
        assert!((px - px2).norm() < 1e-6, "{px} vs {px2}");
    }

    #[test]
    fn look_at_points_the_optical_axis_at_the_target() {
        let eye = Point3::new(1.0, 2.0, 6.0);
        let target = Point3::new(20.0, 25.0, 0.0);
        let cam = Camera::look_at(intrinsics(Distortion::default()), eye, target, 0.0);
        let px = cam.project(&target).expect("in front");
        assert!((px - Vector2::new(959.5, 539.5)).norm() < 1e-9);
        // World up projects upwards in the image (smaller v).
        let above = cam.project(&(target + Vector3::z())).expect("in front");
        assert!(above.y < px.y);
    }

    #[test]
    fn vanishing_points_are_orthogonal_under_the_iac_and_lie_on_the_horizon() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(21);
        for _ in 0..200 {
            let mut k = intrinsics(Distortion::default());
            k.fx_px = rng.gen_range(800.0..3000.0);
            k.fy_px = k.fx_px * rng.gen_range(0.98..1.02);
            let cam = Camera::look_at(
                k,
                Point3::new(0.0, 0.0, rng.gen_range(3.0..15.0)),
                Point3::new(rng.gen_range(5.0..40.0), rng.gen_range(-20.0..20.0), 0.0),
                rng.gen_range(-0.1..0.1),
            );
            // Traffic direction, its perpendicular on the road, and the vertical.
            let a: f64 = rng.gen_range(0.0..std::f64::consts::TAU);
            let dirs = [
                Vector3::new(a.cos(), a.sin(), 0.0),
                Vector3::new(-a.sin(), a.cos(), 0.0),
                Vector3::z(),
            ];
            let v = dirs.map(|d| cam.vanishing_point(&d).normalized().0);
            let w = cam.image_of_absolute_conic();
            for i in 0..3 {
                for j in i + 1..3 {
                    let c = (v[i].transpose() * w * v[j])[0];
                    let scale = ((v[i].transpose() * w * v[i])[0]
                        * (v[j].transpose() * w * v[j])[0])
                        .sqrt();
                    assert!(c.abs() < 1e-9 * scale, "v{i} . v{j} under w = {c}");
                }
            }
            let l = cam.horizon(&Vector3::z()).0.normalize();
            assert!(l.dot(&v[0]).abs() < 1e-9 && l.dot(&v[1]).abs() < 1e-9);
            // A finite vanishing point is where a far point along the direction projects.
            if let Some(e) = super::super::HPoint2(v[0])
                .to_euclidean()
                .filter(|e| e.norm() < 4000.0)
            {
                let far = cam.center_in_world()
                    + dirs[0] * 1e7
                    + Vector3::new(0.0, 0.0, -cam.center_in_world().z);
                if let Some(px) = cam.project(&Point3::from(far.coords)) {
                    assert!((px - e).norm() < 0.05, "{px} vs {e}");
                }
            }
        }
    }

    #[test]
    fn bad_intrinsics_are_named() {
        let mut k = intrinsics(Distortion::default());
        k.fx_px = f64::NAN;
        assert!(matches!(
            k.validate(),
            Err(CameraError::InvalidIntrinsics { what: "fx", .. })
        ));
    }
}
