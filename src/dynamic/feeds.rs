//! The dynamic stage over mask sources that need no pixels (mask files, the simulator's
//! exact masks): every camera's frames in scene-clock order.

use super::stage::{DynamicStage, FrameOutput};
use crate::boxes::{BoxOptions, GroundHeight, Scenery};
use crate::calibration::Calibration;
use crate::masks::{FrameRef, MaskError, MaskSource};
use crate::tracking::kinematics::{Smoothing, Trajectory};
use crate::tracking::TrackerOptions;

/// One camera's input.
pub struct CameraFeed<'a> {
    /// The camera's calibration.
    pub calibration: &'a Calibration,
    /// The site's structures as this camera sees them, when known.
    pub scenery: Option<&'a Scenery>,
    /// Scene-clock time of frame 0, s.
    pub start_s: f64,
    /// Frames per second.
    pub fps: f64,
    /// Frames to run.
    pub frame_count: u32,
    /// A source that does not need pixels (mask files); sources that do are fed by the video
    /// route of `roadtwin run`.
    pub source: Box<dyn MaskSource + 'a>,
}

/// Runs the dynamic stage over every camera's frames in scene-clock order; `on_frame` sees each
/// frame's output.
pub fn run(
    feeds: Vec<CameraFeed>,
    ground: GroundHeight,
    box_options: BoxOptions,
    tracker_options: TrackerOptions,
    smoothing: Smoothing,
    on_frame: &mut dyn FnMut(&FrameOutput),
) -> Result<Vec<Trajectory>, MaskError> {
    let cals: Vec<&Calibration> = feeds.iter().map(|f| f.calibration).collect();
    let scenery = feeds.iter().map(|f| f.scenery).collect();
    let mut stage =
        DynamicStage::new(cals, ground, box_options, tracker_options).with_scenery(scenery);
    let mut feeds = feeds;
    let mut next = vec![0u32; feeds.len()];
    // The next frame on the scene clock, over every camera.
    let next_frame = |feeds: &[CameraFeed], next: &[u32]| {
        feeds
            .iter()
            .enumerate()
            .filter(|(c, f)| next[*c] < f.frame_count)
            .map(|(c, f)| (c, f.start_s + next[c] as f64 / f.fps))
            .min_by(|a, b| a.1.total_cmp(&b.1))
    };
    while let Some((c, t)) = next_frame(&feeds, &next) {
        let f = next[c];
        next[c] += 1;
        let feed = &mut feeds[c];
        let (w, h) = (
            feed.calibration.camera.intrinsics.width_px,
            feed.calibration.camera.intrinsics.height_px,
        );
        let instances = feed.source.instances(&FrameRef {
            index: crate::domain::FrameIdx(f),
            width: w,
            height: h,
            bgr: &[],
            half_bgr: None,
        })?;
        let out = stage.frame(c, f, t, &instances);
        on_frame(&out);
    }
    Ok(stage.finish(smoothing))
}
