//! 7-DOF similarity transforms `y = s R x + t` (SfM clouds have no scale, so georegistration is a
//! similarity, not a rigid motion).

use nalgebra::{Matrix3, Matrix4, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use thiserror::Error;

/// Errors building a similarity.
#[derive(Debug, Error, PartialEq)]
#[non_exhaustive]
pub enum SimilarityError {
    /// The scale is not positive and finite.
    #[error("scale must be positive and finite, got {scale}")]
    BadScale {
        /// The scale.
        scale: f64,
    },
    /// The matrix is not a similarity.
    #[error("matrix is not a similarity: {reason}")]
    NotASimilarity {
        /// Why.
        reason: String,
    },
}

/// `b_from_a`: maps a point `x` in frame a to `s R x + t` in frame b.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Similarity3 {
    /// The scale `s`.
    pub scale: f64,
    /// The rotation `R`.
    pub rotation: UnitQuaternion<f64>,
    /// The translation `t`.
    pub translation: Vector3<f64>,
}

impl Similarity3 {
    /// A similarity; the scale must be positive and finite.
    pub fn new(
        scale: f64,
        rotation: UnitQuaternion<f64>,
        translation: Vector3<f64>,
    ) -> Result<Self, SimilarityError> {
        if !(scale.is_finite() && scale > 0.0) {
            return Err(SimilarityError::BadScale { scale });
        }
        Ok(Similarity3 {
            scale,
            rotation,
            translation,
        })
    }

    /// The identity.
    pub fn identity() -> Self {
        Similarity3 {
            scale: 1.0,
            rotation: UnitQuaternion::identity(),
            translation: Vector3::zeros(),
        }
    }

    /// `s R p + t`.
    pub fn transform_point(&self, p: &Point3<f64>) -> Point3<f64> {
        Point3::from(self.scale * (self.rotation * p.coords) + self.translation)
    }

    /// `a_from_b` for `self = b_from_a`.
    pub fn inverse(&self) -> Self {
        let inv_rot = self.rotation.inverse();
        Similarity3 {
            scale: 1.0 / self.scale,
            rotation: inv_rot,
            translation: -(inv_rot * self.translation) / self.scale,
        }
    }

    /// `c_from_a = self (c_from_b) * other (b_from_a)`.
    pub fn compose(&self, other: &Similarity3) -> Self {
        Similarity3 {
            scale: self.scale * other.scale,
            rotation: self.rotation * other.rotation,
            translation: self.scale * (self.rotation * other.translation) + self.translation,
        }
    }

    /// Homogeneous 4x4 matrix `[s R | t; 0 0 0 1]`.
    pub fn to_matrix(&self) -> Matrix4<f64> {
        let mut m = Matrix4::identity();
        let sr = self.rotation.to_rotation_matrix().into_inner() * self.scale;
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(&sr);
        m.fixed_view_mut::<3, 1>(0, 3).copy_from(&self.translation);
        m
    }

    /// Row-major 16 values of [`Self::to_matrix`].
    pub fn to_row_major(&self) -> [f64; 16] {
        let m = self.to_matrix();
        std::array::from_fn(|i| m[(i / 4, i % 4)])
    }

    /// Parses a homogeneous 4x4 similarity; the 3x3 block must be a positive multiple of a
    /// rotation within `1e-9` relative.
    pub fn from_matrix(m: &Matrix4<f64>) -> Result<Self, SimilarityError> {
        let bottom = m.fixed_view::<1, 4>(3, 0);
        if (bottom - nalgebra::RowVector4::new(0.0, 0.0, 0.0, 1.0)).norm() > 1e-12 {
            return Err(SimilarityError::NotASimilarity {
                reason: format!("last row is {bottom}, expected 0 0 0 1"),
            });
        }
        let sr: Matrix3<f64> = m.fixed_view::<3, 3>(0, 0).into();
        let det = sr.determinant();
        if !(det.is_finite() && det > 0.0) {
            return Err(SimilarityError::NotASimilarity {
                reason: format!("3x3 block has determinant {det}"),
            });
        }
        let scale = det.cbrt();
        let r = sr / scale;
        let err = (r.transpose() * r - Matrix3::identity()).norm();
        if err > 1e-9 {
            return Err(SimilarityError::NotASimilarity {
                reason: format!("3x3 block / scale is not orthonormal (|R^T R - I| = {err:.3e})"),
            });
        }
        let rotation = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
        Similarity3::new(
            scale,
            rotation,
            Translation3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)]).vector,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inverse_and_matrix_round_trip() -> Result<(), SimilarityError> {
        let s = Similarity3::new(
            2.5,
            UnitQuaternion::from_euler_angles(0.3, -1.2, 2.9),
            Vector3::new(587_000.0, 4_389_000.0, 290.0),
        )?;
        let p = Point3::new(1.0, -2.0, 3.0);
        let q = s.inverse().transform_point(&s.transform_point(&p));
        assert!((q - p).norm() < 1e-9);
        let back = Similarity3::from_matrix(&s.to_matrix())?;
        assert!((back.scale - s.scale).abs() < 1e-12);
        assert!((back.transform_point(&p) - s.transform_point(&p)).norm() < 1e-6);
        let id = s.compose(&s.inverse());
        assert!((id.transform_point(&p) - p).norm() < 1e-6);
        Ok(())
    }

    #[test]
    fn rejects_non_similarities() {
        let mut m = Matrix4::identity();
        m[(0, 0)] = 2.0;
        assert!(Similarity3::from_matrix(&m).is_err());
        assert!(Similarity3::new(0.0, UnitQuaternion::identity(), Vector3::zeros()).is_err());
    }
}
