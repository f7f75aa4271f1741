//! Phase functions of the scattering model (lecture: "Henyey-Greenstein
//! Phase Function", "Phase Function Examples"): the probability density
//! p(cos theta) per steradian of light scattered by the angle theta from
//! its direction of travel, normalized so its integral over the sphere is
//! 1 (the lecture's 1/(4 pi) factor: isotropic scattering is 1/(4 pi)
//! everywhere). The GPU twin is `glsl/include/phase.glsl`.

use std::f64::consts::PI;

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PhaseFunction {
    /// 1 / (4 pi).
    Isotropic,
    /// Henyey-Greenstein: (1 - g^2) / (4 pi (1 + g^2 - 2 g mu)^(3/2)),
    /// g in (-1, 1) the mean cosine (forward scattering for g > 0).
    HenyeyGreenstein { g: f64 },
    /// w HG(g1) + (1 - w) HG(g2): a forward lobe and a back lobe (a
    /// Mie-like shape from two HG terms).
    TwoTermHg { g1: f64, g2: f64, w: f64 },
    /// Cornette-Shanks: 3 (1 - g^2) (1 + mu^2) / (8 pi (2 + g^2) (1 + g^2
    /// - 2 g mu)^(3/2)), HG's shape with Rayleigh's (1 + mu^2) factor, a
    /// Mie-like forward lobe that stays Rayleigh at g = 0.
    CornetteShanks { g: f64 },
}

/// The largest |g| accepted: HG's peak (1 + g) / (4 pi (1 - g)^2) is
/// 1.6e11 per steradian there, still finite in f32.
pub const MAX_ASYMMETRY: f64 = 0.999_999;

/// 1 + g^2 - 2 g mu written as (1 - |g|)^2 + 2 |g| (1 - sign(g) mu): a
/// sum of non-negative terms, so no cancellation at the peak (mu -> sign
/// g, |g| -> 1), where it is ~(1 - |g|)^2.
fn hg_base(g: f64, mu: f64) -> f64 {
    let a = 1.0 - g.abs();
    let m = if g < 0.0 { -mu } else { mu };
    a * a + 2.0 * g.abs() * (1.0 - m)
}

fn hg(g: f64, mu: f64) -> f64 {
    let b = hg_base(g, mu);
    (1.0 - g) * (1.0 + g) / (4.0 * PI * b * b.sqrt())
}

impl PhaseFunction {
    /// The density at cos theta = mu (clamped to [-1, 1]).
    pub fn eval(&self, mu: f64) -> f64 {
        let mu = mu.clamp(-1.0, 1.0);
        match *self {
            PhaseFunction::Isotropic => 1.0 / (4.0 * PI),
            PhaseFunction::HenyeyGreenstein { g } => hg(g, mu),
            PhaseFunction::TwoTermHg { g1, g2, w } => w * hg(g1, mu) + (1.0 - w) * hg(g2, mu),
            PhaseFunction::CornetteShanks { g } => {
                let b = hg_base(g, mu);
                3.0 * (1.0 - g) * (1.0 + g) * (1.0 + mu * mu)
                    / (8.0 * PI * (2.0 + g * g) * b * b.sqrt())
            }
        }
    }

    /// The mean cosine <mu> = 2 pi int p(mu) mu dmu in closed form: g for
    /// HG, w g1 + (1 - w) g2 for two terms, 3 g (4 + g^2) / (5 (2 + g^2))
    /// for Cornette-Shanks.
    pub fn mean_cosine(&self) -> f64 {
        match *self {
            PhaseFunction::Isotropic => 0.0,
            PhaseFunction::HenyeyGreenstein { g } => g,
            PhaseFunction::TwoTermHg { g1, g2, w } => w * g1 + (1.0 - w) * g2,
            PhaseFunction::CornetteShanks { g } => 3.0 * g * (4.0 + g * g) / (5.0 * (2.0 + g * g)),
        }
    }

    /// Checks the parameters: |g| <= MAX_ASYMMETRY, w in [0, 1], finite.
    pub fn validate(&self) -> Result<(), String> {
        let g_ok = |g: f64| g.is_finite() && g.abs() <= MAX_ASYMMETRY;
        let bad_g = |g: f64| format!("g = {g} must lie in [-{MAX_ASYMMETRY}, {MAX_ASYMMETRY}]");
        match *self {
            PhaseFunction::Isotropic => Ok(()),
            PhaseFunction::HenyeyGreenstein { g } | PhaseFunction::CornetteShanks { g } => {
                if g_ok(g) {
                    Ok(())
                } else {
                    Err(bad_g(g))
                }
            }
            PhaseFunction::TwoTermHg { g1, g2, w } => {
                if !g_ok(g1) {
                    Err(bad_g(g1))
                } else if !g_ok(g2) {
                    Err(bad_g(g2))
                } else if !(w.is_finite() && (0.0..=1.0).contains(&w)) {
                    Err(format!("w = {w} must lie in [0, 1]"))
                } else {
                    Ok(())
                }
            }
        }
    }

    /// The GPU twin's encoding: kind (0 isotropic, 1 HG, 2 two-term HG, 3
    /// Cornette-Shanks) and (c or c1, c2, w), each asymmetry g as its
    /// complement c = sign(g) (1 - |g|) computed here in f64: rounded to
    /// f32, c keeps 2^-24 relative precision of 1 - |g| (g itself in f32
    /// would lose it near |g| = 1; `glsl/include/phase.glsl`).
    pub fn gpu_params(&self) -> (u32, [f64; 3]) {
        let c = |g: f64| {
            if g.is_sign_negative() {
                -(1.0 + g)
            } else {
                1.0 - g
            }
        };
        match *self {
            PhaseFunction::Isotropic => (0, [0.0; 3]),
            PhaseFunction::HenyeyGreenstein { g } => (1, [c(g), 0.0, 1.0]),
            PhaseFunction::TwoTermHg { g1, g2, w } => (2, [c(g1), c(g2), w]),
            PhaseFunction::CornetteShanks { g } => (3, [c(g), 0.0, 1.0]),
        }
    }
}

/// 2 pi int_{-1}^{1} f(mu) p(mu) dmu by composite Gauss-Legendre (8
/// points per panel) on panels that shrink geometrically toward mu = 1
/// and mu = -1, where the lobes of |g| -> 1 live (width ~(1 - |g|)^2).
pub fn integrate(p: &PhaseFunction, f: impl Fn(f64) -> f64) -> f64 {
    const X: [f64; 4] = [
        0.183_434_642_495_649_8,
        0.525_532_409_916_329,
        0.796_666_477_413_626_7,
        0.960_289_856_497_536_3,
    ];
    const W: [f64; 4] = [
        0.362_683_783_378_362,
        0.313_706_645_877_887_3,
        0.222_381_034_453_374_5,
        0.101_228_536_290_376_3,
    ];
    let panel = |a: f64, b: f64| -> f64 {
        let (c, h) = (0.5 * (a + b), 0.5 * (b - a));
        let mut s = 0.0;
        for k in 0..4 {
            for sgn in [-1.0, 1.0] {
                let mu = c + sgn * h * X[k];
                s += W[k] * f(mu) * p.eval(mu);
            }
        }
        s * h
    };
    // Breakpoints: 1 - 2^-k and -1 + 2^-k for k = 1..60, and 0.
    let mut pts = vec![-1.0, 0.0, 1.0];
    for k in 1..=60 {
        let e = 0.5f64.powi(k);
        pts.push(1.0 - e);
        pts.push(-1.0 + e);
    }
    pts.sort_by(|a, b| a.total_cmp(b));
    pts.dedup();
    let mut total = 0.0;
    for w in pts.windows(2) {
        // Each panel split in 4 for the smooth middle.
        let n = 4;
        for i in 0..n {
            let a = w[0] + (w[1] - w[0]) * i as f64 / n as f64;
            let b = w[0] + (w[1] - w[0]) * (i + 1) as f64 / n as f64;
            total += panel(a, b);
        }
    }
    2.0 * PI * total
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cases() -> Vec<PhaseFunction> {
        let mut v = vec![PhaseFunction::Isotropic];
        for g in [-0.999, -0.9, -0.5, 0.0, 0.3, 0.7, 0.95, 0.999, 0.99999] {
            v.push(PhaseFunction::HenyeyGreenstein { g });
            v.push(PhaseFunction::CornetteShanks { g });
        }
        v.push(PhaseFunction::TwoTermHg {
            g1: 0.9,
            g2: -0.4,
            w: 0.8,
        });
        v.push(PhaseFunction::TwoTermHg {
            g1: 0.999,
            g2: -0.999,
            w: 0.5,
        });
        v
    }

    /// Each density integrates to 1 over the sphere and its mean cosine is
    /// the closed form (g for HG), to the quadrature's accuracy (Gauss 8
    /// per panel on geometrically graded panels: ~1e-12 here).
    #[test]
    fn normalized_with_the_stated_mean_cosine() {
        for p in cases() {
            p.validate().unwrap();
            let norm = integrate(&p, |_| 1.0);
            let mean = integrate(&p, |mu| mu);
            assert!((norm - 1.0).abs() < 1e-9, "{p:?}: integral {norm}");
            assert!(
                (mean - p.mean_cosine()).abs() < 1e-9,
                "{p:?}: mean cosine {mean} vs {}",
                p.mean_cosine()
            );
        }
    }

    /// g = 0 is isotropic exactly; HG at the forward peak matches
    /// (1 + g) / (4 pi (1 - g)^2) to rounding as |g| -> 1 (the naive 1 + g^2
    /// - 2 g would cancel to 0 at g = 1 - 1e-6); finite everywhere.
    #[test]
    fn stable_at_zero_and_near_one() {
        let iso = 1.0 / (4.0 * PI);
        for mu in [-1.0, -0.3, 0.0, 0.5, 1.0] {
            assert_eq!(PhaseFunction::HenyeyGreenstein { g: 0.0 }.eval(mu), iso);
        }
        for g in [0.9, 0.999, 0.99999, MAX_ASYMMETRY] {
            let p = PhaseFunction::HenyeyGreenstein { g }.eval(1.0);
            let want = (1.0 + g) / (4.0 * PI * (1.0 - g) * (1.0 - g));
            assert!(((p - want) / want).abs() < 1e-12, "g {g}: {p} vs {want}");
            let back = PhaseFunction::HenyeyGreenstein { g: -g }.eval(-1.0);
            assert!(((back - want) / want).abs() < 1e-12, "g {}: {back}", -g);
            for mu in [-1.0, 0.0, 1.0] {
                assert!(PhaseFunction::CornetteShanks { g }.eval(mu).is_finite());
            }
        }
        assert!(PhaseFunction::HenyeyGreenstein { g: 1.0 }
            .validate()
            .is_err());
        assert!(PhaseFunction::TwoTermHg {
            g1: 0.5,
            g2: 0.2,
            w: 1.5
        }
        .validate()
        .is_err());
        assert!(PhaseFunction::HenyeyGreenstein { g: f64::NAN }
            .validate()
            .is_err());
    }
}
