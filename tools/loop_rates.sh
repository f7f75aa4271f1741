#!/usr/bin/env bash
# Samples per second of rtvg's bricked ray-casting loop against the plain
# loop (one buffer of voxels, no bricks, no skipping: `rtvg bench-storage`,
# storage-buffer variant), unshaded, on the u8 scenes given (default: the
# u8 volumes of $RTVG_DATA). Rates are of the ray-cast pass alone (the plain
# loop has no other pass): bricked without skipping takes the same samples
# as the plain loop (same grid, same early termination), so its rate is
# the loop's overhead; with skipping, the rate counts samples taken, and
# "effective" multiplies by the samples each one stands for.
#
# Usage: tools/loop_rates.sh [--size WxH] [--step S] [--rounds N] [SCENE.toml ...]
# Needs target/release/rtvg (cargo build --release).
set -euo pipefail
cd "$(dirname "$0")/.."
size=512x512
step=0.5
rounds=3
scenes=()
while [ $# -gt 0 ]; do
    case "$1" in
        --size) size=$2; shift 2 ;;
        --step) step=$2; shift 2 ;;
        --rounds) rounds=$2; shift 2 ;;
        -h|--help) sed -n 2,12p "$0"; exit 0 ;;
        *) scenes+=("$1"); shift ;;
    esac
done
if [ ${#scenes[@]} -eq 0 ]; then
    scenes=(tools/scenes/ironprot.toml tools/scenes/engine.toml tools/scenes/bonsai.toml)
fi
bin=target/release/rtvg
[ -x "$bin" ] || { echo "loop_rates: $bin missing: run cargo build --release" >&2; exit 1; }
export RTVG_DATA=${RTVG_DATA:-../shared/data}
median() { sort -g | awk '{v[NR]=$1} END {print (NR%2) ? v[(NR+1)/2] : (v[NR/2]+v[NR/2+1])/2}'; }
printf '%-14s %12s %14s %9s %14s %9s %10s %12s\n' scene "plain M/s" "bricked M/s" ratio "skipping M/s" ratio "eff/taken" "effective M/s"
for sc in "${scenes[@]}"; do
    name=$(basename "$sc" .toml)
    : > /tmp/loop_rates.$$.p; : > /tmp/loop_rates.$$.b; : > /tmp/loop_rates.$$.s; : > /tmp/loop_rates.$$.e
    for _ in $(seq "$rounds"); do
        # Alternate the two programs within each round (noisy shared machine).
        "$bin" bench-storage "$sc" --frames 3 --size "$size" --step "$step" --shading false 2>/dev/null \
            | awk '/storage buffer/ {for (i = 1; i <= NF; i++) if ($i == "samples/s") print $(i-2)}' >> /tmp/loop_rates.$$.p
        "$bin" bench "$sc" --steps "$step" --no-error --no-preint --frames 3 --warmup 1 --size "$size" --shading false 2>/dev/null \
            | awk -v b=/tmp/loop_rates.$$.b -v s=/tmp/loop_rates.$$.s -v e=/tmp/loop_rates.$$.e \
                '$2 == "no" && $3 == "no" {print $11 / $8 * 1000 >> b}
                 $2 == "no" && $3 == "yes" {print $11 / $8 * 1000 >> s; print $4 >> e}'
    done
    p=$(median < /tmp/loop_rates.$$.p); b=$(median < /tmp/loop_rates.$$.b)
    s=$(median < /tmp/loop_rates.$$.s); e=$(median < /tmp/loop_rates.$$.e)
    awk -v n="$name" -v p="$p" -v b="$b" -v s="$s" -v e="$e" 'BEGIN {
        printf "%-14s %12.1f %14.1f %8.0f%% %14.1f %8.0f%% %10.2f %12.1f\n", n, p, b, 100 * b / p, s, 100 * s / p, e, s * e }'
done
rm -f /tmp/loop_rates.$$.*
