#version 460
// Near-plane fill: the world position on the near plane, so rays start there
// where the camera is inside the volume and front faces are clipped away.
#include "frame.glsl"
#include "pixel_ray.glsl"
layout(location = 0) in vec2 ndc;
layout(location = 0) out vec4 ray_start;
void main() {
    vec3 dir;
    float t_near;
    pixel_ray(gl_FragCoord.xy, dir, t_near);
    ray_start = vec4(eye.xyz + dir * t_near, 1.0);
}
