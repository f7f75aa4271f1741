//! Blend + tone map (lecture: "Enhancements (1)", blending into the final
//! image; "HDR Volume Rendering"): with meshes the volume is blended over
//! the geometry colour, C = C_vol + (1 - a_vol) C_geom, and written back to
//! the compositing buffer; then background, exposure, the tone-map operator
//! and sRGB into the 8-bit output image (`glsl/post/`).

use super::feature::{Board, Feature, Prepare};
use super::FrameIo;
use crate::gpu::{
    binding, optional, Access, BindingDecl, BindingKind as BK, Decl, Gpu, GpuResult, Graph,
    PassPipeline, SetLayout, Stages,
};
use crate::shaders;
use std::sync::Arc;

/// Set 2 of the tone-map pipelines (`glsl/post/tonemap.comp`).
pub const POST_BINDINGS: &[BindingDecl] = &[
    binding("compositing_buffer", 0, BK::StorageImage),
    binding("output_image", 1, BK::StorageImage),
    // Only with meshes.
    optional("geometry_color_image", 2, BK::StorageImage),
];

pub struct Post {
    frame_layout: Arc<SetLayout>,
    tonemap: PassPipeline,
    /// Blend over the geometry, then tone map (frames with meshes).
    blend_tonemap: Option<PassPipeline>,
}

impl Post {
    pub fn new(gpu: &Gpu, frame: &Arc<SetLayout>) -> GpuResult<Self> {
        Ok(Post {
            tonemap: PassPipeline::compute(
                gpu,
                "tonemap",
                shaders::POST_TONEMAP_COMP,
                &[frame],
                POST_BINDINGS,
                &[],
            )?,
            blend_tonemap: None,
            frame_layout: frame.clone(),
        })
    }

    pub fn ensure_geometry(&mut self, gpu: &Gpu) -> GpuResult<()> {
        if self.blend_tonemap.is_none() {
            self.blend_tonemap = Some(PassPipeline::compute(
                gpu,
                "blend + tonemap",
                shaders::POST_TONEMAP_COMP_GEOMETRY,
                &[&self.frame_layout],
                POST_BINDINGS,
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

    pub fn add<'a>(
        &'a self,
        graph: &mut Graph<'a>,
        io: &FrameIo<'a>,
        geometry: bool,
    ) -> GpuResult<()> {
        let t = io.targets;
        let c = Stages::Compute;
        let (read, write) = (Access::StorageRead(c), Access::StorageWrite(c));
        let mut d = Decl::new();
        d.image_overwritten("output_image", &t.output, write);
        let pipeline = if geometry {
            let p = self
                .blend_tonemap
                .as_ref()
                .expect("blend before Post::ensure_geometry");
            let gt = t.geometry.as_ref().expect("geometry targets");
            // The volume is blended over the meshes in place.
            d.image("compositing_buffer", &t.compositing, write).image(
                "geometry_color_image",
                &gt.color,
                read,
            );
            p
        } else {
            d.image("compositing_buffer", &t.compositing, read);
            &self.tonemap
        };
        let set = pipeline.set.get(&d.binds)?;
        let pipeline = &pipeline.pipeline;
        let frame_set = io.frame_set;
        let gpu = io.gpu;
        let (w, h) = (t.width, t.height);
        graph.pass(Post::name(geometry)).step(&d.uses, move |cmd| {
            pipeline.bind(cmd, &[frame_set, &set]);
            gpu.dispatch_8x8(cmd, w, h);
        });
        Ok(())
    }
}

impl Feature for Post {
    fn prepare(&mut self, cx: &Prepare, _board: &Board) -> GpuResult<()> {
        if cx.plan.has_meshes() {
            self.ensure_geometry(cx.gpu)?;
        }
        Ok(())
    }
    fn record<'a>(
        &'a self,
        graph: &mut Graph<'a>,
        io: &FrameIo<'a>,
        _board: &Board<'a>,
    ) -> GpuResult<()> {
        self.add(graph, io, io.readback.geometry)
    }
}
