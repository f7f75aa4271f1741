#version 460
// variants: LIT
// Mesh fragments: the exact ray parameter of the pixel ray's hit with this
// fragment's triangle plane (not un-projected depth: D32 depth at
// near = distance/1000 is only good to ~1e-2 world units), the normal
// interpolated at that hit with the same barycentrics as the CPU reference,
// and Blinn-Phong with the mesh's material under the scene light.
// Outputs: the geometry colour (alpha 1) and the geometry ray parameter.
// LIT (volume illumination through deep shadow maps, src/render/
// geometry.rs): the mesh is lit by the scattering model's lights instead,
// each light's Blinn-Phong diffuse and specular terms times its
// transmittance at the hit offset along the normal toward the viewer:
// the meshes' visibility by the occluder hierarchy (exact, as the
// reference's) times the medium's from the deep shadow map (dsm_medium);
// the [light] ambient term unshadowed. The CPU twin is mesh_lit in
// src/reference/light.rs.
#include "frame.glsl"
#include "pixel_ray.glsl"
#include "shading.glsl"
#ifdef LIT
#include "lights.glsl"
layout(std430, set = 2, binding = 4) readonly buffer DsmIndex { uint dsm_index[]; };
layout(std430, set = 2, binding = 5) readonly buffer DsmNodes { float dsm_nodes[]; };
#define DSM_WORD(i) dsm_index[i]
#define DSM_NODE(i) dsm_nodes[i]
#include "dsm.glsl"
#define OCCLUDER_NODES 6
#define OCCLUDER_TRIANGLES 7
#include "occluders.glsl"

vec3 mesh_lit(vec3 c, vec3 n, vec3 view, vec3 p, vec4 k) {
    vec3 lin = c * (k.x * light_dir.w);
    if (dot(n, view) < 0.0) n = -n;
    vec3 q = p + n * shadow_march.w;
    for (int i = 0; i < int(scatter.x); i++) {
        float e;
        vec3 l = light_toward(i, p, e);
        float ndl = dot(n, l);
        if (!(ndl > 0.0)) continue;
        float el;
        vec3 lq = light_toward(i, q, el);
        float dist = light_pos[i].w == 0.0 ? 3.0e38 : length(light_pos[i].xyz - q);
        if (occluded(q, lq, dist)) continue;
        float t = dsm_medium(i, q);
        vec3 hv = l + view;
        float spec = dot(hv, hv) > 1e-12 ? pow(max(dot(n, normalize(hv)), 0.0), k.w) : 0.0;
        lin += (e * t) * light_rgb[i].rgb * (c * (k.y * ndl) + vec3(k.z * spec));
    }
    return lin;
}
#endif
layout(std430, set = 2, binding = 0) readonly buffer Positions { vec4 positions[]; };
layout(std430, set = 2, binding = 1) readonly buffer Normals { vec4 normals[]; };
layout(std430, set = 2, binding = 2) readonly buffer Indices { uint indices[]; };
// Per material: colour (rgb) and (ambient, diffuse, specular, shininess).
layout(std430, set = 2, binding = 3) readonly buffer Materials { vec4 materials[]; };
layout(location = 0) flat in uint triangle;
layout(location = 0) out vec4 geometry_color;
layout(location = 1) out float geometry_t;
void main() {
    Ray ray = pixel_ray(gl_FragCoord.xy);
    vec3 dir = ray.dir;
    uint i0 = indices[3u * triangle], i1 = indices[3u * triangle + 1u], i2 = indices[3u * triangle + 2u];
    vec4 a = positions[i0];
    // Edges and the vertex-to-origin vector in units of a power of two near
    // the longest edge (exact scaling: barycentrics unchanged, t scaled
    // back), so products of two or three lengths stay within f32 for
    // triangles from 1e-7 to 1e18 world units across.
    vec3 e1 = positions[i1].xyz - a.xyz;
    vec3 e2 = positions[i2].xyz - a.xyz;
    vec3 m3 = max(abs(e1), abs(e2));
    int ex;
    frexp(max(max(m3.x, m3.y), max(m3.z, 1e-37)), ex);
    float unit = ldexp(1.0, ex);
    e1 = e1 / unit;
    e2 = e2 / unit;
    vec3 fn = cross(e1, e2);
    // Ray-plane distance relative to a vertex (no cancellation against the
    // ray origin's absolute coordinates); edge-on fragments fall back to the
    // closest point of the plane along the ray's direction.
    float dn = dot(fn, dir);
    vec3 s = (ray.o - a.xyz) / unit;
    float t = abs(dn) > 1e-30 ? -dot(fn, s) / dn * unit : ray.t_near;
    // Beyond the camera's far plane (view_proj's lies beyond the volume box).
    if (t > ray.t_far) discard;
    // Barycentrics of the hit (Moller-Trumbore, as the reference).
    vec3 q = cross(dir, e2);
    float det = dot(e1, q);
    vec3 r = cross(s, e1);
    float u = det != 0.0 ? dot(s, q) / det : 0.0;
    float v = det != 0.0 ? dot(dir, r) / det : 0.0;
    vec3 n = normals[i0].xyz * (1.0 - u - v) + normals[i1].xyz * u + normals[i2].xyz * v;
    n = dot(n, n) > 1e-12 ? normalize(n) : normalize(fn);
    uint m = uint(a.w);
    vec4 k = materials[2u * m + 1u];
#ifdef LIT
    geometry_color = vec4(mesh_lit(materials[2u * m].rgb, n, -dir, ray.o + dir * t, k), 1.0);
#else
    geometry_color = vec4(blinn_phong(materials[2u * m].rgb, 1.0, n, -dir, k), 1.0);
#endif
    geometry_t = t;
}
