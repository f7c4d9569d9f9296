//! CDR encoders of the ROS 2 messages [`BagWriter`](super::BagWriter) writes, from plain data.

use nalgebra::Isometry3;

use super::cdr::CdrWriter;
use super::messages::RosTime;
use crate::frame::FrameImage;
use crate::rig::StereoRig;

/// `sensor_msgs/msg/PointField` datatype of 32-bit floats.
pub const POINT_FIELD_FLOAT32: u8 = 7;

/// A 2-D occupancy grid as plain data (the map type lives downstream).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OccupancyGridData<'a> {
    /// Cells along x.
    pub width: u32,
    /// Cells along y.
    pub height: u32,
    /// Cell edge, metres.
    pub resolution_m: f32,
    /// Pose of cell (0, 0)'s corner in the grid's frame.
    pub origin: Isometry3<f64>,
    /// Row-major occupancy, `width * height` values: -1 unknown, 0 free .. 100 occupied.
    pub cells: &'a [i8],
}

fn header(w: &mut CdrWriter, stamp: RosTime, frame_id: &str) {
    w.i32(stamp.sec).u32(stamp.nanosec).string(frame_id);
}

fn pose(w: &mut CdrWriter, p: &Isometry3<f64>) {
    let t = p.translation.vector;
    let q = p.rotation.coords; // (i, j, k, w)
    w.f64(t.x).f64(t.y).f64(t.z).f64(q.x).f64(q.y).f64(q.z).f64(q.w);
}

/// `sensor_msgs/msg/Image`: `mono8` for grey, `rgb8` for colour, rows packed.
pub fn image(stamp: RosTime, frame_id: &str, img: &FrameImage) -> Vec<u8> {
    let (encoding, channels, data): (&str, u32, &[u8]) = match img {
        FrameImage::Gray(g) => ("mono8", 1, g.as_raw()),
        FrameImage::Rgb(c) => ("rgb8", 3, c.as_raw()),
    };
    let mut w = CdrWriter::with_capacity(data.len() + 64);
    header(&mut w, stamp, frame_id);
    w.u32(img.height()).u32(img.width()).string(encoding).u8(0).u32(img.width() * channels).bytes(data);
    w.finish()
}

/// `sensor_msgs/msg/CameraInfo` of the left (`right = false`) or right camera of a rectified
/// rig: no distortion, R = I, P\[3\] = -fx * baseline on the right camera.
pub fn camera_info(stamp: RosTime, frame_id: &str, rig: &StereoRig, right: bool) -> Vec<u8> {
    let tx = if right { -rig.fx * rig.baseline_m } else { 0.0 };
    let k = [rig.fx, 0.0, rig.cx, 0.0, rig.fy, rig.cy, 0.0, 0.0, 1.0];
    let r = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
    let p = [rig.fx, 0.0, rig.cx, tx, 0.0, rig.fy, rig.cy, 0.0, 0.0, 0.0, 1.0, 0.0];
    let mut w = CdrWriter::with_capacity(400);
    header(&mut w, stamp, frame_id);
    w.u32(rig.height).u32(rig.width).string("plumb_bob").sequence_len(5);
    for _ in 0..5 {
        w.f64(0.0);
    }
    k.iter().chain(&r).chain(&p).for_each(|v| {
        w.f64(*v);
    });
    w.u32(0).u32(0); // binning
    w.u32(0).u32(0).u32(0).u32(0).u8(0); // roi: full image
    w.finish()
}

/// `tf2_msgs/msg/TFMessage` with one transform `parent -> child` (`T_parent_child`).
pub fn tf_message(stamp: RosTime, parent_frame: &str, child_frame: &str, t_parent_child: &Isometry3<f64>) -> Vec<u8> {
    let mut w = CdrWriter::with_capacity(160);
    w.sequence_len(1);
    header(&mut w, stamp, parent_frame);
    w.string(child_frame);
    pose(&mut w, t_parent_child); // Transform = Vector3 + Quaternion, same layout as Pose
    w.finish()
}

/// `geometry_msgs/msg/PoseStamped`.
pub fn pose_stamped(stamp: RosTime, frame_id: &str, p: &Isometry3<f64>) -> Vec<u8> {
    let mut w = CdrWriter::with_capacity(120);
    header(&mut w, stamp, frame_id);
    pose(&mut w, p);
    w.finish()
}

/// `nav_msgs/msg/Path` of `(stamp, pose)` pairs, all in `frame_id`.
pub fn path(stamp: RosTime, frame_id: &str, poses: &[(RosTime, Isometry3<f64>)]) -> Vec<u8> {
    let mut w = CdrWriter::with_capacity(64 + poses.len() * (96 + frame_id.len()));
    header(&mut w, stamp, frame_id);
    w.sequence_len(poses.len());
    for (t, p) in poses {
        header(&mut w, *t, frame_id);
        pose(&mut w, p);
    }
    w.finish()
}

/// `sensor_msgs/msg/PointCloud2`, unorganised (height 1): float32 `x`, `y`, `z` and, with
/// colours, `rgb` packed as PCL and RViz expect (the bits of `0x00RRGGBB` reinterpreted as a
/// float32). `colours`, when given, must have one entry per point (checked by the caller).
pub fn point_cloud2(stamp: RosTime, frame_id: &str, points: &[[f32; 3]], colours: Option<&[[u8; 3]]>) -> Vec<u8> {
    let point_step: u32 = if colours.is_some() { 16 } else { 12 };
    let mut data = Vec::with_capacity(points.len() * point_step as usize);
    for (i, p) in points.iter().enumerate() {
        for v in p {
            data.extend_from_slice(&v.to_le_bytes());
        }
        if let Some(c) = colours {
            let [r, g, b] = c.get(i).copied().unwrap_or([0, 0, 0]);
            let packed = (u32::from(r) << 16) | (u32::from(g) << 8) | u32::from(b);
            data.extend_from_slice(&f32::from_bits(packed).to_le_bytes());
        }
    }
    let is_dense = points.iter().all(|p| p.iter().all(|v| v.is_finite()));
    let mut w = CdrWriter::with_capacity(data.len() + 200);
    header(&mut w, stamp, frame_id);
    w.u32(1).u32(points.len() as u32);
    let names: &[&str] = if colours.is_some() { &["x", "y", "z", "rgb"] } else { &["x", "y", "z"] };
    w.sequence_len(names.len());
    for (i, name) in names.iter().enumerate() {
        w.string(name).u32(4 * i as u32).u8(POINT_FIELD_FLOAT32).u32(1);
    }
    w.u8(0).u32(point_step).u32(point_step * points.len() as u32).bytes(&data).u8(u8::from(is_dense));
    w.finish()
}

/// `nav_msgs/msg/OccupancyGrid` (`map_load_time` = `stamp`).
pub fn occupancy_grid(stamp: RosTime, frame_id: &str, grid: &OccupancyGridData<'_>) -> Vec<u8> {
    let mut w = CdrWriter::with_capacity(grid.cells.len() + 160);
    header(&mut w, stamp, frame_id);
    w.i32(stamp.sec).u32(stamp.nanosec).f32(grid.resolution_m).u32(grid.width).u32(grid.height);
    pose(&mut w, &grid.origin);
    w.sequence_len(grid.cells.len());
    for v in grid.cells {
        w.u8(v.to_le_bytes()[0]);
    }
    w.finish()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bag::messages::{RosCameraInfo, RosImage};

    #[test]
    fn image_and_camera_info_decode_back() {
        let img = FrameImage::Gray(image::GrayImage::from_fn(5, 3, |x, y| image::Luma([(x + 10 * y) as u8])));
        let stamp = RosTime { sec: 3, nanosec: 7 };
        let msg = image(stamp, "cam", &img);
        let back = RosImage::decode(&msg).unwrap();
        assert_eq!((back.width, back.height, back.step, back.encoding), (5, 3, 5, "mono8"));
        assert_eq!((back.header.stamp, back.header.frame_id), (stamp, "cam"));
        let FrameImage::Gray(g) = &img else { unreachable!() };
        assert_eq!(back.data, g.as_raw().as_slice());
        let rig = StereoRig::new(700.0, 701.0, 600.0, 180.0, 0.5, 1226, 370).unwrap();
        let info = RosCameraInfo::decode(&camera_info(stamp, "r", &rig, true)).unwrap();
        assert_eq!(info.p[3], -350.0);
        assert_eq!((info.width, info.height, info.d.len()), (1226, 370, 5));
        assert_eq!(info.k, [700.0, 0.0, 600.0, 0.0, 701.0, 180.0, 0.0, 0.0, 1.0]);
    }

    #[test]
    fn point_cloud_packs_rgb_like_pcl() {
        let msg = point_cloud2(RosTime::default(), "map", &[[1.0, 2.0, 3.0]], Some(&[[255, 128, 1]]));
        // The last 4 data bytes are 0x00FF8001 little endian, followed by is_dense = 1.
        let n = msg.len();
        assert_eq!(&msg[n - 5..], &[0x01, 0x80, 0xff, 0x00, 1]);
    }
}
