//! 3D boxes of road users from their silhouettes and three vanishing points (Lu & Dai 2023,
//! "Construction of Road User 3D Bounding Boxes"; Dubska et al. 2014).
//!
//! A box standing on the ground with a known heading has five degrees of freedom: the centre of
//! its bottom face on the ground, its length, width and height. Its image is bounded, seen from
//! each of its three vanishing points (length direction v1, width direction v2, vertical v3), by
//! two tangent lines through that vanishing point: six lines in all, which the convex hull of the
//! silhouette gives too.
//!
//! The paper intersects the six lines in the order of one camera configuration (its Eq. 1-5:
//! v1 and v2 on either side, the camera on one side of the road, road users moving one way).
//! Which box edges the tangents touch changes with the configuration (for v1, diagonally
//! opposite long edges when the camera is beside the road user, the two top edges when it is
//! above its lane), so a fixed intersection order is wrong elsewhere. Here the box is instead
//! *fitted* to all six lines: the residual of each line is how far the silhouette's tangent
//! point lies from the box's own tangent line through the same vanishing point (in pixels, as
//! an angle about the vanishing point times the distance to it, or a perpendicular distance when
//! the vanishing point is at infinity), and Levenberg-Marquardt minimises the six residuals over
//! the five parameters. Which corner is extreme is found afresh at every step, so every
//! configuration (moving left or right, towards or away, the camera on either side, v1 inside
//! the image, vanishing points at infinity) is the same computation; the sixth line
//! over-determines the box and makes the fit a least-squares one (its RMS says how well a box
//! explains the silhouette: occlusion and non-box shapes show as a large RMS).
//!
//! The heading: from the road user's track when there is one; otherwise (a road user turning at
//! an intersection) [`construct_box_any_heading`] tests headings along the horizon. The six
//! tangent lines alone do not fix the heading (for a wrong heading another box can touch the
//! same six lines), so hypotheses are ranked by how well the whole outline of their box matches
//! the silhouette.
//!
//! Coordinates: a ground frame with the ground at `z = 0` and `z` up (metres); the camera is a
//! 3x4 projection `image_from_ground` to ideal (undistorted) pixels.

use super::homogeneous::HPoint2;
use nalgebra::{Matrix3x4, Point3, Vector2, Vector3, Vector4};

/// A box standing on the ground.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GroundBox {
    /// Centre of the bottom face on the ground, metres.
    pub center: Vector2<f64>,
    /// Direction of the length axis, radians counter-clockwise from the ground frame's x axis.
    pub heading_rad: f64,
    /// Along the heading, m.
    pub length_m: f64,
    /// Across the heading, m.
    pub width_m: f64,
    /// Up, m.
    pub height_m: f64,
}

impl GroundBox {
    /// The eight corners: bottom face counter-clockwise from rear-right, then the top face in
    /// the same order.
    pub fn corners(&self) -> [Point3<f64>; 8] {
        let (s, c) = self.heading_rad.sin_cos();
        let u = Vector2::new(c, s) * (self.length_m / 2.0);
        let v = Vector2::new(-s, c) * (self.width_m / 2.0);
        let base = [
            self.center - u - v,
            self.center + u - v,
            self.center + u + v,
            self.center - u + v,
        ];
        let mut out = [Point3::origin(); 8];
        for (k, b) in base.iter().enumerate() {
            out[k] = Point3::new(b.x, b.y, 0.0);
            out[k + 4] = Point3::new(b.x, b.y, self.height_m);
        }
        out
    }
}

/// One part of a [`ShapeModel`]: an axis-aligned box in box-normalised coordinates (`x` along
/// the length and `y` across it as fractions of the length and width, in `[-0.5, 0.5]`; `z` as a
/// fraction of the height, in `[0, 1]`), each `x` edge moved by `x_m` metres (a truck's cab is
/// about 2.2 m long whatever the length of its cargo box).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ShapePart {
    /// From and to along the length, fractions of it.
    pub x: [f64; 2],
    /// From and to across the width, fractions of it.
    pub y: [f64; 2],
    /// Bottom and top, fractions of the height.
    pub z: [f64; 2],
    /// The rear and front edges moved by these metres.
    #[serde(default)]
    pub x_m: [f64; 2],
}

/// What a road user looks like inside its tight box, coarsely: a union of parts whose convex
/// hull stands in for the road user's. The six tangent lines touch a road user where its hull
/// does, not at the corners of its box: a car's upper tangents touch its roof, which is shorter
/// and narrower than the car, a pedestrian's touch the head. Taken as corners of the box, those
/// points trade length for width and height (a cuboid fit of the simulator's cars comes out
/// about 20 % short, 13 % wide and 13 % low). Fitting the box through the parts' corners instead
/// removes most of that bias; a single full part is the plain cuboid of the paper and is exact
/// for cuboids.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ShapeModel {
    /// The parts; their convex hull is the road user's.
    pub parts: Vec<ShapePart>,
}

impl ShapeModel {
    /// The box itself.
    pub fn cuboid() -> ShapeModel {
        ShapeModel {
            parts: vec![ShapePart {
                x: [-0.5, 0.5],
                y: [-0.5, 0.5],
                z: [0.0, 1.0],
                x_m: [0.0, 0.0],
            }],
        }
    }

    /// Whether the shape is the same turned by half a turn about the vertical.
    pub fn is_symmetric(&self) -> bool {
        self.parts
            .iter()
            .all(|p| p.x[0] == -p.x[1] && p.x_m[0] == -p.x_m[1] && p.y[0] == -p.y[1])
    }

    /// The parts' corners for a box (ground frame).
    pub fn points(&self, b: &GroundBox) -> Vec<Point3<f64>> {
        let mut out = Vec::with_capacity(8 * self.parts.len());
        self.for_each_point(b, |p| out.push(p));
        out
    }

    /// Calls `f` with each of the parts' corners for a box (no allocation).
    pub fn for_each_point(&self, b: &GroundBox, f: impl FnMut(Point3<f64>)) {
        self.for_each_point_at(b, b.heading_rad.sin_cos(), f)
    }

    /// [`Self::for_each_point`] with the heading's sine and cosine given (a fit evaluates many
    /// boxes of one heading).
    fn for_each_point_at(&self, b: &GroundBox, sc: (f64, f64), mut f: impl FnMut(Point3<f64>)) {
        for part in &self.parts {
            part.for_each_point_at(b, sc, &mut f);
        }
    }
}

impl ShapePart {
    /// Calls `f` with each of the part's corners for a box (ground frame).
    pub fn for_each_point(&self, b: &GroundBox, f: impl FnMut(Point3<f64>)) {
        self.for_each_point_at(b, b.heading_rad.sin_cos(), f)
    }

    fn for_each_point_at(&self, b: &GroundBox, (s, c): (f64, f64), mut f: impl FnMut(Point3<f64>)) {
        // A flat part (a roof, the tyres' contact) has one face.
        let zs = if self.z[0] == self.z[1] {
            &self.z[..1]
        } else {
            &self.z[..]
        };
        for &fz in zs {
            for (i, j) in [(0, 0), (1, 0), (1, 1), (0, 1)] {
                let dx = self.x[i] * b.length_m + self.x_m[i];
                let dy = self.y[j] * b.width_m;
                f(Point3::new(
                    b.center.x + c * dx - s * dy,
                    b.center.y + s * dx + c * dy,
                    fz * b.height_m,
                ));
            }
        }
    }
}

/// A prior on a road user's size (length, width, height, metres): each deviation of one `sigma`
/// from `mean` costs as much as one pixel of tangent-line residual. The six tangent lines pin
/// down a car's box well, a pedestrian's length and width hardly at all (a few pixels across at
/// 30 m, and a walking person's outline changes with every step): there the prior decides.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SizePrior {
    /// Mean length, width, height, m.
    pub mean_m: [f64; 3],
    /// Their standard deviations, m.
    pub sigma_m: [f64; 3],
}

/// What the construction fits: the shape inside the box, an optional size prior, and the
/// starting sizes (length, width, height) of the fit.
#[derive(Clone, Debug, PartialEq)]
pub struct BoxModel {
    /// The shape inside the box.
    pub shape: ShapeModel,
    /// The size prior, when one is given.
    pub prior: Option<SizePrior>,
    /// Starting sizes (length, width, height) of the fit, m.
    pub templates: Vec<[f64; 3]>,
}

impl BoxModel {
    /// A plain cuboid without a prior (the paper's model).
    pub fn cuboid(templates: &[[f64; 3]]) -> BoxModel {
        BoxModel {
            shape: ShapeModel::cuboid(),
            prior: None,
            templates: templates.to_vec(),
        }
    }
}

/// The vanishing points of a box with this heading: length direction, width direction, vertical.
pub fn box_vanishing_points(image_from_ground: &Matrix3x4<f64>, heading_rad: f64) -> [HPoint2; 3] {
    let (s, c) = heading_rad.sin_cos();
    let dir = |d: Vector4<f64>| HPoint2(image_from_ground * d).normalized();
    [
        dir(Vector4::new(c, s, 0.0, 0.0)),
        dir(Vector4::new(-s, c, 0.0, 0.0)),
        dir(Vector4::new(0.0, 0.0, 1.0, 0.0)),
    ]
}

/// Projects a ground-frame point; `None` behind the camera.
pub fn project(image_from_ground: &Matrix3x4<f64>, p: &Point3<f64>) -> Option<Vector2<f64>> {
    let x = image_from_ground * p.to_homogeneous();
    (x.z > 1e-9).then(|| Vector2::new(x.x / x.z, x.y / x.z))
}

/// A cut silhouette's box is clipped this far in front of the camera's image plane (m, along
/// the optical axis; see [`for_each_projected`]).
pub const MIN_DEPTH_M: f64 = 0.3;

/// The edges of a part's corners as [`ShapeModel::for_each_point`] gives them: the first face's
/// four (a flat part has only these), the second face's, then the four between.
const BOX_EDGES: [(usize, usize); 12] = [
    (0, 1),
    (1, 2),
    (2, 3),
    (3, 0),
    (4, 5),
    (5, 6),
    (6, 7),
    (7, 4),
    (0, 4),
    (1, 5),
    (2, 6),
    (3, 7),
];

/// Calls `f` with the projection of each of `shape`'s points for box `b` (heading sine and
/// cosine given). `None` when one is behind the camera, unless `cut`: the silhouette is cut
/// (an open line), and may belong to a road user that reaches past the camera's image plane (a
/// bus beside the pole, its front in the image's corner). Then each part is clipped at
/// [`MIN_DEPTH_M`] in front of the camera: its corners there and its edges' crossings of that
/// plane are projected (they land thousands of pixels off the image, beyond the open border).
/// What lies behind the plane constrains nothing the image shows; a whole silhouette's box
/// must lie in front. `Some(true)` when the box was clipped (the points are not the corners,
/// one to one).
fn for_each_projected(
    image_from_ground: &Matrix3x4<f64>,
    shape: &ShapeModel,
    b: &GroundBox,
    sin_cos: (f64, f64),
    cut: bool,
    mut f: impl FnMut(Vector2<f64>),
) -> Option<bool> {
    // The corners' homogeneous image points.
    let mut h = [Vector3::zeros(); 64];
    let mut n = 0;
    let mut all_in_front = true;
    shape.for_each_point_at(b, sin_cos, |c| {
        if n < h.len() {
            h[n] = image_from_ground * c.to_homogeneous();
            all_in_front &= h[n].z >= MIN_DEPTH_M;
            n += 1;
        }
    });
    let px = |x: &Vector3<f64>| Vector2::new(x.x / x.z, x.y / x.z);
    if all_in_front || !cut {
        for x in &h[..n] {
            if x.z <= 1e-9 {
                return None;
            }
            f(px(x));
        }
        return Some(false);
    }
    let mut any = false;
    let mut start = 0;
    for part in &shape.parts {
        let count = if part.z[0] == part.z[1] { 4 } else { 8 };
        let corners = &h[start.min(n)..(start + count).min(n)];
        start += count;
        for x in corners {
            if x.z >= MIN_DEPTH_M {
                f(px(x));
                any = true;
            }
        }
        for &(i, j) in &BOX_EDGES[..if count == 4 { 4 } else { 12 }] {
            let (Some(a), Some(c)) = (corners.get(i), corners.get(j)) else {
                continue;
            };
            let (da, dc) = (a.z - MIN_DEPTH_M, c.z - MIN_DEPTH_M);
            if da * dc < 0.0 {
                // Homogeneous image points are linear in the ground point along the edge.
                f(px(&(a + (c - a) * (da / (da - dc)))));
            }
        }
    }
    any.then_some(true)
}

/// A pencil of lines through a vanishing point, measured from a reference point: the signed
/// position of a point across the pencil, in pixels near the reference.
#[derive(Clone, Copy, Debug)]
enum Pencil {
    /// Finite vanishing point `v`: angle from the reference ray `dir` (of length `dir_norm`).
    Finite {
        v: Vector2<f64>,
        dir: Vector2<f64>,
        dir_norm: f64,
    },
    /// At infinity in direction `d` (unit): signed distance across `d`.
    Infinite {
        d: Vector2<f64>,
        reference: Vector2<f64>,
    },
}

impl Pencil {
    fn new(vp: &HPoint2, reference: Vector2<f64>) -> Option<Pencil> {
        match vp.to_euclidean() {
            // Vanishing points a million pixels away are parallel lines for every purpose here.
            Some(v) if (v - reference).norm() < 1e7 => {
                let dir = reference - v;
                let dir_norm = dir.norm();
                (dir_norm > 1e-9).then_some(Pencil::Finite { v, dir, dir_norm })
            }
            _ => {
                let d = Vector2::new(vp.0.x, vp.0.y);
                (d.norm() > 0.0).then(|| Pencil::Infinite {
                    d: d.normalize(),
                    reference,
                })
            }
        }
    }

    /// Signed position of `p` across the pencil: for a finite vanishing point
    /// `2 tan(angle / 2) |dir|`, which is monotonic in the angle over a whole turn, equals it
    /// to first order (pixels near the reference) and needs a square root instead of an
    /// arc tangent.
    fn measure(&self, p: &Vector2<f64>) -> f64 {
        match self {
            Pencil::Finite { v, dir, dir_norm } => {
                let b = p - v;
                let d = *dir_norm;
                let cross = dir.x * b.y - dir.y * b.x;
                let denom = b.norm() * d + dir.dot(&b);
                if denom <= 1e-12 * b.norm() * d {
                    // Exactly behind the vanishing point: half a turn.
                    return 2.0 * d * 1e12f64.copysign(cross);
                }
                2.0 * d * cross / denom
            }
            Pencil::Infinite { d, reference } => {
                let b = p - reference;
                d.x * b.y - d.y * b.x
            }
        }
    }

    /// The points with the smallest and largest measure: (index, measure) of each (the first
    /// of equal ones).
    fn extreme_measures(&self, pts: &[Vector2<f64>]) -> ((usize, f64), (usize, f64)) {
        let mut lo = (0, f64::INFINITY);
        let mut hi = (0, f64::NEG_INFINITY);
        for (i, p) in pts.iter().enumerate() {
            let m = self.measure(p);
            if m < lo.1 {
                lo = (i, m);
            }
            if m > hi.1 {
                hi = (i, m);
            }
        }
        (lo, hi)
    }
}

/// A silhouette's convex hull (ideal pixels, counter-clockwise) and which of its vertices are
/// hidden: on the boundary with a road user nearer the camera, or on the image border. The
/// silhouette may reach beyond a hidden vertex, so a tangent line through one is one-sided
/// (the box must reach it, and may pass it). `hidden` is empty or one flag per vertex.
#[derive(Clone, Copy, Debug)]
pub struct Silhouette<'a> {
    /// The silhouette's convex hull, ideal pixels, counter-clockwise.
    pub hull: &'a [Vector2<f64>],
    /// Per hull vertex, whether it is hidden (empty: none is).
    pub hidden: &'a [bool],
}

impl<'a> Silhouette<'a> {
    /// A whole silhouette: nothing hidden.
    pub fn whole(hull: &'a [Vector2<f64>]) -> Silhouette<'a> {
        Silhouette { hull, hidden: &[] }
    }

    /// Whether any vertex is hidden.
    pub fn any_hidden(&self) -> bool {
        self.hidden.iter().any(|h| *h)
    }
}

/// A fitted box.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BoxFit {
    /// The box.
    pub ground_box: GroundBox,
    /// RMS of the six tangent-line residuals, pixels.
    pub rms_px: f64,
    /// RMS of the size prior's three residuals, in sigmas (0 without a prior).
    pub prior_rms: f64,
    /// Gauss-Newton iterations taken.
    pub iterations: usize,
}

/// Why no box could be fitted.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum BoxError {
    /// The silhouette has fewer than 3 hull points.
    #[error("the silhouette has fewer than 3 hull points")]
    TooFewPoints,
    /// A vanishing point lies inside the silhouette.
    #[error("a vanishing point lies inside the silhouette (no tangent lines from it)")]
    VanishingPointInside,
    /// The box does not project in front of the camera.
    #[error("the box does not project in front of the camera")]
    BehindCamera,
}

/// The six target lines of a silhouette for one heading: the pencil of each of the box's
/// vanishing points and the positions of the silhouette's two tangent points across it.
struct Tangents<'a> {
    image_from_ground: &'a Matrix3x4<f64>,
    model: &'a BoxModel,
    heading_rad: f64,
    /// The heading's sine and cosine.
    heading_sin_cos: (f64, f64),
    pencils: Vec<Pencil>,
    targets: [f64; 6],
    /// Lines whose tangent point is hidden (by a nearer road user, or the image border): the
    /// silhouette may reach beyond them, so the box only has to reach them (one-sided).
    open: [bool; 6],
}

impl<'a> Tangents<'a> {
    fn new(
        image_from_ground: &'a Matrix3x4<f64>,
        model: &'a BoxModel,
        hull: &[Vector2<f64>],
        hidden: &[bool],
        heading_rad: f64,
    ) -> Result<Tangents<'a>, BoxError> {
        if hull.len() < 3 {
            return Err(BoxError::TooFewPoints);
        }
        let centroid = hull.iter().sum::<Vector2<f64>>() / hull.len() as f64;
        let mut pencils = Vec::with_capacity(3);
        let mut targets = [0.0; 6];
        let mut open = [false; 6];
        for (i, vp) in box_vanishing_points(image_from_ground, heading_rad)
            .iter()
            .enumerate()
        {
            if let Some(v) = vp.to_euclidean() {
                if super::polygon::convex_contains(hull, v) {
                    return Err(BoxError::VanishingPointInside);
                }
            }
            let pencil = Pencil::new(vp, centroid).ok_or(BoxError::VanishingPointInside)?;
            let ((lo, m_lo), (hi, m_hi)) = pencil.extreme_measures(hull);
            targets[2 * i] = m_lo;
            targets[2 * i + 1] = m_hi;
            open[2 * i] = hidden.get(lo).copied().unwrap_or(false);
            open[2 * i + 1] = hidden.get(hi).copied().unwrap_or(false);
            pencils.push(pencil);
        }
        Ok(Tangents {
            image_from_ground,
            model,
            heading_rad,
            heading_sin_cos: heading_rad.sin_cos(),
            pencils,
            targets,
            open,
        })
    }

    /// The six residuals of a box with `q` = (centre x, y, length, width, height), then the
    /// prior's three (zero without one); `None` when a point is behind the camera (and the
    /// silhouette whole: see [`for_each_projected`]).
    fn residuals(&self, q: &[f64; 5]) -> Option<[f64; 9]> {
        self.residuals_and_extremes(q, None).map(|(r, _)| r)
    }

    /// The residuals, and which model point is extreme for each of the six lines. With
    /// `fixed`, those points are taken as the extremes instead of searching (the residuals are
    /// smooth in `q` while the extremes stay: the Jacobian by finite differences needs only
    /// them).
    fn residuals_and_extremes(
        &self,
        q: &[f64; 5],
        fixed: Option<&[usize; 6]>,
    ) -> Option<([f64; 9], [usize; 6])> {
        let b = GroundBox {
            center: Vector2::new(q[0], q[1]),
            heading_rad: self.heading_rad,
            length_m: q[2],
            width_m: q[3],
            height_m: q[4],
        };
        let mut r = [0.0; 9];
        let mut idx = [0; 6];
        // The lines' extreme points: corners of the shape's parts, by index (the common case,
        // the box in front of the camera), or `CLIPPED + k`, the k-th point of a clipped box
        // (see `for_each_projected`).
        const CLIPPED: usize = 1 << 16;
        if let Some(f) = fixed.filter(|f| f.iter().all(|k| *k < CLIPPED)) {
            let mut pts = [Point3::origin(); 64];
            let mut n = 0;
            self.model
                .shape
                .for_each_point_at(&b, self.heading_sin_cos, |c| {
                    if n < pts.len() {
                        pts[n] = c;
                        n += 1;
                    }
                });
            for (i, p) in self.pencils.iter().enumerate() {
                for j in 0..2 {
                    let k = f[2 * i + j];
                    let q = project(self.image_from_ground, pts.get(k)?)?;
                    r[2 * i + j] = p.measure(&q) - self.targets[2 * i + j];
                }
            }
            idx = *f;
        } else {
            let cut = self.open.iter().any(|o| *o);
            let mut px = [Vector2::zeros(); 8 * 14];
            let mut m = 0;
            let clipped = for_each_projected(
                self.image_from_ground,
                &self.model.shape,
                &b,
                self.heading_sin_cos,
                cut,
                |q| {
                    if m < px.len() {
                        px[m] = q;
                        m += 1;
                    }
                },
            )?;
            if m == 0 {
                return None;
            }
            let px = &px[..m];
            let base = if clipped { CLIPPED } else { 0 };
            match fixed {
                Some(f) => {
                    for (i, p) in self.pencils.iter().enumerate() {
                        for j in 0..2 {
                            let k = f[2 * i + j].checked_sub(base)?;
                            r[2 * i + j] = p.measure(px.get(k)?) - self.targets[2 * i + j];
                        }
                    }
                    idx = *f;
                }
                None => {
                    for (i, p) in self.pencils.iter().enumerate() {
                        let ((lo, m_lo), (hi, m_hi)) = p.extreme_measures(px);
                        r[2 * i] = m_lo - self.targets[2 * i];
                        r[2 * i + 1] = m_hi - self.targets[2 * i + 1];
                        idx[2 * i] = base + lo;
                        idx[2 * i + 1] = base + hi;
                    }
                }
            }
        }
        // An open line binds only when the box falls short of it: the box's smallest measure
        // must not exceed the silhouette's (line 2i), its largest must not fall below (2i + 1).
        for (k, open) in self.open.iter().enumerate() {
            if *open {
                r[k] = if k % 2 == 0 {
                    r[k].max(0.0)
                } else {
                    r[k].min(0.0)
                };
            }
        }
        if let Some(prior) = &self.model.prior {
            for k in 0..3 {
                r[6 + k] = (q[2 + k] - prior.mean_m[k]) / prior.sigma_m[k];
            }
        }
        Some((r, idx))
    }
}

fn params(b: &GroundBox) -> [f64; 5] {
    [b.center.x, b.center.y, b.length_m, b.width_m, b.height_m]
}

/// Fits a box of the given heading to a silhouette's convex hull (ideal pixels), from a starting
/// box (see [`initial_boxes`]).
pub fn fit_box(
    image_from_ground: &Matrix3x4<f64>,
    model: &BoxModel,
    silhouette: &Silhouette,
    heading_rad: f64,
    start: &GroundBox,
) -> Result<BoxFit, BoxError> {
    fit_tangents(
        &Tangents::new(
            image_from_ground,
            model,
            silhouette.hull,
            silhouette.hidden,
            heading_rad,
        )?,
        start,
    )
}

fn fit_tangents(tangents: &Tangents, start: &GroundBox) -> Result<BoxFit, BoxError> {
    let heading_rad = tangents.heading_rad;
    let residuals = |q: &[f64; 5]| tangents.residuals_and_extremes(q, None);
    let mut q = params(start);
    let cost = |r: &[f64; 9]| r.iter().map(|v| v * v).sum::<f64>();
    let line_rms = |r: &[f64; 9]| (r[..6].iter().map(|v| v * v).sum::<f64>() / 6.0).sqrt();
    let (mut r, mut extremes) = residuals(&q).ok_or(BoxError::BehindCamera)?;
    let mut c = cost(&r);
    let mut lambda = 1e-3;
    let mut iterations = 0;
    for it in 0..100 {
        iterations = it + 1;
        // Forward-difference Jacobian (9 x 5): the residuals are piecewise smooth in the
        // parameters (smooth while the same corners stay extreme).
        let mut j = nalgebra::SMatrix::<f64, 9, 5>::zeros();
        for k in 0..5 {
            let h = 1e-7 * q[k].abs().max(1.0);
            let mut a = q;
            a[k] += h;
            let Some((ra, _)) = tangents.residuals_and_extremes(&a, Some(&extremes)) else {
                continue;
            };
            for i in 0..9 {
                j[(i, k)] = (ra[i] - r[i]) / h;
            }
        }
        let rv = nalgebra::SVector::<f64, 9>::from_row_slice(&r);
        let jtj = j.transpose() * j;
        let g = j.transpose() * rv;
        let mut improved = false;
        let mut converged = false;
        for _ in 0..10 {
            let mut a = jtj;
            for k in 0..5 {
                a[(k, k)] += lambda * (jtj[(k, k)] + 1e-9);
            }
            let Some(step) = a.lu().solve(&(-g)) else {
                lambda *= 10.0;
                continue;
            };
            let mut qn = q;
            for k in 0..5 {
                qn[k] += step[k];
            }
            for v in qn.iter_mut().skip(2) {
                *v = v.max(0.02);
            }
            if let Some((rn, en)) = residuals(&qn) {
                let cn = cost(&rn);
                if cn < c {
                    // Converged when the cost no longer falls by a part in 10^6 (a road user
                    // is not its model: the residual does not go to zero; a millionth of it
                    // moves the box by far less than a millimetre).
                    converged = c - cn <= 1e-6 * c + 1e-20;
                    q = qn;
                    r = rn;
                    extremes = en;
                    c = cn;
                    lambda = (lambda * 0.3).max(1e-12);
                    improved = true;
                    break;
                }
            }
            lambda *= 10.0;
        }
        if !improved || converged || c < 1e-20 {
            break;
        }
    }
    Ok(BoxFit {
        ground_box: GroundBox {
            center: Vector2::new(q[0], q[1]),
            heading_rad,
            length_m: q[2],
            width_m: q[3],
            height_m: q[4],
        },
        rms_px: line_rms(&r),
        prior_rms: (r[6..].iter().map(|v| v * v).sum::<f64>() / 3.0).sqrt(),
        iterations,
    })
}

/// Ground point seen at an ideal pixel (`z = 0`); `None` at or above the horizon.
pub fn ground_point(image_from_ground: &Matrix3x4<f64>, px: Vector2<f64>) -> Option<Vector2<f64>> {
    let h = nalgebra::Matrix3::from_columns(&[
        image_from_ground.column(0).into_owned(),
        image_from_ground.column(1).into_owned(),
        image_from_ground.column(3).into_owned(),
    ]);
    let g = h.try_inverse()? * Vector3::new(px.x, px.y, 1.0);
    let p = Vector2::new(g.x / g.z, g.y / g.z);
    let back = image_from_ground * Vector4::new(p.x, p.y, 0.0, 1.0);
    (g.z.abs() > 1e-12 && back.z > 0.0).then_some(p)
}

/// Starting boxes for [`fit_box`]: for each template size (length, width, height), the box whose
/// corner nearest the camera stands at the ground point under the silhouette's lowest pixel.
pub fn initial_boxes(
    image_from_ground: &Matrix3x4<f64>,
    hull: &[Vector2<f64>],
    heading_rad: f64,
    camera_xy: Vector2<f64>,
    templates: &[[f64; 3]],
) -> Vec<GroundBox> {
    let Some(low) = hull.iter().max_by(|a, b| a.y.total_cmp(&b.y)) else {
        return Vec::new();
    };
    let Some(g) = ground_point(image_from_ground, *low) else {
        return Vec::new();
    };
    let (s, c) = heading_rad.sin_cos();
    let (u, v) = (Vector2::new(c, s), Vector2::new(-s, c));
    let away = g - camera_xy;
    let su = if away.dot(&u) >= 0.0 { 1.0 } else { -1.0 };
    let sv = if away.dot(&v) >= 0.0 { 1.0 } else { -1.0 };
    templates
        .iter()
        .map(|t| GroundBox {
            center: g + u * (su * t[0] / 2.0) + v * (sv * t[1] / 2.0),
            heading_rad,
            length_m: t[0],
            width_m: t[1],
            height_m: t[2],
        })
        .collect()
}

/// Fits from the starting box whose own tangent lines are closest to the silhouette's, then
/// from the others only if that fit leaves more than 0.5 px RMS; keeps the best fit.
pub fn construct_box(
    image_from_ground: &Matrix3x4<f64>,
    model: &BoxModel,
    silhouette: &Silhouette,
    heading_rad: f64,
    camera_xy: Vector2<f64>,
) -> Result<BoxFit, BoxError> {
    let hull = silhouette.hull;
    let starts = initial_boxes(
        image_from_ground,
        hull,
        heading_rad,
        camera_xy,
        &model.templates,
    );
    if starts.is_empty() {
        return Err(BoxError::BehindCamera);
    }
    let tangents = Tangents::new(
        image_from_ground,
        model,
        hull,
        silhouette.hidden,
        heading_rad,
    )?;
    // Order the starts by their initial residual (a fit with no iterations).
    let mut scored: Vec<(f64, &GroundBox)> = starts
        .iter()
        .map(|s| {
            let r = tangents
                .residuals(&params(s))
                .map_or(f64::INFINITY, |r| r.iter().map(|v| v * v).sum::<f64>());
            (r, s)
        })
        .collect();
    scored.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut best: Option<BoxFit> = None;
    let mut last_err = BoxError::BehindCamera;
    for (_, s) in scored {
        match fit_tangents(&tangents, s) {
            Ok(f) => {
                if best.is_none_or(|b| f.rms_px < b.rms_px) {
                    best = Some(f);
                }
                // Good enough: a cuboid fit within half a pixel, or a class model whose lines
                // and size are both plausible.
                if f.rms_px < 0.5 || (model.prior.is_some() && f.rms_px < 2.0 && f.prior_rms < 2.0)
                {
                    break;
                }
            }
            Err(e) => last_err = e,
        }
    }
    best.ok_or(last_err)
}

/// How far a box's projected outline is from a silhouette hull: the RMS over the vertices of
/// each polygon of their distance to the other's boundary, pixels. The six tangent lines do not
/// pin the heading down (for a wrong heading another box can touch the same six lines while its
/// outline differs elsewhere); the outline does.
///
/// With hidden hull vertices (a partly hidden silhouette) only the visible vertices' distance
/// to the outline counts: the box may extend behind the occluder.
pub fn outline_distance_px(
    image_from_ground: &Matrix3x4<f64>,
    shape: &ShapeModel,
    b: &GroundBox,
    silhouette: &Silhouette,
) -> Option<f64> {
    let hull = silhouette.hull;
    // A partly hidden silhouette's box may reach behind the camera's image plane: its outline
    // is that of its part in front (see `for_each_projected`).
    let mut px = Vec::with_capacity(8 * shape.parts.len());
    for_each_projected(
        image_from_ground,
        shape,
        b,
        b.heading_rad.sin_cos(),
        silhouette.any_hidden(),
        |q| px.push(q),
    )?;
    if px.len() < 3 {
        return None;
    }
    let outline = super::polygon::convex_hull(&px);
    // Each polygon's edges once: start, direction, inverse squared length.
    let edges = |poly: &[Vector2<f64>]| -> Vec<(Vector2<f64>, Vector2<f64>, f64)> {
        (0..poly.len())
            .map(|i| {
                let (a, c) = (poly[i], poly[(i + 1) % poly.len()]);
                let ab = c - a;
                (a, ab, 1.0 / ab.norm_squared().max(1e-18))
            })
            .collect()
    };
    let (outline_edges, hull_edges) = (edges(&outline), edges(hull));
    // Squared distance to the nearest point of a polygon's boundary.
    let to_boundary_sq = |p: &Vector2<f64>, edges: &[(Vector2<f64>, Vector2<f64>, f64)]| -> f64 {
        edges
            .iter()
            .map(|(a, ab, inv)| {
                let t = ((p - a).dot(ab) * inv).clamp(0.0, 1.0);
                (a + ab * t - p).norm_squared()
            })
            .fold(f64::INFINITY, f64::min)
    };
    if silhouette.any_hidden() {
        let visible: Vec<&Vector2<f64>> = hull
            .iter()
            .zip(silhouette.hidden)
            .filter(|(_, h)| !**h)
            .map(|(p, _)| p)
            .collect();
        if visible.is_empty() {
            return Some(0.0);
        }
        let s: f64 = visible
            .iter()
            .map(|p| to_boundary_sq(p, &outline_edges))
            .sum();
        return Some((s / visible.len() as f64).sqrt());
    }
    let n = (outline.len() + hull.len()) as f64;
    let s: f64 = outline
        .iter()
        .map(|p| to_boundary_sq(p, &hull_edges))
        .sum::<f64>()
        + hull
            .iter()
            .map(|p| to_boundary_sq(p, &outline_edges))
            .sum::<f64>();
    Some((s / n).sqrt())
}

/// For a road user whose heading is unknown (turning at an intersection, or no track yet):
/// tests direction hypotheses every 3 degrees over half a turn (each gives its own pair of
/// ground vanishing points on the horizon), keeps the one whose box outline best matches the
/// silhouette ([`outline_distance_px`]), and refines it by golden-section search within the
/// neighbouring hypotheses.
/// For a plain cuboid without a prior the result has `length_m >= width_m` (a box with heading
/// `a + 90 deg` and its sides swapped is the same box) and a heading in `[0, pi)`: the direction
/// of travel comes from the track. A class shape has a front: its heading is in `[0, 2 pi)`.
pub fn construct_box_any_heading(
    image_from_ground: &Matrix3x4<f64>,
    model: &BoxModel,
    silhouette: &Silhouette,
    camera_xy: Vector2<f64>,
) -> Result<BoxFit, BoxError> {
    let step = 3f64.to_radians();
    let score = |f: &BoxFit| {
        outline_distance_px(image_from_ground, &model.shape, &f.ground_box, silhouette)
            .unwrap_or(f64::INFINITY)
            + f.rms_px
            + f.prior_rms
    };
    // A shape with a front and a back (a car's cabin behind its middle) is searched over a
    // whole turn, a symmetric one over half.
    // Coarse to fine: every third heading of the 3-degree grid, then the grid's headings
    // around the best three coarse ones (the outline's agreement varies smoothly over tens of
    // degrees; this is 40 % of the constructions of the whole grid).
    let turns: i64 = if model.shape.is_symmetric() { 60 } else { 120 };
    let mut last_err = BoxError::BehindCamera;
    let mut tried: Vec<(i64, f64, BoxFit)> = Vec::new();
    let mut try_at = |k: i64, tried: &mut Vec<(i64, f64, BoxFit)>| {
        let k = k.rem_euclid(turns);
        if tried.iter().any(|t| t.0 == k) {
            return;
        }
        match construct_box(
            image_from_ground,
            model,
            silhouette,
            k as f64 * step,
            camera_xy,
        ) {
            Ok(f) => tried.push((k, score(&f), f)),
            Err(e) => last_err = e,
        }
    };
    for k in (0..turns).step_by(3) {
        try_at(k, &mut tried);
    }
    let mut coarse: Vec<(i64, f64)> = tried.iter().map(|t| (t.0, t.1)).collect();
    coarse.sort_by(|a, b| a.1.total_cmp(&b.1));
    for &(k, _) in coarse.iter().take(3) {
        for d in [-2, -1, 1, 2] {
            try_at(k + d, &mut tried);
        }
    }
    let (_, mut best_score, mut best) = tried
        .into_iter()
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .ok_or(last_err)?;
    // Golden-section search of the RMS over [a - step, a + step], warm-started fits.
    let at = |h: f64, start: &GroundBox| -> Option<BoxFit> {
        let s = GroundBox {
            heading_rad: h,
            ..*start
        };
        fit_box(image_from_ground, model, silhouette, h, &s).ok()
    };
    let g = (5f64.sqrt() - 1.0) / 2.0;
    let (mut lo, mut hi) = (
        best.ground_box.heading_rad - step,
        best.ground_box.heading_rad + step,
    );
    let start = best.ground_box;
    let mut x1 = hi - g * (hi - lo);
    let mut x2 = lo + g * (hi - lo);
    let mut f1 = at(x1, &start);
    let mut f2 = at(x2, &start);
    for _ in 0..40 {
        let r1 = f1.as_ref().map_or(f64::INFINITY, &score);
        let r2 = f2.as_ref().map_or(f64::INFINITY, &score);
        if r1 < r2 {
            hi = x2;
            x2 = x1;
            f2 = f1;
            x1 = hi - g * (hi - lo);
            f1 = at(x1, &f2.map_or(start, |f| f.ground_box));
        } else {
            lo = x1;
            x1 = x2;
            f1 = f2;
            x2 = lo + g * (hi - lo);
            f2 = at(x2, &f1.map_or(start, |f| f.ground_box));
        }
        // 1e-4 rad (0.006 deg) moves a 5 m box's corners by a quarter millimetre.
        if hi - lo < 1e-4 {
            break;
        }
    }
    for f in [f1, f2].into_iter().flatten() {
        let sc = score(&f);
        if sc < best_score {
            best_score = sc;
            best = f;
        }
    }
    let b = &mut best.ground_box;
    if model.shape == ShapeModel::cuboid() && model.prior.is_none() {
        if b.width_m > b.length_m {
            std::mem::swap(&mut b.width_m, &mut b.length_m);
            b.heading_rad += std::f64::consts::FRAC_PI_2;
        }
        b.heading_rad = b.heading_rad.rem_euclid(std::f64::consts::PI);
    } else {
        b.heading_rad = b.heading_rad.rem_euclid(std::f64::consts::TAU);
    }
    Ok(best)
}

/// Per-class scale factors of the rectification (Lu & Dai 2023, Table 1): `width` scales the
/// footprint across the heading (the paper's `s_x`), `length` along it (`s_y`).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RectifyScales {
    /// Across the heading (the paper's `s_x`).
    pub width: f64,
    /// Along the heading (`s_y`).
    pub length: f64,
}

/// Rectification (the paper's Eq. 6-8): the footprint scaled about its centre by `s.width`
/// across and `s.length` along the heading; the height is kept.
///
/// The paper works in the image: `H_P` sends the ground's vanishing line to infinity, `H_A`
/// sends `v1` and `v2` to the y and x directions, `H_S` scales about the footprint's centroid in
/// that frame, and `(H_A H_P)^-1` maps back. `H_A H_P` maps the ground plane to an affine image
/// of it whose axes are the box's axes, i.e. metric ground coordinates along the box axes times
/// an unknown scale per axis plus a translation; a scaling about the centroid along those axes
/// commutes with that map (the centroid of the four vertices is affine-invariant). So with a
/// metric ground frame, which the calibration gives, the hierarchy is exactly this scaling of
/// length and width about the centre (`rectification_matches_the_papers_hierarchy` checks it in
/// the image). The paper then reconstructs the top from the new bottom vertices with the top
/// tangent lines; here the fitted height is kept, since the tangent bias the scales correct
/// comes from the rounded plan shape of road users, not from their tops.
pub fn rectify(b: &GroundBox, s: RectifyScales) -> GroundBox {
    GroundBox {
        length_m: b.length_m * s.length,
        width_m: b.width_m * s.width,
        ..*b
    }
}

/// A synthetic roadside camera for tests and benchmarks: the centre `h` metres above the ground
/// frame's origin, looking `pitch` radians below the horizon towards `yaw` (counter-clockwise
/// from x), focal length `f` pixels, principal point at the centre of a 1920 x 1080 image.
pub fn synthetic_camera(h: f64, pitch: f64, yaw: f64, f: f64) -> Matrix3x4<f64> {
    // Camera axes in the ground frame: x right, y down, z forward.
    let fwd = Vector3::new(
        yaw.cos() * pitch.cos(),
        yaw.sin() * pitch.cos(),
        -pitch.sin(),
    );
    let right = fwd.cross(&Vector3::z()).normalize();
    let down = fwd.cross(&right);
    let r = nalgebra::Matrix3::from_rows(&[right.transpose(), down.transpose(), fwd.transpose()]);
    let k = nalgebra::Matrix3::new(f, 0.0, 960.0, 0.0, f, 540.0, 0.0, 0.0, 1.0);
    let mut rt = Matrix3x4::zeros();
    rt.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
    rt.set_column(3, &(-r * Vector3::new(0.0, 0.0, h)));
    k * rt
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::polygon::convex_hull;
    use nalgebra::Matrix3;
    use rand::{Rng, SeedableRng};

    fn camera(h: f64, pitch: f64, yaw: f64, f: f64) -> (Matrix3x4<f64>, Vector2<f64>) {
        (synthetic_camera(h, pitch, yaw, f), Vector2::zeros())
    }

    /// The corners' projections when all of them fall inside a 1080p image.
    fn inside_image(p: &Matrix3x4<f64>, b: &GroundBox) -> Option<Vec<Vector2<f64>>> {
        let px: Vec<Vector2<f64>> = b
            .corners()
            .iter()
            .map(|c| project(p, c))
            .collect::<Option<_>>()?;
        (!px.iter()
            .any(|q| q.x < 0.0 || q.y < 0.0 || q.x > 1919.0 || q.y > 1079.0))
        .then_some(px)
    }

    const TEMPLATES: [[f64; 3]; 3] = [[0.6, 0.6, 1.7], [4.5, 1.8, 1.5], [12.0, 2.5, 3.2]];

    /// Random cameras and cuboids in every configuration: the convex hull of the projected
    /// corners (the exact silhouette of a cuboid) gives back the box.
    #[test]
    fn exact_silhouettes_give_back_the_box() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(61);
        let (mut tried, mut done) = (0, 0);
        let mut worst_px: f64 = 0.0;
        let mut worst_cm: f64 = 0.0;
        // Draws with v3 at infinity (a level camera) and with v1 at infinity (a road user
        // moving parallel to the image plane).
        let (mut v3_inf, mut v1_inf) = (0, 0);
        while done < 300 {
            tried += 1;
            assert!(tried < 5000, "too many rejected draws");
            let level = rng.gen_bool(0.1);
            let (p, cam_xy) = camera(
                rng.gen_range(4.0..15.0),
                if level { 0.0 } else { rng.gen_range(0.12..0.6) },
                rng.gen_range(-std::f64::consts::PI..std::f64::consts::PI),
                rng.gen_range(900.0..2200.0),
            );
            let yaw_view = (p.row(2).transpose().xy()).normalize(); // the forward direction
            let dist = rng.gen_range(8.0..45.0);
            let off = rng.gen_range(-0.3..0.3f64);
            let (so, co) = off.sin_cos();
            let dir = Vector2::new(
                yaw_view.x * co - yaw_view.y * so,
                yaw_view.x * so + yaw_view.y * co,
            );
            let pedestrian = rng.gen_bool(0.2);
            let across = rng.gen_bool(0.15);
            let truth = GroundBox {
                center: cam_xy + dir * dist,
                heading_rad: if across {
                    yaw_view.y.atan2(yaw_view.x) + std::f64::consts::FRAC_PI_2
                } else {
                    rng.gen_range(0.0..std::f64::consts::PI)
                },
                length_m: if pedestrian {
                    rng.gen_range(0.4..0.8)
                } else {
                    rng.gen_range(3.0..14.0)
                },
                width_m: if pedestrian {
                    rng.gen_range(0.4..0.8)
                } else {
                    rng.gen_range(1.5..2.6)
                },
                height_m: rng.gen_range(1.2..3.8),
            };
            let Some(px) = inside_image(&p, &truth) else {
                continue;
            };
            let hull = convex_hull(&px);
            let model = BoxModel::cuboid(&TEMPLATES);
            let fit = match construct_box(
                &p,
                &model,
                &Silhouette::whole(&hull),
                truth.heading_rad,
                cam_xy,
            ) {
                Ok(f) => f,
                Err(BoxError::VanishingPointInside) => continue,
                Err(e) => panic!("{e} for {truth:?}"),
            };
            let got = fit.ground_box.corners();
            let mut px_err: f64 = 0.0;
            let mut cm_err: f64 = 0.0;
            for (a, b) in got.iter().zip(truth.corners().iter()) {
                px_err = px_err.max((project(&p, a).unwrap() - project(&p, b).unwrap()).norm());
                if b.z == 0.0 {
                    cm_err = cm_err.max(100.0 * (a - b).norm());
                }
            }
            assert!(
                px_err < 0.5 && cm_err < 1.0 * dist / 30.0,
                "draw {tried}: {px_err:.3} px, {cm_err:.2} cm at {dist:.0} m, rms {:.2e}, {truth:?} vs {:?}",
                fit.rms_px,
                fit.ground_box
            );
            worst_px = worst_px.max(px_err);
            worst_cm = worst_cm.max(cm_err);
            done += 1;
            let [v1, _, v3] = box_vanishing_points(&p, truth.heading_rad);
            v3_inf += usize::from(v3.to_euclidean().is_none_or(|v| v.norm() > 1e7));
            v1_inf += usize::from(v1.to_euclidean().is_none_or(|v| v.norm() > 1e7));
        }
        println!(
            "worst vertex error {worst_px:.2e} px, footprint {worst_cm:.2e} cm over {done} boxes ({v3_inf} with v3 at infinity, {v1_inf} with v1)"
        );
        assert!(v3_inf >= 10 && v1_inf >= 10, "{v3_inf} / {v1_inf}");
    }

    /// A silhouette whose lower part is hidden (a nearer road user across it): with the cut
    /// vertices marked hidden, the one-sided lines and the size prior give the box back; taken
    /// as a whole silhouette, the cut bottom is read as the ground contact and the box lands
    /// metres away.
    #[test]
    fn partly_hidden_silhouettes_with_one_sided_lines() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(17);
        let (mut done, mut worst_open, mut mean_whole) = (0, 0.0f64, 0.0);
        while done < 60 {
            let (p, cam_xy) = camera(
                rng.gen_range(5.0..10.0),
                rng.gen_range(0.15..0.4),
                rng.gen_range(-3.0..3.0),
                rng.gen_range(1000.0..2000.0),
            );
            let fwd = p.row(2).transpose().xy().normalize();
            let truth = GroundBox {
                center: cam_xy + fwd * rng.gen_range(12.0..35.0),
                heading_rad: rng.gen_range(0.0..std::f64::consts::PI),
                length_m: rng.gen_range(4.0..5.0),
                width_m: rng.gen_range(1.7..1.9),
                height_m: rng.gen_range(1.4..1.6),
            };
            let Some(px) = inside_image(&p, &truth) else {
                continue;
            };
            let hull = convex_hull(&px);
            // Hide the lowest 40 % of the silhouette's height.
            let (y0, y1) = hull
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), q| {
                    (a.min(q.y), b.max(q.y))
                });
            let cut = y1 - 0.4 * (y1 - y0);
            // Clip to y <= cut: the hull intersected with the half-plane above the cut.
            let above = [
                Vector2::new(-1e5, -1e5),
                Vector2::new(1e5, -1e5),
                Vector2::new(1e5, cut),
                Vector2::new(-1e5, cut),
            ];
            let clipped = convex_hull(&crate::geometry::polygon::convex_intersection(
                &hull, &above,
            ));
            let hidden: Vec<bool> = clipped.iter().map(|q| (q.y - cut).abs() < 1e-6).collect();
            let mean = [truth.length_m, truth.width_m, truth.height_m];
            let model = BoxModel {
                shape: ShapeModel::cuboid(),
                prior: Some(SizePrior {
                    mean_m: mean,
                    sigma_m: mean.map(|v| v * 0.03),
                }),
                templates: vec![mean],
            };
            let sil = Silhouette {
                hull: &clipped,
                hidden: &hidden,
            };
            let (Ok(open), Ok(whole)) = (
                construct_box(&p, &model, &sil, truth.heading_rad, cam_xy),
                construct_box(
                    &p,
                    &model,
                    &Silhouette::whole(&clipped),
                    truth.heading_rad,
                    cam_xy,
                ),
            ) else {
                continue;
            };
            let e_open = (open.ground_box.center - truth.center).norm();
            let e_whole = (whole.ground_box.center - truth.center).norm();
            worst_open = worst_open.max(e_open);
            mean_whole += e_whole / 60.0;
            done += 1;
        }
        // The prior is the true size here, so the one-sided fit is exact.
        println!(
            "partly hidden: one-sided worst {worst_open:.3} m, as whole mean {mean_whole:.2} m"
        );
        assert!(worst_open < 0.15, "{worst_open}");
        assert!(
            mean_whole > 5.0 * worst_open,
            "{mean_whole} vs {worst_open}"
        );
    }

    /// A bus beside the camera's pole, its rear past the camera's image plane: the image shows
    /// its front half, cut by the image's border. The points behind the plane constrain nothing
    /// the image shows, so with its size prior the whole bus comes back (before, its points had
    /// to project, and the box stopped at the image plane: the tracking test's bus entering
    /// the image's corner was boxed 6 m long, 3.6 m off).
    #[test]
    fn a_cut_silhouette_may_belong_to_a_box_reaching_behind_the_camera() {
        let (p, cam_xy) = camera(6.0, 0.35, 0.0, 1400.0);
        for (x, y) in [(3.0, -4.0), (2.0, 4.5), (4.0, -3.5)] {
            let truth = GroundBox {
                center: Vector2::new(x, y),
                heading_rad: 0.0,
                length_m: 12.0,
                width_m: 2.55,
                height_m: 3.2,
            };
            // The silhouette: the box clipped at 1 cm in front of the camera, projected, and
            // cut by the 1920 x 1080 image.
            let c = truth.corners();
            let depth = |q: &Point3<f64>| (p * q.to_homogeneous()).z;
            let mut pts = Vec::new();
            // `corners` has the parts' order: a face, then the other (the same edges).
            for &(a, b) in &BOX_EDGES {
                let (da, db) = (depth(&c[a]), depth(&c[b]));
                for (q, d) in [(c[a], da), (c[b], db)] {
                    if d >= 0.01 {
                        pts.push(project(&p, &q).unwrap());
                    }
                }
                if (da - 0.01) * (db - 0.01) < 0.0 {
                    let q = c[a] + (c[b] - c[a]) * ((0.01 - da) / (db - da));
                    pts.push(project(&p, &q).unwrap());
                }
            }
            assert!(
                c.iter().any(|q| depth(q) < 0.0),
                "the bus reaches behind the camera"
            );
            let image = [
                Vector2::new(0.0, 0.0),
                Vector2::new(1919.0, 0.0),
                Vector2::new(1919.0, 1079.0),
                Vector2::new(0.0, 1079.0),
            ];
            let hull = convex_hull(&crate::geometry::polygon::convex_intersection(
                &convex_hull(&pts),
                &image,
            ));
            let hidden: Vec<bool> = hull
                .iter()
                .map(|q| q.x < 1.0 || q.y < 1.0 || q.x > 1918.0 || q.y > 1078.0)
                .collect();
            assert!(hidden.iter().any(|h| *h) && hidden.iter().any(|h| !*h));
            let mean = [truth.length_m, truth.width_m, truth.height_m];
            let model = BoxModel {
                shape: ShapeModel::cuboid(),
                prior: Some(SizePrior {
                    mean_m: mean,
                    sigma_m: [1.5, 0.1, 0.3],
                }),
                templates: vec![mean],
            };
            let sil = Silhouette {
                hull: &hull,
                hidden: &hidden,
            };
            let fit = construct_box(&p, &model, &sil, 0.0, cam_xy).unwrap();
            let g = &fit.ground_box;
            let e = (g.center - truth.center).norm();
            assert!(
                e < 0.3 && (g.length_m - 12.0).abs() < 0.5,
                "bus at ({x}, {y}): {:.2} m long, centre {e:.2} m off",
                g.length_m
            );
        }
    }

    /// The paper's image-plane hierarchy H_S H_A H_P applied to the projected bottom vertices, then
    /// mapped back, gives the projections of the metrically rectified box.
    #[test]
    fn rectification_matches_the_papers_hierarchy() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(63);
        for _ in 0..50 {
            let (p, cam_xy) = camera(
                rng.gen_range(5.0..12.0),
                rng.gen_range(0.15..0.5),
                rng.gen_range(-3.0..3.0),
                1400.0,
            );
            let fwd = p.row(2).transpose().xy().normalize();
            let b = GroundBox {
                center: cam_xy + fwd * rng.gen_range(10.0..40.0),
                heading_rad: rng.gen_range(0.0..std::f64::consts::PI),
                length_m: rng.gen_range(1.0..12.0),
                width_m: rng.gen_range(0.5..2.6),
                height_m: 1.5,
            };
            let s = RectifyScales {
                width: rng.gen_range(1.0..1.3),
                length: rng.gen_range(1.0..1.3),
            };
            let [v1, v2, _] = box_vanishing_points(&p, b.heading_rad);
            let l = v1.0.cross(&v2.0);
            let hp = Matrix3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, l.x, l.y, l.z);
            let (a1, a2) = (hp * v1.0, hp * v2.0);
            let ha = Matrix3::new(a2.x, a1.x, 0.0, a2.y, a1.y, 0.0, 0.0, 0.0, 1.0)
                .try_inverse()
                .unwrap();
            let bottom: Vec<Vector3<f64>> = b.corners()[..4]
                .iter()
                .map(|c| {
                    let q = project(&p, c).unwrap();
                    let r = ha * hp * Vector3::new(q.x, q.y, 1.0);
                    r / r.z
                })
                .collect();
            let cen = bottom.iter().sum::<Vector3<f64>>() / 4.0;
            // In pi_3 the x axis is v2's (width) and the y axis v1's (length).
            let hs = Matrix3::new(
                s.width,
                0.0,
                cen.x * (1.0 - s.width),
                0.0,
                s.length,
                cen.y * (1.0 - s.length),
                0.0,
                0.0,
                1.0,
            );
            let back = (ha * hp).try_inverse().unwrap();
            let r = rectify(&b, s);
            for (k, q) in bottom.iter().enumerate() {
                let m = back * hs * q;
                let img = Vector2::new(m.x / m.z, m.y / m.z);
                let want = project(&p, &r.corners()[k]).unwrap();
                assert!((img - want).norm() < 1e-6, "{img:?} vs {want:?}");
            }
        }
    }

    /// Turning road users: the heading is not given; the search over headings finds it and the
    /// box.
    #[test]
    fn unknown_headings_are_found_from_the_silhouette() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(62);
        let (mut done, mut worst_px, mut worst_deg) = (0, 0.0f64, 0.0f64);
        let mut tried = 0;
        while done < 40 {
            tried += 1;
            assert!(tried < 2000);
            let (p, cam_xy) = camera(
                rng.gen_range(5.0..12.0),
                rng.gen_range(0.15..0.5),
                rng.gen_range(-3.0..3.0),
                1400.0,
            );
            let fwd = p.row(2).transpose().xy().normalize();
            let dist = rng.gen_range(10.0..35.0);
            let truth = GroundBox {
                center: cam_xy + fwd * dist,
                heading_rad: rng.gen_range(0.0..std::f64::consts::PI),
                length_m: rng.gen_range(3.5..6.0),
                width_m: rng.gen_range(1.6..2.2),
                height_m: rng.gen_range(1.3..2.2),
            };
            let Some(px) = inside_image(&p, &truth) else {
                continue;
            };
            let hull = convex_hull(&px);
            let model = BoxModel::cuboid(&TEMPLATES);
            let fit = match construct_box_any_heading(&p, &model, &Silhouette::whole(&hull), cam_xy)
            {
                Ok(f) => f,
                Err(BoxError::VanishingPointInside) => continue,
                Err(e) => panic!("{e}"),
            };
            let d =
                (fit.ground_box.heading_rad - truth.heading_rad).rem_euclid(std::f64::consts::PI);
            let deg = d.min(std::f64::consts::PI - d).to_degrees();
            // Compare corner sets (the fitted box may start at another corner).
            let got: Vec<Vector2<f64>> = fit
                .ground_box
                .corners()
                .iter()
                .map(|c| project(&p, c).unwrap())
                .collect();
            let px_err = px
                .iter()
                .map(|a| {
                    got.iter()
                        .map(|b| (a - b).norm())
                        .fold(f64::INFINITY, f64::min)
                })
                .fold(0.0, f64::max);
            assert!(
                deg < 0.5 && px_err < 0.5,
                "draw {tried}: heading off by {deg:.3} deg, {px_err:.3} px, rms {:.2e}",
                fit.rms_px
            );
            worst_px = worst_px.max(px_err);
            worst_deg = worst_deg.max(deg);
            done += 1;
        }
        println!(
            "unknown headings: worst {worst_deg:.2e} deg, {worst_px:.2e} px over {done} boxes"
        );
    }
}
