//! Boxes against ground truth: the paper's way of measuring the box stage (Lu & Dai 2023,
//! Tables 4-5: mean distance of the four bottom vertices to the truth, relative length, width
//! and height errors), and the least-squares fit of the rectification scales (its Table 1,
//! which the authors calibrated from field tests the same way).
//!
//! Pure: the caller reads the masks, the calibrations and the truth.

use super::{box_of, BoxFlag, BoxOptions, GroundHeight, RoadUserBox};
use crate::calibration::Calibration;
use crate::domain::{FootprintSample, RoadUserClass, TrackId};
use crate::geometry::box3d::{BoxError, RectifyScales};
use crate::masks::Instance;
use std::collections::BTreeMap;

/// Ground-truth footprints by road user, for interpolation at frame times.
#[derive(Clone, Debug)]
pub struct Truth {
    by_id: BTreeMap<TrackId, Vec<FootprintSample>>,
    /// Largest gap between two samples that is interpolated across, seconds.
    pub max_gap_s: f64,
}

fn lerp(a: f64, b: f64, f: f64) -> f64 {
    a + (b - a) * f
}

impl Truth {
    /// The truth from its footprint samples (any order).
    pub fn new(samples: &[FootprintSample]) -> Truth {
        let mut by_id: BTreeMap<TrackId, Vec<FootprintSample>> = BTreeMap::new();
        for s in samples {
            by_id.entry(s.id).or_default().push(s.clone());
        }
        for v in by_id.values_mut() {
            v.sort_by(|a, b| a.time_s.total_cmp(&b.time_s));
        }
        Truth {
            by_id,
            max_gap_s: 0.5,
        }
    }

    /// The footprint of road user `id` at time `t_s`, linearly interpolated between the
    /// samples around it (corners, ground height, height); `None` outside its samples or
    /// across a gap longer than `max_gap_s`.
    pub fn at(&self, id: TrackId, t_s: f64) -> Option<FootprintSample> {
        let v = self.by_id.get(&id)?;
        let k = v.partition_point(|s| s.time_s < t_s);
        if k < v.len() && (v[k].time_s - t_s).abs() < 1e-9 {
            return Some(v[k].clone());
        }
        if k == 0 || k == v.len() {
            return None;
        }
        let (a, b) = (&v[k - 1], &v[k]);
        if b.time_s - a.time_s > self.max_gap_s {
            return None;
        }
        let f = (t_s - a.time_s) / (b.time_s - a.time_s);
        let mut corners = a.corners_xy;
        for (c, (p, q)) in corners
            .iter_mut()
            .zip(a.corners_xy.iter().zip(b.corners_xy.iter()))
        {
            *c = [lerp(p[0], q[0], f), lerp(p[1], q[1], f)];
        }
        Some(FootprintSample {
            time_s: t_s,
            id,
            class: a.class,
            corners_xy: corners,
            z: lerp(a.z, b.z, f),
            height_m: lerp(a.height_m, b.height_m, f),
        })
    }

    /// Every road user's identity.
    pub fn ids(&self) -> impl Iterator<Item = TrackId> + '_ {
        self.by_id.keys().copied()
    }

    /// Path length (m) of road user `id`'s footprint centre from `t0_s` to `t1_s`: its samples
    /// in between joined by straight lines (at a UAV's 25 Hz the chords of a turn are exact to
    /// a millimetre); `None` when the truth does not cover the interval.
    pub fn path_length_m(&self, id: TrackId, t0_s: f64, t1_s: f64) -> Option<f64> {
        let a = self.at(id, t0_s)?.center_xy();
        let b = self.at(id, t1_s)?.center_xy();
        let v = self.by_id.get(&id)?;
        let mut pts = vec![a];
        pts.extend(
            v.iter()
                .filter(|s| s.time_s > t0_s && s.time_s < t1_s)
                .map(|s| s.center_xy()),
        );
        pts.push(b);
        Some(
            pts.windows(2)
                .map(|w| ((w[1][0] - w[0][0]).powi(2) + (w[1][1] - w[0][1]).powi(2)).sqrt())
                .sum(),
        )
    }

    /// Heading rate (rad/s) of road user `id` about `t_s`, over `[t_s - dt, t_s + dt]`.
    pub fn yaw_rate(&self, id: TrackId, t_s: f64, dt_s: f64) -> Option<f64> {
        let a = self.at(id, t_s - dt_s)?;
        let b = self.at(id, t_s + dt_s)?;
        let d = (heading(&b) - heading(&a) + std::f64::consts::PI)
            .rem_euclid(std::f64::consts::TAU)
            - std::f64::consts::PI;
        Some(d / (2.0 * dt_s))
    }
}

/// Heading of a footprint (front-left minus rear-left), radians counter-clockwise from +x.
pub fn heading(s: &FootprintSample) -> f64 {
    let c = &s.corners_xy;
    (c[0][1] - c[1][1]).atan2(c[0][0] - c[1][0])
}

/// Length and width of a footprint.
pub fn size(s: &FootprintSample) -> (f64, f64) {
    let c = &s.corners_xy;
    let d = |a: [f64; 2], b: [f64; 2]| ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt();
    (d(c[0], c[1]), d(c[1], c[2]))
}

/// The paper's localisation error: mean distance of the four bottom vertices to the truth's,
/// under the best correspondence of the two rectangles (a box's front and rear, or its sides,
/// may be swapped when the heading is known only up to half a turn), metres.
pub fn vertex_error_m(ours: &[[f64; 3]; 4], truth: &FootprintSample) -> f64 {
    let c = &truth.corners_xy;
    let mut best = f64::INFINITY;
    for shift in 0..4 {
        for rev in [false, true] {
            let mut s = 0.0;
            for (j, cj) in c.iter().enumerate() {
                let o = if rev {
                    (4 + shift - j) % 4
                } else {
                    (shift + j) % 4
                };
                s += ((ours[o][0] - cj[0]).powi(2) + (ours[o][1] - cj[1]).powi(2)).sqrt();
            }
            best = best.min(s / 4.0);
        }
    }
    best
}

/// How the heading is given to the box stage when measuring against truth.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum HeadingSource {
    /// The truth's own (standing in for a perfect tracker).
    Truth,
    /// None: the traffic direction, and the heading search where the box does not explain the
    /// silhouette.
    Search,
}

/// Where the ground under a road user comes from when measuring against truth.
#[derive(Clone, Copy)]
pub enum GroundSource<'a> {
    /// The calibration's ground plane.
    Plane,
    /// The truth's ground height (what a perfect height field gives).
    Truth,
    /// A height field at world (x, y) (see [`GroundHeight::Field`]).
    Field(&'a dyn Fn(f64, f64) -> Option<f64>),
}

/// One road user in one frame of one camera, measured.
#[derive(Clone, Debug)]
pub struct Measured {
    /// The camera's index in the bundle.
    pub camera: usize,
    /// The camera's frame.
    pub frame: u32,
    /// The truth's footprint at the frame's time.
    pub truth: FootprintSample,
    /// Heading rate of the truth, rad/s.
    pub yaw_rate_rad_s: f64,
    /// Ground distance from the camera to the truth's centre, metres.
    pub range_m: f64,
    /// The box stage's box of the road user's exact mask, or why there is none.
    pub result: Result<RoadUserBox, BoxError>,
}

impl Measured {
    /// The box when it is measured without a flag other than `Occluded` from merely touching
    /// another mask (callers decide whether that one counts).
    pub fn clean_box(&self, allow_touching: bool) -> Option<&RoadUserBox> {
        let b = self.result.as_ref().ok()?;
        b.flags
            .iter()
            .all(|f| allow_touching && matches!(f, BoxFlag::Occluded))
            .then_some(b)
    }

    /// The paper's localization error of the box against the truth (Table 4), m; `None` without a box.
    pub fn vertex_error_m(&self) -> Option<f64> {
        let b = self.result.as_ref().ok()?;
        Some(vertex_error_m(&b.footprint_world, &self.truth))
    }
}

/// Measures the boxes of one camera's frame: `instances` with `track_ids` (the truth's id of
/// each instance, `None` to skip it) at scene time `t_s`.
#[allow(clippy::too_many_arguments)]
pub fn measure_frame(
    camera: usize,
    frame: u32,
    t_s: f64,
    instances: &[Instance],
    track_ids: &[Option<TrackId>],
    cal: &Calibration,
    truth: &Truth,
    heading_source: HeadingSource,
    ground_source: GroundSource,
    opts: &BoxOptions,
) -> Vec<Measured> {
    let mut out = Vec::new();
    for (i, id) in track_ids.iter().enumerate() {
        let Some(id) = id else { continue };
        let Some(t) = truth.at(*id, t_s) else {
            continue;
        };
        let h = match heading_source {
            HeadingSource::Truth => Some(heading(&t)),
            HeadingSource::Search => None,
        };
        let g = match ground_source {
            GroundSource::Plane => GroundHeight::Plane,
            GroundSource::Truth => GroundHeight::Fixed(t.z),
            GroundSource::Field(f) => GroundHeight::Field(f),
        };
        let result = box_of(instances, i, cal, None, h, g, opts);
        let cam = cal.camera.center_in_world();
        let c = t.center_xy();
        let off = cal.world_offset;
        out.push(Measured {
            range_m: ((c[0] - off.x - cam.x).powi(2) + (c[1] - off.y - cam.y).powi(2)).sqrt(),
            camera,
            frame,
            yaw_rate_rad_s: truth.yaw_rate(*id, t_s, 0.25).unwrap_or(0.0),
            truth: t,
            result,
        });
    }
    out
}

/// Measures the boxes of every camera of a bundle whose masks file carries the truth's track
/// ids, every `step`-th frame: road users the file marks as partly hidden or truncated
/// (`visible_fraction` < 0.99, `truncated`) are left out. `cals` are the cameras' calibrations
/// in the bundle's order (`None`: camera skipped). With [`HeadingSource::Search`] only turning
/// road users (heading rate above `turning_rad_s`) are measured.
#[allow(clippy::too_many_arguments)]
pub fn measure_bundle(
    bundle: &crate::scene::SceneBundle,
    cals: &[Option<&Calibration>],
    truth: &Truth,
    step: u32,
    heading_source: HeadingSource,
    turning_rad_s: f64,
    ground_source: GroundSource,
    opts: &BoxOptions,
) -> Result<Vec<Measured>, crate::formats::FormatError> {
    use crate::formats::{coco, FormatError};
    use crate::masks::{CropMask, Provenance};
    let mut out = Vec::new();
    for (ci, cam) in bundle.config.cameras.iter().enumerate() {
        let (Some(masks), Some(Some(cal))) = (&cam.masks, cals.get(ci)) else {
            continue;
        };
        let fps = cam.fps.ok_or_else(|| {
            FormatError::field(
                &bundle.toml_path,
                format!("camera {}.fps", cam.name),
                "is needed: frame times are start_s + frame / fps".to_string(),
            )
        })?;
        let path = bundle.resolve(masks);
        let anns = coco::read(&path)?;
        let by_frame = coco::by_frame(&anns);
        let (w, h) = (
            cal.camera.intrinsics.width_px,
            cal.camera.intrinsics.height_px,
        );
        for (&f, frame_anns) in by_frame.iter().filter(|(f, _)| *f % step.max(1) == 0) {
            let t = cam.start_s + f as f64 / fps;
            let mut instances = Vec::with_capacity(frame_anns.len());
            let mut ids = Vec::with_capacity(frame_anns.len());
            for a in frame_anns {
                let rle = a
                    .segmentation
                    .to_rle(h, w)
                    .map_err(|e| FormatError::file(&path, format!("frame {f}: {e}")))?;
                // An empty mask is nobody.
                let Some(mask) = CropMask::from_rle(&rle) else {
                    continue;
                };
                instances.push(Instance {
                    class: a.class(),
                    label: String::new(),
                    score: a.score as f32,
                    mask,
                    track_id: a.track_id,
                    provenance: Provenance::Single,
                    embedding: None,
                });
                let visible =
                    a.visible_fraction.unwrap_or(1.0) >= 0.99 && a.truncated != Some(true);
                let wanted = |id: TrackId| {
                    heading_source == HeadingSource::Truth
                        || truth
                            .yaw_rate(id, t, 0.25)
                            .is_some_and(|r| r.abs() > turning_rad_s)
                };
                ids.push(a.track_id.filter(|id| visible && wanted(*id)));
            }
            out.extend(measure_frame(
                ci,
                f,
                t,
                &instances,
                &ids,
                cal,
                truth,
                heading_source,
                ground_source,
                opts,
            ));
        }
    }
    Ok(out)
}

/// A class's fitted scales.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FittedScales {
    /// The class.
    pub class: RoadUserClass,
    /// The fitted rectification scales.
    pub scales: RectifyScales,
    /// Boxes the fit used.
    pub samples: usize,
    /// Mean relative length and width errors before (with the constructed box) and after the
    /// fitted scales.
    pub rel_error_before: [f64; 2],
    /// ... and after the fitted scales.
    pub rel_error_after: [f64; 2],
}

/// Fits the rectification scales per class by least squares: `s_length` minimises
/// `sum (s l_constructed - l_truth)^2`, i.e. `sum l_c l_t / sum l_c^2`, and likewise across.
/// Classes with fewer than `min_samples` clean boxes are left out (the caller keeps their
/// defaults).
pub fn fit_scales(measured: &[Measured], min_samples: usize) -> Vec<FittedScales> {
    // Per class: (constructed, true) (length, width) pairs.
    type Pairs = Vec<([f64; 2], [f64; 2])>;
    let mut per: BTreeMap<usize, Pairs> = BTreeMap::new();
    for m in measured {
        let Some(b) = m.clean_box(true) else { continue };
        let k = m.truth.class.index();
        let (l, w) = size(&m.truth);
        per.entry(k)
            .or_default()
            .push(([b.constructed.length_m, b.constructed.width_m], [l, w]));
    }
    let mut out = Vec::new();
    for (k, v) in per {
        if v.len() < min_samples.max(1) {
            continue;
        }
        let fit = |i: usize| {
            let num: f64 = v.iter().map(|(c, t)| c[i] * t[i]).sum();
            let den: f64 = v.iter().map(|(c, _)| c[i] * c[i]).sum();
            num / den
        };
        let s = [fit(0), fit(1)];
        let rel = |scale: [f64; 2], i: usize| {
            v.iter()
                .map(|(c, t)| (scale[i] * c[i] - t[i]).abs() / t[i])
                .sum::<f64>()
                / v.len() as f64
        };
        out.push(FittedScales {
            class: RoadUserClass::ALL[k],
            scales: RectifyScales {
                length: s[0],
                width: s[1],
            },
            samples: v.len(),
            rel_error_before: [rel([1.0, 1.0], 0), rel([1.0, 1.0], 1)],
            rel_error_after: [rel(s, 0), rel(s, 1)],
        });
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(t: f64, x: f64) -> FootprintSample {
        FootprintSample {
            time_s: t,
            id: TrackId(3),
            class: RoadUserClass::Car,
            corners_xy: [
                [x + 2.0, 1.0],
                [x - 2.0, 1.0],
                [x - 2.0, -1.0],
                [x + 2.0, -1.0],
            ],
            z: 0.0,
            height_m: 1.5,
        }
    }

    #[test]
    fn truth_interpolates_between_samples_only() {
        let t = Truth::new(&[sample(0.0, 0.0), sample(0.1, 1.0), sample(2.0, 5.0)]);
        let s = t.at(TrackId(3), 0.05).unwrap();
        assert!((s.center_xy()[0] - 0.5).abs() < 1e-12);
        assert!(t.at(TrackId(3), 1.0).is_none(), "gap over max_gap_s");
        assert!(t.at(TrackId(3), -0.1).is_none());
        assert!(t.at(TrackId(4), 0.05).is_none());
        assert_eq!(size(&s), (4.0, 2.0));
        assert!(heading(&s).abs() < 1e-12);
        let ours = [
            [-2.0, -1.0, 0.0],
            [2.0, -1.0, 0.0],
            [2.0, 1.0, 0.0],
            [-2.0, 1.0, 0.0],
        ];
        // Same rectangle, shifted 0.5 m along x, listed from another corner.
        let shifted = ours.map(|p| [p[0] + 0.5, p[1], p[2]]);
        assert!((vertex_error_m(&shifted, &sample(0.0, 0.0)) - 0.5).abs() < 1e-12);
    }
}
