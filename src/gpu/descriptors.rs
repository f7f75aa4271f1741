//! Descriptor sets by owner. Set 0 holds the frame uniforms (the renderer),
//! set 1 the volume (brick pool, index texture, skip cells, gradient pool,
//! brick feedback: residency, written when its buffers change, not per
//! frame), set 2 a pass's own resources; set 3 is kept for the light
//! passes. A set layout is declared once on the Rust side as a table of
//! `BindingDecl` (the GLSL block or image name, its binding number, its
//! kind); the shader side declares the same names once in GLSL. Pipeline
//! creation checks every resource the SPIR-V declares against the tables
//! (`check_bindings`), and a GPU-free test does the same for every shader.

use super::{vk_err, Buffer, Gpu, GpuResult, Image};
use ash::vk;
use std::sync::Arc;

/// Set numbers by owner.
pub const SET_FRAME: u32 = 0;
pub const SET_VOLUME: u32 = 1;
pub const SET_PASS: u32 = 2;

/// What a descriptor binding holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BindingKind {
    StorageBuffer,
    UniformBuffer,
    StorageImage,
    /// A sampled image with its sampler (combined image sampler).
    SampledImage,
}

impl BindingKind {
    pub(crate) fn descriptor_type(self) -> vk::DescriptorType {
        match self {
            BindingKind::StorageBuffer => vk::DescriptorType::STORAGE_BUFFER,
            BindingKind::UniformBuffer => vk::DescriptorType::UNIFORM_BUFFER,
            BindingKind::StorageImage => vk::DescriptorType::STORAGE_IMAGE,
            BindingKind::SampledImage => vk::DescriptorType::COMBINED_IMAGE_SAMPLER,
        }
    }
}

/// One binding of a set layout.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BindingDecl {
    /// The GLSL name: the block's type name for buffers (`BrickPool`), the
    /// variable's name for images (`ray_start_image`).
    pub name: &'static str,
    pub binding: u32,
    pub kind: BindingKind,
    /// Only some variants declare it (their SPIR-V differs by a #define):
    /// the layouts of the others leave it out. Documentation: the layout
    /// of a pipeline is what its shaders declare (`SetLayout::for_shaders`).
    pub optional: bool,
}

/// A binding that every pipeline using the layout reads.
pub const fn binding(name: &'static str, binding: u32, kind: BindingKind) -> BindingDecl {
    BindingDecl {
        name,
        binding,
        kind,
        optional: false,
    }
}

/// A binding only some variants declare.
pub const fn optional(name: &'static str, binding: u32, kind: BindingKind) -> BindingDecl {
    BindingDecl {
        name,
        binding,
        kind,
        optional: true,
    }
}

/// A resource written into a set.
#[derive(Clone, Copy)]
pub enum Bind<'a> {
    Buffer(&'a Buffer),
    Image(&'a Image),
    Sampled(&'a super::Image3D, &'a super::Sampler),
}

/// A descriptor set layout and its declaration.
pub struct SetLayout {
    gpu: Gpu,
    pub raw: vk::DescriptorSetLayout,
    pub set: u32,
    pub bindings: Vec<BindingDecl>,
    pub name: String,
}

impl SetLayout {
    /// The layout of the declared bindings that `shaders` use at `set`
    /// (each variant's layout holds exactly what its SPIR-V declares).
    pub fn for_shaders(
        gpu: &Gpu,
        name: &str,
        set: u32,
        declared: &[BindingDecl],
        shaders: &[&[u8]],
    ) -> GpuResult<Arc<Self>> {
        let mut used = Vec::new();
        for spv in shaders {
            let b =
                super::reflect::bindings(spv).unwrap_or_else(|e| panic!("pipeline '{name}': {e}"));
            used.extend(
                b.into_iter()
                    .filter(|(_, s, _)| *s == set)
                    .map(|(n, _, _)| n),
            );
        }
        let kept: Vec<BindingDecl> = declared
            .iter()
            .filter(|d| used.iter().any(|n| n == d.name))
            .copied()
            .collect();
        Self::new(gpu, name, set, &kept)
    }

    pub fn new(gpu: &Gpu, name: &str, set: u32, bindings: &[BindingDecl]) -> GpuResult<Arc<Self>> {
        let stages = vk::ShaderStageFlags::VERTEX
            | vk::ShaderStageFlags::FRAGMENT
            | vk::ShaderStageFlags::COMPUTE;
        let vk_bindings: Vec<_> = bindings
            .iter()
            .map(|b| {
                vk::DescriptorSetLayoutBinding::default()
                    .binding(b.binding)
                    .descriptor_type(b.kind.descriptor_type())
                    .descriptor_count(1)
                    .stage_flags(stages)
            })
            .collect();
        let raw = unsafe {
            gpu.device
                .create_descriptor_set_layout(
                    &vk::DescriptorSetLayoutCreateInfo::default().bindings(&vk_bindings),
                    None,
                )
                .map_err(vk_err(format!("creating descriptor set layout '{name}'")))?
        };
        gpu.set_name(raw, &format!("{name} (set {set} layout)"));
        Ok(Arc::new(SetLayout {
            gpu: gpu.clone(),
            raw,
            set,
            bindings: bindings.to_vec(),
            name: name.to_string(),
        }))
    }
}

impl Drop for SetLayout {
    fn drop(&mut self) {
        unsafe {
            self.gpu
                .device
                .destroy_descriptor_set_layout(self.raw, None)
        };
    }
}

/// A descriptor set (with its own pool) of one layout.
pub struct DescriptorSet {
    gpu: Gpu,
    pub layout: Arc<SetLayout>,
    pool: vk::DescriptorPool,
    pub raw: vk::DescriptorSet,
    pub name: String,
}

impl DescriptorSet {
    pub fn new(gpu: &Gpu, layout: &Arc<SetLayout>, name: &str) -> GpuResult<Self> {
        let mut sizes: Vec<vk::DescriptorPoolSize> = Vec::new();
        for b in &layout.bindings {
            let ty = b.kind.descriptor_type();
            match sizes.iter_mut().find(|s| s.ty == ty) {
                Some(s) => s.descriptor_count += 1,
                None => sizes.push(vk::DescriptorPoolSize {
                    ty,
                    descriptor_count: 1,
                }),
            }
        }
        unsafe {
            let d = &gpu.device;
            let pool = d
                .create_descriptor_pool(
                    &vk::DescriptorPoolCreateInfo::default()
                        .max_sets(1)
                        .pool_sizes(&sizes),
                    None,
                )
                .map_err(vk_err(format!("creating descriptor pool of '{name}'")))?;
            let layouts = [layout.raw];
            let raw = match d.allocate_descriptor_sets(
                &vk::DescriptorSetAllocateInfo::default()
                    .descriptor_pool(pool)
                    .set_layouts(&layouts),
            ) {
                Ok(s) => s[0],
                Err(e) => {
                    d.destroy_descriptor_pool(pool, None);
                    return Err(vk_err(format!("allocating descriptor set '{name}'"))(e));
                }
            };
            gpu.set_name(pool, &format!("{name} (descriptor pool)"));
            gpu.set_name(raw, &format!("{name} (descriptor set {})", layout.set));
            Ok(DescriptorSet {
                gpu: gpu.clone(),
                layout: layout.clone(),
                pool,
                raw,
                name: name.to_string(),
            })
        }
    }

    /// Points the named bindings at resources. Only call while no
    /// submitted work uses this set. A name the layout does not declare, or
    /// a resource of the wrong kind, is a bug and panics.
    pub fn write(&self, binds: &[(&str, Bind)]) {
        let mut buf_infos = Vec::with_capacity(binds.len());
        let mut img_infos = Vec::with_capacity(binds.len());
        let mut targets = Vec::with_capacity(binds.len());
        for (name, b) in binds {
            let decl = self
                .layout
                .bindings
                .iter()
                .find(|d| d.name == *name)
                .unwrap_or_else(|| {
                    panic!(
                        "descriptor set '{}': layout '{}' has no binding '{name}'",
                        self.name, self.layout.name
                    )
                });
            let ok = matches!(
                (b, decl.kind),
                (
                    Bind::Buffer(_),
                    BindingKind::StorageBuffer | BindingKind::UniformBuffer
                ) | (Bind::Image(_), BindingKind::StorageImage)
                    | (Bind::Sampled(..), BindingKind::SampledImage)
            );
            assert!(
                ok,
                "descriptor set '{}': binding '{name}' is a {:?}",
                self.name, decl.kind
            );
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
            targets.push(decl);
        }
        let (mut bi, mut ii) = (0, 0);
        let writes: Vec<_> = binds
            .iter()
            .zip(&targets)
            .map(|((_, b), decl)| {
                let w = vk::WriteDescriptorSet::default()
                    .dst_set(self.raw)
                    .dst_binding(decl.binding)
                    .descriptor_type(decl.kind.descriptor_type());
                match b {
                    Bind::Buffer(_) => {
                        bi += 1;
                        w.buffer_info(&buf_infos[bi - 1])
                    }
                    _ => {
                        ii += 1;
                        w.image_info(&img_infos[ii - 1])
                    }
                }
            })
            .collect();
        unsafe { self.gpu.device.update_descriptor_sets(&writes, &[]) };
    }
}

impl Drop for DescriptorSet {
    /// Deferred while work is in flight (it may still bind the set).
    fn drop(&mut self) {
        self.gpu
            .destroy_later(super::frames::Deferred::DescriptorPool(self.pool));
    }
}

/// Checks every resource a shader declares against the set layouts it is
/// used with (`layouts[k]` describes its set): `Err` names each resource
/// whose set or binding differs, or that no layout declares.
pub fn check_bindings(
    spv: &[u8],
    shader: &str,
    layouts: &[(u32, &[BindingDecl])],
) -> Result<(), String> {
    let mut errors = Vec::new();
    for (name, set, bind) in super::reflect::bindings(spv)? {
        let found = layouts
            .iter()
            .flat_map(|(s, decls)| decls.iter().map(move |d| (*s, d)))
            .find(|(_, d)| d.name == name);
        match found {
            Some((s, d)) if s == set && d.binding == bind => {}
            Some((s, d)) => errors.push(format!(
                "'{name}' is at set {set} binding {bind} in GLSL but set {s} binding {} in Rust",
                d.binding
            )),
            None => errors.push(format!(
                "'{name}' (set {set} binding {bind}) is in no set layout of the pipeline"
            )),
        }
    }
    if errors.is_empty() {
        Ok(())
    } else {
        Err(format!("{shader}: {}", errors.join("; ")))
    }
}

/// A pass's descriptor set of one layout, made anew only when what it
/// points at changes (targets resized, a buffer replaced, a binding no
/// longer used): a set never keeps pointing at a destroyed resource.
pub struct CachedSet {
    gpu: Gpu,
    layout: Arc<SetLayout>,
    name: String,
    current: std::cell::RefCell<Option<(std::rc::Rc<DescriptorSet>, Vec<(String, u64)>)>>,
}

impl CachedSet {
    pub fn new(gpu: &Gpu, layout: &Arc<SetLayout>, name: &str) -> Self {
        CachedSet {
            gpu: gpu.clone(),
            layout: layout.clone(),
            name: name.to_string(),
            current: Default::default(),
        }
    }

    pub fn layout(&self) -> &Arc<SetLayout> {
        &self.layout
    }

    /// The set holding what `offered` has for this layout's bindings
    /// (resources the layout does not declare are left out; a declared
    /// binding that is not offered is a bug and panics). Only call while no
    /// submitted work uses the previous set.
    pub fn get(&self, offered: &[(&str, Bind)]) -> GpuResult<std::rc::Rc<DescriptorSet>> {
        let binds: Vec<&(&str, Bind)> = offered
            .iter()
            .filter(|(n, _)| self.layout.bindings.iter().any(|d| d.name == *n))
            .collect();
        for d in &self.layout.bindings {
            assert!(
                binds.iter().any(|(n, _)| *n == d.name),
                "descriptor set '{}': binding '{}' not offered",
                self.name,
                d.name
            );
        }
        let key: Vec<(String, u64)> = binds
            .iter()
            .map(|(n, b)| {
                let h = match b {
                    Bind::Buffer(b) => b.id,
                    Bind::Image(i) => i.id,
                    Bind::Sampled(i, s) => {
                        use ash::vk::Handle;
                        i.view.as_raw() ^ s.raw.as_raw().rotate_left(32)
                    }
                };
                (n.to_string(), h)
            })
            .collect();
        let mut cur = self.current.borrow_mut();
        if let Some((set, k)) = cur.as_ref() {
            if *k == key {
                return Ok(set.clone());
            }
        }
        *cur = None;
        let set = DescriptorSet::new(&self.gpu, &self.layout, &self.name)?;
        let writes: Vec<(&str, Bind)> = binds.iter().map(|(n, b)| (*n, *b)).collect();
        set.write(&writes);
        let set = std::rc::Rc::new(set);
        *cur = Some((set.clone(), key));
        Ok(set)
    }
}
