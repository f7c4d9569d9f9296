#!/usr/bin/env bash
# Python tests of the slam_rs wheel: creates/reuses bindings/python/.venv, installs maturin,
# pytest and numpy from PyPI, builds the extension in release (workspace target/ reused) and
# runs pytest. Exits non-zero on any failure. Real data from $SLAM_DATA (default ../shared/data).
set -euo pipefail
cd "$(dirname "$0")"
ROOT="$(cd ../.. && pwd)"
export SLAM_DATA="${SLAM_DATA:-$(cd "$ROOT/.." && pwd)/shared/data}"
PY="${PYTHON:-python3}"
if [ ! -x .venv/bin/python ]; then
    "$PY" -m venv .venv
fi
.venv/bin/python -m pip install -q --disable-pip-version-check "maturin>=1.9.4,<2" pytest numpy
# The CLI the parity tests compare against (same release profile and target dir as the wheel).
(cd "$ROOT" && cargo build --release -q --locked --bin slam-rs)
.venv/bin/maturin develop --release -q --locked
exec .venv/bin/python -m pytest -q "$@"
