// Volume access through the brick pool and the index texture (lecture:
// "Single-Pass Octree Ray-Casting"). The pool is one storage buffer (or
// up to four, below) of fixed-size slots, each a brick of S^3 voxels (payload B^3 + apron A on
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

layout(constant_id = SPEC_DTYPE) const uint DTYPE = 0; // 0 u8, 1 u16, 2 i16, 3 f32
// Corner-packed slots (integer types, when the working set fits the budget
// so): the word(s) of voxel (x, y, z) hold it and its +x, +y and +x+y
// neighbours (u8: one word, 8 bits each; u16/i16: two words, x pair then
// the y + 1 pair), so a trilinear sample reads 2 (u8) or 4 (16-bit) words
// instead of 8 voxels.
layout(constant_id = SPEC_PACKED) const bool PACKED = false;

// The pool spans up to four storage buffers (one binding holds at most
// maxStorageBufferRange bytes, 128 MiB on lavapipe): slot s lives in
// buffer s / slots.w at local slot s % slots.w. The first buffer is bound
// (BrickPool); the POOL_SPLIT variant (a #define: more than one buffer)
// reaches the others through their device addresses (PoolAddresses;
// Vulkan 1.3's bufferDeviceAddress), so one variant serves two to four
// buffers. Not every buffer through its address: 64-bit per-lane
// addresses cost lavapipe about 30 % of the built-in scene's frame
// against the bound buffer's 32-bit offsets, and the address path as a
// specialization constant made its first frame 1.28-1.39x slower
// (docs/build.md). A device address has no bounds check: brick_at clamps
// the slot to the pool (pool_slots), and every voxel of a slot is inside
// its buffer.
layout(std430, set = 1, binding = 0) readonly buffer BrickPool { uint brick_pool[]; };
#ifdef POOL_SPLIT
#extension GL_EXT_buffer_reference : require
#extension GL_EXT_buffer_reference_uvec2 : require
layout(buffer_reference, std430, buffer_reference_align = 4) readonly buffer PoolWords { uint words[]; };
layout(std430, set = 1, binding = 7) readonly buffer PoolAddresses {
    uvec2 brick_pool_address[4];
    uvec2 gradient_pool_address[4];
    uint pool_slots; // slots in all the buffers
};
#endif
layout(std430, set = 1, binding = 1) readonly buffer IndexTexture { uint index_texture[]; };
layout(std430, set = 1, binding = 2) readonly buffer IndexValues { float index_values[]; };
// Empty-space skipping at a finer grain than the bricks: per cell, where a
// sample inside can be non-transparent under the current TF (or hold an
// isosurface), minus a bound on the difference of two adjacent voxels that
// its trilinear samples read (uploaded units; the cell's value range where
// the source has no edge differences) as an f32: the sign bit marks the
// cell occupied; else the chessboard distance d (in cells) to the nearest
// such cell, so the (2d - 1)^3 block of cells around it is empty (space
// leaping).
layout(std430, set = 1, binding = 3) readonly buffer SkipCells { uint skip_cells[]; };

// Precomputed gradients (GRAD_POOL): per slot voxel the central difference
// in stored units per level voxel, one word in a shared-exponent format
// (src/volume/brick.rs encode_gradients): 9-bit two's complement x, y, z
// mantissas in bits 0-26 and an exponent e in bits 27-31, a component being
// m 2^-e / 255 times the slot's gradient_scales entry; the words are in
// buffers split like the brick pool's (gradient_pool_address). A #define,
// not a specialization constant: without it the scales' binding does not
// exist. Measured (tools/compare_builds.sh, lavapipe, Mesa 22.3): as
// specialization constants over always-declared bindings, GRAD_POOL and
// PREINT doubled the built-in scene's first frame (2.38 s against 1.21 s:
// lavapipe builds every inlined branch before it folds the constant). So
// these variants stay modules (docs/build.md).
#ifdef GRAD_POOL
layout(std430, set = 1, binding = 4) readonly buffer GradientPool { uint gradient_pool[]; };
layout(std430, set = 1, binding = 5) readonly buffer GradientScales { float gradient_scales[]; };
#endif

// The skipping cell holding world position p: whether it is occupied, its
// slope bound (occupied cells; 0 otherwise: the largest difference of two
// adjacent voxels, |df/dx_i| <= range / spacing_i), and its world box, or
// for an empty cell the world box of the empty block around it.
bool cell_at(vec3 p, out vec3 lo, out vec3 hi, out float range) {
    vec3 x0 = (p - box_min.xyz) / spacing.xyz;
    ivec3 c = clamp(ivec3(floor(x0 / float(cells.w))), ivec3(0), cells.xyz - 1);
    uint d = skip_cells[uint(c.x) + uint(cells.x) * (uint(c.y) + uint(cells.y) * uint(c.z))];
    bool occupied = d >= 0x80000000u;
    range = occupied ? -uintBitsToFloat(d) : 0.0;
    int r = occupied ? 0 : max(int(d) - 1, 0);
    lo = box_min.xyz + vec3((c - r) * cells.w) * spacing.xyz;
    hi = min(box_min.xyz + vec3((c + 1 + r) * cells.w) * spacing.xyz, box_max.xyz);
    return occupied;
}

const uint ENTRY_EMPTY = 0xFFFFFFFFu;
const uint ENTRY_CONST = 0x80000000u;

// Voxel g of pool buffer P (a buffer's array: GLSL passes no buffer
// contents to functions). DTYPE is a
// specialization constant: the selects fold away.
#define POOL_VOXEL(P, g) (DTYPE == 0u ? float((P[(g) >> 2] >> (((g) & 3u) * 8u)) & 0xffu) \
    : DTYPE == 1u ? float((P[(g) >> 1] >> (((g) & 1u) * 16u)) & 0xffffu) \
    : DTYPE == 2u ? float(bitfieldExtract(int(P[(g) >> 1]), int(((g) & 1u) * 16u), 16)) \
    : uintBitsToFloat(P[g]))

// The eight corners of a trilinear cell from buffer P (the slot's pool
// buffer: one branch per sample, not per fetch).
// Corner-packed: the four corners of the cell's z-face at voxel g.
#define U8_QUAD(P, g, a, b, c, d) { uint w = P[g]; \
    a = float(w & 0xffu); b = float((w >> 8) & 0xffu); \
    c = float((w >> 16) & 0xffu); d = float(w >> 24); }
#define U16_PAIR(P, i, a, b) { uint w = P[i]; \
    if (DTYPE == 2u) { a = float(bitfieldExtract(int(w), 0, 16)); b = float(bitfieldExtract(int(w), 16, 16)); } \
    else { a = float(w & 0xffffu); b = float(w >> 16); } }
#define FETCH8(P) { \
    if (PACKED && DTYPE == 0u) { \
        U8_QUAD(P, g, c000, c100, c010, c110) \
        U8_QUAD(P, g + dz, c001, c101, c011, c111) \
    } else if (PACKED) { \
        U16_PAIR(P, 2u * g, c000, c100) U16_PAIR(P, 2u * g + 1u, c010, c110) \
        U16_PAIR(P, 2u * (g + dz), c001, c101) U16_PAIR(P, 2u * (g + dz) + 1u, c011, c111) \
    } else { \
    c000 = POOL_VOXEL(P, g); c100 = POOL_VOXEL(P, g + 1u); \
    c010 = POOL_VOXEL(P, g + dy); c110 = POOL_VOXEL(P, g + dy + 1u); \
    c001 = POOL_VOXEL(P, g + dz); c101 = POOL_VOXEL(P, g + dz + 1u); \
    c011 = POOL_VOXEL(P, g + dz + dy); c111 = POOL_VOXEL(P, g + dz + dy + 1u); } }

// A ray's current brick: how to turn a world position into slot coordinates.
struct Brick {
    uint index;     // finest-level virtual brick
    uint entry;     // index entry
    uint slot;      // pool slot (all buffers)
    uint buf;       // pool buffer holding the slot
    uint base;      // first voxel of the slot in its buffer
#ifdef POOL_SPLIT
    PoolWords pool; // that buffer
#ifdef GRAD_POOL
    PoolWords grad; // its gradient pool buffer
#endif
#endif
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
    k.slot = k.entry & 0xFFFFFFu;
#ifdef POOL_SPLIT
    // Compares, not a division (integer division is scalarized per lane
    // on CPU SIMD: it cost 20% of an unshaded frame). The slot clamped to
    // the pool keeps every read of a stray entry inside a buffer.
    uint spb = uint(slots.w);
    uint slot = min(k.slot, max(pool_slots, 1u) - 1u);
    k.buf = uint(slot >= spb) + uint(slot >= 2u * spb) + uint(slot >= 3u * spb);
    k.base = (slot - k.buf * spb) * uint(slots.z);
    k.pool = PoolWords(brick_pool_address[k.buf]);
#ifdef GRAD_POOL
    k.grad = PoolWords(gradient_pool_address[k.buf]);
#endif
#else
    k.buf = 0u;
    k.base = k.slot * uint(slots.z);
#endif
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
    float c000, c100, c010, c110, c001, c101, c011, c111;
#ifdef POOL_SPLIT
    if (k.buf != 0u) FETCH8(k.pool.words) else
#endif
    FETCH8(brick_pool)
    float c00 = mix(c000, c100, f.x);
    float c10 = mix(c010, c110, f.x);
    float c01 = mix(c001, c101, f.x);
    float c11 = mix(c011, c111, f.x);
    return mix(mix(c00, c10, f.y), mix(c01, c11, f.y), f.z);
}

// Voxel g of pool buffer P in either slot layout (corner-packed slots hold
// the voxel in the low byte / half of its word(s)).
#define SLOT_VOXEL(P, g) (!PACKED ? POOL_VOXEL(P, g) \
    : DTYPE == 0u ? float(P[g] & 0xffu) \
    : DTYPE == 2u ? float(bitfieldExtract(int(P[2u * (g)]), 0, 16)) \
    : float(P[2u * (g)] & 0xffffu))

// Voxel c (slot coordinates, clamped to the slot) of resident brick k: the
// taps of the tri-cubic filters (a point in the payload reads within the
// 2-voxel apron).
float slot_voxel(Brick k, ivec3 c) {
    int S = slots.y;
    c = clamp(c, ivec3(0), ivec3(S - 1));
    uint g = k.base + uint(c.x) + uint(S) * (uint(c.y) + uint(S) * uint(c.z));
#ifdef POOL_SPLIT
    if (k.buf != 0u) return SLOT_VOXEL(k.pool.words, g);
#endif
    return SLOT_VOXEL(brick_pool, g);
}

// Raw value at any world position (its own brick lookup).
float sample_volume(vec3 p) {
    return sample_brick(brick_at(p), p);
}

#ifdef GRAD_POOL
// Voxel g of gradient pool buffer P (the same split as the brick pool).
// One word: three sign-extended 9-bit fields, times 2^-e built as a float
// (exponent field 127 - e, always a normal number).
#define GRAD_WORD(w) (vec3(float(bitfieldExtract(int(w), 0, 9)), \
    float(bitfieldExtract(int(w), 9, 9)), float(bitfieldExtract(int(w), 18, 9))) \
    * uintBitsToFloat((127u - ((w) >> 27)) << 23))
#define GRAD_VOXEL(P, g) GRAD_WORD(P[g])
#define GRAD_TRILINEAR(P) { \
    vec3 c00 = mix(GRAD_VOXEL(P, g), GRAD_VOXEL(P, g + 1u), f.x); \
    vec3 c10 = mix(GRAD_VOXEL(P, g + dy), GRAD_VOXEL(P, g + dy + 1u), f.x); \
    vec3 c01 = mix(GRAD_VOXEL(P, g + dz), GRAD_VOXEL(P, g + dz + 1u), f.x); \
    vec3 c11 = mix(GRAD_VOXEL(P, g + dz + dy), GRAD_VOXEL(P, g + dz + dy + 1u), f.x); \
    q = mix(mix(c00, c10, f.y), mix(c01, c11, f.y), f.z); }

// Trilinear interpolation of the precomputed gradients: equals the central
// difference of the trilinear field over one voxel of the brick's level.
vec3 gradient_pool_brick(Brick k, vec3 p) {
    int S = slots.y;
    vec3 x = clamp(p * k.scale + k.offset, vec3(0.0), vec3(float(S - 1)));
    ivec3 i0 = min(ivec3(floor(x)), ivec3(S - 2));
    vec3 f = x - vec3(i0);
    uint g = k.base + uint(i0.x) + uint(S) * (uint(i0.y) + uint(S) * uint(i0.z));
    uint dy = uint(S), dz = uint(S * S);
    vec3 q;
#ifdef POOL_SPLIT
    if (k.buf != 0u) GRAD_TRILINEAR(k.grad.words) else
#endif
    GRAD_TRILINEAR(gradient_pool)
    float scale = gradient_scales[k.slot] / 255.0;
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
