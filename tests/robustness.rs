//! Valid but extreme input renders what the reference renders: constant
//! volumes under the default and preset transfer functions, user-set near
//! planes, TF domains the GPU's f32 lookup cannot resolve (an error, not a
//! silent image). Validation on; every test ends clean.

mod common;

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
