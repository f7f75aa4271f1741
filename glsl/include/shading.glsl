// Blinn-Phong on a volume sample (same formula as src/render/shading.rs):
// n = -grad/|grad| flipped toward the viewer (two-sided), colour c is the
// associated (premultiplied) sample colour with alpha a.
//   lit = I (c (ka + kd max(n.l, 0)) + ks a max(n.h, 0)^shininess [n.l > 0])
// A gradient below the threshold (spacing.w) has no direction: lit = I c (ka + kd).
vec3 shade(vec3 c, float a, vec3 grad, vec3 view) {
    float I = light_dir.w;
    float g = length(grad);
    if (g <= spacing.w) {
        return I * c * (light_k.x + light_k.y);
    }
    vec3 n = -grad / g;
    if (dot(n, view) < 0.0) n = -n;
    vec3 l = light_dir.xyz;
    float ndl = dot(n, l);
    float diff = max(ndl, 0.0);
    vec3 hv = l + view;
    // l == -view has no half vector: no highlight (the CPU twin does the same).
    float spec = (ndl > 0.0 && dot(hv, hv) > 1e-12) ? pow(max(dot(n, normalize(hv)), 0.0), light_k.w) : 0.0;
    return I * (c * (light_k.x + light_k.y * diff) + vec3(light_k.z * a * spec));
}
