//! Domain vocabulary shared by every stage: road-user classes, identifiers, ground control points.
//!
//! Nothing here does I/O; the formats in [`crate::formats`] parse files straight into these types.

use serde::{Deserialize, Serialize};
use std::fmt;

/// The six road-user classes of Lu & Dai (2023), in the paper's order.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RoadUserClass {
    /// A passenger car, van or pickup.
    Car,
    /// A bus.
    Bus,
    /// A truck (of any size, with or without a trailer).
    Truck,
    /// A person on foot.
    Pedestrian,
    /// A person riding a bicycle, with the bicycle.
    Bicyclist,
    /// A person riding a motorcycle or scooter, with the vehicle.
    Motorcyclist,
}

impl RoadUserClass {
    /// Every class, in the paper's order.
    pub const ALL: [RoadUserClass; 6] = [
        RoadUserClass::Car,
        RoadUserClass::Bus,
        RoadUserClass::Truck,
        RoadUserClass::Pedestrian,
        RoadUserClass::Bicyclist,
        RoadUserClass::Motorcyclist,
    ];

    /// Position in [`RoadUserClass::ALL`] (per-class tables are indexed by it).
    pub fn index(self) -> usize {
        self as usize
    }

    /// The lower-case name used in every file (`car`, `bus`, ...).
    pub fn name(self) -> &'static str {
        match self {
            RoadUserClass::Car => "car",
            RoadUserClass::Bus => "bus",
            RoadUserClass::Truck => "truck",
            RoadUserClass::Pedestrian => "pedestrian",
            RoadUserClass::Bicyclist => "bicyclist",
            RoadUserClass::Motorcyclist => "motorcyclist",
        }
    }

    /// A typical size, (length, width, height) in metres: the mean of the box stage's size prior
    /// (`bodies::default_prior`, where the figures are explained). The middle of each class's
    /// sizes, not its largest: 12 m city buses are 3.0-3.2 m high (a Citaro 3.1 m), rigid
    /// trucks 6.5-9 m long and 2.9-3.4 m high, the ranges the simulator draws from. Where a
    /// road user's ground contact is hidden, the box stands where its roof meets the silhouette,
    /// so the prior's height sets its range: with the camera 5.7 m up, a bus 42 m away whose roof
    /// is 0.1 m lower than the prior's is placed 2 m too near (the mean was 3.2 m, the top of the
    /// range, and such a bus stood 2.6 m off all through one of the tracking test's scenes).
    pub const fn typical_size_m(self) -> [f64; 3] {
        match self {
            RoadUserClass::Car => [4.5, 1.8, 1.5],
            RoadUserClass::Bus => [11.75, 2.52, 3.1],
            RoadUserClass::Truck => [7.75, 2.4, 3.15],
            RoadUserClass::Pedestrian => [0.3, 0.55, 1.7],
            RoadUserClass::Bicyclist | RoadUserClass::Motorcyclist => [1.9, 0.7, 1.6],
        }
    }

    /// Parses a class name as written in the bundle's files.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|c| c.name() == name)
    }

    /// The COCO category id that stands for this class in mask files
    /// (1 person, 2 bicycle, 3 car, 4 motorcycle, 6 bus, 8 truck).
    ///
    /// COCO has no rider classes: a bicyclist is written as its bicycle (2) and a motorcyclist as
    /// its motorcycle (4), which is what a COCO detector's merged rider+vehicle mask is labelled by.
    pub fn coco_category_id(self) -> u32 {
        match self {
            RoadUserClass::Pedestrian => 1,
            RoadUserClass::Bicyclist => 2,
            RoadUserClass::Car => 3,
            RoadUserClass::Motorcyclist => 4,
            RoadUserClass::Bus => 6,
            RoadUserClass::Truck => 8,
        }
    }

    /// The class a COCO category id stands for; `None` for categories that are not road users.
    pub fn from_coco_category_id(id: u32) -> Option<Self> {
        Some(match id {
            1 => RoadUserClass::Pedestrian,
            2 => RoadUserClass::Bicyclist,
            3 => RoadUserClass::Car,
            4 => RoadUserClass::Motorcyclist,
            6 => RoadUserClass::Bus,
            8 => RoadUserClass::Truck,
            _ => return None,
        })
    }

    /// Whether this is a motor vehicle with a roughly cuboid body (the paper's Tables 4-5 split).
    pub fn is_vehicle(self) -> bool {
        matches!(
            self,
            RoadUserClass::Car | RoadUserClass::Bus | RoadUserClass::Truck
        )
    }
}

impl fmt::Display for RoadUserClass {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Identity of one road user (a track), stable over the whole scene.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(transparent)]
pub struct TrackId(pub u32);

impl fmt::Display for TrackId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.0)
    }
}

/// Index of a frame in one camera's video, from 0.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(transparent)]
pub struct FrameIdx(pub u32);

impl fmt::Display for FrameIdx {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.0)
    }
}

/// A point with a name and world (scene CRS) coordinates, in metres.
#[derive(Clone, Debug, PartialEq)]
pub struct NamedPoint {
    /// The point's name.
    pub name: String,
    /// x, y, z in the frame the file states (scene CRS or cloud frame).
    pub xyz: [f64; 3],
}

/// One row of an OpenDroneMap `gcp_list.txt`: a GCP's world position observed at a pixel of one image.
#[derive(Clone, Debug, PartialEq)]
pub struct GcpObservation {
    /// GCP position in the file's CRS (geo_x, geo_y, geo_z), metres for projected CRSs.
    pub point_in_world: [f64; 3],
    /// Pixel position (px_x, px_y) in the image, OpenCV convention (origin at the centre of the
    /// top-left pixel, x right, y down).
    pub px_in_image: [f64; 2],
    /// The image file name the pixel refers to.
    pub image_name: String,
    /// The GCP's name; ODM files may omit it (old-style files), then it is `None`.
    pub gcp_name: Option<String>,
}

/// A parsed `gcp_list.txt`: its CRS line and its observations.
#[derive(Clone, Debug, PartialEq)]
pub struct GcpList {
    /// The CRS header as written (`EPSG:32617`, a proj4 string, or old-style `WGS84 UTM 17N`).
    pub crs: String,
    /// Its observations, in file order.
    pub observations: Vec<GcpObservation>,
}

impl GcpList {
    /// Observations made in one image.
    pub fn in_image<'a>(&'a self, image_name: &'a str) -> impl Iterator<Item = &'a GcpObservation> {
        self.observations
            .iter()
            .filter(move |o| o.image_name == image_name)
    }
}

/// One ground-truth observation of a road user: its footprint on the ground at one time.
#[derive(Clone, Debug, PartialEq)]
pub struct FootprintSample {
    /// Time on the scene clock, seconds.
    pub time_s: f64,
    /// The road user's identity.
    pub id: TrackId,
    /// The road user's class.
    pub class: RoadUserClass,
    /// Footprint corners (x, y) in the world CRS, counter-clockwise seen from above, starting at
    /// the front-left corner: front-left, rear-left, rear-right, front-right.
    pub corners_xy: [[f64; 2]; 4],
    /// Height of the ground under the road user, world CRS.
    pub z: f64,
    /// The road user's height, m.
    pub height_m: f64,
}

impl FootprintSample {
    /// Centre of the footprint.
    pub fn center_xy(&self) -> [f64; 2] {
        let c = &self.corners_xy;
        [
            (c[0][0] + c[1][0] + c[2][0] + c[3][0]) / 4.0,
            (c[0][1] + c[1][1] + c[2][1] + c[3][1]) / 4.0,
        ]
    }
}

/// A point cloud in one frame (the frame is the owner's to state): positions in f64 (UTM
/// northings lose centimetres in f32), optional colours and semantic labels, one per point.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PointCloud {
    /// Positions, in the owner's frame.
    pub positions: Vec<[f64; 3]>,
    /// RGB colours, when the source has them.
    pub colors: Option<Vec<[u8; 3]>>,
    /// Unit normals, when the source has them.
    pub normals: Option<Vec<[f32; 3]>>,
    /// Semantic labels ([`SemanticClass`] values for clouds roadtwin writes).
    pub labels: Option<Vec<u8>>,
}

impl PointCloud {
    /// Number of points.
    pub fn len(&self) -> usize {
        self.positions.len()
    }
    /// Whether the cloud has no points.
    pub fn is_empty(&self) -> bool {
        self.positions.is_empty()
    }
}

/// The nine semantic classes of the static scene (Lu & Dai 2023, section "Digitalization of Static
/// Road Infrastructure"), with their numeric labels in point clouds.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[repr(u8)]
pub enum SemanticClass {
    /// The road surface.
    Road = 0,
    /// Sidewalks.
    Sidewalk = 1,
    /// Crosswalk markings.
    Crosswalk = 2,
    /// Road markings other than lane divisions.
    RoadMarking = 3,
    /// Lane-division lines.
    LaneDivision = 4,
    /// Traffic signs.
    TrafficSign = 5,
    /// Lamp poles.
    LampPole = 6,
    /// Traffic lights.
    TrafficLight = 7,
    /// Everything else (vegetation, buildings, unlabelled points).
    Other = 8,
}

impl SemanticClass {
    /// Every class, in label order.
    pub const ALL: [SemanticClass; 9] = [
        SemanticClass::Road,
        SemanticClass::Sidewalk,
        SemanticClass::Crosswalk,
        SemanticClass::RoadMarking,
        SemanticClass::LaneDivision,
        SemanticClass::TrafficSign,
        SemanticClass::LampPole,
        SemanticClass::TrafficLight,
        SemanticClass::Other,
    ];

    /// The class's name (`road`, `sidewalk`, ...).
    pub fn name(self) -> &'static str {
        match self {
            SemanticClass::Road => "road",
            SemanticClass::Sidewalk => "sidewalk",
            SemanticClass::Crosswalk => "crosswalk",
            SemanticClass::RoadMarking => "road_marking",
            SemanticClass::LaneDivision => "lane_division",
            SemanticClass::TrafficSign => "traffic_sign",
            SemanticClass::LampPole => "lamp_pole",
            SemanticClass::TrafficLight => "traffic_light",
            SemanticClass::Other => "other",
        }
    }

    /// The class of a label value (`None` beyond the nine).
    pub fn from_label(label: u8) -> Option<Self> {
        Self::ALL.get(label as usize).copied()
    }

    /// Whether points of this class lie on the ground surface.
    pub fn is_ground(self) -> bool {
        !matches!(
            self,
            SemanticClass::TrafficSign | SemanticClass::LampPole | SemanticClass::TrafficLight
        )
    }
}

/// An appearance embedding `v` scaled to unit length (so the cosine distance of two is
/// `1 - a.b`, in [0, 2]); `None` when it is empty, zero or not finite.
pub fn normalized_embedding(mut v: Vec<f32>) -> Option<std::sync::Arc<[f32]>> {
    let n2: f64 = v.iter().map(|x| (*x as f64) * (*x as f64)).sum();
    if v.is_empty() || !n2.is_finite() || n2 <= 0.0 {
        return None;
    }
    let inv = (1.0 / n2.sqrt()) as f32;
    for x in &mut v {
        *x *= inv;
    }
    Some(v.into())
}

/// Cosine distance of two unit vectors, `1 - a.b`; `None` when their lengths differ (two
/// models' embeddings).
pub fn cosine_distance(a: &[f32], b: &[f32]) -> Option<f64> {
    (a.len() == b.len()).then(|| {
        1.0 - a
            .iter()
            .zip(b)
            .map(|(x, y)| *x as f64 * *y as f64)
            .sum::<f64>()
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn class_names_and_coco_ids_round_trip() {
        for (i, class) in RoadUserClass::ALL.into_iter().enumerate() {
            assert_eq!(class.index(), i);
            assert_eq!(RoadUserClass::from_name(class.name()), Some(class));
            assert_eq!(
                RoadUserClass::from_coco_category_id(class.coco_category_id()),
                Some(class)
            );
        }
        assert_eq!(RoadUserClass::from_coco_category_id(5), None); // airplane
        assert_eq!(RoadUserClass::from_name("Car"), None);
        for (i, c) in SemanticClass::ALL.iter().enumerate() {
            assert_eq!(*c as u8 as usize, i);
            assert_eq!(SemanticClass::from_label(i as u8), Some(*c));
        }
        assert_eq!(SemanticClass::from_label(9), None);
    }
}
