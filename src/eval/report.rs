//! `<out>/eval/`: `report.md` (the headline table, the definitions, the plots), `report.json`
//! (every figure) and the plots' PNGs.

use super::twin::Evaluation;
use std::path::{Path, PathBuf};

/// How each figure is defined (the report's last section).
pub const DEFINITIONS: &str = "\
- **Objects.** Per camera frame, the road users the camera shows mostly (at least 50 % of the \
silhouette visible, not cut by the image border, at least 200 px) within the tracker's \
measurement range; every other road user present is an \"ignore\" object: a track on it is \
neither a hit nor a false positive (MOTChallenge's rule). With the simulator's exact masks the \
visible fraction is the masks'; otherwise each road user's box is projected into the camera and \
the part no nearer road user's box covers is its visible fraction. Hypotheses: every track's \
footprint in `tracks.csv` at that time (interpolated between its rows).
- **Matching.** Footprint centres on the ground, within the matching distance. CLEAR MOT \
(Bernardin & Stiefelhagen 2008): per frame, last frame's matches are kept while within the \
distance, the rest assigned by the Hungarian method; MOTA = 1 - (misses + false positives + \
identity switches) / objects; MOTP the mean distance of the matches. IDF1 (Ristani et al. 2016): \
the F1 score of the one-to-one assignment of truth to track identities that maximises their \
shared frames. Mostly tracked / lost: matched in at least 80 % / under 20 % of the frames. \
HOTA (Luiten et al. 2021): similarity 1 - d / matching distance; the mean over the thresholds \
0.05..0.95 of sqrt(DetA AssA), as TrackEval computes it.
- **Detection (Fig. 18).** The confusion matrix counts the matches by the truth's class (rows) \
and the track's (columns); a class's recall is its matches with the right class over its objects, \
its precision the same over the tracks of that class. Overall precision / recall ignore the class.
- **Localization error (Table 4).** For each match, the mean distance of the four bottom \
vertices of the track's footprint to the truth's, under the best cyclic correspondence of the \
corners (front and rear may be swapped), in cm; per class the mean, maximum and standard \
deviation over the matches. Against distance: the same, binned by the ground distance of the \
truth to the camera of the frame.
- **Dimensions (Table 5).** Per road user, its most-matched track's length, width and height \
against the truth's, |estimate - truth| / truth, averaged per class.
- **Speed (Chen et al. 2023).** For each whole second a road user's most-matched track covers, \
the mean of the track's per-frame speeds against the truth's path length over that second; \
RMSE, MAE (km/h) and Pearson's r over those samples.
- **Checking points (Table 3).** Each checking point's average relative error of its distances \
to the others, registered cloud against survey; the overall figure is their mean.
- **Time offset.** Added to the truth's times; when estimated, the one that minimises the mean \
distance (capped at the matching distance) of the truth to the nearest track, on a 10 ms grid \
refined by a parabola.
";

/// Writes `dir/report.md`, `report.json` and the plots; returns the files written. `cloud_xy`:
/// a subset of the static cloud on the ground (scene CRS) for the bird's-eye view.
pub fn write(
    dir: &Path,
    scene: &str,
    ev: &Evaluation,
    cloud_xy: &[[f64; 2]],
) -> Result<Vec<PathBuf>, super::plots::PlotError> {
    let mut files = super::plots::write_all(dir, ev, cloud_xy)?;
    let json = dir.join("report.json");
    crate::formats::atomic::write_bytes(
        &json,
        serde_json::to_string_pretty(&ev.accuracy)
            .expect("json")
            .as_bytes(),
    )?;
    let matches = dir.join("matches.csv");
    let mut csv = String::from("time_s,camera,truth_id,track_id,class,error_cm,distance_m\n");
    for m in &ev.accuracy.matches {
        csv.push_str(&format!(
            "{:.4},{},{},{},{},{:.2},{:.2}\n",
            m.time_s,
            m.camera,
            m.truth_id,
            m.track_id,
            m.class.name(),
            m.error_cm,
            m.distance_m
        ));
    }
    crate::formats::atomic::write_bytes(&matches, csv.as_bytes())?;
    files.push(matches);
    let images: String = files
        .iter()
        .filter_map(|f| f.file_name()?.to_str().map(str::to_string))
        .map(|f| format!("![{f}]({f})\n\n"))
        .collect();
    let md = dir.join("report.md");
    crate::formats::atomic::write_bytes(
        &md,
        format!(
            "# {scene}: the twin against its ground truth\n\n```text\n{}```\n\n## Plots\n\n{images}## Definitions\n\n{DEFINITIONS}",
            ev.accuracy.to_text()
        )
        .as_bytes(),
    )?;
    files.push(json);
    files.push(md);
    Ok(files)
}

/// Up to `max_points` of the static cloud (`<out>/static/cloud_enu.ply`, local ENU) on the
/// ground in the scene CRS, through `georegistration.json`'s ENU origin; empty when the static
/// stage's outputs are not there.
pub fn cloud_on_ground(out: &Path, max_points: usize) -> Vec<[f64; 2]> {
    let reg: Option<serde_json::Value> = std::fs::read(out.join("static/georegistration.json"))
        .ok()
        .and_then(|b| serde_json::from_slice(&b).ok());
    let Some(reg) = reg else { return Vec::new() };
    let (Some(crs), Some(origin)) = (
        reg["crs"].as_str(),
        reg["enu_origin"]["crs"].as_array().and_then(|a| {
            let v: Vec<f64> = a.iter().filter_map(|x| x.as_f64()).collect();
            (v.len() == 3).then(|| [v[0], v[1], v[2]])
        }),
    ) else {
        return Vec::new();
    };
    let frame = if crs == "local" {
        crate::static_stage::crs::WorldFrame::local(Some([
            reg["enu_origin"]["lat_deg"].as_f64().unwrap_or(0.0),
            reg["enu_origin"]["lon_deg"].as_f64().unwrap_or(0.0),
            reg["enu_origin"]["h_m"].as_f64().unwrap_or(0.0),
        ]))
    } else {
        crate::static_stage::crs::WorldFrame::epsg(crs, origin)
    };
    let (Ok(frame), Ok(cloud)) = (
        frame,
        crate::formats::ply::read(&out.join("static/cloud_enu.ply")),
    ) else {
        return Vec::new();
    };
    crate::export::budget_subset(cloud.positions.len(), max_points)
        .into_iter()
        .filter_map(|i| {
            frame
                .crs_from_enu(&nalgebra::Vector3::from(cloud.positions[i]))
                .ok()
                .map(|c| [c[0], c[1]])
        })
        .collect()
}
