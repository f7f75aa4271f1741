#version 460
// variants: GEOMETRY RASTER_DEPTH GEOMETRY+RASTER_DEPTH
// Ray length image: from the ray start to the farthest back face (the exact
// distance to this face's plane; the depth test keeps the farthest), cut at
// the clip region's exit and, with GEOMETRY, at the opaque geometry's ray
// parameter (lecture: "modified ray length image").
#include "frame.glsl"
#include "pixel_ray.glsl"
layout(set = 2, binding = 1, rgba32f) readonly uniform image2D ray_start_image;
#ifdef GEOMETRY
// Parameter (pixel_ray.glsl) of the nearest mesh surface along the pixel ray (3e38: none).
layout(set = 2, binding = 2, r32f) readonly uniform image2D geometry_t_image;
#endif
layout(location = 0) flat in int face_axis;
layout(location = 1) flat in float face_plane;
layout(location = 0) out float ray_length;
void main() {
    Ray r = pixel_ray(gl_FragCoord.xy);
    float t_exit = plane_distance(r, face_axis, face_plane);
    vec4 s = imageLoad(ray_start_image, ivec2(gl_FragCoord.xy));
    float t_end = min(t_exit, clip_interval(r.o, r.dir).y);
#ifdef GEOMETRY
    t_end = min(t_end, imageLoad(geometry_t_image, ivec2(gl_FragCoord.xy)).r);
#endif
    // The start's parameter (the clear value, the eye, gives -t_o).
    ray_length = max(t_end - dot(s.xyz - r.o, r.dir), 0.0);
#ifndef RASTER_DEPTH
    // Exact order: faces through or near the eye (camera inside), and the
    // faces of a far camera, closer along the ray than rasterized depth
    // resolves (raysetup.rs exact_order).
    gl_FragDepth = face_depth(r, t_exit);
#endif
}
