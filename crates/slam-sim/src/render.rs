//! Rendering one rectified stereo pair with exact ground truth.

use image::RgbImage;
use nalgebra::{Isometry3, Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use slam_camera::{FrameImage, StereoFrame, StereoRig};

use crate::error::Result;
use crate::noise::mix64;
use crate::scene::{Hit, Scene};

/// Colour of pixels whose ray hits nothing (8-bit RGB).
pub const BACKGROUND_RGB: [u8; 3] = [20, 20, 28];

/// Farthest hit considered, metres along the optical axis.
pub const MAX_DEPTH_M: f64 = 1000.0;

/// Relative margin below which a hit on the way to a point does not count as occluding it.
const OCCLUSION_MARGIN: f64 = 1e-4;

/// One rendered frame: both images, ground truth of the left view and the pose.
#[allow(non_snake_case)]
#[derive(Debug, Clone)]
pub struct SimFrame {
    /// 0-based index within the sequence.
    pub index: usize,
    /// Time stamp, seconds from the first frame.
    pub timestamp_s: f64,
    /// Left (reference) image.
    pub left: RgbImage,
    /// Right image.
    pub right: RgbImage,
    /// Exact disparity of every left pixel, pixels, row-major; NaN where the ray hits nothing.
    pub disparity_px: Vec<f32>,
    /// Depth (z in the left camera frame) of every left pixel, metres; NaN where nothing was hit.
    pub depth_m: Vec<f32>,
    /// Per left pixel, whether the right camera sees something nearer on its way to the left
    /// pixel's surface point (`None` unless requested; false where nothing was hit).
    pub occluded_in_right: Option<Vec<bool>>,
    /// Camera-to-world pose of the left camera.
    pub T_world_camera: Isometry3<f64>,
}

impl SimFrame {
    /// Image width in pixels.
    pub fn width(&self) -> u32 {
        self.left.width()
    }

    /// Image height in pixels.
    pub fn height(&self) -> u32 {
        self.left.height()
    }

    /// Fraction of left pixels with a finite ground-truth disparity.
    pub fn textured_fraction(&self) -> f64 {
        let n = self.disparity_px.len().max(1);
        self.disparity_px.iter().filter(|d| d.is_finite()).count() as f64 / n as f64
    }

    /// The frame as the rest of the pipeline consumes it (colour images, ground truth pose).
    pub fn to_stereo_frame(&self) -> Result<StereoFrame> {
        self.clone().into_stereo_frame()
    }

    /// Like [`SimFrame::to_stereo_frame`], moving the images instead of copying them.
    pub fn into_stereo_frame(self) -> Result<StereoFrame> {
        let mut frame =
            StereoFrame::new(self.index, self.timestamp_s, FrameImage::Rgb(self.left), FrameImage::Rgb(self.right))?;
        frame.ground_truth = Some(self.T_world_camera);
        Ok(frame)
    }
}

/// The pose of the right camera of a rig whose left camera is at `T_world_left`.
#[allow(non_snake_case)]
pub fn right_camera_pose(rig: &StereoRig, T_world_left: &Isometry3<f64>) -> Isometry3<f64> {
    T_world_left * Isometry3::translation(rig.baseline_m, 0.0, 0.0)
}

/// The world ray through pixel centre (u, v) of a camera at `T_world_camera`: origin and a
/// direction whose camera-frame z is 1, so the ray parameter of a hit is its depth.
#[allow(non_snake_case)]
pub fn pixel_ray(rig: &StereoRig, T_world_camera: &Isometry3<f64>, u: f64, v: f64) -> (Point3<f64>, Vector3<f64>) {
    let dir_camera = Vector3::new((u - rig.cx) / rig.fx, (v - rig.cy) / rig.fy, 1.0);
    (Point3::from(T_world_camera.translation.vector), T_world_camera.rotation * dir_camera)
}

/// What pixel (u, v) of a camera at `T_world_camera` sees, before image noise: the hit and
/// its 8-bit colour, or `None` when the ray hits nothing.
///
/// The texture is band-limited to the pixel footprint depth / fx, the same in both rectified
/// views, so the left and right views of a point get the same colour (up to f32 round-off).
#[allow(non_snake_case)]
pub fn shade_pixel(
    scene: &Scene,
    rig: &StereoRig,
    T_world_camera: &Isometry3<f64>,
    u: f64,
    v: f64,
) -> Option<(Hit, [u8; 3])> {
    shade_pixel_among(&scene.view_candidates(rig, T_world_camera), scene, rig, T_world_camera, u, v)
}

/// [`shade_pixel`] with the view's candidate objects already found.
#[allow(non_snake_case)]
fn shade_pixel_among(
    candidates: &[usize],
    scene: &Scene,
    rig: &StereoRig,
    T_world_camera: &Isometry3<f64>,
    u: f64,
    v: f64,
) -> Option<(Hit, [u8; 3])> {
    let (origin, dir) = pixel_ray(rig, T_world_camera, u, v);
    let hit = scene.cast_ray_among(candidates.iter().copied(), &origin, &dir, MAX_DEPTH_M)?;
    // The ray parameter is the depth, which both rectified cameras share.
    let footprint_m = hit.t / rig.fx;
    let c = scene.shade(&hit, footprint_m);
    Some((hit, c.map(|x| (x * 255.0 + 0.5).clamp(0.0, 255.0) as u8)))
}

/// Renders one view into `rgb` (row-major, 3 bytes per pixel) and, when given, its depth in
/// `depth_m` (NaN for misses), adding seeded (near-)Gaussian noise of `noise_sigma` grey levels.
#[allow(non_snake_case)]
pub(crate) fn render_view(
    scene: &Scene,
    rig: &StereoRig,
    T_world_camera: &Isometry3<f64>,
    noise_sigma: f64,
    noise_seed: u64,
    rgb: &mut [u8],
    depth_m: Option<&mut [f32]>,
) {
    let width = rig.width as usize;
    let candidates = scene.view_candidates(rig, T_world_camera);
    let render_row = |v: usize, row: &mut [u8], depth_row: Option<&mut [f32]>| {
        let mut rng = ChaCha8Rng::seed_from_u64(mix64(noise_seed ^ mix64(v as u64)));
        let mut depth_row = depth_row;
        for (u, px) in row.chunks_exact_mut(3).enumerate() {
            let (colour, depth) = match shade_pixel_among(&candidates, scene, rig, T_world_camera, u as f64, v as f64) {
                Some((hit, c)) => (c, hit.t as f32),
                None => (BACKGROUND_RGB, f32::NAN),
            };
            if let Some(d) = depth_row.as_deref_mut().and_then(|r| r.get_mut(u)) {
                *d = depth;
            }
            for (dst, src) in px.iter_mut().zip(colour) {
                *dst = if noise_sigma > 0.0 {
                    let n = gaussian(&mut rng);
                    (f64::from(src) + noise_sigma * n + 0.5).clamp(0.0, 255.0) as u8
                } else {
                    src
                };
            }
        }
    };
    let rows = rgb.par_chunks_mut(width * 3);
    match depth_m {
        Some(depth) => {
            rows.zip(depth.par_chunks_mut(width)).enumerate().for_each(|(v, (row, d))| render_row(v, row, Some(d)))
        }
        None => rows.enumerate().for_each(|(v, row)| render_row(v, row, None)),
    }
}

/// An approximately standard normal sample: the sum of four 16-bit uniforms, centred and
/// scaled to unit variance (Irwin-Hall; tails end at 3.46 sigma), one `u64` per sample.
fn gaussian(rng: &mut ChaCha8Rng) -> f64 {
    const SCALE: f64 = 1.732_050_807_568_877_2 / 65536.0; // sqrt(3) / 2^16
    let bits = rng.random::<u64>();
    let sum = (bits & 0xFFFF) + ((bits >> 16) & 0xFFFF) + ((bits >> 32) & 0xFFFF) + (bits >> 48);
    (sum as f64 + 2.0 - 2.0 * 65536.0) * SCALE
}

/// Renders a stereo pair seen by a rig with the left camera at `T_world_camera`.
#[allow(non_snake_case)]
pub(crate) fn render_pair(
    scene: &Scene,
    rig: &StereoRig,
    T_world_camera: &Isometry3<f64>,
    noise_sigma: f64,
    noise_seed: u64,
) -> (RgbImage, RgbImage, Vec<f32>, Vec<f32>) {
    let (w, h) = (rig.width, rig.height);
    let n = w as usize * h as usize;
    let mut left = vec![0u8; n * 3];
    let mut right = vec![0u8; n * 3];
    let mut depth = vec![f32::NAN; n];
    let T_world_right = right_camera_pose(rig, T_world_camera);
    render_view(scene, rig, T_world_camera, noise_sigma, mix64(noise_seed ^ 0x1EF7), &mut left, Some(&mut depth));
    render_view(scene, rig, &T_world_right, noise_sigma, mix64(noise_seed ^ 0x7197), &mut right, None);
    let fb = rig.focal_baseline();
    let disparity = depth.iter().map(|&z| if z.is_finite() { (fb / f64::from(z)) as f32 } else { f32::NAN }).collect();
    // The buffers have exactly w * h * 3 bytes, so from_raw cannot fail; fall back to blank.
    let left = RgbImage::from_raw(w, h, left).unwrap_or_else(|| RgbImage::new(w, h));
    let right = RgbImage::from_raw(w, h, right).unwrap_or_else(|| RgbImage::new(w, h));
    (left, right, disparity, depth)
}

/// Occlusion of the left view's surface points in the right camera: true where the segment
/// from the right optical centre to the point hits something nearer.
#[allow(non_snake_case)]
pub fn occlusion_mask(scene: &Scene, rig: &StereoRig, T_world_camera: &Isometry3<f64>, depth_m: &[f32]) -> Vec<bool> {
    let width = rig.width as usize;
    let right_centre = Point3::from(right_camera_pose(rig, T_world_camera).translation.vector);
    let mut mask = vec![false; depth_m.len()];
    mask.par_chunks_mut(width).zip(depth_m.par_chunks(width)).enumerate().for_each(|(v, (mrow, drow))| {
        for (u, (m, &z)) in mrow.iter_mut().zip(drow).enumerate() {
            if !z.is_finite() {
                continue;
            }
            let (origin, dir) = pixel_ray(rig, T_world_camera, u as f64, v as f64);
            let point = origin + dir * f64::from(z);
            let to_point = point - right_centre;
            *m = scene.cast_ray(&right_centre, &to_point, 1.0 - OCCLUSION_MARGIN).is_some();
        }
    });
    mask
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn noise_samples_have_unit_variance() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let n = 200_000;
        let samples: Vec<f64> = (0..n).map(|_| gaussian(&mut rng)).collect();
        let mean = samples.iter().sum::<f64>() / n as f64;
        let var = samples.iter().map(|s| (s - mean).powi(2)).sum::<f64>() / n as f64;
        assert!(mean.abs() < 0.01 && (var - 1.0).abs() < 0.01, "mean {mean} var {var}");
        let beyond_2 = samples.iter().filter(|s| s.abs() > 2.0).count() as f64 / n as f64;
        assert!((beyond_2 - 0.0455).abs() < 0.01, "{beyond_2} beyond 2 sigma");
    }
}
