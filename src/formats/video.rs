//! Video in and out through OpenCV's videoio: any container OpenCV reads, or an image sequence
//! such as `cam1/%06d.png`. Frames cross this boundary as packed 8-bit BGR, row-major.

use super::FormatError;
use opencv::core::{Mat, Scalar, Size, CV_8UC3};
use opencv::prelude::*;
use opencv::videoio;
use std::path::{Path, PathBuf};

fn verr(path: &Path, message: impl Into<String>) -> FormatError {
    FormatError::Video {
        path: path.to_path_buf(),
        message: message.into(),
    }
}

/// What the container says about a video.
#[derive(Clone, Debug, PartialEq)]
pub struct VideoInfo {
    /// Frame width, pixels.
    pub width_px: u32,
    /// Frame height, pixels.
    pub height_px: u32,
    /// Frames per second as the container states it (0 when it does not).
    pub fps: f64,
    /// Frame count as the container states it (may be an estimate for some codecs).
    pub frame_count: u64,
}

/// Writes frames to a video file (Motion-JPEG in AVI through OpenCV's own encoder, which needs no
/// FFmpeg and writes the same bytes for the same frames).
pub struct VideoSink {
    writer: videoio::VideoWriter,
    frame: Mat,
    width_px: u32,
    height_px: u32,
    tmp: PathBuf,
    target: PathBuf,
}

impl VideoSink {
    /// Opens `target` for writing (into a temporary file renamed on [`VideoSink::finish`]).
    /// `quality` is the JPEG quality, 1-100.
    pub fn create(
        target: &Path,
        fps: f64,
        width_px: u32,
        height_px: u32,
        quality: u8,
    ) -> Result<Self, FormatError> {
        if let Some(parent) = target.parent() {
            std::fs::create_dir_all(parent).map_err(|source| FormatError::Write {
                path: target.to_path_buf(),
                source,
            })?;
        }
        let name = target
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        // Keep the extension last: OpenCV picks the container from it.
        let tmp = target.with_file_name(format!(".tmp-{}-{name}", std::process::id()));
        let tmp_str = tmp
            .to_str()
            .ok_or_else(|| verr(target, "path is not UTF-8"))?;
        let fourcc = videoio::VideoWriter::fourcc('M', 'J', 'P', 'G')
            .map_err(|e| verr(target, e.to_string()))?;
        let params = opencv::core::Vector::<i32>::from_slice(&[
            videoio::VIDEOWRITER_PROP_QUALITY,
            quality.clamp(1, 100) as i32,
        ]);
        let writer = videoio::VideoWriter::new_with_backend_params(
            tmp_str,
            videoio::CAP_OPENCV_MJPEG,
            fourcc,
            fps,
            Size::new(width_px as i32, height_px as i32),
            &params,
        )
        .map_err(|e| verr(target, e.to_string()))?;
        if !writer
            .is_opened()
            .map_err(|e| verr(target, e.to_string()))?
        {
            return Err(verr(target, "OpenCV could not open a Motion-JPEG writer"));
        }
        let frame = Mat::new_rows_cols_with_default(
            height_px as i32,
            width_px as i32,
            CV_8UC3,
            Scalar::all(0.0),
        )
        .map_err(|e| verr(target, e.to_string()))?;
        Ok(VideoSink {
            writer,
            frame,
            width_px,
            height_px,
            tmp,
            target: target.to_path_buf(),
        })
    }

    /// Appends one packed BGR frame (`width * height * 3` bytes).
    pub fn write_bgr(&mut self, bgr: &[u8]) -> Result<(), FormatError> {
        let expected = self.width_px as usize * self.height_px as usize * 3;
        if bgr.len() != expected {
            return Err(verr(
                &self.target,
                format!("frame has {} bytes, expected {expected}", bgr.len()),
            ));
        }
        self.frame
            .data_bytes_mut()
            .map_err(|e| verr(&self.target, e.to_string()))?
            .copy_from_slice(bgr);
        self.writer
            .write(&self.frame)
            .map_err(|e| verr(&self.target, e.to_string()))
    }

    /// Closes the file and renames it into place.
    pub fn finish(mut self) -> Result<(), FormatError> {
        self.writer
            .release()
            .map_err(|e| verr(&self.target, e.to_string()))?;
        super::atomic::commit_path(&self.tmp, &self.target)
    }
}

impl Drop for VideoSink {
    fn drop(&mut self) {
        if self.tmp.exists() {
            let _ = self.writer.release();
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

/// Reads frames from a video file or an image sequence.
pub struct VideoSource {
    capture: videoio::VideoCapture,
    frame: Mat,
    path: PathBuf,
    /// The video's size, frame rate and frame count.
    pub info: VideoInfo,
}

impl VideoSource {
    /// Opens a video (any format OpenCV reads, or an image sequence `name/%06d.png`).
    pub fn open(path: &Path) -> Result<Self, FormatError> {
        let s = path
            .to_str()
            .ok_or_else(|| verr(path, "path is not UTF-8"))?;
        let is_sequence = s.contains('%');
        if !is_sequence && !path.exists() {
            return Err(verr(path, "file does not exist"));
        }
        let capture = videoio::VideoCapture::from_file(s, videoio::CAP_ANY)
            .map_err(|e| verr(path, e.to_string()))?;
        if !capture.is_opened().map_err(|e| verr(path, e.to_string()))? {
            return Err(verr(
                path,
                "OpenCV cannot open it (unknown container or codec, or an empty image sequence)",
            ));
        }
        let get = |p: i32| capture.get(p).map_err(|e| verr(path, e.to_string()));
        let info = VideoInfo {
            width_px: get(videoio::CAP_PROP_FRAME_WIDTH)? as u32,
            height_px: get(videoio::CAP_PROP_FRAME_HEIGHT)? as u32,
            fps: get(videoio::CAP_PROP_FPS)?,
            frame_count: get(videoio::CAP_PROP_FRAME_COUNT)?.max(0.0) as u64,
        };
        Ok(VideoSource {
            capture,
            frame: Mat::default(),
            path: path.to_path_buf(),
            info,
        })
    }

    /// The next frame as packed BGR, or `None` at the end of the video.
    pub fn next_bgr(&mut self) -> Result<Option<&[u8]>, FormatError> {
        let ok = self
            .capture
            .read(&mut self.frame)
            .map_err(|e| verr(&self.path, e.to_string()))?;
        if !ok || self.frame.empty() {
            return Ok(None);
        }
        if self.frame.typ() != CV_8UC3 || !self.frame.is_continuous() {
            return Err(verr(
                &self.path,
                "decoded frame is not continuous 8-bit BGR",
            ));
        }
        Ok(Some(
            self.frame
                .data_bytes()
                .map_err(|e| verr(&self.path, e.to_string()))?,
        ))
    }
}

/// The frame rate assumed when neither scene.toml nor the container states one.
pub const DEFAULT_FPS: f64 = 30.0;

/// The container's frame rate, or [`DEFAULT_FPS`] when it states none.
pub fn stated_or_default_fps(info: &VideoInfo) -> f64 {
    if info.fps > 0.0 {
        info.fps
    } else {
        DEFAULT_FPS
    }
}

/// A BGR frame reduced by `scale` (OpenCV's area interpolation) and encoded as JPEG at
/// `quality`; `None` when the scale leaves no pixel.
pub fn reduced_jpeg(
    bgr: &[u8],
    w: u32,
    h: u32,
    scale: f64,
    quality: u8,
) -> Result<Option<Vec<u8>>, FormatError> {
    let e = |m: String| FormatError::File {
        path: PathBuf::from("<frame>"),
        message: m,
    };
    let (ow, oh) = (
        (w as f64 * scale).round() as i32,
        (h as f64 * scale).round() as i32,
    );
    if ow <= 0 || oh <= 0 || bgr.len() != (w * h * 3) as usize {
        return Ok(None);
    }
    let m = Mat::new_rows_cols_with_data(h as i32, (w * 3) as i32, bgr)
        .map_err(|x| e(x.to_string()))?;
    let m = m.reshape(3, h as i32).map_err(|x| e(x.to_string()))?;
    let mut small = Mat::default();
    opencv::imgproc::resize(
        &m,
        &mut small,
        opencv::core::Size::new(ow, oh),
        0.0,
        0.0,
        opencv::imgproc::INTER_AREA,
    )
    .map_err(|x| e(x.to_string()))?;
    let bytes = small.data_bytes().map_err(|x| e(x.to_string()))?;
    let mut out = Vec::new();
    jpeg_encoder::Encoder::new(&mut out, quality)
        .encode(bytes, ow as u16, oh as u16, jpeg_encoder::ColorType::Bgr)
        .map_err(|x| e(x.to_string()))?;
    Ok(Some(out))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reduced_jpeg_averages_blocks() {
        // Left half blue, right half red (BGR), 64 x 32, reduced to 16 x 8.
        let (w, h) = (64u32, 32u32);
        let bgr: Vec<u8> = (0..w * h)
            .flat_map(|i| {
                if i % w < w / 2 {
                    [200, 0, 0]
                } else {
                    [0, 0, 200]
                }
            })
            .collect();
        let jpeg = reduced_jpeg(&bgr, w, h, 0.25, 95).unwrap().unwrap();
        let img = image::load_from_memory(&jpeg).unwrap().to_rgb8();
        assert_eq!(img.dimensions(), (16, 8));
        let left = img.get_pixel(2, 4);
        let right = img.get_pixel(13, 4);
        assert!(left[2] > 180 && left[0] < 30, "{left:?}");
        assert!(right[0] > 180 && right[2] < 30, "{right:?}");
        assert_eq!(reduced_jpeg(&bgr, w, h, 0.0, 95).unwrap(), None);
    }

    #[test]
    fn writes_and_reads_back_frames() -> Result<(), FormatError> {
        let dir = tempfile::tempdir().expect("tempdir");
        let p = dir.path().join("v.avi");
        let (w, h) = (64u32, 48u32);
        let mut sink = VideoSink::create(&p, 30.0, w, h, 95)?;
        for k in 0..5u32 {
            let frame: Vec<u8> = (0..w * h * 3)
                .map(|i| ((i / 3 % w) * 4 + k * 10) as u8)
                .collect();
            sink.write_bgr(&frame)?;
        }
        sink.finish()?;
        assert_eq!(
            std::fs::read_dir(dir.path()).expect("ls").count(),
            1,
            "no temporary left"
        );
        let mut src = VideoSource::open(&p)?;
        assert_eq!((src.info.width_px, src.info.height_px), (w, h));
        assert!((src.info.fps - 30.0).abs() < 1e-6);
        let mut n = 0;
        while let Some(f) = src.next_bgr()? {
            // JPEG is lossy, but a smooth ramp survives within a few levels.
            let expected = ((10 % w) * 4 + n * 10) as i32;
            assert!(
                (f[30] as i32 - expected).abs() <= 6,
                "{} vs {expected}",
                f[30]
            );
            n += 1;
        }
        assert_eq!(n, 5);
        assert!(VideoSource::open(&dir.path().join("missing.avi")).is_err());
        Ok(())
    }
}
