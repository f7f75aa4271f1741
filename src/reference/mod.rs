//! The CPU reference renderer: the GPU's optical model in f64.
//!
//! Rays are the camera's pixel-centre rays, clipped exactly against the
//! volume box, the near plane, the clip region (planes and crop box) and
//! the nearest opaque mesh hit (f64 ray-triangle intersection through a
//! BVH, between the near and far planes) — the analytic twin of the
//! rasterized ray start, ray length and geometry images; the volume is
//! blended over the lit mesh, C = C_vol + (1 - a_vol) C_geom. Each ray's length L is cut into
//! n = ceil(L / h_ref) equal segments, each sampled at its midpoint:
//! alpha = 1 - (1 - a)^(L/n / unit), colour TF(s) * alpha, optionally
//! Blinn-Phong shaded with central-difference gradients (one voxel spacing,
//! as on the GPU), composited front to back with no early termination. The
//! TF is evaluated exactly (no table). The field is either the trilinear
//! reconstruction of the voxels (the GPU's convention exactly: cell-centred,
//! clamp-to-edge) or, for generated volumes, the exact analytic field.
//!
//! Accuracy of the reference itself: the midpoint rule on a smooth
//! integrand has error O(h_ref^2); for piecewise-linear TFs with kinks and
//! trilinear fields the error is O(h_ref) at the kinks. The default h_ref =
//! 1/16 voxel is 8x finer than the finest step the bench sweeps (0.5 voxel),
//! so its own error is at most ~1/8 of that step's error; the test
//! `reference_converges` measures it by halving h_ref (Richardson).

pub mod curvature;
mod light;
mod march;

use light::mesh_lit;
pub use light::shadow_depth;

use crate::geometry::Geometry;
use crate::model::illustrate::StyleTf;
use crate::model::{light_direction, shading, BlendMode, Camera, Light, RenderSettings, ValueMap};
use crate::tf::TransferFunction;
use crate::volume::Volume;
use glam::DVec3;

/// Most samples one reference image may take (see `render`).
pub const MAX_REFERENCE_SAMPLES: f64 = 1e12;

/// Which field the reference integrates.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FieldSource {
    /// Trilinear reconstruction of the voxels (GPU convention).
    Trilinear,
    /// The exact analytic field of a generated volume.
    Analytic,
}

#[derive(Clone, Debug)]
pub struct ReferenceOptions {
    /// Reference step in voxels of the smallest spacing.
    pub step: f64,
    pub field: FieldSource,
    /// Render every `stride`-th pixel in x and y (1 = all).
    pub stride: u32,
    pub threads: usize,
    /// `Some(step in voxels)`: sample exactly as the GPU does without jitter
    /// (midpoints t_k = (k + 1/2) h while t_k < L, stop at the settings'
    /// early-termination alpha) instead of integrating the continuous
    /// model. For parity tests that isolate everything but the sampling.
    pub discrete: Option<f64>,
    /// Curvature flow (deferred isosurfaces): iterations of the flow's
    /// twin (src/model/illustrate.rs flow_iterate) from the noise; None:
    /// until converged (`CurvatureFlow::iterations_to_converge`).
    pub flow_iterations: Option<usize>,
    /// Volume illumination: the shadow rays' step in voxels of the
    /// smallest spacing (midpoint rule, f64, toward each light from every
    /// non-transparent sample).
    pub shadow_step: f64,
    /// `Some(cell)`: the shadow volume's twin instead of a shadow ray per
    /// sample: the optical depths of the f64 shadow rays from the points
    /// of the GPU's lattice (every `cell` voxels from the box's min
    /// corner, src/render/light.rs) interpolated trilinearly, as
    /// glsl/include/scatter.glsl does. For parity tests that isolate the
    /// lattice's interpolation error from everything else.
    pub shadow_lattice: Option<u32>,
    /// Volume illumination: the meshes cast no shadows (they still stop
    /// the eye's rays and show their colour). For tests that measure
    /// what the meshes' shadows change.
    pub ignore_mesh_shadows: bool,
    /// Lights a lit isosurface and lit meshes unshadowed (how much their
    /// shadows change the image).
    pub ignore_iso_shadows: bool,
    /// Hybrid frames lit through deep shadow maps: the light's rays pass
    /// the surfaces unattenuated (what their crossings change).
    pub light_ignores_surfaces: bool,
    /// Bytes the image may take (None: the machine's free memory,
    /// `volume::memory_limit_bytes`); above it `render` is an error.
    pub memory_limit: Option<u64>,
}

impl Default for ReferenceOptions {
    fn default() -> Self {
        ReferenceOptions {
            step: 1.0 / 16.0,
            field: FieldSource::Trilinear,
            stride: 1,
            threads: std::thread::available_parallelism()
                .map(|n| n.get())
                .unwrap_or(2),
            discrete: None,
            flow_iterations: None,
            shadow_step: 0.25,
            shadow_lattice: None,
            ignore_mesh_shadows: false,
            ignore_iso_shadows: false,
            light_ignores_surfaces: false,
            memory_limit: None,
        }
    }
}

/// A reference image: associated colour and alpha (before background) at
/// pixels (x, y) with x, y multiples of `stride`.
#[derive(Clone, Debug)]
pub struct ReferenceImage {
    pub width: u32,
    pub height: u32,
    pub stride: u32,
    /// Row-major over the strided grid.
    pub pixels: Vec<[f64; 4]>,
    /// `BlendMode::Iso` and `Hybrid`: per pixel of the grid, the first hit
    /// (world, f64 bisection and polish) and whether the ray came from the
    /// lower values; empty in the other modes.
    pub iso_hits: Vec<Option<(DVec3, bool)>>,
}

impl ReferenceImage {
    pub fn cols(&self) -> u32 {
        self.width.div_ceil(self.stride)
    }
    pub fn rows(&self) -> u32 {
        self.height.div_ceil(self.stride)
    }
}

/// Exact entry and exit distances of a ray against the box, or None.
pub fn ray_box(origin: DVec3, dir: DVec3, lo: DVec3, hi: DVec3) -> Option<(f64, f64)> {
    let mut t0 = f64::NEG_INFINITY;
    let mut t1 = f64::INFINITY;
    for a in 0..3 {
        let (o, d) = (origin[a], dir[a]);
        if d.abs() < 1e-300 {
            if o < lo[a] || o > hi[a] {
                return None;
            }
        } else {
            let (mut ta, mut tb) = ((lo[a] - o) / d, (hi[a] - o) / d);
            if ta > tb {
                std::mem::swap(&mut ta, &mut tb);
            }
            t0 = t0.max(ta);
            t1 = t1.min(tb);
        }
    }
    (t1 > t0).then_some((t0, t1))
}

/// Renders the reference image. `progress` is called with the number of
/// rows finished so far.
#[allow(clippy::too_many_arguments)]
pub fn render(
    volume: &Volume,
    tf: &TransferFunction,
    value_map: ValueMap,
    camera: &Camera,
    light: &Light,
    settings: &RenderSettings,
    geometry: Option<&Geometry>,
    opts: &ReferenceOptions,
    progress: &(dyn Fn(u32) + Sync),
) -> Result<ReferenceImage, String> {
    if opts.field == FieldSource::Analytic && volume.analytic.is_none() {
        return Err(format!(
            "{}: the analytic reference needs a generated volume",
            volume.name
        ));
    }
    if !(opts.step > 0.0 && opts.step.is_finite()) || opts.stride == 0 {
        return Err("reference step must be positive and stride at least 1".into());
    }
    // The work is bounded before it starts: samples per ray (the volume's
    // diagonal over the step) times rays. At ~1e8 f64 samples per second
    // per core, MAX_REFERENCE_SAMPLES is hours, not a hang.
    let mut per_ray = volume.extent().length() / (opts.step * crate::model::min_spacing(volume));
    if let Some(sc) = &settings.scattering {
        if !(opts.shadow_step > 0.0 && opts.shadow_step.is_finite()) {
            return Err("reference shadow step must be positive".into());
        }
        if sc.shadows != crate::model::scatter::Shadows::None {
            // A shadow ray per light from every sample (at most).
            per_ray *= 1.0
                + sc.lights.len() as f64 * volume.extent().length()
                    / (opts.shadow_step * crate::model::min_spacing(volume));
        }
    }
    let rays = (settings.width.div_ceil(opts.stride) as f64)
        * (settings.height.div_ceil(opts.stride) as f64);
    if per_ray * rays > MAX_REFERENCE_SAMPLES {
        return Err(format!(
            "the reference would take {:.1e} samples ({:.0} per ray over {:.0} rays), more than the {MAX_REFERENCE_SAMPLES:.0e} it accepts: use a larger --ref-step or --ref-stride",
            per_ray * rays,
            per_ray,
            rays
        ));
    }
    // DVR and hybrid style TFs (built once: a sphere map's one style is a copy).
    let styles = matches!(settings.blend, BlendMode::Dvr | BlendMode::Hybrid)
        .then(|| settings.style.volume_styles())
        .flatten();
    let styles = styles.as_deref();
    let stride = opts.stride;
    let (w, h) = (settings.width, settings.height);
    let cols = w.div_ceil(stride);
    let rows = h.div_ceil(stride);
    // The memory is bounded before it is taken: per pixel the traced
    // colour and hit, the image's colour and hit, and the caller's 8-bit
    // and float copies (an upper bound).
    let px = cols as u64 * rows as u64;
    let per_pixel = (2 * std::mem::size_of::<([f64; 4], Option<(DVec3, bool)>)>() + 32) as u64;
    let limit = opts
        .memory_limit
        .unwrap_or_else(crate::volume::memory_limit_bytes);
    if px * per_pixel > limit {
        return Err(format!(
            "a {w}x{h} reference (every {stride} px) needs {:.1} GiB, more than the {:.1} GiB this machine has free: use a smaller --size or a larger --ref-stride",
            (px * per_pixel) as f64 / (1u64 << 30) as f64,
            limit as f64 / (1u64 << 30) as f64
        ));
    }
    let mut pixels = vec![([0f64; 4], None); px as usize];
    let threads = opts.threads.max(1);
    let done = std::sync::atomic::AtomicU32::new(0);
    let chunk_rows = rows.div_ceil(threads as u32).max(1) as usize;
    std::thread::scope(|scope| {
        for (ci, chunk) in pixels.chunks_mut(chunk_rows * cols as usize).enumerate() {
            let done = &done;
            scope.spawn(move || {
                for (ri, row) in chunk.chunks_mut(cols as usize).enumerate() {
                    let y = ((ci * chunk_rows + ri) as u32) * stride;
                    for (xi, px) in row.iter_mut().enumerate() {
                        let x = xi as u32 * stride;
                        *px = trace(
                            volume, tf, value_map, camera, light, settings, geometry, opts, styles,
                            x, y,
                        );
                    }
                    let n = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
                    progress(n);
                }
            });
        }
    });
    let iso_hits: Vec<Option<(DVec3, bool)>> =
        if matches!(settings.blend, BlendMode::Iso | BlendMode::Hybrid) {
            pixels.iter().map(|p| p.1).collect()
        } else {
            Vec::new()
        };
    let flow = settings.style.curvature_flow.filter(|_| {
        settings.blend == BlendMode::Iso
            && settings.iso_shading == crate::model::IsoShading::Deferred
    });
    if let Some(fl) = flow {
        // The flow's texture over the whole image (glsl/deferred/flow.comp):
        // the principal direction at each hit from the f64 curvature.
        if stride != 1 {
            return Err("the curvature flow's reference needs every pixel (stride 1)".into());
        }
        let basis = camera.basis();
        let tn = (0.5 * camera.fov_y.to_radians()).tan();
        let hit: Vec<bool> = iso_hits.iter().map(|h| h.is_some()).collect();
        let dir: Vec<(f64, f64)> = iso_hits
            .iter()
            .map(|hh| {
                let Some((p, lower)) = *hh else {
                    return (0.0, 0.0);
                };
                let c = volume.cubic(p);
                match crate::model::curvature::curvature(c.gradient, c.hessian, lower) {
                    Some(k) => {
                        let e = if fl.along_k2 { k.dir2 } else { k.dir1 };
                        crate::model::illustrate::screen_direction(
                            p, e, camera.eye, basis, tn, w, h,
                        )
                    }
                    None => (0.0, 0.0),
                }
            })
            .collect();
        let mut f: Vec<f64> = (0..h)
            .flat_map(|y| (0..w).map(move |x| crate::model::illustrate::flow_noise(x, y)))
            .collect();
        let n = opts
            .flow_iterations
            .unwrap_or_else(|| fl.iterations_to_converge());
        for _ in 0..n {
            crate::model::illustrate::flow_iterate(&fl, w, h, &hit, &dir, &mut f);
        }
        for (i, px) in pixels.iter_mut().enumerate() {
            if hit[i] {
                let k = fl.factor(f[i]);
                for c in 0..3 {
                    px.0[c] *= k;
                }
            }
        }
    }
    Ok(ReferenceImage {
        width: w,
        height: h,
        stride,
        pixels: pixels.into_iter().map(|p| p.0).collect(),
        iso_hits,
    })
}

/// One pixel of the reference image: the volume over [a, b] (the ray
/// inside the volume box, beyond the near plane, inside the clip region,
/// in front of the nearest mesh hit), blended over the mesh's lit colour:
/// C = C_vol + (1 - a_vol) C_geom; in the isosurface mode also the first
/// hit (world) and whether the ray came from the lower values.
#[allow(clippy::too_many_arguments)]
pub fn trace(
    volume: &Volume,
    tf: &TransferFunction,
    vm: ValueMap,
    camera: &Camera,
    light: &Light,
    s: &RenderSettings,
    geometry: Option<&Geometry>,
    opts: &ReferenceOptions,
    styles: Option<&StyleTf>,
    x: u32,
    y: u32,
) -> ([f64; 4], Option<(DVec3, bool)>) {
    let dir = camera.ray_dir(x as f64, y as f64, s.width, s.height);
    let fwd = camera.basis().2;
    // The near and far planes are at distances `near` and `far` along the view axis.
    let t_near = camera.near / dir.dot(fwd);
    let t_far = camera.far / dir.dot(fwd);
    let hit = geometry.and_then(|g| g.intersect(camera.eye, dir, t_near, t_far));
    let geom = match hit {
        Some(h) => {
            let m = geometry.unwrap().materials[h.material];
            let c = match s.scattering.as_ref().filter(|_| s.meshes_lit()) {
                Some(sc) => mesh_lit(
                    volume,
                    tf,
                    vm,
                    light,
                    s,
                    geometry,
                    opts,
                    sc,
                    &m,
                    h.normal,
                    -dir,
                    camera.eye + dir * h.t,
                ),
                None => shading::blinn_phong(
                    m.color,
                    1.0,
                    h.normal,
                    -dir,
                    light_direction(light, camera),
                    light.intensity,
                    [m.ambient, m.diffuse, m.specular, m.shininess],
                ),
            };
            [c[0], c[1], c[2], 1.0]
        }
        None => [0.0; 4],
    };
    let t_geom = hit.map(|h| h.t).unwrap_or(f64::INFINITY);
    let mut hit = None;
    // The far plane ends the ray as it ends meshes.
    let vol = trace_volume(
        volume,
        tf,
        vm,
        camera,
        light,
        s,
        opts,
        styles,
        geometry,
        dir,
        t_near,
        t_geom.min(t_far),
        &mut hit,
    );
    let k = 1.0 - vol[3];
    (
        [
            vol[0] + k * geom[0],
            vol[1] + k * geom[1],
            vol[2] + k * geom[2],
            vol[3] + k * geom[3],
        ],
        hit,
    )
}

/// The volume's colour and opacity along one ray (`march::Ray`).
#[allow(clippy::too_many_arguments)]
fn trace_volume(
    volume: &Volume,
    tf: &TransferFunction,
    vm: ValueMap,
    camera: &Camera,
    light: &Light,
    s: &RenderSettings,
    opts: &ReferenceOptions,
    styles: Option<&StyleTf>,
    geometry: Option<&Geometry>,
    dir: DVec3,
    t_near: f64,
    t_geom: f64,
    hit: &mut Option<(DVec3, bool)>,
) -> [f64; 4] {
    let Some((t0, ab)) = march::interval(volume, camera, s, dir, t_near, t_geom) else {
        return [0.0; 4];
    };
    let ray = march::Ray::new(
        volume, tf, vm, camera, light, s, opts, styles, geometry, dir, t0, ab,
    );
    ray.march(hit)
}

/// The deferred shading pass's styles at hit p (glsl/deferred/shade.comp)
/// from the f64 tri-cubic curvature there: the curvature map's colour,
/// tone shading or Blinn-Phong (unlit without `shading`), contours over
/// them. `lower`: the ray came from the lower values.
#[allow(clippy::too_many_arguments)]
fn styled(
    volume: &Volume,
    s: &RenderSettings,
    camera: &Camera,
    light: &Light,
    l: DVec3,
    view: DVec3,
    p: DVec3,
    lower: bool,
    c: [f64; 3],
) -> [f64; 3] {
    use crate::model::illustrate::{on_contour, tone_shade, view_curvature};
    let cs = volume.cubic(p);
    let i = light.intensity;
    let Some(k) = crate::model::curvature::curvature(cs.gradient, cs.hessian, lower) else {
        // No normal: the one-pass caster's rule, no style.
        if !s.shading {
            return c;
        }
        let f = i * (light.ambient + light.diffuse);
        return [c[0] * f, c[1] * f, c[2] * f];
    };
    let st = &s.style;
    let base = match &st.curvature_map {
        Some(m) => m.color(m.measure.eval(k.k1, k.k2)),
        None => c,
    };
    let mut col = if !s.shading {
        base
    } else if let Some(m) = &st.sphere_map {
        let (right, up, _) = camera.basis();
        let (nx, ny) = crate::model::illustrate::eye_normal(k.normal, view, right, up);
        m.lookup(nx, ny)
    } else if let Some(t) = &st.tone {
        tone_shade(t, base, k.normal, view, l, i)
    } else {
        shading::blinn_phong(
            base,
            1.0,
            k.normal,
            view,
            l,
            i,
            [
                light.ambient,
                light.diffuse,
                light.specular,
                light.shininess,
            ],
        )
    };
    if let Some(t) = &st.curvature_tf {
        let q = t.lookup(k.k1, k.k2);
        for c in 0..3 {
            col[c] += (q[c] - col[c]) * q[3];
        }
    }
    if let Some(ct) = &st.contours {
        let kv = view_curvature(k.normal, k.dir1, k.k1, k.k2, view);
        let pix = 2.0 * (0.5 * camera.fov_y.to_radians()).tan() / s.height as f64;
        let footprint = pix * (p - camera.eye).dot(camera.basis().2);
        if on_contour(ct, k.normal.dot(view).abs(), kv, footprint) {
            col = ct.color;
        }
    }
    col
}

/// Central differences of `field` over one voxel spacing per axis at p:
/// the reference's shading gradient (stored units per world unit).
pub fn central_gradient(field: &impl Fn(DVec3) -> f64, sp: [f64; 3], p: DVec3) -> DVec3 {
    DVec3::new(
        (field(p + DVec3::X * sp[0]) - field(p - DVec3::X * sp[0])) / (2.0 * sp[0]),
        (field(p + DVec3::Y * sp[1]) - field(p - DVec3::Y * sp[1])) / (2.0 * sp[1]),
        (field(p + DVec3::Z * sp[2]) - field(p - DVec3::Z * sp[2])) / (2.0 * sp[2]),
    )
}

/// Error of a GPU frame (associated RGBA, before background) against a
/// reference image, over the reference's pixels.
#[derive(Clone, Copy, Debug, Default, serde::Serialize)]
pub struct ImageError {
    /// Root-mean-square error over all channels of linear RGBA.
    pub rmse: f64,
    /// Largest absolute channel error.
    pub max: f64,
    /// PSNR of the 8-bit sRGB output over the background, in dB.
    pub psnr: f64,
    pub pixels: usize,
    /// Pixels the reference covers (alpha > 1e-6) that the GPU leaves
    /// empty (alpha <= 1e-6): features the sampling missed, e.g. a thin
    /// isosurface between two samples.
    pub missed: usize,
    /// Pixels the GPU covers that the reference leaves empty.
    pub extra: usize,
    /// Pixels the reference covers.
    pub covered: usize,
}

/// sRGB encoding of a linear value in [0, 1] (as the tone-map pass).
use crate::model::tonemap::srgb_encode;

/// Compares `gpu` (full-resolution associated RGBA) with `reference`.
pub fn compare(
    gpu: &[[f32; 4]],
    width: u32,
    reference: &ReferenceImage,
    background: [f64; 4],
) -> ImageError {
    let mut se = 0.0;
    let mut mx: f64 = 0.0;
    let mut se8 = 0.0;
    let mut count = 0usize;
    let (mut missed, mut extra, mut covered) = (0usize, 0usize, 0usize);
    for r in 0..reference.rows() {
        for c in 0..reference.cols() {
            let (x, y) = (c * reference.stride, r * reference.stride);
            let g = gpu[(y * width + x) as usize];
            let rf = reference.pixels[(r * reference.cols() + c) as usize];
            let (gc, rc) = (g[3] as f64 > 1e-6, rf[3] > 1e-6);
            missed += (rc && !gc) as usize;
            covered += rc as usize;
            extra += (gc && !rc) as usize;
            for ch in 0..4 {
                let d = g[ch] as f64 - rf[ch];
                se += d * d;
                mx = mx.max(d.abs());
            }
            for ch in 0..3 {
                let over = |v: f64, a: f64| srgb_encode(v + (1.0 - a) * background[ch]);
                let a8 = (over(g[ch] as f64, g[3] as f64) * 255.0).round();
                let b8 = (over(rf[ch], rf[3]) * 255.0).round();
                se8 += (a8 - b8) * (a8 - b8);
            }
            count += 1;
        }
    }
    let rmse = (se / (4 * count.max(1)) as f64).sqrt();
    let mse8 = se8 / (3 * count.max(1)) as f64;
    let psnr = if mse8 == 0.0 {
        f64::INFINITY
    } else {
        10.0 * (255.0f64 * 255.0 / mse8).log10()
    };
    ImageError {
        rmse,
        max: mx,
        psnr,
        pixels: count,
        missed,
        extra,
        covered,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tf::ControlPoint;
    use crate::volume::{Generated, GeneratedKind};

    #[test]
    fn compare_counts_missed_and_extra_coverage() {
        // 2x2 reference: covered, covered, empty, empty; the GPU misses the
        // second pixel and covers the fourth (alpha 1e-6 is empty).
        let r = ReferenceImage {
            width: 2,
            height: 2,
            stride: 1,
            pixels: vec![[0.5; 4], [0.2, 0.2, 0.2, 0.3], [0.0; 4], [0.0; 4]],
            iso_hits: Vec::new(),
        };
        let g = [[0.5f32; 4], [0.0, 0.0, 0.0, 1e-6], [0.0; 4], [0.1; 4]];
        let e = compare(&g, 2, &r, [0.0, 0.0, 0.0, 1.0]);
        assert_eq!((e.missed, e.extra, e.covered, e.pixels), (1, 1, 2, 4));
    }

    /// The image's memory is checked before it is allocated: a 16384²
    /// reference needs 2^28 pixels of 160 bytes (40 GiB), which a 1 GiB
    /// limit refuses at once, naming the sizes and the options to change.
    #[test]
    fn reference_memory_is_bounded_before_allocation() {
        let v = Generated {
            kind: GeneratedKind::Sphere { radius: 0.5 },
            dims: [4; 3],
            spacing: [1.0; 3],
        }
        .build()
        .unwrap();
        let cp = |x: f64, a: f64| ControlPoint {
            value: x,
            color: [1.0; 3],
            opacity: a,
        };
        let tf = TransferFunction::new(vec![cp(-1.0, 0.5), cp(1.0, 0.0)]).unwrap();
        let s = RenderSettings {
            width: 16384,
            height: 16384,
            ..Default::default()
        };
        let o = ReferenceOptions {
            step: 4.0,
            memory_limit: Some(1 << 30),
            ..Default::default()
        };
        let cam = Camera::orbit(DVec3::ZERO, 30.0, 20.0, 20.0, 30.0);
        let t0 = std::time::Instant::now();
        let e = render(
            &v,
            &tf,
            ValueMap::default(),
            &cam,
            &Light::default(),
            &s,
            None,
            &o,
            &|_| {},
        )
        .err()
        .expect("a 40 GiB reference under a 1 GiB limit");
        assert!(
            e.contains("16384x16384") && e.contains("GiB") && e.contains("--ref-stride"),
            "{e}"
        );
        assert!(t0.elapsed().as_secs_f64() < 1.0, "refused only after work");
    }

    /// The reference's own error at the default h_ref = 1/16 voxel,
    /// estimated by halving h_ref: for a first-order (kinked TF) integrand
    /// err(h) ~ C h, so err(1/16) ~ |I(1/16) - I(1/32)|. It must be a small
    /// fraction of the GPU's error at the bench's finest step (0.25 voxel).
    #[test]
    fn reference_converges() {
        let v = Generated {
            kind: GeneratedKind::MarschnerLobb,
            dims: [24; 3],
            spacing: [1.0; 3],
        }
        .build()
        .unwrap();
        let cp = |x: f64, a: f64| ControlPoint {
            value: x,
            color: [1.0, 0.7, 0.4],
            opacity: a,
        };
        let tf = TransferFunction::new(vec![cp(0.0, 0.0), cp(0.5, 0.4), cp(1.0, 0.1)]).unwrap();
        let cam = Camera::orbit(DVec3::ZERO, 30.0, 20.0, 80.0, 30.0);
        let s = RenderSettings {
            width: 16,
            height: 16,
            shading: true,
            ..Default::default()
        };
        let run = |step: f64| {
            let o = ReferenceOptions {
                step,
                threads: 2,
                ..Default::default()
            };
            render(
                &v,
                &tf,
                ValueMap::default(),
                &cam,
                &Light::default(),
                &s,
                None,
                &o,
                &|_| {},
            )
            .unwrap()
        };
        let (a, b, c) = (run(0.25), run(1.0 / 16.0), run(1.0 / 32.0));
        let err = |x: &ReferenceImage, y: &ReferenceImage| {
            x.pixels
                .iter()
                .zip(&y.pixels)
                .flat_map(|(p, q)| (0..4).map(move |i| (p[i] - q[i]).abs()))
                .fold(0.0, f64::max)
        };
        let e_ref = err(&b, &c);
        let e_quarter = err(&a, &c);
        assert!(
            e_ref < 0.25 * e_quarter + 1e-6,
            "reference error {e_ref} vs step-0.25 error {e_quarter}"
        );
        assert!(e_ref < 5e-3, "reference error {e_ref}");
    }
}
