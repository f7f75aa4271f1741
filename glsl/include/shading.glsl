// Blinn-Phong (same formula as src/model/shading.rs), two-sided: the unit
// normal n is flipped toward the viewer; c is the associated (premultiplied)
// colour with alpha a; k = (ambient, diffuse, specular, shininess).
//   lit = I (c (ka + kd max(n.l, 0)) + ks a max(n.h, 0)^shininess [n.l > 0])
vec3 blinn_phong(vec3 c, float a, vec3 n, vec3 view, vec4 k) {
    float I = light_dir.w;
    if (dot(n, view) < 0.0) n = -n;
    vec3 l = light_dir.xyz;
    float ndl = dot(n, l);
    float diff = max(ndl, 0.0);
    vec3 hv = l + view;
    // l == -view has no half vector: no highlight (the CPU twin does the same).
    float spec = (ndl > 0.0 && dot(hv, hv) > 1e-12) ? pow(max(dot(n, normalize(hv)), 0.0), k.w) : 0.0;
    return I * (c * (k.x + k.y * diff) + vec3(k.z * a * spec));
}

// A volume sample: n = -grad/|grad|; a gradient below the threshold
// (spacing.w) has no direction: lit = I c (ka + kd).
vec3 shade(vec3 c, float a, vec3 grad, vec3 view) {
    float g = length(grad);
    if (g <= spacing.w) {
        return light_dir.w * c * (light_k.x + light_k.y);
    }
    return blinn_phong(c, a, -grad / g, view, light_k);
}
