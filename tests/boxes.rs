//! The box stage on simulated scenes with realistic (non-cuboid) road users and default noise,
//! measured the paper's way (Lu & Dai 2023, Tables 4-5): mean distance of the four bottom
//! vertices to the truth, relative length, width and height errors, per class. Masks are the
//! simulator's exact ones, the calibration comes from the GCPs, and the ground under the road
//! users from the static stage's height field (sidewalks a curb above the road, from a 100 000
//! point cloud). The heading is the truth's
//! (standing in for the tracker, issue 7), except for the turning road users measured with the
//! heading search.
//!
//! As the paper did with its Table 1, the rectification scales are fitted on one scene
//! (`fit_scales`, what `roadtwin fit-scales` runs) and the accuracy is measured on others.
//!
//!     cargo test --release --test boxes -- --nocapture
#![allow(clippy::unwrap_used)] // tests and benchmarks may panic on a failed step

mod common;

use roadtwin::boxes::truth::{
    fit_scales, measure_bundle, size, GroundSource, HeadingSource, Measured,
};
use roadtwin::boxes::{default_scales, BoxOptions};
use roadtwin::sim::Preset;
use std::collections::BTreeMap;

/// Measures every fully visible road user every `step`-th frame of a simulated scene, with the
/// truth's heading and ground height (`raised`: standing above the road plane, on a sidewalk)
/// and, for turning ones, also with the heading search.
struct Scene {
    straight: Vec<(Measured, bool)>,
    searched: Vec<Measured>,
    /// Per camera: its ground position and the calibration frame's offset (world x, y).
    cameras: Vec<([f64; 2], [f64; 2])>,
}

/// `duration_s` of video at `fps`.
fn measure(
    preset: Preset,
    seed: u64,
    (duration_s, fps): (f64, f64),
    step: u32,
    opts: &BoxOptions,
) -> Scene {
    let sim = common::Simulated::accuracy_scene("boxes", preset, seed, duration_s, fps);
    let (bundle, cals, truth) = (&sim.bundle, &sim.cals, &sim.truth);
    let cal_refs: Vec<_> = cals.iter().map(|c| Some(&c.calibration)).collect();
    // The ground under the road users from the static stage's height field (sidewalks stand a
    // curb above the road plane), the calibration's plane where the cloud has no ground.
    let field = |x: f64, y: f64| sim.static_result.ground_height_in_crs(x, y);
    let run = |heading, step| {
        measure_bundle(
            bundle,
            &cal_refs,
            truth,
            step,
            heading,
            TURNING_RAD_S,
            GroundSource::Field(&field),
            opts,
        )
        .unwrap()
    };
    let straight = run(HeadingSource::Truth, step)
        .into_iter()
        .map(|m| {
            // Standing above the road plane: on a sidewalk.
            let off = cals[m.camera].calibration.world_offset;
            let ctr = m.truth.center_xy();
            let road_z = cals[m.camera]
                .calibration
                .plane
                .z_at(ctr[0] - off.x, ctr[1] - off.y)
                + off.z;
            let raised = m.truth.z - road_z > 0.08;
            (m, raised)
        })
        .collect();
    Scene {
        straight,
        searched: run(HeadingSource::Search, step),
        cameras: cals
            .iter()
            .map(|c| {
                let (cam, off) = (
                    c.calibration.camera.center_in_world(),
                    c.calibration.world_offset,
                );
                ([cam.x + off.x, cam.y + off.y], [off.x, off.y])
            })
            .collect(),
    }
}

/// Where a box's error lies: the distances (m) of the constructed (unrectified) box's footprint
/// corners nearest to and farthest from the camera to the truth's corners nearest and farthest.
fn end_errors_m(m: &Measured, (camera, off): ([f64; 2], [f64; 2])) -> Option<[f64; 2]> {
    let b = m.clean_box(true)?;
    let ours: Vec<[f64; 2]> = b.constructed.corners()[..4]
        .iter()
        .map(|p| [p.x + off[0], p.y + off[1]])
        .collect();
    let range = |p: &[f64; 2]| (p[0] - camera[0]).hypot(p[1] - camera[1]);
    let by_range = |v: &[[f64; 2]]| {
        let mut v = v.to_vec();
        v.sort_by(|a, b| range(a).total_cmp(&range(b)));
        (v[0], v[v.len() - 1])
    };
    let ((near, far), (t_near, t_far)) = (by_range(&ours), by_range(&m.truth.corners_xy));
    let d = |a: [f64; 2], b: [f64; 2]| (a[0] - b[0]).hypot(a[1] - b[1]);
    Some([d(near, t_near), d(far, t_far)])
}

#[derive(Default)]
struct Tally {
    n: usize,
    flagged: usize,
    vertex_cm: Vec<f64>,
    rel: Vec<[f64; 3]>,
}

impl Tally {
    fn add(&mut self, m: &Measured) {
        self.n += 1;
        // Exact masks of fully visible road users: touching a neighbour's mask hides nothing
        // here, so only a poor fit or the border keep a box out.
        let Some(b) = m.clean_box(true) else {
            self.flagged += 1;
            return;
        };
        self.vertex_cm.push(100.0 * m.vertex_error_m().unwrap());
        let (l, w) = size(&m.truth);
        let g = &b.ground_box;
        self.rel.push([
            (g.length_m - l).abs() / l,
            (g.width_m - w).abs() / w,
            (g.height_m - m.truth.height_m).abs() / m.truth.height_m,
        ]);
    }
    fn mean_cm(&self) -> f64 {
        self.vertex_cm.iter().sum::<f64>() / self.vertex_cm.len().max(1) as f64
    }
    fn max_cm(&self) -> f64 {
        self.vertex_cm.iter().copied().fold(0.0, f64::max)
    }
    fn rel(&self, k: usize) -> f64 {
        self.rel.iter().map(|r| r[k]).sum::<f64>() / self.rel.len().max(1) as f64
    }
    fn row(&self, name: &str) -> String {
        format!(
            "{name:<22} {:>4} {:>7}  {:>6.1} / {:>5.1}   {:>6.1}  {:>6.1}  {:>6.1}",
            self.n,
            self.flagged,
            self.mean_cm(),
            self.max_cm(),
            100.0 * self.rel(0),
            100.0 * self.rel(1),
            100.0 * self.rel(2)
        )
    }
}

/// The measured region: road users within 40 m of the camera on the ground (the paper's
/// intersection, seen from a corner pole). Further away one pixel spans more than 15 cm of
/// ground along the view (range^2 / (focal x camera height)), and the table lists those apart.
const MAX_RANGE_M: f64 = 40.0;

/// Turning: heading rate above 8 deg/s.
const TURNING_RAD_S: f64 = 8.0 * std::f64::consts::PI / 180.0;

#[test]
fn boxes_of_simulated_road_users_per_class() {
    // Fit the scales on one scene...
    let mut opts = BoxOptions::default();
    let mut train = Vec::new();
    for preset in [Preset::Intersection, Preset::Highway] {
        let s = measure(preset, 1, (3.0, 30.0), 3, &opts);
        // The class's scales are those of its first body type (they apply to all its types):
        // fitted on the views boxed as it.
        let first = |b: &roadtwin::boxes::RoadUserBox| opts.bodies[b.class.index()][0].name;
        train.extend(
            s.straight
                .into_iter()
                .filter(|(m, _)| m.range_m <= MAX_RANGE_M)
                .filter(|(m, _)| m.result.as_ref().is_ok_and(|b| b.body == first(b)))
                .map(|(m, _)| m),
        );
    }
    let fitted = fit_scales(&train, 10);
    let mut stale = Vec::new();
    println!(
        "rectification scales fitted on both presets' seed 1 (class: length, width, samples):"
    );
    for f in &fitted {
        println!(
            "  {:<12} {:.3} {:.3} {:>4}   mean |rel. error| length {:.1} -> {:.1} %, width {:.1} -> {:.1} %",
            f.class.name(),
            f.scales.length,
            f.scales.width,
            f.samples,
            100.0 * f.rel_error_before[0],
            100.0 * f.rel_error_after[0],
            100.0 * f.rel_error_before[1],
            100.0 * f.rel_error_after[1]
        );
        // The shipped defaults are this fit: they must follow the shape models.
        let d = default_scales(f.class);
        if (d.length - f.scales.length).abs() >= 0.01 || (d.width - f.scales.width).abs() >= 0.01 {
            stale.push(format!(
                "boxes::default_scales({}) = {d:?} no longer matches the fit {:?}",
                f.class.name(),
                f.scales
            ));
        }
        opts.scales[f.class.index()] = f.scales;
    }
    // All of them at once, so that one run tells every value to change.
    assert!(stale.is_empty(), "update them:\n{}", stale.join("\n"));
    // ... and measure on others.
    let mut tallies: BTreeMap<String, Tally> = BTreeMap::new();
    let mut searched: BTreeMap<String, Tally> = BTreeMap::new();
    let mut ranges: BTreeMap<u32, Tally> = BTreeMap::new();
    let mut all_straight = Tally::default();
    let mut all_searched = Tally::default();
    let mut ends: BTreeMap<String, Vec<[f64; 2]>> = BTreeMap::new();
    for (preset, seed, clip) in [
        (Preset::Intersection, 2, (3.0, 30.0)),
        (Preset::Intersection, 3, (3.0, 30.0)),
        (Preset::Highway, 2, (3.0, 30.0)),
        // Longer, at a lower frame rate: turning road users.
        (Preset::Intersection, 4, (16.0, 3.0)),
        (Preset::Intersection, 5, (16.0, 3.0)),
    ] {
        let long = clip.0 > 3.0;
        let s = measure(preset, seed, clip, if long { 1 } else { 3 }, &opts);
        for (m, raised) in &s.straight {
            if long {
                if m.yaw_rate_rad_s.abs() > TURNING_RAD_S && m.range_m <= MAX_RANGE_M {
                    all_straight.add(m);
                }
                continue;
            }
            let mut name = m.truth.class.name().to_string();
            if *raised {
                name.push_str(" (sidewalk)");
            }
            if m.range_m > MAX_RANGE_M {
                ranges
                    .entry(((m.range_m / 20.0).floor() as u32 * 20).min(80))
                    .or_default()
                    .add(m);
                continue;
            }
            if let Some(e) = end_errors_m(m, s.cameras[m.camera]) {
                ends.entry(name.clone()).or_default().push(e);
            }
            tallies.entry(name).or_default().add(m);
        }
        for m in s.searched.iter().filter(|m| m.range_m <= MAX_RANGE_M) {
            searched
                .entry(m.truth.class.name().to_string())
                .or_default()
                .add(m);
            all_searched.add(m);
        }
    }
    println!("\nevaluated on intersection seeds 2, 3 and highway seed 2 (3 s at 30 fps), every 3rd frame, within {MAX_RANGE_M} m:");
    println!("class                     n flagged  vertex mean / max cm  length%  width% height%");
    for (name, t) in &tallies {
        println!("{}", t.row(name));
    }
    println!("the constructed box (before rectification), mean distance of its footprint corner nearest the camera / farthest from it to the truth's, cm:");
    for (name, e) in &ends {
        let mean = |k: usize| 100.0 * e.iter().map(|v| v[k]).sum::<f64>() / e.len() as f64;
        println!(
            "{name:<22} {:>4}  {:>6.1} / {:>6.1}",
            e.len(),
            mean(0),
            mean(1)
        );
    }
    println!("\nfurther than {MAX_RANGE_M} m (all classes):");
    for (r, t) in &ranges {
        println!("{}", t.row(&format!("{r}+ m")));
    }
    println!("\nturning road users (yaw rate > 8 deg/s) within {MAX_RANGE_M} m, intersection seeds 4, 5 (16 s at 3 fps), heading from the truth vs searched:");
    println!("{}", all_straight.row("turning, track heading"));
    println!("{}", all_searched.row("turning, searched"));
    for (name, t) in &searched {
        println!("{}", t.row(&format!("  searched {name}")));
    }

    // Issue 6's targets.
    let car = &tallies["car"];
    assert!(
        car.n >= 60 && car.flagged * 10 <= car.n,
        "cars measured: {} of {}",
        car.n - car.flagged,
        car.n
    );
    assert!(
        car.mean_cm() <= 15.0,
        "car vertex error {:.1} cm",
        car.mean_cm()
    );
    assert!(
        car.max_cm() <= 40.0,
        "car max vertex error {:.1} cm",
        car.max_cm()
    );
    for (name, limit) in [("pedestrian", 10.0), ("pedestrian (sidewalk)", 10.0)] {
        let t = &tallies[name];
        assert!(t.mean_cm() <= limit, "{name}: {:.1} cm", t.mean_cm());
    }
    for (name, limit) in [("car", 0.03), ("bus", 0.03), ("truck", 0.03)] {
        let t = &tallies[name];
        for (k, what) in ["length", "width", "height"].iter().enumerate() {
            assert!(
                t.rel(k) <= limit,
                "{name} {what} error {:.2} %",
                100.0 * t.rel(k)
            );
        }
    }
    let turning_cars = &searched["car"];
    assert!(
        turning_cars.n >= 30 && turning_cars.mean_cm() <= 2.0 * car.mean_cm(),
        "turning cars {:.1} cm vs straight {:.1} cm",
        turning_cars.mean_cm(),
        car.mean_cm()
    );
    assert!(all_straight.mean_cm() <= 2.0 * car.mean_cm());
}

/// The site's structures cut silhouettes as nearer road users do: on both presets' seed-1
/// scenes, every instance whose box the structures (the static stage's cloud above the ground,
/// [`roadtwin::boxes::Scenery`]) mark partly hidden is boxed nearer its truth than without them.
/// The highway's pedestrian waiting behind a sign plate (its legs hidden) was boxed 0.9 m tall
/// and 5 m beyond where it stood.
#[test]
fn structures_cut_silhouettes_like_nearer_road_users() {
    use roadtwin::boxes::{box_of, BoxFlag, GroundHeight, Scenery};
    let opts = BoxOptions::default();
    // (class, footprint centre error with the structures, without), m.
    let mut cut: Vec<(roadtwin::domain::RoadUserClass, f64, f64)> = Vec::new();
    for preset in [Preset::Intersection, Preset::Highway] {
        let sim = common::Simulated::accuracy_scene("scenery", preset, 1, 2.0, 15.0);
        let field = |x: f64, y: f64| sim.static_result.ground_height_in_crs(x, y);
        let structures = sim
            .static_result
            .structure_points_in_crs(roadtwin::boxes::scenery::MIN_HEIGHT_M);
        assert!(
            structures.len() > 1000,
            "{} structure points",
            structures.len()
        );
        let sceneries: Vec<Scenery> = sim
            .cals
            .iter()
            .map(|c| Scenery::from_points_in_crs(&c.calibration, &structures))
            .collect();
        every_third_frame(&sim, |ci, t, instances| {
            let cal = &sim.cals[ci].calibration;
            let scenery = &sceneries[ci];
            for (i, inst) in instances.iter().enumerate() {
                let Some(truth) = inst.track_id.and_then(|id| sim.truth.at(id, t)) else {
                    continue;
                };
                let g = GroundHeight::Field(&field);
                let (Ok(with), Ok(without)) = (
                    box_of(instances, i, cal, Some(scenery), None, g, &opts),
                    box_of(instances, i, cal, None, None, g, &opts),
                ) else {
                    continue;
                };
                let occluded =
                    |b: &roadtwin::boxes::RoadUserBox| b.flags.contains(&BoxFlag::Occluded);
                if occluded(&with) && !occluded(&without) {
                    let err = |b: &roadtwin::boxes::RoadUserBox| centre_error_m(b, &truth);
                    cut.push((with.class, err(&with), err(&without)));
                }
            }
        });
    }
    let mean = |k: usize, ped: bool| {
        let v: Vec<f64> = cut
            .iter()
            .filter(|c| !ped || c.0 == roadtwin::domain::RoadUserClass::Pedestrian)
            .map(|c| if k == 1 { c.1 } else { c.2 })
            .collect();
        (v.iter().sum::<f64>() / v.len().max(1) as f64, v.len())
    };
    let ((with, n), (without, _)) = (mean(1, false), mean(2, false));
    let ((ped_with, n_ped), (ped_without, _)) = (mean(1, true), mean(2, true));
    println!(
        "cut by structures: {n} boxes, footprint centre error {with:.2} m (without the structures {without:.2} m); pedestrians {n_ped}: {ped_with:.2} m ({ped_without:.2} m)"
    );
    for class in roadtwin::domain::RoadUserClass::ALL {
        let v: Vec<_> = cut.iter().filter(|c| c.0 == class).collect();
        if !v.is_empty() {
            println!(
                "  {:<12} {:3}: {:.2} m ({:.2} m)",
                class.name(),
                v.len(),
                v.iter().map(|c| c.1).sum::<f64>() / v.len() as f64,
                v.iter().map(|c| c.2).sum::<f64>() / v.len() as f64
            );
        }
    }
    assert!(n >= 20 && n_ped >= 5, "{n} boxes cut, {n_ped} pedestrians");
    assert!(
        with < without,
        "{with:.2} m with the structures, {without:.2} m without"
    );
    assert!(
        ped_with < 0.5 * ped_without,
        "pedestrians {ped_with:.2} m with the structures, {ped_without:.2} m without"
    );
}

/// Distance of a box's footprint centre from the truth's, m.
fn centre_error_m(
    b: &roadtwin::boxes::RoadUserBox,
    truth: &roadtwin::domain::FootprintSample,
) -> f64 {
    let c = b
        .footprint_world
        .iter()
        .fold([0.0, 0.0], |a, p| [a[0] + p[0] / 4.0, a[1] + p[1] / 4.0]);
    let tc = truth.center_xy();
    (c[0] - tc[0]).hypot(c[1] - tc[1])
}

/// Every third frame of each camera of a simulated scene: the camera's index, the frame's time
/// and its exact instance masks.
fn every_third_frame(
    sim: &common::Simulated,
    each: impl FnMut(usize, f64, &[roadtwin::masks::Instance]),
) {
    every_nth_frame(sim, 3, each)
}

/// Every vehicle (car, bus, truck) instance with a truth in every `n`-th frame of each camera of
/// a simulated scene: the camera's index, the frame's instances, the vehicle's index among
/// them, its road user and its truth at the frame's time.
fn each_vehicle(
    sim: &common::Simulated,
    n: u32,
    mut each: impl FnMut(
        usize,
        &[roadtwin::masks::Instance],
        usize,
        roadtwin::domain::TrackId,
        roadtwin::domain::FootprintSample,
    ),
) {
    use roadtwin::domain::RoadUserClass;
    every_nth_frame(sim, n, |ci, t, instances| {
        for (i, inst) in instances.iter().enumerate() {
            let vehicle = matches!(
                inst.class,
                Some(RoadUserClass::Car | RoadUserClass::Bus | RoadUserClass::Truck)
            );
            let Some(id) = inst.track_id.filter(|_| vehicle) else {
                continue;
            };
            if let Some(truth) = sim.truth.at(id, t) {
                each(ci, instances, i, id, truth);
            }
        }
    });
}

/// Every `n`-th frame of each camera of a simulated scene, as [`every_third_frame`].
fn every_nth_frame(
    sim: &common::Simulated,
    n: u32,
    mut each: impl FnMut(usize, f64, &[roadtwin::masks::Instance]),
) {
    use roadtwin::masks::files::CocoSource;
    use roadtwin::masks::{ClassMap, FrameRef, MaskSource};
    for (ci, cam) in sim.bundle.config.cameras.iter().enumerate() {
        let k = &sim.cals[ci].calibration.camera.intrinsics;
        let mut source = CocoSource::open(
            &sim.bundle.resolve(cam.masks.as_ref().unwrap()),
            ClassMap::default(),
        )
        .unwrap();
        let fps = cam.fps.unwrap();
        for f in 0..sim.scene.cameras[ci].frame_count {
            let instances = source
                .instances(&FrameRef {
                    index: roadtwin::domain::FrameIdx(f),
                    width: k.width_px,
                    height: k.height_px,
                    bgr: &[],
                    half_bgr: None,
                })
                .unwrap();
            if f % n == 0 {
                each(ci, cam.start_s + f as f64 / fps, &instances);
            }
        }
    }
}

/// A vehicle partly hidden by a nearer road user, with no track to give its heading (its
/// track's first frames): the box stage searches its heading, since a cut outline agrees with a
/// box at a wrong heading as well as with the right one. Against the same silhouettes boxed at
/// the calibration's traffic heading and never searched (the better of its two directions), the
/// searched boxes stand nearer the truth:
///
///     cargo test --release --test boxes partly_hidden -- --nocapture
#[test]
fn partly_hidden_vehicles_without_a_track_search_their_heading() {
    use roadtwin::boxes::truth::heading;
    use roadtwin::boxes::{box_of, BoxFlag, GroundHeight};
    let opts = BoxOptions::default();
    // Per box: (searched, centre error searched, at the traffic heading, heading error, deg).
    let mut boxes: Vec<(bool, f64, f64, f64)> = Vec::new();
    for preset in [Preset::Intersection, Preset::Highway] {
        let sim = common::Simulated::accuracy_scene("hidden-heading", preset, 1, 2.0, 15.0);
        let field = |x: f64, y: f64| sim.static_result.ground_height_in_crs(x, y);
        each_vehicle(&sim, 3, |ci, instances, i, _, truth| {
            let cal = &sim.cals[ci].calibration;
            let g = GroundHeight::Field(&field);
            let Ok(free) = box_of(instances, i, cal, None, None, g, &opts) else {
                return;
            };
            if !free.flags.contains(&BoxFlag::Occluded) {
                return;
            }
            let Ok(fixed) = box_of(
                instances,
                i,
                cal,
                None,
                Some(cal.traffic_heading_rad),
                g,
                &opts,
            ) else {
                return;
            };
            let fixed = match box_of(
                instances,
                i,
                cal,
                None,
                Some(cal.traffic_heading_rad + std::f64::consts::PI),
                g,
                &opts,
            ) {
                Ok(b) if b.outline_px < fixed.outline_px => b,
                _ => fixed,
            };
            let err = |b: &roadtwin::boxes::RoadUserBox| centre_error_m(b, &truth);
            // As an axis: a box seen from one side cannot tell front from back.
            let d =
                (free.ground_box.heading_rad - heading(&truth)).rem_euclid(std::f64::consts::PI);
            let d_deg = d.min(std::f64::consts::PI - d).to_degrees();
            boxes.push((free.heading_searched, err(&free), err(&fixed), d_deg));
        });
    }
    let n = boxes.len();
    let searched = boxes.iter().filter(|b| b.0).count();
    let mean = |k: usize| boxes.iter().map(|b| [b.1, b.2, b.3][k]).sum::<f64>() / n.max(1) as f64;
    let mut heading_err: Vec<f64> = boxes.iter().map(|b| b.3).collect();
    heading_err.sort_by(f64::total_cmp);
    let median = heading_err.get(n / 2).copied().unwrap_or(f64::NAN);
    println!(
        "partly hidden vehicles, no track heading: {n} boxes, {searched} searched; footprint centre error {:.2} m (at the traffic heading {:.2} m); heading error mean {:.1} deg, median {median:.1} deg",
        mean(0),
        mean(1),
        mean(2)
    );
    assert!(n >= 30, "too few partly hidden vehicles: {n}");
    // The others: flagged occluded by a touching nearer mask with no hull vertex hidden (not
    // searched), or searched with no box outlining the silhouette better than the first fit's.
    assert!(
        searched * 10 >= n * 9,
        "{searched} of {n} partly hidden vehicles' headings searched"
    );
    assert!(
        mean(0) < mean(1),
        "searched {:.2} m vs traffic heading {:.2} m",
        mean(0),
        mean(1)
    );
}

/// A whole vehicle crossing the traffic direction (its heading, as an axis, at least 20 degrees
/// from the calibration's traffic axis: at the intersection, the other road's traffic and the
/// turning) with no track to give its heading (its track's first frames): boxed at the traffic
/// heading its silhouette's tangent lines can still be met, by a box of an implausible size
/// and at the wrong place, and the box stage searches the heading when the size is more than
/// [`roadtwin::boxes::SEARCH_MIN_SIZE_MISFIT`] from its class's prior. Against the same
/// silhouettes boxed at the traffic heading and never searched (the better of its two
/// directions), seed 1 of both presets, 2 s, every third frame: 118 boxes, all searched,
/// footprint centre 0.64 m off (29 over 1 m) against 1.21 m (65):
///
///     cargo test --release --test boxes crossing -- --nocapture
#[test]
fn whole_vehicles_crossing_the_traffic_direction_without_a_track() {
    use roadtwin::boxes::truth::heading;
    use roadtwin::boxes::{box_of, GroundHeight};
    use std::f64::consts::PI;
    let opts = BoxOptions::default();
    // Per box: (searched, centre error searched, at the traffic heading).
    let mut boxes: Vec<(bool, f64, f64)> = Vec::new();
    for preset in [Preset::Intersection, Preset::Highway] {
        let sim = common::Simulated::accuracy_scene("crossing", preset, 1, 2.0, 15.0);
        let field = |x: f64, y: f64| sim.static_result.ground_height_in_crs(x, y);
        each_vehicle(&sim, 3, |ci, instances, i, _, truth| {
            let cal = &sim.cals[ci].calibration;
            let axis = (heading(&truth) - cal.traffic_heading_rad).rem_euclid(PI);
            if axis.min(PI - axis) < 20f64.to_radians() {
                return;
            }
            let g = GroundHeight::Field(&field);
            let Ok(free) = box_of(instances, i, cal, None, None, g, &opts) else {
                return;
            };
            if !free.flags.is_empty() {
                return;
            }
            let at = |h: f64| box_of(instances, i, cal, None, Some(h), g, &opts).ok();
            let fixed = match (
                at(cal.traffic_heading_rad),
                at(cal.traffic_heading_rad + PI),
            ) {
                (Some(a), Some(b)) => {
                    if b.outline_px < a.outline_px {
                        b
                    } else {
                        a
                    }
                }
                (Some(a), None) | (None, Some(a)) => a,
                (None, None) => return,
            };
            let err = |b: &roadtwin::boxes::RoadUserBox| centre_error_m(b, &truth);
            boxes.push((free.heading_searched, err(&free), err(&fixed)));
        });
    }
    let n = boxes.len();
    let searched = boxes.iter().filter(|b| b.0).count();
    let mean = |k: usize| boxes.iter().map(|b| [b.1, b.2][k]).sum::<f64>() / n.max(1) as f64;
    let far = |k: usize| boxes.iter().filter(|b| [b.1, b.2][k] > 1.0).count();
    println!(
        "whole vehicles crossing the traffic direction, no track heading: {n} boxes, {searched} searched; footprint centre error {:.2} m, {} over 1 m (at the traffic heading {:.2} m, {} over 1 m)",
        mean(0),
        far(0),
        mean(1),
        far(1)
    );
    assert!(n >= 30, "too few crossing vehicles: {n}");
    // Searched from 1.5 sigma, 105 of these 118 boxes were (0.74 m).
    assert!(
        searched * 100 >= n * 98,
        "{searched} of {n} crossing vehicles' headings searched"
    );
    assert!(
        mean(0) < 0.75 * mean(1),
        "searched {:.2} m vs traffic heading {:.2} m",
        mean(0),
        mean(1)
    );
}

/// A partly hidden vehicle (its silhouette cut by a nearer road user or the image border)
/// boxed with its own size, the median of its whole views' boxes (what its track knows,
/// [`roadtwin::boxes::TrackHint`]), against the same silhouette boxed with its class's size
/// prior, both at the truth's heading: the cut hides one end, and the class's prior lets the
/// box end at the cut, so its centre moves as the cut moves. Seed 1 of both presets, 2 s: 84
/// cut views of road users with 5 whole views agreeing on their length; length error 0.59 ->
/// 0.28 m, the centre's offset from the truth moving 0.62 -> 0.48 m between cut views 0.2 s
/// apart, the centre error itself 0.618 -> 0.615 m (the whole views' median can itself be
/// several per cent off, and a tight length slides some hidden-contact boxes along the
/// view).
///
///     cargo test --release --test boxes own_size -- --nocapture
#[test]
fn partly_hidden_vehicles_boxed_with_their_own_size() {
    use roadtwin::boxes::truth::{heading, size};
    use roadtwin::boxes::{box_of_hinted, GroundHeight, TrackHint};
    use std::collections::HashMap;
    let opts = BoxOptions::default();
    // Per box: centre error and length error (m), with the class's prior and with its own size.
    let mut errors: Vec<[f64; 4]> = Vec::new();
    // Per road user, camera and preset, its cut views' centre offsets from the truth (class
    // prior, own size), in frame order.
    type Offsets = Vec<[[f64; 2]; 2]>;
    let mut offsets: HashMap<(u32, usize, bool), Offsets> = HashMap::new();
    for preset in [Preset::Intersection, Preset::Highway] {
        let sim = common::Simulated::accuracy_scene("own-size", preset, 1, 2.0, 15.0);
        let field = |x: f64, y: f64| sim.static_result.ground_height_in_crs(x, y);
        let g = GroundHeight::Field(&field);
        let hint = |h: f64, size_prior| TrackHint {
            heading_rad: Some(h),
            size_prior,
            body: None,
        };
        // First the whole views' sizes of each road user (every frame), then its cut views.
        let mut whole: HashMap<u32, Vec<[f64; 3]>> = HashMap::new();
        each_vehicle(&sim, 1, |ci, instances, i, id, truth| {
            let cal = &sim.cals[ci].calibration;
            let h = hint(heading(&truth), None);
            if let Ok(b) = box_of_hinted(instances, i, cal, None, h, g, &opts) {
                if b.flags.is_empty() {
                    let s = &b.ground_box;
                    whole
                        .entry(id.0)
                        .or_default()
                        .push([s.length_m, s.width_m, s.height_m]);
                }
            }
        });
        each_vehicle(&sim, 3, |ci, instances, i, id, truth| {
            let cal = &sim.cals[ci].calibration;
            let inst = &instances[i];
            // As a track knows its size ([`roadtwin::tracking::Track::whole_size_m`]): the
            // median of at least 5 whole views, agreeing on the length within 2 %.
            let Some(sizes) = whole.get(&id.0).filter(|s| s.len() >= 5) else {
                return;
            };
            let median = |k: usize| {
                let mut v: Vec<f64> = sizes.iter().map(|s| s[k]).collect();
                roadtwin::geometry::median(&mut v).unwrap()
            };
            let own_size = [0, 1, 2].map(median);
            let mut dev: Vec<f64> = sizes.iter().map(|s| (s[0] - own_size[0]).abs()).collect();
            if roadtwin::geometry::median(&mut dev).unwrap() > 0.02 * own_size[0] {
                return;
            }
            let own = opts.known_size_prior(inst.class.unwrap(), own_size);
            let psi = heading(&truth);
            let Ok(class_prior) = box_of_hinted(instances, i, cal, None, hint(psi, None), g, &opts)
            else {
                return;
            };
            if !class_prior.silhouette_cut {
                return;
            }
            let Ok(own_size) =
                box_of_hinted(instances, i, cal, None, hint(psi, Some(own)), g, &opts)
            else {
                return;
            };
            let length = size(&truth).0;
            let off = |b: &roadtwin::boxes::RoadUserBox| {
                let c = b
                    .footprint_world
                    .iter()
                    .fold([0.0, 0.0], |a, p| [a[0] + p[0] / 4.0, a[1] + p[1] / 4.0]);
                let tc = truth.center_xy();
                [c[0] - tc[0], c[1] - tc[1]]
            };
            offsets
                .entry((id.0, ci, preset == Preset::Highway))
                .or_default()
                .push([off(&class_prior), off(&own_size)]);
            errors.push([
                centre_error_m(&class_prior, &truth),
                centre_error_m(&own_size, &truth),
                (class_prior.ground_box.length_m - length).abs(),
                (own_size.ground_box.length_m - length).abs(),
            ]);
        });
    }
    let n = errors.len();
    let mean = |k: usize| errors.iter().map(|e| e[k]).sum::<f64>() / n.max(1) as f64;
    // What a speed sees: how far the offset moves from one cut view to the next (3 frames).
    let mut steps: Vec<[f64; 2]> = Vec::new();
    for v in offsets.values() {
        for w in v.windows(2) {
            let d = |k: usize| (w[1][k][0] - w[0][k][0]).hypot(w[1][k][1] - w[0][k][1]);
            steps.push([d(0), d(1)]);
        }
    }
    let step = |k: usize| steps.iter().map(|s| s[k]).sum::<f64>() / steps.len().max(1) as f64;
    println!(
        "partly hidden vehicles with whole views: {n} boxes; footprint centre error {:.3} m with the class's size prior, {:.3} m with their own size; length error {:.3} m / {:.3} m; centre offset's change between cut views 0.2 s apart {:.3} m / {:.3} m (n {})",
        mean(0),
        mean(1),
        mean(2),
        mean(3),
        step(0),
        step(1),
        steps.len()
    );
    assert!(n >= 30, "too few partly hidden vehicles: {n}");
    assert!(
        steps.len() >= 30,
        "too few consecutive cut views: {}",
        steps.len()
    );
    // The length is what the cut hides, and what the own size gives back; the centre then
    // stays put as the cut moves, though on average it stands no nearer (the whole views'
    // median can itself be several per cent off, a car's 4.03 m against 4.42, and a tight
    // length slides some boxes with a hidden ground contact along the view).
    assert!(
        mean(3) < 0.7 * mean(2),
        "length error with own size {:.3} m vs class prior {:.3} m",
        mean(3),
        mean(2)
    );
    assert!(
        step(1) < 0.9 * step(0),
        "centre offset's change with own size {:.3} m vs class prior {:.3} m",
        step(1),
        step(0)
    );
    assert!(
        mean(1) < 1.05 * mean(0),
        "centre error with own size {:.3} m vs class prior {:.3} m",
        mean(1),
        mean(0)
    );
}

/// Which catalogue entry the box stage should pick for each of the varied family's body types
/// (`None`: several fit as well, no entry is wrong).
fn expected_entry(kind: &str) -> Option<&'static str> {
    Some(match kind {
        "hatchback" => "hatchback",
        "wagon" => "wagon",
        "suv" => "suv",
        "van" => "van",
        "pickup" => "pickup",
        "fastback" | "sedan" => "sedan",
        "box_truck" => "box_truck",
        "tanker" | "flatbed" => "hooded",
        "semi_trailer" => "semi_trailer",
        "city_bus" => "city_bus",
        "coach" => "coach",
        _ => return None,
    })
}

/// Single whole views of the simulator's second body family (bodies the fitting catalogue was
/// not drawn from: mirrors, roof boxes, bull bars, open beds), each boxed once with the
/// catalogue's choice of body type (no track belief: the catalogue's prior) and once with each
/// class's default body only, the truth's heading, within 40 m: per body type, the share of
/// views whose chosen entry is the one expected, the vertex error both ways and the length and
/// width bias. Held-out scenes: varied family, intersection seed 7 and highway seed 8 (and the
/// standard family's intersection seed 7 beside them, not counted in the totals), 3 s at
/// 30 fps, every third frame. Measured: a single view keeps the likely type unless another is
/// clearly better ([`roadtwin::boxes::BODY_SWITCH_MIN_NATS`]): 59 % of 338 vehicle views on the
/// expected type, vertex 24.0 cm against 22.7 cm with one body per class (pickup 26.6 / 28.9,
/// SUV 22.1 / 18.8, tanker 70 / 49); the beliefs of all of a road user's views: 9 of 10 road
/// users on the expected type. The car types come out 9-12 % short before the class's
/// rectification, whatever the type, and the standard family's bodies all keep their type.
///
///     cargo test --release --test boxes other_bodies -- --nocapture
#[test]
fn boxes_of_other_bodies_per_body_type() {
    use roadtwin::bodies::BodyBelief;
    use roadtwin::sim::shapes::BodyFamily;
    let chosen = BoxOptions::default();
    let single = BoxOptions::default().one_body_per_class();
    // Per body type: (views, right entry, vertex cm with the choice, vertex cm single, signed
    // relative length and width errors with the choice).
    type KindTally = (usize, usize, Vec<f64>, Vec<f64>, Vec<[f64; 2]>);
    let mut by_kind: BTreeMap<String, KindTally> = BTreeMap::new();
    // Per road user, its views' belief over the body types, as its track would gather it.
    let mut beliefs: BTreeMap<(&str, u32), (&str, BodyBelief)> = BTreeMap::new();
    for (family, preset, seed) in [
        (BodyFamily::Varied, Preset::Intersection, 7),
        (BodyFamily::Varied, Preset::Highway, 8),
        (BodyFamily::Standard, Preset::Intersection, 7),
    ] {
        let cfg = roadtwin::sim::SimConfig {
            seed,
            preset,
            duration_s: 3.0,
            cloud_points: 100_000,
            gcp_count: 16,
            gcp_max_depth_m: 18.0,
            bodies: family,
            ..roadtwin::sim::SimConfig::default()
        };
        let sim = common::Simulated::new("other-bodies", &cfg);
        let tag = if family == BodyFamily::Standard {
            "standard "
        } else {
            ""
        };
        let cal_refs: Vec<_> = sim.cals.iter().map(|c| Some(&c.calibration)).collect();
        let field = |x: f64, y: f64| sim.static_result.ground_height_in_crs(x, y);
        let run = |opts: &BoxOptions| {
            measure_bundle(
                &sim.bundle,
                &cal_refs,
                &sim.truth,
                3,
                HeadingSource::Truth,
                TURNING_RAD_S,
                GroundSource::Field(&field),
                opts,
            )
            .unwrap()
        };
        let (a, b) = (run(&chosen), run(&single));
        assert_eq!(a.len(), b.len());
        for (m, s) in a.iter().zip(&b) {
            if m.range_m > MAX_RANGE_M {
                continue;
            }
            let (Some(bx), Some(_)) = (m.clean_box(true), s.clean_box(true)) else {
                continue;
            };
            let kind = sim.scene.traffic.trajectories[m.truth.id.0 as usize - 1]
                .body
                .kind;
            if let Some(ll) = bx.body_log_lik {
                beliefs
                    .entry((tag, m.truth.id.0))
                    .or_insert_with(|| (kind, BodyBelief::prior(bx.class)))
                    .1
                    .update(&ll);
            }
            let e = by_kind.entry(format!("{tag}{kind}")).or_default();
            e.0 += 1;
            e.1 += expected_entry(kind).is_none_or(|want| want == bx.body) as usize;
            e.2.push(100.0 * m.vertex_error_m().unwrap());
            e.3.push(100.0 * s.vertex_error_m().unwrap());
            let (l, w) = size(&m.truth);
            e.4.push([
                bx.ground_box.length_m / l - 1.0,
                bx.ground_box.width_m / w - 1.0,
            ]);
        }
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
    println!("body type                   views  right entry  vertex cm: catalogue / one body per class   length, width bias %");
    let (mut views, mut right, mut all_a, mut all_b) = (0, 0, Vec::new(), Vec::new());
    for (kind, (n, ok, a, b, rel)) in &by_kind {
        let bias = |k: usize| 100.0 * rel.iter().map(|r| r[k]).sum::<f64>() / rel.len() as f64;
        println!(
            "{kind:<26} {n:>6}  {:>9.0} %  {:>8.1} / {:>5.1}   {:>+6.1} {:>+6.1}",
            100.0 * *ok as f64 / *n as f64,
            mean(a),
            mean(b),
            bias(0),
            bias(1)
        );
        if !kind.starts_with("standard") && expected_entry(kind).is_some() {
            views += n;
            right += ok;
            all_a.extend(a);
            all_b.extend(b);
        }
    }
    println!(
        "vehicles: {views} views, {:.0} % the expected entry; vertex {:.1} cm against {:.1} cm",
        100.0 * right as f64 / views.max(1) as f64,
        mean(&all_a),
        mean(&all_b)
    );
    // Per road user: the type its views' belief settles on.
    let (mut users, mut users_right) = (0, 0);
    let mut per_kind: BTreeMap<&str, (usize, usize)> = BTreeMap::new();
    for ((tag, _), (kind, b)) in &beliefs {
        let Some(want) = expected_entry(kind).filter(|_| tag.is_empty()) else {
            continue;
        };
        let e = per_kind.entry(kind).or_default();
        e.0 += 1;
        e.1 += (b.best_name() == want) as usize;
        users += 1;
        users_right += (b.best_name() == want) as usize;
    }
    println!("per road user, the belief of all its whole views: {per_kind:?}");
    println!("vehicles: {users_right} of {users} road users' beliefs on the expected type");
    assert!(views >= 100, "too few vehicle views: {views}");
    // A single view departs from the likely type only on clear evidence
    // (`BODY_SWITCH_MIN_NATS`); a road user's views together choose its type.
    assert!(
        users_right * 10 >= users * 6,
        "{users_right} of {users} road users' beliefs on the expected type"
    );
}
