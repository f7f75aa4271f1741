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

pub use light::shadow_depth;
use light::{field_at, mesh_lit, mesh_visibility};

use crate::geometry::Geometry;
use crate::model::illustrate::StyleTf;
use crate::model::{
    gradient_eps, light_direction, shading, BlendMode, Camera, Light, RenderSettings, ValueMap,
};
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
    let mut pixels = vec![([0f64; 4], None); (cols * rows) as usize];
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
    let Some((t_in, t_out)) = ray_box(camera.eye, dir, volume.box_min(), volume.box_max()) else {
        return [0.0; 4];
    };
    // The sample grid's origin: where the ray enters the box beyond the
    // near plane (the GPU's convention; clipping and geometry only bound
    // which samples are taken).
    let t0 = t_in.max(t_near);
    let (c0, c1) = s.clip.interval(camera.eye, dir);
    let a = t0.max(c0);
    let b = t_out.min(c1).min(t_geom);
    if b <= a {
        return [0.0; 4];
    }
    let field = |p: DVec3| -> f64 { field_at(volume, opts, p) };
    let h_ref = opts.step * crate::model::min_spacing(volume);
    // Sample distances from the eye and the segment length each stands for.
    let (ts, seg): (Vec<f64>, f64) = match opts.discrete {
        Some(hd) => {
            // As the GPU without jitter: t_k = t0 + (k + 1/2) h, a <= t_k < b.
            let h = hd * crate::model::min_spacing(volume);
            let k0 = ((a - t0) / h - 0.5).ceil().max(0.0) as usize;
            let ts = (k0..)
                .map(|k| t0 + (k as f64 + 0.5) * h)
                .take_while(|&t| t < b)
                .collect();
            (ts, h)
        }
        None => {
            let n = ((b - a) / h_ref).ceil().max(1.0) as usize;
            let seg = (b - a) / n as f64;
            ((0..n).map(|k| a + (k as f64 + 0.5) * seg).collect(), seg)
        }
    };
    let stop = if opts.discrete.is_some() {
        s.early_termination
    } else {
        1.0 - 1e-9
    };
    let unit = s.unit(volume);
    let to_phys = |raw: f64| vm.slope * raw + vm.intercept;
    let l = light_direction(light, camera);
    let eps = gradient_eps(volume);
    let sp = volume.spacing;
    let view = -dir;
    let gradient = |p: DVec3| central_gradient(&field, sp, p);
    // Style TFs (glsl/include/style.glsl): a sample's style colour at
    // data value `phys` from its gradient and, with style contours, the
    // gradient one render step back along the ray (clamped to the box).
    let (right, up, fwd) = camera.basis();
    let h_render = s.step_world(volume);
    let pix = 2.0 * (0.5 * camera.fov_y.to_radians()).tan() / s.height as f64;
    let g0 =
        s.style.style_gradient_or(tf.domain()) / vm.slope.abs() / crate::model::min_spacing(volume);
    let style_color = |st: &StyleTf, phys: f64, p: DVec3, contour: bool| -> [f64; 3] {
        use crate::model::illustrate::{angle_curvature, eye_normal, style_lookup_position};
        let g = gradient(p);
        let gl = g.length();
        let pos = if gl > eps {
            let n = -g / gl;
            let w = (gl / g0).min(1.0);
            let ne = eye_normal(n, view, right, up);
            let k = match (contour, s.style.style_contours) {
                (true, Some(px)) => {
                    let q = (p - dir * h_render).clamp(volume.box_min(), volume.box_max());
                    let kv = angle_curvature(gradient(q), g, h_render);
                    Some(px * pix * (p - camera.eye).dot(fwd) * kv)
                }
                _ => None,
            };
            style_lookup_position(ne, w, n.dot(view).abs(), k)
        } else {
            (0.0, 0.0)
        };
        st.color(st.node_coord(phys), pos.0, pos.1)
    };
    // Volume illumination: the transmittance from p toward light i, by a
    // shadow ray marched in f64 (midpoint rule, steps of at most
    // `shadow_step` voxels) through the volume box and the clip region, up
    // to a point light; 0 once the optical depth passes 60 (e^-60 ~ 1e-26)
    // or where a mesh lies on the way (meshes are opaque: the ray's
    // whole length toward the light, inside the volume box or not).
    let depth = |sc: &crate::model::scatter::Scattering, i: usize, p: DVec3| -> f64 {
        shadow_depth(volume, tf, vm, s, opts, sc, i, p)
    };
    let visible = |sc: &crate::model::scatter::Scattering, i: usize, p: DVec3| -> f64 {
        mesh_visibility(geometry, opts, sc, i, p)
    };
    // The lit isosurface (RenderSettings::iso_lit; glsl/include/scatter.glsl
    // iso_lit): Blinn-Phong per light source, its diffuse and specular
    // terms times the exact transmittance from the hit offset along the
    // normal by iso_shadow_bias; the [light] ambient unshadowed.
    let iso_lit = |sc: &crate::model::scatter::Scattering,
                   c: [f64; 3],
                   g: DVec3,
                   view: DVec3,
                   p: DVec3|
     -> [f64; 3] {
        let ka = light.ambient * light.intensity;
        let mut lin = [c[0] * ka, c[1] * ka, c[2] * ka];
        let gl = g.length();
        if gl <= eps {
            return lin;
        }
        let mut n = -g / gl;
        if n.dot(view) < 0.0 {
            n = -n;
        }
        let bias = s.iso_shadow_bias(volume);
        for (i, ls) in sc.lights.iter().enumerate() {
            let (l, e, _) = ls.at(p);
            let ndl = n.dot(l);
            if !(ndl > 0.0) {
                continue;
            }
            let q = p + n * bias;
            let t = if opts.ignore_iso_shadows {
                1.0
            } else {
                visible(sc, i, q) * (-depth(sc, i, q)).exp()
            };
            let hv = l + view;
            let spec = if hv.length_squared() > 1e-12 {
                n.dot(hv.normalize()).max(0.0).powf(light.shininess)
            } else {
                0.0
            };
            for ch in 0..3 {
                lin[ch] += e
                    * t
                    * ls.intensity[ch]
                    * (c[ch] * light.diffuse * ndl + light.specular * spec);
            }
        }
        lin
    };
    let transmittance = |sc: &crate::model::scatter::Scattering, i: usize, p: DVec3| -> f64 {
        if sc.shadows == crate::model::scatter::Shadows::None {
            return 1.0;
        }
        // The meshes' visibility: exact, or the lattice's (trilinear, as
        // the shadow volume holds it beside the depths).
        let vis;
        let tau = match opts.shadow_lattice {
            None => {
                vis = visible(sc, i, p);
                if vis == 0.0 {
                    return 0.0;
                }
                depth(sc, i, p)
            }
            Some(cell) => {
                let c = DVec3::from(volume.spacing) * cell as f64;
                let u = (p - volume.box_min()) / c;
                let i0 = u.floor();
                let f = u - i0;
                let mut acc = 0.0;
                let mut v = 0.0;
                for k in 0..8 {
                    let d = DVec3::new((k & 1) as f64, ((k >> 1) & 1) as f64, (k >> 2) as f64);
                    let w = [0, 1, 2]
                        .iter()
                        .fold(1.0, |w, &a| w * if d[a] > 0.0 { f[a] } else { 1.0 - f[a] });
                    if w > 0.0 {
                        let q = volume.box_min() + (i0 + d) * c;
                        acc += w * depth(sc, i, q);
                        v += w * visible(sc, i, q);
                    }
                }
                vis = v;
                acc
            }
        };
        if tau > 60.0 {
            0.0
        } else {
            vis * (-tau).exp()
        }
    };
    // The GPU's hit polish (glsl/include/raycast.glsl polish_hit) in f64,
    // iterated to convergence instead of its two steps: Newton along the
    // ray onto the Catmull-Rom interpolant's level set of data value iv,
    // each step at most half a voxel. The analytic field's hits are exact.
    let polish = |t: f64, iv: f64| -> f64 {
        let analytic = opts.field == FieldSource::Analytic && volume.analytic.is_some();
        if s.iso_reconstruction.polish_steps() == 0 || analytic {
            return t;
        }
        let raw = (iv - vm.intercept) / vm.slope;
        let inv = DVec3::from(volume.spacing).recip();
        let dx = dir * inv; // voxels per unit of t
        let mut t = t;
        for _ in 0..60 {
            let x = (camera.eye + dir * t - volume.box_min()) * inv - 0.5;
            let (v, g) = volume.catmull_rom_voxel(x);
            let dt = (raw - v) / g.dot(dx);
            let len = dt.abs() * dx.length();
            if len.is_nan() || len > 0.5 {
                break;
            }
            t += dt;
            if len < 1e-14 {
                break;
            }
        }
        t
    };
    match s.blend {
        BlendMode::Mip => {
            let mut mx = f64::NEG_INFINITY;
            if opts.discrete.is_some() {
                for &t in &ts {
                    mx = mx.max(field(camera.eye + dir * t));
                }
                if ts.is_empty() {
                    return [0.0; 4];
                }
            } else {
                // Endpoints included: the max over the whole interval.
                let n = ts.len();
                for k in 0..=n {
                    let t = a + (b - a) * k as f64 / n as f64;
                    mx = mx.max(field(camera.eye + dir * t));
                }
            }
            let (c, al) = tf.eval(to_phys(mx));
            [c[0] * al, c[1] * al, c[2] * al, al]
        }
        BlendMode::Iso => {
            // The first sign change of f - iso from the value at a, over the
            // points a, the samples, b; refined by 60 bisection steps (f64).
            let iso = s.iso_value;
            let side = |v: f64| to_phys(v) >= iso;
            let mut pts = Vec::with_capacity(ts.len() + 2);
            pts.push(a);
            if opts.discrete.is_some() {
                pts.extend(&ts);
            } else {
                // Fine march: the segment boundaries.
                let n = ts.len();
                pts.extend((1..n).map(|k| a + (b - a) * k as f64 / n as f64));
            }
            pts.push(b);
            let s0 = side(field(camera.eye + dir * a));
            for w in pts.windows(2) {
                let v1 = field(camera.eye + dir * w[1]);
                if side(v1) != s0 {
                    let (mut lo, mut hi) = (w[0], w[1]);
                    for _ in 0..60 {
                        let m = 0.5 * (lo + hi);
                        if side(field(camera.eye + dir * m)) == s0 {
                            lo = m;
                        } else {
                            hi = m;
                        }
                    }
                    let p = camera.eye + dir * polish(0.5 * (lo + hi), iso);
                    *hit = Some((p, !s0));
                    let (c, _) = tf.eval(iso);
                    // Deferred shading: the tri-cubic B-spline's gradient
                    // of the voxels (the curvature pass's), in world units
                    // like the central differences.
                    let deferred = s.iso_shading == crate::model::IsoShading::Deferred
                        && !(opts.field == FieldSource::Analytic && volume.analytic.is_some());
                    if deferred && !s.style.is_plain() {
                        let col = styled(volume, s, camera, light, l, view, p, !s0, c);
                        return [col[0], col[1], col[2], 1.0];
                    }
                    let g = if deferred {
                        volume.cubic(p).gradient
                    } else {
                        gradient(p)
                    };
                    let col = match s.scatter_lit() {
                        Some(sc) if s.iso_lit() => iso_lit(sc, c, g, view, p),
                        _ if s.shading => shading::shade(c, 1.0, g, view, l, light, eps),
                        _ => c,
                    };
                    return [col[0], col[1], col[2], 1.0];
                }
            }
            [0.0; 4]
        }
        BlendMode::Hybrid => {
            // Brackets between consecutive points a, the samples, b (the
            // GPU's convention: the crossings in front of a sample are
            // composited before it); each crossing refined by 60 bisection
            // steps (f64), nearest first; DVR samples count behind the
            // first crossing, unshaded.
            let mut pts = Vec::with_capacity(ts.len() + 2);
            pts.push(a);
            pts.extend(&ts);
            pts.push(b);
            let surfaces: Vec<(f64, f64, [f64; 3])> = s
                .isosurfaces
                .iter()
                .map(|i| {
                    (
                        i.value,
                        i.opacity,
                        i.color.unwrap_or_else(|| tf.eval(i.value).0),
                    )
                })
                .collect();
            let mut acc = [0f64; 4];
            let mut behind = false;
            let composite = |acc: &mut [f64; 4], col: [f64; 3], al: f64| {
                let k = 1.0 - acc[3];
                acc[0] += k * col[0];
                acc[1] += k * col[1];
                acc[2] += k * col[2];
                acc[3] += k * al;
            };
            let mut v0 = to_phys(field(camera.eye + dir * a));
            for (i, w) in pts.windows(2).enumerate() {
                let raw1 = field(camera.eye + dir * w[1]);
                let v1 = to_phys(raw1);
                let mut hits: Vec<(f64, usize)> = Vec::new();
                for (j, &(iv, _, _)) in surfaces.iter().enumerate() {
                    let s0 = v0 >= iv;
                    if (v1 >= iv) != s0 {
                        let (mut lo, mut hi) = (w[0], w[1]);
                        for _ in 0..60 {
                            let m = 0.5 * (lo + hi);
                            if (to_phys(field(camera.eye + dir * m)) >= iv) == s0 {
                                lo = m;
                            } else {
                                hi = m;
                            }
                        }
                        hits.push((polish(0.5 * (lo + hi), iv), j));
                    }
                }
                hits.sort_by(|x, y| x.0.total_cmp(&y.0));
                if let (None, Some(&(t, j))) = (*hit, hits.first()) {
                    *hit = Some((camera.eye + dir * t, v0 < surfaces[j].0));
                }
                for (t, j) in hits {
                    let (iv, al, c) = surfaces[j];
                    let mut col = [c[0] * al, c[1] * al, c[2] * al];
                    if let Some(st) = styles {
                        let q = style_color(st, iv, camera.eye + dir * t, false);
                        col = q.map(|x| x * al);
                    } else if let Some(sc) = s.scattering.as_ref().filter(|_| s.hybrid_lit()) {
                        let p = camera.eye + dir * t;
                        col = iso_lit(sc, c, gradient(p), view, p).map(|x| x * al);
                    } else if s.shading {
                        let p = camera.eye + dir * t;
                        col = shading::shade(col, al, gradient(p), view, l, light, eps);
                    }
                    composite(&mut acc, col, al);
                    behind = true;
                    if acc[3] >= stop {
                        return acc;
                    }
                }
                // pts[i + 1] is a sample unless it is b.
                if behind && i + 1 < pts.len() - 1 {
                    let (mut c, al) = tf.eval(v1);
                    let alpha = crate::tf::correct_opacity(al, seg, unit);
                    if alpha > 0.0 {
                        if let Some(st) = styles {
                            c = style_color(st, v1, camera.eye + dir * w[1], true);
                        } else if let Some(sc) = s.scattering.as_ref().filter(|_| s.hybrid_lit()) {
                            let p = camera.eye + dir * w[1];
                            c = sc.source(c, p, view, |i| transmittance(sc, i, p));
                        }
                        composite(&mut acc, [c[0] * alpha, c[1] * alpha, c[2] * alpha], alpha);
                        if acc[3] >= stop {
                            return acc;
                        }
                    }
                }
                v0 = v1;
            }
            acc
        }
        BlendMode::Dvr => {
            let mut acc = [0f64; 4];
            for &t in &ts {
                let p = camera.eye + dir * t;
                let raw = field(p);
                let (c, al) = tf.eval(to_phys(raw));
                let alpha = crate::tf::correct_opacity(al, seg, unit);
                if alpha <= 0.0 {
                    continue;
                }
                let mut col = [c[0] * alpha, c[1] * alpha, c[2] * alpha];
                if s.scattering
                    .as_ref()
                    .is_some_and(|sc| sc.surface_shaded(to_phys(raw)))
                {
                    // Surface shading on the scattering model's TF range.
                    col = shading::shade(col, alpha, gradient(p), view, l, light, eps);
                } else if let Some(sc) = &s.scattering {
                    col = sc
                        .source(c, p, view, |i| transmittance(sc, i, p))
                        .map(|x| x * alpha);
                } else if let Some(st) = styles {
                    col = style_color(st, to_phys(raw), p, true).map(|x| x * alpha);
                } else if s.shading {
                    col = shading::shade(col, alpha, gradient(p), view, l, light, eps);
                }
                let k = 1.0 - acc[3];
                acc[0] += k * col[0];
                acc[1] += k * col[1];
                acc[2] += k * col[2];
                acc[3] += k * alpha;
                if acc[3] >= stop {
                    break;
                }
            }
            acc
        }
    }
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
pub use crate::model::tonemap::srgb_encode;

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
