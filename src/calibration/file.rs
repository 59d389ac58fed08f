//! A calibration to and from its file, `calib/<scene>/<camera>.toml`
//! ([`crate::formats::calib_toml`]).

use super::{Calibration, FocalSource, GroundPlane, VanishingPoints};
use crate::formats::calib_toml::{self, CalibToml};
use crate::formats::FormatError;
use crate::geometry::{Camera, Distortion, HLine2, HPoint2, Intrinsics};
use nalgebra::{Isometry3, Matrix3, Matrix4, Rotation3, Translation3, UnitQuaternion, Vector3};
use std::path::Path;

fn row_major<const R: usize, const C: usize>(m: &nalgebra::SMatrix<f64, R, C>) -> Vec<f64> {
    (0..R * C).map(|i| m[(i / C, i % C)]).collect()
}

/// The file of a calibration in the scene CRS `crs`.
pub fn to_toml(c: &Calibration, crs: &str) -> CalibToml {
    let k = &c.camera.intrinsics;
    let v = |p: &HPoint2| [p.0.x, p.0.y, p.0.z];
    CalibToml {
        camera: c.camera_name.clone(),
        crs: crs.into(),
        width: k.width_px,
        height: k.height_px,
        fx: k.fx_px,
        fy: k.fy_px,
        cx: k.cx_px,
        cy: k.cy_px,
        distortion: k.distortion.to_opencv(),
        world_offset: [c.world_offset.x, c.world_offset.y, c.world_offset.z],
        image_from_world: row_major(&c.image_from_world()),
        image_from_ground: row_major(&c.image_from_ground),
        ground_plane: [c.plane.a, c.plane.b, c.plane.c],
        world_from_camera: row_major(&c.camera.world_from_camera.to_homogeneous()),
        vp1: v(&c.vps.vp1),
        vp2: v(&c.vps.vp2),
        vp3: v(&c.vps.vp3),
        horizon: [c.vps.horizon.0.x, c.vps.horizon.0.y, c.vps.horizon.0.z],
        camera_height_m: c.camera_height_m,
        traffic_heading_rad: c.traffic_heading_rad,
        traffic_heading_source: c.traffic_heading_source.clone(),
        focal_source: c.focal_source.name().into(),
        residuals: c.summary(),
    }
}

/// Checks the file's shapes and values and builds the calibration (without per-GCP
/// residuals); errors name `path` and the key.
pub fn from_toml(t: &CalibToml, path: &Path) -> Result<Calibration, FormatError> {
    let bad = |at: &str, msg: String| FormatError::field(path, at, msg);
    for (key, v, n) in [
        ("image_from_world", &t.image_from_world, 12),
        ("image_from_ground", &t.image_from_ground, 9),
        ("world_from_camera", &t.world_from_camera, 16),
    ] {
        if v.len() != n {
            return Err(bad(
                key,
                format!("expected {n} numbers (row-major), found {}", v.len()),
            ));
        }
        if let Some(x) = v.iter().find(|x| !x.is_finite()) {
            return Err(bad(key, format!("{x} is not a finite number")));
        }
    }
    let intrinsics = Intrinsics {
        width_px: t.width,
        height_px: t.height,
        fx_px: t.fx,
        fy_px: t.fy,
        cx_px: t.cx,
        cy_px: t.cy,
        distortion: Distortion::from_opencv(t.distortion),
    };
    intrinsics
        .validate()
        .map_err(|e| bad("fx/fy/cx/cy/distortion", e.to_string()))?;
    let m = Matrix4::from_row_slice(&t.world_from_camera);
    let r = m.fixed_view::<3, 3>(0, 0).into_owned();
    if (r.transpose() * r - Matrix3::identity()).norm() > 1e-6 || r.determinant() < 0.0 {
        return Err(bad(
            "world_from_camera",
            "the upper-left 3x3 block is not a rotation".into(),
        ));
    }
    let world_from_camera = Isometry3::from_parts(
        Translation3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)]),
        UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r)),
    );
    let focal_source = match t.focal_source.as_str() {
        "given" => FocalSource::Given,
        "homography" => FocalSource::Homography,
        "vanishing_points" => FocalSource::VanishingPoints,
        other => {
            return Err(bad(
                "focal_source",
                format!("'{other}' is not one of given, homography, vanishing_points"),
            ))
        }
    };
    let h = Matrix3::from_row_slice(&t.image_from_ground);
    let p = |a: [f64; 3]| HPoint2(Vector3::from(a));
    Ok(Calibration {
        camera_name: t.camera.clone(),
        world_offset: Vector3::from(t.world_offset),
        camera: Camera {
            intrinsics,
            world_from_camera,
        },
        focal_source,
        pnp_3d: false,
        plane: GroundPlane {
            a: t.ground_plane[0],
            b: t.ground_plane[1],
            c: t.ground_plane[2],
        },
        homography_fit: h,
        image_from_ground: h,
        gcps: Vec::new(),
        camera_height_m: t.camera_height_m,
        vps: VanishingPoints {
            vp1: p(t.vp1),
            vp2: p(t.vp2),
            vp3: p(t.vp3),
            horizon: HLine2(Vector3::from(t.horizon)),
        },
        traffic_heading_rad: t.traffic_heading_rad,
        traffic_heading_source: t.traffic_heading_source.clone(),
    })
}

/// Reads a calibration file into a [`Calibration`].
pub fn read(path: &Path) -> Result<Calibration, FormatError> {
    from_toml(&calib_toml::read(path)?, path)
}

/// A calibration's file text, with its header comment.
pub fn to_string(c: &Calibration, crs: &str) -> String {
    calib_toml::to_string(&to_toml(c, crs))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::formats::calib_toml::{parse, to_string};
    use nalgebra::{Point3, Vector2};

    #[test]
    fn round_trips_and_reports_bad_values() -> Result<(), FormatError> {
        let k = crate::geometry::resection::pinhole(1920, 1080, 1400.0, Vector2::new(959.5, 539.5));
        let camera = Camera::look_at(
            k,
            Point3::new(0.0, 0.0, 6.0),
            Point3::new(20.0, 3.0, 0.0),
            0.01,
        );
        let v = crate::calibration::brno::calibrate_from_vps(
            "cam1",
            &crate::calibration::brno::VpCalibration {
                width_px: 1920,
                height_px: 1080,
                vp1: camera
                    .vanishing_point(&Vector3::x())
                    .to_euclidean()
                    .unwrap(),
                vp2: camera
                    .vanishing_point(&Vector3::y())
                    .to_euclidean()
                    .unwrap(),
                pp: Vector2::new(959.5, 539.5),
                scale: crate::calibration::brno::Scale::Brno(0.05),
            },
        )
        .unwrap();
        let t = to_toml(&v, "local");
        let text = to_string(&t);
        let p = Path::new("calib/x/cam1.toml");
        let back = parse(&text, p)?;
        assert_eq!(back, t);
        let c = from_toml(&back, p)?;
        assert!((c.camera.center_in_world() - v.camera.center_in_world()).norm() < 1e-9);
        let broken = text.replace("image_from_ground = [", "image_from_ground = [1.0, ");
        let e = from_toml(&parse(&broken, p)?, p).unwrap_err().to_string();
        assert!(
            e.contains("image_from_ground") && e.contains("expected 9"),
            "{e}"
        );
        Ok(())
    }
}
