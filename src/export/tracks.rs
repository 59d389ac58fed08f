//! Trajectory tables: `tracks.csv` (one row per road user per camera frame; the column names
//! are a contract that `roadtwin eval` and outside tools read), `tracks_summary.csv` (one row
//! per road user) and `tracks.geojson` (one WGS 84 LineString per road user, for GIS).
//!
//! `tracks.csv` is written as tracks end, so a long video's table grows as it runs and the
//! tracker never holds finished tracks: rows are grouped by road user (in the order they
//! ended), and within one by time. Sort by `time_s` for a per-frame view.

use super::{footprint_ccw_from_front_left, ExportError, SceneInfo};
use crate::formats::atomic::AtomicFile;
use crate::formats::FormatError;
use crate::tracking::kinematics::Trajectory;
use std::io::Write;
use std::path::{Path, PathBuf};

/// `tracks.csv`'s columns, in order (defined with the reader).
pub use crate::formats::tracks_csv::COLUMNS as TRACKS_COLUMNS;

/// `tracks_summary.csv`'s columns, in order.
pub const SUMMARY_COLUMNS: [&str; 13] = [
    "id",
    "class",
    "first_time_s",
    "last_time_s",
    "length_m",
    "width_m",
    "height_m",
    "mean_speed_mps",
    "max_speed_mps",
    "path_length_m",
    "points",
    "measured_points",
    "cameras",
];

fn werr(path: &Path, e: impl std::fmt::Display) -> ExportError {
    ExportError::Write {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

/// `tracks.csv`, written as tracks end.
pub struct TracksWriter {
    path: PathBuf,
    csv: csv::Writer<AtomicFile>,
    /// Rows written so far.
    pub rows: u64,
}

impl TracksWriter {
    /// Starts `tracks.csv` at `path` (a temporary file until [`TracksWriter::commit`]).
    pub fn create(path: &Path) -> Result<TracksWriter, ExportError> {
        let file = AtomicFile::create(path)?;
        let mut csv = csv::Writer::from_writer(file);
        csv.write_record(TRACKS_COLUMNS)
            .map_err(|e| werr(path, e))?;
        Ok(TracksWriter {
            path: path.to_path_buf(),
            csv,
            rows: 0,
        })
    }

    /// Every point of one road user's trajectory.
    pub fn write(&mut self, t: &Trajectory, scene: &SceneInfo) -> Result<(), ExportError> {
        let [l, w, h] = t.size_m;
        let f6 = |v: f64| format!("{v:.6}");
        let f3 = |v: f64| format!("{v:.3}");
        for p in &t.points {
            let corners = footprint_ccw_from_front_left(p.center_xy, p.heading_rad, l, w);
            let g = scene
                .frame
                .geodetic_from_crs([p.center_xy.x, p.center_xy.y, p.z])?;
            let camera = scene
                .camera_names
                .get(p.camera)
                .map(String::as_str)
                .unwrap_or("?");
            let mut rec: Vec<String> = vec![
                f6(p.time_s),
                p.frame.to_string(),
                camera.to_string(),
                t.id.0.to_string(),
                t.class.name().to_string(),
                f3(p.center_xy.x),
                f3(p.center_xy.y),
                f3(p.z),
                f6(p.heading_rad),
                f3(l),
                f3(w),
                f3(h),
                f3(p.speed_mps),
                f3(p.accel_mps2),
            ];
            for c in corners {
                rec.push(f3(c.x));
                rec.push(f3(c.y));
            }
            rec.push(format!("{:.8}", g.lat_deg));
            rec.push(format!("{:.8}", g.lon_deg));
            rec.push(if p.interpolated { "1" } else { "0" }.to_string());
            self.csv
                .write_record(&rec)
                .map_err(|e| werr(&self.path, e))?;
            self.rows += 1;
        }
        Ok(())
    }

    /// Flushes and renames the table into place.
    pub fn commit(self) -> Result<(), ExportError> {
        let path = self.path.clone();
        let file = self.csv.into_inner().map_err(|e| werr(&path, e.error()))?;
        file.commit()?;
        Ok(())
    }
}

/// One road user's summary.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct TrackSummary {
    /// The road user's identity.
    pub id: u32,
    /// Its class.
    pub class: String,
    /// First time seen, scene clock, s.
    pub first_time_s: f64,
    /// Last time seen, s.
    pub last_time_s: f64,
    /// Length, m.
    pub length_m: f64,
    /// Width, m.
    pub width_m: f64,
    /// Height, m.
    pub height_m: f64,
    /// Path length over duration, m/s.
    pub mean_speed_mps: f64,
    /// Largest speed, m/s.
    pub max_speed_mps: f64,
    /// Length of its path on the ground, m.
    pub path_length_m: f64,
    /// Trajectory points.
    pub points: usize,
    /// ... of them measured (not bridged by the motion model).
    pub measured_points: usize,
    /// The cameras that saw it.
    pub cameras: Vec<String>,
}

/// The summary of a trajectory (mean speed: path length over duration, which a plain mean of
/// per-frame speeds would overstate for a road user whose speed estimate is noisy at rest).
pub fn summary(t: &Trajectory, camera_names: &[String]) -> TrackSummary {
    let first = t.points.first().map_or(0.0, |p| p.time_s);
    let last = t.points.last().map_or(0.0, |p| p.time_s);
    let path = t.path_length_m();
    let duration = last - first;
    TrackSummary {
        id: t.id.0,
        class: t.class.name().to_string(),
        first_time_s: first,
        last_time_s: last,
        length_m: t.size_m[0],
        width_m: t.size_m[1],
        height_m: t.size_m[2],
        mean_speed_mps: if duration > 0.0 { path / duration } else { 0.0 },
        max_speed_mps: t.points.iter().map(|p| p.speed_mps).fold(0.0, f64::max),
        path_length_m: path,
        points: t.points.len(),
        measured_points: t.points.iter().filter(|p| !p.interpolated).count(),
        cameras: t
            .cameras
            .iter()
            .map(|&c| {
                camera_names
                    .get(c)
                    .cloned()
                    .unwrap_or_else(|| c.to_string())
            })
            .collect(),
    }
}

/// Writes `tracks_summary.csv` (cameras joined by `;`).
pub fn write_summary(path: &Path, rows: &[TrackSummary]) -> Result<(), ExportError> {
    let file = AtomicFile::create(path)?;
    let mut csv = csv::Writer::from_writer(file);
    let e = |x: csv::Error| werr(path, x);
    csv.write_record(SUMMARY_COLUMNS).map_err(e)?;
    for r in rows {
        csv.write_record([
            r.id.to_string(),
            r.class.clone(),
            format!("{:.6}", r.first_time_s),
            format!("{:.6}", r.last_time_s),
            format!("{:.3}", r.length_m),
            format!("{:.3}", r.width_m),
            format!("{:.3}", r.height_m),
            format!("{:.3}", r.mean_speed_mps),
            format!("{:.3}", r.max_speed_mps),
            format!("{:.3}", r.path_length_m),
            r.points.to_string(),
            r.measured_points.to_string(),
            r.cameras.join(";"),
        ])
        .map_err(e)?;
    }
    let file = csv.into_inner().map_err(|x| werr(path, x.error()))?;
    file.commit()?;
    Ok(())
}

/// `tracks.geojson`: a FeatureCollection with one LineString per road user in WGS 84
/// (longitude, latitude, as RFC 7946 requires), its properties those of the summary and the
/// vertices' times (`times_s`, one per vertex). Vertices are thinned to one per
/// `min_spacing_m` of travel (the first and last kept).
pub fn write_geojson(
    path: &Path,
    trajectories: &[Trajectory],
    scene: &SceneInfo,
    min_spacing_m: f64,
) -> Result<(), ExportError> {
    let mut features = Vec::with_capacity(trajectories.len());
    for t in trajectories {
        let mut coords = Vec::new();
        let mut times = Vec::new();
        let mut last: Option<nalgebra::Vector2<f64>> = None;
        for (k, p) in t.points.iter().enumerate() {
            let keep = k + 1 == t.points.len()
                || last.is_none_or(|q| (p.center_xy - q).norm() >= min_spacing_m);
            if !keep {
                continue;
            }
            last = Some(p.center_xy);
            let g = scene
                .frame
                .geodetic_from_crs([p.center_xy.x, p.center_xy.y, p.z])?;
            coords.push(serde_json::json!([
                (g.lon_deg * 1e8).round() / 1e8,
                (g.lat_deg * 1e8).round() / 1e8,
                (p.z * 1e3).round() / 1e3
            ]));
            times.push((p.time_s * 1e3).round() / 1e3);
        }
        if coords.len() < 2 {
            continue;
        }
        let s = summary(t, scene.camera_names);
        let mut props = serde_json::to_value(&s).expect("summary serialises");
        props["times_s"] = serde_json::json!(times);
        features.push(serde_json::json!({
            "type": "Feature",
            "id": t.id.0,
            "geometry": {"type": "LineString", "coordinates": coords},
            "properties": props,
        }));
    }
    let doc = serde_json::json!({
        "type": "FeatureCollection",
        "name": scene.name,
        "features": features,
    });
    let mut file = AtomicFile::create(path)?;
    serde_json::to_writer(&mut file, &doc).map_err(|e| werr(path, e))?;
    file.write_all(b"\n").map_err(|source| FormatError::Write {
        path: path.to_path_buf(),
        source,
    })?;
    file.commit()?;
    Ok(())
}
