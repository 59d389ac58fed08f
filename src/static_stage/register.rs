//! Georegistration of the site's cloud: the similarity `world_from_cloud` from GCPs picked in the
//! cloud to their surveyed world coordinates, with honest residuals.
//!
//! SfM clouds have an arbitrary scale, rotation and offset, so the model is a 7-DOF similarity
//! (`geometry::umeyama`), fitted robustly: a wrong pick (a GCP clicked on the wrong paint corner)
//! is flagged as an outlier by RANSAC with a threshold in world metres and left out of the final
//! least-squares fit. Each GCP gets its residual, its inlier flag and a leave-one-out error (its
//! position predicted from the others), which is what tells a surveyor whether the fit would
//! survive losing that point. A cloud that is already georeferenced is only verified.

use crate::domain::NamedPoint;
use crate::geometry::umeyama::{fit_robust, leave_one_out, FitError, RobustOptions};
use crate::geometry::Similarity3;
use nalgebra::Point3;
use std::collections::BTreeMap;
use thiserror::Error;

/// Errors of georegistration.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum RegisterError {
    /// Too few GCPs have both a cloud pick and world coordinates.
    #[error("only {got} GCP(s) have both a cloud pick and world coordinates ({names}); a similarity needs >= 3")]
    TooFewGcps {
        /// GCPs with both.
        got: usize,
        /// Their names.
        names: String,
    },
    /// The similarity cannot be fitted.
    #[error("the GCPs cannot determine a similarity: {0}")]
    Fit(#[from] FitError),
}

/// Settings, with the defaults used by `roadtwin georegister`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RegisterOptions {
    /// Inlier threshold on the world residual, metres.
    pub threshold_m: f64,
    /// RANSAC samples (every triple is tried when there are fewer).
    pub iterations: usize,
    /// Seed of the RANSAC samples.
    pub seed: u64,
}

impl Default for RegisterOptions {
    fn default() -> Self {
        RegisterOptions {
            threshold_m: 0.25,
            iterations: 2000,
            seed: 0,
        }
    }
}

/// One GCP's part in the fit.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GcpResidual {
    /// The GCP's name.
    pub name: String,
    /// Its world coordinates (scene CRS).
    pub point_in_world: [f64; 3],
    /// The cloud pick mapped into the world.
    pub predicted_in_world: [f64; 3],
    /// Distance between the two, m.
    pub residual_m: f64,
    /// Whether RANSAC kept it.
    pub inlier: bool,
    /// Error of predicting this GCP from a fit on the other inliers.
    pub leave_one_out_m: Option<f64>,
}

/// The result: the transform (identity when only verified) and the per-GCP figures.
#[derive(Clone, Debug, PartialEq)]
pub struct Registration {
    /// Maps cloud coordinates to the scene CRS.
    pub world_from_cloud: Similarity3,
    /// True when the cloud was already in the scene CRS and only checked against the GCPs.
    pub verified_only: bool,
    /// Per GCP, its residuals.
    pub gcps: Vec<GcpResidual>,
}

impl Registration {
    /// RMS residual over the inliers, metres.
    pub fn rms_m(&self) -> f64 {
        let r: Vec<f64> = self
            .gcps
            .iter()
            .filter(|g| g.inlier)
            .map(|g| g.residual_m)
            .collect();
        (r.iter().map(|x| x * x).sum::<f64>() / r.len().max(1) as f64).sqrt()
    }
}

/// A GCP matched by name: (name, cloud pick, world position).
type Matched = (String, Point3<f64>, Point3<f64>);

/// GCPs that have both a cloud pick and world coordinates, in pick order.
fn pairs(
    picks: &[NamedPoint],
    world: &BTreeMap<String, [f64; 3]>,
) -> Result<Vec<Matched>, RegisterError> {
    let v: Vec<_> = picks
        .iter()
        .filter_map(|p| {
            world
                .get(&p.name)
                .map(|w| (p.name.clone(), Point3::from(p.xyz), Point3::from(*w)))
        })
        .collect();
    if v.len() < 3 {
        return Err(RegisterError::TooFewGcps {
            got: v.len(),
            names: v
                .iter()
                .map(|p| p.0.as_str())
                .collect::<Vec<_>>()
                .join(", "),
        });
    }
    Ok(v)
}

/// Fits `world_from_cloud` from cloud picks and world GCPs (matched by name).
pub fn register(
    picks: &[NamedPoint],
    world: &BTreeMap<String, [f64; 3]>,
    opts: &RegisterOptions,
) -> Result<Registration, RegisterError> {
    let p = pairs(picks, world)?;
    let src: Vec<_> = p.iter().map(|x| x.1).collect();
    let dst: Vec<_> = p.iter().map(|x| x.2).collect();
    let fit = fit_robust(
        &src,
        &dst,
        &RobustOptions {
            threshold_m: opts.threshold_m,
            iterations: opts.iterations,
            seed: opts.seed,
        },
    )?;
    let loo = leave_one_out(&src, &dst, &fit.inliers);
    let gcps = p
        .iter()
        .enumerate()
        .map(|(i, (name, s, d))| {
            let q = fit.transform.transform_point(s);
            GcpResidual {
                name: name.clone(),
                point_in_world: [d.x, d.y, d.z],
                predicted_in_world: [q.x, q.y, q.z],
                residual_m: fit.residuals_m[i],
                inlier: fit.inliers[i],
                leave_one_out_m: loo[i],
            }
        })
        .collect();
    Ok(Registration {
        world_from_cloud: fit.transform,
        verified_only: false,
        gcps,
    })
}

/// Checks a cloud that is already in the scene CRS: picks against world GCPs, no transform.
/// GCPs off by more than the threshold are flagged as outliers.
pub fn verify(
    picks: &[NamedPoint],
    world: &BTreeMap<String, [f64; 3]>,
    opts: &RegisterOptions,
) -> Result<Registration, RegisterError> {
    let p = pairs(picks, world)?;
    let gcps = p
        .iter()
        .map(|(name, s, d)| {
            let r = (s - d).norm();
            GcpResidual {
                name: name.clone(),
                point_in_world: [d.x, d.y, d.z],
                predicted_in_world: [s.x, s.y, s.z],
                residual_m: r,
                inlier: r < opts.threshold_m,
                leave_one_out_m: None,
            }
        })
        .collect();
    Ok(Registration {
        world_from_cloud: Similarity3::identity(),
        verified_only: true,
        gcps,
    })
}
