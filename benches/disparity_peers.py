#!/usr/bin/env python3
"""Compare slam-disparity's block matcher with OpenCV StereoBM on speed and accuracy, in one run.

Inputs:
  * Middlebury 2014 Motorcycle from scikit-image (`skimage.data.stereo_motorcycle()`, already a
    downscaled 741x500 version of the full image); we take the centred 640x480 crop of that image
    (x 50..690, y 10..490), grey, 64 disparities.
  * The shared Middlebury pairs (tsukuba 16 disparities, cones and teddy 64) from $SLAM_DATA/middlebury.
  * One KITTI frame ($SLAM_DATA/kitti/straight_51, frame 000000), 128 disparities, no ground truth.

Methods: StereoBM (blockSize 9, XSOBEL prefilter cap 31, textureThreshold 10, uniquenessRatio 15,
disp12MaxDiff 1, speckleWindowSize 100, speckleRange 32 = 2 px in its 1/16 units; "raw": all validation off)
with cv2.setNumThreads(1) and (2), and our matcher through the `disparity_bench` example with its defaults
(window 9, x-Sobel cap 31, texture 10, uniqueness 12 in its own definition, LR 1 px, speckle 100 px / 2 px,
equiangular subpixel) and 1 / 2 rayon threads; "raw SAD" = every validation off (StereoBM still prefilters,
ours does not). Middlebury colour pairs go to our matcher as the original files (matched on its luma) and to
StereoBM as OpenCV grey. Both disparities are scored here by the same code: bad-2.0 over pixels
with valid ground truth and a valid estimate, bad-2.0-all counting missing pixels as bad, density = share
of valid-ground-truth pixels with an estimate. "speedup" = StereoBM ms / method ms at the same threads.

"fastest" = the fastest single call (the shared machine only ever adds time).

Usage: python3 benches/disparity_peers.py [--iters 20] [--rounds 1] [--data DIR]
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile
import time


def ensure(pkg, module):
    try:
        __import__(module)
    except ImportError:
        subprocess.check_call([sys.executable, "-m", "pip", "install", "-q", pkg])


ensure("opencv-python-headless", "cv2")
ensure("scikit-image", "skimage")

import cv2  # noqa: E402
import numpy as np  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def read_pfm(path):
    with open(path, "rb") as f:
        assert f.readline().strip() == b"Pf"
        w, h = map(int, f.readline().split())
        scale = float(f.readline())
        data = np.frombuffer(f.read(), dtype="<f4" if scale < 0 else ">f4").reshape(h, w)
    return np.flipud(data).copy()


def motorcycle_640x480():
    """The centred 640x480 crop (x 50..690, y 10..490) of scikit-image's Motorcycle: grey left,
    grey right, float32 ground-truth disparity."""
    import skimage.data

    ml, mr, mgt = skimage.data.stereo_motorcycle()
    crop = (slice(10, 490), slice(50, 690))
    grey = lambda im: np.ascontiguousarray(cv2.cvtColor(im[crop], cv2.COLOR_RGB2GRAY))
    return grey(ml), grey(mr), mgt[crop].astype(np.float32)


def metrics(est, gt):
    valid_gt = np.isfinite(gt) & (gt > 0)
    valid_est = np.isfinite(est)
    both = valid_gt & valid_est
    n_gt, n_both = valid_gt.sum(), both.sum()
    bad = (np.abs(est - gt) > 2.0) & both
    return {
        "bad_2": 100.0 * bad.sum() / max(n_both, 1),
        "bad_2_all": 100.0 * (bad.sum() + n_gt - n_both) / max(n_gt, 1),
        "density": 100.0 * n_both / max(n_gt, 1),
    }


def stereo_bm(left, right, ndisp, raw, threads, iters):
    cv2.setNumThreads(threads)
    bm = cv2.StereoBM_create(numDisparities=ndisp, blockSize=9)
    bm.setPreFilterType(cv2.STEREO_BM_PREFILTER_XSOBEL)
    bm.setPreFilterCap(31)
    if raw:
        bm.setTextureThreshold(0)
        bm.setUniquenessRatio(0)
        bm.setDisp12MaxDiff(-1)
        bm.setSpeckleWindowSize(0)
    else:
        bm.setTextureThreshold(10)
        bm.setUniquenessRatio(15)
        bm.setDisp12MaxDiff(1)
        bm.setSpeckleWindowSize(100)
        bm.setSpeckleRange(32)
    disp = bm.compute(left, right)
    times = []
    for _ in range(iters):
        t = time.perf_counter()
        disp = bm.compute(left, right)
        times.append((time.perf_counter() - t) * 1e3)
    d = disp.astype(np.float32) / 16.0
    d[disp < 0] = np.nan  # invalid = (minDisparity - 1) * 16
    return float(np.median(times)), float(min(times)), d


def ours(binary, lpath, rpath, ndisp, raw, threads, iters, tmp):
    pfm = os.path.join(tmp, "ours.pfm")
    cmd = [binary, "--left", lpath, "--right", rpath, "--num-disparities", str(ndisp), "--window", "9",
           "--threads", str(threads), "--iters", str(iters), "--pfm", pfm]
    if raw:
        cmd.append("--raw")
    out = json.loads(subprocess.check_output(cmd).decode().strip().splitlines()[-1])
    d = read_pfm(pfm)
    d[~np.isfinite(d)] = np.nan
    return out, d


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--iters", type=int, default=20)
    ap.add_argument("--rounds", type=int, default=1,
                    help="alternate StereoBM and ours this many times per row (medians of the rounds' medians, "
                         "fastest over all calls): bursts of load on a shared machine then hit both")
    ap.add_argument("--data", default=os.environ.get("SLAM_DATA", os.path.join(ROOT, "..", "shared", "data")))
    args = ap.parse_args()

    subprocess.check_call(["cargo", "build", "--release", "-q", "-p", "slam-disparity", "--example",
                           "disparity_bench"], cwd=ROOT)
    binary = os.path.join(ROOT, "target", "release", "examples", "disparity_bench")

    tmp = tempfile.mkdtemp(prefix="disparity_peers_")
    inputs = []  # (name, left_grey, right_grey, gt or None, ndisp)
    left, right, gt = motorcycle_640x480()
    inputs.append(("motorcycle 640x480", left, right, gt, 64, None, None))
    mb = os.path.join(args.data, "middlebury")
    for name, lf, gf, scale, nd in [("tsukuba", "left.ppm", "disp_left.pgm", 16.0, 16),
                                    ("cones", "left.png", "disp_left.png", 4.0, 64),
                                    ("teddy", "left.png", "disp_left.png", 4.0, 64)]:
        d = os.path.join(mb, name)
        if not os.path.isdir(d):
            print(f"skipping {name}: {d} not found", file=sys.stderr)
            continue
        l = cv2.imread(os.path.join(d, lf), cv2.IMREAD_GRAYSCALE)
        r = cv2.imread(os.path.join(d, lf.replace("left", "right")), cv2.IMREAD_GRAYSCALE)
        g = cv2.imread(os.path.join(d, gf), cv2.IMREAD_UNCHANGED).astype(np.float32) / scale
        # Ours reads the original colour files (matched on its own luma), StereoBM gets OpenCV's grey.
        inputs.append((name, l, r, g, nd, os.path.join(d, lf), os.path.join(d, lf.replace("left", "right"))))
    kd = os.path.join(args.data, "kitti", "straight_51")
    if os.path.isdir(kd):
        l = cv2.imread(os.path.join(kd, "image_l", "000000.png"), cv2.IMREAD_GRAYSCALE)
        r = cv2.imread(os.path.join(kd, "image_r", "000000.png"), cv2.IMREAD_GRAYSCALE)
        inputs.append((f"kitti {l.shape[1]}x{l.shape[0]}", l, r, None, 128, None, None))

    rows = []
    peak_rss = 0
    for name, l, r, g, nd, lsrc, rsrc in inputs:
        lp, rp = os.path.join(tmp, "l.png"), os.path.join(tmp, "r.png")
        cv2.imwrite(lp, l)
        cv2.imwrite(rp, r)
        if lsrc is not None:
            lp, rp = lsrc, rsrc
        variants = [False, True] if name.startswith("motorcycle") else [False]
        for raw in variants:
            for threads in (1, 2):
                bm_med, bm_min, our_med, our_min = [], [], [], []
                for _ in range(max(args.rounds, 1)):
                    ms, fastest, bm_d = stereo_bm(l, r, nd, raw, threads, args.iters)
                    bm_med.append(ms)
                    bm_min.append(fastest)
                    o, our_d = ours(binary, lp, rp, nd, raw, threads, args.iters, tmp)
                    our_med.append(o["ms_per_frame"])
                    our_min.append(o["min_ms"])
                    peak_rss = max(peak_rss, o.get("peak_rss_kib", 0))
                bm_ms, bm_fast = float(np.median(bm_med)), min(bm_min)
                label = "raw SAD" if raw else "full"
                for method, ms, fast, d in [("StereoBM " + label, bm_ms, bm_fast, bm_d),
                                            ("slam-disparity " + label, float(np.median(our_med)), min(our_min), our_d)]:
                    m = metrics(d, g) if g is not None else None
                    rows.append((name, method, threads, ms, bm_ms / ms, fast, bm_fast / fast, m))

    print()
    print("| input | method | threads | ms/frame (median) | speedup vs StereoBM | fastest ms | speedup (fastest) "
          "| bad-2.0 est-only % | bad-2.0 all % | density % |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for name, method, threads, ms, ratio, fast, fast_ratio, m in rows:
        acc = ("%.2f | %.2f | %.1f" % (m["bad_2"], m["bad_2_all"], m["density"])) if m else "- | - | -"
        print(f"| {name} | {method} | {threads} | {ms:.2f} | {ratio:.2f}x | {fast:.2f} | {fast_ratio:.2f}x | {acc} |")
    print(f"\nslam-disparity peak RSS (largest run): {peak_rss / 1024:.1f} MiB")


if __name__ == "__main__":
    main()
