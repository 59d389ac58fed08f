//! Drone (UAV) trajectory tables in the layout of geo-trax (Fonod et al., the Songdo Traffic
//! dataset): one row per vehicle per video frame, comma-separated, columns by name:
//!
//! ```text
//! Vehicle_ID,Timestamp,Frame_Number,Ortho_X,Ortho_Y,Local_X,Local_Y,Latitude,Longitude,
//! Vehicle_Length,Vehicle_Width,Vehicle_Class,Vehicle_Speed,Vehicle_Acceleration,Road_Section,
//! Lane_Number,Visibility
//! ```
//!
//! The reader needs `Vehicle_ID`, `Timestamp` (`YYYY-MM-DD HH:MM:SS[.fff]`, the drone's
//! clock), `Latitude`, `Longitude` (WGS 84 degrees), `Vehicle_Length`, `Vehicle_Width` (m; may
//! be empty: the Songdo sample has four vehicles without a size) and `Vehicle_Class` (0 car,
//! 1 bus, 2 truck, 3 motorcycle); `Local_X/Local_Y` (a projected CRS of
//! the table's own), `Frame_Number` and `Vehicle_Speed` (km/h, empty in a track's first frames)
//! are kept when present; the rest is ignored. The table has no heading and no height.

use super::FormatError;
use crate::domain::RoadUserClass;
use std::fmt::Write as _;
use std::path::Path;

/// One row.
#[derive(Clone, Debug, PartialEq)]
pub struct GeoTraxRow {
    /// The vehicle's id.
    pub id: u64,
    /// Seconds since 1970-01-01 00:00 of the table's clock (a civil time without a zone).
    pub timestamp_s: f64,
    /// The drone video's frame, when given.
    pub frame: Option<u32>,
    /// WGS 84 latitude, degrees.
    pub lat_deg: f64,
    /// WGS 84 longitude, degrees.
    pub lon_deg: f64,
    /// `Local_X`, `Local_Y` of the table's projected CRS, when given.
    pub local_xy: Option<[f64; 2]>,
    /// `None` where the table leaves it empty.
    pub length_m: Option<f64>,
    /// Width, m; `None` where empty.
    pub width_m: Option<f64>,
    /// The class (0 car, 1 bus, 2 truck, 3 motorcycle).
    pub class: RoadUserClass,
    /// `Vehicle_Speed`, km/h, when given.
    pub speed_kmh: Option<f64>,
}

/// The columns a table must have, and the header [`write`] writes.
pub const NEEDED: [&str; 7] = [
    "Vehicle_ID",
    "Timestamp",
    "Latitude",
    "Longitude",
    "Vehicle_Length",
    "Vehicle_Width",
    "Vehicle_Class",
];

/// Whether a CSV header line is a geo-trax table's.
pub fn is_geotrax_header(line: &str) -> bool {
    let cols: Vec<&str> = line.split(',').map(str::trim).collect();
    NEEDED.iter().all(|n| cols.contains(n))
}

/// geo-trax's classes, by code: 0 car, 1 bus, 2 truck, 3 motorcycle (vehicles only).
pub const CLASSES: [RoadUserClass; 4] = [
    RoadUserClass::Car,
    RoadUserClass::Bus,
    RoadUserClass::Truck,
    RoadUserClass::Motorcyclist,
];

/// geo-trax's class codes.
pub fn class_from_code(code: u32) -> Option<RoadUserClass> {
    CLASSES.get(code as usize).copied()
}

fn code_from_class(c: RoadUserClass) -> Option<u32> {
    CLASSES.iter().position(|k| *k == c).map(|i| i as u32)
}

/// Days from 1970-01-01 to a proleptic Gregorian date (Howard Hinnant's `days_from_civil`).
fn days_from_civil(y: i64, m: i64, d: i64) -> i64 {
    let y = if m <= 2 { y - 1 } else { y };
    let era = y.div_euclid(400);
    let yoe = y - era * 400;
    let mp = (m + 9) % 12;
    let doy = (153 * mp + 2) / 5 + d - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    era * 146_097 + doe - 719_468
}

/// `YYYY-MM-DD HH:MM:SS[.fff]` (or with a `T`) as seconds since 1970-01-01 00:00.
pub fn parse_timestamp_s(text: &str) -> Option<f64> {
    let t = text.trim();
    let (date, time) = t.split_once([' ', 'T'])?;
    let mut d = date.split('-');
    let (y, mo, da): (i64, i64, i64) = (
        d.next()?.parse().ok()?,
        d.next()?.parse().ok()?,
        d.next()?.parse().ok()?,
    );
    if d.next().is_some() || !(1..=12).contains(&mo) || !(1..=31).contains(&da) {
        return None;
    }
    let mut h = time.split(':');
    let (hh, mm): (i64, i64) = (h.next()?.parse().ok()?, h.next()?.parse().ok()?);
    let ss: f64 = h.next()?.parse().ok()?;
    if h.next().is_some()
        || !(0..24).contains(&hh)
        || !(0..60).contains(&mm)
        || !(0.0..61.0).contains(&ss)
    {
        return None;
    }
    Some(days_from_civil(y, mo, da) as f64 * 86_400.0 + (hh * 3600 + mm * 60) as f64 + ss)
}

/// Formats seconds since 1970 as `YYYY-MM-DD HH:MM:SS.fff`.
pub fn format_timestamp(seconds: f64) -> String {
    let ms = (seconds * 1000.0).round() as i64;
    let (days, rem) = (ms.div_euclid(86_400_000), ms.rem_euclid(86_400_000));
    // civil_from_days
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}-{m:02}-{d:02} {:02}:{:02}:{:02}.{:03}",
        rem / 3_600_000,
        rem / 60_000 % 60,
        rem / 1000 % 60,
        rem % 1000
    )
}

/// Parses a table.
pub fn parse(text: &str, path: &Path) -> Result<Vec<GeoTraxRow>, FormatError> {
    let mut r = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .from_reader(text.as_bytes());
    let header: Vec<String> = r
        .headers()
        .map_err(|e| FormatError::file(path, e.to_string()))?
        .iter()
        .map(str::to_string)
        .collect();
    let find = |name: &str| header.iter().position(|h| h == name);
    let mut col = [0usize; 7];
    for (k, name) in NEEDED.iter().enumerate() {
        col[k] = find(name).ok_or_else(|| {
            FormatError::line(
                path,
                1,
                format!("no column '{name}' in the header (a geo-trax table needs {NEEDED:?})"),
            )
        })?;
    }
    let (c_frame, c_lx, c_ly, c_speed) = (
        find("Frame_Number"),
        find("Local_X"),
        find("Local_Y"),
        find("Vehicle_Speed"),
    );
    let mut rows = Vec::new();
    for (k, rec) in r.records().enumerate() {
        let line = k + 2;
        let rec = rec.map_err(|e| FormatError::line(path, line, e.to_string()))?;
        let get = |c: usize| rec.get(c).unwrap_or("");
        let num = |c: usize, name: &str| super::parse_f64(get(c), name, path, line);
        let opt = |c: Option<usize>, name: &str| -> Result<Option<f64>, FormatError> {
            match c {
                Some(c) if !get(c).is_empty() => num(c, name).map(Some),
                _ => Ok(None),
            }
        };
        let id = get(col[0]).parse::<u64>().map_err(|_| {
            FormatError::line(
                path,
                line,
                format!(
                    "Vehicle_ID = '{}' is not a non-negative integer",
                    get(col[0])
                ),
            )
        })?;
        let timestamp_s = parse_timestamp_s(get(col[1])).ok_or_else(|| {
            FormatError::line(
                path,
                line,
                format!(
                    "Timestamp = '{}' is not YYYY-MM-DD HH:MM:SS[.fff]",
                    get(col[1])
                ),
            )
        })?;
        let lat_deg = num(col[2], "Latitude")?;
        let lon_deg = num(col[3], "Longitude")?;
        if !(-90.0..=90.0).contains(&lat_deg) || !(-180.0..=180.0).contains(&lon_deg) {
            return Err(FormatError::line(
                path,
                line,
                format!("Latitude {lat_deg}, Longitude {lon_deg} are not WGS 84 degrees"),
            ));
        }
        let length_m = opt(Some(col[4]), "Vehicle_Length")?;
        let width_m = opt(Some(col[5]), "Vehicle_Width")?;
        for (v, name) in [(length_m, "Vehicle_Length"), (width_m, "Vehicle_Width")] {
            if let Some(v) = v.filter(|v| *v <= 0.0) {
                return Err(FormatError::line(
                    path,
                    line,
                    format!("{name} = {v} must be positive"),
                ));
            }
        }
        let class = get(col[6])
            .parse::<u32>()
            .ok()
            .and_then(class_from_code)
            .ok_or_else(|| {
                FormatError::line(
                    path,
                    line,
                    format!(
                        "Vehicle_Class = '{}' is not 0 (car), 1 (bus), 2 (truck) or 3 (motorcycle)",
                        get(col[6])
                    ),
                )
            })?;
        let frame = match c_frame.map(get) {
            None | Some("") => None,
            Some(f) => Some(f.parse::<u32>().map_err(|_| {
                FormatError::line(
                    path,
                    line,
                    format!("Frame_Number = '{f}' is not an integer"),
                )
            })?),
        };
        let local_xy = match (opt(c_lx, "Local_X")?, opt(c_ly, "Local_Y")?) {
            (Some(x), Some(y)) => Some([x, y]),
            _ => None,
        };
        rows.push(GeoTraxRow {
            id,
            timestamp_s,
            frame,
            lat_deg,
            lon_deg,
            local_xy,
            length_m,
            width_m,
            class,
            speed_kmh: opt(c_speed, "Vehicle_Speed")?,
        });
    }
    if rows.is_empty() {
        return Err(FormatError::file(path, "the table has no rows"));
    }
    Ok(rows)
}

/// Reads a table.
pub fn read(path: &Path) -> Result<Vec<GeoTraxRow>, FormatError> {
    parse(&super::read_text(path)?, path)
}

/// A table in the geo-trax layout (the columns roadtwin has; `Ortho_X/Y`, `Road_Section`,
/// `Lane_Number` empty, `Visibility` 1). Road users of classes geo-trax has no code for
/// (pedestrians, bicyclists) are left out; returns how many rows were.
pub fn write(path: &Path, rows: &[GeoTraxRow]) -> Result<usize, FormatError> {
    let mut s = String::from(
        "Vehicle_ID,Timestamp,Frame_Number,Ortho_X,Ortho_Y,Local_X,Local_Y,Latitude,Longitude,Vehicle_Length,Vehicle_Width,Vehicle_Class,Vehicle_Speed,Vehicle_Acceleration,Road_Section,Lane_Number,Visibility\n",
    );
    let mut left = 0;
    for r in rows {
        let Some(code) = code_from_class(r.class) else {
            left += 1;
            continue;
        };
        let opt = |v: Option<f64>, p: usize| v.map_or(String::new(), |v| format!("{v:.p$}"));
        let _ = writeln!(
            s,
            "{},{},{},,,{},{},{:.9},{:.9},{},{},{},{},,,,1",
            r.id,
            format_timestamp(r.timestamp_s),
            r.frame.map_or(String::new(), |f| f.to_string()),
            opt(r.local_xy.map(|p| p[0]), 2),
            opt(r.local_xy.map(|p| p[1]), 2),
            r.lat_deg,
            r.lon_deg,
            opt(r.length_m, 2),
            opt(r.width_m, 2),
            code,
            opt(r.speed_kmh, 1),
        );
    }
    super::atomic::write_bytes(path, s.as_bytes())?;
    Ok(left)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn timestamps_round_trip_and_count_days_and_leap_years() {
        let t = parse_timestamp_s("2022-10-07 17:52:13.500").unwrap();
        // That day is day 19272 since 1970-01-01.
        assert!((t - (19_272.0 * 86_400.0 + 17.0 * 3600.0 + 52.0 * 60.0 + 13.5)).abs() < 1e-6);
        assert_eq!(format_timestamp(t), "2022-10-07 17:52:13.500");
        let leap = parse_timestamp_s("2024-03-01T00:00:00").unwrap()
            - parse_timestamp_s("2024-02-28 00:00:00").unwrap();
        assert_eq!(leap, 2.0 * 86_400.0);
        for bad in [
            "2022-13-01 00:00:00",
            "2022-10-07",
            "17:52:13",
            "2022-10-07 25:00:00",
        ] {
            assert!(parse_timestamp_s(bad).is_none(), "{bad}");
        }
    }

    #[test]
    fn bad_rows_are_named_by_line_and_column() {
        let head =
            "Vehicle_ID,Timestamp,Latitude,Longitude,Vehicle_Length,Vehicle_Width,Vehicle_Class\n";
        let ok = "1,2022-10-07 17:52:13.500,37.38,126.66,4.5,1.8,0\n";
        let p = Path::new("uav.csv");
        assert_eq!(parse(&format!("{head}{ok}"), p).unwrap().len(), 1);
        let no_size = parse(
            &format!("{head}1,2022-10-07 17:52:13.500,37.38,126.66,,,0\n"),
            p,
        )
        .unwrap();
        assert_eq!((no_size[0].length_m, no_size[0].width_m), (None, None));
        for (row, msg) in [
            (
                "1,2022-10-07 17:52:13.500,37.38,126.66,4.5,1.8,7",
                "Vehicle_Class = '7'",
            ),
            (
                "1,yesterday,37.38,126.66,4.5,1.8,0",
                "Timestamp = 'yesterday'",
            ),
            (
                "1,2022-10-07 17:52:13.500,137.38,126.66,4.5,1.8,0",
                "not WGS 84",
            ),
            (
                "1,2022-10-07 17:52:13.500,37.38,126.66,-4.5,1.8,0",
                "must be positive",
            ),
        ] {
            let e = parse(&format!("{head}{ok}{row}\n"), p)
                .unwrap_err()
                .to_string();
            assert!(e.contains("line 3") && e.contains(msg), "{e}");
        }
        let e = parse("Vehicle_ID,Timestamp\n1,2\n", p)
            .unwrap_err()
            .to_string();
        assert!(e.contains("no column 'Latitude'"), "{e}");
    }
}
