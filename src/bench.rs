//! `rtvg bench`: speed against error. For each step size (and with and
//! without pre-integration) it renders warm-up frames, then N frames with a
//! slowly orbiting camera, and reports per-pass and per-frame milliseconds,
//! samples per second and the error of the first camera's frame against the
//! CPU reference.

pub mod cubic;
pub mod dsm;
mod kernel;
pub mod phase;
mod storage;

pub use dsm::DsmRow;
pub(crate) use kernel::{read_vec4s, BenchKernel};
pub use storage::{
    storage_bench, StorageBenchParams, StorageBenchRow, STORAGE_BENCH_BINDINGS,
    STORAGE_BENCH_PARAMS,
};

use crate::gpu::{Gpu, GpuResult};
use crate::model::Frame;
use crate::reference::{self, compare, FieldSource, ImageError, ReferenceOptions};
use crate::render::{Renderer, RendererOptions};
use crate::residency::{Classification, MemReport};
use crate::scene::Scene;

#[derive(Clone, Debug)]
pub struct BenchOptions {
    pub steps: Vec<f64>,
    pub frames: usize,
    pub warmup: usize,
    /// Also run every step with the pre-integrated table.
    pub preintegrated: bool,
    pub reference: ReferenceOptions,
    /// Degrees the camera turns per frame.
    pub orbit_per_frame: f64,
    /// Skip the CPU reference (timing only; the error columns are NaN).
    pub no_error: bool,
    pub renderer: RendererOptions,
    /// Keep the memory report of the last configuration.
    pub mem_report: bool,
    /// Also run every configuration without empty-space skipping (the
    /// plain bounding-box ray caster) for the side-by-side comparison.
    pub compare_plain: bool,
    /// Volume illumination with a shadow volume: lattice spacings (voxels)
    /// to sweep; empty: the scene's.
    pub shadow_cells: Vec<u32>,
    /// Volume illumination through deep shadow maps: (epsilon,
    /// resolution, tile) triples to sweep (default: the scene's).
    pub dsm: Vec<(f64, u32, u32)>,
}

impl Default for BenchOptions {
    fn default() -> Self {
        BenchOptions {
            steps: vec![0.25, 0.5, 1.0, 2.0],
            frames: 8,
            warmup: 2,
            preintegrated: true,
            reference: ReferenceOptions::default(),
            orbit_per_frame: 0.5,
            no_error: false,
            renderer: RendererOptions::default(),
            mem_report: false,
            compare_plain: true,
            shadow_cells: Vec::new(),
            dsm: Vec::new(),
        }
    }
}

#[derive(Clone, Debug, serde::Serialize)]
pub struct BenchRow {
    pub step: f64,
    pub preintegrated: bool,
    /// Empty-space skipping on (false: plain bounding-box ray casting).
    pub skipping: bool,
    /// Samples the plain ray caster takes per sample taken here (1 = no gain).
    pub effective_per_taken: f64,
    pub frame_ms: f64,
    /// The mesh pass (0 without meshes).
    pub geometry_ms: f64,
    pub raysetup_ms: f64,
    pub raycast_ms: f64,
    /// Blend over the geometry (with meshes) and tone map.
    pub tonemap_ms: f64,
    pub readback_ms: f64,
    /// Deferred isosurface frames: the curvature and shading passes (the
    /// intersection pass is `raycast_ms`).
    pub deferred_ms: Option<(f64, f64)>,
    /// Deferred isosurfaces with curvature flow: the flow pass's
    /// iterations per frame (all of them, ms).
    pub flow_ms: Option<f64>,
    /// Deferred isosurface frames: hit, normal and curvature against the
    /// reference's f64 hit and tri-cubic curvature there.
    pub iso_errors: Option<IsoErrors>,
    /// GPU timestamps of the same passes (real GPUs; lavapipe's read ~0 for compute).
    pub gpu_raycast_ms: Option<f64>,
    pub samples_per_frame: u64,
    pub msamples_per_s: f64,
    pub error: ImageError,
    /// Out of core: active bricks the occlusion queries found hidden (median
    /// over the timed frames; 0 in core or with culling off).
    pub culled_bricks: usize,
    /// Out-of-core: frames from a cold pool until the feedback converged
    /// (0 when everything is resident after classification).
    pub frames_to_converge: usize,
    /// Out-of-core: median and largest bytes uploaded per frame while orbiting.
    pub upload_bytes_median: u64,
    pub upload_bytes_max: u64,
    /// Volume illumination with a shadow volume: its lattice spacing
    /// (voxels), the wall time of its pass (split frames), and the frame
    /// time while the light moves (the pool recomputed every frame; the
    /// camera's frame time is `frame_ms`).
    pub shadow: Option<ShadowRow>,
    /// Volume illumination through deep shadow maps: the map's settings,
    /// build and light-move times, memory.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub dsm: Option<DsmRow>,
    /// The frames' plan (`FramePlan::summary`).
    pub plan: String,
}

#[derive(Clone, Copy, Debug, serde::Serialize)]
pub struct ShadowRow {
    pub cell: u32,
    pub shadow_ms: f64,
    pub light_move_ms: f64,
    pub pool_bytes: u64,
}

/// One configuration of the shadow sweep.
#[derive(Clone, Copy, Debug)]
enum ShadowSweep {
    Scene,
    Cell(u32),
    Deep(f64, u32, u32),
}

/// The scattering lights turned by `deg` degrees about the volume's z axis
/// through the origin (directions and point-light positions).
pub fn turn_lights(s: &mut crate::model::RenderSettings, deg: f64) {
    use crate::model::scatter::LightKind;
    let q = glam::DQuat::from_rotation_z(deg.to_radians());
    if let Some(sc) = s.scattering.as_mut() {
        for l in &mut sc.lights {
            l.kind = match l.kind {
                LightKind::Directional { toward } => LightKind::Directional {
                    toward: (q * toward).normalize(),
                },
                LightKind::Point { position } => LightKind::Point {
                    position: q * position,
                },
            };
        }
    }
}

#[derive(Clone, Debug, serde::Serialize)]
pub struct BenchReport {
    pub scene: String,
    pub device: String,
    pub width: u32,
    pub height: u32,
    pub shading: bool,
    pub blend: String,
    pub reference_step: f64,
    pub reference_stride: u32,
    pub reference_field: String,
    pub bricks: Classification,
    pub brick_size: usize,
    pub rows: Vec<BenchRow>,
    pub memory: Option<MemReport>,
}

pub(crate) fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// Progress events for the CLI's bars.
pub trait Progress: Sync {
    fn reference_rows(&self, _done: u32, _total: u32) {}
    fn config(&self, _done: usize, _total: usize, _label: &str) {}
}

pub fn run(
    gpu: &Gpu,
    scene: &Scene,
    opts: &BenchOptions,
    progress: &dyn Progress,
) -> anyhow::Result<BenchReport> {
    let ref_img = if opts.no_error {
        None
    } else {
        let rows = scene.settings.height.div_ceil(opts.reference.stride);
        let cb = |n: u32| progress.reference_rows(n, rows);
        // The curvature flow: the iterations the error frame's history
        // holds (frames of an even count until converged).
        let mut ropts = opts.reference.clone();
        if let Some(fl) = scene.settings.style.curvature_flow {
            ropts.flow_iterations = Some(fl.frames_to_converge() * fl.iterations_per_frame());
        }
        let opts_reference = &ropts;
        reference::render(
            &scene.volume,
            &scene.tf,
            scene.value_map,
            &scene.camera,
            &scene.light,
            &scene.settings,
            scene.geometry.as_deref(),
            opts_reference,
            &cb,
        )
        .map_err(anyhow::Error::msg)
        .map(Some)?
    };
    let mut renderer = Renderer::with_options(gpu, &scene.volume, &opts.renderer)?;
    let mut rows = Vec::new();
    let modes: Vec<bool> = if opts.preintegrated {
        vec![false, true]
    } else {
        vec![false]
    };
    let skips: Vec<bool> = if opts.compare_plain {
        vec![true, false]
    } else {
        vec![true]
    };
    let shadows = scene.settings.scattering.as_ref().map(|sc| sc.shadows);
    let cells: Vec<ShadowSweep> = match shadows {
        Some(crate::model::scatter::Shadows::Volume { .. }) if !opts.shadow_cells.is_empty() => {
            opts.shadow_cells
                .iter()
                .map(|&c| ShadowSweep::Cell(c))
                .collect()
        }
        Some(crate::model::scatter::Shadows::Deep { .. }) if !opts.dsm.is_empty() => opts
            .dsm
            .iter()
            .map(|&(e, r, t)| ShadowSweep::Deep(e, r, t))
            .collect(),
        _ => vec![ShadowSweep::Scene],
    };
    let total = cells.len() * opts.steps.len() * modes.len() * skips.len();
    let mut done = 0;
    for &cell in &cells {
        for &step in &opts.steps {
            for &pre in &modes {
                let mut pair = Vec::new();
                for &skip in &skips {
                    progress.config(
                        done,
                        total,
                        &format!(
                            "step {step}{}{}",
                            if pre { " pre-integrated" } else { "" },
                            if skip { "" } else { " plain" }
                        ),
                    );
                    pair.push(bench_one(
                        &mut renderer,
                        scene,
                        opts,
                        step,
                        pre,
                        skip,
                        cell,
                        ref_img.as_ref(),
                    )?);
                    done += 1;
                    progress.config(done, total, "");
                }
                if pair.len() == 2 {
                    let plain = pair[1].samples_per_frame.max(1) as f64;
                    pair[0].effective_per_taken = plain / pair[0].samples_per_frame.max(1) as f64;
                }
                rows.extend(pair);
            }
        }
    }
    Ok(BenchReport {
        scene: scene.name.clone(),
        device: gpu.device_name.clone(),
        width: scene.settings.width,
        height: scene.settings.height,
        // Volume illumination replaces Blinn-Phong.
        shading: scene.settings.shading && scene.settings.scattering.is_none(),
        blend: format!(
            "{}{}{}",
            format!("{:?}", scene.settings.blend).to_lowercase(),
            if scene.settings.blend == crate::model::BlendMode::Iso
                && scene.settings.iso_shading == crate::model::IsoShading::Deferred
            {
                " (deferred: intersection, tri-cubic curvature, shading passes)"
            } else {
                ""
            },
            match scene.settings.scattering.as_ref().map(|sc| (sc.lights.len(), sc.shadows)) {
                Some((n, crate::model::scatter::Shadows::None)) => {
                    format!(" + single scattering ({n} light(s), unshadowed)")
                }
                Some((n, crate::model::scatter::Shadows::Volume { step, .. })) => format!(
                    " + single scattering ({n} light(s), shadow volume, shadow step {step} voxel; reference shadow rays every {} voxel)",
                    opts.reference.shadow_step
                ),
                Some((n, crate::model::scatter::Shadows::Deep { epsilon, resolution, step, .. })) => format!(
                    " + single scattering ({n} light(s), deep shadow map epsilon {epsilon}, {resolution}^2 texels, shadow step {step} voxel; reference shadow rays every {} voxel)",
                    opts.reference.shadow_step
                ),
                Some((_, crate::model::scatter::Shadows::HalfAngle { texel })) => format!(
                    " + single scattering (half-angle slicing, light buffer texel {texel} voxel; reference shadow rays every {} voxel)",
                    opts.reference.shadow_step
                ),
                None => String::new(),
            }
        ),
        reference_step: opts.reference.step,
        reference_stride: opts.reference.stride,
        reference_field: match opts.reference.field {
            FieldSource::Trilinear => "trilinear".into(),
            FieldSource::Analytic => "analytic".into(),
        },
        bricks: renderer.residency.classification,
        brick_size: renderer.residency.layout().brick,
        memory: opts.mem_report.then(|| renderer.mem_report()),
        rows,
    })
}

#[allow(clippy::too_many_arguments)]
fn bench_one(
    renderer: &mut Renderer,
    scene: &Scene,
    opts: &BenchOptions,
    step: f64,
    pre: bool,
    skip: bool,
    sweep: ShadowSweep,
    ref_img: Option<&reference::ReferenceImage>,
) -> GpuResult<BenchRow> {
    let mut settings = scene.settings.clone();
    settings.step = step;
    settings.preintegrated = pre;
    settings.skipping = skip;
    if let Some(sc) = settings.scattering.as_mut() {
        match (sweep, &mut sc.shadows) {
            (ShadowSweep::Cell(c), crate::model::scatter::Shadows::Volume { cell, .. }) => {
                *cell = c
            }
            (
                ShadowSweep::Deep(e, r, t),
                crate::model::scatter::Shadows::Deep {
                    epsilon,
                    resolution,
                    tile,
                    ..
                },
            ) => {
                *epsilon = e;
                *resolution = r;
                *tile = t;
            }
            _ => {}
        }
    }
    // Timed frames read back what a viewer shows (the 8-bit image, as
    // VTK's timed frames do) and the sample counts; the error frame also
    // reads the HDR buffer.
    let deferred = settings.blend == crate::model::BlendMode::Iso
        && settings.iso_shading == crate::model::IsoShading::Deferred;
    let frame_with = |renderer: &mut Renderer, i: usize, split: bool, hdr: bool| {
        let mut s = settings.clone();
        s.frame_index = i as u32;
        let cam = scene.orbited(i as f64 * opts.orbit_per_frame);
        renderer.render(&Frame {
            split_passes: split,
            readback_hdr: hdr,
            // The error frame of a deferred isosurface also reads the
            // hit, normal and curvature images (the geometric errors).
            readback_aov: hdr && deferred,
            ..scene.frame(&cam, &s)
        })
    };
    let frame =
        |renderer: &mut Renderer, i: usize, split: bool| frame_with(renderer, i, split, false);
    // Error: the first camera (the reference's), jitter as configured, once
    // the out-of-core working set has converged for it.
    let mut s0 = settings.clone();
    s0.frame_index = 0;
    let cam0 = scene.orbited(0.0);
    let c = renderer.render_converged(
        &Frame {
            readback_hdr: true,
            // The error frame of a deferred isosurface also reads the
            // hit, normal and curvature images (the geometric errors).
            readback_aov: deferred,
            ..scene.frame(&cam0, &s0)
        },
        65,
        |_, _| {},
    )?;
    let (first, frames_to_converge) = (c.output, c.feedback_frames);
    let error = match ref_img {
        Some(r) => compare(&first.hdr, first.width, r, scene.settings.background),
        None => ImageError {
            rmse: f64::NAN,
            max: f64::NAN,
            psnr: f64::NAN,
            pixels: 0,
            missed: 0,
            extra: 0,
            covered: 0,
        },
    };
    let mut iso_err = match (ref_img, first.aov.as_ref()) {
        (Some(r), Some(aov)) if !r.iso_hits.is_empty() => {
            Some(iso_errors(scene, r, aov, first.width))
        }
        _ => None,
    };
    // One-pass isosurface and hybrid frames shade their hits in the march
    // and write no image of them: their hit and normal errors come from
    // the probe (`Frame::readback_aov` on such a frame: the same ray
    // caster, cast_ray in glsl/include/raycast.glsl, with the frame's
    // blend, shading and jitter, as a compute pass that also writes the
    // first hit and the gradient its shading used), against the
    // reference's first hit and its central-difference gradient there.
    // They compute no curvature ("-").
    let one_pass_iso = matches!(
        settings.blend,
        crate::model::BlendMode::Iso | crate::model::BlendMode::Hybrid
    ) && !deferred;
    if let (Some(r), true) = (ref_img, one_pass_iso) {
        if !r.iso_hits.is_empty() {
            let mut s = settings.clone();
            s.frame_index = 0;
            let cam = scene.orbited(0.0);
            let out = renderer.render(&Frame {
                split_passes: false,
                readback_hdr: false,
                readback_aov: true,
                ..scene.frame(&cam, &s)
            })?;
            if let Some(aov) = out.aov.as_ref() {
                iso_err = Some(probe_errors(scene, r, aov, out.width, settings.shading));
            }
        }
    }
    for i in 0..opts.warmup {
        frame(renderer, i + 1, false)?;
    }
    let mut ms = Vec::new();
    let mut samples = Vec::new();
    let mut gpu_rc = Vec::new();
    let mut uploads = Vec::new();
    let mut culled = Vec::new();
    for i in 0..opts.frames {
        let out = frame(renderer, i, false)?;
        uploads.push(out.feedback.map(|f| f.uploaded_bytes).unwrap_or(0) as f64);
        culled.push(out.feedback.map(|f| f.culled).unwrap_or(0) as f64);
        ms.push(out.frame_ms);
        samples.push(out.total_samples() as f64);
        if let Some((_, t)) = out
            .gpu_ms
            .iter()
            .find(|(n, _)| n == "ray cast" || n == "intersection")
        {
            gpu_rc.push(*t);
        }
    }
    let mut passes: [Vec<f64>; 8] = Default::default();
    for i in 0..opts.frames.clamp(1, 3) {
        let out = frame(renderer, i, true)?;
        // By name: out of core the split frame also has an occlusion pass.
        for (name, t) in &out.pass_ms {
            let k = match name.as_str() {
                "ray setup" => 0,
                "ray cast" | "intersection" | "half-angle slicing" => 1,
                "tone map" | "blend + tone map" => 2,
                "readback" => 3,
                "geometry" => 4,
                "curvature" => 5,
                "shade" => 6,
                "curvature flow" => 7,
                _ => continue,
            };
            passes[k].push(*t);
        }
    }
    // Moving the light: each frame recomputes the shadow volume.
    let shadow = match renderer.shadow_volume() {
        Some((lay, _)) => {
            let mut lm = Vec::new();
            let mut sm = Vec::new();
            for i in 0..opts.frames.clamp(1, 3) {
                for split in [false, true] {
                    let mut s = settings.clone();
                    turn_lights(&mut s, 0.5 * (2 * i + split as usize + 1) as f64);
                    let cam = scene.orbited(0.0);
                    let out = renderer.render(&Frame {
                        split_passes: split,
                        readback_hdr: false,
                        ..scene.frame(&cam, &s)
                    })?;
                    if split {
                        if let Some((_, t)) = out.pass_ms.iter().find(|(n, _)| n == "shadow volume")
                        {
                            sm.push(*t);
                        }
                    } else {
                        lm.push(out.frame_ms);
                    }
                }
            }
            Some(ShadowRow {
                cell: lay.cell,
                shadow_ms: median(&mut sm),
                light_move_ms: median(&mut lm),
                pool_bytes: lay.pool_bytes(),
            })
        }
        None => None,
    };
    let plan = renderer.plan().map_or(String::new(), |p| p.summary());
    // Moving the light: each frame rebuilds the deep shadow map.
    let dsm = dsm::row(renderer, scene, &settings, opts)?;
    let frame_ms = median(&mut ms);
    let spf = median(&mut samples);
    Ok(BenchRow {
        plan,
        dsm,
        shadow,
        step,
        preintegrated: pre,
        skipping: skip,
        effective_per_taken: 1.0,
        frame_ms,
        geometry_ms: if passes[4].is_empty() {
            0.0
        } else {
            median(&mut passes[4])
        },
        raysetup_ms: median(&mut passes[0]),
        raycast_ms: median(&mut passes[1]),
        tonemap_ms: median(&mut passes[2]),
        readback_ms: median(&mut passes[3]),
        iso_errors: iso_err,
        flow_ms: (!passes[7].is_empty()).then(|| median(&mut passes[7])),
        deferred_ms: (!passes[5].is_empty())
            .then(|| (median(&mut passes[5]), median(&mut passes[6]))),
        gpu_raycast_ms: if gpu_rc.is_empty() {
            None
        } else {
            Some(median(&mut gpu_rc))
        },
        samples_per_frame: spf as u64,
        msamples_per_s: spf / (frame_ms * 1e-3) / 1e6,
        error,
        frames_to_converge,
        culled_bricks: median(&mut culled) as usize,
        upload_bytes_max: uploads.iter().cloned().fold(0.0, f64::max) as u64,
        upload_bytes_median: median(&mut uploads) as u64,
    })
}

impl BenchReport {
    pub fn table(&self) -> String {
        let mut s = format!(
            "{}rtvg bench: {} on {} at {}x{}, {}{}; reference: {} field, step {} voxel, every {} px\n\
             bricks of {}^3: {} virtual, {} active, {} empty, {} constant, {} resident at level {}\n",
            if crate::shaders::OPTIMIZED {
                String::new()
            } else {
                format!(
                    "note: shaders built with RTVG_SHADER_OPT={}, not the product's lean build: timings are not the product's\n",
                    crate::shaders::OPT_MODE
                )
            },
            self.scene,
            self.device,
            self.width,
            self.height,
            self.blend,
            if self.shading { ", shaded" } else { "" },
            self.reference_field,
            self.reference_step,
            self.reference_stride,
            self.brick_size,
            self.bricks.bricks,
            self.bricks.active,
            self.bricks.empty,
            self.bricks.constant,
            self.bricks.resident,
            self.bricks.level
        );
        let mut plans: Vec<&str> = self.rows.iter().map(|r| r.plan.as_str()).collect();
        plans.dedup();
        for p in plans {
            s += &format!("plan: {p}\n");
        }
        let deferred = self
            .rows
            .iter()
            .any(|r| r.deferred_ms.is_some() || r.iso_errors.is_some());
        s += "  step  preint  skip  eff/taken  frame ms  geom ms  setup ms  cast ms  blend+tm ms  readback ms  Msamples/frame  Msamples/s      RMSE       max  PSNR dB  converge  culled  upload MiB/frame  missed/extra of covered px";
        let flow = self.rows.iter().any(|r| r.flow_ms.is_some());
        s += if deferred {
            "  curv ms  shade ms  hit p99 vox  normal p99 deg  curv p99 /vox"
        } else {
            ""
        };
        let light = self.rows.iter().any(|r| r.shadow.is_some());
        let deep = self.rows.iter().any(|r| r.dsm.is_some());
        s += if flow { "  flow ms" } else { "" };
        s += if light {
            "  shadow cell  shadow ms  light-move ms  shadow MiB"
        } else {
            ""
        };
        s += if deep {
            "  dsm eps  (built)  dsm res  tile  build ms  light-move ms  DSM MiB  bricks  layers/tile  setup ms  box-rays ms  queries ms\n"
        } else {
            "\n"
        };
        for r in &self.rows {
            s += &format!(
                "{:>6} {:>7} {:>5} {:>10.2} {:>9.1} {:>8.1} {:>9.1} {:>8.1} {:>12.1} {:>12.1} {:>15.2} {:>11.1} {:>9.5} {:>9.4} {:>8.2} {:>9} {:>7} {:>8.2} (max {:.2}) {:>7}/{} of {}",
                r.step,
                if r.preintegrated { "yes" } else { "no" },
                if r.skipping { "yes" } else { "no" },
                r.effective_per_taken,
                r.frame_ms,
                r.geometry_ms,
                r.raysetup_ms,
                r.raycast_ms,
                r.tonemap_ms,
                r.readback_ms,
                r.samples_per_frame as f64 / 1e6,
                r.msamples_per_s,
                r.error.rmse,
                r.error.max,
                r.error.psnr,
                r.frames_to_converge,
                r.culled_bricks,
                r.upload_bytes_median as f64 / (1 << 20) as f64,
                r.upload_bytes_max as f64 / (1 << 20) as f64,
                r.error.missed,
                r.error.extra,
                r.error.covered
            );
            if deferred {
                // "-": not measured for this row (not NaN in a table).
                let col = |x: f64, w: usize, e: bool| match (x.is_nan(), e) {
                    (true, _) => format!(" {:>w$}", "-"),
                    (false, true) => format!(" {x:>w$.2e}"),
                    (false, false) => format!(" {x:>w$.1}"),
                };
                let (c, sh) = r.deferred_ms.unwrap_or((f64::NAN, f64::NAN));
                s += &col(c, 8, false);
                s += &col(sh, 9, false);
                let e = r.iso_errors;
                s += &col(e.map_or(f64::NAN, |e| e.hit_vox), 12, true);
                s += &col(e.map_or(f64::NAN, |e| e.normal_deg), 15, true);
                s += &col(e.map_or(f64::NAN, |e| e.curvature_per_vox), 14, true);
            }
            if flow {
                s += &format!(" {:>8.1}", r.flow_ms.unwrap_or(f64::NAN));
            }
            if let Some(sh) = r.shadow {
                s += &format!(
                    " {:>12} {:>10.1} {:>14.1} {:>11.2}",
                    sh.cell,
                    sh.shadow_ms,
                    sh.light_move_ms,
                    sh.pool_bytes as f64 / (1 << 20) as f64
                );
            }
            if let Some(d) = r.dsm {
                s += &format!(
                    " {:>8} {:>8} {:>8} {:>5} {:>9.1} {:>14.1} {:>8.2} {:>7} {:>12.2} {:>9.1} {:>12.1} {:>11.1}",
                    d.epsilon,
                    d.epsilon_built,
                    d.resolution,
                    d.tile,
                    d.build_ms,
                    d.light_move_ms,
                    d.node_bytes as f64 / (1 << 20) as f64,
                    d.bricks,
                    d.mean_layers,
                    d.setup_ms,
                    d.build_box_ms,
                    d.build_query_ms
                );
            }
            s += "\n";
        }
        s
    }

    pub fn csv(&self) -> String {
        let mut s = String::from(
            "scene,device,width,height,step,preintegrated,skipping,effective_per_taken,frame_ms,geometry_ms,raysetup_ms,raycast_ms,tonemap_ms,readback_ms,samples_per_frame,msamples_per_s,rmse,max_error,psnr_db,frames_to_converge,upload_bytes_median,upload_bytes_max,missed_pixels,extra_pixels\n",
        );
        for r in &self.rows {
            s += &format!(
                "{},{},{},{},{},{},{},{:.3},{:.3},{:.3},{:.3},{:.3},{:.3},{:.3},{},{:.3},{:.6},{:.6},{:.3},{},{},{},{},{}\n",
                self.scene.replace(',', ";"),
                self.device.replace(',', ";"),
                self.width,
                self.height,
                r.step,
                r.preintegrated,
                r.skipping,
                r.effective_per_taken,
                r.frame_ms,
                r.geometry_ms,
                r.raysetup_ms,
                r.raycast_ms,
                r.tonemap_ms,
                r.readback_ms,
                r.samples_per_frame,
                r.msamples_per_s,
                r.error.rmse,
                r.error.max,
                r.error.psnr,
                r.frames_to_converge,
                r.upload_bytes_median as f64 / (1 << 20) as f64,
                r.upload_bytes_max as f64 / (1 << 20) as f64,
                r.error.missed,
                r.error.extra
            );
        }
        s
    }
}

/// Geometric errors of a deferred isosurface frame at the reference's
/// pixels where both hit: 99th percentiles of the hit's distance from the
/// reference's (voxels of the smallest spacing), the normals' angle
/// (degrees) and the larger principal curvature difference (per voxel).
#[derive(Clone, Copy, Debug, serde::Serialize)]
pub struct IsoErrors {
    pub pixels: usize,
    pub hit_vox: f64,
    pub normal_deg: f64,
    pub curvature_per_vox: f64,
}

/// Calls `f(reference hit, ray came from the lower values, device pixel
/// index, device hit)` at the reference's pixels where both hit.
fn both_hits(
    r: &reference::ReferenceImage,
    aov: &crate::render::deferred::Aov,
    width: u32,
    mut f: impl FnMut(glam::DVec3, bool, usize, glam::DVec3),
) {
    for row in 0..r.rows() {
        for col in 0..r.cols() {
            let Some((p, lower)) = r.iso_hits[(row * r.cols() + col) as usize] else {
                continue;
            };
            let i = (row * r.stride * width + col * r.stride) as usize;
            let g = aov.hit[i];
            if g[3] != 0.0 {
                f(
                    p,
                    lower,
                    i,
                    glam::DVec3::new(g[0] as f64, g[1] as f64, g[2] as f64),
                );
            }
        }
    }
}

/// The angle between two directions in degrees: atan2 of the cross and
/// dot products, not acos (the f32 normal's length error alone would read
/// as 0.02 degrees through acos near 1).
fn angle_deg(a: glam::DVec3, b: glam::DVec3) -> f64 {
    a.cross(b).length().atan2(a.dot(b)).to_degrees()
}

/// The reference's hits at its pixels: the f64 tri-cubic gradient, Hessian
/// and curvature there (`Volume::cubic`, `curvature`), against the
/// device's AOVs.
fn iso_errors(
    scene: &Scene,
    r: &reference::ReferenceImage,
    aov: &crate::render::deferred::Aov,
    width: u32,
) -> IsoErrors {
    let h = crate::model::min_spacing(&scene.volume);
    let (mut dh, mut dn, mut dk) = (Vec::new(), Vec::new(), Vec::new());
    both_hits(r, aov, width, |p, lower, i, gp| {
        dh.push((gp - p).length() / h);
        let c = scene.volume.cubic(p);
        let (n, d) = (aov.normal_k1[i], aov.direction_k2[i]);
        let gn = glam::DVec3::new(n[0] as f64, n[1] as f64, n[2] as f64);
        if let (Some(k), true) = (
            crate::model::curvature::curvature(c.gradient, c.hessian, lower),
            gn.length_squared() > 0.0,
        ) {
            dn.push(angle_deg(k.normal, gn));
            dk.push(((n[3] as f64 - k.k1).abs().max((d[3] as f64 - k.k2).abs())) * h);
        }
    });
    IsoErrors {
        pixels: dh.len(),
        hit_vox: p99(&mut dh),
        normal_deg: p99(&mut dn),
        curvature_per_vox: p99(&mut dk),
    }
}

/// The probe of a one-pass `iso` or `hybrid` frame against the reference
/// at its pixels where both hit: the hit's distance from the reference's
/// (voxels of the smallest spacing) and, shaded, the angle between the
/// gradient the march shaded with and the reference's central
/// differences of the trilinear field at its hit (degrees), 99th
/// percentiles; no curvature (NaN).
fn probe_errors(
    scene: &Scene,
    r: &reference::ReferenceImage,
    aov: &crate::render::deferred::Aov,
    width: u32,
    shaded: bool,
) -> IsoErrors {
    let v = &scene.volume;
    let h = crate::model::min_spacing(v);
    let field = |p: glam::DVec3| v.sample(p);
    let (mut dh, mut dn) = (Vec::new(), Vec::new());
    both_hits(r, aov, width, |p, _, i, gp| {
        dh.push((gp - p).length() / h);
        let n = aov.normal_k1[i];
        let gn = glam::DVec3::new(n[0] as f64, n[1] as f64, n[2] as f64);
        let rg = reference::central_gradient(&field, v.spacing, p);
        if shaded && gn.length_squared() > 0.0 && rg.length_squared() > 0.0 {
            dn.push(angle_deg(rg, gn));
        }
    });
    IsoErrors {
        pixels: dh.len(),
        hit_vox: p99(&mut dh),
        normal_deg: p99(&mut dn),
        curvature_per_vox: f64::NAN,
    }
}

fn p99(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    v[((v.len() - 1) as f64 * 0.99).round() as usize]
}
