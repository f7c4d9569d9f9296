//! Opening whatever a user names as input: a `sim:<preset>`, a KITTI folder, a stereo folder
//! or a ROS 2 bag (a `.mcap` file or a rosbag2 folder with `metadata.yaml`).

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use slam_camera::StereoSource;
use slam_camera::bag::{BagOptions, BagStereoSource};

use super::simulate::SimArgs;

/// Options for opening an input, shared by `run` and `record`.
#[derive(Debug, Clone, clap::Args)]
pub struct InputArgs {
    /// Rig file (rig.toml or KITTI calib.txt) overriding the input's own calibration.
    #[arg(long)]
    pub rig: Option<PathBuf>,
    /// Left image topic of a bag (default: picked automatically).
    #[arg(long)]
    pub left: Option<String>,
    /// Right image topic of a bag (default: picked automatically).
    #[arg(long)]
    pub right: Option<String>,
    /// First frame to use.
    #[arg(long, default_value_t = 0)]
    pub start: usize,
    /// Number of frames to use (default: all).
    #[arg(long)]
    pub max_frames: Option<usize>,
    #[command(flatten)]
    pub sim: SimArgs,
}

/// Whether `path` is a ROS 2 bag (an `.mcap` file or a folder with `metadata.yaml` or `.mcap` files).
pub fn is_bag(path: &Path) -> bool {
    if path.is_file() {
        return path.extension().is_some_and(|e| e == "mcap");
    }
    path.join("metadata.yaml").is_file()
}

/// Opens `input` as a stereo source.
pub fn open_source(input: &str, args: &InputArgs) -> anyhow::Result<Box<dyn StereoSource>> {
    if let Some(preset) = input.strip_prefix("sim:") {
        let preset = slam_sim::Preset::from_name(preset)?;
        let mut config = args.sim.config();
        if config.frames.is_none()
            && let Some(n) = args.max_frames
        {
            config.frames = Some(n.max(2));
        }
        let seq = preset.sequence(&config)?;
        return Ok(Box::new(seq.into_source()));
    }
    let path = Path::new(input);
    if !path.exists() {
        bail!(
            "{input}: no such file or folder (expected a KITTI folder, a stereo folder with left/ and right/, a .mcap bag or sim:<lateral|frontal|circle|corridor>)"
        );
    }
    if is_bag(path) {
        let rig_override = match &args.rig {
            Some(p) => {
                Some(slam_camera::StereoRig::from_toml_file(p).with_context(|| "--rig for a bag must be a rig.toml")?)
            }
            None => None,
        };
        let options = BagOptions {
            left_topic: args.left.clone(),
            right_topic: args.right.clone(),
            rig_override,
            ..BagOptions::default()
        };
        return Ok(Box::new(BagStereoSource::open_with(path, &options)?));
    }
    let seq = if slam_camera::kitti::is_kitti_layout(path) && args.rig.is_none() {
        slam_camera::open_kitti(path)?
    } else if slam_camera::folder::is_folder_layout(path) {
        slam_camera::open_folder(path, args.rig.as_deref())?
    } else if slam_camera::kitti::is_kitti_layout(path) {
        let mut seq = slam_camera::open_kitti(path)?;
        if let Some(rig) = &args.rig {
            seq.rig = slam_camera::folder::rig_from_file(rig, seq.rig.width, seq.rig.height)?;
        }
        seq
    } else {
        bail!(
            "{input}: not a dataset slam-rs can run on (KITTI: calib.txt + image_0/image_1 or image_l/image_r; stereo folder: left/ + right/; ROS 2 bag: .mcap or metadata.yaml)"
        );
    };
    let count = args.max_frames.unwrap_or(usize::MAX);
    Ok(Box::new(seq.truncate(args.start, count)))
}
