// Illustrative styles of the deferred shading pass, the GPU twin of
// src/model/illustrate.rs (see there for the formulas and their sources):
// curvature colour maps, tone shading, thickness-controlled contours.
// Parameters: the frame block's style, style_range, contour_color,
// tone_warm, tone_cool (frame.glsl).

// Measure style.x (1 k1, 2 k2, 3 mean, 4 Gaussian, 5 curvedness, 6 shape
// index) of k1 >= k2.
float curvature_measure(uint m, float k1, float k2) {
    if (m == 1u) return k1;
    if (m == 2u) return k2;
    if (m == 3u) return 0.5 * (k1 + k2);
    if (m == 4u) return k1 * k2;
    if (m == 5u) return sqrt(0.5 * (k1 * k1 + k2 * k2));
    // atan(0, 0) is undefined in GLSL: a plane's shape index is 0.
    if (k1 == 0.0 && k2 == 0.0) return 0.0;
    return 0.63661977236 * atan(k1 + k2, k1 - k2);
}

// Euler's formula along the view's tangent part; false without one.
bool view_curvature(vec3 n, vec3 e1, float k1, float k2, vec3 view, out float kv) {
    vec3 w = view - dot(view, n) * n;
    float l2 = dot(w, w);
    kv = 0.0;
    if (l2 <= 1e-24) return false;
    float c = dot(w, e1);
    float c2 = min(c * c / l2, 1.0);
    kv = k1 * c2 + k2 * (1.0 - c2);
    return true;
}

// style.y: 1 Kindlmann (style.z pixels), 2 plain (|n.v| <= style.z).
bool on_contour(float ndv, bool has_kv, float kv, float footprint) {
    if (style.y == 2.0) return ndv <= style.z;
    if (!has_kv || !(kv > 0.0)) return false;
    float tk = min(style.z * footprint * kv, 1.0);
    return ndv <= sqrt(tk * (2.0 - tk));
}

// Gooch tone shading of colour c (no highlight).
vec3 tone_shade(vec3 c, vec3 n, vec3 view) {
    if (dot(n, view) < 0.0) n = -n;
    float s = 0.5 * (1.0 + dot(n, light_dir.xyz));
    vec3 cool = tone_cool.rgb + tone_cool.w * c;  // w: alpha
    vec3 warm = tone_warm.rgb + tone_warm.w * c;  // w: beta
    return light_dir.w * (s * warm + (1.0 - s) * cool);
}

// A lit sphere map's bilinear taps at eye-space normal (nx, ny) for a map
// n pixels a side: the top-left texel i and the weights f (pixel-centred,
// clamped; src/model/illustrate.rs SphereMap::lookup).
void sphere_map_taps(vec2 ne, float n, out ivec2 i, out vec2 f) {
    vec2 x = clamp(vec2(0.5 + 0.5 * ne.x, 0.5 - 0.5 * ne.y) * n - 0.5, 0.0, n - 1.0);
    if (isnan(x.x)) x.x = 0.0;
    if (isnan(x.y)) x.y = 0.0;
    i = min(ivec2(floor(x)), ivec2(int(n) - 2));
    f = x - vec2(i);
}
