"""disparity()/Matcher: bit-equal to the `slam-rs disparity` CLI, accurate against exact truth."""

import numpy as np
import pytest

import slam_rs
from conftest import read_pfm, require_data


@pytest.fixture(scope="module")
def sim_pair(tmp_path_factory):
    """A rendered pair written as PNGs (KITTI layout) and read back, with its exact disparity."""
    folder = tmp_path_factory.mktemp("sim")
    seq = slam_rs.simulate("lateral", frames=2, width=320, height=240)
    seq.write_kitti(folder)
    frame = slam_rs.read_kitti(folder)[0]
    return folder, frame, seq[0]


def assert_same_disparity(ours: np.ndarray, cli_pfm: np.ndarray):
    assert ours.shape == cli_pfm.shape and ours.dtype == np.float32
    valid = np.isfinite(ours)
    np.testing.assert_array_equal(valid, np.isfinite(cli_pfm))  # CLI writes invalid as +inf
    assert (ours[valid].view(np.uint32) == cli_pfm[valid].view(np.uint32)).all(), "not bit-equal"


def test_equals_cli_on_png_pair(sim_pair, cli, tmp_path):
    folder, frame, _ = sim_pair
    left, right = sorted((folder / "image_l").iterdir())[0], sorted((folder / "image_r").iterdir())[0]
    cli("disparity", left, right, "--out", tmp_path / "x.png", "--pfm", tmp_path / "d.pfm")
    assert_same_disparity(slam_rs.disparity(frame.left, frame.right), read_pfm(tmp_path / "d.pfm"))


def test_equals_cli_on_middlebury_rgb(cli, tmp_path):
    folder = require_data("middlebury", "cones")
    pair = slam_rs.read_middlebury(folder)
    assert pair.left.shape == (375, 450, 3)
    cli("disparity", folder / "left.png", folder / "right.png", "--out", tmp_path / "x.png",
        "--pfm", tmp_path / "d.pfm", "--num-disparities", "64", "--window", "7")
    ours = slam_rs.disparity(pair.left, pair.right, num_disparities=64, window_size=7)
    assert_same_disparity(ours, read_pfm(tmp_path / "d.pfm"))
    m = slam_rs.disparity_metrics(ours, pair.disparity_left)
    assert m["bad_2"] < 15 and m["density"] > 50, m


def test_accuracy_against_exact_disparity(sim_pair):
    _, _, truth = sim_pair
    d = slam_rs.disparity(truth.left, truth.right, num_disparities=32)
    m = slam_rs.disparity_metrics(d, truth.disparity)
    assert m["bad_2"] < 3 and m["density"] > 60, m
    # Independent recomputation of bad-2 with numpy.
    both = np.isfinite(d) & np.isfinite(truth.disparity) & (truth.disparity != 0)
    bad2 = 100 * np.mean(np.abs(d[both] - truth.disparity[both]) > 2)
    assert m["bad_2"] == pytest.approx(bad2, abs=1e-9)


def test_intensity_subpixel_equals_cli_and_scatters_less(sim_pair, cli, tmp_path):
    folder, frame, truth = sim_pair
    left, right = sorted((folder / "image_l").iterdir())[0], sorted((folder / "image_r").iterdir())[0]
    cli("disparity", left, right, "--out", tmp_path / "x.png", "--pfm", tmp_path / "d.pfm", "--subpixel", "intensity")
    refitted = slam_rs.disparity(frame.left, frame.right, subpixel="intensity")
    assert_same_disparity(refitted, read_pfm(tmp_path / "d.pfm"))
    assert slam_rs.Matcher(subpixel="intensity").params["subpixel"] == "intensity"
    # Against the exact disparities: the same pixels, less scatter.
    base = slam_rs.disparity(truth.left, truth.right, num_disparities=32)
    fine = slam_rs.disparity(truth.left, truth.right, num_disparities=32, subpixel="intensity")
    np.testing.assert_array_equal(np.isfinite(base), np.isfinite(fine))
    def rms(d):
        e = d - truth.disparity
        e = e[np.isfinite(e) & (np.abs(e) < 0.5)]
        return float(np.sqrt(np.mean(e ** 2)))
    assert rms(fine) < rms(base), (rms(base), rms(fine))
    with pytest.raises(ValueError, match="intensity"):
        slam_rs.disparity(truth.left, truth.right, subpixel="sinc")


def test_matcher_reuse_and_layouts_agree(sim_pair):
    _, frame, truth = sim_pair
    matcher = slam_rs.Matcher(num_disparities=32)
    first = matcher.compute(truth.left, truth.right)
    np.testing.assert_array_equal(matcher.compute(truth.left, truth.right), first)
    # Fortran-ordered and strided inputs give the same bytes as C-contiguous ones.
    gl, gr = frame.left, frame.right
    a = matcher.compute(gl, gr)
    np.testing.assert_array_equal(matcher.compute(np.asfortranarray(gl), np.asfortranarray(gr)), a)
    wide_l, wide_r = np.repeat(gl, 2, axis=1), np.repeat(gr, 2, axis=1)
    np.testing.assert_array_equal(matcher.compute(wide_l[:, ::2], wide_r[:, ::2]), a)
    assert matcher.params["num_disparities"] == 32 and matcher.max_disparity == 31
    assert matcher.simd in {"Avx512", "Avx2", "Sse2", "Neon", "Scalar"}


def test_output_step_computes_only_its_grid(sim_pair):
    _, _, truth = sim_pair
    plain = dict(num_disparities=32, lr_check_px=None, speckle=None)
    full = slam_rs.disparity(truth.left, truth.right, **plain)
    strided = slam_rs.disparity(truth.left, truth.right, output_step=2, **plain)
    # Without the left-right check and speckle filter each grid pixel is decided by its own window.
    np.testing.assert_array_equal(strided[::2, ::2], full[::2, ::2])
    off_grid = np.ones(strided.shape, bool)
    off_grid[::2, ::2] = False
    assert np.isnan(strided[off_grid]).all()
    assert slam_rs.Matcher(output_step=3).params["output_step"] == 3
    with pytest.raises(slam_rs.InvalidInputError, match="output_step"):
        slam_rs.Matcher(output_step=0)


def test_colorize():
    d = np.array([[0.0, np.nan, 64.0]], dtype=np.float32)
    img = slam_rs.colorize_disparity(d, 64.0)
    assert img.shape == (1, 3, 3) and img.dtype == np.uint8
    np.testing.assert_array_equal(img[0], [[0, 0, 128], [0, 0, 0], [128, 0, 0]])


def test_bad_inputs_raise():
    g = np.zeros((40, 60), dtype=np.uint8)
    with pytest.raises(slam_rs.InvalidInputError, match="equal sizes"):
        slam_rs.disparity(g, np.zeros((40, 61), dtype=np.uint8))
    with pytest.raises(slam_rs.InvalidInputError, match="uint8"):
        slam_rs.disparity(g.astype(np.float32), g.astype(np.float32))
    with pytest.raises(slam_rs.InvalidInputError, match=r"\(H, W\)"):
        slam_rs.disparity(np.zeros((4, 4, 4), dtype=np.uint8), np.zeros((4, 4, 4), dtype=np.uint8))
    with pytest.raises(slam_rs.InvalidInputError, match="window_size"):
        slam_rs.disparity(g, g, window_size=8)
    with pytest.raises(slam_rs.InvalidInputError, match="prefilter"):
        slam_rs.Matcher(prefilter="laplace")
    with pytest.raises(slam_rs.InvalidInputError, match="leaves no column"):
        slam_rs.disparity(g, g, num_disparities=64)
    with pytest.raises(slam_rs.InvalidInputError, match="non-empty"):
        slam_rs.disparity(np.zeros((0, 5), dtype=np.uint8), np.zeros((0, 5), dtype=np.uint8))
    with pytest.raises(slam_rs.InvalidInputError, match="prefilter_cap"):
        slam_rs.disparity(g, g, prefilter_cap=300)
    with pytest.raises(slam_rs.InvalidInputError, match="lr_check_px"):
        slam_rs.disparity(g, g, lr_check_px=float("nan"))
