//! 3D box construction per road user: the six tangent lines of a silhouette's convex hull fitted
//! by a box of known heading (three starting templates, Levenberg-Marquardt).
//!
//!     cargo bench --bench boxes

use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::Vector2;
use roadtwin::geometry::box3d::{construct_box, project, synthetic_camera, GroundBox};
use roadtwin::geometry::polygon::convex_hull;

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
    let templates = [[0.6, 0.6, 1.7], [4.5, 1.8, 1.5], [12.0, 2.5, 3.2]];
    c.bench_function("construct_box_car_known_heading", |b| {
        b.iter(|| construct_box(&p, &hull, car.heading_rad, Vector2::zeros(), &templates).unwrap())
    });
}

criterion_group!(benches, construct);
criterion_main!(benches);
