//! The paper's accuracy check of the registered cloud (Lu & Dai 2023, Table 3): for checking
//! points measured in the cloud and surveyed in the world, each point's average relative
//! distance error to the others,
//!
//! ```text
//!   e_i = 1/(n-1) sum_{j != i} | |P_i - P_j| - |Q_i - Q_j| | / |Q_i - Q_j|
//! ```
//!
//! with P the registered cloud positions and Q the surveyed ones, and the overall figure the mean
//! of e_i. The paper reached 0.25% overall.

use nalgebra::Point3;

/// One checking point's figure.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CheckPointError {
    /// The checking point's name.
    pub name: String,
    /// Average relative distance error to the other checking points (0.01 = 1%).
    pub mean_relative_error: f64,
}

/// Per-point errors and the overall mean; `None` with fewer than 2 points.
pub fn relative_distance_errors(
    points: &[(String, Point3<f64>, Point3<f64>)],
) -> Option<(Vec<CheckPointError>, f64)> {
    let n = points.len();
    if n < 2 {
        return None;
    }
    let per: Vec<CheckPointError> = (0..n)
        .map(|i| {
            let s: f64 = (0..n)
                .filter(|&j| j != i)
                .map(|j| {
                    let d_est = (points[i].1 - points[j].1).norm();
                    let d_true = (points[i].2 - points[j].2).norm();
                    (d_est - d_true).abs() / d_true.max(1e-9)
                })
                .sum();
            CheckPointError {
                name: points[i].0.clone(),
                mean_relative_error: s / (n - 1) as f64,
            }
        })
        .collect();
    let overall = per.iter().map(|e| e.mean_relative_error).sum::<f64>() / n as f64;
    Some((per, overall))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_scaled_cloud_has_the_scale_error_everywhere() {
        let q = [
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(10.0, 0.0, 0.0),
            Point3::new(0.0, 20.0, 1.0),
        ];
        let pts: Vec<_> = q
            .iter()
            .enumerate()
            .map(|(i, q)| (format!("c{i}"), Point3::from(q.coords * 1.01), *q))
            .collect();
        let (per, overall) = relative_distance_errors(&pts).unwrap();
        assert!((overall - 0.01).abs() < 1e-12);
        assert!(per
            .iter()
            .all(|e| (e.mean_relative_error - 0.01).abs() < 1e-12));
        assert!(relative_distance_errors(&pts[..1]).is_none());
    }
}
