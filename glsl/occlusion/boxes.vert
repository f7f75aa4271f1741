#version 460
// Candidate brick i as a box: boxes[2i]..boxes[2i+1] (world).
#include "frame.glsl"
layout(std430, set = 2, binding = 0) readonly buffer Boxes { vec4 boxes[]; };
const int CUBE[36] = int[36](0, 4, 6, 0, 6, 2, 1, 3, 7, 1, 7, 5, 0, 1, 5, 0, 5, 4,
                             2, 6, 7, 2, 7, 3, 0, 2, 3, 0, 3, 1, 4, 5, 7, 4, 7, 6);
void main() {
    int c = CUBE[gl_VertexIndex];
    vec3 lo = boxes[2 * gl_InstanceIndex].xyz;
    vec3 hi = boxes[2 * gl_InstanceIndex + 1].xyz;
    gl_Position = view_proj * vec4(mix(lo, hi, vec3(c & 1, (c >> 1) & 1, (c >> 2) & 1)), 1.0);
}
