// The extinction table of the light passes (src/render/light.rs
// extinction_table): sigma_t per world unit at the TF table's entries
// (tf::extinction in f64), interpolated linearly; set 2, binding 0.
layout(std430, set = 2, binding = 0) readonly buffer Extinction { float extinction_table[]; };

// sigma_t at raw value v.
float extinction_at(float raw) {
    float n = shadow_march.z;
    float x = clamp(tf_map.x * raw + tf_map.y, 0.0, 1.0) * (n - 1.0);
    int i = min(int(x), int(n) - 2);
    return mix(extinction_table[i], extinction_table[i + 1], x - float(i));
}
