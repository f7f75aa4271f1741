#version 460
// variants: GRAD_POOL PREINT GRAD_POOL+PREINT POOL_SPLIT GRAD_POOL+POOL_SPLIT PREINT+POOL_SPLIT GRAD_POOL+PREINT+POOL_SPLIT
// GPU ray casting, fragment entry point (a full-screen triangle writes the
// compositing buffer as its colour attachment): see glsl/include/raycast.glsl.
#include "frame.glsl"
#include "raycast.glsl"

layout(std430, set = 2, binding = 4) buffer Samples { uint samples_taken[]; };
layout(location = 0) out vec4 compositing_buffer;

void main() {
    uvec2 px = uvec2(gl_FragCoord.xy);
    uint n;
    float t_opaque;
    compositing_buffer = cast_ray(px, n, t_opaque);
    samples_taken[px.y * size.x + px.x] = n;
    // After the counts: where the ray became opaque (occlusion culling).
    samples_taken[size.x * size.y + px.y * size.x + px.x] = floatBitsToUint(t_opaque);
}
