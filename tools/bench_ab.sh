#!/usr/bin/env bash
# Frame time of two rtvg builds in alternating rounds (no timed test
# asserts speed; this is how a change shows it does not slow frames):
#   tools/bench_ab.sh OLD_RTVG NEW_RTVG [ROUNDS] [-- EXTRA BENCH ARGS]
# Each round runs `rtvg bench --no-error --size 256x256` on four scenes
# (the built-in default, bonsai, engine, the head CT with deep shadow maps;
# the last three need RTVG_DATA) with the old build, then the new, and
# prints both; the end is the median frame ms per scene and step and the
# ratio new / old. lavapipe's speed varies between machines and loads:
# compare only within one run.
set -euo pipefail
old=${1:?usage: bench_ab.sh OLD_RTVG NEW_RTVG [ROUNDS] [-- ARGS]}
new=${2:?usage: bench_ab.sh OLD_RTVG NEW_RTVG [ROUNDS] [-- ARGS]}
rounds=${3:-3}
shift $(( $# < 3 ? $# : 3 ))
[ "${1:-}" = "--" ] && shift
cd "$(dirname "$0")/.."
scenes=(default)
if [ -n "${RTVG_DATA:-}" ]; then
  scenes+=(tools/scenes/bonsai.toml tools/scenes/engine.toml tools/scenes/vhf_head_ct_dsm.toml)
fi
log=$(mktemp)
trap 'rm -f "$log"' EXIT
for r in $(seq "$rounds"); do
  for sc in "${scenes[@]}"; do
    for which in old new; do
      bin=$old; [ $which = new ] && bin=$new
      args=(bench --no-error --size 256x256 "$@"); [ "$sc" != default ] && args+=("$sc")
      rows=$("$bin" "${args[@]}" 2>/dev/null | awk '$1 ~ /^[0-9.]+$/ && NF > 5 {printf "%s=%s ", $1, $5}')
      echo "$r $(basename "$sc" .toml) $which $rows" | tee -a "$log"
    done
  done
done
echo "median frame ms (new / old):"
python3 - "$log" <<'PY'
import collections, statistics, sys
d = collections.defaultdict(list)
order = []
for line in open(sys.argv[1]):
    p = line.split()
    for kv in p[3:]:
        k, v = kv.split("=")
        if (p[1], k) not in order:
            order.append((p[1], k))
        d[(p[1], k, p[2])].append(float(v))
for s, k in order:
    o, n = statistics.median(d[(s, k, "old")]), statistics.median(d[(s, k, "new")])
    print(f"  {s:18s} step {k:4s} old {o:7.1f}  new {n:7.1f}  ratio {n / o:.2f}")
PY
