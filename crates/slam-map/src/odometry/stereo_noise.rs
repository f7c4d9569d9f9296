//! Registration covariances that know how stereo measures depth.
//!
//! A stereo point at depth `z` is uncertain along its viewing ray by
//! `sigma_z = z^2 / (fx * b) * sigma_d` (`sigma_d`: disparity noise in pixels) and barely at all
//! across it. Generalised ICP's plane covariances (`s^2 (I - (1 - eps) n n^T)`, `s` the voxel)
//! know only the local surface; adding `sigma_r^2 r r^T` (`r` the unit ray, `sigma_r` the
//! range error) down-weights far points along their rays while they still constrain rotation.

use nalgebra::{Matrix3, Point3, Vector3};
use rayon::prelude::*;
use slam_cloud::PointCloud;
use slam_icp::covariance::{knn_covariances, regularise};

use crate::error::{Error, Result};

/// The stereo noise model of one rig.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StereoNoise {
    /// `fx * baseline`, pixel-metres.
    pub focal_baseline: f64,
    /// Disparity noise, pixels (1 sigma); 0 keeps plain plane covariances.
    pub disparity_sigma_px: f64,
    /// Tangent standard deviation of the plane covariance, metres (the voxel).
    pub plane_sigma_m: f64,
}

impl StereoNoise {
    /// Covariance of a point `p` (camera frame) with local surface normal `n`.
    pub fn covariance(&self, p: &Point3<f32>, n: &Vector3<f32>) -> Matrix3<f32> {
        let eps = f64::from(slam_icp::covariance::GICP_EPSILON);
        let s2 = self.plane_sigma_m * self.plane_sigma_m;
        let n = n.cast::<f64>();
        let plane = (Matrix3::identity() - n * n.transpose() * (1.0 - eps)) * s2;
        let v = p.coords.cast::<f64>();
        let range = v.norm();
        let modelled = self.disparity_sigma_px > 0.0 && range > 0.0 && v.z > 0.0 && self.focal_baseline > 0.0;
        if !modelled {
            return plane.cast::<f32>();
        }
        let r = v / range;
        // Range error = depth error * range / depth.
        let sigma_z = v.z * v.z / self.focal_baseline * self.disparity_sigma_px;
        let sigma_r = sigma_z * range / v.z;
        (plane + r * r.transpose() * (sigma_r * sigma_r)).cast::<f32>()
    }

    /// Sets normals and stereo covariances of a camera-frame cloud from its `k` nearest
    /// neighbours.
    pub fn annotate(&self, cloud: &mut PointCloud, k: usize) -> Result<()> {
        if cloud.len() < 3 {
            return Err(Error::InvalidSetting {
                name: "cloud",
                message: format!("{} points are too few for covariances; need at least 3", cloud.len()),
            });
        }
        let raw = knn_covariances(&cloud.positions, k.clamp(3, cloud.len()));
        let (normals, covariances): (Vec<Vector3<f32>>, Vec<Matrix3<f32>>) = raw
            .par_iter()
            .zip(cloud.positions.par_iter())
            .map(|(c, p)| {
                let (_, n) = regularise(c);
                (n, self.covariance(p, &n))
            })
            .unzip();
        cloud.normals = Some(normals);
        cloud.covariances = Some(covariances);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn far_points_are_uncertain_along_their_ray_only() {
        // KITTI-like rig: fx * b = 380 px m, 0.25 px disparity noise.
        let noise = StereoNoise { focal_baseline: 380.0, disparity_sigma_px: 0.25, plane_sigma_m: 0.2 };
        let n = Vector3::new(0.0, -1.0, 0.0); // a floor
        let p = Point3::new(3.0, 1.6, 19.0);
        let c = noise.covariance(&p, &n).cast::<f64>();
        let v = p.coords.cast::<f64>();
        let r = v.normalize();
        // Along the ray: plane part + (z^2 / fb * sigma_d * range / z)^2, by hand.
        let sigma_r = 19.0 * 19.0 / 380.0 * 0.25 * v.norm() / 19.0;
        let plane_rr = 0.04 * (1.0 - (1.0 - 1e-3) * r.dot(&n.cast::<f64>()).powi(2));
        assert!(((r.transpose() * c * r)[0] - (plane_rr + sigma_r * sigma_r)).abs() < 1e-6);
        // Across the ray (perpendicular to r and in the floor plane): the plane part only.
        let across = r.cross(&n.cast::<f64>()).normalize();
        assert!(((across.transpose() * c * across)[0] - 0.04).abs() < 1e-6);
        // No noise: the plain GICP plane covariance (scaled).
        let plain = StereoNoise { disparity_sigma_px: 0.0, ..noise }.covariance(&p, &n).cast::<f64>();
        let expect = (Matrix3::identity() - n.cast::<f64>() * n.cast::<f64>().transpose() * (1.0 - 1e-3)) * 0.04;
        assert!((plain - expect).abs().max() < 1e-7);
    }
}
