//! Point subsampling: uniform (every k-th point) and seeded random.

use rand::SeedableRng;
use rand::seq::index;

use crate::error::{Error, Result};
use crate::point_cloud::PointCloud;

/// Indices `0, every, 2*every, ...` below `len`.
pub fn uniform_indices(len: usize, every: usize) -> Result<Vec<usize>> {
    if every == 0 {
        return Err(Error::invalid("uniform sampling needs every >= 1 (1 keeps all points)"));
    }
    Ok((0..len).step_by(every).collect())
}

/// Every `every`-th point, starting with the first.
pub fn uniform_sample(cloud: &PointCloud, every: usize) -> Result<PointCloud> {
    cloud.select(&uniform_indices(cloud.len(), every)?)
}

/// `count` distinct indices below `len` drawn with a ChaCha8 generator seeded by `seed`,
/// ascending (so the sample keeps the input order). `count >= len` returns all indices.
pub fn random_indices(len: usize, count: usize, seed: u64) -> Vec<usize> {
    if count >= len {
        return (0..len).collect();
    }
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut picked = index::sample(&mut rng, len, count).into_vec();
    picked.sort_unstable();
    picked
}

/// A random subset of `count` points (see [`random_indices`]); the same seed gives the same subset.
pub fn random_sample(cloud: &PointCloud, count: usize, seed: u64) -> Result<PointCloud> {
    cloud.select(&random_indices(cloud.len(), count, seed))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uniform_and_random() {
        assert_eq!(uniform_indices(10, 3).unwrap(), vec![0, 3, 6, 9]);
        assert!(uniform_indices(10, 0).is_err());
        let a = random_indices(1000, 100, 42);
        assert_eq!(a.len(), 100);
        assert!(a.windows(2).all(|w| w[0] < w[1]), "distinct and ascending");
        assert!(a.iter().all(|&i| i < 1000));
        assert_eq!(a, random_indices(1000, 100, 42), "same seed, same subset");
        assert_ne!(a, random_indices(1000, 100, 43));
        assert_eq!(random_indices(5, 10, 1), vec![0, 1, 2, 3, 4]);
        // Roughly uniform: a quarter of the picks in each quarter of the range.
        let big = random_indices(100_000, 20_000, 3);
        let first_quarter = big.iter().filter(|&&i| i < 25_000).count();
        assert!((4_500..5_500).contains(&first_quarter), "{first_quarter}");
    }
}
