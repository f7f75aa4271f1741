//! Shared helpers for the GPU tests: a validated context, a frame helper,
//! image statistics and the teardown check (validation clean, no leaks).
#![allow(dead_code)]

pub mod dicom;

use rtvg::gpu::{Gpu, GpuOptions};
use rtvg::model::{Camera, Frame, Light, RenderSettings, ValueMap};
use rtvg::reference::{self, ReferenceImage, ReferenceOptions};
use rtvg::render::{FrameOutput, Renderer};
use rtvg::tf::{ControlPoint, TransferFunction};
use rtvg::volume::Volume;

/// Contexts no test is using: a test takes one (`gpu`) and gives it back
/// when it checks out clean (`finish`), so the pipelines a test made serve
/// the next one. Each context serves one test at a time: its validation
/// report and live allocations are that test's alone.
static IDLE: std::sync::Mutex<Vec<Gpu>> = std::sync::Mutex::new(Vec::new());

/// A GPU context with the Khronos validation layer (and synchronization
/// validation) on, fresh or reused from a test that finished clean, with an
/// empty validation report and no live allocation. Tests fail if the layer
/// is missing: tools/test.sh installs it.
pub fn gpu() -> Gpu {
    if let Some(g) = IDLE.lock().unwrap_or_else(|e| e.into_inner()).pop() {
        return g;
    }
    let device = std::env::var("RTVG_DEVICE").ok().filter(|s| !s.is_empty());
    let g = match Gpu::new(&GpuOptions {
        validate: true,
        device,
        // The driver's pipeline cache of the tests lives under target/.
        pipeline_cache: Some(
            std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("pipeline-cache"),
        ),
    }) {
        Ok(g) => g,
        Err(e) => panic!("cannot create a validated Vulkan context: {e} (run tools/setup.sh)"),
    };
    static TEARDOWN: std::sync::Once = std::sync::Once::new();
    TEARDOWN.call_once(|| unsafe {
        libc::atexit(teardown);
    });
    g
}

/// At exit: the idle contexts go (device, allocator, instance), and any
/// validation message their teardown raises (an object left undestroyed)
/// fails the run.
extern "C" fn teardown() {
    let before = rtvg::gpu::process_validation_messages();
    let idle: Vec<Gpu> = std::mem::take(&mut *IDLE.lock().unwrap_or_else(|e| e.into_inner()));
    let n = idle.len();
    drop(idle);
    let raised = rtvg::gpu::process_validation_messages() - before;
    if raised > 0 {
        eprintln!(
            "tests: tearing down {n} shared GPU context(s) raised {raised} validation message(s)"
        );
        unsafe { libc::_exit(1) };
    }
    eprintln!("tests: {n} shared GPU context(s) torn down clean");
}

/// Asserts zero validation messages since `gpu()` and no live allocations,
/// then hands the context to the next test.
pub fn finish(gpu: Gpu) {
    let leaks = gpu.live_allocations();
    assert!(leaks.is_empty(), "leaked GPU allocations: {leaks:?}");
    let rep = gpu.validation_report();
    assert!(rep.enabled, "validation was not enabled");
    assert!(rep.is_clean(), "validation messages: {:#?}", rep.messages);
    gpu.save_pipeline_cache();
    gpu.reset_validation_report();
    IDLE.lock().unwrap_or_else(|e| e.into_inner()).push(gpu);
}

pub struct Case<'a> {
    pub volume: &'a Volume,
    pub tf: &'a TransferFunction,
    pub value_map: ValueMap,
    pub camera: Camera,
    pub light: Light,
    pub settings: RenderSettings,
    pub geometry: Option<&'a rtvg::geometry::Geometry>,
}

impl<'a> Case<'a> {
    pub fn new(
        volume: &'a Volume,
        tf: &'a TransferFunction,
        camera: Camera,
        settings: RenderSettings,
    ) -> Self {
        Case {
            volume,
            tf,
            value_map: ValueMap::default(),
            camera,
            light: Light::default(),
            settings,
            geometry: None,
        }
    }

    pub fn render(&self, r: &mut Renderer) -> FrameOutput {
        self.try_render(r).expect("render")
    }

    /// Frames until the out-of-core working set (and a curvature flow)
    /// converged, at most `max` (`Renderer::render_converged`); `each`
    /// sees every frame.
    pub fn render_converged(
        &self,
        r: &mut Renderer,
        max: usize,
        each: impl FnMut(usize, &FrameOutput),
    ) -> rtvg::render::Converged {
        r.render_converged(&self.frame(), max, each)
            .expect("render")
    }

    /// The frame, or the renderer's error.
    pub fn try_render(&self, r: &mut Renderer) -> rtvg::gpu::GpuResult<FrameOutput> {
        r.render(&self.frame())
    }

    /// This case's frame.
    pub fn frame(&self) -> Frame<'_> {
        Frame {
            volume: self.volume,
            tf: self.tf,
            value_map: self.value_map,
            camera: &self.camera,
            light: &self.light,
            settings: &self.settings,
            split_passes: false,
            geometry: self.geometry,
            readback_hdr: true,
            readback_aov: false,
        }
    }

    /// The CPU reference of this case, from the cache under `target/`
    /// when the same inputs were rendered before (`reference_cache`).
    pub fn reference(&self, opts: &ReferenceOptions) -> ReferenceImage {
        let render = || {
            reference::render(
                self.volume,
                self.tf,
                self.value_map,
                &self.camera,
                &self.light,
                &self.settings,
                self.geometry,
                opts,
                &|_| {},
            )
            .expect("reference")
        };
        let Some(key) = self.reference_key(opts) else {
            return render();
        };
        let mode = reference_cache_mode();
        if let Some(img) = reference_cache::load(key) {
            if mode == CacheMode::Verify {
                let fresh = render();
                assert!(
                    reference_cache::same(&img, &fresh),
                    "the cached reference {key:032x} differs from a fresh one"
                );
            }
            return img;
        }
        let img = render();
        reference_cache::store(key, &img);
        img
    }

    /// The hash of everything the reference reads: the library's source
    /// (any change to rtvg renders every reference again), the volume's
    /// description and voxels, the TF, value map, camera, light, settings,
    /// geometry and options. `None` when the cache is off or the voxels
    /// are not in memory (a brick cache on disk).
    fn reference_key(&self, opts: &ReferenceOptions) -> Option<u128> {
        if reference_cache_mode() == CacheMode::Off || self.volume.cache.is_some() {
            return None;
        }
        let v = self.volume;
        let mut h = reference_cache::Fnv128::new();
        h.write(&reference_cache::source_hash().to_le_bytes());
        h.write(
            format!(
                "{:?}|{:?}|{:?}|{:?}|{:?}|{:?}",
                v.dims, v.spacing, v.range, v.analytic, v.value_map, v.orientation
            )
            .as_bytes(),
        );
        match &v.data {
            rtvg::volume::VoxelData::U8(d) => h.write(d),
            rtvg::volume::VoxelData::U16(d) => h.write(bytemuck::cast_slice(d)),
            rtvg::volume::VoxelData::I16(d) => h.write(bytemuck::cast_slice(d)),
            rtvg::volume::VoxelData::F32(d) => h.write(bytemuck::cast_slice(d)),
        }
        h.write(
            format!(
                "|{:?}|{:?}|{:?}|{:?}|{:?}|{:?}|{:?}",
                v.data.dtype(),
                self.tf,
                self.value_map,
                self.camera,
                self.light,
                self.settings,
                opts
            )
            .as_bytes(),
        );
        h.write(format!("|{:?}", self.geometry).as_bytes());
        Some(h.finish())
    }
}

#[derive(Clone, Copy, PartialEq, Eq)]
enum CacheMode {
    On,
    Off,
    Verify,
}

/// `RTVG_REFERENCE_CACHE`: unset or `on` (use and fill the cache), `off`
/// (render every reference), `verify` (render every cached reference
/// again and fail if it differs from the cache by a bit).
fn reference_cache_mode() -> CacheMode {
    match std::env::var("RTVG_REFERENCE_CACHE").as_deref() {
        Ok("off") | Ok("0") => CacheMode::Off,
        Ok("verify") => CacheMode::Verify,
        _ => CacheMode::On,
    }
}

/// CPU reference images by input hash, under `target/` (the test
/// harness's `CARGO_TARGET_TMPDIR`): a reference costs seconds of f64 ray
/// marching, and most tests' inputs do not change between runs.
mod reference_cache {
    use rtvg::reference::ReferenceImage;
    use std::path::PathBuf;

    const MAGIC: &[u8; 8] = b"RTVGREF1";

    /// FNV-1a, 128 bits.
    pub struct Fnv128(u128);

    impl Fnv128 {
        pub fn new() -> Self {
            Fnv128(0x6c62272e07bb014262b821756295c58d)
        }
        pub fn write(&mut self, bytes: &[u8]) {
            for &b in bytes {
                self.0 ^= b as u128;
                self.0 = self.0.wrapping_mul(0x0000000001000000000000000000013B);
            }
        }
        pub fn finish(&self) -> u128 {
            self.0
        }
    }

    /// Every file under the crate's `src/` (paths and contents, in path
    /// order), hashed once per process.
    pub fn source_hash() -> u128 {
        static HASH: std::sync::OnceLock<u128> = std::sync::OnceLock::new();
        *HASH.get_or_init(|| {
            fn walk(dir: &std::path::Path, out: &mut Vec<PathBuf>) {
                let Ok(rd) = std::fs::read_dir(dir) else {
                    return;
                };
                for e in rd.flatten() {
                    let p = e.path();
                    if p.is_dir() {
                        walk(&p, out);
                    } else {
                        out.push(p);
                    }
                }
            }
            let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
            let mut files = Vec::new();
            walk(&root.join("src"), &mut files);
            files.sort();
            let mut h = Fnv128::new();
            for f in files {
                h.write(
                    f.strip_prefix(root)
                        .unwrap_or(&f)
                        .to_string_lossy()
                        .as_bytes(),
                );
                h.write(&std::fs::read(&f).unwrap_or_default());
            }
            h.finish()
        })
    }

    fn path(key: u128) -> PathBuf {
        PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
            .join("reference-cache")
            .join(format!("{key:032x}.bin"))
    }

    fn encode(img: &ReferenceImage) -> Vec<u8> {
        let mut b = MAGIC.to_vec();
        for v in [img.width, img.height, img.stride] {
            b.extend(v.to_le_bytes());
        }
        b.extend((img.pixels.len() as u64).to_le_bytes());
        for p in &img.pixels {
            for c in p {
                b.extend(c.to_le_bytes());
            }
        }
        b.extend((img.iso_hits.len() as u64).to_le_bytes());
        for h in &img.iso_hits {
            match h {
                None => b.push(0),
                Some((p, lower)) => {
                    b.push(1 + *lower as u8);
                    for c in p.to_array() {
                        b.extend(c.to_le_bytes());
                    }
                }
            }
        }
        let mut sum = Fnv128::new();
        sum.write(&b);
        b.extend(sum.finish().to_le_bytes());
        b
    }

    fn decode(b: &[u8]) -> Option<ReferenceImage> {
        let body = b.get(..b.len().checked_sub(16)?)?;
        let mut sum = Fnv128::new();
        sum.write(body);
        if sum.finish().to_le_bytes() != b[body.len()..] || !body.starts_with(MAGIC) {
            return None;
        }
        let mut at = MAGIC.len();
        let mut take = |n: usize| -> Option<&[u8]> {
            let s = body.get(at..at + n)?;
            at += n;
            Some(s)
        };
        let u32_ = |s: &[u8]| u32::from_le_bytes(s.try_into().unwrap());
        let u64_ = |s: &[u8]| u64::from_le_bytes(s.try_into().unwrap());
        let f64_ = |s: &[u8]| f64::from_le_bytes(s.try_into().unwrap());
        let width = u32_(take(4)?);
        let height = u32_(take(4)?);
        let stride = u32_(take(4)?);
        let n = u64_(take(8)?) as usize;
        let mut pixels = Vec::with_capacity(n.min(body.len() / 32));
        for _ in 0..n {
            let s = take(32)?;
            pixels.push([0, 1, 2, 3].map(|c| f64_(&s[8 * c..8 * c + 8])));
        }
        let m = u64_(take(8)?) as usize;
        let mut iso_hits = Vec::with_capacity(m.min(body.len()));
        for _ in 0..m {
            let tag = take(1)?[0];
            iso_hits.push(match tag {
                0 => None,
                1 | 2 => {
                    let s = take(24)?;
                    let p = glam::DVec3::new(f64_(&s[0..8]), f64_(&s[8..16]), f64_(&s[16..24]));
                    Some((p, tag == 2))
                }
                _ => return None,
            });
        }
        Some(ReferenceImage {
            width,
            height,
            stride,
            pixels,
            iso_hits,
        })
    }

    /// The cached image, if a whole, undamaged one is there.
    pub fn load(key: u128) -> Option<ReferenceImage> {
        decode(&std::fs::read(path(key)).ok()?)
    }

    /// Stores the image (under a temporary name, then renamed: a test
    /// stopped midway leaves no half entry). A cache that cannot be
    /// written only costs time.
    pub fn store(key: u128, img: &ReferenceImage) {
        let p = path(key);
        let Some(dir) = p.parent() else { return };
        let _ = std::fs::create_dir_all(dir);
        let tmp = p.with_extension(format!(
            "tmp{}-{:?}",
            std::process::id(),
            std::thread::current().id()
        ));
        if std::fs::write(&tmp, encode(img)).is_ok() {
            let _ = std::fs::rename(&tmp, &p);
        }
        let _ = std::fs::remove_file(&tmp);
    }

    /// Bit-identical images (NaN compared by its bits).
    pub fn same(a: &ReferenceImage, b: &ReferenceImage) -> bool {
        encode(a) == encode(b)
    }
}

/// The reference sampling exactly the GPU's positions (parity tests).
pub fn discrete(step: f64) -> ReferenceOptions {
    ReferenceOptions {
        discrete: Some(step),
        threads: 2,
        ..Default::default()
    }
}

/// A camera orbiting the volume's centre at a distance that fits it in a
/// 30-degree view with a 10 % margin.
pub fn orbit(v: &Volume, az: f64, el: f64) -> Camera {
    let r = 0.5 * v.extent().length();
    Camera::orbit(
        glam::DVec3::ZERO,
        az,
        el,
        1.1 * r / (15f64.to_radians()).sin(),
        30.0,
    )
}

/// A renderer with bricks of `brick` voxels (small bricks exercise seams,
/// skipping and several slots on small volumes).
pub fn bricked(gpu: &Gpu, v: &Volume, brick: usize) -> Renderer {
    Renderer::with_options(
        gpu,
        v,
        &rtvg::render::RendererOptions {
            brick_size: Some(brick),
            ..Default::default()
        },
    )
    .unwrap()
}

/// Test settings: small image, no jitter, no early termination.
pub fn settings(w: u32, h: u32, step: f64) -> RenderSettings {
    RenderSettings {
        width: w,
        height: h,
        step,
        shading: false,
        jitter: false,
        early_termination: 1.0,
        ..Default::default()
    }
}

/// Per-channel absolute differences between a GPU frame and a reference.
pub fn diffs(gpu: &FrameOutput, r: &ReferenceImage) -> Vec<f64> {
    let mut d = Vec::new();
    for row in 0..r.rows() {
        for col in 0..r.cols() {
            let (x, y) = (col * r.stride, row * r.stride);
            let g = gpu.hdr[(y * gpu.width + x) as usize];
            let rf = r.pixels[(row * r.cols() + col) as usize];
            for c in 0..4 {
                d.push((g[c] as f64 - rf[c]).abs());
            }
        }
    }
    d
}

pub struct Stats {
    pub rmse: f64,
    pub p99: f64,
    pub max: f64,
}

pub fn stats(mut d: Vec<f64>) -> Stats {
    let rmse = (d.iter().map(|x| x * x).sum::<f64>() / d.len() as f64).sqrt();
    d.sort_by(|a, b| a.partial_cmp(b).unwrap());
    let p99 = d[((d.len() as f64 * 0.99) as usize).min(d.len() - 1)];
    Stats {
        rmse,
        p99,
        max: *d.last().unwrap(),
    }
}

/// A smooth colourful TF over [lo, hi] with opacity up to `amax`.
pub fn smooth_tf(lo: f64, hi: f64, amax: f64) -> TransferFunction {
    let cp = |t: f64, r: f64, g: f64, b: f64, a: f64| ControlPoint {
        value: lo + t * (hi - lo),
        color: [r, g, b],
        opacity: a,
    };
    TransferFunction::new(vec![
        cp(0.0, 0.1, 0.1, 0.8, 0.0),
        cp(0.3, 0.2, 0.6, 0.9, 0.05 * amax / 0.3),
        cp(0.6, 0.9, 0.6, 0.2, 0.5 * amax),
        cp(1.0, 1.0, 0.9, 0.8, amax),
    ])
    .unwrap()
}

/// The shared test volumes: RTVG_DATA, else the project's shared data
/// beside the checkout.
pub fn shared_data_dir() -> std::path::PathBuf {
    std::env::var_os("RTVG_DATA")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data"))
}

/// A loud skip for a test whose input `missing` is absent: never a silent
/// pass. RTVG_REQUIRE_DATA=1 makes it a failure; the message goes to
/// stderr and to the file RTVG_SKIP_LOG names (the harness captures test
/// output), which tools/test.sh counts and prints ("N skipped").
pub fn skip(test: &str, missing: &std::path::Path, why: &str) {
    assert!(
        std::env::var_os("RTVG_REQUIRE_DATA").is_none(),
        "{} is absent and RTVG_REQUIRE_DATA is set (set RTVG_DATA)",
        missing.display()
    );
    let msg = format!("SKIPPED: {test}: {} is absent{why}", missing.display());
    eprintln!("{msg}");
    if let Some(log) = std::env::var_os("RTVG_SKIP_LOG") {
        use std::io::Write;
        if let Ok(mut f) = std::fs::OpenOptions::new()
            .append(true)
            .create(true)
            .open(log)
        {
            let _ = writeln!(f, "{msg}");
        }
    }
}

/// A generated field at n^3 voxels of unit spacing (world units = voxels).
pub fn sdf(kind: rtvg::volume::GeneratedKind, n: usize) -> Volume {
    rtvg::volume::Generated {
        kind,
        dims: [n, n, n],
        spacing: [1.0, 1.0, 1.0],
    }
    .build()
    .unwrap()
}

/// An f32 volume of n^3 unit voxels sampling `field` at the voxel
/// centres, relative to the volume's centre.
pub fn field_volume(name: &str, n: usize, field: impl Fn(glam::DVec3) -> f64) -> Volume {
    let mut data = Vec::with_capacity(n * n * n);
    for k in 0..n {
        for j in 0..n {
            for i in 0..n {
                let p = glam::DVec3::new(i as f64, j as f64, k as f64) + 0.5 - 0.5 * n as f64;
                data.push(field(p) as f32);
            }
        }
    }
    Volume::new(
        std::path::Path::new(name),
        [n, n, n],
        [1.0; 3],
        rtvg::volume::VoxelData::F32(data),
    )
    .unwrap()
}

/// One opaque colour over [-1, 1]: a distance field's zero level set in
/// the isosurface modes.
pub fn shell_tf() -> TransferFunction {
    let cp = |value| ControlPoint {
        value,
        color: [0.9, 0.8, 0.6],
        opacity: 1.0,
    };
    TransferFunction::new(vec![cp(-1.0), cp(1.0)]).unwrap()
}
