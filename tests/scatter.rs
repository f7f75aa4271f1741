//! Volume illumination (src/model/scatter.rs): the CPU reference's single
//! scattering against closed forms, and the GPU (no shadows, shadow
//! volume) against the reference, with the validation layer on.

use crate::common;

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

/// Single scattering in a sphere of constant extinction s (radius r,
/// centred at the origin), albedo rho, lit by a directional light of
/// irradiance e toward +z, along the pixel ray eye + t d: a point x
/// inside sees the light through the chord c(x) = -x.z + sqrt(r^2 -
/// x.x^2 - x.y^2) (analytic), so
///   L = s rho e p(mu) integral over [t1, t2] of exp(-s (t - t1) - s c(x(t))) dt,
///   alpha = 1 - exp(-s (t2 - t1)),
/// the integral by composite Simpson over 20000 panels (the integrand is
/// smooth inside; at the terminator c has a square-root endpoint, whose
/// share of the panel error is ~ s h^1.5 ~ 1e-6 relative).
fn sphere_closed_form(eye: DVec3, d: DVec3, r: f64, s: f64, e: f64, p: f64) -> (f64, f64) {
    let b = eye.dot(d);
    let disc = b * b - (eye.length_squared() - r * r);
    if disc <= 0.0 {
        return (0.0, 0.0);
    }
    let (t1, t2) = (-b - disc.sqrt(), -b + disc.sqrt());
    let f = |t: f64| {
        let x = eye + d * t;
        let c = -x.z + (r * r - x.x * x.x - x.y * x.y).max(0.0).sqrt();
        (-s * (t - t1) - s * c).exp()
    };
    let n = 20000;
    let h = (t2 - t1) / n as f64;
    let mut acc = f(t1) + f(t2);
    for k in 1..n {
        acc += f(t1 + k as f64 * h) * if k % 2 == 1 { 4.0 } else { 2.0 };
    }
    (s * e * p * acc * h / 3.0, -(-s * (t2 - t1)).exp_m1())
}

/// The reference against the sphere's closed form (the analytic distance
/// field of a generated sphere, FieldSource::Analytic, a TF of constant
/// opacity inside and none outside), lit from behind the camera, from
/// behind the sphere and from 45 degrees (HG g = 0.6): a curved boundary
/// for the view and the shadow rays, where the slab's was flat. The
/// boundary is a jump of the integrand, which the midpoint rule samples to
/// within half a segment: the view ray's entry and exit err by at most
/// (h / 2) s rho e p(mu) each (h = 1/16 voxel), alpha by (h / 2) s each;
/// a shadow ray's optical depth by (h_s / 2) s at its exit (h_s = 1/4
/// voxel), so its transmittance relatively by that, over a view path of
/// optical depth at most s (t2 - t1) times the same constants. The test
/// bounds each pixel by that sum (plus 1e-6 of the peak for the closed
/// form's quadrature) and prints the worst ratio.
#[test]
fn reference_single_scattering_matches_the_sphere_closed_form() {
    let v = sdf(rtvg::volume::GeneratedKind::Sphere { radius: 0.6 }, 32);
    let r = 0.6 * 16.0;
    let (color, a) = ([0.8, 0.6, 0.4], 0.05);
    let cp = |value, opacity| ControlPoint {
        value,
        color,
        opacity,
    };
    let tf = TransferFunction::new(vec![cp(-2.0, a), cp(-1e-9, a), cp(1e-9, 0.0), cp(2.0, 0.0)])
        .unwrap();
    let s = -(1.0f64 - a).ln();
    let sc = slab_scattering(0.6);
    let (h, hs) = (1.0 / 16.0, 0.25);
    for (name, el) in [
        ("lit from behind the camera", 70.0),
        ("lit from behind the sphere", -70.0),
        ("lit from 45 degrees", 45.0),
    ] {
        // Framing the sphere (a 30-degree view, 15 % margin).
        let cam = rtvg::model::Camera::orbit(
            DVec3::ZERO,
            20.0,
            el,
            1.15 * r / 15f64.to_radians().sin(),
            30.0,
        );
        let mut st = settings(24, 24, 0.5);
        st.scattering = Some(sc.clone());
        let case = Case::new(&v, &tf, cam, st.clone());
        let rf = case.reference(&ReferenceOptions {
            field: rtvg::reference::FieldSource::Analytic,
            step: h,
            shadow_step: hs,
            threads: 2,
            ..Default::default()
        });
        let mut worst_ratio: f64 = 0.0;
        let mut worst: f64 = 0.0;
        let mut peak: f64 = 0.0;
        let mut covered = 0;
        let mut rows = Vec::new();
        for y in 0..st.height {
            for x in 0..st.width {
                let d = cam.ray_dir(x as f64, y as f64, st.width, st.height);
                let pm = sc.phase.eval(d.z);
                let (l, alpha) = sphere_closed_form(cam.eye, d, r, s, 3.0, pm);
                peak = peak.max(l);
                covered += (alpha > 0.0) as usize;
                rows.push((x, y, pm, l, alpha));
            }
        }
        for (x, y, pm, l, alpha) in rows {
            let got = rf.pixels[(y * st.width + x) as usize];
            let path = -(1.0 - alpha).max(1e-300).ln(); // s (t2 - t1)
            let k = s * 3.0 * pm;
            // Entry and exit of the view ray; the shadow rays' relative
            // error (h_s / 2) s over at most k (t2 - t1) = k path / s.
            let bound_l = 2.0 * (h / 2.0) * k + (hs / 2.0) * k * path + 1e-6 * peak;
            let bound_a = 2.0 * (h / 2.0) * s + 1e-12;
            for c in 0..3 {
                let want = color[c] * l;
                worst_ratio = worst_ratio.max((got[c] - want).abs() / (color[c] * bound_l));
                worst = worst.max((got[c] - want).abs());
            }
            worst_ratio = worst_ratio.max((got[3] - alpha).abs() / bound_a);
        }
        println!("sphere of constant density, {name}: worst {worst:.2e} of peak {peak:.4}, {worst_ratio:.3} of its bound; {covered} pixels meet the sphere");
        assert!(covered > 100 && peak > 1e-3);
        assert!(worst_ratio <= 1.0, "{name}: {worst_ratio:.3} of the bound");
    }
}

/// A smooth ball of density (a Gaussian of 6 voxels) in 32^3 voxels,
/// coloured by a ramp TF: a medium that shadows itself.
fn ball() -> (rtvg::volume::Volume, TransferFunction) {
    let v = field_volume("ball", 32, |p| (-p.length_squared() / (2.0 * 36.0)).exp());
    let cp = |value, color, opacity| ControlPoint {
        value,
        color,
        opacity,
    };
    let tf = TransferFunction::new(vec![
        cp(0.0, [0.9, 0.5, 0.3], 0.0),
        cp(0.3, [0.9, 0.7, 0.4], 0.04),
        cp(1.0, [0.8, 0.9, 1.0], 0.25),
    ])
    .unwrap();
    (v, tf)
}

fn lit(shadows: Shadows, toward: DVec3) -> Scattering {
    Scattering {
        lights: vec![
            LightSource {
                kind: LightKind::Directional {
                    toward: toward.normalize(),
                },
                intensity: [2.0, 1.8, 1.5],
            },
            LightSource {
                kind: LightKind::Point {
                    position: DVec3::new(-30.0, 10.0, 25.0),
                },
                intensity: [900.0, 1000.0, 1200.0],
            },
        ],
        phase: PhaseFunction::HenyeyGreenstein { g: 0.4 },
        albedo: [0.9, 0.9, 0.9],
        emission: 0.05,
        ambient: 0.02,
        shadows,
        multiple: None,
        surface: None,
    }
}

/// Relative RMSE of the colour channels: RMSE over the RMS of the reference.
fn relative_rmse(
    gpu: &rtvg::render::FrameOutput,
    r: &rtvg::reference::ReferenceImage,
) -> (f64, f64) {
    let (mut e2, mut r2, mut mx) = (0.0, 0.0, 0.0f64);
    for (g, rf) in gpu.hdr.iter().zip(&r.pixels) {
        for c in 0..3 {
            let d = g[c] as f64 - rf[c];
            e2 += d * d;
            r2 += rf[c] * rf[c];
            mx = mx.max(d.abs());
        }
    }
    ((e2 / r2).sqrt(), mx)
}

/// Unattenuated single scattering: the GPU against the reference sampling
/// the same positions (`discrete`). Both evaluate the same sums; the GPU
/// in f32 with the TF through its 4096-entry table (corrected opacities
/// interpolated, |error| < 1e-7 per sample, tables.rs) and its phase
/// function twin (relative 2.6e-5 worst, tests/phase.rs): 1e-4 relative
/// RMSE and 1e-3 of the brightest channel bound them with a margin.
#[test]
fn unshadowed_scattering_matches_the_reference() {
    let gpu = gpu();
    {
        let (v, tf) = ball();
        let mut r = bricked(&gpu, &v, 8);
        let mut st = settings(48, 48, 0.5);
        st.scattering = Some(lit(Shadows::None, DVec3::new(1.0, 0.5, 1.0)));
        let case = Case::new(&v, &tf, orbit(&v, 30.0, 20.0), st);
        let out = case.render(&mut r);
        let rf = case.reference(&discrete(0.5));
        let (rel, mx) = relative_rmse(&out, &rf);
        let peak = rf
            .pixels
            .iter()
            .flat_map(|p| p[..3].to_vec())
            .fold(0.0, f64::max);
        println!("unshadowed: relative RMSE {rel:.2e}, max {mx:.2e} of peak {peak:.3}");
        assert!(
            r.shadow_volume().is_none(),
            "no shadow volume without shadows"
        );
        assert!(rel < 1e-4 && mx < 1e-3 * peak);
    }
    finish(gpu);
}

/// Shadows through the shadow volume against the reference's f64 shadow
/// rays (same view samples, `discrete`): the target is 1 %
/// relative RMSE at the default settings (lattice every 2 voxels, steps of
/// half a voxel). The optical depth is smooth here, so the lattice's
/// trilinear interpolation errs by ~ c^2 |tau''| / 8 (c = 2 voxels): with
/// tau'' ~ tau / sigma^2 (sigma = 6 voxels) that is ~1.4 % of tau, and of
/// the transmittance e^-tau ~1.4 % tau e^-tau <= 0.5 %; the shadow step's
/// midpoint error is ~ (h^2 / 24) |sigma_t''| L, far below. Then: a camera
/// move reuses the pool, a light move recomputes it, and the pool's
/// memory is what its layout says.
#[test]
fn shadow_volume_matches_the_reference_and_is_reused() {
    let gpu = gpu();
    {
        let (v, tf) = ball();
        let mut r = bricked(&gpu, &v, 8);
        let mut st = settings(48, 48, 0.5);
        st.scattering = Some(lit(
            Shadows::Volume { cell: 2, step: 0.5 },
            DVec3::new(1.0, 0.5, 1.0),
        ));
        let case = Case::new(&v, &tf, orbit(&v, 30.0, 20.0), st.clone());
        let out = case.render(&mut r);
        let rf = case.reference(&discrete(0.5));
        let (rel, mx) = relative_rmse(&out, &rf);
        // Without shadows the image differs by far more than that.
        let mut free = case.settings.clone();
        free.scattering = Some(lit(Shadows::None, DVec3::new(1.0, 0.5, 1.0)));
        let unshadowed = Case::new(&v, &tf, case.camera, free).reference(&discrete(0.5));
        let (shadow_effect, _) = relative_rmse(&out, &unshadowed);
        let (lay, n) = r.shadow_volume().expect("a shadow volume");
        println!(
            "shadow volume (cell 2, step 0.5): relative RMSE {rel:.2e}, max {mx:.2e}; unshadowed differs by {shadow_effect:.2e}; {} slots x {} points x {} lights",
            lay.slots, lay.points, lay.lights
        );
        assert!(rel < 0.01, "relative RMSE {rel:.3e} >= 1 %");
        assert!(shadow_effect > 10.0 * rel, "the shadows matter here");
        assert_eq!(n, 1);
        // The camera moves: the pool stays.
        let mut moved = Case::new(&v, &tf, orbit(&v, 75.0, -10.0), st.clone());
        let out2 = moved.render(&mut r);
        assert_eq!(
            r.shadow_volume().unwrap().1,
            1,
            "a camera move reuses the shadow volume"
        );
        let (rel2, _) = relative_rmse(&out2, &moved.reference(&discrete(0.5)));
        println!("after a camera move: relative RMSE {rel2:.2e}");
        assert!(rel2 < 0.01);
        // The light moves: the pool is recomputed.
        moved.settings.scattering = Some(lit(
            Shadows::Volume { cell: 2, step: 0.5 },
            DVec3::new(-1.0, 0.2, 0.3),
        ));
        let out3 = moved.render(&mut r);
        assert_eq!(
            r.shadow_volume().unwrap().1,
            2,
            "a light move recomputes it"
        );
        let (rel3, _) = relative_rmse(&out3, &moved.reference(&discrete(0.5)));
        println!("after a light move: relative RMSE {rel3:.2e}");
        assert!(rel3 < 0.01);
        let mem = r.memory_report();
        let pool = mem
            .iter()
            .find(|(n, _)| n == "shadow_pool")
            .expect("listed")
            .1;
        assert_eq!(pool, lay.pool_bytes());
        // A frame without shadows drops it.
        moved.settings.scattering = None;
        moved.render(&mut r);
        assert!(r.shadow_volume().is_none());
        assert!(!r
            .memory_report()
            .iter()
            .any(|(n, _)| n.starts_with("shadow")));
    }
    finish(gpu);
}

/// The clip region cuts the light's path too: with a plane removing the
/// half of the ball that faces the light, the kept half is lit through
/// nothing but itself, as in the reference (whose shadow rays are cut to
/// the clip interval). The same 1 % bound as above (the same lattice and
/// step); and the clipped shadows differ from the unclipped ones by far
/// more, so the cut is seen.
#[test]
fn clip_planes_cut_the_lights_path() {
    let gpu = gpu();
    {
        let (v, tf) = ball();
        let mut r = bricked(&gpu, &v, 8);
        let toward = DVec3::new(1.0, 0.0, 0.2);
        let mut st = settings(48, 48, 0.5);
        st.scattering = Some(lit(Shadows::Volume { cell: 2, step: 0.5 }, toward));
        st.scattering.as_mut().unwrap().lights.truncate(1);
        // Keep x <= 0: the half away from the light.
        st.clip = rtvg::model::ClipState {
            planes: vec![rtvg::model::ClipPlane::new(DVec3::ZERO, -DVec3::X).unwrap()],
            crop: None,
        };
        let cam = orbit(&v, 200.0, 25.0);
        let case = Case::new(&v, &tf, cam, st.clone());
        let out = case.render(&mut r);
        let rf = case.reference(&discrete(0.5));
        let (rel, mx) = relative_rmse(&out, &rf);
        let mut whole = st.clone();
        whole.clip = Default::default();
        let full = Case::new(&v, &tf, cam, whole).reference(&discrete(0.5));
        let (vs_full, _) = relative_rmse(&out, &full);
        println!("clip plane facing the light: relative RMSE {rel:.2e}, max {mx:.2e}; unclipped image differs by {vs_full:.2e}");
        assert!(rel < 0.01, "relative RMSE {rel:.3e}");
        assert!(vs_full > 10.0 * rel);
    }
    finish(gpu);
}

/// The reference's twin of the shadow volume (`shadow_lattice`): its f64
/// shadow rays from the GPU's lattice points, at the GPU's shadow step
/// (the same midpoint rule, so the same positions), interpolated like the
/// GPU, and the view sampled at the GPU's positions (`discrete`).
fn lattice_twin(cell: u32) -> ReferenceOptions {
    ReferenceOptions {
        shadow_step: 0.5,
        shadow_lattice: Some(cell),
        ..discrete(0.5)
    }
}

/// Hard cases: a fully transparent TF (no active brick: an empty shadow
/// volume, a black image), a fully opaque one (extinction clamped at
/// tf::MAX_OPACITY, 13.8 per voxel: light dies within a voxel) lit by a
/// directional light and by a point light 9 voxels above its top face, a
/// point light inside the volume and one on a brick face. The GPU against
/// the lattice twin (same lattice, step and view samples, in f64): the
/// difference is f32 arithmetic and the 4096-entry tables; T = e^-tau
/// carries tau's relative f32 error times tau (<= 60 * 6e-8 ~ 4e-6) and the
/// interpolated extinction table's (< 1e-4 relative), so 1e-3 relative RMSE
/// bounds it. The lattice itself is then measured against exact shadow
/// rays and printed: with the opaque medium and the near point light the
/// optical depth is steep (32 per voxel) and curved on the lattice's scale
/// (the light's direction turns within a few voxels), so no shadow volume
/// a voxel or more apart resolves it (a limit of the method, reported, not
/// hidden: half-angle slicing and deep shadow maps are the other
/// shadow methods).
#[test]
fn scattering_hard_cases() {
    let gpu = gpu();
    {
        let (v, ball_tf) = ball();
        let mut r = bricked(&gpu, &v, 8);
        let cam = orbit(&v, 30.0, 20.0);
        let flat = |a: f64| constant_tf([0.7, 0.8, 0.9], a);
        // Bright enough to dominate the emission and ambient terms.
        let one = |kind: LightKind, cell: u32| {
            let mut s = lit(Shadows::Volume { cell, step: 0.5 }, DVec3::Z);
            let intensity = match kind {
                LightKind::Directional { .. } => [3.0; 3],
                LightKind::Point { .. } => [900.0; 3],
            };
            s.lights = vec![LightSource { kind, intensity }];
            s
        };
        let dir = LightKind::Directional {
            toward: DVec3::new(0.3, 0.2, 1.0).normalize(),
        };
        let point = |p: DVec3| LightKind::Point { position: p };
        let above = point(DVec3::new(-30.0, 10.0, 25.0));
        let cases: Vec<(&str, TransferFunction, Scattering)> = vec![
            (
                "transparent TF",
                flat(0.0),
                lit(Shadows::Volume { cell: 2, step: 0.5 }, DVec3::Z),
            ),
            (
                "opaque TF, directional light, cell 2",
                flat(1.0),
                one(dir, 2),
            ),
            (
                "opaque TF, directional light, cell 1",
                flat(1.0),
                one(dir, 1),
            ),
            (
                "opaque TF, point light above, cell 2",
                flat(1.0),
                one(above, 2),
            ),
            (
                "opaque TF, point light above, cell 1",
                flat(1.0),
                one(above, 1),
            ),
            (
                "point light inside",
                ball_tf.clone(),
                one(point(DVec3::new(3.3, -2.1, 1.7)), 2),
            ),
            (
                "point light on a brick face",
                ball_tf.clone(),
                one(point(DVec3::new(0.0, 4.0, -8.0)), 2),
            ),
        ];
        for (name, tf, sc) in cases {
            let Shadows::Volume { cell, .. } = sc.shadows else {
                unreachable!()
            };
            let mut st = settings(40, 40, 0.5);
            st.scattering = Some(sc);
            let case = Case::new(&v, &tf, cam, st);
            let out = case.render(&mut r);
            assert!(
                out.hdr.iter().all(|p| p.iter().all(|x| x.is_finite())),
                "{name}: finite"
            );
            let twin = case.reference(&lattice_twin(cell));
            let peak = twin
                .pixels
                .iter()
                .flat_map(|p| p[..3].to_vec())
                .fold(0.0, f64::max);
            if name == "transparent TF" {
                assert_eq!(peak, 0.0);
                assert!(out.hdr.iter().all(|p| *p == [0.0; 4]));
                assert_eq!(r.shadow_volume().unwrap().0.slots, 0);
                println!("{name}: black, 0 shadow slots");
                continue;
            }
            let (rel, mx) = relative_rmse(&out, &twin);
            let exact = case.reference(&discrete(0.5));
            let (lattice, _) = relative_rmse(&out, &exact);
            println!(
                "{name}: GPU vs the lattice twin: relative RMSE {rel:.2e}, max {mx:.2e} of peak {peak:.3}; vs exact shadow rays {lattice:.2e}"
            );
            assert!(rel < 1e-3, "{name}: relative RMSE {rel:.3e}");
        }
    }
    finish(gpu);
}

/// Half-angle slicing against the reference's exact single scattering
/// (continuous: view samples every 1/16 voxel, f64 shadow rays), with the
/// light behind the viewer (slices composited front to back), behind the
/// volume (back to front) and from the side, beside the ray caster through
/// the shadow volume at the same step. Half-angle samples each ray where
/// it meets the slices (spacing d / |s . dir| >= the step), so both carry
/// the view step's error; the light is resampled from the light buffer
/// slice by slice. The target: 1 % relative RMSE.
#[test]
fn half_angle_slicing_matches_the_reference() {
    let gpu = gpu();
    {
        let (v, tf) = ball();
        let mut r = bricked(&gpu, &v, 8);
        let cam = orbit(&v, 30.0, 20.0);
        let view = (DVec3::ZERO - cam.eye).normalize();
        for (name, toward) in [
            (
                "light behind the viewer",
                -view + DVec3::new(0.2, -0.3, 0.1),
            ),
            ("light behind the volume", view + DVec3::new(0.1, 0.3, -0.2)),
            ("light from the side", view.cross(DVec3::Z) + 0.3 * view),
        ] {
            let mut sc = lit(Shadows::HalfAngle { texel: 1.0 }, toward);
            sc.lights.truncate(1);
            let mut st = settings(48, 48, 0.5);
            st.scattering = Some(sc.clone());
            let case = Case::new(&v, &tf, cam, st.clone());
            let out = case.render(&mut r);
            let g = r.half_angle().expect("half-angle geometry");
            let exact = case.reference(&ReferenceOptions {
                threads: 2,
                ..Default::default()
            });
            let (rel, mx) = relative_rmse(&out, &exact);
            let mut sv = st.clone();
            sv.scattering.as_mut().unwrap().shadows = Shadows::Volume { cell: 2, step: 0.5 };
            let out_sv = Case::new(&v, &tf, cam, sv).render(&mut r);
            let (rel_sv, _) = relative_rmse(&out_sv, &exact);
            println!(
                "half-angle, {name} ({}): {} slices, light buffer {}x{}: relative RMSE {rel:.2e}, max {mx:.2e}; the shadow volume's ray caster {rel_sv:.2e}",
                if g.front_to_back { "front to back" } else { "back to front" },
                g.slices,
                g.width,
                g.height
            );
            assert!(rel < 0.01, "{name}: relative RMSE {rel:.3e}");
        }
    }
    finish(gpu);
}

/// The multiple-scattering approximation (half-angle slicing's indirect
/// light): with a zero albedo nothing scatters, so it equals single
/// scattering exactly; with a high albedo it only adds light (every term
/// is non-negative); with a chromatic albedo (red scatters, blue is
/// absorbed) the indirect light reddens as it travels: the added light's
/// red-to-blue ratio grows from the lit side to the far side. Both
/// carriers of the indirect light: half-angle slicing's light buffer and
/// the deep shadow map's second, low-resolution map.
#[test]
fn multiple_scattering_approximation_adds_light_that_reddens() {
    let gpu = gpu();
    {
        // The ball with a white TF: the albedo is the scene's, everywhere.
        let (v, ball_tf) = ball();
        let tf = TransferFunction::new(
            ball_tf
                .points
                .iter()
                .map(|p| ControlPoint {
                    color: [1.0; 3],
                    ..*p
                })
                .collect(),
        )
        .unwrap();
        let mut r = bricked(&gpu, &v, 8);
        let cam = orbit(&v, 90.0, 0.0);
        let toward = DVec3::new(1.0, 0.0, 0.0);
        let mut added_by = Vec::new();
        for method in [Shadows::HalfAngle { texel: 1.0 }, deep(0.01, 128)] {
            let frame =
                |r: &mut rtvg::render::Renderer, albedo: [f64; 3], multiple: Option<f64>| {
                    let mut sc = lit(method, toward);
                    sc.lights.truncate(1);
                    sc.emission = 0.0;
                    sc.ambient = 0.0;
                    sc.albedo = albedo;
                    sc.multiple = multiple;
                    let mut st = settings(48, 48, 0.5);
                    st.scattering = Some(sc);
                    Case::new(&v, &tf, cam, st).render(r)
                };
            let single = frame(&mut r, [0.0; 3], None);
            let multi = frame(&mut r, [0.0; 3], Some(15.0));
            assert_eq!(single.hdr, multi.hdr, "zero albedo: nothing to scatter");
            let albedo = [0.99, 0.9, 0.6];
            let single = frame(&mut r, albedo, None);
            let multi = frame(&mut r, albedo, Some(15.0));
            let (mut added, mut less) = (0.0, 0usize);
            // Added light by screen column: the light arrives from +x, which
            // is the image's left or right; compare the lit and far thirds.
            let (w, h) = (48usize, 48usize);
            let mut cols = vec![[0.0f64; 3]; w];
            for y in 0..h {
                for x in 0..w {
                    let (a, b) = (single.hdr[y * w + x], multi.hdr[y * w + x]);
                    for c in 0..3 {
                        let d = (b[c] - a[c]) as f64;
                        added += d;
                        if d < -1e-6 {
                            less += 1;
                        }
                        cols[x][c] += d.max(0.0);
                    }
                }
            }
            assert!(
                added > 0.0 && less == 0,
                "added {added}, {less} channels darker"
            );
            let ratio = |xs: std::ops::Range<usize>| {
                let (mut rr, mut bb) = (0.0, 0.0);
                for x in xs {
                    rr += cols[x][0];
                    bb += cols[x][2];
                }
                rr / bb
            };
            // The world's +x on screen: project a point.
            let px = |p: DVec3| {
                let q = cam.view_proj(48, 48) * p.extend(1.0);
                (q.x / q.w + 1.0) * 24.0
            };
            let plus_x_right = px(DVec3::new(10.0, 0.0, 0.0)) > px(DVec3::ZERO);
            let (lit, far) = if plus_x_right {
                (32..48, 0..16)
            } else {
                (0..16, 32..48)
            };
            let (rl, rf) = (ratio(lit), ratio(far));
            println!("multiple scattering ({method:?}): added {added:.3}; red/blue of the added light: lit side {rl:.3}, far side {rf:.3}");
            assert!(rf > rl, "the indirect light reddens with depth");
            added_by.push(added);
        }
        // The same model on two grids: half-angle's light buffer (1-voxel
        // texels, slabs along the half-angle slices) and the deep shadow
        // map's second map (16^2 texels over the ball's ~55-voxel
        // projection, cubic cells along the light): the added light
        // agrees to the grids' resolution of the cone's blur, a quarter.
        let (ha, dsm) = (added_by[0], added_by[1]);
        println!(
            "added light: half-angle {ha:.3}, deep shadow map {dsm:.3} ({:+.1} %)",
            100.0 * (dsm / ha - 1.0)
        );
        assert!((dsm / ha - 1.0).abs() < 0.25);
    }
    finish(gpu);
}

/// Surface shading on one TF range ("surface shading on the leaves
/// only"): the ball's dense core is Blinn-Phong shaded, the rest lit by
/// scattering; the ray caster (on-the-fly gradients, the reference's
/// central differences) against the reference at the same samples, and
/// half-angle slicing against the continuous reference (the bounds of the
/// tests above); the shaded core differs from the all-scattering image.
#[test]
fn surface_shading_on_a_tf_range() {
    let gpu = gpu();
    {
        let (v, tf) = ball();
        let mut r = bricked(&gpu, &v, 8);
        let cam = orbit(&v, 30.0, 20.0);
        let mut sc = lit(
            Shadows::Volume { cell: 2, step: 0.5 },
            DVec3::new(1.0, 0.5, 1.0),
        );
        sc.surface = Some((0.7, 1.0));
        let mut st = settings(48, 48, 0.5);
        st.gradients = rtvg::model::Gradients::OnTheFly;
        st.scattering = Some(sc.clone());
        let case = Case::new(&v, &tf, cam, st.clone());
        let out = case.render(&mut r);
        let (rel, mx) = relative_rmse(&out, &case.reference(&discrete(0.5)));
        let mut plain = st.clone();
        plain.scattering.as_mut().unwrap().surface = None;
        let (differs, _) = relative_rmse(
            &out,
            &Case::new(&v, &tf, cam, plain).reference(&discrete(0.5)),
        );
        println!("surface shading, shadow volume: relative RMSE {rel:.2e}, max {mx:.2e}; all-scattering image differs by {differs:.2e}");
        assert!(rel < 0.01, "relative RMSE {rel:.3e}");
        assert!(differs > 10.0 * rel);
        // The TF range's edge is a jump of the integrand (surface shading
        // on one side, scattering on the other): its sampling error is
        // O(h): measured 2.9e-2 (half-angle) and 3.3e-2 (ray caster) at
        // h = 1/2 against the continuous reference, so at h = 1/8 a
        // quarter of that, below the 1 % bound.
        let mut half = st.clone();
        half.step = 0.125;
        let hs = half.scattering.as_mut().unwrap();
        hs.shadows = Shadows::HalfAngle { texel: 1.0 };
        hs.lights.truncate(1);
        let case = Case::new(&v, &tf, cam, half);
        let out = case.render(&mut r);
        let exact = case.reference(&ReferenceOptions {
            threads: 2,
            ..Default::default()
        });
        let (rel, mx) = relative_rmse(&out, &exact);
        // The ray caster at the same step against the same reference.
        let mut rc = case.settings.clone();
        rc.scattering.as_mut().unwrap().shadows = Shadows::Volume { cell: 2, step: 0.5 };
        let out_rc = Case::new(&v, &tf, cam, rc).render(&mut r);
        let (rel_rc, _) = relative_rmse(&out_rc, &exact);
        println!("surface shading, half-angle: relative RMSE {rel:.2e}, max {mx:.2e}; the ray caster at the same step {rel_rc:.2e}");
        assert!(rel < 0.01, "relative RMSE {rel:.3e}");
    }
    finish(gpu);
}

/// The meshes of the shadow tests: a tilted plate above the volume box
/// (outside it, black) shadowing about half the ball from the directional
/// light, and a sphere inside the ball (also hiding part of it from the
/// eye, its colour composited behind the volume).
fn occluders(plate_x: f64) -> rtvg::geometry::Geometry {
    use rtvg::geometry::{transform, Geometry, Material, Mesh, MeshInstance};
    Geometry::new(&[
        MeshInstance {
            mesh: Mesh::cube(),
            transform: transform(
                DVec3::new(plate_x, -2.1, 20.7),
                DVec3::new(10.0, 0.0, 23.0),
                DVec3::new(14.0, 13.0, 1.5),
            ),
            // Black: its pixels are 0 in every image compared, so the
            // relative errors are the volume's alone.
            material: Material {
                color: [0.0; 3],
                ambient: 0.0,
                diffuse: 0.0,
                specular: 0.0,
                shininess: 1.0,
            },
        },
        MeshInstance {
            mesh: Mesh::sphere(24),
            transform: transform(DVec3::new(-4.2, 3.1, 2.3), DVec3::ZERO, DVec3::splat(6.0)),
            material: Material {
                color: [0.9, 0.4, 0.3],
                ..Material::default()
            },
        },
    ])
    .unwrap()
}

/// Meshes cast shadows into the volume (opaque: a shadow ray that meets
/// one carries no light), by both shadow methods, while the eye sees them
/// as in scenes without light model (rays stop at them, their Blinn-Phong
/// colour behind the volume).
///
/// The shadow volume against its f64 lattice twin: the twin tests the
/// same lattice points' shadow rays against the same (f32-exact)
/// triangles in f64, so the two agree but where a lattice point's shadow
/// ray passes within the GPU's f32 rounding (~1e-6 relative) of a
/// silhouette edge: with the lattice's points off the meshes' edges by
/// construction (irrational-looking offsets) none does, and the bound is
/// the meshless twin bound (1e-3, scattering_hard_cases). Against exact
/// shadow rays the lattice blurs the mesh's hard shadow edge over a cell
/// (2 voxels) of a shadow about 14 voxels across, so about 2/14 of the
/// shadow's contrast is misplaced there: the error is bounded by a third
/// of what the mesh's shadow changes (the image with the meshes
/// ignored by the light). Half-angle slicing resolves the edge by its
/// light texel (1 voxel) and is bounded the same way. Moving a mesh
/// recomputes the shadow volume.
#[test]
fn meshes_cast_shadows_into_the_volume() {
    let gpu = gpu();
    {
        let (v, tf) = ball();
        let mut r = bricked(&gpu, &v, 8);
        let cam = orbit(&v, 30.0, 12.0);
        let toward = DVec3::new(0.25, 0.15, 1.0);
        let geometry = occluders(6.3);
        let mut st = settings(48, 48, 0.5);
        st.scattering = Some(lit(Shadows::Volume { cell: 2, step: 0.5 }, toward));
        let mut case = Case::new(&v, &tf, cam, st.clone());
        case.geometry = Some(&geometry);
        let out = case.render(&mut r);
        let (lay, n) = r.shadow_volume().expect("a shadow volume");
        assert!(lay.mesh, "the shadow volume holds the meshes' visibility");
        assert_eq!(n, 1);
        let twin = case.reference(&lattice_twin(2));
        let (rel_twin, mx_twin) = relative_rmse(&out, &twin);
        let exact = case.reference(&discrete(0.5));
        let (rel, mx) = relative_rmse(&out, &exact);
        // The meshes' shadows: the reference with them casting none
        // (they still bound the eye's rays and show their colour).
        let mut no_cast = case.settings.clone();
        no_cast.scattering = Some(lit(Shadows::Volume { cell: 2, step: 0.5 }, toward));
        let unshadowed = {
            let mut c = Case::new(&v, &tf, cam, no_cast);
            c.geometry = Some(&geometry);
            c.reference(&ReferenceOptions {
                ignore_mesh_shadows: true,
                ..discrete(0.5)
            })
        };
        let (effect, _) = relative_rmse(&out, &unshadowed);
        println!(
            "meshes' shadows, shadow volume (cell 2): GPU vs the lattice twin {rel_twin:.2e} (max {mx_twin:.2e}); vs exact shadow rays {rel:.2e} (max {mx:.2e}); the meshes' shadows change the image by {effect:.2e}"
        );
        assert!(rel_twin < 1e-3, "GPU vs lattice twin {rel_twin:.3e}");
        assert!(
            rel < effect / 3.0,
            "vs exact {rel:.3e}, effect {effect:.3e}"
        );
        // The mesh moves: the pool is recomputed, and still its twin's.
        let moved_geometry = occluders(-5.9);
        case.geometry = Some(&moved_geometry);
        let out2 = case.render(&mut r);
        assert_eq!(r.shadow_volume().unwrap().1, 2, "a mesh move recomputes it");
        let (rel2, _) = relative_rmse(&out2, &case.reference(&lattice_twin(2)));
        let (moved_by, _) = relative_rmse(&out, &case.reference(&lattice_twin(2)));
        println!("after the plate moved: GPU vs the lattice twin {rel2:.2e}; the old image differs by {moved_by:.2e}");
        assert!(rel2 < 1e-3 && moved_by > 10.0 * rel2);
        assert!(r
            .memory_report()
            .iter()
            .any(|(n, _)| n == "occluder_triangles"));
        // A finer lattice resolves the edge better (printed: speed against
        // error is the bench's).
        {
            let mut c1 = st.clone();
            c1.scattering = Some(lit(Shadows::Volume { cell: 1, step: 0.5 }, toward));
            let mut fine = Case::new(&v, &tf, cam, c1);
            fine.geometry = Some(&geometry);
            let (rel1, _) = relative_rmse(&fine.render(&mut r), &exact);
            println!("meshes' shadows, shadow volume (cell 1): vs exact shadow rays {rel1:.2e}");
            assert!(rel1 < effect / 3.0);
        }

        // Half-angle slicing, the directional light alone.
        let mut sc = lit(Shadows::HalfAngle { texel: 1.0 }, toward);
        sc.lights.truncate(1);
        let mut hs = st.clone();
        hs.scattering = Some(sc.clone());
        let mut half = Case::new(&v, &tf, cam, hs.clone());
        half.geometry = Some(&geometry);
        let out_h = half.render(&mut r);
        let exact_h = half.reference(&ReferenceOptions {
            threads: 2,
            ..Default::default()
        });
        let (rel_h, mx_h) = relative_rmse(&out_h, &exact_h);
        let free_h = half.reference(&ReferenceOptions {
            threads: 2,
            ignore_mesh_shadows: true,
            ..Default::default()
        });
        let (effect_h, _) = relative_rmse(&out_h, &free_h);
        println!(
            "meshes' shadows, half-angle (texel 1): vs exact shadow rays {rel_h:.2e} (max {mx_h:.2e}); the meshes' shadows change the image by {effect_h:.2e}"
        );
        assert!(
            rel_h < effect_h / 3.0,
            "half-angle {rel_h:.3e}, effect {effect_h:.3e}"
        );
        {
            let mut fine = half.settings.clone();
            fine.scattering.as_mut().unwrap().shadows = Shadows::HalfAngle { texel: 0.5 };
            let mut c = Case::new(&v, &tf, cam, fine);
            c.geometry = Some(&geometry);
            let (rel_f, _) = relative_rmse(&c.render(&mut r), &exact_h);
            println!("meshes' shadows, half-angle (texel 0.5): vs exact shadow rays {rel_f:.2e}");
            assert!(rel_f < effect_h / 3.0);
            // The ray caster at the same view step against the same
            // continuous reference: the view step's share of the error (the
            // eye's rays end at the inner sphere inside dense medium, a jump
            // of the integrand sampled to O(h) by both methods).
            let mut sv = half.settings.clone();
            sv.scattering.as_mut().unwrap().shadows = Shadows::Volume { cell: 1, step: 0.5 };
            let mut c = Case::new(&v, &tf, cam, sv);
            c.geometry = Some(&geometry);
            let (rel_sv, _) = relative_rmse(&c.render(&mut r), &exact_h);
            println!("meshes' shadows, the shadow volume's ray caster (cell 1) against the same: {rel_sv:.2e}");
        }
        // Without meshes nothing of theirs stays.
        half.geometry = None;
        half.render(&mut r);
        assert!(!r
            .memory_report()
            .iter()
            .any(|(n, _)| n.starts_with("occluder")));
    }
    finish(gpu);
}

fn deep(epsilon: f64, resolution: u32) -> Shadows {
    Shadows::Deep {
        epsilon,
        resolution,
        tile: 16,
        step: 0.5,
        budget: Shadows::DEFAULT_BUDGET,
    }
}

/// Deep shadow maps against the reference's exact f64 shadow rays (same
/// view samples): the ball lit by a directional light (an orthographic
/// map) and a point light outside the box (cube faces, of which only those
/// that see the volume get tiles). The map's error at a view sample is the
/// compression's (|V error| <= epsilon at every light sample, so |T
/// error| <= epsilon = 0.01 there), the light step's (the midpoint rule
/// along the light ray and the lerp between nodes: ~ h^2 |V''| / 8 ~
/// 1e-4 for this smooth ball) and the map's bilinear interpolation across
/// texels (128^2 over the ball's ~55-voxel projection: 0.43 voxel
/// texels, ~ c^2 |V''| / 8 ~ 1e-3). The image's relative RMSE is bounded
/// by the transmittance's worst relative error where the light matters:
/// the 1 % target. Then: a camera move reuses the map, a light
/// move rebuilds it, a smaller epsilon errs less with more nodes, and the
/// node pool holds exactly the bricks the build allocated.
#[test]
fn deep_shadow_map_matches_the_reference_and_is_reused() {
    let gpu = gpu();
    {
        let (v, tf) = ball();
        let mut r = bricked(&gpu, &v, 8);
        let mut st = settings(48, 48, 0.5);
        let toward = DVec3::new(1.0, 0.5, 1.0);
        st.scattering = Some(lit(deep(0.01, 128), toward));
        let case = Case::new(&v, &tf, orbit(&v, 30.0, 20.0), st.clone());
        let out = case.render(&mut r);
        let rf = case.reference(&discrete(0.5));
        let (rel, mx) = relative_rmse(&out, &rf);
        let mut free = case.settings.clone();
        free.scattering = Some(lit(Shadows::None, toward));
        let unshadowed = Case::new(&v, &tf, case.camera, free).reference(&discrete(0.5));
        let (shadow_effect, _) = relative_rmse(&out, &unshadowed);
        let s = r.deep_shadow_map().expect("a deep shadow map").clone();
        println!(
            "deep shadow map (epsilon 0.01, 128^2, tiles 16^2): relative RMSE {rel:.2e}, max {mx:.2e}; unshadowed differs by {shadow_effect:.2e}; {} faces, {} of {} tiles built, {} node bricks ({:.1} layers per tile), {:.3} MiB, built in {:.0} ms over {} layer passes",
            s.faces,
            s.tiles_built,
            s.tiles,
            s.bricks_used,
            s.mean_layers(),
            s.node_bytes as f64 / 1048576.0,
            s.build_ms,
            s.layer_passes
        );
        assert!(rel < 0.01, "relative RMSE {rel:.3e} >= 1 %");
        assert!(shadow_effect > 10.0 * rel, "the shadows matter here");
        assert_eq!(s.builds, 1);
        assert_eq!(s.faces, 7, "one orthographic map and six cube faces");
        assert!(
            s.tiles_built < s.tiles,
            "cube faces that do not see the volume cost nothing"
        );
        assert_eq!(
            s.layer_histogram
                .iter()
                .enumerate()
                .map(|(l, &n)| (l as u32 + 1) * n)
                .sum::<u32>(),
            s.bricks_used
        );
        let mem = r.memory_report();
        let nodes = mem
            .iter()
            .find(|(n, _)| n == "dsm_nodes")
            .expect("listed")
            .1;
        assert_eq!(nodes, s.bricks_used as u64 * s.brick_bytes);
        assert!(
            !mem.iter().any(|(n, _)| n == "dsm_state"),
            "the build's state is gone"
        );
        // The camera moves: the map stays.
        let moved = Case::new(&v, &tf, orbit(&v, 75.0, -10.0), st.clone());
        let out2 = moved.render(&mut r);
        assert_eq!(
            r.deep_shadow_map().unwrap().builds,
            1,
            "a camera move reuses the map"
        );
        let (rel2, _) = relative_rmse(&out2, &moved.reference(&discrete(0.5)));
        println!("after a camera move: relative RMSE {rel2:.2e}");
        assert!(rel2 < 0.01);
        // The light moves: rebuilt.
        let mut lit2 = moved;
        lit2.settings.scattering = Some(lit(deep(0.01, 128), DVec3::new(-1.0, 0.2, 0.3)));
        let out3 = lit2.render(&mut r);
        assert_eq!(
            r.deep_shadow_map().unwrap().builds,
            2,
            "a light move rebuilds it"
        );
        let (rel3, _) = relative_rmse(&out3, &lit2.reference(&discrete(0.5)));
        println!("after a light move: relative RMSE {rel3:.2e}");
        assert!(rel3 < 0.01);
        // Epsilon trades nodes for error.
        let mut last = (f64::MAX, 0u32);
        for eps in [0.1, 0.03, 0.003] {
            let mut c = Case::new(&v, &tf, case.camera, st.clone());
            c.settings.scattering = Some(lit(deep(eps, 128), toward));
            let o = c.render(&mut r);
            let (e, _) = relative_rmse(&o, &rf);
            let s = r.deep_shadow_map().unwrap();
            println!(
                "epsilon {eps}: relative RMSE {e:.2e}, {} node bricks, {:.3} MiB",
                s.bricks_used,
                s.node_bytes as f64 / 1048576.0
            );
            assert!(e < last.0 && s.bricks_used >= last.1, "epsilon {eps}");
            last = (e, s.bricks_used);
        }
        // The build's alternatives. The layer count by occlusion queries
        // counts the same texels as the atomic counter, so it allocates
        // the same bricks and the map is the same, word for word. The
        // light's rays from the volume box instead of the active bricks'
        // faces start their sample grids elsewhere (the same medium
        // sampled at other midpoints): a map of its own, within the same
        // bound of the reference.
        let atomic = case.render(&mut r);
        let da = r.read_deep_shadow_map().unwrap().unwrap();
        let sa = r.deep_shadow_map().unwrap().clone();
        assert!(
            sa.ray_setup,
            "lavapipe has fragment-stage atomics: the faces set up the rays"
        );
        r.dsm_build.layer_count = rtvg::model::dsm_layout::LayerCount::OcclusionQuery;
        let queried = case.render(&mut r);
        let dq = r.read_deep_shadow_map().unwrap().unwrap();
        let sq = r.deep_shadow_map().unwrap().clone();
        assert_eq!(sq.builds, sa.builds + 1, "rebuilt with occlusion queries");
        assert_eq!(
            sq.layer_count,
            rtvg::model::dsm_layout::LayerCount::OcclusionQuery
        );
        assert_eq!(
            (sq.bricks_used, &sq.layer_histogram),
            (sa.bricks_used, &sa.layer_histogram)
        );
        assert!(da.index == dq.index && da.nodes == dq.nodes, "the same map");
        assert_eq!(atomic.hdr, queried.hdr);
        r.dsm_build = rtvg::render::dsm::BuildOptions {
            ray_setup: false,
            ..Default::default()
        };
        let boxed = case.render(&mut r);
        let sb = r.deep_shadow_map().unwrap().clone();
        assert!(!sb.ray_setup);
        let (eb, _) = relative_rmse(&boxed, &rf);
        println!(
            "build alternatives (epsilon 0.01, 128^2): faces' ray setup + atomic count {:.1} ms (setup {:.1} ms), + occlusion queries {:.1} ms, volume-box rays {:.1} ms with relative RMSE {eb:.2e}",
            sa.build_ms, sa.setup_ms, sq.build_ms, sb.build_ms
        );
        assert!(eb < 0.01);
        r.dsm_build = Default::default();
        // A frame without shadows drops it.
        lit2.settings.scattering = None;
        lit2.render(&mut r);
        assert!(r.deep_shadow_map().is_none());
        assert!(!r.memory_report().iter().any(|(n, _)| n.starts_with("dsm")));
    }
    finish(gpu);
}

/// Checks every texel of a slab's map lit straight down an axis (rays
/// along -z; `sigma(z)` the extinction at world height z): the GPU's node
/// list's transmittance e^-tau lies within `eps` of the f64 midpoint
/// rule's at every light sample, plus f32 rounding (tau summed over <= 50
/// segments: 50 x 6e-8 relative of tau <= 5, node depths ~30 rounded to
/// 2e-6 times the slope <= 0.36, the cone's and the band's arithmetic,
/// the extinction table's lerp over 4096 entries ~1e-8; 2e-5 bounds it),
/// and holds as many nodes as the f64 CPU twin compressing the same
/// samples, give or take one (a sample within f32 rounding of the cone's
/// edge). Returns the most nodes per texel.
fn check_slab_map(
    r: &rtvg::render::Renderer,
    v: &rtvg::volume::Volume,
    sigma: &dyn Fn(f64) -> f64,
    eps: f64,
) -> usize {
    let data = r.read_deep_shadow_map().expect("a map").expect("read back");
    let f = &data.faces[0];
    let res = f.resolution;
    let (lo, hi) = (v.box_min(), v.box_max());
    let len = hi.z - lo.z;
    let n = (len / 0.5).ceil();
    let seg = len / n;
    let mut taus = vec![0.0];
    for j in 0..n as usize {
        let prev = taus[j];
        taus.push(prev + sigma(hi.z - (j as f64 + 0.5) * seg) * seg);
    }
    let (mut checked, mut most, mut worst, mut count_diff) = (0, 0, 0.0f64, 0i64);
    for y in 0..res {
        for x in 0..res {
            let c = f.origin + f.u * (x as f64 + 0.5) + f.v * (y as f64 + 0.5);
            // Texels whose ray runs within a texel of the box's sides may
            // graze it: skipped.
            let t = f.u.length();
            if c.x < lo.x + t || c.x > hi.x - t || c.y < lo.y + t || c.y > hi.y - t {
                continue;
            }
            let nodes: Vec<(f64, f64)> = data
                .texel_nodes(0, x, y)
                .iter()
                .map(|&(z, v)| (z as f64, v as f64))
                .collect();
            assert!(nodes.len() >= 2, "texel ({x}, {y}) over the slab has nodes");
            let a = nodes[0].0;
            let zs: Vec<f64> = (0..=n as usize).map(|k| a + k as f64 * seg).collect();
            for (&z, &tau) in zs.iter().zip(&taus) {
                let e = ((-rtvg::model::dsm::eval(&nodes, z)).exp() - (-tau).exp()).abs();
                worst = worst.max(e);
                assert!(
                    e <= eps + 2e-5,
                    "texel ({x}, {y}), z {z}: error {e:.3e} > epsilon {eps}"
                );
            }
            let cpu = rtvg::model::dsm::compress_optical_depth(eps, &zs, &taus).len() as i64;
            count_diff = count_diff.max((cpu - nodes.len() as i64).abs());
            most = most.max(nodes.len());
            checked += 1;
        }
    }
    println!(
        "slab lit along -z, epsilon {eps}: {checked} texels checked, worst transmittance error {worst:.3e}, up to {most} nodes per texel, node counts within {count_diff} of the CPU twin"
    );
    assert!(checked > 100);
    assert!(count_diff <= 1);
    most
}

/// The GPU's node lists against the compression's bound and its CPU twin
/// (a light exactly along an axis): a constant slab (tau linear in depth:
/// two nodes per texel, exact, at any epsilon) and a slab whose density
/// rises with depth (several layers of 4 nodes at small epsilons); then a
/// budget too small for the asked epsilon: the map is rebuilt with
/// epsilon doubled until it fits (reported in the stats and holding the
/// raised bound), and a budget too small for any epsilon is an error that
/// says what to change.
#[test]
fn deep_shadow_map_nodes_hold_the_bound() {
    let gpu = gpu();
    {
        let n = 24;
        let v = field_volume("slab", n, |_| 0.5);
        let a = 0.03;
        let tf = constant_tf([0.8, 0.6, 0.4], a);
        let mut r = bricked(&gpu, &v, 8);
        let mut st = settings(16, 16, 0.5);
        let unit = st.unit(&v);
        let s = rtvg::tf::extinction(a, unit);
        let mut sc = slab_scattering(0.0);
        let deep_at = |epsilon, resolution, tile, budget| Shadows::Deep {
            epsilon,
            resolution,
            tile,
            step: 0.5,
            budget,
        };
        for eps in [1e-2, 1e-4] {
            sc.shadows = deep_at(eps, 64, 16, Shadows::DEFAULT_BUDGET);
            st.scattering = Some(sc.clone());
            Case::new(&v, &tf, orbit(&v, 30.0, 20.0), st.clone()).render(&mut r);
            let most = check_slab_map(&r, &v, &|_| s, eps);
            assert_eq!(most, 2, "a constant medium: two nodes");
            assert_eq!(r.deep_shadow_map().unwrap().epsilon, eps);
        }
        // Density rising with depth: the field is linear in z (0.5 + z / n
        // at the voxel centres, clamped beyond the outer centres as the
        // trilinear sample is), the TF's opacity linear in the value.
        let rising = field_volume("rising slab", n, |p| 0.5 + p.z / n as f64);
        let cp = |value, opacity| ControlPoint {
            value,
            color: [0.8, 0.6, 0.4],
            opacity,
        };
        let ramp = TransferFunction::new(vec![cp(0.0, 0.0), cp(1.0, 0.3)]).unwrap();
        let mut r2 = bricked(&gpu, &rising, 8);
        let (zc0, zc1) = (rising.box_min().z + 0.5, rising.box_max().z - 0.5);
        let sigma = |z: f64| {
            let value = 0.5 + z.clamp(zc0, zc1) / n as f64;
            rtvg::tf::extinction(ramp.eval(value).1, unit)
        };
        for eps in [1e-2, 1e-3, 1e-4] {
            sc.shadows = deep_at(eps, 64, 16, Shadows::DEFAULT_BUDGET);
            st.scattering = Some(sc.clone());
            Case::new(&rising, &ramp, orbit(&rising, 30.0, 20.0), st.clone()).render(&mut r2);
            let most = check_slab_map(&r2, &rising, &sigma, eps);
            let stats = r2.deep_shadow_map().unwrap();
            if eps == 1e-4 {
                assert!(most > 4, "more than a layer per texel");
                assert!(stats.layer_histogram.len() > 1);
            }
        }
        // 64 KiB: 8 bricks of 16^2 texels x 4 nodes, for 4 tiles.
        sc.shadows = deep_at(1e-5, 32, 16, 64 << 10);
        st.scattering = Some(sc.clone());
        Case::new(&rising, &ramp, orbit(&rising, 30.0, 20.0), st.clone()).render(&mut r2);
        let stats = r2.deep_shadow_map().unwrap().clone();
        println!(
            "budget 64 KiB: epsilon raised from {} to {}, {} bricks refused, {} used, {} free",
            stats.epsilon_asked, stats.epsilon, stats.refused, stats.bricks_used, stats.bricks_free
        );
        assert!(stats.epsilon > 1e-5 && stats.refused > 0);
        assert!(stats.bricks_used <= 8);
        check_slab_map(&r2, &rising, &sigma, stats.epsilon);
        // 32 KiB: one brick per tile. The ramp fits one layer of nodes only
        // at an epsilon beyond 1e-5 doubled eight times (0.00256): the
        // doubling goes on, up to the largest epsilon a scene takes (0.5).
        sc.shadows = deep_at(1e-5, 32, 16, 32 << 10);
        st.scattering = Some(sc.clone());
        Case::new(&rising, &ramp, orbit(&rising, 30.0, 20.0), st.clone()).render(&mut r2);
        let stats = r2.deep_shadow_map().unwrap().clone();
        println!(
            "budget 32 KiB: epsilon raised from {} to {}, {} bricks refused, {} used",
            stats.epsilon_asked, stats.epsilon, stats.refused, stats.bricks_used
        );
        assert!(
            stats.epsilon > 1e-5 * 256.0 && stats.bricks_used <= 4,
            "{stats:?}"
        );
        check_slab_map(&r2, &rising, &sigma, stats.epsilon);
        sc.shadows = deep_at(1e-3, 512, 8, 64 << 10);
        st.scattering = Some(sc.clone());
        let err = Case::new(&v, &tf, orbit(&v, 30.0, 20.0), st.clone())
            .try_render(&mut r)
            .err()
            .expect("does not fit")
            .to_string();
        println!("budget too small: {err}");
        assert!(
            err.contains("--dsm-budget") && err.contains("dsm_resolution"),
            "{err}"
        );
    }
    finish(gpu);
}

/// Hard cases for deep shadow maps, against exact f64 shadow rays at the
/// same view samples, beside the shadow volume at lattice 1 (its finest):
/// a fully opaque TF (light dies within a voxel of the surface) lit
/// obliquely and by a point light above the top face, a point light inside
/// the ball (inside the box: all six cube faces see it), a grazing light
/// (1 degree above the xy plane), a fully transparent TF (no active
/// brick: no tile is built, the image is black) and a one-voxel feature
/// casting its shadow through a thin medium. The map follows each
/// light ray (optical depth exact along it for a constant medium) where
/// the lattice interpolates across it; across texels it interpolates too
/// (128^2 texels, 0.43 voxel, against light that dies within 0.1 voxel in
/// the opaque medium, so neither method meets 1 % there: the box's edges,
/// where neighbouring texels enter through different faces). Each case
/// must meet the 1 % target or beat the shadow volume's finest lattice.
#[test]
fn deep_shadow_map_hard_cases() {
    let gpu = gpu();
    {
        let (v, ball_tf) = ball();
        let mut r = bricked(&gpu, &v, 8);
        let cam = orbit(&v, 30.0, 20.0);
        let flat = |a: f64| constant_tf([0.7, 0.8, 0.9], a);
        let one = |kind: LightKind, shadows: Shadows| {
            let mut s = lit(shadows, DVec3::Z);
            let intensity = match kind {
                LightKind::Directional { .. } => [3.0; 3],
                LightKind::Point { .. } => [900.0; 3],
            };
            s.lights = vec![LightSource { kind, intensity }];
            s
        };
        let dir = |d: DVec3| LightKind::Directional {
            toward: d.normalize(),
        };
        let point = |p: DVec3| LightKind::Point { position: p };
        let cases: Vec<(&str, TransferFunction, LightKind)> = vec![
            (
                "opaque TF, oblique light",
                flat(1.0),
                dir(DVec3::new(0.3, 0.2, 1.0)),
            ),
            (
                "opaque TF, point light above",
                flat(1.0),
                point(DVec3::new(-30.0, 10.0, 25.0)),
            ),
            (
                "point light inside",
                ball_tf.clone(),
                point(DVec3::new(3.3, -2.1, 1.7)),
            ),
            (
                "grazing light",
                ball_tf.clone(),
                dir(DVec3::new(1.0, 0.3, 0.0175)),
            ),
            ("transparent TF", flat(0.0), dir(DVec3::new(0.3, 0.2, 1.0))),
        ];
        for (name, tf, kind) in cases {
            let mut st = settings(40, 40, 0.5);
            st.scattering = Some(one(kind, deep(0.01, 128)));
            let case = Case::new(&v, &tf, cam, st.clone());
            let out = case.render(&mut r);
            assert!(
                out.hdr.iter().all(|p| p.iter().all(|x| x.is_finite())),
                "{name}: finite"
            );
            let s = r.deep_shadow_map().unwrap().clone();
            if name == "transparent TF" {
                assert!(out.hdr.iter().all(|p| *p == [0.0; 4]));
                assert_eq!(s.tiles_built, 0);
                assert_eq!(s.bricks_used, 0);
                println!("{name}: black, no tile built");
                continue;
            }
            let exact = case.reference(&discrete(0.5));
            let (rel, mx) = relative_rmse(&out, &exact);
            let mut sv = st.clone();
            sv.scattering = Some(one(kind, Shadows::Volume { cell: 1, step: 0.5 }));
            let out_sv = Case::new(&v, &tf, cam, sv).render(&mut r);
            let (rel_sv, _) = relative_rmse(&out_sv, &exact);
            println!(
                "{name}: deep shadow map vs exact shadow rays {rel:.2e} (max {mx:.2e}), shadow volume (cell 1) {rel_sv:.2e}; {} of {} tiles built, {} node bricks",
                s.tiles_built, s.tiles, s.bricks_used
            );
            assert!(
                rel < 0.01 || rel < rel_sv,
                "{name}: {rel:.3e} (shadow volume {rel_sv:.3e})"
            );
            if name == "point light inside" {
                assert_eq!(s.faces, 6);
                assert_eq!(
                    s.tiles_built, s.tiles,
                    "every face sees the volume around the light"
                );
            }
        }
        // A one-voxel feature: one opaque voxel in a thin medium casts a
        // shadow tube (about two voxels across, the trilinear field's
        // footprint) through it, at 128^2 about 4.6 texels across. Its
        // share of the image: the reference without the voxel.
        let spike = |with: bool| {
            field_volume("spike", 32, move |p| {
                if with && (p - DVec3::splat(0.5)).length() < 0.1 {
                    1.0
                } else {
                    0.35
                }
            })
        };
        let tf = TransferFunction::new(vec![
            ControlPoint {
                value: 0.3,
                color: [0.8, 0.8, 0.9],
                opacity: 0.0,
            },
            ControlPoint {
                value: 0.35,
                color: [0.8, 0.8, 0.9],
                opacity: 0.03,
            },
            ControlPoint {
                value: 1.0,
                color: [0.9, 0.6, 0.4],
                opacity: 1.0,
            },
        ])
        .unwrap();
        let (sv_on, sv_off) = (spike(true), spike(false));
        let mut r1 = bricked(&gpu, &sv_on, 8);
        let light = dir(DVec3::new(0.3, 0.2, 1.0));
        let mut st = settings(64, 64, 0.5);
        st.scattering = Some(one(light, deep(0.01, 128)));
        let cam = orbit(&sv_on, 60.0, 10.0);
        let case = Case::new(&sv_on, &tf, cam, st.clone());
        let out = case.render(&mut r1);
        let exact = case.reference(&discrete(0.5));
        let (rel, mx) = relative_rmse(&out, &exact);
        let without = Case::new(&sv_off, &tf, cam, st.clone()).reference(&discrete(0.5));
        let (effect, _) = relative_rmse(&out, &without);
        let mut sv = st.clone();
        sv.scattering = Some(one(light, Shadows::Volume { cell: 1, step: 0.5 }));
        let (rel_sv, _) = relative_rmse(&Case::new(&sv_on, &tf, cam, sv).render(&mut r1), &exact);
        println!(
            "one-voxel feature: deep shadow map vs exact shadow rays {rel:.2e} (max {mx:.2e}), shadow volume (cell 1) {rel_sv:.2e}; the voxel and its shadow change the image by {effect:.2e}"
        );
        assert!(effect > 5.0 * rel, "the feature's shadow is resolved");
        assert!(
            rel < 0.01 || rel < rel_sv,
            "{rel:.3e} (shadow volume {rel_sv:.3e})"
        );
        drop(r1);
    }
    finish(gpu);
}

/// An isosurface lit by the scattering lights through deep shadow maps
/// (`RenderSettings::iso_lit`): a torus lit from low beside it (the near
/// side of the ring shadows the far side) by a directional and a point
/// light, against the reference's exact shadow rays (from the same
/// offset point, through the same solid: the torus's inside as an opaque
/// medium). A hit's shadow is a step across the solid's silhouette seen
/// from the light, which the map blurs over about a texel (0.29 voxel at
/// 256^2) plus a light step (0.5 voxel): ~0.6 pixel at this view (64^2
/// over ~55 voxels). So a pixel errs by a large fraction only on a shadow
/// edge: such pixels must be under a tenth of the pixels the shadows
/// darken by as much (an edge band of < 1 pixel along shadows tens of
/// pixels across; the shadows darken over 5 % of the torus here), and the
/// mean brightness within 1 % of the reference's.
/// Then the iso value moves: the solid changes, the map is rebuilt.
#[test]
fn deep_shadow_maps_light_an_isosurface() {
    let gpu = gpu();
    {
        let v = sdf(
            rtvg::volume::GeneratedKind::Torus {
                major: 0.55,
                minor: 0.25,
            },
            48,
        );
        let tf = shell_tf();
        let mut r = bricked(&gpu, &v, 16);
        let mut st = settings(96, 96, 0.5);
        st.blend = rtvg::model::BlendMode::Iso;
        st.iso_value = 0.0;
        st.shading = true;
        let mut sc = lit(deep(0.01, 256), DVec3::new(1.0, 0.2, 0.18));
        sc.lights[1].kind = LightKind::Point {
            position: DVec3::new(-40.0, 5.0, 12.0),
        };
        st.scattering = Some(sc);
        assert!(st.iso_lit());
        let mut case = Case::new(&v, &tf, orbit(&v, 20.0, 50.0), st.clone());
        let mut builds = 0;
        // One-pass at two iso values, then the deferred pipeline (the
        // curvature pass's normal).
        for (iso, shading) in [
            (0.0, rtvg::model::IsoShading::March),
            (0.05, rtvg::model::IsoShading::March),
            (0.05, rtvg::model::IsoShading::Deferred),
        ] {
            case.settings.iso_value = iso;
            case.settings.iso_shading = shading;
            let out = case.render(&mut r);
            let rf = case.reference(&discrete(0.5));
            let free = case.reference(&ReferenceOptions {
                ignore_iso_shadows: true,
                ..discrete(0.5)
            });
            let peak = rf.pixels.iter().map(|p| p[0]).fold(0.0, f64::max);
            let (mut bad, mut shadowed, mut covered) = (0, 0, 0);
            let (mut mg, mut mr) = (0.0, 0.0);
            for ((g, p), u) in out.hdr.iter().zip(&rf.pixels).zip(&free.pixels) {
                if p[3] > 0.0 {
                    covered += 1;
                }
                for c in 0..3 {
                    mg += g[c] as f64;
                    mr += p[c];
                }
                if (g[0] as f64 - p[0]).abs() > 0.1 * peak {
                    bad += 1;
                }
                if u[0] - p[0] > 0.1 * peak {
                    shadowed += 1;
                }
            }
            let (rel, mx) = relative_rmse(&out, &rf);
            let s = r.deep_shadow_map().expect("a map").clone();
            println!(
                "lit torus, iso {iso}, {shading:?} (deep shadow map 256^2, epsilon 0.01): {bad} pixels off by > 10 % of the peak, {shadowed} darkened by the shadows, of {covered}; mean {:.4} of the reference's; relative RMSE {rel:.2e} (max {mx:.2e}); {} of {} tiles built, {} node bricks",
                mg / mr,
                s.tiles_built,
                s.tiles,
                s.bricks_used
            );
            assert!(shadowed > covered / 20, "the torus shadows itself");
            assert!(
                10 * bad < shadowed,
                "iso {iso}: {bad} bad pixels, {shadowed} shadowed"
            );
            assert!(
                (mg / mr - 1.0).abs() < 0.01,
                "iso {iso}: mean {:.4}",
                mg / mr
            );
            // (The deferred frame drops the gradient pool, a residency
            // change: it may build again.)
            if shading == rtvg::model::IsoShading::March {
                assert!(s.builds > builds, "iso {iso}: built for this iso value");
            }
            builds = s.builds;
        }
    }
    finish(gpu);
}

/// Meshes receive shadows through deep shadow maps (RenderSettings::
/// meshes_lit): lit by the scattering model's lights, each through the
/// map's medium depth at the hit (offset along the normal) and the
/// occluder hierarchy for the meshes' own shadows. A floor below the ball
/// of medium takes the ball's soft shadow (through the map) and the hard
/// shadows of a sphere outside the volume box and of one inside it (by
/// the hierarchy, as the reference's exact shadow rays; the first's lies
/// outside the map's footprint, where no medium is).
///
/// Against the reference's exact shadow rays from the same offset point:
/// the map holds V within epsilon = 0.01 (1 % of a light's term), and its
/// texels (0.21 world units) blur the medium's shadow edge over one
/// texel, against the Gaussian ball's shadow penumbra of several voxels:
/// well under 10 % of the peak except at the meshes' hard shadow edges,
/// where the GPU's f32 hit (and so its offset point and shadow ray)
/// differs from the f64 one by ~1e-5 and a pixel whose centre lies within
/// that of an edge can flip, and at the meshes' silhouettes, whose
/// coverage the rasterizer and the f64 intersection decide differently
/// (one pixel here, off by the floor's full brightness: it dominates the
/// RMSE, which is printed, not asserted). Those are a few pixels: the
/// bound is a tenth of the pixels the shadows darken by more than 10 % of
/// the peak, and the mean brightness within 1 %.
#[test]
fn deep_shadow_maps_shadow_meshes() {
    use rtvg::geometry::{transform, Geometry, Material, Mesh, MeshInstance};
    let gpu = gpu();
    {
        let (v, tf) = ball();
        let mut r = bricked(&gpu, &v, 8);
        let grey = Material {
            color: [0.8, 0.8, 0.8],
            ambient: 0.1,
            diffuse: 0.8,
            specular: 0.2,
            shininess: 20.0,
        };
        let geometry = Geometry::new(&[
            MeshInstance {
                mesh: Mesh::cube(),
                transform: transform(
                    DVec3::new(0.0, 0.0, -20.0),
                    DVec3::ZERO,
                    DVec3::new(70.0, 70.0, 1.0),
                ),
                material: grey,
            },
            MeshInstance {
                mesh: Mesh::sphere(24),
                transform: transform(DVec3::new(24.3, 6.2, -9.1), DVec3::ZERO, DVec3::splat(7.4)),
                material: Material {
                    color: [0.9, 0.4, 0.3],
                    ..Material::default()
                },
            },
            MeshInstance {
                mesh: Mesh::sphere(24),
                transform: transform(DVec3::new(-9.2, 7.3, -6.1), DVec3::ZERO, DVec3::splat(6.2)),
                material: grey,
            },
        ])
        .unwrap();
        let cam = rtvg::model::Camera::orbit(DVec3::new(2.0, 0.0, -14.0), 25.0, 45.0, 95.0, 40.0);
        let mut st = settings(96, 96, 0.5);
        let mut sc = lit(deep(0.01, 256), DVec3::new(0.25, 0.2, 1.0));
        sc.lights[1].kind = LightKind::Point {
            position: DVec3::new(-20.0, 25.0, 30.0),
        };
        sc.lights[1].intensity = [400.0, 420.0, 450.0];
        st.scattering = Some(sc);
        assert!(st.meshes_lit());
        let mut case = Case::new(&v, &tf, cam, st);
        case.geometry = Some(&geometry);
        let out = case.render(&mut r);
        let rf = case.reference(&discrete(0.5));
        let free = case.reference(&ReferenceOptions {
            ignore_iso_shadows: true,
            ..discrete(0.5)
        });
        let peak = rf.pixels.iter().map(|p| p[1]).fold(0.0, f64::max);
        let (mut bad, mut shadowed) = (0, 0);
        let (mut mg, mut mr) = (0.0, 0.0);
        for ((g, p), u) in out.hdr.iter().zip(&rf.pixels).zip(&free.pixels) {
            for c in 0..3 {
                mg += g[c] as f64;
                mr += p[c];
            }
            if (g[1] as f64 - p[1]).abs() > 0.1 * peak {
                bad += 1;
            }
            if u[1] - p[1] > 0.1 * peak {
                shadowed += 1;
            }
        }
        if let Ok(dir) = std::env::var("RTVG_DUMP") {
            let img = |px: Vec<[f64; 3]>, name: &str| {
                let mut im = image::RgbImage::new(96, 96);
                for (i, p) in px.iter().enumerate() {
                    let q = p.map(|x| (255.0 * (x / peak).clamp(0.0, 1.0)) as u8);
                    im.put_pixel(i as u32 % 96, i as u32 / 96, image::Rgb(q));
                }
                im.save(format!("{dir}/{name}.png")).unwrap();
            };
            img(
                out.hdr
                    .iter()
                    .map(|g| [g[0] as f64, g[1] as f64, g[2] as f64])
                    .collect(),
                "gpu",
            );
            img(
                rf.pixels.iter().map(|p| [p[0], p[1], p[2]]).collect(),
                "ref",
            );
            img(
                free.pixels.iter().map(|p| [p[0], p[1], p[2]]).collect(),
                "free",
            );
        }
        let (rel, mx) = relative_rmse(&out, &rf);
        let (effect, _) = relative_rmse(&out, &free);
        let s = r.deep_shadow_map().expect("a map").clone();
        println!(
            "meshes lit through the deep shadow map (256^2, epsilon 0.01): {bad} of {} pixels off by > 10 % of the peak, {shadowed} darkened by the shadows; mean {:.4} of the reference's; relative RMSE {rel:.2e} (max {mx:.2e}), the shadows change the image by {effect:.2e}; {} of {} tiles built",
            out.hdr.len(),
            mg / mr,
            s.tiles_built,
            s.tiles,
        );
        assert!(shadowed > out.hdr.len() / 20, "the floor takes shadows");
        assert!(10 * bad < shadowed, "{bad} bad pixels, {shadowed} shadowed");
        assert!((mg / mr - 1.0).abs() < 0.01, "mean {:.4}", mg / mr);
        // The ball's shadow alone (the meshes cast none onto each other in
        // this reference): the map's share.
        let mesh_free = case.reference(&ReferenceOptions {
            ignore_mesh_shadows: true,
            ..discrete(0.5)
        });
        let mesh_shadowed = mesh_free
            .pixels
            .iter()
            .zip(&rf.pixels)
            .filter(|(u, p)| u[1] - p[1] > 0.1 * peak)
            .count();
        println!(
            "the meshes' shadows on each other darken {mesh_shadowed} pixels by > 10 % of the peak"
        );
        assert!(
            mesh_shadowed >= 40,
            "the spheres shadow the floor: {mesh_shadowed}"
        );
        // Without the light model the meshes are lit by [light] again and
        // no lit pipeline is used.
        case.settings.scattering = None;
        let plain = case.render(&mut r);
        let prf = case.reference(&discrete(0.5));
        let ppeak = prf.pixels.iter().map(|p| p[1]).fold(0.0, f64::max);
        let off = plain
            .hdr
            .iter()
            .zip(&prf.pixels)
            .filter(|(g, p)| (g[1] as f64 - p[1]).abs() > 0.1 * ppeak)
            .count();
        println!("meshes under [light] again: {off} pixels off by > 10 % of the peak");
        // Only silhouette pixels, whose coverage the rasterizer and the
        // f64 intersection may decide differently.
        assert!(off <= 5, "plain meshes: {off} pixels off");
    }
    finish(gpu);
}

/// Hybrid frames lit through deep shadow maps (RenderSettings::hybrid_lit):
/// the DVR samples behind the first crossing scatter the lights, each
/// surface is lit as the lit isosurface times its opacity, and the map's
/// light rays take the TF's medium plus -ln(1 - opacity) at each surface
/// crossed (glsl/light/dsm_build.comp crossings_depth, the reference's
/// shadow_depth). A torus with two translucent surfaces round an opaque
/// core, lit by a directional and a point light.
///
/// Against the reference's exact shadow rays at the same view samples:
/// the map holds V within epsilon = 0.01 and puts each crossing at the
/// end of the light step it falls in (a step of tau, lerped over one
/// step: 0.5 voxels), so a sample within a step of a surface's crossing
/// along the light can be off by that crossing's share; the surfaces
/// themselves are looked up off the surface (the normal offset). Those
/// are a few pixels where the light grazes a surface: the bound is a
/// tenth of the pixels the surfaces' and the medium's shadows darken by
/// more than 10 % of the peak, and the mean brightness within 1 %; and a
/// tenth of the pixels that the crossings along the light change by as
/// much (the reference whose light rays pass the surfaces).
#[test]
fn deep_shadow_maps_light_hybrid_frames() {
    use rtvg::model::Isosurface;
    let gpu = gpu();
    {
        let v = rtvg::volume::Generated {
            kind: rtvg::volume::GeneratedKind::Torus {
                major: 0.55,
                minor: 0.3,
            },
            dims: [44, 40, 28],
            spacing: [1.0, 1.1, 0.9],
        }
        .build()
        .unwrap();
        let cp = |value, color, opacity| ControlPoint {
            value,
            color,
            opacity,
        };
        let tf = TransferFunction::new(vec![
            cp(-0.3, [1.0, 0.55, 0.1], 0.6),
            cp(-0.12, [1.0, 0.3, 0.05], 0.0),
            cp(1.0, [0.0, 0.0, 0.0], 0.0),
        ])
        .unwrap();
        let mut r = bricked(&gpu, &v, 8);
        let mut st = settings(80, 80, 0.5);
        st.blend = rtvg::model::BlendMode::Hybrid;
        st.shading = true;
        st.iso_min_step = 0.0;
        st.isosurfaces = vec![
            Isosurface {
                value: 0.0,
                opacity: 0.3,
                color: Some([0.6, 0.75, 1.0]),
            },
            Isosurface {
                value: -0.08,
                opacity: 0.5,
                color: None,
            },
        ];
        let mut sc = lit(deep(0.01, 256), DVec3::new(0.6, 0.3, 1.0));
        sc.lights[1].kind = LightKind::Point {
            position: DVec3::new(-45.0, 10.0, 20.0),
        };
        st.scattering = Some(sc);
        assert!(st.hybrid_lit());
        let case = Case::new(&v, &tf, orbit(&v, 30.0, 35.0), st);
        let out = case.render(&mut r);
        let rf = case.reference(&discrete(0.5));
        let free = case.reference(&ReferenceOptions {
            ignore_iso_shadows: true,
            ..discrete(0.5)
        });
        let peak = rf.pixels.iter().map(|p| p[0]).fold(0.0, f64::max);
        let count = |a: &[[f64; 4]], b: &dyn Fn(usize) -> f64| {
            a.iter()
                .enumerate()
                .filter(|(i, p)| (b(*i) - p[0]).abs() > 0.1 * peak)
                .count()
        };
        let bad = count(&rf.pixels, &|i| out.hdr[i][0] as f64);
        let shadowed = count(&rf.pixels, &|i| free.pixels[i][0]);
        let mean = |f: &dyn Fn(usize) -> f64| (0..rf.pixels.len()).map(f).sum::<f64>();
        let m_ref = mean(&|i| rf.pixels[i][0] + rf.pixels[i][1] + rf.pixels[i][2]);
        let m_gpu = mean(&|i| (out.hdr[i][0] + out.hdr[i][1] + out.hdr[i][2]) as f64);
        let (rel, mx) = relative_rmse(&out, &rf);
        println!(
            "hybrid lit through the deep shadow map (256^2, epsilon 0.01): {bad} pixels off by > 10 % of the peak, {shadowed} darkened by the surfaces' shadows; mean {:.4} of the reference's; relative RMSE {rel:.2e} (max {mx:.2e})",
            m_gpu / m_ref
        );
        assert!(shadowed > 50, "the surfaces take shadows: {shadowed}");
        assert!(10 * bad < shadowed, "{bad} bad pixels, {shadowed} shadowed");
        assert!(
            (m_gpu / m_ref - 1.0).abs() < 0.01,
            "mean {:.4}",
            m_gpu / m_ref
        );
        // The crossings' share: the reference whose light rays pass the
        // surfaces unattenuated.
        let no_cross = case.reference(&ReferenceOptions {
            light_ignores_surfaces: true,
            ..discrete(0.5)
        });
        let crossing = count(&rf.pixels, &|i| no_cross.pixels[i][0]);
        println!("the surfaces' crossings along the light change {crossing} pixels by > 10 % of the peak");
        assert!(
            10 * bad < crossing,
            "{bad} bad pixels, {crossing} changed by the crossings"
        );
    }
    finish(gpu);
}

/// Deep shadow maps carry every directional light's indirect light (one
/// low-resolution grid along each one's travel). Without emission and
/// ambient light a frame is linear in its lights: each light's map and
/// grid are fitted to the active bricks alone (the same for a light alone
/// or beside another), so the frame lit by two lights equals the sum of
/// the frames lit by each, to f32 rounding of the sums (1e-5 relative
/// bounds it with a margin), in either order. A frame that dropped the
/// second light's grid would differ by that light's indirect light,
/// printed beside (far above the bound).
#[test]
fn deep_shadow_maps_carry_every_directional_lights_indirect_light() {
    let gpu = gpu();
    {
        let (v, tf) = ball();
        let mut r = bricked(&gpu, &v, 8);
        let cam = orbit(&v, 30.0, 20.0);
        let a = (DVec3::new(1.0, 0.5, 1.0), [2.0, 1.8, 1.5]);
        let b = (DVec3::new(-0.8, 0.3, 0.6), [0.9, 1.2, 1.6]);
        let frame = |r: &mut rtvg::render::Renderer,
                     lights: &[(DVec3, [f64; 3])],
                     multiple: Option<f64>| {
            let mut sc = lit(deep(0.01, 128), a.0);
            sc.lights = lights
                .iter()
                .map(|&(d, intensity)| LightSource {
                    kind: LightKind::Directional {
                        toward: d.normalize(),
                    },
                    intensity,
                })
                .collect();
            sc.emission = 0.0;
            sc.ambient = 0.0;
            sc.albedo = [0.95, 0.85, 0.6];
            sc.multiple = multiple;
            let mut st = settings(48, 48, 0.5);
            st.scattering = Some(sc);
            let out = Case::new(&v, &tf, cam, st).render(r);
            let grids = r.deep_shadow_map().unwrap().indirect.len();
            (out, grids)
        };
        let sum = |x: &rtvg::render::FrameOutput, y: &rtvg::render::FrameOutput| -> Vec<[f32; 4]> {
            x.hdr
                .iter()
                .zip(&y.hdr)
                .map(|(p, q)| [p[0] + q[0], p[1] + q[1], p[2] + q[2], 0.0])
                .collect()
        };
        let rel = |x: &[[f32; 4]], y: &[[f32; 4]]| {
            let (mut e, mut n) = (0.0f64, 0.0f64);
            for (p, q) in x.iter().zip(y) {
                for c in 0..3 {
                    e += (p[c] as f64 - q[c] as f64).powi(2);
                    n += (q[c] as f64).powi(2);
                }
            }
            (e / n).sqrt()
        };
        let (ab, g_ab) = frame(&mut r, &[a, b], Some(15.0));
        let (ba, _) = frame(&mut r, &[b, a], Some(15.0));
        let (only_a, g_a) = frame(&mut r, &[a], Some(15.0));
        let (only_b, _) = frame(&mut r, &[b], Some(15.0));
        let (b_direct, _) = frame(&mut r, &[b], None);
        assert_eq!((g_ab, g_a), (2, 1), "a grid per directional light");
        let parts = sum(&only_a, &only_b);
        let e_ab = rel(&ab.hdr, &parts);
        let e_ba = rel(&ba.hdr, &parts);
        let dropped = sum(&only_a, &b_direct);
        let e_drop = rel(&dropped, &parts);
        println!(
            "two directional lights' indirect light: the frame against the sum of each light's {e_ab:.2e} ({e_ba:.2e} in the other order); without the second light's grid it would differ by {e_drop:.2e}"
        );
        assert!(
            e_ab < 1e-5 && e_ba < 1e-5,
            "superposition {e_ab:.3e}, {e_ba:.3e}"
        );
        assert!(
            e_drop > 100.0 * e_ab.max(1e-7),
            "the second grid matters: {e_drop:.3e}"
        );
    }
    finish(gpu);
}
