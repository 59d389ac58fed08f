//! The simulated site: road layout, surfaces, markings and street furniture, in the site's local
//! frame (x east, y north, z up, metres; the road surface at z = 0, the intersection or crosswalk
//! centre at the origin). The CRS position of this frame is `SimScene::world_offset`.
//!
//! ```text
//!  intersection (plan view)                 highway (plan view)
//!         |  |  |                     ====================================  sidewalk
//!    _____|  :  |_____                ---- ---- ---- ---- ---- ---- ----
//!    _____ zebra _____ <- stop line   ==== 3 lanes each way ==|||== ====
//!         |  :  |                     ---- ---- ---- ---- ---- ---- ----
//!         |  |  |                     ====================================  sidewalk
//! ```
//!
//! Every surface property (height, albedo, semantic class) is a pure function of (x, y), shared by
//! the renderer and the point-cloud sampler, so the cloud and the video agree exactly.

use super::Preset;
use crate::domain::SemanticClass;
use crate::geometry::ConvexPart;
use nalgebra::Point3;

/// An axis-aligned rectangle `[x0, x1] x [y0, y1]` in the site frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rect {
    /// West edge, m.
    pub x0: f64,
    /// East edge, m.
    pub x1: f64,
    /// South edge, m.
    pub y0: f64,
    /// North edge, m.
    pub y1: f64,
}

impl Rect {
    /// The rectangle between the two x and the two y (in any order).
    pub fn new(x0: f64, x1: f64, y0: f64, y1: f64) -> Rect {
        Rect {
            x0: x0.min(x1),
            x1: x0.max(x1),
            y0: y0.min(y1),
            y1: y0.max(y1),
        }
    }
    /// Whether (x, y) lies inside.
    pub fn contains(&self, x: f64, y: f64) -> bool {
        x >= self.x0 && x <= self.x1 && y >= self.y0 && y <= self.y1
    }
    /// The rectangle turned by `quarter_turns` x 90 degrees counter-clockwise about the origin.
    pub fn rotated(&self, quarter_turns: u32) -> Rect {
        let mut r = *self;
        for _ in 0..quarter_turns % 4 {
            r = Rect::new(-r.y1, -r.y0, r.x0, r.x1);
        }
        r
    }
    /// Its area, m^2.
    pub fn area(&self) -> f64 {
        (self.x1 - self.x0) * (self.y1 - self.y0)
    }
}

/// Paint on the road.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Marking {
    /// Where it is.
    pub rect: Rect,
    /// Its colour, linear RGB.
    pub albedo: [f32; 3],
    /// Its semantic class.
    pub class: SemanticClass,
}

/// The kind of ground at a point.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Surface {
    /// Asphalt.
    Road,
    /// A raised sidewalk.
    Sidewalk,
    /// Grass beyond the sidewalks.
    Grass,
}

/// A corner where the curb turns on an arc: the road covers the square `square` outside the
/// circle of `radius_m` about `center`.
#[derive(Clone, Copy, Debug, PartialEq)]
struct CurbReturn {
    square: Rect,
    center: [f64; 2],
    radius_m: f64,
}

/// A static object (pole, sign, signal) made of convex parts.
#[derive(Clone, Debug, PartialEq)]
pub struct StaticObject {
    /// The object's name.
    pub name: String,
    /// Its convex parts, site frame.
    pub parts: Vec<ConvexPart>,
    /// Its semantic class.
    pub class: SemanticClass,
}

/// The whole site.
#[derive(Clone, Debug, PartialEq)]
pub struct Site {
    /// The layout's preset.
    pub preset: Preset,
    /// The surveyed area (the point cloud covers it, road users live in it).
    pub extent: Rect,
    road: Vec<Rect>,
    curb_returns: Vec<CurbReturn>,
    sidewalk: Vec<Rect>,
    /// Sidewalk height above the road, metres.
    pub curb_height_m: f64,
    /// Road markings.
    pub markings: Vec<Marking>,
    /// Poles, signs, signals.
    pub objects: Vec<StaticObject>,
    /// Positions (x, y) of the poles the cameras hang on, with their mount height.
    pub camera_poles: Vec<[f64; 3]>,
    texture_seed: u64,
}

const WHITE: [f32; 3] = [0.86, 0.86, 0.84];
const YELLOW: [f32; 3] = [0.86, 0.70, 0.22];
const ASPHALT: [f32; 3] = [0.25, 0.25, 0.26];
const CONCRETE: [f32; 3] = [0.60, 0.59, 0.56];
const CURB: [f32; 3] = [0.70, 0.69, 0.66];
const GRASS: [f32; 3] = [0.22, 0.36, 0.14];
const POLE: [f32; 3] = [0.45, 0.46, 0.48];
const DARK: [f32; 3] = [0.08, 0.08, 0.09];

fn pole(
    name: &str,
    x: f64,
    y: f64,
    height: f64,
    radius: f64,
    class: SemanticClass,
) -> StaticObject {
    StaticObject {
        name: name.into(),
        parts: vec![ConvexPart::elliptic_prism(
            Point3::new(x, y, 0.0),
            radius,
            radius,
            0.0,
            height,
            12,
            POLE,
        )],
        class,
    }
}

/// A lamp pole with an arm reaching `arm_m` towards direction (dx, dy) and a lamp head.
fn lamp(name: &str, x: f64, y: f64, dx: f64, dy: f64) -> StaticObject {
    let mut o = pole(name, x, y, 8.0, 0.11, SemanticClass::LampPole);
    let (ax, ay) = (x + 1.8 * dx, y + 1.8 * dy);
    o.parts.push(ConvexPart::cuboid(
        Point3::new(x.min(ax) - 0.05, y.min(ay) - 0.05, 7.85),
        Point3::new(x.max(ax) + 0.05, y.max(ay) + 0.05, 7.95),
        POLE,
    ));
    o.parts.push(ConvexPart::cuboid(
        Point3::new(ax - 0.3, ay - 0.3, 7.7),
        Point3::new(ax + 0.3, ay + 0.3, 7.85),
        [0.8, 0.8, 0.75],
    ));
    o
}

/// A signal pole with a mast arm over the road towards (dx, dy) and two signal heads.
fn signal(name: &str, x: f64, y: f64, dx: f64, dy: f64, arm_m: f64) -> StaticObject {
    let mut o = pole(name, x, y, 6.0, 0.13, SemanticClass::TrafficLight);
    let (ax, ay) = (x + arm_m * dx, y + arm_m * dy);
    o.parts.push(ConvexPart::cuboid(
        Point3::new(x.min(ax) - 0.07, y.min(ay) - 0.07, 5.6),
        Point3::new(x.max(ax) + 0.07, y.max(ay) + 0.07, 5.75),
        POLE,
    ));
    for f in [0.55, 0.95] {
        let (hx, hy) = (x + f * arm_m * dx, y + f * arm_m * dy);
        o.parts.push(ConvexPart::cuboid(
            Point3::new(hx - 0.18, hy - 0.18, 4.6),
            Point3::new(hx + 0.18, hy + 0.18, 5.6),
            DARK,
        ));
    }
    o
}

/// A sign: a thin pole and a plate facing along x or y.
fn sign(name: &str, x: f64, y: f64, plate_along_x: bool) -> StaticObject {
    let mut o = pole(name, x, y, 2.6, 0.035, SemanticClass::TrafficSign);
    let (hx, hy) = if plate_along_x {
        (0.02, 0.35)
    } else {
        (0.35, 0.02)
    };
    o.parts.push(ConvexPart::cuboid(
        Point3::new(x - hx, y - hy, 2.0),
        Point3::new(x + hx, y + hy, 2.7),
        [0.10, 0.30, 0.65],
    ));
    o
}

impl Site {
    /// The preset's site, its textures from `texture_seed`.
    pub fn new(preset: Preset, texture_seed: u64) -> Site {
        match preset {
            Preset::Intersection => Site::intersection(texture_seed),
            Preset::Highway => Site::highway(texture_seed),
        }
    }

    /// Two 4-lane roads crossing at the origin, lanes 3.5 m, curb returns of 4 m, zebra
    /// crosswalks and stop lines on every arm.
    fn intersection(texture_seed: u64) -> Site {
        let half = 7.0; // 2 lanes x 3.5 m
        let reach = 60.0;
        let extent = Rect::new(-reach, reach, -reach, reach);
        let road = vec![
            Rect::new(-reach, reach, -half, half),
            Rect::new(-half, half, -reach, reach),
        ];
        let sidewalk = vec![
            Rect::new(-reach, reach, -10.0, 10.0),
            Rect::new(-10.0, 10.0, -reach, reach),
        ];
        let mut curb_returns = Vec::new();
        for (sx, sy) in [(1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, -1.0)] {
            curb_returns.push(CurbReturn {
                square: Rect::new(sx * half, sx * 11.0, sy * half, sy * 11.0),
                center: [sx * 11.0, sy * 11.0],
                radius_m: 4.0,
            });
        }
        let mut markings = Vec::new();
        // The east arm; the other three are the same turned by 90 degrees.
        let mut arm = Vec::new();
        for k in 0..13 {
            let y0 = -6.5 + k as f64;
            arm.push(Marking {
                rect: Rect::new(7.5, 10.5, y0, y0 + 0.5),
                albedo: WHITE,
                class: SemanticClass::Crosswalk,
            });
        }
        // Stop line across the inbound (westbound, north-side) lanes.
        arm.push(Marking {
            rect: Rect::new(11.5, 11.9, 0.25, half - 0.2),
            albedo: WHITE,
            class: SemanticClass::RoadMarking,
        });
        // Double yellow centre line.
        for (y0, y1) in [(-0.2, -0.08), (0.08, 0.2)] {
            arm.push(Marking {
                rect: Rect::new(11.5, reach, y0, y1),
                albedo: YELLOW,
                class: SemanticClass::LaneDivision,
            });
        }
        // Dashed lane lines, 3 m paint, 6 m gap.
        let mut x = 14.0;
        while x + 3.0 <= reach {
            for yc in [-3.5, 3.5] {
                arm.push(Marking {
                    rect: Rect::new(x, x + 3.0, yc - 0.07, yc + 0.07),
                    albedo: WHITE,
                    class: SemanticClass::LaneDivision,
                });
            }
            x += 9.0;
        }
        // A straight-ahead arrow (shaft) in the outer inbound lane.
        arm.push(Marking {
            rect: Rect::new(15.0, 19.0, 5.1, 5.4),
            albedo: WHITE,
            class: SemanticClass::RoadMarking,
        });
        arm.push(Marking {
            rect: Rect::new(14.2, 15.0, 4.75, 5.75),
            albedo: WHITE,
            class: SemanticClass::RoadMarking,
        });
        for q in 0..4 {
            markings.extend(arm.iter().map(|m| Marking {
                rect: m.rect.rotated(q),
                ..*m
            }));
        }
        let objects = vec![
            lamp("lamp_ne", 9.3, 9.3, -0.7, -0.7),
            lamp("lamp_sw", -9.3, -9.3, 0.7, 0.7),
            lamp("lamp_se", 9.3, -9.3, -0.7, 0.7),
            lamp("lamp_nw", -9.3, 9.3, 0.7, -0.7),
            signal("signal_ne", 8.6, 12.3, 0.0, -1.0, 6.0),
            signal("signal_sw", -8.6, -12.3, 0.0, 1.0, 6.0),
            sign("sign_e", 14.5, 8.6, true),
        ];
        Site {
            preset: Preset::Intersection,
            extent,
            road,
            curb_returns,
            sidewalk,
            curb_height_m: 0.15,
            markings,
            objects,
            camera_poles: vec![[9.3, -9.3, 6.0], [-9.3, 9.3, 6.0]],
            texture_seed,
        }
    }

    /// A straight road along x, three 3.6 m lanes each way, with a signalised mid-block zebra
    /// crosswalk at x = 0.
    fn highway(texture_seed: u64) -> Site {
        let half = 10.8;
        let curb = half + 0.5;
        let reach = 100.0;
        let extent = Rect::new(-reach, reach, -30.0, 30.0);
        let road = vec![Rect::new(-reach, reach, -curb, curb)];
        let sidewalk = vec![Rect::new(-reach, reach, -(curb + 3.0), curb + 3.0)];
        let mut markings = Vec::new();
        for k in 0..21 {
            let y0 = -half + 0.3 + k as f64;
            markings.push(Marking {
                rect: Rect::new(-2.0, 2.0, y0, y0 + 0.5),
                albedo: WHITE,
                class: SemanticClass::Crosswalk,
            });
        }
        markings.push(Marking {
            rect: Rect::new(-4.4, -4.0, -half, -0.25),
            albedo: WHITE,
            class: SemanticClass::RoadMarking,
        });
        markings.push(Marking {
            rect: Rect::new(4.0, 4.4, 0.25, half),
            albedo: WHITE,
            class: SemanticClass::RoadMarking,
        });
        for (x0, x1) in [(-reach, -4.4), (4.4, reach)] {
            for (y0, y1) in [(-0.2, -0.08), (0.08, 0.2)] {
                markings.push(Marking {
                    rect: Rect::new(x0, x1, y0, y1),
                    albedo: YELLOW,
                    class: SemanticClass::LaneDivision,
                });
            }
            for yc in [-half, half] {
                let (a, b) = if yc < 0.0 {
                    (yc, yc + 0.15)
                } else {
                    (yc - 0.15, yc)
                };
                markings.push(Marking {
                    rect: Rect::new(x0, x1, a, b),
                    albedo: WHITE,
                    class: SemanticClass::LaneDivision,
                });
            }
        }
        let mut x = -reach + 2.0;
        while x + 3.0 <= reach {
            if !(-12.0..=9.0).contains(&x) {
                for yc in [-7.2, -3.6, 3.6, 7.2] {
                    markings.push(Marking {
                        rect: Rect::new(x, x + 3.0, yc - 0.07, yc + 0.07),
                        albedo: WHITE,
                        class: SemanticClass::LaneDivision,
                    });
                }
            }
            x += 9.0;
        }
        let mut objects = Vec::new();
        let mut k = 0;
        let mut x = -87.5;
        while x < reach {
            objects.push(lamp(&format!("lamp_s{k}"), x, -(curb + 1.0), 0.0, 1.0));
            objects.push(lamp(&format!("lamp_n{k}"), x + 12.5, curb + 1.0, 0.0, -1.0));
            x += 25.0;
            k += 1;
        }
        objects.push(signal("signal_s", -3.0, -(curb + 0.8), 0.0, 1.0, 7.0));
        objects.push(signal("signal_n", 3.0, curb + 0.8, 0.0, -1.0, 7.0));
        objects.push(sign("sign_s", -9.0, -(curb + 0.6), true));
        Site {
            preset: Preset::Highway,
            extent,
            road,
            curb_returns: Vec::new(),
            sidewalk,
            curb_height_m: 0.15,
            markings,
            objects,
            camera_poles: vec![[-28.0, -(curb + 1.2), 6.0], [28.0, curb + 1.2, 6.0]],
            texture_seed,
        }
    }

    /// The surface at (x, y).
    pub fn surface_at(&self, x: f64, y: f64) -> Surface {
        if self.road.iter().any(|r| r.contains(x, y))
            || self.curb_returns.iter().any(|c| {
                c.square.contains(x, y)
                    && (x - c.center[0]).powi(2) + (y - c.center[1]).powi(2)
                        > c.radius_m * c.radius_m
            })
        {
            Surface::Road
        } else if self.sidewalk.iter().any(|r| r.contains(x, y)) {
            Surface::Sidewalk
        } else {
            Surface::Grass
        }
    }

    /// Height of the ground surface at (x, y): the road and grass at 0, sidewalks one curb up.
    pub fn ground_height(&self, x: f64, y: f64) -> f64 {
        match self.surface_at(x, y) {
            Surface::Sidewalk => self.curb_height_m,
            _ => 0.0,
        }
    }

    fn marking_at(&self, x: f64, y: f64) -> Option<&Marking> {
        self.markings.iter().find(|m| m.rect.contains(x, y))
    }

    /// Albedo (linear RGB in [0, 1]) and semantic class of the ground at (x, y).
    pub fn ground_albedo(&self, x: f64, y: f64) -> ([f32; 3], SemanticClass) {
        let fine = value_noise(x * 3.0, y * 3.0, self.texture_seed) - 0.5;
        let coarse = value_noise(x * 0.35, y * 0.35, self.texture_seed ^ 0x9e37) - 0.5;
        let speckle = hash2(
            (x * 40.0).floor() as i64,
            (y * 40.0).floor() as i64,
            self.texture_seed ^ 7,
        ) - 0.5;
        let (base, class) = match self.surface_at(x, y) {
            Surface::Road => match self.marking_at(x, y) {
                Some(m) => {
                    let wear = 0.9 + 0.1 * value_noise(x * 1.5, y * 1.5, self.texture_seed ^ 0x51);
                    (m.albedo.map(|c| c * wear as f32), m.class)
                }
                None => {
                    let v = 1.0 + 0.25 * coarse + 0.15 * fine + 0.2 * speckle;
                    (ASPHALT.map(|c| c * v as f32), SemanticClass::Road)
                }
            },
            Surface::Sidewalk => {
                // Slabs of 1.5 m with darker joints; lighter curb stones along the road edge.
                let near_road = [(0.3, 0.0), (-0.3, 0.0), (0.0, 0.3), (0.0, -0.3)]
                    .iter()
                    .any(|(dx, dy)| self.surface_at(x + dx, y + dy) == Surface::Road);
                if near_road {
                    (
                        CURB.map(|c| c * (1.0 + 0.1 * fine) as f32),
                        SemanticClass::Sidewalk,
                    )
                } else {
                    let joint = |v: f64| (v / 1.5 - (v / 1.5).round()).abs() * 1.5 < 0.015;
                    let v = if joint(x) || joint(y) {
                        0.7
                    } else {
                        1.0 + 0.08 * coarse + 0.08 * fine
                    };
                    (CONCRETE.map(|c| c * v as f32), SemanticClass::Sidewalk)
                }
            }
            Surface::Grass => {
                let v = 1.0 + 0.5 * coarse + 0.3 * fine + 0.2 * speckle;
                (
                    [
                        GRASS[0] * v as f32,
                        GRASS[1] * (v as f32 * 0.9 + 0.1),
                        GRASS[2] * v as f32,
                    ],
                    SemanticClass::Other,
                )
            }
        };
        (base.map(|c| c.clamp(0.0, 1.0)), class)
    }

    /// Albedo of a curb's vertical face.
    pub fn curb_face_albedo(&self) -> [f32; 3] {
        CURB.map(|c| c * 0.9)
    }
}

/// A hash of integer lattice coordinates to [0, 1).
fn hash2(ix: i64, iy: i64, seed: u64) -> f64 {
    let mut h = (ix as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (iy as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F)
        ^ seed.wrapping_mul(0x1656_67B1_9E37_79F9);
    h ^= h >> 33;
    h = h.wrapping_mul(0xFF51_AFD7_ED55_8CCD);
    h ^= h >> 33;
    (h >> 11) as f64 / (1u64 << 53) as f64
}

/// Smooth value noise in [0, 1] (bilinear with smoothstep between lattice values).
fn value_noise(x: f64, y: f64, seed: u64) -> f64 {
    let (fx, fy) = (x.floor(), y.floor());
    let (ix, iy) = (fx as i64, fy as i64);
    let (tx, ty) = (x - fx, y - fy);
    let (sx, sy) = (tx * tx * (3.0 - 2.0 * tx), ty * ty * (3.0 - 2.0 * ty));
    let a = hash2(ix, iy, seed);
    let b = hash2(ix + 1, iy, seed);
    let c = hash2(ix, iy + 1, seed);
    let d = hash2(ix + 1, iy + 1, seed);
    (a + (b - a) * sx) * (1.0 - sy) + (c + (d - c) * sx) * sy
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn intersection_layout_is_as_drawn() {
        let s = Site::new(Preset::Intersection, 1);
        assert_eq!(s.surface_at(0.0, 0.0), Surface::Road);
        assert_eq!(s.surface_at(30.0, 6.9), Surface::Road);
        assert_eq!(s.surface_at(30.0, 8.0), Surface::Sidewalk);
        assert_eq!(s.surface_at(30.0, 12.0), Surface::Grass);
        // Inside the curb return the road widens; the corner itself is sidewalk.
        assert_eq!(s.surface_at(7.5, 7.5), Surface::Road);
        assert_eq!(s.surface_at(9.3, 9.3), Surface::Sidewalk);
        assert_eq!(s.ground_height(30.0, 8.0), 0.15);
        assert_eq!(s.ground_albedo(9.0, -6.2).1, SemanticClass::Crosswalk);
        assert_eq!(s.ground_albedo(-9.0, 6.2).1, SemanticClass::Crosswalk);
        assert_eq!(s.ground_albedo(11.7, 3.0).1, SemanticClass::RoadMarking);
        assert_eq!(s.ground_albedo(30.0, 0.1).1, SemanticClass::LaneDivision);
        assert_eq!(s.ground_albedo(30.0, 1.75).1, SemanticClass::Road);
    }

    #[test]
    fn rect_rotation_is_a_quarter_turn() {
        let r = Rect::new(1.0, 2.0, 3.0, 5.0);
        assert_eq!(r.rotated(1), Rect::new(-5.0, -3.0, 1.0, 2.0));
        assert_eq!(r.rotated(4), r);
    }
}
