//! The KITTI odometry layout: `image_0|image_l` (left), `image_1|image_r` (right), or the
//! colour `image_2`/`image_3`; `calib.txt`; optional `poses.txt` and `times.txt`.

use std::path::Path;

use crate::error::{Error, Result};
use crate::image_sequence::ImageSequence;
use crate::rig::StereoRig;
use crate::trajectory::Trajectory;

/// Folder-name pairs tried, in order, with the projection rows their calibration uses.
const KITTI_PAIRS: [(&str, &str, usize, usize); 3] =
    [("image_0", "image_1", 0, 1), ("image_l", "image_r", 0, 1), ("image_2", "image_3", 2, 3)];

/// Whether `dir` looks like a KITTI odometry sequence.
pub fn is_kitti_layout(dir: &Path) -> bool {
    dir.join("calib.txt").is_file() && KITTI_PAIRS.iter().any(|(l, _, _, _)| dir.join(l).is_dir())
}

/// Opens a KITTI odometry sequence folder.
///
/// Ground truth comes from `poses.txt` in the folder (or `../../poses/NN.txt` of the official
/// tree when the folder is `sequences/NN`); timestamps from `times.txt` when present.
pub fn open_kitti(dir: &Path) -> Result<ImageSequence> {
    if !dir.is_dir() {
        return Err(Error::io(dir, std::io::Error::new(std::io::ErrorKind::NotFound, "no such folder")));
    }
    let calib = dir.join("calib.txt");
    let Some(&(l, r, pl, pr)) = KITTI_PAIRS.iter().find(|(l, _, _, _)| dir.join(l).is_dir()) else {
        return Err(Error::layout(
            dir,
            "not a KITTI sequence: expected image_0/image_1, image_l/image_r or image_2/image_3",
        ));
    };
    let mut seq = ImageSequence::from_folders("KITTI odometry", dir, &dir.join(l), &dir.join(r), |w, h| {
        StereoRig::from_kitti_calib_rows(&calib, pl, pr, w, h)
    })?;
    let times = dir.join("times.txt");
    if times.is_file() {
        let mut t = Trajectory::from_poses(vec![crate::Pose::identity(); seq.len()]);
        t.read_kitti_times(&times)?;
        seq.timestamps_s = t.timestamps_s;
    }
    let official = dir
        .file_name()
        .and_then(|n| n.to_str())
        .and_then(|n| dir.parent().and_then(|p| p.parent()).map(|root| root.join("poses").join(format!("{n}.txt"))));
    let poses = [Some(dir.join("poses.txt")), official].into_iter().flatten().find(|p| p.is_file());
    if let Some(poses) = poses {
        let traj = Trajectory::read_kitti(&poses)?;
        seq = seq.with_ground_truth(traj.poses, &poses)?;
    }
    Ok(seq)
}
