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
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The whole file.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct CalibToml {
    /// The camera's name.
    pub camera: String,
    /// The scene's CRS.
    #[serde(default)]
    pub crs: String,
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Focal length along x, pixels.
    pub fx: f64,
    /// Focal length along y, pixels.
    pub fy: f64,
    /// Principal point x, pixels.
    pub cx: f64,
    /// Principal point y, pixels.
    pub cy: f64,
    /// OpenCV distortion k1, k2, p1, p2, k3.
    #[serde(default)]
    pub distortion: [f64; 5],
    /// Whole metres subtracted from scene-CRS coordinates.
    #[serde(default)]
    pub world_offset: [f64; 3],
    /// 3x4 row-major: ideal pixels from world minus `world_offset`.
    pub image_from_world: Vec<f64>,
    /// 3x3 row-major: ideal pixels from ground (x, y) of that frame.
    pub image_from_ground: Vec<f64>,
    /// The road's plane `z = a x + b y + c` in that frame.
    #[serde(default)]
    pub ground_plane: [f64; 3],
    /// 4x4 row-major pose in that frame.
    pub world_from_camera: Vec<f64>,
    /// The traffic direction's vanishing point, homogeneous pixels.
    pub vp1: [f64; 3],
    /// The vanishing point across the traffic.
    pub vp2: [f64; 3],
    /// The vertical vanishing point.
    pub vp3: [f64; 3],
    /// The horizon line `a x + b y + c w = 0`.
    pub horizon: [f64; 3],
    /// The camera's height above the road, m.
    pub camera_height_m: f64,
    /// The traffic heading, radians counter-clockwise from east.
    #[serde(default)]
    pub traffic_heading_rad: f64,
    /// Where the heading came from.
    #[serde(default)]
    pub traffic_heading_source: String,
    /// `given`, `homography` or `vanishing_points`.
    #[serde(default = "default_focal_source")]
    pub focal_source: String,
    /// The GCP residuals' summary.
    #[serde(default)]
    pub residuals: ResidualSummary,
}

/// Summary figures of a calibration's GCP residuals (the calibration file's `[residuals]` and the
/// report's `residuals`).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ResidualSummary {
    /// GCP observations.
    pub gcp_count: usize,
    /// ... of them inliers.
    pub inliers: usize,
    /// Ground homography (RANSAC + DLT + LM): RMS reprojection, pixels.
    pub homography_rms_px: f64,
    /// Ground homography: RMS ground error at the GCPs, centimetres.
    pub homography_ground_rms_cm: f64,
    /// Leave-one-out ground error, RMS and maximum, centimetres.
    pub loo_ground_rms_cm: f64,
    /// ... and largest, centimetres.
    pub loo_ground_max_cm: f64,
    /// Full camera model: RMS reprojection (pixels) and ground error (centimetres).
    pub camera_rms_px: f64,
    /// ... and ground error, centimetres.
    pub camera_ground_rms_cm: f64,
}

fn default_focal_source() -> String {
    "given".into()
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

/// Parses the file's text; errors name `path`.
pub fn parse(text: &str, path: &Path) -> Result<CalibToml, FormatError> {
    toml::from_str(text)
        .map_err(|e| FormatError::field(path, "toml", e.to_string().trim().replace('\n', " ")))
}

/// Reads and parses the file (its values are checked when it becomes a calibration).
pub fn read(path: &Path) -> Result<CalibToml, FormatError> {
    parse(&read_text(path)?, path)
}
