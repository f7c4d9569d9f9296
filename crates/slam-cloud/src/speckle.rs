//! Disparity-space speckle removal: drop pixels whose disparity disagrees with most of their
//! image neighbours (flying pixels at depth edges, isolated mismatches).

use slam_disparity::DisparityImage;

use crate::error::{Error, Result};
use crate::point_cloud::PointCloud;

/// Settings of the disparity-space speckle test.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpeckleFilter {
    /// Half-size of the square pixel window (1 = 3x3), pixels.
    pub radius_px: u32,
    /// Neighbours within this disparity difference agree with the centre, pixels.
    pub max_diff_px: f32,
    /// Fraction of valid neighbours that must agree, 0..=1 (0.5 = "most").
    pub min_agree_fraction: f32,
}

impl Default for SpeckleFilter {
    fn default() -> Self {
        Self { radius_px: 1, max_diff_px: 1.0, min_agree_fraction: 0.5 }
    }
}

/// One flag per pixel: `true` where the disparity is valid and at least `min_agree_fraction`
/// of its valid window neighbours (and at least one) lie within `max_diff_px`.
/// Usable directly as [`crate::ImageToCloud::mask`].
pub fn speckle_keep_mask(disparity: &DisparityImage, filter: &SpeckleFilter) -> Result<Vec<bool>> {
    let (w, h) = (disparity.width as usize, disparity.height as usize);
    if disparity.data_px.len() != w * h {
        return Err(Error::AttributeLength {
            what: "disparity data".into(),
            expected: w * h,
            found: disparity.data_px.len(),
        });
    }
    if !(filter.max_diff_px >= 0.0 && (0.0..=1.0).contains(&filter.min_agree_fraction)) {
        return Err(Error::invalid(format!(
            "speckle filter needs max_diff_px >= 0 and a fraction in 0..=1, got {filter:?}"
        )));
    }
    let r = filter.radius_px as usize;
    let d = &disparity.data_px;
    let mut keep = vec![false; w * h];
    for y in 0..h {
        let (y0, y1) = (y.saturating_sub(r), (y + r).min(h - 1));
        for x in 0..w {
            let c = d[y * w + x];
            if !c.is_finite() {
                continue;
            }
            let (x0, x1) = (x.saturating_sub(r), (x + r).min(w - 1));
            let (mut valid, mut agree) = (0u32, 0u32);
            for yy in y0..=y1 {
                let row = &d[yy * w + x0..=yy * w + x1];
                for (dx, &n) in row.iter().enumerate() {
                    if yy == y && x0 + dx == x || !n.is_finite() {
                        continue;
                    }
                    valid += 1;
                    agree += u32::from((n - c).abs() <= filter.max_diff_px);
                }
            }
            keep[y * w + x] = agree > 0 && agree as f32 >= filter.min_agree_fraction * valid as f32;
        }
    }
    Ok(keep)
}

/// Drops the points of `cloud` (built from `disparity`, so it carries `pixels`) whose pixel
/// fails [`speckle_keep_mask`].
pub fn remove_disparity_speckles(
    cloud: &PointCloud,
    disparity: &DisparityImage,
    filter: &SpeckleFilter,
) -> Result<PointCloud> {
    let pixels = cloud.pixels.as_ref().ok_or_else(|| {
        Error::invalid("remove_disparity_speckles needs a cloud with pixel indices (built by from_disparity)")
    })?;
    let mask = speckle_keep_mask(disparity, filter)?;
    let keep: Vec<bool> = pixels.iter().map(|&p| mask.get(p as usize).copied().unwrap_or(false)).collect();
    let mut out = cloud.clone();
    out.retain_mask(&keep)?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn isolated_and_disagreeing_pixels_are_removed() {
        let mut disp = DisparityImage { width: 8, height: 6, data_px: vec![10.0; 48] };
        disp.data_px[2 * 8 + 3] = 30.0; // speckle inside a smooth region
        disp.data_px[0] = f32::NAN;
        // An isolated valid pixel surrounded by invalid ones.
        for y in 3..6 {
            for x in 5..8 {
                disp.data_px[y * 8 + x] = f32::NAN;
            }
        }
        disp.data_px[4 * 8 + 6] = 10.0;
        let keep = speckle_keep_mask(&disp, &SpeckleFilter::default()).unwrap();
        assert!(!keep[2 * 8 + 3], "speckle kept");
        assert!(!keep[4 * 8 + 6], "isolated pixel kept");
        assert!(!keep[0], "invalid pixel kept");
        let kept = keep.iter().filter(|k| **k).count();
        let valid = disp.data_px.iter().filter(|v| v.is_finite()).count();
        assert_eq!(kept, valid - 2, "only the two bad pixels go");
    }
}
