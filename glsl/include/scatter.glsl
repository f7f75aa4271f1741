// Volume illumination in the ray caster (src/model/scatter.rs; the
// lecture's "Volume Illumination – Scattering"): a DVR sample's source S =
// e c + rho (A + sum_l E_l T_l p(-l . w)) per unit extinction, composited
// as alpha S. SCATTER (constant_id SPEC_SCATTER): 0 off, 1 every light unattenuated,
// 2 T_l from the shadow volume (glsl/light/shadow.comp): per active brick
// a lattice of shadow.y^3 optical depths toward each light, shadow.x
// voxels apart from the brick's corner, interpolated trilinearly (the
// lattice includes the brick's faces, so no apron is needed).
// MESH (constant_id SPEC_MESH): the pool also holds each lattice point's
// visibility past the scene's meshes (glsl/light/shadow.comp),
// interpolated trilinearly and multiplied into the transmittance.
// SCATTER 4: T_l from the deep shadow map (glsl/include/dsm.glsl, bound
// at the same two bindings: its index and its node pool).

#include "phase.glsl"
#include "lights.glsl"

layout(constant_id = SPEC_SCATTER) const uint SCATTER = 0;
layout(constant_id = SPEC_MESH) const bool MESH = false;

// Set 2 of the ray caster: the shadow slot of each finest-level virtual
// brick and the optical depths (light-major: light, slot, point).
layout(std430, set = 2, binding = 10) readonly buffer ShadowIndex { uint shadow_index[]; };
layout(std430, set = 2, binding = 11) readonly buffer ShadowPool { float shadow_pool[]; };

#define DSM_WORD(i) shadow_index[i]
#define DSM_NODE(i) shadow_pool[i]
#include "dsm.glsl"

// The pool's value at lattice coordinate u (trilinear; base: the
// cell's first point, e points per edge).
float shadow_lattice(uint base, vec3 f, int e) {
    uint dy = uint(e), dz = uint(e * e);
    float c00 = mix(shadow_pool[base], shadow_pool[base + 1u], f.x);
    float c10 = mix(shadow_pool[base + dy], shadow_pool[base + dy + 1u], f.x);
    float c01 = mix(shadow_pool[base + dz], shadow_pool[base + dz + 1u], f.x);
    float c11 = mix(shadow_pool[base + dz + dy], shadow_pool[base + dz + dy + 1u], f.x);
    return mix(mix(c00, c10, f.y), mix(c01, c11, f.y), f.z);
}

// The transmittance toward light li at p, in the virtual brick whose
// finest-level index is `brick` and world min corner `lo`: e^-depth,
// times the meshes' visibility with MESH.
float shadow_transmittance(uint brick, vec3 lo, vec3 p, int li) {
    uint slot = shadow_index[brick];
    if (slot == 0xFFFFFFFFu) return 1.0;
    int e = int(shadow.y);
    vec3 u = clamp((p - lo) / (spacing.xyz * shadow.x), vec3(0.0), vec3(float(e - 1)));
    ivec3 i = min(ivec3(u), ivec3(e - 2));
    vec3 f = u - vec3(i);
    uint base = (uint(li) * uint(shadow.w) + slot) * uint(shadow.z)
        + uint(i.x + e * (i.y + e * i.z));
    float t = exp(-shadow_lattice(base, f, e));
    if (MESH) {
        t *= shadow_lattice(base + uint(scatter.x) * uint(shadow.w) * uint(shadow.z), f, e);
    }
    return t;
}

// S of a sample with TF colour c at p in brick (index, lo), seen along
// `view` (unit, toward the eye).
vec3 scatter_source(uint brick, vec3 lo, vec3 p, vec3 view, vec3 c) {
    vec3 rho = clamp(c * scatter_albedo.rgb, 0.0, 1.0);
    vec3 lin = vec3(scatter.w);
    for (int i = 0; i < int(scatter.x); i++) {
        float e;
        vec3 l = light_toward(i, p, e);
        float t = SCATTER == SCATTER_SHADOW_VOLUME ? shadow_transmittance(brick, lo, p, i)
            : SCATTER == SCATTER_DEEP ? dsm_transmittance(i, p) : 1.0;
        lin += (e * t * phase_eval(uint(scatter_albedo.w), scatter_phase.xyz, -dot(l, view)))
            * light_rgb[i].rgb;
    }
    if (SCATTER == SCATTER_DEEP) {
        // The multiple-scattering approximation's indirect light (the
        // deep shadow map's second, low-resolution maps, one per
        // directional light), scattered isotropically.
        for (uint g = 0u; g < dsm_grids(); g++) {
            lin += dsm_indirect(g, p) * PHASE_INV_4PI * light_rgb[dsm_grid_word(g, 2u)].rgb;
        }
    }
    return scatter.z * max(c, vec3(0.0)) + rho * lin;
}

// A one-pass isosurface lit by the scattering model's lights through deep
// shadow maps (RenderSettings::iso_lit; SCATTER 4 in the isosurface mode):
// Blinn-Phong per light (two-sided, the [light] table's coefficients),
// each light's diffuse and specular terms times its irradiance factor, its
// RGB intensity and its transmittance from the map at p offset along the
// normal toward the light by shadow_march.w; the [light] ambient term
// unshadowed. The CPU twin is iso_lit in src/reference/mod.rs.
vec3 iso_lit(vec3 c, vec3 grad, vec3 view, vec3 p) {
    vec4 k = light_k;
    vec3 lin = c * (k.x * light_dir.w);
    float g = length(grad);
    if (g <= spacing.w) return lin;
    vec3 n = -grad / g;
    if (dot(n, view) < 0.0) n = -n;
    for (int i = 0; i < int(scatter.x); i++) {
        float e;
        vec3 l = light_toward(i, p, e);
        float ndl = dot(n, l);
        if (!(ndl > 0.0)) continue;
        float t = dsm_transmittance(i, p + n * shadow_march.w);
        vec3 hv = l + view;
        float spec = dot(hv, hv) > 1e-12 ? pow(max(dot(n, normalize(hv)), 0.0), k.w) : 0.0;
        lin += (e * t) * light_rgb[i].rgb * (c * (k.y * ndl) + vec3(k.z * spec));
    }
    return lin;
}
