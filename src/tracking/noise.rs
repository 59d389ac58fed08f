//! Measurement noise: a detection's footprint-centre covariance from the camera's pixel noise
//! carried through the ground homography, the uncertainty along the view of a box whose
//! ground contact is hidden, and the factors of each detection quality.

use super::{Detection, DetectionQuality, Tracker};
use nalgebra::{Matrix2, Matrix3, Vector2, Vector3};

/// The covariance (m^2) of a ground point's position measured in an image through the ground
/// homography `image_from_ground` (ideal pixels from calibration-frame ground x, y) with
/// isotropic pixel noise `sigma_px`: `J^-1 (sigma^2 I) J^-T` with `J` the homography's Jacobian
/// at the point, plus a floor `min_sigma_m^2 I`.
pub fn position_covariance(
    image_from_ground: &Matrix3<f64>,
    ground_xy: Vector2<f64>,
    sigma_px: f64,
    min_sigma_m: f64,
) -> Matrix2<f64> {
    let h = image_from_ground;
    let p = h * Vector3::new(ground_xy.x, ground_xy.y, 1.0);
    let floor = Matrix2::identity() * min_sigma_m * min_sigma_m;
    if p.z.abs() < 1e-12 {
        return floor * 1e6;
    }
    let (u, v) = (p.x / p.z, p.y / p.z);
    // d(u)/d(x, y) = (h0j - u h2j) / w.
    let j = Matrix2::new(
        (h[(0, 0)] - u * h[(2, 0)]) / p.z,
        (h[(0, 1)] - u * h[(2, 1)]) / p.z,
        (h[(1, 0)] - v * h[(2, 0)]) / p.z,
        (h[(1, 1)] - v * h[(2, 1)]) / p.z,
    );
    match j.try_inverse() {
        Some(ji) => ji * ji.transpose() * sigma_px * sigma_px + floor,
        None => floor * 1e6,
    }
}

/// The covariance (m^2) that a box whose ground contact is hidden (its silhouette's bottom
/// cut by a nearer road user or the image border) adds along the camera's view: its range then
/// comes from its apparent size against the class's size prior, so it is uncertain by the
/// range times the prior's relative spread, of the best known of length and width
/// (`sigma / mean`) and of the height seen from above (`sigma_h / (camera height - h)`: the
/// roof's image row at a height one sigma off). From a camera 5.5 m up, a bus 40 m away
/// (width 2.55 +- 0.1 m) is 1.6 m uncertain along the view, a car (height 1.5 +- 0.2 m) 2.0 m,
/// a pedestrian (breadth 0.55 +- 0.1 m) 7.3 m. (The tracking test's stopped bus, its bottom
/// hidden, was boxed 2.5 m nearer than it stood.) `ray_xy` points from the camera to the box
/// on the ground.
pub fn hidden_contact_covariance(
    ray_xy: Vector2<f64>,
    camera_height_m: f64,
    size_m: [f64; 3],
    prior: &crate::geometry::box3d::SizePrior,
) -> Matrix2<f64> {
    let range = ray_xy.norm();
    if range < 1e-9 {
        return Matrix2::zeros();
    }
    let mut rel = f64::INFINITY;
    for k in 0..2 {
        if prior.mean_m[k] > 0.0 {
            rel = rel.min(prior.sigma_m[k] / prior.mean_m[k]);
        }
    }
    let above = camera_height_m - size_m[2];
    if above > 0.5 {
        rel = rel.min(prior.sigma_m[2] / above);
    }
    let sigma = (range * rel).min(50.0);
    let u = ray_xy / range;
    u * u.transpose() * sigma * sigma
}

/// The standard deviation along the major axis of a 2D covariance.
pub fn largest_sigma_m(cov: &Matrix2<f64>) -> f64 {
    let (a, b, c) = (cov[(0, 0)], cov[(0, 1)], cov[(1, 1)]);
    let l = (a + c) / 2.0 + (((a - c) / 2.0).powi(2) + b * b).sqrt();
    l.max(0.0).sqrt()
}

impl Tracker {
    /// A detection's measurement noise in the gates: its pixel noise, scaled by its quality.
    /// A box whose ground contact is hidden keeps this gate (its uncertainty along the view
    /// would let a box metres off into other tracks' gates).
    pub(super) fn gate_noise_of(&self, det: &Detection) -> Matrix2<f64> {
        let f = match det.quality {
            DetectionQuality::Clean => 1.0,
            DetectionQuality::Partial => self.options.uncertain_noise_factor,
            DetectionQuality::PoorFit => self.options.low_confidence_noise_factor,
        };
        det.position_cov * f * f
    }

    /// A detection's measurement noise in the filter: the gate's, plus the uncertainty along
    /// the view of a box whose ground contact is hidden (it moves its track little along the
    /// view).
    pub(super) fn noise_of(&self, det: &Detection) -> Matrix2<f64> {
        self.gate_noise_of(det) + det.hidden_contact_cov
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn position_noise_grows_with_range_and_along_the_ray() {
        // A camera 6 m up at the origin looking along +x, f = 1000 px: ground (x, y) at range x.
        let cam = crate::geometry::camera::Camera::look_at(
            crate::geometry::camera::Intrinsics {
                width_px: 1920,
                height_px: 1080,
                fx_px: 1000.0,
                fy_px: 1000.0,
                cx_px: 960.0,
                cy_px: 540.0,
                distortion: Default::default(),
            },
            nalgebra::Point3::new(0.0, 0.0, 6.0),
            nalgebra::Point3::new(30.0, 0.0, 0.0),
            0.0,
        );
        let h = crate::geometry::resection::projection_matrix(&cam);
        let hg = Matrix3::from_columns(&[
            h.column(0).into_owned(),
            h.column(1).into_owned(),
            h.column(3).into_owned(),
        ]);
        let near = position_covariance(&hg, Vector2::new(10.0, 0.0), 1.0, 0.0);
        let far = position_covariance(&hg, Vector2::new(40.0, 0.0), 1.0, 0.0);
        // Along the ray (x) the ground sample distance grows with range^2 / height: 16x from
        // 10 m to 40 m in sigma; across (y) with the range: 4x.
        let ratio_x = (far[(0, 0)] / near[(0, 0)]).sqrt();
        let ratio_y = (far[(1, 1)] / near[(1, 1)]).sqrt();
        assert!(ratio_x > 12.0 && ratio_x < 18.0, "{ratio_x}");
        assert!(ratio_y > 3.5 && ratio_y < 4.5, "{ratio_y}");
        assert!(far[(0, 0)] > far[(1, 1)] * 10.0);
    }
}

#[cfg(test)]
mod hidden_contact_tests {
    use super::*;
    use crate::bodies::default_prior;
    use crate::domain::RoadUserClass;
    use nalgebra::Vector2;

    #[test]
    fn hidden_contact_noise_lies_along_the_view_and_grows_with_range() {
        let sigma = |class, ray: Vector2<f64>, size: [f64; 3]| {
            let c = hidden_contact_covariance(ray, 5.5, size, &default_prior(class).unwrap());
            // Nothing across the view (here y).
            assert!(c[(1, 1)].abs() < 1e-12 && c[(0, 1)].abs() < 1e-12, "{c}");
            c[(0, 0)].sqrt()
        };
        let x = |d: f64| Vector2::new(d, 0.0);
        // Bus: its width's 0.1 / 2.52 beats its height's 0.3 / (5.5 - 3.1).
        let bus = sigma(RoadUserClass::Bus, x(40.0), [11.75, 2.52, 3.1]);
        assert!((bus - 40.0 * 0.1 / 2.52).abs() < 1e-9, "{bus}");
        assert!((sigma(RoadUserClass::Bus, x(20.0), [11.75, 2.52, 3.1]) - bus / 2.0).abs() < 1e-9);
        // Car: its height's 0.2 / (5.5 - 1.5) beats its width's 0.15 / 1.8.
        let car = sigma(RoadUserClass::Car, x(40.0), [4.5, 1.8, 1.5]);
        assert!((car - 40.0 * 0.2 / 4.0).abs() < 1e-9, "{car}");
        // Pedestrians: the breadth (0.1 / 0.55); their height prior says nothing.
        let ped = sigma(RoadUserClass::Pedestrian, x(40.0), [0.3, 0.55, 1.7]);
        assert!((ped - 40.0 * 0.1 / 0.55).abs() < 1e-9, "{ped}");
        // A diagonal view: the same sigma along the ray.
        let c = hidden_contact_covariance(
            Vector2::new(30.0, 30.0),
            5.5,
            [4.5, 1.8, 1.5],
            &default_prior(RoadUserClass::Car).unwrap(),
        );
        let u = Vector2::new(1.0, 1.0).normalize();
        let v = Vector2::new(-1.0, 1.0).normalize();
        let along = (u.transpose() * c * u)[0].sqrt();
        assert!(
            (along - 30.0 * 2f64.sqrt() * 0.2 / 4.0).abs() < 1e-9,
            "{along}"
        );
        assert!((v.transpose() * c * v)[0].abs() < 1e-9);
    }
}
