// The ray caster shared by the compute and fragment entry points
// (raycast.comp, raycast.frag): reads the ray start position image and the
// ray length image, marches front to back with opacity correction, early ray
// termination and a jittered start; returns the associated colour and alpha
// for the HDR compositing buffer and the number of samples taken.
//
// Specialization: DTYPE (volume.glsl), BLEND 0 = emission-absorption DVR,
// 1 = maximum intensity projection, 2 = first isosurface hit (bisection
// refinement, opaque, coloured by the TF at the iso value), 3 = hybrid
// (every crossing of up to four isosurfaces composited with its opacity,
// unshaded DVR behind the first crossing); SHADING; STYLE (style TFs,
// style.glsl); SCATTER (volume illumination of DVR, scatter.glsl); JITTER; FEEDBACK. Defines (the bindings differ): PREINT (pre-integrated
// table), GRAD_POOL (precomputed gradients, volume.glsl).

#include "volume.glsl"
#include "tf.glsl"
#include "shading.glsl"
#include "pixel_ray.glsl"
#include "illustrate.glsl"
#include "style.glsl"
#include "scatter.glsl"

layout(constant_id = SPEC_BLEND) const uint BLEND = 0;
layout(constant_id = SPEC_SHADING) const bool SHADING = false;
// A style TF (style.glsl) colours DVR samples and hybrid surfaces; the TF
// table's .r holds node coordinates then.
layout(constant_id = SPEC_STYLE) const bool STYLE = false;
layout(constant_id = SPEC_JITTER) const bool JITTER = true;
// Out-of-core: record per visited brick the level its samples need.
layout(constant_id = SPEC_FEEDBACK) const bool FEEDBACK = false;

// Set 1 (the volume, owned by residency; src/residency/mod.rs VOLUME_BINDINGS).
layout(std430, set = 1, binding = 6) buffer BrickFeedback { uint brick_feedback[]; };

layout(set = 2, binding = 2, rgba32f) readonly uniform image2D ray_start_image;
layout(set = 2, binding = 3, r32f) readonly uniform image2D ray_length_image;

// Interleaved sampling offset in [0, 1): a hash of pixel and frame (pcg).
float jitter(uvec2 p, uint frame) {
    uint v = p.x * 1973u + p.y * 9277u + frame * 26699u;
    v = v * 747796405u + 2891336453u;
    v = ((v >> ((v >> 28u) + 4u)) ^ v) * 277803737u;
    v = (v >> 22u) ^ v;
    return float(v >> 8) * (1.0 / 16777216.0);
}

// Hit polish (IsoReconstruction::CatmullRom): iso_polish.x Newton steps
// along the ray onto the level set of the tri-cubic Catmull-Rom
// interpolant, 64 taps from the hit's brick each (2-voxel apron). From the
// trilinear hit (within ~|f''| / 8 voxel of it) Newton converges
// quadratically. (An exit after a step shorter than 1e-4 voxel measured
// the same as two steps on the head CT, but only with spirv-opt's passes:
// 8.5e-4 voxel off the reference at the 99th percentile, against 4.3e-5
// without them or without the exit; fixed steps are exact in both builds.)
// A step longer than half a voxel
// (no such surface near, a vanishing slope along the ray) or a hit in a
// constant brick keeps the point reached. The f64 twin is `polish` in
// src/reference/mod.rs (iterated to convergence).
Brick polish_brick;
#define CUBIC_TAP(i, j, k) slot_voxel(polish_brick, ivec3(i, j, k))
#include "cubic.glsl"

float polish_hit(Ray r, float th, float iv) {
    for (int i = 0; i < int(iso_polish.x); i++) {
        vec3 p = r.o + r.dir * th;
        polish_brick = brick_at(p);
        if (polish_brick.entry >= ENTRY_CONST) break;
        vec3 g;
        float v = catmull_rom_taps(p * polish_brick.scale + polish_brick.offset, g);
        vec3 dx = r.dir * polish_brick.scale;  // slot voxels per unit of t
        float dt = (iv - v) / dot(g, dx);
        if (!(abs(dt) * length(dx) <= 0.5)) break;
        th += dt;
    }
    return th;
}

// Isosurface refinement: the crossing of value iv between ta (value va)
// and tb (value vb, on the other side) by iso.y bisection steps and a final
// secant step inside the last bracket (error ~ (h / 2^iso.y)^2 |f''| / |f'|),
// then polished onto the Catmull-Rom level set where asked.
float refine_hit_linear(Ray r, float ta, float va, float tb, float vb, float iv) {
    bool sa = va >= iv;
    int iters = int(iso.y);
    for (int i = 0; i < iters; i++) {
        float tm = 0.5 * (ta + tb);
        float vm = sample_volume(r.o + r.dir * tm);
        if ((vm >= iv) == sa) {
            ta = tm;
            va = vm;
        } else {
            tb = tm;
            vb = vm;
        }
    }
    float d = vb - va;
    return d != 0.0 ? clamp(ta + (iv - va) / d * (tb - ta), ta, tb) : 0.5 * (ta + tb);
}

float refine_hit(Ray r, float ta, float va, float tb, float vb, float iv) {
    float th = refine_hit_linear(r, ta, va, tb, vb, iv);
    return iso_polish.x > 0.0 ? polish_hit(r, th, iv) : th;
}

// The isosurface modes' first hit for the deferred pipeline and the probe
// (glsl/deferred/intersect.comp): world position and side (+1: the ray
// comes from the lower values, -1: from the higher ones, 0: no hit), and
// the gradient its shading used (0: unshaded).
vec3 iso_hit_pos = vec3(0.0);
float iso_hit_side = 0.0;
vec3 iso_hit_grad = vec3(0.0);

// The shaded isosurface at ray parameter th.
vec4 iso_hit(Ray r, float th) {
    vec3 p = r.o + r.dir * th;
    vec3 col = tf_lookup(iso.x).rgb;
    if (SHADING) {
        iso_hit_grad = gradient_brick(brick_at(p), p);
        col = SCATTER == SCATTER_DEEP ? iso_lit(col, iso_hit_grad, -r.dir, p)
                            : shade(col, 1.0, iso_hit_grad, -r.dir);
    }
    return vec4(col, 1.0);
}

// A crossing between (ta, va) and (tb, vb): refine it, report where the ray
// became opaque, return the shaded surface.
vec4 iso_finish(Ray r, float ta, float va, float tb, float vb, uint n,
                out uint samples, out float t_opaque) {
    float th = refine_hit(r, ta, va, tb, vb, iso.x);
    samples = n;
    t_opaque = th;
    iso_hit_pos = r.o + r.dir * th;
    iso_hit_side = va < iso.x ? 1.0 : -1.0;
    return iso_hit(r, th);
}

// Hybrid: whether any surface's value lies between a and b (a crossing).
bool hybrid_crossed(float a, float b) {
    bvec4 sa = greaterThanEqual(vec4(a), hybrid_values);
    bvec4 sb = greaterThanEqual(vec4(b), hybrid_values);
    bvec4 live = lessThan(vec4(0.0, 1.0, 2.0, 3.0), vec4(iso.z));
    return any(bvec4(uvec4(notEqual(sa, sb)) & uvec4(live)));
}

// Hybrid: the surfaces crossed between (ta, va) and (tb, vb), each refined,
// shaded in its colour and composited with its opacity, nearest first.
void hybrid_surfaces(Ray r, float ta, float va, float tb, float vb, inout vec4 acc) {
    float th[4];
    int id[4];
    int m = 0;
    for (int j = 0; j < int(iso.z); j++) {
        float iv = hybrid_values[j];
        if ((va >= iv) != (vb >= iv)) {
            float t = refine_hit(r, ta, va, tb, vb, iv);
            // Insertion by t (at most four).
            int i = m;
            while (i > 0 && th[i - 1] > t) {
                th[i] = th[i - 1];
                id[i] = id[i - 1];
                i--;
            }
            th[i] = t;
            id[i] = j;
            m++;
        }
    }
    for (int i = 0; i < m; i++) {
        int j = id[i];
        float a = hybrid_opacity[j];
        vec3 col = hybrid_colors[j].rgb * a;
        vec3 p = r.o + r.dir * th[i];
        vec3 g = vec3(0.0);
        if (STYLE) {
            // The style at the surface's value, no contours.
            g = gradient_brick(brick_at(p), p);
            col = a * style_blend(tf_lookup(hybrid_values[j]).r,
                                  style_position(g, vec3(0.0), false, -r.dir, p));
        } else if (SCATTER == SCATTER_DEEP) {
            // Lit through deep shadow maps (RenderSettings::hybrid_lit).
            g = gradient_brick(brick_at(p), p);
            col = a * iso_lit(hybrid_colors[j].rgb, g, -r.dir, p);
        } else if (SHADING) {
            g = gradient_brick(brick_at(p), p);
            col = shade(col, a, g, -r.dir);
        }
        if (iso_hit_side == 0.0) {
            // The ray's first crossing (the probe's hit).
            iso_hit_pos = p;
            iso_hit_side = va < hybrid_values[j] ? 1.0 : -1.0;
            iso_hit_grad = g;
        }
        acc += (1.0 - acc.a) * vec4(col, a);
    }
}

// Isosurface modes: whether a crossing lies between values a and b.
bool iso_crossed(float a, float b) {
    return BLEND == BLEND_HYBRID ? hybrid_crossed(a, b) : (a >= iso.x) != (b >= iso.x);
}

// Isosurface modes: whether, with the field's slope along the ray at most
// `reach` / length, an interval whose ends hold a and b (on the same side
// of every surface) can reach a surface: the field stays above
// (a + b - reach) / 2 and below (a + b + reach) / 2 (two cones from the
// ends), so a surface value v is reachable iff |a - v| + |b - v| <= reach.
bool iso_reachable(float a, float b, float reach) {
    if (BLEND != BLEND_HYBRID) return abs(a - iso.x) + abs(b - iso.x) <= reach;
    for (int j = 0; j < int(iso.z); j++) {
        if (abs(a - hybrid_values[j]) + abs(b - hybrid_values[j]) <= reach) return true;
    }
    return false;
}

// Adaptive sampling of an interval whose ends (ta, va), (tb, vb) show no
// crossing: a surface may still be crossed twice in between (a thin shell,
// a grazing ray). The parts whose ends can reach a surface under the slope
// bound L (value per world unit along the ray) are halved, nearest first,
// down to iso.w (world) and at most 5 levels. Returns true with the first
// part that brackets a crossing in (ta, va, tb, vb).
bool iso_subdivide(Ray r, inout float ta, inout float va, inout float tb, inout float vb,
                   float L, inout uint n) {
    float st_t[6];
    float st_v[6];
    st_t[0] = tb;
    st_v[0] = vb;
    int sp = 1;
    float lo_t = ta, lo_v = va;
    while (sp > 0) {
        float hi_t = st_t[sp - 1], hi_v = st_v[sp - 1];
        float len = hi_t - lo_t;
        if (sp < 6 && len > iso.w && iso_reachable(lo_v, hi_v, L * len)) {
            float mt = 0.5 * (lo_t + hi_t);
            float mv = sample_volume(r.o + r.dir * mt);
            n++;
            if (iso_crossed(lo_v, mv)) {
                ta = lo_t;
                va = lo_v;
                tb = mt;
                vb = mv;
                return true;
            }
            st_t[sp] = mt;
            st_v[sp] = mv;
            sp++;
        } else {
            lo_t = hi_t;
            lo_v = hi_v;
            sp--;
        }
    }
    return false;
}

// Isosurface modes: the crossings between (ta, va) and (tb, vb), the
// interval adaptively sampled when its ends show none (L > 0, iso.w > 0).
// BLEND 2: returns true with the first crossing's bracket in (ta, va, tb,
// vb). BLEND 3: composites every crossing into acc, nearest first (sets
// `behind`), and returns false.
bool iso_scan(Ray r, inout float ta, inout float va, inout float tb, inout float vb,
              float L, inout uint n, inout vec4 acc, inout bool behind) {
    float end_t = tb, end_v = vb;
    for (int guard = 0; guard < 8; guard++) {
        float a_t = ta, a_v = va, b_t = end_t, b_v = end_v;
        bool found = iso_crossed(a_v, b_v)
            || (L > 0.0 && iso.w > 0.0 && iso_subdivide(r, a_t, a_v, b_t, b_v, L, n));
        if (!found) return false;
        if (BLEND == BLEND_ISO) {
            ta = a_t;
            va = a_v;
            tb = b_t;
            vb = b_v;
            return true;
        }
        hybrid_surfaces(r, a_t, a_v, b_t, b_v, acc);
        behind = true;
        if (b_t >= end_t || acc.a >= march.z) return false;
        // Go on behind this bracket.
        ta = b_t;
        va = b_v;
    }
    return false;
}

// Sphere tracing (BLEND 2 with sdf.y = 1, lecture "Signed Distance
// Fields"): from each evaluated point the next is max(h, |f - iso| / L)
// further, h = iso_min_step (iso.w; the step where it is 0), L = sdf.x * sum |dir_i| / spacing_i bounding the trilinear
// field's slope along the ray (within a voxel cell df/dx_i is a blend of
// edge differences, each at most sdf.x over spacing_i), so no crossing is
// stepped over farther than h from a point; empty skipping cells and
// empty bricks (no crossing inside) are crossed in one step to their exit.
// A sign change between two evaluated points is refined as in marching.
vec4 sdf_trace(Ray r, float t0, float t1, out uint samples, out float t_opaque) {
    float h = iso.w > 0.0 ? iso.w : march.x;
    float L = sdf.x * dot(abs(r.dir), 1.0 / spacing.xyz);
    float t = t0;
    float v = sample_volume(r.o + r.dir * t);
    uint n = 1u;
    samples = 0u;
    t_opaque = 3.4e38;
    // The guard: steps of at least h over the longest ray (march.w steps
    // of march.x), plus one per empty block crossed.
    uint max_n = uint(march.w * (march.x / h)) + uint(cells.x + cells.y + cells.z) + 2u;
    while (t < t1 && n < max_n) {
        vec3 p = r.o + r.dir * t;
        vec3 lo, hi;
        float range;
        float d;
        if (!cell_at(p, lo, hi, range)) {
            // The empty block around this cell: its exit (at least h / 64
            // on, past rounding at the face).
            d = max(exit_distance(p, r.dir, lo, hi), h * (1.0 / 64.0));
        } else {
            d = L > 0.0 ? max(h, abs(v - iso.x) / L) : h;
        }
        float tn = min(t + d, t1);
        float vn = sample_volume(r.o + r.dir * tn);
        n++;
        if ((v >= iso.x) != (vn >= iso.x)) {
            return iso_finish(r, t, v, tn, vn, n, samples, t_opaque);
        }
        t = tn;
        v = vn;
    }
    samples = n;
    return vec4(0.0);
}

vec4 cast_ray(uvec2 px, out uint samples, out float t_opaque) {
    ivec2 ip = ivec2(px);
    vec4 start = imageLoad(ray_start_image, ip);
    float len = imageLoad(ray_length_image, ip).r;
    samples = 0u;
    t_opaque = 3.4e38;
    if (!(len > 0.0) || start.w == 0.0) {
        return vec4(0.0);
    }
    Ray r = pixel_ray(vec2(px) + 0.5);
    vec3 dir = r.dir;
    vec3 view = -dir;
    float h = march.x;
    float offset = JITTER ? jitter(px, uint(post.w)) : 0.5;
    // The sample grid does not depend on which bricks are active: samples sit
    // at parameters T_k = t_in + (offset + k) h, where t_in is where the
    // ray enters the volume box beyond the near plane (the CPU reference's
    // convention). The ray start/length images only bound which k are taken.
    float t_in = max(ray_box(r, box_min.xyz, box_max.xyz).x, r.t_near);
    // Never before the box entry: at a silhouette the rasterizer may cover a
    // back face but no front face, and the start is then the near-plane
    // fill, outside the volume (the isosurface mode reads the field there).
    // The image holds the eye where no front face was drawn (the near-plane
    // fill: t_in is beyond the near plane); starts move to the clip
    // region's entry (the length pass already cut the end at its exit).
    float t_image = dot(start.xyz - r.o, dir);
    // The far plane ends the ray (the rasterized passes' far plane lies
    // beyond the volume box, so back faces it cuts still give lengths).
    float t_end = min(t_image + len, r.t_far);
    vec2 clip = clip_interval(r.o, dir);
    if (!(clip.x < clip.y)) return vec4(0.0);
    float t_start = max(max(t_image, t_in), clip.x);
    if (BLEND == BLEND_ISO && sdf.y > 0.0) {
        return sdf_trace(r, t_start, t_end, samples, t_opaque);
    }
    float k = max(ceil((t_start - t_in) / h - offset), 0.0);
    uint n = 0u;
    uint max_steps = uint(march.w);
    vec4 acc = vec4(0.0);
    float mx = -3.4e38;
    bool need_prev = true;
    float prev = 0.0;
    // Isosurface: the last evaluated position and value. Skipped cells hold
    // no crossing (their range excludes iso.x), so a crossing is bracketed
    // by the last evaluated point and the next sample taken; `iso_pending`:
    // the last sample was inside an occupied cell, so the first sample past
    // it is taken even where it lies in a skipped cell.
    float iso_t = t_start;
    float iso_v = BLEND >= BLEND_ISO ? sample_volume(r.o + dir * t_start) : 0.0;
    bool iso_pending = false;
    // Hybrid: whether a surface has been crossed (DVR counts behind it).
    bool behind = false;
    // Adaptive sampling (iso.w > 0): the current occupied cell's entry and
    // exit along the ray and slope bound, and those of the cell holding the
    // last sample; `slope` turns a bound per voxel into one on the
    // trilinear field's slope along the ray (sum of |dir_i| / spacing_i).
    float cell_t0 = 0.0, cell_t1 = 0.0, cell_range = 0.0;
    float prev_t1 = 0.0, prev_range = 0.0;
    float slope = dot(abs(dir), 1.0 / spacing.xyz);
    // One flat loop over samples: an iteration either skips an empty cell
    // or takes one sample (entering a new cell or brick first when the
    // sample has left the current one). SIMD lanes (pixels) stay in step far
    // better than with a nested per-cell sample loop, whose inner trip
    // counts differ between neighbouring rays.
    float k_cell_end = -1.0;
    Brick b;
    b.lo = vec3(1.0);
    b.hi = vec3(0.0);
    // The loop's guard counts iterations, not samples (refinement and
    // adaptive sampling take extra ones): at most one per grid sample and
    // one per skipped block, and a ray crosses fewer cells than the grid's
    // cells per axis summed.
    uint iterations = 0u;
    uint max_iterations = max_steps + uint(cells.x + cells.y + cells.z) + 2u;
    while (iterations < max_iterations) {
        iterations++;
        float t = t_in + (offset + k) * h;
        if (t >= t_end) break;
        vec3 p = r.o + dir * t;
        if (k >= k_cell_end) {
            // Empty-space skipping by cells (finer than bricks): the samples
            // of this cell are those with T_k < T_exit (and < t_end).
            vec3 clo, chi;
            float range;
            bool occupied = cell_at(p, clo, chi, range);
            float t_exit = t + exit_distance(p, dir, clo, chi);
            if (BLEND >= BLEND_ISO && occupied) {
                cell_t0 = max(t - exit_distance(p, -dir, clo, chi), iso_t);
                cell_t1 = t_exit;
                cell_range = range;
            }
            k_cell_end = max(ceil((min(t_exit, t_end) - t_in) / h - offset), k + 1.0);
            if (!occupied) {
                if (BLEND >= BLEND_ISO && iso_pending) {
                    // The skipped cell holds no surface and no opacity:
                    // only the crossing into it is left to find, between
                    // the last sample and its exit from the occupied cells.
                    float v = sample_volume(p);
                    n++;
                    float ta = iso_t, va = iso_v, tb = t, vb = v, L = 0.0;
                    if (iso.w > 0.0 && !iso_crossed(iso_v, v) && prev_t1 < t) {
                        tb = prev_t1;
                        vb = sample_volume(r.o + dir * tb);
                        n++;
                        L = prev_range * slope;
                    }
                    if (iso_scan(r, ta, va, tb, vb, L, n, acc, behind)) {
                        return iso_finish(r, ta, va, tb, vb, n, samples, t_opaque);
                    }
                    if (BLEND == BLEND_HYBRID && acc.a >= march.z) {
                        samples = n;
                        t_opaque = t;
                        return acc;
                    }
                    iso_t = t;
                    iso_v = v;
                    iso_pending = false;
                }
                k = k_cell_end;
                need_prev = true;
                continue;
            }
            // The cell centre picks the brick (cells never straddle bricks).
            vec3 cc = 0.5 * (clo + chi);
            if (any(lessThan(cc, b.lo)) || any(greaterThanEqual(cc, b.hi))) {
                b = brick_at(cc);
                if (FEEDBACK) {
                    // Screen-space error: the coarsest level whose voxels
                    // project to at most one pixel here (plus the bias).
                    // Farther samples of the brick want coarser levels, so
                    // its first sample gives this ray's minimum.
                    float footprint = (r.t_o + t) * lod.x / lod.w;
                    uint want = uint(clamp(floor(log2(max(footprint, 1.0)) + lod.y), 0.0, lod.z));
                    atomicMin(brick_feedback[b.index], want);
                }
            }
        }
        k += 1.0;
        n++;
        if (BLEND == BLEND_MIP) {
            mx = max(mx, sample_brick(b, p));
            continue;
        }
        if (BLEND >= BLEND_ISO) {
            float v = sample_brick(b, p);
            // The interval from the last evaluated point: consecutive
            // samples, or, entering from skipped cells (which hold no
            // crossing), this cell's part of it.
            bool consecutive = iso_pending && iso_t >= t - 1.5 * h;
            float ta = iso_t, va = iso_v, L = 0.0;
            if (consecutive) {
                L = max(prev_range, cell_range) * slope;
            } else if (iso.w > 0.0) {
                ta = max(iso_t, cell_t0);
                va = ta == iso_t ? iso_v : sample_volume(r.o + dir * ta);
                n += ta == iso_t ? 0u : 1u;
                if (ta > iso_t) {
                    // Before this cell lie skipped cells, or cells the grid
                    // passed between two samples: their crossings first
                    // (sign changes only, no slope bound there).
                    float a_t = iso_t, a_v = iso_v, b_t = ta, b_v = va;
                    if (iso_scan(r, a_t, a_v, b_t, b_v, 0.0, n, acc, behind)) {
                        return iso_finish(r, a_t, a_v, b_t, b_v, n, samples, t_opaque);
                    }
                }
                L = cell_range * slope;
            } else if (iso_crossed(iso_v, v)) {
                // The bracket starts at the previous grid point at the
                // latest: everything between it and iso_t is crossing-free.
                ta = max(iso_t, t - h);
                va = ta == iso_t ? iso_v : sample_volume(r.o + dir * ta);
            }
            float tb = t, vb = v;
            if (iso_scan(r, ta, va, tb, vb, L, n, acc, behind)) {
                return iso_finish(r, ta, va, tb, vb, n, samples, t_opaque);
            }
            iso_t = t;
            iso_v = v;
            iso_pending = true;
            prev_t1 = cell_t1;
            prev_range = cell_range;
            if (BLEND == BLEND_HYBRID) {
                if (behind) {
                    // Unshaded DVR behind the first crossing (the table's
                    // opacities are corrected for the step), or styled.
                    vec4 tf = tf_lookup(v);
                    vec3 col = tf.rgb;
                    if (STYLE && tf.a > 0.0) col = style_sample(b, p, dir, k - 1.0, tf.r);
                    // Lit through deep shadow maps: the scattered light.
                    if (SCATTER == SCATTER_DEEP && tf.a > 0.0) col = scatter_source(b.index, b.lo, p, view, tf.rgb);
                    acc += (1.0 - acc.a) * vec4(col * tf.a, tf.a);
                }
                if (acc.a >= march.z) {
                    samples = n;
                    t_opaque = t;
                    return acc;
                }
            }
            continue;
        }
        vec4 c;
        float style_f = 0.0;
        vec3 tf_rgb = vec3(0.0);
#ifdef PREINT
        {
            // The sample at t stands for the segment [t - h/2, t + h/2]
            // (as a point sample does), looked up by its end values.
            if (need_prev) {
                prev = sample_brick(b, p - dir * (0.5 * h));
                need_prev = false;
            }
            // Shading stays at the midpoint p, where the segment is centred.
            float raw = sample_brick(b, p + dir * (0.5 * h));
            c = preint_lookup(prev, raw);
            prev = raw;
        }
#else
        {
            // The DVR table holds opacities corrected for this step.
            vec4 tf = tf_lookup(sample_brick(b, p));
            c = vec4(tf.rgb * tf.a, tf.a);
            style_f = tf.r;
            tf_rgb = tf.rgb;
        }
#endif
        if (c.a <= 0.0) continue;
#ifndef PREINT
        // (Scattering never runs pre-integrated: its variants leave it out.)
        if (SCATTER != SCATTER_OFF) {
            float coord = tf_map.x * sample_brick(b, p) + tf_map.y;
            if (SHADING && scatter_surface.z > 0.0 && coord >= scatter_surface.x
                && coord <= scatter_surface.y) {
                // Surface shading on the scene's TF range (Blinn-Phong).
                c.rgb = shade(c.rgb, c.a, gradient_brick(b, p), view);
            } else {
                c.rgb = c.a * scatter_source(b.index, b.lo, p, view, tf_rgb);
            }
        } else
#endif
        if (STYLE) {
            // k was advanced past this sample.
            c.rgb = c.a * style_sample(b, p, dir, k - 1.0, style_f);
        } else if (SHADING) {
            c.rgb = shade(c.rgb, c.a, gradient_brick(b, p), view);
        }
        acc += (1.0 - acc.a) * c;
        if (acc.a >= march.z) {
            samples = n;
            t_opaque = t;
            return acc;
        }
    }
    if (BLEND == BLEND_MIP) {
        vec4 tf = n > 0u ? tf_lookup(mx) : vec4(0.0);
        acc = vec4(tf.rgb * tf.a, tf.a);
    }
    if (BLEND >= BLEND_ISO && iso_t < t_end) {
        // Crossings between the last evaluated point and the ray's end
        // (adaptively sampled where the end lies in the last sample's cell).
        float v = sample_volume(r.o + dir * t_end);
        float ta = iso_t, va = iso_v, tb = t_end, vb = v;
        float L = iso_pending && t_end <= prev_t1 ? prev_range * slope : 0.0;
        if (iso_scan(r, ta, va, tb, vb, L, n, acc, behind)) {
            return iso_finish(r, ta, va, tb, vb, n, samples, t_opaque);
        }
    }
    samples = n;
    return acc;
}
