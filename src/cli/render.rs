//! `rtvg render`: Render a scene (default: the built-in scene) to PNG or EXR.

#[allow(unused_imports)]
use super::*;

#[derive(Args)]
pub struct RenderArgs {
    /// A scene file (.toml) or a volume file alone (default: the built-in scene).
    pub scene: Option<PathBuf>,
    /// Output image (.png 8-bit sRGB, .exr linear float).
    #[arg(short, long, default_value = "rtvg.png")]
    pub output: PathBuf,
    /// Also write the memory report (JSON) here.
    #[arg(long)]
    pub mem_report: Option<PathBuf>,
    /// Also write the isosurface's deferred images as a multi-channel EXR
    /// (needs --blend iso; implies --iso-shading deferred): hit.X/Y/Z
    /// (world), Z (eye distance, inf where no hit), hit.side (+1 / -1 / 0),
    /// N.X/Y/Z (outward unit normal), k1, k2 (principal curvatures per
    /// world unit, k1 >= k2, convex positive), dir1.X/Y/Z and dir2.X/Y/Z
    /// (principal directions).
    #[arg(long)]
    pub aov: Option<PathBuf>,
    #[command(flatten)]
    pub over: Overrides,
}

pub fn run(gpu_args: &GpuArgs, args: RenderArgs) -> Result<()> {
    let RenderArgs {
        scene,
        output,
        mem_report,
        aov,
        over,
    } = args;
    // Outputs are checked before any work (and are never the inputs).
    let inputs: Vec<&Path> = scene.iter().map(|p| p.as_path()).collect();
    check_outputs(&output, mem_report.as_deref(), aov.as_deref(), &inputs)?;
    let mut scene = load_scene(scene.as_deref(), &over)?;
    let outs: Vec<&Path> = std::iter::once(output.as_path())
        .chain(mem_report.as_deref())
        .chain(aov.as_deref())
        .collect();
    check_scene_outputs(&scene, &outs)?;
    if aov.is_some() {
        deferred_for_aov(&mut scene)?;
    }
    let gpu = gpu_from(gpu_args)?;
    let t0 = Instant::now();
    let out = {
        let mut r = Renderer::with_options(&gpu, &scene.volume, &over.renderer(&scene.settings))?;
        let upload_ms = t0.elapsed().as_secs_f64() * 1e3;
        let frame = crate::model::Frame {
            readback_aov: aov.is_some(),
            ..scene.frame(&scene.camera, &scene.settings)
        };
        let (first, second, frames) = steady_frame(&mut r, &frame)?;
        outln!(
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
        report(&gpu, &r, &second, frames);
        if let Some(p) = &mem_report {
            write_json(p, &r.mem_report())?;
        }
        second
    };
    crate::output::write_image(&output, &out, scene.settings.background)?;
    outln!("wrote {}", output.display());
    if let Some(p) = &aov {
        let a = out
            .aov
            .as_ref()
            .expect("a deferred frame with readback_aov");
        let s = crate::output::write_aov_exr(p, a, out.width, out.height, scene.camera.eye)?;
        outln!("wrote {} ({s})", p.display());
    }
    finish(gpu)
}

/// The image, the memory report and the AOV file: valid names, none of
/// them an input, the AOV an EXR apart from the image.
fn check_outputs(
    output: &Path,
    mem_report: Option<&Path>,
    aov: Option<&Path>,
    inputs: &[&Path],
) -> Result<()> {
    crate::output::check_image_path(output)?;
    crate::output::check_output(output, inputs)?;
    if let Some(p) = mem_report {
        crate::output::check_output(p, inputs)?;
    }
    if let Some(p) = aov {
        if p.extension()
            .and_then(|e| e.to_str())
            .map(|e| e.to_ascii_lowercase())
            != Some("exr".into())
        {
            bail!("--aov {}: the AOV image is an EXR (.exr)", p.display());
        }
        crate::output::check_output(p, inputs)?;
        if p == output {
            bail!("--aov {}: the same file as --output", p.display());
        }
    }
    Ok(())
}

/// `--aov` reads the deferred isosurface pipeline's images.
fn deferred_for_aov(scene: &mut Scene) -> Result<()> {
    if scene.settings.blend != BlendMode::Iso {
        bail!(
            "--aov: the AOV images are the isosurface mode's (blend = \"iso\", or --blend iso); this scene uses blend = \"{}\"",
            format!("{:?}", scene.settings.blend).to_lowercase()
        );
    }
    if scene.settings.iso_shading != crate::model::IsoShading::Deferred {
        errln!("rtvg: note: --aov: the isosurface is shaded by the deferred pipeline (iso_shading = \"deferred\")");
        scene.settings.iso_shading = crate::model::IsoShading::Deferred;
    }
    Ok(())
}

/// The first frame (pipelines compiled, light structures built), then the
/// steady one: frames in flight until one comes back converged (out of
/// core: the working set for this view), then single frames until the
/// working set and a curvature flow's history have converged. Returns
/// both and the number of frames rendered.
fn steady_frame(
    r: &mut Renderer,
    frame: &crate::model::Frame,
) -> Result<(
    crate::render::FrameOutput,
    crate::render::FrameOutput,
    usize,
)> {
    let plan = crate::model::FramePlan::of(frame.settings, false, false);
    let shadows = match &plan.light {
        crate::model::plan::Light::Scattering(sc) => Some(sc.shadows),
        _ => None,
    };
    use crate::model::plan::ShadowMethod;
    let pb = spinner(match shadows {
        Some(ShadowMethod::ShadowVolume) => {
            "rendering (first frame compiles pipelines and computes the shadow volume)"
        }
        Some(ShadowMethod::DeepShadowMap) => {
            "rendering (first frame compiles pipelines and builds the deep shadow map)"
        }
        _ => "rendering (first frame compiles pipelines)",
    });
    let first = r.render(frame)?;
    pb.finish_and_clear();
    let converged =
        |o: &crate::render::FrameOutput| o.feedback.map(|f| f.converged()).unwrap_or(true);
    let mut frames = 1;
    let pipelined = if r.frames_in_flight() > 1 {
        // The frames still in flight when one comes back converged hold
        // the final state.
        let mut last = None;
        while frames < 64 {
            if let Some(out) = r.render_pipelined(frame)? {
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
        last
    } else {
        None
    };
    let flow = frame
        .settings
        .style
        .curvature_flow
        .filter(|_| plan.deferred());
    // 64 frames for the working set, and what the flow needs.
    let cap = flow.map_or(64, |fl| 64.max(fl.frames_to_converge() + 2));
    let second = match pipelined {
        Some(out) if converged(&out) && flow.is_none() => out,
        _ => {
            let bar = Bar::new(
                "converging (frames: out of core, curvature flow)",
                cap as u64,
            );
            let c = r.render_converged(frame, cap - frames.min(cap - 1), |n, _| {
                bar.set((frames + n) as u64, cap as u64)
            })?;
            bar.finish();
            frames += c.frames;
            c.output
        }
    };
    if let Some(fl) = flow {
        let per = fl.iterations_per_frame();
        outln!(
            "curvature flow: converged after {} iterations ({} frames of {per}; within {:.1e} of the steady texture: (1 - {})^{} <= 1/1024)",
            r.flow_iterations(),
            r.flow_iterations() / per,
            (1.0 - fl.blend).powi(r.flow_iterations() as i32),
            fl.blend,
            r.flow_iterations()
        );
    }
    Ok((first, second, frames))
}

/// What the steady frame took: out-of-core convergence, the plan, per-pass
/// GPU times, pipelines, bricks and what each feature holds.
fn report(gpu: &Gpu, r: &Renderer, second: &crate::render::FrameOutput, frames: usize) {
    if let Some(note) = r.residency.pool_note() {
        errln!("rtvg: note: {note}");
    }
    if let Some(fb) = second.feedback {
        if fb.converged() {
            outln!(
                "out of core: {} frames to converge, {:.2} MiB uploaded",
                frames - 1,
                r.residency.uploaded_bytes as f64 / (1 << 20) as f64
            );
            if let Some(note) = r.residency.coarsening_note(&fb) {
                errln!("rtvg: note: {note}");
            }
        } else {
            errln!(
                "rtvg: warning: out of core, not converged after {frames} frames: {} requested bricks still missing, {} uploaded by the last frame; the image is coarser than the view asks for (raise --brick-budget)",
                fb.missing, fb.uploaded_bricks
            );
        }
    }
    if let Some(p) = r.plan() {
        outln!("  plan: {}", p.summary());
    }
    for (n, t) in &second.gpu_ms {
        outln!("  gpu {n}: {t:.2} ms");
    }
    let ps = gpu.pipeline_stats();
    outln!(
        "  pipelines: {} created in {:.1} ms, {} reused; driver pipeline cache loaded: {} bytes",
        ps.created,
        ps.create_seconds * 1e3,
        ps.reused,
        ps.disk_bytes_loaded
    );
    let c = r.residency.classification;
    outln!(
        "  bricks: {} virtual, {} active, {} empty, {} constant, {} resident at level {}",
        c.bricks,
        c.active,
        c.empty,
        c.constant,
        c.resident,
        c.level
    );
    for line in r.describe() {
        outln!("  {line}");
    }
}
