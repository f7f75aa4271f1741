#version 460
// Ray length image: from the ray start to the farthest back face (the exact
// distance to this face's plane; the depth test keeps the farthest).
#include "frame.glsl"
#include "pixel_ray.glsl"
layout(set = 0, binding = 2, rgba32f) readonly uniform image2D ray_start_image;
layout(location = 0) flat in int face_axis;
layout(location = 1) flat in float face_plane;
layout(location = 0) out float ray_length;
void main() {
    vec3 dir;
    float t_near;
    pixel_ray(gl_FragCoord.xy, dir, t_near);
    float t_exit = plane_distance(dir, face_axis, face_plane);
    vec3 p = eye.xyz + dir * t_exit;
    vec4 s = imageLoad(ray_start_image, ivec2(gl_FragCoord.xy));
    ray_length = max(t_exit - distance(s.xyz, eye.xyz), 0.0);
    gl_FragDepth = depth_of(p);
}
