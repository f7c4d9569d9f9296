//! k-nearest-neighbour and radius queries over a cloud's positions (a k-d tree).

use std::num::NonZeroUsize;

use kiddo::{ImmutableKdTree, SquaredEuclidean};
use nalgebra::Point3;

use crate::error::{Error, Result};

/// One neighbour found by a query.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Neighbour {
    /// Index of the point in the positions the index was built from.
    pub index: usize,
    /// Squared Euclidean distance to the query, metres squared.
    pub distance_sq_m2: f32,
}

/// A k-d tree over the finite points of a position list.
///
/// Non-finite positions are left out of the tree; every result indexes the original slice.
pub struct NeighbourIndex {
    tree: ImmutableKdTree<f32, 3>,
    /// Tree item -> original index.
    original: Vec<u32>,
}

impl std::fmt::Debug for NeighbourIndex {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("NeighbourIndex").field("points", &self.original.len()).finish()
    }
}

impl NeighbourIndex {
    /// Builds the tree over the finite points of `positions`.
    ///
    /// Fails with [`Error::EmptyCloud`] when no point is finite, and with
    /// [`Error::InvalidParameter`] beyond `u32::MAX` points.
    pub fn build(positions: &[Point3<f32>]) -> Result<Self> {
        if positions.len() >= u32::MAX as usize {
            return Err(Error::invalid(format!("{} points exceed the k-d tree limit of 2^32 - 1", positions.len())));
        }
        let mut coords = Vec::with_capacity(positions.len());
        let mut original = Vec::with_capacity(positions.len());
        for (i, p) in positions.iter().enumerate() {
            if p.coords.iter().all(|v| v.is_finite()) {
                coords.push([p.x, p.y, p.z]);
                original.push(i as u32);
            }
        }
        if coords.is_empty() {
            return Err(Error::EmptyCloud { what: "building a neighbour index".into() });
        }
        let tree = ImmutableKdTree::new_from_slice(&coords)
            .map_err(|e| Error::invalid(format!("k-d tree construction failed: {e:?}")))?;
        Ok(Self { tree, original })
    }

    /// Number of indexed (finite) points.
    pub fn len(&self) -> usize {
        self.original.len()
    }

    /// Whether the index holds no point (never true for a built index).
    pub fn is_empty(&self) -> bool {
        self.original.is_empty()
    }

    fn orig(&self, item: u32) -> usize {
        self.original.get(item as usize).map_or(usize::MAX, |&i| i as usize)
    }

    /// The `k` nearest indexed points to `query` (the query point itself included when it is
    /// indexed), nearest first, written into `out` (cleared first).
    pub fn knn_into(&self, query: &Point3<f32>, k: usize, out: &mut Vec<Neighbour>) {
        out.clear();
        let Some(k) = NonZeroUsize::new(k) else { return };
        let q = [query.x, query.y, query.z];
        let found = self.tree.query(&q).nearest_n::<SquaredEuclidean<f32>>(k).execute();
        out.extend(found.iter().map(|r| Neighbour { index: self.orig(r.item), distance_sq_m2: r.distance }));
    }

    /// The `k` nearest indexed points to `query`, nearest first.
    pub fn knn(&self, query: &Point3<f32>, k: usize) -> Vec<Neighbour> {
        let mut out = Vec::with_capacity(k);
        self.knn_into(query, k, &mut out);
        out
    }

    /// Every indexed point within `radius_m` (inclusive) of `query`, in no particular order.
    pub fn within(&self, query: &Point3<f32>, radius_m: f32) -> Vec<Neighbour> {
        let q = [query.x, query.y, query.z];
        let found = self.tree.query(&q).within::<SquaredEuclidean<f32>>(radius_m * radius_m).unsorted().execute();
        found.iter().map(|r| Neighbour { index: self.orig(r.item), distance_sq_m2: r.distance }).collect()
    }

    /// How many indexed points lie within `radius_m` (inclusive) of `query`.
    pub fn count_within(&self, query: &Point3<f32>, radius_m: f32) -> usize {
        let q = [query.x, query.y, query.z];
        let mut count = 0usize;
        self.tree.query(&q).within::<SquaredEuclidean<f32>>(radius_m * radius_m).unsorted().visit(|_| count += 1);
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
