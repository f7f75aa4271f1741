//! `rtvg mem`: Memory profile of the brick pool and every device allocation after one frame.

#[allow(unused_imports)]
use super::*;

#[derive(Args)]
pub struct MemArgs {
    /// A scene file (.toml) or a volume file alone (default: the built-in scene).
    pub scene: Option<PathBuf>,
    /// Write the report as JSON here.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Also orbit the camera through N frames (360/N degrees each) and
    /// record occupancy and uploads per frame.
    #[arg(long, default_value_t = 0)]
    pub path: usize,
    /// Draw the camera path's occupancy and uploads into this PNG.
    #[arg(long)]
    pub plot: Option<PathBuf>,
    /// Also turn the lights through N positions (360/N degrees each about
    /// the volume's vertical axis) and record the deep shadow map each
    /// builds (scenes with shadows = "deep").
    #[arg(long, default_value_t = 0)]
    pub light_path: usize,
    /// Draw the light path's deep shadow maps (bricks, tiles, MiB,
    /// layers, build ms) into this PNG.
    #[arg(long)]
    pub light_plot: Option<PathBuf>,
    #[command(flatten)]
    pub over: Overrides,
}

pub fn run(gpu_args: &GpuArgs, args: MemArgs) -> Result<()> {
    let MemArgs {
        scene,
        json,
        path,
        plot,
        light_path,
        light_plot,
        over,
    } = args;
    if plot.is_some() && path == 0 {
        bail!("--plot needs --path N (frames of the camera path)");
    }
    if light_plot.is_some() && light_path == 0 {
        bail!("--light-plot needs --light-path N (light positions)");
    }
    if path > 100_000 || light_path > 100_000 {
        bail!("--path and --light-path take at most 100000 frames");
    }
    let inputs: Vec<&Path> = scene.iter().map(|p| p.as_path()).collect();
    for p in json.iter().chain(&plot).chain(&light_plot) {
        crate::output::check_output(p, &inputs)?;
    }
    let scene = load_scene(scene.as_deref(), &over)?;
    let outs: Vec<&Path> = json
        .iter()
        .chain(&plot)
        .chain(&light_plot)
        .map(|p| p.as_path())
        .collect();
    check_scene_outputs(&scene, &outs)?;
    if light_path > 0
        && !matches!(
            scene.settings.scattering.as_ref().map(|sc| sc.shadows),
            Some(crate::model::scatter::Shadows::Deep { .. })
        )
    {
        bail!(
            "--light-path: {} has no deep shadow map ([scattering] shadows = \"deep\", or --shadows deep)",
            scene.name
        );
    }
    let gpu = gpu_from(&gpu_args)?;
    {
        let mut r = Renderer::with_options(&gpu, &scene.volume, &over.renderer(&scene.settings))?;
        let pb = spinner("rendering one frame");
        r.render(&scene.frame(&scene.camera, &scene.settings))?;
        pb.finish_and_clear();
        let mut rep = r.mem_report();
        if path > 0 {
            let bar = Bar::new("camera path", path as u64);
            for i in 0..path {
                let az = 360.0 * i as f64 / path as f64;
                let cam = scene.orbited(az);
                let before = r.residency.uploaded_bytes;
                let ev = r.residency.evictions();
                let out = r.render(&scene.frame(&cam, &scene.settings))?;
                rep.path.push(crate::residency::PathFrame::new(
                    &r.residency,
                    i,
                    az,
                    r.residency.uploaded_bytes - before,
                    (r.residency.evictions() - ev) as usize,
                    out.frame_ms,
                ));
                bar.inc();
            }
            bar.finish();
            let up: Vec<u64> = rep.path.iter().map(|f| f.uploaded_bytes).collect();
            outln!(
                    "camera path of {path} frames: uploads {:.2} MiB total, max {:.2} MiB in one frame, {} evictions",
                    up.iter().sum::<u64>() as f64 / (1 << 20) as f64,
                    up.iter().max().copied().unwrap_or(0) as f64 / (1 << 20) as f64,
                    rep.path.iter().map(|f| f.evicted).sum::<usize>()
                );
        }
        if light_path > 0 {
            let bar = Bar::new("light path", light_path as u64);
            for i in 0..light_path {
                let deg = 360.0 * i as f64 / light_path as f64;
                let mut s = scene.settings.clone();
                crate::bench::turn_lights(&mut s, deg);
                r.render(&scene.frame(&scene.camera, &s))?;
                if let Some(d) = r.deep_shadow_map() {
                    rep.light_path.push(crate::residency::LightPathFrame {
                        index: i,
                        degrees: deg,
                        tiles_built: d.tiles_built,
                        bricks_used: d.bricks_used,
                        node_bytes: d.node_bytes,
                        mean_layers: d.mean_layers(),
                        epsilon: d.epsilon,
                        refused: d.refused,
                        build_ms: d.build_ms,
                    });
                }
                bar.inc();
            }
            bar.finish();
            let lp = &rep.light_path;
            let most = lp.iter().map(|f| f.node_bytes).max().unwrap_or(0);
            let least = lp.iter().map(|f| f.node_bytes).min().unwrap_or(0);
            let mut ms: Vec<f64> = lp.iter().map(|f| f.build_ms).collect();
            ms.sort_by(f64::total_cmp);
            outln!(
                "light path of {light_path} positions: deep shadow map {:.2} to {:.2} MiB of node bricks, {} to {} tiles built, build {:.1} ms median, epsilon raised at {} positions",
                least as f64 / (1 << 20) as f64,
                most as f64 / (1 << 20) as f64,
                lp.iter().map(|f| f.tiles_built).min().unwrap_or(0),
                lp.iter().map(|f| f.tiles_built).max().unwrap_or(0),
                ms.get(ms.len() / 2).copied().unwrap_or(0.0),
                lp.iter().filter(|f| f.refused > 0).count()
            );
        }
        if let Some(p) = &light_plot {
            crate::output::write_atomic(p, |tmp| Ok(rep.plot_light_path(tmp)?))
                .with_context(|| format!("{}: cannot write the plot", p.display()))?;
            outln!("wrote {}", p.display());
        }
        if let Some(p) = &plot {
            crate::output::write_atomic(p, |tmp| Ok(rep.plot(tmp)?))
                .with_context(|| format!("{}: cannot write the plot", p.display()))?;
            outln!("wrote {}", p.display());
        }
        out!("{}", rep.text());
        if let Some(p) = json {
            write_json(&p, &rep)?;
        }
    }
    finish(gpu)
}
