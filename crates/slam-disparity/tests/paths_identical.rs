//! Every SIMD path gives bit-identical results to the scalar reference, and bands do not change results.
#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic on broken fixtures

mod common;

use image::GrayImage;
use slam_disparity::{DisparityImage, Matcher, MatcherParams, Prefilter, SimdPath, SpeckleFilter, Subpixel};

fn bits(d: &DisparityImage) -> Vec<u32> {
    d.data_px.iter().map(|v| v.to_bits()).collect()
}

fn check_all_paths(params: MatcherParams, left: &GrayImage, right: &GrayImage) {
    // The cost and right-view outputs are compared too.
    let params = MatcherParams { keep_cost: true, keep_right_view: true, ..params };
    let mut reference = Matcher::new(params).unwrap().with_path(SimdPath::Scalar);
    let want = reference.compute(left, right).unwrap();
    assert!(want.density() > 0.05, "test scene must produce matches, got {}", want.density());
    for path in SimdPath::available() {
        let mut m = Matcher::new(params).unwrap().with_path(path);
        let got = m.compute(left, right).unwrap();
        assert_eq!(bits(&got), bits(&want), "{path:?} differs from scalar for {params:?}");
        assert_eq!(m.last_cost(), reference.last_cost(), "{path:?} costs differ");
        assert_eq!(bits(&m.last_right_disparity()), bits(&reference.last_right_disparity()));
    }
}

/// A random image and a copy shifted by `d` with some noise, so costs have ties and near-ties.
fn shifted_pair(w: u32, h: u32, d: u32, seed: u64) -> (GrayImage, GrayImage) {
    let left = common::random_image(w, h, seed);
    let noise = common::random_image(w, h, seed + 1);
    let right = GrayImage::from_fn(w, h, |x, y| {
        let src = (x + d).min(w - 1);
        let v = left.get_pixel(src, y).0[0] / 4 * 4 + noise.get_pixel(x, y).0[0] % 3;
        image::Luma([v])
    });
    // Quantising the left too creates exact cost ties.
    let left = GrayImage::from_fn(w, h, |x, y| image::Luma([left.get_pixel(x, y).0[0] / 4 * 4]));
    (left, right)
}

#[test]
fn random_images_every_path_matches_scalar() {
    let (l, r) = shifted_pair(97, 61, 5, 7);
    let full = MatcherParams { num_disparities: 20, window_size: 7, min_disparity: -3, ..MatcherParams::default() };
    check_all_paths(full, &l, &r);
    check_all_paths(MatcherParams::raw(5, 16), &l, &r);
    check_all_paths(MatcherParams { num_disparities: 33, subpixel: Subpixel::Parabola, ..full }, &l, &r);
    check_all_paths(MatcherParams { prefilter: Prefilter::NormalizedResponse { cap: 40 }, ..full }, &l, &r);
    // 255 * 15^2 fits u16 sums; 255 * 17^2 does not: the u32 kernel runs and must agree too.
    check_all_paths(MatcherParams::raw(15, 24), &l, &r);
    let wide = MatcherParams::raw(17, 24);
    assert!(!Matcher::new(wide).unwrap().uses_u16_costs());
    check_all_paths(wide, &l, &r);
    check_all_paths(MatcherParams { uniqueness_ratio: 5, ..MatcherParams::raw(9, 1) }, &l, &r);
    for step in [2, 3] {
        check_all_paths(MatcherParams { output_step: step, ..full }, &l, &r);
        check_all_paths(MatcherParams { output_step: step, ..MatcherParams::raw(5, 16) }, &l, &r);
    }
}

#[test]
fn strided_output_is_the_full_output_at_the_computed_pixels() {
    let (l, r) = shifted_pair(131, 77, 6, 11);
    // Without the left-right check and speckle filter every computed pixel is decided by its own
    // window alone, so striding must not change it.
    let params = MatcherParams {
        num_disparities: 24,
        min_disparity: -2,
        lr_check_px: None,
        speckle: None,
        ..MatcherParams::default()
    };
    let full = Matcher::new(params).unwrap().compute(&l, &r).unwrap();
    for step in [2u32, 3, 4] {
        let strided = Matcher::new(MatcherParams { output_step: step, ..params }).unwrap().compute(&l, &r).unwrap();
        let (mut computed, mut valid) = (0, 0);
        for (i, (&a, &b)) in full.data_px.iter().zip(&strided.data_px).enumerate() {
            let (x, y) = (i % 131, i / 131);
            if x % step as usize == 0 && y % step as usize == 0 {
                computed += 1;
                assert_eq!(a.to_bits(), b.to_bits(), "step {step} pixel ({x}, {y})");
                valid += usize::from(b.is_finite());
            } else {
                assert!(b.is_nan(), "step {step}: pixel ({x}, {y}) off the grid must be invalid");
            }
        }
        assert!(computed > 0 && valid * 2 > computed, "step {step}: {valid} of {computed} computed pixels valid");
    }
}

#[test]
fn every_disparity_group_count_matches_scalar() {
    // The AVX2 winner search keeps 1..=16 groups of 16 window sums in a fixed array (one code path
    // per count) and more in memory: every count, padded or not, must agree with the scalar path.
    let (l, r) = shifted_pair(300, 40, 37, 11);
    for n in [64, 72, 80, 96, 112, 120, 128, 129, 144, 160] {
        let full = MatcherParams { num_disparities: n, window_size: 7, ..MatcherParams::default() };
        check_all_paths(full, &l, &r);
        check_all_paths(MatcherParams::raw(9, n), &l, &r);
    }
    // Beyond 16 groups the sums live in the scratch lanes.
    let (l, r) = shifted_pair(400, 40, 37, 13);
    for n in [272, 288] {
        check_all_paths(MatcherParams { num_disparities: n, window_size: 7, ..MatcherParams::default() }, &l, &r);
        check_all_paths(MatcherParams::raw(9, n), &l, &r);
    }
}

#[test]
fn real_images_every_path_matches_scalar() {
    let Some(dir) = common::data_dir() else { return };
    let t = dir.join("middlebury/tsukuba");
    let l = image::open(t.join("left.ppm")).unwrap().to_luma8();
    let r = image::open(t.join("right.ppm")).unwrap().to_luma8();
    check_all_paths(MatcherParams { num_disparities: 32, ..MatcherParams::default() }, &l, &r);
    check_all_paths(MatcherParams::raw(11, 48), &l, &r);
}

#[test]
fn bands_do_not_change_results() {
    let (l, r) = shifted_pair(120, 90, 9, 3);
    let params = MatcherParams {
        num_disparities: 24,
        speckle: Some(SpeckleFilter { max_size: 20, max_diff_px: 1.0 }),
        ..MatcherParams::default()
    };
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| Matcher::new(params).unwrap().compute(&l, &r).unwrap())
    };
    let one = run(1);
    for threads in [2, 3, 7] {
        assert_eq!(bits(&run(threads)), bits(&one), "{threads} bands");
    }
}

#[test]
fn reused_matcher_and_output_give_fresh_results() {
    // Outputs are written pixel by pixel, not pre-filled: a matcher and an output buffer reused
    // across sizes and settings must give exactly what fresh ones give.
    let (big_l, big_r) = shifted_pair(150, 70, 7, 5);
    let (small_l, small_r) = shifted_pair(90, 40, 4, 9);
    let full =
        MatcherParams { num_disparities: 24, keep_cost: true, keep_right_view: true, ..MatcherParams::default() };
    let lean = MatcherParams { keep_cost: false, keep_right_view: false, ..full };
    for params in [full, MatcherParams { output_step: 2, ..full }, MatcherParams { lr_check_px: None, ..full }, lean] {
        let mut reused = Matcher::new(params).unwrap();
        let mut out = DisparityImage::new_invalid(0, 0);
        out.data_px = vec![7.0; 150 * 70 + 13];
        for (l, r) in [(&big_l, &big_r), (&small_l, &small_r), (&big_l, &big_r)] {
            reused.compute_into(l, r, &mut out).unwrap();
            let mut fresh = Matcher::new(params).unwrap();
            let want = fresh.compute(l, r).unwrap();
            assert_eq!((out.width, out.height), (want.width, want.height));
            assert_eq!(bits(&out), bits(&want), "{params:?}");
            assert_eq!(reused.last_cost(), fresh.last_cost());
            assert_eq!(bits(&reused.last_right_disparity()), bits(&fresh.last_right_disparity()));
        }
    }
}

#[test]
fn cost_and_right_view_are_kept_only_when_asked_and_change_nothing_else() {
    let (l, r) = shifted_pair(120, 60, 6, 21);
    let lean = MatcherParams { num_disparities: 24, ..MatcherParams::default() };
    assert!(!lean.keep_cost && !lean.keep_right_view, "off by default");
    let kept = MatcherParams { keep_cost: true, keep_right_view: true, ..lean };
    let (mut a, mut b) = (Matcher::new(lean).unwrap(), Matcher::new(kept).unwrap());
    let (da, db) = (a.compute(&l, &r).unwrap(), b.compute(&l, &r).unwrap());
    assert_eq!(bits(&da), bits(&db), "the extra outputs change the disparities");
    assert!(a.last_cost().is_empty());
    let right = a.last_right_disparity();
    assert_eq!((right.width, right.height), (120, 60));
    assert!(right.data_px.iter().all(|v| v.is_nan()));
    // Kept, they hold real values: the costs of valid pixels and a right view about as dense.
    assert_eq!(b.last_cost().len(), 120 * 60);
    let valid_costs = db.data_px.iter().zip(b.last_cost()).filter(|(d, c)| d.is_finite() && **c < u32::MAX).count();
    assert_eq!(valid_costs, db.data_px.iter().filter(|d| d.is_finite()).count());
    assert!(b.last_right_disparity().density() > 0.5 * db.density());
}
