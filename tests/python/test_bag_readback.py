"""Decode a bag written by slam-camera's BagWriter with the independent Python MCAP/ROS 2 reader.

The example `write_test_bag` writes every message type (images, camera info, tf, poses, path,
point clouds, occupancy grid) and prints what it wrote as JSON; every message is decoded here
with `mcap_ros2.reader.read_ros2_messages` from the schemas stored in the bag alone.

Run: python3 -m pytest tests/python/test_bag_readback.py  (needs `pip install mcap mcap-ros2-support pytest`).
"""

import json
import math
import os
import pathlib
import struct
import subprocess

import pytest

try:
    from mcap_ros2.reader import read_ros2_messages
except ImportError as exc:  # pragma: no cover - depends on the environment
    if os.environ.get("CI") == "true":
        raise
    print(f"skipped: cannot import mcap_ros2 ({exc}); pip install mcap mcap-ros2-support")
    pytest.skip(f"mcap_ros2 not installed: {exc}", allow_module_level=True)

ROOT = pathlib.Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    out = tmp_path_factory.mktemp("bag") / "test.mcap"
    cmd = ["cargo", "run", "--release", "-q", "-p", "slam-camera", "--example", "write_test_bag", "--", str(out)]
    proc = subprocess.run(cmd, cwd=ROOT, check=True, capture_output=True, text=True)
    report = json.loads(proc.stdout)
    messages = {}
    for m in read_ros2_messages(str(out)):
        messages.setdefault(m.channel.topic, []).append((m.schema.name, m.ros_msg, m.log_time_ns))
    return report, messages


def close(a, b, tol=1e-12):
    return all(abs(x - y) <= tol for x, y in zip(a, b, strict=True))


def assert_pose(pose, expected):
    p, q = pose.position, pose.orientation
    assert close([p.x, p.y, p.z], expected["translation"])
    assert close([q.x, q.y, q.z, q.w], expected["rotation_xyzw"])


def stamp_s(header):
    return header.stamp.sec + header.stamp.nanosec * 1e-9


def test_topics_types_and_counts(written):
    report, messages = written
    n = report["frames"]
    expected = {
        "/kitti/left/image_rect": ("sensor_msgs/msg/Image", n),
        "/kitti/right/image_rect": ("sensor_msgs/msg/Image", n),
        "/kitti/left/camera_info": ("sensor_msgs/msg/CameraInfo", n),
        "/kitti/right/camera_info": ("sensor_msgs/msg/CameraInfo", n),
        "/tf": ("tf2_msgs/msg/TFMessage", n),
        "/kitti/pose": ("geometry_msgs/msg/PoseStamped", n),
        "/kitti/path": ("nav_msgs/msg/Path", 1),
        "/map/cloud": ("sensor_msgs/msg/PointCloud2", 1),
        "/map/cloud_xyz": ("sensor_msgs/msg/PointCloud2", 1),
        "/map/grid": ("nav_msgs/msg/OccupancyGrid", 1),
    }
    got = {topic: (msgs[0][0], len(msgs)) for topic, msgs in messages.items()}
    assert got == expected


def test_images_and_camera_info(written):
    report, messages = written
    w, h, rig = report["width"], report["height"], report["rig"]
    for side in ("left", "right"):
        for _, img, _ in messages[f"/kitti/{side}/image_rect"]:
            assert (img.width, img.height, img.encoding, img.step) == (w, h, "mono8", w)
            assert len(img.data) == w * h
            assert img.header.frame_id == f"kitti_{side}"
        for _, info, _ in messages[f"/kitti/{side}/camera_info"]:
            assert (info.width, info.height) == (w, h)
            p = list(info.p)
            assert close([p[0], p[2], p[5], p[6]], [rig["fx"], rig["cx"], rig["fy"], rig["cy"]])
            tx = -rig["fx"] * rig["baseline_m"] if side == "right" else 0.0
            assert math.isclose(p[3], tx, rel_tol=1e-12, abs_tol=1e-12)
            assert list(info.k) == [rig["fx"], 0.0, rig["cx"], 0.0, rig["fy"], rig["cy"], 0.0, 0.0, 1.0]


def test_tf_poses_and_path_match_what_was_written(written):
    report, messages = written
    poses = report["poses"]
    for (_, tf, log_ns), expected in zip(messages["/tf"], poses, strict=True):
        (t,) = tf.transforms
        assert (t.header.frame_id, t.child_frame_id) == ("world", "kitti_left")
        assert close([t.transform.translation.x, t.transform.translation.y, t.transform.translation.z],
                     expected["translation"])
        r = t.transform.rotation
        assert close([r.x, r.y, r.z, r.w], expected["rotation_xyzw"])
        assert abs(stamp_s(t.header) - expected["t"]) < 1e-9 and abs(log_ns * 1e-9 - expected["t"]) < 1e-9
    for (_, ps, _), expected in zip(messages["/kitti/pose"], poses, strict=True):
        assert ps.header.frame_id == "world"
        assert_pose(ps.pose, expected)
    (_, path, _), = messages["/kitti/path"]
    assert len(path.poses) == len(poses)
    for ps, expected in zip(path.poses, poses, strict=True):
        assert_pose(ps.pose, expected)
        assert abs(stamp_s(ps.header) - expected["t"]) < 1e-9


def test_point_clouds_have_pcl_fields_and_values(written):
    report, messages = written
    points, colours = report["cloud"]["points"], report["cloud"]["colours"]
    (_, cloud, _), = messages["/map/cloud"]
    fields = [(f.name, f.offset, f.datatype, f.count) for f in cloud.fields]
    assert fields == [("x", 0, 7, 1), ("y", 4, 7, 1), ("z", 8, 7, 1), ("rgb", 12, 7, 1)]
    assert (cloud.height, cloud.width, cloud.point_step) == (1, len(points), 16)
    assert cloud.row_step == 16 * len(points) and len(cloud.data) == cloud.row_step
    assert not cloud.is_bigendian and cloud.is_dense
    data = bytes(cloud.data)
    for i, (p, c) in enumerate(zip(points, colours, strict=True)):
        x, y, z, rgb = struct.unpack_from("<fffI", data, 16 * i)  # rgb: the float's bits
        assert close([x, y, z], p, tol=1e-6)
        assert rgb == (c[0] << 16) | (c[1] << 8) | c[2]
    (_, plain, _), = messages["/map/cloud_xyz"]
    assert [f.name for f in plain.fields] == ["x", "y", "z"]
    n = report["cloud"]["xyz_only_points"]
    assert (plain.width, plain.point_step, len(plain.data)) == (n, 12, 12 * n)


def test_occupancy_grid(written):
    report, messages = written
    g = report["grid"]
    (_, grid, _), = messages["/map/grid"]
    assert (grid.info.width, grid.info.height, grid.info.resolution) == (g["width"], g["height"], g["resolution_m"])
    assert_pose(grid.info.origin, g["origin"])
    assert list(grid.data) == g["cells"]
