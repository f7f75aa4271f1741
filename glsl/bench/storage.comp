#version 460
// `rtvg bench-storage`: the plain (unbricked, unshaded) ray caster with the
// volume either in a storage buffer filtered by hand (STORAGE 0, rtvg's
// choice) or in a sampled 3D image with the sampler's trilinear filtering
// (STORAGE 1), to measure which is faster on a device. u8 volumes.
layout(local_size_x = 8, local_size_y = 8) in;
layout(constant_id = SPEC_STORAGE) const uint STORAGE = 0;

// Mirrored by `StorageBenchParams` in src/bench.rs (a test compares them).
layout(std140, set = 0, binding = 0) uniform Params {
    vec4 eye;
    vec4 cam_right;   // right * tan(fov/2) * aspect
    vec4 cam_up;      // up * tan(fov/2)
    vec4 cam_forward; // w: near
    vec4 box_min;
    vec4 box_max;
    vec4 spacing;
    ivec4 dims;
    vec4 tf_map;      // lo, 1/(hi-lo), table size, step h (world)
    uvec4 size;
};
layout(std430, set = 2, binding = 0) readonly buffer Voxels { uint voxels[]; };
layout(set = 2, binding = 1) uniform sampler3D volume_tex;
layout(std430, set = 2, binding = 2) readonly buffer Tf { vec4 tf_table[]; };
layout(std430, set = 2, binding = 3) writeonly buffer Out { vec4 out_rgba[]; };
// Samples taken per pixel (samples per second against rtvg's bricked loop).
layout(std430, set = 2, binding = 4) writeonly buffer Samples { uint out_samples[]; };

float voxel(ivec3 c) {
    uint idx = uint(c.x) + uint(dims.x) * (uint(c.y) + uint(dims.y) * uint(c.z));
    return float((voxels[idx >> 2] >> ((idx & 3u) * 8u)) & 0xffu);
}

float sample_volume(vec3 p) {
    if (STORAGE == 1u) {
        return texture(volume_tex, (p - box_min.xyz) / (box_max.xyz - box_min.xyz)).r * 255.0;
    }
    vec3 x = clamp((p - box_min.xyz) / spacing.xyz - 0.5, vec3(0.0), vec3(dims.xyz - 1));
    ivec3 i0 = ivec3(floor(x));
    ivec3 i1 = min(i0 + 1, dims.xyz - 1);
    vec3 f = x - vec3(i0);
    float c00 = mix(voxel(i0), voxel(ivec3(i1.x, i0.y, i0.z)), f.x);
    float c10 = mix(voxel(ivec3(i0.x, i1.y, i0.z)), voxel(ivec3(i1.x, i1.y, i0.z)), f.x);
    float c01 = mix(voxel(ivec3(i0.x, i0.y, i1.z)), voxel(ivec3(i1.x, i0.y, i1.z)), f.x);
    float c11 = mix(voxel(ivec3(i0.x, i1.y, i1.z)), voxel(i1), f.x);
    return mix(mix(c00, c10, f.y), mix(c01, c11, f.y), f.z);
}

void main() {
    uvec2 px = gl_GlobalInvocationID.xy;
    if (px.x >= size.x || px.y >= size.y) return;
    vec2 ndc = (vec2(px) + 0.5) / vec2(size.xy) * 2.0 - 1.0;
    vec3 dir = normalize(cam_forward.xyz + cam_right.xyz * ndc.x - cam_up.xyz * ndc.y);
    vec3 inv = 1.0 / dir;
    vec3 ta = (box_min.xyz - eye.xyz) * inv, tb = (box_max.xyz - eye.xyz) * inv;
    vec3 t0v = min(ta, tb), t1v = max(ta, tb);
    float t0 = max(max(t0v.x, max(t0v.y, t0v.z)), cam_forward.w / dot(dir, cam_forward.xyz));
    float t1 = min(t1v.x, min(t1v.y, t1v.z));
    vec4 acc = vec4(0.0);
    float h = tf_map.w;
    float n = tf_map.z;
    uint taken = 0u;
    for (float t = t0 + 0.5 * h; t < t1; t += h) {
        taken++;
        float s = sample_volume(eye.xyz + dir * t);
        float x = clamp((s - tf_map.x) * tf_map.y, 0.0, 1.0) * (n - 1.0);
        int i = min(int(x), int(n) - 2);
        vec4 c = mix(tf_table[i], tf_table[i + 1], x - float(i));
        acc += (1.0 - acc.a) * vec4(c.rgb * c.a, c.a);
        if (acc.a >= 0.99) break;
    }
    out_rgba[px.y * size.x + px.x] = acc;
    out_samples[px.y * size.x + px.x] = taken;
}
