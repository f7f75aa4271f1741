//! Ray casting (lecture: "GPU Ray-Casting", "Single-Pass Octree
//! Ray-Casting"): reads the ray start position and ray length images,
//! marches through the brick pool via the index texture with empty-space
//! skipping, and writes the HDR compositing buffer, the samples taken per
//! pixel and (out of core) the brick feedback. A fragment shader on a
//! full-screen triangle by default, or an 8x8 compute shader; both share
//! `glsl/include/raycast.glsl` (`glsl/raycast/`). Variants are
//! specialization constants; pipelines are created for the variants frames
//! use and kept by their key.

use super::tables::TfTables;
use super::FrameIo;
use crate::gpu::{
    overwrites, uses, Access, Bind, BindingKind as BK, Buffer, Gpu, GpuResult, Graph, GraphicsDesc,
    Pipeline, Spec, Stages,
};
use crate::model::{BlendMode, RaycastStage};
use crate::shaders;
use ash::vk;
use gpu_allocator::MemoryLocation;
use std::collections::HashMap;

/// What selects a ray-caster pipeline.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct RaycastKey {
    pub stage: RaycastStage,
    /// Out of core: write the brick feedback.
    pub feedback: bool,
    /// Shade with the precomputed gradient pool.
    pub grad_pool: bool,
    pub blend: BlendMode,
    pub shading: bool,
    pub preint: bool,
    pub jitter: bool,
}

pub struct Raycast {
    dtype_code: u32,
    pipelines: HashMap<RaycastKey, Pipeline>,
    /// Bound where a variant declares a binding it does not read.
    unused_binding: Buffer,
}

impl Raycast {
    pub fn new(gpu: &Gpu, dtype_code: u32) -> GpuResult<Self> {
        Ok(Raycast {
            dtype_code,
            pipelines: HashMap::new(),
            unused_binding: Buffer::new(
                gpu,
                "unused_binding",
                16,
                vk::BufferUsageFlags::STORAGE_BUFFER,
                MemoryLocation::GpuOnly,
            )?,
        })
    }

    /// Creates the pipeline for `key` unless it exists.
    pub fn ensure(&mut self, gpu: &Gpu, key: RaycastKey) -> GpuResult<()> {
        if self.pipelines.contains_key(&key) {
            return Ok(());
        }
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
        let mut kinds = vec![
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
                kinds.extend([BK::StorageImage, BK::StorageBuffer, BK::StorageBuffer]);
                Pipeline::compute(gpu, &name, shaders::RAYCAST_RAYCAST_COMP, &kinds, &spec)?
            }
            RaycastStage::Fragment => {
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
        self.pipelines.insert(key, p);
        Ok(())
    }

    /// Adds the pass: the feedback clear (out of core), then the ray caster.
    pub fn add<'a>(
        &'a self,
        graph: &mut Graph<'a>,
        io: &FrameIo<'a>,
        key: RaycastKey,
        tables: &'a TfTables,
    ) {
        let pipeline = self
            .pipelines
            .get(&key)
            .expect("ray-caster pipeline used before Raycast::ensure");
        let t = io.targets;
        let r = io.residency;
        let unused = &self.unused_binding;
        let pre = if key.preint {
            tables.preint().expect("pre-integration table")
        } else {
            unused
        };
        let tf = tables.tf().expect("TF table");
        let gradient_pool = r.gradient_pool.as_ref().unwrap_or(unused);
        let gradient_scale = r.gradient_scale.as_ref().unwrap_or(unused);
        let mut binds = vec![
            Bind::Buffer(io.uniforms),
            Bind::Buffer(&r.pool),
            Bind::Buffer(tf),
            Bind::Buffer(pre),
            Bind::Image(&t.ray_start),
            Bind::Image(&t.ray_length),
            Bind::Buffer(&r.index),
            Bind::Buffer(&r.index_values),
            Bind::Buffer(&r.skip_grid),
            Bind::Buffer(gradient_pool),
            Bind::Buffer(gradient_scale),
        ];
        if key.stage == RaycastStage::Compute {
            binds.push(Bind::Image(&t.compositing));
        }
        binds.push(Bind::Buffer(&t.samples));
        binds.push(Bind::Buffer(&r.feedback));
        pipeline.bind_resources(&binds);

        let gpu = io.gpu;
        let (w, h) = (t.width, t.height);
        let (stages, compositing) = match key.stage {
            RaycastStage::Compute => (Stages::Compute, Access::StorageWrite(Stages::Compute)),
            RaycastStage::Fragment => (Stages::Fragment, Access::ColorAttachment),
        };
        let mut cast_uses = vec![
            uses(&t.ray_start, Access::StorageRead(stages)),
            uses(&t.ray_length, Access::StorageRead(stages)),
            overwrites(&t.compositing, compositing),
            overwrites(&t.samples, Access::StorageWrite(stages)),
            uses(&r.pool, Access::StorageRead(stages)),
            uses(tf, Access::StorageRead(stages)),
            uses(&r.index, Access::StorageRead(stages)),
            uses(&r.index_values, Access::StorageRead(stages)),
            uses(&r.skip_grid, Access::StorageRead(stages)),
        ];
        if key.preint {
            cast_uses.push(uses(pre, Access::StorageRead(stages)));
        }
        if key.grad_pool {
            cast_uses.push(uses(gradient_pool, Access::StorageRead(stages)));
            cast_uses.push(uses(gradient_scale, Access::StorageRead(stages)));
        }
        let pass = graph.pass("ray cast");
        if key.feedback {
            // Clear the feedback (u32::MAX = brick not visited).
            let fb = &r.feedback;
            pass.step(&[overwrites(fb, Access::TransferDst)], move |cmd| {
                gpu.fill_buffer(cmd, fb, u32::MAX)
            });
            cast_uses.push(uses(fb, Access::StorageWrite(stages)));
        }
        pass.step(&cast_uses, move |cmd| match key.stage {
            RaycastStage::Compute => {
                pipeline.bind(cmd);
                gpu.dispatch_8x8(cmd, w, h);
            }
            RaycastStage::Fragment => {
                gpu.begin_rendering(cmd, w, h, &[(&t.compositing, None)], None);
                pipeline.bind(cmd);
                gpu.draw(cmd, 3, 1, 0);
                gpu.end_rendering(cmd);
            }
        });
    }
}
