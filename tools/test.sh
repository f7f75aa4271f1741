#!/usr/bin/env bash
# Installs the system packages (Debian 12, as root) and runs the test suite
# on lavapipe with the Khronos validation layer on (every GPU test fails on
# any validation error or warning).
#
# Every test binary runs, even after another failed, each under a time
# limit (RTVG_TEST_TIMEOUT seconds, default 300): a hang is a failure that
# names the binary, not a stuck CI. Under CI the device is pinned to
# lavapipe (RTVG_DEVICE=llvmpipe) unless RTVG_DEVICE says otherwise.
set -euo pipefail
cd "$(dirname "$0")/.."
bash tools/setup.sh
export PATH="$HOME/.cargo/bin:$PATH"
# Two llvmpipe threads per context; tests run two at a time.
export RUST_TEST_THREADS="${RUST_TEST_THREADS:-2}"
if [ -n "${CI:-}" ]; then
  export RTVG_DEVICE="${RTVG_DEVICE:-llvmpipe}"
fi
limit="${RTVG_TEST_TIMEOUT:-300}"
# The driver's pipeline cache of everything the tests run (the binary's
# runs included) lives under target/, not in the user's cache directory.
export RTVG_PIPELINE_CACHE="${RTVG_PIPELINE_CACHE:-$PWD/target/pipeline-cache}"
# Likewise Mesa's shader cache (lavapipe keeps what it compiled there): a
# fresh clone's run starts cold, as on a new machine.
export MESA_SHADER_CACHE_DIR="${MESA_SHADER_CACHE_DIR:-$PWD/target/mesa-shader-cache}"
start=$(date +%s)
cargo build --release --locked --all-targets
built=$(date +%s)
# The test executables, as cargo built them.
# (test harnesses only, in deps/: the rtvg binary is an artifact too.)
mapfile -t bins < <(cargo test --release --locked --no-run --message-format=json 2>/dev/null \
  | grep -o '"executable":"[^"]*"' | cut -d'"' -f4 | grep '/deps/' | sort -u)
if [ "${#bins[@]}" -eq 0 ]; then
  echo "tools/test.sh: no test executables found" >&2
  exit 1
fi
log="$(mktemp)"
# Tests that cannot run here (shared data absent) append a line to this.
export RTVG_SKIP_LOG="$(mktemp)"
status=0
timed_out=()
times=()
for bin in "${bins[@]}"; do
  name=$(basename "$bin")
  echo "     Running $name (limit ${limit} s)"
  t0=$(date +%s)
  set +e
  timeout --kill-after=10 "$limit" "$bin" 2>&1 | tee -a "$log"
  rc=${PIPESTATUS[0]}
  set -e
  times+=("${name%-*} $(( $(date +%s) - t0 )) s")
  if [ "$rc" -eq 124 ] || [ "$rc" -eq 137 ]; then
    echo "tools/test.sh: $name exceeded ${limit} s and was stopped"
    timed_out+=("$name")
    status=1
  elif [ "$rc" -ne 0 ]; then
    status=1
  fi
done
passed=$(awk '/^test result:/ { for (i = 1; i <= NF; i++) if ($(i+1) ~ /^passed/) s += $i } END { print s + 0 }' "$log")
failed=$(awk '/^test result:/ { for (i = 1; i <= NF; i++) if ($(i+1) ~ /^failed/) s += $i } END { print s + 0 }' "$log")
failed=$((failed + ${#timed_out[@]}))
skips=$(cat "$RTVG_SKIP_LOG")
skipped=$(grep -c '^SKIPPED: ' "$RTVG_SKIP_LOG" || true)
rm -f "$log" "$RTVG_SKIP_LOG"
# A skipped test returns early and counts as passed in its harness.
passed=$((passed - skipped))
if [ "${#timed_out[@]}" -gt 0 ]; then
  echo "tools/test.sh: timed out: ${timed_out[*]}"
fi
echo "tools/test.sh: build $(( built - start )) s; per test binary: $(IFS=,; echo "${times[*]}" | sed 's/,/, /g')"
echo "tools/test.sh: suite finished in $(( $(date +%s) - start )) s"
if [ "${skipped:-0}" -gt 0 ]; then
  printf '%s\n' "$skips" | sed 's/^/tools\/test.sh: /'
  echo "${passed:-0} passed, ${failed:-0} failed, ${skipped} skipped"
else
  echo "${passed:-0} passed, ${failed:-0} failed"
fi
exit "$status"
