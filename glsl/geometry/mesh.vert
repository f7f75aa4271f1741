#version 460
// Opaque meshes (lecture: "Enhancements (2)", render polygonal geometry):
// non-indexed draw of 3 vertices per triangle, positions fetched through
// the index buffer (world space, baked on the CPU).
#include "frame.glsl"
layout(std430, set = 2, binding = 0) readonly buffer Positions { vec4 positions[]; };
layout(std430, set = 2, binding = 2) readonly buffer Indices { uint indices[]; };
// Triangle index (all three vertices agree, so the provoking one is right).
layout(location = 0) flat out uint triangle;
void main() {
    triangle = uint(gl_VertexIndex) / 3u;
    vec3 p = positions[indices[gl_VertexIndex]].xyz;
    gl_Position = view_proj * vec4(p, 1.0);
}
