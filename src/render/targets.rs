//! The frame's images and buffers, sized by the image: ray start position
//! and ray length images, the depth buffer shared by the rasterized
//! passes, the HDR compositing buffer, the 8-bit output image and, only
//! for scenes with meshes, the geometry colour and ray-parameter images.
//! What the host reads (sample counts, readback buffers) exists once per
//! frame in flight (`HostTargets`), so a frame's results stay readable
//! while the next frame runs; the images are shared, ordered by the
//! barriers the frame graph derives across submissions.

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
    /// Only for frames with meshes.
    pub geometry: Option<GeometryTargets>,
    /// One per frame in flight.
    pub host: Vec<HostTargets>,
}

/// The geometry pass's outputs: lit colour (alpha 1 where covered) and
/// the ray parameter of the nearest surface (3.4e38 where none).
pub struct GeometryTargets {
    pub color: Image,
    pub t: Image,
}

/// What one frame in flight hands back to the host.
pub struct HostTargets {
    /// Per pixel: the samples taken, then the eye distance at which the
    /// ray became opaque (occlusion culling).
    pub samples: Buffer,
    pub readback_hdr: Buffer,
    pub readback_ldr: Buffer,
    /// With meshes: the geometry ray parameters.
    pub readback_t: Option<Buffer>,
}

/// Depth conventions of every rasterized pass (reversed Z, `Camera::proj`:
/// 1 at the near plane, 0 at the far plane).
pub mod depth {
    use ash::vk;
    /// The nearest fragment wins.
    pub const NEAREST_WINS: vk::CompareOp = vk::CompareOp::GREATER;
    /// The farthest fragment wins.
    pub const FARTHEST_WINS: vk::CompareOp = vk::CompareOp::LESS;
    /// Clear value for `NEAREST_WINS` (nothing yet: as far as it gets).
    pub const FAR: f32 = 0.0;
    /// Clear value for `FARTHEST_WINS`.
    pub const NEAR: f32 = 1.0;
}

/// The clear value of the geometry ray-parameter image: no surface.
pub const NO_GEOMETRY_T: f32 = 3.4e38;

impl Targets {
    pub fn new(
        gpu: &Gpu,
        width: u32,
        height: u32,
        with_geometry: bool,
        slots: usize,
    ) -> GpuResult<Self> {
        let att_storage = vk::ImageUsageFlags::COLOR_ATTACHMENT | vk::ImageUsageFlags::STORAGE;
        let px = width as u64 * height as u64;
        // Checked before allocating: per pixel the images take 44 bytes
        // (+20 with meshes) and each frame slot's host buffers 28 (+4).
        let per_px = 44
            + 28 * slots.max(1) as u64
            + if with_geometry {
                20 + 4 * slots as u64
            } else {
                0
            };
        let need = px * per_px;
        let limit = crate::volume::memory_limit_bytes();
        if need > limit {
            return Err(crate::gpu::GpuError::Limit(format!(
                "an image of {width}x{height} needs {:.1} GiB of frame targets, more than the {:.1} GiB of memory available (RTVG_MAX_VOLUME_BYTES); render a smaller image",
                need as f64 / (1u64 << 30) as f64,
                limit as f64 / (1u64 << 30) as f64
            )));
        }
        let image =
            |name: &str, format, usage| Image::new_2d(gpu, name, width, height, format, usage);
        let rgba32 = vk::Format::R32G32B32A32_SFLOAT;
        let geometry = if with_geometry {
            Some(GeometryTargets {
                color: image("geometry_color", rgba32, att_storage)?,
                t: image(
                    "geometry_ray_parameter",
                    vk::Format::R32_SFLOAT,
                    att_storage | vk::ImageUsageFlags::TRANSFER_SRC,
                )?,
            })
        } else {
            None
        };
        let readback = |name: &str, bytes: u64, usage| {
            Buffer::new(gpu, name, bytes, usage, MemoryLocation::GpuToCpu)
        };
        let dst = vk::BufferUsageFlags::TRANSFER_DST;
        let host = (0..slots.max(1))
            .map(|k| {
                let n = |s: &str| {
                    if slots > 1 {
                        format!("{s} (frame {k})")
                    } else {
                        s.to_string()
                    }
                };
                Ok(HostTargets {
                    samples: readback(
                        &n("samples_taken"),
                        px * 8,
                        vk::BufferUsageFlags::STORAGE_BUFFER,
                    )?,
                    readback_hdr: readback(&n("readback_hdr"), px * 16, dst)?,
                    readback_ldr: readback(&n("readback_ldr"), px * 4, dst)?,
                    readback_t: if with_geometry {
                        Some(readback(
                            &n("readback_geometry_ray_parameter"),
                            px * 4,
                            dst,
                        )?)
                    } else {
                        None
                    },
                })
            })
            .collect::<GpuResult<Vec<_>>>()?;
        Ok(Targets {
            geometry,
            width,
            height,
            ray_start: image("ray_start_image", rgba32, att_storage)?,
            ray_length: image("ray_length_image", vk::Format::R32_SFLOAT, att_storage)?,
            depth: image(
                "raysetup_depth",
                vk::Format::D32_SFLOAT,
                vk::ImageUsageFlags::DEPTH_STENCIL_ATTACHMENT,
            )?,
            compositing: image(
                "compositing_buffer",
                rgba32,
                vk::ImageUsageFlags::STORAGE
                    | vk::ImageUsageFlags::TRANSFER_SRC
                    | vk::ImageUsageFlags::COLOR_ATTACHMENT,
            )?,
            output: image(
                "output_image",
                vk::Format::R8G8B8A8_UNORM,
                vk::ImageUsageFlags::STORAGE | vk::ImageUsageFlags::TRANSFER_SRC,
            )?,
            host,
        })
    }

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
        if let Some(g) = &self.geometry {
            v.push(img(&g.color));
            v.push(img(&g.t));
        }
        for h in &self.host {
            for b in [&h.samples, &h.readback_hdr, &h.readback_ldr]
                .into_iter()
                .chain(&h.readback_t)
            {
                v.push((b.name.clone(), b.size));
            }
        }
        v
    }
}
