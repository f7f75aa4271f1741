#!/usr/bin/env bash
# Runs `rtvg info` on every DICOM file of pydicom's test corpus (from PyPI:
# real files from many vendors and toolkits, with their quirks: implicit
# and big-endian VR, RLE, JPEG, JPEG 2000, JPEG-LS, deflate, RGB/YBR,
# palette, RT dose, reports, truncated and meta-less files) and sorts each
# into read / clear error / crash. A crash (a panic, a signal, a hang
# past 30 s) fails the script.
#   tools/dicom_corpus.sh [RTVG_BINARY]
# pydicom is installed into target/dicom-venv (python3-venv; pip from PyPI).
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
bin="${1:-$root/target/release/rtvg}"
[ -x "$bin" ] || { echo "dicom_corpus: build first: cargo build --release" >&2; exit 2; }
venv="$root/target/dicom-venv"
if [ ! -x "$venv/bin/python" ]; then
  python3 -m venv "$venv"
  "$venv/bin/pip" install -q pydicom
fi
files="$("$venv/bin/python" -c 'import pydicom, pathlib; print(pathlib.Path(pydicom.__file__).parent / "data" / "test_files")')"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
read_n=0; err_n=0; crash_n=0
for f in "$files"/*.dcm; do
  n="$(basename "$f")"
  # Each file alone in a folder, so a single slice reads only itself.
  mkdir -p "$work/$n" && cp "$f" "$work/$n/"
  set +e
  out="$(timeout 30 "$bin" info "$work/$n/$n" 2>&1)"
  rc=$?
  set -e
  if [ $rc -eq 0 ]; then
    read_n=$((read_n + 1))
    echo "read   $n: $(echo "$out" | grep -m1 'dims' | sed 's/^ *dims *//')"
  elif [ $rc -eq 1 ] && echo "$out" | grep -q "^rtvg: error: .*$n"; then
    err_n=$((err_n + 1))
    echo "error  $n: $(echo "$out" | grep -m1 '^rtvg: error' | sed "s|^rtvg: error: [^ ]*$n: ||" | cut -c1-150)"
  else
    crash_n=$((crash_n + 1))
    echo "CRASH  $n (exit $rc): $(echo "$out" | tail -n 3 | tr '\n' ' ' | cut -c1-200)"
  fi
done
echo "dicom_corpus: $read_n read, $err_n clear errors, $crash_n crashes ($(ls "$files"/*.dcm | wc -l) files)"
[ $crash_n -eq 0 ]
