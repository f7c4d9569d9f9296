//! Subpixel disparities refitted on the unfiltered intensities ([`crate::Subpixel::Intensity`]).
//!
//! The prefiltered costs (a clipped x-Sobel response) pick and validate the integer winner:
//! they are robust to brightness differences between the cameras. Their curve around the
//! winner is a poor guide to the subpixel position, though: the clipped derivative loses the
//! intensities' smooth shape and amplifies image noise. On `slam-sim` frames (exact ground
//! truth, `benches/disparity_floor.py`) the SAD of the plain intensities at the winner and its
//! neighbours, fitted the same way, scatters a fifth less. This pass recomputes that SAD at the
//! integer winner of each valid result and its two neighbours, lets the winner move to a
//! neighbour whose intensity SAD is lower (then also at the disparity beyond it), and fits the
//! equiangular V there.

use rayon::prelude::*;

use crate::input::GrayView;
use crate::matcher::subpixel_offset;
use crate::params::Subpixel;

/// Shifts evaluated around each integer winner (the winner may move by one, and its fit needs
/// the neighbours on both sides).
const SPAN: usize = 5;

/// Rows per rayon task (a row of a strided output has little work).
const ROWS_PER_TASK: usize = 16;

/// Refits every finite disparity of `disparity` (`width x height`, row-major) on the SAD of
/// `left` and `right` over `window x window` windows; a result moves by at most 1 px, and
/// pixels whose windows leave the images keep their value. Invalid (NaN) pixels stay invalid.
/// Only pixels whose row and column are multiples of `step` are visited (a strided matcher
/// output has no others).
pub(crate) fn refit(left: &GrayView<'_>, right: &GrayView<'_>, window: u32, step: usize, disparity: &mut [f32]) {
    let width = left.width as usize;
    if width == 0 || right.width != left.width || right.height != left.height {
        return;
    }
    let (radius, step) = ((window / 2) as usize, step.max(1));
    let height = left.height as usize;
    disparity.par_chunks_mut(width).with_min_len(ROWS_PER_TASK).enumerate().for_each(|(y, row)| {
        if y < radius || y + radius >= height || y % step != 0 {
            return;
        }
        for (x, d) in row.iter_mut().enumerate().step_by(step) {
            if d.is_finite()
                && let Some(refitted) = refit_pixel(left, right, radius, x, y, *d)
            {
                *d = refitted;
            }
        }
    });
}

/// The refitted disparity of pixel (x, y) matched at `d`; `None` when a window leaves the
/// images or the fit would move it by more than 1 px.
fn refit_pixel(left: &GrayView<'_>, right: &GrayView<'_>, radius: usize, x: usize, y: usize, d: f32) -> Option<f32> {
    let centre = d.round();
    if !(0.0..=f32::from(u16::MAX)).contains(&centre) {
        return None;
    }
    let centre = centre as usize;
    let half_span = SPAN / 2;
    // Right pixels from x - radius - (centre + 2) to x + radius - (centre - 2).
    let right_start = x.checked_sub(radius + centre + half_span)?;
    let left_start = x.checked_sub(radius)?;
    let windows =
        PixelWindows { left, right, m: 2 * radius + 1, rows: y - radius..=y + radius, left_start, right_start };
    // costs[s] is the SAD at disparity centre + 2 - s. The winner and its neighbours first; the
    // outer shift on the side the least of them lies, only when that is a neighbour (the fit
    // then needs the cost beyond it).
    let mut costs = [0u32; SPAN];
    windows.sums::<1, 3>(&mut costs)?;
    let best = [2usize, 1, 3].into_iter().min_by_key(|&s| costs[s]).unwrap_or(2);
    match best {
        1 => windows.sums::<0, 1>(&mut costs)?,
        3 => windows.sums::<4, 1>(&mut costs)?,
        _ => {}
    }
    let offset = subpixel_offset(Subpixel::Equiangular, costs[best - 1], costs[best + 1], costs[best]);
    // (Signed: near zero disparity the least cost may lie at -1.)
    let refitted = (centre as f32 + half_span as f32 - best as f32) + offset;
    ((refitted - d).abs() <= 1.0).then_some(refitted)
}

/// The windows of one pixel: the left window of `m` columns from `left_start` over `rows`, and
/// the right windows starting at `right_start + s` for the shifts `s` in `0..SPAN`.
struct PixelWindows<'a, 'v> {
    left: &'a GrayView<'v>,
    right: &'a GrayView<'v>,
    m: usize,
    rows: std::ops::RangeInclusive<usize>,
    left_start: usize,
    right_start: usize,
}

impl PixelWindows<'_, '_> {
    /// Writes the window SADs of the shifts `FIRST..FIRST + COUNT` into `costs` (on SSE2 where
    /// it applies, else by the plain loop); `None` (nothing written) when a window leaves the
    /// images.
    fn sums<const FIRST: usize, const COUNT: usize>(&self, costs: &mut [u32; SPAN]) -> Option<()> {
        self.sums_16::<FIRST, COUNT>(costs).or_else(|| self.sums_plain::<FIRST, COUNT>(costs))
    }

    /// [`Self::sums`] by a plain loop over the window.
    fn sums_plain<const FIRST: usize, const COUNT: usize>(&self, costs: &mut [u32; SPAN]) -> Option<()> {
        let (m, shifts) = (self.m, FIRST..FIRST + COUNT);
        let mut sums = [0u32; SPAN];
        for r in self.rows.clone() {
            let l = self.left.row(r).get(self.left_start..self.left_start + m)?;
            let span = self.right.row(r).get(self.right_start..self.right_start + m + SPAN - 1)?;
            for s in shifts.clone() {
                let shifted = span.get(s..s + m)?;
                *sums.get_mut(s)? += l.iter().zip(shifted).map(|(&a, &b)| u32::from(a.abs_diff(b))).sum::<u32>();
            }
        }
        for s in shifts {
            *costs.get_mut(s)? = *sums.get(s)?;
        }
        Some(())
    }

    /// [`Self::sums`] for windows of at most 16 pixels on SSE2 (part of the x86-64 baseline):
    /// 16-byte rows masked to the window, one byte-SAD instruction per row and shift; `None`
    /// when the window is wider, a 16-byte row would leave the image (the caller then takes
    /// the plain loop) or the CPU is not x86-64.
    fn sums_16<const FIRST: usize, const COUNT: usize>(&self, costs: &mut [u32; SPAN]) -> Option<()> {
        #[cfg(target_arch = "x86_64")]
        {
            use std::arch::x86_64::*;
            const LANES: usize = 16;
            /// 16 set bytes, then 16 clear: bytes `16 - m..32 - m` keep the first `m` lanes.
            const ONES: [u8; 2 * LANES] = {
                let mut ones = [0u8; 2 * LANES];
                let mut i = 0;
                while i < LANES {
                    ones[i] = u8::MAX;
                    i += 1;
                }
                ones
            };
            let (m, left_start, right_start) = (self.m, self.left_start, self.right_start);
            if m > LANES || m == 0 || FIRST + COUNT > SPAN {
                return None;
            }
            let (first, last) = (*self.rows.start(), *self.rows.end());
            // The whole block each pointer walks over, checked once: every 16-byte row load
            // below lies inside it.
            let left_block = self
                .left
                .data
                .get(first * self.left.stride + left_start..last * self.left.stride + left_start + LANES)?;
            let right_block = self.right.data.get(
                first * self.right.stride + right_start..last * self.right.stride + right_start + LANES + SPAN - 1,
            )?;
            // The rows' own ends (the last one of a row must not read into the next row's start).
            if left_start + LANES > self.left.width as usize
                || right_start + LANES + SPAN - 1 > self.right.width as usize
            {
                return None;
            }
            let mask_bytes = ONES.get(LANES - m..2 * LANES - m)?;
            // SAFETY: SSE2 is part of the x86-64 baseline. Row j of the left window starts at
            // `j * stride` within `left_block`, and its 16 bytes end at most at the block's end
            // (the block spans from the first row's start to the last row's start + 16); the right
            // loads at `j * stride + s` (s < SPAN) end within `right_block` the same way. Loads are
            // unaligned.
            unsafe {
                let mask = _mm_loadu_si128(mask_bytes.as_ptr().cast());
                let mut acc = [_mm_setzero_si128(); COUNT];
                for j in 0..=last - first {
                    let l = left_block.as_ptr().add(j * self.left.stride);
                    let r = right_block.as_ptr().add(j * self.right.stride + FIRST);
                    let lv = _mm_and_si128(_mm_loadu_si128(l.cast()), mask);
                    for (s, a) in acc.iter_mut().enumerate() {
                        let rv = _mm_and_si128(_mm_loadu_si128(r.add(s).cast()), mask);
                        *a = _mm_add_epi64(*a, _mm_sad_epu8(lv, rv));
                    }
                }
                for (c, a) in costs.iter_mut().skip(FIRST).zip(acc) {
                    // Two 64-bit partial sums (bytes 0-7 and 8-15).
                    let low = _mm_cvtsi128_si32(a) as u32;
                    let high = _mm_cvtsi128_si32(_mm_srli_si128::<8>(a)) as u32;
                    *c = low + high;
                }
                Some(())
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            let _ = costs;
            None
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A textured row pattern (smooth, band-limited) shifted by `shift_px` in the right view.
    fn pair(width: usize, height: usize, shift_px: f32) -> (Vec<u8>, Vec<u8>) {
        let f = |x: f32, y: f32| {
            let v = 128.0 + 50.0 * (0.37 * x + 0.11 * y).sin() + 30.0 * (0.23 * x - 0.07 * y + 1.0).sin();
            v.round().clamp(0.0, 255.0) as u8
        };
        let mut l = Vec::with_capacity(width * height);
        let mut r = Vec::with_capacity(width * height);
        for y in 0..height {
            for x in 0..width {
                l.push(f(x as f32, y as f32));
                r.push(f(x as f32 + shift_px, y as f32));
            }
        }
        (l, r)
    }

    /// A `width x height` view of `data`.
    fn view(data: &[u8], width: usize, height: usize) -> GrayView<'_> {
        GrayView { data, width: width as u32, height: height as u32, stride: width }
    }

    #[test]
    fn refits_a_known_subpixel_shift_and_keeps_invalid_pixels() {
        let (w, h) = (96usize, 24usize);
        let truth = 10.3f32;
        let (l, r) = pair(w, h, truth);
        let (lv, rv) = (view(&l, w, h), view(&r, w, h));
        // Start from a rough estimate (the integer next to the truth, or one off), invalid every 7th.
        let start: Vec<f32> = (0..w * h)
            .map(|i| {
                if i % 7 == 0 {
                    f32::NAN
                } else if i % 3 == 0 {
                    11.0
                } else {
                    10.0
                }
            })
            .collect();
        let mut d = start.clone();
        refit(&lv, &rv, 9, 1, &mut d);
        let mut checked = 0;
        for (i, (&v, &s)) in d.iter().zip(&start).enumerate() {
            let (x, y) = (i % w, i / w);
            if i % 7 == 0 {
                assert!(v.is_nan(), "an invalid pixel stays invalid");
                continue;
            }
            // The five shifted windows of the start estimate lie inside both images.
            if (4..h - 4).contains(&y) && x >= 4 + s as usize + 2 && x + 4 < w {
                assert!((v - truth).abs() < 0.1, "pixel ({x}, {y}): {v} instead of {truth}");
                checked += 1;
            } else {
                // Windows leaving the image: the estimate is kept.
                assert_eq!(v, s, "border pixel ({x}, {y}) moved");
            }
        }
        assert!(checked > 1000);
    }

    #[test]
    fn the_16_lane_sums_equal_the_plain_ones() {
        let (w, h) = (80usize, 20usize);
        let (l, r) = pair(w, h, 7.6);
        let (lv, rv) = (view(&l, w, h), view(&r, w, h));
        let mut compared = 0;
        for m in [3usize, 9, 15] {
            for start in [0usize, 5, 40, 60] {
                let (mut fast, mut plain) = ([0u32; SPAN], [0u32; SPAN]);
                let rows = 2..=2 + m - 1;
                let windows =
                    PixelWindows { left: &lv, right: &rv, m, rows, left_start: start + 10, right_start: start };
                if windows.sums_16::<0, SPAN>(&mut fast).is_some() {
                    assert!(windows.sums_plain::<0, SPAN>(&mut plain).is_some());
                    assert_eq!(fast, plain, "window {m} at {start}");
                    assert!(fast.iter().all(|&c| c > 0));
                    compared += 1;
                }
            }
        }
        assert!(compared >= 9);
        // Wider windows take the plain loop.
        let wide = PixelWindows { left: &lv, right: &rv, m: 17, rows: 0..=16, left_start: 20, right_start: 0 };
        assert!(wide.sums_16::<0, SPAN>(&mut [0; SPAN]).is_none());
        // A part of the shifts writes only those.
        let (mut part, mut all) = ([0u32; SPAN], [0u32; SPAN]);
        let windows = PixelWindows { left: &lv, right: &rv, m: 9, rows: 2..=10, left_start: 30, right_start: 10 };
        if windows.sums_16::<1, 3>(&mut part).is_some() {
            assert!(windows.sums_plain::<0, SPAN>(&mut all).is_some());
            assert_eq!((part[0], part[4]), (0, 0));
            assert_eq!(part[1..4], all[1..4]);
        }
    }

    #[test]
    fn disparities_near_zero_refit_without_overflow() {
        let (w, h) = (64usize, 16usize);
        // A true disparity of -0.5 px matched at 0.3 (integer winner 0): the least intensity
        // SAD lies at -1, below the winner's integer.
        let (l, r) = pair(w, h, -0.5);
        let (lv, rv) = (view(&l, w, h), view(&r, w, h));
        let mut d = vec![0.3f32; w * h];
        refit(&lv, &rv, 9, 1, &mut d);
        let inner = d[8 * w + 32];
        assert!((inner + 0.5).abs() < 0.1, "{inner}");
        assert!(d.iter().all(|&v| (v - 0.3).abs() <= 1.0));
    }

    #[test]
    fn a_fit_never_moves_a_result_by_more_than_a_pixel() {
        let (w, h) = (64usize, 16usize);
        let (l, r) = pair(w, h, 20.0);
        let (lv, rv) = (view(&l, w, h), view(&r, w, h));
        // Far from the truth: whatever the intensities say nearby, the result stays within 1 px.
        let mut d = vec![5.0f32; w * h];
        refit(&lv, &rv, 9, 1, &mut d);
        assert!(d.iter().all(|&v| (v - 5.0).abs() <= 1.0));
    }
}
