//! `overview.png`: a top-down picture of the map with the trajectories drawn over it.

use std::path::Path;

use anyhow::Context;
use image::{Rgb, RgbImage};
use slam_camera::Pose;
use slam_cloud::PointCloud;

/// Longest side of the picture, pixels.
const MAX_SIDE_PX: f64 = 1200.0;
const BACKGROUND: Rgb<u8> = Rgb([255, 255, 255]);
const ESTIMATE: Rgb<u8> = Rgb([220, 30, 30]);
const GROUND_TRUTH: Rgb<u8> = Rgb([20, 160, 40]);

/// Draws the map points whose world y lies in `band_y_m` (y is down: the obstacles between
/// floor and ceiling), in their colours, darkened, seen from above — world x to the right,
/// world z up the picture — with the estimated trajectory in red, the ground truth in green and
/// a 1-2-5 scale bar.
pub fn write_overview(
    path: &Path,
    map: &PointCloud,
    band_y_m: (f32, f32),
    estimate: &[Pose],
    ground_truth: Option<&[Pose]>,
) -> anyhow::Result<()> {
    let keep: Vec<usize> =
        (0..map.len()).filter(|&i| (band_y_m.0..=band_y_m.1).contains(&map.positions[i].y)).collect();
    let map = &map.select(&keep)?;
    let xz = |p: &Pose| (p.translation.vector.x, p.translation.vector.z);
    let mut pts: Vec<(f64, f64)> = estimate.iter().map(xz).collect();
    pts.extend(ground_truth.unwrap_or(&[]).iter().map(xz));
    pts.extend(map.positions.iter().map(|p| (f64::from(p.x), f64::from(p.z))));
    let (mut lo_x, mut hi_x, mut lo_z, mut hi_z) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for &(x, z) in pts.iter().filter(|(x, z)| x.is_finite() && z.is_finite()) {
        (lo_x, hi_x, lo_z, hi_z) = (lo_x.min(x), hi_x.max(x), lo_z.min(z), hi_z.max(z));
    }
    if lo_x > hi_x {
        (lo_x, hi_x, lo_z, hi_z) = (-1.0, 1.0, -1.0, 1.0);
    }
    let margin = 0.05 * (hi_x - lo_x).max(hi_z - lo_z).max(1.0);
    let (lo_x, hi_x, lo_z, hi_z) = (lo_x - margin, hi_x + margin, lo_z - margin, hi_z + margin);
    let scale = MAX_SIDE_PX / (hi_x - lo_x).max(hi_z - lo_z);
    let (w, h) = (((hi_x - lo_x) * scale).ceil().max(64.0) as u32, ((hi_z - lo_z) * scale).ceil().max(64.0) as u32);
    let to_px = |x: f64, z: f64| ((x - lo_x) * scale, f64::from(h) - 1.0 - (z - lo_z) * scale);
    let mut img = RgbImage::from_pixel(w, h, BACKGROUND);
    let colours = map.colors.as_deref();
    for (i, p) in map.positions.iter().enumerate() {
        let (u, v) = to_px(f64::from(p.x), f64::from(p.z));
        let c = colours.and_then(|c| c.get(i)).copied().unwrap_or([90, 90, 90]);
        let dark = Rgb([c[0] / 3 * 2, c[1] / 3 * 2, c[2] / 3 * 2]);
        for (du, dv) in [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 1.0)] {
            put(&mut img, u + du, v + dv, dark);
        }
    }
    if let Some(gt) = ground_truth {
        polyline(&mut img, &gt.iter().map(|p| to_px(xz(p).0, xz(p).1)).collect::<Vec<_>>(), GROUND_TRUTH);
    }
    polyline(&mut img, &estimate.iter().map(|p| to_px(xz(p).0, xz(p).1)).collect::<Vec<_>>(), ESTIMATE);
    // Scale bar: the largest 1-2-5 length under a fifth of the width, bottom left.
    let target_m = (hi_x - lo_x) / 5.0;
    let exp = 10f64.powf(target_m.log10().floor());
    let bar_m = [5.0, 2.0, 1.0].iter().map(|m| m * exp).find(|&m| m <= target_m).unwrap_or(exp);
    let y = f64::from(h) - 12.0;
    for k in 0..3 {
        let yy = y + f64::from(k);
        polyline(&mut img, &[(10.0, yy), (10.0 + bar_m * scale, yy)], Rgb([0, 0, 0]));
    }
    img.save(path).with_context(|| format!("writing {}", path.display()))
}

fn put(img: &mut RgbImage, u: f64, v: f64, c: Rgb<u8>) {
    if u >= 0.0 && v >= 0.0 && (u as u32) < img.width() && (v as u32) < img.height() {
        img.put_pixel(u as u32, v as u32, c);
    }
}

/// Draws a 2-pixel-wide polyline.
fn polyline(img: &mut RgbImage, pts: &[(f64, f64)], c: Rgb<u8>) {
    for w in pts.windows(2) {
        let ((x0, y0), (x1, y1)) = (w[0], w[1]);
        let steps = (x1 - x0).abs().max((y1 - y0).abs()).ceil().max(1.0) as usize;
        for s in 0..=steps {
            let t = s as f64 / steps as f64;
            let (x, y) = (x0 + t * (x1 - x0), y0 + t * (y1 - y0));
            for (dx, dy) in [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 1.0)] {
                put(img, x + dx, y + dy, c);
            }
        }
    }
}
