//! Clouds from a disparity image and a stereo rig, or from a depth image and pinhole intrinsics.

use image::{ImageBuffer, Luma, RgbImage};
use nalgebra::Point3;
use rayon::prelude::*;
use slam_camera::{FrameImage, StereoRig};
use slam_disparity::DisparityImage;

use crate::error::{Error, Result};
use crate::point_cloud::PointCloud;

/// Which pixels of an image become points.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImageToCloud<'a> {
    /// Points nearer than this are dropped, metres.
    pub min_depth_m: f32,
    /// Points farther than this are dropped, metres (`f32::INFINITY` keeps all).
    pub max_depth_m: f32,
    /// Uniform sampling: keep every `stride`-th valid pixel in row-major order (1 = all).
    pub stride: usize,
    /// Pixel-grid step: only rows and columns that are multiples of this are visited (1 = all).
    pub pixel_step: u32,
    /// Optional per-pixel keep flags (`width * height`, row-major); `false` pixels are skipped.
    pub mask: Option<&'a [bool]>,
}

/// Options of [`from_disparity`].
pub type DisparityToCloud<'a> = ImageToCloud<'a>;
/// Options of [`from_depth`].
pub type DepthToCloud<'a> = ImageToCloud<'a>;

impl Default for ImageToCloud<'_> {
    fn default() -> Self {
        Self { min_depth_m: 0.0, max_depth_m: f32::INFINITY, stride: 1, pixel_step: 1, mask: None }
    }
}

impl ImageToCloud<'_> {
    fn check(&self, width: u32, height: u32) -> Result<()> {
        if !(self.min_depth_m >= 0.0 && self.max_depth_m > self.min_depth_m) {
            return Err(Error::invalid(format!(
                "depth range must satisfy 0 <= min < max, got {}..{} m",
                self.min_depth_m, self.max_depth_m
            )));
        }
        if self.stride == 0 || self.pixel_step == 0 {
            return Err(Error::invalid("stride and pixel_step must be at least 1"));
        }
        if let Some(mask) = self.mask
            && mask.len() != width as usize * height as usize
        {
            return Err(Error::AttributeLength {
                what: "pixel mask".into(),
                expected: width as usize * height as usize,
                found: mask.len(),
            });
        }
        Ok(())
    }
}

/// Pinhole intrinsics of a depth camera, pixels. `fy` may be negative (ICL-NUIM uses -480):
/// it is applied as given, flipping y.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PinholeIntrinsics {
    /// Focal length along x, pixels.
    pub fx: f64,
    /// Focal length along y, pixels (non-zero, may be negative).
    pub fy: f64,
    /// Principal point x, pixels.
    pub cx: f64,
    /// Principal point y, pixels.
    pub cy: f64,
}

impl PinholeIntrinsics {
    /// Back-projects pixel (u, v) at depth `z_m` into the camera frame.
    pub fn back_project(&self, u: f64, v: f64, z_m: f64) -> Point3<f64> {
        Point3::new((u - self.cx) * z_m / self.fx, (v - self.cy) * z_m / self.fy, z_m)
    }
}

/// Rows handled by one rayon task of [`build`].
const ROWS_PER_BAND: usize = 16;

/// Shared loop: `depth_row(v, zs)` fills the depths of row `v` in metres (NaN = missing);
/// the selected pixels in range become points with pixel indices and optional colours.
///
/// Depths are converted a whole row at a time (a loop the compiler vectorises), then the row
/// is compacted into points. Without `stride` sampling bands of rows run on rayon, each into
/// its own buffers, concatenated in row-major order at the end.
fn build(
    width: u32,
    height: u32,
    opts: &ImageToCloud,
    (fx, fy, cx, cy): (f64, f64, f64, f64),
    colour: Option<ColourSource>,
    depth_row: impl Fn(usize, &mut [f32]) + Sync,
) -> PointCloud {
    let (inv_fx, inv_fy) = ((1.0 / fx) as f32, (1.0 / fy) as f32);
    let (cx, cy) = (cx as f32, cy as f32);
    let step = opts.pixel_step as usize;
    let w = width as usize;
    let (z_min, z_max) = (opts.min_depth_m, opts.max_depth_m);
    // Appends the points of row `v` (every `step`-th column) whose depth is in range: the
    // kept columns are first listed branch-free in `cols` (one slot past the row for the
    // unconditional write), then the points are built from that exact-size list.
    let row_points = |v: usize, zs: &mut [f32], cols: &mut [u32], pos: &mut Vec<Point3<f32>>, pix: &mut Vec<u32>| {
        depth_row(v, zs);
        let y_scale = (v as f32 - cy) * inv_fy;
        let mask_row = opts.mask.and_then(|m| m.get(v * w..(v + 1) * w));
        let mut n = 0usize;
        for (u, &z) in zs.iter().enumerate().step_by(step) {
            let keep = z >= z_min && z <= z_max && z < f32::INFINITY;
            let keep = keep && mask_row.is_none_or(|m| m.get(u).copied().unwrap_or(false));
            if let Some(slot) = cols.get_mut(n) {
                *slot = u as u32;
            }
            n += usize::from(keep);
        }
        let kept = cols.get(..n).unwrap_or(&[]);
        pos.extend(kept.iter().map(|&u| {
            let z = zs.get(u as usize).copied().unwrap_or(f32::NAN);
            Point3::new((u as f32 - cx) * inv_fx * z, y_scale * z, z)
        }));
        pix.extend(kept.iter().map(|&u| (v * w) as u32 + u));
    };
    let rows: Vec<usize> = (0..height as usize).step_by(step).collect();
    let (positions, pixels) = if opts.stride > 1 {
        // Every `stride`-th valid pixel in row-major order: a count across rows, so one pass.
        let (mut pos, mut pix, mut zs, mut cols) = (Vec::new(), Vec::new(), vec![0.0; w], vec![0; w + 1]);
        for &v in &rows {
            row_points(v, &mut zs, &mut cols, &mut pos, &mut pix);
        }
        pos.into_iter().zip(pix).step_by(opts.stride).unzip()
    } else {
        let bands: Vec<(Vec<Point3<f32>>, Vec<u32>)> = rows
            .par_chunks(ROWS_PER_BAND)
            .map(|band| {
                let cap = band.len() * w.div_ceil(step);
                let (mut pos, mut pix) = (Vec::with_capacity(cap), Vec::with_capacity(cap));
                let (mut zs, mut cols) = (vec![0.0; w], vec![0; w + 1]);
                for &v in band {
                    row_points(v, &mut zs, &mut cols, &mut pos, &mut pix);
                }
                (pos, pix)
            })
            .collect();
        if bands.len() == 1 { bands.into_iter().next().unwrap_or_default() } else { concat_bands(&bands) }
    };
    let colors = colour.map(|c| pixels.par_iter().with_min_len(4096).map(|&i| c.at(i as usize)).collect());
    PointCloud { positions, colors, normals: None, covariances: None, pixels: Some(pixels) }
}

/// Concatenates the bands' points and pixels in order, copying the bands in parallel into
/// their spans of the outputs (a serial copy of a 640x480 frame's points was about a quarter
/// of its conversion time).
fn concat_bands(bands: &[(Vec<Point3<f32>>, Vec<u32>)]) -> (Vec<Point3<f32>>, Vec<u32>) {
    let total: usize = bands.iter().map(|b| b.0.len()).sum();
    let (mut positions, mut pixels) = (Vec::with_capacity(total), Vec::with_capacity(total));
    let mut jobs = Vec::with_capacity(bands.len());
    let (mut pos_rest, mut pix_rest) = (positions.spare_capacity_mut(), pixels.spare_capacity_mut());
    for (pos, pix) in bands {
        if pos.len() != pix.len() || pos.len() > pos_rest.len() || pix.len() > pix_rest.len() {
            break;
        }
        let (pos_span, pos_tail) = std::mem::take(&mut pos_rest).split_at_mut(pos.len());
        let (pix_span, pix_tail) = std::mem::take(&mut pix_rest).split_at_mut(pix.len());
        (pos_rest, pix_rest) = (pos_tail, pix_tail);
        jobs.push((pos_span, pos.as_slice(), pix_span, pix.as_slice()));
    }
    let copied: usize = jobs
        .into_par_iter()
        .map(|(pos_span, pos, pix_span, pix)| {
            pos_span.write_copy_of_slice(pos);
            pix_span.write_copy_of_slice(pix);
            pos.len()
        })
        .sum();
    if copied == total {
        // SAFETY: the spans partition the first `total` spare slots of both vectors (every
        // band's points and pixels have the same count) and each was fully written above.
        unsafe {
            positions.set_len(total);
            pixels.set_len(total);
        }
    } else {
        // Not reachable (a band pushes a point and its pixel together); stay correct anyway.
        for (pos, pix) in bands {
            positions.extend_from_slice(pos);
            pixels.extend_from_slice(pix);
        }
    }
    (positions, pixels)
}

/// Where point colours come from: interleaved RGB or grey bytes, row-major.
#[derive(Clone, Copy)]
enum ColourSource<'a> {
    Rgb(&'a [u8]),
    Gray(&'a [u8]),
}

impl ColourSource<'_> {
    fn of(img: &FrameImage) -> ColourSource<'_> {
        match img {
            FrameImage::Rgb(c) => ColourSource::Rgb(c.as_raw()),
            FrameImage::Gray(g) => ColourSource::Gray(g.as_raw()),
        }
    }

    #[inline]
    fn at(self, i: usize) -> [u8; 3] {
        match self {
            Self::Rgb(raw) => match raw.get(3 * i..3 * i + 3) {
                Some([r, g, b]) => [*r, *g, *b],
                _ => [0, 0, 0],
            },
            Self::Gray(raw) => {
                let v = raw.get(i).copied().unwrap_or(0);
                [v, v, v]
            }
        }
    }
}

/// Back-projects every valid disparity into the left camera frame (x right, y down, z
/// forward, metres) with [`StereoRig::back_project`] semantics: Z = fx*b/d,
/// X = (u - cx) Z / fx, Y = (v - cy) Z / fy. Colours come from the left image `colour`
/// (grey is replicated); `pixels` holds each point's `v * width + u`.
///
/// Non-finite or non-positive disparities are skipped; the output never holds NaN.
pub fn from_disparity(
    disparity: &DisparityImage,
    rig: &StereoRig,
    colour: Option<&FrameImage>,
    opts: &DisparityToCloud,
) -> Result<PointCloud> {
    let (w, h) = (disparity.width, disparity.height);
    if (rig.width, rig.height) != (w, h) {
        return Err(Error::SizeMismatch {
            what: "disparity image vs stereo rig".into(),
            expected_w: rig.width,
            expected_h: rig.height,
            found_w: w,
            found_h: h,
        });
    }
    if disparity.data_px.len() != w as usize * h as usize {
        return Err(Error::AttributeLength {
            what: "disparity data".into(),
            expected: w as usize * h as usize,
            found: disparity.data_px.len(),
        });
    }
    if let Some(c) = colour
        && (c.width(), c.height()) != (w, h)
    {
        return Err(Error::SizeMismatch {
            what: "colour image vs disparity image".into(),
            expected_w: w,
            expected_h: h,
            found_w: c.width(),
            found_h: c.height(),
        });
    }
    rig.validate().map_err(|e| Error::invalid(e.to_string()))?;
    opts.check(w, h)?;
    let fb = rig.focal_baseline() as f32;
    let data = &disparity.data_px;
    let w = w as usize;
    Ok(build(disparity.width, h, opts, (rig.fx, rig.fy, rig.cx, rig.cy), colour.map(ColourSource::of), |v, zs| {
        let row = data.get(v * w..(v + 1) * w).unwrap_or(&[]);
        zs.fill(f32::NAN);
        for (z, &d) in zs.iter_mut().zip(row) {
            let depth = fb / d;
            *z = if d > 0.0 && d.is_finite() { depth } else { f32::NAN };
        }
    }))
}

/// Back-projects a 16-bit depth image (`depth_scale` units per metre, e.g. 5000 for TUM and
/// ICL-NUIM, 1000 for many sensors; 0 = missing) with pinhole `intrinsics`. Colours come from
/// `colour` when given; `pixels` holds each point's `v * width + u`.
pub fn from_depth(
    depth: &ImageBuffer<Luma<u16>, Vec<u16>>,
    depth_scale: f32,
    intrinsics: &PinholeIntrinsics,
    colour: Option<&RgbImage>,
    opts: &DepthToCloud,
) -> Result<PointCloud> {
    let (w, h) = depth.dimensions();
    if !(depth_scale.is_finite() && depth_scale > 0.0) {
        return Err(Error::invalid(format!("depth_scale must be positive (units per metre), got {depth_scale}")));
    }
    let k = intrinsics;
    if ![k.fx, k.fy, k.cx, k.cy].iter().all(|v| v.is_finite()) || k.fx == 0.0 || k.fy == 0.0 {
        return Err(Error::invalid(format!("intrinsics must be finite with non-zero focal lengths, got {k:?}")));
    }
    if let Some(c) = colour
        && c.dimensions() != (w, h)
    {
        return Err(Error::SizeMismatch {
            what: "colour image vs depth image".into(),
            expected_w: w,
            expected_h: h,
            found_w: c.width(),
            found_h: c.height(),
        });
    }
    opts.check(w, h)?;
    let inv_scale = 1.0 / depth_scale;
    let raw = depth.as_raw();
    let source = colour.map(|c| ColourSource::Rgb(c.as_raw()));
    let width = w as usize;
    Ok(build(w, h, opts, (k.fx, k.fy, k.cx, k.cy), source, |v, zs| {
        let row = raw.get(v * width..(v + 1) * width).unwrap_or(&[]);
        zs.fill(f32::NAN);
        for (z, &d) in zs.iter_mut().zip(row) {
            *z = if d > 0 { f32::from(d) * inv_scale } else { f32::NAN };
        }
    }))
}
