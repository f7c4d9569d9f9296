//! The CLI answers bad input with one clear message and a non-zero exit, never a panic.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::process::Command;

fn slam_rs(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_slam-rs")).args(args).output().expect("run slam-rs");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into(),
        String::from_utf8_lossy(&out.stderr).into(),
    )
}

#[test]
fn missing_folder_fails_cleanly() {
    let (code, _, err) = slam_rs(&["info", "/nonexistent/dataset"]);
    assert_eq!(code, 1);
    assert!(err.contains("/nonexistent/dataset") && !err.contains("panicked"), "{err}");
}

#[test]
fn malformed_trajectory_row_names_file_and_line() {
    let dir = tempfile::tempdir().unwrap();
    let gt = dir.path().join("gt.txt");
    let est = dir.path().join("est.txt");
    std::fs::write(&gt, "0 0 0 0 0 0 0 1\n1 1 0 0 0 0 0 1\n2 2 0 0 0 0 0 1\n").unwrap();
    std::fs::write(&est, "0 0 0 0 0 0 0 1\n1 1 0 0 0 0 0 1\n2 2 0 0 0 0 oops 1\n").unwrap();
    let (code, _, err) = slam_rs(&["eval", "--gt", gt.to_str().unwrap(), "--est", est.to_str().unwrap()]);
    assert_eq!(code, 1);
    assert!(err.contains("est.txt:3") && err.contains("'oops'"), "{err}");
}

#[test]
fn eval_json_reports_known_drift() {
    // Ground truth: 10 m straight along z in 1 m steps; estimate: every step 5% too long.
    let dir = tempfile::tempdir().unwrap();
    let gt = dir.path().join("gt.txt");
    let est = dir.path().join("est.txt");
    let rows =
        |scale: f64| -> String { (0..=10).map(|i| format!("1 0 0 0 0 1 0 0 0 0 1 {}\n", i as f64 * scale)).collect() };
    std::fs::write(&gt, rows(1.0)).unwrap();
    std::fs::write(&est, rows(1.05)).unwrap();
    let (code, out, err) =
        slam_rs(&["eval", "--gt", gt.to_str().unwrap(), "--est", est.to_str().unwrap(), "--json", "--lengths", "5,10"]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let drift = v["metrics"]["drift"]["translation_pct"].as_f64().unwrap();
    assert!((drift - 5.0).abs() < 1e-6, "drift {drift}");
    let final_err = v["metrics"]["final_pose"]["translation_m"].as_f64().unwrap();
    assert!((final_err - 0.5).abs() < 1e-9, "final {final_err}");
}
