//! Bad input gives typed errors, never a panic.
#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic on broken fixtures

use image::GrayImage;
use slam_disparity::{Error, GrayView, Matcher, MatcherParams, Prefilter, SpeckleFilter};

#[test]
fn invalid_parameters_are_rejected() {
    let base = MatcherParams::default();
    let cases = [
        MatcherParams { window_size: 8, ..base },
        MatcherParams { window_size: 1, ..base },
        MatcherParams { window_size: 33, ..base },
        MatcherParams { num_disparities: 0, ..base },
        MatcherParams { uniqueness_ratio: 100, ..base },
        MatcherParams { output_step: 0, ..base },
        MatcherParams { output_step: 17, ..base },
        MatcherParams { prefilter: Prefilter::XSobel { cap: 0 }, ..base },
        MatcherParams { prefilter: Prefilter::NormalizedResponse { cap: 64 }, ..base },
        MatcherParams { lr_check_px: Some(f32::NAN), ..base },
        MatcherParams { lr_check_px: Some(-1.0), ..base },
        MatcherParams { speckle: Some(SpeckleFilter { max_size: 10, max_diff_px: f32::INFINITY }), ..base },
    ];
    for p in cases {
        assert!(matches!(Matcher::new(p), Err(Error::InvalidParameter { .. })), "{p:?} accepted");
    }
    assert!(Matcher::new(base).is_ok());
}

#[test]
fn bad_images_are_rejected() {
    let mut m = Matcher::new(MatcherParams::default()).unwrap();
    let a = GrayImage::new(100, 50);
    let b = GrayImage::new(101, 50);
    assert!(matches!(m.compute(&a, &b), Err(Error::SizeMismatch { .. })));
    let e = GrayImage::new(0, 0);
    assert!(matches!(m.compute(&e, &e), Err(Error::EmptyImage { .. })));
    // 64 disparities + window 9 need > 72 columns.
    let narrow = GrayImage::new(70, 50);
    assert!(matches!(m.compute(&narrow, &narrow), Err(Error::RangeTooWide { .. })));
    let flat = GrayImage::new(200, 7);
    assert!(matches!(m.compute(&flat, &flat), Err(Error::RangeTooWide { .. })), "window taller than image");
    let data = vec![0u8; 10];
    assert!(matches!(GrayView::new(&data, 4, 3, 4), Err(Error::BadView { .. })));
    assert!(matches!(GrayView::new(&data, 4, 2, 3), Err(Error::BadView { .. })), "stride < width");
    // A view that lies about its size is caught at compute time too.
    let liar = GrayView { data: &data, width: 100, height: 50, stride: 100 };
    assert!(matches!(m.compute(&liar, &liar), Err(Error::BadView { .. })));
}

#[test]
fn inputs_of_every_kind_agree() {
    let g = GrayImage::from_fn(120, 40, |x, y| image::Luma([((x * 37 + y * 11) % 251) as u8]));
    let rgb = image::RgbImage::from_fn(120, 40, |x, y| {
        let v = g.get_pixel(x, y).0[0];
        image::Rgb([v, v, v])
    });
    let mut m = Matcher::new(MatcherParams { num_disparities: 16, ..MatcherParams::default() }).unwrap();
    let from_gray = m.compute(&g, &g).unwrap();
    let from_rgb = m.compute(&rgb, &rgb).unwrap();
    let frame = slam_camera::FrameImage::Gray(g.clone());
    let from_frame = m.compute(&frame, &frame).unwrap();
    // A view with a padded stride.
    let mut padded = vec![0u8; 128 * 40];
    for y in 0..40 {
        padded[y * 128..y * 128 + 120].copy_from_slice(&g.as_raw()[y * 120..(y + 1) * 120]);
    }
    let v = GrayView::new(&padded, 120, 40, 128).unwrap();
    let from_view = m.compute(&v, &v).unwrap();
    let bits = |d: &slam_disparity::DisparityImage| d.data_px.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&from_gray), bits(&from_rgb), "grey replicated to RGB has the same luma");
    assert_eq!(bits(&from_gray), bits(&from_frame));
    assert_eq!(bits(&from_gray), bits(&from_view));
}
