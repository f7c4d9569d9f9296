//! Image normalisation before matching (x-Sobel or normalised response), and the texture measure.

use rayon::prelude::*;

use crate::input::GrayView;
#[cfg(target_arch = "x86_64")]
use crate::kernel::SimdPath;

/// Clipped horizontal Sobel response shifted to `[0, 2 cap]`; image borders are replicated.
pub fn xsobel_clipped(src: &GrayView<'_>, cap: u8, dst: &mut Vec<u8>) {
    xsobel_clipped_with_magnitude(src, cap, dst, None);
}

/// [`xsobel_clipped`], and with `magnitude` also its magnitude `|v - cap|` (the texture measure)
/// from each row while it is at hand.
pub fn xsobel_clipped_with_magnitude(src: &GrayView<'_>, cap: u8, dst: &mut Vec<u8>, magnitude: Option<&mut Vec<u8>>) {
    let (w, h) = (src.width as usize, src.height as usize);
    // Sized only: every pixel is written below.
    dst.resize(w * h, 0);
    if w == 0 || h == 0 {
        if let Some(m) = magnitude {
            m.clear();
        }
        return;
    }
    #[cfg(target_arch = "x86_64")]
    let path = SimdPath::detect();
    let row = |y: usize, out: &mut [u8], mag: &mut [u8]| {
        let up = src.row(y.saturating_sub(1));
        let mid = src.row(y);
        let down = src.row((y + 1).min(h - 1));
        #[cfg(target_arch = "x86_64")]
        match path {
            // SAFETY: `detect` only returns a path whose instruction set is available.
            SimdPath::Avx512 => return unsafe { xsobel_row_avx512(up, mid, down, cap, out, mag) },
            // SAFETY: as above.
            SimdPath::Avx2 => return unsafe { xsobel_row_avx2(up, mid, down, cap, out, mag) },
            _ => {}
        }
        xsobel_row(up, mid, down, cap, out, mag);
    };
    match magnitude {
        Some(m) => {
            m.resize(w * h, 0);
            dst.par_chunks_mut(w).zip(m.par_chunks_mut(w)).enumerate().for_each(|(y, (out, mag))| row(y, out, mag));
        }
        None => dst.par_chunks_mut(w).enumerate().for_each(|(y, out)| row(y, out, &mut [])),
    }
}

/// [`xsobel_row`] compiled for AVX2: 16 pixels per instruction instead of 8 (the same
/// arithmetic, so the same bytes).
///
/// # Safety
/// AVX2 must be available.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn xsobel_row_avx2(up: &[u8], mid: &[u8], down: &[u8], cap: u8, out: &mut [u8], mag: &mut [u8]) {
    xsobel_row(up, mid, down, cap, out, mag);
}

/// [`xsobel_row`] compiled for AVX-512 BW (32 pixels per instruction).
///
/// # Safety
/// AVX-512 BW must be available.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512bw")]
unsafe fn xsobel_row_avx512(up: &[u8], mid: &[u8], down: &[u8], cap: u8, out: &mut [u8], mag: &mut [u8]) {
    xsobel_row(up, mid, down, cap, out, mag);
}

/// One row of [`xsobel_clipped`] (all slices have the row's width), and its magnitude into `mag`
/// (empty: none).
#[inline(always)]
fn xsobel_row(up: &[u8], mid: &[u8], down: &[u8], cap: u8, out: &mut [u8], mag: &mut [u8]) {
    xsobel_response(up, mid, down, cap, out);
    for (m, &v) in mag.iter_mut().zip(out.iter()) {
        *m = v.abs_diff(cap);
    }
}

/// The response part of [`xsobel_row`].
#[inline(always)]
fn xsobel_response(up: &[u8], mid: &[u8], down: &[u8], cap: u8, out: &mut [u8]) {
    let w = out.len();
    if up.len() < w || mid.len() < w || down.len() < w {
        return;
    }
    let cap_i = i16::from(cap);
    let clip = |v: i16| (v.clamp(-cap_i, cap_i) + cap_i) as u8;
    let at = |r: &[u8], x: usize| i16::from(r[x]);
    let grad = |xl: usize, xr: usize| {
        (at(up, xr) - at(up, xl)) + 2 * (at(mid, xr) - at(mid, xl)) + (at(down, xr) - at(down, xl))
    };
    if w < 3 {
        for (x, o) in out.iter_mut().enumerate() {
            *o = clip(grad(x.saturating_sub(1), (x + 1).min(w - 1)));
        }
        return;
    }
    out[0] = clip(grad(0, 1));
    out[w - 1] = clip(grad(w - 2, w - 1));
    // Interior: written as zipped slices so the compiler vectorises it.
    let n = w - 2;
    let (ul, ur) = (&up[..n], &up[2..w]);
    let (ml, mr) = (&mid[..n], &mid[2..w]);
    let (dl, dr) = (&down[..n], &down[2..w]);
    for (i, o) in out[1..w - 1].iter_mut().enumerate() {
        let v = (i16::from(ur[i]) - i16::from(ul[i]))
            + 2 * (i16::from(mr[i]) - i16::from(ml[i]))
            + (i16::from(dr[i]) - i16::from(dl[i]));
        *o = clip(v);
    }
}

/// Intensity minus its 9x9 mean (borders clamped), clipped to `[-cap, cap]` and shifted to `[0, 2 cap]`.
pub fn normalized_response(src: &GrayView<'_>, cap: u8, integral: &mut Vec<u32>, dst: &mut Vec<u8>) {
    const R: usize = 4;
    let (w, h) = (src.width as usize, src.height as usize);
    // Integral image with one leading zero row and column.
    integral.clear();
    integral.resize((w + 1) * (h + 1), 0);
    for y in 0..h {
        let row = src.row(y);
        let mut acc = 0u32;
        for x in 0..w {
            acc += u32::from(row.get(x).copied().unwrap_or(0));
            integral[(y + 1) * (w + 1) + x + 1] = integral[y * (w + 1) + x + 1] + acc;
        }
    }
    dst.clear();
    dst.resize(w * h, 0);
    let cap_i = i64::from(cap);
    let integral = &*integral;
    dst.par_chunks_mut(w.max(1)).enumerate().for_each(|(y, out)| {
        let y0 = y.saturating_sub(R);
        let y1 = (y + R + 1).min(h);
        let row = src.row(y);
        for (x, o) in out.iter_mut().enumerate() {
            let x0 = x.saturating_sub(R);
            let x1 = (x + R + 1).min(w);
            let at = |yy: usize, xx: usize| i64::from(integral[yy * (w + 1) + xx]);
            let sum = at(y1, x1) - at(y0, x1) - at(y1, x0) + at(y0, x0);
            let n = ((y1 - y0) * (x1 - x0)) as i64;
            let v = i64::from(row.get(x).copied().unwrap_or(0)) * n - sum;
            // Round the mean difference to the nearest grey level.
            let diff = if v >= 0 { (2 * v + n) / (2 * n) } else { -((-2 * v + n) / (2 * n)) };
            *o = (diff.clamp(-cap_i, cap_i) + cap_i) as u8;
        }
    });
}

/// Per-pixel texture: |x-Sobel| clipped to `cap` (the window sum of this is compared with the texture threshold).
pub fn texture_magnitude(src: &GrayView<'_>, cap: u8, dst: &mut Vec<u8>) {
    xsobel_clipped(src, cap, dst);
    shifted_to_magnitude(cap, dst);
}

/// Turns a shifted response (`[0, 2 cap]`) into its magnitude `|v - cap|` in place.
pub fn shifted_to_magnitude(cap: u8, values: &mut [u8]) {
    values.iter_mut().for_each(|v| *v = v.abs_diff(cap));
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn xsobel_of_a_ramp_is_eight_times_its_slope() {
        // I(x) = 3x: Sobel x = (3*2) * (1 + 2 + 1) = 24 in the interior.
        let data: Vec<u8> = (0..5 * 4).map(|i| (3 * (i % 5)) as u8).collect();
        let view = GrayView { data: &data, width: 5, height: 4, stride: 5 };
        let mut out = Vec::new();
        xsobel_clipped(&view, 31, &mut out);
        assert_eq!(out[5 + 2], 31 + 24);
        xsobel_clipped(&view, 10, &mut out);
        assert_eq!(out[5 + 2], 20, "clipped at cap then shifted by cap");
        // Border column 0: (3 - 0) * 4 = 12 with replication.
        xsobel_clipped(&view, 31, &mut out);
        assert_eq!(out[5], 31 + 12);
    }

    #[test]
    fn xsobel_builds_for_every_instruction_set_agree() {
        // The rows compiled for AVX2 / AVX-512 (chosen by `xsobel_clipped` where available) and
        // the baseline build of the same loop, on random bytes of several widths.
        let mut state = 0x2545_F491_4F6C_DD1Du64;
        for w in [1usize, 2, 3, 17, 64, 641] {
            let data: Vec<u8> = (0..w * 4)
                .map(|_| {
                    state ^= state << 13;
                    state ^= state >> 7;
                    state ^= state << 17;
                    state as u8
                })
                .collect();
            let view = GrayView { data: &data, width: w as u32, height: 4, stride: w };
            let (mut dispatched, mut magnitude) = (Vec::new(), Vec::new());
            xsobel_clipped_with_magnitude(&view, 31, &mut dispatched, Some(&mut magnitude));
            for y in 0..4 {
                let mut baseline = vec![0u8; w];
                xsobel_row(view.row(y.max(1) - 1), view.row(y), view.row((y + 1).min(3)), 31, &mut baseline, &mut []);
                assert_eq!(baseline, dispatched[y * w..(y + 1) * w], "width {w}, row {y}");
                shifted_to_magnitude(31, &mut baseline);
                assert_eq!(baseline, magnitude[y * w..(y + 1) * w], "magnitude, width {w}, row {y}");
            }
        }
    }

    #[test]
    fn normalized_response_of_a_flat_image_is_cap() {
        let data = vec![100u8; 12 * 10];
        let view = GrayView { data: &data, width: 12, height: 10, stride: 12 };
        let (mut integral, mut out) = (Vec::new(), Vec::new());
        normalized_response(&view, 20, &mut integral, &mut out);
        assert!(out.iter().all(|&v| v == 20));
    }
}
