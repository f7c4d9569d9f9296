//! Local map of recent points for scan-to-map registration: a voxel hash with a bounded
//! number of points per voxel, from which voxels far from the current pose are removed.

use nalgebra::{Isometry3, Point3};
use serde::Serialize;
use slam_cloud::PointCloud;

use crate::error::{Error, Result};
use crate::voxel_key::{VoxelHashMap, voxel_key};

/// Settings of the local map.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LocalMapSettings {
    /// Voxel edge length, metres.
    pub voxel_m: f32,
    /// Most points kept per voxel (later points are dropped once full).
    pub max_points_per_voxel: usize,
    /// A new point closer than this to a stored point of its voxel is dropped, metres.
    pub min_point_spacing_m: f32,
    /// Voxels whose first point lies farther than this from the current position are removed,
    /// metres.
    pub max_distance_m: f32,
}

impl Default for LocalMapSettings {
    fn default() -> Self {
        Self { voxel_m: 0.5, max_points_per_voxel: 20, min_point_spacing_m: 0.05, max_distance_m: 60.0 }
    }
}

/// Points of one voxel with their colours.
#[derive(Debug, Clone, Default)]
struct Bucket {
    positions: Vec<Point3<f32>>,
    colors: Vec<[u8; 3]>,
}

/// The local map (world frame).
#[derive(Debug, Clone)]
pub struct LocalMap {
    settings: LocalMapSettings,
    inv_voxel_m: f32,
    voxels: VoxelHashMap<Bucket>,
    has_color: bool,
    points: usize,
}

impl LocalMap {
    /// An empty local map; errors on non-positive sizes.
    pub fn new(settings: LocalMapSettings) -> Result<Self> {
        if !(settings.voxel_m.is_finite() && settings.voxel_m > 0.0) {
            return Err(Error::setting(
                "voxel_m",
                format!("must be a positive length in metres, got {}", settings.voxel_m),
            ));
        }
        if settings.max_points_per_voxel == 0 {
            return Err(Error::setting("max_points_per_voxel", "must be at least 1"));
        }
        if settings.max_distance_m.is_nan()
            || settings.max_distance_m <= 0.0
            || settings.min_point_spacing_m.is_nan()
            || settings.min_point_spacing_m < 0.0
        {
            return Err(Error::setting(
                "max_distance_m / min_point_spacing_m",
                "must be positive / non-negative metres",
            ));
        }
        Ok(Self {
            settings,
            inv_voxel_m: 1.0 / settings.voxel_m,
            voxels: VoxelHashMap::default(),
            has_color: true,
            points: 0,
        })
    }

    /// The settings.
    pub fn settings(&self) -> &LocalMapSettings {
        &self.settings
    }

    /// Number of stored points.
    pub fn len(&self) -> usize {
        self.points
    }

    /// Whether the map holds no points.
    pub fn is_empty(&self) -> bool {
        self.points == 0
    }

    /// Number of occupied voxels.
    pub fn voxel_count(&self) -> usize {
        self.voxels.len()
    }

    /// Removes every point.
    pub fn clear(&mut self) {
        self.voxels.clear();
        self.points = 0;
        self.has_color = true;
    }

    /// Adds `cloud` (camera frame) at camera-to-world pose `T_world_cloud`; non-finite points
    /// are skipped. Returns the number of points added.
    #[allow(non_snake_case)]
    pub fn insert(&mut self, cloud: &PointCloud, T_world_cloud: &Isometry3<f64>) -> usize {
        let t: Isometry3<f32> = nalgebra::convert(*T_world_cloud);
        let colors = cloud.colors.as_deref().filter(|c| c.len() == cloud.positions.len());
        if colors.is_none() && !cloud.is_empty() {
            self.has_color = false;
        }
        let spacing_sq = self.settings.min_point_spacing_m * self.settings.min_point_spacing_m;
        let mut added = 0;
        for (i, p) in cloud.positions.iter().enumerate() {
            let pw = t * p;
            if !(pw.x.is_finite() && pw.y.is_finite() && pw.z.is_finite()) {
                continue;
            }
            let bucket = self.voxels.entry(voxel_key(&pw, self.inv_voxel_m)).or_default();
            if bucket.positions.len() >= self.settings.max_points_per_voxel
                || bucket.positions.iter().any(|q| (q - pw).norm_squared() < spacing_sq)
            {
                continue;
            }
            bucket.positions.push(pw);
            bucket.colors.push(colors.and_then(|c| c.get(i)).copied().unwrap_or([128, 128, 128]));
            added += 1;
        }
        self.points += added;
        added
    }

    /// Removes voxels whose first point is farther than `max_distance_m` from `position_world`.
    pub fn remove_far(&mut self, position_world: &Point3<f64>) {
        let c: Point3<f32> = nalgebra::convert(*position_world);
        let max_sq = self.settings.max_distance_m * self.settings.max_distance_m;
        let mut removed = 0;
        self.voxels.retain(|_, b| {
            let keep = b.positions.first().is_some_and(|p| (p - c).norm_squared() <= max_sq);
            if !keep {
                removed += b.positions.len();
            }
            keep
        });
        self.points -= removed;
    }

    /// Inserts the frame and drops voxels out of range of its pose: one odometry update.
    #[allow(non_snake_case)]
    pub fn update(&mut self, cloud: &PointCloud, T_world_cloud: &Isometry3<f64>) -> usize {
        let added = self.insert(cloud, T_world_cloud);
        self.remove_far(&Point3::from(T_world_cloud.translation.vector));
        added
    }

    /// The stored points as a world-frame cloud (colours when every inserted cloud had them).
    pub fn to_point_cloud(&self) -> PointCloud {
        let mut positions = Vec::with_capacity(self.points);
        let mut colors = Vec::with_capacity(if self.has_color { self.points } else { 0 });
        for b in self.voxels.values() {
            positions.extend_from_slice(&b.positions);
            if self.has_color {
                colors.extend_from_slice(&b.colors);
            }
        }
        let mut cloud = PointCloud::from_positions(positions);
        if self.has_color && !cloud.is_empty() {
            cloud.colors = Some(colors);
        }
        cloud
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn line(n: usize, spacing: f32, z: f32) -> PointCloud {
        PointCloud::from_positions((0..n).map(|k| Point3::new(k as f32 * spacing, 0.0, z)).collect())
    }

    #[test]
    fn bounded_points_per_voxel_and_spacing() {
        let s = LocalMapSettings {
            voxel_m: 1.0,
            max_points_per_voxel: 3,
            min_point_spacing_m: 0.05,
            max_distance_m: 100.0,
        };
        let mut map = LocalMap::new(s).unwrap();
        // 10 points 2 cm apart inside one voxel: the 5 cm spacing keeps x = 0, 6, 12, 18 cm, the cap 3.
        let cloud = line(10, 0.02, 0.5);
        assert_eq!(map.insert(&cloud, &Isometry3::identity()), 3);
        for _ in 0..50 {
            assert_eq!(map.insert(&cloud, &Isometry3::identity()), 0);
        }
        assert_eq!(map.len(), 3);
        let dense = line(100, 0.2, 0.5); // 20 m, 5 points per 1 m voxel
        map.insert(&dense, &Isometry3::identity());
        assert!(map.len() <= 3 * map.voxel_count());
    }

    #[test]
    fn far_voxels_are_removed() {
        let s =
            LocalMapSettings { voxel_m: 1.0, max_points_per_voxel: 5, min_point_spacing_m: 0.0, max_distance_m: 10.0 };
        let mut map = LocalMap::new(s).unwrap();
        map.insert(&line(30, 1.0, 0.5), &Isometry3::identity()); // x = 0..29
        assert_eq!(map.len(), 30);
        map.remove_far(&Point3::new(25.0, 0.0, 0.0));
        // Points with |x - 25| <= sqrt(100 - 0.25): x = 16..29.
        let cloud = map.to_point_cloud();
        assert_eq!(cloud.len(), 14);
        assert!(cloud.positions.iter().all(|p| p.x >= 15.5));
        assert!(cloud.colors.is_none());
        map.clear();
        assert!(map.is_empty());
    }
}
