#!/usr/bin/env bash
# The docs' measured figures, each written by the command that measures it
# into a dated file under docs/figures/ (tools/measure.sh adds the date,
# the CPU, the commit and the command), which the pages link and quote:
#   tools/figures.sh              every figure (about 40 minutes on 2 cores
#                                 without vtk; vtk adds about an hour)
#   tools/figures.sh NAME ...     the named ones
#   tools/figures.sh --list       the names and what each measures
# Speed figures are only comparable within one file (lavapipe's speed
# moves 2-3x between machines like this one); A/B figures alternate the
# two builds or settings round by round. Most need RTVG_DATA (the folder
# with bonsai.nrrd, engine.nrrd, vhf_head_ct.nrrd; they say so and stop
# without it). OLD (default target/rtvg-before) is the previous build for
# the A/B figures; RTVG (default target/release/rtvg) the build measured.
set -euo pipefail
cd "$(dirname "$0")/.."
rtvg=${RTVG:-target/release/rtvg}
old=${OLD:-target/rtvg-before}
s=tools/scenes

declare -A what=(
  [frame-passes]="per-pass ms with meshes and a clip plane (head CT + probe), against --no-meshes"
  [iso-deferred]="deferred isosurface: per-stage ms and hit/normal/curvature error (torus SDF, head CT bone)"
  [iso-sdf]="sphere tracing against marching at equal hit error (torus and sphere SDF)"
  [styles]="illustrative styles against Blinn-Phong, curvature flow (torus), 2 alternating rounds"
  [styles-head]="shape index + tone + Kindlmann contours on the head CT's bone"
  [styles-dvr]="DVR styles (style TF, clay sphere map) against Blinn-Phong on the engine, 2 rounds"
  [illumination]="shadow volume: cell 1/2/4 at step 0.5/1, camera and light moves, error (bonsai)"
  [half-angle]="half-angle slicing at step 1/2 (bonsai)"
  [dsm-bonsai]="deep shadow map at 256/512 texels, epsilon 0.03/0.01, against shadow volume cells 1/2 (bonsai)"
  [dsm-head]="head CT at 512^2: deep shadow map against shadow volume, camera and light moves, 2 rounds"
  [startup]="first and steady frames of OLD against RTVG, fresh processes, cold and warm caches"
  [frames-ab]="steady frame ms of OLD against RTVG, 4 scenes, alternating rounds"
  [vtk]="VTK's fixed-point ray caster against rtvg at the same step and at equal self-convergence error"
  [vtk-quick]="the same on two volumes (headsq, engine) at 256^2, steps 0.5/1/2, 3 rounds (about 15 minutes)"
)
order=(frame-passes iso-deferred iso-sdf styles styles-head styles-dvr illumination half-angle dsm-bonsai dsm-head startup frames-ab vtk-quick vtk)

need_data() {
  for f in "$@"; do
    [ -n "${RTVG_DATA:-}" ] && [ -f "$RTVG_DATA/$f" ] || {
      echo "needs RTVG_DATA with $f" >&2
      exit 3
    }
  done
}
bench() { echo "== rtvg bench $*"; "$rtvg" bench "$@"; }

measure_one() {
  case $1 in
  frame-passes)
    need_data vhf_head_ct.nrrd
    bench $s/head_probe.toml --steps 0.5 --no-preint --no-plain
    bench $s/head_probe.toml --steps 0.5 --no-preint --no-plain --no-error --no-meshes ;;
  iso-deferred)
    need_data vhf_head_ct.nrrd
    bench $s/torus-sdf.toml --steps 0.5,1,2,4 --frames 3 --size 256x256 --no-preint --no-plain
    bench $s/torus-sdf.toml --iso-shading march --steps 1 --size 128x128 --no-preint --no-plain
    bench $s/vhf_head_ct.toml --blend iso --iso-value 400 --iso-shading deferred --steps 0.5,1,2 --no-plain --size 256x256 ;;
  iso-sdf)
    for r in 1 2; do
      for sc in torus-sdf sphere-sdf; do
        for st in false true; do
          bench $s/$sc.toml --blend iso --iso-value 0 --iso-shading march --sphere-tracing $st \
            --steps 0.5,1,2,4 --frames 3 --size 256x256 --ref-stride 2
        done
      done
    done ;;
  styles)
    for r in 1 2; do
      for sc in torus-style torus-sdf torus-flow; do
        bench $s/$sc.toml --steps 1 --no-preint --no-plain --frames 5 --size 256x256
      done
    done ;;
  styles-head)
    need_data vhf_head_ct.nrrd
    bench $s/vhf_head_ct.toml --blend iso --iso-value 400 --curvature-map shape-index --tone true \
      --contours kindlmann --steps 1 --no-preint --no-plain --frames 5 --size 256x256 ;;
  styles-dvr)
    need_data engine.nrrd
    for r in 1 2; do
      bench $s/engine-style.toml --steps 0.5 --no-preint --no-plain --frames 5 --size 256x256
      bench $s/engine.toml --steps 0.5 --no-preint --no-plain --frames 5 --size 256x256
      bench $s/engine.toml --sphere-map clay --steps 0.5 --no-preint --no-plain --frames 5 --size 256x256
    done ;;
  illumination)
    need_data bonsai.nrrd
    bench $s/bonsai-light.toml --size 256x256 --steps 0.5,1 --shadow-cells 1,2,4 --frames 5 --no-plain ;;
  half-angle)
    need_data bonsai.nrrd
    bench $s/bonsai-light.toml --shadows half-angle --size 256x256 --steps 1,2 --frames 3 --warmup 1 --no-plain ;;
  dsm-bonsai)
    need_data bonsai.nrrd
    bench $s/bonsai-light.toml --shadows deep --size 256x256 --steps 0.5 --dsm-epsilons 0.03,0.01 \
      --dsm-resolutions 256,512 --frames 3 --no-plain
    bench $s/bonsai-light.toml --size 256x256 --steps 0.5 --shadow-cells 1,2 --frames 3 --no-plain ;;
  dsm-head)
    need_data vhf_head_ct.nrrd
    for r in 1 2; do
      bench $s/vhf_head_ct_dsm.toml --steps 0.5 --frames 3 --no-plain --no-preint --no-error
      bench $s/vhf_head_ct_dsm.toml --shadows volume --steps 0.5 --frames 3 --no-plain --no-preint --no-error
    done ;;
  startup)
    [ -x "$old" ] || { echo "OLD=$old is not an rtvg binary" >&2; exit 3; }
    echo "== cold: empty driver and Mesa caches every run"
    tools/compare_builds.sh "$old" "$rtvg" 3
    echo "== warm: each build's caches filled by a run before"
    WARM=1 tools/compare_builds.sh "$old" "$rtvg" 3 ;;
  frames-ab)
    [ -x "$old" ] || { echo "OLD=$old is not an rtvg binary" >&2; exit 3; }
    tools/bench_ab.sh "$old" "$rtvg" 3 ;;
  vtk | vtk-quick)
    [ -x target/vtk-venv/bin/python ] || {
      echo "needs target/vtk-venv: python3 -m venv target/vtk-venv && target/vtk-venv/bin/pip install vtk numpy" >&2
      exit 3
    }
    if [ "$1" = vtk ]; then
      target/vtk-venv/bin/python tools/vtk_compare.py --rtvg "$rtvg" --suite --steps 0.5,1,2,4,8 --rounds 3 --frames 3
    else
      need_data headsq.nrrd engine.nrrd
      target/vtk-venv/bin/python tools/vtk_compare.py --rtvg "$rtvg" --size 256x256 --steps 0.5,1,2 \
        --rounds 3 --frames 3 $s/headsq.toml $s/engine.toml
    fi ;;
  *)
    echo "unknown figure '$1' (tools/figures.sh --list)" >&2
    exit 2 ;;
  esac
}

if [ "${1:-}" = --list ]; then
  for n in "${order[@]}"; do printf '%-14s %s\n' "$n" "${what[$n]}"; done
  exit 0
fi
if [ "${1:-}" = --run ]; then
  echo "# ${what[$2]:-}"
  measure_one "$2"
  exit 0
fi
[ -x "$rtvg" ] || { echo "RTVG=$rtvg: build first (cargo build --release)" >&2; exit 2; }
names=("$@")
[ ${#names[@]} -eq 0 ] && names=("${order[@]}")
for n in "${names[@]}"; do
  [ -n "${what[$n]:-}" ] || { echo "unknown figure '$n' (tools/figures.sh --list)" >&2; exit 2; }
done
failed=()
for n in "${names[@]}"; do
  echo "measuring $n: ${what[$n]}"
  tools/measure.sh "$n" -- tools/figures.sh --run "$n" || failed+=("$n")
done
if [ ${#failed[@]} -gt 0 ]; then
  echo "not measured: ${failed[*]}" >&2
  exit 1
fi
