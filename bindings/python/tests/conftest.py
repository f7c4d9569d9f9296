"""Shared fixtures: repository paths, the shared real data, the `slam-rs` CLI and PFM reading."""

import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

BINDINGS = Path(__file__).resolve().parents[1]
REPO_ROOT = BINDINGS.parents[1]


def data_root() -> Path:
    """SLAM_DATA, default <repo root>/../shared/data."""
    return Path(os.environ.get("SLAM_DATA", REPO_ROOT.parent / "shared" / "data"))


def require_data(*parts: str) -> Path:
    """The shared-data path, or skip (fail under CI=true) when it is absent."""
    path = data_root().joinpath(*parts)
    if not path.exists():
        reason = f"shared data {path} is absent (set SLAM_DATA)"
        if os.environ.get("CI") == "true":
            pytest.fail(reason)
        pytest.skip(reason)
    return path


@pytest.fixture(scope="session")
def cli():
    """Runs `cargo run --release -q -- ARGS` from the repository root; returns stdout."""

    def run(*args: str) -> str:
        cmd = ["cargo", "run", "--release", "-q", "--bin", "slam-rs", "--", *map(str, args)]
        done = subprocess.run(cmd, cwd=REPO_ROOT, capture_output=True, text=True, timeout=1800)
        if done.returncode != 0:
            raise AssertionError(f"{' '.join(cmd)} failed ({done.returncode}):\n{done.stderr}")
        return done.stdout

    def run_json(*args: str) -> dict:
        return json.loads(run(*args, "--json"))

    run.json = run_json
    return run


def read_pfm(path) -> np.ndarray:
    """A single-channel PFM as an (H, W) float32 array, top row first."""
    raw = Path(path).read_bytes()
    tokens, pos = [], 0
    while len(tokens) < 4:
        while raw[pos : pos + 1].isspace():
            pos += 1
        start = pos
        while not raw[pos : pos + 1].isspace():
            pos += 1
        tokens.append(raw[start:pos].decode())
    pos += 1
    assert tokens[0] == "Pf"
    w, h, scale = int(tokens[1]), int(tokens[2]), float(tokens[3])
    dtype = "<f4" if scale < 0 else ">f4"
    data = np.frombuffer(raw, dtype=dtype, count=w * h, offset=pos).reshape(h, w)
    return np.flipud(data).astype(np.float32)


def write_ascii_ply(path, points: np.ndarray) -> None:
    """Writes an (N, 3) array as an ASCII PLY with float vertices (independent of slam_rs)."""
    with open(path, "w") as f:
        f.write(f"ply\nformat ascii 1.0\nelement vertex {len(points)}\n")
        f.write("property float x\nproperty float y\nproperty float z\nend_header\n")
        for p in points:
            f.write(f"{p[0]:.9g} {p[1]:.9g} {p[2]:.9g}\n")


def rotation(axis, angle_rad: float) -> np.ndarray:
    """Rodrigues rotation matrix."""
    a = np.asarray(axis, dtype=np.float64)
    a = a / np.linalg.norm(a)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(angle_rad) * k + (1 - np.cos(angle_rad)) * (k @ k)


def rigid(axis, angle_rad: float, t) -> np.ndarray:
    """A 4x4 rigid transform."""
    m = np.eye(4)
    m[:3, :3] = rotation(axis, angle_rad)
    m[:3, 3] = t
    return m


def structured_cloud(n: int, seed: int = 0) -> np.ndarray:
    """A non-degenerate scene: a floor, two walls and a box, with millimetre noise (metres)."""
    rng = np.random.default_rng(seed)
    k = n // 4
    floor = np.c_[rng.uniform(-3, 3, k), np.full(k, 1.0), rng.uniform(1, 7, k)]
    wall = np.c_[rng.uniform(-3, 3, k), rng.uniform(-1.5, 1.0, k), np.full(k, 7.0)]
    side = np.c_[np.full(k, -3.0), rng.uniform(-1.5, 1.0, k), rng.uniform(1, 7, k)]
    m = n - 3 * k
    box = rng.uniform([0.5, 0.2, 3.0], [1.3, 1.0, 3.8], (m, 3))
    face = rng.integers(0, 3, m)
    box[face == 0, 0] = 0.5
    box[face == 1, 1] = 0.2
    box[face == 2, 2] = 3.0
    pts = np.vstack([floor, wall, side, box])
    return pts + rng.normal(0, 0.001, pts.shape)
