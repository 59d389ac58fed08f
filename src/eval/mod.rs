//! Evaluation of the twin against ground truth (the simulator's, or a UAV's): tracking metrics
//! (`mot`, `hota`) and paired-sample statistics for speeds (Chen et al. 2023's RMSE, MAE, Pearson r).

pub mod hota;
pub mod mot;
pub mod plots;
pub mod report;
pub mod truth;
pub mod twin;
pub mod uav;

/// Paired-sample agreement of estimates with the truth.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct Agreement {
    /// Number of pairs.
    pub n: usize,
    /// Root mean square of estimate - truth.
    pub rmse: f64,
    /// Mean absolute difference.
    pub mae: f64,
    /// Mean of estimate - truth.
    pub bias: f64,
    /// Pearson's correlation coefficient (NaN with fewer than two samples or no spread).
    pub pearson_r: f64,
}

/// RMSE, MAE, bias and Pearson r of `(estimate, truth)` pairs.
pub fn agreement(pairs: &[(f64, f64)]) -> Agreement {
    let n = pairs.len();
    if n == 0 {
        return Agreement {
            pearson_r: f64::NAN,
            rmse: f64::NAN,
            mae: f64::NAN,
            bias: f64::NAN,
            n,
        };
    }
    let nf = n as f64;
    let rmse = (pairs.iter().map(|(e, t)| (e - t).powi(2)).sum::<f64>() / nf).sqrt();
    let mae = pairs.iter().map(|(e, t)| (e - t).abs()).sum::<f64>() / nf;
    let bias = pairs.iter().map(|(e, t)| e - t).sum::<f64>() / nf;
    let me = pairs.iter().map(|p| p.0).sum::<f64>() / nf;
    let mt = pairs.iter().map(|p| p.1).sum::<f64>() / nf;
    let (mut se, mut st, mut set) = (0.0, 0.0, 0.0);
    for (e, t) in pairs {
        se += (e - me).powi(2);
        st += (t - mt).powi(2);
        set += (e - me) * (t - mt);
    }
    let pearson_r = if n >= 2 && se > 0.0 && st > 0.0 {
        set / (se * st).sqrt()
    } else {
        f64::NAN
    };
    Agreement {
        n,
        rmse,
        mae,
        bias,
        pearson_r,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn agreement_of_an_offset_and_a_scale() {
        let pairs: Vec<(f64, f64)> = (0..10).map(|k| (k as f64 * 2.0 + 1.0, k as f64)).collect();
        let a = agreement(&pairs);
        assert!((a.pearson_r - 1.0).abs() < 1e-12);
        // e - t = k + 1: mean 5.5, rms sqrt(mean((k+1)^2)) = sqrt(38.5).
        assert!((a.bias - 5.5).abs() < 1e-12 && (a.mae - 5.5).abs() < 1e-12);
        assert!((a.rmse - 38.5f64.sqrt()).abs() < 1e-12);
        assert!(agreement(&[(1.0, 1.0)]).pearson_r.is_nan());
    }
}
