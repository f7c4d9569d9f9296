"""Register two point clouds held as numpy arrays, the way Open3D users hold them.

Run: python examples/python/register_open3d_style.py   (needs the slam_rs wheel: see
bindings/python/README.md). Builds a scene (floor, walls, a box), moves a copy by a known
transform, and recovers it with GICP, point-to-plane and the original point-to-point + HSI.
"""

import numpy as np

import slam_rs


def make_scene(n: int, rng: np.random.Generator):
    """(N, 3) float64 points and (N, 3) float colours in [0, 1], as Open3D stores them."""
    k = n // 4
    floor = np.c_[rng.uniform(-3, 3, k), np.full(k, 1.0), rng.uniform(1, 7, k)]
    wall = np.c_[rng.uniform(-3, 3, k), rng.uniform(-1.5, 1.0, k), np.full(k, 7.0)]
    side = np.c_[np.full(k, -3.0), rng.uniform(-1.5, 1.0, k), rng.uniform(1, 7, k)]
    box = rng.uniform([0.5, 0.2, 3.0], [1.3, 1.0, 3.8], (n - 3 * k, 3))
    box[:, 2] = np.where(rng.random(len(box)) < 0.5, 3.0, box[:, 2])
    points = np.vstack([floor, wall, side, box]) + rng.normal(0, 0.002, (n, 3))
    colors = np.clip(0.5 + 0.5 * np.sin(points * [1.3, 2.1, 0.7]), 0, 1)
    return points, colors


def transform_from(rotvec_deg, translation) -> np.ndarray:
    """A 4x4 rigid transform from a rotation vector (degrees) and a translation (metres)."""
    theta = np.radians(np.linalg.norm(rotvec_deg))
    axis = np.asarray(rotvec_deg, float) / max(np.linalg.norm(rotvec_deg), 1e-12)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    t = np.eye(4)
    t[:3, :3] = np.eye(3) + np.sin(theta) * k + (1 - np.cos(theta)) * k @ k
    t[:3, 3] = translation
    return t


def main():
    rng = np.random.default_rng(0)
    target_xyz, target_rgb = make_scene(80_000, rng)
    true_T = transform_from([1.0, 3.0, 0.5], [0.20, -0.05, 0.15])  # T_target_source
    inv = np.linalg.inv(true_T)
    source_xyz = target_xyz @ inv[:3, :3].T + inv[:3, 3]

    # Like o3d.geometry.PointCloud(): points and float colours from numpy.
    source = slam_rs.PointCloud(source_xyz, colors=target_rgb)
    target = slam_rs.PointCloud(target_xyz, colors=target_rgb)
    print(source, target)

    for method, extra in [("gicp", {}), ("plane", {}), ("svd", {"hsi": True})]:
        reg = slam_rs.register(source, target, init=np.eye(4), method=method, voxel=0.05,
                               max_correspondence=0.5, **extra)
        delta = np.linalg.inv(reg.transform) @ true_T
        angle = np.degrees(np.arccos(np.clip((np.trace(delta[:3, :3]) - 1) / 2, -1, 1)))
        print(f"{method:5s} fitness {reg.fitness:.3f}  rmse {reg.rmse * 1000:.2f} mm  "
              f"{reg.iterations:2d} it  error {np.linalg.norm(delta[:3, 3]) * 1000:.2f} mm / {angle:.3f} deg  "
              f"reliable={reg.is_reliable}")

    reg = slam_rs.register(source, target, method="gicp", voxel=0.05)
    aligned = source.transformed(reg.transform)  # like source.transform(T) in Open3D
    print("T_target_source =\n", np.array2string(reg.transform, precision=5, suppress_small=True))
    print("mean distance after alignment:", float(np.abs(aligned.points - target.points).mean()))


if __name__ == "__main__":
    main()
