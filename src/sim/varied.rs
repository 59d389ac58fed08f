//! The simulator's second body family ([`super::shapes::BodyFamily::Varied`]): body types,
//! proportions, details and paints that the fitting catalogue (`crate::bodies`) was not drawn
//! from, so that the box stage is judged on bodies it was not built for. Sizes follow
//! manufacturers' published ranges for each type (a compact hatchback 3.7-4.3 m long, a
//! full-size pickup 5.2-5.9 m, a coach 12-13.8 m and 3.5-3.9 m high, a semi-trailer rig
//! 15-16.5 m, EU and US limits 2.55 / 2.6 m wide).
//!
//! Body frame: x forward, y left, z up; the tight box is taken of the parts, not of the mirrors.

use super::parts::{person, pick, rounded_ring, wheels, Built, CLOTHES, GLASS, TYRE};
use crate::domain::RoadUserClass;
use crate::geometry::ConvexPart;
use nalgebra::Point3;
use rand::Rng;

/// Paints the standard family does not use.
const PAINT: [[f32; 3]; 10] = [
    [0.95, 0.95, 0.93],
    [0.85, 0.40, 0.08],
    [0.05, 0.45, 0.48],
    [0.35, 0.12, 0.40],
    [0.45, 0.62, 0.12],
    [0.40, 0.26, 0.15],
    [0.20, 0.22, 0.26],
    [0.70, 0.15, 0.30],
    [0.30, 0.50, 0.75],
    [0.62, 0.60, 0.52],
];

const CHROME: [f32; 3] = [0.55, 0.56, 0.58];
const DARK: [f32; 3] = [0.12, 0.12, 0.12];

/// A random body of `class` from the varied catalogue.
pub(super) fn build<R: Rng>(class: RoadUserClass, rng: &mut R) -> Built {
    match class {
        RoadUserClass::Car => match rng.gen_range(0..6) {
            0 => hatchback(rng),
            1 => wagon(rng),
            2 => suv(rng),
            3 => van(rng),
            4 => pickup(rng),
            _ => fastback(rng),
        },
        RoadUserClass::Truck => match rng.gen_range(0..4) {
            0 => box_truck(rng),
            1 => hooded(rng, true),
            2 => hooded(rng, false),
            _ => semi(rng),
        },
        RoadUserClass::Bus => {
            if rng.gen_bool(0.5) {
                city_bus(rng)
            } else {
                coach(rng)
            }
        }
        RoadUserClass::Pedestrian => pedestrian(rng),
        RoadUserClass::Bicyclist | RoadUserClass::Motorcyclist => {
            rider(rng, class == RoadUserClass::Motorcyclist)
        }
    }
}

fn cuboid(x: [f64; 2], y: [f64; 2], z: [f64; 2], albedo: [f32; 3]) -> ConvexPart {
    ConvexPart::cuboid(
        Point3::new(x[0], y[0], z[0]),
        Point3::new(x[1], y[1], z[1]),
        albedo,
    )
}

/// A cylinder along x from `x0` to `x1`, axis at height `cz`, radii `ry` across and `rz` up.
fn x_cylinder(x: [f64; 2], cz: f64, ry: f64, rz: f64, albedo: [f32; 3]) -> ConvexPart {
    let ring = |x: f64| {
        (0..14)
            .map(|i| {
                let a = std::f64::consts::TAU * i as f64 / 14.0;
                Point3::new(x, ry * a.cos(), cz + rz * a.sin())
            })
            .collect()
    };
    ConvexPart::loft(vec![ring(x[0]), ring(x[1])], albedo)
}

/// A car's lower body: a loft of rounded rings from the sill to the belt line.
fn lower_body(hl: f64, hw: f64, belt: f64, paint: [f32; 3]) -> ConvexPart {
    ConvexPart::loft(
        vec![
            rounded_ring(0.0, hl - 0.10, hw - 0.05, 0.30, 0.20),
            rounded_ring(0.0, hl, hw, 0.35, 0.45),
            rounded_ring(0.0, hl - 0.04, hw - 0.02, 0.35, belt),
        ],
        paint,
    )
}

/// A glasshouse from the belt line (`[x0, x1]` long) to the roof (`[r0, r1]`), inset `inset`
/// from the sides at the roof, with a painted roof skin on top.
fn cabin(x: [f64; 2], r: [f64; 2], hw: f64, belt: f64, h: f64, inset: f64) -> Vec<ConvexPart> {
    let ring = |a: [f64; 2], w: f64, z: f64| {
        rounded_ring((a[0] + a[1]) / 2.0, (a[1] - a[0]) / 2.0, w, 0.18, z)
    };
    vec![ConvexPart::loft(
        vec![ring(x, hw - 0.08, belt), ring(r, hw - inset, h)],
        GLASS,
    )]
}

/// Door mirrors at `x`, sticking out `reach` beyond the body's side.
fn mirrors(x: f64, hw: f64, belt: f64, reach: f64, paint: [f32; 3]) -> Vec<ConvexPart> {
    [1.0, -1.0]
        .map(|s: f64| {
            let (a, b) = (s * (hw - 0.02), s * (hw + reach));
            cuboid(
                [x - 0.12, x + 0.04],
                [a.min(b), a.max(b)],
                [belt, belt + 0.16],
                paint,
            )
        })
        .to_vec()
}

/// Two tyres of radius `r` on an axle at `x`.
fn axle(x: f64, hw: f64, r: f64, parts: &mut Vec<ConvexPart>) {
    for sy in [1.0, -1.0] {
        parts.push(ConvexPart::wheel(
            Point3::new(x, sy * (hw - 0.14), r),
            r,
            0.12,
            12,
            TYRE,
        ));
    }
}

fn car_built(
    parts: Vec<ConvexPart>,
    details: Vec<ConvexPart>,
    paint: [f32; 3],
    kind: &'static str,
) -> Built {
    Built {
        parts,
        details,
        paint,
        kind,
    }
}

fn hatchback<R: Rng>(rng: &mut R) -> Built {
    let (l, w, h) = (
        rng.gen_range(3.7..4.3),
        rng.gen_range(1.68..1.80),
        rng.gen_range(1.44..1.56),
    );
    let paint = pick(rng, &PAINT);
    let (hl, hw, belt) = (l / 2.0, w / 2.0, 0.62 * h);
    let mut parts = vec![lower_body(hl, hw, belt, paint)];
    // The cabin reaches the blunt tail.
    parts.extend(cabin(
        [-hl + 0.15, 0.22 * l],
        [-hl + 0.30, -0.02 * l],
        hw,
        belt,
        h,
        0.18,
    ));
    wheels(l, w, 0.30, 0.62, &mut parts);
    let details = mirrors(0.20 * l, hw, belt, 0.17, paint);
    car_built(parts, details, paint, "hatchback")
}

fn wagon<R: Rng>(rng: &mut R) -> Built {
    let (l, w, h) = (
        rng.gen_range(4.6..4.95),
        rng.gen_range(1.78..1.86),
        rng.gen_range(1.45..1.52),
    );
    let paint = pick(rng, &PAINT);
    let (hl, hw, belt) = (l / 2.0, w / 2.0, 0.6 * h);
    let mut parts = vec![lower_body(hl, hw, belt, paint)];
    parts.extend(cabin(
        [-hl + 0.2, 0.2 * l],
        [-hl + 0.3, -0.02 * l],
        hw,
        belt,
        h,
        0.17,
    ));
    // Roof rails, and a roof box on some.
    for s in [1.0, -1.0] {
        let y = s * (hw - 0.2);
        parts.push(cuboid(
            [-hl + 0.4, 0.1 * l],
            [y - 0.03, y + 0.03],
            [h, h + 0.06],
            CHROME,
        ));
    }
    if rng.gen_bool(0.5) {
        parts.push(ConvexPart::loft(
            vec![
                rounded_ring(-0.1 * l, 0.9, 0.42, 0.2, h + 0.06),
                rounded_ring(-0.1 * l, 0.8, 0.38, 0.2, h + 0.45),
            ],
            DARK,
        ));
    }
    wheels(l, w, 0.32, 0.85, &mut parts);
    let details = mirrors(0.19 * l, hw, belt, 0.18, paint);
    car_built(parts, details, paint, "wagon")
}

fn suv<R: Rng>(rng: &mut R) -> Built {
    let (l, w, h) = (
        rng.gen_range(4.3..4.9),
        rng.gen_range(1.80..1.95),
        rng.gen_range(1.62..1.80),
    );
    let paint = pick(rng, &PAINT);
    let (hl, hw, belt) = (l / 2.0, w / 2.0, 0.58 * h);
    let mut parts = vec![ConvexPart::loft(
        vec![
            rounded_ring(0.0, hl - 0.08, hw - 0.04, 0.25, 0.32),
            rounded_ring(0.0, hl, hw, 0.28, 0.55),
            rounded_ring(0.0, hl - 0.02, hw - 0.02, 0.28, belt),
        ],
        paint,
    )];
    parts.extend(cabin(
        [-hl + 0.12, 0.2 * l],
        [-hl + 0.22, 0.0],
        hw,
        belt,
        h,
        0.12,
    ));
    // A bull bar on some (part of the length), a spare wheel on the tailgate of others.
    let bar = rng.gen_bool(0.4);
    if bar {
        parts.push(cuboid([hl, hl + 0.12], [-0.62, 0.62], [0.30, 0.95], CHROME));
    } else if rng.gen_bool(0.5) {
        parts.push(ConvexPart::wheel(
            Point3::new(-hl - 0.12, 0.0, 0.85),
            0.36,
            0.12,
            12,
            TYRE,
        ));
        // The wheel stands upright across the tailgate: turned about z by a quarter.
        if let Some(p) = parts.last_mut() {
            for ring in &mut p.rings {
                for v in ring.iter_mut() {
                    let (dx, dy) = (v.x + hl + 0.12, v.y);
                    *v = Point3::new(-hl - 0.12 + dy, -dx, v.z);
                }
            }
        }
    }
    wheels(l, w, 0.37, 0.78, &mut parts);
    let details = mirrors(0.2 * l, hw, belt, 0.2, paint);
    car_built(parts, details, paint, "suv")
}

fn van<R: Rng>(rng: &mut R) -> Built {
    let (l, w, h) = (
        rng.gen_range(4.8..5.4),
        rng.gen_range(1.88..2.02),
        rng.gen_range(1.75..2.05),
    );
    let paint = pick(rng, &PAINT);
    let (hl, hw) = (l / 2.0, w / 2.0);
    let bonnet = 0.9;
    let mut parts = vec![
        // The short bonnet.
        ConvexPart::loft(
            vec![
                rounded_ring(hl - bonnet / 2.0, bonnet / 2.0, hw - 0.04, 0.25, 0.30),
                rounded_ring(hl - bonnet / 2.0, bonnet / 2.0, hw - 0.04, 0.25, 1.0),
            ],
            paint,
        ),
        // The tall box behind it, windscreen sloping back over the bonnet's end.
        ConvexPart::loft(
            vec![
                rounded_ring(-bonnet / 2.0, hl - bonnet / 2.0, hw, 0.2, 0.30),
                rounded_ring(-bonnet / 2.0, hl - bonnet / 2.0, hw, 0.2, 1.0),
                rounded_ring(
                    -bonnet / 2.0 - 0.1,
                    hl - bonnet / 2.0 - 0.1,
                    hw - 0.06,
                    0.2,
                    h,
                ),
            ],
            paint,
        ),
        cuboid(
            [-hl + 0.3, hl - bonnet - 0.5],
            [-hw - 0.005, hw + 0.005],
            [1.05, 1.45],
            GLASS,
        ),
    ];
    wheels(l, w, 0.33, 0.78, &mut parts);
    let details = mirrors(hl - bonnet - 0.05, hw, 1.0, 0.22, DARK);
    car_built(parts, details, paint, "van")
}

fn pickup<R: Rng>(rng: &mut R) -> Built {
    let (l, w, h) = (
        rng.gen_range(5.2..5.9),
        rng.gen_range(1.85..2.02),
        rng.gen_range(1.75..1.92),
    );
    let paint = pick(rng, &PAINT);
    let (hl, hw) = (l / 2.0, w / 2.0);
    let (bonnet, cab, bed) = (1.5, 1.8, l - 3.3);
    let x_cab = hl - bonnet;
    let mut parts = vec![
        ConvexPart::loft(
            vec![
                rounded_ring(hl - bonnet / 2.0, bonnet / 2.0, hw - 0.04, 0.25, 0.42),
                rounded_ring(hl - bonnet / 2.0, bonnet / 2.0, hw - 0.02, 0.25, 1.15),
            ],
            paint,
        ),
        cuboid([x_cab - cab, x_cab], [-hw, hw], [0.42, 1.2], paint),
        ConvexPart::loft(
            vec![
                rounded_ring(x_cab - cab / 2.0, cab / 2.0, hw - 0.06, 0.15, 1.2),
                rounded_ring(
                    x_cab - cab / 2.0 - 0.1,
                    cab / 2.0 - 0.25,
                    hw - 0.15,
                    0.15,
                    h,
                ),
            ],
            GLASS,
        ),
        // The open bed: floor, two side walls, the tailgate.
        cuboid([-hl, -hl + bed], [-hw, hw], [0.55, 0.75], paint),
    ];
    let wall = 1.25;
    for s in [1.0, -1.0] {
        let y = s * (hw - 0.04);
        parts.push(cuboid(
            [-hl, -hl + bed],
            [y - 0.04, y + 0.04],
            [0.75, wall],
            paint,
        ));
    }
    parts.push(cuboid([-hl, -hl + 0.06], [-hw, hw], [0.75, wall], paint));
    wheels(l, w, 0.39, 0.95, &mut parts);
    let details = mirrors(x_cab - 0.1, hw, 1.2, 0.24, CHROME);
    car_built(parts, details, paint, "pickup")
}

fn fastback<R: Rng>(rng: &mut R) -> Built {
    let (l, w, h) = (
        rng.gen_range(4.5..5.1),
        rng.gen_range(1.78..1.90),
        rng.gen_range(1.36..1.48),
    );
    let paint = pick(rng, &PAINT);
    let (hl, hw, belt) = (l / 2.0, w / 2.0, 0.62 * h);
    let mut parts = vec![lower_body(hl, hw, belt, paint)];
    // A long bonnet, the roof sloping down to the boot lid.
    parts.extend(cabin(
        [-0.38 * l, 0.14 * l],
        [-0.22 * l, -0.04 * l],
        hw,
        belt,
        h,
        0.2,
    ));
    wheels(l, w, 0.33, 0.85, &mut parts);
    let details = mirrors(0.12 * l, hw, belt, 0.16, paint);
    car_built(parts, details, paint, "fastback")
}

/// A cab: the lower body to 1.5 m, glass above it, a roof; front face at `x_front`.
fn cab(x_front: f64, len: f64, hw: f64, top: f64, paint: [f32; 3]) -> Vec<ConvexPart> {
    let cx = x_front - len / 2.0;
    vec![
        cuboid([x_front - len, x_front], [-hw, hw], [0.5, 1.5], paint),
        ConvexPart::loft(
            vec![
                rounded_ring(cx, len / 2.0, hw - 0.02, 0.15, 1.5),
                rounded_ring(cx - 0.1, len / 2.0 - 0.12, hw - 0.08, 0.15, top - 0.15),
            ],
            GLASS,
        ),
        ConvexPart::loft(
            vec![
                rounded_ring(cx - 0.1, len / 2.0 - 0.12, hw - 0.08, 0.15, top - 0.15),
                rounded_ring(cx - 0.12, len / 2.0 - 0.16, hw - 0.1, 0.15, top),
            ],
            paint,
        ),
    ]
}

fn box_truck<R: Rng>(rng: &mut R) -> Built {
    let (l, w, h) = (
        rng.gen_range(6.5..9.0),
        rng.gen_range(2.35..2.55),
        rng.gen_range(3.3..3.7),
    );
    let paint = pick(rng, &PAINT);
    let cargo = pick(
        rng,
        &[[0.93, 0.93, 0.90], [0.45, 0.45, 0.48], [0.60, 0.20, 0.10]],
    );
    let (hl, hw) = (l / 2.0, w / 2.0);
    // A separate cab, narrower and lower than the box, 0.4 m in front of it.
    let cab_len = rng.gen_range(1.8..2.1);
    let mut parts = cab(hl, cab_len, hw - 0.1, 2.7, paint);
    parts.push(cuboid(
        [-hl, hl - cab_len - 0.4],
        [-hw, hw],
        [1.0, h],
        cargo,
    ));
    parts.push(cuboid(
        [-hl + 0.4, hl - cab_len],
        [-hw + 0.4, hw - 0.4],
        [0.5, 1.0],
        DARK,
    ));
    wheels(l, w, 0.48, 1.1, &mut parts);
    let details = mirrors(hl - 0.4, hw - 0.1, 1.6, 0.25, DARK);
    car_built(parts, details, paint, "box_truck")
}

/// A conventional (hooded) truck: a bonnet before the cab, then a tank or a flatbed.
fn hooded<R: Rng>(rng: &mut R, tank: bool) -> Built {
    let (l, w) = (rng.gen_range(8.0..10.5), rng.gen_range(2.4..2.55));
    let paint = pick(rng, &PAINT);
    let (hl, hw) = (l / 2.0, w / 2.0);
    let bonnet = rng.gen_range(1.4..1.8);
    let cab_top = rng.gen_range(2.8..3.1);
    let mut parts = vec![ConvexPart::loft(
        vec![
            rounded_ring(hl - bonnet / 2.0, bonnet / 2.0, hw - 0.25, 0.2, 0.5),
            rounded_ring(
                hl - bonnet / 2.0 - 0.05,
                bonnet / 2.0 - 0.05,
                hw - 0.3,
                0.2,
                1.6,
            ),
        ],
        paint,
    )];
    let x_cab = hl - bonnet;
    parts.extend(cab(x_cab, 2.0, hw, cab_top, paint));
    let x_load = x_cab - 2.2;
    if tank {
        let r = rng.gen_range(1.0..1.15);
        parts.push(x_cylinder([-hl, x_load], 1.1 + r, hw - 0.02, r, CHROME));
    } else {
        parts.push(cuboid([-hl, x_load], [-hw, hw], [1.0, 1.25], DARK));
        // A load on the deck: crates or a machine, lower than the cab.
        let top = rng.gen_range(1.8..2.6);
        let len = rng.gen_range(0.4..0.8) * (x_load + hl);
        parts.push(cuboid(
            [-hl + 0.3, -hl + 0.3 + len],
            [-hw + 0.2, hw - 0.2],
            [1.25, top],
            pick(rng, &PAINT),
        ));
    }
    wheels(l, w, 0.5, 1.0, &mut parts);
    let details = mirrors(x_cab - 0.3, hw, 1.7, 0.25, CHROME);
    car_built(
        parts,
        details,
        paint,
        if tank { "tanker" } else { "flatbed" },
    )
}

/// A semi-tractor and its trailer, taken rigid (straight driving).
fn semi<R: Rng>(rng: &mut R) -> Built {
    let (l, w, h) = (
        rng.gen_range(15.0..16.5),
        rng.gen_range(2.5..2.55),
        rng.gen_range(3.8..4.0),
    );
    let paint = pick(rng, &PAINT);
    let (hl, hw) = (l / 2.0, w / 2.0);
    let mut parts = cab(hl, 2.3, hw, 3.2, paint);
    parts.push(cuboid(
        [hl - 3.6, hl - 2.3],
        [-hw + 0.3, hw - 0.3],
        [0.5, 1.2],
        DARK,
    ));
    let trailer = l - 3.3;
    parts.push(cuboid(
        [-hl, -hl + trailer],
        [-hw, hw],
        [1.25, h],
        [0.9, 0.9, 0.88],
    ));
    // The tractor's steer and drive axles, the trailer's tandem.
    for x in [hl - 1.1, hl - 4.4, -hl + 1.3, -hl + 2.6] {
        axle(x, hw, 0.5, &mut parts);
    }
    let details = mirrors(hl - 0.4, hw, 1.8, 0.25, DARK);
    car_built(parts, details, paint, "semi_trailer")
}

fn city_bus<R: Rng>(rng: &mut R) -> Built {
    let (l, w, h) = (
        rng.gen_range(10.5..12.2),
        rng.gen_range(2.50..2.55),
        rng.gen_range(2.85..3.0),
    );
    let paint = pick(rng, &PAINT);
    let (hl, hw) = (l / 2.0, w / 2.0);
    let mut parts = vec![
        ConvexPart::loft(
            vec![
                rounded_ring(0.0, hl - 0.03, hw - 0.03, 0.35, 0.25),
                rounded_ring(0.0, hl, hw, 0.4, 0.9),
            ],
            paint,
        ),
        ConvexPart::loft(
            vec![
                rounded_ring(0.0, hl, hw, 0.4, 0.9),
                rounded_ring(0.0, hl - 0.05, hw - 0.03, 0.4, 2.5),
            ],
            GLASS,
        ),
        ConvexPart::loft(
            vec![
                rounded_ring(0.0, hl - 0.05, hw - 0.03, 0.4, 2.5),
                rounded_ring(0.0, hl - 0.2, hw - 0.15, 0.4, h - 0.3),
            ],
            paint,
        ),
        // Roof pods (air conditioning, batteries).
        cuboid(
            [-0.3 * l, 0.15 * l],
            [-0.8, 0.8],
            [h - 0.3, h],
            [0.8, 0.8, 0.8],
        ),
    ];
    wheels(l, w, 0.5, 2.6, &mut parts);
    let details = mirrors(hl - 0.1, hw, 2.0, 0.3, DARK);
    car_built(parts, details, paint, "city_bus")
}

fn coach<R: Rng>(rng: &mut R) -> Built {
    let (l, w, h) = (
        rng.gen_range(12.0..13.8),
        rng.gen_range(2.50..2.55),
        rng.gen_range(3.5..3.9),
    );
    let paint = pick(rng, &PAINT);
    let (hl, hw) = (l / 2.0, w / 2.0);
    let deck = 1.8;
    let mut parts = vec![
        ConvexPart::loft(
            vec![
                rounded_ring(0.0, hl - 0.05, hw - 0.05, 0.3, 0.35),
                rounded_ring(0.0, hl, hw, 0.35, deck),
            ],
            paint,
        ),
        ConvexPart::loft(
            vec![
                rounded_ring(0.0, hl, hw, 0.35, deck),
                rounded_ring(-0.1, hl - 0.3, hw - 0.08, 0.5, h),
            ],
            GLASS,
        ),
    ];
    wheels(l, w, 0.52, 2.7, &mut parts);
    let details = mirrors(hl - 0.1, hw, 2.2, 0.35, DARK);
    car_built(parts, details, paint, "coach")
}

/// A pedestrian, a third with a backpack, a third with a shoulder bag.
fn pedestrian<R: Rng>(rng: &mut R) -> Built {
    let h = rng.gen_range(1.50..1.95);
    let mut parts = Vec::new();
    let top = person(rng, 0.0, 0.0, h, false, &mut parts);
    let bag = pick(rng, &CLOTHES);
    let kind = match rng.gen_range(0..3) {
        0 => {
            parts.push(cuboid(
                [-0.34, -0.12],
                [-0.16, 0.16],
                [0.52 * h, 0.8 * h],
                bag,
            ));
            "pedestrian_backpack"
        }
        1 => {
            parts.push(cuboid(
                [-0.12, 0.12],
                [0.30, 0.40],
                [0.45 * h, 0.62 * h],
                bag,
            ));
            "pedestrian_bag"
        }
        _ => "pedestrian",
    };
    car_built(parts, Vec::new(), top, kind)
}

/// A bicyclist or a motorcyclist on another frame geometry, the motorcycle with a top case.
fn rider<R: Rng>(rng: &mut R, motor: bool) -> Built {
    let (r, axle) = if motor {
        (rng.gen_range(0.30..0.34), rng.gen_range(0.70..0.78))
    } else {
        (rng.gen_range(0.33..0.36), rng.gen_range(0.50..0.56))
    };
    let frame = pick(rng, &PAINT);
    let mut parts = Vec::new();
    for sx in [1.0, -1.0] {
        parts.push(ConvexPart::wheel(
            Point3::new(sx * axle, 0.0, r),
            r,
            if motor { 0.08 } else { 0.02 },
            16,
            TYRE,
        ));
    }
    if motor {
        parts.push(cuboid([-0.55, 0.55], [-0.18, 0.18], [0.3, 0.8], frame));
        parts.push(cuboid(
            [-axle - 0.1, -axle + 0.3],
            [-0.2, 0.2],
            [0.85, 1.2],
            DARK,
        ));
    } else {
        parts.push(cuboid([-axle, axle], [-0.03, 0.03], [0.35, 0.55], frame));
    }
    let hb = if motor { 0.42 } else { 0.28 };
    let hx = if motor { 0.5 } else { 0.40 };
    parts.push(cuboid(
        [hx - 0.03, hx + 0.03],
        [-hb, hb],
        [0.95, 1.02],
        TYRE,
    ));
    let h = if motor {
        rng.gen_range(1.45..1.65)
    } else {
        rng.gen_range(1.60..1.90)
    };
    let saddle = if motor { 0.8 } else { 0.88 };
    let top = person(rng, -0.15, saddle, h, true, &mut parts);
    car_built(
        parts,
        Vec::new(),
        top,
        if motor { "motorcyclist" } else { "bicyclist" },
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::shapes::{body_of, BodyFamily};
    use rand::SeedableRng;

    #[test]
    fn every_body_type_is_drawn_and_has_a_plausible_tight_box() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let mut kinds = std::collections::BTreeSet::new();
        for class in RoadUserClass::ALL {
            for _ in 0..60 {
                let b = body_of(BodyFamily::Varied, class, &mut rng);
                kinds.insert(b.kind);
                let (l, w, h) = (b.length_m, b.width_m, b.height_m);
                let (min, max) = b.mesh.bounds();
                assert!(min.z.abs() < 1e-9, "{} on the ground: {}", b.kind, min.z);
                let ok = match class {
                    RoadUserClass::Car => {
                        (3.6..6.0).contains(&l)
                            && (1.6..2.1).contains(&w)
                            && (1.3..2.1).contains(&h)
                    }
                    RoadUserClass::Truck => {
                        (6.4..16.6).contains(&l)
                            && (2.3..2.6).contains(&w)
                            && (2.2..4.1).contains(&h)
                    }
                    RoadUserClass::Bus => {
                        (10.4..13.9).contains(&l)
                            && (2.4..2.6).contains(&w)
                            && (2.8..4.0).contains(&h)
                    }
                    RoadUserClass::Pedestrian => l < 0.7 && w < 0.9 && (1.45..2.0).contains(&h),
                    _ => (1.4..2.3).contains(&l) && w < 1.0 && (1.4..2.0).contains(&h),
                };
                assert!(ok, "{}: {l:.2} x {w:.2} x {h:.2}", b.kind);
                // Vehicles' mirrors stick out of the tight box; nothing else does.
                let wider = (max.y - min.y) - w;
                if matches!(
                    class,
                    RoadUserClass::Car | RoadUserClass::Bus | RoadUserClass::Truck
                ) {
                    assert!(wider > 0.2, "{} mirrors: {wider}", b.kind);
                } else {
                    assert!(wider.abs() < 1e-9, "{}", b.kind);
                }
            }
        }
        let want = [
            "hatchback",
            "wagon",
            "suv",
            "van",
            "pickup",
            "fastback",
            "box_truck",
            "tanker",
            "flatbed",
            "semi_trailer",
            "city_bus",
            "coach",
            "pedestrian",
            "pedestrian_backpack",
            "pedestrian_bag",
            "bicyclist",
            "motorcyclist",
        ];
        for k in want {
            assert!(kinds.contains(k), "{k} never drawn: {kinds:?}");
        }
    }
}
