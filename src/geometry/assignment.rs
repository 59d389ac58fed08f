//! The linear assignment problem (the Hungarian method's problem): rows to columns, each at
//! most once, at least total cost. Shortest augmenting paths with potentials (the
//! Jonker-Volgenant / Kuhn-Munkres O(n^2 m) form), on a rectangular matrix; forbidden pairs
//! (infinite or NaN cost) are never assigned, so a gate is a cost of `f64::INFINITY`.

/// A row-major `rows x cols` cost matrix.
#[derive(Clone, Debug, PartialEq)]
pub struct CostMatrix {
    /// Rows (tracks).
    pub rows: usize,
    /// Columns (detections).
    pub cols: usize,
    /// The costs, row-major; infinite or NaN where a pair is forbidden.
    pub cost: Vec<f64>,
}

impl CostMatrix {
    /// Every pair forbidden.
    pub fn forbidden(rows: usize, cols: usize) -> CostMatrix {
        CostMatrix {
            rows,
            cols,
            cost: vec![f64::INFINITY; rows * cols],
        }
    }

    /// The cost of row `r` and column `c`.
    pub fn get(&self, r: usize, c: usize) -> f64 {
        self.cost[r * self.cols + c]
    }

    /// Sets the cost of row `r` and column `c`.
    pub fn set(&mut self, r: usize, c: usize, v: f64) {
        self.cost[r * self.cols + c] = v;
    }
}

/// The column of each row (`None`: unassigned), minimising the total cost over allowed pairs.
/// Among assignments, the most pairs are made first (a forbidden pair costs more than any
/// allowed total), then the least cost.
///
/// Solved per connected component of the allowed pairs (rows and columns linked by a finite
/// cost): the objective is a sum over components, so each one's optimum is the whole's. A
/// tracker's gated matrix is mostly forbidden (200 tracks x 200 detections fall apart into
/// components of one to a few pairs), and the dense method's O(n^2 m) is paid per component.
pub fn solve(m: &CostMatrix) -> Vec<Option<usize>> {
    let mut out = vec![None; m.rows];
    if m.rows == 0 || m.cols == 0 {
        return out;
    }
    // Union-find over rows (0..rows) and columns (rows..rows + cols).
    let mut parent: Vec<usize> = (0..m.rows + m.cols).collect();
    fn root(parent: &mut [usize], mut a: usize) -> usize {
        while parent[a] != a {
            parent[a] = parent[parent[a]];
            a = parent[a];
        }
        a
    }
    for r in 0..m.rows {
        for c in 0..m.cols {
            if m.get(r, c).is_finite() {
                let (a, b) = (root(&mut parent, r), root(&mut parent, m.rows + c));
                if a != b {
                    parent[a.max(b)] = a.min(b);
                }
            }
        }
    }
    // Rows and columns of each component, by root, in index order.
    let mut rows_of: Vec<Vec<usize>> = vec![Vec::new(); m.rows + m.cols];
    let mut cols_of: Vec<Vec<usize>> = vec![Vec::new(); m.rows + m.cols];
    for r in 0..m.rows {
        let k = root(&mut parent, r);
        rows_of[k].push(r);
    }
    for c in 0..m.cols {
        let k = root(&mut parent, m.rows + c);
        cols_of[k].push(c);
    }
    for (rows, cols) in rows_of.iter().zip(&cols_of) {
        match (rows.len(), cols.len()) {
            (0, _) | (_, 0) => {}
            // A lone pair: allowed, since it is linked.
            (1, 1) => out[rows[0]] = Some(cols[0]),
            _ => {
                let mut sub = CostMatrix::forbidden(rows.len(), cols.len());
                for (i, &r) in rows.iter().enumerate() {
                    for (j, &c) in cols.iter().enumerate() {
                        sub.set(i, j, m.get(r, c));
                    }
                }
                for (i, a) in solve_dense(&sub).into_iter().enumerate() {
                    out[rows[i]] = a.map(|j| cols[j]);
                }
            }
        }
    }
    out
}

/// [`solve`] on the whole matrix at once (what it runs per component).
fn solve_dense(m: &CostMatrix) -> Vec<Option<usize>> {
    if m.rows == 0 || m.cols == 0 {
        return vec![None; m.rows];
    }
    // Forbidden pairs become one cost larger than any sum of allowed ones.
    let allowed_max = m
        .cost
        .iter()
        .filter(|c| c.is_finite())
        .fold(0.0f64, |a, c| a.max(c.abs()));
    let big = (allowed_max + 1.0) * (m.rows.min(m.cols) as f64 + 1.0) * 4.0;
    let transpose = m.rows > m.cols;
    let (n, k) = if transpose {
        (m.cols, m.rows)
    } else {
        (m.rows, m.cols)
    };
    let at = |i: usize, j: usize| -> f64 {
        let c = if transpose { m.get(j, i) } else { m.get(i, j) };
        if c.is_finite() {
            c
        } else {
            big
        }
    };
    // 1-based potentials u (rows), v (columns); way/p as in the classic formulation.
    let mut u = vec![0.0; n + 1];
    let mut v = vec![0.0; k + 1];
    let mut p = vec![0usize; k + 1]; // p[j]: row assigned to column j (0 = none)
    let mut way = vec![0usize; k + 1];
    let mut minv = vec![0.0; k + 1];
    let mut used = vec![false; k + 1];
    for i in 1..=n {
        p[0] = i;
        let mut j0 = 0usize;
        minv.iter_mut().for_each(|x| *x = f64::INFINITY);
        used.iter_mut().for_each(|x| *x = false);
        loop {
            used[j0] = true;
            let i0 = p[j0];
            let mut delta = f64::INFINITY;
            let mut j1 = 0usize;
            for j in 1..=k {
                if !used[j] {
                    let cur = at(i0 - 1, j - 1) - u[i0] - v[j];
                    if cur < minv[j] {
                        minv[j] = cur;
                        way[j] = j0;
                    }
                    if minv[j] < delta {
                        delta = minv[j];
                        j1 = j;
                    }
                }
            }
            for j in 0..=k {
                if used[j] {
                    u[p[j]] += delta;
                    v[j] -= delta;
                } else {
                    minv[j] -= delta;
                }
            }
            j0 = j1;
            if p[j0] == 0 {
                break;
            }
        }
        loop {
            let j1 = way[j0];
            p[j0] = p[j1];
            j0 = j1;
            if j0 == 0 {
                break;
            }
        }
    }
    let mut out = vec![None; m.rows];
    for (j, &row) in p.iter().enumerate().skip(1) {
        if row == 0 {
            continue;
        }
        let (r, c) = if transpose {
            (j - 1, row - 1)
        } else {
            (row - 1, j - 1)
        };
        if m.get(r, c).is_finite() {
            out[r] = Some(c);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// Every assignment by brute force: the least cost among those with the most allowed pairs.
    fn brute(m: &CostMatrix) -> (usize, f64) {
        fn rec(
            m: &CostMatrix,
            r: usize,
            used: &mut Vec<bool>,
            n: usize,
            c: f64,
            best: &mut (usize, f64),
        ) {
            if r == m.rows {
                if n > best.0 || (n == best.0 && c < best.1 - 1e-12) {
                    *best = (n, c);
                }
                return;
            }
            rec(m, r + 1, used, n, c, best);
            for j in 0..m.cols {
                let x = m.get(r, j);
                if !used[j] && x.is_finite() {
                    used[j] = true;
                    rec(m, r + 1, used, n + 1, c + x, best);
                    used[j] = false;
                }
            }
        }
        let mut best = (0, f64::INFINITY);
        rec(m, 0, &mut vec![false; m.cols], 0, 0.0, &mut best);
        best
    }

    /// The pairs an assignment makes and their total cost; panics on a forbidden pair or a
    /// column assigned twice.
    fn tally(m: &CostMatrix, a: &[Option<usize>]) -> (usize, f64) {
        let mut seen = vec![false; m.cols];
        let (mut n, mut cost) = (0, 0.0);
        for (r, c) in a.iter().enumerate() {
            if let Some(c) = c {
                assert!(m.get(r, *c).is_finite(), "a forbidden pair");
                assert!(!seen[*c], "column {c} twice");
                seen[*c] = true;
                n += 1;
                cost += m.get(r, *c);
            }
        }
        (n, cost)
    }

    /// A random matrix of up to `max_side - 1` rows and columns, its allowed pairs (costs in
    /// [-1, 3)) those `allow` picks.
    fn random_gated(
        rng: &mut rand_chacha::ChaCha8Rng,
        max_side: usize,
        allow: &dyn Fn(&mut rand_chacha::ChaCha8Rng, usize, usize) -> bool,
    ) -> CostMatrix {
        let rows = rng.gen_range(0..max_side);
        let cols = rng.gen_range(0..max_side);
        let mut m = CostMatrix::forbidden(rows, cols);
        for r in 0..rows {
            for c in 0..cols {
                if allow(rng, r, c) {
                    m.set(r, c, rng.gen_range(-1.0..3.0));
                }
            }
        }
        m
    }

    /// A matrix of up to 5 x 5 (possibly empty), each pair allowed (cost in [-1, 3)) or not.
    fn gated_matrix() -> impl proptest::strategy::Strategy<Value = CostMatrix> {
        use proptest::prelude::*;
        (0usize..6, 0usize..6).prop_flat_map(|(rows, cols)| {
            proptest::collection::vec(
                prop_oneof![7 => -1.0f64..3.0, 3 => Just(f64::INFINITY)],
                rows * cols,
            )
            .prop_map(move |cost| CostMatrix { rows, cols, cost })
        })
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(400))]

        /// The most pairs, then the least cost, as brute force finds them.
        #[test]
        fn matches_brute_force_on_random_gated_matrices(m in gated_matrix()) {
            let (n, cost) = tally(&m, &solve(&m));
            let (bn, bc) = brute(&m);
            proptest::prop_assert_eq!(n, bn);
            proptest::prop_assert!(n == 0 || (cost - bc).abs() < 1e-9, "{} vs {}", cost, bc);
        }
    }

    /// Per component and at once: the same number of pairs and the same cost, on sparse
    /// gated matrices of the tracker's shape (most pairs forbidden, a few chains and clusters).
    #[test]
    fn components_give_the_dense_optimum() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(21);
        for _ in 0..200 {
            let m = random_gated(&mut rng, 40, &|rng, r, c| {
                let near = (r as i64 - c as i64).abs() <= 1;
                (near && rng.gen_bool(0.6)) || rng.gen_bool(0.01)
            });
            let (n, cost) = tally(&m, &solve(&m));
            let (dn, dcost) = tally(&m, &solve_dense(&m));
            assert_eq!(n, dn);
            assert!((cost - dcost).abs() < 1e-9, "{cost} vs {dcost}");
        }
    }

    #[test]
    fn empty_and_all_forbidden() {
        assert_eq!(solve(&CostMatrix::forbidden(3, 0)), vec![None; 3]);
        assert_eq!(solve(&CostMatrix::forbidden(2, 3)), vec![None; 2]);
    }
}
