//! `slam-rs register`: align one point cloud onto another.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, bail};
use nalgebra::{Isometry3, Matrix3, Matrix4, Rotation3, Translation3, UnitQuaternion};
use serde_json::json;
use slam_icp::{Method, PrepareSettings, RegistrationSettings, Rejection, prepare_pair, register};

/// Arguments of `slam-rs register`.
#[derive(Debug, clap::Args)]
pub struct RegisterArgs {
    /// The cloud to move (PLY, PCD or XYZ).
    pub source: PathBuf,
    /// The cloud it is aligned onto.
    pub target: PathBuf,
    /// Error metric: `point` (Gauss-Newton point-to-point), `svd` (closed-form point-to-point,
    /// the original method), `plane` (point-to-plane) or `gicp`.
    #[arg(long, value_enum, default_value = "gicp")]
    pub method: MethodArg,
    /// Voxel size for downsampling both clouds, metres (none: use every point).
    #[arg(long)]
    pub voxel: Option<f32>,
    /// Initial guess T_target_source: a text file with a 4x4 (or 3x4) row-major matrix.
    #[arg(long)]
    pub init: Option<PathBuf>,
    /// Reject pairs by hue/saturation difference (the original HSI colour rejection).
    #[arg(long)]
    pub hsi: bool,
    /// Weight of a photometric term (plane and GICP; both clouds need colours): intensities
    /// matched against the target's intensity gradients along its surfaces (0: geometry only).
    #[arg(long, default_value_t = 0.0)]
    pub photometric: f64,
    /// Maximum correspondence distance, metres (default: 5 voxels, or 1 m without --voxel).
    #[arg(long)]
    pub max_correspondence: Option<f64>,
    /// Maximum iterations.
    #[arg(long, default_value_t = 50)]
    pub max_iterations: usize,
    /// Use a coarse-to-fine voxel pyramid (4x, 2x, 1x the voxel).
    #[arg(long)]
    pub pyramid: bool,
    /// Anderson acceleration depth of `point` and `svd` (0: plain iteration, as the original).
    #[arg(long, default_value_t = 3)]
    pub anderson: usize,
    /// Where to write the estimated 4x4 T_target_source.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Write the source, moved by the estimate, to this cloud file.
    #[arg(long)]
    pub apply: Option<PathBuf>,
    /// Print one JSON object instead of text.
    #[arg(long)]
    pub json: bool,
}

/// Registration metrics on the command line.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum MethodArg {
    /// Point-to-point, Gauss-Newton.
    Point,
    /// Point-to-point, closed-form SVD per iteration (the original method).
    Svd,
    /// Point-to-plane.
    Plane,
    /// Generalised ICP.
    Gicp,
}

impl From<MethodArg> for Method {
    fn from(m: MethodArg) -> Self {
        match m {
            MethodArg::Point => Method::PointToPointGaussNewton,
            MethodArg::Svd => Method::PointToPointSvd,
            MethodArg::Plane => Method::PointToPlane,
            MethodArg::Gicp => Method::Gicp,
        }
    }
}

/// Reads a 4x4 or 3x4 row-major rigid transform from a text file.
pub fn read_transform(path: &std::path::Path) -> anyhow::Result<Isometry3<f64>> {
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let values: Vec<f64> = text
        .split_whitespace()
        .map(|t| t.parse::<f64>().with_context(|| format!("{}: '{t}' is not a number", path.display())))
        .collect::<anyhow::Result<_>>()?;
    if values.len() != 16 && values.len() != 12 {
        bail!("{}: expected 16 (4x4) or 12 (3x4) numbers, found {}", path.display(), values.len());
    }
    let r = Matrix3::new(
        values[0], values[1], values[2], values[4], values[5], values[6], values[8], values[9], values[10],
    );
    if (r.determinant() - 1.0).abs() > 1e-3 {
        bail!("{}: the rotation part is not a rotation (det = {:.5})", path.display(), r.determinant());
    }
    let rotation = UnitQuaternion::from_quaternion(
        *UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r)).quaternion(),
    );
    Ok(Isometry3::from_parts(Translation3::new(values[3], values[7], values[11]), rotation))
}

/// Formats a transform as four rows of a 4x4 matrix.
pub fn format_transform(t: &Isometry3<f64>) -> String {
    let m: Matrix4<f64> = t.to_homogeneous();
    (0..4).map(|r| format!("{:.9} {:.9} {:.9} {:.9}\n", m[(r, 0)], m[(r, 1)], m[(r, 2)], m[(r, 3)])).collect()
}

/// Runs `slam-rs register`.
pub fn run(args: RegisterArgs) -> anyhow::Result<()> {
    let source = slam_cloud::io::read_cloud(&args.source)?;
    let target = slam_cloud::io::read_cloud(&args.target)?;
    let init = match &args.init {
        Some(p) => read_transform(p)?,
        None => Isometry3::identity(),
    };
    let method: Method = args.method.into();
    let prepare = PrepareSettings {
        voxel_m: args.voxel,
        normals: matches!(method, Method::PointToPlane) || args.pyramid,
        covariances: matches!(method, Method::Gicp),
        colour: args.hsi,
        photometric: args.photometric > 0.0,
        pyramid_factors: if args.pyramid { vec![4.0, 2.0] } else { Vec::new() },
        ..PrepareSettings::default()
    };
    let settings = RegistrationSettings {
        method,
        max_correspondence_m: args.max_correspondence.unwrap_or(args.voxel.map_or(1.0, |v| 5.0 * f64::from(v))),
        max_iterations: args.max_iterations,
        rejection: Rejection { colour_hs: args.hsi, ..Rejection::default() },
        use_pyramid: args.pyramid,
        anderson_depth: args.anderson,
        photometric_weight: args.photometric,
        ..RegistrationSettings::default()
    };
    let start = Instant::now();
    let (prepared_source, prepared_target) = prepare_pair(&source, &target, &prepare, &settings)?;
    let prepare_ms = start.elapsed().as_secs_f64() * 1e3;
    let result = register(&prepared_source, &prepared_target, &init, &settings)?;
    let total_ms = start.elapsed().as_secs_f64() * 1e3;
    let t = result.T_target_source;
    if let Some(out) = &args.out {
        std::fs::write(out, format_transform(&t)).with_context(|| format!("writing {}", out.display()))?;
    }
    if let Some(apply) = &args.apply {
        let mut moved = source.clone();
        moved.transform(&t);
        slam_cloud::io::write_cloud(apply, &moved)?;
    }
    let m = t.to_homogeneous();
    let rows: Vec<Vec<f64>> = (0..4).map(|r| (0..4).map(|c| m[(r, c)]).collect()).collect();
    let report = json!({
        "source": args.source, "target": args.target, "method": method.name(),
        "source_points": source.len(), "target_points": target.len(),
        "source_points_used": prepared_source.len(), "target_points_used": prepared_target.len(),
        "T_target_source": rows, "iterations": result.iterations, "converged": result.converged,
        "fitness": result.fitness, "rmse_m": result.rmse_m, "inliers": result.inlier_count,
        "degenerate": result.degenerate, "low_fitness": result.low_fitness, "condition_ratio": result.condition_ratio,
        "prepare_ms": prepare_ms, "total_ms": total_ms, "out": args.out, "apply": args.apply,
    });
    if args.json {
        return crate::output::print_json(&report);
    }
    print!("{}", format_transform(&t));
    println!(
        "{}: {} iterations, converged {}, fitness {:.3}, rmse {:.4} m, {} inliers{}{}, {:.1} ms ({:.1} ms preparing)",
        method.name(),
        result.iterations,
        result.converged,
        result.fitness,
        result.rmse_m,
        result.inlier_count,
        if result.degenerate { ", DEGENERATE" } else { "" },
        if result.low_fitness { ", LOW FITNESS" } else { "" },
        total_ms,
        prepare_ms
    );
    Ok(())
}
