#version 460
// variants: POOL_SPLIT
// Deferred isosurface pipeline, stage 2 (lecture: "Pipeline Stages #2",
// "Implicit Curvature via Convolution"): at each hit of the intersection
// image, value derivatives of the tri-cubic B-spline (the direct 64 taps
// from the brick pool: `rtvg bench-cubic` measured it fastest on lavapipe
// and the only construction exact on unorm8 data), the principal
// curvatures and directions of the isosurface. Writes
//   normal_image:    outward unit normal xyz, k1 (per world unit)
//   direction_image: k1 direction xyz, k2
// and zeros where there is no hit or no gradient (a zero normal: the
// shading pass lights it without a direction, as the one-pass caster does).
// The taps of a point inside a brick's payload lie within its 2-voxel
// apron (floor(x) - 1 .. floor(x) + 2), so one brick serves all 64.
layout(local_size_x = 8, local_size_y = 8) in;

#include "frame.glsl"
#include "volume.glsl"
#include "curvature.glsl"

layout(set = 2, binding = 0, rgba32f) readonly uniform image2D hit_image;
layout(set = 2, binding = 1, rgba32f) writeonly uniform image2D normal_image;
layout(set = 2, binding = 2, rgba32f) writeonly uniform image2D direction_image;

Brick tap_brick;
#define CUBIC_TAP(i, j, k) slot_voxel(tap_brick, ivec3(i, j, k))
#include "cubic.glsl"

void main() {
    uvec2 px = gl_GlobalInvocationID.xy;
    if (px.x >= size.x || px.y >= size.y) return;
    vec4 hit = imageLoad(hit_image, ivec2(px));
    vec4 nk = vec4(0.0), dk = vec4(0.0);
    if (hit.w != 0.0) {
        vec3 p = hit.xyz;
        tap_brick = brick_at(p);
        if (tap_brick.entry < ENTRY_CONST) {
            Cubic c = cubic_taps(p * tap_brick.scale + tap_brick.offset);
            // Slot voxels -> units of the smallest spacing (lod.w), where
            // magnitudes stay within f32 for any spacing; curvature back
            // to world units at the end.
            vec3 s = tap_brick.scale * lod.w;
            vec3 g = c.g * s;
            mat3 H = mat3(c.h[0] * s * s.x, c.h[1] * s * s.y, c.h[2] * s * s.z);
            vec3 n, e1;
            float k1, k2;
            if (principal_curvatures(g, H, hit.w, n, k1, k2, e1)) {
                nk = vec4(n, k1 / lod.w);
                dk = vec4(e1, k2 / lod.w);
            }
        }
    }
    imageStore(normal_image, ivec2(px), nk);
    imageStore(direction_image, ivec2(px), dk);
}
