//! The TUM RGB-D pair: clouds back-projected from depth + colour, against ground truth.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail loudly

mod common;

use common::{data_dir, pose_error};
use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion};
use slam_cloud::PointCloud;
use slam_icp::{Method, PrepareSettings, PreparedCloud, RegistrationSettings, Rejection, register};
use std::path::Path;

fn read_pose(path: &Path) -> Isometry3<f64> {
    let text = std::fs::read_to_string(path).unwrap();
    let v: Vec<f64> = text.split_whitespace().map(|s| s.parse().unwrap()).collect();
    let q = UnitQuaternion::from_quaternion(Quaternion::new(v[6], v[3], v[4], v[5]));
    Isometry3::from_parts(Translation3::new(v[0], v[1], v[2]), q)
}

/// Back-projects a 16-bit depth PNG (metres x 5000) with TUM fr1 intrinsics.
fn cloud_from_depth(depth: &Path, colour: &Path) -> PointCloud {
    let (fx, fy, cx, cy) = (517.3f32, 516.5f32, 318.6f32, 255.3f32);
    let depth = image::open(depth).unwrap().into_luma16();
    let colour = image::open(colour).unwrap().into_rgb8();
    let mut positions = Vec::new();
    let mut colors = Vec::new();
    for (u, v, d) in depth.enumerate_pixels() {
        if d.0[0] == 0 {
            continue;
        }
        let z = d.0[0] as f32 / 5000.0;
        positions.push(Point3::new((u as f32 - cx) * z / fx, (v as f32 - cy) * z / fy, z));
        colors.push(colour.get_pixel(u, v).0);
    }
    PointCloud { positions, colors: Some(colors), ..PointCloud::default() }
}

#[test]
fn tum_pair_matches_ground_truth_relative_pose() {
    let Some(data) = data_dir() else { return };
    let dir = data.join("rgbd/tum_fr1_xyz_pair");
    let prev = cloud_from_depth(&dir.join("dep_prev.png"), &dir.join("img_prev.png"));
    let curr = cloud_from_depth(&dir.join("dep_curr.png"), &dir.join("img_curr.png"));
    let truth = read_pose(&dir.join("pose_prev.txt")).inverse() * read_pose(&dir.join("pose_curr.txt"));
    let prep = PrepareSettings { voxel_m: Some(0.025), ..PrepareSettings::default() };
    let target = PreparedCloud::new(&prev, &prep).unwrap();
    let source = PreparedCloud::new(&curr, &prep).unwrap();
    let base = RegistrationSettings { max_correspondence_m: 0.1, ..RegistrationSettings::default() };
    let (t0r, t0t) = pose_error(&Isometry3::identity(), &truth);
    eprintln!("identity error: {:.3} deg {:.4} m", t0r.to_degrees(), t0t);
    let mut results = Vec::new();
    for method in [Method::PointToPointSvd, Method::PointToPlane, Method::Gicp] {
        for colour_hs in [false, true] {
            let s = RegistrationSettings {
                method,
                rejection: Rejection { colour_hs, ..Rejection::default() },
                ..base.clone()
            };
            let reg = register(&source, &target, &Isometry3::identity(), &s).unwrap();
            let (rot, trans) = pose_error(&reg.T_target_source, &truth);
            eprintln!(
                "{:>8} colour_hs={colour_hs:<5}: {:.3} deg {:.4} m, {} it, fitness {:.3}",
                method.name(),
                rot.to_degrees(),
                trans,
                reg.iterations,
                reg.fitness
            );
            results.push((method, colour_hs, rot, trans));
        }
    }
    // The Gauss-Newton plane-based methods must land close to ground truth.
    for (method, colour_hs, rot, trans) in results {
        if matches!(method, Method::PointToPlane | Method::Gicp) {
            assert!(rot.to_degrees() < 1.0 && trans < 0.01, "{method:?} colour={colour_hs}: {rot} rad {trans} m");
        }
    }
}
