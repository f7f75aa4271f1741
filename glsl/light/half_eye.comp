#version 460
// variants: POOL_SPLIT
// Half-angle slicing, the eye half of slice `slice.k`
// (glsl/include/half_angle.glsl): each pixel's ray meets the slice's plane
// at p; inside the ray's interval (the ray start/length images, the near
// and far planes, the clip region: the ray caster's interval) the sample
// is lit by the light buffer (the slices before it, plus half its own
// slab: the slab's midpoint) and composited with the spacing along this
// ray, d / |s . dir|: front to back where the ray meets the slices in
// increasing distance (s . dir > 0), back to front otherwise. Slices run
// from the light's side, so eye and light see the same samples once.
layout(local_size_x = 8, local_size_y = 8) in;

#include "frame.glsl"
#include "volume.glsl"
#include "pixel_ray.glsl"
#include "phase.glsl"
#include "extinction.glsl"
#include "half_angle.glsl"
#include "shading.glsl"

// Central differences over one voxel spacing (volume.glsl gradient_brick's
// units: uploaded values per smallest spacing), each tap its own brick.
// One loop over the six taps: one inlined sample_volume, not six (the
// optimizer's time grows with the inlined fetch code).
vec3 gradient_at(vec3 p) {
    Brick k = brick_at(p);
    if (k.entry >= ENTRY_CONST) return vec3(0.0);
    vec3 s = spacing.xyz;
    vec3 g = vec3(0.0);
    for (int i = 0; i < 6; i++) {
        int a = i >> 1;
        float sign = (i & 1) == 0 ? 1.0 : -1.0;
        vec3 o = vec3(0.0);
        o[a] = sign * s[a];
        g[a] += sign * sample_volume(p + o);
    }
    return g / (2.0 * (s / lod.w));
}

// Set 2 (halfangle::HALF_EYE_BINDINGS; 0: extinction.glsl, 2, 7, 8, 9: half_angle.glsl).
layout(std430, set = 2, binding = 1) readonly buffer TfTable { vec4 tf_table[]; };
layout(set = 2, binding = 3, rgba32f) readonly uniform image2D ray_start_image;
layout(set = 2, binding = 4, r32f) readonly uniform image2D ray_length_image;
layout(set = 2, binding = 5, rgba32f) uniform image2D compositing_buffer;
layout(std430, set = 2, binding = 6) buffer Samples { uint samples_taken[]; };

// The TF colour at raw value v (the table's rgb; its alpha is unused here).
vec3 tf_color(float raw) {
    float n = float(dims.w);
    float x = clamp(tf_map.x * raw + tf_map.y, 0.0, 1.0) * (n - 1.0);
    int i = min(int(x), dims.w - 2);
    return mix(tf_table[i].rgb, tf_table[i + 1].rgb, x - float(i));
}

// 1 - e^-x without cancellation for small x.
float one_minus_exp(float x) {
    return x < 1e-3 ? x * (1.0 - 0.5 * x * (1.0 - x / 3.0)) : 1.0 - exp(-x);
}

void main() {
    uvec2 px = slice_item();
    if (px.x >= size.x || px.y >= size.y) return;
    ivec2 ip = ivec2(px);
    uint idx = px.y * size.x + px.x;
    bool first = slice.first != 0u;
    vec4 acc = first ? vec4(0.0) : imageLoad(compositing_buffer, ip);
    uint n = first ? 0u : samples_taken[idx];
    if (first) samples_taken[size.x * size.y + idx] = floatBitsToUint(3.4e38);
    // The slice's point on this pixel's ray first (arithmetic only): rays
    // that meet it outside the active bricks' box read no image.
    Ray r = pixel_ray(vec2(px) + 0.5);
    float sd = dot(half_angle.xyz, r.dir);
    float t = (slice_offset(slice.k) - dot(half_angle.xyz, r.o)) / sd;
    vec3 p = r.o + r.dir * t;
    bool near_box = abs(sd) > 1e-6 && float(slice.k) < half_range.y
        && all(greaterThanEqual(p, half_lo.xyz)) && all(lessThanEqual(p, half_hi.xyz));
    if (near_box) {
        vec4 start = imageLoad(ray_start_image, ip);
        float len = imageLoad(ray_length_image, ip).r;
        vec2 clip = clip_interval(r.o, r.dir);
        if (len > 0.0 && start.w != 0.0 && clip.x < clip.y) {
            float t_in = max(ray_box(r, box_min.xyz, box_max.xyz).x, r.t_near);
            float t_image = dot(start.xyz - r.o, r.dir);
            float t_end = min(t_image + len, r.t_far);
            float t_start = max(max(t_image, t_in), clip.x);
            if (t >= t_start && t < t_end) {
                float raw = sample_volume(p);
                float sig = extinction_at(raw);
                n++;
                if (sig > 0.0) {
                    float a = one_minus_exp(sig * half_angle.w / abs(sd));
                    vec3 c = tf_color(raw);
                    vec3 view = -r.dir;
                    vec3 l = light_pos[0].xyz;
                    float tr = exp(-(light_depth(p) + 0.5 * sig * half_range.z));
                    if (MESH) tr *= mesh_visibility(p);
                    vec3 rho = clamp(c * scatter_albedo.rgb, 0.0, 1.0);
                    vec3 lin = vec3(scatter.w)
                        + tr * phase_eval(uint(scatter_albedo.w), scatter_phase.xyz, -dot(l, view))
                        * light_rgb[0].rgb;
                    if (MULTIPLE && !first) {
                        // The indirect light, scattered isotropically.
                        lin += indirect_bilinear(slice.parity, light_coord(p)) * PHASE_INV_4PI
                            * light_rgb[0].rgb;
                    }
                    vec4 s = vec4(a * (scatter.z * max(c, vec3(0.0)) + rho * lin), a);
                    float coord = tf_map.x * raw + tf_map.y;
                    if (SURFACE && coord >= scatter_surface.x
                        && coord <= scatter_surface.y) {
                        // Surface shading on the scene's TF range (Blinn-Phong).
                        s.rgb = shade(c * a, a, gradient_at(p), view);
                    }
                    acc = sd > 0.0 ? acc + (1.0 - acc.a) * s : s + (1.0 - a) * acc;
                }
            }
        }
    }
    imageStore(compositing_buffer, ip, acc);
    samples_taken[idx] = n;
}
