//! Bricked rendering on lavapipe, validation on: bricks must be invisible
//! (the unbricked CPU reference is matched within the parity tolerances of
//! tests/gpu.rs), empty space is skipped, and classification follows the TF.

use crate::common;

use common::*;
use glam::DVec3;
use rtvg::model::Camera;
use rtvg::render::{Renderer, RendererOptions};
use rtvg::tf::{ControlPoint, TransferFunction};
use rtvg::volume::{Generated, GeneratedKind, Volume, VoxelData};
use std::path::Path;

// Same derivation as tests/gpu.rs (PARITY_*): the GPU samples the same
// positions as the discrete reference; f32 arithmetic, the 4096-entry TF
// table and rasterized ray starts bound the differences. Bricking adds no
// error term: a slot's apron repeats the neighbour voxels exactly (clamped
// at the volume edge as the sampler clamps), so every trilinear fetch and
// every central difference reads the values the unbricked volume holds.
const PARITY_RMSE: f64 = 2e-3;
const PARITY_P99: f64 = 5e-3;

#[test]
fn bricks_are_seamless_for_values_and_gradients() {
    let gpu = gpu();
    // Dims that are not multiples of the brick size; anisotropic spacing.
    let v = Generated {
        kind: GeneratedKind::MarschnerLobb,
        dims: [37, 29, 23],
        spacing: [1.0, 1.3, 0.8],
    }
    .build()
    .unwrap();
    let tf = smooth_tf(0.0, 1.0, 0.35);
    for brick in [4, 8, 32] {
        let mut r = bricked(&gpu, &v, brick);
        for shading in [false, true] {
            let mut s = settings(56, 48, 0.5);
            s.shading = shading;
            let case = Case::new(&v, &tf, orbit(&v, 25.0, 15.0), s);
            let out = case.render(&mut r);
            let st = stats(diffs(&out, &case.reference(&discrete(0.5))));
            eprintln!(
                "brick {brick} shading {shading}: rmse {:.2e} p99 {:.2e}",
                st.rmse, st.p99
            );
            assert!(
                st.rmse < PARITY_RMSE && st.p99 < PARITY_P99,
                "brick {brick}: rmse {} p99 {}",
                st.rmse,
                st.p99
            );
        }
        assert_eq!(r.residency.classification.level, 0);
    }
    finish(gpu);
}

/// A volume of zeros with one plane of ones at x = `plane`.
fn plane_volume(dims: [usize; 3], plane: usize) -> Volume {
    let mut d = vec![0f32; dims[0] * dims[1] * dims[2]];
    for z in 0..dims[2] {
        for y in 0..dims[1] {
            d[plane + dims[0] * (y + dims[1] * z)] = 1.0;
        }
    }
    Volume::new(Path::new("plane"), dims, [1.0; 3], VoxelData::F32(d)).unwrap()
}

fn step_tf() -> TransferFunction {
    TransferFunction::new(vec![
        ControlPoint {
            value: 0.0,
            color: [0.2, 0.4, 1.0],
            opacity: 0.0,
        },
        ControlPoint {
            value: 0.05,
            color: [0.2, 0.4, 1.0],
            opacity: 0.0,
        },
        ControlPoint {
            value: 1.0,
            color: [1.0, 0.8, 0.5],
            opacity: 0.8,
        },
    ])
    .unwrap()
}

#[test]
fn one_voxel_feature_on_a_brick_face() {
    // Brick 8: voxel x = 8 is the first voxel of the second brick column and
    // x = 7 the last of the first; both must render like the unbricked volume.
    let gpu = gpu();
    let tf = step_tf();
    for plane in [7, 8] {
        let v = plane_volume([24, 16, 16], plane);
        let mut r = bricked(&gpu, &v, 8);
        let mut s = settings(48, 40, 0.25);
        s.shading = true;
        let case = Case::new(&v, &tf, orbit(&v, 60.0, 20.0), s);
        let out = case.render(&mut r);
        assert!(
            out.hdr.iter().any(|p| p[3] > 0.3),
            "plane {plane}: feature missing"
        );
        let st = stats(diffs(&out, &case.reference(&discrete(0.25))));
        eprintln!("plane {plane}: rmse {:.2e} p99 {:.2e}", st.rmse, st.p99);
        assert!(
            st.rmse < PARITY_RMSE && st.p99 < PARITY_P99,
            "plane {plane}: rmse {} p99 {}",
            st.rmse,
            st.p99
        );
        // Only the bricks whose voxels (aprons included) see the plane are active.
        let c = r.residency.classification;
        assert!(c.active < c.bricks && c.empty > 0, "{c:?}");
    }
    finish(gpu);
}

#[test]
fn camera_on_a_brick_face_inside_an_empty_brick() {
    // Content only in the far half; the camera sits inside the volume on the
    // plane x = 0 (the face between brick columns 1 and 2 of 8-voxel bricks
    // in a 32-wide volume), in empty space, looking at the content.
    let gpu = gpu();
    let dims = [32, 16, 16];
    let mut d = vec![0f32; dims[0] * dims[1] * dims[2]];
    for z in 0..16 {
        for y in 0..16 {
            for x in 0..32 {
                let q = ((x as f64 - 26.0).powi(2)
                    + (y as f64 - 7.5).powi(2)
                    + (z as f64 - 7.5).powi(2))
                .sqrt();
                d[x + 32 * (y + 16 * z)] = (1.0 - q / 6.0).max(0.0) as f32;
            }
        }
    }
    let v = Volume::new(Path::new("half"), dims, [1.0; 3], VoxelData::F32(d)).unwrap();
    let tf = step_tf();
    let mut r = bricked(&gpu, &v, 8);
    for eye in [
        DVec3::new(0.0, 0.3, -0.2),
        DVec3::new(0.0, 0.0, 0.0),
        DVec3::new(-8.0, 0.0, 0.0),
    ] {
        let cam = Camera {
            eye,
            target: eye + DVec3::new(1.0, 0.02, 0.01),
            up: DVec3::Z,
            fov_y: 70.0,
            near: 0.01,
            far: 1e3,
        };
        let mut s = settings(48, 40, 0.5);
        s.shading = true;
        let case = Case::new(&v, &tf, cam, s);
        let out = case.render(&mut r);
        assert!(
            out.hdr.iter().any(|p| p[3] > 0.3),
            "eye {eye}: content missing"
        );
        let st = stats(diffs(&out, &case.reference(&discrete(0.5))));
        eprintln!("eye {eye}: rmse {:.2e} p99 {:.2e}", st.rmse, st.p99);
        assert!(
            st.rmse < PARITY_RMSE && st.p99 < PARITY_P99,
            "eye {eye}: rmse {} p99 {}",
            st.rmse,
            st.p99
        );
    }
    drop(r);
    finish(gpu);
}

#[test]
fn classification_all_inactive_all_active_and_reclassify() {
    let gpu = gpu();
    let v = Generated {
        kind: GeneratedKind::Sphere { radius: 0.5 },
        dims: [32; 3],
        spacing: [1.0; 3],
    }
    .build()
    .unwrap();
    let mut r = bricked(&gpu, &v, 8);
    let cam = orbit(&v, 30.0, 30.0);
    // Opacity only above every value in the volume: every brick inactive.
    let none = TransferFunction::new(vec![
        ControlPoint {
            value: 10.0,
            color: [1.0; 3],
            opacity: 0.0,
        },
        ControlPoint {
            value: 11.0,
            color: [1.0; 3],
            opacity: 1.0,
        },
    ])
    .unwrap();
    let out = Case::new(&v, &none, cam, settings(32, 32, 0.5)).render(&mut r);
    let c = r.residency.classification;
    assert_eq!((c.active, c.resident), (0, 0), "{c:?}");
    assert!(out.hdr.iter().all(|p| p[3] == 0.0));
    assert_eq!(out.total_samples(), 0, "no work for an all-inactive TF");
    assert_eq!(r.residency.last_upload_bytes, 0);
    // Opacity everywhere: every brick active.
    let all = smooth_tf(-2.0, 2.0, 0.2);
    let case = Case::new(&v, &all, cam, settings(32, 32, 0.5));
    let out = case.render(&mut r);
    let c = r.residency.classification;
    assert_eq!(c.active, c.bricks, "{c:?}");
    let st = stats(diffs(&out, &case.reference(&discrete(0.5))));
    assert!(
        st.rmse < PARITY_RMSE && st.p99 < PARITY_P99,
        "all active: rmse {} p99 {} max {}",
        st.rmse,
        st.p99,
        st.max
    );
    // A shell TF: only bricks the zero level crosses; the reclassification
    // reuses the resident bricks (no upload) and matches the reference.
    let shell = TransferFunction::new(vec![
        ControlPoint {
            value: -0.1,
            color: [1.0, 0.6, 0.3],
            opacity: 0.0,
        },
        ControlPoint {
            value: 0.0,
            color: [1.0, 0.6, 0.3],
            opacity: 0.9,
        },
        ControlPoint {
            value: 0.1,
            color: [1.0, 0.6, 0.3],
            opacity: 0.0,
        },
    ])
    .unwrap();
    let case = Case::new(&v, &shell, cam, settings(32, 32, 0.5));
    let out = case.render(&mut r);
    let c = r.residency.classification;
    assert!(c.active < c.bricks && c.active > 0, "{c:?}");
    assert_eq!(
        r.residency.last_upload_bytes, 0,
        "reclassification re-uploaded resident bricks"
    );
    let st = stats(diffs(&out, &case.reference(&discrete(0.5))));
    assert!(
        st.rmse < PARITY_RMSE && st.p99 < PARITY_P99,
        "rmse {} p99 {}",
        st.rmse,
        st.p99
    );
    drop(r);
    finish(gpu);
}

#[test]
fn empty_space_skipping_takes_fewer_samples() {
    let gpu = gpu();
    let v = Generated {
        kind: GeneratedKind::Sphere { radius: 0.3 },
        dims: [48; 3],
        spacing: [1.0; 3],
    }
    .build()
    .unwrap();
    let tf = TransferFunction::new(vec![
        ControlPoint {
            value: -0.3,
            color: [1.0; 3],
            opacity: 0.05,
        },
        ControlPoint {
            value: 0.0,
            color: [1.0; 3],
            opacity: 0.05,
        },
        ControlPoint {
            value: 0.01,
            color: [1.0; 3],
            opacity: 0.0,
        },
    ])
    .unwrap();
    let cam = orbit(&v, 10.0, 10.0);
    let s = settings(40, 40, 0.5);
    // Without skipping a ray takes every sample of its chord through the box:
    // n = ceil(chord / h - 1/2) (midpoints, no jitter).
    let mut unskipped = 0u64;
    for y in 0..40 {
        for x in 0..40 {
            let dir = cam.ray_dir(x as f64, y as f64, 40, 40);
            if let Some((t0, t1)) = rtvg::reference::ray_box(cam.eye, dir, v.box_min(), v.box_max())
            {
                unskipped += ((t1 - t0.max(0.0)) / 0.5 - 0.5).ceil().max(0.0) as u64;
            }
        }
    }
    for brick in [8, 64] {
        let mut r = bricked(&gpu, &v, brick);
        let case = Case::new(&v, &tf, cam, s.clone());
        let out = case.render(&mut r);
        eprintln!(
            "samples: bricks of {brick}: {} of {unskipped} unskipped",
            out.total_samples()
        );
        assert!(
            out.total_samples() * 3 < unskipped,
            "brick {brick}: skipping saved too little"
        );
        // Skipping drops only samples of zero opacity: the image matches the
        // reference that samples everything.
        let st = stats(diffs(&out, &case.reference(&discrete(0.5))));
        assert!(
            st.rmse < PARITY_RMSE && st.p99 < PARITY_P99,
            "brick {brick}: rmse {} p99 {}",
            st.rmse,
            st.p99
        );
        drop(r);
    }
    finish(gpu);
}

#[test]
fn budget_smaller_than_the_volume_uses_a_coarser_level() {
    let gpu = gpu();
    let v = Generated {
        kind: GeneratedKind::MarschnerLobb,
        dims: [64; 3],
        spacing: [1.0; 3],
    }
    .build()
    .unwrap();
    let tf = smooth_tf(0.0, 1.0, 0.3);
    // 64 bricks of 16^3 at level 0 (f32, 20^3 slots = 32 KB each); room for 10.
    let slot = 20usize.pow(3) * 4;
    let opts = RendererOptions {
        brick_size: Some(16),
        brick_budget: (10 * slot) as u64,
        ..Default::default()
    };
    let mut r = Renderer::with_options(&gpu, &v, &opts).unwrap();
    let mut s = settings(40, 40, 0.5);
    // The same opacity unit for the fine and the coarse volume below.
    s.opacity_unit = Some(1.0);
    // Full resolution asked everywhere: coarsened uniformly to what fits.
    s.lod_bias = -64.0;
    let case = Case::new(&v, &tf, orbit(&v, 30.0, 20.0), s.clone());
    let run = case.render_converged(&mut r, 17, |_, _| {});
    assert!(
        run.converged && run.output.feedback.is_some(),
        "did not converge"
    );
    let out = run.output;
    let c = r.residency.classification;
    assert!(c.level == 1 && c.resident <= 10, "{c:?}");
    assert!(r.residency.pool_bytes() <= opts.brick_budget);
    assert!(out.hdr.iter().any(|p| p[3] > 0.2));
    // Level 1 is the 2x box filter of the voxels: build it here,
    // independently of the pyramid (coarse voxel = mean of its 2x2x2 fine
    // voxels, spacing 2: same box, coarse centres on the fine 2i + 1), and
    // render its reference at the same world step (0.25 of spacing 2). The
    // GPU at level 1 must match it within the parity bounds.
    let VoxelData::F32(f) = &v.data else {
        unreachable!()
    };
    let mut coarse = Vec::with_capacity(32 * 32 * 32);
    for z in 0..32 {
        for y in 0..32 {
            for x in 0..32 {
                let mut sum = 0f64;
                for (dx, dy, dz) in (0..8).map(|k| (k & 1, (k >> 1) & 1, k >> 2)) {
                    sum += f[(2 * x + dx) + 64 * ((2 * y + dy) + 64 * (2 * z + dz))] as f64;
                }
                coarse.push((sum / 8.0) as f32);
            }
        }
    }
    let cv = Volume::new(
        Path::new("level1"),
        [32; 3],
        [2.0; 3],
        VoxelData::F32(coarse),
    )
    .unwrap();
    let mut cs = s.clone();
    cs.step = 0.25;
    let st = stats(diffs(
        &out,
        &Case::new(&cv, &tf, case.camera, cs).reference(&discrete(0.25)),
    ));
    eprintln!(
        "level {} vs the box-filtered reference: rmse {:.2e} p99 {:.2e}",
        c.level, st.rmse, st.p99
    );
    // tests/gpu.rs derives these parity bounds (f32 arithmetic, the TF table).
    assert!(
        st.rmse < 2e-3 && st.p99 < 5e-3,
        "rmse {} p99 {}",
        st.rmse,
        st.p99
    );
    // And level 1 is not level 0: against the fine reference it is off.
    let fine = stats(diffs(&out, &case.reference(&discrete(0.5))));
    assert!(fine.rmse > 10.0 * st.rmse, "level 1 renders like level 0");
    // The user is told, with the budget that would have held the view: that
    // budget must converge at the level asked for, with no coarsening.
    let fb = out.feedback.unwrap();
    let note = r.residency.coarsening_note(&fb).expect("a coarsening note");
    eprintln!("note: {note}");
    assert!(
        fb.coarsened >= 1 && note.contains("--brick-budget"),
        "{note}"
    );
    let need = ((fb.wanted + fb.pinned) * slot) as u64;
    drop(r);
    let mut r = Renderer::with_options(
        &gpu,
        &v,
        &RendererOptions {
            brick_budget: need,
            ..opts
        },
    )
    .unwrap();
    let out = case.render_converged(&mut r, 17, |_, _| {}).output;
    // That budget holds the whole view at level 0 (here: everything, so the
    // volume is in core and there is no feedback at all).
    if let Some(fb) = out.feedback {
        assert!(fb.converged() && fb.coarsened == 0, "{fb:?}");
        assert!(r.residency.coarsening_note(&fb).is_none());
    }
    assert_eq!(r.residency.classification.level, 0);
    let st = stats(diffs(&out, &case.reference(&discrete(0.5))));
    assert!(st.rmse < 2e-3 && st.p99 < 5e-3, "{}", st.rmse);
    drop(r);
    finish(gpu);
}

#[test]
fn out_of_core_converges_within_budget_to_the_reference() {
    // 64^3 f32 Marschner-Lobb in 16^3 bricks: 64 bricks of 32 KB at level 0;
    // the pool may hold 20 (3.2x smaller than the volume's bricks). A narrow
    // camera (fov 2 deg) needs only the bricks along its view; the level
    // bias asks for full resolution, so the converged frame must equal the
    // full-resolution reference within the parity tolerance.
    let gpu = gpu();
    let v = Generated {
        kind: GeneratedKind::MarschnerLobb,
        dims: [64; 3],
        spacing: [1.0; 3],
    }
    .build()
    .unwrap();
    let tf = smooth_tf(0.0, 1.0, 0.3);
    let slot = 20usize.pow(3) * 4;
    let budget = (20 * slot) as u64;
    let mut r = Renderer::with_options(
        &gpu,
        &v,
        &RendererOptions {
            brick_size: Some(16),
            brick_budget: budget,
            ..Default::default()
        },
    )
    .unwrap();
    let cam = Camera::orbit(DVec3::ZERO, 30.0, 20.0, 250.0, 2.0);
    let mut s = settings(32, 32, 0.5);
    s.lod_bias = -64.0;
    let case = Case::new(&v, &tf, cam, s);
    let mut frames = Vec::new();
    let mut converged_at = None;
    for f in 0..16 {
        let out = case.render(&mut r);
        assert!(r.residency.classification.out_of_core);
        assert!(
            r.residency.pool_bytes() <= budget,
            "frame {f}: pool {} > budget {budget}",
            r.residency.pool_bytes()
        );
        let fb = out.feedback.expect("out-of-core frames report feedback");
        eprintln!(
            "frame {f}: {fb:?} level {}",
            r.residency.classification.level
        );
        frames.push(out);
        if fb.converged() {
            converged_at = Some(f);
            break;
        }
    }
    let f = converged_at.expect("did not converge in 16 frames");
    assert!(
        f >= 1,
        "the first frame cannot already be at full resolution"
    );
    let last = frames.last().unwrap();
    let st = stats(diffs(last, &case.reference(&discrete(0.5))));
    eprintln!(
        "converged after {f} frames: rmse {:.2e} p99 {:.2e}",
        st.rmse, st.p99
    );
    assert!(
        st.rmse < PARITY_RMSE && st.p99 < PARITY_P99,
        "rmse {} p99 {}",
        st.rmse,
        st.p99
    );
    // The first frame was drawn from the pinned coarsest level: visibly different.
    let first = stats(diffs(&frames[0], &case.reference(&discrete(0.5))));
    assert!(
        first.rmse > 10.0 * st.rmse,
        "first frame rmse {}",
        first.rmse
    );
    // Orbit: other bricks come into view, least recently used ones leave,
    // the pool never exceeds the budget, and every view converges.
    let evictions_before = r.residency.evictions();
    for az in [120.0, 210.0, 300.0] {
        let mut case = Case::new(
            &v,
            &tf,
            Camera::orbit(DVec3::ZERO, az, -10.0, 250.0, 2.0),
            case.settings.clone(),
        );
        case.light = Default::default();
        let mut done = false;
        for _ in 0..16 {
            let out = case.render(&mut r);
            assert!(r.residency.pool_bytes() <= budget);
            if out.feedback.unwrap().converged() {
                let st = stats(diffs(&out, &case.reference(&discrete(0.5))));
                assert!(
                    st.rmse < PARITY_RMSE && st.p99 < PARITY_P99,
                    "az {az}: rmse {} p99 {}",
                    st.rmse,
                    st.p99
                );
                done = true;
                break;
            }
        }
        assert!(done, "az {az}: did not converge");
    }
    assert!(
        r.residency.evictions() > evictions_before,
        "orbiting evicted nothing"
    );
    drop(r);
    finish(gpu);
}

#[test]
fn precomputed_gradients_equal_on_the_fly_gradients() {
    // Trilinear interpolation of per-voxel central differences equals the
    // central difference of the trilinear field over one voxel (the stencil
    // shifts whole), so the two gradient sources differ only by the
    // pool's quantization (encode_gradients): per component at most M / 255
    // at each corner, M that corner's largest |component|, uniformly
    // distributed in +-M / 255 (RMS M / (255 sqrt 3)). Shading is Lipschitz
    // in the unit normal with constant kd + ks * max_theta d/dtheta
    // cos^32(theta) = 0.7 + 0.3 * 3.46 = 1.74, and the normal moves by the
    // gradient error's part across g over |g|; on this smooth field the
    // corners' M stays within ~2 |g| at samples carrying opacity. Worst
    // case per sample 1.74 * sqrt(3) * 2 / 255 = 2.4e-2 (all eight corners
    // rounding the same way); RMS, two transverse components of RMS
    // 2 / (255 sqrt 3) |g| each, trilinear weights only shrinking it:
    // 1.74 * sqrt(2) * 2 / (255 sqrt 3) = 1.1e-2 per sample at most, times
    // opacity and less where the lobe is flat: RMSE < 2e-3, p99 < 5e-3 (the
    // parity bounds). Measured: RMSE 1.3e-4, p99 4.4e-4 (the 16-bit format
    // before it, relative to the slot's largest gradient: 1.0e-6, 4.1e-6,
    // at twice the memory and fetches).
    let gpu = gpu();
    let v = Generated {
        kind: GeneratedKind::MarschnerLobb,
        dims: [40, 36, 30],
        spacing: [1.0, 1.2, 0.9],
    }
    .build()
    .unwrap();
    let tf = smooth_tf(0.0, 1.0, 0.4);
    let mut r = bricked(&gpu, &v, 16);
    let mut s = settings(48, 48, 0.5);
    s.shading = true;
    let mut case = Case::new(&v, &tf, orbit(&v, 140.0, 25.0), s);
    case.settings.gradients = rtvg::model::Gradients::Precomputed;
    let a = case.render(&mut r);
    let mem: u64 = r
        .memory_report()
        .iter()
        .filter(|(n, _)| n == "gradient_pool")
        .map(|(_, b)| *b)
        .sum();
    assert_eq!(
        mem,
        (r.residency.slots * r.residency.gradient_slot_bytes()) as u64,
        "gradient pool not accounted"
    );
    case.settings.gradients = rtvg::model::Gradients::OnTheFly;
    let b = case.render(&mut r);
    assert!(
        r.residency.gradient_pool.is_none(),
        "the gradient pool must go when unused"
    );
    let d: Vec<f64> = a
        .hdr
        .iter()
        .zip(&b.hdr)
        .flat_map(|(x, y)| (0..4).map(move |i| (x[i] - y[i]).abs() as f64))
        .collect();
    let st = stats(d);
    eprintln!(
        "precomputed vs on-the-fly: rmse {:.2e} p99 {:.2e} max {:.2e}",
        st.rmse, st.p99, st.max
    );
    assert!(st.rmse < PARITY_RMSE && st.p99 < PARITY_P99);
    drop(r);
    finish(gpu);
}

#[test]
fn virtual_1024_cubed_volume_renders_within_budget_and_converges() {
    // Marschner-Lobb at 1024^3 f32 (4 GiB of voxels, 32768 bricks of 32^3
    // = 6 GiB of slots) is never materialized: bricks are evaluated from the
    // field when uploaded. The pool gets 16 MiB (89 slots). At 64x64 pixels
    // from distance 2860 a pixel covers 16..32 voxels everywhere in the
    // volume, so the screen-space criterion wants level 4 throughout; level-4
    // voxel centres are exactly the voxel centres of a 64^3 generated volume
    // with spacing 16 filling the same box, which is therefore the reference.
    let gpu = gpu();
    let big = Generated {
        kind: GeneratedKind::MarschnerLobb,
        dims: [1024; 3],
        spacing: [1.0; 3],
    };
    let v = big.build_virtual().unwrap();
    assert!(v.is_virtual());
    // Transparent below 0.62: bricks whose conservative range (one field
    // evaluation per brick plus the gradient bound) stays below it are
    // empty, so the classification of a virtual volume is exercised.
    let cp = |value: f64, color: [f64; 3], opacity: f64| ControlPoint {
        value,
        color,
        opacity,
    };
    let tf = TransferFunction::new(vec![
        cp(0.0, [0.1, 0.1, 0.8], 0.0),
        cp(0.62, [0.2, 0.6, 0.9], 0.0),
        cp(0.8, [0.9, 0.6, 0.2], 0.3),
        cp(1.0, [1.0, 0.9, 0.8], 0.3),
    ])
    .unwrap();
    let budget = 16u64 << 20;
    let mut r = Renderer::with_options(
        &gpu,
        &v,
        &RendererOptions {
            brick_size: Some(32),
            brick_budget: budget,
            ..Default::default()
        },
    )
    .unwrap();
    let cam = Camera::orbit(DVec3::ZERO, 30.0, 20.0, 2860.0, 30.0);
    let mut s = settings(64, 64, 0.5);
    s.opacity_unit = Some(1.0);
    let case = Case::new(&v, &tf, cam, s.clone());
    let mut last = None;
    for f in 0..12 {
        let out = case.render(&mut r);
        assert!(r.residency.classification.out_of_core);
        assert!(
            r.residency.pool_bytes() <= budget,
            "frame {f}: pool over budget"
        );
        let fb = out.feedback.unwrap();
        eprintln!(
            "frame {f}: {fb:?}, finest level {}",
            r.residency.classification.level
        );
        let done = fb.converged();
        last = Some(out);
        if done {
            break;
        }
    }
    let out = last.unwrap();
    assert!(out.feedback.unwrap().converged(), "did not converge");
    let c = r.residency.classification;
    eprintln!(
        "classification: {} bricks, {} active, {} empty",
        c.bricks, c.active, c.empty
    );
    assert!(
        c.empty > 0 && c.active < c.bricks,
        "no brick classified empty: {c:?}"
    );
    assert_eq!(c.level, 4);
    let small = Generated {
        kind: GeneratedKind::MarschnerLobb,
        dims: [64; 3],
        spacing: [16.0; 3],
    }
    .build()
    .unwrap();
    let mut rs = s.clone();
    rs.step = 0.5 / 16.0; // the same world step in the reference volume's voxels
    let reference = Case::new(&small, &tf, cam, rs).reference(&discrete(0.5 / 16.0));
    let st = stats(diffs(&out, &reference));
    eprintln!(
        "virtual 1024^3 vs level-4 reference: rmse {:.2e} p99 {:.2e}",
        st.rmse, st.p99
    );
    assert!(
        st.rmse < PARITY_RMSE && st.p99 < PARITY_P99,
        "rmse {} p99 {}",
        st.rmse,
        st.p99
    );
    drop(r);
    finish(gpu);
}

#[test]
fn occlusion_culling_finds_hidden_bricks_and_never_changes_the_converged_image() {
    // An opaque ball (SDF < 0) in 8^3 bricks: bricks behind it are hidden
    // from the camera. Out of core (budget below the active bricks), frames
    // converge with culling on and off to the same image, and culling
    // reports hidden bricks.
    let gpu = gpu();
    let v = Generated {
        kind: GeneratedKind::Sphere { radius: 0.7 },
        dims: [48; 3],
        spacing: [1.0; 3],
    }
    .build()
    .unwrap();
    let tf = TransferFunction::new(vec![
        ControlPoint {
            value: -0.05,
            color: [0.9, 0.6, 0.3],
            opacity: 1.0,
        },
        ControlPoint {
            value: 0.0,
            color: [0.9, 0.6, 0.3],
            opacity: 0.5,
        },
        ControlPoint {
            value: 0.02,
            color: [0.9, 0.6, 0.3],
            opacity: 0.0,
        },
    ])
    .unwrap();
    let slot = 12usize.pow(3) * 4;
    let opts = RendererOptions {
        brick_size: Some(8),
        brick_budget: (150 * slot) as u64,
        ..Default::default()
    };
    let cam = orbit(&v, 35.0, 25.0);
    let mut images = Vec::new();
    for culling in [true, false] {
        let mut r = Renderer::with_options(&gpu, &v, &opts).unwrap();
        let mut s = settings(40, 40, 0.5);
        s.lod_bias = -64.0;
        s.early_termination = 0.99;
        s.occlusion_culling = culling;
        let case = Case::new(&v, &tf, cam, s);
        let mut out = case.render(&mut r);
        assert!(
            r.residency.classification.out_of_core,
            "{:?}",
            r.residency.classification
        );
        let mut culled = out.feedback.unwrap().culled;
        for _ in 0..20 {
            if out.feedback.unwrap().converged() {
                break;
            }
            out = case.render(&mut r);
            culled = culled.max(out.feedback.unwrap().culled);
        }
        assert!(
            out.feedback.unwrap().converged(),
            "culling {culling}: did not converge"
        );
        eprintln!("culling {culling}: {:?}", out.feedback.unwrap());
        if culling {
            assert!(culled > 0, "no brick found hidden behind the opaque ball");
        } else {
            assert_eq!(culled, 0);
        }
        images.push(out.hdr.clone());
        drop(r);
    }
    let d = images[0]
        .iter()
        .zip(&images[1])
        .flat_map(|(a, b)| (0..4).map(move |i| (a[i] - b[i]).abs()))
        .fold(0.0f32, f32::max);
    assert!(d <= 1e-6, "culling changed the converged image by {d}");
    finish(gpu);
}

#[test]
fn brick_cache_matches_the_in_memory_pyramid_and_renders_the_same() {
    use rtvg::volume::brick::{BrickSource, Pyramid};
    let dir = std::env::temp_dir().join(format!("rtvg-cache-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let ml = Generated {
        kind: GeneratedKind::MarschnerLobb,
        dims: [45, 38, 29],
        spacing: [1.0, 1.5, 0.75],
    }
    .build()
    .unwrap();
    let VoxelData::F32(f) = &ml.data else {
        unreachable!()
    };
    let u8v = Volume::new(
        Path::new("u8"),
        ml.dims,
        ml.spacing,
        VoxelData::U8(f.iter().map(|x| (x * 255.0).round() as u8).collect()),
    )
    .unwrap();
    for (name, v) in [("f32", &ml), ("u8", &u8v)] {
        let nrrd = dir.join(format!("{name}.nrrd"));
        let cache = dir.join(format!("{name}.rtvgb"));
        v.write_nrrd(&nrrd, true).unwrap();
        let h = rtvg::volume::cache::convert(&nrrd, &cache, None, 16, &|_, _| {}).unwrap();
        assert_eq!((h.dims, h.spacing, h.dtype), (v.dims, v.spacing, v.dtype()));
        let c = Volume::open(&cache, None).unwrap();
        assert!(c.is_virtual() && c.range == v.range);
        let src = c.cache.as_ref().unwrap();
        let p = Pyramid::build(v, 16, 2);
        assert_eq!(src.layout(), &p.layout);
        assert_eq!(
            src.brick_min_max(),
            &p.min_max[0][..],
            "{name}: brick min/max"
        );
        assert_eq!(
            src.cell_min_max(),
            &p.cell_min_max[..],
            "{name}: cell min/max"
        );
        let (mut a, mut b) = (Vec::new(), Vec::new());
        for l in 0..p.layout.levels.len() {
            for i in 0..p.layout.brick_count(l) {
                let bc = p.layout.brick_coords(l, i);
                src.brick_bytes(l, bc, &mut a);
                BrickSource::brick_bytes(&p, l, bc, &mut b);
                assert!(a == b, "{name}: level {l} brick {i} differs");
                let sa = src.gradient_bytes(l, bc, &mut a);
                let sb = p.gradient_bytes(l, bc, &mut b);
                assert!(
                    a == b && sa == sb,
                    "{name}: level {l} brick {i} gradients differ"
                );
            }
        }
        // The GPU sees the same bricks: identical images, shaded.
        let gpu = gpu();
        let tf = smooth_tf(0.0, if name == "u8" { 255.0 } else { 1.0 }, 0.3);
        let mut s = settings(40, 32, 0.5);
        s.shading = true;
        let cam = orbit(v, 40.0, 25.0);
        let opts = RendererOptions {
            brick_size: Some(16),
            ..Default::default()
        };
        let img_mem = Case::new(v, &tf, cam, s.clone())
            .render(&mut Renderer::with_options(&gpu, v, &opts).unwrap());
        let img_cache = Case::new(&c, &tf, cam, s)
            .render(&mut Renderer::with_options(&gpu, &c, &opts).unwrap());
        assert!(
            img_mem.hdr == img_cache.hdr,
            "{name}: cache-backed image differs"
        );
        finish(gpu);
    }
}

#[test]
fn convert_streams_a_volume_larger_than_the_memory_limit() {
    // With the memory limit set below the volume, loading it whole is
    // refused, but `rtvg convert` streams it into a cache and `rtvg render`
    // draws it out of core from the cache.
    let dir = std::env::temp_dir().join(format!("rtvg-stream-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let v = Generated {
        kind: GeneratedKind::Sphere { radius: 0.6 },
        dims: [64, 64, 64],
        spacing: [1.0; 3],
    }
    .build()
    .unwrap();
    let nrrd = dir.join("big.nrrd");
    v.write_nrrd(&nrrd, true).unwrap();
    let exe = env!("CARGO_BIN_EXE_rtvg");
    let limit = "200000"; // bytes: the volume holds 1 MiB of f32
    let o = std::process::Command::new(exe)
        .env("RTVG_MAX_VOLUME_BYTES", limit)
        .arg("info")
        .arg(&nrrd)
        .output()
        .unwrap();
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("memory"));
    let cache = dir.join("big.rtvgb");
    let o = std::process::Command::new(exe)
        .env("RTVG_MAX_VOLUME_BYTES", limit)
        .arg("convert")
        .arg(&nrrd)
        .arg(&cache)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let scene = dir.join("big.toml");
    std::fs::write(
        &scene,
        "[volume]\nfile = \"big.rtvgb\"\n[transfer_function]\npreset = \"sdf-shell\"\n[render]\nwidth = 48\nheight = 48\n",
    )
    .unwrap();
    let png = dir.join("big.png");
    let o = std::process::Command::new(exe)
        .env("RTVG_MAX_VOLUME_BYTES", limit)
        .args(["--validate", "render", "--brick-budget", "2MiB", "-o"])
        .arg(&png)
        .arg(&scene)
        .output()
        .unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{}{}",
        out,
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(out.contains("out of core"), "{out}");
    let img = image::open(&png).unwrap().to_rgba8();
    assert_ne!(
        img.get_pixel(24, 24),
        img.get_pixel(0, 0),
        "the shell is missing"
    );
    // The same scene from the NRRD in memory (no memory limit), with the same
    // budget: the same bricks reach the pool, so the image is identical.
    let scene_mem = dir.join("big_mem.toml");
    std::fs::write(
        &scene_mem,
        "[volume]\nfile = \"big.nrrd\"\n[transfer_function]\npreset = \"sdf-shell\"\n[render]\nwidth = 48\nheight = 48\n",
    )
    .unwrap();
    let png_mem = dir.join("big_mem.png");
    let o = std::process::Command::new(exe)
        .args(["--validate", "render", "--brick-budget", "2MiB", "-o"])
        .arg(&png_mem)
        .arg(&scene_mem)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let img_mem = image::open(&png_mem).unwrap().to_rgba8();
    assert!(
        img.as_raw() == img_mem.as_raw(),
        "the cache-backed render differs from the in-memory one"
    );
}

/// A pool spanning several storage buffers (one binding holds at most
/// maxStorageBufferRange bytes) renders exactly what one buffer does: the
/// same voxels, fetched from buffer slot / slots_per_buffer. The binding
/// limit is lowered so a small volume needs 2, 3 and 4 buffers, unshaded
/// and shaded with precomputed gradients (whose 8-byte voxels split the
/// pool at a quarter of the slots); images must be bit-identical, the
/// buffers must each fit the limit and together hold every slot. A budget
/// beyond four buffers is capped at four (here: a coarser level), not an
/// error.
#[test]
fn pool_spanning_several_buffers_renders_identically() {
    let gpu = gpu();
    let v = Generated {
        kind: GeneratedKind::MarschnerLobb,
        dims: [40, 36, 30],
        spacing: [1.0, 1.2, 0.9],
    }
    .build()
    .unwrap();
    let tf = smooth_tf(0.0, 1.0, 0.4);
    for shading in [false, true] {
        let mut s = settings(40, 40, 0.5);
        s.shading = shading;
        let mut case = Case::new(&v, &tf, orbit(&v, 140.0, 25.0), s);
        case.settings.gradients = rtvg::model::Gradients::Precomputed;
        let mut one = bricked(&gpu, &v, 8);
        let base = case.render(&mut one);
        assert!(base.hdr.iter().filter(|p| p[3] > 0.1).count() > 100);
        let slots = one.residency.slots;
        assert_eq!(one.residency.pool.len(), 1);
        // Bytes per slot of the pool that splits first.
        let per_slot = if shading {
            one.residency.gradient_slot_bytes()
        } else {
            one.residency.slot_bytes
        } as u64;
        drop(one);
        for buffers in [2usize, 3, 4] {
            let limit = per_slot * slots.div_ceil(buffers) as u64;
            let mut r = Renderer::with_options(
                &gpu,
                &v,
                &RendererOptions {
                    brick_size: Some(8),
                    pool_binding_bytes: Some(limit),
                    ..Default::default()
                },
            )
            .unwrap();
            let out = case.render(&mut r);
            let res = &r.residency;
            assert_eq!(res.pool.len(), buffers, "shading {shading}");
            assert_eq!(res.slots, slots);
            assert!(res.pool.iter().all(|b| b.size <= limit));
            assert_eq!(res.pool_bytes(), (slots * res.slot_bytes) as u64);
            if shading {
                let g = res.gradient_pool.as_ref().unwrap();
                assert_eq!(g.pool.len(), buffers);
                assert!(g.pool.iter().all(|b| b.size <= limit));
            }
            assert!(
                out.hdr == base.hdr,
                "{buffers} pool buffers (shading {shading}) differ from one"
            );
            eprintln!("shading {shading}: {buffers} buffers of <= {limit} bytes: identical");
        }
    }
    // Room for a quarter of the slots per buffer, and a budget for all:
    // four buffers cap the pool; the view converges coarser, validly.
    let mut s = settings(40, 40, 0.5);
    s.shading = false;
    let case = Case::new(&v, &tf, orbit(&v, 140.0, 25.0), s);
    let mut one = bricked(&gpu, &v, 8);
    let _ = case.render(&mut one);
    let (slots, slot_bytes) = (one.residency.slots, one.residency.slot_bytes as u64);
    drop(one);
    let limit = slot_bytes * (slots as u64 / 8).max(1);
    let mut r = Renderer::with_options(
        &gpu,
        &v,
        &RendererOptions {
            brick_size: Some(8),
            pool_binding_bytes: Some(limit),
            ..Default::default()
        },
    )
    .unwrap();
    let _ = case.render(&mut r);
    assert!(r.residency.pool.len() <= 4);
    assert!(r.residency.slots <= 4 * (slots / 8).max(1));
    drop(r);
    finish(gpu);
}

/// Corner-packed slots (each voxel stored with its +x, +y, +x+y
/// neighbours, so a sample reads 2 or 4 words instead of 8 voxels) hold the
/// same values as storage-order slots and are read with the same trilinear
/// arithmetic: images are bit-identical for u8, u16 and i16, unshaded and
/// shaded with on-the-fly and precomputed gradients, across brick seams.
/// Packing is what the default budget picks; a budget that holds the
/// working set only in storage order gets storage order.
#[test]
fn corner_packed_slots_render_identically() {
    let gpu = gpu();
    let base = Generated {
        kind: GeneratedKind::MarschnerLobb,
        dims: [37, 29, 23],
        spacing: [1.0, 1.3, 0.8],
    }
    .build()
    .unwrap();
    let VoxelData::F32(f) = &base.data else {
        unreachable!()
    };
    let p = Path::new("packed");
    let vols = [
        (
            VoxelData::U8(f.iter().map(|x| (x * 255.0).round() as u8).collect()),
            1.0 / 255.0,
            0.0,
        ),
        (
            VoxelData::U16(f.iter().map(|x| (x * 65535.0).round() as u16).collect()),
            1.0 / 65535.0,
            0.0,
        ),
        (
            VoxelData::I16(
                f.iter()
                    .map(|x| (x * 60000.0 - 30000.0).round() as i16)
                    .collect(),
            ),
            1.0 / 60000.0,
            0.5,
        ),
    ];
    let tf = smooth_tf(0.0, 1.0, 0.35);
    for (data, slope, intercept) in vols {
        let v = Volume::new(p, base.dims, base.spacing, data).unwrap();
        let dtype = v.dtype();
        for (shading, gradients) in [
            (false, rtvg::model::Gradients::OnTheFly),
            (true, rtvg::model::Gradients::OnTheFly),
            (true, rtvg::model::Gradients::Precomputed),
        ] {
            let mut s = settings(48, 40, 0.5);
            s.shading = shading;
            s.gradients = gradients;
            let mut case = Case::new(&v, &tf, orbit(&v, 25.0, 15.0), s);
            case.value_map = rtvg::model::ValueMap { slope, intercept };
            let mut packed = bricked(&gpu, &v, 8);
            let a = case.render(&mut packed);
            assert!(packed.residency.packed, "{dtype}: the default budget packs");
            assert!(a.hdr.iter().filter(|p| p[3] > 0.1).count() > 100);
            // A budget of exactly the storage-order working set.
            let res = &packed.residency;
            let grad = if res.gradient_pool.is_some() {
                res.gradient_slot_bytes()
            } else {
                0
            };
            let budget = (res.slots * (res.plain_slot_bytes() + grad)) as u64;
            drop(packed);
            let mut plain = Renderer::with_options(
                &gpu,
                &v,
                &RendererOptions {
                    brick_size: Some(8),
                    brick_budget: budget,
                    ..Default::default()
                },
            )
            .unwrap();
            let b = case.render(&mut plain);
            assert!(
                !plain.residency.packed,
                "{dtype}: this budget holds only storage order"
            );
            assert_eq!(plain.residency.classification.level, 0);
            assert!(
                a.hdr == b.hdr,
                "{dtype} shading {shading} {gradients:?}: packed and storage order differ"
            );
            eprintln!("{dtype} shading {shading} {gradients:?}: packed == storage order");
        }
    }
    finish(gpu);
}

/// A 1-voxel apron (what frames sampling only trilinearly need) renders
/// what the 2-voxel apron renders, unshaded and MIP, within f32 rounding
/// of the slot coordinates (the apron moves every slot coordinate by one:
/// a rounding of 2^-24 of ~40 voxels, ~3e-6 voxel, changes a colour by
/// ~3e-6 times the field's slope and the TF's: 1e-5 bounds it), with
/// smaller slots; a frame that needs the 2-voxel apron (on-the-fly central
/// differences, the deferred isosurface) is an error on it, not a wrong
/// image.
#[test]
fn one_voxel_apron_renders_the_same_with_smaller_slots() {
    let gpu = gpu();
    let v = Generated {
        kind: GeneratedKind::MarschnerLobb,
        dims: [40, 36, 32],
        spacing: [1.0, 1.0, 1.0],
    }
    .build()
    .unwrap();
    let tf = smooth_tf(0.0, 1.0, 0.5);
    let make = |apron| {
        Renderer::with_options(
            &gpu,
            &v,
            &RendererOptions {
                brick_size: Some(8),
                apron,
                ..Default::default()
            },
        )
        .unwrap()
    };
    let (mut r1, mut r2) = (make(1), make(2));
    for blend in [rtvg::model::BlendMode::Dvr, rtvg::model::BlendMode::Mip] {
        let mut s = settings(48, 48, 0.5);
        s.blend = blend;
        let case = Case::new(&v, &tf, orbit(&v, 30.0, 20.0), s);
        let (a, b) = (case.render(&mut r1), case.render(&mut r2));
        let d = a
            .hdr
            .iter()
            .zip(&b.hdr)
            .map(|(x, y)| (0..4).map(|c| (x[c] - y[c]).abs()).fold(0.0, f32::max))
            .fold(0.0, f32::max);
        assert!(d < 1e-5, "{blend:?}: apron 1 and 2 differ by {d}");
    }
    let pool = |r: &Renderer| {
        r.memory_report()
            .iter()
            .filter(|(n, _)| n.starts_with("brick_pool"))
            .map(|(_, b)| *b)
            .sum::<u64>()
    };
    // Slots of 10^3 instead of 12^3 voxels.
    assert!(
        pool(&r1) * 1728 <= pool(&r2) * 1000 + 1728 * 1000,
        "{} vs {}",
        pool(&r1),
        pool(&r2)
    );
    let mut s = settings(16, 16, 0.5);
    s.shading = true;
    s.gradients = rtvg::model::Gradients::OnTheFly;
    let case = Case::new(&v, &tf, orbit(&v, 30.0, 20.0), s);
    let e = case
        .try_render(&mut r1)
        .err()
        .expect("on-the-fly gradients need the 2-voxel apron");
    assert!(e.to_string().contains("apron"), "{e}");
    drop(r1);
    drop(r2);
    finish(gpu);
}
