//! Calibration from two vanishing points, a principal point and a scale, the way BrnoCompSpeed
//! (Sochor et al. 2017) gives it: `vp1`, `vp2`, `pp` in pixels and `scale`.
//!
//! With square pixels, `f^2 = -(vp1 - pp) . (vp2 - pp)`; the directions `d1 = K^-1 vp1` and
//! `d2 = K^-1 vp2` (orthogonalised) and `d3 = d1 x d2` are the columns of the camera-from-world
//! rotation of a world frame with x along the traffic, y across it on the road, z up, and its
//! origin on the road below the camera.
//!
//! BrnoCompSpeed's scale: its tools put the camera centre at `(pp, 0)` with image points at
//! `(p, f)`, and the road plane at `n . X + 10 = 0` (`n` the unit vp3 direction); distances
//! measured on that plane times `scale` are metres. So the camera height is
//! `scale * |n . (pp, 0) + 10|`. A known road distance between two pixels gives the same
//! thing: lift both with a unit height, and scale the height by the true over the lifted
//! distance.

use super::{Calibration, CalibrationError, FocalSource, GroundPlane, VanishingPoints};
use crate::geometry::resection::pinhole;
use crate::geometry::vanishing::focal_from_orthogonal_vps;
use crate::geometry::{Camera, HPoint2};
use nalgebra::{
    Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector2, Vector3,
};

pub use crate::formats::brno_json::{Scale, VpCalibration};

fn camera_with_height(
    d1: Vector3<f64>,
    d2: Vector3<f64>,
    d3: Vector3<f64>,
    h: f64,
    v: &VpCalibration,
    f: f64,
) -> Camera {
    let r = Matrix3::from_columns(&[d1, d2, d3]);
    let rot = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
    // Camera at (0, 0, h): t = -R C.
    let t = -(rot * Vector3::new(0.0, 0.0, h));
    Camera {
        intrinsics: pinhole(v.width_px, v.height_px, f, v.pp),
        world_from_camera: Isometry3::from_parts(Translation3::from(t), rot).inverse(),
    }
}

/// Builds a [`Calibration`] (no GCPs; `world_offset` zero; the road is `z = 0`).
pub fn calibrate_from_vps(
    camera_name: &str,
    v: &VpCalibration,
) -> Result<Calibration, CalibrationError> {
    let invalid = |m: String| CalibrationError::Invalid(format!("camera '{camera_name}': {m}"));
    let f = focal_from_orthogonal_vps(
        &HPoint2::from_euclidean(v.vp1),
        &HPoint2::from_euclidean(v.vp2),
        v.pp,
    )
    .ok_or_else(|| {
        invalid(format!(
            "vp1 {:?} and vp2 {:?} are not orthogonal for any focal length about pp {:?}: (vp1 - pp) . (vp2 - pp) must be negative",
            v.vp1.as_slice(), v.vp2.as_slice(), v.pp.as_slice()
        ))
    })?;
    let k = pinhole(v.width_px, v.height_px, f, v.pp).k();
    let ki = k.try_inverse().expect("f > 0");
    let d1 = (ki * Vector3::new(v.vp1.x, v.vp1.y, 1.0)).normalize();
    let d2 = ki * Vector3::new(v.vp2.x, v.vp2.y, 1.0);
    let d2 = (d2 - d1 * d1.dot(&d2)).normalize();
    let mut d3 = d1.cross(&d2);
    // World up points towards the top of the image (camera -y) for an upright camera above the road.
    if d3.y > 0.0 {
        d3 = -d3;
    }
    let d2 = d3.cross(&d1);
    let height_m = match v.scale {
        Scale::Brno(s) => {
            if !(s.is_finite() && s > 0.0) {
                return Err(invalid(format!("scale {s} must be positive")));
            }
            // BrnoCompSpeed's road-plane normal: (vp1 - pp, f) x (vp2 - pp, f), rescaled through
            // vp3 so that its z is positive, normalised.
            let a = Vector3::new(v.vp1.x - v.pp.x, v.vp1.y - v.pp.y, f);
            let b = Vector3::new(v.vp2.x - v.pp.x, v.vp2.y - v.pp.y, f);
            let w = a.cross(&b);
            let n = w.normalize() * w.z.signum();
            let pp_w = Vector3::new(v.pp.x, v.pp.y, 0.0);
            s * (n.dot(&pp_w) + 10.0).abs()
        }
        Scale::KnownDistance {
            a_px,
            b_px,
            distance_m,
        } => {
            let unit = camera_with_height(d1, d2, d3, 1.0, v, f);
            let lift = |px: Vector2<f64>| -> Option<Point3<f64>> {
                let ray = unit.ray_in_world(px).ok()?;
                let c = unit.center_in_world();
                (ray.z < 0.0).then(|| c + ray * (-c.z / ray.z))
            };
            let (a, b) = (lift(a_px), lift(b_px));
            let (Some(a), Some(b)) = (a, b) else {
                return Err(invalid(
                    "a known-distance pixel is above the horizon".into(),
                ));
            };
            let d = (a - b).norm();
            if !(distance_m > 0.0 && d > 0.0) {
                return Err(invalid(format!(
                    "known distance {distance_m} m between coincident pixels or not positive"
                )));
            }
            distance_m / d
        }
    };
    let camera = camera_with_height(d1, d2, d3, height_m, v, f);
    let plane = GroundPlane {
        a: 0.0,
        b: 0.0,
        c: 0.0,
    };
    let pm = camera.image_from_world(&Vector3::zeros());
    let h = pm * plane.world_from_ground();
    let h = h / h.norm();
    let vps = VanishingPoints::from_camera(&camera, &plane, 0.0);
    Ok(Calibration {
        camera_name: camera_name.into(),
        world_offset: Vector3::zeros(),
        camera,
        focal_source: FocalSource::VanishingPoints,
        pnp_3d: false,
        plane,
        homography_fit: h,
        image_from_ground: h,
        gcps: Vec::new(),
        camera_height_m: height_m,
        vps,
        traffic_heading_rad: 0.0,
        traffic_heading_source: "vp1 (given): the local x axis".into(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::vanishing::ray_angle_rad;
    use rand::{Rng, SeedableRng};

    #[test]
    fn brno_style_calibrations_recover_the_camera() -> Result<(), CalibrationError> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(21);
        for i in 0..50 {
            let f = rng.gen_range(900.0..2500.0);
            let pp = Vector2::new(
                959.5 + rng.gen_range(-10.0..10.0),
                539.5 + rng.gen_range(-10.0..10.0),
            );
            let h = rng.gen_range(4.0..12.0);
            let cam = Camera::look_at(
                pinhole(1920, 1080, f, pp),
                Point3::new(0.0, 0.0, h),
                Point3::new(rng.gen_range(15.0..40.0), rng.gen_range(-15.0..15.0), 0.0),
                rng.gen_range(-0.05..0.05),
            );
            let heading: f64 = rng.gen_range(-0.5..0.5);
            let d1 = Vector3::new(heading.cos(), heading.sin(), 0.0);
            let d2 = Vector3::z().cross(&d1);
            let (v1, v2) = (cam.vanishing_point(&d1), cam.vanishing_point(&d2));
            let (Some(e1), Some(e2)) = (v1.to_euclidean(), v2.to_euclidean()) else {
                continue;
            };
            let d3 = cam.camera_from_world().rotation * Vector3::z();
            let n = d3 * d3.z.signum();
            let pp_w = Vector3::new(pp.x, pp.y, 0.0);
            let scale = if i % 2 == 0 {
                Scale::Brno(h / (n.dot(&pp_w) + 10.0).abs())
            } else {
                let a = Point3::new(20.0, 2.0, 0.0);
                let b = a + d1 * 6.0;
                Scale::KnownDistance {
                    a_px: cam.project(&a).unwrap(),
                    b_px: cam.project(&b).unwrap(),
                    distance_m: 6.0,
                }
            };
            let c = calibrate_from_vps(
                "c",
                &VpCalibration {
                    width_px: 1920,
                    height_px: 1080,
                    vp1: e1,
                    vp2: e2,
                    pp,
                    scale,
                },
            )?;
            assert!((c.camera.intrinsics.fx_px / f - 1.0).abs() < 1e-9);
            assert!(
                (c.camera_height_m - h).abs() < 1e-7,
                "{} vs {h}",
                c.camera_height_m
            );
            let k = cam.intrinsics.k();
            assert!(ray_angle_rad(&k, &c.vps.vp1, &v1) < 1e-9);
            // Metric heights work without GCPs (the ground lift needs no GCP pixel).
            let base = Point3::new(20.0, 1.0, 0.0);
            let top = base + Vector3::z() * 1.5;
            let hgt = c.height_m(cam.project(&base).unwrap(), cam.project(&top).unwrap());
            let (hc, bc) = (c.camera.center_in_world(), cam.center_in_world());
            // c's world frame is its own (origin below the camera, x along vp1): same heights.
            assert!((hc.z - bc.z).abs() < 1e-7);
            assert!(
                (hgt.expect("below the horizon") - 1.5).abs() < 1e-6,
                "{hgt:?}"
            );
            assert!(ray_angle_rad(&k, &c.vps.vp3, &cam.vanishing_point(&Vector3::z())) < 1e-9);
        }
        Ok(())
    }

    #[test]
    fn non_orthogonal_vps_are_an_error() {
        let v = VpCalibration {
            width_px: 1920,
            height_px: 1080,
            vp1: Vector2::new(2000.0, 100.0),
            vp2: Vector2::new(3000.0, 200.0),
            pp: Vector2::new(960.0, 540.0),
            scale: Scale::Brno(0.01),
        };
        let e = calibrate_from_vps("c", &v).unwrap_err();
        assert!(e.to_string().contains("not orthogonal"), "{e}");
    }
}
