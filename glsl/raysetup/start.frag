#version 460
// variants: RASTER_DEPTH
// Ray start position image, steps 2 and 3 of "Moving Into The Volume (2)":
// FACE 0 (nearest front faces, colour + depth): where the ray crosses this
// face, or the near plane if that is behind it (RASTER_DEPTH: ordered by the
// rasterized depth, which keeps early depth testing; used when no proxy box
// comes near the eye, so no face passes through it, and the camera is near
// enough for rasterized depth to order the faces; otherwise face_depth,
// exact along the ray); FACE 1 (nearest back faces,
// depth only): where it crosses this face. A front face before the clip
// region's entry starts the ray at the entry instead.
#include "frame.glsl"
#include "pixel_ray.glsl"
layout(constant_id = SPEC_FACE) const uint FACE = 0;
layout(location = 0) flat in int face_axis;
layout(location = 1) flat in float face_plane;
layout(location = 0) out vec4 ray_start;
void main() {
    Ray r = pixel_ray(gl_FragCoord.xy);
    float t = plane_distance(r, face_axis, face_plane);
    vec2 c = clip_interval(r.o, r.dir);
    float tf = FACE == 0u ? max(t, r.t_near) : t;
    // Depth orders the faces; the start itself is cut to the clip region.
    ray_start = vec4(r.o + r.dir * max(tf, min(c.x, 1e30)), c.x < c.y ? 1.0 : 0.0);
#ifndef RASTER_DEPTH
    gl_FragDepth = face_depth(r, tf);
#endif
}
