// Phase functions of the scattering model, the GPU twin of
// src/model/phase.rs (see there for the formulas and the normalization:
// densities per steradian integrating to 1 over the sphere). kind: 0
// isotropic, 1 Henyey-Greenstein (q.x), 2 two-term HG (q.x, q.y for the
// two lobes, q.z w), 3 Cornette-Shanks (q.x). Each asymmetry g arrives as
// its complement c = sign(g) (1 - |g|), computed in f64 on the CPU
// (`PhaseFunction::gpu_params`): g itself rounded to f32 would put
// 1 - |g| off by 2^-24 / (1 - |g|) relative (1.3 % at |g| = 0.999999).

const float PHASE_INV_4PI = 0.0795774715459476679;

// 1 + g^2 - 2 g mu as (1 - |g|)^2 + 2 |g| (1 - sign(g) mu): non-negative
// terms, no cancellation at the peak (mu -> sign g, |g| -> 1).
float hg_base(float c, float mu) {
    float a = abs(c);
    float m = c < 0.0 ? -mu : mu;
    return a * a + 2.0 * (1.0 - a) * (1.0 - m);
}

// (1 - g^2) = (1 - |g|)(1 + |g|) = a (2 - a).
float phase_hg(float c, float mu) {
    float a = abs(c);
    float b = hg_base(c, mu);
    return a * (2.0 - a) * PHASE_INV_4PI / (b * sqrt(b));
}

float phase_eval(uint kind, vec3 q, float mu) {
    mu = clamp(mu, -1.0, 1.0);
    if (kind == 1u) return phase_hg(q.x, mu);
    if (kind == 2u) return q.z * phase_hg(q.x, mu) + (1.0 - q.z) * phase_hg(q.y, mu);
    if (kind == 3u) {
        float a = abs(q.x);
        float b = hg_base(q.x, mu);
        float g = 1.0 - a;
        return 1.5 * a * (2.0 - a) * (1.0 + mu * mu) * PHASE_INV_4PI
            / ((2.0 + g * g) * b * sqrt(b));
    }
    return PHASE_INV_4PI;
}
