//! Ground-truth tracks CSV (UAV or simulator): header
//! `time_s,id,class,x1,y1,x2,y2,x3,y3,x4,y4,z,height_m`, one row per road user per sample,
//! footprint corners counter-clockwise from the front-left, in the world CRS.

use super::{parse_f64, FormatError};
use crate::domain::{FootprintSample, RoadUserClass, TrackId};
use std::fmt::Write as _;
use std::path::Path;

/// The header, as outside tools write and read it.
pub const HEADER: &str = "time_s,id,class,x1,y1,x2,y2,x3,y3,x4,y4,z,height_m";

/// Parses the bundle's ground-truth CSV; errors name the line.
pub fn parse(text: &str, path: &Path) -> Result<Vec<FootprintSample>, FormatError> {
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty());
    match lines.next() {
        None => {
            return Err(FormatError::file(
                path,
                format!("empty file: expected header '{HEADER}'"),
            ))
        }
        Some((i, h)) => {
            let cols: Vec<&str> = h.split(',').map(str::trim).collect();
            let expected: Vec<&str> = HEADER.split(',').collect();
            if cols != expected {
                return Err(FormatError::line(
                    path,
                    i + 1,
                    format!("header is '{}', expected '{HEADER}'", h.trim()),
                ));
            }
        }
    }
    let mut out = Vec::new();
    for (i, raw) in lines {
        let line = i + 1;
        let f: Vec<&str> = raw.split(',').map(str::trim).collect();
        if f.len() != 13 {
            return Err(FormatError::line(
                path,
                line,
                format!("expected 13 fields, found {}", f.len()),
            ));
        }
        let time_s = parse_f64(f[0], "time_s", path, line)?;
        let id = f[1].parse::<u32>().map_err(|_| {
            FormatError::line(
                path,
                line,
                format!("id = '{}' is not a non-negative integer", f[1]),
            )
        })?;
        let class = RoadUserClass::from_name(f[2]).ok_or_else(|| {
            FormatError::line(
                path,
                line,
                format!(
                    "class = '{}' is not one of car, bus, truck, pedestrian, bicyclist, motorcyclist",
                    f[2]
                ),
            )
        })?;
        let names = ["x1", "y1", "x2", "y2", "x3", "y3", "x4", "y4"];
        let mut c = [[0.0; 2]; 4];
        for k in 0..8 {
            c[k / 2][k % 2] = parse_f64(f[3 + k], names[k], path, line)?;
        }
        let z = parse_f64(f[11], "z", path, line)?;
        let height_m = parse_f64(f[12], "height_m", path, line)?;
        if height_m < 0.0 {
            return Err(FormatError::line(
                path,
                line,
                format!("height_m = {height_m} is negative"),
            ));
        }
        out.push(FootprintSample {
            time_s,
            id: TrackId(id),
            class,
            corners_xy: c,
            z,
            height_m,
        });
    }
    Ok(out)
}

/// Reads the bundle's ground-truth CSV.
pub fn read(path: &Path) -> Result<Vec<FootprintSample>, FormatError> {
    parse(&super::read_text(path)?, path)
}

/// Formats samples; times with 6 decimals (microseconds), coordinates exact.
pub fn to_string(samples: &[FootprintSample]) -> String {
    let mut s = String::with_capacity(samples.len() * 160);
    s.push_str(HEADER);
    s.push('\n');
    for g in samples {
        let _ = write!(s, "{:.6},{},{}", g.time_s, g.id, g.class);
        for c in &g.corners_xy {
            let _ = write!(s, ",{},{}", c[0], c[1]);
        }
        let _ = writeln!(s, ",{},{}", g.z, g.height_m);
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_errors() -> Result<(), FormatError> {
        let g = FootprintSample {
            time_s: 0.04,
            id: TrackId(3),
            class: RoadUserClass::Bicyclist,
            corners_xy: [[1.0, 2.0], [0.0, 2.0], [0.0, 1.5], [1.0, 1.5]],
            z: 290.25,
            height_m: 1.7,
        };
        let p = Path::new("gt.csv");
        assert_eq!(parse(&to_string(std::slice::from_ref(&g)), p)?, vec![g]);
        for (text, expected) in [
            ("", "empty file"),
            ("time,id\n", "line 1: header is 'time,id'"),
            (
                &format!("{HEADER}\n0,1,car,1,2,3\n"),
                "line 2: expected 13 fields, found 6",
            ),
            (
                &format!("{HEADER}\n0,1,van,0,0,0,0,0,0,0,0,0,1\n"),
                "line 2: class = 'van'",
            ),
            (
                &format!("{HEADER}\n0,-1,car,0,0,0,0,0,0,0,0,0,1\n"),
                "id = '-1'",
            ),
            (
                &format!("{HEADER}\n0,1,car,0,0,0,0,0,0,0,0,0,-1\n"),
                "height_m = -1 is negative",
            ),
        ] {
            let err = parse(text, p).expect_err(text).to_string();
            assert!(err.contains(expected) && err.contains("gt.csv"), "{err}");
        }
        Ok(())
    }
}
