//! Per-point covariances and normals from the k nearest neighbours in a kd-tree.
//!
//! Computed here (not in the cloud crate) because the registration target needs its
//! kd-tree anyway: reusing it for the k-NN queries saves a second tree build.

use crate::kdtree::KdTree3;
use nalgebra::{Matrix3, Point3, Vector3};
use rayon::prelude::*;

/// Eigenvalue given to the normal direction of a regularised covariance (the two tangent
/// directions get 1): the plane-to-plane model of generalised ICP.
pub const GICP_EPSILON: f32 = 1e-3;

/// Raw (unregularised) covariance of the `k` nearest neighbours of every point.
pub fn knn_covariances(points: &[Point3<f32>], tree: &KdTree3, k: usize) -> Vec<Matrix3<f32>> {
    points
        .par_iter()
        .map_init(
            || Vec::with_capacity(k),
            |nbrs, p| {
                tree.nearest_k(&[p.x, p.y, p.z], k, nbrs);
                covariance_of(points, nbrs)
            },
        )
        .collect()
}

fn covariance_of(points: &[Point3<f32>], indices: &[u32]) -> Matrix3<f32> {
    let n = indices.len();
    if n < 3 {
        return Matrix3::identity();
    }
    let mut mean = Vector3::<f64>::zeros();
    let mut second = Matrix3::<f64>::zeros();
    for &i in indices {
        let Some(p) = points.get(i as usize) else { continue };
        let v = p.coords.cast::<f64>();
        mean += v;
        second += v * v.transpose();
    }
    let nf = n as f64;
    mean /= nf;
    let cov = second / nf - mean * mean.transpose();
    cov.cast::<f32>()
}

/// Regularised covariance `V diag(1, 1, eps) V^T = I - (1 - eps) n n^T` and unit normal `n`
/// (eigenvector of the smallest eigenvalue, closed form) of a raw covariance.
pub fn regularise(cov: &Matrix3<f32>) -> (Matrix3<f32>, Vector3<f32>) {
    let c = cov.cast::<f64>();
    let lambda = slam_cloud::eigen3::symmetric_eigenvalues(&c);
    let n = slam_cloud::eigen3::symmetric_eigenvector(&c, lambda[0]);
    let n = if n.iter().all(|v| v.is_finite()) && n.norm() > 0.5 { n.normalize() } else { Vector3::z() };
    let reg = Matrix3::identity() - n * n.transpose() * (1.0 - GICP_EPSILON as f64);
    (reg.cast::<f32>(), n.cast::<f32>())
}
