//! HOTA (Luiten et al. 2021, "HOTA: A Higher Order Metric for Evaluating Multi-Object
//! Tracking"), on ground points, computed the way TrackEval computes it so that the two agree on
//! the same input (a test runs both).
//!
//! The similarity of an object and a hypothesis `d` metres apart is `S = max(0, 1 - d / d_max)`
//! (HOTA is defined for any similarity in [0, 1]; TrackEval uses IoU for boxes, a distance for
//! points). For each localisation threshold `alpha` in 0.05, 0.10, ..., 0.95:
//!
//! ```text
//!   matching  per frame, the one-to-one assignment maximising sum A(i, j) * S(i, j), where
//!             A(i, j) is the identities' global alignment (the Jaccard index of their
//!             frames, weighted by S, over the whole sequence); pairs with S >= alpha count
//!   DetA      = |TP| / (|TP| + |FN| + |FP|)
//!   AssA      = 1/|TP| sum over TP c of |TPA(c)| / (|TPA(c)| + |FNA(c)| + |FPA(c)|)
//!             (TPA(c): the matches of c's object and hypothesis identities in any frame)
//!   HOTA      = sqrt(DetA * AssA)
//! ```
//!
//! and each figure is the mean over the 19 thresholds. LocA is the mean similarity of the
//! matches. Frames are taken with their ignored objects already removed
//! ([`super::mot::remove_ignored`]), as MOTChallenge's preprocessing does for both metrics.

use super::mot::MotFrame;
use crate::geometry::assignment::{self, CostMatrix};
use std::collections::HashMap;

/// HOTA and its parts, each the mean over the thresholds, and per threshold.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct Hota {
    /// HOTA, the geometric mean of DetA and AssA, averaged over the thresholds.
    pub hota: f64,
    /// Detection accuracy.
    pub deta: f64,
    /// Association accuracy.
    pub assa: f64,
    /// Detection recall.
    pub detre: f64,
    /// Detection precision.
    pub detpr: f64,
    /// Localization accuracy (mean similarity of the matches).
    pub loca: f64,
    /// The similarity thresholds alpha.
    pub alphas: Vec<f64>,
    /// HOTA at each threshold.
    pub hota_per_alpha: Vec<f64>,
}

/// The thresholds, as `numpy.arange(0.05, 0.99, 0.05)` gives them.
pub fn alphas() -> Vec<f64> {
    (0..19).map(|k| 0.05 + k as f64 * 0.05).collect()
}

fn similarity(a: [f64; 2], b: [f64; 2], max_distance_m: f64) -> f64 {
    let d = ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt();
    (1.0 - d / max_distance_m).max(0.0)
}

/// HOTA of `frames` (ignored objects already removed), similarity zero at `max_distance_m`.
pub fn hota(frames: &[MotFrame], max_distance_m: f64) -> Hota {
    let alphas = alphas();
    let na = alphas.len();
    let (mut gt_index, mut hyp_index) = (HashMap::new(), HashMap::new());
    for f in frames {
        for g in &f.gt {
            let n = gt_index.len();
            gt_index.entry(g.id).or_insert(n);
        }
        for h in &f.hyp {
            let n = hyp_index.len();
            hyp_index.entry(h.id).or_insert(n);
        }
    }
    let (ng, nh) = (gt_index.len(), hyp_index.len());
    let (n_gt_dets, n_hyp_dets): (usize, usize) = frames
        .iter()
        .fold((0, 0), |(a, b), f| (a + f.gt.len(), b + f.hyp.len()));
    let mut out = Hota {
        alphas: alphas.clone(),
        ..Default::default()
    };
    if n_gt_dets == 0 || n_hyp_dets == 0 {
        // TrackEval: all misses or all false positives; LocA 1.
        out.loca = 1.0;
        out.hota_per_alpha = vec![0.0; na];
        return out;
    }
    let sims: Vec<Vec<f64>> = frames
        .iter()
        .map(|f| {
            let mut s = Vec::with_capacity(f.gt.len() * f.hyp.len());
            for g in &f.gt {
                for h in &f.hyp {
                    s.push(similarity(g.xy, h.xy, max_distance_m));
                }
            }
            s
        })
        .collect();
    // Global alignment of identities.
    let mut potential = vec![0.0; ng * nh];
    let mut gt_count = vec![0.0; ng];
    let mut hyp_count = vec![0.0; nh];
    for (f, s) in frames.iter().zip(&sims) {
        let m = f.hyp.len();
        let row_sum: Vec<f64> = (0..f.gt.len())
            .map(|i| s[i * m..(i + 1) * m].iter().sum())
            .collect();
        let col_sum: Vec<f64> = (0..m)
            .map(|j| (0..f.gt.len()).map(|i| s[i * m + j]).sum())
            .collect();
        for (i, g) in f.gt.iter().enumerate() {
            for (j, h) in f.hyp.iter().enumerate() {
                let denom = row_sum[i] + col_sum[j] - s[i * m + j];
                if denom > f64::EPSILON {
                    potential[gt_index[&g.id] * nh + hyp_index[&h.id]] += s[i * m + j] / denom;
                }
            }
        }
        for g in &f.gt {
            gt_count[gt_index[&g.id]] += 1.0;
        }
        for h in &f.hyp {
            hyp_count[hyp_index[&h.id]] += 1.0;
        }
    }
    let alignment: Vec<f64> = (0..ng * nh)
        .map(|k| {
            let (i, j) = (k / nh, k % nh);
            potential[k] / (gt_count[i] + hyp_count[j] - potential[k])
        })
        .collect();
    let mut tp = vec![0usize; na];
    let mut fn_ = vec![0usize; na];
    let mut fp = vec![0usize; na];
    let mut loc = vec![0.0; na];
    let mut matches: Vec<HashMap<(usize, usize), f64>> = vec![HashMap::new(); na];
    for (f, s) in frames.iter().zip(&sims) {
        let (n, m) = (f.gt.len(), f.hyp.len());
        if n == 0 || m == 0 {
            for a in 0..na {
                fp[a] += m;
                fn_[a] += n;
            }
            continue;
        }
        // Maximise the score over a complete bipartite graph (as scipy's
        // linear_sum_assignment does): every pair allowed, cost = -score.
        let mut c = CostMatrix::forbidden(n, m);
        for (i, g) in f.gt.iter().enumerate() {
            for (j, h) in f.hyp.iter().enumerate() {
                let gi = gt_index[&g.id];
                let hj = hyp_index[&h.id];
                c.set(i, j, -alignment[gi * nh + hj] * s[i * m + j]);
            }
        }
        let pairs: Vec<(usize, usize)> = assignment::solve(&c)
            .into_iter()
            .enumerate()
            .filter_map(|(i, j)| j.map(|j| (i, j)))
            .collect();
        for (a, alpha) in alphas.iter().enumerate() {
            let mut k = 0;
            for &(i, j) in &pairs {
                let sim = s[i * m + j];
                if sim >= alpha - f64::EPSILON {
                    k += 1;
                    loc[a] += sim;
                    let key = (gt_index[&f.gt[i].id], hyp_index[&f.hyp[j].id]);
                    *matches[a].entry(key).or_default() += 1.0;
                }
            }
            tp[a] += k;
            fn_[a] += n - k;
            fp[a] += m - k;
        }
    }
    let mut sum = Hota::default();
    for a in 0..na {
        let t = tp[a] as f64;
        let assa = matches[a]
            .iter()
            .map(|(&(i, j), &c)| c * c / (gt_count[i] + hyp_count[j] - c).max(1.0))
            .sum::<f64>()
            / t.max(1.0);
        let deta = t / ((tp[a] + fn_[a] + fp[a]) as f64).max(1.0);
        let h = (deta * assa).sqrt();
        out.hota_per_alpha.push(h);
        sum.hota += h;
        sum.deta += deta;
        sum.assa += assa;
        sum.detre += t / ((tp[a] + fn_[a]) as f64).max(1.0);
        sum.detpr += t / ((tp[a] + fp[a]) as f64).max(1.0);
        sum.loca += loc[a].max(1e-10) / t.max(1e-10);
    }
    let k = na as f64;
    out.hota = sum.hota / k;
    out.deta = sum.deta / k;
    out.assa = sum.assa / k;
    out.detre = sum.detre / k;
    out.detpr = sum.detpr / k;
    out.loca = sum.loca / k;
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eval::mot::MotObject;

    fn o(id: u64, x: f64) -> MotObject {
        MotObject {
            id,
            xy: [x, 0.0],
            ignore: false,
        }
    }

    #[test]
    fn exact_tracks_score_one_and_an_offset_lowers_only_the_thresholds_it_fails() {
        let frames: Vec<MotFrame> = (0..10)
            .map(|k| MotFrame {
                gt: vec![o(1, k as f64), o(2, 50.0 - k as f64)],
                hyp: vec![o(7, k as f64), o(9, 50.0 - k as f64)],
            })
            .collect();
        let h = hota(&frames, 2.0);
        assert!((h.hota - 1.0).abs() < 1e-12 && (h.loca - 1.0).abs() < 1e-12);
        // Every hypothesis 0.55 m off: similarity 0.725, so matched at alpha <= 0.70 (14 of 19
        // thresholds) and all misses and false positives above.
        let off: Vec<MotFrame> = frames
            .iter()
            .map(|f| MotFrame {
                gt: f.gt.clone(),
                hyp: f.hyp.iter().map(|h| o(h.id, h.xy[0] + 0.55)).collect(),
            })
            .collect();
        let h = hota(&off, 2.0);
        assert!((h.hota - 14.0 / 19.0).abs() < 1e-12, "{h:?}");
        assert!(
            (h.loca - (14.0 * 0.725 + 5.0) / 19.0).abs() < 1e-12,
            "{h:?}"
        );
    }

    #[test]
    fn an_identity_switch_halves_association() {
        // One object, tracked by 7 for half its frames and by 8 for the rest: every frame a
        // detection match (DetA 1), each match's association 5 / (10 + 5 - 5) = 0.5.
        let frames: Vec<MotFrame> = (0..10)
            .map(|k| MotFrame {
                gt: vec![o(1, k as f64)],
                hyp: vec![o(if k < 5 { 7 } else { 8 }, k as f64)],
            })
            .collect();
        let h = hota(&frames, 2.0);
        assert!((h.deta - 1.0).abs() < 1e-12);
        assert!((h.assa - 0.5).abs() < 1e-12);
        assert!((h.hota - 0.5f64.sqrt()).abs() < 1e-12);
    }
}
