#!/usr/bin/env bash
# Issue 15's pictures: the head CT (tools/scenes/vhf_head_ct_dsm.toml, bone
# lit from above the forehead) through a deep shadow map, the shadow
# volume and half-angle slicing, and the CPU reference with exact f64
# shadow rays, at one size; then `rtvg bench` for each method at the
# scene's step (error against the same reference, ms per frame, and for
# the map ms per build and bytes). Writes target/dsm-compare/*.png and
# prints each render's lines.
# Usage: RTVG_DATA=/path/to/volumes tools/dsm_compare.sh [SIZE] [REF_STEP]
set -euo pipefail
cd "$(dirname "$0")/.."
size=${1:-128x128}
ref_step=${2:-0.25}
out=target/dsm-compare
mkdir -p "$out"
rtvg=target/release/rtvg
[ -x "$rtvg" ] || cargo build --release
: "${RTVG_DATA:?set RTVG_DATA to the folder holding vhf_head_ct.nrrd (see tools/fetch-data.sh)}"
scene=tools/scenes/vhf_head_ct_dsm.toml
for m in deep volume half-angle; do
  "$rtvg" render "$scene" --shadows "$m" --size "$size" -o "$out/$m.png" \
    | grep -E "^rendered|deep shadow map|shadow volume:|half-angle slicing:" | sed "s|^|$m: |"
done
"$rtvg" reference "$scene" --size "$size" --ref-step "$ref_step" -o "$out/reference.png" | sed "s|^|reference: |"
for m in deep volume half-angle; do
  "$rtvg" bench "$scene" --shadows "$m" --size "$size" --steps 0.5 --frames 3 --no-plain \
    --ref-step "$ref_step" | tail -n +3 | sed "s|^|$m: |"
done
