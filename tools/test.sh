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
log="$(mktemp)"
set +e
cargo test --release --locked 2>&1 | tee "$log"
status=${PIPESTATUS[0]}
set -e
passed=$(awk '/^test result:/ { for (i = 1; i <= NF; i++) if ($(i+1) ~ /^passed/) s += $i } END { print s + 0 }' "$log")
failed=$(awk '/^test result:/ { for (i = 1; i <= NF; i++) if ($(i+1) ~ /^failed/) s += $i } END { print s + 0 }' "$log")
rm -f "$log"
echo "tools/test.sh: suite finished in $(( $(date +%s) - start )) s"
echo "${passed:-0} passed, ${failed:-0} failed"
exit "$status"
