//! Appearance embeddings of road users' image crops from an ONNX re-identification model
//! (OSNet, a torchreid / FastReID / BoT-SORT export): the optional appearance term of the
//! tracker's association ([`crate::tracking::appearance`]).
//!
//! The model takes `[N, 3, H, W]` float RGB crops (`H` and `W` fixed by the model, typically
//! 256 x 128; `N` fixed or dynamic) normalised with ImageNet's mean and standard deviation, as
//! torchreid trains them, and gives `[N, D]` (or `[N, D, 1, 1]`) embeddings. Each instance's
//! crop is its mask's bounding box, resampled bilinearly; the embedding is L2-normalised here.
//! ONNX Runtime is loaded as for the segmentation models ([`super::onnx`]).

use super::{FrameRef, Instance, MaskError};
use crate::formats::rle::PixelBox;
use std::path::{Path, PathBuf};

/// Settings of the re-identification model.
#[derive(Clone, Debug, PartialEq)]
pub struct ReidOptions {
    /// Per-channel mean and standard deviation (R, G, B) of the crops' values in [0, 1]
    /// (ImageNet's, torchreid's default).
    pub mean: [f32; 3],
    /// ... standard deviation.
    pub std: [f32; 3],
    /// Use the CUDA execution provider when the runtime has it, else the CPU.
    pub cuda: bool,
    /// Intra-op threads (0: ONNX Runtime's default).
    pub threads: usize,
}

impl Default for ReidOptions {
    fn default() -> Self {
        ReidOptions {
            mean: [0.485, 0.456, 0.406],
            std: [0.229, 0.224, 0.225],
            cuda: true,
            threads: 0,
        }
    }
}

/// Appends one crop of a packed BGR image (`width` x `height`) to `out` as the model's input,
/// planar RGB (`3 x in_h x in_w` values), normalised: the box `bbox` (in the image's pixels)
/// resampled bilinearly at the output pixels' centres.
#[allow(clippy::too_many_arguments)]
pub fn crop_input(
    bgr: &[u8],
    width: u32,
    height: u32,
    bbox: PixelBox,
    in_w: u32,
    in_h: u32,
    opts: &ReidOptions,
    out: &mut Vec<f32>,
) {
    let (w, h) = (width as usize, height as usize);
    let x0 = bbox.x0.min(width.saturating_sub(1)) as f64;
    let y0 = bbox.y0.min(height.saturating_sub(1)) as f64;
    let bw = (bbox.x1.min(width) as f64 - x0).max(1.0);
    let bh = (bbox.y1.min(height) as f64 - y0).max(1.0);
    let plane = (in_w * in_h) as usize;
    let start = out.len();
    out.resize(start + 3 * plane, 0.0);
    // Bilinear taps at pixel centres (+0.5), clamped to the image: the two indices and the
    // weight of the second, per axis.
    let taps = |v: f64, n: usize| {
        let f = (v - 0.5).clamp(0.0, (n - 1) as f64);
        let i = f.floor() as usize;
        (i, (i + 1).min(n - 1), (f - i as f64) as f32)
    };
    for oy in 0..in_h as usize {
        let (iy, iy1, ay) = taps(y0 + (oy as f64 + 0.5) * bh / in_h as f64, h);
        for ox in 0..in_w as usize {
            let (ix, ix1, ax) = taps(x0 + (ox as f64 + 0.5) * bw / in_w as f64, w);
            let p = |xx: usize, yy: usize, c: usize| bgr[(yy * w + xx) * 3 + c] as f32;
            // Planes R, G, B from the pixels' B, G, R.
            for (k, c) in [2usize, 1, 0].into_iter().enumerate() {
                let top = p(ix, iy, c) * (1.0 - ax) + p(ix1, iy, c) * ax;
                let bottom = p(ix, iy1, c) * (1.0 - ax) + p(ix1, iy1, c) * ax;
                let v = (top * (1.0 - ay) + bottom * ay) / 255.0;
                out[start + k * plane + oy * in_w as usize + ox] = (v - opts.mean[k]) / opts.std[k];
            }
        }
    }
}

/// An ONNX re-identification model.
pub struct ReidModel {
    path: PathBuf,
    session: ort::session::Session,
    input_name: String,
    in_w: u32,
    in_h: u32,
    /// The model's fixed batch size (`None`: dynamic, every crop of a frame in one run).
    batch: Option<usize>,
    opts: ReidOptions,
    /// The execution provider in use.
    pub provider: &'static str,
}

impl ReidModel {
    /// Opens the model at `path`.
    pub fn open(path: &Path, opts: ReidOptions) -> Result<ReidModel, MaskError> {
        let file_err = |m: String| MaskError::File {
            path: path.to_path_buf(),
            message: m,
        };
        let (session, input_name, shape, provider) = super::onnx::open_session(
            path,
            "the re-identification model",
            opts.threads,
            opts.cuda,
        )?;
        let (batch, in_h, in_w) = match shape[..] {
            [n, 3, h, w] if h > 0 && w > 0 => ((n > 0).then_some(n as usize), h as u32, w as u32),
            _ => {
                return Err(file_err(format!(
                    "its input has shape {shape:?}: a re-identification model takes [N, 3, H, W] crops with H and W fixed"
                )))
            }
        };
        Ok(ReidModel {
            path: path.to_path_buf(),
            session,
            input_name,
            in_w,
            in_h,
            batch,
            opts,
            provider,
        })
    }

    /// The crops' size the model takes, width x height.
    pub fn input_size(&self) -> (u32, u32) {
        (self.in_w, self.in_h)
    }

    /// Sets each instance's [`Instance::embedding`] from its crop of `frame` (the full frame,
    /// or its half-size decode when only that was made).
    pub fn embed(&mut self, frame: &FrameRef, instances: &mut [Instance]) -> Result<(), MaskError> {
        if instances.is_empty() {
            return Ok(());
        }
        let (bgr, w, h, div) = if !frame.bgr.is_empty() {
            (frame.bgr, frame.width, frame.height, 1)
        } else if let Some(half) = frame.half_bgr {
            (half, frame.width.div_ceil(2), frame.height.div_ceil(2), 2)
        } else {
            return Err(MaskError::Frame {
                frame: frame.index,
                message: "no pixels to crop road users from".into(),
            });
        };
        let bad = |m: String| MaskError::Frame {
            frame: frame.index,
            message: format!("{}: {m}", self.path.display()),
        };
        let per_run = self.batch.unwrap_or(instances.len());
        let mut input = Vec::new();
        for chunk in instances.chunks_mut(per_run) {
            input.clear();
            for inst in chunk.iter() {
                let b = inst.bbox();
                let scaled = PixelBox {
                    x0: b.x0 / div,
                    y0: b.y0 / div,
                    x1: b.x1.div_ceil(div),
                    y1: b.y1.div_ceil(div),
                };
                crop_input(
                    bgr, w, h, scaled, self.in_w, self.in_h, &self.opts, &mut input,
                );
            }
            // A fixed batch larger than what is left is padded with the last crop.
            let plane = 3 * (self.in_w * self.in_h) as usize;
            let n = per_run.max(chunk.len());
            while input.len() < n * plane {
                let last = input[input.len() - plane..].to_vec();
                input.extend_from_slice(&last);
            }
            let tensor = ort::value::Tensor::from_array((
                [n, 3, self.in_h as usize, self.in_w as usize],
                std::mem::take(&mut input),
            ))
            .map_err(|e| bad(e.to_string()))?;
            let outputs = self
                .session
                .run(ort::inputs![self.input_name.as_str() => tensor])
                .map_err(|e| bad(e.to_string()))?;
            let (shape, values) = outputs[0]
                .try_extract_tensor::<f32>()
                .map_err(|e| bad(format!("{e} (a float32 output is expected)")))?;
            let dims: Vec<i64> = shape.iter().copied().collect();
            let rows = dims.first().copied().unwrap_or(0);
            if rows != n as i64 || values.is_empty() || values.len() % n != 0 {
                return Err(bad(format!(
                    "the output has shape {dims:?}, expected [{n}, D] (one embedding per crop)"
                )));
            }
            let d = values.len() / n;
            for (k, inst) in chunk.iter_mut().enumerate() {
                inst.embedding =
                    crate::domain::normalized_embedding(values[k * d..(k + 1) * d].to_vec());
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_crop_is_resampled_into_planar_normalised_rgb() {
        // A 4 x 2 image: left half blue (BGR 255, 0, 0), right half red (0, 0, 255).
        let mut bgr = Vec::new();
        for _y in 0..2 {
            for x in 0..4 {
                bgr.extend_from_slice(if x < 2 { &[255, 0, 0] } else { &[0, 0, 255] });
            }
        }
        let opts = ReidOptions {
            mean: [0.0; 3],
            std: [1.0; 3],
            ..Default::default()
        };
        let mut out = Vec::new();
        // The whole image into 2 x 1: each output pixel the mean of its half (bilinear at
        // its centre, x = 1 and x = 3 in the image: between pixel centres 0.5 and 1.5, and
        // 2.5 and 3.5).
        crop_input(
            &bgr,
            4,
            2,
            PixelBox {
                x0: 0,
                y0: 0,
                x1: 4,
                y1: 2,
            },
            2,
            1,
            &opts,
            &mut out,
        );
        assert_eq!(out.len(), 6);
        // R plane, G plane, B plane.
        assert_eq!(&out[0..2], &[0.0, 1.0]);
        assert_eq!(&out[2..4], &[0.0, 0.0]);
        assert_eq!(&out[4..6], &[1.0, 0.0]);
        // Only the right half, normalised with ImageNet's statistics.
        let opts = ReidOptions::default();
        out.clear();
        crop_input(
            &bgr,
            4,
            2,
            PixelBox {
                x0: 2,
                y0: 0,
                x1: 4,
                y1: 2,
            },
            1,
            1,
            &opts,
            &mut out,
        );
        let expect = [
            (1.0 - 0.485) / 0.229,
            (0.0 - 0.456) / 0.224,
            (0.0 - 0.406) / 0.225,
        ];
        for (a, b) in out.iter().zip(expect) {
            assert!((a - b).abs() < 1e-5, "{out:?}");
        }
    }

    #[test]
    fn a_missing_model_is_a_clear_error() {
        let e = ReidModel::open(Path::new("/nonexistent/osnet.onnx"), Default::default())
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains("/nonexistent/osnet.onnx"), "{e}");
        assert!(e.contains("does not exist"), "{e}");
    }
}
