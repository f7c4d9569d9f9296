//! `slam-rs cloud` from a rendered pair against the renderer's exact depth, and from a real
//! TUM depth image against its own pixel count.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::process::Command;

use slam_camera::require_data;

fn slam_rs(args: &[&str]) -> serde_json::Value {
    let out = Command::new(env!("CARGO_BIN_EXE_slam-rs")).args(args).output().expect("run slam-rs");
    assert!(out.status.success(), "slam-rs {args:?} failed: {}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).expect("one JSON object on stdout")
}

fn median(mut v: Vec<f32>) -> f32 {
    v.sort_by(f32::total_cmp);
    v[v.len() / 2]
}

#[test]
fn stereo_cloud_matches_the_rendered_depth() {
    let dir = tempfile::tempdir().unwrap();
    let seq = dir.path().join("seq");
    slam_rs(&[
        "simulate",
        "frontal",
        "--out",
        seq.to_str().unwrap(),
        "--frames",
        "2",
        "--width",
        "320",
        "--height",
        "240",
        "--json",
    ]);
    let out = dir.path().join("cloud.ply");
    let r = slam_rs(&[
        "cloud",
        seq.join("image_l/000000.png").to_str().unwrap(),
        seq.join("image_r/000000.png").to_str().unwrap(),
        "--rig",
        seq.join("rig.toml").to_str().unwrap(),
        "--num-disparities",
        "48",
        "--out",
        out.to_str().unwrap(),
        "--json",
    ]);
    let cloud = slam_cloud::io::read_cloud(&out).unwrap();
    assert_eq!(cloud.len() as u64, r["points"].as_u64().unwrap());
    // `info` reads the same file back: its count, colours and the depth range of the points.
    let info = slam_rs(&["info", out.to_str().unwrap(), "--json"]);
    assert_eq!(info["kind"], "point cloud");
    assert_eq!(info["points"].as_u64().unwrap(), cloud.len() as u64);
    assert_eq!(info["colours"], true);
    let max_z = cloud.positions.iter().map(|p| p.z).fold(f32::MIN, f32::max);
    assert!((info["extent"]["max_m"][2].as_f64().unwrap() - f64::from(max_z)).abs() < 1e-6, "{info}");
    assert!(cloud.colors.is_some());
    // The renderer's exact depth (z = fx * b / d) of the same frame.
    let gt = slam_camera::pfm::read_pfm(&seq.join("disp_l/000000.pfm")).unwrap();
    let rig = slam_camera::StereoRig::from_toml_file(&seq.join("rig.toml")).unwrap();
    let gt_depth: Vec<f32> = gt
        .data
        .iter()
        .filter(|d| d.is_finite() && **d > 0.0)
        .map(|d| (rig.focal_baseline() / f64::from(*d)) as f32)
        .collect();
    let (ours, truth) = (median(cloud.positions.iter().map(|p| p.z).collect()), median(gt_depth));
    assert!((ours / truth - 1.0).abs() < 0.03, "median depth {ours} vs {truth}");
}

#[test]
fn depth_cloud_has_one_point_per_measured_pixel() {
    let dir_data = require_data!("rgbd/tum_fr1_xyz_pair");
    let depth = dir_data.join("dep_prev.png");
    let measured = image::open(&depth).unwrap().to_luma16().pixels().filter(|p| p.0[0] > 0).count();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("tum.pcd");
    let r = slam_rs(&[
        "cloud",
        "--depth",
        depth.to_str().unwrap(),
        "--rgb",
        dir_data.join("img_prev.png").to_str().unwrap(),
        "--intrinsics",
        "517.3,516.5,318.6,255.3",
        "--min-depth",
        "0.0001",
        "--out",
        out.to_str().unwrap(),
        "--json",
    ]);
    assert_eq!(r["points"].as_u64().unwrap() as usize, measured);
    let cloud = slam_cloud::io::read_cloud(&out).unwrap();
    assert_eq!(cloud.len(), measured);
    assert!(cloud.positions.iter().all(|p| p.z > 0.0 && p.z < 10.0));
}
