#!/usr/bin/env python3
"""Compare slam-cloud with Open3D on the shared real clouds.

Runs voxel downsampling, k-NN normal estimation (k=20) and statistical outlier removal
(k=20, std ratio 2) with Open3D and with slam-cloud (the `cloud_timings` example, which
prints JSON), on the same PLY files, and prints one table of median milliseconds and ratios.
Besides the real clouds it writes the two synthetic clouds of the issue's targets (a wavy
surface of 100k points for voxels and of 50k for normals, the same formula as
`cloud_timings`) so both libraries run on identical points, and it times OpenCV's
reprojectImageTo3D on the 640x480 disparity image that `cloud_timings` converts.

Usage: python3 benches/cloud_peers.py [--voxel 0.05] [--repeats 15] [--threads N] [--best]
       [--no-synthetic] [FILE.ply ...]
(--best: the fastest run on both sides instead of the median; a shared machine only adds time.)
Data: $SLAM_DATA or ../shared/data relative to the repository root.
"""
import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def ensure_open3d():
    try:
        import open3d  # noqa: F401
    except ImportError:
        subprocess.check_call([sys.executable, "-m", "pip", "install", "--quiet", "open3d"])
    import open3d

    return open3d


BEST = False


def median_ms(fn, repeats):
    """Median (or with --best the minimum) wall time of `repeats` calls, ms."""
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t) * 1e3)
    return min(times) if BEST else statistics.median(times)


def synthetic_cloud(o3d, n):
    """The wavy surface of cloud_timings' synthetic clouds (float32, same formula)."""
    import numpy as np

    side = int(np.ceil(np.sqrt(n)))
    i = np.arange(n, dtype=np.int64)
    u = (i % side).astype(np.float32) / np.float32(side)
    v = (i // side).astype(np.float32) / np.float32(side)
    jitter = ((i * 2_654_435_761) % 1000).astype(np.float32) * np.float32(1e-6)
    x = u * np.float32(10) - np.float32(5) + jitter
    y = v * np.float32(8) - np.float32(4)
    z = np.float32(5) + np.sin(u * np.float32(9)) * np.float32(0.3) + np.cos(v * np.float32(7)) * np.float32(0.2)
    pcd = o3d.geometry.PointCloud()
    pcd.points = o3d.utility.Vector3dVector(np.stack([x, y, z], axis=1).astype(np.float64))
    return pcd


def reproject_ms(repeats):
    """OpenCV reprojectImageTo3D on cloud_timings' 640x480 disparity (fx 500, b 0.12 m)."""
    import numpy as np

    try:
        import cv2
    except ImportError:
        subprocess.check_call([sys.executable, "-m", "pip", "install", "--quiet", "opencv-python-headless"])
        import cv2
    i = np.arange(640 * 480)
    disp = np.where(i % 10 == 0, np.nan, 5.0 + (i % 551) * 0.1).astype(np.float32).reshape(480, 640)
    f, b, cx, cy = 500.0, 0.12, 319.5, 239.5
    q = np.array([[1, 0, 0, -cx], [0, 1, 0, -cy], [0, 0, 0, f], [0, 0, 1 / b, 0]], dtype=np.float64)
    return median_ms(lambda: cv2.reprojectImageTo3D(disp, q), repeats), cv2.__version__


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--voxel", type=float, default=0.05)
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--threads", type=int, default=0, help="rayon threads for slam-cloud (0 = all cores)")
    ap.add_argument("--best", action="store_true", help="fastest run instead of the median, both sides")
    ap.add_argument("--no-synthetic", action="store_true", help="only the given or shared real clouds")
    ap.add_argument("files", nargs="*")
    args = ap.parse_args()
    global BEST
    BEST = args.best
    data = os.environ.get("SLAM_DATA", os.path.join(ROOT, "..", "shared", "data"))
    files = args.files or [
        os.path.join(data, "clouds", "velodyne_pair", "source.ply"),
        os.path.join(data, "clouds", "bunny", "bun000.ply"),
    ]
    o3d = ensure_open3d()
    tmp = tempfile.TemporaryDirectory()
    if not args.no_synthetic:
        for n in (100_000, 50_000):
            path = os.path.join(tmp.name, f"synthetic_{n // 1000}k.ply")
            o3d.io.write_point_cloud(path, synthetic_cloud(o3d, n), write_ascii=False)
            files.append(path)
    subprocess.check_call(
        ["cargo", "build", "--release", "-q", "-p", "slam-cloud", "--example", "cloud_timings"], cwd=ROOT
    )
    exe = os.path.join(ROOT, "target", "release", "examples", "cloud_timings")
    cmd = [exe, "--repeats", str(args.repeats), "--voxel", str(args.voxel), "--knn", "20"]
    if args.threads:
        cmd += ["--threads", str(args.threads)]
    if args.best:
        cmd += ["--best"]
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
    stat = "best" if args.best else "median"
    print(f"slam-cloud threads: {ours['threads']}, Open3D {o3d.__version__}, repeats {args.repeats} ({stat} ms)")
    hdr = f"{'cloud':<28}{'points':>8}  {'operation':<24}{'Open3D ms':>10}{'ours ms':>10}{'ours/O3D':>9}{'O3D out':>9}{'our out':>9}"
    print(hdr)
    print("-" * len(hdr))
    for name, n, op, theirs, mine, tn, mn in rows:
        print(f"{name:<28}{n:>8}  {op:<24}{theirs:>10.2f}{mine:>10.2f}{mine / theirs:>9.2f}{tn:>9}{mn:>9}")
    cv_ms, cv_version = reproject_ms(args.repeats)
    mine = ours["disparity_640x480_ms"]
    print(
        f"disparity->cloud 640x480: OpenCV {cv_version} reprojectImageTo3D {cv_ms:.2f} ms (dense XYZ image), "
        f"ours {mine:.2f} ms ({ours['disparity_points']} points with pixel indices), ours/OpenCV {mine / cv_ms:.2f}"
    )


if __name__ == "__main__":
    main()
