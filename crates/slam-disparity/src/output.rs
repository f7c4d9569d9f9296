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

/// Disparity steps per pixel of a 16-bit disparity PNG (the KITTI convention: value / 256 px,
/// 0 = invalid).
pub const PNG16_STEPS_PER_PX: f32 = 256.0;

/// Writes the disparity as a 16-bit grey PNG in the KITTI convention: round(d x 256), at least 1
/// for a valid pixel (0 means invalid), at most 65535 (255.996 px).
pub fn write_disparity_png16(path: &Path, disparity: &DisparityImage) -> Result<()> {
    let to_word = |d: f32| {
        if d.is_finite() && d > 0.0 {
            (d * PNG16_STEPS_PER_PX).round().clamp(1.0, f32::from(u16::MAX)) as u16
        } else {
            0
        }
    };
    let words: Vec<u16> = disparity.data_px.iter().map(|&d| to_word(d)).collect();
    let file_error = |message: String| Error::File { path: path.to_path_buf(), message };
    let image = image::ImageBuffer::<image::Luma<u16>, _>::from_raw(disparity.width, disparity.height, words)
        .ok_or_else(|| {
            file_error(format!(
                "{}x{} disparity with {} values",
                disparity.width,
                disparity.height,
                disparity.data_px.len()
            ))
        })?;
    image.save(path).map_err(|e| file_error(e.to_string()))
}

/// Reads a 16-bit grey PNG disparity in the KITTI convention (value / 256 px; 0 is invalid). An
/// 8-bit or colour image is an error: its scale would be a guess.
pub fn read_disparity_png16(path: &Path) -> Result<DisparityImage> {
    let file_error = |message: String| Error::File { path: path.to_path_buf(), message };
    let image = image::open(path).map_err(|e| file_error(e.to_string()))?;
    let image::DynamicImage::ImageLuma16(grey) = image else {
        return Err(file_error(format!(
            "a disparity PNG must be 16-bit grey (disparity x 256, 0 = invalid), this one is {:?}",
            image.color()
        )));
    };
    let (width, height) = grey.dimensions();
    let data_px = grey
        .into_raw()
        .into_iter()
        .map(|v| if v == 0 { f32::NAN } else { f32::from(v) / PNG16_STEPS_PER_PX })
        .collect();
    Ok(DisparityImage { width, height, data_px })
}

/// The formats a disparity file can have, told by the file's extension.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum DisparityFormat {
    /// Float pixels.
    Pfm,
    /// 16-bit grey, value / 256 (KITTI).
    Png16,
}

impl DisparityFormat {
    fn of(path: &Path) -> Option<Self> {
        match path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase).as_deref() {
            Some("pfm") => Some(Self::Pfm),
            Some("png") => Some(Self::Png16),
            _ => None,
        }
    }
}

/// What a disparity file name must be.
const DISPARITY_FILE: &str = "a .pfm (float) or .png (16-bit, value / 256) file";

/// Reads a disparity file by its extension: `.pfm` ([`read_disparity_pfm`]) or `.png`
/// ([`read_disparity_png16`]).
pub fn read_disparity(path: &Path) -> Result<DisparityImage> {
    match DisparityFormat::of(path) {
        Some(DisparityFormat::Pfm) => read_disparity_pfm(path),
        Some(DisparityFormat::Png16) => read_disparity_png16(path),
        None => Err(Error::File {
            path: path.to_path_buf(),
            message: format!("unknown disparity format; expected {DISPARITY_FILE}"),
        }),
    }
}

/// Writes a disparity by the file's extension: `.pfm` ([`write_disparity_pfm`]) or `.png`
/// ([`write_disparity_png16`]); another extension is an invalid `path`.
pub fn write_disparity(path: &Path, disparity: &DisparityImage) -> Result<()> {
    match DisparityFormat::of(path) {
        Some(DisparityFormat::Pfm) => write_disparity_pfm(path, disparity),
        Some(DisparityFormat::Png16) => write_disparity_png16(path, disparity),
        None => {
            Err(Error::InvalidParameter { name: "path", value: path.display().to_string(), expected: DISPARITY_FILE })
        }
    }
}

/// The file of frame `index` in a folder of per-frame disparities: `dir/NNNNNN.pfm` (what
/// `slam-rs simulate` writes and `slam-rs run --disparity-dir` reads first).
pub fn indexed_disparity_path(dir: &Path, index: usize) -> std::path::PathBuf {
    dir.join(format!("{index:06}.pfm"))
}

/// Reads frame `index`'s disparity from a folder of per-frame files: `NNNNNN.pfm`, or where there
/// is none `NNNNNN.png` (16-bit, KITTI convention); an error names both when neither exists.
pub fn read_indexed_disparity(dir: &Path, index: usize) -> Result<DisparityImage> {
    let pfm = indexed_disparity_path(dir, index);
    if pfm.exists() {
        return read_disparity_pfm(&pfm);
    }
    let png = pfm.with_extension("png");
    if png.exists() {
        return read_disparity_png16(&png);
    }
    Err(Error::File {
        path: pfm.clone(),
        message: format!("no disparity for frame {index} (no such file, nor {})", png.display()),
    })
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
        assert!(matches!(read_disparity(&dir.path().join("d.txt")), Err(Error::File { .. })));
        assert!(matches!(write_disparity(&dir.path().join("d.txt"), &d), Err(Error::InvalidParameter { .. })));
        write_disparity(&dir.path().join("e.pfm"), &d).unwrap();
        assert_eq!(read_disparity(&dir.path().join("e.pfm")).unwrap().data_px[2], 64.0);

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

    #[test]
    fn png16_disparities_round_trip_to_a_256th_of_a_pixel_and_folders_take_either_format() {
        let d = DisparityImage {
            width: 4,
            height: 2,
            data_px: vec![0.0, f32::NAN, 0.001, 12.3456, 255.99, 300.0, -2.0, 64.5],
        };
        let dir = tempfile::tempdir().unwrap();
        let png = dir.path().join("000003.png");
        write_disparity_png16(&png, &d).unwrap();
        let back = read_disparity_png16(&png).unwrap();
        assert_eq!((back.width, back.height), (4, 2));
        let expect =
            [f32::NAN, f32::NAN, 1.0 / 256.0, 3160.0 / 256.0, 65533.0 / 256.0, 65535.0 / 256.0, f32::NAN, 64.5];
        for (i, (&got, &want)) in back.data_px.iter().zip(&expect).enumerate() {
            assert!(got == want || (got.is_nan() && want.is_nan()), "pixel {i}: {got} vs {want}");
        }
        assert!((back.data_px[3] - 12.3456).abs() <= 0.5 / 256.0);
        assert_eq!(read_disparity(&png).unwrap().data_px[7], 64.5);
        // An 8-bit PNG has no agreed scale: an error, not a guess.
        let grey8 = dir.path().join("000004.png");
        image::GrayImage::from_raw(2, 1, vec![10u8, 20]).unwrap().save(&grey8).unwrap();
        assert!(matches!(read_disparity_png16(&grey8), Err(Error::File { message, .. }) if message.contains("16-bit")));
        // By frame index: the PNG where there is no PFM, the PFM first where both exist, and an error
        // naming both where neither does.
        assert_eq!(read_indexed_disparity(dir.path(), 3).unwrap().data_px[7], 64.5);
        let pfm = indexed_disparity_path(dir.path(), 3);
        write_disparity_pfm(&pfm, &DisparityImage { width: 1, height: 1, data_px: vec![7.25] }).unwrap();
        assert_eq!(read_indexed_disparity(dir.path(), 3).unwrap().data_px, vec![7.25]);
        let missing = read_indexed_disparity(dir.path(), 9).unwrap_err().to_string();
        assert!(missing.contains("000009.pfm") && missing.contains("000009.png"), "{missing}");
    }
}
