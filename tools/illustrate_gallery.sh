#!/usr/bin/env bash
# One picture per illustrative mode (issue "Illustrative shading") on real
# volumes: the head CT's bone isosurface (deferred styles, curvature flow)
# and the engine (DVR sphere map, style transfer function with style
# contours). Writes target/gallery/*.png and prints each render's
# per-stage timings. Needs the shared volumes: RTVG_DATA (see
# ../shared/docs/data.md or tools/fetch-data.sh). Usage:
#   RTVG_DATA=/path/to/data bash tools/illustrate_gallery.sh [SIZE]
set -euo pipefail
cd "$(dirname "$0")/.."
size="${1:-256x256}"
: "${RTVG_DATA:?set RTVG_DATA to the directory holding vhf_head_ct.nrrd and engine.nrrd}"
out=target/gallery
mkdir -p "$out"
cargo build --release --quiet
rtvg=target/release/rtvg
head=(tools/scenes/vhf_head_ct.toml --blend iso --iso-value 400 --size "$size")
run() {
  local name="$1"
  shift
  echo "== $name: rtvg render $*"
  "$rtvg" render "$@" -o "$out/$name.png" 2>&1 | grep -E "rendered|gpu |curvature flow: converged|wrote|error"
}
run head-mean-curvature "${head[@]}" --curvature-map mean --curvature-range=-0.3,0.3
run head-ridges-valleys "${head[@]}" --curvature-tf ridges-valleys
run head-tone-kindlmann "${head[@]}" --tone true --contours kindlmann --contour-thickness 1.5
run head-sphere-map "${head[@]}" --sphere-map metal
run head-curvature-flow "${head[@]}" --curvature-flow k1
run engine-sphere-map tools/scenes/engine.toml --size "$size" --sphere-map clay
run engine-style-tf tools/scenes/engine-style.toml --size "$size"
