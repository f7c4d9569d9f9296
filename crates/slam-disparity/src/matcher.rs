//! The block matcher: prefilter, banded incremental SAD, winner-take-all, validation, refinement.

use std::ops::Range;

use rayon::prelude::*;

use crate::disparity_image::DisparityImage;
use crate::error::{Error, Result};
use crate::input::{GrayView, StereoInput};
use crate::intensity_fit;
use crate::kernel::{self, RowShape, SimdPath, WtaRow};
use crate::params::{MatcherParams, Prefilter, Subpixel};
use crate::prefilter;
use crate::speckle::{SpeckleScratch, filter_speckles};

/// Per-band scratch, reused across frames.
#[derive(Debug, Default)]
struct BandScratch {
    colsum: Vec<u16>,
    tex_colsum: Vec<u32>,
    r_add: Vec<u8>,
    r_sub: Vec<u8>,
    sums: Vec<u32>,
    sums16: Vec<u16>,
    wta: WtaRow,
    /// Per right pixel of the current row: the best validated left winner mapping onto it, as
    /// `cost << 32 | output index` (`u64::MAX` when none), so that the lowest cost and then the
    /// leftmost output wins with one `min`.
    right_key: Vec<u64>,
    /// Per output of the row: its right pixel (then, for the check, the output that won that
    /// pixel) and its key for `right_key`; built in vectorised passes, so that the scatter and
    /// the check loops do only their memory accesses.
    left_slot: Vec<u32>,
    left_key: Vec<u64>,
    /// Which outputs of the row the winner search evaluates (textured and on the output grid).
    eval: Vec<bool>,
    /// Per output of the row: whether it passed uniqueness and the left-right check.
    valid: Vec<bool>,
}

/// Where the valid output lies for one image size.
#[derive(Debug, Clone, Copy)]
struct Geometry {
    width: usize,
    height: usize,
    radius: usize,
    /// Largest disparity (lane 0).
    max_d: i32,
    /// First and one-past-last column with the full disparity range inside the right image.
    x_lo: usize,
    x_hi: usize,
    shape: RowShape,
    max_cost: u32,
}

impl Geometry {
    fn n_cols(&self) -> usize {
        self.x_hi - self.x_lo + 2 * self.radius
    }
}

/// A SAD block matcher that owns its buffers: build once, call [`Matcher::compute`] per frame.
#[derive(Debug)]
pub struct Matcher {
    params: MatcherParams,
    path: SimdPath,
    left_luma: Vec<u8>,
    right_luma: Vec<u8>,
    left_pre: Vec<u8>,
    right_pre: Vec<u8>,
    integral: Vec<u32>,
    texture: Vec<u8>,
    bands: Vec<BandScratch>,
    cost: Vec<u32>,
    right_disparity: Vec<f32>,
    speckle: SpeckleScratch,
    /// The computed grid of a strided output, for the speckle filter.
    speckle_grid: Vec<f32>,
    last_size: (u32, u32),
}

impl Matcher {
    /// A matcher with validated parameters, using the fastest kernel this CPU supports.
    pub fn new(params: MatcherParams) -> Result<Self> {
        params.validate()?;
        Ok(Self {
            params,
            path: SimdPath::detect(),
            left_luma: Vec::new(),
            right_luma: Vec::new(),
            left_pre: Vec::new(),
            right_pre: Vec::new(),
            integral: Vec::new(),
            texture: Vec::new(),
            bands: Vec::new(),
            cost: Vec::new(),
            right_disparity: Vec::new(),
            speckle: SpeckleScratch::default(),
            speckle_grid: Vec::new(),
            last_size: (0, 0),
        })
    }

    /// Forces a kernel (tests and benchmarks); paths this CPU lacks fall back to scalar at run time.
    pub fn with_path(mut self, path: SimdPath) -> Self {
        self.path = path;
        self
    }

    /// The kernel in use.
    pub fn path(&self) -> SimdPath {
        self.path
    }

    /// The parameters.
    pub fn params(&self) -> &MatcherParams {
        &self.params
    }

    /// Whether the window sums fit `u16` (then the SIMD kernels run; else the u32 scalar kernel).
    pub fn uses_u16_costs(&self) -> bool {
        let m = self.params.window_size;
        self.params.prefilter.max_pixel_difference() * m * m <= kernel::U16_MAX_COST
    }

    /// Disparity of the left image, NaN where invalid.
    pub fn compute<I: StereoInput + ?Sized>(&mut self, left: &I, right: &I) -> Result<DisparityImage> {
        let mut out = DisparityImage::new_invalid(0, 0);
        self.compute_into(left, right, &mut out)?;
        Ok(out)
    }

    /// Like [`Matcher::compute`], writing into `out` (its allocation is reused).
    pub fn compute_into<I: StereoInput + ?Sized>(
        &mut self,
        left: &I,
        right: &I,
        out: &mut DisparityImage,
    ) -> Result<()> {
        let (w, h) = (left.width(), left.height());
        if w != right.width() || h != right.height() {
            return Err(Error::SizeMismatch {
                what: "left/right images",
                left_w: w,
                left_h: h,
                right_w: right.width(),
                right_h: right.height(),
            });
        }
        if w == 0 || h == 0 {
            return Err(Error::EmptyImage { what: "left", width: w, height: h });
        }
        let geo = self.geometry(w, h)?;
        let mut left_luma = std::mem::take(&mut self.left_luma);
        let mut right_luma = std::mem::take(&mut self.right_luma);
        let result = (|| {
            let lv = left.gray_view(&mut left_luma)?;
            let rv = right.gray_view(&mut right_luma)?;
            self.run(&lv, &rv, geo, out);
            Ok(())
        })();
        self.left_luma = left_luma;
        self.right_luma = right_luma;
        result
    }

    /// Best SAD of every pixel of the last computed frame (row-major, `u32::MAX` where no match was
    /// computed): a per-pixel cost, lower is more confident. Kept only with
    /// [`MatcherParams::keep_cost`] (empty otherwise).
    pub fn last_cost(&self) -> &[u32] {
        if self.params.keep_cost { &self.cost } else { &[] }
    }

    /// Disparity of the right view from the last frame: each right pixel takes the disparity of the
    /// lowest-cost left winner that passed the texture and uniqueness tests and maps onto it (NaN where
    /// none does); this is what the left-right check compares with. Kept only with the check on and
    /// [`MatcherParams::keep_right_view`] (all NaN otherwise).
    pub fn last_right_disparity(&self) -> DisparityImage {
        let (width, height) = self.last_size;
        if !self.params.keep_right_view {
            return DisparityImage::new_invalid(width, height);
        }
        DisparityImage { width, height, data_px: self.right_disparity.clone() }
    }

    fn geometry(&self, w: u32, h: u32) -> Result<Geometry> {
        let p = &self.params;
        let m = p.window_size;
        let radius = (m / 2) as usize;
        let max_d = p.max_disparity();
        let too_wide = |what| Error::RangeTooWide {
            what,
            width: w,
            height: h,
            window_size: m,
            min_disparity: p.min_disparity,
            max_disparity: max_d,
        };
        if m > w || m > h {
            return Err(too_wide("window larger than the image"));
        }
        let x_lo = radius as i64 + i64::from(max_d.max(0));
        let x_hi = i64::from(w) - radius as i64 + i64::from(p.min_disparity.min(0));
        if x_lo >= x_hi {
            return Err(too_wide("disparity range wider than the image"));
        }
        let shape = RowShape::new(p.num_disparities as usize, radius, p.uniqueness_ratio);
        Ok(Geometry {
            width: w as usize,
            height: h as usize,
            radius,
            max_d,
            x_lo: x_lo as usize,
            x_hi: x_hi as usize,
            shape,
            max_cost: p.prefilter.max_pixel_difference() * m * m,
        })
    }

    fn run(&mut self, left: &GrayView<'_>, right: &GrayView<'_>, geo: Geometry, out: &mut DisparityImage) {
        let p = self.params;
        let (w, h) = (geo.width, geo.height);
        let (lv, rv) = match p.prefilter {
            Prefilter::None => (*left, *right),
            Prefilter::XSobel { cap } => {
                // With a texture threshold, the left response's magnitude is the texture measure.
                let texture = (p.texture_threshold > 0).then_some(&mut self.texture);
                prefilter::xsobel_clipped_with_magnitude(left, cap, &mut self.left_pre, texture);
                prefilter::xsobel_clipped(right, cap, &mut self.right_pre);
                (view(&self.left_pre, w, h), view(&self.right_pre, w, h))
            }
            Prefilter::NormalizedResponse { cap } => {
                prefilter::normalized_response(left, cap, &mut self.integral, &mut self.left_pre);
                prefilter::normalized_response(right, cap, &mut self.integral, &mut self.right_pre);
                (view(&self.left_pre, w, h), view(&self.right_pre, w, h))
            }
        };
        let texture = if p.texture_threshold > 0 {
            let cap = match p.prefilter {
                Prefilter::XSobel { cap } => cap,
                _ => 31,
            };
            if !matches!(p.prefilter, Prefilter::XSobel { .. }) {
                // (With the x-Sobel prefilter the left pass above computed it.)
                prefilter::texture_magnitude(left, cap, &mut self.texture);
            }
            Some(&self.texture[..])
        } else {
            None
        };

        out.width = w as u32;
        out.height = h as u32;
        // Sized only: the bands write every pixel (see `Band::clear_uncomputed`).
        out.data_px.resize(w * h, f32::NAN);
        self.cost.resize(w * h, u32::MAX);
        self.right_disparity.resize(w * h, f32::NAN);
        self.last_size = (w as u32, h as u32);

        let n_bands = rayon::current_num_threads().clamp(1, h);
        if self.bands.len() < n_bands {
            self.bands.resize_with(n_bands, BandScratch::default);
        }
        let band_rows = h.div_ceil(n_bands);
        let chunk = band_rows * w;
        let path = self.path;
        out.data_px
            .par_chunks_mut(chunk)
            .zip(self.cost.par_chunks_mut(chunk))
            .zip(self.right_disparity.par_chunks_mut(chunk))
            .zip(self.bands.par_iter_mut())
            .enumerate()
            .for_each(|(b, (((disp, cost), rdisp), scratch))| {
                let y0 = b * band_rows;
                let band = Band { geo, params: &p, path, left: &lv, right: &rv, texture };
                band.process(y0, y0 + disp.len() / w, scratch, disp, cost, rdisp);
            });

        if let Some(s) = p.speckle {
            let step = p.output_step.max(1) as usize;
            if step == 1 {
                filter_speckles(&mut out.data_px, w, h, s.max_size, s.max_diff_px, &mut self.speckle);
            } else {
                // Regions are found on the computed grid (its neighbours are `step` pixels apart).
                let (gw, gh) = (w.div_ceil(step), h.div_ceil(step));
                let mut grid = std::mem::take(&mut self.speckle_grid);
                grid.clear();
                grid.extend(
                    (0..gh)
                        .flat_map(|gy| (0..gw).map(move |gx| (gx, gy)))
                        .map(|(gx, gy)| out.data_px.get(gy * step * w + gx * step).copied().unwrap_or(f32::NAN)),
                );
                filter_speckles(&mut grid, gw, gh, s.max_size, s.max_diff_px, &mut self.speckle);
                for (j, &v) in grid.iter().enumerate() {
                    if let Some(d) = out.data_px.get_mut((j / gw) * step * w + (j % gw) * step) {
                        *d = v;
                    }
                }
                self.speckle_grid = grid;
            }
        }
        if p.subpixel == Subpixel::Intensity {
            intensity_fit::refit(left, right, p.window_size, p.output_step as usize, &mut out.data_px);
        }
    }
}

fn view(data: &[u8], w: usize, h: usize) -> GrayView<'_> {
    GrayView { data, width: w as u32, height: h as u32, stride: w }
}

/// One horizontal band of output rows.
struct Band<'a> {
    geo: Geometry,
    params: &'a MatcherParams,
    path: SimdPath,
    left: &'a GrayView<'a>,
    right: &'a GrayView<'a>,
    texture: Option<&'a [u8]>,
}

impl Band<'_> {
    /// Right row `y` as seen by the lanes: `out[j]` = right pixel `x_lo - radius + j - max_d`, clamped
    /// (border pixels replicated), built from slice copies.
    fn padded_right_row(&self, y: usize, out: &mut Vec<u8>) {
        let g = &self.geo;
        let row = self.right.row(y);
        let n = g.n_cols() + g.shape.dp - 1;
        let start = g.x_lo as i64 - g.radius as i64 - i64::from(g.max_d);
        out.clear();
        let (Some(&first), Some(&last)) = (row.first(), row.last()) else {
            out.resize(n, 0);
            return;
        };
        let w = row.len() as i64;
        // Columns start..start + n: replicated left border, the image, replicated right border.
        let left = (-start).clamp(0, n as i64) as usize;
        out.resize(left, first);
        let lo = start.clamp(0, w) as usize;
        let hi = (start + n as i64).clamp(0, w) as usize;
        if let Some(inside) = row.get(lo..hi.max(lo)) {
            out.extend_from_slice(inside);
        }
        out.resize(n, last);
    }

    /// Adds row `y_add` (and removes row `y_sub`) to the column sums; with `search`, then runs the
    /// winner search of the row into `s.wta` (in the same pass over the columns where the kernels can).
    fn update_rows(&self, s: &mut BandScratch, y_add: usize, y_sub: Option<usize>, search: bool) {
        let g = &self.geo;
        let c0 = g.x_lo - g.radius;
        let n = g.n_cols();
        let mut r_add = std::mem::take(&mut s.r_add);
        let mut r_sub = std::mem::take(&mut s.r_sub);
        self.padded_right_row(y_add, &mut r_add);
        let l_add = self.left.row(y_add).get(c0..c0 + n).unwrap_or(&[]);
        let sub = match y_sub {
            Some(ys) => {
                self.padded_right_row(ys, &mut r_sub);
                Some((self.left.row(ys).get(c0..c0 + n).unwrap_or(&[]), &r_sub[..]))
            }
            None => None,
        };
        if let Some(tex) = self.texture {
            let row = |y: usize| tex.get(y * g.width + c0..y * g.width + c0 + n).unwrap_or(&[]);
            for (c, &v) in s.tex_colsum.iter_mut().zip(row(y_add)) {
                *c += u32::from(v);
            }
            if let Some(ys) = y_sub {
                for (c, &v) in s.tex_colsum.iter_mut().zip(row(ys)) {
                    *c -= u32::from(v);
                }
            }
        }
        let max_pixel_difference = self.params.prefilter.max_pixel_difference();
        match (sub, search) {
            (Some(sub), true) => {
                self.row_eval(s);
                let change = kernel::RowChange { add: (l_add, &r_add), sub, max_pixel_difference };
                let (path, shape) = (self.path, g.shape);
                let (wta, sums, sums16) = (&mut s.wta, &mut s.sums, &mut s.sums16);
                kernel::update_and_row_wta(path, shape, &mut s.colsum, change, g.max_cost, sums, sums16, wta, &s.eval);
            }
            _ => {
                kernel::update_colsums(self.path, &mut s.colsum, g.shape.dp, l_add, &r_add, sub, max_pixel_difference);
                if search {
                    self.search_row(s);
                }
            }
        }
        s.r_add = r_add;
        s.r_sub = r_sub;
    }

    /// The winner search of the current column sums into `s.wta`.
    fn search_row(&self, s: &mut BandScratch) {
        let g = &self.geo;
        self.row_eval(s);
        let (wta, sums, sums16) = (&mut s.wta, &mut s.sums, &mut s.sums16);
        kernel::row_wta(self.path, g.shape, &s.colsum, g.max_cost, sums, sums16, wta, &s.eval);
    }

    fn process(
        &self,
        y0: usize,
        y1: usize,
        s: &mut BandScratch,
        disp: &mut [f32],
        cost: &mut [u32],
        rdisp: &mut [f32],
    ) {
        let g = self.geo;
        let (w, r) = (g.width, g.radius);
        let ys = y0.max(r);
        let ye = y1.min(g.height - r);
        self.clear_uncomputed(y0, ys..ye, disp, cost, rdisp);
        if ys >= ye {
            return;
        }
        let n = g.n_cols();
        s.colsum.clear();
        s.colsum.resize(n * g.shape.dp, 0);
        s.tex_colsum.clear();
        s.tex_colsum.resize(n, 0);
        s.wta.reset(g.x_hi - g.x_lo);
        s.right_key.resize(w, u64::MAX);
        for yy in ys - r..=ys + r {
            self.update_rows(s, yy, None, false);
        }
        let step = self.params.output_step.max(1) as usize;
        for y in ys..ye {
            let search = y.is_multiple_of(step);
            if y > ys {
                self.update_rows(s, y + r, Some(y - r - 1), search);
            } else if search {
                self.search_row(s);
            }
            if !search {
                continue;
            }
            let wta = std::mem::take(&mut s.wta);
            let o = (y - y0) * w;
            if let (Some(d_row), Some(c_row), Some(r_row)) =
                (disp.get_mut(o..o + w), cost.get_mut(o..o + w), rdisp.get_mut(o..o + w))
            {
                self.finish_row(s, &wta, d_row, c_row, r_row);
            }
            s.wta = wta;
        }
    }

    /// Marks every pixel of the band's rows (from `y0`) that the rows `computed` will not write:
    /// the rows outside them or off the output grid, the columns outside `x_lo..x_hi`, and the
    /// right view without the left-right check. The outputs are not pre-filled, so each pixel is
    /// written once.
    fn clear_uncomputed(
        &self,
        y0: usize,
        computed: Range<usize>,
        disp: &mut [f32],
        cost: &mut [u32],
        rdisp: &mut [f32],
    ) {
        let g = self.geo;
        let step = self.params.output_step.max(1) as usize;
        let (keep_cost, keep_right) = (self.params.keep_cost, self.params.keep_right_view);
        let right_written = self.params.lr_check_px.is_some();
        let rows = disp.chunks_mut(g.width).zip(cost.chunks_mut(g.width)).zip(rdisp.chunks_mut(g.width));
        for (y, ((d, c), rd)) in (y0..).zip(rows) {
            let row_computed = computed.contains(&y) && y.is_multiple_of(step);
            let unwritten = if row_computed { [0..g.x_lo, g.x_hi..g.width] } else { [0..g.width, 0..0] };
            for part in unwritten {
                if let (Some(d), Some(c)) = (d.get_mut(part.clone()), c.get_mut(part)) {
                    d.fill(f32::NAN);
                    if keep_cost {
                        c.fill(u32::MAX);
                    }
                }
            }
            if keep_right && !(row_computed && right_written) {
                rd.fill(f32::NAN);
            }
        }
    }

    /// Marks the outputs of the current row worth a winner search: on the output grid and, with
    /// a texture threshold, textured (the others cannot become valid).
    fn row_eval(&self, s: &mut BandScratch) {
        let g = self.geo;
        let p = self.params;
        let (m, n, step) = (2 * g.radius + 1, g.x_hi - g.x_lo, p.output_step.max(1) as usize);
        s.eval.clear();
        if self.texture.is_none() && step == 1 {
            return;
        }
        s.eval.resize(n, true);
        if self.texture.is_some() {
            // Window sums slide by the entering and the leaving column.
            let cols = &s.tex_colsum[..];
            let mut tex_sum: u32 = cols.iter().take(m).sum();
            let threshold = p.texture_threshold;
            if let Some((first, rest)) = s.eval.split_first_mut() {
                *first = tex_sum >= threshold;
                let entering = cols.get(m..).unwrap_or(&[]);
                for ((e, &add), &sub) in rest.iter_mut().zip(entering).zip(cols) {
                    // The column difference first: one addition on the running sum's chain
                    // (wrapping, as the difference may be negative; the sum itself never is).
                    tex_sum = tex_sum.wrapping_add(add.wrapping_sub(sub));
                    *e = tex_sum >= threshold;
                }
            }
        }
        if step > 1 {
            for (i, e) in s.eval.iter_mut().enumerate() {
                *e &= (g.x_lo + i).is_multiple_of(step);
            }
        }
    }

    /// Validation and refinement of one row of winners.
    fn finish_row(&self, s: &mut BandScratch, wta: &WtaRow, d_row: &mut [f32], c_row: &mut [u32], r_row: &mut [f32]) {
        let g = self.geo;
        let n = wta.len();
        let (Some(d_out), Some(c_out)) = (d_row.get_mut(g.x_lo..g.x_lo + n), c_row.get_mut(g.x_lo..g.x_lo + n)) else {
            return;
        };
        let job = FinishRow {
            geo: &g,
            params: self.params,
            wta,
            right_key: &mut s.right_key,
            left_slot: &mut s.left_slot,
            left_key: &mut s.left_key,
            valid: &mut s.valid,
            disparity: d_out,
            cost: c_out,
            right: r_row,
        };
        #[cfg(target_arch = "x86_64")]
        if self.path == SimdPath::Avx512 && SimdPath::Avx512.is_available() {
            // SAFETY: AVX-512 BW is available (checked above).
            unsafe { finish_winners_avx512(job) };
            return;
        }
        #[cfg(target_arch = "x86_64")]
        if matches!(self.path, SimdPath::Avx2 | SimdPath::Avx512) && SimdPath::Avx2.is_available() {
            // SAFETY: AVX2 is available (checked above).
            unsafe { finish_winners_avx2(job) };
            return;
        }
        finish_winners(job);
    }
}

/// One row for [`finish_winners`]: its winners, scratch, and the parts of the outputs it writes.
struct FinishRow<'a> {
    geo: &'a Geometry,
    params: &'a MatcherParams,
    wta: &'a WtaRow,
    /// Per right pixel, the best left winner mapping onto it (see `BandScratch::right_key`).
    right_key: &'a mut [u64],
    /// Per output: its right pixel and its key (see `BandScratch::left_slot`).
    left_slot: &'a mut Vec<u32>,
    left_key: &'a mut Vec<u64>,
    /// Per output, whether it passed uniqueness and the left-right check.
    valid: &'a mut Vec<bool>,
    /// Left disparities of the searched columns `x_lo..x_hi`.
    disparity: &'a mut [f32],
    /// Their costs.
    cost: &'a mut [u32],
    /// The whole right-view row.
    right: &'a mut [f32],
}

/// [`finish_winners`] compiled for AVX-512 BW, 16 outputs per instruction (same bits).
///
/// # Safety
/// AVX-512 BW must be available.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512bw")]
unsafe fn finish_winners_avx512(job: FinishRow<'_>) {
    finish_winners(job);
}

/// [`finish_winners`] compiled for AVX2, where its loops run 8 outputs per instruction
/// (the same operations, so the same bits as the baseline build).
///
/// # Safety
/// AVX2 must be available.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn finish_winners_avx2(job: FinishRow<'_>) {
    finish_winners(job);
}

/// Validation (left-right check) and refinement of one row of winners, without branches on the
/// data: validity changes from pixel to pixel, so the loops select rather than branch on it.
#[inline(always)]
fn finish_winners(job: FinishRow<'_>) {
    let FinishRow {
        geo: g,
        params: p,
        wta,
        right_key,
        left_slot,
        left_key,
        valid,
        disparity: d_out,
        cost: c_out,
        right: r_row,
    } = job;
    if p.keep_cost {
        for (c, &v) in c_out.iter_mut().zip(&wta.cost) {
            *c = v;
        }
    }
    // Output i is pixel x = x_lo + i; lane k is disparity d = max_d - k, so its right pixel is
    // x - d = right_base + i + k (never negative: x_lo >= radius + max(max_d, 0)).
    let right_base = (g.x_lo as i64 - i64::from(g.max_d)).max(0) as usize;
    if p.lr_check_px.is_some() {
        // Pass 1: uniqueness survivors compete for their right pixel (untextured windows were
        // never evaluated: `unique` is false there), lowest cost then leftmost output first.
        right_key.fill(u64::MAX);
        left_slot.clear();
        left_slot.extend(wta.k.iter().enumerate().map(|(i, &k)| (right_base + i + usize::from(k)) as u32));
        left_key.clear();
        left_key.extend(
            wta.cost
                .iter()
                .zip(&wta.unique)
                .enumerate()
                .map(|(i, (&cost, &unique))| (u64::from(cost) << 32) | i as u64 | u64::from(!unique).wrapping_neg()),
        );
        for (&slot, &key) in left_slot.iter().zip(left_key.iter()) {
            if let Some(slot) = right_key.get_mut(slot as usize) {
                *slot = (*slot).min(key);
            }
        }
        // The winner j of right pixel xr has lane xr - right_base - j.
        if p.keep_right_view {
            for (xr, (rv, &key)) in r_row.iter_mut().zip(right_key.iter()).enumerate() {
                // In i32 (image widths are far below 2^31), which converts to f32 in one instruction.
                let lane = xr as i32 - right_base as i32 - key as u32 as i32;
                let d = (g.max_d - lane) as f32;
                *rv = select_f32(key != u64::MAX, d, f32::NAN);
            }
        }
    }
    // Pass 2: left-right consistency. A left winner i and the right winner j of its right pixel
    // differ in disparity by exactly j - i.
    valid.clear();
    match p.lr_check_px {
        Some(tolerance) => {
            // Whole pixels apart: |j - i| <= tolerance is |j - i| <= floor(tolerance), in integers
            // (never true for a negative or NaN tolerance).
            let tolerance = if tolerance >= 0.0 { tolerance.min(1e9) as i32 } else { -1 };
            // The winner of each output's right pixel, in place of the pixel (u32::MAX: none, as
            // u64::MAX has all ones below bit 32); then the check, vectorised.
            for slot in left_slot.iter_mut() {
                *slot = right_key.get(*slot as usize).map_or(u32::MAX, |&key| key as u32);
            }
            valid.extend(left_slot.iter().enumerate().zip(&wta.unique).map(|((i, &j), &unique)| {
                let j = j as i32;
                unique & (j != -1) & ((i as i32 - j).abs() <= tolerance)
            }));
        }
        None => valid.extend_from_slice(&wta.unique),
    }
    // Then the refinement, selected rather than branched on validity. (Two loops: one loop
    // doing both measured 10-15 % slower on the whole frame.)
    let (max_d, valid) = (g.max_d, &valid[..]);
    match p.subpixel {
        Subpixel::None => refine(max_d, wta, valid, d_out, |_, _, _| 0.0),
        Subpixel::Parabola => {
            refine(max_d, wta, valid, d_out, |cp, cm, c| subpixel_offset(Subpixel::Parabola, cp, cm, c))
        }
        // (The intensity refit starts from the equiangular fit of the prefiltered costs.)
        Subpixel::Equiangular | Subpixel::Intensity => {
            refine(max_d, wta, valid, d_out, |cp, cm, c| subpixel_offset(Subpixel::Equiangular, cp, cm, c))
        }
    }
}

/// Disparity with the subpixel `offset` where `valid`, NaN elsewhere (one mode per loop, so that
/// each loop vectorises).
#[inline(always)]
fn refine(max_d: i32, wta: &WtaRow, valid: &[bool], d_out: &mut [f32], offset: impl Fn(u32, u32, u32) -> f32) {
    let winners = wta.k.iter().zip(&wta.cost).zip(&wta.cost_prev_lane).zip(&wta.cost_next_lane);
    for ((((&k, &c), &c_plus), &c_minus), (&ok, d_px)) in winners.zip(valid.iter().zip(d_out.iter_mut())) {
        let d = (max_d - i32::from(k)) as f32 + offset(c_plus, c_minus, c);
        *d_px = select_f32(ok, d, f32::NAN);
    }
}

/// Subpixel offset of a winner of cost `c0` from its neighbours' costs (`c_plus`: disparity + 1,
/// `c_minus`: disparity - 1; `u32::MAX` outside the range), in [-0.5, 0.5] (positive = larger disparity).
#[inline(always)]
pub(crate) fn subpixel_offset(mode: Subpixel, c_plus: u32, c_minus: u32, c0: u32) -> f32 {
    // Computed for every output and selected afterwards, so that the row loop has no
    // data-dependent branches. Through i32, which converts in one instruction: exact for every
    // cost (< 2^24); the u32::MAX marker turns into -1 but its result is discarded below.
    let (cp, cm, c) = (c_plus as i32 as f32, c_minus as i32 as f32, c0 as i32 as f32);
    let (num, den) = match mode {
        Subpixel::None => return 0.0,
        Subpixel::Parabola => (cm - cp, cm + cp - 2.0 * c),
        Subpixel::Equiangular | Subpixel::Intensity => (cm - cp, (cm - c).max(cp - c)),
    };
    let delta = (num / (2.0 * den)).clamp(-0.5, 0.5);
    let inside = (c_plus != u32::MAX) & (c_minus != u32::MAX) & (den > 0.0);
    select_f32(inside, delta, 0.0)
}

/// `if cond { a } else { b }` as bit operations: the compiler keeps a plain `if` on per-pixel data
/// as a branch, which mispredicts whenever validity changes from pixel to pixel.
#[inline(always)]
fn select_f32(cond: bool, a: f32, b: f32) -> f32 {
    let mask = u32::from(cond).wrapping_neg();
    f32::from_bits((a.to_bits() & mask) | (b.to_bits() & !mask))
}
