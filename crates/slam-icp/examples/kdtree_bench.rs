//! Neighbour-search timings on one thread, as one JSON object: kiddo (the registration's 1-NN
//! tree, `KdTree3`) and slam-cloud's `KnnTree` (covariances and normals), on the points of a PLY
//! file queried with the points of another (both optionally voxel-downsampled first).
//!
//! Usage: `kdtree_bench POINTS.ply QUERIES.ply [--voxel M] [--k K] [--repeats R]`
//! (`benches/kdtree_peers.py` runs it next to small_gicp's KdTree on the same files).

use std::path::Path;
use std::time::Instant;

use nalgebra::Point3;
use slam_cloud::{KnnBuffer, KnnTree, PointCloud, VoxelMode, voxel_downsample};
use slam_icp::KdTree3;

/// Fastest of `repeats` runs of `f`, milliseconds.
fn best_ms(repeats: usize, mut f: impl FnMut()) -> f64 {
    (0..repeats.max(1))
        .map(|_| {
            let t = Instant::now();
            f();
            t.elapsed().as_secs_f64() * 1e3
        })
        .fold(f64::INFINITY, f64::min)
}

fn load(path: &str, voxel_m: f32) -> Result<Vec<Point3<f32>>, Box<dyn std::error::Error>> {
    let cloud: PointCloud = slam_cloud::io::read_cloud(Path::new(path))?;
    let cloud = if voxel_m > 0.0 { voxel_downsample(&cloud, voxel_m, VoxelMode::Centroid)? } else { cloud };
    Ok(cloud.positions)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let opt = |name: &str| args.iter().position(|a| a == name).and_then(|i| args.get(i + 1));
    let (Some(points_path), Some(queries_path)) = (args.first(), args.get(1)) else {
        return Err("usage: kdtree_bench POINTS.ply QUERIES.ply [--voxel M] [--k K] [--repeats R]".into());
    };
    let voxel_m: f32 = opt("--voxel").map_or(Ok(0.0), |v| v.parse())?;
    let k: usize = opt("--k").map_or(Ok(10), |v| v.parse())?;
    let repeats: usize = opt("--repeats").map_or(Ok(7), |v| v.parse())?;
    let points = load(points_path, voxel_m)?;
    let queries = load(queries_path, voxel_m)?;
    let query_arrays: Vec<[f32; 3]> = queries.iter().map(|p| [p.x, p.y, p.z]).collect();
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build()?;
    pool.install(|| -> Result<(), Box<dyn std::error::Error + Send + Sync>> {
        let kiddo = KdTree3::build(&points)?;
        let knn = KnnTree::build(&points)?;
        let kiddo_build_ms = best_ms(repeats, || {
            let _ = KdTree3::build(&points);
        });
        let mut checksum = 0.0f64;
        let kiddo_nn_ms = best_ms(repeats, || {
            checksum += query_arrays.iter().map(|q| f64::from(kiddo.nearest(q).1)).sum::<f64>();
        });
        let knn_build_ms = best_ms(repeats, || {
            let _ = KnnTree::build(&points);
        });
        let (mut buf, mut out) = (KnnBuffer::with_capacity(k), Vec::with_capacity(k));
        let knn_nn_ms = best_ms(repeats, || {
            for q in &queries {
                knn.knn_into(q, 1, &mut buf, &mut out);
                checksum += out.first().map_or(0.0, |n| f64::from(n.distance_sq_m2));
            }
        });
        let knn_k_ms = best_ms(repeats, || {
            for q in &queries {
                knn.knn_into(q, k, &mut buf, &mut out);
                checksum += out.last().map_or(0.0, |n| f64::from(n.distance_sq_m2));
            }
        });
        let knn_all_ms = best_ms(repeats, || {
            let far = knn.map_all(k, 0.0f32, |_, nbrs| {
                nbrs.iter().map(|n| n.distance_sq_m2).fold(0.0, f32::max)
            });
            checksum += far.iter().map(|&d| f64::from(d)).sum::<f64>();
        });
        println!(
            "{{\"points\":{},\"queries\":{},\"k\":{k},\"kiddo_build_ms\":{kiddo_build_ms:.3},\"kiddo_nn_ms\":{kiddo_nn_ms:.3},\"knn_tree_build_ms\":{knn_build_ms:.3},\"knn_tree_nn_ms\":{knn_nn_ms:.3},\"knn_tree_knn_ms\":{knn_k_ms:.3},\"knn_tree_self_knn_ms\":{knn_all_ms:.3},\"checksum\":{checksum:.3}}}",
            points.len(),
            queries.len()
        );
        Ok(())
    })
    .map_err(|e| -> Box<dyn std::error::Error> { e })
}
