//! Phase functions: the device twin (`glsl/include/phase.glsl`) against
//! the CPU model (`src/model/phase.rs`, whose unit tests check the
//! normalization, the mean cosines and the stability near |g| = 1).
//! Validation on.

use crate::common;

use rtvg::model::phase::PhaseFunction;

/// Relative difference per entry. Tolerance from f32: the parameters
/// round to 2^-24 relative, so 1 - g carries 2^-24 / (1 - |g|) relative
/// error and the density, ~(1 - g)^-2 at the peak (two such factors and a
/// 3/2 power of the base), about 4 2^-24 / (1 - |g|); the arithmetic adds
/// a few ulps (~8 2^-24). Bound: 2^-24 (16 + 4 / (1 - |g|max)) per entry.
#[test]
fn device_phase_functions_equal_the_cpu_twin() {
    let gpu = common::gpu();
    let mut entries = Vec::new();
    let mut funcs = vec![PhaseFunction::Isotropic];
    for g in [-0.999, -0.6, 0.0, 0.2, 0.76, 0.95, 0.999] {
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
        let gmax = match *p {
            PhaseFunction::Isotropic => 0.0,
            PhaseFunction::HenyeyGreenstein { g } | PhaseFunction::CornetteShanks { g } => g.abs(),
            PhaseFunction::TwoTermHg { g1, g2, .. } => g1.abs().max(g2.abs()),
        };
        let rel = ((d - c) / c).abs();
        let bound = 2f64.powi(-24) * (16.0 + 4.0 / (1.0 - gmax));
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
