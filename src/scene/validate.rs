//! `roadtwin validate`: checks a whole bundle before any stage runs on it (files exist and parse,
//! GCP names are consistent, every camera has >= 4 GCP observations, image sizes agree) and
//! summarises it.

use super::SceneBundle;
use crate::formats::{coco, gcp_list, gt_tracks, intrinsics, ply, points_csv, video};
use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;
use std::path::Path;

/// Minimum GCP observations per camera for a ground homography (4 points, 8 equations, 8 DOF).
pub const MIN_GCP_PER_CAMERA: usize = 4;

/// How serious a finding is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Severity {
    /// The bundle can be used, but something looks wrong.
    Warning,
    /// The bundle cannot be used as it is.
    Error,
}

/// One problem found.
#[derive(Clone, Debug, PartialEq)]
pub struct Finding {
    /// How bad it is.
    pub severity: Severity,
    /// What is wrong, naming the file and the value.
    pub message: String,
}

/// The result of validating a bundle.
#[derive(Clone, Debug, Default)]
pub struct ValidationReport {
    /// Everything found, in the order checked.
    pub findings: Vec<Finding>,
    /// Human summary lines (one per part of the bundle).
    pub summary: Vec<String>,
}

impl ValidationReport {
    /// Findings that are errors.
    pub fn errors(&self) -> usize {
        self.findings
            .iter()
            .filter(|f| f.severity == Severity::Error)
            .count()
    }
    /// Findings that are warnings.
    pub fn warnings(&self) -> usize {
        self.findings
            .iter()
            .filter(|f| f.severity == Severity::Warning)
            .count()
    }
    fn error(&mut self, m: impl Into<String>) {
        self.findings.push(Finding {
            severity: Severity::Error,
            message: m.into(),
        });
    }
    fn warn(&mut self, m: impl Into<String>) {
        self.findings.push(Finding {
            severity: Severity::Warning,
            message: m.into(),
        });
    }
    /// The report as a person reads it.
    pub fn to_text(&self) -> String {
        let mut s = String::new();
        for l in &self.summary {
            let _ = writeln!(s, "  {l}");
        }
        for f in &self.findings {
            let tag = match f.severity {
                Severity::Error => "error",
                Severity::Warning => "warning",
            };
            let _ = writeln!(s, "{tag}: {}", f.message);
        }
        let _ = writeln!(
            s,
            "{} error(s), {} warning(s)",
            self.errors(),
            self.warnings()
        );
        s
    }
}

fn check_cloud(b: &SceneBundle, r: &mut ValidationReport) {
    let path = b.resolve(&b.config.static_.cloud);
    if path.is_dir() {
        let has = |stem: &str| {
            ["txt", "bin"]
                .iter()
                .any(|e| path.join(format!("{stem}.{e}")).exists())
        };
        let missing: Vec<_> = ["cameras", "images", "points3D"]
            .into_iter()
            .filter(|s| !has(s))
            .collect();
        if missing.is_empty() {
            r.summary
                .push(format!("cloud: COLMAP model {}", path.display()));
        } else {
            r.error(format!(
                "COLMAP model folder lacks {} (.txt or .bin): {}",
                missing.join(", "),
                path.display()
            ));
        }
        return;
    }
    if !path.exists() {
        r.error(format!("cloud file does not exist: {}", path.display()));
        return;
    }
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    match ext.as_str() {
        "ply" => match ply::read_header(&path) {
            Ok(h) => r.summary.push(format!(
                "cloud: {} points, PLY {} ({}), {}",
                h.vertex_count,
                h.format,
                h.vertex_properties.join(" "),
                path.display()
            )),
            Err(e) => r.error(e.to_string()),
        },
        "las" | "laz" => {
            // The signature alone: a LAS file may be gigabytes.
            let sig = std::fs::File::open(&path).and_then(|mut f| {
                let mut magic = [0u8; 4];
                match std::io::Read::read_exact(&mut f, &mut magic) {
                    Ok(()) => Ok(&magic == b"LASF"),
                    Err(e) if e.kind() == std::io::ErrorKind::UnexpectedEof => Ok(false),
                    Err(e) => Err(e),
                }
            });
            match sig {
                Ok(true) => {
                    r.summary
                        .push(format!("cloud: {} {}", ext.to_uppercase(), path.display()))
                }
                Ok(false) => r.error(format!(
                    "not a LAS/LAZ file (no 'LASF' signature): {}",
                    path.display()
                )),
                Err(e) => r.error(format!("cannot read {}: {e}", path.display())),
            }
        }
        _ => r.error(format!(
            "cloud '{}' is neither .ply, .las, .laz nor a COLMAP model folder",
            path.display()
        )),
    }
}

/// Validates the bundle; never stops at the first problem.
pub fn validate(b: &SceneBundle) -> ValidationReport {
    let mut r = ValidationReport::default();
    let c = &b.config;
    r.summary.push(format!(
        "scene '{}' in {} ({})",
        c.name,
        c.crs,
        b.dir.display()
    ));
    check_cloud(b, &mut r);

    // GCPs.
    let gcp_path = b.resolve(&c.static_.gcp);
    let gcps = match gcp_list::read(&gcp_path) {
        Ok(g) => Some(g),
        Err(e) => {
            r.error(e.to_string());
            None
        }
    };
    let mut world_by_name: BTreeMap<String, [f64; 3]> = BTreeMap::new();
    if let Some(g) = &gcps {
        if g.crs != c.crs {
            r.warn(format!(
                "gcp_list CRS header '{}' differs from the scene's crs '{}'; the scene's is used (in {})",
                g.crs,
                c.crs,
                gcp_path.display()
            ));
        }
        for o in &g.observations {
            let Some(name) = &o.gcp_name else { continue };
            match world_by_name.get(name) {
                None => {
                    world_by_name.insert(name.clone(), o.point_in_world);
                }
                Some(w) => {
                    let d = ((w[0] - o.point_in_world[0]).powi(2)
                        + (w[1] - o.point_in_world[1]).powi(2)
                        + (w[2] - o.point_in_world[2]).powi(2))
                    .sqrt();
                    if d > 1e-3 {
                        r.error(format!(
                            "GCP '{name}' has two world positions {d:.3} m apart in {}",
                            gcp_path.display()
                        ));
                    }
                }
            }
        }
        let images: BTreeSet<&str> = g
            .observations
            .iter()
            .map(|o| o.image_name.as_str())
            .collect();
        let camera_images: BTreeSet<String> = c
            .cameras
            .iter()
            .filter_map(|cam| {
                Path::new(&cam.image)
                    .file_name()
                    .map(|n| n.to_string_lossy().into_owned())
            })
            .collect();
        let others = images
            .iter()
            .filter(|i| !camera_images.contains(**i))
            .count();
        r.summary.push(format!(
            "gcp: {} observations of {} named GCPs in {} image(s), {others} of them not a camera's (survey images)",
            g.observations.len(),
            world_by_name.len(),
            images.len()
        ));
    }
    let check_names = |r: &mut ValidationReport,
                       key: &str,
                       rel: &Option<String>|
     -> Option<Vec<crate::domain::NamedPoint>> {
        let rel = rel.as_ref()?;
        let p = b.resolve(rel);
        match points_csv::read(&p) {
            Ok(pts) => Some(pts),
            Err(e) => {
                r.error(format!("{key}: {e}"));
                None
            }
        }
    };
    if let Some(picks) = check_names(&mut r, "cloud_gcp", &c.static_.cloud_gcp) {
        let unknown: Vec<&str> = picks
            .iter()
            .map(|p| p.name.as_str())
            .filter(|n| !world_by_name.contains_key(*n))
            .collect();
        if gcps.is_some() && !unknown.is_empty() {
            r.error(format!(
                "cloud_gcp names {} that gcp_list.txt does not have",
                unknown.join(", ")
            ));
        }
        let matched = picks.len() - unknown.len();
        if matched < 3 {
            r.error(format!(
                "only {matched} cloud GCP pick(s) match gcp_list.txt; a similarity needs >= 3"
            ));
        }
        r.summary.push(format!(
            "cloud_gcp: {} picks, {matched} matched to world GCPs",
            picks.len()
        ));
    } else if c.static_.cloud_gcp.is_none() {
        r.summary
            .push("cloud_gcp: none (the cloud is taken to be in the scene's CRS)".into());
    }
    let chk = check_names(&mut r, "check_points", &c.static_.check_points);
    let chk_w = check_names(&mut r, "check_points_world", &c.static_.check_points_world);
    if let Some(chk) = &chk {
        let world_names: BTreeSet<String> = chk_w
            .iter()
            .flatten()
            .map(|p| p.name.clone())
            .chain(world_by_name.keys().cloned())
            .collect();
        let missing: Vec<&str> = chk
            .iter()
            .map(|p| p.name.as_str())
            .filter(|n| !world_names.contains(*n))
            .collect();
        if !missing.is_empty() {
            r.warn(format!("checking points {} have no true world coordinates (check_points_world or gcp_list)", missing.join(", ")));
        }
        r.summary.push(format!("check_points: {}", chk.len()));
    }

    // Cameras.
    for cam in &c.cameras {
        let img_path = b.resolve(&cam.image);
        let img_size = match image::image_dimensions(&img_path) {
            Ok(s) => Some(s),
            Err(e) => {
                r.error(format!(
                    "camera {}: cannot read image {}: {e}",
                    cam.name,
                    img_path.display()
                ));
                None
            }
        };
        let vid_path = b.resolve(&cam.video);
        let vid = match video::VideoSource::open(&vid_path) {
            Ok(v) => Some(v.info),
            Err(e) => {
                r.error(format!("camera {}: {e}", cam.name));
                None
            }
        };
        if let (Some((w, h)), Some(v)) = (img_size, &vid) {
            if (v.width_px, v.height_px) != (w, h) {
                r.error(format!(
                    "camera {}: video is {}x{} but the image is {w}x{h}",
                    cam.name, v.width_px, v.height_px
                ));
            }
        }
        let fps = match (cam.fps, &vid) {
            (_, Some(v)) if v.fps > 0.0 => Some(v.fps),
            (Some(f), _) => Some(f),
            (None, Some(_)) => {
                r.error(format!(
                    "camera {}: the video does not state its frame rate; set fps in scene.toml",
                    cam.name
                ));
                None
            }
            (None, None) => None,
        };
        if let Some(ip) = &cam.intrinsics {
            match intrinsics::read(&b.resolve(ip)) {
                Ok(k) => {
                    if let Some((w, h)) = img_size {
                        if (k.width_px, k.height_px) != (w, h) {
                            r.error(format!(
                                "camera {}: intrinsics are for {}x{} but the image is {w}x{h}",
                                cam.name, k.width_px, k.height_px
                            ));
                        }
                    }
                }
                Err(e) => r.error(format!("camera {}: {e}", cam.name)),
            }
        }
        let image_name = Path::new(&cam.image)
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let mut n_obs = 0;
        if let Some(g) = &gcps {
            for o in g.in_image(&image_name) {
                n_obs += 1;
                if let Some((w, h)) = img_size {
                    let [u, v] = o.px_in_image;
                    if u < -0.5 || v < -0.5 || u > w as f64 - 0.5 || v > h as f64 - 0.5 {
                        r.warn(format!(
                            "camera {}: GCP {} at pixel ({u}, {v}) is outside the {w}x{h} image",
                            cam.name,
                            o.gcp_name.as_deref().unwrap_or("?")
                        ));
                    }
                }
            }
            if n_obs < MIN_GCP_PER_CAMERA {
                r.error(format!(
                    "camera {}: {n_obs} GCP observation(s) of image '{image_name}' in gcp_list.txt; a ground homography needs >= {MIN_GCP_PER_CAMERA}",
                    cam.name
                ));
            }
        }
        let mut masks_note = String::new();
        if let Some(mp) = &cam.masks {
            let path = b.resolve(mp);
            match coco::read(&path) {
                Ok(anns) => {
                    let frames: BTreeSet<u32> = anns.iter().map(|a| a.frame.0).collect();
                    let tracks: BTreeSet<u32> = anns
                        .iter()
                        .filter_map(|a| a.track_id.map(|t| t.0))
                        .collect();
                    if let Some((w, h)) = img_size {
                        if let Some(a) = anns.iter().find(|a| matches!(&a.segmentation, coco::Segmentation::Rle(rle) if (rle.width, rle.height) != (w, h))) {
                            if let coco::Segmentation::Rle(rle) = &a.segmentation {
                                r.error(format!("camera {}: mask of frame {} is {}x{} but the image is {w}x{h} (in {})", cam.name, a.frame, rle.width, rle.height, path.display()));
                            }
                        }
                    }
                    if let (Some(v), Some(&last)) = (&vid, frames.iter().next_back()) {
                        if v.frame_count > 0 && last as u64 >= v.frame_count {
                            r.error(format!("camera {}: masks name frame {last} but the video has {} frames (in {})", cam.name, v.frame_count, path.display()));
                        }
                    }
                    let unknown = anns.iter().filter(|a| a.class().is_none()).count();
                    if unknown > 0 {
                        r.warn(format!("camera {}: {unknown} mask(s) have COCO categories that are not road users; they are ignored", cam.name));
                    }
                    masks_note = format!(
                        ", masks: {} instances in {} frames, {} track ids",
                        anns.len(),
                        frames.len(),
                        tracks.len()
                    );
                }
                Err(e) => r.error(format!("camera {}: {e}", cam.name)),
            }
        }
        let size = img_size
            .map(|(w, h)| format!("{w}x{h}"))
            .unwrap_or_else(|| "?".into());
        let frames = vid
            .as_ref()
            .map(|v| v.frame_count.to_string())
            .unwrap_or_else(|| "?".into());
        let fps_s = fps.map(|f| format!("{f}")).unwrap_or_else(|| "?".into());
        r.summary.push(format!(
            "camera {}: {size}, {frames} frames at {fps_s} fps from t = {} s, {n_obs} GCP observations{masks_note}",
            cam.name, cam.start_s
        ));
    }

    // Ground truth.
    if let Some(t) = c.ground_truth.as_ref().and_then(|g| g.tracks.as_ref()) {
        match gt_tracks::read(&b.resolve(t)) {
            Ok(rows) => {
                let ids: BTreeSet<u32> = rows.iter().map(|r| r.id.0).collect();
                let (t0, t1) = rows
                    .iter()
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), r| {
                        (a.min(r.time_s), b.max(r.time_s))
                    });
                let mut by_class: BTreeMap<&str, BTreeSet<u32>> = BTreeMap::new();
                for row in &rows {
                    by_class
                        .entry(row.class.name())
                        .or_default()
                        .insert(row.id.0);
                }
                let classes: Vec<String> = by_class
                    .iter()
                    .map(|(c, s)| format!("{} {c}", s.len()))
                    .collect();
                r.summary.push(if rows.is_empty() {
                    "ground truth: empty".into()
                } else {
                    format!(
                        "ground truth: {} rows, {} road users ({}), t = {t0:.2}..{t1:.2} s",
                        rows.len(),
                        ids.len(),
                        classes.join(", ")
                    )
                });
            }
            Err(e) => r.error(e.to_string()),
        }
    }
    r
}
