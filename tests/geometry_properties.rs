//! Property tests of the pure geometry (proptest; the assignment's are in its own module):
//! each property holds for every input the strategies draw, and a failure is shrunk to the
//! smallest input that breaks it.
#![allow(clippy::unwrap_used)]

use nalgebra::{Matrix3, Point3, UnitQuaternion, Vector2, Vector3};
use proptest::prelude::*;
use roadtwin::geometry::homography::{dlt, map_point};
use roadtwin::geometry::polygon::{convex_hull, convex_iou, signed_area};
use roadtwin::geometry::similarity::Similarity3;
use roadtwin::geometry::umeyama::{umeyama, FitError};
use roadtwin::geometry::HPoint2;

fn config() -> ProptestConfig {
    ProptestConfig {
        cases: 96,
        ..ProptestConfig::default()
    }
}

fn rotation() -> impl Strategy<Value = UnitQuaternion<f64>> {
    (-3.1f64..3.1, -1.5f64..1.5, -3.1f64..3.1)
        .prop_map(|(r, p, y)| UnitQuaternion::from_euler_angles(r, p, y))
}

fn point3(extent: f64) -> impl Strategy<Value = Point3<f64>> {
    (-extent..extent, -extent..extent, -extent..extent).prop_map(|(x, y, z)| Point3::new(x, y, z))
}

proptest! {
    #![proptest_config(config())]

    #[test]
    fn a_similarity_composed_with_its_inverse_is_the_identity(
        scale in 0.01f64..100.0,
        rot in rotation(),
        t in point3(1e5),
        p in point3(1e3),
    ) {
        let s = Similarity3::new(scale, rot, t.coords).unwrap();
        let back = s.inverse().transform_point(&s.transform_point(&p));
        prop_assert!((back - p).norm() < 1e-6 * (1.0 + p.coords.norm()));
    }

    #[test]
    fn umeyama_recovers_a_similarity_from_exact_correspondences(
        scale in 0.1f64..10.0,
        rot in rotation(),
        t in point3(1e4),
        src in proptest::collection::vec(point3(50.0), 4..12),
    ) {
        let truth = Similarity3::new(scale, rot, t.coords).unwrap();
        // Points spread in three dimensions: the fit is determined.
        let centroid = src.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / src.len() as f64;
        let spread = src.iter().map(|p| (p.coords - centroid).norm()).fold(0.0f64, f64::max);
        prop_assume!(spread > 1.0);
        let dst: Vec<Point3<f64>> = src.iter().map(|p| truth.transform_point(p)).collect();
        match umeyama(&src, &dst) {
            Ok(fit) => {
                for (a, b) in src.iter().zip(&dst) {
                    prop_assert!((fit.transform_point(a) - b).norm() < 1e-6 * (1.0 + b.coords.norm()));
                }
            }
            // Nearly collinear draws: the rotation about their line is undetermined.
            Err(FitError::Degenerate { .. }) => prop_assume!(false),
            Err(e) => prop_assert!(false, "{}", e),
        }
    }

    #[test]
    fn convex_iou_is_symmetric_bounded_and_one_with_itself(
        a in proptest::collection::vec((-10.0f64..10.0, -10.0f64..10.0), 3..10),
        b in proptest::collection::vec((-10.0f64..10.0, -10.0f64..10.0), 3..10),
    ) {
        let hull = |v: &[(f64, f64)]| convex_hull(&v.iter().map(|&(x, y)| Vector2::new(x, y)).collect::<Vec<_>>());
        let (ha, hb) = (hull(&a), hull(&b));
        prop_assume!(signed_area(&ha).abs() > 1e-3 && signed_area(&hb).abs() > 1e-3);
        let ab = convex_iou(&ha, &hb);
        let ba = convex_iou(&hb, &ha);
        prop_assert!((0.0..=1.0 + 1e-12).contains(&ab), "IoU {}", ab);
        prop_assert!((ab - ba).abs() < 1e-9, "{} against {}", ab, ba);
        prop_assert!((convex_iou(&ha, &ha) - 1.0).abs() < 1e-9);
    }

    #[test]
    fn dlt_recovers_a_homography_from_exact_points(
        h in proptest::collection::vec(-1.0f64..1.0, 8),
        pts in proptest::collection::vec((-100.0f64..100.0, -100.0f64..100.0), 6..12),
    ) {
        let truth = Matrix3::new(
            1.0 + h[0], h[1], 10.0 * h[2],
            h[3], 1.0 + h[4], 10.0 * h[5],
            1e-3 * h[6], 1e-3 * h[7], 1.0,
        );
        prop_assume!(truth.determinant().abs() > 0.1);
        let src: Vec<Vector2<f64>> = pts.iter().map(|&(x, y)| Vector2::new(x, y)).collect();
        let dst: Vec<Vector2<f64>> = src.iter().filter_map(|p| map_point(&truth, p)).collect();
        prop_assume!(dst.len() == src.len());
        prop_assume!(roadtwin::geometry::homography::spread_ratio(&src) > 0.05);
        let fit = dlt(&src, &dst).unwrap();
        for (s, d) in src.iter().zip(&dst) {
            let m = map_point(&fit, s).unwrap();
            prop_assert!((m - d).norm() < 1e-6 * (1.0 + d.norm()), "{:?} against {:?}", m, d);
        }
    }

    #[test]
    fn two_lines_through_a_point_meet_at_it(
        p in (-1e3f64..1e3, -1e3f64..1e3),
        a in (-1e3f64..1e3, -1e3f64..1e3),
        b in (-1e3f64..1e3, -1e3f64..1e3),
    ) {
        let (p, a, b) = (Vector2::new(p.0, p.1), Vector2::new(a.0, a.1), Vector2::new(b.0, b.1));
        // The two lines must not be (nearly) the same line.
        let (u, v) = (a - p, b - p);
        prop_assume!(u.norm() > 1.0 && v.norm() > 1.0);
        prop_assume!((u.x * v.y - u.y * v.x).abs() > 1e-2 * u.norm() * v.norm());
        let hp = HPoint2::from_euclidean(p);
        let m = hp.join(&HPoint2::from_euclidean(a)).meet(&hp.join(&HPoint2::from_euclidean(b)));
        let q = m.to_euclidean().unwrap();
        prop_assert!((q - p).norm() < 1e-6 * (1.0 + p.norm()), "{:?} against {:?}", q, p);
    }
}
