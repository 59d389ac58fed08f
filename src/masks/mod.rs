//! Instance masks of road users, per frame: the first step of the dynamic stage.
//!
//! One trait, [`MaskSource`], yields per frame a list of [`Instance`]s (class or unknown, score,
//! a binary mask cropped to its pixel box, an optional track id). Three sources:
//!
//! - [`background::BackgroundModel`], the default: MOG2 ([`mog2`], OpenCV's algorithm in one
//!   pass per frame) with shadow suppression, a calibration-derived area prior, blob splitting
//!   and a frozen background under road users that stop. No model, no download.
//! - [`onnx::YoloSeg`]: YOLOv8 / YOLO11 segmentation (or detection) exports through ONNX Runtime.
//! - [`files`]: COCO results JSON (RLE or polygons) and PNG instance-id maps.
//!
//! A background-model instance has no class: the class comes later from its 3D size, once the
//! box stage has measured length, width and height on the ground (against the class priors of
//! Lu & Dai's Table 1). Model and file instances carry the class they were given, mapped to the
//! six road-user classes by [`ClassMap`].
//!
//! [`InstanceFilter`] applies what every source shares: a per-camera region of interest (ignore
//! regions), minimum and maximum areas, a minimum score.

pub mod background;
pub(crate) mod debug;
pub mod decompose;
pub(crate) mod edges;
pub mod files;
pub mod mog2;
pub mod onnx;
pub mod pipeline;
mod raster;
pub mod reid;

use crate::domain::{FrameIdx, RoadUserClass, TrackId};
use crate::formats::rle::{PixelBox, Rle};
use std::path::PathBuf;
use thiserror::Error;

/// Errors of the mask sources.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum MaskError {
    /// A file that cannot be read.
    #[error(transparent)]
    Format(#[from] crate::formats::FormatError),
    /// A camera's calibration cannot be loaded.
    #[error(transparent)]
    Calibration(#[from] Box<crate::calibration::LoadError>),
    /// OpenCV failed.
    #[error("OpenCV: {0}")]
    OpenCv(#[from] opencv::Error),
    /// ONNX Runtime failed.
    #[error("ONNX Runtime: {0}")]
    Onnx(String),
    /// A file that is wrong (a model, a mask image).
    #[error("{path}: {message}")]
    File {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A frame that cannot be processed.
    #[error("frame {frame}: {message}")]
    Frame {
        /// The frame.
        frame: FrameIdx,
        /// What is wrong.
        message: String,
    },
    /// Inconsistent settings.
    #[error("{0}")]
    Config(String),
}

/// A binary mask cropped to its pixel box (row-major inside the box).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct CropMask {
    /// The mask's pixel box (inclusive).
    pub bbox: PixelBox,
    bits: Vec<bool>,
}

impl CropMask {
    /// The pixels of `bbox` for which `is_set(x, y)` holds, with the box tightened to them;
    /// `None` when none is set.
    pub fn from_fn(bbox: PixelBox, mut is_set: impl FnMut(u32, u32) -> bool) -> Option<CropMask> {
        let bits = (bbox.y0..=bbox.y1)
            .flat_map(|y| (bbox.x0..=bbox.x1).map(move |x| (x, y)))
            .map(|(x, y)| is_set(x, y))
            .collect();
        CropMask::from_bits(bbox, bits)
    }

    /// A mask from its bits (row-major inside `bbox`), the box tightened; `None` when empty.
    pub fn from_bits(bbox: PixelBox, bits: Vec<bool>) -> Option<CropMask> {
        let w = (bbox.x1 - bbox.x0 + 1) as usize;
        assert_eq!(bits.len(), w * (bbox.y1 - bbox.y0 + 1) as usize);
        let (mut x0, mut y0, mut x1, mut y1) = (usize::MAX, usize::MAX, 0, 0);
        for (r, row) in bits.chunks_exact(w).enumerate() {
            if let Some(first) = row.iter().position(|b| *b) {
                let last = row.iter().rposition(|b| *b).expect("a set bit");
                x0 = x0.min(first);
                x1 = x1.max(last);
                y0 = y0.min(r);
                y1 = r;
            }
        }
        if x0 == usize::MAX {
            return None;
        }
        let full = CropMask { bbox, bits };
        let tight = PixelBox {
            x0: bbox.x0 + x0 as u32,
            y0: bbox.y0 + y0 as u32,
            x1: bbox.x0 + x1 as u32,
            y1: bbox.y0 + y1 as u32,
        };
        if tight == bbox {
            return Some(full);
        }
        let mut out = Vec::with_capacity((x1 - x0 + 1) * (y1 - y0 + 1));
        for r in y0..=y1 {
            out.extend_from_slice(&full.bits[r * w + x0..=r * w + x1]);
        }
        Some(CropMask {
            bbox: tight,
            bits: out,
        })
    }

    /// The set pixels of an RLE mask.
    pub fn from_rle(rle: &Rle) -> Option<CropMask> {
        let bbox = rle.bbox()?;
        let h = rle.height as u64;
        let (bw, bh) = (bbox.x1 - bbox.x0 + 1, bbox.y1 - bbox.y0 + 1);
        let mut bits = vec![false; (bw * bh) as usize];
        let mut p = 0u64;
        for (i, &c) in rle.counts.iter().enumerate() {
            if i % 2 == 1 {
                for q in p..p + c as u64 {
                    let (x, y) = ((q / h) as u32, (q % h) as u32);
                    bits[((y - bbox.y0) * bw + (x - bbox.x0)) as usize] = true;
                }
            }
            p += c as u64;
        }
        Some(CropMask { bbox, bits })
    }

    /// COCO RLE on a `height x width` frame.
    pub fn to_rle(&self, height: u32, width: u32) -> Rle {
        Rle::encode_in_box(height, width, self.bbox, |x, y| self.get(x, y))
    }

    /// Whether pixel `(x, y)` (frame coordinates) is set.
    pub fn get(&self, x: u32, y: u32) -> bool {
        let b = &self.bbox;
        if x < b.x0 || x > b.x1 || y < b.y0 || y > b.y1 {
            return false;
        }
        self.bits[((y - b.y0) * (b.x1 - b.x0 + 1) + (x - b.x0)) as usize]
    }

    /// Pixels set.
    pub fn area(&self) -> u64 {
        self.bits.iter().filter(|b| **b).count() as u64
    }

    /// The first and last set pixel (x) of row `y`, `None` for an empty row or one outside
    /// the box; scans from both ends only.
    pub fn row_span(&self, y: u32) -> Option<(u32, u32)> {
        let b = &self.bbox;
        if y < b.y0 || y > b.y1 {
            return None;
        }
        let w = (b.x1 - b.x0 + 1) as usize;
        let row = &self.bits[(y - b.y0) as usize * w..][..w];
        let lo = row.iter().position(|s| *s)?;
        let hi = row.iter().rposition(|s| *s)?;
        Some((b.x0 + lo as u32, b.x0 + hi as u32))
    }

    /// Set pixels, row by row.
    pub fn pixels(&self) -> impl Iterator<Item = (u32, u32)> + '_ {
        let b = self.bbox;
        let w = b.x1 - b.x0 + 1;
        self.bits
            .iter()
            .enumerate()
            .filter(|(_, s)| **s)
            .map(move |(i, _)| (b.x0 + i as u32 % w, b.y0 + i as u32 / w))
    }

    /// Pixels in both masks.
    pub fn intersection(&self, other: &CropMask) -> u64 {
        let (a, b) = (self.bbox, other.bbox);
        let (x0, y0, x1, y1) = (
            a.x0.max(b.x0),
            a.y0.max(b.y0),
            a.x1.min(b.x1),
            a.y1.min(b.y1),
        );
        if x0 > x1 || y0 > y1 {
            return 0;
        }
        let mut n = 0;
        for y in y0..=y1 {
            for x in x0..=x1 {
                n += (self.get(x, y) && other.get(x, y)) as u64;
            }
        }
        n
    }

    /// Intersection over union (0 when both are empty).
    pub fn iou(&self, other: &CropMask) -> f64 {
        let i = self.intersection(other);
        let u = self.area() + other.area() - i;
        if u == 0 {
            0.0
        } else {
            i as f64 / u as f64
        }
    }

    /// The union of two masks.
    pub fn union(&self, other: &CropMask) -> CropMask {
        let (a, b) = (self.bbox, other.bbox);
        let bbox = PixelBox {
            x0: a.x0.min(b.x0),
            y0: a.y0.min(b.y0),
            x1: a.x1.max(b.x1),
            y1: a.y1.max(b.y1),
        };
        CropMask::from_fn(bbox, |x, y| self.get(x, y) || other.get(x, y)).expect("non-empty")
    }
}

/// How an instance's mask came to be.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Provenance {
    /// One blob or one model detection.
    Single,
    /// One of `parts` pieces of a blob split by the calibrated size prior.
    Split {
        /// Pieces the blob was split into.
        parts: u32,
    },
    /// A blob larger or less convex than one road user that could not be split: probably several
    /// road users (the box stage treats it with care).
    Unsplit,
    /// Two model masks merged into one road user (a person on a bicycle or motorcycle).
    Rider,
}

/// One road user in one frame.
#[derive(Clone, Debug, PartialEq)]
pub struct Instance {
    /// The road-user class, `None` when unknown (the background model).
    pub class: Option<RoadUserClass>,
    /// The source's own label (`car`, `van`, `foreground`, a COCO category id).
    pub label: String,
    /// The source's confidence, in [0, 1] (1 for the background model).
    pub score: f32,
    /// The instance's mask.
    pub mask: CropMask,
    /// A track id given by the source (mask files written by a tracker or the simulator).
    pub track_id: Option<TrackId>,
    /// How the instance came about.
    pub provenance: Provenance,
    /// Its appearance embedding from a re-identification model, unit length
    /// ([`reid::ReidModel`]; `None`: none was run).
    pub embedding: Option<std::sync::Arc<[f32]>>,
}

impl Instance {
    /// The mask's pixel box.
    pub fn bbox(&self) -> PixelBox {
        self.mask.bbox
    }
}

/// One decoded frame, packed 8-bit BGR, row-major.
#[derive(Clone, Copy, Debug)]
pub struct FrameRef<'a> {
    /// The frame's index in the video.
    pub index: FrameIdx,
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// The frame, packed BGR, `width` x `height`; empty when only `half_bgr` was decoded (for
    /// a source whose [`MaskSource::half_frames_suffice`]).
    pub bgr: &'a [u8],
    /// The frame at half size (`width.div_ceil(2)` x `height.div_ceil(2)`), when the decoder
    /// produced it directly (Motion-JPEG decoded at 1/2 from the DCT).
    pub half_bgr: Option<&'a [u8]>,
}

/// Anything that yields road-user instances frame by frame. Frames come in order, each once.
pub trait MaskSource {
    /// A short description for logs and reports (`background (MOG2, half)`, `onnx yolo11n-seg`).
    fn describe(&self) -> String;
    /// Whether the source looks at pixels (mask files do not: video decoding can be skipped).
    fn needs_pixels(&self) -> bool {
        true
    }
    /// Whether a half-size frame ([`FrameRef::half_bgr`]) is all the source needs (the
    /// background model at half scale): the full frame then need not be decoded.
    fn half_frames_suffice(&self) -> bool {
        false
    }
    /// The instances of one frame.
    fn instances(&mut self, frame: &FrameRef) -> Result<Vec<Instance>, MaskError>;
}

/// Maps a model's or a file's class labels to road-user classes.
///
/// Known names: COCO's (`person`, `bicycle`, `car`, `motorcycle`, `bus`, `truck`), roadtwin's
/// own (`pedestrian`, `bicyclist`, `motorcyclist`) and common synonyms of other datasets
/// (`van`, `suv`, `pickup`, `taxi` are cars; `lorry`, `trailer` are trucks; `motorbike`,
/// `scooter` are motorcycles; `cyclist` and `rider`... see [`ClassMap::lookup`]). A bare
/// `bicycle` or `motorcycle` is the vehicle: [`onnx`] merges it with the person riding it.
/// Names can be added or overridden (`--class-map tuktuk=car`).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ClassMap {
    overrides: Vec<(String, Option<RoadUserClass>)>,
}

/// What a label stands for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LabelKind {
    /// A road user of this class.
    RoadUser(RoadUserClass),
    /// A person (a pedestrian, or a rider when on a bicycle or motorcycle).
    Person,
    /// A bicycle (ridden: a bicyclist).
    Bicycle,
    /// A motorcycle (ridden: a motorcyclist).
    Motorcycle,
    /// A road user of unknown class (`unknown`, `foreground`; category 0 in roadtwin's files).
    Unknown,
    /// Not a road user (traffic lights, dogs, ...): dropped.
    Other,
}

impl ClassMap {
    /// Parses `name=class` (class one of the six names, or `ignore`).
    pub fn add(&mut self, spec: &str) -> Result<(), MaskError> {
        let (name, class) = spec
            .split_once('=')
            .ok_or_else(|| MaskError::Config(format!("class map {spec:?}: expected NAME=CLASS")))?;
        let class = match class.trim() {
            "ignore" => None,
            c => Some(RoadUserClass::from_name(c).ok_or_else(|| {
                MaskError::Config(format!(
                    "class map {spec:?}: {c:?} is not one of car, bus, truck, pedestrian, bicyclist, motorcyclist, ignore"
                ))
            })?),
        };
        self.overrides.push((name.trim().to_lowercase(), class));
        Ok(())
    }

    /// What `label` stands for.
    pub fn lookup(&self, label: &str) -> LabelKind {
        let l = label.trim().to_lowercase();
        if let Some((_, c)) = self.overrides.iter().rev().find(|(n, _)| *n == l) {
            return c.map_or(LabelKind::Other, LabelKind::RoadUser);
        }
        use RoadUserClass as C;
        match l.as_str() {
            "unknown" | "foreground" | "object" | "road_user" => LabelKind::Unknown,
            "person" | "pedestrian" | "people" | "walker" => LabelKind::Person,
            "bicycle" => LabelKind::Bicycle,
            "motorcycle" | "motorbike" | "scooter" | "moped" | "bike" | "bick" => {
                LabelKind::Motorcycle
            }
            "bicyclist" | "cyclist" => LabelKind::RoadUser(C::Bicyclist),
            "motorcyclist" | "rider" => LabelKind::RoadUser(C::Motorcyclist),
            "car" | "van" | "suv" | "pickup" | "taxi" | "jeep" | "tuktuk" | "auto_rickshaw" => {
                LabelKind::RoadUser(C::Car)
            }
            "bus" | "minibus" | "coach" => LabelKind::RoadUser(C::Bus),
            "truck" | "lorry" | "trailer" | "semi" | "heavy_vehicle" => {
                LabelKind::RoadUser(C::Truck)
            }
            _ => LabelKind::Other,
        }
    }
}

/// Resolves labelled instances into road users: a person sitting on a bicycle or motorcycle is
/// merged with it into one bicyclist or motorcyclist (mask union, the vehicle's score); a person
/// alone is a pedestrian; a bicycle or motorcycle alone is taken as ridden (the rider may be
/// missed by the model, and roadtwin's own files write a rider as its vehicle); other labels are
/// dropped.
///
/// "Sitting on" is tested on the boxes: the person's box overlaps the vehicle's by at least half
/// of the narrower width, and the person's lowest pixel lies within the vehicle's box, below its
/// top plus a quarter of its height (a rider's feet or seat are inside the vehicle's silhouette;
/// a pedestrian walking behind a parked bicycle stands lower in the image). Pairs are taken
/// greedily by horizontal overlap.
pub fn merge_riders(labelled: Vec<(LabelKind, Instance)>) -> Vec<Instance> {
    let mut persons = Vec::new();
    let mut vehicles = Vec::new();
    let mut out = Vec::new();
    for (kind, mut inst) in labelled {
        match kind {
            LabelKind::RoadUser(c) => {
                inst.class = Some(c);
                out.push(inst);
            }
            LabelKind::Person => persons.push(inst),
            LabelKind::Bicycle => vehicles.push((RoadUserClass::Bicyclist, inst)),
            LabelKind::Motorcycle => vehicles.push((RoadUserClass::Motorcyclist, inst)),
            LabelKind::Unknown => {
                inst.class = None;
                out.push(inst);
            }
            LabelKind::Other => {}
        }
    }
    let mut pairs = Vec::new();
    for (pi, p) in persons.iter().enumerate() {
        for (vi, (_, v)) in vehicles.iter().enumerate() {
            let (a, b) = (p.bbox(), v.bbox());
            let overlap = (a.x1.min(b.x1) as i64 - a.x0.max(b.x0) as i64 + 1).max(0) as f64;
            let narrower = (a.x1 - a.x0 + 1).min(b.x1 - b.x0 + 1) as f64;
            let seat = b.y0 as f64 + 0.25 * (b.y1 - b.y0 + 1) as f64;
            if overlap >= 0.5 * narrower && a.y1 as f64 >= seat && a.y1 <= b.y1 && a.y0 < b.y0 {
                pairs.push((overlap / narrower, pi, vi));
            }
        }
    }
    pairs.sort_by(|x, y| y.0.total_cmp(&x.0));
    let mut person_used = vec![false; persons.len()];
    let mut rider_of = vec![None; vehicles.len()];
    for (_, pi, vi) in pairs {
        if !person_used[pi] && rider_of[vi].is_none() {
            person_used[pi] = true;
            rider_of[vi] = Some(pi);
        }
    }
    for (pi, mut p) in persons.iter().cloned().enumerate() {
        if !person_used[pi] {
            p.class = Some(RoadUserClass::Pedestrian);
            out.push(p);
        }
    }
    for (vi, (class, mut v)) in vehicles.into_iter().enumerate() {
        v.class = Some(class);
        if let Some(pi) = rider_of[vi] {
            let p = &persons[pi];
            v.mask = v.mask.union(&p.mask);
            v.label = format!("{}+{}", p.label, v.label);
            v.track_id = v.track_id.or(p.track_id);
            v.provenance = Provenance::Rider;
        }
        out.push(v);
    }
    out
}

/// The filter every source's output goes through.
#[derive(Clone, Debug, Default)]
pub struct InstanceFilter {
    /// Region of interest: `true` where road users are looked for (row-major, frame size).
    pub roi: Option<Roi>,
    /// Smallest mask area, pixels.
    pub min_area_px: u64,
    /// Largest mask area, pixels.
    pub max_area_px: Option<u64>,
    /// Smallest score.
    pub min_score: f32,
}

/// A per-camera region of interest, from a PNG the size of the frame: non-zero pixels are looked
/// at, zero pixels are ignored (parking lots, a billboard with moving pictures, trees in wind).
#[derive(Clone, Debug)]
pub struct Roi {
    /// The frame's width, pixels.
    pub width: u32,
    /// The frame's height, pixels.
    pub height: u32,
    keep: Vec<bool>,
}

impl Roi {
    /// A region from its flags (row-major, `width x height`: `true` where road users are looked for).
    pub fn new(width: u32, height: u32, keep: Vec<bool>) -> Roi {
        assert_eq!(keep.len(), (width * height) as usize);
        Roi {
            width,
            height,
            keep,
        }
    }

    /// Reads a PNG (any bit depth; a pixel is kept when any channel is non-zero).
    pub fn read(path: &std::path::Path) -> Result<Roi, MaskError> {
        let img = image::open(path).map_err(|e| MaskError::File {
            path: path.to_path_buf(),
            message: format!("cannot read the ROI image: {e}"),
        })?;
        let g = img.to_luma8();
        let (w, h) = g.dimensions();
        Ok(Roi::new(w, h, g.pixels().map(|p| p.0[0] > 0).collect()))
    }

    /// Whether pixel (x, y) is looked at (outside the image: no).
    pub fn contains(&self, x: u32, y: u32) -> bool {
        x < self.width && y < self.height && self.keep[(y * self.width + x) as usize]
    }
}

impl InstanceFilter {
    /// Applies the filter: ignore regions are cut out of each mask (an instance mostly inside
    /// them is dropped), then areas and scores are checked.
    pub fn apply(
        &self,
        frame: &FrameRef,
        instances: Vec<Instance>,
    ) -> Result<Vec<Instance>, MaskError> {
        if let Some(roi) = &self.roi {
            if (roi.width, roi.height) != (frame.width, frame.height) {
                return Err(MaskError::Frame {
                    frame: frame.index,
                    message: format!(
                        "the ROI image is {}x{} but the frame is {}x{}",
                        roi.width, roi.height, frame.width, frame.height
                    ),
                });
            }
        }
        let mut out = Vec::with_capacity(instances.len());
        for mut inst in instances {
            if inst.score < self.min_score {
                continue;
            }
            if let Some(roi) = &self.roi {
                let area = inst.mask.area();
                let Some(cut) = CropMask::from_fn(inst.mask.bbox, |x, y| {
                    inst.mask.get(x, y) && roi.contains(x, y)
                }) else {
                    continue;
                };
                if cut.area() * 2 < area {
                    continue;
                }
                inst.mask = cut;
            }
            let a = inst.mask.area();
            if a < self.min_area_px || self.max_area_px.is_some_and(|m| a > m) {
                continue;
            }
            out.push(inst);
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    #[test]
    fn crop_masks_round_trip_through_rle() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        for _ in 0..100 {
            let (h, w) = (rng.gen_range(1..30u32), rng.gen_range(1..30u32));
            let p = rng.gen_range(0.0..0.6);
            let m: Vec<bool> = (0..h * w).map(|_| rng.gen_bool(p)).collect();
            let rle = Rle::from_row_major(h, w, &m);
            match CropMask::from_rle(&rle) {
                None => assert_eq!(rle.area(), 0),
                Some(c) => {
                    assert_eq!(c.area(), rle.area());
                    assert_eq!(Some(c.bbox), rle.bbox());
                    assert_eq!(c.to_rle(h, w), rle);
                    for (x, y) in c.pixels() {
                        assert!(m[(y * w + x) as usize]);
                    }
                    assert!((c.iou(&c) - 1.0).abs() < 1e-12);
                }
            }
        }
    }

    #[test]
    fn iou_and_union_of_two_boxes() {
        let a = CropMask::from_fn(
            PixelBox {
                x0: 0,
                y0: 0,
                x1: 9,
                y1: 9,
            },
            |_, _| true,
        )
        .unwrap();
        let b = CropMask::from_fn(
            PixelBox {
                x0: 5,
                y0: 0,
                x1: 14,
                y1: 9,
            },
            |_, _| true,
        )
        .unwrap();
        assert_eq!(a.intersection(&b), 50);
        assert!((a.iou(&b) - 50.0 / 150.0).abs() < 1e-12);
        assert_eq!(a.union(&b).area(), 150);
        // from_bits and from_fn tighten the box.
        let bits: Vec<bool> = (0..100).map(|i| i % 10 == 3 && i / 10 > 6).collect();
        let d = CropMask::from_bits(
            PixelBox {
                x0: 0,
                y0: 0,
                x1: 9,
                y1: 9,
            },
            bits,
        )
        .unwrap();
        assert_eq!(
            d.bbox,
            PixelBox {
                x0: 3,
                y0: 7,
                x1: 3,
                y1: 9
            }
        );
        assert_eq!(d.area(), 3);
        let c = CropMask::from_fn(
            PixelBox {
                x0: 0,
                y0: 0,
                x1: 9,
                y1: 9,
            },
            |x, y| x == 3 && y > 6,
        )
        .unwrap();
        assert_eq!(
            c.bbox,
            PixelBox {
                x0: 3,
                y0: 7,
                x1: 3,
                y1: 9
            }
        );
    }

    #[test]
    fn class_map_knows_synonyms_and_overrides() -> Result<(), MaskError> {
        let mut m = ClassMap::default();
        assert_eq!(m.lookup("Lorry"), LabelKind::RoadUser(RoadUserClass::Truck));
        assert_eq!(m.lookup("person"), LabelKind::Person);
        assert_eq!(m.lookup("traffic light"), LabelKind::Other);
        m.add("tuktuk=motorcyclist")?;
        m.add("van=ignore")?;
        assert_eq!(
            m.lookup("tuktuk"),
            LabelKind::RoadUser(RoadUserClass::Motorcyclist)
        );
        assert_eq!(m.lookup("van"), LabelKind::Other);
        assert!(m.add("x=plane").is_err());
        assert!(m.add("nothing").is_err());
        Ok(())
    }

    #[test]
    fn the_filter_cuts_ignore_regions_and_checks_areas() -> Result<(), MaskError> {
        let (w, h) = (20u32, 10u32);
        let keep: Vec<bool> = (0..w * h).map(|i| i % w < 10).collect();
        let filter = InstanceFilter {
            roi: Some(Roi::new(w, h, keep)),
            min_area_px: 5,
            max_area_px: Some(60),
            min_score: 0.3,
        };
        let inst = |x0, x1, score| Instance {
            class: None,
            label: "foreground".into(),
            score,
            mask: CropMask::from_fn(
                PixelBox {
                    x0,
                    y0: 2,
                    x1,
                    y1: 5,
                },
                |_, _| true,
            )
            .unwrap(),
            track_id: None,
            provenance: Provenance::Single,
            embedding: None,
        };
        let bgr = vec![0u8; (w * h * 3) as usize];
        let frame = FrameRef {
            index: FrameIdx(0),
            width: w,
            height: h,
            bgr: &bgr,
            half_bgr: None,
        };
        let out = filter.apply(
            &frame,
            vec![
                inst(6, 11, 0.9),
                inst(8, 19, 0.9),
                inst(0, 3, 0.1),
                inst(0, 0, 0.9),
            ],
        )?;
        // The first is cut to x 6..=9; the second lies mostly outside; the third scores too low;
        // the fourth is too small.
        assert_eq!(out.len(), 1);
        assert_eq!(
            out[0].mask.bbox,
            PixelBox {
                x0: 6,
                y0: 2,
                x1: 9,
                y1: 5
            }
        );
        Ok(())
    }
}
