#!/usr/bin/env bash
# The lecture's volume-illumination examples reproduced on the bonsai
# (issue 14): direct light only (no shadows), shadows through the shadow
# volume, half-angle slicing, the multiple-scattering approximation with
# an achromatic and a chromatic albedo, and surface shading on the leaves
# only. Writes target/gallery-light/*.png (and the scenes it rendered) and
# prints each render's timing line.
# Usage: RTVG_DATA=/path/to/volumes tools/illumination_gallery.sh [SIZE]
set -euo pipefail
cd "$(dirname "$0")/.."
size=${1:-256x256}
out=target/gallery-light
mkdir -p "$out"
rtvg=target/release/rtvg
[ -x "$rtvg" ] || cargo build --release
: "${RTVG_DATA:?set RTVG_DATA to the folder holding bonsai.nrrd (see tools/fetch-data.sh)}"
base=tools/scenes/bonsai-light.toml
# name | [scattering] lines replacing the base scene's
cases=(
  "direct-only|phase = \"hg\"\ng = 0.3\nemission = 0.15\nshadows = \"none\""
  "shadow-volume|phase = \"hg\"\ng = 0.3\nemission = 0.15\nshadows = \"volume\""
  "half-angle|phase = \"hg\"\ng = 0.3\nemission = 0.15\nshadows = \"half-angle\""
  "indirect-achromatic|phase = \"hg\"\ng = 0.3\nemission = 0.15\nshadows = \"half-angle\"\nmultiple_scattering = true\nalbedo = [0.9, 0.9, 0.9]"
  "indirect-chromatic|phase = \"hg\"\ng = 0.3\nemission = 0.15\nshadows = \"half-angle\"\nmultiple_scattering = true\nalbedo = [1.0, 0.8, 0.55]"
  "surface-on-leaves|phase = \"hg\"\ng = 0.3\nemission = 0.15\nshadows = \"volume\"\nsurface_range = [50, 95]"
)
for c in "${cases[@]}"; do
  name=${c%%|*}
  body=${c#*|}
  scene="$out/$name.toml"
  # The base scene up to its [scattering] table, then this case's table
  # and the base's light source.
  sed '/^\[scattering\]/,$d' "$base" | sed "s|\${RTVG_DATA}|$RTVG_DATA|" > "$scene"
  printf '[scattering]\n%b\n\n' "$body" >> "$scene"
  sed -n '/^\[\[light_source\]\]/,$p' "$base" >> "$scene"
  "$rtvg" render "$scene" --size "$size" -o "$out/$name.png" | grep -E "^rendered" | sed "s|^|$name: |"
done
echo "wrote $out/"
