//! Ray setup (lecture: "Enhancements (2)", "Moving Into The Volume (1)/(2)"):
//! the ray start position image and the ray length image rasterized from
//! the faces of the active bricks' boxes (`glsl/raysetup/`).
//!
//! Ray start: the image is cleared to the eye (the near-plane fill without
//! a full-screen pass: the ray caster moves such starts to the near plane
//! and the clip region's entry, exactly what a rasterized near plane would
//! hold); the nearest back faces go into depth only, and only when the near
//! plane can cut a proxy box; then the nearest front faces in front of them
//! overwrite the start. Ray length: the farthest back faces, cut at the
//! clip region's exit and (with meshes) at the geometry's ray parameter —
//! the modified ray length image.
//!
//! Faces are ordered by a depth the fragment shader writes from the exact
//! ray-plane distance only when a face may pass through or near the eye;
//! otherwise by rasterized depth, which keeps early depth tests (bonsai
//! 512^2 on lavapipe: ray setup 22 -> 11 ms).

use super::feature::{Board, Feature, Prepare};
use super::targets::depth;
use super::{f32_bytes, FrameIo};
use crate::gpu::spec_ids as ids;
use crate::gpu::{
    binding, optional, overwrites, Access, BindingDecl, BindingKind as BK, Buffer, Decl, Gpu,
    GpuResult, Graph, GraphicsDesc, PassPipeline, SetLayout, Stages,
};
use crate::model::{Camera, RenderSettings};
use crate::residency::Residency;
use crate::shaders;
use ash::vk;
use gpu_allocator::MemoryLocation;
use std::sync::Arc;

/// Ray-length pipelines whose rays stop at the geometry's ray parameter.
struct CutAtGeometry {
    exact: PassPipeline,
    raster: PassPipeline,
}

/// Set 2 of every ray-setup pipeline (`glsl/raysetup/`).
pub const RAYSETUP_BINDINGS: &[BindingDecl] = &[
    binding("Boxes", 0, BK::StorageBuffer),
    // Read by the ray-length passes.
    binding("ray_start_image", 1, BK::StorageImage),
    // Only where rays stop at the geometry.
    optional("geometry_t_image", 2, BK::StorageImage),
];

pub struct RaySetup {
    /// Nearest back faces, depth only (exact depth).
    back_faces: PassPipeline,
    front_faces_exact: PassPipeline,
    front_faces_raster: PassPipeline,
    length_exact: PassPipeline,
    length_raster: PassPipeline,
    /// Only for frames with meshes.
    cut_at_geometry: Option<CutAtGeometry>,
    /// The active bricks' boxes (merged runs), as residency last built them.
    proxy_boxes: Buffer,
    box_count: u32,
    boxes_generation: u64,
    /// This frame's variant (set by `prepare`).
    mode: Option<RaySetupMode>,
}

/// Which ray-setup variant a frame needs.
#[derive(Clone, Copy, Debug)]
pub struct RaySetupMode {
    /// The near plane can cut a proxy box: the back-face pass.
    pub near_plane_cuts: bool,
    /// Faces ordered by their exact ray parameters, not rasterized depth:
    /// where the near plane cuts a proxy box, and for a far camera
    /// (`RaySetup::exact_order`).
    pub exact_order: bool,
    /// Cut ray lengths at the geometry's ray parameter.
    pub geometry: bool,
}

/// The ray-length pass: farthest back faces win.
fn length_desc() -> GraphicsDesc {
    GraphicsDesc {
        cull: vk::CullModeFlags::FRONT,
        depth_test: true,
        depth_write: true,
        depth_compare: depth::FARTHEST_WINS,
        color_formats: vec![vk::Format::R32_SFLOAT],
        color_write: true,
        depth_format: Some(vk::Format::D32_SFLOAT),
    }
}

fn length_pipeline(
    gpu: &Gpu,
    name: &str,
    frag: &[u8],
    frame: &Arc<SetLayout>,
) -> GpuResult<PassPipeline> {
    PassPipeline::graphics(
        gpu,
        name,
        shaders::RAYSETUP_BOX_VERT,
        frag,
        &[frame],
        RAYSETUP_BINDINGS,
        &[],
        &length_desc(),
    )
}

impl RaySetup {
    /// The active bricks' boxes (merged runs) and their count, as the
    /// last `update_boxes` left them (the deep shadow map's ray setup
    /// rasterizes them too).
    pub fn proxy_boxes(&self) -> (&Buffer, u32) {
        (&self.proxy_boxes, self.box_count)
    }

    pub fn new(gpu: &Gpu, frame: &Arc<SetLayout>) -> GpuResult<Self> {
        let rgba = vk::Format::R32G32B32A32_SFLOAT;
        let d32 = Some(vk::Format::D32_SFLOAT);
        let back_faces = PassPipeline::graphics(
            gpu,
            "raysetup_nearest_back_faces",
            shaders::RAYSETUP_BOX_VERT,
            shaders::RAYSETUP_START_FRAG,
            &[frame],
            RAYSETUP_BINDINGS,
            &[(ids::FACE, 1)],
            &GraphicsDesc {
                cull: vk::CullModeFlags::FRONT,
                depth_test: true,
                depth_write: true,
                depth_compare: depth::NEAREST_WINS,
                color_formats: vec![rgba],
                color_write: false,
                depth_format: d32,
            },
        )?;
        let front_desc = GraphicsDesc {
            cull: vk::CullModeFlags::BACK,
            depth_test: true,
            depth_write: true,
            depth_compare: depth::NEAREST_WINS,
            color_formats: vec![rgba],
            color_write: true,
            depth_format: d32,
        };
        let front = |name: &str, frag: &[u8]| {
            PassPipeline::graphics(
                gpu,
                name,
                shaders::RAYSETUP_BOX_VERT,
                frag,
                &[frame],
                RAYSETUP_BINDINGS,
                &[],
                &front_desc,
            )
        };
        Ok(RaySetup {
            back_faces,
            front_faces_exact: front("raysetup_nearest_front_faces", shaders::RAYSETUP_START_FRAG)?,
            front_faces_raster: front(
                "raysetup_nearest_front_faces (rasterized depth)",
                shaders::RAYSETUP_START_FRAG_RASTER_DEPTH,
            )?,
            length_exact: length_pipeline(
                gpu,
                "raysetup_ray_length",
                shaders::RAYSETUP_LENGTH_FRAG,
                frame,
            )?,
            length_raster: length_pipeline(
                gpu,
                "raysetup_ray_length (rasterized depth)",
                shaders::RAYSETUP_LENGTH_FRAG_RASTER_DEPTH,
                frame,
            )?,
            cut_at_geometry: None,
            proxy_boxes: Buffer::new(
                gpu,
                "proxy_boxes",
                32,
                vk::BufferUsageFlags::STORAGE_BUFFER,
                MemoryLocation::GpuOnly,
            )?,
            box_count: 0,
            boxes_generation: 0,
            mode: None,
        })
    }

    /// Creates the ray-length pipelines that cut rays at the geometry.
    pub fn ensure_geometry(&mut self, gpu: &Gpu, frame: &Arc<SetLayout>) -> GpuResult<()> {
        if self.cut_at_geometry.is_none() {
            self.cut_at_geometry = Some(CutAtGeometry {
                exact: length_pipeline(
                    gpu,
                    "raysetup_ray_length (cut at the geometry)",
                    shaders::RAYSETUP_LENGTH_FRAG_GEOMETRY,
                    frame,
                )?,
                raster: length_pipeline(
                    gpu,
                    "raysetup_ray_length (cut at the geometry, rasterized depth)",
                    shaders::RAYSETUP_LENGTH_FRAG_GEOMETRY_RASTER_DEPTH,
                    frame,
                )?,
            });
        }
        Ok(())
    }

    /// Uploads the proxy boxes when residency rebuilt them.
    pub fn update_boxes(&mut self, gpu: &Gpu, residency: &Residency) -> GpuResult<()> {
        if self.boxes_generation == residency.generation {
            return Ok(());
        }
        let data: Vec<f32> = residency.boxes.iter().flatten().cloned().collect();
        self.box_count = residency.boxes.len() as u32;
        if !data.is_empty() {
            self.proxy_boxes = Buffer::upload(
                gpu,
                "proxy_boxes",
                &f32_bytes(&data),
                vk::BufferUsageFlags::STORAGE_BUFFER,
            )?;
        }
        self.boxes_generation = residency.generation;
        Ok(())
    }

    /// The nearest-back-faces pass matters only where the near plane can
    /// cut a proxy box (the camera inside or next to one): otherwise the
    /// nearest front face is always the ray's entry.
    pub fn near_plane_cuts(camera: &Camera, s: &RenderSettings, residency: &Residency) -> bool {
        let tn = (0.5 * camera.fov_y.to_radians()).tan();
        let aspect = s.width as f64 / s.height as f64;
        let r = camera.near * (1.0 + tn * tn * (1.0 + aspect * aspect)).sqrt() * 1.01 + 1e-6;
        let e = camera.eye;
        residency
            .boxes
            .iter()
            .any(|b| (0..3).all(|a| e[a] >= b[a] as f64 - r && e[a] <= b[4 + a] as f64 + r))
    }

    /// Whether a frame orders faces by their exact ray parameters: where
    /// the near plane cuts a proxy box (faces through or near the eye), and
    /// where rasterized depth cannot tell faces apart. Rasterized depth is
    /// near / (eye distance) in f32: it resolves eye distances D to about
    /// D 2^-24, so faces of adjacent bricks less than that apart along a ray
    /// tie or swap (a far camera's rays lose up to that much of their path
    /// at brick corners; tests/robustness.rs). Beyond 2^18 voxels of the
    /// smallest spacing (1/64 voxel) the exact order is used; it resolves
    /// ray parameters to ~2^-22 of the volume's depth whatever D is.
    pub fn exact_order(
        near_plane_cuts: bool,
        camera: &Camera,
        volume_centre: glam::DVec3,
        min_spacing: f64,
    ) -> bool {
        near_plane_cuts || (camera.eye - volume_centre).length() > (1u64 << 18) as f64 * min_spacing
    }

    pub fn add<'a>(
        &'a self,
        graph: &mut Graph<'a>,
        io: &FrameIo<'a>,
        mode: RaySetupMode,
    ) -> GpuResult<()> {
        let t = io.targets;
        let (front, length) = match (mode.exact_order, &self.cut_at_geometry, mode.geometry) {
            (true, Some(g), true) => (&self.front_faces_exact, &g.exact),
            (false, Some(g), true) => (&self.front_faces_raster, &g.raster),
            (true, _, false) => (&self.front_faces_exact, &self.length_exact),
            (false, _, false) => (&self.front_faces_raster, &self.length_raster),
            (_, None, true) => panic!("ray setup with geometry before ensure_geometry"),
        };
        let boxes = &self.proxy_boxes;
        let geometry_t = mode
            .geometry
            .then(|| &t.geometry.as_ref().expect("geometry targets").t);
        let (vertex, fragment) = (
            Access::StorageRead(Stages::Vertex),
            Access::StorageRead(Stages::Fragment),
        );
        // The faces' steps write the ray start image as their attachment;
        // the one set layout binds it anyway (the length pass reads it).
        let mut faces = Decl::new();
        faces
            .uses(overwrites(&t.ray_start, Access::ColorAttachment))
            .uses(overwrites(&t.depth, Access::DepthAttachment))
            .buffer("Boxes", boxes, vertex)
            .filler_image("ray_start_image", &t.ray_start, fragment);
        let mut lengths = Decl::new();
        lengths
            .uses(overwrites(&t.ray_length, Access::ColorAttachment))
            .uses(overwrites(&t.depth, Access::DepthAttachment))
            .image("ray_start_image", &t.ray_start, fragment)
            .buffer("Boxes", boxes, vertex);
        if let Some(gt) = geometry_t {
            faces.filler_image("geometry_t_image", gt, fragment);
            lengths.image("geometry_t_image", gt, fragment);
        }
        let front_set = front.set.get(&faces.binds)?;
        let length_set = length.set.get(&lengths.binds)?;
        let back = mode.near_plane_cuts.then_some(&self.back_faces);
        let back_set = back.map(|b| b.set.get(&faces.binds)).transpose()?;
        let frame_set = io.frame_set;
        let gpu = io.gpu;
        let (w, h, n) = (t.width, t.height, self.box_count);
        let eye = io.eye;
        let length_uses = lengths.uses;
        graph
            .pass("ray setup")
            .step(&faces.uses, move |cmd| {
                // 1. the near plane (the clear), 2. nearest back faces
                // into depth, 3. nearest front faces in front of them.
                gpu.begin_rendering(
                    cmd,
                    w,
                    h,
                    &[(&t.ray_start, Some([eye[0], eye[1], eye[2], 1.0]))],
                    Some((&t.depth, depth::FAR)),
                );
                if let (Some(back), Some(set)) = (back, &back_set) {
                    back.pipeline.bind(cmd, &[frame_set, set]);
                    gpu.draw(cmd, 36, n, 0);
                }
                front.pipeline.bind(cmd, &[frame_set, &front_set]);
                gpu.draw(cmd, 36, n, 0);
                gpu.end_rendering(cmd);
            })
            .step(&length_uses, move |cmd| {
                // Ray length image: the farthest back faces (the exit).
                gpu.begin_rendering(
                    cmd,
                    w,
                    h,
                    &[(&t.ray_length, Some([0.0; 4]))],
                    Some((&t.depth, depth::NEAR)),
                );
                length.pipeline.bind(cmd, &[frame_set, &length_set]);
                gpu.draw(cmd, 36, n, 0);
                gpu.end_rendering(cmd);
            });
        Ok(())
    }

    pub fn memory(&self) -> Vec<(String, u64)> {
        vec![(self.proxy_boxes.name.clone(), self.proxy_boxes.size)]
    }
}

impl Feature for RaySetup {
    fn prepare(&mut self, cx: &Prepare, _board: &Board) -> GpuResult<()> {
        let (f, r) = (cx.frame, cx.residency);
        let geometry = cx.plan.has_meshes();
        if geometry {
            self.ensure_geometry(cx.gpu, cx.frame_layout)?;
        }
        self.update_boxes(cx.gpu, r)?;
        let near_plane_cuts = RaySetup::near_plane_cuts(f.camera, f.settings, r);
        self.mode = Some(RaySetupMode {
            near_plane_cuts,
            exact_order: RaySetup::exact_order(
                near_plane_cuts,
                f.camera,
                0.5 * (f.volume.box_min() + f.volume.box_max()),
                crate::model::min_spacing(f.volume),
            ),
            geometry,
        });
        Ok(())
    }
    fn publish<'a>(&'a self, board: &mut Board<'a>) {
        board.proxy_boxes = Some(self.proxy_boxes());
    }
    fn record<'a>(
        &'a self,
        graph: &mut Graph<'a>,
        io: &FrameIo<'a>,
        _board: &Board<'a>,
    ) -> GpuResult<()> {
        self.add(
            graph,
            io,
            self.mode.expect("RaySetup::record before prepare"),
        )
    }
    fn memory(&self) -> Vec<(String, u64)> {
        RaySetup::memory(self)
    }
}
