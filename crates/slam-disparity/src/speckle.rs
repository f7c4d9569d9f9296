//! Speckle removal: small connected regions of similar disparity are invalidated.
//!
//! Regions are found on runs rather than pixels: each row is cut into runs of valid pixels whose
//! horizontal neighbours differ by at most the tolerance, runs of adjacent rows that touch through
//! a similar vertical pair are joined in a union-find, and the runs of small regions are cleared.
//! That is the same 4-connected regions a flood fill finds, in one pass over the image whose
//! union-find work is per run, not per pixel; bands of rows are searched in parallel.

use std::ops::Range;

use rayon::prelude::*;

#[cfg(target_arch = "x86_64")]
use crate::kernel::SimdPath;

/// One horizontal run of connected valid pixels: columns `x0..x1` of row `y`.
#[derive(Debug, Clone, Copy)]
struct Run {
    y: u32,
    x0: u32,
    x1: u32,
}

/// Reusable buffers of [`filter_speckles`].
#[derive(Debug, Default, Clone)]
pub struct SpeckleScratch {
    /// The runs of each band of rows, with their union-find parents (band-local indices).
    bands: Vec<BandRuns>,
    /// Union-find parent of every run of the image (roots are the lowest index).
    parent: Vec<u32>,
    /// Pixel count of every root's region.
    size: Vec<u32>,
}

/// The runs of one band of rows, joined within the band.
#[derive(Debug, Default, Clone)]
struct BandRuns {
    runs: Vec<Run>,
    parent: Vec<u32>,
    /// The current row's [`row_codes`].
    codes: Vec<u8>,
    /// Where the runs of the band's first and last rows start and end.
    first_row: Range<usize>,
    last_row: Range<usize>,
}

/// Fewest rows per band of the parallel run search.
const MIN_BAND_ROWS: usize = 32;

/// Root of run `i`, halving the path on the way.
fn find(parent: &mut [u32], mut i: u32) -> u32 {
    loop {
        let p = parent[i as usize];
        if p == i {
            return i;
        }
        let gp = parent[p as usize];
        parent[i as usize] = gp;
        i = gp;
    }
}

/// Joins the regions of runs `a` and `b` under the lower root.
fn union(parent: &mut [u32], a: u32, b: u32) {
    let (ra, rb) = (find(parent, a), find(parent, b));
    if ra != rb {
        let (lo, hi) = if ra < rb { (ra, rb) } else { (rb, ra) };
        parent[hi as usize] = lo;
    }
}

/// Per pixel of a row: bit 0 set when valid, bit 1 when it continues the run of its left
/// neighbour (both valid and within the tolerance); so 0 = invalid, 1 = starts a run, 3 = continues one.
#[inline(always)]
fn row_codes(row: &[f32], max_diff_px: f32, codes: &mut Vec<u8>) {
    codes.clear();
    codes.resize(row.len(), 0);
    let (Some(first), Some(&d0)) = (codes.first_mut(), row.first()) else { return };
    *first = u8::from(d0.is_finite());
    // Equal-length slices and bit tests only, so that the compiler vectorises the pass.
    let n = row.len();
    let (cur, prev, out) = (&row[1..n], &row[..n - 1], &mut codes[1..n]);
    let finite = |v: f32| u8::from((v.to_bits() & 0x7FFF_FFFF) < 0x7F80_0000);
    for i in 0..out.len() {
        let (d, p) = (cur[i], prev[i]);
        let close = u8::from((d - p).abs() <= max_diff_px);
        out[i] = finite(d) | ((finite(d) & finite(p) & close) << 1);
    }
}

/// The first position from `x` whose code differs from `value`, eight codes at a time.
#[inline(always)]
fn skip_codes(codes: &[u8], mut x: usize, value: u8) -> usize {
    let pattern = u64::from_le_bytes([value; 8]);
    while let Some(Ok(bytes)) = codes.get(x..x + 8).map(<[u8; 8]>::try_from) {
        let differs = u64::from_le_bytes(bytes) ^ pattern;
        if differs != 0 {
            return x + (differs.trailing_zeros() / 8) as usize;
        }
        x += 8;
    }
    while codes.get(x) == Some(&value) {
        x += 1;
    }
    x
}

/// Appends the runs of one row (its [`row_codes`]) to `runs`.
#[inline(always)]
fn row_runs(codes: &[u8], y: u32, runs: &mut Vec<Run>) {
    let mut x = skip_codes(codes, 0, 0);
    while x < codes.len() {
        // `x` starts a run (code 1: the code before it is not 3); it goes on while codes are 3.
        let end = skip_codes(codes, x + 1, 3);
        runs.push(Run { y, x0: x as u32, x1: end as u32 });
        x = skip_codes(codes, end, 0);
    }
}

/// Joins every run of `below` (row y) with the runs of `above` (row y - 1) it touches through a
/// column whose two disparities differ by at most `max_diff_px`. Run indices start at `first_*`.
#[allow(clippy::too_many_arguments)]
fn join_rows(
    above: &[Run],
    first_above: usize,
    below: &[Run],
    first_below: usize,
    row_above: &[f32],
    row_below: &[f32],
    max_diff_px: f32,
    parent: &mut [u32],
) {
    let (mut a, mut b) = (0, 0);
    while let (Some(ra), Some(rb)) = (above.get(a), below.get(b)) {
        let (lo, hi) = (ra.x0.max(rb.x0) as usize, ra.x1.min(rb.x1) as usize);
        if lo < hi {
            let (Some(up), Some(down)) = (row_above.get(lo..hi), row_below.get(lo..hi)) else {
                return;
            };
            if up.iter().zip(down).any(|(&u, &d)| (u - d).abs() <= max_diff_px) {
                union(parent, (first_above + a) as u32, (first_below + b) as u32);
            }
        }
        // The run that ends first cannot touch anything further right.
        if ra.x1 <= rb.x1 {
            a += 1;
        } else {
            b += 1;
        }
    }
}

/// [`band_runs`] compiled for AVX2, where the per-pixel passes run 8 pixels per instruction
/// (the same operations, so the same runs).
///
/// # Safety
/// AVX2 must be available.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn band_runs_avx2(band: &[f32], y0: usize, width: usize, max_diff_px: f32, out: &mut BandRuns) {
    band_runs(band, y0, width, max_diff_px, out);
}

/// Finds the runs of rows `y0..` (the rows of `band`, `width` pixels each) and joins them
/// within the band.
#[inline(always)]
fn band_runs(band: &[f32], y0: usize, width: usize, max_diff_px: f32, out: &mut BandRuns) {
    out.runs.clear();
    out.parent.clear();
    let mut prev_rows = 0..0;
    for (dy, row) in band.chunks_exact(width).enumerate() {
        let first = out.runs.len();
        row_codes(row, max_diff_px, &mut out.codes);
        row_runs(&out.codes, (y0 + dy) as u32, &mut out.runs);
        out.parent.extend(first as u32..out.runs.len() as u32);
        if dy > 0 {
            let above_row = band.get((dy - 1) * width..dy * width).unwrap_or(&[]);
            let (done, current) = out.runs.split_at(first);
            let above = done.get(prev_rows.clone()).unwrap_or(&[]);
            join_rows(above, prev_rows.start, current, first, above_row, row, max_diff_px, &mut out.parent);
        } else {
            out.first_row = first..out.runs.len();
        }
        prev_rows = first..out.runs.len();
    }
    out.last_row = prev_rows;
}

/// Invalidates (sets to NaN) every 4-connected region of at most `max_size` pixels, where neighbours belong
/// to one region when both are valid and their disparities differ by at most `max_diff_px`.
///
/// Bands of rows are searched in parallel and joined at their borders, so the result does not
/// depend on the thread count.
pub fn filter_speckles(
    disparity_px: &mut [f32],
    width: usize,
    height: usize,
    max_size: u32,
    max_diff_px: f32,
    scratch: &mut SpeckleScratch,
) {
    let n = width * height;
    if max_size == 0 || width == 0 || height == 0 || disparity_px.len() < n || n > u32::MAX as usize {
        return;
    }
    let image = &mut disparity_px[..n];
    let band_rows = height.div_ceil(rayon::current_num_threads().max(1)).max(MIN_BAND_ROWS);
    let n_bands = height.div_ceil(band_rows);
    let SpeckleScratch { bands, parent, size } = scratch;
    bands.resize_with(n_bands, BandRuns::default);
    let bands = &mut bands[..n_bands];
    #[cfg(target_arch = "x86_64")]
    let avx2 = SimdPath::Avx2.is_available();
    bands.par_iter_mut().zip(image.par_chunks(band_rows * width)).enumerate().for_each(|(b, (out, rows))| {
        #[cfg(target_arch = "x86_64")]
        if avx2 {
            // SAFETY: AVX2 is available (checked above).
            unsafe { band_runs_avx2(rows, b * band_rows, width, max_diff_px, out) };
            return;
        }
        band_runs(rows, b * band_rows, width, max_diff_px, out);
    });
    // One union-find over all runs: the bands' own joins, then the joins across band borders.
    let offsets: Vec<usize> = bands
        .iter()
        .scan(0, |start, band| {
            let o = *start;
            *start += band.runs.len();
            Some(o)
        })
        .collect();
    parent.clear();
    for (band, &o) in bands.iter().zip(&offsets) {
        parent.extend(band.parent.iter().map(|&p| p + o as u32));
    }
    for b in 1..n_bands {
        let (above, below) = (&bands[b - 1], &bands[b]);
        let y = b * band_rows;
        let row = |y: usize| image.get(y * width..(y + 1) * width).unwrap_or(&[]);
        let above_runs = above.runs.get(above.last_row.clone()).unwrap_or(&[]);
        let below_runs = below.runs.get(below.first_row.clone()).unwrap_or(&[]);
        let (first_above, first_below) = (offsets[b - 1] + above.last_row.start, offsets[b] + below.first_row.start);
        join_rows(above_runs, first_above, below_runs, first_below, row(y - 1), row(y), max_diff_px, parent);
    }
    // Every parent lies at or below its run (unions hang the higher root under the lower, path
    // halving skips to lower runs), so one pass in run order turns each parent into the root.
    for i in 0..parent.len() {
        let p = parent[i] as usize;
        parent[i] = parent[p];
    }
    size.clear();
    size.resize(parent.len(), 0);
    let all_runs = || bands.iter().flat_map(|band| band.runs.iter());
    for (run, &root) in all_runs().zip(parent.iter()) {
        size[root as usize] = size[root as usize].saturating_add(run.x1 - run.x0);
    }
    for (run, &root) in all_runs().zip(parent.iter()) {
        if size[root as usize] <= max_size {
            let o = run.y as usize * width;
            if let Some(px) = image.get_mut(o + run.x0 as usize..o + run.x1 as usize) {
                px.fill(f32::NAN);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The flood fill the run-based filter replaces: the definition, pixel by pixel.
    fn flood_fill_reference(d: &mut [f32], width: usize, height: usize, max_size: u32, max_diff_px: f32) {
        let n = width * height;
        let mut visited = vec![false; n];
        for seed in 0..n {
            if visited[seed] || !d[seed].is_finite() {
                continue;
            }
            visited[seed] = true;
            let (mut stack, mut region) = (vec![seed], Vec::new());
            while let Some(p) = stack.pop() {
                region.push(p);
                let (x, y) = (p % width, p / width);
                let mut neighbours = Vec::new();
                if x > 0 {
                    neighbours.push(p - 1);
                }
                if x + 1 < width {
                    neighbours.push(p + 1);
                }
                if y > 0 {
                    neighbours.push(p - width);
                }
                if y + 1 < height {
                    neighbours.push(p + width);
                }
                for q in neighbours {
                    if !visited[q] && d[q].is_finite() && (d[q] - d[p]).abs() <= max_diff_px {
                        visited[q] = true;
                        stack.push(q);
                    }
                }
            }
            if region.len() <= max_size as usize {
                for p in region {
                    d[p] = f32::NAN;
                }
            }
        }
    }

    #[test]
    fn run_search_builds_agree() {
        // The run search compiled for AVX2 (what `filter_speckles` runs where available) and its
        // baseline build find the same runs and the same joins.
        let mut state = 0x9E37_79B9_7F4A_7C15u64;
        let (w, h) = (97, 13);
        let d: Vec<f32> = (0..w * h)
            .map(|_| {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                if state.is_multiple_of(5) { f32::NAN } else { ((state >> 8) % 4) as f32 * 0.75 }
            })
            .collect();
        let mut baseline = BandRuns::default();
        band_runs(&d, 0, w, 1.0, &mut baseline);
        assert!(baseline.runs.len() > 100);
        #[cfg(target_arch = "x86_64")]
        if SimdPath::Avx2.is_available() {
            let runs = |out: &BandRuns| out.runs.iter().map(|r| (r.y, r.x0, r.x1)).collect::<Vec<_>>();
            let mut built = BandRuns::default();
            // SAFETY: AVX2 is available (checked above).
            unsafe { band_runs_avx2(&d, 0, w, 1.0, &mut built) };
            assert_eq!(runs(&built), runs(&baseline));
            assert_eq!(built.parent, baseline.parent);
        }
    }

    #[test]
    fn small_islands_go_large_regions_stay() {
        // 6x4: a 2-pixel island of 9.0 inside a region of 2.0; a lone 5.0 pixel.
        let mut d = vec![2.0f32; 24];
        d[7] = 9.0;
        d[8] = 9.0;
        d[22] = 5.0;
        let mut s = SpeckleScratch::default();
        filter_speckles(&mut d, 6, 4, 2, 1.0, &mut s);
        assert!(d[7].is_nan() && d[8].is_nan() && d[22].is_nan());
        assert_eq!(d.iter().filter(|v| v.is_finite()).count(), 21);
        // A tolerance that joins them keeps everything.
        let mut d2 = vec![2.0f32; 24];
        d2[7] = 2.5;
        filter_speckles(&mut d2, 6, 4, 2, 1.0, &mut s);
        assert!(d2.iter().all(|v| v.is_finite()));
    }

    #[test]
    fn runs_find_the_regions_a_flood_fill_finds() {
        // Random disparities on few levels with holes: regions of every shape, including ones that
        // join only through a later row (a U) and chains whose ends differ by more than the tolerance.
        let mut state = 0x9E37_79B9_7F4A_7C15u64;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        let mut s = SpeckleScratch::default();
        let (mut removed, mut kept) = (0, 0);
        for (w, h) in [(1, 1), (1, 9), (9, 1), (37, 23), (64, 64), (150, 20), (200, 3), (129, 7)] {
            for (levels, holes, tol, max_size) in
                [(3, 4, 0.0, 3), (6, 5, 1.0, 12), (40, 10, 2.5, 30), (2, 3, 1.0, 1000)]
            {
                let d: Vec<f32> = (0..w * h)
                    .map(|_| {
                        let r = next();
                        if r % holes == 0 { f32::NAN } else { ((r >> 8) % levels) as f32 * 0.75 }
                    })
                    .collect();
                let (mut got, mut want) = (d.clone(), d.clone());
                filter_speckles(&mut got, w, h, max_size, tol, &mut s);
                removed += d.iter().zip(&got).filter(|(a, b)| a.is_finite() && b.is_nan()).count();
                kept += got.iter().filter(|v| v.is_finite()).count();
                flood_fill_reference(&mut want, w, h, max_size, tol);
                let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(&got), bits(&want), "{w}x{h} levels {levels} tol {tol} max {max_size}");
            }
        }
        assert!(removed > 500 && kept > 500, "the cases must both remove and keep regions: {removed} / {kept}");
        // Tall images are split into bands of rows (one per thread): regions crossing the band
        // borders must come out the same for every thread count.
        let (w, h) = (40, 230);
        let d: Vec<f32> = (0..w * h)
            .map(|_| {
                let r = next();
                if r % 5 == 0 { f32::NAN } else { ((r >> 8) % 4) as f32 * 0.75 }
            })
            .collect();
        let mut want = d.clone();
        flood_fill_reference(&mut want, w, h, 12, 1.0);
        for threads in [1, 2, 5, 8] {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            let mut got = d.clone();
            pool.install(|| filter_speckles(&mut got, w, h, 12, 1.0, &mut s));
            let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&got), bits(&want), "{threads} threads");
        }
    }
}
