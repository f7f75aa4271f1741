#version 460
// variants: LIT
// Deferred isosurface pipeline, stage 3 (lecture: "Pipeline Stages #3"):
// lights the hits from the curvature pass's images, over the unshaded
// surface colour the intersection pass left in the compositing buffer:
// Blinn-Phong, or the styles of glsl/include/illustrate.glsl (a curvature
// colour map replacing the surface colour, tone shading instead of
// Blinn-Phong, contours over both, the curvature flow's texture over
// all). Hits without a normal (zero gradient)
// get the one-pass caster's rule: lit = I c (ka + kd), and no style.
// LIT (an isosurface lit through deep shadow maps, RenderSettings::
// iso_lit): the one-pass caster's iso_lit (glsl/include/scatter.glsl)
// with the curvature pass's normal: Blinn-Phong per scattering light, its
// diffuse and specular terms times the map's transmittance at the hit
// offset along the normal, the [light] ambient term unshadowed (a hit
// without a normal: the ambient term alone).
layout(local_size_x = 8, local_size_y = 8) in;

#include "frame.glsl"
#include "shading.glsl"
#include "pixel_ray.glsl"
#include "illustrate.glsl"

layout(set = 2, binding = 0, rgba32f) readonly uniform image2D hit_image;
layout(set = 2, binding = 1, rgba32f) readonly uniform image2D normal_image;
layout(set = 2, binding = 2, rgba32f) uniform image2D compositing_buffer;
layout(set = 2, binding = 3, rgba32f) readonly uniform image2D direction_image;
// The curvature colour map (style.x > 0; style_range.z entries of linear
// RGB); otherwise the TF table is bound here and not read.
layout(std430, set = 2, binding = 4) readonly buffer CurvatureTable { vec4 curvature_table[]; };
// The 2D curvature TF (curvature_tf.x > 0; row-major RGBA from (-K, -K));
// otherwise the TF table fills the binding.
layout(std430, set = 2, binding = 5) readonly buffer CurvatureTf { vec4 curvature_tf_table[]; };

// The lit sphere map (sphere_map.x > 0; row-major RGB from the top left);
// otherwise the TF table fills the binding.
layout(std430, set = 2, binding = 6) readonly buffer SphereMap { vec4 sphere_map_table[]; };
// The curvature flow's texture in .x (flow.x > 0; glsl/deferred/flow.comp);
// otherwise the hit image fills the binding.
layout(set = 2, binding = 7, rgba32f) readonly uniform image2D flow_image;

#ifdef LIT
#include "lights.glsl"
layout(std430, set = 2, binding = 8) readonly buffer DsmIndex { uint dsm_index[]; };
layout(std430, set = 2, binding = 9) readonly buffer DsmNodes { float dsm_nodes[]; };
#define DSM_WORD(i) dsm_index[i]
#define DSM_NODE(i) dsm_nodes[i]
#include "dsm.glsl"

vec3 dsm_lit(vec3 c, float a, vec3 n, vec3 view, vec3 p) {
    vec4 k = light_k;
    vec3 lin = c * (k.x * light_dir.w);
    if (dot(n, view) < 0.0) n = -n;
    for (int i = 0; i < int(scatter.x); i++) {
        float e;
        vec3 l = light_toward(i, p, e);
        float ndl = dot(n, l);
        if (!(ndl > 0.0)) continue;
        float t = dsm_transmittance(i, p + n * shadow_march.w);
        vec3 hv = l + view;
        float spec = dot(hv, hv) > 1e-12 ? pow(max(dot(n, normalize(hv)), 0.0), k.w) : 0.0;
        lin += (e * t) * light_rgb[i].rgb * (c * (k.y * ndl) + vec3(k.z * a * spec));
    }
    return lin;
}
#endif

// Bilinear at eye-space normal (nx, ny), pixel-centred, clamped
// (src/model/illustrate.rs SphereMap::lookup).
vec3 sphere_map_lookup(vec2 ne) {
    ivec2 i;
    vec2 f;
    sphere_map_taps(ne, sphere_map.y, i, f);
    int w = int(sphere_map.y);
    vec3 a = sphere_map_table[i.y * w + i.x].rgb, b = sphere_map_table[i.y * w + i.x + 1].rgb;
    vec3 c = sphere_map_table[(i.y + 1) * w + i.x].rgb, d = sphere_map_table[(i.y + 1) * w + i.x + 1].rgb;
    return mix(mix(a, b, f.x), mix(c, d, f.x), f.y);
}

vec4 curvature_tf_at(int x, int y) {
    int w = int(curvature_tf.z), h = int(curvature_tf.w);
    return curvature_tf_table[min(y, h - 1) * w + min(x, w - 1)];
}

// Bilinear over the table, clamped (src/model/illustrate.rs lookup).
vec4 curvature_tf_lookup(float k1, float k2) {
    float K = curvature_tf.y;
    vec2 t = clamp((vec2(k1, k2) + K) / (2.0 * K), 0.0, 1.0);
    if (isnan(t.x)) t.x = 0.5;
    if (isnan(t.y)) t.y = 0.5;
    vec2 x = t * (curvature_tf.zw - 1.0);
    ivec2 i = min(ivec2(floor(x)), max(ivec2(curvature_tf.zw) - 2, ivec2(0)));
    vec2 f = min(x - vec2(i), vec2(1.0));
    vec4 lo = mix(curvature_tf_at(i.x, i.y), curvature_tf_at(i.x + 1, i.y), f.x);
    vec4 hi = mix(curvature_tf_at(i.x, i.y + 1), curvature_tf_at(i.x + 1, i.y + 1), f.x);
    return mix(lo, hi, f.y);
}

vec3 curvature_color(float m) {
    float n = style_range.z;
    float t = clamp((m - style_range.x) / (style_range.y - style_range.x), 0.0, 1.0);
    if (isnan(t)) t = 0.0;
    float x = t * (n - 1.0);
    int i = min(int(floor(x)), int(n) - 2);
    float f = x - float(i);
    return mix(curvature_table[i].rgb, curvature_table[i + 1].rgb, f);
}

void main() {
    uvec2 px = gl_GlobalInvocationID.xy;
    if (px.x >= size.x || px.y >= size.y) return;
    vec4 hit = imageLoad(hit_image, ivec2(px));
    if (hit.w == 0.0) return;
    vec4 c = imageLoad(compositing_buffer, ivec2(px));
    vec4 nk = imageLoad(normal_image, ivec2(px));
    vec3 n = nk.xyz;
    vec3 view = -pixel_ray(vec2(px) + 0.5).dir;
    bool has_n = dot(n, n) > 0.0;
    vec3 base = c.rgb;
    vec4 dk = vec4(0.0);
    if (has_n && (style.x > 0.0 || style.y > 0.0 || curvature_tf.x > 0.0)) dk = imageLoad(direction_image, ivec2(px));
    if (has_n && style.x > 0.0) base = c.a * curvature_color(curvature_measure(uint(style.x), nk.w, dk.w));
    vec3 lit;
#ifdef LIT
    lit = has_n ? dsm_lit(base, c.a, n, view, hit.xyz) : base * (light_k.x * light_dir.w);
    imageStore(compositing_buffer, ivec2(px), vec4(lit, c.a));
    return;
#endif
    if (style_range.w > 0.0) {
        lit = base;  // shading off: the styles' colours unlit
    } else if (!has_n) {
        lit = light_dir.w * base * (light_k.x + light_k.y);
    } else if (sphere_map.x > 0.0) {
        vec3 nv = dot(n, view) < 0.0 ? -n : n;
        lit = c.a * sphere_map_lookup(vec2(dot(nv, normalize(cam_right.xyz)), dot(nv, normalize(cam_up.xyz))));
    } else if (style.w > 0.0) {
        lit = c.a * tone_shade(base, n, view);
    } else {
        lit = blinn_phong(base, c.a, n, view, light_k);
    }
    if (has_n && curvature_tf.x > 0.0) {
        vec4 t = curvature_tf_lookup(nk.w, dk.w);
        lit = mix(lit, c.a * t.rgb, t.a);
    }
    if (has_n && style.y > 0.0) {
        float kv;
        bool has_kv = view_curvature(n, dk.xyz, nk.w, dk.w, view, kv);
        // World units per pixel at the hit: the footprint per unit of
        // depth along the view axis times the depth.
        float footprint = lod.x * dot(hit.xyz - eye.xyz, cam_forward.xyz);
        if (on_contour(abs(dot(n, view)), has_kv, kv, footprint)) lit = c.a * contour_color.rgb;
    }
    if (flow.x > 0.0) {
        // Curvature flow over everything (src/model/illustrate.rs CurvatureFlow::factor).
        float f = imageLoad(flow_image, ivec2(px)).x;
        lit *= 2.0 * clamp(0.5 + flow_shade.x * (f - 0.5), 0.0, 1.0);
    }
    imageStore(compositing_buffer, ivec2(px), vec4(lit, c.a));
}
