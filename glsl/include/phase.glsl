// Phase functions of the scattering model, the GPU twin of
// src/model/phase.rs (see there for the formulas and the normalization:
// densities per steradian integrating to 1 over the sphere). kind: 0
// isotropic, 1 Henyey-Greenstein (g = q.x), 2 two-term HG (q.x g1, q.y
// g2, q.z w), 3 Cornette-Shanks (g = q.x).

const float PHASE_INV_4PI = 0.0795774715459476679;

// 1 + g^2 - 2 g mu as (1 - |g|)^2 + 2 |g| (1 - sign(g) mu): non-negative
// terms, no cancellation at the peak (mu -> sign g, |g| -> 1).
float hg_base(float g, float mu) {
    float a = 1.0 - abs(g);
    float m = g < 0.0 ? -mu : mu;
    return a * a + 2.0 * abs(g) * (1.0 - m);
}

float phase_hg(float g, float mu) {
    float b = hg_base(g, mu);
    return (1.0 - g) * (1.0 + g) * PHASE_INV_4PI / (b * sqrt(b));
}

float phase_eval(uint kind, vec3 q, float mu) {
    mu = clamp(mu, -1.0, 1.0);
    if (kind == 1u) return phase_hg(q.x, mu);
    if (kind == 2u) return q.z * phase_hg(q.x, mu) + (1.0 - q.z) * phase_hg(q.y, mu);
    if (kind == 3u) {
        float g = q.x;
        float b = hg_base(g, mu);
        return 1.5 * (1.0 - g) * (1.0 + g) * (1.0 + mu * mu) * PHASE_INV_4PI
            / ((2.0 + g * g) * b * sqrt(b));
    }
    return PHASE_INV_4PI;
}
