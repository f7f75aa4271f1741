#version 460
// The phase functions of glsl/include/phase.glsl at a list of (kind,
// parameters, cos theta) entries, for the test against the CPU twin
// (src/bench/phase.rs, tests/phase.rs).
layout(local_size_x = 64) in;

#include "phase.glsl"

// Mirrored by `PhaseEvalParams` in src/bench/phase.rs (a test compares them).
layout(std140, set = 0, binding = 0) uniform PhaseParams {
    uvec4 count;  // x: entries
};
// Per entry: (cos theta, kind, 0, 0), (g or g1, g2, w, 0).
layout(std430, set = 2, binding = 0) readonly buffer Entries { vec4 entries[]; };
// Per entry: the density in x.
layout(std430, set = 2, binding = 1) writeonly buffer Out { vec4 out_values[]; };

void main() {
    uint i = gl_GlobalInvocationID.x;
    if (i >= count.x) return;
    vec4 a = entries[2u * i];
    vec4 b = entries[2u * i + 1u];
    out_values[i] = vec4(phase_eval(uint(a.y), b.xyz, a.x), 0.0, 0.0, 0.0);
}
