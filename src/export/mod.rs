//! The twin's outputs, written from the tracker's trajectories and the static stage: trajectory
//! tables (`tracks`: `tracks.csv`, `tracks_summary.csv`, `tracks.geojson`), OpenSCENARIO
//! (`xosc`), glTF (`glb`) and Rerun (`rrd`). Every file is written to a temporary name and
//! renamed when complete, so an interrupted run leaves the previous outputs intact.

pub mod glb;
pub mod rrd;
pub mod tracks;
pub mod xosc;

use crate::formats::FormatError;
use crate::static_stage::crs::{CrsError, WorldFrame};
use crate::tracking::kinematics::Trajectory;
use nalgebra::{Vector2, Vector3};
use thiserror::Error;

/// Why an output cannot be written.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum ExportError {
    /// A file that cannot be written.
    #[error(transparent)]
    Format(#[from] FormatError),
    /// A conversion between CRSs failed.
    #[error(transparent)]
    Crs(#[from] CrsError),
    /// Writing a file failed.
    #[error("{path}: {message}")]
    Write {
        /// The file.
        path: std::path::PathBuf,
        /// Why.
        message: String,
    },
    /// The Rerun SDK failed.
    #[error("rerun: {0}")]
    Rerun(String),
}

/// What every exporter needs to know about the scene besides the trajectories.
pub struct SceneInfo<'a> {
    /// The scene's name (scene.toml).
    pub name: &'a str,
    /// The world frame: the scene's CRS, its local ENU frame and geodetic origin.
    pub frame: &'a WorldFrame,
    /// Camera names by index (the trajectories' `camera` indices).
    pub camera_names: &'a [String],
    /// Scene-clock time of the first frame of any camera, s (OpenSCENARIO and glTF times are
    /// relative to it).
    pub start_s: f64,
    /// Scene-clock time of the last frame of any camera, s.
    pub end_s: f64,
}

/// The footprint's corners counter-clockwise from front-left (front-left, rear-left,
/// rear-right, front-right), seen from above, for a box centred at `center` whose length axis
/// points along `heading_rad` (counter-clockwise from x).
pub fn footprint_ccw_from_front_left(
    center: Vector2<f64>,
    heading_rad: f64,
    length_m: f64,
    width_m: f64,
) -> [Vector2<f64>; 4] {
    let (s, c) = heading_rad.sin_cos();
    let u = Vector2::new(c, s) * (length_m / 2.0);
    let v = Vector2::new(-s, c) * (width_m / 2.0);
    [
        center + u + v,
        center - u + v,
        center - u - v,
        center + u - v,
    ]
}

/// At most `budget` of the indices `0..n`, in order, one from the middle of each of `budget`
/// equal strides (all of them when `n <= budget`): deterministic and even over the file's order
/// (SfM and LiDAR files are not spatially sorted, so this is close to a random sample). The
/// cloud of `scene.glb` and of `scene.rrd` is this subset.
pub fn budget_subset(n: usize, budget: usize) -> Vec<usize> {
    if n <= budget {
        return (0..n).collect();
    }
    let step = n as f64 / budget as f64;
    (0..budget)
        .map(|k| ((k as f64 + 0.5) * step) as usize)
        .collect()
}

/// A trajectory's footprint centres in the local ENU frame (the frame of the cloud, the glTF
/// scene and the Rerun recording), one per point.
pub fn enu_points(t: &Trajectory, frame: &WorldFrame) -> Result<Vec<Vector3<f64>>, CrsError> {
    let mut pts: Vec<[f64; 3]> = t
        .points
        .iter()
        .map(|p| [p.center_xy.x, p.center_xy.y, p.z])
        .collect();
    frame.enu_from_crs_batch(&mut pts)?;
    Ok(pts.into_iter().map(Vector3::from).collect())
}

/// The heading in the ENU frame of a heading in the CRS at a CRS point: the CRS's grid north
/// and ENU north differ by the meridian convergence (and ENU's axes turn with the origin).
/// `at_enu` is `at_crs` already in ENU (every caller has it: one conversion per call, not two).
pub fn enu_heading(
    frame: &WorldFrame,
    at_crs: [f64; 3],
    at_enu: &Vector3<f64>,
    heading_rad: f64,
) -> Result<f64, CrsError> {
    let d = 1.0;
    let a = at_enu;
    let b = frame.enu_from_crs([
        at_crs[0] + d * heading_rad.cos(),
        at_crs[1] + d * heading_rad.sin(),
        at_crs[2],
    ])?;
    Ok((b.y - a.y).atan2(b.x - a.x))
}

/// A camera's pose in the local ENU frame (camera x right, y down, z forward): its centre and
/// axes taken from the scene CRS to ENU at the centre (grid and true north differ by the
/// meridian convergence there).
pub fn enu_from_camera(
    cal: &crate::calibration::Calibration,
    frame: &WorldFrame,
) -> Result<nalgebra::Isometry3<f64>, CrsError> {
    let o = cal.world_offset;
    let c = cal.camera.center_in_world();
    let c_crs = [c.x + o.x, c.y + o.y, c.z + o.z];
    let c_enu = frame.enu_from_crs(c_crs)?;
    let mut cols = [Vector3::zeros(); 3];
    for (k, col) in cols.iter_mut().enumerate() {
        let mut p = c_crs;
        p[k] += 1.0;
        *col = frame.enu_from_crs(p)? - c_enu;
    }
    let enu_from_crs = nalgebra::Matrix3::from_columns(&cols);
    let r = enu_from_crs
        * cal
            .camera
            .world_from_camera
            .rotation
            .to_rotation_matrix()
            .matrix();
    // Nearest rotation (the CRS's scale factor and rounding make r slightly non-orthonormal).
    let rot = nalgebra::Rotation3::from_matrix(&r);
    Ok(nalgebra::Isometry3::from_parts(
        nalgebra::Translation3::from(c_enu),
        nalgebra::UnitQuaternion::from_rotation_matrix(&rot),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn footprint_is_counter_clockwise_from_front_left() {
        let c = footprint_ccw_from_front_left(Vector2::new(10.0, 20.0), 0.0, 4.0, 2.0);
        assert_eq!(c[0], Vector2::new(12.0, 21.0));
        assert_eq!(c[1], Vector2::new(8.0, 21.0));
        assert_eq!(c[2], Vector2::new(8.0, 19.0));
        assert_eq!(c[3], Vector2::new(12.0, 19.0));
        // Positive signed area: counter-clockwise, for any heading.
        for h in [0.3, 2.0, -2.5] {
            let c = footprint_ccw_from_front_left(Vector2::new(1.0, -3.0), h, 4.5, 1.8);
            let area: f64 = (0..4)
                .map(|k| {
                    let (a, b) = (c[k], c[(k + 1) % 4]);
                    a.x * b.y - b.x * a.y
                })
                .sum::<f64>()
                / 2.0;
            assert!((area - 4.5 * 1.8).abs() < 1e-9, "{area}");
            // The front is along the heading.
            let front = (c[0] + c[3]) / 2.0 - Vector2::new(1.0, -3.0);
            assert!((front.y.atan2(front.x) - h).abs() < 1e-9);
        }
    }
}
