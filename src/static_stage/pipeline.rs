//! `roadtwin georegister`: the static stage end to end on a bundle.
//!
//! cloud (PLY / LAS / LAZ / COLMAP) -> world_from_cloud (robust similarity, or verification) ->
//! scene CRS -> local ENU (anchored at the GCPs' centroid, origin stored in CRS and lat/lon/h) ->
//! ground model and labels -> checking-point accuracy. Outputs in `<out>/static/`:
//! `cloud_enu.ply` (every point, ENU, double), `cloud_viewer.ply` (voxel-downsampled to a point
//! budget), `georegistration.json`.

use super::check::{relative_distance_errors, CheckPointError};
use super::crs::{CrsError, WorldFrame};
use super::ground::{auto_labels, fit, GroundModel, GroundOptions};
use super::register::{register, verify, RegisterError, RegisterOptions, Registration};
use crate::domain::{PointCloud, SemanticClass};
use crate::formats::{colmap, gcp_list, las, ply, points_csv, FormatError};
use crate::scene::SceneBundle;
use nalgebra::{Point3, Vector3};
use serde_json::json;
use std::collections::BTreeMap;
use std::path::Path;
use thiserror::Error;

/// Errors of the static stage.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum StaticError {
    /// A file that cannot be read or written.
    #[error(transparent)]
    Format(#[from] FormatError),
    /// The registration failed.
    #[error(transparent)]
    Register(#[from] RegisterError),
    /// A CRS conversion failed.
    #[error(transparent)]
    Crs(#[from] CrsError),
    /// No ground plane fits the cloud.
    #[error("the cloud has no ground a plane fits (is it the road?)")]
    NoGround,
}

/// Settings of the static stage.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StaticOptions {
    /// The registration's settings.
    pub register: RegisterOptions,
    /// The ground model's settings.
    pub ground: GroundOptions,
    /// Point budget of the viewer copy.
    pub viewer_points: usize,
}

impl Default for StaticOptions {
    fn default() -> Self {
        StaticOptions {
            register: RegisterOptions::default(),
            ground: GroundOptions::default(),
            viewer_points: 500_000,
        }
    }
}

/// Everything the static stage computed.
pub struct StaticResult {
    /// The cloud's registration and its GCP residuals.
    pub registration: Registration,
    /// The world frame: CRS, local ENU frame and geodetic origin.
    pub frame: WorldFrame,
    /// The registered cloud in the local ENU frame, labelled.
    pub cloud_enu: PointCloud,
    /// Whether the semantic labels came from the cloud's file (else they were computed).
    pub labels_from_file: bool,
    /// The ground model.
    pub ground: GroundModel,
    /// The checking points' errors and their overall error (Table 3), when given.
    pub check_points: Option<(Vec<CheckPointError>, f64)>,
    /// The SfM images' cameras when the cloud is a COLMAP model (for viewers), in ENU.
    pub sfm_cameras: Vec<SfmCamera>,
}

impl StaticResult {
    /// The registered cloud's points standing more than `min_height_m` above the ground
    /// model (the site's structures: poles, signs, signal heads, walls), in the scene CRS; the
    /// box stage's [`crate::boxes::Scenery`] is made of them. Points whose conversion fails are
    /// left out.
    pub fn structure_points_in_crs(&self, min_height_m: f64) -> Vec<nalgebra::Vector3<f64>> {
        self.cloud_enu
            .positions
            .iter()
            .filter(|p| p[2] - self.ground.height_at(p[0], p[1]) > min_height_m)
            .filter_map(|p| {
                self.frame
                    .crs_from_enu(&nalgebra::Vector3::from(*p))
                    .ok()
                    .map(nalgebra::Vector3::from)
            })
            .collect()
    }

    /// The modelled ground's height (scene CRS) at scene-CRS (x, y) where the height field
    /// covers it or a cell within 2 m does, `None` elsewhere (outside the cloud, or a failed
    /// conversion): what the box
    /// stage lifts road users onto. The CRS point is taken to the local ENU frame at the ENU
    /// origin's height, the field's height read there, and the ENU point at that height taken
    /// back to the CRS (one PROJ conversion each way per call).
    pub fn ground_height_in_crs(&self, x: f64, y: f64) -> Option<f64> {
        let e = self
            .frame
            .enu_from_crs([x, y, self.frame.enu_origin_in_crs[2]])
            .ok()?;
        let h = self.ground.field.height_near(e.x, e.y, 2.0)?;
        Some(
            self.frame
                .crs_from_enu(&nalgebra::Vector3::new(e.x, e.y, h))
                .ok()?[2],
        )
    }
}

/// A camera of the SfM reconstruction, registered: its centre and optical axis in ENU.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SfmCamera {
    /// The image's name.
    pub name: String,
    /// The camera's centre, ENU, m.
    pub center_enu: [f64; 3],
    /// Unit vector of the optical axis (camera +z) in ENU.
    pub axis_enu: [f64; 3],
}

/// Reads a cloud of any supported kind.
pub fn read_cloud(path: &Path) -> Result<PointCloud, FormatError> {
    if path.is_dir() {
        return Ok(colmap::read_model(path)?.to_point_cloud());
    }
    match path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
        .as_deref()
    {
        Some("ply") => ply::read(path),
        Some("las") | Some("laz") => Ok(las::read(path)?.cloud),
        _ => Err(FormatError::file(
            path,
            "not a cloud roadtwin reads: expected .ply, .las, .laz or a COLMAP model folder",
        )),
    }
}

/// Runs the static stage on a bundle.
pub fn run(b: &SceneBundle, opts: &StaticOptions) -> Result<StaticResult, StaticError> {
    let st = &b.config.static_;
    let gcps = gcp_list::read(&b.resolve(&st.gcp))?;
    let mut world: BTreeMap<String, [f64; 3]> = BTreeMap::new();
    for o in &gcps.observations {
        if let Some(n) = &o.gcp_name {
            world.entry(n.clone()).or_insert(o.point_in_world);
        }
    }
    let cloud_path = b.resolve(&st.cloud);
    let colmap_model = if cloud_path.is_dir() {
        Some(colmap::read_model(&cloud_path)?)
    } else {
        None
    };
    let cloud = match &colmap_model {
        Some(m) => m.to_point_cloud(),
        None => read_cloud(&cloud_path)?,
    };
    let registration = match &st.cloud_gcp {
        Some(p) => register(&points_csv::read(&b.resolve(p))?, &world, &opts.register)?,
        None => {
            // Already georeferenced, and nobody picked the GCPs in the cloud: what can be
            // checked is the height. Each GCP's pick is taken as its own (x, y) with the median
            // height of the cloud within 1 m of it, so the residual is the vertical disagreement;
            // a GCP the cloud does not cover gets no pick and is reported missing.
            let picks: Vec<_> = world
                .iter()
                .filter_map(|(n, w)| {
                    let mut z: Vec<f64> = cloud
                        .positions
                        .iter()
                        .filter(|p| (p[0] - w[0]).hypot(p[1] - w[1]) < 1.0)
                        .map(|p| p[2])
                        .collect();
                    Some(crate::domain::NamedPoint {
                        name: n.clone(),
                        xyz: [w[0], w[1], crate::geometry::median(&mut z)?],
                    })
                })
                .collect();
            verify(&picks, &world, &opts.register)?
        }
    };
    let n_in = registration.gcps.iter().filter(|g| g.inlier).count().max(1) as f64;
    let anchor = registration
        .gcps
        .iter()
        .filter(|g| g.inlier)
        .fold([0.0; 3], |a, g| {
            [
                a[0] + g.point_in_world[0] / n_in,
                a[1] + g.point_in_world[1] / n_in,
                a[2] + g.point_in_world[2] / n_in,
            ]
        });
    let frame = if b.config.crs == "local" {
        WorldFrame::local(b.config.origin)?
    } else {
        WorldFrame::epsg(&b.config.crs, anchor)?
    };
    let t = registration.world_from_cloud;
    let mut positions: Vec<[f64; 3]> = cloud
        .positions
        .iter()
        .map(|p| t.transform_point(&Point3::from(*p)).coords.into())
        .collect();
    frame.enu_from_crs_batch(&mut positions)?;
    let labels_from_file = cloud.labels.is_some();
    // Labels that name a paved ground surface select ground points; `other` (grass, but also
    // buildings or trees) is left to the geometric test against the plane.
    let paved = [
        SemanticClass::Road,
        SemanticClass::Sidewalk,
        SemanticClass::Crosswalk,
        SemanticClass::RoadMarking,
        SemanticClass::LaneDivision,
    ];
    let is_ground: Option<Vec<bool>> = cloud.labels.as_ref().map(|l| {
        l.iter()
            .map(|v| SemanticClass::from_label(*v).is_some_and(|c| paved.contains(&c)))
            .collect()
    });
    let ground =
        fit(&positions, is_ground.as_deref(), &opts.ground).ok_or(StaticError::NoGround)?;
    let labels = match cloud.labels {
        Some(l) => l,
        None => auto_labels(&positions, cloud.colors.as_deref(), &ground, &opts.ground),
    };
    let cloud_enu = PointCloud {
        positions,
        colors: cloud.colors,
        normals: cloud.normals,
        labels: Some(labels),
    };
    // Checking points: cloud picks against true world positions (check_points_world, or GCP rows).
    let check_points = match &st.check_points {
        None => None,
        Some(p) => {
            let picks = points_csv::read(&b.resolve(p))?;
            let mut truth = world.clone();
            if let Some(w) = &st.check_points_world {
                for q in points_csv::read(&b.resolve(w))? {
                    truth.insert(q.name, q.xyz);
                }
            }
            let pts: Vec<_> = picks
                .iter()
                .filter_map(|c| {
                    truth.get(&c.name).map(|w| {
                        (
                            c.name.clone(),
                            t.transform_point(&Point3::from(c.xyz)),
                            Point3::from(*w),
                        )
                    })
                })
                .collect();
            relative_distance_errors(&pts)
        }
    };
    // SfM cameras: centre C = -R^T t and axis R^T z of COLMAP's camera_from_world, mapped like
    // the points (the axis through a point one cloud unit ahead of the centre).
    let mut sfm_cameras = Vec::new();
    for im in colmap_model.iter().flat_map(|m| &m.images) {
        let [w, x, y, z] = im.qvec_wxyz;
        let r = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, x, y, z));
        let c = -(r.inverse() * Vector3::from(im.tvec));
        let ahead = c + r.inverse() * Vector3::z();
        let mut pts =
            [c, ahead].map(|p| -> [f64; 3] { t.transform_point(&Point3::from(p)).coords.into() });
        frame.enu_from_crs_batch(&mut pts)?;
        let axis = (Vector3::from(pts[1]) - Vector3::from(pts[0])).normalize();
        sfm_cameras.push(SfmCamera {
            name: im.name.clone(),
            center_enu: pts[0],
            axis_enu: axis.into(),
        });
    }
    Ok(StaticResult {
        registration,
        frame,
        cloud_enu,
        labels_from_file,
        ground,
        check_points,
        sfm_cameras,
    })
}

fn select<T: Copy>(v: &Option<Vec<T>>, keep: &[usize]) -> Option<Vec<T>> {
    v.as_ref().map(|v| keep.iter().map(|&i| v[i]).collect())
}

/// Keeps the first point of each occupied voxel, with the voxel grown until at most `budget`
/// points remain.
pub fn voxel_downsample(c: &PointCloud, budget: usize) -> (PointCloud, f64) {
    if c.len() <= budget || c.is_empty() {
        return (c.clone(), 0.0);
    }
    // Start from the voxel that would meet the budget if the points covered their bounding box's
    // footprint evenly (a road cloud is mostly ground), then grow.
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for q in &c.positions {
        for k in 0..2 {
            lo[k] = lo[k].min(q[k]);
            hi[k] = hi[k].max(q[k]);
        }
    }
    let area = ((hi[0] - lo[0]) * (hi[1] - lo[1])).max(1e-6);
    let mut voxel = (area / budget as f64).sqrt() * 0.8;
    loop {
        let mut seen = std::collections::HashSet::with_capacity(budget * 2);
        let keep: Vec<usize> = (0..c.len())
            .filter(|&i| {
                let p = c.positions[i];
                seen.insert([
                    (p[0] / voxel).floor() as i64,
                    (p[1] / voxel).floor() as i64,
                    (p[2] / voxel).floor() as i64,
                ])
            })
            .collect();
        if keep.len() <= budget {
            return (
                PointCloud {
                    positions: keep.iter().map(|&i| c.positions[i]).collect(),
                    colors: select(&c.colors, &keep),
                    normals: select(&c.normals, &keep),
                    labels: select(&c.labels, &keep),
                },
                voxel,
            );
        }
        voxel *= 1.25;
    }
}

/// Writes the static outputs into `<out>/static/` and returns the human summary.
pub fn write(
    r: &StaticResult,
    b: &SceneBundle,
    out: &Path,
    opts: &StaticOptions,
) -> Result<String, StaticError> {
    let dir = out.join("static");
    let o = r.frame.enu.origin;
    let oc = r.frame.enu_origin_in_crs;
    let comments = [
        format!(
            "roadtwin georegister: scene {}, local ENU frame (x east, y north, z up, metres)",
            b.config.name
        ),
        format!(
            "enu_origin crs {} {} {} {}",
            r.frame.crs, oc[0], oc[1], oc[2]
        ),
        format!(
            "enu_origin lat_deg {} lon_deg {} h_m {}",
            o.lat_deg, o.lon_deg, o.h_m
        ),
    ];
    ply::write(&dir.join("cloud_enu.ply"), &r.cloud_enu, &comments)?;
    let (viewer, voxel_m) = voxel_downsample(&r.cloud_enu, opts.viewer_points);
    ply::write(&dir.join("cloud_viewer.ply"), &viewer, &comments)?;
    let t = &r.registration.world_from_cloud;
    let rot = t.rotation.to_rotation_matrix().into_inner();
    let mut counts = BTreeMap::new();
    for l in r.cloud_enu.labels.iter().flatten() {
        *counts
            .entry(
                SemanticClass::from_label(*l)
                    .map(|c| c.name().to_string())
                    .unwrap_or(format!("label_{l}")),
            )
            .or_insert(0usize) += 1;
    }
    let g = &r.ground;
    let report = json!({
        "scene": b.config.name,
        "crs": r.frame.crs,
        "enu_origin": {"crs": oc, "lat_deg": o.lat_deg, "lon_deg": o.lon_deg, "h_m": o.h_m},
        "world_from_cloud": t.to_row_major(),
        "verified_only": r.registration.verified_only,
        "scale": t.scale,
        "rotation_wxyz": [t.rotation.w, t.rotation.i, t.rotation.j, t.rotation.k],
        "rotation_matrix": (0..9).map(|i| rot[(i / 3, i % 3)]).collect::<Vec<_>>(),
        "translation": [t.translation.x, t.translation.y, t.translation.z],
        "inlier_threshold_m": opts.register.threshold_m,
        "gcp_rms_cm": r.registration.rms_m() * 100.0,
        "gcps": r.registration.gcps.iter().map(|g| json!({
            "name": g.name,
            "residual_cm": g.residual_m * 100.0,
            "inlier": g.inlier,
            "leave_one_out_cm": g.leave_one_out_m.map(|e| e * 100.0),
            "world": g.point_in_world,
            "predicted": g.predicted_in_world,
        })).collect::<Vec<_>>(),
        "cloud": {"points": r.cloud_enu.len(), "viewer_points": viewer.len(), "viewer_voxel_m": voxel_m,
                   "labels": if r.labels_from_file { "from the file" } else { "automatic (ground / non-ground / bright marking)" },
                   "label_counts": counts},
        "ground": {
            "plane_normal_enu": [g.plane.normal.x, g.plane.normal.y, g.plane.normal.z],
            "plane_d_m": g.plane.d,
            "plane_tilt_deg": g.plane.tilt_deg(),
            "plane_rms_cm": g.plane_rms_m * 100.0,
            "height_field": {"x0_m": g.field.x0, "y0_m": g.field.y0, "cell_m": g.field.cell_m, "nx": g.field.nx, "ny": g.field.ny,
                             "covered_cells": g.field.covered_cells(), "rms_cm": g.field_rms_m * 100.0},
            "ground_points": g.ground_points,
        },
        "sfm_cameras": r.sfm_cameras.iter().map(|c| json!({"name": c.name, "center_enu": c.center_enu, "axis_enu": c.axis_enu})).collect::<Vec<_>>(),
        "check_points": r.check_points.as_ref().map(|(per, overall)| json!({
            "overall_relative_error_percent": overall * 100.0,
            "points": per.iter().map(|e| json!({"name": e.name, "relative_error_percent": e.mean_relative_error * 100.0})).collect::<Vec<_>>(),
        })),
    });
    crate::formats::atomic::write_bytes(
        &dir.join("georegistration.json"),
        serde_json::to_string_pretty(&report)
            .expect("json")
            .as_bytes(),
    )?;
    let mut s = String::new();
    use std::fmt::Write as _;
    let _ = writeln!(
        s,
        "georegistered '{}' into {} (local ENU origin {:.7} {:.7} {:.2} m)",
        b.config.name, r.frame.crs, o.lat_deg, o.lon_deg, o.h_m
    );
    if r.registration.verified_only {
        let _ = writeln!(
            s,
            "  the cloud is already in the scene CRS: verified against the GCPs, not transformed"
        );
    } else {
        let (axis, angle) = t
            .rotation
            .axis_angle()
            .map(|(a, ang)| (a.into_inner(), ang))
            .unwrap_or((Vector3::z(), 0.0));
        let _ = writeln!(s, "  scale {:.6}, rotation {:.4} deg about ({:.3}, {:.3}, {:.3}), translation ({:.3}, {:.3}, {:.3})", t.scale, angle.to_degrees(), axis.x, axis.y, axis.z, t.translation.x, t.translation.y, t.translation.z);
    }
    let _ = writeln!(
        s,
        "  {:<10} {:>12} {:>8} {:>14}",
        "GCP", "residual cm", "inlier", "leave-1-out cm"
    );
    for g in &r.registration.gcps {
        let loo = g
            .leave_one_out_m
            .map(|e| format!("{:.2}", e * 100.0))
            .unwrap_or_else(|| "-".into());
        let _ = writeln!(
            s,
            "  {:<10} {:>12.2} {:>8} {:>14}",
            g.name,
            g.residual_m * 100.0,
            if g.inlier { "yes" } else { "OUTLIER" },
            loo
        );
    }
    let _ = writeln!(
        s,
        "  GCP RMS (inliers): {:.2} cm",
        r.registration.rms_m() * 100.0
    );
    let _ = writeln!(s, "  ground: plane tilt {:.3} deg (RMS {:.1} cm), height field {}x{} cells of {} m, {} covered, RMS {:.1} cm", g.plane.tilt_deg(), g.plane_rms_m * 100.0, g.field.nx, g.field.ny, g.field.cell_m, g.field.covered_cells(), g.field_rms_m * 100.0);
    if let Some((per, overall)) = &r.check_points {
        let _ = writeln!(s, "  checking points (Table 3): overall relative distance error {:.4}% over {} points (paper: 0.25%)", overall * 100.0, per.len());
    }
    let _ = writeln!(
        s,
        "  wrote {} ({} points), cloud_viewer.ply ({} points, voxel {:.2} m), georegistration.json",
        dir.join("cloud_enu.ply").display(),
        r.cloud_enu.len(),
        viewer.len(),
        voxel_m
    );
    Ok(s)
}
