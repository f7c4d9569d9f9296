//! The matcher recovers the exact disparity of a rendered synthetic scene where it is textured and visible.
#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic on broken fixtures

use slam_disparity::{Matcher, MatcherParams, evaluate};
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
