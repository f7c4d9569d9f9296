"""Slam (frame by frame) and run (a whole sequence) against the simulator's exact poses."""

import json

import numpy as np
import pytest

import slam_rs
from conftest import require_data


@pytest.fixture(scope="module")
def lateral():
    return slam_rs.simulate("lateral", frames=8, width=320, height=240)


def test_slam_frame_by_frame_tracks_ground_truth(lateral):
    slam = slam_rs.Slam(lateral.rig)
    for i, f in enumerate(lateral):
        report = slam.process(f.left, f.right, timestamp=f.timestamp)
        assert report["index"] == i and report["pose"].shape == (4, 4)
    traj = slam.trajectory
    assert traj.shape == (8, 4, 4)
    m = slam_rs.evaluate_trajectory(traj, lateral.poses)
    assert m["ate"]["translation_m"]["rmse"] < 0.05, m["ate"]
    end_error = np.linalg.norm(traj[-1][:3, 3] - lateral.poses[-1][:3, 3])
    assert end_error < 0.1
    cloud = slam.map()
    assert len(cloud) > 1000 and cloud.colors is not None
    assert slam.last_disparity.shape == (240, 320)
    with pytest.raises(slam_rs.InvalidInputError, match="rig is"):
        slam.process(np.zeros((10, 10), np.uint8), np.zeros((10, 10), np.uint8))


def test_motion_prior_replaces_constant_velocity_across_a_gap():
    # Frames 0-5, then 30-35 of the lateral run (a 0.64 m jump): constant velocity predicts
    # one 2.7 cm step; the true motion as the prior carries the odometry across.
    seq = slam_rs.simulate("lateral", width=320, height=240)
    frames = list(range(6)) + list(range(30, 36))
    errors = {}
    for use_prior in (False, True):
        slam = slam_rs.Slam(seq.rig, loop_closure=False)
        previous = None
        for i in frames:
            f = seq[i]
            prior = np.linalg.inv(seq.poses[previous]) @ seq.poses[i] if use_prior and previous is not None else None
            report = slam.process(f.left, f.right, timestamp=f.timestamp, prior=prior)
            assert report["flags"]["motion_prior"] == (prior is not None)
            previous = i
        truth = np.linalg.inv(seq.poses[frames[0]]) @ seq.poses[frames[-1]]
        errors[use_prior] = np.linalg.norm(slam.trajectory[-1][:3, 3] - truth[:3, 3])
    assert errors[True] < 0.03 and errors[False] > 0.15, errors
    slam = slam_rs.Slam(seq.rig)
    with pytest.raises(slam_rs.InvalidInputError):
        slam.process(seq[0].left, seq[0].right, prior=np.full((4, 4), np.nan))


def test_process_takes_a_disparity_computed_elsewhere(lateral):
    # The renderer's exact disparities in place of the matcher's: geometry only, the poses are
    # then within a millimetre of the truth, several times nearer than with matching.
    errors = {}
    for given in (False, True):
        slam = slam_rs.Slam(lateral.rig, loop_closure=False, photometric=0.0)
        for f in lateral:
            slam.process(f.left, f.right, timestamp=f.timestamp, disparity=f.disparity if given else None)
        errors[given] = slam_rs.evaluate_trajectory(slam.trajectory, lateral.poses)["ate"]["translation_m"]["rmse"]
    assert errors[True] < 0.001 and errors[False] > 3 * errors[True], errors
    slam = slam_rs.Slam(lateral.rig)
    with pytest.raises(slam_rs.InvalidInputError, match="disparity"):
        slam.process(lateral[0].left, lateral[0].right, disparity=np.ones((24, 32), np.float32))


def test_run_takes_a_disparity_folder(lateral, tmp_path):
    lateral.write_kitti(tmp_path / "seq")
    disparities = tmp_path / "seq" / "disp_l"
    (disparities / "000005.pfm").unlink()
    result = slam_rs.run(tmp_path / "seq", disparity_dir=disparities, loop_closure=False, photometric=0.0)
    assert len(result["per_frame"]) == 7 and len(result["skipped_frames"]) == 1
    assert "000005.pfm" in result["skipped_frames"][0]
    assert result["metrics"]["ate"]["translation_m"]["rmse"] < 0.001, result["metrics"]["ate"]
    # The missing frame as a 16-bit PNG (KITTI convention) fills the gap: 1/256 px steps.
    exact = lateral[5].disparity
    slam_rs.write_disparity(disparities / "000005.png", exact)
    back = slam_rs.read_disparity(disparities / "000005.png")
    valid = np.isfinite(exact) & (exact > 0)
    assert back.shape == exact.shape and back.dtype == np.float32
    np.testing.assert_array_equal(np.isfinite(back), valid)
    assert np.abs(back[valid] - exact[valid]).max() <= 0.5 / 256 + 1e-6
    result = slam_rs.run(tmp_path / "seq", disparity_dir=disparities, loop_closure=False, photometric=0.0)
    assert len(result["per_frame"]) == 8 and not result["skipped_frames"]
    assert result["metrics"]["ate"]["translation_m"]["rmse"] < 0.001, result["metrics"]["ate"]
    # PFM round trip is exact; other extensions are refused.
    slam_rs.write_disparity(tmp_path / "d.pfm", exact)
    np.testing.assert_array_equal(slam_rs.read_disparity(tmp_path / "d.pfm")[valid], exact[valid])
    with pytest.raises(slam_rs.InvalidInputError):
        slam_rs.write_disparity(tmp_path / "d.txt", exact)
    with pytest.raises(slam_rs.DataFileError):
        slam_rs.read_disparity(tmp_path / "missing.png")


def test_run_takes_an_odometry_file(lateral, tmp_path):
    odometry = tmp_path / "odometry.txt"
    # TUM: matched by the frames' time stamps.
    slam_rs.write_trajectory(odometry, lateral.poses, timestamps=[f.timestamp for f in lateral])
    result = slam_rs.run(lateral, odometry=odometry, loop_closure=False)
    assert [f["flags"]["motion_prior"] for f in result["per_frame"]] == [False] + [True] * 7
    assert result["metrics"]["ate"]["translation_m"]["rmse"] < 0.05
    with pytest.raises(slam_rs.DataFileError):
        slam_rs.run(lateral, odometry=tmp_path / "missing.txt")


def test_keyframe_overlap_keyword(lateral):
    # No frame overlaps the local map by 100 %: with that threshold every frame is a keyframe.
    slam = slam_rs.Slam(lateral.rig, loop_closure=False, keyframe_overlap=1.0)
    for f in lateral:
        slam.process(f.left, f.right, timestamp=f.timestamp)
    assert slam.keyframes == len(lateral)
    result = slam_rs.run(lateral, loop_closure=False)
    assert sum(f["flags"]["keyframe"] for f in result["per_frame"]) < len(lateral)
    with pytest.raises(slam_rs.InvalidInputError, match="keyframe_min_overlap"):
        slam_rs.Slam(lateral.rig, keyframe_overlap=1.5)


def test_photometric_keywords(lateral):
    # The photometric term is on by default; off, the same frames track by geometry alone and
    # end elsewhere (both near the truth); a negative weight is refused.
    ends = {}
    for weight in (100.0, 0.0):
        result = slam_rs.run(lateral, loop_closure=False, photometric=weight)
        assert result["metrics"]["ate"]["translation_m"]["rmse"] < 0.05
        assert result["settings"]["photometric"] == weight and result["settings"]["loop_closure"] is False
        ends[weight] = result["trajectory"][-1]
    default = slam_rs.run(lateral, loop_closure=False)["trajectory"][-1]
    np.testing.assert_array_equal(default, ends[100.0])
    assert np.abs(ends[100.0] - ends[0.0]).max() > 1e-6
    with pytest.raises(slam_rs.InvalidInputError, match="photometric_weight"):
        slam_rs.Slam(lateral.rig, photometric=-1.0)
    with pytest.raises(slam_rs.InvalidInputError, match="photometric_huber"):
        slam_rs.run(lateral, photometric_huber=float("nan"))


def test_huber_spread_keyword(lateral):
    # The kernel follows each iteration's pair distances by default (0.6 x their RMS); 0 goes
    # back to the fixed scale of `huber` in voxels. Both track the preset, and end apart.
    ends = {}
    for spread in (0.6, 0.0):
        result = slam_rs.run(lateral, loop_closure=False, huber_spread=spread)
        assert result["metrics"]["ate"]["translation_m"]["rmse"] < 0.05
        assert result["settings"]["kernel_spread"] == spread
        ends[spread] = result["trajectory"][-1]
    np.testing.assert_array_equal(slam_rs.run(lateral, loop_closure=False)["trajectory"][-1], ends[0.6])
    assert np.abs(ends[0.6] - ends[0.0]).max() > 1e-6
    with pytest.raises(slam_rs.InvalidInputError, match="kernel_spread"):
        slam_rs.Slam(lateral.rig, huber_spread=-1.0)


def test_prediction_weight_keywords(lateral):
    # The position weighed in by default, the orientation not; each changes where the same
    # frames end (all near the truth).
    default = slam_rs.run(lateral, loop_closure=False)
    off = slam_rs.run(lateral, loop_closure=False, prediction_translation_weight=0.0)
    turns = slam_rs.run(lateral, loop_closure=False, prediction_rotation_weight=0.07)
    recorded = default["settings"]
    assert recorded["prediction_translation_weight"] == 0.1 and recorded["prediction_rotation_weight"] == 0.0
    assert off["settings"]["prediction_translation_weight"] == 0.0
    assert turns["settings"]["prediction_rotation_weight"] == 0.07
    for result in (default, off, turns):
        assert result["metrics"]["ate"]["translation_m"]["rmse"] < 0.05
    assert np.abs(default["trajectory"][-1] - off["trajectory"][-1]).max() > 1e-6
    assert np.abs(default["trajectory"][-1] - turns["trajectory"][-1]).max() > 1e-6
    for name in ("prediction_translation_weight", "prediction_rotation_weight"):
        with pytest.raises(slam_rs.InvalidInputError, match=name):
            slam_rs.run(lateral, **{name: float("nan")})


def test_subpixel_keyword(lateral):
    # The odometry's matcher places disparities by the intensity refit by default (as
    # `slam-rs run`); the prefiltered equiangular fit gives other depths and another path.
    default = slam_rs.run(lateral, loop_closure=False)
    equiangular = slam_rs.run(lateral, loop_closure=False, subpixel="equiangular")
    assert default["settings"]["subpixel"] == "intensity"
    assert equiangular["settings"]["subpixel"] == "equiangular"
    assert equiangular["metrics"]["ate"]["translation_m"]["rmse"] < 0.05
    assert np.abs(default["trajectory"][-1] - equiangular["trajectory"][-1]).max() > 1e-6
    slam = slam_rs.Slam(lateral.rig, subpixel="parabola")
    f = next(iter(lateral))
    assert slam.process(f.left, f.right)["index"] == 0
    with pytest.raises(slam_rs.InvalidInputError, match="subpixel"):
        slam_rs.run(lateral, subpixel="cubic")


def test_run_writes_outputs_and_evaluates(lateral, tmp_path):
    result = slam_rs.run(lateral, out=tmp_path, loop_closure=False)
    assert result["frames"] == 8 and result["trajectory"].shape == (8, 4, 4)
    assert result["metrics"]["ate"]["translation_m"]["rmse"] < 0.05
    for name in ["trajectory.txt", "trajectory_kitti.txt", "map.ply", "report.json"]:
        assert (tmp_path / name).is_file(), name
    ts, poses = slam_rs.read_trajectory(tmp_path / "trajectory.txt")
    np.testing.assert_allclose(poses, result["trajectory"], atol=1e-6)
    report = json.loads((tmp_path / "report.json").read_text())
    assert len(report["per_frame"]) == 8
    assert len(slam_rs.PointCloud.read(tmp_path / "map.ply")) == len(result["map"])


def test_run_on_the_kitti_bag_moves_forward_like_the_ground_truth():
    bag = require_data("mcap", "kitti_straight_5_stereo.mcap")
    result = slam_rs.run(str(bag), max_frames=3, loop_closure=False)
    assert result["frames"] == 3
    gt = slam_rs.read_trajectory(require_data("kitti", "straight_51", "poses.txt"))[1][:3]
    travelled_gt = np.linalg.norm(gt[2][:3, 3] - gt[0][:3, 3])
    travelled = np.linalg.norm(result["trajectory"][2][:3, 3])
    assert abs(travelled - travelled_gt) < 0.3 * travelled_gt, (travelled, travelled_gt)


def test_run_rejects_unknown_input(tmp_path):
    with pytest.raises(slam_rs.DataFileError):
        slam_rs.run(str(tmp_path / "nothing"))
    with pytest.raises(slam_rs.InvalidInputError):
        slam_rs.run(42)


def test_refinement_keywords_reach_the_pipeline(lateral):
    # A positive disparity offset shortens every depth, and with it every lateral motion; the
    # soft depth limit and a plain kernel still track the preset. Measured: 1 px takes the 2 m
    # travelled from 1.994 to 1.944 m (0.975; with geometry only, photometric=0, from 2.031 to
    # 1.853 m, 0.912).
    def travelled(result):
        t = result["trajectory"][:, :3, 3]
        return np.linalg.norm(np.diff(t, axis=0), axis=1).sum()

    base = slam_rs.run(lateral, loop_closure=False)
    shifted = slam_rs.run(lateral, loop_closure=False, disparity_offset=1.0)
    assert travelled(shifted) < 0.985 * travelled(base), (travelled(shifted), travelled(base))
    soft = slam_rs.run(lateral, loop_closure=False, depth_taper=0.25, huber=0.0)
    assert soft["metrics"]["ate"]["translation_m"]["rmse"] < 0.05
    slam = slam_rs.Slam(lateral.rig, depth_taper=0.25, disparity_offset=0.1)
    f = next(iter(lateral))
    assert slam.process(f.left, f.right)["index"] == 0
    for bad in [dict(huber=-1.0), dict(disparity_offset=float("nan")), dict(depth_taper=1.5)]:
        with pytest.raises(slam_rs.InvalidInputError):
            slam_rs.Slam(lateral.rig, **bad)
