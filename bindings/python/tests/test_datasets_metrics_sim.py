"""Dataset readers, trajectory/disparity metrics and the simulator, against independent truth."""

import numpy as np
import pytest

import slam_rs
from conftest import require_data, rigid


def test_read_kitti_clip():
    seq = slam_rs.read_kitti(require_data("kitti", "straight_51"))
    assert len(seq) == 51
    assert seq.poses.shape == (51, 4, 4)
    np.testing.assert_allclose(seq.poses[:, 3], np.tile([0, 0, 0, 1.0], (51, 1)))
    assert seq.rig.baseline_m == pytest.approx(0.537, abs=1e-3) and seq.rig.fx == pytest.approx(707.09, abs=0.01)
    last = seq[-1]
    assert last.index == 50 and last.left.shape == (370, 1226) and last.left.dtype == np.uint8
    np.testing.assert_array_equal(last.pose, seq.poses[50])
    # ~1 m per frame, ~50 m in all (data README).
    steps = np.linalg.norm(np.diff(seq.poses[:, :3, 3], axis=0), axis=1)
    assert 40 < steps.sum() < 60
    assert sum(1 for _ in seq) == 51
    with pytest.raises(IndexError):
        seq[51]


def test_read_middlebury_tsukuba():
    pair = slam_rs.read_middlebury(require_data("middlebury", "tsukuba"))
    assert pair.left.shape == (288, 384, 3) and pair.disparity_left.shape == (288, 384)
    gt = pair.disparity_left[np.isfinite(pair.disparity_left)]
    assert 4 <= gt.min() and gt.max() <= 16 and pair.max_disparity == gt.max()
    d = slam_rs.disparity(pair.left, pair.right, num_disparities=16, window_size=9)
    assert slam_rs.disparity_metrics(d, pair.disparity_left)["bad_2"] < 10


def test_missing_dataset_is_a_data_file_error(tmp_path):
    with pytest.raises(slam_rs.DataFileError) as info:
        slam_rs.read_kitti(tmp_path / "nowhere")
    assert isinstance(info.value, OSError)
    with pytest.raises(slam_rs.DataFileError):
        slam_rs.read_middlebury(tmp_path)


def test_trajectory_files_round_trip(tmp_path):
    poses = np.stack([rigid([0, 1, 0], 0.1 * i, [i, 0, 0.5 * i]) for i in range(5)])
    for fmt in ["tum", "kitti"]:
        path = tmp_path / f"t_{fmt}.txt"
        slam_rs.write_trajectory(path, poses, timestamps=[0.0, 0.1, 0.2, 0.3, 0.4], format=fmt)
        ts, back = slam_rs.read_trajectory(path)
        np.testing.assert_allclose(back, poses, atol=1e-6)
    np.testing.assert_allclose(ts, np.arange(5.0))  # KITTI files carry no time stamps


def test_evaluate_trajectory_hand_computed():
    gt = np.stack([rigid([0, 0, 1], 0.0, [i, 0, 0]) for i in range(10)])
    est = gt.copy()
    est[:, :3, 3] += [0.0, 0.3, 0.4]  # constant 0.5 m offset
    m = slam_rs.evaluate_trajectory(est, gt, alignment="none")
    assert m["ate"]["translation_m"]["rmse"] == pytest.approx(0.5, abs=1e-12)
    assert m["rpe_per_frames"]["translation"]["max"] == pytest.approx(0.0, abs=1e-12)
    assert m["path_length_gt_m"] == pytest.approx(9.0)
    aligned = slam_rs.evaluate_trajectory(est, gt)  # se3 removes the offset
    assert aligned["ate"]["translation_m"]["rmse"] == pytest.approx(0.0, abs=1e-9)
    scaled = est.copy()
    scaled[:, :3, 3] *= 2.0
    assert slam_rs.evaluate_trajectory(scaled, gt, "sim3")["ate"]["translation_m"]["rmse"] < 1e-9
    with pytest.raises(slam_rs.InvalidInputError, match="length mismatch"):
        slam_rs.evaluate_trajectory(est[:5], gt)
    with pytest.raises(slam_rs.InvalidInputError, match="alignment"):
        slam_rs.evaluate_trajectory(est, gt, alignment="affine")
    bad = est.copy()
    bad[3, 0, 3] = np.nan
    with pytest.raises(slam_rs.InvalidInputError, match=r"estimate\[3\]"):
        slam_rs.evaluate_trajectory(bad, gt)


def test_disparity_metrics_hand_computed():
    gt = np.array([[10.0, 10.0, 10.0, 0.0]], dtype=np.float32)  # 0 = unknown
    est = np.array([[10.2, 13.0, np.nan, 5.0]], dtype=np.float32)
    m = slam_rs.disparity_metrics(est, gt)
    assert m["evaluated_px"] == 3
    assert m["bad_2"] == pytest.approx(50.0) and m["bad_2_all"] == pytest.approx(200 / 3)
    assert m["density"] == pytest.approx(200 / 3)
    assert m["avg_abs_error_px"] == pytest.approx((0.2 + 3.0) / 2, abs=1e-6)
    mask = np.array([[False, True, False, False]])
    assert slam_rs.disparity_metrics(est, gt, occlusion_mask=mask)["bad_2"] == 0.0
    with pytest.raises(slam_rs.InvalidInputError, match="ground_truth is"):
        slam_rs.disparity_metrics(est, gt[:, :3])


def test_simulate_ground_truth_is_consistent():
    seq = slam_rs.simulate("lateral", frames=4, width=160, height=120, occlusion_mask=True)
    assert len(seq) == 4 and seq.poses.shape == (4, 4, 4) and seq.name == "lateral"
    rig = seq.rig
    assert rig.fx == pytest.approx(500 * 160 / 640) and rig.width == 160
    np.testing.assert_allclose(seq.poses[0], np.eye(4), atol=1e-12)
    f = seq[2]
    assert f.left.shape == (120, 160, 3) and f.disparity.shape == (120, 160) and f.occluded.dtype == bool
    np.testing.assert_array_equal(f.pose, seq.poses[2])
    ok = np.isfinite(f.depth)
    np.testing.assert_allclose(f.depth[ok] * f.disparity[ok], rig.fx * rig.baseline_m, rtol=1e-4)
    np.testing.assert_array_equal(seq[2].left, f.left)  # deterministic
    # lateral: 2 m to the camera's right over the full path.
    full = slam_rs.simulate("lateral", frames=5, width=64, height=48)
    np.testing.assert_allclose(full.poses[-1][:3, 3], [2.0, 0.0, 0.0], atol=1e-9)
    assert full.path_length_m == pytest.approx(2.0)
    assert len(list(full)) == 5
    with pytest.raises(slam_rs.InvalidInputError, match="valid presets"):
        slam_rs.simulate("moon")
    with pytest.raises(slam_rs.InvalidInputError):
        slam_rs.simulate("lateral", width=0)


def test_rig_class():
    rig = slam_rs.StereoRig(500.0, 500.0, 319.5, 239.5, 0.12, 640, 480)
    np.testing.assert_allclose(rig.K, [[500, 0, 319.5], [0, 500, 239.5], [0, 0, 1]])
    assert rig.depth_from_disparity(10.0) == pytest.approx(6.0)
    with pytest.raises(slam_rs.InvalidInputError):
        slam_rs.StereoRig(-1.0, 500.0, 319.5, 239.5, 0.12, 640, 480)
