"""Python call overhead of slam_rs: one 60k-point registration through slam_rs, small_gicp and
Open3D from Python in one process, against the Rust time of the same job (the CLI's
`register --json` `total_ms`: preparation + registration, file reading excluded).

Run from the repository root (after `bindings/python/run-tests.sh` or `maturin develop --release`):

    python benches/python_overhead.py [--repeats 5] [--points 60000] [--voxel 0.1]

small_gicp and open3d are installed with pip when missing (skipped if that fails). Prints a
table of median wall times, the ratio to the Rust time and the error against the known
transform. slam_rs and the CLI run the same settings, so their ratio is the Python overhead.
"""

import argparse
import importlib
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import slam_rs

ROOT = Path(__file__).resolve().parents[1]


def scene(n: int, seed: int) -> np.ndarray:
    """Floor, two walls and a box with millimetre noise, (n, 3) float32 metres."""
    rng = np.random.default_rng(seed)
    k = n // 4
    floor = np.c_[rng.uniform(-3, 3, k), np.full(k, 1.0), rng.uniform(1, 7, k)]
    wall = np.c_[rng.uniform(-3, 3, k), rng.uniform(-1.5, 1.0, k), np.full(k, 7.0)]
    side = np.c_[np.full(k, -3.0), rng.uniform(-1.5, 1.0, k), rng.uniform(1, 7, k)]
    box = rng.uniform([0.5, 0.2, 3.0], [1.3, 1.0, 3.8], (n - 3 * k, 3))
    box[:, 2] = np.where(rng.random(len(box)) < 0.5, 3.0, box[:, 2])
    pts = np.vstack([floor, wall, side, box])
    return (pts + rng.normal(0, 0.002, pts.shape)).astype(np.float32)


def rigid(rotvec_deg, t) -> np.ndarray:
    theta = np.radians(np.linalg.norm(rotvec_deg))
    a = np.asarray(rotvec_deg, float) / np.linalg.norm(rotvec_deg)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    m = np.eye(4)
    m[:3, :3] = np.eye(3) + np.sin(theta) * k + (1 - np.cos(theta)) * k @ k
    m[:3, 3] = t
    return m


def write_ply(path: Path, pts: np.ndarray) -> None:
    header = f"ply\nformat binary_little_endian 1.0\nelement vertex {len(pts)}\n"
    header += "property float x\nproperty float y\nproperty float z\nend_header\n"
    path.write_bytes(header.encode() + np.ascontiguousarray(pts, dtype="<f4").tobytes())


def error(estimate: np.ndarray, truth: np.ndarray):
    d = np.linalg.inv(estimate) @ truth
    angle = np.degrees(np.arccos(np.clip((np.trace(d[:3, :3]) - 1) / 2, -1, 1)))
    return 1000 * np.linalg.norm(d[:3, 3]), angle


def median_ms(fn, repeats: int):
    times, result = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        result = fn()
        times.append((time.perf_counter() - t0) * 1e3)
    return statistics.median(times), result


def optional(module: str, package: str):
    try:
        return importlib.import_module(module)
    except ImportError:
        done = subprocess.run([sys.executable, "-m", "pip", "install", "-q", package], capture_output=True)
        if done.returncode != 0:
            print(f"({package} not installed: pip failed, skipped)")
            return None
        return importlib.import_module(module)


def main():
    parser = argparse.ArgumentParser(description="slam_rs Python call overhead")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--points", type=int, default=60000)
    parser.add_argument("--voxel", type=float, default=0.1)
    parser.add_argument("--max-correspondence", type=float, default=0.5)
    args = parser.parse_args()

    target = scene(args.points, 1)
    truth = rigid([1.0, 3.0, 0.5], [0.2, -0.05, 0.15])  # T_target_source
    inv = np.linalg.inv(truth)
    source = (scene(args.points, 2).astype(np.float64) @ inv[:3, :3].T + inv[:3, 3]).astype(np.float32)
    rows = []

    with tempfile.TemporaryDirectory() as tmp:
        src_ply, tgt_ply = Path(tmp) / "source.ply", Path(tmp) / "target.ply"
        write_ply(src_ply, source)
        write_ply(tgt_ply, target)
        cmd = ["cargo", "run", "--release", "-q", "--bin", "slam-rs", "--", "register", str(src_ply), str(tgt_ply),
               "--method", "gicp", "--voxel", str(args.voxel), "--max-correspondence", str(args.max_correspondence),
               "--json"]
        subprocess.run(cmd, cwd=ROOT, check=True, capture_output=True)  # build once, warm the caches
        cli_ms, cli_T = [], None
        for _ in range(args.repeats):
            out = json.loads(subprocess.run(cmd, cwd=ROOT, check=True, capture_output=True, text=True).stdout)
            cli_ms.append(out["total_ms"])
            cli_T = np.array(out["T_target_source"])
        rust = statistics.median(cli_ms)
        rows.append(("Rust (CLI total_ms)", rust, error(cli_T, truth)))

    def run_slam_rs():
        return slam_rs.register(source, target, method="gicp", voxel=args.voxel,
                                max_correspondence=args.max_correspondence).transform

    slam_rs_ms, slam_T = median_ms(run_slam_rs, args.repeats)
    rows.append(("slam_rs.register (numpy in)", slam_rs_ms, error(slam_T, truth)))
    assert np.abs(slam_T - cli_T).max() < 1e-9, "slam_rs and the CLI disagree"
    convert_ms, _ = median_ms(lambda: (slam_rs.PointCloud(source), slam_rs.PointCloud(target)), args.repeats)

    small_gicp = optional("small_gicp", "small_gicp")
    if small_gicp is not None:
        src64, tgt64 = source.astype(np.float64), target.astype(np.float64)

        def run_small_gicp():
            r = small_gicp.align(tgt64, src64, registration_type="GICP", downsampling_resolution=args.voxel,
                                 max_correspondence_distance=args.max_correspondence, num_threads=2,
                                 max_iterations=50)
            return r.T_target_source

        ms, t = median_ms(run_small_gicp, args.repeats)
        rows.append(("small_gicp.align (GICP)", ms, error(t, truth)))

    o3d = optional("open3d", "open3d")
    if o3d is not None:
        reg = o3d.pipelines.registration

        def run_open3d():
            s = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(source.astype(np.float64)))
            g = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(target.astype(np.float64)))
            s, g = s.voxel_down_sample(args.voxel), g.voxel_down_sample(args.voxel)
            r = reg.registration_generalized_icp(
                s, g, args.max_correspondence, np.eye(4), reg.TransformationEstimationForGeneralizedICP(),
                reg.ICPConvergenceCriteria(max_iteration=50))
            return np.asarray(r.transformation)

        ms, t = median_ms(run_open3d, args.repeats)
        rows.append(("open3d GICP (voxel + covariances)", ms, error(t, truth)))

    print(f"\n{args.points} + {args.points} points, GICP, voxel {args.voxel} m, max correspondence "
          f"{args.max_correspondence} m, median of {args.repeats}")
    print(f"{'':36s} {'ms':>9s} {'x Rust':>8s} {'err mm':>8s} {'err deg':>8s}")
    for name, ms, (dt, dr) in rows:
        print(f"{name:36s} {ms:9.2f} {ms / rust:8.3f} {dt:8.3f} {dr:8.4f}")
    print(f"\nPython overhead of slam_rs: {100 * (slam_rs_ms / rust - 1):+.1f} % "
          f"(numpy -> PointCloud of both clouds alone: {convert_ms:.2f} ms)")


if __name__ == "__main__":
    main()
