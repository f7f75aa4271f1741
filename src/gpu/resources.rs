//! Buffers and images with owned lifetimes; every allocation goes through
//! gpu-allocator and every object gets a debug name.

use super::{vk_err, Gpu, GpuError, GpuResult};
use ash::vk;
use gpu_allocator::vulkan::{Allocation, AllocationCreateDesc, AllocationScheme};
use gpu_allocator::MemoryLocation;

/// A buffer and its allocation.
pub struct Buffer {
    gpu: Gpu,
    pub raw: vk::Buffer,
    alloc: Option<Allocation>,
    pub size: u64,
    pub name: String,
    /// Last access, for the frame graph's barriers.
    pub(crate) tracked: super::access::Tracked,
    /// Unique for the process's lifetime (handles may be reused).
    pub id: u64,
}

/// A fresh object id.
pub(crate) fn next_id() -> u64 {
    static NEXT: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(1);
    NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed)
}

fn alloc_err(what: &str) -> impl FnOnce(gpu_allocator::AllocationError) -> GpuError + '_ {
    move |source| match source {
        gpu_allocator::AllocationError::OutOfMemory => GpuError::OutOfMemory {
            what: format!("allocating '{what}'"),
        },
        error => GpuError::Alloc {
            what: what.to_string(),
            error,
        },
    }
}

impl Buffer {
    pub fn new(
        gpu: &Gpu,
        name: &str,
        size: u64,
        usage: vk::BufferUsageFlags,
        location: MemoryLocation,
    ) -> GpuResult<Self> {
        let size = size.max(4);
        if usage.contains(vk::BufferUsageFlags::STORAGE_BUFFER)
            && size > gpu.limits().max_storage_buffer_range as u64
        {
            return Err(GpuError::Limit(format!(
                "'{name}' needs {size} bytes but this device binds at most {} bytes as one storage buffer (maxStorageBufferRange)",
                gpu.limits().max_storage_buffer_range
            )));
        }
        let d = &gpu.device;
        unsafe {
            let raw = d
                .create_buffer(
                    &vk::BufferCreateInfo::default()
                        .size(size)
                        .usage(usage)
                        .sharing_mode(vk::SharingMode::EXCLUSIVE),
                    None,
                )
                .map_err(vk_err(format!("creating buffer '{name}'")))?;
            let req = d.get_buffer_memory_requirements(raw);
            let alloc = gpu
                .allocator
                .lock()
                .unwrap()
                .allocate(&AllocationCreateDesc {
                    name,
                    requirements: req,
                    location,
                    linear: true,
                    allocation_scheme: AllocationScheme::GpuAllocatorManaged,
                });
            let alloc = match alloc {
                Ok(a) => a,
                Err(e) => {
                    d.destroy_buffer(raw, None);
                    return Err(alloc_err(name)(e));
                }
            };
            if let Err(e) = d.bind_buffer_memory(raw, alloc.memory(), alloc.offset()) {
                d.destroy_buffer(raw, None);
                let _ = gpu.allocator.lock().unwrap().free(alloc);
                return Err(vk_err(format!("binding memory of '{name}'"))(e));
            }
            gpu.set_name(raw, name);
            Ok(Self {
                gpu: gpu.clone(),
                raw,
                alloc: Some(alloc),
                size,
                name: name.to_string(),
                tracked: Default::default(),
                id: next_id(),
            })
        }
    }

    /// The buffer's device address, for shaders that reach it through a
    /// buffer reference (the brick and gradient pools). The buffer must
    /// have been created with `SHADER_DEVICE_ADDRESS` usage.
    pub fn device_address(&self) -> u64 {
        unsafe {
            self.gpu
                .device
                .get_buffer_device_address(&vk::BufferDeviceAddressInfo::default().buffer(self.raw))
        }
    }

    /// A device-local buffer filled from `data` through a staging buffer.
    pub fn upload(
        gpu: &Gpu,
        name: &str,
        data: &[u8],
        usage: vk::BufferUsageFlags,
    ) -> GpuResult<Self> {
        let buf = Buffer::new(
            gpu,
            name,
            data.len() as u64,
            usage | vk::BufferUsageFlags::TRANSFER_DST,
            MemoryLocation::GpuOnly,
        )?;
        buf.fill_from(data)?;
        Ok(buf)
    }

    /// Copies `data` into this (device-local) buffer through a staging buffer.
    pub fn fill_from(&self, data: &[u8]) -> GpuResult<()> {
        if data.is_empty() {
            return Ok(());
        }
        let mut staging = Buffer::new(
            &self.gpu,
            &format!("{} (staging)", self.name),
            data.len() as u64,
            vk::BufferUsageFlags::TRANSFER_SRC,
            MemoryLocation::CpuToGpu,
        )?;
        staging.write(0, data)?;
        let (src, dst, n) = (staging.raw, self.raw, data.len() as u64);
        self.gpu
            .submit(&format!("upload of '{}'", self.name), |cmd| unsafe {
                self.gpu.device.cmd_copy_buffer(
                    cmd,
                    src,
                    dst,
                    &[vk::BufferCopy {
                        src_offset: 0,
                        dst_offset: 0,
                        size: n,
                    }],
                );
            })?;
        Ok(())
    }

    /// Writes into a host-visible buffer.
    pub fn write(&mut self, offset: usize, data: &[u8]) -> GpuResult<()> {
        let name = self.name.clone();
        let slice = self
            .alloc
            .as_mut()
            .and_then(|a| a.mapped_slice_mut())
            .ok_or_else(|| GpuError::Limit(format!("buffer '{name}' is not host-visible")))?;
        slice[offset..offset + data.len()].copy_from_slice(data);
        Ok(())
    }

    /// Reads a host-visible buffer.
    pub fn read(&self) -> GpuResult<&[u8]> {
        self.alloc
            .as_ref()
            .and_then(|a| a.mapped_slice())
            .map(|s| &s[..self.size as usize])
            .ok_or_else(|| GpuError::Limit(format!("buffer '{}' is not host-visible", self.name)))
    }

    pub fn descriptor(&self) -> vk::DescriptorBufferInfo {
        vk::DescriptorBufferInfo {
            buffer: self.raw,
            offset: 0,
            range: vk::WHOLE_SIZE,
        }
    }
}

impl Drop for Buffer {
    /// Deferred while work is in flight (it may still use the buffer).
    fn drop(&mut self) {
        if let Some(a) = self.alloc.take() {
            self.gpu
                .destroy_later(super::frames::Deferred::Buffer(self.raw, a));
        }
    }
}

/// Creates an image with one mip level and layer, allocates and binds its
/// memory and creates its view; on any failure frees what it made.
unsafe fn create_image(
    gpu: &Gpu,
    name: &str,
    ty: vk::ImageType,
    view_type: vk::ImageViewType,
    extent: vk::Extent3D,
    format: vk::Format,
    usage: vk::ImageUsageFlags,
    aspect: vk::ImageAspectFlags,
) -> GpuResult<(vk::Image, vk::ImageView, Allocation)> {
    let d = &gpu.device;
    let raw = d
        .create_image(
            &vk::ImageCreateInfo::default()
                .image_type(ty)
                .format(format)
                .extent(extent)
                .mip_levels(1)
                .array_layers(1)
                .samples(vk::SampleCountFlags::TYPE_1)
                .tiling(vk::ImageTiling::OPTIMAL)
                .usage(usage)
                .initial_layout(vk::ImageLayout::UNDEFINED),
            None,
        )
        .map_err(vk_err(format!("creating image '{name}'")))?;
    let req = d.get_image_memory_requirements(raw);
    let alloc = match gpu
        .allocator
        .lock()
        .unwrap()
        .allocate(&AllocationCreateDesc {
            name,
            requirements: req,
            location: MemoryLocation::GpuOnly,
            linear: false,
            allocation_scheme: AllocationScheme::GpuAllocatorManaged,
        }) {
        Ok(a) => a,
        Err(e) => {
            d.destroy_image(raw, None);
            return Err(alloc_err(name)(e));
        }
    };
    let view = d
        .bind_image_memory(raw, alloc.memory(), alloc.offset())
        .and_then(|_| {
            d.create_image_view(
                &vk::ImageViewCreateInfo::default()
                    .image(raw)
                    .view_type(view_type)
                    .format(format)
                    .subresource_range(subresource(aspect)),
                None,
            )
        });
    match view {
        Ok(view) => {
            gpu.set_name(raw, name);
            gpu.set_name(view, &format!("{name} (view)"));
            Ok((raw, view, alloc))
        }
        Err(e) => {
            d.destroy_image(raw, None);
            let _ = gpu.allocator.lock().unwrap().free(alloc);
            Err(vk_err(format!("binding/viewing image '{name}'"))(e))
        }
    }
}

/// A 2D image with one mip level and a view.
pub struct Image {
    gpu: Gpu,
    pub raw: vk::Image,
    pub view: vk::ImageView,
    alloc: Option<Allocation>,
    pub width: u32,
    pub height: u32,
    pub format: vk::Format,
    pub aspect: vk::ImageAspectFlags,
    pub name: String,
    /// Last access and layout, for the frame graph's barriers.
    pub(crate) tracked: super::access::Tracked,
    /// Unique for the process's lifetime (handles may be reused).
    pub id: u64,
}

impl Image {
    pub fn new_2d(
        gpu: &Gpu,
        name: &str,
        width: u32,
        height: u32,
        format: vk::Format,
        usage: vk::ImageUsageFlags,
    ) -> GpuResult<Self> {
        let max = gpu.limits().max_image_dimension2_d;
        if width == 0 || height == 0 || width > max || height > max {
            return Err(GpuError::Limit(format!(
                "image '{name}' of {width}x{height} is outside this device's 1..={max} range"
            )));
        }
        let aspect = if format == vk::Format::D32_SFLOAT {
            vk::ImageAspectFlags::DEPTH
        } else {
            vk::ImageAspectFlags::COLOR
        };
        unsafe {
            let (raw, view, alloc) = create_image(
                gpu,
                name,
                vk::ImageType::TYPE_2D,
                vk::ImageViewType::TYPE_2D,
                vk::Extent3D {
                    width,
                    height,
                    depth: 1,
                },
                format,
                usage,
                aspect,
            )?;
            Ok(Self {
                gpu: gpu.clone(),
                raw,
                view,
                alloc: Some(alloc),
                width,
                height,
                format,
                aspect,
                name: name.to_string(),
                tracked: Default::default(),
                id: next_id(),
            })
        }
    }

    /// Records a layout transition with a full synchronization2 barrier
    /// between the given stages/accesses.
    #[allow(clippy::too_many_arguments)]
    pub fn barrier(
        &self,
        cmd: vk::CommandBuffer,
        old: vk::ImageLayout,
        new: vk::ImageLayout,
        src_stage: vk::PipelineStageFlags2,
        src_access: vk::AccessFlags2,
        dst_stage: vk::PipelineStageFlags2,
        dst_access: vk::AccessFlags2,
    ) {
        let b = [vk::ImageMemoryBarrier2::default()
            .src_stage_mask(src_stage)
            .src_access_mask(src_access)
            .dst_stage_mask(dst_stage)
            .dst_access_mask(dst_access)
            .old_layout(old)
            .new_layout(new)
            .src_queue_family_index(vk::QUEUE_FAMILY_IGNORED)
            .dst_queue_family_index(vk::QUEUE_FAMILY_IGNORED)
            .image(self.raw)
            .subresource_range(subresource(self.aspect))];
        unsafe {
            self.gpu.device.cmd_pipeline_barrier2(
                cmd,
                &vk::DependencyInfo::default().image_memory_barriers(&b),
            )
        };
    }

    /// Records a copy of the whole image (in TRANSFER_SRC_OPTIMAL) into `buf`.
    pub fn copy_to_buffer(&self, cmd: vk::CommandBuffer, buf: &Buffer) {
        let region = vk::BufferImageCopy::default()
            .image_subresource(vk::ImageSubresourceLayers {
                aspect_mask: self.aspect,
                mip_level: 0,
                base_array_layer: 0,
                layer_count: 1,
            })
            .image_extent(vk::Extent3D {
                width: self.width,
                height: self.height,
                depth: 1,
            });
        unsafe {
            self.gpu.device.cmd_copy_image_to_buffer(
                cmd,
                self.raw,
                vk::ImageLayout::TRANSFER_SRC_OPTIMAL,
                buf.raw,
                &[region],
            )
        };
    }
}

pub fn subresource(aspect: vk::ImageAspectFlags) -> vk::ImageSubresourceRange {
    vk::ImageSubresourceRange {
        aspect_mask: aspect,
        base_mip_level: 0,
        level_count: 1,
        base_array_layer: 0,
        layer_count: 1,
    }
}

impl Drop for Image {
    /// Deferred while work is in flight (it may still use the image).
    fn drop(&mut self) {
        if let Some(a) = self.alloc.take() {
            self.gpu
                .destroy_later(super::frames::Deferred::Image(self.raw, self.view, a));
        }
    }
}

/// A global memory barrier (buffers written by one pass, read by the next).
pub fn memory_barrier(
    gpu: &Gpu,
    cmd: vk::CommandBuffer,
    src_stage: vk::PipelineStageFlags2,
    src_access: vk::AccessFlags2,
    dst_stage: vk::PipelineStageFlags2,
    dst_access: vk::AccessFlags2,
) {
    let b = [vk::MemoryBarrier2::default()
        .src_stage_mask(src_stage)
        .src_access_mask(src_access)
        .dst_stage_mask(dst_stage)
        .dst_access_mask(dst_access)];
    unsafe {
        gpu.device
            .cmd_pipeline_barrier2(cmd, &vk::DependencyInfo::default().memory_barriers(&b))
    };
}

/// A 3D image (sampled) with a view, filled from bytes at creation.
pub struct Image3D {
    gpu: Gpu,
    pub raw: vk::Image,
    pub view: vk::ImageView,
    alloc: Option<Allocation>,
    pub extent: [u32; 3],
    pub name: String,
}

impl Image3D {
    /// Creates a sampled 3D image of `format` and uploads `data` (tightly
    /// packed texels, x fastest) through a staging buffer; ends in
    /// SHADER_READ_ONLY_OPTIMAL.
    pub fn upload(
        gpu: &Gpu,
        name: &str,
        extent: [u32; 3],
        format: vk::Format,
        data: &[u8],
    ) -> GpuResult<Self> {
        let max = gpu.limits().max_image_dimension3_d;
        if extent.iter().any(|&e| e == 0 || e > max) {
            return Err(GpuError::Limit(format!(
                "3D image '{name}' of {extent:?} is outside this device's 1..={max} range"
            )));
        }
        let d = &gpu.device;
        unsafe {
            let (raw, view, alloc) = create_image(
                gpu,
                name,
                vk::ImageType::TYPE_3D,
                vk::ImageViewType::TYPE_3D,
                vk::Extent3D {
                    width: extent[0],
                    height: extent[1],
                    depth: extent[2],
                },
                format,
                vk::ImageUsageFlags::SAMPLED | vk::ImageUsageFlags::TRANSFER_DST,
                vk::ImageAspectFlags::COLOR,
            )?;
            let img = Image3D {
                gpu: gpu.clone(),
                raw,
                view,
                alloc: Some(alloc),
                extent,
                name: name.to_string(),
            };
            let mut staging = Buffer::new(
                gpu,
                &format!("{name} (staging)"),
                data.len() as u64,
                vk::BufferUsageFlags::TRANSFER_SRC,
                MemoryLocation::CpuToGpu,
            )?;
            staging.write(0, data)?;
            let barrier = |cmd, old, new, ss, sa, ds, da| {
                let b = [vk::ImageMemoryBarrier2::default()
                    .src_stage_mask(ss)
                    .src_access_mask(sa)
                    .dst_stage_mask(ds)
                    .dst_access_mask(da)
                    .old_layout(old)
                    .new_layout(new)
                    .src_queue_family_index(vk::QUEUE_FAMILY_IGNORED)
                    .dst_queue_family_index(vk::QUEUE_FAMILY_IGNORED)
                    .image(raw)
                    .subresource_range(subresource(vk::ImageAspectFlags::COLOR))];
                d.cmd_pipeline_barrier2(
                    cmd,
                    &vk::DependencyInfo::default().image_memory_barriers(&b),
                );
            };
            gpu.submit(&format!("upload of '{name}'"), |cmd| {
                use vk::AccessFlags2 as A;
                use vk::PipelineStageFlags2 as S;
                barrier(
                    cmd,
                    vk::ImageLayout::UNDEFINED,
                    vk::ImageLayout::TRANSFER_DST_OPTIMAL,
                    S::NONE,
                    A::NONE,
                    S::COPY,
                    A::TRANSFER_WRITE,
                );
                let region = vk::BufferImageCopy::default()
                    .image_subresource(vk::ImageSubresourceLayers {
                        aspect_mask: vk::ImageAspectFlags::COLOR,
                        mip_level: 0,
                        base_array_layer: 0,
                        layer_count: 1,
                    })
                    .image_extent(vk::Extent3D {
                        width: extent[0],
                        height: extent[1],
                        depth: extent[2],
                    });
                d.cmd_copy_buffer_to_image(
                    cmd,
                    staging.raw,
                    raw,
                    vk::ImageLayout::TRANSFER_DST_OPTIMAL,
                    &[region],
                );
                barrier(
                    cmd,
                    vk::ImageLayout::TRANSFER_DST_OPTIMAL,
                    vk::ImageLayout::SHADER_READ_ONLY_OPTIMAL,
                    S::COPY,
                    A::TRANSFER_WRITE,
                    S::COMPUTE_SHADER,
                    A::SHADER_SAMPLED_READ,
                );
            })?;
            Ok(img)
        }
    }
}

impl Drop for Image3D {
    fn drop(&mut self) {
        unsafe {
            self.gpu.device.destroy_image_view(self.view, None);
            self.gpu.device.destroy_image(self.raw, None);
        }
        if let Some(a) = self.alloc.take() {
            let _ = self.gpu.allocator.lock().unwrap().free(a);
        }
    }
}

/// A linear, clamp-to-edge sampler.
pub struct Sampler {
    gpu: Gpu,
    pub raw: vk::Sampler,
}

impl Sampler {
    pub fn linear_clamp(gpu: &Gpu, name: &str) -> GpuResult<Self> {
        let raw = unsafe {
            gpu.device
                .create_sampler(
                    &vk::SamplerCreateInfo::default()
                        .mag_filter(vk::Filter::LINEAR)
                        .min_filter(vk::Filter::LINEAR)
                        .mipmap_mode(vk::SamplerMipmapMode::NEAREST)
                        .address_mode_u(vk::SamplerAddressMode::CLAMP_TO_EDGE)
                        .address_mode_v(vk::SamplerAddressMode::CLAMP_TO_EDGE)
                        .address_mode_w(vk::SamplerAddressMode::CLAMP_TO_EDGE)
                        .max_lod(0.0),
                    None,
                )
                .map_err(vk_err(format!("creating sampler '{name}'")))?
        };
        gpu.set_name(raw, name);
        Ok(Sampler {
            gpu: gpu.clone(),
            raw,
        })
    }
}

impl Drop for Sampler {
    fn drop(&mut self) {
        unsafe { self.gpu.device.destroy_sampler(self.raw, None) };
    }
}
