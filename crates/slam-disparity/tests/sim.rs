//! The matcher recovers the exact disparity of a rendered synthetic scene where it is textured and visible.
#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic on broken fixtures

use slam_disparity::{Matcher, MatcherParams, Subpixel, evaluate};
use slam_sim::{Preset, SimConfig};

#[test]
fn lateral_preset_ground_truth_is_recovered() {
    let config = SimConfig { width: 320, height: 240, frames: Some(2), occlusion_mask: true, ..SimConfig::default() };
    let seq = Preset::Lateral.sequence(&config).unwrap();
    let frame = seq.frame(0).unwrap();
    let params = MatcherParams { num_disparities: 32, ..MatcherParams::default() };
    let disp = Matcher::new(params).unwrap().compute(&frame.left, &frame.right).unwrap();
    let occluded = frame.occluded_in_right.clone().unwrap();
    let m = evaluate(&disp, &frame.disparity_px, Some(&occluded)).unwrap();
    eprintln!("sim lateral: {m:?}");
    assert!(m.evaluated_px > 20_000, "{m:?}");
    // Measured: bad-2.0 0.38 %, density 81.8 %, mean error 0.13 px (non-occluded, textured pixels).
    assert!(m.bad_2 < 1.0 && m.density > 78.0 && m.avg_abs_error_px < 0.2, "{m:?}");
}

/// RMS error (px) of the disparities within 0.5 px of the exact ones, and how many those are.
fn inlier_rms(disparity: &[f32], exact: &[f32]) -> (f64, usize) {
    let errors: Vec<f64> = disparity
        .iter()
        .zip(exact)
        .map(|(&d, &e)| f64::from(d - e))
        .filter(|e| e.is_finite() && e.abs() < 0.5)
        .collect();
    ((errors.iter().map(|e| e * e).sum::<f64>() / errors.len().max(1) as f64).sqrt(), errors.len())
}

#[test]
fn intensity_subpixel_fit_scatters_less_than_the_prefiltered_one() {
    // The frontal room seen along its length: floor, ceiling and walls at grazing angles.
    let config = SimConfig { width: 320, height: 240, frames: Some(3), ..SimConfig::default() };
    let seq = Preset::Frontal.sequence(&config).unwrap();
    let frame = seq.frame(2).unwrap();
    let matched = |subpixel| {
        let params = MatcherParams { num_disparities: 32, subpixel, ..MatcherParams::default() };
        Matcher::new(params).unwrap().compute(&frame.left, &frame.right).unwrap()
    };
    let prefiltered = matched(Subpixel::Equiangular);
    let intensity = matched(Subpixel::Intensity);
    // Same pixels valid: the refit only moves values, by at most one pixel.
    for (a, b) in prefiltered.data_px.iter().zip(&intensity.data_px) {
        assert_eq!(a.is_finite(), b.is_finite());
        if a.is_finite() {
            assert!((a - b).abs() <= 1.0, "{a} -> {b}");
        }
    }
    let (rms_prefiltered, n_prefiltered) = inlier_rms(&prefiltered.data_px, &frame.disparity_px);
    let (rms_intensity, n_intensity) = inlier_rms(&intensity.data_px, &frame.disparity_px);
    eprintln!(
        "frontal 320x240: inlier RMS {rms_prefiltered:.4} px ({n_prefiltered}) -> {rms_intensity:.4} px ({n_intensity})"
    );
    assert!(n_intensity as f64 > 0.98 * n_prefiltered as f64);
    // Measured: 0.1145 -> 0.1020 px (11 % less; 640x480 frames: 0.119 -> 0.096 px).
    assert!(rms_intensity < 0.95 * rms_prefiltered, "{rms_prefiltered} -> {rms_intensity}");
}
