//! YOLOv8 / YOLO11 segmentation and detection exports through ONNX Runtime (`ort`).
//!
//! Outputs of an Ultralytics export (no NMS inside, `nms=False`):
//! - `output0` `[1, 4 + nc + nm, N]`: per anchor the box `cx, cy, w, h` in input pixels, `nc`
//!   class scores (already sigmoid) and `nm` mask coefficients (32 for seg models, 0 for
//!   detectors);
//! - `output1` `[1, nm, H/4, W/4]`: mask prototypes (seg models only).
//!
//! The decode follows Ultralytics' `predict`: letterbox (resize keeping the aspect ratio with
//! bilinear interpolation, pad with grey 114 to the input size, centred), confidence threshold
//! on the best class, class-aware NMS (boxes of different classes never suppress each other),
//! the `max_det` best kept. A mask is `sigmoid(coefficients . prototypes) > 0.5`, i.e. the
//! linear combination `> 0`, cropped to the box. Ultralytics upsamples the prototype logits to the
//! input size, thresholds, then resizes the binary input-size mask to the image; here each image
//! pixel's centre is mapped through the letterbox to prototype coordinates and the logits are
//! interpolated there once (bilinear, half-pixel centres), which is the same surface without the
//! second resampling of a binary image: edges agree to a pixel (the test against the numpy
//! reference `tools/yolo_seg_reference.py` on a real model measures it).
//!
//! Class names come from the model's metadata (`names`, a Python dict literal written by
//! Ultralytics) and go through [`ClassMap`]; a person on a bicycle or motorcycle becomes one
//! rider ([`super::merge_riders`]).
//!
//! ONNX Runtime is loaded at run time from `ORT_DYLIB_PATH` (the `libonnxruntime.so` of the PyPI
//! wheel `onnxruntime==1.32.0`, installed by `tools/setup.sh`). The CUDA execution provider
//! is used when the runtime has it (`onnxruntime-gpu`), the CPU otherwise (or with `--cpu`).

use super::background::BackgroundModel;
use super::{ClassMap, CropMask, FrameRef, Instance, LabelKind, MaskError, MaskSource, Provenance};
use crate::formats::rle::PixelBox;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// Settings of the model.
#[derive(Clone, Debug, PartialEq)]
pub struct YoloOptions {
    /// Minimum best-class score.
    pub conf_threshold: f32,
    /// NMS IoU threshold (same class).
    pub iou_threshold: f32,
    /// Most detections kept per frame.
    pub max_det: usize,
    /// The model's class names mapped to the road-user classes.
    pub classes: ClassMap,
    /// Use the CUDA execution provider when the runtime has it (the PyPI `onnxruntime` wheel
    /// does not; `onnxruntime-gpu` does), else the CPU.
    pub cuda: bool,
    /// Intra-op threads (0: ONNX Runtime's default).
    pub threads: usize,
}

impl Default for YoloOptions {
    fn default() -> Self {
        YoloOptions {
            conf_threshold: 0.25,
            iou_threshold: 0.7,
            max_det: 300,
            classes: ClassMap::default(),
            cuda: true,
            threads: 0,
        }
    }
}

/// The letterbox of one image into the network input.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Letterbox {
    /// Image width, pixels.
    pub src_w: u32,
    /// Image height, pixels.
    pub src_h: u32,
    /// Network input width, pixels.
    pub in_w: u32,
    /// Network input height, pixels.
    pub in_h: u32,
    /// Input pixels per image pixel.
    pub gain: f64,
    /// Left and top padding, input pixels.
    pub pad_x: u32,
    /// ... top padding, input pixels.
    pub pad_y: u32,
    /// Size of the resized image inside the input.
    pub new_w: u32,
    /// ... and its height.
    pub new_h: u32,
}

impl Letterbox {
    /// Ultralytics' `LetterBox(auto=False, center=True)`.
    pub fn new(src_w: u32, src_h: u32, in_w: u32, in_h: u32) -> Letterbox {
        let gain = (in_h as f64 / src_h as f64).min(in_w as f64 / src_w as f64);
        let new_w = (src_w as f64 * gain).round() as u32;
        let new_h = (src_h as f64 * gain).round() as u32;
        let dw = (in_w - new_w) as f64 / 2.0;
        let dh = (in_h - new_h) as f64 / 2.0;
        Letterbox {
            src_w,
            src_h,
            in_w,
            in_h,
            gain,
            pad_x: (dw - 0.1).round() as u32,
            pad_y: (dh - 0.1).round() as u32,
            new_w,
            new_h,
        }
    }

    /// An input-pixel x (continuous, pixel centres at integers) to image pixels.
    pub fn to_image_x(&self, x: f64) -> f64 {
        (x - self.pad_x as f64) / self.gain
    }
    /// An input-pixel y to image pixels.
    pub fn to_image_y(&self, y: f64) -> f64 {
        (y - self.pad_y as f64) / self.gain
    }

    /// The network input: RGB, 0..1, planar `[3, in_h, in_w]`, grey 114 padding; the resize is
    /// OpenCV's bilinear `INTER_LINEAR` as in Ultralytics.
    pub fn input_tensor(&self, bgr: &[u8]) -> Result<Vec<f32>, MaskError> {
        use opencv::core::{Mat, Size};
        use opencv::prelude::*;
        let m = Mat::new_rows_cols_with_data(self.src_h as i32, (self.src_w * 3) as i32, bgr)?;
        let m = m.reshape(3, self.src_h as i32)?;
        let mut r = Mat::default();
        opencv::imgproc::resize(
            &m,
            &mut r,
            Size::new(self.new_w as i32, self.new_h as i32),
            0.0,
            0.0,
            opencv::imgproc::INTER_LINEAR,
        )?;
        let px: &[u8] = r.data_bytes()?;
        let (iw, ih) = (self.in_w as usize, self.in_h as usize);
        let plane = iw * ih;
        let mut t = vec![114.0 / 255.0; 3 * plane];
        for y in 0..self.new_h as usize {
            let row = (y + self.pad_y as usize) * iw + self.pad_x as usize;
            for x in 0..self.new_w as usize {
                let s = (y * self.new_w as usize + x) * 3;
                let d = row + x;
                t[d] = px[s + 2] as f32 / 255.0;
                t[plane + d] = px[s + 1] as f32 / 255.0;
                t[2 * plane + d] = px[s] as f32 / 255.0;
            }
        }
        Ok(t)
    }
}

/// One detection after NMS, in input pixels.
#[derive(Clone, Debug, PartialEq)]
pub struct Detection {
    /// `x1, y1, x2, y2` in input pixels.
    pub xyxy: [f32; 4],
    /// The best class's score.
    pub score: f32,
    /// The best class's index in the model's names.
    pub class_index: usize,
    /// Mask coefficients (empty for a detection model).
    pub coefficients: Vec<f32>,
}

fn iou_xyxy(a: &[f32; 4], b: &[f32; 4]) -> f32 {
    let iw = (a[2].min(b[2]) - a[0].max(b[0])).max(0.0);
    let ih = (a[3].min(b[3]) - a[1].max(b[1])).max(0.0);
    let inter = iw * ih;
    let area = |r: &[f32; 4]| (r[2] - r[0]).max(0.0) * (r[3] - r[1]).max(0.0);
    inter / (area(a) + area(b) - inter + 1e-9)
}

/// Decodes `output0` (`[4 + nc + nm, n]`, row-major, batch dimension dropped): threshold,
/// class-aware NMS, the `max_det` best by score.
pub fn decode(
    pred: &[f32],
    rows: usize,
    n: usize,
    nc: usize,
    opts: &YoloOptions,
) -> Vec<Detection> {
    assert_eq!(pred.len(), rows * n);
    let nm = rows - 4 - nc;
    let at = |r: usize, j: usize| pred[r * n + j];
    let mut cands: Vec<Detection> = Vec::new();
    for j in 0..n {
        let (mut best, mut score) = (0usize, f32::NEG_INFINITY);
        for c in 0..nc {
            let s = at(4 + c, j);
            if s > score {
                best = c;
                score = s;
            }
        }
        if score <= opts.conf_threshold {
            continue;
        }
        let (cx, cy, w, h) = (at(0, j), at(1, j), at(2, j), at(3, j));
        cands.push(Detection {
            xyxy: [cx - w / 2.0, cy - h / 2.0, cx + w / 2.0, cy + h / 2.0],
            score,
            class_index: best,
            coefficients: (0..nm).map(|m| at(4 + nc + m, j)).collect(),
        });
    }
    // Highest score first; ties by anchor order (stable sort), as torchvision's NMS.
    cands.sort_by(|a, b| b.score.total_cmp(&a.score));
    let mut keep: Vec<Detection> = Vec::new();
    for d in cands {
        if keep.len() >= opts.max_det {
            break;
        }
        if keep.iter().any(|k| {
            k.class_index == d.class_index && iou_xyxy(&k.xyxy, &d.xyxy) > opts.iou_threshold
        }) {
            continue;
        }
        keep.push(d);
    }
    keep
}

/// Mask prototypes `[nm, ph, pw]`.
pub struct Prototypes<'a> {
    /// The prototypes, row-major `[nm, ph, pw]`.
    pub data: &'a [f32],
    /// Prototypes.
    pub nm: usize,
    /// Their height.
    pub ph: usize,
    /// Their width.
    pub pw: usize,
}

/// A detection's box in image pixels, clipped (Ultralytics' `scale_boxes`), `x1, y1, x2, y2`.
pub fn image_box(det: &Detection, lb: &Letterbox) -> [f64; 4] {
    let b = det.xyxy;
    [
        lb.to_image_x(b[0] as f64).clamp(0.0, lb.src_w as f64),
        lb.to_image_y(b[1] as f64).clamp(0.0, lb.src_h as f64),
        lb.to_image_x(b[2] as f64).clamp(0.0, lb.src_w as f64),
        lb.to_image_y(b[3] as f64).clamp(0.0, lb.src_h as f64),
    ]
}

/// A detection's mask on the image (see the module comment); `None` when empty.
pub fn image_mask(det: &Detection, protos: &Prototypes, lb: &Letterbox) -> Option<CropMask> {
    let PixelBox { x0, y0, x1, y1 } = pixels_in_box(&image_box(det, lb), lb.src_w, lb.src_h)?;
    let (pw, ph) = (protos.pw, protos.ph);
    let plane = pw * ph;
    // Logits on the prototype grid over the box's footprint (with a margin for interpolation).
    let sx = pw as f64 / lb.in_w as f64;
    let sy = ph as f64 / lb.in_h as f64;
    let to_proto_x = |x: f64| (x * lb.gain + lb.pad_x as f64 + 0.5) * sx - 0.5;
    let to_proto_y = |y: f64| (y * lb.gain + lb.pad_y as f64 + 0.5) * sy - 0.5;
    let gx0 = (to_proto_x(x0 as f64).floor() as i64).clamp(0, pw as i64 - 1) as usize;
    let gx1 = (to_proto_x(x1 as f64).ceil() as i64 + 1).clamp(0, pw as i64 - 1) as usize;
    let gy0 = (to_proto_y(y0 as f64).floor() as i64).clamp(0, ph as i64 - 1) as usize;
    let gy1 = (to_proto_y(y1 as f64).ceil() as i64 + 1).clamp(0, ph as i64 - 1) as usize;
    let gw = gx1 - gx0 + 1;
    let mut logits = vec![0f32; gw * (gy1 - gy0 + 1)];
    for (m, c) in det.coefficients.iter().enumerate().take(protos.nm) {
        let p = &protos.data[m * plane..(m + 1) * plane];
        for gy in gy0..=gy1 {
            let row = &p[gy * pw + gx0..gy * pw + gx1 + 1];
            let out = &mut logits[(gy - gy0) * gw..(gy - gy0 + 1) * gw];
            for (o, v) in out.iter_mut().zip(row) {
                *o += c * v;
            }
        }
    }
    // Separable bilinear weights: per image column and row, the prototype cell (relative to the
    // logits window, clamped at the grid's edges) and the fraction towards the next one.
    let taps =
        |n0: u32, n1: u32, to_proto: &dyn Fn(f64) -> f64, g0: usize, g1: usize, size: usize| {
            (n0..=n1)
                .map(|v| {
                    let p = to_proto(v as f64);
                    let i = p.floor();
                    let t = (p - i) as f32;
                    let clamp = |k: i64| (k.clamp(0, size as i64 - 1) as usize).clamp(g0, g1) - g0;
                    (clamp(i as i64), clamp(i as i64 + 1), t)
                })
                .collect::<Vec<_>>()
        };
    let cols = taps(x0, x1, &to_proto_x, gx0, gx1, pw);
    let rows = taps(y0, y1, &to_proto_y, gy0, gy1, ph);
    let (bw, bh) = ((x1 - x0 + 1) as usize, (y1 - y0 + 1) as usize);
    let mut bits = vec![false; bw * bh];
    let mut row_vals = vec![0f32; gw];
    for (r, &(ia, ib, ty)) in rows.iter().enumerate() {
        let (ra, rb) = (
            &logits[ia * gw..(ia + 1) * gw],
            &logits[ib * gw..(ib + 1) * gw],
        );
        for ((o, a), b) in row_vals.iter_mut().zip(ra).zip(rb) {
            *o = (1.0 - ty) * a + ty * b;
        }
        let out = &mut bits[r * bw..(r + 1) * bw];
        for (o, &(ja, jb, tx)) in out.iter_mut().zip(&cols) {
            *o = (1.0 - tx) * row_vals[ja] + tx * row_vals[jb] > 0.0;
        }
    }
    CropMask::from_bits(PixelBox { x0, y0, x1, y1 }, bits)
}

/// The pixels whose centres lie in a box `x1, y1, x2, y2` (image pixels; Ultralytics' crop:
/// `x1 <= c < x2`), clipped to a `w x h` image; `None` when none does.
fn pixels_in_box(b: &[f64; 4], w: u32, h: u32) -> Option<PixelBox> {
    let x0 = b[0].ceil().max(0.0) as u32;
    let y0 = b[1].ceil().max(0.0) as u32;
    let x1 = (b[2].ceil() as i64 - 1).clamp(0, w as i64 - 1) as u32;
    let y1 = (b[3].ceil() as i64 - 1).clamp(0, h as i64 - 1) as u32;
    (x1 >= x0 && y1 >= y0).then_some(PixelBox { x0, y0, x1, y1 })
}

/// Parses Ultralytics' `names` metadata, a Python dict literal (`{0: 'person', 1: 'bicycle'}`).
pub fn parse_names(s: &str) -> Result<Vec<String>, String> {
    let inner = s
        .trim()
        .strip_prefix('{')
        .and_then(|t| t.strip_suffix('}'))
        .ok_or_else(|| format!("names {s:?} is not a dict literal"))?;
    let mut out: Vec<(usize, String)> = Vec::new();
    let mut rest = inner.trim();
    while !rest.is_empty() {
        let (k, after) = rest
            .split_once(':')
            .ok_or_else(|| format!("names: expected 'index: name' at {rest:?}"))?;
        let k: usize = k
            .trim()
            .parse()
            .map_err(|_| format!("names: {k:?} is not a class index"))?;
        let after = after.trim_start();
        let q = after
            .chars()
            .next()
            .filter(|c| *c == '\'' || *c == '"')
            .ok_or_else(|| format!("names: expected a quoted name at {after:?}"))?;
        let body = &after[1..];
        let end = body
            .find(q)
            .ok_or_else(|| format!("names: unterminated name at {after:?}"))?;
        out.push((k, body[..end].to_string()));
        rest = body[end + 1..]
            .trim_start()
            .trim_start_matches(',')
            .trim_start();
    }
    out.sort();
    for (i, (k, _)) in out.iter().enumerate() {
        if *k != i {
            return Err(format!("names: class indices are not 0..{}", out.len()));
        }
    }
    Ok(out.into_iter().map(|(_, n)| n).collect())
}

static ENVIRONMENT: OnceLock<Result<ort::environment::Environment, String>> = OnceLock::new();

/// Loads ONNX Runtime from `ORT_DYLIB_PATH`, once per process.
pub(crate) fn environment() -> Result<&'static ort::environment::Environment, MaskError> {
    ENVIRONMENT
        .get_or_init(|| {
            const HOW: &str = "ONNX Runtime is the shared library of the PyPI wheel onnxruntime==1.32.0: run tools/setup.sh (it installs it into .venv and writes tools/env.sh), then `. tools/env.sh`, or set ORT_DYLIB_PATH to a libonnxruntime.so yourself";
            let path = std::env::var_os("ORT_DYLIB_PATH")
                .map(PathBuf::from)
                .ok_or_else(|| format!("ORT_DYLIB_PATH is not set. {HOW}"))?;
            if !path.exists() {
                return Err(format!("ORT_DYLIB_PATH={} does not exist. {HOW}", path.display()));
            }
            ort::init_from(&path)
                .map_err(|e| format!("cannot load {}: {e}. {HOW}", path.display()))?
                .with_name("roadtwin")
                .build()
                .map_err(|e| format!("cannot start ONNX Runtime from {}: {e}", path.display()))
        })
        .as_ref()
        .map_err(|e| MaskError::Onnx(e.clone()))
}

/// A detection with its box (`x1, y1, x2, y2`) and mask (`None` for detectors) in image pixels.
pub type ImageDetection = (Detection, [f64; 4], Option<CropMask>);

/// A YOLO segmentation (or detection) model.
pub struct YoloSeg {
    path: PathBuf,
    session: ort::session::Session,
    input_name: String,
    in_w: u32,
    in_h: u32,
    names: Vec<String>,
    has_masks: bool,
    /// The execution provider in use.
    pub provider: &'static str,
    opts: YoloOptions,
    /// Seconds of the last frame outside `session.run` (letterbox, decode, masks).
    pub last_overhead_s: f64,
    /// Seconds of the last frame inside `session.run`.
    pub last_run_s: f64,
}

/// An ONNX Runtime session of the model at `path` (`threads` intra-op threads, 0: the
/// runtime's default; CUDA when `cuda` and the runtime has it), its first input's name and
/// shape, and the execution provider in use. `what` names the model in the error of a
/// missing file.
pub(crate) fn open_session(
    path: &Path,
    what: &str,
    threads: usize,
    cuda: bool,
) -> Result<(ort::session::Session, String, Vec<i64>, &'static str), MaskError> {
    let file_err = |m: String| MaskError::File {
        path: path.to_path_buf(),
        message: m,
    };
    if !path.exists() {
        return Err(file_err(format!("{what} does not exist")));
    }
    let env = environment()?;
    let oe = |e: ort::Error| file_err(e.to_string());
    let mut b = ort::session::Session::builder(env).map_err(oe)?;
    if threads > 0 {
        b = b
            .with_intra_threads(threads)
            .map_err(|e| file_err(e.to_string()))?;
    }
    use ort::ep::ExecutionProvider;
    let cuda = cuda && ort::ep::CUDA::is_available().unwrap_or(false);
    if cuda {
        b = b
            .with_execution_providers([ort::ep::CUDA::default().build()])
            .map_err(|e| file_err(e.to_string()))?;
    }
    let session = b.commit_from_file(path).map_err(oe)?;
    let input = session
        .inputs()
        .first()
        .ok_or_else(|| file_err("the model has no input".into()))?;
    let input_name = input.name().to_string();
    let shape: Vec<i64> = input
        .dtype()
        .tensor_shape()
        .map(|s| s.iter().copied().collect())
        .unwrap_or_default();
    if session.outputs().is_empty() {
        return Err(file_err("the model has no output".into()));
    }
    Ok((
        session,
        input_name,
        shape,
        if cuda { "CUDA" } else { "CPU" },
    ))
}

impl YoloSeg {
    /// Opens the model at `path` (ONNX Runtime from `ORT_DYLIB_PATH`).
    pub fn open(path: &Path, opts: YoloOptions) -> Result<YoloSeg, MaskError> {
        let file_err = |m: String| MaskError::File {
            path: path.to_path_buf(),
            message: m,
        };
        let oe = |e: ort::Error| file_err(e.to_string());
        let (session, input_name, shape, provider) =
            open_session(path, "the model file", opts.threads, opts.cuda)?;
        let meta = session.metadata().map_err(oe)?;
        let names = match meta.custom("names") {
            Some(s) => parse_names(&s).map_err(file_err)?,
            None => {
                return Err(file_err(
                    "no 'names' in the model's metadata: is this an Ultralytics YOLO export?"
                        .into(),
                ))
            }
        };
        let imgsz: Option<Vec<u32>> = meta.custom("imgsz").map(|s| {
            s.trim_matches(|c| c == '[' || c == ']')
                .split(',')
                .filter_map(|v| v.trim().parse().ok())
                .collect()
        });
        drop(meta);
        let (in_h, in_w) = match (shape.as_slice(), imgsz.as_deref()) {
            ([1, 3, h, w], _) if *h > 0 && *w > 0 => (*h as u32, *w as u32),
            (_, Some([h, w])) => (*h, *w),
            _ => (640, 640),
        };
        let outs: Vec<String> = session
            .outputs()
            .iter()
            .map(|o| o.name().to_string())
            .collect();
        let has_masks = outs.len() >= 2;
        Ok(YoloSeg {
            path: path.to_path_buf(),
            session,
            input_name,
            in_w,
            in_h,
            names,
            has_masks,
            provider,
            opts,
            last_overhead_s: 0.0,
            last_run_s: 0.0,
        })
    }

    /// The model's class names, by index.
    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// Whether the model has a mask head (segmentation, not detection).
    pub fn has_masks(&self) -> bool {
        self.has_masks
    }

    /// Detections of one frame with their image-space boxes and masks (`None` for detectors),
    /// before class mapping.
    pub fn detect(&mut self, frame: &FrameRef) -> Result<Vec<ImageDetection>, MaskError> {
        let t0 = std::time::Instant::now();
        let lb = Letterbox::new(frame.width, frame.height, self.in_w, self.in_h);
        let input = lb.input_tensor(frame.bgr)?;
        let tensor = ort::value::Tensor::from_array((
            [1usize, 3, self.in_h as usize, self.in_w as usize],
            input,
        ))
        .map_err(|e| MaskError::Onnx(e.to_string()))?;
        let pre_s = t0.elapsed().as_secs_f64();
        let t1 = std::time::Instant::now();
        let outputs = self
            .session
            .run(ort::inputs![self.input_name.as_str() => tensor])
            .map_err(|e| MaskError::Frame {
                frame: frame.index,
                message: e.to_string(),
            })?;
        self.last_run_s = t1.elapsed().as_secs_f64();
        let t2 = std::time::Instant::now();
        let bad = |m: String| MaskError::Frame {
            frame: frame.index,
            message: m,
        };
        let (shape0, pred) = outputs[0]
            .try_extract_tensor::<f32>()
            .map_err(|e| bad(format!("output0: {e} (float32 outputs are expected)")))?;
        let dims0: Vec<i64> = shape0.iter().copied().collect();
        let [1, rows, n] = dims0[..] else {
            return Err(bad(format!(
                "output0 has shape {dims0:?}, expected [1, 4 + nc + nm, N]"
            )));
        };
        let (rows, n) = (rows as usize, n as usize);
        let nc = self.names.len();
        if rows < 4 + nc {
            return Err(bad(format!(
                "output0 has {rows} rows, fewer than 4 + {nc} classes in the metadata"
            )));
        }
        let dets = decode(pred, rows, n, nc, &self.opts);
        let mut out = Vec::with_capacity(dets.len());
        if self.has_masks && rows > 4 + nc {
            let (shape1, proto) = outputs[1]
                .try_extract_tensor::<f32>()
                .map_err(|e| bad(format!("output1: {e}")))?;
            let d1: Vec<i64> = shape1.iter().copied().collect();
            let [1, nm, ph, pw] = d1[..] else {
                return Err(bad(format!(
                    "output1 has shape {d1:?}, expected [1, nm, H/4, W/4]"
                )));
            };
            if nm as usize != rows - 4 - nc {
                return Err(bad(format!(
                    "output1 has {nm} prototypes but output0 {} coefficients",
                    rows - 4 - nc
                )));
            }
            let protos = Prototypes {
                data: proto,
                nm: nm as usize,
                ph: ph as usize,
                pw: pw as usize,
            };
            for d in dets {
                let m = image_mask(&d, &protos, &lb);
                let b = image_box(&d, &lb);
                out.push((d, b, m));
            }
        } else {
            for d in dets {
                let b = image_box(&d, &lb);
                out.push((d, b, None));
            }
        }
        self.last_overhead_s = pre_s + t2.elapsed().as_secs_f64();
        Ok(out)
    }

    /// A detection with its mask as an instance, with what its label stands for (riders are
    /// resolved afterwards by [`super::merge_riders`]).
    fn labelled(&self, d: &Detection, mask: CropMask) -> (LabelKind, Instance) {
        let label = self.names[d.class_index].clone();
        let kind = self.opts.classes.lookup(&label);
        (
            kind,
            Instance {
                class: None,
                label,
                score: d.score,
                mask,
                track_id: None,
                provenance: Provenance::Single,
                embedding: None,
            },
        )
    }
}

/// The filled box of a detector's detection, as a mask.
fn box_mask(b: &[f64; 4], w: u32, h: u32) -> Option<CropMask> {
    CropMask::from_fn(pixels_in_box(b, w, h)?, |_, _| true)
}

impl MaskSource for YoloSeg {
    fn describe(&self) -> String {
        format!(
            "ONNX {} {} ({} classes, {}x{})",
            if self.has_masks {
                "segmentation"
            } else {
                "detector"
            },
            self.path.display(),
            self.names.len(),
            self.in_w,
            self.in_h
        )
    }

    fn instances(&mut self, frame: &FrameRef) -> Result<Vec<Instance>, MaskError> {
        let dets = self.detect(frame)?;
        let mut labelled = Vec::with_capacity(dets.len());
        for (d, b, m) in dets {
            let Some(mask) = m.or_else(|| box_mask(&b, frame.width, frame.height)) else {
                continue;
            };
            labelled.push(self.labelled(&d, mask));
        }
        Ok(super::merge_riders(labelled))
    }
}

/// A detector's class and box with the background model's silhouette: each detection's mask is
/// the background model's foreground inside its box. A detection with no foreground inside
/// (a parked vehicle absorbed into the background, or a false detection) is dropped; foreground
/// outside every box is dropped too.
pub struct DetectorWithBackground {
    /// The detector.
    pub detector: YoloSeg,
    /// The background model whose foreground gives the silhouettes.
    pub background: BackgroundModel,
}

impl MaskSource for DetectorWithBackground {
    fn describe(&self) -> String {
        format!(
            "{} with {}",
            self.detector.describe(),
            self.background.describe()
        )
    }

    fn instances(&mut self, frame: &FrameRef) -> Result<Vec<Instance>, MaskError> {
        let fg = self.background.instances(frame)?;
        let dets = self.detector.detect(frame)?;
        let mut labelled = Vec::with_capacity(dets.len());
        for (d, b, _) in dets {
            let Some(bb) = pixels_in_box(&b, frame.width, frame.height) else {
                continue;
            };
            let mask = CropMask::from_fn(bb, |x, y| fg.iter().any(|f| f.mask.get(x, y)));
            let Some(mask) = mask else { continue };
            labelled.push(self.detector.labelled(&d, mask));
        }
        Ok(super::merge_riders(labelled))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn letterbox_matches_ultralytics_padding() {
        // 1080p into 640: gain 1/3, 640x360, 140 px bars top and bottom.
        let lb = Letterbox::new(1920, 1080, 640, 640);
        assert_eq!((lb.new_w, lb.new_h, lb.pad_x, lb.pad_y), (640, 360, 0, 140));
        // bus.jpg (810x1080): 480x640, bars of 80 left and right.
        let lb = Letterbox::new(810, 1080, 640, 640);
        assert_eq!((lb.new_w, lb.new_h, lb.pad_x, lb.pad_y), (480, 640, 80, 0));
        assert!((lb.to_image_x(80.0)).abs() < 1e-12);
        // Odd padding: Ultralytics rounds (dw - 0.1) for the left bar.
        let lb = Letterbox::new(100, 61, 64, 64);
        assert_eq!((lb.new_w, lb.new_h, lb.pad_y), (64, 39, 12));
    }

    #[test]
    fn decode_thresholds_and_suppresses_per_class() {
        // 5 anchors, 2 classes, no masks: rows cx, cy, w, h, s0, s1.
        let anchors = [
            [50.0, 50.0, 20.0, 20.0, 0.9, 0.0],
            [51.0, 50.0, 20.0, 20.0, 0.8, 0.0], // same class, overlaps: suppressed
            [51.0, 50.0, 20.0, 20.0, 0.0, 0.7], // other class: kept
            [150.0, 50.0, 20.0, 20.0, 0.3, 0.0],
            [250.0, 50.0, 20.0, 20.0, 0.2, 0.1], // below threshold
        ];
        let n = anchors.len();
        let mut pred = vec![0f32; 6 * n];
        for (j, a) in anchors.iter().enumerate() {
            for r in 0..6 {
                pred[r * n + j] = a[r];
            }
        }
        let d = decode(&pred, 6, n, 2, &YoloOptions::default());
        let got: Vec<(usize, f32)> = d.iter().map(|d| (d.class_index, d.score)).collect();
        assert_eq!(got, vec![(0, 0.9), (1, 0.7), (0, 0.3)]);
        assert_eq!(d[0].xyxy, [40.0, 40.0, 60.0, 60.0]);
        let top1 = decode(
            &pred,
            6,
            n,
            2,
            &YoloOptions {
                max_det: 1,
                ..Default::default()
            },
        );
        assert_eq!(top1.len(), 1);
    }

    #[test]
    fn masks_come_from_prototypes_inside_the_box() {
        // One prototype: +1 on the left half of the 16x16 grid, -1 on the right.
        let (pw, ph) = (16usize, 16usize);
        let data: Vec<f32> = (0..pw * ph)
            .map(|i| if i % pw < 8 { 1.0 } else { -1.0 })
            .collect();
        let protos = Prototypes {
            data: &data,
            nm: 1,
            ph,
            pw,
        };
        // Input 64x64, image 64x64 (no letterbox).
        let lb = Letterbox::new(64, 64, 64, 64);
        let det = Detection {
            xyxy: [8.0, 8.0, 56.0, 40.0],
            score: 0.9,
            class_index: 0,
            coefficients: vec![2.0],
        };
        let m = image_mask(&det, &protos, &lb).expect("mask");
        // Inside the box and left of x = 32 (the prototype edge at 8 proto px = 32 input px).
        assert_eq!(
            m.bbox,
            PixelBox {
                x0: 8,
                y0: 8,
                x1: 31,
                y1: 39
            }
        );
        assert_eq!(m.area(), 24 * 32);
        let neg = Detection {
            coefficients: vec![-2.0],
            ..det
        };
        assert_eq!(image_mask(&neg, &protos, &lb).expect("mask").bbox.x0, 32);
    }

    #[test]
    fn names_metadata_parses() -> Result<(), String> {
        assert_eq!(
            parse_names("{0: 'bick', 1: 'bus', 2: \"traffic light\"}")?,
            vec!["bick", "bus", "traffic light"]
        );
        assert!(parse_names("[0, 1]").is_err());
        assert!(parse_names("{1: 'a'}").is_err());
        Ok(())
    }

    #[test]
    fn missing_runtime_or_model_is_a_clear_error() {
        let e = YoloSeg::open(Path::new("/nonexistent/model.onnx"), YoloOptions::default())
            .err()
            .expect("error")
            .to_string();
        assert!(
            e.contains("model.onnx") && e.contains("does not exist"),
            "{e}"
        );
    }
}
