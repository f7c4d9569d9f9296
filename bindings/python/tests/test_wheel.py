"""The wheel builds (abi3, one per platform) and installs into a fresh virtual environment."""

import os
import subprocess
import sys
import venv
from pathlib import Path

import pytest

from conftest import BINDINGS


@pytest.mark.slow
def test_wheel_installs_into_fresh_venv(tmp_path):
    if os.environ.get("SLAM_RS_SKIP_WHEEL") == "1":
        pytest.skip("SLAM_RS_SKIP_WHEEL=1")
    dist = tmp_path / "dist"
    maturin = Path(sys.executable).with_name("maturin")
    subprocess.run([str(maturin), "build", "--release", "-q", "-o", str(dist)], cwd=BINDINGS, check=True,
                   timeout=1800)
    wheels = list(dist.glob("slam_rs-*.whl"))
    assert len(wheels) == 1 and "abi3" in wheels[0].name, wheels
    env_dir = tmp_path / "venv"
    venv.create(env_dir, with_pip=True)
    py = env_dir / "bin" / "python"
    subprocess.run([str(py), "-m", "pip", "install", "-q", str(wheels[0])], check=True, timeout=900)
    code = (
        "import numpy as np, slam_rs; "
        "c = slam_rs.PointCloud(np.eye(3)); "
        "r = slam_rs.register(np.random.default_rng(0).normal(size=(500, 3)), "
        "np.random.default_rng(0).normal(size=(500, 3)), method='point'); "
        "assert len(c) == 3 and abs(r.transform - np.eye(4)).max() < 1e-9; print('ok', slam_rs.__file__)"
    )
    out = subprocess.run([str(py), "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith("ok") and str(env_dir) in out.stdout
