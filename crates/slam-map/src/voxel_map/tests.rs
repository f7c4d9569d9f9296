//! Voxel map tests: merging, bounded memory, isolated-voxel filtering, colours.

use nalgebra::{Isometry3, Point3};
use slam_cloud::PointCloud;

use super::*;

/// A 1 m x 1 m wall at z = 2 sampled every 4 cm (beyond the merge distance), coloured by position.
fn wall() -> PointCloud {
    let mut positions = Vec::new();
    let mut colors = Vec::new();
    for i in 0..25 {
        for j in 0..25 {
            positions.push(Point3::new(i as f32 * 0.04 - 0.5, j as f32 * 0.04 - 0.5, 2.0));
            colors.push([(i * 10) as u8, (j * 10) as u8, 100]);
        }
    }
    PointCloud { positions, colors: Some(colors), ..PointCloud::default() }
}

#[test]
fn inserting_the_same_cloud_100_times_keeps_memory_bounded() {
    let mut map = VoxelMap::new(VoxelMapSettings::default()).unwrap();
    let cloud = wall();
    let first = map.insert(&cloud, &Isometry3::identity());
    let (points, voxels, bytes) = (map.point_count(), map.voxel_count(), map.memory_bytes());
    for _ in 1..100 {
        let s = map.insert(&cloud, &Isometry3::identity());
        assert_eq!(s.added, 0, "a repeated frame must merge, not add");
    }
    assert_eq!(map.point_count(), points);
    assert_eq!(map.voxel_count(), voxels);
    assert_eq!(map.memory_bytes(), bytes);
    assert_eq!(map.frame_count(), 100);
    // At most 8 points per 10 cm voxel although some receive 9 samples per frame.
    assert!(points <= voxels * 8 && first.added == points && first.dropped > 0);
    // The exported positions and colours are exactly the originals' averages (identical here).
    let out = map.to_point_cloud(&ExportFilter::default());
    assert_eq!(out.len(), points);
    let colors = out.colors.as_ref().unwrap();
    for (p, c) in out.positions.iter().zip(colors) {
        let i = ((p.x + 0.5) / 0.04).round();
        let j = ((p.y + 0.5) / 0.04).round();
        assert!((p.x - (i * 0.04 - 0.5)).abs() < 1e-6 && (p.y - (j * 0.04 - 0.5)).abs() < 1e-6);
        assert_eq!(*c, [(i * 10.0) as u8, (j * 10.0) as u8, 100]);
    }
}

#[test]
fn duplicates_are_merged_with_averaged_position_and_colour() {
    let settings = VoxelMapSettings { voxel_m: 1.0, max_points_per_voxel: 4, merge_distance_m: 0.05 };
    let mut map = VoxelMap::new(settings).unwrap();
    let a = PointCloud {
        positions: vec![Point3::new(0.50, 0.5, 0.5)],
        colors: Some(vec![[100, 0, 50]]),
        ..Default::default()
    };
    let b = PointCloud {
        positions: vec![Point3::new(0.52, 0.5, 0.5)],
        colors: Some(vec![[200, 10, 51]]),
        ..Default::default()
    };
    map.insert(&a, &Isometry3::identity());
    let s = map.insert(&b, &Isometry3::identity());
    assert_eq!(s.merged, 1);
    let out = map.to_point_cloud(&ExportFilter::default());
    assert_eq!(out.len(), 1);
    assert!((out.positions[0].x - 0.51).abs() < 1e-6);
    assert_eq!(out.colors.unwrap()[0], [150, 5, 51]); // (50.5 rounds up)
    // A point in the same voxel but farther than the merge distance is kept separately.
    let c = PointCloud::from_positions(vec![Point3::new(0.9, 0.9, 0.9)]);
    assert_eq!(map.insert(&c, &Isometry3::identity()).added, 1);
    assert_eq!(map.point_count(), 2);
}

#[test]
fn pose_moves_the_points_into_the_world() {
    let mut map = VoxelMap::new(VoxelMapSettings::default()).unwrap();
    let cloud = PointCloud::from_positions(vec![Point3::new(0.0, 0.0, 1.0)]);
    let pose = Isometry3::translation(10.0, 0.0, 0.0)
        * Isometry3::rotation(nalgebra::Vector3::y() * std::f64::consts::FRAC_PI_2);
    map.insert(&cloud, &pose);
    map.insert(&cloud, &pose);
    let out = map.to_point_cloud(&ExportFilter::default());
    // Camera forward (z) turned by +90° about y points along +x.
    assert!((out.positions[0] - Point3::new(11.0, 0.0, 0.0)).norm() < 1e-5);
    assert!(out.colors.is_none());
}

#[test]
fn isolated_single_frame_voxels_are_dropped_on_export() {
    let mut map = VoxelMap::new(VoxelMapSettings::default()).unwrap();
    let cloud = wall();
    map.insert(&cloud, &Isometry3::identity());
    // One stray point far from everything, seen once.
    map.insert(&PointCloud::from_positions(vec![Point3::new(5.0, 5.0, 5.0)]), &Isometry3::identity());
    let out = map.to_point_cloud(&ExportFilter::default());
    assert_eq!(out.len(), map.point_count() - 1, "only the stray point goes");
    assert!(out.positions.iter().all(|p| p.z < 3.0));
    // Without the neighbour test the single-frame wall would go too (edges and corners).
    let strict = map.to_point_cloud(&ExportFilter { min_observations: 2, min_neighbours: 27 });
    assert!(strict.is_empty());
    assert_eq!(map.to_point_cloud(&ExportFilter { min_observations: 1, min_neighbours: 27 }).len(), map.point_count());
}

#[test]
fn bad_settings_and_points_are_rejected() {
    assert!(VoxelMap::new(VoxelMapSettings { voxel_m: 0.0, ..Default::default() }).is_err());
    assert!(VoxelMap::new(VoxelMapSettings { max_points_per_voxel: 0, ..Default::default() }).is_err());
    let mut map = VoxelMap::new(VoxelMapSettings::default()).unwrap();
    let s = map.insert(&PointCloud::from_positions(vec![Point3::new(f32::NAN, 0.0, 0.0)]), &Isometry3::identity());
    assert_eq!((s.added, s.dropped, map.point_count()), (0, 1, 0));
}
