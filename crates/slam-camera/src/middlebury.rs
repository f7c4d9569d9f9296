//! Middlebury stereo pairs with ground-truth disparity.
//!
//! Understood layouts: 2001/2003 (`left.ppm|png` + `right.*`, or `im2.png` + `im6.png`, with
//! `disp_left.pgm|png` / `disp2.png`), and 2014 (`im0.png` + `im1.png`, `disp0.pfm`,
//! `calib.txt`). Scaled integer ground truth is divided by its scale: x16 for `.pgm` files
//! (Tsukuba), x4 for `.png` files (2003 quarter size); PFM holds pixels directly.
//! Unknown ground truth (0 in integer files, inf in PFM) is stored as NaN.

use std::path::{Path, PathBuf};

use crate::error::{Error, Result};
use crate::frame::FrameImage;
use crate::image_io::{load_dynamic, load_frame_image};
use crate::pfm::read_pfm;
use crate::rig::StereoRig;

/// A Middlebury stereo pair and its ground truth.
#[derive(Debug, Clone)]
pub struct MiddleburyPair {
    /// The folder it was read from.
    pub root: PathBuf,
    /// Left (reference) image.
    pub left: FrameImage,
    /// Right image.
    pub right: FrameImage,
    /// Ground-truth disparity of the left view in pixels, row-major; NaN = unknown.
    pub disparity_left_px: Option<Vec<f32>>,
    /// Ground-truth disparity of the right view in pixels, when shipped; NaN = unknown.
    pub disparity_right_px: Option<Vec<f32>>,
    /// Calibration, for 2014-style folders with `calib.txt`.
    pub rig: Option<StereoRig>,
    /// Disparity search range recommended by the dataset (`ndisp`), when known.
    pub num_disparities: Option<u32>,
}

fn first_existing(dir: &Path, names: &[&str]) -> Option<PathBuf> {
    names.iter().map(|n| dir.join(n)).find(|p| p.is_file())
}

/// Whether `dir` looks like a Middlebury pair.
pub fn is_middlebury_layout(dir: &Path) -> bool {
    first_existing(dir, &LEFT_NAMES).is_some() && first_existing(dir, &RIGHT_NAMES).is_some()
}

const LEFT_NAMES: [&str; 4] = ["left.png", "left.ppm", "im0.png", "im2.png"];
const RIGHT_NAMES: [&str; 4] = ["right.png", "right.ppm", "im1.png", "im6.png"];

impl MiddleburyPair {
    /// Opens a Middlebury folder (see the module documentation for the layouts).
    pub fn open(dir: &Path) -> Result<Self> {
        if !dir.is_dir() {
            return Err(Error::io(dir, std::io::Error::new(std::io::ErrorKind::NotFound, "no such folder")));
        }
        let left_path = first_existing(dir, &LEFT_NAMES)
            .ok_or_else(|| Error::layout(dir, "no left image (left.png|ppm, im0.png or im2.png)"))?;
        let right_path = first_existing(dir, &RIGHT_NAMES)
            .ok_or_else(|| Error::layout(dir, "no right image (right.png|ppm, im1.png or im6.png)"))?;
        let left = load_frame_image(&left_path)?;
        let right = load_frame_image(&right_path)?;
        if (left.width(), left.height()) != (right.width(), right.height()) {
            return Err(Error::SizeMismatch {
                what: format!("{} vs {}", left_path.display(), right_path.display()),
                left_w: left.width(),
                left_h: left.height(),
                right_w: right.width(),
                right_h: right.height(),
            });
        }
        let (w, h) = (left.width(), left.height());
        let gt = |names: &[&str]| -> Result<Option<Vec<f32>>> {
            first_existing(dir, names).map(|p| load_ground_truth(&p, None, w, h)).transpose()
        };
        let disparity_left_px =
            gt(&["disp_left.pfm", "disp0.pfm", "disp0GT.pfm", "disp_left.pgm", "disp_left.png", "disp2.png"])?;
        let disparity_right_px = gt(&["disp_right.pfm", "disp1.pfm", "disp_right.pgm", "disp_right.png", "disp6.png"])?;
        let calib = dir.join("calib.txt");
        let (rig, num_disparities) = if calib.is_file() { read_calib_2014(&calib, w, h)? } else { (None, None) };
        Ok(Self { root: dir.to_path_buf(), left, right, disparity_left_px, disparity_right_px, rig, num_disparities })
    }

    /// Image width.
    pub fn width(&self) -> u32 {
        self.left.width()
    }

    /// Image height.
    pub fn height(&self) -> u32 {
        self.left.height()
    }

    /// Largest finite ground-truth disparity (pixels), if any ground truth is loaded.
    pub fn max_disparity_px(&self) -> Option<f32> {
        self.disparity_left_px.as_ref()?.iter().copied().filter(|v| v.is_finite()).reduce(f32::max)
    }
}

/// Loads ground-truth disparity in pixels (NaN = unknown) from a PFM, or an integer PGM/PNG
/// divided by `scale` (default: 16 for `.pgm`, 4 for `.png`). Checks the size.
pub fn load_ground_truth(path: &Path, scale: Option<f32>, width: u32, height: u32) -> Result<Vec<f32>> {
    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("").to_ascii_lowercase();
    let (w, h, data) = if ext == "pfm" {
        let img = read_pfm(path)?;
        let s = scale.unwrap_or(1.0);
        let data = img.data.iter().map(|&v| if v.is_finite() && v > 0.0 { v / s } else { f32::NAN }).collect();
        (img.width, img.height, data)
    } else {
        let s = scale.unwrap_or(if ext == "pgm" { 16.0 } else { 4.0 });
        let decoded = load_dynamic(path)?;
        let to_px = |v: u16| if v == 0 { f32::NAN } else { v as f32 / s };
        let data: Vec<f32> = match &decoded {
            image::DynamicImage::ImageLuma8(g) => g.as_raw().iter().map(|&v| to_px(v as u16)).collect(),
            other => other.to_luma16().as_raw().iter().map(|&v| to_px(v)).collect(),
        };
        (decoded.width(), decoded.height(), data)
    };
    if (w, h) != (width, height) {
        return Err(Error::SizeMismatch {
            what: format!("{}: ground truth vs image", path.display()),
            left_w: w,
            left_h: h,
            right_w: width,
            right_h: height,
        });
    }
    Ok(data)
}

/// Reads a Middlebury 2014 `calib.txt` (`cam0=[f 0 cx; 0 f cy; 0 0 1]`, `baseline=` mm, `ndisp=`).
fn read_calib_2014(path: &Path, width: u32, height: u32) -> Result<(Option<StereoRig>, Option<u32>)> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    let mut cam0: Option<Vec<f64>> = None;
    let mut baseline_mm = None;
    let mut ndisp = None;
    for (i, line) in text.lines().enumerate() {
        let Some((key, value)) = line.split_once('=') else { continue };
        let value = value.trim();
        match key.trim() {
            "cam0" => {
                let nums: std::result::Result<Vec<f64>, _> = value
                    .trim_matches(|c| c == '[' || c == ']')
                    .split(|c: char| c == ';' || c.is_whitespace())
                    .filter(|t| !t.is_empty())
                    .map(str::parse)
                    .collect();
                cam0 = Some(nums.map_err(|_| Error::parse(path, i + 1, "cam0 must be a 3x3 matrix of numbers"))?);
            }
            "baseline" => {
                baseline_mm = Some(
                    value.parse::<f64>().map_err(|_| Error::parse(path, i + 1, "baseline must be a number (mm)"))?,
                )
            }
            "ndisp" => {
                ndisp = Some(value.parse::<u32>().map_err(|_| Error::parse(path, i + 1, "ndisp must be an integer"))?)
            }
            _ => {}
        }
    }
    let rig = match (cam0, baseline_mm) {
        (Some(k), Some(b)) if k.len() == 9 => Some(StereoRig::new(k[0], k[4], k[2], k[5], b / 1000.0, width, height)?),
        _ => None,
    };
    Ok((rig, ndisp))
}
