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
    crate::output::check_image_path(&output)?;
    let inputs: Vec<&Path> = scene.iter().map(|p| p.as_path()).collect();
    crate::output::check_output(&output, &inputs)?;
    if let Some(p) = &mem_report {
        crate::output::check_output(p, &inputs)?;
    }
    if let Some(p) = &aov {
        if p.extension()
            .and_then(|e| e.to_str())
            .map(|e| e.to_ascii_lowercase())
            != Some("exr".into())
        {
            bail!("--aov {}: the AOV image is an EXR (.exr)", p.display());
        }
        crate::output::check_output(p, &inputs)?;
        if p == &output {
            bail!("--aov {}: the same file as --output", p.display());
        }
    }
    let mut scene = load_scene(scene.as_deref(), &over)?;
    if aov.is_some() {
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
    }
    let gpu = gpu_from(&gpu_args)?;
    let t0 = Instant::now();
    let out = {
        let mut r = Renderer::with_options(&gpu, &scene.volume, &over.renderer(&scene.settings))?;
        let upload_ms = t0.elapsed().as_secs_f64() * 1e3;
        let frame = crate::model::Frame {
            readback_aov: aov.is_some(),
            ..scene.frame(&scene.camera, &scene.settings)
        };
        let shadows = scene.settings.scattering.as_ref().map(|sc| sc.shadows);
        let pb = spinner(
            if matches!(shadows, Some(crate::model::scatter::Shadows::Volume { .. })) {
                "rendering (first frame compiles pipelines and computes the shadow volume)"
            } else if matches!(shadows, Some(crate::model::scatter::Shadows::Deep { .. })) {
                "rendering (first frame compiles pipelines and builds the deep shadow map)"
            } else {
                "rendering (first frame compiles pipelines)"
            },
        );
        let first = r.render(&frame)?;
        pb.finish_and_clear();
        // A second frame shows the steady-state time (pipelines
        // compiled); out of core, frames go on until the working set
        // has converged for this view.
        let converged =
            |o: &crate::render::FrameOutput| o.feedback.map(|f| f.converged()).unwrap_or(true);
        let mut frames = 1;
        let pipelined = if r.frames_in_flight() > 1 {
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
            last
        } else {
            None
        };
        // The steady frame: out of core, once the working set converged
        // for this view; with a curvature flow, once its history did.
        let deferred = crate::model::FramePlan::of(&scene.settings, false, false).deferred();
        let flow = scene.settings.style.curvature_flow.filter(|_| deferred);
        // 64 frames for the working set, and what the flow needs.
        let cap = flow.map_or(64, |fl| 64.max(fl.frames_to_converge() + 2));
        let second = match pipelined {
            Some(out) if converged(&out) && flow.is_none() => out,
            _ => {
                let bar = Bar::new(
                    "converging (frames: out of core, curvature flow)",
                    cap as u64,
                );
                let c = r.render_converged(&frame, cap - frames.min(cap - 1), |n, _| {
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
        if let Some((lay, _)) = r.shadow_volume() {
            outln!(
                "  shadow volume: {} slots x {}^3 points (every {} voxels) x {} light(s){} = {:.2} MiB, computed in the first frame and reused by camera moves",
                lay.slots,
                lay.edge,
                lay.cell,
                lay.lights,
                if lay.mesh {
                    " x (optical depth, mesh visibility)"
                } else {
                    ""
                },
                lay.pool_bytes() as f64 / (1 << 20) as f64
            );
        }
        if let Some(g) = r.half_angle() {
            outln!(
                "  half-angle slicing: {} slices {:.3} apart ({}), light buffer {}x{} texels of {:.3} = {:.2} MiB{}",
                g.slices,
                g.d,
                if g.front_to_back { "front to back" } else { "back to front" },
                g.width,
                g.height,
                g.texel,
                g.light_bytes() as f64 / (1 << 20) as f64,
                match (g.multiple.is_some(), g.mesh_start.is_some()) {
                    (true, true) =>
                        " (+ 2 indirect-light buffers of 4x that, + the meshes' first hits, as large)",
                    (true, false) => " (+ 2 indirect-light buffers of 4x that)",
                    (false, true) => " (+ the meshes' first hits, as large)",
                    (false, false) => "",
                }
            );
        }
        if let Some(d) = r.deep_shadow_map() {
            outln!(
                "  deep shadow map: {} face(s) of {}^2 texels, {} of {} tiles of {}^2 built, {} node bricks of {} nodes per texel ({:.2} layers per tile), epsilon {}{} = {:.2} MiB nodes + {:.2} MiB index, built in {:.1} ms over {} layer passes and reused by camera moves",
                d.faces,
                d.resolution,
                d.tiles_built,
                d.tiles,
                d.tile,
                d.bricks_used,
                d.nodes_per_layer,
                d.mean_layers(),
                d.epsilon,
                if d.epsilon > d.epsilon_asked {
                    format!(
                        " (raised from {}: the budget refused {} bricks)",
                        d.epsilon_asked, d.refused
                    )
                } else {
                    String::new()
                },
                d.node_bytes as f64 / (1 << 20) as f64,
                d.index_bytes as f64 / (1 << 20) as f64,
                d.build_ms,
                d.layer_passes
            );
            if d.ray_setup {
                outln!(
                    "  deep shadow map's light rays: from the active bricks' faces, rasterized into each face in {:.1} ms ({:.2} MiB during the build)",
                    d.setup_ms,
                    d.setup_bytes as f64 / (1 << 20) as f64
                );
            }
            for g in &d.indirect {
                outln!(
                    "  deep shadow map's indirect light (multiple scattering) of light {}: {}x{} texels x {} slices = {:.2} MiB in the node pool",
                    g.light + 1,
                    g.n,
                    g.n,
                    g.slices,
                    g.bytes as f64 / (1 << 20) as f64
                );
            }
        }
        if let Some((nodes, tris)) = r.occluders() {
            outln!(
                "  mesh occluders: {} triangles in {} hierarchy nodes = {:.2} MiB (the meshes cast shadows into the volume)",
                tris,
                nodes,
                r.occluder_bytes() as f64 / (1 << 20) as f64
            );
        }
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
