//! The twin's `tracks.csv` against ground truth, the way Lu & Dai (2023) validated theirs:
//! per camera frame, the road users each camera sees are the objects and every track's
//! footprint at that time the hypotheses; CLEAR MOT and IDF1 on footprint centres (matched
//! within `max_distance_m`); for the matches, the paper's localization error (the mean
//! distance of the four bottom vertices to the truth's under the best cyclic correspondence,
//! Table 4) and the relative length, width and height errors of each road user's track
//! (Table 5, once per road user, its most-matched track); Chen et al.'s 1-second speeds.
//!
//! Objects are the road users a camera frame shows mostly (`min_visible` of their silhouette,
//! not cut by the image border, at least `min_area_px`) within the tracker's measurement range;
//! every other road user present at that time is an "ignore" object (MOTChallenge's rule: a
//! track on it is neither a hit nor a false positive). The table says how many were left out.

use super::mot::{evaluate_with_matches, MotFrame, MotObject, MotSummary};
use super::{agreement, Agreement};
use crate::boxes::truth::{size, vertex_error_m, Truth};
use crate::domain::{RoadUserClass, TrackId};
use crate::formats::tracks_csv::TrackRow;
use std::collections::{BTreeMap, HashMap};

/// One camera frame's truth: which road users it shows, and whether each counts.
#[derive(Clone, Debug, PartialEq)]
pub struct FrameTruth {
    pub camera: usize,
    pub frame: u32,
    pub time_s: f64,
    /// Road users in the frame and whether each is an object (else "ignore").
    pub shown: Vec<(TrackId, bool)>,
}

/// Why road users were left out of the objects, counted over camera frames.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct LeftOut {
    pub hidden: usize,
    pub truncated: usize,
    pub small: usize,
    pub out_of_range: usize,
    /// Present in the scene but not in this camera's frame.
    pub not_shown: usize,
}

/// Per class: localization error, cm (Table 4).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Localization {
    pub class: RoadUserClass,
    pub n: usize,
    pub mean_cm: f64,
    pub max_cm: f64,
    pub std_cm: f64,
}

/// Per class: mean relative dimension errors, % (Table 5).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Dimensions {
    pub class: RoadUserClass,
    pub n: usize,
    pub length_pct: f64,
    pub width_pct: f64,
    pub height_pct: f64,
}

/// Everything [`evaluate`] measures.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Accuracy {
    pub mot: MotSummary,
    pub localization: Vec<Localization>,
    pub dimensions: Vec<Dimensions>,
    /// 1-second speeds, km/h.
    pub speed_kmh: Agreement,
    pub left_out: LeftOut,
    pub camera_frames: usize,
    pub max_distance_m: f64,
    /// The frames the tracking metrics were computed on (for cross-checks with other tools).
    #[serde(skip)]
    pub frames: Vec<MotFrame>,
}

/// The paper's Table 4 (mean, max, std, cm) and Table 5 (length, width, height, %; no heights
/// for two-wheelers) per class, in [`RoadUserClass::ALL`] order.
pub const PAPER_TABLE4: [[f64; 3]; 6] = [
    [34.5, 50.3, 10.3],
    [38.0, 55.5, 8.7],
    [48.7, 77.4, 13.8],
    [15.6, 35.2, 6.6],
    [18.2, 34.3, 5.2],
    [19.8, 32.4, 6.9],
];
pub const PAPER_TABLE5: [[f64; 3]; 6] = [
    [6.5, 9.2, 3.9],
    [4.1, 7.7, 3.6],
    [5.3, 8.4, 6.7],
    [30.6, 28.3, 17.1],
    [15.6, 19.6, f64::NAN],
    [13.6, 12.9, f64::NAN],
];

/// Every track's footprint at time `t`, interpolated between its two rows around `t` (rows of
/// several cameras interleave): `(id, corners)`.
struct Tracks {
    by_id: BTreeMap<u64, Vec<TrackRow>>,
}

impl Tracks {
    fn new(rows: &[TrackRow]) -> Tracks {
        let mut by_id: BTreeMap<u64, Vec<TrackRow>> = BTreeMap::new();
        for r in rows {
            by_id.entry(r.id).or_default().push(r.clone());
        }
        for v in by_id.values_mut() {
            v.sort_by(|a, b| a.time_s.total_cmp(&b.time_s));
        }
        Tracks { by_id }
    }

    fn at(&self, t: f64) -> Vec<(u64, [[f64; 2]; 4])> {
        let mut out = Vec::new();
        for (id, rows) in &self.by_id {
            let k = rows.partition_point(|r| r.time_s < t - 1e-9);
            if k == rows.len() {
                continue;
            }
            if (rows[k].time_s - t).abs() < 1e-9 {
                out.push((*id, rows[k].corners_xy));
                continue;
            }
            if k == 0 {
                continue;
            }
            let (a, b) = (&rows[k - 1], &rows[k]);
            let f = (t - a.time_s) / (b.time_s - a.time_s);
            let c: [[f64; 2]; 4] = std::array::from_fn(|i| {
                std::array::from_fn(|j| {
                    a.corners_xy[i][j] + (b.corners_xy[i][j] - a.corners_xy[i][j]) * f
                })
            });
            out.push((*id, c));
        }
        out
    }
}

fn center(c: &[[f64; 2]; 4]) -> [f64; 2] {
    [
        (c[0][0] + c[1][0] + c[2][0] + c[3][0]) / 4.0,
        (c[0][1] + c[1][1] + c[2][1] + c[3][1]) / 4.0,
    ]
}

/// Thresholds of the objects (see the module's description).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ObjectRule {
    pub min_visible: f64,
    pub min_area_px: u64,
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
            let ok = if a.visible_fraction.unwrap_or(1.0) < rule.min_visible {
                left_out.hidden += 1;
                false
            } else if a.truncated.unwrap_or(false) {
                left_out.truncated += 1;
                false
            } else if area < rule.min_area_px {
                left_out.small += 1;
                false
            } else if sigma > tracker.max_position_sigma_m {
                left_out.out_of_range += 1;
                false
            } else {
                true
            };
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

/// Why a bundle cannot be evaluated, or a file that failed.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    #[error(transparent)]
    Format(#[from] crate::formats::FormatError),
    #[error("{0}")]
    Missing(String),
}

/// `<out>/tracks.csv` of a run against the bundle's ground truth, with each camera's exact
/// masks (the simulator's; they say who is visible) and its calibration under
/// `<root>/calib/<scene>/`. `frames[c]`: how many frames of camera `c` the run processed.
pub fn evaluate_bundle(
    bundle: &crate::scene::SceneBundle,
    root: &std::path::Path,
    out: &std::path::Path,
    frames: &[u32],
    tracker: &crate::tracking::TrackerOptions,
) -> Result<Accuracy, EvalError> {
    let cfg = &bundle.config;
    let gt = cfg
        .ground_truth
        .as_ref()
        .and_then(|g| g.tracks.as_ref())
        .ok_or_else(|| EvalError::Missing("the scene has no [ground_truth] tracks".into()))?;
    let truth = Truth::new(&crate::formats::gt_tracks::read(&bundle.resolve(gt))?);
    let rows = crate::formats::tracks_csv::read(&out.join("tracks.csv"))?;
    let mut all = Vec::new();
    let mut left_out = LeftOut::default();
    for (c, cam) in cfg.cameras.iter().enumerate() {
        let masks = cam.masks.as_ref().ok_or_else(|| {
            EvalError::Missing(format!(
                "camera {} has no masks file with the truth's visibility",
                cam.name
            ))
        })?;
        let anns = crate::formats::coco::read(&bundle.resolve(masks))?;
        let cal = crate::formats::calib_toml::read(
            &crate::calibration::pipeline::calibration_path(root, &cfg.name, &cam.name),
        )?;
        // The run's frame times came from the same rate.
        let fps = bundle.camera_fps(cam);
        all.extend(frames_from_masks(
            c,
            &anns,
            &cal,
            &truth,
            (cam.start_s, fps, frames.get(c).copied().unwrap_or(0)),
            tracker,
            &ObjectRule::default(),
            &mut left_out,
        ));
    }
    all.sort_by(|a, b| a.time_s.total_cmp(&b.time_s));
    Ok(evaluate(&rows, &truth, &all, left_out, 2.0))
}

/// Evaluates `rows` (a `tracks.csv`) against `truth` over `frames`.
pub fn evaluate(
    rows: &[TrackRow],
    truth: &Truth,
    frames: &[FrameTruth],
    left_out: LeftOut,
    max_distance_m: f64,
) -> Accuracy {
    let tracks = Tracks::new(rows);
    let mut mot_frames = Vec::with_capacity(frames.len());
    let mut hyps_at = Vec::with_capacity(frames.len());
    for f in frames {
        let mut gt = Vec::new();
        let shown: HashMap<TrackId, bool> = f.shown.iter().copied().collect();
        for id in truth.ids() {
            let Some(s) = truth.at(id, f.time_s) else {
                continue;
            };
            gt.push(MotObject {
                id: id.0 as u64,
                xy: s.center_xy(),
                ignore: !shown.get(&id).copied().unwrap_or(false),
            });
        }
        let hyps = tracks.at(f.time_s);
        mot_frames.push(MotFrame {
            gt,
            hyp: hyps
                .iter()
                .map(|(id, c)| MotObject {
                    id: *id,
                    xy: center(c),
                    ignore: false,
                })
                .collect(),
        });
        hyps_at.push(hyps);
    }
    let (mot, matches) = evaluate_with_matches(&mot_frames, max_distance_m);
    // Localization per match; per road user, its tracks by frames matched.
    let mut loc: BTreeMap<usize, Vec<f64>> = BTreeMap::new();
    let mut pairs: HashMap<u64, HashMap<u64, usize>> = HashMap::new();
    for ((f, m), hyps) in frames.iter().zip(&matches).zip(&hyps_at) {
        for (g, h) in m {
            let (Some(s), Some((_, c))) = (
                truth.at(TrackId(*g as u32), f.time_s),
                hyps.iter().find(|(id, _)| id == h),
            ) else {
                continue;
            };
            let ours: [[f64; 3]; 4] = std::array::from_fn(|i| [c[i][0], c[i][1], 0.0]);
            loc.entry(s.class.index())
                .or_default()
                .push(vertex_error_m(&ours, &s) * 100.0);
            *pairs.entry(*g).or_default().entry(*h).or_default() += 1;
        }
    }
    let localization = loc
        .into_iter()
        .map(|(k, v)| {
            let n = v.len() as f64;
            let mean = v.iter().sum::<f64>() / n;
            let std = (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n).sqrt();
            Localization {
                class: RoadUserClass::ALL[k],
                n: v.len(),
                mean_cm: mean,
                max_cm: v.iter().cloned().fold(0.0, f64::max),
                std_cm: std,
            }
        })
        .collect();
    // Dimensions and 1-second speeds of each road user's most-matched track.
    let mut dims: BTreeMap<usize, Vec<[f64; 3]>> = BTreeMap::new();
    let mut speeds = Vec::new();
    let mut gts: Vec<&u64> = pairs.keys().collect();
    gts.sort();
    for g in gts {
        let Some((h, _)) = pairs[g]
            .iter()
            .max_by_key(|(h, n)| (**n, std::cmp::Reverse(**h)))
        else {
            continue;
        };
        let Some(rows) = tracks.by_id.get(h) else {
            continue;
        };
        let id = TrackId(*g as u32);
        let t_mid = rows[rows.len() / 2].time_s;
        if let Some(s) = truth.at(id, t_mid) {
            let (l, w) = size(&s);
            let ours = rows[0].size_m;
            let rel = |a: f64, b: f64| 100.0 * (a - b).abs() / b;
            dims.entry(s.class.index()).or_default().push([
                rel(ours[0], l),
                rel(ours[1], w),
                rel(ours[2], s.height_m),
            ]);
        }
        // Chen et al.: each whole second the track covers, the mean of its per-frame speeds
        // against the road user's path length over that second.
        let (t0, t1) = (rows[0].time_s, rows[rows.len() - 1].time_s);
        let mut sec = t0.floor();
        while sec + 1.0 <= t1 + 0.1 {
            if t0 <= sec + 0.1 && t1 >= sec + 0.9 {
                let v: Vec<f64> = rows
                    .iter()
                    .filter(|r| r.time_s >= sec && r.time_s < sec + 1.0)
                    .map(|r| r.speed_mps)
                    .collect();
                if let (false, Some(len)) = (v.is_empty(), truth.path_length_m(id, sec, sec + 1.0))
                {
                    speeds.push((3.6 * v.iter().sum::<f64>() / v.len() as f64, 3.6 * len));
                }
            }
            sec += 1.0;
        }
    }
    let dimensions = dims
        .into_iter()
        .map(|(k, v)| {
            let n = v.len() as f64;
            let mean = |j: usize| v.iter().map(|x| x[j]).sum::<f64>() / n;
            Dimensions {
                class: RoadUserClass::ALL[k],
                n: v.len(),
                length_pct: mean(0),
                width_pct: mean(1),
                height_pct: mean(2),
            }
        })
        .collect();
    Accuracy {
        mot,
        localization,
        dimensions,
        speed_kmh: agreement(&speeds),
        left_out,
        camera_frames: frames.len(),
        max_distance_m,
        frames: mot_frames,
    }
}

impl Accuracy {
    /// The headline table: tracking, then the paper's Tables 4 and 5 beside its figures.
    pub fn to_text(&self) -> String {
        use std::fmt::Write;
        let mut s = String::new();
        let m = &self.mot;
        let lo = &self.left_out;
        let _ = writeln!(
            s,
            "Accuracy against the ground truth over {} camera frames (objects: road users mostly visible, not truncated, within the tracker's range; left out: {} hidden, {} truncated, {} small, {} out of range, {} not in that camera's view; matched within {} m):",
            self.camera_frames, lo.hidden, lo.truncated, lo.small, lo.out_of_range, lo.not_shown, self.max_distance_m
        );
        let _ = writeln!(
            s,
            "  tracking: MOTA {:.1} %, IDF1 {:.1} %, {} identity switches over {} road users, {} mostly tracked / {} mostly lost, MOTP {:.2} m",
            100.0 * m.mota, 100.0 * m.idf1, m.id_switches, m.gt_ids, m.mostly_tracked, m.mostly_lost, m.motp_m
        );
        let sp = &self.speed_kmh;
        let _ = writeln!(
            s,
            "  speed (1-second samples, Chen et al.): RMSE {:.2} km/h, MAE {:.2} km/h, r {:.3} over {} samples",
            sp.rmse, sp.mae, sp.pearson_r, sp.n
        );
        let _ = writeln!(
            s,
            "  localization error, cm (Table 4)          this twin               Lu & Dai 2023"
        );
        let _ = writeln!(
            s,
            "  {:<14} {:>7} {:>7} {:>7} {:>7}   {:>7} {:>7} {:>7}",
            "class", "n", "mean", "max", "std", "mean", "max", "std"
        );
        for l in &self.localization {
            let p = PAPER_TABLE4[l.class.index()];
            let _ = writeln!(
                s,
                "  {:<14} {:>7} {:>7.1} {:>7.1} {:>7.1}   {:>7.1} {:>7.1} {:>7.1}",
                l.class.name(),
                l.n,
                l.mean_cm,
                l.max_cm,
                l.std_cm,
                p[0],
                p[1],
                p[2]
            );
        }
        let _ = writeln!(
            s,
            "  relative dimension error, % (Table 5)     this twin               Lu & Dai 2023"
        );
        let _ = writeln!(
            s,
            "  {:<14} {:>7} {:>7} {:>7} {:>7}   {:>7} {:>7} {:>7}",
            "class", "n", "length", "width", "height", "length", "width", "height"
        );
        for d in &self.dimensions {
            let p = PAPER_TABLE5[d.class.index()];
            let ph = if p[2].is_nan() {
                "-".to_string()
            } else {
                format!("{:.1}", p[2])
            };
            let _ = writeln!(
                s,
                "  {:<14} {:>7} {:>7.1} {:>7.1} {:>7.1}   {:>7.1} {:>7.1} {:>7}",
                d.class.name(),
                d.n,
                d.length_pct,
                d.width_pct,
                d.height_pct,
                p[0],
                p[1],
                ph
            );
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::domain::FootprintSample;

    fn truth_and_rows(offset: [f64; 2]) -> (Truth, Vec<TrackRow>, Vec<FrameTruth>) {
        // A car driving east at 10 m/s for 3 s, sampled at 10 Hz.
        let mut samples = Vec::new();
        let mut rows = Vec::new();
        let mut frames = Vec::new();
        for k in 0..=30u32 {
            let t = k as f64 / 10.0;
            let c = [10.0 * t, 5.0];
            let corners = [
                [c[0] + 2.25, c[1] + 0.9],
                [c[0] - 2.25, c[1] + 0.9],
                [c[0] - 2.25, c[1] - 0.9],
                [c[0] + 2.25, c[1] - 0.9],
            ];
            samples.push(FootprintSample {
                time_s: t,
                id: TrackId(7),
                class: RoadUserClass::Car,
                corners_xy: corners,
                z: 0.0,
                height_m: 1.5,
            });
            rows.push(TrackRow {
                time_s: t,
                frame: k,
                camera: "cam1".into(),
                id: 3,
                class: RoadUserClass::Car,
                xyz: [c[0] + offset[0], c[1] + offset[1], 0.0],
                heading_rad: 0.0,
                size_m: [4.5, 1.8, 1.5],
                speed_mps: 10.0,
                corners_xy: corners.map(|p| [p[0] + offset[0], p[1] + offset[1]]),
                interpolated: false,
            });
            frames.push(FrameTruth {
                camera: 0,
                frame: k,
                time_s: t,
                shown: vec![(TrackId(7), true)],
            });
        }
        (Truth::new(&samples), rows, frames)
    }

    #[test]
    fn a_perfect_twin_scores_perfectly_and_an_offset_one_by_its_offset() {
        let (truth, rows, frames) = truth_and_rows([0.0, 0.0]);
        let a = evaluate(&rows, &truth, &frames, LeftOut::default(), 2.0);
        assert_eq!(a.mot.mota, 1.0);
        assert_eq!(a.mot.idf1, 1.0);
        assert_eq!(a.localization.len(), 1);
        assert!(a.localization[0].max_cm < 1e-9);
        assert!(a.dimensions[0].length_pct < 1e-9 && a.dimensions[0].height_pct < 1e-9);
        assert!(a.speed_kmh.rmse < 1e-9, "{:?}", a.speed_kmh);
        assert_eq!(a.speed_kmh.n, 3);

        // Moved by (0.3, 0.4) m: every vertex 50 cm off.
        let (truth, rows, frames) = truth_and_rows([0.3, 0.4]);
        let a = evaluate(&rows, &truth, &frames, LeftOut::default(), 2.0);
        assert_eq!(a.mot.mota, 1.0);
        let l = &a.localization[0];
        assert!(
            (l.mean_cm - 50.0).abs() < 1e-6 && (l.max_cm - 50.0).abs() < 1e-6,
            "{l:?}"
        );
        assert!(l.std_cm < 1e-6);
        assert!((a.mot.motp_m - 0.5).abs() < 1e-9);
    }
}
