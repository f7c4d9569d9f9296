//! Times the cloud operations on synthetic clouds or on PLY files and prints one JSON object.
//!
//! Usage: `cloud_timings [--threads N] [--repeats R] [--voxel M] [--knn K] [--best] [FILE.ply ...]`
//! (`--best`: report the fastest run rather than the median).
//! Without files it uses a synthetic 100k-point cloud for voxels and a 50k one for normals.

use std::time::Instant;

use nalgebra::Point3;
use slam_cloud::{PointCloud, VoxelMode, estimate_normals, voxel_downsample};

fn synthetic(n: usize) -> PointCloud {
    // A wavy surface sampled on a jittered grid, like one range image.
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

/// Median (or, with `--best`, minimum) wall time in milliseconds of `repeats` runs of `f`.
fn median_ms(repeats: usize, mut f: impl FnMut()) -> f64 {
    let mut times: Vec<f64> = (0..repeats.max(1))
        .map(|_| {
            let t = Instant::now();
            f();
            t.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    times.sort_by(f64::total_cmp);
    if BEST.load(std::sync::atomic::Ordering::Relaxed) { times[0] } else { times[times.len() / 2] }
}

/// Report the fastest run instead of the median (a shared machine's best case).
static BEST: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let (mut threads, mut repeats, mut voxel_m, mut knn) = (0usize, 15usize, 0.05f32, 20usize);
    let mut files = Vec::new();
    while let Some(a) = args.next() {
        match a.as_str() {
            "--threads" => threads = args.next().ok_or("--threads N")?.parse()?,
            "--repeats" => repeats = args.next().ok_or("--repeats R")?.parse()?,
            "--voxel" => voxel_m = args.next().ok_or("--voxel M")?.parse()?,
            "--knn" => knn = args.next().ok_or("--knn K")?.parse()?,
            "--best" => BEST.store(true, std::sync::atomic::Ordering::Relaxed),
            _ => files.push(a),
        }
    }
    if threads > 0 {
        rayon::ThreadPoolBuilder::new().num_threads(threads).build_global()?;
    }
    let clouds: Vec<(String, PointCloud)> = if files.is_empty() {
        vec![("synthetic_100k".into(), synthetic(100_000)), ("synthetic_50k".into(), synthetic(50_000))]
    } else {
        files
            .iter()
            .map(|f| Ok((f.clone(), slam_cloud::io::read_cloud(std::path::Path::new(f))?)))
            .collect::<Result<_, slam_cloud::Error>>()?
    };
    let mut rows = Vec::new();
    for (name, cloud) in &clouds {
        let mut voxel_out = 0;
        let voxel_ms = median_ms(repeats, || {
            voxel_out = voxel_downsample(cloud, voxel_m, VoxelMode::Centroid).map_or(0, |c| c.len());
        });
        let mut c = cloud.clone();
        let normals_ms = median_ms(repeats, || {
            let _ = estimate_normals(&mut c, knn, Point3::origin());
        });
        let mut kept = 0;
        let sor_ms = median_ms(repeats, || {
            kept = slam_cloud::outliers::statistical_outlier_indices(cloud, knn, 2.0).map_or(0, |k| k.len());
        });
        rows.push(format!(
            "{{\"cloud\":{name:?},\"points\":{},\"voxel_m\":{voxel_m},\"voxel_points\":{voxel_out},\"voxel_ms\":{voxel_ms:.4},\"normals_knn\":{knn},\"normals_ms\":{normals_ms:.4},\"sor_kept\":{kept},\"sor_ms\":{sor_ms:.4}}}",
            cloud.len()
        ));
    }
    let rig = slam_camera::StereoRig::new(500.0, 500.0, 319.5, 239.5, 0.12, 640, 480)?;
    let data = (0..640 * 480).map(|i| if i % 10 == 0 { f32::NAN } else { 5.0 + (i % 551) as f32 * 0.1 }).collect();
    let disparity = slam_disparity::DisparityImage { width: 640, height: 480, data_px: data };
    let mut disp_points = 0;
    let disparity_ms = median_ms(repeats, || {
        disp_points = slam_cloud::from_disparity(&disparity, &rig, None, &Default::default()).map_or(0, |c| c.len());
    });
    println!(
        "{{\"threads\":{},\"disparity_640x480_ms\":{disparity_ms:.4},\"disparity_points\":{disp_points},\"results\":[{}]}}",
        rayon::current_num_threads(),
        rows.join(",")
    );
    Ok(())
}
