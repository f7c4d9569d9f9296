//! `slam-rs info`: what a path holds.

use std::path::PathBuf;

use anyhow::{Context, bail};
use serde_json::json;
use slam_camera::{StereoSource, Trajectory};

/// Arguments of `slam-rs info`.
#[derive(Debug, clap::Args)]
pub struct InfoArgs {
    /// A KITTI sequence folder, a stereo folder (left/ right/), a Middlebury pair folder, a ROS 2
    /// bag (.mcap or a rosbag2 folder), a point cloud (.ply, .pcd, .xyz) or a trajectory file
    /// (TUM or KITTI).
    pub path: PathBuf,
    /// Print one JSON object instead of text.
    #[arg(long)]
    pub json: bool,
}

/// Runs `slam-rs info`.
pub fn run(args: InfoArgs) -> anyhow::Result<()> {
    let path = &args.path;
    if !path.exists() {
        bail!("{}: no such file or folder", path.display());
    }
    let report = if super::input::is_bag(path) {
        let info = slam_camera::bag::bag_info(path)?;
        if !args.json {
            print_bag(&info);
            return Ok(());
        }
        serde_json::to_value(&info)?
    } else if path.is_file() && is_cloud_file(path) {
        cloud_report(path)?
    } else if path.is_file() {
        let traj = Trajectory::read(path).with_context(|| format!("{} is not a trajectory file", path.display()))?;
        let length: f64 =
            traj.poses.windows(2).map(|w| (w[1].translation.vector - w[0].translation.vector).norm()).sum();
        json!({"kind": "trajectory", "path": path, "poses": traj.len(), "path_length_m": length})
    } else if slam_camera::kitti::is_kitti_layout(path) || slam_camera::folder::is_folder_layout(path) {
        let seq = if slam_camera::kitti::is_kitti_layout(path) {
            slam_camera::open_kitti(path)?
        } else {
            slam_camera::open_folder(path, None)?
        };
        let rig = *seq.rig();
        let gt_length = seq
            .ground_truth()
            .map(|g| g.windows(2).map(|w| (w[1].translation.vector - w[0].translation.vector).norm()).sum::<f64>());
        let colour = seq.frame(0).map(|f| f.left.is_colour()).unwrap_or(false);
        json!({
            "kind": seq.layout, "path": path, "frames": seq.len(), "description": seq.describe(),
            "rig": rig, "colour": colour, "ground_truth_path_length_m": gt_length,
        })
    } else if slam_camera::middlebury::is_middlebury_layout(path) {
        let pair = slam_camera::MiddleburyPair::open(path)?;
        json!({
            "kind": "Middlebury pair", "path": path, "width": pair.width(), "height": pair.height(),
            "colour": pair.left.is_colour(), "ground_truth_left": pair.disparity_left_px.is_some(),
            "ground_truth_right": pair.disparity_right_px.is_some(), "max_gt_disparity_px": pair.max_disparity_px(),
            "rig": pair.rig,
        })
    } else {
        bail!(
            "{}: not a dataset slam-rs understands (KITTI: calib.txt + image_0/image_1 or image_l/image_r; stereo folder: left/ + right/; Middlebury: left/right images with disp_left)",
            path.display()
        );
    };
    if args.json {
        crate::output::print_json(&report)
    } else {
        print_human(&report);
        Ok(())
    }
}

/// Whether `path` names a point-cloud file by its extension (`.txt` stays a trajectory).
fn is_cloud_file(path: &std::path::Path) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| ["ply", "pcd", "xyz"].contains(&e.to_ascii_lowercase().as_str()))
}

/// Point count, attributes and extent of a point-cloud file.
fn cloud_report(path: &std::path::Path) -> anyhow::Result<serde_json::Value> {
    let cloud = slam_cloud::io::read_cloud(path)?;
    let finite: Vec<_> = cloud.positions.iter().filter(|p| p.coords.iter().all(|v| v.is_finite())).collect();
    let n = finite.len();
    let extent = cloud.aabb().map(|b| {
        let corner = |p: nalgebra::Point3<f32>| [f64::from(p.x), f64::from(p.y), f64::from(p.z)];
        let sum = finite
            .iter()
            .fold([0.0f64; 3], |s, p| [s[0] + f64::from(p.x), s[1] + f64::from(p.y), s[2] + f64::from(p.z)]);
        json!({"min_m": corner(b.min), "max_m": corner(b.max), "centroid_m": sum.map(|s| s / n as f64)})
    });
    Ok(json!({
        "kind": "point cloud", "path": path, "points": cloud.len(), "finite_points": n,
        "colours": cloud.colors.is_some(), "normals": cloud.normals.is_some(), "extent": extent,
    }))
}

fn print_bag(info: &slam_camera::bag::BagInfo) {
    println!("{}: {} messages in {} file(s)", info.path.display(), info.message_count, info.files.len());
    println!("{:<40} {:<36} {:>8} {:>9}", "topic", "type", "count", "rate Hz");
    for t in &info.topics {
        let rate = t.rate_hz.map_or("-".to_string(), |r| format!("{r:.2}"));
        println!("{:<40} {:<36} {:>8} {:>9}", t.name, t.message_type, t.message_count, rate);
    }
    match (&info.stereo_pair.topics, &info.stereo_pair.reason) {
        (Some(topics), _) => println!("stereo pair: {}", serde_json::to_string(topics).unwrap_or_default()),
        (None, Some(reason)) => println!("stereo pair: none ({reason})"),
        (None, None) => println!("stereo pair: none"),
    }
    for w in &info.warnings {
        println!("warning: {w}");
    }
}

fn print_human(report: &serde_json::Value) {
    if let Some(obj) = report.as_object() {
        for (k, v) in obj {
            println!("{k:>28}: {}", if let Some(s) = v.as_str() { s.to_string() } else { v.to_string() });
        }
    }
}
