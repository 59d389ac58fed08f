//! An SfM-like point cloud of the site: points on the ground (road, markings, sidewalks, grass)
//! and on the street furniture, coloured as a UAV survey sees them (albedo under the sun, no
//! moving shadows), labelled with the paper's nine classes, with Gaussian position noise, in the
//! site frame. The caller maps it into the arbitrary cloud frame.

use super::render::Light;
use super::site::Site;
use crate::domain::SemanticClass;
use crate::geometry::Mesh;
use nalgebra::Vector3;
use rand::Rng;
use rand_distr::{Distribution, Normal};

/// Points (site frame), colours and labels.
pub struct SiteCloud {
    /// Positions, site frame, m.
    pub points: Vec<[f64; 3]>,
    /// Colours.
    pub colors: Vec<[u8; 3]>,
    /// Semantic labels ([`crate::domain::SemanticClass`] values).
    pub labels: Vec<u8>,
}

fn to_srgb(c: f32) -> u8 {
    ((c.clamp(0.0, 1.0) as f64).powf(1.0 / 2.2) * 255.0).round() as u8
}

/// Samples `n_points` points: 88% on the ground, uniformly over the site, 12% on street
/// furniture, area-weighted. `sigma_m` is the per-axis position noise.
pub fn sample<R: Rng>(
    site: &Site,
    light: &Light,
    n_points: usize,
    sigma_m: f64,
    rng: &mut R,
) -> SiteCloud {
    let noise = Normal::new(0.0, sigma_m.max(0.0)).expect("sigma >= 0");
    let n_objects = if site.objects.is_empty() {
        0
    } else {
        n_points * 12 / 100
    };
    let n_ground = n_points - n_objects;
    let mut cloud = SiteCloud {
        points: Vec::with_capacity(n_points),
        colors: Vec::with_capacity(n_points),
        labels: Vec::with_capacity(n_points),
    };
    let e = site.extent;
    let lit = light.ambient + light.diffuse * light.sun_dir.z as f32 + 0.12;
    for _ in 0..n_ground {
        let x = rng.gen_range(e.x0..e.x1);
        let y = rng.gen_range(e.y0..e.y1);
        let z = site.ground_height(x, y);
        let (albedo, class) = site.ground_albedo(x, y);
        let jitter: f32 = rng.gen_range(-0.03..0.03);
        cloud.points.push([
            x + noise.sample(rng),
            y + noise.sample(rng),
            z + noise.sample(rng),
        ]);
        cloud
            .colors
            .push(albedo.map(|c| to_srgb(c * (lit / 1.25) * (1.0 + jitter))));
        cloud.labels.push(class as u8);
    }
    // Street furniture: sample triangles by area.
    let mut tris = Vec::new();
    for o in &site.objects {
        for t in Mesh::from_parts(&o.parts).triangles {
            let a = (t.vertices[1] - t.vertices[0])
                .cross(&(t.vertices[2] - t.vertices[0]))
                .norm()
                / 2.0;
            tris.push((t, a, o.class));
        }
    }
    let total: f64 = tris.iter().map(|t| t.1).sum();
    if total > 0.0 {
        let mut cdf = Vec::with_capacity(tris.len());
        let mut acc = 0.0;
        for t in &tris {
            acc += t.1;
            cdf.push(acc / total);
        }
        for _ in 0..n_objects {
            let u: f64 = rng.gen();
            let i = cdf.partition_point(|c| *c < u).min(tris.len() - 1);
            let (t, _, class) = &tris[i];
            let (mut a, mut b): (f64, f64) = (rng.gen(), rng.gen());
            if a + b > 1.0 {
                (a, b) = (1.0 - a, 1.0 - b);
            }
            let p = t.vertices[0]
                + (t.vertices[1] - t.vertices[0]) * a
                + (t.vertices[2] - t.vertices[0]) * b;
            let p =
                p.coords + Vector3::new(noise.sample(rng), noise.sample(rng), noise.sample(rng));
            let shade =
                light.ambient + light.diffuse * t.normal.dot(&light.sun_dir).max(0.0) as f32 + 0.12;
            cloud.points.push([p.x, p.y, p.z]);
            cloud
                .colors
                .push(t.albedo.map(|c| to_srgb(c * shade / 1.25)));
            cloud.labels.push(*class as u8);
        }
    }
    cloud
}

/// Whether a label marks a ground point.
pub fn is_ground_label(label: u8) -> bool {
    SemanticClass::from_label(label).is_some_and(|c| c.is_ground())
}
