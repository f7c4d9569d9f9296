//! Error vs the Velodyne reference for each rejection stage / kernel (voxel from argv, default 0.25).

use nalgebra::{Isometry3, Matrix4, Rotation3, Translation3};
use slam_icp::{Method, PrepareSettings, PreparedCloud, RegistrationSettings, Rejection, RobustKernel, register};
use std::path::Path;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let Some(dir) = args.get(1) else { return };
    let voxel: f32 = args.get(2).and_then(|v| v.parse().ok()).unwrap_or(0.25);
    let dir = Path::new(dir);
    let read = |f: &str| slam_cloud::io::read_ply(&dir.join(f)).unwrap_or_else(|e| panic!("{e}"));
    let text = std::fs::read_to_string(dir.join("T_target_source.txt")).unwrap_or_default();
    let v: Vec<f64> = text.split_whitespace().filter_map(|s| s.parse().ok()).collect();
    if v.len() < 16 {
        return;
    }
    let m = Matrix4::from_row_slice(&v[..16]);
    let reference = Isometry3::from_parts(
        Translation3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)]),
        Rotation3::from_matrix(&m.fixed_view::<3, 3>(0, 0).into_owned()).into(),
    );
    let prep = PrepareSettings { voxel_m: Some(voxel), ..PrepareSettings::default() };
    let s = PreparedCloud::new(&read("source.ply"), &prep).unwrap_or_else(|e| panic!("{e}"));
    let t = PreparedCloud::new(&read("target.ply"), &prep).unwrap_or_else(|e| panic!("{e}"));
    let variants: Vec<(&str, Rejection, RobustKernel)> = vec![
        ("none", Rejection::default(), RobustKernel::None),
        ("trimmed 10%", Rejection { trimmed_fraction: Some(0.1), ..Rejection::default() }, RobustKernel::None),
        ("normals 30deg", Rejection { normal_max_angle_rad: Some(0.52), ..Rejection::default() }, RobustKernel::None),
        ("huber 0.1", Rejection::default(), RobustKernel::Huber(0.1)),
        ("cauchy 0.1", Rejection::default(), RobustKernel::Cauchy(0.1)),
        ("geman 0.2", Rejection::default(), RobustKernel::GemanMcClure(0.2)),
        ("tukey 0.5", Rejection::default(), RobustKernel::Tukey(0.5)),
    ];
    for method in [Method::PointToPointSvd, Method::PointToPlane, Method::Gicp] {
        for (name, rejection, kernel) in &variants {
            let st = RegistrationSettings {
                method,
                rejection: *rejection,
                kernel: *kernel,
                max_iterations: 60,
                ..RegistrationSettings::default()
            };
            let r = register(&s, &t, &Isometry3::identity(), &st).unwrap_or_else(|e| panic!("{e}"));
            let d = reference.inverse() * r.T_target_source;
            println!(
                "| {} | {name} | {:.3} | {:.4} | {} |",
                method.name(),
                d.rotation.angle().to_degrees(),
                d.translation.vector.norm(),
                r.iterations
            );
        }
    }
}
