"""PointCloud: array round trips, attribute checks, filters and files against numpy truth."""

import numpy as np
import pytest

import slam_rs
from conftest import require_data, rigid, structured_cloud


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("order", ["C", "F"])
def test_points_round_trip(dtype, order):
    rng = np.random.default_rng(1)
    pts = np.asarray(rng.uniform(-10, 10, (1000, 3)), dtype=dtype, order=order)
    cloud = slam_rs.PointCloud(pts)
    assert len(cloud) == 1000
    out = cloud.points
    assert out.dtype == np.float32 and out.shape == (1000, 3)
    np.testing.assert_array_equal(out, pts.astype(np.float32))


def test_strided_view_and_list_inputs():
    base = np.arange(60, dtype=np.float64).reshape(10, 6)
    view = base[::2, ::2]  # (5, 3), non-contiguous
    np.testing.assert_array_equal(slam_rs.PointCloud(view).points, view.astype(np.float32))
    np.testing.assert_array_equal(slam_rs.PointCloud([[1, 2, 3.5]]).points, [[1, 2, 3.5]])


def test_colors_and_normals_round_trip():
    rng = np.random.default_rng(2)
    pts = rng.normal(size=(50, 3))
    colors = rng.integers(0, 256, (50, 3), dtype=np.uint8)
    normals = rng.normal(size=(50, 3)).astype(np.float32)
    cloud = slam_rs.PointCloud(pts, colors=colors, normals=normals)
    np.testing.assert_array_equal(cloud.colors, colors)
    np.testing.assert_array_equal(cloud.normals, normals)
    # Open3D-style float colours in [0, 1].
    cloud.colors = colors / 255.0
    np.testing.assert_array_equal(cloud.colors, colors)
    cloud.colors = None
    assert cloud.colors is None and not cloud.has_colors


@pytest.mark.parametrize(
    "bad, match",
    [
        (np.zeros((4, 2)), r"shape \(N, 3\)"),
        (np.zeros((4, 3, 1)), r"shape \(N, 3\)"),
        (np.zeros((4, 3), dtype=np.int32), "float32 or float64"),
        (np.array([[0, 0, 0], [1, np.nan, 0]], dtype=np.float64), "row 1 is not finite"),
        (np.array([[np.inf, 0, 0]], dtype=np.float32), "row 0 is not finite"),
    ],
)
def test_bad_points_raise(bad, match):
    with pytest.raises(slam_rs.InvalidInputError, match=match) as info:
        slam_rs.PointCloud(bad)
    assert isinstance(info.value, ValueError) and isinstance(info.value, slam_rs.SlamError)


def test_bad_attributes_raise():
    cloud = slam_rs.PointCloud(np.zeros((5, 3)))
    with pytest.raises(slam_rs.InvalidInputError, match="5 points"):
        cloud.colors = np.zeros((4, 3), dtype=np.uint8)
    with pytest.raises(slam_rs.InvalidInputError, match=r"\[0, 1\]"):
        cloud.colors = np.full((5, 3), 2.0)
    with pytest.raises(slam_rs.InvalidInputError, match="uint8"):
        cloud.colors = np.zeros((5, 3), dtype=np.int16)


def test_transform_matches_numpy():
    rng = np.random.default_rng(3)
    pts = rng.uniform(-5, 5, (200, 3))
    t = rigid([1, 2, 3], 0.4, [0.5, -1.0, 2.0])
    cloud = slam_rs.PointCloud(pts, normals=np.tile([0.0, 0.0, 1.0], (200, 1)))
    moved = cloud.transformed(t)
    expected = pts.astype(np.float32).astype(np.float64) @ t[:3, :3].T + t[:3, 3]
    np.testing.assert_allclose(moved.points, expected, atol=1e-5)
    np.testing.assert_allclose(moved.normals, np.tile(t[:3, 2], (200, 1)), atol=1e-6)
    cloud.transform(t)
    np.testing.assert_array_equal(cloud.points, moved.points)
    with pytest.raises(slam_rs.InvalidInputError, match="not a rotation"):
        cloud.transform(np.diag([2.0, 1.0, 1.0, 1.0]))
    with pytest.raises(slam_rs.InvalidInputError, match="last row"):
        cloud.transform(np.ones((4, 4)))


def test_voxel_down_equals_numpy_centroids():
    rng = np.random.default_rng(4)
    pts = rng.uniform(0, 2, (5000, 3)).astype(np.float32)
    voxel = 0.5
    down = slam_rs.PointCloud(pts).voxel_down(voxel)
    keys = np.floor(pts / np.float32(voxel)).astype(np.int64)
    _, inverse = np.unique(keys, axis=0, return_inverse=True)
    inverse = inverse.ravel()
    counts = np.bincount(inverse)
    centroids = np.stack([np.bincount(inverse, weights=pts[:, i]) / counts for i in range(3)], axis=1)
    got = down.points[np.lexsort(down.points.T[::-1])]
    want = centroids[np.lexsort(centroids.T[::-1])]
    assert len(down) == len(counts) == 64
    np.testing.assert_allclose(got, want, atol=1e-5)
    with pytest.raises(slam_rs.InvalidInputError):
        slam_rs.PointCloud(pts).voxel_down(-1.0)


def test_normals_of_a_plane_face_the_viewpoint():
    rng = np.random.default_rng(5)
    pts = np.c_[rng.uniform(-1, 1, (2000, 2)), np.full(2000, 3.0)]
    cloud = slam_rs.PointCloud(pts)
    cloud.estimate_normals(k=10)
    np.testing.assert_allclose(cloud.normals, np.tile([0, 0, -1.0], (2000, 1)), atol=1e-4)
    cloud.estimate_covariances(k=10)
    covs = cloud.covariances
    assert covs.shape == (2000, 3, 3)
    np.testing.assert_allclose(covs[:, 2, 2], 0.0, atol=1e-9)


def test_remove_outliers_drops_the_far_points():
    rng = np.random.default_rng(6)
    pts = np.vstack([rng.uniform(0, 1, (3000, 3)), [[20, 20, 20], [-30, 5, 5]]])
    kept = slam_rs.PointCloud(pts).remove_outliers(k=10, std_ratio=2.0)
    assert kept.points.max() < 1.01 and len(kept) >= 2900
    kept_r = slam_rs.PointCloud(pts).remove_outliers(radius=0.2, min_neighbours=3)
    assert kept_r.points.max() < 1.01 and len(kept_r) >= 2900


def test_ply_round_trip(tmp_path):
    rng = np.random.default_rng(7)
    pts = rng.normal(size=(300, 3)).astype(np.float32)
    colors = rng.integers(0, 256, (300, 3), dtype=np.uint8)
    path = tmp_path / "c.ply"
    slam_rs.PointCloud(pts, colors=colors).write(path)
    back = slam_rs.PointCloud.read(str(path))
    np.testing.assert_array_equal(back.points, pts)
    np.testing.assert_array_equal(back.colors, colors)


def test_file_errors_are_oserrors(tmp_path):
    with pytest.raises(slam_rs.DataFileError) as info:
        slam_rs.PointCloud.read(tmp_path / "missing.ply")
    assert isinstance(info.value, OSError)
    bad = tmp_path / "bad.ply"
    bad.write_text("ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nend_header\n1\n")
    with pytest.raises(slam_rs.DataFileError):
        slam_rs.PointCloud.read(bad)
    with pytest.raises(slam_rs.DataFileError, match="unknown point cloud format"):
        slam_rs.PointCloud(np.zeros((1, 3))).write(tmp_path / "x.unknown")


def test_bunny_reads_with_its_point_count():
    path = require_data("clouds", "bunny", "bun000.ply")
    cloud = slam_rs.PointCloud.read(path)
    assert len(cloud) == 40256
    assert np.isfinite(cloud.points).all()


def test_structured_cloud_helper_is_finite():
    assert np.isfinite(structured_cloud(1000)).all()


def test_from_disparity_matches_the_simulated_depth():
    seq = slam_rs.simulate("frontal", frames=1, width=160, height=120)
    f, rig = seq[0], seq.rig
    cloud = slam_rs.PointCloud.from_disparity(f.disparity, rig, f.left, max_depth=20.0)
    pix = cloud.pixels
    assert len(cloud) == len(pix) > 0.5 * np.isfinite(f.disparity).sum()
    v, u = np.divmod(pix.astype(np.int64), 160)
    z = f.depth.ravel()[pix]
    np.testing.assert_allclose(cloud.points[:, 2], z, rtol=1e-4)
    np.testing.assert_allclose(cloud.points[:, 0], (u - rig.cx) * z / rig.fx, rtol=1e-4, atol=1e-5)
    np.testing.assert_array_equal(cloud.colors, f.left.reshape(-1, 3)[pix])
    half = slam_rs.PointCloud.from_disparity(f.disparity, rig, stride=2, max_depth=20.0)
    assert len(half) == (len(cloud) + 1) // 2 and half.colors is None
    with pytest.raises(slam_rs.InvalidInputError, match="rig"):
        slam_rs.PointCloud.from_disparity(f.disparity[:, :100], rig)


def test_from_depth_hand_computed():
    depth = np.full((4, 5), 2000, dtype=np.uint16)
    depth[0, 0] = 0  # missing
    cloud = slam_rs.PointCloud.from_depth(depth, (100.0, 100.0, 2.0, 1.5), 1000.0)
    assert len(cloud) == 19
    np.testing.assert_allclose(cloud.points[:, 2], 2.0)
    v, u = np.divmod(cloud.pixels.astype(np.int64), 5)
    np.testing.assert_allclose(cloud.points[:, 0], (u - 2.0) * 2.0 / 100.0, atol=1e-6)
    np.testing.assert_allclose(cloud.points[:, 1], (v - 1.5) * 2.0 / 100.0, atol=1e-6)
    mask = np.zeros((4, 5), dtype=bool)
    mask[2, 3] = True
    one = slam_rs.PointCloud.from_depth(depth, (100.0, 100.0, 2.0, 1.5), 1000.0, mask=mask)
    assert one.pixels.tolist() == [13]
    with pytest.raises(slam_rs.InvalidInputError, match="uint16"):
        slam_rs.PointCloud.from_depth(depth.astype(np.float32), (100.0, 100.0, 2.0, 1.5), 1000.0)
    with pytest.raises(slam_rs.InvalidInputError, match="depth_scale"):
        slam_rs.PointCloud.from_depth(depth, (100.0, 100.0, 2.0, 1.5), 0.0)
