//! Real scans: the Stanford bunny pair (ground truth) and a Velodyne pair (reference).
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail loudly

mod common;

use common::{data_dir, pose_error, random_transform};
use nalgebra::{Isometry3, Matrix4, Quaternion, Rotation3, Translation3, UnitQuaternion};
use slam_icp::{Method, PrepareSettings, PreparedCloud, RegistrationSettings, register};

#[test]
fn bunny_045_onto_000_matches_ground_truth() {
    let Some(data) = data_dir() else { return };
    let dir = data.join("clouds/bunny");
    let source = slam_cloud::io::read_ply(&dir.join("bun045.ply")).unwrap();
    let target = slam_cloud::io::read_ply(&dir.join("bun000.ply")).unwrap();
    // p000 = R(q)^T p045 + t (data README).
    let q = UnitQuaternion::from_quaternion(Quaternion::new(0.955586, 0.00548449, -0.294635, -0.0038555));
    let truth = Isometry3::from_parts(Translation3::new(-0.0520211, -0.000383981, -0.0109223), q.inverse());
    let prep = PrepareSettings { voxel_m: Some(0.001), ..PrepareSettings::default() };
    let s = PreparedCloud::new(&source, &prep).unwrap();
    let t = PreparedCloud::new(&target, &prep).unwrap();
    let init = truth * random_transform(5f64.to_radians(), 0.005, 1);
    for method in [Method::Gicp, Method::PointToPlane] {
        let settings = RegistrationSettings { method, max_correspondence_m: 0.005, ..RegistrationSettings::default() };
        let reg = register(&s, &t, &init, &settings).unwrap();
        let (rot, trans) = pose_error(&reg.T_target_source, &truth);
        eprintln!("bunny {}: {:.4} deg {:.5} m, {} it", method.name(), rot.to_degrees(), trans, reg.iterations);
        assert!(rot.to_degrees() < 0.1 && trans < 0.001, "{method:?}: {rot} rad {trans} m");
        assert!(!reg.degenerate);
    }
}

#[test]
fn velodyne_pair_matches_reference() {
    let Some(data) = data_dir() else { return };
    let dir = data.join("clouds/velodyne_pair");
    let source = slam_cloud::io::read_ply(&dir.join("source.ply")).unwrap();
    let target = slam_cloud::io::read_ply(&dir.join("target.ply")).unwrap();
    let text = std::fs::read_to_string(dir.join("T_target_source.txt")).unwrap();
    let v: Vec<f64> = text.split_whitespace().map(|s| s.parse().unwrap()).collect();
    let m = Matrix4::from_row_slice(&v[..16]);
    let r = Rotation3::from_matrix(&m.fixed_view::<3, 3>(0, 0).into_owned());
    let reference = Isometry3::from_parts(Translation3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)]), r.into());
    let prep = PrepareSettings { voxel_m: Some(0.25), ..PrepareSettings::default() };
    let s = PreparedCloud::new(&source, &prep).unwrap();
    let t = PreparedCloud::new(&target, &prep).unwrap();
    for method in [Method::Gicp, Method::PointToPlane, Method::PointToPointGaussNewton, Method::PointToPointSvd] {
        let settings = RegistrationSettings { method, max_iterations: 60, ..RegistrationSettings::default() };
        let reg = register(&s, &t, &Isometry3::identity(), &settings).unwrap();
        let (rot, trans) = pose_error(&reg.T_target_source, &reference);
        eprintln!("velodyne {}: {:.4} deg {:.4} m, {} it", method.name(), rot.to_degrees(), trans, reg.iterations);
        // Point-to-point on sparse LiDAR rings is biased (rings do not coincide between scans);
        // the plane-based methods must meet the 0.5 deg / 2 cm target, point-to-point 1 deg / 5 cm.
        let (max_deg, max_m) =
            if matches!(method, Method::Gicp | Method::PointToPlane) { (0.5, 0.02) } else { (1.0, 0.05) };
        assert!(rot.to_degrees() < max_deg && trans < max_m, "{method:?}: {rot} rad {trans} m");
        assert!(reg.is_reliable(), "{method:?}: {reg:?}");
    }
}

/// Anderson acceleration changes how point-to-point gets to its optimum, not the optimum:
/// run to a tight tolerance, both end at the same pose; stopped at the benchmark's
/// 0.1 deg / 1 mm update, the accelerated run takes fewer iterations and ends within that
/// tolerance of the optimum.
#[test]
fn anderson_acceleration_reaches_the_same_point_to_point_optimum_sooner() {
    let Some(data) = data_dir() else { return };
    let dir = data.join("clouds/velodyne_pair");
    let source = slam_cloud::io::read_ply(&dir.join("source.ply")).unwrap();
    let target = slam_cloud::io::read_ply(&dir.join("target.ply")).unwrap();
    let prep =
        PrepareSettings { voxel_m: Some(0.25), normals: false, covariances: false, ..PrepareSettings::default() };
    let s = PreparedCloud::new(&source, &prep).unwrap();
    let t = PreparedCloud::new(&target, &prep).unwrap();
    for method in [Method::PointToPointSvd, Method::PointToPointGaussNewton] {
        let run = |anderson_depth, rotation_eps_rad, translation_eps_m| {
            let settings = RegistrationSettings {
                method,
                max_iterations: 300,
                rotation_eps_rad,
                translation_eps_m,
                anderson_depth,
                ..RegistrationSettings::default()
            };
            register(&s, &t, &Isometry3::identity(), &settings).unwrap()
        };
        let (plain, fast) = (run(0, 1e-7, 1e-6), run(3, 1e-7, 1e-6));
        let (rot, trans) = pose_error(&fast.T_target_source, &plain.T_target_source);
        assert!(plain.converged && fast.converged, "{method:?}: {plain:?} {fast:?}");
        assert!(rot.to_degrees() < 0.01 && trans < 1e-3, "{method:?}: optima {rot} rad {trans} m apart");
        let optimum = plain.T_target_source;
        let (plain_loose, fast_loose) = (run(0, 0.1f64.to_radians(), 1e-3), run(3, 0.1f64.to_radians(), 1e-3));
        let (rot_p, trans_p) = pose_error(&plain_loose.T_target_source, &optimum);
        let (rot_f, trans_f) = pose_error(&fast_loose.T_target_source, &optimum);
        eprintln!(
            "{}: tight {} / {} it ({:.5} deg {:.6} m apart); loose plain {} it {:.4} deg {:.5} m, accelerated {} it {:.4} deg {:.5} m",
            method.name(),
            plain.iterations,
            fast.iterations,
            rot.to_degrees(),
            trans,
            plain_loose.iterations,
            rot_p.to_degrees(),
            trans_p,
            fast_loose.iterations,
            rot_f.to_degrees(),
            trans_f
        );
        assert!(fast_loose.iterations < plain_loose.iterations, "{method:?}: {fast_loose:?} {plain_loose:?}");
        assert!(
            rot_f.to_degrees() < 0.1 && trans_f < 2e-3,
            "{method:?}: accelerated stopped {rot_f} rad {trans_f} m off"
        );
    }
}
