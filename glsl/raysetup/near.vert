#version 460
// The whole near clipping plane as one triangle at Vulkan NDC depth 0
// (lecture: "Moving Into The Volume (2)", step 1).
layout(location = 0) out vec2 ndc;
void main() {
    vec2 p = vec2(float((gl_VertexIndex << 1) & 2), float(gl_VertexIndex & 2)) * 2.0 - 1.0;
    ndc = p;
    gl_Position = vec4(p, 0.0, 1.0);
}
