//! Nearest-neighbour search over a fixed point set (an immutable, cache-friendly kd-tree).

use crate::error::{Error, Result};
use kiddo::{Eytzinger, FlatVec, KdTree, SquaredEuclidean};
use nalgebra::Point3;
use std::num::NonZero;

/// Reusable query scratch of [`KdTree3`].
pub type Scratch = kiddo::QueryScratch<kiddo::Eytzinger, f32, 3>;

/// Points per kiddo leaf.
const BUCKET: usize = 16;

/// The kiddo tree: Eytzinger-ordered stems over one flat leaf array of 16-point buckets.
/// kiddo's default immutable tree (leaf arenas of 32 points) answered the registration's
/// 1-NN queries 1.3-1.55x slower here (Velodyne pair at 0.1 / 0.25 m voxels, the bunny at
/// 2 mm, 1 thread) and built no faster.
type Tree = KdTree<f32, u32, Eytzinger, FlatVec<f32, u32, 3, BUCKET>, 3, BUCKET>;

/// Immutable kd-tree over `f32` 3-D points; items are indices into the input slice.
pub struct KdTree3 {
    tree: Tree,
    len: usize,
}

impl std::fmt::Debug for KdTree3 {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("KdTree3").field("len", &self.len).finish()
    }
}

impl KdTree3 {
    /// Builds the tree (in parallel on the current rayon pool for large inputs).
    pub fn build(points: &[Point3<f32>]) -> Result<Self> {
        if points.is_empty() {
            return Err(Error::EmptyCloud { what: "kd-tree" });
        }
        let coords: Vec<[f32; 3]> = points.iter().map(|p| [p.x, p.y, p.z]).collect();
        let tree = Tree::new_from_slice(&coords).map_err(|e| Error::KdTree(format!("{e:?}")))?;
        Ok(Self { tree, len: points.len() })
    }

    /// Number of points in the tree.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether the tree is empty (never true for a built tree).
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Exact nearest neighbour: (index, squared distance in metres squared).
    ///
    /// Kept out of line on purpose: inlined into the registration's correspondence loop (kiddo's
    /// search is `inline(always)` all the way down) the traversal shared its registers with the
    /// loop and ran 20-30 % slower (whole registrations 10-25 %, see the crate README).
    #[inline(never)]
    pub fn nearest(&self, query: &[f32; 3]) -> (u32, f32) {
        let r = self.tree.query(query).nearest_one::<SquaredEuclidean<f32>>().execute();
        (r.item, r.distance)
    }

    /// Exact nearest neighbour with caller-owned scratch (see [`KdTree3::scratch`]).
    #[inline]
    pub fn nearest_with(&self, query: &[f32; 3], scratch: &mut Scratch) -> (u32, f32) {
        let r = self.tree.query(query).nearest_one::<SquaredEuclidean<f32>>().with_scratch(scratch).execute();
        (r.item, r.distance)
    }

    /// Reusable query scratch (one per thread or chunk).
    pub fn scratch(&self) -> Scratch {
        self.tree.create_scratch::<SquaredEuclidean<f32>>()
    }

    /// Approximate nearest neighbour (searches the query's own leaf only): faster, and
    /// usually exact once the clouds are close to aligned. Out of line, as [`KdTree3::nearest`].
    #[inline(never)]
    pub fn nearest_approx(&self, query: &[f32; 3]) -> (u32, f32) {
        let r = self.tree.query(query).nearest_one::<SquaredEuclidean<f32>>().approx().execute();
        (r.item, r.distance)
    }

    /// The `k` nearest neighbours' indices, appended to `out` (cleared first), nearest first.
    pub fn nearest_k(&self, query: &[f32; 3], k: usize, out: &mut Vec<u32>) {
        out.clear();
        let Some(k) = NonZero::new(k) else { return };
        let r = self.tree.query(query).nearest_n::<SquaredEuclidean<f32>>(k).execute();
        out.extend(r.iter().map(|n| n.item));
    }
}
