#version 460
// Mesh fragments: the exact ray parameter of the pixel ray's hit with this
// fragment's triangle plane (not un-projected depth: D32 depth at
// near = distance/1000 is only good to ~1e-2 world units), the normal
// interpolated at that hit with the same barycentrics as the CPU reference,
// and Blinn-Phong with the mesh's material under the scene light.
// Outputs: the geometry colour (alpha 1) and the geometry ray parameter.
#include "frame.glsl"
#include "pixel_ray.glsl"
#include "shading.glsl"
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
    geometry_color = vec4(blinn_phong(materials[2u * m].rgb, 1.0, n, -dir, k), 1.0);
    geometry_t = t;
}
