//! The AVX-512F kernels of the candidate admission (16 lanes; chosen at run time with POPCNT
//! and BMI1): the same operations in the same order as the scalar reference in the parent
//! module, so both give identical results.

use std::arch::x86_64::*;

use super::{LeafBoxes, MAX_RANKED, WIDEN_MARGIN, WIDEN_SCALE};
use crate::knn_tree::LEAF_SIZE;

/// AVX-512F path of [`super::LeafAdmit::tighten_bounds`]: 16 points per step, the same operations
/// in the same order (square roots are correctly rounded in both).
///
/// # Safety
/// The CPU must support AVX-512F; the four slices have the same length.
#[target_feature(enable = "avx512f,popcnt,bmi1")]
#[inline]
pub(super) unsafe fn tighten_bounds(bounds: &mut [f32], [xs, ys, zs]: [&[f32]; 3], q: [f32; 3], r: f32) {
    let n = bounds.len();
    let (qx, qy, qz) = (_mm512_set1_ps(q[0]), _mm512_set1_ps(q[1]), _mm512_set1_ps(q[2]));
    let (rv, scale, margin) = (_mm512_set1_ps(r), _mm512_set1_ps(WIDEN_SCALE), _mm512_set1_ps(WIDEN_MARGIN));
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

/// AVX-512F path of [`super::LeafAdmit::near_leaves`]: 16 boxes per step, the gaps as in
/// [`super::box_gap`], the near indices compressed in order.
///
/// # Safety
/// The CPU must support AVX-512F and the six arrays hold the same count.
#[target_feature(enable = "avx512f,popcnt,bmi1")]
#[inline]
pub(super) unsafe fn near_leaves(boxes: &LeafBoxes, q: [f32; 3], limit: f32, gaps: &mut Vec<f32>, near: &mut Vec<u32>) {
    let n = boxes.lo[0].len();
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
        for (axis, ((lo, hi), &qa)) in boxes.lo.iter().zip(&boxes.hi).zip(&q).enumerate() {
            // SAFETY: masked loads read only lanes base..n of arrays of length n.
            let (l, h) = unsafe {
                (
                    _mm512_maskz_loadu_ps(lanes, lo.as_ptr().add(base)),
                    _mm512_maskz_loadu_ps(lanes, hi.as_ptr().add(base)),
                )
            };
            let qa = _mm512_set1_ps(qa);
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

/// The AVX-512F distances of a leaf of `n = xs.len()` points to `q` (masked-off lanes zero)
/// and the lane mask of the points.
///
/// # Safety
/// The CPU must support AVX-512F; `xs`, `ys`, `zs` hold the same count of at most
/// [`LEAF_SIZE`] points.
#[target_feature(enable = "avx512f,popcnt,bmi1")]
#[inline]
pub(super) unsafe fn leaf_distances(
    xs: &[f32],
    ys: &[f32],
    zs: &[f32],
    q: [f32; 3],
) -> (std::arch::x86_64::__m512, std::arch::x86_64::__mmask16) {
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

/// AVX-512F path of [`super::LeafAdmit::leaf_below`].
///
/// # Safety
/// As [`leaf_distances`].
#[target_feature(enable = "avx512f,popcnt,bmi1")]
#[inline]
pub(super) unsafe fn leaf_below([xs, ys, zs]: [&[f32]; 3], q: [f32; 3], limit: f32) -> ([f32; LEAF_SIZE], u32) {
    // SAFETY: the caller's guarantees are this function's.
    let (d, lanes) = unsafe { leaf_distances(xs, ys, zs, q) };
    let below = _mm512_mask_cmp_ps_mask(lanes, d, _mm512_set1_ps(limit), _CMP_LT_OQ);
    let mut dist = [f32::INFINITY; LEAF_SIZE];
    // SAFETY: `dist` holds LEAF_SIZE = 16 floats; only the leaf's lanes are stored.
    unsafe { _mm512_mask_storeu_ps(dist.as_mut_ptr(), lanes, d) };
    (dist, u32::from(below))
}

/// AVX-512F path of [`super::LeafAdmit::leaf_nearest`]: the smallest lane by a reduction, and
/// the first lane holding it.
///
/// # Safety
/// The CPU must support AVX-512F; `xs`, `ys`, `zs` hold the same number of floats, 1 to
/// [`LEAF_SIZE`].
#[target_feature(enable = "avx512f,popcnt,bmi1")]
#[inline]
pub(super) unsafe fn leaf_nearest([xs, ys, zs]: [&[f32]; 3], q: [f32; 3]) -> (f32, usize) {
    // SAFETY: the caller's guarantees are this function's.
    let (d, lanes) = unsafe { leaf_distances(xs, ys, zs, q) };
    let least = _mm512_mask_reduce_min_ps(lanes, d);
    let at = _mm512_mask_cmp_ps_mask(lanes, d, _mm512_set1_ps(least), _CMP_EQ_OQ);
    (least, (u32::from(at).trailing_zeros() as usize).min(LEAF_SIZE))
}

/// AVX-512F path of [`super::LeafAdmit::keep_smallest`]: every word's rank (how many words are
/// smaller) counted against all words at once, then the words of rank below `k` compressed to
/// the front in order.
///
/// # Safety
/// The CPU must support AVX-512F; `0 < k <= n <= MAX_RANKED` and `words` holds at least
/// `n + ADMIT_SLACK` words.
#[target_feature(enable = "avx512f,popcnt,bmi1")]
#[inline]
pub(super) unsafe fn keep_smallest(words: &mut [u64], n: usize, k: usize) -> u64 {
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

/// AVX-512F path: masked loads of the leaf, the distances as in [`super::admit_scalar`] (separate
/// multiplies and adds, no fused rounding), a mask compare, and two 8-word compressions.
///
/// # Safety
/// The CPU must support AVX-512F; `xs`, `ys`, `zs` hold the same count of at most
/// [`LEAF_SIZE`] points and `out` at least [`super::ADMIT_SLACK`] words.
#[target_feature(enable = "avx512f,popcnt,bmi1")]
#[inline]
pub(super) unsafe fn admit(
    xs: &[f32],
    ys: &[f32],
    zs: &[f32],
    q: [f32; 3],
    limit: f32,
    first: u32,
    out: &mut [u64],
) -> usize {
    // SAFETY: the caller's guarantees include those of `leaf_distances`.
    let (d, lanes) = unsafe { leaf_distances(xs, ys, zs, q) };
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
