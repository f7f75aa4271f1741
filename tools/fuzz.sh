#!/usr/bin/env bash
# Fuzzes one parser with cargo-fuzz (libFuzzer; needs a nightly toolchain
# and `cargo install cargo-fuzz`), starting from the committed seed corpus:
#   tools/fuzz.sh TARGET [SECONDS]     targets: see tools/fuzz/Cargo.toml
# New corpus entries go to target/fuzz-corpus/TARGET (merge the interesting
# ones into tools/fuzz/corpus/TARGET); a crash is written to
# tools/fuzz/artifacts/TARGET/ — copy it to tools/fuzz/regressions/TARGET/
# so tests/fuzz_corpus.rs replays it in the suite.
set -euo pipefail
cd "$(dirname "$0")/.."
target=${1:?usage: tools/fuzz.sh TARGET [SECONDS]}
secs=${2:-60}
work="target/fuzz-corpus/$target"
mkdir -p "$work" "tools/fuzz/corpus/$target"
cargo +nightly fuzz run --fuzz-dir tools/fuzz "$target" "$work" "tools/fuzz/corpus/$target" -- \
  -max_total_time="$secs" -rss_limit_mb=2048 -timeout=10 -print_final_stats=1
