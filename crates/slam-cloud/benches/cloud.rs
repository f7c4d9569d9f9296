//! Criterion benchmarks: disparity -> cloud at 640x480, voxel grid on 100k points, normals on 50k.
#![allow(missing_docs)] // criterion_group! generates an undocumented function

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::Point3;
use slam_camera::StereoRig;
use slam_cloud::{DisparityToCloud, PointCloud, VoxelMode, estimate_normals, from_disparity, voxel_downsample};
use slam_disparity::DisparityImage;

/// A jittered wavy surface, like one range image.
fn surface(n: usize) -> PointCloud {
    let side = (n as f64).sqrt().ceil() as usize;
    let positions = (0..n)
        .map(|i| {
            let (u, v) = ((i % side) as f32 / side as f32, (i / side) as f32 / side as f32);
            let jitter = ((i * 2_654_435_761) % 1000) as f32 * 1e-6;
            Point3::new(u * 10.0 - 5.0 + jitter, v * 8.0 - 4.0, 5.0 + (u * 9.0).sin() * 0.3 + (v * 7.0).cos() * 0.2)
        })
        .collect();
    PointCloud::from_positions(positions)
}

fn benches(c: &mut Criterion) {
    let rig = StereoRig::new(500.0, 500.0, 319.5, 239.5, 0.12, 640, 480).unwrap_or_else(|e| panic!("{e}"));
    // 90 % valid disparities between 5 and 60 px.
    let data = (0..640 * 480).map(|i| if i % 10 == 0 { f32::NAN } else { 5.0 + (i % 551) as f32 * 0.1 }).collect();
    let disparity = DisparityImage { width: 640, height: 480, data_px: data };
    let opts = DisparityToCloud::default();
    c.bench_function("from_disparity_640x480", |b| b.iter(|| from_disparity(&disparity, &rig, None, &opts)));
    let cloud = surface(100_000);
    c.bench_function("voxel_centroid_100k_5cm", |b| b.iter(|| voxel_downsample(&cloud, 0.05, VoxelMode::Centroid)));
    c.bench_function("voxel_first_100k_5cm", |b| b.iter(|| voxel_downsample(&cloud, 0.05, VoxelMode::First)));
    let mut small = surface(50_000);
    c.bench_function("normals_50k_knn20", |b| b.iter(|| estimate_normals(&mut small, 20, Point3::origin())));
}

criterion_group! { name = group; config = Criterion::default().sample_size(20); targets = benches }
criterion_main!(group);
