//! OpenDroneMap `gcp_list.txt`: line 1 the CRS, then one observation per line,
//! `geo_x geo_y geo_z px_x px_y image_name [gcp_name]`, separated by spaces or tabs.
//!
//! Real files vary: a trailing TAB after the header (ODM's copr dataset), old-style headers such
//! as `WGS84 UTM 17N` with no name column (bellus), trailing spaces. All of those read; a file
//! without a header, or a row with missing or non-numeric fields, is an error naming the line.

use super::{parse_f64, read_text, FormatError};
use crate::domain::{GcpList, GcpObservation};
use std::fmt::Write as _;
use std::path::Path;

/// Parses the text of a `gcp_list.txt` that came from `path`.
pub fn parse(text: &str, path: &Path) -> Result<GcpList, FormatError> {
    let mut lines = text.lines().enumerate();
    let crs = loop {
        match lines.next() {
            None => {
                return Err(FormatError::file(
                    path,
                    "empty file: expected a CRS header line",
                ))
            }
            Some((_, l)) if l.trim().is_empty() => continue,
            Some((i, l)) => {
                let header = l.trim();
                let tokens: Vec<&str> = header.split_whitespace().collect();
                if tokens.len() >= 3 && tokens[0].parse::<f64>().is_ok() {
                    return Err(FormatError::line(
                        path,
                        i + 1,
                        format!(
                            "expected a CRS header (EPSG:xxxx, a proj4 string or 'WGS84 UTM 17N'), found a data row '{header}'"
                        ),
                    ));
                }
                break header.to_string();
            }
        }
    };
    let mut observations = Vec::new();
    for (i, raw) in lines {
        let line_no = i + 1;
        let l = raw.trim();
        if l.is_empty() || l.starts_with('#') {
            continue;
        }
        let t: Vec<&str> = l.split_whitespace().collect();
        if t.len() < 6 {
            return Err(FormatError::line(
                path,
                line_no,
                format!(
                    "expected 'geo_x geo_y geo_z px_x px_y image_name [gcp_name]', found {} field(s): '{l}'",
                    t.len()
                ),
            ));
        }
        let names = ["geo_x", "geo_y", "geo_z", "px_x", "px_y"];
        let mut v = [0.0; 5];
        for k in 0..5 {
            v[k] = parse_f64(t[k], names[k], path, line_no)?;
        }
        observations.push(GcpObservation {
            point_in_world: [v[0], v[1], v[2]],
            px_in_image: [v[3], v[4]],
            image_name: t[5].to_string(),
            gcp_name: t.get(6).map(|s| s.to_string()),
        });
    }
    Ok(GcpList { crs, observations })
}

/// Reads and parses a `gcp_list.txt`.
pub fn read(path: &Path) -> Result<GcpList, FormatError> {
    parse(&read_text(path)?, path)
}

/// Formats a GCP list (values printed as the shortest text that reads back to the same f64).
pub fn to_string(list: &GcpList) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "{}", list.crs);
    for o in &list.observations {
        let [x, y, z] = o.point_in_world;
        let [u, v] = o.px_in_image;
        let _ = write!(s, "{x} {y} {z} {u} {v} {}", o.image_name);
        if let Some(n) = &o.gcp_name {
            let _ = write!(s, " {n}");
        }
        s.push('\n');
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p() -> &'static Path {
        Path::new("gcp_list.txt")
    }

    #[test]
    fn reads_named_rows_and_round_trips() -> Result<(), FormatError> {
        let text = "EPSG:32617\t\n587001.5 4389002.25 290.1 100.5 200.25 cam1.png gcp01\n\n587003 4389004 290 10 20 cam2.png gcp02\n";
        let list = parse(text, p())?;
        assert_eq!(list.crs, "EPSG:32617");
        assert_eq!(list.observations.len(), 2);
        assert_eq!(list.observations[0].gcp_name.as_deref(), Some("gcp01"));
        assert_eq!(list.observations[1].px_in_image, [10.0, 20.0]);
        assert_eq!(parse(&to_string(&list), p())?, list);
        Ok(())
    }

    #[test]
    fn old_style_header_without_names() -> Result<(), FormatError> {
        let list = parse(
            "WGS84 UTM 17N \n544256.7 5320919.9 5 3044 2622 IMG_0525.jpg \n",
            p(),
        )?;
        assert_eq!(list.crs, "WGS84 UTM 17N");
        assert_eq!(list.observations[0].gcp_name, None);
        Ok(())
    }

    #[test]
    fn malformed_input_names_line_and_value() {
        let cases = [
            ("", "empty file"),
            ("10 20 a.jpg\n", "line 1: expected a CRS header"),
            ("EPSG:1\n1 2 3 4 a.png\n", "line 2: expected 'geo_x"),
            (
                "EPSG:1\n1 2 x 4 5 a.png\n",
                "line 2: geo_z = 'x' is not a number",
            ),
            (
                "EPSG:1\n\n1 2 3 NaN 5 a.png\n",
                "line 3: px_x = NaN is not finite",
            ),
        ];
        for (text, expected) in cases {
            let err = parse(text, p()).expect_err(text).to_string();
            assert!(
                err.contains(expected),
                "{err:?} should contain {expected:?}"
            );
            assert!(err.contains("gcp_list.txt"), "{err}");
        }
    }
}
