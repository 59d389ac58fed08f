//! LAS and LAZ point clouds (the `las` crate, with `laz` for compressed files), keeping
//! classification, colour, and the CRS that the GeoTIFF keys declare.
//!
//! LAS classification codes are ASPRS's (2 ground, 6 building, ...), not the paper's nine
//! semantic classes; they are kept as they are and the static stage maps them.

use super::FormatError;
use crate::domain::PointCloud;
use std::path::Path;

/// A LAS/LAZ cloud and what its header says about its CRS.
#[derive(Clone, Debug, PartialEq)]
pub struct LasCloud {
    /// The points, colours and classifications.
    pub cloud: PointCloud,
    /// EPSG code of the horizontal CRS (GeoKey ProjectedCSType 3072, or GeographicType 2048).
    pub epsg: Option<u32>,
    /// EPSG code of the vertical CRS (GeoKey VerticalCSType 4096).
    pub vertical_epsg: Option<u32>,
    /// Point data record format.
    pub point_format: u8,
}

/// GeoKeys from the GeoKeyDirectoryTag VLR (LASF_Projection, record 34735): a header of four u16
/// (version, revision, minor, number of keys), then per key (id, location, count, value); with
/// location 0 the value is the key's value itself.
fn geokeys(header: &las::Header) -> Vec<(u16, u16)> {
    let Some(vlr) = header
        .vlrs()
        .iter()
        .find(|v| v.user_id.trim_end_matches('\0') == "LASF_Projection" && v.record_id == 34735)
    else {
        return Vec::new();
    };
    let words: Vec<u16> = vlr
        .data
        .chunks_exact(2)
        .map(|c| u16::from_le_bytes([c[0], c[1]]))
        .collect();
    let n = words.get(3).copied().unwrap_or(0) as usize;
    (0..n)
        .filter_map(|k| {
            let e = words.get(4 + 4 * k..8 + 4 * k)?;
            (e[1] == 0).then_some((e[0], e[3]))
        })
        .collect()
}

/// Reads a .las or .laz file.
pub fn read(path: &Path) -> Result<LasCloud, FormatError> {
    let mut reader = las::Reader::from_path(path)
        .map_err(|e| FormatError::file(path, format!("not a readable LAS/LAZ file: {e}")))?;
    let header = reader.header().clone();
    let declared = header.number_of_points();
    let keys = geokeys(&header);
    let key = |id: u16| {
        keys.iter()
            .find(|(k, v)| *k == id && *v != 0 && *v != 32767)
            .map(|(_, v)| *v as u32)
    };
    let point_format = header.point_format().to_u8().unwrap_or(255);
    let has_color = header.point_format().has_color;
    // Grow as points arrive: the declared count may be wrong.
    let mut cloud = PointCloud {
        positions: Vec::with_capacity(declared.min(1 << 20) as usize),
        colors: has_color.then(Vec::new),
        normals: None,
        labels: Some(Vec::new()),
    };
    let mut colors16 = Vec::new();
    for (i, p) in reader.points().enumerate() {
        let p = p.map_err(|e| {
            FormatError::file(path, format!("point {i} of {declared} declared: {e}"))
        })?;
        if !(p.x.is_finite() && p.y.is_finite() && p.z.is_finite()) {
            return Err(FormatError::file(
                path,
                format!("point {i} has a non-finite coordinate"),
            ));
        }
        cloud.positions.push([p.x, p.y, p.z]);
        if let Some(l) = cloud.labels.as_mut() {
            l.push(u8::from(p.classification));
        }
        if has_color {
            let c = p.color.unwrap_or_default();
            colors16.push([c.red, c.green, c.blue]);
        }
    }
    if cloud.positions.len() as u64 != declared {
        return Err(FormatError::file(
            path,
            format!(
                "{declared} points declared but {} read",
                cloud.positions.len()
            ),
        ));
    }
    if has_color {
        // Colours are 16-bit by the spec, but some writers store 8-bit values: keep those as they are.
        let eight_bit = colors16.iter().flatten().all(|c| *c <= 255);
        cloud.colors = Some(
            colors16
                .iter()
                .map(|c| c.map(|v| if eight_bit { v as u8 } else { (v >> 8) as u8 }))
                .collect(),
        );
    }
    Ok(LasCloud {
        cloud,
        epsg: key(3072).or(key(2048)),
        vertical_epsg: key(4096),
        point_format,
    })
}
