//! The GPU renderer. A frame is planned (`FramePlan`, src/model/plan.rs:
//! what it computes, as enums), its tables and the volume's classification
//! brought up to date, and then every feature the plan wants runs the same
//! phases (`feature.rs`: prepare, uniforms, work before the frame, record)
//! in the plan's order: occluders, deep shadow map, geometry, ray setup,
//! shadow volume, ray cast or half-angle slicing, deferred isosurface,
//! occlusion, blend + tone map, readback. The frame graph
//! (`crate::gpu::graph`) derives every barrier and layout transition from
//! what each pass declares. One file per feature, beside its shaders in
//! `glsl/<same name>/`; docs/frame.md says how to add one.
//!
//! Lecture: "Enhancements (1)/(2)", "Moving Into The Volume (1)/(2)",
//! "HDR Volume Rendering". Pipelines are created for the modes a frame
//! uses and shared through the device's pipeline store.

pub mod deferred;
pub mod dsm;
pub mod feature;
pub mod geometry;
pub mod halfangle;
pub mod light;
pub mod occlusion;
pub mod post;
pub mod raycast;
pub mod raysetup;
pub mod readback;
pub mod tables;
pub mod targets;
pub mod uniforms;

use crate::model::*;
pub use occlusion::MAX_OCCLUSION_QUERIES;
pub use targets::NO_GEOMETRY_T;

use crate::gpu::{
    Bind, Buffer, DescriptorSet, Gpu, GpuResult, Graph, SetLayout, Submission, Ticket, Timestamps,
    SET_FRAME,
};
use crate::model::plan::{GradientSource, PoolForm, StylePath};
use crate::residency::Residency;
use crate::volume::Volume;
use ash::vk;
use deferred::Deferred;
pub use feature::Feature;
use gpu_allocator::MemoryLocation;
use occlusion::Occlusion;
use readback::ReadbackMode;
use std::sync::Arc;
use std::time::Instant;
use tables::TfTables;
use targets::{HostTargets, Targets};

/// Result of one frame.
#[derive(Clone, Debug, Default)]
pub struct FrameOutput {
    pub width: u32,
    pub height: u32,
    /// Compositing buffer: associated colour and alpha, before background.
    pub hdr: Vec<[f32; 4]>,
    /// 8-bit sRGB RGBA after background, exposure and tone map.
    pub ldr: Vec<u8>,
    /// Samples taken per pixel.
    pub samples: Vec<u32>,
    /// Wall milliseconds per pass (submit to fence) when passes were split.
    pub pass_ms: Vec<(String, f64)>,
    /// GPU timestamp milliseconds per pass (meaningful on real GPUs).
    pub gpu_ms: Vec<(String, f64)>,
    /// Wall milliseconds of the whole frame (record, submit, wait, readback).
    pub frame_ms: f64,
    /// Out-of-core: what the feedback after this frame loaded for the next.
    pub feedback: Option<crate::residency::FeedbackStats>,
    /// With meshes and `readback_hdr`: the ray parameter (eye distance) of
    /// the nearest mesh surface per pixel, 3.4e38 where none.
    pub geometry_t: Option<Vec<f32>>,
    /// Deferred isosurface frames with `readback_aov`: the intersection,
    /// normal and curvature images. One-pass `iso` and `hybrid` frames
    /// with `readback_aov` (the probe): the first surface's hit and, in
    /// `normal_k1`'s xyz, the gradient its shading used (not normalized;
    /// zero unshaded), k and directions zero.
    pub aov: Option<deferred::Aov>,
}

impl FrameOutput {
    pub fn total_samples(&self) -> u64 {
        self.samples.iter().map(|&s| s as u64).sum()
    }
    /// The HDR image composited over `bg` (linear RGBA).
    pub fn over_background(&self, bg: [f64; 4]) -> Vec<[f32; 4]> {
        self.hdr
            .iter()
            .map(|c| {
                let t = 1.0 - c[3];
                [
                    c[0] + t * bg[0] as f32,
                    c[1] + t * bg[1] as f32,
                    c[2] + t * bg[2] as f32,
                    c[3] + t * bg[3] as f32,
                ]
            })
            .collect()
    }
}

/// What `Renderer::render_converged` returns.
#[derive(Clone, Debug)]
pub struct Converged {
    /// The last frame.
    pub output: FrameOutput,
    /// Frames rendered.
    pub frames: usize,
    /// Of those, the frames rendered because the out-of-core working set
    /// had not converged.
    pub feedback_frames: usize,
    /// Whether it converged within the frames allowed.
    pub converged: bool,
}

/// How a renderer bricks and budgets its volume.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RendererOptions {
    /// Brick payload edge in voxels (power of two); `None` picks by size.
    pub brick_size: Option<usize>,
    /// Brick-pool byte budget (also bounded by the device).
    pub brick_budget: u64,
    /// Frames `render_pipelined` keeps in flight (1 or 2): with 2 the next
    /// frame is recorded and submitted while the GPU runs the previous one,
    /// and out-of-core feedback is read one frame late.
    pub frames_in_flight: usize,
    /// Bytes one brick-pool buffer may hold (default and at most the
    /// device's maxStorageBufferRange): a pool beyond it spans up to four
    /// buffers. Smaller values exercise that path on small volumes.
    pub pool_binding_bytes: Option<u64>,
    /// Corner-packed brick slots where the working set fits the budget so
    /// (integer types: 4x the u8 and 4x the 16-bit bytes per voxel, for 2
    /// or 4 word reads per sample instead of 8 voxels); false keeps storage
    /// order.
    pub packing: bool,
    /// Voxels of apron around each brick's payload: 2 (the default) serves
    /// every filter (trilinear samples read 1 voxel beyond a brick,
    /// central differences and the tri-cubic splines 2); 1 serves frames
    /// that only sample trilinearly (unshaded, MIP, shaded from the
    /// precomputed gradient pool, not the deferred isosurface pipeline,
    /// isosurfaces on the trilinear level set),
    /// with slots of (B + 2)^3 instead of (B + 4)^3 voxels. A frame that
    /// needs more than the renderer has is an error. Brick caches keep
    /// the apron they were made with.
    pub apron: usize,
}

impl RendererOptions {
    /// The apron a frame with these settings needs (see `apron`;
    /// `FramePlan::apron`).
    pub fn apron_for(s: &RenderSettings) -> usize {
        FramePlan::of(s, false, false).apron
    }
}

impl Default for RendererOptions {
    fn default() -> Self {
        RendererOptions {
            brick_size: None,
            brick_budget: 256 << 20,
            frames_in_flight: 1,
            pool_binding_bytes: None,
            packing: true,
            apron: crate::volume::brick::DEFAULT_APRON,
        }
    }
}

/// Most frames in flight.
pub const MAX_FRAMES_IN_FLIGHT: usize = 2;

/// What the passes of one frame read and write, besides their own
/// resources.
pub struct FrameIo<'a> {
    pub gpu: &'a Gpu,
    /// Set 0: the frame uniforms of this frame's slot.
    pub frame_set: &'a DescriptorSet,
    pub targets: &'a Targets,
    /// This frame's slot: what the host reads back after it completes.
    pub host: &'a HostTargets,
    /// The frame slot (0 .. frames in flight).
    pub slot: usize,
    pub residency: &'a Residency,
    /// The camera position (f32), the ray start image's clear value.
    pub eye: [f32; 3],
    /// The frame's plan.
    pub plan: &'a FramePlan,
    /// What comes back to the host.
    pub readback: ReadbackMode,
}

/// What exists once per frame in flight on the renderer's side: the frame
/// uniforms (written by the host before the frame) and its timestamps
/// (read after it).
struct FrameSlot {
    uniforms: Buffer,
    set: DescriptorSet,
    timestamps: Timestamps,
}

/// A frame submitted and not yet read back.
struct Pending {
    ticket: Ticket,
    slot: usize,
    started: Instant,
    width: u32,
    height: u32,
    readback: ReadbackMode,
    culling: bool,
    /// Read the deferred images back.
    aov: bool,
    /// The frame was a one-pass frame's probe (`Deferred::read_aov`).
    probe: bool,
    /// The camera and its anchor plane's distance (`Camera::ray_anchor`):
    /// the GPU's geometry ray parameters are relative to that plane.
    camera: Camera,
    anchor: f64,
    pass_ms: Vec<(String, f64)>,
}

impl Pending {
    fn new(
        f: &Frame,
        plan: &FramePlan,
        ticket: Ticket,
        slot: usize,
        started: Instant,
        readback: ReadbackMode,
        pass_ms: Vec<(String, f64)>,
    ) -> Pending {
        let centre = 0.5 * (f.volume.box_min() + f.volume.box_max());
        Pending {
            ticket,
            slot,
            started,
            width: f.settings.width,
            height: f.settings.height,
            readback,
            culling: plan.culling(),
            aov: plan.read_aov,
            probe: plan.probe,
            camera: *f.camera,
            anchor: f.camera.ray_anchor(centre).1,
            pass_ms,
        }
    }
}

/// GPU volume renderer for one volume; creates what frames need when a
/// frame first needs it.
pub struct Renderer {
    gpu: Gpu,
    volume_dims: [usize; 3],
    volume_spacing: [f64; 3],
    pub residency: Residency,
    frame_layout: Arc<SetLayout>,
    slots: Vec<FrameSlot>,
    next_slot: usize,
    pending: std::collections::VecDeque<Pending>,
    tables: TfTables,
    targets: Option<Targets>,
    /// The features of the last frame's plan, in its order.
    features: Vec<(PassKind, Box<dyn Feature>)>,
    /// How deep shadow maps are built (the same map either way; for
    /// measuring the alternatives).
    pub dsm_build: dsm::BuildOptions,
    /// The caller's passes, after blend + tone map and before readback.
    extra: Vec<Box<dyn Feature>>,
    /// The plan of the last frame submitted.
    last_plan: Option<FramePlan>,
    /// This frame's occlusion-culling candidates (out of core with culling).
    candidates: Option<Vec<usize>>,
}

impl Renderer {
    /// Bricks the volume and creates the per-volume resources with the
    /// default options; bricks are uploaded by the first frame.
    pub fn new(gpu: &Gpu, volume: &Volume) -> GpuResult<Self> {
        Self::with_options(gpu, volume, &RendererOptions::default())
    }

    pub fn with_options(gpu: &Gpu, volume: &Volume, opts: &RendererOptions) -> GpuResult<Self> {
        let brick = opts
            .brick_size
            .unwrap_or_else(|| crate::residency::default_brick_size(volume.dims));
        if !(2..=256).contains(&brick) || !brick.is_power_of_two() {
            return Err(crate::gpu::GpuError::Limit(format!(
                "brick size {brick} must be a power of two in 2..=256"
            )));
        }
        if !(1..=MAX_FRAMES_IN_FLIGHT).contains(&opts.frames_in_flight) {
            return Err(crate::gpu::GpuError::Limit(format!(
                "frames in flight {} must be 1..={MAX_FRAMES_IN_FLIGHT}",
                opts.frames_in_flight
            )));
        }
        let n = opts.frames_in_flight;
        if !(1..=crate::volume::brick::DEFAULT_APRON).contains(&opts.apron) {
            return Err(crate::gpu::GpuError::Limit(format!(
                "apron {} must be 1 or 2 voxels",
                opts.apron
            )));
        }
        let mut residency = Residency::new(
            gpu,
            volume,
            brick,
            opts.apron,
            opts.brick_budget,
            opts.pool_binding_bytes,
        )?;
        residency.allow_packing = opts.packing;
        residency.set_frames_in_flight(n)?;
        let frame_layout = SetLayout::new(gpu, "frame", SET_FRAME, uniforms::FRAME_BINDINGS)?;
        let slots = (0..n)
            .map(|k| {
                let name = |s: &str| {
                    if n > 1 {
                        format!("{s} (frame {k})")
                    } else {
                        s.to_string()
                    }
                };
                let uniforms = Buffer::new(
                    gpu,
                    &name("frame_uniforms"),
                    std::mem::size_of::<uniforms::FrameUniforms>() as u64,
                    vk::BufferUsageFlags::UNIFORM_BUFFER,
                    MemoryLocation::CpuToGpu,
                )?;
                let set = DescriptorSet::new(gpu, &frame_layout, &name("frame"))?;
                set.write(&[("Frame", Bind::Buffer(&uniforms))]);
                // Sized from the pass count by the graph.
                let timestamps = Timestamps::new(gpu, 1)?;
                Ok(FrameSlot {
                    uniforms,
                    set,
                    timestamps,
                })
            })
            .collect::<GpuResult<Vec<_>>>()?;
        Ok(Renderer {
            gpu: gpu.clone(),
            volume_dims: volume.dims,
            volume_spacing: volume.spacing,
            residency,
            frame_layout,
            slots,
            next_slot: 0,
            pending: Default::default(),
            tables: TfTables::default(),
            targets: None,
            features: Vec::new(),
            dsm_build: dsm::BuildOptions::default(),
            extra: Vec::new(),
            last_plan: None,
            candidates: None,
        })
    }

    /// Appends a caller's pass to every later frame (only its `record`
    /// is called: it owns its resources and declares their uses like the
    /// built-in passes).
    pub fn push_pass(&mut self, pass: Box<dyn Feature>) {
        self.extra.push(pass);
    }

    /// Timestamp pairs the query pools hold now (grown to the pass count).
    pub fn timestamp_capacity(&self) -> u32 {
        self.slots
            .iter()
            .map(|s| s.timestamps.capacity())
            .min()
            .unwrap_or(0)
    }

    /// Curvature flow iterations the history holds (after the frames
    /// rendered so far for this view; 0 without a flow).
    pub fn flow_iterations(&self) -> usize {
        self.feature::<Deferred>()
            .map_or(0, |d| d.flow_iterations())
    }

    /// The shadow volume's layout and how often it was computed (frames
    /// with one).
    pub fn shadow_volume(&self) -> Option<(light::ShadowLayout, u64)> {
        self.feature::<light::ShadowVolume>()
            .map(|sv| (sv.layout, sv.computed))
    }

    /// What the deep shadow map's last build made (frames with one).
    pub fn deep_shadow_map(&self) -> Option<&crate::model::dsm_layout::DsmStats> {
        self.feature::<dsm::DeepShadowMap>().map(|d| &d.stats)
    }

    /// The deep shadow map read back (frames with one; tests, debugging).
    pub fn read_deep_shadow_map(&self) -> Option<GpuResult<crate::model::dsm_layout::DsmData>> {
        self.feature::<dsm::DeepShadowMap>().map(|d| {
            self.gpu.wait_all()?;
            d.read(&self.gpu)
        })
    }

    /// Half-angle slicing's slices and light buffer (frames with it).
    pub fn half_angle(&self) -> Option<halfangle::HalfAngleGeometry> {
        self.feature::<halfangle::HalfAngle>()
            .and_then(|h| h.geometry)
    }

    /// Frames `render_pipelined` keeps in flight.
    pub fn frames_in_flight(&self) -> usize {
        self.slots.len()
    }

    /// Renders one frame and reads it back (any frames still in flight
    /// are finished first; their outputs are dropped — call `flush`
    /// first to keep them).
    pub fn render(&mut self, f: &Frame) -> GpuResult<FrameOutput> {
        while !self.pending.is_empty() {
            self.finish_oldest()?;
        }
        self.submit(f)?;
        self.finish_oldest()
    }

    /// Submits a frame without waiting for it. Keeps at most
    /// `frames_in_flight` frames in flight: when that many are, the oldest
    /// is finished first and its output returned.
    pub fn render_pipelined(&mut self, f: &Frame) -> GpuResult<Option<FrameOutput>> {
        let out = if self.pending.len() >= self.slots.len() {
            Some(self.finish_oldest()?)
        } else {
            None
        };
        self.submit(f)?;
        Ok(out)
    }

    /// Renders frame `f` until what carries over between frames has
    /// converged for it — out of core, the brick working set (the
    /// feedback requests nothing more); a curvature flow, its history
    /// (`CurvatureFlow::iterations_to_converge`) — and at most
    /// `max_frames` frames (at least one). `each` sees every frame as it
    /// comes back. Shared by `rtvg render`, `rtvg bench` and the tests.
    pub fn render_converged(
        &mut self,
        f: &Frame,
        max_frames: usize,
        mut each: impl FnMut(usize, &FrameOutput),
    ) -> GpuResult<Converged> {
        let deferred = FramePlan::of(f.settings, false, false).deferred();
        let flow = f.settings.style.curvature_flow.filter(|_| deferred);
        let need = flow.map_or(0, |fl| fl.iterations_to_converge());
        let resident = |o: &FrameOutput| o.feedback.is_none_or(|fb| fb.converged());
        let mut output = self.render(f)?;
        let (mut frames, mut feedback_frames) = (1, 0);
        each(frames, &output);
        while frames < max_frames.max(1) && !(resident(&output) && self.flow_iterations() >= need) {
            feedback_frames += !resident(&output) as usize;
            output = self.render(f)?;
            frames += 1;
            each(frames, &output);
        }
        Ok(Converged {
            converged: resident(&output) && self.flow_iterations() >= need,
            output,
            frames,
            feedback_frames,
        })
    }

    /// Finishes every frame in flight, oldest first.
    pub fn flush(&mut self) -> GpuResult<Vec<FrameOutput>> {
        let mut v = Vec::new();
        while !self.pending.is_empty() {
            v.push(self.finish_oldest()?);
        }
        Ok(v)
    }

    /// Prepares what frame `f` needs and submits it: the plan, the
    /// tables and the volume's classification, the targets, then every
    /// feature the plan wants (`feature.rs`): prepare, uniforms, work
    /// before the frame, and the frame graph. Updates of device data
    /// outside the frame (uploads) go through `Gpu::submit`, which first
    /// waits for the frames in flight.
    fn submit(&mut self, f: &Frame) -> GpuResult<()> {
        assert_eq!(
            (f.volume.dims, f.volume.spacing),
            (self.volume_dims, self.volume_spacing),
            "Renderer::render: a different volume than the one uploaded"
        );
        let started = Instant::now();
        let plan = self.make_plan(f)?;
        let gpu = self.gpu.clone();
        let slot = self.next_slot;
        self.next_slot = (slot + 1) % self.slots.len();
        self.ensure_targets(f.settings, plan.has_meshes())?;
        self.keep_features(&plan)?;
        self.residency.update_volume_set(slot)?;
        let cx = feature::Prepare {
            gpu: &gpu,
            frame: f,
            plan: &plan,
            frame_layout: &self.frame_layout,
            residency: &self.residency,
            tables: &self.tables,
            slot,
            slots: self.slots.len(),
            dsm_build: self.dsm_build,
            candidates: self.candidates.as_deref(),
        };
        feature::each(&mut self.features, &self.tables, |p, b| p.prepare(&cx, b))?;
        let mut block = uniforms::FrameUniforms::new(f, &self.residency);
        for (_, p) in &self.features {
            p.uniforms(&mut block);
        }
        self.slots[slot].uniforms.write(0, block.bytes())?;

        let targets = self.targets.as_ref().expect("targets were just made");
        let FrameSlot {
            set, timestamps, ..
        } = &mut self.slots[slot];
        let io = FrameIo {
            gpu: &gpu,
            frame_set: &*set,
            targets,
            host: &targets.host[slot],
            slot,
            residency: &self.residency,
            eye: f.camera.eye.to_array().map(|x| x as f32),
            plan: &plan,
            readback: ReadbackMode {
                hdr: f.readback_hdr,
                geometry: plan.has_meshes(),
                feedback: plan.out_of_core(),
            },
        };
        feature::each(&mut self.features, &self.tables, |p, b| {
            p.before_frame(&cx, &io, b)
        })?;
        let board = feature::board(&self.tables, &self.features);
        let mut graph = Graph::new();
        for (kind, p) in &self.features {
            if *kind == PassKind::Readback {
                for x in &self.extra {
                    x.record(&mut graph, &io, &board)?;
                }
            }
            p.record(&mut graph, &io, &board)?;
        }
        let label = format!("frame ({})", graph.pass_names().join(", "));
        let (ticket, pass_ms) = if f.split_passes {
            // Per-pass submissions, each timed by wall clock (benchmarks).
            let times = graph.run(&gpu, timestamps, Submission::PerPass, &label)?;
            (Ticket::COMPLETE, times.pass_ms)
        } else {
            (graph.submit(&gpu, timestamps, &label)?, Vec::new())
        };
        let readback = io.readback;
        self.last_plan = Some(plan.clone());
        self.pending.push_back(Pending::new(
            f, &plan, ticket, slot, started, readback, pass_ms,
        ));
        Ok(())
    }

    /// The plan of frame `f` (`FramePlan::new`), checked against what the
    /// renderer has (the bricks' apron), with the tables it needs and the
    /// volume classified for it; then placed (the pool's form, out of
    /// core, culling).
    fn make_plan(&mut self, f: &Frame) -> GpuResult<FramePlan> {
        let s = f.settings;
        let mut plan = FramePlan::new(f).map_err(crate::gpu::GpuError::Limit)?;
        let apron = self.residency.layout().apron;
        if plan.apron > apron {
            return Err(crate::gpu::GpuError::Limit(format!(
                "this frame needs bricks with a 2-voxel apron (central-difference gradients, the tri-cubic filter or Catmull-Rom isosurfaces) but the renderer has {apron}: create it with RendererOptions::apron = 2 (the CLI chooses it from the scene; --apron 2)"
            )));
        }
        let gpu = &self.gpu;
        // Style TFs colour DVR samples and hybrid surfaces from their
        // gradients (shaded or not: the styles are the lighting).
        let style_parts = plan
            .corrected()
            .then(|| s.style.volume_style_parts())
            .flatten();
        let corrected = plan
            .corrected()
            .then(|| (s.step_world(f.volume), s.unit(f.volume)));
        let nodes = style_parts.as_ref().map(|p| &p.0[..]);
        self.tables
            .ensure_tf(gpu, f.tf, s.tf_size, corrected, nodes)?;
        let style = plan.style == StylePath::VolumeTf;
        self.tables.ensure_styles(gpu, style.then_some(&s.style))?;
        if plan.preintegrated() {
            let (step, unit) = (s.step_world(f.volume), s.unit(f.volume));
            self.tables
                .ensure_preint(gpu, f.tf, s.preint_size, step, unit)?;
        }
        self.residency
            .set_gradients(plan.gradients == GradientSource::Pool)?;
        let iso_values: Vec<f64> = s.isosurfaces.iter().map(|i| i.value).collect();
        let mode = crate::residency::ClassifyMode {
            blend: s.blend,
            skipping: s.skipping,
            iso_value: s.iso_value,
            iso_values: &iso_values,
            clip: &s.clip,
        };
        self.residency.classify(f.volume, f.tf, f.value_map, mode)?;
        let r = &self.residency;
        let pool = PoolForm {
            buffers: r.pool.len() as u8,
            packed: r.packed,
        };
        let out_of_core = r.classification.out_of_core;
        // The culling candidates, found once: the plan says whether there
        // are any, the occlusion feature queries them.
        self.candidates = (out_of_core && s.occlusion_culling)
            .then(|| Occlusion::candidates(r))
            .flatten();
        plan.place(pool, out_of_core, self.candidates.is_some());
        Ok(plan)
    }

    /// The frame's targets, made again when the size or the meshes change.
    fn ensure_targets(&mut self, s: &RenderSettings, geometry: bool) -> GpuResult<()> {
        let want = (s.width, s.height, geometry);
        if self
            .targets
            .as_ref()
            .map(|t| (t.width, t.height, t.geometry.is_some()))
            != Some(want)
        {
            self.targets = None;
            let t = Targets::new(&self.gpu, s.width, s.height, geometry, self.slots.len())?;
            self.targets = Some(t);
        }
        Ok(())
    }

    /// Keeps the features `plan` wants in its order, makes the missing
    /// ones and drops the rest (no pass exists unless the frame uses it).
    fn keep_features(&mut self, plan: &FramePlan) -> GpuResult<()> {
        let mut old = std::mem::take(&mut self.features);
        for kind in plan.passes() {
            let p = match old.iter().position(|(k, _)| *k == kind) {
                Some(i) => old.swap_remove(i).1,
                None => feature::create(
                    kind,
                    &self.gpu,
                    &self.frame_layout,
                    &self.residency,
                    self.slots.len(),
                )?,
            };
            self.features.push((kind, p));
        }
        Ok(())
    }

    /// The plan of the last frame submitted.
    pub fn plan(&self) -> Option<&FramePlan> {
        self.last_plan.as_ref()
    }

    /// The feature of type `T`, if this renderer's last frame had it.
    pub fn feature<T: Feature>(&self) -> Option<&T> {
        feature::find(&self.features)
    }

    /// Waits for the oldest frame in flight and reads it back: results,
    /// timestamps, occlusion visibility, then the out-of-core feedback
    /// update (uploads for the next frames).
    fn finish_oldest(&mut self) -> GpuResult<FrameOutput> {
        let p = self
            .pending
            .pop_front()
            .expect("finish_oldest with no frame in flight");
        self.gpu.wait(p.ticket)?;
        let slot = p.slot;
        let Some(targets) = self.targets.as_ref() else {
            unreachable!("a frame was submitted without targets")
        };
        let data = readback::read(targets, &targets.host[slot], &p.readback)?;
        let gpu_ms = if p.pass_ms.is_empty() {
            self.slots[slot].timestamps.read_ms()
        } else {
            Vec::new()
        };
        let visible = match (p.culling, self.feature::<Occlusion>()) {
            (true, Some(o)) => {
                Some(o.visibility(slot, self.residency.entries.len(), p.camera.eye)?)
            }
            _ => None,
        };
        let feedback = if p.readback.feedback {
            Some(
                self.residency
                    .update_from_feedback(slot, visible.as_deref())?,
            )
        } else {
            None
        };
        Ok(FrameOutput {
            width: p.width,
            height: p.height,
            hdr: data.hdr,
            ldr: data.ldr,
            samples: data.samples,
            pass_ms: p.pass_ms,
            gpu_ms,
            frame_ms: p.started.elapsed().as_secs_f64() * 1e3,
            feedback,
            aov: match (p.aov, self.feature::<Deferred>()) {
                (true, Some(d)) => Some(d.read_aov(slot, p.probe)?),
                _ => None,
            },
            geometry_t: data.geometry_t.map(|mut gt| {
                // From the anchor plane back to eye distances.
                for (i, t) in gt.iter_mut().enumerate() {
                    if *t < 3.0e38 {
                        let (x, y) = ((i as u32 % p.width) as f64, (i as u32 / p.width) as f64);
                        let t_o = p.camera.anchor_distance(p.anchor, x, y, p.width, p.height);
                        *t = (*t as f64 + t_o) as f32;
                    }
                }
                gt
            }),
        })
    }

    /// The memory report: brick pool by level and every device allocation.
    pub fn mem_report(&self) -> crate::residency::MemReport {
        let bytes = (self.volume_dims.iter().product::<usize>()
            * self.residency.source.dtype().size()) as u64;
        let mut m = crate::residency::MemReport::new(&self.gpu, &self.residency, bytes);
        for (_, p) in &self.features {
            p.report(&mut m);
        }
        m.plan = self
            .last_plan
            .as_ref()
            .map_or(String::new(), |p| p.summary());
        m
    }

    /// What each feature of the last frame holds and made, a line each
    /// (`Feature::describe`), in the plan's order.
    pub fn describe(&self) -> Vec<String> {
        self.features
            .iter()
            .flat_map(|(_, p)| p.describe())
            .collect()
    }

    /// Bytes held on the device by this renderer, by name.
    pub fn memory_report(&self) -> Vec<(String, u64)> {
        let mut v = self.residency.memory();
        for slot in &self.slots {
            v.push((slot.uniforms.name.clone(), slot.uniforms.size));
        }
        v.extend(self.tables.memory());
        if let Some(t) = &self.targets {
            v.extend(t.memory());
        }
        for (_, p) in &self.features {
            v.extend(p.memory());
        }
        v
    }
}

impl Drop for Renderer {
    /// Frames still in flight finish before their resources go.
    fn drop(&mut self) {
        let _ = self.gpu.wait_all();
    }
}

pub(crate) fn f32_bytes(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

#[cfg(test)]
mod interface_tests;
