// Volume access: voxels in a storage buffer of 32-bit words (u8 packed 4 per
// word, u16/i16 2 per word, f32 one), trilinear reconstruction by hand in
// f32: exact weights, unlike lavapipe's 8-bit filtering of unorm textures,
// and faster on lavapipe (fragment 374 vs 426 ms, compute 423 vs 451 ms per
// 512x512 frame of a 256^3 u8 volume; see the project's lavapipe notes).
// Conventions: cell-centred voxels, clamp to the edge voxels.

layout(constant_id = 0) const uint DTYPE = 0; // 0 u8, 1 u16, 2 i16, 3 f32

layout(std430, set = 0, binding = 1) readonly buffer Voxels { uint voxels[]; };

float voxel(ivec3 c) {
    uint idx = uint(c.x) + uint(dims.x) * (uint(c.y) + uint(dims.y) * uint(c.z));
    if (DTYPE == 0u) {
        return float((voxels[idx >> 2] >> ((idx & 3u) * 8u)) & 0xffu);
    } else if (DTYPE == 1u) {
        return float((voxels[idx >> 1] >> ((idx & 1u) * 16u)) & 0xffffu);
    } else if (DTYPE == 2u) {
        return float(bitfieldExtract(int(voxels[idx >> 1]), int((idx & 1u) * 16u), 16));
    }
    return uintBitsToFloat(voxels[idx]);
}

// Raw (stored) value at world position p.
float sample_volume(vec3 p) {
    vec3 x = (p - box_min.xyz) / spacing.xyz - 0.5;
    x = clamp(x, vec3(0.0), vec3(dims.xyz - 1));
    ivec3 i0 = ivec3(floor(x));
    ivec3 i1 = min(i0 + 1, dims.xyz - 1);
    vec3 f = x - vec3(i0);
    float c000 = voxel(i0);
    float c100 = voxel(ivec3(i1.x, i0.y, i0.z));
    float c010 = voxel(ivec3(i0.x, i1.y, i0.z));
    float c110 = voxel(ivec3(i1.x, i1.y, i0.z));
    float c001 = voxel(ivec3(i0.x, i0.y, i1.z));
    float c101 = voxel(ivec3(i1.x, i0.y, i1.z));
    float c011 = voxel(ivec3(i0.x, i1.y, i1.z));
    float c111 = voxel(i1);
    float c00 = mix(c000, c100, f.x);
    float c10 = mix(c010, c110, f.x);
    float c01 = mix(c001, c101, f.x);
    float c11 = mix(c011, c111, f.x);
    return mix(mix(c00, c10, f.y), mix(c01, c11, f.y), f.z);
}

// Central differences over one voxel spacing per axis (raw units per world unit).
vec3 gradient(vec3 p) {
    vec3 s = spacing.xyz;
    return vec3(
        sample_volume(p + vec3(s.x, 0, 0)) - sample_volume(p - vec3(s.x, 0, 0)),
        sample_volume(p + vec3(0, s.y, 0)) - sample_volume(p - vec3(0, s.y, 0)),
        sample_volume(p + vec3(0, 0, s.z)) - sample_volume(p - vec3(0, 0, s.z))) / (2.0 * s);
}
