#version 460
// variants: GRAD_POOL PREINT GRAD_POOL+PREINT POOL_SPLIT GRAD_POOL+POOL_SPLIT PREINT+POOL_SPLIT GRAD_POOL+PREINT+POOL_SPLIT
// GPU ray casting, compute entry point (8x8 tiles): see glsl/include/raycast.glsl.
layout(local_size_x = 8, local_size_y = 8) in;

#include "frame.glsl"
#include "raycast.glsl"

layout(set = 2, binding = 5, rgba32f) writeonly uniform image2D compositing_buffer;
layout(std430, set = 2, binding = 4) buffer Samples { uint samples_taken[]; };

void main() {
    uvec2 px = gl_GlobalInvocationID.xy;
    if (px.x >= size.x || px.y >= size.y) return;
    uint n;
    float t_opaque;
    vec4 acc = cast_ray(px, n, t_opaque);
    imageStore(compositing_buffer, ivec2(px), acc);
    samples_taken[px.y * size.x + px.x] = n;
    // After the counts: where the ray became opaque (occlusion culling).
    samples_taken[size.x * size.y + px.y * size.x + px.x] = floatBitsToUint(t_opaque);
}
