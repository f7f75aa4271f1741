// 1D transfer function table (colour + opacity per data value; for DVR the
// opacities are already corrected for the step, 1 - (1 - a)^(h / unit)) and
// the pre-integrated table, both in storage buffers and interpolated by hand
// (exact weights). Same model as src/tf/mod.rs.

layout(std430, set = 2, binding = 0) readonly buffer TfTable { vec4 tf_table[]; };
#ifdef PREINT
layout(std430, set = 2, binding = 1) readonly buffer PreTable { vec4 pre_table[]; };
#endif

// Table coordinate in [0, n-1] of raw value `raw` for a table of n entries.
float tf_coord(float raw, float n) {
    return clamp(tf_map.x * raw + tf_map.y, 0.0, 1.0) * (n - 1.0);
}

vec4 tf_lookup(float raw) {
    float n = float(dims.w);
    float x = tf_coord(raw, n);
    int i = min(int(x), dims.w - 2);
    return mix(tf_table[i], tf_table[i + 1], x - float(i));
}

#ifdef PREINT
// Pre-integrated segment (front value sf, back value sb): associated colour and alpha.
vec4 preint_lookup(float sf, float sb) {
    float n = post.z;
    int ni = int(n);
    float x = tf_coord(sf, n);
    float y = tf_coord(sb, n);
    int i = min(int(x), ni - 2);
    int j = min(int(y), ni - 2);
    float fx = x - float(i);
    float fy = y - float(j);
    vec4 a = mix(pre_table[j * ni + i], pre_table[j * ni + i + 1], fx);
    vec4 b = mix(pre_table[(j + 1) * ni + i], pre_table[(j + 1) * ni + i + 1], fx);
    return mix(a, b, fy);
}
#endif
