//! Road-user bodies: the catalogue of body types per class ([`catalogue`]: a sedan, an SUV, a
//! van, a hooded tanker, a coach, ...), each a shape inside its tight box with its own size
//! prior and prior weight, and a road user's belief over its class's types ([`BodyBelief`]).
//! The box stage (`boxes`) fits them and the tracker keeps each road user's belief; the blob
//! decomposition (`masks::decompose`) splits blobs by each class's first type
//! ([`default_shape`]).
//!
//! The choice is a Bayesian model selection: the posterior of type `e` after views `v` is
//! `p(e) prod_v L_v(e)^t`, with `p(e)` the catalogue's weight, `L_v(e)` how well the box fitted
//! as `e` explains view `v`'s silhouette (`boxes::body_log_likelihood`: its tangent and size-prior
//! residuals and its outline's distance from the silhouette, as Gaussian errors) and `t`
//! ([`EVIDENCE_TEMPER`]) the share of a frame that is independent evidence. Once one type holds
//! [`SETTLED_PROBABILITY`] the box stage fits only it.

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

/// One body type of the fitting catalogue: its shape inside the tight box (proportions of the
/// box, with a few parts fixed in metres: a cab, a bonnet), the size prior of that type, and
/// its prior probability among its class's types.
#[derive(Clone, Debug, PartialEq)]
pub struct BodyEntry {
    /// The body type (`sedan`, `suv`, `box_truck`, ...).
    pub name: &'static str,
    /// Its class.
    pub class: RoadUserClass,
    /// Its shape inside its tight box.
    pub shape: ShapeModel,
    /// Its size prior: the type's typical size and spread.
    pub prior: SizePrior,
    /// Prior probability among the class's entries (they sum to 1 per class).
    pub weight: f64,
}

/// A car shape from its proportions: tyres over `tyres` of the length, the body full length
/// from `sill` to `belt` (fractions of the height; plan corners chamfered 5 % x 13 %), and the
/// glasshouse from the belt line (`cabin`, fractions of the length, 88 % of the width) to the
/// roof (`roof`, `roof_w` of the width).
fn car_shape(
    tyres: f64,
    sill: f64,
    belt: f64,
    cabin: [f64; 2],
    roof: [f64; 2],
    roof_w: f64,
) -> ShapeModel {
    let mut v = vec![part([-tyres / 2.0, tyres / 2.0], [-0.45, 0.45], [0.0, 0.0])];
    v.extend(chamfered(0.05, 0.13, [sill, belt]));
    v.push(part(cabin, [-0.44, 0.44], [belt, belt]));
    v.push(part(roof, [-roof_w / 2.0, roof_w / 2.0], [1.0, 1.0]));
    ShapeModel { parts: v }
}

fn entry(
    name: &'static str,
    class: RoadUserClass,
    shape: ShapeModel,
    (mean_m, sigma_m): ([f64; 3], [f64; 3]),
    weight: f64,
) -> BodyEntry {
    BodyEntry {
        name,
        class,
        shape,
        prior: SizePrior { mean_m, sigma_m },
        weight,
    }
}

/// The fitting catalogue of `class`: its body types, each from published typical proportions
/// and sizes (EU and US fleet ranges), not from any scene. The first entry of each class is its
/// [`default_shape`] with its [`default_prior`], the class's model when nothing chooses.
///
/// - **car**: sedan; hatchback (3.7-4.3 m, cabin to the blunt tail); wagon (the cabin to the
///   tail, 4.6-4.9 m); SUV (1.65-1.8 m high, belt line higher); van/minivan (a short bonnet, then
///   a box to the roof over 80 % of the length); pickup (bonnet and cab over 60 % of the length,
///   the open bed's walls at two thirds of the height). Weights from the US and EU new-car mix:
///   SUVs and crossovers about a half, sedans and hatchbacks a third, the rest vans, wagons and
///   pickups.
/// - **truck**: rigid box truck with a cab-over; hooded (conventional) truck with a tank or a
///   flatbed, a 1.6 m bonnet in front of the cab; semi-tractor with trailer (15-16.5 m).
/// - **bus**: city bus; coach (3.5-3.9 m high, 12-14 m).
/// - **pedestrian** without and with a bag (a backpack or a shoulder bag deepens or widens the
///   box by 0.1-0.2 m); **bicyclist**; **motorcyclist**.
pub fn catalogue(class: RoadUserClass) -> &'static [BodyEntry] {
    static CATALOGUE: std::sync::OnceLock<[Vec<BodyEntry>; 6]> = std::sync::OnceLock::new();
    &CATALOGUE.get_or_init(|| RoadUserClass::ALL.map(build_catalogue))[class.index()]
}

fn build_catalogue(class: RoadUserClass) -> Vec<BodyEntry> {
    use RoadUserClass as C;
    let first = |name, weight| BodyEntry {
        name,
        class,
        shape: default_shape(class),
        prior: default_prior(class).unwrap_or(SizePrior {
            mean_m: class.typical_size_m(),
            sigma_m: [1.0; 3],
        }),
        weight,
    };
    match class {
        C::Car => vec![
            first("sedan", 0.25),
            entry(
                "hatchback",
                C::Car,
                car_shape(0.74, 0.12, 0.62, [-0.47, 0.2], [-0.42, -0.04], 0.74),
                ([4.05, 1.75, 1.5], [0.25, 0.07, 0.08]),
                0.12,
            ),
            entry(
                "wagon",
                C::Car,
                car_shape(0.7, 0.12, 0.6, [-0.46, 0.2], [-0.43, -0.02], 0.76),
                ([4.75, 1.82, 1.52], [0.25, 0.07, 0.15]),
                0.08,
            ),
            entry(
                "suv",
                C::Car,
                car_shape(0.68, 0.18, 0.58, [-0.47, 0.2], [-0.45, 0.0], 0.84),
                ([4.6, 1.88, 1.72], [0.3, 0.08, 0.1]),
                0.35,
            ),
            entry(
                "van",
                C::Car,
                ShapeModel {
                    parts: vec![
                        part([-0.34, 0.34], [-0.45, 0.45], [0.0, 0.0]),
                        part([-0.5, 0.5], [-0.5, 0.5], [0.15, 0.5]),
                        part([-0.5, 0.3], [-0.5, 0.5], [0.5, 0.5]),
                        part([-0.48, 0.26], [-0.47, 0.47], [1.0, 1.0]),
                    ],
                },
                ([5.0, 1.95, 1.9], [0.35, 0.08, 0.15]),
                0.12,
            ),
            entry(
                "pickup",
                C::Car,
                ShapeModel {
                    parts: vec![
                        part([-0.34, 0.34], [-0.45, 0.45], [0.0, 0.0]),
                        part([-0.5, 0.5], [-0.5, 0.5], [0.22, 0.62]),
                        part([-0.5, -0.06], [-0.5, 0.5], [0.67, 0.67]),
                        part([-0.08, 0.23], [-0.46, 0.46], [0.62, 0.62]),
                        part([-0.06, 0.16], [-0.4, 0.4], [1.0, 1.0]),
                    ],
                },
                ([5.5, 1.95, 1.85], [0.3, 0.08, 0.1]),
                0.08,
            ),
        ],
        C::Truck => vec![
            first("box_truck", 0.45),
            entry(
                "hooded",
                C::Truck,
                ShapeModel {
                    parts: vec![
                        ShapePart {
                            x_m: [1.2, -1.0],
                            ..part([-0.5, 0.5], [-0.45, 0.45], [0.0, 0.0])
                        },
                        // The bonnet, the cab behind it, the load (a tank or a box) behind that.
                        ShapePart {
                            x_m: [-1.6, 0.0],
                            ..part([0.5, 0.5], [-0.35, 0.35], [0.17, 0.52])
                        },
                        ShapePart {
                            x_m: [-3.6, -1.6],
                            ..part([0.5, 0.5], [-0.5, 0.5], [0.17, 0.95])
                        },
                        ShapePart {
                            x_m: [0.0, -3.8],
                            ..part([-0.5, 0.5], [-0.5, 0.5], [0.35, 1.0])
                        },
                    ],
                },
                ([9.2, 2.5, 3.2], [1.2, 0.08, 0.35]),
                0.35,
            ),
            entry(
                "semi_trailer",
                C::Truck,
                ShapeModel {
                    parts: vec![
                        ShapePart {
                            x_m: [1.3, -1.1],
                            ..part([-0.5, 0.5], [-0.45, 0.45], [0.0, 0.0])
                        },
                        ShapePart {
                            x_m: [-2.3, 0.0],
                            ..part([0.5, 0.5], [-0.5, 0.5], [0.13, 0.82])
                        },
                        ShapePart {
                            x_m: [0.0, -3.3],
                            ..part([-0.5, 0.5], [-0.5, 0.5], [0.32, 1.0])
                        },
                    ],
                },
                ([15.8, 2.55, 3.95], [0.8, 0.05, 0.15]),
                0.2,
            ),
        ],
        C::Bus => vec![
            first("city_bus", 0.7),
            entry(
                "coach",
                C::Bus,
                ShapeModel {
                    parts: vec![
                        part([-0.3, 0.3], [-0.45, 0.45], [0.0, 0.0]),
                        part([-0.5, 0.5], [-0.5, 0.5], [0.1, 0.5]),
                        part([-0.49, 0.49], [-0.48, 0.48], [1.0, 1.0]),
                    ],
                },
                ([12.9, 2.55, 3.7], [0.8, 0.05, 0.15]),
                0.3,
            ),
        ],
        C::Pedestrian => vec![
            first("pedestrian", 0.6),
            entry(
                "pedestrian_bag",
                C::Pedestrian,
                ShapeModel {
                    parts: vec![
                        part([-0.25, 0.25], [-0.25, 0.25], [0.0, 0.5]),
                        part([-0.5, 0.5], [-0.5, 0.5], [0.5, 0.8]),
                        part([-0.2, 0.2], [-0.12, 0.12], [0.82, 1.0]),
                    ],
                },
                ([0.45, 0.7, 1.72], [0.1, 0.12, 10.0]),
                0.4,
            ),
        ],
        C::Bicyclist => vec![first("bicyclist", 1.0)],
        C::Motorcyclist => vec![first("motorcyclist", 1.0)],
    }
}

/// The most body types a class has in [`catalogue`].
pub const MAX_ENTRIES: usize = 6;

/// A frame's evidence counts this much in a [`BodyBelief`]: consecutive frames of one camera
/// share most of their silhouette's errors (the same mirrors, the same shadow edge), so a
/// frame is not an independent observation; at 0.2, five frames weigh as one.
pub const EVIDENCE_TEMPER: f64 = 0.2;

/// No body type's probability falls below this (its log is kept above `ln`), so that a belief
/// misled by a run of bad views can recover.
pub const MIN_PROBABILITY: f64 = 1e-4;

/// A belief is settled when its most likely type has at least this probability ...
pub const SETTLED_PROBABILITY: f64 = 0.95;
/// ... after at least this many views.
pub const SETTLED_MIN_VIEWS: u32 = 6;

/// A road user's belief over its class's body types (Bayesian model selection): the
/// catalogue's weights as the prior, each whole view's log-likelihood of each type (how well
/// that type's fitted box explains the silhouette, see `boxes::box_from_hull_hinted`) added
/// tempered by [`EVIDENCE_TEMPER`], normalised. The box stage fits only the settled type once
/// the belief settles, and every type while it is open.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BodyBelief {
    /// The class whose catalogue the belief is over.
    pub class: RoadUserClass,
    /// Log-probability of each of the class's entries (the first `entries`).
    pub log_p: [f64; MAX_ENTRIES],
    /// How many entries the class has.
    pub entries: usize,
    /// Views that updated it.
    pub views: u32,
}

impl BodyBelief {
    /// The catalogue's prior over `class`'s body types.
    pub fn prior(class: RoadUserClass) -> BodyBelief {
        let cat = catalogue(class);
        let mut log_p = [f64::NEG_INFINITY; MAX_ENTRIES];
        for (k, e) in cat.iter().enumerate().take(MAX_ENTRIES) {
            log_p[k] = e.weight.ln();
        }
        BodyBelief {
            class,
            log_p,
            entries: cat.len().min(MAX_ENTRIES),
            views: 0,
        }
    }

    /// Adds one view's log-likelihoods (one per entry; `NEG_INFINITY` where an entry could not
    /// be fitted) and normalises.
    pub fn update(&mut self, log_lik: &[f64]) {
        let n = self.entries.min(log_lik.len());
        let best = log_lik[..n]
            .iter()
            .copied()
            .fold(f64::NEG_INFINITY, f64::max);
        if !best.is_finite() {
            return;
        }
        for (l, ll) in self.log_p[..n].iter_mut().zip(log_lik) {
            *l += EVIDENCE_TEMPER * (ll - best).max(-1e3);
        }
        self.normalise();
        self.views += 1;
    }

    fn normalise(&mut self) {
        let n = self.entries;
        let m = self.log_p[..n]
            .iter()
            .copied()
            .fold(f64::NEG_INFINITY, f64::max);
        let z = m + self.log_p[..n]
            .iter()
            .map(|l| (l - m).exp())
            .sum::<f64>()
            .ln();
        let floor = MIN_PROBABILITY.ln();
        for l in &mut self.log_p[..n] {
            *l = (*l - z).max(floor);
        }
    }

    /// The most likely entry.
    pub fn best(&self) -> usize {
        (0..self.entries)
            .max_by(|&a, &b| self.log_p[a].total_cmp(&self.log_p[b]))
            .unwrap_or(0)
    }

    /// The entry the belief has settled on ([`SETTLED_PROBABILITY`], [`SETTLED_MIN_VIEWS`]),
    /// if any.
    pub fn settled(&self) -> Option<usize> {
        let k = self.best();
        (self.entries == 1
            || (self.views >= SETTLED_MIN_VIEWS && self.log_p[k].exp() >= SETTLED_PROBABILITY))
            .then_some(k)
    }

    /// The most likely entry's name.
    pub fn best_name(&self) -> &'static str {
        catalogue(self.class)[self.best()].name
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_belief_settles_on_the_type_the_views_favour_and_can_recover() {
        let mut b = BodyBelief::prior(RoadUserClass::Car);
        assert_eq!(b.settled(), None);
        let suv = catalogue(RoadUserClass::Car)
            .iter()
            .position(|e| e.name == "suv")
            .unwrap();
        let van = catalogue(RoadUserClass::Car)
            .iter()
            .position(|e| e.name == "van")
            .unwrap();
        // Each view explains the van 3 nats better than anything else.
        let mut ll = [-10.0; 6];
        ll[van] = -7.0;
        for _ in 0..SETTLED_MIN_VIEWS - 1 {
            b.update(&ll);
            assert_eq!(b.settled(), None, "too few views");
        }
        b.update(&ll);
        assert_eq!(b.best(), van);
        for _ in 0..10 {
            b.update(&ll);
        }
        assert_eq!(b.settled(), Some(van));
        let p: f64 = b.log_p[..b.entries].iter().map(|l| l.exp()).sum();
        assert!((p - 1.0).abs() < 1e-3, "{p}");
        // Views that favour the SUV bring it back from the floor.
        let mut ll = [-10.0; 6];
        ll[suv] = -5.0;
        for _ in 0..30 {
            b.update(&ll);
        }
        assert_eq!(b.settled(), Some(suv));
        // A class of one type is settled from the start.
        assert_eq!(
            BodyBelief::prior(RoadUserClass::Bicyclist).settled(),
            Some(0)
        );
    }

    #[test]
    fn each_class_has_its_types_with_weights_summing_to_one() {
        let mut names = Vec::new();
        for class in RoadUserClass::ALL {
            let c = catalogue(class);
            assert!(c.len() <= MAX_ENTRIES);
            assert_eq!(c[0].shape, default_shape(class), "{class}");
            let sum: f64 = c.iter().map(|e| e.weight).sum();
            assert!((sum - 1.0).abs() < 1e-12, "{class}: {sum}");
            for e in c {
                assert_eq!(e.class, class);
                assert!(e.prior.sigma_m.iter().all(|s| *s > 0.0));
                for p in &e.shape.parts {
                    assert!(
                        p.x[0] <= p.x[1] && p.y[0] <= p.y[1] && p.z[0] <= p.z[1],
                        "{}",
                        e.name
                    );
                    assert!(
                        p.z[1] <= 1.0 && p.x[1] <= 0.5 && p.y[1] <= 0.5,
                        "{}",
                        e.name
                    );
                }
                names.push(e.name);
            }
        }
        for want in [
            "sedan",
            "hatchback",
            "wagon",
            "suv",
            "van",
            "pickup",
            "box_truck",
            "hooded",
            "semi_trailer",
            "city_bus",
            "coach",
            "pedestrian",
            "pedestrian_bag",
            "bicyclist",
            "motorcyclist",
        ] {
            assert!(names.contains(&want), "{want}");
        }
    }
}
