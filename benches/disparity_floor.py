#!/usr/bin/env python3
"""How precise can window matching be on our synthetic frames? Ours, OpenCV and two reference floors.

Renders a `slam-sim` preset (`slam-rs simulate`, default frontal, 12 frames, 640x480) with exact
disparities, then scores on frames 0, 5 and 10:
  * ours: `slam-rs disparity` with the pipeline's matcher (window 9, x-Sobel prefilter clipped at 31,
    equiangular subpixel, full validation; 128 disparities);
  * OpenCV StereoBM (window 9, its default x-Sobel prefilter clipped at 31) and StereoSGBM (window 5,
    full 8-path mode);
  * two reference floors on the grey images, each refining our integer winner (so they score the
    same pixels): plain SAD over a 9x9 window with the equiangular fit, and SAD of the right image
    shifted in steps of 0.05 px (linear interpolation, +-0.5 px around ours) with a parabola through
    the three best steps, i.e. the window cost minimised over continuous shifts (also on the grey
    before its rounding to 8 bits, which every matcher here is given);
  * the same continuous search over a window slanted by the disparity plane (the disparity at
    window pixel (i, j) is d + gx i + gy j), with the exact slopes and with slopes fitted to our
    disparities over 15x15 pixels (on every third pixel along both axes, for time).
Errors are matched minus exact disparity on the pixels each method keeps, inliers within 0.5 px;
"fronto-parallel" pixels are those whose exact disparity changes by less than 0.02 px per pixel along
both image axes, "x-slanted" those where it changes by more than 0.05 px per pixel along the rows
(walls seen at a grazing angle).

Usage: python3 benches/disparity_floor.py [--preset frontal] [--noise 0] [--sim DIR]
Needs a release build (cargo build --release); pip-installs opencv-python-headless.
"""
import argparse
import os
import subprocess
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
# Installs OpenCV when missing and provides the PFM reader.
from disparity_peers import ROOT, cv2, np, read_pfm  # noqa: E402

BIN = os.path.join(ROOT, "target", "release", "slam-rs")
FRAMES = ["000000", "000005", "000010"]
WINDOW = 9


def ours(folder, frame, out_dir):
    pfm = os.path.join(out_dir, "ours.pfm")
    subprocess.check_call([BIN, "disparity", f"{folder}/image_l/{frame}.png", f"{folder}/image_r/{frame}.png",
                           "--out", os.path.join(out_dir, "ours.png"), "--pfm", pfm, "--num-disparities", "128"],
                          stdout=subprocess.DEVNULL)
    d = read_pfm(pfm).astype(np.float64)
    d[~np.isfinite(d)] = np.nan
    return d


def opencv(matcher, left, right):
    d = matcher.compute(left, right).astype(np.float64) / 16.0
    d[d <= 0] = np.nan
    return d


def window_sad(left, right_shifted):
    return cv2.boxFilter(np.abs(left - right_shifted), -1, (WINDOW, WINDOW), normalize=False,
                         borderType=cv2.BORDER_REPLICATE)


def shifted(right, disparity):
    """The right image sampled at x - disparity (one shift for the whole image), linear interpolation,
    edges replicated."""
    n = int(np.floor(disparity))
    f = np.float32(disparity - n)
    w = right.shape[1]
    cols = np.clip(np.arange(w) - n, 0, w - 1)
    before = np.clip(cols - 1, 0, w - 1)
    return (1 - f) * right[:, cols] + f * right[:, before]


def refined(left, right, start, step, radius, fit):
    """Per pixel, the disparity level (multiples of `step`) within `radius` of `start` whose 9x9 SAD is
    least, refined by `fit` through its two neighbouring levels' costs. Every window compares the
    whole window at one shift, as a block matcher does."""
    finite = np.isfinite(start)
    centre = np.where(finite, start, -1e9)
    lo = np.nanmin(start) - radius - step
    hi = np.nanmax(start) + radius + step
    levels = np.arange(np.floor(lo / step), np.ceil(hi / step) + 1) * step
    shape = left.shape
    best = np.full(shape, np.inf, np.float32)
    best_level = np.full(shape, np.nan)
    best_index = np.full(shape, -2)
    before = np.full(shape, np.inf, np.float32)
    after = np.full(shape, np.inf, np.float32)
    prev = np.full(shape, np.inf, np.float32)
    for i, level in enumerate(levels):
        cost = window_sad(left, shifted(right, level))
        follows = best_index == i - 1
        after[follows] = cost[follows]
        better = (np.abs(level - centre) <= radius) & (cost < best)
        best[better], best_level[better], best_index[better], before[better] = cost[better], level, i, prev[better]
        prev = cost
    ok = finite & np.isfinite(before) & np.isfinite(after)
    return np.where(ok, best_level + fit(before, best, after) * step, np.nan)


def equiangular(cm, c0, cp):
    den = np.maximum(cm - c0, cp - c0)
    return np.clip((cm - cp) / (2 * np.maximum(den, 1e-9)), -0.5, 0.5)


def parabola(cm, c0, cp):
    den = cm + cp - 2 * c0
    return np.clip((cm - cp) / (2 * np.maximum(den, 1e-9)), -0.5, 0.5)


def integer_floor(left, right, start):
    """SAD at integer disparities within 1 px of our integer winner, refined by the equiangular fit."""
    return refined(left, right, np.round(start), 1.0, 1.0, equiangular)


def continuous_floor(left, right, start):
    """SAD over shifts in steps of 0.05 px within 0.5 px of ours, parabola through the best three."""
    return refined(left, right, start, 0.05, 0.5, parabola)


def plane_slopes(disparity, radius=7):
    """Least-squares slopes (px of disparity per px along x and y) of the valid disparities in the
    (2 radius + 1)^2 window around every pixel; 0 where fewer than half of the window is valid."""
    valid = np.isfinite(disparity).astype(np.float64)
    d = np.where(valid > 0, disparity, 0.0)
    ys, xs = np.mgrid[0:d.shape[0], 0:d.shape[1]].astype(np.float64)
    size = 2 * radius + 1
    mean = lambda a: cv2.boxFilter(a, -1, (size, size), normalize=True, borderType=cv2.BORDER_REPLICATE)
    n = mean(valid)
    m = lambda a: mean(valid * a) / np.maximum(n, 1e-9)
    mx, my, md = m(xs), m(ys), m(d)
    sxx, syy, sxy = m(xs * xs) - mx * mx, m(ys * ys) - my * my, m(xs * ys) - mx * my
    sxd, syd = m(xs * d) - mx * md, m(ys * d) - my * md
    det = np.maximum(sxx * syy - sxy * sxy, 1e-9)
    gx, gy = (syy * sxd - sxy * syd) / det, (sxx * syd - sxy * sxd) / det
    few = n < 0.5
    gx[few], gy[few] = 0.0, 0.0
    return gx, gy


def slanted_floor(left, right, start, gx, gy, grid=3):
    """SAD over a 9x9 window warped by the disparity plane (slopes gx, gy), minimised over shifts of
    0.05 px within 0.5 px of `start`, parabola through the best three; every `grid`-th pixel."""
    h, w = left.shape
    half = WINDOW // 2
    ys, xs = np.mgrid[half:h - half:grid, half:w - half:grid]
    ys, xs = ys.ravel(), xs.ravel()
    keep = np.isfinite(start[ys, xs])
    ys, xs = ys[keep], xs[keep]
    dj, di = np.mgrid[-half:half + 1, -half:half + 1]
    di, dj = di.ravel(), dj.ravel()
    out = np.full(start.shape, np.nan)
    steps = np.linspace(-0.5, 0.5, 21)
    for c in range(0, len(ys), 20000):
        y, x = ys[c:c + 20000, None], xs[c:c + 20000, None]
        rows = y + dj[None]
        window = left[rows, x + di[None]]
        centre = start[y, x] + gx[y, x] * di[None] + gy[y, x] * dj[None]
        costs = []
        for s in steps:
            xr = x + di[None] - centre - s
            x0 = np.floor(xr)
            f = xr - x0
            x0 = np.clip(x0.astype(int), 0, w - 2)
            costs.append(np.abs(window - ((1 - f) * right[rows, x0] + f * right[rows, x0 + 1])).sum(1))
        costs = np.stack(costs)
        best = np.clip(np.argmin(costs, axis=0), 1, len(steps) - 2)
        k = np.arange(len(best))
        off = parabola(costs[best - 1, k], costs[best, k], costs[best + 1, k]) * (steps[1] - steps[0])
        out[y[:, 0], x[:, 0]] = start[y[:, 0], x[:, 0]] + steps[best] + off
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--preset", default="frontal")
    ap.add_argument("--noise", type=float, default=0.0, help="image noise of the rendering, grey levels")
    ap.add_argument("--sim", help="an existing `slam-rs simulate` folder instead of rendering one")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        folder = args.sim
        if folder is None:
            folder = os.path.join(tmp, "sim")
            subprocess.check_call([BIN, "simulate", args.preset, "--out", folder, "--frames", "12",
                                   "--noise", str(args.noise)], stdout=subprocess.DEVNULL)
        bm = cv2.StereoBM_create(numDisparities=128, blockSize=9)
        sgbm = cv2.StereoSGBM_create(minDisparity=0, numDisparities=128, blockSize=5, P1=8 * 25, P2=32 * 25,
                                     uniquenessRatio=10, mode=cv2.STEREO_SGBM_MODE_HH)
        errors = {}
        for frame in FRAMES:
            left8 = cv2.imread(f"{folder}/image_l/{frame}.png", cv2.IMREAD_GRAYSCALE)
            right8 = cv2.imread(f"{folder}/image_r/{frame}.png", cv2.IMREAD_GRAYSCALE)
            left, right = left8.astype(np.float32), right8.astype(np.float32)
            # Luma before rounding to 8 bits (BT.601 weights, as the 8-bit grey).
            fine_grey = lambda side: cv2.imread(f"{folder}/{side}/{frame}.png").astype(np.float32) @ np.float32(
                [0.114, 0.587, 0.299])
            left_f, right_f = fine_grey("image_l"), fine_grey("image_r")
            exact = read_pfm(f"{folder}/disp_l/{frame}.pfm").astype(np.float64)
            exact[~np.isfinite(exact)] = np.nan
            gx, gy = np.gradient(exact, axis=1), np.gradient(exact, axis=0)
            flat = (np.abs(gx) < 0.02) & (np.abs(gy) < 0.02)
            slanted = np.abs(gx) > 0.05
            matched = ours(folder, frame, tmp)
            results = [
                ("ours (slam-rs disparity)", matched),
                ("OpenCV StereoBM 9", opencv(bm, left8, right8)),
                ("OpenCV StereoSGBM 5", opencv(sgbm, left8, right8)),
                ("SAD 9, integer + equiangular", integer_floor(left, right, matched)),
                ("SAD 9, continuous shift", continuous_floor(left, right, matched)),
                ("SAD 9, continuous shift, unrounded grey", continuous_floor(left_f, right_f, matched)),
                ("SAD 9 slanted by the exact slopes, continuous shift", slanted_floor(left, right, matched, gx, gy)),
                ("SAD 9 slanted by slopes fitted to ours (15x15), continuous shift",
                 slanted_floor(left, right, matched, *plane_slopes(matched))),
            ]
            for name, d in results:
                e = d - exact
                keep = np.isfinite(e) & (np.abs(e) < 0.5)
                acc = errors.setdefault(name, {"all": [], "flat": [], "slanted": [], "kept": 0, "total": 0})
                acc["all"].append(e[keep])
                acc["flat"].append(e[keep & flat])
                acc["slanted"].append(e[keep & slanted])
                acc["kept"] += int(keep.sum())
                acc["total"] += int(np.isfinite(exact).sum())
        source = args.sim or f"{args.preset}, noise {args.noise:g}"
        print(f"{source}: frames {', '.join(FRAMES)}; error = matched - exact, inliers within 0.5 px")
        print("| matcher | inliers kept (% of pixels with a surface) | RMS px | fronto-parallel RMS px | x-slanted mean px |")
        print("|---|---|---|---|---|")
        for name, acc in errors.items():
            rms = lambda key: float(np.sqrt(np.mean(np.concatenate(acc[key]) ** 2)))
            mean_slanted = float(np.mean(np.concatenate(acc["slanted"])))
            print(f"| {name} | {100.0 * acc['kept'] / max(acc['total'], 1):.1f} | {rms('all'):.4f} | "
                  f"{rms('flat'):.4f} | {mean_slanted:+.4f} |")


if __name__ == "__main__":
    main()
