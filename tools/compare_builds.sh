#!/usr/bin/env bash
# First-frame and steady-frame times of two rtvg builds, alternating run by
# run on the same machine (lavapipe's speed varies 2-3x between machines and
# with load, so only runs alternated in one session compare):
#   tools/compare_builds.sh OLD_RTVG NEW_RTVG [RUNS] [SCENE ...]
# Each run is a fresh process (`rtvg render`), so its first frame includes
# every pipeline compile; the steady frame is rtvg render's median frame.
# Default scenes: the built-in scene, bonsai, and the head CT lit through a
# deep shadow map (the last two need RTVG_DATA, the folder holding
# bonsai.nrrd and vhf_head_ct.nrrd; skipped without it). Prints the median
# of RUNS (default 3) per build and scene, and new / old.
# Cold by default: every run starts with an empty driver pipeline cache
# (RTVG_PIPELINE_CACHE) and an empty Mesa shader cache
# (MESA_SHADER_CACHE_DIR, where lavapipe keeps what it compiled). WARM=1
# gives each build its own two caches, filled by one untimed run first.
# SIZE (default 256x256) sets the image.
set -euo pipefail
old=${1:?usage: compare_builds.sh OLD_RTVG NEW_RTVG [RUNS] [SCENE ...]}
new=${2:?usage: compare_builds.sh OLD_RTVG NEW_RTVG [RUNS] [SCENE ...]}
runs=${3:-3}
shift $(( $# >= 3 ? 3 : $# ))
cd "$(dirname "$0")/.."
scenes=("$@")
if [ "${#scenes[@]}" -eq 0 ]; then
  scenes=(default)
  if [ -n "${RTVG_DATA:-}" ] && [ -f "$RTVG_DATA/bonsai.nrrd" ]; then
    scenes+=(tools/scenes/bonsai.toml)
  fi
  if [ -n "${RTVG_DATA:-}" ] && [ -f "$RTVG_DATA/vhf_head_ct.nrrd" ]; then
    scenes+=(tools/scenes/vhf_head_ct_dsm.toml)
  fi
fi
size=${SIZE:-256x256}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
median() { sort -g | awk '{ a[NR] = $1 } END { print (NR % 2) ? a[(NR + 1) / 2] : (a[NR / 2] + a[NR / 2 + 1]) / 2 }'; }
printf '%-32s %-5s %12s %12s\n' scene build "first ms" "frame ms"
for sc in "${scenes[@]}"; do
  args=(render --size "$size" -o "$tmp/out.png")
  [ "$sc" != default ] && args+=("$sc")
  : >"$tmp/old"; : >"$tmp/new"
  for ((i = 0; i < runs; i++)); do
    for which in old new; do
      bin=$old; [ "$which" = new ] && bin=$new
      if [ "${WARM:-0}" = 1 ]; then
        export RTVG_PIPELINE_CACHE="$tmp/cache-$which" MESA_SHADER_CACHE_DIR="$tmp/mesa-$which"
        [ "$i" -eq 0 ] && "$bin" "${args[@]}" >/dev/null 2>&1
      else
        rm -rf "$tmp/cache" "$tmp/mesa"
        export RTVG_PIPELINE_CACHE="$tmp/cache" MESA_SHADER_CACHE_DIR="$tmp/mesa"
      fi
      line=$("$bin" "${args[@]}" 2>&1 | grep -m1 'first frame' || true)
      first=$(sed -E 's/.*first frame ([0-9.]+) ms.*/\1/' <<<"$line")
      frame=$(sed -E 's/.*, frame ([0-9.]+) ms.*/\1/' <<<"$line")
      [ -n "$line" ] || { echo "$which build failed on $sc" >&2; exit 1; }
      echo "$first $frame" >>"$tmp/$which"
    done
  done
  for which in old new; do
    f=$(cut -d' ' -f1 "$tmp/$which" | median)
    s=$(cut -d' ' -f2 "$tmp/$which" | median)
    printf '%-32s %-5s %12.1f %12.1f\n' "$(basename "$sc")" "$which" "$f" "$s"
    eval "${which}_f=$f ${which}_s=$s"
  done
  awk -v a="$old_f" -v b="$new_f" -v c="$old_s" -v d="$new_s" -v s="$(basename "$sc")" \
    'BEGIN { printf "%-32s new/old: first frame %.2fx, frame %.2fx\n", s, b / a, d / c }'
done
