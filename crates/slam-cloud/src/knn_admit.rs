//! Admission of a query's candidates in the whole-cloud k-NN search: which of the gathered
//! leaves come near enough (squared gap from the query to each leaf's box below a limit), and
//! which points of such a leaf lie strictly inside the limit (packed `(distance, index)`
//! words, in leaf order).
//!
//! The scalar path is the reference; the AVX-512 path (chosen at run time) computes the same
//! products and sums in the same order and compresses the admitted leaves and words in the
//! same order, so both give identical candidate lists.

use crate::knn_tree::LEAF_SIZE;

/// Slots past the write position that [`LeafAdmit::admit`] may overwrite (every path writes
/// whole blocks; only the admitted words count).
pub(crate) const ADMIT_SLACK: usize = LEAF_SIZE + 1;

/// Which implementation admits leaves on this CPU.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum LeafAdmit {
    /// Portable code (auto-vectorised distances, branch-free compaction).
    Scalar,
    /// AVX-512F (with POPCNT and BMI1 for the mask counts): 16 gaps or distances in one
    /// register, mask compare and compress.
    #[cfg(target_arch = "x86_64")]
    Avx512,
}

impl LeafAdmit {
    /// The fastest implementation this CPU runs.
    pub(crate) fn detect() -> Self {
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
    }

    /// The squared distances from `q` of a leaf's points (coordinates `xs`, `ys`, `zs`; at
    /// most [`LEAF_SIZE`], slots past them infinite) and the bit mask of those strictly below
    /// `limit` (bit `j` for point `j`; empty when the three lengths differ).
    #[inline]
    pub(crate) fn leaf_below(
        self,
        xs: &[f32],
        ys: &[f32],
        zs: &[f32],
        q: [f32; 3],
        limit: f32,
    ) -> ([f32; LEAF_SIZE], u32) {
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
            Self::Avx512 => unsafe { leaf_below_avx512(xs, ys, zs, q, limit) },
        }
    }

    /// Moves the `k` smallest of the first `n` words of `words` to its front, in their order
    /// there, and returns the largest of them (`scratch`: a buffer the scalar path copies the
    /// words into); `None`, with nothing moved, for `k == 0` or `k > n`. The words must be
    /// distinct. Every path leaves the same words in the same order.
    #[inline]
    pub(crate) fn keep_smallest(self, words: &mut [u64], n: usize, k: usize, scratch: &mut Vec<u64>) -> Option<u64> {
        if k == 0 || k > n || words.len() < n {
            return None;
        }
        #[cfg(target_arch = "x86_64")]
        if self == Self::Avx512 && n <= MAX_RANKED && words.len() >= n + ADMIT_SLACK {
            // SAFETY: `detect` chose this path only where the CPU has AVX-512F; the lengths
            // were checked above (k <= n; k == n keeps every word).
            return Some(unsafe { keep_smallest_avx512(words, n, k) });
        }
        keep_smallest_scalar(words, n, k, scratch)
    }

    /// Lowers each `bounds[j]` to `widen(r + |p_j - q|)` where that is smaller (`widen(x) = x
    /// (1 + 1e-4) + 1e-6`, the whole-cloud search's rounding margin), for the points `p_j`
    /// (coordinate arrays `[xs, ys, zs]`): an answered query's k-th distance `r` bounds the later
    /// queries of its group (nothing when the lengths differ).
    #[inline]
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
            Self::Avx512 => unsafe { tighten_bounds_avx512(bounds, [xs, ys, zs], q, r) },
        }
    }

    /// Writes the squared gap from `q` to every leaf box (`lo`, `hi`: one array per axis of
    /// the boxes' lower and upper corners) into `gaps`, and the indices of the boxes whose gap
    /// is strictly below `limit`, ascending, into `near` (both cleared first; nothing when the
    /// six arrays differ in length).
    pub(crate) fn near_leaves(
        self,
        lo: &[Vec<f32>; 3],
        hi: &[Vec<f32>; 3],
        q: [f32; 3],
        limit: f32,
        gaps: &mut Vec<f32>,
        near: &mut Vec<u32>,
    ) {
        gaps.clear();
        near.clear();
        let n = lo[0].len();
        if lo.iter().chain(hi).any(|axis| axis.len() != n) {
            return;
        }
        match self {
            Self::Scalar => near_leaves_scalar(lo, hi, q, limit, gaps, near),
            // SAFETY: `detect` chose this path only where the CPU has AVX-512F, and the
            // lengths were checked above.
            #[cfg(target_arch = "x86_64")]
            Self::Avx512 => unsafe { near_leaves_avx512(lo, hi, q, limit, gaps, near) },
        }
    }

    /// Writes into `out` (from its start) the packed word ([`pack`]) of every point of the
    /// leaf (coordinate arrays `[xs, ys, zs]`, leaf-order indices from `first`) whose squared
    /// distance to `q` is strictly below `limit`, in leaf order, and returns their count.
    /// `out` must hold at least [`ADMIT_SLACK`] words and the leaf at most [`LEAF_SIZE`]
    /// points (otherwise nothing is admitted).
    #[inline]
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
            Self::Avx512 => unsafe { admit_avx512(xs, ys, zs, q, limit, first, out) },
        }
    }
}

/// Most words the AVX-512 path of [`LeafAdmit::keep_smallest`] ranks (eight registers of
/// eight; beyond, it takes the scalar path).
pub(crate) const MAX_RANKED: usize = 64;

/// A candidate as one integer word: the squared distance's bits above the leaf-order index.
/// Distances are non-negative, so their bit patterns order like the values.
#[inline]
pub(crate) fn pack(distance_sq: f32, item: u32) -> u64 {
    (u64::from(distance_sq.to_bits()) << 32) | u64::from(item)
}

/// The (squared distance, leaf-order index) of a [`pack`]ed candidate.
#[inline]
pub(crate) fn unpack(word: u64) -> (f32, u32) {
    (f32::from_bits((word >> 32) as u32), word as u32)
}

/// Squared gap from `q` to the box `lo..hi` (zero inside).
#[inline]
fn box_gap(lo: [f32; 3], hi: [f32; 3], q: [f32; 3]) -> f32 {
    let gx = (lo[0] - q[0]).max(q[0] - hi[0]).max(0.0);
    let gy = (lo[1] - q[1]).max(q[1] - hi[1]).max(0.0);
    let gz = (lo[2] - q[2]).max(q[2] - hi[2]).max(0.0);
    gx * gx + gy * gy + gz * gz
}

/// Reference path of [`LeafAdmit::tighten_bounds`] (lengths checked by the caller).
fn tighten_bounds_scalar(bounds: &mut [f32], [xs, ys, zs]: [&[f32]; 3], q: [f32; 3], r: f32) {
    for (((b, &x), &y), &z) in bounds.iter_mut().zip(xs).zip(ys).zip(zs) {
        let (dx, dy, dz) = (x - q[0], y - q[1], z - q[2]);
        let reach = r + (dx * dx + dy * dy + dz * dz).sqrt();
        *b = b.min(reach * (1.0 + 1e-4) + 1e-6);
    }
}

/// AVX-512F path of [`LeafAdmit::tighten_bounds`]: 16 points per step, the same operations
/// in the same order (square roots are correctly rounded in both).
///
/// # Safety
/// The CPU must support AVX-512F; the four slices have the same length.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,popcnt,bmi1")]
#[inline]
unsafe fn tighten_bounds_avx512(bounds: &mut [f32], [xs, ys, zs]: [&[f32]; 3], q: [f32; 3], r: f32) {
    use std::arch::x86_64::*;
    let n = bounds.len();
    let (qx, qy, qz) = (_mm512_set1_ps(q[0]), _mm512_set1_ps(q[1]), _mm512_set1_ps(q[2]));
    let (rv, scale, margin) = (_mm512_set1_ps(r), _mm512_set1_ps(1.0 + 1e-4), _mm512_set1_ps(1e-6));
    for base in (0..n).step_by(16) {
        let left = n - base;
        let lanes: __mmask16 = if left >= 16 { u16::MAX } else { (1u16 << left) - 1 };
        // SAFETY: masked loads and stores touch only lanes base..n of slices of length n.
        unsafe {
            let dx = _mm512_sub_ps(_mm512_maskz_loadu_ps(lanes, xs.as_ptr().add(base)), qx);
            let dy = _mm512_sub_ps(_mm512_maskz_loadu_ps(lanes, ys.as_ptr().add(base)), qy);
            let dz = _mm512_sub_ps(_mm512_maskz_loadu_ps(lanes, zs.as_ptr().add(base)), qz);
            let d2 = _mm512_add_ps(_mm512_add_ps(_mm512_mul_ps(dx, dx), _mm512_mul_ps(dy, dy)), _mm512_mul_ps(dz, dz));
            let reach = _mm512_add_ps(rv, _mm512_sqrt_ps(d2));
            let widened = _mm512_add_ps(_mm512_mul_ps(reach, scale), margin);
            let b = bounds.as_mut_ptr().add(base);
            let old = _mm512_maskz_loadu_ps(lanes, b);
            _mm512_mask_storeu_ps(b, lanes, _mm512_min_ps(old, widened));
        }
    }
}

/// Reference path of [`LeafAdmit::near_leaves`] (lengths checked by the caller).
fn near_leaves_scalar(
    lo: &[Vec<f32>; 3],
    hi: &[Vec<f32>; 3],
    q: [f32; 3],
    limit: f32,
    gaps: &mut Vec<f32>,
    near: &mut Vec<u32>,
) {
    let [lx, ly, lz] = lo;
    let [hx, hy, hz] = hi;
    gaps.extend(
        lx.iter()
            .zip(ly)
            .zip(lz)
            .zip(hx.iter().zip(hy).zip(hz))
            .map(|(((&lx, &ly), &lz), ((&hx, &hy), &hz))| box_gap([lx, ly, lz], [hx, hy, hz], q)),
    );
    near.extend(gaps.iter().zip(0u32..).filter(|&(&g, _)| g < limit).map(|(_, i)| i));
}

/// AVX-512F path of [`LeafAdmit::near_leaves`]: 16 boxes per step, the gaps as in
/// [`box_gap`], the near indices compressed in order.
///
/// # Safety
/// The CPU must support AVX-512F and the six arrays hold the same count.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,popcnt,bmi1")]
#[inline]
unsafe fn near_leaves_avx512(
    lo: &[Vec<f32>; 3],
    hi: &[Vec<f32>; 3],
    q: [f32; 3],
    limit: f32,
    gaps: &mut Vec<f32>,
    near: &mut Vec<u32>,
) {
    use std::arch::x86_64::*;
    let n = lo[0].len();
    gaps.resize(n, 0.0);
    near.resize(n + 16, 0);
    let limit = _mm512_set1_ps(limit);
    let zero = _mm512_setzero_ps();
    let iota = _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
    let mut count = 0usize;
    for base in (0..n).step_by(16) {
        let left = n - base;
        let lanes: __mmask16 = if left >= 16 { u16::MAX } else { (1u16 << left) - 1 };
        let mut sum = zero;
        for axis in 0..3 {
            // SAFETY: masked loads read only lanes base..n of arrays of length n.
            let (l, h) = unsafe {
                (
                    _mm512_maskz_loadu_ps(lanes, lo[axis].as_ptr().add(base)),
                    _mm512_maskz_loadu_ps(lanes, hi[axis].as_ptr().add(base)),
                )
            };
            let qa = _mm512_set1_ps(q[axis]);
            let g = _mm512_max_ps(_mm512_max_ps(_mm512_sub_ps(l, qa), _mm512_sub_ps(qa, h)), zero);
            let g2 = _mm512_mul_ps(g, g);
            sum = if axis == 0 { g2 } else { _mm512_add_ps(sum, g2) };
        }
        let inside = _mm512_mask_cmp_ps_mask(lanes, sum, limit, _CMP_LT_OQ);
        let indices = _mm512_add_epi32(iota, _mm512_set1_epi32(base as i32));
        // SAFETY: `gaps` holds n values (masked store of lanes base..n); `near` holds n + 16
        // and count <= base, so 16 words from count stay inside.
        unsafe {
            _mm512_mask_storeu_ps(gaps.as_mut_ptr().add(base), lanes, sum);
            _mm512_storeu_si512(near.as_mut_ptr().add(count).cast(), _mm512_maskz_compress_epi32(inside, indices));
        }
        count += inside.count_ones() as usize;
    }
    near.truncate(count);
}

/// Squared distances from `q` of up to [`LEAF_SIZE`] points (the rest infinite).
#[inline]
fn leaf_distances(xs: &[f32], ys: &[f32], zs: &[f32], q: [f32; 3]) -> [f32; LEAF_SIZE] {
    let mut dist = [f32::INFINITY; LEAF_SIZE];
    for (((d, &x), &y), &z) in dist.iter_mut().zip(xs).zip(ys).zip(zs) {
        let (dx, dy, dz) = (x - q[0], y - q[1], z - q[2]);
        *d = dx * dx + dy * dy + dz * dz;
    }
    dist
}

/// The AVX-512F distances of a leaf of `n = xs.len()` points to `q` (masked-off lanes zero)
/// and the lane mask of the points.
///
/// # Safety
/// The CPU must support AVX-512F; `xs`, `ys`, `zs` hold the same count of at most
/// [`LEAF_SIZE`] points.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,popcnt,bmi1")]
#[inline]
unsafe fn leaf_distances_avx512(
    xs: &[f32],
    ys: &[f32],
    zs: &[f32],
    q: [f32; 3],
) -> (std::arch::x86_64::__m512, std::arch::x86_64::__mmask16) {
    use std::arch::x86_64::*;
    let n = xs.len();
    let lanes: __mmask16 = if n >= 16 { u16::MAX } else { (1u16 << n) - 1 };
    // SAFETY: masked loads touch only the `n` lanes inside the slices (masked-off lanes
    // neither read nor fault).
    let (x, y, z) = unsafe {
        (
            _mm512_maskz_loadu_ps(lanes, xs.as_ptr()),
            _mm512_maskz_loadu_ps(lanes, ys.as_ptr()),
            _mm512_maskz_loadu_ps(lanes, zs.as_ptr()),
        )
    };
    let dx = _mm512_sub_ps(x, _mm512_set1_ps(q[0]));
    let dy = _mm512_sub_ps(y, _mm512_set1_ps(q[1]));
    let dz = _mm512_sub_ps(z, _mm512_set1_ps(q[2]));
    let d = _mm512_add_ps(_mm512_add_ps(_mm512_mul_ps(dx, dx), _mm512_mul_ps(dy, dy)), _mm512_mul_ps(dz, dz));
    (d, lanes)
}

/// AVX-512F path of [`LeafAdmit::leaf_below`].
///
/// # Safety
/// As [`leaf_distances_avx512`].
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,popcnt,bmi1")]
#[inline]
unsafe fn leaf_below_avx512(xs: &[f32], ys: &[f32], zs: &[f32], q: [f32; 3], limit: f32) -> ([f32; LEAF_SIZE], u32) {
    use std::arch::x86_64::*;
    // SAFETY: the caller's guarantees are this function's.
    let (d, lanes) = unsafe { leaf_distances_avx512(xs, ys, zs, q) };
    let below = _mm512_mask_cmp_ps_mask(lanes, d, _mm512_set1_ps(limit), _CMP_LT_OQ);
    let mut dist = [f32::INFINITY; LEAF_SIZE];
    // SAFETY: `dist` holds LEAF_SIZE = 16 floats; only the leaf's lanes are stored.
    unsafe { _mm512_mask_storeu_ps(dist.as_mut_ptr(), lanes, d) };
    (dist, u32::from(below))
}

/// Reference path of [`LeafAdmit::keep_smallest`]: the k-th smallest word from a selection
/// on a copy, then the words up to it compacted to the front in order.
fn keep_smallest_scalar(words: &mut [u64], n: usize, k: usize, scratch: &mut Vec<u64>) -> Option<u64> {
    let front = words.get_mut(..n)?;
    scratch.clear();
    scratch.extend_from_slice(front);
    let kth = *scratch.select_nth_unstable(k.checked_sub(1)?).1;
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

/// AVX-512F path of [`LeafAdmit::keep_smallest`]: every word's rank (how many words are
/// smaller) counted against all words at once, then the words of rank below `k` compressed to
/// the front in order.
///
/// # Safety
/// The CPU must support AVX-512F; `0 < k <= n <= MAX_RANKED` and `words` holds at least
/// `n + ADMIT_SLACK` words.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,popcnt,bmi1")]
#[inline]
unsafe fn keep_smallest_avx512(words: &mut [u64], n: usize, k: usize) -> u64 {
    use std::arch::x86_64::*;
    const CHUNKS: usize = MAX_RANKED / 8;
    let chunks = n.div_ceil(8);
    let lanes = |c: usize| -> __mmask8 {
        let left = n.saturating_sub(8 * c);
        if left >= 8 { u8::MAX } else { (1u8 << left) - 1 }
    };
    let ptr = words.as_mut_ptr();
    let mut values = [_mm512_setzero_si512(); CHUNKS];
    let mut ranks = [_mm512_setzero_si512(); CHUNKS];
    for (c, v) in values.iter_mut().enumerate().take(chunks) {
        // SAFETY: masked loads read only words below n.
        *v = unsafe { _mm512_maskz_loadu_epi64(lanes(c), ptr.add(8 * c).cast()) };
    }
    let one = _mm512_set1_epi64(1);
    for j in 0..n {
        // SAFETY: j < n <= words.len().
        let w = _mm512_set1_epi64(unsafe { *ptr.add(j) } as i64);
        for c in 0..chunks {
            let (Some(v), Some(r)) = (values.get(c), ranks.get_mut(c)) else { break };
            let smaller = _mm512_cmplt_epu64_mask(w, *v);
            *r = _mm512_mask_add_epi64(*r, smaller, *r, one);
        }
    }
    let below = _mm512_set1_epi64(k as i64);
    let (mut out, mut largest) = (0usize, 0u64);
    for c in 0..chunks {
        let (Some(&v), Some(&r)) = (values.get(c), ranks.get(c)) else { break };
        let keep = _mm512_mask_cmplt_epu64_mask(lanes(c), r, below);
        largest = largest.max(_mm512_mask_reduce_max_epu64(keep, v));
        // SAFETY: out <= k < n and words holds n + ADMIT_SLACK >= out + 8 words; the chunks
        // were all loaded above, so the stores overwrite nothing still to be read.
        unsafe { _mm512_storeu_si512(ptr.add(out).cast(), _mm512_maskz_compress_epi64(keep, v)) };
        out += keep.count_ones() as usize;
    }
    largest
}

/// Reference path: distances of the leaf, then branch-free compaction (every candidate is
/// written, only those inside the limit advance the end).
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

/// AVX-512F path: masked loads of the leaf, the distances as in [`admit_scalar`] (separate
/// multiplies and adds, no fused rounding), a mask compare, and two 8-word compressions.
///
/// # Safety
/// The CPU must support AVX-512F; `xs`, `ys`, `zs` hold the same count of at most
/// [`LEAF_SIZE`] points and `out` at least [`ADMIT_SLACK`] words.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,popcnt,bmi1")]
#[inline]
unsafe fn admit_avx512(
    xs: &[f32],
    ys: &[f32],
    zs: &[f32],
    q: [f32; 3],
    limit: f32,
    first: u32,
    out: &mut [u64],
) -> usize {
    use std::arch::x86_64::*;
    // SAFETY: the caller's guarantees include those of `leaf_distances_avx512`.
    let (d, lanes) = unsafe { leaf_distances_avx512(xs, ys, zs, q) };
    let inside = _mm512_mask_cmp_ps_mask(lanes, d, _mm512_set1_ps(limit), _CMP_LT_OQ);
    let bits = _mm512_castps_si512(d);
    let items = _mm512_add_epi32(
        _mm512_set1_epi32(first as i32),
        _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15),
    );
    let words = |half_bits: __m256i, half_items: __m256i| {
        _mm512_or_si512(_mm512_slli_epi64(_mm512_cvtepu32_epi64(half_bits), 32), _mm512_cvtepu32_epi64(half_items))
    };
    let low = words(_mm512_castsi512_si256(bits), _mm512_castsi512_si256(items));
    let high = words(_mm512_extracti64x4_epi64(bits, 1), _mm512_extracti64x4_epi64(items, 1));
    let (low_mask, high_mask) = ((inside & 0xff) as __mmask8, (inside >> 8) as __mmask8);
    let low_count = low_mask.count_ones() as usize;
    let out_ptr = out.as_mut_ptr();
    // SAFETY: `out` holds at least ADMIT_SLACK = 17 words; the stores write words 0..8 and
    // low_count..low_count + 8 <= 16.
    unsafe {
        _mm512_storeu_si512(out_ptr.cast(), _mm512_maskz_compress_epi64(low_mask, low));
        _mm512_storeu_si512(out_ptr.add(low_count).cast(), _mm512_maskz_compress_epi64(high_mask, high));
    }
    low_count + high_mask.count_ones() as usize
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
        let paths: Vec<LeafAdmit> = [LeafAdmit::Scalar, LeafAdmit::detect()].into_iter().collect();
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
            let (mut lo, mut hi): ([Vec<f32>; 3], [Vec<f32>; 3]) = Default::default();
            for _ in 0..n {
                for axis in 0..3 {
                    let a: f32 = rng.random_range(-2.0..2.0);
                    lo[axis].push(a);
                    hi[axis].push(a + rng.random_range(0.0..0.5));
                }
            }
            let q = [rng.random_range(-2.0..2.0), rng.random_range(-2.0..2.0), rng.random_range(-2.0..2.0)];
            let (mut gaps, mut near) = (Vec::new(), Vec::new());
            near_leaves_scalar(&lo, &hi, q, f32::INFINITY, &mut gaps, &mut near);
            let at_gap = gaps.get(n / 2).copied().unwrap_or(1.0);
            for limit in [0.0, at_gap, rng.random_range(0.0..4.0), f32::INFINITY] {
                let (mut want_gaps, mut want_near) = (Vec::new(), Vec::new());
                LeafAdmit::Scalar.near_leaves(&lo, &hi, q, limit, &mut want_gaps, &mut want_near);
                let (mut got_gaps, mut got_near) = (vec![7.0], vec![7]);
                LeafAdmit::detect().near_leaves(&lo, &hi, q, limit, &mut got_gaps, &mut got_near);
                assert_eq!((&got_gaps, &got_near), (&want_gaps, &want_near), "n {n}, limit {limit}");
                assert!(want_near.iter().all(|&i| want_gaps[i as usize] < limit));
            }
        }
        let (lo, mut hi): ([Vec<f32>; 3], [Vec<f32>; 3]) = (Default::default(), Default::default());
        hi[0].push(1.0);
        let (mut gaps, mut near) = (vec![1.0], vec![1]);
        LeafAdmit::detect().near_leaves(&lo, &hi, [0.0; 3], 1.0, &mut gaps, &mut near);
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
            for path in [LeafAdmit::Scalar, LeafAdmit::detect()] {
                let mut got = words.clone();
                got.resize(n + ADMIT_SLACK, 0);
                assert_eq!(path.keep_smallest(&mut got, n, k, &mut scratch), Some(kth), "{path:?} n {n} k {k}");
                assert_eq!(got[..k], want[..], "{path:?} n {n} k {k}");
            }
        }
        let mut words = vec![1u64, 2, 3];
        for path in [LeafAdmit::Scalar, LeafAdmit::detect()] {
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
            let mut got = bounds.clone();
            LeafAdmit::detect().tighten_bounds(&mut got, [&xs, &ys, &zs], q, r);
            assert_eq!(got, want, "n {n}");
            assert!(want.iter().zip(&bounds).all(|(w, b)| w <= b));
        }
        let mut bounds = vec![1.0f32; 3];
        LeafAdmit::detect().tighten_bounds(&mut bounds, [&[0.0; 2], &[0.0; 3], &[0.0; 3]], [0.0; 3], 0.0);
        assert_eq!(bounds, [1.0; 3], "mismatched lengths leave the bounds");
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
