//! The SAD cost kernels: column-sum update and sliding-window winner-take-all along one row.
//!
//! Costs are laid out per column `x` as `dp` lanes (`dp` = disparities rounded up to 16), lane `k`
//! holding disparity `max_disparity - k`, so that the right-image pixels of one column are contiguous.
//! Every path (scalar, SSE2, AVX2, AVX-512, NEON) returns bit-identical [`WtaRow`]s; the scalar path
//! is the reference the tests compare the others with.

#[cfg(target_arch = "x86_64")]
mod avx512;
#[cfg(target_arch = "aarch64")]
mod neon;
mod scalar;
#[cfg(target_arch = "x86_64")]
mod x86;

/// Lanes per SIMD group: the disparity count is padded to a multiple of this.
pub const LANES: usize = 16;

/// The instruction set that computes the costs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SimdPath {
    /// Portable Rust (u32 window sums), the reference.
    Scalar,
    /// x86-64 SSE2 (u16 sums).
    Sse2,
    /// x86-64 AVX2 (u16 sums).
    Avx2,
    /// x86-64 AVX-512 BW (u16 sums, 32 lanes per vector) when the padded disparity count is a
    /// multiple of 32; the AVX2 kernels otherwise.
    Avx512,
    /// aarch64 NEON (u16 sums).
    Neon,
}

impl SimdPath {
    /// The fastest path this CPU supports.
    pub fn detect() -> Self {
        #[cfg(target_arch = "x86_64")]
        {
            if Self::Avx512.is_available() {
                return Self::Avx512;
            }
            if std::arch::is_x86_feature_detected!("avx2") {
                return Self::Avx2;
            }
            if std::arch::is_x86_feature_detected!("sse2") {
                return Self::Sse2;
            }
        }
        #[cfg(target_arch = "aarch64")]
        {
            if std::arch::is_aarch64_feature_detected!("neon") {
                return Self::Neon;
            }
        }
        Self::Scalar
    }

    /// Whether this CPU can run the path.
    pub fn is_available(self) -> bool {
        match self {
            Self::Scalar => true,
            #[cfg(target_arch = "x86_64")]
            Self::Sse2 => std::arch::is_x86_feature_detected!("sse2"),
            #[cfg(target_arch = "x86_64")]
            Self::Avx2 => std::arch::is_x86_feature_detected!("avx2"),
            #[cfg(target_arch = "x86_64")]
            Self::Avx512 => {
                std::arch::is_x86_feature_detected!("avx512f")
                    && std::arch::is_x86_feature_detected!("avx512bw")
                    && std::arch::is_x86_feature_detected!("avx2")
            }
            #[cfg(target_arch = "aarch64")]
            Self::Neon => std::arch::is_aarch64_feature_detected!("neon"),
            #[allow(unreachable_patterns)]
            _ => false,
        }
    }

    /// Every path this CPU can run, scalar first.
    pub fn available() -> Vec<Self> {
        [Self::Scalar, Self::Sse2, Self::Avx2, Self::Avx512, Self::Neon]
            .into_iter()
            .filter(|p| p.is_available())
            .collect()
    }
}

/// The winner of one column and what validation and refinement need from its cost curve.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct WtaResult {
    /// Winning lane (disparity = max_disparity - k): the lowest lane among equal minimal costs.
    pub k: u16,
    /// Whether no lane further than 1 from `k` costs below the uniqueness threshold.
    pub unique: bool,
    /// SAD of the winner.
    pub cost: u32,
    /// SAD of lane `k - 1` (disparity + 1); `u32::MAX` when outside the range.
    pub cost_prev_lane: u32,
    /// SAD of lane `k + 1` (disparity - 1); `u32::MAX` when outside the range.
    pub cost_next_lane: u32,
}

impl WtaResult {
    /// The result of an output the row does not evaluate (see [`row_wta`]'s `eval`): never valid.
    pub const SKIPPED: Self =
        Self { k: 0, unique: false, cost: u32::MAX, cost_prev_lane: u32::MAX, cost_next_lane: u32::MAX };
}

/// The winners of one row, one array per [`WtaResult`] field: the row finishing (left-right check,
/// refinement) then runs over plain arrays, which vectorises.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct WtaRow {
    /// Winning lanes.
    pub k: Vec<u16>,
    /// Uniqueness verdicts.
    pub unique: Vec<bool>,
    /// Winner costs.
    pub cost: Vec<u32>,
    /// Costs of lane `k - 1`.
    pub cost_prev_lane: Vec<u32>,
    /// Costs of lane `k + 1`.
    pub cost_next_lane: Vec<u32>,
}

impl WtaRow {
    /// `n` outputs, all [`WtaResult::SKIPPED`] (the allocation is reused).
    pub fn reset(&mut self, n: usize) {
        let r = WtaResult::SKIPPED;
        self.k.clear();
        self.k.resize(n, r.k);
        self.unique.clear();
        self.unique.resize(n, r.unique);
        self.cost.clear();
        self.cost.resize(n, r.cost);
        self.cost_prev_lane.clear();
        self.cost_prev_lane.resize(n, r.cost_prev_lane);
        self.cost_next_lane.clear();
        self.cost_next_lane.resize(n, r.cost_next_lane);
    }

    /// Number of outputs (the shortest field, should they differ).
    pub fn len(&self) -> usize {
        self.k
            .len()
            .min(self.unique.len())
            .min(self.cost.len())
            .min(self.cost_prev_lane.len())
            .min(self.cost_next_lane.len())
    }

    /// Whether the row holds no output.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Sets the winning lane, uniqueness and cost of output `i`, not its neighbours' costs (ignored
    /// beyond the row).
    #[inline(always)]
    pub fn set_winner(&mut self, i: usize, k: u16, unique: bool, cost: u32) {
        if let (Some(kk), Some(u), Some(c)) = (self.k.get_mut(i), self.unique.get_mut(i), self.cost.get_mut(i)) {
            (*kk, *u, *c) = (k, unique, cost);
        }
    }

    /// Sets the neighbour costs of output `i` (ignored beyond the row).
    #[inline(always)]
    pub fn set_neighbours(&mut self, i: usize, cost_prev_lane: u32, cost_next_lane: u32) {
        if let (Some(p), Some(n)) = (self.cost_prev_lane.get_mut(i), self.cost_next_lane.get_mut(i)) {
            (*p, *n) = (cost_prev_lane, cost_next_lane);
        }
    }

    /// Stores output `i` (ignored beyond [`Self::len`]).
    #[inline(always)]
    pub fn set(&mut self, i: usize, r: WtaResult) {
        if let (Some(k), Some(u), Some(c), Some(p), Some(n)) = (
            self.k.get_mut(i),
            self.unique.get_mut(i),
            self.cost.get_mut(i),
            self.cost_prev_lane.get_mut(i),
            self.cost_next_lane.get_mut(i),
        ) {
            (*k, *u, *c, *p, *n) = (r.k, r.unique, r.cost, r.cost_prev_lane, r.cost_next_lane);
        }
    }
}

/// Geometry shared by the kernels of one row.
#[derive(Debug, Clone, Copy)]
pub struct RowShape {
    /// Padded lane count (multiple of [`LANES`]).
    pub dp: usize,
    /// Real disparity count (<= dp).
    pub d_count: usize,
    /// Window radius in pixels.
    pub radius: usize,
    /// Uniqueness ratio in percent (0 disables).
    pub uniqueness_ratio: u32,
    /// `ceil(2^32 / (100 - uniqueness_ratio))`, precomputed by [`RowShape::new`] (0 when disabled).
    pub uniqueness_magic: u64,
}

impl RowShape {
    /// Shape of `d_count` disparities (padded to [`LANES`]) and a window of `radius`.
    pub fn new(d_count: usize, radius: usize, uniqueness_ratio: u32) -> Self {
        let ratio = uniqueness_ratio.min(99);
        let uniqueness_magic = if ratio == 0 { 0 } else { (1u64 << 32).div_ceil(u64::from(100 - ratio)) };
        Self { dp: d_count.div_ceil(LANES) * LANES, d_count, radius, uniqueness_ratio: ratio, uniqueness_magic }
    }

    /// [`uniqueness_threshold`] without a division: exact for `best * 100 < 2^25` (every cost a 31x31 window
    /// of 8-bit differences can reach), falling back to the division above that.
    #[inline(always)]
    pub fn uniqueness_threshold(&self, best: u32) -> Option<u32> {
        if self.uniqueness_magic == 0 || best == 0 {
            return None;
        }
        let x = u64::from(best) * 100 - 1;
        if x >= 1 << 25 {
            return uniqueness_threshold(best, self.uniqueness_ratio);
        }
        // floor(x / den) = (x * ceil(2^32 / den)) >> 32 for x < 2^25 and den <= 2^7.
        Some(((x * self.uniqueness_magic) >> 32) as u32)
    }
}

impl RowShape {
    /// Whether a winner of cost `best` is unique when the cheapest lane further than 1 from it costs
    /// `runner_up` (`u32::MAX` when there is none): what [`RowShape::uniqueness_threshold`] decides,
    /// as one comparison, `runner_up * (100 - ratio) >= best * 100`.
    #[inline(always)]
    pub fn is_unique(&self, best: u32, runner_up: u32) -> bool {
        self.uniqueness_ratio == 0
            || runner_up == u32::MAX
            || u64::from(runner_up) * u64::from(100 - self.uniqueness_ratio) >= u64::from(best) * 100
    }
}

/// Largest cost any `u16` path may produce: 0xFFFF is reserved for padding lanes.
pub const U16_MAX_COST: u32 = 0xFFFE;

/// Uniqueness threshold: lanes with cost <= this (other than the winner and its neighbours) make the
/// match ambiguous. `None` when nothing can be below it.
pub fn uniqueness_threshold(best: u32, ratio: u32) -> Option<u32> {
    if ratio == 0 || best == 0 {
        return None;
    }
    // cost * (100 - ratio) < best * 100  <=>  cost <= ceil(best * 100 / (100 - ratio)) - 1
    let den = u64::from(100 - ratio);
    let t = (u64::from(best) * 100).div_ceil(den) - 1;
    Some(t.min(u64::from(u32::MAX)) as u32)
}

/// Adds `|l_add[i] - r_add[i + k]|` (minus `|l_sub[i] - r_sub[i + k]|`) to `colsum[i * dp + k]` for every column
/// `i` of `l_add` and lane `k < dp`. `max_pixel_difference` bounds every `|l - r|` of the rows (255
/// for raw images; at most 127 lets the x86 kernels subtract the two rows' differences as bytes).
pub fn update_colsums(
    path: SimdPath,
    colsum: &mut [u16],
    dp: usize,
    l_add: &[u8],
    r_add: &[u8],
    sub: Option<(&[u8], &[u8])>,
    max_pixel_difference: u32,
) {
    // Only the x86 kernels have a byte path.
    #[cfg(not(target_arch = "x86_64"))]
    let _ = max_pixel_difference;
    let n = l_add.len();
    let shapes_ok = dp.is_multiple_of(LANES)
        && colsum.len() >= n * dp
        && r_add.len() + 1 >= n + dp
        && sub.is_none_or(|(l, r)| l.len() >= n && r.len() + 1 >= n + dp);
    if !shapes_ok || n == 0 {
        scalar::update_colsums(colsum, dp, l_add, r_add, sub);
        return;
    }
    #[cfg(target_arch = "x86_64")]
    if let (Some(sub), true) = (sub, max_pixel_difference <= 127) {
        match path {
            SimdPath::Avx512 if path.is_available() && dp.is_multiple_of(avx512::WIDE) => {
                // SAFETY: AVX-512 BW is available (checked above), dp is a multiple of 32, the slice
                // lengths were checked in `shapes_ok` and the differences are bounded by 127.
                unsafe { avx512::update_colsums_small_avx512(colsum, dp, (l_add, r_add), sub) };
                return;
            }
            SimdPath::Avx2 | SimdPath::Avx512 if SimdPath::Avx2.is_available() => {
                // SAFETY: AVX2 is available (checked above), the slice lengths were checked in
                // `shapes_ok` and the differences are bounded by 127.
                unsafe { x86::update_colsums_small_avx2(colsum, dp, (l_add, r_add), sub) };
                return;
            }
            _ => {}
        }
    }
    match path {
        #[cfg(target_arch = "x86_64")]
        SimdPath::Avx512 if path.is_available() && dp.is_multiple_of(avx512::WIDE) => {
            // SAFETY: AVX-512 BW is available (checked above), dp is a multiple of 32 and the slice
            // lengths were checked in `shapes_ok`.
            unsafe { avx512::update_colsums_avx512(colsum, dp, l_add, r_add, sub) }
        }
        #[cfg(target_arch = "x86_64")]
        SimdPath::Avx2 | SimdPath::Avx512 if SimdPath::Avx2.is_available() => {
            // SAFETY: AVX2 is available (checked above) and the slice lengths were checked in `shapes_ok`.
            unsafe { x86::update_colsums_avx2(colsum, dp, l_add, r_add, sub) }
        }
        #[cfg(target_arch = "x86_64")]
        SimdPath::Sse2 if path.is_available() => {
            // SAFETY: SSE2 is available (checked above) and the slice lengths were checked in `shapes_ok`.
            unsafe { x86::update_colsums_sse2(colsum, dp, l_add, r_add, sub) }
        }
        #[cfg(target_arch = "aarch64")]
        SimdPath::Neon if path.is_available() => {
            // SAFETY: NEON is available (checked above) and the slice lengths were checked in `shapes_ok`.
            unsafe { neon::update_colsums_neon(colsum, dp, l_add, r_add, sub) }
        }
        _ => scalar::update_colsums(colsum, dp, l_add, r_add, sub),
    }
}

/// Slides the window along the row: output `i` sums columns `i ..= i + 2 radius` of `colsum`, then picks
/// the winner. `sums` is scratch of `dp` lanes; `max_cost` is the largest cost the window can reach,
/// which decides whether the `u16` SIMD paths may run. Outputs with `eval[i] == false` (an
/// untextured window, a pixel off the output grid) only slide the window and get
/// [`WtaResult::SKIPPED`]; an empty `eval` evaluates every output.
#[allow(clippy::too_many_arguments)]
pub fn row_wta(
    path: SimdPath,
    shape: RowShape,
    colsum: &[u16],
    max_cost: u32,
    sums: &mut Vec<u32>,
    sums16: &mut Vec<u16>,
    out: &mut WtaRow,
    eval: &[bool],
) {
    let n = out.len();
    let ok = shape.dp.is_multiple_of(LANES)
        && shape.d_count >= 1
        && shape.d_count <= shape.dp
        && colsum.len() >= (n + 2 * shape.radius) * shape.dp;
    if !ok || n == 0 {
        if colsum.len() >= (n + 2 * shape.radius) * shape.dp && shape.d_count <= shape.dp {
            scalar::row_wta(shape, colsum, sums, out, eval);
        }
        return;
    }
    let simd_ok = max_cost <= U16_MAX_COST;
    // The window sums (beyond the register paths) and the near-lane window (see `x86::near_window`).
    sums16.clear();
    sums16.resize(3 * shape.dp, 0);
    match path {
        #[cfg(target_arch = "x86_64")]
        SimdPath::Avx512 if simd_ok && path.is_available() && shape.dp.is_multiple_of(avx512::WIDE) => {
            // SAFETY: AVX-512 BW is available, dp is a multiple of 32, lengths were checked in `ok`,
            // sums16 has 3 dp lanes.
            unsafe { avx512::row_wta_avx512(shape, x86::RowFeed::stored(colsum, shape.dp), sums16, out, eval) }
        }
        #[cfg(target_arch = "x86_64")]
        SimdPath::Avx2 | SimdPath::Avx512 if simd_ok && SimdPath::Avx2.is_available() => {
            // SAFETY: AVX2 is available, lengths were checked in `ok`, sums16 has 3 dp lanes.
            unsafe { x86::row_wta_avx2(shape, x86::RowFeed::stored(colsum, shape.dp), sums16, out, eval) }
        }
        #[cfg(target_arch = "x86_64")]
        SimdPath::Sse2 if simd_ok && path.is_available() => {
            // SAFETY: SSE2 is available, lengths were checked in `ok`, sums16 has dp lanes.
            unsafe { x86::row_wta_sse2(shape, colsum, sums16, out, eval) }
        }
        #[cfg(target_arch = "aarch64")]
        SimdPath::Neon if simd_ok && path.is_available() => {
            // SAFETY: NEON is available, lengths were checked in `ok`, sums16 has dp lanes.
            unsafe { neon::row_wta_neon(shape, colsum, sums16, out, eval) }
        }
        _ => scalar::row_wta(shape, colsum, sums, out, eval),
    }
}

/// Rows of one column-sum update: the left row and the padded right row entering the window,
/// and the two leaving it (see [`update_colsums`]).
#[derive(Debug, Clone, Copy)]
pub struct RowChange<'a> {
    /// Left and padded right row added.
    pub add: (&'a [u8], &'a [u8]),
    /// Left and padded right row removed.
    pub sub: (&'a [u8], &'a [u8]),
    /// Bound of every `|l - r|` of the four rows.
    pub max_pixel_difference: u32,
}

/// [`update_colsums`] with `change`, then [`row_wta`] on the new sums; the AVX2 and AVX-512 paths
/// do both in one pass over the columns (same results).
#[allow(clippy::too_many_arguments)]
pub fn update_and_row_wta(
    path: SimdPath,
    shape: RowShape,
    colsum: &mut [u16],
    change: RowChange<'_>,
    max_cost: u32,
    sums: &mut Vec<u32>,
    sums16: &mut Vec<u16>,
    out: &mut WtaRow,
    eval: &[bool],
) {
    #[cfg(target_arch = "x86_64")]
    {
        let n = out.len() + 2 * shape.radius;
        let rows_ok = |(l, r): (&[u8], &[u8])| l.len() >= n && r.len() + 1 >= n + shape.dp;
        let fused = max_cost <= U16_MAX_COST
            && !out.is_empty()
            && shape.dp.is_multiple_of(LANES)
            && shape.d_count >= 1
            && shape.d_count <= shape.dp
            && colsum.len() >= n * shape.dp
            && rows_ok(change.add)
            && rows_ok(change.sub);
        if fused {
            sums16.clear();
            sums16.resize(3 * shape.dp, 0);
            match path {
                SimdPath::Avx512 if path.is_available() && shape.dp.is_multiple_of(avx512::WIDE) => {
                    // SAFETY: AVX-512 BW is available, dp is a multiple of 32, every length was
                    // checked above, sums16 has 3 dp lanes and the differences are bounded by
                    // `change.max_pixel_difference`.
                    unsafe {
                        avx512::row_wta_avx512(
                            shape,
                            x86::RowFeed::updated(colsum, shape.dp, change),
                            sums16,
                            out,
                            eval,
                        )
                    };
                    return;
                }
                SimdPath::Avx2 | SimdPath::Avx512 if SimdPath::Avx2.is_available() => {
                    // SAFETY: AVX2 is available, every length was checked above, sums16 has 3 dp
                    // lanes and the differences are bounded by `change.max_pixel_difference`.
                    unsafe {
                        x86::row_wta_avx2(shape, x86::RowFeed::updated(colsum, shape.dp, change), sums16, out, eval)
                    };
                    return;
                }
                _ => {}
            }
        }
    }
    let (l_add, r_add) = change.add;
    update_colsums(path, colsum, shape.dp, l_add, r_add, Some(change.sub), change.max_pixel_difference);
    row_wta(path, shape, colsum, max_cost, sums, sums16, out, eval);
}

/// Whether output `i` is evaluated under `eval` (see [`row_wta`]).
#[inline(always)]
pub(crate) fn evaluates(eval: &[bool], i: usize) -> bool {
    eval.get(i).copied().unwrap_or(true)
}

/// Fills the fields after the winner from a lane's `u16` costs (shared by the SIMD paths).
#[allow(dead_code)]
pub(crate) fn finish_u16(shape: RowShape, costs: &[u16], k: usize) -> WtaResult {
    let best = u32::from(costs.get(k).copied().unwrap_or(u16::MAX));
    let lane = |j: Option<usize>| match j {
        Some(j) if j < shape.d_count => u32::from(costs.get(j).copied().unwrap_or(u16::MAX)),
        _ => u32::MAX,
    };
    WtaResult {
        k: k as u16,
        unique: true,
        cost: best,
        cost_prev_lane: lane(k.checked_sub(1)),
        cost_next_lane: lane(Some(k + 1)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Deterministic bytes in `0..=max`.
    fn bytes(n: usize, max: u8, seed: u64) -> Vec<u8> {
        let mut state = seed | 1;
        (0..n)
            .map(|_| {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                (state % (u64::from(max) + 1)) as u8
            })
            .collect()
    }

    #[test]
    fn fused_update_and_search_equal_the_two_steps_on_every_path() {
        // Raw (differences up to 255, widened) and prefiltered (up to 62, byte deltas); one,
        // two, three, four and five 16-lane groups (odd and even pairs of the byte path; one and two
        // 32-lane groups on AVX-512, where uniqueness is decided on lane masks).
        for (max_value, radius) in [(255u8, 2usize), (62, 4)] {
            for d_count in [9usize, 32, 48, 64, 80] {
                let shape = RowShape::new(d_count, radius, 15);
                let outputs = 37;
                let n = outputs + 2 * radius;
                let rows: Vec<(Vec<u8>, Vec<u8>)> = (0..2 * radius + 2)
                    .map(|y| (bytes(n, max_value, 7 + y as u64), bytes(n + shape.dp, max_value, 101 + y as u64)))
                    .collect();
                let max_cost = u32::from(max_value) * (2 * radius as u32 + 1).pow(2);
                let mut start = vec![0u16; n * shape.dp];
                for (l, r) in rows.iter().take(2 * radius + 1) {
                    update_colsums(SimdPath::Scalar, &mut start, shape.dp, l, r, None, u32::from(max_value));
                }
                let (last, first) = (&rows[2 * radius + 1], &rows[0]);
                let change = RowChange {
                    add: (&last.0, &last.1),
                    sub: (&first.0, &first.1),
                    max_pixel_difference: u32::from(max_value),
                };
                let eval: Vec<bool> = (0..outputs).map(|i| i % 7 != 3).collect();
                for path in SimdPath::available() {
                    let (mut sums, mut sums16) = (Vec::new(), Vec::new());
                    let mut two_steps = start.clone();
                    let mut want = WtaRow::default();
                    want.reset(outputs);
                    update_colsums(path, &mut two_steps, shape.dp, change.add.0, change.add.1, Some(change.sub), 255);
                    row_wta(path, shape, &two_steps, max_cost, &mut sums, &mut sums16, &mut want, &eval);
                    let mut fused = start.clone();
                    let mut got = WtaRow::default();
                    got.reset(outputs);
                    update_and_row_wta(
                        path,
                        shape,
                        &mut fused,
                        change,
                        max_cost,
                        &mut sums,
                        &mut sums16,
                        &mut got,
                        &eval,
                    );
                    assert_eq!(fused, two_steps, "{path:?} sums, {d_count} disparities, values <= {max_value}");
                    assert_eq!(got, want, "{path:?} winners, {d_count} disparities, values <= {max_value}");
                }
            }
        }
    }

    #[test]
    fn rows_of_any_length_match_scalar_on_every_path() {
        // The SIMD winner searches read each winner's neighbours a few outputs after it: rows
        // shorter and longer than that delay, with skipped outputs, must give the scalar winners,
        // neighbour costs included; 300 disparities take the paths without the copy.
        let radius = 2;
        for d_count in [9usize, 64, 80, 300] {
            let shape = RowShape::new(d_count, radius, 15);
            for outputs in (1..=12).chain([37]) {
                let n = outputs + 2 * radius;
                let mut colsum = vec![0u16; n * shape.dp];
                for y in 0..2 * radius + 1 {
                    let (l, r) = (bytes(n, 255, 3 + y as u64), bytes(n + shape.dp, 255, 59 + y as u64));
                    update_colsums(SimdPath::Scalar, &mut colsum, shape.dp, &l, &r, None, 255);
                }
                let max_cost = 255 * (2 * radius as u32 + 1).pow(2);
                for eval in [Vec::new(), (0..outputs).map(|i| i % 3 != 1).collect::<Vec<bool>>()] {
                    let (mut sums, mut sums16) = (Vec::new(), Vec::new());
                    let mut want = WtaRow::default();
                    want.reset(outputs);
                    row_wta(SimdPath::Scalar, shape, &colsum, max_cost, &mut sums, &mut sums16, &mut want, &eval);
                    for path in SimdPath::available() {
                        let mut got = WtaRow::default();
                        got.reset(outputs);
                        row_wta(path, shape, &colsum, max_cost, &mut sums, &mut sums16, &mut got, &eval);
                        assert_eq!(got, want, "{path:?}, {d_count} disparities, {outputs} outputs");
                    }
                }
            }
        }
    }

    #[test]
    fn uniqueness_threshold_matches_its_definition() {
        // ratio 15: cost * 85 < best * 100.
        for best in [1u32, 7, 100, 1000, 40000] {
            let t = uniqueness_threshold(best, 15).unwrap();
            assert!(u64::from(t) * 85 < u64::from(best) * 100);
            assert!(u64::from(t + 1) * 85 >= u64::from(best) * 100);
        }
        assert_eq!(uniqueness_threshold(0, 15), None);
        assert_eq!(uniqueness_threshold(10, 0), None);
    }

    #[test]
    fn one_comparison_uniqueness_is_the_threshold_test() {
        for ratio in [0u32, 1, 5, 15, 50, 99] {
            let shape = RowShape::new(64, 4, ratio);
            for best in [0u32, 1, 2, 7, 100, 1000, 5022, 65_534, 245_055] {
                for runner_up in (best..best + 300).chain([best * 2, 65_534, 245_055, u32::MAX]) {
                    let want = match uniqueness_threshold(best, ratio) {
                        None => true,
                        Some(t) => runner_up == u32::MAX || runner_up > t,
                    };
                    assert_eq!(
                        shape.is_unique(best, runner_up),
                        want,
                        "ratio {ratio} best {best} runner-up {runner_up}"
                    );
                }
            }
        }
    }

    #[test]
    fn division_free_threshold_is_exact() {
        for ratio in [0u32, 1, 5, 15, 33, 50, 77, 99] {
            let shape = RowShape::new(64, 4, ratio);
            for best in (0..300_000u32).step_by(7).chain([1, 2, 3, 335_544, 335_545, 1 << 30]) {
                assert_eq!(
                    shape.uniqueness_threshold(best),
                    uniqueness_threshold(best, ratio),
                    "ratio {ratio} best {best}"
                );
            }
        }
    }
}
