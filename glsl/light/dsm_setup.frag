#version 460
// The light's ray setup (glsl/light/dsm_setup.vert): the covered texel's
// ray meets this face's plane at depth t (exact, along the texel's ray as
// the build casts it); a face the ray enters through lowers the texel's
// entry, one it leaves through lowers its first exit and raises its last
// (atomics on the depths' bits: non-negative floats order as their
// bits). Set 2 binding 2: per face, R x R entries, R x R first exits,
// R x R last exits (the build reads them; a first exit before the entry
// means the ray starts inside an active brick).
layout(std430, set = 2, binding = 1) readonly buffer DsmIndex { uint dsm_index[]; };
layout(std430, set = 2, binding = 2) buffer DsmSetup { uint dsm_setup[]; };
#define DSM_WORD(i) dsm_index[i]
#include "dsm.glsl"
layout(push_constant) uniform Face { uvec4 face; } pc;
layout(location = 0) flat in int face_axis;
layout(location = 1) flat in float face_plane;
layout(location = 2) flat in int face_upper;

void main() {
    uint fi = pc.face.x;
    uint r = uint(dsm_h(fi, 0u).w);
    uvec2 t = uvec2(gl_FragCoord.xy);
    if (t.x >= r || t.y >= r) return;
    vec3 o, dir;
    dsm_texel_ray(fi, t, o, dir);
    float dn = dir[face_axis];
    if (dn == 0.0) return;
    float d = max((face_plane - o[face_axis]) / dn, 0.0);
    uint at = fi * r * r * 3u + t.y * r + t.x;
    // A ray enters through the face whose outward normal opposes it.
    bool enters = face_upper == 1 ? dn < 0.0 : dn > 0.0;
    if (enters) {
        atomicMin(dsm_setup[at], floatBitsToUint(d));
    } else {
        atomicMin(dsm_setup[at + r * r], floatBitsToUint(d));
        atomicMax(dsm_setup[at + 2u * r * r], floatBitsToUint(d));
    }
}
