//! Every reader on every real recording in the shared data folder.

use slam_camera::middlebury::MiddleburyPair;
use slam_camera::{StereoSource, Trajectory, open_kitti, require_data};

#[test]
fn kitti_clip_loads_with_calibration_and_ground_truth() {
    let dir = require_data!("kitti/straight_51");
    let mut seq = open_kitti(&dir).unwrap();
    assert_eq!(seq.frame_count(), Some(51));
    let rig = *seq.rig();
    assert_eq!((rig.width, rig.height), (1226, 370));
    assert!((rig.fx - 707.0912).abs() < 1e-6);
    assert!((rig.baseline_m - 0.537).abs() < 1e-3, "baseline {}", rig.baseline_m);
    let gt = seq.ground_truth().unwrap().to_vec();
    assert_eq!(gt.len(), 51);
    // ~1 m per frame, ~50 m in all, mostly straight ahead (+z).
    let path: f64 = gt.windows(2).map(|w| (w[1].translation.vector - w[0].translation.vector).norm()).sum();
    assert!((40.0..60.0).contains(&path), "path length {path}");
    let first = seq.next().unwrap().unwrap();
    assert!(!first.left.is_colour());
    assert_eq!((first.width(), first.height()), (1226, 370));
    assert_eq!(first.ground_truth, Some(gt[0]));
    assert_eq!(seq.by_ref().count(), 50, "the remaining frames all decode");
}

#[test]
fn middlebury_pairs_load_with_scaled_ground_truth() {
    // (folder, width, height, max disparity range from the data README)
    for (name, w, h, max_lo, max_hi) in
        [("tsukuba", 384, 288, 13.0, 16.0), ("cones", 450, 375, 50.0, 64.0), ("teddy", 450, 375, 50.0, 64.0)]
    {
        let dir = require_data!(&format!("middlebury/{name}"));
        let pair = MiddleburyPair::open(&dir).unwrap();
        assert_eq!((pair.width(), pair.height()), (w, h), "{name}");
        assert!(pair.left.is_colour(), "{name}");
        let gt = pair.disparity_left_px.as_ref().unwrap();
        assert_eq!(gt.len(), (w * h) as usize);
        let max = pair.max_disparity_px().unwrap();
        assert!((max_lo..=max_hi).contains(&max), "{name}: max gt disparity {max}");
        let known = gt.iter().filter(|v| v.is_finite()).count() as f64 / gt.len() as f64;
        assert!(known > 0.5, "{name}: only {known} of gt known");
        if name != "tsukuba" {
            assert!(pair.disparity_right_px.is_some(), "{name} ships a right-view disparity");
        }
    }
}

#[test]
fn rgbd_ground_truth_poses_load_as_tum_rows() {
    let dir = require_data!("rgbd");
    // The RGB-D sets store `tx ty tz qx qy qz qw` (no timestamp): read them as TUM by
    // prefixing the frame index.
    for (file, count) in
        [("tum_fr1_xyz_pair/pose_prev.txt", 1), ("icl_nuim_5/pose.txt", 5), ("slambook_rgbd_5/pose.txt", 5)]
    {
        let text = std::fs::read_to_string(dir.join(file)).unwrap();
        let tum: String =
            text.lines().filter(|l| !l.trim().is_empty()).enumerate().map(|(i, l)| format!("{i} {l}\n")).collect();
        let tmp = tempfile::NamedTempFile::new().unwrap();
        std::fs::write(tmp.path(), tum).unwrap();
        let traj = Trajectory::read_tum(tmp.path()).unwrap();
        assert_eq!(traj.len(), count, "{file}");
    }
}
