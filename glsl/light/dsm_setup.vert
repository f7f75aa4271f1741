#version 460
// The light's ray setup for the deep shadow map (lecture: "GPU DSM
// Construction": the light's rays start and end at the active bricks'
// faces, as the camera's do; src/render/dsm/): instance i is the active
// bricks' box boxes[2i]..boxes[2i+1] (the camera's proxy boxes), 36
// vertices, projected into map face `face.x` (push constant): an
// orthographic face by its texel axes (texel (i, j) covers [i, i + 1] x
// [j, j + 1]), a cube face through the light (NDC = the face's (s, t),
// clipped a hair in front of the light). The fragment shader takes each
// covered texel's entry and exit.
layout(std430, set = 2, binding = 0) readonly buffer Boxes { vec4 boxes[]; };
layout(std430, set = 2, binding = 1) readonly buffer DsmIndex { uint dsm_index[]; };
#define DSM_WORD(i) dsm_index[i]
#include "dsm.glsl"
layout(push_constant) uniform Face { uvec4 face; } pc;
layout(location = 0) flat out int face_axis;
layout(location = 1) flat out float face_plane;
layout(location = 2) flat out int face_upper;

const int CUBE[36] = int[36](0, 4, 6, 0, 6, 2, 1, 3, 7, 1, 7, 5, 0, 1, 5, 0, 5, 4,
                             2, 6, 7, 2, 7, 3, 0, 2, 3, 0, 3, 1, 4, 5, 7, 4, 7, 6);

void main() {
    int c = CUBE[gl_VertexIndex];
    vec3 lo = boxes[2 * gl_InstanceIndex].xyz;
    vec3 hi = boxes[2 * gl_InstanceIndex + 1].xyz;
    int f = gl_VertexIndex / 6;
    face_axis = f >> 1;
    face_plane = (f & 1) == 1 ? hi[f >> 1] : lo[f >> 1];
    face_upper = f & 1;
    vec3 p = mix(lo, hi, vec3(c & 1, (c >> 1) & 1, (c >> 2) & 1));
    uint fi = pc.face.x;
    vec4 h0 = dsm_h(fi, 0u), h1 = dsm_h(fi, 1u), h2 = dsm_h(fi, 2u), h3 = dsm_h(fi, 3u);
    vec3 d = p - h0.xyz;
    float r = h0.w;
    if (h3.w == 0.0) {
        vec2 e = vec2(dot(d, h1.xyz) / dot(h1.xyz, h1.xyz), dot(d, h2.xyz) / dot(h2.xyz, h2.xyz));
        gl_Position = vec4(e / r * 2.0 - 1.0, 0.5, 1.0);
    } else {
        // Clip space (s m, t m, m - near, m), m the depth along the face's
        // axis: the clipper keeps m >= near (no vertex at infinity).
        float m = dot(d, h3.xyz);
        float near = 1e-6 * max(length(hi - lo), 1e-30);
        gl_Position = vec4(dot(d, h1.xyz), dot(d, h2.xyz), m - near, m);
    }
}
