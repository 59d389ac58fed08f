//! PLY point clouds: ascii and binary (little and big endian), any property order, float or
//! double coordinates, uchar or ushort colours, optional normals and an optional per-point class
//! (`class`, `label`, or CloudCompare's `scalar_Classification`). Writes binary little-endian PLY
//! (`double x, y, z`, `uchar red, green, blue`, optional `float nx, ny, nz`, `uchar class`).
//!
//! Reading goes through ply-rs-bw's typed setters (`set_float`, `set_uchar`, ...) into one flat
//! vertex struct: no per-property `Property` enum or key map per point, which is what makes the
//! generic element path 10-30x slower (`benches/ply_read.rs`). The parser caps preallocation, so a
//! header that declares 10^12 vertices costs nothing until the data runs out.

use super::atomic::AtomicFile;
use super::FormatError;
use crate::domain::PointCloud;
use ply_rs_bw::parser::{Parser, Reader};
use ply_rs_bw::ply::{DefaultElement, PropertyAccess, PropertyAccessResult};
use std::io::Write;
use std::path::Path;

/// One vertex as read; `has` records which properties were present.
#[derive(Clone, Copy, Debug, Default)]
struct PlyVertex {
    xyz: [f64; 3],
    rgb: [u8; 3],
    normal: [f32; 3],
    class: f64,
    has_rgb: bool,
    has_normal: bool,
    has_class: bool,
}

impl PlyVertex {
    fn set_f64(&mut self, name: &str, v: f64) -> PropertyAccessResult {
        match name {
            "x" => self.xyz[0] = v,
            "y" => self.xyz[1] = v,
            "z" => self.xyz[2] = v,
            "nx" | "normal_x" => {
                self.normal[0] = v as f32;
                self.has_normal = true;
            }
            "ny" | "normal_y" => self.normal[1] = v as f32,
            "nz" | "normal_z" => self.normal[2] = v as f32,
            "class"
            | "label"
            | "classification"
            | "scalar_Classification"
            | "scalar_classification" => {
                self.class = v;
                self.has_class = true;
            }
            "red" | "r" | "diffuse_red" => self.set_colour(0, v, 255.0),
            "green" | "g" | "diffuse_green" => self.set_colour(1, v, 255.0),
            "blue" | "b" | "diffuse_blue" => self.set_colour(2, v, 255.0),
            _ => return PropertyAccessResult::Ignored,
        }
        PropertyAccessResult::Set
    }
    fn set_colour(&mut self, i: usize, v: f64, full_scale: f64) {
        self.rgb[i] = (v / full_scale * 255.0).round().clamp(0.0, 255.0) as u8;
        self.has_rgb = true;
    }
}

impl PropertyAccess for PlyVertex {
    fn new() -> Self {
        PlyVertex::default()
    }
    fn set_char(&mut self, n: &str, v: i8) -> PropertyAccessResult {
        self.set_f64(n, v as f64)
    }
    fn set_uchar(&mut self, n: &str, v: u8) -> PropertyAccessResult {
        self.set_f64(n, v as f64)
    }
    fn set_short(&mut self, n: &str, v: i16) -> PropertyAccessResult {
        self.set_f64(n, v as f64)
    }
    fn set_ushort(&mut self, n: &str, v: u16) -> PropertyAccessResult {
        // 16-bit colours (LAS-style) scale to 8 bits; other ushort properties keep their value.
        match n {
            "red" | "r" | "diffuse_red" => self.set_colour(0, v as f64, 65535.0),
            "green" | "g" | "diffuse_green" => self.set_colour(1, v as f64, 65535.0),
            "blue" | "b" | "diffuse_blue" => self.set_colour(2, v as f64, 65535.0),
            _ => return self.set_f64(n, v as f64),
        }
        PropertyAccessResult::Set
    }
    fn set_int(&mut self, n: &str, v: i32) -> PropertyAccessResult {
        self.set_f64(n, v as f64)
    }
    fn set_uint(&mut self, n: &str, v: u32) -> PropertyAccessResult {
        self.set_f64(n, v as f64)
    }
    fn set_float(&mut self, n: &str, v: f32) -> PropertyAccessResult {
        self.set_f64(n, v as f64)
    }
    fn set_double(&mut self, n: &str, v: f64) -> PropertyAccessResult {
        self.set_f64(n, v)
    }
}

/// Reads a PLY point cloud (its `vertex` element; faces and other elements are skipped).
pub fn read(path: &Path) -> Result<PointCloud, FormatError> {
    let f = std::fs::File::open(path).map_err(|source| FormatError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    let mut reader = Reader::new(std::io::BufReader::with_capacity(1 << 20, f));
    let vparser = Parser::<PlyVertex>::new();
    let header = vparser
        .read_header(&mut reader)
        .map_err(|e| FormatError::file(path, format!("invalid PLY header: {e}")))?;
    let vdef = header
        .elements
        .get("vertex")
        .ok_or_else(|| FormatError::file(path, "PLY has no 'vertex' element"))?;
    for axis in ["x", "y", "z"] {
        if !vdef.properties.contains_key(axis) {
            return Err(FormatError::file(
                path,
                format!("vertex element has no '{axis}' property"),
            ));
        }
    }
    let skip = Parser::<DefaultElement>::new();
    let mut vertices = Vec::new();
    for (name, def) in &header.elements {
        if name == "vertex" {
            vertices = vparser
                .read_payload_for_element(&mut reader, def, &header)
                .map_err(|e| {
                    FormatError::file(
                        path,
                        format!(
                            "vertex data does not match the header ({} vertices declared): {e}",
                            def.count
                        ),
                    )
                })?;
            break;
        }
        skip.read_payload_for_element(&mut reader, def, &header)
            .map_err(|e| {
                FormatError::file(
                    path,
                    format!("element '{name}' does not match the header: {e}"),
                )
            })?;
    }
    if vertices.len() != vdef.count {
        return Err(FormatError::file(
            path,
            format!(
                "{} vertices declared but {} read",
                vdef.count,
                vertices.len()
            ),
        ));
    }
    let mut cloud = PointCloud {
        positions: Vec::with_capacity(vertices.len()),
        ..Default::default()
    };
    let first = vertices.first().copied().unwrap_or_default();
    let mut colors = first.has_rgb.then(|| Vec::with_capacity(vertices.len()));
    let mut normals = first.has_normal.then(|| Vec::with_capacity(vertices.len()));
    let mut labels = first.has_class.then(|| Vec::with_capacity(vertices.len()));
    for (i, v) in vertices.iter().enumerate() {
        if !v.xyz.iter().all(|c| c.is_finite()) {
            return Err(FormatError::file(
                path,
                format!(
                    "vertex {i} has a non-finite coordinate ({}, {}, {})",
                    v.xyz[0], v.xyz[1], v.xyz[2]
                ),
            ));
        }
        cloud.positions.push(v.xyz);
        if let Some(c) = colors.as_mut() {
            c.push(v.rgb);
        }
        if let Some(n) = normals.as_mut() {
            n.push(v.normal);
        }
        if let Some(l) = labels.as_mut() {
            if !(0.0..=255.0).contains(&v.class) || v.class.fract() != 0.0 {
                return Err(FormatError::file(
                    path,
                    format!(
                        "vertex {i} has class {} (expected an integer 0-255)",
                        v.class
                    ),
                ));
            }
            l.push(v.class as u8);
        }
    }
    cloud.colors = colors;
    cloud.normals = normals;
    cloud.labels = labels;
    Ok(cloud)
}

/// Summary of a PLY header: format, vertex count and vertex property names.
#[derive(Clone, Debug, PartialEq)]
pub struct PlyHeaderSummary {
    /// `ascii`, `binary_little_endian` or `binary_big_endian`.
    pub format: String,
    /// Vertices in the file.
    pub vertex_count: usize,
    /// The vertex element's property names, in order.
    pub vertex_properties: Vec<String>,
}

/// Reads only the header of a PLY file.
pub fn read_header(path: &Path) -> Result<PlyHeaderSummary, FormatError> {
    let f = std::fs::File::open(path).map_err(|source| FormatError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    let mut reader = ply_rs_bw::parser::Reader::new(std::io::BufReader::new(f));
    let parser = ply_rs_bw::parser::Parser::<ply_rs_bw::ply::DefaultElement>::new();
    let header = parser
        .read_header(&mut reader)
        .map_err(|e| FormatError::file(path, format!("invalid PLY header: {e}")))?;
    let vertex = header
        .elements
        .get("vertex")
        .ok_or_else(|| FormatError::file(path, "PLY has no 'vertex' element"))?;
    Ok(PlyHeaderSummary {
        format: format!("{:?}", header.encoding),
        vertex_count: vertex.count,
        vertex_properties: vertex.properties.keys().cloned().collect(),
    })
}

/// Writes a cloud as binary little-endian PLY, atomically.
pub fn write(path: &Path, cloud: &PointCloud, comments: &[String]) -> Result<(), FormatError> {
    let wrap = |source| FormatError::Write {
        path: path.to_path_buf(),
        source,
    };
    if let Some(c) = &cloud.colors {
        if c.len() != cloud.len() {
            return Err(FormatError::file(
                path,
                format!("{} colours for {} points", c.len(), cloud.len()),
            ));
        }
    }
    if let Some(l) = &cloud.labels {
        if l.len() != cloud.len() {
            return Err(FormatError::file(
                path,
                format!("{} labels for {} points", l.len(), cloud.len()),
            ));
        }
    }
    let mut f = AtomicFile::create(path)?;
    let mut header = String::from("ply\nformat binary_little_endian 1.0\n");
    for c in comments {
        header.push_str(&format!("comment {}\n", c.replace('\n', " ")));
    }
    header.push_str(&format!(
        "element vertex {}\nproperty double x\nproperty double y\nproperty double z\n",
        cloud.len()
    ));
    if cloud.colors.is_some() {
        header.push_str("property uchar red\nproperty uchar green\nproperty uchar blue\n");
    }
    if cloud.normals.is_some() {
        header.push_str("property float nx\nproperty float ny\nproperty float nz\n");
    }
    if cloud.labels.is_some() {
        header.push_str("property uchar class\n");
    }
    header.push_str("end_header\n");
    f.write_all(header.as_bytes()).map_err(wrap)?;
    let mut rec = Vec::with_capacity(28);
    for i in 0..cloud.len() {
        rec.clear();
        for v in cloud.positions[i] {
            rec.extend_from_slice(&v.to_le_bytes());
        }
        if let Some(c) = &cloud.colors {
            rec.extend_from_slice(&c[i]);
        }
        if let Some(n) = &cloud.normals {
            for v in n[i] {
                rec.extend_from_slice(&v.to_le_bytes());
            }
        }
        if let Some(l) = &cloud.labels {
            rec.push(l[i]);
        }
        f.write_all(&rec).map_err(wrap)?;
    }
    f.commit()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tmp_ply(dir: &tempfile::TempDir, name: &str, bytes: &[u8]) -> std::path::PathBuf {
        let p = dir.path().join(name);
        std::fs::write(&p, bytes).expect("write");
        p
    }

    #[test]
    fn reads_ascii_and_both_binary_encodings_in_any_order() -> Result<(), FormatError> {
        let dir = tempfile::tempdir().expect("tempdir");
        let ascii = b"ply\nformat ascii 1.0\ncomment made by hand\nelement face 1\nproperty list uchar int vertex_indices\nelement vertex 2\nproperty uchar blue\nproperty float z\nproperty float x\nproperty float y\nproperty ushort red\nproperty ushort green\nproperty float scalar_Classification\nend_header\n3 0 1 1\n7 3.5 1.0 2.0 65535 0 2\n9 -1.0 4.0 5.5 32768 257 6 \n";
        let c = read(&tmp_ply(&dir, "a.ply", ascii))?;
        assert_eq!(c.positions, vec![[1.0, 2.0, 3.5], [4.0, 5.5, -1.0]]);
        assert_eq!(c.colors, Some(vec![[255, 0, 7], [128, 1, 9]]));
        assert_eq!(c.labels, Some(vec![2, 6]));
        assert_eq!(c.normals, None);
        // Big endian, double coordinates, normals.
        let mut be = b"ply\nformat binary_big_endian 1.0\nelement vertex 1\nproperty double x\nproperty double y\nproperty double z\nproperty float nx\nproperty float ny\nproperty float nz\nproperty uchar label\nend_header\n".to_vec();
        for v in [587_000.125f64, 4_389_000.5, 290.25] {
            be.extend_from_slice(&v.to_be_bytes());
        }
        for v in [0.0f32, 0.0, 1.0] {
            be.extend_from_slice(&v.to_be_bytes());
        }
        be.push(4);
        let c = read(&tmp_ply(&dir, "be.ply", &be))?;
        assert_eq!(c.positions, vec![[587_000.125, 4_389_000.5, 290.25]]);
        assert_eq!(c.normals, Some(vec![[0.0, 0.0, 1.0]]));
        assert_eq!(c.labels, Some(vec![4]));
        // Our own writer round-trips exactly.
        let cloud = PointCloud {
            positions: vec![[0.1, 0.2, 0.3], [587_000.123456789, 4.4e6, -7.0]],
            colors: Some(vec![[1, 2, 3], [250, 251, 252]]),
            normals: Some(vec![[0.0, 1.0, 0.0], [1.0, 0.0, 0.0]]),
            labels: Some(vec![0, 8]),
        };
        let p = dir.path().join("rt.ply");
        write(&p, &cloud, &[])?;
        assert_eq!(read(&p)?, cloud);
        Ok(())
    }

    #[test]
    fn malformed_plys_are_clear_errors() {
        let dir = tempfile::tempdir().expect("tempdir");
        let header = |n: &str| {
            format!("ply\nformat binary_little_endian 1.0\nelement vertex {n}\nproperty float x\nproperty float y\nproperty float z\nend_header\n")
        };
        let mut one = header("2").into_bytes();
        for v in [1.0f32, 2.0, 3.0] {
            one.extend_from_slice(&v.to_le_bytes());
        }
        let mut nan = header("1").into_bytes();
        for v in [1.0f32, f32::NAN, 3.0] {
            nan.extend_from_slice(&v.to_le_bytes());
        }
        let huge = {
            let mut b = header("1000000000000").into_bytes();
            b.extend_from_slice(&[0u8; 24]);
            b
        };
        let cases: Vec<(&str, Vec<u8>, &str)> = vec![
            ("truncated.ply", one, "vertex data does not match the header (2 vertices declared)"),
            ("nan.ply", nan, "vertex 0 has a non-finite coordinate"),
            ("huge.ply", huge, "1000000000000 vertices declared"),
            ("noz.ply", b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nend_header\n1 2\n".to_vec(), "no 'z' property"),
            ("ascii.ply", b"ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\nend_header\n1 2 3\n1 2 oops\n".to_vec(), "vertex data does not match"),
            ("notply.ply", b"PK\x03\x04 zip".to_vec(), "invalid PLY header"),
            ("noverts.ply", b"ply\nformat ascii 1.0\nelement face 0\nproperty list uchar int vertex_indices\nend_header\n".to_vec(), "no 'vertex' element"),
        ];
        for (name, bytes, expected) in cases {
            let e = read(&tmp_ply(&dir, name, &bytes))
                .expect_err(name)
                .to_string();
            assert!(e.contains(expected) && e.contains(name), "{name}: {e}");
        }
    }

    #[test]
    fn written_header_reads_back() -> Result<(), FormatError> {
        let dir = tempfile::tempdir().expect("tempdir");
        let p = dir.path().join("c.ply");
        let cloud = PointCloud {
            positions: vec![[1.0, 2.0, 3.0], [4.0, 5.0, 6.5]],
            colors: Some(vec![[1, 2, 3], [4, 5, 6]]),
            normals: None,
            labels: Some(vec![0, 8]),
        };
        write(&p, &cloud, &["made by a test".into()])?;
        let h = read_header(&p)?;
        assert_eq!(h.vertex_count, 2);
        assert_eq!(
            h.vertex_properties,
            ["x", "y", "z", "red", "green", "blue", "class"]
        );
        let len = std::fs::metadata(&p).expect("stat").len() as usize;
        let header_len = std::fs::read(&p)
            .expect("read")
            .windows(11)
            .position(|w| w == b"end_header\n")
            .expect("end")
            + 11;
        assert_eq!(len - header_len, 2 * 28);
        std::fs::write(&p, b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty flot x\nend_header\n").expect("write");
        assert!(read_header(&p)
            .expect_err("bad type")
            .to_string()
            .contains("c.ply"));
        Ok(())
    }
}
