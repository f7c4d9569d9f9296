#!/usr/bin/env python3
"""Disparity offset of a KITTI-layout clip, measured against its ground-truth motion.

Matches every frame with `slam-rs disparity` (128 disparities, the pipeline's count), moves
each valid pixel of frame t into frame t + gap with the ground-truth relative pose, and compares
the disparity it should have there with the one matched there. With the right offset (added to
every disparity, as `slam-rs run --disparity-offset` does) the median residual is zero at every
depth. Road pixels (more than 1.2 m below the camera) are reported apart. The last table fits
offset and a translation scale together, as a calibration without ground truth would have to:
a flat valley there means the clip alone cannot tell a disparity offset from a scale error.
Usage: python3 benches/kitti_disparity_offset.py [--data DIR] [--clip kitti/straight_51]
Needs numpy and a release build (cargo build --release).
"""
import argparse, os, subprocess, tempfile

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

def read_pfm(path):
    with open(path, "rb") as f:
        if f.readline().strip() != b"Pf":
            raise ValueError(f"{path}: not a grey PFM")
        w, h = map(int, f.readline().split())
        scale = float(f.readline())
        a = np.frombuffer(f.read(), dtype="<f4" if scale < 0 else ">f4").reshape(h, w)
    a = np.flipud(a).astype(np.float64)
    a[~np.isfinite(a)] = np.nan
    return a

def read_calib(path):
    def floats(tokens):
        out = []
        for tok in tokens:
            try:
                out.append(float(tok))
            except ValueError:
                pass
        return out
    rows = [np.array(v).reshape(3, 4) for v in (floats(l.replace(":", " ").split()) for l in open(path)) if len(v) == 12]
    p0, p1 = rows[0], rows[1]
    return p0[0, 0], p0[0, 2], p0[1, 2], -p1[0, 3]  # fx, cx, cy, fx * baseline

def residuals(disp, poses, cam, gap, offset, scale=1.0, road=None, frames=None):
    fx, cx, cy, fb = cam
    h, w = disp[0].shape
    ys, xs = np.mgrid[0:h, 0:w]
    out_r, out_z, out_road = [], [], []
    for t in frames if frames is not None else range(0, len(disp) - gap, 2):
        if t + gap >= len(disp):
            continue
        d0, d1 = disp[t] + offset, disp[t + gap] + offset
        m = np.isfinite(d0) & (d0 > 15)
        z = fb / d0[m]
        x, y = (xs[m] - cx) * z / fx, (ys[m] - cy) * z / fx
        keep = np.ones_like(z, bool) if road is None else ((y > 1.2) == road)
        rel = np.linalg.inv(poses[t + gap]) @ poses[t]
        rel[:3, 3] *= scale
        q = rel @ np.stack([x[keep], y[keep], z[keep], np.ones(keep.sum())])
        u = np.round(fx * q[0] / q[2] + cx).astype(int)
        v = np.round(fx * q[1] / q[2] + cy).astype(int)
        ok = (q[2] > 1) & (u >= 0) & (u < w) & (v >= 0) & (v < h)
        r = d1[v[ok], u[ok]] - fb / q[2][ok]
        out_r.append(r)
        out_z.append(z[keep][ok])
        out_road.append(y[keep][ok] > 1.2)
    r, z, rd = np.concatenate(out_r), np.concatenate(out_z), np.concatenate(out_road)
    good = np.isfinite(r) & (np.abs(r) < 1.0)
    return r[good], z[good], rd[good]

def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", default=os.environ.get("SLAM_DATA", os.path.join(ROOT, "..", "shared", "data")))
    ap.add_argument("--clip", default=os.path.join("kitti", "straight_51"))
    ap.add_argument("--subpixel", default="equiangular", help="slam-rs disparity --subpixel (intensity: what slam-rs run uses)")
    args = ap.parse_args()
    clip = os.path.join(args.data, args.clip)
    exe = os.path.join(ROOT, "target", "release", "slam-rs")
    cam = read_calib(os.path.join(clip, "calib.txt"))
    poses = [np.vstack([p.reshape(3, 4), [0, 0, 0, 1]]) for p in np.loadtxt(os.path.join(clip, "poses.txt"))]
    names = sorted(os.listdir(os.path.join(clip, "image_l")))[: len(poses)]
    with tempfile.TemporaryDirectory() as tmp:
        disp = []
        for name in names:
            pfm = os.path.join(tmp, name + ".pfm")
            subprocess.check_call([exe, "disparity", os.path.join(clip, "image_l", name), os.path.join(clip, "image_r", name),
                                   "--out", os.path.join(tmp, name), "--pfm", pfm, "--num-disparities", "128",
                                   "--subpixel", args.subpixel],
                                  stdout=subprocess.DEVNULL)
            disp.append(read_pfm(pfm))
    print(f"{len(disp)} frames, fx {cam[0]:.2f}, fx*b {cam[3]:.2f} px m")
    print("\nMedian residual (matched - predicted disparity, px) by depth; offset added to every disparity")
    bins = [(8, 12), (12, 18), (18, 26)]
    print("| gap | offset px | pixels | " + " | ".join(f"{lo}-{hi} m other / road" for lo, hi in bins) + " |")
    print("|---|---|---|" + "---|" * len(bins))
    for gap in (2, 5, 10):
        for offset in (0.0, 0.1, 0.2, 0.3):
            r, z, rd = residuals(disp, poses, cam, gap, offset)
            cells = []
            for lo, hi in bins:
                s = (z >= lo) & (z < hi)
                med = lambda sel: f"{np.median(r[sel]):+.3f}" if sel.sum() > 50 else "-"
                cells.append(f"{med(s & ~rd)} / {med(s & rd)}")
            print(f"| {gap} | {offset:.1f} | {len(r)} | " + " | ".join(cells) + " |")
    print("\nOffset and translation scale fitted together (non-road pixels, gap 4): mean |residual| px")
    scales = (0.97, 0.98, 0.99, 1.0, 1.01, 1.02, 1.03)
    print("| offset px | best scale | mean abs residual at best | at scale 1 |")
    print("|---|---|---|---|")
    frames = range(0, len(disp) - 4, 3)
    for offset in np.arange(-0.2, 0.41, 0.1):
        fits = [(np.mean(np.abs(residuals(disp, poses, cam, 4, offset, s, road=False, frames=frames)[0])), s) for s in scales]
        best = min(fits)
        at_one = dict((s, e) for e, s in fits)[1.0]
        print(f"| {offset:+.1f} | {best[1]:.2f} | {best[0]:.4f} | {at_one:.4f} |")

if __name__ == "__main__":
    main()
