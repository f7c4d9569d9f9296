//! Nearest-neighbour search through the target's own neighbour lists: a query near a target
//! point finds its nearest target point among that point's k nearest neighbours, without a tree
//! search, whenever a distance test proves the list holds the answer.
//!
//! Why it is exact: let `p` be a target point whose list holds every target point within `R` of
//! it (its k nearest, `R` the k-th distance), and `q` a query with `|q - p| = d`. Any target point
//! nearer to `q` than `p` lies within `d` of `q`, so within `2d` of `p`; when `2d < R` it is in the
//! list. The search starts at a hint (the sample's neighbour at the last iteration, or the
//! previous sample's), steps to the nearest listed point while the test fails, and hands the
//! query to the tree when the steps run out or stop getting nearer.

use nalgebra::Point3;

/// Most neighbours a list keeps per point.
pub const MAX_LISTED: usize = 16;

/// Share of a list's squared reach a query may use: a margin for the f32 rounding of distances
/// between points within a few hundred metres of the origin.
const REACH_SHARE: f32 = 0.998;

/// Most steps from the hint before the query goes to the tree.
const MAX_STEPS: usize = 4;

/// Every point's k nearest neighbours (itself among them) and the squared distance of its
/// farthest: every point of the cloud nearer than that is in its list.
#[derive(Debug, Clone, Default)]
pub struct Neighbourhoods {
    /// Neighbours per point.
    pub k: usize,
    /// `k` indices per point, point after point.
    pub indices: Vec<u32>,
    /// Per point, the squared distance to its farthest listed neighbour (0: no list).
    pub reach_sq: Vec<f32>,
    /// The k-NN tree the lists came from (over the same points, in the same order): answers,
    /// bounded by the walk's best candidate, the queries the lists cannot prove.
    pub tree: Option<slam_cloud::KnnTree>,
}

/// Where a walk through the lists ended: `(index, squared distance)` of its best candidate.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Walk {
    /// The candidate is the exact nearest point.
    Proven((u32, f32)),
    /// The nearest point may be another, but it is no farther than the candidate.
    Unproven((u32, f32)),
}

/// Squared distance from `query` to `p`, summed as kiddo sums it, so that a pair found here has
/// the distance a tree search reports.
#[inline(always)]
pub fn distance_sq(query: &[f32; 3], p: &Point3<f32>) -> f32 {
    [query[0] - p.x, query[1] - p.y, query[2] - p.z].iter().fold(0.0f32, |a, &d| a + d * d)
}

impl Neighbourhoods {
    /// The lists of `points` for `k` neighbours (`None` for `k` outside `2..=MAX_LISTED` or
    /// fewer than `k` points), without the covariances (for targets that need no geometry).
    pub fn of(points: &[Point3<f32>], k: usize) -> Option<Self> {
        if !(2..=MAX_LISTED).contains(&k) || points.len() < k {
            return None;
        }
        let knn = slam_cloud::KnnTree::build(points).ok()?;
        let lists = knn.map_all_in_leaf_order(k, (0.0f32, [u32::MAX; MAX_LISTED]), |_, nbrs| listed(nbrs, k));
        Some(Self::from_leaf_order(k, points.len(), lists, knn))
    }

    /// Lists of `n` points from one `(reach, list)` per point of `tree` in its leaf order (as
    /// [`listed`] gives them), with that tree; points left out of it stay unlisted (reach 0, so
    /// no walk is ever proven from them, and no members).
    pub(crate) fn from_leaf_order(
        k: usize,
        n: usize,
        lists: impl IntoIterator<Item = (f32, [u32; MAX_LISTED])>,
        tree: slam_cloud::KnnTree,
    ) -> Self {
        let (mut indices, mut reach_sq) = (vec![u32::MAX; n * k], vec![0.0f32; n]);
        // Written in place, point by point (no reordered copy of the lists).
        for ((reach, list), &i) in lists.into_iter().zip(tree.leaf_order()) {
            let i = i as usize;
            if let (Some(r), Some(slots), Some(members)) =
                (reach_sq.get_mut(i), indices.get_mut(i * k..(i + 1) * k), list.get(..k))
            {
                *r = reach;
                slots.copy_from_slice(members);
            }
        }
        Self { k, indices, reach_sq, tree: Some(tree) }
    }

    /// The nearest of `points` (the cloud the lists were built on) to `query`, found through the
    /// lists from `start`, a point and its squared distance to `query` ([`distance_sq`]):
    /// `(index, squared distance)`, or `None` when the lists cannot prove an answer (the caller
    /// searches the tree then).
    #[inline]
    pub fn nearest_from(&self, points: &[Point3<f32>], query: &[f32; 3], start: (u32, f32)) -> Option<(u32, f32)> {
        match self.walk(points, query, start)? {
            Walk::Proven(found) => Some(found),
            Walk::Unproven(_) => None,
        }
    }

    /// The exact nearest of `points` to `query`: through the lists from `start` (see
    /// [`Self::nearest_from`]), and where they cannot prove it, through [`Self::tree`] bounded by
    /// the walk's best candidate. `None` without a tree for a query the lists cannot answer, or
    /// for a `start` outside the lists.
    #[inline]
    pub fn nearest(&self, points: &[Point3<f32>], query: &[f32; 3], start: (u32, f32)) -> Option<(u32, f32)> {
        match self.walk(points, query, start)? {
            Walk::Proven(found) => Some(found),
            Walk::Unproven(best) => {
                let tree = self.tree.as_ref()?;
                Some(tree.nearest_below(*query, best.1).map_or(best, |(i, d2)| (i as u32, d2)))
            }
        }
    }

    /// Steps from `start` to the nearest listed point while the distance test fails (see the
    /// module documentation); `None` for a `start` outside the lists.
    #[inline]
    fn walk(&self, points: &[Point3<f32>], query: &[f32; 3], start: (u32, f32)) -> Option<Walk> {
        let mut at = start;
        for _ in 0..MAX_STEPS {
            let i = at.0 as usize;
            let list = self.indices.get(i * self.k..(i + 1) * self.k)?;
            let proven = 4.0 * at.1 < self.reach_sq.get(i)? * REACH_SHARE;
            let mut best = at;
            for &m in list {
                if let Some(p) = points.get(m as usize) {
                    let d2 = distance_sq(query, p);
                    if d2 < best.1 {
                        best = (m, d2);
                    }
                }
            }
            if proven {
                return Some(Walk::Proven(best));
            }
            if best.0 == at.0 {
                return Some(Walk::Unproven(best));
            }
            at = best;
        }
        Some(Walk::Unproven(at))
    }
}

/// One point's list and squared reach from its `k` nearest neighbours `nbrs` (no reach when fewer
/// were found).
pub(crate) fn listed(nbrs: &[slam_cloud::Neighbour], k: usize) -> (f32, [u32; MAX_LISTED]) {
    let mut list = [u32::MAX; MAX_LISTED];
    for (slot, n) in list.iter_mut().zip(nbrs) {
        *slot = n.index as u32;
    }
    let reach = if nbrs.len() == k { nbrs.iter().map(|n| n.distance_sq_m2).fold(0.0, f32::max) } else { 0.0 };
    (reach, list)
}
