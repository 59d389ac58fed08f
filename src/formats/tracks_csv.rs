//! Reading `tracks.csv` (the twin's trajectory table, see `export::tracks` for the columns):
//! what `roadtwin eval` and the demo's accuracy table read. Columns are found by name (extra
//! columns are allowed, order is free); a malformed value names its line and column.

use super::FormatError;
use crate::domain::RoadUserClass;
use std::path::Path;

/// One row: a road user at one camera frame.
#[derive(Clone, Debug, PartialEq)]
pub struct TrackRow {
    /// Scene-clock time, s.
    pub time_s: f64,
    /// The camera frame that gave the step.
    pub frame: u32,
    /// That frame's camera.
    pub camera: String,
    /// The road user's identity.
    pub id: u64,
    /// Its class.
    pub class: RoadUserClass,
    /// Footprint centre and ground height, scene CRS.
    pub xyz: [f64; 3],
    /// Heading, radians counter-clockwise from east.
    pub heading_rad: f64,
    /// Length, width, height, m.
    pub size_m: [f64; 3],
    /// Speed, m/s (a magnitude).
    pub speed_mps: f64,
    /// Footprint corners counter-clockwise from front-left, scene CRS.
    pub corners_xy: [[f64; 2]; 4],
    /// Whether the motion model bridged a gap here.
    pub interpolated: bool,
}

/// `tracks.csv`'s columns, in the order roadtwin writes them (a contract: outside tools read
/// them by these names).
pub const COLUMNS: [&str; 25] = [
    "time_s",
    "frame",
    "camera",
    "id",
    "class",
    "x",
    "y",
    "z",
    "heading_rad",
    "length_m",
    "width_m",
    "height_m",
    "speed_mps",
    "accel_mps2",
    "x1",
    "y1",
    "x2",
    "y2",
    "x3",
    "y3",
    "x4",
    "y4",
    "lat_deg",
    "lon_deg",
    "interpolated",
];

/// The columns the reader needs (`accel_mps2`, `lat_deg` and `lon_deg` may be absent).
const NEEDED: [usize; 22] = [
    0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 14, 15, 16, 17, 18, 19, 20, 21, 24,
];

/// Reads every row.
pub fn read(path: &Path) -> Result<Vec<TrackRow>, FormatError> {
    let mut r = csv::Reader::from_path(path).map_err(|e| FormatError::File {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    let header: Vec<String> = r
        .headers()
        .map_err(|e| FormatError::File {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?
        .iter()
        .map(|h| h.trim().to_string())
        .collect();
    let mut col = [0usize; 22];
    for (k, &c) in NEEDED.iter().enumerate() {
        let name = COLUMNS[c];
        col[k] = header
            .iter()
            .position(|h| h == name)
            .ok_or_else(|| FormatError::Line {
                path: path.to_path_buf(),
                line: 1,
                message: format!("no column '{name}' in the header"),
            })?;
    }
    let mut rows = Vec::new();
    for (k, rec) in r.records().enumerate() {
        let line = k + 2;
        let rec = rec.map_err(|e| FormatError::Line {
            path: path.to_path_buf(),
            line,
            message: e.to_string(),
        })?;
        let field = |i: usize| rec.get(col[i]).unwrap_or("").trim();
        let num = |i: usize| -> Result<f64, FormatError> {
            let s = field(i);
            s.parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| FormatError::Line {
                    path: path.to_path_buf(),
                    line,
                    message: format!("{} = '{s}' is not a finite number", COLUMNS[NEEDED[i]]),
                })
        };
        let int = |i: usize| -> Result<u64, FormatError> {
            let s = field(i);
            s.parse::<u64>().map_err(|_| FormatError::Line {
                path: path.to_path_buf(),
                line,
                message: format!("{} = '{s}' is not a whole number", COLUMNS[NEEDED[i]]),
            })
        };
        let class = RoadUserClass::from_name(field(4)).ok_or_else(|| FormatError::Line {
            path: path.to_path_buf(),
            line,
            message: format!("class = '{}' is not a road-user class", field(4)),
        })?;
        let mut corners = [[0.0; 2]; 4];
        for (c, corner) in corners.iter_mut().enumerate() {
            *corner = [num(13 + 2 * c)?, num(14 + 2 * c)?];
        }
        rows.push(TrackRow {
            time_s: num(0)?,
            frame: int(1)? as u32,
            camera: field(2).to_string(),
            id: int(3)?,
            class,
            xyz: [num(5)?, num(6)?, num(7)?],
            heading_rad: num(8)?,
            size_m: [num(9)?, num(10)?, num(11)?],
            speed_mps: num(12)?,
            corners_xy: corners,
            interpolated: matches!(field(21), "1" | "true"),
        });
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_by_column_name_and_errors_that_name_the_line() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("tracks.csv");
        let header = "time_s,frame,camera,id,class,x,y,z,heading_rad,length_m,width_m,height_m,speed_mps,accel_mps2,x1,y1,x2,y2,x3,y3,x4,y4,lat_deg,lon_deg,interpolated";
        std::fs::write(
            &p,
            format!("{header}\n0.5,15,cam1,3,car,10,20,1,0.1,4.5,1.8,1.5,9,0,12,21,8,21,8,19,12,19,48.1,16.3,1\n"),
        )
        .unwrap();
        let rows = read(&p).unwrap();
        assert_eq!(rows.len(), 1);
        let r = &rows[0];
        assert_eq!((r.frame, r.id, r.camera.as_str()), (15, 3, "cam1"));
        assert_eq!(r.class, RoadUserClass::Car);
        assert_eq!(r.corners_xy[1], [8.0, 21.0]);
        assert!(r.interpolated);
        std::fs::write(
            &p,
            format!("{header}\n0.5,15,cam1,3,car,10,20,1,0.1,4.5,1.8,1.5,9,0,12,21,8,21,8,19,12,19,48.1,16.3,0\n0.6,16,cam1,3,car,ten,20,1,0.1,4.5,1.8,1.5,9,0,12,21,8,21,8,19,12,19,48.1,16.3,0\n"),
        )
        .unwrap();
        let e = read(&p).unwrap_err().to_string();
        assert!(e.contains("line 3") && e.contains("x = 'ten'"), "{e}");
        std::fs::write(&p, "time_s,frame\n").unwrap();
        let e = read(&p).unwrap_err().to_string();
        assert!(e.contains("no column 'camera'"), "{e}");
    }
}
