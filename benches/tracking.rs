//! The tracker per frame (issue 7's budget: 200 road users in <= 1 ms per frame).
//!
//! `step_200_road_users`: a warm tracker with 200 confirmed tracks (ten lanes of twenty
//! vehicles 12 m apart at 8-16 m/s, 30 fps), each frame 200 detections with 0.15 m of noise:
//! prediction, the association cascade (gates, footprint IoU, Hungarian), updates (the boxes'
//! lengths vary by 1 %, so that about half are re-centred on their near end) and the
//! lifecycle. Thirty frames per iteration, reported per iteration (divide by 30 for a frame).
//! `smooth_trajectory_300_steps`: the RTS smoother and kinematics of one 10 s track.
//!
//!     cargo bench --bench tracking
#![allow(clippy::unwrap_used)] // tests and benchmarks may panic on a failed step
#![allow(missing_docs)] // criterion_main! defines an undocumented main

use criterion::{criterion_group, criterion_main, BatchSize, Criterion};
use nalgebra::{Matrix2, Vector2};
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, Normal};
use roadtwin::domain::RoadUserClass;
use roadtwin::tracking::kinematics::{trajectory, Smoothing};
use roadtwin::tracking::{footprint, Detection, DetectionQuality, Tracker, TrackerOptions};

const USERS: usize = 200;
const FPS: f64 = 30.0;

struct Traffic {
    start: Vec<Vector2<f64>>,
    speed: Vec<f64>,
}

fn traffic() -> Traffic {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let start = (0..USERS)
        .map(|k| Vector2::new((k % 20) as f64 * 12.0, (k / 20) as f64 * 3.5))
        .collect();
    let speed = (0..USERS).map(|_| rng.gen_range(8.0..16.0)).collect();
    Traffic { start, speed }
}

fn detections(t: &Traffic, frame: u32, rng: &mut impl Rng) -> Vec<Detection> {
    let n = Normal::new(0.0, 0.15).unwrap();
    let time = frame as f64 / FPS;
    (0..USERS)
        .map(|k| {
            let c = t.start[k] + Vector2::new(t.speed[k] * time + n.sample(rng), n.sample(rng));
            // Lengths that vary by 1 % (about half the boxes shorter than their track's length,
            // which agrees within 2 %: each update re-centres those on their near end), seen
            // from a camera behind the lanes.
            let size = [4.5 + n.sample(rng) * 0.3, 1.8, 1.5];
            let camera = Vector2::new(-60.0, 17.5);
            Detection {
                center_xy: c,
                z: 0.0,
                footprint_xy: footprint(c, 0.0, size),
                heading_rad: Some(n.sample(rng) * 0.1),
                size_m: size,
                class: RoadUserClass::Car,
                class_weight: 1.0,
                position_cov: Matrix2::identity() * 0.15f64.powi(2),
                hidden_contact_cov: Matrix2::zeros(),
                view_xy: (c - camera).try_normalize(1e-9),
                ground_contact_hidden: false,
                quality: DetectionQuality::Clean,
                instance: k,
                embedding: None,
                body_log_lik: None,
            }
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let t = traffic();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    let frames: Vec<Vec<Detection>> = (0..60).map(|f| detections(&t, f, &mut rng)).collect();
    let sees = |_: Vector2<f64>| true;
    let mut warm = Tracker::new(TrackerOptions::default());
    for (f, d) in frames[..30].iter().enumerate() {
        warm.step(0, f as u32, f as f64 / FPS, d, &sees);
    }
    let confirmed = warm.live().iter().filter(|t| t.id.is_some()).count();
    assert_eq!(confirmed, USERS, "every road user tracked after warm-up");
    c.bench_function("step_200_road_users_x30_frames", |b| {
        b.iter_batched(
            || warm.clone(),
            |mut tr| {
                for (f, d) in frames[30..].iter().enumerate() {
                    let f = f + 30;
                    tr.step(0, f as u32, f as f64 / FPS, d, &sees);
                }
                tr
            },
            BatchSize::LargeInput,
        )
    });
    // One long track for the smoother.
    let mut one = Tracker::new(TrackerOptions::default());
    for f in 0..300u32 {
        let d = detections(&t, f, &mut rng);
        one.step(0, f, f as f64 / FPS, &d[..1], &sees);
    }
    let tracks = one.finish();
    c.bench_function("smooth_trajectory_300_steps", |b| {
        b.iter(|| trajectory(&tracks[0], Smoothing::Rts).unwrap())
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
