//! RANSAC consensus shared by the robust estimators (similarities, homographies): minimal samples
//! (every k-subset in lexicographic order when there are no more of them than the iteration
//! budget, otherwise seeded random ones), the largest consensus set with ties broken by the
//! smaller truncated residual sum, then refits on the consensus until the inlier set settles.

use rand::SeedableRng;

/// Why no consensus was returned.
#[derive(Debug, PartialEq)]
pub(crate) enum ConsensusError<E> {
    /// The best model had fewer than `k` inliers.
    TooFew { best: usize },
    /// A refit on the consensus set failed.
    Fit(E),
}

/// The problem: `n` correspondences, minimal samples of `k`.
pub(crate) struct Problem {
    pub n: usize,
    pub k: usize,
    pub threshold: f64,
    pub iterations: usize,
    pub seed: u64,
}

/// Calls `f` with every k-subset of `0..n` in lexicographic order (the order of nested loops).
fn for_each_subset(n: usize, k: usize, f: &mut impl FnMut(&[usize])) {
    if k > n {
        return;
    }
    let mut idx: Vec<usize> = (0..k).collect();
    loop {
        f(&idx);
        // The rightmost index that can still move.
        let Some(i) = (0..k).rev().find(|&i| idx[i] < n - k + i) else {
            return;
        };
        idx[i] += 1;
        for j in i + 1..k {
            idx[j] = idx[j - 1] + 1;
        }
    }
}

fn n_choose_k(n: usize, k: usize) -> usize {
    (0..k).fold(1usize, |c, i| c.saturating_mul(n - i) / (i + 1))
}

/// Runs the consensus from `start` (the model fitted on all correspondences). `minimal` fits a
/// sample (`None` for a degenerate one), `refit` fits the inlier indices, `residuals` gives every
/// correspondence's residual under a model. Returns the refitted model and its inlier flags.
pub(crate) fn consensus<T, E>(
    p: &Problem,
    start: T,
    minimal: impl Fn(&[usize]) -> Option<T>,
    refit: impl Fn(&[usize]) -> Result<T, E>,
    residuals: impl Fn(&T) -> Vec<f64>,
) -> Result<(T, Vec<bool>), ConsensusError<E>> {
    let score = |m: &T| {
        let r = residuals(m);
        let inl: Vec<bool> = r.iter().map(|x| *x < p.threshold).collect();
        let cost: f64 = r.iter().map(|x| x.min(p.threshold)).sum();
        (inl.iter().filter(|b| **b).count(), cost, inl)
    };
    let (mut best_n, mut best_cost, mut best_inl) = score(&start);
    let mut try_sample = |idx: &[usize]| {
        if let Some(m) = minimal(idx) {
            let (k, c, inl) = score(&m);
            if k > best_n || (k == best_n && c < best_cost) {
                (best_n, best_cost, best_inl) = (k, c, inl);
            }
        }
    };
    if n_choose_k(p.n, p.k) <= p.iterations {
        for_each_subset(p.n, p.k, &mut try_sample);
    } else {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(p.seed);
        for _ in 0..p.iterations {
            let v = rand::seq::index::sample(&mut rng, p.n, p.k).into_vec();
            try_sample(&v);
        }
    }
    if best_n < p.k {
        return Err(ConsensusError::TooFew { best: best_n });
    }
    let mut inliers = best_inl;
    let mut model = start;
    for _ in 0..10 {
        let idx: Vec<usize> = (0..p.n).filter(|&i| inliers[i]).collect();
        model = refit(&idx).map_err(ConsensusError::Fit)?;
        let next: Vec<bool> = residuals(&model).iter().map(|x| *x < p.threshold).collect();
        if next == inliers || next.iter().filter(|b| **b).count() < p.k {
            break;
        }
        inliers = next;
    }
    Ok((model, inliers))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn subsets_come_in_nested_loop_order() {
        let mut got = Vec::new();
        for_each_subset(5, 3, &mut |s| got.push(s.to_vec()));
        let mut want = Vec::new();
        for a in 0..5 {
            for b in a + 1..5 {
                for c in b + 1..5 {
                    want.push(vec![a, b, c]);
                }
            }
        }
        assert_eq!(got, want);
        assert_eq!(n_choose_k(5, 3), 10);
        assert_eq!(n_choose_k(20, 4), 4845);
        let mut count = 0;
        for_each_subset(3, 4, &mut |_| count += 1);
        assert_eq!(count, 0);
    }
}
