//! A small exact software renderer for the simulator: textured ground by ray casting, convex-part
//! meshes by rasterisation, planar sun shadows, sensor noise, and per-pixel instance ids.
//!
//! Lens distortion is handled exactly rather than by resampling: every pixel stores the ideal
//! normalised coordinates `(x/z, y/z)` of its ray (the undistorted pixel centre), and a triangle
//! covers a pixel when that ideal point lies inside the triangle's ideal projection, where edges
//! are straight. Depth is the exact intersection of the pixel's ray with the triangle's plane,
//! `z = d / (n . (x_n, y_n, 1))`. So masks are the exact visible silhouettes sampled at pixel
//! centres, with or without distortion, and a ray-casting oracle reproduces them.

use super::site::{Site, Surface};
use crate::formats::rle::PixelBox;
use crate::geometry::polygon::{convex_contains, convex_hull};
use crate::geometry::{Camera, Mesh};
use nalgebra::{Point3, Vector2, Vector3};

/// Sun and sky light.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Light {
    /// Unit vector towards the sun (z > 0).
    pub sun_dir: Vector3<f64>,
    /// Ambient light's share of the shading.
    pub ambient: f32,
    /// Direct sunlight's share.
    pub diffuse: f32,
}

impl Light {
    /// The light of a sun at `elevation_deg` and `azimuth_deg` (clockwise from north).
    pub fn from_sun(elevation_deg: f64, azimuth_deg: f64) -> Light {
        let (e, a) = (elevation_deg.to_radians(), azimuth_deg.to_radians());
        // Azimuth clockwise from north (y), as surveyors give it.
        Light {
            sun_dir: Vector3::new(e.cos() * a.sin(), e.cos() * a.cos(), e.sin()),
            ambient: 0.42,
            diffuse: 0.75,
        }
    }
    fn shade(&self, albedo: [f32; 3], normal: &Vector3<f64>) -> [f32; 3] {
        let lambert = normal.dot(&self.sun_dir).max(0.0) as f32;
        let sky = 0.12 * normal.z.max(0.0) as f32;
        let f = self.ambient + self.diffuse * lambert + sky;
        albedo.map(|c| c * f)
    }
    /// Brightness of lit ground relative to shadowed ground's.
    fn ground_shadow_factor(&self) -> f32 {
        let lit = self.ambient + self.diffuse * self.sun_dir.z as f32 + 0.12;
        (self.ambient + 0.12) / lit
    }
}

/// Statistics of one instance in one rendered frame.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct InstanceStats {
    /// Pixels it would cover with no occluders (within the image).
    pub amodal_px: u64,
    /// Pixels where it is the front surface.
    pub visible_px: u64,
    /// Bounds of its visible pixels (valid when `visible_px > 0`).
    pub bbox: Option<PixelBox>,
    /// Whether part of it projects outside the image or behind the camera.
    pub truncated: bool,
}

/// One rendered frame.
pub struct Frame {
    /// Packed 8-bit BGR, row-major.
    pub bgr: Vec<u8>,
    /// Per pixel: 0 for the background, k + 1 for instance k.
    pub ids: Vec<u16>,
    /// Per road user in view, its visibility figures.
    pub stats: Vec<InstanceStats>,
}

/// Everything about one camera that does not change from frame to frame.
pub struct CameraView {
    /// The camera, site frame.
    pub camera: Camera,
    width: usize,
    height: usize,
    /// Ideal normalised coordinates of each pixel's ray.
    norm: Vec<[f64; 2]>,
    /// Normalised radius up to which the distortion model is invertible.
    monotonic_r: f64,
    bg_rgb: Vec<[f32; 3]>,
    bg_depth: Vec<f32>,
    /// Ground point (x, y) seen at each pixel, NaN where the pixel does not see open ground.
    bg_ground: Vec<[f32; 2]>,
    light: Light,
    shadow_factor: f32,
    gamma_lut: Vec<u8>,
}

const SKY_TOP: [f32; 3] = [0.32, 0.48, 0.80];
const SKY_HORIZON: [f32; 3] = [0.70, 0.78, 0.88];
const HAZE_M: f64 = 900.0;
const NEAR_M: f64 = 0.05;

impl CameraView {
    /// Precomputes rays and the static background (ground, street furniture, their shadows).
    pub fn new(camera: Camera, site: &Site, light: Light) -> CameraView {
        let k = camera.intrinsics;
        let (width, height) = (k.width_px as usize, k.height_px as usize);
        let mut norm = Vec::with_capacity(width * height);
        for v in 0..height {
            for u in 0..width {
                let n = k
                    .normalized_from_px(Vector2::new(u as f64, v as f64))
                    .unwrap_or_else(|_| {
                        panic!("distortion not invertible at pixel ({u}, {v}): use a milder lens")
                    });
                norm.push([n.x, n.y]);
            }
        }
        let rot = camera.world_from_camera.rotation;
        let c = camera.center_in_world();
        let mut bg_rgb = vec![[0.0f32; 3]; width * height];
        let mut bg_depth = vec![f32::INFINITY; width * height];
        let mut bg_ground = vec![[f32::NAN; 2]; width * height];
        let lit_ground = light.ambient + light.diffuse * light.sun_dir.z as f32 + 0.12;
        for (p, n) in norm.iter().enumerate() {
            let ray = rot * Vector3::new(n[0], n[1], 1.0); // camera z = 1 along the ray
            let dir = ray.normalize();
            let sky = {
                let t = (dir.z.max(0.0) as f32).powf(0.5);
                [0, 1, 2].map(|i| SKY_HORIZON[i] + (SKY_TOP[i] - SKY_HORIZON[i]) * t)
            };
            if ray.z >= -1e-9 {
                bg_rgb[p] = sky;
                continue;
            }
            let hit = |z: f64| {
                let t = (z - c.z) / ray.z;
                (t, c.x + t * ray.x, c.y + t * ray.y)
            };
            let (t_top, xs, ys) = hit(site.curb_height_m);
            let (t, albedo, ground_xy) = if site.surface_at(xs, ys) == Surface::Sidewalk {
                (t_top, site.ground_albedo(xs, ys).0, Some([xs, ys]))
            } else {
                let (t0, x0, y0) = hit(0.0);
                if site.surface_at(x0, y0) == Surface::Sidewalk {
                    // The ray passed the sidewalk level outside it and ends under it: the curb face.
                    (t0, site.curb_face_albedo(), None)
                } else {
                    (t0, site.ground_albedo(x0, y0).0, Some([x0, y0]))
                }
            };
            let dist = t * ray.norm();
            let haze = (1.0 - (-dist / HAZE_M).exp()) as f32;
            bg_rgb[p] =
                [0, 1, 2].map(|i| albedo[i] * lit_ground * (1.0 - haze) + SKY_HORIZON[i] * haze);
            bg_depth[p] = t as f32;
            if let Some([x, y]) = ground_xy {
                bg_ground[p] = [x as f32, y as f32];
            }
        }
        let gamma_lut = (0..4096)
            .map(|i| ((i as f64 / 4095.0 * 1.25).powf(1.0 / 2.2).min(1.0) * 255.0).round() as u8)
            .collect();
        let mut view = CameraView {
            camera,
            width,
            height,
            norm,
            monotonic_r: k.distortion.monotonic_radius(),
            bg_rgb,
            bg_depth,
            bg_ground,
            light,
            shadow_factor: light.ground_shadow_factor(),
            gamma_lut,
        };
        // Street furniture and its shadows.
        let meshes: Vec<Mesh> = site
            .objects
            .iter()
            .map(|o| Mesh::from_parts(&o.parts))
            .collect();
        let mut shadow = vec![false; width * height];
        for m in &meshes {
            view.mark_shadow(m, &mut shadow);
        }
        for (p, s) in shadow.iter().enumerate() {
            if *s {
                view.bg_rgb[p] = view.bg_rgb[p].map(|c| c * view.shadow_factor);
            }
        }
        let mut rgb = std::mem::take(&mut view.bg_rgb);
        let mut depth = std::mem::take(&mut view.bg_depth);
        for m in &meshes {
            view.draw_mesh(m, &mut rgb, &mut depth, |_, _| {});
        }
        view.bg_rgb = rgb;
        view.bg_depth = depth;
        view
    }

    /// Image width, pixels.
    pub fn width(&self) -> usize {
        self.width
    }
    /// Image height, pixels.
    pub fn height(&self) -> usize {
        self.height
    }

    /// Camera-frame depth of the static scene at each pixel (infinite for the sky).
    pub fn background_depth(&self) -> &[f32] {
        &self.bg_depth
    }

    /// Pixel bounds covering a set of ideal normalised points, with distortion; `None` when a
    /// point is outside the region where distortion is invertible (use the whole image then).
    fn px_bounds(&self, pts: &[Vector2<f64>]) -> Option<(f64, f64, f64, f64)> {
        let k = &self.camera.intrinsics;
        let mut b = (
            f64::INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
        );
        for q in pts {
            if q.norm() > 0.9 * self.monotonic_r {
                return None;
            }
            let px = k.px_from_normalized(*q);
            b = (b.0.min(px.x), b.1.min(px.y), b.2.max(px.x), b.3.max(px.y));
        }
        Some(b)
    }

    fn clamp_box(
        &self,
        b: Option<(f64, f64, f64, f64)>,
        margin: f64,
    ) -> Option<(usize, usize, usize, usize)> {
        let (w, h) = (self.width as f64, self.height as f64);
        let (x0, y0, x1, y1) = match b {
            None => (0.0, 0.0, w - 1.0, h - 1.0),
            Some((a, b, c, d)) => (
                (a - margin).floor(),
                (b - margin).floor(),
                (c + margin).ceil(),
                (d + margin).ceil(),
            ),
        };
        if x1 < 0.0 || y1 < 0.0 || x0 > w - 1.0 || y0 > h - 1.0 {
            return None;
        }
        Some((
            x0.max(0.0) as usize,
            y0.max(0.0) as usize,
            x1.min(w - 1.0) as usize,
            y1.min(h - 1.0) as usize,
        ))
    }

    /// Calls `hit(pixel, depth)` for every pixel whose ray meets the triangle (camera coordinates,
    /// all three vertices in front of the near plane).
    fn raster_clipped(&self, p: [Vector3<f64>; 3], hit: &mut impl FnMut(usize, f32)) {
        let q = p.map(|v| Vector2::new(v.x / v.z, v.y / v.z));
        let area = (q[1] - q[0]).perp(&(q[2] - q[0]));
        if area.abs() < 1e-14 {
            return;
        }
        let sign = area.signum();
        let n = (p[1] - p[0]).cross(&(p[2] - p[0]));
        let d = n.dot(&p[0]);
        let mut samples = Vec::with_capacity(12);
        for i in 0..3 {
            let (a, b) = (q[i], q[(i + 1) % 3]);
            for f in [0.0, 0.25, 0.5, 0.75] {
                samples.push(a + (b - a) * f);
            }
        }
        let bounds = if self.camera.intrinsics.distortion.is_zero() {
            self.px_bounds(&q)
        } else {
            self.px_bounds(&samples)
        };
        let Some((x0, y0, x1, y1)) = self.clamp_box(bounds, 1.5) else {
            return;
        };
        let e = [0, 1, 2].map(|i| {
            let (a, b) = (q[i], q[(i + 1) % 3]);
            // inside when sign * ((b - a) x (x - a)) >= 0: ax * X + ay * Y + c >= 0
            let (ex, ey) = (b.x - a.x, b.y - a.y);
            (-ey * sign, ex * sign, (ey * a.x - ex * a.y) * sign)
        });
        for y in y0..=y1 {
            let row = y * self.width;
            for x in x0..=x1 {
                let idx = row + x;
                let [xn, yn] = self.norm[idx];
                if e.iter().all(|(a, b, c)| a * xn + b * yn + c >= 0.0) {
                    let z = d / (n.x * xn + n.y * yn + n.z);
                    hit(idx, z as f32);
                }
            }
        }
    }

    /// Clips a camera-frame triangle at the near plane and rasterises what is left.
    fn raster(&self, p: [Vector3<f64>; 3], hit: &mut impl FnMut(usize, f32)) {
        let inside = p.map(|v| v.z >= NEAR_M);
        match inside.iter().filter(|b| **b).count() {
            3 => self.raster_clipped(p, hit),
            0 => {}
            _ => {
                let mut poly = Vec::with_capacity(4);
                for i in 0..3 {
                    let (a, b) = (p[i], p[(i + 1) % 3]);
                    if a.z >= NEAR_M {
                        poly.push(a);
                    }
                    if (a.z >= NEAR_M) != (b.z >= NEAR_M) {
                        let t = (NEAR_M - a.z) / (b.z - a.z);
                        poly.push(a + (b - a) * t);
                    }
                }
                for i in 1..poly.len() - 1 {
                    self.raster_clipped([poly[0], poly[i], poly[i + 1]], hit);
                }
            }
        }
    }

    /// Draws a world-frame mesh with the z-buffer; `on_pixel(pixel, visible)` sees every covered
    /// pixel once per covering front-facing triangle.
    fn draw_mesh(
        &self,
        mesh: &Mesh,
        rgb: &mut [[f32; 3]],
        depth: &mut [f32],
        mut on_pixel: impl FnMut(usize, bool),
    ) {
        let cw = self.camera.camera_from_world();
        let c = self.camera.center_in_world();
        for t in &mesh.triangles {
            if t.normal.dot(&(t.vertices[0] - c)) >= 0.0 {
                continue; // back face: hidden by the convex part's front faces
            }
            let colour = self.light.shade(t.albedo, &t.normal);
            let pc = t.vertices.map(|v| (cw * v).coords);
            self.raster(pc, &mut |idx, z| {
                let visible = z < depth[idx];
                if visible {
                    depth[idx] = z;
                    rgb[idx] = colour;
                }
                on_pixel(idx, visible);
            });
        }
    }

    /// Marks the ground pixels in the shadow of a world-frame mesh (planar shadows on z = 0).
    fn mark_shadow(&self, mesh: &Mesh, shadow: &mut [bool]) {
        let s = self.light.sun_dir;
        let polys: Vec<Vec<Vector2<f64>>> = mesh
            .part_vertices
            .iter()
            .map(|vs| {
                let pts: Vec<Vector2<f64>> = vs
                    .iter()
                    .map(|v| {
                        let z = v.z.max(0.0);
                        Vector2::new(v.x - z * s.x / s.z, v.y - z * s.y / s.z)
                    })
                    .collect();
                convex_hull(&pts)
            })
            .filter(|h| h.len() >= 3)
            .collect();
        if polys.is_empty() {
            return;
        }
        let (mut gx0, mut gy0, mut gx1, mut gy1) = (
            f64::INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
        );
        for p in polys.iter().flatten() {
            gx0 = gx0.min(p.x);
            gy0 = gy0.min(p.y);
            gx1 = gx1.max(p.x);
            gy1 = gy1.max(p.y);
        }
        let cw = self.camera.camera_from_world();
        let corners: Option<Vec<Vector2<f64>>> = [(gx0, gy0), (gx1, gy0), (gx1, gy1), (gx0, gy1)]
            .iter()
            .flat_map(|&(x, y)| [0.0, 0.2].map(move |z| Point3::new(x, y, z)))
            .map(|p| {
                let q = cw * p;
                (q.z > NEAR_M).then(|| Vector2::new(q.x / q.z, q.y / q.z))
            })
            .collect();
        let bounds = corners.and_then(|c| self.px_bounds(&c));
        let Some((x0, y0, x1, y1)) = self.clamp_box(bounds, 2.0) else {
            return;
        };
        for y in y0..=y1 {
            for x in x0..=x1 {
                let idx = y * self.width + x;
                let [gx, gy] = self.bg_ground[idx];
                if gx.is_nan() {
                    continue;
                }
                let g = Vector2::new(gx as f64, gy as f64);
                if g.x < gx0 || g.x > gx1 || g.y < gy0 || g.y > gy1 {
                    continue;
                }
                if polys.iter().any(|poly| convex_contains(poly, g)) {
                    shadow[idx] = true;
                }
            }
        }
    }

    /// Whether any vertex of the mesh projects outside the image (or behind the camera).
    fn is_truncated(&self, mesh: &Mesh) -> bool {
        let cw = self.camera.camera_from_world();
        let k = &self.camera.intrinsics;
        mesh.part_vertices.iter().flatten().any(|v| {
            let q = cw * v;
            if q.z <= NEAR_M {
                return true;
            }
            let n = Vector2::new(q.x / q.z, q.y / q.z);
            n.norm() > 0.9 * self.monotonic_r || !k.contains(k.px_from_normalized(n))
        })
    }

    /// Renders road users (world-frame meshes) over the background, with shadows and noise.
    pub fn render(&self, instances: &[Mesh], noise: &mut SensorNoise) -> Frame {
        let n = self.width * self.height;
        let mut rgb = self.bg_rgb.clone();
        let mut depth = self.bg_depth.clone();
        let mut shadow = vec![false; n];
        for m in instances {
            self.mark_shadow(m, &mut shadow);
        }
        for (p, s) in shadow.iter().enumerate() {
            // Only ground in its own light: the background depth tells the ground from furniture.
            if *s && depth[p] == self.bg_depth[p] && !self.bg_ground[p][0].is_nan() {
                rgb[p] = rgb[p].map(|c| c * self.shadow_factor);
            }
        }
        let mut ids = vec![0u16; n];
        let mut stamp = vec![u16::MAX; n];
        let mut stats = vec![InstanceStats::default(); instances.len()];
        for (k, m) in instances.iter().enumerate() {
            let id = (k + 1) as u16;
            let mut amodal = 0u64;
            self.draw_mesh(m, &mut rgb, &mut depth, |idx, visible| {
                if stamp[idx] != id {
                    stamp[idx] = id;
                    amodal += 1;
                }
                if visible {
                    ids[idx] = id;
                }
            });
            stats[k].amodal_px = amodal;
            stats[k].truncated = self.is_truncated(m);
        }
        for (idx, &id) in ids.iter().enumerate() {
            if id == 0 {
                continue;
            }
            let s = &mut stats[id as usize - 1];
            s.visible_px += 1;
            let (x, y) = ((idx % self.width) as u32, (idx / self.width) as u32);
            s.bbox = Some(match s.bbox {
                None => PixelBox {
                    x0: x,
                    y0: y,
                    x1: x,
                    y1: y,
                },
                Some(b) => PixelBox {
                    x0: b.x0.min(x),
                    y0: b.y0.min(y),
                    x1: b.x1.max(x),
                    y1: b.y1.max(y),
                },
            });
        }
        Frame {
            bgr: self.to_bgr(&rgb, noise),
            ids,
            stats,
        }
    }

    /// The static background alone (the camera's reference frame), with noise.
    pub fn render_background(&self, noise: &mut SensorNoise) -> Vec<u8> {
        self.to_bgr(&self.bg_rgb, noise)
    }

    fn to_bgr(&self, rgb: &[[f32; 3]], noise: &mut SensorNoise) -> Vec<u8> {
        let mut out = Vec::with_capacity(rgb.len() * 3);
        for c in rgb {
            for ch in [2, 1, 0] {
                let v = self.gamma_lut[((c[ch] / 1.25).clamp(0.0, 1.0) * 4095.0) as usize] as i32;
                out.push((v + noise.next_dn()).clamp(0, 255) as u8);
            }
        }
        out
    }
}

/// Deterministic Gaussian sensor noise in digital numbers (xorshift64* over a table of
/// Gaussian deviates: ~1 ns a sample instead of ~20 for Box-Muller).
pub struct SensorNoise {
    state: u64,
    table: Vec<i8>,
}

impl SensorNoise {
    /// Gaussian sensor noise of `sigma_dn` (8-bit DN), seeded.
    pub fn new(sigma_dn: f64, seed: u64) -> SensorNoise {
        use rand::SeedableRng;
        use rand_distr::{Distribution, Normal};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0x005E_ED0F_5E45);
        let normal = Normal::new(0.0, sigma_dn.max(0.0)).expect("sigma >= 0");
        let table = (0..4096)
            .map(|_| normal.sample(&mut rng).round().clamp(-127.0, 127.0) as i8)
            .collect();
        SensorNoise {
            state: seed | 1,
            table,
        }
    }
    /// Restarts the stream for another frame.
    pub fn reseed(&mut self, seed: u64) {
        self.state = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    }
    fn next_dn(&mut self) -> i32 {
        self.state ^= self.state >> 12;
        self.state ^= self.state << 25;
        self.state ^= self.state >> 27;
        let r = self.state.wrapping_mul(0x2545_F491_4F6C_DD1D);
        self.table[(r >> 52) as usize] as i32
    }
}
