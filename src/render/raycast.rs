//! Ray casting (lecture: "GPU Ray-Casting", "Single-Pass Octree
//! Ray-Casting"): reads the ray start position and ray length images,
//! marches through the brick pool via the index texture with empty-space
//! skipping, and writes the HDR compositing buffer, the samples taken per
//! pixel and (out of core) the brick feedback. A fragment shader on a
//! full-screen triangle by default, or an 8x8 compute shader; both share
//! `glsl/include/raycast.glsl` (`glsl/raycast/`). Variants are
//! specialization constants; pipelines are created for the variants frames
//! use and kept by their key.

use super::feature::{Board, Feature, Prepare};
use super::tables::TfTables;
use super::FrameIo;
use crate::gpu::spec_ids as ids;
use crate::gpu::{
    binding, optional, overwrites, uses, Access, BindingDecl, BindingKind as BK, Decl, Gpu,
    GpuResult, Graph, GraphicsDesc, PassPipeline, SetLayout, Spec, Stages,
};
use crate::model::plan::{FramePlan, GradientSource, Meshes, ShadowMethod, StylePath};
use crate::model::{BlendMode, RaycastStage, RenderSettings};
use crate::shaders;
use ash::vk;
use std::collections::HashMap;
use std::sync::Arc;

/// What selects a ray-caster pipeline.
/// How the ray caster lights the volume (`SCATTER` in
/// glsl/include/scatter.glsl), from the scene's scattering table.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ScatterPath {
    /// No volume illumination (Blinn-Phong or none).
    Off,
    /// Single scattering, every light unattenuated.
    Unshadowed,
    /// Through the shadow volume.
    ShadowVolume,
    /// Half-angle slicing: its own passes, the ray caster does not light.
    HalfAngle,
    /// Through deep shadow maps.
    DeepShadowMap,
}

impl ScatterPath {
    /// The path of a plan's shadow method (`FramePlan::shadows`).
    pub fn of(shadows: Option<ShadowMethod>) -> Self {
        match shadows {
            None => ScatterPath::Off,
            Some(ShadowMethod::None) => ScatterPath::Unshadowed,
            Some(ShadowMethod::ShadowVolume) => ScatterPath::ShadowVolume,
            Some(ShadowMethod::HalfAngle) => ScatterPath::HalfAngle,
            Some(ShadowMethod::DeepShadowMap) => ScatterPath::DeepShadowMap,
        }
    }

    /// The `SCATTER` specialization constant's value (src/gpu/spec_ids.rs).
    pub fn code(self) -> u32 {
        match self {
            ScatterPath::Off => ids::SCATTER_OFF,
            ScatterPath::Unshadowed => ids::SCATTER_UNSHADOWED,
            ScatterPath::ShadowVolume => ids::SCATTER_SHADOW_VOLUME,
            ScatterPath::HalfAngle => ids::SCATTER_HALF_ANGLE,
            ScatterPath::DeepShadowMap => ids::SCATTER_DEEP,
        }
    }

    /// Whether the light is attenuated by the volume (and so by meshes).
    pub fn shadowed(self) -> bool {
        matches!(
            self,
            ScatterPath::ShadowVolume | ScatterPath::HalfAngle | ScatterPath::DeepShadowMap
        )
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct RaycastKey {
    pub stage: RaycastStage,
    /// Out of core: write the brick feedback.
    pub feedback: bool,
    /// Shade with the precomputed gradient pool.
    pub grad_pool: bool,
    /// Buffers the brick pool spans (1..=4).
    pub pools: u8,
    /// Corner-packed slots (`Residency::packed`).
    pub packed: bool,
    pub blend: BlendMode,
    pub shading: bool,
    /// A style TF colours DVR samples and hybrid surfaces.
    pub style: bool,
    pub preint: bool,
    /// Volume illumination of DVR samples: off, unattenuated light,
    /// through the shadow volume (`glsl/include/scatter.glsl`) or through
    /// deep shadow maps (`glsl/include/dsm.glsl`).
    pub scatter: ScatterPath,
    /// Through the shadow volume: it holds the meshes' visibility
    /// (specialization constant `MESH`).
    pub mesh_shadows: bool,
    pub jitter: bool,
    /// The deferred isosurface pipeline's intersection pass
    /// (`glsl/deferred/intersect.comp`, compute): writes the hit image.
    pub deferred: bool,
    /// With `deferred`: the intersection pass as the probe of a one-pass
    /// `iso` or `hybrid` frame (its blend and shading; the shading's
    /// gradient to the normal image).
    pub probe: bool,
}

impl RaycastKey {
    /// The key of a frame with plan `plan` (settings `s`) on `gpu`: the
    /// fragment stage where the device stores from fragment shaders.
    pub fn of(plan: &FramePlan, s: &RenderSettings, gpu: &Gpu) -> RaycastKey {
        let stage = if s.raycast_stage == RaycastStage::Fragment && !gpu.fragment_stores {
            RaycastStage::Compute
        } else {
            s.raycast_stage
        };
        let scatter = ScatterPath::of(plan.shadows());
        RaycastKey {
            stage,
            feedback: plan.out_of_core(),
            grad_pool: plan.gradients == GradientSource::Pool,
            pools: plan.pool.buffers,
            packed: plan.pool.packed,
            blend: plan.blend(),
            shading: plan.ray_shading,
            style: plan.style == StylePath::VolumeTf,
            preint: plan.preintegrated(),
            scatter,
            mesh_shadows: scatter == ScatterPath::ShadowVolume && plan.meshes == Meshes::Occluding,
            jitter: plan.jitter,
            deferred: plan.intersection(),
            probe: plan.probe,
        }
    }
}

/// Set 2 of the ray caster (`glsl/include/tf.glsl`, `glsl/include/raycast.glsl`,
/// `glsl/raycast/`); the volume is set 1 (`residency::VOLUME_BINDINGS`).
pub const RAYCAST_BINDINGS: &[BindingDecl] = &[
    binding("TfTable", 0, BK::StorageBuffer),
    // Only with pre-integration.
    optional("PreTable", 1, BK::StorageBuffer),
    binding("ray_start_image", 2, BK::StorageImage),
    binding("ray_length_image", 3, BK::StorageImage),
    binding("Samples", 4, BK::StorageBuffer),
    // Only for the compute stage (the fragment stage writes it as its
    // colour attachment).
    optional("compositing_buffer", 5, BK::StorageImage),
    // Only for the deferred intersection pass.
    optional("hit_image", 6, BK::StorageImage),
    optional("probe_image", 7, BK::StorageImage),
    // Style TFs (glsl/include/style.glsl); the TF table fills them
    // otherwise (read only with the STYLE constant).
    binding("StyleIndex", 8, BK::StorageBuffer),
    binding("StyleMaps", 9, BK::StorageBuffer),
    // The shadow volume (glsl/include/scatter.glsl, src/render/light.rs);
    // the TF table fills them otherwise (read only with SCATTER = 2).
    binding("ShadowIndex", 10, BK::StorageBuffer),
    binding("ShadowPool", 11, BK::StorageBuffer),
];

/// The ray caster's SPIR-V variants by split pool (`POOL_SPLIT`: more
/// than one pool buffer), then `grad_pool + 2 * preint` (`glsl/raycast/*`:
/// `// variants:`).
type Variants = [[&'static &'static [u8]; 4]; 2];

static RAYCAST_COMP: Variants = [
    [
        &shaders::RAYCAST_RAYCAST_COMP,
        &shaders::RAYCAST_RAYCAST_COMP_GRAD_POOL,
        &shaders::RAYCAST_RAYCAST_COMP_PREINT,
        &shaders::RAYCAST_RAYCAST_COMP_GRAD_POOL_PREINT,
    ],
    [
        &shaders::RAYCAST_RAYCAST_COMP_POOL_SPLIT,
        &shaders::RAYCAST_RAYCAST_COMP_GRAD_POOL_POOL_SPLIT,
        &shaders::RAYCAST_RAYCAST_COMP_PREINT_POOL_SPLIT,
        &shaders::RAYCAST_RAYCAST_COMP_GRAD_POOL_PREINT_POOL_SPLIT,
    ],
];

static RAYCAST_FRAG: Variants = [
    [
        &shaders::RAYCAST_RAYCAST_FRAG,
        &shaders::RAYCAST_RAYCAST_FRAG_GRAD_POOL,
        &shaders::RAYCAST_RAYCAST_FRAG_PREINT,
        &shaders::RAYCAST_RAYCAST_FRAG_GRAD_POOL_PREINT,
    ],
    [
        &shaders::RAYCAST_RAYCAST_FRAG_POOL_SPLIT,
        &shaders::RAYCAST_RAYCAST_FRAG_GRAD_POOL_POOL_SPLIT,
        &shaders::RAYCAST_RAYCAST_FRAG_PREINT_POOL_SPLIT,
        &shaders::RAYCAST_RAYCAST_FRAG_GRAD_POOL_PREINT_POOL_SPLIT,
    ],
];

/// The variant `key` needs from `table`.
fn variant(table: &Variants, key: RaycastKey) -> &'static [u8] {
    table[(key.pools > 1) as usize][key.grad_pool as usize + 2 * key.preint as usize]
}

pub struct Raycast {
    dtype_code: u32,
    /// This frame's key (set by `prepare`).
    key: Option<RaycastKey>,
    pipelines: HashMap<RaycastKey, PassPipeline>,
    frame_layout: Arc<SetLayout>,
    /// Set 1's layout (`Residency::volume_layout`).
    volume_layout: Arc<SetLayout>,
}

impl Raycast {
    pub fn new(
        dtype_code: u32,
        frame: &Arc<SetLayout>,
        volume: &Arc<SetLayout>,
    ) -> GpuResult<Self> {
        Ok(Raycast {
            dtype_code,
            key: None,
            pipelines: HashMap::new(),
            frame_layout: frame.clone(),
            volume_layout: volume.clone(),
        })
    }

    /// Creates the pipeline for `key` unless it exists.
    pub fn ensure(&mut self, gpu: &Gpu, key: RaycastKey) -> GpuResult<()> {
        if self.pipelines.contains_key(&key) {
            return Ok(());
        }
        let spec: Vec<Spec> = vec![
            (ids::DTYPE, self.dtype_code),
            (
                ids::BLEND,
                match key.blend {
                    BlendMode::Dvr => ids::BLEND_DVR,
                    BlendMode::Mip => ids::BLEND_MIP,
                    BlendMode::Iso => ids::BLEND_ISO,
                    BlendMode::Hybrid => ids::BLEND_HYBRID,
                },
            ),
            (ids::SHADING, key.shading as u32),
            (ids::JITTER, key.jitter as u32),
            (ids::FEEDBACK, key.feedback as u32),
            (ids::PACKED, key.packed as u32),
            (ids::PROBE, key.probe as u32),
            (ids::STYLE, key.style as u32),
            (ids::SCATTER, key.scatter.code()),
            (ids::MESH, key.mesh_shadows as u32),
        ];
        let name = format!(
            "raycast ({:?}, {:?}{}{}{}{}{}{}{}{})",
            key.stage,
            key.blend,
            if key.grad_pool { ", gradient pool" } else { "" },
            if key.packed { ", corner-packed" } else { "" },
            if key.pools > 1 {
                format!(", {} pool buffers", key.pools)
            } else {
                String::new()
            },
            if key.shading { ", shaded" } else { "" },
            if key.style { ", styled" } else { "" },
            match key.scatter {
                ScatterPath::Unshadowed => ", scattering",
                ScatterPath::ShadowVolume if key.mesh_shadows => {
                    ", scattering with the shadow volume and mesh shadows"
                }
                ScatterPath::ShadowVolume => ", scattering with the shadow volume",
                ScatterPath::DeepShadowMap => ", scattering with deep shadow maps",
                ScatterPath::Off | ScatterPath::HalfAngle => "",
            },
            if key.preint { ", pre-integrated" } else { "" },
            if key.jitter { ", jittered" } else { "" }
        );
        let shared = [&self.frame_layout, &self.volume_layout];
        use shaders::*;
        let p = match key.stage {
            _ if key.deferred => {
                let cs = super::deferred::INTERSECT_COMP[key.grad_pool as usize]
                    [(key.pools > 1) as usize];
                let name = format!("deferred intersection{}", &name["raycast".len()..]);
                PassPipeline::compute(gpu, &name, cs, &shared, RAYCAST_BINDINGS, &spec)?
            }
            RaycastStage::Compute => {
                let cs = variant(&RAYCAST_COMP, key);
                PassPipeline::compute(gpu, &name, cs, &shared, RAYCAST_BINDINGS, &spec)?
            }
            RaycastStage::Fragment => {
                let fs = variant(&RAYCAST_FRAG, key);
                PassPipeline::graphics(
                    gpu,
                    &name,
                    RAYCAST_FULLSCREEN_VERT,
                    fs,
                    &shared,
                    RAYCAST_BINDINGS,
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
        hit: Option<(&'a crate::gpu::Image, &'a crate::gpu::Image)>,
        shadow: Option<(&'a crate::gpu::Buffer, &'a crate::gpu::Buffer)>,
    ) -> GpuResult<()> {
        let pipeline = self
            .pipelines
            .get(&key)
            .expect("ray-caster pipeline used before Raycast::ensure");
        let t = io.targets;
        let r = io.residency;
        let tf = tables.tf().expect("TF table");
        let pre = key
            .preint
            .then(|| tables.preint().expect("pre-integration table"));
        let (stages, compositing) = match key.stage {
            _ if key.deferred => (Stages::Compute, Access::StorageWrite(Stages::Compute)),
            RaycastStage::Compute => (Stages::Compute, Access::StorageWrite(Stages::Compute)),
            RaycastStage::Fragment => (Stages::Fragment, Access::ColorAttachment),
        };
        let (read, write) = (Access::StorageRead(stages), Access::StorageWrite(stages));
        let mut d = Decl::new();
        d.buffer("TfTable", tf, read)
            .image("ray_start_image", &t.ray_start, read)
            .image("ray_length_image", &t.ray_length, read)
            .buffer_overwritten("Samples", &io.host.samples, write);
        if let Some(pre) = pre {
            d.buffer("PreTable", pre, read);
        }
        if key.stage == RaycastStage::Compute || key.deferred {
            d.image_overwritten("compositing_buffer", &t.compositing, compositing);
        } else {
            // The fragment stage writes it as its colour attachment.
            d.uses(overwrites(&t.compositing, compositing));
        }
        if let Some((hit, probe)) = hit {
            d.image_overwritten("hit_image", hit, write)
                // Declared in every intersection pass: the binding is
                // there (written only by the probe), so the graph orders
                // it anyway.
                .image_overwritten("probe_image", probe, write);
        }
        match (key.style, tables.styles()) {
            (true, Some((index, maps))) => {
                d.buffer("StyleIndex", index, read)
                    .buffer("StyleMaps", maps, read);
            }
            _ => {
                d.filler("StyleIndex", tf, read)
                    .filler("StyleMaps", tf, read);
            }
        }
        match (key.scatter, shadow) {
            (ScatterPath::ShadowVolume | ScatterPath::DeepShadowMap, Some((index, pool))) => {
                d.buffer("ShadowIndex", index, read)
                    .buffer("ShadowPool", pool, read);
            }
            _ => {
                d.filler("ShadowIndex", tf, read)
                    .filler("ShadowPool", tf, read);
            }
        }
        d.uses_all(r.sampled_by(stages, true));
        if let (true, Some(g)) = (key.grad_pool, &r.gradient_pool) {
            // Set 1's (`Residency::update_volume_set`).
            d.uses_all(g.pool.iter().map(|b| uses(b, read)));
            d.uses(uses(&g.scales, read));
        }
        let set = pipeline.set.get(&d.binds)?;
        let (frame_set, volume_set) = (io.frame_set, r.volume_set(io.slot));
        let pipeline = &pipeline.pipeline;
        let gpu = io.gpu;
        let (w, h) = (t.width, t.height);
        let mut cast_uses = d.uses;
        let pass = graph.pass(if key.deferred {
            "intersection"
        } else {
            "ray cast"
        });
        if key.feedback {
            // Clear the feedback (u32::MAX = brick not visited).
            let fb = &r.feedback[io.slot];
            pass.step(&[overwrites(fb, Access::TransferDst)], move |cmd| {
                gpu.fill_buffer(cmd, fb, u32::MAX)
            });
            cast_uses.push(uses(fb, Access::StorageWrite(stages)));
        }
        pass.step(&cast_uses, move |cmd| {
            let sets = [frame_set, volume_set, &*set];
            match key.stage {
                _ if key.deferred => {
                    pipeline.bind(cmd, &sets);
                    gpu.dispatch_8x8(cmd, w, h);
                }
                RaycastStage::Compute => {
                    pipeline.bind(cmd, &sets);
                    gpu.dispatch_8x8(cmd, w, h);
                }
                RaycastStage::Fragment => {
                    gpu.begin_rendering(cmd, w, h, &[(&t.compositing, None)], None);
                    pipeline.bind(cmd, &sets);
                    gpu.draw(cmd, 3, 1, 0);
                    gpu.end_rendering(cmd);
                }
            }
        });
        Ok(())
    }
}

impl Feature for Raycast {
    fn prepare(&mut self, cx: &Prepare, _board: &Board) -> GpuResult<()> {
        let key = RaycastKey::of(cx.plan, cx.frame.settings, cx.gpu);
        self.ensure(cx.gpu, key)?;
        self.key = Some(key);
        Ok(())
    }

    fn record<'a>(
        &'a self,
        graph: &mut Graph<'a>,
        io: &FrameIo<'a>,
        board: &Board<'a>,
    ) -> GpuResult<()> {
        let key = self.key.expect("Raycast::record before prepare");
        let tables = board.tables.expect("tables on the board");
        self.add(graph, io, key, tables, board.hit, board.light)
    }
}
