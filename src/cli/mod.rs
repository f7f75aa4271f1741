//! The command line: shared arguments, overrides, parsers and helpers;
//! one file per subcommand. Overrides of scene keys are a patch on the
//! scene file (`scene_patch`, `scene::Patch`), applied before the scene is
//! built so its checks validate them (`style_patch`: the `[style]` flags;
//! files named on the command line are made absolute first). Only
//! `--culling`, a renderer setting with no scene key, sets the built
//! scene. `run` is what the binary runs; `run_args`
//! parses and runs an argument list in process (the tests' entry point:
//! a scene or flag error comes back as the error the binary prints after
//! `rtvg: error: `), and `run_captured` does the same with the command's
//! output captured (`console`).

use crate::bench::{self as benchmarks, BenchOptions};
use crate::gpu::{Gpu, GpuOptions};
use crate::model::{BlendMode, RaycastStage};
use crate::reference::{FieldSource, ReferenceOptions};
use crate::render::{Renderer, RendererOptions};
use crate::scene::Scene;
use crate::volume::{DType, RawSpec, Volume};
pub use anyhow::{bail, Context, Result};
pub use clap::{Args, Parser, Subcommand};
pub use indicatif::{ProgressBar, ProgressStyle};
pub use std::path::{Path, PathBuf};
pub use std::time::Instant;

#[macro_use]
pub mod console;
pub mod bench;
pub mod bench_cubic;
pub mod bench_storage;
pub mod convert;
pub mod devices;
pub mod info;
pub mod mem;
pub mod reference;
pub mod render;
pub mod scene;

/// Runs one parsed command line.
pub fn run(cli: Cli) -> Result<()> {
    match cli.cmd {
        Cmd::Render(a) => render::run(&cli.gpu, a),
        Cmd::Mem(a) => mem::run(&cli.gpu, a),
        Cmd::Bench(a) => bench::run(&cli.gpu, a),
        Cmd::Reference(a) => reference::run(a),
        Cmd::BenchStorage(a) => bench_storage::run(&cli.gpu, a),
        Cmd::BenchCubic(a) => bench_cubic::run(&cli.gpu, a),
        Cmd::Info(a) => info::run(a),
        Cmd::Scene(a) => scene::run(a),
        Cmd::Devices => devices::run(),
        Cmd::Convert(a) => convert::run(a),
    }
}

/// Parses `args` (the program name first, as `std::env::args` gives it)
/// and runs the command: the binary's behaviour without a process. A bad
/// flag is an error holding clap's message.
pub fn run_args<I, T>(args: I) -> Result<()>
where
    I: IntoIterator<Item = T>,
    T: Into<std::ffi::OsString> + Clone,
{
    let cli = Cli::try_parse_from(args).map_err(|e| anyhow::anyhow!("{}", e.render()))?;
    run(cli)
}

/// `run_args` with the command's stdout and stderr captured (`console`):
/// what the binary would print, and whether it would exit 0.
pub fn run_captured<I, T>(args: I) -> console::Captured
where
    I: IntoIterator<Item = T>,
    T: Into<std::ffi::OsString> + Clone,
{
    console::capture(|| run_args(args))
}

#[derive(Parser)]
#[command(
    name = "rtvg",
    version,
    about = "Vulkan-native real-time volume renderer"
)]
pub struct Cli {
    #[command(flatten)]
    pub gpu: GpuArgs,
    #[command(subcommand)]
    pub cmd: Cmd,
}

#[derive(Args, Clone)]
pub struct GpuArgs {
    /// Device index or name substring (see `rtvg devices`); default: a GPU, else lavapipe.
    #[arg(long, global = true, env = "RTVG_DEVICE", hide_env_values = true)]
    pub gpu: Option<String>,
    /// Enable the Khronos validation layer (+ synchronization validation); also RTVG_VALIDATE=1.
    #[arg(long, global = true)]
    pub validate: bool,
}

#[derive(Args, Clone, Default)]
pub struct Overrides {
    /// Image size WxH (overrides the scene's [render] width/height).
    #[arg(long, value_parser = parse_size)]
    pub size: Option<(u32, u32)>,
    /// Sample distance in voxels (overrides [render] step).
    #[arg(long)]
    pub step: Option<f64>,
    /// Shading on/off (overrides [render] shading).
    #[arg(long)]
    pub shading: Option<bool>,
    /// Blend mode dvr|mip|iso|hybrid (overrides [render] blend; hybrid needs the scene's [[isosurface]] tables).
    #[arg(long, value_parser = parse_blend)]
    pub blend: Option<BlendMode>,
    /// Isosurface value in data units for --blend iso (overrides [render] iso_value).
    #[arg(long)]
    pub iso_value: Option<f64>,
    /// Shading gradients precomputed|on-the-fly (overrides [render] gradients).
    #[arg(long, value_parser = parse_gradients)]
    pub gradients: Option<crate::model::Gradients>,
    /// Out of core: occlusion-query culling of hidden bricks on/off (default on).
    #[arg(long)]
    pub culling: Option<bool>,
    /// Ignore the scene's meshes (no geometry pass).
    #[arg(long)]
    pub no_meshes: bool,
    /// Ignore the scene's clip planes and crop box.
    #[arg(long)]
    pub no_clip: bool,
    /// Pre-integrated TF on/off (overrides [render] preintegrated).
    #[arg(long)]
    pub preintegrated: Option<bool>,
    /// Sphere-trace the isosurface mode (the volume is a signed distance
    /// field; overrides [volume] sdf).
    #[arg(long)]
    pub sphere_tracing: Option<bool>,
    /// Isosurface shading march|deferred for --blend iso (overrides [render] iso_shading):
    /// deferred runs the intersection, tri-cubic curvature and shading passes.
    #[arg(long, value_parser = parse_iso_shading)]
    pub iso_shading: Option<crate::model::IsoShading>,
    /// Isosurface reconstruction catmull-rom|trilinear for --blend iso and hybrid
    /// (overrides [render] iso_reconstruction): catmull-rom polishes each hit
    /// onto the tri-cubic interpolant's level set (third order; 2-voxel apron).
    #[arg(long, value_parser = parse_iso_reconstruction)]
    pub iso_reconstruction: Option<crate::model::IsoReconstruction>,
    /// Deferred isosurface style: colour by a curvature measure
    /// k1|k2|mean|gaussian|curvedness|shape-index, or none (overrides [style] curvature_map;
    /// implies --iso-shading deferred).
    #[arg(long)]
    pub curvature_map: Option<String>,
    /// The curvature measure's range MIN,MAX (per world unit; default: +-1/4 per voxel).
    #[arg(long, value_parser = parse_range)]
    pub curvature_range: Option<(f64, f64)>,
    /// Curvature colour map: coolwarm|grayscale|hot or a ParaView FILE.json.
    #[arg(long)]
    pub curvature_colormap: Option<String>,
    /// Deferred isosurface style: a 2D curvature TF over (k1, k2):
    /// ridges|valleys|ridges-valleys|FILE.png|none (overrides [style] curvature_tf).
    #[arg(long)]
    pub curvature_tf: Option<String>,
    /// The 2D curvature TF's half range K (per world unit; default 1/4 per voxel).
    #[arg(long)]
    pub curvature_tf_range: Option<f64>,
    /// Deferred isosurface style: a lit sphere map clay|metal|toon|FILE.png|none
    /// (replaces the lighting; overrides [style] sphere_map).
    #[arg(long)]
    pub sphere_map: Option<String>,
    /// Deferred isosurface style: Gooch warm-cool tone shading instead of Blinn-Phong.
    #[arg(long)]
    pub tone: Option<bool>,
    /// Deferred isosurface style: contours none|kindlmann|plain (overrides [style] contours).
    #[arg(long)]
    pub contours: Option<String>,
    /// Kindlmann contour thickness in pixels (default 1.5).
    #[arg(long)]
    pub contour_thickness: Option<f64>,
    /// Plain contour threshold on |n.v| (default 0.25).
    #[arg(long)]
    pub contour_threshold: Option<f64>,
    /// Deferred isosurface style: curvature flow, noise advected along the
    /// k1|k2 principal direction in screen space, or none (overrides [style] curvature_flow).
    #[arg(long)]
    pub curvature_flow: Option<String>,
    /// DVR and hybrid style TF: nodes VALUE:STYLE,... (data values, increasing;
    /// styles clay|metal|toon|FILE.png), or none (overrides [style] style_tf).
    #[arg(long, allow_hyphen_values = true)]
    pub style_tf: Option<String>,
    /// Gradient magnitude (data units per voxel) from which a styled sample's
    /// lit-sphere lookup uses its full normal (default: 1 % of the TF's domain).
    #[arg(long)]
    pub style_gradient: Option<f64>,
    /// DVR and hybrid style contours --contour-thickness pixels thick (true|false).
    #[arg(long)]
    pub style_contours: Option<bool>,
    /// Volume illumination's shadows none|volume|half-angle|deep (overrides
    /// [scattering] shadows; the scene needs [scattering] or a
    /// [[light_source]]).
    #[arg(long)]
    pub shadows: Option<String>,
    /// The deep shadow map's node-brick budget in MiB (overrides
    /// [scattering] dsm_budget_mib; shadows = "deep"). When the map does
    /// not fit, it is rebuilt with epsilon doubled (reported).
    #[arg(long)]
    pub dsm_budget: Option<f64>,
    /// The deep shadow map's error bound on accumulated opacity (overrides
    /// [scattering] dsm_epsilon).
    #[arg(long)]
    pub dsm_epsilon: Option<f64>,
    /// The deep shadow map's texels per side (per cube face for a point
    /// light; overrides [scattering] dsm_resolution).
    #[arg(long)]
    pub dsm_resolution: Option<u32>,
    /// Ray-caster shader stage compute|fragment (overrides [render] raycast_stage).
    #[arg(long, value_parser = parse_stage)]
    pub stage: Option<RaycastStage>,
    /// Brick payload edge in voxels, a power of two (default: 32, smaller for tiny volumes).
    #[arg(long)]
    pub brick_size: Option<usize>,
    /// Brick-pool budget, e.g. 256MiB, 1GiB, 64M (default 256MiB; also bounded by the device).
    #[arg(long, value_parser = parse_bytes)]
    pub brick_budget: Option<u64>,
    /// Bytes one brick-pool buffer holds, e.g. 32MiB (default: the device's
    /// maxStorageBufferRange, 128 MiB on lavapipe): a larger pool spans up to
    /// four buffers. Lower it to measure or test that path on small volumes.
    #[arg(long, value_parser = parse_bytes)]
    pub pool_binding: Option<u64>,
    /// Brick apron in voxels, 1 or 2 (default: what the scene's filters
    /// need: 2 for central-difference gradients and the deferred
    /// isosurface's tri-cubic filter, else 1).
    #[arg(long)]
    pub apron: Option<usize>,
    /// Corner-packed brick slots (integer volumes) where the working set
    /// fits the budget so: true (default) or false (storage order: a
    /// quarter of the pool memory, slower sampling).
    #[arg(long, action = clap::ArgAction::Set, default_value_t = true)]
    pub packing: bool,
    /// Transfer function: a preset name (ct-bone, grayscale, ...) or a
    /// ParaView colour-map JSON file (replaces the scene's).
    #[arg(long)]
    pub tf: Option<String>,
    /// Window width in data units (with --level): places the TF's points
    /// (or the preset) on [level - window/2, level + window/2].
    #[arg(long, allow_negative_numbers = true)]
    pub window: Option<f64>,
    /// Window centre in data units (with --window).
    #[arg(long, allow_negative_numbers = true)]
    pub level: Option<f64>,
    /// Frames kept in flight, 1 or 2: with 2 the next frame is recorded and
    /// submitted while the GPU runs the previous one (out-of-core feedback is
    /// read a frame late); the converged image is the same.
    #[arg(long, default_value_t = 1)]
    pub frames_in_flight: usize,
}

impl Overrides {
    /// The renderer for `settings`: the apron its frames need unless
    /// `--apron` says otherwise.
    fn renderer(&self, settings: &crate::model::RenderSettings) -> RendererOptions {
        let d = RendererOptions::default();
        RendererOptions {
            brick_size: self.brick_size,
            brick_budget: self.brick_budget.unwrap_or(d.brick_budget),
            frames_in_flight: self.frames_in_flight,
            pool_binding_bytes: self.pool_binding,
            packing: self.packing,
            apron: self
                .apron
                .unwrap_or_else(|| RendererOptions::apron_for(settings)),
        }
    }
}

pub fn parse_bytes(s: &str) -> std::result::Result<u64, String> {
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

pub fn parse_size(s: &str) -> std::result::Result<(u32, u32), String> {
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

pub fn parse_iso_shading(s: &str) -> std::result::Result<crate::model::IsoShading, String> {
    match s {
        "march" => Ok(crate::model::IsoShading::March),
        "deferred" => Ok(crate::model::IsoShading::Deferred),
        _ => Err(format!("'{s}': expected march or deferred")),
    }
}

pub fn parse_iso_reconstruction(
    s: &str,
) -> std::result::Result<crate::model::IsoReconstruction, String> {
    match s {
        "catmull-rom" => Ok(crate::model::IsoReconstruction::CatmullRom),
        "trilinear" => Ok(crate::model::IsoReconstruction::Trilinear),
        _ => Err(format!("'{s}': expected catmull-rom or trilinear")),
    }
}

pub fn parse_range(s: &str) -> std::result::Result<(f64, f64), String> {
    let (a, b) = s
        .split_once(',')
        .ok_or_else(|| format!("'{s}': expected MIN,MAX"))?;
    let f = |x: &str| {
        x.trim()
            .parse::<f64>()
            .map_err(|_| format!("'{x}' is not a number"))
    };
    Ok((f(a)?, f(b)?))
}

pub fn parse_stage(s: &str) -> std::result::Result<RaycastStage, String> {
    match s {
        "compute" => Ok(RaycastStage::Compute),
        "fragment" => Ok(RaycastStage::Fragment),
        _ => Err(format!("stage '{s}' must be compute or fragment")),
    }
}

pub fn parse_gradients(s: &str) -> std::result::Result<crate::model::Gradients, String> {
    match s {
        "precomputed" => Ok(crate::model::Gradients::Precomputed),
        "on-the-fly" => Ok(crate::model::Gradients::OnTheFly),
        _ => Err(format!("gradients '{s}' must be precomputed or on-the-fly")),
    }
}

pub fn parse_blend(s: &str) -> std::result::Result<BlendMode, String> {
    match s {
        "dvr" => Ok(BlendMode::Dvr),
        "mip" => Ok(BlendMode::Mip),
        "iso" => Ok(BlendMode::Iso),
        "hybrid" => Ok(BlendMode::Hybrid),
        _ => Err(format!("blend '{s}' must be dvr, mip, iso or hybrid")),
    }
}

/// Progress of long work: a bar on a terminal; plain lines on stderr at
/// every tenth otherwise (logs, CI, pipes), so the work is never silent.
pub struct Bar {
    bar: ProgressBar,
    plain: bool,
    label: String,
    tenth: std::sync::atomic::AtomicI64,
    /// Where the plain lines go (the console of the thread that made the
    /// bar: worker threads report there too).
    console: console::Console,
}

impl Bar {
    pub fn new(label: &str, len: u64) -> Bar {
        use std::io::IsTerminal;
        let plain = !std::io::stderr().is_terminal();
        let bar = if plain {
            ProgressBar::hidden()
        } else {
            ProgressBar::new(len).with_style(
                ProgressStyle::with_template(
                    "{msg:28} [{bar:30}] {pos}/{len} ({elapsed}, eta {eta})",
                )
                .unwrap(),
            )
        };
        bar.set_message(label.to_string());
        bar.set_length(len);
        Bar {
            bar,
            plain,
            label: label.to_string(),
            tenth: std::sync::atomic::AtomicI64::new(-1),
            console: console::Console::current(),
        }
    }

    /// Position `pos` of `len`.
    pub fn set(&self, pos: u64, len: u64) {
        self.bar.set_length(len);
        self.bar.set_position(pos);
        if self.plain && len > 0 {
            let t = (10 * pos.min(len) / len) as i64;
            if t > self
                .tenth
                .fetch_max(t, std::sync::atomic::Ordering::Relaxed)
            {
                self.console
                    .err(format_args!("{}: {}% ({pos}/{len})\n", self.label, 10 * t));
            }
        }
    }

    pub fn inc(&self) {
        let len = self.bar.length().unwrap_or(0);
        self.set(self.bar.position() + 1, len);
    }

    pub fn finish(&self) {
        self.bar.finish_and_clear();
    }
}

pub fn spinner(msg: &str) -> ProgressBar {
    let pb = ProgressBar::new_spinner();
    pb.set_style(ProgressStyle::with_template("{spinner} {msg} ({elapsed})").unwrap());
    pb.set_message(msg.to_string());
    pb.enable_steady_tick(std::time::Duration::from_millis(120));
    pb
}

/// Whether `p` names a scene file (.toml) rather than a volume.
pub fn is_scene_file(p: &Path) -> bool {
    p.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("toml"))
}

/// A value as the scene file spells it (`hybrid`, `on-the-fly`, `0.5`).
fn shown<T: serde::Serialize>(v: &T) -> String {
    match toml::Value::try_from(v) {
        Ok(toml::Value::String(s)) => s,
        Ok(other) => other.to_string(),
        Err(_) => "?".into(),
    }
}

/// The command line's overrides of scene keys as a patch on the scene file
/// (`scene::Patch`): the scene's own checks validate them, and their errors
/// name the flag. (`--culling` and the style flags are applied to the
/// built scene.)
fn scene_patch(over: &Overrides, tf_file: Option<String>) -> crate::scene::Patch<'_> {
    let mut p = crate::scene::Patch::default();
    if let Some(name) = &over.tf {
        let key = if tf_file.is_some() { "file" } else { "preset" };
        p.set("transfer_function", key, format!("--tf {name}"), move |f| {
            let t = &mut f.transfer_function;
            *t = crate::scene::TfSection {
                window: t.window,
                level: t.level,
                ..Default::default()
            };
            match tf_file {
                Some(file) => t.file = Some(file),
                None => t.preset = Some(name.clone()),
            }
        });
    }
    if let (Some(w), Some(l)) = (over.window, over.level) {
        p.set(
            "transfer_function",
            "window",
            format!("--window {w}"),
            move |f| f.transfer_function.window = Some(w),
        );
        p.set(
            "transfer_function",
            "level",
            format!("--level {l}"),
            move |f| f.transfer_function.level = Some(l),
        );
    }
    if let Some((w, h)) = over.size {
        let flag = format!("--size {w}x{h}");
        p.set("render", "width", flag.clone(), move |f| {
            f.render.width = Some(w)
        });
        p.set("render", "height", flag, move |f| f.render.height = Some(h));
    }
    macro_rules! render_key {
        ($field:ident, $key:literal, $flag:literal) => {
            if let Some(v) = over.$field {
                let flag = format!("{} {}", $flag, shown(&v));
                p.set("render", $key, flag, move |f| f.render.$field = Some(v));
            }
        };
    }
    render_key!(step, "step", "--step");
    render_key!(shading, "shading", "--shading");
    render_key!(blend, "blend", "--blend");
    render_key!(iso_value, "iso_value", "--iso-value");
    render_key!(gradients, "gradients", "--gradients");
    render_key!(preintegrated, "preintegrated", "--preintegrated");
    render_key!(iso_shading, "iso_shading", "--iso-shading");
    render_key!(
        iso_reconstruction,
        "iso_reconstruction",
        "--iso-reconstruction"
    );
    if let Some(st) = over.stage {
        p.set(
            "render",
            "raycast_stage",
            format!("--stage {}", shown(&st)),
            move |f| f.render.raycast_stage = Some(st),
        );
    }
    if let Some(t) = over.sphere_tracing {
        p.set("volume", "sdf", format!("--sphere-tracing {t}"), move |f| {
            f.volume.sdf = Some(t)
        });
    }
    if let Some(m) = over.shadows.clone() {
        p.set(
            "scattering",
            "shadows",
            format!("--shadows {m}"),
            move |f| {
                let Some(sc) = scattering_table(f) else {
                    return; // an error once the scene is built
                };
                // The keys of the other methods go with the method they set.
                if m != "deep" {
                    (
                        sc.dsm_epsilon,
                        sc.dsm_resolution,
                        sc.dsm_tile,
                        sc.dsm_budget_mib,
                    ) = (None, None, None, None);
                }
                if m != "volume" {
                    sc.shadow_cell = None;
                }
                if m != "volume" && m != "deep" {
                    sc.shadow_step = None;
                }
                if m != "half-angle" {
                    sc.light_texel = None;
                }
                sc.shadows = Some(m);
            },
        );
    }
    /// The `[scattering]` table of a scene with volume illumination (one
    /// made with its defaults where only `[[light_source]]` tables imply
    /// it); None without.
    fn scattering_table(
        f: &mut crate::scene::SceneFile,
    ) -> Option<&mut crate::scene::scatter::ScatteringSection> {
        (f.scattering.is_some() || !f.light_source.is_empty())
            .then(|| f.scattering.get_or_insert_with(Default::default))
    }
    // The deep shadow map's keys (the scene's checks: only shadows =
    // "deep" takes them, and their ranges).
    macro_rules! scattering_key {
        ($field:ident, $key:ident, $flag:literal) => {
            if let Some(v) = over.$field {
                p.set(
                    "scattering",
                    stringify!($key),
                    format!("{} {v}", $flag),
                    move |f| {
                        if let Some(sc) = scattering_table(f) {
                            sc.$key = Some(v);
                        }
                    },
                );
            }
        };
    }
    scattering_key!(dsm_budget, dsm_budget_mib, "--dsm-budget");
    scattering_key!(dsm_epsilon, dsm_epsilon, "--dsm-epsilon");
    scattering_key!(dsm_resolution, dsm_resolution, "--dsm-resolution");
    if over.no_meshes {
        p.edit(|f| f.mesh.clear());
    }
    if over.no_clip {
        p.edit(|f| {
            f.clip_plane.clear();
            f.crop = None;
        });
    }
    p
}

/// Loads a scene file, or makes a scene from a volume file alone; the
/// command line's TF options adjust the `[transfer_function]` table.
pub fn load_scene(path: Option<&Path>, over: &Overrides) -> Result<Scene> {
    if over.window.is_some() != over.level.is_some() {
        bail!("command line: --window and --level go together");
    }
    let tf_file = match &over.tf {
        Some(t) if t.to_ascii_lowercase().ends_with(".json") => Some(
            std::fs::canonicalize(t)
                .with_context(|| format!("--tf {t}: the colour-map file cannot be read"))?
                .display()
                .to_string(),
        ),
        _ => None,
    };
    let mut patch = scene_patch(over, tf_file);
    style_patch(over, &mut patch)?;
    let pb = spinner("loading scene");
    let mut scene = match path {
        Some(p) if is_scene_file(p) => Scene::load_patched(p, patch)?,
        Some(p) => Scene::for_volume(p, patch)?,
        None => Scene::parse_patched(
            crate::scene::DEFAULT_SCENE,
            "built-in default scene",
            Path::new("."),
            patch,
        )?,
    };
    pb.finish_and_clear();
    for n in &scene.volume.notes {
        errln!("rtvg: note: {n}");
    }
    if let Some(c) = over.culling {
        scene.settings.occlusion_culling = c;
    }
    if over.shadows.is_some() && scene.settings.scattering.is_none() {
        bail!(
            "--shadows: {} has no [scattering] table or [[light_source]] (volume illumination)",
            scene.name
        );
    }
    let dsm =
        over.dsm_budget.is_some() || over.dsm_epsilon.is_some() || over.dsm_resolution.is_some();
    if dsm && scene.settings.scattering.is_none() {
        bail!(
            "--dsm-budget, --dsm-epsilon, --dsm-resolution: {} has no deep shadow map ([scattering] shadows = \"deep\", or --shadows deep)",
            scene.name
        );
    }
    scene
        .settings
        .validate()
        .map_err(|e| anyhow::anyhow!("command line: {e}"))?;
    Ok(scene)
}

/// A file named on the command line, relative to the working directory:
/// its absolute path (the scene resolves paths relative to its own
/// folder); a built-in name as given.
fn cli_file(flag: &str, value: &str) -> Result<String> {
    let lower = value.to_ascii_lowercase();
    if !(lower.ends_with(".png") || lower.ends_with(".json")) {
        return Ok(value.to_string());
    }
    Ok(std::fs::canonicalize(value)
        .with_context(|| format!("{flag} {value}: the file cannot be read"))?
        .display()
        .to_string())
}

/// The command line's `[style]` overrides as keys of the scene's `[style]`
/// table, so the scene's own rules check them (ranges, colour maps,
/// defaults, which blend modes take which style; a style switches an
/// `iso` scene to the deferred pipeline). `none` removes a style.
fn style_patch<'a>(over: &'a Overrides, p: &mut crate::scene::Patch<'a>) -> Result<()> {
    use crate::scene::style::{StyleNodeSection, StyleSection};
    fn table(f: &mut crate::scene::SceneFile) -> &mut StyleSection {
        f.style.get_or_insert_with(Default::default)
    }
    // The flags that set one `[style]` key to their value as given.
    macro_rules! style_key {
        ($field:ident, $flag:literal) => {
            if let Some(v) = over.$field {
                p.set(
                    "style",
                    stringify!($field),
                    format!("{} {v}", $flag),
                    move |f| table(f).$field = Some(v),
                );
            }
        };
    }
    style_key!(curvature_tf_range, "--curvature-tf-range");
    style_key!(style_gradient, "--style-gradient");
    style_key!(style_contours, "--style-contours");
    style_key!(tone, "--tone");
    style_key!(contour_thickness, "--contour-thickness");
    style_key!(contour_threshold, "--contour-threshold");
    if let Some(m) = &over.curvature_map {
        let flag = format!("--curvature-map {m}");
        if m == "none" {
            p.set("style", "curvature_map", flag, |f| {
                let t = table(f);
                (t.curvature_map, t.curvature_range, t.curvature_colormap) = (None, None, None);
            });
        } else {
            let measure: crate::model::illustrate::CurvatureMeasure =
                serde::Deserialize::deserialize(serde::de::value::StrDeserializer::<
                    serde::de::value::Error,
                >::new(m))
                .map_err(|_| {
                    anyhow::anyhow!(
                        "--curvature-map '{m}': expected k1, k2, mean, gaussian, curvedness, shape-index or none"
                    )
                })?;
            p.set("style", "curvature_map", flag, move |f| {
                let t = table(f);
                // The scene's range belongs to its measure.
                if t.curvature_map != Some(measure) {
                    t.curvature_range = None;
                }
                t.curvature_map = Some(measure);
            });
        }
    }
    if let Some((a, b)) = over.curvature_range {
        p.set(
            "style",
            "curvature_range",
            format!("--curvature-range {a},{b}"),
            move |f| table(f).curvature_range = Some([a, b]),
        );
    }
    if let Some(c) = &over.curvature_colormap {
        let v = cli_file("--curvature-colormap", c)?;
        p.set(
            "style",
            "curvature_colormap",
            format!("--curvature-colormap {c}"),
            move |f| table(f).curvature_colormap = Some(v),
        );
    }
    if let Some(n) = &over.curvature_tf {
        let v = cli_file("--curvature-tf", n)?;
        p.set(
            "style",
            "curvature_tf",
            format!("--curvature-tf {n}"),
            move |f| {
                let t = table(f);
                t.curvature_tf_regions = None;
                if v == "none" {
                    (t.curvature_tf, t.curvature_tf_range) = (None, None);
                } else {
                    t.curvature_tf = Some(v);
                }
            },
        );
    }
    if let Some(d) = &over.curvature_flow {
        p.set(
            "style",
            "curvature_flow",
            format!("--curvature-flow {d}"),
            move |f| {
                let t = table(f);
                if d == "none" {
                    t.curvature_flow = None;
                    (t.flow_blend, t.flow_length, t.flow_contrast) = (None, None, None);
                    t.flow_iterations = None;
                } else {
                    t.curvature_flow = Some(d.clone());
                }
            },
        );
    }
    if let Some(list) = &over.style_tf {
        let nodes = if list == "none" {
            None
        } else {
            let mut nodes = Vec::new();
            for item in list.split(',') {
                let Some((v, st)) = item.split_once(':') else {
                    bail!("--style-tf '{item}': expected VALUE:STYLE (e.g. 200:clay,800:metal)");
                };
                let value: f64 = v.trim().parse().map_err(|_| {
                    anyhow::anyhow!("--style-tf '{item}': '{}' is not a number", v.trim())
                })?;
                let style = cli_file("--style-tf", st.trim())?;
                nodes.push(StyleNodeSection { value, style });
            }
            Some(nodes)
        };
        p.set(
            "style",
            "style_tf",
            format!("--style-tf {list}"),
            move |f| table(f).style_tf = nodes,
        );
    }
    if let Some(n) = &over.sphere_map {
        let v = (n != "none")
            .then(|| cli_file("--sphere-map", n))
            .transpose()?;
        p.set(
            "style",
            "sphere_map",
            format!("--sphere-map {n}"),
            move |f| table(f).sphere_map = v,
        );
    }
    if let Some(c) = &over.contours {
        p.set("style", "contours", format!("--contours {c}"), move |f| {
            table(f).contours = Some(c.clone())
        });
    }
    // A style removed by `none` leaves no empty `[style]` table behind
    // (which would still not combine with `[scattering]`).
    p.edit(|f| {
        if f.style
            .as_ref()
            .is_some_and(|t| toml::to_string(t).is_ok_and(|x| x.trim().is_empty()))
        {
            f.style = None;
        }
    });
    Ok(())
}

/// No output is a file the scene reads (its volume, colour maps, style
/// images, meshes): checked once the scene is loaded and knows them.
pub fn check_scene_outputs(scene: &Scene, outputs: &[&Path]) -> Result<()> {
    let files = scene.input_files();
    let inputs: Vec<&Path> = files.iter().map(|p| p.as_path()).collect();
    for out in outputs {
        crate::output::check_output(out, &inputs)?;
    }
    Ok(())
}

pub fn gpu_from(args: &GpuArgs) -> Result<Gpu> {
    let mut opts = GpuOptions::from_env();
    opts.validate |= args.validate;
    if args.gpu.is_some() {
        opts.device = args.gpu.clone();
    }
    Ok(Gpu::new(&opts)?)
}

/// Reports validation messages; an error if any were counted.
pub fn finish(gpu: Gpu) -> Result<()> {
    let rep = gpu.validation_report();
    drop(gpu);
    if rep.enabled {
        errln!(
            "validation: {} errors, {} warnings, {} performance warnings",
            rep.errors,
            rep.warnings,
            rep.performance_warnings
        );
        if !rep.is_clean() {
            bail!("validation reported problems");
        }
    }
    Ok(())
}

pub fn write_json<T: serde::Serialize>(p: &Path, v: &T) -> Result<()> {
    let text = serde_json::to_string_pretty(v)?;
    crate::output::write_atomic(p, |tmp| Ok(std::fs::write(tmp, &text)?))
        .with_context(|| format!("{}: cannot write JSON", p.display()))?;
    outln!("wrote {}", p.display());
    Ok(())
}

#[derive(Subcommand)]
pub enum Cmd {
    /// Render a scene (default: the built-in scene) to PNG or EXR.
    Render(render::RenderArgs),
    /// Memory profile of the brick pool and every device allocation after one frame.
    Mem(mem::MemArgs),
    /// Speed against error: step sweep with per-pass timings and error vs the CPU reference.
    Bench(bench::BenchArgs),
    /// Render a scene with the CPU reference renderer (f64, fine steps) to PNG or EXR.
    Reference(reference::ReferenceArgs),
    /// Measure volume storage on this device: storage buffer + trilinear by
    /// hand (rtvg's choice) vs sampled 3D image + sampler trilinear (u8 volumes).
    BenchStorage(bench_storage::BenchStorageArgs),
    /// Tri-cubic B-spline value, gradient and Hessian on this device by three
    /// constructions (64 taps; 8-trilinear-fetch construction by hand and
    /// through the sampler): speed and error against the CPU twin.
    BenchCubic(bench_cubic::BenchCubicArgs),
    /// The scene as rtvg resolves it (volume, value map, TF control points in
    /// data units, camera, light, render settings) as JSON.
    Scene(scene::SceneArgs),
    /// Print a volume's dims, type, spacing, value range and histogram.
    Info(info::InfoArgs),
    /// List Vulkan devices and whether rtvg can use them.
    Devices,
    /// Convert a volume: OUT.rtvgb bricks it into a cache in one streaming pass
    /// (memory stays bounded; renders out of core, loads instantly); OUT.nrrd
    /// writes gzip NRRD.
    Convert(convert::ConvertArgs),
}

/// The command-line reference as Markdown (`docs/cli.md`): every command's
/// `--help`, as clap renders it from the definitions above, at a fixed
/// width. A unit test fails when the page drifts from the code.
pub fn reference_markdown() -> String {
    use clap::CommandFactory;
    let mut root = Cli::command().term_width(100).max_term_width(100);
    root.build();
    let mut md = String::from(
        "[README](../README.md) · [all pages](README.md)\n\n\
         # Command-line reference\n\n\
         Generated from the code (`rtvg::cli::reference_markdown`, clap's `--help`\n\
         of every command); `RTVG_BLESS=1 cargo test --release --lib cli_reference`\n\
         rewrites it, and the same test fails when it drifts. What the options do\n\
         in depth: [using.md](using.md).\n\n",
    );
    let mut section = |title: &str, cmd: &mut clap::Command| {
        md.push_str(&format!(
            "## {title}\n\n```text\n{}\n```\n\n",
            cmd.render_long_help().to_string().trim_end()
        ));
    };
    section("rtvg", &mut root.clone());
    let names: Vec<String> = root
        .get_subcommands()
        .map(|c| c.get_name().to_string())
        .filter(|n| n != "help")
        .collect();
    for n in names {
        let mut sub = root
            .find_subcommand_mut(&n)
            .expect("a listed subcommand")
            .clone();
        section(&format!("rtvg {n}"), &mut sub);
    }
    md
}

#[cfg(test)]
mod reference_tests {
    /// docs/cli.md is what the code says (`RTVG_BLESS=1` rewrites it).
    #[test]
    fn cli_reference_is_current() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/cli.md");
        let want = super::reference_markdown();
        if std::env::var_os("RTVG_BLESS").is_some() {
            std::fs::write(&path, &want).unwrap();
        }
        let have = std::fs::read_to_string(&path).unwrap_or_default();
        assert!(
            have == want,
            "docs/cli.md differs from the command line's definitions: run \
             `RTVG_BLESS=1 cargo test --release --lib cli_reference` and commit it"
        );
    }
}
