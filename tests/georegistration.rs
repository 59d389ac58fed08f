//! Georegistration on simulated scenes: the cloud's true similarity (truth.json) is recovered from
//! the noisy GCP picks, and a pick moved by 2 m is flagged without changing the fit.
#![allow(clippy::unwrap_used)] // tests and benchmarks may panic on a failed step

use nalgebra::Matrix4;
use roadtwin::formats::{gcp_list, points_csv};
use roadtwin::geometry::Similarity3;
use roadtwin::sim::{self, SimConfig};
use roadtwin::static_stage::register::{register, verify, RegisterOptions};
use std::collections::BTreeMap;

#[test]
fn recovers_the_true_similarity_on_three_seeds_and_flags_a_moved_pick() {
    for seed in 1..=3 {
        let cfg = SimConfig {
            seed,
            duration_s: 0.2,
            cloud_points: 2000,
            ..SimConfig::default()
        }
        .scaled(0.25);
        let dir = tempfile::tempdir().unwrap();
        let (scene, views) = sim::simulate(&cfg).unwrap();
        sim::bundle::write_bundle(&scene, &views, dir.path(), &|_, _, _| {}).unwrap();
        let truth: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.path().join("truth.json")).unwrap())
                .unwrap();
        let m: Vec<f64> = truth["world_from_cloud"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        let gt = Similarity3::from_matrix(&Matrix4::from_row_slice(&m)).unwrap();
        let mut world = BTreeMap::new();
        for o in gcp_list::read(&dir.path().join("gcp_list.txt"))
            .unwrap()
            .observations
        {
            world.insert(o.gcp_name.unwrap(), o.point_in_world);
        }
        let mut picks = points_csv::read(&dir.path().join("static/cloud_gcp.csv")).unwrap();
        let reg = register(&picks, &world, &RegisterOptions::default()).unwrap();
        let angle_deg = reg
            .world_from_cloud
            .rotation
            .angle_to(&gt.rotation)
            .to_degrees();
        let scale_err = (reg.world_from_cloud.scale / gt.scale - 1.0).abs();
        eprintln!(
            "seed {seed}: rotation error {angle_deg:.5} deg, scale error {scale_err:.2e}, GCP RMS {:.4} m over {} GCPs",
            reg.rms_m(),
            reg.gcps.len()
        );
        assert!(
            angle_deg < 0.01,
            "seed {seed}: rotation off by {angle_deg} deg"
        );
        assert!(scale_err < 1e-4, "seed {seed}: scale off by {scale_err}");
        assert!(reg.gcps.iter().all(|g| g.inlier));
        // The picks have 1 cm per-axis noise: the RMS 3D residual is about sqrt(3) cm, less the
        // 7 fitted degrees of freedom.
        let rms = reg.rms_m();
        assert!((0.008..0.025).contains(&rms), "seed {seed}: RMS {rms} m");
        assert!(reg
            .gcps
            .iter()
            .all(|g| g.leave_one_out_m.is_some_and(|e| e < 0.06)));
        // Move one pick by 2 m in the world: it is an outlier and the fit does not move.
        let bad = (seed as usize * 5) % picks.len();
        let inv = reg.world_from_cloud.inverse();
        let moved =
            nalgebra::Point3::from(world[&picks[bad].name]) + nalgebra::Vector3::new(2.0, 0.0, 0.0);
        picks[bad].xyz = inv.transform_point(&moved).coords.into();
        let reg2 = register(&picks, &world, &RegisterOptions::default()).unwrap();
        let flagged: Vec<_> = reg2
            .gcps
            .iter()
            .filter(|g| !g.inlier)
            .map(|g| g.name.clone())
            .collect();
        assert_eq!(flagged, vec![picks[bad].name.clone()], "seed {seed}");
        assert!(reg2.gcps.iter().find(|g| !g.inlier).unwrap().residual_m > 1.9);
        assert!(
            reg2.world_from_cloud
                .rotation
                .angle_to(&gt.rotation)
                .to_degrees()
                < 0.01
        );
        assert!((reg2.world_from_cloud.scale / gt.scale - 1.0).abs() < 1e-4);
        let c = nalgebra::Point3::new(1.0, 2.0, 3.0);
        assert!((reg2.world_from_cloud.transform_point(&c) - gt.transform_point(&c)).norm() < 0.05);
        // Too few matching names is a clear error.
        let e = register(&picks[..2], &world, &RegisterOptions::default())
            .unwrap_err()
            .to_string();
        assert!(e.contains("only 2 GCP(s)"), "{e}");
    }
}

#[test]
fn a_georeferenced_cloud_is_verified_not_transformed() {
    let world: BTreeMap<String, [f64; 3]> = [
        ("a", [587_000.0, 4_389_000.0, 290.0]),
        ("b", [587_010.0, 4_389_000.0, 290.0]),
        ("c", [587_000.0, 4_389_010.0, 290.5]),
    ]
    .into_iter()
    .map(|(n, p)| (n.to_string(), p))
    .collect();
    let picks: Vec<_> = world
        .iter()
        .map(|(n, p)| roadtwin::NamedPoint {
            name: n.clone(),
            xyz: [p[0] + 0.01, p[1], p[2] + if n == "c" { 1.0 } else { 0.0 }],
        })
        .collect();
    let v = verify(&picks, &world, &RegisterOptions::default()).unwrap();
    assert!(v.verified_only && v.world_from_cloud == Similarity3::identity());
    assert_eq!(v.gcps.iter().filter(|g| g.inlier).count(), 2);
    assert!((v.rms_m() - 0.01).abs() < 1e-9);
}
