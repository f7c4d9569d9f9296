//! Admission of a query's candidates in the whole-cloud k-NN search: which of the gathered
//! leaves come near enough (squared gap from the query to each leaf's box below a limit), and
//! which points of such a leaf lie strictly inside the limit (packed `(distance, index)`
//! words, in leaf order).
//!
//! The scalar path is the reference; the AVX-512 path (`avx512`, chosen at run time) computes
//! the same products and sums in the same order and takes the admitted leaves and words in the
//! same order, so both give identical candidate lists. (An AVX2 port of the same kernels, with
//! bit-mask loops for the missing compress, measured no faster than the scalar path here.)

use crate::knn_tree::LEAF_SIZE;

#[cfg(target_arch = "x86_64")]
mod avx512;

/// Relative part of the whole-cloud search's rounding margin on distance bounds: a bound `r`
/// is widened to `r * WIDEN_SCALE + WIDEN_MARGIN` (and a covered radius shrunk by as much).
pub(crate) const WIDEN_SCALE: f32 = 1.0 + 1e-4;

/// Absolute part of that margin, metres.
pub(crate) const WIDEN_MARGIN: f32 = 1e-6;

/// Slots past the write position that [`LeafAdmit::admit`] may overwrite (every path writes
/// whole blocks; only the admitted words count).
pub(crate) const ADMIT_SLACK: usize = LEAF_SIZE + 1;

/// The bounding boxes of the gathered leaves: one array per axis of their lower (`lo`) and
/// upper (`hi`) corners.
#[derive(Debug, Default)]
pub(crate) struct LeafBoxes {
    /// Lower corners, x, y and z arrays.
    pub lo: [Vec<f32>; 3],
    /// Upper corners, x, y and z arrays.
    pub hi: [Vec<f32>; 3],
}

impl LeafBoxes {
    /// Empties the six arrays (keeping their capacity).
    pub(crate) fn clear(&mut self) {
        self.lo.iter_mut().chain(&mut self.hi).for_each(Vec::clear);
    }

    /// Appends a box given as (min x, y, z, max x, y, z).
    pub(crate) fn push(&mut self, bounds: &[f32; 6]) {
        for axis in 0..3 {
            self.lo[axis].push(bounds[axis]);
            self.hi[axis].push(bounds[axis + 3]);
        }
    }
}

/// Which implementation admits leaves on this CPU.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub(crate) enum LeafAdmit {
    /// Portable code (auto-vectorised distances, branch-free compaction): the reference.
    #[default]
    Scalar,
    /// AVX-512F (with POPCNT and BMI1 for the mask counts): 16 gaps or distances in one
    /// register, mask compare and compress.
    #[cfg(target_arch = "x86_64")]
    Avx512,
}

impl LeafAdmit {
    /// The fastest implementation this CPU runs (probed once; every tree search asks).
    pub(crate) fn detect() -> Self {
        static CHOSEN: std::sync::OnceLock<LeafAdmit> = std::sync::OnceLock::new();
        *CHOSEN.get_or_init(|| {
            #[cfg(target_arch = "x86_64")]
            {
                if std::arch::is_x86_feature_detected!("avx512f")
                    && std::arch::is_x86_feature_detected!("popcnt")
                    && std::arch::is_x86_feature_detected!("bmi1")
                {
                    return Self::Avx512;
                }
            }
            Self::Scalar
        })
    }

    /// Every path this CPU runs, the scalar reference first (the tests compare them).
    #[cfg(test)]
    pub(crate) fn available() -> Vec<Self> {
        let paths = vec![Self::Scalar];
        #[cfg(target_arch = "x86_64")]
        let paths = {
            let mut paths = paths;
            if Self::detect() == Self::Avx512 {
                paths.push(Self::Avx512);
            }
            paths
        };
        paths
    }

    /// The squared distances from `q` of a leaf's points (coordinate arrays `[xs, ys, zs]`; at
    /// most [`LEAF_SIZE`], slots past them infinite) and the bit mask of those strictly below
    /// `limit` (bit `j` for point `j`; empty when the three lengths differ).
    #[inline(always)]
    pub(crate) fn leaf_below(self, [xs, ys, zs]: [&[f32]; 3], q: [f32; 3], limit: f32) -> ([f32; LEAF_SIZE], u32) {
        let n = xs.len();
        if n > LEAF_SIZE || ys.len() != n || zs.len() != n {
            return ([f32::INFINITY; LEAF_SIZE], 0);
        }
        match self {
            Self::Scalar => {
                let dist = leaf_distances(xs, ys, zs, q);
                let mask = dist.iter().enumerate().fold(0u32, |m, (j, &d)| m | (u32::from(d < limit) << j));
                (dist, mask)
            }
            // SAFETY: `detect` chose this path only where the CPU has AVX-512F, and the
            // lengths were checked above.
            #[cfg(target_arch = "x86_64")]
            Self::Avx512 => unsafe { avx512::leaf_below([xs, ys, zs], q, limit) },
        }
    }

    /// The nearest of a leaf's points to `q` (coordinate arrays `[xs, ys, zs]`, at most
    /// [`LEAF_SIZE`]): its squared distance and position, the first of equal ones (infinity and
    /// [`LEAF_SIZE`] for an empty leaf or lengths that differ). Every path gives the same.
    #[inline(always)]
    pub(crate) fn leaf_nearest(self, [xs, ys, zs]: [&[f32]; 3], q: [f32; 3]) -> (f32, usize) {
        let n = xs.len();
        if n == 0 || n > LEAF_SIZE || ys.len() != n || zs.len() != n {
            return (f32::INFINITY, LEAF_SIZE);
        }
        match self {
            Self::Scalar => {
                let dist = leaf_distances(xs, ys, zs, q);
                dist.iter().take(n).enumerate().fold(
                    (f32::INFINITY, LEAF_SIZE),
                    |best, (j, &d)| {
                        if d < best.0 { (d, j) } else { best }
                    },
                )
            }
            // SAFETY: `detect` chose this path only where the CPU has AVX-512F, and the
            // lengths were checked above.
            #[cfg(target_arch = "x86_64")]
            Self::Avx512 => unsafe { avx512::leaf_nearest([xs, ys, zs], q) },
        }
    }

    /// Moves the `k` smallest of the first `n` words of `words` to its front, in their order
    /// there, and returns the largest of them (`scratch`: a buffer the scalar path copies the
    /// words into); `None`, with nothing moved, for `k == 0` or `k > n`. The words must be
    /// distinct. Every path leaves the same words in the same order.
    #[inline(always)]
    pub(crate) fn keep_smallest(self, words: &mut [u64], n: usize, k: usize, scratch: &mut Vec<u64>) -> Option<u64> {
        if k == 0 || k > n || words.len() < n {
            return None;
        }
        #[cfg(target_arch = "x86_64")]
        if self == Self::Avx512 && n <= MAX_RANKED && words.len() >= n + ADMIT_SLACK {
            // SAFETY: `detect` chose this path only where the CPU has AVX-512F; the lengths
            // were checked above (k <= n; k == n keeps every word).
            return Some(unsafe { avx512::keep_smallest(words, n, k) });
        }
        keep_smallest_scalar(words, n, k, scratch)
    }

    /// Lowers each `bounds[j]` to `(r + |p_j - q|) * WIDEN_SCALE + WIDEN_MARGIN` where that is
    /// smaller (the whole-cloud search's rounding margin), for the points `p_j`
    /// (coordinate arrays `[xs, ys, zs]`): an answered query's k-th distance `r` bounds the later
    /// queries of its group (nothing when the lengths differ).
    #[inline(always)]
    pub(crate) fn tighten_bounds(self, bounds: &mut [f32], [xs, ys, zs]: [&[f32]; 3], q: [f32; 3], r: f32) {
        let n = bounds.len();
        if xs.len() != n || ys.len() != n || zs.len() != n {
            return;
        }
        match self {
            Self::Scalar => tighten_bounds_scalar(bounds, [xs, ys, zs], q, r),
            // SAFETY: `detect` chose this path only where the CPU has AVX-512F, and the
            // lengths were checked above.
            #[cfg(target_arch = "x86_64")]
            Self::Avx512 => unsafe { avx512::tighten_bounds(bounds, [xs, ys, zs], q, r) },
        }
    }

    /// Writes the squared gap from `q` to every leaf box into `gaps`, and the indices of the
    /// boxes whose gap is strictly below `limit`, ascending, into `near` (both cleared first;
    /// nothing when the six arrays differ in length).
    pub(crate) fn near_leaves(
        self,
        boxes: &LeafBoxes,
        q: [f32; 3],
        limit: f32,
        gaps: &mut Vec<f32>,
        near: &mut Vec<u32>,
    ) {
        gaps.clear();
        near.clear();
        let n = boxes.lo[0].len();
        if boxes.lo.iter().chain(&boxes.hi).any(|axis| axis.len() != n) {
            return;
        }
        match self {
            Self::Scalar => near_leaves_scalar(boxes, q, limit, gaps, near),
            // SAFETY: `detect` chose this path only where the CPU has AVX-512F, and the
            // lengths were checked above.
            #[cfg(target_arch = "x86_64")]
            Self::Avx512 => unsafe { avx512::near_leaves(boxes, q, limit, gaps, near) },
        }
    }

    /// Writes into `out` (from its start) the packed word ([`pack`]) of every point of the
    /// leaf (coordinate arrays `[xs, ys, zs]`, leaf-order indices from `first`) whose squared
    /// distance to `q` is strictly below `limit`, in leaf order, and returns their count.
    /// `out` must hold at least [`ADMIT_SLACK`] words and the leaf at most [`LEAF_SIZE`]
    /// points (otherwise nothing is admitted).
    #[inline(always)]
    pub(crate) fn admit(
        self,
        [xs, ys, zs]: [&[f32]; 3],
        first: u32,
        q: [f32; 3],
        limit: f32,
        out: &mut [u64],
    ) -> usize {
        let n = xs.len();
        if n > LEAF_SIZE || ys.len() != n || zs.len() != n || out.len() < ADMIT_SLACK {
            return 0;
        }
        match self {
            Self::Scalar => admit_scalar(xs, ys, zs, q, limit, first, out),
            // SAFETY: `detect` chose this path only where the CPU has AVX-512F, and the
            // lengths were checked above.
            #[cfg(target_arch = "x86_64")]
            Self::Avx512 => unsafe { avx512::admit(xs, ys, zs, q, limit, first, out) },
        }
    }
}

/// Up to this many words beyond k, the scalar [`LeafAdmit::keep_smallest`] finds the k-th by
/// passes for the largest instead of a selection on a copy.
const FEW_EXTRA: usize = 6;

/// Most words the AVX-512 path of [`LeafAdmit::keep_smallest`] ranks (eight registers of
/// eight; beyond, it takes the scalar path).
#[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
pub(crate) const MAX_RANKED: usize = 64;

/// A candidate as one integer word: the squared distance's bits above the leaf-order index.
/// Distances are non-negative, so their bit patterns order like the values.
#[inline(always)]
pub(crate) fn pack(distance_sq: f32, item: u32) -> u64 {
    (u64::from(distance_sq.to_bits()) << 32) | u64::from(item)
}

/// The (squared distance, leaf-order index) of a [`pack`]ed candidate.
#[inline(always)]
pub(crate) fn unpack(word: u64) -> (f32, u32) {
    (f32::from_bits((word >> 32) as u32), word as u32)
}

/// Squared gap from `q` to the box `lo..hi` (zero inside).
#[inline(always)]
fn box_gap(lo: [f32; 3], hi: [f32; 3], q: [f32; 3]) -> f32 {
    let gx = (lo[0] - q[0]).max(q[0] - hi[0]).max(0.0);
    let gy = (lo[1] - q[1]).max(q[1] - hi[1]).max(0.0);
    let gz = (lo[2] - q[2]).max(q[2] - hi[2]).max(0.0);
    gx * gx + gy * gy + gz * gz
}

/// Reference path of [`LeafAdmit::tighten_bounds`] (lengths checked by the caller).
#[inline(always)]
fn tighten_bounds_scalar(bounds: &mut [f32], [xs, ys, zs]: [&[f32]; 3], q: [f32; 3], r: f32) {
    for (((b, &x), &y), &z) in bounds.iter_mut().zip(xs).zip(ys).zip(zs) {
        let (dx, dy, dz) = (x - q[0], y - q[1], z - q[2]);
        let reach = r + (dx * dx + dy * dy + dz * dz).sqrt();
        *b = b.min(reach * WIDEN_SCALE + WIDEN_MARGIN);
    }
}

/// Reference path of [`LeafAdmit::near_leaves`] (lengths checked by the caller).
#[inline(always)]
fn near_leaves_scalar(boxes: &LeafBoxes, q: [f32; 3], limit: f32, gaps: &mut Vec<f32>, near: &mut Vec<u32>) {
    leaf_gaps(boxes, q, gaps);
    near.extend(gaps.iter().zip(0u32..).filter(|&(&g, _)| g < limit).map(|(_, i)| i));
}

/// Appends the squared gap from `q` to every leaf box to `gaps` (the scalar path's selection
/// visits every leaf and skips the far ones itself: a list of the near ones costs it more).
#[inline(always)]
pub(crate) fn leaf_gaps(boxes: &LeafBoxes, q: [f32; 3], gaps: &mut Vec<f32>) {
    let [lx, ly, lz] = &boxes.lo;
    let [hx, hy, hz] = &boxes.hi;
    gaps.extend(
        lx.iter()
            .zip(ly)
            .zip(lz)
            .zip(hx.iter().zip(hy).zip(hz))
            .map(|(((&lx, &ly), &lz), ((&hx, &hy), &hz))| box_gap([lx, ly, lz], [hx, hy, hz], q)),
    );
}

/// Squared distances from `q` of up to [`LEAF_SIZE`] points (the rest infinite).
#[inline(always)]
pub(crate) fn leaf_distances(xs: &[f32], ys: &[f32], zs: &[f32], q: [f32; 3]) -> [f32; LEAF_SIZE] {
    let mut dist = [f32::INFINITY; LEAF_SIZE];
    for (((d, &x), &y), &z) in dist.iter_mut().zip(xs).zip(ys).zip(zs) {
        let (dx, dy, dz) = (x - q[0], y - q[1], z - q[2]);
        *d = dx * dx + dy * dy + dz * dz;
    }
    dist
}

/// Reference path of [`LeafAdmit::keep_smallest`]: the k-th smallest word from a selection
/// on a copy, then the words up to it compacted to the front in order.
fn keep_smallest_scalar(words: &mut [u64], n: usize, k: usize, scratch: &mut Vec<u64>) -> Option<u64> {
    let front = words.get_mut(..n)?;
    let extra = n.checked_sub(k)?;
    let kth = if extra <= FEW_EXTRA {
        // Barely more than k (the usual case with a tight limit): the k-th smallest is the
        // smallest of the (extra + 1) largest, kept ascending in a few slots over one pass.
        let mut slots = [0u64; FEW_EXTRA + 1];
        let top = slots.get_mut(..=extra)?;
        let (head, rest) = front.split_at(extra + 1);
        top.copy_from_slice(head);
        top.sort_unstable();
        for &w in rest {
            let Some(&smallest) = top.first() else { break };
            if w > smallest {
                // Drop the smallest, slide the larger ones down until w fits.
                let mut at = 0;
                while let Some(&next) = top.get(at + 1).filter(|&&next| next < w) {
                    top[at] = next;
                    at += 1;
                }
                top[at] = w;
            }
        }
        *top.first()?
    } else {
        scratch.clear();
        scratch.extend_from_slice(front);
        *scratch.select_nth_unstable(k.checked_sub(1)?).1
    };
    let mut out = 0usize;
    for i in 0..n {
        // out <= i: every word is read before a write can reach its slot.
        let Some(&w) = front.get(i) else { break };
        if let Some(slot) = front.get_mut(out) {
            *slot = w;
        }
        out += usize::from(w <= kth);
    }
    Some(kth)
}

/// Reference path: distances of the leaf, then branch-free compaction (every candidate is
/// written, only those inside the limit advance the end).
#[inline(always)]
fn admit_scalar(xs: &[f32], ys: &[f32], zs: &[f32], q: [f32; 3], limit: f32, first: u32, out: &mut [u64]) -> usize {
    let dist = leaf_distances(xs, ys, zs, q);
    let mut taken = 0usize;
    for (&d, item) in dist.iter().take(xs.len()).zip(first..) {
        if let Some(slot) = out.get_mut(taken) {
            *slot = pack(d, item);
        }
        taken += usize::from(d < limit);
    }
    taken
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Every path this CPU runs admits the same words, in the same order, as the scalar
    /// reference, for every leaf length, limits at and around the distances, and duplicates.
    #[test]
    fn every_path_admits_what_the_scalar_path_admits() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let paths = LeafAdmit::available();
        for trial in 0..4000 {
            let n = trial % (LEAF_SIZE + 1);
            let mut coords = |spread: f32| -> Vec<f32> { (0..n).map(|_| rng.random_range(-spread..spread)).collect() };
            let (mut xs, ys, zs) = (coords(1.0), coords(1.0), coords(0.1));
            if n > 3 {
                xs[1] = xs[0];
            }
            let q = [rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), rng.random_range(-0.1..0.1)];
            let mut all = vec![0u64; ADMIT_SLACK];
            let everything = admit_scalar(&xs, &ys, &zs, q, f32::INFINITY, 0, &mut all);
            assert_eq!(everything, n);
            // Limits: none, exactly one candidate's distance (strict, so it is left out), a random one.
            let exact = all.first().map_or(0.5, |&w| unpack(w).0);
            for limit in [0.0, exact, rng.random_range(0.0..2.0), f32::INFINITY] {
                let first = rng.random_range(0..1_000_000u32);
                let mut expected = vec![0u64; ADMIT_SLACK];
                let count = admit_scalar(&xs, &ys, &zs, q, limit, first, &mut expected);
                for &path in &paths {
                    let mut got = vec![u64::MAX; ADMIT_SLACK];
                    let got_count = path.admit([&xs, &ys, &zs], first, q, limit, &mut got);
                    assert_eq!(got_count, count, "{path:?}, n {n}, limit {limit}");
                    assert_eq!(got[..count], expected[..count], "{path:?}, n {n}, limit {limit}");
                }
            }
        }
    }

    /// Every path finds the same gaps and near leaves as the scalar one, for box counts around
    /// the 16-lane steps, queries inside and outside the boxes, and limits at a gap.
    #[test]
    fn every_path_finds_the_near_leaves_the_scalar_path_finds() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        for trial in 0..600 {
            let n = trial % 70;
            let mut boxes = LeafBoxes::default();
            for _ in 0..n {
                let corner: [f32; 3] = std::array::from_fn(|_| rng.random_range(-2.0..2.0));
                let size: [f32; 3] = std::array::from_fn(|_| rng.random_range(0.0..0.5));
                let [x, y, z] = corner;
                boxes.push(&[x, y, z, x + size[0], y + size[1], z + size[2]]);
            }
            let q = [rng.random_range(-2.0..2.0), rng.random_range(-2.0..2.0), rng.random_range(-2.0..2.0)];
            let (mut gaps, mut near) = (Vec::new(), Vec::new());
            near_leaves_scalar(&boxes, q, f32::INFINITY, &mut gaps, &mut near);
            let at_gap = gaps.get(n / 2).copied().unwrap_or(1.0);
            for limit in [0.0, at_gap, rng.random_range(0.0..4.0), f32::INFINITY] {
                let (mut want_gaps, mut want_near) = (Vec::new(), Vec::new());
                LeafAdmit::Scalar.near_leaves(&boxes, q, limit, &mut want_gaps, &mut want_near);
                for path in LeafAdmit::available() {
                    let (mut got_gaps, mut got_near) = (vec![7.0], vec![7]);
                    path.near_leaves(&boxes, q, limit, &mut got_gaps, &mut got_near);
                    assert_eq!((&got_gaps, &got_near), (&want_gaps, &want_near), "{path:?} n {n}, limit {limit}");
                }
                assert!(want_near.iter().all(|&i| want_gaps[i as usize] < limit));
            }
        }
        let mut boxes = LeafBoxes::default();
        boxes.hi[0].push(1.0);
        let (mut gaps, mut near) = (vec![1.0], vec![1]);
        LeafAdmit::detect().near_leaves(&boxes, [0.0; 3], 1.0, &mut gaps, &mut near);
        assert!(gaps.is_empty() && near.is_empty(), "mismatched arrays give nothing");
    }

    /// Every path keeps the k smallest words in their order, beyond the ranked sizes too.
    #[test]
    fn every_path_keeps_the_smallest_words_in_order() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let mut scratch = Vec::new();
        for trial in 0..3000 {
            let n = 1 + trial % (MAX_RANKED + 8);
            let k = 1 + trial % n;
            // Distinct words, some with equal distances (ties broken by the index part).
            let words: Vec<u64> = (0..n).map(|i| pack(f32::from(rng.random_range(0u8..40)), i as u32 * 7)).collect();
            let mut sorted = words.clone();
            sorted.sort_unstable();
            let kth = sorted[k - 1];
            let want: Vec<u64> = words.iter().copied().filter(|&w| w <= kth).collect();
            for path in LeafAdmit::available() {
                let mut got = words.clone();
                got.resize(n + ADMIT_SLACK, 0);
                assert_eq!(path.keep_smallest(&mut got, n, k, &mut scratch), Some(kth), "{path:?} n {n} k {k}");
                assert_eq!(got[..k], want[..], "{path:?} n {n} k {k}");
            }
        }
        let mut words = vec![1u64, 2, 3];
        for path in LeafAdmit::available() {
            assert_eq!(path.keep_smallest(&mut words, 3, 1, &mut scratch), Some(1), "no slack: the scalar path");
            assert_eq!(path.keep_smallest(&mut words, 3, 0, &mut scratch), None);
            assert_eq!(path.keep_smallest(&mut words, 3, 4, &mut scratch), None);
            assert_eq!(path.keep_smallest(&mut words, 4, 2, &mut scratch), None, "fewer words than n");
        }
    }

    /// Every path tightens the bounds exactly as the scalar one, infinite bounds included.
    #[test]
    fn every_path_tightens_the_bounds_the_scalar_path_tightens() {
        let mut rng = ChaCha8Rng::seed_from_u64(13);
        for trial in 0..500 {
            let n = trial % 40;
            let mut coords = || -> Vec<f32> { (0..n).map(|_| rng.random_range(-3.0..3.0)).collect() };
            let (xs, ys, zs) = (coords(), coords(), coords());
            let bounds: Vec<f32> =
                (0..n).map(|j| if j % 5 == 0 { f32::INFINITY } else { rng.random_range(0.0..6.0) }).collect();
            let q = [rng.random_range(-3.0..3.0), rng.random_range(-3.0..3.0), rng.random_range(-3.0..3.0)];
            let r = rng.random_range(0.0..1.0);
            let mut want = bounds.clone();
            LeafAdmit::Scalar.tighten_bounds(&mut want, [&xs, &ys, &zs], q, r);
            for path in LeafAdmit::available() {
                let mut got = bounds.clone();
                path.tighten_bounds(&mut got, [&xs, &ys, &zs], q, r);
                assert_eq!(got, want, "{path:?} n {n}");
            }
            assert!(want.iter().zip(&bounds).all(|(w, b)| w <= b));
        }
        let mut bounds = vec![1.0f32; 3];
        LeafAdmit::detect().tighten_bounds(&mut bounds, [&[0.0; 2], &[0.0; 3], &[0.0; 3]], [0.0; 3], 0.0);
        assert_eq!(bounds, [1.0; 3], "mismatched lengths leave the bounds");
    }

    /// Every path picks the same nearest point of a leaf, the first of equal ones, as the
    /// scalar reference does: every leaf length, random points, duplicates and ties.
    #[test]
    fn every_path_finds_the_nearest_point_of_a_leaf_the_scalar_path_finds() {
        let mut rng = ChaCha8Rng::seed_from_u64(23);
        for round in 0..3000 {
            let n = 1 + round % LEAF_SIZE;
            let coordinate = |rng: &mut ChaCha8Rng| -> Vec<f32> {
                (0..n)
                    .map(|_| if round % 3 == 0 { rng.random_range(0..3) as f32 } else { rng.random_range(-5.0..5.0) })
                    .collect()
            };
            let (xs, ys, zs) = (coordinate(&mut rng), coordinate(&mut rng), coordinate(&mut rng));
            let q = [rng.random_range(-6.0..6.0), rng.random_range(-6.0..6.0), rng.random_range(-6.0..6.0)];
            let want = LeafAdmit::Scalar.leaf_nearest([&xs, &ys, &zs], q);
            assert!(want.1 < n, "round {round}: a nearest point");
            for path in LeafAdmit::available() {
                let got = path.leaf_nearest([&xs, &ys, &zs], q);
                assert_eq!(got, want, "round {round}: {path:?}");
            }
        }
        for path in LeafAdmit::available() {
            let empty: [&[f32]; 3] = [&[], &[], &[]];
            assert_eq!(path.leaf_nearest(empty, [0.0; 3]), (f32::INFINITY, LEAF_SIZE));
            assert_eq!(path.leaf_nearest([&[1.0, 2.0], &[0.0], &[0.0, 1.0]], [0.0; 3]), (f32::INFINITY, LEAF_SIZE));
        }
    }

    #[test]
    fn a_short_output_or_an_oversized_leaf_admits_nothing() {
        let xs = [0.0f32; LEAF_SIZE + 1];
        let mut out = vec![0u64; ADMIT_SLACK];
        assert_eq!(LeafAdmit::detect().admit([&xs, &xs, &xs], 0, [0.0; 3], 1.0, &mut out), 0);
        let mut short = vec![0u64; ADMIT_SLACK - 1];
        assert_eq!(LeafAdmit::detect().admit([&xs[..4], &xs[..4], &xs[..4]], 0, [0.0; 3], 1.0, &mut short), 0);
        assert_eq!(LeafAdmit::Scalar.admit([&xs[..4], &xs[..4], &xs[..4]], 0, [0.0; 3], 1.0, &mut out), 4);
    }
}
