#!/usr/bin/env python3
"""Neighbour search against small_gicp's KdTree on the same points, one thread, one run.

Points: the Velodyne source scan of $SLAM_DATA/clouds/velodyne_pair (optionally voxel-downsampled),
queries: the target scan (the correspondence search of one registration). Measured: tree build,
1-NN of every query, k-NN (k=10) of every query, and k-NN of every tree point (what covariance and
normal estimation do). Ours = crates/slam-icp/examples/kdtree_bench.rs (kiddo for 1-NN, slam-cloud's
KnnTree for k-NN), small_gicp = small_gicp.KdTree with its batch searches. Times are the fastest of
--repeats runs; small_gicp's batch calls also build Python lists of the results, which this
includes (it is their Python API's cost).

Usage: python3 benches/kdtree_peers.py [--voxel 0] [--k 10] [--repeats 7]
"""
import argparse
import json
import os
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def ensure(pkg, mod):
    try:
        __import__(mod)
    except ImportError:
        subprocess.check_call([sys.executable, "-m", "pip", "install", "-q", pkg])


def best_ms(fn, repeats):
    best = float("inf")
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        best = min(best, (time.perf_counter() - t) * 1e3)
    return best


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--voxel", type=float, default=0.0)
    ap.add_argument("--k", type=int, default=10)
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--data", default=os.environ.get("SLAM_DATA", os.path.join(ROOT, "..", "shared", "data")))
    args = ap.parse_args()
    ensure("small_gicp", "small_gicp")
    import numpy as np
    import small_gicp

    pair = os.path.join(args.data, "clouds", "velodyne_pair")
    src, tgt = os.path.join(pair, "source.ply"), os.path.join(pair, "target.ply")
    subprocess.check_call(["cargo", "build", "--release", "-q", "-p", "slam-icp", "--example", "kdtree_bench"], cwd=ROOT)
    exe = os.path.join(ROOT, "target", "release", "examples", "kdtree_bench")
    cmd = [exe, src, tgt, "--k", str(args.k), "--repeats", str(args.repeats), "--voxel", str(args.voxel)]
    ours = json.loads(subprocess.check_output(cmd))

    def points_of(path):
        cloud = small_gicp.read_ply(path)
        if args.voxel > 0:
            cloud = small_gicp.voxelgrid_sampling(cloud, args.voxel, 1)
        return np.asarray(cloud.points())[:, :3].astype(np.float64)

    pts, qs = points_of(src), points_of(tgt)
    tree = small_gicp.KdTree(pts, 1)
    sg = {
        "build": best_ms(lambda: small_gicp.KdTree(pts, 1), args.repeats),
        "nn": best_ms(lambda: tree.batch_nearest_neighbor_search(qs, 1), args.repeats),
        "knn": best_ms(lambda: tree.batch_knn_search(qs, args.k, 1), args.repeats),
        "self_knn": best_ms(lambda: tree.batch_knn_search(pts, args.k, 1), args.repeats),
    }
    rows = [
        ("build", ours["kiddo_build_ms"], "kiddo", sg["build"]),
        ("build", ours["knn_tree_build_ms"], "KnnTree", sg["build"]),
        ("1-NN of every query", ours["kiddo_nn_ms"], "kiddo", sg["nn"]),
        ("1-NN of every query", ours["knn_tree_nn_ms"], "KnnTree", sg["nn"]),
        (f"{args.k}-NN of every query", ours["knn_tree_knn_ms"], "KnnTree", sg["knn"]),
        (f"{args.k}-NN of every tree point", ours["knn_tree_self_knn_ms"], "KnnTree (leaf order)", sg["self_knn"]),
    ]
    print(f"points {ours['points']} (small_gicp {len(pts)}), queries {ours['queries']} (small_gicp {len(qs)}), 1 thread, best of {args.repeats}")
    print("| operation | ours | ms | small_gicp ms | ours / small_gicp |")
    print("|---|---|---|---|---|")
    for op, ms, which, theirs in rows:
        print(f"| {op} | {which} | {ms:.2f} | {theirs:.2f} | {ms / theirs:.2f} |")
    both = ours["kiddo_build_ms"] + ours["kiddo_nn_ms"]
    print(f"\nbuild + 1-NN: ours (kiddo) {both:.2f} ms, small_gicp {sg['build'] + sg['nn']:.2f} ms, ratio {both / (sg['build'] + sg['nn']):.2f}")


if __name__ == "__main__":
    main()
