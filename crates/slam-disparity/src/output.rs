//! Writing disparities (false colour, PFM) and reading scaled ground truth.

use std::path::Path;

use image::RgbImage;
use slam_camera::pfm::{FloatImage, write_pfm};

use crate::disparity_image::DisparityImage;
use crate::error::{Error, Result};

/// Jet-like colour of `t` in 0..=1 (dark blue -> cyan -> yellow -> dark red).
fn jet(t: f32) -> [u8; 3] {
    let t = t.clamp(0.0, 1.0);
    let ch = |c: f32| ((1.5 - (4.0 * t - c).abs()).clamp(0.0, 1.0) * 255.0).round() as u8;
    [ch(3.0), ch(2.0), ch(1.0)]
}

/// False-colour rendering: 0 px dark blue, `max_disparity` px and beyond dark red, invalid pixels black.
pub fn colorize(disparity: &DisparityImage, max_disparity: f32) -> RgbImage {
    let scale = if max_disparity > 0.0 { 1.0 / max_disparity } else { 0.0 };
    let mut img = RgbImage::new(disparity.width, disparity.height);
    for (px, &d) in img.pixels_mut().zip(&disparity.data_px) {
        px.0 = if d.is_finite() { jet(d * scale) } else { [0, 0, 0] };
    }
    img
}

/// Writes the disparity as a little-endian PFM (invalid pixels are written as `+inf`, the Middlebury
/// convention for "unknown").
pub fn write_disparity_pfm(path: &Path, disparity: &DisparityImage) -> Result<()> {
    let data = disparity.data_px.iter().map(|&d| if d.is_finite() { d } else { f32::INFINITY }).collect();
    write_pfm(path, &FloatImage { width: disparity.width, height: disparity.height, data })?;
    Ok(())
}

/// Reads a disparity written as PFM ([`write_disparity_pfm`], Middlebury, `slam-rs simulate`'s
/// `disp_l/`): infinite, NaN and non-positive values become invalid (NaN).
pub fn read_disparity_pfm(path: &Path) -> Result<DisparityImage> {
    let image = slam_camera::pfm::read_pfm(path)?;
    let data_px = image.data.into_iter().map(|d| if d.is_finite() && d > 0.0 { d } else { f32::NAN }).collect();
    Ok(DisparityImage { width: image.width, height: image.height, data_px })
}

/// The file of frame `index` in a folder of per-frame disparities: `dir/NNNNNN.pfm` (what
/// `slam-rs run --disparity-dir` reads).
pub fn indexed_disparity_path(dir: &Path, index: usize) -> std::path::PathBuf {
    dir.join(format!("{index:06}.pfm"))
}

/// Reads a scaled-integer disparity map (8- or 16-bit PNG/PGM: disparity = value / `scale`, e.g. 16 for
/// Tsukuba, 4 for Cones/Teddy). A stored 0 means "unknown" and becomes NaN.
pub fn load_scaled_disparity(path: &Path, scale: f32) -> Result<Vec<f32>> {
    if !(scale.is_finite() && scale > 0.0) {
        return Err(Error::InvalidParameter {
            name: "scale",
            value: scale.to_string(),
            expected: "a finite value > 0",
        });
    }
    let img = image::open(path).map_err(|e| Error::File { path: path.to_path_buf(), message: e.to_string() })?;
    let convert = |v: f32| if v == 0.0 { f32::NAN } else { v / scale };
    Ok(match img {
        image::DynamicImage::ImageLuma16(g) => g.as_raw().iter().map(|&v| convert(f32::from(v))).collect(),
        other => other.to_luma8().as_raw().iter().map(|&v| convert(f32::from(v))).collect(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn colours_and_round_trips() {
        let d = DisparityImage { width: 3, height: 1, data_px: vec![0.0, f32::NAN, 64.0] };
        let img = colorize(&d, 64.0);
        assert_eq!(img.get_pixel(1, 0).0, [0, 0, 0]);
        assert_eq!(img.get_pixel(0, 0).0, [0, 0, 128], "0 is dark blue");
        assert_eq!(img.get_pixel(2, 0).0, [128, 0, 0], "max is dark red");

        let dir = tempfile::tempdir().unwrap();
        let pfm = dir.path().join("d.pfm");
        write_disparity_pfm(&pfm, &d).unwrap();
        let back = slam_camera::pfm::read_pfm(&pfm).unwrap();
        assert_eq!(back.data, vec![0.0, f32::INFINITY, 64.0]);
        // Read back as a disparity: 0 and +inf are invalid, the rest as written.
        let read = read_disparity_pfm(&pfm).unwrap();
        assert_eq!((read.width, read.height), (3, 1));
        assert!(read.data_px[0].is_nan() && read.data_px[1].is_nan());
        assert_eq!(read.data_px[2], 64.0);
        assert!(matches!(read_disparity_pfm(&dir.path().join("missing.pfm")), Err(Error::Camera(_))));
        assert_eq!(indexed_disparity_path(Path::new("d"), 7), Path::new("d").join("000007.pfm"));

        let png = dir.path().join("gt.png");
        image::GrayImage::from_raw(3, 1, vec![0u8, 40, 255]).unwrap().save(&png).unwrap();
        let gt = load_scaled_disparity(&png, 4.0).unwrap();
        assert!(gt[0].is_nan());
        assert_eq!(&gt[1..], &[10.0, 63.75]);
        let png16 = dir.path().join("gt16.png");
        image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_raw(2, 1, vec![0u16, 1000])
            .unwrap()
            .save(&png16)
            .unwrap();
        let gt16 = load_scaled_disparity(&png16, 16.0).unwrap();
        assert!(gt16[0].is_nan());
        assert_eq!(gt16[1], 62.5);
        assert!(load_scaled_disparity(&dir.path().join("missing.png"), 4.0).is_err());
    }
}
