//! The calibration overlay: on the camera's reference image, observed GCPs (green rings) and
//! their reprojections (red crosses, joined by a line), a metric grid on the road (white, 5 m;
//! axis lines thicker), the horizon (yellow), and lines towards v1 (blue), v2 (magenta) and v3
//! (cyan). Everything is drawn in distorted pixels, so it sits on the image as the camera saw it.

use super::Calibration;
use crate::geometry::HPoint2;
use image::{Rgb, RgbImage};
use nalgebra::{Point3, Vector2};

fn put(img: &mut RgbImage, x: i64, y: i64, c: Rgb<u8>) {
    if x >= 0 && y >= 0 && (x as u32) < img.width() && (y as u32) < img.height() {
        img.put_pixel(x as u32, y as u32, c);
    }
}

fn dot(img: &mut RgbImage, p: Vector2<f64>, r: i64, c: Rgb<u8>) {
    let (x, y) = (p.x.round() as i64, p.y.round() as i64);
    for dy in -r..=r {
        for dx in -r..=r {
            put(img, x + dx, y + dy, c);
        }
    }
}

/// A straight segment clipped to a generous frame around the image, `thick` pixels wide.
fn segment(img: &mut RgbImage, a: Vector2<f64>, b: Vector2<f64>, thick: i64, c: Rgb<u8>) {
    let (w, h) = (img.width() as f64, img.height() as f64);
    // Liang-Barsky clip to [-1, w] x [-1, h].
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    let d = b - a;
    for (p, q) in [
        (-d.x, a.x + 1.0),
        (d.x, w - a.x),
        (-d.y, a.y + 1.0),
        (d.y, h - a.y),
    ] {
        if p == 0.0 {
            if q < 0.0 {
                return;
            }
        } else {
            let r = q / p;
            if p < 0.0 {
                t0 = t0.max(r);
            } else {
                t1 = t1.min(r);
            }
        }
    }
    if t0 > t1 {
        return;
    }
    let (a2, b2) = (a + d * t0, a + d * t1);
    let n = ((b2 - a2).abs().max() as usize).max(1);
    let r = thick / 2;
    for i in 0..=n {
        let p = a2 + (b2 - a2) * (i as f64 / n as f64);
        dot(img, p, r, c);
    }
}

/// A line in the image through `p` towards the vanishing point `v` (homogeneous).
fn towards(img: &mut RgbImage, p: Vector2<f64>, v: &HPoint2, c: Rgb<u8>) {
    let end = match v.to_euclidean() {
        Some(e) => e,
        None => p + Vector2::new(v.0.x, v.0.y).normalize() * 1e5,
    };
    segment(img, p, end, 1, c);
}

/// Draws the overlay on a copy of the reference image (RGB).
pub fn draw(reference: &RgbImage, c: &Calibration) -> RgbImage {
    let mut img = reference.clone();
    let (w, h) = (img.width() as f64, img.height() as f64);
    // Distorted pixel of an offset-world point; None behind the camera.
    let project = |p: &Point3<f64>| c.camera.project(p);
    // Grid: 5 m over the GCPs' extent plus 15 m, drawn as polylines so distortion bends them.
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for g in &c.gcps {
        x0 = x0.min(g.point_in_world.x);
        x1 = x1.max(g.point_in_world.x);
        y0 = y0.min(g.point_in_world.y);
        y1 = y1.max(g.point_in_world.y);
    }
    if c.gcps.is_empty() {
        (x0, x1, y0, y1) = (-30.0, 30.0, -30.0, 30.0);
    }
    let snap = |v: f64, up: bool| {
        if up {
            (v / 5.0).ceil() * 5.0
        } else {
            (v / 5.0).floor() * 5.0
        }
    };
    let (x0, x1, y0, y1) = (
        snap(x0 - 15.0, false),
        snap(x1 + 15.0, true),
        snap(y0 - 15.0, false),
        snap(y1 + 15.0, true),
    );
    let white = Rgb([255, 255, 255]);
    let in_view = |px: &Vector2<f64>| px.x > -w && px.x < 2.0 * w && px.y > -h && px.y < 2.0 * h;
    // A grid line from ground point a to b, sampled so that distortion bends it; the axes of the
    // frame (x = 0, y = 0) thicker.
    let grid_line = |img: &mut RgbImage, a: Vector2<f64>, b: Vector2<f64>, thick: i64| {
        let steps = 40;
        let px: Vec<Option<Vector2<f64>>> = (0..=steps)
            .map(|i| {
                let g = a + (b - a) * (i as f64 / steps as f64);
                project(&Point3::new(g.x, g.y, c.plane.z_at(g.x, g.y))).filter(in_view)
            })
            .collect();
        for pair in px.windows(2) {
            if let (Some(a), Some(b)) = (pair[0], pair[1]) {
                segment(img, a, b, thick, white);
            }
        }
    };
    let thickness = |v: f64| if v.abs() < 1e-9 { 3 } else { 1 };
    let mut x = x0;
    while x <= x1 + 1e-9 {
        grid_line(
            &mut img,
            Vector2::new(x, y0),
            Vector2::new(x, y1),
            thickness(x),
        );
        x += 5.0;
    }
    let mut y = y0;
    while y <= y1 + 1e-9 {
        grid_line(
            &mut img,
            Vector2::new(x0, y),
            Vector2::new(x1, y),
            thickness(y),
        );
        y += 5.0;
    }
    // Horizon: where it crosses the image (ideal pixels; distortion is not applied to a line at
    // infinity).
    let l = c.vps.horizon.0;
    if l.y.abs() > 1e-12 {
        let ya = -(l.z) / l.y;
        let yb = -(l.x * (w - 1.0) + l.z) / l.y;
        segment(
            &mut img,
            Vector2::new(0.0, ya),
            Vector2::new(w - 1.0, yb),
            3,
            Rgb([255, 220, 0]),
        );
    }
    // Lines towards each vanishing point from a few points on the road.
    let anchors: Vec<Vector2<f64>> = c
        .gcps
        .iter()
        .filter(|g| g.inlier)
        .map(|g| g.px_ideal)
        .take(6)
        .chain(
            [(0.25, 0.8), (0.5, 0.8), (0.75, 0.8)]
                .into_iter()
                .map(|(a, b)| Vector2::new(a * w, b * h)),
        )
        .collect();
    for p in &anchors {
        towards(&mut img, *p, &c.vps.vp1, Rgb([40, 90, 255]));
        towards(&mut img, *p, &c.vps.vp2, Rgb([230, 0, 230]));
        towards(&mut img, *p, &c.vps.vp3, Rgb([0, 230, 230]));
    }
    // GCPs: observed (green ring), reprojected through the camera model (red cross).
    for g in &c.gcps {
        let obs = g.px_observed;
        let green = if g.inlier {
            Rgb([0, 230, 0])
        } else {
            Rgb([255, 140, 0])
        };
        for i in 0..48 {
            let a = i as f64 / 48.0 * std::f64::consts::TAU;
            dot(
                &mut img,
                obs + Vector2::new(a.cos(), a.sin()) * 9.0,
                1,
                green,
            );
        }
        if let Some(r) = project(&g.point_in_world) {
            segment(&mut img, obs, r, 1, Rgb([255, 0, 0]));
            segment(
                &mut img,
                r + Vector2::new(-7.0, -7.0),
                r + Vector2::new(7.0, 7.0),
                2,
                Rgb([255, 0, 0]),
            );
            segment(
                &mut img,
                r + Vector2::new(-7.0, 7.0),
                r + Vector2::new(7.0, -7.0),
                2,
                Rgb([255, 0, 0]),
            );
        }
    }
    img
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clipped_segments_stay_inside() {
        let mut img = RgbImage::new(50, 40);
        segment(
            &mut img,
            Vector2::new(-1e6, 20.0),
            Vector2::new(1e6, 20.0),
            1,
            Rgb([255, 0, 0]),
        );
        assert_eq!(*img.get_pixel(0, 20), Rgb([255, 0, 0]));
        assert_eq!(*img.get_pixel(49, 20), Rgb([255, 0, 0]));
        assert_eq!(*img.get_pixel(10, 10), Rgb([0, 0, 0]));
        // Fully outside: nothing drawn, no panic.
        segment(
            &mut img,
            Vector2::new(-100.0, -100.0),
            Vector2::new(-50.0, -10.0),
            3,
            Rgb([0, 255, 0]),
        );
        assert!(img.pixels().all(|p| p[1] == 0));
    }
}
