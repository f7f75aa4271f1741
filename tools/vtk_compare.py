#!/usr/bin/env python3
"""Side-by-side timing and error of rtvg and VTK on the same scene.

Renders an rtvg scene (volume, transfer function, camera, image size, sample
distance, shading) with VTK's vtkFixedPointVolumeRayCastMapper (the fastest
VTK path on a CPU-only machine; --gpu-mapper adds vtkOpenGLGPUVolumeRayCastMapper
on Mesa's llvmpipe through EGL) and with `rtvg bench`, alternating the runs of
the two so machine noise cancels, and prints seconds per frame and the error of
each against rtvg's CPU reference image (`rtvg reference`), on the 8-bit sRGB
output (RMSE in 8-bit units and PSNR).

Setup (once):  python3 -m venv target/vtk-venv && target/vtk-venv/bin/pip install vtk numpy
Run:           target/vtk-venv/bin/python tools/vtk_compare.py tools/scenes/bonsai.toml [--shading false]

Conventions matched (see the project's peer notes): VTK places voxel i at
origin + i * spacing, rtvg at the centre of cell i of a box centred on the
origin, so VTK's origin is -extent/2 + spacing/2; VTK's scalar opacity is per
ScalarOpacityUnitDistance = rtvg's opacity unit (the smallest spacing); the
camera's view angle is vertical in both; VTK's Phong coefficients are set to
the scene's light; auto-adjusted sample distances and jittering are off.
"""
import argparse
import gzip
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
import tomllib

import numpy as np

os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
import vtk  # noqa: E402
from vtk.util import numpy_support  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def read_nrrd(path):
    """Minimal NRRD reader (the subset rtvg's example volumes use)."""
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
    if "data file" in fields:
        with open(os.path.join(os.path.dirname(path), fields["data file"]), "rb") as f:
            body = f.read()
    if fields.get("encoding", "raw") in ("gzip", "gz"):
        body = gzip.decompress(body)
    spacing = [1.0, 1.0, 1.0]
    if "spacings" in fields:
        spacing = [float(s) for s in fields["spacings"].split()]
    elif "space directions" in fields:
        vecs = fields["space directions"].replace("(", " ").replace(")", " ").split()
        vs = [np.array([float(c) for c in v.split(",")]) for v in vecs if v != "none"]
        spacing = [float(np.linalg.norm(v)) for v in vs]
    n = sizes[0] * sizes[1] * sizes[2]
    data = np.frombuffer(body[: n * dt.itemsize], dtype=dt).astype(dt.newbyteorder("="))
    return data.reshape(sizes[2], sizes[1], sizes[0]), spacing


def expand(path, scene_dir):
    p = os.path.expandvars(path)
    if "${" in p:
        sys.exit(f"{path}: set the environment variable it names (e.g. RTVG_DATA)")
    return p if os.path.isabs(p) else os.path.join(scene_dir, p)


def tf_points(tfs, vrange):
    """The scene's transfer function as (value, r, g, b, a) points: explicit
    points, or the preset the rtvg binary would pick (asked from `rtvg`)."""
    if "points" in tfs and "window" not in tfs:
        return [tuple(p) for p in tfs["points"]]
    sys.exit("vtk_compare: only scenes with explicit [transfer_function] points are supported")


def vtk_render(scene, scene_dir, width, height, step, shading, frames, gpu_mapper):
    vol = scene["volume"]
    data, spacing = read_nrrd(expand(vol["file"], scene_dir))
    if "spacing" in vol:
        spacing = vol["spacing"]
    slope, intercept = vol.get("slope", 1.0), vol.get("intercept", 0.0)
    nz, ny, nx = data.shape
    img = vtk.vtkImageData()
    img.SetDimensions(nx, ny, nz)
    img.SetSpacing(*spacing)
    extent = [nx * spacing[0], ny * spacing[1], nz * spacing[2]]
    img.SetOrigin(*[-e / 2 + s / 2 for e, s in zip(extent, spacing)])
    arr = numpy_support.numpy_to_vtk(data.ravel(order="C"), deep=True)
    img.GetPointData().SetScalars(arr)

    pts = tf_points(scene.get("transfer_function", {}), None)
    ctf = vtk.vtkColorTransferFunction()
    otf = vtk.vtkPiecewiseFunction()
    for v, r, g, b, a in pts:
        raw = (v - intercept) / slope
        ctf.AddRGBPoint(raw, r, g, b)
        otf.AddPoint(raw, a)
    prop = vtk.vtkVolumeProperty()
    prop.SetColor(ctf)
    prop.SetScalarOpacity(otf)
    prop.SetScalarOpacityUnitDistance(min(spacing))
    prop.SetInterpolationTypeToLinear()
    light = scene.get("light", {})
    if shading:
        prop.ShadeOn()
        prop.SetAmbient(light.get("ambient", 0.25))
        prop.SetDiffuse(light.get("diffuse", 0.7))
        prop.SetSpecular(light.get("specular", 0.3))
        prop.SetSpecularPower(light.get("shininess", 32.0))
    else:
        prop.ShadeOff()

    mapper = vtk.vtkOpenGLGPUVolumeRayCastMapper() if gpu_mapper else vtk.vtkFixedPointVolumeRayCastMapper()
    mapper.SetInputData(img)
    mapper.SetAutoAdjustSampleDistances(0)
    mapper.SetSampleDistance(step * min(spacing))
    if not gpu_mapper:
        mapper.SetImageSampleDistance(1.0)
        mapper.SetLockSampleDistanceToInputSpacing(0)
    else:
        mapper.SetUseJittering(0)
        mapper.SetLockSampleDistanceToInputSpacing(0)
    actor = vtk.vtkVolume()
    actor.SetMapper(mapper)
    actor.SetProperty(prop)
    ren = vtk.vtkRenderer()
    ren.AddVolume(actor)
    bg = scene.get("render", {}).get("background", [0, 0, 0, 1])
    ren.SetBackground(*bg[:3])
    win = vtk.vtkRenderWindow()
    win.SetOffScreenRendering(1)
    win.AddRenderer(ren)
    win.SetSize(width, height)

    cam_spec = scene.get("camera", {})
    cam = ren.GetActiveCamera()
    fov = cam_spec.get("fov", 30.0)
    target = cam_spec.get("target", [0, 0, 0])
    if "eye" in cam_spec:
        eye, up = cam_spec["eye"], cam_spec.get("up", [0, 0, 1])
    else:
        import math
        az, el = math.radians(cam_spec.get("azimuth", 30.0)), math.radians(cam_spec.get("elevation", 20.0))
        radius = 0.5 * math.sqrt(sum(e * e for e in extent))
        dist = cam_spec.get("distance", 1.05 * radius / math.sin(math.radians(fov) / 2))
        eye = [target[0] + dist * math.cos(el) * math.cos(az), target[1] + dist * math.cos(el) * math.sin(az),
               target[2] + dist * math.sin(el)]
        up = [0, 0, 1]
    cam.SetPosition(*eye)
    cam.SetFocalPoint(*target)
    cam.SetViewUp(*up)
    cam.SetViewAngle(fov)
    ren.ResetCameraClippingRange()

    grab = vtk.vtkWindowToImageFilter()
    grab.SetInput(win)
    grab.SetInputBufferTypeToRGB()
    grab.ReadFrontBufferOff()
    win.Render()  # warm-up: builds the mapper's tables
    times = []
    for i in range(frames):
        cam.Azimuth(0.5 if i else 0.0)
        t0 = time.perf_counter()
        win.Render()
        grab.Modified()
        grab.Update()
        times.append(time.perf_counter() - t0)
    cam.Azimuth(-0.5 * (frames - 1))
    win.Render()
    grab.Modified()
    grab.Update()
    out = grab.GetOutput()
    pix = numpy_support.vtk_to_numpy(out.GetPointData().GetScalars()).reshape(height, width, -1)[::-1, :, :3]
    return statistics.median(times), srgb_encode(pix)


def srgb_encode(lin8):
    """VTK composites linear values and writes them to the 8-bit framebuffer
    as they are; rtvg and its reference encode the same linear values as
    sRGB. Encode VTK's output the same way before comparing (the blending
    math is linear in both)."""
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


def err(a, b):
    d = a.astype(np.float64) - b.astype(np.float64)
    rmse = float(np.sqrt(np.mean(d * d)))
    psnr = float("inf") if rmse == 0 else 20 * np.log10(255.0 / rmse)
    return rmse, psnr


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("scene")
    ap.add_argument("--size", default="512x512")
    ap.add_argument("--step", type=float, default=0.5, help="sample distance in voxels")
    ap.add_argument("--rtvg-step", type=float, default=None,
                    help="rtvg's sample distance if different (compare at equal error: rtvg's larger step against VTK's)")
    ap.add_argument("--shading", default=None, help="true|false (default: the scene's)")
    ap.add_argument("--frames", type=int, default=5)
    ap.add_argument("--rounds", type=int, default=3, help="alternating rounds of rtvg and VTK")
    ap.add_argument("--gpu-mapper", action="store_true", help="VTK's GPU mapper (llvmpipe) instead of the CPU one")
    ap.add_argument("--rtvg", default=os.path.join(ROOT, "target", "release", "rtvg"))
    ap.add_argument("--ref-step", type=float, default=1.0 / 16.0)
    args = ap.parse_args()
    w, h = (int(x) for x in args.size.split("x"))
    with open(args.scene, "rb") as f:
        scene = tomllib.load(f)
    scene_dir = os.path.dirname(os.path.abspath(args.scene))
    shading = scene.get("render", {}).get("shading", True) if args.shading is None else args.shading == "true"
    rstep = args.rtvg_step or args.step
    common = ["--size", args.size, "--shading", "true" if shading else "false"]
    tmp = tempfile.mkdtemp(prefix="rtvg-vtk-")
    ref_png = os.path.join(tmp, "reference.png")
    print(f"reference: rtvg reference (step {args.ref_step} voxel) ...", flush=True)
    subprocess.run([args.rtvg, "reference", args.scene, "-o", ref_png, "--ref-step", str(args.ref_step)] + common,
                   check=True, stdout=subprocess.DEVNULL)
    ref = read_png(ref_png)
    rtvg_png = os.path.join(tmp, "rtvg.png")
    rt_times, vtk_times = [], []
    vtk_pix = None
    for r in range(args.rounds):
        out = subprocess.run([args.rtvg, "bench", args.scene, "--no-error", "--no-preint", "--steps", str(rstep),
                              "--frames", str(args.frames), "--json", os.path.join(tmp, "b.json")] + common,
                             check=True, capture_output=True, text=True)
        with open(os.path.join(tmp, "b.json")) as f:
            rt_times.append(json.load(f)["rows"][0]["frame_ms"] / 1e3)
        t, vtk_pix = vtk_render(scene, scene_dir, w, h, args.step, shading, args.frames, args.gpu_mapper)
        vtk_times.append(t)
        print(f"round {r + 1}: rtvg {rt_times[-1]:.3f} s/frame, VTK {t:.3f} s/frame", flush=True)
    subprocess.run([args.rtvg, "render", args.scene, "-o", rtvg_png, "--step", str(rstep)] + common, check=True,
                   stdout=subprocess.DEVNULL)
    rt_pix = read_png(rtvg_png)
    e_rt, e_vtk, e_rv = err(rt_pix, ref), err(vtk_pix, ref), err(rt_pix, vtk_pix)
    mapper = "vtkOpenGLGPUVolumeRayCastMapper (llvmpipe)" if args.gpu_mapper else "vtkFixedPointVolumeRayCastMapper"
    mrt, mvtk = statistics.median(rt_times), statistics.median(vtk_times)
    print(f"\nscene {args.scene} at {args.size}, {'shaded' if shading else 'unshaded'}")
    print(f"  rtvg (lavapipe), step {rstep}: {mrt * 1e3:8.1f} ms/frame   error vs reference: RMSE {e_rt[0]:.2f}/255, PSNR {e_rt[1]:.2f} dB")
    print(f"  VTK {mapper}, step {args.step}: {mvtk * 1e3:8.1f} ms/frame   error vs reference: RMSE {e_vtk[0]:.2f}/255, PSNR {e_vtk[1]:.2f} dB")
    print(f"  rtvg vs VTK image difference: RMSE {e_rv[0]:.2f}/255, PSNR {e_rv[1]:.2f} dB")
    print(f"  speed ratio (VTK / rtvg): {mvtk / mrt:.2f}x (medians of {args.rounds} alternating rounds)")
    print(f"  images in {tmp}")
    out = vtk.vtkImageData()
    out.SetDimensions(w, h, 1)
    out.GetPointData().SetScalars(numpy_support.numpy_to_vtk(np.ascontiguousarray(vtk_pix[::-1]).reshape(-1, 3), deep=True))
    wr = vtk.vtkPNGWriter()
    wr.SetFileName(os.path.join(tmp, "vtk.png"))
    wr.SetInputData(out)
    wr.Write()


if __name__ == "__main__":
    main()
