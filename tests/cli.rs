//! Whole-program checks of the `rtvg` command line (validation on). Eight
//! runs of the binary end to end (`rtvg_process`: the default render, a
//! conversion, a DICOM folder, the out-of-core scene, an unknown device's
//! exit code, `devices`, progress off a terminal, a closed pipe); every
//! other check runs the same entry point in process (`rtvg()`, through
//! `rtvg::cli::run_captured`, which captures what the binary prints, and
//! `render_scene`).

mod common;

use std::path::PathBuf;
use std::process::Command;

/// `rtvg --validate ARGS` as a process: for the end-to-end runs (exit
/// codes, pipes, the working directory, progress off a terminal), about
/// eight in this file.
fn rtvg_process() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_rtvg"));
    c.arg("--validate");
    c
}

/// `rtvg --validate ARGS` in process (`rtvg::cli::run_captured`: the
/// binary's parsing, checks and output, without a process), with the
/// shape of `std::process::Command` so a check reads the same either way.
struct InProcess(Vec<std::ffi::OsString>);

struct Status(bool);

impl Status {
    fn success(&self) -> bool {
        self.0
    }
    /// The binary's exit code: 0, or 1 after `rtvg: error: ...`.
    fn code(&self) -> Option<i32> {
        Some(if self.0 { 0 } else { 1 })
    }
}

struct Output {
    status: Status,
    stdout: Vec<u8>,
    stderr: Vec<u8>,
}

impl InProcess {
    fn arg(&mut self, a: impl AsRef<std::ffi::OsStr>) -> &mut Self {
        self.0.push(a.as_ref().to_owned());
        self
    }
    fn args<I, S>(&mut self, args: I) -> &mut Self
    where
        I: IntoIterator<Item = S>,
        S: AsRef<std::ffi::OsStr>,
    {
        for a in args {
            self.arg(a);
        }
        self
    }
    fn output(&mut self) -> std::io::Result<Output> {
        let c = rtvg::cli::run_captured(self.0.clone());
        Ok(Output {
            status: Status(c.success()),
            stdout: c.stdout.into_bytes(),
            stderr: c.stderr.into_bytes(),
        })
    }
}

fn rtvg() -> InProcess {
    InProcess(vec!["rtvg".into(), "--validate".into()])
}

/// `rtvg --validate ARGS` as the binary (`process`) or in process: the
/// exit code, stdout and stderr.
fn run_rtvg(process: bool, args: &[std::ffi::OsString]) -> (Option<i32>, String, String) {
    let (code, out, err) = if process {
        let o = rtvg_process().args(args).output().unwrap();
        (o.status.code(), o.stdout, o.stderr)
    } else {
        let o = rtvg().args(args).output().unwrap();
        (o.status.code(), o.stdout, o.stderr)
    };
    let text = |b: Vec<u8>| String::from_utf8_lossy(&b).into_owned();
    (code, text(out), text(err))
}

/// Writes `text` to the scene file `p` and runs `rtvg --validate render
/// ARGS -o x.png p` in process (`rtvg::cli::run_args`, the binary's own
/// parsing and checks): whether it succeeded, and the error as the binary
/// prints it.
fn render_scene(p: &std::path::Path, text: &str, args: &[&str]) -> (bool, String) {
    std::fs::write(p, text).unwrap();
    let out = tmp(&format!(
        "x-{}.png",
        p.file_stem().unwrap_or_default().to_string_lossy()
    ));
    let mut argv: Vec<std::ffi::OsString> =
        vec!["rtvg".into(), "--validate".into(), "render".into()];
    argv.extend(args.iter().map(|a| a.into()));
    argv.extend(["-o".into(), out.into_os_string(), p.as_os_str().to_owned()]);
    match rtvg::cli::run_args(argv) {
        Ok(()) => (true, String::new()),
        Err(e) => (false, format!("rtvg: error: {e:#}")),
    }
}

/// `rtvg render [--size SIZE] -o png input`, which must succeed.
fn render_ok(png: &std::path::Path, input: &std::path::Path, size: Option<&str>) {
    let mut c = rtvg();
    c.arg("render");
    if let Some(sz) = size {
        c.args(["--size", sz]);
    }
    let o = c.arg("-o").arg(png).arg(input).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// Two PNGs hold the same pixels.
fn assert_same_png(a: &std::path::Path, b: &std::path::Path) {
    assert_eq!(
        image::open(a).unwrap().to_rgba8().as_raw(),
        image::open(b).unwrap().to_rgba8().as_raw(),
        "the written scene renders differently"
    );
}

/// A generated torus written to `path` as gzip NRRD (returned too).
fn torus_nrrd(path: &std::path::Path, dims: [usize; 3], spacing: [f64; 3]) -> rtvg::volume::Volume {
    let v = rtvg::volume::Generated {
        kind: rtvg::volume::GeneratedKind::Torus {
            major: 0.5,
            minor: 0.2,
        },
        dims,
        spacing,
    }
    .build()
    .unwrap();
    v.write_nrrd(path, true).unwrap();
    v
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("rtvg-cli-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

#[test]
fn render_default_scene_png_and_exr() {
    for ext in ["png", "exr"] {
        let out = tmp(&format!("default.{ext}"));
        // The PNG from the binary (end to end), the EXR in process.
        let mut args: Vec<std::ffi::OsString> =
            ["render", "--size", "96x80", "-o"].map(Into::into).to_vec();
        args.push(out.clone().into());
        let (code, _, stderr) = run_rtvg(ext == "png", &args);
        let ok = code == Some(0);
        assert!(ok, "rtvg render failed: {stderr}");
        assert!(
            stderr.contains("validation: 0 errors, 0 warnings, 0 performance warnings"),
            "{stderr}"
        );
        if ext == "png" {
            let img = image::open(&out).unwrap().to_rgba8();
            assert_eq!(img.dimensions(), (96, 80));
            // The phantom covers the centre; the corner is background.
            let c = img.get_pixel(48, 40);
            let k = img.get_pixel(0, 0);
            assert_ne!(c, k, "centre pixel equals the background");
        } else {
            let img = exr::prelude::read_first_rgba_layer_from_file(
                &out,
                |res, _| vec![[0f32; 4]; res.width() * res.height()],
                |px: &mut Vec<[f32; 4]>, pos, (r, g, b, a): (f32, f32, f32, f32)| {
                    px[pos.y() * 96 + pos.x()] = [r, g, b, a]
                },
            )
            .unwrap();
            let px = &img.layer_data.channel_data.pixels;
            assert!(px.iter().all(|p| p.iter().all(|c| c.is_finite())));
            assert!(px[40 * 96 + 48][0] > px[0][0]);
        }
    }
}

#[test]
fn scene_typo_and_bad_values_name_key_and_line() {
    let p = tmp("typo.toml");
    let (ok, e) = render_scene(
        &p,
        "[volume]\ngenerate = { kind = \"sphere\" }\ndims = [8, 8, 8]\n\n[render]\nstpe = 0.5\n",
        &[],
    );
    assert!(!ok);
    assert!(
        e.contains("typo.toml") && e.contains("stpe") && e.contains("line 6"),
        "{e}"
    );

    let (ok, e) = render_scene(
        &p,
        "[volume]\ngenerate = { kind = \"sphere\" }\ndims = [8, 8, 8]\n[render]\nstep = -1.0\n",
        &[],
    );
    assert!(!ok);
    assert!(
        e.contains("typo.toml") && e.contains("line 5") && e.contains("step"),
        "{e}"
    );

    // A generated volume's bad spacing is reported under `spacing`, on its
    // line (it was reported as `dims`).
    let (ok, e) = render_scene(
        &p,
        "[volume]\ngenerate = { kind = \"sphere\" }\ndims = [8, 8, 8]\nspacing = [1, 0, 1]\n",
        &[],
    );
    assert!(!ok);
    assert!(
        e.contains("line 4") && e.contains("spacing") && !e.contains("dims"),
        "{e}"
    );

    let (ok, e) = render_scene(&p, "[volume]\nfile = \"nothere.nrrd\"\n", &[]);
    assert!(!ok);
    assert!(e.contains("nothere.nrrd") && e.contains("not found"), "{e}");

    let (ok, e) = render_scene(
        &p,
        "[volume]\ngenerate = { kind = \"sphere\" }\n[transfer_function]\npreset = \"ct-bones\"\n",
        &[],
    );
    assert!(!ok);
    assert!(
        e.contains("ct-bones") && e.contains("line 4") && e.contains("ct-bone,"),
        "{e}"
    );
}

#[test]
fn info_and_devices() {
    let p = tmp("info.nrrd");
    torus_nrrd(&p, [12, 10, 8], [1.0, 1.0, 2.0]);
    let o = rtvg().arg("info").arg(&p).output().unwrap();
    let s = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        s.contains("12 x 10 x 8")
            && s.contains("f32")
            && s.contains("1 x 1 x 2")
            && s.contains("histogram"),
        "{s}"
    );
    let o = Command::new(env!("CARGO_BIN_EXE_rtvg"))
        .arg("devices")
        .output()
        .unwrap();
    assert!(o.status.success());
    assert!(String::from_utf8_lossy(&o.stdout).contains("usable"));
}

#[test]
fn bench_prints_table_and_csv() {
    let csv = tmp("bench.csv");
    let o = rtvg()
        .args([
            "bench", "--full", "--size", "48x48", "--steps", "1,2", "--frames", "2", "--warmup",
            "1", "--csv",
        ])
        .arg(&csv)
        .output()
        .unwrap();
    let s = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(s.contains("RMSE") && s.contains("PSNR"), "{s}");
    let c = std::fs::read_to_string(&csv).unwrap();
    // Header + 2 steps x (point, pre-integrated) x (skipping, plain).
    assert_eq!(c.lines().count(), 9, "{c}");
    // Skipping drops only transparent samples: the same error as plain.
    let rows: Vec<Vec<&str>> = c.lines().skip(1).map(|l| l.split(',').collect()).collect();
    let col = |name: &str| {
        c.lines()
            .next()
            .unwrap()
            .split(',')
            .position(|h| h == name)
            .unwrap()
    };
    let (skip, rmse) = (col("skipping"), col("rmse"));
    for pair in rows.chunks(2) {
        assert_eq!(pair[0][skip], "true");
        assert_eq!(pair[1][skip], "false");
        let (a, b): (f64, f64) = (
            pair[0][rmse].parse().unwrap(),
            pair[1][rmse].parse().unwrap(),
        );
        assert!(
            (a - b).abs() < 1e-4,
            "skipping changed the error: {a} vs {b}"
        );
    }
}

#[test]
fn mem_report_lists_pool_and_every_allocation() {
    let json = tmp("mem.json");
    let o = rtvg()
        .args([
            "mem",
            "--size",
            "32x32",
            "--brick-size",
            "16",
            "--brick-budget",
            "64MiB",
            "--json",
        ])
        .arg(&json)
        .output()
        .unwrap();
    let s = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        s.contains("brick pool") && s.contains("index texture") && s.contains("brick_pool"),
        "{s}"
    );
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let pool = v["pool_bytes"].as_u64().unwrap();
    assert!(pool > 0 && pool <= 64 << 20);
    // In core: every active non-constant brick is resident at level 0.
    let at = |k: &str| v[k].as_u64().unwrap();
    assert_eq!(
        v["levels"][0]["resident"].as_u64().unwrap(),
        at("active_bricks") - at("constant_bricks")
    );
    assert_eq!(v["brick_size"].as_u64(), Some(16));
    // Slot arithmetic from the layout: bricks of 16 with the 1-voxel
    // apron the default scene's filters need (shaded from the gradient
    // pool: trilinear samples only) are 18^3 f32 voxels (the default scene
    // is a generated f32 volume).
    assert_eq!(v["slot_edge"].as_u64(), Some(18));
    assert_eq!(v["slot_bytes"].as_u64(), Some(18 * 18 * 18 * 4));
    assert_eq!(pool, v["pool_slots"].as_u64().unwrap() * 18 * 18 * 18 * 4);
    // Exactly what this scene uses is allocated (gpu-allocator's own list):
    // shaded DVR in core without meshes has a gradient pool, no geometry
    // images and no occlusion queries (those exist only out of core).
    let allocs = v["allocations"].as_array().unwrap();
    let names: std::collections::BTreeSet<&str> =
        allocs.iter().map(|a| a["name"].as_str().unwrap()).collect();
    for want in [
        "brick_pool",
        "gradient_pool",
        "gradient_scales",
        "index_texture",
        "index_constant_values",
        "skip_cells",
        "brick_feedback",
        "frame_uniforms",
        "tf_table",
        "proxy_boxes",
        "ray_start_image",
        "ray_length_image",
        "raysetup_depth",
        "compositing_buffer",
        "output_image",
        "samples_taken",
        "readback_hdr",
        "readback_ldr",
    ] {
        assert!(names.contains(want), "no allocation '{want}': {names:?}");
    }
    for absent in [
        "geometry_color",
        "geometry_ray_parameter",
        "occlusion_candidate_boxes",
        "preintegration_table",
        "mesh_positions",
    ] {
        assert!(
            !names.contains(absent),
            "'{absent}' exists but the scene does not use it"
        );
    }
    assert!(allocs
        .iter()
        .any(|a| a["name"] == "brick_pool" && a["bytes"].as_u64() >= Some(pool)));
    // Bad sizes are rejected with a clear message.
    let o = rtvg()
        .args(["mem", "--brick-budget", "12XB"])
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("unknown unit"));
}

#[test]
fn mem_camera_path_writes_series_and_plot() {
    let json = tmp("path.json");
    let png = tmp("path.png");
    let scene = tmp("virtual.toml");
    std::fs::write(
        &scene,
        "[volume]\ngenerate = { kind = \"marschner-lobb\" }\ndims = [256, 256, 256]\nvirtual = true\n\
         [transfer_function]\npoints = [[0.0, 1, 1, 1, 0.0], [1.0, 1, 1, 1, 0.3]]\n[render]\nshading = false\n",
    )
    .unwrap();
    let o = rtvg()
        .args([
            "mem",
            "--size",
            "48x48",
            "--brick-budget",
            "2MiB",
            "--path",
            "6",
            "--plot",
        ])
        .arg(&png)
        .arg("--json")
        .arg(&json)
        .arg(&scene)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let path = v["path"].as_array().unwrap();
    assert_eq!(path.len(), 6);
    let slots = v["pool_slots"].as_u64().unwrap();
    assert!(v["pool_bytes"].as_u64().unwrap() <= 2 << 20);
    for f in path {
        assert!(f["occupied_slots"].as_u64().unwrap() <= slots);
        let by: u64 = f["by_level"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_u64().unwrap())
            .sum();
        assert_eq!(by, f["occupied_slots"].as_u64().unwrap());
    }
    let img = image::open(&png).unwrap();
    assert!(img.width() > 100 && img.height() > 100);
}

#[test]
fn bench_storage_compares_buffer_and_sampled_image() {
    // A u8 volume (the sampled-image path is u8 only), under validation.
    let nrrd = tmp("u8.nrrd");
    let g = rtvg::volume::Generated {
        kind: rtvg::volume::GeneratedKind::MarschnerLobb,
        dims: [24, 20, 16],
        spacing: [1.0; 3],
    }
    .build()
    .unwrap();
    let rtvg::volume::VoxelData::F32(f) = &g.data else {
        unreachable!()
    };
    let data = rtvg::volume::VoxelData::U8(f.iter().map(|x| (x * 255.0).round() as u8).collect());
    rtvg::volume::Volume::new(&nrrd, g.dims, g.spacing, data)
        .unwrap()
        .write_nrrd(&nrrd, false)
        .unwrap();
    let scene = tmp("u8.toml");
    std::fs::write(
        &scene,
        "[volume]\nfile = \"u8.nrrd\"\n[render]\nwidth = 32\nheight = 32\n",
    )
    .unwrap();
    let o = rtvg()
        .args(["bench-storage", "--frames", "1"])
        .arg(&scene)
        .output()
        .unwrap();
    let s = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        s.contains("storage buffer")
            && s.contains("sampled 3D image")
            && s.contains("largest difference"),
        "{s}"
    );
    let diff: f64 = s
        .lines()
        .find(|l| l.contains("largest difference"))
        .unwrap()
        .split_whitespace()
        .rev()
        .nth(2)
        .unwrap()
        .parse()
        .unwrap();
    // The sampler's 8-bit filter weights: at most 1/256 of the value range
    // per lookup, amplified by compositing; the images must still agree
    // roughly (a wrong texture coordinate convention would not).
    assert!(diff < 0.1, "buffer and image disagree by {diff}");
}

/// A device selection that matches nothing is an error exit with a
/// message, not a crash (the loader must outlive the instance's cleanup).
#[test]
fn unknown_device_is_an_error_not_a_crash() {
    // One selection in process, the other as the binary (its exit code
    // and a clean exit after the instance's cleanup).
    for (sel, process) in [("99", false), ("no-such-device", true)] {
        let out = tmp("nodevice.png");
        let mut args: Vec<std::ffi::OsString> =
            ["--gpu", sel, "render", "-o"].map(Into::into).to_vec();
        args.push(out.clone().into());
        let (code, _, stderr) = run_rtvg(process, &args);
        assert_eq!(code, Some(1), "--gpu {sel}: {stderr}");
        assert!(stderr.contains("matches no device"), "{stderr}");
        assert!(!out.exists());
    }
}

/// Outputs never overwrite an input, never leave a partial file, and are
/// checked before the work starts.
#[test]
fn outputs_are_checked_and_never_destroy_inputs() {
    let dir = tmp("outputs");
    std::fs::create_dir_all(&dir).unwrap();
    let nrrd = dir.join("small.nrrd");
    // A 4x3x2 u8 volume with an attached raw payload.
    let mut bytes =
        b"NRRD0004\ntype: uint8\ndimension: 3\nsizes: 4 3 2\nencoding: raw\n\n".to_vec();
    bytes.extend((0..24u8).map(|i| i * 10));
    std::fs::write(&nrrd, &bytes).unwrap();
    let cache = dir.join("small.rtvgb");
    // The first conversion end to end (the binary), the rest in process.
    let o = rtvg_process()
        .arg("convert")
        .arg(&nrrd)
        .arg(&cache)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let original = std::fs::read(&cache).unwrap();
    // Output = input, by the same path, another spelling and a hard link.
    let link = dir.join("link.rtvgb");
    let _ = std::fs::remove_file(&link);
    std::fs::hard_link(&cache, &link).unwrap();
    let spelled = dir.join(".").join("small.rtvgb");
    for out in [&cache, &spelled, &link] {
        let o = rtvg().arg("convert").arg(&cache).arg(out).output().unwrap();
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "convert onto its input succeeded");
        assert!(stderr.contains("the output is the input"), "{stderr}");
        assert_eq!(
            std::fs::read(&cache).unwrap(),
            original,
            "the input changed"
        );
    }
    // A brick cache is not silently written as a header-only NRRD.
    let back = dir.join("back.nrrd");
    let o = rtvg()
        .arg("convert")
        .arg(&cache)
        .arg(&back)
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(!back.exists(), "a partial NRRD was left behind");
    // A failing conversion leaves an existing output untouched and no
    // temporary file.
    let truncated = dir.join("truncated.nrrd");
    std::fs::write(&truncated, &bytes[..bytes.len() - 5]).unwrap();
    let o = rtvg()
        .arg("convert")
        .arg(&truncated)
        .arg(&cache)
        .output()
        .unwrap();
    assert!(!o.status.success(), "a truncated NRRD converted");
    assert_eq!(std::fs::read(&cache).unwrap(), original);
    let leftovers: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().contains(".partial-"))
        .collect();
    assert!(leftovers.is_empty(), "temporary files left: {leftovers:?}");
    // Output checks come before the work: no rendering for a missing
    // directory or an unknown extension.
    for bad in ["no/such/dir/x.png", "x.jpg"] {
        let o = rtvg()
            .args(["render", "--size", "8x8", "-o"])
            .arg(dir.join(bad))
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{bad}: {stderr}");
        assert!(
            !stderr.contains("rendered"),
            "{bad}: rendered before failing: {stderr}"
        );
    }
}

/// The shipped virtual scene (a 2048^3 field, 32 GiB as f32) renders out of
/// core from bricks evaluated on upload: `virtual = true` is honoured.
#[test]
fn shipped_virtual_scene_renders_out_of_core() {
    let out = tmp("virtual.png");
    let o = rtvg_process()
        .args([
            "render",
            "tools/scenes/virtual-2048.toml",
            "--size",
            "48x48",
        ])
        .args(["--brick-budget", "32MiB", "-o"])
        .arg(&out)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{stdout}\n{stderr}");
    assert!(stdout.contains("out of core"), "{stdout}");
    assert!(
        stderr.contains("validation: 0 errors, 0 warnings, 0 performance warnings"),
        "{stderr}"
    );
    let img = image::open(&out).unwrap().to_rgba8();
    let lit = img
        .pixels()
        .filter(|p| p[3] > 0 && p[0] as u32 + p[1] as u32 + p[2] as u32 > 30)
        .count();
    assert!(lit > 100, "only {lit} lit pixels");
}

/// Virtual volumes too large for their tables: a clear error naming the
/// table and the limit, before anything is allocated (a 65 536^3 virtual
/// volume used to abort allocating 137 GB of cell min/max tables).
#[test]
fn virtual_volumes_beyond_the_tables_are_errors() {
    for (dims, want) in [
        ("65536, 65536, 65536", "brick index"),
        ("65536, 65536, 16", "skip-cell grid"),
    ] {
        let p = tmp(&format!("huge-{}.toml", want.replace(' ', "-")));
        std::fs::write(
            &p,
            format!(
                "[volume]\ngenerate = {{ kind = \"sphere\" }}\ndims = [{dims}]\nvirtual = true\n[render]\nwidth = 16\nheight = 16\n"
            ),
        )
        .unwrap();
        let o = rtvg()
            .args(["render", "-o"])
            .arg(tmp("huge.png"))
            .arg(&p)
            .output()
            .unwrap();
        let e = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{e}");
        assert!(
            e.contains(want) && e.contains("maxStorageBufferRange"),
            "{e}"
        );
    }
    // Stored, the same field exceeds memory: the advice is `virtual`.
    let p = tmp("huge-stored.toml");
    std::fs::write(
        &p,
        "[volume]\ngenerate = { kind = \"sphere\" }\ndims = [65536, 65536, 65536]\n",
    )
    .unwrap();
    let o = rtvg()
        .args(["render", "-o"])
        .arg(tmp("huge.png"))
        .arg(&p)
        .output()
        .unwrap();
    let e = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{e}");
    assert!(e.contains("line 3") && e.contains("virtual = true"), "{e}");
}

/// One rule for TF values in every table: an opacity outside [0, 1] or a
/// colour outside [0, 1e6] is an error naming the key and the value in
/// scene points, ParaView JSON (`RGBPoints`, `Points`) and the `opacity`
/// key alike (ParaView opacities used to be clamped silently), and a
/// window over a one-value colour map is checked, not divided by zero.
#[test]
fn tf_values_follow_one_rule_in_every_table() {
    use rtvg::scene::Scene;
    let dir = std::env::temp_dir().join(format!("rtvg-tf-rule-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let head =
        "[volume]\ngenerate = { kind = \"sphere\" }\ndims = [8, 8, 8]\n[transfer_function]\n";
    let json = |name: &str, body: &str| {
        std::fs::write(dir.join(name), body).unwrap();
        name.to_string()
    };
    let ok = json(
        "ok.json",
        r#"[{"Name": "m", "RGBPoints": [0, 0, 0, 1, 1, 1, 0, 0]}]"#,
    );
    let bad_points = json(
        "bad_points.json",
        r#"[{"Name": "m", "RGBPoints": [0, 0, 0, 1, 1, 1, 0, 0], "Points": [0, 0, 0.5, 0, 1, 1.5, 0.5, 0]}]"#,
    );
    let bad_rgb = json(
        "bad_rgb.json",
        r#"[{"Name": "m", "RGBPoints": [0, 0, 0, 1, 1, -1, 0, 0]}]"#,
    );
    let one = json(
        "one.json",
        r#"[{"Name": "m", "RGBPoints": [0.3, 1, 0, 0]}]"#,
    );
    let cases: Vec<(String, &[&str])> = vec![
        (
            "points = [[0, 0, 0, 0, 0], [1, 1, 1, 1, 1.5]]\n".into(),
            &["points", "opacity 1.5", "[0, 1]"],
        ),
        (
            "points = [[0, 0, 0, 0, 0], [1, 2e6, 1, 1, 1]]\n".into(),
            &["points", "2000000", "[0, 1e6]"],
        ),
        (
            format!("file = \"{bad_points}\"\n"),
            &["file", "bad_points.json", "opacity 1.5", "[0, 1]"],
        ),
        (
            format!("file = \"{bad_rgb}\"\n"),
            &["file", "bad_rgb.json", "-1", "[0, 1e6]"],
        ),
        (
            format!("file = \"{ok}\"\nopacity = 1.5\n"),
            &["opacity", "line 6", "[0, 1]"],
        ),
        (
            format!("file = \"{ok}\"\nwindow = -2\nlevel = 0\n"),
            &["window", "positive"],
        ),
    ];
    for (tf, want) in &cases {
        let text = format!("{head}{tf}");
        let e = match Scene::parse(&text, "tf.toml", &dir) {
            Ok(_) => panic!("accepted:\n{text}"),
            Err(e) => format!("{e:#}"),
        };
        for w in *want {
            assert!(e.contains(w), "{text}\n-> {e}\n(missing {w:?})");
        }
    }
    // Valid maps still load; a one-value map under a window sits at the level.
    let s = Scene::parse(
        &format!("{head}file = \"{ok}\"\nopacity = 1\n"),
        "tf.toml",
        &dir,
    )
    .unwrap();
    assert_eq!(s.tf.points.last().unwrap().opacity, 1.0);
    let s = Scene::parse(
        &format!("{head}file = \"{one}\"\nwindow = 2\nlevel = 5\n"),
        "tf.toml",
        &dir,
    )
    .unwrap();
    assert!(
        s.tf.points.iter().all(|p| p.value == 5.0),
        "{:?}",
        s.tf.points
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// `rtvg scene` prints the scene as resolved: a preset under window/level
/// becomes control points in data units (after slope/intercept), the orbit
/// camera an eye, the headlight a direction; `--write-volume` writes the
/// voxels as the scene read them (a headerless raw file with the scene's
/// dims, dtype and spacing) to a NRRD that reads back identical.
#[test]
fn scene_prints_what_rtvg_resolved() {
    let dir = std::env::temp_dir().join(format!("rtvg-scene-cmd-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let raw: Vec<u8> = (0..4 * 3 * 2).map(|i| (i * 10) as u8).collect();
    std::fs::write(dir.join("v.raw"), &raw).unwrap();
    let scene = dir.join("s.toml");
    std::fs::write(
        &scene,
        "[volume]\nfile = \"v.raw\"\ndims = [4, 3, 2]\ndtype = \"u8\"\nspacing = [1, 2, 3]\nintercept = -1000\n\
         [transfer_function]\npreset = \"grayscale\"\nwindow = 100\nlevel = -950\n[render]\nwidth = 8\nheight = 8\n",
    )
    .unwrap();
    let json = dir.join("s.json");
    let nrrd = dir.join("v.nrrd");
    let o = rtvg()
        .arg("scene")
        .arg(&scene)
        .arg("--json")
        .arg(&json)
        .arg("--write-volume")
        .arg(&nrrd)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(v["volume"]["dims"], serde_json::json!([4, 3, 2]));
    assert_eq!(v["volume"]["spacing"], serde_json::json!([1.0, 2.0, 3.0]));
    assert_eq!(v["volume"]["intercept"], -1000.0);
    // The window [-1000, -900] in data units, whatever the preset's own
    // coordinates are.
    let pts = v["transfer_function"]["points"].as_array().unwrap();
    let first = pts[0][0].as_f64().unwrap();
    let last = pts[pts.len() - 1][0].as_f64().unwrap();
    assert!(
        (first + 1000.0).abs() < 1e-9 && (last + 900.0).abs() < 1e-9,
        "{pts:?}"
    );
    let dir_len: f64 = v["light"]["direction"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c.as_f64().unwrap().powi(2))
        .sum();
    assert!((dir_len - 1.0).abs() < 1e-9);
    assert_eq!(v["render"]["opacity_unit_world"], 1.0);
    let back = rtvg::volume::Volume::open(&nrrd, None).unwrap();
    assert_eq!(back.dims, [4, 3, 2]);
    assert_eq!(back.spacing, [1.0, 2.0, 3.0]);
    assert_eq!(back.data.to_gpu_bytes()[..raw.len()], raw[..]);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// `info` gives what choosing a threshold needs: percentiles (exact for
/// integer data), the background peak, a log-scaled histogram; a sidecar's
/// ignored keys are a note; and output piped into a reader that stops
/// early ends the process quietly (it used to panic on EPIPE).
#[test]
fn info_percentiles_peak_and_closed_pipes() {
    let p = tmp("info-pct.nrrd");
    let mut data = vec![0u8; 1000];
    for (i, d) in data.iter_mut().enumerate() {
        if i % 10 == 0 {
            *d = 200;
        }
    }
    rtvg::volume::Volume::new(
        &p,
        [10, 10, 10],
        [1.0; 3],
        rtvg::volume::VoxelData::U8(data),
    )
    .unwrap()
    .write_nrrd(&p, false)
    .unwrap();
    let o = rtvg().arg("info").arg(&p).output().unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{out}");
    assert!(
        out.contains("percentiles 1% 0,") && out.contains("95% 200"),
        "{out}"
    );
    assert!(out.contains("peak      0 (90.0% of the voxels"), "{out}");
    let bins = out
        .lines()
        .filter(|l| l.starts_with("    ") && l.contains(" .. "))
        .count();
    assert_eq!(bins, 32, "{out}");
    // --plot: a PNG histogram, with a scene's TF opacity over it.
    let png = tmp("info-hist.png");
    let o = rtvg()
        .arg("info")
        .arg(&p)
        .arg("--plot")
        .arg(&png)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let a = image::open(&png).unwrap().to_rgb8();
    assert_eq!(a.dimensions(), (900, 340));
    let scene = tmp("info-hist.toml");
    std::fs::write(
        &scene,
        format!(
            "[volume]\nfile = {:?}\n[transfer_function]\npoints = [[0, 0, 0, 0, 0], [200, 1, 1, 1, 1]]\n",
            p.display().to_string()
        ),
    )
    .unwrap();
    let png2 = tmp("info-hist-tf.png");
    let o = rtvg()
        .arg("info")
        .arg(&scene)
        .arg("--plot")
        .arg(&png2)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // The TF curve adds pixels in its own colour (the second series').
    let count = |img: &image::RgbImage| img.pixels().filter(|q| q.0 == [70, 160, 230]).count();
    assert!(count(&image::open(&png2).unwrap().to_rgb8()) > count(&a) + 100);
    // A closed pipe: no panic message.
    let mut child = rtvg_process()
        .arg("info")
        .arg(&p)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let o = child.wait_with_output().unwrap();
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(!e.contains("panicked"), "{e}");
}

/// A volume file alone renders (`rtvg render VOLUME`), `rtvg scene VOLUME`
/// writes the scene it used as a scene file that renders the identical
/// image, and `--tf` / `--window` / `--level` replace or place the TF.
#[test]
fn render_a_volume_file_without_a_scene() {
    let dir = std::env::temp_dir().join(format!("rtvg-bare-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let vol = dir.join("torus.nrrd");
    torus_nrrd(&vol, [24, 24, 24], [1.0, 1.0, 1.5]);
    let png = dir.join("bare.png");
    render_ok(&png, &vol, Some("32x32"));
    let o = rtvg()
        .arg("scene")
        .arg(&vol)
        .args(["--size", "32x32"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let toml = dir.join("bare.toml");
    std::fs::write(&toml, &o.stdout).unwrap();
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        text.contains("[transfer_function]") && text.contains("spacing = [1.0, 1.0, 1.5]"),
        "{text}"
    );
    let png2 = dir.join("from-scene.png");
    render_ok(&png2, &toml, None);
    assert_same_png(&png, &png2);
    // --tf and --window/--level, read back through `rtvg scene --json`.
    let js = dir.join("tf.json");
    let o = rtvg()
        .arg("scene")
        .arg(&vol)
        .args(["--tf", "hot", "--window", "2", "--level", "-3", "--json"])
        .arg(&js)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&js).unwrap()).unwrap();
    let pts = v["transfer_function"]["points"].as_array().unwrap();
    assert_eq!(pts[0][0].as_f64().unwrap(), -4.0, "{pts:?}");
    assert_eq!(pts[pts.len() - 1][0].as_f64().unwrap(), -2.0, "{pts:?}");
    let o = rtvg()
        .arg("scene")
        .arg(&vol)
        .args(["--window", "2"])
        .output()
        .unwrap();
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("--level"));
    // A bad volume file alone: the reader's error naming the file, no line
    // of a scene the user never wrote.
    let bad = dir.join("bad.nii");
    std::fs::write(&bad, b"garbage").unwrap();
    let o = rtvg()
        .args(["render", "-o"])
        .arg(dir.join("x.png"))
        .arg(&bad)
        .output()
        .unwrap();
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && e.contains("bad.nii") && e.contains("NIfTI") && !e.contains("line"),
        "{e}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// `rtvg scene` writes back the tables it resolves beyond the volume, TF,
/// camera, light and render settings: clip planes, the crop box, the
/// scattering model and the light sources; the written scene renders the
/// identical image.
#[test]
fn scene_writes_back_clipping_and_volume_illumination() {
    let dir = std::env::temp_dir().join(format!("rtvg-scene-tables-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let scene = dir.join("lit.toml");
    std::fs::write(
        &scene,
        r#"[volume]
generate = { kind = "torus", major = 0.55, minor = 0.25 }
dims = [24, 24, 24]
[transfer_function]
points = [[-0.25, 1.0, 0.8, 0.6, 0.9], [0.0, 0.9, 0.6, 0.3, 0.0], [1.0, 0, 0, 0, 0]]
[render]
width = 32
height = 32
[[clip_plane]]
point = [0, 0, 1]
normal = [0.2, 0.1, 1]
[crop]
min = [-20, -20, -20]
max = [20, 8, 20]
[scattering]
phase = "two-term-hg"
g = 0.7
g2 = -0.2
weight = 0.9
emission = 0.1
shadows = "volume"
shadow_cell = 4
surface_range = [-0.3, -0.2]
[[light_source]]
position = [0, 40, 10]
intensity = [900, 800, 700]
[[light_source]]
direction = [0, 0, 1]
intensity = 2.0
"#,
    )
    .unwrap();
    let o = rtvg().arg("scene").arg(&scene).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8_lossy(&o.stdout).to_string();
    for key in [
        "[[clip_plane]]",
        "[crop]",
        "[scattering]",
        "phase = \"two-term-hg\"",
        "g2 = -0.2",
        "shadow_cell = 4",
        "surface_range",
        "[[light_source]]",
        "position = [0.0, 40.0, 10.0]",
    ] {
        assert!(text.contains(key), "{key} missing from\n{text}");
    }
    let written = dir.join("written.toml");
    std::fs::write(&written, &text).unwrap();
    let (a, b) = (dir.join("a.png"), dir.join("b.png"));
    render_ok(&a, &scene, None);
    render_ok(&b, &written, None);
    assert_same_png(&a, &b);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The automatic TF on every volume of the shared data (none of them was
/// used to tune it beyond the rule in `scene::tf::auto`): `rtvg render
/// VOLUME` with no scene shows something (2..98 % of the pixels differ
/// from the background) and not a solid block (luminance spread over the
/// covered pixels). Skipped loudly when the data is absent.
#[test]
fn auto_tf_shows_every_shared_volume() {
    let dir = common::shared_data_dir();
    let index = dir.join("index.json");
    let Ok(text) = std::fs::read_to_string(&index) else {
        common::skip("auto_tf_shows_every_shared_volume", &index, "");
        return;
    };
    let entries: Vec<serde_json::Value> = serde_json::from_str(&text).unwrap();
    let mut report = Vec::new();
    for e in &entries {
        let name = e["name"].as_str().unwrap();
        let vol = dir.join(format!("{name}.nrrd"));
        let png = tmp(&format!("auto-{name}.png"));
        let o = rtvg()
            .args(["render", "--size", "64x64", "-o"])
            .arg(&png)
            .arg(&vol)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(o.status.success(), "{name}: {err}");
        let note = err
            .lines()
            .find(|l| l.contains("automatic TF"))
            .unwrap_or("(no note)")
            .to_string();
        let img = image::open(&png).unwrap().to_rgba8();
        let lum: Vec<f64> = img
            .pixels()
            .map(|p| (0.2126 * p[0] as f64 + 0.7152 * p[1] as f64 + 0.0722 * p[2] as f64) / 255.0)
            .collect();
        let covered: Vec<f64> = lum.iter().cloned().filter(|&l| l > 10.0 / 255.0).collect();
        let coverage = covered.len() as f64 / lum.len() as f64;
        let mean = covered.iter().sum::<f64>() / covered.len().max(1) as f64;
        let spread = (covered.iter().map(|l| (l - mean).powi(2)).sum::<f64>()
            / covered.len().max(1) as f64)
            .sqrt();
        report.push(format!(
            "{name}: coverage {:.1}%, luminance spread {spread:.3}; {note}",
            100.0 * coverage
        ));
        assert!(
            (0.02..=0.98).contains(&coverage) && spread > 0.02,
            "{name}: coverage {coverage:.3}, spread {spread:.3} ({note})"
        );
    }
    eprintln!("{}", report.join("\n"));
}

/// Long work reports progress: with stderr not a terminal (as here), plain
/// lines at every tenth instead of a bar (`reference`; `convert`, `bench`,
/// `mem --path` and out-of-core convergence use the same `Bar`).
#[test]
fn progress_is_plain_lines_off_a_terminal() {
    let o = rtvg_process()
        .args(["reference", "--size", "20x20", "--ref-step", "0.5", "-o"])
        .arg(tmp("progress.png"))
        .output()
        .unwrap();
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{e}");
    assert!(
        e.contains("CPU reference rows: 50%") && e.contains("CPU reference rows: 100% (20/20)"),
        "{e}"
    );
    assert_eq!(e.matches("CPU reference rows: 100%").count(), 1, "{e}");
}

/// A DICOM folder on the command line: `rtvg info` prints the series'
/// orientation and rescale, `rtvg render` draws it with no scene (auto TF),
/// and `rtvg scene` writes a scene that reads it back to the same picture.
#[test]
fn dicom_folder_info_render_scene() {
    let dir = std::env::temp_dir().join(format!("rtvg-cli-dcm-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let series = dir.join("series");
    common::dicom::write_series(&series, "1.2.3.7", &[0, 1, 2, 3, 4, 5, 6, 7], |_| {
        (1.0, -1024.0)
    });
    let o = rtvg().arg("info").arg(&series).output().unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(out.contains("dims      5 x 4 x 8"), "{out}");
    assert!(out.contains("spacing   0.7 x 0.5 x 2.5"), "{out}");
    assert!(
        out.contains("orientation LPS (from the ImageOrientationPatient")
            && out.contains("i, j flipped"),
        "{out}"
    );
    assert!(out.contains("rescale   data = 1 * stored + -1024"), "{out}");
    let png = dir.join("d.png");
    // End to end: the binary reads the folder and renders it.
    let o = rtvg_process()
        .args(["render", "--size", "48x48", "-o"])
        .arg(&png)
        .arg(&series)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let toml = dir.join("d.toml");
    let o = rtvg().arg("scene").arg(&series).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8_lossy(&o.stdout).to_string();
    assert!(
        text.contains("orientation = \"anatomical\"") && !text.contains("dims ="),
        "{text}"
    );
    std::fs::write(&toml, &text).unwrap();
    let png2 = dir.join("d2.png");
    render_ok(&png2, &toml, Some("48x48"));
    assert_same_png(&png, &png2);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Command-line overrides are a patch on the scene file: the scene's own
/// checks validate them, and the error names the flag (with its value)
/// and the key it set, not the scene's line for that key.
#[test]
fn override_errors_name_the_flag_and_the_key() {
    let p = tmp("patched.toml");
    let text = "[volume]\ngenerate = { kind = \"sphere\" }\ndims = [8, 8, 8]\n\n[render]\nwidth = 16\nheight = 16\nstep = 0.5\n";
    for (args, flag, key) in [
        (&["--step", "0"][..], "--step 0", "[render] step"),
        (&["--size", "0x16"][..], "--size 0x16", "[render] width"),
        (
            &["--iso-value", "NaN"][..],
            "--iso-value nan",
            "[render] iso_value",
        ),
    ] {
        let (ok, e) = render_scene(&p, text, args);
        assert!(!ok, "{args:?} succeeded");
        assert!(
            e.contains(flag)
                && e.contains(key)
                && e.contains("patched.toml")
                && !e.contains("line "),
            "{args:?}: {e}"
        );
    }
    // A valid override renders, and the scene's own value still holds
    // where no flag set it.
    let (ok, e) = render_scene(&p, text, &["--step", "1"]);
    assert!(ok, "{e}");
}

#[test]
fn blend_hybrid_without_isosurfaces_is_an_error_naming_the_scene() {
    let p = tmp("no_surfaces.toml");
    let text = "[volume]\ngenerate = { kind = \"sphere\" }\ndims = [8, 8, 8]\n\n[render]\nwidth = 16\nheight = 16\n";
    let (ok, e) = render_scene(&p, text, &["--blend", "hybrid"]);
    assert!(!ok);
    assert!(
        e.contains("--blend hybrid")
            && e.contains("no_surfaces.toml")
            && e.contains("[[isosurface]]"),
        "{e}"
    );
    // With a table the same command renders.
    let text = format!("{text}\n[[isosurface]]\nvalue = 0.0\nopacity = 0.5\n");
    let (ok, e) = render_scene(&p, &text, &["--blend", "hybrid"]);
    assert!(ok, "{e}");
}

/// `rtvg render --aov`: a multi-channel EXR with the named channels, the
/// torus's curvature in it; the errors (not iso, not .exr) name the flag.
#[test]
fn render_aov_writes_named_channels() {
    let scene = tmp("aov-torus.toml");
    std::fs::write(
        &scene,
        "[volume]\ngenerate = { kind = \"torus\", major = 0.55, minor = 0.25 }\ndims = [64, 64, 64]\n\
         [transfer_function]\npreset = \"sdf-shell\"\n\
         [render]\nwidth = 48\nheight = 48\nblend = \"iso\"\niso_value = 0.0\n",
    )
    .unwrap();
    let exr = tmp("aov.exr");
    let o = rtvg()
        .arg("render")
        .arg(&scene)
        .arg("-o")
        .arg(tmp("aov.png"))
        .arg("--aov")
        .arg(&exr)
        .output()
        .unwrap();
    let (out, err) = (
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr),
    );
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains("deferred"),
        "the implied deferred shading is noted: {err}"
    );
    assert!(out.contains("hit pixels"), "{out}");
    assert!(
        err.contains("validation: 0 errors, 0 warnings, 0 performance warnings"),
        "{err}"
    );
    let img = exr::prelude::read_all_flat_layers_from_file(&exr).unwrap();
    let layer = &img.layer_data[0];
    let names: Vec<String> = layer
        .channel_data
        .list
        .iter()
        .map(|c| c.name.to_string())
        .collect();
    for n in [
        "hit.X", "hit.Y", "hit.Z", "hit.side", "Z", "N.X", "N.Y", "N.Z", "k1", "k2", "dir1.X",
        "dir1.Y", "dir1.Z", "dir2.X", "dir2.Y", "dir2.Z",
    ] {
        assert!(
            names.iter().any(|c| c == n),
            "channel {n} missing: {names:?}"
        );
    }
    let ch = |n: &str| {
        let c = layer
            .channel_data
            .list
            .iter()
            .find(|c| c.name.to_string() == n)
            .unwrap();
        match &c.sample_data {
            exr::prelude::FlatSamples::F32(v) => v.clone(),
            _ => panic!("{n} is not f32"),
        }
    };
    // k1 around the tube: 1/minor = 1/8 per voxel (0.25 of 32) at every
    // hit, within the filter's error at radius 8 (1 %:
    // tools/curvature_error.rs, torus r 8 0.48 % at most).
    let (side, k1) = (ch("hit.side"), ch("k1"));
    let hits: Vec<f32> = side
        .iter()
        .zip(&k1)
        .filter(|(s, _)| **s != 0.0)
        .map(|(_, k)| *k)
        .collect();
    assert!(hits.len() > 100, "{} hits", hits.len());
    assert!(
        hits.iter().all(|k| (k * 8.0 - 1.0).abs() < 0.01),
        "k1 off 1/8: {:?}",
        hits.iter()
            .fold((f32::MAX, f32::MIN), |a, k| (a.0.min(*k), a.1.max(*k)))
    );
    // Z is +inf exactly where there is no hit.
    assert!(ch("Z")
        .iter()
        .zip(&side)
        .all(|(z, s)| (*s == 0.0) == z.is_infinite()));
    // Errors: not the isosurface mode; not an EXR.
    let o = rtvg()
        .args(["render", "--blend", "dvr", "--aov"])
        .arg(&exr)
        .arg("-o")
        .arg(tmp("aov2.png"))
        .arg(&scene)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("--aov") && err.contains("iso"),
        "{err}"
    );
    let o = rtvg()
        .args(["render", "--aov"])
        .arg(tmp("aov.png2.png"))
        .arg("-o")
        .arg(tmp("aov3.png"))
        .arg(&scene)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("EXR"), "{err}");
}

/// `rtvg bench-cubic`: three constructions, the 64 taps exact to f32.
#[test]
fn bench_cubic_compares_three_constructions() {
    let scene = tmp("cubic.toml");
    std::fs::write(
        &scene,
        "[volume]\ngenerate = { kind = \"sphere\" }\ndims = [24, 24, 24]\n",
    )
    .unwrap();
    let o = rtvg()
        .args(["bench-cubic", "--frames", "1", "--points", "2048"])
        .arg(&scene)
        .output()
        .unwrap();
    let s = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for name in ["64 taps", "by hand", "sampler"] {
        assert!(s.contains(name), "{s}");
    }
    // The 64-tap row's Hessian error (6th column from the end): f32
    // rounding only (tests/cubic.rs derives the bound), far below 1e-3.
    let row = s.lines().find(|l| l.contains("64 taps")).unwrap();
    let cols: Vec<&str> = row.split_whitespace().collect();
    let hess: f64 = cols[cols.len() - 3].parse().unwrap();
    assert!(hess < 1e-3, "{row}");
    let o = rtvg()
        .args(["bench-cubic", "--points", "0"])
        .arg(&scene)
        .output()
        .unwrap();
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("--points"));
}

/// `rtvg convert MESH OUT.nrrd --sdf`: a closed mesh's distance field
/// (the unit cube: -0.5 .. at the centre, the box distance at the
/// corners), rendered by sphere tracing; an open mesh and a mesh without
/// --sdf are errors naming the file.
#[test]
fn convert_mesh_to_sdf_and_sphere_trace_it() {
    let obj = tmp("cube.obj");
    std::fs::write(
        &obj,
        "v -0.5 -0.5 -0.5\nv 0.5 -0.5 -0.5\nv -0.5 0.5 -0.5\nv 0.5 0.5 -0.5\n\
         v -0.5 -0.5 0.5\nv 0.5 -0.5 0.5\nv -0.5 0.5 0.5\nv 0.5 0.5 0.5\n\
         f 1 5 7 3\nf 2 4 8 6\nf 1 2 6 5\nf 3 7 8 4\nf 1 3 4 2\nf 5 6 8 7\n",
    )
    .unwrap();
    let nrrd = tmp("cube-sdf.nrrd");
    let o = rtvg()
        .arg("convert")
        .arg(&obj)
        .arg(&nrrd)
        .args(["--sdf", "--dims", "24", "--margin", "2"])
        .output()
        .unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        out.contains("[24, 24, 24]") && out.contains("12 triangles"),
        "{out}"
    );
    let v = rtvg::volume::Volume::open(&nrrd, None).unwrap();
    // 20 voxels over the cube (edge 1): voxel 0.05; the centre voxels are
    // 0.025 from the centre along each axis: inside by 0.475.
    assert!((v.range.0 + 0.475).abs() < 1e-6, "{:?}", v.range);
    // The corner voxel centre (0.575 from the centre on each axis) is
    // sqrt(3) * 0.075 from the cube's corner.
    let corner = 3f64.sqrt() * 0.075;
    assert!(
        (v.voxel(0, 0, 0) - corner).abs() < 1e-6,
        "{}",
        v.voxel(0, 0, 0)
    );
    let scene = tmp("cube-sdf.toml");
    std::fs::write(
        &scene,
        "[volume]\nfile = \"cube-sdf.nrrd\"\nsdf = true\n[transfer_function]\npreset = \"sdf-shell\"\n\
         [render]\nwidth = 32\nheight = 32\nblend = \"iso\"\niso_value = 0.0\n",
    )
    .unwrap();
    let (ok, err) = render_scene(&scene, &std::fs::read_to_string(&scene).unwrap(), &[]);
    assert!(ok, "{err}");
    // An open mesh (one face fewer): an error naming the file.
    let open = tmp("open.obj");
    std::fs::write(
        &open,
        "v -0.5 -0.5 -0.5\nv 0.5 -0.5 -0.5\nv -0.5 0.5 -0.5\nv 0.5 0.5 -0.5\n\
         v -0.5 -0.5 0.5\nv 0.5 -0.5 0.5\nv -0.5 0.5 0.5\nv 0.5 0.5 0.5\n\
         f 1 5 7 3\nf 2 4 8 6\nf 1 2 6 5\nf 3 7 8 4\nf 1 3 4 2\n",
    )
    .unwrap();
    let o = rtvg()
        .arg("convert")
        .arg(&open)
        .arg(tmp("open.nrrd"))
        .arg("--sdf")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("open.obj") && err.contains("not a closed surface"),
        "{err}"
    );
    let o = rtvg()
        .arg("convert")
        .arg(&obj)
        .arg(tmp("x.nrrd"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("--sdf"), "{err}");
}

/// `[style]` and its command-line options: a styled render works (and
/// switches the iso scene to the deferred pipeline); typos, bad values
/// and styles outside the deferred isosurface are errors naming the key
/// and line or the option.
#[test]
fn style_table_and_options_are_checked() {
    let scene = |style: &str, render: &str| {
        format!(
            "[volume]\ngenerate = {{ kind = \"torus\" }}\ndims = [24, 24, 24]\n[render]\nwidth = 32\nheight = 32\nblend = \"iso\"\niso_value = 0.0\n{render}\n[style]\n{style}\n"
        )
    };
    let p = tmp("style.toml");
    image::RgbImage::new(16, 8).save(tmp("wide.png")).unwrap();
    let (ok, e) = render_scene(
        &p,
        &scene(
            "curvature_map = \"mean\"\ntone = true\ncontours = \"kindlmann\"\nsphere_map = \"toon\"",
            "",
        ),
        &[],
    );
    assert!(ok, "{e}");
    let (ok, e) = render_scene(
        &p,
        &scene("curvature_map = \"mean\"", ""),
        &["--contours", "plain", "--tone", "true"],
    );
    assert!(ok, "{e}");
    let (ok, e) = render_scene(
        &p,
        &scene(
            "curvature_tf_regions = [{ k1 = [0.05, 1], k2 = [-1, 1], color = [0.1, 0.1, 0.1] }, { k1 = [-1, 1], k2 = [-1, -0.05], color = [1, 1, 1], opacity = 0.5 }]",
            "",
        ),
        &["--tone", "true"],
    );
    assert!(ok, "{e}");
    for (style, render, args, expect) in [
        ("curvature_mapp = \"mean\"", "", &[][..], "curvature_mapp"),
        ("curvature_map = \"meen\"", "", &[][..], "meen"),
        (
            "curvature_map = \"mean\"\ncurvature_range = [1, -1]",
            "",
            &[][..],
            "line 12: [style] curvature_range",
        ),
        (
            "curvature_map = \"mean\"\ncurvature_colormap = \"viridis\"",
            "",
            &[][..],
            "curvature_colormap: 'viridis' is no colour map",
        ),
        (
            "contours = \"kindlman\"",
            "",
            &[][..],
            "[style] contours: 'kindlman'",
        ),
        (
            "curvature_tf = \"ridgez\"",
            "",
            &[][..],
            "'ridgez' is no curvature TF",
        ),
        (
            "curvature_tf = \"missing.png\"",
            "",
            &[][..],
            "missing.png: cannot be read as an image",
        ),
        (
            "curvature_tf_range = 0.1",
            "",
            &[][..],
            "curvature_tf_range: needs curvature_tf",
        ),
        (
            "curvature_tf_regions = [{ k1 = [0.2, 0.1], k2 = [-1, 1], color = [1, 0, 0] }]",
            "",
            &[][..],
            "curvature_tf_regions: region 1: k1 [0.2, 0.1] must be finite with min <= max",
        ),
        (
            "curvature_tf_regions = [{ k1 = [0.1, 0.2], k2 = [-1, 1], colour = [1, 0, 0] }]",
            "",
            &[][..],
            "colour",
        ),
        (
            "curvature_tf = \"ridges\"\ncurvature_tf_regions = []",
            "",
            &[][..],
            "not both",
        ),
        (
            "sphere_map = \"chrome\"",
            "",
            &[][..],
            "'chrome' is no sphere map",
        ),
        (
            "sphere_map = \"wide.png\"",
            "",
            &[][..],
            "a lit sphere map is square",
        ),
        (
            "contours = \"plain\"\ncontour_threshold = 2",
            "",
            &[][..],
            "contour_threshold",
        ),
        (
            "tone = true",
            "iso_shading = \"march\"",
            &[][..],
            "[style] needs iso_shading = \"deferred\"",
        ),
        (
            "tone = true",
            "",
            &["--blend", "dvr"][..],
            "[style] needs blend = \"iso\"",
        ),
        (
            "",
            "",
            &["--curvature-map", "mena"][..],
            "--curvature-map 'mena'",
        ),
        // Style flags patch [style] keys: the scene's check names both.
        (
            "curvature_map = \"mean\"",
            "",
            &["--curvature-range=1,-1"][..],
            "--curvature-range 1,-1 (sets [style] curvature_range",
        ),
        (
            "",
            "",
            &["--sphere-map", "missing.png"][..],
            "--sphere-map missing.png: the file cannot be read",
        ),
    ] {
        let (ok, e) = render_scene(&p, &scene(style, render), args);
        assert!(!ok, "{style} {args:?}: succeeded");
        assert!(e.contains(expect), "{style} {args:?}: {e}");
        assert!(!e.contains("panicked"), "{e}");
    }
    // DVR and hybrid styles: style TFs, sphere maps, style contours.
    let dvr = |style: &str| {
        format!(
            "[volume]\ngenerate = {{ kind = \"torus\" }}\ndims = [24, 24, 24]\n[render]\nwidth = 32\nheight = 32\nblend = \"dvr\"\n[style]\n{style}\n"
        )
    };
    let two = "style_tf = [{ value = -0.5, style = \"clay\" }, { value = 0.5, style = \"metal\" }]";
    let (ok, e) = render_scene(&p, &dvr(&format!("{two}\nstyle_contours = true")), &[]);
    assert!(ok, "{e}");
    let (ok, e) = render_scene(
        &p,
        &dvr(""),
        &[
            "--style-tf",
            "-0.2:toon,0.3:clay",
            "--style-contours",
            "true",
            "--style-gradient",
            "0.01",
        ],
    );
    assert!(ok, "{e}");
    for (style, args, expect) in [
        (
            "style_tf = [{ value = 0.5, style = \"clay\" }, { value = -0.5, style = \"metal\" }]",
            &[][..],
            "[style] style_tf: node values must increase",
        ),
        (
            "style_tf = [{ value = 0.5, style = \"chrom\" }]",
            &[][..],
            "node 1: 'chrom' is no sphere map",
        ),
        (
            "style_tf = [{ value = 0.5, styel = \"clay\" }]",
            &[][..],
            "styel",
        ),
        (
            "style_contours = true",
            &[][..],
            "style_contours: needs style_tf or sphere_map",
        ),
        (
            "sphere_map = \"clay\"\nstyle_gradient = -1",
            &[][..],
            "style_gradient: -1 must be finite and > 0",
        ),
        (
            "",
            &["--style-tf", "0.5"][..],
            "--style-tf '0.5': expected VALUE:STYLE",
        ),
        ("sphere_map = \"clay\"", &["--blend", "mip"][..], "style"),
        // The flag patches [render] blend before the scene is built, so
        // the scene's own check names the style key it contradicts.
        (
            two,
            &["--blend", "iso"][..],
            "[style] style_tf: needs blend = \"dvr\" or \"hybrid\"",
        ),
    ] {
        let (ok, e) = render_scene(&p, &dvr(style), args);
        assert!(!ok, "{style} {args:?}: succeeded");
        assert!(e.contains(expect), "{style} {args:?}: {e}");
        assert!(!e.contains("panicked"), "{e}");
    }
    let (ok, e) = render_scene(&p, &scene(two, ""), &[]);
    assert!(
        !ok && e.contains("[style] style_tf: needs blend = \"dvr\" or \"hybrid\""),
        "{e}"
    );
}

/// `[scattering]` and `[[light_source]]`: a lit scene renders (and `rtvg
/// render` reports its shadow volume); typos and bad values name the key
/// or the table and its line; combinations the model does not cover yet
/// are errors that say why.
#[test]
fn scattering_tables_are_checked() {
    let scene = |scatter: &str, lights: &str, render: &str| {
        format!(
            "[volume]\ngenerate = {{ kind = \"marschner-lobb\" }}\ndims = [24, 24, 24]\n[render]\nwidth = 32\nheight = 32\n{render}\n[scattering]\n{scatter}\n{lights}"
        )
    };
    let light = "[[light_source]]\ndirection = [1, 0, 1]\nintensity = [3, 3, 3]\n";
    let two_lights = light.repeat(2);
    let p = tmp("scatter.toml");
    std::fs::write(&p, scene("phase = \"hg\"\ng = 0.5", light, "")).unwrap();
    let o = rtvg()
        .arg("render")
        .arg("-o")
        .arg(tmp("scatter.png"))
        .arg(&p)
        .output()
        .unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(out.contains("shadow volume:"), "{out}");
    // The method from the command line.
    let (ok, e) = render_scene(&p, &scene("", light, ""), &["--shadows", "half-angle"]);
    assert!(ok, "{e}");
    // Deep shadow maps: `rtvg render` reports the map (and its budget's
    // refusals), an isosurface takes them; their flags need them.
    std::fs::write(
        &p,
        scene("shadows = \"deep\"\ndsm_resolution = 32", light, ""),
    )
    .unwrap();
    let o = rtvg()
        .args([
            "render",
            "--dsm-budget",
            "0.0625",
            "--dsm-epsilon",
            "0.0001",
            "-o",
        ])
        .arg(tmp("scatter-deep.png"))
        .arg(&p)
        .output()
        .unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        out.contains("deep shadow map: 1 face(s) of 32^2 texels"),
        "{out}"
    );
    assert!(
        out.contains("deep shadow map's light rays: from the active bricks' faces"),
        "{out}"
    );
    assert!(
        out.contains("(raised from 0.0001: the budget refused"),
        "{out}"
    );
    for render in [
        "blend = \"iso\"\niso_value = 0.5",
        "blend = \"iso\"\niso_value = 0.5\niso_shading = \"deferred\"",
        "blend = \"hybrid\"\n[[isosurface]]\nvalue = 0.5\nopacity = 0.4\n",
    ] {
        let (ok, e) = render_scene(&p, &scene("shadows = \"deep\"", light, render), &[]);
        assert!(ok, "{render}: {e}");
    }
    // The flag sets the scene's key, whose check says which method takes it.
    let (ok, e) = render_scene(&p, &scene("", light, ""), &["--dsm-budget", "16"]);
    assert!(
        !ok && e.contains("--dsm-budget 16 (sets [scattering] dsm_budget_mib")
            && e.contains("only shadows = \"deep\" takes it"),
        "{e}"
    );
    // The bench's sweeps are checked before any work.
    std::fs::write(&p, scene("shadows = \"deep\"", light, "")).unwrap();
    let o = rtvg()
        .args(["bench", "--dsm-tiles", "16,12", "--steps", "1"])
        .arg(&p)
        .output()
        .unwrap();
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && e.contains("--dsm-tiles 12"), "{e}");
    // Meshes cast shadows into the lit volume, by both methods: the
    // shadow volume holds their visibility, `rtvg render` lists them.
    let mesh = "[[mesh]]\nshape = \"cube\"\ntranslate = [0, 0, 14]\nscale = [10, 10, 1]\n";
    for method in ["volume", "half-angle", "deep"] {
        std::fs::write(&p, scene("", &format!("{light}{mesh}"), "")).unwrap();
        let o = rtvg()
            .arg("render")
            .arg("--shadows")
            .arg(method)
            .arg("-o")
            .arg(tmp("scatter-mesh.png"))
            .arg(&p)
            .output()
            .unwrap();
        let out = String::from_utf8_lossy(&o.stdout);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        assert!(out.contains("mesh occluders: 12 triangles"), "{out}");
        match method {
            "volume" => assert!(out.contains("x (optical depth, mesh visibility)"), "{out}"),
            "half-angle" => assert!(out.contains("the meshes' first hits"), "{out}"),
            _ => assert!(out.contains("deep shadow map: 1 face(s)"), "{out}"),
        }
    }
    let (ok, e) = render_scene(&p, &scene("", light, ""), &["--shadows", "maps"]);
    assert!(
        !ok && e.contains("--shadows maps (sets [scattering] shadows")
            && e.contains("unknown shadow method \"maps\" (none, volume, half-angle, deep)"),
        "{e}"
    );
    let no_light = "[volume]\ngenerate = { kind = \"marschner-lobb\" }\ndims = [24, 24, 24]\n";
    let (ok, e) = render_scene(&p, no_light, &["--shadows", "none"]);
    assert!(!ok && e.contains("has no [scattering] table"), "{e}");
    for (scatter, lights, render, expect) in [
        ("phse = \"hg\"", light, "", "phse"),
        (
            "phase = \"hgg\"",
            light,
            "",
            "line 9: [scattering] phase: unknown phase function \"hgg\"",
        ),
        (
            "phase = \"hg\"\ng = 1.5",
            light,
            "",
            "line 10: [scattering] g: g = 1.5 must lie in",
        ),
        (
            "g2 = 0.3",
            light,
            "",
            "[scattering] g2: only phase = \"two-term-hg\"",
        ),
        ("albedo = [1.2, 0, 0]", light, "", "[scattering] albedo"),
        ("emission = -1", light, "", "[scattering] emission"),
        (
            "shadows = \"maps\"",
            light,
            "",
            "unknown shadow method \"maps\"",
        ),
        ("shadow_cell = 3", light, "", "[scattering] shadow_cell"),
        (
            "shadows = \"none\"\nshadow_step = 1",
            light,
            "",
            "only shadows = \"volume\"",
        ),
        (
            "",
            "[[light_source]]\nintensity = 2\n",
            "",
            "line 10: [[light_source]] #1: give exactly one of direction",
        ),
        (
            "",
            "[[light_source]]\ndirection = [0, 0, 0]\n",
            "",
            "[[light_source]] #1: direction must be a finite non-zero vector",
        ),
        (
            "",
            "[[light_source]]\nposition = [0, 0, 0]\nintensity = [1, -1, 1]\n",
            "",
            "[[light_source]] #1: intensity",
        ),
        ("", "[[light_source]]\npositon = [0, 0, 0]\n", "", "positon"),
        (
            "",
            light,
            "blend = \"mip\"",
            "[render] blend: [scattering] lights DVR samples",
        ),
        (
            "",
            light,
            "preintegrated = true",
            "[render] preintegrated: pre-integrated tables hold TF colours",
        ),
        (
            "shadows = \"half-angle\"",
            "[[light_source]]\nposition = [0, 0, 40]\n",
            "",
            "[scattering] shadows: half-angle slicing takes exactly one light, a directional one",
        ),
        (
            "shadows = \"half-angle\"",
            two_lights.as_str(),
            "",
            "half-angle slicing takes exactly one light",
        ),
        (
            "light_texel = 2",
            light,
            "",
            "[scattering] light_texel: only shadows = \"half-angle\"",
        ),
        (
            "shadows = \"half-angle\"\nlight_texel = 0",
            light,
            "",
            "[scattering] light_texel: light_texel = 0 must lie in",
        ),
        (
            "multiple_scattering = true",
            light,
            "",
            "[scattering] multiple_scattering: multiple_scattering needs shadows = \"half-angle\"",
        ),
        (
            "indirect_cone = 10",
            light,
            "",
            "[scattering] indirect_cone: only multiple_scattering = true",
        ),
        (
            "shadows = \"half-angle\"\nmultiple_scattering = true\nindirect_cone = 80",
            light,
            "",
            "[scattering] indirect_cone: indirect_cone = 80",
        ),
        (
            "surface_range = [1, 0]",
            light,
            "",
            "[scattering] surface_range",
        ),
        (
            "shadows = \"deep\"\ndsm_epsilon = 0.9",
            light,
            "",
            "[scattering] dsm_epsilon: dsm_epsilon = 0.9 must lie in",
        ),
        (
            "shadows = \"deep\"\ndsm_tile = 12",
            light,
            "",
            "[scattering] dsm_tile: dsm_tile = 12 must be 8, 16 or 32",
        ),
        (
            "shadows = \"deep\"\ndsm_resolution = 100",
            light,
            "",
            "[scattering] dsm_resolution: dsm_resolution = 100 must lie in 16..=8192 and be a multiple of dsm_tile (16)",
        ),
        (
            "shadows = \"deep\"\ndsm_budget_mib = 0",
            light,
            "",
            "[scattering] dsm_budget_mib: 0 must lie in",
        ),
        (
            "shadows = \"volume\"\ndsm_epsilon = 0.01",
            light,
            "",
            "[scattering] dsm_epsilon: only shadows = \"deep\"",
        ),
        (
            "shadows = \"deep\"\nmultiple_scattering = true",
            "[[light_source]]\nposition = [0, 0, 200]\nintensity = 2\n",
            "",
            "[scattering] multiple_scattering: multiple_scattering with deep shadow maps carries the directional lights' indirect light (a grid along each one's travel), and light #1 is a point light",
        ),
        (
            "shadows = \"volume\"",
            light,
            "blend = \"iso\"",
            "[render] blend: [scattering] lights DVR samples (blend = \"dvr\"), or isosurfaces through deep shadow maps",
        ),
        (
            "shadows = \"half-angle\"",
            light,
            "blend = \"hybrid\"\n[[isosurface]]\nvalue = 0.5\n",
            "[render] blend: [scattering] lights DVR samples (blend = \"dvr\"), or isosurfaces through deep shadow maps (blend = \"iso\" or \"hybrid\"",
        ),
    ] {
        let (ok, e) = render_scene(&p, &scene(scatter, lights, render), &[]);
        assert!(!ok, "{scatter} / {lights} / {render} rendered");
        assert!(e.contains(expect), "{scatter} / {lights} / {render}: {e}");
        assert!(e.contains("scatter.toml"), "{e}");
    }
    let lights5 = light.repeat(5);
    let (ok, e) = render_scene(&p, &scene("", &lights5, ""), &[]);
    assert!(!ok && e.contains("at most 4 light sources"), "{e}");
}
