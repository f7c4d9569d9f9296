#!/usr/bin/env python3
"""Compare slam-cloud with Open3D on the shared real clouds.

Runs voxel downsampling, k-NN normal estimation (k=20) and statistical outlier removal
(k=20, std ratio 2) with Open3D and with slam-cloud (the `cloud_timings` example, which
prints JSON), on the same PLY files, and prints one table of median milliseconds and ratios.

Usage: python3 benches/cloud_peers.py [--voxel 0.05] [--repeats 15] [--threads N] [FILE.ply ...]
Data: $SLAM_DATA or ../shared/data relative to the repository root.
"""
import argparse
import json
import os
import statistics
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def ensure_open3d():
    try:
        import open3d  # noqa: F401
    except ImportError:
        subprocess.check_call([sys.executable, "-m", "pip", "install", "--quiet", "open3d"])
    import open3d

    return open3d


def median_ms(fn, repeats):
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t) * 1e3)
    return statistics.median(times)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--voxel", type=float, default=0.05)
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--threads", type=int, default=0, help="rayon threads for slam-cloud (0 = all cores)")
    ap.add_argument("files", nargs="*")
    args = ap.parse_args()
    data = os.environ.get("SLAM_DATA", os.path.join(ROOT, "..", "shared", "data"))
    files = args.files or [
        os.path.join(data, "clouds", "velodyne_pair", "source.ply"),
        os.path.join(data, "clouds", "bunny", "bun000.ply"),
    ]
    o3d = ensure_open3d()
    subprocess.check_call(
        ["cargo", "build", "--release", "-q", "-p", "slam-cloud", "--example", "cloud_timings"], cwd=ROOT
    )
    exe = os.path.join(ROOT, "target", "release", "examples", "cloud_timings")
    cmd = [exe, "--repeats", str(args.repeats), "--voxel", str(args.voxel), "--knn", "20"]
    if args.threads:
        cmd += ["--threads", str(args.threads)]
    ours = json.loads(subprocess.check_output(cmd + files, cwd=ROOT))
    rows = []
    for f, r in zip(files, ours["results"]):
        pcd = o3d.io.read_point_cloud(f)
        n = len(pcd.points)
        assert n == r["points"], f"{f}: Open3D read {n} points, slam-cloud {r['points']}"
        vox = median_ms(lambda: pcd.voxel_down_sample(args.voxel), args.repeats)
        vox_n = len(pcd.voxel_down_sample(args.voxel).points)

        def normals():
            q = o3d.geometry.PointCloud(pcd)
            q.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(knn=20))

        nrm = median_ms(normals, args.repeats)
        sor = median_ms(lambda: pcd.remove_statistical_outlier(nb_neighbors=20, std_ratio=2.0), args.repeats)
        sor_n = len(pcd.remove_statistical_outlier(nb_neighbors=20, std_ratio=2.0)[1])
        name = os.path.basename(os.path.dirname(f)) + "/" + os.path.basename(f)
        rows.append((name, n, "voxel %.3g m" % args.voxel, vox, r["voxel_ms"], vox_n, r["voxel_points"]))
        rows.append((name, n, "normals knn20", nrm, r["normals_ms"], n, n))
        rows.append((name, n, "stat. outliers k20 2sd", sor, r["sor_ms"], sor_n, r["sor_kept"]))
    print(f"slam-cloud threads: {ours['threads']}, Open3D {o3d.__version__}, repeats {args.repeats} (median ms)")
    hdr = f"{'cloud':<28}{'points':>8}  {'operation':<24}{'Open3D ms':>10}{'ours ms':>10}{'ours/O3D':>9}{'O3D out':>9}{'our out':>9}"
    print(hdr)
    print("-" * len(hdr))
    for name, n, op, theirs, mine, tn, mn in rows:
        print(f"{name:<28}{n:>8}  {op:<24}{theirs:>10.2f}{mine:>10.2f}{mine / theirs:>9.2f}{tn:>9}{mn:>9}")
    print(f"disparity->cloud 640x480 (ours): {ours['disparity_640x480_ms']:.2f} ms")


if __name__ == "__main__":
    main()
