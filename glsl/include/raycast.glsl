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
// unshaded DVR behind the first crossing); SHADING;
// JITTER; FEEDBACK. Defines (the bindings differ): PREINT (pre-integrated
// table), GRAD_POOL (precomputed gradients, volume.glsl).

#include "volume.glsl"
#include "tf.glsl"
#include "shading.glsl"
#include "pixel_ray.glsl"

layout(constant_id = 1) const uint BLEND = 0;
layout(constant_id = 2) const bool SHADING = false;
layout(constant_id = 4) const bool JITTER = true;
// Out-of-core: record per visited brick the level its samples need.
layout(constant_id = 5) const bool FEEDBACK = false;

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

// Isosurface refinement: the crossing of value iv between ta (value va)
// and tb (value vb, on the other side) by iso.y bisection steps and a final
// secant step inside the last bracket (error ~ (h / 2^iso.y)^2 |f''| / |f'|).
float refine_hit(Ray r, float ta, float va, float tb, float vb, float iv) {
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

// The shaded isosurface at ray parameter th.
vec4 iso_hit(Ray r, float th) {
    vec3 p = r.o + r.dir * th;
    vec3 col = tf_lookup(iso.x).rgb;
    if (SHADING) {
        col = shade(col, 1.0, gradient_brick(brick_at(p), p), -r.dir);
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
        if (SHADING) {
            vec3 p = r.o + r.dir * th[i];
            col = shade(col, a, gradient_brick(brick_at(p), p), -r.dir);
        }
        acc += (1.0 - acc.a) * vec4(col, a);
    }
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
    float t_end = t_image + len;
    vec2 clip = clip_interval(r.o, dir);
    if (!(clip.x < clip.y)) return vec4(0.0);
    float t_start = max(max(t_image, t_in), clip.x);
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
    float iso_v = BLEND >= 2u ? sample_volume(r.o + dir * t_start) : 0.0;
    bool iso_pending = false;
    // Hybrid: whether a surface has been crossed (DVR counts behind it).
    bool behind = false;
    // One flat loop over samples: an iteration either skips an empty cell
    // or takes one sample (entering a new cell or brick first when the
    // sample has left the current one). SIMD lanes (pixels) stay in step far
    // better than with a nested per-cell sample loop, whose inner trip
    // counts differ between neighbouring rays.
    float k_cell_end = -1.0;
    Brick b;
    b.lo = vec3(1.0);
    b.hi = vec3(0.0);
    while (n < max_steps) {
        float t = t_in + (offset + k) * h;
        if (t >= t_end) break;
        vec3 p = r.o + dir * t;
        if (k >= k_cell_end) {
            // Empty-space skipping by cells (finer than bricks): the samples
            // of this cell are those with T_k < T_exit (and < t_end).
            vec3 clo, chi;
            bool occupied = cell_at(p, clo, chi);
            float t_exit = t + exit_distance(p, dir, clo, chi);
            k_cell_end = max(ceil((min(t_exit, t_end) - t_in) / h - offset), k + 1.0);
            if (!occupied) {
                if (BLEND == 2u && iso_pending) {
                    float v = sample_volume(p);
                    n++;
                    if ((v >= iso.x) != (iso_v >= iso.x)) {
                        return iso_finish(r, iso_t, iso_v, t, v, n, samples, t_opaque);
                    }
                    iso_t = t;
                    iso_v = v;
                    iso_pending = false;
                }
                if (BLEND == 3u && iso_pending) {
                    // The skipped cell holds no surface and no opacity:
                    // only the crossing into it is left to find.
                    float v = sample_volume(p);
                    n++;
                    if (hybrid_crossed(iso_v, v)) {
                        hybrid_surfaces(r, iso_t, iso_v, t, v, acc);
                        behind = true;
                        if (acc.a >= march.z) {
                            samples = n;
                            t_opaque = t;
                            return acc;
                        }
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
        if (BLEND == 1u) {
            mx = max(mx, sample_brick(b, p));
            continue;
        }
        if (BLEND == 2u) {
            float v = sample_brick(b, p);
            if ((v >= iso.x) != (iso_v >= iso.x)) {
                // The bracket starts at the previous grid point at the
                // latest: everything between it and iso_t is crossing-free.
                float ta = max(iso_t, t - h);
                float va = ta == iso_t ? iso_v : sample_volume(r.o + dir * ta);
                return iso_finish(r, ta, va, t, v, n, samples, t_opaque);
            }
            iso_t = t;
            iso_v = v;
            iso_pending = true;
            continue;
        }
        if (BLEND == 3u) {
            float v = sample_brick(b, p);
            if (hybrid_crossed(iso_v, v)) {
                // As for BLEND 2: nothing crosses between iso_t and t - h.
                float ta = max(iso_t, t - h);
                float va = ta == iso_t ? iso_v : sample_volume(r.o + dir * ta);
                hybrid_surfaces(r, ta, va, t, v, acc);
                behind = true;
            }
            iso_t = t;
            iso_v = v;
            iso_pending = true;
            if (behind) {
                // Unshaded DVR behind the first crossing (the table's
                // opacities are corrected for the step).
                vec4 tf = tf_lookup(v);
                acc += (1.0 - acc.a) * vec4(tf.rgb * tf.a, tf.a);
            }
            if (acc.a >= march.z) {
                samples = n;
                t_opaque = t;
                return acc;
            }
            continue;
        }
        vec4 c;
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
        }
#endif
        if (c.a <= 0.0) continue;
        if (SHADING) {
            c.rgb = shade(c.rgb, c.a, gradient_brick(b, p), view);
        }
        acc += (1.0 - acc.a) * c;
        if (acc.a >= march.z) {
            samples = n;
            t_opaque = t;
            return acc;
        }
    }
    if (BLEND == 1u) {
        vec4 tf = n > 0u ? tf_lookup(mx) : vec4(0.0);
        acc = vec4(tf.rgb * tf.a, tf.a);
    }
    if (BLEND == 2u && iso_t < t_end) {
        // A crossing between the last evaluated point and the ray's end.
        float v = sample_volume(r.o + dir * t_end);
        if ((v >= iso.x) != (iso_v >= iso.x)) {
            return iso_finish(r, iso_t, iso_v, t_end, v, n, samples, t_opaque);
        }
    }
    if (BLEND == 3u && iso_t < t_end) {
        // Crossings between the last evaluated point and the ray's end.
        float v = sample_volume(r.o + dir * t_end);
        if (hybrid_crossed(iso_v, v)) {
            hybrid_surfaces(r, iso_t, iso_v, t_end, v, acc);
        }
    }
    samples = n;
    return acc;
}
