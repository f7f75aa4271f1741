//! `rtvg bench`: Speed against error: step sweep with per-pass timings and error vs the CPU reference.

#[allow(unused_imports)]
use super::*;

#[derive(Args)]
pub struct BenchArgs {
    /// A scene file (.toml) or a volume file alone (default: the built-in scene).
    pub scene: Option<PathBuf>,
    /// The whole sweep: steps 0.25,0.5,1,2, 8 timed frames after 2 warm-up
    /// frames, with the plain (no skipping) and pre-integrated rows. The
    /// default is a quick look (about a minute on 2 CPU cores with
    /// lavapipe): steps 0.5,1, 4 frames after 1 warm-up, skipping rows only.
    #[arg(long)]
    pub full: bool,
    /// Step sizes in voxels, comma-separated (default 0.5,1; with --full
    /// 0.25,0.5,1,2).
    #[arg(long, value_delimiter = ',')]
    pub steps: Vec<f64>,
    /// Timed frames per configuration, after warm-up (default 4; with
    /// --full 8).
    #[arg(long)]
    pub frames: Option<usize>,
    /// Warm-up frames per configuration (default 1; with --full 2).
    #[arg(long)]
    pub warmup: Option<usize>,
    /// Add the pre-integrated rows (on with --full).
    #[arg(long)]
    pub preint: bool,
    /// Skip the pre-integrated rows (with --full).
    #[arg(long)]
    pub no_preint: bool,
    /// Add the plain (no empty-space skipping) comparison rows (on with
    /// --full).
    #[arg(long)]
    pub plain: bool,
    /// Reference step in voxels.
    #[arg(long, default_value_t = 1.0 / 16.0)]
    pub ref_step: f64,
    /// Reference at every N-th pixel (default: about 128 x 128 reference pixels).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..))]
    pub ref_stride: Option<u32>,
    /// Reference field: trilinear (the voxels) or analytic (generated volumes only).
    #[arg(long, default_value = "trilinear")]
    pub ref_field: String,
    /// Timing only: skip the CPU reference and the error columns.
    #[arg(long)]
    pub no_error: bool,
    /// Skip the plain (no empty-space skipping) comparison rows (with
    /// --full).
    #[arg(long)]
    pub no_plain: bool,
    /// Write the table as CSV here.
    #[arg(long)]
    pub csv: Option<PathBuf>,
    /// Write the report as JSON here.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Also write the memory report (JSON) here.
    #[arg(long)]
    pub mem_report: Option<PathBuf>,
    /// Volume illumination with a shadow volume: lattice spacings to
    /// sweep (voxels, powers of two, comma-separated; default: the scene's
    /// shadow_cell).
    #[arg(long, value_delimiter = ',')]
    pub shadow_cells: Vec<u32>,
    /// Volume illumination through deep shadow maps: epsilons to sweep
    /// (comma-separated; default: the scene's dsm_epsilon).
    #[arg(long, value_delimiter = ',')]
    pub dsm_epsilons: Vec<f64>,
    /// Deep shadow map resolutions to sweep (texels per side,
    /// comma-separated; default: the scene's dsm_resolution).
    #[arg(long, value_delimiter = ',')]
    pub dsm_resolutions: Vec<u32>,
    /// Deep shadow map tile sizes to sweep (texels per tile edge, powers
    /// of two, comma-separated; default: the scene's dsm_tile).
    #[arg(long, value_delimiter = ',')]
    pub dsm_tiles: Vec<u32>,
    #[command(flatten)]
    pub over: Overrides,
}

pub fn run(gpu_args: &GpuArgs, args: BenchArgs) -> Result<()> {
    let BenchArgs {
        scene,
        full,
        steps,
        frames,
        warmup,
        preint,
        no_preint,
        plain,
        ref_step,
        ref_stride,
        ref_field,
        no_error,
        no_plain,
        csv,
        json,
        mem_report,
        shadow_cells,
        dsm_epsilons,
        dsm_resolutions,
        dsm_tiles,
        over,
    } = args;
    let steps = match (steps.is_empty(), full) {
        (false, _) => steps,
        (true, false) => vec![0.5, 1.0],
        (true, true) => vec![0.25, 0.5, 1.0, 2.0],
    };
    let frames = frames.unwrap_or(if full { 8 } else { 4 });
    let warmup = warmup.unwrap_or(if full { 2 } else { 1 });
    if preint && no_preint {
        bail!("--preint and --no-preint: choose one");
    }
    if plain && no_plain {
        bail!("--plain and --no-plain: choose one");
    }
    let with_preint = preint || (full && !no_preint);
    let with_plain = plain || (full && !no_plain);
    if let Some(bad) = shadow_cells
        .iter()
        .find(|c| !(c.is_power_of_two() && **c <= 64))
    {
        bail!("--shadow-cells: {bad} must be a power of two in 1..=64 voxels");
    }
    // Counts that scale the run time, bounded before any work.
    if frames > 10_000 || warmup > 10_000 || steps.len() > 64 {
        bail!("--frames and --warmup must be at most 10000 and --steps at most 64 values");
    }
    if let Some(bad) = steps.iter().find(|s| !(s.is_finite() && **s >= 1e-3)) {
        bail!("--steps: {bad} must be a finite number >= 0.001 voxels");
    }
    let inputs: Vec<&Path> = scene.iter().map(|p| p.as_path()).collect();
    for p in csv.iter().chain(&json).chain(&mem_report) {
        crate::output::check_output(p, &inputs)?;
    }
    let scene = load_scene(scene.as_deref(), &over)?;
    for &s in &steps {
        crate::model::check_step_fits(s, &scene.volume)
            .map_err(|e| anyhow::anyhow!("--steps: {e}"))?;
    }
    let outs: Vec<&Path> = csv
        .iter()
        .chain(&json)
        .chain(&mem_report)
        .map(|p| p.as_path())
        .collect();
    check_scene_outputs(&scene, &outs)?;
    if !shadow_cells.is_empty()
        && !matches!(
            scene.settings.scattering.as_ref().map(|sc| sc.shadows),
            Some(crate::model::scatter::Shadows::Volume { .. })
        )
    {
        bail!("--shadow-cells: the scene has no shadow volume ([scattering] shadows = \"volume\")");
    }
    let dsm = match scene.settings.scattering.as_ref().map(|sc| sc.shadows) {
        Some(crate::model::scatter::Shadows::Deep {
            epsilon,
            resolution,
            tile,
            ..
        }) => {
            let es = if dsm_epsilons.is_empty() { vec![epsilon] } else { dsm_epsilons };
            let rs = if dsm_resolutions.is_empty() { vec![resolution] } else { dsm_resolutions };
            let ts = if dsm_tiles.is_empty() { vec![tile] } else { dsm_tiles };
            if es.len() * rs.len() * ts.len() > 64 {
                bail!("--dsm-epsilons x --dsm-resolutions x --dsm-tiles: at most 64 combinations");
            }
            let mut v = Vec::new();
            for &t in &ts {
                for &r in &rs {
                    for &e in &es {
                        let mut sc = scene.settings.scattering.clone().unwrap();
                        if let crate::model::scatter::Shadows::Deep {
                            epsilon,
                            resolution,
                            tile,
                            ..
                        } = &mut sc.shadows
                        {
                            *epsilon = e;
                            *resolution = r;
                            *tile = t;
                        }
                        sc.validate().map_err(|err| {
                            anyhow::anyhow!(
                                "--dsm-epsilons {e} / --dsm-resolutions {r} / --dsm-tiles {t}: {err}"
                            )
                        })?;
                        v.push((e, r, t));
                    }
                }
            }
            v
        }
        _ if !dsm_epsilons.is_empty() || !dsm_resolutions.is_empty() || !dsm_tiles.is_empty() => bail!(
            "--dsm-epsilons, --dsm-resolutions, --dsm-tiles: the scene has no deep shadow map ([scattering] shadows = \"deep\", or --shadows deep)"
        ),
        _ => Vec::new(),
    };
    if steps.is_empty() || steps.iter().any(|s| !(*s >= 1e-3)) {
        bail!("--steps must be positive numbers (voxels)");
    }
    let field = match ref_field.as_str() {
        "trilinear" => FieldSource::Trilinear,
        "analytic" => FieldSource::Analytic,
        f => bail!("--ref-field '{f}': use trilinear or analytic"),
    };
    // The curvature flow's reference runs over the whole image.
    let flow = scene.settings.style.curvature_flow.is_some();
    if flow && ref_stride.is_some_and(|s| s != 1) {
        bail!("--ref-stride: the curvature flow's reference needs every pixel (stride 1)");
    }
    let stride = if flow {
        1
    } else {
        ref_stride.unwrap_or((scene.settings.width.max(scene.settings.height) / 128).max(1))
    };
    let opts = BenchOptions {
        steps,
        frames: frames.max(1),
        warmup,
        // Pre-integrated tables hold TF colours, not scattered light.
        preintegrated: with_preint
            && scene.settings.blend == BlendMode::Dvr
            && scene.settings.scattering.is_none(),
        shadow_cells,
        dsm,
        reference: ReferenceOptions {
            step: ref_step,
            field,
            stride,
            ..Default::default()
        },
        no_error,
        compare_plain: with_plain,
        renderer: over.renderer(&scene.settings),
        mem_report: mem_report.is_some(),
        ..Default::default()
    };
    let gpu = gpu_from(&gpu_args)?;
    struct Bars {
        reference: Bar,
        configs: Bar,
    }
    impl benchmarks::Progress for Bars {
        fn reference_rows(&self, done: u32, total: u32) {
            self.reference.set(done as u64, total as u64);
        }
        fn config(&self, done: usize, total: usize, _label: &str) {
            self.reference.finish();
            self.configs.set(done as u64, total as u64);
        }
    }
    let bars = Bars {
        reference: Bar::new("CPU reference rows", 1),
        configs: Bar::new("configurations", 1),
    };
    let report = benchmarks::run(&gpu, &scene, &opts, &bars)?;
    bars.configs.finish();
    out!("{}", report.table());
    if let Some(p) = csv {
        let text = report.csv();
        crate::output::write_atomic(&p, |tmp| Ok(std::fs::write(tmp, &text)?))
            .with_context(|| format!("{}: cannot write CSV", p.display()))?;
        outln!("wrote {}", p.display());
    }
    if let Some(p) = json {
        write_json(&p, &report)?;
    }
    if let (Some(p), Some(m)) = (mem_report, &report.memory) {
        write_json(&p, m)?;
    }
    finish(gpu)
}
