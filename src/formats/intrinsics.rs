//! Camera intrinsics TOML (`calib/cam1.toml` in a bundle):
//!
//! ```toml
//! width = 1920        # pixels
//! height = 1080       # pixels
//! fx = 1400.0         # focal length, pixels
//! fy = 1400.0
//! cx = 959.5          # principal point, pixels (origin at the top-left pixel's centre)
//! cy = 539.5
//! distortion = [0.0, 0.0, 0.0, 0.0, 0.0]   # OpenCV k1, k2, p1, p2, k3 (optional)
//! ```

use super::{read_text, FormatError};
use crate::geometry::{Distortion, Intrinsics};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The file's fields, as written.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct IntrinsicsToml {
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Focal length along x, pixels.
    pub fx: f64,
    /// Focal length along y, pixels.
    pub fy: f64,
    /// Principal point x, pixels.
    pub cx: f64,
    /// Principal point y, pixels.
    pub cy: f64,
    /// OpenCV distortion `[k1, k2, p1, p2, k3]`; absent means none.
    #[serde(default)]
    pub distortion: [f64; 5],
}

impl From<&Intrinsics> for IntrinsicsToml {
    fn from(k: &Intrinsics) -> Self {
        IntrinsicsToml {
            width: k.width_px,
            height: k.height_px,
            fx: k.fx_px,
            fy: k.fy_px,
            cx: k.cx_px,
            cy: k.cy_px,
            distortion: k.distortion.to_opencv(),
        }
    }
}

/// Parses an intrinsics TOML; errors name the key.
pub fn parse(text: &str, path: &Path) -> Result<Intrinsics, FormatError> {
    let t: IntrinsicsToml = toml::from_str(text)
        .map_err(|e| FormatError::field(path, "toml", e.to_string().trim().replace('\n', " ")))?;
    let k = Intrinsics {
        width_px: t.width,
        height_px: t.height,
        fx_px: t.fx,
        fy_px: t.fy,
        cx_px: t.cx,
        cy_px: t.cy,
        distortion: Distortion::from_opencv(t.distortion),
    };
    k.validate()
        .map_err(|e| FormatError::field(path, "intrinsics", e.to_string()))?;
    Ok(k)
}

/// Reads an intrinsics TOML.
pub fn read(path: &Path) -> Result<Intrinsics, FormatError> {
    parse(&read_text(path)?, path)
}

/// The file's text.
pub fn to_string(k: &Intrinsics) -> String {
    toml::to_string(&IntrinsicsToml::from(k)).expect("plain struct serialises")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_errors() -> Result<(), FormatError> {
        let k = Intrinsics {
            width_px: 1920,
            height_px: 1080,
            fx_px: 1400.25,
            fy_px: 1400.25,
            cx_px: 959.5,
            cy_px: 539.5,
            distortion: Distortion::from_opencv([-0.05, 0.0, 0.0, 0.0, 0.0]),
        };
        let p = Path::new("cam1.toml");
        assert_eq!(parse(&to_string(&k), p)?, k);
        for (text, expected) in [
            ("width = 10\n", "missing field"),
            ("width = 10\nheight = 10\nfx = -1.0\nfy = 1.0\ncx = 0.0\ncy = 0.0\n", "fx = -1"),
            ("width = 10\nheight = 10\nfx = 1.0\nfy = 1.0\ncx = 0.0\ncy = 0.0\nzoom = 2\n", "unknown field"),
            ("width = 10\nheight = 10\nfx = 1.0\nfy = 1.0\ncx = 0.0\ncy = 0.0\ndistortion = [1.0]\n", "distortion"),
        ] {
            let err = parse(text, p).expect_err(text).to_string();
            assert!(err.contains(expected) && err.contains("cam1.toml"), "{err}");
        }
        Ok(())
    }
}
