#!/usr/bin/env bash
# Renders shipped scenes in the frame's variants (stages, blend modes,
# shading, pre-integration, out of core, meshes, clipping, hybrid, styles,
# curvature flow, volume illumination by every shadow method) to EXR and PNG in
# DIR, so two builds can be compared byte for byte:
#   tools/frame_regress.sh target/release/rtvg target/regress-before
#   tools/frame_regress.sh target/release/rtvg target/regress-after
#   diff -r target/regress-before target/regress-after   (no output: identical)
#   cargo run --release --example exr_diff -- target/regress-before target/regress-after
#                                      (RMSE and largest difference per EXR)
# Needs RTVG_DATA pointing at the shared volumes for the file-backed scenes
# (those are skipped without it). Images are 96x96 to keep it quick.
# Every shipped scene in tools/scenes is rendered but cranium.toml, whose
# raw file tools/fetch-data.sh downloads (not on a machine without it).
set -euo pipefail
bin=${1:?usage: frame_regress.sh RTVG_BINARY OUT_DIR}
out=${2:?usage: frame_regress.sh RTVG_BINARY OUT_DIR}
cd "$(dirname "$0")/.."
mkdir -p "$out"
run() {
  local name=$1; shift
  for ext in exr png; do
    "$bin" --validate render "$@" --size 96x96 -o "$out/$name.$ext" >"$out/$name.$ext.log" 2>&1 \
      || { echo "FAILED: $name $*"; cat "$out/$name.$ext.log"; exit 1; }
    # The log holds timings; keep only the validation line for comparison.
    grep -E '^validation' "$out/$name.$ext.log" >"$out/$name.$ext.val" || true
    rm -f "$out/$name.$ext.log"
  done
  echo "ok $name"
}
run default
run default-compute --stage compute
run default-mip --blend mip
run default-iso --blend iso --iso-value 0.3
run default-unshaded --shading false
run default-preint --preintegrated true
run default-otf --gradients on-the-fly
run default-ooc --brick-budget 1MiB --brick-size 16
run default-ooc-compute --brick-budget 1MiB --brick-size 16 --stage compute
run ml tools/scenes/marschner-lobb.toml
run sphere tools/scenes/sphere-sdf.toml
run sphere-iso tools/scenes/sphere-sdf.toml --blend iso
# Hybrid frames, illustrative styles and the deferred isosurface with
# curvature flow (generated volumes).
run hybrid-torus tools/scenes/hybrid-torus.toml
run torus-style tools/scenes/torus-style.toml
run torus-flow tools/scenes/torus-flow.toml
# The deferred isosurface, adaptive sampling of a thin shell.
run torus-sdf tools/scenes/torus-sdf.toml
run shell tools/scenes/shell.toml
# Volume illumination with a mesh: occluding the light (shadow volume,
# half-angle slicing), lit and shadowed through deep shadow maps, and the
# isosurface lit through them.
run torus-light-unshadowed tools/scenes/torus-light.toml --shadows none
run torus-light tools/scenes/torus-light.toml
run torus-light-half-angle tools/scenes/torus-light.toml --shadows half-angle
run torus-light-deep tools/scenes/torus-light.toml --shadows deep
run torus-light-iso-deep tools/scenes/torus-light.toml --shadows deep --blend iso --iso-value 0.0
# A virtual generated volume out of core.
run virtual-2048 tools/scenes/virtual-2048.toml
if [ -n "${RTVG_DATA:-}" ]; then
  run bonsai tools/scenes/bonsai.toml
  run bonsai-compute tools/scenes/bonsai.toml --stage compute
  run head-probe tools/scenes/head_probe.toml
  run head-probe-compute tools/scenes/head_probe.toml --stage compute
  run head-probe-iso tools/scenes/head_probe.toml --blend iso --iso-value 300
  run head-probe-mip tools/scenes/head_probe.toml --blend mip
  run head-probe-ooc tools/scenes/head_probe.toml --brick-budget 8MiB
  run head-probe-ooc-noclip tools/scenes/head_probe.toml --brick-budget 8MiB --no-clip
  run head-ooc tools/scenes/vhf_head_ct.toml --brick-budget 8MiB
  run engine tools/scenes/engine.toml
  run engine-style tools/scenes/engine-style.toml
  # Volume illumination: unshadowed, the shadow volume, half-angle
  # slicing and deep shadow maps.
  run bonsai-light-unshadowed tools/scenes/bonsai-light.toml --shadows none
  run bonsai-light tools/scenes/bonsai-light.toml
  run bonsai-light-half-angle tools/scenes/bonsai-light.toml --shadows half-angle
  run head-dsm tools/scenes/vhf_head_ct_dsm.toml
  run head-soft tools/scenes/vhf_head_ct_soft.toml
  run headsq tools/scenes/headsq.toml
  run hydrogen tools/scenes/hydrogen_orbital.toml
  run ironprot tools/scenes/ironprot.toml
  run tooth tools/scenes/tooth_u16.toml
fi
