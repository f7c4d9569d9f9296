//! `slam-rs run` straight from a ROS 2 bag written by an independent tool (`rosbags`) gives the
//! same trajectory as the same frames read from the KITTI folder; `slam-rs info` lists the
//! rosbag2-written bags; `slam-rs record` re-records a source that reads back identically.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::process::Command;

use slam_camera::{Trajectory, require_data};

fn slam_rs(args: &[&str]) -> serde_json::Value {
    let out = Command::new(env!("CARGO_BIN_EXE_slam-rs")).args(args).output().expect("run slam-rs");
    assert!(out.status.success(), "slam-rs {args:?} failed: {}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).expect("one JSON object on stdout")
}

fn assert_same_trajectory(a: &Trajectory, b: &Trajectory) {
    assert_eq!(a.len(), b.len());
    for (p, q) in a.poses.iter().zip(&b.poses) {
        let d = p.inverse() * q;
        assert!(d.translation.vector.norm() < 1e-6 && d.rotation.angle() < 1e-6, "{p} vs {q}");
    }
}

#[test]
fn run_on_the_rosbags_kitti_bag_equals_run_on_the_kitti_folder() {
    let bag = require_data!("mcap/kitti_straight_5_stereo.mcap");
    let kitti = require_data!("kitti/straight_51");
    let dir = tempfile::tempdir().unwrap();
    let (out_bag, out_kitti) = (dir.path().join("bag"), dir.path().join("kitti"));
    let r = slam_rs(&["run", bag.to_str().unwrap(), "--out", out_bag.to_str().unwrap(), "--json"]);
    assert_eq!(r["frames"], 5);
    slam_rs(&["run", kitti.to_str().unwrap(), "--max-frames", "5", "--out", out_kitti.to_str().unwrap(), "--json"]);
    let a = Trajectory::read_tum(&out_bag.join("trajectory.txt")).unwrap();
    let b = Trajectory::read_tum(&out_kitti.join("trajectory.txt")).unwrap();
    assert_same_trajectory(&a, &b);
    // The bag's 10 Hz header stamps are carried into the trajectory.
    assert!((a.timestamps_s[1] - a.timestamps_s[0] - 0.1).abs() < 1e-6);
}

#[test]
fn info_lists_the_rosbag2_bags_and_the_stereo_pair() {
    let dir = require_data!("mcap");
    let info = slam_rs(&["info", dir.join("kitti_straight_5_stereo.mcap").to_str().unwrap(), "--json"]);
    let topics = info["topics"].as_array().unwrap();
    let image_topics: Vec<&str> = topics
        .iter()
        .filter(|t| t["message_type"] == "sensor_msgs/msg/Image")
        .map(|t| t["name"].as_str().unwrap())
        .collect();
    assert_eq!(image_topics, ["/stereo/left/image_rect", "/stereo/right/image_rect"]);
    assert!(topics.iter().all(|t| t["message_count"] == 5), "{topics:?}");
    assert!(info["stereo_pair"]["topics"].is_object(), "{}", info["stereo_pair"]);
    let talker = slam_rs(&["info", dir.join("ros2_talker.mcap").to_str().unwrap(), "--json"]);
    assert!(talker["topics"].as_array().unwrap().iter().any(|t| t["message_type"] == "std_msgs/msg/String"));
    assert!(talker["stereo_pair"]["topics"].is_null(), "a talker bag has no stereo pair");
}

#[test]
fn record_then_run_reproduces_the_folder_run() {
    let kitti = require_data!("kitti/straight_51");
    let dir = tempfile::tempdir().unwrap();
    let bag = dir.path().join("kitti4.mcap");
    let rec = slam_rs(&["record", kitti.to_str().unwrap(), bag.to_str().unwrap(), "--max-frames", "4", "--json"]);
    assert_eq!(rec["frames"], 4);
    let (a_dir, b_dir) = (dir.path().join("a"), dir.path().join("b"));
    slam_rs(&[
        "run",
        bag.to_str().unwrap(),
        "--out",
        a_dir.to_str().unwrap(),
        "--mcap",
        dir.path().join("out.mcap").to_str().unwrap(),
        "--json",
    ]);
    slam_rs(&["run", kitti.to_str().unwrap(), "--max-frames", "4", "--out", b_dir.to_str().unwrap(), "--json"]);
    let a = Trajectory::read_tum(&a_dir.join("trajectory.txt")).unwrap();
    let b = Trajectory::read_tum(&b_dir.join("trajectory.txt")).unwrap();
    assert_same_trajectory(&a, &b);
    // What `run --mcap` wrote is a readable bag with the result topics.
    let info = slam_rs(&["info", dir.path().join("out.mcap").to_str().unwrap(), "--json"]);
    let names: Vec<&str> = info["topics"].as_array().unwrap().iter().map(|t| t["name"].as_str().unwrap()).collect();
    for topic in ["/tf", "/slam/pose", "/slam/path", "/slam/map", "/slam/occupancy", "/camera/left/image_rect"] {
        assert!(names.contains(&topic), "{topic} missing from {names:?}");
    }
}
