//! Occlusion-query visibility culling out of core (lecture: "Occlusion
//! Culling" for octree ray casting): the depth at which each ray became
//! opaque (written by the ray caster, and the meshes' depth) goes into a
//! depth buffer, and the box of every active non-constant brick is drawn
//! against it inside one occlusion query each (`glsl/occlusion/`). Bricks
//! whose box passes no sample are hidden: residency does not request them
//! and evicts them first. Runs only out of core with culling on.

use super::feature::{Board, Feature, Prepare};
use super::targets::depth;
use super::FrameIo;
use crate::gpu::{
    binding, optional, overwrites, Access, BindingDecl, BindingKind as BK, Buffer, Decl, Gpu,
    GpuResult, Graph, GraphicsDesc, OcclusionQueries, PassPipeline, SetLayout, Stages,
};
use crate::residency::Residency;
use crate::shaders;
use crate::volume::Volume;
use ash::vk;
use glam::DVec3;
use gpu_allocator::MemoryLocation;
use std::sync::Arc;

/// Candidate bricks per frame for occlusion culling (more: culling is
/// skipped that frame and every brick counts as visible).
pub const MAX_OCCLUSION_QUERIES: u32 = 8192;

/// Set 2 of the opaque-depth pipeline (`glsl/occlusion/depth.frag`).
pub const OPAQUE_DEPTH_BINDINGS: &[BindingDecl] = &[
    binding("Samples", 0, BK::StorageBuffer),
    // Only with meshes.
    optional("geometry_t_image", 1, BK::StorageImage),
];

/// Set 2 of the brick-box pipeline (`glsl/occlusion/boxes.vert`).
pub const BRICK_BOX_BINDINGS: &[BindingDecl] = &[binding("Boxes", 0, BK::StorageBuffer)];

pub struct Occlusion {
    frame_layout: Arc<SetLayout>,
    opaque_depth: PassPipeline,
    /// The opaque depth including the meshes (frames with geometry).
    opaque_depth_geometry: Option<PassPipeline>,
    brick_boxes: PassPipeline,
    /// One per frame in flight.
    slots: Vec<OcclusionSlot>,
}

/// One frame's queries: written by the host before the frame, read after.
struct OcclusionSlot {
    queries: OcclusionQueries,
    candidate_boxes: Buffer,
    /// The frame's candidates: finest-level brick index and its box.
    candidates: Vec<(usize, [f32; 8])>,
}

fn depth_desc(depth_write: bool, depth_compare: vk::CompareOp) -> GraphicsDesc {
    GraphicsDesc {
        cull: vk::CullModeFlags::NONE,
        depth_test: true,
        depth_write,
        depth_compare,
        color_formats: vec![],
        color_write: false,
        depth_format: Some(vk::Format::D32_SFLOAT),
    }
}

impl Occlusion {
    pub fn new(gpu: &Gpu, frame: &Arc<SetLayout>, slots: usize) -> GpuResult<Self> {
        let slots = (0..slots.max(1))
            .map(|_| {
                Ok(OcclusionSlot {
                    queries: OcclusionQueries::new(gpu, MAX_OCCLUSION_QUERIES)?,
                    candidate_boxes: Buffer::new(
                        gpu,
                        "occlusion_candidate_boxes",
                        MAX_OCCLUSION_QUERIES as u64 * 32,
                        vk::BufferUsageFlags::STORAGE_BUFFER,
                        MemoryLocation::CpuToGpu,
                    )?,
                    candidates: Vec::new(),
                })
            })
            .collect::<GpuResult<Vec<_>>>()?;
        Ok(Occlusion {
            opaque_depth: PassPipeline::graphics(
                gpu,
                "occlusion_opaque_depth",
                shaders::RAYCAST_FULLSCREEN_VERT,
                shaders::OCCLUSION_DEPTH_FRAG,
                &[frame],
                OPAQUE_DEPTH_BINDINGS,
                &[],
                &depth_desc(true, vk::CompareOp::ALWAYS),
            )?,
            opaque_depth_geometry: None,
            brick_boxes: PassPipeline::graphics(
                gpu,
                "occlusion_brick_boxes",
                shaders::OCCLUSION_BOXES_VERT,
                shaders::OCCLUSION_BOXES_FRAG,
                &[frame],
                BRICK_BOX_BINDINGS,
                &[],
                &depth_desc(false, depth::NEAREST_WINS),
            )?,
            slots,
            frame_layout: frame.clone(),
        })
    }

    pub fn ensure_geometry(&mut self, gpu: &Gpu) -> GpuResult<()> {
        if self.opaque_depth_geometry.is_none() {
            self.opaque_depth_geometry = Some(PassPipeline::graphics(
                gpu,
                "occlusion_opaque_depth (with geometry)",
                shaders::RAYCAST_FULLSCREEN_VERT,
                shaders::OCCLUSION_DEPTH_FRAG_GEOMETRY,
                &[&self.frame_layout],
                OPAQUE_DEPTH_BINDINGS,
                &[],
                &depth_desc(true, vk::CompareOp::ALWAYS),
            )?);
        }
        Ok(())
    }

    /// The candidates of this frame: every active non-constant finest
    /// brick, up to the query pool's size; `None` when there are none or
    /// too many (no culling this frame).
    pub fn candidates(residency: &Residency) -> Option<Vec<usize>> {
        let c: Vec<usize> = (0..residency.entries.len())
            .filter(|&i| {
                let e = residency.entries[i];
                e != crate::residency::ENTRY_EMPTY && e & crate::residency::ENTRY_CONST == 0
            })
            .collect();
        (!c.is_empty() && c.len() <= MAX_OCCLUSION_QUERIES as usize).then_some(c)
    }

    /// Frames in flight this pass has room for.
    pub fn frames_in_flight(&self) -> usize {
        self.slots.len()
    }

    /// Writes the candidates' boxes for the queries of frame slot `slot`.
    pub fn prepare(
        &mut self,
        slot: usize,
        residency: &Residency,
        volume: &Volume,
        candidates: &[usize],
    ) -> GpuResult<()> {
        let o = &mut self.slots[slot];
        o.candidates = candidates
            .iter()
            .map(|&i| (i, residency.brick_box(volume, i)))
            .collect();
        let bytes: Vec<u8> = o
            .candidates
            .iter()
            .flat_map(|(_, b)| b.iter())
            .flat_map(|x| x.to_le_bytes())
            .collect();
        o.candidate_boxes.write(0, &bytes)
    }

    pub fn add<'a>(
        &'a self,
        graph: &mut Graph<'a>,
        io: &FrameIo<'a>,
        geometry: bool,
    ) -> GpuResult<()> {
        let t = io.targets;
        let o = &self.slots[io.slot];
        let fragment = Access::StorageRead(Stages::Fragment);
        // The opaque depth's set, then the brick boxes'.
        let mut d = Decl::new();
        d.uses(overwrites(&t.depth, Access::DepthAttachment))
            .buffer("Samples", &io.host.samples, fragment);
        let depth = match (&self.opaque_depth_geometry, geometry) {
            (Some(dg), true) => {
                let gt = &t.geometry.as_ref().expect("geometry targets").t;
                d.image("geometry_t_image", gt, fragment);
                dg
            }
            (None, true) => panic!("occlusion with geometry before ensure_geometry"),
            _ => &self.opaque_depth,
        };
        let depth_set = depth.set.get(&d.binds)?;
        let mut b = Decl::new();
        b.buffer(
            "Boxes",
            &o.candidate_boxes,
            Access::StorageRead(Stages::Vertex),
        );
        let boxes_set = self.brick_boxes.set.get(&b.binds)?;
        let mut step_uses = d.uses;
        step_uses.extend(b.uses);
        let frame_set = io.frame_set;
        let gpu = io.gpu;
        let (w, h) = (t.width, t.height);
        let n = o.candidates.len() as u32;
        graph.pass("occlusion").step(&step_uses, move |cmd| {
            o.queries.reset(cmd);
            gpu.begin_rendering(cmd, w, h, &[], Some((&t.depth, depth::FAR)));
            depth.pipeline.bind(cmd, &[frame_set, &depth_set]);
            gpu.draw(cmd, 3, 1, 0);
            self.brick_boxes
                .pipeline
                .bind(cmd, &[frame_set, &boxes_set]);
            for k in 0..n {
                o.queries.begin(cmd, k);
                gpu.draw(cmd, 36, 1, k);
                o.queries.end(cmd, k);
            }
            gpu.end_rendering(cmd);
        });
        Ok(())
    }

    /// After the frame: which finest bricks are visible (every brick not a
    /// candidate counts as visible).
    pub fn visibility(&self, slot: usize, bricks: usize, eye: DVec3) -> GpuResult<Vec<bool>> {
        let o = &self.slots[slot];
        let passed = o.queries.read(o.candidates.len() as u32)?;
        let mut vis = vec![true; bricks];
        for (k, (i, bx)) in o.candidates.iter().enumerate() {
            let inside =
                (0..3).all(|a| eye[a] >= bx[a] as f64 - 1e-6 && eye[a] <= bx[4 + a] as f64 + 1e-6);
            // A box holding the eye is visible whatever its faces show.
            vis[*i] = passed[k] > 0 || inside;
        }
        Ok(vis)
    }

    pub fn memory(&self) -> Vec<(String, u64)> {
        self.slots
            .iter()
            .map(|o| (o.candidate_boxes.name.clone(), o.candidate_boxes.size))
            .collect()
    }
}

impl Feature for Occlusion {
    fn prepare(&mut self, cx: &Prepare, _board: &Board) -> GpuResult<()> {
        if cx.plan.has_meshes() {
            self.ensure_geometry(cx.gpu)?;
        }
        let c = cx.candidates.expect("culling planned without candidates");
        self.prepare(cx.slot, cx.residency, cx.frame.volume, c)
    }
    fn record<'a>(
        &'a self,
        graph: &mut Graph<'a>,
        io: &FrameIo<'a>,
        _board: &Board<'a>,
    ) -> GpuResult<()> {
        self.add(graph, io, io.readback.geometry)
    }
    fn memory(&self) -> Vec<(String, u64)> {
        Occlusion::memory(self)
    }
}
