#!/usr/bin/env python3
"""Our stereo odometry against KISS-ICP on the same clouds of the KITTI clip.

1. `slam-rs run CLIP --export-clouds DIR` runs our whole pipeline and writes every frame's
   cloud exactly as our disparity + cloud stage made it (camera frame: x right, y down,
   z forward; depth-limited; before the registration voxel).
2. KISS-ICP's Python pipeline (`kiss_icp.kiss_icp.KissICP`) registers those same clouds in
   order (no deskewing: stereo frames are instantaneous). Its poses are sensor-to-world of
   the camera frame, the frame our trajectory and the ground truth use too.
3. Both trajectories go through the same `slam-rs eval` (SE(3)-aligned ATE, KITTI-style drift).

ms/frame: ours is the mean per-frame time of the whole pipeline (disparity, cloud,
registration, map) and, separately, of registration + map; KISS-ICP's is the wall time of
`register_frame` on a cloud already in memory (so only its registration + map part).
`--disparity-offset PX` is passed to `slam-rs run`, so both odometries get the same corrected
clouds.
Usage: python3 benches/kiss_icp_kitti.py [--data DIR] [--voxel M] [--disparity-offset PX] [--keep DIR]
(build first: cargo build --release -p slam-rs)
"""
import argparse, json, os, subprocess, sys, tempfile, time

try:
    import kiss_icp  # noqa: F401
except ImportError:
    subprocess.check_call([sys.executable, "-m", "pip", "install", "-q", "kiss-icp"])

import numpy as np
from kiss_icp.config import load_config
from kiss_icp.kiss_icp import KissICP

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
EXE = os.path.join(ROOT, "target", "release", "slam-rs")


def read_ply_xyz(path):
    """Positions of a binary little-endian PLY with float x, y, z first (what slam-rs writes)."""
    with open(path, "rb") as f:
        header = []
        while True:
            line = f.readline().decode("ascii").strip()
            header.append(line)
            if line == "end_header":
                break
        body = f.read()
    if "format binary_little_endian 1.0" not in header:
        raise SystemExit(f"{path}: expected a binary little-endian PLY")
    count, props = 0, []
    types = {"float": "<f4", "double": "<f8", "uchar": "u1", "int": "<i4", "uint": "<u4"}
    for line in header:
        parts = line.split()
        if parts[:2] == ["element", "vertex"]:
            count = int(parts[2])
        elif parts[:1] == ["property"]:
            props.append((parts[2], types[parts[1]]))
    rows = np.frombuffer(body, dtype=np.dtype(props), count=count)
    return np.stack([rows["x"], rows["y"], rows["z"]], axis=1).astype(np.float64)


def evaluate(gt, est):
    out = json.loads(subprocess.check_output([EXE, "eval", "--gt", gt, "--est", est, "--json"]))
    m = out["metrics"]
    return m["drift"]["translation_pct"], m["ate"]["translation_m"]["rmse"], m["final_pose"]["translation_m"]


def write_kitti(path, poses):
    with open(path, "w") as f:
        for t in poses:
            f.write(" ".join(f"{v:.9e}" for v in t[:3, :].reshape(-1)) + "\n")


def main():
    default_data = os.path.join(os.environ.get("SLAM_DATA", os.path.join(ROOT, "..", "shared", "data")),
                                "kitti", "straight_51")
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", default=default_data, help="KITTI-layout clip with poses.txt")
    ap.add_argument("--voxel", type=float, default=None,
                    help="KISS-ICP voxel, metres (default: its own rule, max range / 100)")
    ap.add_argument("--disparity-offset", type=float, default=0.0,
                    help="pixels added to every disparity before back-projection (slam-rs run --disparity-offset)")
    ap.add_argument("--keep", default=None, help="keep clouds and trajectories in this folder")
    args = ap.parse_args()
    if not os.path.exists(EXE):
        raise SystemExit(f"{EXE} is missing: run `cargo build --release -p slam-rs` first")
    gt = os.path.join(args.data, "poses.txt")
    work = args.keep or tempfile.mkdtemp(prefix="kiss_icp_kitti_")
    clouds_dir, ours_dir = os.path.join(work, "clouds"), os.path.join(work, "ours")

    ours = json.loads(subprocess.check_output(
        [EXE, "run", args.data, "--out", ours_dir, "--export-clouds", clouds_dir, "--json",
         f"--disparity-offset={args.disparity_offset}"]))
    ours_drift, ours_ate, ours_final = evaluate(gt, os.path.join(ours_dir, "trajectory_kitti.txt"))
    ms = ours["mean_ms"]

    files = sorted(f for f in os.listdir(clouds_dir) if f.endswith(".ply"))
    clouds = [read_ply_xyz(os.path.join(clouds_dir, f)) for f in files]
    max_range = float(max(np.linalg.norm(c, axis=1).max() for c in clouds if len(c)))
    config = load_config(None)
    config.data.deskew = False
    config.data.max_range = max_range
    config.data.min_range = 0.3
    config.mapping.voxel_size = args.voxel or max_range / 100.0
    odometry = KissICP(config=config)
    poses, times = [], []
    for cloud in clouds:
        t0 = time.perf_counter()
        odometry.register_frame(cloud, np.zeros(0))
        times.append((time.perf_counter() - t0) * 1e3)
        poses.append(odometry.last_pose.copy())
    kiss_path = os.path.join(work, "kiss_icp_kitti.txt")
    write_kitti(kiss_path, poses)
    kiss_drift, kiss_ate, kiss_final = evaluate(gt, kiss_path)

    n_points = int(np.mean([len(c) for c in clouds]))
    print(f"KITTI {os.path.basename(os.path.normpath(args.data))}: {len(clouds)} frames, "
          f"same clouds ({n_points} points/frame, range <= {max_range:.1f} m, "
          f"disparity offset {args.disparity_offset:+.2f} px)")
    print("| odometry | voxel | drift | ATE RMSE | final-pose error | ms/frame registration+map | ms/frame end to end |")
    print("|---|---|---|---|---|---|---|")
    print(f"| slam-rs GICP, local map | {ours['voxel_m']:.3f} m | {ours_drift:.2f} % | {ours_ate:.3f} m | "
          f"{ours_final:.3f} m | {ms['registration'] + ms['map']:.1f} | {ms['total']:.1f} |")
    kiss_ms = float(np.mean(times))
    print(f"| KISS-ICP (Python) | {config.mapping.voxel_size:.3f} m | {kiss_drift:.2f} % | {kiss_ate:.3f} m | "
          f"{kiss_final:.3f} m | {kiss_ms:.1f} | {ms['disparity'] + ms['cloud'] + kiss_ms:.1f} (our disparity+cloud) |")
    if args.keep:
        print(f"files in {work}")


if __name__ == "__main__":
    main()
