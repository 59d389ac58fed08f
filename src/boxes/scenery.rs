//! The site's structures as one camera sees them: poles, signs, signal heads, walls, parked
//! vehicles of the survey (every point of the registered cloud standing clear of the ground
//! model). A road user behind a sign plate shows the box stage only what is above the plate; a
//! segmentation model's mask stops at the plate's edge as it stops at a nearer car's, but no
//! other mask is there to say so, and the box stage took the cut edge for the feet (a
//! pedestrian of 0.9 m standing 5 m beyond where it stands). Rasterised once per camera, the
//! structures cut silhouettes as nearer road users' masks do ([`super::silhouette`]).
//!
//! Each structure point is splatted as a disk of the cloud's point spacing (the median distance
//! from a structure point to its nearest neighbour: the radius that closes the gaps between the
//! samples of a surface) at its depth, keeping per pixel the nearest structure's horizontal
//! distance from the camera. Pure geometry: the caller gives the points in the calibration's
//! frame.

use crate::calibration::Calibration;
use nalgebra::{Point3, Vector3};
use std::collections::HashMap;

/// Points this far above the ground model are structures, m (curbs are 0.15 m).
pub const MIN_HEIGHT_M: f64 = 0.3;

/// Splat radii are clamped to this many pixels (a point a metre from the lens would cover the
/// image).
const MAX_RADIUS_PX: f64 = 24.0;
/// Points nearer the camera than this (along its axis) are left out: the camera's own pole and
/// mount.
const MIN_DEPTH_M: f64 = 1.0;

/// Per pixel of one camera's image, the horizontal distance (m) from the camera to the nearest
/// structure seen there.
#[derive(Clone, Debug, PartialEq)]
pub struct Scenery {
    /// The image's width, pixels.
    pub width_px: u32,
    /// The image's height, pixels.
    pub height_px: u32,
    /// Row-major; `f32::INFINITY` where no structure is seen.
    distance_m: Vec<f32>,
    /// The splat radius used, m.
    pub spacing_m: f64,
}

impl Scenery {
    /// Rasterises `points` (structure points in the calibration's frame: the world CRS minus
    /// its offset) for `cal`'s camera. `spacing_m` is the splat radius, m (`None`: the points'
    /// own [`median_spacing_m`]).
    pub fn from_points(
        cal: &Calibration,
        points: &[Vector3<f64>],
        spacing_m: Option<f64>,
    ) -> Scenery {
        let k = &cal.camera.intrinsics;
        let (w, h) = (k.width_px, k.height_px);
        let spacing_m = spacing_m.unwrap_or_else(|| median_spacing_m(points));
        let mut distance_m = vec![f32::INFINITY; w as usize * h as usize];
        let camera_from_world = cal.camera.camera_from_world();
        let c = cal.camera.center_in_world();
        for p in points {
            let q = Point3::from(*p);
            let depth = (camera_from_world * q).z;
            if depth < MIN_DEPTH_M {
                continue;
            }
            let Some(px) = cal.camera.project(&q) else {
                continue;
            };
            let r = (spacing_m * k.fx_px / depth).clamp(0.7, MAX_RADIUS_PX);
            let d = (p.x - c.x).hypot(p.y - c.y) as f32;
            let (x0, x1) = ((px.x - r).floor().max(0.0), (px.x + r).ceil());
            let (y0, y1) = ((px.y - r).floor().max(0.0), (px.y + r).ceil());
            if x1 < 0.0 || y1 < 0.0 || x0 >= w as f64 || y0 >= h as f64 {
                continue;
            }
            let (x1, y1) = (
                x1.min(w as f64 - 1.0) as usize,
                y1.min(h as f64 - 1.0) as usize,
            );
            for y in y0 as usize..=y1 {
                let dy = y as f64 + 0.5 - px.y;
                for x in x0 as usize..=x1 {
                    let dx = x as f64 + 0.5 - px.x;
                    if dx * dx + dy * dy <= r * r {
                        let cell = &mut distance_m[y * w as usize + x];
                        *cell = cell.min(d);
                    }
                }
            }
        }
        Scenery {
            width_px: w,
            height_px: h,
            distance_m,
            spacing_m,
        }
    }

    /// [`Scenery::from_points`] of points in the scene CRS (e.g.
    /// `StaticResult::structure_points_in_crs(MIN_HEIGHT_M)`).
    pub fn from_points_in_crs(cal: &Calibration, points_in_crs: &[Vector3<f64>]) -> Scenery {
        let local: Vec<Vector3<f64>> = points_in_crs.iter().map(|p| p - cal.world_offset).collect();
        Scenery::from_points(cal, &local, None)
    }

    /// The nearest structure's horizontal distance from the camera at pixel (x, y), m;
    /// `None` where none is seen or outside the image.
    pub fn distance_at(&self, x: i64, y: i64) -> Option<f64> {
        if x < 0 || y < 0 || x >= self.width_px as i64 || y >= self.height_px as i64 {
            return None;
        }
        let d = self.distance_m[y as usize * self.width_px as usize + x as usize];
        d.is_finite().then_some(d as f64)
    }

    /// Pixels where a structure is seen.
    pub fn covered_px(&self) -> usize {
        self.distance_m.iter().filter(|d| d.is_finite()).count()
    }
}

/// The median distance from a point to its nearest neighbour within 1 m (points with none are
/// left out: strays), m; 0.1 m when no point has a neighbour. A voxel hash of 1 m cells: each
/// point looks at its own and the 26 cells around it.
pub fn median_spacing_m(points: &[Vector3<f64>]) -> f64 {
    let key = |p: &Vector3<f64>| (p.x.floor() as i64, p.y.floor() as i64, p.z.floor() as i64);
    let mut cells: HashMap<(i64, i64, i64), Vec<usize>> = HashMap::new();
    for (i, p) in points.iter().enumerate() {
        cells.entry(key(p)).or_default().push(i);
    }
    let mut nn: Vec<f64> = Vec::with_capacity(points.len());
    for (i, p) in points.iter().enumerate() {
        let (a, b, c) = key(p);
        let mut best = f64::INFINITY;
        for da in -1..=1 {
            for db in -1..=1 {
                for dc in -1..=1 {
                    for &j in cells.get(&(a + da, b + db, c + dc)).into_iter().flatten() {
                        if j != i {
                            best = best.min((points[j] - p).norm_squared());
                        }
                    }
                }
            }
        }
        if best <= 1.0 {
            nn.push(best.sqrt());
        }
    }
    crate::geometry::median(&mut nn).unwrap_or(0.1)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spacing_of_a_grid_is_its_step() {
        let pts: Vec<Vector3<f64>> = (0..20)
            .flat_map(|i| (0..20).map(move |j| Vector3::new(i as f64 * 0.2, 0.0, j as f64 * 0.2)))
            .collect();
        assert!((median_spacing_m(&pts) - 0.2).abs() < 1e-9);
        // Strays farther than 1 m from everything do not count.
        assert_eq!(
            median_spacing_m(&[Vector3::zeros(), Vector3::new(5.0, 0.0, 0.0)]),
            0.1
        );
    }
}
