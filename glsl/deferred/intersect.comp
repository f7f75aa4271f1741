#version 460
// variants: GRAD_POOL POOL_SPLIT GRAD_POOL+POOL_SPLIT
// Deferred isosurface pipeline, stage 1 (lecture: "Pipeline Stages #1"):
// the ray caster in isosurface mode (BLEND 2, unshaded) over the active
// blocks, writing the intersection image: the refined hit's world position
// and its side (w: +1 the ray comes from the lower values, -1 from the
// higher ones, 0 no hit), and the unshaded surface colour into the
// compositing buffer (shaded by glsl/deferred/shade.comp). The hit's ray
// parameter goes to the samples buffer as in the one-pass ray caster
// (occlusion culling; depth for the meshes is the ray length's).
//
// PROBE: the same pass for a one-pass `iso` or `hybrid` frame asked for
// its AOVs (`rtvg bench`'s error frame): the frame's own blend and
// shading (GRAD_POOL variants: gradients from the pool, as the one-pass
// caster reads them), the first surface's hit, and in probe_image the
// gradient its shading used (xyz; 0 unshaded). The compositing buffer
// holds the one-pass image.
layout(local_size_x = 8, local_size_y = 8) in;
layout(constant_id = SPEC_PROBE) const bool PROBE = false;

#include "frame.glsl"
#include "raycast.glsl"

layout(set = 2, binding = 5, rgba32f) writeonly uniform image2D compositing_buffer;
layout(set = 2, binding = 6, rgba32f) writeonly uniform image2D hit_image;
layout(set = 2, binding = 7, rgba32f) writeonly uniform image2D probe_image;
layout(std430, set = 2, binding = 4) buffer Samples { uint samples_taken[]; };

void main() {
    uvec2 px = gl_GlobalInvocationID.xy;
    if (px.x >= size.x || px.y >= size.y) return;
    uint n;
    float t_opaque;
    vec4 acc = cast_ray(px, n, t_opaque);
    imageStore(compositing_buffer, ivec2(px), acc);
    imageStore(hit_image, ivec2(px), vec4(iso_hit_pos, iso_hit_side));
    if (PROBE) imageStore(probe_image, ivec2(px), vec4(iso_hit_grad, 0.0));
    samples_taken[px.y * size.x + px.x] = n;
    samples_taken[size.x * size.y + px.y * size.x + px.x] = floatBitsToUint(t_opaque);
}
