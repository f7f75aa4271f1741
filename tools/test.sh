#!/usr/bin/env bash
# Installs the system packages (Debian 12, as root) and runs the test suite
# on lavapipe with the Khronos validation layer on (every GPU test fails on
# any validation error or warning).
set -euo pipefail
cd "$(dirname "$0")/.."
bash tools/setup.sh
export PATH="$HOME/.cargo/bin:$PATH"
# Two llvmpipe threads per context; tests run two at a time.
export RUST_TEST_THREADS="${RUST_TEST_THREADS:-2}"
start=$(date +%s)
cargo build --release --locked --all-targets
cargo test --release --locked
echo "tools/test.sh: suite finished in $(( $(date +%s) - start )) s"
