//! Recovery of known disparities on synthetic pairs.
#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic on broken fixtures

mod common;

use image::GrayImage;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use slam_disparity::{Matcher, MatcherParams, Subpixel};

#[test]
fn constant_integer_shift_is_exact() {
    let (w, h) = (200u32, 120u32);
    for d in [0u32, 7, 23] {
        let tex = common::random_image(w + d, h, u64::from(d));
        // R(x) = T(x + d), L(x) = T(x)  =>  R(x - d) = L(x).
        let left = GrayImage::from_fn(w, h, |x, y| *tex.get_pixel(x, y));
        let right = GrayImage::from_fn(w, h, |x, y| *tex.get_pixel(x + d, y));
        let params = MatcherParams { num_disparities: 32, subpixel: Subpixel::None, ..MatcherParams::default() };
        let disp = Matcher::new(params).unwrap().compute(&left, &right).unwrap();
        let valid: Vec<f32> = disp.data_px.iter().copied().filter(|v| v.is_finite()).collect();
        let exact = valid.iter().filter(|&&v| v == d as f32).count();
        // With refinement the winner stays within half a pixel.
        let refined = Matcher::new(MatcherParams { subpixel: Subpixel::Equiangular, ..params })
            .unwrap()
            .compute(&left, &right)
            .unwrap();
        let near = refined.data_px.iter().filter(|v| (**v - d as f32).abs() <= 0.5).count();
        assert!(near as f64 > 0.99 * valid.len() as f64, "d={d}: {near} refined within 0.5 px");
        // Interior columns with the full range: x in [4 + 31, 200 - 4), rows [4, 116).
        let interior = (200 - 4 - 35) * (120 - 8);
        assert!(valid.len() as f64 > 0.95 * interior as f64, "d={d}: only {} valid", valid.len());
        assert!(exact as f64 > 0.99 * valid.len() as f64, "d={d}: {exact} of {} exact", valid.len());
    }
}

/// Smooth random texture: a sum of sinusoids in (u, y).
struct Texture(Vec<(f32, f32, f32, f32)>);

impl Texture {
    fn new(seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        Self(
            (0..24)
                .map(|_| {
                    (
                        rng.random_range(0.15..1.3),
                        rng.random_range(-0.8..0.8),
                        rng.random_range(0.0..6.3),
                        rng.random_range(4.0..10.0),
                    )
                })
                .collect(),
        )
    }
    fn at(&self, u: f32, y: f32) -> u8 {
        let v: f32 = self.0.iter().map(|&(fu, fy, ph, a)| a * (fu * u + fy * y + ph).sin()).sum();
        (128.0 + v).clamp(0.0, 255.0).round() as u8
    }
}

#[test]
fn slanted_plane_subpixel_error_is_small() {
    let (w, h) = (240u32, 140u32);
    let tex = Texture::new(11);
    // Left disparity d(x, y) = d0 + sx x + sy y; right pixel xr = x - d(x, y).
    let (d0, sx, sy) = (6.3f32, 0.04f32, 0.02f32);
    let gt = |x: f32, y: f32| d0 + sx * x + sy * y;
    let left = GrayImage::from_fn(w, h, |x, y| image::Luma([tex.at(x as f32, y as f32)]));
    let right = GrayImage::from_fn(w, h, |xr, y| {
        let x = (xr as f32 + d0 + sy * y as f32) / (1.0 - sx);
        image::Luma([tex.at(x, y as f32)])
    });
    for (mode, limit) in [(Subpixel::Equiangular, 0.1), (Subpixel::Parabola, 0.1)] {
        let params = MatcherParams { num_disparities: 32, subpixel: mode, ..MatcherParams::default() };
        let disp = Matcher::new(params).unwrap().compute(&left, &right).unwrap();
        let (mut sum, mut n) = (0f64, 0usize);
        for y in 0..h {
            for x in 0..w {
                if let Some(d) = disp.get(x, y) {
                    sum += f64::from((d - gt(x as f32, y as f32)).abs());
                    n += 1;
                }
            }
        }
        let mean = sum / n as f64;
        eprintln!("{mode:?}: mean subpixel error {mean:.4} px over {n} px");
        assert!(n > 10_000, "{mode:?}: only {n} valid pixels");
        assert!(mean < limit, "{mode:?}: mean error {mean} px");
        // Integer disparities alone are off by ~0.25 px on average: refinement must beat that clearly.
        let int =
            Matcher::new(MatcherParams { subpixel: Subpixel::None, ..params }).unwrap().compute(&left, &right).unwrap();
        let int_err: f64 = (0..h)
            .flat_map(|y| (0..w).map(move |x| (x, y)))
            .filter_map(|(x, y)| int.get(x, y).map(|d| f64::from((d - gt(x as f32, y as f32)).abs())))
            .sum::<f64>()
            / int.data_px.iter().filter(|v| v.is_finite()).count() as f64;
        assert!(mean < 0.6 * int_err, "{mode:?}: {mean} vs integer {int_err}");
    }
}
