#version 460
// `rtvg bench-cubic`: value, gradient and Hessian of the tri-cubic B-spline
// at a list of points, by one of three constructions (VARIANT):
// 0 the direct 64 taps from a storage buffer of the volume's voxels (its
//   own type, packed in 32-bit words as in the brick pool),
// 1 the 92-fetch linear construction over trilinear values filtered by
//   hand from the same buffer (f32 weights),
// 2 the same construction through a sampled 3D image's hardware trilinear
//   filter, the image in the volume's own format (u8 R8_UNORM, u16
//   R16_UNORM, i16 R16_SNORM, f32 R32_SFLOAT; `scale` turns the
//   normalized value back into stored units). The sampler's weight
//   precision is the device's (8-bit fractions for unorm8 on lavapipe).
// See glsl/include/cubic.glsl.
layout(local_size_x = 64) in;
layout(constant_id = SPEC_VARIANT) const uint VARIANT = 0;
layout(constant_id = SPEC_DTYPE) const uint DTYPE = 3; // 0 u8, 1 u16, 2 i16, 3 f32

// Mirrored by `CubicBenchParams` in src/bench/cubic.rs (a test compares them).
layout(std140, set = 0, binding = 0) uniform CubicParams {
    ivec4 dims;   // w: number of points
    vec4 scale;   // x: stored units per normalized texel value
};
layout(std430, set = 2, binding = 0) readonly buffer Voxels { uint voxels[]; };
layout(set = 2, binding = 1) uniform sampler3D volume_tex;
// Voxel coordinates (voxel i centred at i), w unused.
layout(std430, set = 2, binding = 2) readonly buffer Points { vec4 points[]; };
// Per point: value, gradient xyz; Hessian xx yy zz; xy xz yz, 0, 0.
layout(std430, set = 2, binding = 3) writeonly buffer Out { vec4 out_values[]; };

float voxel(int i, int j, int k) {
    ivec3 c = clamp(ivec3(i, j, k), ivec3(0), dims.xyz - 1);
    uint g = uint(c.x) + uint(dims.x) * (uint(c.y) + uint(dims.y) * uint(c.z));
    return DTYPE == 0u ? float((voxels[g >> 2] >> ((g & 3u) * 8u)) & 0xffu)
         : DTYPE == 1u ? float((voxels[g >> 1] >> ((g & 1u) * 16u)) & 0xffffu)
         : DTYPE == 2u ? float(bitfieldExtract(int(voxels[g >> 1]), int((g & 1u) * 16u), 16))
         : uintBitsToFloat(voxels[g]);
}

float trilinear(vec3 x) {
    if (VARIANT == 2u) {
        return texture(volume_tex, (x + 0.5) / vec3(dims.xyz)).r * scale.x;
    }
    vec3 c = clamp(x, vec3(0.0), vec3(dims.xyz - 1));
    ivec3 i0 = ivec3(floor(c));
    vec3 f = c - vec3(i0);
    float c00 = mix(voxel(i0.x, i0.y, i0.z), voxel(i0.x + 1, i0.y, i0.z), f.x);
    float c10 = mix(voxel(i0.x, i0.y + 1, i0.z), voxel(i0.x + 1, i0.y + 1, i0.z), f.x);
    float c01 = mix(voxel(i0.x, i0.y, i0.z + 1), voxel(i0.x + 1, i0.y, i0.z + 1), f.x);
    float c11 = mix(voxel(i0.x, i0.y + 1, i0.z + 1), voxel(i0.x + 1, i0.y + 1, i0.z + 1), f.x);
    return mix(mix(c00, c10, f.y), mix(c01, c11, f.y), f.z);
}

#define CUBIC_TAP(i, j, k) voxel(i, j, k)
#define CUBIC_LIN(x) trilinear(x)
#include "cubic.glsl"

void main() {
    uint n = gl_GlobalInvocationID.x;
    if (n >= uint(dims.w)) return;
    vec3 x = points[n].xyz;
    Cubic c = VARIANT == 0u ? cubic_taps(x) : cubic_linear(x);
    out_values[3u * n] = vec4(c.value, c.g);
    out_values[3u * n + 1u] = vec4(c.h[0][0], c.h[1][1], c.h[2][2], 0.0);
    out_values[3u * n + 2u] = vec4(c.h[0][1], c.h[0][2], c.h[1][2], 0.0);
}
