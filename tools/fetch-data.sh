#!/usr/bin/env bash
# Fetches real volumes from package registries into target/data/:
#  - cranium: CT head from Debian's invesalius-examples (int16 HU,
#    256x256x108, spacing 0.957 x 0.957 x 1.5 mm), as raw + JSON sidecar.
# Render it with: rtvg render tools/scenes/cranium.toml -o cranium.png
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
out="$root/target/data"
mkdir -p "$out/cranium"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT

if [ ! -f "$out/cranium/cranium.raw" ]; then
  echo "fetch-data: downloading invesalius-examples (Debian package, ~19 MB)"
  (cd "$work" && apt-get download invesalius-examples >/dev/null 2>&1 || {
     echo "fetch-data: 'apt-get download invesalius-examples' failed (run 'apt-get update' first?)" >&2; exit 1; })
  dpkg-deb -x "$work"/invesalius-examples_*.deb "$work/deb"
  mkdir -p "$work/inv"
  tar -xzf "$work/deb/usr/share/doc/invesalius-examples/examples/Cranium.inv3" -C "$work/inv"
  plist="$(find "$work/inv" -name main.plist | head -n 1)"
  matrix="$(dirname "$plist")/matrix.dat"
  python3 - "$plist" "$out/cranium/cranium.raw.json" <<'PY'
import json, plistlib, sys
d = plistlib.load(open(sys.argv[1], "rb"))
m = d["matrix"]
assert m["dtype"] == "int16", m
z, y, x = m["shape"]          # numpy order: slowest first
sx, sy, sz = d["spacing"]
json.dump({"dims": [x, y, z], "dtype": "i16", "spacing": [sx, sy, sz], "endian": "little"},
          open(sys.argv[2], "w"))
print(f"fetch-data: cranium {x}x{y}x{z} int16, spacing {sx} {sy} {sz}")
PY
  cp "$matrix" "$out/cranium/cranium.raw"
fi
echo "fetch-data: volumes in $out"
ls -l "$out"/*/
