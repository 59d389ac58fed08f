//! Vanishing points: estimation from image line evidence, the orthogonal triplet, focal lengths
//! from orthogonal pairs, and heights from the vertical vanishing point (Criminisi et al. 2000).
//!
//! Model: a world direction `d` images to `v ~ K R d`; the three orthogonal road directions give
//! `v1` (traffic), `v2` (across the road, on the ground) and `v3` (vertical), with
//! `v_i^T w v_j = 0` for `w = K^-T K^-1`. The horizon is `l = v1 x v2`. Any of them may lie at
//! infinity (`w = 0`), so everything here is homogeneous.
//!
//! Line evidence is a segment (or a feature track) with a midpoint `m` and a unit direction `u`.
//! Its disagreement with a candidate `v` is the angle between `u` and the direction from `m` to
//! `v`, which in homogeneous form is `(v_x - v_w m_x, v_y - v_w m_y)`: finite for `v` at infinity,
//! so no special case is needed (the usual error measure for vanishing points; Tardif 2009).

use super::homogeneous::{HLine2, HPoint2};
use nalgebra::{Matrix3, SymmetricEigen, Vector2, Vector3};
use rand::{Rng, SeedableRng};

/// One piece of line evidence: a segment (or a straight feature track) in pixels.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LineEvidence {
    /// The segment's midpoint, pixels.
    pub mid_px: Vector2<f64>,
    /// Unit direction.
    pub dir: Vector2<f64>,
    /// Its length, pixels.
    pub length_px: f64,
}

impl LineEvidence {
    /// Evidence from a segment's two end points; `None` when they coincide.
    pub fn from_segment(a: Vector2<f64>, b: Vector2<f64>) -> Option<LineEvidence> {
        let d = b - a;
        let len = d.norm();
        (len > 0.0).then(|| LineEvidence {
            mid_px: (a + b) / 2.0,
            dir: d / len,
            length_px: len,
        })
    }

    /// The supporting line.
    pub fn line(&self) -> HLine2 {
        let a = HPoint2::from_euclidean(self.mid_px);
        let b = HPoint2::from_euclidean(self.mid_px + self.dir);
        a.join(&b)
    }

    /// Angle in radians (0..pi/2) between the evidence and the direction towards `v`; pi/2 when
    /// `v` coincides with the midpoint.
    pub fn angle_to(&self, v: &HPoint2) -> f64 {
        let d = Vector2::new(v.0.x - v.0.z * self.mid_px.x, v.0.y - v.0.z * self.mid_px.y);
        let n = d.norm();
        if n <= 1e-12 * v.0.norm() {
            return std::f64::consts::FRAC_PI_2;
        }
        // atan2 keeps precision near 0, where acos of a cosine near 1 loses half the digits.
        self.dir.perp(&d).abs().atan2(self.dir.dot(&d).abs())
    }
}

/// Result of a robust vanishing-point fit.
#[derive(Clone, Debug, PartialEq)]
pub struct VpFit {
    /// The vanishing point.
    pub vp: HPoint2,
    /// Per piece of evidence, whether it passes through it.
    pub inliers: Vec<bool>,
    /// Summed length of the inlier evidence, pixels.
    pub support_px: f64,
    /// Length-weighted RMS angle of the inliers, radians.
    pub rms_angle_rad: f64,
}

/// Conditioning for least squares on lines: pixel coordinates moved to `center` and divided by
/// `scale` (about the image size), so that a 1080p line's coefficients are all O(1).
fn conditioner(center: Vector2<f64>, scale: f64) -> Matrix3<f64> {
    Matrix3::new(
        1.0 / scale,
        0.0,
        -center.x / scale,
        0.0,
        1.0 / scale,
        -center.y / scale,
        0.0,
        0.0,
        1.0,
    )
}

/// Least-squares vanishing point of weighted lines: the unit `v` minimising
/// `sum w_i (l_i . v)^2` with every line normalised to a unit normal in conditioned coordinates
/// (so `l_i . v` is the distance of a finite `v` from the line, scaled by `v_w`).
pub fn vp_least_squares(
    evidence: &[LineEvidence],
    weights: &[f64],
    center: Vector2<f64>,
    scale: f64,
) -> HPoint2 {
    let t = conditioner(center, scale);
    let t_inv_t = t.try_inverse().expect("invertible").transpose();
    let mut m = Matrix3::<f64>::zeros();
    for (e, &w) in evidence.iter().zip(weights) {
        if w <= 0.0 {
            continue;
        }
        let l = t_inv_t * e.line().0;
        let n = (l.x * l.x + l.y * l.y).sqrt();
        if n == 0.0 {
            continue;
        }
        let l = l / n;
        m += w * l * l.transpose();
    }
    let eig = SymmetricEigen::new(m);
    let k = (0..3)
        .min_by(|&i, &j| eig.eigenvalues[i].total_cmp(&eig.eigenvalues[j]))
        .expect("three values");
    let v = eig.eigenvectors.column(k).into_owned();
    HPoint2(t.try_inverse().expect("invertible") * v).normalized()
}

/// Settings of [`ransac_vp`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VpRansacOptions {
    /// Evidence within this angle of the direction to the candidate supports it, radians.
    pub threshold_rad: f64,
    /// RANSAC iterations.
    pub iterations: usize,
    /// Seed of the random samples.
    pub seed: u64,
    /// A sampled pair must be at least this far apart (pixels, the second's midpoint from the
    /// first's line): many feature tracks of one road user lie on one line, and two nearly
    /// identical lines meet anywhere along it.
    pub min_separation_px: f64,
}

impl Default for VpRansacOptions {
    fn default() -> Self {
        VpRansacOptions {
            threshold_rad: 1.5f64.to_radians(),
            iterations: 2000,
            seed: 0,
            min_separation_px: 0.0,
        }
    }
}

/// RANSAC over pairs of evidence lines (drawn with probability proportional to length), scored by
/// the summed length of the evidence within the angle threshold, then least squares on the
/// inliers, iterated until the inlier set settles. `None` with fewer than two pieces.
pub fn ransac_vp(
    evidence: &[LineEvidence],
    center: Vector2<f64>,
    scale: f64,
    opts: &VpRansacOptions,
) -> Option<VpFit> {
    ransac_vp_grouped(evidence, None, center, scale, opts)
}

/// [`ransac_vp`] where each piece of evidence belongs to a group (for feature tracks: the time
/// bin it was seen in) and a candidate's score is the sum over groups of the square root of the
/// inlier length in the group. The vanishing point of the dominant traffic direction is
/// the one seen over most of the video, not the one a single turning road user's many feature
/// tracks agree on.
pub fn ransac_vp_grouped(
    evidence: &[LineEvidence],
    groups: Option<&[usize]>,
    center: Vector2<f64>,
    scale: f64,
    opts: &VpRansacOptions,
) -> Option<VpFit> {
    if evidence.len() < 2 {
        return None;
    }
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(opts.seed);
    let total: f64 = evidence.iter().map(|e| e.length_px).sum();
    let cumulative: Vec<f64> = evidence
        .iter()
        .scan(0.0, |s, e| {
            *s += e.length_px;
            Some(*s)
        })
        .collect();
    let draw = |rng: &mut rand_chacha::ChaCha8Rng| {
        let x = rng.gen_range(0.0..total);
        cumulative
            .partition_point(|&c| c < x)
            .min(evidence.len() - 1)
    };
    let n_groups = groups.map_or(0, |g| g.iter().max().map_or(0, |m| m + 1));
    let support = |v: &HPoint2| -> f64 {
        let mut per_group = vec![0.0f64; n_groups];
        let mut len = 0.0;
        for (i, e) in evidence.iter().enumerate() {
            if e.angle_to(v) < opts.threshold_rad {
                len += e.length_px;
                if let Some(g) = groups {
                    per_group[g[i]] += e.length_px;
                }
            }
        }
        match groups {
            // Diminishing returns within a group: many tracks of one road user count little more
            // than one, while every group that agrees counts fully.
            Some(_) => per_group.iter().map(|l| l.sqrt()).sum(),
            None => len,
        }
    };
    let mut best: Option<(f64, HPoint2)> = None;
    for _ in 0..opts.iterations {
        let (i, j) = (draw(&mut rng), draw(&mut rng));
        if i == j {
            continue;
        }
        let (a, b) = (&evidence[i], &evidence[j]);
        if a.dir.perp(&(b.mid_px - a.mid_px)).abs() < opts.min_separation_px {
            continue;
        }
        let v = a.line().meet(&b.line());
        if v.0.norm() == 0.0 {
            continue;
        }
        let v = v.normalized();
        let s = support(&v);
        if best.as_ref().is_none_or(|(bs, _)| s > *bs) {
            best = Some((s, v));
        }
    }
    let (_, mut vp) = best?;
    let mut inliers: Vec<bool> = Vec::new();
    for _ in 0..10 {
        let next: Vec<bool> = evidence
            .iter()
            .map(|e| e.angle_to(&vp) < opts.threshold_rad)
            .collect();
        if next == inliers {
            break;
        }
        inliers = next;
        let w: Vec<f64> = evidence
            .iter()
            .zip(&inliers)
            .map(|(e, &i)| if i { e.length_px } else { 0.0 })
            .collect();
        if inliers.iter().filter(|&&b| b).count() < 2 {
            break;
        }
        vp = vp_least_squares(evidence, &w, center, scale);
    }
    let (mut s2, mut sw, mut support_px) = (0.0, 0.0, 0.0);
    for (e, &i) in evidence.iter().zip(&inliers) {
        if i {
            let a = e.angle_to(&vp);
            s2 += e.length_px * a * a;
            sw += e.length_px;
            support_px += e.length_px;
        }
    }
    Some(VpFit {
        vp,
        inliers,
        support_px,
        rms_angle_rad: (s2 / sw.max(1e-300)).sqrt(),
    })
}

/// Focal length (square pixels, known principal point `p`) from two vanishing points of
/// orthogonal directions: `(v1 - w1 p) . (v2 - w2 p) + f^2 w1 w2 = 0`. `None` when a point is at
/// infinity (f is then unconstrained by the pair) or the pair is not orthogonal for any real f.
pub fn focal_from_orthogonal_vps(v1: &HPoint2, v2: &HPoint2, p: Vector2<f64>) -> Option<f64> {
    let (a, b) = (v1.normalized().0, v2.normalized().0);
    let da = Vector2::new(a.x - a.z * p.x, a.y - a.z * p.y);
    let db = Vector2::new(b.x - b.z * p.x, b.y - b.z * p.y);
    let ww = a.z * b.z;
    if ww.abs() < 1e-15 {
        return None;
    }
    let f2 = -da.dot(&db) / ww;
    (f2 > 0.0).then(|| f2.sqrt())
}

/// The vanishing point orthogonal to two others under `K`: `v3 ~ K K^T (v1 x v2)` (because
/// `K^-1 a x K^-1 b = det(K^-1) K^T (a x b)`).
pub fn orthogonal_completion(v1: &HPoint2, v2: &HPoint2, k: &Matrix3<f64>) -> HPoint2 {
    HPoint2(k * k.transpose() * v1.normalized().0.cross(&v2.normalized().0)).normalized()
}

/// Angle in radians (0..pi/2) between the rays (as lines through the camera centre) of two
/// vanishing points under `K`; the sign of a homogeneous point is meaningless, so is the ray's.
pub fn ray_angle_rad(k: &Matrix3<f64>, a: &HPoint2, b: &HPoint2) -> f64 {
    let ki = k.try_inverse().expect("K invertible");
    let (da, db) = ((ki * a.0).normalize(), (ki * b.0).normalize());
    da.cross(&db).norm().atan2(da.dot(&db).abs())
}

/// Canonical representative of a vanishing point for files: unit norm, `w >= 0`, and at infinity
/// the first non-zero coordinate positive.
pub fn canonical(v: &HPoint2) -> HPoint2 {
    let n = v.normalized().0;
    let s = if n.z.abs() > 1e-15 {
        n.z.signum()
    } else if n.x.abs() > 1e-15 {
        n.x.signum()
    } else {
        n.y.signum()
    };
    HPoint2(n * s)
}

/// Evidence for [`search_orthogonal_triplet`].
pub struct TripletEvidence<'a> {
    /// Edges of moving road users (supporting v2 or v3).
    pub moving: &'a [LineEvidence],
    /// Static edges (supporting v3 only: poles and posts; road markings are not used for v2 since
    /// crossing roads need not be perpendicular).
    pub vertical_only: &'a [LineEvidence],
}

/// The orthogonal triplet completing `v1`, from line evidence, with a square-pixel camera with
/// principal point `p` and unknown focal length. A hypothesis `(f, phi)` fixes `K = K(f, p)`,
/// `d1 = K^-1 v1`, `d2 = cos(phi) a + sin(phi) b` (a, b span the plane orthogonal to d1), and
/// `d3 = d1 x d2`; its score is the summed length of evidence within `threshold_rad` of `K d2` or
/// `K d3`, with a quadratic taper. Upright cameras (world up within 60 degrees of the image's up)
/// tell v3 from v2. A coarse grid (2 % in f over 0.3-4 image widths, 1 degree in phi) is refined
/// twice on finer grids. Returns `(f, v2, v3, score)`.
pub fn search_orthogonal_triplet(
    v1: &HPoint2,
    p: Vector2<f64>,
    width_px: f64,
    evidence: &TripletEvidence<'_>,
    threshold_rad: f64,
) -> Option<(f64, HPoint2, HPoint2, f64)> {
    let kernel = |a: f64| {
        if a >= threshold_rad {
            0.0
        } else {
            1.0 - (a / threshold_rad).powi(2)
        }
    };
    let triplet = |f: f64, phi: f64| -> Option<(HPoint2, HPoint2)> {
        let k = Matrix3::new(f, 0.0, p.x, 0.0, f, p.y, 0.0, 0.0, 1.0);
        let ki = Matrix3::new(
            1.0 / f,
            0.0,
            -p.x / f,
            0.0,
            1.0 / f,
            -p.y / f,
            0.0,
            0.0,
            1.0,
        );
        let d1 = (ki * v1.0).normalize();
        let e = if d1.y.abs() < 0.9 {
            Vector3::y()
        } else {
            Vector3::x()
        };
        let a = d1.cross(&e).normalize();
        let b = d1.cross(&a);
        let d2 = a * phi.cos() + b * phi.sin();
        let d3 = d1.cross(&d2);
        // World up (either sign) must be within 60 degrees of the image's vertical axis.
        if d3.y.abs() < 0.5 {
            return None;
        }
        Some((HPoint2(k * d2), HPoint2(k * d3)))
    };
    let score = |f: f64, phi: f64| -> Option<f64> {
        let (v2, v3) = triplet(f, phi)?;
        let m: f64 = evidence
            .moving
            .iter()
            .map(|e| e.length_px * kernel(e.angle_to(&v2)).max(kernel(e.angle_to(&v3))))
            .sum();
        let s: f64 = evidence
            .vertical_only
            .iter()
            .map(|e| e.length_px * kernel(e.angle_to(&v3)))
            .sum();
        Some(m + s)
    };
    let mut best: Option<(f64, f64, f64)> = None;
    let consider = |f: f64, phi: f64, best: &mut Option<(f64, f64, f64)>| {
        if let Some(s) = score(f, phi) {
            if best.is_none_or(|(bs, _, _)| s > bs) {
                *best = Some((s, f, phi));
            }
        }
    };
    let (f_lo, f_hi) = (0.3 * width_px, 4.0 * width_px);
    let mut f = f_lo;
    while f <= f_hi {
        for i in 0..180 {
            consider(f, (i as f64).to_radians(), &mut best);
        }
        f *= 1.02;
    }
    for (f_step, phi_step, n) in [(1.002f64, 0.1f64, 12), (1.0002, 0.01, 12)] {
        let (_, f0, phi0) = best?;
        for i in -n..=n {
            for j in -n..=n {
                consider(
                    f0 * f_step.powi(i),
                    phi0 + (j as f64 * phi_step).to_radians(),
                    &mut best,
                );
            }
        }
    }
    let (s, f, phi) = best?;
    let (v2, v3) = triplet(f, phi)?;
    Some((f, v2.normalized(), v3.normalized(), s))
}

/// Heights from the vertical vanishing point, the horizon and one reference object of known
/// height (Criminisi, Reid & Zisserman 2000): for an object with imaged base `b` and top `t` (both
/// with `w = 1`), `alpha Z = -|b x t| / ((l^ . b) |v3 x t|)`, where `l^` is the horizon scaled to
/// a unit normal. `alpha` is fixed by the reference. This is the paper's Eq. 10-11 (Lu & Dai
/// 2023), which transfers the object's top onto the reference's vertical line through the
/// horizon and takes a cross-ratio; the form here is the same ratio written so that it also holds
/// when `v3` is at infinity (a camera looking horizontally), where Eq. 10's distances to `v3`
/// are undefined.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VerticalMeasure {
    v3: Vector3<f64>,
    horizon: Vector3<f64>,
    alpha: f64,
}

impl VerticalMeasure {
    fn ratio(v3: &Vector3<f64>, l: &Vector3<f64>, base: Vector2<f64>, top: Vector2<f64>) -> f64 {
        let b = Vector3::new(base.x, base.y, 1.0);
        let t = Vector3::new(top.x, top.y, 1.0);
        -b.cross(&t).norm() / (l.dot(&b) * v3.cross(&t).norm())
    }

    /// Calibrates on a reference object; `None` when the reference is degenerate (top = base,
    /// base on the horizon, or top at `v3`).
    pub fn new(
        v3: &HPoint2,
        horizon: &HLine2,
        ref_base_px: Vector2<f64>,
        ref_top_px: Vector2<f64>,
        ref_height_m: f64,
    ) -> Option<VerticalMeasure> {
        let v3 = v3.normalized().0;
        let l = horizon.0 / (horizon.0.x.hypot(horizon.0.y));
        let r = Self::ratio(&v3, &l, ref_base_px, ref_top_px);
        let alpha = r / ref_height_m;
        (alpha.is_finite() && alpha != 0.0).then_some(VerticalMeasure {
            v3,
            horizon: l,
            alpha,
        })
    }

    /// Height of an object standing on the ground, metres.
    pub fn height_m(&self, base_px: Vector2<f64>, top_px: Vector2<f64>) -> f64 {
        Self::ratio(&self.v3, &self.horizon, base_px, top_px) / self.alpha
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{Camera, Intrinsics};
    use nalgebra::Point3;
    use rand::Rng;

    fn camera(rng: &mut impl Rng, look_along: bool) -> Camera {
        let f = rng.gen_range(900.0..2500.0);
        let k = Intrinsics {
            width_px: 1920,
            height_px: 1080,
            fx_px: f,
            fy_px: f,
            cx_px: 959.5 + rng.gen_range(-10.0..10.0),
            cy_px: 539.5 + rng.gen_range(-10.0..10.0),
            distortion: Default::default(),
        };
        let eye = Point3::new(0.0, 0.0, rng.gen_range(4.0..12.0));
        let target = if look_along {
            // Straight down the road: v1 inside the image.
            Point3::new(rng.gen_range(20.0..60.0), rng.gen_range(-2.0..2.0), 0.0)
        } else {
            Point3::new(rng.gen_range(-5.0..5.0), rng.gen_range(10.0..30.0), 0.0)
        };
        Camera::look_at(k, eye, target, rng.gen_range(-0.03..0.03))
    }

    #[test]
    fn true_vanishing_points_are_orthogonal_and_give_the_focal() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        for i in 0..200 {
            let cam = camera(&mut rng, i % 2 == 0);
            let (v1, v2, v3) = (
                cam.vanishing_point(&Vector3::x()),
                cam.vanishing_point(&Vector3::y()),
                cam.vanishing_point(&Vector3::z()),
            );
            let w = cam.image_of_absolute_conic();
            for (a, b) in [(v1, v2), (v1, v3), (v2, v3)] {
                let (a, b) = (a.normalized().0, b.normalized().0);
                assert!((a.transpose() * w * b)[0].abs() < 1e-12);
            }
            let k = cam.intrinsics.k();
            let v3c = orthogonal_completion(&v1, &v2, &k);
            assert!(ray_angle_rad(&k, &v3, &v3c) < 1e-9);
            let p = Vector2::new(cam.intrinsics.cx_px, cam.intrinsics.cy_px);
            // The pair with both points finite gives f.
            for (a, b) in [(v1, v2), (v1, v3), (v2, v3)] {
                if let Some(f) = focal_from_orthogonal_vps(&a, &b, p) {
                    if a.normalized().0.z.abs() > 1e-3 && b.normalized().0.z.abs() > 1e-3 {
                        assert!((f / cam.intrinsics.fx_px - 1.0).abs() < 1e-6, "{f}");
                    }
                }
            }
        }
    }

    #[test]
    fn vanishing_points_at_infinity_are_handled() {
        // A camera looking horizontally and straight across the road: v1 and v3 at infinity.
        let k = Intrinsics {
            width_px: 1920,
            height_px: 1080,
            fx_px: 1200.0,
            fy_px: 1200.0,
            cx_px: 959.5,
            cy_px: 539.5,
            distortion: Default::default(),
        };
        let cam = Camera::look_at(
            k,
            Point3::new(0.0, 0.0, 5.0),
            Point3::new(0.0, 30.0, 5.0),
            0.0,
        );
        let v1 = cam.vanishing_point(&Vector3::x());
        let v3 = cam.vanishing_point(&Vector3::z());
        assert!(v1.to_euclidean().is_none() && v3.to_euclidean().is_none());
        // Lines of the road direction are parallel in the image; the fit returns infinity.
        let ev: Vec<LineEvidence> = (0..10)
            .map(|i| {
                let y = 600.0 + 30.0 * i as f64;
                LineEvidence::from_segment(Vector2::new(100.0, y), Vector2::new(900.0, y)).unwrap()
            })
            .collect();
        let fit = ransac_vp(&ev, Vector2::new(960.0, 540.0), 1920.0, &Default::default()).unwrap();
        assert!(fit.vp.0.z.abs() < 1e-9, "{:?}", fit.vp);
        assert!(ray_angle_rad(&cam.intrinsics.k(), &fit.vp, &v1) < 1e-9);
        // Heights still work with v3 at infinity.
        let h = cam.horizon(&Vector3::z());
        let project = |p: Point3<f64>| cam.project(&p).unwrap();
        let m = VerticalMeasure::new(
            &v3,
            &h,
            project(Point3::new(2.0, 12.0, 0.0)),
            project(Point3::new(2.0, 12.0, 3.0)),
            3.0,
        )
        .unwrap();
        let z = m.height_m(
            project(Point3::new(-4.0, 20.0, 0.0)),
            project(Point3::new(-4.0, 20.0, 1.5)),
        );
        assert!((z - 1.5).abs() < 1e-9, "{z}");
    }

    #[test]
    fn cross_ratio_heights_are_exact_for_random_cameras() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for i in 0..200 {
            let cam = camera(&mut rng, i % 2 == 1);
            let v3 = cam.vanishing_point(&Vector3::z());
            let h = cam.horizon(&Vector3::z());
            let pr = |p: Point3<f64>| cam.project(&p).unwrap();
            let base = Point3::new(rng.gen_range(5.0..15.0), rng.gen_range(5.0..15.0), 0.0);
            let rh = rng.gen_range(2.0..8.0);
            let Some(m) = VerticalMeasure::new(&v3, &h, pr(base), pr(base + Vector3::z() * rh), rh)
            else {
                continue;
            };
            let ob = Point3::new(rng.gen_range(5.0..25.0), rng.gen_range(5.0..25.0), 0.0);
            let oh = rng.gen_range(0.5..4.0);
            let z = m.height_m(pr(ob), pr(ob + Vector3::z() * oh));
            assert!((z - oh).abs() < 1e-8 * oh.max(1.0), "{z} vs {oh}");
        }
    }

    #[test]
    fn ransac_finds_the_vanishing_point_among_outliers() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(8);
        let v = Vector2::new(1300.0, -400.0);
        let mut ev = Vec::new();
        for _ in 0..60 {
            let a = Vector2::new(rng.gen_range(0.0..1920.0), rng.gen_range(300.0..1080.0));
            let b = a + (v - a).normalize() * rng.gen_range(20.0..120.0);
            ev.push(LineEvidence::from_segment(a, b).unwrap());
        }
        for _ in 0..60 {
            let a = Vector2::new(rng.gen_range(0.0..1920.0), rng.gen_range(0.0..1080.0));
            let ang: f64 = rng.gen_range(0.0..std::f64::consts::PI);
            let b = a + Vector2::new(ang.cos(), ang.sin()) * rng.gen_range(20.0..120.0);
            let e = LineEvidence::from_segment(a, b).unwrap();
            // Outliers by construction: well outside the threshold.
            if e.angle_to(&HPoint2::from_euclidean(v)) > 5f64.to_radians() {
                ev.push(e);
            }
        }
        let fit = ransac_vp(&ev, Vector2::new(960.0, 540.0), 1920.0, &Default::default()).unwrap();
        let got = fit.vp.to_euclidean().unwrap();
        assert!((got - v).norm() < 1e-6, "{got}");
        assert!(fit.inliers[..60].iter().all(|&b| b));
    }
}
