//! The reference's volume illumination toward one light: f64 shadow rays
//! through the medium (and, in hybrid frames, across the surfaces), the
//! meshes' visibility, and meshes lit by the scattering lights.

use super::{ray_box, FieldSource, ReferenceOptions};
use crate::geometry::Geometry;
use crate::model::{Light, RenderSettings, ValueMap};
use crate::tf::TransferFunction;
use crate::volume::Volume;
use glam::DVec3;

/// The field at world point p (analytic or the voxels, as `opts` says).
pub(super) fn field_at(volume: &Volume, opts: &ReferenceOptions, p: DVec3) -> f64 {
    match (opts.field, &volume.analytic) {
        (FieldSource::Analytic, Some(g)) => g.eval_world(p),
        _ => volume.sample(p),
    }
}

/// Volume illumination: the optical depth from p toward light i, by a
/// shadow ray marched in f64 (midpoint rule, steps of at most
/// `shadow_step` voxels) through the volume box and the clip region, up
/// to a point light; stops once it passes 60 (e^-60 ~ 1e-26). The lit
/// isosurface's shadows take the solid (the side `iso_solid_above`
/// picks) as an opaque medium (its map's, `light::extinction_table`).
#[allow(clippy::too_many_arguments)]
pub fn shadow_depth(
    volume: &Volume,
    tf: &TransferFunction,
    vm: ValueMap,
    s: &RenderSettings,
    opts: &ReferenceOptions,
    sc: &crate::model::scatter::Scattering,
    i: usize,
    p: DVec3,
) -> f64 {
    let h_shadow = opts.shadow_step * crate::model::min_spacing(volume);
    let iso_solid = s.iso_lit();
    let unit = s.unit(volume);
    let to_phys = |raw: f64| vm.slope * raw + vm.intercept;
    let (l, _, dist) = sc.lights[i].at(p);
    let Some((t0, t1)) = ray_box(p, l, volume.box_min(), volume.box_max()) else {
        return 0.0;
    };
    let (c0, c1) = s.clip.interval(p, l);
    let (ta, tb) = (c0.max(0.0).max(t0), t1.min(c1).min(dist));
    if tb <= ta {
        return 0.0;
    }
    let solid_above = iso_solid && crate::model::settings::iso_solid_above(volume, vm, s.iso_value);
    let n = ((tb - ta) / h_shadow).ceil().max(1.0) as usize;
    let seg = (tb - ta) / n as f64;
    let mut tau = 0.0;
    // Hybrid frames: each surface crossed, -ln(1 - opacity) (at most 60),
    // from p's value on (glsl/light/dsm_build.comp crossings_depth).
    let hybrid = s.hybrid_lit() && !opts.light_ignores_surfaces;
    let mut prev = if hybrid {
        to_phys(field_at(volume, opts, p + l * ta))
    } else {
        0.0
    };
    for k in 0..n {
        let q = p + l * (ta + (k as f64 + 0.5) * seg);
        let v = to_phys(field_at(volume, opts, q));
        if hybrid {
            for i in &s.isosurfaces {
                if (prev >= i.value) != (v >= i.value) {
                    tau += (-(1.0 - i.opacity).max(1e-26).ln()).min(60.0);
                }
            }
            prev = v;
        }
        let a = if iso_solid {
            ((v >= s.iso_value) == solid_above) as u8 as f64
        } else {
            tf.eval(v).1
        };
        if a > 0.0 {
            tau += crate::tf::extinction(a, unit) * seg;
            if tau > 60.0 {
                return tau;
            }
        }
    }
    tau
}

/// Volume illumination: 0 where a mesh lies between p and light i
/// (meshes are opaque: the ray's whole length toward the light, inside
/// the volume box or not), else 1.
pub(super) fn mesh_visibility(
    geometry: Option<&Geometry>,
    opts: &ReferenceOptions,
    sc: &crate::model::scatter::Scattering,
    i: usize,
    p: DVec3,
) -> f64 {
    match geometry {
        Some(g) if !g.is_empty() && !opts.ignore_mesh_shadows => {
            let (l, _, dist) = sc.lights[i].at(p);
            if g.occludes(p, l, 0.0, dist) {
                0.0
            } else {
                1.0
            }
        }
        _ => 1.0,
    }
}

/// A mesh lit by the scattering model's lights (RenderSettings::meshes_lit;
/// glsl/geometry/mesh.frag mesh_lit): the `[light]` ambient term, and per
/// light its Blinn-Phong diffuse and specular terms times the exact
/// transmittance from the hit offset by `iso_shadow_bias` along the
/// normal toward the viewer (the meshes' visibility times e^- the
/// medium's depth).
#[allow(clippy::too_many_arguments)]
pub(super) fn mesh_lit(
    volume: &Volume,
    tf: &TransferFunction,
    vm: ValueMap,
    light: &Light,
    s: &RenderSettings,
    geometry: Option<&Geometry>,
    opts: &ReferenceOptions,
    sc: &crate::model::scatter::Scattering,
    m: &crate::geometry::Material,
    normal: DVec3,
    view: DVec3,
    p: DVec3,
) -> [f64; 3] {
    let c = m.color;
    let ka = m.ambient * light.intensity;
    let mut lin = [c[0] * ka, c[1] * ka, c[2] * ka];
    let n = if normal.dot(view) < 0.0 {
        -normal
    } else {
        normal
    };
    let q = p + n * s.iso_shadow_bias(volume);
    for (i, ls) in sc.lights.iter().enumerate() {
        let (l, e, _) = ls.at(p);
        let ndl = n.dot(l);
        if !(ndl > 0.0) {
            continue;
        }
        let t = if opts.ignore_iso_shadows {
            1.0
        } else {
            mesh_visibility(geometry, opts, sc, i, q)
                * (-shadow_depth(volume, tf, vm, s, opts, sc, i, q)).exp()
        };
        let hv = l + view;
        let spec = if hv.length_squared() > 1e-12 {
            n.dot(hv.normalize()).max(0.0).powf(m.shininess)
        } else {
            0.0
        };
        for ch in 0..3 {
            lin[ch] += e * t * ls.intensity[ch] * (c[ch] * m.diffuse * ndl + m.specular * spec);
        }
    }
    lin
}
