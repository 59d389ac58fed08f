//! Triangle meshes built from convex parts.
//!
//! A road user or a pole is a union of convex parts; each part is a *loft*: a stack of rings (closed
//! convex 3D polygons with the same vertex count), joined ring to ring by quads and closed by fans.
//! Each part is convex, so its outward normals can be oriented from its centroid, and a union of
//! parts needs no boolean operations: the z-buffer resolves overlaps and silhouettes are unions.

use nalgebra::{Isometry3, Point3, Vector3};

/// One convex part: rings of 3D points (all rings with the same vertex count, >= 3), an RGB albedo
/// in [0, 1], and a semantic tag for whoever builds it.
#[derive(Clone, Debug, PartialEq)]
pub struct ConvexPart {
    /// The part's rings of vertices (its convex hull is the part).
    pub rings: Vec<Vec<Point3<f64>>>,
    /// Its colour, linear RGB.
    pub albedo: [f32; 3],
}

/// A triangle with its outward unit normal and albedo.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Triangle {
    /// The vertices, counter-clockwise seen from outside.
    pub vertices: [Point3<f64>; 3],
    /// The outward unit normal.
    pub normal: Vector3<f64>,
    /// Its colour, linear RGB.
    pub albedo: [f32; 3],
    /// Index of the convex part it belongs to.
    pub part: u16,
}

/// A union of convex parts, as triangles.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Mesh {
    /// The triangles.
    pub triangles: Vec<Triangle>,
    /// Vertices of each part, for shadows and bounds.
    pub part_vertices: Vec<Vec<Point3<f64>>>,
}

impl ConvexPart {
    /// A part from rings; panics in debug builds when ring sizes differ (a builder bug).
    pub fn loft(rings: Vec<Vec<Point3<f64>>>, albedo: [f32; 3]) -> Self {
        debug_assert!(rings.len() >= 2);
        debug_assert!(rings
            .iter()
            .all(|r| r.len() == rings[0].len() && r.len() >= 3));
        ConvexPart { rings, albedo }
    }

    /// An axis-aligned box `[min, max]`.
    pub fn cuboid(min: Point3<f64>, max: Point3<f64>, albedo: [f32; 3]) -> Self {
        let ring = |z: f64| {
            vec![
                Point3::new(min.x, min.y, z),
                Point3::new(max.x, min.y, z),
                Point3::new(max.x, max.y, z),
                Point3::new(min.x, max.y, z),
            ]
        };
        ConvexPart::loft(vec![ring(min.z), ring(max.z)], albedo)
    }

    /// A vertical prism of an ellipse (`segments` sides) between heights `z0` and `z1`.
    pub fn elliptic_prism(
        center: Point3<f64>,
        radius_x: f64,
        radius_y: f64,
        z0: f64,
        z1: f64,
        segments: usize,
        albedo: [f32; 3],
    ) -> Self {
        let ring = |z: f64| {
            (0..segments)
                .map(|i| {
                    let a = std::f64::consts::TAU * i as f64 / segments as f64;
                    Point3::new(
                        center.x + radius_x * a.cos(),
                        center.y + radius_y * a.sin(),
                        z,
                    )
                })
                .collect()
        };
        ConvexPart::loft(vec![ring(z0), ring(z1)], albedo)
    }

    /// A cylinder of `radius` whose axis runs along world y through `center` (a wheel).
    pub fn wheel(
        center: Point3<f64>,
        radius: f64,
        half_width: f64,
        segments: usize,
        albedo: [f32; 3],
    ) -> Self {
        let ring = |y: f64| {
            (0..segments)
                .map(|i| {
                    let a = std::f64::consts::TAU * i as f64 / segments as f64;
                    Point3::new(
                        center.x + radius * a.cos(),
                        center.y + y,
                        center.z + radius * a.sin(),
                    )
                })
                .collect()
        };
        ConvexPart::loft(vec![ring(-half_width), ring(half_width)], albedo)
    }

    /// An ellipsoid-like part from latitude rings (a head).
    pub fn spheroid(
        center: Point3<f64>,
        radii: Vector3<f64>,
        rings: usize,
        segments: usize,
        albedo: [f32; 3],
    ) -> Self {
        let rings_v = (1..rings)
            .map(|j| {
                let lat =
                    -std::f64::consts::FRAC_PI_2 + std::f64::consts::PI * j as f64 / rings as f64;
                (0..segments)
                    .map(|i| {
                        let a = std::f64::consts::TAU * i as f64 / segments as f64;
                        Point3::new(
                            center.x + radii.x * lat.cos() * a.cos(),
                            center.y + radii.y * lat.cos() * a.sin(),
                            center.z + radii.z * lat.sin(),
                        )
                    })
                    .collect()
            })
            .collect();
        ConvexPart::loft(rings_v, albedo)
    }

    fn centroid(&self) -> Point3<f64> {
        let n: usize = self.rings.iter().map(Vec::len).sum();
        let sum = self
            .rings
            .iter()
            .flatten()
            .fold(Vector3::zeros(), |acc, p| acc + p.coords);
        Point3::from(sum / n as f64)
    }
}

impl Mesh {
    /// Triangulates convex parts: quads between rings split in two, caps as fans.
    pub fn from_parts(parts: &[ConvexPart]) -> Mesh {
        let mut mesh = Mesh::default();
        for (pi, part) in parts.iter().enumerate() {
            let c = part.centroid();
            let mut push = |a: Point3<f64>, b: Point3<f64>, d: Point3<f64>| {
                let n = (b - a).cross(&(d - a));
                let len = n.norm();
                if len < 1e-12 {
                    return; // degenerate (e.g. a ring collapsed to a point)
                }
                let mut n = n / len;
                let mut verts = [a, b, d];
                if n.dot(&(a - c)) < 0.0 {
                    n = -n;
                    verts.swap(1, 2);
                }
                mesh.triangles.push(Triangle {
                    vertices: verts,
                    normal: n,
                    albedo: part.albedo,
                    part: pi as u16,
                });
            };
            let m = part.rings[0].len();
            for w in part.rings.windows(2) {
                for i in 0..m {
                    let j = (i + 1) % m;
                    push(w[0][i], w[0][j], w[1][j]);
                    push(w[0][i], w[1][j], w[1][i]);
                }
            }
            for ring in [&part.rings[0], &part.rings[part.rings.len() - 1]] {
                for i in 1..m - 1 {
                    push(ring[0], ring[i], ring[i + 1]);
                }
            }
            mesh.part_vertices
                .push(part.rings.iter().flatten().copied().collect());
        }
        mesh
    }

    /// The mesh moved by a rigid motion.
    pub fn transformed(&self, world_from_body: &Isometry3<f64>) -> Mesh {
        Mesh {
            triangles: self
                .triangles
                .iter()
                .map(|t| Triangle {
                    vertices: t.vertices.map(|v| world_from_body * v),
                    normal: world_from_body * t.normal,
                    ..*t
                })
                .collect(),
            part_vertices: self
                .part_vertices
                .iter()
                .map(|vs| vs.iter().map(|v| world_from_body * v).collect())
                .collect(),
        }
    }

    /// Axis-aligned bounds (min, max) of all vertices.
    pub fn bounds(&self) -> (Point3<f64>, Point3<f64>) {
        let mut min = Point3::new(f64::INFINITY, f64::INFINITY, f64::INFINITY);
        let mut max = Point3::new(f64::NEG_INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY);
        for v in self.part_vertices.iter().flatten() {
            min = min.inf(v);
            max = max.sup(v);
        }
        (min, max)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cuboid_has_twelve_outward_triangles() {
        let part = ConvexPart::cuboid(
            Point3::new(-1.0, -0.5, 0.0),
            Point3::new(1.0, 0.5, 1.5),
            [1.0; 3],
        );
        let mesh = Mesh::from_parts(&[part]);
        assert_eq!(mesh.triangles.len(), 12);
        let area: f64 = mesh
            .triangles
            .iter()
            .map(|t| {
                (t.vertices[1] - t.vertices[0])
                    .cross(&(t.vertices[2] - t.vertices[0]))
                    .norm()
                    / 2.0
            })
            .sum();
        assert!((area - 2.0 * (2.0 * 1.0 + 2.0 * 1.5 + 1.0 * 1.5)).abs() < 1e-12);
        for t in &mesh.triangles {
            // Counter-clockwise seen from outside: the normal follows the winding.
            let n = (t.vertices[1] - t.vertices[0]).cross(&(t.vertices[2] - t.vertices[0]));
            assert!(n.dot(&t.normal) > 0.0);
            assert!(t.normal.dot(&(t.vertices[0] - Point3::new(0.0, 0.0, 0.75))) > 0.0);
        }
        let (min, max) = mesh.bounds();
        assert_eq!(min, Point3::new(-1.0, -0.5, 0.0));
        assert_eq!(max, Point3::new(1.0, 0.5, 1.5));
    }
}
