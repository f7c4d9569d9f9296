//! AVX-512 (BW) kernels: 32 disparity lanes per vector, for padded disparity counts that are a
//! multiple of 32 (the dispatcher runs the AVX2 kernels otherwise). The same integer arithmetic
//! as the other paths, on twice the lanes: results are bit-identical.

use std::arch::x86_64::*;

use super::x86::{
    ByteDeltas, ColumnFeed, InMemory, Lanes16, RowFeed, WindowSums, first_lane, split_scratch, update_columns,
    update_columns_small, winner_search,
};
use super::{RowShape, WtaRow};

/// Lanes per AVX-512 vector of u16.
pub const WIDE: usize = 32;

/// # Safety
/// AVX-512 BW must be available; `colsum` holds `l_add.len() * dp` lanes, `r_add` (and `sub`'s right row)
/// at least `l_add.len() + dp - 1` bytes, `sub`'s left row at least `l_add.len()`, `dp` a multiple of 32.
#[target_feature(enable = "avx512f,avx512bw")]
pub unsafe fn update_colsums_avx512(
    colsum: &mut [u16],
    dp: usize,
    l_add: &[u8],
    r_add: &[u8],
    sub: Option<(&[u8], &[u8])>,
) {
    // SAFETY: the caller's contract, on a function compiled for AVX-512 BW.
    unsafe { update_columns::<__m512i>(colsum, dp, l_add, r_add, sub) }
}

/// # Safety
/// AVX-512 BW must be available; as [`update_colsums_avx512`] with `sub` given, and every `|l - r|`
/// of the four rows is at most 127.
#[target_feature(enable = "avx512f,avx512bw")]
pub unsafe fn update_colsums_small_avx512(colsum: &mut [u16], dp: usize, add: (&[u8], &[u8]), sub: (&[u8], &[u8])) {
    // SAFETY: the caller's contract, on a function compiled for AVX-512 BW.
    unsafe { update_columns_small::<__m512i>(colsum, dp, add, sub) }
}

/// The sliding-window winner search on AVX-512 BW, fed by `feed` (see [`RowFeed`]).
///
/// # Safety
/// AVX-512 BW must be available; the feed's `colsum` holds `(out.len() + 2 radius) * dp` lanes (an
/// updated feed's rows as [`update_colsums_avx512`] needs them, every `|l - r|` at most their
/// `max_pixel_difference`), `sums` holds `3 dp` lanes, `dp` is a multiple of 32 and
/// `1 <= d_count <= dp`; every cost fits `u16` below 0xFFFF.
#[target_feature(enable = "avx512f,avx512bw")]
pub(super) unsafe fn row_wta_avx512(
    shape: RowShape,
    feed: RowFeed<'_>,
    sums: &mut [u16],
    out: &mut WtaRow,
    eval: &[bool],
) {
    // SAFETY: the caller's contract.
    unsafe {
        match feed {
            RowFeed::Stored(feed) => row_wta_avx512_fed(shape, feed, sums, out, eval),
            RowFeed::Bytes(feed) => row_wta_avx512_fed(shape, feed, sums, out, eval),
            RowFeed::Widened(feed) => row_wta_avx512_fed(shape, feed, sums, out, eval),
        }
    }
}

/// [`row_wta_avx512`] on one kind of column feed.
///
/// # Safety
/// As [`winner_search`] for the feed.
#[target_feature(enable = "avx512f,avx512bw")]
unsafe fn row_wta_avx512_fed(
    shape: RowShape,
    feed: impl ColumnFeed<__m512i>,
    sums: &mut [u16],
    out: &mut WtaRow,
    eval: &[bool],
) {
    // Up to 256 disparities the window sums are a fixed array kept in registers; beyond, `sums`.
    let zero = _mm512_setzero_si512();
    let Some((lanes, near)) = split_scratch(shape, sums) else { return };
    // SAFETY: the caller's contract is passed on unchanged.
    unsafe {
        match shape.dp / WIDE {
            1 => row_wta_avx512_with(shape, feed, [zero; 1], near, out, eval),
            2 => row_wta_avx512_with(shape, feed, [zero; 2], near, out, eval),
            3 => row_wta_avx512_with(shape, feed, [zero; 3], near, out, eval),
            4 => row_wta_avx512_with(shape, feed, [zero; 4], near, out, eval),
            5 => row_wta_avx512_with(shape, feed, [zero; 5], near, out, eval),
            6 => row_wta_avx512_with(shape, feed, [zero; 6], near, out, eval),
            7 => row_wta_avx512_with(shape, feed, [zero; 7], near, out, eval),
            8 => row_wta_avx512_with(shape, feed, [zero; 8], near, out, eval),
            _ => row_wta_avx512_with(shape, feed, InMemory(lanes), near, out, eval),
        }
    }
}

impl Lanes16 for __m512i {
    const LANES: usize = WIDE;
    #[inline(always)]
    unsafe fn splat(v: u16) -> Self {
        // SAFETY: AVX-512 BW is available (caller contract).
        unsafe { _mm512_set1_epi16(v as i16) }
    }
    #[inline(always)]
    unsafe fn load(p: *const u16) -> Self {
        // SAFETY: as the caller's contract.
        unsafe { _mm512_loadu_si512(p as *const __m512i) }
    }
    #[inline(always)]
    unsafe fn store(p: *mut u16, v: Self) {
        // SAFETY: as the caller's contract.
        unsafe { _mm512_storeu_si512(p as *mut __m512i, v) }
    }
    #[inline(always)]
    unsafe fn absdiff_widened(row: *const u8, l: u8) -> Self {
        // SAFETY: as the caller's contract; AVX-512 BW (and so AVX2) is available.
        unsafe {
            let (a, b) = (_mm256_set1_epi8(l as i8), _mm256_loadu_si256(row as *const __m256i));
            _mm512_cvtepu8_epi16(_mm256_or_si256(_mm256_subs_epu8(a, b), _mm256_subs_epu8(b, a)))
        }
    }
    #[inline(always)]
    unsafe fn add(a: Self, b: Self) -> Self {
        // SAFETY: AVX-512 BW is available (caller contract).
        unsafe { _mm512_add_epi16(a, b) }
    }
    #[inline(always)]
    unsafe fn sub(a: Self, b: Self) -> Self {
        // SAFETY: AVX-512 BW is available (caller contract).
        unsafe { _mm512_sub_epi16(a, b) }
    }
    #[inline(always)]
    unsafe fn min(a: Self, b: Self) -> Self {
        // SAFETY: AVX-512 BW is available (caller contract).
        unsafe { _mm512_min_epu16(a, b) }
    }
    #[inline(always)]
    unsafe fn or(a: Self, b: Self) -> Self {
        // SAFETY: AVX-512 BW is available (caller contract).
        unsafe { _mm512_or_si512(a, b) }
    }
    #[inline(always)]
    unsafe fn horizontal_min(v: Self) -> u16 {
        // SAFETY: AVX-512 BW (and so AVX2) is available (caller contract).
        unsafe {
            let half = _mm256_min_epu16(_mm512_castsi512_si256(v), _mm512_extracti64x4_epi64(v, 1));
            let quarter = _mm_min_epu16(_mm256_castsi256_si128(half), _mm256_extracti128_si256(half, 1));
            _mm_cvtsi128_si32(_mm_minpos_epu16(quarter)) as u16
        }
    }
    #[inline(always)]
    unsafe fn first_equal(groups: usize, get: impl Fn(usize) -> Self, value: Self) -> usize {
        // Comparison masks are one bit per lane already: the first set bit is the winner.
        // SAFETY: AVX-512 BW is available (caller contract).
        first_lane::<WIDE, 1>(groups, |g| unsafe { _mm512_cmpeq_epi16_mask(get(g), value) })
    }
    #[inline(always)]
    unsafe fn at_most_bits(groups: usize, get: impl Fn(usize) -> Self, value: Self) -> Option<u64> {
        // Up to two groups of 32 lanes (beyond, two words of masks measured slower than the
        // runner-up minimum).
        // SAFETY: AVX-512 BW is available (caller contract).
        let at_most = |g: usize| u64::from(unsafe { _mm512_cmple_epu16_mask(get(g), value) });
        match groups {
            1 => Some(at_most(0)),
            2 => Some(at_most(0) | (at_most(1) << 32)),
            _ => None,
        }
    }
}

impl ByteDeltas for __m512i {
    type Bytes = __m512i;
    #[inline(always)]
    unsafe fn splat_bytes(v: u8) -> Self::Bytes {
        // SAFETY: AVX-512 BW is available (caller contract).
        unsafe { _mm512_set1_epi8(v as i8) }
    }
    #[inline(always)]
    unsafe fn load_bytes(p: *const u8) -> Self::Bytes {
        // SAFETY: as the caller's contract.
        unsafe { _mm512_loadu_si512(p as *const __m512i) }
    }
    #[inline(always)]
    unsafe fn absdiff_bytes(a: Self::Bytes, b: Self::Bytes) -> Self::Bytes {
        // SAFETY: AVX-512 BW is available (caller contract).
        unsafe { _mm512_or_si512(_mm512_subs_epu8(a, b), _mm512_subs_epu8(b, a)) }
    }
    #[inline(always)]
    unsafe fn sub_bytes(a: Self::Bytes, b: Self::Bytes) -> Self::Bytes {
        // SAFETY: AVX-512 BW is available (caller contract).
        unsafe { _mm512_sub_epi8(a, b) }
    }
    #[inline(always)]
    unsafe fn widen_signed(v: Self::Bytes) -> (Self, Self) {
        // SAFETY: AVX-512 BW is available (caller contract).
        unsafe {
            (_mm512_cvtepi8_epi16(_mm512_castsi512_si256(v)), _mm512_cvtepi8_epi16(_mm512_extracti64x4_epi64(v, 1)))
        }
    }
}

/// [`row_wta_avx512`] with the window sums in `acc` (`shape.dp / 32` vectors) and the near-lane
/// window `near` (see [`split_scratch`]).
///
/// # Safety
/// As [`row_wta_avx512`], with `acc.count() == shape.dp / 32` and `near.len() == 2 * shape.dp`.
#[target_feature(enable = "avx512f,avx512bw")]
unsafe fn row_wta_avx512_with(
    shape: RowShape,
    feed: impl ColumnFeed<__m512i>,
    acc: impl WindowSums<__m512i>,
    near: &[u16],
    out: &mut WtaRow,
    eval: &[bool],
) {
    // SAFETY: the caller's contract, on a function compiled for AVX-512 BW.
    unsafe { winner_search(shape, feed, acc, near, out, eval) }
}
