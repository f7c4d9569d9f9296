//! Global voxel-hashed map: bounded points per voxel, redundant points merged (positions and
//! colours averaged), isolated voxels dropped on export. Memory grows with the explored
//! volume, not with the number of frames.

use nalgebra::{Isometry3, Point3};
use serde::Serialize;
use slam_cloud::PointCloud;

use crate::error::{Error, Result};
use crate::voxel_key::{VoxelHashMap, VoxelKey, voxel_key};

/// Settings of the global map.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct VoxelMapSettings {
    /// Voxel edge length, metres.
    pub voxel_m: f32,
    /// Most points kept per voxel; further points are merged into the nearest or dropped.
    pub max_points_per_voxel: usize,
    /// A new point closer than this to a stored point of its voxel is averaged into it, metres.
    pub merge_distance_m: f32,
}

impl Default for VoxelMapSettings {
    fn default() -> Self {
        Self { voxel_m: 0.1, max_points_per_voxel: 8, merge_distance_m: 0.03 }
    }
}

/// Which voxels [`VoxelMap::to_point_cloud`] keeps.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ExportFilter {
    /// A voxel seen by at least this many frames is kept.
    pub min_observations: u32,
    /// A voxel seen less often is kept when at least this many of its 26 neighbours are
    /// occupied (0 disables the neighbour test's rescue and keeps everything).
    pub min_neighbours: usize,
}

impl Default for ExportFilter {
    fn default() -> Self {
        Self { min_observations: 2, min_neighbours: 3 }
    }
}

/// One merged map point: running sums so the mean is exact.
#[derive(Debug, Clone, Copy, PartialEq)]
struct MapPoint {
    /// Mean position, metres.
    position: Point3<f32>,
    /// Sum of the colours merged into it.
    color_sum: [u32; 3],
    /// Number of positions merged.
    count: u32,
    /// Number of those that carried a colour.
    color_count: u32,
}

/// One occupied voxel.
#[derive(Debug, Clone, PartialEq)]
struct Voxel {
    points: Vec<MapPoint>,
    /// Number of distinct frames that put a point here.
    observations: u32,
    /// Last frame that touched the voxel (to count each frame once).
    last_frame: u64,
}

/// The global map.
#[derive(Debug, Clone)]
pub struct VoxelMap {
    settings: VoxelMapSettings,
    inv_voxel_m: f32,
    voxels: VoxelHashMap<Voxel>,
    frames: u64,
    points: usize,
}

/// Counters of one [`VoxelMap::insert`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub struct InsertStats {
    /// Points that became new map points.
    pub added: usize,
    /// Points averaged into an existing map point.
    pub merged: usize,
    /// Points dropped (voxel full and no point near, or non-finite).
    pub dropped: usize,
}

impl VoxelMap {
    /// An empty map; errors when the voxel size or bounds are not positive.
    pub fn new(settings: VoxelMapSettings) -> Result<Self> {
        if !(settings.voxel_m.is_finite() && settings.voxel_m > 0.0) {
            return Err(Error::setting(
                "voxel_m",
                format!("must be a positive length in metres, got {}", settings.voxel_m),
            ));
        }
        if settings.max_points_per_voxel == 0 {
            return Err(Error::setting("max_points_per_voxel", "must be at least 1"));
        }
        if !(settings.merge_distance_m.is_finite() && settings.merge_distance_m >= 0.0) {
            return Err(Error::setting("merge_distance_m", "must be a non-negative length in metres"));
        }
        Ok(Self {
            settings,
            inv_voxel_m: 1.0 / settings.voxel_m,
            voxels: VoxelHashMap::default(),
            frames: 0,
            points: 0,
        })
    }

    /// The settings.
    pub fn settings(&self) -> &VoxelMapSettings {
        &self.settings
    }

    /// Number of occupied voxels.
    pub fn voxel_count(&self) -> usize {
        self.voxels.len()
    }

    /// Number of stored (merged) points.
    pub fn point_count(&self) -> usize {
        self.points
    }

    /// Number of frames inserted.
    pub fn frame_count(&self) -> u64 {
        self.frames
    }

    /// Inserts `cloud` (in its camera frame) at camera-to-world pose `T_world_cloud` as one frame.
    #[allow(non_snake_case)]
    pub fn insert(&mut self, cloud: &PointCloud, T_world_cloud: &Isometry3<f64>) -> InsertStats {
        self.frames += 1;
        let frame = self.frames;
        let t: Isometry3<f32> = nalgebra::convert(*T_world_cloud);
        let colors = cloud.colors.as_deref().filter(|c| c.len() == cloud.positions.len());
        let merge_sq = self.settings.merge_distance_m * self.settings.merge_distance_m;
        let max_points = self.settings.max_points_per_voxel;
        let mut stats = InsertStats::default();
        for (i, p) in cloud.positions.iter().enumerate() {
            let pw = t * p;
            if !(pw.x.is_finite() && pw.y.is_finite() && pw.z.is_finite()) {
                stats.dropped += 1;
                continue;
            }
            let color = colors.and_then(|c| c.get(i));
            let voxel = self.voxels.entry(voxel_key(&pw, self.inv_voxel_m)).or_insert_with(|| Voxel {
                points: Vec::with_capacity(1),
                observations: 0,
                last_frame: 0,
            });
            if voxel.last_frame != frame {
                voxel.last_frame = frame;
                voxel.observations += 1;
            }
            let nearest = voxel
                .points
                .iter()
                .enumerate()
                .map(|(i, m)| ((m.position - pw).norm_squared(), i))
                .min_by(|a, b| a.0.total_cmp(&b.0));
            let count = voxel.points.len();
            match nearest {
                Some((d2, i)) if d2 <= merge_sq => {
                    let m = &mut voxel.points[i];
                    m.count += 1;
                    let w = 1.0 / m.count as f32;
                    m.position += (pw - m.position) * w;
                    if let Some(c) = color {
                        for (sum, v) in m.color_sum.iter_mut().zip(c) {
                            *sum += u32::from(*v);
                        }
                        m.color_count += 1;
                    }
                    stats.merged += 1;
                }
                _ if count < max_points => {
                    voxel.points.push(MapPoint {
                        position: pw,
                        color_sum: color.map_or([0; 3], |c| [u32::from(c[0]), u32::from(c[1]), u32::from(c[2])]),
                        count: 1,
                        color_count: u32::from(color.is_some()),
                    });
                    self.points += 1;
                    stats.added += 1;
                }
                _ => stats.dropped += 1,
            }
        }
        stats
    }

    /// Number of occupied voxels among the 26 neighbours of `key`.
    fn occupied_neighbours(&self, key: &VoxelKey) -> usize {
        let mut n = 0;
        for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    if (dx, dy, dz) != (0, 0, 0) {
                        let k = [key[0].saturating_add(dx), key[1].saturating_add(dy), key[2].saturating_add(dz)];
                        n += usize::from(self.voxels.contains_key(&k));
                    }
                }
            }
        }
        n
    }

    /// Whether the voxel passes the export filter.
    fn keep(&self, key: &VoxelKey, voxel: &Voxel, filter: &ExportFilter) -> bool {
        voxel.observations >= filter.min_observations
            || filter.min_neighbours == 0
            || self.occupied_neighbours(key) >= filter.min_neighbours
    }

    /// Occupied voxel keys passing `filter`, with their voxel size: the input of navigation
    /// queries.
    pub fn occupied_keys(&self, filter: &ExportFilter) -> Vec<VoxelKey> {
        let mut keys: Vec<VoxelKey> =
            self.voxels.iter().filter(|(k, v)| self.keep(k, v, filter)).map(|(k, _)| *k).collect();
        keys.sort_unstable();
        keys
    }

    /// The map as a point cloud (mean positions, mean colours when the map saw colour), keeping
    /// voxels that pass `filter`. Output order is sorted by voxel key, so it is deterministic.
    pub fn to_point_cloud(&self, filter: &ExportFilter) -> PointCloud {
        let keys = self.occupied_keys(filter);
        let mut positions = Vec::with_capacity(self.points);
        let mut colors = Vec::with_capacity(self.points);
        let mut any_color = false;
        for key in &keys {
            let Some(voxel) = self.voxels.get(key) else { continue };
            for m in &voxel.points {
                positions.push(m.position);
                if m.color_count > 0 {
                    any_color = true;
                    let c = m.color_count;
                    colors.push([
                        ((m.color_sum[0] + c / 2) / c) as u8,
                        ((m.color_sum[1] + c / 2) / c) as u8,
                        ((m.color_sum[2] + c / 2) / c) as u8,
                    ]);
                } else {
                    colors.push([128, 128, 128]);
                }
            }
        }
        let mut cloud = PointCloud::from_positions(positions);
        if any_color {
            cloud.colors = Some(colors);
        }
        cloud
    }

    /// Axis-aligned bounds of the stored points, metres (`None` when empty).
    pub fn bounds(&self) -> Option<(Point3<f32>, Point3<f32>)> {
        let mut it = self.voxels.values().flat_map(|v| v.points.iter().map(|m| m.position));
        let first = it.next()?;
        Some(it.fold((first, first), |(lo, hi), p| (lo.inf(&p), hi.sup(&p))))
    }

    /// Approximate heap bytes held by the map (voxel table and point storage).
    pub fn memory_bytes(&self) -> usize {
        let entry = std::mem::size_of::<(VoxelKey, Voxel)>() + 1;
        self.voxels.capacity() * entry
            + self.voxels.values().map(|v| v.points.capacity() * std::mem::size_of::<MapPoint>()).sum::<usize>()
    }
}

#[cfg(test)]
mod tests;
