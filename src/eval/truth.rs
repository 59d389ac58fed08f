//! Which road users count in each camera frame: the objects (shown mostly, not cut by the
//! image border, large enough, within the tracker's measurement range) and the "ignore"
//! objects, from the simulator's exact masks or from a UAV truth projected into a camera.

use crate::boxes::truth::Truth;
use crate::domain::TrackId;

/// One camera frame's truth: which road users it shows, and whether each counts.
#[derive(Clone, Debug, PartialEq)]
pub struct FrameTruth {
    /// The camera's index.
    pub camera: usize,
    /// The camera's frame.
    pub frame: u32,
    /// Scene-clock time, s.
    pub time_s: f64,
    /// Road users in the frame and whether each is an object (else "ignore").
    pub shown: Vec<(TrackId, bool)>,
}

/// Why road users were left out of the objects, counted over camera frames.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct LeftOut {
    /// Less than `min_visible` of the silhouette visible.
    pub hidden: usize,
    /// Cut by the image border.
    pub truncated: usize,
    /// Smaller than `min_area_px`.
    pub small: usize,
    /// Beyond the tracker's measurement range.
    pub out_of_range: usize,
    /// Present in the scene but not in this camera's frame.
    pub not_shown: usize,
}

/// Thresholds of the objects (see the module's description).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ObjectRule {
    /// Smallest visible fraction of the silhouette.
    pub min_visible: f64,
    /// Smallest visible area, pixels.
    pub min_area_px: u64,
}

impl ObjectRule {
    /// Whether a road user in a camera frame is an object: at least `min_visible` of it
    /// visible, not truncated, at least `min_area_px`, its position noise (`sigma_m`) within
    /// `max_sigma_m`; a road user left out is counted in `left_out` under its first failing
    /// test.
    pub fn judge(
        &self,
        (visible, truncated, area_px): (f64, bool, f64),
        (sigma_m, max_sigma_m): (f64, f64),
        left_out: &mut LeftOut,
    ) -> bool {
        if visible < self.min_visible {
            left_out.hidden += 1;
            false
        } else if truncated {
            left_out.truncated += 1;
            false
        } else if area_px < self.min_area_px as f64 {
            left_out.small += 1;
            false
        } else if sigma_m > max_sigma_m {
            left_out.out_of_range += 1;
            false
        } else {
            true
        }
    }
}

impl Default for ObjectRule {
    fn default() -> Self {
        ObjectRule {
            min_visible: 0.5,
            min_area_px: 200,
        }
    }
}

/// One camera's exact masks (COCO results with the truth's track ids and visible fractions,
/// as the simulator writes them) as [`FrameTruth`]s: `frame_count` frames at `fps` from
/// `start_s`, a road user an object when the `rule` holds and its footprint centre's noise
/// (`tracking::position_covariance` through the calibration) is within the tracker's range.
#[allow(clippy::too_many_arguments)]
pub fn frames_from_masks(
    camera: usize,
    masks: &[crate::formats::coco::MaskAnnotation],
    cal: &crate::calibration::Calibration,
    truth: &Truth,
    (start_s, fps, frame_count): (f64, f64, u32),
    tracker: &crate::tracking::TrackerOptions,
    rule: &ObjectRule,
    left_out: &mut LeftOut,
) -> Vec<FrameTruth> {
    let by_frame = crate::formats::coco::by_frame(masks);
    let (w, h) = (
        cal.camera.intrinsics.width_px,
        cal.camera.intrinsics.height_px,
    );
    let off = cal.world_offset;
    let mut out = Vec::with_capacity(frame_count as usize);
    for f in 0..frame_count {
        let t = start_s + f as f64 / fps;
        let mut shown = Vec::new();
        for a in by_frame.get(&f).map(Vec::as_slice).unwrap_or(&[]) {
            let Some(id) = a.track_id else { continue };
            let Some(s) = truth.at(id, t) else { continue };
            let area = a
                .segmentation
                .to_rle(h, w)
                .ok()
                .and_then(|r| crate::masks::CropMask::from_rle(&r))
                .map_or(0, |m| m.area());
            let c = s.center_xy();
            let sigma = crate::tracking::largest_sigma_m(&crate::tracking::position_covariance(
                &cal.image_from_ground,
                nalgebra::Vector2::new(c[0] - off.x, c[1] - off.y),
                tracker.pixel_sigma_px,
                tracker.min_position_sigma_m,
            ));
            let ok = rule.judge(
                (
                    a.visible_fraction.unwrap_or(1.0),
                    a.truncated.unwrap_or(false),
                    area as f64,
                ),
                (sigma, tracker.max_position_sigma_m),
                left_out,
            );
            shown.push((id, ok));
        }
        left_out.not_shown += truth
            .ids()
            .filter(|id| truth.at(*id, t).is_some() && !shown.iter().any(|s| s.0 == *id))
            .count();
        out.push(FrameTruth {
            camera,
            frame: f,
            time_s: t,
            shown,
        });
    }
    out
}
