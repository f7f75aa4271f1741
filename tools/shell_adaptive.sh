#!/usr/bin/env bash
# Adaptive against point sampling of isosurface crossings on a one-voxel
# shell (tools/scenes/shell.toml): `rtvg bench` at steps 0.5, 1, 2, 4
# with the scene's adaptive sampling (iso_min_step = 0.125) and with point
# sampling only (the same scene with iso_min_step = 0), each against the
# CPU reference at every pixel. docs/isosurfaces.md and docs/using.md cite
# its output (docs/figures/shell-adaptive.txt, by tools/measure.sh).
#   tools/shell_adaptive.sh [RTVG_BINARY]
set -euo pipefail
bin=${1:-target/release/rtvg}
cd "$(dirname "$0")/.."
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
sed 's/^\[render\]$/[render]\niso_min_step = 0.0/' tools/scenes/shell.toml >"$dir/shell-point.toml"
grep -q '^iso_min_step = 0.0' "$dir/shell-point.toml"
for s in tools/scenes/shell.toml "$dir/shell-point.toml"; do
  case $s in *point*) echo "== point sampling (iso_min_step = 0)";; *) echo "== adaptive (iso_min_step = 0.125)";; esac
  "$bin" bench "$s" --steps 0.5,1,2,4 --no-plain --ref-stride 1 2>/dev/null
done
