//! Writes a ROS 2 bag with every message type `BagWriter` supports, for external decoders.
//!
//! `cargo run --release -p slam-camera --example write_test_bag -- OUT.mcap`
//!
//! Frames: the first 3 of the shared KITTI clip (synthetic 64x48 frames when it is absent),
//! with camera info, `/tf` (world -> camera), `PoseStamped` per frame, a `Path`, a coloured and
//! a plain `PointCloud2` and an `OccupancyGrid`. Prints what it wrote as JSON on stdout.

use std::path::PathBuf;

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use serde_json::json;
use slam_camera::bag::{BagWriter, OccupancyGridData};
use slam_camera::{FrameImage, StereoFrame, StereoRig, StereoSource};

fn frames() -> Result<(Vec<StereoFrame>, StereoRig, &'static str), Box<dyn std::error::Error>> {
    if let Ok(dir) = slam_camera::shared_data::locate("kitti/straight_51") {
        let seq = slam_camera::open_kitti(&dir)?.truncate(0, 3);
        let rig = *seq.rig();
        let frames = seq.collect::<Result<Vec<_>, _>>()?;
        return Ok((frames, rig, "kitti/straight_51"));
    }
    let rig = StereoRig::new(50.0, 50.0, 32.0, 24.0, 0.2, 64, 48)?;
    let mut out = Vec::new();
    for i in 0..3 {
        let img = |s: u32| image::GrayImage::from_fn(64, 48, |x, y| image::Luma([((x + s) * 3 + y) as u8]));
        let mut f =
            StereoFrame::new(i, i as f64, FrameImage::Gray(img(i as u32)), FrameImage::Gray(img(i as u32 + 2)))?;
        f.ground_truth = Some(Isometry3::translation(0.0, 0.0, i as f64));
        out.push(f);
    }
    Ok((out, rig, "synthetic"))
}

fn pose_json(t: f64, p: &Isometry3<f64>) -> serde_json::Value {
    let q = p.rotation.coords;
    json!({"t": t, "translation": [p.translation.x, p.translation.y, p.translation.z], "rotation_xyzw": [q.x, q.y, q.z, q.w]})
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let out = PathBuf::from(args.iter().find(|a| !a.starts_with("--")).ok_or("usage: write_test_bag OUT.mcap")?);
    let (frames, rig, source) = frames()?;
    let mut w = BagWriter::create(&out)?;
    let mut poses = Vec::new();
    for f in &frames {
        let t = 10.0 + f.timestamp_s * 0.1; // 10 Hz from 10 s
        w.write_image("/kitti/left/image_rect", t, "kitti_left", &f.left)?;
        w.write_camera_info("/kitti/left/camera_info", t, "kitti_left", &rig, false)?;
        w.write_image("/kitti/right/image_rect", t, "kitti_right", &f.right)?;
        w.write_camera_info("/kitti/right/camera_info", t, "kitti_right", &rig, true)?;
        // Use the ground truth, tilted a little so the rotation is not the identity.
        let tilt = UnitQuaternion::from_euler_angles(0.01 * f.index as f64, 0.2, -0.05);
        let pose =
            f.ground_truth.unwrap_or_else(Isometry3::identity) * Isometry3::from_parts(Translation3::identity(), tilt);
        w.write_tf("/tf", t, "world", "kitti_left", &pose)?;
        w.write_pose("/kitti/pose", t, "world", &pose)?;
        poses.push((t, pose));
    }
    let t_end = poses.last().map_or(10.0, |p| p.0);
    w.write_path("/kitti/path", t_end, "world", &poses)?;
    let points: Vec<[f32; 3]> =
        (0..100).map(|i| [i as f32 * 0.1, (i % 7) as f32 - 3.0, 5.0 + (i % 11) as f32 * 0.25]).collect();
    let colours: Vec<[u8; 3]> = (0..100).map(|i| [(i * 2) as u8, 255 - i as u8, (i * 37 % 256) as u8]).collect();
    w.write_point_cloud("/map/cloud", t_end, "world", &points, Some(&colours))?;
    w.write_point_cloud("/map/cloud_xyz", t_end, "world", &points[..10], None)?;
    let cells: Vec<i8> = (0..12).map(|i| [-1i8, 0, 50, 100][i % 4]).collect();
    let origin = Isometry3::new(Vector3::new(-1.0, -0.5, 0.0), Vector3::new(0.0, 0.0, 0.3));
    let grid = OccupancyGridData { width: 4, height: 3, resolution_m: 0.5, origin, cells: &cells };
    w.write_occupancy_grid("/map/grid", t_end, "world", &grid)?;
    w.finish()?;

    let report = json!({
        "source": source,
        "frames": frames.len(),
        "width": rig.width,
        "height": rig.height,
        "rig": {"fx": rig.fx, "fy": rig.fy, "cx": rig.cx, "cy": rig.cy, "baseline_m": rig.baseline_m},
        "poses": poses.iter().map(|(t, p)| pose_json(*t, p)).collect::<Vec<_>>(),
        "cloud": {"points": points, "colours": colours, "xyz_only_points": 10},
        "grid": {"width": 4, "height": 3, "resolution_m": 0.5, "origin": pose_json(t_end, &origin), "cells": cells},
    });
    println!("{report}");

    Ok(())
}
