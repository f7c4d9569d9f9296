#!/usr/bin/env python3
"""Our raw SAD path against a plain hand-written AVX2 C kernel (benches/sad_reference.c), in one run.

Input: the same 640x480 crop of Middlebury 2014 Motorcycle as benches/disparity_peers.py (from
scikit-image, grey), 64 disparities, window 9. Both matchers run winner-take-all SAD with no
prefilter, no validation and integer disparities on 1 thread:
  * the C kernel, compiled here with `cc -O3 -mavx2` and called through ctypes (timed around the
    C call only; its buffers are allocated inside each call, about 80 KiB);
  * ours through the `disparity_bench` example with `--raw --threads 1` (timed inside the process,
    buffers reused as the `Matcher` does across frames).
Both report the fastest and the median of `--iters` calls after a warm-up (on a shared machine other
work only ever adds time, so the fastest call is the steadier figure; the ratio uses it). "agree" is
the share of pixels both computed where the integer disparities are equal (all differences found so
far were exact cost ties, which the two break differently).

Usage: python3 benches/sad_reference.py [--iters 40] [--window 9] [--ndisp 64]
"""
import argparse
import ctypes
import json
import os
import subprocess
import sys
import tempfile
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
# Installs the peers it needs and provides the shared input and PFM reader.
from disparity_peers import ROOT, cv2, motorcycle_640x480, np, read_pfm  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--iters", type=int, default=40)
    ap.add_argument("--window", type=int, default=9)
    ap.add_argument("--ndisp", type=int, default=64)
    args = ap.parse_args()

    tmp = tempfile.mkdtemp(prefix="sad_reference_")
    lib_path = os.path.join(tmp, "sad_reference.so")
    subprocess.check_call(["cc", "-O3", "-mavx2", "-shared", "-fPIC", "-o", lib_path,
                           os.path.join(ROOT, "benches", "sad_reference.c")])
    subprocess.check_call(["cargo", "build", "--release", "-q", "-p", "slam-disparity", "--example",
                           "disparity_bench"], cwd=ROOT)
    binary = os.path.join(ROOT, "target", "release", "examples", "disparity_bench")

    left, right, _ = motorcycle_640x480()
    h, w = left.shape
    lp, rp, pfm = (os.path.join(tmp, n) for n in ("left.png", "right.png", "ours.pfm"))
    cv2.imwrite(lp, left)
    cv2.imwrite(rp, right)

    lib = ctypes.CDLL(lib_path)
    u8p = ctypes.POINTER(ctypes.c_uint8)
    lib.sad_avx2.argtypes = [u8p, u8p, ctypes.c_int, ctypes.c_int, ctypes.c_int, ctypes.c_int,
                             ctypes.POINTER(ctypes.c_int16)]
    c_disp = np.empty((h, w), dtype=np.int16)
    call = lambda: lib.sad_avx2(left.ctypes.data_as(u8p), right.ctypes.data_as(u8p), w, h, args.ndisp,
                                args.window, c_disp.ctypes.data_as(ctypes.POINTER(ctypes.c_int16)))
    if call() != 0:
        sys.exit("sad_avx2 refused the arguments")
    times = []
    for _ in range(args.iters):
        t = time.perf_counter()
        call()
        times.append((time.perf_counter() - t) * 1e3)
    c_min, c_med = min(times), sorted(times)[len(times) // 2]

    out = subprocess.check_output([binary, "--left", lp, "--right", rp, "--raw", "--threads", "1",
                                   "--num-disparities", str(args.ndisp), "--window", str(args.window),
                                   "--iters", str(args.iters), "--pfm", pfm]).decode()
    ours = json.loads(out.strip().splitlines()[-1])
    d = read_pfm(pfm)
    both = np.isfinite(d) & (c_disp >= 0)
    agree = 100.0 * np.mean(d[both] == c_disp[both]) if both.any() else float("nan")

    print(f"Motorcycle {w}x{h}, {args.ndisp} disparities, window {args.window}, raw SAD, 1 thread, "
          f"{args.iters} calls")
    print("| kernel | fastest ms | median ms | ours / C (fastest) | agree |")
    print("|---|---|---|---|---|")
    print(f"| hand-written AVX2 C (cc -O3 -mavx2) | {c_min:.2f} | {c_med:.2f} | 1.00x | |")
    print(f"| slam-disparity raw ({ours['path']}) | {ours['min_ms']:.2f} | {ours['ms_per_frame']:.2f} | "
          f"{ours['min_ms'] / c_min:.2f}x | {agree:.2f} % of {both.sum()} px |")


if __name__ == "__main__":
    main()
