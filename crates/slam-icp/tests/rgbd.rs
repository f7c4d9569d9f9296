//! The TUM RGB-D pair: clouds back-projected from depth + colour, against ground truth.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail loudly

mod common;

use common::{data_dir, pose_error};
use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion};
use slam_cloud::PointCloud;
use slam_icp::{Method, PrepareSettings, PreparedCloud, RegistrationSettings, Rejection, register};
use std::path::Path;

/// Reads a one-pose file (`tx ty tz qx qy qz qw`).
fn read_pose(path: &Path) -> Isometry3<f64> {
    read_poses(path).into_iter().next().unwrap()
}

/// TUM fr1 intrinsics (fx, fy, cx, cy), depth PNG units per metre.
const TUM_FR1: ([f32; 4], f32) = ([517.3, 516.5, 318.6, 255.3], 5000.0);
/// ICL-NUIM intrinsics as the data README gives them (fy negative: its y axis points up).
const ICL_NUIM: ([f32; 4], f32) = ([481.2, -480.0, 319.5, 239.5], 5000.0);

/// Back-projects a 16-bit depth PNG (metres x 5000) with TUM fr1 intrinsics.
fn cloud_from_depth(depth: &Path, colour: &Path) -> PointCloud {
    cloud_from_depth_with(depth, colour, TUM_FR1)
}

/// Back-projects a 16-bit depth PNG with the given intrinsics and depth scale.
fn cloud_from_depth_with(depth: &Path, colour: &Path, ([fx, fy, cx, cy], scale): ([f32; 4], f32)) -> PointCloud {
    let depth = image::open(depth).unwrap().into_luma16();
    let colour = image::open(colour).unwrap().into_rgb8();
    let mut positions = Vec::new();
    let mut colors = Vec::new();
    for (u, v, d) in depth.enumerate_pixels() {
        if d.0[0] == 0 {
            continue;
        }
        let z = d.0[0] as f32 / scale;
        positions.push(Point3::new((u as f32 - cx) * z / fx, (v as f32 - cy) * z / fy, z));
        colors.push(colour.get_pixel(u, v).0);
    }
    PointCloud { positions, colors: Some(colors), ..PointCloud::default() }
}

/// Each method of the colour comparison, without and with HSI colour rejection, and the
/// surface methods with the photometric term (max correspondence 0.1 m): `(method, colour
/// rejection, photometric, settings)`.
fn colour_variants() -> Vec<(Method, bool, bool, RegistrationSettings)> {
    let base = RegistrationSettings { max_correspondence_m: 0.1, ..RegistrationSettings::default() };
    let geometric = [Method::PointToPointSvd, Method::PointToPlane, Method::Gicp]
        .into_iter()
        .flat_map(|method| [false, true].map(|colour_hs| (method, colour_hs, false)));
    let photometric = [Method::PointToPlane, Method::Gicp].map(|method| (method, false, true));
    geometric
        .chain(photometric)
        .map(|(method, colour_hs, photometric)| {
            let rejection = Rejection { colour_hs, ..Rejection::default() };
            let photometric_weight = if photometric { PHOTOMETRIC_WEIGHT } else { 0.0 };
            (
                method,
                colour_hs,
                photometric,
                RegistrationSettings { method, rejection, photometric_weight, ..base.clone() },
            )
        })
        .collect()
}

/// Weight of the photometric variants (the odometry's default).
const PHOTOMETRIC_WEIGHT: f64 = 100.0;

#[test]
fn tum_pair_matches_ground_truth_relative_pose() {
    let Some(data) = data_dir() else { return };
    let dir = data.join("rgbd/tum_fr1_xyz_pair");
    let prev = cloud_from_depth(&dir.join("dep_prev.png"), &dir.join("img_prev.png"));
    let curr = cloud_from_depth(&dir.join("dep_curr.png"), &dir.join("img_curr.png"));
    let truth = read_pose(&dir.join("pose_prev.txt")).inverse() * read_pose(&dir.join("pose_curr.txt"));
    let prep = PrepareSettings { voxel_m: Some(0.025), photometric: true, ..PrepareSettings::default() };
    let target = PreparedCloud::new(&prev, &prep).unwrap();
    let source = PreparedCloud::new(&curr, &prep).unwrap();
    let (t0r, t0t) = pose_error(&Isometry3::identity(), &truth);
    eprintln!("identity error: {:.3} deg {:.4} m", t0r.to_degrees(), t0t);
    let mut results = Vec::new();
    for (method, colour_hs, photometric, s) in colour_variants() {
        let reg = register(&source, &target, &Isometry3::identity(), &s).unwrap();
        let (rot, trans) = pose_error(&reg.T_target_source, &truth);
        eprintln!(
            "{:>8} colour_hs={colour_hs:<5} photometric={photometric:<5}: {:.3} deg {:.4} m, {} it, fitness {:.3}",
            method.name(),
            rot.to_degrees(),
            trans,
            reg.iterations,
            reg.fitness
        );
        results.push((method, colour_hs, rot, trans));
    }
    // The Gauss-Newton plane-based methods must land close to ground truth.
    for (method, colour_hs, rot, trans) in results {
        if matches!(method, Method::PointToPlane | Method::Gicp) {
            assert!(rot.to_degrees() < 1.0 && trans < 0.01, "{method:?} colour={colour_hs}: {rot} rad {trans} m");
        }
    }
}

/// Reads `pose.txt` of an RGB-D folder: one `tx ty tz qx qy qz qw` camera-to-world line per frame.
fn read_poses(path: &Path) -> Vec<Isometry3<f64>> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .filter(|l| !l.trim().is_empty())
        .map(|l| {
            let v: Vec<f64> = l.split_whitespace().map(|s| s.parse().unwrap()).collect();
            let q = UnitQuaternion::from_quaternion(Quaternion::new(v[6], v[3], v[4], v[5]));
            Isometry3::from_parts(Translation3::new(v[0], v[1], v[2]), q)
        })
        .collect()
}

#[test]
fn icl_nuim_pairs_with_and_without_colour_rejection() {
    // The five ICL-NUIM frames are far apart (13-91 deg): the pairs are those whose source
    // overlaps the target (45-98 % of its points within 5 cm at the ground truth; frame 3 sees
    // only a corner of frame 1), each started from its ground-truth relative pose moved by
    // 4 deg and 4 cm.
    let Some(data) = data_dir() else { return };
    let dir = data.join("rgbd/icl_nuim_5");
    let poses = read_poses(&dir.join("pose.txt"));
    let clouds: Vec<PointCloud> = (1..=5)
        .map(|i| {
            cloud_from_depth_with(&dir.join(format!("depth/{i}.png")), &dir.join(format!("color/{i}.png")), ICL_NUIM)
        })
        .collect();
    let prep = PrepareSettings { voxel_m: Some(0.025), photometric: true, ..PrepareSettings::default() };
    let prepared: Vec<PreparedCloud> = clouds.iter().map(|c| PreparedCloud::new(c, &prep).unwrap()).collect();
    let offset = Isometry3::from_parts(
        Translation3::new(0.04 / 3f64.sqrt(), -0.04 / 3f64.sqrt(), 0.04 / 3f64.sqrt()),
        UnitQuaternion::from_scaled_axis(nalgebra::Vector3::new(1.0, 2.0, -2.0).normalize() * 4f64.to_radians()),
    );
    for (method, colour_hs, photometric, s) in colour_variants() {
        let mut worst = (0.0f64, 0.0f64);
        let mut line = String::new();
        for (i, j) in [(0, 1), (0, 3), (0, 4), (1, 3), (1, 4), (3, 4)] {
            let truth = poses[i].inverse() * poses[j];
            let reg = register(&prepared[j], &prepared[i], &(truth * offset), &s).unwrap();
            let (rot, trans) = pose_error(&reg.T_target_source, &truth);
            line += &format!(" {}-{}: {:.2} deg {:.1} mm;", i + 1, j + 1, rot.to_degrees(), trans * 1e3);
            worst = (worst.0.max(rot.to_degrees()), worst.1.max(trans));
        }
        eprintln!("{:>8} colour_hs={colour_hs:<5} photometric={photometric:<5}:{line}", method.name());
        if matches!(method, Method::PointToPlane | Method::Gicp) {
            // Every method ends 0.3-1.15 deg from this ground truth on the same pairs (to
            // within 0.05 deg of each other): the floor is the ground truth's. Bounds: half
            // the starting rotation offset, and 5 cm without colour rejection. With it the
            // rotations converge as well, but half of the pairs are gone and a translation
            // can slide (GICP 1-2: 136 mm, point-to-plane 4-5: 42 mm; crate README): only
            // the rotation is bounded there.
            assert!(worst.0 < 2.0, "{method:?} colour={colour_hs}: worst {worst:?}");
            assert!(colour_hs || worst.1 < 0.05, "{method:?}: worst {worst:?}");
        }
    }
}
