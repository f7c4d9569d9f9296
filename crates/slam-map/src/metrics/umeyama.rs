//! Closed-form least-squares alignment of two point sets (Umeyama 1991), with or without scale.

use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use serde::Serialize;

use crate::error::{Error, Result};

/// How an estimated trajectory is aligned to the ground truth before absolute errors are taken.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub enum Alignment {
    /// Compare as given (both trajectories already share the world frame).
    None,
    /// Best rigid transform (rotation + translation).
    #[default]
    Se3,
    /// Best similarity (rotation + translation + uniform scale), for scale-ambiguous estimates.
    Sim3,
}

/// A similarity transform `p_gt = scale * (R * p_est) + t`, as found by [`umeyama`].
#[allow(non_snake_case)]
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct AlignmentTransform {
    /// Rotation and translation (`T_gt_estimate` with the scale applied before the translation).
    pub T_gt_estimate: Isometry3<f64>,
    /// Uniform scale (1 for [`Alignment::None`] and [`Alignment::Se3`]).
    pub scale: f64,
}

impl AlignmentTransform {
    /// The identity (no alignment).
    pub fn identity() -> Self {
        Self { T_gt_estimate: Isometry3::identity(), scale: 1.0 }
    }

    /// Maps a point from the estimate frame into the ground-truth frame.
    pub fn transform_point(&self, p_est: &Point3<f64>) -> Point3<f64> {
        let r = self.T_gt_estimate.rotation;
        Point3::from(r * p_est.coords * self.scale + self.T_gt_estimate.translation.vector)
    }

    /// Maps a camera-to-world pose of the estimate into the ground-truth world frame.
    ///
    /// The rotation is composed; the position is scaled, so the result is again a rigid pose.
    pub fn transform_pose(&self, pose_est: &Isometry3<f64>) -> Isometry3<f64> {
        let position = self.transform_point(&Point3::from(pose_est.translation.vector));
        Isometry3::from_parts(Translation3::from(position.coords), self.T_gt_estimate.rotation * pose_est.rotation)
    }
}

/// Least-squares `target ≈ scale * R * source + t` over paired points (Umeyama's closed form).
///
/// The rotation comes from the SVD of the cross-covariance with the reflection guard (the
/// smallest singular direction flipped when `det(U V^T) < 0`), so `R` is always proper.
/// `with_scale = false` fixes the scale to 1. Needs at least 2 pairs; with collinear points
/// the rotation about the common line is arbitrary (the residuals are not).
/// Errors on unequal lengths, non-finite coordinates, or (with scale) a source with no spread.
pub fn umeyama(source: &[Point3<f64>], target: &[Point3<f64>], with_scale: bool) -> Result<AlignmentTransform> {
    const WHAT: &str = "umeyama alignment";
    if source.len() != target.len() {
        return Err(Error::LengthMismatch { what: WHAT, estimate: source.len(), ground_truth: target.len() });
    }
    if source.len() < 2 {
        return Err(Error::TooFewPoses { what: WHAT, needed: 2, got: source.len() });
    }
    for (i, (s, t)) in source.iter().zip(target).enumerate() {
        if !s.coords.iter().chain(t.coords.iter()).all(|v| v.is_finite()) {
            return Err(Error::NonFinite { what: WHAT, index: i });
        }
    }
    let n = source.len() as f64;
    let mean_s = source.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / n;
    let mean_t = target.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / n;
    let mut cross = Matrix3::zeros();
    let mut var_s = 0.0;
    for (s, t) in source.iter().zip(target) {
        let ds = s.coords - mean_s;
        let dt = t.coords - mean_t;
        cross += dt * ds.transpose();
        var_s += ds.norm_squared();
    }
    cross /= n;
    var_s /= n;

    let svd = cross.svd(true, true);
    let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
        return Err(Error::Solver { what: WHAT, message: "SVD of the cross-covariance did not converge".into() });
    };
    let sv = svd.singular_values;
    let mut sign = Vector3::new(1.0, 1.0, 1.0);
    if (u * v_t).determinant() < 0.0 {
        // Flip the direction of the smallest singular value: the best proper rotation.
        let mut smallest = 0;
        for k in 1..3 {
            if sv[k] < sv[smallest] {
                smallest = k;
            }
        }
        sign[smallest] = -1.0;
    }
    let rotation = u * Matrix3::from_diagonal(&sign) * v_t;
    let scale = if with_scale {
        let spread = sv.component_mul(&sign).sum();
        if var_s <= f64::EPSILON * (1.0 + mean_s.norm_squared()) || spread <= 0.0 {
            return Err(Error::degenerate(
                WHAT,
                "the estimated positions do not spread (all equal); scale is undefined",
            ));
        }
        spread / var_s
    } else {
        1.0
    };
    // Closed form (Shepperd): the SVD product is orthonormal; nalgebra's iterative
    // `from_matrix` can fail to terminate on exact inputs such as the identity.
    let rotation = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(rotation));
    let translation = mean_t - rotation * mean_s * scale;
    Ok(AlignmentTransform { T_gt_estimate: Isometry3::from_parts(Translation3::from(translation), rotation), scale })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cloud() -> Vec<Point3<f64>> {
        vec![
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(1.0, 0.0, 0.0),
            Point3::new(0.0, 2.0, 0.0),
            Point3::new(0.0, 0.0, 3.0),
            Point3::new(1.0, -1.0, 0.5),
        ]
    }

    #[test]
    fn recovers_known_similarity() {
        let r = UnitQuaternion::from_euler_angles(0.3, -0.7, 1.1);
        let t = Vector3::new(2.0, -1.0, 0.5);
        let src = cloud();
        let dst: Vec<_> = src.iter().map(|p| Point3::from(r * p.coords * 2.0 + t)).collect();
        let a = umeyama(&src, &dst, true).unwrap();
        assert!((a.scale - 2.0).abs() < 1e-12);
        assert!(a.T_gt_estimate.rotation.angle_to(&r) < 1e-12);
        assert!((a.T_gt_estimate.translation.vector - t).norm() < 1e-12);
        let rigid =
            umeyama(&src, &dst.iter().map(|p| Point3::from((p.coords - t) / 2.0 + t)).collect::<Vec<_>>(), false)
                .unwrap();
        assert_eq!(rigid.scale, 1.0);
        assert!(rigid.T_gt_estimate.rotation.angle_to(&r) < 1e-12);
    }

    #[test]
    fn mirrored_target_still_gives_a_proper_rotation() {
        let src = cloud();
        let dst: Vec<_> = src.iter().map(|p| Point3::new(-p.x, p.y, p.z)).collect();
        let a = umeyama(&src, &dst, false).unwrap();
        let m = a.T_gt_estimate.rotation.to_rotation_matrix();
        assert!((m.matrix().determinant() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn rejects_bad_input() {
        let src = cloud();
        assert!(matches!(umeyama(&src, &src[..4], false), Err(Error::LengthMismatch { .. })));
        assert!(matches!(umeyama(&src[..1], &src[..1], false), Err(Error::TooFewPoses { .. })));
        let same = vec![Point3::new(1.0, 1.0, 1.0); 4];
        assert!(matches!(umeyama(&same, &src[..4], true), Err(Error::Degenerate { .. })));
        let mut nan = src.clone();
        nan[2].y = f64::NAN;
        assert!(matches!(umeyama(&nan, &src, false), Err(Error::NonFinite { index: 2, .. })));
    }
}
