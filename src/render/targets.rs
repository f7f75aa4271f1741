//! The frame's images and buffers, sized by the image: ray start position
//! and ray length images, the depth buffer shared by the rasterized
//! passes, the HDR compositing buffer, the 8-bit output image, the
//! per-pixel sample counts, the readback buffers and, only for scenes with
//! meshes, the geometry colour and ray-parameter images.

use crate::gpu::{Buffer, Gpu, GpuResult, Image};
use ash::vk;
use gpu_allocator::MemoryLocation;

pub struct Targets {
    pub width: u32,
    pub height: u32,
    pub ray_start: Image,
    pub ray_length: Image,
    pub depth: Image,
    pub compositing: Image,
    pub output: Image,
    pub samples: Buffer,
    pub readback_hdr: Buffer,
    pub readback_ldr: Buffer,
    /// Only for frames with meshes.
    pub geometry: Option<GeometryTargets>,
}

/// The geometry pass's outputs: lit colour (alpha 1 where covered) and
/// the ray parameter of the nearest surface (3.4e38 where none).
pub struct GeometryTargets {
    pub color: Image,
    pub t: Image,
    pub readback_t: Buffer,
}

/// The clear value of the geometry ray-parameter image: no surface.
pub const NO_GEOMETRY_T: f32 = 3.4e38;

impl Targets {
    pub fn new(gpu: &Gpu, width: u32, height: u32, with_geometry: bool) -> GpuResult<Self> {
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

impl Targets {
    /// Device bytes of each target, by name.
    pub fn memory(&self) -> Vec<(String, u64)> {
        let mut v = Vec::new();
        let img = |i: &Image| {
            let bpp = match i.format {
                vk::Format::R32G32B32A32_SFLOAT => 16,
                _ => 4,
            };
            (i.name.clone(), i.width as u64 * i.height as u64 * bpp)
        };
        for i in [
            &self.ray_start,
            &self.ray_length,
            &self.depth,
            &self.compositing,
            &self.output,
        ] {
            v.push(img(i));
        }
        for b in [&self.samples, &self.readback_hdr, &self.readback_ldr] {
            v.push((b.name.clone(), b.size));
        }
        if let Some(g) = &self.geometry {
            v.push(img(&g.color));
            v.push(img(&g.t));
            v.push((g.readback_t.name.clone(), g.readback_t.size));
        }
        v
    }
}
