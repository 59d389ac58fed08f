//! Planar polygons: convex hulls, areas, containment.

use nalgebra::Vector2;

/// Twice the signed area of triangle (a, b, c): positive when counter-clockwise.
pub fn cross3(a: Vector2<f64>, b: Vector2<f64>, c: Vector2<f64>) -> f64 {
    (b.x - a.x) * (c.y - a.y) - (b.y - a.y) * (c.x - a.x)
}

/// Convex hull, counter-clockwise, without collinear points (Andrew's monotone chain,
/// O(n log n)). Fewer than three distinct points give what is left of them.
pub fn convex_hull(points: &[Vector2<f64>]) -> Vec<Vector2<f64>> {
    let mut pts: Vec<Vector2<f64>> = points
        .iter()
        .copied()
        .filter(|p| p.x.is_finite() && p.y.is_finite())
        .collect();
    pts.sort_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)));
    pts.dedup();
    if pts.len() < 3 {
        return pts;
    }
    convex_hull_sorted(&pts)
}

/// The convex hull, counter-clockwise as [`convex_hull`]'s, of distinct finite points already
/// sorted lexicographically, by (x, y) or by (y, x) (a mask's rows give the latter for free:
/// the sweep then runs up one side and down the other, still keeping left turns). Andrew's
/// monotone chain without the sort: linear time.
pub fn convex_hull_sorted(pts: &[Vector2<f64>]) -> Vec<Vector2<f64>> {
    if pts.len() < 3 {
        return pts.to_vec();
    }
    let mut hull: Vec<Vector2<f64>> = Vec::with_capacity(pts.len() * 2);
    let n = pts.len();
    for pass in 0..2 {
        let start = hull.len();
        // Up the points, then down (indexed: a boxed iterator per pass cost two allocations
        // and a dynamic call per point, and the blob splitting takes thousands of hulls a frame).
        for k in 0..n {
            let p = if pass == 0 { &pts[k] } else { &pts[n - 1 - k] };
            while hull.len() >= start + 2
                && cross3(hull[hull.len() - 2], hull[hull.len() - 1], *p) <= 0.0
            {
                hull.pop();
            }
            hull.push(*p);
        }
        hull.pop();
    }
    hull
}

/// Signed area (positive for counter-clockwise vertex order), shoelace formula.
pub fn signed_area(poly: &[Vector2<f64>]) -> f64 {
    let n = poly.len();
    (0..n)
        .map(|i| {
            let (a, b) = (poly[i], poly[(i + 1) % n]);
            a.x * b.y - b.x * a.y
        })
        .sum::<f64>()
        / 2.0
}

/// Whether `p` lies inside or on a counter-clockwise convex polygon.
pub fn convex_contains(poly: &[Vector2<f64>], p: Vector2<f64>) -> bool {
    let n = poly.len();
    n >= 3 && (0..n).all(|i| cross3(poly[i], poly[(i + 1) % n], p) >= 0.0)
}

/// The intersection of two counter-clockwise convex polygons (Sutherland-Hodgman clipping of
/// `subject` by each edge of `clip`), counter-clockwise; empty when they do not overlap.
/// parry3d's shapes are three-dimensional; footprints on the ground are 2D quadrilaterals, for
/// which clipping is exact and cheaper.
pub fn convex_intersection(subject: &[Vector2<f64>], clip: &[Vector2<f64>]) -> Vec<Vector2<f64>> {
    let mut out: Vec<Vector2<f64>> = subject.to_vec();
    let n = clip.len();
    let mut input = Vec::with_capacity(subject.len() + n);
    for i in 0..n {
        if out.is_empty() {
            break;
        }
        let (a, b) = (clip[i], clip[(i + 1) % n]);
        std::mem::swap(&mut input, &mut out);
        out.clear();
        let m = input.len();
        for j in 0..m {
            let (p, q) = (input[j], input[(j + 1) % m]);
            let (dp, dq) = (cross3(a, b, p), cross3(a, b, q));
            if dp >= 0.0 {
                out.push(p);
            }
            if (dp >= 0.0) != (dq >= 0.0) {
                let t = dp / (dp - dq);
                out.push(p + (q - p) * t);
            }
        }
    }
    out
}

/// The corners of a point set's axis-aligned bounding box (infinite when it is empty).
fn bounds(pts: &[Vector2<f64>]) -> (Vector2<f64>, Vector2<f64>) {
    let mut lo = Vector2::repeat(f64::INFINITY);
    let mut hi = Vector2::repeat(f64::NEG_INFINITY);
    for p in pts {
        lo = lo.inf(p);
        hi = hi.sup(p);
    }
    (lo, hi)
}

/// Intersection over union of two counter-clockwise convex polygons (0 when either is empty).
pub fn convex_iou(a: &[Vector2<f64>], b: &[Vector2<f64>]) -> f64 {
    // Disjoint bounding boxes share no area (the tracker asks this of most pairs it meets).
    let (a_min, a_max) = bounds(a);
    let (b_min, b_max) = bounds(b);
    if a_max.x < b_min.x || b_max.x < a_min.x || a_max.y < b_min.y || b_max.y < a_min.y {
        return 0.0;
    }
    let inter = signed_area(&convex_intersection(a, b)).max(0.0);
    let union = signed_area(a).abs() + signed_area(b).abs() - inter;
    if union > 0.0 {
        inter / union
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    #[test]
    fn hull_of_a_square_with_inner_points() {
        let mut pts = vec![
            Vector2::new(0.0, 0.0),
            Vector2::new(2.0, 0.0),
            Vector2::new(2.0, 2.0),
            Vector2::new(0.0, 2.0),
            Vector2::new(1.0, 0.0), // collinear, dropped
        ];
        pts.push(Vector2::new(1.0, 1.0));
        let hull = convex_hull(&pts);
        assert_eq!(hull.len(), 4);
        assert!((signed_area(&hull) - 4.0).abs() < 1e-12);
        assert!(convex_contains(&hull, Vector2::new(1.0, 1.0)));
        assert!(!convex_contains(&hull, Vector2::new(2.1, 1.0)));
    }

    /// Points sorted by (y, x) give the same hull.
    #[test]
    fn presorted_rows_give_the_same_hull() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(8);
        for _ in 0..50 {
            let mut pts: Vec<Vector2<f64>> = (0..40)
                .map(|_| Vector2::new(rng.gen_range(-5.0..5.0), rng.gen_range(-5.0..5.0)))
                .collect();
            pts.sort_by(|a, b| a.y.total_cmp(&b.y).then(a.x.total_cmp(&b.x)));
            let h = convex_hull_sorted(&pts);
            let want = convex_hull(&pts);
            assert_eq!(h.len(), want.len());
            let k = h.iter().position(|p| *p == want[0]).unwrap();
            for (i, p) in want.iter().enumerate() {
                assert_eq!(h[(k + i) % h.len()], *p);
            }
        }
    }

    #[test]
    fn hull_contains_every_input_point() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        for _ in 0..50 {
            let pts: Vec<_> = (0..30)
                .map(|_| Vector2::new(rng.gen_range(-5.0..5.0), rng.gen_range(-5.0..5.0)))
                .collect();
            let hull = convex_hull(&pts);
            assert!(signed_area(&hull) > 0.0);
            for p in &pts {
                // Points on the hull count as contained; allow rounding on the edges.
                let n = hull.len();
                assert!((0..n).all(|i| cross3(hull[i], hull[(i + 1) % n], *p) >= -1e-9));
            }
        }
    }

    #[test]
    fn intersection_of_squares() {
        let sq = |x: f64, y: f64, s: f64| {
            vec![
                Vector2::new(x, y),
                Vector2::new(x + s, y),
                Vector2::new(x + s, y + s),
                Vector2::new(x, y + s),
            ]
        };
        let a = sq(0.0, 0.0, 1.0);
        assert!((convex_iou(&a, &a) - 1.0).abs() < 1e-12);
        assert!((convex_iou(&a, &sq(0.5, 0.0, 1.0)) - 1.0 / 3.0).abs() < 1e-12);
        assert_eq!(convex_iou(&a, &sq(2.0, 0.0, 1.0)), 0.0);
        // A diamond inside the unit square's circumcircle: its corners cut off 4 triangles.
        let d = vec![
            Vector2::new(0.5, -0.2),
            Vector2::new(1.2, 0.5),
            Vector2::new(0.5, 1.2),
            Vector2::new(-0.2, 0.5),
        ];
        let inter = signed_area(&convex_intersection(&a, &d));
        // Diamond area 0.98, minus four corner triangles (base 0.4, height 0.2).
        assert!((inter - (0.98 - 4.0 * 0.04)).abs() < 1e-12, "{inter}");
    }
}
