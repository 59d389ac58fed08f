//! 3D box construction per road user: the six tangent lines of a silhouette's convex hull fitted
//! by a box of known heading (three starting templates, Levenberg-Marquardt).
//!
//!     cargo bench --bench boxes

use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::{Matrix3, Matrix3x4, Vector2, Vector3};
use roadtwin::geometry::box3d::{construct_box, project, GroundBox};
use roadtwin::geometry::polygon::convex_hull;

fn camera() -> Matrix3x4<f64> {
    let (h, pitch, yaw, f) = (8.0f64, 0.3f64, 0.4f64, 1400.0);
    let fwd = Vector3::new(
        yaw.cos() * pitch.cos(),
        yaw.sin() * pitch.cos(),
        -pitch.sin(),
    );
    let right = fwd.cross(&Vector3::z()).normalize();
    let down = fwd.cross(&right);
    let r = Matrix3::from_rows(&[right.transpose(), down.transpose(), fwd.transpose()]);
    let k = Matrix3::new(f, 0.0, 960.0, 0.0, f, 540.0, 0.0, 0.0, 1.0);
    let mut rt = Matrix3x4::zeros();
    rt.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
    rt.set_column(3, &(-r * Vector3::new(0.0, 0.0, h)));
    k * rt
}

fn construct(c: &mut Criterion) {
    let p = camera();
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
