//! The box stage: per road-user instance, a 3D box from its mask and the
//! camera's calibration, rectified and lifted to the world.
//!
//! 1. **Silhouette hull**: the convex hull of the mask's outline, each outline pixel taken as a
//!    square of half-size 0.25 px about its centre (the hull of pixel centres lies inside the
//!    true outline by 0 to 0.7 px along its normal, the hull of whole pixel squares outside by
//!    the complement; the quarter-pixel squares split the difference), undistorted to ideal
//!    pixels. Vertices where the silhouette was cut ([`silhouette`]: on the image border, or
//!    next to the mask of a nearer road user outside the hull) are marked hidden: a tangent line
//!    through one is one-sided (the box must reach it and may pass it), and the size prior
//!    decides what the hidden part does not show. The paper assumes whole silhouettes; a partly
//!    hidden one taken whole reads its cut edge as the road user's end and, when the bottom is
//!    cut, the box lands metres away along the view.
//! 2. **Construction** ([`crate::geometry::box3d`]): the box of the road user's heading (its
//!    track's, else the calibration's traffic direction) fitted to the six tangent lines. Without
//!    a track heading, if the outline does not match the silhouette (a turning road user),
//!    headings are searched.
//! 3. **Class**: the instance's, or from the measured size ([`class_from_size`]). **Body type**:
//!    while the road user's belief over its class's types (`crate::bodies::BodyBelief`, its
//!    track's, else the catalogue's prior) is open, every type is fitted to a whole silhouette
//!    (warm, from the first) and the most probable kept, with each type's log-likelihood
//!    ([`body_log_likelihood`]) for the track to update its belief; once settled, only that
//!    type is fitted. A partly hidden silhouette is fitted as the most likely type.
//! 4. **Rectification** by the class's scales (Table 1 defaults).
//! 5. **Lifting**: the footprint in the calibration's frame, its corners on the ground plane,
//!    the world offset added back. The bottom is taken horizontal at the plane's height under the
//!    first ground point, then under the fitted centre (a tilt of a few per cent moves the corners
//!    by millimetres).
//! 6. **Flags** instead of silent measurements: the mask touches the image border, touches the
//!    mask of a road user nearer the camera or is a blob the mask source could not split
//!    (occlusion), or no box explains the silhouette well.

use crate::bodies::{catalogue, BodyBelief, MAX_ENTRIES};
use crate::calibration::Calibration;
use crate::domain::RoadUserClass;
use crate::geometry::box3d::{
    construct_box, construct_box_any_heading, fit_box, outline_distance_px, rectify, BoxError,
    BoxFit, BoxModel, GroundBox, RectifyScales, Silhouette, SizePrior,
};
use crate::geometry::polygon::{convex_hull, convex_hull_sorted};
use crate::masks::{Instance, Provenance};
use nalgebra::{Matrix4, Vector2};

pub mod scenery;
pub mod truth;

pub use scenery::Scenery;

/// The height of the ground under a road user (world CRS).
#[derive(Clone, Copy)]
pub enum GroundHeight<'a> {
    /// The calibration's ground plane.
    Plane,
    /// A known height (a measured ground point, or the truth in tests).
    Fixed(f64),
    /// A height field (the static stage's ground model) at world (x, y); the plane where it
    /// answers `None`.
    Field(&'a dyn Fn(f64, f64) -> Option<f64>),
}

/// Table 1 of Lu & Dai (2023): (width `s_x`, length `s_y`) per class.
pub fn table1_scales(class: RoadUserClass) -> RectifyScales {
    let (width, length) = match class {
        RoadUserClass::Car => (1.05, 1.15),
        RoadUserClass::Bus | RoadUserClass::Truck => (1.05, 1.08),
        RoadUserClass::Pedestrian => (1.20, 1.20),
        RoadUserClass::Bicyclist | RoadUserClass::Motorcyclist => (1.20, 1.10),
    };
    RectifyScales { width, length }
}

/// A box fitted at the traffic heading (no track heading given) whose size is further than
/// this from its class's size prior (RMS of the length, width and height differences in their
/// sigmas, [`crate::geometry::box3d::BoxFit::prior_rms`]) has its heading searched, for a road
/// user with a length axis (a vehicle, a two-wheeler) of a class its mask source gave: at the
/// traffic heading, the tangent lines of a vehicle crossing it can be met by a box of the wrong
/// size at the wrong place. 1 sigma (from 1.5): tracking test speeds 0.564 -> 0.506 km/h on
/// seeds 1-3, 0.646 -> 0.601 km/h on held-out seeds 4-6.
pub const SEARCH_MIN_SIZE_MISFIT: f64 = 1.0;

/// [`SEARCH_MIN_SIZE_MISFIT`] for a road user without a length axis (a pedestrian: its
/// heading moves its footprint little), and for a class the box stage took from the box's own
/// size (unknown-class masks, the background model's), which is no independent evidence that
/// the size is wrong. 1.5 sigma: from 1 sigma the end-to-end test's HOTA went 62.0 -> 61.6 %.
pub const SEARCH_MIN_SIZE_MISFIT_WEAK: f64 = 1.5;

/// Starting sizes (length, width, height) of the fit: a pedestrian, a two-wheeler, a car, a bus.
pub const TEMPLATES: [[f64; 3]; 4] = [
    [0.6, 0.6, 1.7],
    [1.8, 0.7, 1.7],
    [4.5, 1.8, 1.5],
    [12.0, 2.5, 3.2],
];

/// The default rectification scales for the class shape models: fitted by least squares
/// ([`truth::fit_scales`], what `roadtwin fit-scales` runs) on the simulator's seed-1 scenes of
/// both presets (`cargo test --release --test boxes -- --nocapture` prints the fit and checks
/// these against it). They correct what the coarse shape models leave (rounded ends, tapering
/// cabins, a walking person's arms). Bicyclists, too rare there, take the motorcyclists'. On a
/// real site, fit its own with `roadtwin fit-scales`. Table 1's values ([`table1_scales`]) are
/// for the paper's construction (plain cuboids, [`BoxOptions::paper`]): with the shape models
/// they over-correct (cars 12 % too wide).
pub fn default_scales(class: RoadUserClass) -> RectifyScales {
    let (length, width) = match class {
        RoadUserClass::Car => (1.119, 0.952),
        RoadUserClass::Bus => (1.045, 1.024),
        RoadUserClass::Truck => (1.054, 0.990),
        RoadUserClass::Pedestrian => (1.054, 1.375),
        RoadUserClass::Bicyclist | RoadUserClass::Motorcyclist => (1.147, 0.945),
    };
    RectifyScales { width, length }
}

/// One body type the box stage fits: its name, its prior log-probability among its class's
/// types and its model.
#[derive(Clone, Debug, PartialEq)]
pub struct BodyModel {
    /// The body type (`crate::bodies::BodyEntry::name`).
    pub name: &'static str,
    /// Log of its prior probability.
    pub log_weight: f64,
    /// What is fitted.
    pub model: BoxModel,
}

/// Settings of the box stage.
#[derive(Clone, Debug)]
pub struct BoxOptions {
    /// Rectification scales per class, in [`RoadUserClass::ALL`] order, for all its body types:
    /// they correct what the construction loses on every body of the class (each car type's box
    /// comes out 9-12 % short without them, `tests/boxes.rs` other_bodies).
    pub scales: [RectifyScales; 6],
    /// What is fitted per class, in [`RoadUserClass::ALL`] order: its body types (shape inside
    /// the box, size prior, starting sizes), the first the class's default; a road user's
    /// type is chosen among them ([`BodyBelief`]).
    pub bodies: [Vec<BodyModel>; 6],
    /// A road user of unknown class is first fitted as this (a plain cuboid) to find its class
    /// from its size.
    pub unknown: BoxModel,
    /// An outline further than `max_outline_px + max_outline_rel x` the silhouette's diagonal
    /// from it (RMS, pixels) gets the `PoorFit` flag: road users are not their shape models
    /// (a walking person's legs, mirrors, loads), and the class shapes' outlines stay a few per
    /// cent off the silhouette.
    pub max_outline_px: f64,
    /// The outline distance's part that grows with the silhouette's diagonal (see `max_outline_px`).
    pub max_outline_rel: f64,
    /// Without a track heading, an outline further than `max_outline_px + search_outline_rel x`
    /// the diagonal triggers the heading search (the correct heading leaves 90 % of the
    /// simulator's road users within 2.5 % of their diagonal, a wrong one by 10 degrees most
    /// cars beyond it).
    pub search_outline_rel: f64,
    /// On a height field, heights within this of the calibration's ground plane are taken as
    /// the plane (metres): the plane comes from surveyed GCPs, the field from a noisier cloud.
    pub field_plane_tolerance_m: f64,
    /// The height prior's sigma (m) for a partly hidden silhouette, where the class's own is
    /// looser (pedestrians', two-wheelers': a whole silhouette measures their height, and a
    /// prior would pull children and tall riders to the mean). With the bottom cut (a pedestrian
    /// behind a sign plate or a car's bonnet) the height and the range trade off along the
    /// view ray through the top of the head, and without a height prior only the breadth prior
    /// (0.55 +- 0.1 m) placed it: the tracking test's pedestrian behind a sign was boxed 0.9 m
    /// tall and 5 m beyond where it stood. 0.3 m, three times adults' spread: a vertex marked
    /// hidden where nothing was cut keeps its measured height (0.1 m gave the tracking test
    /// 8 identity switches against 3, 0.2 m MOTA 87.3 against 87.5 %).
    pub partial_height_sigma_m: f64,
    /// The size prior of a partly hidden silhouette whose road user's size is known (its
    /// track's whole views, [`BoxOptions::known_size_prior`]): sigma of the length as a
    /// fraction of it, of the width and of the height (m). A cut silhouette does not show the
    /// hidden end, and the class's prior (trucks 7.75 +- 2 m) lets the box end where the cut
    /// is, so its centre moves as the cut moves. The road user's own size is the better prior
    /// (`cargo test --release --test boxes own_size -- --nocapture`: the length error of cut
    /// views 0.59 -> 0.28 m, their centre's offset moving 0.62 -> 0.48 m from view to view).
    /// 5 % of the length: on the tracking test (seeds 1-3) the 1-second speeds' RMSE 0.53 ->
    /// 0.499 km/h (`cargo test --release --test tracking -- --nocapture`; seeds 4-6 unchanged).
    pub known_length_sigma_rel: f64,
    /// The width's sigma of a size known from the track's whole views, m.
    pub known_width_sigma_m: f64,
    /// The height's sigma of a size known from the track's whole views, m.
    pub known_height_sigma_m: f64,
}

impl Default for BoxOptions {
    fn default() -> Self {
        BoxOptions {
            scales: RoadUserClass::ALL.map(default_scales),
            bodies: RoadUserClass::ALL.map(|c| {
                catalogue(c)
                    .iter()
                    .map(|e| BodyModel {
                        name: e.name,
                        log_weight: e.weight.ln(),
                        model: BoxModel {
                            shape: e.shape.clone(),
                            prior: Some(e.prior),
                            templates: TEMPLATES.to_vec(),
                        },
                    })
                    .collect()
            }),
            unknown: BoxModel::cuboid(&TEMPLATES),
            max_outline_px: 2.0,
            max_outline_rel: 0.06,
            search_outline_rel: 0.02,
            field_plane_tolerance_m: 0.05,
            partial_height_sigma_m: 0.3,
            known_length_sigma_rel: 0.05,
            known_width_sigma_m: 0.1,
            known_height_sigma_m: 0.2,
        }
    }
}

impl BoxOptions {
    /// The paper's method (Lu & Dai 2023): plain cuboids without size priors, Table 1's scales.
    pub fn paper() -> BoxOptions {
        BoxOptions {
            scales: RoadUserClass::ALL.map(table1_scales),
            bodies: RoadUserClass::ALL.map(|_| {
                vec![BodyModel {
                    name: "cuboid",
                    log_weight: 0.0,
                    model: BoxModel::cuboid(&TEMPLATES),
                }]
            }),
            ..BoxOptions::default()
        }
    }

    /// These options with each class's default body only (no choice of body type).
    pub fn one_body_per_class(mut self) -> BoxOptions {
        for b in &mut self.bodies {
            b.truncate(1);
        }
        self
    }

    /// Class `class`'s default model (its first body type).
    pub fn model(&self, class: RoadUserClass) -> &BoxModel {
        &self.bodies[class.index()][0].model
    }

    /// The size prior class `class` is fitted with; `partly_hidden`: for a silhouette with a
    /// hidden vertex, whose height prior is at most `partial_height_sigma_m` (a model without a
    /// prior keeps none).
    pub fn prior_of(&self, class: RoadUserClass, partly_hidden: bool) -> Option<SizePrior> {
        if partly_hidden {
            self.partial_prior(self.model(class).prior)
        } else {
            self.model(class).prior
        }
    }

    /// A body type's size prior for a partly hidden silhouette: its height's sigma at most
    /// `partial_height_sigma_m`.
    pub fn partial_prior(&self, prior: Option<SizePrior>) -> Option<SizePrior> {
        let mut prior = prior?;
        prior.sigma_m[2] = prior.sigma_m[2].min(self.partial_height_sigma_m);
        Some(prior)
    }

    /// The size prior of a road user of class `class` whose rectified size (length, width,
    /// height; what [`RoadUserBox::ground_box`] measures, e.g. its track's median) is
    /// `size_m`: the construction fits the box before rectification, so the length and width
    /// are divided by the class's scales; sigmas as `known_*` set them.
    pub fn known_size_prior(&self, class: RoadUserClass, size_m: [f64; 3]) -> SizePrior {
        let sc = self.scales[class.index()];
        SizePrior {
            mean_m: [size_m[0] / sc.length, size_m[1] / sc.width, size_m[2]],
            sigma_m: [
                self.known_length_sigma_rel * size_m[0],
                self.known_width_sigma_m,
                self.known_height_sigma_m,
            ],
        }
    }

    /// These options with the scene's `[boxes.scales]` (from `roadtwin fit-scales`) in place of
    /// the defaults for the classes it names.
    pub fn with_scene(mut self, cfg: &crate::formats::scene_toml::SceneToml) -> BoxOptions {
        for (name, s) in cfg.boxes.iter().flat_map(|b| b.scales.iter()) {
            if let Some(k) = RoadUserClass::from_name(name).map(RoadUserClass::index) {
                self.scales[k] = RectifyScales {
                    length: s.length,
                    width: s.width,
                };
            }
        }
        self
    }
}

/// Why a box should not be trusted as measured.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum BoxFlag {
    /// The mask touches the image border (the road user is truncated).
    TouchesBorder,
    /// The mask touches the mask of a road user nearer the camera (one reaching lower in the
    /// image), which may hide part of it, is cut by a structure of the site nearer the camera
    /// ([`Scenery`]), or is a blob that may hold several.
    Occluded,
    /// No box explains the silhouette (outline distance in pixels).
    PoorFit {
        /// The outline's RMS distance from the silhouette, pixels.
        outline_px: f64,
    },
}

/// Where the class came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ClassSource {
    /// From the mask source (a segmentation model or a mask file).
    MaskSource,
    /// From the box's own size (the background model's instances have no class).
    Size,
}

/// One road user's box.
#[derive(Clone, Debug, PartialEq)]
pub struct RoadUserBox {
    /// The road user's class.
    pub class: RoadUserClass,
    /// Where the class came from.
    pub class_source: ClassSource,
    /// The rectified box in the calibration's frame (world minus its offset).
    pub ground_box: GroundBox,
    /// The box as constructed, before rectification.
    pub constructed: GroundBox,
    /// Footprint corners in the world CRS (x, y, z), in [`GroundBox::corners`] order.
    pub footprint_world: [[f64; 3]; 4],
    /// RMS of the six tangent lines' residuals of the fit, pixels.
    pub fit_rms_px: f64,
    /// RMS distance of the box's projected outline from the silhouette, pixels.
    pub outline_px: f64,
    /// Whether the heading was searched (the outline or the size was off at the given heading).
    pub heading_searched: bool,
    /// The silhouette's lowest point is hidden (cut by a nearer road user, a structure or the
    /// image border): where the road user meets the ground is not seen, and the box's position
    /// along the view comes from its size prior (its height, mostly).
    pub ground_contact_hidden: bool,
    /// A vertex of the silhouette hull is hidden (cut by a nearer road user, a structure or
    /// the image border): the tangent lines through it are one-sided.
    pub silhouette_cut: bool,
    /// The size prior the box was fitted with ([`BoxOptions::prior_of`]: a partly hidden
    /// silhouette of known class takes the partial-view one); what places a box whose ground
    /// contact is hidden.
    pub prior: Option<SizePrior>,
    /// The body type the box was fitted as ([`BodyModel::name`]).
    pub body: &'static str,
    /// When the body type was chosen here (a whole silhouette, the track's belief open): each
    /// type's log-likelihood ([`body_log_likelihood`]), in the class's catalogue order
    /// (`NEG_INFINITY` past its types or where one could not be fitted).
    pub body_log_lik: Option<[f64; MAX_ENTRIES]>,
    /// What may be wrong with the box (partial view, poor fit).
    pub flags: Vec<BoxFlag>,
}

impl RoadUserBox {
    /// How far the box's size is from the size prior it was fitted with: the RMS over length,
    /// width and height of each difference from the prior's mean in its sigmas (`None` without
    /// a prior). The rectified size is compared, the box's estimate of the road user's size,
    /// with the prior's means, typical sizes. A car boxed 2.3 m long and 1.9 m high is 2.8
    /// sigma off: a sign that the heading it was fitted at was wrong.
    pub fn size_misfit_sigma(&self) -> Option<f64> {
        let p = self.prior.as_ref()?;
        let g = &self.ground_box;
        let size = [g.length_m, g.width_m, g.height_m];
        let sum: f64 = (0..3)
            .map(|k| ((size[k] - p.mean_m[k]) / p.sigma_m[k]).powi(2))
            .sum();
        Some((sum / 3.0).sqrt())
    }
}

/// The class of a road user of unknown class from its measured size. Thresholds from the
/// simulator's and the paper's size ranges: footprints under 1.2 x 1.2 m are pedestrians;
/// under 2.6 x 1.3 m two-wheelers (bicyclists below 1.95 m of length, motorcyclists above:
/// the weakest split here, speed will tell them apart better); up to 6.2 m cars; longer ones
/// buses when at least 9.5 m long and 2.8 m high, trucks otherwise.
pub fn class_from_size(length_m: f64, width_m: f64, height_m: f64) -> RoadUserClass {
    let (l, w) = (length_m.max(width_m), length_m.min(width_m));
    if l <= 1.2 && w <= 1.2 {
        RoadUserClass::Pedestrian
    } else if l <= 2.6 && w <= 1.3 {
        if l < 1.95 {
            RoadUserClass::Bicyclist
        } else {
            RoadUserClass::Motorcyclist
        }
    } else if l <= 6.2 {
        RoadUserClass::Car
    } else if l >= 9.5 && height_m >= 2.8 {
        RoadUserClass::Bus
    } else {
        RoadUserClass::Truck
    }
}

/// Whether a box's measured size can be one road user of the six classes: longer than
/// [`MIN_LONG_LOW_LENGTH_M`] only when at least [`MIN_LONG_VEHICLE_HEIGHT_M`] high (buses and
/// trucks are 2.5-4 m high, the simulator's trucks 2.9-3.4 m; what is longer than 6.2 m is
/// not a car, [`class_from_size`]), never longer than
/// [`MAX_VEHICLE_LENGTH_M`], and, when no vertex of its silhouette is hidden (`cut` false), no
/// wider than [`MAX_VEHICLE_WIDTH_M`] (a cut silhouette's tangent lines are one-sided and may
/// leave its box wider: on the tracking test's exact masks, partly hidden trucks boxed 3.2-4.1 m
/// wide). A box that fails is what the background model's merged blobs give, several road users
/// boxed as one: in `roadtwin simulate --seed 3`'s scene (the masks test's), a far queue of
/// cars boxed 17.9 m long and 1.4 m high, a "truck" tracked all scene long.
pub fn size_is_one_road_users(length_m: f64, width_m: f64, height_m: f64, cut: bool) -> bool {
    let (l, w) = (length_m.max(width_m), length_m.min(width_m));
    l <= MAX_VEHICLE_LENGTH_M
        && (cut || w <= MAX_VEHICLE_WIDTH_M)
        && (l <= MIN_LONG_LOW_LENGTH_M || height_m >= MIN_LONG_VEHICLE_HEIGHT_M)
}

/// Boxes longer than this must be [`MIN_LONG_VEHICLE_HEIGHT_M`] high
/// ([`size_is_one_road_users`]).
pub const MIN_LONG_LOW_LENGTH_M: f64 = 6.2;
/// The lowest a road user longer than [`MIN_LONG_LOW_LENGTH_M`] can be.
pub const MIN_LONG_VEHICLE_HEIGHT_M: f64 = 2.2;
/// The longest road user ([`size_is_one_road_users`]): an articulated bus or a semi-trailer
/// is at most 18.75 m in the EU.
pub const MAX_VEHICLE_LENGTH_M: f64 = 20.0;
/// The widest road user seen whole ([`size_is_one_road_users`]): 2.55 m is the EU's limit,
/// 2.6 m the US's; the margin is the boxes' error.
pub const MAX_VEHICLE_WIDTH_M: f64 = 3.2;

/// The silhouette hull of a mask in ideal pixels (see the module comment); `None` when a
/// boundary pixel cannot be undistorted. The hull is taken of the rows' end pixels (their outer
/// quarter-pixel corners) in image pixels, then its vertices are undistorted and hulled again:
/// lens distortion moves points by a smooth, near-identity map, so no other outline point
/// crosses the hull by more than a tiny fraction of a pixel, and a whole mask's outline is
/// never undistorted point by point.
pub fn silhouette_hull(inst: &Instance, cal: &Calibration) -> Option<Vec<Vector2<f64>>> {
    let b = inst.bbox();
    let mut pts = Vec::with_capacity(4 * (b.y1 - b.y0 + 1) as usize);
    // In (y, x) order, for the hull without a sort.
    for y in b.y0..=b.y1 {
        let Some((lo, hi)) = inst.mask.row_span(y) else {
            continue;
        };
        let (y, lo, hi) = (y as f64, lo as f64 - 0.25, hi as f64 + 0.25);
        for dy in [-0.25, 0.25] {
            pts.push(Vector2::new(lo, y + dy));
            pts.push(Vector2::new(hi, y + dy));
        }
    }
    let image_hull = convex_hull_sorted(&pts);
    let k = &cal.camera.intrinsics;
    let ideal: Option<Vec<Vector2<f64>>> = image_hull
        .iter()
        .map(|p| k.ideal_from_px(*p).ok())
        .collect();
    Some(convex_hull(&ideal?))
}

/// The silhouette hull of instance `index` (as [`silhouette_hull`]) and which of its vertices
/// are hidden: within 1.5 px of the image border, or within 2 px of a pixel, outside the hull,
/// of the mask of a road user nearer the camera that touches it (one reaching lower in the
/// image). Such a vertex is where the silhouette was cut, not where the road user ends.
pub fn silhouette(
    instances: &[Instance],
    index: usize,
    cal: &Calibration,
) -> Option<(Vec<Vector2<f64>>, Vec<bool>)> {
    silhouette_cut(
        &instances[index],
        &nearer_touching(instances, index),
        None,
        cal,
    )
    .map(|(hull, hidden, _)| (hull, hidden))
}

/// The masks that touch instance `index`'s and belong to road users nearer the camera (their
/// silhouettes reach at least as low in the image, where the ground contact is): those that
/// may hide part of it.
fn nearer_touching(instances: &[Instance], index: usize) -> Vec<&Instance> {
    let inst = &instances[index];
    let y1 = inst.bbox().y1;
    instances
        .iter()
        .enumerate()
        .filter(|(j, o)| *j != index && o.bbox().y1 >= y1 && touches(inst, o))
        .map(|(_, o)| o)
        .collect()
}

/// A structure this much nearer the camera than the ground under a silhouette's lowest point
/// cuts it, m (a pole beside a pedestrian is not in front of it).
const SCENERY_MARGIN_M: f64 = 0.2;

/// [`silhouette`] with its occluders found, and whether the site's structures (`scenery`) cut
/// it.
fn silhouette_cut(
    inst: &Instance,
    occluders: &[&Instance],
    scenery: Option<&Scenery>,
    cal: &Calibration,
) -> Option<(Vec<Vector2<f64>>, Vec<bool>, bool)> {
    let hull = silhouette_hull(inst, cal)?;
    let k = &cal.camera.intrinsics;
    let (w, h) = (k.width_px as f64, k.height_px as f64);
    let image_hull: Vec<Vector2<f64>> = hull.iter().map(|q| k.px_from_ideal(*q)).collect();
    // Outside the hull by more than half a pixel: an occluder's pixel inside the hull (in a
    // notch the hull bridges) hides nothing of it.
    let outside = |p: Vector2<f64>| {
        let n = image_hull.len();
        (0..n).any(|i| {
            let (a, b) = (image_hull[i], image_hull[(i + 1) % n]);
            crate::geometry::polygon::cross3(a, b, p) < -0.5 * (b - a).norm()
        })
    };
    // A structure hides the road user when it is nearer than the ground under the
    // silhouette's lowest point (the road user's near end, or beyond it when that point is
    // itself cut).
    let reach_m = scenery.and_then(|_| {
        let low = hull.iter().max_by(|a, b| a.y.total_cmp(&b.y))?;
        let g = cal.ground_from_ideal_px(*low)?;
        let c = cal.camera.center_in_world();
        Some((g.x - c.x).hypot(g.y - c.y) - SCENERY_MARGIN_M)
    });
    let mut by_scenery = false;
    let hidden = image_hull
        .iter()
        .map(|p| {
            if p.x < 1.0 || p.y < 1.0 || p.x > w - 2.0 || p.y > h - 2.0 {
                return true;
            }
            let (cx, cy) = (p.x.round() as i64, p.y.round() as i64);
            for y in cy - 2..=cy + 2 {
                for x in cx - 2..=cx + 2 {
                    let by_road_user = x >= 0
                        && y >= 0
                        && occluders.iter().any(|o| o.mask.get(x as u32, y as u32));
                    let by_structure = !by_road_user
                        && matches!(
                            (scenery, reach_m),
                            (Some(s), Some(r)) if s.distance_at(x, y).is_some_and(|d| d < r)
                        );
                    if (by_road_user || by_structure) && outside(Vector2::new(x as f64, y as f64)) {
                        by_scenery |= by_structure;
                        return true;
                    }
                }
            }
            false
        })
        .collect();
    Some((hull, hidden, by_scenery))
}

/// The camera as the box geometry wants it: ideal pixels from a frame whose ground is `z = 0`
/// at height `z0` of the calibration's frame.
fn image_from_ground(cal: &Calibration, z0: f64) -> nalgebra::Matrix3x4<f64> {
    let mut t = Matrix4::identity();
    t[(2, 3)] = z0;
    cal.image_from_world() * t
}

/// Whether two masks touch (share a pixel or are 8-neighbours).
fn touches(a: &Instance, b: &Instance) -> bool {
    let (p, q) = (a.bbox(), b.bbox());
    if !p.near(&q, 1) {
        return false;
    }
    // Only a's pixels next to b's box can touch b.
    let (x0, x1) = (q.x0.saturating_sub(1).max(p.x0), (q.x1 + 1).min(p.x1));
    let (y0, y1) = (q.y0.saturating_sub(1).max(p.y0), (q.y1 + 1).min(p.y1));
    (y0..=y1).any(|y| {
        (x0..=x1).any(|x| {
            a.mask.get(x, y)
                && (x.saturating_sub(1)..=x + 1)
                    .any(|u| (y.saturating_sub(1)..=y + 1).any(|v| b.mask.get(u, v)))
        })
    })
}

/// The height (calibration frame) at which the viewing ray through ideal pixel `px` first meets
/// the ground `ground_at`, marching from 1 m above the plane height `z_plane` to 1 m below it
/// in 5 cm steps along the ground, then bisecting; `None` when it does not meet it there. Over a
/// curb this is the right answer where the height under a box's centre is not: the ray through
/// a pedestrian's feet meets the sidewalk or the road, whichever it reaches first.
fn ray_ground_z(
    cal: &Calibration,
    px: Vector2<f64>,
    z_plane: f64,
    ground_at: &dyn Fn(f64, f64) -> f64,
) -> Option<f64> {
    let d = cal.camera.ray_from_ideal_px(px);
    let c = cal.camera.center_in_world();
    if d.z >= -1e-9 {
        return None;
    }
    let f = |t: f64| c.z + t * d.z - ground_at(c.x + t * d.x, c.y + t * d.y);
    let (t0, t1) = ((z_plane + 1.0 - c.z) / d.z, (z_plane - 1.0 - c.z) / d.z);
    let dt = 0.05 / d.xy().norm().max(1e-9);
    let (mut a, mut t) = (t0.max(0.0), t0.max(0.0));
    if f(a) <= 0.0 {
        return None;
    }
    while t < t1 {
        t = (t + dt).min(t1);
        if f(t) <= 0.0 {
            let mut b = t;
            for _ in 0..20 {
                let m = 0.5 * (a + b);
                if f(m) > 0.0 {
                    a = m;
                } else {
                    b = m;
                }
            }
            return Some(c.z + b * d.z);
        }
        a = t;
    }
    None
}

/// What the road user's track tells the box stage (see [`box_of_hinted`]).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TrackHint {
    /// The road user's heading in the calibration's frame.
    pub heading_rad: Option<f64>,
    /// Its own size prior ([`BoxOptions::known_size_prior`]), used in place of the class's when
    /// the silhouette is partly hidden and its class is known; a whole silhouette measures its
    /// size itself (feeding the track's size back into whole views would let a track's error
    /// confirm itself).
    pub size_prior: Option<SizePrior>,
    /// Its belief over its class's body types: the most likely is fitted first, and only it
    /// once the belief is settled.
    pub body: Option<BodyBelief>,
}

/// The box of instance `index` of a frame's `instances`. `heading_rad` is the road user's own
/// heading (from its track) in the calibration's frame, else the traffic direction is used.
/// `ground` gives the height of the ground under the road user: a pedestrian on a sidewalk
/// stands a curb above the road plane, and lifted onto the road plane its feet land
/// 0.15 m x range / camera height too far away.
pub fn box_of(
    instances: &[Instance],
    index: usize,
    cal: &Calibration,
    scenery: Option<&Scenery>,
    heading_rad: Option<f64>,
    ground: GroundHeight,
    opts: &BoxOptions,
) -> Result<RoadUserBox, BoxError> {
    let hint = TrackHint {
        heading_rad,
        ..TrackHint::default()
    };
    box_of_hinted(instances, index, cal, scenery, hint, ground, opts)
}

/// [`box_of`] with what the road user's track knows: its heading and its size.
pub fn box_of_hinted(
    instances: &[Instance],
    index: usize,
    cal: &Calibration,
    scenery: Option<&Scenery>,
    hint: TrackHint,
    ground: GroundHeight,
    opts: &BoxOptions,
) -> Result<RoadUserBox, BoxError> {
    let inst = &instances[index];
    let occluders = nearer_touching(instances, index);
    let (hull, hidden, by_scenery) =
        silhouette_cut(inst, &occluders, scenery, cal).ok_or(BoxError::TooFewPoints)?;
    let mut b = box_from_hull_hinted(&hull, &hidden, inst.class, cal, hint, ground, opts)?;
    let (w, h) = (
        cal.camera.intrinsics.width_px,
        cal.camera.intrinsics.height_px,
    );
    let bb = inst.bbox();
    if bb.x0 == 0 || bb.y0 == 0 || bb.x1 + 1 >= w || bb.y1 + 1 >= h {
        b.flags.push(BoxFlag::TouchesBorder);
    }
    // Touching masks: the road user nearer the camera hides the other; its own silhouette is
    // whole.
    if inst.provenance == Provenance::Unsplit || !occluders.is_empty() || by_scenery {
        b.flags.push(BoxFlag::Occluded);
    }
    Ok(b)
}

/// Construction, rectification and lifting of one silhouette hull (ideal pixels, see
/// [`silhouette_hull`]) of a road user of class `given_class` (`None`: from its size); the only flag
/// it can give is `PoorFit` ([`box_of`] adds the mask's).
pub fn box_from_hull(
    hull: &[Vector2<f64>],
    hidden: &[bool],
    given_class: Option<RoadUserClass>,
    cal: &Calibration,
    heading_rad: Option<f64>,
    ground: GroundHeight,
    opts: &BoxOptions,
) -> Result<RoadUserBox, BoxError> {
    let hint = TrackHint {
        heading_rad,
        ..TrackHint::default()
    };
    box_from_hull_hinted(hull, hidden, given_class, cal, hint, ground, opts)
}

/// [`box_from_hull`] with the track's hint ([`TrackHint`]).
pub fn box_from_hull_hinted(
    hull: &[Vector2<f64>],
    hidden: &[bool],
    given_class: Option<RoadUserClass>,
    cal: &Calibration,
    hint: TrackHint,
    ground: GroundHeight,
    opts: &BoxOptions,
) -> Result<RoadUserBox, BoxError> {
    let heading_rad = hint.heading_rad;
    let heading = heading_rad.unwrap_or(cal.traffic_heading_rad);
    let cam = cal.camera.center_in_world();
    let cam_xy = Vector2::new(cam.x, cam.y);
    // The plane's height under the lowest silhouette point, then under the fitted centre (or
    // the given height, or where that point's ray meets the height field).
    let sil = Silhouette { hull, hidden };
    let (low_k, low) = hull
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.y.total_cmp(&b.1.y))
        .ok_or(BoxError::TooFewPoints)?;
    // A hidden lowest point is not where the road user meets the ground.
    let low_visible = !hidden.get(low_k).copied().unwrap_or(false);
    let z_first = cal
        .ground_from_ideal_px(*low)
        .map(|g| g.z)
        .unwrap_or(cal.plane.c);
    let diag = {
        let (mut lo, mut hi) = (hull[0], hull[0]);
        for p in hull {
            lo = lo.inf(p);
            hi = hi.sup(p);
        }
        (hi - lo).norm()
    };
    let limit = opts.max_outline_px + opts.max_outline_rel * diag;
    let search_limit = opts.max_outline_px + opts.search_outline_rel * diag;
    // A partly hidden silhouette does not show the whole height: the classes whose height
    // prior is loose (the silhouette measures it when whole) take `partial_height_sigma_m`,
    // when the class is known (a class guessed from the cut silhouette's own size is no
    // evidence for a person's height: on the background model's blobs this gave the demo
    // MOTA -8.2 % against -4.2 %). Only the given class's model is fitted then, with the road
    // user's own size when its track knows it.
    // The body type fitted first: the track's most likely one, else the class's default.
    let belief_of = |c: RoadUserClass| hint.body.filter(|b| b.class == c);
    let entry_of = |c: RoadUserClass| {
        belief_of(c)
            .map_or(0, |b| b.best())
            .min(opts.bodies[c.index()].len() - 1)
    };
    let partial_model: Option<BoxModel> = given_class.filter(|_| sil.any_hidden()).map(|c| {
        let m = &opts.bodies[c.index()][entry_of(c)].model;
        BoxModel {
            prior: hint.size_prior.or_else(|| opts.partial_prior(m.prior)),
            ..m.clone()
        }
    });
    let model_of = |class: Option<RoadUserClass>| match (class, &partial_model) {
        (Some(_), Some(m)) => m,
        (Some(c), None) => &opts.bodies[c.index()][entry_of(c)].model,
        (None, _) => &opts.unknown,
    };
    // `start`: a box to refine (the first fit's, warm) instead of constructing from the
    // templates.
    // `axis`: construct along this axis (both ways for a shape with a front) and never search
    // (the first fit searched already).
    let fit_at = |z0: f64,
                  model: &BoxModel,
                  start: Option<&GroundBox>,
                  axis: Option<f64>|
     -> Result<(BoxFit, f64, bool), BoxError> {
        let p = image_from_ground(cal, z0);
        let outline_of =
            |b: &GroundBox| outline_distance_px(&p, &model.shape, b, &sil).unwrap_or(f64::INFINITY);
        if let Some(s) = start {
            let fit = fit_box(&p, model, &sil, s.heading_rad, s)?;
            let outline = outline_of(&fit.ground_box);
            return Ok((fit, outline, false));
        }
        let heading = axis.unwrap_or(heading);
        let mut fit = construct_box(&p, model, &sil, heading, cam_xy)?;
        let mut outline = outline_of(&fit.ground_box);
        // The traffic direction is an axis: a shape with a front is tried both ways along it.
        if (heading_rad.is_none() || axis.is_some()) && !model.shape.is_symmetric() {
            if let Ok(f) = construct_box(&p, model, &sil, heading + std::f64::consts::PI, cam_xy) {
                let o = outline_of(&f.ground_box);
                if o < outline {
                    (fit, outline) = (f, o);
                }
            }
        }
        // Searched when the outline is off, or the size is implausible for the class (a car
        // fitted 1.3 m long at a wrong heading can still outline its silhouette closely:
        // [`SEARCH_MIN_SIZE_MISFIT`]), or the silhouette is partly hidden and the road user has
        // a length axis: a cut outline agrees with a box at a wrong heading as well as with the
        // right one (in the tracking test a car crossing the traffic direction, half hidden
        // behind a truck, was boxed at the traffic heading 39 degrees off and 0.7 m away for its
        // first second, so its track started late and its speed read 4.6 km/h low). A
        // pedestrian's heading is its body's and moves its footprint little: searching a cut
        // pedestrian's heading traded heading for position (a second track 2 m off in the
        // held-out highway scene).
        let elongated = model
            .prior
            .as_ref()
            .is_none_or(|p| p.mean_m[0] > 1.5 * p.mean_m[1]);
        let max_misfit = if elongated && given_class.is_some() {
            SEARCH_MIN_SIZE_MISFIT
        } else {
            SEARCH_MIN_SIZE_MISFIT_WEAK
        };
        if heading_rad.is_some()
            || axis.is_some()
            || (outline <= search_limit
                && fit.prior_rms <= max_misfit
                && !(sil.any_hidden() && elongated))
        {
            return Ok((fit, outline, false));
        }
        let any = construct_box_any_heading(&p, model, &sil, cam_xy)?;
        let o2 = outline_of(&any.ground_box);
        Ok(if o2 < outline {
            (any, o2, true)
        } else {
            (fit, outline, false)
        })
    };
    let off = cal.world_offset;
    // Ground height in the calibration's frame under (x, y) of that frame.
    let ground_at = |x: f64, y: f64| -> f64 {
        match ground {
            GroundHeight::Plane => cal.plane.z_at(x, y),
            GroundHeight::Fixed(z) => z - off.z,
            GroundHeight::Field(f) => {
                // The calibration's plane, fitted to the GCPs, is the better road surface where
                // the (noisier) field agrees with it; the field tells steps and slopes.
                let zp = cal.plane.z_at(x, y);
                f(x + off.x, y + off.y).map_or(zp, |z| {
                    let z = z - off.z;
                    if (z - zp).abs() <= opts.field_plane_tolerance_m {
                        zp
                    } else {
                        z
                    }
                })
            }
        }
    };
    // On a height field the ground is where the ray through the silhouette's lowest point (a
    // tyre, a foot: the contact nearest the camera) meets it; the box stands level there.
    let z_given = match ground {
        GroundHeight::Fixed(z) => Some(z - off.z),
        GroundHeight::Field(_) if low_visible => ray_ground_z(cal, *low, z_first, &ground_at),
        GroundHeight::Field(_) => None,
        GroundHeight::Plane => None,
    };
    // A first fit finds the ground height under the road user and, for a road user of unknown
    // class, its class from the size of a plain cuboid; the second fits the class's model there.
    let first_model = model_of(given_class);
    let (first, first_outline, first_searched) =
        fit_at(z_given.unwrap_or(z_first), first_model, None, None)?;
    let c = first.ground_box.center;
    // A given height (or the height field's under the lowest point) stands; else the plane's
    // under the fitted centre.
    let z0 = z_given.unwrap_or_else(|| ground_at(c.x, c.y));
    let (class, class_source) = match given_class {
        Some(c) => (c, ClassSource::MaskSource),
        None => {
            let b = &first.ground_box;
            (
                class_from_size(b.length_m, b.width_m, b.height_m),
                ClassSource::Size,
            )
        }
    };
    let model = if given_class.is_some() {
        first_model
    } else {
        model_of(Some(class))
    };
    // The final fit at the ground height found, with the class's model: refined from the first
    // fit (same heading), unless the first was a plain cuboid for the class, then afresh.
    let (fit, outline_px, searched) = if given_class.is_some() {
        // Within a centimetre of the first height, the refit moves the box by less.
        if z_given.is_some() || (z0 - z_first).abs() < 0.01 {
            (first, first_outline, first_searched)
        } else {
            let (f, o, _) = fit_at(z0, model, Some(&first.ground_box), None)?;
            (f, o, first_searched)
        }
    } else if first_searched {
        // The plain cuboid's searched heading is the class model's axis: searching again would
        // find the same direction (at twice the cost).
        let (f, o, _) = fit_at(z0, model, None, Some(first.ground_box.heading_rad))?;
        (f, o, true)
    } else {
        fit_at(z0, model, None, None)?
    };
    // While the road user's body type is open, every type of its class is fitted (warm, from
    // this fit) to a whole silhouette and the most probable kept.
    let open = !sil.any_hidden()
        && opts.bodies[class.index()].len() > 1
        && belief_of(class).and_then(|b| b.settled()).is_none();
    let mut body = entry_of(class);
    let mut body_log_lik = None;
    let (fit, outline_px, model) = if open {
        let refit = |m: &BoxModel, start: &GroundBox| {
            fit_at(z0, m, Some(start), None).map(|(f, o, _)| (f, o))
        };
        let sigma_outline_px = opts.max_outline_px / 2.0 + opts.search_outline_rel * diag;
        let log_prior =
            |j: usize, e: &BodyModel| belief_of(class).map_or(e.log_weight, |b| b.log_p[j]);
        let chosen = choose_body(
            &opts.bodies[class.index()],
            body,
            (fit, outline_px),
            sigma_outline_px,
            &log_prior,
            &refit,
        )?;
        body = chosen.body;
        body_log_lik = Some(chosen.log_lik);
        (
            chosen.fit,
            chosen.outline_px,
            &opts.bodies[class.index()][body].model,
        )
    } else {
        (fit, outline_px, model)
    };
    let gb = fit.ground_box;
    let rect = rectify(&gb, opts.scales[class.index()]);
    let corners = rect.corners();
    let footprint_world = [0, 1, 2, 3].map(|i| {
        let p = corners[i];
        let z = z_given.unwrap_or_else(|| ground_at(p.x, p.y));
        [p.x + off.x, p.y + off.y, z + off.z]
    });
    let mut flags = Vec::new();
    if outline_px > limit {
        flags.push(BoxFlag::PoorFit { outline_px });
    }
    Ok(RoadUserBox {
        class,
        class_source,
        ground_box: rect,
        constructed: gb,
        footprint_world,
        fit_rms_px: fit.rms_px,
        outline_px,
        heading_searched: searched,
        ground_contact_hidden: !low_visible,
        silhouette_cut: sil.any_hidden(),
        // The class's (partial-view) prior even when the track's size was fitted: what the
        // box's size is judged by ([`RoadUserBox::size_misfit_sigma`]) and what places a box
        // whose ground contact is hidden.
        prior: if hint.size_prior.is_some() && partial_model.is_some() {
            opts.partial_prior(opts.bodies[class.index()][body].model.prior)
        } else {
            model.prior
        },
        body: opts.bodies[class.index()][body].name,
        body_log_lik,
        flags,
    })
}

/// Refines a box as another body type: its fit and outline distance ([`choose_body`]).
type Refit<'a> = dyn Fn(&BoxModel, &GroundBox) -> Result<(BoxFit, f64), BoxError> + 'a;

/// What [`choose_body`] chose.
struct ChosenBody {
    body: usize,
    fit: BoxFit,
    outline_px: f64,
    log_lik: [f64; MAX_ENTRIES],
}

/// Every body type of a class fitted to one whole silhouette, the most probable kept: `first`
/// is the type already fitted (`fitted`: its fit and outline distance), the others are refined
/// from its box by `refit`; each type's posterior is `log_prior` plus the view's tempered
/// log-likelihood, and the first type keeps [`BODY_SWITCH_MIN_NATS`] in hand.
fn choose_body(
    entries: &[BodyModel],
    first: usize,
    fitted: (BoxFit, f64),
    sigma_outline_px: f64,
    log_prior: &dyn Fn(usize, &BodyModel) -> f64,
    refit: &Refit,
) -> Result<ChosenBody, BoxError> {
    let mut log_lik = [f64::NEG_INFINITY; MAX_ENTRIES];
    let mut best: Option<(f64, usize, BoxFit, f64)> = None;
    for (j, e) in entries.iter().enumerate().take(MAX_ENTRIES) {
        let (f, o) = if j == first {
            fitted
        } else {
            match refit(&e.model, &fitted.0.ground_box) {
                Ok(r) => r,
                Err(_) => continue,
            }
        };
        log_lik[j] = body_log_likelihood(&f, o, sigma_outline_px);
        // The posterior after this view, its evidence tempered as the track's belief tempers
        // it ([`crate::bodies::EVIDENCE_TEMPER`]).
        let keep = if j == first {
            BODY_SWITCH_MIN_NATS
        } else {
            0.0
        };
        let post = log_prior(j, e) + crate::bodies::EVIDENCE_TEMPER * log_lik[j] + keep;
        if best.as_ref().is_none_or(|b| post > b.0) {
            best = Some((post, j, f, o));
        }
    }
    let (_, body, fit, outline_px) = best.ok_or(BoxError::TooFewPoints)?;
    Ok(ChosenBody {
        body,
        fit,
        outline_px,
        log_lik,
    })
}

/// A body type other than the one fitted first (the track's most likely, else the class's
/// default) is taken for a view only when it is this much more probable (log odds, 3 to 1):
/// a wrong type costs more than staying with the likely one (its box misplaces the road user
/// by up to half a metre where the view cannot tell the types apart, a box truck seen from
/// behind against a hooded one), so the choice departs from it only on clear evidence.
pub const BODY_SWITCH_MIN_NATS: f64 = 1.0986;

/// How well one body type's fitted box explains a whole silhouette, as a log-likelihood: the
/// fit's own cost (the six tangent residuals in pixels and the three size-prior residuals in
/// sigmas, weighed one pixel to one sigma as the fit weighs them) and the outline's RMS distance
/// from the silhouette counted as six residuals of `sigma_outline_px` (a right shape leaves its
/// outline a few per cent of the silhouette's diagonal off: mirrors, rounded corners).
pub fn body_log_likelihood(fit: &BoxFit, outline_px: f64, sigma_outline_px: f64) -> f64 {
    -0.5 * (6.0 * fit.rms_px.powi(2)
        + 3.0 * fit.prior_rms.powi(2)
        + 6.0 * (outline_px / sigma_outline_px).powi(2))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_give_classes() {
        assert_eq!(class_from_size(0.6, 0.5, 1.7), RoadUserClass::Pedestrian);
        assert_eq!(class_from_size(1.8, 0.6, 1.7), RoadUserClass::Bicyclist);
        assert_eq!(class_from_size(2.2, 0.8, 1.5), RoadUserClass::Motorcyclist);
        assert_eq!(class_from_size(4.6, 1.8, 1.5), RoadUserClass::Car);
        assert_eq!(class_from_size(1.8, 4.6, 1.5), RoadUserClass::Car);
        assert_eq!(class_from_size(12.0, 2.5, 3.2), RoadUserClass::Bus);
        assert_eq!(class_from_size(8.0, 2.5, 3.4), RoadUserClass::Truck);
    }

    #[test]
    fn sizes_no_single_road_user_has() {
        // (length, width, height, silhouette cut, one road user's?): a car either way round, a
        // pedestrian, a truck, an articulated bus, a car at the longest; a queue of cars boxed
        // as one, a low "truck", a low car box just over a car's length, one longer than any
        // road user, one as wide as two cars side by side; a cut silhouette's box may come out
        // wide, but must still not be long and low.
        for (l, w, h, cut, one) in [
            (4.5, 1.8, 1.5, false, true),
            (1.8, 4.5, 1.5, false, true),
            (0.3, 0.55, 1.7, false, true),
            (8.0, 2.45, 3.3, false, true),
            (18.0, 2.55, 3.2, false, true),
            (6.2, 1.9, 1.2, false, true),
            (17.9, 2.0, 1.37, false, false),
            (7.0, 2.4, 0.4, false, false),
            (6.3, 1.9, 1.24, false, false),
            (21.0, 2.5, 3.3, false, false),
            (4.6, 3.6, 1.5, false, false),
            (10.5, 4.1, 2.9, true, true),
            (17.9, 2.0, 1.37, true, false),
        ] {
            assert_eq!(
                size_is_one_road_users(l, w, h, cut),
                one,
                "{l} x {w} x {h}, cut {cut}"
            );
        }
        assert_eq!(
            table1_scales(RoadUserClass::Car),
            RectifyScales {
                width: 1.05,
                length: 1.15
            }
        );
    }

    #[test]
    fn a_known_size_is_the_prior_of_the_box_that_rectifies_to_it() {
        let opts = BoxOptions::default();
        for class in RoadUserClass::ALL {
            let size_m = [7.1, 2.4, 3.2];
            let p = opts.known_size_prior(class, size_m);
            let fitted = GroundBox {
                center: Vector2::zeros(),
                heading_rad: 0.3,
                length_m: p.mean_m[0],
                width_m: p.mean_m[1],
                height_m: p.mean_m[2],
            };
            let r = rectify(&fitted, opts.scales[class.index()]);
            assert!((r.length_m - 7.1).abs() < 1e-12, "{class:?} {}", r.length_m);
            assert!((r.width_m - 2.4).abs() < 1e-12, "{class:?} {}", r.width_m);
            assert_eq!(r.height_m, 3.2);
            assert!((p.sigma_m[0] - 0.05 * 7.1).abs() < 1e-12);
            assert_eq!(p.sigma_m[1..], [0.1, 0.2]);
        }
    }

    #[test]
    fn a_box_measures_its_size_against_its_prior_in_sigmas() {
        let g = |length_m, width_m, height_m| GroundBox {
            center: Vector2::zeros(),
            heading_rad: 0.0,
            length_m,
            width_m,
            height_m,
        };
        let mut b = RoadUserBox {
            class: RoadUserClass::Car,
            class_source: ClassSource::MaskSource,
            ground_box: g(4.5, 1.8, 1.5),
            constructed: g(4.0, 1.9, 1.5),
            footprint_world: [[0.0; 3]; 4],
            fit_rms_px: 0.0,
            outline_px: 0.0,
            heading_searched: false,
            ground_contact_hidden: false,
            silhouette_cut: false,
            prior: crate::bodies::default_prior(RoadUserClass::Car),
            body: "sedan",
            body_log_lik: None,
            flags: Vec::new(),
        };
        // The rectified size is measured: a typical car is 0 sigma off.
        assert!(b.size_misfit_sigma().unwrap().abs() < 1e-12);
        // The end-on car of the tracking test: 2.3 m long (-4.4 sigma), 1.9 m high (+2).
        b.ground_box = g(2.3, 1.8, 1.9);
        let expected = ((4.4f64.powi(2) + 2.0f64.powi(2)) / 3.0).sqrt();
        assert!((b.size_misfit_sigma().unwrap() - expected).abs() < 1e-9);
        b.prior = None;
        assert_eq!(b.size_misfit_sigma(), None);
    }
}
