//! Kd-tree build + 1-NN on 60k points, and each method on the Velodyne pair (0.25, 0.1 m).

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{Isometry3, Point3};
use slam_icp::{KdTree3, Method, PrepareSettings, RegistrationSettings, register_clouds};
use std::hint::black_box;
use std::path::PathBuf;

fn surface_60k() -> Vec<Point3<f32>> {
    let mut pts = Vec::with_capacity(245 * 245);
    for i in 0..245 {
        for j in 0..245 {
            let (x, y) = (i as f32 * 0.2, j as f32 * 0.2);
            pts.push(Point3::new(x, y, (x * 0.3).sin() * 2.0 + (y * 0.2).cos()));
        }
    }
    pts
}

fn kdtree(c: &mut Criterion) {
    let pts = surface_60k();
    let queries: Vec<[f32; 3]> = pts.iter().map(|p| [p.x + 0.03, p.y - 0.02, p.z + 0.01]).collect();
    c.bench_function("kdtree build 60k", |b| b.iter(|| KdTree3::build(black_box(&pts))));
    let Ok(tree) = KdTree3::build(&pts) else { return };
    c.bench_function("kdtree 1-NN 60k queries", |b| b.iter(|| queries.iter().map(|q| tree.nearest(q).1).sum::<f32>()));
    c.bench_function("kdtree approx 1-NN 60k queries", |b| {
        b.iter(|| queries.iter().map(|q| tree.nearest_approx(q).1).sum::<f32>())
    });
}

fn velodyne(c: &mut Criterion) {
    let dir = std::env::var("SLAM_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|_| PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/data")))
        .join("clouds/velodyne_pair");
    let (Ok(src), Ok(tgt)) =
        (slam_cloud::io::read_ply(&dir.join("source.ply")), slam_cloud::io::read_ply(&dir.join("target.ply")))
    else {
        eprintln!("skipping Velodyne benches: data not found in {}", dir.display());
        return;
    };
    for voxel in [0.25f32, 0.1] {
        for method in [Method::PointToPointSvd, Method::PointToPointGaussNewton, Method::PointToPlane, Method::Gicp] {
            let prep = PrepareSettings { voxel_m: Some(voxel), colour: false, ..PrepareSettings::default() };
            let s = RegistrationSettings {
                method,
                max_iterations: 20,
                rotation_eps_rad: 0.1f64.to_radians(),
                translation_eps_m: 1e-3,
                ..RegistrationSettings::default()
            };
            c.bench_function(&format!("velodyne {} voxel {voxel}", method.name()), |b| {
                b.iter(|| register_clouds(&src, &tgt, &Isometry3::identity(), &prep, &s))
            });
        }
    }
}

#[allow(missing_docs)]
mod group {
    use super::*;
    criterion_group! { name = benches; config = Criterion::default().sample_size(10); targets = kdtree, velodyne }
}
criterion_main!(group::benches);
