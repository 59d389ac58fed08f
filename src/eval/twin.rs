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

use super::hota::{hota, Hota};
use super::mot::{evaluate_kept, remove_ignored, MotFrame, MotObject, MotSummary};
use super::truth::{frames_from_masks, FrameTruth, LeftOut, ObjectRule};
use super::{agreement, Agreement};
use crate::boxes::truth::{size, vertex_error_m, Truth};
use crate::domain::{RoadUserClass, TrackId};
use crate::formats::tracks_csv::TrackRow;
use crate::tracking::kinematics::{second_speeds, velocity, KMH_PER_MPS};
use std::collections::{BTreeMap, HashMap};

/// Per class: localization error, cm (Table 4).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Localization {
    /// The class.
    pub class: RoadUserClass,
    /// Matches measured.
    pub n: usize,
    /// Mean error, cm.
    pub mean_cm: f64,
    /// Largest error, cm.
    pub max_cm: f64,
    /// Standard deviation, cm.
    pub std_cm: f64,
}

/// Per class: mean relative dimension errors, % (Table 5).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Dimensions {
    /// The class.
    pub class: RoadUserClass,
    /// Road users measured.
    pub n: usize,
    /// Mean relative length error, %.
    pub length_pct: f64,
    /// Mean relative width error, %.
    pub width_pct: f64,
    /// Mean relative height error, %.
    pub height_pct: f64,
}

/// Detection per class (the paper's Fig. 18): each camera frame's objects against the tracks
/// there, after the tracking metrics' matching. `confusion[truth][estimate]` counts matches by
/// class ([`RoadUserClass::ALL`] order); `missed[truth]` the objects no track matched,
/// `false_positives[estimate]` the tracks that matched nothing.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct Detection {
    /// Matches by truth class (rows) and track class (columns), [`RoadUserClass::index`] order.
    pub confusion: [[usize; 6]; 6],
    /// Objects not matched, by class.
    pub missed: [usize; 6],
    /// Tracks matching no object, by class.
    pub false_positives: [usize; 6],
    /// Class-agnostic: matches / tracks and matches / objects.
    pub precision: f64,
    /// Matches over objects.
    pub recall: f64,
    /// Per class (NaN where the class has no estimates / no objects): a match counts for class
    /// c only when both sides say c.
    pub precision_by_class: [f64; 6],
    /// Recall per class.
    pub recall_by_class: [f64; 6],
}

/// Localization error of the matches whose truth lies `from_m..to_m` from the camera of the
/// frame (ground distance to the camera's centre).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct DistanceBin {
    /// Start of the bin, m from the camera.
    pub from_m: f64,
    /// End of the bin, m.
    pub to_m: f64,
    /// Matches in it.
    pub n: usize,
    /// Mean localization error, cm.
    pub mean_cm: f64,
    /// Its standard deviation, cm.
    pub std_cm: f64,
    /// Largest error, cm.
    pub max_cm: f64,
}

/// One match of an object and a track in a camera frame (for the plots).
#[derive(Clone, Debug, PartialEq)]
pub struct MatchRecord {
    /// Scene-clock time, s.
    pub time_s: f64,
    /// The camera's index.
    pub camera: usize,
    /// The truth's class.
    pub class: RoadUserClass,
    /// The truth's identity.
    pub truth_id: u64,
    /// The track's identity.
    pub track_id: u64,
    /// Localization error, cm.
    pub error_cm: f64,
    /// Ground distance from the camera, m.
    pub distance_m: f64,
}

/// Where the truth came from and how it was aligned with the twin.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct TruthInfo {
    /// The truth file.
    pub file: String,
    /// `roadtwin ground-truth CSV` (the bundle's layout) or `geo-trax table, clock origin ...`.
    pub format: String,
    /// How the objects were told from the "ignore" road users.
    pub visibility: String,
    /// Added to the truth's times to put them on the scene clock, s.
    pub time_offset_s: f64,
    /// When estimated: the window searched (+-, s) and the mean capped distance of the truth to
    /// the nearest track at no offset and at the estimate (m).
    pub offset_search: Option<OffsetSearch>,
    /// Road users whose heading the truth does not give (never moved in a table without
    /// headings): tracked, but left out of Tables 4 and 5.
    pub heading_unknown: usize,
    /// Road users whose size the truth leaves empty: the same.
    pub size_unknown: usize,
    /// Camera frames outside the truth's time span, not judged.
    pub frames_outside: usize,
}

/// The time-offset estimate's figures.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct OffsetSearch {
    /// The window searched, +- s.
    pub window_s: f64,
    /// The offset with the least cost.
    pub best_s: f64,
    /// Mean capped distance of the truth to the nearest track at no offset, m.
    pub cost_at_zero_m: f64,
    /// ... at the estimate, m.
    pub cost_at_estimate_m: f64,
    /// Whether `best_s` was applied: only when it brings the truth at least 1 cm and 2 %
    /// closer to the tracks than no offset does (a flat cost says the tracks cannot tell).
    pub applied: bool,
}

/// The static stage's checking points (the paper's Table 3), from `static/georegistration.json`.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct CheckPoints {
    /// The overall relative dimension error, %.
    pub overall_percent: f64,
    /// Per checking point, its relative error, %.
    pub points: Vec<(String, f64)>,
}

/// The paper's overall checking-point relative dimension error (Table 3), %.
pub const PAPER_TABLE3_OVERALL_PERCENT: f64 = 0.25;

/// Everything [`evaluate`] measures.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Accuracy {
    /// CLEAR MOT and identity metrics.
    pub mot: MotSummary,
    /// HOTA.
    pub hota: Hota,
    /// Detection per class.
    pub detection: Detection,
    /// Localization error per class (Table 4).
    pub localization: Vec<Localization>,
    /// Relative size errors per class (Table 5).
    pub dimensions: Vec<Dimensions>,
    /// 1-second speeds, km/h.
    pub speed_kmh: Agreement,
    /// Localization error against distance from the camera, 10 m bins.
    pub error_by_distance: Vec<DistanceBin>,
    /// Road users left out of the objects, and why.
    pub left_out: LeftOut,
    /// Camera frames judged.
    pub camera_frames: usize,
    /// The matching distance, m.
    pub max_distance_m: f64,
    /// Each matched road user's most-matched track: `(truth id, track id, frames matched)`.
    pub best_tracks: Vec<(u64, u64, usize)>,
    /// The truth and its alignment.
    pub truth: TruthInfo,
    /// The checking points (Table 3), when the static stage had them.
    pub check_points: Option<CheckPoints>,
    /// The frames the tracking metrics were computed on (for cross-checks with other tools).
    #[serde(skip)]
    pub frames: Vec<MotFrame>,
    /// Every match, for the plots.
    #[serde(skip)]
    pub matches: Vec<MatchRecord>,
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
/// The paper's Table 5 (relative length, width, height errors, %), by class.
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

    fn at(&self, t: f64) -> Vec<(u64, RoadUserClass, [[f64; 2]; 4])> {
        let mut out = Vec::new();
        for (id, rows) in &self.by_id {
            let k = rows.partition_point(|r| r.time_s < t - 1e-9);
            if k == rows.len() {
                continue;
            }
            if (rows[k].time_s - t).abs() < 1e-9 {
                out.push((*id, rows[k].class, rows[k].corners_xy));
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
            out.push((*id, a.class, c));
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

/// Why a bundle cannot be evaluated, or a file that failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum EvalError {
    /// A file that cannot be read.
    #[error(transparent)]
    Format(#[from] crate::formats::FormatError),
    /// A camera's calibration cannot be loaded.
    #[error(transparent)]
    Calibration(#[from] crate::calibration::LoadError),
    /// Something the evaluation needs is missing.
    #[error("{0}")]
    Missing(String),
}

/// How the truth's clock is put on the scene's.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum TimeOffset {
    /// Seconds added to the truth's times.
    Fixed(f64),
    /// Estimated within +-`window_s` ([`estimate_time_offset`]).
    Estimate {
        /// The window searched, s.
        window_s: f64,
    },
}

/// What [`evaluate_bundle`] evaluates against, and how.
#[derive(Clone, Debug)]
pub struct EvalOptions {
    /// A ground-truth file instead of the bundle's: the bundle's CSV layout or a geo-trax
    /// table (told apart by the header).
    pub gt: Option<std::path::PathBuf>,
    /// For a geo-trax table: the drone's timestamp at scene time 0 (`YYYY-MM-DD HH:MM:SS.fff`)
    /// [default: the table's first timestamp].
    pub clock_origin: Option<String>,
    /// How the truth's clock is put on the scene's.
    pub time_offset: TimeOffset,
    /// Object-track matching distance, m.
    pub max_distance_m: f64,
    /// The tracker's settings (its measurement range decides the objects).
    pub tracker: crate::tracking::TrackerOptions,
}

impl Default for EvalOptions {
    fn default() -> Self {
        EvalOptions {
            gt: None,
            clock_origin: None,
            time_offset: TimeOffset::Fixed(0.0),
            max_distance_m: 2.0,
            tracker: crate::tracking::TrackerOptions::default(),
        }
    }
}

/// [`evaluate_bundle`]'s result, with what the plots draw.
pub struct Evaluation {
    /// The accuracy table.
    pub accuracy: Accuracy,
    /// The truth on the scene clock (offset applied).
    pub truth: Truth,
    /// The twin's rows.
    pub rows: Vec<TrackRow>,
    /// Each camera's position on the ground, scene CRS.
    pub cameras_xy: Vec<[f64; 2]>,
}

/// A truth file's footprints, on the scene clock before any offset.
struct LoadedTruth {
    samples: Vec<crate::domain::FootprintSample>,
    format: String,
    /// Road users without a heading.
    heading_unknown: Vec<TrackId>,
    /// Road users without a size.
    size_unknown: Vec<TrackId>,
    /// The classes the file can hold (a geo-trax table has vehicles only).
    classes: Vec<RoadUserClass>,
}

fn read_truth(
    path: &std::path::Path,
    bundle: &crate::scene::SceneBundle,
    anchor_xy: [f64; 2],
    clock_origin: Option<&str>,
) -> Result<LoadedTruth, EvalError> {
    let text = crate::formats::read_text(path)?;
    let first = text.lines().next().unwrap_or("");
    if !crate::formats::geotrax::is_geotrax_header(first) {
        return Ok(LoadedTruth {
            samples: crate::formats::gt_tracks::parse(&text, path)?,
            format: "roadtwin ground-truth CSV".into(),
            heading_unknown: Vec::new(),
            size_unknown: Vec::new(),
            classes: RoadUserClass::ALL.to_vec(),
        });
    }
    let rows = crate::formats::geotrax::parse(&text, path)?;
    let cfg = &bundle.config;
    let frame = if cfg.crs == "local" {
        crate::static_stage::crs::WorldFrame::local(cfg.origin)
    } else {
        crate::static_stage::crs::WorldFrame::epsg(&cfg.crs, [anchor_xy[0], anchor_xy[1], 0.0])
    }
    .map_err(|e| EvalError::Missing(format!("the scene's CRS: {e}")))?;
    let mut xy = Vec::with_capacity(rows.len());
    for r in &rows {
        let p = frame
            .crs_from_geodetic(&crate::geometry::geodesy::Geodetic {
                lat_deg: r.lat_deg,
                lon_deg: r.lon_deg,
                h_m: 0.0,
            })
            .map_err(|e| EvalError::Missing(format!("{}: {e}", path.display())))?;
        xy.push([p[0], p[1]]);
    }
    let origin_s = match clock_origin {
        Some(o) => crate::formats::geotrax::parse_timestamp_s(o).ok_or_else(|| {
            EvalError::Missing(format!(
                "clock origin '{o}' is not YYYY-MM-DD HH:MM:SS[.fff]"
            ))
        })?,
        None => rows
            .iter()
            .map(|r| r.timestamp_s)
            .fold(f64::INFINITY, f64::min),
    };
    let u = super::uav::footprints(&rows, &xy, origin_s);
    Ok(LoadedTruth {
        samples: u.samples,
        format: format!(
            "geo-trax table, clock origin {}",
            crate::formats::geotrax::format_timestamp(origin_s)
        ),
        heading_unknown: u.heading_unknown,
        size_unknown: u.size_unknown,
        classes: crate::formats::geotrax::CLASSES.to_vec(),
    })
}

/// The offset (s, added to the truth's times) that brings the truth closest to the tracks:
/// over a grid of 10 ms within +-`window_s`, the mean distance of each road user present to
/// the nearest track at up to 300 of the scene's frame `times`, each distance capped at
/// `cap_m` (a road user no track follows adds the same at every offset), refined by a parabola
/// through the best grid point and its neighbours. Moving road users decide it: a clock `dt`
/// off moves a road user at speed `v` by `v dt` along its path. Where the best offset improves
/// the cost by less than 1 cm or 2 %, the tracks cannot tell and 0 is returned (the search's
/// figures still say what was found).
pub fn estimate_time_offset(
    rows: &[TrackRow],
    truth: &Truth,
    times: &[f64],
    window_s: f64,
    cap_m: f64,
) -> (f64, OffsetSearch) {
    let tracks = Tracks::new(rows);
    let step = (times.len() / 300).max(1);
    let at: Vec<(f64, Vec<[f64; 2]>)> = times
        .iter()
        .step_by(step)
        .map(|&t| (t, tracks.at(t).iter().map(|h| center(&h.2)).collect()))
        .collect();
    let ids: Vec<TrackId> = truth.ids().collect();
    let cost = |dt: f64| {
        let (mut sum, mut n) = (0.0, 0usize);
        for (t, hyps) in &at {
            for id in &ids {
                let Some(s) = truth.at(*id, t - dt) else {
                    continue;
                };
                let c = s.center_xy();
                let d = hyps
                    .iter()
                    .map(|h| (h[0] - c[0]).hypot(h[1] - c[1]))
                    .fold(cap_m, f64::min);
                sum += d;
                n += 1;
            }
        }
        if n > 0 {
            sum / n as f64
        } else {
            cap_m
        }
    };
    let k = (window_s / 0.01).round() as i64;
    let grid: Vec<(f64, f64)> = (-k..=k)
        .map(|i| {
            let dt = i as f64 * 0.01;
            (dt, cost(dt))
        })
        .collect();
    let best = (0..grid.len())
        .min_by(|a, b| grid[*a].1.total_cmp(&grid[*b].1))
        .unwrap_or(0);
    let mut dt = grid.get(best).map_or(0.0, |g| g.0);
    if best > 0 && best + 1 < grid.len() {
        let (a, b, c) = (grid[best - 1].1, grid[best].1, grid[best + 1].1);
        let den = a - 2.0 * b + c;
        if den > 1e-12 {
            dt += 0.01 * 0.5 * (a - c) / den;
        }
    }
    let (c0, c1) = (grid[k as usize].1, cost(dt));
    let applied = c0 - c1 >= 0.01 && c0 - c1 >= 0.02 * c0;
    (
        if applied { dt } else { 0.0 },
        OffsetSearch {
            window_s,
            best_s: dt,
            cost_at_zero_m: c0,
            cost_at_estimate_m: c1,
            applied,
        },
    )
}

/// Every camera's calibration, as the run saved it, and its position on the ground (scene CRS).
fn calibrations(
    bundle: &crate::scene::SceneBundle,
    root: &std::path::Path,
) -> Result<(Vec<crate::calibration::Calibration>, Vec<[f64; 2]>), EvalError> {
    let mut cals = Vec::new();
    let mut cameras_xy = Vec::new();
    for cam in &bundle.config.cameras {
        let cal =
            crate::calibration::load(bundle, root, &cam.name, &crate::calibration::Policy::Saved)?
                .calibration;
        let centre = cal.camera.center_in_world().coords + cal.world_offset;
        cameras_xy.push([centre.x, centre.y]);
        cals.push(cal);
    }
    Ok((cals, cameras_xy))
}

/// Each camera's clock as the run had it (first frame's time, rate, frames processed), and
/// every camera frame's time, in order.
fn camera_clocks(
    bundle: &crate::scene::SceneBundle,
    frames: &[u32],
) -> (Vec<(f64, f64, u32)>, Vec<f64>) {
    let clocks: Vec<(f64, f64, u32)> = bundle
        .config
        .cameras
        .iter()
        .enumerate()
        .map(|(c, cam)| {
            (
                cam.start_s,
                bundle.camera_fps(cam),
                frames.get(c).copied().unwrap_or(0),
            )
        })
        .collect();
    let mut times: Vec<f64> = clocks
        .iter()
        .flat_map(|&(t0, fps, n)| (0..n).map(move |f| t0 + f as f64 / fps))
        .collect();
    times.sort_by(f64::total_cmp);
    (clocks, times)
}

/// Every camera frame's truth ([`FrameTruth`]): from the simulator's exact masks when the
/// truth is the bundle's own and every camera has them, else by projecting the truth's boxes.
fn frame_truths(
    bundle: &crate::scene::SceneBundle,
    (cals, clocks): (&[crate::calibration::Calibration], &[(f64, f64, u32)]),
    truth: &Truth,
    use_masks: bool,
    opts: &EvalOptions,
) -> Result<(Vec<FrameTruth>, LeftOut), EvalError> {
    let mut all = Vec::new();
    let mut left_out = LeftOut::default();
    for (c, ((cam, cal), &clock)) in bundle
        .config
        .cameras
        .iter()
        .zip(cals)
        .zip(clocks)
        .enumerate()
    {
        if use_masks {
            let masks = cam.masks.as_ref().expect("checked");
            let anns = crate::formats::coco::read(&bundle.resolve(masks))?;
            all.extend(frames_from_masks(
                c,
                &anns,
                cal,
                truth,
                clock,
                &opts.tracker,
                &ObjectRule::default(),
                &mut left_out,
            ));
        } else {
            all.extend(super::uav::frames_from_projection(
                c,
                cal,
                truth,
                clock,
                &opts.tracker,
                &ObjectRule::default(),
                &mut left_out,
            ));
        }
    }
    Ok((all, left_out))
}

/// The offset that puts the truth on the scene clock (given, or estimated against the tracks
/// over the camera frames' `times`), applied to `samples`.
fn time_offset(
    opts: &EvalOptions,
    rows: &[TrackRow],
    samples: &mut [crate::domain::FootprintSample],
    times: &[f64],
) -> (f64, Option<OffsetSearch>) {
    let (offset, search) = match opts.time_offset {
        TimeOffset::Fixed(dt) => (dt, None),
        TimeOffset::Estimate { window_s } => {
            let (dt, s) = estimate_time_offset(
                rows,
                &Truth::new(samples),
                times,
                window_s,
                opts.max_distance_m,
            );
            (dt, Some(s))
        }
    };
    for s in samples.iter_mut() {
        s.time_s += offset;
    }
    (offset, search)
}

/// Keeps the camera frames within the truth's time span (a drone clip shorter than the video,
/// or starting later, judges only its own); returns how many were outside.
fn keep_within(all: &mut Vec<FrameTruth>, samples: &[crate::domain::FootprintSample]) -> usize {
    let (t_min, t_max) = samples
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), s| {
            (a.min(s.time_s), b.max(s.time_s))
        });
    let before = all.len();
    all.retain(|f| f.time_s >= t_min - 1e-6 && f.time_s <= t_max + 1e-6);
    before - all.len()
}

/// `<out>/tracks.csv` of a run against ground truth: the bundle's (`[ground_truth] tracks`) or
/// `opts.gt`, with each camera's calibration under `<root>/calib/<scene>/`. Who counts as an
/// object comes from each camera's exact masks (the simulator's: they carry the truth's
/// identities and visible fractions) when the truth is the bundle's own and every camera has
/// them, else from projecting the truth's boxes ([`super::uav::frames_from_projection`]).
/// `frames[c]`: how many frames of camera `c` the run processed. The static stage's checking
/// points come from `<out>/static/georegistration.json` when it has them.
pub fn evaluate_bundle(
    bundle: &crate::scene::SceneBundle,
    root: &std::path::Path,
    out: &std::path::Path,
    frames: &[u32],
    opts: &EvalOptions,
) -> Result<Evaluation, EvalError> {
    let cfg = &bundle.config;
    let tracks_path = out.join("tracks.csv");
    let rows_all = crate::formats::tracks_csv::read(&tracks_path)?;
    let (cals, cameras_xy) = calibrations(bundle, root)?;
    let bundle_gt = cfg
        .ground_truth
        .as_ref()
        .and_then(|g| g.tracks.as_ref())
        .map(|g| bundle.resolve(g));
    let gt_path = match (&opts.gt, &bundle_gt) {
        (Some(p), _) => p.clone(),
        (None, Some(p)) => p.clone(),
        (None, None) => {
            return Err(EvalError::Missing(
                "the scene has no [ground_truth] tracks: give one with --gt FILE".into(),
            ))
        }
    };
    let LoadedTruth {
        mut samples,
        format,
        heading_unknown,
        size_unknown,
        classes,
    } = read_truth(
        &gt_path,
        bundle,
        cameras_xy.first().copied().unwrap_or([0.0, 0.0]),
        opts.clock_origin.as_deref(),
    )?;
    // Tracks of classes the truth cannot hold (pedestrians against a vehicles-only table) are
    // not judged.
    let rows: Vec<TrackRow> = rows_all
        .into_iter()
        .filter(|r| classes.contains(&r.class))
        .collect();
    let (clocks, times) = camera_clocks(bundle, frames);
    let (offset, search) = time_offset(opts, &rows, &mut samples, &times);
    let truth = Truth::new(&samples);
    let same_as_bundle = bundle_gt
        .as_ref()
        .is_some_and(|b| std::fs::canonicalize(b).ok() == std::fs::canonicalize(&gt_path).ok());
    let use_masks = same_as_bundle && cfg.cameras.iter().all(|c| c.masks.is_some());
    let (mut all, left_out) = frame_truths(bundle, (&cals, &clocks), &truth, use_masks, opts)?;
    all.sort_by(|a, b| a.time_s.total_cmp(&b.time_s));
    let frames_outside = keep_within(&mut all, &samples);
    let objects = all
        .iter()
        .map(|f| f.shown.iter().filter(|s| s.1).count())
        .sum::<usize>();
    if objects == 0 {
        return Err(EvalError::Missing(format!(
            "none of the {} road users of {} is ever an object in a camera frame of the run ({} frames judged, {} outside the truth's time span): is it this scene's truth, in its CRS ({}), on its clock?",
            truth.ids().count(),
            gt_path.display(),
            all.len(),
            frames_outside,
            cfg.crs
        )));
    }
    let mut acc = evaluate(
        &rows,
        &truth,
        &all,
        left_out,
        opts.max_distance_m,
        &cameras_xy,
        &[heading_unknown.as_slice(), size_unknown.as_slice()].concat(),
    );
    acc.truth = TruthInfo {
        file: gt_path.display().to_string(),
        format,
        visibility: if use_masks {
            "the simulator's exact masks".into()
        } else {
            "the truth's boxes projected into each camera".into()
        },
        time_offset_s: offset,
        offset_search: search,
        heading_unknown: heading_unknown.len(),
        size_unknown: size_unknown.len(),
        frames_outside,
    };
    acc.check_points = read_check_points(&out.join("static/georegistration.json"));
    Ok(Evaluation {
        accuracy: acc,
        truth,
        rows,
        cameras_xy,
    })
}

/// The checking points of a `georegistration.json`, where it has them.
fn read_check_points(path: &std::path::Path) -> Option<CheckPoints> {
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(path).ok()?).ok()?;
    let c = v.get("check_points")?;
    Some(CheckPoints {
        overall_percent: c.get("overall_relative_error_percent")?.as_f64()?,
        points: c
            .get("points")?
            .as_array()?
            .iter()
            .filter_map(|p| {
                Some((
                    p.get("name")?.as_str()?.to_string(),
                    p.get("relative_error_percent")?.as_f64()?,
                ))
            })
            .collect(),
    })
}

/// A frame's hypotheses: each track's id, class and footprint corners.
type Hyps = Vec<(u64, RoadUserClass, [[f64; 2]; 4])>;

/// Each camera frame as CLEAR MOT sees it (the truth's road users, "ignore" where the frame does
/// not count them, and the tracks' footprint centres), with the tracks at that time.
fn mot_frames_of(
    frames: &[FrameTruth],
    truth: &Truth,
    tracks: &Tracks,
) -> (Vec<MotFrame>, Vec<Hyps>) {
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
                .map(|(id, _, c)| MotObject {
                    id: *id,
                    xy: center(c),
                    ignore: false,
                })
                .collect(),
        });
        hyps_at.push(hyps);
    }
    (mot_frames, hyps_at)
}

/// What the matches give: per class the localization errors, per road user its tracks by
/// frames matched, the detection counts and every match's record.
struct PerMatch {
    loc: BTreeMap<usize, Vec<f64>>,
    pairs: HashMap<u64, HashMap<u64, usize>>,
    det: Detection,
    records: Vec<MatchRecord>,
}

/// Localization and detection per match, over every frame's matches.
fn per_match(
    frames: &[FrameTruth],
    matches: &[Vec<(u64, u64)>],
    hyps_at: &[Hyps],
    kept: &[MotFrame],
    truth: &Truth,
    cameras_xy: &[[f64; 2]],
    no_corners: &[TrackId],
) -> PerMatch {
    let mut loc: BTreeMap<usize, Vec<f64>> = BTreeMap::new();
    let mut pairs: HashMap<u64, HashMap<u64, usize>> = HashMap::new();
    let mut det = Detection::default();
    let mut records = Vec::new();
    for (((f, m), hyps), k) in frames.iter().zip(matches).zip(hyps_at).zip(kept) {
        let class_of_hyp = |h: u64| {
            hyps.iter()
                .find(|x| x.0 == h)
                .map_or(RoadUserClass::Car, |x| x.1)
        };
        for g in &k.gt {
            if !m.iter().any(|p| p.0 == g.id) {
                if let Some(s) = truth.at(TrackId(g.id as u32), f.time_s) {
                    det.missed[s.class.index()] += 1;
                }
            }
        }
        for h in &k.hyp {
            if !m.iter().any(|p| p.1 == h.id) {
                det.false_positives[class_of_hyp(h.id).index()] += 1;
            }
        }
        for (g, h) in m {
            let (Some(s), Some((_, hc, c))) = (
                truth.at(TrackId(*g as u32), f.time_s),
                hyps.iter().find(|(id, _, _)| id == h),
            ) else {
                continue;
            };
            det.confusion[s.class.index()][hc.index()] += 1;
            if no_corners.contains(&s.id) {
                continue;
            }
            let ours: [[f64; 3]; 4] = std::array::from_fn(|i| [c[i][0], c[i][1], 0.0]);
            let error_cm = vertex_error_m(&ours, &s) * 100.0;
            let sc = s.center_xy();
            let cam = cameras_xy.get(f.camera).copied().unwrap_or(sc);
            records.push(MatchRecord {
                time_s: f.time_s,
                camera: f.camera,
                class: s.class,
                truth_id: *g,
                track_id: *h,
                error_cm,
                distance_m: ((sc[0] - cam[0]).powi(2) + (sc[1] - cam[1]).powi(2)).sqrt(),
            });
            loc.entry(s.class.index()).or_default().push(error_cm);
            *pairs.entry(*g).or_default().entry(*h).or_default() += 1;
        }
    }
    PerMatch {
        loc,
        pairs,
        det,
        records,
    }
}

/// Per road user, from its most-matched track: the relative size errors and the 1-second speeds.
struct PerRoadUser {
    /// Relative length, width, height errors, %, by class index.
    dims: BTreeMap<usize, Vec<[f64; 3]>>,
    /// (estimated, true) 1-second speeds, km/h.
    speeds: Vec<(f64, f64)>,
    /// (road user, its most-matched track, frames matched).
    best_tracks: Vec<(u64, u64, usize)>,
}

/// [`PerRoadUser`] over the road users that were matched.
fn per_road_user(
    pairs: &HashMap<u64, HashMap<u64, usize>>,
    tracks: &Tracks,
    truth: &Truth,
    no_corners: &[TrackId],
) -> PerRoadUser {
    let mut dims: BTreeMap<usize, Vec<[f64; 3]>> = BTreeMap::new();
    let mut speeds = Vec::new();
    let mut gts: Vec<&u64> = pairs.keys().collect();
    gts.sort();
    let mut best_tracks = Vec::new();
    for g in gts {
        let Some((h, n)) = pairs[g]
            .iter()
            .max_by_key(|(h, n)| (**n, std::cmp::Reverse(**h)))
        else {
            continue;
        };
        best_tracks.push((*g, *h, *n));
        let id = TrackId(*g as u32);
        if no_corners.contains(&id) {
            continue;
        }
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
        // (signed along the second's direction of travel) against the road user's path length
        // over that second.
        let samples: Vec<_> = rows
            .iter()
            .map(|r| (r.time_s, velocity(r.speed_mps, r.heading_rad)))
            .collect();
        for s in second_speeds(&samples) {
            if let Some(len) = truth.path_length_m(id, s.start_s, s.start_s + 1.0) {
                speeds.push((s.speed_kmh(), KMH_PER_MPS * len));
            }
        }
    }
    PerRoadUser {
        dims,
        speeds,
        best_tracks,
    }
}

/// Evaluates `rows` (a `tracks.csv`) against `truth` over `frames`; `cameras_xy[c]`: camera
/// `c`'s centre on the ground (scene CRS), for the error against distance; `no_corners`: road
/// users whose truth has no heading or no size (tracked, but out of the localization and
/// dimension errors).
pub fn evaluate(
    rows: &[TrackRow],
    truth: &Truth,
    frames: &[FrameTruth],
    left_out: LeftOut,
    max_distance_m: f64,
    cameras_xy: &[[f64; 2]],
    no_corners: &[TrackId],
) -> Accuracy {
    let tracks = Tracks::new(rows);
    let (mot_frames, hyps_at) = mot_frames_of(frames, truth, &tracks);
    let kept = remove_ignored(&mot_frames, max_distance_m);
    let (mot, matches) = evaluate_kept(&kept, max_distance_m);
    let hota = hota(&kept, max_distance_m);
    let PerMatch {
        loc,
        pairs,
        mut det,
        records,
    } = per_match(
        frames, &matches, &hyps_at, &kept, truth, cameras_xy, no_corners,
    );
    det.finish(mot.matches, mot.hypotheses, mot.objects);
    let localization = loc
        .into_iter()
        .map(|(k, v)| {
            let (mean_cm, std_cm, max_cm) = stats(&v);
            Localization {
                class: RoadUserClass::ALL[k],
                n: v.len(),
                mean_cm,
                max_cm,
                std_cm,
            }
        })
        .collect();
    let PerRoadUser {
        dims,
        speeds,
        best_tracks,
    } = per_road_user(&pairs, &tracks, truth, no_corners);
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
        hota,
        detection: det,
        localization,
        dimensions,
        speed_kmh: agreement(&speeds),
        error_by_distance: distance_bins(&records, 10.0),
        left_out,
        camera_frames: frames.len(),
        max_distance_m,
        best_tracks,
        truth: TruthInfo::default(),
        check_points: None,
        frames: mot_frames,
        matches: records,
    }
}

/// `x` to one decimal, or `-` for NaN (a figure that does not exist).
fn or_dash(x: f64) -> String {
    if x.is_nan() {
        "-".to_string()
    } else {
        format!("{x:.1}")
    }
}

/// Mean, standard deviation and maximum of `v`.
fn stats(v: &[f64]) -> (f64, f64, f64) {
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    let std = (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n).sqrt();
    (mean, std, v.iter().cloned().fold(0.0, f64::max))
}

fn distance_bins(records: &[MatchRecord], width_m: f64) -> Vec<DistanceBin> {
    let mut bins: BTreeMap<usize, Vec<f64>> = BTreeMap::new();
    for r in records {
        bins.entry((r.distance_m / width_m).floor() as usize)
            .or_default()
            .push(r.error_cm);
    }
    bins.into_iter()
        .map(|(k, v)| {
            let (mean_cm, std_cm, max_cm) = stats(&v);
            DistanceBin {
                from_m: k as f64 * width_m,
                to_m: (k + 1) as f64 * width_m,
                n: v.len(),
                mean_cm,
                std_cm,
                max_cm,
            }
        })
        .collect()
}

impl Detection {
    fn finish(&mut self, matches: usize, hypotheses: usize, objects: usize) {
        let ratio = |a: usize, b: usize| if b > 0 { a as f64 / b as f64 } else { f64::NAN };
        self.precision = ratio(matches, hypotheses);
        self.recall = ratio(matches, objects);
        for c in 0..6 {
            let tp = self.confusion[c][c];
            let truths: usize = self.confusion[c].iter().sum::<usize>() + self.missed[c];
            let estimates: usize =
                (0..6).map(|t| self.confusion[t][c]).sum::<usize>() + self.false_positives[c];
            self.recall_by_class[c] = ratio(tp, truths);
            self.precision_by_class[c] = ratio(tp, estimates);
        }
    }
}

impl Accuracy {
    /// The headline table: tracking, detection, speeds, then the paper's Tables 4 and 5 beside
    /// its figures, the error against distance and the checking points (Table 3).
    pub fn to_text(&self) -> String {
        let mut s = String::new();
        self.write_truth(&mut s);
        self.write_headline(&mut s);
        self.write_confusion(&mut s);
        self.write_paper_tables(&mut s);
        self.write_by_distance(&mut s);
        s
    }

    /// Where the truth came from and how it was aligned.
    fn write_truth(&self, s: &mut String) {
        use std::fmt::Write;
        let t = &self.truth;
        if !t.file.is_empty() {
            let _ = writeln!(
                s,
                "Truth: {} ({}); objects by {}; truth times shifted by {:+.3} s{}{}{}.",
                t.file,
                t.format,
                t.visibility,
                t.time_offset_s,
                match &t.offset_search {
                    Some(o) if o.applied => format!(
                        " (estimated within +-{} s: mean distance to the nearest track {:.2} m at 0, {:.2} m at the estimate)",
                        o.window_s, o.cost_at_zero_m, o.cost_at_estimate_m
                    ),
                    Some(o) => format!(
                        " (the estimate within +-{} s, {:+.3} s, was not applied: it brings the truth only from {:.3} m to {:.3} m of the nearest track, too little to tell)",
                        o.window_s, o.best_s, o.cost_at_zero_m, o.cost_at_estimate_m
                    ),
                    None => String::new(),
                },
                if t.heading_unknown + t.size_unknown > 0 {
                    format!(
                        "; left out of Tables 4 and 5: {} road users that never move (the truth has no heading), {} without a size in the truth",
                        t.heading_unknown, t.size_unknown
                    )
                } else {
                    String::new()
                },
                if t.frames_outside > 0 {
                    format!(
                        "; {} camera frames outside the truth's time span not judged",
                        t.frames_outside
                    )
                } else {
                    String::new()
                }
            );
        }
    }

    /// The objects, then tracking, detection and speeds in a line each.
    fn write_headline(&self, s: &mut String) {
        use std::fmt::Write;
        let m = &self.mot;
        let lo = &self.left_out;
        let _ = writeln!(
            s,
            "Accuracy against the ground truth over {} camera frames (objects: road users mostly visible, not truncated, within the tracker's range; left out: {} hidden, {} truncated, {} small, {} out of range, {} not in that camera's view; matched within {} m):",
            self.camera_frames, lo.hidden, lo.truncated, lo.small, lo.out_of_range, lo.not_shown, self.max_distance_m
        );
        let _ = writeln!(
            s,
            "  tracking: MOTA {:.1} %, IDF1 {:.1} %, HOTA {:.1} % (DetA {:.1} %, AssA {:.1} %, LocA {:.1} %), {} identity switches over {} road users, {} mostly tracked / {} mostly lost, MOTP {:.2} m",
            100.0 * m.mota,
            100.0 * m.idf1,
            100.0 * self.hota.hota,
            100.0 * self.hota.deta,
            100.0 * self.hota.assa,
            100.0 * self.hota.loca,
            m.id_switches,
            m.gt_ids,
            m.mostly_tracked,
            m.mostly_lost,
            m.motp_m
        );
        let d = &self.detection;
        let _ = writeln!(
            s,
            "  detection: precision {:.1} %, recall {:.1} % ({} matches, {} false positives, {} misses)",
            100.0 * d.precision,
            100.0 * d.recall,
            m.matches,
            m.false_positives,
            m.misses
        );
        let sp = &self.speed_kmh;
        let _ = writeln!(
            s,
            "  speed (1-second samples, Chen et al.): RMSE {:.2} km/h, MAE {:.2} km/h, r {:.3} over {} samples",
            sp.rmse, sp.mae, sp.pearson_r, sp.n
        );
    }

    /// Detection by class (Fig. 18): the confusion matrix, misses, precision and recall.
    fn write_confusion(&self, s: &mut String) {
        use std::fmt::Write;
        let d = &self.detection;
        let _ = writeln!(
            s,
            "  detection by class (Fig. 18): rows the truth, columns the twin's class"
        );
        let _ = write!(s, "  {:<14}", "");
        for c in RoadUserClass::ALL {
            let _ = write!(s, " {:>12}", c.name());
        }
        let _ = writeln!(s, " {:>8} {:>9} {:>7}", "missed", "precision", "recall");
        let pct = |x: f64| or_dash(100.0 * x);
        for (r, c) in RoadUserClass::ALL.iter().enumerate() {
            // A class with neither objects nor estimates.
            if d.recall_by_class[r].is_nan() && d.precision_by_class[r].is_nan() {
                continue;
            }
            let _ = write!(s, "  {:<14}", c.name());
            for k in 0..6 {
                let _ = write!(s, " {:>12}", d.confusion[r][k]);
            }
            let _ = writeln!(
                s,
                " {:>8} {:>9} {:>7}",
                d.missed[r],
                pct(d.precision_by_class[r]),
                pct(d.recall_by_class[r])
            );
        }
        let _ = write!(s, "  {:<14}", "false positive");
        for k in 0..6 {
            let _ = write!(s, " {:>12}", d.false_positives[k]);
        }
        let _ = writeln!(s);
    }

    /// The paper's Tables 4 and 5 beside this twin's figures.
    fn write_paper_tables(&self, s: &mut String) {
        use std::fmt::Write;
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
            // The paper has no heights for two-wheelers, a UAV table none at all.
            let (ph, our_h) = (or_dash(p[2]), or_dash(d.height_pct));
            let _ = writeln!(
                s,
                "  {:<14} {:>7} {:>7.1} {:>7.1} {:>7}   {:>7.1} {:>7.1} {:>7}",
                d.class.name(),
                d.n,
                d.length_pct,
                d.width_pct,
                our_h,
                p[0],
                p[1],
                ph
            );
        }
    }

    /// The error against the distance from the camera, and the checking points (Table 3).
    fn write_by_distance(&self, s: &mut String) {
        use std::fmt::Write;
        let _ = writeln!(
            s,
            "  localization error against ground distance from the camera, cm"
        );
        let _ = writeln!(
            s,
            "  {:<14} {:>7} {:>7} {:>7} {:>7}",
            "distance, m", "n", "mean", "std", "max"
        );
        for b in &self.error_by_distance {
            let _ = writeln!(
                s,
                "  {:<14} {:>7} {:>7.1} {:>7.1} {:>7.1}",
                format!("{:.0}-{:.0}", b.from_m, b.to_m),
                b.n,
                b.mean_cm,
                b.std_cm,
                b.max_cm
            );
        }
        if let Some(cp) = &self.check_points {
            let _ = writeln!(
                s,
                "  checking points, relative dimension error (Table 3): {:.3} % overall (Lu & Dai 2023: {:.2} %); {}",
                cp.overall_percent,
                PAPER_TABLE3_OVERALL_PERCENT,
                cp.points
                    .iter()
                    .map(|(n, e)| format!("{n} {e:.3} %"))
                    .collect::<Vec<_>>()
                    .join(", ")
            );
        }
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
        let a = evaluate(
            &rows,
            &truth,
            &frames,
            LeftOut::default(),
            2.0,
            &[[0.0, 5.0]],
            &[],
        );
        assert_eq!(a.mot.mota, 1.0);
        assert_eq!(a.mot.idf1, 1.0);
        assert_eq!(a.localization.len(), 1);
        assert!(a.localization[0].max_cm < 1e-9);
        assert!(a.dimensions[0].length_pct < 1e-9 && a.dimensions[0].height_pct < 1e-9);
        assert!(a.speed_kmh.rmse < 1e-9, "{:?}", a.speed_kmh);
        assert_eq!(a.speed_kmh.n, 3);
        assert!((a.hota.hota - 1.0).abs() < 1e-12, "{:?}", a.hota);
        assert_eq!((a.detection.precision, a.detection.recall), (1.0, 1.0));
        assert_eq!(a.detection.confusion[0][0], 31);
        assert_eq!(a.detection.recall_by_class[0], 1.0);
        // The car passes the camera at (0, 5), 0 to 30 m away: the bins 0-10, 10-20, 20-30 and
        // 30-40 (the last sample, at 30 m), all of zero error.
        assert_eq!(a.error_by_distance.len(), 4);
        assert_eq!(a.error_by_distance.iter().map(|b| b.n).sum::<usize>(), 31);
        assert!(a.error_by_distance.iter().all(|b| b.max_cm < 1e-9));

        // Moved by (0.3, 0.4) m: every vertex 50 cm off.
        let (truth, rows, frames) = truth_and_rows([0.3, 0.4]);
        let a = evaluate(
            &rows,
            &truth,
            &frames,
            LeftOut::default(),
            2.0,
            &[[0.0, 5.0]],
            &[],
        );
        assert_eq!(a.mot.mota, 1.0);
        let l = &a.localization[0];
        assert!(
            (l.mean_cm - 50.0).abs() < 1e-6 && (l.max_cm - 50.0).abs() < 1e-6,
            "{l:?}"
        );
        assert!(l.std_cm < 1e-6);
        assert!(a
            .error_by_distance
            .iter()
            .all(|b| (b.mean_cm - 50.0).abs() < 1e-6));
        assert!((a.mot.motp_m - 0.5).abs() < 1e-9);
    }

    #[test]
    fn a_known_clock_offset_is_recovered() {
        // The truth's clock runs 0.23 s early: the track at scene time t is where the truth
        // says the car is at t - 0.23 (2.3 m behind at 10 m/s), so +0.23 s must be added to
        // the truth's times.
        let (truth, mut rows, _) = truth_and_rows([0.0, 0.0]);
        for r in &mut rows {
            let dx = -10.0 * 0.23;
            r.xyz[0] += dx;
            for c in &mut r.corners_xy {
                c[0] += dx;
            }
        }
        let times: Vec<f64> = rows.iter().map(|r| r.time_s).collect();
        let (dt, search) = estimate_time_offset(&rows, &truth, &times, 1.0, 2.0);
        assert!((dt - 0.23).abs() < 2e-3, "{dt}");
        assert!(
            search.cost_at_estimate_m < 0.01 && search.cost_at_zero_m >= 2.0,
            "{search:?}"
        );
    }
}
