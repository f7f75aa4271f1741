//! The frame as passes. `Renderer::render` builds the frame's list of
//! passes — geometry (only with meshes), ray setup, ray cast, occlusion
//! (only out of core with culling), blend + tone map, readback — on the
//! frame graph (`crate::gpu::graph`), which derives every barrier and
//! layout transition from what each pass declares it reads and writes.
//! One file per pass, beside its shaders in `glsl/<same name>/`.
//!
//! Lecture: "Enhancements (1)/(2)", "Moving Into The Volume (1)/(2)",
//! "HDR Volume Rendering". Pipelines are created for the modes a frame
//! uses and kept by name (and the ray caster's by its variant key).

pub mod deferred;
pub mod dsm;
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

pub use crate::model::*;
pub use occlusion::MAX_OCCLUSION_QUERIES;
pub use targets::NO_GEOMETRY_T;

use crate::gpu::{
    Bind, Buffer, DescriptorSet, Gpu, GpuResult, Graph, SetLayout, Submission, Ticket, Timestamps,
    SET_FRAME,
};
use crate::residency::Residency;
use crate::volume::Volume;
use ash::vk;
use deferred::Deferred;
use geometry::GeometryPass;
use gpu_allocator::MemoryLocation;
use occlusion::Occlusion;
use post::Post;
use raycast::{Raycast, RaycastKey, ScatterPath};
use raysetup::{RaySetup, RaySetupMode};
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
    /// The apron a frame with these settings needs (see `apron`).
    pub fn apron_for(s: &RenderSettings) -> usize {
        let shaded = s.shading && s.blend != BlendMode::Mip;
        let deferred = s.blend == BlendMode::Iso && s.iso_shading == IsoShading::Deferred;
        let polished = matches!(s.blend, BlendMode::Iso | BlendMode::Hybrid)
            && s.iso_reconstruction.polish_steps() > 0;
        if deferred || polished || (shaded && s.gradients == Gradients::OnTheFly) {
            2
        } else {
            1
        }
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
}

/// A pass added by the caller, after blend + tone map and before readback
/// (tests; later the viewer's overlays). It owns its resources and declares
/// their uses like the built-in passes.
pub trait ExtraPass {
    fn add<'a>(&'a self, graph: &mut Graph<'a>, io: &FrameIo<'a>);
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
    raysetup: RaySetup,
    raycast: Raycast,
    post: Post,
    /// Only for scenes with meshes.
    geometry: Option<GeometryPass>,
    /// Only out of core with culling.
    occlusion: Option<Occlusion>,
    /// Only for deferred isosurface frames.
    deferred: Option<Deferred>,
    /// Only for frames with volume illumination through a shadow volume.
    shadow: Option<light::ShadowVolume>,
    /// Only for frames lit by half-angle slicing.
    half: Option<halfangle::HalfAngle>,
    /// Only for frames lit through deep shadow maps.
    dsm: Option<dsm::DeepShadowMap>,
    /// How deep shadow maps are built (the same map either way; for
    /// measuring the alternatives).
    pub dsm_build: dsm::BuildOptions,
    /// Only for frames whose meshes shadow a lit volume.
    occluders: Option<light::Occluders>,
    extra: Vec<Box<dyn ExtraPass>>,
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
        let dtype_code = residency.source.dtype().gpu_code();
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
        let raysetup = RaySetup::new(gpu, &frame_layout)?;
        let raycast = Raycast::new(dtype_code, &frame_layout, residency.volume_layout())?;
        let post = Post::new(gpu, &frame_layout)?;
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
            raysetup,
            raycast,
            post,
            geometry: None,
            occlusion: None,
            deferred: None,
            shadow: None,
            half: None,
            dsm: None,
            dsm_build: dsm::BuildOptions::default(),
            occluders: None,
            extra: Vec::new(),
        })
    }

    /// Appends a caller's pass to every later frame.
    pub fn push_pass(&mut self, pass: Box<dyn ExtraPass>) {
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
        self.deferred.as_ref().map_or(0, |d| d.flow_iterations())
    }

    /// The shadow volume's layout and how often it was computed (frames
    /// with one).
    pub fn shadow_volume(&self) -> Option<(light::ShadowLayout, u64)> {
        self.shadow.as_ref().map(|sv| (sv.layout, sv.computed))
    }

    /// What the deep shadow map's last build made (frames with one).
    pub fn deep_shadow_map(&self) -> Option<&dsm::DsmStats> {
        self.dsm.as_ref().map(|d| &d.stats)
    }

    /// The deep shadow map read back (frames with one; tests, debugging).
    pub fn read_deep_shadow_map(&self) -> Option<GpuResult<dsm::DsmData>> {
        self.dsm.as_ref().map(|d| {
            self.gpu.wait_all()?;
            d.read(&self.gpu)
        })
    }

    /// Half-angle slicing's slices and light buffer (frames with it).
    pub fn half_angle(&self) -> Option<halfangle::HalfAngleGeometry> {
        self.half.as_ref().and_then(|h| h.geometry)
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

    /// Finishes every frame in flight, oldest first.
    pub fn flush(&mut self) -> GpuResult<Vec<FrameOutput>> {
        let mut v = Vec::new();
        while !self.pending.is_empty() {
            v.push(self.finish_oldest()?);
        }
        Ok(v)
    }

    /// Prepares what frame `f` needs (TF tables, classification, pipelines,
    /// targets, uniforms), builds its passes and submits them. Updates of
    /// device data outside the frame (uploads) go through `Gpu::submit`,
    /// which first waits for the frames in flight.
    fn submit(&mut self, f: &Frame) -> GpuResult<()> {
        assert_eq!(
            f.volume.dims, self.volume_dims,
            "Renderer::render: a different volume than the one uploaded"
        );
        assert_eq!(
            f.volume.spacing, self.volume_spacing,
            "Renderer::render: volume spacing changed"
        );
        let started = Instant::now();
        let s = f.settings;
        let apron = self.residency.layout().apron;
        if RendererOptions::apron_for(s) > apron {
            return Err(crate::gpu::GpuError::Limit(format!(
                "this frame needs bricks with a 2-voxel apron (central-difference gradients, the tri-cubic filter or Catmull-Rom isosurfaces) but the renderer has {apron}: create it with RendererOptions::apron = 2 (the CLI chooses it from the scene; --apron 2)"
            )));
        }
        crate::model::check_camera_precision(f.camera, f.volume)
            .map_err(crate::gpu::GpuError::Limit)?;
        let gpu = self.gpu.clone();
        let slot = self.next_slot;
        self.next_slot = (slot + 1) % self.slots.len();

        // What this frame needs: the TF tables, the classification, the
        // pipelines and targets of the passes it runs.
        let stage = if s.raycast_stage == RaycastStage::Fragment && !gpu.fragment_stores {
            RaycastStage::Compute
        } else {
            s.raycast_stage
        };
        let deferred =
            s.blend == BlendMode::Iso && s.iso_shading == crate::model::IsoShading::Deferred;
        // A one-pass isosurface frame asked for its AOVs runs its ray
        // caster as the probe (the intersection pass with the frame's own
        // blend and shading): hit and shading gradient.
        let probe =
            f.readback_aov && !deferred && matches!(s.blend, BlendMode::Iso | BlendMode::Hybrid);
        // Deferred frames shade in their own pass (from the curvature
        // pass's normals): the intersection pass is unshaded.
        // Volume illumination lights DVR samples instead of Blinn-Phong.
        let scatter = s.scatter_lit();
        let iso_lit = s.iso_lit() || s.hybrid_lit();
        // Surface shading on a TF range keeps gradients for those samples
        // (half-angle slicing takes its own central differences).
        let shading = match scatter {
            None => s.shading && s.blend != BlendMode::Mip && !deferred,
            // The lit isosurfaces need their gradients (the deferred
            // pipeline's shading pass takes the curvature pass's).
            Some(_) if iso_lit => !deferred,
            Some(sc) => {
                sc.surface.is_some()
                    && !matches!(sc.shadows, crate::model::scatter::Shadows::HalfAngle { .. })
            }
        };
        let corrected = matches!(s.blend, BlendMode::Dvr | BlendMode::Hybrid)
            .then(|| (s.step_world(f.volume), s.unit(f.volume)));
        // Style TFs colour DVR samples and hybrid surfaces from their
        // gradients (shaded or not: the styles are the lighting).
        let style_parts = matches!(s.blend, BlendMode::Dvr | BlendMode::Hybrid)
            .then(|| s.style.volume_style_parts())
            .flatten();
        let style = style_parts.is_some() && scatter.is_none();
        self.tables.ensure_tf(
            &gpu,
            f.tf,
            s.tf_size,
            corrected,
            style_parts.as_ref().map(|p| &p.0[..]),
        )?;
        self.tables.ensure_styles(&gpu, style.then_some(&s.style))?;
        let grad_pool = (shading || style) && s.gradients == Gradients::Precomputed;
        self.residency.set_gradients(grad_pool)?;
        let iso_values: Vec<f64> = s.isosurfaces.iter().map(|i| i.value).collect();
        self.residency.classify(
            f.volume,
            f.tf,
            f.value_map,
            crate::residency::ClassifyMode {
                blend: s.blend,
                skipping: s.skipping,
                iso_value: s.iso_value,
                iso_values: &iso_values,
                clip: &s.clip,
            },
        )?;
        let mut key = RaycastKey {
            stage,
            feedback: self.residency.classification.out_of_core,
            grad_pool,
            pools: self.residency.pool.len() as u8,
            packed: self.residency.packed,
            blend: s.blend,
            shading,
            style,
            // Pre-integrated tables hold TF colours: style TFs sample.
            preint: s.preintegrated && s.blend == BlendMode::Dvr && !style && scatter.is_none(),
            scatter: ScatterPath::of(scatter),
            mesh_shadows: false,
            jitter: s.jitter,
            deferred: deferred || probe,
            probe,
        };
        let meshes = f.geometry.filter(|g| !g.is_empty());
        // Meshes occlude the light of a lit volume with shadows.
        let occluding = meshes.filter(|_| key.scatter.shadowed());
        key.mesh_shadows = key.scatter == ScatterPath::ShadowVolume && occluding.is_some();
        match occluding {
            Some(g) => light::Occluders::ensure(&mut self.occluders, &gpu, g)?,
            None => self.occluders = None,
        }
        if let Some(g) = meshes {
            if self.geometry.is_none() {
                self.geometry = Some(GeometryPass::new(&gpu, &self.frame_layout)?);
            }
            if let Some(p) = self.geometry.as_mut() {
                p.upload(&gpu, g)?;
                // Meshes receive shadows through deep shadow maps.
                p.ensure_lit(
                    &gpu,
                    &self.frame_layout,
                    key.scatter == ScatterPath::DeepShadowMap,
                )?;
            }
            self.raysetup.ensure_geometry(&gpu, &self.frame_layout)?;
            self.post.ensure_geometry(&gpu)?;
        }
        let with_geometry = meshes.is_some();
        self.raysetup.update_boxes(&gpu, &self.residency)?;
        if key.preint {
            self.tables.ensure_preint(
                &gpu,
                f.tf,
                s.preint_size,
                s.step_world(f.volume),
                s.unit(f.volume),
            )?;
        }
        if key.scatter != ScatterPath::HalfAngle {
            self.raycast.ensure(&gpu, key)?;
        }
        if deferred || probe {
            if self.deferred.is_none() {
                self.deferred = Some(Deferred::new(
                    &gpu,
                    self.residency.source.dtype().gpu_code(),
                    &self.frame_layout,
                    self.residency.volume_layout(),
                )?);
            }
            if let Some(d) = self.deferred.as_mut() {
                d.ensure(&gpu, s.width, s.height, key.pools, key.packed)?;
                d.ensure_style(&gpu, &s.style)?;
                d.ensure_lit(&gpu, deferred && iso_lit)?;
                // The flow's history holds for one view of one surface
                // (the key is built only for frames with a flow).
                let flow = s.style.curvature_flow.as_ref().filter(|_| deferred);
                let key = || {
                    let c = f.camera;
                    let mut key: Vec<u64> = [c.eye, c.target, c.up]
                        .iter()
                        .flat_map(|v| v.to_array())
                        .chain([
                            c.fov_y,
                            s.iso_value,
                            s.step,
                            f.value_map.slope,
                            f.value_map.intercept,
                        ])
                        .chain(f.volume.spacing)
                        .chain([f.volume.range.0, f.volume.range.1])
                        .map(f64::to_bits)
                        .collect();
                    key.extend(f.volume.dims.map(|x| x as u64));
                    if let Some(fl) = flow {
                        key.extend([fl.blend.to_bits(), fl.length.to_bits(), fl.along_k2 as u64]);
                    }
                    key
                };
                d.ensure_flow(&gpu, flow, key)?;
                if f.readback_aov {
                    d.ensure_aov(&gpu, slot)?;
                }
            }
        } else if self.deferred.as_ref().is_some_and(|d| d.targets.is_some()) {
            // No image exists unless the frame uses it.
            if let Some(d) = self.deferred.as_mut() {
                d.targets = None;
                d.flow = None;
            }
        }
        if self
            .targets
            .as_ref()
            .map(|t| (t.width, t.height, t.geometry.is_some()))
            != Some((s.width, s.height, with_geometry))
        {
            self.targets = None;
            self.targets = Some(Targets::new(
                &gpu,
                s.width,
                s.height,
                with_geometry,
                self.slots.len(),
            )?);
        }
        if let (ScatterPath::ShadowVolume, Some(sc)) = (key.scatter, scatter) {
            if self.shadow.is_none() {
                self.shadow = Some(light::ShadowVolume::new(
                    &gpu,
                    self.residency.source.dtype().gpu_code(),
                    &self.frame_layout,
                    self.residency.volume_layout(),
                )?);
            }
            if let Some(sv) = self.shadow.as_mut() {
                sv.prepare(
                    &gpu,
                    f,
                    sc,
                    &self.residency,
                    key.pools,
                    key.packed,
                    self.occluders.as_ref(),
                )?;
            }
        } else {
            // No shadow volume exists unless the frame uses it.
            self.shadow = None;
        }
        if let (ScatterPath::HalfAngle, Some(sc)) = (key.scatter, scatter) {
            if self.half.is_none() {
                self.half = Some(halfangle::HalfAngle::new(
                    &gpu,
                    self.residency.source.dtype().gpu_code(),
                    &self.frame_layout,
                    self.residency.volume_layout(),
                )?);
            }
            if let Some(h) = self.half.as_mut() {
                h.prepare(
                    &gpu,
                    f,
                    sc,
                    &self.residency,
                    key.pools,
                    key.packed,
                    occluding,
                )?;
            }
        } else {
            self.half = None;
        }
        if key.scatter == ScatterPath::DeepShadowMap {
            if self.dsm.is_none() {
                self.dsm = Some(dsm::DeepShadowMap::new(
                    &gpu,
                    self.residency.source.dtype().gpu_code(),
                    &self.frame_layout,
                    self.residency.volume_layout(),
                )?);
            }
        } else {
            // No deep shadow map exists unless the frame uses it.
            self.dsm = None;
        }
        let compute_shadow = self.shadow.as_mut().is_some_and(|sv| sv.take_stale());
        let mut block = uniforms::FrameUniforms::new(f, &self.residency);
        if let Some(sv) = &self.shadow {
            block.shadow = sv.layout.uniform();
        }
        if let Some(g) = self.half.as_ref().and_then(|h| h.geometry) {
            g.set_uniforms(&mut block);
        }
        self.slots[slot].uniforms.write(0, block.bytes())?;
        // Occlusion culling (out of core).
        let culling = if key.feedback && s.occlusion_culling {
            Occlusion::candidates(&self.residency)
        } else {
            None
        };
        if let Some(c) = &culling {
            if self.occlusion.is_none() {
                self.occlusion = Some(Occlusion::new(&gpu, &self.frame_layout, self.slots.len())?);
            }
            if let Some(o) = self.occlusion.as_mut() {
                if with_geometry {
                    o.ensure_geometry(&gpu)?;
                }
                o.prepare(slot, &self.residency, f.volume, c)?;
            }
        }
        self.residency.update_volume_set(slot)?;

        // The frame's passes.
        let Some(targets) = self.targets.as_ref() else {
            unreachable!("targets were just created")
        };
        let FrameSlot {
            set: frame_set,
            timestamps,
            ..
        } = &mut self.slots[slot];
        let io = FrameIo {
            gpu: &gpu,
            frame_set: &*frame_set,
            targets,
            host: &targets.host[slot],
            slot,
            residency: &self.residency,
            eye: f.camera.eye.to_array().map(|x| x as f32),
        };
        let readback = ReadbackMode {
            hdr: f.readback_hdr,
            geometry: with_geometry,
            feedback: key.feedback,
        };
        if let (Some(sc), Some(d)) = (
            scatter.filter(|_| key.scatter == ScatterPath::DeepShadowMap),
            self.dsm.as_mut(),
        ) {
            // Built (layer by layer, synchronously) before the frame when
            // what it depends on changed.
            let tf_table = self.tables.tf().expect("TF table");
            d.build = self.dsm_build;
            d.ensure(
                &io,
                f,
                sc,
                key.pools,
                key.packed,
                self.occluders.as_ref(),
                tf_table,
                self.raysetup.proxy_boxes(),
            )?;
        }
        let mut graph = Graph::new();
        if let (true, Some(p)) = (with_geometry, self.geometry.as_ref()) {
            let light = match (self.dsm.as_ref(), self.occluders.as_ref()) {
                (Some(d), Some(o)) => Some(geometry::MeshLight {
                    dsm_index: &d.index,
                    dsm_nodes: &d.nodes,
                    occluders: o,
                }),
                _ => None,
            };
            p.add(&mut graph, &io, light)?;
        }
        let near_plane_cuts = RaySetup::near_plane_cuts(f.camera, s, &self.residency);
        let mode = RaySetupMode {
            near_plane_cuts,
            exact_order: RaySetup::exact_order(
                near_plane_cuts,
                f.camera,
                0.5 * (f.volume.box_min() + f.volume.box_max()),
                crate::model::min_spacing(f.volume),
            ),
            geometry: with_geometry,
        };
        self.raysetup.add(&mut graph, &io, mode)?;
        let deferred_pass = self.deferred.as_ref().filter(|_| deferred || probe);
        let hit = deferred_pass
            .and_then(|d| d.targets.as_ref())
            .map(|t| (&t.hit, &t.normal));
        if let (true, Some(sv)) = (compute_shadow, self.shadow.as_ref()) {
            sv.add(
                &mut graph,
                &io,
                key.pools,
                key.packed,
                self.occluders.as_ref(),
            )?;
        }
        if let (ScatterPath::HalfAngle, Some(h)) = (key.scatter, self.half.as_ref()) {
            let tf_table = self.tables.tf().expect("TF table");
            h.add(
                &mut graph,
                &io,
                tf_table,
                key.pools,
                key.packed,
                self.occluders.as_ref(),
            )?;
        } else {
            self.raycast.add(
                &mut graph,
                &io,
                key,
                &self.tables,
                hit,
                match (self.shadow.as_ref(), self.dsm.as_ref()) {
                    (Some(sv), _) => Some((&sv.index, &sv.pool)),
                    (None, Some(d)) => Some((&d.index, &d.nodes)),
                    _ => None,
                },
            )?;
        }
        if let Some(d) = deferred_pass {
            let tf_table = self.tables.tf().expect("TF table");
            d.add(
                &mut graph,
                &io,
                key.pools,
                key.packed,
                f.readback_aov,
                probe,
                s.shading || !s.style.is_plain() || iso_lit,
                tf_table,
                self.dsm
                    .as_ref()
                    .filter(|_| iso_lit && !probe)
                    .map(|m| (&m.index, &m.nodes)),
            )?;
        }
        if let (Some(_), Some(o)) = (&culling, self.occlusion.as_ref()) {
            o.add(&mut graph, &io, with_geometry)?;
        }
        self.post.add(&mut graph, &io, with_geometry)?;
        for p in &self.extra {
            p.add(&mut graph, &io);
        }
        readback::add(&mut graph, &io, &readback);
        let label = format!("frame ({})", graph.pass_names().join(", "));
        let (ticket, pass_ms) = if f.split_passes {
            // Per-pass submissions, each timed by wall clock (benchmarks).
            let times = graph.run(&gpu, timestamps, Submission::PerPass, &label)?;
            (Ticket::COMPLETE, times.pass_ms)
        } else {
            (graph.submit(&gpu, timestamps, &label)?, Vec::new())
        };
        self.pending.push_back(Pending {
            ticket,
            slot,
            started,
            width: s.width,
            height: s.height,
            readback,
            culling: culling.is_some(),
            aov: (deferred || probe) && f.readback_aov,
            probe,
            camera: *f.camera,
            anchor: f
                .camera
                .ray_anchor(0.5 * (f.volume.box_min() + f.volume.box_max()))
                .1,
            pass_ms,
        });
        Ok(())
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
        let visible = match (p.culling, self.occlusion.as_ref()) {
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
            aov: match (p.aov, self.deferred.as_ref()) {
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
        m.shadow_volume =
            self.shadow
                .as_ref()
                .map(|sv| crate::residency::report::ShadowVolumeReport {
                    cell: sv.layout.cell,
                    points_per_slot: sv.layout.points,
                    slots: sv.layout.slots,
                    lights: sv.layout.lights,
                    mesh_visibility: sv.layout.mesh,
                    pool_bytes: sv.layout.pool_bytes(),
                    computed: sv.computed,
                });
        m.deep_shadow_map = self.dsm.as_ref().map(|d| d.stats.clone());
        m
    }

    /// The meshes as occluders of the light (frames whose meshes shadow
    /// a lit volume): hierarchy nodes and triangles.
    pub fn occluders(&self) -> Option<(u64, u64)> {
        self.occluders
            .as_ref()
            .map(|o| (o.nodes.size / 32, o.triangles.size / 48))
    }

    /// Device bytes of the occluders (0 without).
    pub fn occluder_bytes(&self) -> u64 {
        self.occluders
            .as_ref()
            .map_or(0, |o| o.nodes.size + o.triangles.size)
    }

    /// Bytes held on the device by this renderer, by name.
    pub fn memory_report(&self) -> Vec<(String, u64)> {
        let mut v = self.residency.memory();
        v.extend(self.raysetup.memory());
        for slot in &self.slots {
            v.push((slot.uniforms.name.clone(), slot.uniforms.size));
        }
        v.extend(self.tables.memory());
        if let Some(t) = &self.targets {
            v.extend(t.memory());
        }
        if let Some(g) = &self.geometry {
            v.extend(g.memory());
        }
        if let Some(o) = &self.occlusion {
            v.extend(o.memory());
        }
        if let Some(d) = &self.deferred {
            v.extend(d.memory());
        }
        if let Some(d) = &self.dsm {
            v.extend(d.memory());
        }
        if let Some(sv) = &self.shadow {
            v.extend(sv.memory());
        }
        if let Some(h) = &self.half {
            v.extend(h.memory());
        }
        if let Some(o) = &self.occluders {
            v.extend(o.memory());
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
