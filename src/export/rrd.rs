//! Rerun (`scene.rrd`, SDK 0.36.3): the static cloud (colours, semantic classes through an
//! annotation context), the GCPs with their residuals, each camera as a posed pinhole with its
//! reference image; per camera frame, on the `frame` (that camera's frame index) and `time`
//! (scene seconds) timelines: the road users' 3D boxes (class and id labels, class colours
//! through an annotation context), their trajectories so far, velocity arrows, their
//! positions and trails as GeoPoints / GeoLineStrings for the map view, and in the camera's 2D
//! view the frame (a reduced JPEG), the masks' outlines and the projected 3D boxes. At the end,
//! every road user's whole (smoothed) trajectory.
//!
//! Entity paths: `world/cloud`, `world/gcps`, `world/cameras/<cam>` (transform + pinhole),
//! `world/cameras/<cam>/image` (+ `/masks`, `/boxes`), `world/road_users/boxes`, `.../trails`,
//! `.../velocity`, `world/trajectories`, `map/road_users`, `map/trails`, `summary`.
//! The 3D world is the local ENU frame (x east, y north, z up, metres), as in `scene.glb`.
//!
//! Saved recordings are written to a temporary file and renamed when the stream is flushed;
//! `spawn` / `connect` stream to a viewer instead of, or as well as, saving.

use super::{ExportError, SceneInfo};
use crate::calibration::Calibration;
use crate::domain::{PointCloud, RoadUserClass, SemanticClass};
use crate::tracking::kinematics::Trajectory;
use nalgebra::{Isometry3, Vector3};
use rerun::RecordingStream;
use std::collections::{HashMap, VecDeque};
use std::path::{Path, PathBuf};

/// Where the recording goes and what it holds.
#[derive(Clone, Debug)]
pub struct RrdOptions {
    /// Save to this file (atomically).
    pub save: Option<PathBuf>,
    /// Spawn a viewer (the `rerun` executable on PATH) and stream to it.
    pub spawn: bool,
    /// Stream to a running viewer, e.g. `rerun+http://127.0.0.1:9876/proxy`.
    pub connect: Option<String>,
    /// The camera frames are logged at this fraction of their size (0 logs none).
    pub image_scale: f64,
    /// JPEG quality of the camera frames (1-100).
    pub jpeg_quality: u8,
    /// At most this many cloud points.
    pub point_budget: usize,
    /// Trails show this much of each road user's past, s.
    pub trail_s: f64,
}

impl Default for RrdOptions {
    fn default() -> Self {
        RrdOptions {
            save: None,
            spawn: false,
            connect: None,
            image_scale: 0.25,
            jpeg_quality: 75,
            point_budget: 500_000,
            trail_s: 5.0,
        }
    }
}

/// A road user as the tracker has it at a frame (causal estimate), in the scene CRS.
#[derive(Clone, Debug)]
pub struct LiveRoadUser {
    /// The track's identity.
    pub id: u32,
    /// The track's class.
    pub class: RoadUserClass,
    /// Footprint centre in the scene CRS (x, y, z), m.
    pub center_crs: [f64; 3],
    /// Heading, radians counter-clockwise from east.
    pub heading_rad: f64,
    /// Length, width, height, m.
    pub size_m: [f64; 3],
    /// Ground velocity, CRS x and y, m/s.
    pub velocity_mps: [f64; 2],
}

/// One camera frame for the recording.
pub struct FrameLog {
    /// The camera's index.
    pub camera: usize,
    /// The camera's frame.
    pub frame: u32,
    /// Scene-clock time, s.
    pub time_s: f64,
    /// The frame as JPEG at the options' `image_scale` ([`crate::formats::video::reduced_jpeg`]).
    pub image_jpeg: Option<Vec<u8>>,
    /// Mask outlines in full-size pixels, with the track id each went to.
    pub outlines_px: Vec<(Vec<[f32; 2]>, Option<u32>)>,
    /// Boxes of this frame, in the calibration's frame, with the track id each went to.
    pub boxes: Vec<(
        crate::geometry::box3d::GroundBox,
        RoadUserClass,
        Option<u32>,
    )>,
    /// Every confirmed road user after this frame.
    pub road_users: Vec<LiveRoadUser>,
}

/// A trail vertex: time, ENU position, (lat, lon).
type TrailPoint = (f64, [f32; 3], (f64, f64));

struct Cam {
    entity: String,
    scale: f64,
    cal: Calibration,
}

/// An open recording.
pub struct RrdWriter {
    rec: RecordingStream,
    file: Option<(PathBuf, PathBuf)>,
    opts: RrdOptions,
    cams: Vec<Cam>,
    trails: HashMap<u32, VecDeque<TrailPoint>>,
    /// Camera frames logged so far.
    pub frames_logged: u64,
}

fn rerr(e: impl std::fmt::Display) -> ExportError {
    ExportError::Rerun(e.to_string())
}

/// Colours of the road-user classes (sRGB), as in `scene.glb`.
pub fn class_rgb(c: RoadUserClass) -> [u8; 3] {
    super::glb::class_color(c).map(|v| (v.clamp(0.0, 1.0) * 255.0).round() as u8)
}

fn semantic_rgb(c: SemanticClass) -> [u8; 3] {
    match c {
        SemanticClass::Road => [90, 90, 95],
        SemanticClass::Sidewalk => [170, 160, 150],
        SemanticClass::Crosswalk => [235, 235, 235],
        SemanticClass::RoadMarking => [250, 250, 250],
        SemanticClass::LaneDivision => [240, 210, 60],
        SemanticClass::TrafficSign => [220, 40, 40],
        SemanticClass::LampPole => [120, 120, 140],
        SemanticClass::TrafficLight => [40, 200, 80],
        SemanticClass::Other => [90, 140, 70],
    }
}

impl RrdWriter {
    /// Opens the sinks and logs the world's conventions and the annotation contexts.
    pub fn create(scene: &SceneInfo, opts: &RrdOptions) -> Result<RrdWriter, ExportError> {
        let builder =
            rerun::RecordingStreamBuilder::new("roadtwin").recording_name(scene.name.to_string());
        let mut sinks: Vec<Box<dyn rerun::sink::LogSink>> = Vec::new();
        let mut file = None;
        if let Some(target) = &opts.save {
            if let Some(parent) = target.parent().filter(|p| !p.as_os_str().is_empty()) {
                std::fs::create_dir_all(parent).map_err(|e| ExportError::Write {
                    path: parent.to_path_buf(),
                    message: e.to_string(),
                })?;
            }
            let name = target
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_else(|| "scene.rrd".into());
            let tmp = target.with_file_name(format!(".{name}.tmp-{}", std::process::id()));
            sinks.push(Box::new(rerun::sink::FileSink::new(&tmp).map_err(rerr)?));
            file = Some((tmp, target.clone()));
        }
        let mut url = opts.connect.clone();
        if opts.spawn {
            let spawn = rerun::SpawnOptions::default();
            rerun::spawn(&spawn).map_err(rerr)?;
            url.get_or_insert_with(|| format!("rerun+http://{}/proxy", spawn.connect_addr()));
        }
        if let Some(u) = url {
            let uri: rerun::external::re_uri::ProxyUri =
                u.parse().map_err(|e| rerr(format!("--connect {u}: {e}")))?;
            sinks.push(Box::new(rerun::sink::GrpcSink::new(uri)));
        }
        let rec = builder.buffered().map_err(rerr)?;
        rec.set_sinks(sinks);
        let w = RrdWriter {
            rec,
            file,
            opts: opts.clone(),
            cams: Vec::new(),
            trails: HashMap::new(),
            frames_logged: 0,
        };
        w.rec
            .log_static("world", &rerun::ViewCoordinates::RIGHT_HAND_Z_UP())
            .map_err(rerr)?;
        let classes: Vec<rerun::datatypes::ClassDescription> = RoadUserClass::ALL
            .iter()
            .map(|c| {
                let [r, g, b] = class_rgb(*c);
                (c.index() as u16, c.name(), rerun::Rgba32::from_rgb(r, g, b)).into()
            })
            .collect();
        for path in [
            "world/road_users",
            "world/trajectories",
            "world/cameras",
            "map",
        ] {
            w.rec
                .log_static(path, &rerun::AnnotationContext::new(classes.clone()))
                .map_err(rerr)?;
        }
        let semantic: Vec<rerun::datatypes::ClassDescription> = SemanticClass::ALL
            .iter()
            .map(|c| {
                let [r, g, b] = semantic_rgb(*c);
                (*c as u16, c.name(), rerun::Rgba32::from_rgb(r, g, b)).into()
            })
            .collect();
        w.rec
            .log_static("world/cloud", &rerun::AnnotationContext::new(semantic))
            .map_err(rerr)?;
        let g = scene.frame.enu.origin;
        w.rec
            .log_static(
                "summary",
                &rerun::TextDocument::from_markdown(format!(
                    "# {}\n\nLocal ENU frame (x east, y north, z up, m) at lat {:.8}, lon {:.8}, h {:.3} m (WGS 84); scene CRS {}.\n\nCameras: {}.",
                    scene.name,
                    g.lat_deg,
                    g.lon_deg,
                    g.h_m,
                    scene.frame.crs,
                    scene.camera_names.join(", ")
                )),
            )
            .map_err(rerr)?;
        Ok(w)
    }

    /// The static cloud ([`super::budget_subset`] within the point budget) and the GCPs (world
    /// positions in the scene CRS, with their residuals in the labels).
    pub fn log_static_scene(
        &mut self,
        cloud_enu: Option<&PointCloud>,
        gcps: &[crate::static_stage::register::GcpResidual],
        scene: &SceneInfo,
    ) -> Result<(), ExportError> {
        if let Some(c) = cloud_enu.filter(|c| !c.is_empty()) {
            let n = c.len();
            let idx = super::budget_subset(n, self.opts.point_budget.max(1));
            let pos: Vec<[f32; 3]> = idx
                .iter()
                .map(|&i| c.positions[i].map(|v| v as f32))
                .collect();
            let mut pts = rerun::Points3D::new(pos).with_radii([0.03f32]);
            if let Some(col) = &c.colors {
                pts = pts.with_colors(
                    idx.iter()
                        .map(|&i| rerun::Color::from_rgb(col[i][0], col[i][1], col[i][2])),
                );
            }
            if let Some(l) = &c.labels {
                pts = pts.with_class_ids(idx.iter().map(|&i| l[i] as u16));
            }
            self.rec.log_static("world/cloud", &pts).map_err(rerr)?;
        }
        if !gcps.is_empty() {
            let mut pos = Vec::new();
            let mut labels = Vec::new();
            let mut colors = Vec::new();
            for g in gcps {
                let e = scene.frame.enu_from_crs(g.point_in_world)?;
                pos.push([e.x as f32, e.y as f32, e.z as f32]);
                labels.push(format!(
                    "{}: {:.1} cm{}",
                    g.name,
                    100.0 * g.residual_m,
                    if g.inlier { "" } else { " (outlier)" }
                ));
                colors.push(if g.inlier {
                    rerun::Color::from_rgb(255, 200, 0)
                } else {
                    rerun::Color::from_rgb(255, 0, 0)
                });
            }
            self.rec
                .log_static(
                    "world/gcps",
                    &rerun::Points3D::new(pos)
                        .with_labels(labels)
                        .with_colors(colors)
                        .with_radii([0.15f32]),
                )
                .map_err(rerr)?;
        }
        Ok(())
    }

    /// A camera: its pose, its pinhole at the logged image size, its reference image.
    pub fn add_camera(
        &mut self,
        name: &str,
        cal: &Calibration,
        enu_from_camera: &Isometry3<f64>,
        reference_rgb: Option<&image::RgbImage>,
    ) -> Result<usize, ExportError> {
        let entity = format!("world/cameras/{name}");
        let t = enu_from_camera.translation.vector;
        let q = enu_from_camera.rotation;
        self.rec
            .log_static(
                entity.as_str(),
                &rerun::Transform3D::from_translation_rotation(
                    [t.x as f32, t.y as f32, t.z as f32],
                    rerun::Quaternion::from_xyzw([q.i as f32, q.j as f32, q.k as f32, q.w as f32]),
                ),
            )
            .map_err(rerr)?;
        let i = &cal.camera.intrinsics;
        let s = if self.opts.image_scale > 0.0 {
            self.opts.image_scale
        } else {
            1.0
        };
        let (w, h) = (
            (i.width_px as f64 * s).round() as u32,
            (i.height_px as f64 * s).round() as u32,
        );
        self.rec
            .log_static(
                entity.as_str(),
                &rerun::Pinhole::from_focal_length_and_resolution(
                    [(i.fx_px * s) as f32, (i.fy_px * s) as f32],
                    [w as f32, h as f32],
                )
                .with_principal_point([((i.cx_px + 0.5) * s) as f32, ((i.cy_px + 0.5) * s) as f32])
                .with_camera_xyz(rerun::components::ViewCoordinates::RDF)
                .with_image_plane_distance(4.0f32),
            )
            .map_err(rerr)?;
        if let Some(img) = reference_rgb {
            if img.width() == i.width_px && img.height() == i.height_px {
                let bgr: Vec<u8> = img.pixels().flat_map(|p| [p[2], p[1], p[0]]).collect();
                if let Ok(Some(jpeg)) = crate::formats::video::reduced_jpeg(
                    &bgr,
                    img.width(),
                    img.height(),
                    s,
                    self.opts.jpeg_quality,
                ) {
                    self.rec
                        .log_static(
                            format!("{entity}/reference"),
                            &rerun::EncodedImage::new(jpeg)
                                .with_media_type(rerun::MediaType::jpeg()),
                        )
                        .map_err(rerr)?;
                }
            }
        }
        self.cams.push(Cam {
            entity,
            scale: s,
            cal: cal.clone(),
        });
        Ok(self.cams.len() - 1)
    }

    /// One camera frame.
    pub fn log_frame(&mut self, f: &FrameLog, scene: &SceneInfo) -> Result<(), ExportError> {
        let rec = &self.rec;
        rec.set_time_sequence("frame", f.frame as i64);
        rec.set_duration_secs("time", f.time_s - scene.start_s);
        // The camera's 2D view (when the camera was added).
        if let Some(cam) = self.cams.get(f.camera) {
            log_camera_view(rec, cam, f)?;
        }
        // The 3D world and the map.
        let mut centers = Vec::new();
        let mut halves = Vec::new();
        let mut quats = Vec::new();
        let mut labels = Vec::new();
        let mut ids = Vec::new();
        let mut origins = Vec::new();
        let mut vectors = Vec::new();
        let mut geo = Vec::new();
        let mut live = std::collections::HashSet::new();
        for r in &f.road_users {
            let e = scene.frame.enu_from_crs(r.center_crs)?;
            let h = super::enu_heading(scene.frame, r.center_crs, &e, r.heading_rad)?;
            let [l, w, ht] = r.size_m;
            centers.push([e.x as f32, e.y as f32, (e.z + ht / 2.0) as f32]);
            halves.push([(l / 2.0) as f32, (w / 2.0) as f32, (ht / 2.0) as f32]);
            let q = nalgebra::UnitQuaternion::from_axis_angle(&Vector3::z_axis(), h);
            quats.push(rerun::Quaternion::from_xyzw([
                q.i as f32, q.j as f32, q.k as f32, q.w as f32,
            ]));
            labels.push(format!("{} {}", r.class.name(), r.id));
            ids.push(r.class.index() as u16);
            // Velocity: rotate the CRS vector into ENU with the same convergence.
            let v = r.velocity_mps;
            let speed = (v[0] * v[0] + v[1] * v[1]).sqrt();
            let dir = super::enu_heading(scene.frame, r.center_crs, &e, v[1].atan2(v[0]))?;
            origins.push([e.x as f32, e.y as f32, (e.z + ht) as f32]);
            vectors.push([
                (speed * dir.cos()) as f32,
                (speed * dir.sin()) as f32,
                0.0f32,
            ]);
            let g = scene.frame.geodetic_from_crs(r.center_crs)?;
            geo.push((g.lat_deg, g.lon_deg));
            live.insert(r.id);
            let trail = self.trails.entry(r.id).or_default();
            if trail.back().is_none_or(|b| f.time_s - b.0 >= 0.2) {
                trail.push_back((
                    f.time_s,
                    [e.x as f32, e.y as f32, e.z as f32 + 0.05],
                    (g.lat_deg, g.lon_deg),
                ));
            }
            while trail
                .front()
                .is_some_and(|a| f.time_s - a.0 > self.opts.trail_s)
            {
                trail.pop_front();
            }
        }
        self.trails.retain(|id, _| live.contains(id));
        rec.log(
            "world/road_users/boxes",
            &rerun::Boxes3D::from_centers_and_half_sizes(centers, halves)
                .with_quaternions(quats)
                .with_labels(labels)
                .with_class_ids(ids.clone()),
        )
        .map_err(rerr)?;
        rec.log(
            "world/road_users/velocity",
            &rerun::Arrows3D::from_vectors(vectors).with_origins(origins),
        )
        .map_err(rerr)?;
        let mut trail_ids: Vec<&u32> = self.trails.keys().collect();
        trail_ids.sort();
        let strips: Vec<Vec<[f32; 3]>> = trail_ids
            .iter()
            .map(|id| self.trails[id].iter().map(|t| t.1).collect())
            .collect();
        let geo_strips: Vec<Vec<(f64, f64)>> = trail_ids
            .iter()
            .map(|id| self.trails[id].iter().map(|t| t.2).collect())
            .collect();
        rec.log(
            "world/road_users/trails",
            &rerun::LineStrips3D::new(strips).with_radii([0.05f32]),
        )
        .map_err(rerr)?;
        rec.log(
            "map/road_users",
            &rerun::GeoPoints::from_lat_lon(geo)
                .with_class_ids(ids)
                .with_radii([rerun::Radius::new_ui_points(6.0)]),
        )
        .map_err(rerr)?;
        rec.log(
            "map/trails",
            &rerun::GeoLineStrings::from_lat_lon(geo_strips),
        )
        .map_err(rerr)?;
        self.frames_logged += 1;
        Ok(())
    }

    /// Every road user's whole trajectory (static: the smoothed result of the run).
    pub fn log_trajectories(
        &mut self,
        trajectories: &[Trajectory],
        scene: &SceneInfo,
    ) -> Result<(), ExportError> {
        let mut strips = Vec::new();
        let mut labels = Vec::new();
        let mut ids = Vec::new();
        for t in trajectories {
            let e = super::enu_points(t, scene.frame)?;
            strips.push(
                e.iter()
                    .map(|p| [p.x as f32, p.y as f32, p.z as f32 + 0.05])
                    .collect::<Vec<_>>(),
            );
            labels.push(format!("{} {}", t.class.name(), t.id.0));
            ids.push(t.class.index() as u16);
        }
        self.rec
            .log_static(
                "world/trajectories",
                &rerun::LineStrips3D::new(strips)
                    .with_labels(labels)
                    .with_class_ids(ids)
                    .with_radii([0.08f32]),
            )
            .map_err(rerr)
    }

    /// Flushes every sink and renames the saved recording into place.
    pub fn finish(mut self) -> Result<Option<PathBuf>, ExportError> {
        self.rec.flush_blocking().map_err(rerr)?;
        let file = self.file.take();
        drop(self);
        if let Some((tmp, target)) = file {
            std::fs::rename(&tmp, &target).map_err(|e| ExportError::Write {
                path: target.clone(),
                message: e.to_string(),
            })?;
            return Ok(Some(target));
        }
        Ok(None)
    }
}

impl Drop for RrdWriter {
    /// Closes the sinks; a recording that was not finished is removed (the previous
    /// `scene.rrd`, if any, stays).
    fn drop(&mut self) {
        self.rec.disconnect();
        if let Some((tmp, _)) = self.file.take() {
            let _ = std::fs::remove_file(tmp);
        }
    }
}

/// A frame's 2D view: the image, the masks' outlines, the projected boxes.
fn log_camera_view(rec: &RecordingStream, cam: &Cam, f: &FrameLog) -> Result<(), ExportError> {
    let s = cam.scale as f32;
    if let Some(j) = &f.image_jpeg {
        rec.log(
            format!("{}/image", cam.entity),
            &rerun::EncodedImage::new(j.clone()).with_media_type(rerun::MediaType::jpeg()),
        )
        .map_err(rerr)?;
    }
    let outlines: Vec<Vec<[f32; 2]>> = f
        .outlines_px
        .iter()
        .map(|(o, _)| {
            o.iter()
                .map(|p| [(p[0] + 0.5) * s, (p[1] + 0.5) * s])
                .collect()
        })
        .collect();
    rec.log(
        format!("{}/image/masks", cam.entity),
        &rerun::LineStrips2D::new(outlines)
            .with_colors([rerun::Color::from_rgb(255, 255, 0)])
            .with_labels(
                f.outlines_px
                    .iter()
                    .map(|(_, id)| id.map_or_else(|| "?".to_string(), |i| i.to_string())),
            ),
    )
    .map_err(rerr)?;
    let mut strips = Vec::new();
    let mut classes = Vec::new();
    for (b, class, _) in &f.boxes {
        let c = b.corners();
        let px: Vec<Option<[f32; 2]>> = c
            .iter()
            .map(|p| {
                cam.cal.camera.project(p).map(|q| {
                    [
                        ((q.x + 0.5) * cam.scale) as f32,
                        ((q.y + 0.5) * cam.scale) as f32,
                    ]
                })
            })
            .collect();
        // Bottom, top, and the four verticals.
        let edges: [&[usize]; 6] = [
            &[0, 1, 2, 3, 0],
            &[4, 5, 6, 7, 4],
            &[0, 4],
            &[1, 5],
            &[2, 6],
            &[3, 7],
        ];
        for e in edges {
            if let Some(strip) = e.iter().map(|&k| px[k]).collect::<Option<Vec<_>>>() {
                strips.push(strip);
                classes.push(class.index() as u16);
            }
        }
    }
    rec.log(
        format!("{}/image/boxes", cam.entity),
        &rerun::LineStrips2D::new(strips).with_class_ids(classes),
    )
    .map_err(rerr)?;
    Ok(())
}

/// The outline of a mask in full-size pixel coordinates: the left ends of its rows top to
/// bottom, then the right ends bottom to top, closed (every `step` rows, and the last).
pub fn mask_outline(mask: &crate::masks::CropMask, step: u32) -> Vec<[f32; 2]> {
    let b = mask.bbox;
    let step = step.max(1);
    let rows: Vec<u32> = (b.y0..=b.y1)
        .filter(|y| (y - b.y0).is_multiple_of(step) || *y == b.y1)
        .collect();
    let spans: Vec<(u32, u32, u32)> = rows
        .iter()
        .filter_map(|&y| mask.row_span(y).map(|(a, c)| (y, a, c)))
        .collect();
    let mut out: Vec<[f32; 2]> = spans
        .iter()
        .map(|&(y, a, _)| [a as f32, y as f32])
        .collect();
    out.extend(spans.iter().rev().map(|&(y, _, c)| [c as f32, y as f32]));
    if let Some(&first) = out.first() {
        out.push(first);
    }
    out
}

/// The path of `scene.rrd` under an output folder.
pub fn rrd_path(out: &Path) -> PathBuf {
    out.join("scene.rrd")
}
