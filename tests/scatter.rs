//! Volume illumination (src/model/scatter.rs): the CPU reference's single
//! scattering against closed forms, and the GPU (no shadows, shadow
//! volume) against the reference, with the validation layer on.

mod common;

use common::*;
use glam::DVec3;
use rtvg::model::phase::PhaseFunction;
use rtvg::model::scatter::{LightKind, LightSource, Scattering, Shadows};
use rtvg::reference::{ray_box, ReferenceOptions};
use rtvg::tf::{ControlPoint, TransferFunction};

/// One colour and opacity `a` (per voxel) at every value: with a constant
/// volume, a box of constant extinction.
fn constant_tf(color: [f64; 3], a: f64) -> TransferFunction {
    let cp = |value| ControlPoint {
        value,
        color,
        opacity: a,
    };
    TransferFunction::new(vec![cp(0.0), cp(1.0)]).unwrap()
}

/// Single scattering in a box of constant extinction s (per world unit)
/// and albedo rho, lit by a directional light of irradiance E arriving
/// along -z (toward = +z), seen along the pixel ray e + t d over its part
/// [a, b] inside the box. A point x of the box sees the light through
/// zmax - x.z of medium (the light's path runs along z, inside the box up
/// to its top face), so with T_eye = exp(-s (t - a)) the integrand
/// s rho E p(mu) exp(-s ((t - a) + zmax - z(t))) has an exponent linear in t:
///   L = s rho E p(mu) exp(-s (zmax - z(a))) (1 - exp(-k (b - a))) / k,
///   k = s (1 - d.z),  mu = -toward . (-d) = d.z,
/// alpha = 1 - exp(-s (b - a)).
fn slab_closed_form(
    eye: DVec3,
    d: DVec3,
    lo: DVec3,
    hi: DVec3,
    s: f64,
    rho: [f64; 3],
    e: f64,
    p: f64,
) -> [f64; 4] {
    let Some((t0, t1)) = ray_box(eye, d, lo, hi) else {
        return [0.0; 4];
    };
    let (a, b) = (t0.max(0.0), t1);
    let za = eye.z + a * d.z;
    let k = s * (1.0 - d.z);
    let len = b - a;
    // (1 - e^{-k len}) / k without cancellation for small k len.
    let integral = if k * len > 1e-6 {
        -(-k * len).exp_m1() / k
    } else {
        len * (1.0 - 0.5 * k * len)
    };
    let base = s * e * p * (-s * (hi.z - za)).exp() * integral;
    [
        rho[0] * base,
        rho[1] * base,
        rho[2] * base,
        -(-s * len).exp_m1(),
    ]
}

fn slab_scattering(g: f64) -> Scattering {
    Scattering {
        lights: vec![LightSource {
            kind: LightKind::Directional { toward: DVec3::Z },
            intensity: [3.0; 3],
        }],
        phase: PhaseFunction::HenyeyGreenstein { g },
        shadows: Shadows::Volume { cell: 2, step: 0.5 },
        ..Default::default()
    }
}

/// The reference (f64 midpoint rule along the view ray, f64 shadow rays)
/// against the closed form, lit from the camera's side (back-scattering,
/// mu ~ -1), from behind (forward, mu ~ 1), from the side (mu ~ 0) and
/// from 45 degrees behind, with HG g = 0.6 (the lecture's "Phase Function
/// Examples"). Tolerance: the constant box is sampled exactly (trilinear
/// of a constant, a constant TF), the shadow rays integrate a constant
/// extinction (exact), and the view integrand is s e^{-k t} times
/// constants, whose midpoint rule errs by at most (k h)^2 / 24 relative:
/// with s = 0.0305 per voxel, k <= 2 s and h = 1/16 voxel that is 6.1e-7;
/// 1e-6 relative to the brightest pixel leaves room for f64 rounding over
/// ~1000 samples (~1e-13) and nothing else.
#[test]
fn reference_single_scattering_matches_the_slab_closed_form() {
    let n = 24;
    let v = field_volume("slab", n, |_| 0.5);
    let (color, a) = ([0.8, 0.6, 0.4], 0.03);
    let tf = constant_tf(color, a);
    let s = -(1.0f64 - a).ln();
    let sc = slab_scattering(0.6);
    for el in [60.0, -60.0, 0.0, -45.0] {
        let cam = orbit(&v, 20.0, el);
        let mut st = settings(32, 32, 0.5);
        st.scattering = Some(sc.clone());
        let case = Case::new(&v, &tf, cam, st.clone());
        let r = case.reference(&ReferenceOptions {
            threads: 2,
            ..Default::default()
        });
        let mut worst: f64 = 0.0;
        let mut peak: f64 = 0.0;
        for y in 0..st.height {
            for x in 0..st.width {
                let d = cam.ray_dir(x as f64, y as f64, st.width, st.height);
                let mu = d.z;
                let want = slab_closed_form(
                    cam.eye,
                    d,
                    v.box_min(),
                    v.box_max(),
                    s,
                    color,
                    3.0,
                    sc.phase.eval(mu),
                );
                let got = r.pixels[(y * st.width + x) as usize];
                for c in 0..4 {
                    worst = worst.max((got[c] - want[c]).abs());
                    peak = peak.max(want[c].abs());
                }
            }
        }
        println!("slab lit along z, camera elevation {el:>5}: worst {worst:.2e} of peak {peak:.4}");
        assert!(peak > 1e-3, "the slab is lit");
        assert!(
            worst <= 1e-6 * peak,
            "worst {worst:.3e} > 1e-6 x {peak:.3e}"
        );
    }
}
