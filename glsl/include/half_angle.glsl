// Half-angle slicing [Kniss et al. 03] (lecture: "Half-angle slicing";
// src/render/halfangle.rs): the light buffer of optical depths, a
// W x H grid (light_u.w x light_v.w) of texels light_origin.w wide on the
// plane through light_origin spanned by light_u, light_v, perpendicular
// to the light's travel. Texel (i, j) holds the depth accumulated along
// the light's travel up to the current slice, at the centre
// light_origin + (i + 1/2) w u + (j + 1/2) w v.

// Specialization: MULTIPLE, the multiple-scattering approximation's
// indirect light (half_ms); SURFACE, surface shading on a TF range
// (scatter_surface); MESH, the scene's meshes shadow the volume
// (MeshDepth, glsl/light/half_mesh.comp). Off, their code is compiled out.
layout(constant_id = SPEC_MULTIPLE) const bool MULTIPLE = false;
layout(constant_id = SPEC_SURFACE) const bool SURFACE = false;
layout(constant_id = SPEC_MESH) const bool MESH = false;

layout(push_constant) uniform Slice {
    uint k;      // the slice
    uint first;  // 1: the first slice (nothing accumulated yet)
    uint origin; // the dispatch's first pixel or texel: x | y << 16 (its rectangle)
    uint parity; // the indirect light buffer holding the slices before this one (0: A, 1: B)
} slice;

// The pixel or texel of this invocation.
uvec2 slice_item() {
    return gl_GlobalInvocationID.xy + uvec2(slice.origin & 0xffffu, slice.origin >> 16);
}

// Set 2, binding 2 of both half-angle passes.
layout(std430, set = 2, binding = 2) buffer LightBuffer { float light_tau[]; };

// The multiple-scattering approximation's indirect light (rgb, relative
// to the light's intensity), ping-ponged between slices.
layout(std430, set = 2, binding = 7) buffer IndirectA { vec4 indirect_a[]; };
layout(std430, set = 2, binding = 8) buffer IndirectB { vec4 indirect_b[]; };

// Per light texel: the ray parameter (from the texel's centre along the
// light's travel) of the first mesh its ray meets (3.4e38: none).
layout(std430, set = 2, binding = 9) readonly buffer MeshDepth { float mesh_t[]; };

vec3 indirect_texel(uint which, int i) {
    return which == 0u ? indirect_a[i].rgb : indirect_b[i].rgb;
}

// The indirect light of buffer `which` at texel coordinate u (texel
// centres at integers), bilinear, clamped to the buffer's edge.
vec3 indirect_bilinear(uint which, vec2 u) {
    int w = int(light_u.w), h = int(light_v.w);
    u = clamp(u, vec2(0.0), vec2(float(w - 1), float(h - 1)));
    ivec2 i = min(ivec2(u), ivec2(max(w - 2, 0), max(h - 2, 0)));
    vec2 f = u - vec2(i);
    int i1 = min(i.x + 1, w - 1), j1 = min(i.y + 1, h - 1);
    vec3 a = mix(indirect_texel(which, i.y * w + i.x), indirect_texel(which, i.y * w + i1), f.x);
    vec3 b = mix(indirect_texel(which, j1 * w + i.x), indirect_texel(which, j1 * w + i1), f.x);
    return mix(a, b, f.y);
}

// The texel coordinate of world position p.
vec2 light_coord(vec3 p) {
    vec3 d = p - light_origin.xyz;
    return vec2(dot(d, light_u.xyz), dot(d, light_v.xyz)) / light_origin.w - 0.5;
}

// The plane offset of slice k's centre.
float slice_offset(uint k) {
    return half_range.x + (float(k) + 0.5) * half_angle.w;
}

// The light buffer at world position p, bilinear, clamped to its edge.
float light_depth(vec3 p) {
    int w = int(light_u.w), h = int(light_v.w);
    vec3 d = p - light_origin.xyz;
    vec2 u = vec2(dot(d, light_u.xyz), dot(d, light_v.xyz)) / light_origin.w - 0.5;
    u = clamp(u, vec2(0.0), vec2(float(w - 1), float(h - 1)));
    ivec2 i = min(ivec2(u), ivec2(max(w - 2, 0), max(h - 2, 0)));
    vec2 f = u - vec2(i);
    int i1 = min(i.x + 1, w - 1), j1 = min(i.y + 1, h - 1);
    float a = mix(light_tau[i.y * w + i.x], light_tau[i.y * w + i1], f.x);
    float b = mix(light_tau[j1 * w + i.x], light_tau[j1 * w + i1], f.x);
    return mix(a, b, f.y);
}

// The meshes' visibility of the light at world position p: the four
// nearest texels' tests (p before the texel ray's first mesh hit along
// the light's travel) weighted bilinearly, as light_depth weights depths
// (a shadow edge blurred over one texel, as the volume's are).
float mesh_visibility(vec3 p) {
    int w = int(light_u.w), h = int(light_v.w);
    vec3 d = p - light_origin.xyz;
    vec2 u = vec2(dot(d, light_u.xyz), dot(d, light_v.xyz)) / light_origin.w - 0.5;
    float tp = dot(d, -light_pos[0].xyz);
    u = clamp(u, vec2(0.0), vec2(float(w - 1), float(h - 1)));
    ivec2 i = min(ivec2(u), ivec2(max(w - 2, 0), max(h - 2, 0)));
    vec2 f = u - vec2(i);
    int i1 = min(i.x + 1, w - 1), j1 = min(i.y + 1, h - 1);
    float a = mix(tp < mesh_t[i.y * w + i.x] ? 1.0 : 0.0, tp < mesh_t[i.y * w + i1] ? 1.0 : 0.0, f.x);
    float b = mix(tp < mesh_t[j1 * w + i.x] ? 1.0 : 0.0, tp < mesh_t[j1 * w + i1] ? 1.0 : 0.0, f.x);
    return mix(a, b, f.y);
}
