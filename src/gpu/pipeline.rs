//! Shader modules and pipelines (compute and dynamic-rendering graphics)
//! over the set layouts of their owners (`descriptors.rs`). Variants are
//! chosen with specialization constants. Pipelines are made once per
//! device and shared (`pipeline_store.rs`): a `Pipeline` is a handle.

use super::descriptors::{check_bindings, BindingDecl, DescriptorSet, SetLayout};
use super::pipeline_store::{spirv_hash, PipelineKey, PipelineObject};
use super::{vk_err, Gpu, GpuResult};
use ash::vk;
use std::sync::Arc;

/// A specialization constant: (constant_id, 32-bit value).
pub type Spec = (u32, u32);

/// Fixed-function state of a graphics pipeline.
#[derive(Clone, Debug)]
pub struct GraphicsDesc {
    pub cull: vk::CullModeFlags,
    pub depth_test: bool,
    pub depth_write: bool,
    pub depth_compare: vk::CompareOp,
    pub color_formats: Vec<vk::Format>,
    pub color_write: bool,
    pub depth_format: Option<vk::Format>,
}

/// A pipeline with its layout over the set layouts of its owners.
pub struct Pipeline {
    gpu: Gpu,
    pub raw: vk::Pipeline,
    pub layout: vk::PipelineLayout,
    /// The shared objects (the device's store keeps them too).
    _object: Arc<PipelineObject>,
    bind_point: vk::PipelineBindPoint,
    pub name: String,
}

fn key(
    shaders: &[&[u8]],
    sets: &[&Arc<SetLayout>],
    spec: &[Spec],
    graphics: Option<&GraphicsDesc>,
) -> PipelineKey {
    PipelineKey {
        stages: shaders.iter().map(|s| spirv_hash(s)).collect(),
        spec: spec.to_vec(),
        sets: sets
            .iter()
            .map(|l| {
                (
                    l.set,
                    l.bindings
                        .iter()
                        .map(|b| (b.name, b.binding, b.kind.descriptor_type().as_raw() as u32))
                        .collect(),
                )
            })
            .collect(),
        graphics: graphics.map(|g| format!("{g:?}")),
    }
}

fn spirv_words(spv: &[u8]) -> Vec<u32> {
    spv.chunks_exact(4)
        .map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect()
}

struct ShaderModule<'g> {
    gpu: &'g Gpu,
    raw: vk::ShaderModule,
}

impl<'g> ShaderModule<'g> {
    fn new(gpu: &'g Gpu, name: &str, spv: &[u8]) -> GpuResult<Self> {
        let words = spirv_words(spv);
        let raw = unsafe {
            gpu.device
                .create_shader_module(&vk::ShaderModuleCreateInfo::default().code(&words), None)
                .map_err(vk_err(format!("creating shader module '{name}'")))?
        };
        gpu.set_name(raw, name);
        Ok(Self { gpu, raw })
    }
}

impl Drop for ShaderModule<'_> {
    fn drop(&mut self) {
        unsafe { self.gpu.device.destroy_shader_module(self.raw, None) };
    }
}

/// The pipeline layout over `sets` (gaps filled with empty layouts),
/// after checking every shader's resources against the sets' declarations.
/// Bytes of push constants every pipeline layout holds.
pub const PUSH_BYTES: u32 = 16;
const PUSH_STAGES: vk::ShaderStageFlags = vk::ShaderStageFlags::from_raw(
    vk::ShaderStageFlags::ALL_GRAPHICS.as_raw() | vk::ShaderStageFlags::COMPUTE.as_raw(),
);

fn make_layout(
    gpu: &Gpu,
    name: &str,
    shaders: &[(&str, &[u8])],
    sets: &[&Arc<SetLayout>],
) -> GpuResult<(vk::PipelineLayout, Vec<Arc<SetLayout>>)> {
    let decls: Vec<(u32, &[BindingDecl])> = sets
        .iter()
        .map(|l| (l.set, l.bindings.as_slice()))
        .collect();
    for (stage, spv) in shaders {
        if let Err(e) = check_bindings(spv, &format!("pipeline '{name}' ({stage})"), &decls) {
            // A shader and its Rust declaration disagree: a bug, not a
            // condition the caller can handle.
            panic!("{e}");
        }
    }
    let n = sets.iter().map(|l| l.set + 1).max().unwrap_or(0);
    let mut all: Vec<Arc<SetLayout>> = Vec::new();
    for k in 0..n {
        match sets.iter().find(|l| l.set == k) {
            Some(l) => all.push((*l).clone()),
            None => all.push(SetLayout::new(
                gpu,
                &format!("{name} (unused set)"),
                k,
                &[],
            )?),
        }
    }
    let raws: Vec<vk::DescriptorSetLayout> = all.iter().map(|l| l.raw).collect();
    // Every layout has PUSH_BYTES of push constants for all stages (a
    // pass's per-dispatch words, e.g. the slice index of half-angle
    // slicing; `Pipeline::push`); shaders that declare none ignore them.
    let push = [vk::PushConstantRange {
        stage_flags: PUSH_STAGES,
        offset: 0,
        size: PUSH_BYTES,
    }];
    let layout = unsafe {
        gpu.device
            .create_pipeline_layout(
                &vk::PipelineLayoutCreateInfo::default()
                    .set_layouts(&raws)
                    .push_constant_ranges(&push),
                None,
            )
            .map_err(vk_err(format!("creating pipeline layout of '{name}'")))?
    };
    gpu.set_name(layout, &format!("{name} (layout)"));
    Ok((layout, all))
}

struct SpecData {
    entries: Vec<vk::SpecializationMapEntry>,
    data: Vec<u8>,
}

fn spec_data(spec: &[Spec]) -> SpecData {
    let mut entries = Vec::new();
    let mut data = Vec::new();
    for (i, &(id, v)) in spec.iter().enumerate() {
        entries.push(vk::SpecializationMapEntry {
            constant_id: id,
            offset: (i * 4) as u32,
            size: 4,
        });
        data.extend_from_slice(&v.to_le_bytes());
    }
    SpecData { entries, data }
}

impl Pipeline {
    /// A compute pipeline from SPIR-V with the given bindings and constants.
    pub fn compute(
        gpu: &Gpu,
        name: &str,
        spv: &[u8],
        sets: &[&Arc<SetLayout>],
        spec: &[Spec],
    ) -> GpuResult<Self> {
        let key = key(&[spv], sets, spec, None);
        let bind_point = vk::PipelineBindPoint::COMPUTE;
        if let Some(object) = gpu.pipelines.get(&key) {
            return Ok(Self::shared(gpu, object, bind_point, name));
        }
        let t0 = std::time::Instant::now();
        let module = ShaderModule::new(gpu, name, spv)?;
        let (layout, _sets) = make_layout(gpu, name, &[("cs", spv)], sets)?;
        unsafe {
            let sd = spec_data(spec);
            let si = vk::SpecializationInfo::default()
                .map_entries(&sd.entries)
                .data(&sd.data);
            let stage = vk::PipelineShaderStageCreateInfo::default()
                .stage(vk::ShaderStageFlags::COMPUTE)
                .module(module.raw)
                .name(c"main")
                .specialization_info(&si);
            let info = [vk::ComputePipelineCreateInfo::default()
                .stage(stage)
                .layout(layout)];
            let raw = match gpu
                .device
                .create_compute_pipelines(gpu.pipelines.cache, &info, None)
            {
                Ok(p) => p[0],
                Err((_, e)) => {
                    gpu.device.destroy_pipeline_layout(layout, None);
                    return Err(vk_err(format!("creating compute pipeline '{name}'"))(e));
                }
            };
            Ok(Self::stored(gpu, key, raw, layout, t0, bind_point, name))
        }
    }

    /// A pipeline just created, kept in the device's store.
    fn stored(
        gpu: &Gpu,
        key: PipelineKey,
        raw: vk::Pipeline,
        layout: vk::PipelineLayout,
        t0: std::time::Instant,
        bind_point: vk::PipelineBindPoint,
        name: &str,
    ) -> Self {
        gpu.set_name(raw, name);
        let object = PipelineObject::new(&gpu.device, raw, layout);
        let object = gpu
            .pipelines
            .insert(key, object, t0.elapsed().as_secs_f64(), name);
        Self::shared(gpu, object, bind_point, name)
    }

    fn shared(
        gpu: &Gpu,
        object: Arc<PipelineObject>,
        bind_point: vk::PipelineBindPoint,
        name: &str,
    ) -> Self {
        Self {
            gpu: gpu.clone(),
            raw: object.raw,
            layout: object.layout,
            _object: object,
            bind_point,
            name: name.to_string(),
        }
    }

    /// A graphics pipeline for dynamic rendering (no vertex buffers: vertices
    /// come from `gl_VertexIndex`/`gl_InstanceIndex` and storage buffers).
    #[allow(clippy::too_many_arguments)]
    pub fn graphics(
        gpu: &Gpu,
        name: &str,
        vs: &[u8],
        fs: &[u8],
        sets: &[&Arc<SetLayout>],
        spec: &[Spec],
        desc: &GraphicsDesc,
    ) -> GpuResult<Self> {
        let key = key(&[vs, fs], sets, spec, Some(desc));
        let bind_point = vk::PipelineBindPoint::GRAPHICS;
        if let Some(object) = gpu.pipelines.get(&key) {
            return Ok(Self::shared(gpu, object, bind_point, name));
        }
        let t0 = std::time::Instant::now();
        let vmod = ShaderModule::new(gpu, &format!("{name} (vs)"), vs)?;
        let fmod = ShaderModule::new(gpu, &format!("{name} (fs)"), fs)?;
        let (layout, _sets) = make_layout(gpu, name, &[("vs", vs), ("fs", fs)], sets)?;
        unsafe {
            let sd = spec_data(spec);
            let si = vk::SpecializationInfo::default()
                .map_entries(&sd.entries)
                .data(&sd.data);
            let stages = [
                vk::PipelineShaderStageCreateInfo::default()
                    .stage(vk::ShaderStageFlags::VERTEX)
                    .module(vmod.raw)
                    .name(c"main")
                    .specialization_info(&si),
                vk::PipelineShaderStageCreateInfo::default()
                    .stage(vk::ShaderStageFlags::FRAGMENT)
                    .module(fmod.raw)
                    .name(c"main")
                    .specialization_info(&si),
            ];
            let vi = vk::PipelineVertexInputStateCreateInfo::default();
            let ia = vk::PipelineInputAssemblyStateCreateInfo::default()
                .topology(vk::PrimitiveTopology::TRIANGLE_LIST);
            let vp = vk::PipelineViewportStateCreateInfo::default()
                .viewport_count(1)
                .scissor_count(1);
            let rs = vk::PipelineRasterizationStateCreateInfo::default()
                .polygon_mode(vk::PolygonMode::FILL)
                .cull_mode(desc.cull)
                .front_face(vk::FrontFace::COUNTER_CLOCKWISE)
                .line_width(1.0);
            let ms = vk::PipelineMultisampleStateCreateInfo::default()
                .rasterization_samples(vk::SampleCountFlags::TYPE_1);
            let ds = vk::PipelineDepthStencilStateCreateInfo::default()
                .depth_test_enable(desc.depth_test)
                .depth_write_enable(desc.depth_write)
                .depth_compare_op(desc.depth_compare);
            let mask = if desc.color_write {
                vk::ColorComponentFlags::RGBA
            } else {
                vk::ColorComponentFlags::empty()
            };
            let blends: Vec<_> = desc
                .color_formats
                .iter()
                .map(|_| vk::PipelineColorBlendAttachmentState::default().color_write_mask(mask))
                .collect();
            let cb = vk::PipelineColorBlendStateCreateInfo::default().attachments(&blends);
            let dyn_states = [vk::DynamicState::VIEWPORT, vk::DynamicState::SCISSOR];
            let dy = vk::PipelineDynamicStateCreateInfo::default().dynamic_states(&dyn_states);
            let mut ri = vk::PipelineRenderingCreateInfo::default()
                .color_attachment_formats(&desc.color_formats)
                .depth_attachment_format(desc.depth_format.unwrap_or(vk::Format::UNDEFINED));
            let info = [vk::GraphicsPipelineCreateInfo::default()
                .stages(&stages)
                .vertex_input_state(&vi)
                .input_assembly_state(&ia)
                .viewport_state(&vp)
                .rasterization_state(&rs)
                .multisample_state(&ms)
                .depth_stencil_state(&ds)
                .color_blend_state(&cb)
                .dynamic_state(&dy)
                .layout(layout)
                .push_next(&mut ri)];
            let raw = match gpu
                .device
                .create_graphics_pipelines(gpu.pipelines.cache, &info, None)
            {
                Ok(p) => p[0],
                Err((_, e)) => {
                    gpu.device.destroy_pipeline_layout(layout, None);
                    return Err(vk_err(format!("creating graphics pipeline '{name}'"))(e));
                }
            };
            Ok(Self::stored(gpu, key, raw, layout, t0, bind_point, name))
        }
    }

    /// Sets the push constants (four words; see `PUSH_BYTES`).
    pub fn push(&self, cmd: vk::CommandBuffer, words: [u32; 4]) {
        let bytes: Vec<u8> = words.iter().flat_map(|w| w.to_le_bytes()).collect();
        unsafe {
            self.gpu
                .device
                .cmd_push_constants(cmd, self.layout, PUSH_STAGES, 0, &bytes)
        };
    }

    /// Binds the pipeline and descriptor sets (each at its layout's set
    /// number).
    pub fn bind(&self, cmd: vk::CommandBuffer, sets: &[&DescriptorSet]) {
        unsafe {
            self.gpu
                .device
                .cmd_bind_pipeline(cmd, self.bind_point, self.raw);
            for s in sets {
                self.gpu.device.cmd_bind_descriptor_sets(
                    cmd,
                    self.bind_point,
                    self.layout,
                    s.layout.set,
                    &[s.raw],
                    &[],
                );
            }
        }
    }
}

/// A pipeline with its own pass-local set (set 2), whose layout holds the
/// bindings of `pass` that its shaders declare.
pub struct PassPipeline {
    pub pipeline: Pipeline,
    pub set: super::CachedSet,
}

impl PassPipeline {
    #[allow(clippy::too_many_arguments)]
    pub fn graphics(
        gpu: &Gpu,
        name: &str,
        vs: &[u8],
        fs: &[u8],
        shared: &[&Arc<SetLayout>],
        pass: &[BindingDecl],
        spec: &[Spec],
        desc: &GraphicsDesc,
    ) -> GpuResult<Self> {
        let layout = SetLayout::for_shaders(gpu, name, super::SET_PASS, pass, &[vs, fs])?;
        let mut sets = shared.to_vec();
        sets.push(&layout);
        Ok(PassPipeline {
            pipeline: Pipeline::graphics(gpu, name, vs, fs, &sets, spec, desc)?,
            set: super::CachedSet::new(gpu, &layout, name),
        })
    }

    pub fn compute(
        gpu: &Gpu,
        name: &str,
        cs: &[u8],
        shared: &[&Arc<SetLayout>],
        pass: &[BindingDecl],
        spec: &[Spec],
    ) -> GpuResult<Self> {
        let layout = SetLayout::for_shaders(gpu, name, super::SET_PASS, pass, &[cs])?;
        let mut sets = shared.to_vec();
        sets.push(&layout);
        Ok(PassPipeline {
            pipeline: Pipeline::compute(gpu, name, cs, &sets, spec)?,
            set: super::CachedSet::new(gpu, &layout, name),
        })
    }
}
