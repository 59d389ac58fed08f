//! roadtwin: georegistered 3D digital twins of traffic scenes from roadside video.
//!
//! The pipeline (Lu & Dai 2023) in modules, dependencies pointing down:
//!
//! ```text
//!   cli (binary)      simulate | validate | georegister | calibrate | masks | demo
//!   sim               simulator with exact ground truth (test bed of every stage)
//!   masks             per-frame road-user instances (background model, ONNX, mask files)
//!   calibration       per-camera homography, camera model, vanishing points
//!   static_stage      world frame (CRS, ENU), georegistration, ground model
//!   scene             a bundle on disk and its validation
//!   formats           every file format, parsed at the edge into domain types
//!   domain, geometry  vocabulary and pure math (no I/O)
//! ```

pub mod boxes;
pub mod calibration;
pub mod domain;
pub mod eval;
pub mod export;
pub mod formats;
pub mod geometry;
pub mod masks;
pub mod scene;
pub mod sim;
pub mod static_stage;
pub mod tracking;
pub mod twin;

pub use domain::{
    FrameIdx, GcpList, GcpObservation, NamedPoint, PointCloud, RoadUserClass, SemanticClass,
    TrackId,
};
pub use scene::SceneBundle;
pub use sim::{Preset, SimConfig};
