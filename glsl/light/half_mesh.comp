#version 460
// Half-angle slicing with meshes (glsl/include/half_angle.glsl,
// src/render/halfangle.rs): before the slices, each light-buffer texel's
// ray along the light's travel is traced through the scene's meshes
// (glsl/include/occluders.glsl) from a plane before all of them and the
// volume (push constant `start`: its ray parameter); the first hit's ray
// parameter, relative to the texel's centre on the light buffer's plane,
// goes to MeshDepth (3.4e38: none). A sample beyond it along the light is
// in the mesh's shadow (half_angle.glsl mesh_visibility).
layout(local_size_x = 8, local_size_y = 8) in;

#include "frame.glsl"
#define OCCLUDER_NODES 0
#define OCCLUDER_TRIANGLES 1
#include "occluders.glsl"

layout(push_constant) uniform Trace {
    float start;
} trace;

// Set 2 (halfangle::HALF_MESH_BINDINGS).
layout(std430, set = 2, binding = 9) writeonly buffer MeshDepth { float mesh_t[]; };

void main() {
    uvec2 q = gl_GlobalInvocationID.xy;
    uint w = uint(light_u.w), h = uint(light_v.w);
    if (q.x >= w || q.y >= h) return;
    vec3 wl = -light_pos[0].xyz;  // the light's travel
    vec3 o = light_origin.xyz
        + ((float(q.x) + 0.5) * light_u.xyz + (float(q.y) + 0.5) * light_v.xyz) * light_origin.w;
    float t = occluder_hit(o + wl * trace.start, wl, 0.0, 3.4e38, false);
    mesh_t[q.y * w + q.x] = t < 3.4e38 ? trace.start + t : 3.4e38;
}
