//! Route 2: the three vanishing points from the video alone (Dubska et al. 2014; Lu & Dai 2023,
//! Fig. 5), with no per-scene tuning.
//!
//! - Moving road users are what a MOG2 background model (shadows suppressed) marks foreground.
//! - v1: KLT feature tracks on them; a track that stays straight (RMS deviation from its line
//!   under 0.5 % of its length) is a line through the vanishing point of its motion; RANSAC over
//!   those lines keeps the dominant direction (turning and crossing traffic are outliers).
//! - v2 and v3: line segments (OpenCV's LSD) on the moving road users and, for v3 only, on the
//!   reference image (poles, posts). With `v1` fixed and square pixels about a known principal
//!   point, the remaining unknowns are the focal length and one rotation about `d1`; the
//!   orthogonal triplet that the most segment length supports is kept
//!   ([`crate::geometry::vanishing::search_orthogonal_triplet`]).
//!
//! Every threshold is relative (angles, fractions of a track's length or of the image width), so
//! the same settings serve any scene. Pixels are undistorted before lines are formed when the
//! lens distortion is known.

use super::{CalibrationError, VanishingPoints};
use crate::formats::video::VideoSource;
use crate::geometry::vanishing::{
    canonical, ransac_vp_grouped, search_orthogonal_triplet, LineEvidence, TripletEvidence,
    VpRansacOptions,
};
use crate::geometry::{HLine2, Intrinsics};
use nalgebra::Vector2;
use opencv::core::{self as cv, Mat, Point2f, Scalar, Size, TermCriteria, Vec4f, Vector};
use opencv::prelude::*;
use opencv::{imgproc, video};
use std::path::Path;

/// Settings of [`collect_evidence`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VideoVpOptions {
    /// Frames are processed at this width (aspect kept); the result is in full-size pixels.
    pub processing_width_px: u32,
    /// At most this many frames are read.
    pub max_frames: usize,
    /// Line segments are collected on every n-th frame.
    pub segment_every: usize,
    /// Seed of the RANSAC samples.
    pub seed: u64,
}

impl Default for VideoVpOptions {
    fn default() -> Self {
        VideoVpOptions {
            processing_width_px: 960,
            max_frames: 900,
            segment_every: 3,
            seed: 0,
        }
    }
}

/// What the video shows about the scene's directions, in full-size ideal pixels.
#[derive(Clone, Debug, Default)]
pub struct VideoEvidence {
    /// Straight feature tracks: the line fitted to each, its first and last point, and the
    /// index of the frame in its middle.
    pub tracks: Vec<(LineEvidence, Vector2<f64>, Vector2<f64>, usize)>,
    /// Line segments on moving road users (LSD on foreground).
    pub moving_segments: Vec<LineEvidence>,
    /// Line segments of the static scene (lane markings, kerbs).
    pub static_segments: Vec<LineEvidence>,
    /// Frames read.
    pub frames_read: usize,
    /// The video's width, pixels.
    pub width_px: u32,
    /// The video's height, pixels.
    pub height_px: u32,
}

/// Route 2's result.
#[derive(Clone, Debug, PartialEq)]
pub struct VideoVps {
    /// The three vanishing points and the horizon.
    pub vps: VanishingPoints,
    /// The focal length the vanishing points give, pixels.
    pub focal_px: f64,
    /// Straight feature tracks found.
    pub straight_tracks: usize,
    /// ... of them through v1.
    pub v1_inlier_tracks: usize,
    /// RMS angle of v1's tracks from it, degrees.
    pub v1_rms_angle_deg: f64,
    /// Line segments that voted for v2.
    pub segments_used: usize,
    /// Which tracks support v1 (indices into [`VideoEvidence::tracks`]).
    pub v1_inliers: Vec<bool>,
}

fn cv_err(camera: &str, e: impl std::fmt::Display) -> CalibrationError {
    CalibrationError::Video {
        camera: camera.into(),
        message: e.to_string(),
    }
}

fn lsd_segments(gray: &Mat, min_len: f64) -> opencv::Result<Vec<(Vector2<f64>, Vector2<f64>)>> {
    let mut lsd = imgproc::create_line_segment_detector_def()?;
    let mut lines = Vector::<Vec4f>::new();
    lsd.detect(
        gray,
        &mut lines,
        &mut cv::no_array(),
        &mut cv::no_array(),
        &mut cv::no_array(),
    )?;
    Ok(lines
        .iter()
        .map(|l| {
            (
                Vector2::new(l[0] as f64, l[1] as f64),
                Vector2::new(l[2] as f64, l[3] as f64),
            )
        })
        .filter(|(a, b)| (a - b).norm() >= min_len)
        .collect())
}

/// Straight-track test and line fit (principal axis of the points).
fn track_line(points: &[Vector2<f64>]) -> Option<LineEvidence> {
    let n = points.len() as f64;
    let c = points.iter().sum::<Vector2<f64>>() / n;
    let mut m = nalgebra::Matrix2::<f64>::zeros();
    for p in points {
        let d = p - c;
        m += d * d.transpose();
    }
    let e = nalgebra::SymmetricEigen::new(m);
    let (i_max, i_min) = if e.eigenvalues[0] > e.eigenvalues[1] {
        (0, 1)
    } else {
        (1, 0)
    };
    let dir = e.eigenvectors.column(i_max).into_owned();
    let along: Vec<f64> = points.iter().map(|p| (p - c).dot(&dir)).collect();
    let len = along.iter().cloned().fold(f64::MIN, f64::max)
        - along.iter().cloned().fold(f64::MAX, f64::min);
    let rms_off = (e.eigenvalues[i_min].max(0.0) / n).sqrt();
    (len > 0.0 && rms_off <= 0.005 * len).then_some(LineEvidence {
        mid_px: c,
        dir,
        length_px: len,
    })
}

/// Reads the video and the reference image and collects tracks and segments.
pub fn collect_evidence(
    camera: &str,
    video_path: &Path,
    reference: Option<&image::RgbImage>,
    intrinsics: Option<&Intrinsics>,
    opts: &VideoVpOptions,
) -> Result<VideoEvidence, CalibrationError> {
    let err = |e: opencv::Error| cv_err(camera, e);
    let mut src = VideoSource::open(video_path).map_err(|e| cv_err(camera, e))?;
    let (w, h) = (src.info.width_px, src.info.height_px);
    let s = (opts.processing_width_px.min(w) as f64) / w as f64;
    let (pw, ph) = ((w as f64 * s).round() as i32, (h as f64 * s).round() as i32);
    // Full-size ideal pixel of a processing-scale pixel.
    let to_full = |x: f64, y: f64| -> Vector2<f64> {
        let p = Vector2::new((x + 0.5) / s - 0.5, (y + 0.5) / s - 0.5);
        match intrinsics {
            Some(k) if !k.distortion.is_zero() => k.ideal_from_px(p).unwrap_or(p),
            _ => p,
        }
    };
    let segment = |a: Vector2<f64>, b: Vector2<f64>| {
        LineEvidence::from_segment(to_full(a.x, a.y), to_full(b.x, b.y))
    };
    let min_seg = 0.012 * pw as f64;
    let mut ev = VideoEvidence {
        width_px: w,
        height_px: h,
        ..Default::default()
    };
    // Packed 8-bit colour (BGR from the video, RGB from the reference image) to processing-size
    // grey.
    let to_gray = |px: &[u8], fw: u32, fh: u32, code: i32| -> opencv::Result<Mat> {
        let m = Mat::new_rows_cols_with_data(fh as i32, (fw * 3) as i32, px)?;
        let m = m.reshape(3, fh as i32)?;
        let mut g = Mat::default();
        imgproc::cvt_color(&m, &mut g, code, 0)?;
        let mut r = Mat::default();
        imgproc::resize(&g, &mut r, Size::new(pw, ph), 0.0, 0.0, imgproc::INTER_AREA)?;
        Ok(r)
    };
    if let Some(r) = reference {
        let g = to_gray(r.as_raw(), r.width(), r.height(), imgproc::COLOR_RGB2GRAY).map_err(err)?;
        for (a, b) in lsd_segments(&g, 2.0 * min_seg).map_err(err)? {
            ev.static_segments.extend(segment(a, b));
        }
    }
    let mut mog = video::create_background_subtractor_mog2(500, 16.0, true).map_err(err)?;
    let kernel = imgproc::get_structuring_element(
        imgproc::MORPH_ELLIPSE,
        Size::new(5, 5),
        cv::Point::new(-1, -1),
    )
    .map_err(err)?;
    let mut prev: Option<Mat> = None;
    // Each track: its first frame and its points.
    let mut active: Vec<(usize, Vec<Vector2<f64>>)> = Vec::new();
    let mut finished: Vec<(usize, Vec<Vector2<f64>>)> = Vec::new();
    let criteria =
        TermCriteria::new(cv::TermCriteria_COUNT + cv::TermCriteria_EPS, 20, 0.03).map_err(err)?;
    let min_track_len = 0.03 * pw as f64;
    while ev.frames_read < opts.max_frames {
        let Some(bgr) = src.next_bgr().map_err(|e| cv_err(camera, e))? else {
            break;
        };
        let gray = to_gray(bgr, w, h, imgproc::COLOR_BGR2GRAY).map_err(err)?;
        ev.frames_read += 1;
        let mut fg = Mat::default();
        opencv::prelude::BackgroundSubtractorMOG2Trait::apply(&mut mog, &gray, &mut fg, -1.0)
            .map_err(err)?;
        // Shadows are 127, foreground 255.
        let mut fg_bin = Mat::default();
        imgproc::threshold(&fg, &mut fg_bin, 200.0, 255.0, imgproc::THRESH_BINARY).map_err(err)?;
        let mut opened = Mat::default();
        imgproc::morphology_ex(
            &fg_bin,
            &mut opened,
            imgproc::MORPH_OPEN,
            &kernel,
            cv::Point::new(-1, -1),
            1,
            cv::BORDER_CONSTANT,
            imgproc::morphology_default_border_value().map_err(err)?,
        )
        .map_err(err)?;
        let mut mask = Mat::default();
        imgproc::dilate(
            &opened,
            &mut mask,
            &kernel,
            cv::Point::new(-1, -1),
            2,
            cv::BORDER_CONSTANT,
            imgproc::morphology_default_border_value().map_err(err)?,
        )
        .map_err(err)?;
        let warm = ev.frames_read > 15;
        // Track.
        if let Some(p) = &prev {
            if !active.is_empty() {
                let pts: Vector<Point2f> = active
                    .iter()
                    .map(|(_, t)| {
                        let q = t.last().expect("non-empty");
                        Point2f::new(q.x as f32, q.y as f32)
                    })
                    .collect();
                let mut next = Vector::<Point2f>::new();
                let mut status = Vector::<u8>::new();
                let mut errs = Vector::<f32>::new();
                video::calc_optical_flow_pyr_lk(
                    p,
                    &gray,
                    &pts,
                    &mut next,
                    &mut status,
                    &mut errs,
                    Size::new(15, 15),
                    3,
                    criteria,
                    0,
                    1e-4,
                )
                .map_err(err)?;
                let mut keep = Vec::with_capacity(active.len());
                for (i, (f0, mut t)) in active.drain(..).enumerate() {
                    let ok = status.get(i).map_err(err)? == 1;
                    let q = next.get(i).map_err(err)?;
                    let inside = q.x >= 0.0 && q.y >= 0.0 && q.x < pw as f32 && q.y < ph as f32;
                    let on_fg =
                        inside && *mask.at_2d::<u8>(q.y as i32, q.x as i32).map_err(err)? > 0;
                    if ok && inside && on_fg {
                        t.push(Vector2::new(q.x as f64, q.y as f64));
                        keep.push((f0, t));
                    } else {
                        finished.push((f0, t));
                    }
                }
                active = keep;
            }
        }
        // New features on moving road users, away from the tracked ones.
        if warm && ev.frames_read.is_multiple_of(5) {
            let mut m = mask.clone();
            for (_, t) in &active {
                let q = t.last().expect("non-empty");
                imgproc::circle(
                    &mut m,
                    cv::Point::new(q.x as i32, q.y as i32),
                    6,
                    Scalar::all(0.0),
                    -1,
                    imgproc::LINE_8,
                    0,
                )
                .map_err(err)?;
            }
            let mut corners = Vector::<Point2f>::new();
            imgproc::good_features_to_track(
                &gray,
                &mut corners,
                200,
                0.01,
                6.0,
                &m,
                3,
                false,
                0.04,
            )
            .map_err(err)?;
            for c in corners.iter() {
                active.push((ev.frames_read, vec![Vector2::new(c.x as f64, c.y as f64)]));
            }
        }
        if warm && ev.frames_read.is_multiple_of(opts.segment_every.max(1)) {
            for (a, b) in lsd_segments(&gray, min_seg).map_err(err)? {
                let mid = (a + b) / 2.0;
                let (mx, my) = (mid.x.round() as i32, mid.y.round() as i32);
                // Edges lie on the silhouette's rim: the dilated mask covers them.
                if mx >= 0
                    && my >= 0
                    && mx < pw
                    && my < ph
                    && *mask.at_2d::<u8>(my, mx).map_err(err)? > 0
                {
                    ev.moving_segments.extend(segment(a, b));
                }
            }
        }
        prev = Some(gray);
    }
    finished.append(&mut active);
    for (f0, t) in finished {
        if t.len() < 10 {
            continue;
        }
        let (a, b) = (t[0], *t.last().expect("non-empty"));
        if (b - a).norm() < min_track_len {
            continue;
        }
        let full: Vec<Vector2<f64>> = t.iter().map(|p| to_full(p.x, p.y)).collect();
        if let Some(line) = track_line(&full) {
            ev.tracks.push((
                line,
                full[0],
                *full.last().expect("non-empty"),
                f0 + t.len() / 2,
            ));
        }
    }
    Ok(ev)
}

/// Route 2 from collected evidence: v1 by RANSAC over straight tracks, then the orthogonal
/// triplet from the segments, with square pixels about `principal_px`.
pub fn vps_from_evidence(
    camera: &str,
    ev: &VideoEvidence,
    principal_px: Vector2<f64>,
    seed: u64,
) -> Result<VideoVps, CalibrationError> {
    let w = ev.width_px as f64;
    let center = Vector2::new(w / 2.0, ev.height_px as f64 / 2.0);
    let lines: Vec<LineEvidence> = ev.tracks.iter().map(|t| t.0).collect();
    let fail = |m: String| CalibrationError::Video {
        camera: camera.into(),
        message: m,
    };
    if lines.len() < 5 {
        return Err(fail(format!(
            "only {} straight feature tracks of moving road users in {} frames: too little motion for vanishing points from video",
            lines.len(),
            ev.frames_read
        )));
    }
    // Forty time bins over the video: the dominant direction is the one seen most of the time.
    let bin = ev.frames_read.div_ceil(40).max(1);
    let groups: Vec<usize> = ev.tracks.iter().map(|t| (t.3 / bin).min(39)).collect();
    let fit = ransac_vp_grouped(
        &lines,
        Some(&groups),
        center,
        w,
        &VpRansacOptions {
            threshold_rad: 1.5f64.to_radians(),
            iterations: 4000,
            seed,
            min_separation_px: 0.02 * w,
        },
    )
    .ok_or_else(|| fail("no vanishing point from the tracks".into()))?;
    // Tighten: straight tracks give directions to a few tenths of a degree, so the consensus is
    // refitted on the tracks within 1, then 0.5 degrees (turning road users' nearly straight
    // stretches drop out).
    let mut v1 = fit.vp;
    let mut v1_inliers = fit.inliers.clone();
    for deg in [1.0f64, 0.5] {
        let inl: Vec<bool> = lines
            .iter()
            .map(|e| e.angle_to(&v1) < deg.to_radians())
            .collect();
        if inl.iter().filter(|b| **b).count() < 5 {
            break;
        }
        let w: Vec<f64> = lines
            .iter()
            .zip(&inl)
            .map(|(e, &i)| if i { e.length_px } else { 0.0 })
            .collect();
        v1 = crate::geometry::vanishing::vp_least_squares(&lines, &w, center, ev.width_px as f64);
        v1_inliers = inl;
    }
    let thr = 2f64.to_radians();
    let keep = |e: &&LineEvidence| e.angle_to(&v1) > thr;
    let mut moving: Vec<LineEvidence> = ev.moving_segments.iter().filter(keep).copied().collect();
    let mut stat: Vec<LineEvidence> = ev.static_segments.iter().filter(keep).copied().collect();
    // Bound the search's cost: the longest segments carry the most reliable directions.
    for v in [&mut moving, &mut stat] {
        v.sort_by(|a, b| b.length_px.total_cmp(&a.length_px));
        v.truncate(4000);
    }
    let (f, v2, v3, _) = search_orthogonal_triplet(
        &v1,
        principal_px,
        w,
        &TripletEvidence {
            moving: &moving,
            vertical_only: &stat,
        },
        2.5f64.to_radians(),
    )
    .ok_or_else(|| fail("no orthogonal vanishing-point triplet fits the segments".into()))?;
    let (vp1, vp2, vp3) = (canonical(&v1), canonical(&v2), canonical(&v3));
    Ok(VideoVps {
        vps: VanishingPoints {
            vp1,
            vp2,
            vp3,
            horizon: HLine2(vp1.join(&vp2).0.normalize()),
        },
        focal_px: f,
        straight_tracks: lines.len(),
        v1_inlier_tracks: v1_inliers.iter().filter(|b| **b).count(),
        v1_rms_angle_deg: fit.rms_angle_rad.to_degrees(),
        segments_used: moving.len() + stat.len(),
        v1_inliers,
    })
}

/// Heading evidence for route 1: each straight track's end points lifted to the ground through
/// `ground_from_image` (ideal pixels), as (heading, ground length). Points of a road user above the
/// road lift to wrong positions but, for straight motion, to the right direction: the image line
/// through v1 maps to a ground line along `d1`.
pub fn track_headings(
    ev: &VideoEvidence,
    only: Option<&[bool]>,
    ground_from_image: &nalgebra::Matrix3<f64>,
) -> Vec<(f64, f64)> {
    ev.tracks
        .iter()
        .enumerate()
        .filter(|(i, _)| only.is_none_or(|o| o[*i]))
        .filter_map(|(_, (_, a, b, _))| {
            let ga = crate::geometry::homography::map_point(ground_from_image, a)?;
            let gb = crate::geometry::homography::map_point(ground_from_image, b)?;
            let d = gb - ga;
            (d.norm() > 0.0 && d.norm() < 500.0).then(|| (d.y.atan2(d.x), d.norm()))
        })
        .collect()
}
