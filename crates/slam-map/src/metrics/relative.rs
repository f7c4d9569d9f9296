//! Relative errors: RPE over frame steps and path distances, and KITTI-style drift.

use nalgebra::{Isometry3, Translation3};
use serde::Serialize;

use super::stats::ErrorStats;
use crate::error::{Error, Result};

/// Translation and rotation statistics of relative pose errors.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct RelativeError {
    /// Translation error of each pair, metres (per metre of path for [`rpe_per_distance`]).
    pub translation: ErrorStats,
    /// Rotation error of each pair, degrees (per metre of path for [`rpe_per_distance`]).
    pub rotation_deg: ErrorStats,
}

/// Drift over sub-sequences of one length.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct DriftAtLength {
    /// Nominal sub-sequence length, metres of ground-truth path.
    pub length_m: f64,
    /// Mean translational error, percent of the segment length.
    pub translation_pct: f64,
    /// Mean rotational error, degrees per metre.
    pub rotation_deg_per_m: f64,
    /// Number of sub-sequences of this length.
    pub segments: usize,
}

/// KITTI-style drift averaged over all sub-sequences of all lengths.
#[derive(Debug, Clone, PartialEq, Default, Serialize)]
pub struct Drift {
    /// Mean translational error over all segments, percent.
    pub translation_pct: f64,
    /// Mean rotational error over all segments, degrees per metre.
    pub rotation_deg_per_m: f64,
    /// Total number of segments averaged.
    pub segments: usize,
    /// The same per nominal length (lengths without any segment have `segments == 0`).
    pub per_length: Vec<DriftAtLength>,
}

/// Rotation angle of a rigid transform, degrees.
pub(crate) fn angle_deg(t: &Isometry3<f64>) -> f64 {
    t.rotation.angle().to_degrees()
}

/// `(T_gt_i^-1 T_gt_j)^-1 (T_est_i^-1 T_est_j)`: the error of the estimated motion i -> j.
pub(crate) fn relative_error(
    est_i: &Isometry3<f64>,
    est_j: &Isometry3<f64>,
    gt_i: &Isometry3<f64>,
    gt_j: &Isometry3<f64>,
) -> Isometry3<f64> {
    let d_gt = gt_i.inv_mul(gt_j);
    let d_est = est_i.inv_mul(est_j);
    d_gt.inv_mul(&d_est)
}

/// Cumulative path length at each pose (first entry 0), metres.
pub fn cumulative_distances(poses: &[Isometry3<f64>]) -> Vec<f64> {
    let mut out = Vec::with_capacity(poses.len());
    let mut acc = 0.0;
    for (k, p) in poses.iter().enumerate() {
        if k > 0 {
            acc += (p.translation.vector - poses[k - 1].translation.vector).norm();
        }
        out.push(acc);
    }
    out
}

/// Total path length of a trajectory, metres.
pub fn path_length(poses: &[Isometry3<f64>]) -> f64 {
    cumulative_distances(poses).last().copied().unwrap_or(0.0)
}

/// Pose at fractional frame index `k + f` (`0 <= f < 1`): translation lerped, rotation slerped.
fn interpolate(poses: &[Isometry3<f64>], k: usize, f: f64) -> Option<Isometry3<f64>> {
    let a = poses.get(k)?;
    if f <= 0.0 {
        return Some(*a);
    }
    let b = poses.get(k + 1)?;
    let t = a.translation.vector.lerp(&b.translation.vector, f);
    // 180° apart there is no unique slerp: take the nearer endpoint.
    let r = a.rotation.try_slerp(&b.rotation, f, 1e-9).unwrap_or(if f < 0.5 { a.rotation } else { b.rotation });
    Some(Isometry3::from_parts(Translation3::from(t), r))
}

/// Relative pose error over frame pairs `(i, i + step_frames)`: translation in metres,
/// rotation in degrees. Inputs must have equal length (checked by the caller).
pub fn rpe_per_frames(estimate: &[Isometry3<f64>], gt: &[Isometry3<f64>], step_frames: usize) -> Result<RelativeError> {
    if step_frames == 0 {
        return Err(Error::setting("rpe_step_frames", "must be at least 1 frame"));
    }
    check_pair("relative pose error", estimate, gt, step_frames + 1)?;
    let n = estimate.len() - step_frames;
    let mut trans = Vec::with_capacity(n);
    let mut rot = Vec::with_capacity(n);
    for i in 0..n {
        let e = relative_error(&estimate[i], &estimate[i + step_frames], &gt[i], &gt[i + step_frames]);
        trans.push(e.translation.vector.norm());
        rot.push(angle_deg(&e));
    }
    Ok(RelativeError {
        translation: ErrorStats::from_errors(&mut trans),
        rotation_deg: ErrorStats::from_errors(&mut rot),
    })
}

/// Relative pose error over pairs separated by `distance_m` of ground-truth path, divided by
/// `distance_m` (metres per metre, degrees per metre).
///
/// From every frame `i` the partner is the fractional frame index where the cumulative
/// ground-truth path reaches `dist[i] + distance_m`; both trajectories are interpolated at that
/// index (translation linear, rotation slerp). Pairs running past the end are skipped, so a
/// trajectory shorter than `distance_m` gives empty statistics.
pub fn rpe_per_distance(estimate: &[Isometry3<f64>], gt: &[Isometry3<f64>], distance_m: f64) -> Result<RelativeError> {
    if !(distance_m.is_finite() && distance_m > 0.0) {
        return Err(Error::setting("rpe_distance_m", format!("must be a positive length in metres, got {distance_m}")));
    }
    check_pair("relative pose error per distance", estimate, gt, 2)?;
    let dist = cumulative_distances(gt);
    let mut trans = Vec::with_capacity(gt.len());
    let mut rot = Vec::with_capacity(gt.len());
    let mut k = 0;
    for i in 0..gt.len() {
        let target = dist[i] + distance_m;
        k = k.max(i);
        while k + 1 < dist.len() && dist[k + 1] < target {
            k += 1;
        }
        if k + 1 >= dist.len() {
            break; // no later pair reaches the distance
        }
        let span = dist[k + 1] - dist[k];
        let f = if span > 0.0 { ((target - dist[k]) / span).clamp(0.0, 1.0) } else { 1.0 };
        let (Some(gt_j), Some(est_j)) = (interpolate(gt, k, f), interpolate(estimate, k, f)) else {
            break;
        };
        let e = relative_error(&estimate[i], &est_j, &gt[i], &gt_j);
        trans.push(e.translation.vector.norm() / distance_m);
        rot.push(angle_deg(&e) / distance_m);
    }
    Ok(RelativeError {
        translation: ErrorStats::from_errors(&mut trans),
        rotation_deg: ErrorStats::from_errors(&mut rot),
    })
}

/// Relative margin within which a segment's ground-truth distance counts as equal to its
/// nominal length in [`drift`] (far above the round-off of summed steps, far below a step).
pub const SEGMENT_LENGTH_TOLERANCE: f64 = 1e-9;

/// Default drift lengths for a ground-truth path of `total_m` metres: multiples of a round
/// step (1, 2 or 5 times a power of ten, the largest not above a fifth of the path), strictly
/// shorter than the path. A ~60 m clip gives 10, 20, 30, 40, 50 m; 10 m gives 2, 4, 6, 8 m.
pub fn default_drift_lengths(total_m: f64) -> Vec<f64> {
    if !(total_m.is_finite() && total_m > 0.0) {
        return Vec::new();
    }
    let fifth = total_m / 5.0;
    let decade = 10f64.powf(fifth.log10().floor());
    let step = [5.0, 2.0, 1.0].iter().map(|m| m * decade).find(|s| *s <= fifth * (1.0 + 1e-12)).unwrap_or(decade);
    (1..).map(|k| k as f64 * step).take_while(|l| *l < total_m * (1.0 - 1e-12)).take(100).collect()
}

/// KITTI-style drift: for every first frame (every `step_frames`) and every length, the segment
/// ends at the first frame whose ground-truth path distance exceeds the length; the error of
/// the estimated motion over the segment is divided by the segment's ground-truth path length
/// (or by the nominal length with `divide_by_nominal`, as the KITTI devkit does).
///
/// A distance within [`SEGMENT_LENGTH_TOLERANCE`] (relative) of the length does not exceed it:
/// on a path of equal steps the lengths are often exact multiples of the step, and the
/// round-off of the summed steps would otherwise decide which frame ends a segment (the same
/// trajectory scored against poses read from a file and against the same poses computed in
/// memory gave 1.116 % and 1.145 %).
pub fn drift(
    estimate: &[Isometry3<f64>],
    gt: &[Isometry3<f64>],
    lengths_m: &[f64],
    step_frames: usize,
    divide_by_nominal: bool,
) -> Result<Drift> {
    if step_frames == 0 {
        return Err(Error::setting("drift_step_frames", "must be at least 1 frame"));
    }
    if let Some(bad) = lengths_m.iter().find(|l| !(l.is_finite() && **l > 0.0)) {
        return Err(Error::setting("drift_lengths_m", format!("lengths must be positive metres, got {bad}")));
    }
    check_pair("drift", estimate, gt, 2)?;
    let dist = cumulative_distances(gt);
    let mut per_length = Vec::with_capacity(lengths_m.len());
    let (mut sum_t, mut sum_r, mut total) = (0.0, 0.0, 0usize);
    for &len in lengths_m {
        let (mut st, mut sr, mut count) = (0.0, 0.0, 0usize);
        let mut last = 0;
        for first in (0..gt.len()).step_by(step_frames) {
            last = last.max(first);
            while last < dist.len() && dist[last] - dist[first] <= len * (1.0 + SEGMENT_LENGTH_TOLERANCE) {
                last += 1;
            }
            if last >= dist.len() {
                break;
            }
            let seg = if divide_by_nominal { len } else { dist[last] - dist[first] };
            let e = relative_error(&estimate[first], &estimate[last], &gt[first], &gt[last]);
            st += e.translation.vector.norm() / seg;
            sr += angle_deg(&e) / seg;
            count += 1;
        }
        sum_t += st;
        sum_r += sr;
        total += count;
        let c = count.max(1) as f64;
        per_length.push(DriftAtLength {
            length_m: len,
            translation_pct: 100.0 * st / c,
            rotation_deg_per_m: sr / c,
            segments: count,
        });
    }
    let c = total.max(1) as f64;
    Ok(Drift { translation_pct: 100.0 * sum_t / c, rotation_deg_per_m: sum_r / c, segments: total, per_length })
}

/// Checks equal lengths, a minimum count and finite poses.
pub(crate) fn check_pair(
    what: &'static str,
    estimate: &[Isometry3<f64>],
    gt: &[Isometry3<f64>],
    needed: usize,
) -> Result<()> {
    if estimate.len() != gt.len() {
        return Err(Error::LengthMismatch { what, estimate: estimate.len(), ground_truth: gt.len() });
    }
    if estimate.len() < needed {
        return Err(Error::TooFewPoses { what, needed, got: estimate.len() });
    }
    for (i, (e, g)) in estimate.iter().zip(gt).enumerate() {
        let finite = |p: &Isometry3<f64>| {
            p.translation.vector.iter().all(|v| v.is_finite()) && p.rotation.coords.iter().all(|v| v.is_finite())
        };
        if !finite(e) || !finite(g) {
            return Err(Error::NonFinite { what, index: i });
        }
    }
    Ok(())
}
