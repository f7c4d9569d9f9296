//! Times one whole registration call (downsampling, normals/covariances, kd-trees, ICP)
//! and prints JSON: `{"ms": median, "transform": [16 row-major], ...}`.
//!
//! `register_bench SOURCE.ply TARGET.ply --voxel 0.25 --method gicp --threads 1 [--repeat 5]
//!  [--max-corr 1.0] [--init 16 numbers] [--inits FILE] [--max-iterations 20]
//!  [--rotation-eps-deg 0.1] [--translation-eps 0.001]` (with `--inits`, one registration per
//!  line of 16 row-major numbers, printing one transform per line of the JSON list). The
//!  defaults of the last three are the peers' convergence criteria; `--voxel 0` keeps every point.

use nalgebra::{Isometry3, Matrix4, Rotation3, Translation3};
use slam_icp::{Method, PrepareSettings, RegistrationSettings, register_clouds};
use std::path::Path;
use std::time::Instant;

fn parse_matrix(values: &[f64]) -> Result<Isometry3<f64>, String> {
    if values.len() != 16 {
        return Err(format!("a transform needs 16 numbers, got {}", values.len()));
    }
    let m = Matrix4::from_row_slice(values);
    let r = Rotation3::from_matrix(&m.fixed_view::<3, 3>(0, 0).into_owned());
    Ok(Isometry3::from_parts(Translation3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)]), r.into()))
}

fn row_major(t: &Isometry3<f64>) -> Vec<f64> {
    let m = t.to_homogeneous();
    (0..16).map(|i| m[(i / 4, i % 4)]).collect()
}

fn run() -> Result<(), String> {
    let args: Vec<String> = std::env::args().collect();
    if args.len() < 3 {
        return Err("usage: register_bench SOURCE TARGET [--voxel m] [--method p2p_svd|p2p_gn|plane|gicp] ...".into());
    }
    let mut voxel = 0.25f32;
    let mut method = Method::Gicp;
    let mut threads = 1usize;
    let mut repeat = 5usize;
    let mut max_corr = 1.0f64;
    let mut inits = vec![Isometry3::identity()];
    let mut approx = false;
    let mut max_iterations = 20usize;
    let mut rotation_eps_deg = 0.1f64;
    let mut translation_eps = 1e-3f64;
    let mut i = 3;
    while i < args.len() {
        let val = |k: usize| args.get(k).cloned().ok_or_else(|| format!("missing value after {}", args[i]));
        match args[i].as_str() {
            "--approx" => {
                approx = true;
                i += 1;
                continue;
            }
            "--voxel" => voxel = val(i + 1)?.parse().map_err(|e| format!("{e}"))?,
            "--threads" => threads = val(i + 1)?.parse().map_err(|e| format!("{e}"))?,
            "--repeat" => repeat = val(i + 1)?.parse().map_err(|e| format!("{e}"))?,
            "--max-corr" => max_corr = val(i + 1)?.parse().map_err(|e| format!("{e}"))?,
            "--max-iterations" => max_iterations = val(i + 1)?.parse().map_err(|e| format!("{e}"))?,
            "--rotation-eps-deg" => rotation_eps_deg = val(i + 1)?.parse().map_err(|e| format!("{e}"))?,
            "--translation-eps" => translation_eps = val(i + 1)?.parse().map_err(|e| format!("{e}"))?,
            "--method" => {
                method = match val(i + 1)?.as_str() {
                    "p2p_svd" => Method::PointToPointSvd,
                    "p2p_gn" => Method::PointToPointGaussNewton,
                    "plane" => Method::PointToPlane,
                    "gicp" => Method::Gicp,
                    m => return Err(format!("unknown method {m}")),
                }
            }
            "--init" => {
                let v: Vec<f64> = val(i + 1)?.split(',').filter_map(|s| s.trim().parse().ok()).collect();
                inits = vec![parse_matrix(&v)?];
            }
            "--inits" => {
                let text = std::fs::read_to_string(val(i + 1)?).map_err(|e| format!("{e}"))?;
                inits = text
                    .lines()
                    .filter(|l| !l.trim().is_empty())
                    .map(|l| parse_matrix(&l.split_whitespace().filter_map(|s| s.parse().ok()).collect::<Vec<f64>>()))
                    .collect::<Result<_, _>>()?;
                repeat = 1;
            }
            other => return Err(format!("unknown argument {other}")),
        }
        i += 2;
    }
    let read = |p: &str| slam_cloud::io::read_ply(Path::new(p)).map_err(|e| format!("{p}: {e}"));
    let source = read(&args[1])?;
    let target = read(&args[2])?;
    let geometry = !matches!(method, Method::PointToPointSvd | Method::PointToPointGaussNewton);
    let prep = PrepareSettings {
        voxel_m: (voxel > 0.0).then_some(voxel),
        normals: geometry,
        covariances: method == Method::Gicp,
        colour: false,
        ..PrepareSettings::default()
    };
    let settings = RegistrationSettings {
        method,
        max_correspondence_m: max_corr,
        max_iterations,
        rotation_eps_rad: rotation_eps_deg.to_radians(),
        translation_eps_m: translation_eps,
        approximate_nn: approx,
        ..RegistrationSettings::default()
    };
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().map_err(|e| format!("{e}"))?;
    pool.install(|| {
        let mut times = Vec::new();
        let mut outputs = Vec::new();
        for init in &inits {
            for _ in 0..repeat.max(1) {
                let t0 = Instant::now();
                let reg = register_clouds(&source, &target, init, &prep, &settings).map_err(|e| format!("{e}"))?;
                times.push(t0.elapsed().as_secs_f64() * 1e3);
                if outputs.len() < inits.len() && times.len() % repeat.max(1) == 1 % repeat.max(1) {
                    outputs.push(reg);
                }
            }
        }
        times.sort_by(|a, b| a.total_cmp(b));
        let median = times.get(times.len() / 2).copied().unwrap_or(f64::NAN);
        // The shared machine only ever adds time: the fastest call is the steadiest A/B measure.
        let fastest = times.first().copied().unwrap_or(f64::NAN);
        let transforms: Vec<Vec<f64>> = outputs.iter().map(|r| row_major(&r.T_target_source)).collect();
        let json = serde_json::json!({
            "ms": median,
            "min_ms": fastest,
            "transform": transforms.first(),
            "transforms": transforms,
            "iterations": outputs.first().map(|r| r.iterations),
            "fitness": outputs.first().map(|r| r.fitness),
            "degenerate": outputs.first().map(|r| r.degenerate),
        });
        println!("{json}");
        Ok(())
    })
}

fn main() {
    if let Err(e) = run() {
        eprintln!("register_bench: {e}");
        std::process::exit(1);
    }
}
