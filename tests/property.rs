//! A property test of the GPU renderer against the CPU reference: random
//! valid scenes from fixed seeds — dims 1..=40 per axis, anisotropic
//! spacings from 1e-7 to 1e17, values scaled over 1e-40..3e37 (subnormal
//! to ~1e38 with the offsets),
//! random piecewise-linear TFs, cameras outside and inside the volume,
//! shading on or off, DVR or MIP, a clip plane or a crop box now and then,
//! opaque meshes (rotated boxes and quads in, around or through the volume)
//! now and then, bricks of 4 to 32 — each rendered small on the GPU and by
//! the reference sampling the GPU's positions, and held to the parity bound
//! derived in tests/gpu.rs (only f32 arithmetic and the 4096-entry TF table
//! differ); pixels on a mesh silhouette, where rasterized coverage and the
//! exact intersection may disagree, are counted instead (tests/geometry.rs).
//!
//! CI runs `RTVG_PROPERTY_CASES` cases (default 24); `tools/property_sweep.sh`
//! runs more. A failure prints its seed; each becomes a named regression
//! test below.

use crate::common;

use common::*;
use glam::DVec3;
use rtvg::geometry::{transform, Geometry, Material, Mesh, MeshInstance};
use rtvg::model::{BlendMode, Camera, ClipPlane, Gradients};
use rtvg::render::{Renderer, RendererOptions, NO_GEOMETRY_T};
use rtvg::tf::{ControlPoint, TransferFunction};
use rtvg::volume::{Generated, GeneratedKind, Volume, VoxelData};
use std::path::Path;

/// xorshift64*: small, fixed and reproducible.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }
    fn unit(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }
    fn int(&mut self, lo: usize, hi: usize) -> usize {
        lo + (self.next() % (hi - lo + 1) as u64) as usize
    }
    fn chance(&mut self, p: f64) -> bool {
        self.unit() < p
    }
}

struct Drawn {
    volume: Volume,
    tf: TransferFunction,
    camera: Camera,
    settings: rtvg::model::RenderSettings,
    brick: usize,
    geometry: Option<Geometry>,
    summary: String,
}

/// Silhouette and crease pixels allowed per image: a pixel centre lies
/// within 1/256 px of a line with probability 2/256 per px of its length
/// (tests/geometry.rs), and edges in a 24^2 image are < 300 px long: ~2
/// expected, 8 allowed.
const MAX_SILHOUETTE_MISMATCH: usize = 8;

/// Whether pixel (x, y)'s centre lies within the rasterizer's sub-pixel
/// precision (1/256 px) of a mesh silhouette or crease: the exact rays
/// that far off the centre see a different surface (coverage, material or
/// shading normal), so the GPU's rasterized choice of triangle may
/// legitimately differ from the reference's.
fn on_mesh_edge(g: &Geometry, cam: &Camera, x: u32, y: u32, w: u32, h: u32) -> bool {
    let fwd = cam.basis().2;
    let hit = |dx: f64, dy: f64| {
        let dir = cam.ray_dir(x as f64 + dx, y as f64 + dy, w, h);
        let (tn, tf) = (cam.near / dir.dot(fwd), cam.far / dir.dot(fwd));
        g.intersect(cam.eye, dir, tn, tf)
    };
    let c = hit(0.0, 0.0);
    let d = 1.0 / 256.0;
    [(d, 0.0), (-d, 0.0), (0.0, d), (0.0, -d)]
        .iter()
        .any(|&(dx, dy)| match (&c, hit(dx, dy)) {
            (None, None) => false,
            (Some(a), Some(b)) => a.material != b.material || (a.normal - b.normal).length() > 1e-3,
            _ => true,
        })
}

/// 1..=2 opaque meshes: boxes of any orientation and size from 5% to 80% of
/// the volume's radius r, or quads, centred anywhere within 0.8 r.
fn draw_meshes(g: &mut Rng, r: f64) -> Geometry {
    let n = g.int(1, 2);
    let instances: Vec<MeshInstance> = (0..n)
        .map(|_| {
            let c = DVec3::new(g.range(-0.8, 0.8), g.range(-0.8, 0.8), g.range(-0.8, 0.8)) * r;
            let rot = DVec3::new(
                g.range(0.0, 360.0),
                g.range(0.0, 360.0),
                g.range(0.0, 360.0),
            );
            let e = r * g.range(0.05, 0.8);
            let mesh = if g.chance(0.5) {
                Mesh::cube()
            } else {
                Mesh {
                    name: "quad".into(),
                    positions: vec![
                        DVec3::new(-0.5, -0.5, 0.0),
                        DVec3::new(0.5, -0.5, 0.0),
                        DVec3::new(0.5, 0.5, 0.0),
                        DVec3::new(-0.5, 0.5, 0.0),
                    ],
                    normals: None,
                    triangles: vec![[0, 1, 2], [0, 2, 3]],
                }
            };
            let scale = DVec3::new(
                e * g.range(0.5, 2.0),
                e * g.range(0.5, 2.0),
                e * g.range(0.5, 2.0),
            );
            MeshInstance {
                mesh,
                transform: transform(c, rot, scale),
                material: Material {
                    color: [g.unit(), g.unit(), g.unit()],
                    ..Default::default()
                },
            }
        })
        .collect();
    Geometry::new(&instances).unwrap()
}

fn draw(seed: u64) -> Drawn {
    let mut g = Rng(seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1);
    for _ in 0..4 {
        g.next();
    }
    let dims = [g.int(1, 40), g.int(1, 40), g.int(1, 40)];
    let base = 10f64.powf(g.range(-7.0, 17.0));
    let spacing = [
        base * g.range(0.5, 2.0),
        base * g.range(0.5, 2.0),
        base * g.range(0.5, 2.0),
    ];
    let field = Generated {
        kind: GeneratedKind::MarschnerLobb,
        dims,
        spacing,
    }
    .build()
    .unwrap();
    let VoxelData::F32(f) = &field.data else {
        unreachable!()
    };
    let scale = 10f64.powf(g.range(-40.0, 37.5));
    let offset = scale * g.range(-2.0, 2.0);
    let data: Vec<f32> = f
        .iter()
        .map(|&x| (x as f64 * scale + offset) as f32)
        .collect();
    let volume = Volume::new(Path::new("property"), dims, spacing, VoxelData::F32(data)).unwrap();
    // A TF over the data's range (a little beyond), 2..=5 points.
    let (lo, hi) = (offset, offset + scale);
    let n = g.int(2, 5);
    let mut pts: Vec<ControlPoint> = (0..n)
        .map(|k| ControlPoint {
            value: lo + (hi - lo) * (k as f64 / (n - 1) as f64 + g.range(-0.1, 0.1)),
            color: [g.unit(), g.unit(), g.unit()],
            opacity: if g.chance(0.2) {
                0.0
            } else {
                g.range(0.0, 0.6)
            },
        })
        .collect();
    pts.sort_by(|a, b| a.value.partial_cmp(&b.value).unwrap());
    let tf = TransferFunction::new(pts).unwrap();
    let r = 0.5 * volume.extent().length();
    let inside = g.chance(0.25);
    let dist = if inside {
        r * g.range(0.05, 0.4)
    } else {
        r * g.range(1.8, 6.0)
    };
    let fov = g.range(15.0, 60.0);
    let mut camera = Camera::orbit(
        DVec3::ZERO,
        g.range(0.0, 360.0),
        g.range(-80.0, 80.0),
        dist,
        fov,
    );
    camera.near = (dist * 1e-3).max(r * 1e-6);
    camera.far = dist * 10.0 + 4.0 * r;
    let mut settings = settings(24, 24, g.range(0.3, 1.5));
    settings.shading = g.chance(0.5);
    settings.gradients = if g.chance(0.5) {
        Gradients::OnTheFly
    } else {
        Gradients::Precomputed
    };
    settings.blend = if g.chance(0.2) {
        BlendMode::Mip
    } else {
        BlendMode::Dvr
    };
    if g.chance(0.3) {
        let p = DVec3::new(g.range(-0.3, 0.3), g.range(-0.3, 0.3), g.range(-0.3, 0.3)) * r;
        let nrm = DVec3::new(g.range(-1.0, 1.0), g.range(-1.0, 1.0), g.range(-1.0, 1.0));
        if let Ok(pl) = ClipPlane::new(p, nrm) {
            settings.clip.planes.push(pl);
        }
    } else if g.chance(0.2) {
        let e = volume.extent() * 0.5;
        settings.clip.crop = Some((-e * g.range(0.2, 0.9), e * g.range(0.2, 0.9)));
    }
    let brick = [4, 8, 16, 32][g.int(0, 3)];
    let geometry = g.chance(0.3).then(|| draw_meshes(&mut g, r));
    let summary = format!(
        "dims {dims:?} spacing {:.2e} scale {scale:.1e} {} camera {} shading {} {:?} {:?} clip {} mesh triangles {} brick {brick}",
        base,
        n,
        if inside { "inside" } else { "outside" },
        settings.shading,
        settings.gradients,
        settings.blend,
        settings.clip.planes.len() + settings.clip.crop.is_some() as usize,
        geometry.as_ref().map_or(0, |g| g.triangles.len()),
    );
    Drawn {
        volume,
        tf,
        camera,
        settings,
        brick,
        geometry,
        summary,
    }
}

/// The parity bounds of tests/gpu.rs; with precomputed gradients the p99
/// allows the 16-bit quantization derived there (+4e-3).
fn check(gpu: &rtvg::gpu::Gpu, seed: u64) -> Result<(String, bool), String> {
    let d = draw(seed);
    let opts = RendererOptions {
        brick_size: Some(d.brick),
        ..Default::default()
    };
    let mut r = Renderer::with_options(gpu, &d.volume, &opts).map_err(|e| e.to_string())?;
    let mut case = Case::new(&d.volume, &d.tf, d.camera, d.settings.clone());
    case.geometry = d.geometry.as_ref();
    let out = case.render(&mut r);
    let reference = case.reference(&discrete(d.settings.step));
    assert_eq!(reference.stride, 1);
    // Silhouette and crease pixels (coverage or the surface hit may differ
    // between the GPU's rasterized mesh and the reference's exact
    // intersection) are counted, not compared.
    let (w, h) = (d.settings.width, d.settings.height);
    let cam = &d.camera;
    let fwd = cam.basis().2;
    let mut silhouette = 0;
    let mut dv = Vec::new();
    for y in 0..h {
        for x in 0..w {
            let i = (y * w + x) as usize;
            if let (Some(g), Some(gt)) = (case.geometry, out.geometry_t.as_ref()) {
                let dir = cam.ray_dir(x as f64, y as f64, w, h);
                let (tn, tf) = (cam.near / dir.dot(fwd), cam.far / dir.dot(fwd));
                if g.intersect(cam.eye, dir, tn, tf).is_some() != (gt[i] < NO_GEOMETRY_T)
                    || on_mesh_edge(g, cam, x, y, w, h)
                {
                    silhouette += 1;
                    continue;
                }
            }
            for c in 0..4 {
                dv.push((out.hdr[i][c] as f64 - reference.pixels[i][c]).abs());
            }
        }
    }
    let st = stats(dv);
    let p99 = if d.settings.shading && d.settings.gradients == Gradients::Precomputed {
        5e-3 + 4e-3
    } else {
        5e-3
    };
    let covered = out.hdr.iter().filter(|p| p[3] > 1e-3).count();
    let mesh_px = out
        .geometry_t
        .as_ref()
        .map_or(0, |gt| gt.iter().filter(|&&t| t < NO_GEOMETRY_T).count());
    let line = format!(
        "seed {seed}: {} -> {covered} px covered ({mesh_px} by meshes, {silhouette} on a silhouette), rmse {:.2e} p99 {:.2e}",
        d.summary, st.rmse, st.p99
    );
    if out.hdr.iter().any(|p| p.iter().any(|c| !c.is_finite())) {
        return Err(format!("{line}: non-finite pixels"));
    }
    if silhouette > MAX_SILHOUETTE_MISMATCH {
        return Err(format!(
            "{line}: {silhouette} pixels on a mesh silhouette or crease"
        ));
    }
    if st.rmse < 2e-3 && st.p99 < p99 {
        Ok((line, covered > 20))
    } else {
        Err(line)
    }
}

#[test]
fn random_scenes_match_the_reference() {
    let gpu = gpu();
    let cases: u64 = std::env::var("RTVG_PROPERTY_CASES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(24);
    let first: u64 = std::env::var("RTVG_PROPERTY_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(1);
    let mut failures = Vec::new();
    let mut visible = 0;
    for seed in first..first + cases {
        match check(&gpu, seed) {
            Ok((line, shows)) => {
                visible += shows as u64;
                eprintln!("{line}")
            }
            Err(line) => {
                eprintln!("FAIL {line}");
                failures.push(line);
            }
        }
    }
    eprintln!(
        "property: {} of {cases} cases within the bound (seeds {first}..{}), {visible} with a visible image",
        cases as usize - failures.len(),
        first + cases
    );
    assert!(
        failures.is_empty(),
        "failing seeds:\n{}",
        failures.join("\n")
    );
    // Not vacuous: most drawn scenes show something.
    assert!(
        2 * visible >= cases,
        "only {visible} of {cases} scenes were visible"
    );
    finish(gpu);
}

/// Runs named regression seeds: each failed before the fix its test names.
fn regression(seeds: &[u64]) {
    let gpu = gpu();
    let mut failures = Vec::new();
    for &seed in seeds {
        match check(&gpu, seed) {
            Ok((line, _)) => eprintln!("{line}"),
            Err(line) => failures.push(line),
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
    finish(gpu);
}

/// Spacings from 1e9 to 6e16 with meshes: the mesh shader's ray-plane and
/// barycentric products of three world lengths overflowed f32 (missing or
/// wrong mesh pixels, up to 247 coverage mismatches); edges are now scaled
/// by a power of two near the longest edge first (glsl/geometry/mesh.frag).
#[test]
fn mesh_intersection_products_at_spacings_to_1e17() {
    regression(&[15, 29, 30, 41, 85, 95, 113, 126, 137, 145, 149, 154]);
}

/// Spacing 4.8e16, values scaled by 6e23, shaded: the world-unit gradient
/// and its threshold left the f32 range (RMSE 0.34); gradients are now in
/// uploaded units per smallest voxel spacing (glsl/include/volume.glsl).
#[test]
fn shading_gradients_at_spacing_5e16() {
    regression(&[87]);
}

/// A pixel centre on a box mesh's crease, seen nearly edge-on: the GPU's
/// rasterizer gave it one face, the reference's exact intersection the
/// other (shaded 0.31 against 0.46). Not a renderer error but sub-pixel
/// precision, as at silhouettes: such pixels are now found by offsetting
/// the exact ray 1/256 px (`on_mesh_edge`) and counted, not compared.
#[test]
fn mesh_crease_pixels_are_counted_not_compared() {
    regression(&[983]);
}
