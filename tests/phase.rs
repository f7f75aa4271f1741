//! Phase functions: the device twin (`glsl/include/phase.glsl`) against
//! the CPU model (`src/model/phase.rs`, whose unit tests check the
//! normalization, the mean cosines and the stability near |g| = 1).
//! Validation on.

use crate::common;

use rtvg::model::phase::PhaseFunction;

/// Relative difference per entry. Tolerance from f32: each asymmetry
/// arrives as its complement a = 1 - |g| rounded to f32 (2^-24 relative,
/// whatever |g|: near |g| = 1 too, where g itself in f32 would carry
/// 2^-24 / (1 - |g|), 1.3 % at 0.999999); mu = k / 32 is exact. The
/// numerator a (2 - a): 2 ulps on a's 1; the base a^2 + 2 (1 - a)(1 - m):
/// at most 3 (a^2 doubles a's error) plus 3 roundings; b sqrt(b): 1.5x
/// the base's 6 plus 2; the quotient and constant 2; Cornette-Shanks'
/// (1 + mu^2) / (2 + g^2): 4 more. About 20 ulps: bound 2^-24 x 24 per
/// entry, for every |g| up to the largest accepted (0.999999).
#[test]
fn device_phase_functions_equal_the_cpu_twin() {
    let gpu = common::gpu();
    let mut entries = Vec::new();
    let mut funcs = vec![PhaseFunction::Isotropic];
    for g in [
        -0.999999, -0.999, -0.6, -0.0, 0.0, 0.2, 0.76, 0.95, 0.999, 0.999999,
    ] {
        funcs.push(PhaseFunction::HenyeyGreenstein { g });
        funcs.push(PhaseFunction::CornetteShanks { g });
    }
    funcs.push(PhaseFunction::TwoTermHg {
        g1: 0.9,
        g2: -0.4,
        w: 0.8,
    });
    for p in &funcs {
        for k in 0..=64 {
            let mu = -1.0 + 2.0 * k as f64 / 64.0;
            entries.push((*p, mu));
        }
    }
    let dev = rtvg::bench::phase::phase_on_device(&gpu, &entries).unwrap();
    let mut worst = 0.0f64;
    for ((p, mu), d) in entries.iter().zip(&dev) {
        let c = p.eval(*mu);
        let rel = ((d - c) / c).abs();
        let bound = 2f64.powi(-24) * 24.0;
        worst = worst.max(rel);
        assert!(
            rel <= bound,
            "{p:?} at mu {mu}: device {d} cpu {c} (relative {rel:.2e} > {bound:.2e})"
        );
    }
    println!(
        "phase functions: {} entries, device vs CPU worst relative {worst:.2e}",
        entries.len()
    );
    common::finish(gpu);
}
