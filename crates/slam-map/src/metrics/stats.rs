//! Summary statistics of a list of non-negative errors.

use serde::Serialize;

/// RMSE, mean, median and maximum of a set of errors (all 0 with `count == 0`).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct ErrorStats {
    /// Root mean square.
    pub rmse: f64,
    /// Arithmetic mean.
    pub mean: f64,
    /// Median (mean of the two middle values for an even count).
    pub median: f64,
    /// Maximum.
    pub max: f64,
    /// Number of errors summarised.
    pub count: usize,
}

impl ErrorStats {
    /// Summarises `errors` (sorted in place for the median). NaNs sort last.
    pub fn from_errors(errors: &mut [f64]) -> Self {
        let count = errors.len();
        if count == 0 {
            return Self::default();
        }
        let n = count as f64;
        let sum: f64 = errors.iter().sum();
        let sum_sq: f64 = errors.iter().map(|e| e * e).sum();
        errors.sort_by(|a, b| a.total_cmp(b));
        let median = if count % 2 == 1 { errors[count / 2] } else { 0.5 * (errors[count / 2 - 1] + errors[count / 2]) };
        let max = errors.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        Self { rmse: (sum_sq / n).sqrt(), mean: sum / n, median, max, count }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hand_computed() {
        let s = ErrorStats::from_errors(&mut [3.0, 1.0, 4.0, 0.0]);
        assert_eq!(s.count, 4);
        assert!((s.mean - 2.0).abs() < 1e-15);
        assert!((s.rmse - (26.0f64 / 4.0).sqrt()).abs() < 1e-15);
        assert!((s.median - 2.0).abs() < 1e-15);
        assert_eq!(s.max, 4.0);
        assert_eq!(ErrorStats::from_errors(&mut [5.0, 1.0, 2.0]).median, 2.0);
        assert_eq!(ErrorStats::from_errors(&mut []), ErrorStats::default());
    }
}
