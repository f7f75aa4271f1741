//! Hybrid ray casting (`blend = "hybrid"`; lecture: "Hybrid Ray-Casting"):
//! every crossing of an isosurface is composited with its opacity, and the
//! volume counts only behind the first crossing. Validation on.

use crate::common;

use common::*;
use rtvg::model::{BlendMode, Isosurface};
use rtvg::render::Renderer;
use rtvg::tf::{ControlPoint, TransferFunction};
use rtvg::volume::{Generated, GeneratedKind};

// The parity bounds of tests/gpu.rs and tests/bricks.rs (same positions as
// the discrete reference, f32 arithmetic, the 4096-entry TF table). The
// surfaces add the refinement: the GPU's 10 bisection steps and a secant
// step leave the crossing within (h / 2^10)^2 |f''| / |f'| of the root,
// ~1e-7 voxel for these distance fields (|f''| / |f'| <= 1 / minor radius),
// against the reference's 60 steps in f64: no visible term. Both use the
// same brackets (consecutive samples; skipped cells hold no crossing), so
// a grazing ray that crosses a surface twice within one step is missed by
// both alike.
const PARITY_RMSE: f64 = 2e-3;
const PARITY_P99: f64 = 5e-3;

fn cp(value: f64, color: [f64; 3], opacity: f64) -> ControlPoint {
    ControlPoint {
        value,
        color,
        opacity,
    }
}

fn surfaces() -> Vec<Isosurface> {
    vec![
        Isosurface {
            value: 0.0,
            opacity: 0.3,
            color: Some([0.6, 0.75, 1.0]),
        },
        Isosurface {
            value: -0.08,
            opacity: 0.5,
            // The TF's colour at the value.
            color: None,
        },
    ]
}

#[test]
fn hybrid_matches_the_reference_at_the_same_samples() {
    let gpu = gpu();
    let v = Generated {
        kind: GeneratedKind::Torus {
            major: 0.55,
            minor: 0.3,
        },
        dims: [44, 40, 28],
        spacing: [1.0, 1.1, 0.9],
    }
    .build()
    .unwrap();
    // Opacity only in the core (below -0.12): cells outside the torus hold
    // neither a surface nor opacity and are skipped.
    let tf = TransferFunction::new(vec![
        cp(-0.3, [1.0, 0.55, 0.1], 0.6),
        cp(-0.12, [1.0, 0.3, 0.05], 0.0),
        cp(1.0, [0.0, 0.0, 0.0], 0.0),
    ])
    .unwrap();
    let mut r = bricked(&gpu, &v, 8);
    for shading in [false, true] {
        for (az, el) in [(30.0, 35.0), (100.0, 5.0)] {
            let mut s = settings(64, 64, 0.5);
            s.blend = BlendMode::Hybrid;
            s.shading = shading;
            s.isosurfaces = surfaces();
            // Parity with the reference's point sampling: no adaptive sampling.
            s.iso_min_step = 0.0;
            let case = Case::new(&v, &tf, orbit(&v, az, el), s);
            let out = case.render(&mut r);
            let st = stats(diffs(&out, &case.reference(&discrete(0.5))));
            eprintln!(
                "hybrid shading {shading} az {az} el {el}: rmse {:.2e} p99 {:.2e} max {:.2e}",
                st.rmse, st.p99, st.max
            );
            assert!(
                st.rmse < PARITY_RMSE && st.p99 < PARITY_P99,
                "shading {shading}, az {az}: rmse {} p99 {}",
                st.rmse,
                st.p99
            );
            let covered = out.hdr.iter().filter(|p| p[3] > 0.1).count();
            assert!(covered > 150, "only {covered} pixels show the torus");
        }
    }
    let cls = r.residency.classification;
    assert!(
        cls.empty > 0,
        "no brick was skipped: classification ignores the surfaces' ranges? {cls:?}"
    );
    drop(r);
    finish(gpu);
}

/// Rays through a sphere-distance volume and their distance from its centre.
fn ray_offsets(case: &Case, w: u32, h: u32) -> Vec<f64> {
    (0..w * h)
        .map(|i| {
            let (x, y) = ((i % w) as f64, (i / w) as f64);
            let d = case.camera.ray_dir(x, y, w, h);
            // Distance from the origin (the volume's centre) to the ray.
            case.camera.eye.cross(d).length() / d.length()
        })
        .collect()
}

#[test]
fn surfaces_leave_one_minus_their_opacity_and_nothing_counts_in_front() {
    // Exact cases, independent of the step: a sphere distance field of
    // world radius R with one surface at 0 of opacity a = 0.4 and colour c.
    // (1) A TF that is zero everywhere: a ray through the sphere crosses
    // twice, so alpha = 1 - (1 - a)^2 = 0.64 and colour = c a + (1 - a) c a
    // = 0.64 c; a ray that misses it composites nothing.
    // (2) A TF of constant non-zero opacity everywhere: rays that miss the
    // sphere still composite nothing (the volume counts only behind the
    // first crossing), rays through it at least the first surface's 0.4.
    // Pixels within 0.8 R or beyond 1.2 R of the centre are judged, so the
    // trilinear field's surface, off the exact sphere by O(h^2 / R), and
    // the silhouette (two crossings in one step) stay out of it.
    let gpu = gpu();
    let v = Generated {
        kind: GeneratedKind::Sphere { radius: 0.6 },
        dims: [32, 32, 32],
        spacing: [1.0, 1.0, 1.0],
    }
    .build()
    .unwrap();
    let radius = 0.6 * 16.0;
    let c = [0.9, 0.5, 0.2];
    let zero = TransferFunction::new(vec![
        cp(-1.0, [1.0, 1.0, 1.0], 0.0),
        cp(1.0, [1.0, 1.0, 1.0], 0.0),
    ])
    .unwrap();
    let constant = TransferFunction::new(vec![
        cp(-1.0, [0.2, 0.9, 0.3], 0.2),
        cp(2.0, [0.2, 0.9, 0.3], 0.2),
    ])
    .unwrap();
    let mut r = bricked(&gpu, &v, 8);
    for (name, tf) in [("zero TF", &zero), ("constant TF", &constant)] {
        for step in [0.5, 2.0] {
            let mut s = settings(48, 48, step);
            s.blend = BlendMode::Hybrid;
            s.isosurfaces = vec![Isosurface {
                value: 0.0,
                opacity: 0.4,
                color: Some(c),
            }];
            let case = Case::new(&v, tf, orbit(&v, 20.0, 15.0), s);
            let out = case.render(&mut r);
            let offs = ray_offsets(&case, 48, 48);
            let (mut inside, mut outside) = (0, 0);
            for (p, &d) in out.hdr.iter().zip(&offs) {
                if d < 0.8 * radius {
                    inside += 1;
                    if tf == &zero {
                        assert!(
                            (p[3] - 0.64).abs() < 1e-5,
                            "{name} step {step}: alpha {}",
                            p[3]
                        );
                        for k in 0..3 {
                            let want = 0.64 * c[k] as f32;
                            assert!(
                                (p[k] - want).abs() < 1e-5,
                                "{name} step {step}: channel {k} {} (want {want})",
                                p[k]
                            );
                        }
                    } else {
                        assert!(p[3] >= 0.4 - 1e-6, "{name} step {step}: alpha {}", p[3]);
                    }
                } else if d > 1.2 * radius {
                    outside += 1;
                    assert_eq!(*p, [0.0; 4], "{name} step {step}: a ray missing the sphere");
                }
            }
            assert!(
                inside > 100 && outside > 100,
                "{inside} inside, {outside} outside"
            );
            if tf == &constant {
                // Behind the surface the constant medium does count.
                let deep = out
                    .hdr
                    .iter()
                    .zip(&offs)
                    .filter(|(_, &d)| d < 0.8 * radius)
                    .all(|(p, _)| p[3] > 0.64);
                assert!(deep, "{name} step {step}: no DVR behind the first crossing");
            }
        }
    }
    drop(r);
    finish(gpu);
}

#[test]
fn isosurface_tables_are_checked() {
    let base = "[volume]\ngenerate = { kind = \"sphere\" }\ndims = [8, 8, 8]\n\n[render]\nblend = \"hybrid\"\n";
    let dir = std::path::Path::new(".");
    let parse = |t: &str| rtvg::scene::Scene::parse(t, "hybrid.toml", dir);
    let ok = parse(&format!(
        "{base}\n[[isosurface]]\nvalue = 0.0\nopacity = 0.25\n\n[[isosurface]]\nvalue = -0.1\ncolor = [1, 0, 0]\n"
    ))
    .unwrap();
    assert_eq!(ok.settings.isosurfaces.len(), 2);
    assert_eq!(
        ok.settings.isosurfaces[1].opacity, 1.0,
        "opacity defaults to 1"
    );
    let cases = [
        (base.to_string(), "needs at least one [[isosurface]]"),
        (
            format!("{base}\n[[isosurface]]\nvalue = 0.0\nopacity = 1.5\n"),
            "[[isosurface]] #1: opacity 1.5 must be within [0, 1]",
        ),
        (
            format!("{base}\n[[isosurface]]\nvalue = 0.0\n\n[[isosurface]]\nvalue = nan\n"),
            "[[isosurface]] #2: value NaN must be finite",
        ),
        (
            format!("{base}\n[[isosurface]]\nvalue = 0.0\ncolor = [1, -1, 0]\n"),
            "color [1.0, -1.0, 0.0] must be finite, within [0, 1e6]",
        ),
        (
            format!("{base}\n[[isosurface]]\nvalue = 0.0\nopactiy = 0.5\n"),
            "opactiy",
        ),
        (
            format!("{base}{}", "\n[[isosurface]]\nvalue = 0.0\n".repeat(5)),
            "at most 4 isosurfaces",
        ),
    ];
    // The one-voxel shell's parameters are checked too.
    let shell =
        parse("[volume]\ngenerate = { kind = \"shell\", thickness = 0.0 }\ndims = [8, 8, 8]\n");
    let e = format!("{:#}", shell.err().expect("thickness 0"));
    assert!(e.contains("shell thickness 0 must be positive"), "{e}");
    for (text, want) in cases {
        let e = format!("{:#}", parse(&text).err().expect(want));
        assert!(e.contains(want), "error {e:?} lacks {want:?}");
        assert!(
            e.contains("hybrid.toml"),
            "error {e:?} does not name the file"
        );
    }
}

#[test]
fn adaptive_sampling_finds_a_one_voxel_shell_that_point_sampling_misses() {
    // A shell one voxel thick (a tent of half-width 1 voxel, iso 0.5) on a
    // 64^3 grid, first-hit isosurface, against the converged reference
    // (1/16 voxel). Point sampling at step h misses the rays whose two
    // crossings fall between samples. Adaptive sampling halves the
    // intervals whose ends could reach the iso value under the cell's
    // slope bound (value range per voxel, summed over the ray's direction
    // cosines) down to iso_min_step, so within the cells the grid visits it
    // finds every crossing pair farther apart than that; what it still
    // misses are rays that pass a shell cell between two samples without
    // one in it. Measured at 96^2: point sampling misses 0 / 74 / 297 of
    // the 716 covered pixels at steps 1 / 2 / 4, adaptive sampling 0 / 0 /
    // 0 (and at 256^2, `rtvg bench tools/scenes/shell.toml`, 0 of 5563 at
    // steps 0.5 to 4). Asserted: no hit the reference lacks (a hit needs a
    // sign change of the field), at most 1 % of the covered pixels missed,
    // and at most a quarter of point sampling's misses at steps 2 and 4.
    let gpu = gpu();
    let v = Generated {
        kind: GeneratedKind::Shell {
            radius: 0.6,
            thickness: 2.0 / 64.0,
        },
        dims: [64, 64, 64],
        spacing: [1.0, 1.0, 1.0],
    }
    .build()
    .unwrap();
    let tf = TransferFunction::new(vec![
        cp(0.0, [0.9, 0.8, 0.6], 0.0),
        cp(1.0, [0.9, 0.8, 0.6], 1.0),
    ])
    .unwrap();
    let mut r = Renderer::new(&gpu, &v).unwrap();
    let mut s = settings(96, 96, 1.0);
    s.blend = BlendMode::Iso;
    s.iso_value = 0.5;
    let mut case = Case::new(&v, &tf, orbit(&v, 30.0, 20.0), s);
    let reference = case.reference(&rtvg::reference::ReferenceOptions {
        threads: 2,
        ..Default::default()
    });
    for step in [1.0, 2.0, 4.0] {
        let mut missed = [0usize; 2];
        let mut covered = 0;
        for (i, min_step) in [0.0, 0.125].into_iter().enumerate() {
            case.settings.step = step;
            case.settings.iso_min_step = min_step;
            let out = case.render(&mut r);
            let e = rtvg::reference::compare(&out.hdr, 96, &reference, [0.0, 0.0, 0.0, 1.0]);
            eprintln!(
                "step {step}, iso_min_step {min_step}: missed {} extra {} of {} covered",
                e.missed, e.extra, e.covered
            );
            assert!(e.covered > 300);
            covered = e.covered;
            assert_eq!(e.extra, 0, "step {step}: hits the reference lacks");
            missed[i] = e.missed;
        }
        assert!(missed[1] <= missed[0], "step {step}: {missed:?}");
        assert!(
            100 * missed[1] <= covered,
            "step {step}: {missed:?} of {covered}"
        );
        if step >= 2.0 {
            assert!(
                4 * missed[1] <= missed[0],
                "step {step}: adaptive sampling missed {} against {}",
                missed[1],
                missed[0]
            );
        }
    }
    drop(r);
    finish(gpu);
}
