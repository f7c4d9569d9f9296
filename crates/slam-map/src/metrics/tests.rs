//! Tests of the trajectory metrics against hand-computed values.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

use super::*;
use crate::error::Error;

/// Straight line along +z (camera forward), one pose per `spacing_m`.
fn straight(frames: usize, spacing_m: f64) -> Vec<Isometry3<f64>> {
    (0..frames).map(|k| Isometry3::translation(0.0, 0.0, k as f64 * spacing_m)).collect()
}

/// A helix with turning orientation: positions span 3D, so rotations are observable.
fn helix(frames: usize) -> Vec<Isometry3<f64>> {
    (0..frames)
        .map(|k| {
            let a = k as f64 * 0.2;
            Isometry3::from_parts(
                Translation3::new(3.0 * a.cos(), 0.1 * k as f64, 3.0 * a.sin()),
                UnitQuaternion::from_euler_angles(0.0, -a, 0.05 * a),
            )
        })
        .collect()
}

fn scaled(poses: &[Isometry3<f64>], s: f64) -> Vec<Isometry3<f64>> {
    poses.iter().map(|p| Isometry3::from_parts(Translation3::from(p.translation.vector * s), p.rotation)).collect()
}

#[test]
fn scaled_straight_line_has_five_percent_drift_and_known_ate() {
    let gt = straight(11, 1.0);
    let est = scaled(&gt, 1.05);
    let m = evaluate(&est, &gt, &EvalSettings::default()).unwrap();
    assert_eq!(m.frames, 11);
    assert!((m.path_length_gt_m - 10.0).abs() < 1e-12);
    assert!((m.path_length_estimate_m - 10.5).abs() < 1e-12);
    // Default lengths for 10 m: 2, 4, 6, 8 m; every segment overshoots by 5 %.
    assert_eq!(m.drift.per_length.iter().map(|d| d.length_m).collect::<Vec<_>>(), vec![2.0, 4.0, 6.0, 8.0]);
    assert!((m.drift.translation_pct - 5.0).abs() < 1e-9, "{:?}", m.drift);
    assert!(m.drift.rotation_deg_per_m.abs() < 1e-9);
    // Segments start at frames 0..: 2 m from frame f ends at f+3 (path first exceeds 2 m), f <= 7.
    assert_eq!(m.drift.per_length[0].segments, 8);
    // SE3 alignment can only shift: residuals 0.05 * |k - 5|, RMSE = 0.05 * sqrt(10).
    assert!((m.ate.translation_m.rmse - 0.05 * 10f64.sqrt()).abs() < 1e-9, "{:?}", m.ate);
    assert!((m.ate.translation_m.max - 0.25).abs() < 1e-9);
    assert_eq!(m.ate.transform.scale, 1.0);
    // Every consecutive step is 5 cm too long; per metre the same.
    assert!((m.rpe_per_frames.translation.rmse - 0.05).abs() < 1e-12);
    assert!((m.rpe_per_frames.translation.median - 0.05).abs() < 1e-12);
    assert_eq!(m.rpe_per_frames.translation.count, 10);
    assert!((m.rpe_per_distance.translation.mean - 0.05).abs() < 1e-12);
    assert_eq!(m.rpe_per_distance.translation.count, 10);
    assert!((m.final_pose.translation_m - 0.5).abs() < 1e-12);
    assert!(m.final_pose.rotation_deg.abs() < 1e-9);
    // 0.5 m off after 10 m of path: 5 % end-point drift.
    assert!((m.final_pose.translation_pct_of_path - 5.0).abs() < 1e-9);
    // Sim3 undoes the scale exactly.
    let sim = ate(&est, &gt, Alignment::Sim3).unwrap();
    assert!(sim.translation_m.max < 1e-9);
    assert!((sim.transform.scale - 1.0 / 1.05).abs() < 1e-12);
}

#[test]
fn nominal_division_matches_the_devkit_convention() {
    let gt = straight(11, 1.0);
    let est = scaled(&gt, 1.05);
    let d = drift(&est, &gt, &[2.0], 1, true).unwrap();
    // Segment gt length is 3 m (first frame beyond 2 m): error 0.15 m over nominal 2 m.
    assert!((d.translation_pct - 7.5).abs() < 1e-9, "{d:?}");
}

#[test]
fn per_distance_rpe_interpolates_between_frames() {
    let gt = straight(11, 1.0);
    let est = scaled(&gt, 1.05);
    let r = rpe_per_distance(&est, &gt, 0.5).unwrap();
    // Pairs i -> i + 0.5 frames: error 0.025 m over 0.5 m.
    assert_eq!(r.translation.count, 10);
    assert!((r.translation.max - 0.05).abs() < 1e-12 && (r.translation.mean - 0.05).abs() < 1e-12);
    // Longer than the trajectory: nothing to compare.
    assert_eq!(rpe_per_distance(&est, &gt, 20.0).unwrap().translation.count, 0);
}

#[test]
fn constant_offset_vanishes_after_se3_alignment() {
    let gt = helix(30);
    let offset = Vector3::new(1.0, 2.0, 3.0);
    let est: Vec<_> = gt.iter().map(|p| Isometry3::translation(offset.x, offset.y, offset.z) * p).collect();
    let aligned = ate(&est, &gt, Alignment::Se3).unwrap();
    assert!(aligned.translation_m.max < 1e-9, "{aligned:?}");
    assert!((aligned.transform.T_gt_estimate.translation.vector + offset).norm() < 1e-9);
    let raw = ate(&est, &gt, Alignment::None).unwrap();
    assert!((raw.translation_m.rmse - 14f64.sqrt()).abs() < 1e-12);
    // Relative metrics do not see a global offset.
    let m = evaluate(&est, &gt, &EvalSettings::default()).unwrap();
    assert!(m.rpe_per_frames.translation.max < 1e-9 && m.drift.translation_pct < 1e-6);
}

#[test]
fn global_rotation_is_recovered_by_umeyama() {
    let gt = helix(40);
    let t_world =
        Isometry3::from_parts(Translation3::new(-2.0, 0.5, 4.0), UnitQuaternion::from_euler_angles(0.4, 1.0, -0.3));
    let est: Vec<_> = gt.iter().map(|p| t_world * p).collect();
    let a = ate(&est, &gt, Alignment::Se3).unwrap();
    assert!(a.translation_m.max < 1e-9);
    // The alignment maps estimate -> gt, i.e. the inverse of the applied transform.
    let recovered = a.transform.T_gt_estimate;
    assert!(recovered.rotation.angle_to(&t_world.inverse().rotation) < 1e-9);
    assert!((recovered.translation.vector - t_world.inverse().translation.vector).norm() < 1e-9);
    // Aligned poses equal gt poses, orientation included.
    let aligned = a.transform.transform_pose(&est[7]);
    assert!(aligned.rotation.angle_to(&gt[7].rotation) < 1e-9);
}

#[test]
fn sim3_recovers_a_scale_of_two() {
    let gt = helix(25);
    let rot = UnitQuaternion::from_euler_angles(-0.2, 0.3, 0.9);
    let est: Vec<_> = gt
        .iter()
        .map(|p| Isometry3::from_parts(Translation3::from(rot * p.translation.vector * 0.5), rot * p.rotation))
        .collect();
    let a = ate(&est, &gt, Alignment::Sim3).unwrap();
    assert!((a.transform.scale - 2.0).abs() < 1e-9, "{a:?}");
    assert!(a.translation_m.max < 1e-9);
    assert!(ate(&est, &gt, Alignment::Se3).unwrap().translation_m.rmse > 0.5);
}

#[test]
fn rotational_drift_in_degrees_per_metre() {
    let delta_deg: f64 = 0.3;
    let gt = straight(21, 1.0);
    // Each pose turned about its own y axis by k * delta: the relative rotation over a segment
    // of n frames (n metres) is n * delta.
    let est: Vec<_> = gt
        .iter()
        .enumerate()
        .map(|(k, p)| p * UnitQuaternion::from_euler_angles(0.0, (k as f64 * delta_deg).to_radians(), 0.0))
        .collect();
    let d = drift(&est, &gt, &[5.0, 10.0], 1, false).unwrap();
    assert!((d.rotation_deg_per_m - delta_deg).abs() < 1e-9, "{d:?}");
    let r = rpe_per_frames(&est, &gt, 2).unwrap();
    assert!((r.rotation_deg.median - 2.0 * delta_deg).abs() < 1e-9);
}

#[test]
fn drift_segments_do_not_depend_on_round_off() {
    // 2 m in 75 steps of 2/75 m: the 0.4 m segments are exactly 15 steps. The same path
    // built two ways (multiplied and accumulated) differs only by round-off, and a segment
    // must end at the same frame in both.
    let step = 2.0 / 75.0;
    let multiplied: Vec<_> = (0..76).map(|k| Isometry3::translation(k as f64 * step, 0.0, 0.0)).collect();
    let mut x = 0.0;
    let accumulated: Vec<_> = (0..76)
        .map(|k| {
            if k > 0 {
                x += step;
            }
            Isometry3::translation(x, 0.0, 0.0)
        })
        .collect();
    // An estimate with an error that grows irregularly, so each segment end gives another error.
    let est: Vec<_> = multiplied
        .iter()
        .enumerate()
        .map(|(k, p)| p * Isometry3::translation(0.0, 1e-3 * (k as f64).sqrt() * (k as f64 * 0.7).sin(), 0.0))
        .collect();
    let lengths = [0.4, 0.8, 1.2, 1.6];
    let a = drift(&est, &multiplied, &lengths, 1, false).unwrap();
    let b = drift(&est, &accumulated, &lengths, 1, false).unwrap();
    for (la, lb) in a.per_length.iter().zip(&b.per_length) {
        assert_eq!(la.segments, lb.segments);
        assert!((la.translation_pct - lb.translation_pct).abs() < 1e-9, "{la:?} vs {lb:?}");
    }
    // A segment of exactly 15 steps does not exceed 0.4 m: it ends one frame later (16 steps).
    assert_eq!(a.per_length[0].segments, 76 - 16);
}

#[test]
fn default_lengths() {
    assert_eq!(default_drift_lengths(59.86), vec![10.0, 20.0, 30.0, 40.0, 50.0]);
    assert_eq!(default_drift_lengths(10.0), vec![2.0, 4.0, 6.0, 8.0]);
    assert_eq!(default_drift_lengths(800.5), vec![100.0, 200.0, 300.0, 400.0, 500.0, 600.0, 700.0, 800.0]);
    assert!(default_drift_lengths(0.0).is_empty());
}

#[test]
fn input_errors_are_typed() {
    let gt = straight(5, 1.0);
    let est = straight(4, 1.0);
    let s = EvalSettings::default();
    assert!(matches!(evaluate(&est, &gt, &s), Err(Error::LengthMismatch { estimate: 4, ground_truth: 5, .. })));
    assert!(matches!(evaluate(&gt[..1], &gt[..1], &s), Err(Error::TooFewPoses { .. })));
    assert!(matches!(rpe_per_frames(&gt, &gt, 0), Err(Error::InvalidSetting { .. })));
    assert!(matches!(rpe_per_frames(&gt, &gt, 5), Err(Error::TooFewPoses { needed: 6, .. })));
    assert!(matches!(drift(&gt, &gt, &[-1.0], 1, false), Err(Error::InvalidSetting { .. })));
    let mut bad = gt.clone();
    bad[3].translation.vector.x = f64::NAN;
    assert!(matches!(evaluate(&bad, &gt, &s), Err(Error::NonFinite { index: 3, .. })));
    assert!(ate(&gt[..1], &gt[..1], Alignment::None).is_ok());
}

#[test]
fn metrics_serialise_to_json() {
    let gt = helix(12);
    let m = evaluate(&scaled(&gt, 1.1), &gt, &EvalSettings::default()).unwrap();
    let v = serde_json::to_value(&m).unwrap();
    assert_eq!(v["frames"], 12);
    assert!(v["ate"]["translation_m"]["rmse"].as_f64().unwrap() > 0.0);
    assert!(v["drift"]["per_length"].is_array());
}

/// Reads KITTI poses (3x4 row-major per line).
fn read_kitti_poses(path: &std::path::Path) -> Option<Vec<Isometry3<f64>>> {
    let text = std::fs::read_to_string(path).ok()?;
    let mut out = Vec::new();
    for line in text.lines().filter(|l| !l.trim().is_empty()) {
        let v: Vec<f64> = line.split_whitespace().filter_map(|t| t.parse().ok()).collect();
        if v.len() != 12 {
            return None;
        }
        let r = nalgebra::Matrix3::new(v[0], v[1], v[2], v[4], v[5], v[6], v[8], v[9], v[10]);
        let rot = UnitQuaternion::from_matrix(&r);
        out.push(Isometry3::from_parts(Translation3::new(v[3], v[7], v[11]), rot));
    }
    Some(out)
}

#[test]
fn kitti_clip_default_lengths_and_sim3_of_scaled_copy() {
    let root = std::env::var("SLAM_DATA")
        .unwrap_or_else(|_| concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/data").to_string());
    let path = std::path::Path::new(&root).join("kitti/straight_51/poses.txt");
    if !path.exists() {
        assert!(std::env::var("CI").as_deref() != Ok("true"), "CI: missing test data {}", path.display());
        eprintln!("skipping: {} not found (set SLAM_DATA)", path.display());
        return;
    }
    let gt = read_kitti_poses(&path).unwrap();
    assert_eq!(gt.len(), 51);
    let m = evaluate(&scaled(&gt, 0.8), &gt, &EvalSettings::default()).unwrap();
    assert_eq!(m.drift.per_length.iter().map(|d| d.length_m).collect::<Vec<_>>(), vec![10.0, 20.0, 30.0, 40.0, 50.0]);
    assert!(m.drift.per_length.iter().all(|d| d.segments > 0));
    let sim = ate(&scaled(&gt, 0.8), &gt, Alignment::Sim3).unwrap();
    assert!((sim.transform.scale - 1.25).abs() < 1e-6 && sim.translation_m.max < 1e-6, "{sim:?}");
    // A scaled copy drifts by at most 20 % of the path (chords are shorter than paths).
    assert!(m.drift.translation_pct > 15.0 && m.drift.translation_pct <= 20.0 + 1e-9, "{:?}", m.drift);
}
