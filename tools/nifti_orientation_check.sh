#!/usr/bin/env bash
# Checks rtvg's reading of NIfTI orientation against nibabel's: writes 96
# NIfTI-1 files (every axis permutation and flip, each tilted by up to 20°,
# once as an sform and once as a qform) with nibabel and compares the axis
# codes `rtvg info` prints with nibabel's aff2axcodes; then, for the 48
# untilted ones with random voxels, compares the voxels rtvg shows (`rtvg
# scene FILE --write-volume`) with nibabel's as_closest_canonical. Any
# mismatch fails.
#   tools/nifti_orientation_check.sh [RTVG_BINARY]
# nibabel is installed into target/dicom-venv (python3-venv; pip from PyPI).
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
bin="${1:-$root/target/release/rtvg}"
[ -x "$bin" ] || { echo "nifti_orientation_check: build first: cargo build --release" >&2; exit 2; }
venv="$root/target/dicom-venv"
[ -x "$venv/bin/python" ] || python3 -m venv "$venv"
"$venv/bin/python" -c 'import nibabel' 2>/dev/null || "$venv/bin/pip" install -q nibabel numpy
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
"$venv/bin/python" - "$work" <<'PY'
import itertools, math, random, sys
import numpy as np, nibabel as nib
work = sys.argv[1]
random.seed(1)
def rot(ax, deg):
    t = math.radians(deg); c, s = math.cos(t), math.sin(t)
    m = np.eye(3); i, j = [(1, 2), (0, 2), (0, 1)][ax]
    m[i, i] = c; m[i, j] = -s; m[j, i] = s; m[j, j] = c
    return m
k = 0
with open(f"{work}/expected.txt", "w") as out:
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product([1, -1], repeat=3):
            m = np.zeros((3, 3))
            for j in range(3):
                m[perm[j], j] = signs[j] * [0.7, 1.1, 2.0][j]
            m = rot(random.randrange(3), random.uniform(-20, 20)) @ m
            a = np.eye(4); a[:3, :3] = m
            for form in ("sform", "qform"):
                img = nib.Nifti1Image(np.arange(24, dtype=np.float32).reshape(4, 3, 2, order="F"), None)
                if form == "sform":
                    img.set_sform(a, code=1); img.set_qform(None, code=0)
                else:
                    img.set_qform(a, code=1); img.set_sform(None, code=0)
                p = f"{work}/{k:03d}_{form}.nii"; k += 1
                nib.save(img, p)
                out.write(f"{p} {''.join(nib.aff2axcodes(img.affine))}\n")
PY
n=0; bad=0
while read -r p want; do
  got=$("$bin" info "$p" 2>/dev/null | grep -o "orientation [A-Z]*" | awk '{print $2}')
  n=$((n + 1))
  if [ "$got" != "$want" ]; then
    bad=$((bad + 1)); echo "mismatch: $(basename "$p"): nibabel $want, rtvg ${got:-none}"
  fi
done < "$work/expected.txt"
echo "nifti_orientation_check: axis codes of $n files, $bad mismatches"
[ "$bad" -eq 0 ]
"$venv/bin/python" - "$work" "$bin" <<'PY'
import gzip, itertools, subprocess, sys
import numpy as np, nibabel as nib
work, rtvg = sys.argv[1], sys.argv[2]
n = bad = 0
for perm in itertools.permutations(range(3)):
    for signs in itertools.product([1, -1], repeat=3):
        m = np.zeros((3, 3))
        for j in range(3):
            m[perm[j], j] = signs[j] * [0.7, 1.1, 2.0][j]
        a = np.eye(4); a[:3, :3] = m
        img = nib.Nifti1Image(np.random.RandomState(n).rand(5, 4, 3).astype(np.float32), a)
        p, o = f"{work}/v{n}.nii", f"{work}/v{n}.nrrd"
        nib.save(img, p)
        want = np.asarray(nib.as_closest_canonical(img).dataobj)
        subprocess.run([rtvg, "scene", p, "--write-volume", o], check=True, capture_output=True)
        hdr, body = open(o, "rb").read().split(b"\n\n", 1)
        h = hdr.decode()
        sizes = [int(x) for x in next(l for l in h.split("\n") if l.startswith("sizes:")).split()[1:]]
        if "gzip" in h:
            body = gzip.decompress(body)
        got = np.frombuffer(body, dtype=np.float32).reshape(sizes[::-1]).transpose(2, 1, 0)
        if got.shape != want.shape or not np.array_equal(got, want):
            bad += 1
            print(f"mismatch: permutation {perm} signs {signs}")
        n += 1
print(f"nifti_orientation_check: voxels of {n} volumes vs as_closest_canonical, {bad} mismatches")
sys.exit(1 if bad else 0)
PY
