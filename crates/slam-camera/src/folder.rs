//! A plain folder of stereo pairs: `left/` and `right/` with same-named images, and a rig file
//! (`rig.toml`, KITTI `calib.txt` or ROS `left.yaml` + `right.yaml`), optionally ground truth in
//! `poses.txt` (KITTI rows) or `groundtruth.txt` (TUM).

use std::path::Path;

use crate::error::{Error, Result};
use crate::image_sequence::ImageSequence;
use crate::rig::StereoRig;
use crate::trajectory::Trajectory;

/// Whether `dir` looks like a stereo folder (`left/` and `right/` subfolders).
pub fn is_folder_layout(dir: &Path) -> bool {
    dir.join("left").is_dir() && dir.join("right").is_dir()
}

/// Opens a folder of stereo pairs; `rig_file` overrides the rig found in the folder.
pub fn open_folder(dir: &Path, rig_file: Option<&Path>) -> Result<ImageSequence> {
    if !dir.is_dir() {
        return Err(Error::io(dir, std::io::Error::new(std::io::ErrorKind::NotFound, "no such folder")));
    }
    if !is_folder_layout(dir) {
        return Err(Error::layout(dir, "not a stereo folder: expected left/ and right/ subfolders of images"));
    }
    let mut seq =
        ImageSequence::from_folders(
            "stereo folder",
            dir,
            &dir.join("left"),
            &dir.join("right"),
            |w, h| match rig_file {
                Some(path) => rig_from_file(path, w, h),
                None => StereoRig::find_in(dir, w, h),
            },
        )?;
    for (name, tum) in [("poses.txt", false), ("groundtruth.txt", true)] {
        let path = dir.join(name);
        if path.is_file() {
            let traj = if tum { Trajectory::read_tum(&path)? } else { Trajectory::read(&path)? };
            if tum {
                seq.timestamps_s = traj.timestamps_s.clone();
            }
            seq = seq.with_ground_truth(traj.poses, &path)?;
            break;
        }
    }
    Ok(seq)
}

/// Reads a rig from a `.toml` file or a KITTI `calib.txt`, taking the image size given.
pub fn rig_from_file(path: &Path, width: u32, height: u32) -> Result<StereoRig> {
    match path.extension().and_then(|e| e.to_str()) {
        Some("toml") => StereoRig::from_toml_file(path).map(|r| r.with_size(width, height)),
        _ => StereoRig::from_kitti_calib(path, width, height),
    }
}
