//! An allocation-free k-nearest-neighbour search tree for small k (normals, covariances,
//! outlier statistics).
//!
//! kiddo answers 1-NN queries fast, but its k-NN path collects into a fresh vector per query
//! and measured about 6x its 1-NN cost for k = 10. This tree is specialised for the
//! "k neighbours of every point" workload instead: points are stored contiguously in leaf
//! order (a leaf is one cache-friendly run), every leaf but one holds [`LEAF_SIZE`] points, the
//! search keeps the k best in a caller-owned k-slot max-heap and prunes with the incremental
//! squared distance to each cell. Whole-cloud queries ([`KnnTree::map_all`]) go further:
//! neighbouring points share one gathering of candidate leaves and each scans only those,
//! which halves the time of 20-NN of every point against one tree search per point. On the
//! Velodyne pair (1 thread) single queries answer 10-NN 1.3-1.5x faster than kiddo and 1-NN
//! 1.5-3.5x faster (`benches/kdtree_peers.py`).

use nalgebra::Point3;
use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::knn_admit::{ADMIT_SLACK, LeafAdmit, LeafBoxes, WIDEN_MARGIN, WIDEN_SCALE, unpack};
use crate::neighbours::Neighbour;

/// Most points in one leaf.
pub const LEAF_SIZE: usize = 16;

/// Subtrees with more points than this are built on two rayon tasks.
const PARALLEL_BUILD_MIN: usize = 16_384;

/// Whole-cloud queries give each rayon task at least this many points.
const QUERY_CHUNK: usize = 512;

/// Relative part of the margin by which a radius the gathered leaves cover is shrunk (the
/// counterpart of `knn_admit::WIDEN_SCALE`).
const SHRINK_SCALE: f32 = 1.0 - 1e-4;

/// Most points in one group of whole-cloud queries sharing one candidate gathering.
pub const GROUP_POINTS: usize = 32;

/// A query shares its group's candidates only within this many k-th neighbour distances of
/// the group's centre (beyond, it searches the tree itself).
const SHARE_REACH: f32 = 2.0;

/// A query first looks for its neighbours within this factor of the previous query's k-th
/// distance (falling back to its safe bound when fewer than k lie inside).
const OPTIMISM: f32 = 1.12;

/// A query's admitted candidates are cut back to the k nearest when they reach `CROWD * k`.
const CROWD: usize = 4;

/// One node: a split (`axis` < 3, children `left`/`right`) or a leaf (`axis == LEAF`,
/// points `left..right` of the leaf-ordered arrays).
#[derive(Debug, Clone, Copy)]
struct Node {
    split: f32,
    axis: u8,
    left: u32,
    right: u32,
}

impl Node {
    /// The child on the query's side of this split node, and the other child with the squared
    /// distance from the query to its cell and the per-axis offsets to that cell (the cell of
    /// this node is at `min_dist` with `offsets`; crossing the split replaces this axis' offset).
    #[inline]
    fn sides(self, q: [f32; 3], min_dist: f32, offsets: [f32; 3]) -> (u32, (u32, f32, [f32; 3])) {
        let axis = usize::from(self.axis).min(2);
        let diff = q[axis] - self.split;
        let (near, far) = if diff < 0.0 { (self.left, self.right) } else { (self.right, self.left) };
        let old = offsets[axis];
        let mut far_offsets = offsets;
        far_offsets[axis] = diff;
        (near, (far, min_dist - old * old + diff * diff, far_offsets))
    }
}

/// `Node::axis` of a leaf.
const LEAF: u8 = 3;

/// A static k-d tree over the finite points of a position list.
#[derive(Debug, Clone)]
pub struct KnnTree {
    /// Points in leaf order as separate coordinate arrays (leaf scans vectorise over them).
    xs: Vec<f32>,
    ys: Vec<f32>,
    zs: Vec<f32>,
    /// Leaf order -> index in the input slice.
    original: Vec<u32>,
    /// Nodes; the root is node 0.
    nodes: Vec<Node>,
    /// Bounding box (min x, y, z, max x, y, z) of each leaf's points, by node index (split
    /// nodes hold an empty box).
    boxes: Vec<[f32; 6]>,
    /// Length of the slice the tree was built from (non-finite points included).
    input_len: usize,
}

/// The k best candidates of one query (a reusable buffer): a binary max-heap of k slots
/// during the search (unfilled slots hold infinity, so the worst is always the root), sorted
/// nearest first when the search ends.
#[derive(Debug, Clone, Default)]
pub struct KnnBuffer {
    /// Squared distances (heap order during a search, ascending after it).
    dist: Vec<f32>,
    /// Leaf-order indices matching `dist`.
    item: Vec<u32>,
    /// Sorting scratch.
    sorted: Vec<(f32, u32)>,
    /// Heap size of the current query.
    k: usize,
}

impl KnnBuffer {
    /// An empty buffer for queries of up to `k` neighbours (grows if a query asks more).
    pub fn with_capacity(k: usize) -> Self {
        Self { dist: Vec::with_capacity(k + 1), item: Vec::with_capacity(k + 1), sorted: Vec::with_capacity(k), k }
    }

    fn reset(&mut self, k: usize) {
        self.k = k;
        self.dist.clear();
        self.dist.resize(k, f32::INFINITY);
        // One sentinel slot past the heap: a right child there is never the larger one.
        self.dist.push(f32::NEG_INFINITY);
        self.item.clear();
        self.item.resize(k + 1, u32::MAX);
    }

    /// Squared distance a candidate must beat (infinite until k are found).
    #[inline]
    fn worst(&self) -> f32 {
        self.dist.first().copied().unwrap_or(f32::NEG_INFINITY)
    }

    /// Replaces the current worst by a candidate known to beat it (sift down; the child
    /// choice is branch-free thanks to the sentinel slot).
    #[inline]
    fn insert(&mut self, d: f32, item: u32) {
        let n = self.k;
        let (dist, items) = (&mut self.dist[..], &mut self.item[..]);
        let mut i = 0;
        let mut left = 1;
        while left < n {
            let (Some(&l), Some(&r)) = (dist.get(left), dist.get(left + 1)) else { break };
            let child = left + usize::from(r > l);
            let c = if r > l { r } else { l };
            if c <= d {
                break;
            }
            dist[i] = c;
            items[i] = items[child];
            i = child;
            left = 2 * i + 1;
        }
        if let (Some(slot_d), Some(slot_i)) = (dist.get_mut(i), items.get_mut(i)) {
            *slot_d = d;
            *slot_i = item;
        }
    }

    /// The found candidates in heap order (unfilled slots dropped).
    fn unsorted(&self) -> impl Iterator<Item = (f32, u32)> + '_ {
        self.dist.iter().copied().zip(self.item.iter().copied()).take(self.k).filter(|&(_, i)| i != u32::MAX)
    }

    /// Sorts the found candidates nearest first (drops unfilled slots).
    fn finish(&mut self) {
        self.sorted.clear();
        let found = self.dist.iter().copied().zip(self.item.iter().copied()).take(self.k);
        self.sorted.extend(found.filter(|&(_, i)| i != u32::MAX));
        self.sorted.sort_unstable_by(|a, b| a.0.total_cmp(&b.0));
    }

    /// The found (squared distance, leaf-order index) pairs, nearest first.
    fn found(&self) -> impl Iterator<Item = (f32, u32)> + '_ {
        self.sorted.iter().copied()
    }
}

/// The best candidates a tree search keeps: the bound a candidate must beat, and how one that
/// beats it is taken in.
trait Candidates: Sized {
    /// Squared distance a candidate must beat.
    fn worst(&self) -> f32;
    /// Takes in a candidate nearer than [`Candidates::worst`].
    fn insert(&mut self, distance_sq: f32, item: u32);
    /// Takes in the points of one leaf (coordinate rows, the first at leaf-order index
    /// `start`) that beat the bound, as offering each in turn would.
    #[inline(always)]
    fn take_leaf(&mut self, path: LeafAdmit, rows: [&[f32]; 3], start: usize, q: [f32; 3]) {
        offer_each(self, path, rows, start, q);
    }
}

/// Offers the points of one leaf to `buf`, in leaf order (see [`Candidates::take_leaf`]).
#[inline(always)]
fn offer_each<B: Candidates>(buf: &mut B, path: LeafAdmit, rows: [&[f32]; 3], start: usize, q: [f32; 3]) {
    let [xs, ys, zs] = rows;
    let mut worst = buf.worst();
    if path == LeafAdmit::Scalar {
        // The portable loop offers every point in turn (a mask and its bit loop cost more
        // than they save without vector compares).
        for (j, d) in crate::knn_admit::leaf_distances(xs, ys, zs, q).into_iter().enumerate().take(xs.len()) {
            if d < worst {
                buf.insert(d, (start + j) as u32);
                worst = buf.worst();
            }
        }
        return;
    }
    let (dist, mut below) = path.leaf_below(rows, q, worst);
    while below != 0 {
        let j = below.trailing_zeros() as usize;
        below &= below - 1;
        let d = dist.get(j).copied().unwrap_or(f32::INFINITY);
        if d < worst {
            buf.insert(d, (start + j) as u32);
            worst = buf.worst();
        }
    }
}

impl Candidates for KnnBuffer {
    #[inline]
    fn worst(&self) -> f32 {
        KnnBuffer::worst(self)
    }

    #[inline]
    fn insert(&mut self, distance_sq: f32, item: u32) {
        KnnBuffer::insert(self, distance_sq, item);
    }
}

/// The single nearest candidate so far (a 1-NN search needs no buffer).
#[derive(Debug, Clone, Copy)]
struct NearestOne {
    distance_sq: f32,
    item: u32,
}

impl Candidates for NearestOne {
    #[inline]
    fn worst(&self) -> f32 {
        self.distance_sq
    }

    #[inline]
    fn insert(&mut self, distance_sq: f32, item: u32) {
        *self = Self { distance_sq, item };
    }

    /// A leaf's nearest point is all it can give: on the vector path one reduction finds it
    /// (the first of equal ones, as offering each in turn keeps).
    #[inline(always)]
    fn take_leaf(&mut self, path: LeafAdmit, rows: [&[f32]; 3], start: usize, q: [f32; 3]) {
        if path == LeafAdmit::Scalar {
            offer_each(self, path, rows, start, q);
            return;
        }
        let (d, j) = path.leaf_nearest(rows, q);
        if d < self.distance_sq {
            self.insert(d, (start + j) as u32);
        }
    }
}

/// Reusable buffers of one rayon task answering query groups ([`KnnTree::map_all`]).
#[derive(Debug, Default)]
struct GroupScratch {
    /// The candidates' leaf runs (leaf-order spans of the tree's points).
    runs: Vec<(u32, u32)>,
    /// The runs' bounding boxes (scanned together per query).
    run_boxes: LeafBoxes,
    /// Squared distance of one query to each run's box.
    run_gap: Vec<f32>,
    /// The runs whose box comes within one query's limit.
    near: Vec<u32>,
    /// Candidates inside one query's bound: (squared distance, leaf-order index) packed into
    /// one word each (`knn_admit::pack`: ordering the words orders the distances).
    picked: Vec<u64>,
    /// Scratch copy of the picked candidates for the selection of the k nearest.
    ranked: Vec<u64>,
    /// The leaf nodes near the group.
    leaves: Vec<u32>,
    /// Bound on the k-th neighbour distance of each query in the group, metres.
    bounds: Vec<f32>,
    /// Distance of each query in the group from the group's centre, metres.
    offsets: Vec<f32>,
    /// The neighbours handed to the callback.
    nbrs: Vec<Neighbour>,
    /// The neighbours of the group's centre point.
    centre: Vec<Neighbour>,
    /// Tree-search buffer (group centre and fallbacks).
    buf: KnnBuffer,
    /// The leaf admission this CPU runs.
    admit: LeafAdmit,
}

impl GroupScratch {
    fn new(k: usize, admit: LeafAdmit) -> Self {
        Self { buf: KnnBuffer::with_capacity(k), nbrs: Vec::with_capacity(k), admit, ..Self::default() }
    }

    /// Takes every leaf within `radius` of `q` as the candidates.
    fn gather(&mut self, tree: &KnnTree, q: [f32; 3], radius: f32) {
        self.leaves.clear();
        tree.leaves_within(q, radius * radius, &mut self.leaves);
        self.runs.clear();
        self.run_boxes.clear();
        let mut total = 0usize;
        for &leaf in &self.leaves {
            let (Some(n), Some(bounds)) = (tree.nodes.get(leaf as usize), tree.boxes.get(leaf as usize)) else {
                continue;
            };
            self.runs.push((n.left, n.right));
            total += (n.right - n.left) as usize;
            self.run_boxes.push(bounds);
        }
        // Room for every candidate plus the slots a leaf admission writes past the end;
        // `select` never shrinks it.
        if self.picked.len() < total + ADMIT_SLACK {
            self.picked.resize(total + ADMIT_SLACK, 0);
        }
    }

    /// The first `k` picked candidates (the answer of the last successful [`Self::select`]).
    fn nearest(&self, k: usize) -> &[u64] {
        self.picked.get(..k).unwrap_or(&[])
    }

    /// Leaves in `picked` the `k` candidates nearest to `q` (in the order they were admitted)
    /// and returns the squared k-th distance, provided at least `k` lie within `bound_sq`;
    /// `None` otherwise.
    fn select(&mut self, tree: &KnnTree, q: [f32; 3], bound_sq: f32, k: usize) -> Option<f32> {
        match self.admit {
            LeafAdmit::Scalar => self.select_on(LeafAdmit::Scalar, tree, q, bound_sq, k),
            // SAFETY: `LeafAdmit::detect` chose this path only where the CPU has AVX-512F.
            #[cfg(target_arch = "x86_64")]
            LeafAdmit::Avx512 => unsafe { self.select_avx512(tree, q, bound_sq, k) },
        }
    }

    /// [`Self::select`] compiled for AVX-512F, so that the admission kernels inline into it.
    ///
    /// # Safety
    /// The CPU must support AVX-512F.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,popcnt,bmi1")]
    unsafe fn select_avx512(&mut self, tree: &KnnTree, q: [f32; 3], bound_sq: f32, k: usize) -> Option<f32> {
        self.select_on(LeafAdmit::Avx512, tree, q, bound_sq, k)
    }

    /// [`Self::select`] on the admission path `path`.
    #[inline(always)]
    fn select_on(&mut self, path: LeafAdmit, tree: &KnnTree, q: [f32; 3], bound_sq: f32, k: usize) -> Option<f32> {
        if k == 0 {
            return Some(0.0);
        }
        // Admit candidates strictly nearer than `limit`; once `CROWD * k` are in, keep the k
        // nearest and lower the limit to their k-th distance (a crowd of duplicates or a loose
        // bound then costs a few selections, not one of every candidate).
        let crowd = CROWD * k;
        let mut limit = bound_sq.next_up();
        let mut kept = 0usize;
        // Vector paths list the near leaves; the scalar one visits all (the branch folds away
        // in each path's copy of this function).
        let listed = path != LeafAdmit::Scalar;
        if listed {
            path.near_leaves(&self.run_boxes, q, limit, &mut self.run_gap, &mut self.near);
        } else {
            self.run_gap.clear();
            crate::knn_admit::leaf_gaps(&self.run_boxes, q, &mut self.run_gap);
        }
        let visits = if listed { self.near.len() } else { self.runs.len() };
        for visit in 0..visits {
            let run = if listed { self.near.get(visit).map_or(usize::MAX, |&r| r as usize) } else { visit };
            let (Some(&(a, b)), Some(&gap)) = (self.runs.get(run), self.run_gap.get(run)) else {
                continue;
            };
            if gap >= limit {
                continue;
            }
            let r = a as usize..b as usize;
            let (Some(xs), Some(ys), Some(zs)) = (tree.xs.get(r.clone()), tree.ys.get(r.clone()), tree.zs.get(r))
            else {
                continue;
            };
            let Some(room) = self.picked.get_mut(kept..kept + ADMIT_SLACK) else { continue };
            let taken = path.admit([xs, ys, zs], a, q, limit, room);
            kept += taken;
            if kept >= crowd {
                limit = keep_nearest(path, &mut self.picked, &mut self.ranked, kept, k);
                kept = k;
            }
        }
        if kept < k {
            return None;
        }
        let kth = if kept > k {
            keep_nearest(path, &mut self.picked, &mut self.ranked, kept, k)
        } else {
            self.nearest(k).iter().map(|&p| unpack(p).0).fold(0.0, f32::max)
        };
        Some(kth)
    }
}

/// Moves the `k` nearest of the first `kept` candidates to the front, in their order there,
/// and returns the k-th squared distance (infinite when fewer than `k` are kept).
#[inline(always)]
fn keep_nearest(path: LeafAdmit, picked: &mut [u64], scratch: &mut Vec<u64>, kept: usize, k: usize) -> f32 {
    path.keep_smallest(picked, kept, k, scratch).map_or(f32::INFINITY, |kth| unpack(kth).0)
}

impl KnnTree {
    /// Builds the tree over the finite points of `positions` (in parallel for large inputs).
    ///
    /// Fails with [`Error::EmptyCloud`] when no point is finite, and with
    /// [`Error::InvalidParameter`] beyond `u32::MAX - 1` points.
    pub fn build(positions: &[Point3<f32>]) -> Result<Self> {
        if positions.len() >= u32::MAX as usize {
            return Err(Error::invalid(format!("{} points exceed the k-d tree limit of 2^32 - 1", positions.len())));
        }
        let mut items: Vec<([f32; 3], u32)> = positions
            .iter()
            .enumerate()
            .filter(|(_, p)| p.coords.iter().all(|v| v.is_finite()))
            .map(|(i, p)| ([p.x, p.y, p.z], i as u32))
            .collect();
        if items.is_empty() {
            return Err(Error::EmptyCloud { what: "building a k-NN tree".into() });
        }
        let nodes = build_subtree(&mut items, 0);
        let coordinate = |a: usize| items.iter().map(|it| it.0[a]).collect();
        let (xs, ys, zs) = (coordinate(0), coordinate(1), coordinate(2));
        let original = items.iter().map(|it| it.1).collect();
        let boxes = leaf_boxes(&nodes, &items);
        Ok(Self { xs, ys, zs, original, nodes, boxes, input_len: positions.len() })
    }

    /// Number of indexed (finite) points.
    pub fn len(&self) -> usize {
        self.original.len()
    }

    /// Whether the tree holds no point (never true for a built tree).
    pub fn is_empty(&self) -> bool {
        self.original.is_empty()
    }

    /// The indexed points' input indices, in the tree's (leaf) order.
    pub fn leaf_order(&self) -> &[u32] {
        &self.original
    }

    /// The indexed points in the tree's (leaf) order.
    pub fn leaf_points(&self) -> impl Iterator<Item = [f32; 3]> + '_ {
        self.xs.iter().zip(&self.ys).zip(&self.zs).map(|((&x, &y), &z)| [x, y, z])
    }

    /// Fills `buf` with the `k` nearest indexed points to `query`, nearest first.
    pub fn search(&self, query: [f32; 3], k: usize, buf: &mut KnnBuffer) {
        self.search_unsorted(query, k, buf);
        buf.finish();
    }

    /// Like [`Self::search`] but leaves the candidates in heap order (no final sort).
    fn search_unsorted(&self, query: [f32; 3], k: usize, buf: &mut KnnBuffer) {
        buf.reset(k);
        if k > 0 {
            self.search_from(0, query, 0.0, [0.0; 3], buf);
        }
    }

    /// The `k` nearest indexed points to `query` (the query itself included when indexed),
    /// nearest first, written into `out` (cleared first); indices refer to the input slice.
    pub fn knn_into(&self, query: &Point3<f32>, k: usize, buf: &mut KnnBuffer, out: &mut Vec<Neighbour>) {
        self.search([query.x, query.y, query.z], k, buf);
        out.clear();
        out.extend(buf.found().map(|(d, i)| Neighbour { index: self.input_index(i), distance_sq_m2: d }));
    }

    /// The indexed point nearest to `query` among those strictly nearer than `bound_sq`
    /// (squared): `(input index, squared distance)`, or `None` when there is none. Allocation-
    /// free; a tight bound (a candidate already known) prunes most of the tree.
    pub fn nearest_below(&self, query: [f32; 3], bound_sq: f32) -> Option<(usize, f32)> {
        let mut best = NearestOne { distance_sq: bound_sq, item: u32::MAX };
        self.search_from(0, query, 0.0, [0.0; 3], &mut best);
        (best.item != u32::MAX).then(|| (self.input_index(best.item), best.distance_sq))
    }

    #[inline]
    fn input_index(&self, leaf_index: u32) -> usize {
        self.original.get(leaf_index as usize).map_or(usize::MAX, |&i| i as usize)
    }

    /// Runs `f(input_index, neighbours)` for every indexed point with its `k` nearest
    /// neighbours (itself included, in no particular order) on rayon, and returns the results
    /// in input order; points left out of the tree (non-finite) get `missing`.
    ///
    /// The points are processed in groups of neighbouring leaves (one subtree of at most
    /// [`GROUP_POINTS`] points). One tree search finds the k-th neighbour distance `r0` of the
    /// group's middle point `q0`; by the triangle inequality every other point `q` of the
    /// group has its k-th neighbour within `r0 + |q - q0|`, so one gathering of the leaves
    /// near `q0` holds every neighbour of the whole group, and each query is a short
    /// scan of those candidates instead of its own tree search. Each answered query tightens
    /// the bounds of the later ones, and a query first tries a limit just above the previous
    /// query's k-th distance (neighbouring points have similar ones), so it usually admits
    /// barely more than k candidates. A query that finds fewer than `k` candidates inside its
    /// bound, or whose bound reaches outside the gathered leaves, falls back to the tree
    /// search, so the result is always the exact k nearest.
    pub fn map_all<T, F>(&self, k: usize, missing: T, f: F) -> Vec<T>
    where
        T: Clone + Send + Sync,
        F: Fn(usize, &[Neighbour]) -> T + Sync,
    {
        let in_leaf_order = self.map_all_in_leaf_order(k, missing.clone(), f);
        let mut out = vec![missing; self.input_len];
        self.scatter_from_leaf_order(in_leaf_order, &mut out);
        out
    }

    /// Writes values given in the tree's leaf order (one per indexed point, as
    /// [`Self::map_all_in_leaf_order`] returns them) to their input indices in `out`; slots of
    /// points left out of the tree, and indices beyond `out`, are left as they are.
    pub fn scatter_from_leaf_order<T>(&self, in_leaf_order: impl IntoIterator<Item = T>, out: &mut [T]) {
        for (value, &i) in in_leaf_order.into_iter().zip(&self.original) {
            if let Some(slot) = out.get_mut(i as usize) {
                *slot = value;
            }
        }
    }

    /// [`Self::map_all`] with the results in the tree's leaf order: entry `j` belongs to
    /// input point `self.leaf_order()[j]`, and points left out of the tree have none. A caller
    /// that scatters the results into arrays of its own saves the reordering copy. `fill`
    /// only initialises the output (every entry is overwritten).
    pub fn map_all_in_leaf_order<T, F>(&self, k: usize, fill: T, f: F) -> Vec<T>
    where
        T: Clone + Send + Sync,
        F: Fn(usize, &[Neighbour]) -> T + Sync,
    {
        self.map_all_on(LeafAdmit::detect(), k, fill, f)
    }

    /// [`Self::map_all_in_leaf_order`] with the candidate admission `admit`.
    fn map_all_on<T, F>(&self, admit: LeafAdmit, k: usize, fill: T, f: F) -> Vec<T>
    where
        T: Clone + Send + Sync,
        F: Fn(usize, &[Neighbour]) -> T + Sync,
    {
        let mut groups = Vec::new();
        if let Some(range) = self.collect_groups(0, &mut groups) {
            groups.push(range);
        }
        groups.sort_unstable_by_key(|g| g.0);
        let mut in_leaf_order = vec![fill; self.len()];
        let mut jobs = Vec::with_capacity(groups.len());
        let mut rest = &mut in_leaf_order[..];
        for &(start, end) in &groups {
            let (slots, tail) = rest.split_at_mut(((end - start) as usize).min(rest.len()));
            jobs.push((start as usize, slots));
            rest = tail;
        }
        jobs.into_par_iter().with_min_len(QUERY_CHUNK / GROUP_POINTS).for_each_init(
            || GroupScratch::new(k, admit),
            |scratch, (start, slots)| self.answer_group(start, slots, k, scratch, &f),
        );
        in_leaf_order
    }

    /// Splits the subtree below `node` into query groups of at most [`GROUP_POINTS`] points
    /// (leaf-order ranges): completed groups go to `out`, and a subtree small enough to join
    /// its sibling comes back as a pending range.
    fn collect_groups(&self, node: u32, out: &mut Vec<(u32, u32)>) -> Option<(u32, u32)> {
        let n = self.nodes.get(node as usize)?;
        if n.axis == LEAF {
            return Some((n.left, n.right));
        }
        let left = self.collect_groups(n.left, out);
        let right = self.collect_groups(n.right, out);
        match (left, right) {
            (Some(a), Some(b)) if (b.1 - a.0) as usize <= GROUP_POINTS => Some((a.0, b.1)),
            _ => {
                out.extend(left.into_iter().chain(right));
                None
            }
        }
    }

    /// Answers the queries of leaf-order points `start..start + slots.len()` (see
    /// [`Self::map_all`]), writing `f`'s results into `slots`.
    fn answer_group<T, F>(&self, start: usize, slots: &mut [T], k: usize, s: &mut GroupScratch, f: &F)
    where
        F: Fn(usize, &[Neighbour]) -> T,
    {
        let point = |j: usize| {
            let at = |c: &[f32]| c.get(j).copied().unwrap_or(f32::NAN);
            [at(&self.xs), at(&self.ys), at(&self.zs)]
        };
        let distance = |a: [f32; 3], b: [f32; 3]| {
            let (dx, dy, dz) = (a[0] - b[0], a[1] - b[1], a[2] - b[2]);
            (dx * dx + dy * dy + dz * dz).sqrt()
        };
        let end = start + slots.len();
        let (Some(gx), Some(gy), Some(gz)) =
            (self.xs.get(start..end), self.ys.get(start..end), self.zs.get(start..end))
        else {
            return;
        };
        let q0 = point(start + slots.len() / 2);
        self.search_unsorted(q0, k, &mut s.buf);
        s.centre.clear();
        s.centre.extend(s.buf.unsorted().map(|(d, i)| Neighbour { index: self.input_index(i), distance_sq_m2: d }));
        let filled = s.centre.len() == k;
        let r0 = s.buf.worst().max(0.0).sqrt();
        // Each query's bound on its k-th distance (r0 + its offset from q0, widened a little
        // against rounding) and the radius around q0 that covers the bound balls of the
        // queries near q0; a query far from q0 joins in only once an answered neighbour has
        // tightened its bound enough.
        let widen = |r: f32| r * WIDEN_SCALE + WIDEN_MARGIN;
        let shrink = |r: f32| r * SHRINK_SCALE - WIDEN_MARGIN;
        s.offsets.clear();
        s.offsets.extend(gx.iter().zip(gy).zip(gz).map(|((&x, &y), &z)| distance([x, y, z], q0)));
        s.bounds.clear();
        s.bounds.extend(s.offsets.iter().map(|&o| widen(r0 + o)));
        let reach = s
            .offsets
            .iter()
            .zip(&s.bounds)
            .filter(|&(&o, _)| o > 0.0 && o <= SHARE_REACH * r0)
            .fold(0.0f32, |m, (&o, &b)| m.max(b + o));
        if reach > 0.0 {
            s.gather(self, q0, widen(reach));
        }
        let mut last_r = r0;
        for (jj, slot) in slots.iter_mut().enumerate() {
            let j = start + jj;
            let q = point(j);
            if q == q0 {
                // The group's centre (or a duplicate of it) has the centre's neighbours.
                *slot = f(self.input_index(j as u32), &s.centre);
                continue;
            }
            let bound = s.bounds.get(jj).copied().unwrap_or(f32::INFINITY);
            let offset = s.offsets.get(jj).copied().unwrap_or(f32::INFINITY);
            // The gathered leaves hold every point within `reach - offset` of this query: the
            // limit is its bound where that ball fits inside, else the ball that does (exact
            // too when k candidates fall inside it).
            let limit = if bound + offset <= reach { bound } else { shrink(reach - offset) };
            s.nbrs.clear();
            // First try a tight guess (neighbouring points have similar k-th distances), then
            // the limit: any limit inside the covered ball gives the exact answer as soon
            // as k candidates fall within it.
            let guess = widen(last_r * OPTIMISM);
            let found = if !(filled && limit > 0.0) {
                None
            } else if guess < limit {
                s.select(self, q, guess * guess, k).or_else(|| s.select(self, q, limit * limit, k))
            } else {
                s.select(self, q, limit * limit, k)
            };
            let kth_sq = if let Some(kth_sq) = found {
                s.nbrs.extend(s.picked.get(..k).unwrap_or(&[]).iter().map(|&p| {
                    let (d, i) = unpack(p);
                    Neighbour { index: self.input_index(i), distance_sq_m2: d }
                }));
                kth_sq
            } else {
                self.search_unsorted(q, k, &mut s.buf);
                s.nbrs
                    .extend(s.buf.unsorted().map(|(d, i)| Neighbour { index: self.input_index(i), distance_sq_m2: d }));
                s.buf.worst()
            };
            // The answered query bounds the later ones, usually more tightly than q0 does.
            let r = kth_sq.max(0.0).sqrt();
            if r.is_finite() {
                last_r = r;
            }
            let later = jj + 1..;
            if let (Some(bs), Some(xs), Some(ys), Some(zs)) =
                (s.bounds.get_mut(later.clone()), gx.get(later.clone()), gy.get(later.clone()), gz.get(later))
            {
                s.admit.tighten_bounds(bs, [xs, ys, zs], q, r);
            }
            *slot = f(self.input_index(j as u32), &s.nbrs);
        }
    }

    /// Appends to `leaves` the leaf nodes whose cells come within `radius_sq` (squared) of `q`.
    fn leaves_within(&self, q: [f32; 3], radius_sq: f32, leaves: &mut Vec<u32>) {
        const STACK: usize = 48;
        let mut stack = [(0u32, 0.0f32, [0.0f32; 3]); STACK];
        let mut depth = 1usize;
        while depth > 0 {
            depth -= 1;
            let Some(&(mut node, min_dist, offsets)) = stack.get(depth) else { return };
            while let Some(&n) = self.nodes.get(node as usize) {
                if n.axis == LEAF {
                    leaves.push(node);
                    break;
                }
                let (near, (far, far_dist, far_offsets)) = n.sides(q, min_dist, offsets);
                if far_dist <= radius_sq {
                    match stack.get_mut(depth) {
                        Some(slot) => {
                            *slot = (far, far_dist, far_offsets);
                            depth += 1;
                        }
                        None => self.leaves_within(q, radius_sq, leaves),
                    }
                }
                node = near;
            }
        }
    }

    /// Offers the points of leaf `n` to the buffer (those below its bound, in leaf order).
    #[inline(always)]
    fn scan_leaf<B: Candidates>(&self, path: LeafAdmit, n: Node, q: [f32; 3], buf: &mut B) {
        let (start, end) = (n.left as usize, n.right as usize);
        let (Some(xs), Some(ys), Some(zs)) =
            (self.xs.get(start..end), self.ys.get(start..end), self.zs.get(start..end))
        else {
            return;
        };
        buf.take_leaf(path, [xs, ys, zs], start, q);
    }

    /// Depth-first search below `node` (at squared distance `min_dist` from the query, with
    /// per-axis `offsets` to the cell), nearer child first, with an explicit stack.
    fn search_from<B: Candidates>(&self, node: u32, q: [f32; 3], min_dist: f32, offsets: [f32; 3], buf: &mut B) {
        match LeafAdmit::detect() {
            LeafAdmit::Scalar => self.search_on(LeafAdmit::Scalar, node, q, min_dist, offsets, buf),
            // SAFETY: `LeafAdmit::detect` chose this path only where the CPU has AVX-512F.
            #[cfg(target_arch = "x86_64")]
            LeafAdmit::Avx512 => unsafe { self.search_avx512(node, q, min_dist, offsets, buf) },
        }
    }

    /// [`Self::search_from`] compiled for AVX-512F, so that the leaf scans inline into it.
    ///
    /// # Safety
    /// The CPU must support AVX-512F.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,popcnt,bmi1")]
    unsafe fn search_avx512<B: Candidates>(
        &self,
        node: u32,
        q: [f32; 3],
        min_dist: f32,
        offsets: [f32; 3],
        buf: &mut B,
    ) {
        self.search_on(LeafAdmit::Avx512, node, q, min_dist, offsets, buf);
    }

    /// [`Self::search_from`] on the leaf-scan path `path`.
    #[inline(always)]
    fn search_on<B: Candidates>(
        &self,
        path: LeafAdmit,
        node: u32,
        q: [f32; 3],
        min_dist: f32,
        offsets: [f32; 3],
        buf: &mut B,
    ) {
        const STACK: usize = 48;
        let mut stack = [(0u32, 0.0f32, [0.0f32; 3]); STACK];
        let mut depth = 0usize;
        let (mut node, mut min_dist, mut offsets) = (node, min_dist, offsets);
        loop {
            // Descend to a leaf, deferring the far children.
            while let Some(&n) = self.nodes.get(node as usize) {
                if n.axis == LEAF {
                    self.scan_leaf(path, n, q, buf);
                    break;
                }
                let (near, (far, far_dist, far_offsets)) = n.sides(q, min_dist, offsets);
                let keep = far_dist < buf.worst();
                match stack.get_mut(depth) {
                    // Written either way, kept only when it may hold a better point (no branch
                    // on that coin flip).
                    Some(slot) => {
                        *slot = (far, far_dist, far_offsets);
                        depth += usize::from(keep);
                    }
                    // Deeper than any balanced tree gets; recurse instead of dropping it.
                    None if keep => self.search_from(far, q, far_dist, far_offsets, buf),
                    None => {}
                }
                node = near;
            }
            // Resume at the nearest deferred cell that can still hold a better point.
            loop {
                if depth == 0 {
                    return;
                }
                depth -= 1;
                let Some(&(far, far_dist, far_offsets)) = stack.get(depth) else { return };
                if far_dist < buf.worst() {
                    (node, min_dist, offsets) = (far, far_dist, far_offsets);
                    break;
                }
            }
        }
    }
}

/// Builds the subtree over `items` (point, input index), reordering them into leaf order;
/// node indices in the result are relative to its first node, leaf ranges relative to `base`
/// (the position of `items` in the whole leaf-ordered array).
fn build_subtree(items: &mut [([f32; 3], u32)], base: usize) -> Vec<Node> {
    let mut nodes = Vec::with_capacity(2 * items.len() / LEAF_SIZE + 1);
    build_into(items, base, &mut nodes);
    nodes
}

fn build_into(items: &mut [([f32; 3], u32)], base: usize, nodes: &mut Vec<Node>) {
    let n = items.len();
    if n <= LEAF_SIZE {
        nodes.push(Node { split: 0.0, axis: LEAF, left: base as u32, right: (base + n) as u32 });
        return;
    }
    // The axis of widest spread, judged on an evenly spaced sample of the points (the full
    // bounding box per node cost a third of the build and chose no better axes).
    let (mut lo, mut hi) = ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]);
    for (p, _) in items.iter().step_by((n / AXIS_SAMPLE).max(1)) {
        for a in 0..3 {
            lo[a] = lo[a].min(p[a]);
            hi[a] = hi[a].max(p[a]);
        }
    }
    let axis = (0..3).max_by(|&a, &b| (hi[a] - lo[a]).total_cmp(&(hi[b] - lo[b]))).unwrap_or(0);
    let mid = split_count(n);
    items.select_nth_unstable_by(mid, |a, b| a.0[axis].total_cmp(&b.0[axis]));
    let split = items.get(mid).map_or(0.0, |it| it.0[axis]);
    let at = nodes.len();
    nodes.push(Node { split, axis: axis as u8, left: (at + 1) as u32, right: 0 });
    let (left, right) = items.split_at_mut(mid);
    if n > PARALLEL_BUILD_MIN {
        let (left_nodes, right_nodes) = rayon::join(|| build_subtree(left, base), || build_subtree(right, base + mid));
        append_shifted(nodes, left_nodes);
        let right_at = nodes.len() as u32;
        if let Some(node) = nodes.get_mut(at) {
            node.right = right_at;
        }
        append_shifted(nodes, right_nodes);
    } else {
        build_into(left, base, nodes);
        let right_at = nodes.len() as u32;
        if let Some(node) = nodes.get_mut(at) {
            node.right = right_at;
        }
        build_into(right, base + mid, nodes);
    }
}

/// How many of a node's `n > LEAF_SIZE` points go to its left child: half of its full leaves'
/// worth, rounded up, so that every subtree but the one holding the remainder splits into full
/// leaves. Only one leaf of the tree is then short of [`LEAF_SIZE`] points: a vector leaf scan
/// does the same work for a full leaf as for a short one, and fewer, fuller leaves mean fewer
/// nodes to build and to pass on every search (median splits leave leaves of 8 to 16 points).
/// For `n > LEAF_SIZE` the count lies in `LEAF_SIZE..n`, so both children hold points.
fn split_count(n: usize) -> usize {
    LEAF_SIZE * (n / LEAF_SIZE).div_ceil(2)
}

/// The bounding box of each leaf's points (see [`KnnTree::boxes`]).
fn leaf_boxes(nodes: &[Node], items: &[([f32; 3], u32)]) -> Vec<[f32; 6]> {
    const EMPTY: [f32; 6] =
        [f32::INFINITY, f32::INFINITY, f32::INFINITY, f32::NEG_INFINITY, f32::NEG_INFINITY, f32::NEG_INFINITY];
    nodes
        .iter()
        .map(|n| {
            let points = if n.axis == LEAF { items.get(n.left as usize..n.right as usize).unwrap_or(&[]) } else { &[] };
            points.iter().fold(EMPTY, |mut b, (p, _)| {
                for a in 0..3 {
                    b[a] = b[a].min(p[a]);
                    b[a + 3] = b[a + 3].max(p[a]);
                }
                b
            })
        })
        .collect()
}

/// Points per node (about) whose spread chooses the node's split axis.
const AXIS_SAMPLE: usize = 64;

/// Appends a separately built subtree, shifting its child links by its new position.
fn append_shifted(nodes: &mut Vec<Node>, sub: Vec<Node>) {
    let shift = nodes.len() as u32;
    nodes.extend(sub.into_iter().map(|mut n| {
        if n.axis != LEAF {
            n.left += shift;
            n.right += shift;
        }
        n
    }));
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cloud(n: usize, seed: u64) -> Vec<Point3<f32>> {
        let mut s = seed;
        let mut rnd = move || {
            s = s.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
            ((s >> 40) as f32) / (1u64 << 24) as f32
        };
        (0..n).map(|_| Point3::new(rnd() * 4.0, rnd() * 2.0, (rnd() * 3.0).sin())).collect()
    }

    fn brute(points: &[Point3<f32>], q: &Point3<f32>, k: usize) -> Vec<f32> {
        let mut d: Vec<f32> =
            points.iter().filter(|p| p.coords.iter().all(|v| v.is_finite())).map(|p| (p - q).norm_squared()).collect();
        d.sort_by(f32::total_cmp);
        d.truncate(k);
        d
    }

    #[test]
    fn knn_matches_brute_force_small_and_parallel_builds() {
        for (n, seed) in [(1usize, 1u64), (7, 2), (500, 3), (40_000, 4)] {
            let mut points = cloud(n, seed);
            if n > 10 {
                points[5] = Point3::new(f32::NAN, 0.0, 0.0);
            }
            let tree = KnnTree::build(&points).unwrap();
            let mut buf = KnnBuffer::default();
            let mut out = Vec::new();
            for (qi, q) in cloud(50, seed + 100).iter().enumerate() {
                let k = 1 + qi % 20;
                tree.knn_into(q, k, &mut buf, &mut out);
                let want = brute(&points, q, k);
                let got: Vec<f32> = out.iter().map(|nb| nb.distance_sq_m2).collect();
                assert_eq!(got, want, "n {n} query {qi} k {k}");
                for nb in &out {
                    assert_eq!((points[nb.index] - q).norm_squared(), nb.distance_sq_m2);
                }
            }
        }
    }

    /// Every leaf but the one with the remainder is full, and the leaves partition the points.
    #[test]
    fn all_leaves_but_one_are_full() {
        for n in [1usize, 16, 17, 31, 32, 33, 48, 100, 257, 1000, 20_000] {
            let tree = KnnTree::build(&cloud(n, n as u64)).unwrap();
            let sizes: Vec<usize> =
                tree.nodes.iter().filter(|nd| nd.axis == LEAF).map(|nd| (nd.right - nd.left) as usize).collect();
            assert_eq!(sizes.iter().sum::<usize>(), n, "n {n}");
            assert_eq!(sizes.len(), n.div_ceil(LEAF_SIZE), "n {n}: fewest leaves");
            let short = sizes.iter().filter(|&&s| s != LEAF_SIZE).count();
            assert_eq!(short, usize::from(n % LEAF_SIZE != 0), "n {n}: leaves {sizes:?}");
        }
    }

    #[test]
    fn every_leaf_scan_path_searches_like_the_scalar_one() {
        let points = cloud(20_000, 41);
        let tree = KnnTree::build(&points).unwrap();
        let (mut scalar, mut fast) = (KnnBuffer::default(), KnnBuffer::default());
        for (qi, q) in cloud(300, 42).iter().enumerate() {
            let k = 1 + qi % 24;
            let q = [q.x, q.y, q.z];
            scalar.reset(k);
            tree.search_on(LeafAdmit::Scalar, 0, q, 0.0, [0.0; 3], &mut scalar);
            let mut one = [NearestOne { distance_sq: f32::INFINITY, item: u32::MAX }; 2];
            tree.search_on(LeafAdmit::Scalar, 0, q, 0.0, [0.0; 3], &mut one[0]);
            for path in LeafAdmit::available() {
                fast.reset(k);
                tree.search_on(path, 0, q, 0.0, [0.0; 3], &mut fast);
                assert_eq!((&scalar.dist, &scalar.item), (&fast.dist, &fast.item), "{path:?} query {qi} k {k}");
                one[1] = NearestOne { distance_sq: f32::INFINITY, item: u32::MAX };
                tree.search_on(path, 0, q, 0.0, [0.0; 3], &mut one[1]);
                assert_eq!((one[0].distance_sq, one[0].item), (one[1].distance_sq, one[1].item), "{path:?} query {qi}");
            }
        }
    }

    #[test]
    fn map_all_returns_input_order_and_marks_missing_points() {
        let mut points = cloud(3_000, 9);
        points[10] = Point3::new(0.0, f32::INFINITY, 0.0);
        let tree = KnnTree::build(&points).unwrap();
        assert_eq!(tree.len(), 2_999);
        let nearest_other = tree.map_all(2, None, |i, nbrs| {
            assert_eq!(nbrs.len(), 2);
            assert!(nbrs.iter().any(|nb| nb.index == i && nb.distance_sq_m2 == 0.0), "a point is its own neighbour");
            nbrs.iter().find(|nb| nb.index != i).map(|nb| nb.distance_sq_m2)
        });
        assert_eq!(nearest_other[10], None);
        for (i, d) in nearest_other.iter().enumerate().filter(|(i, _)| *i != 10) {
            assert_eq!(*d, Some(brute(&points, &points[i], 2)[1]), "point {i}");
        }
    }

    #[test]
    fn map_all_is_exact_on_duplicates_rings_and_sparse_outliers() {
        // The shapes that defeat shared candidates: a pile of identical points (a scanner's
        // zero returns), scan rings (dense along, sparse across), far isolated points, and a
        // cloud smaller than k.
        let mut points = cloud(1_500, 21);
        points.extend(std::iter::repeat_n(Point3::origin(), 300));
        for ring in 0..6 {
            let r = 3.0 + ring as f32 * 0.7;
            points.extend((0..400).map(|i| {
                let t = i as f32 * std::f32::consts::TAU / 400.0;
                Point3::new(r * t.cos(), r * t.sin(), -1.5 + ring as f32 * 0.05)
            }));
        }
        points.extend((0..20).map(|i| Point3::new(40.0 + i as f32 * 7.0, -30.0, i as f32)));
        points[3] = Point3::new(f32::NAN, 0.0, 0.0);
        let tree = KnnTree::build(&points).unwrap();
        for k in [1usize, 3, 10, 20, 64] {
            // Both admission paths hand over the same neighbours in the same order.
            let lists = |admit| tree.map_all_on(admit, k, Vec::new(), |_, nbrs| nbrs.to_vec());
            let in_leaf_order = lists(LeafAdmit::Scalar);
            for path in LeafAdmit::available() {
                assert_eq!(in_leaf_order, lists(path), "{path:?} k {k}");
            }
            let in_input_order = tree.map_all(k, Vec::new(), |_, nbrs| nbrs.to_vec());
            for (list, &i) in in_leaf_order.iter().zip(tree.leaf_order()) {
                assert_eq!(*list, in_input_order[i as usize], "k {k} point {i}");
            }
            let got = tree.map_all(k, Vec::new(), |i, nbrs| {
                assert!(nbrs.iter().all(|nb| (points[nb.index] - points[i]).norm_squared() == nb.distance_sq_m2));
                let mut d: Vec<f32> = nbrs.iter().map(|nb| nb.distance_sq_m2).collect();
                d.sort_by(f32::total_cmp);
                d
            });
            for (i, d) in got.iter().enumerate() {
                if i == 3 {
                    assert!(d.is_empty());
                    continue;
                }
                assert_eq!(*d, brute(&points, &points[i], k), "k {k} point {i}");
            }
        }
        let small = cloud(7, 5);
        let tree = KnnTree::build(&small).unwrap();
        assert!(tree.map_all(10, 0, |_, nbrs| nbrs.len()).iter().all(|&n| n == 7));
        assert!(tree.map_all(0, 1, |_, nbrs| nbrs.len()).iter().all(|&n| n == 0));
    }

    #[test]
    fn nearest_below_is_the_nearest_inside_the_bound() {
        let mut points = cloud(5_000, 31);
        points[17] = Point3::new(f32::NAN, 0.0, 0.0);
        let tree = KnnTree::build(&points).unwrap();
        let queries = cloud(500, 32).into_iter().map(|q| q + nalgebra::Vector3::new(0.3, -0.2, 0.4));
        for (n, q) in queries.enumerate() {
            let nearest = brute(&points, &q, 1)[0];
            let (i, d2) = tree.nearest_below([q.x, q.y, q.z], f32::INFINITY).unwrap();
            assert_eq!(d2, nearest, "query {n}");
            assert_eq!((points[i] - q).norm_squared(), d2, "query {n}: the index matches the distance");
            // A bound just above the answer keeps it; one at the answer (strict) or below has none.
            assert_eq!(tree.nearest_below([q.x, q.y, q.z], nearest.next_up()).map(|r| r.1), Some(nearest));
            assert_eq!(tree.nearest_below([q.x, q.y, q.z], nearest), None, "query {n}");
            assert_eq!(tree.nearest_below([q.x, q.y, q.z], 0.5 * nearest), None, "query {n}");
        }
    }

    #[test]
    fn errors_on_no_finite_point() {
        assert!(matches!(KnnTree::build(&[]), Err(Error::EmptyCloud { .. })));
        assert!(matches!(KnnTree::build(&[Point3::new(f32::NAN, 0.0, 0.0)]), Err(Error::EmptyCloud { .. })));
    }
}
