"""Run stereo odometry on the KITTI clip and plot (or print) the trajectory against ground truth.

Run: python examples/python/kitti_trajectory.py [KITTI_FOLDER] [--frames N]
Default folder: $SLAM_DATA/kitti/straight_51 (SLAM_DATA defaults to ../shared/data). Writes
kitti_trajectory.png when matplotlib is installed, else prints the poses.
"""

import argparse
import os
from pathlib import Path

import numpy as np

import slam_rs


def main():
    default = Path(os.environ.get("SLAM_DATA", Path(__file__).resolve().parents[3] / "shared" / "data"))
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folder", nargs="?", default=default / "kitti" / "straight_51")
    parser.add_argument("--frames", type=int, default=None, help="use only the first N frames")
    parser.add_argument("--out", default=None, help="also write trajectory/map/report files here")
    args = parser.parse_args()

    seq = slam_rs.read_kitti(args.folder)
    print(seq, seq.rig)
    result = slam_rs.run(seq, out=args.out, max_frames=args.frames)
    est = result["trajectory"]
    gt = seq.poses[: len(est)] if seq.poses is not None else None
    print(f"{result['frames']} frames in {result['wall_s']:.1f} s ({result['frames_per_s']:.2f} frames/s), "
          f"{result['keyframes']} keyframes, voxel {result['voxel_m']:.3f} m")
    if result["metrics"] is not None:
        m = result["metrics"]
        print(f"ATE rmse {m['ate']['translation_m']['rmse']:.3f} m, drift {m['drift']['translation_pct']:.2f} %, "
              f"final pose error {m['final_pose']['translation_m']:.3f} m")
    if gt is not None:
        gt = np.linalg.inv(gt[0]) @ gt  # the pipeline's world frame is the first camera

    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib not installed: printing x, z (metres) per frame")
        for i, p in enumerate(est):
            truth = f"   gt {gt[i][0, 3]:8.3f} {gt[i][2, 3]:8.3f}" if gt is not None else ""
            print(f"{i:3d} est {p[0, 3]:8.3f} {p[2, 3]:8.3f}{truth}")
        return
    fig, ax = plt.subplots(figsize=(6, 6))
    ax.plot(est[:, 0, 3], est[:, 2, 3], "-o", ms=3, label="slam_rs")
    if gt is not None:
        ax.plot(gt[:, 0, 3], gt[:, 2, 3], "-", label="ground truth")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("z (m)")
    ax.axis("equal")
    ax.legend()
    fig.savefig("kitti_trajectory.png", dpi=120)
    print("wrote kitti_trajectory.png")


if __name__ == "__main__":
    main()
