#!/usr/bin/env bash
# The whole test suite: formatting, lints, every Rust test (real data read from $SLAM_DATA,
# default ../shared/data), docs, that the benches still compile, the Python wheel's tests and
# the read-back of our ROS 2 bags by the official Python MCAP readers. CI runs exactly this.
set -euo pipefail
cd "$(dirname "$0")/.."
export SLAM_DATA="${SLAM_DATA:-$(cd .. && pwd)/shared/data}"
export CARGO_TERM_COLOR="${CARGO_TERM_COLOR:-never}"
step() { printf '\n==> %s\n' "$*"; }

step "rustfmt"
cargo fmt --all -- --check
step "clippy (all targets, warnings are errors)"
cargo clippy --workspace --all-targets --locked -- -D warnings
step "tests"
cargo test --workspace --locked
step "docs"
RUSTDOCFLAGS="-D warnings" cargo doc --workspace --no-deps --locked --quiet
step "benches compile"
cargo bench --workspace --no-run --locked --quiet
step "python: the slam_rs wheel (pytest)"
bash bindings/python/run-tests.sh
step "python: our ROS 2 bags read back by the official mcap / mcap-ros2 readers"
bindings/python/.venv/bin/python -m pip install -q --disable-pip-version-check mcap mcap-ros2-support
bindings/python/.venv/bin/python -m pytest -q tests/python
