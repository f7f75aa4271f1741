#!/usr/bin/env python3
"""rtvg against VTK on equal terms: speed at the same step, each renderer's
error against its own converged image, and the speed ratio at equal error.

For every scene (or, with --suite, every volume in $RTVG_DATA, default
../shared/data, through tools/scenes/NAME.toml), shaded and unshaded:

  (a) ms per frame of both renderers at each step of --steps (voxels of the
      smallest spacing), medians of --rounds alternating rounds, with the
      same-step speed ratio's spread over the rounds;
  (b) self-convergence error: PSNR of each renderer's 8-bit image at that
      step against its OWN converged image -- rtvg against `rtvg reference`
      (f64, step --ref-step), VTK against VTK at step --vtk-ref-step;
  (c) the speed ratio at equal self-error: for each VTK step, VTK's time
      over rtvg's time interpolated (log time, linear in PSNR) at the same
      self-PSNR ("<=" / ">=" where rtvg's steps do not bracket it);
  (d) the cross-model difference: PSNR of rtvg's converged image against
      VTK's -- what the two models disagree on (vertex- vs cell-centred
      samples, gradient estimators, lighting), which no step removes.

The scene comes from `rtvg scene --json` (the TF's control points in data
units whatever form the file used: points, presets, window/level, ParaView
JSON; camera, light, opacity unit) and the voxels from `rtvg scene
--write-volume` (any format rtvg reads, as the scene resolved it), so VTK
renders exactly what rtvg reads.

Setup (once):  python3 -m venv target/vtk-venv && target/vtk-venv/bin/pip install vtk numpy
Run:           target/vtk-venv/bin/python tools/vtk_compare.py tools/scenes/bonsai.toml
               target/vtk-venv/bin/python tools/vtk_compare.py --suite --json target/vtk-suite.json

Conventions matched (the project's peer notes): VTK places voxel i at
origin + i * spacing, rtvg at the centre of cell i of a box centred on the
origin, so VTK's origin is -extent/2 + spacing/2; VTK's scalar opacity is per
ScalarOpacityUnitDistance = rtvg's opacity unit; the camera's view angle is
vertical in both; VTK's Phong coefficients are the scene's; auto-adjusted
sample distances and jittering are off; VTK's linear 8-bit output is
sRGB-encoded as rtvg's is before any comparison.
"""
import argparse
import gzip
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
import vtk  # noqa: E402
from vtk.util import numpy_support  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def read_nrrd(path):
    """The gzip NRRD `rtvg convert` writes (attached data, x fastest)."""
    with open(path, "rb") as f:
        raw = f.read()
    head, _, body = raw.partition(b"\n\n")
    fields = {}
    for line in head.decode("latin-1").splitlines()[1:]:
        if line.startswith("#") or ": " not in line:
            continue
        k, v = line.split(": ", 1)
        fields[k.strip().lower()] = v.strip()
    types = {"uchar": np.uint8, "uint8": np.uint8, "unsigned char": np.uint8, "ushort": np.uint16,
             "uint16": np.uint16, "unsigned short": np.uint16, "short": np.int16, "int16": np.int16,
             "signed short": np.int16, "float": np.float32}
    dt = np.dtype(types[fields["type"]])
    if fields.get("endian", "little") == "big":
        dt = dt.newbyteorder(">")
    sizes = [int(s) for s in fields["sizes"].split()]
    if fields.get("encoding", "raw") in ("gzip", "gz"):
        body = gzip.decompress(body)
    n = sizes[0] * sizes[1] * sizes[2]
    data = np.frombuffer(body[: n * dt.itemsize], dtype=dt).astype(dt.newbyteorder("="))
    return data.reshape(sizes[2], sizes[1], sizes[0])


def run(cmd, **kw):
    p = subprocess.run(cmd, capture_output=True, text=True, **kw)
    if p.returncode != 0:
        sys.exit(f"{' '.join(cmd)}\n{p.stdout}{p.stderr}")
    return p


class Vtk:
    """One VTK pipeline for a resolved scene; render(step) times frames."""

    def __init__(self, scene, data, gpu_mapper):
        v, tf, cam, light, r = (scene[k] for k in ("volume", "transfer_function", "camera", "light", "render"))
        self.w, self.h = r["width"], r["height"]
        spacing = v["spacing"]
        self.min_spacing = min(spacing)
        nz, ny, nx = data.shape
        img = vtk.vtkImageData()
        img.SetDimensions(nx, ny, nz)
        img.SetSpacing(*spacing)
        img.SetOrigin(*[lo + s / 2 for lo, s in zip(v["box_min"], spacing)])
        img.GetPointData().SetScalars(numpy_support.numpy_to_vtk(data.ravel(order="C"), deep=True))
        ctf = vtk.vtkColorTransferFunction()
        otf = vtk.vtkPiecewiseFunction()
        for val, cr, cg, cb, a in tf["points"]:
            raw = (val - v["intercept"]) / v["slope"]
            ctf.AddRGBPoint(raw, cr, cg, cb)
            otf.AddPoint(raw, a)
        prop = vtk.vtkVolumeProperty()
        prop.SetColor(ctf)
        prop.SetScalarOpacity(otf)
        prop.SetScalarOpacityUnitDistance(r["opacity_unit_world"])
        prop.SetInterpolationTypeToLinear()
        if r["shading"]:
            prop.ShadeOn()
            prop.SetAmbient(light["ambient"])
            prop.SetDiffuse(light["diffuse"])
            prop.SetSpecular(light["specular"])
            prop.SetSpecularPower(light["shininess"])
        else:
            prop.ShadeOff()
        self.gpu = gpu_mapper
        m = vtk.vtkOpenGLGPUVolumeRayCastMapper() if gpu_mapper else vtk.vtkFixedPointVolumeRayCastMapper()
        m.SetInputData(img)
        m.SetAutoAdjustSampleDistances(0)
        m.SetLockSampleDistanceToInputSpacing(0)
        if gpu_mapper:
            m.SetUseJittering(0)
        else:
            m.SetImageSampleDistance(1.0)
        self.mapper = m
        actor = vtk.vtkVolume()
        actor.SetMapper(m)
        actor.SetProperty(prop)
        ren = vtk.vtkRenderer()
        ren.AddVolume(actor)
        ren.SetBackground(*r["background"][:3])
        win = vtk.vtkRenderWindow()
        win.SetOffScreenRendering(1)
        win.AddRenderer(ren)
        win.SetSize(self.w, self.h)
        c = ren.GetActiveCamera()
        c.SetPosition(*cam["eye"])
        c.SetFocalPoint(*cam["target"])
        c.SetViewUp(*cam["up"])
        c.SetViewAngle(cam["fov_y"])
        ren.ResetCameraClippingRange()
        self.cam, self.ren, self.win = c, ren, win
        self.grab = vtk.vtkWindowToImageFilter()
        self.grab.SetInput(win)
        self.grab.SetInputBufferTypeToRGB()
        self.grab.ReadFrontBufferOff()

    def frame(self):
        self.win.Render()
        self.grab.Modified()
        self.grab.Update()

    def image(self):
        out = self.grab.GetOutput()
        pix = numpy_support.vtk_to_numpy(out.GetPointData().GetScalars()).reshape(self.h, self.w, -1)
        return srgb_encode(pix[::-1, :, :3])

    def render(self, step, frames):
        """Median ms per frame over `frames` frames turning 0.5 degrees each
        (as `rtvg bench`), after one warm-up; then the image at the start."""
        self.mapper.SetSampleDistance(step * self.min_spacing)
        self.frame()
        times = []
        for _ in range(frames):
            self.cam.Azimuth(0.5)
            t0 = time.perf_counter()
            self.frame()
            times.append((time.perf_counter() - t0) * 1e3)
        self.cam.Azimuth(-0.5 * frames)
        self.ren.ResetCameraClippingRange()
        self.frame()
        return statistics.median(times), self.image()


def srgb_encode(lin8):
    """VTK composites linear values and writes them to the 8-bit framebuffer
    as they are; rtvg encodes the same linear values as sRGB."""
    c = lin8.astype(np.float64) / 255.0
    s = np.where(c <= 0.0031308, 12.92 * c, 1.055 * np.power(c, 1.0 / 2.4) - 0.055)
    return np.round(np.clip(s, 0, 1) * 255.0).astype(np.uint8)


def read_png(path):
    r = vtk.vtkPNGReader()
    r.SetFileName(path)
    r.Update()
    o = r.GetOutput()
    w, h, _ = o.GetDimensions()
    a = numpy_support.vtk_to_numpy(o.GetPointData().GetScalars()).reshape(h, w, -1)
    return a[::-1, :, :3]


def psnr(a, b):
    d = a.astype(np.float64) - b.astype(np.float64)
    rmse = float(np.sqrt(np.mean(d * d)))
    return float("inf") if rmse == 0 else 20 * math.log10(255.0 / rmse)


def at_equal_error(points, target):
    """rtvg's ms at self-PSNR `target` from (psnr, ms) points: log-linear
    interpolation between the two points that bracket it; outside them the
    nearest point and a bound ('>=' when even rtvg's largest step is more
    accurate, so rtvg would be faster still; '<=' when its finest is not
    accurate enough)."""
    pts = sorted((p, t) for p, t in points if math.isfinite(p))
    if not pts:
        return None, "?"
    if target <= pts[0][0]:
        return pts[0][1], ">="
    if target >= pts[-1][0]:
        return pts[-1][1], "<="
    for (p0, t0), (p1, t1) in zip(pts, pts[1:]):
        if p0 <= target <= p1:
            f = (target - p0) / (p1 - p0) if p1 > p0 else 0.0
            return math.exp(math.log(t0) + f * (math.log(t1) - math.log(t0))), "="
    return None, "?"


def compare(args, scene_path, shading, tmp):
    common = ["--size", args.size, "--shading", "true" if shading else "false"]
    sj = os.path.join(tmp, "scene.json")
    nrrd = os.path.join(tmp, "volume.nrrd")
    run([args.rtvg, "scene", scene_path, "--json", sj, "--write-volume", nrrd] + common)
    with open(sj) as f:
        scene = json.load(f)
    data = read_nrrd(nrrd)
    steps = [float(s) for s in args.steps.split(",")]
    label = f"{os.path.basename(scene_path)} {'shaded' if shading else 'unshaded'}"
    print(f"\n== {label}: {scene['volume']['dims']} {scene['volume']['dtype']}, {args.size}", flush=True)
    ref_png = os.path.join(tmp, "rtvg-reference.png")
    t0 = time.perf_counter()
    run([args.rtvg, "reference", scene_path, "-o", ref_png, "--ref-step", str(args.ref_step)] + common)
    print(f"  rtvg reference (step {args.ref_step}) in {time.perf_counter() - t0:.0f} s", flush=True)
    rtvg_ref = read_png(ref_png)
    v = Vtk(scene, data, args.gpu_mapper)
    t0 = time.perf_counter()
    _, vtk_ref = v.render(args.vtk_ref_step, 1)
    print(f"  VTK converged (step {args.vtk_ref_step}) in {time.perf_counter() - t0:.0f} s", flush=True)
    rt = {s: [] for s in steps}
    vt = {s: [] for s in steps}
    vtk_img = {}
    bj = os.path.join(tmp, "bench.json")
    for r in range(args.rounds):
        def rtvg_round():
            run([args.rtvg, "bench", scene_path, "--no-error", "--no-preint", "--no-plain", "--steps", args.steps,
                 "--frames", str(args.frames), "--warmup", "1", "--json", bj] + common)
            with open(bj) as f:
                rows = json.load(f)["rows"]
            for row in rows:
                if row["skipping"] and not row["preintegrated"]:
                    s = min(steps, key=lambda x: abs(x - row["step"]))
                    rt[s].append(row["frame_ms"])

        def vtk_round():
            for s in steps:
                ms, img = v.render(s, args.frames)
                vt[s].append(ms)
                vtk_img[s] = img

        first, second = (rtvg_round, vtk_round) if r % 2 == 0 else (vtk_round, rtvg_round)
        first()
        second()
        print(f"  round {r + 1}: " + ", ".join(f"{s}: {rt[s][-1]:.0f}/{vt[s][-1]:.0f} ms" for s in steps),
              flush=True)
    rows = []
    for s in steps:
        png = os.path.join(tmp, f"rtvg-{s}.png")
        run([args.rtvg, "render", scene_path, "--step", str(s), "-o", png] + common)
        ratios = [b / a for a, b in zip(rt[s], vt[s])]
        rows.append({
            "step": s,
            "rtvg_ms": statistics.median(rt[s]), "vtk_ms": statistics.median(vt[s]),
            "rtvg_self_psnr": psnr(read_png(png), rtvg_ref), "vtk_self_psnr": psnr(vtk_img[s], vtk_ref),
            "same_step_ratio": statistics.median(vt[s]) / statistics.median(rt[s]),
            "ratio_spread": [min(ratios), max(ratios)],
        })
    curve = [(row["rtvg_self_psnr"], row["rtvg_ms"]) for row in rows]
    for row in rows:
        t, how = at_equal_error(curve, row["vtk_self_psnr"])
        row["rtvg_ms_at_vtk_error"] = t
        row["equal_error_ratio"] = row["vtk_ms"] / t if t else None
        row["equal_error_bound"] = how
    cross = psnr(rtvg_ref, vtk_ref)
    print(f"  {'step':>5} | {'rtvg ms':>8} {'self dB':>7} | {'VTK ms':>8} {'self dB':>7} | same-step ratio (rounds)"
          f" | equal-error ratio")
    for row in rows:
        eq = (f"{row['equal_error_bound'] if row['equal_error_bound'] != '=' else ''}"
              f"{row['equal_error_ratio']:.2f}x" if row["equal_error_ratio"] else "?")
        print(f"  {row['step']:>5} | {row['rtvg_ms']:8.1f} {row['rtvg_self_psnr']:7.2f} | {row['vtk_ms']:8.1f} "
              f"{row['vtk_self_psnr']:7.2f} | {row['same_step_ratio']:.2f}x ({row['ratio_spread'][0]:.2f}-"
              f"{row['ratio_spread'][1]:.2f}) | {eq} (rtvg {row['rtvg_ms_at_vtk_error']:.1f} ms at VTK's error)")
    print(f"  cross-model: rtvg converged vs VTK converged PSNR {cross:.2f} dB", flush=True)
    for name, img in (("vtk-reference", vtk_ref),) + tuple((f"vtk-{s}", vtk_img[s]) for s in steps):
        save_png(os.path.join(tmp, name + ".png"), img)
    return {"scene": scene_path, "shading": shading, "size": args.size, "dims": scene["volume"]["dims"],
            "dtype": scene["volume"]["dtype"], "cross_model_psnr": cross, "rounds": args.rounds,
            "frames": args.frames, "rows": rows, "images": tmp}


def save_png(path, pix):
    out = vtk.vtkImageData()
    h, w, _ = pix.shape
    out.SetDimensions(w, h, 1)
    out.GetPointData().SetScalars(numpy_support.numpy_to_vtk(np.ascontiguousarray(pix[::-1]).reshape(-1, 3), deep=True))
    wr = vtk.vtkPNGWriter()
    wr.SetFileName(path)
    wr.SetInputData(out)
    wr.Write()


def suite_scenes(data_dir):
    with open(os.path.join(data_dir, "index.json")) as f:
        names = [e["name"] for e in json.load(f)]
    scenes = []
    for n in names:
        p = os.path.join(ROOT, "tools", "scenes", n + ".toml")
        if not os.path.exists(p):
            sys.exit(f"--suite: no scene tools/scenes/{n}.toml for the volume {n}")
        scenes.append(p)
    return scenes


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("scenes", nargs="*")
    ap.add_argument("--suite", action="store_true", help="every volume in $RTVG_DATA (default ../shared/data)")
    ap.add_argument("--size", default="512x512")
    ap.add_argument("--steps", default="0.25,0.5,1,2,4", help="sample distances in voxels, both renderers")
    ap.add_argument("--shading", default="both", choices=["both", "true", "false"])
    ap.add_argument("--frames", type=int, default=3, help="timed frames per step and round")
    ap.add_argument("--rounds", type=int, default=3, help="alternating rounds of rtvg and VTK")
    ap.add_argument("--ref-step", type=float, default=1.0 / 16.0, help="rtvg reference step (voxels)")
    ap.add_argument("--vtk-ref-step", type=float, default=1.0 / 16.0, help="VTK's converged-image step (voxels)")
    ap.add_argument("--gpu-mapper", action="store_true", help="VTK's GPU mapper (llvmpipe) instead of the CPU one")
    ap.add_argument("--rtvg", default=os.path.join(ROOT, "target", "release", "rtvg"))
    ap.add_argument("--json", help="write every row here")
    args = ap.parse_args()
    data_dir = os.environ.setdefault("RTVG_DATA", os.path.normpath(os.path.join(ROOT, "..", "shared", "data")))
    scenes = list(args.scenes) + (suite_scenes(data_dir) if args.suite else [])
    if not scenes:
        ap.error("give scenes or --suite")
    shadings = {"both": [False, True], "true": [True], "false": [False]}[args.shading]
    results = []
    for sp in scenes:
        for sh in shadings:
            results.append(compare(args, sp, sh, tempfile.mkdtemp(prefix="rtvg-vtk-")))
            if args.json:
                with open(args.json, "w") as f:
                    json.dump(results, f, indent=1)
    mapper = "vtkOpenGLGPUVolumeRayCastMapper (llvmpipe)" if args.gpu_mapper else "vtkFixedPointVolumeRayCastMapper"
    print(f"\nsummary (VTK {mapper}; ratios are VTK ms / rtvg ms, > 1: rtvg faster)")
    print(f"  {'scene':<22} {'shading':<8} {'same step 0.5':>14} {'equal error @VTK 0.5':>21} "
          f"{'@VTK 1':>9} {'cross-model dB':>15}")
    for res in results:
        by = {row["step"]: row for row in res["rows"]}

        def eq(s):
            row = by.get(s)
            if not row or not row["equal_error_ratio"]:
                return "-"
            b = row["equal_error_bound"]
            return f"{b if b != '=' else ''}{row['equal_error_ratio']:.2f}x"
        same = f"{by[0.5]['same_step_ratio']:.2f}x" if 0.5 in by else "-"
        print(f"  {os.path.basename(res['scene']):<22} {'on' if res['shading'] else 'off':<8} {same:>14} "
              f"{eq(0.5):>21} {eq(1.0):>9} {res['cross_model_psnr']:>15.2f}")


if __name__ == "__main__":
    main()
