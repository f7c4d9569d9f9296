"""register(): known transforms recovered, equality with the `slam-rs register` CLI, errors."""

import numpy as np
import pytest

import slam_rs
from conftest import require_data, rigid, structured_cloud, write_ascii_ply


def pose_error(a: np.ndarray, b: np.ndarray):
    d = np.linalg.inv(a) @ b
    angle = np.degrees(np.arccos(np.clip((np.trace(d[:3, :3]) - 1) / 2, -1, 1)))
    return np.linalg.norm(d[:3, 3]), angle


def moved_scene(seed: int):
    """Target scene, source = 30k of its points seen from a moved sensor, and T_target_source."""
    target = structured_cloud(40000, seed=seed).astype(np.float32)
    t_true = rigid([0.2, 1.0, 0.1], np.radians(4.0), [0.15, -0.05, 0.2])
    inv = np.linalg.inv(t_true)
    source = (target.astype(np.float64) @ inv[:3, :3].T + inv[:3, 3]).astype(np.float32)
    rng = np.random.default_rng(seed + 1)
    return source[rng.permutation(len(source))[:30000]], target, t_true


@pytest.fixture(scope="module")
def scene_pair(tmp_path_factory):
    """The scene of seed 11 (see `moved_scene`), also written as PLY files."""
    source, target, t_true = moved_scene(11)
    folder = tmp_path_factory.mktemp("pair")
    write_ascii_ply(folder / "source.ply", source)
    write_ascii_ply(folder / "target.ply", target)
    return source, target, t_true, folder


@pytest.mark.parametrize("method", ["gicp", "plane", "point", "svd"])
def test_recovers_known_transform(scene_pair, method):
    source, target, t_true, _ = scene_pair
    reg = slam_rs.register(source, target, method=method, voxel=0.1, max_correspondence=0.5)
    dt, dr = pose_error(reg.transform, t_true)
    # Point-to-point pairs voxel centroids that do not coincide between the two samplings: a
    # few-millimetre bias; the plane-based metrics slide along surfaces and recover it tighter.
    max_dt, max_dr = (0.005, 0.05) if method in ("gicp", "plane") else (0.03, 0.5)
    assert dt < max_dt and dr < max_dr, (method, dt, dr)
    assert reg.converged and not reg.degenerate and reg.fitness > 0.5
    assert reg.transform.shape == (4, 4) and reg.transform.dtype == np.float64
    assert reg.information.shape == (6, 6)
    np.testing.assert_allclose(reg.information, reg.information.T, rtol=1e-9, atol=1e-9)
    assert reg.iterations >= 1 and reg.rmse > 0


@pytest.mark.parametrize("method", ["gicp", "plane", "svd"])
def test_equals_cli(scene_pair, cli, method):
    source, target, _, folder = scene_pair
    out = cli.json("register", folder / "source.ply", folder / "target.ply", "--method", method, "--voxel", "0.25")
    reg = slam_rs.register(
        slam_rs.PointCloud.read(folder / "source.ply"), slam_rs.PointCloud.read(folder / "target.ply"),
        method=method, voxel=0.25,
    )
    np.testing.assert_allclose(reg.transform, np.array(out["T_target_source"]), rtol=0, atol=1e-9)
    assert reg.iterations == out["iterations"] and reg.converged == out["converged"]
    assert reg.fitness == pytest.approx(out["fitness"], abs=1e-12)
    # Arrays straight from numpy give the same answer (the PLY holds exact float32 values).
    reg_arrays = slam_rs.register(source, target, method=method, voxel=0.25)
    np.testing.assert_allclose(reg_arrays.transform, reg.transform, rtol=0, atol=1e-9)


def test_init_equals_cli(scene_pair, cli):
    source, target, t_true, folder = scene_pair
    init = rigid([0.0, 1.0, 0.0], np.radians(3.0), t_true[:3, 3] * 0.8)
    init_file = folder / "init.txt"
    init_file.write_text("\n".join(" ".join(f"{v:.17g}" for v in row) for row in init) + "\n")
    out = cli.json("register", folder / "source.ply", folder / "target.ply", "--method", "plane", "--voxel", "0.2",
                   "--init", init_file)
    reg = slam_rs.register(source, target, init=init, method="plane", voxel=0.2)
    np.testing.assert_allclose(reg.transform, np.array(out["T_target_source"]), rtol=0, atol=1e-9)


def test_bunny_equals_cli_and_ground_truth(cli):
    folder = require_data("clouds", "bunny")
    src, tgt = folder / "bun045.ply", folder / "bun000.ply"
    out = cli.json("register", src, tgt, "--method", "gicp", "--voxel", "0.005")
    reg = slam_rs.register(slam_rs.PointCloud.read(src), slam_rs.PointCloud.read(tgt), method="gicp", voxel=0.005)
    np.testing.assert_allclose(reg.transform, np.array(out["T_target_source"]), rtol=0, atol=1e-9)
    # A voxel suited to the bunny's size recovers the dataset's alignment (README: p000 = R(q)^T p045 + t).
    q = np.array([0.00548449, -0.294635, -0.0038555, 0.955586])
    x, y, z, w = q / np.linalg.norm(q)
    r = np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])
    truth = np.eye(4)
    truth[:3, :3] = r.T
    truth[:3, 3] = [-0.0520211, -0.000383981, -0.0109223]
    near = truth.copy()
    near[:3, 3] += 0.005  # start 8.7 mm off
    fine = slam_rs.register(slam_rs.PointCloud.read(src), slam_rs.PointCloud.read(tgt), init=near,
                            method="gicp", voxel=0.002, max_correspondence=0.01)
    dt, dr = pose_error(fine.transform, truth)
    assert dt < 0.002 and dr < 0.5, (dt, dr)


def test_hsi_needs_colours_and_works_with_them():
    rng = np.random.default_rng(13)
    pts = structured_cloud(8000, seed=13)
    colors = rng.integers(0, 256, (len(pts), 3), dtype=np.uint8)
    with pytest.raises(slam_rs.InvalidInputError, match="colours"):
        slam_rs.register(pts, pts, method="svd", hsi=True)
    cloud = slam_rs.PointCloud(pts, colors=colors)
    reg = slam_rs.register(cloud, cloud, method="svd", hsi=True, voxel=0.1)
    np.testing.assert_allclose(reg.transform, np.eye(4), atol=1e-6)


def painted_plane(n, seed, transform):
    """n random points of the plane z = 0 moved by transform, grey with a smooth pattern."""
    rng = np.random.default_rng(seed)
    xy = rng.uniform(-1.0, 1.0, (n, 2))
    paint = 0.5 + 0.2 * np.sin(2 * np.pi * xy[:, 0] / 0.5) * np.cos(2 * np.pi * xy[:, 1] / 0.4)
    grey = np.clip(np.round(paint * 255), 0, 255).astype(np.uint8)
    pts = np.c_[xy, np.zeros(n)] @ transform[:3, :3].T + transform[:3, 3]
    return slam_rs.PointCloud(pts.astype(np.float32), colors=np.repeat(grey[:, None], 3, axis=1))


def test_photometric_term_finds_a_slide_along_a_painted_plane(cli, tmp_path):
    # A flat wall slid 5 cm in its own plane: invisible to the geometry, not to the intensities.
    truth = np.eye(4)
    truth[:3, 3] = [0.04, -0.03, 0.0]
    target = painted_plane(20000, 1, np.eye(4))
    source = painted_plane(20000, 2, np.linalg.inv(truth))
    kw = dict(method="gicp", voxel=0.03, max_correspondence=0.5)
    geometric = slam_rs.register(source, target, **kw)
    photometric = slam_rs.register(source, target, photometric=100.0, **kw)
    assert pose_error(geometric.transform, truth)[0] > 0.01
    dt, dr = pose_error(photometric.transform, truth)
    assert dt < 0.002 and dr < 0.05, (dt, dr)
    with pytest.raises(slam_rs.InvalidInputError, match="colours"):
        slam_rs.register(source.points, target, photometric=100.0)
    # The CLI gives the same transform from the same clouds written to PLY.
    source.write(tmp_path / "source.ply")
    target.write(tmp_path / "target.ply")
    out = cli.json("register", tmp_path / "source.ply", tmp_path / "target.ply", "--voxel", "0.03",
                   "--max-correspondence", "0.5", "--photometric", "100")
    np.testing.assert_allclose(np.array(out["T_target_source"]), photometric.transform, rtol=0, atol=1e-9)


@pytest.mark.parametrize("method", ["point", "svd"])
def test_anderson_acceleration_same_optimum_fewer_iterations(method):
    # Point-to-point has many fixed points along its valley, millimetres apart here: the
    # accelerated run may end at another one, but not a worse one. The extrapolation is a
    # heuristic, so its iterations are judged over twelve scenes: fewer in total and in most
    # of them (when measured: 437 -> 340 and 434 -> 380 in total; fewer in 11 and 10 of the
    # 12, more in one).
    kw = dict(method=method, voxel=0.1, max_correspondence=0.5, max_iterations=300)
    seeds = range(11, 23)
    plain_total = fast_total = sooner = 0
    for seed in seeds:
        source, target, t_true = moved_scene(seed)
        plain = slam_rs.register(source, target, anderson=0, **kw)
        fast = slam_rs.register(source, target, **kw)
        assert plain.converged and fast.converged, seed
        (dt_p, dr_p), (dt_f, dr_f) = pose_error(plain.transform, t_true), pose_error(fast.transform, t_true)
        assert dt_f <= dt_p * 1.05 and dr_f <= dr_p * 1.05, (seed, dt_p, dr_p, dt_f, dr_f)
        plain_total += plain.iterations
        fast_total += fast.iterations
        sooner += fast.iterations < plain.iterations
    assert fast_total < plain_total and sooner > len(seeds) // 2, (plain_total, fast_total, sooner)
    with pytest.raises(slam_rs.InvalidInputError, match="anderson"):
        slam_rs.register(source, target, anderson=9, **kw)


def test_bad_inputs_raise():
    pts = structured_cloud(2000)
    with pytest.raises(slam_rs.InvalidInputError, match="method"):
        slam_rs.register(pts, pts, method="ndt")
    with pytest.raises(slam_rs.InvalidInputError, match="init"):
        slam_rs.register(pts, pts, init=np.eye(3))
    with pytest.raises(slam_rs.InvalidInputError, match="not a rotation"):
        slam_rs.register(pts, pts, init=np.diag([1.0, 1.0, -1.0, 1.0]))
    with pytest.raises(slam_rs.InvalidInputError, match="not finite"):
        slam_rs.register(np.full((10, 3), np.nan), pts)
    with pytest.raises(slam_rs.InvalidInputError):
        slam_rs.register(np.zeros((0, 3)), pts)
    with pytest.raises(slam_rs.InvalidInputError):
        slam_rs.register(pts, pts, kernel="nope")
