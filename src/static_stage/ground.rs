//! The ground the road users stand on, modelled from the registered cloud (local ENU, metres):
//! a robust plane, and where the road is not flat a height field.
//!
//! - Plane: RANSAC on 3-point samples (inlier band 5 cm) among the lowest points, then a total
//!   least-squares refit on the inliers (the smallest eigenvector of their covariance). A plane is
//!   enough for most intersections; the height field catches crowns, grades and curbs.
//! - Height field: a grid (default 1 m cells) whose cell height is the median of the ground points
//!   in it (robust to a parked car's roof points if the labels missed them), then a 3x3 median of
//!   the valid neighbours to smooth it, with its RMS residual. Outside the covered cells,
//!   `height_at` says `None` and callers fall back to the plane.
//!
//! Also labels clouds that come without labels: ground against non-ground by height above the
//! ground model, and bright paint on the ground as road marking.

use crate::domain::SemanticClass;
use crate::geometry::median;
use nalgebra::{Matrix3, Vector3};
use rand::{Rng, SeedableRng};

/// `n . p = d` with `n` a unit normal pointing up.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Plane {
    /// Unit normal, pointing up.
    pub normal: Vector3<f64>,
    /// The plane's offset along the normal, m.
    pub d: f64,
}

impl Plane {
    /// Height of the plane at (x, y).
    pub fn height_at(&self, x: f64, y: f64) -> f64 {
        (self.d - self.normal.x * x - self.normal.y * y) / self.normal.z
    }
    /// Tilt from horizontal, degrees.
    pub fn tilt_deg(&self) -> f64 {
        self.normal.z.clamp(-1.0, 1.0).acos().to_degrees()
    }
}

/// Settings of the ground model.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GroundOptions {
    /// RANSAC inlier band around the plane, metres.
    pub plane_band_m: f64,
    /// Height-field cell size, metres.
    pub cell_m: f64,
    /// Points higher than this above the ground are not ground, metres.
    pub ground_band_m: f64,
    /// Seed of the RANSAC samples.
    pub seed: u64,
}

impl Default for GroundOptions {
    fn default() -> Self {
        GroundOptions {
            plane_band_m: 0.05,
            cell_m: 1.0,
            ground_band_m: 0.25,
            seed: 0,
        }
    }
}

/// A grid of ground heights.
#[derive(Clone, Debug, PartialEq)]
pub struct HeightField {
    /// x of the first cell's corner, m.
    pub x0: f64,
    /// y of the first cell's corner, m.
    pub y0: f64,
    /// Cell size, m.
    pub cell_m: f64,
    /// Cells along x.
    pub nx: usize,
    /// Cells along y.
    pub ny: usize,
    /// Row-major (y then x); NaN where the cloud has no ground.
    pub heights: Vec<f64>,
}

impl HeightField {
    /// Neighbouring cells further apart than this are a step (a curb), not a slope.
    pub const STEP_M: f64 = 0.06;

    fn cell(&self, x: f64, y: f64) -> Option<(usize, usize)> {
        let (i, j) = ((x - self.x0) / self.cell_m, (y - self.y0) / self.cell_m);
        (i >= 0.0 && j >= 0.0 && (i as usize) < self.nx && (j as usize) < self.ny)
            .then_some((i as usize, j as usize))
    }
    /// Ground height at (x, y): bilinear between cell centres where all four are covered and
    /// within [`HeightField::STEP_M`] of each other, the cell's own height otherwise (across a
    /// curb, interpolation would put a road user by the kerb 7 cm up in the air, and its
    /// footprint, lifted along the viewing rays, half a metre away), `None` outside the covered
    /// cells.
    pub fn height_at(&self, x: f64, y: f64) -> Option<f64> {
        let (ci, cj) = self.cell(x, y)?;
        let own = self.heights[cj * self.nx + ci];
        if own.is_nan() {
            return None;
        }
        let u = (x - self.x0) / self.cell_m - 0.5;
        let v = (y - self.y0) / self.cell_m - 0.5;
        let (i0, j0) = (u.floor(), v.floor());
        if i0 < 0.0 || j0 < 0.0 || i0 as usize + 1 >= self.nx || j0 as usize + 1 >= self.ny {
            return Some(own);
        }
        let (i0, j0) = (i0 as usize, j0 as usize);
        let h = |i: usize, j: usize| self.heights[j * self.nx + i];
        let q = [h(i0, j0), h(i0 + 1, j0), h(i0, j0 + 1), h(i0 + 1, j0 + 1)];
        if q.iter().any(|v| v.is_nan()) {
            return Some(own);
        }
        let (lo, hi) = q
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
                (a.min(*v), b.max(*v))
            });
        if hi - lo > Self::STEP_M {
            return Some(own);
        }
        let (fu, fv) = (u - i0 as f64, v - j0 as f64);
        Some((q[0] * (1.0 - fu) + q[1] * fu) * (1.0 - fv) + (q[2] * (1.0 - fu) + q[3] * fu) * fv)
    }
    /// [`HeightField::height_at`], or where that cell is not covered (a sparse cloud, a spot
    /// hidden from the SfM cameras) the height of the nearest covered cell within `radius_m`.
    pub fn height_near(&self, x: f64, y: f64, radius_m: f64) -> Option<f64> {
        if let Some(h) = self.height_at(x, y) {
            return Some(h);
        }
        let (i, j) = ((x - self.x0) / self.cell_m, (y - self.y0) / self.cell_m);
        let r = (radius_m / self.cell_m).ceil() as i64;
        let (ci, cj) = (i.floor() as i64, j.floor() as i64);
        let mut best: Option<(f64, f64)> = None;
        for dj in -r..=r {
            for di in -r..=r {
                let (a, b) = (ci + di, cj + dj);
                if a < 0 || b < 0 || a as usize >= self.nx || b as usize >= self.ny {
                    continue;
                }
                let h = self.heights[b as usize * self.nx + a as usize];
                let d2 = ((a as f64 + 0.5 - i).powi(2) + (b as f64 + 0.5 - j).powi(2))
                    * self.cell_m
                    * self.cell_m;
                if !h.is_nan() && d2 <= radius_m * radius_m && best.is_none_or(|(bd, _)| d2 < bd) {
                    best = Some((d2, h));
                }
            }
        }
        best.map(|(_, h)| h)
    }

    /// Cells with a height.
    pub fn covered_cells(&self) -> usize {
        self.heights.iter().filter(|h| !h.is_nan()).count()
    }
}

/// The ground model and how well it fits.
#[derive(Clone, Debug, PartialEq)]
pub struct GroundModel {
    /// The ground plane.
    pub plane: Plane,
    /// RMS distance of the plane's inliers to it, metres.
    pub plane_rms_m: f64,
    /// The height field.
    pub field: HeightField,
    /// RMS of ground points' heights above the height field, metres.
    pub field_rms_m: f64,
    /// Ground points used.
    pub ground_points: usize,
}

impl GroundModel {
    /// Ground height at (x, y): the height field where it covers, the plane elsewhere.
    pub fn height_at(&self, x: f64, y: f64) -> f64 {
        self.field
            .height_at(x, y)
            .unwrap_or_else(|| self.plane.height_at(x, y))
    }
}

fn fit_plane_tls(pts: &[Vector3<f64>]) -> Option<Plane> {
    if pts.len() < 3 {
        return None;
    }
    let c = pts.iter().sum::<Vector3<f64>>() / pts.len() as f64;
    let cov = pts
        .iter()
        .fold(Matrix3::zeros(), |a, p| a + (p - c) * (p - c).transpose());
    let e = cov.symmetric_eigen();
    let k = e.eigenvalues.imin();
    let mut n: Vector3<f64> = e.eigenvectors.column(k).into_owned();
    if n.z < 0.0 {
        n = -n;
    }
    (n.z > 0.2).then(|| Plane {
        normal: n,
        d: n.dot(&c),
    })
}

/// Fits the ground model to points (ENU). `is_ground` marks points known to be ground (from
/// labels): the plane is fitted to them, and the height field takes them and any other point
/// within `ground_band_m` of the plane. Without it, every point is a candidate.
pub fn fit(
    points: &[[f64; 3]],
    is_ground: Option<&[bool]>,
    opts: &GroundOptions,
) -> Option<GroundModel> {
    let all: Vec<Vector3<f64>> = points.iter().map(|p| Vector3::from(*p)).collect();
    let known: Vec<bool> = match is_ground {
        Some(g) => g.to_vec(),
        None => vec![false; points.len()],
    };
    let mut cand: Vec<Vector3<f64>> = all
        .iter()
        .zip(&known)
        .filter(|(_, k)| **k)
        .map(|(p, _)| *p)
        .collect();
    if cand.len() < 1000 {
        cand = all.clone();
    }
    if cand.len() < 3 {
        return None;
    }
    // RANSAC on a subsample (a few hundred thousand points decide a plane as well as millions).
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(opts.seed);
    let step = (cand.len() / 200_000).max(1);
    let sample: Vec<Vector3<f64>> = cand.iter().step_by(step).copied().collect();
    let mut best: Option<(usize, Plane)> = None;
    for _ in 0..300 {
        let a = sample[rng.gen_range(0..sample.len())];
        let b = sample[rng.gen_range(0..sample.len())];
        let c = sample[rng.gen_range(0..sample.len())];
        let n = (b - a).cross(&(c - a));
        if n.norm() < 1e-9 {
            continue;
        }
        let mut n = n.normalize();
        if n.z < 0.0 {
            n = -n;
        }
        if n.z < 0.8 {
            continue; // a wall or a pole, not a road
        }
        let pl = Plane {
            normal: n,
            d: n.dot(&a),
        };
        let count = sample
            .iter()
            .filter(|p| (pl.normal.dot(p) - pl.d).abs() < opts.plane_band_m)
            .count();
        if best.is_none_or(|(k, _)| count > k) {
            best = Some((count, pl));
        }
    }
    let (_, mut plane) = best?;
    for _ in 0..3 {
        let inl: Vec<Vector3<f64>> = cand
            .iter()
            .filter(|p| (plane.normal.dot(p) - plane.d).abs() < opts.plane_band_m)
            .copied()
            .collect();
        plane = fit_plane_tls(&inl)?;
    }
    let inl: Vec<f64> = cand
        .iter()
        .map(|p| plane.normal.dot(p) - plane.d)
        .filter(|r| r.abs() < opts.plane_band_m)
        .collect();
    let plane_rms_m = (inl.iter().map(|r| r * r).sum::<f64>() / inl.len().max(1) as f64).sqrt();
    // Ground points for the height field: known ground, or within the band about the plane.
    let ground: Vec<&Vector3<f64>> = all
        .iter()
        .zip(&known)
        .filter(|(p, k)| **k || (p.z - plane.height_at(p.x, p.y)).abs() < opts.ground_band_m)
        .map(|(p, _)| p)
        .collect();
    let (mut x0, mut y0, mut x1, mut y1) = (
        f64::INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NEG_INFINITY,
    );
    for p in &ground {
        x0 = x0.min(p.x);
        y0 = y0.min(p.y);
        x1 = x1.max(p.x);
        y1 = y1.max(p.y);
    }
    let nx = (((x1 - x0) / opts.cell_m).floor() as usize + 1).min(20_000);
    let ny = (((y1 - y0) / opts.cell_m).floor() as usize + 1).min(20_000);
    let mut cells: Vec<Vec<f64>> = vec![Vec::new(); nx * ny];
    let mut field = HeightField {
        x0,
        y0,
        cell_m: opts.cell_m,
        nx,
        ny,
        heights: vec![f64::NAN; nx * ny],
    };
    for p in &ground {
        if let Some((i, j)) = field.cell(p.x, p.y) {
            cells[j * nx + i].push(p.z);
        }
    }
    let raw: Vec<f64> = cells
        .iter_mut()
        .map(|c| {
            if c.len() >= 3 {
                median(c).unwrap_or(f64::NAN)
            } else {
                f64::NAN
            }
        })
        .collect();
    for j in 0..ny {
        for i in 0..nx {
            if raw[j * nx + i].is_nan() {
                continue;
            }
            let mut nb: Vec<f64> = Vec::with_capacity(9);
            for dj in -1i64..=1 {
                for di in -1i64..=1 {
                    let (a, b) = (i as i64 + di, j as i64 + dj);
                    if a >= 0 && b >= 0 && (a as usize) < nx && (b as usize) < ny {
                        let h = raw[b as usize * nx + a as usize];
                        if !h.is_nan() {
                            nb.push(h);
                        }
                    }
                }
            }
            // `nb` holds the cell's own height at least.
            field.heights[j * nx + i] = median(&mut nb).unwrap_or(f64::NAN);
        }
    }
    let res: Vec<f64> = ground
        .iter()
        .filter_map(|p| field.height_at(p.x, p.y).map(|h| p.z - h))
        .collect();
    let field_rms_m = (res.iter().map(|r| r * r).sum::<f64>() / res.len().max(1) as f64).sqrt();
    Some(GroundModel {
        plane,
        plane_rms_m,
        field,
        field_rms_m,
        ground_points: ground.len(),
    })
}

/// Labels an unlabelled cloud: points more than `ground_band_m` above or below the ground
/// model are `Other` (non-ground); ground points brighter by 60 levels of luma than the darker
/// quarter of the ground in their height-field cell are `RoadMarking` (paint is bright against
/// asphalt, and a sidewalk is compared with itself); the rest `Road`.
pub fn auto_labels(
    points: &[[f64; 3]],
    colors: Option<&[[u8; 3]]>,
    model: &GroundModel,
    opts: &GroundOptions,
) -> Vec<u8> {
    let luma = |c: &[u8; 3]| 0.299 * c[0] as f64 + 0.587 * c[1] as f64 + 0.114 * c[2] as f64;
    let is_ground: Vec<bool> = points
        .iter()
        .map(|p| (p[2] - model.height_at(p[0], p[1])).abs() < opts.ground_band_m)
        .collect();
    let f = &model.field;
    let mut reference = vec![f64::NAN; f.nx * f.ny];
    if let Some(c) = colors {
        let mut per_cell: Vec<Vec<f64>> = vec![Vec::new(); f.nx * f.ny];
        for (i, p) in points.iter().enumerate() {
            if let (true, Some((ci, cj))) = (is_ground[i], f.cell(p[0], p[1])) {
                per_cell[cj * f.nx + ci].push(luma(&c[i]));
            }
        }
        for (k, v) in per_cell.iter_mut().enumerate() {
            if !v.is_empty() {
                let q = v.len() / 4;
                v.select_nth_unstable_by(q, |a, b| a.total_cmp(b));
                reference[k] = v[q];
            }
        }
    }
    points
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let bright = colors.is_some_and(|c| {
                f.cell(p[0], p[1])
                    .is_some_and(|(ci, cj)| luma(&c[i]) > reference[cj * f.nx + ci] + 60.0)
            });
            let class = if !is_ground[i] {
                SemanticClass::Other
            } else if bright {
                SemanticClass::RoadMarking
            } else {
                SemanticClass::Road
            };
            class as u8
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand_distr::{Distribution, Normal};

    #[test]
    fn height_near_fills_holes_from_the_nearest_cell_and_keeps_steps() {
        // 4 x 1 cells of 1 m: road, road, hole, sidewalk 0.15 m up.
        let f = HeightField {
            x0: 0.0,
            y0: 0.0,
            cell_m: 1.0,
            nx: 4,
            ny: 1,
            heights: vec![0.0, 0.0, f64::NAN, 0.15],
        };
        assert_eq!(f.height_at(2.5, 0.5), None);
        assert_eq!(f.height_near(2.7, 0.5, 2.0), Some(0.15));
        assert_eq!(f.height_near(2.3, 0.5, 2.0), Some(0.0));
        assert_eq!(f.height_near(2.3, 0.5, 0.5), None);
        assert_eq!(f.height_near(9.0, 0.5, 2.0), None);
        let g = HeightField {
            nx: 2,
            ny: 2,
            heights: vec![0.0, 0.15, 0.0, 0.15],
            ..f.clone()
        };
        // Across the curb: the cell's own height, not a blend.
        assert_eq!(g.height_at(0.9, 1.0), Some(0.0));
        assert_eq!(g.height_at(1.1, 1.0), Some(0.15));
    }

    #[test]
    fn recovers_a_tilted_crowned_road_and_ignores_cars() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let noise = Normal::new(0.0, 0.01).unwrap();
        // A 2% grade along x and a 2% crown across y (|y| < 7), plus 'car' points 1-1.5 m up.
        let truth = |x: f64, y: f64| 0.02 * x - 0.02 * y.abs().min(7.0);
        let mut pts = Vec::new();
        for _ in 0..60_000 {
            let (x, y) = (rng.gen_range(-40.0..40.0), rng.gen_range(-10.0..10.0));
            pts.push([x, y, truth(x, y) + noise.sample(&mut rng)]);
        }
        for _ in 0..3000 {
            let (x, y) = (rng.gen_range(0.0..4.5), rng.gen_range(1.0..2.8));
            pts.push([x, y, truth(x, y) + rng.gen_range(1.0..1.5)]);
        }
        let m = fit(&pts, None, &GroundOptions::default()).expect("a ground");
        assert!(
            (m.plane.tilt_deg() - 0.02f64.atan().to_degrees()).abs() < 0.3,
            "{}",
            m.plane.tilt_deg()
        );
        let mut worst: f64 = 0.0;
        for _ in 0..1000 {
            let (x, y) = (rng.gen_range(-38.0..38.0), rng.gen_range(-8.5..8.5));
            worst = worst.max((m.height_at(x, y) - truth(x, y)).abs());
        }
        assert!(worst < 0.03, "height field off by {worst} m");
        assert!(m.field_rms_m < 0.02, "{}", m.field_rms_m);
        let labels = auto_labels(&pts, None, &m, &GroundOptions::default());
        let wrong = labels
            .iter()
            .zip(&pts)
            .filter(|(l, p)| {
                (**l == SemanticClass::Other as u8) != (p[2] - truth(p[0], p[1]) > 0.5)
            })
            .count();
        assert!(wrong < pts.len() / 200, "{wrong} mislabelled");
    }
}
