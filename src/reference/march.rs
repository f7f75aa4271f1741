//! One reference ray through the volume, by the frame plan's ray cast:
//! emission-absorption compositing, MIP, the first isosurface crossing and
//! hybrid surfaces with DVR behind them. The plan (`FramePlan::of`, the
//! same value the GPU renderer keeps its passes by) decides how samples
//! are lit; the f64 twins of the GPU's lighting live here as methods of
//! `Ray`.

use super::light::{field_at, mesh_visibility, shadow_depth};
use super::{central_gradient, ray_box, styled, FieldSource, ReferenceOptions};
use crate::geometry::Geometry;
use crate::model::illustrate::StyleTf;
use crate::model::plan::{FramePlan, Light as Lit, RayCast, StylePath};
use crate::model::scatter::{Scattering, Shadows};
use crate::model::{
    gradient_eps, light_direction, shading, Camera, Light, RenderSettings, ValueMap,
};
use crate::tf::TransferFunction;
use crate::volume::Volume;
use glam::DVec3;

/// What a ray's march reads: the scene, the plan, the ray and its samples.
pub(super) struct Ray<'r> {
    pub volume: &'r Volume,
    pub tf: &'r TransferFunction,
    pub vm: ValueMap,
    pub camera: &'r Camera,
    pub light: &'r Light,
    pub s: &'r RenderSettings,
    pub opts: &'r ReferenceOptions,
    pub styles: Option<&'r StyleTf>,
    pub geometry: Option<&'r Geometry>,
    pub plan: FramePlan,
    pub dir: DVec3,
    /// The march's interval [a, b] (eye distances).
    a: f64,
    b: f64,
    /// Sample distances and the segment length each stands for.
    ts: Vec<f64>,
    seg: f64,
    /// Accumulated opacity that ends the ray.
    stop: f64,
}

impl<'r> Ray<'r> {
    /// The ray along `dir` over [a, b] with its samples (`opts.discrete`:
    /// the GPU's t_k = t0 + (k + 1/2) h from the box entry t0 beyond the
    /// near plane; otherwise n = ceil((b - a) / h_ref) equal segments,
    /// each at its midpoint).
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        volume: &'r Volume,
        tf: &'r TransferFunction,
        vm: ValueMap,
        camera: &'r Camera,
        light: &'r Light,
        s: &'r RenderSettings,
        opts: &'r ReferenceOptions,
        styles: Option<&'r StyleTf>,
        geometry: Option<&'r Geometry>,
        dir: DVec3,
        t0: f64,
        (a, b): (f64, f64),
    ) -> Ray<'r> {
        let h_ref = opts.step * crate::model::min_spacing(volume);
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
        let meshes = geometry.is_some_and(|g| !g.is_empty());
        Ray {
            volume,
            tf,
            vm,
            camera,
            light,
            s,
            opts,
            styles,
            geometry,
            plan: FramePlan::of(s, meshes, false),
            dir,
            a,
            b,
            ts,
            seg,
            stop,
        }
    }

    /// The volume's colour and opacity along the ray; `hit`: the first
    /// surface (world) and whether the ray came from the lower values.
    pub fn march(&self, hit: &mut Option<(DVec3, bool)>) -> [f64; 4] {
        match self.plan.cast {
            RayCast::Mip => self.mip(),
            RayCast::Iso(_) => self.iso(hit),
            RayCast::Hybrid { .. } => self.hybrid(hit),
            RayCast::Dvr { .. } => self.dvr(),
        }
    }

    fn at(&self, t: f64) -> DVec3 {
        self.camera.eye + self.dir * t
    }

    fn field(&self, p: DVec3) -> f64 {
        field_at(self.volume, self.opts, p)
    }

    fn phys(&self, raw: f64) -> f64 {
        self.vm.slope * raw + self.vm.intercept
    }

    fn gradient(&self, p: DVec3) -> DVec3 {
        central_gradient(&|q| self.field(q), self.volume.spacing, p)
    }

    fn view(&self) -> DVec3 {
        -self.dir
    }

    fn light_dir(&self) -> DVec3 {
        light_direction(self.light, self.camera)
    }

    fn eps(&self) -> f64 {
        gradient_eps(self.volume)
    }

    fn unit(&self) -> f64 {
        self.s.unit(self.volume)
    }

    /// Blinn-Phong of colour `col` (associated with opacity `al`) from the
    /// gradient at p.
    fn blinn_phong(&self, col: [f64; 3], al: f64, p: DVec3) -> [f64; 3] {
        let (view, l) = (self.view(), self.light_dir());
        shading::shade(col, al, self.gradient(p), view, l, self.light, self.eps())
    }

    /// Style TFs (glsl/include/style.glsl): a sample's style colour at
    /// data value `phys` from its gradient and, with style contours, the
    /// gradient one render step back along the ray (clamped to the box).
    fn style_color(&self, st: &StyleTf, phys: f64, p: DVec3, contour: bool) -> [f64; 3] {
        use crate::model::illustrate::{angle_curvature, eye_normal, style_lookup_position};
        let (volume, s, camera) = (self.volume, self.s, self.camera);
        let (right, up, fwd) = camera.basis();
        let h_render = s.step_world(volume);
        let pix = 2.0 * (0.5 * camera.fov_y.to_radians()).tan() / s.height as f64;
        let g0 = s.style.style_gradient_or(self.tf.domain())
            / self.vm.slope.abs()
            / crate::model::min_spacing(volume);
        let view = self.view();
        let g = self.gradient(p);
        let gl = g.length();
        let pos = if gl > self.eps() {
            let n = -g / gl;
            let w = (gl / g0).min(1.0);
            let ne = eye_normal(n, view, right, up);
            let k = match (contour, s.style.style_contours) {
                (true, Some(px)) => {
                    let q = (p - self.dir * h_render).clamp(volume.box_min(), volume.box_max());
                    let kv = angle_curvature(self.gradient(q), g, h_render);
                    Some(px * pix * (p - camera.eye).dot(fwd) * kv)
                }
                _ => None,
            };
            style_lookup_position(ne, w, n.dot(view).abs(), k)
        } else {
            (0.0, 0.0)
        };
        st.color(st.node_coord(phys), pos.0, pos.1)
    }

    /// Volume illumination: the optical depth from p toward light i, by a
    /// shadow ray marched in f64 (midpoint rule, steps of at most
    /// `shadow_step` voxels) through the volume box and the clip region, up
    /// to a point light; 0 once it passes 60 (e^-60 ~ 1e-26).
    fn depth(&self, sc: &Scattering, i: usize, p: DVec3) -> f64 {
        shadow_depth(self.volume, self.tf, self.vm, self.s, self.opts, sc, i, p)
    }

    /// 0 where a mesh lies on the way to light i (meshes are opaque: the
    /// ray's whole length toward the light, inside the volume box or not).
    fn visible(&self, sc: &Scattering, i: usize, p: DVec3) -> f64 {
        mesh_visibility(self.geometry, self.opts, sc, i, p)
    }

    /// The lit isosurface (RenderSettings::iso_lit; glsl/include/scatter.glsl
    /// iso_lit): Blinn-Phong per light source, its diffuse and specular
    /// terms times the exact transmittance from the hit offset along the
    /// normal by iso_shadow_bias; the [light] ambient unshadowed.
    fn iso_lit(&self, sc: &Scattering, c: [f64; 3], g: DVec3, p: DVec3) -> [f64; 3] {
        let (light, view) = (self.light, self.view());
        let ka = light.ambient * light.intensity;
        let mut lin = [c[0] * ka, c[1] * ka, c[2] * ka];
        let gl = g.length();
        if gl <= self.eps() {
            return lin;
        }
        let mut n = -g / gl;
        if n.dot(view) < 0.0 {
            n = -n;
        }
        let bias = self.s.iso_shadow_bias(self.volume);
        for (i, ls) in sc.lights.iter().enumerate() {
            let (l, e, _) = ls.at(p);
            let ndl = n.dot(l);
            if !(ndl > 0.0) {
                continue;
            }
            let q = p + n * bias;
            let t = if self.opts.ignore_iso_shadows {
                1.0
            } else {
                self.visible(sc, i, q) * (-self.depth(sc, i, q)).exp()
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
    }

    /// The transmittance from p toward light i: exact, or the shadow
    /// lattice's (trilinear, as the shadow volume holds it beside the
    /// depths, with the meshes' visibility).
    fn transmittance(&self, sc: &Scattering, i: usize, p: DVec3) -> f64 {
        if sc.shadows == Shadows::None {
            return 1.0;
        }
        let volume = self.volume;
        let vis;
        let tau = match self.opts.shadow_lattice {
            None => {
                vis = self.visible(sc, i, p);
                if vis == 0.0 {
                    return 0.0;
                }
                self.depth(sc, i, p)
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
                        acc += w * self.depth(sc, i, q);
                        v += w * self.visible(sc, i, q);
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
    }

    /// The GPU's hit polish (glsl/include/raycast.glsl polish_hit) in f64,
    /// iterated to convergence instead of its two steps: Newton along the
    /// ray onto the Catmull-Rom interpolant's level set of data value iv,
    /// each step at most half a voxel. The analytic field's hits are exact.
    fn polish(&self, t: f64, iv: f64) -> f64 {
        let (volume, vm) = (self.volume, self.vm);
        let analytic = self.opts.field == FieldSource::Analytic && volume.analytic.is_some();
        if self.s.iso_reconstruction.polish_steps() == 0 || analytic {
            return t;
        }
        let raw = (iv - vm.intercept) / vm.slope;
        let inv = DVec3::from(volume.spacing).recip();
        let dx = self.dir * inv; // voxels per unit of t
        let mut t = t;
        for _ in 0..60 {
            let x = (self.at(t) - volume.box_min()) * inv - 0.5;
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
    }

    /// The crossing of data value `iv` in (lo, hi), where the field is on
    /// side `s0` at lo: 60 bisection steps (f64).
    fn bisect(&self, mut lo: f64, mut hi: f64, iv: f64, s0: bool) -> f64 {
        for _ in 0..60 {
            let m = 0.5 * (lo + hi);
            if (self.phys(self.field(self.at(m))) >= iv) == s0 {
                lo = m;
            } else {
                hi = m;
            }
        }
        0.5 * (lo + hi)
    }

    /// The largest value along the ray, coloured by the TF.
    fn mip(&self) -> [f64; 4] {
        let mut mx = f64::NEG_INFINITY;
        if self.opts.discrete.is_some() {
            for &t in &self.ts {
                mx = mx.max(self.field(self.at(t)));
            }
            if self.ts.is_empty() {
                return [0.0; 4];
            }
        } else {
            // Endpoints included: the max over the whole interval.
            let (a, b, n) = (self.a, self.b, self.ts.len());
            for k in 0..=n {
                let t = a + (b - a) * k as f64 / n as f64;
                mx = mx.max(self.field(self.at(t)));
            }
        }
        let (c, al) = self.tf.eval(self.phys(mx));
        [c[0] * al, c[1] * al, c[2] * al, al]
    }

    /// The first sign change of f - iso from the value at a, over the
    /// points a, the samples, b; refined by bisection and the polish.
    fn iso(&self, hit: &mut Option<(DVec3, bool)>) -> [f64; 4] {
        let (s, volume) = (self.s, self.volume);
        let iso = s.iso_value;
        let side = |v: f64| self.phys(v) >= iso;
        let (a, b) = (self.a, self.b);
        let mut pts = Vec::with_capacity(self.ts.len() + 2);
        pts.push(a);
        if self.opts.discrete.is_some() {
            pts.extend(&self.ts);
        } else {
            // Fine march: the segment boundaries.
            let n = self.ts.len();
            pts.extend((1..n).map(|k| a + (b - a) * k as f64 / n as f64));
        }
        pts.push(b);
        let s0 = side(self.field(self.at(a)));
        let Some(w) = pts
            .windows(2)
            .find(|w| side(self.field(self.at(w[1]))) != s0)
        else {
            return [0.0; 4];
        };
        let p = self.at(self.polish(self.bisect(w[0], w[1], iso, s0), iso));
        *hit = Some((p, !s0));
        let (c, _) = self.tf.eval(iso);
        // Deferred shading: the tri-cubic B-spline's gradient of the
        // voxels (the curvature pass's), in world units like the central
        // differences.
        let deferred = self.plan.deferred()
            && !(self.opts.field == FieldSource::Analytic && volume.analytic.is_some());
        if deferred && self.plan.style == StylePath::DeferredIso {
            let (l, view) = (self.light_dir(), self.view());
            let col = styled(volume, s, self.camera, self.light, l, view, p, !s0, c);
            return [col[0], col[1], col[2], 1.0];
        }
        let g = if deferred {
            volume.cubic(p).gradient
        } else {
            self.gradient(p)
        };
        let col = match (self.plan.light, s.scattering.as_ref()) {
            (Lit::Scattering(_), Some(sc)) if self.plan.lit_surfaces() => self.iso_lit(sc, c, g, p),
            (Lit::BlinnPhong, _) => {
                let (view, l) = (self.view(), self.light_dir());
                shading::shade(c, 1.0, g, view, l, self.light, self.eps())
            }
            _ => c,
        };
        [col[0], col[1], col[2], 1.0]
    }

    /// Brackets between consecutive points a, the samples, b (the GPU's
    /// convention: the crossings in front of a sample are composited
    /// before it); each crossing refined by bisection, nearest first; DVR
    /// samples count behind the first crossing, unshaded.
    fn hybrid(&self, hit: &mut Option<(DVec3, bool)>) -> [f64; 4] {
        let (s, tf) = (self.s, self.tf);
        let mut pts = Vec::with_capacity(self.ts.len() + 2);
        pts.push(self.a);
        pts.extend(&self.ts);
        pts.push(self.b);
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
        // Surfaces and samples lit through the deep shadow map.
        let lit = s.scattering.as_ref().filter(|_| self.plan.lit_surfaces());
        let mut acc = [0f64; 4];
        let mut behind = false;
        let composite = |acc: &mut [f64; 4], col: [f64; 3], al: f64| {
            let k = 1.0 - acc[3];
            acc[0] += k * col[0];
            acc[1] += k * col[1];
            acc[2] += k * col[2];
            acc[3] += k * al;
        };
        let mut v0 = self.phys(self.field(self.at(self.a)));
        for (i, w) in pts.windows(2).enumerate() {
            let v1 = self.phys(self.field(self.at(w[1])));
            let mut hits: Vec<(f64, usize)> = Vec::new();
            for (j, &(iv, _, _)) in surfaces.iter().enumerate() {
                let s0 = v0 >= iv;
                if (v1 >= iv) != s0 {
                    hits.push((self.polish(self.bisect(w[0], w[1], iv, s0), iv), j));
                }
            }
            hits.sort_by(|x, y| x.0.total_cmp(&y.0));
            if let (None, Some(&(t, j))) = (*hit, hits.first()) {
                *hit = Some((self.at(t), v0 < surfaces[j].0));
            }
            for (t, j) in hits {
                let (iv, al, c) = surfaces[j];
                let p = self.at(t);
                let col = if let Some(st) = self.styles {
                    self.style_color(st, iv, p, false).map(|x| x * al)
                } else if let Some(sc) = lit {
                    self.iso_lit(sc, c, self.gradient(p), p).map(|x| x * al)
                } else if self.plan.light == Lit::BlinnPhong {
                    self.blinn_phong([c[0] * al, c[1] * al, c[2] * al], al, p)
                } else {
                    [c[0] * al, c[1] * al, c[2] * al]
                };
                composite(&mut acc, col, al);
                behind = true;
                if acc[3] >= self.stop {
                    return acc;
                }
            }
            // pts[i + 1] is a sample unless it is b.
            if behind && i + 1 < pts.len() - 1 {
                let (mut c, al) = tf.eval(v1);
                let alpha = crate::tf::correct_opacity(al, self.seg, self.unit());
                if alpha > 0.0 {
                    let p = self.at(w[1]);
                    if let Some(st) = self.styles {
                        c = self.style_color(st, v1, p, true);
                    } else if let Some(sc) = lit {
                        c = sc.source(c, p, self.view(), |i| self.transmittance(sc, i, p));
                    }
                    composite(&mut acc, [c[0] * alpha, c[1] * alpha, c[2] * alpha], alpha);
                    if acc[3] >= self.stop {
                        return acc;
                    }
                }
            }
            v0 = v1;
        }
        acc
    }

    /// Front-to-back emission and absorption, each sample lit by the
    /// plan's light (the scattering model's source, surface shading on its
    /// TF range, a style TF or Blinn-Phong).
    fn dvr(&self) -> [f64; 4] {
        let scatter = match self.plan.light {
            Lit::Scattering(_) => self.s.scattering.as_ref(),
            _ => None,
        };
        let mut acc = [0f64; 4];
        for &t in &self.ts {
            let p = self.at(t);
            let v = self.phys(self.field(p));
            let (c, al) = self.tf.eval(v);
            let alpha = crate::tf::correct_opacity(al, self.seg, self.unit());
            if alpha <= 0.0 {
                continue;
            }
            let mut col = [c[0] * alpha, c[1] * alpha, c[2] * alpha];
            match (scatter, self.styles) {
                // Surface shading on the scattering model's TF range.
                (Some(sc), _) if sc.surface_shaded(v) => col = self.blinn_phong(col, alpha, p),
                (Some(sc), _) => {
                    col = sc
                        .source(c, p, self.view(), |i| self.transmittance(sc, i, p))
                        .map(|x| x * alpha)
                }
                (None, Some(st)) => col = self.style_color(st, v, p, true).map(|x| x * alpha),
                (None, None) if self.plan.light == Lit::BlinnPhong => {
                    col = self.blinn_phong(col, alpha, p)
                }
                (None, None) => {}
            }
            let k = 1.0 - acc[3];
            acc[0] += k * col[0];
            acc[1] += k * col[1];
            acc[2] += k * col[2];
            acc[3] += k * alpha;
            if acc[3] >= self.stop {
                break;
            }
        }
        acc
    }
}

/// The ray's interval inside the volume box beyond the near plane, the
/// clip region and in front of meshes: (t0, [a, b]) with t0 the sample
/// grid's origin (where the ray enters the box beyond the near plane: the
/// GPU's convention; clipping and geometry only bound which samples are
/// taken); None where it is empty.
pub(super) fn interval(
    volume: &Volume,
    camera: &Camera,
    s: &RenderSettings,
    dir: DVec3,
    t_near: f64,
    t_geom: f64,
) -> Option<(f64, (f64, f64))> {
    let (t_in, t_out) = ray_box(camera.eye, dir, volume.box_min(), volume.box_max())?;
    let t0 = t_in.max(t_near);
    let (c0, c1) = s.clip.interval(camera.eye, dir);
    let a = t0.max(c0);
    let b = t_out.min(c1).min(t_geom);
    (b > a).then_some((t0, (a, b)))
}
