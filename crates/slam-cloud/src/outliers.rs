//! Outlier removal in 3-D: statistical (k-NN mean distance) and radius (neighbour count).

use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::neighbours::NeighbourIndex;
use crate::point_cloud::PointCloud;

/// Indices of the points to keep under the statistical test: for each point the mean
/// distance to its `k` nearest neighbours (itself excluded) is computed; points whose mean
/// exceeds `global mean + std_ratio * global std` are outliers. A point whose mean is zero
/// (more than `k` copies of one position, such as a scanner's pile of no-return points at the
/// origin) is dropped too and left out of the statistics, as Open3D does. Non-finite points
/// are never kept. Indices are ascending.
pub fn statistical_outlier_indices(cloud: &PointCloud, k: usize, std_ratio: f32) -> Result<Vec<usize>> {
    cloud.validate()?;
    if k == 0 || !std_ratio.is_finite() {
        return Err(Error::invalid(format!(
            "statistical outlier removal needs k >= 1 and a finite std_ratio, got k = {k}, std_ratio = {std_ratio}"
        )));
    }
    if cloud.is_empty() {
        return Ok(Vec::new());
    }
    let index = NeighbourIndex::build(&cloud.positions)?;
    let mean_dist: Vec<f32> = index.map_all(k + 1, f32::NAN, |i, nbrs| {
        let (sum, n) = nbrs
            .iter()
            .filter(|nb| nb.index != i)
            .take(k)
            .fold((0.0f64, 0usize), |(s, n), nb| (s + f64::from(nb.distance_sq_m2.sqrt()), n + 1));
        if n == 0 { f32::NAN } else { (sum / n as f64) as f32 }
    });
    let usable = |d: f32| d.is_finite() && d > 0.0;
    let finite: Vec<f64> = mean_dist.iter().filter(|&&d| usable(d)).map(|&d| f64::from(d)).collect();
    if finite.is_empty() {
        return Ok(Vec::new());
    }
    let mean = finite.iter().sum::<f64>() / finite.len() as f64;
    let var = finite.iter().map(|d| (d - mean).powi(2)).sum::<f64>() / (finite.len().max(2) - 1) as f64;
    let threshold = mean + f64::from(std_ratio) * var.sqrt();
    Ok(mean_dist.iter().enumerate().filter(|&(_, &d)| usable(d) && f64::from(d) <= threshold).map(|(i, _)| i).collect())
}

/// Indices of the points with at least `min_neighbours` other points within `radius_m`
/// metres (inclusive). Non-finite points are never kept. Indices are ascending.
pub fn radius_outlier_indices(cloud: &PointCloud, radius_m: f32, min_neighbours: usize) -> Result<Vec<usize>> {
    cloud.validate()?;
    if !(radius_m.is_finite() && radius_m > 0.0) {
        return Err(Error::invalid(format!(
            "radius outlier removal needs a positive radius in metres, got {radius_m}"
        )));
    }
    if cloud.is_empty() {
        return Ok(Vec::new());
    }
    let index = NeighbourIndex::build(&cloud.positions)?;
    let keep: Vec<bool> = cloud
        .positions
        .par_iter()
        .with_min_len(256)
        .map(|p| p.coords.iter().all(|v| v.is_finite()) && index.count_within(p, radius_m) > min_neighbours)
        .collect();
    Ok(keep.iter().enumerate().filter(|(_, k)| **k).map(|(i, _)| i).collect())
}

/// The cloud without statistical outliers (see [`statistical_outlier_indices`]).
pub fn remove_statistical_outliers(cloud: &PointCloud, k: usize, std_ratio: f32) -> Result<PointCloud> {
    cloud.select(&statistical_outlier_indices(cloud, k, std_ratio)?)
}

/// The cloud without radius outliers (see [`radius_outlier_indices`]).
pub fn remove_radius_outliers(cloud: &PointCloud, radius_m: f32, min_neighbours: usize) -> Result<PointCloud> {
    cloud.select(&radius_outlier_indices(cloud, radius_m, min_neighbours)?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Point3;
    use rand::{Rng, SeedableRng};

    /// A 1 m square plane sampled at 1 cm plus `outliers` points scattered 0.2-1 m off it.
    fn plane_with_outliers(outliers: usize) -> (PointCloud, usize) {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let mut positions = Vec::new();
        for i in 0..100 {
            for j in 0..100 {
                positions.push(Point3::new(i as f32 * 0.01, j as f32 * 0.01, rng.random_range(-0.001..0.001)));
            }
        }
        let surface = positions.len();
        for _ in 0..outliers {
            let side = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
            positions.push(Point3::new(
                rng.random_range(0.0..1.0),
                rng.random_range(0.0..1.0),
                side * rng.random_range(0.2..1.0),
            ));
        }
        (PointCloud::from_positions(positions), surface)
    }

    #[test]
    fn statistical_removes_injected_outliers_and_keeps_the_surface() {
        let (cloud, surface) = plane_with_outliers(50);
        let kept = statistical_outlier_indices(&cloud, 10, 1.0).unwrap();
        let kept_surface = kept.iter().filter(|&&i| i < surface).count();
        let kept_outliers = kept.len() - kept_surface;
        assert_eq!(kept_outliers, 0, "outliers kept");
        assert!(kept_surface as f64 >= 0.98 * surface as f64, "only {kept_surface} of {surface} surface points kept");
        let filtered = remove_statistical_outliers(&cloud, 10, 1.0).unwrap();
        assert_eq!(filtered.len(), kept.len());
    }

    #[test]
    fn statistical_drops_a_pile_of_identical_points() {
        // A scanner's no-return points all sit at the origin: each has k neighbours at
        // distance zero, which is no evidence of a surface.
        let (mut cloud, surface) = plane_with_outliers(0);
        cloud.positions.extend(std::iter::repeat_n(Point3::new(0.5, 0.5, -2.0), 40));
        let kept = statistical_outlier_indices(&cloud, 10, 3.0).unwrap();
        assert!(kept.iter().all(|&i| i < surface), "the pile survived");
        // (The grid's border points have farther neighbours; a few of them go too.)
        assert!(kept.len() as f64 >= 0.95 * surface as f64, "{} of {surface} surface points kept", kept.len());
    }

    #[test]
    fn radius_removes_isolated_points_and_keeps_the_surface() {
        let (mut cloud, surface) = plane_with_outliers(50);
        cloud.positions.push(Point3::new(f32::NAN, 0.0, 0.0));
        // Within 2.5 cm a plane point has at least 12 others (corner of the 1 cm grid).
        let kept = radius_outlier_indices(&cloud, 0.025, 5).unwrap();
        assert_eq!(kept.len(), surface, "exactly the surface survives");
        assert!(kept.iter().all(|&i| i < surface));
        assert!(radius_outlier_indices(&cloud, 0.0, 5).is_err());
        assert!(statistical_outlier_indices(&cloud, 0, 1.0).is_err());
    }
}
