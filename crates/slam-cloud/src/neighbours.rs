//! k-nearest-neighbour and radius queries over a cloud's positions (a k-d tree).

use std::sync::OnceLock;

use kiddo::{ImmutableKdTree, SquaredEuclidean};
use nalgebra::Point3;

use crate::error::Result;
use crate::knn_tree::{KnnBuffer, KnnTree};

/// One neighbour found by a query.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Neighbour {
    /// Index of the point in the positions the index was built from.
    pub index: usize,
    /// Squared Euclidean distance to the query, metres squared.
    pub distance_sq_m2: f32,
}

/// The kiddo tree over the indexed points and their original indices (or why it failed).
type RadiusTree = std::result::Result<(ImmutableKdTree<f32, 3>, Vec<u32>), String>;

/// Neighbour queries over the finite points of a position list.
///
/// k-NN queries go to a [`KnnTree`] (allocation-free, leaf-ordered); radius queries to a
/// kiddo k-d tree, built on first use. Non-finite positions are left out; every result
/// indexes the original slice.
pub struct NeighbourIndex {
    knn: KnnTree,
    /// The radius-query tree, built on the first radius query.
    radius: OnceLock<RadiusTree>,
}

impl std::fmt::Debug for NeighbourIndex {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("NeighbourIndex").field("points", &self.knn.len()).finish()
    }
}

impl NeighbourIndex {
    /// Builds the index over the finite points of `positions`.
    ///
    /// Fails with [`crate::Error::EmptyCloud`] when no point is finite, and with
    /// [`crate::Error::InvalidParameter`] beyond `u32::MAX` points.
    pub fn build(positions: &[Point3<f32>]) -> Result<Self> {
        let knn = KnnTree::build(positions)?;
        Ok(Self { knn, radius: OnceLock::new() })
    }

    /// Number of indexed (finite) points.
    pub fn len(&self) -> usize {
        self.knn.len()
    }

    /// Whether the index holds no point (never true for a built index).
    pub fn is_empty(&self) -> bool {
        self.knn.is_empty()
    }

    /// The k-NN tree behind the index.
    pub fn knn_tree(&self) -> &KnnTree {
        &self.knn
    }

    /// The `k` nearest indexed points to `query` (the query point itself included when it is
    /// indexed), nearest first, written into `out` (cleared first); `buf` is reusable scratch.
    pub fn knn_into(&self, query: &Point3<f32>, k: usize, buf: &mut KnnBuffer, out: &mut Vec<Neighbour>) {
        self.knn.knn_into(query, k, buf, out);
    }

    /// The `k` nearest indexed points to `query`, nearest first.
    pub fn knn(&self, query: &Point3<f32>, k: usize) -> Vec<Neighbour> {
        let mut out = Vec::with_capacity(k);
        self.knn_into(query, k, &mut KnnBuffer::with_capacity(k), &mut out);
        out
    }

    /// Runs `f(index, neighbours)` on every indexed point with its `k` nearest neighbours, in
    /// parallel and in cache-friendly order; results come back in input order, with
    /// `missing` for non-finite points. See [`KnnTree::map_all`].
    pub fn map_all<T, F>(&self, k: usize, missing: T, f: F) -> Vec<T>
    where
        T: Clone + Send + Sync,
        F: Fn(usize, &[Neighbour]) -> T + Sync,
    {
        self.knn.map_all(k, missing, f)
    }

    fn radius_tree(&self) -> Option<&(ImmutableKdTree<f32, 3>, Vec<u32>)> {
        self.radius
            .get_or_init(|| {
                // Built over the k-NN tree's own (leaf-ordered) copy of the points.
                let original = self.knn.leaf_order().to_vec();
                let coords: Vec<[f32; 3]> = self.knn.leaf_points().collect();
                ImmutableKdTree::new_from_slice(&coords).map(|t| (t, original)).map_err(|e| format!("{e:?}"))
            })
            .as_ref()
            .ok()
    }

    /// Every indexed point within `radius_m` (inclusive) of `query`, in no particular order.
    pub fn within(&self, query: &Point3<f32>, radius_m: f32) -> Vec<Neighbour> {
        let Some((tree, original)) = self.radius_tree() else { return Vec::new() };
        let q = [query.x, query.y, query.z];
        let found = tree.query(&q).within::<SquaredEuclidean<f32>>(radius_m * radius_m).unsorted().execute();
        found
            .iter()
            .map(|r| Neighbour {
                index: original.get(r.item as usize).map_or(usize::MAX, |&i| i as usize),
                distance_sq_m2: r.distance,
            })
            .collect()
    }

    /// How many indexed points lie within `radius_m` (inclusive) of `query`.
    pub fn count_within(&self, query: &Point3<f32>, radius_m: f32) -> usize {
        let Some((tree, _)) = self.radius_tree() else { return 0 };
        let q = [query.x, query.y, query.z];
        let mut count = 0usize;
        tree.query(&q).within::<SquaredEuclidean<f32>>(radius_m * radius_m).unsorted().visit(|_| count += 1);
        count
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn knn_and_radius_match_brute_force() {
        let mut positions: Vec<Point3<f32>> = (0..500)
            .map(|i| {
                let t = i as f32 * 0.37;
                Point3::new(t.sin() * 2.0, (t * 1.3).cos(), (t * 0.7).sin() * 0.5)
            })
            .collect();
        positions[7] = Point3::new(f32::NAN, 0.0, 0.0);
        let index = NeighbourIndex::build(&positions).unwrap();
        assert_eq!(index.len(), 499);
        let q = Point3::new(0.1, 0.2, 0.0);
        let mut brute: Vec<(usize, f32)> = positions
            .iter()
            .enumerate()
            .filter(|(_, p)| p.x.is_finite())
            .map(|(i, p)| (i, (p - q).norm_squared()))
            .collect();
        brute.sort_by(|a, b| a.1.total_cmp(&b.1));
        let knn = index.knn(&q, 8);
        let got: Vec<usize> = knn.iter().map(|n| n.index).collect();
        let want: Vec<usize> = brute.iter().take(8).map(|b| b.0).collect();
        assert_eq!(got, want);
        assert!((knn[0].distance_sq_m2 - brute[0].1).abs() < 1e-6);
        let r = 0.5;
        let mut within: Vec<usize> = index.within(&q, r).iter().map(|n| n.index).collect();
        within.sort_unstable();
        let mut want: Vec<usize> = brute.iter().filter(|b| b.1 <= r * r).map(|b| b.0).collect();
        want.sort_unstable();
        assert_eq!(within, want);
        assert_eq!(index.count_within(&q, r), want.len());
        assert!(NeighbourIndex::build(&[Point3::new(f32::NAN, 0.0, 0.0)]).is_err());
    }
}
