//! Geometry pass (lecture: "Enhancements (2)", polygonal geometry): the
//! scene's opaque meshes rasterized with depth, lit by the scene light, into
//! the geometry colour image and the geometry ray-parameter image — the
//! exact distance along the pixel ray to the fragment's triangle plane
//! (`glsl/geometry/`). Exists only when the scene has meshes. In a volume
//! lit through deep shadow maps the meshes receive the volume's shadows
//! and each other's: the lit pipeline (`mesh.frag`'s LIT variant, made
//! only for such frames) lights them by the scattering model's lights,
//! each through the map's medium depth and the occluder hierarchy.

use super::feature::{Board, Feature, Prepare};
use super::targets::{depth, NO_GEOMETRY_T};
use super::{f32_bytes, FrameIo};
use crate::geometry::Geometry;
use crate::gpu::{
    binding, overwrites, Access, BindingDecl, BindingKind as BK, Buffer, CachedSet, Decl, Gpu,
    GpuResult, Graph, GraphicsDesc, PassPipeline, Pipeline, SetLayout, Stages, SET_PASS,
};
use crate::shaders;
use ash::vk;
use std::sync::Arc;

/// The scene's triangles on the device (world space).
struct MeshBuffers {
    positions: Buffer,
    normals: Buffer,
    indices: Buffer,
    materials: Buffer,
    triangles: u32,
    hash: u64,
}

/// Set 2 of the mesh pipeline (`glsl/geometry/mesh.*`).
pub const GEOMETRY_BINDINGS: &[BindingDecl] = &[
    binding("Positions", 0, BK::StorageBuffer),
    binding("Normals", 1, BK::StorageBuffer),
    binding("Indices", 2, BK::StorageBuffer),
    binding("Materials", 3, BK::StorageBuffer),
    // The lit pipeline's: the deep shadow map and the occluders.
    binding("DsmIndex", 4, BK::StorageBuffer),
    binding("DsmNodes", 5, BK::StorageBuffer),
    binding("OccluderNodes", 6, BK::StorageBuffer),
    binding("OccluderTriangles", 7, BK::StorageBuffer),
];

/// What the lit pipeline reads: the deep shadow map's index and node
/// pool, and the meshes as occluders.
pub struct MeshLight<'a> {
    pub dsm_index: &'a Buffer,
    pub dsm_nodes: &'a Buffer,
    pub occluders: &'a super::light::Occluders,
}

pub struct GeometryPass {
    mesh: Pipeline,
    set: CachedSet,
    /// Only for frames lit through deep shadow maps.
    lit: Option<PassPipeline>,
    meshes: Option<MeshBuffers>,
}

fn mesh_desc() -> GraphicsDesc {
    GraphicsDesc {
        // Two-sided: meshes may be open or wound either way.
        cull: vk::CullModeFlags::NONE,
        depth_test: true,
        depth_write: true,
        depth_compare: depth::NEAREST_WINS,
        color_formats: vec![vk::Format::R32G32B32A32_SFLOAT, vk::Format::R32_SFLOAT],
        color_write: true,
        depth_format: Some(vk::Format::D32_SFLOAT),
    }
}

impl GeometryPass {
    pub fn new(gpu: &Gpu, frame: &Arc<SetLayout>) -> GpuResult<Self> {
        let layout = SetLayout::for_shaders(
            gpu,
            "geometry",
            SET_PASS,
            GEOMETRY_BINDINGS,
            &[shaders::GEOMETRY_MESH_VERT, shaders::GEOMETRY_MESH_FRAG],
        )?;
        let mesh = Pipeline::graphics(
            gpu,
            "geometry (opaque meshes)",
            shaders::GEOMETRY_MESH_VERT,
            shaders::GEOMETRY_MESH_FRAG,
            &[frame, &layout],
            &[],
            &mesh_desc(),
        )?;
        Ok(GeometryPass {
            mesh,
            set: CachedSet::new(gpu, &layout, "geometry"),
            lit: None,
            meshes: None,
        })
    }

    /// Makes the lit pipeline (`lit`: frames lit through deep shadow
    /// maps) or drops it.
    pub fn ensure_lit(&mut self, gpu: &Gpu, frame: &Arc<SetLayout>, lit: bool) -> GpuResult<()> {
        if !lit {
            self.lit = None;
        } else if self.lit.is_none() {
            self.lit = Some(PassPipeline::graphics(
                gpu,
                "geometry (meshes lit through the deep shadow map)",
                shaders::GEOMETRY_MESH_VERT,
                shaders::GEOMETRY_MESH_FRAG_LIT,
                &[frame],
                GEOMETRY_BINDINGS,
                &[],
                &mesh_desc(),
            )?);
        }
        Ok(())
    }

    /// Uploads the meshes when they changed (by content hash).
    pub fn upload(&mut self, gpu: &Gpu, g: &Geometry) -> GpuResult<()> {
        let hash = g.content_hash();
        if self.meshes.as_ref().map(|b| b.hash) == Some(hash) {
            return Ok(());
        }
        self.meshes = None;
        let usage = vk::BufferUsageFlags::STORAGE_BUFFER;
        let f4 = |v: &[[f32; 4]]| -> Vec<u8> {
            v.iter().flatten().flat_map(|x| x.to_le_bytes()).collect()
        };
        let idx: Vec<u8> = g
            .triangles
            .iter()
            .flatten()
            .flat_map(|x| x.to_le_bytes())
            .collect();
        let mats: Vec<f32> = g
            .materials
            .iter()
            .flat_map(|m| {
                [
                    m.color[0],
                    m.color[1],
                    m.color[2],
                    0.0,
                    m.ambient,
                    m.diffuse,
                    m.specular,
                    m.shininess,
                ]
                .map(|x| x as f32)
            })
            .collect();
        self.meshes = Some(MeshBuffers {
            positions: Buffer::upload(gpu, "mesh_positions", &f4(&g.positions), usage)?,
            normals: Buffer::upload(gpu, "mesh_normals", &f4(&g.normals), usage)?,
            indices: Buffer::upload(gpu, "mesh_indices", &idx, usage)?,
            materials: Buffer::upload(gpu, "mesh_materials", &f32_bytes(&mats), usage)?,
            triangles: g.triangles.len() as u32,
            hash,
        });
        Ok(())
    }

    /// Adds the pass (call after `upload`, with geometry targets; `light`
    /// after `ensure_lit(.., true)`).
    pub fn add<'a>(
        &'a self,
        graph: &mut Graph<'a>,
        io: &FrameIo<'a>,
        light: Option<MeshLight<'a>>,
    ) -> GpuResult<()> {
        let (Some(m), Some(gt)) = (self.meshes.as_ref(), io.targets.geometry.as_ref()) else {
            panic!("geometry pass added without uploaded meshes or geometry targets");
        };
        let t = io.targets;
        let (vertex, fragment) = (
            Access::StorageRead(Stages::Graphics),
            Access::StorageRead(Stages::Fragment),
        );
        let mut d = Decl::new();
        d.uses(overwrites(&gt.color, Access::ColorAttachment))
            .uses(overwrites(&gt.t, Access::ColorAttachment))
            .uses(overwrites(&t.depth, Access::DepthAttachment))
            .buffer("Positions", &m.positions, vertex)
            .buffer("Normals", &m.normals, fragment)
            .buffer("Indices", &m.indices, vertex)
            .buffer("Materials", &m.materials, fragment);
        let (mesh, set) = match (&light, self.lit.as_ref()) {
            (Some(l), Some(p)) => {
                d.buffer("DsmIndex", l.dsm_index, fragment)
                    .buffer("DsmNodes", l.dsm_nodes, fragment)
                    .buffer("OccluderNodes", &l.occluders.nodes, fragment)
                    .buffer("OccluderTriangles", &l.occluders.triangles, fragment);
                (&p.pipeline, p.set.get(&d.binds)?)
            }
            (None, _) => (&self.mesh, self.set.get(&d.binds)?),
            (Some(_), None) => panic!("lit geometry pass added without its pipeline"),
        };
        let reads = d.uses;
        let frame_set = io.frame_set;
        let gpu = io.gpu;
        let (w, h) = (t.width, t.height);
        graph.pass("geometry").step(&reads, move |cmd| {
            gpu.begin_rendering(
                cmd,
                w,
                h,
                &[
                    (&gt.color, Some([0.0; 4])),
                    (&gt.t, Some([NO_GEOMETRY_T, 0.0, 0.0, 0.0])),
                ],
                Some((&t.depth, depth::FAR)),
            );
            mesh.bind(cmd, &[frame_set, &set]);
            gpu.draw(cmd, 3 * m.triangles, 1, 0);
            gpu.end_rendering(cmd);
        });
        Ok(())
    }

    /// Device bytes of the mesh buffers, by name.
    pub fn memory(&self) -> Vec<(String, u64)> {
        self.meshes
            .iter()
            .flat_map(|g| [&g.positions, &g.normals, &g.indices, &g.materials])
            .map(|b| (b.name.clone(), b.size))
            .collect()
    }
}

impl Feature for GeometryPass {
    fn prepare(&mut self, cx: &Prepare, _board: &Board) -> GpuResult<()> {
        self.upload(
            cx.gpu,
            cx.frame.geometry.expect("a geometry pass without meshes"),
        )?;
        // Meshes receive shadows through deep shadow maps.
        let lit = cx.plan.meshes == crate::model::plan::Meshes::Lit;
        self.ensure_lit(cx.gpu, cx.frame_layout, lit)
    }
    fn record<'a>(
        &'a self,
        graph: &mut Graph<'a>,
        io: &FrameIo<'a>,
        board: &Board<'a>,
    ) -> GpuResult<()> {
        let light = match (board.dsm, board.occluders) {
            (Some((dsm_index, dsm_nodes)), Some(occluders)) => Some(MeshLight {
                dsm_index,
                dsm_nodes,
                occluders,
            }),
            _ => None,
        };
        self.add(graph, io, light)
    }
    fn memory(&self) -> Vec<(String, u64)> {
        GeometryPass::memory(self)
    }
}
