//! Trajectory accuracy: ATE after alignment, RPE per frame step and per metre, KITTI-style
//! drift, final-pose error and path length, bundled by [`evaluate`].
//!
//! All poses are camera-to-world (`T_world_camera`, [`slam_camera::Pose`]); estimate and
//! ground truth are associated by index and must have the same length.

mod relative;
mod stats;
mod umeyama;

use nalgebra::{Isometry3, Point3};
use serde::Serialize;

pub use relative::{
    Drift, DriftAtLength, RelativeError, SEGMENT_LENGTH_TOLERANCE, cumulative_distances, default_drift_lengths, drift,
    path_length, rpe_per_distance, rpe_per_frames,
};
pub use stats::ErrorStats;
pub use umeyama::{Alignment, AlignmentTransform, umeyama};

use crate::error::Result;
use relative::{angle_deg, check_pair, relative_error};

/// What [`evaluate`] computes and how.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EvalSettings {
    /// Alignment applied before the absolute trajectory error.
    pub alignment: Alignment,
    /// Frame step of the per-frame RPE (1 = consecutive frames).
    pub rpe_step_frames: usize,
    /// Ground-truth path distance of the per-distance RPE pairs, metres.
    pub rpe_distance_m: f64,
    /// Drift sub-sequence lengths, metres; `None` = [`default_drift_lengths`] of the gt path.
    pub drift_lengths_m: Option<Vec<f64>>,
    /// Frames between the first frames of consecutive drift segments (KITTI's devkit uses 10).
    pub drift_step_frames: usize,
    /// Divide drift by the nominal length (KITTI devkit) instead of the segment's gt path.
    pub drift_divide_by_nominal: bool,
}

impl Default for EvalSettings {
    fn default() -> Self {
        Self {
            alignment: Alignment::Se3,
            rpe_step_frames: 1,
            rpe_distance_m: 1.0,
            drift_lengths_m: None,
            drift_step_frames: 1,
            drift_divide_by_nominal: false,
        }
    }
}

/// Absolute trajectory error (positions) after alignment.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Ate {
    /// The alignment mode used.
    pub alignment: Alignment,
    /// The transform applied to the estimate (`p_gt ≈ scale * R * p_est + t`).
    pub transform: AlignmentTransform,
    /// Position error statistics after alignment, metres.
    pub translation_m: ErrorStats,
}

/// Error of the last pose relative to the first (both trajectories anchored at frame 0).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct FinalPoseError {
    /// Translation error, metres.
    pub translation_m: f64,
    /// Rotation error, degrees.
    pub rotation_deg: f64,
    /// Translation error as a percentage of the ground-truth path length (0 for a path of zero
    /// length): the end-point drift, the measure of the original work's 7-9 %.
    pub translation_pct_of_path: f64,
}

/// Every trajectory metric of one run; serialises to JSON for `report.json`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TrajectoryMetrics {
    /// Number of poses compared.
    pub frames: usize,
    /// Ground-truth path length, metres.
    pub path_length_gt_m: f64,
    /// Estimated path length, metres (unaligned, unscaled).
    pub path_length_estimate_m: f64,
    /// Absolute trajectory error.
    pub ate: Ate,
    /// RPE over `rpe_step_frames` (metres, degrees).
    pub rpe_per_frames: RelativeError,
    /// Frame step used for `rpe_per_frames`.
    pub rpe_step_frames: usize,
    /// RPE over `rpe_distance_m` of path, per metre (m/m, deg/m).
    pub rpe_per_distance: RelativeError,
    /// Path distance used for `rpe_per_distance`, metres.
    pub rpe_distance_m: f64,
    /// KITTI-style drift.
    pub drift: Drift,
    /// Error of the final pose relative to the first.
    pub final_pose: FinalPoseError,
}

/// Aligns `estimate` to `gt` (positions) with the requested mode.
pub fn align(estimate: &[Isometry3<f64>], gt: &[Isometry3<f64>], alignment: Alignment) -> Result<AlignmentTransform> {
    check_pair("trajectory alignment", estimate, gt, if alignment == Alignment::None { 1 } else { 2 })?;
    if alignment == Alignment::None {
        return Ok(AlignmentTransform::identity());
    }
    let src: Vec<Point3<f64>> = estimate.iter().map(|p| Point3::from(p.translation.vector)).collect();
    let dst: Vec<Point3<f64>> = gt.iter().map(|p| Point3::from(p.translation.vector)).collect();
    umeyama(&src, &dst, alignment == Alignment::Sim3)
}

/// Absolute trajectory error of positions after `alignment` (needs 1 pose for `None`, 2 otherwise).
pub fn ate(estimate: &[Isometry3<f64>], gt: &[Isometry3<f64>], alignment: Alignment) -> Result<Ate> {
    let transform = align(estimate, gt, alignment)?;
    let mut errors: Vec<f64> = estimate
        .iter()
        .zip(gt)
        .map(|(e, g)| {
            (transform.transform_point(&Point3::from(e.translation.vector)).coords - g.translation.vector).norm()
        })
        .collect();
    Ok(Ate { alignment, transform, translation_m: ErrorStats::from_errors(&mut errors) })
}

/// Error of the motion from the first to the last pose (needs 2 poses).
pub fn final_pose_error(estimate: &[Isometry3<f64>], gt: &[Isometry3<f64>]) -> Result<FinalPoseError> {
    check_pair("final pose error", estimate, gt, 2)?;
    let last = estimate.len() - 1;
    let e = relative_error(&estimate[0], &estimate[last], &gt[0], &gt[last]);
    let translation_m = e.translation.vector.norm();
    let path_m = path_length(gt);
    let translation_pct_of_path = if path_m > 0.0 { 100.0 * translation_m / path_m } else { 0.0 };
    Ok(FinalPoseError { translation_m, rotation_deg: angle_deg(&e), translation_pct_of_path })
}

/// Computes every metric of [`TrajectoryMetrics`] (needs at least 2 poses, more than
/// `rpe_step_frames`).
pub fn evaluate(
    estimate: &[Isometry3<f64>],
    gt: &[Isometry3<f64>],
    settings: &EvalSettings,
) -> Result<TrajectoryMetrics> {
    check_pair("trajectory evaluation", estimate, gt, 2)?;
    let path_length_gt_m = path_length(gt);
    let lengths = match &settings.drift_lengths_m {
        Some(l) => l.clone(),
        None => default_drift_lengths(path_length_gt_m),
    };
    Ok(TrajectoryMetrics {
        frames: estimate.len(),
        path_length_gt_m,
        path_length_estimate_m: path_length(estimate),
        ate: ate(estimate, gt, settings.alignment)?,
        rpe_per_frames: rpe_per_frames(estimate, gt, settings.rpe_step_frames)?,
        rpe_step_frames: settings.rpe_step_frames,
        rpe_per_distance: rpe_per_distance(estimate, gt, settings.rpe_distance_m)?,
        rpe_distance_m: settings.rpe_distance_m,
        drift: drift(estimate, gt, &lengths, settings.drift_step_frames, settings.drift_divide_by_nominal)?,
        final_pose: final_pose_error(estimate, gt)?,
    })
}

#[cfg(test)]
mod tests;
