#version 460
// variants: GEOMETRY
// Occlusion culling, step 1: the depth buffer of this frame's opaque
// content, from the ray parameter (pixel_ray.glsl) at which each ray reached the
// early-termination alpha (stored after the sample counts; +inf: none) and,
// with GEOMETRY, the opaque meshes' ray parameter.
#include "frame.glsl"
#include "pixel_ray.glsl"
layout(std430, set = 2, binding = 0) readonly buffer Samples { uint samples_taken[]; };
#ifdef GEOMETRY
layout(set = 2, binding = 1, r32f) readonly uniform image2D geometry_t_image;
#endif
void main() {
    uvec2 px = uvec2(gl_FragCoord.xy);
    float t = uintBitsToFloat(samples_taken[size.x * size.y + px.y * size.x + px.x]);
#ifdef GEOMETRY
    t = min(t, imageLoad(geometry_t_image, ivec2(px)).r);
#endif
    if (!(t < 3.0e38)) {
        gl_FragDepth = 0.0;  // the far plane (reversed depth)
        return;
    }
    Ray r = pixel_ray(gl_FragCoord.xy);
    gl_FragDepth = depth_of(r.o + r.dir * t);
}
