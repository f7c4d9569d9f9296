"""`slam-rs run --mcap` output decoded by the official Python MCAP / ROS 2 readers.

Every message decodes from the schemas stored in the bag alone; the map PointCloud2 has the
x, y, z, rgb fields and as many points as map.ply; the per-frame poses equal trajectory.txt.

Run: python3 -m pytest tests/python/test_run_mcap_readback.py (needs mcap, mcap-ros2-support).
"""

import os
import pathlib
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
FRAMES = 6


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    cmd = ["cargo", "run", "--release", "-q", "--bin", "slam-rs", "--", "run", "sim:lateral", "--frames", str(FRAMES),
           "--width", "320", "--height", "240", "--out", str(out), "--mcap", str(out / "run.mcap"), "--json"]
    subprocess.run(cmd, cwd=ROOT, check=True, capture_output=True, text=True)
    messages = {}
    for m in read_ros2_messages(str(out / "run.mcap")):
        messages.setdefault(m.channel.topic, []).append((m.schema.name, m.ros_msg))
    return out, messages


def ply_vertex_count(path):
    with open(path, "rb") as f:
        for line in f:
            if line.startswith(b"element vertex"):
                return int(line.split()[2])
    raise AssertionError("no vertex element")


def test_every_topic_decodes_with_its_type(run_dir):
    _, messages = run_dir
    expected = {
        "/tf": ("tf2_msgs/msg/TFMessage", FRAMES),
        "/slam/pose": ("geometry_msgs/msg/PoseStamped", FRAMES),
        "/camera/left/image_rect": ("sensor_msgs/msg/Image", FRAMES),
        "/camera/left/camera_info": ("sensor_msgs/msg/CameraInfo", FRAMES),
        "/slam/path": ("nav_msgs/msg/Path", 1),
        "/slam/map": ("sensor_msgs/msg/PointCloud2", 1),
        "/slam/occupancy": ("nav_msgs/msg/OccupancyGrid", 1),
    }
    for topic, (type_name, count) in expected.items():
        got = messages.get(topic, [])
        assert len(got) == count, f"{topic}: {len(got)} messages"
        assert all(schema == type_name for schema, _ in got), topic


def test_point_cloud_fields_and_size_match_map_ply(run_dir):
    out, messages = run_dir
    (_, cloud), = messages["/slam/map"]
    names = [f.name for f in cloud.fields]
    assert names[:3] == ["x", "y", "z"] and "rgb" in names
    n = cloud.width * cloud.height
    assert n == ply_vertex_count(out / "map.ply")
    assert cloud.row_step == cloud.point_step * cloud.width
    assert len(cloud.data) == cloud.row_step * cloud.height


def test_poses_match_trajectory_file(run_dir):
    out, messages = run_dir
    rows = [list(map(float, line.split())) for line in (out / "trajectory.txt").read_text().splitlines() if line.strip()]
    assert len(rows) == FRAMES
    for (_, msg), row in zip(messages["/slam/pose"], rows, strict=True):
        p, q = msg.pose.position, msg.pose.orientation
        assert abs(msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9 - row[0]) < 1e-6
        for a, b in zip([p.x, p.y, p.z, q.x, q.y, q.z, q.w], row[1:], strict=True):
            assert abs(a - b) < 1e-6
    (_, grid), = messages["/slam/occupancy"]
    assert len(grid.data) == grid.info.width * grid.info.height
    assert set(grid.data) <= {-1, 0, 100}
