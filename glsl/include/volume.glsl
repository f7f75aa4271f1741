// Volume access through the brick pool and the index texture (lecture:
// "Single-Pass Octree Ray-Casting"). The pool is one storage buffer of
// fixed-size slots, each a brick of S^3 voxels (payload B^3 + apron A on
// every side) packed in 32-bit words (u8: 4 per word, u16/i16: 2, f32: 1).
// The index holds one entry per virtual brick of the finest level: the pool
// slot and pyramid level representing it, or EMPTY (skip), or CONST.
// Filtering is trilinear by hand in f32, for exact weights: lavapipe's
// sampler filters unorm8 textures with 8-bit weights. Measured with
// `rtvg bench-storage` (bonsai, 512x512, step 0.5, plain ray caster,
// alternating): sampled 3D image 958-992 ms vs storage buffer 1015-1072 ms
// per frame, 3-7% faster, but the two images differ by up to 0.030 in linear
// RGBA, ten times rtvg's whole error at that step (RMSE 0.0034): accuracy
// wins here. (The project's lavapipe notes had measured the buffer faster,
// 423 vs 451 ms, on another volume.) On real GPUs, whose samplers are fast,
// run `rtvg bench-storage` to see the trade.
// Conventions: cell-centred voxels, clamp to the edge voxels (the aprons
// outside the volume repeat the edge voxels).

layout(constant_id = 0) const uint DTYPE = 0; // 0 u8, 1 u16, 2 i16, 3 f32

layout(std430, set = 1, binding = 0) readonly buffer BrickPool { uint brick_pool[]; };
layout(std430, set = 1, binding = 1) readonly buffer IndexTexture { uint index_texture[]; };
layout(std430, set = 1, binding = 2) readonly buffer IndexValues { float index_values[]; };
// Empty-space skipping at a finer grain than the bricks: per cell 0 where a
// sample inside can be non-transparent under the current TF, else the
// chessboard distance d (in cells) to the nearest such cell, so the
// (2d - 1)^3 block of cells around it is empty (space leaping).
layout(std430, set = 1, binding = 3) readonly buffer SkipCells { uint skip_cells[]; };

// Precomputed gradients (GRAD_POOL): per slot voxel the central difference
// in stored units per level voxel, i16 x, y, z, pad (2 words), scaled by the
// slot's gradient_scales entry / 32767. A #define, not a specialization
// constant: without it the buffers do not exist (no binding, no dummy).
#ifdef GRAD_POOL
layout(std430, set = 1, binding = 4) readonly buffer GradientPool { uint gradient_pool[]; };
layout(std430, set = 1, binding = 5) readonly buffer GradientScales { float gradient_scales[]; };
#endif

// The skipping cell holding world position p: whether it is occupied, and
// its world box, or for an empty cell the world box of the empty block
// around it.
bool cell_at(vec3 p, out vec3 lo, out vec3 hi) {
    vec3 x0 = (p - box_min.xyz) / spacing.xyz;
    ivec3 c = clamp(ivec3(floor(x0 / float(cells.w))), ivec3(0), cells.xyz - 1);
    uint d = skip_cells[uint(c.x) + uint(cells.x) * (uint(c.y) + uint(cells.y) * uint(c.z))];
    int r = max(int(d) - 1, 0);
    lo = box_min.xyz + vec3((c - r) * cells.w) * spacing.xyz;
    hi = min(box_min.xyz + vec3((c + 1 + r) * cells.w) * spacing.xyz, box_max.xyz);
    return d == 0u;
}

const uint ENTRY_EMPTY = 0xFFFFFFFFu;
const uint ENTRY_CONST = 0x80000000u;

float pool_voxel(uint g) {
    if (DTYPE == 0u) {
        return float((brick_pool[g >> 2] >> ((g & 3u) * 8u)) & 0xffu);
    } else if (DTYPE == 1u) {
        return float((brick_pool[g >> 1] >> ((g & 1u) * 16u)) & 0xffffu);
    } else if (DTYPE == 2u) {
        return float(bitfieldExtract(int(brick_pool[g >> 1]), int((g & 1u) * 16u), 16));
    }
    return uintBitsToFloat(brick_pool[g]);
}

// A ray's current brick: how to turn a world position into slot coordinates.
struct Brick {
    uint index;     // finest-level virtual brick
    uint entry;     // index entry
    uint base;      // first voxel of the slot in the pool
    vec3 scale;     // slot voxels per world unit
    vec3 offset;    // slot coordinate of world position 0
    float value;    // CONST bricks: the value
    float step;     // slot voxels per level-0 voxel (2^-level)
    vec3 lo, hi;    // world box of the virtual brick
};

// The virtual brick holding world position p (clamped to the grid).
Brick brick_at(vec3 p) {
    vec3 x0 = (p - box_min.xyz) / spacing.xyz;  // level-0 voxel units from the box corner
    ivec3 b = clamp(ivec3(floor(x0 / float(bricks.w))), ivec3(0), bricks.xyz - 1);
    uint i = uint(b.x) + uint(bricks.x) * (uint(b.y) + uint(bricks.y) * uint(b.z));
    Brick k;
    k.index = i;
    k.entry = index_texture[i];
    k.value = index_values[i];
    k.lo = box_min.xyz + vec3(b * bricks.w) * spacing.xyz;
    k.hi = min(box_min.xyz + vec3((b + 1) * bricks.w) * spacing.xyz, box_max.xyz);
    uint level = (k.entry >> 24) & 0x3fu;
    float s = 1.0 / float(1u << level);
    ivec3 c = b >> int(level);
    k.base = (k.entry & 0xFFFFFFu) * uint(slots.z);
    k.step = s;
    // Level-l voxel coordinate: x_l = (x_0 + 1/2) / 2^l - 1/2 with x_0 the
    // cell-centred level-0 coordinate (x0 - 1/2); slot = x_l - c B + A.
    k.scale = s / spacing.xyz;
    k.offset = -box_min.xyz * k.scale - 0.5 - vec3(c * bricks.w) + float(slots.x);
    return k;
}

// Raw (stored) value at world position p inside brick k.
// EMPTY bricks (never sampled by DVR) hold a value on their side of the
// isosurface for the isosurface mode's bracketing.
float sample_brick(Brick k, vec3 p) {
    if (k.entry >= ENTRY_CONST) return k.value;
    int S = slots.y;
    vec3 x = clamp(p * k.scale + k.offset, vec3(0.0), vec3(float(S - 1)));
    ivec3 i0 = min(ivec3(floor(x)), ivec3(S - 2));
    vec3 f = x - vec3(i0);
    uint g = k.base + uint(i0.x) + uint(S) * (uint(i0.y) + uint(S) * uint(i0.z));
    uint dy = uint(S), dz = uint(S * S);
    float c000 = pool_voxel(g);
    float c100 = pool_voxel(g + 1u);
    float c010 = pool_voxel(g + dy);
    float c110 = pool_voxel(g + dy + 1u);
    float c001 = pool_voxel(g + dz);
    float c101 = pool_voxel(g + dz + 1u);
    float c011 = pool_voxel(g + dz + dy);
    float c111 = pool_voxel(g + dz + dy + 1u);
    float c00 = mix(c000, c100, f.x);
    float c10 = mix(c010, c110, f.x);
    float c01 = mix(c001, c101, f.x);
    float c11 = mix(c011, c111, f.x);
    return mix(mix(c00, c10, f.y), mix(c01, c11, f.y), f.z);
}

// Raw value at any world position (its own brick lookup).
float sample_volume(vec3 p) {
    return sample_brick(brick_at(p), p);
}

#ifdef GRAD_POOL
vec3 grad_voxel(uint g) {
    uint a = gradient_pool[2u * g];
    uint b = gradient_pool[2u * g + 1u];
    return vec3(float(bitfieldExtract(int(a), 0, 16)), float(bitfieldExtract(int(a), 16, 16)),
                float(bitfieldExtract(int(b), 0, 16)));
}

// Trilinear interpolation of the precomputed gradients: equals the central
// difference of the trilinear field over one voxel of the brick's level.
vec3 gradient_pool_brick(Brick k, vec3 p) {
    int S = slots.y;
    vec3 x = clamp(p * k.scale + k.offset, vec3(0.0), vec3(float(S - 1)));
    ivec3 i0 = min(ivec3(floor(x)), ivec3(S - 2));
    vec3 f = x - vec3(i0);
    uint g = k.base + uint(i0.x) + uint(S) * (uint(i0.y) + uint(S) * uint(i0.z));
    uint dy = uint(S), dz = uint(S * S);
    vec3 c00 = mix(grad_voxel(g), grad_voxel(g + 1u), f.x);
    vec3 c10 = mix(grad_voxel(g + dy), grad_voxel(g + dy + 1u), f.x);
    vec3 c01 = mix(grad_voxel(g + dz), grad_voxel(g + dz + 1u), f.x);
    vec3 c11 = mix(grad_voxel(g + dz + dy), grad_voxel(g + dz + dy + 1u), f.x);
    vec3 q = mix(mix(c00, c10, f.y), mix(c01, c11, f.y), f.z);
    float scale = gradient_scales[k.base / uint(slots.z)] / 32767.0;
    // Stored units per level voxel -> per smallest level-0 voxel spacing.
    return q * scale * k.step * (lod.w / spacing.xyz);
}
#endif

// Central differences over one level-0 voxel spacing per axis, read within
// brick k (its apron holds the neighbours): uploaded units per smallest
// voxel spacing (lod.w), not per world unit, so the gradient's magnitude
// stays within f32 for spacings from 1e-7 to 1e17 (a world-unit gradient of
// 1e30-scaled values over 1e-7 spacings would overflow in length()).
vec3 gradient_brick(Brick k, vec3 p) {
    if (k.entry >= ENTRY_CONST) return vec3(0.0);
#ifdef GRAD_POOL
    return gradient_pool_brick(k, p);
#endif
    vec3 s = spacing.xyz;
    return vec3(
        sample_brick(k, p + vec3(s.x, 0, 0)) - sample_brick(k, p - vec3(s.x, 0, 0)),
        sample_brick(k, p + vec3(0, s.y, 0)) - sample_brick(k, p - vec3(0, s.y, 0)),
        sample_brick(k, p + vec3(0, 0, s.z)) - sample_brick(k, p - vec3(0, 0, s.z))) / (2.0 * (s / lod.w));
}

// Distance along the ray from p to where it leaves box [lo, hi].
float exit_distance(vec3 p, vec3 dir, vec3 lo, vec3 hi) {
    vec3 inv = 1.0 / dir;
    vec3 t = mix((lo - p) * inv, (hi - p) * inv, greaterThan(dir, vec3(0.0)));
    // Axes the ray runs parallel to never bound it.
    t = mix(t, vec3(3.4e38), equal(dir, vec3(0.0)));
    return max(min(t.x, min(t.y, t.z)), 0.0);
}
