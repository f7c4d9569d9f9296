//! The portable reference kernels (u32 window sums).

use super::{RowShape, WtaResult, WtaRow};

/// See [`super::update_colsums`].
pub fn update_colsums(colsum: &mut [u16], dp: usize, l_add: &[u8], r_add: &[u8], sub: Option<(&[u8], &[u8])>) {
    for (i, cs) in colsum.chunks_exact_mut(dp).take(l_add.len()).enumerate() {
        let la = l_add[i];
        let ra = r_add.get(i..).unwrap_or(&[]);
        for (c, &r) in cs.iter_mut().zip(ra) {
            *c = c.wrapping_add(u16::from(la.abs_diff(r)));
        }
        if let Some((l_sub, r_sub)) = sub {
            let ls = l_sub.get(i).copied().unwrap_or(0);
            let rs = r_sub.get(i..).unwrap_or(&[]);
            for (c, &r) in cs.iter_mut().zip(rs) {
                *c = c.wrapping_sub(u16::from(ls.abs_diff(r)));
            }
        }
    }
}

/// See [`super::row_wta`].
pub fn row_wta(shape: RowShape, colsum: &[u16], sums: &mut Vec<u32>, out: &mut WtaRow, eval: &[bool]) {
    let (dp, dc, w) = (shape.dp, shape.d_count, 2 * shape.radius + 1);
    sums.clear();
    sums.resize(dp, 0);
    for col in colsum.chunks_exact(dp).take(w) {
        for (s, &c) in sums.iter_mut().zip(col) {
            *s += u32::from(c);
        }
    }
    for i in 0..out.len() {
        if i > 0 {
            let (Some(enter), Some(leave)) =
                (colsum.get((i + w - 1) * dp..(i + w) * dp), colsum.get((i - 1) * dp..i * dp))
            else {
                return;
            };
            for ((s, &a), &b) in sums.iter_mut().zip(enter).zip(leave) {
                *s = *s + u32::from(a) - u32::from(b);
            }
        }
        if !super::evaluates(eval, i) {
            out.set(i, WtaResult::SKIPPED);
            continue;
        }
        let costs = &sums[..dc];
        let mut k = 0usize;
        let mut best = u32::MAX;
        for (j, &c) in costs.iter().enumerate() {
            if c < best {
                best = c;
                k = j;
            }
        }
        let lane = |j: Option<usize>| j.and_then(|j| costs.get(j)).copied().unwrap_or(u32::MAX);
        let unique = match shape.uniqueness_threshold(best) {
            None => true,
            Some(t) => !costs.iter().enumerate().any(|(j, &c)| j.abs_diff(k) > 1 && c <= t),
        };
        out.set(
            i,
            WtaResult {
                k: k as u16,
                unique,
                cost: best,
                cost_prev_lane: lane(k.checked_sub(1)),
                cost_next_lane: lane(Some(k + 1)),
            },
        );
    }
}
