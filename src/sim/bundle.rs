//! Writes a simulated scene as a scene bundle (the input contract) plus its exact truth.
//!
//! ```text
//! DIR/scene.toml                 written last: a folder without it is an unfinished bundle
//! DIR/gcp_list.txt               GCP world coordinates and pixel observations (with pixel noise)
//!                                in the cameras and in the survey UAV's image (uav_0001.jpg)
//!                                in the cameras and in the survey UAV's image (uav_0001.jpg)
//! DIR/cam1.png, cam2.png         reference frames (the empty road)
//! DIR/cam1.avi, cam2.avi         rendered video (Motion-JPEG)
//! DIR/calib/cam1.toml ...        true intrinsics
//! DIR/masks/cam1.json ...        exact visible instance masks, COCO RLE, with track ids
//! DIR/static/cloud.ply           SfM-like cloud in its own similarity frame
//! DIR/static/cloud_gcp.csv       GCP picks in the cloud frame (with pick noise)
//! DIR/static/check_points.csv    checking points in the cloud frame (with pick noise)
//! DIR/static/check_points_world.csv  their true world coordinates
//! DIR/gt/uav_tracks.csv          footprints at the UAV rate, world CRS
//! DIR/truth.json                 cameras' true intrinsics and poses, the cloud's similarity, ...
//! ```

use super::render::{CameraView, SensorNoise};
use super::{frame_noise_seed, named, stream, SimError, SimScene, STREAM_CLOUD, STREAM_NOISE};
use crate::domain::{FrameIdx, GcpList, GcpObservation, PointCloud};
use crate::formats::atomic::{write_bytes, AtomicFile};
use crate::formats::coco::{CocoWriter, MaskAnnotation, Segmentation};
use crate::formats::rle::Rle;
use crate::formats::scene_toml::{CameraSection, GroundTruthSection, SceneToml, StaticSection};
use crate::formats::video::VideoSink;
use crate::formats::{gcp_list, gt_tracks, intrinsics, ply, points_csv, FormatError};
use nalgebra::{Point3, Vector2};
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};
use serde_json::json;
use std::path::Path;

/// What was written.
#[derive(Clone, Debug, PartialEq)]
pub struct BundleSummary {
    /// The scene's name.
    pub scene_name: String,
    /// Frames written per camera.
    pub frames_per_camera: Vec<u32>,
    /// Road users in the scene.
    pub road_users: usize,
    /// GCPs.
    pub gcps: usize,
    /// GCP observations per camera.
    pub gcp_observations: Vec<usize>,
    /// Points in the cloud.
    pub cloud_points: usize,
    /// Exact mask records per camera.
    pub mask_annotations: Vec<usize>,
    /// Rows of the ground-truth table.
    pub gt_rows: usize,
}

fn wrap_io(path: &Path) -> impl Fn(std::io::Error) -> FormatError + '_ {
    move |source| FormatError::Write {
        path: path.to_path_buf(),
        source,
    }
}

fn write_png(path: &Path, bgr: &[u8], w: u32, h: u32) -> Result<(), FormatError> {
    let rgb: Vec<u8> = bgr
        .chunks_exact(3)
        .flat_map(|p| [p[2], p[1], p[0]])
        .collect();
    let img = image::RgbImage::from_raw(w, h, rgb).expect("buffer matches size");
    let mut bytes = Vec::new();
    img.write_to(
        &mut std::io::Cursor::new(&mut bytes),
        image::ImageFormat::Png,
    )
    .map_err(|e| FormatError::file(path, format!("PNG encoding failed: {e}")))?;
    write_bytes(path, &bytes)
}

/// Renders one camera's video and masks.
fn render_camera(
    scene: &SimScene,
    views: &[CameraView],
    ci: usize,
    dir: &Path,
    progress: &(dyn Fn(usize, u32, u32) + Sync),
) -> Result<usize, SimError> {
    let cam = &scene.cameras[ci];
    let view = &views[ci];
    let cfg = &scene.config;
    let (w, h) = (view.width() as u32, view.height() as u32);
    let video_path = dir.join(format!("{}.avi", cam.name));
    let masks_path = dir.join("masks").join(format!("{}.json", cam.name));
    let mut sink = VideoSink::create(&video_path, cam.fps, w, h, cfg.video_quality)?;
    let mut masks_file = AtomicFile::create(&masks_path)?;
    let mut coco = CocoWriter::new(&mut masks_file).map_err(wrap_io(&masks_path))?;
    let mut noise = SensorNoise::new(cfg.sensor_noise_dn, 0);
    let mut annotations = 0;
    let camera_from_world = view.camera.camera_from_world();
    let cam_center = view.camera.center_in_world();
    for f in 0..cam.frame_count {
        let t = cam.frame_time_s(f);
        // Skip road users far behind the camera or out of range before rasterising.
        let (ids, meshes): (Vec<usize>, Vec<crate::geometry::Mesh>) = scene
            .meshes_at(t)
            .into_iter()
            .filter(|(_, m)| {
                m.part_vertices
                    .iter()
                    .flatten()
                    .any(|v| (camera_from_world * v).z > 0.05 && (v - cam_center).norm() < 400.0)
            })
            .unzip();
        noise.reseed(frame_noise_seed(cfg.seed, ci, f));
        let frame = view.render(&meshes, &mut noise);
        sink.write_bgr(&frame.bgr)?;
        for (slot, k) in ids.iter().enumerate() {
            let st = frame.stats[slot];
            let Some(bbox) = st.bbox else { continue };
            let id = (slot + 1) as u16;
            let rle = Rle::encode_in_box(h, w, bbox, |x, y| {
                frame.ids[y as usize * w as usize + x as usize] == id
            });
            coco.write(&MaskAnnotation {
                frame: FrameIdx(f),
                category_id: scene.class_of(*k).coco_category_id(),
                score: 1.0,
                bbox: Some([
                    bbox.x0 as f64,
                    bbox.y0 as f64,
                    (bbox.x1 - bbox.x0 + 1) as f64,
                    (bbox.y1 - bbox.y0 + 1) as f64,
                ]),
                segmentation: Segmentation::Rle(rle),
                track_id: Some(scene.track_id(*k)),
                visible_fraction: Some(st.visible_px as f64 / st.amodal_px.max(1) as f64),
                truncated: Some(st.truncated),
            })
            .map_err(wrap_io(&masks_path))?;
            annotations += 1;
        }
        progress(ci, f + 1, cam.frame_count);
    }
    coco.finish().map_err(wrap_io(&masks_path))?;
    masks_file.commit()?;
    sink.finish()?;
    Ok(annotations)
}

/// Writes the bundle into `dir` (created if needed). `progress(camera, done, total)` is called
/// after each rendered frame.
pub fn write_bundle(
    scene: &SimScene,
    views: &[CameraView],
    dir: &Path,
    progress: &(dyn Fn(usize, u32, u32) + Sync),
) -> Result<BundleSummary, SimError> {
    let cfg = &scene.config;
    std::fs::create_dir_all(dir).map_err(wrap_io(dir))?;
    // A bundle being rewritten is unfinished until its scene.toml is back.
    let scene_toml_path = dir.join("scene.toml");
    if scene_toml_path.exists() {
        std::fs::remove_file(&scene_toml_path).map_err(wrap_io(&scene_toml_path))?;
    }
    let off = scene.world_offset;

    // Intrinsics and reference frames.
    for (ci, cam) in scene.cameras.iter().enumerate() {
        let k = &cam.camera.intrinsics;
        write_bytes(
            &dir.join("calib").join(format!("{}.toml", cam.name)),
            intrinsics::to_string(k).as_bytes(),
        )?;
        let mut noise = SensorNoise::new(cfg.sensor_noise_dn, 0);
        noise.reseed(frame_noise_seed(cfg.seed, ci, u32::MAX));
        let bg = views[ci].render_background(&mut noise);
        write_png(
            &dir.join(format!("{}.png", cam.name)),
            &bg,
            k.width_px,
            k.height_px,
        )?;
    }

    // Static: the cloud in its own frame, GCP and checking-point picks.
    let mut rng = stream(cfg.seed, STREAM_CLOUD);
    let site_cloud = super::cloud::sample(
        &scene.site,
        &scene.light,
        cfg.cloud_points,
        cfg.cloud_sigma_m,
        &mut rng,
    );
    let to_cloud = |p: [f64; 3]| {
        let q = scene.cloud_from_world.transform_point(&Point3::new(
            p[0] + off.x,
            p[1] + off.y,
            p[2] + off.z,
        ));
        [q.x, q.y, q.z]
    };
    let cloud = PointCloud {
        positions: site_cloud.points.iter().map(|p| to_cloud(*p)).collect(),
        colors: Some(site_cloud.colors),
        normals: None,
        labels: Some(site_cloud.labels),
    };
    ply::write(
        &dir.join("static/cloud.ply"),
        &cloud,
        &[
            format!("roadtwin simulator, seed {}, preset {}", cfg.seed, cfg.preset.name()),
            "class: 0 road, 1 sidewalk, 2 crosswalk, 3 road_marking, 4 lane_division, 5 traffic_sign, 6 lamp_pole, 7 traffic_light, 8 other".into(),
        ],
    )?;
    let mut prng = rand_chacha::ChaCha8Rng::seed_from_u64(cfg.seed ^ 0xC10D);
    let pick = Normal::new(0.0, cfg.gcp_pick_sigma_m).expect("sigma >= 0");
    let picks = |pts: &[super::SimGcp],
                 rng: &mut rand_chacha::ChaCha8Rng|
     -> Vec<crate::domain::NamedPoint> {
        pts.iter()
            .map(|g| {
                let p = g.point_in_site;
                let noisy = [
                    p.x + pick.sample(rng),
                    p.y + pick.sample(rng),
                    p.z + pick.sample(rng),
                ];
                let c = to_cloud(noisy);
                named(&g.name, Point3::new(c[0], c[1], c[2]))
            })
            .collect()
    };
    let gcp_picks = picks(&scene.gcps, &mut prng);
    write_bytes(
        &dir.join("static/cloud_gcp.csv"),
        points_csv::to_string(&gcp_picks).as_bytes(),
    )?;
    let chk_picks = picks(&scene.check_points, &mut prng);
    write_bytes(
        &dir.join("static/check_points.csv"),
        points_csv::to_string(&chk_picks).as_bytes(),
    )?;
    let chk_world: Vec<_> = scene
        .check_points
        .iter()
        .map(|g| named(&g.name, scene.world_from_site(&g.point_in_site)))
        .collect();
    write_bytes(
        &dir.join("static/check_points_world.csv"),
        points_csv::to_string(&chk_world).as_bytes(),
    )?;

    // GCP pixel observations in every camera that sees them.
    let mut nrng = stream(cfg.seed, STREAM_NOISE);
    let px_noise = Normal::new(0.0, cfg.gcp_px_sigma).expect("sigma >= 0");
    let mut observations = Vec::new();
    // The GCP's projection (with distortion) plus pixel noise, as one row of gcp_list.txt.
    let mut observe = |camera: &crate::geometry::Camera, g: &super::SimGcp, image_name: String| {
        let px = camera
            .project(&g.point_in_site)
            .expect("GCPs are observed only in front of the camera")
            + Vector2::new(px_noise.sample(&mut nrng), px_noise.sample(&mut nrng));
        let w = scene.world_from_site(&g.point_in_site);
        GcpObservation {
            point_in_world: [w.x, w.y, w.z],
            px_in_image: [px.x, px.y],
            image_name,
            gcp_name: Some(g.name.clone()),
        }
    };
    let mut per_camera = vec![0; scene.cameras.len()];
    for (ci, cam) in scene.cameras.iter().enumerate() {
        // The camera GCPs only: survey GCPs are for the cloud (far away, they would make poor
        // homography points), as in the paper's field test.
        for g in &scene.gcps[..cfg.gcp_count] {
            if !super::gcp_visible(&views[ci], &g.point_in_site, cfg.gcp_max_depth_m) {
                continue;
            }
            observations.push(observe(&cam.camera, g, format!("{}.png", cam.name)));
            per_camera[ci] += 1;
        }
    }
    // Every GCP in the survey UAV's image, as ODM's gcp_list.txt has them for the SfM images.
    for g in &scene.gcps {
        observations.push(observe(&scene.uav_camera, g, super::UAV_IMAGE.into()));
    }
    let gcps = GcpList {
        crs: scene.crs.clone(),
        observations,
    };
    write_bytes(
        &dir.join("gcp_list.txt"),
        gcp_list::to_string(&gcps).as_bytes(),
    )?;

    // UAV-rate ground truth on the scene clock.
    let n_samples = (cfg.duration_s * cfg.uav_rate_hz).floor() as usize + 1;
    let mut gt = Vec::new();
    for i in 0..n_samples {
        let t = i as f64 / cfg.uav_rate_hz;
        for k in 0..scene.traffic.trajectories.len() {
            if let Some(f) = scene.footprint_at(k, t) {
                let [cx, cy] = f.center_xy();
                if scene.site.extent.contains(cx - off.x, cy - off.y) {
                    gt.push(f);
                }
            }
        }
    }
    write_bytes(
        &dir.join("gt/uav_tracks.csv"),
        gt_tracks::to_string(&gt).as_bytes(),
    )?;

    // Video and masks, one thread per camera.
    let results: Vec<Result<usize, SimError>> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..scene.cameras.len())
            .map(|ci| s.spawn(move || render_camera(scene, views, ci, dir, progress)))
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().expect("render thread"))
            .collect()
    });
    let mask_annotations = results.into_iter().collect::<Result<Vec<_>, _>>()?;

    // Truth.
    let sun = scene.light.sun_dir;
    let truth = json!({
        "generator": format!("roadtwin {} simulate", env!("CARGO_PKG_VERSION")),
        "config": cfg,
        "crs": scene.crs,
        "world_offset": [off.x, off.y, off.z],
        "world_from_cloud": scene.cloud_from_world.inverse().to_row_major(),
        "cloud_from_world": {
            "scale": scene.cloud_from_world.scale,
            "rotation_wxyz": [scene.cloud_from_world.rotation.w, scene.cloud_from_world.rotation.i, scene.cloud_from_world.rotation.j, scene.cloud_from_world.rotation.k],
            "translation": [scene.cloud_from_world.translation.x, scene.cloud_from_world.translation.y, scene.cloud_from_world.translation.z],
        },
        "sun": {
            "elevation_deg": sun.z.asin().to_degrees(),
            "azimuth_deg": sun.x.atan2(sun.y).to_degrees().rem_euclid(360.0),
        },
        "cameras": scene.cameras.iter().enumerate().map(|(ci, c)| {
            let k = &c.camera.intrinsics;
            let wc = scene.camera_in_world(ci);
            let m = wc.world_from_camera.to_homogeneous();
            let p = c.camera.image_from_world(&nalgebra::Vector3::zeros());
            json!({
                "name": c.name,
                "image": format!("{}.png", c.name),
                "video": format!("{}.avi", c.name),
                "width": k.width_px, "height": k.height_px,
                "fx": k.fx_px, "fy": k.fy_px, "cx": k.cx_px, "cy": k.cy_px,
                "distortion": k.distortion.to_opencv(),
                "world_from_camera": (0..16).map(|i| m[(i / 4, i % 4)]).collect::<Vec<f64>>(),
                "camera_center": [wc.center_in_world().x, wc.center_in_world().y, wc.center_in_world().z],
                "camera_height_m": c.camera.center_in_world().z,
                "image_from_world": (0..12).map(|i| p[(i / 4, i % 4)]).collect::<Vec<f64>>(),
                "fps": c.fps, "start_s": c.start_s, "frame_count": c.frame_count,
            })
        }).collect::<Vec<_>>(),
        "gcps": scene.gcps.iter().map(|g| {
            let w = scene.world_from_site(&g.point_in_site);
            json!({"name": g.name, "x": w.x, "y": w.y, "z": w.z})
        }).collect::<Vec<_>>(),
        "road_users": scene.traffic.trajectories.iter().enumerate().map(|(k, t)| json!({
            "id": scene.track_id(k).0,
            "class": t.class,
            "body": t.body.kind,
            "length_m": t.body.length_m,
            "width_m": t.body.width_m,
            "height_m": t.body.height_m,
            "color": t.body.paint,
            "first_time_s": t.t0_s.max(0.0),
            "last_time_s": t.t1_s().min(cfg.duration_s),
        })).collect::<Vec<_>>(),
        "signals": scene.traffic.signals.phases.iter().map(|(m, g, c)| json!({
            "movement": format!("{m:?}"), "green_s": g, "clearance_s": c,
        })).collect::<Vec<_>>(),
        "signal_start_s": scene.traffic.signals.start_s,
    });
    let truth_text = serde_json::to_string_pretty(&truth).expect("json");
    write_bytes(&dir.join("truth.json"), truth_text.as_bytes())?;

    // The index, last.
    let toml = SceneToml {
        name: cfg.scene_name(),
        crs: scene.crs.clone(),
        origin: None,
        static_: StaticSection {
            cloud: "static/cloud.ply".into(),
            cloud_gcp: Some("static/cloud_gcp.csv".into()),
            check_points: Some("static/check_points.csv".into()),
            check_points_world: Some("static/check_points_world.csv".into()),
            gcp: "gcp_list.txt".into(),
        },
        cameras: scene
            .cameras
            .iter()
            .map(|c| CameraSection {
                name: c.name.clone(),
                image: format!("{}.png", c.name),
                video: format!("{}.avi", c.name),
                fps: Some(c.fps),
                start_s: c.start_s,
                intrinsics: Some(format!("calib/{}.toml", c.name)),
                masks: Some(format!("masks/{}.json", c.name)),
            })
            .collect(),
        ground_truth: Some(GroundTruthSection {
            tracks: Some("gt/uav_tracks.csv".into()),
        }),
        boxes: None,
    };
    let header = format!(
        "# Simulated by roadtwin {} (seed {}, preset {}); truth in truth.json.\n",
        env!("CARGO_PKG_VERSION"),
        cfg.seed,
        cfg.preset.name()
    );
    let text = header + &crate::formats::scene_toml::to_string(&toml);
    write_bytes(&scene_toml_path, text.as_bytes())?;
    Ok(BundleSummary {
        scene_name: cfg.scene_name(),
        frames_per_camera: scene.cameras.iter().map(|c| c.frame_count).collect(),
        road_users: scene.traffic.trajectories.len(),
        gcps: scene.gcps.len(),
        gcp_observations: per_camera,
        cloud_points: cloud.len(),
        mask_annotations,
        gt_rows: gt.len(),
    })
}
