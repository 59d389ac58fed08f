//! `calib/<scene>/<camera>.toml`: a camera's calibration, human-readable and hand-editable.
//! Later stages read the keys as they are; the contract keys (read by other tools and the
//! evaluation) are `width`, `height`, `fx`, `fy`, `cx`, `cy`, `distortion`, `image_from_world`,
//! `world_offset`, `image_from_ground`, `vp1`, `vp2`, `vp3`, `horizon`, `camera_height_m` and the
//! `[residuals]` table.
//!
//! ```toml
//! camera = "cam1"
//! crs = "EPSG:32617"
//! width = 1920                  # pixels
//! height = 1080
//! fx = 1382.4                   # pixels
//! fy = 1382.4
//! cx = 959.5                    # principal point, pixels (origin: centre of the top-left pixel)
//! cy = 539.5
//! distortion = [0.0, 0.0, 0.0, 0.0, 0.0]      # OpenCV k1, k2, p1, p2, k3
//! world_offset = [587400.0, 4390000.0, 290.0] # subtracted from scene-CRS coordinates
//! image_from_world = [...]      # 3x4 row-major, ideal pixels from (X - world_offset)
//! image_from_ground = [...]     # 3x3 row-major, ideal pixels from ground (x, y) of that frame
//! ground_plane = [a, b, c]      # the road: z = a x + b y + c in that frame
//! world_from_camera = [...]     # 4x4 row-major pose in that frame
//! vp1 = [x, y, w]               # homogeneous pixels, w = 0 at infinity
//! vp2 = [x, y, w]
//! vp3 = [x, y, w]
//! horizon = [a, b, c]           # a x + b y + c w = 0
//! camera_height_m = 6.1
//! traffic_heading_rad = 1.57    # counter-clockwise from +x (east)
//! focal_source = "homography"   # given | homography | vanishing_points
//!
//! [residuals]
//! gcp_count = 7
//! ...
//! ```

use super::{read_text, FormatError};
use crate::calibration::{Calibration, FocalSource, GroundPlane, ResidualSummary, VanishingPoints};
use crate::geometry::{Camera, Distortion, HLine2, HPoint2, Intrinsics};
use nalgebra::{Isometry3, Matrix3, Matrix4, Rotation3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The whole file.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct CalibToml {
    pub camera: String,
    #[serde(default)]
    pub crs: String,
    pub width: u32,
    pub height: u32,
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    #[serde(default)]
    pub distortion: [f64; 5],
    #[serde(default)]
    pub world_offset: [f64; 3],
    pub image_from_world: Vec<f64>,
    pub image_from_ground: Vec<f64>,
    #[serde(default)]
    pub ground_plane: [f64; 3],
    pub world_from_camera: Vec<f64>,
    pub vp1: [f64; 3],
    pub vp2: [f64; 3],
    pub vp3: [f64; 3],
    pub horizon: [f64; 3],
    pub camera_height_m: f64,
    #[serde(default)]
    pub traffic_heading_rad: f64,
    #[serde(default)]
    pub traffic_heading_source: String,
    #[serde(default = "default_focal_source")]
    pub focal_source: String,
    #[serde(default)]
    pub residuals: ResidualSummary,
}

fn default_focal_source() -> String {
    "given".into()
}

fn row_major<const R: usize, const C: usize>(m: &nalgebra::SMatrix<f64, R, C>) -> Vec<f64> {
    (0..R * C).map(|i| m[(i / C, i % C)]).collect()
}

impl CalibToml {
    pub fn from_calibration(c: &Calibration, crs: &str) -> CalibToml {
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

    /// Checks shapes and values and builds the calibration (without per-GCP residuals).
    pub fn to_calibration(&self, path: &Path) -> Result<Calibration, FormatError> {
        let bad = |at: &str, msg: String| FormatError::field(path, at, msg);
        for (key, v, n) in [
            ("image_from_world", &self.image_from_world, 12),
            ("image_from_ground", &self.image_from_ground, 9),
            ("world_from_camera", &self.world_from_camera, 16),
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
            width_px: self.width,
            height_px: self.height,
            fx_px: self.fx,
            fy_px: self.fy,
            cx_px: self.cx,
            cy_px: self.cy,
            distortion: Distortion::from_opencv(self.distortion),
        };
        intrinsics
            .validate()
            .map_err(|e| bad("fx/fy/cx/cy/distortion", e.to_string()))?;
        let m = Matrix4::from_row_slice(&self.world_from_camera);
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
        let focal_source = match self.focal_source.as_str() {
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
        let h = Matrix3::from_row_slice(&self.image_from_ground);
        let p = |a: [f64; 3]| HPoint2(Vector3::from(a));
        Ok(Calibration {
            camera_name: self.camera.clone(),
            world_offset: Vector3::from(self.world_offset),
            camera: Camera {
                intrinsics,
                world_from_camera,
            },
            focal_source,
            pnp_3d: false,
            plane: GroundPlane {
                a: self.ground_plane[0],
                b: self.ground_plane[1],
                c: self.ground_plane[2],
            },
            homography_fit: h,
            image_from_ground: h,
            gcps: Vec::new(),
            camera_height_m: self.camera_height_m,
            vps: VanishingPoints {
                vp1: p(self.vp1),
                vp2: p(self.vp2),
                vp3: p(self.vp3),
                horizon: HLine2(Vector3::from(self.horizon)),
            },
            traffic_heading_rad: self.traffic_heading_rad,
            traffic_heading_source: self.traffic_heading_source.clone(),
        })
    }
}

/// The file's text, with a header comment.
pub fn to_string(t: &CalibToml) -> String {
    format!(
        "# roadtwin camera calibration ({}): pixels have their origin at the centre of the top-left\n\
         # pixel; world coordinates are the scene CRS minus world_offset; matrices are row-major;\n\
         # vanishing points and the horizon are homogeneous (w = 0 at infinity).\n{}",
        t.camera,
        toml::to_string(t).expect("calibration serialises")
    )
}

pub fn parse(text: &str, path: &Path) -> Result<CalibToml, FormatError> {
    toml::from_str(text)
        .map_err(|e| FormatError::field(path, "toml", e.to_string().trim().replace('\n', " ")))
}

/// Reads a calibration file into a [`Calibration`].
pub fn read(path: &Path) -> Result<Calibration, FormatError> {
    parse(&read_text(path)?, path)?.to_calibration(path)
}

#[cfg(test)]
mod tests {
    use super::*;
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
        let t = CalibToml::from_calibration(&v, "local");
        let text = to_string(&t);
        let p = Path::new("calib/x/cam1.toml");
        let back = parse(&text, p)?;
        assert_eq!(back, t);
        let c = back.to_calibration(p)?;
        assert!((c.camera.center_in_world() - v.camera.center_in_world()).norm() < 1e-9);
        let broken = text.replace("image_from_ground = [", "image_from_ground = [1.0, ");
        let e = parse(&broken, p)?
            .to_calibration(p)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("image_from_ground") && e.contains("expected 9"),
            "{e}"
        );
        Ok(())
    }
}
