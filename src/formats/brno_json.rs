//! A vanishing-point calibration as BrnoCompSpeed writes it (`camera_calibration` of its
//! `system_*.json` / `gt_data`): `vp1`, `vp2`, `pp` (pixels) and `scale`; the object may be at the
//! top level or under `camera_calibration`. Instead of `scale`, `known_distance = {a: [x, y],
//! b: [x, y], distance_m}` gives the scale from one road distance. `width` and `height` are taken
//! from the file when present.
//!
//! ```json
//! {"camera_calibration": {"vp1": [1015.3, -230.1], "vp2": [-4012.5, 490.9],
//!                         "pp": [960.5, 540.5], "scale": 0.0153}}
//! ```

use super::{read_text, FormatError};
use nalgebra::Vector2;
use serde_json::Value;
use std::path::Path;

/// How the metric scale is given.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Scale {
    /// BrnoCompSpeed's `scale` (metres per unit of its road-plane frame).
    Brno(f64),
    /// Two pixels on the road and their distance in metres.
    KnownDistance {
        /// One pixel on the road.
        a_px: Vector2<f64>,
        /// Another pixel on the road.
        b_px: Vector2<f64>,
        /// Their distance on the road, m.
        distance_m: f64,
    },
}

/// A vanishing-point calibration as given.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VpCalibration {
    /// The image's width, pixels.
    pub width_px: u32,
    /// The image's height, pixels.
    pub height_px: u32,
    /// The traffic direction's vanishing point, pixels.
    pub vp1: Vector2<f64>,
    /// The vanishing point across the traffic, pixels.
    pub vp2: Vector2<f64>,
    /// The principal point, pixels.
    pub pp: Vector2<f64>,
    /// The metric scale.
    pub scale: Scale,
}

fn pair(v: &Value, key: &str, path: &Path) -> Result<Vector2<f64>, FormatError> {
    let a = v
        .get(key)
        .and_then(|x| x.as_array())
        .filter(|a| a.len() >= 2)
        .ok_or_else(|| FormatError::field(path, key, "expected [x, y] in pixels".to_string()))?;
    let f = |i: usize| {
        a[i].as_f64().filter(|x| x.is_finite()).ok_or_else(|| {
            FormatError::field(path, key, format!("{} is not a finite number", a[i]))
        })
    };
    Ok(Vector2::new(f(0)?, f(1)?))
}

/// Parses the file's text; `size` is used when the file does not give `width` and `height`.
pub fn parse(
    text: &str,
    path: &Path,
    size: Option<(u32, u32)>,
) -> Result<VpCalibration, FormatError> {
    let root: Value =
        serde_json::from_str(text).map_err(|e| FormatError::field(path, "json", e.to_string()))?;
    let v = root.get("camera_calibration").unwrap_or(&root);
    let (vp1, vp2, pp) = (
        pair(v, "vp1", path)?,
        pair(v, "vp2", path)?,
        pair(v, "pp", path)?,
    );
    let scale = if let Some(s) = v.get("scale") {
        Scale::Brno(
            s.as_f64()
                .ok_or_else(|| FormatError::field(path, "scale", format!("{s} is not a number")))?,
        )
    } else if let Some(k) = v.get("known_distance") {
        Scale::KnownDistance {
            a_px: pair(k, "a", path)?,
            b_px: pair(k, "b", path)?,
            distance_m: k
                .get("distance_m")
                .and_then(|d| d.as_f64())
                .ok_or_else(|| {
                    FormatError::field(
                        path,
                        "known_distance.distance_m",
                        "expected metres".to_string(),
                    )
                })?,
        }
    } else {
        return Err(FormatError::field(
            path,
            "scale",
            "neither 'scale' nor 'known_distance' is given".to_string(),
        ));
    };
    let dim = |key: &str| {
        root.get(key)
            .or_else(|| v.get(key))
            .and_then(|x| x.as_u64())
            .map(|x| x as u32)
    };
    let (width_px, height_px) = match (dim("width"), dim("height"), size) {
        (Some(w), Some(h), _) => (w, h),
        (_, _, Some((w, h))) => (w, h),
        _ => {
            return Err(FormatError::field(
                path,
                "width",
                "the image size is not in the file: give --width and --height".to_string(),
            ))
        }
    };
    Ok(VpCalibration {
        width_px,
        height_px,
        vp1,
        vp2,
        pp,
        scale,
    })
}

/// Reads the file (see [`parse`]).
pub fn read(path: &Path, size: Option<(u32, u32)>) -> Result<VpCalibration, FormatError> {
    parse(&read_text(path)?, path, size)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_nested_and_flat_forms_and_names_bad_fields() -> Result<(), FormatError> {
        let p = Path::new("cal.json");
        let a = parse(
            r#"{"camera_calibration": {"vp1": [1015.3, -230.1], "vp2": [-4012.5, 490.9], "pp": [960.5, 540.5], "scale": 0.0153}}"#,
            p,
            Some((1920, 1080)),
        )?;
        assert_eq!(a.scale, Scale::Brno(0.0153));
        assert_eq!(a.width_px, 1920);
        let b = parse(
            r#"{"width": 1280, "height": 720, "vp1": [1, 2], "vp2": [3, 4], "pp": [640, 360], "known_distance": {"a": [1, 1], "b": [2, 2], "distance_m": 3.0}}"#,
            p,
            None,
        )?;
        assert!(matches!(b.scale, Scale::KnownDistance { distance_m, .. } if distance_m == 3.0));
        let e = parse(
            r#"{"vp1": [1], "vp2": [3, 4], "pp": [640, 360], "scale": 1}"#,
            p,
            Some((1, 1)),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("vp1") && e.contains("cal.json"), "{e}");
        let e = parse(
            r#"{"vp1": [1, 2], "vp2": [3, 4], "pp": [640, 360], "scale": 1}"#,
            p,
            None,
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("--width"), "{e}");
        Ok(())
    }
}
