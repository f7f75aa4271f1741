//! The frame: ray setup (ray start position and ray length images from the
//! proxy geometry, camera inside handled as a near-plane fill), ray casting into the HDR
//! compositing buffer, tone mapping, readback.
//!
//! Lecture: "Enhancements (1)/(2)", "Moving Into The Volume (1)/(2)",
//! "HDR Volume Rendering". Pipelines are created lazily for the modes a
//! frame uses and cached by their specialization constants.

pub mod camera;
pub mod clip;
pub mod shading;

pub use camera::Camera;
pub use clip::{ClipPlane, ClipState, MAX_CLIP_PLANES};
pub use shading::Light;

impl Default for RaycastStage {
    /// Fragment: on lavapipe (2 cores, bonsai 256^3 u8 bricked 32^3 with
    /// empty-space skipping, 512x512, step 0.5, unshaded, 31.8 M samples)
    /// the fragment stage took 485 / 485 ms per frame against 639 / 622 ms
    /// for the 8x8 compute shader (alternating runs), 1.3x faster; the
    /// project's lavapipe notes measured the same order without bricking
    /// (374 vs 423 ms). Both stages share glsl/include/raycast.glsl.
    fn default() -> Self {
        RaycastStage::Fragment
    }
}

use crate::gpu::{
    memory_barrier, Bind, BindingKind as BK, Buffer, Gpu, GpuResult, GraphicsDesc, Image, Pipeline,
    Spec, Timestamps,
};
use crate::residency::Residency;
use crate::shaders;
use crate::tf::TransferFunction;
use crate::volume::Volume;
use ash::vk;
use glam::DVec3;
use gpu_allocator::MemoryLocation;
use std::collections::HashMap;
use std::time::Instant;

/// How samples along a ray are combined.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum BlendMode {
    /// Front-to-back emission-absorption compositing.
    Dvr,
    /// Maximum intensity projection (the TF colours the maximum).
    Mip,
    /// The first crossing of `iso_value` along the ray, refined by
    /// bisection, opaque, coloured by the TF's colour at the iso value.
    Iso,
}

/// Which shader stage runs the ray caster. Measured on lavapipe (2 cores,
/// bonsai 256^3 u8 at 512x512, step 0.5, unshaded; see the comment at
/// `RaycastStage::default`): the faster one is the default.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum RaycastStage {
    /// A compute shader in 8x8 tiles writing the compositing buffer as a storage image.
    Compute,
    /// A fragment shader on a full-screen triangle writing it as a colour attachment.
    Fragment,
}

/// Where shading gets its gradients.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Gradients {
    /// Central differences precomputed per voxel (16-bit) in a second pool
    /// and filtered trilinearly: one extra fetch group per sample instead
    /// of six trilinear samples; costs 8 bytes per voxel of the budget.
    Precomputed,
    /// Six extra trilinear samples per shaded sample; no extra memory.
    OnTheFly,
}

/// Tone-map operator applied to the HDR image before 8-bit output.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum ToneMap {
    Clamp,
    Reinhard,
    Aces,
}

impl ToneMap {
    fn code(self) -> f32 {
        match self {
            ToneMap::Clamp => 0.0,
            ToneMap::Reinhard => 1.0,
            ToneMap::Aces => 2.0,
        }
    }
}

/// Everything about a frame except the volume, the TF and the camera.
#[derive(Clone, Debug, PartialEq)]
pub struct RenderSettings {
    pub width: u32,
    pub height: u32,
    /// Sample distance in voxels (of the smallest spacing).
    pub step: f64,
    pub blend: BlendMode,
    pub shading: bool,
    pub preintegrated: bool,
    pub jitter: bool,
    /// Rays stop once their accumulated alpha reaches this.
    pub early_termination: f64,
    pub background: [f64; 4],
    pub exposure: f64,
    pub tonemap: ToneMap,
    /// World length the TF opacities refer to; `None` = smallest spacing.
    pub opacity_unit: Option<f64>,
    /// Seeds the jitter pattern (the bench varies it per frame).
    pub frame_index: u32,
    /// Entries of the 1D TF table.
    pub tf_size: usize,
    /// Side of the pre-integrated table.
    pub preint_size: usize,
    /// Shader stage of the ray caster.
    pub raycast_stage: RaycastStage,
    /// Out-of-core level bias in levels (negative: finer than one voxel per
    /// pixel; -64 asks for full resolution everywhere).
    pub lod_bias: f64,
    /// Gradient source for shading.
    pub gradients: Gradients,
    /// Out of core: test brick boxes against this frame's opaque depth with
    /// occlusion queries; hidden bricks are not requested and are evicted first.
    pub occlusion_culling: bool,
    /// Empty-space skipping (TF classification of bricks and cells). Off:
    /// the plain bounding-box ray caster, every sample taken.
    pub skipping: bool,
    /// Isosurface value in data units (`BlendMode::Iso`).
    pub iso_value: f64,
    /// Bisection steps refining an isosurface hit.
    pub iso_refine: u32,
    /// Clip planes and crop box.
    pub clip: ClipState,
}

impl Default for RenderSettings {
    fn default() -> Self {
        RenderSettings {
            width: 512,
            height: 512,
            step: 0.5,
            blend: BlendMode::Dvr,
            shading: true,
            preintegrated: false,
            jitter: true,
            early_termination: 0.99,
            background: [0.0, 0.0, 0.0, 1.0],
            exposure: 1.0,
            tonemap: ToneMap::Clamp,
            opacity_unit: None,
            frame_index: 0,
            tf_size: 4096,
            preint_size: 256,
            raycast_stage: RaycastStage::default(),
            lod_bias: 0.0,
            gradients: Gradients::Precomputed,
            occlusion_culling: true,
            skipping: true,
            iso_value: 0.5,
            iso_refine: 10,
            clip: ClipState::default(),
        }
    }
}

/// The mapping of stored voxel values to the TF's data values
/// (physical = slope * stored + intercept, e.g. DICOM rescale to HU).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ValueMap {
    pub slope: f64,
    pub intercept: f64,
}

impl Default for ValueMap {
    fn default() -> Self {
        ValueMap {
            slope: 1.0,
            intercept: 0.0,
        }
    }
}

impl RenderSettings {
    pub fn step_world(&self, volume: &Volume) -> f64 {
        self.step * min_spacing(volume)
    }
    pub fn unit(&self, volume: &Volume) -> f64 {
        self.opacity_unit.unwrap_or_else(|| min_spacing(volume))
    }
    pub fn validate(&self) -> Result<(), String> {
        if self.width == 0 || self.height == 0 || self.width > 16384 || self.height > 16384 {
            return Err(format!(
                "image size {}x{} must be within 1..=16384",
                self.width, self.height
            ));
        }
        if !(self.step > 0.0 && self.step.is_finite() && self.step >= 1e-3) {
            return Err(format!(
                "step {} must be a finite number >= 0.001 voxels",
                self.step
            ));
        }
        if !(self.early_termination > 0.0 && self.early_termination <= 1.0) {
            return Err(format!(
                "early_termination {} must be in (0, 1]",
                self.early_termination
            ));
        }
        if !(self.exposure.is_finite() && self.exposure > 0.0) {
            return Err(format!("exposure {} must be positive", self.exposure));
        }
        if let Some(u) = self.opacity_unit {
            if !(u > 0.0 && u.is_finite()) {
                return Err(format!("opacity_unit {u} must be positive"));
            }
        }
        if self.tf_size < 2 || self.preint_size < 2 {
            return Err("table sizes must be at least 2".into());
        }
        if !self.iso_value.is_finite() {
            return Err(format!("iso_value {} must be finite", self.iso_value));
        }
        if self.iso_refine > 40 {
            return Err(format!("iso_refine {} must be at most 40", self.iso_refine));
        }
        self.clip.validate()
    }
}

pub fn min_spacing(v: &Volume) -> f64 {
    v.spacing.iter().cloned().fold(f64::INFINITY, f64::min)
}

/// Light direction toward the light for a camera (headlight when unset).
pub fn light_direction(light: &Light, camera: &Camera) -> DVec3 {
    light
        .direction
        .map(|d| d.normalize())
        .unwrap_or_else(|| -camera.basis().2)
}

/// Zero-gradient threshold: a gradient below 1e-6 of the value range per
/// voxel has no meaningful direction (f32 differences of equal values are
/// exactly zero; rounding noise of large values stays below this).
pub fn gradient_eps(v: &Volume) -> f64 {
    let r = (v.range.1 - v.range.0)
        .abs()
        .max(v.range.1.abs())
        .max(1e-30);
    1e-6 * r / min_spacing(v)
}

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

struct Targets {
    width: u32,
    height: u32,
    ray_start: Image,
    ray_length: Image,
    depth: Image,
    compositing: Image,
    output: Image,
    samples: Buffer,
    readback_hdr: Buffer,
    readback_ldr: Buffer,
    /// Only for frames with meshes.
    geometry: Option<GeometryTargets>,
}

/// The geometry pass's outputs: lit colour (alpha 1 where covered) and
/// the ray parameter of the nearest surface (3.4e38 where none).
struct GeometryTargets {
    color: Image,
    t: Image,
    readback_t: Buffer,
}

/// Geometry buffers on the device (world-space triangles of the scene).
struct GeometryBuffers {
    positions: Buffer,
    normals: Buffer,
    indices: Buffer,
    materials: Buffer,
    triangles: u32,
    hash: u64,
}

/// The clear value of the geometry ray-parameter image: no surface.
pub const NO_GEOMETRY_T: f32 = 3.4e38;

impl Targets {
    /// Makes the depth image ready for a pass that clears it, after any
    /// earlier depth pass (contents discarded).
    fn discard_depth(&self, cmd: vk::CommandBuffer) {
        use vk::AccessFlags2 as A;
        use vk::PipelineStageFlags2 as S;
        self.depth.barrier(
            cmd,
            vk::ImageLayout::UNDEFINED,
            vk::ImageLayout::DEPTH_ATTACHMENT_OPTIMAL,
            S::EARLY_FRAGMENT_TESTS | S::LATE_FRAGMENT_TESTS,
            A::DEPTH_STENCIL_ATTACHMENT_WRITE | A::DEPTH_STENCIL_ATTACHMENT_READ,
            S::EARLY_FRAGMENT_TESTS | S::LATE_FRAGMENT_TESTS,
            A::DEPTH_STENCIL_ATTACHMENT_WRITE | A::DEPTH_STENCIL_ATTACHMENT_READ,
        );
    }

    fn new(gpu: &Gpu, width: u32, height: u32, with_geometry: bool) -> GpuResult<Self> {
        let att_storage = vk::ImageUsageFlags::COLOR_ATTACHMENT | vk::ImageUsageFlags::STORAGE;
        let px = width as u64 * height as u64;
        let geometry = if with_geometry {
            Some(GeometryTargets {
                color: Image::new_2d(
                    gpu,
                    "geometry_color",
                    width,
                    height,
                    vk::Format::R32G32B32A32_SFLOAT,
                    att_storage,
                )?,
                t: Image::new_2d(
                    gpu,
                    "geometry_ray_parameter",
                    width,
                    height,
                    vk::Format::R32_SFLOAT,
                    att_storage | vk::ImageUsageFlags::TRANSFER_SRC,
                )?,
                readback_t: Buffer::new(
                    gpu,
                    "readback_geometry_ray_parameter",
                    px * 4,
                    vk::BufferUsageFlags::TRANSFER_DST,
                    MemoryLocation::GpuToCpu,
                )?,
            })
        } else {
            None
        };
        Ok(Targets {
            geometry,
            width,
            height,
            ray_start: Image::new_2d(
                gpu,
                "ray_start_image",
                width,
                height,
                vk::Format::R32G32B32A32_SFLOAT,
                att_storage,
            )?,
            ray_length: Image::new_2d(
                gpu,
                "ray_length_image",
                width,
                height,
                vk::Format::R32_SFLOAT,
                att_storage,
            )?,
            depth: Image::new_2d(
                gpu,
                "raysetup_depth",
                width,
                height,
                vk::Format::D32_SFLOAT,
                vk::ImageUsageFlags::DEPTH_STENCIL_ATTACHMENT,
            )?,
            compositing: Image::new_2d(
                gpu,
                "compositing_buffer",
                width,
                height,
                vk::Format::R32G32B32A32_SFLOAT,
                vk::ImageUsageFlags::STORAGE
                    | vk::ImageUsageFlags::TRANSFER_SRC
                    | vk::ImageUsageFlags::COLOR_ATTACHMENT,
            )?,
            output: Image::new_2d(
                gpu,
                "output_image",
                width,
                height,
                vk::Format::R8G8B8A8_UNORM,
                vk::ImageUsageFlags::STORAGE | vk::ImageUsageFlags::TRANSFER_SRC,
            )?,
            // Per pixel: the samples taken, then the eye distance at which the
            // ray became opaque (occlusion culling).
            samples: Buffer::new(
                gpu,
                "samples_taken",
                px * 8,
                vk::BufferUsageFlags::STORAGE_BUFFER,
                MemoryLocation::GpuToCpu,
            )?,
            readback_hdr: Buffer::new(
                gpu,
                "readback_hdr",
                px * 16,
                vk::BufferUsageFlags::TRANSFER_DST,
                MemoryLocation::GpuToCpu,
            )?,
            readback_ldr: Buffer::new(
                gpu,
                "readback_ldr",
                px * 4,
                vk::BufferUsageFlags::TRANSFER_DST,
                MemoryLocation::GpuToCpu,
            )?,
        })
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
struct RaycastKey {
    stage: RaycastStage,
    feedback: bool,
    grad_pool: bool,
    blend: BlendMode,
    shading: bool,
    preint: bool,
    jitter: bool,
}

/// GPU volume renderer for one volume; lazily builds what frames need.
pub struct Renderer {
    gpu: Gpu,
    volume_dims: [usize; 3],
    volume_spacing: [f64; 3],
    dtype_code: u32,
    pub residency: Residency,
    boxes: Buffer,
    box_count: u32,
    boxes_generation: u64,
    frame_ubo: Buffer,
    tf_table: Option<(Buffer, usize)>,
    tf_cache: Option<(TransferFunction, (f64, f64), usize, Option<(u64, u64)>)>,
    preint_table: Option<Buffer>,
    preint_cache: Option<(TransferFunction, (f64, f64), usize, u64, u64)>,
    dummy: Buffer,
    targets: Option<Targets>,
    /// Nearest back faces; nearest front faces and ray length with exact
    /// depth (the near plane may cut a proxy box) and with rasterized depth.
    raysetup: Option<[Pipeline; 5]>,
    raycast: HashMap<RaycastKey, Pipeline>,
    tonemap: Option<Pipeline>,
    occlusion: Option<Occlusion>,
    timestamps: Timestamps,
    /// Meshes: buffers and the pipelines that exist only with geometry
    /// (mesh pass, ray length cut at the geometry, blend + tone map).
    geometry: Option<GeometryBuffers>,
    geometry_pipelines: Option<[Pipeline; 4]>,
}

/// What one frame renders.
pub struct Frame<'a> {
    pub volume: &'a Volume,
    pub tf: &'a TransferFunction,
    pub value_map: ValueMap,
    pub camera: &'a Camera,
    pub light: &'a Light,
    pub settings: &'a RenderSettings,
    /// Submit each pass separately and time it by wall clock (benchmarks).
    pub split_passes: bool,
    /// Opaque meshes in the volume (`None` or empty: no geometry pass).
    pub geometry: Option<&'a crate::geometry::Geometry>,
    /// Read the HDR compositing buffer (and with meshes the geometry ray
    /// parameters) back into `FrameOutput` (off: only the 8-bit image and
    /// the sample counts come back, as a viewer or VTK's timed frames do;
    /// `hdr` is then empty).
    pub readback_hdr: bool,
}

const UBO_WORDS: usize = 148;

/// Candidate bricks per frame for occlusion culling (more: culling is
/// skipped that frame and every brick counts as visible).
pub const MAX_OCCLUSION_QUERIES: u32 = 8192;

/// Occlusion-culling pass: opaque depth from the ray caster, brick boxes
/// tested against it with one occlusion query each.
struct Occlusion {
    depth: Pipeline,
    /// The opaque depth including the meshes (frames with geometry).
    depth_geometry: Option<Pipeline>,
    boxes: Pipeline,
    queries: crate::gpu::OcclusionQueries,
    box_buffer: Buffer,
    boxes_cpu: Vec<[f32; 8]>,
}

/// How a renderer bricks and budgets its volume.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RendererOptions {
    /// Brick payload edge in voxels (power of two); `None` picks by size.
    pub brick_size: Option<usize>,
    /// Brick-pool byte budget (also bounded by the device).
    pub brick_budget: u64,
}

impl Default for RendererOptions {
    fn default() -> Self {
        RendererOptions {
            brick_size: None,
            brick_budget: 256 << 20,
        }
    }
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
        let residency = Residency::new(gpu, volume, brick, opts.brick_budget)?;
        let boxes = Buffer::new(
            gpu,
            "proxy_boxes",
            32,
            vk::BufferUsageFlags::STORAGE_BUFFER,
            MemoryLocation::GpuOnly,
        )?;
        let frame_ubo = Buffer::new(
            gpu,
            "frame_uniforms",
            (UBO_WORDS * 4) as u64,
            vk::BufferUsageFlags::UNIFORM_BUFFER,
            MemoryLocation::CpuToGpu,
        )?;
        let dummy = Buffer::new(
            gpu,
            "unused_binding",
            16,
            vk::BufferUsageFlags::STORAGE_BUFFER,
            MemoryLocation::GpuOnly,
        )?;
        Ok(Renderer {
            gpu: gpu.clone(),
            volume_dims: volume.dims,
            volume_spacing: volume.spacing,
            dtype_code: residency.source.dtype().gpu_code(),
            residency,
            boxes,
            box_count: 0,
            boxes_generation: 0,
            frame_ubo,
            tf_table: None,
            tf_cache: None,
            preint_table: None,
            preint_cache: None,
            dummy,
            targets: None,
            raysetup: None,
            raycast: HashMap::new(),
            tonemap: None,
            occlusion: None,
            timestamps: Timestamps::new(gpu, 8)?,
            geometry: None,
            geometry_pipelines: None,
        })
    }

    /// The 1D TF table. For DVR the opacities are stored already corrected
    /// for the step (`corrected = Some((h, unit))`): no pow() per sample.
    /// Interpolating corrected opacities instead of correcting interpolated
    /// ones differs by at most |d^2 alpha/da^2| (da)^2 / 8 with da the table's
    /// opacity step between entries (<= 1/4095 for the TFs here): below 1e-7.
    fn ensure_tf(
        &mut self,
        tf: &TransferFunction,
        n: usize,
        corrected: Option<(f64, f64)>,
    ) -> GpuResult<()> {
        let domain = tf.domain();
        let key = (
            tf.clone(),
            domain,
            n,
            corrected.map(|(h, u)| (h.to_bits(), u.to_bits())),
        );
        if self.tf_cache.as_ref() == Some(&key) {
            return Ok(());
        }
        let mut entries = tf.table(n, domain);
        if let Some((h, unit)) = corrected {
            for e in &mut entries {
                e[3] = crate::tf::correct_opacity(e[3] as f64, h, unit) as f32;
            }
        }
        let table: Vec<f32> = entries.into_iter().flatten().collect();
        let bytes = f32_bytes(&table);
        match &self.tf_table {
            Some((buf, m)) if *m == n => buf.fill_from(&bytes)?,
            _ => {
                self.tf_table = Some((
                    Buffer::upload(
                        &self.gpu,
                        "tf_table",
                        &bytes,
                        vk::BufferUsageFlags::STORAGE_BUFFER,
                    )?,
                    n,
                ))
            }
        }
        self.tf_cache = Some(key);
        Ok(())
    }

    fn ensure_preint(
        &mut self,
        tf: &TransferFunction,
        n: usize,
        step: f64,
        unit: f64,
    ) -> GpuResult<()> {
        let domain = tf.domain();
        let key = (tf.clone(), domain, n, step.to_bits(), unit.to_bits());
        if self.preint_cache.as_ref() == Some(&key) {
            return Ok(());
        }
        // 32 sub-steps per segment: the table's own integration error is
        // O((1/32)^2) relative for smooth TFs (midpoint rule).
        let table: Vec<f32> = tf
            .preintegrated(n, domain, step, unit, 32)
            .into_iter()
            .flatten()
            .collect();
        self.preint_table = Some(Buffer::upload(
            &self.gpu,
            "preintegration_table",
            &f32_bytes(&table),
            vk::BufferUsageFlags::STORAGE_BUFFER,
        )?);
        self.preint_cache = Some(key);
        Ok(())
    }

    fn ensure_occlusion(&mut self) -> GpuResult<()> {
        if self.occlusion.is_some() {
            return Ok(());
        }
        let gpu = &self.gpu;
        let d32 = Some(vk::Format::D32_SFLOAT);
        let depth = Pipeline::graphics(
            gpu,
            "occlusion_opaque_depth",
            shaders::RAYCAST_FULLSCREEN_VERT,
            shaders::OCCLUSION_DEPTH_FRAG,
            &[BK::UniformBuffer, BK::StorageBuffer],
            &[],
            &GraphicsDesc {
                cull: vk::CullModeFlags::NONE,
                depth_test: true,
                depth_write: true,
                depth_compare: vk::CompareOp::ALWAYS,
                color_formats: vec![],
                color_write: false,
                depth_format: d32,
            },
        )?;
        let boxes = Pipeline::graphics(
            gpu,
            "occlusion_brick_boxes",
            shaders::OCCLUSION_BOXES_VERT,
            shaders::OCCLUSION_BOXES_FRAG,
            &[BK::UniformBuffer, BK::StorageBuffer],
            &[],
            &GraphicsDesc {
                cull: vk::CullModeFlags::NONE,
                depth_test: true,
                depth_write: false,
                depth_compare: vk::CompareOp::LESS,
                color_formats: vec![],
                color_write: false,
                depth_format: d32,
            },
        )?;
        let queries = crate::gpu::OcclusionQueries::new(gpu, MAX_OCCLUSION_QUERIES)?;
        let box_buffer = Buffer::new(
            gpu,
            "occlusion_candidate_boxes",
            MAX_OCCLUSION_QUERIES as u64 * 32,
            vk::BufferUsageFlags::STORAGE_BUFFER,
            MemoryLocation::CpuToGpu,
        )?;
        self.occlusion = Some(Occlusion {
            depth,
            depth_geometry: None,
            boxes,
            queries,
            box_buffer,
            boxes_cpu: Vec::new(),
        });
        Ok(())
    }

    fn ensure_occlusion_geometry(&mut self) -> GpuResult<()> {
        let gpu = self.gpu.clone();
        let o = self.occlusion.as_mut().unwrap();
        if o.depth_geometry.is_none() {
            o.depth_geometry = Some(Pipeline::graphics(
                &gpu,
                "occlusion_opaque_depth (with geometry)",
                shaders::RAYCAST_FULLSCREEN_VERT,
                shaders::OCCLUSION_DEPTH_FRAG_GEOMETRY,
                &[BK::UniformBuffer, BK::StorageBuffer, BK::StorageImage],
                &[],
                &GraphicsDesc {
                    cull: vk::CullModeFlags::NONE,
                    depth_test: true,
                    depth_write: true,
                    depth_compare: vk::CompareOp::ALWAYS,
                    color_formats: vec![],
                    color_write: false,
                    depth_format: Some(vk::Format::D32_SFLOAT),
                },
            )?);
        }
        Ok(())
    }

    /// Uploads the scene's meshes (when they changed) and creates the
    /// pipelines that only frames with geometry use.
    fn ensure_geometry(&mut self, g: &crate::geometry::Geometry) -> GpuResult<()> {
        let hash = g.content_hash();
        if self.geometry.as_ref().map(|b| b.hash) != Some(hash) {
            self.geometry = None;
            let gpu = &self.gpu;
            let usage = vk::BufferUsageFlags::STORAGE_BUFFER;
            let f4 = |v: &[[f32; 4]]| -> Vec<u8> {
                v.iter().flatten().flat_map(|x| x.to_le_bytes()).collect()
            };
            let idx: Vec<u8> = g
                .triangles
                .iter()
                .flatten()
                .flat_map(|x| x.to_le_bytes())
                .collect();
            let mats: Vec<f32> = g
                .materials
                .iter()
                .flat_map(|m| {
                    [
                        m.color[0],
                        m.color[1],
                        m.color[2],
                        0.0,
                        m.ambient,
                        m.diffuse,
                        m.specular,
                        m.shininess,
                    ]
                    .map(|x| x as f32)
                })
                .collect();
            self.geometry = Some(GeometryBuffers {
                positions: Buffer::upload(gpu, "mesh_positions", &f4(&g.positions), usage)?,
                normals: Buffer::upload(gpu, "mesh_normals", &f4(&g.normals), usage)?,
                indices: Buffer::upload(gpu, "mesh_indices", &idx, usage)?,
                materials: Buffer::upload(gpu, "mesh_materials", &f32_bytes(&mats), usage)?,
                triangles: g.triangles.len() as u32,
                hash,
            });
        }
        if self.geometry_pipelines.is_none() {
            let gpu = &self.gpu;
            let mesh = Pipeline::graphics(
                gpu,
                "geometry (opaque meshes)",
                shaders::GEOMETRY_MESH_VERT,
                shaders::GEOMETRY_MESH_FRAG,
                &[
                    BK::UniformBuffer,
                    BK::StorageBuffer,
                    BK::StorageBuffer,
                    BK::StorageBuffer,
                    BK::StorageBuffer,
                ],
                &[],
                &GraphicsDesc {
                    // Two-sided: meshes may be open or wound either way.
                    cull: vk::CullModeFlags::NONE,
                    depth_test: true,
                    depth_write: true,
                    depth_compare: vk::CompareOp::LESS,
                    color_formats: vec![vk::Format::R32G32B32A32_SFLOAT, vk::Format::R32_SFLOAT],
                    color_write: true,
                    depth_format: Some(vk::Format::D32_SFLOAT),
                },
            )?;
            let length = |name: &str, frag: &[u8]| {
                Pipeline::graphics(
                    gpu,
                    name,
                    shaders::RAYSETUP_BOX_VERT,
                    frag,
                    &[
                        BK::UniformBuffer,
                        BK::StorageBuffer,
                        BK::StorageImage,
                        BK::StorageImage,
                    ],
                    &[],
                    &length_desc(),
                )
            };
            let length_exact = length(
                "raysetup_ray_length (cut at the geometry)",
                shaders::RAYSETUP_LENGTH_FRAG_GEOMETRY,
            )?;
            let length_raster = length(
                "raysetup_ray_length (cut at the geometry, rasterized depth)",
                shaders::RAYSETUP_LENGTH_FRAG_GEOMETRY_RASTER_DEPTH,
            )?;
            let blend = Pipeline::compute(
                gpu,
                "blend + tonemap",
                shaders::POST_TONEMAP_COMP_GEOMETRY,
                &[
                    BK::UniformBuffer,
                    BK::StorageImage,
                    BK::StorageImage,
                    BK::StorageImage,
                ],
                &[],
            )?;
            self.geometry_pipelines = Some([mesh, length_exact, blend, length_raster]);
        }
        Ok(())
    }

    fn ensure_pipelines(&mut self, key: RaycastKey) -> GpuResult<()> {
        let gpu = &self.gpu;
        if self.raysetup.is_none() {
            let rgba = vk::Format::R32G32B32A32_SFLOAT;
            let d32 = Some(vk::Format::D32_SFLOAT);
            let back = Pipeline::graphics(
                gpu,
                "raysetup_nearest_back_faces",
                shaders::RAYSETUP_BOX_VERT,
                shaders::RAYSETUP_START_FRAG,
                &[BK::UniformBuffer, BK::StorageBuffer],
                &[(10, 1)],
                &GraphicsDesc {
                    cull: vk::CullModeFlags::FRONT,
                    depth_test: true,
                    depth_write: true,
                    depth_compare: vk::CompareOp::LESS,
                    color_formats: vec![rgba],
                    color_write: false,
                    depth_format: d32,
                },
            )?;
            let front_desc = GraphicsDesc {
                cull: vk::CullModeFlags::BACK,
                depth_test: true,
                depth_write: true,
                depth_compare: vk::CompareOp::LESS,
                color_formats: vec![rgba],
                color_write: true,
                depth_format: d32,
            };
            let front = |name: &str, frag: &[u8]| {
                Pipeline::graphics(
                    gpu,
                    name,
                    shaders::RAYSETUP_BOX_VERT,
                    frag,
                    &[BK::UniformBuffer, BK::StorageBuffer],
                    &[],
                    &front_desc,
                )
            };
            let length = |name: &str, frag: &[u8]| {
                Pipeline::graphics(
                    gpu,
                    name,
                    shaders::RAYSETUP_BOX_VERT,
                    frag,
                    &[BK::UniformBuffer, BK::StorageBuffer, BK::StorageImage],
                    &[],
                    &length_desc(),
                )
            };
            let front_exact = front("raysetup_nearest_front_faces", shaders::RAYSETUP_START_FRAG)?;
            let front_raster = front(
                "raysetup_nearest_front_faces (rasterized depth)",
                shaders::RAYSETUP_START_FRAG_RASTER_DEPTH,
            )?;
            let length_exact = length("raysetup_ray_length", shaders::RAYSETUP_LENGTH_FRAG)?;
            let length_raster = length(
                "raysetup_ray_length (rasterized depth)",
                shaders::RAYSETUP_LENGTH_FRAG_RASTER_DEPTH,
            )?;
            self.raysetup = Some([back, front_exact, length_exact, front_raster, length_raster]);
        }
        if !self.raycast.contains_key(&key) {
            let spec: Vec<Spec> = vec![
                (0, self.dtype_code),
                (
                    1,
                    match key.blend {
                        BlendMode::Dvr => 0,
                        BlendMode::Mip => 1,
                        BlendMode::Iso => 2,
                    },
                ),
                (2, key.shading as u32),
                (3, key.preint as u32),
                (4, key.jitter as u32),
                (5, key.feedback as u32),
                (6, key.grad_pool as u32),
            ];
            let name = format!(
                "raycast ({:?}, {:?}{}{}{}{})",
                key.stage,
                key.blend,
                if key.grad_pool { ", gradient pool" } else { "" },
                if key.shading { ", shaded" } else { "" },
                if key.preint { ", pre-integrated" } else { "" },
                if key.jitter { ", jittered" } else { "" }
            );
            let common = [
                BK::UniformBuffer,
                BK::StorageBuffer,
                BK::StorageBuffer,
                BK::StorageBuffer,
                BK::StorageImage,
                BK::StorageImage,
                BK::StorageBuffer,
                BK::StorageBuffer,
                BK::StorageBuffer,
                BK::StorageBuffer,
                BK::StorageBuffer,
            ];
            let p = match key.stage {
                RaycastStage::Compute => {
                    let mut kinds = common.to_vec();
                    kinds.extend([BK::StorageImage, BK::StorageBuffer, BK::StorageBuffer]);
                    Pipeline::compute(gpu, &name, shaders::RAYCAST_RAYCAST_COMP, &kinds, &spec)?
                }
                RaycastStage::Fragment => {
                    let mut kinds = common.to_vec();
                    kinds.extend([BK::StorageBuffer, BK::StorageBuffer]);
                    Pipeline::graphics(
                        gpu,
                        &name,
                        shaders::RAYCAST_FULLSCREEN_VERT,
                        shaders::RAYCAST_RAYCAST_FRAG,
                        &kinds,
                        &spec,
                        &GraphicsDesc {
                            cull: vk::CullModeFlags::NONE,
                            depth_test: false,
                            depth_write: false,
                            depth_compare: vk::CompareOp::ALWAYS,
                            color_formats: vec![vk::Format::R32G32B32A32_SFLOAT],
                            color_write: true,
                            depth_format: None,
                        },
                    )?
                }
            };
            self.raycast.insert(key, p);
        }
        if self.tonemap.is_none() {
            self.tonemap = Some(Pipeline::compute(
                gpu,
                "tonemap",
                shaders::POST_TONEMAP_COMP,
                &[BK::UniformBuffer, BK::StorageImage, BK::StorageImage],
                &[],
            )?);
        }
        Ok(())
    }

    fn write_uniforms(&mut self, f: &Frame) -> GpuResult<()> {
        let s = f.settings;
        let v = f.volume;
        let mut w = [0u32; UBO_WORDS];
        let mut put = |i: usize, x: f64| w[i] = (x as f32).to_bits();
        let vp = f.camera.view_proj(s.width, s.height);
        let inv = vp.inverse();
        for (i, x) in vp.to_cols_array().iter().enumerate() {
            put(i, *x);
        }
        for (i, x) in inv.to_cols_array().iter().enumerate() {
            put(16 + i, *x);
        }
        let e = f.camera.eye;
        let (lo, hi) = (v.box_min(), v.box_max());
        for (o, vals) in [
            (32, [e.x, e.y, e.z, f.camera.near]),
            (36, [lo.x, lo.y, lo.z, 0.0]),
            (40, [hi.x, hi.y, hi.z, 0.0]),
            (
                44,
                [v.spacing[0], v.spacing[1], v.spacing[2], gradient_eps(v)],
            ),
        ] {
            for (k, x) in vals.iter().enumerate() {
                put(o + k, *x);
            }
        }
        let (d0, d1) = f.tf.domain();
        let h = s.step_world(v);
        let max_steps = (v.extent().length() / h).ceil() + 2.0;
        let l = light_direction(f.light, f.camera);
        let lt = f.light;
        for (o, vals) in [
            (
                52,
                [
                    d0,
                    1.0 / (d1 - d0),
                    f.value_map.slope,
                    f.value_map.intercept,
                ],
            ),
            (56, [h, s.unit(v), s.early_termination, max_steps]),
            (60, [l.x, l.y, l.z, lt.intensity]),
            (64, [lt.ambient, lt.diffuse, lt.specular, lt.shininess]),
            (68, s.background),
            (
                72,
                [
                    s.exposure,
                    s.tonemap.code() as f64,
                    s.preint_size as f64,
                    s.frame_index as f64,
                ],
            ),
        ] {
            for (k, x) in vals.iter().enumerate() {
                put(o + k, *x);
            }
        }
        w[48] = v.dims[0] as u32;
        w[49] = v.dims[1] as u32;
        w[50] = v.dims[2] as u32;
        w[51] = s.tf_size as u32;
        w[76] = s.width;
        w[77] = s.height;
        let lay = self.residency.layout();
        let g = lay.levels[0].grid;
        w[80] = g[0] as u32;
        w[81] = g[1] as u32;
        w[82] = g[2] as u32;
        w[83] = lay.brick as u32;
        w[84] = lay.apron as u32;
        w[85] = lay.slot_edge() as u32;
        w[86] = lay.slot_voxels() as u32;
        let (r, u, fw) = f.camera.basis();
        let tn = (0.5 * f.camera.fov_y.to_radians()).tan();
        let aspect = s.width as f64 / s.height as f64;
        for (o, v) in [(88, r * (tn * aspect)), (92, u * tn)] {
            for k in 0..3 {
                w[o + k] = (v[k] as f32).to_bits();
            }
        }
        for k in 0..3 {
            w[96 + k] = (fw[k] as f32).to_bits();
        }
        w[99] = (f.camera.near as f32).to_bits();
        let src = &self.residency.source;
        let cg = src.cell_grid();
        w[100] = cg[0] as u32;
        w[101] = cg[1] as u32;
        w[102] = cg[2] as u32;
        w[103] = src.cell() as u32;
        let top = (src.layout().levels.len() - 1) as f64;
        let pix = 2.0 * (0.5 * f.camera.fov_y.to_radians()).tan() / s.height as f64;
        for (k, v) in [pix, s.lod_bias, top, min_spacing(v)]
            .into_iter()
            .enumerate()
        {
            w[104 + k] = (v as f32).to_bits();
        }
        w[108..144].copy_from_slice(&s.clip.uniform_words());
        // The iso value in stored units (the ray caster compares raw samples).
        let iso_raw = (s.iso_value - f.value_map.intercept) / f.value_map.slope;
        w[144] = (iso_raw as f32).to_bits();
        w[145] = (s.iso_refine as f32).to_bits();
        let bytes: Vec<u8> = w.iter().flat_map(|x| x.to_le_bytes()).collect();
        self.frame_ubo.write(0, &bytes)
    }

    /// Renders one frame and reads it back.
    pub fn render(&mut self, f: &Frame) -> GpuResult<FrameOutput> {
        assert_eq!(
            f.volume.dims, self.volume_dims,
            "Renderer::render: a different volume than the one uploaded"
        );
        assert_eq!(
            f.volume.spacing, self.volume_spacing,
            "Renderer::render: volume spacing changed"
        );
        let t_frame = Instant::now();
        let s = f.settings;
        let stage = if s.raycast_stage == RaycastStage::Fragment && !self.gpu.fragment_stores {
            RaycastStage::Compute
        } else {
            s.raycast_stage
        };
        let mut key = RaycastKey {
            stage,
            feedback: false,
            grad_pool: false,
            blend: s.blend,
            shading: s.shading && s.blend != BlendMode::Mip,
            preint: s.preintegrated && s.blend == BlendMode::Dvr,
            jitter: s.jitter,
        };
        let corrected =
            (s.blend == BlendMode::Dvr).then(|| (s.step_world(f.volume), s.unit(f.volume)));
        self.ensure_tf(f.tf, s.tf_size, corrected)?;
        key.grad_pool = key.shading && s.gradients == Gradients::Precomputed;
        self.residency.set_gradients(key.grad_pool)?;
        self.residency.classify(
            f.volume,
            f.tf,
            f.value_map,
            crate::residency::ClassifyMode {
                blend: s.blend,
                skipping: s.skipping,
                iso_value: s.iso_value,
                clip: &s.clip,
            },
        )?;
        let geometry = f.geometry.filter(|g| !g.is_empty());
        if let Some(g) = geometry {
            self.ensure_geometry(g)?;
        }
        let has_geom = geometry.is_some();
        key.feedback = self.residency.classification.out_of_core;
        if self.boxes_generation != self.residency.generation {
            let data: Vec<f32> = self.residency.boxes.iter().flatten().cloned().collect();
            self.box_count = self.residency.boxes.len() as u32;
            if !data.is_empty() {
                self.boxes = Buffer::upload(
                    &self.gpu,
                    "proxy_boxes",
                    &f32_bytes(&data),
                    vk::BufferUsageFlags::STORAGE_BUFFER,
                )?;
            }
            self.boxes_generation = self.residency.generation;
        }
        if key.preint {
            self.ensure_preint(
                f.tf,
                s.preint_size,
                s.step_world(f.volume),
                s.unit(f.volume),
            )?;
        }
        self.ensure_pipelines(key)?;
        if self
            .targets
            .as_ref()
            .map(|t| (t.width, t.height, t.geometry.is_some()))
            != Some((s.width, s.height, has_geom))
        {
            self.targets = None;
            self.targets = Some(Targets::new(&self.gpu, s.width, s.height, has_geom)?);
        }
        self.write_uniforms(f)?;

        // Occlusion culling (out of core): every active non-constant finest
        // brick is a candidate, up to the query pool's size.
        let occ_candidates: Option<Vec<usize>> = if key.feedback && s.occlusion_culling {
            let c: Vec<usize> = (0..self.residency.entries.len())
                .filter(|&i| {
                    let e = self.residency.entries[i];
                    e != crate::residency::ENTRY_EMPTY && e & crate::residency::ENTRY_CONST == 0
                })
                .collect();
            (!c.is_empty() && c.len() <= MAX_OCCLUSION_QUERIES as usize).then_some(c)
        } else {
            None
        };
        if let Some(c) = &occ_candidates {
            self.ensure_occlusion()?;
            if has_geom {
                self.ensure_occlusion_geometry()?;
            }
            let boxes: Vec<[f32; 8]> = c
                .iter()
                .map(|&i| self.residency.brick_box(f.volume, i))
                .collect();
            let o = self.occlusion.as_mut().unwrap();
            let bytes: Vec<u8> = boxes
                .iter()
                .flatten()
                .flat_map(|x| x.to_le_bytes())
                .collect();
            o.box_buffer.write(0, &bytes)?;
            o.boxes_cpu = boxes;
        }
        if let (Some(o), Some(t)) = (self.occlusion.as_ref(), self.targets.as_ref()) {
            o.depth
                .bind_resources(&[Bind::Buffer(&self.frame_ubo), Bind::Buffer(&t.samples)]);
            if let (Some(dg), Some(gt)) = (o.depth_geometry.as_ref(), t.geometry.as_ref()) {
                dg.bind_resources(&[
                    Bind::Buffer(&self.frame_ubo),
                    Bind::Buffer(&t.samples),
                    Bind::Image(&gt.t),
                ]);
            }
            o.boxes
                .bind_resources(&[Bind::Buffer(&self.frame_ubo), Bind::Buffer(&o.box_buffer)]);
        }
        let t = self.targets.as_ref().unwrap();
        let [back, front_exact, length_exact, front_raster, length_raster] =
            self.raysetup.as_ref().unwrap();
        let raycast = &self.raycast[&key];
        let ubo = &self.frame_ubo;
        let eye32 = f.camera.eye.to_array().map(|x| x as f32);
        // The nearest-back-faces pass matters only where the near plane can
        // cut a proxy box (the camera inside or next to one): otherwise the
        // nearest front face is always the ray's entry.
        let need_back = {
            let tn = (0.5 * f.camera.fov_y.to_radians()).tan();
            let aspect = s.width as f64 / s.height as f64;
            let r = f.camera.near * (1.0 + tn * tn * (1.0 + aspect * aspect)).sqrt() * 1.01 + 1e-6;
            let e = f.camera.eye;
            self.residency
                .boxes
                .iter()
                .any(|b| (0..3).all(|a| e[a] >= b[a] as f64 - r && e[a] <= b[4 + a] as f64 + r))
        };
        // Exact depth (written by the fragment shader) only where faces may
        // pass through or near the eye; otherwise rasterized depth, which
        // keeps early depth tests (bonsai 512^2: ray setup 22 -> 11 ms).
        let (front, length) = if need_back {
            (front_exact, length_exact)
        } else {
            (front_raster, length_raster)
        };
        back.bind_resources(&[Bind::Buffer(ubo), Bind::Buffer(&self.boxes)]);
        front.bind_resources(&[Bind::Buffer(ubo), Bind::Buffer(&self.boxes)]);
        // With meshes: the geometry pass, the ray length cut at the
        // geometry, and the blend before tone mapping.
        let geom = match (
            has_geom,
            &self.geometry_pipelines,
            &self.geometry,
            &t.geometry,
        ) {
            (true, Some(p), Some(b), Some(gt)) => Some((p, b, gt)),
            _ => None,
        };
        let (length, tonemap) = match geom {
            Some(([mesh, length_g_exact, blend, length_g_raster], b, gt)) => {
                let length_g = if need_back {
                    length_g_exact
                } else {
                    length_g_raster
                };
                mesh.bind_resources(&[
                    Bind::Buffer(ubo),
                    Bind::Buffer(&b.positions),
                    Bind::Buffer(&b.normals),
                    Bind::Buffer(&b.indices),
                    Bind::Buffer(&b.materials),
                ]);
                length_g.bind_resources(&[
                    Bind::Buffer(ubo),
                    Bind::Buffer(&self.boxes),
                    Bind::Image(&t.ray_start),
                    Bind::Image(&gt.t),
                ]);
                blend.bind_resources(&[
                    Bind::Buffer(ubo),
                    Bind::Image(&t.compositing),
                    Bind::Image(&t.output),
                    Bind::Image(&gt.color),
                ]);
                (length_g, blend)
            }
            None => {
                length.bind_resources(&[
                    Bind::Buffer(ubo),
                    Bind::Buffer(&self.boxes),
                    Bind::Image(&t.ray_start),
                ]);
                let tm = self.tonemap.as_ref().unwrap();
                tm.bind_resources(&[
                    Bind::Buffer(ubo),
                    Bind::Image(&t.compositing),
                    Bind::Image(&t.output),
                ]);
                (length, tm)
            }
        };
        let pre = if key.preint {
            self.preint_table.as_ref().unwrap()
        } else {
            &self.dummy
        };
        let tf_buf = &self.tf_table.as_ref().unwrap().0;
        let mut binds = vec![
            Bind::Buffer(ubo),
            Bind::Buffer(&self.residency.pool),
            Bind::Buffer(tf_buf),
            Bind::Buffer(pre),
            Bind::Image(&t.ray_start),
            Bind::Image(&t.ray_length),
            Bind::Buffer(&self.residency.index),
            Bind::Buffer(&self.residency.index_values),
            Bind::Buffer(&self.residency.skip_grid),
            Bind::Buffer(self.residency.gradient_pool.as_ref().unwrap_or(&self.dummy)),
            Bind::Buffer(
                self.residency
                    .gradient_scale
                    .as_ref()
                    .unwrap_or(&self.dummy),
            ),
        ];
        if key.stage == RaycastStage::Compute {
            binds.push(Bind::Image(&t.compositing));
        }
        binds.push(Bind::Buffer(&t.samples));
        binds.push(Bind::Buffer(&self.residency.feedback));
        raycast.bind_resources(&binds);

        let gpu = self.gpu.clone();
        let d = &gpu.device;
        let ts = &mut self.timestamps;
        let boxes = self.box_count;
        let (w, h) = (s.width, s.height);
        let want_hdr = f.readback_hdr;
        use vk::AccessFlags2 as A;
        use vk::PipelineStageFlags2 as S;

        let rec_geometry = |cmd: vk::CommandBuffer, ts: &mut Timestamps| unsafe {
            let Some(([mesh, ..], b, gt)) = geom else {
                return;
            };
            ts.write(cmd, "geometry", false);
            attachments_ready(cmd, &[&gt.color, &gt.t]);
            t.discard_depth(cmd);
            begin_pass(
                d,
                cmd,
                w,
                h,
                &[
                    (&gt.color, Some([0.0; 4])),
                    (&gt.t, Some([NO_GEOMETRY_T, 0.0, 0.0, 0.0])),
                ],
                Some((&t.depth, 1.0)),
            );
            mesh.bind(cmd);
            d.cmd_draw(cmd, 3 * b.triangles, 1, 0, 0);
            d.cmd_end_rendering(cmd);
            attachments_written(cmd, &[&gt.color, &gt.t]);
            ts.write(cmd, "geometry", true);
        };
        let rec_raysetup = |cmd: vk::CommandBuffer, ts: &mut Timestamps| unsafe {
            ts.write(cmd, "ray setup", false);
            attachments_ready(cmd, &[&t.ray_start, &t.ray_length]);
            let depth_barrier = |cmd| t.discard_depth(cmd);
            depth_barrier(cmd);
            let begin = |cmd, color: &Image, clear: [f32; 4], clear_depth: f32| {
                begin_pass(
                    d,
                    cmd,
                    w,
                    h,
                    &[(color, Some(clear))],
                    Some((&t.depth, clear_depth)),
                )
            };
            // Ray start position image (lecture: "Moving Into The Volume (2)"):
            // 1. the whole near plane: the image is cleared to the eye, which
            //    the ray caster moves to the near plane (and the clip region's
            //    entry) exactly as a rasterized near-plane fill would, without
            //    a full-screen pass; 2. nearest back faces into depth only,
            //    needed only when the near plane may be inside a proxy box;
            //    3. nearest front faces in front of them overwrite the start.
            begin(cmd, &t.ray_start, [eye32[0], eye32[1], eye32[2], 1.0], 1.0);
            if need_back {
                back.bind(cmd);
                d.cmd_draw(cmd, 36, boxes, 0, 0);
            }
            front.bind(cmd);
            d.cmd_draw(cmd, 36, boxes, 0, 0);
            d.cmd_end_rendering(cmd);
            attachments_written(cmd, &[&t.ray_start]);
            depth_barrier(cmd);
            // Ray length image: farthest back faces (the exit point).
            begin(cmd, &t.ray_length, [0.0; 4], 0.0);
            length.bind(cmd);
            d.cmd_draw(cmd, 36, boxes, 0, 0);
            d.cmd_end_rendering(cmd);
            attachments_written(cmd, &[&t.ray_length]);
            ts.write(cmd, "ray setup", true);
        };
        let groups = ((w + 7) / 8, (h + 7) / 8);
        let rec_raycast = |cmd: vk::CommandBuffer, ts: &mut Timestamps| unsafe {
            ts.write(cmd, "ray cast", false);
            t.compositing.barrier(
                cmd,
                vk::ImageLayout::UNDEFINED,
                vk::ImageLayout::GENERAL,
                S::ALL_COMMANDS,
                A::MEMORY_READ | A::MEMORY_WRITE,
                S::COMPUTE_SHADER | S::COLOR_ATTACHMENT_OUTPUT,
                A::SHADER_STORAGE_WRITE | A::COLOR_ATTACHMENT_WRITE,
            );
            if key.feedback {
                // Clear the feedback (u32::MAX = brick not visited).
                let fb = &self.residency.feedback;
                memory_barrier(
                    &gpu,
                    cmd,
                    S::ALL_COMMANDS,
                    A::MEMORY_READ | A::MEMORY_WRITE,
                    S::ALL_TRANSFER,
                    A::TRANSFER_WRITE,
                );
                d.cmd_fill_buffer(cmd, fb.raw, 0, vk::WHOLE_SIZE, u32::MAX);
                memory_barrier(
                    &gpu,
                    cmd,
                    S::ALL_TRANSFER,
                    A::TRANSFER_WRITE,
                    S::COMPUTE_SHADER | S::FRAGMENT_SHADER,
                    A::SHADER_STORAGE_READ | A::SHADER_STORAGE_WRITE,
                );
            }
            memory_barrier(
                &gpu,
                cmd,
                S::ALL_COMMANDS,
                A::MEMORY_READ | A::MEMORY_WRITE,
                S::COMPUTE_SHADER | S::FRAGMENT_SHADER,
                A::SHADER_STORAGE_WRITE,
            );
            let src = match key.stage {
                RaycastStage::Compute => {
                    raycast.bind(cmd);
                    d.cmd_dispatch(cmd, groups.0, groups.1, 1);
                    (S::COMPUTE_SHADER, A::SHADER_STORAGE_WRITE)
                }
                RaycastStage::Fragment => {
                    begin_pass(d, cmd, w, h, &[(&t.compositing, None)], None);
                    raycast.bind(cmd);
                    d.cmd_draw(cmd, 3, 1, 0, 0);
                    d.cmd_end_rendering(cmd);
                    (S::COLOR_ATTACHMENT_OUTPUT, A::COLOR_ATTACHMENT_WRITE)
                }
            };
            t.compositing.barrier(
                cmd,
                vk::ImageLayout::GENERAL,
                vk::ImageLayout::GENERAL,
                src.0,
                src.1,
                S::COMPUTE_SHADER,
                A::SHADER_STORAGE_READ,
            );
            // Samples written by the fragment stage are read by the host.
            memory_barrier(
                &gpu,
                cmd,
                S::FRAGMENT_SHADER,
                A::SHADER_STORAGE_WRITE,
                S::HOST,
                A::HOST_READ,
            );
            ts.write(cmd, "ray cast", true);
        };
        let rec_post = |cmd: vk::CommandBuffer, ts: &mut Timestamps| unsafe {
            ts.write(cmd, "blend + tone map", false);
            t.output.barrier(
                cmd,
                vk::ImageLayout::UNDEFINED,
                vk::ImageLayout::GENERAL,
                S::ALL_COMMANDS,
                A::MEMORY_READ | A::MEMORY_WRITE,
                S::COMPUTE_SHADER,
                A::SHADER_STORAGE_WRITE,
            );
            tonemap.bind(cmd);
            d.cmd_dispatch(cmd, groups.0, groups.1, 1);
            ts.write(cmd, "blend + tone map", true);
        };
        let rec_readback = |cmd: vk::CommandBuffer, ts: &mut Timestamps| {
            ts.write(cmd, "readback", false);
            for img in [&t.compositing, &t.output] {
                img.barrier(
                    cmd,
                    vk::ImageLayout::GENERAL,
                    vk::ImageLayout::TRANSFER_SRC_OPTIMAL,
                    S::COMPUTE_SHADER,
                    A::SHADER_STORAGE_WRITE | A::SHADER_STORAGE_READ,
                    S::COPY,
                    A::TRANSFER_READ,
                );
            }
            if want_hdr {
                t.compositing.copy_to_buffer(cmd, &t.readback_hdr);
            }
            t.output.copy_to_buffer(cmd, &t.readback_ldr);
            if let (Some((_, _, gt)), true) = (geom, want_hdr) {
                gt.t.barrier(
                    cmd,
                    vk::ImageLayout::GENERAL,
                    vk::ImageLayout::TRANSFER_SRC_OPTIMAL,
                    S::FRAGMENT_SHADER | S::COMPUTE_SHADER,
                    A::SHADER_STORAGE_READ,
                    S::COPY,
                    A::TRANSFER_READ,
                );
                gt.t.copy_to_buffer(cmd, &gt.readback_t);
            }
            memory_barrier(
                &gpu,
                cmd,
                S::COPY | S::COMPUTE_SHADER,
                A::TRANSFER_WRITE | A::SHADER_STORAGE_WRITE,
                S::HOST,
                A::HOST_READ,
            );
            ts.write(cmd, "readback", true);
        };

        let rec_occlusion = |cmd: vk::CommandBuffer, ts: &mut Timestamps| unsafe {
            let (Some(o), Some(c)) = (self.occlusion.as_ref(), occ_candidates.as_ref()) else {
                return;
            };
            ts.write(cmd, "occlusion", false);
            o.queries.reset(cmd);
            memory_barrier(
                &gpu,
                cmd,
                S::FRAGMENT_SHADER | S::COMPUTE_SHADER,
                A::SHADER_STORAGE_WRITE,
                S::FRAGMENT_SHADER,
                A::SHADER_STORAGE_READ,
            );
            t.discard_depth(cmd);
            begin_pass(d, cmd, w, h, &[], Some((&t.depth, 1.0)));
            match (&o.depth_geometry, has_geom) {
                (Some(dg), true) => dg.bind(cmd),
                _ => o.depth.bind(cmd),
            }
            d.cmd_draw(cmd, 3, 1, 0, 0);
            o.boxes.bind(cmd);
            for k in 0..c.len() as u32 {
                o.queries.begin(cmd, k);
                d.cmd_draw(cmd, 36, 1, 0, k);
                o.queries.end(cmd, k);
            }
            d.cmd_end_rendering(cmd);
            ts.write(cmd, "occlusion", true);
        };
        let mut pass_ms = Vec::new();
        if f.split_passes {
            let passes: [(&str, &dyn Fn(vk::CommandBuffer, &mut Timestamps)); 6] = [
                ("geometry", &rec_geometry),
                ("ray setup", &rec_raysetup),
                ("ray cast", &rec_raycast),
                ("occlusion", &rec_occlusion),
                (
                    if has_geom {
                        "blend + tone map"
                    } else {
                        "tone map"
                    },
                    &rec_post,
                ),
                ("readback", &rec_readback),
            ];
            for (name, rec) in passes {
                if (name == "geometry" && !has_geom)
                    || (name == "occlusion" && occ_candidates.is_none())
                {
                    continue;
                }
                let dt = gpu.submit(name, |cmd| {
                    ts.reset(cmd);
                    rec(cmd, ts)
                })?;
                pass_ms.push((name.to_string(), dt.as_secs_f64() * 1e3));
            }
        } else {
            gpu.submit(
                "frame (geometry, ray setup, ray cast, blend, tone map, readback)",
                |cmd| {
                    ts.reset(cmd);
                    rec_geometry(cmd, ts);
                    rec_raysetup(cmd, ts);
                    rec_raycast(cmd, ts);
                    rec_occlusion(cmd, ts);
                    rec_post(cmd, ts);
                    rec_readback(cmd, ts);
                },
            )?;
        }
        let gpu_ms = if f.split_passes {
            Vec::new()
        } else {
            ts.read_ms()
        };

        let hdr_bytes: &[u8] = if want_hdr {
            t.readback_hdr.read()?
        } else {
            &[]
        };
        let hdr: Vec<[f32; 4]> = hdr_bytes
            .chunks_exact(16)
            .map(|c| {
                let g = |k: usize| {
                    f32::from_le_bytes([c[4 * k], c[4 * k + 1], c[4 * k + 2], c[4 * k + 3]])
                };
                [g(0), g(1), g(2), g(3)]
            })
            .collect();
        let ldr = t.readback_ldr.read()?.to_vec();
        let geometry_t = match geom {
            Some((_, _, gt)) if want_hdr => Some(
                gt.readback_t.read()?[..(w as usize * h as usize * 4)]
                    .chunks_exact(4)
                    .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                    .collect(),
            ),
            _ => None,
        };
        let samples: Vec<u32> = t.samples.read()?[..(w as usize * h as usize * 4)]
            .chunks_exact(4)
            .map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect();
        let visible = match &occ_candidates {
            Some(c) => {
                let o = self.occlusion.as_ref().unwrap();
                let passed = o.queries.read(c.len() as u32)?;
                let mut vis = vec![true; self.residency.entries.len()];
                let eye = f.camera.eye;
                for (k, &i) in c.iter().enumerate() {
                    let bx = &o.boxes_cpu[k];
                    let inside = (0..3).all(|a| {
                        eye[a] >= bx[a] as f64 - 1e-6 && eye[a] <= bx[4 + a] as f64 + 1e-6
                    });
                    // A box holding the eye is visible whatever its faces show.
                    vis[i] = passed[k] > 0 || inside;
                }
                Some(vis)
            }
            None => None,
        };
        let feedback = if key.feedback {
            Some(self.residency.update_from_feedback(visible.as_deref())?)
        } else {
            None
        };
        Ok(FrameOutput {
            width: w,
            height: h,
            hdr,
            ldr,
            samples,
            pass_ms,
            gpu_ms,
            frame_ms: t_frame.elapsed().as_secs_f64() * 1e3,
            feedback,
            geometry_t,
        })
    }

    /// The memory report: brick pool by level and every device allocation.
    pub fn mem_report(&self) -> crate::residency::MemReport {
        let bytes = (self.volume_dims.iter().product::<usize>()
            * self.residency.source.dtype().size()) as u64;
        crate::residency::MemReport::new(&self.gpu, &self.residency, bytes)
    }

    /// Bytes held on the device by this renderer, by name.
    pub fn memory_report(&self) -> Vec<(String, u64)> {
        let mut v = self.residency.memory();
        v.push((self.boxes.name.clone(), self.boxes.size));
        v.push((self.frame_ubo.name.clone(), self.frame_ubo.size));
        if let Some((b, _)) = &self.tf_table {
            v.push((b.name.clone(), b.size));
        }
        if let Some(b) = &self.preint_table {
            v.push((b.name.clone(), b.size));
        }
        if let Some(t) = &self.targets {
            for img in [
                &t.ray_start,
                &t.ray_length,
                &t.depth,
                &t.compositing,
                &t.output,
            ] {
                let bpp = match img.format {
                    vk::Format::R32G32B32A32_SFLOAT => 16,
                    _ => 4,
                };
                v.push((img.name.clone(), img.width as u64 * img.height as u64 * bpp));
            }
            for b in [&t.samples, &t.readback_hdr, &t.readback_ldr] {
                v.push((b.name.clone(), b.size));
            }
            if let Some(g) = &t.geometry {
                v.push((
                    g.color.name.clone(),
                    g.color.width as u64 * g.color.height as u64 * 16,
                ));
                v.push((g.t.name.clone(), g.t.width as u64 * g.t.height as u64 * 4));
                v.push((g.readback_t.name.clone(), g.readback_t.size));
            }
        }
        if let Some(g) = &self.geometry {
            for b in [&g.positions, &g.normals, &g.indices, &g.materials] {
                v.push((b.name.clone(), b.size));
            }
        }
        v
    }
}

/// The ray length pass: farthest back faces (depth cleared to 0, GREATER).
fn length_desc() -> GraphicsDesc {
    GraphicsDesc {
        cull: vk::CullModeFlags::FRONT,
        depth_test: true,
        depth_write: true,
        depth_compare: vk::CompareOp::GREATER,
        color_formats: vec![vk::Format::R32_SFLOAT],
        color_write: true,
        depth_format: Some(vk::Format::D32_SFLOAT),
    }
}

/// Colour attachments about to be rendered (contents discarded).
fn attachments_ready(cmd: vk::CommandBuffer, images: &[&Image]) {
    use vk::AccessFlags2 as A;
    use vk::PipelineStageFlags2 as S;
    for img in images {
        img.barrier(
            cmd,
            vk::ImageLayout::UNDEFINED,
            vk::ImageLayout::GENERAL,
            S::ALL_COMMANDS,
            A::MEMORY_READ | A::MEMORY_WRITE,
            S::COLOR_ATTACHMENT_OUTPUT,
            A::COLOR_ATTACHMENT_WRITE | A::COLOR_ATTACHMENT_READ,
        );
    }
}

/// Colour attachments just rendered, next read as storage images by
/// fragment or compute shaders.
fn attachments_written(cmd: vk::CommandBuffer, images: &[&Image]) {
    use vk::AccessFlags2 as A;
    use vk::PipelineStageFlags2 as S;
    for img in images {
        img.barrier(
            cmd,
            vk::ImageLayout::GENERAL,
            vk::ImageLayout::GENERAL,
            S::COLOR_ATTACHMENT_OUTPUT,
            A::COLOR_ATTACHMENT_WRITE,
            S::FRAGMENT_SHADER | S::COMPUTE_SHADER,
            A::SHADER_STORAGE_READ,
        );
    }
}

/// Begins dynamic rendering over the whole image with colour targets
/// (each cleared to its value, or left undefined with `None` when every
/// pixel is written) and an optional depth target cleared to `depth`, and
/// sets the viewport and scissor to the image.
unsafe fn begin_pass(
    d: &ash::Device,
    cmd: vk::CommandBuffer,
    width: u32,
    height: u32,
    color: &[(&Image, Option<[f32; 4]>)],
    depth: Option<(&Image, f32)>,
) {
    let area = vk::Rect2D {
        offset: vk::Offset2D { x: 0, y: 0 },
        extent: vk::Extent2D { width, height },
    };
    let ca: Vec<_> = color
        .iter()
        .map(|(img, clear)| {
            vk::RenderingAttachmentInfo::default()
                .image_view(img.view)
                .image_layout(vk::ImageLayout::GENERAL)
                .load_op(if clear.is_some() {
                    vk::AttachmentLoadOp::CLEAR
                } else {
                    vk::AttachmentLoadOp::DONT_CARE
                })
                .store_op(vk::AttachmentStoreOp::STORE)
                .clear_value(vk::ClearValue {
                    color: vk::ClearColorValue {
                        float32: clear.unwrap_or([0.0; 4]),
                    },
                })
        })
        .collect();
    let da = depth.map(|(img, value)| {
        vk::RenderingAttachmentInfo::default()
            .image_view(img.view)
            .image_layout(vk::ImageLayout::DEPTH_ATTACHMENT_OPTIMAL)
            .load_op(vk::AttachmentLoadOp::CLEAR)
            .store_op(vk::AttachmentStoreOp::DONT_CARE)
            .clear_value(vk::ClearValue {
                depth_stencil: vk::ClearDepthStencilValue {
                    depth: value,
                    stencil: 0,
                },
            })
    });
    let mut info = vk::RenderingInfo::default()
        .render_area(area)
        .layer_count(1)
        .color_attachments(&ca);
    if let Some(da) = da.as_ref() {
        info = info.depth_attachment(da);
    }
    d.cmd_begin_rendering(cmd, &info);
    let viewport = vk::Viewport {
        x: 0.0,
        y: 0.0,
        width: width as f32,
        height: height as f32,
        min_depth: 0.0,
        max_depth: 1.0,
    };
    d.cmd_set_viewport(cmd, 0, &[viewport]);
    d.cmd_set_scissor(cmd, 0, &[area]);
}

pub(crate) fn f32_bytes(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}
