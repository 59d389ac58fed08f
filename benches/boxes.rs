//! The box stage per road user.
//!
//! - `construct_box_cuboid`: the geometry alone, a cuboid's exact silhouette (six tangent lines,
//!   Levenberg-Marquardt from the best of three starting sizes).
//! - `silhouette_hull_car`: the convex hull of a mask's outline, undistorted.
//! - `box_from_hull_car_track_heading`: construction with the class's shape model and size
//!   prior, rectification and lifting, from the hull, without a track's body-type belief (every
//!   car type is fitted).
//! - `box_of_*`: what the pipeline pays per road user: hull, box, and the mask's flags (border,
//!   touching masks), on the simulator's exact masks of fully visible cars (1080p), over all of
//!   them in turn. `track_heading`: the heading from the track and the class from the mask source (the
//!   usual case); `unknown_class`: the background model's instances, fitted as a cuboid first to
//!   find the class; `heading_search`: no heading at all (the search over a whole turn);
//!   `body_settled`: the track's body type settled, only it fitted; `body_open`: the belief
//!   open, every car type fitted and the most probable kept (`box_from_hull_car_body_*` the
//!   same from the hull: the budgets are 20 and 200 us).
//!
//!     cargo bench --bench boxes
#![allow(clippy::unwrap_used)] // tests and benchmarks may panic on a failed step
#![allow(missing_docs)] // criterion_main! defines an undocumented main

use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::Vector2;
use roadtwin::boxes::truth::{heading, Truth};
use roadtwin::boxes::{
    box_from_hull, box_from_hull_hinted, box_of, box_of_hinted, BoxOptions, GroundHeight, TrackHint,
};
use roadtwin::calibration::pipeline::{run as calibrate, PipelineOptions};
use roadtwin::calibration::Calibration;
use roadtwin::domain::RoadUserClass;
use roadtwin::formats::{coco, gt_tracks};
use roadtwin::geometry::box3d::{
    construct_box, project, synthetic_camera, BoxModel, GroundBox, Silhouette,
};
use roadtwin::geometry::polygon::convex_hull;
use roadtwin::masks::{CropMask, Instance, Provenance};
use roadtwin::scene::SceneBundle;
use roadtwin::sim::{self, SimConfig};

fn construct(c: &mut Criterion) {
    let p = synthetic_camera(8.0, 0.3, 0.4, 1400.0);
    let car = GroundBox {
        center: Vector2::new(25.0, 12.0),
        heading_rad: 1.2,
        length_m: 4.5,
        width_m: 1.8,
        height_m: 1.5,
    };
    let px: Vec<_> = car
        .corners()
        .iter()
        .map(|q| project(&p, q).unwrap())
        .collect();
    let hull = convex_hull(&px);
    let model = BoxModel::cuboid(&[[0.6, 0.6, 1.7], [4.5, 1.8, 1.5], [12.0, 2.5, 3.2]]);
    c.bench_function("construct_box_cuboid", |b| {
        b.iter(|| {
            construct_box(
                &p,
                &model,
                &Silhouette::whole(&hull),
                car.heading_rad,
                Vector2::zeros(),
            )
            .unwrap()
        })
    });
}

/// Frames of fully visible cars: (instances of the frame, index of the car, its true heading).
type Cases = Vec<(Vec<Instance>, usize, f64)>;

fn simulated_cars() -> (Calibration, Cases) {
    let dir = std::env::temp_dir().join(format!("roadtwin-bench-boxes-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let cfg = SimConfig {
        seed: 2,
        duration_s: 1.0,
        cloud_points: 5_000,
        gcp_count: 16,
        gcp_max_depth_m: 18.0,
        ..SimConfig::default()
    };
    let (scene, views) = sim::simulate(&cfg).unwrap();
    sim::bundle::write_bundle(&scene, &views, &dir, &|_, _, _| {}).unwrap();
    let bundle = SceneBundle::open(&dir).unwrap();
    let cal = calibrate(
        &bundle,
        Some("cam1"),
        &PipelineOptions {
            use_video: false,
            ..Default::default()
        },
    )
    .unwrap()
    .remove(0)
    .calibration;
    let truth = Truth::new(&gt_tracks::read(&dir.join("gt/uav_tracks.csv")).unwrap());
    let cam = &bundle.config.cameras[0];
    let anns = coco::read(&bundle.resolve(cam.masks.as_deref().unwrap())).unwrap();
    let mut cases = Vec::new();
    for f in (0..30).step_by(5) {
        let frame: Vec<_> = anns.iter().filter(|a| a.frame.0 == f).collect();
        let instances: Vec<Instance> = frame
            .iter()
            .map(|a| {
                let coco::Segmentation::Rle(r) = &a.segmentation else {
                    panic!("simulator masks are RLE")
                };
                Instance {
                    class: a.class(),
                    label: String::new(),
                    score: 1.0,
                    mask: CropMask::from_rle(r).unwrap(),
                    track_id: a.track_id,
                    provenance: Provenance::Single,
                    embedding: None,
                }
            })
            .collect();
        for (i, a) in frame.iter().enumerate() {
            if a.class() == Some(RoadUserClass::Car)
                && a.visible_fraction.unwrap_or(0.0) >= 0.99
                && a.truncated == Some(false)
            {
                let t = cam.start_s + f as f64 / cam.fps.unwrap();
                if let Some(s) = truth.at(a.track_id.unwrap(), t) {
                    cases.push((instances.clone(), i, heading(&s)));
                }
            }
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
    assert!(cases.len() >= 5, "only {} cars", cases.len());
    (cal, cases)
}

fn whole_stage(c: &mut Criterion) {
    let (cal, cases) = simulated_cars();
    let opts = BoxOptions::default();
    let mut k = 0;
    c.bench_function("silhouette_hull_car", |b| {
        b.iter(|| {
            k = (k + 1) % cases.len();
            let (inst, i, _) = &cases[k];
            roadtwin::boxes::silhouette_hull(&inst[*i], &cal).unwrap()
        })
    });
    let hulls: Vec<_> = cases
        .iter()
        .map(|(inst, i, h)| {
            (
                roadtwin::boxes::silhouette_hull(&inst[*i], &cal).unwrap(),
                inst[*i].class,
                *h,
            )
        })
        .collect();
    c.bench_function("box_from_hull_car_track_heading", |b| {
        b.iter(|| {
            k = (k + 1) % hulls.len();
            let (hull, class, h) = &hulls[k];
            box_from_hull(
                hull,
                &[],
                *class,
                &cal,
                Some(*h),
                GroundHeight::Plane,
                &opts,
            )
            .unwrap()
        })
    });
    c.bench_function("box_of_car_track_heading", |b| {
        b.iter(|| {
            k = (k + 1) % cases.len();
            let (inst, i, h) = &cases[k];
            box_of(inst, *i, &cal, None, Some(*h), GroundHeight::Plane, &opts).unwrap()
        })
    });
    // The body type: settled (one type fitted) and open (every car type fitted, the most
    // probable kept).
    let mut settled = roadtwin::bodies::BodyBelief::prior(RoadUserClass::Car);
    settled.log_p = [0.0, -20.0, -20.0, -20.0, -20.0, -20.0];
    settled.views = 100;
    assert_eq!(settled.settled(), Some(0));
    for (name, body) in [
        ("box_from_hull_car_body_settled", Some(settled)),
        ("box_from_hull_car_body_open", None),
    ] {
        c.bench_function(name, |b| {
            b.iter(|| {
                k = (k + 1) % hulls.len();
                let (hull, class, h) = &hulls[k];
                let hint = TrackHint {
                    heading_rad: Some(*h),
                    size_prior: None,
                    body,
                };
                box_from_hull_hinted(hull, &[], *class, &cal, hint, GroundHeight::Plane, &opts)
                    .unwrap()
            })
        });
    }
    for (name, body) in [
        ("box_of_car_body_settled", Some(settled)),
        ("box_of_car_body_open", None),
    ] {
        c.bench_function(name, |b| {
            b.iter(|| {
                k = (k + 1) % cases.len();
                let (inst, i, h) = &cases[k];
                let hint = TrackHint {
                    heading_rad: Some(*h),
                    size_prior: None,
                    body,
                };
                box_of_hinted(inst, *i, &cal, None, hint, GroundHeight::Plane, &opts).unwrap()
            })
        });
    }
    let unknown: Cases = cases
        .iter()
        .map(|(inst, i, h)| {
            let mut v = inst.clone();
            for x in &mut v {
                x.class = None;
            }
            (v, *i, *h)
        })
        .collect();
    c.bench_function("box_of_car_unknown_class", |b| {
        b.iter(|| {
            k = (k + 1) % unknown.len();
            let (inst, i, h) = &unknown[k];
            box_of(inst, *i, &cal, None, Some(*h), GroundHeight::Plane, &opts).unwrap()
        })
    });
    let mut forced = opts.clone();
    // Search every time (a turning car seen for the first time).
    forced.search_outline_rel = -1.0;
    c.bench_function("box_of_car_heading_search", |b| {
        b.iter(|| {
            k = (k + 1) % cases.len();
            let (inst, i, _) = &cases[k];
            box_of(inst, *i, &cal, None, None, GroundHeight::Plane, &forced).unwrap()
        })
    });
}

criterion_group!(benches, construct, whole_stage);
criterion_main!(benches);
