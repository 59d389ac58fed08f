//! Named-point CSV files, `name,x,y,z` (GCP picks and checking points, in the frame the bundle
//! key states). A header row `name,x,y,z` is optional.

use super::{parse_f64, read_text, FormatError};
use crate::domain::NamedPoint;
use std::fmt::Write as _;
use std::path::Path;

/// Parses `name,x,y,z` lines (a header line is skipped); errors name the line.
pub fn parse(text: &str, path: &Path) -> Result<Vec<NamedPoint>, FormatError> {
    let mut out = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let line = i + 1;
        let l = raw.trim();
        if l.is_empty() || l.starts_with('#') {
            continue;
        }
        let f: Vec<&str> = l.split(',').map(str::trim).collect();
        if out.is_empty() && f.first().is_some_and(|s| s.eq_ignore_ascii_case("name")) {
            continue; // header
        }
        if f.len() != 4 {
            return Err(FormatError::line(
                path,
                line,
                format!("expected 'name,x,y,z', found {} field(s): '{l}'", f.len()),
            ));
        }
        if f[0].is_empty() {
            return Err(FormatError::line(path, line, "empty point name"));
        }
        if out.iter().any(|p: &NamedPoint| p.name == f[0]) {
            return Err(FormatError::line(
                path,
                line,
                format!("point name '{}' appears twice", f[0]),
            ));
        }
        out.push(NamedPoint {
            name: f[0].to_string(),
            xyz: [
                parse_f64(f[1], "x", path, line)?,
                parse_f64(f[2], "y", path, line)?,
                parse_f64(f[3], "z", path, line)?,
            ],
        });
    }
    Ok(out)
}

/// Reads a `name,x,y,z` file.
pub fn read(path: &Path) -> Result<Vec<NamedPoint>, FormatError> {
    parse(&read_text(path)?, path)
}

/// The file's text, with a header.
pub fn to_string(points: &[NamedPoint]) -> String {
    let mut s = String::from("name,x,y,z\n");
    for p in points {
        let _ = writeln!(s, "{},{},{},{}", p.name, p.xyz[0], p.xyz[1], p.xyz[2]);
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_errors() -> Result<(), FormatError> {
        let pts = vec![
            NamedPoint {
                name: "g1".into(),
                xyz: [1.5, -2.0, 0.1 + 0.2],
            },
            NamedPoint {
                name: "g2".into(),
                xyz: [587_000.123456789, 4.4e6, 290.0],
            },
        ];
        let p = Path::new("pts.csv");
        assert_eq!(parse(&to_string(&pts), p)?, pts);
        assert_eq!(parse("a,1,2,3\n", p)?.len(), 1);
        for (text, expected) in [
            (
                "name,x,y,z\na,1,2\n",
                "line 2: expected 'name,x,y,z', found 3",
            ),
            ("a,1,2,zz\n", "line 1: z = 'zz' is not a number"),
            ("a,1,2,3\na,4,5,6\n", "line 2: point name 'a' appears twice"),
            ("a,1,inf,3\n", "y = inf is not finite"),
        ] {
            let err = parse(text, p).expect_err(text).to_string();
            assert!(err.contains(expected) && err.contains("pts.csv"), "{err}");
        }
        Ok(())
    }
}
