#version 460
// variants: POOL_SPLIT
// Deep-shadow-map construction (lecture: "GPU DSM Construction", "DSM
// Compression"; src/render/dsm/, glsl/include/dsm.glsl): one layer of
// one tile per workgroup (DsmWork: the tile's place in the build, its
// tile id, the layer, the node brick's slot). Each texel casts its ray
// from the light through the volume box and the clip region (a point
// light's rays start at the light), from where it enters the first active
// brick to where it leaves the last (the ray setup, dsm_setup.*), n = ceil(L / h) equal segments
// sampled at their midpoints as the shadow volume does (empty blocks of
// the active bricks crossed in one step), and compresses V = 1 -
// exp(-tau) on the fly (src/model/dsm.rs is the CPU twin), storing the
// optical depth tau at the nodes: a node when a sample leaves the cone of
// slopes that keep every sample since the last node within its band (the
// depths whose transmittance lies within epsilon of the sample's), placed
// on the cone's edge away from that sample. When the layer's NODES are full the ray pauses
// (DsmState holds where it is) and the tile asks for another layer:
// DsmNeed[workgroup] counts its texels that need one (a workgroup atomic
// counter read back by the CPU, which allocates the next layer's bricks
// only for those tiles). Hybrid frames add each isosurface crossed
// (crossings_depth). With MESH a ray ends at its first mesh hit:
// after the medium's last node there, a node of tau = 60 at the same
// depth (the lookup reads tau >= 30 as blocked by a mesh). The ray stops where T < epsilon / 1000.
layout(local_size_x = 64) in;

#include "frame.glsl"
#include "volume.glsl"
#include "pixel_ray.glsl"
#include "lights.glsl"

#include "extinction.glsl"

layout(constant_id = SPEC_MESH) const bool MESH = false;
#define OCCLUDER_NODES 6
#define OCCLUDER_TRIANGLES 7
#include "occluders.glsl"

// Set 2 of this pass (dsm::DSM_BUILD_BINDINGS; binding 0: extinction.glsl,
// 6 and 7: occluders.glsl).
layout(std430, set = 2, binding = 1) readonly buffer DsmIndex { uint dsm_index[]; };
layout(std430, set = 2, binding = 2) buffer DsmNodes { float dsm_nodes[]; };
layout(std430, set = 2, binding = 3) buffer DsmState { float dsm_state[]; };
layout(std430, set = 2, binding = 4) readonly buffer DsmWork { uint dsm_work[]; };
layout(std430, set = 2, binding = 5) writeonly buffer DsmNeed { uint dsm_need[]; };
// The light's ray setup (glsl/light/dsm_setup.*; bound when header word
// 11 is 1): per face R x R entries, R x R first exits, R x R last exits
// (float bits; an entry of 0xFFFFFFFF: none, a last exit of 0: no active
// brick on the ray).
layout(std430, set = 2, binding = 8) readonly buffer DsmSetup { uint dsm_setup[]; };

#define DSM_WORD(i) dsm_index[i]
#include "dsm.glsl"

shared uint need_count;

// The texel's state between layers (9 floats, STATE_FLOATS in
// src/render/dsm/).
struct LightRay {
    float k;    // samples taken (< 0: the ray has ended)
    float tau;  // optical depth at the last sample
    float z0;   // the last node
    float v0;
    float lo;   // the cone of slopes from the last node
    float hi;
    float zp;   // the last sample
    float vp;
    float raw;  // the last sample's value (hybrid frames' crossings)
};

void save(uint s, LightRay r) {
    dsm_state[s] = r.k;
    dsm_state[s + 1u] = r.tau;
    dsm_state[s + 2u] = r.z0;
    dsm_state[s + 3u] = r.v0;
    dsm_state[s + 4u] = r.lo;
    dsm_state[s + 5u] = r.hi;
    dsm_state[s + 6u] = r.zp;
    dsm_state[s + 7u] = r.vp;
    dsm_state[s + 8u] = r.raw;
}

LightRay load(uint s) {
    return LightRay(dsm_state[s], dsm_state[s + 1u], dsm_state[s + 2u], dsm_state[s + 3u],
               dsm_state[s + 4u], dsm_state[s + 5u], dsm_state[s + 6u], dsm_state[s + 7u],
               dsm_state[s + 8u]);
}

// Hybrid frames (iso.z surfaces): the optical depth of the surfaces
// crossed between values a and b, -ln(1 - opacity) each (at most 60: an
// opaque surface), as the eye's rays composite a crossing.
float crossings_depth(float a, float b) {
    float d = 0.0;
    for (int j = 0; j < int(iso.z); j++) {
        float iv = hybrid_values[j];
        if ((a >= iv) != (b >= iv)) d += min(-log(max(1.0 - hybrid_opacity[j], 1e-26)), 60.0);
    }
    return d;
}

// Writes the node; returns the next node's place.
uint emit(uint out_base, uint j, float z, float v) {
    dsm_nodes[out_base + 2u * j] = z;
    dsm_nodes[out_base + 2u * j + 1u] = v;
    return j + 1u;
}

// The end marker in the layer's places from j on.
void pad(uint out_base, uint j, uint k, float v) {
    for (; j < k; j++) emit(out_base, j, DSM_END, v);
}

// Builds one layer of texel t; true if the ray needs another layer.
bool build_texel(uint face, uvec2 t, uint st, uint layer, uint out_base) {
    uint k = DSM_WORD(7u);
    float eps = uintBitsToFloat(DSM_WORD(8u));
    bool ortho = dsm_h(face, 3u).w == 0.0;
    vec3 o, l;
    dsm_texel_ray(face, t, o, l);
    // The ray's interval in the box and the clip region.
    vec3 inv = 1.0 / l;
    vec3 ta = (box_min.xyz - o) * inv;
    vec3 tb = (box_max.xyz - o) * inv;
    vec3 t0 = mix(min(ta, tb), vec3(-3.4e38), equal(l, vec3(0.0)));
    vec3 t1 = mix(max(ta, tb), vec3(3.4e38), equal(l, vec3(0.0)));
    vec2 c = clip_interval(o, l);
    float a = max(max(max(t0.x, max(t0.y, t0.z)), c.x), 0.0);
    float b = min(min(t1.x, min(t1.y, t1.z)), c.y);
    if (DSM_WORD(11u) != 0u) {
        // From the first active brick's face the ray enters to the last
        // it leaves (a cube face's ray from inside a box: from the light).
        uint r = uint(dsm_h(face, 0u).w);
        uint at = face * r * r * 3u + t.y * r + t.x;
        uint en = dsm_setup[at], first = dsm_setup[at + r * r], ex = dsm_setup[at + 2u * r * r];
        if (ex == 0u) {
            b = a;
        } else {
            // A first exit at or before the first entry (a brick the ray
            // leaves where the next begins, or no entry): the ray starts
            // inside an active brick, at the light.
            if (en < first) a = max(a, uintBitsToFloat(en));
            b = min(b, uintBitsToFloat(ex));
        }
    }
    // Where a mesh stops the light (from the light's side: an
    // orthographic ray's whole line before the volume).
    float hit = 3.4e38;
    if (MESH) hit = occluder_hit(o, l, ortho ? -3.0e38 : 0.0, max(b, a), false);
    LightRay r;
    uint j = 0u;
    if (layer == 0u) {
        if (!(b > a)) {
            pad(out_base, 0u, k, 0.0);
            save(st, LightRay(-1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0));
            return false;
        }
        if (hit <= a) {
            j = emit(out_base, 0u, a, 60.0);
            pad(out_base, j, k, 60.0);
            save(st, LightRay(-1.0, 0.0, a, 60.0, 0.0, 0.0, a, 60.0, 0.0));
            return false;
        }
        r = LightRay(0.0, 0.0, a, 0.0, -3.4e38, 3.4e38, a, 0.0,
                     iso.z > 0.0 ? sample_volume(o + l * a) : 0.0);
        j = emit(out_base, 0u, a, 0.0);
    } else {
        r = load(st);
        if (r.k < 0.0) {
            pad(out_base, 0u, k, r.v0);
            return false;
        }
    }
    float n = ceil((b - a) / shadow_march.x);
    float seg = (b - a) / n;
    float cutoff = eps * 1e-3;
    uint guard = uint(min(n, shadow_march.y)) + uint(cells.x + cells.y + cells.z) + 2u * k + 4u;
    for (uint it = 0u; it < guard; it++) {
        if (j == k) {
            save(st, r);
            return true;
        }
        if (r.k >= n) {
            // The last node at the last sample (on the cone's middle, or
            // its bounded edge).
            if (r.zp > r.z0) {
                float s = abs(r.hi) >= 1e30 ? r.lo : 0.5 * (r.lo + r.hi);
                r.v0 = r.v0 + s * (r.zp - r.z0);
                r.z0 = r.zp;
                j = emit(out_base, j, r.z0, r.v0);
                continue;
            }
            // A mesh ended the ray: a node at the same depth, dark (the
            // lookup takes depths beyond it as blocked).
            if (MESH && r.zp >= hit && r.v0 < 59.0) {
                r.v0 = 60.0;
                j = emit(out_base, j, r.z0, r.v0);
                continue;
            }
            pad(out_base, j, k, r.v0);
            r.k = -1.0;
            save(st, r);
            return false;
        }
        // The next sample.
        float z, v;
        float tm = a + (r.k + 0.5) * seg;
        vec3 q = o + l * tm;
        vec3 lo, hi;
        float range;
        if (!cell_at(q, lo, hi, range)) {
            // An empty block: V stays; the compressor needs only the run's
            // last sample (a segment inside the band at both ends of a
            // constant run is inside it all along).
            float te = tm + exit_distance(q, l, lo, hi);
            r.k = min(max(ceil((te - a) / seg - 0.5), r.k + 1.0), n);
            v = r.vp;
        } else {
            float sv = sample_volume(q);
            r.tau += extinction_at(sv) * seg;
            if (iso.z > 0.0) {
                // Hybrid: the surfaces crossed since the last sample (the
                // empty blocks between hold none: their ranges exclude
                // the surfaces' values).
                r.tau += crossings_depth(r.raw, sv);
                r.raw = sv;
            }
            r.k += 1.0;
            v = r.tau;
        }
        z = a + r.k * seg;
        // The ray ends (r.k = n) where the light is gone, or at a mesh.
        if (exp(-r.tau) < cutoff) r.k = n;
        if (z >= hit) {
            // The medium's depth up to the mesh; the dark node follows.
            z = hit;
            r.k = n;
        }
        if (!(z > r.zp)) continue;
        // The sample's band of optical depths whose transmittance lies
        // within epsilon of its own (src/model/dsm.rs depth_band), and the
        // cone (Compressor::push_band).
        float tr = exp(-v);
        float blo = -log(tr + eps);
        float bhi = tr > eps ? -log(tr - eps) : 3.4e38;
        float dz = z - r.z0;
        float slo = (blo - r.v0) / dz, shi = (bhi - r.v0) / dz;
        float clo = max(r.lo, slo);
        float chi = min(r.hi, shi);
        if (clo <= chi) {
            r.lo = clo;
            r.hi = chi;
        } else {
            // A node at the last sample, on the cone's edge away from the
            // sample that left it (an unbounded edge: the other one).
            float s = slo > r.hi ? r.lo : r.hi;
            if (abs(s) >= 1e30) s = slo > r.hi ? r.hi : r.lo;
            float nv = r.v0 + s * (r.zp - r.z0);
            j = emit(out_base, j, r.zp, nv);
            r.z0 = r.zp;
            r.v0 = nv;
            dz = z - r.z0;
            r.lo = (blo - r.v0) / dz;
            r.hi = (bhi - r.v0) / dz;
        }
        r.zp = z;
        r.vp = v;
    }
    // Out of iterations (cannot happen within the guard's count): end the
    // ray where it is.
    pad(out_base, j, k, r.v0);
    r.k = -1.0;
    save(st, r);
    return false;
}

void main() {
    uint w = gl_WorkGroupID.x;
    uint pos = dsm_work[4u * w], id = dsm_work[4u * w + 1u];
    uint layer = dsm_work[4u * w + 2u], slot = dsm_work[4u * w + 3u];
    if (gl_LocalInvocationIndex == 0u) need_count = 0u;
    barrier();
    uint tile = DSM_WORD(4u), k = DSM_WORD(7u), faces = DSM_WORD(9u);
    // The tile's face.
    uint face = 0u;
    for (uint f = 1u; f < faces; f++) {
        if (uint(dsm_h(f, 2u).w) <= id) face = f;
    }
    uint first = uint(dsm_h(face, 2u).w), per = uint(dsm_h(face, 1u).w);
    uvec2 tc = uvec2((id - first) % per, (id - first) / per) * tile;
    uint count = 0u;
    for (uint local = gl_LocalInvocationIndex; local < tile * tile; local += 64u) {
        uvec2 t = tc + uvec2(local % tile, local / tile);
        uint st = ((pos * tile * tile) + local) * 9u;
        uint out_base = ((slot * tile * tile) + local) * k * 2u;
        if (build_texel(face, t, st, layer, out_base)) count++;
    }
    if (count > 0u) atomicAdd(need_count, count);
    barrier();
    if (gl_LocalInvocationIndex == 0u) dsm_need[w] = need_count;
}
