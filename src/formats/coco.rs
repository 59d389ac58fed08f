//! COCO results JSON for instance masks (as Detectron2 and MMDetection write them): a JSON array of
//! `{image_id, category_id, segmentation, score, bbox?, track_id?}` where `image_id` is the frame
//! index and `segmentation` is RLE (`{"size": [h, w], "counts": "..."}`, compressed string or an
//! uncompressed list) or polygons (`[[x1, y1, x2, y2, ...], ...]`).
//!
//! roadtwin's simulator adds two optional fields that readers may ignore: `visible_fraction`
//! (visible pixels over the pixels the road user would cover without occluders) and `truncated`
//! (the road user extends past the image border).

use super::rle::Rle;
use super::{read_text, FormatError};
use crate::domain::{FrameIdx, RoadUserClass, TrackId};
use serde_json::{json, Value};
use std::io::Write;
use std::path::Path;

/// A mask's shape: RLE or polygons (pixel coordinates).
#[derive(Clone, Debug, PartialEq)]
pub enum Segmentation {
    /// Run-length encoded.
    Rle(Rle),
    /// Polygons, each a list of (x, y) pixels.
    Polygons(Vec<Vec<[f64; 2]>>),
}

impl Segmentation {
    /// The mask as RLE on a `height x width` frame: polygons are rasterised as pycocotools does;
    /// an RLE of another size is an error (the caller names the file).
    pub fn to_rle(&self, height: u32, width: u32) -> Result<Rle, String> {
        match self {
            Segmentation::Rle(r) if (r.height, r.width) == (height, width) => Ok(r.clone()),
            Segmentation::Rle(r) => Err(format!(
                "mask size {}x{} (h x w) differs from the frame's {height}x{width}",
                r.height, r.width
            )),
            Segmentation::Polygons(polys) => {
                let parts: Vec<Rle> = polys
                    .iter()
                    .map(|p| Rle::from_polygon(height, width, p))
                    .collect();
                Ok(Rle::union(height, width, &parts))
            }
        }
    }
}

/// One instance of one frame.
#[derive(Clone, Debug, PartialEq)]
pub struct MaskAnnotation {
    /// `image_id`: the frame index in the camera's video.
    pub frame: FrameIdx,
    /// COCO's category id (1 person, 2 bicycle, 3 car, 4 motorcycle, 6 bus, 8 truck; 0 unknown).
    pub category_id: u32,
    /// The detection's score.
    pub score: f64,
    /// The instance's mask.
    pub segmentation: Segmentation,
    /// `[x, y, width, height]` in pixels (COCO's convention: x, y of the top-left corner).
    pub bbox: Option<[f64; 4]>,
    /// The track the instance belongs to, when the source had one.
    pub track_id: Option<TrackId>,
    /// Visible over unoccluded pixels (the simulator's masks).
    pub visible_fraction: Option<f64>,
    /// Cut by the image border (the simulator's masks).
    pub truncated: Option<bool>,
}

impl MaskAnnotation {
    /// The road-user class of the COCO category, `None` for other categories.
    pub fn class(&self) -> Option<RoadUserClass> {
        RoadUserClass::from_coco_category_id(self.category_id)
    }

    fn to_json(&self) -> Value {
        let seg = match &self.segmentation {
            Segmentation::Rle(r) => json!({
                "size": [r.height, r.width],
                "counts": r.to_compressed_string(),
            }),
            Segmentation::Polygons(polys) => Value::Array(
                polys
                    .iter()
                    .map(|p| {
                        p.iter()
                            .flat_map(|xy| [json!(xy[0]), json!(xy[1])])
                            .collect()
                    })
                    .collect(),
            ),
        };
        let mut v = json!({
            "image_id": self.frame.0,
            "category_id": self.category_id,
            "segmentation": seg,
            "score": self.score,
        });
        let o = v.as_object_mut().expect("object");
        if let Some(b) = self.bbox {
            o.insert("bbox".into(), json!(b));
        }
        if let Segmentation::Rle(r) = &self.segmentation {
            o.insert("area".into(), json!(r.area()));
        }
        if let Some(t) = self.track_id {
            o.insert("track_id".into(), json!(t.0));
        }
        if let Some(f) = self.visible_fraction {
            o.insert("visible_fraction".into(), json!((f * 1e6).round() / 1e6));
        }
        if let Some(t) = self.truncated {
            o.insert("truncated".into(), json!(t));
        }
        v
    }
}

fn err(path: &Path, at: String, msg: impl Into<String>) -> FormatError {
    FormatError::field(path, at, msg)
}

fn get_u64(
    o: &serde_json::Map<String, Value>,
    key: &str,
    at: &str,
    path: &Path,
) -> Result<u64, FormatError> {
    o.get(key)
        .ok_or_else(|| err(path, format!("{at}.{key}"), "missing"))?
        .as_u64()
        .ok_or_else(|| {
            err(
                path,
                format!("{at}.{key}"),
                format!("{} is not a non-negative integer", o[key]),
            )
        })
}

fn parse_one(v: &Value, at: &str, path: &Path) -> Result<MaskAnnotation, FormatError> {
    let o = v
        .as_object()
        .ok_or_else(|| err(path, at.to_string(), "expected an object"))?;
    let frame = get_u64(o, "image_id", at, path)?;
    let category_id = get_u64(o, "category_id", at, path)?;
    let score = match o.get("score") {
        None => 1.0,
        Some(s) => s
            .as_f64()
            .filter(|s| s.is_finite())
            .ok_or_else(|| err(path, format!("{at}.score"), format!("{s} is not a number")))?,
    };
    let seg_at = format!("{at}.segmentation");
    let seg = o
        .get("segmentation")
        .ok_or_else(|| err(path, seg_at.clone(), "missing"))?;
    let segmentation = match seg {
        Value::Object(s) => {
            let size = s
                .get("size")
                .and_then(Value::as_array)
                .filter(|a| a.len() == 2)
                .and_then(|a| Some([a[0].as_u64()?, a[1].as_u64()?]))
                .filter(|[h, w]| *h > 0 && *w > 0 && *h <= 1 << 16 && *w <= 1 << 16)
                .ok_or_else(|| {
                    err(
                        path,
                        format!("{seg_at}.size"),
                        format!(
                            "expected [height, width] of positive integers up to 65536, found {}",
                            s.get("size").unwrap_or(&Value::Null)
                        ),
                    )
                })?;
            let (h, w) = (size[0] as u32, size[1] as u32);
            let counts_at = format!("{seg_at}.counts");
            let rle = match s.get("counts") {
                Some(Value::String(c)) => Rle::from_compressed_string(h, w, c)
                    .map_err(|e| err(path, counts_at, e.to_string()))?,
                Some(Value::Array(c)) => {
                    let counts = c
                        .iter()
                        .map(|x| {
                            x.as_u64()
                                .filter(|x| *x <= u32::MAX as u64)
                                .map(|x| x as u32)
                        })
                        .collect::<Option<Vec<u32>>>()
                        .ok_or_else(|| {
                            err(path, counts_at.clone(), "expected non-negative integers")
                        })?;
                    let r = Rle {
                        height: h,
                        width: w,
                        counts,
                    };
                    r.validate()
                        .map_err(|e| err(path, counts_at, e.to_string()))?;
                    r
                }
                other => {
                    return Err(err(
                        path,
                        counts_at,
                        format!(
                            "expected a string or a list, found {}",
                            other.unwrap_or(&Value::Null)
                        ),
                    ))
                }
            };
            Segmentation::Rle(rle)
        }
        Value::Array(polys) => {
            let mut out = Vec::with_capacity(polys.len());
            for (k, p) in polys.iter().enumerate() {
                let pat = format!("{seg_at}[{k}]");
                let coords = p
                    .as_array()
                    .ok_or_else(|| err(path, pat.clone(), "expected a list of coordinates"))?;
                if coords.len() < 6 || coords.len() % 2 != 0 {
                    return Err(err(
                        path,
                        pat,
                        format!(
                            "a polygon needs an even number >= 6 of coordinates, found {}",
                            coords.len()
                        ),
                    ));
                }
                let xy = coords
                    .iter()
                    .map(|c| c.as_f64().filter(|c| c.is_finite()))
                    .collect::<Option<Vec<f64>>>()
                    .ok_or_else(|| err(path, pat, "coordinates must be finite numbers"))?;
                out.push(xy.chunks(2).map(|c| [c[0], c[1]]).collect());
            }
            Segmentation::Polygons(out)
        }
        other => {
            return Err(err(
                path,
                seg_at,
                format!("expected RLE or polygons, found {other}"),
            ))
        }
    };
    let bbox = match o.get("bbox") {
        None => None,
        Some(b) => Some(
            b.as_array()
                .filter(|a| a.len() == 4)
                .and_then(|a| {
                    Some([
                        a[0].as_f64()?,
                        a[1].as_f64()?,
                        a[2].as_f64()?,
                        a[3].as_f64()?,
                    ])
                })
                .ok_or_else(|| {
                    err(
                        path,
                        format!("{at}.bbox"),
                        format!("expected [x, y, w, h], found {b}"),
                    )
                })?,
        ),
    };
    let track_id = match o.get("track_id") {
        None | Some(Value::Null) => None,
        Some(_) => Some(TrackId(get_u64(o, "track_id", at, path)? as u32)),
    };
    Ok(MaskAnnotation {
        frame: FrameIdx(frame as u32),
        category_id: category_id as u32,
        score,
        segmentation,
        bbox,
        track_id,
        visible_fraction: o.get("visible_fraction").and_then(Value::as_f64),
        truncated: o.get("truncated").and_then(Value::as_bool),
    })
}

/// Parses a COCO results array.
pub fn parse(text: &str, path: &Path) -> Result<Vec<MaskAnnotation>, FormatError> {
    let v: Value = serde_json::from_str(text).map_err(|e| {
        FormatError::file(
            path,
            format!(
                "invalid JSON at line {}, column {}: {e}",
                e.line(),
                e.column()
            ),
        )
    })?;
    let arr = v
        .as_array()
        .ok_or_else(|| FormatError::file(path, "expected a JSON array of results"))?;
    arr.iter()
        .enumerate()
        .map(|(i, a)| parse_one(a, &format!("[{i}]"), path))
        .collect()
}

/// Annotations grouped by frame (`image_id`), frames in order, each frame's in file order.
pub fn by_frame(anns: &[MaskAnnotation]) -> std::collections::BTreeMap<u32, Vec<&MaskAnnotation>> {
    let mut out: std::collections::BTreeMap<u32, Vec<&MaskAnnotation>> = Default::default();
    for a in anns {
        out.entry(a.frame.0).or_default().push(a);
    }
    out
}

/// Reads a COCO results file.
pub fn read(path: &Path) -> Result<Vec<MaskAnnotation>, FormatError> {
    parse(&read_text(path)?, path)
}

/// Streams annotations into a JSON array, one per line, so a long video never holds all masks.
pub struct CocoWriter<W: Write> {
    out: W,
    first: bool,
}

impl<W: Write> CocoWriter<W> {
    /// Starts the JSON array on `out`.
    pub fn new(mut out: W) -> std::io::Result<Self> {
        out.write_all(b"[")?;
        Ok(CocoWriter { out, first: true })
    }

    /// Writes one record.
    pub fn write(&mut self, a: &MaskAnnotation) -> std::io::Result<()> {
        if !self.first {
            self.out.write_all(b",")?;
        }
        self.first = false;
        self.out.write_all(b"\n")?;
        serde_json::to_writer(&mut self.out, &a.to_json())?;
        Ok(())
    }

    /// Closes the array and gives the writer back.
    pub fn finish(mut self) -> std::io::Result<W> {
        self.out.write_all(b"\n]\n")?;
        Ok(self.out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_foreign_forms() -> Result<(), FormatError> {
        let rle = Rle::from_row_major(2, 3, &[true, false, true, true, true, false]);
        let a = MaskAnnotation {
            frame: FrameIdx(7),
            category_id: 3,
            score: 0.9,
            segmentation: Segmentation::Rle(rle),
            bbox: Some([0.0, 0.0, 3.0, 2.0]),
            track_id: Some(TrackId(4)),
            visible_fraction: Some(0.75),
            truncated: Some(false),
        };
        let mut w = CocoWriter::new(Vec::new()).expect("vec");
        w.write(&a).expect("vec");
        w.write(&a).expect("vec");
        let bytes = w.finish().expect("vec");
        let p = Path::new("masks.json");
        let back = parse(std::str::from_utf8(&bytes).expect("utf8"), p)?;
        assert_eq!(back, vec![a.clone(), a]);
        assert_eq!(back[0].class(), Some(RoadUserClass::Car));
        // Uncompressed counts and polygons, as Detectron2 may write them.
        let text = r#"[{"image_id": 0, "category_id": 1, "segmentation": {"size": [2, 2], "counts": [1, 2, 1]}, "score": 0.5},
                       {"image_id": 1, "category_id": 8, "segmentation": [[0, 0, 10, 0, 10, 5]], "score": 0.5}]"#;
        let v = parse(text, p)?;
        assert!(matches!(&v[0].segmentation, Segmentation::Rle(r) if r.area() == 2));
        assert!(matches!(&v[1].segmentation, Segmentation::Polygons(ps) if ps[0].len() == 3));
        Ok(())
    }

    #[test]
    fn malformed_input_names_the_json_path() {
        let p = Path::new("masks.json");
        for (text, expected) in [
            ("{", "invalid JSON at line 1"),
            ("{}", "expected a JSON array"),
            (
                r#"[{"category_id": 1, "segmentation": []}]"#,
                "[0].image_id: missing",
            ),
            (
                r#"[{"image_id": -1, "category_id": 1, "segmentation": []}]"#,
                "[0].image_id: -1 is not",
            ),
            (
                r#"[{"image_id": 0, "category_id": 1, "segmentation": {"size": [2, 2], "counts": "05"}}]"#,
                "[0].segmentation.counts: counts sum to 5",
            ),
            (
                r#"[{"image_id": 0, "category_id": 1, "segmentation": {"size": [0, 2], "counts": "0"}}]"#,
                "[0].segmentation.size",
            ),
            (
                r#"[{"image_id": 0, "category_id": 1, "segmentation": [[1, 2, 3]]}]"#,
                "[0].segmentation[0]: a polygon needs",
            ),
            (
                r#"[{"image_id": 0, "category_id": 1, "segmentation": [], "bbox": [1]}]"#,
                "[0].bbox: expected [x, y, w, h]",
            ),
        ] {
            let e = parse(text, p).expect_err(text).to_string();
            assert!(e.contains(expected) && e.contains("masks.json"), "{e}");
        }
    }
}
