#!/usr/bin/env bash
# Runs a measuring command and keeps what it printed as a dated figure file,
# so pages link to the measurement instead of pasting its numbers:
#   tools/measure.sh NAME -- COMMAND [ARGS...]
# writes docs/figures/NAME.txt: the date, the machine (CPU model, cores),
# the commit and the command, then the command's standard output. Rerun it
# to refresh the figures; the page that cites them says which lines.
set -euo pipefail
name=${1:?usage: tools/measure.sh NAME -- COMMAND [ARGS...]}
shift
[ "${1:-}" = "--" ] && shift
[ $# -gt 0 ] || { echo "usage: tools/measure.sh NAME -- COMMAND [ARGS...]" >&2; exit 2; }
cd "$(dirname "$0")/.."
mkdir -p docs/figures
out=docs/figures/$name.txt
tmp=$(mktemp)
trap 'rm -f "$tmp"' EXIT
cpu=$(grep -m1 'model name' /proc/cpuinfo 2>/dev/null | sed 's/.*: //' || echo unknown)
{
  echo "# measured $(date -u +%Y-%m-%d) on $cpu ($(nproc) cores)"
  echo "# commit $(git rev-parse --short HEAD 2>/dev/null || echo unknown)$(git diff --quiet 2>/dev/null || echo ' (with local changes)')"
  echo "# command: $*"
  "$@"
} >"$tmp"
mv "$tmp" "$out"
trap - EXIT
echo "wrote $out"
