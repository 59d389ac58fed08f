//! Simulator rendering speed: one frame of the default intersection (background precomputed,
//! road users rasterised, shadows, noise) at three image sizes.
#![allow(clippy::unwrap_used)] // tests and benchmarks may panic on a failed step
#![allow(missing_docs)] // criterion_main! defines an undocumented main

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use roadtwin::sim::{self, render::SensorNoise, SimConfig};

fn render(c: &mut Criterion) {
    let mut group = c.benchmark_group("sim_render_frame");
    group.sample_size(10);
    for scale in [0.25, 0.5, 1.0] {
        let cfg = SimConfig {
            duration_s: 4.0,
            cloud_points: 1000,
            ..SimConfig::default()
        }
        .scaled(scale);
        let (scene, views) = sim::simulate(&cfg).expect("simulate");
        let t = 2.0;
        let meshes: Vec<_> = scene.meshes_at(t).into_iter().map(|(_, m)| m).collect();
        assert!(
            meshes.len() >= 5,
            "a non-degenerate frame: {} road users",
            meshes.len()
        );
        let mut noise = SensorNoise::new(cfg.sensor_noise_dn, 1);
        let label = format!("{}x{}", cfg.width_px, cfg.height_px);
        group.bench_with_input(BenchmarkId::from_parameter(label), &meshes, |b, meshes| {
            b.iter(|| views[0].render(meshes, &mut noise))
        });
    }
    group.finish();
}

criterion_group!(benches, render);
criterion_main!(benches);
