//! The evaluation's plots (PNG): error histograms per class, error against distance from the
//! camera, speed over time estimated and true for the longest-matched road users, and a bird's-
//! eye view of the estimated and true trajectories over the static cloud.
//!
//! Drawn with plotters into an RGB buffer (text from the embedded DejaVu Sans) and encoded by
//! `image`; each file written whole to a temporary name and renamed.

use super::twin::Evaluation;
use crate::domain::{RoadUserClass, TrackId};
use plotters::prelude::*;
use std::path::{Path, PathBuf};

/// Why a plot cannot be drawn or written.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PlotError {
    /// Drawing failed.
    #[error("drawing {file}: {message}")]
    Draw {
        /// The plot's file.
        file: String,
        /// Why.
        message: String,
    },
    /// The file cannot be written.
    #[error(transparent)]
    Format(#[from] crate::formats::FormatError),
}

const W: u32 = 1200;
const H: u32 = 800;

fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let _ = plotters::style::register_font(
            "sans-serif",
            FontStyle::Normal,
            dejavu::sans::regular(),
        );
    });
}

/// The class colours of the recording and the glTF.
fn class_color(c: RoadUserClass) -> RGBColor {
    let [r, g, b] = crate::export::rrd::class_rgb(c);
    RGBColor(r, g, b)
}

fn save(path: &Path, buf: &[u8]) -> Result<(), PlotError> {
    let img = image::RgbImage::from_raw(W, H, buf.to_vec()).expect("buffer size");
    let mut png = Vec::new();
    img.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
        .map_err(|e| PlotError::Draw {
            file: path.display().to_string(),
            message: e.to_string(),
        })?;
    crate::formats::atomic::write_bytes(path, &png)?;
    Ok(())
}

fn draw<F>(path: &Path, f: F) -> Result<PathBuf, PlotError>
where
    F: FnOnce(
        DrawingArea<BitMapBackend<'_>, plotters::coord::Shift>,
    ) -> Result<(), Box<dyn std::error::Error + '_>>,
{
    register_font();
    let mut buf = vec![0u8; (W * H * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (W, H)).into_drawing_area();
        let err = |e: String| PlotError::Draw {
            file: path.display().to_string(),
            message: e,
        };
        root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
        f(root.clone()).map_err(|e| err(e.to_string()))?;
        root.present().map_err(|e| err(e.to_string()))?;
    }
    save(path, &buf)?;
    Ok(path.to_path_buf())
}

/// Writes every plot into `dir`; `cloud_xy`: the static cloud's points on the ground (scene
/// CRS), a subset. Returns the files written.
pub fn write_all(
    dir: &Path,
    ev: &Evaluation,
    cloud_xy: &[[f64; 2]],
) -> Result<Vec<PathBuf>, PlotError> {
    Ok(vec![
        error_histograms(&dir.join("error_histograms.png"), ev)?,
        error_vs_distance(&dir.join("error_vs_distance.png"), ev)?,
        speeds(&dir.join("speeds.png"), ev)?,
        birds_eye(&dir.join("birds_eye.png"), ev, cloud_xy)?,
    ])
}

fn error_histograms(path: &Path, ev: &Evaluation) -> Result<PathBuf, PlotError> {
    let classes: Vec<RoadUserClass> = RoadUserClass::ALL
        .into_iter()
        .filter(|c| ev.accuracy.matches.iter().any(|m| m.class == *c))
        .collect();
    draw(path, |root| {
        let n = classes.len().max(1);
        let cols = n.min(3);
        let rows = n.div_ceil(cols);
        let (title, body) = root.split_vertically(40);
        title.titled(
            "Localization error per class (mean distance of the four bottom vertices, cm)",
            ("sans-serif", 22),
        )?;
        let panels = body.split_evenly((rows, cols));
        for (c, area) in classes.iter().zip(panels.iter()) {
            let v: Vec<f64> = ev
                .accuracy
                .matches
                .iter()
                .filter(|m| m.class == *c)
                .map(|m| m.error_cm)
                .collect();
            let max = v.iter().cloned().fold(10.0, f64::max).min(1000.0);
            let width = (max / 30.0).max(1.0).ceil();
            let nb = (max / width).ceil() as usize + 1;
            let mut counts = vec![0u32; nb];
            for x in &v {
                counts[((x / width) as usize).min(nb - 1)] += 1;
            }
            let top = counts.iter().copied().max().unwrap_or(1).max(1);
            let mean = v.iter().sum::<f64>() / v.len() as f64;
            let mut chart = ChartBuilder::on(area)
                .caption(
                    format!("{} (n {}, mean {:.1} cm)", c.name(), v.len(), mean),
                    ("sans-serif", 18),
                )
                .margin(10)
                .x_label_area_size(35)
                .y_label_area_size(50)
                .build_cartesian_2d(0f64..(nb as f64 * width), 0u32..(top + top / 10 + 1))?;
            chart
                .configure_mesh()
                .x_desc("error, cm")
                .y_desc("matches")
                .x_labels(6)
                .x_label_formatter(&|v| format!("{v:.0}"))
                .label_style(("sans-serif", 13))
                .draw()?;
            let color = class_color(*c);
            chart.draw_series(counts.iter().enumerate().map(|(k, n)| {
                Rectangle::new(
                    [(k as f64 * width, 0), ((k + 1) as f64 * width, *n)],
                    color.filled(),
                )
            }))?;
        }
        Ok(())
    })
}

fn error_vs_distance(path: &Path, ev: &Evaluation) -> Result<PathBuf, PlotError> {
    let m = &ev.accuracy.matches;
    let dmax = m.iter().map(|r| r.distance_m).fold(10.0, f64::max);
    let emax = m
        .iter()
        .map(|r| r.error_cm)
        .fold(10.0, f64::max)
        .min(1000.0);
    draw(path, |root| {
        let mut chart = ChartBuilder::on(&root)
            .caption(
                "Localization error against distance from the camera (dots: matches, over 10 m drawn at 10 m; line: 10 m bin means)",
                ("sans-serif", 20),
            )
            .margin(15)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(0f64..dmax * 1.05, 0f64..emax * 1.05)?;
        chart
            .configure_mesh()
            .x_desc("distance from the camera, m")
            .y_desc("error, cm")
            .x_label_formatter(&|v| format!("{v:.0}"))
            .y_label_formatter(&|v| format!("{v:.0}"))
            .label_style(("sans-serif", 14))
            .draw()?;
        let step = (m.len() / 20_000).max(1);
        for c in RoadUserClass::ALL {
            let color = class_color(c);
            let pts: Vec<(f64, f64)> = m
                .iter()
                .step_by(step)
                .filter(|r| r.class == c)
                .map(|r| (r.distance_m, r.error_cm.min(emax)))
                .collect();
            if pts.is_empty() {
                continue;
            }
            chart
                .draw_series(
                    pts.into_iter()
                        .map(|p| Circle::new(p, 2, color.mix(0.35).filled())),
                )?
                .label(c.name())
                .legend(move |(x, y)| Circle::new((x + 10, y), 5, color.filled()));
        }
        let bins: Vec<(f64, f64)> = ev
            .accuracy
            .error_by_distance
            .iter()
            .map(|b| ((b.from_m + b.to_m) / 2.0, b.mean_cm.min(emax)))
            .collect();
        chart.draw_series(LineSeries::new(bins.clone(), BLACK.stroke_width(3)))?;
        chart.draw_series(bins.into_iter().map(|p| Circle::new(p, 5, BLACK.filled())))?;
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .label_font(("sans-serif", 15))
            .draw()?;
        Ok(())
    })
}

/// The truth's speed at `t` (km/h): its path over +-0.1 s.
fn true_speed_kmh(ev: &Evaluation, id: TrackId, t: f64) -> Option<f64> {
    ev.truth
        .path_length_m(id, t - 0.1, t + 0.1)
        .map(|l| 3.6 * l / 0.2)
}

fn speeds(path: &Path, ev: &Evaluation) -> Result<PathBuf, PlotError> {
    let mut best = ev.accuracy.best_tracks.clone();
    best.sort_by_key(|b| std::cmp::Reverse(b.2));
    best.truncate(4);
    draw(path, |root| {
        let (title, body) = root.split_vertically(40);
        title.titled(
            "Speed over time: the twin's (coloured) and the truth's (black), the longest-matched road users",
            ("sans-serif", 20),
        )?;
        let panels = body.split_evenly((2, 2));
        for ((g, h, n), area) in best.iter().zip(panels.iter()) {
            let est: Vec<(f64, f64)> = ev
                .rows
                .iter()
                .filter(|r| r.id == *h)
                .map(|r| {
                    (
                        r.time_s,
                        crate::tracking::kinematics::KMH_PER_MPS * r.speed_mps,
                    )
                })
                .collect();
            if est.is_empty() {
                continue;
            }
            let id = TrackId(*g as u32);
            let truth: Vec<(f64, f64)> = est
                .iter()
                .filter_map(|(t, _)| true_speed_kmh(ev, id, *t).map(|v| (*t, v)))
                .collect();
            let class = ev.rows.iter().find(|r| r.id == *h).map(|r| r.class);
            let (t0, t1) = (est[0].0, est[est.len() - 1].0.max(est[0].0 + 0.1));
            let vmax = est
                .iter()
                .chain(&truth)
                .map(|p| p.1)
                .fold(5.0, f64::max)
                .min(250.0);
            let mut chart = ChartBuilder::on(area)
                .caption(
                    format!(
                        "road user {g} ({}), track {h}, {n} frames matched",
                        class.map_or("?", |c| c.name())
                    ),
                    ("sans-serif", 16),
                )
                .margin(10)
                .x_label_area_size(35)
                .y_label_area_size(50)
                .build_cartesian_2d(t0..t1, 0f64..vmax * 1.1)?;
            chart
                .configure_mesh()
                .x_desc("scene time, s")
                .y_desc("speed, km/h")
                .x_labels(8)
                .x_label_formatter(&|v| format!("{v:.0}"))
                .y_label_formatter(&|v| format!("{v:.0}"))
                .label_style(("sans-serif", 13))
                .draw()?;
            chart.draw_series(LineSeries::new(truth, BLACK.stroke_width(2)))?;
            let color = class.map_or(BLUE, class_color);
            chart.draw_series(LineSeries::new(
                est.into_iter().map(|(t, v)| (t, v.min(vmax * 1.1))),
                color.stroke_width(2),
            ))?;
        }
        Ok(())
    })
}

fn birds_eye(path: &Path, ev: &Evaluation, cloud_xy: &[[f64; 2]]) -> Result<PathBuf, PlotError> {
    // The extent of the tracks and the truth they were matched to, with a margin.
    let mut pts: Vec<[f64; 2]> = ev.rows.iter().map(|r| [r.xyz[0], r.xyz[1]]).collect();
    let matched: std::collections::HashSet<u64> =
        ev.accuracy.best_tracks.iter().map(|b| b.0).collect();
    let (t0, t1) = ev.rows.iter().fold((f64::MAX, f64::MIN), |(a, b), r| {
        (a.min(r.time_s), b.max(r.time_s))
    });
    let truth_paths: Vec<Vec<(f64, f64)>> = matched
        .iter()
        .filter_map(|g| {
            let id = TrackId(*g as u32);
            let mut v = Vec::new();
            let mut t = t0;
            while t <= t1 {
                if let Some(s) = ev.truth.at(id, t) {
                    let c = s.center_xy();
                    v.push((c[0], c[1]));
                }
                t += 0.1;
            }
            (!v.is_empty()).then_some(v)
        })
        .collect();
    pts.extend(truth_paths.iter().flatten().map(|p| [p.0, p.1]));
    if pts.is_empty() {
        pts.push([0.0, 0.0]);
    }
    let (mut x0, mut x1, mut y0, mut y1) = pts.iter().fold(
        (f64::MAX, f64::MIN, f64::MAX, f64::MIN),
        |(a, b, c, d), p| (a.min(p[0]), b.max(p[0]), c.min(p[1]), d.max(p[1])),
    );
    for c in &ev.cameras_xy {
        (x0, x1, y0, y1) = (x0.min(c[0]), x1.max(c[0]), y0.min(c[1]), y1.max(c[1]));
    }
    // Equal scales on both axes.
    let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
    let plot_aspect = (W as f64 - 80.0) / (H as f64 - 100.0);
    let half_w = ((x1 - x0) / 2.0).max((y1 - y0) / 2.0 * plot_aspect) * 1.05 + 5.0;
    let half_h = half_w / plot_aspect;
    draw(path, |root| {
        let mut chart = ChartBuilder::on(&root)
            .caption(
                "Bird's-eye view: the twin's trajectories (coloured by class) and the truth's (black) over the static cloud",
                ("sans-serif", 19),
            )
            .margin(15)
            .x_label_area_size(40)
            .y_label_area_size(70)
            .build_cartesian_2d((cx - half_w)..(cx + half_w), (cy - half_h)..(cy + half_h))?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc("easting (scene CRS), m")
            .y_desc("northing, m")
            .x_label_formatter(&|v| format!("{v:.0}"))
            .y_label_formatter(&|v| format!("{v:.0}"))
            .label_style(("sans-serif", 13))
            .draw()?;
        chart.draw_series(
            cloud_xy
                .iter()
                .filter(|p| (p[0] - cx).abs() < half_w && (p[1] - cy).abs() < half_h)
                .map(|p| Pixel::new((p[0], p[1]), RGBColor(200, 200, 200))),
        )?;
        for path in &truth_paths {
            chart.draw_series(LineSeries::new(path.clone(), BLACK.stroke_width(1)))?;
        }
        let mut by_id: std::collections::BTreeMap<u64, Vec<(f64, f64)>> = Default::default();
        let mut class_of = std::collections::HashMap::new();
        for r in &ev.rows {
            by_id.entry(r.id).or_default().push((r.xyz[0], r.xyz[1]));
            class_of.insert(r.id, r.class);
        }
        for (id, path) in by_id {
            let color = class_color(class_of[&id]);
            chart.draw_series(LineSeries::new(path, color.stroke_width(2)))?;
        }
        for (k, c) in ev.cameras_xy.iter().enumerate() {
            chart.draw_series(std::iter::once(TriangleMarker::new(
                (c[0], c[1]),
                9,
                RED.filled(),
            )))?;
            chart.draw_series(std::iter::once(Text::new(
                format!("camera {}", k + 1),
                (c[0], c[1]),
                ("sans-serif", 15),
            )))?;
        }
        Ok(())
    })
}
