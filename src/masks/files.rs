//! Mask files as sources: COCO results JSON and PNG instance-id maps.
//!
//! COCO results (Detectron2, MMDetection, roadtwin's simulator): `image_id` is the frame index,
//! `segmentation` an RLE (compressed string or uncompressed counts) or polygons (rasterised as
//! pycocotools does), `category_id` a COCO category (1 person, 2 bicycle, 3 car, 4 motorcycle,
//! 6 bus, 8 truck; others are dropped), the optional `track_id` kept. A person riding a bicycle
//! or motorcycle is merged with it into one bicyclist or motorcyclist ([`super::merge_riders`]);
//! a bicycle or motorcycle alone is taken as ridden (roadtwin writes riders as their vehicle).
//!
//! PNG instance-id maps (`masks/cam1/%06d.png`, 8- or 16-bit grey, one file per frame): 0 is the
//! background and every other value one instance, its value kept as the track id. With the MOTS
//! encoding (KITTI MOTS / MOTSChallenge) a value is `class * 1000 + instance` with class 1 car and
//! 2 pedestrian, and 10000 marks ignore regions.

use super::{ClassMap, CropMask, FrameRef, Instance, LabelKind, MaskError, MaskSource, Provenance};
use crate::domain::TrackId;
use crate::formats::coco::{self, MaskAnnotation};
use crate::formats::rle::PixelBox;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// COCO results JSON, frame by frame.
pub struct CocoSource {
    path: PathBuf,
    by_frame: BTreeMap<u32, Vec<(usize, MaskAnnotation)>>,
    classes: ClassMap,
}

/// COCO's names of its road-user categories (what [`ClassMap`] maps); 0 is roadtwin's
/// "road user of unknown class" (the background model's instances).
pub fn coco_category_name(id: u32) -> &'static str {
    match id {
        0 => "unknown",
        1 => "person",
        2 => "bicycle",
        3 => "car",
        4 => "motorcycle",
        6 => "bus",
        8 => "truck",
        _ => "other",
    }
}

impl CocoSource {
    /// Reads a COCO results file; `classes` maps its categories.
    pub fn open(path: &Path, classes: ClassMap) -> Result<CocoSource, MaskError> {
        let mut by_frame: BTreeMap<u32, Vec<(usize, MaskAnnotation)>> = BTreeMap::new();
        for (i, a) in coco::read(path)?.into_iter().enumerate() {
            by_frame.entry(a.frame.0).or_default().push((i, a));
        }
        Ok(CocoSource {
            path: path.to_path_buf(),
            by_frame,
            classes,
        })
    }

    /// The number of annotations.
    pub fn len(&self) -> usize {
        self.by_frame.values().map(Vec::len).sum()
    }

    /// Whether the file holds no instance.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

impl MaskSource for CocoSource {
    fn describe(&self) -> String {
        format!("COCO results {}", self.path.display())
    }

    fn needs_pixels(&self) -> bool {
        false
    }

    fn instances(&mut self, frame: &FrameRef) -> Result<Vec<Instance>, MaskError> {
        let Some(anns) = self.by_frame.get(&frame.index.0) else {
            return Ok(Vec::new());
        };
        let mut labelled = Vec::with_capacity(anns.len());
        for (i, a) in anns {
            let rle = a
                .segmentation
                .to_rle(frame.height, frame.width)
                .map_err(|message| MaskError::File {
                    path: self.path.clone(),
                    message: format!("[{i}].segmentation: {message}"),
                })?;
            let Some(mask) = CropMask::from_rle(&rle) else {
                continue;
            };
            let label = coco_category_name(a.category_id);
            let kind = self.classes.lookup(label);
            if kind == LabelKind::Other {
                continue;
            }
            labelled.push((
                kind,
                Instance {
                    class: None,
                    label: label.to_string(),
                    score: a.score as f32,
                    mask,
                    track_id: a.track_id,
                    provenance: Provenance::Single,
                    embedding: None,
                },
            ));
        }
        Ok(super::merge_riders(labelled))
    }
}

/// How the values of an instance-id map are read.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum IdEncoding {
    /// Every non-zero value is one instance of unknown class.
    Plain,
    /// `class * 1000 + instance` (1 car, 2 pedestrian), 10000 ignore.
    Mots,
}

/// PNG instance-id maps, one file per frame.
pub struct IdMapSource {
    pattern: String,
    encoding: IdEncoding,
}

impl IdMapSource {
    /// `pattern` holds one printf-style frame number (`%06d`, `%d`).
    pub fn new(pattern: &str, encoding: IdEncoding) -> Result<IdMapSource, MaskError> {
        format_frame(pattern, 0)?;
        Ok(IdMapSource {
            pattern: pattern.to_string(),
            encoding,
        })
    }
}

/// Substitutes a frame number into a printf-style pattern (`%d`, `%06d`).
pub fn format_frame(pattern: &str, frame: u32) -> Result<String, MaskError> {
    let bad = || {
        MaskError::Config(format!(
            "{pattern:?}: expected one frame number like %06d or %d in the path"
        ))
    };
    let start = pattern.find('%').ok_or_else(bad)?;
    let rest = &pattern[start + 1..];
    let end = rest.find('d').ok_or_else(bad)?;
    let spec = &rest[..end];
    if !spec.chars().all(|c| c.is_ascii_digit()) || rest[end + 1..].contains('%') {
        return Err(bad());
    }
    let width: usize = if spec.is_empty() {
        0
    } else {
        spec.parse().map_err(|_| bad())?
    };
    Ok(format!(
        "{}{:0width$}{}",
        &pattern[..start],
        frame,
        &rest[end + 1..]
    ))
}

impl MaskSource for IdMapSource {
    fn describe(&self) -> String {
        format!("instance-id maps {}", self.pattern)
    }

    fn needs_pixels(&self) -> bool {
        false
    }

    fn instances(&mut self, frame: &FrameRef) -> Result<Vec<Instance>, MaskError> {
        let path = PathBuf::from(format_frame(&self.pattern, frame.index.0)?);
        let img = image::open(&path).map_err(|e| MaskError::File {
            path: path.clone(),
            message: format!(
                "cannot read the instance-id map of frame {}: {e}",
                frame.index
            ),
        })?;
        let ids = img.to_luma16();
        let (w, h) = ids.dimensions();
        if (w, h) != (frame.width, frame.height) {
            return Err(MaskError::File {
                path,
                message: format!(
                    "the map is {w}x{h} but the video is {}x{}",
                    frame.width, frame.height
                ),
            });
        }
        // An 8-bit PNG comes back scaled to 16 bits (v * 257): undo it.
        let eight_bit = matches!(
            img.color(),
            image::ColorType::L8
                | image::ColorType::Rgb8
                | image::ColorType::Rgba8
                | image::ColorType::La8
        );
        let value = |x: u32, y: u32| {
            let v = ids.get_pixel(x, y).0[0] as u32;
            if eight_bit {
                v / 257
            } else {
                v
            }
        };
        let mut boxes: BTreeMap<u32, PixelBox> = BTreeMap::new();
        for y in 0..h {
            for x in 0..w {
                let v = value(x, y);
                if v == 0 || (self.encoding == IdEncoding::Mots && v == 10000) {
                    continue;
                }
                let b = boxes.entry(v).or_insert(PixelBox {
                    x0: x,
                    y0: y,
                    x1: x,
                    y1: y,
                });
                b.x0 = b.x0.min(x);
                b.x1 = b.x1.max(x);
                b.y1 = y;
            }
        }
        let mut out = Vec::with_capacity(boxes.len());
        for (v, b) in boxes {
            let Some(mask) = CropMask::from_fn(b, |x, y| value(x, y) == v) else {
                continue;
            };
            let (class, label) = match self.encoding {
                IdEncoding::Plain => (None, "unknown".to_string()),
                IdEncoding::Mots => match v / 1000 {
                    1 => (Some(crate::domain::RoadUserClass::Car), "car".to_string()),
                    2 => (
                        Some(crate::domain::RoadUserClass::Pedestrian),
                        "pedestrian".to_string(),
                    ),
                    _ => continue,
                },
            };
            out.push(Instance {
                class,
                label,
                score: 1.0,
                mask,
                track_id: Some(TrackId(v)),
                provenance: Provenance::Single,
                embedding: None,
            });
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::domain::{FrameIdx, RoadUserClass};
    use crate::formats::coco::{CocoWriter, Segmentation};
    use crate::formats::rle::Rle;

    fn frame(index: u32, w: u32, h: u32) -> FrameRef<'static> {
        FrameRef {
            index: FrameIdx(index),
            width: w,
            height: h,
            bgr: &[],
            half_bgr: None,
        }
    }

    #[test]
    fn coco_files_give_instances_per_frame_with_riders_merged() -> Result<(), MaskError> {
        let dir = tempfile::tempdir().expect("tempdir");
        let p = dir.path().join("m.json");
        let (w, h) = (40u32, 30u32);
        let rect = |x0: u32, y0: u32, x1: u32, y1: u32| {
            Segmentation::Rle(Rle::encode_in_box(
                h,
                w,
                PixelBox { x0, y0, x1, y1 },
                |_, _| true,
            ))
        };
        let ann = |f: u32, cat: u32, seg: Segmentation| MaskAnnotation {
            frame: FrameIdx(f),
            category_id: cat,
            score: 0.9,
            segmentation: seg,
            bbox: None,
            track_id: Some(TrackId(7)),
            visible_fraction: None,
            truncated: None,
        };
        {
            let file = std::fs::File::create(&p).expect("create");
            let mut wr = CocoWriter::new(file).expect("writer");
            // Frame 0: a person on a bicycle, a car as a polygon, a dog (dropped).
            wr.write(&ann(0, 1, rect(10, 2, 14, 14))).expect("w");
            wr.write(&ann(0, 2, rect(8, 10, 16, 20))).expect("w");
            wr.write(&ann(
                0,
                3,
                Segmentation::Polygons(vec![vec![
                    [20.0, 5.0],
                    [35.0, 5.0],
                    [35.0, 15.0],
                    [20.0, 15.0],
                ]]),
            ))
            .expect("w");
            wr.write(&ann(0, 18, rect(0, 0, 3, 3))).expect("w");
            // Frame 2: a pedestrian alone.
            wr.write(&ann(2, 1, rect(1, 1, 3, 9))).expect("w");
            wr.finish().expect("finish");
        }
        let mut src = CocoSource::open(&p, ClassMap::default())?;
        assert_eq!(src.len(), 5);
        let f0 = src.instances(&frame(0, w, h))?;
        assert_eq!(f0.len(), 2);
        let rider = f0
            .iter()
            .find(|i| i.class == Some(RoadUserClass::Bicyclist))
            .unwrap();
        assert_eq!(rider.provenance, Provenance::Rider);
        assert_eq!(
            rider.mask.bbox,
            PixelBox {
                x0: 8,
                y0: 2,
                x1: 16,
                y1: 20
            }
        );
        let car = f0
            .iter()
            .find(|i| i.class == Some(RoadUserClass::Car))
            .unwrap();
        assert_eq!(car.track_id, Some(TrackId(7)));
        assert!(src.instances(&frame(1, w, h))?.is_empty());
        let f2 = src.instances(&frame(2, w, h))?;
        assert_eq!(f2[0].class, Some(RoadUserClass::Pedestrian));
        // A frame of another size is an error naming the file and the annotation.
        let e = src.instances(&frame(2, 10, 10)).unwrap_err().to_string();
        assert!(
            e.contains("m.json") && e.contains("[4].segmentation"),
            "{e}"
        );
        Ok(())
    }

    #[test]
    fn id_maps_in_plain_and_mots_encodings() -> Result<(), MaskError> {
        let dir = tempfile::tempdir().expect("tempdir");
        let (w, h) = (12u32, 8u32);
        let mut img = image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::new(w, h);
        for (x, y, p) in img.enumerate_pixels_mut() {
            p.0[0] = if x < 4 && y < 4 {
                1003
            } else if x > 8 {
                2001
            } else if y == 7 {
                10000
            } else {
                0
            };
        }
        img.save(dir.path().join("000003.png")).expect("save");
        let pattern = dir.path().join("%06d.png");
        let pattern = pattern.to_str().unwrap();
        let mut mots = IdMapSource::new(pattern, IdEncoding::Mots)?;
        let got = mots.instances(&frame(3, w, h))?;
        assert_eq!(got.len(), 2);
        assert_eq!(
            (got[0].class, got[0].track_id, got[0].mask.area()),
            (Some(RoadUserClass::Car), Some(TrackId(1003)), 16)
        );
        assert_eq!(
            (got[1].class, got[1].mask.area()),
            (Some(RoadUserClass::Pedestrian), 24)
        );
        let mut plain = IdMapSource::new(pattern, IdEncoding::Plain)?;
        assert_eq!(plain.instances(&frame(3, w, h))?.len(), 3);
        let e = plain.instances(&frame(4, w, h)).unwrap_err().to_string();
        assert!(e.contains("000004.png"), "{e}");
        assert_eq!(format_frame("a/%d.png", 12)?, "a/12.png");
        assert!(IdMapSource::new("a/frame.png", IdEncoding::Plain).is_err());
        Ok(())
    }
}
