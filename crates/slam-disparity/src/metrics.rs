//! Disparity error statistics against ground truth (Middlebury-style bad-pixel rates).

use crate::disparity_image::DisparityImage;
use crate::error::{Error, Result};

/// Error statistics of one disparity image. Percentages are 0..=100.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct DisparityMetrics {
    /// Percent of pixels with valid ground truth AND a valid estimate whose error exceeds 0.5 px.
    pub bad_0_5: f64,
    /// Same, error > 1 px.
    pub bad_1: f64,
    /// Same, error > 2 px.
    pub bad_2: f64,
    /// Same, error > 4 px.
    pub bad_4: f64,
    /// Percent of pixels with valid ground truth that are missing or off by more than 2 px.
    pub bad_2_all: f64,
    /// Percent of pixels with valid ground truth that have an estimate.
    pub density: f64,
    /// Mean absolute error over pixels with valid ground truth and estimate (pixels).
    pub avg_abs_error_px: f64,
    /// Pixels with valid ground truth (and not masked out).
    pub evaluated_px: usize,
}

/// Scores `estimate` against `ground_truth` (row-major, same size; 0 or non-finite = unknown).
/// `occlusion_mask[i] == true` marks an occluded pixel, which is left out of every statistic.
pub fn evaluate(
    estimate: &DisparityImage,
    ground_truth: &[f32],
    occlusion_mask: Option<&[bool]>,
) -> Result<DisparityMetrics> {
    let n = estimate.data_px.len();
    if ground_truth.len() != n {
        return Err(Error::LengthMismatch { what: "ground truth", len: ground_truth.len(), expected: n });
    }
    if let Some(m) = occlusion_mask
        && m.len() != n
    {
        return Err(Error::LengthMismatch { what: "occlusion mask", len: m.len(), expected: n });
    }
    let mut evaluated = 0usize;
    let mut both = 0usize;
    let mut bad = [0usize; 4];
    let mut abs_sum = 0f64;
    for (i, (&e, &g)) in estimate.data_px.iter().zip(ground_truth).enumerate() {
        if !g.is_finite() || g == 0.0 || occlusion_mask.is_some_and(|m| m[i]) {
            continue;
        }
        evaluated += 1;
        if !e.is_finite() {
            continue;
        }
        both += 1;
        let err = f64::from((e - g).abs());
        abs_sum += err;
        for (b, t) in bad.iter_mut().zip([0.5, 1.0, 2.0, 4.0]) {
            if err > t {
                *b += 1;
            }
        }
    }
    let pct = |num: usize, den: usize| if den == 0 { 0.0 } else { 100.0 * num as f64 / den as f64 };
    Ok(DisparityMetrics {
        bad_0_5: pct(bad[0], both),
        bad_1: pct(bad[1], both),
        bad_2: pct(bad[2], both),
        bad_4: pct(bad[3], both),
        bad_2_all: pct(bad[2] + evaluated - both, evaluated),
        density: pct(both, evaluated),
        avg_abs_error_px: if both == 0 { 0.0 } else { abs_sum / both as f64 },
        evaluated_px: evaluated,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hand_computed_rates() {
        let nan = f32::NAN;
        // GT: 6 pixels, one unknown (0) and one non-finite: 4 evaluated.
        let gt = [10.0, 10.0, 10.0, 10.0, 0.0, nan];
        // errors: 0.25, 1.5, missing, 5.0, (unknown), (unknown)
        let est = DisparityImage { width: 3, height: 2, data_px: vec![10.25, 8.5, nan, 15.0, 3.0, 4.0] };
        let m = evaluate(&est, &gt, None).unwrap();
        assert_eq!(m.evaluated_px, 4);
        assert!((m.density - 75.0).abs() < 1e-9);
        // est-only over 3 pixels: >0.5: 2, >1: 2, >2: 1, >4: 1
        assert!((m.bad_0_5 - 200.0 / 3.0).abs() < 1e-9);
        assert!((m.bad_1 - 200.0 / 3.0).abs() < 1e-9);
        assert!((m.bad_2 - 100.0 / 3.0).abs() < 1e-9);
        assert!((m.bad_4 - 100.0 / 3.0).abs() < 1e-9);
        // (1 bad + 1 missing) / 4
        assert!((m.bad_2_all - 50.0).abs() < 1e-9);
        assert!((m.avg_abs_error_px - (0.25 + 1.5 + 5.0) / 3.0).abs() < 1e-9);
        // Masking the 5 px error out.
        let occ = [false, false, false, true, false, false];
        let m = evaluate(&est, &gt, Some(&occ)).unwrap();
        assert_eq!(m.evaluated_px, 3);
        assert!((m.bad_2 - 0.0).abs() < 1e-9);
        assert!((m.bad_2_all - 100.0 / 3.0).abs() < 1e-9);
        assert!(evaluate(&est, &gt[..5], None).is_err());
        assert!(evaluate(&est, &gt, Some(&occ[..2])).is_err());
    }
}
