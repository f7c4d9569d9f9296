//! SSE2 and AVX2 kernels (u16 costs, 16 disparity lanes per group).

use std::arch::x86_64::*;

use super::{LANES, RowShape, WtaResult, finish_u16};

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
    let cs = colsum.as_mut_ptr();
    for (i, &la) in l_add.iter().enumerate() {
        let lav = _mm_set1_epi8(la as i8);
        let ad = absdiff_u8(lav);
        // SAFETY: column i has dp lanes inside colsum, r_add has i + dp bytes (caller contract).
        unsafe {
            let c0 = cs.add(i * dp);
            let ra = r_add.as_ptr().add(i);
            match sub {
                Some((ls, rs)) => {
                    let lsv = _mm_set1_epi8(*ls.get_unchecked(i) as i8);
                    let sd = absdiff_u8(lsv);
                    let rsp = rs.as_ptr().add(i);
                    for g in (0..dp).step_by(LANES) {
                        let a = _mm256_cvtepu8_epi16(ad(_mm_loadu_si128(ra.add(g) as *const __m128i)));
                        let s = _mm256_cvtepu8_epi16(sd(_mm_loadu_si128(rsp.add(g) as *const __m128i)));
                        let p = c0.add(g) as *mut __m256i;
                        let c = _mm256_loadu_si256(p);
                        _mm256_storeu_si256(p, _mm256_sub_epi16(_mm256_add_epi16(c, a), s));
                    }
                }
                None => {
                    for g in (0..dp).step_by(LANES) {
                        let a = _mm256_cvtepu8_epi16(ad(_mm_loadu_si128(ra.add(g) as *const __m128i)));
                        let p = c0.add(g) as *mut __m256i;
                        _mm256_storeu_si256(p, _mm256_add_epi16(_mm256_loadu_si256(p), a));
                    }
                }
            }
        }
    }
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

/// Lane mask of the padded group: 0xFFFF in lanes >= d_count so padding never wins.
fn pad_mask(shape: RowShape) -> [u16; LANES] {
    let mut m = [0u16; LANES];
    let last = shape.dp - LANES;
    for (j, v) in m.iter_mut().enumerate() {
        if last + j >= shape.d_count {
            *v = u16::MAX;
        }
    }
    m
}

/// The `movemask_epi8` bits (2 per 16-bit lane) of lanes `k - 1 ..= k + 1` within the 16 lanes from `base`.
#[inline(always)]
fn near_bits(base: usize, k: usize) -> u32 {
    // Bits [s, s + 6) with s = 2 (k - 1 - base), clipped to [0, 32); computed without branches.
    let t = 2 * (k as i64 - base as i64) + 4; // = s + 6
    let inside = (0..=38).contains(&t);
    let m = (0x3Fu64 << t.clamp(0, 38)) >> 6;
    if inside { m as u32 } else { 0 }
}

/// Clears, in a `movemask_epi8` of 16-bit lanes starting at lane `base`, the bits of lanes `k - 1 ..= k + 1`.
#[inline(always)]
fn clear_near_lanes(bits: u32, base: usize, lanes: usize, k: usize) -> u32 {
    let mut out = bits;
    for j in k.saturating_sub(1)..=k + 1 {
        if j >= base && j < base + lanes {
            out &= !(3u32 << (2 * (j - base)));
        }
    }
    out
}

/// # Safety
/// AVX2 must be available; `colsum` holds `(out.len() + 2 radius) * dp` lanes, `sums` holds `dp` lanes,
/// `dp` is a multiple of 16 and `1 <= d_count <= dp`; every cost fits `u16` below 0xFFFF.
#[target_feature(enable = "avx2")]
pub unsafe fn row_wta_avx2(shape: RowShape, colsum: &[u16], sums: &mut [u16], out: &mut [WtaResult], eval: &[bool]) {
    // Up to 128 disparities the window sums stay in registers; beyond, they live in `sums`.
    // SAFETY: the caller's contract is passed on unchanged.
    unsafe {
        match shape.dp / LANES {
            1 => row_wta_avx2_in_registers::<1>(shape, colsum, out, eval),
            2 => row_wta_avx2_in_registers::<2>(shape, colsum, out, eval),
            3 => row_wta_avx2_in_registers::<3>(shape, colsum, out, eval),
            4 => row_wta_avx2_in_registers::<4>(shape, colsum, out, eval),
            5 => row_wta_avx2_in_registers::<5>(shape, colsum, out, eval),
            6 => row_wta_avx2_in_registers::<6>(shape, colsum, out, eval),
            7 => row_wta_avx2_in_registers::<7>(shape, colsum, out, eval),
            8 => row_wta_avx2_in_registers::<8>(shape, colsum, out, eval),
            _ => row_wta_avx2_in_memory(shape, colsum, sums, out, eval),
        }
    }
}

/// [`row_wta_avx2`] for exactly `G` groups of 16 lanes (`shape.dp == 16 G`), the window sums held
/// in `G` registers instead of being stored and reloaded for every pixel.
///
/// # Safety
/// As [`row_wta_avx2`], with `shape.dp == 16 G`.
#[target_feature(enable = "avx2")]
unsafe fn row_wta_avx2_in_registers<const G: usize>(
    shape: RowShape,
    colsum: &[u16],
    out: &mut [WtaResult],
    eval: &[bool],
) {
    let (dp, w) = (shape.dp, 2 * shape.radius + 1);
    let cs = colsum.as_ptr();
    let maskarr = pad_mask(shape);
    // SAFETY: every pointer below stays inside colsum (columns < out.len() + 2 radius, dp = 16 G lanes each).
    unsafe {
        let mask = _mm256_loadu_si256(maskarr.as_ptr() as *const __m256i);
        let mut acc = [_mm256_setzero_si256(); G];
        for c in 0..w {
            for (g, a) in acc.iter_mut().enumerate() {
                *a = _mm256_add_epi16(*a, _mm256_loadu_si256(cs.add(c * dp + g * LANES) as *const __m256i));
            }
        }
        for (i, o) in out.iter_mut().enumerate() {
            if i > 0 {
                let enter = cs.add((i + w - 1) * dp);
                let leave = cs.add((i - 1) * dp);
                for (g, a) in acc.iter_mut().enumerate() {
                    let e = _mm256_loadu_si256(enter.add(g * LANES) as *const __m256i);
                    let l = _mm256_loadu_si256(leave.add(g * LANES) as *const __m256i);
                    *a = _mm256_sub_epi16(_mm256_add_epi16(*a, e), l);
                }
            }
            if !super::evaluates(eval, i) {
                *o = WtaResult::SKIPPED;
                continue;
            }
            // The minimum over all lanes (the last group's padding never wins), then the first
            // group holding it and its first lane there: ties go to the lowest lane index.
            let last = _mm256_or_si256(acc[G - 1], mask);
            let mut minv = last;
            for a in &acc[..G - 1] {
                minv = _mm256_min_epu16(minv, *a);
            }
            let m128 = _mm_min_epu16(_mm256_castsi256_si128(minv), _mm256_extracti128_si256(minv, 1));
            let best = _mm256_set1_epi16(_mm_cvtsi128_si32(_mm_minpos_epu16(m128)) as i16);
            let mut k = 0;
            for (g, a) in acc.iter().enumerate() {
                let v = if g == G - 1 { last } else { *a };
                let hits = _mm256_movemask_epi8(_mm256_cmpeq_epi16(v, best)) as u32;
                if hits != 0 {
                    k = g * LANES + (hits.trailing_zeros() / 2) as usize;
                    break;
                }
            }
            // The lanes as memory, for the winner's neighbours.
            let stash = acc;
            let costs = std::slice::from_raw_parts(stash.as_ptr() as *const u16, dp);
            let mut r = finish_u16(shape, costs, k);
            if let Some(t) = shape.uniqueness_threshold(r.cost) {
                let tv = _mm256_set1_epi16(t.min(0xFFFE) as u16 as i16);
                let zero = _mm256_setzero_si256();
                let mut far = 0u32;
                for (g, a) in acc.iter().enumerate() {
                    let v = if g == G - 1 { _mm256_or_si256(*a, mask) } else { *a };
                    let le = _mm256_movemask_epi8(_mm256_cmpeq_epi16(_mm256_subs_epu16(v, tv), zero)) as u32;
                    far |= le & !near_bits(g * LANES, k);
                }
                r.unique = far == 0;
            }
            *o = r;
        }
    }
}

/// [`row_wta_avx2`] for any multiple of 16 lanes, the window sums in `sums`.
///
/// # Safety
/// As [`row_wta_avx2`].
#[target_feature(enable = "avx2")]
unsafe fn row_wta_avx2_in_memory(
    shape: RowShape,
    colsum: &[u16],
    sums: &mut [u16],
    out: &mut [WtaResult],
    eval: &[bool],
) {
    let (dp, w) = (shape.dp, 2 * shape.radius + 1);
    let groups = dp / LANES;
    let cs = colsum.as_ptr();
    let sp = sums.as_mut_ptr();
    let maskarr = pad_mask(shape);
    // SAFETY: every pointer below stays inside colsum (columns < out.len() + 2 radius) or sums (dp lanes).
    unsafe {
        let mask = _mm256_loadu_si256(maskarr.as_ptr() as *const __m256i);
        let lane_iota = _mm256_setr_epi16(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
        for c in 0..w {
            for g in 0..groups {
                let p = sp.add(g * LANES) as *mut __m256i;
                let v = _mm256_loadu_si256(cs.add(c * dp + g * LANES) as *const __m256i);
                _mm256_storeu_si256(p, _mm256_add_epi16(_mm256_loadu_si256(p), v));
            }
        }
        for (i, o) in out.iter_mut().enumerate() {
            let enter = cs.add((i + w - 1) * dp);
            let leave = cs.add(i.saturating_sub(1) * dp);
            if !super::evaluates(eval, i) {
                // Slide the window only.
                if i > 0 {
                    for g in 0..groups {
                        let p = sp.add(g * LANES) as *mut __m256i;
                        let a = _mm256_loadu_si256(enter.add(g * LANES) as *const __m256i);
                        let b = _mm256_loadu_si256(leave.add(g * LANES) as *const __m256i);
                        _mm256_storeu_si256(p, _mm256_sub_epi16(_mm256_add_epi16(_mm256_loadu_si256(p), a), b));
                    }
                }
                *o = WtaResult::SKIPPED;
                continue;
            }
            // One pass: slide the window, keep each lane position's minimum and the first group
            // that reached it (a strictly lower cost moves it; ties keep the earlier group).
            let mut minv = _mm256_set1_epi16(-1);
            let mut first_group = _mm256_setzero_si256();
            for g in 0..groups {
                let p = sp.add(g * LANES) as *mut __m256i;
                let mut s = _mm256_loadu_si256(p);
                if i > 0 {
                    let a = _mm256_loadu_si256(enter.add(g * LANES) as *const __m256i);
                    let b = _mm256_loadu_si256(leave.add(g * LANES) as *const __m256i);
                    s = _mm256_sub_epi16(_mm256_add_epi16(s, a), b);
                    _mm256_storeu_si256(p, s);
                }
                // The last group may hold padding lanes: the mask keeps them from winning.
                if g == groups - 1 {
                    s = _mm256_or_si256(s, mask);
                }
                let m = _mm256_min_epu16(minv, s);
                let unchanged = _mm256_cmpeq_epi16(m, minv);
                first_group = _mm256_blendv_epi8(_mm256_set1_epi16(g as i16), first_group, unchanged);
                minv = m;
            }
            let m128 = _mm_min_epu16(_mm256_castsi256_si128(minv), _mm256_extracti128_si256(minv, 1));
            let best = (_mm_cvtsi128_si32(_mm_minpos_epu16(m128)) & 0xFFFF) as u16;
            // The winner: the lowest lane index (group * 16 + position) among minimal lanes.
            let at_best = _mm256_cmpeq_epi16(minv, _mm256_set1_epi16(best as i16));
            let index = _mm256_add_epi16(_mm256_slli_epi16(first_group, 4), lane_iota);
            let cand = _mm256_or_si256(index, _mm256_xor_si256(at_best, _mm256_set1_epi16(-1)));
            let c128 = _mm_min_epu16(_mm256_castsi256_si128(cand), _mm256_extracti128_si256(cand, 1));
            let k = (_mm_cvtsi128_si32(_mm_minpos_epu16(c128)) & 0xFFFF) as usize;
            let costs = std::slice::from_raw_parts(sp as *const u16, dp);
            let mut r = finish_u16(shape, costs, k);
            if let Some(t) = shape.uniqueness_threshold(r.cost) {
                let tv = _mm256_set1_epi16(t.min(0xFFFE) as u16 as i16);
                let zero = _mm256_setzero_si256();
                let mut far = 0u32;
                for g in 0..groups {
                    let mut v = _mm256_loadu_si256(sp.add(g * LANES) as *const __m256i);
                    if g == groups - 1 {
                        v = _mm256_or_si256(v, mask);
                    }
                    let le = _mm256_movemask_epi8(_mm256_cmpeq_epi16(_mm256_subs_epu16(v, tv), zero)) as u32;
                    far |= le & !near_bits(g * LANES, k);
                }
                r.unique = far == 0;
            }
            *o = r;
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
pub unsafe fn row_wta_sse2(shape: RowShape, colsum: &[u16], sums: &mut [u16], out: &mut [WtaResult], eval: &[bool]) {
    // Up to 64 disparities (8 vectors of 8 lanes) the window sums stay in registers.
    // SAFETY: the caller's contract is passed on unchanged.
    unsafe {
        match shape.dp / 8 {
            2 => row_wta_sse2_in_registers::<2>(shape, colsum, out, eval),
            4 => row_wta_sse2_in_registers::<4>(shape, colsum, out, eval),
            6 => row_wta_sse2_in_registers::<6>(shape, colsum, out, eval),
            8 => row_wta_sse2_in_registers::<8>(shape, colsum, out, eval),
            _ => row_wta_sse2_in_memory(shape, colsum, sums, out, eval),
        }
    }
}

/// [`row_wta_sse2`] for exactly `V` vectors of 8 lanes (`shape.dp == 8 V`, V even), the window
/// sums held in registers.
///
/// # Safety
/// As [`row_wta_sse2`], with `shape.dp == 8 V`.
#[target_feature(enable = "sse2")]
unsafe fn row_wta_sse2_in_registers<const V: usize>(
    shape: RowShape,
    colsum: &[u16],
    out: &mut [WtaResult],
    eval: &[bool],
) {
    let (dp, w) = (shape.dp, 2 * shape.radius + 1);
    let cs = colsum.as_ptr();
    let maskarr = pad_mask(shape);
    // SAFETY: every pointer below stays inside colsum (columns < out.len() + 2 radius, dp = 8 V lanes each).
    unsafe {
        let mask_lo = _mm_loadu_si128(maskarr.as_ptr() as *const __m128i);
        let mask_hi = _mm_loadu_si128(maskarr.as_ptr().add(8) as *const __m128i);
        // The padding lanes live in the last group of 16 (vectors V - 2 and V - 1).
        let masked = |v: usize, x: __m128i| {
            if v == V - 2 {
                _mm_or_si128(x, mask_lo)
            } else if v == V - 1 {
                _mm_or_si128(x, mask_hi)
            } else {
                x
            }
        };
        let mut acc = [_mm_setzero_si128(); V];
        for c in 0..w {
            for (v, a) in acc.iter_mut().enumerate() {
                *a = _mm_add_epi16(*a, _mm_loadu_si128(cs.add(c * dp + v * 8) as *const __m128i));
            }
        }
        for (i, o) in out.iter_mut().enumerate() {
            if i > 0 {
                let enter = cs.add((i + w - 1) * dp);
                let leave = cs.add((i - 1) * dp);
                for (v, a) in acc.iter_mut().enumerate() {
                    let e = _mm_loadu_si128(enter.add(v * 8) as *const __m128i);
                    let l = _mm_loadu_si128(leave.add(v * 8) as *const __m128i);
                    *a = _mm_sub_epi16(_mm_add_epi16(*a, e), l);
                }
            }
            if !super::evaluates(eval, i) {
                *o = WtaResult::SKIPPED;
                continue;
            }
            let mut minv = _mm_set1_epi16(-1);
            for (v, a) in acc.iter().enumerate() {
                minv = min_epu16_sse2(minv, masked(v, *a));
            }
            let m = min_epu16_sse2(minv, _mm_shuffle_epi32(minv, 0b01_00_11_10));
            let m = min_epu16_sse2(m, _mm_shuffle_epi32(m, 0b10_11_00_01));
            let m = min_epu16_sse2(m, _mm_shufflelo_epi16(m, 0b10_11_00_01));
            let bv = _mm_set1_epi16(_mm_cvtsi128_si32(m) as i16);
            let mut k = 0usize;
            for (v, a) in acc.iter().enumerate() {
                let bits = _mm_movemask_epi8(_mm_cmpeq_epi16(masked(v, *a), bv)) as u32;
                if bits != 0 {
                    k = v * 8 + (bits.trailing_zeros() / 2) as usize;
                    break;
                }
            }
            // The lanes as memory, for the winner's neighbours.
            let stash = acc;
            let costs = std::slice::from_raw_parts(stash.as_ptr() as *const u16, dp);
            let mut r = finish_u16(shape, costs, k);
            if let Some(t) = shape.uniqueness_threshold(r.cost) {
                let tv = _mm_set1_epi16(t.min(0xFFFE) as u16 as i16);
                let zero = _mm_setzero_si128();
                for (v, a) in acc.iter().enumerate() {
                    let le = _mm_movemask_epi8(_mm_cmpeq_epi16(_mm_subs_epu16(masked(v, *a), tv), zero)) as u32;
                    if clear_near_lanes(le, v * 8, 8, k) != 0 {
                        r.unique = false;
                        break;
                    }
                }
            }
            *o = r;
        }
    }
}

/// [`row_wta_sse2`] for any multiple of 16 lanes, the window sums in `sums`.
///
/// # Safety
/// As [`row_wta_sse2`].
#[target_feature(enable = "sse2")]
unsafe fn row_wta_sse2_in_memory(
    shape: RowShape,
    colsum: &[u16],
    sums: &mut [u16],
    out: &mut [WtaResult],
    eval: &[bool],
) {
    let (dp, w) = (shape.dp, 2 * shape.radius + 1);
    let vecs = dp / 8;
    let cs = colsum.as_ptr();
    let sp = sums.as_mut_ptr();
    let maskarr = pad_mask(shape);
    // SAFETY: every pointer below stays inside colsum (columns < out.len() + 2 radius) or sums (dp lanes).
    unsafe {
        let mask_lo = _mm_loadu_si128(maskarr.as_ptr() as *const __m128i);
        let mask_hi = _mm_loadu_si128(maskarr.as_ptr().add(8) as *const __m128i);
        let masked = |v: usize, x: __m128i| {
            if v == vecs - 2 {
                _mm_or_si128(x, mask_lo)
            } else if v == vecs - 1 {
                _mm_or_si128(x, mask_hi)
            } else {
                x
            }
        };
        for c in 0..w {
            for v in 0..vecs {
                let p = sp.add(v * 8) as *mut __m128i;
                let a = _mm_loadu_si128(cs.add(c * dp + v * 8) as *const __m128i);
                _mm_storeu_si128(p, _mm_add_epi16(_mm_loadu_si128(p), a));
            }
        }
        for (i, o) in out.iter_mut().enumerate() {
            // Slide the window (the SSE2 fallback keeps sliding and the minimum in two loops).
            if i > 0 {
                let enter = cs.add((i + w - 1) * dp);
                let leave = cs.add((i - 1) * dp);
                for v in 0..vecs {
                    let p = sp.add(v * 8) as *mut __m128i;
                    let a = _mm_loadu_si128(enter.add(v * 8) as *const __m128i);
                    let b = _mm_loadu_si128(leave.add(v * 8) as *const __m128i);
                    _mm_storeu_si128(p, _mm_sub_epi16(_mm_add_epi16(_mm_loadu_si128(p), a), b));
                }
            }
            if !super::evaluates(eval, i) {
                *o = WtaResult::SKIPPED;
                continue;
            }
            let mut minv = _mm_set1_epi16(-1);
            for v in 0..vecs {
                minv = min_epu16_sse2(minv, masked(v, _mm_loadu_si128(sp.add(v * 8) as *const __m128i)));
            }
            let m = min_epu16_sse2(minv, _mm_shuffle_epi32(minv, 0b01_00_11_10));
            let m = min_epu16_sse2(m, _mm_shuffle_epi32(m, 0b10_11_00_01));
            let m = min_epu16_sse2(m, _mm_shufflelo_epi16(m, 0b10_11_00_01));
            let best = (_mm_cvtsi128_si32(m) & 0xFFFF) as u16;
            let bv = _mm_set1_epi16(best as i16);
            let mut k = 0usize;
            for v in 0..vecs {
                let x = masked(v, _mm_loadu_si128(sp.add(v * 8) as *const __m128i));
                let bits = _mm_movemask_epi8(_mm_cmpeq_epi16(x, bv)) as u32;
                if bits != 0 {
                    k = v * 8 + (bits.trailing_zeros() / 2) as usize;
                    break;
                }
            }
            let costs = std::slice::from_raw_parts(sp as *const u16, dp);
            let mut r = finish_u16(shape, costs, k);
            if let Some(t) = shape.uniqueness_threshold(r.cost) {
                let tv = _mm_set1_epi16(t.min(0xFFFE) as u16 as i16);
                let zero = _mm_setzero_si128();
                for v in 0..vecs {
                    let x = masked(v, _mm_loadu_si128(sp.add(v * 8) as *const __m128i));
                    let le = _mm_movemask_epi8(_mm_cmpeq_epi16(_mm_subs_epu16(x, tv), zero)) as u32;
                    if clear_near_lanes(le, v * 8, 8, k) != 0 {
                        r.unique = false;
                        break;
                    }
                }
            }
            *o = r;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn near_bits_cover_the_winner_and_its_neighbours() {
        for k in 0..64usize {
            for base in (0..64).step_by(16) {
                assert_eq!(near_bits(base, k), !clear_near_lanes(u32::MAX, base, 16, k), "k {k} base {base}");
            }
        }
    }
}
