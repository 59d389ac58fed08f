//! Traffic: lane paths, a fixed-time signal program, and road users that follow their paths with
//! the Intelligent Driver Model (Treiber et al. 2000),
//!
//! ```text
//!   dv/dt = a [ 1 - (v / v0)^4 - (s*(v, dv) / gap)^2 ],   s* = s0 + v T + v dv / (2 sqrt(a b))
//! ```
//!
//! with the obstacle being the nearest road user on the path ahead or, at red, the stop line.
//! Desired speed drops ahead of curves (lateral acceleration <= 2.2 m/s^2), so vehicles brake into
//! turns and accelerate out of them. Conflicting movements never share a green (split phasing, an
//! exclusive pedestrian phase), and the path-ahead check is the safety net. The traffic is run from
//! a pre-roll before t = 0 so the scene starts with queues and moving traffic already in place.
//!
//! Each road user's state is recorded as arc length s(t) along its path every `DT_S`; its pose at
//! any time is the path's pose at the linearly interpolated s, which the renderer and the ground
//! truth both use, so they agree exactly.

use super::shapes::{body_of, Body, BodyFamily};
use super::Preset;
use crate::domain::RoadUserClass;
use rand::Rng;
use rand_distr::{Distribution, Exp};
use std::f64::consts::{FRAC_PI_2, PI};
use std::sync::Arc;

/// Step of the traffic simulation, seconds.
pub const DT_S: f64 = 0.02;
/// Pre-roll before the scene starts, seconds.
pub const PREROLL_S: f64 = 30.0;
const SAMPLE_M: f64 = 0.1;
const LATERAL_ACCEL_MPS2: f64 = 2.2;

/// A path on the ground: samples every 0.1 m with exact headings and curvatures.
#[derive(Clone, Debug)]
pub struct Path {
    xy: Vec<[f64; 2]>,
    /// Arc length of each sample (exact: lines and arcs are sampled evenly along themselves).
    s_m: Vec<f64>,
    heading_rad: Vec<f64>,
    curvature: Vec<f64>,
}

/// A pose on the ground.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GroundPose {
    /// East, site frame, m.
    pub x: f64,
    /// North, site frame, m.
    pub y: f64,
    /// Counter-clockwise from the x axis (east), radians.
    pub heading_rad: f64,
}

struct PathBuilder {
    path: Path,
    x: f64,
    y: f64,
    h: f64,
}

impl PathBuilder {
    fn new(x: f64, y: f64, h: f64) -> Self {
        PathBuilder {
            path: Path {
                xy: vec![[x, y]],
                s_m: vec![0.0],
                heading_rad: vec![h],
                curvature: vec![0.0],
            },
            x,
            y,
            h,
        }
    }
    fn line(mut self, len: f64) -> Self {
        let n = (len / SAMPLE_M).round().max(1.0) as usize;
        let (x0, y0) = (self.x, self.y);
        let s0 = *self.path.s_m.last().expect("starts with a sample");
        for k in 1..=n {
            let d = len * k as f64 / n as f64;
            self.path
                .xy
                .push([x0 + d * self.h.cos(), y0 + d * self.h.sin()]);
            self.path.s_m.push(s0 + d);
            self.path.heading_rad.push(self.h);
            self.path.curvature.push(0.0);
        }
        self.x = x0 + len * self.h.cos();
        self.y = y0 + len * self.h.sin();
        self
    }
    /// A circular arc turning by `angle` (positive = left, counter-clockwise).
    fn arc(mut self, radius: f64, angle: f64) -> Self {
        let len = radius * angle.abs();
        let n = (len / SAMPLE_M).round().max(1.0) as usize;
        let side = angle.signum();
        // Centre to the left (positive) or right of the heading.
        let (cx, cy) = (
            self.x - side * radius * self.h.sin(),
            self.y + side * radius * self.h.cos(),
        );
        let a0 = self.h - side * FRAC_PI_2;
        let s0 = *self.path.s_m.last().expect("starts with a sample");
        for k in 1..=n {
            let t = angle * k as f64 / n as f64;
            let a = a0 + t;
            self.path
                .xy
                .push([cx + radius * a.cos(), cy + radius * a.sin()]);
            self.path.s_m.push(s0 + len * k as f64 / n as f64);
            self.path.heading_rad.push(self.h + t);
            self.path.curvature.push(1.0 / radius);
        }
        self.h += angle;
        let a = a0 + angle;
        self.x = cx + radius * a.cos();
        self.y = cy + radius * a.sin();
        self
    }
    fn build(self) -> Path {
        self.path
    }
}

impl Path {
    /// The path's length, m.
    pub fn length_m(&self) -> f64 {
        *self.s_m.last().expect("a path has samples")
    }

    /// The segment `[i, i + 1]` holding arc length `s` (clamped) and the fraction along it.
    fn index(&self, s: f64) -> (usize, f64) {
        let s = s.clamp(0.0, self.length_m());
        let i = self
            .s_m
            .partition_point(|x| *x <= s)
            .saturating_sub(1)
            .min(self.s_m.len() - 2);
        let (a, b) = (self.s_m[i], self.s_m[i + 1]);
        (i, ((s - a) / (b - a)).clamp(0.0, 1.0))
    }

    /// Pose at arc length `s` (clamped to the path).
    pub fn pose_at(&self, s: f64) -> GroundPose {
        let (i, f) = self.index(s);
        let (a, b) = (self.xy[i], self.xy[i + 1]);
        let (ha, hb) = (self.heading_rad[i], self.heading_rad[i + 1]);
        GroundPose {
            x: a[0] + f * (b[0] - a[0]),
            y: a[1] + f * (b[1] - a[1]),
            heading_rad: ha + f * (hb - ha),
        }
    }

    fn curvature_at(&self, s: f64) -> f64 {
        self.curvature[self.index(s).0]
    }

    /// The path turned by `quarter_turns` x 90 degrees about the origin.
    fn rotated(&self, quarter_turns: u32) -> Path {
        let a = FRAC_PI_2 * quarter_turns as f64;
        let (c, s) = (a.cos().round(), a.sin().round());
        Path {
            xy: self
                .xy
                .iter()
                .map(|p| [c * p[0] - s * p[1], s * p[0] + c * p[1]])
                .collect(),
            s_m: self.s_m.clone(),
            heading_rad: self.heading_rad.iter().map(|h| h + a).collect(),
            curvature: self.curvature.clone(),
        }
    }

    /// The arc length of the sample nearest to (x, y) within `[s0, s1]`, and its distance.
    fn nearest_in(&self, x: f64, y: f64, s0: f64, s1: f64) -> (f64, f64) {
        let (i0, _) = self.index(s0);
        let (i1, _) = self.index(s1);
        let mut best = (i0 as f64, f64::INFINITY);
        // Coarse pass every 1 m, then refine around the best.
        let mut i = i0;
        while i <= i1 + 1 && i < self.xy.len() {
            let d = (self.xy[i][0] - x).hypot(self.xy[i][1] - y);
            if d < best.1 {
                best = (i as f64, d);
            }
            i += 10;
        }
        let c = best.0 as usize;
        let mut best_i = c;
        for j in c.saturating_sub(10)..(c + 10).min(self.xy.len()) {
            let d = (self.xy[j][0] - x).hypot(self.xy[j][1] - y);
            if d < best.1 {
                best = (j as f64, d);
                best_i = j;
            }
        }
        (self.s_m[best_i], best.1)
    }
}

/// Who a signal phase gives way to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Movement {
    /// Vehicles from approach k (intersection: 0 east, 1 north, 2 west, 3 south; highway: all).
    Approach(u8),
    /// The pedestrians' crossing.
    Pedestrians,
}

/// A fixed-time signal program: phases of (movement, green seconds, clearance seconds), repeating,
/// with the first phase's green starting at `start_s`.
#[derive(Clone, Debug, PartialEq)]
pub struct SignalProgram {
    /// The phases, in order.
    pub phases: Vec<(Movement, f64, f64)>,
    /// When the first phase's green starts, s.
    pub start_s: f64,
}

impl SignalProgram {
    fn cycle_s(&self) -> f64 {
        self.phases.iter().map(|p| p.1 + p.2).sum()
    }

    /// Seconds of green left for `m` at time `t` (0 when not green).
    pub fn green_left_s(&self, m: Movement, t: f64) -> f64 {
        let mut u = (t - self.start_s).rem_euclid(self.cycle_s());
        for &(pm, g, c) in &self.phases {
            if u < g {
                return if pm == m { g - u } else { 0.0 };
            }
            u -= g;
            if u < c {
                return 0.0;
            }
            u -= c;
        }
        0.0
    }
}

#[derive(Clone, Copy, Debug)]
struct Idm {
    a_max: f64,
    b_comf: f64,
    headway_s: f64,
    s0_m: f64,
}

fn idm_for(class: RoadUserClass) -> Idm {
    let (a_max, b_comf, headway_s, s0_m) = match class {
        RoadUserClass::Car => (1.6, 2.0, 1.2, 2.0),
        RoadUserClass::Bus | RoadUserClass::Truck => (1.0, 1.6, 1.5, 2.5),
        RoadUserClass::Motorcyclist => (2.2, 2.5, 1.0, 1.5),
        RoadUserClass::Bicyclist => (1.0, 1.5, 1.0, 1.5),
        RoadUserClass::Pedestrian => (1.0, 1.5, 0.5, 0.5),
    };
    Idm {
        a_max,
        b_comf,
        headway_s,
        s0_m,
    }
}

/// Where a road user must wait for its green: front position (vehicles) or body centre
/// (pedestrians) along the path, and, for pedestrians, where the crossing ends.
#[derive(Clone, Copy, Debug)]
struct Control {
    movement: Movement,
    wait_at_s: f64,
    cross_len_m: f64,
}

/// A road user's recorded motion.
#[derive(Clone, Debug)]
pub struct Trajectory {
    /// The road user's class.
    pub class: RoadUserClass,
    /// Its body.
    pub body: Body,
    /// The path it follows.
    pub path: Arc<Path>,
    /// Time of the first sample (scene clock), seconds.
    pub t0_s: f64,
    /// Arc length every `DT_S` from `t0_s`.
    pub s_m: Vec<f64>,
}

impl Trajectory {
    /// Time of the last sample, s.
    pub fn t1_s(&self) -> f64 {
        self.t0_s + (self.s_m.len() - 1) as f64 * DT_S
    }

    /// Arc length at time t, or `None` outside the recorded span.
    pub fn s_at(&self, t: f64) -> Option<f64> {
        if t < self.t0_s - 1e-9 || t > self.t1_s() + 1e-9 || self.s_m.len() < 2 {
            return None;
        }
        let u = ((t - self.t0_s) / DT_S).clamp(0.0, (self.s_m.len() - 1) as f64);
        let i = (u.floor() as usize).min(self.s_m.len() - 2);
        let f = u - i as f64;
        Some(self.s_m[i] + f * (self.s_m[i + 1] - self.s_m[i]))
    }

    /// The pose at time `t`, or `None` outside the recorded span.
    pub fn pose_at(&self, t: f64) -> Option<GroundPose> {
        self.s_at(t).map(|s| self.path.pose_at(s))
    }

    /// Speed at time t (finite difference of the recorded s), m/s.
    pub fn speed_at(&self, t: f64) -> Option<f64> {
        let u = ((t - self.t0_s) / DT_S).floor() as isize;
        if u < 0 || u as usize + 1 >= self.s_m.len() {
            return None;
        }
        let i = u as usize;
        Some((self.s_m[i + 1] - self.s_m[i]) / DT_S)
    }
}

struct Agent {
    traj: Trajectory,
    control: Option<Control>,
    v_mps: f64,
    v0_mps: f64,
    idm: Idm,
    done: bool,
}

impl Agent {
    fn s(&self) -> f64 {
        *self.traj.s_m.last().expect("has a sample")
    }
    fn front(&self) -> f64 {
        self.s() + self.traj.body.length_m / 2.0
    }
}

/// An entry lane: the routes vehicles take from it and where their stop line is.
struct Entry {
    routes: Vec<(Arc<Path>, f64)>, // path, probability weight
    movement: Movement,
    stop_front_s: f64,
    outer: bool,
    next_spawn_s: f64,
}

/// Everything the traffic simulation produces.
pub struct Traffic {
    /// Every road user's trajectory.
    pub trajectories: Vec<Trajectory>,
    /// The signal program.
    pub signals: SignalProgram,
}

fn vehicle_class<R: Rng>(rng: &mut R, outer: bool) -> RoadUserClass {
    let u: f64 = rng.gen();
    match u {
        u if u < 0.70 => RoadUserClass::Car,
        u if u < 0.76 => RoadUserClass::Bus,
        u if u < 0.86 => RoadUserClass::Truck,
        u if u < 0.93 => RoadUserClass::Motorcyclist,
        _ if outer => RoadUserClass::Bicyclist,
        _ => RoadUserClass::Car,
    }
}

fn desired_speed<R: Rng>(rng: &mut R, class: RoadUserClass, preset: Preset) -> f64 {
    let (lo, hi) = match (class, preset) {
        (RoadUserClass::Car, Preset::Intersection) => (11.0, 14.0),
        (RoadUserClass::Car, Preset::Highway) => (15.0, 19.0),
        (RoadUserClass::Bus | RoadUserClass::Truck, Preset::Intersection) => (9.5, 12.0),
        (RoadUserClass::Bus | RoadUserClass::Truck, Preset::Highway) => (13.0, 16.0),
        (RoadUserClass::Motorcyclist, Preset::Intersection) => (12.0, 15.0),
        (RoadUserClass::Motorcyclist, Preset::Highway) => (16.0, 20.0),
        (RoadUserClass::Bicyclist, _) => (4.5, 6.5),
        (RoadUserClass::Pedestrian, _) => (1.15, 1.6),
    };
    rng.gen_range(lo..hi)
}

fn intersection_entries() -> Vec<Entry> {
    let reach = 60.0;
    let mut entries = Vec::new();
    for q in 0..4u32 {
        // East approach (westbound, heading pi); the others are rotations of it.
        let inner_through = PathBuilder::new(reach, 1.75, PI).line(2.0 * reach).build();
        let outer_through = PathBuilder::new(reach, 5.25, PI).line(2.0 * reach).build();
        let right = PathBuilder::new(reach, 5.25, PI)
            .line(reach - 11.0)
            .arc(5.75, -FRAC_PI_2)
            .line(reach - 11.0)
            .build();
        let left = PathBuilder::new(reach, 1.75, PI)
            .line(reach - 7.0)
            .arc(8.75, FRAC_PI_2)
            .line(reach - 7.0)
            .build();
        let rot = |p: Path| Arc::new(p.rotated(q));
        let stop_front_s = reach - 11.4;
        entries.push(Entry {
            routes: vec![(rot(inner_through), 0.65), (rot(left), 0.35)],
            movement: Movement::Approach(q as u8),
            stop_front_s,
            outer: false,
            next_spawn_s: 0.0,
        });
        entries.push(Entry {
            routes: vec![(rot(outer_through), 0.65), (rot(right), 0.35)],
            movement: Movement::Approach(q as u8),
            stop_front_s,
            outer: true,
            next_spawn_s: 0.0,
        });
    }
    entries
}

fn highway_entries() -> Vec<Entry> {
    let reach = 100.0;
    let mut entries = Vec::new();
    for (k, y) in [-1.8, -5.4, -9.0].into_iter().enumerate() {
        // Eastbound on the south side, westbound on the north side.
        let east = PathBuilder::new(-reach, y, 0.0).line(2.0 * reach).build();
        let west = PathBuilder::new(reach, -y, PI).line(2.0 * reach).build();
        for p in [east, west] {
            entries.push(Entry {
                routes: vec![(Arc::new(p), 1.0)],
                movement: Movement::Approach(0),
                stop_front_s: reach - 4.5,
                outer: k == 2,
                next_spawn_s: 0.0,
            });
        }
    }
    entries
}

/// Pedestrian routes: (path, where the crossing starts, crossing length).
fn pedestrian_routes<R: Rng>(preset: Preset, rng: &mut R) -> (Arc<Path>, f64, f64) {
    match preset {
        Preset::Intersection => {
            // Along one of the four sidewalk lines, crossing one arm on its zebra.
            let c = rng.gen_range(8.3..9.6);
            let q = rng.gen_range(0..4u32);
            let forward = rng.gen_bool(0.5);
            let reach = 55.0;
            let (x0, h) = if forward { (reach, PI) } else { (-reach, 0.0) };
            let p = PathBuilder::new(x0, c, h)
                .line(2.0 * reach)
                .build()
                .rotated(q);
            // Crossing |x| <= 7.6 on the arm the line passes over.
            (Arc::new(p), reach - 7.6, 15.2)
        }
        Preset::Highway => {
            if rng.gen_bool(0.5) {
                // Across the road on the zebra.
                let x = rng.gen_range(-1.6..1.6);
                let north = rng.gen_bool(0.5);
                let (y0, h) = if north {
                    (-14.0, FRAC_PI_2)
                } else {
                    (14.0, -FRAC_PI_2)
                };
                let p = PathBuilder::new(x, y0, h).line(28.0).build();
                (Arc::new(p), 14.0 - 11.3, 22.6)
            } else {
                let y = if rng.gen_bool(0.5) { 1.0 } else { -1.0 } * rng.gen_range(12.0..13.9);
                let east = rng.gen_bool(0.5);
                let (x0, h) = if east { (-95.0, 0.0) } else { (95.0, PI) };
                let p = PathBuilder::new(x0, y, h).line(190.0).build();
                (Arc::new(p), f64::INFINITY, 0.0)
            }
        }
    }
}

/// The signal program of a preset, timed so that a scene starting at t = 0 sees movement at once.
pub fn signal_program(preset: Preset) -> SignalProgram {
    match preset {
        Preset::Intersection => SignalProgram {
            phases: vec![
                (Movement::Approach(0), 5.0, 3.0),
                (Movement::Approach(1), 5.0, 3.0),
                (Movement::Approach(2), 5.0, 3.0),
                (Movement::Approach(3), 5.0, 3.0),
                (Movement::Pedestrians, 7.0, 3.0),
            ],
            start_s: -1.0,
        },
        Preset::Highway => SignalProgram {
            phases: vec![
                (Movement::Approach(0), 24.0, 3.0),
                (Movement::Pedestrians, 9.0, 3.0),
            ],
            start_s: -8.0,
        },
    }
}

/// Runs the traffic from `-PREROLL_S` to `end_s` and returns every road user seen in `[0, end_s]`.
pub fn simulate<R: Rng>(
    preset: Preset,
    end_s: f64,
    density: f64,
    bodies: BodyFamily,
    rng: &mut R,
) -> Traffic {
    let signals = signal_program(preset);
    let mut entries = match preset {
        Preset::Intersection => intersection_entries(),
        Preset::Highway => highway_entries(),
    };
    let mean_headway_s = match preset {
        Preset::Intersection => 9.0,
        Preset::Highway => 6.0,
    } / density.max(1e-3);
    let headway = Exp::new(1.0 / mean_headway_s).expect("positive rate");
    let t_start = -PREROLL_S;
    for e in entries.iter_mut() {
        e.next_spawn_s = t_start + headway.sample(rng);
    }
    let mut agents: Vec<Agent> = Vec::new();
    let mut owed = vec![
        RoadUserClass::Bus,
        RoadUserClass::Bicyclist,
        RoadUserClass::Truck,
        RoadUserClass::Motorcyclist,
    ];
    // Pedestrians: some already walking at the start, more arriving.
    let n_peds = ((match preset {
        Preset::Intersection => 10.0,
        Preset::Highway => 8.0,
    }) * density)
        .round() as usize;
    let ped_headway = Exp::new(n_peds.max(1) as f64 / 60.0).expect("positive rate");
    let mut next_ped_s = t_start;
    let spawn_ped = |rng: &mut R, t: f64, s_start: Option<f64>| -> Agent {
        let (path, wait_at, cross_len) = pedestrian_routes(preset, rng);
        let body = body_of(bodies, RoadUserClass::Pedestrian, rng);
        let v0 = desired_speed(rng, RoadUserClass::Pedestrian, preset);
        let s0 = s_start.map(|f| f * path.length_m()).unwrap_or(0.0);
        Agent {
            traj: Trajectory {
                class: RoadUserClass::Pedestrian,
                body,
                path,
                t0_s: t,
                s_m: vec![s0],
            },
            control: wait_at.is_finite().then_some(Control {
                movement: Movement::Pedestrians,
                wait_at_s: wait_at,
                cross_len_m: cross_len,
            }),
            v_mps: v0,
            v0_mps: v0,
            idm: idm_for(RoadUserClass::Pedestrian),
            done: false,
        }
    };
    for _ in 0..n_peds {
        let f = rng.gen_range(0.0..0.9);
        agents.push(spawn_ped(rng, t_start, Some(f)));
    }
    let steps = ((end_s + 0.5 - t_start) / DT_S).ceil() as usize;
    for step in 0..steps {
        let t = t_start + step as f64 * DT_S;
        // Spawns.
        for e in entries.iter_mut() {
            if t < e.next_spawn_s {
                continue;
            }
            let start = e.routes[0].0.pose_at(0.0);
            let blocked = agents.iter().any(|a| {
                !a.done && a.traj.class != RoadUserClass::Pedestrian && {
                    let p = a.traj.path.pose_at(a.s());
                    (p.x - start.x).hypot(p.y - start.y) < a.traj.body.length_m / 2.0 + 14.0
                }
            });
            if blocked {
                continue;
            }
            let mut class = vehicle_class(rng, e.outer);
            let u: f64 = rng.gen::<f64>() * e.routes.iter().map(|r| r.1).sum::<f64>();
            let mut acc = 0.0;
            let mut route = e.routes[0].0.clone();
            for (p, w) in &e.routes {
                acc += w;
                if u <= acc {
                    route = p.clone();
                    break;
                }
            }
            // Every class shows up early in the scene: the first spawns close to t = 0 take the
            // rarer classes in turn (going straight, and bicycles only in the outer lane).
            if t >= -6.0 {
                if let Some(pos) = owed
                    .iter()
                    .position(|c| *c != RoadUserClass::Bicyclist || e.outer)
                {
                    class = owed.remove(pos);
                    route = e.routes[0].0.clone();
                }
            }
            let turning = !Arc::ptr_eq(&route, &e.routes[0].0);
            if turning && matches!(class, RoadUserClass::Bus | RoadUserClass::Truck) {
                class = RoadUserClass::Car; // no tight turns for long vehicles
            }
            let body = body_of(bodies, class, rng);
            let v0 = desired_speed(rng, class, preset);
            agents.push(Agent {
                traj: Trajectory {
                    class,
                    body,
                    path: route,
                    t0_s: t,
                    s_m: vec![0.0],
                },
                control: Some(Control {
                    movement: e.movement,
                    wait_at_s: e.stop_front_s,
                    cross_len_m: 0.0,
                }),
                v_mps: 0.85 * v0,
                v0_mps: v0,
                idm: idm_for(class),
                done: false,
            });
            e.next_spawn_s = t + headway.sample(rng).max(2.0);
        }
        if n_peds > 0 && t >= next_ped_s {
            agents.push(spawn_ped(rng, t, None));
            next_ped_s = t + ped_headway.sample(rng).max(3.0);
        }
        // Accelerations from the state at t.
        let poses: Vec<(GroundPose, f64, f64, bool, bool)> = agents
            .iter()
            .map(|a| {
                (
                    a.traj.path.pose_at(a.s()),
                    a.v_mps,
                    a.traj.body.length_m,
                    a.done,
                    a.traj.class == RoadUserClass::Pedestrian,
                )
            })
            .collect();
        let mut new_v = vec![0.0; agents.len()];
        for (i, a) in agents.iter().enumerate() {
            if a.done {
                continue;
            }
            let is_ped = a.traj.class == RoadUserClass::Pedestrian;
            let s = a.s();
            let front = a.front();
            let half_len = a.traj.body.length_m / 2.0;
            // Desired speed, lowered ahead of curves.
            let mut v0 = a.v0_mps;
            if !is_ped {
                let mut d = 0.0;
                while d < 40.0 {
                    let k = a.traj.path.curvature_at(front + d);
                    if k > 0.0 {
                        let vc = (LATERAL_ACCEL_MPS2 / k).sqrt();
                        v0 = v0.min((vc * vc + 2.0 * 1.5 * d).sqrt());
                    }
                    d += 1.0;
                }
            }
            // Nearest obstacle: (gap, its speed).
            let mut obstacle: Option<(f64, f64)> = None;
            let mut consider = |gap: f64, v: f64| {
                if obstacle.is_none_or(|(g, _)| gap < g) {
                    obstacle = Some((gap, v));
                }
            };
            if !is_ped {
                let me = poses[i].0;
                for (j, &(p, vj, lj, done, ped)) in poses.iter().enumerate() {
                    if j == i || done || ped {
                        continue;
                    }
                    let dist = (p.x - me.x).hypot(p.y - me.y);
                    if dist > 60.0 {
                        continue;
                    }
                    let ahead =
                        (p.x - me.x) * me.heading_rad.cos() + (p.y - me.y) * me.heading_rad.sin();
                    if ahead <= 0.0 {
                        continue;
                    }
                    let (sj, lateral) = a.traj.path.nearest_in(p.x, p.y, s, s + dist + 3.0);
                    if lateral < 1.6 && sj > s {
                        let gap = sj - s - half_len - lj / 2.0;
                        let along = (p.heading_rad - me.heading_rad).cos();
                        consider(gap, vj * along);
                    }
                }
            }
            if let Some(c) = a.control {
                let green_left = signals.green_left_s(c.movement, t);
                let pos = if is_ped { s } else { front };
                let to_line = c.wait_at_s - pos;
                if to_line > -0.01 {
                    let may_go = if is_ped {
                        // Start crossing only with time to finish it.
                        green_left * a.v0_mps > c.cross_len_m + to_line
                    } else {
                        green_left > 0.0
                    };
                    let can_stop = a.v_mps * a.v_mps / (2.0 * to_line.max(0.01)) < 3.5;
                    if !may_go && (can_stop || is_ped) {
                        consider(to_line - 0.3, 0.0);
                    }
                }
            }
            let v = a.v_mps;
            new_v[i] = if is_ped {
                // Pedestrians walk at their pace and stop at the kerb.
                let target = match obstacle {
                    Some((gap, _)) if gap < 0.05 => 0.0,
                    Some((gap, _)) => a.v0_mps.min(gap / 0.8),
                    None => a.v0_mps,
                };
                v + (target - v).clamp(-1.5 * DT_S, 1.0 * DT_S)
            } else {
                let p = a.idm;
                let mut acc = p.a_max * (1.0 - (v / v0).powi(4));
                if let Some((gap, vl)) = obstacle {
                    let dv = v - vl;
                    let s_star = p.s0_m
                        + (v * p.headway_s + v * dv / (2.0 * (p.a_max * p.b_comf).sqrt())).max(0.0);
                    acc -= p.a_max * (s_star / gap.max(0.1)).powi(2);
                }
                (v + acc.max(-8.0) * DT_S).max(0.0)
            };
        }
        for (i, a) in agents.iter_mut().enumerate() {
            if a.done {
                continue;
            }
            a.v_mps = new_v[i];
            let s = a.s() + a.v_mps * DT_S;
            a.traj.s_m.push(s);
            if s >= a.traj.path.length_m() - a.traj.body.length_m / 2.0 {
                a.done = true;
            }
        }
    }
    // Keep the road users seen in [0, end_s], in order of appearance.
    let mut trajectories: Vec<Trajectory> = agents
        .into_iter()
        .map(|a| a.traj)
        .filter(|t| t.t1_s() >= 0.0 && t.t0_s <= end_s)
        .collect();
    trajectories.sort_by(|a, b| a.t0_s.max(0.0).total_cmp(&b.t0_s.max(0.0)));
    Traffic {
        trajectories,
        signals,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn paths_are_continuous_with_exact_headings() {
        let p = PathBuilder::new(60.0, 5.25, PI)
            .line(49.0)
            .arc(5.75, -FRAC_PI_2)
            .line(49.0)
            .build();
        let end = p.pose_at(p.length_m());
        assert!(
            (end.x - 5.25).abs() < 1e-9 && (end.y - 60.0).abs() < 1e-9,
            "{end:?}"
        );
        assert!((end.heading_rad - FRAC_PI_2).abs() < 1e-12);
        let mut prev = p.pose_at(0.0);
        let mut s = 0.05;
        while s < p.length_m() {
            let q = p.pose_at(s);
            let step = (q.x - prev.x).hypot(q.y - prev.y);
            assert!(step <= 0.05 + 1e-9, "jump at s = {s}: {step}");
            prev = q;
            s += 0.05;
        }
    }

    #[test]
    fn signal_program_cycles() {
        let sp = signal_program(Preset::Intersection);
        assert!(sp.green_left_s(Movement::Approach(0), 0.0) > 3.9);
        assert_eq!(sp.green_left_s(Movement::Approach(1), 0.0), 0.0);
        assert!(sp.green_left_s(Movement::Approach(1), 8.0) > 0.0);
        assert!(sp.green_left_s(Movement::Pedestrians, 31.0) > 0.0);
        assert!(sp.green_left_s(Movement::Approach(0), 41.0) > 0.0);
    }

    #[test]
    fn traffic_moves_stops_and_never_overlaps_in_a_lane() {
        for preset in [Preset::Intersection, Preset::Highway] {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
            let traffic = simulate(preset, 30.0, 1.0, BodyFamily::Standard, &mut rng);
            let n = traffic.trajectories.len();
            assert!(n >= 15, "{preset:?}: {n} road users");
            let classes: std::collections::BTreeSet<_> =
                traffic.trajectories.iter().map(|t| t.class).collect();
            assert_eq!(classes.len(), 6, "{preset:?}: {classes:?}");
            // Someone stops for several seconds; someone moves fast.
            let stopped = traffic.trajectories.iter().any(|t| {
                (0..300)
                    .filter(|k| t.speed_at(*k as f64 * 0.1).is_some_and(|v| v < 0.05))
                    .count()
                    > 50
            });
            assert!(stopped, "{preset:?}: no road user waits");
            // No two vehicles' centres closer than their half lengths (collision check).
            for k in 0..300 {
                let t = k as f64 * 0.1;
                let live: Vec<_> = traffic
                    .trajectories
                    .iter()
                    .filter(|tr| tr.class != RoadUserClass::Pedestrian)
                    .filter_map(|tr| tr.pose_at(t).map(|p| (p, tr.body.width_m)))
                    .collect();
                for i in 0..live.len() {
                    for j in i + 1..live.len() {
                        let d = (live[i].0.x - live[j].0.x).hypot(live[i].0.y - live[j].0.y);
                        assert!(
                            d > 0.5 * (live[i].1 + live[j].1),
                            "{preset:?}: collision at t = {t}: {d}"
                        );
                    }
                }
            }
        }
    }
}
