//! PLY point clouds. This module writes binary little-endian PLY (`double x, y, z`, `uchar red,
//! green, blue`, `uchar class`) and reads any PLY's header; the full reader of every PLY variant
//! lives here too once the static stage needs it.

use super::atomic::AtomicFile;
use super::FormatError;
use crate::domain::PointCloud;
use std::io::Write;
use std::path::Path;

/// Summary of a PLY header: format, vertex count and vertex property names.
#[derive(Clone, Debug, PartialEq)]
pub struct PlyHeaderSummary {
    pub format: String,
    pub vertex_count: usize,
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

    #[test]
    fn written_header_reads_back() -> Result<(), FormatError> {
        let dir = tempfile::tempdir().expect("tempdir");
        let p = dir.path().join("c.ply");
        let cloud = PointCloud {
            positions: vec![[1.0, 2.0, 3.0], [4.0, 5.0, 6.5]],
            colors: Some(vec![[1, 2, 3], [4, 5, 6]]),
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
