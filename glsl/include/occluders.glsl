// Opaque meshes as occluders of the light (volume illumination: meshes
// cast shadows into the volume). The scene's bounding-volume hierarchy
// (src/geometry/bvh.rs Bvh::flatten): per node (lo, first) and (hi,
// count), first and count as u32 bits (inner nodes: count 0, children
// first and first + 1); per triangle, in leaf order, its three vertices.
// A buffer of fewer than two vec4s holds no mesh. Set 2; the including
// shader defines OCCLUDER_NODES and OCCLUDER_TRIANGLES (bindings).

layout(std430, set = 2, binding = OCCLUDER_NODES) readonly buffer OccluderNodes { vec4 occ_nodes[]; };
layout(std430, set = 2, binding = OCCLUDER_TRIANGLES) readonly buffer OccluderTriangles { vec4 occ_tris[]; };

// The traversal's stack: a median-split tree over at most 2^26 triangles
// is at most 26 levels deep (the renderer checks the depth).
const int OCCLUDER_STACK = 40;

// The nearest t in [t0, t1] where the ray o + t d (d need not be unit)
// meets a triangle, or 3.4e38 where none does; `any`: stop at the first
// hit found. Moller-Trumbore in f32 with barycentric bounds widened by
// 1e-6 (rays along an edge shared by two triangles hit one of them: no
// light leaks through a closed mesh's seams), boxes padded by the
// flattening.
float occluder_hit(vec3 o, vec3 d, float t0, float t1, bool any) {
    if (occ_nodes.length() < 2) return 3.4e38;
    // Zero direction components: a huge finite reciprocal (0 * inf is
    // NaN; a box the ray runs parallel to gives entry and exit of the
    // same sign, both huge, unless the origin lies within its slab).
    vec3 inv = mix(1.0 / d, vec3(1e30), equal(d, vec3(0.0)));
    float best = 3.4e38;
    float far = t1;
    uint stack[OCCLUDER_STACK];
    int sp = 0;
    stack[sp++] = 0u;
    while (sp > 0) {
        uint ni = stack[--sp];
        vec4 a = occ_nodes[2u * ni];
        vec4 b = occ_nodes[2u * ni + 1u];
        vec3 ta = (a.xyz - o) * inv;
        vec3 tb = (b.xyz - o) * inv;
        vec3 tn = min(ta, tb), tf = max(ta, tb);
        float enter = max(max(tn.x, tn.y), max(tn.z, t0));
        float exit = min(min(tf.x, tf.y), min(tf.z, far));
        if (enter > exit) continue;
        uint first = floatBitsToUint(a.w);
        uint count = floatBitsToUint(b.w);
        if (count == 0u) {
            if (sp + 2 <= OCCLUDER_STACK) {
                stack[sp++] = first;
                stack[sp++] = first + 1u;
            }
            continue;
        }
        for (uint k = first; k < first + count; k++) {
            vec3 p0 = occ_tris[3u * k].xyz;
            vec3 e1 = occ_tris[3u * k + 1u].xyz - p0;
            vec3 e2 = occ_tris[3u * k + 2u].xyz - p0;
            vec3 q = cross(d, e2);
            float det = dot(e1, q);
            if (det == 0.0) continue;
            float r = 1.0 / det;
            vec3 s = o - p0;
            float u = dot(s, q) * r;
            if (u < -1e-6 || u > 1.000001) continue;
            vec3 c = cross(s, e1);
            float v = dot(d, c) * r;
            if (v < -1e-6 || u + v > 1.000001) continue;
            float t = dot(e2, c) * r;
            if (t >= t0 && t <= far) {
                best = t;
                far = t;
                if (any) return best;
            }
        }
    }
    return best;
}

// Whether a mesh lies on the segment from o along unit l up to `dist`.
bool occluded(vec3 o, vec3 l, float dist) {
    return occluder_hit(o, l, 0.0, dist, true) < 3.4e38;
}
