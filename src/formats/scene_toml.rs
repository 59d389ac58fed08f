//! `scene.toml`, the scene bundle's index. Paths inside are relative to the file's folder.
//!
//! ```toml
//! name = "site-a"
//! crs = "EPSG:32617"          # CRS of every world coordinate in the bundle, or "local"
//! # origin = [lat_deg, lon_deg, h_m]   # only for crs = "local"
//!
//! [static]
//! cloud = "static/cloud.ply"  # PLY, LAS/LAZ, or a COLMAP model folder
//! cloud_gcp = "static/cloud_gcp.csv"          # optional: name,x,y,z in the cloud's frame
//! check_points = "static/check_points.csv"    # optional: name,x,y,z (cloud frame)
//! check_points_world = "static/check_points_world.csv"  # optional: their true world coordinates
//! gcp = "gcp_list.txt"        # OpenDroneMap gcp_list.txt
//!
//! [[camera]]
//! name = "cam1"
//! image = "cam1.png"          # reference frame; its name in gcp_list.txt
//! video = "cam1.mp4"          # any video OpenCV reads, or "cam1/%06d.png"
//! fps = 30.0                  # when the container does not say, and for image sequences
//! start_s = 0.0               # time of the first frame on the scene clock
//! intrinsics = "calib/cam1.toml"   # optional
//! masks = "masks/cam1.json"   # optional: COCO results JSON
//!
//! [ground_truth]
//! tracks = "gt/uav_tracks.csv"     # optional
//!
//! [boxes.scales]                   # optional: rectification scales (`roadtwin fit-scales`)
//! car = { length = 1.12, width = 0.95 }
//! ```

use super::{read_text, FormatError};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The whole file.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SceneToml {
    /// Scene name; also the default output folder `out/<name>/`.
    pub name: String,
    /// CRS of every world coordinate in the bundle: `EPSG:<code>` or `local`.
    pub crs: String,
    /// For `crs = "local"`: geodetic position of the local frame's origin, `[lat_deg, lon_deg, h_m]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub origin: Option<[f64; 3]>,
    /// `[static]`: the cloud, its GCP picks and checking points, the GCP list.
    #[serde(rename = "static")]
    pub static_: StaticSection,
    /// `[[camera]]`, one per camera.
    #[serde(rename = "camera", default)]
    pub cameras: Vec<CameraSection>,
    /// `[ground_truth]`, when given.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ground_truth: Option<GroundTruthSection>,
    /// `[boxes]`, when given.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub boxes: Option<BoxesSection>,
}

/// `[boxes]`: settings of the box stage for this site.
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct BoxesSection {
    /// Rectification scales per road-user class name (`car`, `bus`, ...).
    #[serde(default)]
    pub scales: std::collections::BTreeMap<String, ScalesEntry>,
}

/// One class's rectification scales: the footprint is scaled by `length` along the heading and
/// `width` across it.
#[derive(Clone, Copy, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ScalesEntry {
    /// Scale of the constructed length.
    pub length: f64,
    /// Scale of the constructed width.
    pub width: f64,
}

/// `[static]`: the site's point cloud and its ground control.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct StaticSection {
    /// PLY, LAS/LAZ file, or a COLMAP model folder.
    pub cloud: String,
    /// GCPs picked in the cloud's own frame (`name,x,y,z`); absent means the cloud is in `crs`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cloud_gcp: Option<String>,
    /// Checking points in the cloud's frame (`name,x,y,z`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub check_points: Option<String>,
    /// True world coordinates of the checking points (`name,x,y,z`, scene CRS).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub check_points_world: Option<String>,
    /// OpenDroneMap `gcp_list.txt` with world coordinates and pixel observations.
    pub gcp: String,
}

/// `[[camera]]`: one roadside camera.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct CameraSection {
    /// The camera's name.
    pub name: String,
    /// Reference frame of this camera; its file name is how `gcp_list.txt` refers to it.
    pub image: String,
    /// A video file or an image-sequence pattern (`cam1/%06d.png`).
    pub video: String,
    /// Frames per second, for containers that do not say and for image sequences.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fps: Option<f64>,
    /// Scene-clock time of the first frame, seconds.
    #[serde(default)]
    pub start_s: f64,
    /// Intrinsics TOML file.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub intrinsics: Option<String>,
    /// COCO results JSON with instance masks.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub masks: Option<String>,
}

/// `[ground_truth]`.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct GroundTruthSection {
    /// UAV ground-truth tracks CSV.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tracks: Option<String>,
}

impl SceneToml {
    /// Checks values that serde cannot: names, CRS form, numbers.
    pub fn validate(&self, path: &Path) -> Result<(), FormatError> {
        let bad = |at: &str, msg: String| Err(FormatError::field(path, at, msg));
        if self.name.is_empty()
            || !self
                .name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c))
            || self.name.starts_with('.')
        {
            return bad(
                "name",
                format!("'{}' must be non-empty letters, digits, '-', '_' or '.' (it names the output folder)", self.name),
            );
        }
        if let Some(b) = &self.boxes {
            for (class, s) in &b.scales {
                let at = format!("boxes.scales.{class}");
                if crate::domain::RoadUserClass::from_name(class).is_none() {
                    return bad(
                        &at,
                        "is not a road-user class (car, bus, truck, pedestrian, bicyclist, motorcyclist)"
                            .into(),
                    );
                }
                for (name, v) in [("length", s.length), ("width", s.width)] {
                    if !(0.5..=2.0).contains(&v) {
                        return bad(
                            &format!("{at}.{name}"),
                            format!("{v} is outside 0.5..2 (a scale factor)"),
                        );
                    }
                }
            }
        }
        let crs_ok = self.crs == "local"
            || self
                .crs
                .strip_prefix("EPSG:")
                .is_some_and(|c| !c.is_empty() && c.chars().all(|d| d.is_ascii_digit()));
        if !crs_ok {
            return bad(
                "crs",
                format!("'{}' is neither 'EPSG:<code>' nor 'local'", self.crs),
            );
        }
        match (self.crs.as_str(), self.origin) {
            ("local", Some([lat, lon, h]))
                if !(lat.abs() <= 90.0 && lon.abs() <= 180.0 && h.is_finite()) =>
            {
                return bad(
                    "origin",
                    format!("[{lat}, {lon}, {h}] is not a valid [lat_deg, lon_deg, h_m]"),
                );
            }
            ("local", Some(_)) => {}
            ("local", None) => {}
            (_, Some(_)) => return bad("origin", "is only allowed with crs = \"local\"".into()),
            _ => {}
        }
        if self.cameras.is_empty() {
            return bad("camera", "the scene has no [[camera]]".into());
        }
        for (i, c) in self.cameras.iter().enumerate() {
            let at = |k: &str| format!("camera[{i}].{k}");
            if c.name.is_empty() || c.name.contains(['/', '\\']) {
                return bad(
                    &at("name"),
                    format!("'{}' must be non-empty, without slashes", c.name),
                );
            }
            if self.cameras[..i].iter().any(|o| o.name == c.name) {
                return bad(
                    &at("name"),
                    format!("camera name '{}' appears twice", c.name),
                );
            }
            if self.cameras[..i].iter().any(|o| o.image == c.image) {
                return bad(
                    &at("image"),
                    format!(
                        "'{}' is also another camera's image; GCP rows could not tell them apart",
                        c.image
                    ),
                );
            }
            if let Some(fps) = c.fps {
                if !(fps.is_finite() && fps > 0.0) {
                    return bad(&at("fps"), format!("{fps} must be positive"));
                }
            }
            if !c.start_s.is_finite() {
                return bad(&at("start_s"), format!("{} is not finite", c.start_s));
            }
        }
        Ok(())
    }
}

/// Parses the file's text; errors name the key.
pub fn parse(text: &str, path: &Path) -> Result<SceneToml, FormatError> {
    let s: SceneToml = toml::from_str(text)
        .map_err(|e| FormatError::field(path, "toml", e.to_string().trim().replace('\n', " ")))?;
    s.validate(path)?;
    Ok(s)
}

/// Reads scene.toml.
pub fn read(path: &Path) -> Result<SceneToml, FormatError> {
    parse(&read_text(path)?, path)
}

/// The file's text.
pub fn to_string(s: &SceneToml) -> String {
    toml::to_string(s).expect("plain struct serialises")
}

/// Writes `[boxes.scales]` entries into a scene.toml in place, keeping its comments and layout,
/// replacing the classes given and keeping the others; the result is parsed and validated
/// before it replaces the file (written to a temporary file and renamed).
pub fn set_box_scales(
    path: &Path,
    scales: &std::collections::BTreeMap<String, ScalesEntry>,
) -> Result<(), FormatError> {
    let text = read_text(path)?;
    let mut doc: toml_edit::DocumentMut = text
        .parse()
        .map_err(|e| FormatError::file(path, format!("not TOML: {e}")))?;
    if !doc.contains_key("boxes") {
        let mut t = toml_edit::Table::new();
        t.set_implicit(true);
        doc.insert("boxes", toml_edit::Item::Table(t));
    }
    let boxes = doc["boxes"]
        .as_table_mut()
        .ok_or_else(|| FormatError::field(path, "boxes", "is not a table"))?;
    if !boxes.contains_key("scales") {
        boxes.insert("scales", toml_edit::Item::Table(toml_edit::Table::new()));
    }
    let table = boxes["scales"]
        .as_table_mut()
        .ok_or_else(|| FormatError::field(path, "boxes.scales", "is not a table"))?;
    for (class, s) in scales {
        let mut entry = toml_edit::InlineTable::new();
        // Three decimals: the fit's own uncertainty is larger.
        let round = |v: f64| (v * 1000.0).round() / 1000.0;
        entry.insert("length", round(s.length).into());
        entry.insert("width", round(s.width).into());
        table.insert(class, toml_edit::value(entry));
    }
    let out = doc.to_string();
    parse(&out, path)?;
    super::atomic::write_bytes(path, out.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = r#"
name = "site-a"
crs = "EPSG:32617"
[static]
cloud = "static/cloud.ply"
gcp = "gcp_list.txt"
[[camera]]
name = "cam1"
image = "cam1.png"
video = "cam1.avi"
fps = 30.0
"#;

    #[test]
    fn box_scales_are_written_in_place() -> Result<(), FormatError> {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("scene.toml");
        let text = format!("# the site's own comment\n{GOOD}\n[boxes.scales]\nbus = {{ length = 1.05, width = 1.05 }}\n");
        std::fs::write(&p, &text).unwrap();
        let mut scales = std::collections::BTreeMap::new();
        scales.insert(
            "car".to_string(),
            ScalesEntry {
                length: 1.12345,
                width: 0.95,
            },
        );
        set_box_scales(&p, &scales)?;
        let out = std::fs::read_to_string(&p).unwrap();
        assert!(out.starts_with("# the site's own comment\n"), "{out}");
        let s = parse(&out, &p)?;
        let b = s.boxes.unwrap();
        assert_eq!(b.scales["car"].length, 1.123);
        assert_eq!(b.scales["bus"].width, 1.05, "other classes kept");
        // A value outside the range is refused and the file is left as it was.
        scales.insert(
            "car".to_string(),
            ScalesEntry {
                length: 3.0,
                width: 1.0,
            },
        );
        let e = set_box_scales(&p, &scales).unwrap_err().to_string();
        assert!(e.contains("boxes.scales.car.length"), "{e}");
        assert_eq!(std::fs::read_to_string(&p).unwrap(), out);
        let bad = format!("{GOOD}\n[boxes.scales]\nlorry = {{ length = 1.0, width = 1.0 }}\n");
        let e = parse(&bad, &p).unwrap_err().to_string();
        assert!(e.contains("boxes.scales.lorry"), "{e}");
        Ok(())
    }

    #[test]
    fn parses_and_round_trips() -> Result<(), FormatError> {
        let p = Path::new("scene.toml");
        let s = parse(GOOD, p)?;
        assert_eq!(s.cameras[0].start_s, 0.0);
        assert_eq!(parse(&to_string(&s), p)?, s);
        Ok(())
    }

    #[test]
    fn malformed_scenes_name_the_key() {
        let p = Path::new("scene.toml");
        for (edit, expected) in [
            (GOOD.replace("EPSG:32617", "UTM17"), "crs: 'UTM17'"),
            (GOOD.replace("site-a", "../x"), "name: '../x'"),
            (
                GOOD.replace("fps = 30.0", "fps = -1.0"),
                "camera[0].fps: -1",
            ),
            (
                GOOD.replace("fps = 30.0", "fsp = 30.0"),
                "unknown field `fsp`",
            ),
            (
                GOOD.replace("gcp = \"gcp_list.txt\"", ""),
                "missing field `gcp`",
            ),
            (
                format!(
                    "{GOOD}[[camera]]\nname = \"cam1\"\nimage = \"b.png\"\nvideo = \"b.avi\"\n"
                ),
                "camera[1].name: camera name 'cam1' appears twice",
            ),
            (
                GOOD.replace(
                    "crs = \"EPSG:32617\"",
                    "crs = \"EPSG:32617\"\norigin = [1.0, 2.0, 3.0]",
                ),
                "origin: is only allowed",
            ),
        ] {
            let e = parse(&edit, p).expect_err(&edit).to_string();
            assert!(e.contains(expected) && e.contains("scene.toml"), "{e}");
        }
    }
}
