//! COLMAP sparse models, text (`cameras.txt`, `images.txt`, `points3D.txt`) and binary
//! (`cameras.bin`, `images.bin`, `points3D.bin`), as written by COLMAP's `model_converter`.
//!
//! Image poses are COLMAP's `camera_from_world` (`X_cam = R(q) X_world + t`, q = (w, x, y, z)).
//! Binary counts are checked against the bytes left before anything is allocated, so a corrupt
//! count fails with an error instead of a huge allocation.

use super::{parse_f64, read_text, FormatError};
use crate::domain::PointCloud;
use std::path::{Path, PathBuf};

/// A camera of the model.
#[derive(Clone, Debug, PartialEq)]
pub struct ColmapCamera {
    /// The camera's id.
    pub id: u32,
    /// COLMAP's camera model name (`PINHOLE`, `OPENCV`, ...).
    pub model: String,
    /// Image width, pixels.
    pub width_px: u64,
    /// Image height, pixels.
    pub height_px: u64,
    /// The model's parameters, in COLMAP's order.
    pub params: Vec<f64>,
}

/// A registered image and its pose.
#[derive(Clone, Debug, PartialEq)]
pub struct ColmapImage {
    /// The image's id.
    pub id: u32,
    /// Rotation of `camera_from_world` as a unit quaternion (w, x, y, z).
    pub qvec_wxyz: [f64; 4],
    /// Translation of `camera_from_world`.
    pub tvec: [f64; 3],
    /// The camera it was taken with.
    pub camera_id: u32,
    /// The image's file name.
    pub name: String,
    /// Number of 2D keypoints.
    pub points2d: usize,
    /// Number of keypoints with a 3D point.
    pub points2d_observed: usize,
}

/// A 3D point.
#[derive(Clone, Debug, PartialEq)]
pub struct ColmapPoint {
    /// The point's id.
    pub id: u64,
    /// Position in the model's frame.
    pub xyz: [f64; 3],
    /// Colour.
    pub rgb: [u8; 3],
    /// Mean reprojection error, pixels.
    pub error_px: f64,
    /// Images that observe it.
    pub track_length: usize,
}

/// A whole sparse model, ordered by ids.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct ColmapModel {
    /// The cameras.
    pub cameras: Vec<ColmapCamera>,
    /// The registered images.
    pub images: Vec<ColmapImage>,
    /// The 3D points.
    pub points: Vec<ColmapPoint>,
}

impl ColmapModel {
    /// The 3D points as a cloud with colours.
    pub fn to_point_cloud(&self) -> PointCloud {
        PointCloud {
            positions: self.points.iter().map(|p| p.xyz).collect(),
            colors: Some(self.points.iter().map(|p| p.rgb).collect()),
            normals: None,
            labels: None,
        }
    }
}

/// (model id, name, number of parameters) of COLMAP's camera models.
const MODELS: [(i32, &str, usize); 12] = [
    (0, "SIMPLE_PINHOLE", 3),
    (1, "PINHOLE", 4),
    (2, "SIMPLE_RADIAL", 4),
    (3, "RADIAL", 5),
    (4, "OPENCV", 8),
    (5, "OPENCV_FISHEYE", 8),
    (6, "FULL_OPENCV", 12),
    (7, "FOV", 5),
    (8, "SIMPLE_RADIAL_FISHEYE", 4),
    (9, "RADIAL_FISHEYE", 5),
    (10, "THIN_PRISM_FISHEYE", 12),
    (11, "RAD_TAN_THIN_PRISM_FISHEYE", 16),
];

impl ColmapModel {
    /// Orders cameras, images and points by id, whatever order the file had.
    fn sorted(mut self) -> Self {
        self.cameras.sort_by_key(|c| c.id);
        self.images.sort_by_key(|i| i.id);
        self.points.sort_by_key(|p| p.id);
        self
    }
}

/// Reads a model folder, preferring the binary files when both encodings are present.
pub fn read_model(dir: &Path) -> Result<ColmapModel, FormatError> {
    if dir.join("points3D.bin").exists() {
        read_binary(dir)
    } else if dir.join("points3D.txt").exists() {
        read_text_model(dir)
    } else {
        Err(FormatError::file(
            dir,
            "not a COLMAP model folder: no points3D.bin or points3D.txt",
        ))
    }
}

fn data_lines(text: &str) -> impl Iterator<Item = (usize, &str)> {
    text.lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.trim()))
        .filter(|(_, l)| !l.is_empty() && !l.starts_with('#'))
}

fn parse_int<T: std::str::FromStr>(
    tok: Option<&str>,
    what: &str,
    path: &Path,
    line: usize,
) -> Result<T, FormatError> {
    let t = tok.ok_or_else(|| FormatError::line(path, line, format!("missing {what}")))?;
    t.parse::<T>().map_err(|_| {
        FormatError::line(path, line, format!("{what} = '{t}' is not a valid integer"))
    })
}

fn parse_num(tok: Option<&str>, what: &str, path: &Path, line: usize) -> Result<f64, FormatError> {
    let t = tok.ok_or_else(|| FormatError::line(path, line, format!("missing {what}")))?;
    parse_f64(t, what, path, line)
}

/// Reads the text encoding.
pub fn read_text_model(dir: &Path) -> Result<ColmapModel, FormatError> {
    let mut m = ColmapModel::default();
    let p = dir.join("cameras.txt");
    for (ln, l) in data_lines(&read_text(&p)?) {
        let mut t = l.split_whitespace();
        let id = parse_int::<u32>(t.next(), "CAMERA_ID", &p, ln)?;
        let model = t
            .next()
            .ok_or_else(|| FormatError::line(&p, ln, "missing MODEL"))?
            .to_string();
        let n = MODELS
            .iter()
            .find(|(_, name, _)| *name == model)
            .map(|m| m.2)
            .ok_or_else(|| FormatError::line(&p, ln, format!("unknown camera model '{model}'")))?;
        let width_px = parse_int::<u64>(t.next(), "WIDTH", &p, ln)?;
        let height_px = parse_int::<u64>(t.next(), "HEIGHT", &p, ln)?;
        let params = t
            .enumerate()
            .map(|(k, v)| parse_f64(v, &format!("PARAMS[{k}]"), &p, ln))
            .collect::<Result<Vec<_>, _>>()?;
        if params.len() != n {
            return Err(FormatError::line(
                &p,
                ln,
                format!("{model} has {n} parameters, found {}", params.len()),
            ));
        }
        m.cameras.push(ColmapCamera {
            id,
            model,
            width_px,
            height_px,
            params,
        });
    }
    let p = dir.join("images.txt");
    let text = read_text(&p)?;
    // Two lines per image; the second (keypoints) may be empty, so blank lines count here.
    let lines: Vec<(usize, &str)> = text
        .lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.trim()))
        .filter(|(_, l)| !l.starts_with('#'))
        .collect();
    let mut i = 0;
    while i < lines.len() {
        let (ln, l) = lines[i];
        if l.is_empty() {
            i += 1;
            continue;
        }
        let mut t = l.split_whitespace();
        let id = parse_int::<u32>(t.next(), "IMAGE_ID", &p, ln)?;
        let mut q = [0.0; 4];
        for (k, name) in ["QW", "QX", "QY", "QZ"].iter().enumerate() {
            q[k] = parse_num(t.next(), name, &p, ln)?;
        }
        let mut tv = [0.0; 3];
        for (k, name) in ["TX", "TY", "TZ"].iter().enumerate() {
            tv[k] = parse_num(t.next(), name, &p, ln)?;
        }
        let camera_id = parse_int::<u32>(t.next(), "CAMERA_ID", &p, ln)?;
        let name = t.collect::<Vec<_>>().join(" ");
        if name.is_empty() {
            return Err(FormatError::line(&p, ln, "missing NAME"));
        }
        let (kln, kp) = lines.get(i + 1).copied().unwrap_or((ln + 1, ""));
        let toks: Vec<&str> = kp.split_whitespace().collect();
        if !toks.len().is_multiple_of(3) {
            return Err(FormatError::line(
                &p,
                kln,
                format!(
                    "POINTS2D has {} values, not a multiple of 3 (X, Y, POINT3D_ID)",
                    toks.len()
                ),
            ));
        }
        let mut observed = 0;
        for c in toks.chunks(3) {
            parse_f64(c[0], "X", &p, kln)?;
            parse_f64(c[1], "Y", &p, kln)?;
            let pid = parse_int::<i64>(Some(c[2]), "POINT3D_ID", &p, kln)?;
            observed += (pid != -1) as usize;
        }
        m.images.push(ColmapImage {
            id,
            qvec_wxyz: q,
            tvec: tv,
            camera_id,
            name,
            points2d: toks.len() / 3,
            points2d_observed: observed,
        });
        i += 2;
    }
    let p = dir.join("points3D.txt");
    for (ln, l) in data_lines(&read_text(&p)?) {
        let mut t = l.split_whitespace();
        let id = parse_int::<u64>(t.next(), "POINT3D_ID", &p, ln)?;
        let xyz = [
            parse_num(t.next(), "X", &p, ln)?,
            parse_num(t.next(), "Y", &p, ln)?,
            parse_num(t.next(), "Z", &p, ln)?,
        ];
        let rgb = [
            parse_int::<u8>(t.next(), "R", &p, ln)?,
            parse_int::<u8>(t.next(), "G", &p, ln)?,
            parse_int::<u8>(t.next(), "B", &p, ln)?,
        ];
        let error_px = parse_num(t.next(), "ERROR", &p, ln)?;
        let track: Vec<&str> = t.collect();
        if !track.len().is_multiple_of(2) {
            return Err(FormatError::line(
                &p,
                ln,
                format!(
                    "TRACK has {} values, not pairs of (IMAGE_ID, POINT2D_IDX)",
                    track.len()
                ),
            ));
        }
        m.points.push(ColmapPoint {
            id,
            xyz,
            rgb,
            error_px,
            track_length: track.len() / 2,
        });
    }
    Ok(m.sorted())
}

/// A cursor over a binary file that names the file and offset in its errors.
struct Bin<'a> {
    bytes: &'a [u8],
    pos: usize,
    path: PathBuf,
}

impl<'a> Bin<'a> {
    fn take(&mut self, n: usize, what: &str) -> Result<&'a [u8], FormatError> {
        if self.bytes.len() - self.pos < n {
            return Err(FormatError::file(
                &self.path,
                format!(
                    "truncated: {what} needs {n} bytes at offset {}, {} left",
                    self.pos,
                    self.bytes.len() - self.pos
                ),
            ));
        }
        let s = &self.bytes[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }
    fn u64(&mut self, what: &str) -> Result<u64, FormatError> {
        Ok(u64::from_le_bytes(
            self.take(8, what)?.try_into().expect("8 bytes"),
        ))
    }
    fn i64(&mut self, what: &str) -> Result<i64, FormatError> {
        Ok(i64::from_le_bytes(
            self.take(8, what)?.try_into().expect("8 bytes"),
        ))
    }
    fn i32(&mut self, what: &str) -> Result<i32, FormatError> {
        Ok(i32::from_le_bytes(
            self.take(4, what)?.try_into().expect("4 bytes"),
        ))
    }
    fn f64(&mut self, what: &str) -> Result<f64, FormatError> {
        let v = f64::from_le_bytes(self.take(8, what)?.try_into().expect("8 bytes"));
        if !v.is_finite() {
            return Err(FormatError::file(
                &self.path,
                format!("{what} = {v} at offset {} is not finite", self.pos - 8),
            ));
        }
        Ok(v)
    }
    /// A count whose records need at least `min_record` bytes each: rejects counts the rest of the
    /// file cannot hold.
    fn count(&mut self, what: &str, min_record: usize) -> Result<usize, FormatError> {
        let n = self.u64(what)?;
        let left = (self.bytes.len() - self.pos) as u64;
        if n.saturating_mul(min_record as u64) > left {
            return Err(FormatError::file(
                &self.path,
                format!(
                    "{what} = {n} needs at least {} bytes, but only {left} are left (offset {})",
                    n.saturating_mul(min_record as u64),
                    self.pos
                ),
            ));
        }
        Ok(n as usize)
    }
    fn done(&self) -> Result<(), FormatError> {
        if self.pos != self.bytes.len() {
            return Err(FormatError::file(
                &self.path,
                format!(
                    "{} trailing bytes after the last record",
                    self.bytes.len() - self.pos
                ),
            ));
        }
        Ok(())
    }
}

fn open_bin(path: PathBuf) -> Result<Vec<u8>, FormatError> {
    std::fs::read(&path).map_err(|source| FormatError::Read { path, source })
}

/// Reads the binary encoding.
pub fn read_binary(dir: &Path) -> Result<ColmapModel, FormatError> {
    let mut m = ColmapModel::default();
    let path = dir.join("cameras.bin");
    let bytes = open_bin(path.clone())?;
    let mut b = Bin {
        bytes: &bytes,
        pos: 0,
        path,
    };
    let n = b.count("num_cameras", 24)?;
    for _ in 0..n {
        let id = b.i32("camera_id")?;
        let model_id = b.i32("model_id")?;
        let (_, model, np) = *MODELS
            .iter()
            .find(|(mid, _, _)| *mid == model_id)
            .ok_or_else(|| {
                FormatError::file(
                    &b.path,
                    format!("unknown camera model id {model_id} (camera {id})"),
                )
            })?;
        let width_px = b.u64("width")?;
        let height_px = b.u64("height")?;
        let params = (0..np)
            .map(|_| b.f64("camera parameter"))
            .collect::<Result<Vec<_>, _>>()?;
        m.cameras.push(ColmapCamera {
            id: id as u32,
            model: model.to_string(),
            width_px,
            height_px,
            params,
        });
    }
    b.done()?;
    let path = dir.join("images.bin");
    let bytes = open_bin(path.clone())?;
    let mut b = Bin {
        bytes: &bytes,
        pos: 0,
        path,
    };
    let n = b.count("num_reg_images", 64 + 1 + 8)?;
    for _ in 0..n {
        let id = b.i32("image_id")?;
        let q = [b.f64("qw")?, b.f64("qx")?, b.f64("qy")?, b.f64("qz")?];
        let t = [b.f64("tx")?, b.f64("ty")?, b.f64("tz")?];
        let camera_id = b.i32("camera_id")?;
        let rest = &b.bytes[b.pos..];
        let len = rest.iter().position(|c| *c == 0).ok_or_else(|| {
            FormatError::file(&b.path, format!("image {id}: name is not terminated"))
        })?;
        let name = String::from_utf8_lossy(&rest[..len]).into_owned();
        b.pos += len + 1;
        let np = b.count("num_points2D", 24)?;
        let mut observed = 0;
        for _ in 0..np {
            b.take(16, "point2D xy")?;
            observed += (b.i64("point3D_id")? != -1) as usize;
        }
        m.images.push(ColmapImage {
            id: id as u32,
            qvec_wxyz: q,
            tvec: t,
            camera_id: camera_id as u32,
            name,
            points2d: np,
            points2d_observed: observed,
        });
    }
    b.done()?;
    let path = dir.join("points3D.bin");
    let bytes = open_bin(path.clone())?;
    let mut b = Bin {
        bytes: &bytes,
        pos: 0,
        path,
    };
    let n = b.count("num_points3D", 8 + 24 + 3 + 8 + 8)?;
    m.points.reserve(n);
    for _ in 0..n {
        let id = b.u64("point3D_id")?;
        let xyz = [b.f64("x")?, b.f64("y")?, b.f64("z")?];
        let c = b.take(3, "rgb")?;
        let error_px = b.f64("error")?;
        let track_length = b.count("track_length", 8)?;
        b.take(track_length * 8, "track")?;
        m.points.push(ColmapPoint {
            id,
            xyz,
            rgb: [c[0], c[1], c[2]],
            error_px,
            track_length,
        });
    }
    b.done()?;
    Ok(m.sorted())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn malformed_binary_counts_and_text_rows() {
        let dir = tempfile::tempdir().expect("tempdir");
        let d = dir.path();
        // A camera file claiming 2^60 cameras.
        std::fs::write(d.join("cameras.bin"), (1u64 << 60).to_le_bytes()).unwrap();
        std::fs::write(d.join("images.bin"), 0u64.to_le_bytes()).unwrap();
        std::fs::write(d.join("points3D.bin"), 0u64.to_le_bytes()).unwrap();
        let e = read_binary(d).expect_err("huge count").to_string();
        assert!(
            e.contains("num_cameras = 1152921504606846976 needs") && e.contains("cameras.bin"),
            "{e}"
        );
        // One point whose record is cut short.
        std::fs::write(d.join("cameras.bin"), 0u64.to_le_bytes()).unwrap();
        let mut pts = 1u64.to_le_bytes().to_vec();
        pts.extend_from_slice(&[0u8; 40]);
        std::fs::write(d.join("points3D.bin"), &pts).unwrap();
        let e = read_binary(d).expect_err("truncated").to_string();
        assert!(
            e.contains("num_points3D = 1 needs") && e.contains("points3D.bin"),
            "{e}"
        );
        // Text: wrong parameter count and a NaN.
        std::fs::write(d.join("cameras.txt"), "# c\n1 PINHOLE 100 100 50 50 49.5\n").unwrap();
        std::fs::write(d.join("images.txt"), "").unwrap();
        std::fs::write(d.join("points3D.txt"), "1 0 0 nan 1 2 3 0.5\n").unwrap();
        let e = read_text_model(d).expect_err("params").to_string();
        assert!(
            e.contains("line 2: PINHOLE has 4 parameters, found 3") && e.contains("cameras.txt"),
            "{e}"
        );
        std::fs::write(d.join("cameras.txt"), "1 PINHOLE 100 100 50 50 49.5 49.5\n").unwrap();
        let e = read_text_model(d).expect_err("nan").to_string();
        assert!(
            e.contains("line 1: Z = NaN is not finite") && e.contains("points3D.txt"),
            "{e}"
        );
    }
}
