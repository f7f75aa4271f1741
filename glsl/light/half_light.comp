#version 460
// variants: POOL_SPLIT
// Half-angle slicing, the light half of slice `slice.k`
// (glsl/include/half_angle.glsl): each light-buffer texel's ray along the
// light's travel meets the slice's plane at p; the slab of the slice
// (half_range.z along the light) adds sigma_t(p) times its length to the
// texel's optical depth. Outside the volume box, the clip region or an
// empty brick nothing is added. Runs after the slice's eye half, which
// reads the depths of the slices before it.
layout(local_size_x = 8, local_size_y = 8) in;

#include "frame.glsl"
#include "volume.glsl"
#include "pixel_ray.glsl"
#include "extinction.glsl"
#include "half_angle.glsl"

// Set 2 (halfangle::HALF_LIGHT_BINDINGS; 0: extinction.glsl, 2, 7, 8, 9: half_angle.glsl).
layout(std430, set = 2, binding = 1) readonly buffer TfTable { vec4 tf_table[]; };

vec3 tf_color(float raw) {
    float n = float(dims.w);
    float x = clamp(tf_map.x * raw + tf_map.y, 0.0, 1.0) * (n - 1.0);
    int i = min(int(x), dims.w - 2);
    return mix(tf_table[i].rgb, tf_table[i + 1].rgb, x - float(i));
}

// The multiple-scattering approximation (half_ms.x = 1): the indirect
// light J (rgb, relative to the light's intensity) travels with the
// direct light slice by slice. Each slab blurs it over the cone's spread
// (the centre and four taps half_ms.y texels away, weights 1/2 and 1/8:
// forward-scattered light spreads about the light's travel), attenuates
// it by absorption alone, sigma_t (1 - rho) per channel (scattering keeps
// it going forward: the chromatic attenuation of the lecture's wax
// example), and adds the forward fraction of what the slab scatters out
// of the direct beam, rho (1 - e^-sigma_t d) e^-tau half_ms.z.
void indirect_step(uvec2 q, uint idx, float tau_prev, bool sampled, float raw, bool blocked) {
    uint src = slice.parity, dst = 1u - slice.parity;
    vec3 j = vec3(0.0);
    if (slice.first == 0u) {
        vec2 u = vec2(q);
        float r = half_ms.y;
        j = 0.5 * indirect_bilinear(src, u)
            + 0.125 * (indirect_bilinear(src, u + vec2(r, 0.0)) + indirect_bilinear(src, u - vec2(r, 0.0))
                       + indirect_bilinear(src, u + vec2(0.0, r)) + indirect_bilinear(src, u - vec2(0.0, r)));
    }
    if (sampled) {
        float sig = extinction_at(raw);
        vec3 rho = clamp(tf_color(raw) * scatter_albedo.rgb, 0.0, 1.0);
        float dl = half_range.z;
        j = j * exp(-sig * (1.0 - rho) * dl)
            + rho * (1.0 - exp(-sig * dl)) * exp(-tau_prev) * half_ms.z;
    }
    if (blocked) j = vec3(0.0);
    if (dst == 0u) {
        indirect_a[idx] = vec4(j, 0.0);
    } else {
        indirect_b[idx] = vec4(j, 0.0);
    }
}

void main() {
    uvec2 q = slice_item();
    uint w = uint(light_u.w), h = uint(light_v.w);
    if (q.x >= w || q.y >= h) return;
    uint idx = q.y * w + q.x;
    float tau = slice.first != 0u ? 0.0 : light_tau[idx];
    vec3 wl = -light_pos[0].xyz;  // the light's travel
    vec3 o = light_origin.xyz
        + ((float(q.x) + 0.5) * light_u.xyz + (float(q.y) + 0.5) * light_v.xyz) * light_origin.w;
    float sl = dot(half_angle.xyz, wl);
    float t = (slice_offset(slice.k) - dot(half_angle.xyz, o)) / sl;
    vec3 p = o + wl * t;
    float tau_prev = tau;
    bool sampled = false;
    float raw = 0.0;
    if (all(greaterThanEqual(p, max(box_min.xyz, half_lo.xyz)))
        && all(lessThanEqual(p, min(box_max.xyz, half_hi.xyz)))) {
        vec2 c = clip_interval(o, wl);
        if (t >= c.x && t <= c.y) {
            Brick b = brick_at(p);
            if (b.entry != ENTRY_EMPTY) {
                raw = sample_brick(b, p);
                sampled = true;
                tau += extinction_at(raw) * half_range.z;
            }
        }
    }
    light_tau[idx] = tau;
    // Beyond the texel ray's first mesh the light is gone: no indirect
    // light goes on past it (the direct light's visibility is the eye
    // half's mesh_visibility).
    if (MULTIPLE) indirect_step(q, idx, tau_prev, sampled, raw, MESH && mesh_t[idx] <= t);
}
