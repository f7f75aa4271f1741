// The deep shadow map (lecture: "GPU Deep Shadow Maps for Volumes", "DSM
// Memory Management"; src/render/dsm/): per light one map plane (a
// directional light) or six cube faces (a point light), each R x R
// texels in tiles of T x T. Each texel holds a piecewise-linear list of
// nodes (depth along its light ray, optical depth tau: V = 1 - e^-tau
// within epsilon at every light sample, src/model/dsm.rs), stored in
// layers of NODES per texel: one node brick per (tile, layer), addressed
// through the index table (the "second index texture"). The includer
// defines DSM_WORD(i) (the index buffer, uint) and, for lookups,
// DSM_NODE(i) (the node pool, float).
//
// Index buffer words (header_words in src/render/dsm/layout.rs):
//   0..3: the first face of light 0..3
//   4: T (texels per tile edge), 5: layers per tile at most,
//   6: where the table starts (words), 7: nodes per layer,
//   8: epsilon (float bits), 9: faces, 10: the first indirect grid's
//   record (a face number, or 0xFFFFFFFF: none), 11: during the build,
//   whether the ray setup is bound (glsl/light/dsm_build.comp), 12, 13:
//   unused, 14: the indirect grids (one per directional light), 15: unused
//   16 + 16 f: face f: (origin.xyz, R), (u.xyz, tiles per edge),
//     (v.xyz, first tile), (w.xyz, kind: 0 orthographic, 1 cube face);
//     indirect grid g takes records 2g and 2g + 1 from word 10's: (origin.xyz,
//     N), (u.xyz, blur radius in texels), (v.xyz, forward fraction),
//     (w.xyz, first slice's depth); then words (where it starts in the
//     node pool (floats), slices, its light)
//   table: per tile, per layer, the node brick's slot or 0xFFFFFFFF.
// Orthographic face: texel (i, j)'s ray starts at origin + (i + 1/2) u +
// (j + 1/2) v and runs along w (unit, the light's travel); depth is
// measured along w from the map plane. Cube face: rays from the light
// (origin) through w + s u + t v, s, t in [-1, 1]; depth is the distance
// from the light.

const uint DSM_NONE = 0xFFFFFFFFu;
const float DSM_END = 3.4e38;

vec4 dsm_h(uint face, uint j) {
    uint b = 16u + 16u * face + 4u * j;
    return uintBitsToFloat(uvec4(DSM_WORD(b), DSM_WORD(b + 1u), DSM_WORD(b + 2u), DSM_WORD(b + 3u)));
}

// Texel (i, j) of `face`: its ray's origin and unit direction.
void dsm_texel_ray(uint face, uvec2 t, out vec3 o, out vec3 dir) {
    vec4 h0 = dsm_h(face, 0u), h1 = dsm_h(face, 1u), h2 = dsm_h(face, 2u), h3 = dsm_h(face, 3u);
    vec2 c = vec2(t) + 0.5;
    if (h3.w == 0.0) {
        o = h0.xyz + c.x * h1.xyz + c.y * h2.xyz;
        dir = h3.xyz;
    } else {
        vec2 st = c / h0.w * 2.0 - 1.0;
        o = h0.xyz;
        dir = normalize(h3.xyz + st.x * h1.xyz + st.y * h2.xyz);
    }
}

// The indirect grids (the multiple-scattering approximation's second,
// low-resolution maps), grid g's record and its word j (0: where it
// starts in the node pool, 1: slices, 2: its light).
uint dsm_grids() { return DSM_WORD(10u) == DSM_NONE ? 0u : DSM_WORD(14u); }
uint dsm_grid_rec(uint g) { return DSM_WORD(10u) + 2u * g; }
uint dsm_grid_word(uint g, uint j) { return DSM_WORD(16u + 16u * (dsm_grid_rec(g) + 1u) + j); }

#ifdef DSM_NODE

vec3 dsm_indirect_texel(uint base, uint n, uint k, ivec2 i) {
    uint at = base + 4u * (k * n * n + uint(i.y) * n + uint(i.x));
    return vec3(DSM_NODE(at), DSM_NODE(at + 1u), DSM_NODE(at + 2u));
}

// Slice k of the indirect grid at texel coordinate u (centres at
// integers), bilinear, clamped to the grid.
vec3 dsm_indirect_slice(uint base, uint n, uint k, vec2 u) {
    vec2 c = clamp(u, vec2(0.0), vec2(float(n) - 1.0));
    ivec2 i = min(ivec2(c), ivec2(int(n) - 2));
    vec2 f = c - vec2(i);
    vec3 a = mix(dsm_indirect_texel(base, n, k, i), dsm_indirect_texel(base, n, k, i + ivec2(1, 0)), f.x);
    vec3 b = mix(dsm_indirect_texel(base, n, k, i + ivec2(0, 1)), dsm_indirect_texel(base, n, k, i + ivec2(1, 1)), f.x);
    return mix(a, b, f.y);
}

// Grid g's indirect light at p (relative to its light's intensity):
// trilinear in the grid, slice k's values at its slab's centre.
vec3 dsm_indirect(uint g, vec3 p) {
    uint rec = dsm_grid_rec(g);
    vec4 h0 = dsm_h(rec, 0u), h1 = dsm_h(rec, 1u), h2 = dsm_h(rec, 2u), h3 = dsm_h(rec, 3u);
    uint n = uint(h0.w), d = dsm_grid_word(g, 1u), base = dsm_grid_word(g, 0u);
    float dl = length(h1.xyz);
    vec3 q = p - h0.xyz;
    vec2 u = vec2(dot(q, h1.xyz), dot(q, h2.xyz)) / (dl * dl) - 0.5;
    float z = clamp((dot(q, h3.xyz) - h3.w) / dl - 0.5, 0.0, float(d - 1u));
    uint k0 = min(uint(z), d - 1u), k1 = min(k0 + 1u, d - 1u);
    return mix(dsm_indirect_slice(base, n, k0, u), dsm_indirect_slice(base, n, k1, u), z - float(k0));
}

// The face of light li that sees p; p's continuous texel coordinate c
// (texel centres at integers) and its depth z. False at a point light's
// own position.
bool dsm_project(int li, vec3 p, out uint face, out vec2 c, out float z) {
    face = DSM_WORD(uint(li));
    vec4 h0 = dsm_h(face, 0u), h3 = dsm_h(face, 3u);
    vec3 d = p - h0.xyz;
    if (h3.w == 0.0) {
        vec3 u = dsm_h(face, 1u).xyz, v = dsm_h(face, 2u).xyz;
        c = vec2(dot(d, u) / dot(u, u), dot(d, v) / dot(v, v)) - 0.5;
        z = dot(d, h3.xyz);
        return true;
    }
    vec3 a = abs(d);
    int axis = a.x >= a.y && a.x >= a.z ? 0 : (a.y >= a.z ? 1 : 2);
    face += uint(2 * axis) + (d[axis] < 0.0 ? 1u : 0u);
    float m = a[axis];
    if (!(m > 0.0)) return false;
    vec3 u = dsm_h(face, 1u).xyz, v = dsm_h(face, 2u).xyz;
    float r = dsm_h(face, 0u).w;
    c = (vec2(dot(d, u), dot(d, v)) / m * 0.5 + 0.5) * r - 0.5;
    z = length(d);
    return true;
}

// What a face's texel lookups share (read once per lookup of four
// texels): the header's tile edge, layers, table start and nodes per
// layer, the face's tiles per edge and first tile.
struct DsmFace {
    uint tile, layers, table, k, per, first;
};

DsmFace dsm_face(uint face) {
    return DsmFace(DSM_WORD(4u), DSM_WORD(5u), DSM_WORD(6u), DSM_WORD(7u),
                   uint(dsm_h(face, 1u).w), uint(dsm_h(face, 2u).w));
}

// Texel t of face f: its node list's optical depth at z (search and lerp:
// layers are skipped by their last node, then the nodes in order).
// `medium`: the medium's depth alone, a mesh's dark node ignored (beyond
// the mesh, the depth at its hit).
float dsm_texel_in(DsmFace f, ivec2 t, float z, bool medium) {
    uint tile = f.tile, layers = f.layers, table = f.table, k = f.k;
    uint id = f.first + (uint(t.y) / tile) * f.per + uint(t.x) / tile;
    uint local = (uint(t.y) % tile) * tile + uint(t.x) % tile;
    float pz = 0.0, pv = 0.0;
    bool first = true;
    for (uint l = 0u; l < layers; l++) {
        uint slot = DSM_WORD(table + id * layers + l);
        if (slot == DSM_NONE) return pv;
        uint base = ((slot * tile * tile) + local) * k * 2u;
        float last = DSM_NODE(base + 2u * (k - 1u));
        if (z > last && last < DSM_END
            && !(medium && DSM_NODE(base + 2u * (k - 1u) + 1u) >= 30.0)) {
            pz = last;
            pv = DSM_NODE(base + 2u * (k - 1u) + 1u);
            first = false;
            continue;
        }
        for (uint j = 0u; j < k; j++) {
            float nz = DSM_NODE(base + 2u * j), nv = DSM_NODE(base + 2u * j + 1u);
            if (medium && nv >= 30.0) return pv;
            if (z <= nz) {
                if (first) return nz < DSM_END ? nv : 0.0;
                return nz > pz && nz < DSM_END ? mix(pv, nv, (z - pz) / (nz - pz)) : pv;
            }
            pz = nz;
            pv = nv;
            first = false;
        }
    }
    return pv;
}

// The four texels around p's projection into light li's map: the face,
// p's continuous texel coordinate c and depth z, the first texel i and
// the bilinear fractions f (clamped to the face). False at a point
// light's own position.
bool dsm_taps(int li, vec3 p, out uint face, out vec2 c, out float z, out ivec2 i, out vec2 f) {
    if (!dsm_project(li, p, face, c, z)) return false;
    float r = dsm_h(face, 0u).w;
    vec2 cc = clamp(c, vec2(0.0), vec2(r - 1.0));
    i = min(ivec2(cc), ivec2(int(r) - 2));
    f = cc - vec2(i);
    return true;
}

// Tap t (0..3: x then y) of the four: its offset and bilinear weight.
ivec2 dsm_tap(int t, vec2 f, out float w) {
    ivec2 o = ivec2(t & 1, t >> 1);
    w = (o.x == 1 ? f.x : 1.0 - f.x) * (o.y == 1 ? f.y : 1.0 - f.y);
    return o;
}

// The medium's transmittance toward light li at p, the meshes ignored
// (their visibility is the caller's: mesh.frag traces the occluder
// hierarchy): e^- the four nearest texels' medium depths weighted
// bilinearly; 1 beyond an orthographic map's edge (the map covers every
// ray that crosses an active brick).
float dsm_medium(int li, vec3 p) {
    uint face;
    vec2 c, f;
    float z;
    ivec2 i;
    if (!dsm_taps(li, p, face, c, z, i, f)) return 1.0;
    float r = dsm_h(face, 0u).w;
    if (dsm_h(face, 3u).w == 0.0
        && (any(lessThan(c, vec2(-0.5))) || any(greaterThan(c, vec2(r - 0.5))))) {
        return 1.0;
    }
    DsmFace fh = dsm_face(face);
    float tau = 0.0;
    for (int t = 0; t < 4; t++) {
        float w;
        ivec2 o = dsm_tap(t, f, w);
        tau += w * dsm_texel_in(fh, i + o, z, true);
    }
    return clamp(exp(-tau), 0.0, 1.0);
}

// The transmittance toward light li at p from the four nearest texels'
// lists at p's depth, weighted bilinearly: the weight of the texels no
// mesh blocks (tau >= 30: the build's dark node; the medium's depth never
// gets there, rays end where T < epsilon / 1000) times e^- their mean
// optical depth. Interpolating tau, not e^-tau, is exact for a planar
// entry face of a constant medium seen obliquely (each texel's depth at
// a point is linear across texels), where interpolating T lets the
// texel that enters the medium last light the surface; the mesh
// visibility apart, as the shadow volume keeps it.
float dsm_transmittance(int li, vec3 p) {
    uint face;
    vec2 c, f;
    float z;
    ivec2 i;
    if (!dsm_taps(li, p, face, c, z, i, f)) return 1.0;
    DsmFace fh = dsm_face(face);
    float vis = 0.0, tau = 0.0;
    for (int t = 0; t < 4; t++) {
        float w;
        ivec2 o = dsm_tap(t, f, w);
        float d = dsm_texel_in(fh, i + o, z, false);
        if (d < 30.0) {
            vis += w;
            tau += w * d;
        }
    }
    return vis > 0.0 ? clamp(vis * exp(-tau / vis), 0.0, 1.0) : 0.0;
}
#endif
