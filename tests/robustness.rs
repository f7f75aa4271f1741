//! Valid but extreme input renders what the reference renders: constant
//! volumes under the default and preset transfer functions, user-set near
//! planes, TF domains the GPU's f32 lookup cannot resolve (an error, not a
//! silent image). Validation on; every test ends clean.

use crate::common;

use common::*;
use rtvg::render::Renderer;
use rtvg::scene::Scene;
use std::path::Path;

// Same derivation as tests/gpu.rs: against the reference sampling the GPU's
// positions only f32 arithmetic and the 4096-entry table differ, so RMSE
// < 2e-3 and p99 < 5e-3 over linear RGBA.
const PARITY_RMSE: f64 = 2e-3;
const PARITY_P99: f64 = 5e-3;

fn scene_dir() -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("rtvg-robustness-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A constant u8 or f32 NRRD of `dims`.
fn constant_nrrd(dir: &Path, name: &str, dims: [usize; 3], f32_value: Option<f32>) -> String {
    let n = dims[0] * dims[1] * dims[2];
    let (ty, payload): (&str, Vec<u8>) = match f32_value {
        Some(v) => ("float", (0..n).flat_map(|_| v.to_le_bytes()).collect()),
        None => ("uint8", vec![128u8; n]),
    };
    let mut bytes = format!(
        "NRRD0004\ntype: {ty}\ndimension: 3\nsizes: {} {} {}\nendian: little\nencoding: raw\n\n",
        dims[0], dims[1], dims[2]
    )
    .into_bytes();
    bytes.extend(payload);
    let file = format!("{name}.nrrd");
    std::fs::write(dir.join(&file), bytes).unwrap();
    file
}

/// A constant volume is not black: with the default TF (grayscale over the
/// value range, widened around a single value) and with presets, the GPU
/// matches the reference, and the reference itself is visibly non-empty.
#[test]
fn constant_volumes_render_like_the_reference() {
    let gpu = gpu();
    let dir = scene_dir();
    let cases = [
        ("one", [1, 1, 1], None, ""),
        ("cube", [4, 4, 4], None, ""),
        ("rod", [9, 1, 1], None, "preset = \"hot\""),
        ("hu", [3, 3, 3], Some(1000.0f32), "preset = \"ct-bone\""),
        ("big", [2, 2, 2], Some(1e30f32), ""),
        ("zero", [2, 2, 2], Some(0.0f32), ""),
    ];
    for (name, dims, value, tf) in cases {
        let file = constant_nrrd(&dir, name, dims, value);
        let text = format!(
            "[volume]\nfile = \"{file}\"\n[transfer_function]\n{tf}\n[render]\nwidth = 24\nheight = 24\njitter = false\nearly_termination = 1.0\n"
        );
        let text = text.replace("[transfer_function]\n\n", "");
        let scene = Scene::parse(&text, name, &dir).unwrap();
        let mut r = Renderer::new(&gpu, &scene.volume).unwrap();
        let mut case = Case::new(
            &scene.volume,
            &scene.tf,
            scene.camera,
            scene.settings.clone(),
        );
        case.value_map = scene.value_map;
        case.light = scene.light;
        let out = case.render(&mut r);
        let reference = case.reference(&discrete(scene.settings.step));
        let peak = reference.pixels.iter().map(|p| p[3]).fold(0.0f64, f64::max);
        assert!(peak > 0.05, "{name}: the reference is empty (alpha {peak})");
        let st = stats(diffs(&out, &reference));
        eprintln!(
            "{name} {dims:?}: reference peak alpha {peak:.3}, rmse {:.2e} p99 {:.2e}",
            st.rmse, st.p99
        );
        assert!(
            st.rmse < PARITY_RMSE && st.p99 < PARITY_P99,
            "{name}: rmse {} p99 {}",
            st.rmse,
            st.p99
        );
        drop(r);
    }
    finish(gpu);
}

/// TF control points narrower than the f32 lookup resolves at their
/// magnitude are an error naming the span, not a wrong image.
#[test]
fn unresolvable_tf_domain_is_an_error() {
    let dir = scene_dir();
    let file = constant_nrrd(&dir, "narrow", [2, 2, 2], Some(1e6));
    let text = format!(
        "[volume]\nfile = \"{file}\"\n[transfer_function]\npoints = [[1000000.0, 1, 1, 1, 0], [1000000.001, 1, 1, 1, 1]]\n"
    );
    let e = Scene::parse(&text, "narrow.toml", &dir)
        .unwrap_err()
        .to_string();
    assert!(e.contains("narrower than"), "{e}");
    assert!(e.contains("points"), "the error does not name the key: {e}");
}

/// The Marschner-Lobb field (48^3, bricks of 8: many proxy boxes, faces
/// ordered by depth) under `camera` (the scene's [camera] keys) at 32^2:
/// the GPU frame, the reference sampling the same positions, and their
/// differences.
fn ml_under_camera(
    gpu: &rtvg::gpu::Gpu,
    dir: &Path,
    name: &str,
    camera: &str,
) -> (
    rtvg::render::FrameOutput,
    rtvg::reference::ReferenceImage,
    Stats,
) {
    let text = format!(
        "[volume]\ngenerate = {{ kind = \"marschner-lobb\" }}\ndims = [48, 48, 48]\n\
         [transfer_function]\npoints = [[0, 0.2, 0.4, 0.9, 0.0], [0.5, 0.9, 0.8, 0.3, 0.3], [1, 1, 1, 1, 0.6]]\n\
         [camera]\n{camera}\n\
         [render]\nwidth = 32\nheight = 32\njitter = false\nearly_termination = 1.0\nshading = false\n"
    );
    let scene = Scene::parse(&text, name, dir).unwrap();
    let opts = rtvg::render::RendererOptions {
        brick_size: Some(8),
        ..Default::default()
    };
    let mut r = Renderer::with_options(gpu, &scene.volume, &opts).unwrap();
    let case = Case::new(
        &scene.volume,
        &scene.tf,
        scene.camera,
        scene.settings.clone(),
    );
    let out = case.render(&mut r);
    let reference = case.reference(&discrete(scene.settings.step));
    let st = stats(diffs(&out, &reference));
    drop(r);
    (out, reference, st)
}

/// User-set near planes from 1e-7 of the camera distance up: no holes (the
/// GPU matches the reference sampling the same positions).
#[test]
fn tiny_near_planes_cut_no_holes() {
    let gpu = gpu();
    let dir = scene_dir();
    for (k, near) in [1e-7, 1e-6, 5e-4, 1e-2].into_iter().enumerate() {
        for inside in [false, true] {
            let eye = if inside {
                "[0, -5, 3]"
            } else {
                "[0, -130, 45]"
            };
            let (_, _, st) = ml_under_camera(
                &gpu,
                &dir,
                &format!("near{k}"),
                &format!("eye = {eye}\nnear = {near}\nfov = 40"),
            );
            eprintln!(
                "near {near:e} ({}): rmse {:.2e} p99 {:.2e} max {:.2e}",
                if inside { "inside" } else { "outside" },
                st.rmse,
                st.p99,
                st.max
            );
            assert!(
                st.rmse < PARITY_RMSE && st.p99 < PARITY_P99,
                "near {near}: rmse {} p99 {}",
                st.rmse,
                st.p99
            );
        }
    }
    finish(gpu);
}

/// User-set far planes end the rays where they cut the volume (in front
/// of it, through it, behind it): the GPU matches the reference sampling
/// the same positions; rays whose back faces lie beyond the far plane
/// keep their front part (they used to be dropped whole: the rasterizer
/// clipped the back faces that give the ray length).
#[test]
fn far_planes_cut_the_volume_like_the_reference() {
    let gpu = gpu();
    let dir = scene_dir();
    // The eye is 137.6 from the centre; the box reaches ~33 either side.
    for far in [100.0, 125.0, 137.6, 160.0, 400.0] {
        let (out, _reference, st) = ml_under_camera(
            &gpu,
            &dir,
            "far",
            &format!("eye = [0, -130, 45]\nfar = {far}\nfov = 40"),
        );
        let covered = out.hdr.iter().filter(|p| p[3] > 0.01).count();
        eprintln!(
            "far {far}: {covered} px covered; rmse {:.2e} p99 {:.2e} max {:.2e}",
            st.rmse, st.p99, st.max
        );
        assert!(
            st.rmse < PARITY_RMSE && st.p99 < PARITY_P99,
            "far {far}: rmse {} p99 {}",
            st.rmse,
            st.p99
        );
        if far == 100.0 {
            assert_eq!(covered, 0, "far {far}: the volume lies beyond it");
        } else {
            assert!(covered > 300, "far {far}: {covered} px");
        }
    }
    finish(gpu);
}

/// A camera far away with a narrow field of view: no cracks along brick
/// seams up to the documented limit (the GPU matches the reference: rays
/// anchored next to the volume, faces ordered exactly), 1e5 volume extents
/// and far beyond, and past the limit an error naming it, not a wrong image.
#[test]
fn far_camera_has_no_seams() {
    let gpu = gpu();
    let dir = scene_dir();
    // 48 voxels: 2.4e12 voxels is past MAX_CAMERA_DISTANCE_VOXELS (2^40).
    let far = "[volume]\ngenerate = { kind = \"marschner-lobb\" }\ndims = [48, 48, 48]\n\
               [camera]\ndistance = 2.4e12\nfov = 2.4e-9\n";
    let e = Scene::parse(far, "far.toml", &dir).unwrap_err().to_string();
    assert!(
        e.contains("distance") && e.contains("voxels from the volume"),
        "{e}"
    );
    // 1e3, 1e5 (the camera distance of the far-camera report, where rays
    // from the eye cracked) and 1e9 volume extents; the field of view keeps
    // the volume at the same size in the image.
    for dist in [4.8e4f64, 4.8e6, 4.8e10] {
        let fov = 5760.0 / dist;
        let (_out, reference, st) = ml_under_camera(
            &gpu,
            &dir,
            "far",
            &format!("distance = {dist}\nfov = {fov}\nazimuth = 30\nelevation = 20"),
        );
        let covered = reference.pixels.iter().filter(|p| p[3] > 0.01).count();
        eprintln!(
            "distance {dist:e}, fov {fov}: {covered} covered pixels, rmse {:.2e} p99 {:.2e} max {:.2e}",
            st.rmse, st.p99, st.max
        );
        assert!(covered > 200, "the volume does not fill the view");
        assert!(
            st.rmse < PARITY_RMSE && st.p99 < PARITY_P99,
            "distance {dist}: rmse {} p99 {}",
            st.rmse,
            st.p99
        );
    }
    finish(gpu);
}

/// The same field scaled over the whole f32 range (subnormal to 1e30), with
/// a TF scaled alike, shaded and unshaded: the image is the same as at
/// scale 1 and matches the reference (gradients, zero-gradient threshold and
/// table lookups are scale-invariant).
#[test]
fn value_scale_from_subnormal_to_huge() {
    use rtvg::tf::{ControlPoint, TransferFunction};
    use rtvg::volume::{Generated, GeneratedKind, Volume, VoxelData};
    let gpu = gpu();
    let base = Generated {
        kind: GeneratedKind::MarschnerLobb,
        dims: [24; 3],
        spacing: [1.0; 3],
    }
    .build()
    .unwrap();
    let VoxelData::F32(f) = &base.data else {
        unreachable!()
    };
    let mut first: Option<Vec<[f32; 4]>> = None;
    for scale in [1.0f64, 1e-40, 1e-18, 1e25, 1e30] {
        let data: Vec<f32> = f.iter().map(|&x| (x as f64 * scale) as f32).collect();
        let v = Volume::new(
            std::path::Path::new("scaled"),
            [24; 3],
            [1.0; 3],
            VoxelData::F32(data),
        )
        .unwrap();
        let cp = |t: f64, c: [f64; 3], a: f64| ControlPoint {
            value: t * scale,
            color: c,
            opacity: a,
        };
        let tf = TransferFunction::new(vec![
            cp(0.0, [0.1, 0.1, 0.8], 0.0),
            cp(0.5, [0.9, 0.6, 0.2], 0.3),
            cp(1.0, [1.0, 1.0, 1.0], 0.6),
        ])
        .unwrap();
        for shading in [false, true] {
            let mut r = Renderer::new(&gpu, &v).unwrap();
            let mut s = settings(24, 24, 0.5);
            s.shading = shading;
            s.gradients = rtvg::model::Gradients::OnTheFly;
            let case = Case::new(&v, &tf, orbit(&v, 30.0, 20.0), s);
            let out = case.render(&mut r);
            let st = stats(diffs(&out, &case.reference(&discrete(0.5))));
            let covered = out.hdr.iter().filter(|p| p[3] > 0.01).count();
            eprintln!(
                "scale {scale:e} shading {shading}: {covered} covered, rmse {:.2e} p99 {:.2e}",
                st.rmse, st.p99
            );
            assert!(covered > 100, "scale {scale:e}: empty image");
            assert!(
                st.rmse < PARITY_RMSE && st.p99 < PARITY_P99,
                "scale {scale:e} shading {shading}: rmse {} p99 {}",
                st.rmse,
                st.p99
            );
            if !shading {
                match &first {
                    None => first = Some(out.hdr.clone()),
                    Some(f1) => {
                        let d = f1
                            .iter()
                            .zip(&out.hdr)
                            .map(|(a, b)| (0..4).map(|c| (a[c] - b[c]).abs()).fold(0f32, f32::max))
                            .fold(0f32, f32::max);
                        // Subnormal values keep fewer significant bits
                        // (1e-40 has ~16): relative error ~2^-16 in value.
                        assert!(d < 1e-3, "scale {scale:e}: differs from scale 1 by {d}");
                    }
                }
            }
            drop(r);
        }
    }
    finish(gpu);
}

/// Rays exactly in the plane of an outer face (the face seen edge-on): the
/// row of pixels whose rays graze the face matches the reference, no
/// dropped row or column.
#[test]
fn faces_seen_exactly_edge_on() {
    let gpu = gpu();
    let dir = scene_dir();
    // 16^3 voxels of spacing 1: the box is [-8, 8]^3. Height 33: pixel row
    // 16's rays have no vertical component, so with the eye at z = 8 they
    // lie in the top face's plane; width 33 does the same for column 16 and
    // the face y = 8 with the eye at y = 8.
    for (eye, target) in [
        ("[-40, 0.3, 8]", "[0, 0.3, 8]"),
        ("[-40, 8, 0.3]", "[0, 8, 0.3]"),
        ("[-40, 8, 8]", "[0, 8, 8]"),
    ] {
        let text = format!(
            "[volume]\ngenerate = {{ kind = \"slab\", density = 0.05 }}\ndims = [16, 16, 16]\n\
             [transfer_function]\npoints = [[0, 1, 1, 1, 0.3], [1, 1, 1, 1, 0.3]]\n\
             [camera]\neye = {eye}\ntarget = {target}\nfov = 40\n\
             [render]\nwidth = 33\nheight = 33\njitter = false\nearly_termination = 1.0\nshading = false\n"
        );
        let scene = Scene::parse(&text, "edge", &dir).unwrap();
        // Bricks of 4: the grazed face is made of many proxy faces.
        let opts = rtvg::render::RendererOptions {
            brick_size: Some(4),
            ..Default::default()
        };
        let mut r = Renderer::with_options(&gpu, &scene.volume, &opts).unwrap();
        let case = Case::new(
            &scene.volume,
            &scene.tf,
            scene.camera,
            scene.settings.clone(),
        );
        let out = case.render(&mut r);
        let reference = case.reference(&discrete(scene.settings.step));
        let mut bad = Vec::new();
        for y in 0..33u32 {
            for x in 0..33u32 {
                let g = out.hdr[(y * 33 + x) as usize][3] as f64;
                let rf = reference.pixels[(y * 33 + x) as usize][3];
                if (g - rf).abs() > 0.02 {
                    bad.push((x, y, g, rf));
                }
            }
        }
        eprintln!(
            "eye {eye}: {} pixels differ: {:?}",
            bad.len(),
            &bad[..bad.len().min(6)]
        );
        assert!(bad.is_empty(), "eye {eye}: {} pixels differ", bad.len());
        drop(r);
    }
    finish(gpu);
}

/// TF opacities from 1e-12 to 1 - 1e-9 (and exactly 1): the GPU matches the
/// reference; nothing is lost to f32 rounding of 1 - a.
#[test]
fn opacities_near_zero_and_one() {
    use rtvg::tf::{ControlPoint, TransferFunction};
    let gpu = gpu();
    let v = rtvg::volume::Generated {
        kind: rtvg::volume::GeneratedKind::MarschnerLobb,
        dims: [20; 3],
        spacing: [1.0; 3],
    }
    .build()
    .unwrap();
    let mut r = Renderer::new(&gpu, &v).unwrap();
    for a in [1e-12, 1e-6, 0.5, 1.0 - 1e-6, 1.0 - 1e-9, 1.0] {
        let tf = TransferFunction::new(vec![
            ControlPoint {
                value: 0.0,
                color: [0.2, 0.5, 0.9],
                opacity: a,
            },
            ControlPoint {
                value: 1.0,
                color: [1.0, 0.8, 0.3],
                opacity: a,
            },
        ])
        .unwrap();
        for step in [0.5, 2.0] {
            let case = Case::new(&v, &tf, orbit(&v, 30.0, 20.0), settings(20, 20, step));
            let out = case.render(&mut r);
            let reference = case.reference(&discrete(step));
            let st = stats(diffs(&out, &reference));
            eprintln!(
                "opacity {a:e} step {step}: rmse {:.2e} max {:.2e}",
                st.rmse, st.max
            );
            assert!(
                st.rmse < PARITY_RMSE && st.p99 < PARITY_P99,
                "opacity {a}: rmse {} p99 {}",
                st.rmse,
                st.p99
            );
        }
    }
    drop(r);
    finish(gpu);
}
