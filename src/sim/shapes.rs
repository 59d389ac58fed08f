//! Road-user bodies: non-cuboid shapes built from convex parts, in the body frame (x forward,
//! y left, z up, origin at the centre of the footprint on the ground).
//!
//! A car is a lower body with rounded ends, a narrower and shorter glass cabin, and wheels; a bus
//! has a window band; a truck a cab and a cargo box; pedestrians, bicyclists and motorcyclists
//! have legs, torso, head (and wheels). The ground-truth box is the tight axis-aligned box of the
//! body's vertices, so the silhouette never fills it, as with real road users. These are the
//! standard family's bodies; [`BodyFamily::Varied`] draws from `super::varied` instead.

use super::parts::{person, pick, rounded_ring, wheels, Built, GLASS, TYRE};
use crate::domain::RoadUserClass;
use crate::geometry::{ConvexPart, Mesh};
use nalgebra::Point3;
use rand::Rng;

/// Which catalogue the simulator draws its bodies from.
#[derive(
    Clone,
    Copy,
    Debug,
    Default,
    PartialEq,
    Eq,
    serde::Serialize,
    serde::Deserialize,
    clap::ValueEnum,
)]
#[serde(rename_all = "lowercase")]
pub enum BodyFamily {
    /// Sedans, rigid box trucks with a cab-over, city buses, plain pedestrians and riders.
    #[default]
    Standard,
    /// A wider catalogue, independent of the fitting catalogue (`crate::bodies`): hatchbacks,
    /// wagons with roof boxes, SUVs with bull bars, vans, pickups with open beds, fastbacks, all
    /// with mirrors; box trucks with a separate cab, hooded tankers and flatbeds, semi-trailers;
    /// low-floor city buses with roof pods, coaches; pedestrians with backpacks and shoulder
    /// bags; riders with top cases; other paints ([`super::varied`]).
    Varied,
}

/// A road user's body and its tight box.
#[derive(Clone, Debug)]
pub struct Body {
    /// The road user's class.
    pub class: RoadUserClass,
    /// Its body type within the class (`sedan`, `suv`, `box_truck`, `coach`, ...).
    pub kind: &'static str,
    /// Its body, body frame.
    pub mesh: Mesh,
    /// Its tight box's length, m.
    pub length_m: f64,
    /// ... width, m.
    pub width_m: f64,
    /// ... height, m.
    pub height_m: f64,
    /// Offset of the tight box's centre from the body origin in x (0 by construction, kept
    /// explicit so that the footprint is exact whatever the parts).
    pub center_offset_x_m: f64,
    /// ... and in y.
    pub center_offset_y_m: f64,
    /// Main paint colour (for viewers and logs).
    pub paint: [f32; 3],
}

const CAR_PAINT: [[f32; 3]; 9] = [
    [0.85, 0.85, 0.85],
    [0.06, 0.06, 0.07],
    [0.55, 0.56, 0.58],
    [0.60, 0.08, 0.07],
    [0.10, 0.20, 0.50],
    [0.35, 0.36, 0.38],
    [0.12, 0.28, 0.16],
    [0.70, 0.62, 0.45],
    [0.82, 0.74, 0.20],
];

fn car<R: Rng>(rng: &mut R) -> (Vec<ConvexPart>, [f32; 3]) {
    let l = rng.gen_range(4.2..4.9);
    let w = rng.gen_range(1.74..1.90);
    let h = rng.gen_range(1.42..1.56);
    let paint = pick(rng, &CAR_PAINT);
    let (hl, hw) = (l / 2.0, w / 2.0);
    let mut parts = vec![ConvexPart::loft(
        vec![
            rounded_ring(0.0, hl - 0.12, hw - 0.06, 0.35, 0.22),
            rounded_ring(0.0, hl, hw, 0.40, 0.50),
            rounded_ring(0.0, hl - 0.05, hw - 0.02, 0.40, 0.80),
            rounded_ring(-0.02 * l, hl - 0.25, hw - 0.05, 0.35, 0.92),
        ],
        paint,
    )];
    // Cabin: narrower and shorter, glass all round, roof in paint colour on top.
    let cab_x = -0.06 * l;
    parts.push(ConvexPart::loft(
        vec![
            rounded_ring(cab_x, 0.29 * l, hw - 0.10, 0.25, 0.90),
            rounded_ring(cab_x - 0.03 * l, 0.19 * l, hw - 0.20, 0.20, h - 0.04),
        ],
        GLASS,
    ));
    parts.push(ConvexPart::loft(
        vec![
            rounded_ring(cab_x - 0.03 * l, 0.19 * l, hw - 0.20, 0.20, h - 0.04),
            rounded_ring(cab_x - 0.03 * l, 0.18 * l, hw - 0.22, 0.18, h),
        ],
        paint,
    ));
    wheels(l, w, 0.32, 0.80, &mut parts);
    (parts, paint)
}

fn bus<R: Rng>(rng: &mut R) -> (Vec<ConvexPart>, [f32; 3]) {
    let l = rng.gen_range(11.0..12.5);
    let w = rng.gen_range(2.48..2.55);
    let h = rng.gen_range(3.0..3.2);
    let paint = pick(
        rng,
        &[[0.85, 0.70, 0.10], [0.85, 0.85, 0.82], [0.15, 0.35, 0.65]],
    );
    let (hl, hw) = (l / 2.0, w / 2.0);
    let parts = vec![
        ConvexPart::loft(
            vec![
                rounded_ring(0.0, hl - 0.05, hw - 0.05, 0.25, 0.30),
                rounded_ring(0.0, hl, hw, 0.30, 0.45),
                rounded_ring(0.0, hl, hw, 0.30, 1.20),
            ],
            paint,
        ),
        ConvexPart::loft(
            vec![
                rounded_ring(0.0, hl - 0.02, hw - 0.02, 0.30, 1.20),
                rounded_ring(0.0, hl - 0.04, hw - 0.02, 0.30, 2.40),
            ],
            GLASS,
        ),
        ConvexPart::loft(
            vec![
                rounded_ring(0.0, hl - 0.04, hw - 0.02, 0.30, 2.40),
                rounded_ring(0.0, hl - 0.15, hw - 0.12, 0.30, h),
            ],
            paint,
        ),
    ];
    let mut parts = parts;
    wheels(l, w, 0.50, 2.4, &mut parts);
    (parts, paint)
}

fn truck<R: Rng>(rng: &mut R) -> (Vec<ConvexPart>, [f32; 3]) {
    let l = rng.gen_range(6.5..9.0);
    let w = rng.gen_range(2.30..2.50);
    let h = rng.gen_range(2.9..3.4);
    let paint = pick(
        rng,
        &[
            [0.70, 0.10, 0.08],
            [0.85, 0.85, 0.85],
            [0.10, 0.25, 0.55],
            [0.20, 0.45, 0.25],
        ],
    );
    let cargo = pick(
        rng,
        &[[0.80, 0.80, 0.78], [0.55, 0.55, 0.55], [0.75, 0.65, 0.45]],
    );
    let (hl, hw) = (l / 2.0, w / 2.0);
    let cab_len = 2.2;
    let cab_cx = hl - cab_len / 2.0;
    let cab_h = h - 0.6;
    let mut parts = vec![
        // Cab: lower body, windscreen band, roof.
        ConvexPart::loft(
            vec![
                rounded_ring(cab_cx, cab_len / 2.0 - 0.05, hw - 0.10, 0.2, 0.45),
                rounded_ring(cab_cx, cab_len / 2.0, hw - 0.05, 0.25, 0.60),
                rounded_ring(cab_cx, cab_len / 2.0, hw - 0.05, 0.25, 1.60),
            ],
            paint,
        ),
        ConvexPart::loft(
            vec![
                rounded_ring(cab_cx, cab_len / 2.0, hw - 0.05, 0.25, 1.60),
                rounded_ring(
                    cab_cx - 0.1,
                    cab_len / 2.0 - 0.12,
                    hw - 0.08,
                    0.25,
                    cab_h - 0.2,
                ),
            ],
            GLASS,
        ),
        ConvexPart::loft(
            vec![
                rounded_ring(
                    cab_cx - 0.1,
                    cab_len / 2.0 - 0.12,
                    hw - 0.08,
                    0.25,
                    cab_h - 0.2,
                ),
                rounded_ring(cab_cx - 0.15, cab_len / 2.0 - 0.2, hw - 0.12, 0.2, cab_h),
            ],
            paint,
        ),
        // Cargo box behind a 0.2 m gap, full width and height.
        ConvexPart::cuboid(
            Point3::new(-hl, -hw, 0.9),
            Point3::new(hl - cab_len - 0.2, hw, h),
            cargo,
        ),
        // Chassis under the box.
        ConvexPart::cuboid(
            Point3::new(-hl + 0.3, -hw + 0.35, 0.45),
            Point3::new(hl - cab_len, hw - 0.35, 0.9),
            [0.12, 0.12, 0.12],
        ),
    ];
    wheels(l, w, 0.50, 1.2, &mut parts);
    (parts, paint)
}

fn pedestrian<R: Rng>(rng: &mut R) -> (Vec<ConvexPart>, [f32; 3]) {
    let h = rng.gen_range(1.55..1.92);
    let mut parts = Vec::new();
    let top = person(rng, 0.0, 0.0, h, false, &mut parts);
    (parts, top)
}

fn two_wheeler<R: Rng>(rng: &mut R, motor: bool) -> (Vec<ConvexPart>, [f32; 3]) {
    let (r, hw_tyre, axle) = if motor {
        (0.31, 0.07, 0.70)
    } else {
        (0.34, 0.02, 0.52)
    };
    let frame = pick(rng, &CAR_PAINT);
    let mut parts = Vec::new();
    for sx in [1.0, -1.0] {
        parts.push(ConvexPart::wheel(
            Point3::new(sx * axle, 0.0, r),
            r,
            hw_tyre,
            16,
            TYRE,
        ));
    }
    if motor {
        parts.push(ConvexPart::loft(
            vec![
                rounded_ring(0.0, 0.62, 0.16, 0.1, 0.30),
                rounded_ring(0.0, 0.55, 0.22, 0.1, 0.75),
                rounded_ring(-0.1, 0.40, 0.15, 0.1, 0.95),
            ],
            frame,
        ));
    } else {
        parts.push(ConvexPart::cuboid(
            Point3::new(-axle, -0.03, 0.35),
            Point3::new(axle, 0.03, 0.55),
            frame,
        ));
        parts.push(ConvexPart::cuboid(
            Point3::new(-0.15, -0.03, 0.35),
            Point3::new(0.45, 0.03, 0.85),
            frame,
        ));
    }
    // Handlebar.
    let hb = if motor { 0.40 } else { 0.30 };
    let hx = if motor { 0.45 } else { 0.42 };
    parts.push(ConvexPart::cuboid(
        Point3::new(hx - 0.03, -hb, 0.95),
        Point3::new(hx + 0.03, hb, 1.02),
        TYRE,
    ));
    let h = if motor {
        rng.gen_range(1.45..1.60)
    } else {
        rng.gen_range(1.65..1.85)
    };
    let saddle = if motor { 0.8 } else { 0.9 };
    let top = person(rng, -0.15, saddle, h, true, &mut parts);
    (parts, top)
}

/// Builds a random body of `class` from the standard family.
pub fn body<R: Rng>(class: RoadUserClass, rng: &mut R) -> Body {
    body_of(BodyFamily::Standard, class, rng)
}

/// Builds a random body of `class` from `family`.
pub fn body_of<R: Rng>(family: BodyFamily, class: RoadUserClass, rng: &mut R) -> Body {
    if family == BodyFamily::Varied {
        return assemble(class, super::varied::build(class, rng));
    }
    let ((parts, paint), kind) = match class {
        RoadUserClass::Car => (car(rng), "sedan"),
        RoadUserClass::Bus => (bus(rng), "city_bus"),
        RoadUserClass::Truck => (truck(rng), "box_truck"),
        RoadUserClass::Pedestrian => (pedestrian(rng), "pedestrian"),
        RoadUserClass::Bicyclist => (two_wheeler(rng, false), "bicyclist"),
        RoadUserClass::Motorcyclist => (two_wheeler(rng, true), "motorcyclist"),
    };
    assemble(
        class,
        Built {
            parts,
            details: Vec::new(),
            paint,
            kind,
        },
    )
}

/// The body of built parts: re-centred so that the tight box of its parts (not its details)
/// is centred on the body origin, its footprint centre.
fn assemble(class: RoadUserClass, b: Built) -> Body {
    let bare = b.details.is_empty();
    let mut box_mesh = Mesh::from_parts(&b.parts);
    let mut mesh = if bare {
        box_mesh.clone()
    } else {
        let mut all = b.parts;
        all.extend(b.details);
        Mesh::from_parts(&all)
    };
    let (min, max) = box_mesh.bounds();
    let (ox, oy) = ((min.x + max.x) / 2.0, (min.y + max.y) / 2.0);
    if ox != 0.0 || oy != 0.0 {
        let shift = nalgebra::Isometry3::translation(-ox, -oy, 0.0);
        mesh = mesh.transformed(&shift);
        box_mesh = box_mesh.transformed(&shift);
    }
    let (min, max) = box_mesh.bounds();
    Body {
        class,
        kind: b.kind,
        mesh,
        length_m: max.x - min.x,
        width_m: max.y - min.y,
        height_m: max.z - min.z.min(0.0),
        center_offset_x_m: (min.x + max.x) / 2.0,
        center_offset_y_m: (min.y + max.y) / 2.0,
        paint: b.paint,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn bodies_have_plausible_tight_boxes() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for class in RoadUserClass::ALL {
            for _ in 0..5 {
                let b = body(class, &mut rng);
                let (min, max) = b.mesh.bounds();
                assert!(
                    min.z.abs() < 1e-9,
                    "{class} stands on the ground: {}",
                    min.z
                );
                assert!((max.x + min.x).abs() < 1e-9 && (max.y + min.y).abs() < 1e-9);
                let (l, w, h) = (b.length_m, b.width_m, b.height_m);
                let ok = match class {
                    RoadUserClass::Car => {
                        (4.0..5.0).contains(&l)
                            && (1.7..1.95).contains(&w)
                            && (1.4..1.6).contains(&h)
                    }
                    RoadUserClass::Bus => {
                        (10.9..12.6).contains(&l)
                            && (2.4..2.6).contains(&w)
                            && (2.9..3.3).contains(&h)
                    }
                    RoadUserClass::Truck => {
                        (6.4..9.1).contains(&l)
                            && (2.2..2.6).contains(&w)
                            && (2.8..3.5).contains(&h)
                    }
                    RoadUserClass::Pedestrian => l < 0.5 && w < 0.75 && (1.5..1.95).contains(&h),
                    RoadUserClass::Bicyclist => {
                        (1.6..1.9).contains(&l) && w < 0.8 && (1.6..1.9).contains(&h)
                    }
                    RoadUserClass::Motorcyclist => {
                        (1.9..2.2).contains(&l) && w < 0.9 && (1.4..1.65).contains(&h)
                    }
                };
                assert!(ok, "{class}: {l:.2} x {w:.2} x {h:.2}");
            }
        }
    }
}
