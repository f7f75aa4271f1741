//! The `rtvg` command line: render, bench, info, devices.

use anyhow::{bail, Context, Result};
use clap::{Args, Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use rtvg::bench::{self, BenchOptions};
use rtvg::gpu::{Gpu, GpuOptions};
use rtvg::reference::{FieldSource, ReferenceOptions};
use rtvg::render::{BlendMode, RaycastStage, Renderer, RendererOptions};
use rtvg::scene::Scene;
use rtvg::volume::{DType, RawSpec, Volume};
use std::path::{Path, PathBuf};
use std::time::Instant;

#[derive(Parser)]
#[command(
    name = "rtvg",
    version,
    about = "Vulkan-native real-time volume renderer"
)]
struct Cli {
    #[command(flatten)]
    gpu: GpuArgs,
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Args, Clone)]
struct GpuArgs {
    /// Device index or name substring (see `rtvg devices`); default: a GPU, else lavapipe.
    #[arg(long, global = true, env = "RTVG_DEVICE")]
    gpu: Option<String>,
    /// Enable the Khronos validation layer (+ synchronization validation); also RTVG_VALIDATE=1.
    #[arg(long, global = true)]
    validate: bool,
}

#[derive(Args, Clone, Default)]
struct Overrides {
    /// Image size WxH (overrides the scene's [render] width/height).
    #[arg(long, value_parser = parse_size)]
    size: Option<(u32, u32)>,
    /// Sample distance in voxels (overrides [render] step).
    #[arg(long)]
    step: Option<f64>,
    /// Shading on/off (overrides [render] shading).
    #[arg(long)]
    shading: Option<bool>,
    /// Blend mode dvr|mip|iso (overrides [render] blend).
    #[arg(long, value_parser = parse_blend)]
    blend: Option<BlendMode>,
    /// Isosurface value in data units for --blend iso (overrides [render] iso_value).
    #[arg(long)]
    iso_value: Option<f64>,
    /// Shading gradients precomputed|on-the-fly (overrides [render] gradients).
    #[arg(long, value_parser = parse_gradients)]
    gradients: Option<rtvg::render::Gradients>,
    /// Out of core: occlusion-query culling of hidden bricks on/off (default on).
    #[arg(long)]
    culling: Option<bool>,
    /// Ignore the scene's meshes (no geometry pass).
    #[arg(long)]
    no_meshes: bool,
    /// Ignore the scene's clip planes and crop box.
    #[arg(long)]
    no_clip: bool,
    /// Pre-integrated TF on/off (overrides [render] preintegrated).
    #[arg(long)]
    preintegrated: Option<bool>,
    /// Ray-caster shader stage compute|fragment (overrides [render] raycast_stage).
    #[arg(long, value_parser = parse_stage)]
    stage: Option<RaycastStage>,
    /// Brick payload edge in voxels, a power of two (default: 32, smaller for tiny volumes).
    #[arg(long)]
    brick_size: Option<usize>,
    /// Brick-pool budget, e.g. 256MiB, 1GiB, 64M (default 256MiB; also bounded by the device).
    #[arg(long, value_parser = parse_bytes)]
    brick_budget: Option<u64>,
    /// Frames kept in flight, 1 or 2: with 2 the next frame is recorded and
    /// submitted while the GPU runs the previous one (out-of-core feedback is
    /// read a frame late); the converged image is the same.
    #[arg(long, default_value_t = 1)]
    frames_in_flight: usize,
}

impl Overrides {
    fn renderer(&self) -> RendererOptions {
        let d = RendererOptions::default();
        RendererOptions {
            brick_size: self.brick_size,
            brick_budget: self.brick_budget.unwrap_or(d.brick_budget),
            frames_in_flight: self.frames_in_flight,
        }
    }
}

fn parse_bytes(s: &str) -> std::result::Result<u64, String> {
    let t = s.trim();
    let split = t
        .find(|c: char| !(c.is_ascii_digit() || c == '.'))
        .unwrap_or(t.len());
    let (num, unit) = t.split_at(split);
    let v: f64 = num
        .parse()
        .map_err(|_| format!("'{s}' is not a size like 256MiB"))?;
    let mult: u64 = match unit.trim().to_ascii_lowercase().as_str() {
        "" | "b" => 1,
        "k" | "kb" | "kib" => 1 << 10,
        "m" | "mb" | "mib" => 1 << 20,
        "g" | "gb" | "gib" => 1 << 30,
        u => return Err(format!("'{s}': unknown unit '{u}' (use B, KiB, MiB, GiB)")),
    };
    let b = v * mult as f64;
    if !(b >= 1.0 && b < 1e15) {
        return Err(format!("'{s}' is not a usable size"));
    }
    Ok(b as u64)
}

#[derive(Subcommand)]
enum Cmd {
    /// Render a scene (default: the built-in scene) to PNG or EXR.
    Render {
        /// Scene TOML; omitted: the built-in default scene.
        scene: Option<PathBuf>,
        /// Output image (.png 8-bit sRGB, .exr linear float).
        #[arg(short, long, default_value = "rtvg.png")]
        output: PathBuf,
        /// Also write the memory report (JSON) here.
        #[arg(long)]
        mem_report: Option<PathBuf>,
        #[command(flatten)]
        over: Overrides,
    },
    /// Memory profile of the brick pool and every device allocation after one frame.
    Mem {
        scene: Option<PathBuf>,
        /// Write the report as JSON here.
        #[arg(long)]
        json: Option<PathBuf>,
        /// Also orbit the camera through N frames (360/N degrees each) and
        /// record occupancy and uploads per frame.
        #[arg(long, default_value_t = 0)]
        path: usize,
        /// Draw the camera path's occupancy and uploads into this PNG.
        #[arg(long)]
        plot: Option<PathBuf>,
        #[command(flatten)]
        over: Overrides,
    },
    /// Speed against error: step sweep with per-pass timings and error vs the CPU reference.
    Bench {
        scene: Option<PathBuf>,
        /// Step sizes in voxels, comma-separated.
        #[arg(long, value_delimiter = ',', default_value = "0.25,0.5,1,2")]
        steps: Vec<f64>,
        /// Timed frames per configuration (after warm-up).
        #[arg(long, default_value_t = 8)]
        frames: usize,
        /// Warm-up frames per configuration.
        #[arg(long, default_value_t = 2)]
        warmup: usize,
        /// Skip the pre-integrated rows.
        #[arg(long)]
        no_preint: bool,
        /// Reference step in voxels.
        #[arg(long, default_value_t = 1.0 / 16.0)]
        ref_step: f64,
        /// Reference at every N-th pixel (default: about 128 x 128 reference pixels).
        #[arg(long)]
        ref_stride: Option<u32>,
        /// Reference field: trilinear (the voxels) or analytic (generated volumes only).
        #[arg(long, default_value = "trilinear")]
        ref_field: String,
        /// Timing only: skip the CPU reference and the error columns.
        #[arg(long)]
        no_error: bool,
        /// Skip the plain (no empty-space skipping) comparison rows.
        #[arg(long)]
        no_plain: bool,
        /// Write the table as CSV here.
        #[arg(long)]
        csv: Option<PathBuf>,
        /// Write the report as JSON here.
        #[arg(long)]
        json: Option<PathBuf>,
        /// Also write the memory report (JSON) here.
        #[arg(long)]
        mem_report: Option<PathBuf>,
        #[command(flatten)]
        over: Overrides,
    },
    /// Render a scene with the CPU reference renderer (f64, fine steps) to PNG or EXR.
    Reference {
        scene: Option<PathBuf>,
        #[arg(short, long, default_value = "rtvg-reference.png")]
        output: PathBuf,
        /// Reference step in voxels.
        #[arg(long, default_value_t = 1.0 / 16.0)]
        ref_step: f64,
        /// Field: trilinear (the voxels) or analytic (generated volumes only).
        #[arg(long, default_value = "trilinear")]
        ref_field: String,
        #[command(flatten)]
        over: Overrides,
    },
    /// Measure volume storage on this device: storage buffer + trilinear by
    /// hand (rtvg's choice) vs sampled 3D image + sampler trilinear (u8 volumes).
    BenchStorage {
        scene: Option<PathBuf>,
        /// Timed runs of each variant (alternating).
        #[arg(long, default_value_t = 5)]
        frames: usize,
        #[command(flatten)]
        over: Overrides,
    },
    /// Print a volume's dims, type, spacing, value range and histogram.
    Info {
        volume: PathBuf,
        /// Dims X,Y,Z of a headerless raw file.
        #[arg(long, value_delimiter = ',')]
        dims: Option<Vec<usize>>,
        /// Voxel type of a headerless raw file (u8, u16, i16, f32).
        #[arg(long)]
        dtype: Option<String>,
        /// Spacing X,Y,Z of a headerless raw file.
        #[arg(long, value_delimiter = ',')]
        spacing: Option<Vec<f64>>,
    },
    /// List Vulkan devices and whether rtvg can use them.
    Devices,
    /// Convert a volume: OUT.rtvgb bricks it into a cache in one streaming pass
    /// (memory stays bounded; renders out of core, loads instantly); OUT.nrrd
    /// writes gzip NRRD.
    Convert {
        input: PathBuf,
        output: PathBuf,
        /// Brick payload edge of the cache (power of two).
        #[arg(long, default_value_t = 32)]
        brick_size: usize,
    },
}

fn parse_size(s: &str) -> std::result::Result<(u32, u32), String> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("size '{s}' must be WxH, e.g. 512x512"))?;
    Ok((
        w.parse()
            .map_err(|_| format!("width '{w}' is not a number"))?,
        h.parse()
            .map_err(|_| format!("height '{h}' is not a number"))?,
    ))
}

fn parse_stage(s: &str) -> std::result::Result<RaycastStage, String> {
    match s {
        "compute" => Ok(RaycastStage::Compute),
        "fragment" => Ok(RaycastStage::Fragment),
        _ => Err(format!("stage '{s}' must be compute or fragment")),
    }
}

fn parse_gradients(s: &str) -> std::result::Result<rtvg::render::Gradients, String> {
    match s {
        "precomputed" => Ok(rtvg::render::Gradients::Precomputed),
        "on-the-fly" => Ok(rtvg::render::Gradients::OnTheFly),
        _ => Err(format!("gradients '{s}' must be precomputed or on-the-fly")),
    }
}

fn parse_blend(s: &str) -> std::result::Result<BlendMode, String> {
    match s {
        "dvr" => Ok(BlendMode::Dvr),
        "mip" => Ok(BlendMode::Mip),
        "iso" => Ok(BlendMode::Iso),
        _ => Err(format!("blend '{s}' must be dvr, mip or iso")),
    }
}

fn spinner(msg: &str) -> ProgressBar {
    let pb = ProgressBar::new_spinner();
    pb.set_style(ProgressStyle::with_template("{spinner} {msg} ({elapsed})").unwrap());
    pb.set_message(msg.to_string());
    pb.enable_steady_tick(std::time::Duration::from_millis(120));
    pb
}

fn load_scene(path: Option<&Path>, over: &Overrides) -> Result<Scene> {
    let pb = spinner("loading scene");
    let mut scene = match path {
        Some(p) => Scene::load(p)?,
        None => Scene::default_scene()?,
    };
    pb.finish_and_clear();
    if let Some((w, h)) = over.size {
        scene.settings.width = w;
        scene.settings.height = h;
    }
    if let Some(s) = over.step {
        scene.settings.step = s;
    }
    if let Some(s) = over.shading {
        scene.settings.shading = s;
    }
    if let Some(b) = over.blend {
        scene.settings.blend = b;
    }
    if let Some(v) = over.iso_value {
        scene.settings.iso_value = v;
    }
    if let Some(g) = over.gradients {
        scene.settings.gradients = g;
    }
    if let Some(c) = over.culling {
        scene.settings.occlusion_culling = c;
    }
    if over.no_meshes {
        scene.geometry = None;
    }
    if over.no_clip {
        scene.settings.clip = Default::default();
    }
    if let Some(p) = over.preintegrated {
        scene.settings.preintegrated = p;
    }
    if let Some(st) = over.stage {
        scene.settings.raycast_stage = st;
    }
    scene
        .settings
        .validate()
        .map_err(|e| anyhow::anyhow!("command line: {e}"))?;
    Ok(scene)
}

fn gpu_from(args: &GpuArgs) -> Result<Gpu> {
    let mut opts = GpuOptions::from_env();
    opts.validate |= args.validate;
    if args.gpu.is_some() {
        opts.device = args.gpu.clone();
    }
    Ok(Gpu::new(&opts)?)
}

/// Reports validation messages; an error if any were counted.
fn finish(gpu: Gpu) -> Result<()> {
    let rep = gpu.validation_report();
    drop(gpu);
    if rep.enabled {
        eprintln!(
            "validation: {} errors, {} warnings, {} performance warnings",
            rep.errors, rep.warnings, rep.performance_warnings
        );
        if !rep.is_clean() {
            bail!("validation reported problems");
        }
    }
    Ok(())
}

fn write_json<T: serde::Serialize>(p: &Path, v: &T) -> Result<()> {
    std::fs::write(p, serde_json::to_string_pretty(v)?)
        .with_context(|| format!("{}: cannot write JSON", p.display()))?;
    println!("wrote {}", p.display());
    Ok(())
}

fn main() {
    let cli = Cli::parse();
    if let Err(e) = run(cli) {
        eprintln!("rtvg: error: {e:#}");
        std::process::exit(1);
    }
}

fn run(cli: Cli) -> Result<()> {
    match cli.cmd {
        Cmd::Devices => {
            let devs = rtvg::gpu::list_devices()?;
            if devs.is_empty() {
                println!("no Vulkan devices (install mesa-vulkan-drivers: tools/setup.sh)");
            }
            for d in devs {
                println!(
                    "[{}] {} ({}, Vulkan {}) maxImageDimension3D {} maxStorageBufferRange {} MiB: {}",
                    d.index,
                    d.name,
                    d.kind,
                    d.api_version,
                    d.max_image_dimension_3d,
                    d.max_storage_buffer_range >> 20,
                    match d.supported {
                        Ok(()) => "usable".to_string(),
                        Err(f) => format!("not usable (lacks {f})"),
                    }
                );
            }
            Ok(())
        }
        Cmd::Info {
            volume,
            dims,
            dtype,
            spacing,
        } => {
            let raw = match (dims, dtype) {
                (Some(d), Some(t)) => {
                    if d.len() != 3 {
                        bail!("--dims needs three values X,Y,Z");
                    }
                    let dtype = DType::parse(&t)
                        .with_context(|| format!("--dtype '{t}': use u8, u16, i16 or f32"))?;
                    let sp = spacing.unwrap_or(vec![1.0; 3]);
                    if sp.len() != 3 {
                        bail!("--spacing needs three values");
                    }
                    Some(RawSpec {
                        dims: [d[0], d[1], d[2]],
                        dtype,
                        spacing: [sp[0], sp[1], sp[2]],
                        endian: "little".into(),
                        offset: 0,
                    })
                }
                (None, None) => None,
                _ => bail!("--dims and --dtype go together"),
            };
            let pb = spinner(&format!("reading {}", volume.display()));
            let v = Volume::open(&volume, raw.as_ref())?;
            pb.finish_and_clear();
            println!("{}", volume.display());
            println!(
                "  dims      {} x {} x {} ({} voxels)",
                v.dims[0],
                v.dims[1],
                v.dims[2],
                v.voxel_count()
            );
            println!(
                "  type      {} ({} MiB)",
                v.dtype(),
                (v.voxel_count() * v.dtype().size()) >> 20
            );
            println!(
                "  spacing   {} x {} x {}",
                v.spacing[0], v.spacing[1], v.spacing[2]
            );
            let e = v.extent();
            println!(
                "  extent    {:.3} x {:.3} x {:.3} (world units)",
                e.x, e.y, e.z
            );
            println!("  range     {} .. {}", v.range.0, v.range.1);
            let h = v.histogram(16);
            let n = v.voxel_count() as f64;
            let w = (v.range.1 - v.range.0) / 16.0;
            println!("  histogram (16 bins):");
            for (i, c) in h.iter().enumerate() {
                let lo = v.range.0 + w * i as f64;
                let bar = "#".repeat(((*c as f64 / n) * 200.0).ceil().min(50.0) as usize);
                println!(
                    "    {:>12.2} .. {:>12.2} {:>6.2}% {bar}",
                    lo,
                    lo + w,
                    100.0 * *c as f64 / n
                );
            }
            Ok(())
        }
        Cmd::Convert {
            input,
            output,
            brick_size,
        } => {
            let is_cache = output
                .extension()
                .map(|e| e.eq_ignore_ascii_case("rtvgb"))
                .unwrap_or(false);
            if is_cache {
                if !(4..=256).contains(&brick_size) || !brick_size.is_power_of_two() {
                    bail!("--brick-size {brick_size} must be a power of two in 4..=256");
                }
                let bar = ProgressBar::new(1).with_style(
                    ProgressStyle::with_template(
                        "bricking slices [{bar:30}] {pos}/{len} ({elapsed}, eta {eta})",
                    )
                    .unwrap(),
                );
                let t0 = Instant::now();
                let h =
                    rtvg::volume::cache::convert(&input, &output, None, brick_size, &|d, n| {
                        bar.set_length(n as u64);
                        bar.set_position(d as u64);
                    })?;
                bar.finish_and_clear();
                let size = std::fs::metadata(&output).map(|m| m.len()).unwrap_or(0);
                println!(
                    "wrote {} ({:?} {}, {} levels, bricks of {}^3, {:.1} MiB) in {:.1} s",
                    output.display(),
                    h.dims,
                    h.dtype,
                    h.level_offsets.len(),
                    h.brick,
                    size as f64 / (1 << 20) as f64,
                    t0.elapsed().as_secs_f64()
                );
                return Ok(());
            }
            let pb = spinner(&format!("reading {}", input.display()));
            let v = Volume::open(&input, None)?;
            pb.set_message(format!("writing {}", output.display()));
            v.write_nrrd(&output, true)?;
            pb.finish_and_clear();
            println!("wrote {} ({:?} {})", output.display(), v.dims, v.dtype());
            Ok(())
        }
        Cmd::Reference {
            scene,
            output,
            ref_step,
            ref_field,
            over,
        } => {
            let scene = load_scene(scene.as_deref(), &over)?;
            let field = match ref_field.as_str() {
                "trilinear" => FieldSource::Trilinear,
                "analytic" => FieldSource::Analytic,
                f => bail!("--ref-field '{f}': use trilinear or analytic"),
            };
            if !(ref_step > 0.0) {
                bail!("--ref-step must be positive");
            }
            let opts = ReferenceOptions {
                step: ref_step,
                field,
                ..Default::default()
            };
            let pb = ProgressBar::new(scene.settings.height as u64).with_style(
                ProgressStyle::with_template(
                    "CPU reference rows [{bar:30}] {pos}/{len} ({elapsed}, eta {eta})",
                )
                .unwrap(),
            );
            let t0 = Instant::now();
            let img = rtvg::reference::render(
                &scene.volume,
                &scene.tf,
                scene.value_map,
                &scene.camera,
                &scene.light,
                &scene.settings,
                scene.geometry.as_deref(),
                &opts,
                &|n| pb.set_position(n as u64),
            )
            .map_err(anyhow::Error::msg)?;
            pb.finish_and_clear();
            let s = &scene.settings;
            let hdr: Vec<[f32; 4]> = img
                .pixels
                .iter()
                .map(|p| [p[0] as f32, p[1] as f32, p[2] as f32, p[3] as f32])
                .collect();
            let bg = s.background;
            let ldr: Vec<u8> = hdr
                .iter()
                .flat_map(|p| {
                    let t = 1.0 - p[3] as f64;
                    let enc = |c: f64, b: f64| {
                        (rtvg::reference::srgb_encode((c + t * b) * s.exposure) * 255.0).round()
                            as u8
                    };
                    [
                        enc(p[0] as f64, bg[0]),
                        enc(p[1] as f64, bg[1]),
                        enc(p[2] as f64, bg[2]),
                        ((p[3] as f64 + t * bg[3]).clamp(0.0, 1.0) * 255.0).round() as u8,
                    ]
                })
                .collect();
            let frame = rtvg::render::FrameOutput {
                width: s.width,
                height: s.height,
                hdr,
                ldr,
                ..Default::default()
            };
            rtvg::output::write_image(&output, &frame, bg)?;
            println!(
                "reference of {} at {}x{}, step {} voxel: {:.1} s; wrote {}",
                scene.name,
                s.width,
                s.height,
                ref_step,
                t0.elapsed().as_secs_f64(),
                output.display()
            );
            Ok(())
        }
        Cmd::BenchStorage {
            scene,
            frames,
            over,
        } => {
            let scene = load_scene(scene.as_deref(), &over)?;
            let gpu = gpu_from(&cli.gpu)?;
            let (rows, diff) = bench::storage_bench(&gpu, &scene, frames)?;
            println!(
                "volume storage on {} ({}x{}, step {} voxel, unshaded, no skipping, medians of {frames} alternating runs):",
                gpu.device_name, scene.settings.width, scene.settings.height, scene.settings.step
            );
            for (name, ms) in &rows {
                println!("  {name:40} {ms:8.1} ms per frame");
            }
            println!("  largest difference between the two images: {diff:.5} (linear RGBA)");
            finish(gpu)
        }
        Cmd::Mem {
            scene,
            json,
            path,
            plot,
            over,
        } => {
            if plot.is_some() && path == 0 {
                bail!("--plot needs --path N (frames of the camera path)");
            }
            let scene = load_scene(scene.as_deref(), &over)?;
            let gpu = gpu_from(&cli.gpu)?;
            {
                let mut r = Renderer::with_options(&gpu, &scene.volume, &over.renderer())?;
                let pb = spinner("rendering one frame");
                r.render(&scene.frame(&scene.camera, &scene.settings))?;
                pb.finish_and_clear();
                let mut rep = r.mem_report();
                if path > 0 {
                    let bar = ProgressBar::new(path as u64).with_style(
                        ProgressStyle::with_template(
                            "camera path [{bar:30}] {pos}/{len} ({elapsed})",
                        )
                        .unwrap(),
                    );
                    for i in 0..path {
                        let az = 360.0 * i as f64 / path as f64;
                        let cam = scene.orbited(az);
                        let before = r.residency.uploaded_bytes;
                        let ev = r.residency.evictions;
                        let out = r.render(&scene.frame(&cam, &scene.settings))?;
                        rep.path.push(rtvg::residency::PathFrame::new(
                            &r.residency,
                            i,
                            az,
                            r.residency.uploaded_bytes - before,
                            (r.residency.evictions - ev) as usize,
                            out.frame_ms,
                        ));
                        bar.inc(1);
                    }
                    bar.finish_and_clear();
                    let up: Vec<u64> = rep.path.iter().map(|f| f.uploaded_bytes).collect();
                    println!(
                        "camera path of {path} frames: uploads {:.2} MiB total, max {:.2} MiB in one frame, {} evictions",
                        up.iter().sum::<u64>() as f64 / (1 << 20) as f64,
                        up.iter().max().copied().unwrap_or(0) as f64 / (1 << 20) as f64,
                        rep.path.iter().map(|f| f.evicted).sum::<usize>()
                    );
                }
                if let Some(p) = &plot {
                    rep.plot(p)
                        .with_context(|| format!("{}: cannot write the plot", p.display()))?;
                    println!("wrote {}", p.display());
                }
                print!("{}", rep.text());
                if let Some(p) = json {
                    write_json(&p, &rep)?;
                }
            }
            finish(gpu)
        }
        Cmd::Render {
            scene,
            output,
            mem_report,
            over,
        } => {
            let scene = load_scene(scene.as_deref(), &over)?;
            let gpu = gpu_from(&cli.gpu)?;
            let t0 = Instant::now();
            let out = {
                let mut r = Renderer::with_options(&gpu, &scene.volume, &over.renderer())?;
                let upload_ms = t0.elapsed().as_secs_f64() * 1e3;
                let frame = scene.frame(&scene.camera, &scene.settings);
                let pb = spinner("rendering (first frame compiles pipelines)");
                let first = r.render(&frame)?;
                pb.finish_and_clear();
                // A second frame shows the steady-state time (pipelines
                // compiled); out of core, frames go on until the working set
                // has converged for this view.
                let converged = |o: &rtvg::render::FrameOutput| {
                    o.feedback.map(|f| f.converged()).unwrap_or(true)
                };
                let mut frames = 1;
                let mut second = if r.frames_in_flight() > 1 {
                    // Frames in flight until one comes back converged; the
                    // frames still in flight then hold the final state.
                    let mut last = None;
                    while frames < 64 {
                        if let Some(out) = r.render_pipelined(&frame)? {
                            frames += 1;
                            let done = converged(&out);
                            last = Some(out);
                            if done {
                                break;
                            }
                        }
                    }
                    for out in r.flush()? {
                        frames += 1;
                        last = Some(out);
                    }
                    last.expect("frames were rendered")
                } else {
                    frames += 1;
                    r.render(&frame)?
                };
                while !converged(&second) && frames < 64 {
                    second = r.render(&frame)?;
                    frames += 1;
                }
                if second.feedback.is_some() {
                    println!(
                        "out of core: {} frames to converge, {:.2} MiB uploaded",
                        frames - 1,
                        r.residency.uploaded_bytes as f64 / (1 << 20) as f64
                    );
                }
                println!(
                    "rendered {} at {}x{} on {}: bricking + setup {:.1} ms, first frame {:.1} ms, frame {:.1} ms, {:.2} M samples",
                    scene.name,
                    second.width,
                    second.height,
                    gpu.device_name,
                    upload_ms,
                    first.frame_ms,
                    second.frame_ms,
                    second.total_samples() as f64 / 1e6
                );
                for (n, t) in &second.gpu_ms {
                    println!("  gpu {n}: {t:.2} ms");
                }
                let c = r.residency.classification;
                println!(
                    "  bricks: {} virtual, {} active, {} empty, {} constant, {} resident at level {}",
                    c.bricks, c.active, c.empty, c.constant, c.resident, c.level
                );
                if let Some(p) = &mem_report {
                    write_json(p, &r.mem_report())?;
                }
                second
            };
            rtvg::output::write_image(&output, &out, scene.settings.background)?;
            println!("wrote {}", output.display());
            finish(gpu)
        }
        Cmd::Bench {
            scene,
            steps,
            frames,
            warmup,
            no_preint,
            ref_step,
            ref_stride,
            ref_field,
            no_error,
            no_plain,
            csv,
            json,
            mem_report,
            over,
        } => {
            let scene = load_scene(scene.as_deref(), &over)?;
            if steps.is_empty() || steps.iter().any(|s| !(*s >= 1e-3)) {
                bail!("--steps must be positive numbers (voxels)");
            }
            let field = match ref_field.as_str() {
                "trilinear" => FieldSource::Trilinear,
                "analytic" => FieldSource::Analytic,
                f => bail!("--ref-field '{f}': use trilinear or analytic"),
            };
            let stride = ref_stride
                .unwrap_or((scene.settings.width.max(scene.settings.height) / 128).max(1));
            let opts = BenchOptions {
                steps,
                frames: frames.max(1),
                warmup,
                preintegrated: !no_preint && scene.settings.blend == BlendMode::Dvr,
                reference: ReferenceOptions {
                    step: ref_step,
                    field,
                    stride,
                    ..Default::default()
                },
                no_error,
                compare_plain: !no_plain,
                renderer: over.renderer(),
                mem_report: mem_report.is_some(),
                ..Default::default()
            };
            let gpu = gpu_from(&cli.gpu)?;
            struct Bars {
                reference: ProgressBar,
                configs: ProgressBar,
            }
            impl bench::Progress for Bars {
                fn reference_rows(&self, done: u32, total: u32) {
                    self.reference.set_length(total as u64);
                    self.reference.set_position(done as u64);
                }
                fn config(&self, done: usize, total: usize, label: &str) {
                    self.reference.finish_and_clear();
                    self.configs.set_length(total as u64);
                    self.configs.set_position(done as u64);
                    if !label.is_empty() {
                        self.configs.set_message(label.to_string());
                    }
                }
            }
            let style = ProgressStyle::with_template("{msg:24} [{bar:30}] {pos}/{len} ({elapsed})")
                .unwrap();
            let bars = Bars {
                reference: ProgressBar::new(1)
                    .with_style(style.clone())
                    .with_message("CPU reference rows"),
                configs: ProgressBar::new(1)
                    .with_style(style)
                    .with_message("configurations"),
            };
            let report = bench::run(&gpu, &scene, &opts, &bars)?;
            bars.configs.finish_and_clear();
            print!("{}", report.table());
            if let Some(p) = csv {
                std::fs::write(&p, report.csv())
                    .with_context(|| format!("{}: cannot write CSV", p.display()))?;
                println!("wrote {}", p.display());
            }
            if let Some(p) = json {
                write_json(&p, &report)?;
            }
            if let (Some(p), Some(m)) = (mem_report, &report.memory) {
                write_json(&p, m)?;
            }
            finish(gpu)
        }
    }
}
