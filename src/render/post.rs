//! Blend + tone map (lecture: "Enhancements (1)", blending into the final
//! image; "HDR Volume Rendering"): with meshes the volume is blended over
//! the geometry colour, C = C_vol + (1 - a_vol) C_geom, and written back to
//! the compositing buffer; then background, exposure, the tone-map operator
//! and sRGB into the 8-bit output image (`glsl/post/`).

use super::FrameIo;
use crate::gpu::{
    overwrites, uses, Access, Bind, BindingKind as BK, Gpu, GpuResult, Graph, Pipeline, Stages,
};
use crate::shaders;

pub struct Post {
    tonemap: Pipeline,
    /// Blend over the geometry, then tone map (frames with meshes).
    blend_tonemap: Option<Pipeline>,
}

impl Post {
    pub fn new(gpu: &Gpu) -> GpuResult<Self> {
        Ok(Post {
            tonemap: Pipeline::compute(
                gpu,
                "tonemap",
                shaders::POST_TONEMAP_COMP,
                &[BK::UniformBuffer, BK::StorageImage, BK::StorageImage],
                &[],
            )?,
            blend_tonemap: None,
        })
    }

    pub fn ensure_geometry(&mut self, gpu: &Gpu) -> GpuResult<()> {
        if self.blend_tonemap.is_none() {
            self.blend_tonemap = Some(Pipeline::compute(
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
            )?);
        }
        Ok(())
    }

    /// The pass's name: "blend + tone map" with meshes, else "tone map".
    pub fn name(geometry: bool) -> &'static str {
        if geometry {
            "blend + tone map"
        } else {
            "tone map"
        }
    }

    pub fn add<'a>(&'a self, graph: &mut Graph<'a>, io: &FrameIo<'a>, geometry: bool) {
        let t = io.targets;
        let ubo = io.uniforms;
        let c = Stages::Compute;
        let mut step_uses = vec![overwrites(&t.output, Access::StorageWrite(c))];
        let pipeline = if geometry {
            let p = self
                .blend_tonemap
                .as_ref()
                .expect("blend before Post::ensure_geometry");
            let gt = t.geometry.as_ref().expect("geometry targets");
            p.bind_resources(&[
                Bind::Buffer(ubo),
                Bind::Image(&t.compositing),
                Bind::Image(&t.output),
                Bind::Image(&gt.color),
            ]);
            step_uses.push(uses(&t.compositing, Access::StorageWrite(c)));
            step_uses.push(uses(&gt.color, Access::StorageRead(c)));
            p
        } else {
            self.tonemap.bind_resources(&[
                Bind::Buffer(ubo),
                Bind::Image(&t.compositing),
                Bind::Image(&t.output),
            ]);
            step_uses.push(uses(&t.compositing, Access::StorageRead(c)));
            &self.tonemap
        };
        let gpu = io.gpu;
        let (w, h) = (t.width, t.height);
        graph
            .pass(Post::name(geometry))
            .step(&step_uses, move |cmd| {
                pipeline.bind(cmd);
                gpu.dispatch_8x8(cmd, w, h);
            });
    }
}
