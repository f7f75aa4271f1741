//! The deep shadow map's raster passes: the light's ray setup from the
//! active bricks' faces (`glsl/light/dsm_setup.*`).

use super::{header_words, DeepShadowMap, Face, DSM_SETUP_BINDINGS};
use crate::gpu::{
    overwrites, Access, Buffer, Decl, GpuResult, Graph, PassPipeline, Stages, Submission,
    Timestamps,
};
use crate::render::FrameIo;
use crate::shaders;
use ash::vk;
use gpu_allocator::MemoryLocation;

/// A draw without attachments (the ray setup's and the layer count's:
/// they write storage buffers or count samples).
pub(super) fn no_attachments() -> crate::gpu::GraphicsDesc {
    crate::gpu::GraphicsDesc {
        cull: vk::CullModeFlags::NONE,
        depth_test: false,
        depth_write: false,
        depth_compare: vk::CompareOp::ALWAYS,
        color_formats: Vec::new(),
        color_write: false,
        depth_format: None,
    }
}

impl DeepShadowMap {
    /// The light's ray setup (lecture: "GPU DSM Construction"): the
    /// active bricks' boxes rasterized into every face, each covered
    /// texel keeping the depth where its ray first enters a box and last
    /// leaves one (`glsl/light/dsm_setup.*`), into `self.setup` for the
    /// build. False (the build falls back to the volume box and the clip
    /// region) on devices without fragment-stage atomics or where the
    /// faces' entries and exits need more than one storage buffer binds.
    pub(super) fn ray_setup(
        &mut self,
        io: &FrameIo,
        faces: &[Face],
        tile: u32,
        proxy: (&Buffer, u32),
    ) -> GpuResult<bool> {
        let gpu = io.gpu;
        let (boxes, count) = proxy;
        let Some(r) = faces.first().map(|f| f.resolution) else {
            return Ok(false);
        };
        let texels = r as u64 * r as u64;
        let bytes = faces.len() as u64 * texels * 12;
        if !gpu.fragment_stores
            || !self.build.ray_setup
            || count == 0
            || bytes > gpu.limits().max_storage_buffer_range as u64
        {
            return Ok(false);
        }
        if self.setup_pipeline.is_none() {
            self.setup_pipeline = Some(PassPipeline::graphics(
                gpu,
                "deep shadow map ray setup",
                shaders::LIGHT_DSM_SETUP_VERT,
                shaders::LIGHT_DSM_SETUP_FRAG,
                &[],
                DSM_SETUP_BINDINGS,
                &[],
                &no_attachments(),
            )?);
        }
        let Some(p) = self.setup_pipeline.as_ref() else {
            unreachable!("just made")
        };
        self.setup = Buffer::new(
            gpu,
            "dsm_ray_setup",
            bytes,
            vk::BufferUsageFlags::STORAGE_BUFFER | vk::BufferUsageFlags::TRANSFER_DST,
            MemoryLocation::GpuOnly,
        )?;
        let words = header_words(faces, tile, 0.0, &[]);
        let hb: Vec<u8> = words.iter().flat_map(|x| x.to_le_bytes()).collect();
        self.index = Buffer::upload(gpu, "dsm_index", &hb, vk::BufferUsageFlags::STORAGE_BUFFER)?;
        let mut d = Decl::new();
        d.buffer(
            "DsmSetup",
            &self.setup,
            Access::StorageWrite(Stages::Fragment),
        )
        .buffer(
            "DsmIndex",
            &self.index,
            Access::StorageRead(Stages::Graphics),
        )
        .buffer("Boxes", boxes, Access::StorageRead(Stages::Vertex));
        let set = p.set.get(&d.binds)?;
        let setup = &self.setup;
        let pipeline = &p.pipeline;
        let n = faces.len() as u32;
        let mut graph = Graph::new();
        graph
            .pass("deep shadow map ray setup")
            .step(&[overwrites(setup, Access::TransferDst)], move |cmd| {
                // Entries and first exits start at the largest bits
                // (atomicMin), last exits at 0 (atomicMax).
                for f in 0..n as u64 {
                    let at = f * texels * 12;
                    gpu.fill_buffer_range(cmd, setup, at, texels * 8, u32::MAX);
                    gpu.fill_buffer_range(cmd, setup, at + texels * 8, texels * 4, 0);
                }
            })
            .step(&d.uses, move |cmd| {
                gpu.begin_rendering(cmd, r, r, &[], None);
                pipeline.bind(cmd, &[&*set]);
                for f in 0..n {
                    pipeline.push(cmd, [f, 0, 0, 0]);
                    gpu.draw(cmd, 36, count, 0);
                }
                gpu.end_rendering(cmd);
            });
        let mut ts = Timestamps::new(gpu, 1)?;
        graph.run(gpu, &mut ts, Submission::Once, "deep shadow map ray setup")?;
        Ok(true)
    }
}
