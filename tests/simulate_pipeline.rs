//! End to end through the CLI: render a synthetic sequence, read it back as a KITTI dataset,
//! and match its first pair against the renderer's exact disparity.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::process::Command;

use slam_camera::{StereoSource, Trajectory};

fn slam_rs(args: &[&str]) -> serde_json::Value {
    let out = Command::new(env!("CARGO_BIN_EXE_slam-rs")).args(args).output().expect("run slam-rs");
    assert!(out.status.success(), "slam-rs {args:?} failed: {}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).expect("one JSON object on stdout")
}

#[test]
fn simulated_sequence_reads_back_and_matches_its_ground_truth() {
    let dir = tempfile::tempdir().unwrap();
    let seq_dir = dir.path().join("lateral");
    let seq = seq_dir.to_str().unwrap();
    let sim =
        slam_rs(&["simulate", "lateral", "--out", seq, "--frames", "4", "--width", "320", "--height", "240", "--json"]);
    assert_eq!(sim["frames"], 4);

    // The folder is a KITTI-layout dataset with the renderer's own poses.
    let mut source = slam_camera::open_kitti(&seq_dir).unwrap();
    assert_eq!(source.frame_count(), Some(4));
    let expected = slam_sim::Preset::Lateral
        .sequence(&slam_sim::SimConfig { width: 320, height: 240, frames: Some(4), ..Default::default() })
        .unwrap();
    let gt = source.ground_truth().unwrap().to_vec();
    for (a, b) in gt.iter().zip(expected.poses()) {
        assert!((a.inverse() * b).translation.vector.norm() < 1e-6);
    }
    assert!((source.rig().baseline_m - expected.rig().baseline_m).abs() < 1e-9);
    let frame = source.next().unwrap().unwrap();
    assert!(frame.left.is_colour());
    let info = slam_rs(&["info", seq, "--json"]);
    assert_eq!(info["frames"], 4);

    // The whole path reads as a trajectory file, and evaluating it against itself is exact.
    let poses = seq_dir.join("poses.txt");
    assert_eq!(Trajectory::read(&poses).unwrap().len(), 4);
    let eval = slam_rs(&["eval", "--gt", poses.to_str().unwrap(), "--est", poses.to_str().unwrap(), "--json"]);
    assert!(eval["metrics"]["ate"]["translation_m"]["rmse"].as_f64().unwrap() < 1e-9);

    // Stereo matching of the rendered pair against the exact disparity the renderer wrote.
    let left = seq_dir.join("image_l/000000.png");
    let right = seq_dir.join("image_r/000000.png");
    let gt_disp = seq_dir.join("disp_l/000000.pfm");
    let png = dir.path().join("disp.png");
    let d = slam_rs(&[
        "disparity",
        left.to_str().unwrap(),
        right.to_str().unwrap(),
        "--out",
        png.to_str().unwrap(),
        "--num-disparities",
        "48",
        "--eval",
        gt_disp.to_str().unwrap(),
        "--json",
    ]);
    let bad2 = d["metrics"]["bad_2_pct"].as_f64().unwrap();
    let density = d["metrics"]["density_pct"].as_f64().unwrap();
    assert!(bad2 < 5.0 && density > 60.0, "bad-2 {bad2}% density {density}%");
    assert!(png.is_file());
}

#[test]
fn run_follows_an_external_odometry_by_frame_index_and_by_time() {
    // The renderer's poses as the odometry: a KITTI file (matched by frame index) and the same
    // poses as a TUM file on the frames' time stamps (matched by time, interpolated).
    let dir = tempfile::tempdir().unwrap();
    let seq_dir = dir.path().join("lateral");
    let seq = seq_dir.to_str().unwrap();
    slam_rs(&["simulate", "lateral", "--out", seq, "--frames", "8", "--width", "320", "--height", "240", "--json"]);
    let mut source = slam_camera::open_kitti(&seq_dir).unwrap();
    let poses = source.ground_truth().unwrap().to_vec();
    let times: Vec<f64> = source.by_ref().map(|f| f.unwrap().timestamp_s).collect();
    assert_eq!(times.len(), 8);
    let tum = dir.path().join("odometry_tum.txt");
    Trajectory { timestamps_s: times, poses }.write(&tum, slam_camera::TrajectoryFormat::Tum).unwrap();
    let kitti = seq_dir.join("poses.txt");
    for (odometry, label) in [(kitti.to_str().unwrap(), "KITTI"), (tum.to_str().unwrap(), "TUM")] {
        let out = dir.path().join(format!("run_{label}"));
        let summary = slam_rs(&["run", seq, "--odometry", odometry, "--out", out.to_str().unwrap(), "--json"]);
        // Every frame after the first is predicted by the odometry.
        assert_eq!(summary["motion_prior_frames"], 7, "{label}: {summary}");
        let report: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
        let flags: Vec<bool> = report["per_frame"]
            .as_array()
            .unwrap()
            .iter()
            .map(|f| f["flags"]["motion_prior"].as_bool().unwrap())
            .collect();
        assert_eq!(flags, [false, true, true, true, true, true, true, true], "{label}");
        // 2 m in 8 frames of 29 cm (crossing a gap that constant velocity cannot is the
        // odometry crate's test; here the lookups and the report are).
        let final_m = summary["metrics"]["final_pose"]["translation_m"].as_f64().unwrap();
        assert!(final_m < 0.05, "{label}: final pose {final_m} m off after 2 m");
    }
    // A file that does not parse is an error that names it.
    let bad = dir.path().join("bad.txt");
    std::fs::write(&bad, "1 2 3\n").unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_slam-rs"))
        .args(["run", seq, "--odometry", bad.to_str().unwrap(), "--out", dir.path().join("bad").to_str().unwrap()])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("bad.txt"), "{}", String::from_utf8_lossy(&out.stderr));
}

#[test]
fn run_takes_disparities_from_a_folder_and_skips_frames_without_one() {
    // The renderer's exact disparities (`disp_l/`) in place of the matcher's: geometry-only
    // odometry is then within a millimetre, where matched disparities leave it centimetres off
    // on this short forward run; a frame whose file is missing is skipped, not fatal.
    let dir = tempfile::tempdir().unwrap();
    let seq_dir = dir.path().join("frontal");
    let seq = seq_dir.to_str().unwrap();
    slam_rs(&["simulate", "frontal", "--out", seq, "--frames", "16", "--width", "320", "--height", "240", "--json"]);
    let out = dir.path().join("out");
    let run = |extra: &[&str]| {
        let mut args = vec!["run", seq, "--out", out.to_str().unwrap(), "--photometric", "0", "--json"];
        args.extend_from_slice(extra);
        slam_rs(&args)
    };
    let disp_dir = seq_dir.join("disp_l");
    let exact = run(&["--disparity-dir", disp_dir.to_str().unwrap()]);
    let matched = run(&[]);
    let ate = |r: &serde_json::Value| r["metrics"]["ate"]["translation_m"]["rmse"].as_f64().unwrap();
    let final_m = |r: &serde_json::Value| r["metrics"]["final_pose"]["translation_m"].as_f64().unwrap();
    eprintln!("ATE exact {:.5} m, matched {:.5} m", ate(&exact), ate(&matched));
    assert!(ate(&exact) < 0.001 && final_m(&exact) < 0.002, "exact: ATE {} final {}", ate(&exact), final_m(&exact));
    assert!(ate(&matched) > 5.0 * ate(&exact), "matched {} vs exact {}", ate(&matched), ate(&exact));
    assert_eq!(exact["disparity_dir"].as_str(), disp_dir.to_str());
    assert!(matched["disparity_dir"].is_null());

    let frame7 = slam_disparity::read_disparity_pfm(&disp_dir.join("000007.pfm")).unwrap();
    std::fs::remove_file(disp_dir.join("000007.pfm")).unwrap();
    let gap = run(&["--disparity-dir", disp_dir.to_str().unwrap()]);
    assert_eq!(gap["frames"], 15);
    let skipped = gap["skipped_frames"].as_array().unwrap();
    assert_eq!(skipped.len(), 1);
    assert!(skipped[0].as_str().unwrap().contains("000007.pfm"), "{skipped:?}");
    assert!(final_m(&gap) < 0.005, "final {}", final_m(&gap));

    // The same frame as a 16-bit PNG (KITTI convention, 1/256 px steps) fills the gap.
    slam_disparity::write_disparity_png16(&disp_dir.join("000007.png"), &frame7).unwrap();
    let png = run(&["--disparity-dir", disp_dir.to_str().unwrap()]);
    assert_eq!(png["frames"], 16);
    assert!(png["skipped_frames"].as_array().is_none_or(|s| s.is_empty()), "{}", png["skipped_frames"]);
    assert!(ate(&png) < 0.001, "ATE {}", ate(&png));
}
