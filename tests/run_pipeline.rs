//! End to end: `slam-rs run` on synthetic presets and on the shared KITTI clip, with accuracy
//! bounds that fail when the system regresses, and every output file parsed back.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::Path;
use std::process::Command;

use slam_camera::{Trajectory, require_data};

fn run(args: &[&str]) -> serde_json::Value {
    let out = Command::new(env!("CARGO_BIN_EXE_slam-rs")).args(args).output().expect("run slam-rs");
    assert!(out.status.success(), "slam-rs {args:?} failed: {}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).expect("one JSON object on stdout")
}

fn metric(report: &serde_json::Value, path: &[&str]) -> f64 {
    let mut v = &report["metrics"];
    for p in path {
        v = &v[*p];
    }
    v.as_f64().unwrap_or_else(|| panic!("no metric {path:?} in {report}"))
}

/// Every output of a run exists and parses back.
fn check_outputs(dir: &Path, frames: usize) {
    let tum = Trajectory::read_tum(&dir.join("trajectory.txt")).unwrap();
    let kitti = Trajectory::read_kitti(&dir.join("trajectory_kitti.txt")).unwrap();
    assert_eq!(tum.len(), frames);
    assert_eq!(kitti.len(), frames);
    for (a, b) in tum.poses.iter().zip(&kitti.poses) {
        assert!((a.inverse() * b).translation.vector.norm() < 1e-6, "TUM and KITTI files disagree");
    }
    let map = slam_cloud::io::read_cloud(&dir.join("map.ply")).unwrap();
    assert!(map.len() > 1000 && map.colors.is_some(), "map has {} points", map.len());
    let yaml = std::fs::read_to_string(dir.join("occupancy.yaml")).unwrap();
    assert!(yaml.contains("image: occupancy.png") && yaml.contains("resolution:"));
    let grid = image::open(dir.join("occupancy.png")).unwrap();
    assert!(grid.width() > 10 && grid.height() > 10);
    let overview = image::open(dir.join("overview.png")).unwrap();
    assert!(overview.width() >= 64);
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).unwrap()).unwrap();
    assert_eq!(report["per_frame"].as_array().unwrap().len(), frames);
    // The settings that change what the registration sees are recorded with the results.
    assert_eq!(report["settings"]["photometric"], 100.0);
    assert_eq!(report["settings"]["kernel_voxels"], 0.5);
    assert_eq!(report["settings"]["kernel_spread"], 0.6);
    assert_eq!(report["settings"]["prediction_translation_weight"], 0.1);
    assert_eq!(report["settings"]["prediction_rotation_weight"], 0.0);
    assert_eq!(report["settings"]["subpixel"], "intensity");
}

#[test]
fn lateral_preset_drifts_little_and_writes_valid_outputs() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().to_str().unwrap();
    let r = run(&["run", "sim:lateral", "--width", "320", "--height", "240", "--frames", "20", "--out", out, "--json"]);
    assert_eq!(r["frames"], 20);
    let drift = metric(&r, &["drift", "translation_pct"]);
    let final_m = metric(&r, &["final_pose", "translation_m"]);
    eprintln!("lateral 320x240x20: drift {drift:.3}% final {final_m:.4} m");
    // Measured 0.41 % (3.3 mm final; 0.75 % and 6.8 mm before the weighed prediction): 20
    // frames at 320x240 are a short, noisy run.
    assert!(drift < 0.8, "lateral drift {drift}%");
    check_outputs(dir.path(), 20);
}

#[test]
fn the_lateral_and_frontal_replicas_drift_at_most_half_a_percent() {
    // The original work's two straight runs, at full size and with the defaults: measured
    // 0.294 % (lateral) and 0.417 % (frontal) drift; the goal is 0.5 %.
    let dir = tempfile::tempdir().unwrap();
    for preset in ["lateral", "frontal"] {
        let out = dir.path().join(preset);
        let r = run(&["run", &format!("sim:{preset}"), "--json", "--out", out.to_str().unwrap()]);
        let drift = metric(&r, &["drift", "translation_pct"]);
        eprintln!("{preset}: drift {drift:.3} %");
        assert!(drift < 0.5, "{preset}: drift {drift} %");
    }
}

#[test]
fn a_soft_depth_limit_keeps_a_wall_at_the_limit_from_stalling_the_motion() {
    // The frontal preset ends facing its back wall at about 4 m, the default depth limit: a hard
    // cut keeps the wall's points whose noise brings them nearer, a camera-attached surface
    // that holds the last frames back (measured: 44 mm final error). The soft limit thins them
    // out over a band instead (measured: 8.1 mm). Geometry only:
    // the photometric term holds the motion along the side walls and floor and hides most of
    // the stall (14.4 mm hard, 7.0 mm soft), and so does the weighed prediction (default, still
    // geometry only: 13.6 mm hard, 7.2 mm soft), which is off here to show the cut alone.
    let dir = tempfile::tempdir().unwrap();
    let common = [
        "run",
        "sim:frontal",
        "--json",
        "--no-loop-closure",
        "--photometric",
        "0",
        "--prediction-translation-weight",
        "0",
        "--out",
    ];
    let run_with = |taper: &str| {
        let out = dir.path().join(taper);
        let mut args: Vec<&str> = common.to_vec();
        args.extend([out.to_str().unwrap(), "--depth-taper", taper]);
        run(&args)
    };
    let (hard, soft) = (run_with("0"), run_with("0.25"));
    let final_hard = metric(&hard, &["final_pose", "translation_m"]);
    let final_soft = metric(&soft, &["final_pose", "translation_m"]);
    let ate_soft = metric(&soft, &["ate", "translation_m", "rmse"]);
    eprintln!("frontal: final error {:.1} mm hard cut, {:.1} mm soft limit", final_hard * 1e3, final_soft * 1e3);
    assert!(final_soft < 0.015, "soft limit: final error {final_soft} m");
    assert!(ate_soft < 0.009, "soft limit: ATE {ate_soft} m");
    assert!(final_soft < 0.5 * final_hard, "soft {final_soft} m vs hard {final_hard} m");
}

#[test]
fn kitti_clip_runs_with_bounded_drift() {
    let data = require_data!("kitti/straight_51");
    let dir = tempfile::tempdir().unwrap();
    let r = run(&["run", data.to_str().unwrap(), "--out", dir.path().to_str().unwrap(), "--json"]);
    assert_eq!(r["frames"], 51);
    let drift = metric(&r, &["drift", "translation_pct"]);
    eprintln!("KITTI straight_51: drift {drift:.3}% ATE {:.3} m", metric(&r, &["ate", "translation_m", "rmse"]));
    // Measured 0.95 % (ATE 0.12 m; 1.45 % and 0.23 m without the photometric term); the goal
    // is 1 %. The matched disparities of this clip read about 0.15 px short, which stretches
    // the motion.
    assert!(drift < 1.0, "KITTI drift {drift}%");
    check_outputs(dir.path(), 51);
}

#[test]
fn a_missing_right_image_is_skipped_and_reported() {
    let dir = tempfile::tempdir().unwrap();
    let seq = dir.path().join("seq");
    render_frontal(&seq, 6);
    std::fs::remove_file(seq.join("image_r/000003.png")).unwrap();
    let out = dir.path().join("out");
    let r = run(&["run", seq.to_str().unwrap(), "--out", out.to_str().unwrap(), "--json"]);
    assert_eq!(r["frames"], 5);
    let skipped = r["skipped_frames"].as_array().unwrap();
    assert_eq!(skipped.len(), 1);
    assert!(skipped[0].as_str().unwrap().contains("000003.png"));
    assert_eq!(Trajectory::read_tum(&out.join("trajectory.txt")).unwrap().len(), 5);
}

/// Renders `frames` frames of the frontal preset at 320x240 into `dir` (KITTI layout).
fn render_frontal(dir: &Path, frames: usize) {
    let frames = frames.to_string();
    let dir = dir.to_str().unwrap();
    run(&["simulate", "frontal", "--out", dir, "--frames", &frames, "--width", "320", "--height", "240", "--json"]);
}

#[test]
fn a_frame_that_fails_to_decode_is_skipped_and_reported() {
    // Frame 2's left image is cut off mid-file (as a copy interrupted by a full disk leaves
    // it): the run warns, lists it, and goes on with the other five frames, near the truth.
    let dir = tempfile::tempdir().unwrap();
    let seq = dir.path().join("seq");
    render_frontal(&seq, 6);
    let left = seq.join("image_l/000002.png");
    let bytes = std::fs::read(&left).unwrap();
    std::fs::write(&left, &bytes[..bytes.len() / 3]).unwrap();
    let out = dir.path().join("out");
    let r = run(&["run", seq.to_str().unwrap(), "--out", out.to_str().unwrap(), "--json"]);
    assert_eq!(r["frames"], 5);
    let skipped = r["skipped_frames"].as_array().unwrap();
    assert_eq!(skipped.len(), 1, "{skipped:?}");
    assert!(skipped[0].as_str().unwrap().contains("000002.png"), "{skipped:?}");
    assert_eq!(Trajectory::read_tum(&out.join("trajectory.txt")).unwrap().len(), 5);
    let ate = metric(&r, &["ate", "translation_m", "rmse"]);
    assert!(ate < 0.02, "ATE {ate} m across the skipped frame");
}

#[test]
fn an_interrupted_run_leaves_trajectories_of_the_frames_so_far() {
    // A run killed as soon as its first checkpoint (10 frames) is on disk: both trajectory
    // files parse, hold a whole number of checkpoints (the KITTI file is written after the TUM
    // one, so it may be one checkpoint behind), and hold the poses the uninterrupted run gives
    // those frames (a rerun starts clean; there is no --resume).
    let dir = tempfile::tempdir().unwrap();
    let seq = dir.path().join("seq");
    render_frontal(&seq, 60);
    let (killed, full) = (dir.path().join("killed"), dir.path().join("full"));
    let mut child = Command::new(env!("CARGO_BIN_EXE_slam-rs"))
        .args(["run", seq.to_str().unwrap(), "--out", killed.to_str().unwrap(), "--json"])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let kitti_path = killed.join("trajectory_kitti.txt");
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(120);
    while !kitti_path.exists() && std::time::Instant::now() < deadline {
        std::thread::sleep(std::time::Duration::from_millis(2));
    }
    let finished_first = child.try_wait().unwrap().is_some();
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(kitti_path.exists(), "no checkpoint within two minutes");
    let tum = Trajectory::read_tum(&killed.join("trajectory.txt")).unwrap();
    let kitti = Trajectory::read_kitti(&kitti_path).unwrap();
    eprintln!("killed with {} / {} poses written (finished first: {finished_first})", tum.len(), kitti.len());
    let whole_checkpoints = |n: usize| n >= 10 && (n.is_multiple_of(10) || n == 60);
    assert!(whole_checkpoints(tum.len()) && whole_checkpoints(kitti.len()), "{} / {} poses", tum.len(), kitti.len());
    assert!(kitti.len() <= tum.len() && tum.len() <= kitti.len() + 10);
    run(&["run", seq.to_str().unwrap(), "--out", full.to_str().unwrap(), "--json"]);
    let whole = Trajectory::read_tum(&full.join("trajectory.txt")).unwrap();
    for (written, poses) in [("TUM", &tum.poses), ("KITTI", &kitti.poses)] {
        for (a, b) in poses.iter().zip(&whole.poses) {
            assert!(
                (a.inverse() * b).translation.vector.norm() < 1e-6,
                "the {written} checkpoint differs from the full run"
            );
        }
    }
}

#[test]
fn loop_closure_on_the_circle_preset_cuts_the_error() {
    let dir = tempfile::tempdir().unwrap();
    let (with, without) = (dir.path().join("loops"), dir.path().join("odometry"));
    let common = ["run", "sim:circle", "--width", "320", "--height", "240", "--json", "--out"];
    let mut a: Vec<&str> = common.to_vec();
    a.push(with.to_str().unwrap());
    let mut b: Vec<&str> = common.to_vec();
    b.extend([without.to_str().unwrap(), "--no-loop-closure"]);
    let (closed, open) = (run(&a), run(&b));
    let loops = closed["loop_closures"].as_array().unwrap().len();
    let ate_closed = metric(&closed, &["ate", "translation_m", "rmse"]);
    let ate_open = metric(&open, &["ate", "translation_m", "rmse"]);
    let rot_closed = metric(&closed, &["final_pose", "rotation_deg"]);
    let rot_open = metric(&open, &["final_pose", "rotation_deg"]);
    eprintln!(
        "circle: {loops} loops, ATE {ate_closed:.3} m vs {ate_open:.3} m, final rotation {rot_closed:.2} vs {rot_open:.2} deg"
    );
    let final_closed = metric(&closed, &["final_pose", "translation_m"]);
    eprintln!("circle: final error {:.1} mm after loop closure", final_closed * 1e3);
    assert!(loops >= 3, "only {loops} loop closures accepted");
    // Measured 2.4 mm / 0.060 deg (the goal: 1 cm / 0.2 deg).
    assert!(final_closed < 0.01, "final error {final_closed} m after loop closure");
    assert!(rot_closed < 0.2, "final rotation {rot_closed} deg after loop closure");
    // Measured ATE 0.005 m with loops vs 0.022 m without (0.010 / 0.031 before the weighed
    // prediction; geometry only then 0.022 / 0.059).
    assert!(ate_closed < 0.025 && ate_closed < ate_open, "loop closure ATE {ate_closed} vs odometry {ate_open}");
    assert!(rot_closed < 0.5 * rot_open, "final rotation {rot_closed} vs {rot_open} deg");
    assert!(open["loop_closures"].as_array().unwrap().is_empty());
}
