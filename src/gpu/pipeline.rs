//! Shader modules, descriptor sets and pipelines (compute and dynamic-rendering
//! graphics). Variants are chosen with specialization constants.

use super::{vk_err, Buffer, Gpu, GpuResult, Image};
use ash::vk;

/// What a descriptor binding holds; binding `i` of set 0 is `kinds[i]`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BindingKind {
    StorageBuffer,
    UniformBuffer,
    StorageImage,
    /// A sampled image with its sampler (combined image sampler).
    SampledImage,
}

/// A resource bound to a binding.
pub enum Bind<'a> {
    Buffer(&'a Buffer),
    Image(&'a Image),
    Sampled(&'a super::Image3D, &'a super::Sampler),
}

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

/// A pipeline with its layout and one descriptor set.
pub struct Pipeline {
    gpu: Gpu,
    pub raw: vk::Pipeline,
    pub layout: vk::PipelineLayout,
    set_layout: vk::DescriptorSetLayout,
    pool: vk::DescriptorPool,
    pub set: vk::DescriptorSet,
    bind_point: vk::PipelineBindPoint,
    kinds: Vec<BindingKind>,
    pub name: String,
}

fn descriptor_type(k: BindingKind) -> vk::DescriptorType {
    match k {
        BindingKind::StorageBuffer => vk::DescriptorType::STORAGE_BUFFER,
        BindingKind::UniformBuffer => vk::DescriptorType::UNIFORM_BUFFER,
        BindingKind::StorageImage => vk::DescriptorType::STORAGE_IMAGE,
        BindingKind::SampledImage => vk::DescriptorType::COMBINED_IMAGE_SAMPLER,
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

struct Layouts {
    set_layout: vk::DescriptorSetLayout,
    layout: vk::PipelineLayout,
    pool: vk::DescriptorPool,
    set: vk::DescriptorSet,
}

unsafe fn make_layouts(
    gpu: &Gpu,
    name: &str,
    kinds: &[BindingKind],
    stages: vk::ShaderStageFlags,
) -> GpuResult<Layouts> {
    let d = &gpu.device;
    let bindings: Vec<_> = kinds
        .iter()
        .enumerate()
        .map(|(i, &k)| {
            vk::DescriptorSetLayoutBinding::default()
                .binding(i as u32)
                .descriptor_type(descriptor_type(k))
                .descriptor_count(1)
                .stage_flags(stages)
        })
        .collect();
    let set_layout = d
        .create_descriptor_set_layout(
            &vk::DescriptorSetLayoutCreateInfo::default().bindings(&bindings),
            None,
        )
        .map_err(vk_err(format!(
            "creating descriptor set layout of '{name}'"
        )))?;
    let sl = [set_layout];
    let layout = match d.create_pipeline_layout(
        &vk::PipelineLayoutCreateInfo::default().set_layouts(&sl),
        None,
    ) {
        Ok(l) => l,
        Err(e) => {
            d.destroy_descriptor_set_layout(set_layout, None);
            return Err(vk_err(format!("creating pipeline layout of '{name}'"))(e));
        }
    };
    let mut sizes: Vec<vk::DescriptorPoolSize> = Vec::new();
    for &k in kinds {
        let ty = descriptor_type(k);
        match sizes.iter_mut().find(|s| s.ty == ty) {
            Some(s) => s.descriptor_count += 1,
            None => sizes.push(vk::DescriptorPoolSize {
                ty,
                descriptor_count: 1,
            }),
        }
    }
    if sizes.is_empty() {
        sizes.push(vk::DescriptorPoolSize {
            ty: vk::DescriptorType::STORAGE_BUFFER,
            descriptor_count: 1,
        });
    }
    let pool = match d.create_descriptor_pool(
        &vk::DescriptorPoolCreateInfo::default()
            .max_sets(1)
            .pool_sizes(&sizes),
        None,
    ) {
        Ok(p) => p,
        Err(e) => {
            d.destroy_pipeline_layout(layout, None);
            d.destroy_descriptor_set_layout(set_layout, None);
            return Err(vk_err(format!("creating descriptor pool of '{name}'"))(e));
        }
    };
    let set = match d.allocate_descriptor_sets(
        &vk::DescriptorSetAllocateInfo::default()
            .descriptor_pool(pool)
            .set_layouts(&sl),
    ) {
        Ok(s) => s[0],
        Err(e) => {
            d.destroy_descriptor_pool(pool, None);
            d.destroy_pipeline_layout(layout, None);
            d.destroy_descriptor_set_layout(set_layout, None);
            return Err(vk_err(format!("allocating descriptor set of '{name}'"))(e));
        }
    };
    gpu.set_name(set_layout, &format!("{name} (set layout)"));
    gpu.set_name(layout, &format!("{name} (layout)"));
    gpu.set_name(pool, &format!("{name} (descriptor pool)"));
    gpu.set_name(set, &format!("{name} (descriptor set)"));
    Ok(Layouts {
        set_layout,
        layout,
        pool,
        set,
    })
}

unsafe fn destroy_layouts(gpu: &Gpu, l: &Layouts) {
    gpu.device.destroy_descriptor_pool(l.pool, None);
    gpu.device.destroy_pipeline_layout(l.layout, None);
    gpu.device.destroy_descriptor_set_layout(l.set_layout, None);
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
        kinds: &[BindingKind],
        spec: &[Spec],
    ) -> GpuResult<Self> {
        let module = ShaderModule::new(gpu, name, spv)?;
        unsafe {
            let l = make_layouts(gpu, name, kinds, vk::ShaderStageFlags::COMPUTE)?;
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
                .layout(l.layout)];
            let raw =
                match gpu
                    .device
                    .create_compute_pipelines(vk::PipelineCache::null(), &info, None)
                {
                    Ok(p) => p[0],
                    Err((_, e)) => {
                        destroy_layouts(gpu, &l);
                        return Err(vk_err(format!("creating compute pipeline '{name}'"))(e));
                    }
                };
            gpu.set_name(raw, name);
            Ok(Self {
                gpu: gpu.clone(),
                raw,
                layout: l.layout,
                set_layout: l.set_layout,
                pool: l.pool,
                set: l.set,
                bind_point: vk::PipelineBindPoint::COMPUTE,
                kinds: kinds.to_vec(),
                name: name.to_string(),
            })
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
        kinds: &[BindingKind],
        spec: &[Spec],
        desc: &GraphicsDesc,
    ) -> GpuResult<Self> {
        let vmod = ShaderModule::new(gpu, &format!("{name} (vs)"), vs)?;
        let fmod = ShaderModule::new(gpu, &format!("{name} (fs)"), fs)?;
        unsafe {
            let l = make_layouts(
                gpu,
                name,
                kinds,
                vk::ShaderStageFlags::VERTEX | vk::ShaderStageFlags::FRAGMENT,
            )?;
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
                .layout(l.layout)
                .push_next(&mut ri)];
            let raw =
                match gpu
                    .device
                    .create_graphics_pipelines(vk::PipelineCache::null(), &info, None)
                {
                    Ok(p) => p[0],
                    Err((_, e)) => {
                        destroy_layouts(gpu, &l);
                        return Err(vk_err(format!("creating graphics pipeline '{name}'"))(e));
                    }
                };
            gpu.set_name(raw, name);
            Ok(Self {
                gpu: gpu.clone(),
                raw,
                layout: l.layout,
                set_layout: l.set_layout,
                pool: l.pool,
                set: l.set,
                bind_point: vk::PipelineBindPoint::GRAPHICS,
                kinds: kinds.to_vec(),
                name: name.to_string(),
            })
        }
    }

    /// Points the descriptor set at `binds` (binding i = binds[i]). Only call
    /// while no submitted work uses this pipeline (rtvg waits per submit).
    pub fn bind_resources(&self, binds: &[Bind]) {
        assert_eq!(
            binds.len(),
            self.kinds.len(),
            "pipeline '{}': binding count mismatch",
            self.name
        );
        let mut buf_infos = Vec::new();
        let mut img_infos = Vec::new();
        for b in binds {
            match b {
                Bind::Buffer(buf) => buf_infos.push([buf.descriptor()]),
                Bind::Image(img) => img_infos.push([vk::DescriptorImageInfo {
                    sampler: vk::Sampler::null(),
                    image_view: img.view,
                    image_layout: vk::ImageLayout::GENERAL,
                }]),
                Bind::Sampled(img, smp) => img_infos.push([vk::DescriptorImageInfo {
                    sampler: smp.raw,
                    image_view: img.view,
                    image_layout: vk::ImageLayout::SHADER_READ_ONLY_OPTIMAL,
                }]),
            }
        }
        let (mut bi, mut ii) = (0, 0);
        let mut writes = Vec::new();
        for (i, (b, &k)) in binds.iter().zip(&self.kinds).enumerate() {
            let w = vk::WriteDescriptorSet::default()
                .dst_set(self.set)
                .dst_binding(i as u32)
                .descriptor_type(descriptor_type(k));
            let w = match b {
                Bind::Buffer(_) => {
                    assert!(
                        k != BindingKind::StorageImage,
                        "pipeline '{}': binding {i} wants an image",
                        self.name
                    );
                    bi += 1;
                    w.buffer_info(&buf_infos[bi - 1])
                }
                Bind::Image(_) => {
                    assert!(
                        k == BindingKind::StorageImage,
                        "pipeline '{}': binding {i} wants a storage image",
                        self.name
                    );
                    ii += 1;
                    w.image_info(&img_infos[ii - 1])
                }
                Bind::Sampled(..) => {
                    assert!(
                        k == BindingKind::SampledImage,
                        "pipeline '{}': binding {i} wants a sampled image",
                        self.name
                    );
                    ii += 1;
                    w.image_info(&img_infos[ii - 1])
                }
            };
            writes.push(w);
        }
        unsafe { self.gpu.device.update_descriptor_sets(&writes, &[]) };
    }

    /// Binds the pipeline and its descriptor set.
    pub fn bind(&self, cmd: vk::CommandBuffer) {
        unsafe {
            self.gpu
                .device
                .cmd_bind_pipeline(cmd, self.bind_point, self.raw);
            self.gpu.device.cmd_bind_descriptor_sets(
                cmd,
                self.bind_point,
                self.layout,
                0,
                &[self.set],
                &[],
            );
        }
    }
}

impl Drop for Pipeline {
    fn drop(&mut self) {
        unsafe {
            self.gpu.device.destroy_pipeline(self.raw, None);
            destroy_layouts(
                &self.gpu,
                &Layouts {
                    set_layout: self.set_layout,
                    layout: self.layout,
                    pool: self.pool,
                    set: self.set,
                },
            );
        }
    }
}
