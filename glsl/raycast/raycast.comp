#version 460
// GPU ray casting (lecture: "Enhancements (2)"): reads the ray start position
// image and the ray length image, marches front to back with opacity
// correction, early ray termination and a jittered start, and writes the HDR
// compositing buffer (associated colour, alpha) plus the samples taken.
//
// Specialization: DTYPE (volume.glsl), BLEND 0 = emission-absorption DVR,
// 1 = maximum intensity projection; SHADING; PREINT; JITTER.
layout(local_size_x = 8, local_size_y = 8) in;

#include "frame.glsl"
#include "volume.glsl"
#include "tf.glsl"
#include "shading.glsl"

layout(constant_id = 1) const uint BLEND = 0;
layout(constant_id = 2) const bool SHADING = false;
layout(constant_id = 3) const bool PREINT = false;
layout(constant_id = 4) const bool JITTER = true;

layout(set = 0, binding = 4, rgba32f) readonly uniform image2D ray_start_image;
layout(set = 0, binding = 5, r32f) readonly uniform image2D ray_length_image;
layout(set = 0, binding = 6, rgba32f) writeonly uniform image2D compositing_buffer;
layout(std430, set = 0, binding = 7) buffer Samples { uint samples_taken[]; };

// Interleaved sampling offset in [0, 1): a hash of pixel and frame (pcg).
float jitter(uvec2 p, uint frame) {
    uint v = p.x * 1973u + p.y * 9277u + frame * 26699u;
    v = v * 747796405u + 2891336453u;
    v = ((v >> ((v >> 28u) + 4u)) ^ v) * 277803737u;
    v = (v >> 22u) ^ v;
    return float(v >> 8) * (1.0 / 16777216.0);
}

void main() {
    uvec2 px = gl_GlobalInvocationID.xy;
    if (px.x >= size.x || px.y >= size.y) return;
    ivec2 ip = ivec2(px);
    vec4 start = imageLoad(ray_start_image, ip);
    float len = imageLoad(ray_length_image, ip).r;
    uint idx = px.y * size.x + px.x;
    if (!(len > 0.0) || start.w == 0.0) {
        imageStore(compositing_buffer, ip, vec4(0.0));
        samples_taken[idx] = 0u;
        return;
    }
    vec3 dir = normalize(start.xyz - eye.xyz);
    vec3 view = -dir;
    float h = march.x;
    float offset = JITTER ? jitter(px, uint(post.w)) : 0.5;
    float t = offset * h;
    uint n = 0u;
    uint max_steps = uint(march.w);
    vec4 acc = vec4(0.0);
    float mx = -3.4e38;
    // Pre-integration: the sample at t stands for the segment
    // [t - h/2, t + h/2] (as a point sample does), looked up by its end values.
    float prev = PREINT ? sample_volume(start.xyz + dir * (t - 0.5 * h)) : 0.0;
    for (; t < len && n < max_steps; t += h) {
        vec3 p = start.xyz + dir * t;
        n++;
        if (BLEND == 1u) {
            mx = max(mx, sample_volume(p));
            continue;
        }
        vec4 c;
        if (PREINT) {
            p += dir * (0.5 * h);
            float raw = sample_volume(p);
            c = preint_lookup(prev, raw);
            prev = raw;
        } else {
            vec4 tf = tf_lookup(sample_volume(p));
            float a = correct_opacity(tf.a, h);
            c = vec4(tf.rgb * a, a);
        }
        if (c.a <= 0.0) continue;
        if (SHADING) {
            c.rgb = shade(c.rgb, c.a, gradient(p), view);
        }
        acc += (1.0 - acc.a) * c;
        if (acc.a >= march.z) break;
    }
    if (BLEND == 1u) {
        vec4 tf = n > 0u ? tf_lookup(mx) : vec4(0.0);
        acc = vec4(tf.rgb * tf.a, tf.a);
    }
    imageStore(compositing_buffer, ip, acc);
    samples_taken[idx] = n;
}
