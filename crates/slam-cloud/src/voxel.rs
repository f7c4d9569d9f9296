//! Voxel-grid downsampling: one point per occupied voxel, in O(n) with a hashed grid.

use nalgebra::{Isometry3, Matrix3, Point3, Vector3};

use crate::error::{Error, Result};
use crate::point_cloud::PointCloud;

/// What point represents an occupied voxel.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum VoxelMode {
    /// The mean of the voxel's points: positions and colours averaged, normals averaged and
    /// renormalised, covariances averaged; `pixels` keeps the first point's pixel.
    #[default]
    Centroid,
    /// The first point (input order) that falls into the voxel, with all its attributes.
    First,
}

/// Largest number of voxels along one axis (21 bits per axis in the packed key).
const MAX_VOXELS_PER_AXIS: i64 = 1 << 21;
const EMPTY: u64 = u64::MAX;

/// A thread keeps its voxel table for the next call up to this many slots (4 MiB).
const MAX_KEPT_SLOTS: usize = 1 << 18;

/// Fullest a voxel table gets, as a fraction of its slots: linear probing's runs of filled
/// slots grow long beyond it (a Velodyne scan's 16k voxels at 0.1 m filled a table half and
/// took 20 % longer to key).
const MAX_LOAD: (usize, usize) = (3, 8);

/// Open-addressing hash map from packed voxel key to voxel id (linear probing); a slot
/// holds key and id together so a probe touches one cache line.
pub(crate) struct VoxelTable {
    slots: Vec<(u64, u32)>,
    len: usize,
    shift: u32,
    mask: usize,
}

impl VoxelTable {
    /// A table sized for about `n` distinct keys; it grows as needed, never fuller than
    /// [`MAX_LOAD`].
    pub(crate) fn with_capacity(n: usize) -> Self {
        Self::with_slots(Self::slots_for(n))
    }

    /// Slot count that holds `n` keys at most [`MAX_LOAD`] full.
    fn slots_for(n: usize) -> usize {
        (n.max(512) * MAX_LOAD.1).div_ceil(MAX_LOAD.0).next_power_of_two()
    }

    /// Whether the keys fill more than [`MAX_LOAD`] of the slots.
    fn overfull(&self) -> bool {
        self.len * MAX_LOAD.1 > self.slots.len() * MAX_LOAD.0
    }

    fn with_slots(cap: usize) -> Self {
        Self { slots: vec![(EMPTY, 0); cap], len: 0, shift: 64 - cap.trailing_zeros(), mask: cap - 1 }
    }

    /// Empties the table for reuse, keeping its slots unless they are too few for about `n`
    /// keys or so many that clearing them would cost more than growing a fresh table.
    fn clear(&mut self, n: usize) {
        let wanted = Self::slots_for(n);
        if wanted > self.slots.len() || self.slots.len() > 16 * wanted {
            *self = Self::with_slots(wanted);
        } else {
            self.slots.fill((EMPTY, 0));
            self.len = 0;
        }
    }

    #[inline]
    fn home(&self, key: u64) -> usize {
        (key.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> self.shift) as usize
    }

    /// Doubles the slot count and reinserts every key.
    fn grow(&mut self) {
        let old = std::mem::take(&mut self.slots);
        *self = Self::with_slots(2 * old.len());
        for (key, id) in old.into_iter().filter(|e| e.0 != EMPTY) {
            let mut slot = self.home(key);
            while let Some(entry) = self.slots.get_mut(slot & self.mask) {
                if entry.0 == EMPTY {
                    *entry = (key, id);
                    break;
                }
                slot += 1;
            }
            self.len += 1;
        }
    }

    /// The id stored for `key`, or `new_id` after inserting it; the flag says whether it was inserted.
    #[inline]
    pub(crate) fn get_or_insert(&mut self, key: u64, new_id: u32) -> (u32, bool) {
        let mut slot = self.home(key);
        loop {
            slot &= self.mask;
            let Some(entry) = self.slots.get_mut(slot) else { return (new_id, false) };
            if entry.0 == key {
                return (entry.1, false);
            }
            if entry.0 == EMPTY {
                *entry = (key, new_id);
                self.len += 1;
                if self.overfull() {
                    self.grow();
                }
                return (new_id, true);
            }
            slot += 1;
        }
    }
}

/// Integer voxel coordinates of the finite points and a packer that turns them into `u64` keys.
pub(crate) struct VoxelKeyer {
    inv_voxel: f32,
    origin: [i64; 3],
}

impl VoxelKeyer {
    /// Sets up keys for `positions` with voxel edge `voxel_m`; checks the grid fits 21 bits per axis.
    pub(crate) fn new(positions: &[Point3<f32>], voxel_m: f32) -> Result<Option<Self>> {
        check_voxel(voxel_m)?;
        let Some(bbox) = crate::aabb::Aabb::from_points(positions) else {
            return Ok(None);
        };
        let inv_voxel = 1.0 / voxel_m;
        let lo = |v: f32| (f64::from(v) * f64::from(inv_voxel)).floor();
        let origin = [lo(bbox.min.x), lo(bbox.min.y), lo(bbox.min.z)];
        let top = [lo(bbox.max.x), lo(bbox.max.y), lo(bbox.max.z)];
        for a in 0..3 {
            if top[a] - origin[a] + 2.0 >= MAX_VOXELS_PER_AXIS as f64 {
                return Err(Error::invalid(format!(
                    "voxel size {voxel_m} m is too small for the cloud extent {:?} m: more than {MAX_VOXELS_PER_AXIS} voxels per axis; use a larger voxel or crop the cloud",
                    bbox.extent()
                )));
            }
        }
        // One voxel of margin below so float rounding of p * inv never goes negative.
        let origin = [origin[0] as i64 - 1, origin[1] as i64 - 1, origin[2] as i64 - 1];
        Ok(Some(Self { inv_voxel, origin }))
    }

    /// Keys on a grid whose middle voxel holds the origin: no pass over the points, and valid
    /// while every point lies within 2^20 voxels of the origin (see [`Self::key`]).
    fn centred(voxel_m: f32) -> Self {
        Self { inv_voxel: 1.0 / voxel_m, origin: [-(MAX_VOXELS_PER_AXIS / 2); 3] }
    }

    /// Packed key of a finite point (`None` for non-finite points), and whether the point was
    /// inside the grid (outside, its coordinates are clamped and the key is not its own).
    #[inline]
    pub(crate) fn key(&self, p: &Point3<f32>) -> (Option<u64>, bool) {
        if !(p.x.is_finite() && p.y.is_finite() && p.z.is_finite()) {
            return (None, true);
        }
        let c = |v: f32, o: i64| -> (u64, bool) {
            let i = floor_i64(voxel_coordinate(v, self.inv_voxel)) - o;
            (i.clamp(0, MAX_VOXELS_PER_AXIS - 1) as u64, (0..MAX_VOXELS_PER_AXIS).contains(&i))
        };
        let ((x, in_x), (y, in_y), (z, in_z)) =
            (c(p.x, self.origin[0]), c(p.y, self.origin[1]), c(p.z, self.origin[2]));
        (Some(x << 42 | y << 21 | z), in_x && in_y && in_z)
    }
}

/// Rejects a voxel edge that is not a positive number of metres.
fn check_voxel(voxel_m: f32) -> Result<()> {
    if voxel_m.is_finite() && voxel_m > 0.0 {
        Ok(())
    } else {
        Err(Error::invalid(format!("voxel size must be a positive number of metres, got {voxel_m}")))
    }
}

/// Relative slack of [`voxel_coordinate`]: a voxel coordinate `v * inv` carries four f32
/// roundings of at most 2^-24 each (the coordinate's and the voxel edge's from their decimal
/// digits, the inverse's and the product's), at most their sum (2.8 x 2^-24 seen on decimal
/// grids).
const SNAP_RELATIVE: f32 = 1.0 / (1u32 << 22) as f32;

/// The most [`voxel_coordinate`] raises a coordinate, in voxels: beyond 2^12 voxels from the
/// origin the relative slack would grow past it, and f32 there is too coarse to place a
/// boundary anyway.
const SNAP_MAX: f32 = 1.0 / 1024.0;

/// The coordinate `v` (metres) in voxels of edge `1 / inv_voxel`, raised by its rounding slack
/// before the floor, so that a coordinate lying on a voxel boundary in decimal falls into the
/// voxel at the boundary, as exact arithmetic puts it; its floor is the voxel index the
/// downsampling gives, and grids keyed elsewhere (voxel-hashed maps) take it to agree with it.
/// Scanners and files quantise coordinates (the Stanford bunny's x is on a 0.5 mm grid, many
/// files are rounded to millimetres), and against decimal voxel edges such coordinates sit
/// exactly on boundaries; in f32 each lands on one side or the other by how its digits happen
/// to round (a fifth of the bunny's points at 0.5 mm voxels). Raised, they land where a decimal
/// or f64 computation (small_gicp, Open3D) puts them. Points within the slack below a boundary
/// move up with them: at most 2^-22 of the coordinate, 2.4 micrometres at 10 m.
#[inline]
pub fn voxel_coordinate(v: f32, inv_voxel: f32) -> f32 {
    let q = v * inv_voxel;
    q + (q.abs() * SNAP_RELATIVE).min(SNAP_MAX)
}

/// `x.floor() as i64` without the libm call (`floor` is not an instruction before SSE4.1).
#[inline]
fn floor_i64(x: f32) -> i64 {
    let t = x as i64;
    t - i64::from((t as f32) > x)
}

/// For each point, the id (0-based, in order of first appearance) of its voxel; `u32::MAX` for
/// non-finite points. Also returns the number of occupied voxels.
pub(crate) fn voxel_ids(positions: &[Point3<f32>], voxel_m: f32) -> Result<(Vec<u32>, usize)> {
    check_voxel(voxel_m)?;
    // A table sized for the worst case (one voxel per point) would not fit in cache; start
    // smaller and grow. The table stays with the thread for the next call (a frame pipeline
    // downsamples similar clouds over and over): no allocation, page faults or regrowth then.
    // Every point looks its key up, even one in its predecessor's voxel: a lookup of a key
    // just seen hits the cache, where a test for the repeat would be a branch mispredicted
    // whenever the voxel changes (a third of a stereo cloud's points).
    thread_local! {
        static TABLE: std::cell::RefCell<Option<VoxelTable>> = const { std::cell::RefCell::new(None) };
    }
    TABLE.with(|cell| {
        let mut kept = cell.borrow_mut();
        let table = kept.get_or_insert_with(|| VoxelTable::with_capacity(positions.len() / 8));
        table.clear(positions.len() / 8);
        // First on a grid around the origin (no bounding-box pass); a cloud reaching beyond
        // it is keyed again from its bounding box.
        let ids = match assign_ids(positions, &VoxelKeyer::centred(voxel_m), table) {
            Some(ids) => ids,
            None => match VoxelKeyer::new(positions, voxel_m)? {
                None => (vec![u32::MAX; positions.len()], 0),
                Some(keyer) => {
                    table.clear(positions.len() / 8);
                    assign_ids(positions, &keyer, table).unwrap_or_else(|| (vec![u32::MAX; positions.len()], 0))
                }
            },
        };
        if table.slots.len() > MAX_KEPT_SLOTS {
            *kept = None;
        }
        Ok(ids)
    })
}

/// Points keyed per batch (a stack buffer): the keys of a batch are computed in one pass
/// before its table lookups, a pass the AVX2 build vectorises.
const KEY_BATCH: usize = 256;

impl VoxelKeyer {
    /// Whether [`Self::keys_into`] may take the AVX2 pass: the CPU has it and the grid origin
    /// lies within 2^30 voxels of zero (decided once per cloud).
    fn avx2_keys(&self) -> bool {
        #[cfg(target_arch = "x86_64")]
        if self.origin.iter().all(|o| o.abs() < 1 << 30) {
            return std::arch::is_x86_feature_detected!("avx2");
        }
        false
    }

    /// [`Self::key`] of every point into `keys` ([`EMPTY`] for non-finite points, never a key:
    /// keys use 63 bits), on AVX2 when `avx2` (from [`Self::avx2_keys`]); whether every finite
    /// point lies inside the grid.
    fn keys_into(&self, points: &[Point3<f32>], keys: &mut [u64], avx2: bool) -> bool {
        #[cfg(target_arch = "x86_64")]
        if avx2 {
            // SAFETY: AVX2 is available (`avx2_keys` checked it).
            return unsafe { self.keys_into_avx2(points, keys) };
        }
        #[cfg(not(target_arch = "x86_64"))]
        let _ = avx2;
        let mut inside = true;
        for (k, p) in keys.iter_mut().zip(points) {
            let (key, in_grid) = self.key(p);
            inside &= in_grid;
            *k = key.unwrap_or(EMPTY);
        }
        inside
    }

    /// [`Self::keys_into`] on AVX2, for a grid origin within 2^30 voxels of zero: eight points
    /// at a time, the floor one rounding instruction and the conversion through `i32`, which is
    /// exact for every point within 2^31 voxels; a point beyond saturates to the `i32` bound of
    /// its sign (as `as i32` does), lands outside the grid (the origin being within 2^30) and is
    /// reported outside, as the scalar keys would. Coordinates are clamped to the grid before the
    /// origin is taken off, so no lane overflows.
    ///
    /// # Safety
    /// AVX2 must be available.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn keys_into_avx2(&self, points: &[Point3<f32>], keys: &mut [u64]) -> bool {
        use std::arch::x86_64::*;
        // The grid's first and last voxel per axis, in `i32` (the origin is within 2^30).
        let first = self.origin.map(|o| o as i32);
        let last = first.map(|o| o + (MAX_VOXELS_PER_AXIS - 1) as i32);
        let inv = _mm256_set1_ps(self.inv_voxel);
        let beyond = _mm256_set1_ps(2_147_483_648.0);
        let (relative, most) = (_mm256_set1_ps(SNAP_RELATIVE), _mm256_set1_ps(SNAP_MAX));
        let sign = _mm256_set1_ps(-0.0);
        let axis = |v: __m256, a: usize| -> (__m256i, __m256i) {
            // `voxel_coordinate` in lanes, the same operations in the same order.
            let q = _mm256_mul_ps(v, inv);
            let slack = _mm256_min_ps(_mm256_mul_ps(_mm256_andnot_ps(sign, q), relative), most);
            let f = _mm256_floor_ps(_mm256_add_ps(q, slack));
            // `cvttps` gives i32::MIN for every value out of range; `as i32` gives i32::MAX above.
            let big = _mm256_castps_si256(_mm256_cmp_ps::<_CMP_GE_OQ>(f, beyond));
            let c = _mm256_blendv_epi8(_mm256_cvttps_epi32(f), _mm256_set1_epi32(i32::MAX), big);
            let (lo, hi) = (_mm256_set1_epi32(first[a]), _mm256_set1_epi32(last[a]));
            let index = _mm256_sub_epi32(_mm256_min_epi32(_mm256_max_epi32(c, lo), hi), lo);
            let outside = _mm256_or_si256(_mm256_cmpgt_epi32(lo, c), _mm256_cmpgt_epi32(c, hi));
            (index, outside)
        };
        let finite = |v: __m256| _mm256_cmp_ps::<_CMP_EQ_OQ>(_mm256_sub_ps(v, v), _mm256_setzero_ps());
        let mut outside_any = false;
        let whole = points.len().min(keys.len()) / 8 * 8;
        let (head_points, tail_points) = points.split_at(whole);
        let (head_keys, tail_keys) = keys.split_at_mut(whole);
        for (pts, out) in head_points.chunks_exact(8).zip(head_keys.chunks_exact_mut(8)) {
            let mut rows = [[0.0f32; 8]; 3];
            for (j, p) in pts.iter().enumerate() {
                rows[0][j] = p.x;
                rows[1][j] = p.y;
                rows[2][j] = p.z;
            }
            // SAFETY: each row holds eight floats.
            let (x, y, z) = unsafe {
                (
                    _mm256_loadu_ps(rows[0].as_ptr()),
                    _mm256_loadu_ps(rows[1].as_ptr()),
                    _mm256_loadu_ps(rows[2].as_ptr()),
                )
            };
            let all_finite = _mm256_castps_si256(_mm256_and_ps(_mm256_and_ps(finite(x), finite(y)), finite(z)));
            let ((ix, ox), (iy, oy), (iz, oz)) = (axis(x, 0), axis(y, 1), axis(z, 2));
            let outside = _mm256_and_si256(all_finite, _mm256_or_si256(_mm256_or_si256(ox, oy), oz));
            outside_any |= _mm256_movemask_epi8(outside) != 0;
            // Four keys per half: widen to 64 bits, pack, and blank the non-finite points.
            let half = |v: __m256i, upper: bool| -> __m256i {
                let h = if upper { _mm256_extracti128_si256::<1>(v) } else { _mm256_castsi256_si128(v) };
                _mm256_cvtepi32_epi64(h)
            };
            let empty = _mm256_set1_epi64x(EMPTY as i64);
            for (upper, slot) in [(false, 0usize), (true, 4)] {
                let key = _mm256_or_si256(
                    _mm256_or_si256(_mm256_slli_epi64::<42>(half(ix, upper)), _mm256_slli_epi64::<21>(half(iy, upper))),
                    half(iz, upper),
                );
                let key = _mm256_blendv_epi8(empty, key, half(all_finite, upper));
                if let Some(dst) = out.get_mut(slot..slot + 4) {
                    // SAFETY: `dst` holds four u64 (unaligned store).
                    unsafe { _mm256_storeu_si256(dst.as_mut_ptr().cast(), key) };
                }
            }
        }
        // The last few points one by one, as the scalar keys do.
        let mut inside = !outside_any;
        for (k, p) in tail_keys.iter_mut().zip(tail_points) {
            let (key, in_grid) = self.key(p);
            inside &= in_grid;
            *k = key.unwrap_or(EMPTY);
        }
        inside
    }
}

/// The voxel id of every point (see [`voxel_ids`]) through an empty `table`, or `None` when
/// a point lies outside the keyer's grid.
fn assign_ids(positions: &[Point3<f32>], keyer: &VoxelKeyer, table: &mut VoxelTable) -> Option<(Vec<u32>, usize)> {
    let mut next = 0u32;
    let mut inside = true;
    let mut ids = Vec::with_capacity(positions.len());
    let mut batch = [EMPTY; KEY_BATCH];
    let avx2 = keyer.avx2_keys();
    for points in positions.chunks(KEY_BATCH) {
        let keys = &mut batch[..points.len()];
        inside &= keyer.keys_into(points, keys, avx2);
        ids.extend(keys.iter().map(|&key| {
            if key == EMPTY {
                return u32::MAX;
            }
            let (id, inserted) = table.get_or_insert(key, next);
            next += u32::from(inserted);
            id
        }));
    }
    inside.then_some((ids, next as usize))
}

/// Number of cubes of edge `voxel_m` metres that hold at least one finite point: the size
/// [`voxel_downsample`] would return, without building its points.
pub fn occupied_voxel_count(positions: &[Point3<f32>], voxel_m: f32) -> Result<usize> {
    Ok(voxel_ids(positions, voxel_m)?.1)
}

/// Downsamples `cloud` to one point per occupied cube of edge `voxel_m` metres.
///
/// Voxels are cubes `[i*voxel_m, (i+1)*voxel_m)` on each axis; output points are in the order
/// their voxels are first hit. Non-finite points are skipped. See [`VoxelMode`] for how each
/// attribute is merged.
pub fn voxel_downsample(cloud: &PointCloud, voxel_m: f32, mode: VoxelMode) -> Result<PointCloud> {
    cloud.validate()?;
    let (ids, n_voxels) = voxel_ids(&cloud.positions, voxel_m)?;
    downsample_by_ids(cloud, &ids, n_voxels, mode)
}

/// The centroid of each occupied cube of edge `voxel_m` metres, in the order the cubes are
/// first hit: the positions [`voxel_downsample`] gives in [`VoxelMode::Centroid`], without
/// reading or merging any other attribute. Non-finite points are skipped.
pub fn voxel_centroids(positions: &[Point3<f32>], voxel_m: f32) -> Result<Vec<Point3<f32>>> {
    let (ids, n_voxels) = voxel_ids(positions, voxel_m)?;
    Ok(position_centroids(positions, &ids, n_voxels).0)
}

/// [`voxel_downsample`] on the voxels of another frame: a point `p` falls into the cube of
/// `grid_from_cloud * p`, and the output stays in `cloud`'s own frame.
///
/// A camera frame's cloud keyed on the world's grid (with its estimated pose) has its
/// centroids on the same voxels as a map downsampled in the world, so the two clouds sample
/// the same patches of a surface instead of patches shifted by the camera's motion.
pub fn voxel_downsample_on_grid(
    cloud: &PointCloud,
    voxel_m: f32,
    mode: VoxelMode,
    grid_from_cloud: &Isometry3<f32>,
) -> Result<PointCloud> {
    cloud.validate()?;
    let moved: Vec<Point3<f32>> = cloud.positions.iter().map(|p| grid_from_cloud * p).collect();
    let (ids, n_voxels) = voxel_ids(&moved, voxel_m)?;
    downsample_by_ids(cloud, &ids, n_voxels, mode)
}

/// One point per voxel id (`ids[i]` is point `i`'s voxel, `u32::MAX` for none).
fn downsample_by_ids(cloud: &PointCloud, ids: &[u32], n_voxels: usize, mode: VoxelMode) -> Result<PointCloud> {
    match mode {
        VoxelMode::First => {
            let mut first = Vec::with_capacity(n_voxels);
            let mut next = 0u32;
            for (i, &id) in ids.iter().enumerate() {
                if id == next {
                    first.push(i);
                    next += 1;
                }
            }
            cloud.select(&first)
        }
        VoxelMode::Centroid => Ok(centroids(cloud, ids, n_voxels)),
    }
}

/// The mean position of each voxel id's points, and each id's point count.
fn position_centroids(positions: &[Point3<f32>], ids: &[u32], n_voxels: usize) -> (Vec<Point3<f32>>, Vec<u32>) {
    let mut counts = vec![0u32; n_voxels];
    let mut sums = vec![[0f64; 3]; n_voxels];
    for (p, &id) in positions.iter().zip(ids) {
        if let (Some(c), Some(s)) = (counts.get_mut(id as usize), sums.get_mut(id as usize)) {
            *c += 1;
            s[0] += f64::from(p.x);
            s[1] += f64::from(p.y);
            s[2] += f64::from(p.z);
        }
    }
    let centroids = sums
        .iter()
        .zip(&counts)
        .map(|(s, &c)| {
            let inv = 1.0 / f64::from(c.max(1));
            Point3::new((s[0] * inv) as f32, (s[1] * inv) as f32, (s[2] * inv) as f32)
        })
        .collect();
    (centroids, counts)
}

fn centroids(cloud: &PointCloud, ids: &[u32], n_voxels: usize) -> PointCloud {
    let (positions, counts) = position_centroids(&cloud.positions, ids, n_voxels);
    let colors = cloud.colors.as_ref().map(|colors| {
        let mut acc = vec![[0u32; 3]; n_voxels];
        for (col, &id) in colors.iter().zip(ids) {
            if let Some(a) = acc.get_mut(id as usize) {
                for (sum, &c) in a.iter_mut().zip(col) {
                    *sum += u32::from(c);
                }
            }
        }
        acc.iter()
            .zip(&counts)
            .map(|(a, &c)| {
                let c = c.max(1);
                // Rounded mean per channel.
                a.map(|s| ((s + c / 2) / c).min(255) as u8)
            })
            .collect()
    });
    let normals = cloud.normals.as_ref().map(|normals| {
        let mut acc = vec![Vector3::<f32>::zeros(); n_voxels];
        let mut first = vec![None::<Vector3<f32>>; n_voxels];
        for (n, &id) in normals.iter().zip(ids) {
            if let (Some(a), Some(f)) = (acc.get_mut(id as usize), first.get_mut(id as usize)) {
                *a += n;
                f.get_or_insert(*n);
            }
        }
        acc.iter()
            .zip(first)
            .map(|(a, f)| {
                let norm = a.norm();
                if norm > 1e-6 && norm.is_finite() { a / norm } else { f.unwrap_or_else(Vector3::zeros) }
            })
            .collect()
    });
    let covariances = cloud.covariances.as_ref().map(|covs| {
        let mut acc = vec![Matrix3::<f32>::zeros(); n_voxels];
        for (m, &id) in covs.iter().zip(ids) {
            if let Some(a) = acc.get_mut(id as usize) {
                *a += m;
            }
        }
        acc.iter().zip(&counts).map(|(a, &c)| a / c.max(1) as f32).collect()
    });
    let pixels = cloud.pixels.as_ref().map(|pixels| {
        let mut out = vec![0u32; n_voxels];
        let mut next = 0u32;
        for (&px, &id) in pixels.iter().zip(ids) {
            if id == next {
                if let Some(o) = out.get_mut(id as usize) {
                    *o = px;
                }
                next += 1;
            }
        }
        out
    });
    PointCloud { positions, colors, normals, covariances, pixels }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    fn random_cloud(n: usize, seed: u64) -> PointCloud {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let positions: Vec<Point3<f32>> = (0..n)
            .map(|_| Point3::new(rng.random_range(-2.0..2.0), rng.random_range(-1.0..1.0), rng.random_range(0.5..3.0)))
            .collect();
        let colors = Some((0..n).map(|_| [rng.random(), rng.random(), rng.random()]).collect());
        PointCloud { positions, colors, ..Default::default() }
    }

    #[test]
    fn batch_keys_equal_the_keys_of_single_points() {
        // The batch pass (AVX2 where the CPU has it) against `key` point by point: random
        // points, voxel boundaries, negative zero, non-finite values and points far beyond
        // the grid, on the centred grid and on bounding-box grids near and far from zero.
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let mut points: Vec<Point3<f32>> = (0..3000)
            .map(|_| {
                Point3::new(rng.random_range(-50.0..50.0), rng.random_range(-5.0..5.0), rng.random_range(-1.0..90.0))
            })
            .collect();
        for v in [0.0f32, -0.0, 0.1, -0.1, 0.3, -0.3, 1e-9, -1e-9, 12.5, -12.5] {
            points.push(Point3::new(v, -v, v * 3.0));
        }
        let far = [f32::NAN, f32::INFINITY, f32::NEG_INFINITY, 1e12, -1e12, 3e8, -3e8, 1e5];
        let mut with_far = points.clone();
        for &v in &far {
            with_far.push(Point3::new(v, 1.0, 2.0));
            with_far.push(Point3::new(0.5, v, -v));
        }
        let offset: Vec<Point3<f32>> = points.iter().map(|p| Point3::new(p.x + 3.0e6, p.y - 2.0e6, p.z)).collect();
        // A grid whose origin lies beyond 2^30 voxels, where the single-point keys serve.
        let remote: Vec<Point3<f32>> = (0..64).map(|i| Point3::new(3.0e9 + 256.0 * i as f32, 1.0, 2.0)).collect();
        for voxel in [0.1f32, 0.25, 1.0] {
            let mut keyers = vec![VoxelKeyer::centred(voxel)];
            keyers.extend(VoxelKeyer::new(&points, voxel).unwrap());
            keyers.extend(VoxelKeyer::new(&offset, voxel.max(2.0)).unwrap());
            let far_grid = VoxelKeyer::new(&remote, 1.0).unwrap().unwrap();
            assert!(far_grid.origin[0] >= 1 << 30);
            keyers.push(far_grid);
            for keyer in &keyers {
                for cloud in [&points, &with_far, &offset, &remote] {
                    let mut want_inside = true;
                    let want: Vec<u64> = cloud
                        .iter()
                        .map(|p| {
                            let (key, inside) = keyer.key(p);
                            want_inside &= inside;
                            key.unwrap_or(EMPTY)
                        })
                        .collect();
                    let mut got = vec![0u64; cloud.len()];
                    let inside = keyer.keys_into(cloud, &mut got, keyer.avx2_keys());
                    assert_eq!(inside, want_inside, "voxel {voxel}, origin {:?}", keyer.origin);
                    assert_eq!(got, want, "voxel {voxel}, origin {:?}", keyer.origin);
                }
            }
        }
    }

    /// Independent reference of a point's voxel: floor division in f64, raised first by the
    /// same rounding slack as the keys (a point within it below a boundary counts as on it).
    fn reference_voxel(p: &Point3<f32>, voxel: f32) -> [i64; 3] {
        [0, 1, 2].map(|a| {
            let q = f64::from(p[a]) / f64::from(voxel);
            (q + (q.abs() * f64::from(SNAP_RELATIVE)).min(f64::from(SNAP_MAX))).floor() as i64
        })
    }

    /// Independent reference: voxel of each point by [`reference_voxel`], grouped in a BTreeMap.
    fn reference(cloud: &PointCloud, voxel: f32) -> std::collections::BTreeMap<[i64; 3], Vec<usize>> {
        let mut m = std::collections::BTreeMap::<[i64; 3], Vec<usize>>::new();
        for (i, p) in cloud.positions.iter().enumerate() {
            m.entry(reference_voxel(p, voxel)).or_default().push(i);
        }
        m
    }

    #[test]
    fn coordinates_on_decimal_voxel_boundaries_fall_into_the_voxel_above() {
        // Quantised coordinates (a scanner's 0.5 mm grid, as the Stanford bunny's x; a file
        // rounded to millimetres) against decimal voxel edges put many points exactly on
        // boundaries. Each coordinate is parsed from its decimal digits, as a PLY reader does,
        // and its voxel is the exact one, by integer division of the digits.
        let decimal = |units: i64| {
            format!("{}{}.{:04}", if units < 0 { "-" } else { "" }, units.abs() / 10_000, units.abs() % 10_000)
        };
        // (grid step, voxel edge, grid steps each side of zero), in units of 0.1 mm: 0.5 mm
        // against 2, 1 and 0.5 mm voxels, 1 mm against 4, 15 and 30 cm.
        for (step, edge, reach) in [
            (5i64, 20i64, 4000i64),
            (5, 10, 4000),
            (5, 5, 4000),
            (10, 400, 50_000),
            (10, 1500, 50_000),
            (10, 3000, 50_000),
        ] {
            let voxel: f32 = decimal(edge).parse().unwrap();
            let values: Vec<(f32, i64)> =
                (-reach..=reach).map(|i| (decimal(i * step).parse().unwrap(), (i * step).div_euclid(edge))).collect();
            let n = values.len();
            let points: Vec<Point3<f32>> =
                (0..n).map(|i| Point3::new(values[i].0, values[(i * 7) % n].0, values[(i * 13) % n].0)).collect();
            let exact: Vec<[i64; 3]> =
                (0..n).map(|i| [values[i].1, values[(i * 7) % n].1, values[(i * 13) % n].1]).collect();
            // Plain f32 floors misplace some of them: the case this test is about.
            let inv = 1.0 / voxel;
            let misplaced = values.iter().filter(|&&(v, k)| (v * inv).floor() as i64 != k).count();
            assert!(misplaced > 0, "step {step}, edge {edge}: no coordinate on a boundary rounds below it");
            let keyer = VoxelKeyer::centred(voxel);
            let want: Vec<u64> = exact
                .iter()
                .map(|k| {
                    let c = |a: usize| (k[a] - keyer.origin[a]) as u64;
                    c(0) << 42 | c(1) << 21 | c(2)
                })
                .collect();
            let single: Vec<u64> = points.iter().map(|p| keyer.key(p).0.unwrap()).collect();
            assert_eq!(
                single, want,
                "step {step}, edge {edge}: single keys ({misplaced} of {n} coordinates round below)"
            );
            let mut batch = vec![0u64; n];
            assert!(keyer.keys_into(&points, &mut batch, keyer.avx2_keys()));
            assert_eq!(batch, want, "step {step}, edge {edge}: batch keys");
            // And the downsampling: one centroid per exact voxel.
            let voxels: std::collections::BTreeSet<[i64; 3]> = exact.iter().copied().collect();
            assert_eq!(voxel_centroids(&points, voxel).unwrap().len(), voxels.len(), "step {step}, edge {edge}");
        }
    }

    #[test]
    fn centroid_one_point_per_voxel_with_mean_position_and_colour() {
        let cloud = random_cloud(20_000, 1);
        let voxel = 0.25;
        let out = voxel_downsample(&cloud, voxel, VoxelMode::Centroid).unwrap();
        let truth = reference(&cloud, voxel);
        assert_eq!(out.len(), truth.len());
        let colors = out.colors.as_ref().unwrap();
        let mut seen = std::collections::BTreeSet::new();
        for (p, col) in out.positions.iter().zip(colors) {
            // Locate the voxel through the reference members (centroid lies inside its voxel).
            let k = reference_voxel(p, voxel);
            let members = &truth[&k];
            assert!(seen.insert(k), "voxel {k:?} produced twice");
            let n = members.len() as f64;
            for a in 0..3 {
                let mean = members.iter().map(|&i| f64::from(cloud.positions[i][a])).sum::<f64>() / n;
                assert!((f64::from(p[a]) - mean).abs() < 1e-5, "axis {a}: {} vs {mean}", p[a]);
            }
            for (ch, &got) in col.iter().enumerate() {
                let mean = members.iter().map(|&i| f64::from(cloud.colors.as_ref().unwrap()[i][ch])).sum::<f64>() / n;
                assert!((f64::from(got) - mean).abs() <= 0.5 + 1e-9, "channel {ch}: {got} vs {mean}");
            }
        }
    }

    #[test]
    fn on_grid_centroids_group_points_by_the_other_frames_voxels() {
        let cloud = random_cloud(20_000, 3);
        let voxel = 0.2;
        let grid_from_cloud = Isometry3::new(Vector3::new(0.37, -0.11, 0.05), Vector3::new(0.02, -0.3, 0.1));
        let out = voxel_downsample_on_grid(&cloud, voxel, VoxelMode::Centroid, &grid_from_cloud).unwrap();
        // The same as moving the cloud onto the grid, downsampling there and moving back.
        let moved: Vec<Point3<f32>> = cloud.positions.iter().map(|p| grid_from_cloud * p).collect();
        let truth = reference(&PointCloud { positions: moved.clone(), ..Default::default() }, voxel);
        assert_eq!(out.len(), truth.len());
        for p in &out.positions {
            let k = reference_voxel(&(grid_from_cloud * p), voxel);
            let members = &truth[&k];
            let n = members.len() as f64;
            for a in 0..3 {
                let mean = members.iter().map(|&i| f64::from(cloud.positions[i][a])).sum::<f64>() / n;
                assert!((f64::from(p[a]) - mean).abs() < 1e-5, "axis {a}: {} vs {mean}", p[a]);
            }
        }
        // The identity grid is the cloud's own.
        let own = voxel_downsample(&cloud, voxel, VoxelMode::Centroid).unwrap();
        let same = voxel_downsample_on_grid(&cloud, voxel, VoxelMode::Centroid, &Isometry3::identity()).unwrap();
        assert_eq!(own.positions, same.positions);
        assert_eq!(own.colors, same.colors);
    }

    #[test]
    fn occupied_voxel_count_is_the_downsampled_size() {
        let finite = random_cloud(4_000, 9);
        let mut cloud = finite.clone();
        cloud.positions.push(Point3::new(f32::NAN, 0.0, 0.0));
        cloud.colors.as_mut().unwrap().push([0, 0, 0]);
        for voxel in [0.05, 0.25, 1.0] {
            let count = occupied_voxel_count(&cloud.positions, voxel).unwrap();
            assert_eq!(count, voxel_downsample(&cloud, voxel, VoxelMode::Centroid).unwrap().len(), "voxel {voxel}");
            assert_eq!(count, reference(&finite, voxel).len(), "voxel {voxel}: a NaN point occupies none");
        }
        assert!(occupied_voxel_count(&cloud.positions, 0.0).is_err());
    }

    #[test]
    fn voxel_centroids_are_the_downsampled_positions() {
        let mut cloud = random_cloud(4_000, 12);
        cloud.positions.push(Point3::new(0.0, f32::INFINITY, 1.0));
        cloud.colors.as_mut().unwrap().push([1, 2, 3]);
        for voxel in [0.05, 0.25, 1.0] {
            let full = voxel_downsample(&cloud, voxel, VoxelMode::Centroid).unwrap();
            assert_eq!(voxel_centroids(&cloud.positions, voxel).unwrap(), full.positions, "voxel {voxel}");
        }
        assert!(voxel_centroids(&cloud.positions, -1.0).is_err());
        assert_eq!(voxel_centroids(&[], 0.1).unwrap(), Vec::new());
    }

    #[test]
    fn a_cloud_far_from_the_origin_is_keyed_from_its_bounding_box() {
        // 1.1e6 voxels from the origin: beyond the origin-centred grid, so the bounding-box
        // keying takes over; the voxels are still the floor-division cells. (A power-of-two
        // voxel keeps the f32 products exact, so the f64 reference agrees at every boundary.)
        let mut cloud = random_cloud(5_000, 4);
        for p in &mut cloud.positions {
            p.x += 70_000.0;
        }
        let voxel = 0.0625;
        let out = voxel_downsample(&cloud, voxel, VoxelMode::First).unwrap();
        let truth = reference(&cloud, voxel);
        assert_eq!(out.len(), truth.len());
        let firsts: std::collections::BTreeSet<usize> = truth.values().map(|m| m[0]).collect();
        let (ids, voxels) = voxel_ids(&cloud.positions, voxel).unwrap();
        assert_eq!(voxels, truth.len());
        for (i, &id) in ids.iter().enumerate() {
            assert_eq!(firsts.contains(&i), ids[..i].iter().all(|&e| e != id), "point {i}");
        }
    }

    #[test]
    fn the_reused_table_gives_the_same_result_after_other_clouds() {
        // The thread keeps its table between calls: a large cloud, a tiny one and a cloud far
        // larger than the kept size in between must not change the next result.
        let cloud = random_cloud(30_000, 7);
        let first = voxel_downsample(&cloud, 0.2, VoxelMode::Centroid).unwrap();
        for (n, voxel) in [(3usize, 0.2f32), (200_000, 0.001), (30_000, 0.05)] {
            let other = random_cloud(n, 8);
            let (ids, voxels) = voxel_ids(&other.positions, voxel).unwrap();
            assert!(ids.iter().all(|&id| (id as usize) < voxels));
        }
        let again = voxel_downsample(&cloud, 0.2, VoxelMode::Centroid).unwrap();
        assert_eq!(first.positions, again.positions);
        assert_eq!(first.colors, again.colors);
    }

    #[test]
    fn first_keeps_the_first_member_and_its_attributes() {
        let mut cloud = random_cloud(5_000, 2);
        cloud.normals = Some((0..cloud.len()).map(|i| Vector3::new(i as f32, 1.0, 0.0).normalize()).collect());
        let voxel = 0.3;
        let out = voxel_downsample(&cloud, voxel, VoxelMode::First).unwrap();
        let truth = reference(&cloud, voxel);
        assert_eq!(out.len(), truth.len());
        let mut firsts: Vec<usize> = truth.values().map(|m| m[0]).collect();
        firsts.sort_unstable();
        assert_eq!(out, cloud.select(&firsts).unwrap());
    }

    #[test]
    fn normals_averaged_and_renormalised() {
        let positions = vec![Point3::new(0.01, 0.01, 0.01), Point3::new(0.02, 0.02, 0.02), Point3::new(5.0, 5.0, 5.0)];
        let normals = Some(vec![Vector3::x(), Vector3::y(), Vector3::z()]);
        let cloud = PointCloud { positions, normals, ..Default::default() };
        let out = voxel_downsample(&cloud, 1.0, VoxelMode::Centroid).unwrap();
        let n = out.normals.unwrap();
        let s = std::f32::consts::FRAC_1_SQRT_2;
        assert!((n[0] - Vector3::new(s, s, 0.0)).norm() < 1e-6);
        assert!((n[1] - Vector3::z()).norm() < 1e-6);
    }

    #[test]
    fn nan_skipped_bad_sizes_rejected() {
        let mut cloud = random_cloud(100, 3);
        // Shift every point into the voxel [0, 10)^3.
        cloud.positions.iter_mut().for_each(|p| *p += Vector3::new(4.0, 3.0, 0.0));
        cloud.positions[5].x = f32::NAN;
        let out = voxel_downsample(&cloud, 10.0, VoxelMode::Centroid).unwrap();
        assert_eq!(out.len(), 1);
        assert!(out.positions[0].coords.iter().all(|v| v.is_finite()));
        assert!(voxel_downsample(&cloud, 0.0, VoxelMode::First).is_err());
        assert!(voxel_downsample(&cloud, f32::NAN, VoxelMode::First).is_err());
        assert!(voxel_downsample(&cloud, 1e-7, VoxelMode::First).is_err(), "grid too fine");
        assert!(voxel_downsample(&PointCloud::default(), 1.0, VoxelMode::First).unwrap().is_empty());
    }
}
