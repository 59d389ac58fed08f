//! The scene clock: the frames of every camera's thread merged in the order of their
//! scene-clock times (`start_s + frame / fps` of each camera), so the tracker sees the scene
//! as it happened, whichever camera is ahead.

use super::cameras::{self, CamMsg, CameraFrame, CameraSettings, StreamError};
use crate::calibration::Calibration;
use crate::scene::SceneBundle;
use std::sync::mpsc::Receiver;
use std::thread::JoinHandle;

/// A camera that failed, and why.
#[derive(Debug, thiserror::Error)]
#[error("camera {camera}: {source}")]
pub struct CameraFailed {
    /// The camera's index in the bundle.
    pub camera: usize,
    /// Why its thread stopped.
    pub source: StreamError,
}

/// One frame on the scene clock.
pub struct ClockFrame {
    /// The camera's index in the bundle.
    pub camera: usize,
    /// Scene-clock time, s.
    pub time_s: f64,
    /// The frame itself.
    pub frame: CameraFrame,
}

/// The frames of several cameras' threads, earliest first.
pub struct SceneClock {
    rxs: Vec<Receiver<CamMsg>>,
    handles: Vec<JoinHandle<()>>,
    pending: Vec<Option<CameraFrame>>,
    done: Vec<bool>,
    start_s: Vec<f64>,
    fps: Vec<f64>,
}

impl SceneClock {
    /// Starts every camera of `bundle` on its own thread ([`cameras`], calibrated by `cals` in
    /// the bundle's order) and merges their frames.
    pub fn start(
        bundle: &SceneBundle,
        cals: &[Calibration],
        settings: &CameraSettings,
    ) -> SceneClock {
        let cameras = &bundle.config.cameras;
        // A camera's rate may come from its video's container: opened once, here.
        let fps: Vec<f64> = cameras.iter().map(|c| bundle.camera_fps(c)).collect();
        let (rxs, handles) = cameras::spawn(bundle, cals, &fps, settings)
            .into_iter()
            .unzip();
        let start_s = cameras.iter().map(|c| c.start_s).collect();
        SceneClock::new(rxs, handles, start_s, fps)
    }

    fn new(
        rxs: Vec<Receiver<CamMsg>>,
        handles: Vec<JoinHandle<()>>,
        start_s: Vec<f64>,
        fps: Vec<f64>,
    ) -> SceneClock {
        let n = rxs.len();
        SceneClock {
            rxs,
            handles,
            pending: (0..n).map(|_| None).collect(),
            done: vec![false; n],
            start_s,
            fps,
        }
    }

    /// The earliest next frame over every camera (waits for each open camera's next frame);
    /// `None` once every camera has ended. A camera's warnings go to `on_warning`; a camera
    /// that fails is an error.
    pub fn next(
        &mut self,
        on_warning: &mut dyn FnMut(usize, String),
    ) -> Result<Option<ClockFrame>, CameraFailed> {
        for c in 0..self.rxs.len() {
            while self.pending[c].is_none() && !self.done[c] {
                match self.rxs[c].recv() {
                    Ok(CamMsg::Warning(w)) => on_warning(c, w),
                    Ok(CamMsg::Failed(source)) => return Err(CameraFailed { camera: c, source }),
                    Ok(CamMsg::Frame(f)) => self.pending[c] = Some(f),
                    Err(_) => self.done[c] = true,
                }
            }
        }
        let time_of = |c: usize, f: u32| self.start_s[c] + f as f64 / self.fps[c];
        let next = (0..self.rxs.len())
            .filter_map(|c| self.pending[c].as_ref().map(|p| (c, time_of(c, p.frame))))
            .min_by(|a, b| a.1.total_cmp(&b.1));
        Ok(next.and_then(|(camera, time_s)| {
            self.pending[camera].take().map(|frame| ClockFrame {
                camera,
                time_s,
                frame,
            })
        }))
    }

    /// Waits for every camera's thread to end.
    pub fn join(self) {
        drop(self.rxs);
        for h in self.handles {
            let _ = h.join();
        }
    }
}
