//! Per-point covariances and normals from the k nearest neighbours in a kd-tree.
//!
//! The regularisation (plane-to-plane model) belongs to registration; the neighbourhood
//! statistics come from slam-cloud.

use nalgebra::{Matrix3, Point3, Vector3};

use crate::neighbourhoods::{MAX_LISTED, Neighbourhoods, listed};

/// Eigenvalue given to the normal direction of a regularised covariance (the two tangent
/// directions get 1): the plane-to-plane model of generalised ICP.
pub const GICP_EPSILON: f32 = 1e-3;

/// Raw (unregularised) covariance of the `k` nearest neighbours of every point (identity
/// where fewer than three neighbours exist).
///
/// The neighbours come from slam-cloud's allocation-free k-NN tree walked in leaf order
/// (about 1.5x faster here than kiddo's k-NN queries for k = 10).
pub fn knn_covariances(points: &[Point3<f32>], k: usize) -> Vec<Matrix3<f32>> {
    knn_covariances_and_neighbourhoods(points, k, false).0
}

/// [`knn_covariances`] and, when `lists` is set and `k <= MAX_LISTED`, every point's
/// [`Neighbourhoods`] list.
pub fn knn_covariances_and_neighbourhoods(
    points: &[Point3<f32>],
    k: usize,
    lists: bool,
) -> (Vec<Matrix3<f32>>, Option<Neighbourhoods>) {
    let Ok(knn) = slam_cloud::KnnTree::build(points) else { return (vec![Matrix3::identity(); points.len()], None) };
    let covariance = |nbrs: &[slam_cloud::Neighbour]| {
        slam_cloud::normals::neighbourhood_stats(points, nbrs).map_or(Matrix3::identity(), |(_, c)| c.cast::<f32>())
    };
    // Results in the tree's leaf order, scattered straight into the per-point arrays (no
    // reordered copy of the combined results, no unzip).
    let mut covs = vec![Matrix3::identity(); points.len()];
    if !lists || k > MAX_LISTED {
        let found = knn.map_all_in_leaf_order(k, Matrix3::identity(), |_, nbrs| covariance(nbrs));
        for (cov, &i) in found.into_iter().zip(knn.leaf_order()) {
            if let Some(slot) = covs.get_mut(i as usize) {
                *slot = cov;
            }
        }
        return (covs, None);
    }
    let found = knn.map_all_in_leaf_order(k, (Matrix3::identity(), (0.0f32, [u32::MAX; MAX_LISTED])), |_, nbrs| {
        (covariance(nbrs), listed(nbrs, k))
    });
    let mut hoods = Neighbourhoods::unlisted(k, points.len());
    for ((cov, list), &i) in found.into_iter().zip(knn.leaf_order()) {
        if let Some(slot) = covs.get_mut(i as usize) {
            *slot = cov;
        }
        hoods.set(i as usize, list);
    }
    hoods.tree = Some(knn);
    (covs, Some(hoods))
}

/// Regularised covariance `V diag(1, 1, eps) V^T = I - (1 - eps) n n^T` and unit normal `n`
/// (eigenvector of the smallest eigenvalue, closed form) of a raw covariance.
pub fn regularise(cov: &Matrix3<f32>) -> (Matrix3<f32>, Vector3<f32>) {
    let c = cov.cast::<f64>();
    let lambda = slam_cloud::eigen3::smallest_symmetric_eigenvalue(&c);
    let n = slam_cloud::eigen3::symmetric_eigenvector(&c, lambda);
    let n = if n.iter().all(|v| v.is_finite()) && n.norm() > 0.5 { n.normalize() } else { Vector3::z() };
    let reg = Matrix3::identity() - n * n.transpose() * (1.0 - GICP_EPSILON as f64);
    (reg.cast::<f32>(), n.cast::<f32>())
}
