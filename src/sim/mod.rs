//! The simulator: a complete scene bundle with exact ground truth, deterministic from a seed.
//!
//! It is the test bed of every stage (COLMAP's `SynthesizeDataset` idea): a site in a real UTM
//! CRS (EPSG:32617, near the paper's West Virginia test site), an SfM-like cloud of it in an
//! arbitrary similarity frame, ground control points with their cloud picks and pixel
//! observations, two pole-mounted 1080p cameras, road users of all six classes with non-cuboid
//! bodies following lanes under a signal program, rendered video with shadows and sensor noise,
//! exact visible instance masks, and UAV-rate ground truth.
//!
//! Noise is added separately from the truth: with every `*_sigma` at 0 each observation is the
//! exact projection of the truth (to f64 rounding), which the tests in `tests/sim_truth.rs` check.
//!
//! Frames: the site frame is local (x east, y north, z up, road at z = 0); world (CRS)
//! coordinates are `site + world_offset`. The cloud frame is `cloud_from_world * world`.

pub mod bundle;
pub mod cloud;
mod parts;
pub mod render;
pub mod shapes;
pub mod site;
pub mod traffic;
mod varied;

use crate::domain::{FootprintSample, NamedPoint, RoadUserClass, TrackId};
use crate::geometry::{Camera, Distortion, Intrinsics, Mesh, Similarity3};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector2, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use site::{Site, Surface};
use thiserror::Error;
use traffic::Traffic;

/// Errors of the simulator.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum SimError {
    /// A setting out of its range.
    #[error("invalid simulator setting {name} = {value}: {why}")]
    BadConfig {
        /// The setting.
        name: &'static str,
        /// Its value.
        value: String,
        /// What it must be.
        why: &'static str,
    },
    /// Too few GCPs could be placed where every camera sees them.
    #[error("could not place {wanted} GCPs visible to every camera (placed {placed}); the cameras see too little road")]
    GcpPlacement {
        /// GCPs wanted.
        wanted: usize,
        /// GCPs placed.
        placed: usize,
    },
    /// The bundle cannot be written.
    #[error(transparent)]
    Format(#[from] crate::formats::FormatError),
}

/// Which site to build.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Preset {
    /// Two 4-lane roads crossing under a signal, with turning traffic and crossing pedestrians.
    Intersection,
    /// A straight 6-lane road with a signalised mid-block crosswalk.
    Highway,
}

impl Preset {
    /// `intersection` or `highway`.
    pub fn name(self) -> &'static str {
        match self {
            Preset::Intersection => "intersection",
            Preset::Highway => "highway",
        }
    }
}

/// Every setting of the simulator, with defaults for the demo scene.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimConfig {
    /// Seed of every random choice (site texture, cameras, traffic, cloud, noise).
    pub seed: u64,
    /// The site: an intersection or a highway.
    pub preset: Preset,
    /// Length of the scene, seconds.
    pub duration_s: f64,
    /// Camera frame rate, frames per second.
    pub fps: f64,
    /// Image size, pixels.
    pub width_px: u32,
    /// ... height.
    pub height_px: u32,
    /// Radial distortion k1 of both cameras (0 = ideal pinhole).
    pub distortion_k1: f64,
    /// Number of ground control points in the cameras' views, for their ground homographies.
    pub gcp_count: usize,
    /// Camera GCPs are placed within this depth of the camera, metres (surveyors put targets
    /// where a pixel covers a few centimetres of road: at 18 m a 6 m high camera with
    /// f ~ 1400 px resolves ~3 cm/px along the range).
    pub gcp_max_depth_m: f64,
    /// Extra GCPs spread over the whole site for the cloud's georegistration (the paper added two
    /// to its nine camera GCPs); they are observed in the survey UAV's image only.
    pub survey_gcp_count: usize,
    /// Noise of the GCP pixel observations, pixels (per axis).
    pub gcp_px_sigma: f64,
    /// Noise of the GCP picks in the cloud, metres (per axis, before scaling into the cloud).
    pub gcp_pick_sigma_m: f64,
    /// Noise of the cloud's points, metres (per axis).
    pub cloud_sigma_m: f64,
    /// Number of cloud points.
    pub cloud_points: usize,
    /// Sensor noise of the video, 8-bit digital numbers (standard deviation).
    pub sensor_noise_dn: f64,
    /// Sun elevation above the horizon, degrees (low sun = long shadows).
    pub sun_elevation_deg: f64,
    /// Sun azimuth, degrees clockwise from north; absent = chosen from the seed.
    pub sun_azimuth_deg: Option<f64>,
    /// Multiplier of the traffic and pedestrian arrival rates.
    pub traffic_density: f64,
    /// Ground-truth sample rate (a UAV's video rate), Hz.
    pub uav_rate_hz: f64,
    /// Motion-JPEG quality of the videos, 1-100.
    pub video_quality: u8,
    /// The catalogue the road users' bodies are drawn from.
    pub bodies: shapes::BodyFamily,
}

impl Default for SimConfig {
    fn default() -> Self {
        SimConfig {
            seed: 1,
            preset: Preset::Intersection,
            duration_s: 20.0,
            fps: 30.0,
            width_px: 1920,
            height_px: 1080,
            distortion_k1: 0.0,
            gcp_count: 12,
            gcp_max_depth_m: 60.0,
            survey_gcp_count: 8,
            gcp_px_sigma: 0.5,
            gcp_pick_sigma_m: 0.01,
            cloud_sigma_m: 0.01,
            cloud_points: 1_000_000,
            sensor_noise_dn: 2.0,
            sun_elevation_deg: 45.0,
            sun_azimuth_deg: None,
            traffic_density: 1.0,
            uav_rate_hz: 25.0,
            video_quality: 90,
            bodies: shapes::BodyFamily::Standard,
        }
    }
}

impl SimConfig {
    /// Sets every noise level to zero: observations become exact projections of the truth.
    pub fn noise_free(mut self) -> Self {
        self.gcp_px_sigma = 0.0;
        self.gcp_pick_sigma_m = 0.0;
        self.cloud_sigma_m = 0.0;
        self.sensor_noise_dn = 0.0;
        self
    }

    /// Scales the image size (and so the focal length) by `f`, e.g. 0.25 for fast tests.
    pub fn scaled(mut self, f: f64) -> Self {
        self.width_px = ((self.width_px as f64 * f / 2.0).round() * 2.0).max(16.0) as u32;
        self.height_px = ((self.height_px as f64 * f / 2.0).round() * 2.0).max(16.0) as u32;
        self
    }

    /// Checks every setting once, before anything is built.
    pub fn validate(&self) -> Result<(), SimError> {
        let bad = |name, value: String, why| Err(SimError::BadConfig { name, value, why });
        if !(self.duration_s.is_finite() && self.duration_s > 0.0 && self.duration_s <= 3600.0) {
            return bad(
                "duration_s",
                self.duration_s.to_string(),
                "must be in (0, 3600] seconds",
            );
        }
        if !(self.fps.is_finite() && (1.0..=240.0).contains(&self.fps)) {
            return bad("fps", self.fps.to_string(), "must be in [1, 240]");
        }
        if !(16..=8192).contains(&self.width_px) || !(16..=8192).contains(&self.height_px) {
            return bad(
                "width_px/height_px",
                format!("{}x{}", self.width_px, self.height_px),
                "must be 16..8192 pixels",
            );
        }
        if !(self.distortion_k1.is_finite() && self.distortion_k1.abs() <= 0.3) {
            return bad(
                "distortion_k1",
                self.distortion_k1.to_string(),
                "must be in [-0.3, 0.3]",
            );
        }
        if self.survey_gcp_count > 100 {
            return bad(
                "survey_gcp_count",
                self.survey_gcp_count.to_string(),
                "must be at most 100",
            );
        }
        if !(self.gcp_max_depth_m.is_finite() && self.gcp_max_depth_m > 2.0) {
            return bad(
                "gcp_max_depth_m",
                self.gcp_max_depth_m.to_string(),
                "must be more than 2 m",
            );
        }
        if !(4..=100).contains(&self.gcp_count) {
            return bad(
                "gcp_count",
                self.gcp_count.to_string(),
                "must be in [4, 100]",
            );
        }
        for (name, v) in [
            ("gcp_px_sigma", self.gcp_px_sigma),
            ("gcp_pick_sigma_m", self.gcp_pick_sigma_m),
            ("cloud_sigma_m", self.cloud_sigma_m),
            ("sensor_noise_dn", self.sensor_noise_dn),
        ] {
            if !(v.is_finite() && (0.0..=50.0).contains(&v)) {
                return bad(
                    name,
                    v.to_string(),
                    "must be a non-negative number up to 50",
                );
            }
        }
        if !(1000..=50_000_000).contains(&self.cloud_points) {
            return bad(
                "cloud_points",
                self.cloud_points.to_string(),
                "must be in [1000, 50000000]",
            );
        }
        if !(self.sun_elevation_deg.is_finite() && (5.0..=85.0).contains(&self.sun_elevation_deg)) {
            return bad(
                "sun_elevation_deg",
                self.sun_elevation_deg.to_string(),
                "must be in [5, 85] degrees",
            );
        }
        if let Some(a) = self.sun_azimuth_deg {
            if !a.is_finite() {
                return bad("sun_azimuth_deg", a.to_string(), "must be finite");
            }
        }
        if !(self.traffic_density.is_finite() && (0.0..=5.0).contains(&self.traffic_density)) {
            return bad(
                "traffic_density",
                self.traffic_density.to_string(),
                "must be in [0, 5]",
            );
        }
        if !(self.uav_rate_hz.is_finite() && (1.0..=120.0).contains(&self.uav_rate_hz)) {
            return bad(
                "uav_rate_hz",
                self.uav_rate_hz.to_string(),
                "must be in [1, 120] Hz",
            );
        }
        if !(1..=100).contains(&self.video_quality) {
            return bad(
                "video_quality",
                self.video_quality.to_string(),
                "must be in [1, 100]",
            );
        }
        Ok(())
    }

    /// The default name of the scene this config makes.
    pub fn scene_name(&self) -> String {
        match self.bodies {
            shapes::BodyFamily::Standard => format!("sim-{}-{}", self.preset.name(), self.seed),
            shapes::BodyFamily::Varied => {
                format!("sim-{}-varied-{}", self.preset.name(), self.seed)
            }
        }
    }
}

/// One simulated camera.
#[derive(Clone, Debug)]
pub struct SimCamera {
    /// The camera's name.
    pub name: String,
    /// Pose and intrinsics in the site frame.
    pub camera: Camera,
    /// Frames per second.
    pub fps: f64,
    /// Scene-clock time of frame 0, seconds.
    pub start_s: f64,
    /// Frames rendered.
    pub frame_count: u32,
}

impl SimCamera {
    /// Scene-clock time of a frame, s.
    pub fn frame_time_s(&self, frame: u32) -> f64 {
        self.start_s + frame as f64 / self.fps
    }
}

/// A ground control point: name and site-frame position.
#[derive(Clone, Debug, PartialEq)]
pub struct SimGcp {
    /// The GCP's name.
    pub name: String,
    /// Its position, site frame.
    pub point_in_site: Point3<f64>,
}

/// The whole simulated scene, before it is written.
pub struct SimScene {
    /// The settings it was made from.
    pub config: SimConfig,
    /// The site's layout.
    pub site: Site,
    /// The CRS of the world coordinates.
    pub crs: String,
    /// CRS coordinates of the site frame's origin.
    pub world_offset: Vector3<f64>,
    /// The cameras.
    pub cameras: Vec<SimCamera>,
    /// The road users' trajectories and the signals.
    pub traffic: Traffic,
    /// The sun and the sky.
    pub light: render::Light,
    /// Maps world (CRS) coordinates into the cloud's arbitrary frame.
    pub cloud_from_world: Similarity3,
    /// Camera GCPs first, then survey GCPs.
    pub gcps: Vec<SimGcp>,
    /// Checking points for the static stage (Table 3).
    pub check_points: Vec<SimGcp>,
    /// The survey UAV's nadir camera (site frame) in whose image every GCP is observed.
    pub uav_camera: Camera,
}

/// Name of the survey UAV image that `gcp_list.txt` refers to (the image itself is SfM input and
/// not part of the bundle).
pub const UAV_IMAGE: &str = "uav_0001.jpg";

/// A nadir camera 100 m above the site centre: 3840x2160 with a focal length that covers the
/// site (image x east, image y south).
fn uav_camera() -> Camera {
    let intrinsics = Intrinsics {
        width_px: 3840,
        height_px: 2160,
        fx_px: 1700.0,
        fy_px: 1700.0,
        cx_px: 1919.5,
        cy_px: 1079.5,
        distortion: Distortion::default(),
    };
    // Columns of world_from_camera: camera x = east, y = south, z = down.
    let r = nalgebra::Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0);
    Camera {
        intrinsics,
        world_from_camera: Isometry3::from_parts(
            Translation3::new(0.0, 0.0, 100.0),
            UnitQuaternion::from_rotation_matrix(&nalgebra::Rotation3::from_matrix_unchecked(r)),
        ),
    }
}

/// Survey GCPs around the edge of the site: the corners first, then the middles of the edges,
/// then the same again further in.
fn place_survey_gcps(cfg: &SimConfig, site: &Site, first_index: usize) -> Vec<SimGcp> {
    let mut rng = stream(cfg.seed, STREAM_GCP + 200);
    let e = site.extent;
    let spots = [
        (1.0, 1.0),
        (-1.0, -1.0),
        (-1.0, 1.0),
        (1.0, -1.0),
        (1.0, 0.0),
        (-1.0, 0.0),
        (0.0, 1.0),
        (0.0, -1.0),
    ];
    (0..cfg.survey_gcp_count)
        .map(|i| {
            let (sx, sy) = spots[i % spots.len()];
            let f = 0.85 - 0.25 * (i / spots.len()) as f64;
            let x = sx * e.x1 * f + rng.gen_range(-2.0..2.0);
            let y = sy * e.y1 * f + rng.gen_range(-2.0..2.0);
            SimGcp {
                name: format!("gcp{:02}", first_index + i + 1),
                point_in_site: Point3::new(x, y, site.ground_height(x, y)),
            }
        })
        .collect()
}

/// Independent random streams, so that changing one setting (say, the cloud size) leaves the
/// rest of the scene as it was.
pub(crate) fn stream(seed: u64, which: u64) -> ChaCha8Rng {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    r.set_stream(which);
    r
}

const STREAM_CAMERAS: u64 = 1;
const STREAM_TRAFFIC: u64 = 2;
pub(crate) const STREAM_CLOUD: u64 = 3;
const STREAM_GCP: u64 = 4;
pub(crate) const STREAM_NOISE: u64 = 5;
const STREAM_FRAME: u64 = 6;

impl SimScene {
    /// The track id of road user `k` (from 1).
    pub fn track_id(&self, k: usize) -> TrackId {
        TrackId(k as u32 + 1)
    }

    /// Pose of road user `k` at time t: body frame to site frame.
    pub fn site_from_body(&self, k: usize, t: f64) -> Option<Isometry3<f64>> {
        let tr = &self.traffic.trajectories[k];
        let p = tr.pose_at(t)?;
        let z = self.site.ground_height(p.x, p.y);
        Some(Isometry3::from_parts(
            Translation3::new(p.x, p.y, z),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), p.heading_rad),
        ))
    }

    /// Road user `k`'s body mesh in the site frame at time t.
    pub fn mesh_at(&self, k: usize, t: f64) -> Option<Mesh> {
        let pose = self.site_from_body(k, t)?;
        Some(self.traffic.trajectories[k].body.mesh.transformed(&pose))
    }

    /// Road user `k`'s ground-truth footprint at time t, in world (CRS) coordinates.
    pub fn footprint_at(&self, k: usize, t: f64) -> Option<FootprintSample> {
        let pose = self.site_from_body(k, t)?;
        let tr = &self.traffic.trajectories[k];
        let b = &tr.body;
        let (hl, hw) = (b.length_m / 2.0, b.width_m / 2.0);
        let corners = [(hl, hw), (-hl, hw), (-hl, -hw), (hl, -hw)].map(|(x, y)| {
            let p = pose * Point3::new(x + b.center_offset_x_m, y + b.center_offset_y_m, 0.0);
            [p.x + self.world_offset.x, p.y + self.world_offset.y]
        });
        Some(FootprintSample {
            time_s: t,
            id: self.track_id(k),
            class: tr.class,
            corners_xy: corners,
            z: pose.translation.vector.z + self.world_offset.z,
            height_m: b.height_m,
        })
    }

    /// Camera `i` with its pose in world (CRS) coordinates.
    pub fn camera_in_world(&self, i: usize) -> Camera {
        let mut c = self.cameras[i].camera.clone();
        c.world_from_camera.translation.vector += self.world_offset;
        c
    }

    /// Meshes of every road user present at time t (site frame), with their trajectory index.
    pub fn meshes_at(&self, t: f64) -> Vec<(usize, Mesh)> {
        (0..self.traffic.trajectories.len())
            .filter_map(|k| self.mesh_at(k, t).map(|m| (k, m)))
            .collect()
    }

    /// World (CRS) coordinates of a site-frame point.
    pub fn world_from_site(&self, p: &Point3<f64>) -> Point3<f64> {
        p + self.world_offset
    }

    /// The class of road user `k`.
    pub fn class_of(&self, k: usize) -> RoadUserClass {
        self.traffic.trajectories[k].class
    }
}

fn build_cameras(cfg: &SimConfig, site: &Site) -> Vec<SimCamera> {
    let mut rng = stream(cfg.seed, STREAM_CAMERAS);
    let frame_count = (cfg.duration_s * cfg.fps).floor().max(1.0) as u32;
    site.camera_poles
        .iter()
        .enumerate()
        .map(|(i, pole)| {
            // Mounted half a metre from the pole towards the scene centre, about 6 m up, looking
            // at a point on the road between the centre and the far side.
            let toward = Vector2::new(-pole[0], -pole[1]).normalize();
            let eye = Point3::new(
                pole[0] + 0.5 * toward.x,
                pole[1] + 0.5 * toward.y,
                pole[2] + rng.gen_range(-0.4..0.4),
            );
            let (reach, side) = match site.preset {
                Preset::Intersection => (rng.gen_range(8.0..12.0), rng.gen_range(-3.0..3.0)),
                Preset::Highway => (rng.gen_range(26.0..32.0), rng.gen_range(-2.0..2.0)),
            };
            let target = Point3::new(
                eye.x + toward.x * (pole[0].abs() + reach) - toward.y * side,
                eye.y + toward.y * (pole[1].abs() + reach) + toward.x * side,
                0.0,
            );
            let target = match site.preset {
                Preset::Intersection => target,
                // Along the road, towards the crosswalk.
                Preset::Highway => {
                    Point3::new(-pole[0].signum() * rng.gen_range(2.0..8.0), side, 0.0)
                }
            };
            let f = 0.72 * cfg.width_px as f64 * rng.gen_range(0.95..1.05);
            let intrinsics = Intrinsics {
                width_px: cfg.width_px,
                height_px: cfg.height_px,
                fx_px: f,
                fy_px: f,
                cx_px: (cfg.width_px as f64 - 1.0) / 2.0
                    + rng.gen_range(-0.01..0.01) * cfg.width_px as f64,
                cy_px: (cfg.height_px as f64 - 1.0) / 2.0
                    + rng.gen_range(-0.01..0.01) * cfg.height_px as f64,
                distortion: Distortion {
                    k1: cfg.distortion_k1,
                    ..Default::default()
                },
            };
            let roll = rng.gen_range(-1.5f64..1.5).to_radians();
            // The second camera starts a fraction of a frame later: the cameras are not in sync.
            let start_s = if i == 0 {
                0.0
            } else {
                rng.gen_range(0.1..0.9) / cfg.fps
            };
            SimCamera {
                name: format!("cam{}", i + 1),
                camera: Camera::look_at(intrinsics, eye, target, roll),
                fps: cfg.fps,
                start_s,
                frame_count,
            }
        })
        .collect()
}

/// Places GCPs on the road where every camera sees enough of them, unoccluded.
fn place_gcps(
    cfg: &SimConfig,
    site: &Site,
    views: &[render::CameraView],
) -> Result<Vec<SimGcp>, SimError> {
    let mut rng = stream(cfg.seed, STREAM_GCP);
    let region = match site.preset {
        Preset::Intersection => site::Rect::new(-20.0, 20.0, -20.0, 20.0),
        Preset::Highway => site::Rect::new(-35.0, 35.0, -10.5, 10.5),
    };
    let mut gcps: Vec<SimGcp> = Vec::new();
    let mut seen_by = vec![0usize; views.len()];
    for _ in 0..20_000 {
        if gcps.len() == cfg.gcp_count {
            break;
        }
        let (x, y) = (
            rng.gen_range(region.x0..region.x1),
            rng.gen_range(region.y0..region.y1),
        );
        if site.surface_at(x, y) != Surface::Road
            || gcps
                .iter()
                .any(|g| (g.point_in_site.x - x).hypot(g.point_in_site.y - y) < 3.0)
        {
            continue;
        }
        let p = Point3::new(x, y, 0.0);
        let visible: Vec<bool> = views
            .iter()
            .map(|v| gcp_visible(v, &p, cfg.gcp_max_depth_m))
            .collect();
        // Balance: the point must be seen by the camera that has the fewest so far.
        let neediest = (0..views.len()).min_by_key(|&i| seen_by[i]).unwrap_or(0);
        if !visible[neediest] {
            continue;
        }
        for (i, v) in visible.iter().enumerate() {
            seen_by[i] += *v as usize;
        }
        gcps.push(SimGcp {
            name: format!("gcp{:02}", gcps.len() + 1),
            point_in_site: p,
        });
    }
    if gcps.len() < cfg.gcp_count || seen_by.iter().any(|&n| n < 4) {
        return Err(SimError::GcpPlacement {
            wanted: cfg.gcp_count,
            placed: gcps.len(),
        });
    }
    Ok(gcps)
}

/// Whether a ground point is inside the image with a margin and not hidden by street furniture.
pub(crate) fn gcp_visible(view: &render::CameraView, p: &Point3<f64>, max_depth_m: f64) -> bool {
    let cam = &view.camera;
    let Some(px) = cam.project(p) else {
        return false;
    };
    let margin = 0.03 * cam.intrinsics.width_px as f64;
    let k = &cam.intrinsics;
    if px.x < margin
        || px.y < margin
        || px.x > k.width_px as f64 - 1.0 - margin
        || px.y > k.height_px as f64 - 1.0 - margin
    {
        return false;
    }
    let depth = (cam.camera_from_world() * p).z;
    let idx = px.y.round() as usize * view.width() + px.x.round() as usize;
    // Several pixels of clearance: a GCP target is a painted patch, not a point.
    view.background_depth()[idx] as f64 > depth - 0.05 && depth < max_depth_m
}

/// Builds the whole scene in memory (cameras' backgrounds included).
pub fn simulate(cfg: &SimConfig) -> Result<(SimScene, Vec<render::CameraView>), SimError> {
    cfg.validate()?;
    let site = Site::new(cfg.preset, cfg.seed);
    let mut rng = stream(cfg.seed, 0);
    let world_offset = Vector3::new(
        587_400.0 + rng.gen_range(-200.0..200.0),
        4_390_000.0 + rng.gen_range(-200.0..200.0),
        290.0 + rng.gen_range(-10.0..10.0),
    );
    let azimuth = cfg
        .sun_azimuth_deg
        .unwrap_or_else(|| rng.gen_range(100.0..260.0));
    let light = render::Light::from_sun(cfg.sun_elevation_deg, azimuth);
    // The cloud's frame: any rotation, a scale over two decades, an offset.
    let rotation = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
        rng.gen_range(-1.0..1.0),
        rng.gen_range(-1.0..1.0),
        rng.gen_range(-1.0..1.0),
        rng.gen_range(-1.0..1.0),
    ));
    let scale = 10f64.powf(rng.gen_range(-1.0..1.0));
    let cloud_from_site = Similarity3::new(
        scale,
        rotation,
        Vector3::new(
            rng.gen_range(-100.0..100.0),
            rng.gen_range(-100.0..100.0),
            rng.gen_range(-100.0..100.0),
        ),
    )
    .expect("positive scale");
    let site_from_world =
        Similarity3::new(1.0, UnitQuaternion::identity(), -world_offset).expect("unit scale");
    let cloud_from_world = cloud_from_site.compose(&site_from_world);
    let cameras = build_cameras(cfg, &site);
    let views: Vec<render::CameraView> = std::thread::scope(|s| {
        let handles: Vec<_> = cameras
            .iter()
            .map(|c| {
                let site = &site;
                s.spawn(move || render::CameraView::new(c.camera.clone(), site, light))
            })
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().expect("background thread"))
            .collect()
    });
    let mut gcps = place_gcps(cfg, &site, &views)?;
    let survey = place_survey_gcps(cfg, &site, gcps.len());
    gcps.extend(survey);
    let mut crng = stream(cfg.seed, STREAM_GCP + 100);
    let e = site.extent;
    let check_points = (0..6)
        .map(|i| {
            let (x, y) = (
                crng.gen_range(e.x0 * 0.8..e.x1 * 0.8),
                crng.gen_range(e.y0 * 0.8..e.y1 * 0.8),
            );
            SimGcp {
                name: format!("chk{:02}", i + 1),
                point_in_site: Point3::new(x, y, site.ground_height(x, y)),
            }
        })
        .collect();
    let traffic = traffic::simulate(
        cfg.preset,
        cfg.duration_s,
        cfg.traffic_density,
        cfg.bodies,
        &mut stream(cfg.seed, STREAM_TRAFFIC),
    );
    Ok((
        SimScene {
            config: cfg.clone(),
            site,
            crs: "EPSG:32617".into(),
            world_offset,
            cameras,
            traffic,
            light,
            cloud_from_world,
            gcps,
            check_points,
            uav_camera: uav_camera(),
        },
        views,
    ))
}

/// Seed of the sensor noise of one frame of one camera.
pub(crate) fn frame_noise_seed(seed: u64, camera: usize, frame: u32) -> u64 {
    let mut r = stream(seed, STREAM_FRAME);
    r.set_word_pos((camera as u128) << 40 | (frame as u128) << 4);
    r.gen()
}

/// A named point in world coordinates.
pub(crate) fn named(name: &str, p: Point3<f64>) -> NamedPoint {
    NamedPoint {
        name: name.to_string(),
        xyz: [p.x, p.y, p.z],
    }
}
