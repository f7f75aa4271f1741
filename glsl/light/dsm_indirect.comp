#version 460
// variants: POOL_SPLIT
// The deep shadow map's second, low-resolution regular map (lecture:
// "Scattering (1)(2)"; src/render/dsm/): the multiple-scattering
// approximation's indirect light J (rgb, relative to its light's
// intensity) on a grid of N x N texels x D slices perpendicular to a
// directional light's travel (one grid per such light), one slice per
// dispatch (push constants: the slice, the grid), after the full map. Each texel's ray along the light's travel crosses slice k's
// slab (dl long, the grid's texel); as half-angle slicing's light half
// does (glsl/light/half_light.comp), the slab blurs the slice before it
// over the cone's spread (the centre and four taps r texels away, weights
// 1/2 and 1/8), attenuates it by absorption alone, sigma_t (1 - rho) per
// channel, and adds the forward fraction of what it scatters out of the
// direct beam, rho (1 - e^-sigma_t dl) e^-tau fwd; tau, the direct beam's
// optical depth along the texel's ray, goes on in DsmTau. The grids lie in
// the node pool after the node bricks (their records: from the index's
// word 10, glsl/include/dsm.glsl).
layout(local_size_x = 8, local_size_y = 8) in;

#include "frame.glsl"
#include "volume.glsl"
#include "pixel_ray.glsl"
#include "extinction.glsl"

// Set 2 (dsm::DSM_INDIRECT_BINDINGS; 0: extinction.glsl).
layout(std430, set = 2, binding = 1) readonly buffer DsmIndex { uint dsm_index[]; };
layout(std430, set = 2, binding = 2) buffer DsmNodes { float dsm_nodes[]; };
layout(std430, set = 2, binding = 3) buffer DsmTau { float dsm_tau[]; };
layout(std430, set = 2, binding = 4) readonly buffer TfTable { vec4 tf_table[]; };

layout(push_constant) uniform Slice { uint k; uint g; } slice;

#define DSM_WORD(i) dsm_index[i]
#define DSM_NODE(i) dsm_nodes[i]
#include "dsm.glsl"

vec3 tf_color(float raw) {
    float n = float(dims.w);
    float x = clamp(tf_map.x * raw + tf_map.y, 0.0, 1.0) * (n - 1.0);
    int i = min(int(x), dims.w - 2);
    return mix(tf_table[i].rgb, tf_table[i + 1].rgb, x - float(i));
}

void main() {
    uint rec = dsm_grid_rec(slice.g);
    vec4 h0 = dsm_h(rec, 0u), h1 = dsm_h(rec, 1u), h2 = dsm_h(rec, 2u), h3 = dsm_h(rec, 3u);
    uint n = uint(h0.w), base = dsm_grid_word(slice.g, 0u);
    uvec2 q = gl_GlobalInvocationID.xy;
    if (q.x >= n || q.y >= n) return;
    uint k = slice.k;
    uint idx = q.y * n + q.x;
    float dl = length(h1.xyz);
    vec3 j = vec3(0.0);
    if (k > 0u) {
        // The slice before, blurred (bilinear taps, clamped to the grid).
        vec2 u = vec2(q);
        float r = h1.w;
        j = 0.5 * dsm_indirect_slice(base, n, k - 1u, u)
            + 0.125 * (dsm_indirect_slice(base, n, k - 1u, u + vec2(r, 0.0))
                       + dsm_indirect_slice(base, n, k - 1u, u - vec2(r, 0.0))
                       + dsm_indirect_slice(base, n, k - 1u, u + vec2(0.0, r))
                       + dsm_indirect_slice(base, n, k - 1u, u - vec2(0.0, r)));
    }
    float tau = k == 0u ? 0.0 : dsm_tau[idx];
    // The slab's centre on the texel's ray.
    vec3 p = h0.xyz + (float(q.x) + 0.5) * h1.xyz + (float(q.y) + 0.5) * h2.xyz
        + h3.xyz * (h3.w + (float(k) + 0.5) * dl);
    if (all(greaterThanEqual(p, box_min.xyz)) && all(lessThanEqual(p, box_max.xyz))) {
        vec2 c = clip_interval(p, h3.xyz);
        if (c.x <= 0.0 && c.y >= 0.0) {
            Brick b = brick_at(p);
            if (b.entry != ENTRY_EMPTY) {
                float raw = sample_brick(b, p);
                float sig = extinction_at(raw);
                vec3 rho = clamp(tf_color(raw) * scatter_albedo.rgb, 0.0, 1.0);
                j = j * exp(-sig * (1.0 - rho) * dl)
                    + rho * (1.0 - exp(-sig * dl)) * exp(-tau) * h2.w;
                tau += sig * dl;
            }
        }
    }
    dsm_tau[idx] = tau;
    uint at = base + 4u * (k * n * n + idx);
    dsm_nodes[at] = j.r;
    dsm_nodes[at + 1u] = j.g;
    dsm_nodes[at + 2u] = j.b;
    dsm_nodes[at + 3u] = 0.0;
}
