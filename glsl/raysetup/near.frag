#version 460
// Near-plane fill: the world position on the near plane, so rays start there
// where the camera is inside the volume and front faces are clipped away.
// With clip planes or a crop box the fill is where the ray enters the clip
// region if that is beyond the near plane: cut faces are filled the same
// way, so there are no holes.
#include "frame.glsl"
#include "pixel_ray.glsl"
layout(location = 0) in vec2 ndc;
layout(location = 0) out vec4 ray_start;
void main() {
    vec3 dir;
    float t_near;
    pixel_ray(gl_FragCoord.xy, dir, t_near);
    vec2 c = clip_interval(eye.xyz, dir);
    // w = 0: the ray misses the clip region (the ray caster skips it).
    ray_start = c.x < c.y ? vec4(eye.xyz + dir * max(t_near, c.x), 1.0) : vec4(eye.xyz, 0.0);
}
