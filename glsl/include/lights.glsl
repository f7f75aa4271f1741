// The scattering model's lights (frame.glsl light_pos, light_rgb;
// src/model/scatter.rs LightSource::at).

// The direction toward light li from p and its irradiance factor (1, or
// 1 / r^2 for a point light; 0 at the light itself).
vec3 light_toward(int li, vec3 p, out float e) {
    vec4 lp = light_pos[li];
    e = 1.0;
    if (lp.w == 0.0) return lp.xyz;
    vec3 d = lp.xyz - p;
    float r2 = dot(d, d);
    if (!(r2 > 0.0)) {
        e = 0.0;
        return vec3(0.0, 0.0, 1.0);
    }
    e = 1.0 / r2;
    return d * inversesqrt(r2);
}
