//! Road-user masks against the simulator's exact masks: the background model (recall, mask IoU,
//! shadows under a low sun, a car stopped at a red light) and the mask-file sources.
#![allow(clippy::unwrap_used)] // tests and benchmarks may panic on a failed step

use roadtwin::calibration::pipeline::{run as calibrate, PipelineOptions};
use roadtwin::formats::coco;
use roadtwin::formats::rle::PixelBox;
use roadtwin::masks::background::{BackgroundModel, BackgroundOptions, ProcessingScale};
use roadtwin::masks::files::CocoSource;
use roadtwin::masks::pipeline::{run, RunOptions};
use roadtwin::masks::{ClassMap, CropMask, FrameRef, Instance, InstanceFilter, MaskSource};
use roadtwin::scene::SceneBundle;
use roadtwin::sim::{self, SimConfig};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("roadtwin-masks-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn simulate(cfg: &SimConfig, dir: &Path) {
    let (scene, views) = sim::simulate(cfg).expect("simulate");
    sim::bundle::write_bundle(&scene, &views, dir, &|_, _, _| {}).expect("bundle");
}

/// A ground-truth mask of one frame.
struct Truth {
    mask: CropMask,
    track: u32,
    eligible: bool,
}

fn truth_by_frame(path: &Path) -> BTreeMap<u32, Vec<Truth>> {
    let mut out: BTreeMap<u32, Vec<Truth>> = BTreeMap::new();
    for a in coco::read(path).expect("truth masks") {
        let coco::Segmentation::Rle(r) = &a.segmentation else {
            panic!("the simulator writes RLE")
        };
        let Some(mask) = CropMask::from_rle(r) else {
            continue;
        };
        out.entry(a.frame.0).or_default().push(Truth {
            mask,
            track: a.track_id.expect("track id").0,
            eligible: a.visible_fraction.unwrap_or(0.0) >= 0.7 && a.truncated == Some(false),
        });
    }
    out
}

/// Recall and mask quality of one camera's instances against the truth.
///
/// A road user is found when a predicted instance overlaps its exact visible mask with IoU >= 0.5
/// (one-to-one, greedy by IoU). "Isolated" road users have no other road user's mask within 3 px
/// of their box: the ones a background model can separate.
#[derive(Debug, Default)]
struct Score {
    all: Tally,
    isolated: Tally,
    /// Per track: (frame, fraction of its mask covered by predicted foreground).
    coverage: BTreeMap<u32, Vec<(u32, f64)>>,
    /// Shadow pixels on the ground (darker than the reference frame by more than 7 %, away from
    /// every road user), and how many of them predicted masks include.
    shadow_px: u64,
    shadow_in_masks: u64,
    /// Eligible road users not found, by what became of them (see [`Score::add`]).
    misses: BTreeMap<&'static str, usize>,
    /// Tracks found (alone) in some earlier frame.
    found_before: std::collections::BTreeSet<u32>,
    /// Per track, its eligible frames.
    by_track: BTreeMap<u32, Tally>,
}

#[derive(Debug, Default)]
struct Tally {
    eligible: usize,
    found: usize,
    iou_sum: f64,
    /// Predicted pixels outside the matched truth mask, over predicted pixels (shadow leaks).
    spill_sum: f64,
}

impl Tally {
    fn recall(&self) -> f64 {
        self.found as f64 / self.eligible.max(1) as f64
    }
    fn mean_iou(&self) -> f64 {
        self.iou_sum / self.found.max(1) as f64
    }
    fn mean_spill(&self) -> f64 {
        self.spill_sum / self.found.max(1) as f64
    }
    fn line(&self) -> String {
        format!(
            "{} of {} found ({:.1} %), mean IoU {:.3}, spill {:.3}",
            self.found,
            self.eligible,
            100.0 * self.recall(),
            self.mean_iou(),
            self.mean_spill()
        )
    }
}

impl Score {
    /// The tracks holding most of the misses and of the found frames' IoU short of 1, worst
    /// first (`ROADTWIN_MASKS_DEBUG=1`).
    fn worst_tracks(&self, n: usize) -> String {
        // What a track lost: 1 per frame missed, 1 - IoU per frame found.
        let lost = |t: &Tally| t.eligible as f64 - t.iou_sum;
        let mut rows: Vec<(&u32, &Tally)> = self.by_track.iter().collect();
        rows.sort_by(|a, b| lost(b.1).total_cmp(&lost(a.1)));
        rows.iter()
            .take(n)
            .map(|(id, t)| {
                format!(
                    "track {id}: missed {}, found {} at mean IoU {:.3}",
                    t.eligible - t.found,
                    t.found,
                    t.mean_iou()
                )
            })
            .collect::<Vec<_>>()
            .join("; ")
    }

    fn shadow_leak(&self) -> f64 {
        self.shadow_in_masks as f64 / self.shadow_px.max(1) as f64
    }

    fn add_shadows(
        &mut self,
        frame: &FrameRef,
        reference_grey: &[f32],
        truth: &[Truth],
        pred: &[Instance],
    ) {
        let w = frame.width;
        let near_truth = |x: u32, y: u32| {
            truth.iter().any(|t| {
                (x.saturating_sub(2)..=x + 2)
                    .any(|u| (y.saturating_sub(2)..=y + 2).any(|v| t.mask.get(u, v)))
            })
        };
        for (i, px) in frame.bgr.chunks_exact(3).enumerate() {
            let grey = 0.114 * px[0] as f32 + 0.587 * px[1] as f32 + 0.299 * px[2] as f32;
            let r = reference_grey[i];
            if r < 40.0 || grey > 0.93 * r {
                continue;
            }
            let (x, y) = (i as u32 % w, i as u32 / w);
            if near_truth(x, y) {
                continue;
            }
            self.shadow_px += 1;
            if pred.iter().any(|p| p.mask.get(x, y)) {
                self.shadow_in_masks += 1;
            }
        }
    }

    /// What became of an eligible road user that no instance matched: most of it outside every
    /// instance (not foreground), spread over several instances (fragmented), in one instance
    /// that also holds another road user (merged; "found alone before" when it had been found
    /// in an earlier frame, which a blob tracker could carry over), or in one instance too large
    /// for it otherwise (spill).
    fn why_missed(&self, t: &Truth, truth: &[Truth], pred: &[Instance]) -> &'static str {
        let area = t.mask.area() as f64;
        let inter: Vec<f64> = pred
            .iter()
            .map(|p| p.mask.intersection(&t.mask) as f64)
            .collect();
        if inter.iter().sum::<f64>() < 0.5 * area {
            return "not foreground";
        }
        let (j, best) = inter
            .iter()
            .copied()
            .enumerate()
            .max_by(|a, b| a.1.total_cmp(&b.1))
            .unwrap();
        if best < 0.5 * area {
            return "fragmented";
        }
        let p = &pred[j].mask;
        let others = truth
            .iter()
            .filter(|o| o.track != t.track)
            .any(|o| p.intersection(&o.mask) as f64 >= 0.3 * o.mask.area() as f64);
        match (others, self.found_before.contains(&t.track)) {
            (true, true) => "merged, found alone before",
            (true, false) => "merged, never found alone",
            (false, _) => "spill",
        }
    }

    fn add(&mut self, frame: u32, truth: &[Truth], pred: &[Instance]) {
        let mut pairs = Vec::new();
        for (i, t) in truth.iter().enumerate() {
            for (j, p) in pred.iter().enumerate() {
                let iou = t.mask.iou(&p.mask);
                if iou >= 0.5 {
                    pairs.push((iou, i, j));
                }
            }
        }
        pairs.sort_by(|a, b| b.0.total_cmp(&a.0));
        let mut t_used = vec![None; truth.len()];
        let mut p_used = vec![false; pred.len()];
        for (iou, i, j) in pairs {
            if t_used[i].is_none() && !p_used[j] {
                t_used[i] = Some((iou, j));
                p_used[j] = true;
            }
        }
        for (i, t) in truth.iter().enumerate() {
            let covered: u64 = pred.iter().map(|p| p.mask.intersection(&t.mask)).sum();
            self.coverage
                .entry(t.track)
                .or_default()
                .push((frame, covered as f64 / t.mask.area() as f64));
            if !t.eligible {
                continue;
            }
            let isolated = !truth
                .iter()
                .enumerate()
                .any(|(k, o)| k != i && t.mask.bbox.near(&o.mask.bbox, 3));
            if t_used[i].is_none() {
                let why = self.why_missed(t, truth, pred);
                if std::env::var("ROADTWIN_MASKS_DEBUG").as_deref() == Ok("misses") {
                    let b = t.mask.bbox;
                    println!(
                        "miss: frame {frame}, track {}, box x {}-{} y {}-{}, {} px, {why}",
                        t.track,
                        b.x0,
                        b.x1,
                        b.y0,
                        b.y1,
                        t.mask.area()
                    );
                }
                *self.misses.entry(why).or_default() += 1;
            }
            let track = self.by_track.entry(t.track).or_default();
            for (tally, take) in [
                (&mut self.all, true),
                (&mut self.isolated, isolated),
                (track, true),
            ] {
                if !take {
                    continue;
                }
                tally.eligible += 1;
                if let Some((iou, j)) = t_used[i] {
                    tally.found += 1;
                    tally.iou_sum += iou;
                    let p = &pred[j].mask;
                    tally.spill_sum += 1.0 - p.intersection(&t.mask) as f64 / p.area() as f64;
                }
            }
        }
        for (i, t) in truth.iter().enumerate() {
            if t_used[i].is_some() {
                self.found_before.insert(t.track);
            }
        }
    }
}

/// The bundle's cameras calibrated from their GCPs alone (no video), traffic along +x.
fn calibrate_from_gcps(
    bundle: &SceneBundle,
    camera: Option<&str>,
) -> Vec<roadtwin::calibration::pipeline::CameraResult> {
    let opts = PipelineOptions {
        use_video: false,
        traffic_heading_rad: Some(0.0),
        ..Default::default()
    };
    calibrate(bundle, camera, &opts).expect("calibrate")
}

/// Runs the background model (calibrated area prior, seeded from the reference frame) over
/// every camera of a simulated bundle and scores it; the first second is skipped (MOG2
/// settles).
fn score_background(dir: &Path, opts: BackgroundOptions) -> Vec<(String, Score)> {
    let bundle = SceneBundle::open(dir).unwrap();
    let cal = calibrate_from_gcps(&bundle, None);
    let mut out = Vec::new();
    for (cam, c) in bundle.config.cameras.iter().zip(&cal) {
        let k = &c.calibration.camera.intrinsics;
        let mut model = BackgroundModel::new(
            k.width_px,
            k.height_px,
            Some(&c.calibration),
            BackgroundOptions {
                fps: cam.fps.unwrap_or(30.0),
                ..opts.clone()
            },
        )
        .unwrap();
        let reference = image::open(bundle.resolve(&cam.image)).unwrap().to_rgb8();
        let bgr: Vec<u8> = reference
            .pixels()
            .flat_map(|p| [p.0[2], p.0[1], p.0[0]])
            .collect();
        model.seed(&bgr).unwrap();
        let reference_grey: Vec<f32> = reference
            .pixels()
            .map(|p| 0.299 * p.0[0] as f32 + 0.587 * p.0[1] as f32 + 0.114 * p.0[2] as f32)
            .collect();
        let truth = truth_by_frame(&bundle.resolve(cam.masks.as_deref().unwrap()));
        let mut score = Score::default();
        let fps = cam.fps.unwrap_or(30.0) as u32;
        let out_json = dir.join(format!("pred-{}.json", cam.name));
        run(
            &bundle.resolve(&cam.video),
            &mut model,
            &InstanceFilter::default(),
            &out_json,
            &RunOptions::default(),
            |frame: &FrameRef, inst: &[Instance]| {
                let f = frame.index.0;
                if f >= fps {
                    let t = truth.get(&f).map_or(&[][..], |v| v);
                    score.add(f, t, inst);
                    score.add_shadows(frame, &reference_grey, t, inst);
                    dump_tracks(&cam.name, frame, t, inst);
                }
            },
        )
        .unwrap();
        out.push((cam.name.clone(), score));
    }
    out
}

/// `ROADTWIN_MASKS_DUMP=cam1:9,15` writes, every 8th frame, a crop around each listed track of
/// the named camera to `$TMPDIR/roadtwin-masks-dump/`: the frame, the exact masks (one colour per
/// track) and the predicted instances (one colour per instance), side by side.
fn dump_tracks(cam: &str, frame: &FrameRef, truth: &[Truth], pred: &[Instance]) {
    let Ok(spec) = std::env::var("ROADTWIN_MASKS_DUMP") else {
        return;
    };
    let Some((c, tracks)) = spec.split_once(':') else {
        panic!("ROADTWIN_MASKS_DUMP={spec}: camera:track,track");
    };
    if c != cam || !frame.index.0.is_multiple_of(8) {
        return;
    }
    let out = std::env::temp_dir().join("roadtwin-masks-dump");
    std::fs::create_dir_all(&out).unwrap();
    let colour = |k: u32| -> [u8; 3] {
        let h = k.wrapping_mul(2_654_435_761);
        [
            (h >> 24) as u8 | 0x40,
            (h >> 16) as u8 | 0x40,
            (h >> 8) as u8 | 0x40,
        ]
    };
    let (w, h) = (frame.width, frame.height);
    for id in tracks
        .split(',')
        .map(|t| t.parse::<u32>().expect("a track id"))
    {
        let Some(t) = truth.iter().find(|t| t.track == id) else {
            continue;
        };
        let b = t.mask.bbox;
        let m = 60;
        let (x0, y0) = (b.x0.saturating_sub(m), b.y0.saturating_sub(m));
        let (x1, y1) = ((b.x1 + m).min(w - 1), (b.y1 + m).min(h - 1));
        let cw = x1 - x0 + 1;
        let mut img = image::RgbImage::new(3 * cw, y1 - y0 + 1);
        for y in y0..=y1 {
            for x in x0..=x1 {
                let i = 3 * (y * w + x) as usize;
                let px = [frame.bgr[i + 2], frame.bgr[i + 1], frame.bgr[i]];
                let dim = px.map(|v| v / 3);
                let tr = truth
                    .iter()
                    .find(|t| t.mask.get(x, y))
                    .map(|t| colour(t.track));
                let pr = pred
                    .iter()
                    .position(|p| p.mask.get(x, y))
                    .map(|k| colour(k as u32 + 1000));
                let (u, v) = (x - x0, y - y0);
                img.put_pixel(u, v, image::Rgb(px));
                img.put_pixel(cw + u, v, image::Rgb(tr.unwrap_or(dim)));
                img.put_pixel(2 * cw + u, v, image::Rgb(pr.unwrap_or(dim)));
            }
        }
        img.save(out.join(format!("{cam}-{id}-{:04}.png", frame.index.0)))
            .unwrap();
    }
}

/// An `on` / `off` environment switch, `default` when unset.
fn switch(name: &str, default: bool) -> bool {
    match std::env::var(name).as_deref() {
        Err(_) => default,
        Ok("on") => true,
        Ok("off") => false,
        Ok(v) => panic!("{name}={v}: on or off"),
    }
}

/// The default scene at full size (1080p, processed at half resolution, the default), default noise
/// and shadows. Road users with no other near them are found and well outlined; road users that
/// overlap others in the image (queues at the red light, pedestrians abreast) share blobs, which
/// the box silhouettes split and the parts' colours settle (`masks::decompose::colour_boundaries`,
/// the default). On this seed both cameras meet the 95 % / 0.85 for all of them: the
/// first (a far queue of a bus and three cars, cut by the image's edge, and far pedestrians
/// walking abreast) only just, 95.3 % at mean IoU 0.852; `ROADTWIN_MASKS_COLOUR=off` keeps the
/// boundaries where the shapes put them, 95.3 % at 0.842 (0.834 before a car's pixels went by its
/// nominal shape, `Decomposer::nominal_at_most`). Its recall was 93.4 % (IoU 0.836, colour off)
/// before a road user cut by the image's edge that no box explains was left out of the
/// pedestrian's part beside it (`masks::decompose::unglue_cut_groups`: that pedestrian, green on
/// grass, found in 57 of its 62 frames from 37, outlined at 0.68). Its IoU fell from 0.849 to
/// 0.836 when pedestrians beyond nearer road users got their own boxes
/// (`Decomposer::add_pedestrian_beyond`: recall 89.9 -> 93.4 %): two queued cars' parts lost 0.05
/// and 0.02. What the first camera still loses: a queued grey car's lower body, which matches the
/// road (IoU 0.69), far pedestrians abreast (0.74-0.82) and a queued car's part holding pixels of
/// the car behind it. `ROADTWIN_MASKS_SEED=N` scores another seed
/// instead and only prints (the floors are seed 3's): other scenes are harder (seeds 1-6 in
/// README). `ROADTWIN_MASKS_DEBUG=1` also prints the road users holding most of the misses and of
/// the IoU lost (`ROADTWIN_MASKS_DEBUG=misses` also each miss: frame, track, box, area and why);
/// `ROADTWIN_MASKS_SCALE=full` processes at
/// full resolution instead (it does not outline better: seed 3's first camera, isolated road users,
/// mean IoU 0.823 against 0.834 at half before the edges were decided again at full resolution,
/// 0.896 with that). `ROADTWIN_MASKS_EDGES=off` keeps the half-resolution edges (the first camera's
/// floors then fail: IoU 0.797 of all, 0.835 of the isolated). `ROADTWIN_MASKS_DUMP=cam1:9,15`
/// writes crops of those tracks' frames, exact and predicted masks beside them ([`dump_tracks`]).
#[test]
fn background_model_finds_separable_road_users_with_good_masks() {
    let dir = tmp("recall");
    let other_seed: Option<u64> = std::env::var("ROADTWIN_MASKS_SEED")
        .ok()
        .map(|v| v.parse().expect("ROADTWIN_MASKS_SEED: a seed number"));
    let cfg = SimConfig {
        seed: other_seed.unwrap_or(3),
        duration_s: 4.0,
        cloud_points: 10_000,
        ..SimConfig::default()
    };
    simulate(&cfg, &dir);
    let scale = std::env::var("ROADTWIN_MASKS_SCALE").map_or(ProcessingScale::Half, |v| {
        ProcessingScale::parse(&v).expect("ROADTWIN_MASKS_SCALE: full, half or quarter")
    });
    let refine_edges = switch("ROADTWIN_MASKS_EDGES", true);
    let colour_boundaries = switch("ROADTWIN_MASKS_COLOUR", true);
    let opts = BackgroundOptions {
        scale,
        refine_edges,
        colour_boundaries,
        ..BackgroundOptions::default()
    };
    for (cam, s) in score_background(&dir, opts) {
        println!("{cam} all road users:      {}", s.all.line());
        println!("{cam} isolated road users: {}", s.isolated.line());
        println!("{cam} misses: {:?}", s.misses);
        if std::env::var_os("ROADTWIN_MASKS_DEBUG").is_some() {
            println!("{cam} worst tracks: {}", s.worst_tracks(8));
        }
        if other_seed.is_some() {
            continue;
        }
        assert!(
            s.isolated.eligible > 100,
            "{cam}: too few road users to judge"
        );
        assert!(s.isolated.recall() >= 0.95, "{cam}: {}", s.isolated.line());
        assert!(
            s.isolated.mean_iou() >= 0.85,
            "{cam}: {}",
            s.isolated.line()
        );
        assert!(
            s.all.recall() >= 0.95 && s.all.mean_iou() >= 0.85,
            "{cam}: {}",
            s.all.line()
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// A long low sun (15 degrees): shadows stay out of the masks. Ground-shadow pixels are those
/// darker than the reference frame by more than 7 % and more than 2 px from every road user;
/// without MOG2's shadow detection most of them end up in masks.
#[test]
fn shadows_under_a_low_sun_stay_out_of_the_masks() {
    let dir = tmp("shadow");
    let cfg = SimConfig {
        seed: 5,
        duration_s: 3.0,
        cloud_points: 10_000,
        sun_elevation_deg: 15.0,
        ..SimConfig::default()
    }
    .scaled(0.5);
    simulate(&cfg, &dir);
    let full = BackgroundOptions {
        scale: ProcessingScale::Full,
        ..Default::default()
    };
    let with = score_background(&dir, full.clone());
    let without = score_background(
        &dir,
        BackgroundOptions {
            detect_shadows: false,
            ..full
        },
    );
    for ((cam, s), (_, n)) in with.iter().zip(&without) {
        println!(
            "{cam} shadows detected: {}; {:.1} % of {} ground-shadow pixels in masks",
            s.isolated.line(),
            100.0 * s.shadow_leak(),
            s.shadow_px
        );
        println!(
            "{cam} shadows ignored:  {}; {:.1} % of ground-shadow pixels in masks",
            n.isolated.line(),
            100.0 * n.shadow_leak()
        );
        assert!(
            s.shadow_px > 10_000,
            "{cam}: the low sun should cast long shadows"
        );
        assert!(
            s.isolated.eligible > 50,
            "{cam}: too few road users to judge"
        );
        assert!(s.isolated.recall() >= 0.95, "{cam}: {}", s.isolated.line());
        // What leaks is mostly the thin strip where a long shadow touches a road user (the
        // enclosed-shadow rule takes it for a dark part) and shadows inside merged queues.
        assert!(
            s.shadow_leak() <= 0.12,
            "{cam}: {:.3} of shadow pixels in masks",
            s.shadow_leak()
        );
        assert!(
            n.shadow_leak() >= 5.0 * s.shadow_leak(),
            "{cam}: without shadow detection the shadows should leak in ({} vs {})",
            n.shadow_leak(),
            s.shadow_leak()
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// The longest run of frames in which a track's mask does not move (its box changes by at most
/// one pixel from the run's first frame), with the coverage in those frames.
fn longest_stop(score: &Score, truth: &BTreeMap<u32, Vec<Truth>>) -> (u32, Vec<(u32, f64)>) {
    let mut best = (0, Vec::new());
    for (&track, cov) in &score.coverage {
        let boxes: BTreeMap<u32, PixelBox> = truth
            .iter()
            .filter_map(|(f, ts)| {
                ts.iter()
                    .find(|t| t.track == track && t.eligible)
                    .map(|t| (*f, t.mask.bbox))
            })
            .collect();
        let mut run: Vec<(u32, f64)> = Vec::new();
        let mut anchor: Option<PixelBox> = None;
        for &(f, c) in cov {
            let Some(b) = boxes.get(&f).copied() else {
                run.clear();
                anchor = None;
                continue;
            };
            let still = anchor.is_some_and(|a| {
                a.x0.abs_diff(b.x0) <= 1
                    && a.x1.abs_diff(b.x1) <= 1
                    && a.y0.abs_diff(b.y0) <= 1
                    && a.y1.abs_diff(b.y1) <= 1
            });
            if !still {
                run.clear();
                anchor = Some(b);
            }
            run.push((f, c));
            if run.len() > best.1.len() {
                best = (track, run.clone());
            }
        }
    }
    best
}

/// A road user waiting at the red light for more than 10 s stays detected (its mask covered by
/// foreground) to the end of its wait; with MOG2's plain learning it fades into the background.
#[test]
fn a_road_user_stopped_for_ten_seconds_stays_detected() {
    let dir = tmp("stop");
    let cfg = SimConfig {
        seed: 3,
        duration_s: 13.0,
        cloud_points: 10_000,
        ..SimConfig::default()
    }
    .scaled(0.5);
    simulate(&cfg, &dir);
    let bundle = SceneBundle::open(&dir).unwrap();
    let cam = &bundle.config.cameras[0];
    let truth = truth_by_frame(&bundle.resolve(cam.masks.as_deref().unwrap()));
    let fps = cam.fps.unwrap_or(30.0);
    let full = BackgroundOptions {
        scale: ProcessingScale::Full,
        ..Default::default()
    };
    for (freeze, label) in [
        (true, "frozen under road users"),
        (false, "plain MOG2 learning"),
    ] {
        let scores = score_background(
            &dir,
            BackgroundOptions {
                freeze_under_road_users: freeze,
                ..full.clone()
            },
        );
        let (track, run) = longest_stop(&scores[0].1, &truth);
        let secs = run.len() as f64 / fps;
        let covered =
            run.iter().filter(|(_, c)| *c >= 0.8).count() as f64 / run.len().max(1) as f64;
        let last_s: Vec<f64> = run.iter().rev().take(fps as usize).map(|r| r.1).collect();
        let last = last_s.iter().sum::<f64>() / last_s.len().max(1) as f64;
        println!(
            "{label}: track {track} still for {secs:.1} s; {:.1} % of those frames >= 80 % covered, {:.0} % covered in its last second",
            100.0 * covered,
            100.0 * last
        );
        assert!(
            secs >= 10.0,
            "the scene should hold a stop of 10 s (longest {secs:.1} s)"
        );
        if freeze {
            assert!(covered >= 0.95 && last >= 0.8, "{label}: {covered} {last}");
        } else {
            assert!(
                last < 0.5,
                "plain learning should absorb the stopped road user ({last})"
            );
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn coco_files_round_trip_through_the_pipeline() {
    let dir = tmp("coco");
    let cfg = SimConfig {
        seed: 2,
        duration_s: 1.0,
        cloud_points: 10_000,
        ..SimConfig::default()
    }
    .scaled(0.25);
    simulate(&cfg, &dir);
    let bundle = SceneBundle::open(&dir).unwrap();
    let cam = &bundle.config.cameras[0];
    let truth_path = bundle.resolve(cam.masks.as_deref().unwrap());
    let mut src = CocoSource::open(&truth_path, ClassMap::default()).unwrap();
    assert!(!src.needs_pixels());
    let out = dir.join("again.json");
    let summary = run(
        &bundle.resolve(&cam.video),
        &mut src,
        &InstanceFilter::default(),
        &out,
        &RunOptions::default(),
        |_, _| {},
    )
    .unwrap();
    let key = |m: &coco::MaskAnnotation| (m.frame, m.track_id);
    let mut a = coco::read(&truth_path).unwrap();
    let mut b = coco::read(&out).unwrap();
    a.sort_by_key(key);
    b.sort_by_key(key);
    assert_eq!(summary.instances as usize, a.len());
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(&b) {
        assert_eq!(
            (x.frame, x.category_id, x.track_id),
            (y.frame, y.category_id, y.track_id)
        );
        assert_eq!(x.segmentation, y.segmentation);
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// Calibration of the default scene's first camera (a one-frame bundle of the same site).
fn default_calibration() -> roadtwin::calibration::Calibration {
    let dir = tmp("decompose");
    simulate(
        &SimConfig {
            seed: 3,
            duration_s: 0.04,
            cloud_points: 1000,
            ..SimConfig::default()
        },
        &dir,
    );
    let bundle = SceneBundle::open(&dir).unwrap();
    let cal = calibrate_from_gcps(&bundle, Some("cam1"))
        .remove(0)
        .calibration;
    let _ = std::fs::remove_dir_all(&dir);
    cal
}

/// The pixels (960x540, half of the calibration's size) of one of the simulator's car bodies
/// (`sim::shapes::body`: a sedan's lofted parts, not a box) standing at `centre`, heading
/// `heading_rad`: the union of its convex parts' projected hulls.
fn car_pixels(
    cal: &roadtwin::calibration::Calibration,
    centre: nalgebra::Vector2<f64>,
    heading_rad: f64,
) -> std::collections::BTreeSet<u32> {
    use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector2, Vector3};
    use rand::SeedableRng;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let body = roadtwin::sim::shapes::body(roadtwin::domain::RoadUserClass::Car, &mut rng);
    let pose = Isometry3::from_parts(
        Translation3::new(centre.x, centre.y, cal.plane.z_at(centre.x, centre.y)),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), heading_rad),
    );
    let mesh = body.mesh.transformed(&pose);
    let hulls: Vec<Vec<Vector2<f64>>> = mesh
        .part_vertices
        .iter()
        .map(|part| {
            let pts: Vec<Vector2<f64>> = part
                .iter()
                .map(|p| cal.camera.project(p).unwrap())
                .collect();
            // Counter-clockwise, as convex_contains wants it.
            roadtwin::geometry::polygon::convex_hull(&pts)
        })
        .collect();
    let (w, h) = (960u32, 540u32);
    let mut out = std::collections::BTreeSet::new();
    for y in 0..h {
        for x in 0..w {
            let p = Vector2::new(x as f64 * 2.0 + 0.5, y as f64 * 2.0 + 0.5);
            if hulls
                .iter()
                .any(|hull| roadtwin::geometry::polygon::convex_contains(hull, p))
            {
                out.insert(y * w + x);
            }
        }
    }
    out
}

fn set_iou(a: &std::collections::BTreeSet<u32>, b: &[u32]) -> f64 {
    let inter = b.iter().filter(|p| a.contains(p)).count();
    inter as f64 / (a.len() + b.len() - inter) as f64
}

/// Two cars queued in a lane, 5 m apart, the first standing under full-resolution pixel `px`:
/// where they stand, and the heading of the lane (the traffic heading or the road across it)
/// closer to the view direction. The second is the farther from the camera.
fn queue_at(
    cal: &roadtwin::calibration::Calibration,
    px: (f64, f64),
) -> (nalgebra::Vector2<f64>, nalgebra::Vector2<f64>, f64) {
    let g = cal
        .ground_from_ideal_px(nalgebra::Vector2::new(px.0, px.1))
        .unwrap();
    let near = nalgebra::Vector2::new(g.x, g.y);
    let c = cal.camera.center_in_world();
    let view = (near - nalgebra::Vector2::new(c.x, c.y)).normalize();
    let h = [0.0, std::f64::consts::FRAC_PI_2]
        .map(|d| cal.traffic_heading_rad + d)
        .into_iter()
        .max_by(|a, b| {
            let f = |t: f64| (t.cos() * view.x + t.sin() * view.y).abs();
            f(*a).total_cmp(&f(*b))
        })
        .unwrap();
    let along = nalgebra::Vector2::new(h.cos(), h.sin());
    let range = |p: nalgebra::Vector2<f64>| (p.x - c.x).hypot(p.y - c.y);
    let far = [near + along * 5.0, near - along * 5.0]
        .into_iter()
        .max_by(|a, b| range(*a).total_cmp(&range(*b)))
        .unwrap();
    (near, far, h)
}

/// Splits a blob of half-resolution pixels (960 wide) of the default camera by a fresh
/// decomposer, as the background model asks it (its area prior at half resolution).
fn split_blob(
    cal: &roadtwin::calibration::Calibration,
    pixels: &std::collections::BTreeSet<u32>,
) -> Option<Vec<Vec<u32>>> {
    use roadtwin::masks::decompose::{DecomposeOptions, Decomposer};
    let prior = roadtwin::masks::background::AreaPrior::from_calibration(cal);
    let plausible = |n: usize, x: f64, y: f64, as_pedestrian: bool| {
        prior.holds_road_user(n as f64 * 4.0, x * 2.0, y * 2.0, as_pedestrian)
    };
    let px: Vec<u32> = pixels.iter().copied().collect();
    let (xs, ys): (Vec<u32>, Vec<u32>) = px.iter().map(|p| (p % 960, p / 960)).unzip();
    let bbox = [
        *xs.iter().min().unwrap(),
        *ys.iter().min().unwrap(),
        *xs.iter().max().unwrap(),
        *ys.iter().max().unwrap(),
    ];
    let mut d = Decomposer::new(cal, 2, DecomposeOptions::default());
    d.next_frame();
    d.split(&px, bbox, &plausible)
}

/// Two cars queued one behind the other in a lane overlap in the image: the decomposition gives
/// each its visible part; one car alone, also when it turns across the lanes, stays whole. The
/// cars are the simulator's bodies: 0.2 m apart, the near one hides 5 % of the far one (its boot
/// is lower than its cabin). Drawn as boxes, as this test first drew them, they hid more of each
/// other, and the decomposition that passed it explained the bodies by two two-wheeler and two
/// pedestrian boxes (see `masks::decompose::Decomposer::silhouette`).
#[test]
fn overlapping_road_users_are_split_by_their_boxes() {
    let cal = default_calibration();
    let (near, far, h) = queue_at(&cal, (1300.0, 600.0));
    let a = car_pixels(&cal, near, h);
    let b_all = car_pixels(&cal, far, h);
    let b: std::collections::BTreeSet<u32> = b_all.difference(&a).copied().collect();
    assert!(
        b.len() < b_all.len() * 97 / 100,
        "the cars should overlap in the image ({} of {} hidden)",
        b_all.len() - b.len(),
        b_all.len()
    );
    let split = |pixels: &std::collections::BTreeSet<u32>| split_blob(&cal, pixels);
    let union: std::collections::BTreeSet<u32> = a.union(&b).copied().collect();
    let parts = split(&union).expect("two cars in one blob");
    assert_eq!(parts.len(), 2, "{} parts", parts.len());
    for (name, truth) in [("near", &a), ("far", &b)] {
        let best = parts.iter().map(|p| set_iou(truth, p)).fold(0.0, f64::max);
        println!("{name} car: visible part IoU {best:.3}");
        assert!(best >= 0.8, "{name} car: IoU {best:.3}");
    }
    assert!(split(&a).is_none(), "one car is one road user");
    let turning = car_pixels(&cal, near, h + 0.6);
    assert!(split(&turning).is_none(), "a turning car is one road user");
}

/// A car cut by the image's right edge is one road user: the part of its box beyond the frame
/// is not held against the box where the blob reaches the edge (`Decomposer::in_blob`). Held
/// against it, as before, the 10 169 and 13 809 px cars below were split in two (IoU 0.57 and
/// 0.56 for the larger part).
#[test]
fn a_car_cut_by_the_image_edge_stays_one_road_user() {
    let cal = default_calibration();
    for y in [700.0, 800.0] {
        let (near, _, h) = queue_at(&cal, (1850.0, y));
        let car = car_pixels(&cal, near, h);
        assert!(
            car.iter().any(|p| p % 960 == 959) && car.len() > 5000,
            "the car should be large and cut by the edge"
        );
        assert!(
            split_blob(&cal, &car).is_none(),
            "a car of {} px under y = {y} was split",
            car.len()
        );
    }
}
