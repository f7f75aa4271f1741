#version 460
// Proxy geometry for ray setup: instance i is the axis-aligned box
// boxes[2i]..boxes[2i+1] (world), 36 vertices, outward faces counter-clockwise.
#include "frame.glsl"
layout(std430, set = 2, binding = 0) readonly buffer Boxes { vec4 boxes[]; };
// The face's plane: axis (0, 1, 2) and coordinate. Faces in CUBE order:
// -x, +x, -y, +y, -z, +z (6 vertices each).
layout(location = 0) flat out int face_axis;
layout(location = 1) flat out float face_plane;

const int CUBE[36] = int[36](0, 4, 6, 0, 6, 2, 1, 3, 7, 1, 7, 5, 0, 1, 5, 0, 5, 4,
                             2, 6, 7, 2, 7, 3, 0, 2, 3, 0, 3, 1, 4, 5, 7, 4, 7, 6);

void main() {
    int c = CUBE[gl_VertexIndex];
    vec3 lo = boxes[2 * gl_InstanceIndex].xyz;
    vec3 hi = boxes[2 * gl_InstanceIndex + 1].xyz;
    int f = gl_VertexIndex / 6;
    face_axis = f >> 1;
    face_plane = (f & 1) == 1 ? hi[f >> 1] : lo[f >> 1];
    gl_Position = view_proj * vec4(mix(lo, hi, vec3(c & 1, (c >> 1) & 1, (c >> 2) & 1)), 1.0);
}
