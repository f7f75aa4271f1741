#version 460
// variants: POOL_SPLIT
// The shadow volume (lecture: "Volumetric Shadows"; src/render/light.rs):
// for each active brick (its slot's entry in ShadowBricks) and each point
// of its lattice (shadow.y^3 points shadow.x voxels apart from the brick's
// world min corner, faces included), the optical depth toward light
// gl_GlobalInvocationID.z, marched through the volume: the ray toward the
// light cut to the volume box, the clip region (clip.glsl) and a point
// light's position, n = ceil(L / h) equal segments sampled at their
// midpoints (the CPU reference's rule, src/reference/mod.rs), the
// extinction from the TF's opacity (tf::extinction, a table over the TF
// domain), empty skipping cells crossed in one step. With MESH the
// scene's meshes occlude the light (glsl/include/occluders.glsl): each
// point's visibility, 1 or 0, follows the depths (light, slot, point
// again), interpolated apart from them. Written once per light, TF or
// mesh change; camera moves reuse it.
layout(local_size_x = 64) in;

#include "frame.glsl"
#include "volume.glsl"
#include "pixel_ray.glsl"
#include "lights.glsl"

#include "extinction.glsl"

layout(constant_id = SPEC_MESH) const bool MESH = false;
#define OCCLUDER_NODES 3
#define OCCLUDER_TRIANGLES 4
#include "occluders.glsl"

// Set 2 of this pass (light::SHADOW_BINDINGS; binding 0: extinction.glsl,
// 3 and 4: occluders.glsl).
layout(std430, set = 2, binding = 1) readonly buffer ShadowBricks { uint shadow_bricks[]; };
layout(std430, set = 2, binding = 2) writeonly buffer ShadowOut { float shadow_out[]; };

// Optical depth from p toward the light (unit l, distance `dist`).
float optical_depth(vec3 p, vec3 l, float dist) {
    vec3 inv = 1.0 / l;
    vec3 ta = (box_min.xyz - p) * inv;
    vec3 tb = (box_max.xyz - p) * inv;
    vec3 t0 = mix(min(ta, tb), vec3(-3.4e38), equal(l, vec3(0.0)));
    vec3 t1 = mix(max(ta, tb), vec3(3.4e38), equal(l, vec3(0.0)));
    vec2 c = clip_interval(p, l);
    float a = max(max(max(t0.x, max(t0.y, t0.z)), c.x), 0.0);
    float b = min(min(min(t1.x, min(t1.y, t1.z)), c.y), dist);
    if (!(b > a)) return 0.0;
    float n = ceil((b - a) / shadow_march.x);
    float seg = (b - a) / n;
    float tau = 0.0;
    float k = 0.0;
    // At most one iteration per segment and one per skipped block.
    uint guard = uint(min(n, shadow_march.y)) + uint(cells.x + cells.y + cells.z) + 2u;
    for (uint it = 0u; it < guard && k < n; it++) {
        float t = a + (k + 0.5) * seg;
        vec3 q = p + l * t;
        vec3 lo, hi;
        float range;
        if (!cell_at(q, lo, hi, range)) {
            // The empty block: the first midpoint beyond its exit.
            float te = t + exit_distance(q, l, lo, hi);
            k = max(ceil((te - a) / seg - 0.5), k + 1.0);
            continue;
        }
        tau += extinction_at(sample_volume(q)) * seg;
        if (tau > 60.0) return tau;
        k += 1.0;
    }
    return tau;
}

void main() {
    uint e = uint(shadow.y);
    uint points = uint(shadow.z);
    uint pt = gl_GlobalInvocationID.x;
    uint slot = gl_GlobalInvocationID.y;
    int li = int(gl_GlobalInvocationID.z);
    if (pt >= points) return;
    uint brick = shadow_bricks[slot];
    ivec3 b = ivec3(brick % uint(bricks.x), (brick / uint(bricks.x)) % uint(bricks.y),
                    brick / uint(bricks.x * bricks.y));
    uvec3 i = uvec3(pt % e, (pt / e) % e, pt / (e * e));
    // The lattice point from its global lattice index (bit-identical where
    // neighbouring bricks share it).
    vec3 g = vec3(b * (bricks.w / int(shadow.x))) + vec3(i);
    vec3 p = box_min.xyz + g * (shadow.x * spacing.xyz);
    float le;
    vec3 l = light_toward(li, p, le);
    float dist = light_pos[li].w == 0.0 ? 3.4e38 : length(light_pos[li].xyz - p);
    uint at = (uint(li) * uint(shadow.w) + slot) * points + pt;
    shadow_out[at] = optical_depth(p, l, dist);
    if (MESH) {
        uint visibility = uint(scatter.x) * uint(shadow.w) * points;
        shadow_out[visibility + at] = occluded(p, l, dist) ? 0.0 : 1.0;
    }
}
