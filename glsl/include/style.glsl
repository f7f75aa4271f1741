// Style transfer functions [Bruckner & Groeller 07] for DVR and hybrid
// frames (lecture: "Style Transfer Functions", "Style Contours",
// "Implementation"), the GPU twin of src/model/illustrate.rs StyleTf and
// style_lookup_position. The lecture's three textures: the TF table
// (tf.glsl) holds in .r each entry's node coordinate (node index plus the
// fraction toward the next node) beside its opacity in .a; StyleIndex maps
// nodes to layers; StyleMaps holds the layers (lit sphere maps, style_tf.y
// pixels a side). Storage buffers, interpolated by hand as the TF tables
// are (exact weights). Parameters: the frame block's style_tf (x: nodes,
// 0 off; y: layer edge; z: the gradient magnitude of a full-normal lookup,
// uploaded units per smallest voxel spacing; w: contour thickness in
// pixels, 0 off). Needs volume.glsl, illustrate.glsl.

layout(std430, set = 2, binding = 8) readonly buffer StyleIndex { vec4 style_index[]; };
layout(std430, set = 2, binding = 9) readonly buffer StyleMaps { vec4 style_maps[]; };

vec3 style_layer_lookup(int layer, vec2 ne) {
    ivec2 i;
    vec2 f;
    sphere_map_taps(ne, style_tf.y, i, f);
    int w = int(style_tf.y);
    int base = layer * w * w + i.y * w + i.x;
    vec3 a = style_maps[base].rgb, b = style_maps[base + 1].rgb;
    vec3 c = style_maps[base + w].rgb, d = style_maps[base + w + 1].rgb;
    return mix(mix(a, b, f.x), mix(c, d, f.x), f.y);
}

// The layers of nodes floor(f) and floor(f) + 1 at lookup position pos,
// mixed by the fraction.
vec3 style_blend(float f, vec2 pos) {
    int m = int(style_tf.x);
    f = clamp(f, 0.0, float(m - 1));
    int i = min(int(floor(f)), m - 1);
    int j = min(i + 1, m - 1);
    float t = f - float(i);
    int la = int(style_index[i].x), lb = int(style_index[j].x);
    vec3 a = style_layer_lookup(la, pos);
    // One style (a sphere map alone, beyond the end nodes, nodes sharing
    // a layer): one lookup.
    if (la == lb || t == 0.0) return a;
    return mix(a, style_layer_lookup(lb, pos), t);
}

// The lookup position of gradient g (uploaded units per smallest spacing)
// at world point p seen along `view` (toward the eye); with `contour`,
// pushed toward the rim by the view-curvature estimate from g_prev, the
// gradient one step (march.x) back along the ray.
vec2 style_position(vec3 g, vec3 g_prev, bool contour, vec3 view, vec3 p) {
    float gl = length(g);
    if (!(gl > spacing.w)) return vec2(0.0);
    vec3 n = -g / gl;
    if (dot(n, view) < 0.0) n = -n;
    float w = min(1.0, gl / style_tf.z);
    vec2 pos = w * vec2(dot(n, normalize(cam_right.xyz)), dot(n, normalize(cam_up.xyz)));
    if (!contour) return pos;
    // The angle between the two gradients over the step (per world unit);
    // atan(|a x b|, a.b) keeps small angles exact.
    float cr = length(cross(g_prev, g));
    float d = dot(g_prev, g);
    float kv = (cr == 0.0 && d == 0.0) ? 0.0 : atan(cr, d) / march.x;
    // World units per pixel at p.
    float footprint = lod.x * dot(p - eye.xyz, cam_forward.xyz);
    float k = clamp(style_tf.w * footprint * kv, 0.0, 1.0);
    float s = sqrt(k * (2.0 - k));
    float ndv = abs(dot(n, view));
    float r = length(pos);
    if (!(s > 0.0) || ndv > s || r == 0.0) return pos;
    float delta = 1.0 - min(1.0, (s - ndv) / s);
    float r2 = delta > 0.0 ? min(1.0, r / delta) : 1.0;
    return pos * (r2 / r);
}

// Style contours: the gradient at the last sample that computed one (its
// grid index), reused when it is the previous grid point.
vec3 style_g_prev = vec3(0.0);
float style_k_prev = -2.0;

// A DVR sample's style colour: sample index ks (grid), node coordinate f,
// brick b holding p, ray direction dir.
vec3 style_sample(Brick b, vec3 p, vec3 dir, float ks, float f) {
    vec3 g = gradient_brick(b, p);
    bool contour = style_tf.w > 0.0;
    vec3 gp = vec3(0.0);
    if (contour) {
        if (style_k_prev == ks - 1.0) {
            gp = style_g_prev;
        } else {
            vec3 q = clamp(p - dir * march.x, box_min.xyz, box_max.xyz);
            gp = gradient_brick(brick_at(q), q);
        }
        style_g_prev = g;
        style_k_prev = ks;
    }
    return style_blend(f, style_position(g, gp, contour, -dir, p));
}
