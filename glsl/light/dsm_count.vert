#version 460
// The deep shadow map's per-tile layer count by occlusion queries (the
// lecture's "GPU DSM Construction"; src/render/dsm/, the alternative to
// the build's workgroup atomic): one triangle covering the tile's T x T
// viewport.
void main() {
    vec2 p = vec2((gl_VertexIndex << 1) & 2, gl_VertexIndex & 2);
    gl_Position = vec4(p * 2.0 - 1.0, 0.5, 1.0);
}
