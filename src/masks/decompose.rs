//! Splitting a blob that holds several road users by the boxes the calibration predicts.
//!
//! A background model sees a queue at a red light, or two pedestrians walking abreast, as one
//! blob: they overlap in the image, so there is no neck to split at (see [`super::background`]).
//! What separates them is geometry. Each road user is roughly a box of a nominal size of its
//! class ([`SHAPES_M`]) standing on the ground, its long side along one of the road's
//! directions (the calibration's traffic heading, the road across it, or a diagonal between:
//! refining turns it further), and the calibration says exactly what silhouette such a box has
//! at each ground position. The blob is explained by a few such silhouettes:
//!
//! 1. Candidate boxes: for each class shape and heading, boxes whose nearest point sits on the
//!    ground where the blob's lower edge is (that pixel is where a road user meets the road), and
//!    boxes centred under pixels of the blob on a coarse grid (for road users whose lower edge is
//!    hidden by a nearer one).
//! 2. A box's gain is the blob pixels its silhouette explains that no chosen silhouette explains
//!    yet, less `outside_weight` times its silhouette's pixels outside the blob (a box too tall
//!    or too long for what the camera sees), `area_cost` per silhouette pixel (the smallest box
//!    that explains the pixels wins) and a size prior around the class's typical size (where the
//!    blob does not tell: the boundary between a queued car and the one behind it lies inside
//!    the blob). Per-row prefix sums make the pixel counts a few operations per silhouette row.
//! 3. Boxes are added greedily, each refined by coordinate descent (position, heading, each
//!    dimension within [`SIZE_RANGE`]) and kept while it explains a road user's worth of pixels
//!    that nothing else did and its silhouette lies mostly in the blob. Candidates are scored
//!    once per blob; later rounds re-score lazily (a gain only falls as more is explained).
//!    Which box comes first decides the rest (a truck box over a bus and the car before it
//!    leaves the car nothing to explain), so the greedy search starts from the best box of each
//!    of the `beams` best class shapes, and from last frame's boxes that fall in the blob; the
//!    set that explains the blob best wins, each box refined once more with the others fixed.
//!    Last frame's boxes alone are the answer when they leave nothing unexplained that could be
//!    a road user (most frames of a road user that is already known: no search).
//! 4. With two or more boxes kept, each blob pixel goes to the nearest box (from the camera) whose
//!    road user's shape holds it (the nearer road user hides the farther one; the shape is the
//!    box stage's class shape model, `bodies::default_shape`, so the pixels over a car's bonnet
//!    and boot go to the bus behind it; a car's at no more than its nominal length and height,
//!    [`Decomposer::nominal_at_most`]), and the rest to the geodesically nearest part; the
//!    boundaries between parts are then decided again by colour ([`colour_boundaries`], on by
//!    default). Parts that end up too small for a road user, slivers of their box, or
//!    pedestrians showing too little that no other road user's shape holds, are given back to
//!    their neighbours. Pixels that no shape holds and that join the image's edge, as many as a
//!    road user cut by it shows, are then left out of a pedestrian's part ([`unglue_cut_groups`]:
//!    no box explains such a road user, and the pedestrian beside it took it).
//!
//! Cars and pedestrians are scored by their shapes' silhouettes, the other classes by their
//! boxes' (see [`Decomposer::silhouette`]). A blob that one box explains is left whole. The
//! search is greedy, so a queue of several vehicles of similar shapes can come out with two of
//! them in one part (the default scene's first camera: see the masks test).

use super::raster::{for_each_xy, Raster};
use crate::bodies::default_shape;
use crate::calibration::{Calibration, GroundPlane};
use crate::domain::RoadUserClass;
use crate::geometry::box3d::{GroundBox, ShapeModel};
use crate::geometry::camera::Camera;
use crate::geometry::polygon::convex_hull;
use nalgebra::{Point3, Vector2};
use std::collections::{BinaryHeap, VecDeque};

/// The class shapes the search starts from (length, width, height, m; and whether the heading
/// matters, not for a pedestrian): a car (its nominal size is its prior's), a bus and a truck
/// each at a nominal size and at the box stage's size prior
/// ([`RoadUserClass::typical_size_m`], the middle of the class's sizes), a
/// pedestrian, a two-wheeler. Refining resizes them within [`SIZE_RANGE`].
/// The greedy search depends on where it starts, and the set that explains the blob best wins,
/// so both sizes are tried: the masks test's cameras find 76.2 % and 96.4 % of their road users
/// from both, 67.4 % and 96.4 % from the nominal sizes alone.
pub const SHAPES_M: [([f64; 3], bool, RoadUserClass); 7] = [
    (
        RoadUserClass::Car.typical_size_m(),
        true,
        RoadUserClass::Car,
    ),
    ([12.0, 2.55, 3.2], true, RoadUserClass::Bus),
    ([8.0, 2.45, 3.3], true, RoadUserClass::Truck),
    (
        RoadUserClass::Bus.typical_size_m(),
        true,
        RoadUserClass::Bus,
    ),
    (
        RoadUserClass::Truck.typical_size_m(),
        true,
        RoadUserClass::Truck,
    ),
    (
        RoadUserClass::Pedestrian.typical_size_m(),
        false,
        RoadUserClass::Pedestrian,
    ),
    (
        RoadUserClass::Motorcyclist.typical_size_m(),
        true,
        RoadUserClass::Motorcyclist,
    ),
];

/// Settings of the decomposition.
#[derive(Clone, Debug, PartialEq)]
pub struct DecomposeOptions {
    /// Weight of a silhouette's pixels outside the blob against the blob pixels it explains.
    pub outside_weight: f64,
    /// Cost of each pixel of a silhouette (the smallest box that explains the pixels wins).
    pub area_cost: f64,
    /// Weight of the size prior, per silhouette pixel and squared spread.
    pub size_weight: f64,
    /// At most this much of a kept box's silhouette lies outside the blob.
    pub max_outside_fraction: f64,
    /// Greedy searches from this many first boxes (the best of different class shapes).
    pub beams: usize,
    /// At most this many road users per blob.
    pub max_parts: usize,
    /// Grid step of the candidate centres inside the blob, processing pixels.
    pub grid_px: u32,
    /// Step between the lower-edge columns that anchor candidates, processing pixels.
    pub edge_step_px: u32,
    /// Decide the pixels between parts again by their colours ([`colour_boundaries`]; needs
    /// the frame, [`Decomposer::set_colours`]). On by default: the masks score better with it,
    /// and the tracks as well as without it (see there).
    pub colour_boundaries: bool,
}

impl Default for DecomposeOptions {
    fn default() -> Self {
        DecomposeOptions {
            outside_weight: 2.0,
            area_cost: 0.1,
            size_weight: 0.002,
            beams: 3,
            max_outside_fraction: 0.3,
            max_parts: 8,
            grid_px: 10,
            edge_step_px: 4,
            colour_boundaries: true,
        }
    }
}

/// How far refining may stretch a class shape: length, width and height as fractions of the
/// typical size (road users of one class differ: cars from 3.5 to 5.5 m long, trucks more).
const SIZE_RANGE: [(f64, f64); 3] = [(0.7, 1.35), (0.85, 1.15), (0.8, 1.2)];

/// A part holding less than this fraction of its box's silhouette (inside the frame) is a
/// sliver, given back to its neighbours. A road user seen whole fills most of its box's (the
/// unit test's two queued cars, drawn as boxes: 1.0 and 0.89); one hidden by a nearer road user
/// fills less. Before it, a part under a twelfth of its blob was given back, which also took a
/// car cut by the image's edge and a pedestrian behind a queue into the nearer car's part (the
/// masks test's first camera: 76.2 -> 84.8 % of its road users found without that rule; with
/// this one, the same). The unit test's turning car, when it was drawn as a box: its sliver held
/// 0.19 of its box.
const MIN_PART_OF_SILHOUETTE: f64 = 0.3;

/// A pedestrian's part holding fewer pixels that no other road user's shape holds than this
/// fraction of its own shape's silhouette (inside the frame) is given back: a pedestrian box in
/// front of a car explains the pixels where the car's shape model and the car differ and,
/// nearest first, takes a strip of the car (the masks unit test's car alone, near the camera:
/// a strip of 2 366 of its 9 817 px). Over the masks test's seeds 1-6, 0.3 changed nothing else.
const MIN_PEDESTRIAN_OWN: f64 = 0.3;

/// Relative spreads of length, width and height within a class, for [`Decomposer::size_cost`].
const SIZE_SPREAD: [f64; 3] = [0.15, 0.08, 0.1];

/// A box standing on the ground.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Hypothesis {
    /// Centre of the footprint on the ground, world x, y.
    centre: [f64; 2],
    heading_rad: f64,
    /// Length, width, height, metres.
    size_m: [f64; 3],
    /// The class shape it was fitted from: its index in [`SHAPES_M`] (its size is the template
    /// that refining stretches, [`Decomposer::template_m`]).
    shape: usize,
}

/// A convex silhouette as per-row inclusive pixel spans (processing pixels, frame coordinates).
#[derive(Clone, Debug)]
struct Silhouette {
    y0: i32,
    spans: Vec<(i32, i32)>,
}

impl Silhouette {
    /// Grows it, row by row, to the span from the leftmost to the rightmost pixel of either.
    #[cfg(test)]
    fn merge(&mut self, other: &Silhouette) {
        self.merge_rows(other.y0, &other.spans);
    }

    /// [`Self::merge`] with the rows from `y0` on (empty spans are `(1, 0)`).
    fn merge_rows(&mut self, y0: i32, spans: &[(i32, i32)]) {
        let end = self.y0 + self.spans.len() as i32;
        let other_end = y0 + spans.len() as i32;
        if y0 < self.y0 {
            let n = (self.y0 - y0) as usize;
            self.spans.splice(0..0, std::iter::repeat_n((1, 0), n));
            self.y0 = y0;
        }
        if other_end > end {
            self.spans.resize((other_end - self.y0) as usize, (1, 0));
        }
        for (r, &b) in spans.iter().enumerate() {
            let a = &mut self.spans[(y0 - self.y0) as usize + r];
            *a = match (a.0 <= a.1, b.0 <= b.1) {
                (true, true) => (a.0.min(b.0), a.1.max(b.1)),
                (true, false) => *a,
                _ => b,
            };
        }
    }

    /// Whether a pixel lies within `d` pixels (along rows and columns) of the silhouette.
    fn contains_within(&self, x: i32, y: i32, d: i32) -> bool {
        (y - d..=y + d).any(|yy| {
            let r = yy - self.y0;
            r >= 0 && (r as usize) < self.spans.len() && {
                let (a, b) = self.spans[r as usize];
                a <= b && (a - d..=b + d).contains(&x)
            }
        })
    }

    fn contains(&self, x: i32, y: i32) -> bool {
        let r = y - self.y0;
        r >= 0
            && (r as usize) < self.spans.len()
            && (self.spans[r as usize].0..=self.spans[r as usize].1).contains(&x)
    }
}

/// How well a silhouette explains a blob.
#[derive(Clone, Copy, Debug, Default)]
struct Fit {
    /// Blob pixels not yet explained that it covers.
    new_px: f64,
    /// Its pixels outside the blob.
    outside_px: f64,
    area_px: f64,
}

/// Splits blobs of several road users by box silhouettes (see the module comment); one per
/// camera.
pub struct Decomposer {
    camera: Camera,
    plane: GroundPlane,
    /// Full-resolution pixels per processing pixel.
    scale: f64,
    proc: (u32, u32),
    /// Ground x, y under each processing pixel (NaN where it does not see the ground).
    ground: Vec<[f32; 2]>,
    camera_xy: [f64; 2],
    /// The road's directions (the traffic heading and across it) and the diagonals between.
    headings_rad: [f64; 4],
    /// Class shapes tried: (size, whether the heading matters, class).
    shapes: Vec<([f64; 3], bool, RoadUserClass)>,
    /// Per class shape, its class's shape model inside the box (`bodies::default_shape`): the
    /// pieces whose silhouettes give each box's pixels.
    models: Vec<ShapeModel>,
    opts: DecomposeOptions,
    /// The boxes of the last frame and of this one so far.
    previous: Vec<Hypothesis>,
    current: Vec<Hypothesis>,
    /// Scratch rows of [`Self::hull_rows`] (one allocation, not one per silhouette).
    extent: std::cell::RefCell<Vec<(f64, f64)>>,
    /// Silhouettes computed in this frame and the last ([`Self::with_silhouette`]).
    cache: std::cell::RefCell<SilhouetteCache>,
    /// This frame at the processing size, packed BGR ([`Self::set_colours`]; empty: unknown).
    colours: Vec<u8>,
}

/// A box's exact bits: equal keys, equal silhouettes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
struct SilhouetteKey([u64; 7]);

impl SilhouetteKey {
    fn of(h: &Hypothesis) -> SilhouetteKey {
        SilhouetteKey([
            h.centre[0].to_bits(),
            h.centre[1].to_bits(),
            h.heading_rad.to_bits(),
            h.size_m[0].to_bits(),
            h.size_m[1].to_bits(),
            h.size_m[2].to_bits(),
            h.shape as u64,
        ])
    }
}

/// Silhouettes by box (`None`: degenerate or behind the camera), this frame's and last frame's.
#[derive(Debug, Default)]
struct SilhouetteCache {
    current: std::collections::HashMap<SilhouetteKey, Option<Silhouette>>,
    previous: std::collections::HashMap<SilhouetteKey, Option<Silhouette>>,
}

impl Decomposer {
    /// A decomposer for frames processed at `1 / scale` of the calibration's size.
    pub fn new(cal: &Calibration, scale: u32, opts: DecomposeOptions) -> Decomposer {
        let k = &cal.camera.intrinsics;
        let f = scale.max(1);
        let proc = (k.width_px / f, k.height_px / f);
        let mut ground = vec![[f32::NAN; 2]; (proc.0 * proc.1) as usize];
        for y in 0..proc.1 {
            for x in 0..proc.0 {
                let px = Vector2::new(
                    (x as f64 + 0.5) * f as f64 - 0.5,
                    (y as f64 + 0.5) * f as f64 - 0.5,
                );
                let g = k
                    .ideal_from_px(px)
                    .ok()
                    .and_then(|i| cal.ground_from_ideal_px(i));
                if let Some(g) = g {
                    ground[(y * proc.0 + x) as usize] = [g.x as f32, g.y as f32];
                }
            }
        }
        let c = cal.camera.center_in_world();
        let h = cal.traffic_heading_rad;
        let shapes = SHAPES_M.to_vec();
        let models = shapes.iter().map(|s| default_shape(s.2)).collect();
        Decomposer {
            camera: cal.camera.clone(),
            plane: cal.plane,
            scale: f as f64,
            proc,
            ground,
            camera_xy: [c.x, c.y],
            headings_rad: [0.0, 1.0, 2.0, 3.0].map(|k| h + k * std::f64::consts::FRAC_PI_4),
            shapes,
            models,
            opts,
            previous: Vec::new(),
            current: Vec::new(),
            extent: Default::default(),
            cache: Default::default(),
            colours: Vec::new(),
        }
    }

    /// What the search scores a box by, in processing pixels; `None` when a corner is behind
    /// the camera. Cars and pedestrians by their shape ([`Self::shape_silhouette`]): a box's
    /// silhouette overstates a car's by its cabin's corners and a pedestrian's about twice, and
    /// pixels of a silhouette outside the blob cost, so a car was explained better by two
    /// slim two-wheeler boxes than by its own (the masks unit test's cars, drawn as the
    /// simulator's bodies) and a far pedestrian by no box at all. The others by their box: their
    /// shapes fill it, and scoring buses, trucks and two-wheelers by their shapes too found
    /// fewer road users (below). Over the masks test's seeds 1-6, both cameras
    /// (`ROADTWIN_MASKS_SEED=N`), road users found and mean IoU: 78.1 % and 0.825 with boxes
    /// alone; 79.6 % and 0.829 with the parts assigned by shapes ([`Self::parts`]); 82.2 % and
    /// 0.834 with pedestrians also scored by their shape and split by their own area rule
    /// (`plausible`'s last argument); 84.1 % and 0.844 with cars scored by theirs too (this);
    /// 77.8 % when every class was.
    fn silhouette(&self, h: &Hypothesis) -> Option<Silhouette> {
        self.with_silhouette(h, Silhouette::clone)
    }

    /// `f` of a box's [`Self::silhouette`], from the cache when it holds it. A silhouette
    /// depends on the box alone (not on the blob), and the search asks for the same boxes many
    /// times: each blob checks every box of the last frame, the greedy re-scores its candidates
    /// as the blob is explained, and refining a road user that stands still (a queue at the red
    /// light) tries the very boxes it tried in the last frame. Entries live for this frame and
    /// the next ([`Self::next_frame`]).
    fn with_silhouette<R>(&self, h: &Hypothesis, f: impl FnOnce(&Silhouette) -> R) -> Option<R> {
        let key = SilhouetteKey::of(h);
        if let Some(s) = self.cache.borrow().current.get(&key) {
            return s.as_ref().map(f);
        }
        let last = self.cache.borrow_mut().previous.remove(&key);
        let sil = last.unwrap_or_else(|| {
            if self.scored_by_shape(h) {
                self.shape_silhouette(h)
            } else {
                self.box_silhouette(h)
            }
        });
        let out = sil.as_ref().map(f);
        self.cache.borrow_mut().current.insert(key, sil);
        out
    }

    /// Whether [`Self::silhouette`] is the box's class shape's (cars, pedestrians), not its box's.
    fn scored_by_shape(&self, h: &Hypothesis) -> bool {
        matches!(
            self.shapes[h.shape].2,
            RoadUserClass::Car | RoadUserClass::Pedestrian
        )
    }

    fn box_silhouette(&self, h: &Hypothesis) -> Option<Silhouette> {
        let (s, c) = h.heading_rad.sin_cos();
        let (ax, ay) = (Vector2::new(c, s), Vector2::new(-s, c));
        let z0 = self.plane.z_at(h.centre[0], h.centre[1]);
        let mut pts = Vec::with_capacity(8);
        for (i, j) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
            let g = Vector2::new(h.centre[0], h.centre[1])
                + ax * (i * h.size_m[0] / 2.0)
                + ay * (j * h.size_m[1] / 2.0);
            for dz in [0.0, h.size_m[2]] {
                pts.push(self.processing_px(&Point3::new(g.x, g.y, z0 + dz))?);
            }
        }
        self.raster(&pts)
    }

    /// A world point's processing pixel; `None` behind the camera.
    fn processing_px(&self, p: &Point3<f64>) -> Option<Vector2<f64>> {
        let px = self.camera.project(p)?;
        Some(Vector2::new(
            (px.x + 0.5) / self.scale - 0.5,
            (px.y + 0.5) / self.scale - 0.5,
        ))
    }

    /// The pixels of the convex hull of `pts` (processing pixels); `None` when degenerate.
    fn raster(&self, pts: &[Vector2<f64>]) -> Option<Silhouette> {
        let mut spans = Vec::new();
        let y0 = self.hull_rows(pts, &mut spans)?;
        Some(Silhouette { y0, spans })
    }

    /// The rows of the convex hull of `pts` into `spans` (cleared first), each the inclusive
    /// span of the pixel centres inside (`(1, 0)` when none); returns the first row, `None`
    /// when the hull is degenerate or taller than four frames. Walks each edge over the rows
    /// it crosses (a row's span is where it meets the hull's edges).
    fn hull_rows(&self, pts: &[Vector2<f64>], spans: &mut Vec<(i32, i32)>) -> Option<i32> {
        let hull = convex_hull(pts);
        if hull.len() < 3 {
            return None;
        }
        let ymin = hull.iter().map(|p| p.y).fold(f64::INFINITY, f64::min);
        let ymax = hull.iter().map(|p| p.y).fold(f64::NEG_INFINITY, f64::max);
        let (y0, y1) = (ceil_px(ymin), floor_px(ymax));
        if y1 < y0 || y1 - y0 > 4 * self.proc.1 as i32 {
            return None;
        }
        let rows = (y1 - y0 + 1) as usize;
        let mut extent = self.extent.borrow_mut();
        extent.clear();
        extent.resize(rows, (f64::INFINITY, f64::NEG_INFINITY));
        let n = hull.len();
        for e in 0..n {
            let (p, q) = (hull[e], hull[(e + 1) % n]);
            let (ra, rb) = (ceil_px(p.y.min(q.y)), floor_px(p.y.max(q.y)));
            if (q.y - p.y).abs() < 1e-12 {
                // A horizontal edge: both ends, on the row it lies on (if any).
                for y in ra..=rb {
                    let ex = &mut extent[(y - y0) as usize];
                    ex.0 = ex.0.min(p.x.min(q.x));
                    ex.1 = ex.1.max(p.x.max(q.x));
                }
                continue;
            }
            for y in ra..=rb {
                let x = p.x + (y as f64 - p.y) / (q.y - p.y) * (q.x - p.x);
                let ex = &mut extent[(y - y0) as usize];
                ex.0 = ex.0.min(x);
                ex.1 = ex.1.max(x);
            }
        }
        spans.clear();
        spans.extend(extent.iter().map(|&(lo, hi)| {
            if lo > hi {
                (1, 0)
            } else {
                (ceil_px(lo), floor_px(hi))
            }
        }));
        Some(y0)
    }

    /// The silhouette of the road user the box stands for: the union of the convex hulls of each
    /// two consecutive parts of its class's shape model (`bodies::default_shape`), so that a car's
    /// cabin is narrower than its body and a pedestrian's legs and head narrower than the box.
    /// Its rows are spans from the leftmost to the rightmost pixel of any piece.
    fn shape_silhouette(&self, h: &Hypothesis) -> Option<Silhouette> {
        let model = &self.models[h.shape];
        if model.parts.len() < 2 {
            return self.box_silhouette(h);
        }
        let z0 = self.plane.z_at(h.centre[0], h.centre[1]);
        let b = GroundBox {
            center: Vector2::new(h.centre[0], h.centre[1]),
            heading_rad: h.heading_rad,
            length_m: h.size_m[0],
            width_m: h.size_m[1],
            height_m: h.size_m[2],
        };
        // Each part's corners in processing pixels (part k's end at `ends[k]`), then the hull
        // of each two consecutive parts.
        let mut corners: Vec<Vector2<f64>> = Vec::with_capacity(8 * model.parts.len());
        let mut ends: Vec<usize> = Vec::with_capacity(model.parts.len());
        let mut behind = false;
        for part in &model.parts {
            part.for_each_point(&b, |p| {
                match self.processing_px(&Point3::new(p.x, p.y, z0 + p.z)) {
                    Some(px) => corners.push(px),
                    None => behind = true,
                }
            });
            if behind {
                return self.box_silhouette(h);
            }
            ends.push(corners.len());
        }
        let mut union: Option<Silhouette> = None;
        let mut rows = Vec::new();
        for k in 1..ends.len() {
            let start = if k >= 2 { ends[k - 2] } else { 0 };
            let Some(y0) = self.hull_rows(&corners[start..ends[k]], &mut rows) else {
                continue;
            };
            match &mut union {
                None => {
                    union = Some(Silhouette {
                        y0,
                        spans: rows.clone(),
                    })
                }
                Some(u) => u.merge_rows(y0, &rows),
            }
        }
        union.or_else(|| self.box_silhouette(h))
    }

    fn fit(&self, sil: &Silhouette, blob: &Raster, left: &Raster) -> Fit {
        let mut f = Fit::default();
        for (r, &(a, b)) in sil.spans.iter().enumerate() {
            if a > b {
                continue;
            }
            let y = sil.y0 + r as i32;
            let len = (b - a + 1) as f64;
            f.area_px += len;
            f.outside_px += len - self.in_blob(blob, y, a, b);
            f.new_px += left.in_span(y, a, b) as f64;
        }
        f
    }

    /// Blob pixels in columns `a..=b` of row `y`, the blob continued beyond the frame by its
    /// pixels on the frame's edge: a road user cut by the edge goes on beyond it, so the part
    /// of its box's silhouette beyond the frame lies in the blob where the blob reaches the edge
    /// (and outside it where the blob does not). Counted as outside throughout, the box of a
    /// road user cut by the edge cost as much as a box too large for it, and a smaller box
    /// within the frame, or one of the neighbour's, won (seeds 1-6 of the masks test: 84.1 % of
    /// road users found before, 84.4 % with this; cam2 of seed 4 81.4 -> 85.4 %). The
    /// continued pixels are never explained (`Fit::new_px` counts pixels of the blob only).
    /// Not better everywhere: a box may now slide beyond the edge at no cost, and in a queue of
    /// two cars that the edge cuts (the near one under full-resolution pixel (1780, 600) of the
    /// masks test's camera, the far one showing 1 551 px), the near car's box slid beyond the
    /// edge and a pedestrian box took its rear (IoU 0.71 / 0.22, before 0.97 / 0.82).
    fn in_blob(&self, blob: &Raster, y: i32, a: i32, b: i32) -> f64 {
        let (w, h) = (self.proc.0 as i32, self.proc.1 as i32);
        if a >= 0 && b < w && (0..h).contains(&y) {
            return blob.in_span(y, a, b) as f64;
        }
        let yc = y.clamp(0, h - 1);
        let mut n = blob.in_span(yc, a.max(0), b.min(w - 1)) as f64;
        if a < 0 {
            n += (b.min(-1) - a + 1) as f64 * blob.in_span(yc, 0, 0) as f64;
        }
        if b >= w {
            n += (b - a.max(w) + 1) as f64 * blob.in_span(yc, w - 1, w - 1) as f64;
        }
        n
    }

    fn gain(&self, f: &Fit) -> f64 {
        f.new_px - self.opts.outside_weight * f.outside_px - self.opts.area_cost * f.area_px
    }

    fn score(&self, h: &Hypothesis, blob: &Raster, left: &Raster) -> Option<f64> {
        self.with_silhouette(h, |sil| {
            let fit = self.fit(sil, blob, left);
            self.gain(&fit) - self.size_cost(h, &fit)
        })
    }

    /// The size prior: where the blob does not tell (the boundary between a queued car and the
    /// one behind it lies inside the blob), the class's typical size decides.
    fn size_cost(&self, h: &Hypothesis, fit: &Fit) -> f64 {
        let z: f64 = (0..3)
            .map(|d| ((h.size_m[d] / self.template_m(h)[d] - 1.0) / SIZE_SPREAD[d]).powi(2))
            .sum();
        self.opts.size_weight * fit.area_px * z
    }

    /// The size of the class shape a box was fitted from.
    fn template_m(&self, h: &Hypothesis) -> [f64; 3] {
        self.shapes[h.shape].0
    }

    /// The box no longer nor taller than its class shape's nominal size ([`Self::template_m`]),
    /// where a car's pixels are assigned ([`Self::parts`]). Refining stretches a car's box up to
    /// [`SIZE_RANGE`]'s bounds to explain the road users behind it that no box explains as often
    /// as for its own length: on seed 3's first camera the queued blue car's box came out 5.86 x
    /// 1.99 x 1.78 m (the car: 4.53 x 1.87 x 1.45), and its shape held 2 099 px of the partly
    /// hidden car behind it and 849 of the one beside that; assigned by the nominal shape, the
    /// pixels beyond it go to the geodesically nearest part. The masks test, seed 3's first camera:
    /// mean IoU 0.834 -> 0.842 (that car 0.67 -> 0.77; 0.837 with the bounds at 1.15 and 1.1 of
    /// nominal, 0.845 at 0.9 and 0.95); over seeds 1-6 and both cameras 87.25 % at 0.875 -> 87.24 %
    /// at 0.880. The six eval scenes (`tools/eval_scenes.sh`): mean MOTA 44.7 -> 46.7 %, HOTA 61.0
    /// -> 61.2 %, 4258 -> 3748 false positives (seed 1 36.6 -> 28.5 %, the others up to +12.5).
    fn nominal_at_most(&self, h: &Hypothesis) -> Hypothesis {
        let t = self.template_m(h);
        let mut n = *h;
        n.size_m[0] = n.size_m[0].min(t[0]);
        n.size_m[2] = n.size_m[2].min(t[2]);
        n
    }

    fn is_pedestrian(&self, h: &Hypothesis) -> bool {
        self.shapes[h.shape].2 == RoadUserClass::Pedestrian
    }

    fn ground_at(&self, x: i32, y: i32) -> Option<[f64; 2]> {
        if x < 0 || y < 0 || x as u32 >= self.proc.0 || y as u32 >= self.proc.1 {
            return None;
        }
        let g = self.ground[(y as u32 * self.proc.0 + x as u32) as usize];
        (!g[0].is_nan()).then(|| [g[0] as f64, g[1] as f64])
    }

    /// Candidate boxes for what `left` (the blob pixels nothing explains yet) still holds.
    fn candidates(&self, blob: &Raster, left: &Raster) -> Vec<Hypothesis> {
        let mut out = Vec::new();
        let mut push = |centre: [f64; 2], toward: Option<Vector2<f64>>| {
            for (shape, &(size, headed, _)) in self.shapes.iter().enumerate() {
                let headings: &[f64] = if headed {
                    &self.headings_rad
                } else {
                    &self.headings_rad[..1]
                };
                for &heading_rad in headings {
                    // From a point of the lower edge, the box lies beyond it by its half extent
                    // along the view.
                    let c = match toward {
                        Some(v) => {
                            let (s, co) = heading_rad.sin_cos();
                            let e = 0.5 * size[0] * (v.x * co + v.y * s).abs()
                                + 0.5 * size[1] * (-v.x * s + v.y * co).abs();
                            [centre[0] + v.x * e, centre[1] + v.y * e]
                        }
                        None => centre,
                    };
                    out.push(Hypothesis {
                        centre: c,
                        heading_rad,
                        size_m: size,
                        shape,
                    });
                }
            }
        };
        // Lower edges: a pixel of `left` whose pixel below is not in the blob.
        let step = self.opts.edge_step_px.max(1) as usize;
        for c in (step / 2..blob.w).step_by(step) {
            for r in 0..blob.h {
                let i = r * blob.w + c;
                if left.on[i] && (r + 1 == blob.h || !blob.on[i + blob.w]) {
                    let (x, y) = (blob.x0 + c as i32, blob.y0 + r as i32);
                    if let Some(g) = self.ground_at(x, y) {
                        let v = Vector2::new(g[0] - self.camera_xy[0], g[1] - self.camera_xy[1]);
                        if v.norm() > 1e-6 {
                            push(g, Some(v.normalize()));
                        }
                    }
                }
            }
        }
        let grid = self.opts.grid_px.max(1) as usize;
        for r in (grid / 2..blob.h).step_by(grid) {
            for c in (grid / 2..blob.w).step_by(grid) {
                if left.on[r * blob.w + c] {
                    if let Some(g) = self.ground_at(blob.x0 + c as i32, blob.y0 + r as i32) {
                        push(g, None);
                    }
                }
            }
        }
        out
    }

    /// Coordinate descent on position, heading and size (each within [`SIZE_RANGE`] of its
    /// class shape), from steps of `steps[0]` down.
    fn refine(
        &self,
        mut h: Hypothesis,
        blob: &Raster,
        left: &Raster,
        mut best: f64,
        steps: &[f64],
    ) -> Hypothesis {
        for &step in steps {
            let mut improved = true;
            let mut rounds = 0;
            while improved && rounds < 3 {
                improved = false;
                rounds += 1;
                let (s, c) = h.heading_rad.sin_cos();
                let mut tries: Vec<Hypothesis> = Vec::with_capacity(12);
                for (d, (dx, dy)) in [(0.6 * step, (c, s)), (0.3 * step, (-s, c))] {
                    for sign in [-1.0, 1.0] {
                        let mut t = h;
                        t.centre[0] += sign * d * dx;
                        t.centre[1] += sign * d * dy;
                        tries.push(t);
                    }
                }
                let template_m = self.template_m(&h);
                if template_m[0] > template_m[1] {
                    for sign in [-1.0, 1.0] {
                        let mut t = h;
                        t.heading_rad += sign * step * 0.1;
                        tries.push(t);
                    }
                }
                for (dim, &(lo, hi)) in SIZE_RANGE.iter().enumerate() {
                    for factor in [1.0 - 0.1 * step, 1.0 + 0.1 * step] {
                        let mut t = h;
                        t.size_m[dim] *= factor;
                        let r = t.size_m[dim] / template_m[dim];
                        if (lo..=hi).contains(&r) {
                            tries.push(t);
                        }
                    }
                }
                for t in tries {
                    if let Some(g) = self.score(&t, blob, left) {
                        if g > best + 1e-9 {
                            best = g;
                            h = t;
                            improved = true;
                        }
                    }
                }
            }
        }
        h
    }

    /// Pixels of a silhouette inside the frame.
    fn in_frame(&self, sil: &Silhouette) -> f64 {
        let (w, h) = (self.proc.0 as i32, self.proc.1 as i32);
        sil.spans
            .iter()
            .enumerate()
            .filter(|&(r, _)| (0..h).contains(&(sil.y0 + r as i32)))
            .map(|(_, &(a, b))| (b.min(w - 1) - a.max(0) + 1).max(0) as f64)
            .sum()
    }

    /// Blob pixels outside every silhouette of `kept` but `skip`.
    fn left_without(
        blob: &Raster,
        kept: &[(Hypothesis, Silhouette)],
        skip: Option<usize>,
    ) -> Raster {
        let mut on = blob.on.clone();
        for (k, (_, sil)) in kept.iter().enumerate() {
            if Some(k) == skip {
                continue;
            }
            for (r, &(a, b)) in sil.spans.iter().enumerate() {
                let y = sil.y0 + r as i32 - blob.y0;
                if y < 0 || y as usize >= blob.h || a > b {
                    continue;
                }
                for x in a.max(blob.x0)..=b.min(blob.x0 + blob.w as i32 - 1) {
                    on[y as usize * blob.w + (x - blob.x0) as usize] = false;
                }
            }
        }
        Raster::new(blob.x0, blob.y0, blob.w, blob.h, on)
    }

    /// This frame's colours at the processing size (packed BGR), for [`colour_boundaries`];
    /// call after [`Self::next_frame`], before the frame's blobs. Kept only when
    /// [`DecomposeOptions::colour_boundaries`] is on (no copy of every frame otherwise); a frame
    /// of another size is ignored (the parts are then decided by their shapes alone).
    pub fn set_colours(&mut self, bgr: &[u8]) {
        self.colours.clear();
        if self.opts.colour_boundaries && bgr.len() == 3 * (self.proc.0 * self.proc.1) as usize {
            self.colours.extend_from_slice(bgr);
        }
    }

    /// Call once per frame before its blobs: the boxes found in the last frame become the
    /// starting points of this frame's (a queue that waits keeps its boxes).
    pub fn next_frame(&mut self) {
        self.colours.clear();
        self.previous = std::mem::take(&mut self.current);
        let cache = self.cache.get_mut();
        cache.previous = std::mem::take(&mut cache.current);
    }

    /// Splits a blob (processing-pixel linear indices `y * width + x`, its box `x0, y0, x1, y1`)
    /// into road users; `plausible(area, x, y, as_pedestrian)` says whether a part of `area`
    /// processing pixels based at processing pixel `(x, y)` can be one road user, or one
    /// pedestrian (the background model asks its area prior,
    /// [`super::background::AreaPrior::holds_road_user`]). `None` when one box explains
    /// the blob (or none does).
    pub fn split(
        &mut self,
        pixels: &[u32],
        bbox: [u32; 4],
        plausible: &impl Fn(usize, f64, f64, bool) -> bool,
    ) -> Option<Vec<Vec<u32>>> {
        let width = self.proc.0;
        let [bx0, by0, bx1, by1] = bbox;
        let (w, h) = ((bx1 - bx0 + 1) as usize, (by1 - by0 + 1) as usize);
        let mut on = vec![false; w * h];
        for_each_xy(pixels, width, |x, y| {
            on[(y - by0) as usize * w + (x - bx0) as usize] = true;
        });
        let blob = Raster::new(bx0 as i32, by0 as i32, w, h, on);
        let kept = self.explain(&blob, plausible);

        self.current.extend(kept.iter().map(|k| k.0));
        if kept.len() < 2 {
            return None;
        }
        self.parts(&blob, kept, plausible)
    }

    /// Whether a box is worth keeping: its silhouette mostly in the blob, and what it explains
    /// alone a road user's worth of pixels at its base.
    fn worth(
        &self,
        hyp: &Hypothesis,
        fit: &Fit,
        sil: &Silhouette,
        plausible: &impl Fn(usize, f64, f64, bool) -> bool,
    ) -> bool {
        let base = sil.y0 + sil.spans.len() as i32 - 1;
        let base_x = sil.spans.last().map_or(0.0, |&(a, b)| (a + b) as f64 / 2.0);
        let pedestrian = self.is_pedestrian(hyp);
        fit.outside_px <= self.opts.max_outside_fraction * fit.area_px
            && plausible(fit.new_px as usize, base_x, base as f64, pedestrian)
    }

    /// Lazy greedy: adds the best of `queue` (by gain; stale gains are upper bounds, since a
    /// candidate's gain only falls as more of the blob is explained) while each is worth a road
    /// user and a pedestrian's worth of the blob is left unexplained (a car's worth, before,
    /// stopped the search with the second of two pedestrians walking abreast still to find).
    /// Returns what the boxes leave of the blob.
    fn grow(
        &self,
        blob: &Raster,
        kept: &mut Vec<(Hypothesis, Silhouette)>,
        mut queue: BinaryHeap<Ranked>,
        plausible: &impl Fn(usize, f64, f64, bool) -> bool,
    ) -> Raster {
        let mut left = Self::left_without(blob, kept, None);
        let base = (
            blob.x0 as f64 + blob.w as f64 / 2.0,
            (blob.y0 + blob.h as i32 - 1) as f64,
        );
        while kept.len() < self.opts.max_parts
            && (kept.is_empty() || plausible(left.largest_group(), base.0, base.1, true))
        {
            let mut best: Option<(f64, Hypothesis)> = None;
            while let Some(Ranked(_, c)) = queue.pop() {
                let Some(g) = self.score(&c, blob, &left) else {
                    continue;
                };
                if best.as_ref().is_none_or(|b| g > b.0) {
                    if let Some(b) = best.take() {
                        queue.push(Ranked(b.0, b.1));
                    }
                    best = Some((g, c));
                } else {
                    queue.push(Ranked(g, c));
                }
                if queue
                    .peek()
                    .is_none_or(|n| best.as_ref().is_some_and(|b| b.0 >= n.0))
                {
                    break;
                }
            }
            let Some((g, c)) = best else {
                break;
            };
            if g <= 0.0 {
                break;
            }
            let hyp = self.refine(c, blob, &left, g, &[1.0, 0.5, 0.25]);
            let Some(sil) = self.silhouette(&hyp) else {
                break;
            };
            if !self.worth(&hyp, &self.fit(&sil, blob, &left), &sil, plausible) {
                break;
            }
            kept.push((hyp, sil));
            left = Self::left_without(blob, kept, None);
        }
        left
    }

    /// A pedestrian standing beyond the road users already explained: the search stops when what is
    /// left is no pedestrian's worth of pixels at the blob's base, but a pedestrian beyond a nearer
    /// vehicle (its feet hidden by the vehicle's roof in the image) is smaller than a pedestrian
    /// there. When the largest group left is a pedestrian's worth where it stands (at its own
    /// lowest row; `left` is what `kept` leaves of the blob, `group` its largest 4-connected group,
    /// both the caller's), pedestrian boxes standing under that row, and on a grid of its pixels,
    /// are scored against what is left; the best is kept when it is worth a road user
    /// ([`Decomposer::worth`]) and the set then explains the blob better
    /// ([`Decomposer::objective`]); all boxes are then polished together, so that a box that
    /// stretched over the pedestrian gives it up. Without it, the masks test's pedestrian on the
    /// far sidewalk above a car cut by the image's edge (seed 3, first camera, 62 frames) was never
    /// found: the car's part held it. With it (`cargo test --release --test masks separable --
    /// --nocapture`, `ROADTWIN_MASKS_SEED=N` for the others): seed 3's first camera 89.9 -> 93.4 %
    /// found (that pedestrian in 37 of its 62 frames, outlined at IoU 0.66: green clothes on
    /// grass), mean IoU 0.849 -> 0.836 (two queued cars' parts lost 0.05 and 0.02 as the boxes were
    /// polished with the pedestrian's); seed 1 87.3 -> 100 %, seed 4 93.6 -> 95.3 %, seed 6 43.4 ->
    /// 52.8 % (first cameras; the second cameras' recall unchanged); over seeds 1-6 and both
    /// cameras 84.5 -> 87.0 % at mean IoU 0.879 -> 0.875. Adding the pedestrian after the polish
    /// instead kept the other boxes but found it in 12 frames (91.0 %, IoU 0.844). No measurable
    /// cost: the 1080p benchmark at half resolution read 12.5 and 12.7 ms per frame without it,
    /// 11.5 and 12.4 ms with it, alternated.
    fn add_pedestrian_beyond(
        &self,
        blob: &Raster,
        kept: &mut Vec<(Hypothesis, Silhouette)>,
        (left, group): (&Raster, &[usize]),
        plausible: &impl Fn(usize, f64, f64, bool) -> bool,
    ) {
        if kept.is_empty() || kept.len() >= self.opts.max_parts {
            return;
        }
        let Some(ped) = self
            .shapes
            .iter()
            .position(|s| s.2 == RoadUserClass::Pedestrian)
        else {
            return;
        };
        let Some(&low) = group.iter().max_by_key(|&&i| i / left.w) else {
            return;
        };
        let low_r = low / left.w;
        let cols: Vec<usize> = group
            .iter()
            .filter(|&&i| i / left.w == low_r)
            .map(|&i| i % left.w)
            .collect();
        let mid_c = cols.iter().sum::<usize>() as f64 / cols.len() as f64;
        let (gx, gy) = (left.x0 as f64 + mid_c, (left.y0 + low_r as i32) as f64);
        if !plausible(group.len(), gx, gy, true) {
            return;
        }
        let mut on = vec![false; left.on.len()];
        for &i in group {
            on[i] = true;
        }
        let only = Raster::new(left.x0, left.y0, left.w, left.h, on);
        let size = self.shapes[ped].0;
        let mut cands: Vec<Hypothesis> = self
            .candidates(&only, &only)
            .into_iter()
            .filter(|c| c.shape == ped)
            .collect();
        // Standing under the group's lowest row: its feet lie below it, behind the road user
        // that hides them.
        for dy in [1, 3, 6, 10] {
            let (x, y) = (gx.round() as i32, left.y0 + (low_r as i32) + dy);
            if let Some(g) = self.ground_at(x, y) {
                let v = Vector2::new(g[0] - self.camera_xy[0], g[1] - self.camera_xy[1]);
                let n = v.norm();
                if n > 1e-6 {
                    let e = 0.5 * size[0].max(size[1]);
                    cands.push(Hypothesis {
                        centre: [g[0] + v.x / n * e, g[1] + v.y / n * e],
                        heading_rad: self.headings_rad[0],
                        size_m: size,
                        shape: ped,
                    });
                }
            }
        }
        let Some((g, c)) = cands
            .into_iter()
            .filter_map(|c| Some((self.score(&c, blob, left)?, c)))
            .max_by(|a, b| a.0.total_cmp(&b.0))
        else {
            return;
        };
        if g <= 0.0 {
            return;
        }
        let hyp = self.refine(c, blob, left, g, &[0.5, 0.25]);
        let Some(sil) = self.silhouette(&hyp) else {
            return;
        };
        if !self.worth(&hyp, &self.fit(&sil, blob, left), &sil, plausible) {
            return;
        }
        let before = self.objective(blob, kept);
        kept.push((hyp, sil));
        if self.objective(blob, kept) <= before {
            kept.pop();
        }
    }

    /// Each box refined again with the others fixed: a box found first no longer claims what a
    /// later one explains.
    fn polish(&self, blob: &Raster, kept: &mut [(Hypothesis, Silhouette)]) {
        if kept.len() < 2 {
            return;
        }
        for k in 0..kept.len() {
            let others = Self::left_without(blob, kept, Some(k));
            let Some(g) = self.score(&kept[k].0, blob, &others) else {
                continue;
            };
            let hyp = self.refine(kept[k].0, blob, &others, g, &[0.5, 0.25]);
            if let Some(sil) = self.silhouette(&hyp) {
                kept[k] = (hyp, sil);
            }
        }
    }

    /// How well a set of boxes explains the blob: the pixels they cover, less the weighted
    /// pixels of their silhouettes outside it and the cost of their areas.
    fn objective(&self, blob: &Raster, kept: &[(Hypothesis, Silhouette)]) -> f64 {
        let left = Self::left_without(blob, kept, None);
        let covered = (blob.count() - left.count()) as f64;
        kept.iter()
            .map(|(_, sil)| {
                let f = self.fit(sil, blob, blob);
                self.opts.outside_weight * f.outside_px + self.opts.area_cost * f.area_px
            })
            .fold(covered, |j, c| j - c)
    }

    /// The boxes that explain a blob. Last frame's boxes that fall in it are refined first;
    /// when they leave no road user's worth of the blob unexplained, that is the answer.
    /// Otherwise the candidates are scored once, and a greedy search runs from the best box of
    /// each class shape (and from the refined seeds): the first box decides the rest (a truck
    /// box over a bus and the car before it would leave the car nothing to explain), so the
    /// search keeps the set that explains the blob best ([`Decomposer::objective`]).
    fn explain(
        &self,
        blob: &Raster,
        plausible: &impl Fn(usize, f64, f64, bool) -> bool,
    ) -> Vec<(Hypothesis, Silhouette)> {
        // Last frame's boxes whose silhouettes lie mostly in this blob, best first.
        let mut seeds: Vec<(f64, Hypothesis)> = self
            .previous
            .iter()
            .filter_map(|p| {
                let f = self.with_silhouette(p, |sil| self.fit(sil, blob, blob))?;
                (f.new_px >= 0.5 * f.area_px).then(|| (self.gain(&f), *p))
            })
            .collect();
        seeds.sort_by(|a, b| b.0.total_cmp(&a.0));
        let mut seeded: Vec<(Hypothesis, Silhouette)> = Vec::new();
        for (_, seed) in seeds {
            if seeded.len() >= self.opts.max_parts {
                break;
            }
            let left = Self::left_without(blob, &seeded, None);
            let Some(g) = self.score(&seed, blob, &left) else {
                continue;
            };
            let hyp = self.refine(seed, blob, &left, g, &[0.5, 0.25]);
            let Some(sil) = self.silhouette(&hyp) else {
                continue;
            };
            let fit = self.fit(&sil, blob, &left);
            if self.gain(&fit) > 0.0 && self.worth(&hyp, &fit, &sil, plausible) {
                seeded.push((hyp, sil));
            }
        }
        let base = (
            blob.x0 as f64 + blob.w as f64 / 2.0,
            (blob.y0 + blob.h as i32 - 1) as f64,
        );
        if !seeded.is_empty() {
            let left = Self::left_without(blob, &seeded, None);
            let group = left.largest_group_pixels();
            if !plausible(group.len(), base.0, base.1, true) {
                self.add_pedestrian_beyond(blob, &mut seeded, (&left, &group), plausible);
                self.polish(blob, &mut seeded);
                return seeded;
            }
        }
        let scored: Vec<Ranked> = self
            .candidates(blob, blob)
            .into_iter()
            .filter_map(|c| Some(Ranked(self.score(&c, blob, blob)?, c)))
            .collect();
        let mut starts: Vec<Vec<(Hypothesis, Silhouette)>> = Vec::new();
        if !seeded.is_empty() {
            starts.push(seeded);
        }
        // The best first box of each class shape, the most promising few.
        let mut firsts: Vec<(f64, Hypothesis)> = self
            .shapes
            .iter()
            .enumerate()
            .filter_map(|(shape, _)| {
                scored
                    .iter()
                    .filter(|q| q.1.shape == shape)
                    .max_by(|a, b| a.0.total_cmp(&b.0))
                    .map(|q| (q.0, q.1))
            })
            .filter(|f| f.0 > 0.0)
            .collect();
        firsts.sort_by(|a, b| b.0.total_cmp(&a.0));
        firsts.truncate(self.opts.beams);
        for (g, c) in firsts {
            let hyp = self.refine(c, blob, blob, g, &[1.0, 0.5, 0.25]);
            let Some(sil) = self.silhouette(&hyp) else {
                continue;
            };
            if self.worth(&hyp, &self.fit(&sil, blob, blob), &sil, plausible) {
                starts.push(vec![(hyp, sil)]);
            }
        }
        let mut best: Option<(f64, Vec<(Hypothesis, Silhouette)>)> = None;
        let queue = BinaryHeap::from(scored);
        for mut kept in starts {
            let left = self.grow(blob, &mut kept, queue.clone(), plausible);
            let group = left.largest_group_pixels();
            self.add_pedestrian_beyond(blob, &mut kept, (&left, &group), plausible);
            self.polish(blob, &mut kept);
            let j = self.objective(blob, &kept);
            if best.as_ref().is_none_or(|b| j > b.0) {
                best = Some((j, kept));
            }
        }
        best.map(|b| b.1).unwrap_or_default()
    }

    /// The blob's pixels split among the boxes (nearest first), weak parts given back.
    fn parts(
        &self,
        blob: &Raster,
        mut kept: Vec<(Hypothesis, Silhouette)>,
        plausible: &impl Fn(usize, f64, f64, bool) -> bool,
    ) -> Option<Vec<Vec<u32>>> {
        let width = self.proc.0;
        let (bx0, by0, w) = (blob.x0 as u32, blob.y0 as u32, blob.w);
        // Nearest first: a pixel goes to the nearest box whose silhouette holds it.
        let range = |hyp: &Hypothesis| {
            (hyp.centre[0] - self.camera_xy[0]).hypot(hyp.centre[1] - self.camera_xy[1])
        };
        kept.sort_by(|a, b| range(&a.0).total_cmp(&range(&b.0)));
        let in_frame_px: Vec<f64> = kept.iter().map(|(_, sil)| self.in_frame(sil)).collect();
        // Pixels go by the road users' shapes, not their boxes: the box over a car's cabin
        // holds pixels of the bus behind it. A box scored by its shape has it already; a car's
        // goes by its shape at no more than its class's nominal length and height
        // ([`Self::nominal_at_most`]).
        let shaped: Vec<(Hypothesis, Silhouette)> = kept
            .iter()
            .map(|(h, sil)| {
                let car = self.shapes[h.shape].2 == RoadUserClass::Car;
                let nominal = self.nominal_at_most(h);
                let shape = if car && nominal != *h {
                    self.shape_silhouette(&nominal)
                } else if self.scored_by_shape(h) {
                    None
                } else {
                    self.shape_silhouette(h)
                };
                (*h, shape.unwrap_or_else(|| sil.clone()))
            })
            .collect();
        let shaped_in_frame_px: Vec<f64> = shaped.iter().map(|(_, s)| self.in_frame(s)).collect();
        let mut alive: Vec<bool> = vec![true; kept.len()];
        // `set_colours` keeps a frame only with the colour boundaries on.
        let shapes: Vec<&Silhouette> = shaped.iter().map(|(_, s)| s).collect();
        let colour_params = ColourParams {
            // Full-resolution pixels per processing pixel, squared for areas.
            reach_px: (COLOUR_REACH_FULL_PX / self.scale).round() as i32,
            min_own_px: COLOUR_MIN_OWN_FULL_PX / (self.scale * self.scale),
            ..ColourParams::default()
        };
        loop {
            let (mut owner, held) = self.assign(blob, &shaped, &alive);
            if !self.colours.is_empty() {
                let frame = (self.colours.as_slice(), self.proc.0 as usize);
                colour_boundaries(frame, blob, &shapes, &alive, &mut owner, &colour_params);
            }
            let parts_of = |owner: &[u32]| {
                let mut parts: Vec<Vec<u32>> = vec![Vec::new(); kept.len()];
                for (i, &o) in owner.iter().enumerate() {
                    if o != u32::MAX {
                        let (c, r) = (i % w, i / w);
                        parts[o as usize].push((by0 + r as u32) * width + bx0 + c as u32);
                    }
                }
                parts
            };
            let parts = parts_of(&owner);
            // The smallest weak part goes back to its neighbours: too few pixels for one road
            // user at its base (the calibration's area prior), or a sliver of its box (under
            // [`MIN_PART_OF_SILHOUETTE`] of its silhouette in the frame: the corners of a car
            // turning between the road's directions that a second box picked up).
            let weak = (0..kept.len())
                .filter(|&k| alive[k])
                .filter(|&k| {
                    let p = &parts[k];
                    if p.is_empty() {
                        return true;
                    }
                    let ymax = p.iter().map(|&q| q / width).max().unwrap_or(0);
                    let base: Vec<f64> = p
                        .iter()
                        .filter(|&&q| q / width == ymax)
                        .map(|&q| (q % width) as f64)
                        .collect();
                    let bx = base.iter().sum::<f64>() / base.len().max(1) as f64;
                    let pedestrian = self.is_pedestrian(&kept[k].0);
                    // A pedestrian's part must show pixels no other road user's shape holds.
                    let own_short = pedestrian && {
                        let own = p
                            .iter()
                            .filter(|&&q| {
                                let (x, y) = ((q % width) as i32, (q / width) as i32);
                                !(0..kept.len())
                                    .any(|o| o != k && alive[o] && shaped[o].1.contains(x, y))
                            })
                            .count();
                        (own as f64) < MIN_PEDESTRIAN_OWN * shaped_in_frame_px[k]
                    };
                    !plausible(p.len(), bx, ymax as f64, pedestrian)
                        || (p.len() as f64) < MIN_PART_OF_SILHOUETTE * in_frame_px[k]
                        || own_short
                })
                .min_by_key(|&k| parts[k].len());
            match weak {
                Some(k) => {
                    alive[k] = false;
                    if alive.iter().filter(|&&a| a).count() < 2 {
                        return None;
                    }
                }
                None => {
                    let pedestrian: Vec<bool> =
                        kept.iter().map(|(h, _)| self.is_pedestrian(h)).collect();
                    let frame = (self.proc.0 as i32, self.proc.1 as i32);
                    let cut_road_user = |n: usize, x: f64, y: f64| {
                        plausible((n as f64 * CUT_GROUP_AREA_SCALE) as usize, x, y, true)
                    };
                    let parts = if unglue_cut_groups(
                        &mut owner,
                        blob,
                        frame,
                        (&held, &pedestrian),
                        cut_road_user,
                    ) {
                        parts_of(&owner)
                    } else {
                        parts
                    };
                    let mut out: Vec<Vec<u32>> =
                        parts.into_iter().filter(|p| !p.is_empty()).collect();
                    for p in &mut out {
                        p.sort_unstable();
                    }
                    return (out.len() >= 2).then_some(out);
                }
            }
        }
    }

    /// Each blob pixel's part (index into `kept`): the first live silhouette holding it, else
    /// the geodesically nearest part; and whether a live silhouette holds it.
    fn assign(
        &self,
        blob: &Raster,
        kept: &[(Hypothesis, Silhouette)],
        alive: &[bool],
    ) -> (Vec<u32>, Vec<bool>) {
        let (w, h) = (blob.w, blob.h);
        let mut owner = vec![u32::MAX; w * h];
        let mut held = vec![false; w * h];
        let mut queue = VecDeque::new();
        for r in 0..h {
            for c in 0..w {
                let i = r * w + c;
                if !blob.on[i] {
                    continue;
                }
                let (x, y) = (blob.x0 + c as i32, blob.y0 + r as i32);
                if let Some(k) = (0..kept.len()).find(|&k| alive[k] && kept[k].1.contains(x, y)) {
                    owner[i] = k as u32;
                    held[i] = true;
                    queue.push_back(i);
                }
            }
        }
        while let Some(i) = queue.pop_front() {
            let (r, c) = ((i / w) as i64, (i % w) as i64);
            for (dr, dc) in [
                (-1, 0),
                (1, 0),
                (0, -1),
                (0, 1),
                (-1, -1),
                (-1, 1),
                (1, -1),
                (1, 1),
            ] {
                let (rr, cc) = (r + dr, c + dc);
                if rr < 0 || cc < 0 || rr >= h as i64 || cc >= w as i64 {
                    continue;
                }
                let j = rr as usize * w + cc as usize;
                if blob.on[j] && owner[j] == u32::MAX {
                    owner[j] = owner[i];
                    queue.push_back(j);
                }
            }
        }
        (owner, held)
    }
}

/// A group of blob pixels that no road user's shape holds, joined to the image's edge, is taken
/// for a road user cut by the edge when this many times its pixels would be a pedestrian's worth
/// where it stands (the area prior's rule: so at least 0.32 of the smallest road user's
/// silhouette there); [`unglue_cut_groups`]. Over the masks test's seeds 1-6 (both cameras) only
/// seed 3's first camera changed: 93.4 % of its road users found without the rule, 94.8 % at 1,
/// 95.3 % at 2.5.
const CUT_GROUP_AREA_SCALE: f64 = 2.5;

/// Leaves out of pedestrians' parts the groups of a split blob's pixels that no road user's
/// shape holds (`held`), that join the image's edge (a frame of `frame` processing pixels) and
/// that `cut_road_user(pixels, base_x, base_y)` takes for a road user cut by that edge: each
/// pixel's part is `owner` (index into `pedestrian`, which says whether that part is a
/// pedestrian's; `u32::MAX` for none), raster order over `blob`. Returns whether any left.
///
/// Such a road user has no box (its box would lie mostly beyond the edge, and what it shows is
/// no road user's worth), so its pixels went to the nearest part, and beside a pedestrian that
/// made the pedestrian's part twice its size: the masks test's pedestrian on the far sidewalk
/// beside a vehicle cut by the image's edge (seed 3, first camera), outlined at IoU under 0.5
/// in 25 of its 62 frames (found in 57 with this, from 37). The pixels go to no part: made parts
/// of their own, the box stage boxed them metres off, and the six eval scenes' tracks
/// (`tools/eval_scenes.sh`) had 1114 more false positives (mean MOTA 45.3 -> 35.9 %); left out
/// of vehicles' parts too, 41.9 %; left out of pedestrians' parts alone (this), 44.7 %, within
/// what any change of the masks moves them. The background model still keeps them out of what
/// it learns ([`super::background::BackgroundModel`]).
fn unglue_cut_groups(
    owner: &mut [u32],
    blob: &Raster,
    (fw, fh): (i32, i32),
    (held, pedestrian): (&[bool], &[bool]),
    cut_road_user: impl Fn(usize, f64, f64) -> bool,
) -> bool {
    let w = blob.w;
    let free: Vec<bool> = (0..owner.len())
        .map(|i| owner[i] != u32::MAX && !held[i])
        .collect();
    let mut cut: Vec<usize> = Vec::new();
    Raster::new(blob.x0, blob.y0, w, blob.h, free).for_each_group(|group| {
        let xy = |i: usize| (blob.x0 + (i % w) as i32, blob.y0 + (i / w) as i32);
        let edge = group.iter().any(|&i| {
            let (x, y) = xy(i);
            x == 0 || y == 0 || x == fw - 1 || y == fh - 1
        });
        if !edge {
            return;
        }
        let low = group.iter().map(|&i| i / w).max().unwrap_or(0);
        let cols: Vec<usize> = group
            .iter()
            .filter(|&&i| i / w == low)
            .map(|&i| i % w)
            .collect();
        let base_x = blob.x0 as f64 + cols.iter().sum::<usize>() as f64 / cols.len() as f64;
        let base_y = (blob.y0 + low as i32) as f64;
        if cut_road_user(group.len(), base_x, base_y) {
            cut.extend_from_slice(group);
        }
    });
    let mut left_out = false;
    for i in cut {
        if pedestrian.get(owner[i] as usize).copied().unwrap_or(false) {
            owner[i] = u32::MAX;
            left_out = true;
        }
    }
    left_out
}

/// How far a pixel may move to a part by its colour: within this many full-resolution pixels
/// of that part's shape ([`colour_boundaries`]).
const COLOUR_REACH_FULL_PX: f64 = 12.0;

/// A part needs this many pixels of its own (full-resolution pixels) for a colour model.
const COLOUR_MIN_OWN_FULL_PX: f64 = 80.0;

/// Settings of [`colour_boundaries`].
#[derive(Clone, Copy, Debug, PartialEq)]
struct ColourParams {
    /// Bits kept of each of B, G, R: a histogram of `2^(3 bits)` bins.
    bits: u32,
    /// Weight of a uniform colour in each part's model: a colour that neither part shows is
    /// equally likely under both, so it moves nothing (Laplace counts instead gave a small part
    /// every colour it had not seen).
    uniform_weight: f64,
    /// A pixel moves to a nearer part when that part's model makes its colour this many times
    /// likelier than its own part's does ...
    margin: f64,
    /// ... and to a farther part (which the nearer one hides) only at this many times.
    margin_farther: f64,
    /// A pixel moves to a part only within this many processing pixels of that part's shape.
    reach_px: i32,
    /// Pixels of its own a part needs (processing pixels) to have a model.
    min_own_px: f64,
    /// At most this many sweeps over the blob's boundaries between parts.
    rounds: usize,
}

impl Default for ColourParams {
    fn default() -> Self {
        ColourParams {
            bits: 3,
            uniform_weight: 0.1,
            margin: 2.0,
            margin_farther: 8.0,
            reach_px: 6,
            min_own_px: 20.0,
            rounds: 30,
        }
    }
}

/// The pixels between a blob's parts decided again by their colours: each part's colours are
/// a histogram of the pixels that only its shape holds (the ones geometry gives it for
/// certain); a pixel that two parts' shapes hold, then in sweeps every pixel on the boundary
/// between two parts, moves to the other part when that part's histogram makes its colour
/// `margin` times likelier (`margin_farther` toward the farther of the two: the nearer road
/// user hides it), within `reach_px` of the other part's shape. A region competition (Zhu &
/// Yuille 1996) with the colour models held fixed. `frame` is the processing frame (packed BGR
/// and its width), `shapes` the parts' silhouettes nearest first, `owner` each blob pixel's part
/// (index into `shapes`; `u32::MAX` none), as [`Decomposer::assign`] gives it.
///
/// Geometry alone draws the boundary between a queued car and the road user behind it where
/// their class shapes meet, and a shape that is too large takes pixels of its neighbour. Colour
/// tells them apart where they differ and moves nothing where they do not (two grey cars).
/// On by default: over seeds 1-6 and both cameras of the masks test, 87.04 % found at mean IoU
/// 0.875 -> 87.21 % at 0.884; over the twelve eval scenes mean MOTA 43.1 -> 42.6 %, within
/// their spread. `--no-colour-boundaries` turns it off.
fn colour_boundaries(
    (colours, width): (&[u8], usize),
    blob: &Raster,
    shapes: &[&Silhouette],
    alive: &[bool],
    owner: &mut [u32],
    c: &ColourParams,
) {
    let n = shapes.len();
    if !(2..=64).contains(&n) || colours.len() < 3 * width {
        return;
    }
    let bins = 1usize << (3 * c.bits);
    let bin_of = |x: i32, y: i32| {
        let i = 3 * (y as usize * width + x as usize);
        let q = |v: u8| (v >> (8 - c.bits)) as usize;
        (q(colours[i]) << (2 * c.bits)) | (q(colours[i + 1]) << c.bits) | q(colours[i + 2])
    };
    let xy = |i: usize| (blob.x0 + (i % blob.w) as i32, blob.y0 + (i / blob.w) as i32);
    let mut hist = vec![0f64; n * bins];
    let mut own = vec![0f64; n];
    let mut contested: Vec<(usize, u64)> = Vec::new();
    for i in (0..blob.on.len()).filter(|&i| blob.on[i]) {
        let (x, y) = xy(i);
        let holders = (0..n)
            .filter(|&k| alive[k] && shapes[k].contains(x, y))
            .fold(0u64, |m, k| m | 1 << k);
        match holders.count_ones() {
            0 => {}
            1 => {
                let k = holders.trailing_zeros() as usize;
                hist[k * bins + bin_of(x, y)] += 1.0;
                own[k] += 1.0;
            }
            _ => contested.push((i, holders)),
        }
    }
    let modelled = |k: usize| k < n && alive[k] && own[k] >= c.min_own_px;
    let likelihood = |k: usize, b: usize| {
        (1.0 - c.uniform_weight) * hist[k * bins + b] / own[k] + c.uniform_weight / bins as f64
    };
    // Whether a pixel of colour bin `b` owned by `cur` goes to `k` (parts are nearest first).
    let moves = |cur: usize, k: usize, b: usize| {
        let m = if k > cur { c.margin_farther } else { c.margin };
        likelihood(k, b) > m * likelihood(cur, b)
    };
    for (i, holders) in contested {
        let cur = owner[i] as usize;
        if !modelled(cur) {
            continue;
        }
        let (x, y) = xy(i);
        let b = bin_of(x, y);
        let best = (0..n)
            .filter(|&k| k != cur && holders & (1 << k) != 0 && modelled(k))
            .max_by(|&p, &q| likelihood(p, b).total_cmp(&likelihood(q, b)));
        if let Some(k) = best.filter(|&k| moves(cur, k, b)) {
            owner[i] = k as u32;
        }
    }
    let (w, h) = (blob.w as i64, blob.h as i64);
    for _ in 0..c.rounds {
        let before = owner.to_vec();
        let mut changed = false;
        for i in (0..blob.on.len()).filter(|&i| blob.on[i]) {
            let cur = before[i] as usize;
            if !modelled(cur) {
                continue;
            }
            let (r, col) = ((i / blob.w) as i64, (i % blob.w) as i64);
            let (x, y) = xy(i);
            let b = bin_of(x, y);
            let mut best: Option<usize> = None;
            for (dr, dc) in [(-1, 0), (1, 0), (0, -1), (0, 1)] {
                let (rr, cc) = (r + dr, col + dc);
                if rr < 0 || cc < 0 || rr >= h || cc >= w {
                    continue;
                }
                let j = (rr * w + cc) as usize;
                let k = before[j] as usize;
                if !blob.on[j] || k == cur || !modelled(k) {
                    continue;
                }
                if !shapes[k].contains_within(x, y, c.reach_px) {
                    continue;
                }
                if best.is_none_or(|q| likelihood(k, b) > likelihood(q, b)) {
                    best = Some(k);
                }
            }
            if let Some(k) = best.filter(|&k| moves(cur, k, b)) {
                owner[i] = k as u32;
                changed = true;
            }
        }
        if !changed {
            break;
        }
    }
}

/// `x.ceil() as i32` without a call: the default x86-64 target has no rounding instruction, so
/// `f64::ceil` is a call into libm, and the silhouettes' rows took two per row
/// (`perf record` on `roadtwin masks`: `floor` and `ceil` 1.9 % of the run).
#[inline]
fn ceil_px(x: f64) -> i32 {
    let i = x as i64;
    let i = if (i as f64) < x {
        i.saturating_add(1)
    } else {
        i
    };
    i.clamp(i32::MIN as i64, i32::MAX as i64) as i32
}

/// `x.floor() as i32` without a call (see [`ceil_px`]).
#[inline]
fn floor_px(x: f64) -> i32 {
    let i = x as i64;
    let i = if (i as f64) > x {
        i.saturating_sub(1)
    } else {
        i
    };
    i.clamp(i32::MIN as i64, i32::MAX as i64) as i32
}

/// A candidate box ranked by its gain (a stale one: an upper bound).
#[derive(Clone, Copy, Debug)]
struct Ranked(f64, Hypothesis);

impl PartialEq for Ranked {
    fn eq(&self, other: &Self) -> bool {
        self.0.total_cmp(&other.0).is_eq()
    }
}

impl Eq for Ranked {}

impl PartialOrd for Ranked {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}

impl Ord for Ranked {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        self.0.total_cmp(&other.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A blob cut by the frame's right edge when the frame is `frame_w` wide: 12 x 8 pixels, all
    /// first given to part 0; its shape holds the 4 columns on the left.
    fn glued(frame_w: i32) -> (Raster, Vec<u32>, Vec<bool>) {
        let (w, h) = (12, 8);
        let blob = Raster::new(frame_w - w as i32, 10, w, h, vec![true; w * h]);
        let held = (0..w * h).map(|i| i % w < 4).collect();
        (blob, vec![0; w * h], held)
    }

    #[test]
    fn a_road_user_cut_by_the_edge_leaves_the_pedestrian_part_it_was_glued_to() {
        let (blob, mut owner, held) = glued(100);
        let asked = std::cell::Cell::new(None);
        let cut = |n: usize, x: f64, y: f64| {
            asked.set(Some((n, x, y)));
            true
        };
        assert!(unglue_cut_groups(
            &mut owner,
            &blob,
            (100, 60),
            (&held, &[true]),
            cut
        ));
        // The group: 8 columns by 8 rows, based on its lowest row's middle.
        assert_eq!(asked.get(), Some((64, 88.0 + 7.5, 17.0)));
        for (i, &o) in owner.iter().enumerate() {
            assert_eq!(o == u32::MAX, !held[i], "pixel {i}");
        }
    }

    #[test]
    fn groups_off_the_edge_too_small_or_in_a_vehicles_part_stay() {
        let (blob, mut owner, held) = glued(100);
        let before = owner.clone();
        // The frame reaching beyond the blob; a group too small for a cut road user; a vehicle's.
        for (frame, min_px, pedestrian) in [
            ((140, 60), 0, true),
            ((100, 60), 65, true),
            ((100, 60), 0, false),
        ] {
            let cut = |n: usize, _: f64, _: f64| n >= min_px;
            assert!(!unglue_cut_groups(
                &mut owner,
                &blob,
                frame,
                (&held, &[pedestrian]),
                cut
            ));
        }
        assert_eq!(owner, before);
    }

    #[test]
    fn pixel_rounding_is_ceil_and_floor() {
        for x in [
            -3.5,
            -3.0,
            -0.2,
            -0.0,
            0.0,
            0.7,
            2.0,
            2.000001,
            1e12,
            -1e12,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
        ] {
            assert_eq!(ceil_px(x), x.ceil() as i32, "ceil {x}");
            assert_eq!(floor_px(x), x.floor() as i32, "floor {x}");
        }
    }

    #[test]
    fn silhouette_spans_cover_a_square() {
        let s = Silhouette {
            y0: 2,
            spans: vec![(1, 3), (1, 3)],
        };
        assert!(s.contains(2, 3) && !s.contains(0, 2) && !s.contains(2, 4));
    }

    #[test]
    fn merged_silhouettes_span_both_row_by_row() {
        // A cabin (rows 0-1) on a body (rows 3-4, wider), a gap row between, and the body's
        // first row narrower than a pixel.
        let mut body = Silhouette {
            y0: 3,
            spans: vec![(5, 4), (0, 9)],
        };
        let cabin = Silhouette {
            y0: 0,
            spans: vec![(3, 6), (2, 7)],
        };
        body.merge(&cabin);
        assert_eq!(body.y0, 0);
        assert_eq!(body.spans, vec![(3, 6), (2, 7), (1, 0), (5, 4), (0, 9)]);
        let mut wide = Silhouette {
            y0: 1,
            spans: vec![(0, 9)],
        };
        wide.merge(&cabin);
        assert_eq!((wide.y0, wide.spans), (0, vec![(3, 6), (0, 9)]));
    }

    /// A blob `w` x 6 pixels wide, every pixel on, its frame coloured by column (packed BGR).
    fn coloured_blob(w: usize, colour_of: impl Fn(usize) -> [u8; 3]) -> (Raster, Vec<u8>) {
        let h = 6;
        let blob = Raster::new(0, 0, w, h, vec![true; w * h]);
        let frame = (0..w * h).flat_map(|i| colour_of(i % w)).collect();
        (blob, frame)
    }

    fn columns(a: i32, b: i32) -> Silhouette {
        Silhouette {
            y0: 0,
            spans: vec![(a, b); 6],
        }
    }

    /// Each pixel's part by column: the first of `shapes` (nearest first) holding it.
    fn geometric_owner(blob: &Raster, shapes: &[&Silhouette]) -> Vec<u32> {
        (0..blob.on.len())
            .map(|i| {
                let (x, y) = ((i % blob.w) as i32, (i / blob.w) as i32);
                shapes.iter().position(|s| s.contains(x, y)).unwrap() as u32
            })
            .collect()
    }

    /// [`colour_boundaries`] over two live parts whose shapes span columns `spans` (nearest
    /// first), from the parts their shapes give.
    fn recoloured(
        blob: &Raster,
        frame: &[u8],
        spans: [(i32, i32); 2],
        params: ColourParams,
    ) -> Vec<u32> {
        let (near, far) = (
            columns(spans[0].0, spans[0].1),
            columns(spans[1].0, spans[1].1),
        );
        let shapes = [&near, &far];
        let mut owner = geometric_owner(blob, &shapes);
        let frame_w = blob.w;
        colour_boundaries(
            (frame, frame_w),
            blob,
            &shapes,
            &[true, true],
            &mut owner,
            &params,
        );
        owner
    }

    fn owners_of_row(owner: &[u32], w: usize) -> Vec<u32> {
        owner[..w].to_vec()
    }

    const BLUE: [u8; 3] = [200, 60, 40];
    const CREAM: [u8; 3] = [180, 220, 240];

    #[test]
    fn colour_gives_back_what_a_nearer_shape_overreaches() {
        // The near road user (blue) shows in columns 0-9, its shape reaches to 14; the far one
        // (cream) shows in 10-24, its shape from 10 on.
        let (blob, frame) = coloured_blob(25, |c| if c < 10 { BLUE } else { CREAM });
        let owner = recoloured(&blob, &frame, [(0, 14), (10, 24)], ColourParams::default());
        let want: Vec<u32> = (0..25).map(|c| u32::from(c >= 10)).collect();
        for r in 0..6 {
            assert_eq!(owners_of_row(&owner[r * 25..], 25), want, "row {r}");
        }
    }

    #[test]
    fn colour_moves_nothing_between_parts_of_one_colour() {
        // Two grey road users: the boundary stays where the shapes put it, also with the
        // frame's noise.
        let (blob, frame) = coloured_blob(25, |c| {
            let v = 120 + (c * 7 % 5) as u8;
            [v, v, v + 1]
        });
        let (near, far) = (columns(0, 14), columns(10, 24));
        let before = geometric_owner(&blob, &[&near, &far]);
        let owner = recoloured(&blob, &frame, [(0, 14), (10, 24)], ColourParams::default());
        assert_eq!(owner, before);
    }

    #[test]
    fn colour_moves_pixels_only_within_reach_of_their_new_parts_shape() {
        // The near part's shape ends at column 9; the far part's own pixels, columns 10-29,
        // are blue in 10-14 like the near part. Toward the nearer part at the near margin:
        // all five columns within 6 pixels of its shape, two within 2.
        let (blob, frame) = coloured_blob(30, |c| if c < 15 { BLUE } else { CREAM });
        for (reach_px, last_moved) in [(6, 14), (2, 11)] {
            let params = ColourParams {
                reach_px,
                ..ColourParams::default()
            };
            let owner = recoloured(&blob, &frame, [(0, 9), (10, 29)], params);
            let want: Vec<u32> = (0..30).map(|c| u32::from(c > last_moved)).collect();
            assert_eq!(owners_of_row(&owner, 30), want, "reach {reach_px}");
        }
    }

    #[test]
    fn silhouette_within_a_distance() {
        let s = Silhouette {
            y0: 5,
            spans: vec![(10, 12), (1, 0), (10, 12)],
        };
        assert!(s.contains_within(14, 5, 2) && !s.contains_within(15, 5, 2));
        assert!(s.contains_within(11, 3, 2) && !s.contains_within(11, 2, 2));
        assert!(!s.contains_within(11, 6, 0) && s.contains_within(11, 6, 1));
    }
}
