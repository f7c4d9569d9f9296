//! A cloud preprocessed once (downsampled, ordered, with normals, covariances, colour and
//! kd-tree) and reused: the target of one registration is the source of the next.

use crate::covariance::{knn_covariances_and_neighbourhoods, regularise_all};
use crate::error::{Error, Result};
use crate::hsi::hs_disk;
use crate::kdtree::KdTree3;
use crate::neighbourhoods::Neighbourhoods;
use crate::photometric;
use crate::settings::PrepareSettings;
use nalgebra::{Matrix3, Point3, Vector3};
use rayon::prelude::*;
use slam_cloud::PointCloud;

/// Minimum number of points of a prepared cloud (a rigid transform has 6 unknowns and
/// the neighbourhood statistics need a few points).
pub const MIN_POINTS: usize = 6;

/// One resolution of a prepared cloud.
#[derive(Debug)]
pub struct Level {
    /// Voxel size of this level, metres (`0` when not downsampled).
    pub voxel_m: f32,
    /// Positions, metres.
    pub points: Vec<Point3<f32>>,
    /// Unit normals (sign arbitrary).
    pub normals: Option<Vec<Vector3<f32>>>,
    /// Regularised covariances (eigenvalues 1, 1, eps).
    pub covariances: Option<Vec<Matrix3<f32>>>,
    /// HS-disk colour coordinates (see [`crate::hsi`]).
    pub hs: Option<Vec<[f32; 2]>>,
    /// kiddo kd-tree over `points` (built with [`PrepareSettings::target_search`] when there are
    /// no `neighbourhoods`, whose own k-NN tree answers the searches then).
    pub tree: Option<KdTree3>,
    /// Every point's nearest neighbours (built with [`PrepareSettings::target_search`], from the
    /// k-NN of the normals or covariances, or from a k-NN of their own when there are none): the
    /// registration finds a moved sample's nearest point among the neighbours of its last one,
    /// without a tree search, when it is near enough to that point for the list to hold the
    /// answer. Must describe `points` (as built here); other lists can give wrong pairs.
    pub neighbourhoods: Option<Neighbourhoods>,
    /// Intensities 0..1 (with [`PrepareSettings::photometric`] and colours).
    pub intensity: Option<Vec<f32>>,
    /// Intensity gradients along the surface (with [`PrepareSettings::photometric`], colours and
    /// neighbour lists: a target's).
    pub intensity_gradients: Option<Vec<Vector3<f32>>>,
}

/// A preprocessed cloud: finest level first, then coarser pyramid levels.
#[derive(Debug)]
pub struct PreparedCloud {
    pub(crate) levels: Vec<Level>,
}

fn check_lengths(cloud: &PointCloud, what: &'static str) -> Result<()> {
    let n = cloud.positions.len();
    let check = |attribute: &'static str, found: Option<usize>| match found {
        Some(found) if found != n => Err(Error::AttributeLength { what, attribute, expected: n, found }),
        _ => Ok(()),
    };
    check("colors", cloud.colors.as_ref().map(Vec::len))?;
    check("normals", cloud.normals.as_ref().map(Vec::len))?;
    check("covariances", cloud.covariances.as_ref().map(Vec::len))
}

/// Keeps finite points only (with their attributes).
fn finite_only(cloud: &PointCloud, what: &'static str) -> Result<Option<PointCloud>> {
    let finite = |p: &Point3<f32>| p.x.is_finite() && p.y.is_finite() && p.z.is_finite();
    if cloud.positions.iter().all(finite) {
        return Ok(None);
    }
    let keep: Vec<usize> = (0..cloud.len()).filter(|&i| cloud.positions.get(i).is_some_and(finite)).collect();
    if keep.is_empty() {
        return Err(Error::NonFinite { what, count: cloud.len() });
    }
    Ok(Some(select(cloud, &keep)))
}

fn select(cloud: &PointCloud, keep: &[usize]) -> PointCloud {
    fn pick<T: Copy>(v: &[T], keep: &[usize]) -> Vec<T> {
        keep.iter().filter_map(|&i| v.get(i).copied()).collect()
    }
    PointCloud {
        positions: pick(&cloud.positions, keep),
        colors: cloud.colors.as_deref().map(|c| pick(c, keep)),
        normals: cloud.normals.as_deref().map(|c| pick(c, keep)),
        covariances: cloud.covariances.as_deref().map(|c| pick(c, keep)),
        ..PointCloud::default()
    }
}

/// Z-order key of a point quantised on a grid of `cell_m`.
fn morton_key(p: &Point3<f32>, min: &Point3<f32>, inv_cell: f32) -> u64 {
    fn spread(v: u64) -> u64 {
        let mut x = v & 0x1f_ffff;
        x = (x | (x << 32)) & 0x1f00000000ffff;
        x = (x | (x << 16)) & 0x1f0000ff0000ff;
        x = (x | (x << 8)) & 0x100f00f00f00f00f;
        x = (x | (x << 4)) & 0x10c30c30c30c30c3;
        (x | (x << 2)) & 0x1249249249249249
    }
    let q = |v: f32, m: f32| (((v - m) * inv_cell).max(0.0) as u64).min(0x1f_ffff);
    spread(q(p.x, min.x)) | (spread(q(p.y, min.y)) << 1) | (spread(q(p.z, min.z)) << 2)
}

fn morton_sorted(cloud: &PointCloud, cell_m: f32) -> PointCloud {
    let min = cloud
        .positions
        .iter()
        .fold(Point3::new(f32::MAX, f32::MAX, f32::MAX), |m, p| Point3::new(m.x.min(p.x), m.y.min(p.y), m.z.min(p.z)));
    let inv = 1.0 / cell_m.max(1e-6);
    let keyed: Vec<(u64, usize)> =
        cloud.positions.iter().enumerate().map(|(i, p)| (morton_key(p, &min, inv), i)).collect();
    let keep: Vec<usize> = radix_sorted(keyed).into_iter().map(|(_, i)| i).collect();
    select(cloud, &keep)
}

/// Bits of the key one pass of [`radix_sorted`] sorts on.
const RADIX_BITS: u32 = 11;

/// `(key, index)` pairs sorted by key, stably: a least-significant-digit radix sort over the
/// key bits in use (Morton keys of a cloud use a few tens). Pairs given in ascending index
/// order come out as `sort_unstable` orders them (by key, then index), in a few linear passes.
fn radix_sorted(pairs: Vec<(u64, usize)>) -> Vec<(u64, usize)> {
    let used_bits = 64 - pairs.iter().fold(0u64, |m, p| m.max(p.0)).leading_zeros();
    let mut from = pairs;
    let mut to = vec![(0u64, 0usize); from.len()];
    let mut shift = 0;
    while shift < used_bits {
        let digit = |key: u64| ((key >> shift) & ((1 << RADIX_BITS) - 1)) as usize;
        let mut start = [0usize; 1 << RADIX_BITS];
        for &(key, _) in &from {
            if let Some(count) = start.get_mut(digit(key)) {
                *count += 1;
            }
        }
        let mut next = 0;
        for slot in &mut start {
            (*slot, next) = (next, next + *slot);
        }
        for &pair in &from {
            if let Some(at) = start.get_mut(digit(pair.0)) {
                if let Some(out) = to.get_mut(*at) {
                    *out = pair;
                }
                *at += 1;
            }
        }
        std::mem::swap(&mut from, &mut to);
        shift += RADIX_BITS;
    }
    from
}

/// `cloud` downsampled on voxels of `voxel_m`, with the attributes a level prepared with
/// `settings` reads: colours for the colour terms, the cloud's own normals and covariances
/// where it takes them (see [`Level::new`]); a level that reads none gets the voxels'
/// centroids alone (no attribute merged or copied).
fn downsample(cloud: &PointCloud, voxel_m: f32, settings: &PrepareSettings) -> Result<PointCloud> {
    let reads_attributes = ((settings.colour || settings.photometric) && cloud.colors.is_some())
        || (settings.normals && !settings.covariances && cloud.normals.is_some() && cloud.covariances.is_some());
    let downsampled = if reads_attributes {
        slam_cloud::voxel::voxel_downsample(cloud, voxel_m, slam_cloud::voxel::VoxelMode::Centroid)
    } else {
        slam_cloud::voxel::voxel_centroids(&cloud.positions, voxel_m).map(PointCloud::from_positions)
    };
    downsampled.map_err(|e| Error::Cloud(e.to_string()))
}

impl Level {
    fn new(cloud: &PointCloud, voxel_m: f32, settings: &PrepareSettings, what: &'static str) -> Result<Self> {
        let extent_cell = if voxel_m > 0.0 { voxel_m } else { 0.01 };
        let ordered;
        let cloud = if settings.morton_order {
            ordered = morton_sorted(cloud, extent_cell);
            &ordered
        } else {
            cloud
        };
        let n = cloud.len();
        if n < MIN_POINTS {
            return Err(Error::TooFewPoints { what, needed: MIN_POINTS, found: n });
        }
        let points = cloud.positions.clone();
        let need_geometry = settings.normals || settings.covariances;
        let intensity = match (&cloud.colors, settings.photometric) {
            (Some(c), true) => Some(c.par_iter().map(|rgb| photometric::intensity(*rgb)).collect::<Vec<_>>()),
            _ => None,
        };
        // Lists of a k-NN of their own, for a target whose geometry needs none here.
        let own_lists =
            || if settings.target_search { Neighbourhoods::of(&points, settings.neighbours_k) } else { None };
        // `surface_normals`: every point's normal where known (the gradients need them), kept in
        // the level when `keep_normals`.
        let (surface_normals, keep_normals, covariances, neighbourhoods) = if !need_geometry {
            (None, false, None, own_lists())
        } else if let (Some(nm), Some(cv), false) = (&cloud.normals, &cloud.covariances, settings.covariances) {
            // The cloud's own geometry (a stereo noise model).
            (Some(nm.clone()), true, Some(cv.clone()), own_lists())
        } else {
            if settings.neighbours_k < 3 {
                return Err(Error::InvalidSettings(format!(
                    "neighbours_k = {} is too small for normals/covariances; use at least 3",
                    settings.neighbours_k
                )));
            }
            let (raw, hoods) =
                knn_covariances_and_neighbourhoods(&points, settings.neighbours_k.min(n), settings.target_search);
            let (covs, nrms) = regularise_all(&raw);
            let covariances = if settings.covariances { Some(covs) } else { None };
            (Some(nrms), settings.normals, covariances, hoods)
        };
        // The lists' own k-NN tree answers what they cannot; kiddo's only where there is none.
        let listed_tree = neighbourhoods.as_ref().is_some_and(|h| h.tree.is_some());
        let tree = if settings.target_search && !listed_tree { Some(KdTree3::build(&points)?) } else { None };
        let intensity_gradients = match (&intensity, &surface_normals, &neighbourhoods) {
            (Some(i), Some(nm), Some(h)) => Some(photometric::intensity_gradients(&points, nm, i, h)),
            _ => None,
        };
        let normals = surface_normals.filter(|_| keep_normals);
        let hs = match (&cloud.colors, settings.colour) {
            (Some(c), true) => Some(c.par_iter().map(|rgb| hs_disk(*rgb)).collect()),
            _ => None,
        };
        Ok(Self {
            voxel_m: voxel_m.max(0.0),
            points,
            normals,
            covariances,
            hs,
            tree,
            neighbourhoods,
            intensity,
            intensity_gradients,
        })
    }
}

impl PreparedCloud {
    /// Preprocesses `cloud`: drops non-finite points, downsamples, orders, estimates
    /// normals/covariances, converts colours, builds the kd-tree (and the same for each
    /// pyramid level).
    pub fn new(cloud: &PointCloud, settings: &PrepareSettings) -> Result<Self> {
        Self::named(cloud, settings, "cloud")
    }

    /// As [`PreparedCloud::new`], naming the cloud in error messages.
    pub fn named(cloud: &PointCloud, settings: &PrepareSettings, what: &'static str) -> Result<Self> {
        if cloud.is_empty() {
            return Err(Error::EmptyCloud { what });
        }
        check_lengths(cloud, what)?;
        let filtered = finite_only(cloud, what)?;
        let cloud = filtered.as_ref().unwrap_or(cloud);
        // All at one spot (a real cloud differs within its first few points).
        let first = cloud.positions.first().copied();
        if cloud.positions.iter().all(|p| Some(*p) == first) {
            return Err(Error::CoincidentPoints { what });
        }
        let base_voxel = match settings.voxel_m {
            Some(v) if !(v.is_finite() && v > 0.0) => {
                return Err(Error::InvalidSettings(format!("voxel_m = {v} must be positive and finite")));
            }
            Some(v) => v,
            None => 0.0,
        };
        let finest_cloud;
        let finest = if base_voxel > 0.0 {
            finest_cloud = downsample(cloud, base_voxel, settings)?;
            &finest_cloud
        } else {
            cloud
        };
        let mut levels = vec![Level::new(finest, base_voxel, settings, what)?];
        let mut factors: Vec<f32> = settings.pyramid_factors.iter().copied().filter(|f| *f > 1.0).collect();
        factors.sort_by(|a, b| a.total_cmp(b));
        let reference = if base_voxel > 0.0 { base_voxel } else { 0.01 };
        for f in factors {
            let coarse = downsample(cloud, reference * f, settings)?;
            if coarse.len() < MIN_POINTS {
                break;
            }
            levels.push(Level::new(&coarse, reference * f, settings, what)?);
        }
        Ok(Self { levels })
    }

    /// Makes a cloud prepared without [`PrepareSettings::target_search`] usable as a target: builds
    /// the kd-tree of every level that lacks one (no neighbour lists: its searches all go to the
    /// tree; and no intensity gradients, so it cannot be the target of a photometric term). For
    /// a source that turns out to be needed as a target later (the odometry's keyframes).
    pub fn build_trees(&mut self) -> Result<()> {
        for level in &mut self.levels {
            if level.tree.is_none() && level.neighbourhoods.as_ref().is_none_or(|h| h.tree.is_none()) {
                level.tree = Some(KdTree3::build(&level.points)?);
            }
        }
        Ok(())
    }

    /// The finest level.
    pub fn finest(&self) -> &Level {
        // `levels` is never empty: `new` always pushes the finest level.
        &self.levels[0]
    }

    /// All levels, finest first.
    pub fn levels(&self) -> &[Level] {
        &self.levels
    }

    /// Positions of the finest level.
    pub fn points(&self) -> &[Point3<f32>] {
        &self.finest().points
    }

    /// Number of points of the finest level.
    pub fn len(&self) -> usize {
        self.finest().points.len()
    }

    /// Whether the finest level is empty (never true for a prepared cloud).
    pub fn is_empty(&self) -> bool {
        self.finest().points.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_radix_sort_orders_pairs_as_sort_unstable_does() {
        let mut state = 12345u64;
        for (n, bits) in [(0usize, 8u32), (1, 8), (5000, 20), (3000, 63), (777, 1)] {
            let pairs: Vec<(u64, usize)> = (0..n)
                .map(|i| {
                    state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                    ((state >> 1) >> (63 - bits), i)
                })
                .collect();
            let mut want = pairs.clone();
            want.sort_unstable();
            assert_eq!(radix_sorted(pairs), want, "n {n} bits {bits}");
        }
    }
}
