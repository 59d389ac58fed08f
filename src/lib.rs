//! roadtwin: georegistered 3D digital twins of traffic scenes from roadside video.
//!
//! The pipeline (Lu & Dai 2023) in modules, dependencies pointing down:
//!
//! ```text
//!   cli (binary)      simulate | validate | georegister | calibrate | masks | fit-scales | run | eval | demo
//!   twin              `roadtwin run`: static stage, calibrations, dynamic stage, exporters
//!   eval              the twin against ground truth (MOT, HOTA, Tables 3-5, speeds)
//!   export            tracks.csv, GeoJSON, OpenSCENARIO, glTF, Rerun
//!   dynamic           per frame: camera threads, scene clock, boxes with track hints, tracker
//!   tracking          the multi-camera tracker on the ground, kinematics
//!   boxes             3D boxes from silhouettes, rectified and lifted to the ground
//!   masks             per-frame road-user instances (background model, ONNX, mask files)
//!   calibration       per-camera homography, camera model, vanishing points, its file
//!   static_stage      world frame (CRS, ENU), georegistration, ground model
//!   scene, sim        a bundle on disk and its validation; the simulator with exact truth
//!   bodies            class body shapes and size priors
//!   formats           every file format, parsed at the edge
//!   domain, geometry  vocabulary and pure math (no I/O)
//! ```

pub mod bodies;
pub mod boxes;
pub mod calibration;
pub mod domain;
pub mod dynamic;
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
