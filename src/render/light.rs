//! The light passes (lecture: "Volumetric Shadows (1)/(2)"): the shadow
//! volume, `glsl/light/shadow.comp`, a feature only for frames whose scene
//! asks for `[scattering] shadows = "volume"`; and the meshes as occluders
//! of the light (`MeshOccluders`: their BVH and triangles on the device,
//! for every light pass of a lit scene with meshes), which each light pass
//! binds through `Occluders::declare`.
//!
//! A bricked pool of its own: one slot per active brick of the volume
//! (constant ones included; empty bricks hold no sample that scatters),
//! each a lattice of (B / c + 1)^3 optical depths toward each light, c
//! voxels apart (`shadow_cell`) from the brick's corner with both faces
//! included, so the ray caster interpolates inside one slot (no apron to
//! copy). The index maps each finest-level virtual brick to its slot (or
//! none). Recomputed only when what it depends on changes — the lights,
//! the TF, the value map, the opacity unit, the clip state, the shadow
//! step and lattice, the active set or the bricks' contents (uploads) —
//! so moving the camera reuses it.

use super::feature::{Board, Feature, Prepare};
use super::FrameIo;
use crate::geometry::Geometry;
use crate::gpu::spec_ids as ids;
use crate::gpu::{
    binding, Access, BindingDecl, BindingKind as BK, Buffer, Decl, Gpu, GpuError, GpuResult, Graph,
    PassPipeline, SetLayout, Stages,
};
use crate::model::plan::PoolForm;
use crate::model::scatter::{LightKind, Scattering, Shadows};
use crate::residency::Residency;
use crate::shaders;
use ash::vk;
use glam::Vec4;
use gpu_allocator::MemoryLocation;
use std::collections::HashMap;
use std::sync::Arc;

/// Set 2 of `glsl/light/shadow.comp`.
pub const SHADOW_BINDINGS: &[BindingDecl] = &[
    binding("Extinction", 0, BK::StorageBuffer),
    binding("ShadowBricks", 1, BK::StorageBuffer),
    binding("ShadowOut", 2, BK::StorageBuffer),
    binding("OccluderNodes", 3, BK::StorageBuffer),
    binding("OccluderTriangles", 4, BK::StorageBuffer),
];

/// The scene's meshes as occluders of the light
/// (`glsl/include/occluders.glsl`): its bounding-volume hierarchy and
/// triangles on the device. Exists only for frames whose meshes shadow a
/// lit volume (shadow volume or half-angle slicing).
pub struct Occluders {
    pub nodes: Buffer,
    pub triangles: Buffer,
    /// The geometry's content hash.
    pub hash: u64,
}

/// The occluders as a feature of frames whose meshes shadow a lit volume.
#[derive(Default)]
pub struct MeshOccluders {
    pub occluders: Option<Occluders>,
}

impl Feature for MeshOccluders {
    fn prepare(&mut self, cx: &Prepare, _board: &Board) -> GpuResult<()> {
        let g = cx.frame.geometry.expect("occluders without meshes");
        Occluders::ensure(&mut self.occluders, cx.gpu, g)
    }
    fn publish<'a>(&'a self, board: &mut Board<'a>) {
        board.occluders = self.occluders.as_ref();
    }
    fn record<'a>(&'a self, _: &mut Graph<'a>, _: &FrameIo<'a>, _: &Board<'a>) -> GpuResult<()> {
        Ok(())
    }
    fn memory(&self) -> Vec<(String, u64)> {
        self.occluders.as_ref().map_or(Vec::new(), |o| o.memory())
    }
    fn describe(&self) -> Vec<String> {
        let Some(o) = &self.occluders else {
            return Vec::new();
        };
        vec![format!(
            "mesh occluders: {} triangles in {} hierarchy nodes = {:.2} MiB (the meshes cast shadows into the volume)",
            o.triangles.size / 48,
            o.nodes.size / 32,
            (o.nodes.size + o.triangles.size) as f64 / (1 << 20) as f64
        )]
    }
}

impl Occluders {
    /// Declares the occluders' bindings of a light pass: the meshes'
    /// hierarchy and triangles, or `none` filling both where the frame has
    /// no meshes (`MESH = 0`: the shader reads no occluders).
    pub fn declare<'a>(
        d: &mut crate::gpu::Decl<'a>,
        occluders: Option<&'a Occluders>,
        none: &'a Buffer,
        read: Access,
    ) {
        match occluders {
            Some(o) => d.buffer("OccluderNodes", &o.nodes, read).buffer(
                "OccluderTriangles",
                &o.triangles,
                read,
            ),
            None => d
                .filler("OccluderNodes", none, read)
                .filler("OccluderTriangles", none, read),
        };
    }

    /// Uploads `g`'s hierarchy (again only when the geometry changed).
    pub fn ensure(slot: &mut Option<Occluders>, gpu: &Gpu, g: &Geometry) -> GpuResult<()> {
        if slot.as_ref().map(|o| o.hash) == Some(g.content_hash()) {
            return Ok(());
        }
        *slot = None;
        let (nodes, tris, depth) = g.occluder_arrays();
        // The traversal's stack (occluders.glsl OCCLUDER_STACK) holds depth + 1 nodes.
        if depth + 1 > 40 {
            return Err(GpuError::Limit(format!(
                "the meshes' hierarchy is {depth} levels deep, more than the GPU's occlusion test holds (39)"
            )));
        }
        let limit = gpu.limits().max_storage_buffer_range as u64;
        if tris.len() as u64 * 4 > limit {
            return Err(GpuError::Limit(format!(
                "the meshes' {} triangles need {:.1} MiB as occluders, more than one storage buffer binds ({:.1} MiB)",
                g.triangles.len(),
                tris.len() as f64 * 4.0 / 1048576.0,
                limit as f64 / 1048576.0
            )));
        }
        let usage = vk::BufferUsageFlags::STORAGE_BUFFER;
        *slot = Some(Occluders {
            nodes: Buffer::upload(gpu, "occluder_nodes", &super::f32_bytes(&nodes), usage)?,
            triangles: Buffer::upload(gpu, "occluder_triangles", &super::f32_bytes(&tris), usage)?,
            hash: g.content_hash(),
        });
        Ok(())
    }

    pub fn memory(&self) -> Vec<(String, u64)> {
        [&self.nodes, &self.triangles]
            .iter()
            .map(|b| (b.name.clone(), b.size))
            .collect()
    }
}

/// The compute pipeline of a light pass (`modules`: its shader, then its
/// `POOL_SPLIT` variant for more than one pool buffer) for (pools, packing, mesh occluders, set 1's gradient pool),
/// made once into `cache`: specialization constants 0 (the voxel type),
/// 6 (corner packing) and 12 (mesh occluders).
#[allow(clippy::too_many_arguments)]
pub(crate) fn light_pipeline<'c>(
    cache: &'c mut HashMap<(u8, bool, bool), PassPipeline>,
    gpu: &Gpu,
    name: &str,
    modules: [&[u8]; 2],
    bindings: &[BindingDecl],
    shared: [&Arc<SetLayout>; 2],
    dtype_code: u32,
    key: (u8, bool, bool),
) -> GpuResult<&'c PassPipeline> {
    let (pools, packed, mesh) = key;
    if !cache.contains_key(&key) {
        let p = PassPipeline::compute(
            gpu,
            &format!(
                "{name} ({pools} pool buffer{}{}{})",
                if pools > 1 { "s" } else { "" },
                if packed { ", corner-packed" } else { "" },
                if mesh { ", mesh occluders" } else { "" }
            ),
            modules[(pools > 1) as usize],
            &shared,
            bindings,
            &[
                (ids::DTYPE, dtype_code),
                (ids::PACKED, packed as u32),
                (ids::MESH, mesh as u32),
            ],
        )?;
        cache.insert(key, p);
    }
    Ok(&cache[&key])
}

/// A 16-byte storage buffer bound where a pass's shader declares a buffer
/// the frame does not use (e.g. the occluders of a frame without meshes:
/// fewer than two vec4s is no mesh, occluders.glsl).
pub fn placeholder(gpu: &Gpu, name: &str) -> GpuResult<Buffer> {
    Buffer::new(
        gpu,
        name,
        16,
        vk::BufferUsageFlags::STORAGE_BUFFER,
        MemoryLocation::GpuOnly,
    )
}

/// Where the optical depths lie in the pool.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ShadowLayout {
    /// Lattice spacing in voxels.
    pub cell: u32,
    /// Lattice points per brick edge (B / cell + 1).
    pub edge: u32,
    /// Points per slot (edge^3).
    pub points: u32,
    /// Slots (active bricks) per light.
    pub slots: u32,
    pub lights: u32,
    /// Each point's visibility past the scene's meshes follows the depths.
    pub mesh: bool,
}

impl ShadowLayout {
    /// The `shadow` member of the frame uniforms.
    pub fn uniform(&self) -> Vec4 {
        Vec4::new(
            self.cell as f32,
            self.edge as f32,
            self.points as f32,
            self.slots as f32,
        )
    }

    pub fn pool_bytes(&self) -> u64 {
        self.points as u64 * self.slots as u64 * self.lights as u64 * 4 * (1 + self.mesh as u64)
    }
}

pub struct ShadowVolume {
    dtype_code: u32,
    frame_layout: Arc<SetLayout>,
    volume_layout: Arc<SetLayout>,
    /// By pool buffers, packing and mesh occlusion (one set 1 layout
    /// serves volumes with and without gradients).
    pipelines: HashMap<(u8, bool, bool), PassPipeline>,
    /// Per finest-level virtual brick: its slot, or u32::MAX.
    pub index: Buffer,
    /// The optical depths (light-major: light, slot, point).
    pub pool: Buffer,
    /// The virtual brick of each slot.
    bricks: Buffer,
    /// sigma_t per TF table entry (per world unit).
    extinction: Buffer,
    /// Bound as the occluders of frames without meshes.
    no_occluders: Buffer,
    pub layout: ShadowLayout,
    /// What the pool was computed for.
    key: Vec<u64>,
    /// The pool's contents are out of date: the next frame computes them.
    stale: bool,
    /// Times the pool was computed.
    pub computed: u64,
    /// This frame computes the pool (it was stale when prepared).
    compute: bool,
}

/// Everything the optical depths depend on, as bits.
pub(crate) fn key_of(
    f: &super::Frame,
    sc: &Scattering,
    residency: &Residency,
    occluders: Option<&Occluders>,
) -> Vec<u64> {
    let s = f.settings;
    let mut k: Vec<u64> = Vec::new();
    let mut push = |x: f64| k.push(x.to_bits());
    for l in &sc.lights {
        match l.kind {
            LightKind::Directional { toward } => {
                push(0.0);
                toward.to_array().into_iter().for_each(&mut push);
            }
            LightKind::Point { position } => {
                push(1.0);
                position.to_array().into_iter().for_each(&mut push);
            }
        }
    }
    if let Shadows::Volume { cell, step } = sc.shadows {
        push(cell as f64);
        push(step);
    }
    let (d0, d1) = f.tf.domain();
    for p in &f.tf.points {
        push(p.value);
        push(p.opacity);
    }
    for x in [
        d0,
        d1,
        f.value_map.slope,
        f.value_map.intercept,
        s.unit(f.volume),
        s.tf_size as f64,
    ] {
        push(x);
    }
    for p in &s.clip.planes {
        p.normal.to_array().into_iter().for_each(&mut push);
        push(p.offset);
    }
    if let Some((lo, hi)) = s.clip.crop {
        lo.to_array().into_iter().for_each(&mut push);
        hi.to_array().into_iter().for_each(&mut push);
    }
    // The lit isosurface's map holds the solid at the iso value.
    k.push(s.iso_lit() as u64);
    k.push(s.iso_value.to_bits());
    // Hybrid frames' light crosses their surfaces.
    if s.blend == crate::model::BlendMode::Hybrid {
        for i in &s.isosurfaces {
            k.push(i.value.to_bits());
            k.push(i.opacity.to_bits());
        }
    }
    k.push(residency.generation);
    k.push(residency.uploaded_bytes);
    k.push(s.skipping as u64);
    k.push(occluders.map_or(0, |o| o.hash));
    k
}

/// sigma_t (per world unit) at the TF table's entries, tf::extinction in
/// f64 (`glsl/include/extinction.glsl`). A lit isosurface's frame: its
/// solid (the side `iso_solid_above` picks) as an opaque medium
/// (tf::extinction(1)), nothing on the other side (the step spans one
/// entry of the lerped table).
pub fn extinction_table(gpu: &Gpu, f: &super::Frame, name: &str) -> GpuResult<Buffer> {
    let n = f.settings.tf_size;
    let unit = f.settings.unit(f.volume);
    let (d0, d1) = f.tf.domain();
    let ext: Vec<f32> = if f.settings.iso_lit() {
        let iso = f.settings.iso_value;
        let above = crate::model::settings::iso_solid_above(f.volume, f.value_map, iso);
        (0..n)
            .map(|i| {
                let v = d0 + (d1 - d0) * i as f64 / (n - 1).max(1) as f64;
                if (v >= iso) == above {
                    crate::tf::extinction(1.0, unit) as f32
                } else {
                    0.0
                }
            })
            .collect()
    } else {
        f.tf.table(n, f.tf.domain())
            .iter()
            .map(|e| crate::tf::extinction(e[3] as f64, unit) as f32)
            .collect()
    };
    Buffer::upload(
        gpu,
        name,
        &super::f32_bytes(&ext),
        vk::BufferUsageFlags::STORAGE_BUFFER,
    )
}

impl ShadowVolume {
    pub fn new(
        gpu: &Gpu,
        dtype_code: u32,
        frame: &Arc<SetLayout>,
        volume: &Arc<SetLayout>,
    ) -> GpuResult<Self> {
        let small = |name: &str| {
            Buffer::new(
                gpu,
                name,
                4,
                vk::BufferUsageFlags::STORAGE_BUFFER,
                MemoryLocation::GpuOnly,
            )
        };
        Ok(ShadowVolume {
            dtype_code,
            frame_layout: frame.clone(),
            volume_layout: volume.clone(),
            pipelines: HashMap::new(),
            index: small("shadow_index")?,
            pool: small("shadow_pool")?,
            bricks: small("shadow_bricks")?,
            extinction: small("shadow_extinction")?,
            no_occluders: placeholder(gpu, "shadow_no_occluders")?,
            layout: ShadowLayout {
                cell: 1,
                edge: 2,
                points: 8,
                slots: 0,
                lights: 0,
                mesh: false,
            },
            key: Vec::new(),
            stale: true,
            computed: 0,
            compute: false,
        })
    }

    /// Whether the next frame recomputes the pool.
    pub fn stale(&self) -> bool {
        self.stale
    }

    /// Brings the pool's layout and inputs up to date for frame `f`
    /// (after the classification); marks it stale when they changed.
    pub fn prepare(
        &mut self,
        gpu: &Gpu,
        f: &super::Frame,
        sc: &Scattering,
        residency: &Residency,
        pool: PoolForm,
        occluders: Option<&Occluders>,
    ) -> GpuResult<()> {
        let (pools, packed) = (pool.buffers, pool.packed);
        let Shadows::Volume { cell, .. } = sc.shadows else {
            unreachable!("ShadowVolume::prepare without a shadow volume")
        };
        let pools = pools.clamp(1, 4);
        let mesh = occluders.is_some();
        light_pipeline(
            &mut self.pipelines,
            gpu,
            "shadow volume",
            [
                shaders::LIGHT_SHADOW_COMP,
                shaders::LIGHT_SHADOW_COMP_POOL_SPLIT,
            ],
            SHADOW_BINDINGS,
            [&self.frame_layout, &self.volume_layout],
            self.dtype_code,
            (pools, packed, mesh),
        )?;
        let key = key_of(f, sc, residency, occluders);
        if key == self.key {
            return Ok(());
        }
        let brick = residency.layout().brick as u32;
        let cell = cell.min(brick);
        let edge = brick / cell + 1;
        let active = residency.active_bricks();
        let layout = ShadowLayout {
            cell,
            edge,
            points: edge * edge * edge,
            slots: active.len() as u32,
            lights: sc.lights.len() as u32,
            mesh,
        };
        let groups = gpu.limits().max_compute_work_group_count[1];
        if layout.slots > groups {
            return Err(GpuError::Limit(format!(
                "the shadow volume has {} active bricks, more than one dispatch covers ({groups}): use larger bricks (--brick-size)",
                layout.slots
            )));
        }
        let limit = gpu.limits().max_storage_buffer_range as u64;
        if layout.pool_bytes() > limit {
            return Err(GpuError::Limit(format!(
                "the shadow volume needs {:.1} MiB ({} bricks x {} points x {} lights{}), more than one storage buffer binds ({:.1} MiB): raise [scattering] shadow_cell (now {cell})",
                layout.pool_bytes() as f64 / 1048576.0,
                layout.slots,
                layout.points,
                layout.lights,
                if mesh { ", depth and mesh visibility" } else { "" },
                limit as f64 / 1048576.0
            )));
        }
        let usage = vk::BufferUsageFlags::STORAGE_BUFFER;
        if layout.pool_bytes().max(4) != self.pool.size {
            self.pool = Buffer::new(
                gpu,
                "shadow_pool",
                layout.pool_bytes(),
                usage,
                MemoryLocation::GpuOnly,
            )?;
        }
        let mut index = vec![u32::MAX; residency.entries.len()];
        for (slot, &b) in active.iter().enumerate() {
            index[b as usize] = slot as u32;
        }
        let u32_bytes = |v: &[u32]| -> Vec<u8> { v.iter().flat_map(|x| x.to_le_bytes()).collect() };
        self.index = Buffer::upload(gpu, "shadow_index", &u32_bytes(&index), usage)?;
        self.bricks = Buffer::upload(gpu, "shadow_bricks", &u32_bytes(&active), usage)?;
        self.extinction = extinction_table(gpu, f, "shadow_extinction")?;
        self.layout = layout;
        self.key = key;
        self.stale = true;
        Ok(())
    }

    /// Whether this frame computes the pool (it was stale); it is then
    /// up to date once the frame has run.
    pub fn take_stale(&mut self) -> bool {
        let s = self.stale;
        if s {
            self.stale = false;
            self.computed += 1;
        }
        s
    }

    /// Adds the pass that computes the pool (frames where `take_stale`
    /// said so).
    pub fn add<'a>(
        &'a self,
        graph: &mut Graph<'a>,
        io: &FrameIo<'a>,
        pool: PoolForm,
        occluders: Option<&'a Occluders>,
    ) -> GpuResult<()> {
        let (pools, packed) = (pool.buffers, pool.packed);
        let lay = self.layout;
        if lay.slots == 0 || lay.lights == 0 {
            return Ok(());
        }
        debug_assert_eq!(lay.mesh, occluders.is_some());
        let p = self
            .pipelines
            .get(&(pools.clamp(1, 4), packed, lay.mesh))
            .expect("shadow pipeline before ShadowVolume::prepare");
        let r = io.residency;
        let c = Stages::Compute;
        let read = Access::StorageRead(c);
        let mut d = Decl::new();
        d.buffer_overwritten("ShadowOut", &self.pool, Access::StorageWrite(c))
            .buffer("Extinction", &self.extinction, read)
            .buffer("ShadowBricks", &self.bricks, read);
        Occluders::declare(&mut d, occluders, &self.no_occluders, read);
        d.uses_all(r.sampled_by(c, true));
        let set = p.set.get(&d.binds)?;
        let u = d.uses;
        let (frame_set, volume_set) = (io.frame_set, r.volume_set(io.slot));
        let gpu = io.gpu;
        let pipeline = &p.pipeline;
        graph.pass("shadow volume").step(&u, move |cmd| {
            pipeline.bind(cmd, &[frame_set, volume_set, &*set]);
            gpu.dispatch(cmd, lay.points.div_ceil(64), lay.slots, lay.lights);
        });
        Ok(())
    }

    pub fn memory(&self) -> Vec<(String, u64)> {
        [
            &self.pool,
            &self.index,
            &self.bricks,
            &self.extinction,
            &self.no_occluders,
        ]
        .iter()
        .map(|b| (b.name.clone(), b.size))
        .collect()
    }
}

impl Feature for ShadowVolume {
    fn prepare(&mut self, cx: &Prepare, board: &Board) -> GpuResult<()> {
        let sc = cx.scattering();
        let pool = cx.plan.pool;
        self.prepare(cx.gpu, cx.frame, sc, cx.residency, pool, board.occluders)?;
        self.compute = self.take_stale();
        Ok(())
    }
    fn uniforms(&self, u: &mut super::uniforms::FrameUniforms) {
        u.shadow = self.layout.uniform();
    }
    fn publish<'a>(&'a self, board: &mut Board<'a>) {
        board.light = Some((&self.index, &self.pool));
    }
    fn record<'a>(
        &'a self,
        graph: &mut Graph<'a>,
        io: &FrameIo<'a>,
        board: &Board<'a>,
    ) -> GpuResult<()> {
        if !self.compute {
            return Ok(());
        }
        let pool = io.plan.pool;
        self.add(graph, io, pool, board.occluders)
    }
    fn memory(&self) -> Vec<(String, u64)> {
        ShadowVolume::memory(self)
    }
    fn report(&self, m: &mut crate::residency::MemReport) {
        m.shadow_volume = Some(crate::residency::report::ShadowVolumeReport {
            cell: self.layout.cell,
            points_per_slot: self.layout.points,
            slots: self.layout.slots,
            lights: self.layout.lights,
            mesh_visibility: self.layout.mesh,
            pool_bytes: self.layout.pool_bytes(),
            computed: self.computed,
        });
    }
    fn describe(&self) -> Vec<String> {
        let lay = &self.layout;
        vec![format!(
            "shadow volume: {} slots x {}^3 points (every {} voxels) x {} light(s){} = {:.2} MiB, computed in the first frame and reused by camera moves",
            lay.slots,
            lay.edge,
            lay.cell,
            lay.lights,
            if lay.mesh {
                " x (optical depth, mesh visibility)"
            } else {
                ""
            },
            lay.pool_bytes() as f64 / (1 << 20) as f64
        )]
    }
}
