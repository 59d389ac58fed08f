//! Multi-object tracking metrics on the ground: CLEAR MOT (Bernardin & Stiefelhagen 2008:
//! MOTA, MOTP, identity switches, mostly tracked / lost) and the identity metrics of Ristani et
//! al. 2016 (IDF1, IDP, IDR), computed the way py-motmetrics computes them so that the two agree
//! on the same input (a test runs both).
//!
//! Objects and hypotheses are ground points (footprint centres, world x, y); a pair can match
//! when their distance is at most `max_distance_m`. Per frame, as py-motmetrics does: each
//! object's last pairing (from the last frame it was matched in, not only the previous frame:
//! a road user seen by one camera is absent from the other camera's frames between) is kept
//! while the pair stays within the distance; the rest are assigned by the Hungarian method on
//! distance (most pairs first); an object matched to another hypothesis than its last one
//! counts an identity switch. MOTA = 1 - (misses + false
//! positives + switches) / objects; MOTP is the mean distance of the matches (m). IDF1 is the
//! F1 score of the one-to-one global assignment of object identities to hypothesis identities
//! that maximises the frames they share within the distance.
//!
//! Objects marked `ignore` (hidden behind others, too small to detect) are neither required nor
//! held against the tracker: a hypothesis that matches one is removed with it before counting
//! (MOTChallenge's preprocessing of occluded and distractor objects), see [`remove_ignored`].

use crate::geometry::assignment::{self, CostMatrix};
use std::collections::HashMap;

/// A ground-truth object or a hypothesis in one frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MotObject {
    /// The object's or hypothesis's identity.
    pub id: u64,
    /// Its position on the ground, m.
    pub xy: [f64; 2],
    /// Ground truth only: neither a miss when unmatched nor a false positive's cause.
    pub ignore: bool,
}

/// One evaluation frame (one camera's frame; several cameras' frames may share a time).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct MotFrame {
    /// The ground-truth objects.
    pub gt: Vec<MotObject>,
    /// The hypotheses (tracks).
    pub hyp: Vec<MotObject>,
}

/// The figures.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct MotSummary {
    /// Frames evaluated.
    pub frames: usize,
    /// Ground-truth objects over the frames.
    pub objects: usize,
    /// Hypotheses over the frames.
    pub hypotheses: usize,
    /// Matches.
    pub matches: usize,
    /// Objects not matched.
    pub misses: usize,
    /// Hypotheses not matched.
    pub false_positives: usize,
    /// Identity switches.
    pub id_switches: usize,
    /// CLEAR MOT accuracy: 1 - (misses + false positives + switches) / objects.
    pub mota: f64,
    /// Mean distance of the matches, m.
    pub motp_m: f64,
    /// Identity true positives (IDF1's global matching).
    pub idtp: usize,
    /// Identity false positives.
    pub idfp: usize,
    /// Identity false negatives.
    pub idfn: usize,
    /// IDF1: 2 IDTP / (2 IDTP + IDFP + IDFN).
    pub idf1: f64,
    /// Identity precision.
    pub idp: f64,
    /// Identity recall.
    pub idr: f64,
    /// Distinct ground-truth identities.
    pub gt_ids: usize,
    /// Distinct hypothesis identities.
    pub hyp_ids: usize,
    /// Ground-truth identities matched in at least 80 % / less than 20 % of their frames.
    pub mostly_tracked: usize,
    /// ... and matched in under 20 % of them.
    pub mostly_lost: usize,
}

fn dist(a: &MotObject, b: &MotObject) -> f64 {
    ((a.xy[0] - b.xy[0]).powi(2) + (a.xy[1] - b.xy[1]).powi(2)).sqrt()
}

/// Distances within the threshold, forbidden beyond.
fn cost_matrix(gt: &[MotObject], hyp: &[MotObject], max_distance_m: f64) -> CostMatrix {
    let mut m = CostMatrix::forbidden(gt.len(), hyp.len());
    for (i, g) in gt.iter().enumerate() {
        for (j, h) in hyp.iter().enumerate() {
            let d = dist(g, h);
            if d <= max_distance_m {
                m.set(i, j, d);
            }
        }
    }
    m
}

/// Drops the ignored objects, and the hypotheses that a per-frame assignment (by distance, all
/// objects) gives them.
pub fn remove_ignored(frames: &[MotFrame], max_distance_m: f64) -> Vec<MotFrame> {
    frames
        .iter()
        .map(|f| {
            let a = assignment::solve(&cost_matrix(&f.gt, &f.hyp, max_distance_m));
            let mut drop_hyp = vec![false; f.hyp.len()];
            for (i, j) in a.iter().enumerate() {
                if let (Some(j), true) = (j, f.gt[i].ignore) {
                    drop_hyp[*j] = true;
                }
            }
            MotFrame {
                gt: f.gt.iter().filter(|g| !g.ignore).copied().collect(),
                hyp: f
                    .hyp
                    .iter()
                    .zip(&drop_hyp)
                    .filter(|(_, d)| !**d)
                    .map(|(h, _)| *h)
                    .collect(),
            }
        })
        .collect()
}

/// CLEAR MOT and identity metrics of frames (ignored objects are removed first).
pub fn evaluate(frames: &[MotFrame], max_distance_m: f64) -> MotSummary {
    evaluate_with_matches(frames, max_distance_m).0
}

/// [`evaluate`], and each frame's matches as `(object id, hypothesis id)` pairs.
pub fn evaluate_with_matches(
    frames: &[MotFrame],
    max_distance_m: f64,
) -> (MotSummary, Vec<Vec<(u64, u64)>>) {
    evaluate_kept(&remove_ignored(frames, max_distance_m), max_distance_m)
}

/// [`evaluate_with_matches`] of frames whose ignored objects [`remove_ignored`] has removed.
pub fn evaluate_kept(
    frames: &[MotFrame],
    max_distance_m: f64,
) -> (MotSummary, Vec<Vec<(u64, u64)>>) {
    let mut per_frame = Vec::with_capacity(frames.len());
    let mut s = MotSummary {
        frames: frames.len(),
        ..Default::default()
    };
    // Each object's last pairing (py-motmetrics' `m`).
    let mut last: HashMap<u64, u64> = HashMap::new();
    let mut dist_sum = 0.0;
    // Per identity: frames present, frames matched; per (gt, hyp): frames within distance.
    let mut gt_frames: HashMap<u64, (usize, usize)> = HashMap::new();
    let mut hyp_frames: HashMap<u64, usize> = HashMap::new();
    let mut shared: HashMap<(u64, u64), usize> = HashMap::new();
    for f in frames {
        s.objects += f.gt.len();
        s.hypotheses += f.hyp.len();
        let m = cost_matrix(&f.gt, &f.hyp, max_distance_m);
        for (i, g) in f.gt.iter().enumerate() {
            gt_frames.entry(g.id).or_default().0 += 1;
            for (j, h) in f.hyp.iter().enumerate() {
                if m.get(i, j).is_finite() {
                    *shared.entry((g.id, h.id)).or_default() += 1;
                }
            }
        }
        for h in &f.hyp {
            *hyp_frames.entry(h.id).or_default() += 1;
        }
        let mut gt_done = vec![false; f.gt.len()];
        let mut hyp_done = vec![false; f.hyp.len()];
        let mut now: HashMap<u64, u64> = HashMap::new();
        // 1. Keep the objects' last pairings that are still within the distance.
        for (i, g) in f.gt.iter().enumerate() {
            let Some(hp) = last.get(&g.id) else {
                continue;
            };
            if let Some(j) = f.hyp.iter().position(|h| h.id == *hp) {
                if !hyp_done[j] && m.get(i, j).is_finite() {
                    gt_done[i] = true;
                    hyp_done[j] = true;
                    s.matches += 1;
                    dist_sum += m.get(i, j);
                    now.insert(g.id, f.hyp[j].id);
                }
            }
        }
        // 2. The rest by assignment.
        let mut rest = m.clone();
        for (i, gd) in gt_done.iter().enumerate() {
            for (j, hd) in hyp_done.iter().enumerate() {
                if *gd || *hd {
                    rest.set(i, j, f64::INFINITY);
                }
            }
        }
        for (i, a) in assignment::solve(&rest).into_iter().enumerate() {
            let Some(j) = a else { continue };
            let (g, h) = (f.gt[i].id, f.hyp[j].id);
            gt_done[i] = true;
            hyp_done[j] = true;
            s.matches += 1;
            dist_sum += rest.get(i, j);
            if last.get(&g).is_some_and(|p| *p != h) {
                s.id_switches += 1;
            }
            now.insert(g, h);
        }
        for (g, h) in &now {
            last.insert(*g, *h);
            gt_frames.entry(*g).or_default().1 += 1;
        }
        let mut pairs: Vec<(u64, u64)> = now.iter().map(|(g, h)| (*g, *h)).collect();
        pairs.sort_unstable();
        per_frame.push(pairs);
        s.misses += gt_done.iter().filter(|d| !**d).count();
        s.false_positives += hyp_done.iter().filter(|d| !**d).count();
    }
    s.mota = if s.objects > 0 {
        1.0 - (s.misses + s.false_positives + s.id_switches) as f64 / s.objects as f64
    } else {
        f64::NAN
    };
    s.motp_m = if s.matches > 0 {
        dist_sum / s.matches as f64
    } else {
        f64::NAN
    };
    // Identity metrics: the global assignment maximising shared frames.
    let mut gids: Vec<u64> = gt_frames.keys().copied().collect();
    let mut hids: Vec<u64> = hyp_frames.keys().copied().collect();
    gids.sort_unstable();
    hids.sort_unstable();
    let mut m = CostMatrix::forbidden(gids.len(), hids.len());
    for (i, g) in gids.iter().enumerate() {
        for (j, h) in hids.iter().enumerate() {
            if let Some(n) = shared.get(&(*g, *h)) {
                m.set(i, j, -(*n as f64));
            }
        }
    }
    s.idtp = assignment::solve(&m)
        .iter()
        .enumerate()
        .filter_map(|(i, j)| j.map(|j| -m.get(i, j) as usize))
        .sum();
    s.idfn = s.objects - s.idtp;
    s.idfp = s.hypotheses - s.idtp;
    let ratio = |a: usize, b: usize| if b > 0 { a as f64 / b as f64 } else { f64::NAN };
    s.idp = ratio(s.idtp, s.hypotheses);
    s.idr = ratio(s.idtp, s.objects);
    s.idf1 = ratio(2 * s.idtp, s.objects + s.hypotheses);
    s.gt_ids = gids.len();
    s.hyp_ids = hids.len();
    for (present, matched) in gt_frames.values() {
        let r = *matched as f64 / *present as f64;
        if r >= 0.8 {
            s.mostly_tracked += 1;
        } else if r < 0.2 {
            s.mostly_lost += 1;
        }
    }
    (s, per_frame)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn o(id: u64, x: f64) -> MotObject {
        MotObject {
            id,
            xy: [x, 0.0],
            ignore: false,
        }
    }

    #[test]
    fn perfect_tracks_score_one() {
        let frames: Vec<MotFrame> = (0..10)
            .map(|k| MotFrame {
                gt: vec![o(1, k as f64), o(2, 50.0 - k as f64)],
                hyp: vec![o(7, k as f64 + 0.1), o(9, 50.0 - k as f64)],
            })
            .collect();
        let s = evaluate(&frames, 1.0);
        assert_eq!(
            (s.matches, s.misses, s.false_positives, s.id_switches),
            (20, 0, 0, 0)
        );
        assert_eq!(s.mota, 1.0);
        assert_eq!(s.idf1, 1.0);
        assert!((s.motp_m - 0.05).abs() < 1e-12);
        assert_eq!(s.mostly_tracked, 2);
    }

    #[test]
    fn a_switch_a_miss_and_a_false_positive() {
        // Object 1 tracked by hypothesis 7 for 5 frames, then by 8 for 5 (one switch); one
        // frame without any hypothesis (a miss), one stray hypothesis far away (a false
        // positive).
        let mut frames: Vec<MotFrame> = (0..10)
            .map(|k| MotFrame {
                gt: vec![o(1, k as f64)],
                hyp: vec![o(if k < 5 { 7 } else { 8 }, k as f64)],
            })
            .collect();
        frames.push(MotFrame {
            gt: vec![o(1, 10.0)],
            hyp: vec![o(9, 30.0)],
        });
        let s = evaluate(&frames, 1.0);
        assert_eq!(
            (s.matches, s.misses, s.false_positives, s.id_switches),
            (10, 1, 1, 1)
        );
        assert!((s.mota - (1.0 - 3.0 / 11.0)).abs() < 1e-12);
        // IDF1: object 1 (11 frames) best shares 5 frames with 7 or 8; 11 hypotheses.
        assert_eq!(s.idtp, 5);
        assert!((s.idf1 - 10.0 / 22.0).abs() < 1e-12);
    }

    #[test]
    fn a_pairing_is_kept_across_frames_the_object_is_absent_from() {
        // Object 1 is in every other frame (one camera's; the other camera's frames between
        // do not see it). Hypothesis 7 follows it; from frame 2 on hypothesis 8 is nearer, but
        // 7 stays within the distance: no switch, as py-motmetrics counts it.
        let frames: Vec<MotFrame> = (0..6)
            .map(|k| {
                if k % 2 == 1 {
                    return MotFrame {
                        gt: vec![o(2, 50.0)],
                        hyp: vec![o(9, 50.0)],
                    };
                }
                let mut hyp = vec![o(7, k as f64 + 0.8)];
                if k >= 2 {
                    hyp.push(o(8, k as f64 + 0.1));
                }
                MotFrame {
                    gt: vec![o(1, k as f64)],
                    hyp,
                }
            })
            .collect();
        let (s, matches) = evaluate_with_matches(&frames, 1.0);
        assert_eq!(s.id_switches, 0);
        assert_eq!(matches[4], vec![(1, 7)]);
        assert_eq!(s.false_positives, 2);
    }

    #[test]
    fn ignored_objects_and_their_hypotheses_are_removed() {
        let frames = vec![MotFrame {
            gt: vec![
                o(1, 0.0),
                MotObject {
                    ignore: true,
                    ..o(2, 10.0)
                },
            ],
            hyp: vec![o(5, 0.0), o(6, 10.2), o(7, 40.0)],
        }];
        let s = evaluate(&frames, 1.0);
        assert_eq!(
            (s.objects, s.hypotheses, s.matches, s.false_positives),
            (1, 2, 1, 1)
        );
    }
}
