//! Road-user bodies: each class's shape inside its tight box and its size prior, the models
//! that the blob decomposition (`masks::decompose`) and the box stage (`boxes`) both fit.

use crate::domain::RoadUserClass;
use crate::geometry::box3d::{ShapeModel, ShapePart, SizePrior};

fn part(x: [f64; 2], y: [f64; 2], z: [f64; 2]) -> ShapePart {
    ShapePart {
        x,
        y,
        z,
        x_m: [0.0, 0.0],
    }
}

/// A box body with plan corners chamfered by `cl`, `cw` (fractions of length and width), from
/// `z0` to `z1`.
fn chamfered(cl: f64, cw: f64, z: [f64; 2]) -> [ShapePart; 2] {
    [
        part([-0.5, 0.5], [-0.5 + cw, 0.5 - cw], z),
        part([-0.5 + cl, 0.5 - cl], [-0.5, 0.5], z),
    ]
}

/// The default shape of each class inside its tight box (see [`ShapeModel`]), from typical
/// proportions, not from any one scene:
///
/// - **car**: a mid-size sedan (about 4.8 x 1.84 x 1.45 m): tyres on the ground over the
///   wheelbase plus tyre radius (72 % of the length) and 90 % of the width; the body from 12 to
///   45 % of the height over the whole footprint with plan corners of about 0.4 m radius
///   (chamfers of 5 % of the length, 13 % of the width), curving in to the shoulder at the belt
///   line (65 % of the height, 96 % of the length, 95 % of the width); the glasshouse from the
///   belt line (55 % of the length, 88 % of the width, centred 5 % behind the middle) to a roof
///   of 37 % x 72 %, centred 7 % behind.
/// - **bus**: a box from 10 % of the height (floor and skirts), wheels inset by the overhangs.
/// - **truck**: a rigid box truck: a 2.2 m cab in front up to 80 % of the height, the cargo box
///   from 30 % of the height behind it after a 0.2 m gap, the chassis under the box, and tyres
///   meeting the ground 1.2 m in from either end (a cab-over's front axle; the rear overhang is
///   taken the same): with the tyres 8 % in from the ends, the contact the lower tangents
///   touch lies 0.6 m too far out on a 7-m truck (boxes 10 % short, 11 % wide).
/// - **pedestrian**: anthropometric proportions (Drillis & Contini): legs to the hip at 53 % of
///   the stature across 64 % of the box width (hips), trunk and arms to the shoulders at 82 %
///   across all of it, the head across 30 % and 66 % of the depth.
/// - **bicyclist, motorcyclist**: the two-wheeler (narrow: 20 % of the width) to 50 % of the
///   height over the whole length; the rider's trunk across half the width and the handlebar
///   across all of it above.
pub fn default_shape(class: RoadUserClass) -> ShapeModel {
    let parts = match class {
        RoadUserClass::Car => {
            let mut v = vec![part([-0.36, 0.36], [-0.45, 0.45], [0.0, 0.0])];
            v.extend(chamfered(0.05, 0.13, [0.12, 0.45]));
            // The shoulder: body sides and ends curve in towards the belt line.
            v.extend(chamfered(0.06, 0.15, [0.65, 0.65]).map(|p| ShapePart {
                x: [p.x[0] * 0.96, p.x[1] * 0.96],
                y: [p.y[0] * 0.95, p.y[1] * 0.95],
                ..p
            }));
            v.push(part([-0.325, 0.225], [-0.44, 0.44], [0.65, 0.65]));
            v.push(part([-0.255, 0.115], [-0.36, 0.36], [1.0, 1.0]));
            v
        }
        RoadUserClass::Bus => vec![
            part([-0.34, 0.34], [-0.45, 0.45], [0.0, 0.0]),
            part([-0.5, 0.5], [-0.5, 0.5], [0.1, 1.0]),
        ],
        RoadUserClass::Truck => vec![
            ShapePart {
                x_m: [1.2, -1.2],
                ..part([-0.5, 0.5], [-0.45, 0.45], [0.0, 0.0])
            },
            ShapePart {
                x_m: [0.0, -2.4],
                ..part([-0.5, 0.5], [-0.5, 0.5], [0.3, 1.0])
            },
            ShapePart {
                x_m: [-2.2, 0.0],
                ..part([0.5, 0.5], [-0.48, 0.48], [0.14, 0.8])
            },
            ShapePart {
                x_m: [0.3, -2.2],
                ..part([-0.5, 0.5], [-0.35, 0.35], [0.14, 0.3])
            },
        ],
        RoadUserClass::Pedestrian => vec![
            part([-0.4, 0.4], [-0.32, 0.32], [0.0, 0.53]),
            part([-0.5, 0.5], [-0.5, 0.5], [0.53, 0.82]),
            part([-0.33, 0.33], [-0.15, 0.15], [0.82, 1.0]),
        ],
        RoadUserClass::Bicyclist | RoadUserClass::Motorcyclist => vec![
            part([-0.5, 0.5], [-0.1, 0.1], [0.0, 0.5]),
            part([-0.3, 0.1], [-0.25, 0.25], [0.5, 1.0]),
            part([0.2, 0.3], [-0.5, 0.5], [0.6, 0.66]),
        ],
    };
    ShapeModel { parts }
}

/// The default size prior of each class (see [`SizePrior`]), from typical sizes: it decides
/// only where the tangent lines do not. A car seen from straight behind shows its width and
/// height but hardly its length (the roof's far edge moves a few pixels for a metre of
/// length); a pedestrian's depth and breadth are a few pixels at 30 m. The means are
/// [`RoadUserClass::typical_size_m`], the middle of each class's sizes. Cars 4.5 +- 0.5 m long,
/// 1.8 +- 0.15 m wide, 1.5 +- 0.2 m high; buses 11.75 +- 1.5 x 2.52 +- 0.1 x 3.1 +- 0.3 m;
/// trucks 7.75 +- 2 x 2.4 +- 0.1 x 3.15 +- 0.5 m; pedestrians 0.3 +- 0.08 m deep, 0.55 +- 0.1
/// m across the elbows; two-wheelers 1.9 +- 0.3 m long, 0.7 +- 0.15 m across the handlebar.
/// Heights of pedestrians and two-wheelers are left to the data (sigma 10 m).
pub fn default_prior(class: RoadUserClass) -> Option<SizePrior> {
    let sigma_m = match class {
        RoadUserClass::Car => [0.5, 0.15, 0.2],
        RoadUserClass::Bus => [1.5, 0.1, 0.3],
        RoadUserClass::Truck => [2.0, 0.1, 0.5],
        RoadUserClass::Pedestrian => [0.08, 0.1, 10.0],
        RoadUserClass::Bicyclist | RoadUserClass::Motorcyclist => [0.3, 0.15, 10.0],
    };
    Some(SizePrior {
        mean_m: class.typical_size_m(),
        sigma_m,
    })
}
