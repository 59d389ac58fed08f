//! Pure geometry: homogeneous points and lines, the camera model, similarities, polygons and meshes.
//!
//! This layer does no I/O (no `std::fs`, no serde of files, no exporters); every stage above it
//! takes and returns these typed values.
//!
//! Conventions, stated once for the whole crate:
//!
//! - World: the scene's CRS axes (x east, y north, z up; a right-handed ENU-like frame), metres.
//!   Large CRS offsets (UTM northings ~4.4e6 m) are kept in f64 everywhere.
//! - Camera: x right, y down, z forward (OpenCV); `camera_from_world` maps world to camera.
//! - Pixels: OpenCV convention, the origin at the *centre* of the top-left pixel, x right, y down;
//!   pixel `(u, v)` covers `[u - 0.5, u + 0.5] x [v - 0.5, v + 0.5]`.
//! - Transforms are named `b_from_a` and compose right to left.
//! - Homogeneous 2D points `(x, y, w)`: `w = 0` is a point at infinity (a direction); lines
//!   `(a, b, c)` mean `a x + b y + c w = 0`.

pub mod assignment;
pub mod box3d;
pub mod camera;
pub mod geodesy;
pub mod homogeneous;
pub mod homography;
pub mod mesh;
pub mod polygon;
pub(crate) mod ransac;
pub mod resection;
pub mod similarity;
pub mod umeyama;
pub mod vanishing;

pub use camera::{Camera, CameraError, Distortion, Intrinsics};

/// The median of `v` (the upper one of an even count), found by selection, which reorders `v`;
/// `None` when `v` is empty.
pub fn median(v: &mut [f64]) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    let mid = v.len() / 2;
    Some(*v.select_nth_unstable_by(mid, f64::total_cmp).1)
}
pub use homogeneous::{HLine2, HPoint2};
pub use mesh::{ConvexPart, Mesh};
pub use similarity::{Similarity3, SimilarityError};
