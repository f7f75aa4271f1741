#!/usr/bin/env bash
# Issue 15's pictures: the head CT (tools/scenes/vhf_head_ct_dsm.toml, bone
# lit from above the forehead) through a deep shadow map, the shadow
# volume and half-angle slicing, unshadowed, and the CPU reference with
# exact f64 shadow rays, at one size; then each image's error against the
# reference (tools/exr_diff.rs). Writes target/dsm-compare/METHOD/head.png
# and head.exr and prints each render's lines and the errors.
# Usage: RTVG_DATA=/path/to/volumes tools/dsm_compare.sh [SIZE] [REF_STEP]
set -euo pipefail
cd "$(dirname "$0")/.."
size=${1:-256x256}
ref_step=${2:-0.25}
out=target/dsm-compare
rtvg=target/release/rtvg
[ -x "$rtvg" ] || cargo build --release
cargo build --release --example exr_diff -q
: "${RTVG_DATA:?set RTVG_DATA to the folder holding vhf_head_ct.nrrd (see tools/fetch-data.sh)}"
scene=tools/scenes/vhf_head_ct_dsm.toml
for m in deep volume half-angle none; do
  mkdir -p "$out/$m"
  for ext in png exr; do
    "$rtvg" render "$scene" --shadows "$m" --size "$size" -o "$out/$m/head.$ext" \
      | grep -E "^rendered|deep shadow map|shadow volume:|half-angle slicing:" | sed "s|^|$m: |"
  done
done
mkdir -p "$out/reference"
for ext in png exr; do
  "$rtvg" reference "$scene" --size "$size" --ref-step "$ref_step" -o "$out/reference/head.$ext" \
    | grep -E "^reference" | sed "s|^|reference: |"
done
for m in deep volume half-angle none; do
  target/release/examples/exr_diff "$out/reference" "$out/$m" | grep "head.exr" | sed "s|^|$m against the reference: |"
done
