//! Keyframes and the choices made about them: the scene-scaled voxel and loop candidates.

use nalgebra::Isometry3;
use slam_cloud::PointCloud;
use slam_icp::PreparedCloud;

/// A keyframe: the frame it came from, its (optimised) pose and its downsampled cloud.
#[allow(non_snake_case)]
#[derive(Debug)]
pub struct Keyframe {
    /// Index of the frame in its source.
    pub frame_index: usize,
    /// Camera-to-world pose, updated by loop closures.
    pub T_world_keyframe: Isometry3<f64>,
    /// Downsampled cloud in the keyframe's camera frame (with colours).
    pub cloud: PointCloud,
    /// The same cloud prepared for registration (kd-tree, covariances).
    pub prepared: PreparedCloud,
}

/// Median depth (z) of a cloud, metres.
pub fn median_depth(cloud: &PointCloud) -> Option<f32> {
    let mut depths: Vec<f32> = cloud.positions.iter().map(|p| p.z).filter(|z| z.is_finite()).collect();
    if depths.is_empty() {
        return None;
    }
    let mid = depths.len() / 2;
    let (_, median, _) = depths.select_nth_unstable_by(mid, f32::total_cmp);
    Some(*median)
}

/// A registration voxel suited to the scene: the median depth / 60, clamped to 2 cm .. 1 m.
/// Stereo depth noise grows with depth, so far scenes get coarser voxels.
pub fn voxel_from_depth(cloud: &PointCloud) -> f32 {
    median_depth(cloud).map_or(0.1, |m| (m / 60.0).clamp(0.02, 1.0))
}

/// Up to `max` keyframes nearest to `current` (by position, nearest first) among those at
/// least `min_gap` keyframes older and within `radius_m`.
pub fn nearest_candidates(
    keyframes: &[Keyframe],
    current: usize,
    min_gap: usize,
    radius_m: f64,
    max: usize,
) -> Vec<usize> {
    let Some(here) = keyframes.get(current).map(|k| k.T_world_keyframe.translation.vector) else {
        return Vec::new();
    };
    let mut near: Vec<(usize, f64)> = keyframes
        .iter()
        .enumerate()
        .filter(|(i, _)| i + min_gap.max(1) <= current)
        .map(|(i, kf)| (i, (kf.T_world_keyframe.translation.vector - here).norm()))
        .filter(|(_, d)| *d <= radius_m)
        .collect();
    near.sort_by(|a, b| a.1.total_cmp(&b.1));
    near.into_iter().take(max).map(|(i, _)| i).collect()
}
