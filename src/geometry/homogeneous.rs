//! Homogeneous points and lines of the projective plane P^2.
//!
//! A point `x = (x, y, w)` and a line `l = (a, b, c)` are incident when `l . x = 0`. The line
//! through two points is their cross product (join), the point where two lines meet is the cross
//! product of the lines (meet). Vanishing points of road directions may lie at or near infinity
//! (a camera looking across the road sees parallel lane lines as parallel image lines), so every
//! computation stays homogeneous and only [`HPoint2::to_euclidean`] leaves P^2, returning `None`
//! for points at infinity.
//!
//! Normalisation: constructors keep the vector as given; [`HPoint2::normalized`] scales to unit
//! norm, which keeps products of 1080p coordinates (~1e6 after one cross product, ~1e12 after two)
//! in a well-conditioned range.

use nalgebra::{Vector2, Vector3};

/// A point of P^2 in pixel units: `(x, y, w)`, `w = 0` at infinity.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HPoint2(pub Vector3<f64>);

/// A line of P^2: `(a, b, c)` with `a x + b y + c w = 0`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HLine2(pub Vector3<f64>);

impl HPoint2 {
    /// A finite point `(x, y, 1)`.
    pub fn from_euclidean(p: Vector2<f64>) -> Self {
        HPoint2(Vector3::new(p.x, p.y, 1.0))
    }

    /// The point at infinity in direction `d` (`(dx, dy, 0)`).
    pub fn at_infinity(d: Vector2<f64>) -> Self {
        HPoint2(Vector3::new(d.x, d.y, 0.0))
    }

    /// Euclidean coordinates, or `None` when the point is at infinity (|w| below `1e-12` of the
    /// vector's norm, i.e. further than ~1e12 px from the origin).
    pub fn to_euclidean(&self) -> Option<Vector2<f64>> {
        let n = self.0.norm();
        if n == 0.0 || self.0.z.abs() <= 1e-12 * n {
            None
        } else {
            Some(Vector2::new(self.0.x / self.0.z, self.0.y / self.0.z))
        }
    }

    /// Unit-norm representative (sign kept).
    pub fn normalized(&self) -> Self {
        HPoint2(self.0.normalize())
    }

    /// The line through `self` and `other`.
    pub fn join(&self, other: &HPoint2) -> HLine2 {
        HLine2(self.0.cross(&other.0))
    }
}

impl HLine2 {
    /// The point where `self` and `other` meet (at infinity when they are parallel).
    pub fn meet(&self, other: &HLine2) -> HPoint2 {
        HPoint2(self.0.cross(&other.0))
    }

    /// Signed distance of a finite point from the line, in the point's units; `None` for the line
    /// at infinity.
    pub fn signed_distance(&self, p: Vector2<f64>) -> Option<f64> {
        let n = (self.0.x * self.0.x + self.0.y * self.0.y).sqrt();
        if n <= 1e-15 * self.0.norm() {
            None
        } else {
            Some((self.0.x * p.x + self.0.y * p.y + self.0.z) / n)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn join_and_meet_are_consistent() {
        let a = HPoint2::from_euclidean(Vector2::new(0.0, 0.0));
        let b = HPoint2::from_euclidean(Vector2::new(10.0, 10.0));
        let c = HPoint2::from_euclidean(Vector2::new(0.0, 10.0));
        let d = HPoint2::from_euclidean(Vector2::new(10.0, 0.0));
        let p = a.join(&b).meet(&c.join(&d));
        let e = p.to_euclidean().expect("finite");
        assert!((e - Vector2::new(5.0, 5.0)).norm() < 1e-12);
    }

    #[test]
    fn parallel_lines_meet_at_infinity() {
        let l1 = HPoint2::from_euclidean(Vector2::new(0.0, 0.0))
            .join(&HPoint2::from_euclidean(Vector2::new(1.0, 2.0)));
        let l2 = HPoint2::from_euclidean(Vector2::new(5.0, 0.0))
            .join(&HPoint2::from_euclidean(Vector2::new(6.0, 2.0)));
        let v = l1.meet(&l2);
        assert!(v.to_euclidean().is_none());
        let d = Vector2::new(v.0.x, v.0.y).normalize();
        let expected = Vector2::new(1.0, 2.0).normalize();
        assert!((d - expected).norm() < 1e-12 || (d + expected).norm() < 1e-12);
    }
}
