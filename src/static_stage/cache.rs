//! The static stage once per site: its result kept in `<out>/static/` between runs.
//! `static/cache.json` holds what `cloud_enu.ply` does not (the registration, the ground
//! model, the checking points, the SfM cameras) and a fingerprint of the inputs (the files'
//! sizes and modification times, the scene's CRS and origin, the options, roadtwin's version).
//! A run whose fingerprint matches reads the cloud back from `cloud_enu.ply` (doubles: exact)
//! instead of reading, registering, converting and modelling the ground again; anything
//! missing, unreadable or different recomputes.

use super::check::CheckPointError;
use super::crs::WorldFrame;
use super::ground::{GroundModel, HeightField, Plane};
use super::pipeline::{SfmCamera, StaticError, StaticOptions, StaticResult};
use super::register::{GcpResidual, Registration};
use crate::geometry::similarity::Similarity3;
use crate::scene::SceneBundle;
use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

#[derive(Serialize, Deserialize, PartialEq, Debug)]
struct FileStamp {
    path: PathBuf,
    bytes: u64,
    modified_ns: u128,
}

#[derive(Serialize, Deserialize)]
struct Cached {
    fingerprint: String,
    crs: String,
    enu_origin_in_crs: [f64; 3],
    scale: f64,
    rotation_wxyz: [f64; 4],
    translation: [f64; 3],
    verified_only: bool,
    gcps: Vec<GcpResidual>,
    plane_normal: [f64; 3],
    plane_d: f64,
    plane_rms_m: f64,
    field: (f64, f64, f64, usize, usize),
    /// `None` where the cloud has no ground (JSON has no NaN).
    heights: Vec<Option<f64>>,
    field_rms_m: f64,
    ground_points: usize,
    labels_from_file: bool,
    check_points: Option<(Vec<CheckPointError>, f64)>,
    sfm_cameras: Vec<SfmCamera>,
}

fn stamp(path: &Path) -> Vec<FileStamp> {
    let mut out = Vec::new();
    let mut add = |p: &Path| {
        if let Ok(m) = std::fs::metadata(p) {
            out.push(FileStamp {
                path: p.to_path_buf(),
                bytes: m.len(),
                modified_ns: m
                    .modified()
                    .ok()
                    .and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok())
                    .map_or(0, |d| d.as_nanos()),
            });
        } else {
            out.push(FileStamp {
                path: p.to_path_buf(),
                bytes: u64::MAX,
                modified_ns: 0,
            });
        }
    };
    if path.is_dir() {
        // A COLMAP model: every file in it.
        let mut files: Vec<PathBuf> = std::fs::read_dir(path)
            .map(|d| d.flatten().map(|e| e.path()).collect())
            .unwrap_or_default();
        files.sort();
        for f in files {
            add(&f);
        }
    } else {
        add(path);
    }
    out
}

/// What the static stage's result depends on.
fn fingerprint(b: &SceneBundle, opts: &StaticOptions) -> String {
    let st = &b.config.static_;
    let mut stamps = Vec::new();
    for rel in [
        Some(&st.cloud),
        st.cloud_gcp.as_ref(),
        Some(&st.gcp),
        st.check_points.as_ref(),
        st.check_points_world.as_ref(),
    ]
    .into_iter()
    .flatten()
    {
        stamps.extend(stamp(&b.resolve(rel)));
    }
    serde_json::to_string(&serde_json::json!({
        "roadtwin": env!("CARGO_PKG_VERSION"),
        "crs": b.config.crs,
        "origin": b.config.origin,
        "options": format!("{opts:?}"),
        "files": stamps,
    }))
    .expect("json")
}

fn cache_path(out: &Path) -> PathBuf {
    out.join("static").join("cache.json")
}

/// Keeps a computed result's cache beside the static stage's outputs (which must be written
/// first: the cloud comes back from `cloud_enu.ply`).
pub fn store(
    r: &StaticResult,
    b: &SceneBundle,
    out: &Path,
    opts: &StaticOptions,
) -> Result<(), StaticError> {
    let t = &r.registration.world_from_cloud;
    let q = t.rotation.quaternion();
    let f = &r.ground.field;
    let c = Cached {
        fingerprint: fingerprint(b, opts),
        crs: r.frame.crs.clone(),
        enu_origin_in_crs: r.frame.enu_origin_in_crs,
        scale: t.scale,
        rotation_wxyz: [q.w, q.i, q.j, q.k],
        translation: t.translation.into(),
        verified_only: r.registration.verified_only,
        gcps: r.registration.gcps.clone(),
        plane_normal: r.ground.plane.normal.into(),
        plane_d: r.ground.plane.d,
        plane_rms_m: r.ground.plane_rms_m,
        field: (f.x0, f.y0, f.cell_m, f.nx, f.ny),
        heights: f
            .heights
            .iter()
            .map(|h| h.is_finite().then_some(*h))
            .collect(),
        field_rms_m: r.ground.field_rms_m,
        ground_points: r.ground.ground_points,
        labels_from_file: r.labels_from_file,
        check_points: r.check_points.clone(),
        sfm_cameras: r.sfm_cameras.clone(),
    };
    crate::formats::atomic::write_bytes(
        &cache_path(out),
        serde_json::to_vec(&c).expect("json").as_slice(),
    )?;
    Ok(())
}

/// The cached result when its fingerprint matches and its files read back; `None` otherwise.
pub fn load(b: &SceneBundle, out: &Path, opts: &StaticOptions) -> Option<StaticResult> {
    let bytes = std::fs::read(cache_path(out)).ok()?;
    let c: Cached = serde_json::from_slice(&bytes).ok()?;
    if c.fingerprint != fingerprint(b, opts) {
        return None;
    }
    let frame = if c.crs == "local" {
        WorldFrame::local(b.config.origin).ok()?
    } else {
        WorldFrame::epsg(&c.crs, c.enu_origin_in_crs).ok()?
    };
    let cloud_enu = crate::formats::ply::read(&out.join("static").join("cloud_enu.ply")).ok()?;
    let (x0, y0, cell_m, nx, ny) = c.field;
    if c.heights.len() != nx * ny {
        return None;
    }
    Some(StaticResult {
        registration: Registration {
            world_from_cloud: Similarity3 {
                scale: c.scale,
                // As stored (a unit quaternion written with every digit).
                rotation: UnitQuaternion::new_unchecked(Quaternion::new(
                    c.rotation_wxyz[0],
                    c.rotation_wxyz[1],
                    c.rotation_wxyz[2],
                    c.rotation_wxyz[3],
                )),
                translation: Vector3::from(c.translation),
            },
            verified_only: c.verified_only,
            gcps: c.gcps,
        },
        frame,
        cloud_enu,
        labels_from_file: c.labels_from_file,
        ground: GroundModel {
            plane: Plane {
                normal: Vector3::from(c.plane_normal),
                d: c.plane_d,
            },
            plane_rms_m: c.plane_rms_m,
            field: HeightField {
                x0,
                y0,
                cell_m,
                nx,
                ny,
                heights: c
                    .heights
                    .into_iter()
                    .map(|h| h.unwrap_or(f64::NAN))
                    .collect(),
            },
            field_rms_m: c.field_rms_m,
            ground_points: c.ground_points,
        },
        check_points: c.check_points,
        sfm_cameras: c.sfm_cameras,
    })
}

/// The static stage's result: the cached one when the inputs have not changed (`true`), else
/// computed, written to `<out>/static/` and cached (`false`).
pub fn run_cached(
    b: &SceneBundle,
    out: &Path,
    opts: &StaticOptions,
) -> Result<(StaticResult, bool), StaticError> {
    if let Some(r) = load(b, out, opts) {
        return Ok((r, true));
    }
    let r = super::pipeline::run(b, opts)?;
    super::pipeline::write(&r, b, out, opts)?;
    store(&r, b, out, opts)?;
    Ok((r, false))
}
