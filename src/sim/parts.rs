//! What the simulator's bodies are built from: rounded rings, wheels, a person, paints.

use crate::geometry::ConvexPart;
use nalgebra::{Point3, Vector3};
use rand::Rng;

/// What a body builder makes: the parts the tight box is taken of, details outside it (mirrors:
/// a vehicle's width is quoted without them), the main paint and the body type.
pub(super) struct Built {
    pub parts: Vec<ConvexPart>,
    pub details: Vec<ConvexPart>,
    pub paint: [f32; 3],
    pub kind: &'static str,
}

pub(super) const GLASS: [f32; 3] = [0.10, 0.13, 0.17];

pub(super) const TYRE: [f32; 3] = [0.05, 0.05, 0.05];

/// A rounded rectangle ring at height z: `[cx - hl, cx + hl] x [-hw, hw]`, corner radius `r`.
pub(super) fn rounded_ring(cx: f64, hl: f64, hw: f64, r: f64, z: f64) -> Vec<Point3<f64>> {
    let r = r.min(hl).min(hw);
    let mut ring = Vec::with_capacity(16);
    let corners = [
        (cx + hl - r, hw - r, 0.0),
        (cx - hl + r, hw - r, 90.0),
        (cx - hl + r, -hw + r, 180.0),
        (cx + hl - r, -hw + r, 270.0),
    ];
    for (ccx, ccy, a0) in corners {
        for k in 0..=3 {
            let a = (a0 + 30.0 * k as f64).to_radians();
            ring.push(Point3::new(ccx + r * a.cos(), ccy + r * a.sin(), z));
        }
    }
    ring
}

pub(super) fn pick<R: Rng>(rng: &mut R, palette: &[[f32; 3]]) -> [f32; 3] {
    palette[rng.gen_range(0..palette.len())]
}

pub(super) const CLOTHES: [[f32; 3]; 7] = [
    [0.10, 0.12, 0.25],
    [0.55, 0.10, 0.10],
    [0.15, 0.15, 0.15],
    [0.75, 0.75, 0.72],
    [0.20, 0.40, 0.25],
    [0.60, 0.45, 0.25],
    [0.35, 0.30, 0.55],
];

const SKIN: [[f32; 3]; 3] = [[0.80, 0.62, 0.50], [0.55, 0.38, 0.27], [0.35, 0.24, 0.17]];

pub(super) fn wheels(l: f64, w: f64, r: f64, inset_x: f64, parts: &mut Vec<ConvexPart>) {
    for sx in [1.0, -1.0] {
        for sy in [1.0, -1.0] {
            parts.push(ConvexPart::wheel(
                Point3::new(sx * (l / 2.0 - inset_x), sy * (w / 2.0 - 0.14), r),
                r,
                0.12,
                12,
                TYRE,
            ));
        }
    }
}

/// Legs, torso, arms and head of a person standing at `x` (body frame), with overall height `h`.
pub(super) fn person<R: Rng>(
    rng: &mut R,
    x: f64,
    z0: f64,
    h: f64,
    seated: bool,
    parts: &mut Vec<ConvexPart>,
) -> [f32; 3] {
    let top = pick(rng, &CLOTHES);
    let trousers = pick(rng, &CLOTHES);
    let skin = pick(rng, &SKIN);
    let hip = z0 + if seated { 0.25 } else { 0.47 * (h - z0) };
    let shoulder = z0 + 0.82 * (h - z0);
    let head_r = 0.11;
    if seated {
        // Thighs forward, shins down to the pedals.
        for sy in [0.12, -0.12] {
            parts.push(ConvexPart::cuboid(
                Point3::new(x - 0.05, sy - 0.07, hip - 0.1),
                Point3::new(x + 0.35, sy + 0.07, hip + 0.05),
                trousers,
            ));
            parts.push(ConvexPart::cuboid(
                Point3::new(x + 0.22, sy - 0.06, hip - 0.55),
                Point3::new(x + 0.36, sy + 0.06, hip - 0.05),
                trousers,
            ));
        }
    } else {
        for sy in [0.10, -0.10] {
            parts.push(ConvexPart::elliptic_prism(
                Point3::new(x, sy, 0.0),
                0.09,
                0.075,
                z0,
                hip,
                8,
                trousers,
            ));
        }
    }
    let lean = if seated { 0.18 } else { 0.0 };
    let ellipse = |cx: f64, rx: f64, ry: f64, z: f64| -> Vec<Point3<f64>> {
        (0..10)
            .map(|i| {
                let a = std::f64::consts::TAU * i as f64 / 10.0;
                Point3::new(cx + rx * a.cos(), ry * a.sin(), z)
            })
            .collect()
    };
    parts.push(ConvexPart::loft(
        vec![
            ellipse(x, 0.12, 0.17, hip),
            ellipse(x + lean, 0.12, 0.21, shoulder),
        ],
        top,
    ));
    for sy in [0.26, -0.26] {
        parts.push(ConvexPart::loft(
            vec![
                ellipse(x + lean * 0.3, 0.05, 0.05, z0 + 0.45 * (h - z0))
                    .iter()
                    .map(|p| p + Vector3::new(0.0, sy, 0.0))
                    .collect(),
                ellipse(x + lean, 0.05, 0.05, shoulder)
                    .iter()
                    .map(|p| p + Vector3::new(0.0, sy * 0.85, 0.0))
                    .collect(),
            ],
            top,
        ));
    }
    parts.push(ConvexPart::spheroid(
        Point3::new(x + lean, 0.0, h - head_r),
        Vector3::new(0.10, 0.09, head_r),
        6,
        10,
        skin,
    ));
    top
}
