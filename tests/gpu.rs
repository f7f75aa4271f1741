//! GPU tests on lavapipe (or RTVG_DEVICE), validation on: every test ends
//! with `finish`, which fails on any validation message or leaked allocation.

use crate::common;

use common::*;
use glam::DVec3;
use rtvg::model::{BlendMode, Camera, RaycastStage, ValueMap};
use rtvg::reference::{ray_box, FieldSource, ReferenceOptions};
use rtvg::render::Renderer;
use rtvg::tf::{ControlPoint, TransferFunction};
use rtvg::volume::{Generated, GeneratedKind, Volume, VoxelData};
use std::path::Path;

fn ml(dims: [usize; 3], spacing: [f64; 3]) -> Volume {
    Generated {
        kind: GeneratedKind::MarschnerLobb,
        dims,
        spacing,
    }
    .build()
    .unwrap()
}

// Parity tolerances for the GPU against the reference sampling the same
// positions (`ReferenceOptions::discrete`), so only arithmetic differs:
// - f32 vs f64: each composited sample adds a relative rounding error of a
//   few 1e-7; over the <= 2 * 41 * sqrt(3) / 0.5 ~ 300 samples of a ray the
//   colour error stays below 300 * 4e-7 * 1 ~ 1.2e-4.
// - The GPU's TF is a 4096-entry table over the TF domain, interpolated
//   linearly: exact for a piecewise-linear TF except in the bins holding a
//   control point, where the error is at most |slope jump| * bin / 4. The
//   smooth TF's largest slope jump is ~1.5 opacity per domain (domain 1,
//   bin 1/4095): 1e-4 in opacity per sample, ~1e-3 over a ray at worst.
// - Sample positions come from interpolated rasterized ray starts: f32
//   position error ~1e-6 of the extent; times |grad| <= ~3 per voxel of the
//   Marschner-Lobb field, 1e-5 in value — negligible.
// So RMSE < 2e-3 and p99 < 5e-3. The last sample of a ray flips in or out
// when t_k lies within rounding of the ray length (probability ~1e-5 per
// ray), so the max is not bounded; the p99 is.
const PARITY_RMSE: f64 = 2e-3;
const PARITY_P99: f64 = 5e-3;

#[test]
fn dvr_matches_reference_marschner_lobb_unshaded_and_shaded() {
    let gpu = gpu();
    let v = ml([41, 41, 41], [1.0; 3]);
    let tf = smooth_tf(0.0, 1.0, 0.3);
    let mut r = Renderer::new(&gpu, &v).unwrap();
    let grads = [
        rtvg::model::Gradients::OnTheFly,
        rtvg::model::Gradients::Precomputed,
    ];
    for (shading, gradients) in [(false, grads[0]), (true, grads[0]), (true, grads[1])] {
        let mut s = settings(64, 64, 0.5);
        s.shading = shading;
        s.gradients = gradients;
        let case = Case::new(&v, &tf, orbit(&v, 30.0, 20.0), s);
        let out = case.render(&mut r);
        let st = stats(diffs(&out, &case.reference(&discrete(0.5))));
        eprintln!(
            "ML shading={shading} {gradients:?}: rmse {:.2e} p99 {:.2e} max {:.2e}",
            st.rmse, st.p99, st.max
        );
        assert!(out.hdr.iter().any(|p| p[3] > 0.2), "image is empty");
        // Shading multiplies colours by at most ka + kd + ks = 1.25: the same
        // bounds hold for gradients computed like the reference's
        // (on-the-fly). The default precomputed pool stores each component
        // as round(G / scale * 32767), scale = the slot's largest |G|, so
        // each component is off by <= scale / 65534 and the unit normal by
        // <= sqrt(3) scale / (65534 |G|). Blinn-Phong changes by at most
        // kd |dn| + ks n_s |dn| (shininess 32, ks 0.3: ~10 |dn|) per
        // sample. Where |G| >= scale / 100 (all but the flattest 1 % of
        // samples of this smooth field) that is <= 10 * 1.7 * 100 / 65534
        // ~ 2.6e-2 of one sample's colour, times its opacity (<= 0.3 * 0.5
        // step-corrected ~ 0.16): 4e-3 per ray at worst, ~1e-3 typical; the
        // flattest samples shade to the ambient term either way. So RMSE <
        // 2e-3 still, and p99 < 5e-3 + 4e-3.
        let p99 = if gradients == grads[1] {
            PARITY_P99 + 4e-3
        } else {
            PARITY_P99
        };
        assert!(
            st.rmse < PARITY_RMSE && st.p99 < p99,
            "{gradients:?}: rmse {} p99 {}",
            st.rmse,
            st.p99
        );
    }
    drop(r);
    finish(gpu);
}

#[test]
fn fragment_stage_equals_compute_stage() {
    // The same ray caster body in two entry points: identical arithmetic, so
    // the images agree to f32 rounding of the different position source
    // (gl_FragCoord vs the invocation id are both exact integers): 1e-6.
    let gpu = gpu();
    let v = ml([30, 34, 26], [1.0, 1.0, 1.5]);
    let tf = smooth_tf(0.0, 1.0, 0.5);
    let mut r = Renderer::new(&gpu, &v).unwrap();
    for (shading, pre) in [(false, false), (true, true)] {
        let mut s = settings(40, 36, 0.7);
        s.shading = shading;
        s.preintegrated = pre;
        s.jitter = true;
        let mut case = Case::new(&v, &tf, orbit(&v, 45.0, 10.0), s.clone());
        case.settings.raycast_stage = RaycastStage::Compute;
        let a = case.render(&mut r);
        case.settings.raycast_stage = RaycastStage::Fragment;
        let b = case.render(&mut r);
        assert_eq!(a.samples, b.samples);
        let d = a
            .hdr
            .iter()
            .zip(&b.hdr)
            .flat_map(|(x, y)| (0..4).map(move |i| (x[i] - y[i]).abs()))
            .fold(0.0f32, f32::max);
        assert!(d <= 1e-6, "compute vs fragment differ by {d}");
    }
    drop(r);
    finish(gpu);
}

#[test]
fn mip_matches_reference() {
    let gpu = gpu();
    let v = ml([33, 30, 27], [1.0; 3]);
    let tf = smooth_tf(0.0, 1.0, 0.8);
    let mut r = Renderer::new(&gpu, &v).unwrap();
    let mut s = settings(48, 48, 0.5);
    s.blend = BlendMode::Mip;
    let case = Case::new(&v, &tf, orbit(&v, 60.0, -30.0), s);
    let out = case.render(&mut r);
    let st = stats(diffs(&out, &case.reference(&discrete(0.5))));
    eprintln!("MIP: rmse {:.2e} p99 {:.2e}", st.rmse, st.p99);
    // One TF lookup of the maximum: the table error (1e-4) and f32 trilinear
    // error (1e-6) only.
    assert!(st.rmse < 1e-3 && st.p99 < 2e-3);
    drop(r);
    finish(gpu);
}

#[test]
fn every_voxel_type_and_anisotropic_spacing() {
    let gpu = gpu();
    let base = ml([29, 23, 37], [1.0, 2.0, 0.5]);
    let VoxelData::F32(f) = &base.data else {
        unreachable!()
    };
    let p = Path::new("test");
    // The same field stored four ways; the value map takes stored values
    // back to [0, 1] so one TF serves all.
    let vols: Vec<(Volume, ValueMap)> = vec![
        (
            Volume::new(
                p,
                base.dims,
                base.spacing,
                VoxelData::U8(f.iter().map(|x| (x * 255.0).round() as u8).collect()),
            )
            .unwrap(),
            ValueMap {
                slope: 1.0 / 255.0,
                intercept: 0.0,
            },
        ),
        (
            Volume::new(
                p,
                base.dims,
                base.spacing,
                VoxelData::U16(f.iter().map(|x| (x * 65535.0).round() as u16).collect()),
            )
            .unwrap(),
            ValueMap {
                slope: 1.0 / 65535.0,
                intercept: 0.0,
            },
        ),
        (
            Volume::new(
                p,
                base.dims,
                base.spacing,
                VoxelData::I16(
                    f.iter()
                        .map(|x| (x * 60000.0 - 30000.0).round() as i16)
                        .collect(),
                ),
            )
            .unwrap(),
            ValueMap {
                slope: 1.0 / 60000.0,
                intercept: 0.5,
            },
        ),
        (base.clone(), ValueMap::default()),
    ];
    let tf = smooth_tf(0.0, 1.0, 0.4);
    for (v, vm) in &vols {
        let mut r = Renderer::new(&gpu, v).unwrap();
        let mut case = Case::new(v, &tf, orbit(v, 200.0, 35.0), settings(48, 40, 0.5));
        case.value_map = *vm;
        let out = case.render(&mut r);
        let st = stats(diffs(&out, &case.reference(&discrete(0.5))));
        eprintln!("{}: rmse {:.2e} p99 {:.2e}", v.dtype(), st.rmse, st.p99);
        assert!(
            out.hdr.iter().any(|p| p[3] > 0.1),
            "{}: empty image",
            v.dtype()
        );
        assert!(
            st.rmse < PARITY_RMSE && st.p99 < PARITY_P99,
            "{}: rmse {} p99 {}",
            v.dtype(),
            st.rmse,
            st.p99
        );
    }
    finish(gpu);
}

/// Analytic alpha of a ray through a constant slab: 1 - (1 - a)^(d / unit)
/// with d the chord inside the box beyond the near plane.
fn slab_alpha(v: &Volume, cam: &Camera, w: u32, h: u32, x: u32, y: u32, a: f64) -> Option<f64> {
    let dir = cam.ray_dir(x as f64, y as f64, w, h);
    let (t0, t1) = ray_box(cam.eye, dir, v.box_min(), v.box_max())?;
    let t0 = t0.max(cam.near / dir.dot(cam.basis().2));
    (t1 > t0).then(|| 1.0 - (1.0 - a).powf(t1 - t0))
}

#[test]
fn slab_transmittance_camera_outside_on_face_and_inside() {
    // Constant density, TF opacity a per voxel: exact transmittance
    // T = exp(-sigma d), sigma = -ln(1 - a). The GPU takes N samples with
    // |N h - d| <= h/2 (midpoints, no jitter), so
    // |alpha_gpu - alpha| = T |(1-a)^(Nh - d) - 1| <= T (e^(sigma h/2) - 1),
    // plus f32 rounding (1e-5).
    let gpu = gpu();
    for spacing in [[1.0, 1.0, 1.0], [1.0, 2.0, 0.5]] {
        let v = Generated {
            kind: GeneratedKind::Slab { density: 1.0 },
            dims: [16, 12, 20],
            spacing,
        }
        .build()
        .unwrap();
        let a = 0.1;
        let tf = TransferFunction::new(vec![
            ControlPoint {
                value: 0.0,
                color: [1.0; 3],
                opacity: a,
            },
            ControlPoint {
                value: 2.0,
                color: [1.0; 3],
                opacity: a,
            },
        ])
        .unwrap();
        let mut r = Renderer::new(&gpu, &v).unwrap();
        let half = v.box_max().x;
        let (w, h) = (40, 32);
        // Along +x through the -x... face: outside, just outside, exactly on
        // the face, just inside, deep inside, at the centre.
        let mut centre_alpha = Vec::new();
        for ex in [3.0, 1.5, 1.0 + 1e-4, 1.0, 1.0 - 1e-4, 0.5, 0.0] {
            let eye = DVec3::new(ex * half, 0.3, -0.2);
            let mut cam = Camera {
                eye,
                target: eye - DVec3::new(1.0, 0.1, 0.05),
                up: DVec3::Z,
                fov_y: 60.0,
                near: 1e-3,
                far: 1e3,
            };
            cam.far = 1e3;
            let mut s = settings(w, h, 0.5);
            s.opacity_unit = Some(1.0);
            let case = Case::new(&v, &tf, cam, s);
            let out = case.render(&mut r);
            let sigma = -(1.0f64 - a).ln();
            // Half a step (step 0.5 voxel of the smallest spacing).
            let hw = 0.25 * spacing.iter().cloned().fold(f64::INFINITY, f64::min);
            // A chord longer than a whole step always holds a sample.
            let al_step = 1.0 - (1.0 - a).powf(4.0 * hw);
            let mut holes = 0;
            for y in 0..h {
                for x in 0..w {
                    let g = out.hdr[(y * w + x) as usize];
                    match slab_alpha(&v, &cam, w, h, x, y, a) {
                        Some(al) => {
                            let tol = (1.0 - al) * ((sigma * hw).exp() - 1.0) + 1e-5;
                            if al > al_step && g[3] == 0.0 {
                                holes += 1;
                            }
                            assert!(
                                (g[3] as f64 - al).abs() <= tol,
                                "eye x {ex}: pixel ({x},{y}) alpha {} vs analytic {al} (tol {tol})",
                                g[3]
                            );
                            // White emission: colour equals alpha.
                            assert!((g[0] - g[3]).abs() < 1e-5);
                        }
                        None => assert!(
                            g[3] <= 1e-6,
                            "eye x {ex}: pixel ({x},{y}) outside the box has alpha {}",
                            g[3]
                        ),
                    }
                }
            }
            assert_eq!(
                holes, 0,
                "eye x {ex}: pixels with no volume where the ray crosses it"
            );
            centre_alpha.push(out.hdr[((h / 2) * w + w / 2) as usize][3] as f64);
        }
        // Continuity as the camera crosses the face: the steps 1+1e-4 -> 1 ->
        // 1-1e-4 change the chord by 1e-4 * half, so alpha may change by at
        // most one sample's opacity (a sample entering) plus that.
        for k in 2..4 {
            assert!(
                (centre_alpha[k] - centre_alpha[k + 1]).abs() < 0.06,
                "jump at the face: {centre_alpha:?}"
            );
        }
        drop(r);
    }
    finish(gpu);
}

#[test]
fn jittered_and_preintegrated_converge_to_continuous_reference() {
    // Against the continuous reference (h_ref = 1/16 voxel): point sampling
    // error shrinks with the step; pre-integration at a large step has less
    // error than point sampling at the same step (its table integrates each
    // segment's TF exactly for linear data).
    let gpu = gpu();
    // A smooth field (sphere SDF, nearly linear between samples) under a
    // sharp TF peak: the case pre-integration is for (high frequencies from
    // the TF, not from the data). Point sampling at large steps misses the
    // peak; the table integrates it.
    let v = Generated {
        kind: GeneratedKind::Sphere { radius: 0.6 },
        dims: [40; 3],
        spacing: [1.0; 3],
    }
    .build()
    .unwrap();
    let tf = TransferFunction::new(vec![
        ControlPoint {
            value: -0.2,
            color: [0.2, 0.3, 0.9],
            opacity: 0.02,
        },
        ControlPoint {
            value: -0.03,
            color: [0.2, 0.3, 0.9],
            opacity: 0.02,
        },
        ControlPoint {
            value: 0.0,
            color: [1.0, 0.8, 0.3],
            opacity: 0.7,
        },
        ControlPoint {
            value: 0.03,
            color: [0.2, 0.3, 0.9],
            opacity: 0.0,
        },
        ControlPoint {
            value: 1.0,
            color: [0.2, 0.3, 0.9],
            opacity: 0.0,
        },
    ])
    .unwrap();
    let mut r = Renderer::new(&gpu, &v).unwrap();
    let cam = orbit(&v, 20.0, 30.0);
    let reference = Case::new(&v, &tf, cam, settings(48, 48, 1.0)).reference(&ReferenceOptions {
        field: FieldSource::Trilinear,
        threads: 2,
        ..Default::default()
    });
    let mut err = |step: f64, pre: bool, jitter: bool| {
        let mut s = settings(48, 48, step);
        s.preintegrated = pre;
        s.jitter = jitter;
        let out = Case::new(&v, &tf, cam, s).render(&mut r);
        stats(diffs(&out, &reference)).rmse
    };
    let (e_small, e_large) = (err(0.25, false, false), err(2.0, false, false));
    let e_pre = err(2.0, true, false);
    let e_jit = err(0.25, false, true);
    eprintln!("rmse: point 0.25 {e_small:.4}, point 2.0 {e_large:.4}, preint 2.0 {e_pre:.4}, jittered 0.25 {e_jit:.4}");
    assert!(e_small < 0.5 * e_large, "error does not fall with the step");
    assert!(
        e_pre < 0.5 * e_large,
        "pre-integration does not beat point sampling at step 2"
    );
    // Jitter trades the bias for noise of the same order: within 2x.
    assert!(e_jit < 2.0 * e_small + 1e-3);
    drop(r);
    finish(gpu);
}

#[test]
fn tiny_volume_and_transparent_and_opaque_tfs() {
    let gpu = gpu();
    // A 1x1x1 volume, a 2x1x1 one: clamp-to-edge everywhere, no NaN.
    for dims in [[1, 1, 1], [2, 1, 1], [1, 3, 1]] {
        let v = Volume::new(
            Path::new("tiny"),
            dims,
            [1.0; 3],
            VoxelData::F32(vec![0.7; dims[0] * dims[1] * dims[2]]),
        )
        .unwrap();
        let tf = smooth_tf(0.0, 1.0, 0.5);
        let mut r = Renderer::new(&gpu, &v).unwrap();
        let mut s = settings(16, 16, 0.5);
        s.shading = true; // zero gradient everywhere: the no-direction branch
        let case = Case::new(&v, &tf, orbit(&v, 10.0, 10.0), s);
        let out = case.render(&mut r);
        assert!(out.hdr.iter().all(|p| p.iter().all(|c| c.is_finite())));
        let st = stats(diffs(&out, &case.reference(&discrete(0.5))));
        assert!(st.rmse < PARITY_RMSE, "{dims:?}: rmse {}", st.rmse);
    }
    let v = ml([24, 24, 24], [1.0; 3]);
    let mut r = Renderer::new(&gpu, &v).unwrap();
    // Fully transparent TF: nothing.
    let clear = TransferFunction::new(vec![ControlPoint {
        value: 0.0,
        color: [1.0; 3],
        opacity: 0.0,
    }])
    .unwrap();
    let out = Case::new(&v, &clear, orbit(&v, 0.0, 0.0), settings(24, 24, 0.5)).render(&mut r);
    assert!(out.hdr.iter().all(|p| p[3] == 0.0 && p[0] == 0.0));
    // Fully opaque TF: every ray that enters is opaque after its first
    // sample; with early termination rays take exactly one sample.
    let opaque = TransferFunction::new(vec![ControlPoint {
        value: 0.0,
        color: [0.5; 3],
        opacity: 1.0,
    }])
    .unwrap();
    let mut s = settings(24, 24, 0.5);
    s.early_termination = 0.99;
    s.shading = true;
    let out = Case::new(&v, &opaque, orbit(&v, 0.0, 0.0), s).render(&mut r);
    let hit: Vec<_> = out
        .hdr
        .iter()
        .zip(&out.samples)
        .filter(|(p, _)| p[3] > 0.0)
        .collect();
    assert!(!hit.is_empty());
    assert!(hit
        .iter()
        .all(|(p, &n)| p[3] == 1.0 && n == 1 && p.iter().all(|c| c.is_finite())));
    drop(r);
    finish(gpu);
}

#[test]
fn jitter_moves_samples_and_its_average_converges() {
    // Interleaved sampling offsets the ray start by a per-pixel, per-frame
    // fraction of the step. If it works: (1) frames with different indices
    // differ; (2) the average over frames integrates between the samples, so
    // at a large step (2 voxels) the mean of 16 jittered frames is much
    // closer to the continuous reference than the unjittered image, whose
    // error is the step's bias (wood grain). If jitter did nothing, the
    // average would equal the unjittered image and (2) would fail.
    let gpu = gpu();
    let v = ml([32, 32, 32], [1.0; 3]);
    let tf = smooth_tf(0.0, 1.0, 0.5);
    let mut r = Renderer::new(&gpu, &v).unwrap();
    let cam = orbit(&v, 25.0, 15.0);
    let reference = Case::new(&v, &tf, cam, settings(40, 40, 2.0)).reference(&ReferenceOptions {
        field: FieldSource::Trilinear,
        threads: 2,
        ..Default::default()
    });
    let mut s = settings(40, 40, 2.0);
    let plain = Case::new(&v, &tf, cam, s.clone()).render(&mut r);
    s.jitter = true;
    let n = 16;
    let mut mean = vec![[0f32; 4]; plain.hdr.len()];
    let mut frames = Vec::new();
    for k in 0..n {
        s.frame_index = k;
        let out = Case::new(&v, &tf, cam, s.clone()).render(&mut r);
        for (m, p) in mean.iter_mut().zip(&out.hdr) {
            for c in 0..4 {
                m[c] += p[c] / n as f32;
            }
        }
        frames.push(out.hdr);
    }
    let changed = frames[0]
        .iter()
        .zip(&frames[1])
        .filter(|(a, b)| (a[3] - b[3]).abs() > 1e-4)
        .count();
    assert!(
        changed > 100,
        "jitter does not change the image ({changed} pixels)"
    );
    let e_plain = stats(diffs(&plain, &reference)).rmse;
    let avg = rtvg::render::FrameOutput {
        hdr: mean,
        ..plain.clone()
    };
    let e_avg = stats(diffs(&avg, &reference)).rmse;
    eprintln!("step 2: unjittered rmse {e_plain:.4}, mean of {n} jittered frames {e_avg:.4}");
    assert!(
        e_avg < 0.5 * e_plain,
        "the jittered average does not converge"
    );
    drop(r);
    finish(gpu);
}

#[test]
fn eight_bit_output_matches_the_cpu_tone_map() {
    // The tone-map pass against its CPU twin (rtvg::model::tonemap) applied
    // to the GPU's own HDR buffer: background, exposure, every operator and
    // sRGB. f32 vs f64 and the unorm8 conversion's rounding differ by at
    // most one level (both round to nearest; pow in f32 is good to ~1e-6
    // relative, far below half a level, except right at a rounding edge).
    use rtvg::model::tonemap::ldr_pixel;
    use rtvg::model::ToneMap;
    let gpu = gpu();
    let v = ml([24, 24, 24], [1.0; 3]);
    let tf = smooth_tf(0.0, 1.0, 0.6);
    let mut r = Renderer::new(&gpu, &v).unwrap();
    for (op, exposure, bg) in [
        (ToneMap::Clamp, 1.0, [0.0, 0.0, 0.0, 1.0]),
        (ToneMap::Clamp, 3.0, [0.2, 0.1, 0.05, 1.0]),
        (ToneMap::Reinhard, 2.0, [0.5, 0.5, 0.5, 0.5]),
        (ToneMap::Aces, 0.7, [0.02, 0.02, 0.03, 1.0]),
    ] {
        let mut s = settings(32, 32, 0.5);
        s.shading = true;
        s.tonemap = op;
        s.exposure = exposure;
        s.background = bg;
        let out = Case::new(&v, &tf, orbit(&v, 30.0, 20.0), s).render(&mut r);
        let mut worst = 0i32;
        let mut distinct = std::collections::HashSet::new();
        for (i, p) in out.hdr.iter().enumerate() {
            let want = ldr_pixel(*p, bg, exposure, op);
            for c in 0..4 {
                let d = (out.ldr[4 * i + c] as i32 - want[c] as i32).abs();
                worst = worst.max(d);
            }
            distinct.insert(want);
        }
        eprintln!(
            "{op:?} exposure {exposure}: largest 8-bit difference {worst}, {} distinct colours",
            distinct.len()
        );
        assert!(distinct.len() > 20, "{op:?}: the image is nearly uniform");
        assert!(worst <= 1, "{op:?}: 8-bit output off by {worst} levels");
    }
    drop(r);
    finish(gpu);
}
