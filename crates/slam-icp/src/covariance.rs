//! Per-point covariances and normals from the k nearest neighbours in a kd-tree.
//!
//! The regularisation (plane-to-plane model) belongs to registration; the neighbourhood
//! statistics come from slam-cloud.

use nalgebra::{Matrix3, Point3, Vector3};
use rayon::prelude::*;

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
        knn.scatter_from_leaf_order(found, &mut covs);
        return (covs, None);
    }
    let found = knn.map_all_in_leaf_order(k, (Matrix3::identity(), (0.0f32, [u32::MAX; MAX_LISTED])), |_, nbrs| {
        (covariance(nbrs), listed(nbrs, k))
    });
    knn.scatter_from_leaf_order(found.iter().map(|&(cov, _)| cov), &mut covs);
    let hoods = Neighbourhoods::from_leaf_order(k, points.len(), found.into_iter().map(|(_, list)| list), knn);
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

/// Covariances regularised per rayon task.
const REGULARISE_CHUNK: usize = 512;

/// [`regularise`] of every raw covariance, on rayon: `(regularised covariances, normals)`.
/// Where the CPU has AVX-512F, eight at a time in f64 lanes with the same operations in the
/// same order, so the results are bit for bit those of [`regularise`].
pub fn regularise_all(raw: &[Matrix3<f32>]) -> (Vec<Matrix3<f32>>, Vec<Vector3<f32>>) {
    let mut covs = vec![Matrix3::identity(); raw.len()];
    let mut normals = vec![Vector3::z(); raw.len()];
    #[cfg(target_arch = "x86_64")]
    let lanes = std::arch::is_x86_feature_detected!("avx512f");
    raw.par_chunks(REGULARISE_CHUNK)
        .zip(covs.par_chunks_mut(REGULARISE_CHUNK))
        .zip(normals.par_chunks_mut(REGULARISE_CHUNK))
        .for_each(|((raw, covs), normals)| {
            #[cfg(target_arch = "x86_64")]
            if lanes {
                // SAFETY: AVX-512F was detected above.
                unsafe { crate::regularise_avx512::regularise_into(raw, covs, normals) };
                return;
            }
            for ((c, cov), normal) in raw.iter().zip(covs.iter_mut()).zip(normals.iter_mut()) {
                (*cov, *normal) = regularise(c);
            }
        });
    (covs, normals)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Rotation3;

    /// The batch gives exactly the per-matrix results: planes, lines, blobs, diagonal and zero
    /// matrices, with counts that leave a short last batch.
    #[test]
    fn the_batch_regularises_bit_for_bit_as_one_at_a_time() {
        let mut state = 99u64;
        let mut next = move || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((state >> 11) as f64 / (1u64 << 53) as f64) as f32
        };
        let mut raw = Vec::new();
        for i in 0..2_000 {
            let spread = match i % 5 {
                0 => [1.0, 0.8, 1e-4],
                1 => [1.0, 1e-3, 1e-3],
                2 => [0.5, 0.5, 0.5],
                3 => [next(), next(), next() * 1e-2],
                _ => [1e-3 * next(), 2e-3, 4e-3 * next()],
            };
            let rot = Rotation3::from_euler_angles(next() * 6.0, next() * 6.0, next() * 6.0);
            let d = Matrix3::from_diagonal(&Vector3::new(spread[0], spread[1], spread[2]));
            raw.push(if i % 7 == 6 { d } else { rot.matrix() * d * rot.matrix().transpose() });
        }
        raw.push(Matrix3::zeros());
        raw.push(Matrix3::identity());
        raw.push(Matrix3::from_diagonal(&Vector3::new(3.0, 1.0, 2.0)));
        for len in [0, 1, 7, 8, 9, raw.len()] {
            let (covs, normals) = regularise_all(&raw[..len]);
            for (i, c) in raw[..len].iter().enumerate() {
                let (want_cov, want_normal) = regularise(c);
                assert_eq!(covs[i], want_cov, "matrix {i} of {len}");
                assert_eq!(normals[i], want_normal, "matrix {i} of {len}");
            }
        }
    }
}
