#version 460
// Ray length image: distance from the ray start to the farthest back face.
#include "frame.glsl"
layout(set = 0, binding = 2, rgba32f) readonly uniform image2D ray_start_image;
layout(location = 0) in vec3 world_pos;
layout(location = 0) out float ray_length;
void main() {
    vec4 s = imageLoad(ray_start_image, ivec2(gl_FragCoord.xy));
    ray_length = max(distance(world_pos, eye.xyz) - distance(s.xyz, eye.xyz), 0.0);
}
