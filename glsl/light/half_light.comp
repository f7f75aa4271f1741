#version 460
// variants: POOLS2 POOLS3 POOLS4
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
    if (all(greaterThanEqual(p, max(box_min.xyz, half_lo.xyz)))
        && all(lessThanEqual(p, min(box_max.xyz, half_hi.xyz)))) {
        vec2 c = clip_interval(o, wl);
        if (t >= c.x && t <= c.y) {
            Brick b = brick_at(p);
            if (b.entry != ENTRY_EMPTY) tau += extinction_at(sample_brick(b, p)) * half_range.z;
        }
    }
    light_tau[idx] = tau;
}
