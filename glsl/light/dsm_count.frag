#version 460
// The deep shadow map's per-tile layer count by occlusion queries: texel
// (x, y) of the tile whose place in the build is tile.x passes (one
// sample) when its ray has not ended (the build's state: k >= 0, its
// LightRay in glsl/light/dsm_build.comp), so the tile's query counts its
// texels that need another layer.
layout(std430, set = 2, binding = 0) readonly buffer DsmIndex { uint dsm_index[]; };
layout(std430, set = 2, binding = 1) readonly buffer DsmState { float dsm_state[]; };
layout(push_constant) uniform Tile { uvec4 tile; } pc;

void main() {
    uint t = dsm_index[4];
    uvec2 l = uvec2(gl_FragCoord.xy);
    if (l.x >= t || l.y >= t) discard;
    // 9 floats per texel (STATE_FLOATS).
    uint st = (pc.tile.x * t * t + l.y * t + l.x) * 9u;
    if (dsm_state[st] < 0.0) discard;
}
