//! Tracking on simulated scenes (both presets, three seeds, 6 s at 15 fps, default noise),
//! measured against issue 7's targets (printed; the assertions are regression floors until the
//! targets are met): masks are the
//! simulator's exact ones (standing in for a segmentation model), boxes from the box stage
//! with the tracker's headings, the GCP calibration and the static stage's height field; the
//! two cameras overlap and are fused into one set of identities.
//!
//! Evaluated per camera frame (MOTChallenge's multi-camera way: each camera a sequence, one
//! set of identities), the objects chosen as `roadtwin eval` chooses them
//! ([`roadtwin::eval::truth::frames_from_masks`] with its default rule): the road users whose
//! mask in that frame shows at least half of them (the box stage fits whole silhouettes; the
//! paper measures "mostly visible" road users), not cut by the image's border, 200 px, within
//! the camera's measurement range (the tracker's `max_position_sigma_m`, about 58 m along the
//! view here); every other road user of the scene is an "ignore" object there (neither
//! required nor counted against the tracker). The hypotheses are all trajectories at the
//! frame's time (interpolated between their points, which interleave the cameras'). A track
//! matches a road user within 2 m (nuScenes' centre-distance threshold) of its footprint
//! centre. Each scene's line is followed by where its misses and false positives come from,
//! and by the 1-second speeds' error per second of their trajectory (the first, of tracks there
//! from the scene's start or begun later; those between; the last), with each part's share of
//! the squared error: on seeds 1-3 the trajectories' first and last seconds hold 85 % of it
//! (RMSE 0.56, 1.01 and 0.61 km/h against 0.25 between). Before it, the box stage's count of
//! boxes and of those whose heading it searched (its costly step).
//! The site's structures (the static stage's cloud above the ground) cut silhouettes as nearer
//! road users do ([`roadtwin::boxes::scenery`]).
//!
//!     cargo test --release --test tracking -- --nocapture
//!
//! For a look at one scene: `ROADTWIN_TRACKING_ONLY=highway:1` runs that one (and asserts
//! nothing), `ROADTWIN_TRACKING_DEBUG=1` prints every miss (with its box's heading and the
//! truth's), far false positive, identity switch and trajectory with the road users that fed
//! it, the points around each 1-second speed more than 2 km/h off with the detections
//! their track took, and the trajectories that hold most of the speeds' squared error with
//! each of their 1-second samples' errors (km/h); `ROADTWIN_NO_SCENERY=1` leaves the
//! structures out. The tracker's settings were tuned on seeds 1-3:
//! `ROADTWIN_TRACKING_HELD_OUT=1` runs seeds 4-6 instead (and asserts nothing), the figures
//! to expect on scenes it was not tuned on.
#![allow(clippy::unwrap_used)] // tests and benchmarks may panic on a failed step

mod common;

use roadtwin::boxes::truth::{heading, Truth};
use roadtwin::boxes::{BoxOptions, GroundHeight, Scenery};
use roadtwin::domain::TrackId;
use roadtwin::dynamic::{detection_of, run, CameraFeed};
use roadtwin::eval::mot::{evaluate_with_matches, MotFrame, MotObject, MotSummary};
use roadtwin::eval::truth::{frames_from_masks, LeftOut, ObjectRule};
use roadtwin::eval::{agreement, Agreement};
use roadtwin::formats::coco;
use roadtwin::masks::files::CocoSource;
use roadtwin::masks::ClassMap;
use roadtwin::sim::Preset;
use roadtwin::tracking::kinematics::{one_second_speeds, Smoothing, Trajectory};
use roadtwin::tracking::{largest_sigma_m, DetectionQuality, TrackerOptions};
use std::collections::HashMap;

const MAX_DISTANCE_M: f64 = 2.0;

struct SceneResult {
    name: String,
    /// Evaluation frames and the camera of each.
    frames: Vec<MotFrame>,
    cameras: Vec<usize>,
    trajectories: Vec<Trajectory>,
    truth: Truth,
    /// Per evaluation frame: (camera, frame).
    keys: Vec<(usize, u32)>,
    /// Per (camera, frame, road user): what the box stage and the tracker made of its instance.
    instances: HashMap<(usize, u32, u64), InstanceRecord>,
}

/// One road user's instance in one camera frame, for [`error_breakdown`].
struct InstanceRecord {
    /// Footprint centre of its box, world (`None`: no box).
    center_xy: Option<[f64; 2]>,
    /// Whether the tracker took it, and the track's identity (`None`: tentative).
    assigned: bool,
    track: Option<u32>,
    /// Partly hidden or truncated beyond the tracker's `max_partial_sigma_m`.
    beyond_partial_range: bool,
    /// The box's flags and contact, for ROADTWIN_TRACKING_DEBUG.
    what: String,
}

fn run_scene(preset: Preset, seed: u64, duration_s: f64, fps: f64) -> SceneResult {
    let sim = common::Simulated::accuracy_scene("tracking", preset, seed, duration_s, fps);
    let (scene, bundle, cals) = (&sim.scene, &sim.bundle, &sim.cals);
    let truth = &sim.truth;
    let field = |x: f64, y: f64| sim.static_result.ground_height_in_crs(x, y);

    let topts = TrackerOptions::default();
    let structures = sim
        .static_result
        .structure_points_in_crs(roadtwin::boxes::scenery::MIN_HEIGHT_M);
    let scenery: Vec<Scenery> = cals
        .iter()
        .map(|c| Scenery::from_points_in_crs(&c.calibration, &structures))
        .collect();
    let use_scenery = std::env::var_os("ROADTWIN_NO_SCENERY").is_none();
    let mut feeds = Vec::new();
    let mut gt_frames: Vec<(usize, u32, f64, Vec<MotObject>)> = Vec::new();
    let mut left_out = LeftOut::default();
    for (ci, cam) in bundle.config.cameras.iter().enumerate() {
        let masks = bundle.resolve(cam.masks.as_ref().unwrap());
        let fps = cam.fps.unwrap();
        let frame_count = scene.cameras[ci].frame_count;
        let cal = &cals[ci].calibration;
        // Ground truth of each frame from the masks file, by the evaluation's rule (at least
        // half visible, not truncated, 200 px, within the tracker's range).
        let anns = coco::read(&masks).unwrap();
        let frames = frames_from_masks(
            ci,
            &anns,
            cal,
            truth,
            (cam.start_s, fps, frame_count),
            &topts,
            &ObjectRule::default(),
            &mut left_out,
        );
        for ft in frames {
            let t = ft.time_s;
            let mut objs: Vec<MotObject> = ft
                .shown
                .iter()
                .filter_map(|&(id, ok)| {
                    Some(MotObject {
                        id: id.0 as u64,
                        xy: truth.at(id, t)?.center_xy(),
                        ignore: !ok,
                    })
                })
                .collect();
            // Every other road user is an "ignore" object in this camera's frame: a track of
            // one that this camera does not see (hidden, or in the other camera's view only)
            // is not a false positive here.
            for id in truth.ids() {
                if ft.shown.iter().any(|s| s.0 == id) {
                    continue;
                }
                if let Some(s) = truth.at(id, t) {
                    objs.push(MotObject {
                        id: id.0 as u64,
                        xy: s.center_xy(),
                        ignore: true,
                    });
                }
            }
            gt_frames.push((ci, ft.frame, t, objs));
        }
        feeds.push(CameraFeed {
            calibration: cal,
            scenery: use_scenery.then_some(&scenery[ci]),
            start_s: cam.start_s,
            fps,
            frame_count,
            source: Box::new(CocoSource::open(&masks, ClassMap::default()).unwrap()),
        });
    }
    println!(
        "  left out of the objects (camera frames): {} hidden, {} truncated, {} small, {} out of range",
        left_out.hidden, left_out.truncated, left_out.small, left_out.out_of_range
    );
    let mut instances = HashMap::new();
    // Boxes fitted, and how many of them had their heading searched (the box stage's costly
    // step, 1.7-2.0 ms a box: `cargo bench --bench boxes`).
    let (mut fitted, mut searched) = (0usize, 0usize);
    let box_options = BoxOptions::default();
    let trajectories = run(
        feeds,
        GroundHeight::Field(&field),
        box_options.clone(),
        topts.clone(),
        Smoothing::Rts,
        &mut |o| {
            let cal = &cals[o.camera].calibration;
            for b in o.boxes.iter().flatten() {
                fitted += 1;
                searched += b.heading_searched as usize;
            }
            for (i, b) in o.boxes.iter().enumerate() {
                let Some(id) = o.source_ids[i] else { continue };
                let assignment = o.assignments.iter().find(|a| a.instance == i);
                let det = b.as_ref().ok().map(|b| detection_of(b, cal, i, &topts));
                instances.insert(
                    (o.camera, o.frame, id.0 as u64),
                    InstanceRecord {
                        center_xy: det.as_ref().map(|d| [d.center_xy.x, d.center_xy.y]),
                        assigned: assignment.is_some(),
                        track: assignment.and_then(|a| a.track).map(|t| t.0),
                        beyond_partial_range: det.as_ref().is_some_and(|d| {
                            d.quality != DetectionQuality::Clean
                                && largest_sigma_m(&d.position_cov) > topts.max_partial_sigma_m
                        }),
                        what: match b {
                            Ok(b) => format!(
                                "{:?} {:.1}x{:.1}x{:.1} {:?} hidden {} sigma {:.2} heading {:.0} deg (truth {:.0})",
                                b.class,
                                b.ground_box.length_m,
                                b.ground_box.width_m,
                                b.ground_box.height_m,
                                b.flags,
                                b.ground_contact_hidden,
                                det.as_ref()
                                    .map_or(0.0, |d| largest_sigma_m(&d.position_cov)),
                                b.ground_box.heading_rad.to_degrees(),
                                truth
                                    .at(id, o.time_s)
                                    .map_or(f64::NAN, |t| heading(&t).to_degrees())
                            ),
                            Err(e) => e.to_string(),
                        },
                    },
                );
            }
        },
    )
    .unwrap();
    println!(
        "  box stage: {fitted} boxes, {searched} with their heading searched ({:.1} %)",
        100.0 * searched as f64 / fitted.max(1) as f64
    );
    // Hypotheses of a camera frame: every trajectory at its time.
    let mut hyp: HashMap<(usize, u32), Vec<MotObject>> = HashMap::new();
    for (c, f, t, _) in &gt_frames {
        let v = hyp.entry((*c, *f)).or_default();
        for tr in &trajectories {
            if let Some(p) = tr.center_at(*t) {
                v.push(MotObject {
                    id: tr.id.0 as u64,
                    xy: [p.x, p.y],
                    ignore: false,
                });
            }
        }
    }
    gt_frames.sort_by(|a, b| a.2.total_cmp(&b.2));
    let keys = gt_frames.iter().map(|g| (g.0, g.1)).collect();
    let cameras = gt_frames.iter().map(|g| g.0).collect();
    let frames = gt_frames
        .into_iter()
        .map(|(c, f, _, gt)| MotFrame {
            gt,
            hyp: hyp.remove(&(c, f)).unwrap_or_default(),
        })
        .collect();
    SceneResult {
        name: format!("{} seed {seed}", preset.name()),
        frames,
        cameras,
        trajectories,
        truth: sim.truth.clone(),
        keys,
        instances,
    }
}

fn distance(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// Where the misses and false positives of a scene come from: each miss by what became of its
/// instance (no box; a box more than 2 m off; a partial view beyond the tracker's range for
/// them; a good box no confirmed track took; taken by a confirmed track that is elsewhere in
/// the output: merged away, smoothed off or matched to another road user), each false
/// positive by its distance to the nearest road user (within 2 m: a second track on one).
fn error_breakdown(r: &SceneResult, matches: &[Vec<(u64, u64)>]) -> String {
    let kept = roadtwin::eval::mot::remove_ignored(&r.frames, MAX_DISTANCE_M);
    let debug = std::env::var_os("ROADTWIN_TRACKING_DEBUG").is_some();
    let mut misses = [0usize; 5];
    let mut fps = [0usize; 3];
    for (k, f) in kept.iter().enumerate() {
        let (camera, frame) = r.keys[k];
        for g in
            f.gt.iter()
                .filter(|g| !matches[k].iter().any(|m| m.0 == g.id))
        {
            let cause = match r.instances.get(&(camera, frame, g.id)) {
                None => 0,
                Some(InstanceRecord {
                    center_xy: None, ..
                }) => 0,
                Some(i) if distance(i.center_xy.unwrap(), g.xy) > MAX_DISTANCE_M => 1,
                Some(i) if !i.assigned && i.beyond_partial_range => 2,
                Some(i) if i.track.is_none() => 3,
                Some(_) => 4,
            };
            if debug && cause > 0 {
                let i = &r.instances[&(camera, frame, g.id)];
                let c = i.center_xy.unwrap();
                println!(
                    "    miss {cause}: cam {camera} frame {frame} road user {} by {:.1} m: {}",
                    g.id,
                    distance(c, g.xy),
                    i.what
                );
            }
            misses[cause] += 1;
        }
        for h in f
            .hyp
            .iter()
            .filter(|h| !matches[k].iter().any(|m| m.1 == h.id))
        {
            let d = r.frames[k]
                .gt
                .iter()
                .map(|o| distance(o.xy, h.xy))
                .fold(f64::INFINITY, f64::min);
            if debug && d > MAX_DISTANCE_M {
                println!(
                    "    fp: cam {camera} frame {frame} track {} at ({:.1}, {:.1}), nearest road user {d:.1} m",
                    h.id, h.xy[0], h.xy[1]
                );
            }
            fps[if d <= MAX_DISTANCE_M {
                0
            } else if d <= 5.0 {
                1
            } else {
                2
            }] += 1;
        }
    }
    if debug {
        let mut fed: std::collections::BTreeMap<u32, std::collections::BTreeMap<u64, usize>> =
            Default::default();
        for ((_, _, id), i) in &r.instances {
            if let Some(t) = i.track {
                *fed.entry(t).or_default().entry(*id).or_default() += 1;
            }
        }
        for tr in &r.trajectories {
            println!(
                "    track {} {:?} size {:.1?} cams {:?} points {} t {:.2}-{:.2} fed by {:?}",
                tr.id.0,
                tr.class,
                tr.size_m,
                tr.cameras,
                tr.points.len(),
                tr.points.first().map_or(0.0, |p| p.time_s),
                tr.points.last().map_or(0.0, |p| p.time_s),
                fed.get(&tr.id.0)
            );
        }
    }
    format!(
        "misses: {} no box, {} box > 2 m off, {} partial beyond range, {} not taken by a confirmed track, {} its track elsewhere; false positives: {} within 2 m of a road user, {} 2-5 m, {} farther",
        misses[0], misses[1], misses[2], misses[3], misses[4], fps[0], fps[1], fps[2]
    )
}

struct Scored {
    mot: MotSummary,
    /// Road users seen by both cameras, and those of them with one identity in both.
    both_cameras: usize,
    both_one_id: usize,
    speeds_kmh: Vec<(f64, f64)>,
    speed_parts: Vec<SpeedPart>,
}

/// The trajectory's points around a 1-second speed sample that is more than 2 km/h off, for
/// ROADTWIN_TRACKING_DEBUG: each point's speed and its error against road user `g`'s footprint
/// centre, and the detections its track took in that frame (their road users, their errors
/// against `g`, and the box of `g`'s own instance).
fn print_speed_window(r: &SceneResult, tr: &Trajectory, g: u64, start_s: f64) {
    for p in tr
        .points
        .iter()
        .filter(|p| p.time_s >= start_s - 0.3 && p.time_s < start_s + 1.3)
    {
        let Some(truth) = r.truth.at(TrackId(g as u32), p.time_s) else {
            continue;
        };
        let c = truth.center_xy();
        let err = |xy: [f64; 2]| format!("({:+.2}, {:+.2}) m", xy[0] - c[0], xy[1] - c[1]);
        let took: Vec<String> = r
            .instances
            .iter()
            .filter(|(k, q)| k.0 == p.camera && k.1 == p.frame && q.track == Some(tr.id.0))
            .map(|(k, q)| format!("road user {} {}", k.2, q.center_xy.map_or("-".into(), err)))
            .collect();
        let own = r
            .instances
            .get(&(p.camera, p.frame, g))
            .map_or(String::new(), |q| q.what.clone());
        println!(
            "      {:.3} s cam {} {:.1} km/h{} off {}; took {:?}; its box {own}",
            p.time_s,
            p.camera,
            p.speed_mps * 3.6,
            if p.interpolated { " (bridged)" } else { "" },
            err([p.center_xy.x, p.center_xy.y]),
            took,
        );
    }
}

fn score(r: &SceneResult) -> Scored {
    let debug = std::env::var_os("ROADTWIN_TRACKING_DEBUG").is_some();
    let (mot, matches) = evaluate_with_matches(&r.frames, MAX_DISTANCE_M);
    println!("  {}", error_breakdown(r, &matches));
    // Per road user and camera, the identities it was matched to.
    let mut ids: HashMap<(u64, usize), HashMap<u64, usize>> = HashMap::new();
    let mut traj_gt: HashMap<u64, HashMap<u64, usize>> = HashMap::new();
    for (m, cam) in matches.iter().zip(&r.cameras) {
        for (g, h) in m {
            *ids.entry((*g, *cam)).or_default().entry(*h).or_default() += 1;
            *traj_gt.entry(*h).or_default().entry(*g).or_default() += 1;
        }
    }
    if debug {
        // The identity switches as the evaluation counts them: a road user matched to another
        // track than its last.
        let mut last: HashMap<u64, u64> = HashMap::new();
        for (m, (cam, frame)) in matches.iter().zip(&r.keys) {
            for (g, h) in m {
                if let Some(p) = last.insert(*g, *h).filter(|p| p != h) {
                    println!("    switch: road user {g} cam {cam} frame {frame}: track {p} -> {h}");
                }
            }
        }
    }
    let major = |m: &HashMap<u64, usize>| m.iter().max_by_key(|(_, n)| **n).map(|(h, _)| *h);
    let (mut both, mut one) = (0, 0);
    let gts: std::collections::BTreeSet<u64> = ids.keys().map(|k| k.0).collect();
    for g in gts {
        if let (Some(a), Some(b)) = (ids.get(&(g, 0)), ids.get(&(g, 1))) {
            both += 1;
            if major(a) == major(b) {
                one += 1;
            }
        }
    }
    // 1-second speeds of each trajectory against its road user's path length per second.
    let mut speeds = Vec::new();
    // For ROADTWIN_TRACKING_DEBUG: per trajectory, its identity, its road user and where its
    // samples start in `speeds`.
    let mut per_track: Vec<(u32, u64, usize)> = Vec::new();
    let mut parts = Vec::new();
    let scene_start_s = r
        .trajectories
        .iter()
        .filter_map(|t| t.points.first())
        .map(|p| p.time_s)
        .fold(f64::INFINITY, f64::min);
    let mut starts_s = Vec::new();
    for tr in &r.trajectories {
        let Some(g) = traj_gt.get(&(tr.id.0 as u64)).and_then(major) else {
            continue;
        };
        per_track.push((tr.id.0, g, speeds.len()));
        let samples = one_second_speeds(&tr.points);
        let from_start = tr
            .points
            .first()
            .is_some_and(|p| p.time_s <= scene_start_s + 0.2);
        for (k, s) in samples.iter().enumerate() {
            if let Some(len) = r
                .truth
                .path_length_m(TrackId(g as u32), s.start_s, s.start_s + 1.0)
            {
                if debug && (s.speed_mps - len).abs() * 3.6 > 2.0 {
                    println!(
                        "    speed: track {} (road user {g}) {:.1}-{:.1} s: {:.1} km/h, truth {:.1}",
                        tr.id.0,
                        s.start_s,
                        s.start_s + 1.0,
                        s.speed_mps * 3.6,
                        len * 3.6
                    );
                    print_speed_window(r, tr, g, s.start_s);
                }
                speeds.push((s.speed_mps * 3.6, len * 3.6));
                parts.push(match k {
                    0 if from_start => SpeedPart::FirstFromStart,
                    0 => SpeedPart::FirstEntered,
                    k if k + 1 == samples.len() => SpeedPart::Last,
                    _ => SpeedPart::Middle,
                });
                starts_s.push(s.start_s);
            }
        }
    }
    if debug {
        // Where the speeds' squared error comes from: the trajectories that hold most of it.
        let squared = |k: usize| (speeds[k].0 - speeds[k].1).powi(2);
        let total: f64 = (0..speeds.len()).map(squared).sum();
        let ends = per_track.iter().skip(1).map(|t| t.2).chain([speeds.len()]);
        let mut ranked: Vec<(u32, u64, std::ops::Range<usize>, f64)> = per_track
            .iter()
            .zip(ends)
            .map(|(&(id, g, a), b)| (id, g, a..b, (a..b).map(squared).sum()))
            .collect();
        ranked.sort_by(|a, b| b.3.total_cmp(&a.3));
        for (id, g, range, ss) in ranked.iter().take(8) {
            let list: Vec<String> = range
                .clone()
                .map(|k| {
                    let (est, truth) = speeds[k];
                    format!("{:.0} s {:+.1} (of {truth:.0})", starts_s[k], est - truth)
                })
                .collect();
            println!(
                "    speed error: track {id} (road user {g}) {:.0} % of the scene's squared error: {}",
                100.0 * ss / total.max(1e-12),
                list.join(", ")
            );
        }
    }
    Scored {
        mot,
        both_cameras: both,
        both_one_id: one,
        speeds_kmh: speeds,
        speed_parts: parts,
    }
}

/// Which second of its trajectory a 1-second speed sample is: the first (of a track there from
/// the scene's start, or of one that began later: a road user entering the view or coming out
/// from behind another), the last, or one between.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum SpeedPart {
    FirstFromStart,
    FirstEntered,
    Middle,
    Last,
}

/// The 1-second speeds' error by [`SpeedPart`]: how many samples, their bias and RMSE (km/h,
/// [`agreement`]'s), and their share of the squared error.
fn print_speed_parts(speeds_kmh: &[(f64, f64)], parts: &[SpeedPart]) {
    let squared_sum = |a: &Agreement| a.rmse.powi(2) * a.n as f64;
    let total = squared_sum(&agreement(speeds_kmh));
    let line: Vec<String> = [
        (
            SpeedPart::FirstFromStart,
            "first second (from the scene's start)",
        ),
        (SpeedPart::FirstEntered, "first second (began later)"),
        (SpeedPart::Middle, "between"),
        (SpeedPart::Last, "last second"),
    ]
    .iter()
    .map(|(part, name)| {
        let v: Vec<(f64, f64)> = speeds_kmh
            .iter()
            .zip(parts)
            .filter(|(_, p)| *p == part)
            .map(|(s, _)| *s)
            .collect();
        if v.is_empty() {
            return format!("{name} n 0");
        }
        let a = agreement(&v);
        format!(
            "{name} n {} bias {:+.2} RMSE {:.2} ({:.0} %)",
            a.n,
            a.bias,
            a.rmse,
            100.0 * squared_sum(&a) / total.max(1e-12)
        )
    })
    .collect();
    println!("  speeds by second of track: {}", line.join("; "));
}

fn print_mot(name: &str, s: &MotSummary, sp: &Agreement, both: (usize, usize)) {
    println!(
        "{name:<22} MOTA {:6.2} % IDF1 {:6.2} % IDsw {:3} / {:3} ids  FN {:4} FP {:4} of {:5}  MOTP {:4.2} m  MT {:3} ML {:2}  both cams {}/{}  speed RMSE {:.3} km/h (bias {:+.2}, MAE {:.2}) r {:.4} (n {})",
        s.mota * 100.0,
        s.idf1 * 100.0,
        s.id_switches,
        s.gt_ids,
        s.misses,
        s.false_positives,
        s.objects,
        s.motp_m,
        s.mostly_tracked,
        s.mostly_lost,
        both.1,
        both.0,
        sp.rmse,
        sp.bias,
        sp.mae,
        sp.pearson_r,
        sp.n
    );
}

#[test]
fn tracking_on_simulated_scenes() {
    let mut all_frames = Vec::new();
    let mut totals = (0usize, 0usize, 0usize, Vec::new(), Vec::new());
    let held_out = std::env::var_os("ROADTWIN_TRACKING_HELD_OUT").is_some();
    for preset in [Preset::Intersection, Preset::Highway] {
        let seeds = if held_out { 4..=6 } else { 1..=3 };
        for seed in seeds {
            if let Ok(only) = std::env::var("ROADTWIN_TRACKING_ONLY") {
                if only != format!("{}:{seed}", preset.name()) {
                    continue;
                }
            }
            let r = run_scene(preset, seed, 6.0, 15.0);
            let s = score(&r);
            let sp = agreement(&s.speeds_kmh);
            print_mot(&r.name, &s.mot, &sp, (s.both_cameras, s.both_one_id));
            print_speed_parts(&s.speeds_kmh, &s.speed_parts);
            totals.4.extend(s.speed_parts);
            totals.0 += s.both_cameras;
            totals.1 += s.both_one_id;
            totals.2 += s.mot.id_switches;
            totals.3.extend(s.speeds_kmh);
            // Identities are per scene: offset them to pool the scenes.
            let off = seed * 1_000_000
                + if preset == Preset::Highway {
                    10_000_000
                } else {
                    0
                };
            all_frames.extend(r.frames.into_iter().map(|mut f| {
                f.gt.iter_mut().for_each(|o| o.id += off);
                f.hyp.iter_mut().for_each(|o| o.id += off);
                f
            }));
        }
    }
    let (pooled, _) = evaluate_with_matches(&all_frames, MAX_DISTANCE_M);
    let sp = agreement(&totals.3);
    print_mot("all", &pooled, &sp, (totals.0, totals.1));
    print_speed_parts(&totals.3, &totals.4);
    let hota = roadtwin::eval::hota::hota(
        &roadtwin::eval::mot::remove_ignored(&all_frames, MAX_DISTANCE_M),
        MAX_DISTANCE_M,
    );
    println!(
        "HOTA {:.1} % (DetA {:.1} %, AssA {:.1} %, LocA {:.1} %)",
        100.0 * hota.hota,
        100.0 * hota.deta,
        100.0 * hota.assa,
        100.0 * hota.loca
    );
    common::cross_check_with_motmetrics(&all_frames, &pooled, &hota, MAX_DISTANCE_M);
    if std::env::var_os("ROADTWIN_TRACKING_ONLY").is_some() || held_out {
        return;
    }
    // Issue 7's targets are MOTA and IDF1 >= 95 %, <= 1 switch per 100 road users, one
    // identity across cameras for every road user, speed RMSE <= 0.5 km/h and r >= 0.99. On
    // these seeds all are met: the speeds' RMSE is 0.476 km/h (on seeds 4-6, not tuned on,
    // 0.605, above the target). Most of what is left sits at tracks' ends (the by-second
    // print): on highway seed 2 a truck driving away behind a nearer car reads 2.5 km/h slow
    // in its last whole second, 23 % of that scene's squared error. The floors sit at the
    // target, or just under what is measured now where that is stricter, so that a
    // regression fails.
    assert!(pooled.mota >= 0.95, "MOTA {}", pooled.mota);
    assert!(pooled.idf1 >= 0.975, "IDF1 {}", pooled.idf1);
    assert!(
        pooled.id_switches as f64 <= pooled.gt_ids as f64 * 0.01,
        "{} switches over {} road users",
        pooled.id_switches,
        pooled.gt_ids
    );
    assert_eq!(
        totals.1, totals.0,
        "road users seen by both cameras with one identity"
    );
    assert!(sp.rmse <= 0.5, "speed RMSE {} km/h", sp.rmse);
    assert!(sp.pearson_r >= 0.998, "speed r {}", sp.pearson_r);
}
