#!/usr/bin/env bash
# The slam-disparity tests (the NEON kernels against the scalar reference, Middlebury accuracy,
# synthetic shifts) cross-compiled for aarch64 and run under user-mode QEMU, for x86-64 machines
# without an ARM board. Not part of CI (it needs a cross toolchain). On Debian/Ubuntu:
#   rustup target add aarch64-unknown-linux-gnu
#   apt-get install gcc-aarch64-linux-gnu libc6-dev-arm64-cross qemu-user
# Timings under emulation mean nothing; results must be bit-identical to the x86 ones.
set -euo pipefail
cd "$(dirname "$0")/.."
export SLAM_DATA="${SLAM_DATA:-$(cd .. && pwd)/shared/data}"
export CARGO_TARGET_AARCH64_UNKNOWN_LINUX_GNU_LINKER="${CARGO_TARGET_AARCH64_UNKNOWN_LINUX_GNU_LINKER:-aarch64-linux-gnu-gcc}"
export CARGO_TARGET_AARCH64_UNKNOWN_LINUX_GNU_RUNNER="${CARGO_TARGET_AARCH64_UNKNOWN_LINUX_GNU_RUNNER:-qemu-aarch64 -L /usr/aarch64-linux-gnu}"
export CC_aarch64_unknown_linux_gnu="${CC_aarch64_unknown_linux_gnu:-aarch64-linux-gnu-gcc}"
cargo test --release --locked -p slam-disparity --target aarch64-unknown-linux-gnu "$@"
