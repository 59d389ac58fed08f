//! The static stage end to end on simulated bundles: registered cloud in ENU, ground model,
//! automatic labels, the Table 3 check, and a cloud that is already georeferenced.
#![allow(clippy::unwrap_used)] // tests and benchmarks may panic on a failed step

use roadtwin::domain::SemanticClass;
use roadtwin::formats::{ply, scene_toml};
use roadtwin::geometry::Similarity3;
use roadtwin::scene::SceneBundle;
use roadtwin::sim::{self, SimConfig};
use roadtwin::static_stage::pipeline::{run, write, StaticOptions};
use std::path::Path;

/// A 4x4 row-major similarity stored as a JSON array.
fn similarity(v: &serde_json::Value) -> Similarity3 {
    let m: Vec<f64> = v
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    Similarity3::from_matrix(&nalgebra::Matrix4::from_row_slice(&m)).unwrap()
}

fn bundle(dir: &Path, seed: u64) -> serde_json::Value {
    let cfg = SimConfig {
        seed,
        duration_s: 0.2,
        cloud_points: 60_000,
        ..SimConfig::default()
    }
    .scaled(0.25);
    let (scene, views) = sim::simulate(&cfg).unwrap();
    sim::bundle::write_bundle(&scene, &views, dir, &|_, _, _| {}).unwrap();
    serde_json::from_str(&std::fs::read_to_string(dir.join("truth.json")).unwrap()).unwrap()
}

#[test]
fn registers_models_the_ground_and_checks_accuracy() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("bundle");
    let truth = bundle(&dir, 2);
    let b = SceneBundle::open(&dir).unwrap();
    let opts = StaticOptions::default();
    let r = run(&b, &opts).unwrap();
    assert!(r.registration.gcps.iter().all(|g| g.inlier) && r.registration.gcps.len() == 20);
    assert!(r.labels_from_file);
    // The ENU origin sits at the GCPs' centroid on the road: road points are at z ~ 0.
    let labels = r.cloud_enu.labels.clone().unwrap();
    let mut road_z: Vec<f64> = r
        .cloud_enu
        .positions
        .iter()
        .zip(&labels)
        .filter(|(_, l)| **l == SemanticClass::Road as u8)
        .map(|(p, _)| p[2])
        .collect();
    road_z.sort_by(f64::total_cmp);
    let median = road_z[road_z.len() / 2];
    assert!(median.abs() < 0.01, "road median height {median} m");
    assert!(
        r.ground.plane.tilt_deg() < 0.02,
        "tilt {}",
        r.ground.plane.tilt_deg()
    );
    // The height field sees the curb: a sidewalk point is 15 cm above the road.
    let off: Vec<f64> = truth["world_offset"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    let sidewalk = r
        .frame
        .enu_from_crs([off[0] + 30.0, off[1] + 8.5, off[2] + 0.15])
        .unwrap();
    let road = r
        .frame
        .enu_from_crs([off[0] + 30.0, off[1] + 3.0, off[2]])
        .unwrap();
    let dh = r.ground.height_at(sidewalk.x, sidewalk.y) - r.ground.height_at(road.x, road.y);
    assert!((dh - 0.15).abs() < 0.03, "curb step {dh} m");
    let (per, overall) = r.check_points.clone().expect("check points");
    assert_eq!(per.len(), 6);
    assert!(overall < 0.0005, "Table 3 overall {}%", overall * 100.0);
    // Outputs.
    let out = tmp.path().join("out");
    let summary = write(
        &r,
        &b,
        &out,
        &StaticOptions {
            viewer_points: 10_000,
            ..opts
        },
    )
    .unwrap();
    assert!(summary.contains("GCP RMS (inliers)"), "{summary}");
    let enu = ply::read(&out.join("static/cloud_enu.ply")).unwrap();
    assert_eq!(enu.len(), 60_000);
    let viewer = ply::read(&out.join("static/cloud_viewer.ply")).unwrap();
    assert!(
        viewer.len() <= 10_000 && viewer.len() > 2_000,
        "{}",
        viewer.len()
    );
    let j: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("static/georegistration.json")).unwrap(),
    )
    .unwrap();
    let fitted = similarity(&j["world_from_cloud"]);
    let gt = similarity(&truth["world_from_cloud"]);
    assert!(fitted.rotation.angle_to(&gt.rotation).to_degrees() < 0.01);
    assert!(
        j["enu_origin"]["lat_deg"].as_f64().unwrap() > 39.0
            && j["gcp_rms_cm"].as_f64().unwrap() < 3.0
    );
    assert_eq!(j["gcps"].as_array().unwrap().len(), 20);
}

#[test]
fn unlabelled_clouds_get_ground_and_marking_labels() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("bundle");
    bundle(&dir, 3);
    let truth_cloud = ply::read(&dir.join("static/cloud.ply")).unwrap();
    let truth_labels = truth_cloud.labels.clone().unwrap();
    let mut stripped = truth_cloud.clone();
    stripped.labels = None;
    ply::write(&dir.join("static/cloud.ply"), &stripped, &[]).unwrap();
    let r = run(&SceneBundle::open(&dir).unwrap(), &StaticOptions::default()).unwrap();
    assert!(!r.labels_from_file);
    let auto = r.cloud_enu.labels.unwrap();
    // Automatic labels: ground is road or road marking, non-ground is `other`; the simulator's
    // `other` is grass, which is ground.
    let is_ground = |l: u8| SemanticClass::from_label(l).unwrap().is_ground();
    let auto_ground = |l: u8| l != SemanticClass::Other as u8;
    let agree = auto
        .iter()
        .zip(&truth_labels)
        .filter(|(a, t)| auto_ground(**a) == is_ground(**t))
        .count();
    let frac = agree as f64 / auto.len() as f64;
    let mut conf = std::collections::BTreeMap::new();
    for (a, t) in auto.iter().zip(&truth_labels) {
        *conf.entry((auto_ground(*a), *t)).or_insert(0) += 1;
    }
    eprintln!("confusion (auto ground?, true label): {conf:?}");
    assert!(frac > 0.97, "ground / non-ground agreement {frac}");
    let paint = [
        SemanticClass::Crosswalk as u8,
        SemanticClass::RoadMarking as u8,
        SemanticClass::LaneDivision as u8,
    ];
    let painted = truth_labels.iter().filter(|t| paint.contains(t)).count();
    let found = auto
        .iter()
        .zip(&truth_labels)
        .filter(|(a, t)| **a == SemanticClass::RoadMarking as u8 && paint.contains(t))
        .count();
    let flagged = auto
        .iter()
        .filter(|a| **a == SemanticClass::RoadMarking as u8)
        .count();
    eprintln!("markings: recall {found}/{painted}, precision {found}/{flagged}");
    // A first, colour-only marking detector: most paint is found; curb stones and sunlit
    // concrete next to asphalt are its false positives (measured on this scene: recall 77%).
    assert!(
        found as f64 > 0.7 * painted as f64,
        "marking recall {found}/{painted}"
    );
    assert!(
        found as f64 > 0.5 * flagged as f64,
        "marking precision {found}/{flagged}"
    );
}

#[test]
fn a_georeferenced_cloud_is_verified() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("bundle");
    let truth = bundle(&dir, 1);
    let gt = similarity(&truth["world_from_cloud"]);
    let mut cloud = ply::read(&dir.join("static/cloud.ply")).unwrap();
    for p in cloud.positions.iter_mut() {
        *p = gt
            .transform_point(&nalgebra::Point3::from(*p))
            .coords
            .into();
    }
    ply::write(&dir.join("static/cloud.ply"), &cloud, &[]).unwrap();
    let mut s = scene_toml::read(&dir.join("scene.toml")).unwrap();
    s.static_.cloud_gcp = None;
    s.static_.check_points = None;
    std::fs::write(dir.join("scene.toml"), scene_toml::to_string(&s)).unwrap();
    let r = run(&SceneBundle::open(&dir).unwrap(), &StaticOptions::default()).unwrap();
    assert!(r.registration.verified_only);
    assert_eq!(r.registration.world_from_cloud, Similarity3::identity());
    // The cloud's height at each GCP agrees with the survey to the cloud's noise (1 cm).
    assert_eq!(r.registration.gcps.len(), 20);
    assert!(
        r.registration
            .gcps
            .iter()
            .all(|g| g.inlier && g.residual_m < 0.03),
        "{:?}",
        r.registration.gcps
    );
}

#[test]
fn a_colmap_model_keeps_its_cameras() {
    use nalgebra::{Point3, UnitQuaternion, Vector3};
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    std::fs::create_dir_all(d.join("sparse")).unwrap();
    // A flat 30 m x 30 m patch of points and two cameras looking at it.
    let mut pts = String::new();
    let mut id = 1;
    for i in 0..30 {
        for j in 0..30 {
            pts.push_str(&format!("{id} {i}.0 {j}.0 0.0 128 128 128 0.5\n"));
            id += 1;
        }
    }
    std::fs::write(d.join("sparse/points3D.txt"), pts).unwrap();
    std::fs::write(
        d.join("sparse/cameras.txt"),
        "1 SIMPLE_PINHOLE 100 100 50 50 50\n",
    )
    .unwrap();
    let poses = [
        (
            UnitQuaternion::from_euler_angles(2.5, 0.1, 0.3),
            Vector3::new(1.0, 2.0, 20.0),
        ),
        (
            UnitQuaternion::from_euler_angles(3.0, -0.2, 1.0),
            Vector3::new(-3.0, 0.5, 25.0),
        ),
    ];
    let mut images = String::new();
    for (k, (q, t)) in poses.iter().enumerate() {
        images.push_str(&format!(
            "{} {} {} {} {} {} {} {} 1 img{k}.jpg\n\n",
            k + 1,
            q.w,
            q.i,
            q.j,
            q.k,
            t.x,
            t.y,
            t.z
        ));
    }
    std::fs::write(d.join("sparse/images.txt"), images).unwrap();
    // World = a similarity of the model frame, in UTM 17N.
    let s = Similarity3::new(
        2.0,
        UnitQuaternion::from_euler_angles(0.0, 0.0, 0.5),
        Vector3::new(587_000.0, 4_390_000.0, 290.0),
    )
    .unwrap();
    let picks = [
        (0.0, 0.0),
        (29.0, 0.0),
        (0.0, 29.0),
        (29.0, 29.0),
        (15.0, 15.0),
    ];
    let mut csv = String::from("name,x,y,z\n");
    let mut gcp = String::from("EPSG:32617\n");
    for (k, (x, y)) in picks.iter().enumerate() {
        csv.push_str(&format!("g{k},{x},{y},0\n"));
        let w = s.transform_point(&Point3::new(*x, *y, 0.0));
        gcp.push_str(&format!("{} {} {} 10 10 cam1.png g{k}\n", w.x, w.y, w.z));
    }
    std::fs::write(d.join("cloud_gcp.csv"), csv).unwrap();
    std::fs::write(d.join("gcp_list.txt"), gcp).unwrap();
    std::fs::write(d.join("scene.toml"), "name = \"colmap\"\ncrs = \"EPSG:32617\"\n[static]\ncloud = \"sparse\"\ncloud_gcp = \"cloud_gcp.csv\"\ngcp = \"gcp_list.txt\"\n[[camera]]\nname = \"cam1\"\nimage = \"cam1.png\"\nvideo = \"cam1.avi\"\n").unwrap();
    let r = run(&SceneBundle::open(d).unwrap(), &StaticOptions::default()).unwrap();
    assert!(r.registration.rms_m() < 1e-6);
    assert!((r.registration.world_from_cloud.scale - 2.0).abs() < 1e-9);
    assert_eq!(r.sfm_cameras.len(), 2);
    for ((q, t), cam) in poses.iter().zip(&r.sfm_cameras) {
        let c = -(q.inverse() * t);
        let w = s.transform_point(&Point3::from(c));
        let expected = r.frame.enu_from_crs([w.x, w.y, w.z]).unwrap();
        assert!(
            (Vector3::from(cam.center_enu) - expected).norm() < 1e-6,
            "{cam:?}"
        );
        // The axis is the camera's +z turned by the similarity's rotation (ENU and UTM grid differ
        // by the meridian convergence, under a degree here).
        let axis = s.rotation * (q.inverse() * Vector3::z());
        assert!(Vector3::from(cam.axis_enu).angle(&axis).to_degrees() < 1.5);
    }
}
