//! SSE2 and AVX2 kernels (u16 costs, 16 disparity lanes per group), and the winner search that AVX2
//! and AVX-512 share ([`winner_search`] over [`Lanes16`]).

use std::arch::x86_64::*;
use std::mem::MaybeUninit;

use super::{LANES, RowShape, WtaResult, WtaRow, finish_u16};

/// `|a - b|` of unsigned bytes.
#[inline(always)]
fn absdiff_u8(a: __m128i) -> impl Fn(__m128i) -> __m128i {
    // SAFETY: SSE2 is part of the x86-64 baseline.
    move |b| unsafe { _mm_or_si128(_mm_subs_epu8(a, b), _mm_subs_epu8(b, a)) }
}

/// # Safety
/// AVX2 must be available; `colsum` holds `l_add.len() * dp` lanes, `r_add` (and `sub`'s right row) at least
/// `l_add.len() + dp - 1` bytes, `sub`'s left row at least `l_add.len()`, `dp` a multiple of 16.
#[target_feature(enable = "avx2")]
pub unsafe fn update_colsums_avx2(
    colsum: &mut [u16],
    dp: usize,
    l_add: &[u8],
    r_add: &[u8],
    sub: Option<(&[u8], &[u8])>,
) {
    // SAFETY: the caller's contract, on a function compiled for AVX2.
    unsafe { update_columns::<__m256i>(colsum, dp, l_add, r_add, sub) }
}

/// Adds `|l_add[i] - r_add[i + k]|` (minus `|l_sub[i] - r_sub[i + k]|`) to `colsum[i * dp + k]`
/// on vectors of `V::LANES` lanes (AVX2, AVX-512).
///
/// # Safety
/// The instruction set of `V` must be available and this must be inlined into a function
/// compiled for it; `colsum` holds `l_add.len() * dp` lanes, `r_add` (and `sub`'s right row) at
/// least `l_add.len() + dp - 1` bytes, `sub`'s left row at least `l_add.len()`, `dp` a multiple
/// of `V::LANES`.
#[inline(always)]
pub(super) unsafe fn update_columns<V: Lanes16>(
    colsum: &mut [u16],
    dp: usize,
    l_add: &[u8],
    r_add: &[u8],
    sub: Option<(&[u8], &[u8])>,
) {
    let cs = colsum.as_mut_ptr();
    for (i, &la) in l_add.iter().enumerate() {
        // SAFETY: column i has dp lanes inside colsum, the right rows have i + dp bytes (caller
        // contract); the instruction set is there.
        unsafe {
            let c0 = cs.add(i * dp);
            let ra = r_add.as_ptr().add(i);
            match sub {
                Some((ls, rs)) => {
                    let lsv = *ls.get_unchecked(i);
                    let rsp = rs.as_ptr().add(i);
                    for g in (0..dp).step_by(V::LANES) {
                        let (a, s) = (V::absdiff_widened(ra.add(g), la), V::absdiff_widened(rsp.add(g), lsv));
                        V::store(c0.add(g), V::sub(V::add(V::load(c0.add(g)), a), s));
                    }
                }
                None => {
                    for g in (0..dp).step_by(V::LANES) {
                        V::store(c0.add(g), V::add(V::load(c0.add(g)), V::absdiff_widened(ra.add(g), la)));
                    }
                }
            }
        }
    }
}

/// [`update_columns`] for a row added and a row removed whose pixel differences are at most 127:
/// the byte-delta column update of [`UpdatedColumns`], without a winner search. The same integer
/// sums, so bit-identical to [`update_columns`].
///
/// # Safety
/// As [`update_columns`] with `sub` given; every `|l - r|` of the four rows is at most 127.
#[inline(always)]
pub(super) unsafe fn update_columns_small<V: ByteDeltas>(
    colsum: &mut [u16],
    dp: usize,
    add: (&[u8], &[u8]),
    sub: (&[u8], &[u8]),
) {
    let columns = add.0.len().min(sub.0.len());
    let mut feed = UpdatedColumns::<true> { sums: colsum.as_mut_ptr(), dp, add, sub };
    for c in 0..columns {
        // SAFETY: the caller's contract (column c lies inside colsum, the right rows have c + dp
        // bytes); dp is a multiple of `V::LANES`.
        unsafe { feed.update::<V>(c, dp / V::LANES, |_, _| {}) }
    }
}

/// Byte vectors of twice [`Lanes16::LANES`] lanes, for [`update_columns_small`].
pub(super) trait ByteDeltas: Lanes16 {
    /// A vector of `2 LANES` bytes.
    type Bytes: Copy;
    /// # Safety
    /// The instruction set must be available (also for every method below).
    unsafe fn splat_bytes(v: u8) -> Self::Bytes;
    /// # Safety
    /// `p` points at `2 LANES` readable bytes.
    unsafe fn load_bytes(p: *const u8) -> Self::Bytes;
    /// `|a - b|` per byte.
    ///
    /// # Safety
    /// As [`ByteDeltas::splat_bytes`].
    unsafe fn absdiff_bytes(a: Self::Bytes, b: Self::Bytes) -> Self::Bytes;
    /// `a - b` per byte (wrapping).
    ///
    /// # Safety
    /// As [`ByteDeltas::splat_bytes`].
    unsafe fn sub_bytes(a: Self::Bytes, b: Self::Bytes) -> Self::Bytes;
    /// The low and the high `LANES` bytes, sign-extended to 16-bit lanes.
    ///
    /// # Safety
    /// As [`ByteDeltas::splat_bytes`].
    unsafe fn widen_signed(v: Self::Bytes) -> (Self, Self);
}

impl ByteDeltas for __m256i {
    type Bytes = __m256i;
    #[inline(always)]
    unsafe fn splat_bytes(v: u8) -> Self::Bytes {
        // SAFETY: AVX2 is available (caller contract).
        unsafe { _mm256_set1_epi8(v as i8) }
    }
    #[inline(always)]
    unsafe fn load_bytes(p: *const u8) -> Self::Bytes {
        // SAFETY: as the caller's contract.
        unsafe { _mm256_loadu_si256(p as *const __m256i) }
    }
    #[inline(always)]
    unsafe fn absdiff_bytes(a: Self::Bytes, b: Self::Bytes) -> Self::Bytes {
        // SAFETY: AVX2 is available (caller contract).
        unsafe { _mm256_or_si256(_mm256_subs_epu8(a, b), _mm256_subs_epu8(b, a)) }
    }
    #[inline(always)]
    unsafe fn sub_bytes(a: Self::Bytes, b: Self::Bytes) -> Self::Bytes {
        // SAFETY: AVX2 is available (caller contract).
        unsafe { _mm256_sub_epi8(a, b) }
    }
    #[inline(always)]
    unsafe fn widen_signed(v: Self::Bytes) -> (Self, Self) {
        // SAFETY: AVX2 is available (caller contract).
        unsafe {
            (_mm256_cvtepi8_epi16(_mm256_castsi256_si128(v)), _mm256_cvtepi8_epi16(_mm256_extracti128_si256(v, 1)))
        }
    }
}

/// # Safety
/// AVX2 must be available; as [`update_colsums_avx2`] with `sub` given, and every `|l - r|` of the
/// four rows is at most 127.
#[target_feature(enable = "avx2")]
pub unsafe fn update_colsums_small_avx2(colsum: &mut [u16], dp: usize, add: (&[u8], &[u8]), sub: (&[u8], &[u8])) {
    // SAFETY: the caller's contract, on a function compiled for AVX2.
    unsafe { update_columns_small::<__m256i>(colsum, dp, add, sub) }
}

/// # Safety
/// SSE2 must be available; same slice contract as [`update_colsums_avx2`].
#[target_feature(enable = "sse2")]
pub unsafe fn update_colsums_sse2(
    colsum: &mut [u16],
    dp: usize,
    l_add: &[u8],
    r_add: &[u8],
    sub: Option<(&[u8], &[u8])>,
) {
    let cs = colsum.as_mut_ptr();
    let zero = _mm_setzero_si128();
    for (i, &la) in l_add.iter().enumerate() {
        let ad = absdiff_u8(_mm_set1_epi8(la as i8));
        // SAFETY: column i has dp lanes inside colsum, r_add has i + dp bytes (caller contract).
        unsafe {
            let c0 = cs.add(i * dp);
            let ra = r_add.as_ptr().add(i);
            let sub_rows =
                sub.map(|(ls, rs)| (absdiff_u8(_mm_set1_epi8(*ls.get_unchecked(i) as i8)), rs.as_ptr().add(i)));
            for g in (0..dp).step_by(LANES) {
                let a = ad(_mm_loadu_si128(ra.add(g) as *const __m128i));
                let plo = c0.add(g) as *mut __m128i;
                let phi = c0.add(g + 8) as *mut __m128i;
                let mut lo = _mm_add_epi16(_mm_loadu_si128(plo), _mm_unpacklo_epi8(a, zero));
                let mut hi = _mm_add_epi16(_mm_loadu_si128(phi), _mm_unpackhi_epi8(a, zero));
                if let Some((sd, rsp)) = &sub_rows {
                    let s = sd(_mm_loadu_si128(rsp.add(g) as *const __m128i));
                    lo = _mm_sub_epi16(lo, _mm_unpacklo_epi8(s, zero));
                    hi = _mm_sub_epi16(hi, _mm_unpackhi_epi8(s, zero));
                }
                _mm_storeu_si128(plo, lo);
                _mm_storeu_si128(phi, hi);
            }
        }
    }
}

/// Lane mask of the last `N` lanes: 0xFFFF in lanes >= d_count so padding never wins.
fn pad_mask<const N: usize>(shape: RowShape) -> [u16; N] {
    let mut m = [0u16; N];
    let last = shape.dp.saturating_sub(N);
    for (j, v) in m.iter_mut().enumerate() {
        if last + j >= shape.d_count {
            *v = u16::MAX;
        }
    }
    m
}

/// The first lane (of `vectors` words of `LANES_PER` lanes at `BITS` bits per lane) whose mask bit
/// is set, 0 if none; branch-free within each 128-bit chunk of words, so the winner's position does
/// not cost mispredictions. `BITS` is 2 for `movemask_epi8` of 16-bit lanes and 1 for byte masks
/// packed from them or AVX-512 comparison masks.
#[inline(always)]
pub(super) fn first_lane<const LANES_PER: usize, const BITS: usize>(
    vectors: usize,
    mut word: impl FnMut(usize) -> u32,
) -> usize {
    let bits_per_lane = BITS;
    let per_chunk = 128 / (bits_per_lane * LANES_PER);
    let mut first = 0;
    while first < vectors {
        let count = per_chunk.min(vectors - first);
        let mut bits = 0u128;
        for v in 0..count {
            bits |= u128::from(word(first + v)) << (bits_per_lane * LANES_PER * v);
        }
        if bits != 0 {
            return first * LANES_PER + (bits.trailing_zeros() as usize) / bits_per_lane;
        }
        first += count;
    }
    0
}

/// Where a row's window sums live while the window slides: an array of vectors (which the
/// compiler keeps in registers when the group count is fixed) or the caller's scratch lanes.
pub(super) trait WindowSums<V: Copy> {
    /// Number of vectors.
    fn count(&self) -> usize;
    /// Vector `g`.
    fn get(&self, g: usize) -> V;
    /// Replaces vector `g`.
    fn set(&mut self, g: usize, v: V);
    /// Calls `f` with every lane as `u16` (for the winner's neighbours).
    fn with_lanes<R>(&self, f: impl FnOnce(&[u16]) -> R) -> R;
}

impl<V: Copy, const N: usize> WindowSums<V> for [V; N] {
    #[inline(always)]
    fn count(&self) -> usize {
        N
    }
    #[inline(always)]
    fn get(&self, g: usize) -> V {
        self[g]
    }
    #[inline(always)]
    fn set(&mut self, g: usize, v: V) {
        self[g] = v;
    }
    #[inline(always)]
    fn with_lanes<R>(&self, f: impl FnOnce(&[u16]) -> R) -> R {
        // A copy, so that the array itself may stay in registers.
        let stash = *self;
        let lanes = N * std::mem::size_of::<V>() / 2;
        // SAFETY: `stash` is `N` plain SIMD vectors, i.e. `lanes` initialised u16 values.
        f(unsafe { std::slice::from_raw_parts(stash.as_ptr() as *const u16, lanes) })
    }
}

/// Window sums kept in the caller's scratch lanes (any group count).
pub(super) struct InMemory<'a>(pub(super) &'a mut [u16]);

impl<V: Copy> WindowSums<V> for InMemory<'_> {
    #[inline(always)]
    fn count(&self) -> usize {
        self.0.len() * 2 / std::mem::size_of::<V>()
    }
    #[inline(always)]
    fn get(&self, g: usize) -> V {
        let lanes = std::mem::size_of::<V>() / 2;
        // SAFETY: callers index g < count(), so the vector lies inside the slice.
        unsafe { std::ptr::read_unaligned(self.0.as_ptr().add(g * lanes) as *const V) }
    }
    #[inline(always)]
    fn set(&mut self, g: usize, v: V) {
        let lanes = std::mem::size_of::<V>() / 2;
        // SAFETY: as in `get`.
        unsafe { std::ptr::write_unaligned(self.0.as_mut_ptr().add(g * lanes) as *mut V, v) }
    }
    #[inline(always)]
    fn with_lanes<R>(&self, f: impl FnOnce(&[u16]) -> R) -> R {
        f(self.0)
    }
}

/// The sliding-window winner search on AVX2, fed by `feed` (see [`RowFeed`]).
///
/// # Safety
/// AVX2 must be available; the feed's `colsum` holds `(out.len() + 2 radius) * dp` lanes (an
/// updated feed's rows as [`update_colsums_avx2`] needs them, every `|l - r|` at most their
/// `max_pixel_difference`), `sums` holds `3 dp` lanes, `dp` is a multiple of 16 and
/// `1 <= d_count <= dp`; every cost fits `u16` below 0xFFFF.
#[target_feature(enable = "avx2")]
pub(super) unsafe fn row_wta_avx2(
    shape: RowShape,
    feed: RowFeed<'_>,
    sums: &mut [u16],
    out: &mut WtaRow,
    eval: &[bool],
) {
    // SAFETY: the caller's contract.
    unsafe {
        match feed {
            RowFeed::Stored(feed) => row_wta_avx2_fed(shape, feed, sums, out, eval),
            RowFeed::Bytes(feed) => row_wta_avx2_fed(shape, feed, sums, out, eval),
            RowFeed::Widened(feed) => row_wta_avx2_fed(shape, feed, sums, out, eval),
        }
    }
}

/// [`row_wta_avx2`] on one kind of column feed.
///
/// # Safety
/// As [`winner_search`] for the feed.
#[target_feature(enable = "avx2")]
unsafe fn row_wta_avx2_fed(
    shape: RowShape,
    feed: impl ColumnFeed<__m256i>,
    sums: &mut [u16],
    out: &mut WtaRow,
    eval: &[bool],
) {
    // Up to 256 disparities the window sums are a fixed array the compiler keeps in registers
    // (spilling some beyond 8 groups, which still beats reloading them all); beyond, `sums`.
    let zero = _mm256_setzero_si256();
    let Some((lanes, near)) = split_scratch(shape, sums) else { return };
    // SAFETY: the caller's contract is passed on unchanged.
    unsafe {
        match shape.dp / LANES {
            1 => row_wta_avx2_with(shape, feed, [zero; 1], near, out, eval),
            2 => row_wta_avx2_with(shape, feed, [zero; 2], near, out, eval),
            3 => row_wta_avx2_with(shape, feed, [zero; 3], near, out, eval),
            4 => row_wta_avx2_with(shape, feed, [zero; 4], near, out, eval),
            5 => row_wta_avx2_with(shape, feed, [zero; 5], near, out, eval),
            6 => row_wta_avx2_with(shape, feed, [zero; 6], near, out, eval),
            7 => row_wta_avx2_with(shape, feed, [zero; 7], near, out, eval),
            8 => row_wta_avx2_with(shape, feed, [zero; 8], near, out, eval),
            9 => row_wta_avx2_with(shape, feed, [zero; 9], near, out, eval),
            10 => row_wta_avx2_with(shape, feed, [zero; 10], near, out, eval),
            11 => row_wta_avx2_with(shape, feed, [zero; 11], near, out, eval),
            12 => row_wta_avx2_with(shape, feed, [zero; 12], near, out, eval),
            13 => row_wta_avx2_with(shape, feed, [zero; 13], near, out, eval),
            14 => row_wta_avx2_with(shape, feed, [zero; 14], near, out, eval),
            15 => row_wta_avx2_with(shape, feed, [zero; 15], near, out, eval),
            16 => row_wta_avx2_with(shape, feed, [zero; 16], near, out, eval),
            _ => row_wta_avx2_with(shape, feed, InMemory(lanes), near, out, eval),
        }
    }
}

/// Splits the `3 dp` scratch lanes into the window sums of the in-memory path and the near-lane
/// window: `2 dp` lanes, 0xFFFF at `dp - 1 ..= dp + 1` and 0 elsewhere, so that the `dp` lanes from
/// `dp - k` are 0xFFFF exactly at lanes `k - 1 ..= k + 1` (OR-ing them in hides the winner and its
/// neighbours from the uniqueness minimum with one load per vector).
pub(super) fn split_scratch(shape: RowShape, sums: &mut [u16]) -> Option<(&mut [u16], &[u16])> {
    let dp = shape.dp;
    let (lanes, near) = sums.get_mut(..3 * dp)?.split_at_mut(dp);
    near.fill(0);
    near.get_mut(dp - 1..=dp + 1)?.fill(u16::MAX);
    Some((lanes, near))
}

/// One vector of u16 lanes and the operations the winner search needs ([`winner_search`]),
/// implemented per instruction set by thin intrinsic wrappers. The methods are only called
/// from functions compiled for that instruction set, into which they are inlined.
pub(super) trait Lanes16: Copy {
    /// Lanes per vector.
    const LANES: usize;
    /// # Safety
    /// The instruction set must be available (also for every method below).
    unsafe fn splat(v: u16) -> Self;
    /// # Safety
    /// `p` points at `LANES` readable u16.
    unsafe fn load(p: *const u16) -> Self;
    /// # Safety
    /// `p` points at `LANES` writable u16.
    unsafe fn store(p: *mut u16, v: Self);
    /// `|l - row[j]|` of the `LANES` bytes from `row`, one per u16 lane.
    ///
    /// # Safety
    /// `row` points at `LANES` readable bytes.
    unsafe fn absdiff_widened(row: *const u8, l: u8) -> Self;
    /// # Safety
    /// As [`Lanes16::splat`].
    unsafe fn add(a: Self, b: Self) -> Self;
    /// # Safety
    /// As [`Lanes16::splat`].
    unsafe fn sub(a: Self, b: Self) -> Self;
    /// # Safety
    /// As [`Lanes16::splat`].
    unsafe fn min(a: Self, b: Self) -> Self;
    /// # Safety
    /// As [`Lanes16::splat`].
    unsafe fn or(a: Self, b: Self) -> Self;
    /// The lowest lane.
    ///
    /// # Safety
    /// As [`Lanes16::splat`].
    unsafe fn horizontal_min(v: Self) -> u16;
    /// The first lane of the `groups` vectors `get(0..groups)` equal to `value` (0 if none).
    ///
    /// # Safety
    /// As [`Lanes16::splat`].
    unsafe fn first_equal(groups: usize, get: impl Fn(usize) -> Self, value: Self) -> usize;
    /// The lanes of the `groups` vectors `get(0..groups)` that are at most `value`, one bit per
    /// lane, where comparisons give lane masks directly and the lanes fit one word (AVX-512, up
    /// to 64 lanes); `None` where a second minimum over the lanes is cheaper (AVX2).
    ///
    /// # Safety
    /// As [`Lanes16::splat`].
    unsafe fn at_most_bits(groups: usize, get: impl Fn(usize) -> Self, value: Self) -> Option<u64>;
}

impl Lanes16 for __m256i {
    const LANES: usize = LANES;
    #[inline(always)]
    unsafe fn splat(v: u16) -> Self {
        // SAFETY: AVX2 is available (caller contract).
        unsafe { _mm256_set1_epi16(v as i16) }
    }
    #[inline(always)]
    unsafe fn load(p: *const u16) -> Self {
        // SAFETY: as the caller's contract.
        unsafe { _mm256_loadu_si256(p as *const __m256i) }
    }
    #[inline(always)]
    unsafe fn store(p: *mut u16, v: Self) {
        // SAFETY: as the caller's contract.
        unsafe { _mm256_storeu_si256(p as *mut __m256i, v) }
    }
    #[inline(always)]
    unsafe fn absdiff_widened(row: *const u8, l: u8) -> Self {
        // SAFETY: as the caller's contract; AVX2 is available.
        unsafe { _mm256_cvtepu8_epi16(absdiff_u8(_mm_set1_epi8(l as i8))(_mm_loadu_si128(row as *const __m128i))) }
    }
    #[inline(always)]
    unsafe fn add(a: Self, b: Self) -> Self {
        // SAFETY: AVX2 is available (caller contract).
        unsafe { _mm256_add_epi16(a, b) }
    }
    #[inline(always)]
    unsafe fn sub(a: Self, b: Self) -> Self {
        // SAFETY: AVX2 is available (caller contract).
        unsafe { _mm256_sub_epi16(a, b) }
    }
    #[inline(always)]
    unsafe fn min(a: Self, b: Self) -> Self {
        // SAFETY: AVX2 is available (caller contract).
        unsafe { _mm256_min_epu16(a, b) }
    }
    #[inline(always)]
    unsafe fn or(a: Self, b: Self) -> Self {
        // SAFETY: AVX2 is available (caller contract).
        unsafe { _mm256_or_si256(a, b) }
    }
    #[inline(always)]
    unsafe fn horizontal_min(v: Self) -> u16 {
        // SAFETY: AVX2 is available (caller contract).
        unsafe {
            let half = _mm_min_epu16(_mm256_castsi256_si128(v), _mm256_extracti128_si256(v, 1));
            _mm_cvtsi128_si32(_mm_minpos_epu16(half)) as u16
        }
    }
    #[inline(always)]
    unsafe fn first_equal(groups: usize, get: impl Fn(usize) -> Self, value: Self) -> usize {
        // Pairs of groups pack their 16-bit comparisons into one byte mask (1 bit per lane, in
        // lane order once the 64-bit quarters are put back in place).
        // SAFETY: AVX2 is available (caller contract).
        unsafe {
            let eq = |g: usize| if g < groups { _mm256_cmpeq_epi16(get(g), value) } else { _mm256_setzero_si256() };
            first_lane::<{ 2 * LANES }, 1>(groups.div_ceil(2), |pair| {
                let packed = _mm256_packs_epi16(eq(2 * pair), eq(2 * pair + 1));
                _mm256_movemask_epi8(_mm256_permute4x64_epi64(packed, 0b11_01_10_00)) as u32
            })
        }
    }
    #[inline(always)]
    unsafe fn at_most_bits(_groups: usize, _get: impl Fn(usize) -> Self, _value: Self) -> Option<u64> {
        // Comparisons give vectors here: packing them into masks measured slower than the
        // runner-up minimum.
        None
    }
}

/// [`row_wta_avx2`] with the window sums in `acc` (`shape.dp / 16` vectors) and the near-lane
/// window `near` (see [`split_scratch`]).
///
/// # Safety
/// As [`row_wta_avx2`], with `acc.count() == shape.dp / 16` and `near.len() == 2 * shape.dp`.
#[target_feature(enable = "avx2")]
unsafe fn row_wta_avx2_with(
    shape: RowShape,
    feed: impl ColumnFeed<__m256i>,
    acc: impl WindowSums<__m256i>,
    near: &[u16],
    out: &mut WtaRow,
    eval: &[bool],
) {
    // SAFETY: the caller's contract, on a function compiled for AVX2.
    unsafe { winner_search(shape, feed, acc, near, out, eval) }
}

/// Where the winner search gets its column sums: [`StoredColumns`] reads them as they are,
/// [`UpdatedColumns`] first moves each column down one row (the row update fused into the
/// search, so that every column is loaded and stored once per row, where the separate update
/// pass sent the whole row of sums through the cache twice).
pub(super) trait ColumnFeed<V: Lanes16> {
    /// Adds column `c` to the window sums.
    ///
    /// # Safety
    /// The instruction set of `V` is available; `c` is below the feed's column count.
    unsafe fn add(&mut self, c: usize, acc: &mut impl WindowSums<V>);
    /// Adds column `enter` and removes column `leave` (already fed) from the window sums.
    ///
    /// # Safety
    /// As [`ColumnFeed::add`], for both columns.
    unsafe fn slide(&mut self, enter: usize, leave: usize, acc: &mut impl WindowSums<V>);
}

/// Column sums read as they are: `dp` lanes per column.
pub(super) struct StoredColumns {
    pub(super) sums: *const u16,
    pub(super) dp: usize,
}

impl<V: Lanes16> ColumnFeed<V> for StoredColumns {
    #[inline(always)]
    unsafe fn add(&mut self, c: usize, acc: &mut impl WindowSums<V>) {
        // SAFETY: column c lies inside the sums (caller contract).
        unsafe {
            let col = self.sums.add(c * self.dp);
            for g in 0..acc.count() {
                acc.set(g, V::add(acc.get(g), V::load(col.add(g * V::LANES))));
            }
        }
    }
    #[inline(always)]
    unsafe fn slide(&mut self, enter: usize, leave: usize, acc: &mut impl WindowSums<V>) {
        // SAFETY: both columns lie inside the sums (caller contract).
        unsafe {
            let (e, l) = (self.sums.add(enter * self.dp), self.sums.add(leave * self.dp));
            for g in 0..acc.count() {
                let (ev, lv) = (V::load(e.add(g * V::LANES)), V::load(l.add(g * V::LANES)));
                acc.set(g, V::sub(V::add(acc.get(g), ev), lv));
            }
        }
    }
}

/// Column sums moved down one row as they are fed: row `add` enters and row `sub` leaves.
/// With `BYTE_DELTAS`, `|l_add - r_add| - |l_sub - r_sub|` is taken on full byte vectors (twice
/// the lanes of the `u16` sums) and widened once, which needs every `|l - r|` of the four rows at
/// most 127 (the difference then fits a signed byte); otherwise both are widened per group as in
/// [`update_columns`].
pub(super) struct UpdatedColumns<'a, const BYTE_DELTAS: bool> {
    pub(super) sums: *mut u16,
    pub(super) dp: usize,
    /// Left and padded right row entering the window.
    pub(super) add: (&'a [u8], &'a [u8]),
    /// Left and padded right row leaving it.
    pub(super) sub: (&'a [u8], &'a [u8]),
}

/// Where one row's winner search gets its column sums: as they are, or moved down by a row
/// change first (byte deltas where every difference fits them).
pub(super) enum RowFeed<'a> {
    /// The column sums as they are.
    Stored(StoredColumns),
    /// Moved down by a change whose differences are at most 127: taken as bytes.
    Bytes(UpdatedColumns<'a, true>),
    /// Moved down by a change with larger differences: widened per group.
    Widened(UpdatedColumns<'a, false>),
}

impl<'a> RowFeed<'a> {
    /// The `dp`-lane columns of `colsum` as they are.
    pub(super) fn stored(colsum: &[u16], dp: usize) -> Self {
        Self::Stored(StoredColumns { sums: colsum.as_ptr(), dp })
    }

    /// The `dp`-lane columns of `colsum`, moved down by `change` as they are fed.
    pub(super) fn updated(colsum: &mut [u16], dp: usize, change: super::RowChange<'a>) -> Self {
        let (sums, add, sub) = (colsum.as_mut_ptr(), change.add, change.sub);
        if change.max_pixel_difference <= 127 {
            Self::Bytes(UpdatedColumns { sums, dp, add, sub })
        } else {
            Self::Widened(UpdatedColumns { sums, dp, add, sub })
        }
    }
}

impl<const BYTE_DELTAS: bool> UpdatedColumns<'_, BYTE_DELTAS> {
    /// Moves the `groups` vectors of column `c` down one row and passes each new vector to
    /// `fed(g, v)` (a loop over the window sums' own group count, which the compiler unrolls
    /// for the register-held sums).
    ///
    /// # Safety
    /// As [`ColumnFeed::add`], with `groups * V::LANES == dp`; the rows hold `c + 1` left and
    /// `c + dp` right bytes.
    #[inline(always)]
    unsafe fn update<V: ByteDeltas>(&mut self, c: usize, groups: usize, mut fed: impl FnMut(usize, V)) {
        let l = V::LANES;
        // SAFETY: the caller's contract.
        unsafe {
            let (la, ls) = (*self.add.0.get_unchecked(c), *self.sub.0.get_unchecked(c));
            let (ra, rs) = (self.add.1.as_ptr().add(c), self.sub.1.as_ptr().add(c));
            let col = self.sums.add(c * self.dp);
            if !BYTE_DELTAS {
                for g in 0..groups {
                    let o = g * l;
                    let (a, s) = (V::absdiff_widened(ra.add(o), la), V::absdiff_widened(rs.add(o), ls));
                    let v = V::sub(V::add(V::load(col.add(o)), a), s);
                    V::store(col.add(o), v);
                    fed(g, v);
                }
                return;
            }
            let (lav, lsv) = (V::splat_bytes(la), V::splat_bytes(ls));
            for pair in 0..groups / 2 {
                let g = 2 * pair * l;
                let delta = V::sub_bytes(
                    V::absdiff_bytes(V::load_bytes(ra.add(g)), lav),
                    V::absdiff_bytes(V::load_bytes(rs.add(g)), lsv),
                );
                let (lo, hi) = V::widen_signed(delta);
                let (lo, hi) = (V::add(V::load(col.add(g)), lo), V::add(V::load(col.add(g + l)), hi));
                V::store(col.add(g), lo);
                V::store(col.add(g + l), hi);
                fed(2 * pair, lo);
                fed(2 * pair + 1, hi);
            }
            if groups % 2 == 1 {
                let g = (groups - 1) * l;
                let (a, s) = (V::absdiff_widened(ra.add(g), la), V::absdiff_widened(rs.add(g), ls));
                let v = V::sub(V::add(V::load(col.add(g)), a), s);
                V::store(col.add(g), v);
                fed(groups - 1, v);
            }
        }
    }
}

impl<V: ByteDeltas, const BYTE_DELTAS: bool> ColumnFeed<V> for UpdatedColumns<'_, BYTE_DELTAS> {
    #[inline(always)]
    unsafe fn add(&mut self, c: usize, acc: &mut impl WindowSums<V>) {
        // SAFETY: the caller's contract.
        unsafe { self.update::<V>(c, acc.count(), |g, v| acc.set(g, V::add(acc.get(g), v))) }
    }
    #[inline(always)]
    unsafe fn slide(&mut self, enter: usize, leave: usize, acc: &mut impl WindowSums<V>) {
        // SAFETY: the caller's contract; the leaving column was updated when it entered.
        unsafe {
            let left = self.sums.add(leave * self.dp) as *const u16;
            self.update::<V>(enter, acc.count(), |g, v| {
                acc.set(g, V::sub(V::add(acc.get(g), v), V::load(left.add(g * V::LANES))));
            });
        }
    }
}

/// Lanes before and after each of the winner search's copies of the window sums (one vector of
/// the widest path, so that the copies stay aligned to the vectors).
const STASH_GUARD: usize = 32;
/// Most lanes the winner search copies to read the winner's neighbours.
const MAX_STASHED: usize = 256;
/// Copies of the window sums the winner search keeps: the neighbours of an output's winner are
/// read `STASH_SLOTS - 1` outputs later, when its lane and its copy are long known, so that the
/// reads never wait on the winner search in flight.
const STASH_SLOTS: usize = 8;

/// The winner search's copies of the window sums: `STASH_SLOTS` slots of lanes, each after a
/// guard of `STASH_GUARD` lanes (one more guard after the last), aligned to 64 bytes.
#[repr(C, align(64))]
struct Stash([u16; STASH_GUARD + STASH_SLOTS * (STASH_GUARD + MAX_STASHED)]);

/// The sliding-window winner search on vectors of `V::LANES` u16 lanes (AVX2, AVX-512): window
/// sums in `acc` (`shape.dp / V::LANES` vectors, padding lanes in the last one only), the
/// near-lane window `near` (see [`split_scratch`]) for the uniqueness test.
///
/// # Safety
/// The instruction set of `V` must be available and this must be inlined into a function
/// compiled for it; `feed` has `out.len() + 2 radius` columns of `dp` lanes, `acc.count() == dp /
/// V::LANES`, `near.len() == 2 dp`, `d_count > dp - V::LANES`; every cost fits u16 below 0xFFFF.
#[inline(always)]
pub(super) unsafe fn winner_search<V: Lanes16>(
    shape: RowShape,
    mut feed: impl ColumnFeed<V>,
    mut acc: impl WindowSums<V>,
    near: &[u16],
    out: &mut WtaRow,
    eval: &[bool],
) {
    let (dp, w, lanes) = (shape.dp, 2 * shape.radius + 1, V::LANES);
    let groups = acc.count();
    // Lane mask of the last vector: 0xFFFF in lanes >= d_count so padding never wins.
    let mut pad = [0u16; 32];
    for (j, v) in pad.iter_mut().enumerate().take(lanes) {
        if dp - lanes + j >= shape.d_count {
            *v = u16::MAX;
        }
    }
    // Up to MAX_STASHED lanes, the winner's neighbours are read from a copy of the lanes with a
    // 0xFFFF lane on each side, STASH_SLOTS - 1 outputs later (`pending`: the winner lane of each
    // slot, u16::MAX for none). Only those guard lanes are set up front: a slot's lanes are
    // written before its lane is pending.
    let mut stash = MaybeUninit::<Stash>::uninit();
    let base = stash.as_mut_ptr() as *mut u16;
    let stashed = groups * lanes <= MAX_STASHED;
    let stride = STASH_GUARD + groups * lanes;
    // Output i's slot: the index of its lane 0.
    let slot_of = |i: usize| STASH_GUARD + (i % STASH_SLOTS) * stride;
    if stashed {
        for slot in 0..STASH_SLOTS {
            // SAFETY: lanes -1 and dp of a slot lie inside the stash (dp <= MAX_STASHED).
            unsafe {
                base.add(slot_of(slot) - 1).write(u16::MAX);
                base.add(slot_of(slot) + groups * lanes).write(u16::MAX);
            }
        }
    }
    let mut pending = [u16::MAX; STASH_SLOTS];
    // The neighbours of output j's winner from its copy (0xFFFF, no neighbour: u32::MAX).
    let read_neighbours = |pending: &[u16; STASH_SLOTS], out: &mut WtaRow, j: usize| {
        let k = pending[j % STASH_SLOTS];
        if k != u16::MAX {
            let at = slot_of(j) + usize::from(k);
            let outside_as_max = |c: u16| if c == u16::MAX { u32::MAX } else { u32::from(c) };
            // SAFETY: a pending lane k < dp of a slot whose lanes were written: at - 1 and at + 1
            // are such lanes or its guard lanes, inside the stash.
            let (prev, next) = unsafe { (base.add(at - 1).read(), base.add(at + 1).read()) };
            out.set_neighbours(j, outside_as_max(prev), outside_as_max(next));
        }
    };
    // SAFETY: every pointer below stays inside colsum (columns < out.len() + 2 radius, dp lanes
    // each), near (2 dp lanes, read from dp - k with k < dp) or the stash (lanes -1 ..= dp from
    // its guard, used when the dp lanes fit MAX_STASHED); the instruction set is there.
    unsafe {
        let mask = V::load(pad.as_ptr());
        for g in 0..groups {
            acc.set(g, V::splat(0));
        }
        for c in 0..w {
            feed.add(c, &mut acc);
        }
        for i in 0..out.len() {
            if i > 0 {
                feed.slide(i + w - 1, i - 1, &mut acc);
            }
            if stashed && i + 1 >= STASH_SLOTS {
                read_neighbours(&pending, out, i + 1 - STASH_SLOTS);
            }
            if !super::evaluates(eval, i) {
                out.set(i, WtaResult::SKIPPED);
                pending[i % STASH_SLOTS] = u16::MAX;
                continue;
            }
            // The last group's padding lanes never win.
            let masked = |g: usize| if g == groups - 1 { V::or(acc.get(g), mask) } else { acc.get(g) };
            // The minimum over all lanes, then its first lane: ties go to the lowest lane index.
            let mut minv = masked(groups - 1);
            for g in 0..groups - 1 {
                minv = V::min(minv, acc.get(g));
            }
            let best_cost = V::horizontal_min(minv);
            let best = V::splat(best_cost);
            let k = V::first_equal(groups, masked, best);
            let mut r = if stashed {
                // The masked lanes between the guards: the neighbours of any k are two plain
                // loads, 0xFFFF (no neighbour) at both ends and in the padding lanes, made later.
                let lanes_at = base.add(slot_of(i));
                for g in 0..groups {
                    V::store(lanes_at.add(g * lanes), masked(g));
                }
                pending[i % STASH_SLOTS] = k as u16;
                WtaResult { k: k as u16, unique: true, cost: u32::from(best_cost), ..WtaResult::SKIPPED }
            } else {
                acc.with_lanes(|costs| finish_u16(shape, costs, k))
            };
            if shape.uniqueness_ratio > 0 {
                // Ambiguous when a lane other than the winner and its neighbours costs at most the
                // threshold. With lane masks: the lanes at most the threshold (which needs the
                // best cost but not the winner's lane, so it does not wait for it), the winner's
                // three cleared (`k < 64` there). Otherwise: the cheapest lane outside
                // k - 1 ..= k + 1 (0xFFFF: none) against the threshold.
                // No threshold (a zero best cost): nothing is below it.
                if let Some(threshold) = shape.uniqueness_threshold(r.cost) {
                    let splat = V::splat(threshold.min(super::U16_MAX_COST) as u16);
                    r.unique = match V::at_most_bits(groups, masked, splat) {
                        Some(bits) => {
                            // Lanes k - 1 ..= k + 1 (k < 64 here; the bits past lane 63 fall off).
                            let k = k as u32 & 63;
                            bits & !((3u64 << k) | ((1u64 << k) >> 1)) == 0
                        }
                        None => {
                            let hide = near.as_ptr().add(dp - k);
                            let mut far = V::splat(u16::MAX);
                            for g in 0..groups {
                                far = V::min(far, V::or(masked(g), V::load(hide.add(g * lanes))));
                            }
                            let runner_up = u32::from(V::horizontal_min(far));
                            shape.is_unique(r.cost, if runner_up == 0xFFFF { u32::MAX } else { runner_up })
                        }
                    };
                }
            }
            if stashed {
                // Its neighbours come later, from the copy.
                out.set_winner(i, r.k, r.unique, r.cost);
            } else {
                out.set(i, r);
            }
        }
        if stashed {
            for j in out.len().saturating_sub(STASH_SLOTS - 1)..out.len() {
                read_neighbours(&pending, out, j);
            }
        }
    }
}

/// Unsigned 16-bit minimum with SSE2 only.
#[inline(always)]
fn min_epu16_sse2(a: __m128i, b: __m128i) -> __m128i {
    // SAFETY: SSE2 is part of the x86-64 baseline.
    unsafe { _mm_sub_epi16(a, _mm_subs_epu16(a, b)) }
}

/// # Safety
/// SSE2 must be available; same contract as [`row_wta_avx2`].
#[target_feature(enable = "sse2")]
pub unsafe fn row_wta_sse2(shape: RowShape, colsum: &[u16], sums: &mut [u16], out: &mut WtaRow, eval: &[bool]) {
    // Up to 64 disparities (8 vectors of 8 lanes) the window sums stay in registers.
    let zero = _mm_setzero_si128();
    let Some((lanes, near)) = split_scratch(shape, sums) else { return };
    // SAFETY: the caller's contract is passed on unchanged.
    unsafe {
        match shape.dp / 8 {
            2 => row_wta_sse2_with(shape, colsum, [zero; 2], near, out, eval),
            4 => row_wta_sse2_with(shape, colsum, [zero; 4], near, out, eval),
            6 => row_wta_sse2_with(shape, colsum, [zero; 6], near, out, eval),
            8 => row_wta_sse2_with(shape, colsum, [zero; 8], near, out, eval),
            _ => row_wta_sse2_with(shape, colsum, InMemory(lanes), near, out, eval),
        }
    }
}

/// [`row_wta_sse2`] with the window sums in `acc` (`shape.dp / 8` vectors) and the near-lane window
/// `near` (see [`split_scratch`]).
///
/// # Safety
/// As [`row_wta_sse2`], with `acc.count() == shape.dp / 8` and `near.len() == 2 * shape.dp`.
#[target_feature(enable = "sse2")]
unsafe fn row_wta_sse2_with(
    shape: RowShape,
    colsum: &[u16],
    mut acc: impl WindowSums<__m128i>,
    near: &[u16],
    out: &mut WtaRow,
    eval: &[bool],
) {
    let (dp, w) = (shape.dp, 2 * shape.radius + 1);
    let vecs = acc.count();
    let cs = colsum.as_ptr();
    let maskarr = pad_mask::<LANES>(shape);
    // SAFETY: every pointer below stays inside colsum (columns < out.len() + 2 radius, dp = 8 vecs lanes each).
    unsafe {
        let mask_lo = _mm_loadu_si128(maskarr.as_ptr() as *const __m128i);
        let mask_hi = _mm_loadu_si128(maskarr.as_ptr().add(8) as *const __m128i);
        for v in 0..vecs {
            acc.set(v, _mm_setzero_si128());
        }
        for c in 0..w {
            for v in 0..vecs {
                let x = _mm_loadu_si128(cs.add(c * dp + v * 8) as *const __m128i);
                acc.set(v, _mm_add_epi16(acc.get(v), x));
            }
        }
        for i in 0..out.len() {
            if i > 0 {
                let enter = cs.add((i + w - 1) * dp);
                let leave = cs.add((i - 1) * dp);
                for v in 0..vecs {
                    let e = _mm_loadu_si128(enter.add(v * 8) as *const __m128i);
                    let l = _mm_loadu_si128(leave.add(v * 8) as *const __m128i);
                    acc.set(v, _mm_sub_epi16(_mm_add_epi16(acc.get(v), e), l));
                }
            }
            if !super::evaluates(eval, i) {
                out.set(i, WtaResult::SKIPPED);
                continue;
            }
            // The padding lanes live in the last group of 16 (vectors vecs - 2 and vecs - 1).
            let masked = |v: usize| {
                let x = acc.get(v);
                if v == vecs - 2 {
                    _mm_or_si128(x, mask_lo)
                } else if v == vecs - 1 {
                    _mm_or_si128(x, mask_hi)
                } else {
                    x
                }
            };
            let mut minv = _mm_set1_epi16(-1);
            for v in 0..vecs {
                minv = min_epu16_sse2(minv, masked(v));
            }
            let m = min_epu16_sse2(minv, _mm_shuffle_epi32(minv, 0b01_00_11_10));
            let m = min_epu16_sse2(m, _mm_shuffle_epi32(m, 0b10_11_00_01));
            let m = min_epu16_sse2(m, _mm_shufflelo_epi16(m, 0b10_11_00_01));
            let bv = _mm_set1_epi16(_mm_cvtsi128_si32(m) as i16);
            let k = first_lane::<8, 2>(vecs, |v| _mm_movemask_epi8(_mm_cmpeq_epi16(masked(v), bv)) as u32);
            let mut r = acc.with_lanes(|costs| finish_u16(shape, costs, k));
            if shape.uniqueness_ratio > 0 {
                // The cheapest lane outside k - 1 ..= k + 1 (0xFFFF: none).
                let hide = near.as_ptr().add(shape.dp - k);
                let mut far = _mm_set1_epi16(-1);
                for v in 0..vecs {
                    let h = _mm_loadu_si128(hide.add(v * 8) as *const __m128i);
                    far = min_epu16_sse2(far, _mm_or_si128(masked(v), h));
                }
                let m = min_epu16_sse2(far, _mm_shuffle_epi32(far, 0b01_00_11_10));
                let m = min_epu16_sse2(m, _mm_shuffle_epi32(m, 0b10_11_00_01));
                let m = min_epu16_sse2(m, _mm_shufflelo_epi16(m, 0b10_11_00_01));
                let runner_up = _mm_cvtsi128_si32(m) as u32 & 0xFFFF;
                r.unique = shape.is_unique(r.cost, if runner_up == 0xFFFF { u32::MAX } else { runner_up });
            }
            out.set(i, r);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_first_set_lane_is_found_in_every_chunk() {
        // 12 vectors of 8 lanes (two chunks of 64 lanes), one set lane at a time, plus a later one.
        for set in 0..96usize {
            let word = |v: usize| if v == set / 8 { 3u32 << (2 * (set % 8)) } else { 0 };
            assert_eq!(first_lane::<8, 2>(12, word), set);
            let two = |v: usize| word(v) | if v == 11 { 3 << 14 } else { 0 };
            assert_eq!(first_lane::<8, 2>(12, two), set);
        }
        assert_eq!(first_lane::<16, 2>(3, |_| 0), 0);
        // Packed byte masks: 1 bit per lane, 32 lanes per word, 5 words (two 128-lane chunks).
        for set in 0..160usize {
            let word = |v: usize| if v == set / 32 { 1u32 << (set % 32) } else { 0 };
            assert_eq!(first_lane::<32, 1>(5, word), set);
            let two = |v: usize| word(v) | if v == 4 { 1 << 31 } else { 0 };
            assert_eq!(first_lane::<32, 1>(5, two), set);
        }
    }

    #[test]
    fn the_near_window_hides_exactly_the_winner_and_its_neighbours() {
        for d_count in [1usize, 16, 33, 64] {
            let shape = RowShape::new(d_count, 4, 15);
            let mut sums = vec![7u16; 3 * shape.dp];
            let (_, near) = split_scratch(shape, &mut sums).unwrap();
            for k in 0..shape.dp {
                let window = &near[shape.dp - k..2 * shape.dp - k];
                for (j, &v) in window.iter().enumerate() {
                    assert_eq!(v == u16::MAX, j.abs_diff(k) <= 1, "dp {} k {k} lane {j}", shape.dp);
                }
            }
        }
    }
}
