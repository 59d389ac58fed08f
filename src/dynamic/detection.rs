//! A road user's box as the tracker's measurement: its footprint on the ground, its size,
//! class and heading, and the camera's measurement noise there.

use crate::boxes::{BoxFlag, ClassSource, RoadUserBox};
use crate::calibration::Calibration;
use crate::domain::RoadUserClass;
use crate::tracking::{
    hidden_contact_covariance, position_covariance, Detection, DetectionQuality, TrackerOptions,
};
use nalgebra::{Matrix2, Point3, Vector2};

/// The detection of a road user's box, with the camera's measurement noise (the size prior
/// the box was fitted with places a box whose ground contact is hidden). A box whose size no
/// single road user has ([`crate::boxes::size_is_one_road_users`]: the background model's
/// merged blobs, a queue of cars boxed as one long low "truck") is not confident, as a poorly
/// fitted one is: it may update a recent track but starts none (twelve eval scenes,
/// `tools/eval_scenes.sh`: mean MOTA 42.6 -> 44.4 %).
pub fn detection_of(
    b: &RoadUserBox,
    cal: &Calibration,
    instance: usize,
    opts: &TrackerOptions,
) -> Detection {
    let f = &b.footprint_world;
    let center = Vector2::new(
        (f[0][0] + f[1][0] + f[2][0] + f[3][0]) / 4.0,
        (f[0][1] + f[1][1] + f[2][1] + f[3][1]) / 4.0,
    );
    let z = (f[0][2] + f[1][2] + f[2][2] + f[3][2]) / 4.0;
    let g = &b.ground_box;
    let one_road_user =
        crate::boxes::size_is_one_road_users(g.length_m, g.width_m, g.height_m, b.silhouette_cut);
    let quality = if is_poor(b) || !one_road_user {
        DetectionQuality::PoorFit
    } else if b.flags.is_empty() {
        DetectionQuality::Clean
    } else {
        DetectionQuality::Partial
    };
    let size_m = [g.length_m, g.width_m, g.height_m];
    // The view on the ground, from the camera to the footprint centre.
    let cam = cal.camera.center_in_world();
    let off = &cal.world_offset;
    let ray = Vector2::new(center.x - off.x - cam.x, center.y - off.y - cam.y);
    let hidden_contact_cov = match (b.ground_contact_hidden, &b.prior) {
        (true, Some(prior)) => hidden_contact_covariance(ray, cam.z - (z - off.z), size_m, prior),
        _ => Matrix2::zeros(),
    };
    Detection {
        center_xy: center,
        z,
        footprint_xy: [0, 1, 2, 3].map(|k| Vector2::new(f[k][0], f[k][1])),
        heading_rad: (b.class != RoadUserClass::Pedestrian).then_some(g.heading_rad),
        size_m,
        class: b.class,
        class_weight: match b.class_source {
            ClassSource::MaskSource => 1.0,
            ClassSource::Size => 0.5,
        },
        position_cov: position_covariance(
            &cal.image_from_ground,
            g.center,
            opts.pixel_sigma_px,
            opts.min_position_sigma_m,
        ),
        hidden_contact_cov,
        ground_contact_hidden: b.ground_contact_hidden,
        view_xy: ray.try_normalize(1e-9),
        quality,
        instance,
        embedding: None,
        // Only a whole, well-fitted view tells the body types apart.
        body_log_lik: b
            .body_log_lik
            .filter(|_| quality == DetectionQuality::Clean),
    }
}

/// Whether a world ground point is inside a camera's image.
pub fn camera_sees(cal: &Calibration, xy: Vector2<f64>, z: f64) -> bool {
    let o = cal.world_offset;
    let p = Point3::new(xy.x - o.x, xy.y - o.y, z - o.z);
    cal.camera
        .project(&p)
        .is_some_and(|px| cal.camera.intrinsics.contains(px))
}

/// Whether the box stage flagged the fit as poor.
pub(crate) fn is_poor(b: &RoadUserBox) -> bool {
    b.flags.iter().any(|f| matches!(f, BoxFlag::PoorFit { .. }))
}
