#!/usr/bin/env bash
# The lecture's volume-illumination examples reproduced on the bonsai
# (issue 14): direct light only (no shadows), shadows through the shadow
# volume, half-angle slicing, the multiple-scattering approximation with
# an achromatic and a chromatic albedo, surface shading on the leaves
# only, a mesh (a plate above the crown) casting its shadow into the
# volume (by the shadow volume, half-angle slicing and deep shadow maps),
# deep shadow maps with their second map's indirect light, and the
# phase-function examples: HG (g = 0.6) lit from behind
# the viewer, from behind the volume and from 45 degrees, and a two-term
# HG (the Mie-like forward lobe plus back-scattering) lit from behind the
# volume. Writes target/gallery-light/*.png (and the scenes it rendered) and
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
# The camera's direction from the bonsai (its eye, tools/scenes/bonsai-light.toml)
# and a perpendicular, for the phase examples' light directions.
front="[0.74, -0.21, 0.67]"
behind="[-0.74, 0.21, -0.67]"
side45="[0.99, -0.15, -0.05]"
hg6="phase = \"hg\"\ng = 0.6\nemission = 0.05\nshadows = \"volume\""
plate="[[mesh]]\nshape = \"cube\"\ntranslate = [77.0, 150.0, -14.0]\nrotate = [0.0, 45.0, 0.0]\nscale = [90.0, 4.0, 90.0]\ncolor = [0.6, 0.6, 0.65]"
# name | [scattering] lines replacing the base scene's | its
# [[light_source]] lines (empty: the base scene's) | tables to add
cases=(
  "direct-only|phase = \"hg\"\ng = 0.3\nemission = 0.15\nshadows = \"none\""
  "shadow-volume|phase = \"hg\"\ng = 0.3\nemission = 0.15\nshadows = \"volume\""
  "half-angle|phase = \"hg\"\ng = 0.3\nemission = 0.15\nshadows = \"half-angle\""
  "indirect-achromatic|phase = \"hg\"\ng = 0.3\nemission = 0.15\nshadows = \"half-angle\"\nmultiple_scattering = true\nalbedo = [0.9, 0.9, 0.9]"
  "indirect-chromatic|phase = \"hg\"\ng = 0.3\nemission = 0.15\nshadows = \"half-angle\"\nmultiple_scattering = true\nalbedo = [1.0, 0.8, 0.55]"
  "surface-on-leaves|phase = \"hg\"\ng = 0.3\nemission = 0.15\nshadows = \"volume\"\nsurface_range = [50, 95]"
  "mesh-shadow|phase = \"hg\"\ng = 0.3\nemission = 0.15\nshadows = \"volume\"||$plate"
  "mesh-shadow-half-angle|phase = \"hg\"\ng = 0.3\nemission = 0.15\nshadows = \"half-angle\"||$plate"
  "deep-shadow-map|phase = \"hg\"\ng = 0.3\nemission = 0.15\nshadows = \"deep\""
  "mesh-shadow-deep|phase = \"hg\"\ng = 0.3\nemission = 0.15\nshadows = \"deep\"||$plate"
  "indirect-chromatic-deep|phase = \"hg\"\ng = 0.3\nemission = 0.15\nshadows = \"deep\"\nmultiple_scattering = true\nalbedo = [1.0, 0.8, 0.55]"
  "hg-lit-from-front|$hg6|[[light_source]]\ndirection = $front\nintensity = [9.0, 8.5, 7.5]|"
  "hg-lit-from-behind|$hg6|[[light_source]]\ndirection = $behind\nintensity = [9.0, 8.5, 7.5]|"
  "hg-lit-from-45|$hg6|[[light_source]]\ndirection = $side45\nintensity = [9.0, 8.5, 7.5]|"
  "two-term-hg-lit-from-behind|phase = \"two-term-hg\"\ng = 0.8\ng2 = -0.3\nweight = 0.8\nemission = 0.05\nshadows = \"volume\"|[[light_source]]\ndirection = $behind\nintensity = [9.0, 8.5, 7.5]|"
)
for c in "${cases[@]}"; do
  IFS='|' read -r name body lights extra <<< "$c"
  scene="$out/$name.toml"
  # The base scene up to its [scattering] table, then this case's table
  # and the base's light source.
  sed '/^\[scattering\]/,$d' "$base" | sed "s|\${RTVG_DATA}|$RTVG_DATA|" > "$scene"
  printf '[scattering]\n%b\n\n' "$body" >> "$scene"
  if [ -n "${lights:-}" ]; then
    printf '%b\n\n' "$lights" >> "$scene"
  else
    sed -n '/^\[\[light_source\]\]/,$p' "$base" >> "$scene"
  fi
  if [ -n "${extra:-}" ]; then
    printf '\n%b\n' "$extra" >> "$scene"
  fi
  "$rtvg" render "$scene" --size "$size" -o "$out/$name.png" | grep -E "^rendered" | sed "s|^|$name: |"
done
echo "wrote $out/"
