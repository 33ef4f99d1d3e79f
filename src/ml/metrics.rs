//! The paper's metrics (§3.4.4): MAE, RMSE, NRMSE = RMSE / (max − min of the truth), R², and the
//! average percentage relative error over samples whose truth is not 0 (Table 4).

// Numeric loops over parallel arrays read better indexed.
#![allow(clippy::needless_range_loop)]

use crate::math::det::DetMath;
use serde::Serialize;

#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Metrics {
    pub n: usize,
    pub mae: f64,
    pub rmse: f64,
    pub nrmse: f64,
    pub r2: f64,
    /// Percent; NaN when every truth is 0.
    pub rel_error_pct: f64,
}

/// Metrics of `pred` against `truth`. `wrap_deg` (headings in degrees) wraps differences to
/// [-180, 180), and R²'s spread of the truth too (about the circular mean), so that both halves
/// of R² measure angles the same way; NRMSE stays RMSE over the truth's range as the paper has it.
pub fn metrics(truth: &[f64], pred: &[f64], wrap_deg: bool) -> Metrics {
    let n = truth.len().min(pred.len());
    let err = |i: usize| {
        let e = pred[i] - truth[i];
        if wrap_deg {
            (e + 180.0).rem_euclid(360.0) - 180.0
        } else {
            e
        }
    };
    let mean = if wrap_deg {
        // The circular mean: R²'s spread of the truth measured the way its errors are, wrapped.
        let (sin, cos) = truth.iter().take(n).fold((0.0, 0.0), |(s, c), t| {
            let r = t.to_radians();
            (s + r.det_sin(), c + r.det_cos())
        });
        sin.det_atan2(cos).to_degrees()
    } else {
        truth.iter().take(n).sum::<f64>() / n.max(1) as f64
    };
    let spread = |t: f64| {
        if wrap_deg {
            (t - mean + 180.0).rem_euclid(360.0) - 180.0
        } else {
            t - mean
        }
    };
    let (mut abs, mut sq, mut tot, mut rel, mut rel_n) = (0.0, 0.0, 0.0, 0.0, 0usize);
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for i in 0..n {
        let e = err(i);
        abs += e.abs();
        sq += e * e;
        tot += spread(truth[i]).powi(2);
        lo = lo.min(truth[i]);
        hi = hi.max(truth[i]);
        if truth[i] != 0.0 {
            rel += (e / truth[i]).abs();
            rel_n += 1;
        }
    }
    let nf = n.max(1) as f64;
    let rmse = (sq / nf).sqrt();
    Metrics {
        n,
        mae: abs / nf,
        rmse,
        nrmse: if hi > lo { rmse / (hi - lo) } else { f64::NAN },
        r2: if tot > 0.0 { 1.0 - sq / tot } else { f64::NAN },
        rel_error_pct: if rel_n > 0 {
            100.0 * rel / rel_n as f64
        } else {
            f64::NAN
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn metrics_of_a_known_case() {
        let m = metrics(&[1.0, 2.0, 3.0, 0.0], &[1.5, 2.0, 2.0, 0.5], false);
        assert!((m.mae - 0.5).abs() < 1e-12);
        assert!((m.rmse - (1.5f64 / 4.0).sqrt()).abs() < 1e-12);
        assert!((m.nrmse - m.rmse / 3.0).abs() < 1e-12);
        assert!((m.r2 - (1.0 - 1.5 / 5.0)).abs() < 1e-12);
        assert!((m.rel_error_pct - 100.0 * (0.5 + 0.0 + 1.0 / 3.0) / 3.0).abs() < 1e-9);
        let w = metrics(&[359.0], &[1.0], true);
        assert!((w.mae - 2.0).abs() < 1e-9);
    }

    /// Issue #14: headings straddling 0°/360° spread 2° about their circular mean, not 179°;
    /// predictions 2° off each are worse than that mean (R² < 0), not almost perfect.
    #[test]
    fn wrapped_r2_measures_the_spread_of_headings_wrapped_too() {
        let w = metrics(&[359.0, 1.0], &[1.0, 359.0], true);
        assert!((w.mae - 2.0).abs() < 1e-9);
        assert!((w.r2 - (1.0 - 8.0 / 2.0)).abs() < 1e-9, "R² {}", w.r2);
        // Away from the wrap both agree (the circular mean is about the arithmetic one).
        let a = metrics(&[10.0, 20.0, 40.0], &[12.0, 19.0, 41.0], true);
        let b = metrics(&[10.0, 20.0, 40.0], &[12.0, 19.0, 41.0], false);
        assert!((a.r2 - b.r2).abs() < 1e-3, "{} vs {}", a.r2, b.r2);
    }
}
