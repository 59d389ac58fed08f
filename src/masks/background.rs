//! The default mask source: a background model for a fixed roadside camera.
//!
//! Per frame, at the processing resolution ([`ProcessingScale`], half by default):
//!
//! 1. **MOG2** ([`super::mog2`]: OpenCV's algorithm, colour, shadow detection on) classifies
//!    each pixel as background, shadow or foreground against the model *without learning*.
//! 2. **Shadows** are dropped: MOG2 marks a pixel as shadow when it is a darker copy of the
//!    background (brightness ratio in `[tau, 1]`, small colour distortion; Prati et al. 2003).
//!    `tau` is learned from the scene ([`ShadowDarkness`]): 0.12 below the darkness at which
//!    the cast shadows' ratios peak, so that a black car is not a shadow. A road user's own dark
//!    parts (windows, tyres, a dark roof over grey asphalt) pass the same
//!    test, so shadow pixels enclosed by foreground along their row or column are taken back
//!    ([`sandwich_shadows`]); a cast shadow on the road is reached through background and stays
//!    out.
//! 3. **Morphology**: an opening removes sensor-noise speckle, a closing joins a road user's
//!    parts split by background-coloured paint; holes are filled.
//! 4. **Blobs** are 8-connected components, checked against the [`AreaPrior`]: the plausible
//!    pixel area of one road user at that ground position, from the calibration (a pedestrian's
//!    silhouette at the small end, an articulated bus's at the large end), not a fixed number of
//!    pixels.
//! 5. **Touching road users** are split where the silhouette has a neck: the distance transform
//!    of the blob is thresholded at rising depths until it falls into two or more cores, each of
//!    a plausible area and at least twice as deep as the neck, and the blob's pixels go to the
//!    geodesically nearest core. Road users that *overlap* in the image (a car in front of a
//!    truck in a queue, pedestrians walking abreast) have no neck; with a calibration they are
//!    split by the silhouettes of class-sized boxes on the ground ([`super::decompose`]). A blob
//!    larger than the largest road user there, or larger than a car and far from convex, that
//!    does not split is kept whole and marked [`Provenance::Unsplit`] (the box stage then treats
//!    it with care; an ONNX model, or a detector combined with this model, separates them).
//! 6. **Thin lines** (a blob filling under 12 % of its box: the edge of a long shadow where
//!    JPEG's colour subsampling defeats the shadow test) are dropped.
//! 7. **The model learns** (every second frame, at twice the rate) from a copy of the frame in
//!    which the pixels of this frame's road users (dilated) are replaced by the model's own
//!    background image. The step is carried into the next frame's classification pass, which
//!    learns it pixel by pixel first ([`Mog2::learn_then_classify`]; with OpenCV it was a second
//!    `apply` over the frame). A car waiting at a red light never enters the background,
//!    however long it waits, while the rest of the scene follows slow lighting changes at
//!    MOG2's rate. A pixel that stays covered for longer than `max_stationary_s` is learned
//!    normally, so that a parked car (or a ghost left by a car present when the model started)
//!    is absorbed at last.
//!
//! Masks are brought back to full resolution by bilinear interpolation of the blob's binary
//! mask, thresholded at one half (smoother than nearest-neighbour blocks), and their edges are
//! then decided again pixel by pixel against a full-resolution background ([`super::edges`]:
//! a half-resolution outline is a pixel too fat; on seed 3's first camera this took the mean
//! IoU of isolated road users from 0.834 to 0.896). That background learns from the same pixels
//! as the model, one row in four per step; the refinement needs full frames, so with it on the
//! model does not take the half-size decode ([`MaskSource::half_frames_suffice`]).
//!
//! The model starts from a background image when one is given ([`BackgroundModel::seed`], the
//! bundle's reference frame of the camera); otherwise from the first frame, and road users present
//! then are ghosts until `max_stationary_s` passes.

use super::decompose::{DecomposeOptions, Decomposer};
use super::edges::{self, FullBackground};
use super::mog2::{Mog2, Mog2Params};
use super::raster::for_each_xy;
use super::{CropMask, FrameRef, Instance, MaskError, MaskSource, Provenance};
use crate::calibration::Calibration;
use crate::formats::rle::PixelBox;
use crate::geometry::polygon::{convex_hull, signed_area};
use nalgebra::{Point3, Vector2, Vector3};
use opencv::core::{self as cv, Mat, Size};
use opencv::imgproc;
use opencv::prelude::*;
use std::collections::VecDeque;

/// The resolution the background model works at.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ProcessingScale {
    /// Every pixel.
    Full,
    /// Half the width and height (a quarter of the work).
    Half,
    /// A quarter of the width and height.
    Quarter,
}

impl ProcessingScale {
    /// Full-resolution pixels per processing pixel, along each axis.
    pub fn factor(self) -> u32 {
        match self {
            ProcessingScale::Full => 1,
            ProcessingScale::Half => 2,
            ProcessingScale::Quarter => 4,
        }
    }

    /// `full`, `half` or `quarter`.
    pub fn parse(s: &str) -> Result<ProcessingScale, MaskError> {
        match s {
            "full" => Ok(ProcessingScale::Full),
            "half" => Ok(ProcessingScale::Half),
            "quarter" => Ok(ProcessingScale::Quarter),
            _ => Err(MaskError::Config(format!(
                "processing scale {s:?}: expected full, half or quarter"
            ))),
        }
    }
}

/// Settings of the background model.
#[derive(Clone, Debug, PartialEq)]
pub struct BackgroundOptions {
    /// The resolution the model works at.
    pub scale: ProcessingScale,
    /// MOG2's history, frames (its learning rate is 1 / history once warmed up).
    pub history_frames: i32,
    /// MOG2's squared Mahalanobis distance for a pixel to match a background mode.
    pub var_threshold: f64,
    /// MOG2's most Gaussian modes per pixel (at most [`super::mog2::MAX_MIXTURES`]). 3 (OpenCV's
    /// default is 5): a roadside pixel's background is the road and what lies on it in shadow
    /// and in sun. With 5 the simulator's masks figures (`cargo test --release --test masks`)
    /// had the same counts, IoUs and spills within 0.002, and OpenCV's model took 8 % longer
    /// (`cargo bench --bench masks -- half_from_half`).
    pub mixtures: i32,
    /// MOG2's shadow threshold `tau`: a shadow is at least this fraction of the background's
    /// brightness.
    pub shadow_tau: f64,
    /// MOG2's shadow detection (off: shadows are foreground, for comparison).
    pub detect_shadows: bool,
    /// Learn the darkness of the scene's cast shadows and tighten `tau` to it
    /// ([`ShadowDarkness`]).
    pub learn_shadow_darkness: bool,
    /// Keep the background frozen under this frame's road users (see the module comment).
    pub freeze_under_road_users: bool,
    /// A pixel covered for longer than this is learned normally, seconds.
    pub max_stationary_s: f64,
    /// Frame rate, for `max_stationary_s`.
    pub fps: f64,
    /// With the background frozen under road users, the model learns from every k-th frame (at
    /// k times the rate): a learning step updates every pixel's modes, which costs about three
    /// classifications (`cargo bench --bench masks -- mog2`).
    pub learn_every_frames: u32,
    /// Split touching road users.
    pub split_blobs: bool,
    /// Split blobs of road users that overlap in the image by the boxes the calibration
    /// predicts ([`super::decompose`]; needs a calibration).
    pub decompose_blobs: bool,
    /// Decide the pixels between a split blob's parts again by their colours
    /// ([`super::decompose::DecomposeOptions::colour_boundaries`]; on by default: better masks,
    /// tracks as good).
    pub colour_boundaries: bool,
    /// Smallest blob without a calibration (full-resolution pixels).
    pub min_area_px: u64,
    /// Diameter of the opening (speckle removal) and closing (gap filling) disks, processing
    /// pixels. Larger closings fill more of a road user that looks like the road but merge road
    /// users walking side by side (measured on the simulator: 3 is best at half of 1080p).
    pub open_px: u32,
    /// ... closing disk's diameter, processing pixels.
    pub close_px: u32,
    /// Take shadow pixels enclosed by foreground as foreground ([`sandwich_shadows`]).
    pub fill_enclosed_shadows: bool,
    /// Re-decide each mask's edge at full resolution against a full-resolution background
    /// ([`super::edges`]; at half or quarter scale, with full frames).
    pub refine_edges: bool,
    /// A full-resolution pixel at a mask's edge is background when its luma is within this of
    /// the background's (8-bit DN; 9 DN is 4.5 sigma of the simulator's luma noise, 1.9-2.4 DN
    /// under Motion-JPEG at quality 90, best of 7-13, flat between) or within
    /// `edge_noise_sigmas` times the noise measured against the full-resolution background
    /// ([`FullBackground::noise_sigma_dn`]), whichever is larger: noisier video, a wider margin.
    /// 3.5 sigma takes Gaussian noise for a road user in 5 of 10 000 pixels; 4.5 sigma drops
    /// road users' own pixels that differ little from the road (the twin test's MOTA 68.9 ->
    /// 58.4 %).
    pub edge_threshold_dn: f64,
    /// The margin of the edge test in measured noise sigmas (see `edge_threshold_dn`).
    pub edge_noise_sigmas: f64,
    /// MOG2's passes run on at most this many threads, a band of the frame each (0: one per core;
    /// [`Mog2::with_threads`] caps the bands; the model is the same bit for bit). `roadtwin run`
    /// gives each camera's model its share of the cores: with two cameras on two cores, two bands
    /// each were slower than one (the demo's dynamic stage 30.8 against 29.5 s).
    pub mog2_threads: usize,
}

impl Default for BackgroundOptions {
    fn default() -> Self {
        BackgroundOptions {
            scale: ProcessingScale::Half,
            history_frames: 500,
            var_threshold: 16.0,
            mixtures: 3,
            shadow_tau: 0.5,
            detect_shadows: true,
            learn_shadow_darkness: true,
            freeze_under_road_users: true,
            max_stationary_s: 60.0,
            fps: 30.0,
            learn_every_frames: 2,
            split_blobs: true,
            decompose_blobs: true,
            colour_boundaries: true,
            min_area_px: 64,
            open_px: 3,
            close_px: 3,
            fill_enclosed_shadows: true,
            refine_edges: true,
            edge_threshold_dn: 9.0,
            edge_noise_sigmas: 3.5,
            mog2_threads: 0,
        }
    }
}

/// Sizes (length, width, height in metres) that bound one road user's silhouette: the smallest
/// (a child-sized pedestrian seen from any side), a car, and the largest (an articulated bus).
const SMALLEST_M: [f64; 3] = [0.4, 0.4, 1.2];
const CAR_M: [f64; 3] = [4.6, 1.85, 1.5];
const LARGEST_M: [f64; 3] = [18.0, 2.6, 3.4];

/// Plausible pixel areas of one road user, by the image position of its lowest point.
#[derive(Clone, Debug)]
pub struct AreaPrior {
    step_px: u32,
    cols: u32,
    rows: u32,
    /// Per grid node: (smallest, car, largest) silhouette areas in full-resolution pixels;
    /// NaN where the pixel does not see the ground.
    areas: Vec<[f32; 3]>,
}

impl AreaPrior {
    /// Projects boxes of the bounding sizes standing at the ground point of each grid node, at
    /// headings every 30 degrees, and keeps the smallest silhouette of the smallest size and the
    /// largest of the others.
    pub fn from_calibration(cal: &Calibration) -> AreaPrior {
        let k = &cal.camera.intrinsics;
        let step_px = 16;
        let (cols, rows) = (
            k.width_px.div_ceil(step_px) + 1,
            k.height_px.div_ceil(step_px) + 1,
        );
        let c = cal.camera.center_in_world();
        let plane = cal.plane;
        let mut areas = Vec::with_capacity((cols * rows) as usize);
        for r in 0..rows {
            for q in 0..cols {
                let px = Vector2::new((q * step_px) as f64, (r * step_px) as f64);
                let ground = cal.camera.ray_in_world(px).ok().and_then(|d| {
                    let denom = d.z - plane.a * d.x - plane.b * d.y;
                    let t = (plane.c + plane.a * c.x + plane.b * c.y - c.z) / denom;
                    (t.is_finite() && t > 0.0).then(|| c + d * t)
                });
                let Some(g) = ground else {
                    areas.push([f32::NAN; 3]);
                    continue;
                };
                let silhouette = |size: [f64; 3], heading: f64| -> Option<f64> {
                    let (s, co) = heading.sin_cos();
                    let (ax, ay) = (Vector3::new(co, s, 0.0), Vector3::new(-s, co, 0.0));
                    let mut pts = Vec::with_capacity(8);
                    for (i, j, h) in [
                        (-1.0, -1.0, 0.0),
                        (1.0, -1.0, 0.0),
                        (1.0, 1.0, 0.0),
                        (-1.0, 1.0, 0.0),
                        (-1.0, -1.0, 1.0),
                        (1.0, -1.0, 1.0),
                        (1.0, 1.0, 1.0),
                        (-1.0, 1.0, 1.0),
                    ] {
                        let p: Point3<f64> = g
                            + ax * (i * size[0] / 2.0)
                            + ay * (j * size[1] / 2.0)
                            + Vector3::z() * (h * size[2]);
                        pts.push(cal.camera.project(&p)?);
                    }
                    Some(signed_area(&convex_hull(&pts)).abs())
                };
                let over = |size: [f64; 3]| {
                    (0..6)
                        .filter_map(|i| silhouette(size, i as f64 * std::f64::consts::PI / 6.0))
                        .collect::<Vec<_>>()
                };
                let small = over(SMALLEST_M).into_iter().fold(f64::INFINITY, f64::min);
                let car = over(CAR_M).into_iter().fold(0.0, f64::max);
                let large = over(LARGEST_M).into_iter().fold(0.0, f64::max);
                if small.is_finite() && large > 0.0 {
                    areas.push([small as f32, car as f32, large as f32]);
                } else {
                    areas.push([f32::NAN; 3]);
                }
            }
        }
        AreaPrior {
            step_px,
            cols,
            rows,
            areas,
        }
    }

    /// Whether `area_px` pixels based at `(x, y)` (full resolution) can be one road user: at
    /// least 0.8 of the smallest road user's silhouette there and, unless the part is taken for
    /// a pedestrian (the blob decomposition's pedestrian boxes), of a tenth of a car's, so that
    /// a piece a car's neck splits off is no road user. Far away a pedestrian is smaller than
    /// that tenth (the masks test's far pedestrians: 400-530 px, where the smallest road user's
    /// box shows 520 px and a car 7 490): with the tenth for them too, two pedestrians walking
    /// abreast could not be split.
    pub fn holds_road_user(&self, area_px: f64, x: f64, y: f64, as_pedestrian: bool) -> bool {
        self.at(x, y).is_some_and(|p| {
            let min = if as_pedestrian {
                p[0]
            } else {
                p[0].max(0.1 * p[1])
            };
            area_px >= 0.8 * min
        })
    }

    /// (smallest, car, largest) areas at a full-resolution pixel; `None` where the pixel does not
    /// see the ground.
    pub fn at(&self, x: f64, y: f64) -> Option<[f64; 3]> {
        let q = ((x / self.step_px as f64).round().max(0.0) as u32).min(self.cols - 1);
        let r = ((y / self.step_px as f64).round().max(0.0) as u32).min(self.rows - 1);
        let a = self.areas[(r * self.cols + q) as usize];
        (!a[0].is_nan()).then(|| a.map(|v| v as f64))
    }
}

/// MOG2 with the post-processing of the module comment.
pub struct BackgroundModel {
    opts: BackgroundOptions,
    mog: Mog2,
    /// The learning step of the last frame, carried into this frame's classification pass
    /// ([`Mog2::learn_then_classify`]): the image and its rate.
    pending: Option<(Vec<u8>, f64)>,
    /// The background image is to be refreshed in the next pass.
    background_due: bool,
    prior: Option<AreaPrior>,
    decomposer: Option<Decomposer>,
    /// Full and processing sizes.
    size: (u32, u32),
    proc: (u32, u32),
    frames: u64,
    /// Frames the model has learned from, the seed's included (MOG2's `nframes`).
    learned: u64,
    /// The model's background image (packed BGR at the processing size; empty before the first
    /// frame), refreshed every 15 frames.
    background: Vec<u8>,
    /// Per processing pixel: consecutive frames it has been frozen.
    stationary: Vec<u16>,
    open_kernel: Mat,
    close_kernel: Mat,
    freeze_kernel: Mat,
    /// Blobs from the last frame that were split or kept unsplit (for statistics).
    pub last_stats: FrameStats,
    /// Pixels of this frame's blobs that no part of their split took (a road user cut by the
    /// image's edge that no box explains, left out of the pedestrian's part beside it:
    /// [`super::decompose`]): still road users' pixels, so the model does not learn them
    /// ([`Self::learn`]). Learned, they fade into the background within the scene, and the
    /// blobs around them, and the following frames' splits, change with them (six eval scenes'
    /// mean MOTA 45.4 % learned, 46.3 % frozen).
    unassigned: Vec<u32>,
    shadows: ShadowDarkness,
    shadow_tau_in_use: f64,
    /// The full-resolution background for the edge refinement (`None` before the first full
    /// frame, and when it is off).
    full_background: Option<FullBackground>,
    /// Per processing pixel: whether the last learning step learned it from the frame (not
    /// under a road user), for the full-resolution background's step.
    learned_from_frame: Vec<bool>,
}

/// How dark the scene's cast shadows are: a decaying histogram of the brightness ratio (frame
/// over background) of the pixels MOG2 labels shadow. Cast shadows on the road cover far more
/// pixels than anything else MOG2 takes for shadow, so the histogram peaks at their darkness;
/// MOG2's `tau` is then set 0.12 below that peak (never below the configured `shadow_tau`), and
/// road users darker than that (a black car over grey asphalt, which MOG2 takes for shadow
/// with its default `tau = 0.5`) are foreground again. Without enough evidence (under 5,000
/// samples) the configured `tau` stays.
#[derive(Clone, Debug)]
struct ShadowDarkness {
    bins: Vec<f32>,
}

impl ShadowDarkness {
    const LO: f32 = 0.3;
    const STEP: f32 = 0.01;

    fn new() -> ShadowDarkness {
        ShadowDarkness {
            bins: vec![0.0; 71],
        }
    }
    fn decay(&mut self) {
        self.bins.iter_mut().for_each(|b| *b *= 0.97);
    }
    fn add(&mut self, ratio: f32) {
        let k = ((ratio - Self::LO) / Self::STEP).round();
        if k >= 0.0 && (k as usize) < self.bins.len() {
            self.bins[k as usize] += 1.0;
        }
    }
    /// The ratio at the (3-bin smoothed) peak.
    fn peak(&self) -> Option<f32> {
        if self.bins.iter().sum::<f32>() < 5000.0 {
            return None;
        }
        let n = self.bins.len();
        let smooth = |k: usize| {
            self.bins[k.saturating_sub(1)..(k + 2).min(n)]
                .iter()
                .sum::<f32>()
        };
        let k = (0..n).max_by(|&a, &b| smooth(a).total_cmp(&smooth(b)))?;
        Some(Self::LO + k as f32 * Self::STEP)
    }
}

/// What the last frame's post-processing did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FrameStats {
    /// Foreground blobs found.
    pub blobs: usize,
    /// ... dropped as too small.
    pub rejected_small: usize,
    /// ... dropped as too large.
    pub rejected_large: usize,
    /// ... split into several road users.
    pub split: usize,
    /// ... that looked like several road users but could not be split.
    pub unsplit: usize,
}

fn cv_err(e: opencv::Error) -> MaskError {
    MaskError::OpenCv(e)
}

impl BackgroundModel {
    /// A model for `width x height` frames; `calibration` gives the area prior (without one,
    /// blobs are kept from `min_area_px` up).
    pub fn new(
        width: u32,
        height: u32,
        calibration: Option<&Calibration>,
        opts: BackgroundOptions,
    ) -> Result<BackgroundModel, MaskError> {
        let f = opts.scale.factor();
        if width < 8 * f || height < 8 * f {
            return Err(MaskError::Config(format!(
                "frames of {width}x{height} are too small for processing at 1/{f}"
            )));
        }
        if let Some(c) = calibration {
            let k = &c.camera.intrinsics;
            if (k.width_px, k.height_px) != (width, height) {
                return Err(MaskError::Config(format!(
                    "the calibration of {} is for {}x{} frames, the video is {width}x{height}",
                    c.camera_name, k.width_px, k.height_px
                )));
            }
        }
        let proc = (width / f, height / f);
        let params = Mog2Params {
            history: opts.history_frames.max(1) as u32,
            var_threshold: opts.var_threshold as f32,
            mixtures: opts.mixtures.max(1) as usize,
            detect_shadows: opts.detect_shadows,
            shadow_tau: opts.shadow_tau as f32,
            ..Mog2Params::default()
        };
        let pixels = (proc.0 * proc.1) as usize;
        let mog = match opts.mog2_threads {
            0 => Mog2::new(pixels, params),
            k => Mog2::with_threads(pixels, params, k),
        };
        let ellipse = |d: i32| {
            imgproc::get_structuring_element(
                imgproc::MORPH_ELLIPSE,
                Size::new(d, d),
                cv::Point::new(-1, -1),
            )
        };
        let (open, close) = (opts.open_px as i32, opts.close_px as i32);
        Ok(BackgroundModel {
            prior: calibration.map(AreaPrior::from_calibration),
            decomposer: calibration.filter(|_| opts.decompose_blobs).map(|c| {
                let d = DecomposeOptions {
                    colour_boundaries: opts.colour_boundaries,
                    ..DecomposeOptions::default()
                };
                Decomposer::new(c, f, d)
            }),
            size: (width, height),
            proc,
            frames: 0,
            learned: 0,
            background: Vec::new(),
            stationary: vec![0; (proc.0 * proc.1) as usize],
            open_kernel: ellipse(open).map_err(cv_err)?,
            close_kernel: ellipse(close).map_err(cv_err)?,
            freeze_kernel: ellipse(close + 4).map_err(cv_err)?,
            mog,
            pending: None,
            background_due: false,
            shadows: ShadowDarkness::new(),
            shadow_tau_in_use: opts.shadow_tau,
            full_background: None,
            learned_from_frame: Vec::new(),
            opts,
            last_stats: FrameStats::default(),
            unassigned: Vec::new(),
        })
    }

    /// Starts the model from a background image (packed BGR, full size): the camera's reference
    /// frame without road users.
    pub fn seed(&mut self, bgr: &[u8]) -> Result<(), MaskError> {
        let small = self.to_processing(bgr)?;
        if self.refines_edges() {
            self.full_background = Some(FullBackground::from_image(bgr, self.size.0, self.size.1));
        }
        let px = small.data_bytes().map_err(cv_err)?;
        // Once at rate 1 (the model becomes the image), then a few times at the warm-up rate so
        // that the modes settle.
        self.pending = None;
        self.background_due = false;
        for k in 0..11 {
            self.mog.learn(px, if k == 0 { 1.0 } else { -1.0 });
        }
        self.background = self.mog.background_image();
        self.frames = 1;
        Ok(())
    }

    fn to_processing(&self, bgr: &[u8]) -> Result<Mat, MaskError> {
        let (w, h) = self.size;
        if bgr.len() != (w * h * 3) as usize {
            return Err(MaskError::Config(format!(
                "a frame of {} bytes is not {w}x{h} BGR",
                bgr.len()
            )));
        }
        let m = Mat::new_rows_cols_with_data(h as i32, (w * 3) as i32, bgr).map_err(cv_err)?;
        let m = m.reshape(3, h as i32).map_err(cv_err)?;
        if self.opts.scale == ProcessingScale::Full {
            return m.try_clone().map_err(cv_err);
        }
        let mut r = Mat::default();
        imgproc::resize(
            &m,
            &mut r,
            Size::new(self.proc.0 as i32, self.proc.1 as i32),
            0.0,
            0.0,
            imgproc::INTER_AREA,
        )
        .map_err(cv_err)?;
        Ok(r)
    }

    /// Foreground (255), shadow (127) and background (0) of one processing-size frame, after
    /// the last frame's pending learning step; the model learns from the frame itself at `rate`
    /// (`None`: it does not). The background image due since the last frame is taken in the
    /// same pass.
    fn classify(&mut self, small: &Mat, rate: Option<f64>) -> Result<Mat, MaskError> {
        let (pw, ph) = (self.proc.0 as i32, self.proc.1 as i32);
        let mut fg = Mat::new_rows_cols_with_default(ph, pw, cv::CV_8UC1, cv::Scalar::all(0.0))
            .map_err(cv_err)?;
        let px = small.data_bytes().map_err(cv_err)?;
        let mask = fg.data_bytes_mut().map_err(cv_err)?;
        let pending = self.pending.take();
        let pending = pending.as_ref().map(|(l, r)| (l.as_slice(), *r));
        match rate {
            None => {
                let due = self.background_due && self.background.len() == px.len();
                let background = due.then_some(self.background.as_mut_slice());
                self.mog.learn_then_classify(pending, px, mask, background);
                self.background_due &= !due;
            }
            Some(r) => {
                if let Some((l, lr)) = pending {
                    self.mog.learn(l, lr);
                }
                self.mog.apply(px, r, mask);
            }
        }
        Ok(fg)
    }

    /// The cleaned binary foreground: shadows dropped, opened, closed, holes filled.
    fn clean(&self, fg: &Mat) -> Result<Mat, MaskError> {
        let border = imgproc::morphology_default_border_value().map_err(cv_err)?;
        let mut bin = Mat::default();
        imgproc::threshold(fg, &mut bin, 200.0, 255.0, imgproc::THRESH_BINARY).map_err(cv_err)?;
        if self.opts.fill_enclosed_shadows {
            let (comps, boxes) = components(&bin)?;
            let labels: &[u8] = fg.data_typed().map_err(cv_err)?;
            let c: &[i32] = comps.data_typed().map_err(cv_err)?;
            let out: &mut [u8] = bin.data_typed_mut().map_err(cv_err)?;
            sandwich_shadows(labels, c, &boxes, out, self.proc.0 as usize);
        }
        let morph = |src: &Mat, op: i32, kernel: &Mat| -> Result<Mat, MaskError> {
            let mut out = Mat::default();
            imgproc::morphology_ex(
                src,
                &mut out,
                op,
                kernel,
                cv::Point::new(-1, -1),
                1,
                cv::BORDER_CONSTANT,
                border,
            )
            .map_err(cv_err)?;
            Ok(out)
        };
        let opened = morph(&bin, imgproc::MORPH_OPEN, &self.open_kernel)?;
        let closed = morph(&opened, imgproc::MORPH_CLOSE, &self.close_kernel)?;
        // Holes: background not reachable from outside the image.
        let mut padded = Mat::default();
        cv::copy_make_border(
            &closed,
            &mut padded,
            1,
            1,
            1,
            1,
            cv::BORDER_CONSTANT,
            cv::Scalar::all(0.0),
        )
        .map_err(cv_err)?;
        let mut rect = cv::Rect::default();
        imgproc::flood_fill(
            &mut padded,
            cv::Point::new(0, 0),
            cv::Scalar::all(128.0),
            Some(&mut rect),
            cv::Scalar::all(0.0),
            cv::Scalar::all(0.0),
            4,
        )
        .map_err(cv_err)?;
        let (pw, ph) = (self.proc.0 as i32, self.proc.1 as i32);
        let inner = Mat::roi(&padded, cv::Rect::new(1, 1, pw, ph)).map_err(cv_err)?;
        let mut filled = Mat::default();
        // 0 = hole, 128 = outside, 255 = foreground: everything but the outside is foreground.
        imgproc::threshold(&inner, &mut filled, 200.0, 255.0, imgproc::THRESH_BINARY)
            .map_err(cv_err)?;
        let mut holes = Mat::default();
        cv::compare(&inner, &cv::Scalar::all(0.0), &mut holes, cv::CMP_EQ).map_err(cv_err)?;
        let mut out = Mat::default();
        cv::bitwise_or(&filled, &holes, &mut out, &cv::no_array()).map_err(cv_err)?;
        Ok(out)
    }

    /// Blobs of the cleaned foreground as processing-resolution pixel lists, split and checked.
    /// Call the decomposer's `next_frame` and `set_colours` first.
    fn blobs(&mut self, bin: &Mat) -> Result<Vec<Blob>, MaskError> {
        let (labels, boxes) = components(bin)?;
        let (pw, ph) = self.proc;
        let lab: &[i32] = labels.data_typed().map_err(cv_err)?;
        let f = self.opts.scale.factor() as f64;
        let s2 = f * f;
        let mut out = Vec::new();
        let mut st = FrameStats::default();
        let mut unassigned = Vec::new();
        for (k, bbox) in boxes.into_iter().enumerate() {
            if bbox.x1 < bbox.x0 {
                continue;
            }
            // The component's pixels in raster order, from within its box only.
            let l = k as i32 + 1;
            let mut px = Vec::new();
            for y in bbox.y0..=bbox.y1 {
                let row = y * pw;
                for x in bbox.x0..=bbox.x1 {
                    if lab[(row + x) as usize] == l {
                        px.push(row + x);
                    }
                }
            }
            st.blobs += 1;
            let blob = Blob::with_box(px, pw, bbox);
            if blob.is_line() {
                st.rejected_small += 1;
                continue;
            }
            let area_full = blob.pixels.len() as f64 * s2;
            let touches = blob.bbox.x0 == 0
                || blob.bbox.y0 == 0
                || blob.bbox.x1 + 1 == pw
                || blob.bbox.y1 + 1 == ph;
            let Some(prior) = &self.prior else {
                if area_full >= self.opts.min_area_px as f64 {
                    out.push(blob);
                } else {
                    st.rejected_small += 1;
                }
                continue;
            };
            let (bx, by) = blob.base_px(f);
            let Some([small, car, large]) = prior.at(bx, by) else {
                st.rejected_large += 1;
                continue;
            };
            if area_full < 0.5 * small {
                st.rejected_small += 1;
                continue;
            }
            if area_full > 2.0 * large && !touches {
                st.rejected_large += 1;
                continue;
            }
            let solidity = blob.solidity();
            let suspicious = area_full > 1.3 * large || (area_full > 1.2 * car && solidity < 0.8);
            if self.opts.split_blobs && area_full > 2.0 * small {
                let plausible_as = |a: usize, x: f64, y: f64, as_pedestrian: bool| {
                    prior.holds_road_user(a as f64 * s2, x * f, y * f, as_pedestrian)
                };
                let plausible = |a: usize, x: f64, y: f64| plausible_as(a, x, y, false);
                // A convex blob has no neck to split at.
                let mut parts = if solidity < 0.9 {
                    blob.split(&plausible)
                } else {
                    vec![blob.clone()]
                };
                // Road users that overlap in the image: by the boxes the calibration predicts.
                if let Some(d) = &mut self.decomposer {
                    parts = parts
                        .into_iter()
                        .flat_map(|part| {
                            let b = part.bbox;
                            match d.split(&part.pixels, [b.x0, b.y0, b.x1, b.y1], &plausible_as) {
                                Some(pieces) => {
                                    let mut taken: Vec<u32> = pieces.concat();
                                    taken.sort_unstable();
                                    unassigned.extend(
                                        part.pixels
                                            .iter()
                                            .filter(|p| taken.binary_search(p).is_err()),
                                    );
                                    pieces.into_iter().map(|p| Blob::new(p, pw)).collect()
                                }
                                None => vec![part],
                            }
                        })
                        .collect();
                }
                if parts.len() > 1 {
                    st.split += 1;
                    let k = parts.len() as u32;
                    out.extend(parts.into_iter().map(|mut b| {
                        b.provenance = Provenance::Split { parts: k };
                        b
                    }));
                    continue;
                }
            }
            let mut blob = blob;
            if suspicious {
                st.unsplit += 1;
                blob.provenance = Provenance::Unsplit;
            }
            out.push(blob);
        }
        self.last_stats = st;
        self.unassigned = unassigned;
        Ok(out)
    }

    /// Learns how dark the scene's cast shadows are (see [`ShadowDarkness`]) from this frame's
    /// shadow pixels, and tightens MOG2's `tau` to it every second.
    fn observe_shadows(&mut self, small: &Mat, fg: &Mat) -> Result<(), MaskError> {
        if self.background.is_empty() {
            return Ok(());
        }
        let labels: &[u8] = fg.data_typed().map_err(cv_err)?;
        let px: &[u8] = small.data_bytes().map_err(cv_err)?;
        let bg: &[u8] = &self.background;
        self.shadows.decay();
        for (i, &l) in labels.iter().enumerate() {
            if l == 127 {
                let sum = |v: &[u8]| v[0] as f32 + v[1] as f32 + v[2] as f32;
                let b = sum(&bg[3 * i..3 * i + 3]);
                if b > 60.0 {
                    self.shadows.add(sum(&px[3 * i..3 * i + 3]) / b);
                }
            }
        }
        if self.frames.is_multiple_of(30) {
            if let Some(peak) = self.shadows.peak() {
                let tau = (peak as f64 - 0.12).clamp(self.opts.shadow_tau, 0.9);
                self.mog.set_shadow_tau(tau as f32);
                self.shadow_tau_in_use = tau;
            }
        }
        Ok(())
    }

    /// MOG2's shadow threshold now (learned or given).
    pub fn shadow_tau(&self) -> f64 {
        self.shadow_tau_in_use
    }

    /// MOG2's own schedule, `1 / min(2 n, history)` after `n` frames, per frame.
    fn rate_per_frame(&self) -> f64 {
        1.0 / (2.0 * self.learned.max(1) as f64).min(self.opts.history_frames.max(1) as f64)
    }

    /// The model's learning step: road users' pixels (dilated) replaced by the background image.
    /// It runs every `learn_every_frames` frames at that many times the per-frame rate.
    fn learn(&mut self, small: &Mat, blobs: &[Blob]) -> Result<(), MaskError> {
        let (pw, ph) = self.proc;
        let n = (pw * ph) as usize;
        let k = self.opts.learn_every_frames.max(1);
        let rate = (k as f64 * self.rate_per_frame()).min(1.0);
        let mut cover = Mat::zeros(ph as i32, pw as i32, cv::CV_8UC1)
            .map_err(cv_err)?
            .to_mat()
            .map_err(cv_err)?;
        {
            let c: &mut [u8] = cover.data_typed_mut().map_err(cv_err)?;
            for &p in blobs.iter().flat_map(|b| &b.pixels).chain(&self.unassigned) {
                c[p as usize] = 255;
            }
        }
        let mut frozen = Mat::default();
        imgproc::dilate(
            &cover,
            &mut frozen,
            &self.freeze_kernel,
            cv::Point::new(-1, -1),
            1,
            cv::BORDER_CONSTANT,
            imgproc::morphology_default_border_value().map_err(cv_err)?,
        )
        .map_err(cv_err)?;
        // The counter advances once per learning step.
        let limit = (self.opts.max_stationary_s * self.opts.fps / k as f64)
            .clamp(1.0, u16::MAX as f64) as u16;
        let mut update = small.data_bytes().map_err(cv_err)?.to_vec();
        self.learned_from_frame.resize(n, true);
        {
            let fz: &[u8] = frozen.data_typed().map_err(cv_err)?;
            let bg: &[u8] = &self.background;
            let up: &mut [u8] = &mut update;
            for i in 0..n {
                self.learned_from_frame[i] = true;
                if fz[i] == 0 {
                    self.stationary[i] = 0;
                    continue;
                }
                self.stationary[i] = self.stationary[i].saturating_add(1);
                if self.stationary[i] < limit {
                    up[3 * i..3 * i + 3].copy_from_slice(&bg[3 * i..3 * i + 3]);
                    self.learned_from_frame[i] = false;
                }
            }
        }
        // Learned in the next frame's pass over the pixels (the same model as learning now).
        self.pending = Some((update, rate));
        Ok(())
    }

    /// Whether masks' edges are re-decided at full resolution (an option, and only when the
    /// model works below it).
    fn refines_edges(&self) -> bool {
        self.opts.refine_edges && self.opts.scale != ProcessingScale::Full
    }

    /// The full-resolution background's learning step, from the same pixels and at the same
    /// rate as the model's last one.
    fn learn_full(&mut self, bgr: &[u8]) {
        let k = self.opts.learn_every_frames.max(1);
        let rate = (k as f64 * self.rate_per_frame()).min(1.0);
        let Some(full) = &mut self.full_background else {
            return;
        };
        full.learn(
            bgr,
            rate,
            &self.learned_from_frame,
            self.proc.0,
            self.opts.scale.factor(),
        );
    }

    /// A blob's mask at full resolution: bilinear interpolation of its binary mask, at one half.
    fn full_mask(&self, blob: &Blob) -> Option<CropMask> {
        let f = self.opts.scale.factor();
        let (pw, _) = self.proc;
        let b = blob.bbox;
        // The blob's mask with a one-pixel margin, as 0/1.
        let (x0, y0) = (b.x0 as i64 - 1, b.y0 as i64 - 1);
        let (bw, bh) = ((b.x1 - b.x0 + 3) as usize, (b.y1 - b.y0 + 3) as usize);
        let mut m = vec![0f32; bw * bh];
        for_each_xy(&blob.pixels, pw, |x, y| {
            m[(y as i64 - y0) as usize * bw + (x as i64 - x0) as usize] = 1.0;
        });
        if f == 1 {
            let (w, h) = (b.x1 - b.x0 + 1, b.y1 - b.y0 + 1);
            let bits = (0..h as usize)
                .flat_map(|r| (0..w as usize).map(move |c| (r, c)))
                .map(|(r, c)| m[(r + 1) * bw + c + 1] > 0.0)
                .collect();
            return CropMask::from_bits(b, bits);
        }
        let (w, h) = self.size;
        let fb = PixelBox {
            x0: (b.x0 * f).saturating_sub(f / 2),
            y0: (b.y0 * f).saturating_sub(f / 2),
            x1: ((b.x1 + 1) * f + f / 2).min(w - 1),
            y1: ((b.y1 + 1) * f + f / 2).min(h - 1),
        };
        // Separable bilinear taps: per full-resolution column and row, the processing cell (in
        // the margin-padded window, clamped) and the fraction towards the next one.
        let ff = f as f32;
        let taps = |n0: u32, n1: u32, origin: i64, size: usize| -> Vec<(usize, usize, f32)> {
            (n0..=n1)
                .map(|v| {
                    let s = (v as f32 + 0.5) / ff - 0.5 - origin as f32;
                    let i = s.floor();
                    let t = s - i;
                    let clamp = |k: i64| k.clamp(0, size as i64 - 1) as usize;
                    (clamp(i as i64), clamp(i as i64 + 1), t)
                })
                .collect()
        };
        let cols = taps(fb.x0, fb.x1, x0, bw);
        let rows = taps(fb.y0, fb.y1, y0, bh);
        let fw = cols.len();
        let mut bits = vec![false; fw * rows.len()];
        let mut line = vec![0f32; bw];
        for (r, &(ia, ib, ty)) in rows.iter().enumerate() {
            let (ra, rb) = (&m[ia * bw..(ia + 1) * bw], &m[ib * bw..(ib + 1) * bw]);
            for ((o, a), c) in line.iter_mut().zip(ra).zip(rb) {
                *o = (1.0 - ty) * a + ty * c;
            }
            for (o, &(ja, jb, tx)) in bits[r * fw..(r + 1) * fw].iter_mut().zip(&cols) {
                *o = (1.0 - tx) * line[ja] + tx * line[jb] >= 0.5;
            }
        }
        CropMask::from_bits(fb, bits)
    }
}

impl MaskSource for BackgroundModel {
    fn half_frames_suffice(&self) -> bool {
        // The half-size decode rounds up; the model's half size rounds down: the same for even
        // sizes only. The edge refinement reads full frames.
        !self.refines_edges()
            && self.opts.scale == ProcessingScale::Half
            && self.size.0.div_ceil(2) == self.proc.0
            && self.size.1.div_ceil(2) == self.proc.1
    }

    fn describe(&self) -> String {
        format!(
            "background model (MOG2, {:?} resolution, {})",
            self.opts.scale,
            if self.prior.is_some() {
                "calibrated area prior"
            } else {
                "no calibration"
            }
        )
        .to_lowercase()
    }

    fn instances(&mut self, frame: &FrameRef) -> Result<Vec<Instance>, MaskError> {
        if (frame.width, frame.height) != self.size {
            return Err(MaskError::Frame {
                frame: frame.index,
                message: format!(
                    "frame is {}x{}, the model was made for {}x{}",
                    frame.width, frame.height, self.size.0, self.size.1
                ),
            });
        }
        let small = match frame.half_bgr {
            // Decoded at half size already: no full frame, no resize.
            Some(half)
                if self.opts.scale == ProcessingScale::Half
                    && half.len() == (self.proc.0 * self.proc.1 * 3) as usize =>
            {
                let m = Mat::new_rows_cols_with_data(
                    self.proc.1 as i32,
                    (self.proc.0 * 3) as i32,
                    half,
                )
                .map_err(cv_err)?;
                m.reshape(3, self.proc.1 as i32)
                    .map_err(cv_err)?
                    .try_clone()
                    .map_err(cv_err)?
            }
            _ => self.to_processing(frame.bgr)?,
        };
        let full_frame =
            self.refines_edges() && frame.bgr.len() == (self.size.0 * self.size.1 * 3) as usize;
        if full_frame && self.full_background.is_none() {
            self.full_background = Some(FullBackground::from_image(
                frame.bgr,
                self.size.0,
                self.size.1,
            ));
        }
        let blobs = if self.frames == 0 {
            // Nothing to compare with yet: the first frame starts the model.
            self.classify(&small, Some(1.0))?;
            self.background = self.mog.background_image();
            Vec::new()
        } else {
            let freeze = self.opts.freeze_under_road_users && !self.background.is_empty();
            // Frozen: classify without learning, learn from the masked copy below. Plain: MOG2
            // learns from the frame itself as it classifies.
            let rate = (!freeze).then(|| self.rate_per_frame());
            let fg = self.classify(&small, rate)?;
            if self.opts.learn_shadow_darkness {
                self.observe_shadows(&small, &fg)?;
            }
            let bin = self.clean(&fg)?;
            if let Some(d) = &mut self.decomposer {
                d.next_frame();
                d.set_colours(small.data_bytes().map_err(cv_err)?);
            }
            let blobs = self.blobs(&bin)?;
            if self
                .frames
                .is_multiple_of(self.opts.learn_every_frames.max(1) as u64)
            {
                if freeze {
                    self.learn(&small, &blobs)?;
                } else {
                    // Plain MOG2 learns from every pixel, road users' too: so does the
                    // full-resolution background.
                    let n = (self.proc.0 * self.proc.1) as usize;
                    self.learned_from_frame.clear();
                    self.learned_from_frame.resize(n, true);
                }
                if full_frame {
                    self.learn_full(frame.bgr);
                }
            }
            if self.frames.is_multiple_of(15) {
                if freeze {
                    // The model as this frame's learning step leaves it: taken in the next
                    // frame's pass, before anything reads it.
                    self.background_due = true;
                } else {
                    self.background = self.mog.background_image();
                }
            }
            blobs
        };
        self.frames += 1;
        self.learned += 1;
        let (masks, provenance): (Vec<CropMask>, Vec<Provenance>) = blobs
            .iter()
            .filter_map(|b| Some((self.full_mask(b)?, b.provenance)))
            .unzip();
        let refined: Vec<Option<CropMask>> = match (&self.full_background, full_frame) {
            (Some(full), true) => {
                let f = self.opts.scale.factor();
                let threshold = full
                    .noise_sigma_dn()
                    .map_or(self.opts.edge_threshold_dn, |s| {
                        self.opts
                            .edge_threshold_dn
                            .max(self.opts.edge_noise_sigmas * s as f64)
                    });
                (0..masks.len())
                    .map(|i| {
                        let others: Vec<&CropMask> = masks
                            .iter()
                            .enumerate()
                            .filter(|(j, o)| *j != i && o.bbox.near(&masks[i].bbox, f))
                            .map(|(_, o)| o)
                            .collect();
                        edges::refine(
                            &masks[i],
                            &others,
                            frame.bgr,
                            full,
                            f / 2,
                            threshold as f32,
                            self.shadow_tau_in_use as f32,
                        )
                    })
                    .collect()
            }
            _ => masks.into_iter().map(Some).collect(),
        };
        Ok(refined
            .into_iter()
            .zip(provenance)
            .filter_map(|(mask, provenance)| {
                Some(Instance {
                    class: None,
                    label: "foreground".into(),
                    score: 1.0,
                    mask: mask?,
                    track_id: None,
                    provenance,
                    embedding: None,
                })
            })
            .collect())
    }
}

/// Shadow pixels enclosed by a road user are its dark parts (windows, a dark roof or tyres,
/// which MOG2 takes for shadow over grey asphalt), not a shadow on the ground: a shadow-labelled
/// pixel becomes foreground when, along its row or its column, it lies between two pixels of the
/// *same* connected foreground component with nothing but shadow between them. A cast shadow on
/// the road lies beside the road user or between two of them (in a queue), so it stays a shadow.
///
/// `labels` is MOG2's output (0 background, 127 shadow, 255 foreground), `components` the
/// 8-connected component of each foreground pixel (0 elsewhere), `boxes[c - 1]` the bounding box
/// of component `c` (what OpenCV's component statistics give), `bin` the foreground (0 / 255),
/// all row-major `width` pixels wide; `bin` is updated in place.
///
/// Two pixels of component `c` and the run between them lie inside `c`'s box, so each
/// component's rows and columns are scanned within its box only (a pixel of another component
/// ends a run as background does): the work is the boxes' area, not the frame's.
pub fn sandwich_shadows(
    labels: &[u8],
    components: &[i32],
    boxes: &[PixelBox],
    bin: &mut [u8],
    width: usize,
) {
    const SHADOW: u8 = 127;
    let mut last_row: Vec<usize> = Vec::new();
    for (k, b) in boxes.iter().enumerate() {
        let c = k as i32 + 1;
        if b.x1 < b.x0 || b.y1 < b.y0 {
            continue;
        }
        let (x0, x1, y0, y1) = (b.x0 as usize, b.x1 as usize, b.y0 as usize, b.y1 as usize);
        // Rows: the last pixel of `c` in the row, if only shadow followed it.
        for y in y0..=y1 {
            let row = y * width;
            let mut last: Option<usize> = None;
            for x in x0..=x1 {
                let i = row + x;
                let ci = components[i];
                if ci == c {
                    if let Some(s) = last {
                        bin[row + s + 1..i].fill(255);
                    }
                    last = Some(x);
                } else if ci > 0 || labels[i] != SHADOW {
                    last = None;
                }
            }
        }
        // Columns, scanned row by row (cache-friendly): per column, the last row of `c`.
        last_row.clear();
        last_row.resize(x1 - x0 + 1, usize::MAX);
        for y in y0..=y1 {
            let row = y * width;
            for (x, last) in (x0..=x1).zip(last_row.iter_mut()) {
                let i = row + x;
                let ci = components[i];
                if ci == c {
                    if *last != usize::MAX {
                        for r in *last + 1..y {
                            bin[r * width + x] = 255;
                        }
                    }
                    *last = y;
                } else if ci > 0 || labels[i] != SHADOW {
                    *last = usize::MAX;
                }
            }
        }
    }
}

/// The 8-connected components of a binary image (labels `1..=n`, 0 the background, as
/// `CV_32S`) and their bounding boxes (`boxes[c - 1]`; empty, `x1 < x0`, for a label that does
/// not occur), from OpenCV's `connectedComponentsWithStats` (its statistics: `n + 1` rows of
/// left, top, width, height, area; row 0 the background).
fn components(bin: &Mat) -> Result<(Mat, Vec<PixelBox>), MaskError> {
    let (mut labels, mut stats, mut centroids) = (Mat::default(), Mat::default(), Mat::default());
    imgproc::connected_components_with_stats(
        bin,
        &mut labels,
        &mut stats,
        &mut centroids,
        8,
        cv::CV_32S,
    )
    .map_err(cv_err)?;
    let st: &[i32] = stats.data_typed().map_err(cv_err)?;
    let boxes = st
        .chunks_exact(5)
        .skip(1)
        .map(|r| {
            let (left, top, w, h) = (r[0], r[1], r[2], r[3]);
            if w <= 0 || h <= 0 {
                PixelBox {
                    x0: 1,
                    y0: 1,
                    x1: 0,
                    y1: 0,
                }
            } else {
                PixelBox {
                    x0: left as u32,
                    y0: top as u32,
                    x1: (left + w - 1) as u32,
                    y1: (top + h - 1) as u32,
                }
            }
        })
        .collect();
    Ok((labels, boxes))
}

/// One connected blob at processing resolution.
#[derive(Clone, Debug)]
struct Blob {
    /// Linear indices `y * width + x`.
    pixels: Vec<u32>,
    /// Width of the processing frame (for the indices).
    width: u32,
    bbox: PixelBox,
    provenance: Provenance,
}

impl Blob {
    fn new(pixels: Vec<u32>, width: u32) -> Blob {
        let mut b = PixelBox {
            x0: u32::MAX,
            y0: u32::MAX,
            x1: 0,
            y1: 0,
        };
        for_each_xy(&pixels, width, |x, y| {
            b.x0 = b.x0.min(x);
            b.y0 = b.y0.min(y);
            b.x1 = b.x1.max(x);
            b.y1 = b.y1.max(y);
        });
        Blob::with_box(pixels, width, b)
    }

    /// A blob whose bounding box is known (OpenCV's component statistics).
    fn with_box(pixels: Vec<u32>, width: u32, bbox: PixelBox) -> Blob {
        Blob {
            pixels,
            width,
            bbox,
            provenance: Provenance::Single,
        }
    }

    /// Full-resolution pixel of the blob's lowest point (bottom of the box, middle column): where
    /// a road user meets the ground.
    fn base_px(&self, f: f64) -> (f64, f64) {
        let b = self.bbox;
        (
            ((b.x0 + b.x1) as f64 / 2.0 + 0.5) * f - 0.5,
            (b.y1 as f64 + 1.0) * f - 0.5,
        )
    }

    /// A thin line rather than a body: it fills under 12 % of its box, and the box is not tiny.
    /// The edge of a long shadow, where JPEG's colour subsampling defeats the shadow test, comes
    /// out like this; no road user does (a pedestrian fills about half of its box, a bicyclist a
    /// third).
    fn is_line(&self) -> bool {
        let b = self.bbox;
        let box_area = ((b.x1 - b.x0 + 1) * (b.y1 - b.y0 + 1)) as usize;
        box_area >= 200 && self.pixels.len() * 100 < box_area * 12
    }

    /// Area over the area of its convex hull.
    fn solidity(&self) -> f64 {
        // The hull of the pixel squares is the hull of each row's outermost corners.
        let w = self.width;
        let b = self.bbox;
        let rows = (b.y1 - b.y0 + 1) as usize;
        let mut span = vec![(u32::MAX, 0u32); rows];
        for_each_xy(&self.pixels, w, |x, y| {
            let s = &mut span[(y - b.y0) as usize];
            s.0 = s.0.min(x);
            s.1 = s.1.max(x);
        });
        let mut pts = Vec::with_capacity(4 * rows);
        for (r, &(lo, hi)) in span.iter().enumerate() {
            if lo == u32::MAX {
                continue;
            }
            let y = (b.y0 as usize + r) as f64;
            for (x, dy) in [
                (lo as f64 - 0.5, -0.5),
                (lo as f64 - 0.5, 0.5),
                (hi as f64 + 0.5, -0.5),
                (hi as f64 + 0.5, 0.5),
            ] {
                pts.push(Vector2::new(x, y + dy));
            }
        }
        let hull = signed_area(&convex_hull(&pts)).abs();
        if hull <= 0.0 {
            1.0
        } else {
            (self.pixels.len() as f64 / hull).min(1.0)
        }
    }

    /// Splits the blob at necks (see the module comment); `plausible(area, x, y)` says whether a
    /// part of `area` processing pixels based at processing pixel `(x, y)` can be one road user.
    fn split(&self, plausible: &impl Fn(usize, f64, f64) -> bool) -> Vec<Blob> {
        let width = self.width;
        let b = self.bbox;
        let (bw, bh) = ((b.x1 - b.x0 + 3) as usize, (b.y1 - b.y0 + 3) as usize);
        // Each pixel's index in the blob's box with a one-pixel margin.
        let mut local = Vec::with_capacity(self.pixels.len());
        for_each_xy(&self.pixels, width, |x, y| {
            local.push((y - b.y0 + 1) as usize * bw + (x - b.x0 + 1) as usize)
        });
        let mut inside = vec![false; bw * bh];
        for &i in &local {
            inside[i] = true;
        }
        // Chamfer (3-4) distance to the outside, in processing pixels.
        let mut d = vec![0f32; bw * bh];
        for (i, v) in d.iter_mut().enumerate() {
            if inside[i] {
                *v = f32::INFINITY;
            }
        }
        for y in 1..bh - 1 {
            for x in 1..bw - 1 {
                let i = y * bw + x;
                if inside[i] {
                    let m = (d[i - 1] + 1.0)
                        .min(d[i - bw] + 1.0)
                        .min(d[i - bw - 1] + std::f32::consts::SQRT_2)
                        .min(d[i - bw + 1] + std::f32::consts::SQRT_2);
                    d[i] = d[i].min(m);
                }
            }
        }
        for y in (1..bh - 1).rev() {
            for x in (1..bw - 1).rev() {
                let i = y * bw + x;
                if inside[i] {
                    let m = (d[i + 1] + 1.0)
                        .min(d[i + bw] + 1.0)
                        .min(d[i + bw + 1] + std::f32::consts::SQRT_2)
                        .min(d[i + bw - 1] + std::f32::consts::SQRT_2);
                    d[i] = d[i].min(m);
                }
            }
        }
        let dmax = d
            .iter()
            .copied()
            .filter(|v| v.is_finite())
            .fold(0.0f32, f32::max);
        if dmax < 3.0 {
            return vec![self.clone()];
        }
        let neighbours = |i: usize| {
            [
                i - 1,
                i + 1,
                i - bw,
                i + bw,
                i - bw - 1,
                i - bw + 1,
                i + bw - 1,
                i + bw + 1,
            ]
        };
        // Depths in at most 8 steps (large blobs: a queue would otherwise be flooded dozens of
        // times per frame).
        let step = (dmax / 16.0).max(1.0);
        let mut t = 1.0f32;
        while t < 0.5 * dmax {
            // Most depths split nothing: counted first by runs, without flooding the cores.
            if deep_components(&d, bw, t, 2.0 * t + 1.0) < 2 {
                t += step;
                continue;
            }
            // Cores: components of d > t.
            let mut core = vec![0u32; bw * bh];
            let mut cores: Vec<(Vec<usize>, f32)> = Vec::new();
            for s in 0..bw * bh {
                if d[s] <= t || core[s] != 0 {
                    continue;
                }
                let id = cores.len() as u32 + 1;
                let mut stack = vec![s];
                core[s] = id;
                let (mut members, mut depth) = (Vec::new(), 0.0f32);
                while let Some(i) = stack.pop() {
                    members.push(i);
                    depth = depth.max(d[i]);
                    for j in neighbours(i) {
                        if d[j] > t && core[j] == 0 {
                            core[j] = id;
                            stack.push(j);
                        }
                    }
                }
                cores.push((members, depth));
            }
            // Deep cores only (twice the neck): shallow ones are bumps of the outline.
            let deep: Vec<usize> = (0..cores.len())
                .filter(|&c| cores[c].1 >= 2.0 * t + 1.0)
                .collect();
            if deep.len() >= 2 {
                // Grow the deep cores back over the blob, breadth first (geodesic nearest core).
                let mut owner = vec![0u32; bw * bh];
                let mut queue = VecDeque::new();
                for (k, &c) in deep.iter().enumerate() {
                    for &i in &cores[c].0 {
                        owner[i] = k as u32 + 1;
                        queue.push_back(i);
                    }
                }
                while let Some(i) = queue.pop_front() {
                    for j in neighbours(i) {
                        if inside[j] && owner[j] == 0 {
                            owner[j] = owner[i];
                            queue.push_back(j);
                        }
                    }
                }
                let mut parts: Vec<Vec<u32>> = vec![Vec::new(); deep.len()];
                for (&p, &i) in self.pixels.iter().zip(&local) {
                    let o = owner[i];
                    if o > 0 {
                        parts[o as usize - 1].push(p);
                    }
                }
                let blobs: Vec<Blob> = parts
                    .into_iter()
                    .filter(|p| !p.is_empty())
                    .map(|p| Blob::new(p, width))
                    .collect();
                if blobs.len() >= 2
                    && blobs.iter().all(|bl| {
                        let (x, y) = bl.base_px(1.0);
                        plausible(bl.pixels.len(), x, y) && bl.pixels.len() * 8 >= self.pixels.len()
                    })
                {
                    return blobs;
                }
            }
            t += step;
        }
        vec![self.clone()]
    }
}

/// The 8-connected components of the pixels where `d > t` (`d` row-major, `width` wide) whose
/// deepest pixel reaches `min_depth`: what [`Blob::split`]'s flood of the cores finds deep, by
/// runs of each row joined to the runs of the row above that touch them (a union-find over
/// runs: a blob's rows are a run or two where the flood visits every pixel and its eight
/// neighbours).
fn deep_components(d: &[f32], width: usize, t: f32, min_depth: f32) -> usize {
    fn root(parent: &mut [usize], mut i: usize) -> usize {
        while parent[i] != i {
            parent[i] = parent[parent[i]];
            i = parent[i];
        }
        i
    }
    let mut parent: Vec<usize> = Vec::new();
    let mut depth: Vec<f32> = Vec::new();
    // Runs as (first column, last column, id), of the row above and of this row.
    let mut above: Vec<(usize, usize, usize)> = Vec::new();
    let mut this: Vec<(usize, usize, usize)> = Vec::new();
    for row in d.chunks_exact(width) {
        this.clear();
        let mut x = 0;
        while x < width {
            if row[x] > t {
                let (x0, mut deepest) = (x, row[x]);
                while x < width && row[x] > t {
                    deepest = deepest.max(row[x]);
                    x += 1;
                }
                let id = parent.len();
                parent.push(id);
                depth.push(deepest);
                this.push((x0, x - 1, id));
            } else {
                x += 1;
            }
        }
        // A run touches a run of the row above that reaches within a column of it.
        let mut first = 0;
        for &(a, b, id) in &this {
            while first < above.len() && above[first].1 + 1 < a {
                first += 1;
            }
            let mut k = first;
            while k < above.len() && above[k].0 <= b + 1 {
                let (ra, rb) = (root(&mut parent, id), root(&mut parent, above[k].2));
                if ra != rb {
                    parent[ra] = rb;
                    depth[rb] = depth[rb].max(depth[ra]);
                }
                k += 1;
            }
        }
        std::mem::swap(&mut above, &mut this);
    }
    (0..parent.len())
        .filter(|&i| root(&mut parent, i) == i && depth[i] >= min_depth)
        .count()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shadow_darkness_peaks_at_the_cast_shadows() {
        let mut h = ShadowDarkness::new();
        assert_eq!(h.peak(), None, "no evidence yet");
        // Many cast-shadow pixels at 0.72-0.76, fewer dark road-user pixels at 0.5.
        for i in 0..6000 {
            h.add(0.72 + 0.01 * (i % 5) as f32);
        }
        for _ in 0..2000 {
            h.add(0.5);
        }
        let p = h.peak().unwrap();
        assert!((p - 0.74).abs() < 0.015, "{p}");
    }

    /// Component boxes by scanning (what OpenCV's statistics give).
    fn boxes_of(comps: &[i32], w: usize) -> Vec<PixelBox> {
        let n = comps.iter().copied().max().unwrap_or(0).max(0) as usize;
        let mut b = vec![
            PixelBox {
                x0: u32::MAX,
                y0: u32::MAX,
                x1: 0,
                y1: 0
            };
            n
        ];
        for (i, &c) in comps.iter().enumerate() {
            if c > 0 {
                let (x, y) = ((i % w) as u32, (i / w) as u32);
                let bb = &mut b[c as usize - 1];
                bb.x0 = bb.x0.min(x);
                bb.y0 = bb.y0.min(y);
                bb.x1 = bb.x1.max(x);
                bb.y1 = bb.y1.max(y);
            }
        }
        b
    }

    /// The whole-frame scan `sandwich_shadows` replaced: two passes over every pixel.
    fn sandwich_shadows_whole_frame(
        labels: &[u8],
        components: &[i32],
        bin: &mut [u8],
        width: usize,
        height: usize,
    ) {
        let mut fill = vec![false; width * height];
        for y in 0..height {
            let mut last: Option<(usize, i32)> = None;
            for x in 0..width {
                let i = y * width + x;
                let c = components[i];
                if c > 0 {
                    if let Some((s, cs)) = last {
                        if cs == c {
                            fill[y * width + s + 1..i]
                                .iter_mut()
                                .for_each(|f| *f = true);
                        }
                    }
                    last = Some((x, c));
                } else if labels[i] != 127 {
                    last = None;
                }
            }
        }
        let mut last_row = vec![usize::MAX; width];
        let mut last_comp = vec![0i32; width];
        for y in 0..height {
            for x in 0..width {
                let i = y * width + x;
                let c = components[i];
                if c > 0 {
                    if last_row[x] != usize::MAX && last_comp[x] == c {
                        for r in last_row[x] + 1..y {
                            fill[r * width + x] = true;
                        }
                    }
                    last_row[x] = y;
                    last_comp[x] = c;
                } else if labels[i] != 127 {
                    last_row[x] = usize::MAX;
                }
            }
        }
        for (b, f) in bin.iter_mut().zip(&fill) {
            if *f {
                *b = 255;
            }
        }
    }

    #[test]
    fn sandwich_within_component_boxes_equals_the_whole_frame_scan() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand::rngs::StdRng::seed_from_u64(5);
        for case in 0..200 {
            let (w, h) = (rng.gen_range(1..40usize), rng.gen_range(1..30usize));
            // Foreground rectangles of a few components (overlapping: later ones win), shadow
            // and background noise around them.
            let mut labels: Vec<u8> = (0..w * h)
                .map(|_| if rng.gen_bool(0.5) { 127 } else { 0 })
                .collect();
            let mut comps = vec![0i32; w * h];
            let n = rng.gen_range(0..6);
            for c in 1..=n {
                let (x0, y0) = (rng.gen_range(0..w), rng.gen_range(0..h));
                let (x1, y1) = (rng.gen_range(x0..w), rng.gen_range(y0..h));
                for y in y0..=y1 {
                    for x in x0..=x1 {
                        if rng.gen_bool(0.4) {
                            labels[y * w + x] = 255;
                            comps[y * w + x] = c;
                        }
                    }
                }
            }
            for i in 0..w * h {
                if comps[i] == 0 && labels[i] == 255 {
                    labels[i] = 127;
                }
            }
            let bin: Vec<u8> = labels
                .iter()
                .map(|&l| if l == 255 { 255 } else { 0 })
                .collect();
            let (mut a, mut b) = (bin.clone(), bin);
            sandwich_shadows(&labels, &comps, &boxes_of(&comps, w), &mut a, w);
            sandwich_shadows_whole_frame(&labels, &comps, &mut b, w, h);
            assert_eq!(a, b, "case {case}: {w}x{h}, {n} components");
        }
    }

    #[test]
    fn enclosed_shadow_is_taken_back_but_shadow_between_road_users_is_not() {
        // Row 1: fg(comp 1) shadow shadow fg(comp 1) | shadow | fg(comp 2) shadow fg(comp 3)
        let (w, h) = (9usize, 3usize);
        let mut labels = vec![0u8; w * h];
        let mut comps = vec![0i32; w * h];
        let row = [
            (255, 1),
            (127, 0),
            (127, 0),
            (255, 1),
            (127, 0),
            (255, 2),
            (127, 0),
            (255, 3),
            (0, 0),
        ];
        for (x, (l, c)) in row.iter().enumerate() {
            labels[w + x] = *l;
            comps[w + x] = *c;
        }
        // Column 8: fg comp 4 above and below a shadow pixel.
        for (y, (l, c)) in [(255u8, 4), (127, 0), (255, 4)].iter().enumerate() {
            labels[y * w + 8] = *l;
            comps[y * w + 8] = *c;
        }
        let mut bin: Vec<u8> = labels
            .iter()
            .map(|&l| if l == 255 { 255 } else { 0 })
            .collect();
        sandwich_shadows(&labels, &comps, &boxes_of(&comps, w), &mut bin, w);
        let got: Vec<bool> = (0..w).map(|x| bin[w + x] == 255).collect();
        assert_eq!(
            got,
            [true, true, true, true, false, true, false, true, true]
        );
        assert_eq!(bin[8], 255);
        assert_eq!(bin[2 * w + 8], 255);
    }

    /// The runs count the deep cores the flood finds: random depth fields (fixed seed), at
    /// every threshold.
    #[test]
    fn deep_components_by_runs_match_a_flood() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        for _ in 0..200 {
            let (w, h) = (rng.gen_range(3..25usize), rng.gen_range(3..25usize));
            let mut d = vec![0f32; w * h];
            for y in 1..h - 1 {
                for x in 1..w - 1 {
                    d[y * w + x] = if rng.gen_bool(0.3) {
                        0.0
                    } else {
                        rng.gen_range(0.0..8.0)
                    };
                }
            }
            for t in [0.5f32, 1.0, 2.0, 3.0] {
                let min_depth = 2.0 * t + 1.0;
                let mut seen = vec![false; w * h];
                let mut deep = 0;
                for s in 0..w * h {
                    if d[s] <= t || seen[s] {
                        continue;
                    }
                    seen[s] = true;
                    let (mut stack, mut deepest) = (vec![s], 0f32);
                    while let Some(i) = stack.pop() {
                        deepest = deepest.max(d[i]);
                        let (x, y) = ((i % w) as i64, (i / w) as i64);
                        for (dx, dy) in [
                            (-1, -1),
                            (0, -1),
                            (1, -1),
                            (-1, 0),
                            (1, 0),
                            (-1, 1),
                            (0, 1),
                            (1, 1),
                        ] {
                            let (u, v) = (x + dx, y + dy);
                            if u < 0 || v < 0 || u >= w as i64 || v >= h as i64 {
                                continue;
                            }
                            let j = v as usize * w + u as usize;
                            if d[j] > t && !seen[j] {
                                seen[j] = true;
                                stack.push(j);
                            }
                        }
                    }
                    deep += (deepest >= min_depth) as usize;
                }
                assert_eq!(deep_components(&d, w, t, min_depth), deep, "{w}x{h} at {t}");
            }
        }
    }

    #[test]
    fn two_discs_joined_by_a_neck_split_and_one_disc_does_not() {
        let (w, h) = (80u32, 40u32);
        let disc =
            |cx: i64, cy: i64, r: i64, x: i64, y: i64| (x - cx).pow(2) + (y - cy).pow(2) <= r * r;
        let two: Vec<u32> = (0..w * h)
            .filter(|&p| {
                let (x, y) = ((p % w) as i64, (p / w) as i64);
                disc(20, 20, 12, x, y)
                    || disc(52, 20, 12, x, y)
                    || ((30..=44).contains(&x) && (19..=21).contains(&y))
            })
            .collect();
        let blob = Blob::new(two, w);
        let parts = blob.split(&|a, _, _| a > 50);
        assert_eq!(parts.len(), 2);
        let total: usize = parts.iter().map(|p| p.pixels.len()).sum();
        assert_eq!(total, blob.pixels.len(), "every pixel goes to a part");
        let one: Vec<u32> = (0..w * h)
            .filter(|&p| disc(40, 20, 15, (p % w) as i64, (p / w) as i64))
            .collect();
        assert_eq!(Blob::new(one, w).split(&|a, _, _| a > 50).len(), 1);
        // Parts that are not plausible road users are not split off.
        assert_eq!(blob.split(&|a, _, _| a > 10_000).len(), 1);
        assert!(blob.solidity() < 0.8);
    }
}
