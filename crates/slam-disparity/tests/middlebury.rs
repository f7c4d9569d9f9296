//! Accuracy regression bounds on the shared Middlebury pairs (thresholds a little below measured values).
#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic on broken fixtures

mod common;

use slam_disparity::{Matcher, MatcherParams, evaluate, load_scaled_disparity};

fn score(
    name: &str,
    left: &str,
    gt: &str,
    scale: f32,
    num_disparities: u32,
) -> Option<slam_disparity::DisparityMetrics> {
    let dir = common::data_dir()?.join("middlebury").join(name);
    let l = slam_camera::image_io::load_frame_image(&dir.join(left)).unwrap();
    let r = slam_camera::image_io::load_frame_image(&dir.join(left.replace("left", "right"))).unwrap();
    let truth = load_scaled_disparity(&dir.join(gt), scale).unwrap();
    let params = MatcherParams { num_disparities, ..MatcherParams::default() };
    let disp = Matcher::new(params).unwrap().compute(&l, &r).unwrap();
    let m = evaluate(&disp, &truth, None).unwrap();
    eprintln!("{name}: {m:?}");
    Some(m)
}

#[test]
fn tsukuba_accuracy() {
    let Some(m) = score("tsukuba", "left.ppm", "disp_left.pgm", 16.0, 16) else { return };
    assert!(m.bad_2 < 3.45 && m.density > 87.5 && m.bad_2_all < 15.2, "{m:?}");
}

#[test]
fn cones_accuracy() {
    let Some(m) = score("cones", "left.png", "disp_left.png", 4.0, 64) else { return };
    assert!(m.bad_2 < 3.3 && m.density > 72.8 && m.bad_2_all < 29.4, "{m:?}");
}

#[test]
fn teddy_accuracy() {
    let Some(m) = score("teddy", "left.png", "disp_left.png", 4.0, 64) else { return };
    assert!(m.bad_2 < 6.15 && m.density > 68.5 && m.bad_2_all < 35.5, "{m:?}");
}

#[test]
fn strided_output_keeps_accuracy_on_its_grid() {
    let Some(dir) = common::data_dir() else { return };
    let dir = dir.join("middlebury").join("cones");
    let l = slam_camera::image_io::load_frame_image(&dir.join("left.png")).unwrap();
    let r = slam_camera::image_io::load_frame_image(&dir.join("right.png")).unwrap();
    let truth = load_scaled_disparity(&dir.join("disp_left.png"), 4.0).unwrap();
    let width = l.width() as usize;
    let params = MatcherParams { num_disparities: 64, ..MatcherParams::default() };
    let full = Matcher::new(params).unwrap().compute(&l, &r).unwrap();
    for step in [2usize, 3] {
        // Score both on the strided grid only: ground truth elsewhere is marked unknown.
        let on_grid: Vec<f32> = truth
            .iter()
            .enumerate()
            .map(
                |(i, &t)| {
                    if (i % width).is_multiple_of(step) && (i / width).is_multiple_of(step) { t } else { f32::NAN }
                },
            )
            .collect();
        let strided = MatcherParams { output_step: step as u32, ..params };
        let disp = Matcher::new(strided).unwrap().compute(&l, &r).unwrap();
        let (a, b) = (evaluate(&full, &on_grid, None).unwrap(), evaluate(&disp, &on_grid, None).unwrap());
        eprintln!("step {step}: full {a:?}\n        strided {b:?}");
        assert!(
            b.bad_2 < a.bad_2 + 1.0 && b.density > a.density - 3.0 && b.bad_2_all < a.bad_2_all + 2.5,
            "{a:?} vs {b:?}"
        );
    }
}
