//! Motion-JPEG in AVI, read without OpenCV: the RIFF chunks give each frame's JPEG, and
//! libjpeg-turbo decodes it at full size or at 1/2, 1/4 or 1/8 straight from the DCT
//! coefficients (a half-size decode costs about a quarter of a full one, and needs no resize
//! afterwards). This is what the simulator and many IP cameras write; any other video goes
//! through [`super::video::VideoSource`].
//!
//! The layout read: `RIFF AVI ` (and OpenDML's `RIFF AVIX` continuations) with `LIST hdrl`
//! (`avih`; the first video stream's `strh`, whose `fccHandler` or `strf` compression must be
//! `MJPG`, and whose `dwRate / dwScale` is the frame rate) and `LIST movi` holding `##dc` /
//! `##db` chunks of the first video stream (also inside `LIST rec `). The frames are found by
//! walking the chunks, not through `idx1`, so a file cut short keeps the frames it has.

use super::video::VideoInfo;
use super::FormatError;
use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

fn err(path: &Path, message: impl Into<String>) -> FormatError {
    FormatError::Video {
        path: path.to_path_buf(),
        message: message.into(),
    }
}

/// A decoded frame: packed BGR, its width and height.
pub type Frame<'a> = (&'a [u8], u32, u32);

/// Reads an MJPEG AVI frame by frame.
pub struct MjpegAvi {
    file: File,
    path: PathBuf,
    /// Each frame's JPEG: byte offset and length.
    frames: Vec<(u64, u32)>,
    next: usize,
    jpeg: Vec<u8>,
    out: Vec<u8>,
    decompressor: Decompressor,
    /// Whether a frame decoded with a libjpeg warning yet (logged once; such frames are kept,
    /// as every decoder keeps them).
    warned: bool,
    /// The video's size, frame rate and frame count.
    pub info: VideoInfo,
}

/// A libjpeg-turbo decompressor handle.
struct Decompressor(turbojpeg_sys::tjhandle);

// The handle is used from one thread at a time (it moves with its reader).
unsafe impl Send for Decompressor {}

impl Drop for Decompressor {
    fn drop(&mut self) {
        // SAFETY: the handle came from tjInitDecompress and is destroyed once.
        unsafe {
            turbojpeg_sys::tjDestroy(self.0);
        }
    }
}

/// A decode's outcome: an error, or success with or without a warning.
enum Decoded {
    Clean,
    Warning(String),
}

impl Decompressor {
    fn new() -> Option<Decompressor> {
        // SAFETY: no arguments; a null handle is checked.
        let h = unsafe { turbojpeg_sys::tjInitDecompress() };
        (!h.is_null()).then_some(Decompressor(h))
    }

    fn message(&self) -> String {
        // SAFETY: the handle is valid; the string is NUL-terminated and owned by the handle.
        unsafe { std::ffi::CStr::from_ptr(turbojpeg_sys::tjGetErrorStr2(self.0)) }
            .to_string_lossy()
            .into_owned()
    }

    /// Width and height of a JPEG.
    fn header(&mut self, jpeg: &[u8]) -> Result<(usize, usize), String> {
        let (mut w, mut h, mut ss, mut cs) = (0, 0, 0, 0);
        // SAFETY: the buffer and its length are valid; the outputs are plain ints.
        let r = unsafe {
            turbojpeg_sys::tjDecompressHeader3(
                self.0,
                jpeg.as_ptr(),
                jpeg.len() as _,
                &mut w,
                &mut h,
                &mut ss,
                &mut cs,
            )
        };
        if r != 0 {
            return Err(self.message());
        }
        Ok((w as usize, h as usize))
    }

    /// Decodes into `out` (`w * h * 3` BGR bytes), scaled to `w` x `h`.
    fn decode(
        &mut self,
        jpeg: &[u8],
        out: &mut [u8],
        w: usize,
        h: usize,
    ) -> Result<Decoded, String> {
        assert_eq!(out.len(), w * h * 3);
        // SAFETY: `out` holds `h` rows of `w * 3` bytes (checked above); the JPEG buffer and
        // its length are valid.
        let r = unsafe {
            turbojpeg_sys::tjDecompress2(
                self.0,
                jpeg.as_ptr(),
                jpeg.len() as _,
                out.as_mut_ptr(),
                w as _,
                (w * 3) as _,
                h as _,
                turbojpeg_sys::TJPF_TJPF_BGR,
                (turbojpeg_sys::TJFLAG_FASTDCT | turbojpeg_sys::TJFLAG_FASTUPSAMPLE) as _,
            )
        };
        if r == 0 {
            return Ok(Decoded::Clean);
        }
        // SAFETY: the handle is valid.
        let code = unsafe { turbojpeg_sys::tjGetErrorCode(self.0) };
        if code as u32 == turbojpeg_sys::TJERR_TJERR_WARNING {
            Ok(Decoded::Warning(self.message()))
        } else {
            Err(self.message())
        }
    }
}

fn u32_at(b: &[u8], at: usize) -> u32 {
    u32::from_le_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]])
}

impl MjpegAvi {
    /// Opens `path` when it is an MJPEG AVI; `Ok(None)` when it is another kind of file (the
    /// caller reads it through OpenCV), an error when it is an AVI that cannot be read.
    pub fn open(path: &Path) -> Result<Option<MjpegAvi>, FormatError> {
        let mut file = File::open(path).map_err(|e| err(path, e.to_string()))?;
        let len = file.metadata().map_err(|e| err(path, e.to_string()))?.len();
        let mut head = [0u8; 12];
        if len < 12 || file.read_exact(&mut head).is_err() {
            return Ok(None);
        }
        if &head[0..4] != b"RIFF" || &head[8..12] != b"AVI " {
            return Ok(None);
        }
        let mut frames = Vec::new();
        let (mut width, mut height, mut fps, mut stated) = (0u32, 0u32, 0.0f64, 0u64);
        let mut mjpeg = false;
        let mut video_stream: Option<u32> = None;
        let mut stream_index = 0u32;
        // Walk every top-level RIFF (AVI and AVIX), then the lists inside.
        let mut pos = 0u64;
        while pos + 12 <= len {
            file.seek(SeekFrom::Start(pos))
                .map_err(|e| err(path, e.to_string()))?;
            let mut h = [0u8; 12];
            if file.read_exact(&mut h).is_err() {
                break;
            }
            if &h[0..4] != b"RIFF" {
                break;
            }
            let size = u32_at(&h, 4) as u64;
            let end = (pos + 8 + size).min(len);
            let mut stack = vec![(pos + 12, end)];
            while let Some((mut at, stop)) = stack.pop() {
                while at + 8 <= stop {
                    file.seek(SeekFrom::Start(at))
                        .map_err(|e| err(path, e.to_string()))?;
                    let mut c = [0u8; 12];
                    let n = file.read(&mut c).map_err(|e| err(path, e.to_string()))?;
                    if n < 8 {
                        break;
                    }
                    let id = [c[0], c[1], c[2], c[3]];
                    let csize = u32_at(&c, 4) as u64;
                    let body = at + 8;
                    let next = body + csize + (csize & 1);
                    match &id {
                        b"LIST" if n >= 12 => {
                            let kind = [c[8], c[9], c[10], c[11]];
                            if &kind == b"strl" {
                                stream_index += 1;
                            }
                            // Descend: the rest of this list after it, then its body.
                            stack.push((next, stop));
                            stack.push((body + 4, (body + csize).min(stop)));
                            at = stop; // continue with the pushed ranges
                            continue;
                        }
                        b"avih" => {
                            let b = read_body(&mut file, body, csize.min(56), path)?;
                            if b.len() >= 40 {
                                let us = u32_at(&b, 0);
                                if us > 0 && fps == 0.0 {
                                    fps = 1e6 / us as f64;
                                }
                                stated = stated.max(u32_at(&b, 16) as u64);
                                width = u32_at(&b, 32);
                                height = u32_at(&b, 36);
                            }
                        }
                        b"strh" => {
                            let b = read_body(&mut file, body, csize.min(56), path)?;
                            if b.len() >= 36 && &b[0..4] == b"vids" && video_stream.is_none() {
                                video_stream = Some(stream_index - 1);
                                mjpeg |= b[4..8].eq_ignore_ascii_case(b"MJPG");
                                let (scale, rate) = (u32_at(&b, 20), u32_at(&b, 24));
                                if scale > 0 && rate > 0 {
                                    fps = rate as f64 / scale as f64;
                                }
                                stated = stated.max(u32_at(&b, 32) as u64);
                            }
                        }
                        b"strf" => {
                            let b = read_body(&mut file, body, csize.min(40), path)?;
                            if b.len() >= 20 && video_stream == Some(stream_index.saturating_sub(1))
                            {
                                mjpeg |= b[16..20].eq_ignore_ascii_case(b"MJPG");
                            }
                        }
                        _ => {
                            let s = video_stream.unwrap_or(0);
                            let want = format!("{s:02}");
                            if id[0..2] == *want.as_bytes()
                                && (&id[2..4] == b"dc" || &id[2..4] == b"db")
                                && csize > 0
                                && body + csize <= len
                            {
                                frames.push((body, csize as u32));
                            }
                        }
                    }
                    at = next;
                }
            }
            pos = end + (end & 1);
        }
        if !mjpeg {
            return Ok(None);
        }
        if width == 0 || height == 0 {
            return Err(err(
                path,
                "an MJPEG AVI without a frame size in its avih header",
            ));
        }
        Ok(Some(MjpegAvi {
            file,
            path: path.to_path_buf(),
            info: VideoInfo {
                width_px: width,
                height_px: height,
                fps,
                frame_count: stated.max(frames.len() as u64),
            },
            frames,
            next: 0,
            jpeg: Vec::new(),
            out: Vec::new(),
            decompressor: Decompressor::new()
                .ok_or_else(|| err(path, "libjpeg-turbo cannot make a decompressor"))?,
            warned: false,
        }))
    }

    /// Frames found in the file.
    pub fn frames(&self) -> usize {
        self.frames.len()
    }

    /// The next frame as packed BGR, reduced by `1 / denom` (1, 2, 4 or 8; sizes round up as
    /// libjpeg does), with its size; `None` at the end.
    pub fn next_bgr(&mut self, denom: u32) -> Result<Option<Frame<'_>>, FormatError> {
        let Some(&(offset, size)) = self.frames.get(self.next) else {
            return Ok(None);
        };
        let index = self.next;
        self.next += 1;
        self.jpeg.resize(size as usize, 0);
        self.file
            .seek(SeekFrom::Start(offset))
            .and_then(|_| self.file.read_exact(&mut self.jpeg))
            .map_err(|e| err(&self.path, format!("frame {index}: {e}")))?;
        let (fw, fh) = self
            .decompressor
            .header(&self.jpeg)
            .map_err(|e| err(&self.path, format!("frame {index}: {e}")))?;
        if (fw as u32, fh as u32) != (self.info.width_px, self.info.height_px) {
            return Err(err(
                &self.path,
                format!(
                    "frame {index} is {fw}x{fh}, the header says {}x{}",
                    self.info.width_px, self.info.height_px
                ),
            ));
        }
        let d = denom.max(1) as usize;
        let (w, h) = (fw.div_ceil(d), fh.div_ceil(d));
        self.out.resize(w * h * 3, 0);
        match self.decompressor.decode(&self.jpeg, &mut self.out, w, h) {
            Ok(Decoded::Clean) => {}
            Ok(Decoded::Warning(m)) => {
                if !self.warned {
                    tracing::debug!("{}: frame {index}: {m} (decoded)", self.path.display());
                    self.warned = true;
                }
            }
            Err(e) => return Err(err(&self.path, format!("frame {index}: {e}"))),
        }
        Ok(Some((&self.out, w as u32, h as u32)))
    }
}

fn read_body(file: &mut File, at: u64, n: u64, path: &Path) -> Result<Vec<u8>, FormatError> {
    let mut b = vec![0u8; n as usize];
    file.seek(SeekFrom::Start(at))
        .and_then(|_| file.read_exact(&mut b))
        .map_err(|e| err(path, e.to_string()))?;
    Ok(b)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::formats::video::{VideoSink, VideoSource};

    /// A moving gradient, `n` frames.
    fn write_test_video(path: &Path, n: u32) -> (u32, u32) {
        let (w, h) = (160u32, 96u32);
        let mut sink = VideoSink::create(path, 25.0, w, h, 95).unwrap();
        for k in 0..n {
            let bgr: Vec<u8> = (0..w * h)
                .flat_map(|i| {
                    let (x, y) = (i % w, i / w);
                    [
                        (x * 255 / w) as u8,
                        (y * 255 / h) as u8,
                        ((x + 5 * k) % 256) as u8,
                    ]
                })
                .collect();
            sink.write_bgr(&bgr).unwrap();
        }
        sink.finish().unwrap();
        (w, h)
    }

    #[test]
    fn frames_match_opencv_and_half_size_is_the_area_mean() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("v.avi");
        let (w, h) = write_test_video(&p, 7);
        let mut ours = MjpegAvi::open(&p).unwrap().expect("an MJPEG AVI");
        assert_eq!((ours.info.width_px, ours.info.height_px), (w, h));
        assert!((ours.info.fps - 25.0).abs() < 1e-9, "{}", ours.info.fps);
        assert_eq!(ours.frames(), 7);
        let mut cv = VideoSource::open(&p).unwrap();
        let mut k = 0;
        while let Some(a) = cv.next_bgr().unwrap().map(<[u8]>::to_vec) {
            let (b, bw, bh) = ours.next_bgr(1).unwrap().unwrap();
            assert_eq!((bw, bh), (w, h));
            // FFmpeg's decoder and libjpeg-turbo differ in IDCT rounding and chroma upsampling:
            // a few levels at colour edges, about one on average.
            let worst = a.iter().zip(b).map(|(x, y)| x.abs_diff(*y)).max().unwrap();
            let mean = a
                .iter()
                .zip(b)
                .map(|(x, y)| x.abs_diff(*y) as f64)
                .sum::<f64>()
                / a.len() as f64;
            assert!(
                worst <= 8 && mean < 1.5,
                "frame {k}: max {worst}, mean {mean}"
            );
            k += 1;
        }
        assert_eq!(k, 7);
        assert!(ours.next_bgr(1).unwrap().is_none());
        // Half size: each pixel about the mean of its 2x2 block of the full decode.
        let mut full = MjpegAvi::open(&p).unwrap().unwrap();
        let mut half = MjpegAvi::open(&p).unwrap().unwrap();
        let f = full.next_bgr(1).unwrap().unwrap().0.to_vec();
        let (hb, hw, hh) = half.next_bgr(2).unwrap().unwrap();
        assert_eq!((hw, hh), (w / 2, h / 2));
        let mut err_sum = 0.0;
        for y in 0..hh as usize {
            for x in 0..hw as usize {
                for c in 0..3 {
                    let at = |xx: usize, yy: usize| f[(yy * w as usize + xx) * 3 + c] as f64;
                    let mean = (at(2 * x, 2 * y)
                        + at(2 * x + 1, 2 * y)
                        + at(2 * x, 2 * y + 1)
                        + at(2 * x + 1, 2 * y + 1))
                        / 4.0;
                    err_sum += (hb[(y * hw as usize + x) * 3 + c] as f64 - mean).abs();
                }
            }
        }
        let mean_err = err_sum / (hw * hh * 3) as f64;
        assert!(mean_err < 2.0, "mean |half - 2x2 mean| = {mean_err}");
    }

    #[test]
    fn other_files_are_not_taken_and_a_cut_file_keeps_its_frames() {
        let dir = tempfile::tempdir().unwrap();
        let txt = dir.path().join("a.avi");
        std::fs::write(&txt, b"not a video at all").unwrap();
        assert!(MjpegAvi::open(&txt).unwrap().is_none());
        let p = dir.path().join("v.avi");
        write_test_video(&p, 10);
        let bytes = std::fs::read(&p).unwrap();
        let cut = dir.path().join("cut.avi");
        std::fs::write(&cut, &bytes[..bytes.len() * 6 / 10]).unwrap();
        let mut r = MjpegAvi::open(&cut).unwrap().unwrap();
        let n = r.frames();
        assert!((4..10).contains(&n), "{n} frames");
        assert_eq!(r.info.frame_count, 10, "the header's count stays");
        for _ in 0..n {
            assert!(r.next_bgr(2).unwrap().is_some());
        }
        assert!(r.next_bgr(2).unwrap().is_none());
    }
}
