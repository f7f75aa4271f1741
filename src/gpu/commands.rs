//! Command recording helpers: safe wrappers over the few Vulkan commands
//! the passes record, so that every `unsafe` call stays in `src/gpu/`.
//! Barriers are not here: the frame graph derives them.

use super::{Buffer, Gpu, Image};
use ash::vk;

impl Gpu {
    /// Begins dynamic rendering over the whole image (layouts as the frame graph's `Access::ColorAttachment` and
    /// `Access::DepthAttachment` leave them) with colour targets
    /// (each cleared to its value, or left undefined with `None` when every
    /// pixel is written) and an optional depth target cleared to `depth`, and
    /// sets the viewport and scissor to the image.
    pub fn begin_rendering(
        &self,
        cmd: vk::CommandBuffer,
        width: u32,
        height: u32,
        color: &[(&Image, Option<[f32; 4]>)],
        depth: Option<(&Image, f32)>,
    ) {
        let d = &self.device;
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
        unsafe {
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
    }

    pub fn end_rendering(&self, cmd: vk::CommandBuffer) {
        unsafe { self.device.cmd_end_rendering(cmd) };
    }

    /// Draws `vertices` vertices of `instances` instances (no vertex
    /// buffers: shaders read `gl_VertexIndex` / `gl_InstanceIndex`).
    pub fn draw(&self, cmd: vk::CommandBuffer, vertices: u32, instances: u32, first_instance: u32) {
        unsafe {
            self.device
                .cmd_draw(cmd, vertices, instances, 0, first_instance)
        };
    }

    /// Dispatches x * y * z workgroups.
    pub fn dispatch(&self, cmd: vk::CommandBuffer, x: u32, y: u32, z: u32) {
        unsafe { self.device.cmd_dispatch(cmd, x, y, z) };
    }

    /// Dispatches enough 8x8 workgroups to cover a `width` x `height` image.
    pub fn dispatch_8x8(&self, cmd: vk::CommandBuffer, width: u32, height: u32) {
        unsafe {
            self.device
                .cmd_dispatch(cmd, width.div_ceil(8), height.div_ceil(8), 1)
        };
    }

    /// Copies regions between buffers.
    pub fn copy_buffer(
        &self,
        cmd: vk::CommandBuffer,
        src: vk::Buffer,
        dst: vk::Buffer,
        regions: &[vk::BufferCopy],
    ) {
        unsafe { self.device.cmd_copy_buffer(cmd, src, dst, regions) };
    }

    /// Fills `size` bytes of a buffer from byte `offset` with a 32-bit word.
    pub fn fill_buffer_range(
        &self,
        cmd: vk::CommandBuffer,
        buf: &Buffer,
        offset: u64,
        size: u64,
        word: u32,
    ) {
        unsafe {
            self.device
                .cmd_fill_buffer(cmd, buf.raw, offset, size, word)
        };
    }

    /// The device's support of `format` (`vkGetPhysicalDeviceFormatProperties`).
    pub fn format_properties(&self, format: vk::Format) -> vk::FormatProperties {
        unsafe {
            self.instance
                .get_physical_device_format_properties(self.physical, format)
        }
    }

    /// Fills a whole buffer with a 32-bit word.
    pub fn fill_buffer(&self, cmd: vk::CommandBuffer, buf: &Buffer, word: u32) {
        unsafe {
            self.device
                .cmd_fill_buffer(cmd, buf.raw, 0, vk::WHOLE_SIZE, word)
        };
    }
}
