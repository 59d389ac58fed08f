//! The box stage on simulated scenes with realistic (non-cuboid) road users and default noise,
//! measured the paper's way (Lu & Dai 2023, Tables 4-5): mean distance of the four bottom
//! vertices to the truth, relative length, width and height errors, per class. Masks are the
//! simulator's exact ones, the calibration comes from the GCPs, and the heading is the truth's
//! (standing in for the tracker, issue 7).
//!
//! Issue 6's targets (cars <= 15 cm mean, sizes within 3 %) are NOT met yet: the six-line
//! least-squares fit trades length for width and height on non-cuboid bodies (cars come out
//! about 20 % short, 13 % wide and 13 % low before rectification) and is ill-conditioned for
//! pedestrians. This test prints the table and guards what holds today.

use roadtwin::boxes::{box_of, BoxOptions};
use roadtwin::calibration::pipeline::{run as calibrate, PipelineOptions};
use roadtwin::domain::TrackId;
use roadtwin::formats::coco;
use roadtwin::masks::{CropMask, Instance, Provenance};
use roadtwin::scene::SceneBundle;
use roadtwin::sim::{self, SimConfig};
use std::collections::BTreeMap;

#[derive(Default)]
struct Tally {
    n: usize,
    flagged: usize,
    vertex_cm: Vec<f64>,
    rel_l: Vec<f64>,
    rel_w: Vec<f64>,
    rel_h: Vec<f64>,
    /// Signed relative errors of the constructed (unrectified) box: length, width, height.
    bias: Vec<[f64; 3]>,
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

#[test]
fn boxes_of_simulated_road_users_per_class() {
    let dir = std::env::temp_dir().join(format!("roadtwin-boxes-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let cfg = SimConfig {
        seed: 1,
        duration_s: 3.0,
        cloud_points: 10_000,
        gcp_count: 16,
        gcp_max_depth_m: 18.0,
        ..SimConfig::default()
    };
    let (scene, views) = sim::simulate(&cfg).unwrap();
    sim::bundle::write_bundle(&scene, &views, &dir, &|_, _, _| {}).unwrap();
    let bundle = SceneBundle::open(&dir).unwrap();
    let cals = calibrate(
        &bundle,
        None,
        &PipelineOptions {
            use_video: false,
            traffic_heading_rad: Some(0.0),
            ..Default::default()
        },
    )
    .unwrap();
    let index_of: BTreeMap<TrackId, usize> = (0..scene.traffic.trajectories.len())
        .map(|k| (scene.track_id(k), k))
        .collect();
    let opts = BoxOptions::default();
    let mut tallies: BTreeMap<&'static str, Tally> = BTreeMap::new();
    for (ci, cam) in bundle.config.cameras.iter().enumerate() {
        let cal = &cals[ci].calibration;
        let anns = coco::read(&bundle.resolve(cam.masks.as_deref().unwrap())).unwrap();
        let mut by_frame: BTreeMap<u32, Vec<&coco::MaskAnnotation>> = BTreeMap::new();
        for a in &anns {
            by_frame.entry(a.frame.0).or_default().push(a);
        }
        for (&f, frame_anns) in by_frame.iter().filter(|(f, _)| *f % 6 == 0) {
            let t = scene.cameras[ci].frame_time_s(f);
            let instances: Vec<Instance> = frame_anns
                .iter()
                .map(|a| {
                    let coco::Segmentation::Rle(r) = &a.segmentation else {
                        panic!()
                    };
                    Instance {
                        class: a.class(),
                        label: String::new(),
                        score: 1.0,
                        mask: CropMask::from_rle(r).unwrap(),
                        track_id: a.track_id,
                        provenance: Provenance::Single,
                    }
                })
                .collect();
            for (i, a) in frame_anns.iter().enumerate() {
                if a.visible_fraction.unwrap_or(0.0) < 0.99 || a.truncated != Some(false) {
                    continue;
                }
                let k = index_of[&a.track_id.unwrap()];
                let Some(truth) = scene.footprint_at(k, t) else {
                    continue;
                };
                let c = truth.corners_xy;
                // Heading of the truth (front-left minus rear-left), in the calibration's frame.
                let heading = (c[0][1] - c[1][1]).atan2(c[0][0] - c[1][0]);
                let class = truth.class;
                // Road users on the sidewalk stand 0.15 m above the road plane the calibration
                // lifts to (the height field of the static stage is not used yet): listed apart.
                let ctr = truth.center_xy();
                let road_z = cal
                    .plane
                    .z_at(ctr[0] - cal.world_offset.x, ctr[1] - cal.world_offset.y)
                    + cal.world_offset.z;
                let raised = truth.z - road_z > 0.08;
                let name: &'static str = match (class.name(), raised) {
                    ("pedestrian", true) => "pedestrian (sidewalk)",
                    ("pedestrian", false) => "pedestrian (road)",
                    (n, _) => n,
                };
                // Sidewalk pedestrians again with the true ground height (what the static stage's
                // height field will give).
                let variants: Vec<(&'static str, Option<f64>)> = if raised {
                    vec![
                        (name, None),
                        ("pedestrian (sidewalk, true z)", Some(truth.z)),
                    ]
                } else {
                    vec![(name, None)]
                };
                for (name, ground_z) in variants {
                    let tally = tallies.entry(name).or_default();
                    tally.n += 1;
                    let Ok(b) = box_of(&instances, i, cal, Some(heading), ground_z, &opts) else {
                        tally.flagged += 1;
                        continue;
                    };
                    // Exact masks of fully visible road users: touching a neighbour's mask does not
                    // hide anything here, so only a poor fit or the border keep a box out.
                    if b.flags
                        .iter()
                        .any(|f| !matches!(f, roadtwin::boxes::BoxFlag::Occluded))
                    {
                        tally.flagged += 1;
                        continue;
                    }
                    // The paper's localisation error: the four bottom vertices, best correspondence.
                    let ours: Vec<[f64; 2]> =
                        b.footprint_world.iter().map(|p| [p[0], p[1]]).collect();
                    let mut best = f64::INFINITY;
                    for shift in 0..4 {
                        for rev in [false, true] {
                            let mut s = 0.0;
                            for (j, cj) in c.iter().enumerate() {
                                let o = if rev {
                                    (4 + shift - j) % 4
                                } else {
                                    (shift + j) % 4
                                };
                                s += ((ours[o][0] - cj[0]).powi(2) + (ours[o][1] - cj[1]).powi(2))
                                    .sqrt();
                            }
                            best = best.min(s / 4.0);
                        }
                    }
                    tally.vertex_cm.push(100.0 * best);
                    let len = ((c[0][0] - c[1][0]).powi(2) + (c[0][1] - c[1][1]).powi(2)).sqrt();
                    let wid = ((c[1][0] - c[2][0]).powi(2) + (c[1][1] - c[2][1]).powi(2)).sqrt();
                    tally.rel_l.push((b.ground_box.length_m - len).abs() / len);
                    tally.rel_w.push((b.ground_box.width_m - wid).abs() / wid);
                    tally
                        .rel_h
                        .push((b.ground_box.height_m - truth.height_m).abs() / truth.height_m);
                    tally.bias.push([
                        (b.constructed.length_m - len) / len,
                        (b.constructed.width_m - wid) / wid,
                        (b.constructed.height_m - truth.height_m) / truth.height_m,
                    ]);
                }
            }
        }
    }
    println!(
        "class                          n  flagged  vertex mean / max cm   length %  width %  height %"
    );
    for (name, t) in &tallies {
        let max = t.vertex_cm.iter().copied().fold(0.0, f64::max);
        println!(
            "{name:<29} {:>3} {:>8}  {:>8.1} / {:>6.1}      {:>6.1}   {:>6.1}   {:>6.1}",
            t.n,
            t.flagged,
            mean(&t.vertex_cm),
            max,
            100.0 * mean(&t.rel_l),
            100.0 * mean(&t.rel_w),
            100.0 * mean(&t.rel_h)
        );
    }
    let car = &tallies["car"];
    assert!(
        car.n >= 30 && car.flagged * 10 <= car.n,
        "cars measured: {} of {}",
        car.n - car.flagged,
        car.n
    );
    assert!(
        mean(&car.vertex_cm) < 45.0,
        "car vertex error {:.1} cm",
        mean(&car.vertex_cm)
    );
    let truck = &tallies["truck"];
    assert!(
        mean(&truck.rel_l) < 0.12,
        "truck length error {:.3}",
        mean(&truck.rel_l)
    );
    for (name, t) in &tallies {
        let m = |k: usize| {
            100.0 * t.bias.iter().map(|b| b[k]).sum::<f64>() / t.bias.len().max(1) as f64
        };
        println!(
            "{name:<12} constructed bias: length {:+.1} %, width {:+.1} %, height {:+.1} %",
            m(0),
            m(1),
            m(2)
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}
