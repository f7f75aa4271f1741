#!/usr/bin/env python3
"""Validates rtvg's CPU reference (single scattering with f64 shadow rays)
against Mitsuba 3's volumetric path tracer, once, on a heterogeneous medium
of two Gaussian blobs (the smaller, denser one shadows the larger), lit by a
directional light (and optionally a point light), with Henyey-Greenstein
scattering. Issue 14's acceptance: the reference is not the code under test.

Equal terms (../shared/docs/peers.md): the volume holds sigma_t per world
unit at the voxel centres; rtvg maps it through a TF whose opacity is
1 - exp(-v unit) (so its extinction is v, to within the TF's piecewise-
linear fit, 512 points), Mitsuba interpolates the same grid trilinearly
(cell-centred, clamp to edge, as rtvg); a constant albedo (the TF colour);
`volpath` with max_depth 2 is single scattering; the directional emitter's
irradiance enters as sigma_s p E T in both; box pixel filter; fov
vertical. Mitsuba's noise falls as 1/sqrt(spp), so the images are compared
by block means (--block px square blocks), where the noise is the
per-pixel noise over the block's pixel count; the script also reports the
noise floor it estimates from two independent Mitsuba renders (seeds 1, 2).

Usage:
  pip install mitsuba numpy            (3.9.x; scalar_rgb works as installed)
  cargo build --release
  python3 tools/mitsuba_compare.py [--size 64] [--spp 2048] [--block 8] [--point]
      the CPU reference against single scattering (max_depth 2)
  python3 tools/mitsuba_compare.py --gpu volume|half-angle [--full]
      the GPU render instead (--full: against Mitsuba's multiple scattering)
  python3 tools/mitsuba_compare.py --multiple [--albedo R,G,B]
      the half-angle multiple-scattering approximation against max_depth -1

Writes its inputs and images under target/mitsuba/ and prints the
agreement: block-mean relative RMSE (over blocks with signal), the largest
block difference, the mean over the whole image, and the noise floor.
"""
import argparse
import json
import math
import os
import subprocess
import sys
import time

import numpy as np


def volume(n):
    """sigma_t (per voxel = per world unit) on an n^3 grid of unit voxels
    centred on the origin: a broad blob and a small dense one toward the
    light."""
    c = (np.arange(n) + 0.5) - 0.5 * n
    z, y, x = np.meshgrid(c, c, c, indexing="ij")
    big = 0.12 * np.exp(-(x * x + y * y + z * z) / (2 * (0.2 * n) ** 2))
    sx, sy, sz = 0.18 * n, 0.05 * n, 0.22 * n
    small = 0.6 * np.exp(-((x - sx) ** 2 + (y - sy) ** 2 + (z - sz) ** 2) / (2 * (0.07 * n) ** 2))
    return (big + small).astype(np.float32)  # [z, y, x]


def write_nrrd(path, v):
    n = v.shape
    with open(path, "wb") as f:
        hdr = (
            "NRRD0004\ntype: float\ndimension: 3\nsizes: %d %d %d\nspacings: 1 1 1\n"
            "encoding: raw\nendian: little\n\n" % (n[2], n[1], n[0])
        )
        f.write(hdr.encode())
        f.write(v.astype("<f4").tobytes(order="C"))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--size", type=int, default=64, help="image edge (px)")
    ap.add_argument("--n", type=int, default=48, help="volume edge (voxels)")
    ap.add_argument("--spp", type=int, default=2048, help="Mitsuba samples per pixel")
    ap.add_argument("--block", type=int, default=8, help="block edge for block means (px)")
    ap.add_argument("--g", type=float, default=0.4, help="HG asymmetry")
    ap.add_argument("--point", action="store_true", help="add a point light")
    ap.add_argument("--gpu", choices=["volume", "half-angle"],
                    help="compare rtvg's GPU render with this shadow method instead of its CPU reference")
    ap.add_argument("--multiple", action="store_true",
                    help="multiple scattering: Mitsuba's full volpath (max_depth -1) against rtvg's half-angle "
                         "multiple-scattering approximation (implies --gpu half-angle)")
    ap.add_argument("--full", action="store_true",
                    help="Mitsuba's full volpath (max_depth -1) whatever rtvg renders (e.g. single scattering: "
                         "what ignoring multiple scattering costs)")
    ap.add_argument("--albedo", default="0.9,0.7,0.5", help="scattering albedo r,g,b")
    ap.add_argument("--rtvg", default="target/release/rtvg")
    ap.add_argument("--out", default="target/mitsuba")
    a = ap.parse_args()
    try:
        import mitsuba as mi
    except ImportError:
        sys.exit("mitsuba is not installed: pip install mitsuba")
    mi.set_variant("scalar_rgb")
    from mitsuba import ScalarTransform4f as T

    os.makedirs(a.out, exist_ok=True)
    n = a.n
    sig = volume(n)
    vol_path = os.path.join(a.out, "blobs.nrrd")
    write_nrrd(vol_path, sig)
    vmax = float(sig.max()) * 1.0001
    albedo = [float(x) for x in a.albedo.split(",")]
    if a.multiple:
        a.full = True
        a.gpu = "half-angle"
    if a.point and a.gpu == "half-angle":
        sys.exit("--point: half-angle slicing takes one directional light")
    toward = np.array([0.6, 0.3, 0.75])
    toward /= np.linalg.norm(toward)
    irradiance = [3.0, 3.0, 3.0]
    point = [-0.9 * n, 0.4 * n, 0.3 * n]
    point_i = [0.6 * n * n, 0.6 * n * n, 0.6 * n * n]
    eye = [1.6 * n, -1.5 * n, 0.9 * n]
    fov = 30.0

    # The rtvg scene: opacity 1 - exp(-v) per unit (= 1 voxel), 512 points.
    pts = []
    for k in range(512):
        v = vmax * k / 511
        pts.append("  [%.9g, %g, %g, %g, %.12g]," % (v, albedo[0], albedo[1], albedo[2], -math.expm1(-v)))
    lights = "[[light_source]]\ndirection = [%.12g, %.12g, %.12g]\nintensity = [%g, %g, %g]\n" % (
        *toward, *irradiance)
    if a.point:
        lights += "\n[[light_source]]\nposition = [%g, %g, %g]\nintensity = [%g, %g, %g]\n" % (*point, *point_i)
    scene = f"""# Written by tools/mitsuba_compare.py.
[volume]
file = "blobs.nrrd"

[transfer_function]
points = [
{chr(10).join(pts)}
]

[camera]
eye = [{eye[0]}, {eye[1]}, {eye[2]}]
target = [0, 0, 0]
up = [0, 0, 1]
fov = {fov}

[render]
width = {a.size}
height = {a.size}
background = [0, 0, 0, 0]

[scattering]
phase = "hg"
g = {a.g}
shadows = "{a.gpu or 'volume'}"
{"multiple_scattering = true" if a.multiple else ""}

{lights}"""
    scene_path = os.path.join(a.out, "blobs.toml")
    with open(scene_path, "w") as f:
        f.write(scene)
    ref_exr = os.path.join(a.out, "rtvg_reference.exr")
    t0 = time.time()
    if a.gpu:
        subprocess.run([a.rtvg, "render", scene_path, "-o", ref_exr], check=True)
    else:
        subprocess.run([a.rtvg, "reference", scene_path, "-o", ref_exr], check=True)
    t_ref = time.time() - t0
    # Read before rendering: after mi.render, Bitmap I/O of the scalar
    # variant was seen to block (Mitsuba 3.9.1 on this machine's Debian 12).
    ref = np.array(mi.Bitmap(ref_exr)).astype(np.float64)[..., :3]

    # Mitsuba: the same grid in the volume box [-n/2, n/2]^3.
    half = 0.5 * n
    medium = {
        "type": "heterogeneous",
        "sigma_t": {
            "type": "gridvolume",
            "grid": mi.VolumeGrid(sig[..., None]),
            "filter_type": "trilinear",
            "to_world": T().translate([-half, -half, -half]).scale(n),
        },
        "albedo": {"type": "rgb", "value": albedo},
        "phase": {"type": "hg", "g": a.g},
        "scale": 1.0,
    }
    scene_dict = {
        "type": "scene",
        "integrator": {"type": "volpath", "max_depth": -1 if a.full else 2},
        "sensor": {
            "type": "perspective",
            "fov": fov,
            "fov_axis": "y",
            "to_world": T().look_at(origin=eye, target=[0, 0, 0], up=[0, 0, 1]),
            "film": {
                "type": "hdrfilm",
                "width": a.size,
                "height": a.size,
                "rfilter": {"type": "box"},
                "pixel_format": "rgb",
            },
            "sampler": {"type": "independent", "sample_count": a.spp},
        },
        "cube": {
            "type": "cube",
            "to_world": T().scale(half),
            "bsdf": {"type": "null"},
            "interior": medium,
        },
        "sun": {
            "type": "directional",
            "direction": (-toward).tolist(),
            "irradiance": {"type": "rgb", "value": irradiance},
        },
    }
    if a.point:
        scene_dict["lamp"] = {
            "type": "point",
            "position": point,
            "intensity": {"type": "rgb", "value": point_i},
        }
    sc = mi.load_dict(scene_dict)
    imgs = []
    t0 = time.time()
    for seed in (1, 2):
        imgs.append(np.array(mi.render(sc, seed=seed, spp=a.spp // 2))[..., :3].astype(np.float64))
    t_mi = time.time() - t0
    mit = 0.5 * (imgs[0] + imgs[1])
    np.save(os.path.join(a.out, "mitsuba.npy"), mit.astype(np.float32))

    def blocks(img):
        b = a.block
        h, w = img.shape[0] // b * b, img.shape[1] // b * b
        return img[:h, :w].reshape(h // b, b, w // b, b, 3).mean(axis=(1, 3))

    br, bm = blocks(ref), blocks(mit)
    b1, b2 = blocks(imgs[0]), blocks(imgs[1])
    signal = br.mean(axis=2) > 0.02 * br.mean(axis=2).max()
    rel = math.sqrt(((bm - br)[signal] ** 2).sum() / (br[signal] ** 2).sum())
    # Noise floor of the averaged image: half the difference of two halves.
    noise = 0.5 * math.sqrt(((b1 - b2)[signal] ** 2).sum() / (br[signal] ** 2).sum())
    worst = float(np.abs((bm - br)[signal] / np.maximum(br[signal], 1e-12)).max())
    mean_rel = float((mit.mean() - ref.mean()) / ref.mean())
    report = {
        "size": a.size,
        "volume": n,
        "spp": a.spp,
        "block": a.block,
        "point_light": a.point,
        "rtvg": "reference" if not a.gpu else a.gpu,
        "multiple": a.multiple,
        "albedo": albedo,
        "blocks_with_signal": int(signal.sum()),
        "block_relative_rmse": rel,
        "mitsuba_noise_floor": noise,
        "worst_block_relative": worst,
        "image_mean_relative": mean_rel,
        "rtvg_reference_s": t_ref,
        "mitsuba_s": t_mi,
    }
    with open(os.path.join(a.out, "agreement.json"), "w") as f:
        json.dump(report, f, indent=2)
    what = "rtvg reference" if not a.gpu else f"rtvg GPU ({a.gpu}{', multiple-scattering approximation' if a.multiple else ''})"
    print(
        f"{what} vs Mitsuba 3 volpath (max_depth {-1 if a.full else 2}), albedo {albedo}, {a.size}x{a.size}, {a.spp} spp, "
        f"{a.block}x{a.block} blocks ({int(signal.sum())} with signal):\n"
        f"  block-mean relative RMSE {rel:.4f} (Mitsuba noise floor {noise:.4f}), worst block {worst:.4f}, "
        f"image mean (Mitsuba / rtvg - 1) {mean_rel:+.4f}\n"
        f"  time: rtvg reference {t_ref:.1f} s, Mitsuba {t_mi:.1f} s; wrote {a.out}/"
    )


if __name__ == "__main__":
    main()
