#!/usr/bin/env bash
# The renderer-vs-reference property test over many seeds (tests/property.rs):
#   tools/property_sweep.sh [CASES] [FIRST_SEED]      (default 400 cases from seed 1)
# Prints every case and the pass rate; a failing seed becomes a named test.
set -euo pipefail
cd "$(dirname "$0")/.."
export RTVG_PROPERTY_CASES="${1:-400}" RTVG_PROPERTY_SEED="${2:-1}"
cargo test --release --locked --test suite_render property:: -- --nocapture 2>&1 | grep -E '^(seed|FAIL|property:)|panicked'
