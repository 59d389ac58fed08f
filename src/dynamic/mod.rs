//! The dynamic stage, every frame of every camera: each camera's video cut into instance masks
//! on its own thread (`cameras`), the frames merged on the scene clock (`clock`), each
//! instance's box fitted with its track's hint and turned into a detection on the ground
//! (`stage`, `detection`), and the tracker stepped; `feeds` runs it on mask sources that need
//! no pixels.

pub mod cameras;
pub mod clock;
pub mod detection;
pub mod feeds;
pub mod stage;

pub use detection::detection_of;
pub use feeds::{run, CameraFeed};
pub use stage::{BoxStats, DynamicStage, FrameOutput};
