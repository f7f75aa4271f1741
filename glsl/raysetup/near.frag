#version 460
// Near-plane fill: the world position on the near plane, so rays start there
// where the camera is inside the volume and front faces are clipped away.
#include "frame.glsl"
layout(location = 0) in vec2 ndc;
layout(location = 0) out vec4 ray_start;
void main() {
    vec4 w = inv_view_proj * vec4(ndc, 0.0, 1.0);
    ray_start = vec4(w.xyz / w.w, 1.0);
}
