//! Camera calibration: the ground homography, the full camera model and the three vanishing
//! points (Lu & Dai 2023, sections "Construction of Road User 3D Bounding Boxes" and
//! "Localization"; Dubska et al. 2014 for the video route).
//!
//! ```text
//!   gcp_list.txt (px <-> world)                      video
//!        |  undistort pixels                            |  KLT tracks of moving road users,
//!        v                                              |  line segments (LSD)
//!   RANSAC + normalised DLT + LM  -> image_from_ground  v
//!        |  focal (square pixels) from H, or given   v1 from tracks; v2, v3 and f from edges
//!        v  pose from H, LM on all GCPs (PnP)        under orthogonality      (route 2)
//!   camera K [R | t], height above the road              |
//!        |  d1 = dominant traffic heading on the ground   |
//!        v                                                v
//!   v1 = K R d1, v2 = K R (n x d1), v3 = K R n (route 1)  <-- cross-checked -->
//! ```
//!
//! Frames: every world coordinate here is the scene CRS minus `world_offset` (a whole-metre
//! anchor at the GCPs' centroid, so that UTM northings of ~4.4e6 m do not eat the digits of a
//! projection matrix). The ground is the plane `z = a x + b y + c` fitted to the GCPs;
//! `image_from_ground` maps its `(x, y)` to ideal (undistorted) pixels.

pub mod brno;
pub mod file;
mod load;
pub(crate) mod overlay;
pub mod pipeline;
pub mod video;

pub use load::{load, LoadError, Loaded, Origin, Policy};

use crate::domain::GcpObservation;
use crate::geometry::homography::{self, HomographyError};
use crate::geometry::resection::{self, RefineOptions, ResectionError};
use crate::geometry::vanishing::{self, canonical};
use crate::geometry::{Camera, CameraError, HLine2, HPoint2, Intrinsics};
use nalgebra::{Matrix3, Matrix3x4, Point3, Vector2, Vector3};
use thiserror::Error;

/// Errors of calibration.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum CalibrationError {
    /// Too few GCP observations in the camera's image for a homography.
    #[error("camera '{camera}': {got} GCP observation(s) in image '{image}'; a ground homography needs at least 4")]
    TooFewGcps {
        /// The camera's name.
        camera: String,
        /// The reference image the GCPs were looked up under.
        image: String,
        /// GCP observations found.
        got: usize,
    },
    /// The GCPs lie (nearly) on one line on the ground.
    #[error("camera '{camera}': the GCPs are (nearly) collinear on the ground (spread ratio {ratio:.3}, minimum {min}); spread them across the road")]
    Collinear {
        /// The camera's name.
        camera: String,
        /// Their spread ratio (smallest over largest principal spread).
        ratio: f64,
        /// The smallest ratio accepted.
        min: f64,
    },
    /// The fitted homography's horizon passes between the GCPs.
    #[error("camera '{camera}': the horizon of the fitted homography passes between the GCPs ({} on the far side: {})", .names.len(), .names.join(", "))]
    HorizonThroughGcps {
        /// The camera's name.
        camera: String,
        /// The GCPs on the far side of the horizon.
        names: Vec<String>,
    },
    /// The ground homography could not be fitted.
    #[error("camera '{camera}': {source}")]
    Homography {
        /// The camera's name.
        camera: String,
        /// Why.
        source: HomographyError,
    },
    /// The camera's pose could not be resected.
    #[error("camera '{camera}': {source}")]
    Resection {
        /// The camera's name.
        camera: String,
        /// Why.
        source: ResectionError,
    },
    #[error(
        "camera '{camera}': pixel ({x:.1}, {y:.1}) of GCP '{name}' cannot be undistorted: {source}"
    )]
    /// A GCP's pixel could not be undistorted.
    Undistort {
        /// The camera's name.
        camera: String,
        /// The GCP's name.
        name: String,
        /// The pixel's x.
        x: f64,
        /// The pixel's y.
        y: f64,
        /// Why.
        source: CameraError,
    },
    /// Route 2 (vanishing points from the video) failed.
    #[error("camera '{camera}': {message}")]
    Video {
        /// The camera's name.
        camera: String,
        /// Why.
        message: String,
    },
    /// Inconsistent settings or inputs.
    #[error("{0}")]
    Invalid(String),
}

/// Where the intrinsics come from.
#[derive(Clone, Debug, PartialEq)]
pub enum IntrinsicsSource {
    /// Known (an intrinsics file): only the pose is estimated.
    Given(Intrinsics),
    /// Estimate the focal length (square pixels) from the ground homography; the principal point
    /// is taken as given (the image centre when unknown) and the lens as distortion-free
    /// (undistorting needs the focal length this would estimate).
    EstimateFocal {
        /// The image's width, pixels.
        width_px: u32,
        /// The image's height, pixels.
        height_px: u32,
        /// The principal point, when known (else the image centre).
        principal_px: Option<Vector2<f64>>,
    },
}

/// Settings of [`calibrate`].
#[derive(Clone, Debug, PartialEq)]
pub struct CalibrationOptions {
    /// RANSAC for the ground homography (threshold in pixels).
    pub ransac: homography::RobustOptions,
    /// Minimum ratio of the GCPs' smaller to larger spread on the ground.
    pub min_spread_ratio: f64,
    /// GCPs whose fitted-plane residual exceeds this are "not coplanar": the camera is then
    /// resected from 3D points (PnP), metres.
    pub coplanar_tolerance_m: f64,
}

impl Default for CalibrationOptions {
    fn default() -> Self {
        CalibrationOptions {
            ransac: homography::RobustOptions::default(),
            min_spread_ratio: 0.05,
            coplanar_tolerance_m: 0.05,
        }
    }
}

/// One GCP of one camera, with its fit figures.
#[derive(Clone, Debug, PartialEq)]
pub struct GcpResidual {
    /// The GCP's name.
    pub name: String,
    /// Position in the offset world frame.
    pub point_in_world: Point3<f64>,
    /// Observed pixel (as in the file) and its undistorted (ideal) position.
    pub px_observed: Vector2<f64>,
    /// ... undistorted (ideal) pixel.
    pub px_ideal: Vector2<f64>,
    /// Whether RANSAC kept it.
    pub inlier: bool,
    /// Ground homography: reprojection error in pixels and ground error in centimetres.
    pub homography_px: f64,
    /// ... ground error, centimetres.
    pub homography_ground_cm: f64,
    /// Leave-one-out ground error of the homography (fit without this GCP), centimetres.
    pub loo_ground_cm: Option<f64>,
    /// Full camera model: reprojection error (pixels) and ground error (centimetres).
    pub camera_px: f64,
    /// ... ground error, centimetres.
    pub camera_ground_cm: f64,
}

/// The three vanishing points and the horizon, homogeneous pixels (ideal image).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VanishingPoints {
    /// The traffic direction's vanishing point.
    pub vp1: HPoint2,
    /// The vanishing point across the traffic, on the road.
    pub vp2: HPoint2,
    /// The vertical vanishing point.
    pub vp3: HPoint2,
    /// `l = v1 x v2`: every ground direction's vanishing point lies on it.
    pub horizon: HLine2,
}

impl VanishingPoints {
    /// Route 1: the images of the traffic direction `d1`, the ground direction across it and the
    /// ground normal.
    pub fn from_camera(camera: &Camera, plane: &GroundPlane, heading_rad: f64) -> Self {
        let n = plane.normal();
        let d1 = plane.direction(heading_rad);
        let d2 = n.cross(&d1);
        let vp1 = canonical(&camera.vanishing_point(&d1));
        let vp2 = canonical(&camera.vanishing_point(&d2));
        let vp3 = canonical(&camera.vanishing_point(&n));
        let horizon = vp1.join(&vp2);
        VanishingPoints {
            vp1,
            vp2,
            vp3,
            horizon: HLine2(horizon.0.normalize()),
        }
    }
}

/// The ground plane `z = a x + b y + c` in the offset world frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GroundPlane {
    /// Slope along x.
    pub a: f64,
    /// Slope along y.
    pub b: f64,
    /// Height at the frame's origin, m.
    pub c: f64,
}

impl GroundPlane {
    /// The plane's height at ground (x, y), m.
    pub fn z_at(&self, x: f64, y: f64) -> f64 {
        self.a * x + self.b * y + self.c
    }

    /// Upward unit normal.
    pub fn normal(&self) -> Vector3<f64> {
        Vector3::new(-self.a, -self.b, 1.0).normalize()
    }

    /// Unit direction in the plane whose ground projection has heading `heading_rad` (counter-
    /// clockwise from +x).
    pub fn direction(&self, heading_rad: f64) -> Vector3<f64> {
        let (c, s) = (heading_rad.cos(), heading_rad.sin());
        Vector3::new(c, s, self.a * c + self.b * s).normalize()
    }

    /// Least-squares plane through points; a horizontal plane at the mean height when the points
    /// do not determine a tilt.
    pub fn fit(points: &[Point3<f64>]) -> GroundPlane {
        let n = points.len() as f64;
        let c = points.iter().map(|p| p.coords).sum::<Vector3<f64>>() / n;
        let mut m = nalgebra::Matrix2::<f64>::zeros();
        let mut r = Vector2::<f64>::zeros();
        for p in points {
            let d = p.coords - c;
            m += Vector2::new(d.x, d.y) * Vector2::new(d.x, d.y).transpose();
            r += Vector2::new(d.x, d.y) * d.z;
        }
        let ab = m.try_inverse().map(|mi| mi * r).unwrap_or_default();
        let ab = if homography::spread_ratio(
            &points
                .iter()
                .map(|p| Vector2::new(p.x, p.y))
                .collect::<Vec<_>>(),
        ) < 1e-3
        {
            Vector2::zeros()
        } else {
            ab
        };
        GroundPlane {
            a: ab.x,
            b: ab.y,
            c: c.z - ab.x * c.x - ab.y * c.y,
        }
    }

    /// `M` with `X = M [x, y, 1]^T` for ground points: `image_from_ground = P M`.
    pub fn world_from_ground(&self) -> nalgebra::Matrix4x3<f64> {
        nalgebra::Matrix4x3::new(
            1.0, 0.0, 0.0, 0.0, 1.0, 0.0, self.a, self.b, self.c, 0.0, 0.0, 1.0,
        )
    }
}

/// Where the focal length came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FocalSource {
    /// From an intrinsics file.
    Given,
    /// Estimated from the ground homography.
    Homography,
    /// Estimated from two orthogonal vanishing points.
    VanishingPoints,
}

impl FocalSource {
    /// The name in the calibration file (`given`, `homography`, `vanishing_points`).
    pub fn name(self) -> &'static str {
        match self {
            FocalSource::Given => "given",
            FocalSource::Homography => "homography",
            FocalSource::VanishingPoints => "vanishing_points",
        }
    }
}

/// A camera's calibration in the offset world frame.
#[derive(Clone, Debug, PartialEq)]
pub struct Calibration {
    /// The camera's name in scene.toml.
    pub camera_name: String,
    /// Subtracted from scene-CRS coordinates to give this frame.
    pub world_offset: Vector3<f64>,
    /// The camera model: intrinsics and `world_from_camera` in the offset frame.
    pub camera: Camera,
    /// Where the focal length came from.
    pub focal_source: FocalSource,
    /// Whether the pose came from 3D points that are not coplanar (PnP from a DLT start).
    pub pnp_3d: bool,
    /// The road's plane in the offset frame.
    pub plane: GroundPlane,
    /// The direct ground homography fit (RANSAC + DLT + LM), ideal pixels from ground x, y.
    pub homography_fit: Matrix3<f64>,
    /// `image_from_ground` of the camera model (`P M`), consistent with `image_from_world`.
    pub image_from_ground: Matrix3<f64>,
    /// Per GCP, its residuals (empty when read from a file).
    pub gcps: Vec<GcpResidual>,
    /// The camera's height above the ground plane, m.
    pub camera_height_m: f64,
    /// The three vanishing points and the horizon (route 1).
    pub vps: VanishingPoints,
    /// Heading (radians, counter-clockwise from +x) of the traffic direction used for v1.
    pub traffic_heading_rad: f64,
    /// Where the traffic heading came from.
    pub traffic_heading_source: String,
}

pub use crate::formats::calib_toml::ResidualSummary;

fn rms(v: impl Iterator<Item = f64>) -> f64 {
    let (s, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x * x, n + 1));
    if n == 0 {
        0.0
    } else {
        (s / n as f64).sqrt()
    }
}

impl Calibration {
    /// `image_from_world`: the ideal 3x4 projection of offset-world points.
    pub fn image_from_world(&self) -> Matrix3x4<f64> {
        self.camera.image_from_world(&Vector3::zeros())
    }

    /// The summary figures of the GCP residuals.
    pub fn summary(&self) -> ResidualSummary {
        let inl = || self.gcps.iter().filter(|g| g.inlier);
        ResidualSummary {
            gcp_count: self.gcps.len(),
            inliers: inl().count(),
            homography_rms_px: rms(inl().map(|g| g.homography_px)),
            homography_ground_rms_cm: rms(inl().map(|g| g.homography_ground_cm)),
            loo_ground_rms_cm: rms(inl().filter_map(|g| g.loo_ground_cm)),
            loo_ground_max_cm: inl().filter_map(|g| g.loo_ground_cm).fold(0.0, f64::max),
            camera_rms_px: rms(inl().map(|g| g.camera_px)),
            camera_ground_rms_cm: rms(inl().map(|g| g.camera_ground_cm)),
        }
    }

    /// Ground point (offset frame) of an ideal pixel through the camera model; `None` at or above
    /// the horizon (the ray meets the ground behind the camera, or not at all).
    pub fn ground_from_ideal_px(&self, px: Vector2<f64>) -> Option<Point3<f64>> {
        let hi = self.image_from_ground.try_inverse()?;
        let g = homography::map_point(&hi, &px)?;
        let p = Point3::new(g.x, g.y, self.plane.z_at(g.x, g.y));
        ((self.camera.camera_from_world() * p).z > 0.0).then_some(p)
    }

    /// Sets the traffic direction of v1 and recomputes the route-1 vanishing points (the camera
    /// model does not depend on it).
    pub fn with_heading(mut self, heading: Heading) -> Calibration {
        self.vps = VanishingPoints::from_camera(&self.camera, &self.plane, heading.rad);
        self.traffic_heading_rad = heading.rad;
        self.traffic_heading_source = heading.source;
        self
    }

    /// Metric height of an object standing on the ground from its imaged base and top (ideal
    /// pixels): the base is lifted to the ground, the top's ray meets the vertical through it at
    /// the point closest to the ray.
    pub fn height_m(&self, base_px: Vector2<f64>, top_px: Vector2<f64>) -> Option<f64> {
        let b = self.ground_from_ideal_px(base_px)?;
        let c = self.camera.center_in_world();
        let ray = self.camera.ray_from_ideal_px(top_px);
        let n = self.plane.normal();
        // Closest points of the lines b + s n and c + u ray.
        let w0 = b - c;
        let (a_, b_, c_) = (n.dot(&n), n.dot(&ray), ray.dot(&ray));
        let (d_, e_) = (n.dot(&w0), ray.dot(&w0));
        let den = a_ * c_ - b_ * b_;
        if den.abs() < 1e-12 {
            return None;
        }
        Some((b_ * e_ - c_ * d_) / den)
    }
}

/// Whole-metre anchor of a set of world points (their centroid, rounded).
pub fn world_offset_of(points: &[[f64; 3]]) -> Vector3<f64> {
    let n = points.len().max(1) as f64;
    let c = points
        .iter()
        .fold(Vector3::zeros(), |a, p| a + Vector3::new(p[0], p[1], p[2]))
        / n;
    c.map(f64::round)
}

/// GCP observations of one camera, paired and undistorted.
struct Pairs {
    names: Vec<String>,
    world: Vec<Point3<f64>>,
    observed: Vec<Vector2<f64>>,
    ideal: Vec<Vector2<f64>>,
}

fn pairs(
    camera: &str,
    obs: &[&GcpObservation],
    offset: &Vector3<f64>,
    intrinsics_for_undistortion: Option<&Intrinsics>,
) -> Result<Pairs, CalibrationError> {
    let mut p = Pairs {
        names: Vec::new(),
        world: Vec::new(),
        observed: Vec::new(),
        ideal: Vec::new(),
    };
    for (i, o) in obs.iter().enumerate() {
        let name = o.gcp_name.clone().unwrap_or_else(|| format!("#{}", i + 1));
        let px = Vector2::new(o.px_in_image[0], o.px_in_image[1]);
        let ideal = match intrinsics_for_undistortion {
            Some(k) if !k.distortion.is_zero() => {
                k.ideal_from_px(px)
                    .map_err(|source| CalibrationError::Undistort {
                        camera: camera.into(),
                        name: name.clone(),
                        x: px.x,
                        y: px.y,
                        source,
                    })?
            }
            _ => px,
        };
        p.names.push(name);
        p.world.push(Point3::new(
            o.point_in_world[0] - offset.x,
            o.point_in_world[1] - offset.y,
            o.point_in_world[2] - offset.z,
        ));
        p.observed.push(px);
        p.ideal.push(ideal);
    }
    Ok(p)
}

fn ground_error_cm(h: &Matrix3<f64>, px: &Vector2<f64>, world: &Point3<f64>) -> f64 {
    h.try_inverse()
        .and_then(|hi| homography::map_point(&hi, px))
        .map_or(f64::INFINITY, |g| {
            (g - Vector2::new(world.x, world.y)).norm() * 100.0
        })
}

/// The traffic heading for route 1, with where it came from.
#[derive(Clone, Debug, PartialEq)]
pub struct Heading {
    /// Radians, counter-clockwise from east.
    pub rad: f64,
    /// Where it came from, in words.
    pub source: String,
}

/// Calibrates one camera from its GCP observations (`obs`, scene-CRS world coordinates).
/// `heading` fixes the traffic direction for v1; without it, the direction along which the camera
/// looks (its optical axis on the ground) is used and the source says so.
pub fn calibrate(
    camera_name: &str,
    image_name: &str,
    obs: &[&GcpObservation],
    world_offset: &Vector3<f64>,
    intrinsics: &IntrinsicsSource,
    heading: Option<Heading>,
    opts: &CalibrationOptions,
) -> Result<Calibration, CalibrationError> {
    let cam_err = |source| CalibrationError::Homography {
        camera: camera_name.into(),
        source,
    };
    if obs.len() < 4 {
        return Err(CalibrationError::TooFewGcps {
            camera: camera_name.into(),
            image: image_name.into(),
            got: obs.len(),
        });
    }
    let undistort_with = match intrinsics {
        IntrinsicsSource::Given(k) => Some(*k),
        IntrinsicsSource::EstimateFocal { .. } => None,
    };
    let p = pairs(camera_name, obs, world_offset, undistort_with.as_ref())?;
    let ground_xy: Vec<Vector2<f64>> = p.world.iter().map(|w| Vector2::new(w.x, w.y)).collect();
    let spread = homography::spread_ratio(&ground_xy);
    if spread < opts.min_spread_ratio {
        return Err(CalibrationError::Collinear {
            camera: camera_name.into(),
            ratio: spread,
            min: opts.min_spread_ratio,
        });
    }
    let fit = homography::fit_robust(&ground_xy, &p.ideal, &opts.ransac).map_err(cam_err)?;
    let h = fit.h;
    // The horizon l = H^-T (0, 0, 1) is the third row of H^-1; every GCP must be on one side.
    let hi = h
        .try_inverse()
        .ok_or(cam_err(HomographyError::Degenerate { ratio: 0.0 }))?;
    let sides: Vec<f64> = p
        .ideal
        .iter()
        .map(|x| (hi * Vector3::new(x.x, x.y, 1.0)).z)
        .collect();
    let positive = sides
        .iter()
        .zip(&fit.inliers)
        .filter(|(s, i)| **i && **s > 0.0)
        .count();
    let n_in = fit.inliers.iter().filter(|b| **b).count();
    if positive != 0 && positive != n_in {
        let majority_positive = positive * 2 >= n_in;
        let names = p
            .names
            .iter()
            .zip(&sides)
            .zip(&fit.inliers)
            .filter(|((_, s), i)| **i && ((**s > 0.0) != majority_positive))
            .map(|((n, _), _)| n.clone())
            .collect();
        return Err(CalibrationError::HorizonThroughGcps {
            camera: camera_name.into(),
            names,
        });
    }
    let inlier_idx: Vec<usize> = (0..p.names.len()).filter(|&i| fit.inliers[i]).collect();
    let in_world: Vec<Point3<f64>> = inlier_idx.iter().map(|&i| p.world[i]).collect();
    let in_px: Vec<Vector2<f64>> = inlier_idx.iter().map(|&i| p.ideal[i]).collect();
    let in_xy: Vec<Vector2<f64>> = inlier_idx.iter().map(|&i| ground_xy[i]).collect();

    // Leave-one-out on the homography (DLT + LM on the other inliers).
    let loo: Vec<Option<f64>> = (0..p.names.len())
        .map(|i| {
            if !fit.inliers[i] || n_in <= 4 {
                return None;
            }
            let (s, d): (Vec<_>, Vec<_>) = inlier_idx
                .iter()
                .filter(|&&j| j != i)
                .map(|&j| (ground_xy[j], p.ideal[j]))
                .unzip();
            let h = homography::refine(&homography::dlt(&s, &d).ok()?, &s, &d);
            Some(ground_error_cm(&h, &p.ideal[i], &p.world[i]))
        })
        .collect();

    // Full camera model.
    let plane = GroundPlane::fit(&in_world);
    let coplanar = in_world
        .iter()
        .all(|w| (w.z - plane.z_at(w.x, w.y)).abs() <= opts.coplanar_tolerance_m);
    let centroid = in_xy.iter().sum::<Vector2<f64>>() / in_xy.len() as f64;
    let z0 = plane.z_at(centroid.x, centroid.y);
    let (k0, focal_source) = match intrinsics {
        IntrinsicsSource::Given(k) => (*k, FocalSource::Given),
        IntrinsicsSource::EstimateFocal {
            width_px,
            height_px,
            principal_px,
            ..
        } => {
            let pp = principal_px.unwrap_or(Vector2::new(
                (*width_px as f64 - 1.0) / 2.0,
                (*height_px as f64 - 1.0) / 2.0,
            ));
            let f = resection::focal_from_homography(&h, pp).map_err(|source| {
                CalibrationError::Resection {
                    camera: camera_name.into(),
                    source,
                }
            })?;
            (
                resection::pinhole(*width_px, *height_px, f, pp),
                FocalSource::Homography,
            )
        }
    };
    let res_err = |source| CalibrationError::Resection {
        camera: camera_name.into(),
        source,
    };
    // The homography's ground frame is the plane through the GCPs; for the starting pose it is
    // taken as horizontal at the centroid's height, and LM on the 3D points removes the tilt.
    let pose0 = resection::pose_from_homography(&h, &k0.k(), z0, centroid).map_err(res_err)?;
    let refine_opts = RefineOptions {
        refine_focal: focal_source != FocalSource::Given,
        ..Default::default()
    };
    let start = Camera {
        intrinsics: k0,
        world_from_camera: pose0,
    };
    let mut camera = resection::refine_camera(&start, &in_world, &in_px, &refine_opts);
    let mut pnp_3d = false;
    if !coplanar && in_world.len() >= 6 {
        if let Ok(pm) = resection::dlt_resection(&in_world, &in_px) {
            let (k_dlt, cfw) = resection::decompose_projection(&pm);
            let mut k1 = k0;
            if focal_source != FocalSource::Given {
                let f = 0.5 * (k_dlt[(0, 0)] + k_dlt[(1, 1)]);
                k1.fx_px = f;
                k1.fy_px = f;
            }
            let alt = resection::refine_camera(
                &Camera {
                    intrinsics: k1,
                    world_from_camera: cfw.inverse(),
                },
                &in_world,
                &in_px,
                &refine_opts,
            );
            if resection::reprojection_cost(&alt, &in_world, &in_px)
                < resection::reprojection_cost(&camera, &in_world, &in_px)
            {
                camera = alt;
                pnp_3d = true;
            }
        }
    }
    let pm = camera.image_from_world(&Vector3::zeros());
    let image_from_ground = pm * plane.world_from_ground();
    let image_from_ground = image_from_ground / image_from_ground.norm();

    let gcps: Vec<GcpResidual> = (0..p.names.len())
        .map(|i| {
            let w = &p.world[i];
            let hx = homography::map_point(&h, &ground_xy[i]);
            let cx = (pm * w.to_homogeneous()).xyz();
            GcpResidual {
                name: p.names[i].clone(),
                point_in_world: *w,
                px_observed: p.observed[i],
                px_ideal: p.ideal[i],
                inlier: fit.inliers[i],
                homography_px: hx.map_or(f64::INFINITY, |q| (q - p.ideal[i]).norm()),
                homography_ground_cm: ground_error_cm(&h, &p.ideal[i], w),
                loo_ground_cm: loo[i],
                camera_px: (Vector2::new(cx.x / cx.z, cx.y / cx.z) - p.ideal[i]).norm(),
                camera_ground_cm: ground_error_cm(&image_from_ground, &p.ideal[i], w),
            }
        })
        .collect();
    let c = camera.center_in_world();
    let n = plane.normal();
    let camera_height_m = (c.z - plane.z_at(c.x, c.y)) * n.z;
    let heading = heading.unwrap_or_else(|| {
        let axis = camera.world_from_camera.rotation * Vector3::z();
        Heading {
            rad: axis.y.atan2(axis.x),
            source: "camera_view (no traffic direction given or measured)".into(),
        }
    });
    let vps = VanishingPoints::from_camera(&camera, &plane, heading.rad);
    Ok(Calibration {
        camera_name: camera_name.into(),
        world_offset: *world_offset,
        camera,
        focal_source,
        pnp_3d,
        plane,
        homography_fit: h / h.norm(),
        image_from_ground,
        gcps,
        camera_height_m,
        vps,
        traffic_heading_rad: heading.rad,
        traffic_heading_source: heading.source,
    })
}

/// Dominant axial heading (radians in [0, pi)) of weighted ground directions: the peak of a
/// smoothed 1-degree histogram of headings modulo pi, refined by the weighted axial mean within
/// 5 degrees of it. `None` without evidence.
pub fn dominant_heading(headings_rad: &[(f64, f64)]) -> Option<f64> {
    use std::f64::consts::PI;
    let total: f64 = headings_rad.iter().map(|(_, w)| w).sum();
    if headings_rad.is_empty() || total <= 0.0 {
        return None;
    }
    let mut hist = [0.0f64; 180];
    for &(h, w) in headings_rad {
        let d = h.rem_euclid(PI).to_degrees();
        hist[(d.floor() as usize).min(179)] += w;
    }
    let smooth = |i: usize| -> f64 {
        (-3i32..=3)
            .map(|k| hist[(i as i32 + k).rem_euclid(180) as usize] * (1.0 - k.abs() as f64 / 4.0))
            .sum()
    };
    let peak = (0..180).max_by(|&a, &b| smooth(a).total_cmp(&smooth(b)))? as f64 + 0.5;
    let peak = peak.to_radians();
    // Axial mean of doubled angles within 5 degrees.
    let (mut sx, mut sy) = (0.0, 0.0);
    for &(h, w) in headings_rad {
        let d = (h - peak).rem_euclid(PI);
        let d = if d > PI / 2.0 { d - PI } else { d };
        if d.abs() <= 5f64.to_radians() {
            sx += w * (2.0 * h).cos();
            sy += w * (2.0 * h).sin();
        }
    }
    Some((sy.atan2(sx) / 2.0).rem_euclid(PI))
}

/// The route-1 / route-2 comparison: angles between the rays of corresponding vanishing points
/// under the calibrated `K`, degrees.
pub fn compare_vps(k: &Matrix3<f64>, a: &VanishingPoints, b: &VanishingPoints) -> [f64; 3] {
    [
        vanishing::ray_angle_rad(k, &a.vp1, &b.vp1).to_degrees(),
        vanishing::ray_angle_rad(k, &a.vp2, &b.vp2).to_degrees(),
        vanishing::ray_angle_rad(k, &a.vp3, &b.vp3).to_degrees(),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Distortion;
    use rand::{Rng, SeedableRng};

    fn obs(cam: &Camera, pts: &[Point3<f64>], offset: &Vector3<f64>) -> Vec<GcpObservation> {
        pts.iter()
            .enumerate()
            .map(|(i, p)| {
                let px = cam.project(p).expect("in front");
                GcpObservation {
                    point_in_world: [p.x + offset.x, p.y + offset.y, p.z + offset.z],
                    px_in_image: [px.x, px.y],
                    image_name: "cam.png".into(),
                    gcp_name: Some(format!("g{i}")),
                }
            })
            .collect()
    }

    fn camera(rng: &mut impl Rng, k1: f64) -> Camera {
        let f = rng.gen_range(1000.0..2200.0);
        Camera::look_at(
            Intrinsics {
                width_px: 1920,
                height_px: 1080,
                fx_px: f,
                fy_px: f,
                cx_px: 959.5,
                cy_px: 539.5,
                distortion: Distortion {
                    k1,
                    ..Default::default()
                },
            },
            Point3::new(
                rng.gen_range(-3.0..3.0),
                rng.gen_range(-3.0..3.0),
                rng.gen_range(5.0..9.0),
            ),
            Point3::new(rng.gen_range(15.0..25.0), rng.gen_range(-3.0..3.0), 0.0),
            rng.gen_range(-0.03..0.03),
        )
    }

    fn ground_points(rng: &mut impl Rng, n: usize, relief_m: f64) -> Vec<Point3<f64>> {
        (0..n)
            .map(|_| {
                Point3::new(
                    rng.gen_range(10.0..30.0),
                    rng.gen_range(-8.0..8.0),
                    rng.gen_range(-relief_m..=relief_m),
                )
            })
            .collect()
    }

    #[test]
    fn exact_gcps_give_the_exact_camera_with_and_without_known_focal(
    ) -> Result<(), CalibrationError> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        let offset = Vector3::new(587_000.0, 4_390_000.0, 290.0);
        for trial in 0..20 {
            let k1 = if trial % 2 == 0 { 0.0 } else { -0.08 };
            let cam = camera(&mut rng, k1);
            let pts = ground_points(&mut rng, 9, 0.0);
            let o = obs(&cam, &pts, &offset);
            let refs: Vec<&GcpObservation> = o.iter().collect();
            let sources = [
                IntrinsicsSource::Given(cam.intrinsics),
                IntrinsicsSource::EstimateFocal {
                    width_px: 1920,
                    height_px: 1080,
                    principal_px: None,
                },
            ];
            for src in sources.iter().take(if k1 == 0.0 { 2 } else { 1 }) {
                let c = calibrate(
                    "cam",
                    "cam.png",
                    &refs,
                    &offset,
                    src,
                    None,
                    &Default::default(),
                )?;
                assert!((c.camera.intrinsics.fx_px / cam.intrinsics.fx_px - 1.0).abs() < 1e-8);
                assert!((c.camera.center_in_world() - cam.center_in_world()).norm() < 1e-6);
                assert!((c.camera_height_m - cam.center_in_world().z).abs() < 1e-6);
                let s = c.summary();
                assert!(
                    s.homography_ground_rms_cm < 1e-5 && s.loo_ground_max_cm < 1e-4,
                    "{s:?}"
                );
                // Route-1 vanishing points are the true ones.
                let k = cam.intrinsics.k();
                let v1 = cam.vanishing_point(&Vector3::new(
                    c.traffic_heading_rad.cos(),
                    c.traffic_heading_rad.sin(),
                    0.0,
                ));
                assert!(vanishing::ray_angle_rad(&k, &v1, &c.vps.vp1) < 1e-7);
                assert!(
                    vanishing::ray_angle_rad(&k, &cam.vanishing_point(&Vector3::z()), &c.vps.vp3)
                        < 1e-7
                );
                // Heights from the full calibration.
                let base = Point3::new(18.0, 1.0, 0.0);
                let ideal = |p: Point3<f64>| {
                    let q = cam.camera_from_world() * p;
                    Vector2::new(
                        k[(0, 0)] * q.x / q.z + k[(0, 2)],
                        k[(1, 1)] * q.y / q.z + k[(1, 2)],
                    )
                };
                let hgt = c
                    .height_m(ideal(base), ideal(base + Vector3::z() * 1.6))
                    .unwrap();
                assert!((hgt - 1.6).abs() < 1e-6, "{hgt}");
            }
        }
        Ok(())
    }

    #[test]
    fn non_coplanar_gcps_use_pnp() -> Result<(), CalibrationError> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(12);
        let offset = Vector3::zeros();
        let cam = camera(&mut rng, 0.0);
        let mut pts = ground_points(&mut rng, 12, 0.0);
        for p in pts.iter_mut().take(6) {
            p.z += rng.gen_range(0.5..3.0);
        }
        let o = obs(&cam, &pts, &offset);
        let refs: Vec<&GcpObservation> = o.iter().collect();
        let c = calibrate(
            "cam",
            "cam.png",
            &refs,
            &offset,
            &IntrinsicsSource::Given(cam.intrinsics),
            None,
            &CalibrationOptions {
                ransac: homography::RobustOptions {
                    threshold: 1e6,
                    ..Default::default()
                },
                ..Default::default()
            },
        )?;
        assert!((c.camera.center_in_world() - cam.center_in_world()).norm() < 1e-6);
        assert!(c.summary().camera_rms_px < 1e-6);
        Ok(())
    }

    #[test]
    fn degenerate_gcps_are_clear_errors() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let cam = camera(&mut rng, 0.0);
        let offset = Vector3::zeros();
        let src = IntrinsicsSource::Given(cam.intrinsics);
        let run = |pts: &[Point3<f64>]| {
            let o = obs(&cam, pts, &offset);
            let refs: Vec<&GcpObservation> = o.iter().collect();
            calibrate(
                "cam",
                "cam.png",
                &refs,
                &offset,
                &src,
                None,
                &Default::default(),
            )
        };
        let three = ground_points(&mut rng, 3, 0.0);
        assert!(matches!(
            run(&three),
            Err(CalibrationError::TooFewGcps { got: 3, .. })
        ));
        let line: Vec<Point3<f64>> = (0..6)
            .map(|i| {
                Point3::new(
                    12.0 + 2.0 * i as f64,
                    1.0 + 0.5 * i as f64 + 0.01 * (i % 2) as f64,
                    0.0,
                )
            })
            .collect();
        let e = run(&line).unwrap_err();
        assert!(matches!(e, CalibrationError::Collinear { .. }), "{e}");
        assert!(e.to_string().contains("collinear"));
    }

    #[test]
    fn a_horizon_between_the_gcps_is_an_error() {
        // Pixels chosen so that the fitted homography's horizon splits them: a mirrored point set.
        let world = [
            [0.0, 0.0],
            [10.0, 0.0],
            [10.0, 10.0],
            [0.0, 10.0],
            [5.0, 20.0],
            [5.0, -10.0],
        ];
        let h = Matrix3::new(100.0, 0.0, 500.0, 0.0, 100.0, 300.0, 0.0, 0.08, 0.2);
        let o: Vec<GcpObservation> = world
            .iter()
            .enumerate()
            .map(|(i, w)| {
                let px = homography::map_point(&h, &Vector2::new(w[0], w[1])).unwrap();
                GcpObservation {
                    point_in_world: [w[0], w[1], 0.0],
                    px_in_image: [px.x, px.y],
                    image_name: "c.png".into(),
                    gcp_name: Some(format!("g{i}")),
                }
            })
            .collect();
        let refs: Vec<&GcpObservation> = o.iter().collect();
        let src = IntrinsicsSource::Given(resection::pinhole(
            1920,
            1080,
            1000.0,
            Vector2::new(959.5, 539.5),
        ));
        let e = calibrate(
            "cam",
            "c.png",
            &refs,
            &Vector3::zeros(),
            &src,
            None,
            &Default::default(),
        )
        .unwrap_err();
        assert!(
            matches!(e, CalibrationError::HorizonThroughGcps { .. }),
            "{e}"
        );
    }

    #[test]
    fn dominant_heading_is_axial() {
        let h =
            dominant_heading(&[(0.1, 1.0), (0.1 + std::f64::consts::PI, 1.0), (1.5, 0.5)]).unwrap();
        assert!((h - 0.1).abs() < 1e-9, "{h}");
    }
}
