//! NEON kernels (u16 costs, 16 disparity lanes per group). Same contracts as the x86 kernels.

use std::arch::aarch64::*;

use super::{LANES, RowShape, WtaResult, WtaRow, finish_u16};

/// # Safety
/// NEON must be available; `colsum` holds `l_add.len() * dp` lanes, `r_add` (and `sub`'s right row) at least
/// `l_add.len() + dp - 1` bytes, `sub`'s left row at least `l_add.len()`, `dp` a multiple of 16.
#[target_feature(enable = "neon")]
pub unsafe fn update_colsums_neon(
    colsum: &mut [u16],
    dp: usize,
    l_add: &[u8],
    r_add: &[u8],
    sub: Option<(&[u8], &[u8])>,
) {
    let cs = colsum.as_mut_ptr();
    for (i, &la) in l_add.iter().enumerate() {
        // SAFETY: column i has dp lanes inside colsum, r_add has i + dp bytes (caller contract).
        unsafe {
            let lav = vdupq_n_u8(la);
            let c0 = cs.add(i * dp);
            let ra = r_add.as_ptr().add(i);
            let sub_rows = sub.map(|(ls, rs)| (vdupq_n_u8(*ls.get_unchecked(i)), rs.as_ptr().add(i)));
            for g in (0..dp).step_by(LANES) {
                let a = vabdq_u8(lav, vld1q_u8(ra.add(g)));
                let mut lo = vaddw_u8(vld1q_u16(c0.add(g)), vget_low_u8(a));
                let mut hi = vaddw_u8(vld1q_u16(c0.add(g + 8)), vget_high_u8(a));
                if let Some((lsv, rsp)) = sub_rows {
                    let s = vabdq_u8(lsv, vld1q_u8(rsp.add(g)));
                    lo = vsubw_u8(lo, vget_low_u8(s));
                    hi = vsubw_u8(hi, vget_high_u8(s));
                }
                vst1q_u16(c0.add(g), lo);
                vst1q_u16(c0.add(g + 8), hi);
            }
        }
    }
}

/// # Safety
/// NEON must be available; `colsum` holds `(out.len() + 2 radius) * dp` lanes, `sums` holds `dp` lanes,
/// `dp` is a multiple of 16 and `1 <= d_count <= dp`; every cost fits `u16` below 0xFFFF.
#[target_feature(enable = "neon")]
pub unsafe fn row_wta_neon(shape: RowShape, colsum: &[u16], sums: &mut [u16], out: &mut WtaRow, eval: &[bool]) {
    let (dp, w, dc) = (shape.dp, 2 * shape.radius + 1, shape.d_count);
    let vecs = dp / 8;
    let cs = colsum.as_ptr();
    let sp = sums.as_mut_ptr();
    // SAFETY: every pointer below stays inside colsum (columns < out.len() + 2 radius) or sums (dp lanes).
    unsafe {
        for c in 0..w {
            for v in 0..vecs {
                let p = sp.add(v * 8);
                vst1q_u16(p, vaddq_u16(vld1q_u16(p), vld1q_u16(cs.add(c * dp + v * 8))));
            }
        }
        for i in 0..out.len() {
            if i > 0 {
                let enter = cs.add((i + w - 1) * dp);
                let leave = cs.add((i - 1) * dp);
                for v in 0..vecs {
                    let p = sp.add(v * 8);
                    let s =
                        vsubq_u16(vaddq_u16(vld1q_u16(p), vld1q_u16(enter.add(v * 8))), vld1q_u16(leave.add(v * 8)));
                    vst1q_u16(p, s);
                }
            }
            if !super::evaluates(eval, i) {
                out.set(i, WtaResult::SKIPPED);
                continue;
            }
            let costs = std::slice::from_raw_parts(sp as *const u16, dp);
            let mut k = 0usize;
            let mut best = u16::MAX;
            for (j, &c) in costs.iter().take(dc).enumerate() {
                if c < best {
                    best = c;
                    k = j;
                }
            }
            let mut r = finish_u16(shape, costs, k);
            if let Some(t) = shape.uniqueness_threshold(r.cost) {
                r.unique = !costs.iter().take(dc).enumerate().any(|(j, &c)| j.abs_diff(k) > 1 && u32::from(c) <= t);
            }
            out.set(i, r);
        }
    }
}
