//! `roadtwin calibrate` end to end for one scene: per camera, the GCP calibration, the video's
//! vanishing points (route 2) and the traffic heading they give, the cross-check, and the files
//! `calib/<scene>/<camera>.toml`, `<camera>.report.json` and `<camera>.overlay.png`.

use super::video::{self, VideoVpOptions, VideoVps};
use super::{
    calibrate, compare_vps, dominant_heading, overlay, world_offset_of, Calibration,
    CalibrationError, CalibrationOptions, Heading, IntrinsicsSource,
};
use crate::formats::{atomic, gcp_list, intrinsics, FormatError};
use crate::scene::SceneBundle;
use nalgebra::Vector2;
use serde_json::json;
use std::path::{Path, PathBuf};
use thiserror::Error;

/// Why a bundle's cameras cannot be calibrated.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum PipelineError {
    /// A file that cannot be read.
    #[error(transparent)]
    Format(#[from] FormatError),
    /// The calibration failed.
    #[error(transparent)]
    Calibration(#[from] CalibrationError),
    /// No camera of that name (the name, then the cameras there are).
    #[error("no camera named '{0}' in the scene (cameras: {1})")]
    NoSuchCamera(String, String),
    /// The reference image cannot be read.
    #[error("cannot read the reference image {path}: {message}")]
    Image {
        /// The image.
        path: PathBuf,
        /// Why.
        message: String,
    },
}

/// Settings of [`run`].
#[derive(Clone, Debug, PartialEq)]
pub struct PipelineOptions {
    /// The calibration from the GCPs.
    pub calibration: CalibrationOptions,
    /// Ignore the focal length of an intrinsics file and estimate it (its principal point is
    /// kept).
    pub estimate_focal: bool,
    /// Traffic heading for v1, radians counter-clockwise from east; measured from the video when
    /// absent.
    pub traffic_heading_rad: Option<f64>,
    /// Route 2 from the video (off: route 1 only, the heading must come from elsewhere).
    pub use_video: bool,
    /// Route 2 from the video.
    pub video: VideoVpOptions,
}

impl Default for PipelineOptions {
    fn default() -> Self {
        PipelineOptions {
            calibration: CalibrationOptions::default(),
            estimate_focal: false,
            traffic_heading_rad: None,
            use_video: true,
            video: VideoVpOptions::default(),
        }
    }
}

/// One camera's result.
pub struct CameraResult {
    /// The calibration.
    pub calibration: Calibration,
    /// Route 2's vanishing points, or why there are none (`None`: not run).
    pub video: Option<Result<VideoVps, String>>,
    /// Route 1 vs route 2, degrees, for v1, v2, v3.
    pub vp_agreement_deg: Option<[f64; 3]>,
    /// The reference image, for the overlay.
    pub reference_rgb: Option<image::RgbImage>,
    /// The scene's CRS, for the calibration file.
    pub crs: String,
}

fn read_rgb(path: &Path) -> Result<image::RgbImage, PipelineError> {
    image::open(path)
        .map(|i| i.to_rgb8())
        .map_err(|e| PipelineError::Image {
            path: path.to_path_buf(),
            message: e.to_string(),
        })
}

/// Calibrates the cameras of a bundle (all, or the one named).
pub fn run(
    bundle: &SceneBundle,
    only: Option<&str>,
    opts: &PipelineOptions,
) -> Result<Vec<CameraResult>, PipelineError> {
    let cfg = &bundle.config;
    let names: Vec<&str> = cfg.cameras.iter().map(|c| c.name.as_str()).collect();
    if let Some(n) = only {
        if !names.contains(&n) {
            return Err(PipelineError::NoSuchCamera(n.into(), names.join(", ")));
        }
    }
    let gcps = gcp_list::read(&bundle.resolve(&cfg.static_.gcp))?;
    // One anchor for the whole scene, so every camera's file shares the frame.
    let offset = world_offset_of(
        &gcps
            .observations
            .iter()
            .map(|o| o.point_in_world)
            .collect::<Vec<_>>(),
    );
    let mut out = Vec::new();
    for cam in cfg
        .cameras
        .iter()
        .filter(|c| only.is_none_or(|n| n == c.name))
    {
        let image_path = bundle.resolve(&cam.image);
        let given = match &cam.intrinsics {
            Some(p) => Some(intrinsics::read(&bundle.resolve(p))?),
            None => None,
        };
        // The reference image is needed for its size when no intrinsics are given; otherwise it
        // only feeds the overlay and the static segments.
        let reference = match (&given, read_rgb(&image_path)) {
            (None, Err(e)) => return Err(e),
            (_, r) => r.ok(),
        };
        let (w, h) = match (&given, &reference) {
            (Some(k), _) => (k.width_px, k.height_px),
            (None, Some(r)) => (r.width(), r.height()),
            (None, None) => unreachable!("returned above"),
        };
        let source = match (&given, opts.estimate_focal) {
            (Some(k), false) => IntrinsicsSource::Given(*k),
            (Some(k), true) => {
                if !k.distortion.is_zero() {
                    return Err(CalibrationError::Invalid(format!(
                        "camera '{}': --estimate-focal with a distorted lens: undistorting the GCPs needs the focal length",
                        cam.name
                    ))
                    .into());
                }
                IntrinsicsSource::EstimateFocal {
                    width_px: w,
                    height_px: h,
                    principal_px: Some(Vector2::new(k.cx_px, k.cy_px)),
                }
            }
            (None, _) => IntrinsicsSource::EstimateFocal {
                width_px: w,
                height_px: h,
                principal_px: None,
            },
        };
        let image_name = Path::new(&cam.image)
            .file_name()
            .map(|n| n.to_string_lossy().to_string())
            .unwrap_or_else(|| cam.image.clone());
        let obs: Vec<_> = gcps.in_image(&image_name).collect();
        let given_heading = opts.traffic_heading_rad.map(|rad| Heading {
            rad,
            source: "given (--traffic-heading-deg)".into(),
        });
        let has_given_heading = given_heading.is_some();
        let mut calibration = calibrate(
            &cam.name,
            &image_name,
            &obs,
            &offset,
            &source,
            given_heading,
            &opts.calibration,
        )?;
        let mut video_result = None;
        if opts.use_video {
            let k_ideal = calibration.camera.intrinsics;
            let ev = video::collect_evidence(
                &cam.name,
                &bundle.resolve(&cam.video),
                reference.as_ref(),
                Some(&k_ideal),
                &opts.video,
            )?;
            let pp = Vector2::new(k_ideal.cx_px, k_ideal.cy_px);
            let vv = video::vps_from_evidence(&cam.name, &ev, pp, opts.video.seed);
            if !has_given_heading {
                // The dominant direction is the one route 2 picked for v1 (the flow seen over
                // most of the video); its tracks, lifted to the ground through the GCP
                // calibration, give the heading. Without route 2, all straight tracks vote.
                if let Some(hi) = calibration.image_from_ground.try_inverse() {
                    let only = vv.as_ref().ok().map(|v| v.v1_inliers.as_slice());
                    let hs = video::track_headings(&ev, only, &hi);
                    if let Some(rad) = dominant_heading(&hs) {
                        calibration = calibration.with_heading(Heading {
                            rad,
                            source: format!(
                                "video: ground heading of the {} straight feature tracks of the dominant flow",
                                hs.len()
                            ),
                        });
                    }
                }
            }
            video_result = Some(vv.map_err(|e| e.to_string()));
        }
        let vp_agreement_deg = match &video_result {
            Some(Ok(v)) => Some(compare_vps(
                &calibration.camera.intrinsics.k(),
                &calibration.vps,
                &v.vps,
            )),
            _ => None,
        };
        out.push(CameraResult {
            calibration,
            video: video_result,
            vp_agreement_deg,
            reference_rgb: reference,
            crs: cfg.crs.clone(),
        });
    }
    Ok(out)
}

/// The JSON report of one camera.
pub fn report_json(r: &CameraResult) -> serde_json::Value {
    let c = &r.calibration;
    let s = c.summary();
    let v3 = |p: &crate::geometry::HPoint2| [p.0.x, p.0.y, p.0.z];
    let k = &c.camera.intrinsics;
    let centre = c.camera.center_in_world();
    json!({
        "camera": c.camera_name,
        "crs": r.crs,
        "world_offset": [c.world_offset.x, c.world_offset.y, c.world_offset.z],
        "focal_px": k.fx_px,
        "focal_source": c.focal_source.name(),
        "principal_point_px": [k.cx_px, k.cy_px],
        "pose_from": if c.pnp_3d { "pnp (non-coplanar GCPs, DLT start)" } else { "ground homography + LM on all GCPs" },
        "camera_centre_in_world": [centre.x + c.world_offset.x, centre.y + c.world_offset.y, centre.z + c.world_offset.z],
        "camera_height_m": c.camera_height_m,
        "ground_plane": [c.plane.a, c.plane.b, c.plane.c],
        "traffic_heading_deg": c.traffic_heading_rad.to_degrees(),
        "traffic_heading_source": c.traffic_heading_source,
        "residuals": serde_json::to_value(s).expect("plain numbers"),
        "gcps": c.gcps.iter().map(|g| json!({
            "name": g.name,
            "inlier": g.inlier,
            "px_observed": [g.px_observed.x, g.px_observed.y],
            "homography_px": g.homography_px,
            "homography_ground_cm": g.homography_ground_cm,
            "loo_ground_cm": g.loo_ground_cm,
            "camera_px": g.camera_px,
            "camera_ground_cm": g.camera_ground_cm,
        })).collect::<Vec<_>>(),
        "vanishing_points": {
            "route1_calibration": {"vp1": v3(&c.vps.vp1), "vp2": v3(&c.vps.vp2), "vp3": v3(&c.vps.vp3),
                                   "horizon": [c.vps.horizon.0.x, c.vps.horizon.0.y, c.vps.horizon.0.z]},
            "route2_video": match &r.video {
                None => json!(null),
                Some(Err(e)) => json!({"error": e}),
                Some(Ok(v)) => json!({
                    "vp1": v3(&v.vps.vp1), "vp2": v3(&v.vps.vp2), "vp3": v3(&v.vps.vp3),
                    "focal_px": v.focal_px,
                    "straight_tracks": v.straight_tracks,
                    "v1_inlier_tracks": v.v1_inlier_tracks,
                    "v1_rms_angle_deg": v.v1_rms_angle_deg,
                    "segments_used": v.segments_used,
                }),
            },
            "route_agreement_deg": r.vp_agreement_deg.map(|a| json!({"vp1": a[0], "vp2": a[1], "vp3": a[2]})),
        },
    })
}

/// Where [`write`] puts a camera's calibration TOML: `<root>/calib/<scene>/<camera>.toml`.
pub fn calibration_path(root: &Path, scene: &str, camera: &str) -> std::path::PathBuf {
    root.join("calib")
        .join(scene)
        .join(format!("{camera}.toml"))
}

/// Writes `calib/<scene>/<camera>.toml`, `.report.json` and `.overlay.png` under `root`; returns
/// a printable summary.
pub fn write(results: &[CameraResult], scene: &str, root: &Path) -> Result<String, PipelineError> {
    let dir = root.join("calib").join(scene);
    std::fs::create_dir_all(&dir).map_err(|source| FormatError::Write {
        path: dir.clone(),
        source,
    })?;
    let mut text = String::new();
    for r in results {
        let c = &r.calibration;
        let name = &c.camera_name;
        let toml = super::file::to_string(c, &r.crs);
        atomic::write_bytes(&calibration_path(root, scene, name), toml.as_bytes())?;
        let report = serde_json::to_string_pretty(&report_json(r)).expect("json");
        atomic::write_bytes(&dir.join(format!("{name}.report.json")), report.as_bytes())?;
        if let Some(img) = &r.reference_rgb {
            let o = overlay::draw(img, c);
            let mut png = Vec::new();
            o.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
                .map_err(|e| PipelineError::Image {
                    path: dir.join(format!("{name}.overlay.png")),
                    message: e.to_string(),
                })?;
            atomic::write_bytes(&dir.join(format!("{name}.overlay.png")), &png)?;
        }
        let s = c.summary();
        text += &format!(
            "{name}: focal {:.1} px ({}), camera height {:.3} m, {} of {} GCPs inliers\n  homography: {:.2} px RMS, ground {:.2} cm RMS, leave-one-out {:.2} cm RMS ({:.2} max)\n  camera model: {:.2} px RMS, ground {:.2} cm RMS\n  traffic heading {:.1} deg ({})\n",
            c.camera.intrinsics.fx_px, c.focal_source.name(), c.camera_height_m, s.inliers, s.gcp_count,
            s.homography_rms_px, s.homography_ground_rms_cm, s.loo_ground_rms_cm, s.loo_ground_max_cm,
            s.camera_rms_px, s.camera_ground_rms_cm,
            c.traffic_heading_rad.to_degrees(), c.traffic_heading_source,
        );
        match (&r.video, r.vp_agreement_deg) {
            (Some(Ok(v)), Some(a)) => {
                text += &format!(
                    "  video vanishing points: {} straight tracks ({} on v1), focal {:.1} px; route 1 vs 2: v1 {:.3} deg, v2 {:.3} deg, v3 {:.3} deg\n",
                    v.straight_tracks, v.v1_inlier_tracks, v.focal_px, a[0], a[1], a[2]
                )
            }
            (Some(Err(e)), _) => text += &format!("  video vanishing points: {e}\n"),
            _ => {}
        }
        text += &format!("  wrote {}\n", dir.join(format!("{name}.toml")).display());
    }
    Ok(text)
}
