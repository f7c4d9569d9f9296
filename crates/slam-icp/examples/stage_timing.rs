//! Per-stage timings of one registration of a PLY pair (single thread):
//! `stage_timing SOURCE TARGET [VOXEL] [ANDERSON_DEPTH]`.

use slam_icp::{Method, PrepareSettings, PreparedCloud, RegistrationSettings, register};
use std::path::Path;
use std::time::Instant;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let (Some(src), Some(tgt)) = (args.get(1), args.get(2)) else { return };
    let voxel: f32 = args.get(3).and_then(|v| v.parse().ok()).unwrap_or(0.25);
    let anderson_depth: usize = args.get(4).and_then(|v| v.parse().ok()).unwrap_or(0);
    let source = slam_cloud::io::read_ply(Path::new(src)).unwrap_or_else(|e| panic!("{e}"));
    let target = slam_cloud::io::read_ply(Path::new(tgt)).unwrap_or_else(|e| panic!("{e}"));
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap_or_else(|e| panic!("{e}"));
    pool.install(|| {
        for _ in 0..3 {
            let t = Instant::now();
            let ds = slam_cloud::voxel::voxel_downsample(&source, voxel, slam_cloud::voxel::VoxelMode::Centroid)
                .unwrap_or_else(|e| panic!("{e}"));
            let t_voxel = t.elapsed().as_secs_f64() * 1e3;
            let t = Instant::now();
            let bare = PrepareSettings { normals: false, covariances: false, ..PrepareSettings::default() };
            let _ = PreparedCloud::new(&ds, &bare).unwrap_or_else(|e| panic!("{e}"));
            let t_tree = t.elapsed().as_secs_f64() * 1e3;
            let t = Instant::now();
            let _ = PreparedCloud::new(&ds, &PrepareSettings::default()).unwrap_or_else(|e| panic!("{e}"));
            let t_full = t.elapsed().as_secs_f64() * 1e3;
            let prep = PrepareSettings { voxel_m: Some(voxel), ..PrepareSettings::default() };
            let s = PreparedCloud::new(&source, &prep).unwrap_or_else(|e| panic!("{e}"));
            let g = PreparedCloud::new(&target, &prep).unwrap_or_else(|e| panic!("{e}"));
            let mut line = format!(
                "{} pts: voxel {t_voxel:.1} ms, order+tree {t_tree:.1} ms, +cov/normals {t_full:.1} ms;",
                ds.len()
            );
            for m in [Method::PointToPointSvd, Method::PointToPointGaussNewton, Method::PointToPlane, Method::Gicp] {
                let st = RegistrationSettings {
                    method: m,
                    max_iterations: 20,
                    rotation_eps_rad: 0.1f64.to_radians(),
                    translation_eps_m: 1e-3,
                    anderson_depth,
                    ..RegistrationSettings::default()
                };
                let t = Instant::now();
                let r = register(&s, &g, &nalgebra::Isometry3::identity(), &st).unwrap_or_else(|e| panic!("{e}"));
                line += &format!(" {} {:.1} ms/{} it", m.name(), t.elapsed().as_secs_f64() * 1e3, r.iterations);
            }
            println!("{line}");
        }
    });
}
