//! Deep shadow maps (lecture: "Deep Shadow Maps", "GPU Deep Shadow Maps
//! for Volumes", "DSM Compression", "GPU DSM Construction", "DSM Memory
//! Management"): `glsl/light/dsm_build.comp` builds, `glsl/include/dsm.glsl`
//! looks up. Exists only for frames whose scene asks for `[scattering]
//! shadows = "deep"`.
//!
//! Per light one map (a directional light: an orthographic plane fitted to
//! the active bricks' projection; a point light: six cube faces around it),
//! R x R texels in tiles of T x T. Each texel's ray from the light is
//! set up from the active bricks' faces rasterized into the face
//! (`setup.rs`), marched through the volume and its accumulated opacity
//! compressed on the fly into nodes (src/model/dsm.rs), NODES_PER_LAYER
//! per layer. Memory is
//! managed here, not by the driver: a node brick holds one layer of one
//! tile; the index table (the "second index texture") maps (tile, layer) to
//! its brick's slot in the node pool; bricks come from a slot pool
//! (`residency::slots::SlotPool`) within a byte budget. Construction goes
//! tile by tile and layer by layer: only tiles that see an active brick get
//! a first layer; after each layer a per-tile count (a workgroup atomic,
//! read back, or occlusion queries: `BuildOptions`) says how many texels
//! need another, and only those tiles get one. When the budget refuses a brick the map is rebuilt with epsilon
//! doubled (reported, never silent); rebuilt only when the lights, the TF,
//! the clip state, the residency or the meshes change: a camera move reuses
//! it.

mod setup;

use crate::model::dsm_layout::*;
use setup::no_attachments;

use super::feature::{Board, Feature, Prepare};
use super::FrameIo;
use crate::gpu::{
    binding, overwrites, uses, Access, BindingDecl, BindingKind as BK, Buffer, Decl, Gpu, GpuError,
    GpuResult, Graph, PassPipeline, SetLayout, Stages, Submission, Timestamps,
};
use crate::model::plan::PoolForm;
use crate::model::scatter::{Scattering, Shadows};
use crate::residency::slots::SlotPool;
use crate::residency::Residency;
use crate::shaders;
use ash::vk;
use glam::DVec3;
use gpu_allocator::MemoryLocation;
use std::collections::HashMap;
use std::sync::Arc;
use std::time::Instant;

/// Set 2 of `glsl/light/dsm_build.comp`.
pub const DSM_BUILD_BINDINGS: &[BindingDecl] = &[
    binding("Extinction", 0, BK::StorageBuffer),
    binding("DsmIndex", 1, BK::StorageBuffer),
    binding("DsmNodes", 2, BK::StorageBuffer),
    binding("DsmState", 3, BK::StorageBuffer),
    binding("DsmWork", 4, BK::StorageBuffer),
    binding("DsmNeed", 5, BK::StorageBuffer),
    binding("OccluderNodes", 6, BK::StorageBuffer),
    binding("OccluderTriangles", 7, BK::StorageBuffer),
    binding("DsmSetup", 8, BK::StorageBuffer),
];

/// Set 2 of `glsl/light/dsm_count.*` (the layer count by occlusion
/// queries).
pub const DSM_COUNT_BINDINGS: &[BindingDecl] = &[
    binding("DsmIndex", 0, BK::StorageBuffer),
    binding("DsmState", 1, BK::StorageBuffer),
];

/// How the map is built (the same map either way; for measuring).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BuildOptions {
    /// The light's rays start and end at the active bricks' faces
    /// (rasterized); false: the volume box and the clip region alone.
    pub ray_setup: bool,
    pub layer_count: LayerCount,
}

impl Default for BuildOptions {
    fn default() -> Self {
        BuildOptions {
            ray_setup: true,
            layer_count: LayerCount::Atomic,
        }
    }
}

/// Set 2 of `glsl/light/dsm_setup.*` (the light's ray setup).
pub const DSM_SETUP_BINDINGS: &[BindingDecl] = &[
    binding("Boxes", 0, BK::StorageBuffer),
    binding("DsmIndex", 1, BK::StorageBuffer),
    binding("DsmSetup", 2, BK::StorageBuffer),
];

/// Floats of a texel's state between layers.
const STATE_FLOATS: u64 = 9;

/// Set 2 of `glsl/light/dsm_indirect.comp`.
pub const DSM_INDIRECT_BINDINGS: &[BindingDecl] = &[
    binding("Extinction", 0, BK::StorageBuffer),
    binding("DsmIndex", 1, BK::StorageBuffer),
    binding("DsmNodes", 2, BK::StorageBuffer),
    binding("DsmTau", 3, BK::StorageBuffer),
    binding("TfTable", 4, BK::StorageBuffer),
];

pub struct DeepShadowMap {
    dtype_code: u32,
    frame_layout: Arc<SetLayout>,
    volume_layout: Arc<SetLayout>,
    /// By pool buffers, packing and mesh occlusion (one set 1 layout
    /// serves volumes with and without gradients).
    pipelines: HashMap<(u8, bool, bool), PassPipeline>,
    /// The indirect grid's pass, by the same key (never mesh occluders).
    indirect_pipelines: HashMap<(u8, bool, bool), PassPipeline>,
    /// The light's ray setup (made by the first build that uses it).
    setup_pipeline: Option<PassPipeline>,
    /// The layer count by occlusion queries (made when first used).
    count_pipeline: Option<PassPipeline>,
    /// How the next builds go.
    pub build: BuildOptions,
    /// Per face the texels' entries and exits (during a build only).
    setup: Buffer,
    /// Header, faces and the (tile, layer) -> slot table.
    pub index: Buffer,
    /// The node bricks: slot s holds T^2 texels x NODES_PER_LAYER x (z, V).
    pub nodes: Buffer,
    extinction: Buffer,
    no_occluders: Buffer,
    slots: SlotPool<(u32, u32)>,
    pub faces: Vec<Face>,
    key: Vec<u64>,
    pub stats: DsmStats,
}

/// Everything the map depends on, as bits (the shadow volume's key and
/// the map's own parameters).
fn key_of(
    f: &super::Frame,
    sc: &Scattering,
    residency: &Residency,
    occluders: Option<&super::light::Occluders>,
) -> Vec<u64> {
    let mut k = super::light::key_of(f, sc, residency, occluders);
    if let Shadows::Deep {
        epsilon,
        resolution,
        tile,
        step,
        budget,
    } = sc.shadows
    {
        k.extend([
            epsilon.to_bits(),
            resolution as u64,
            tile as u64,
            step.to_bits(),
            budget,
        ]);
    }
    // The indirect grid also depends on the albedo, the phase function's
    // forward fraction, the cone and the TF's colours.
    if let Some(cone) = sc.multiple {
        k.push(cone.to_bits());
        k.push(sc.phase.mean_cosine().to_bits());
        k.extend(sc.albedo.map(f64::to_bits));
        for p in &f.tf.points {
            k.extend(p.color.map(f64::to_bits));
        }
    }
    k
}

impl DeepShadowMap {
    pub fn new(
        gpu: &Gpu,
        dtype_code: u32,
        frame: &Arc<SetLayout>,
        volume: &Arc<SetLayout>,
    ) -> GpuResult<Self> {
        let small = |name: &str| super::light::placeholder(gpu, name);
        Ok(DeepShadowMap {
            dtype_code,
            frame_layout: frame.clone(),
            volume_layout: volume.clone(),
            pipelines: HashMap::new(),
            indirect_pipelines: HashMap::new(),
            setup_pipeline: None,
            count_pipeline: None,
            build: BuildOptions::default(),
            setup: small("dsm_no_ray_setup")?,
            index: small("dsm_index")?,
            nodes: small("dsm_nodes")?,
            extinction: small("dsm_extinction")?,
            no_occluders: super::light::placeholder(gpu, "dsm_no_occluders")?,
            slots: SlotPool::new(0),
            faces: Vec::new(),
            key: Vec::new(),
            stats: DsmStats::default(),
        })
    }

    /// Builds the map for frame `f` if what it depends on changed
    /// (synchronously: one submission per layer, each read back). The
    /// frame's uniforms and volume set must be written; `proxy`: the
    /// active bricks' boxes (the camera's ray setup's) and their count.
    #[allow(clippy::too_many_arguments)]
    pub fn ensure(
        &mut self,
        io: &FrameIo,
        f: &super::Frame,
        sc: &Scattering,
        pool: PoolForm,
        occluders: Option<&super::light::Occluders>,
        tf_table: &Buffer,
        proxy: (&Buffer, u32),
    ) -> GpuResult<bool> {
        let (pools, packed) = (pool.buffers, pool.packed);
        let Shadows::Deep {
            epsilon,
            resolution,
            tile,
            budget,
            ..
        } = sc.shadows
        else {
            unreachable!("DeepShadowMap::ensure without a deep shadow map")
        };
        let residency = io.residency;
        let mut key = key_of(f, sc, residency, occluders);
        key.extend([self.build.ray_setup as u64, self.build.layer_count as u64]);
        if key == self.key {
            return Ok(false);
        }
        let gpu = io.gpu;
        let pools = pools.clamp(1, 4);
        let mesh = occluders.is_some();
        super::light::light_pipeline(
            &mut self.pipelines,
            gpu,
            "deep shadow map",
            [
                shaders::LIGHT_DSM_BUILD_COMP,
                shaders::LIGHT_DSM_BUILD_COMP_POOL_SPLIT,
            ],
            DSM_BUILD_BINDINGS,
            [&self.frame_layout, &self.volume_layout],
            self.dtype_code,
            (pools, packed, mesh),
        )?;
        let started = Instant::now();
        self.extinction = super::light::extinction_table(gpu, f, "dsm_extinction")?;
        let boxes: Vec<[DVec3; 2]> = residency
            .active_bricks()
            .iter()
            .map(|&b| {
                let x = residency.brick_box(f.volume, b as usize);
                [
                    DVec3::new(x[0] as f64, x[1] as f64, x[2] as f64),
                    DVec3::new(x[4] as f64, x[5] as f64, x[6] as f64),
                ]
            })
            .collect();
        let faces = faces_for(sc, &boxes, resolution, tile);
        let per = resolution / tile;
        let tiles_total = faces.len() as u32 * per * per;
        // The tiles that see an active brick, in order.
        let mut built: Vec<u32> = Vec::new();
        for face in &faces {
            for (i, s) in tiles_seen(face, &boxes, resolution, tile)
                .iter()
                .enumerate()
            {
                if *s {
                    built.push(face.first_tile + i as u32);
                }
            }
        }
        let setup_started = Instant::now();
        let ray_setup = !built.is_empty() && self.ray_setup(io, &faces, tile, proxy)?;
        let setup_ms = setup_started.elapsed().as_secs_f64() * 1e3;
        let setup_bytes = if ray_setup { self.setup.size } else { 0 };
        let brick_bytes = (tile * tile * NODES_PER_LAYER * 8) as u64;
        let limit = gpu.limits().max_storage_buffer_range as u64;
        let budget_slots = (budget.min(limit) / brick_bytes) as usize;
        let mut eps = epsilon;
        let mut refused = 0u64;
        let mut passes = 0u32;
        let (table, layers, used) = loop {
            match self.build_once(
                io,
                &faces,
                &built,
                tiles_total,
                tile,
                eps,
                budget_slots,
                pool,
                occluders,
                ray_setup,
                &mut passes,
            )? {
                Ok(done) => break done,
                Err(r) => {
                    refused += r;
                    // Epsilon doubles up to the largest the scene accepts,
                    // 0.5 (from its smallest, 1e-5: at most 16 rebuilds).
                    if eps >= 0.5 {
                        return Err(GpuError::Limit(format!(
                            "the deep shadow map does not fit its budget ({:.3} MiB of node bricks) even with epsilon {eps}: raise --dsm-budget, lower dsm_resolution (now {resolution}) or raise dsm_epsilon",
                            (budget_slots as u64 * brick_bytes) as f64 / 1048576.0
                        )));
                    }
                    eps = (eps * 2.0).min(0.5);
                }
            }
        };
        // The ray setup's buffer exists only during the build.
        self.setup = super::light::placeholder(gpu, "dsm_no_ray_setup")?;
        // The multiple-scattering approximation's second maps (one per
        // directional light), after the node bricks in the pool.
        let mut grids: Vec<Grid> = Vec::new();
        let mut base = self.nodes.size / 4;
        if let Some(cone) = sc.multiple {
            for f0 in faces.iter().filter(|f| f.ortho) {
                let n = (resolution / 8).max(16);
                let scale = resolution as f64 / n as f64;
                let (u, v) = (f0.u * scale, f0.v * scale);
                let dl = u.length();
                let depth = boxes
                    .iter()
                    .flat_map(|b| {
                        (0..8).map(move |c| {
                            DVec3::new(
                                if c & 1 == 0 { b[0].x } else { b[1].x },
                                if c & 2 == 0 { b[0].y } else { b[1].y },
                                if c & 4 == 0 { b[0].z } else { b[1].z },
                            )
                        })
                    })
                    .map(|p| (p - f0.origin).dot(f0.w))
                    .fold(0.0, f64::max);
                let slices = ((depth / dl).ceil() as u32).clamp(1, 4096);
                let floats = 4 * n as u64 * n as u64 * slices as u64;
                grids.push(Grid {
                    light: f0.light,
                    origin: f0.origin,
                    u,
                    v,
                    w: f0.w,
                    n,
                    slices,
                    blur: cone.to_radians().tan(),
                    forward: 0.5 * (1.0 + sc.phase.mean_cosine()),
                    base: base as u32,
                    bytes: floats * 4,
                });
                base += floats;
            }
        }
        let grid_bytes: u64 = grids.iter().map(|g| g.bytes).sum();
        if grid_bytes > 0 {
            if self.nodes.size + grid_bytes > gpu.limits().max_storage_buffer_range as u64 {
                return Err(GpuError::Limit(format!(
                    "the deep shadow map's node bricks and its indirect light ({} grid(s), {:.1} MiB) need more than one storage buffer binds: lower dsm_resolution (now {resolution})",
                    grids.len(),
                    grid_bytes as f64 / 1048576.0
                )));
            }
            let usage = vk::BufferUsageFlags::STORAGE_BUFFER
                | vk::BufferUsageFlags::TRANSFER_SRC
                | vk::BufferUsageFlags::TRANSFER_DST;
            let both = Buffer::new(
                gpu,
                "dsm_nodes",
                self.nodes.size + grid_bytes,
                usage,
                MemoryLocation::GpuOnly,
            )?;
            copy(gpu, &self.nodes, &both, self.nodes.size, false)?;
            self.nodes = both;
        }
        // The final index: header, faces, grids, table.
        let words = header_words(&faces, tile, eps, &grids);
        let mut all = words;
        all.extend(&table);
        let bytes: Vec<u8> = all.iter().flat_map(|x| x.to_le_bytes()).collect();
        self.index = Buffer::upload(
            gpu,
            "dsm_index",
            &bytes,
            vk::BufferUsageFlags::STORAGE_BUFFER | vk::BufferUsageFlags::TRANSFER_SRC,
        )?;
        for (gi, g) in grids.iter().enumerate() {
            self.indirect(io, gi as u32, g, tf_table, pool)?;
        }
        let mut hist = vec![0u32; MAX_LAYERS as usize];
        for &n in &layers {
            if n > 0 {
                hist[n as usize - 1] += 1;
            }
        }
        while hist.len() > 1 && hist[hist.len() - 1] == 0 {
            hist.pop();
        }
        self.stats = DsmStats {
            lights: sc.lights.len(),
            faces: faces.len(),
            resolution,
            tile,
            nodes_per_layer: NODES_PER_LAYER,
            tiles: tiles_total,
            tiles_built: built.len() as u32,
            layer_histogram: hist,
            bricks_used: used as u32,
            bricks_free: (budget_slots - used) as u64,
            brick_bytes,
            budget_bytes: budget,
            refused,
            epsilon_asked: epsilon,
            epsilon: eps,
            node_bytes: self.nodes.size,
            index_bytes: self.index.size,
            layer_passes: passes,
            ray_setup,
            setup_ms,
            setup_bytes,
            layer_count: self.build.layer_count,
            build_ms: started.elapsed().as_secs_f64() * 1e3,
            builds: self.stats.builds + 1,
            indirect: grids,
        };
        self.faces = faces;
        self.key = key;
        Ok(true)
    }

    /// One build at `eps`: Ok((table, layers per built tile, bricks used)), or Err(the
    /// bricks the budget refused).
    #[allow(clippy::too_many_arguments)]
    fn build_once(
        &mut self,
        io: &FrameIo,
        faces: &[Face],
        built: &[u32],
        tiles_total: u32,
        tile: u32,
        eps: f64,
        budget_slots: usize,
        pool: PoolForm,
        occluders: Option<&super::light::Occluders>,
        ray_setup: bool,
        passes: &mut u32,
    ) -> GpuResult<Result<(Vec<u32>, Vec<u32>, usize), u64>> {
        let gpu = io.gpu;
        if self.build.layer_count == LayerCount::OcclusionQuery && self.count_pipeline.is_none() {
            self.count_pipeline = Some(PassPipeline::graphics(
                gpu,
                "deep shadow map layer count (occlusion queries)",
                shaders::LIGHT_DSM_COUNT_VERT,
                shaders::LIGHT_DSM_COUNT_FRAG,
                &[],
                DSM_COUNT_BINDINGS,
                &[],
                &no_attachments(),
            )?);
        }
        let storage = vk::BufferUsageFlags::STORAGE_BUFFER;
        let mut table = vec![u32::MAX; (tiles_total * MAX_LAYERS) as usize];
        let mut layers = vec![0u32; built.len()];
        self.slots.reset(budget_slots);
        let brick_floats = (tile * tile * NODES_PER_LAYER * 2) as u64;
        // The header (the build reads faces and epsilon from it, and
        // whether the ray setup's entries and exits are bound).
        let mut words = header_words(faces, tile, eps, &[]);
        words[11] = ray_setup as u32;
        let bytes: Vec<u8> = words.iter().flat_map(|x| x.to_le_bytes()).collect();
        self.index = Buffer::upload(gpu, "dsm_index", &bytes, storage)?;
        if built.is_empty() {
            self.nodes = Buffer::new(
                gpu,
                "dsm_nodes",
                4,
                storage | vk::BufferUsageFlags::TRANSFER_SRC,
                MemoryLocation::GpuOnly,
            )?;
            return Ok(Ok((table, layers, 0)));
        }
        let texels = (tile * tile) as u64;
        // The build keeps a state per texel of the tiles it builds: the
        // device's largest storage buffer bounds the resolution.
        let state_bytes = built.len() as u64 * texels * STATE_FLOATS * 4;
        let range = gpu.limits().max_storage_buffer_range as u64;
        if state_bytes > range {
            return Err(GpuError::Limit(format!(
                "dsm_resolution: the deep shadow map's build needs {:.0} MiB of per-texel state for its {} tiles of {tile}^2, more than this device's largest storage buffer ({:.0} MiB): lower dsm_resolution",
                state_bytes as f64 / 1048576.0,
                built.len(),
                range as f64 / 1048576.0
            )));
        }
        let state = Buffer::new(
            gpu,
            "dsm_state",
            built.len() as u64 * texels * STATE_FLOATS * 4,
            storage,
            MemoryLocation::GpuOnly,
        )?;
        let mut work = Buffer::new(
            gpu,
            "dsm_work",
            built.len() as u64 * 16,
            storage,
            MemoryLocation::CpuToGpu,
        )?;
        let need = Buffer::new(
            gpu,
            "dsm_need",
            built.len() as u64 * 4,
            storage,
            MemoryLocation::GpuToCpu,
        )?;
        let usage =
            storage | vk::BufferUsageFlags::TRANSFER_SRC | vk::BufferUsageFlags::TRANSFER_DST;
        let mut capacity = (built.len() as u64 * 2).min(budget_slots as u64).max(1);
        self.nodes = Buffer::new(
            gpu,
            "dsm_nodes",
            capacity * brick_floats * 4,
            usage,
            MemoryLocation::GpuOnly,
        )?;
        // One query per built tile, made once: each layer resets and uses
        // the first of them.
        let queries = match self.build.layer_count {
            LayerCount::Atomic => None,
            LayerCount::OcclusionQuery => {
                Some(crate::gpu::OcclusionQueries::new(gpu, built.len() as u32)?)
            }
        };
        let mut todo: Vec<usize> = (0..built.len()).collect();
        let mut next_slot = 0usize;
        for layer in 0..MAX_LAYERS {
            if todo.is_empty() {
                break;
            }
            // Bricks on demand: one per tile that needs this layer.
            let need_now = todo.len();
            if next_slot + need_now > budget_slots {
                return Ok(Err((next_slot + need_now - budget_slots) as u64));
            }
            if (next_slot + need_now) as u64 > capacity {
                let grown = ((next_slot + need_now) as u64)
                    .max(capacity * 2)
                    .min(budget_slots as u64);
                let bigger = Buffer::new(
                    gpu,
                    "dsm_nodes",
                    grown * brick_floats * 4,
                    usage,
                    MemoryLocation::GpuOnly,
                )?;
                copy(
                    gpu,
                    &self.nodes,
                    &bigger,
                    capacity * brick_floats * 4,
                    false,
                )?;
                self.nodes = bigger;
                capacity = grown;
            }
            let mut items: Vec<u32> = Vec::with_capacity(4 * todo.len());
            for &i in &todo {
                let slot = next_slot;
                next_slot += 1;
                self.slots.place(slot, (built[i], layer), true);
                table[(built[i] * MAX_LAYERS + layer) as usize] = slot as u32;
                layers[i] = layer + 1;
                items.extend([i as u32, built[i], layer, slot as u32]);
            }
            work.write(
                0,
                &items
                    .iter()
                    .flat_map(|x| x.to_le_bytes())
                    .collect::<Vec<u8>>(),
            )?;
            self.dispatch(
                io,
                &state,
                &work,
                &need,
                todo.len() as u32,
                pool,
                occluders,
                queries.as_ref().map(|q| (q, &todo[..], tile)),
            )?;
            *passes += 1;
            let counts: Vec<u64> = match &queries {
                None => need
                    .read()?
                    .chunks_exact(4)
                    .map(|c| u32::from_le_bytes(c.try_into().unwrap()) as u64)
                    .collect(),
                Some(q) => q.read(todo.len() as u32)?,
            };
            let mut next = Vec::new();
            for (w, &i) in todo.iter().enumerate() {
                if counts[w] > 0 {
                    next.push(i);
                }
            }
            todo = next;
        }
        if !todo.is_empty() {
            // Texels that need more than MAX_LAYERS layers: as a refusal.
            return Ok(Err(todo.len() as u64));
        }
        // Shrink the pool to the bricks used.
        let used = next_slot as u64;
        if used < capacity {
            let exact = Buffer::new(
                gpu,
                "dsm_nodes",
                used.max(1) * brick_floats * 4,
                usage,
                MemoryLocation::GpuOnly,
            )?;
            copy(gpu, &self.nodes, &exact, used * brick_floats * 4, false)?;
            self.nodes = exact;
        }
        Ok(Ok((table, layers, next_slot)))
    }

    #[allow(clippy::too_many_arguments)]
    fn dispatch(
        &self,
        io: &FrameIo,
        state: &Buffer,
        work: &Buffer,
        need: &Buffer,
        groups: u32,
        pool: PoolForm,
        occluders: Option<&super::light::Occluders>,
        queries: Option<(&crate::gpu::OcclusionQueries, &[usize], u32)>,
    ) -> GpuResult<()> {
        let (pools, packed) = (pool.buffers, pool.packed);
        if queries.is_some() && self.count_pipeline.is_none() {
            return Err(GpuError::Limit(
                "the deep shadow map's occlusion-query count pipeline was not made".into(),
            ));
        }
        let p = self
            .pipelines
            .get(&(pools, packed, occluders.is_some()))
            .expect("DSM pipeline before ensure");
        let c = Stages::Compute;
        let (read, write) = (Access::StorageRead(c), Access::StorageWrite(c));
        let mut d = Decl::new();
        d.buffer("DsmSetup", &self.setup, read)
            .buffer("Extinction", &self.extinction, read)
            .buffer("DsmIndex", &self.index, read)
            .buffer("DsmNodes", &self.nodes, write)
            .buffer("DsmState", state, write)
            .buffer("DsmWork", work, read)
            .buffer_overwritten("DsmNeed", need, write);
        super::light::Occluders::declare(&mut d, occluders, &self.no_occluders, read);
        let set = p.set.get(&d.binds)?;
        let mut u = d.uses;
        u.extend(io.residency.sampled_by(c, true));
        let (frame_set, volume_set) = (io.frame_set, io.residency.volume_set(io.slot));
        let gpu = io.gpu;
        let pipeline = &p.pipeline;
        let mut graph = Graph::new();
        let pass = graph.pass("deep shadow map layer");
        pass.step(&u, move |cmd| {
            pipeline.bind(cmd, &[frame_set, volume_set, &*set]);
            gpu.dispatch(cmd, groups, 1, 1);
        });
        match (queries, self.count_pipeline.as_ref()) {
            (Some((q, todo, tile)), Some(cp)) => {
                // The tiles' texels whose rays go on, by one occlusion
                // query per tile (each a T x T draw).
                let f = Access::StorageRead(Stages::Fragment);
                let mut cd = Decl::new();
                cd.buffer("DsmIndex", &self.index, f)
                    .buffer("DsmState", state, f);
                let cset = cp.set.get(&cd.binds)?;
                let cpipe = &cp.pipeline;
                pass.step(&cd.uses, move |cmd| {
                    q.reset(cmd);
                    gpu.begin_rendering(cmd, tile, tile, &[], None);
                    cpipe.bind(cmd, &[&*cset]);
                    for (w, &i) in todo.iter().enumerate() {
                        cpipe.push(cmd, [i as u32, 0, 0, 0]);
                        q.begin(cmd, w as u32);
                        gpu.draw(cmd, 3, 1, 0);
                        q.end(cmd, w as u32);
                    }
                    gpu.end_rendering(cmd);
                });
            }
            _ => {
                pass.step(&[uses(need, Access::HostRead)], |_| {});
            }
        }
        let mut ts = Timestamps::new(gpu, 1)?;
        graph.run(gpu, &mut ts, Submission::Once, "deep shadow map layer")?;
        Ok(())
    }

    /// Runs the indirect grid's slices (one dispatch each, in order).
    fn indirect(
        &mut self,
        io: &FrameIo,
        gi: u32,
        g: &Grid,
        tf_table: &Buffer,
        pool: PoolForm,
    ) -> GpuResult<()> {
        let (pools, packed) = (pool.buffers, pool.packed);
        let gpu = io.gpu;
        let p = super::light::light_pipeline(
            &mut self.indirect_pipelines,
            gpu,
            "deep shadow map indirect light",
            [
                shaders::LIGHT_DSM_INDIRECT_COMP,
                shaders::LIGHT_DSM_INDIRECT_COMP_POOL_SPLIT,
            ],
            DSM_INDIRECT_BINDINGS,
            [&self.frame_layout, &self.volume_layout],
            self.dtype_code,
            (pools, packed, false),
        )?;
        let tau = Buffer::new(
            gpu,
            "dsm_indirect_tau",
            g.n as u64 * g.n as u64 * 4,
            vk::BufferUsageFlags::STORAGE_BUFFER,
            MemoryLocation::GpuOnly,
        )?;
        let c = Stages::Compute;
        let (read, write) = (Access::StorageRead(c), Access::StorageWrite(c));
        let mut d = Decl::new();
        d.buffer("Extinction", &self.extinction, read)
            .buffer("DsmIndex", &self.index, read)
            .buffer("DsmNodes", &self.nodes, write)
            .buffer("DsmTau", &tau, write)
            .buffer("TfTable", tf_table, read);
        let set = p.set.get(&d.binds)?;
        let mut u = d.uses;
        u.extend(io.residency.sampled_by(c, true));
        let (frame_set, volume_set) = (io.frame_set, io.residency.volume_set(io.slot));
        let pipeline = &p.pipeline;
        let mut graph = Graph::new();
        let pass = graph.pass("deep shadow map indirect light");
        for k in 0..g.slices {
            let set = set.clone();
            pass.step(&u, move |cmd| {
                pipeline.bind(cmd, &[frame_set, volume_set, &*set]);
                pipeline.push(cmd, [k, gi, 0, 0]);
                gpu.dispatch_8x8(cmd, g.n, g.n);
            });
        }
        let mut ts = Timestamps::new(gpu, 1)?;
        graph.run(
            gpu,
            &mut ts,
            Submission::Once,
            "deep shadow map indirect light",
        )?;
        Ok(())
    }

    /// The index buffer's words and the node pool's floats, read back
    /// (tests, debugging; see `DsmData::texel_nodes`).
    pub fn read(&self, gpu: &Gpu) -> GpuResult<DsmData> {
        let read = |b: &Buffer| -> GpuResult<Vec<u8>> {
            let host = Buffer::new(
                gpu,
                "dsm readback",
                b.size,
                vk::BufferUsageFlags::TRANSFER_DST,
                MemoryLocation::GpuToCpu,
            )?;
            copy(gpu, b, &host, b.size, true)?;
            Ok(host.read()?.to_vec())
        };
        let words = read(&self.index)?;
        let nodes = read(&self.nodes)?;
        Ok(DsmData {
            index: words
                .chunks_exact(4)
                .map(|c| u32::from_le_bytes(c.try_into().unwrap()))
                .collect(),
            nodes: nodes
                .chunks_exact(4)
                .map(|c| f32::from_le_bytes(c.try_into().unwrap()))
                .collect(),
            faces: self.faces.clone(),
        })
    }

    pub fn memory(&self) -> Vec<(String, u64)> {
        [
            &self.nodes,
            &self.index,
            &self.extinction,
            &self.no_occluders,
        ]
        .iter()
        .map(|b| (b.name.clone(), b.size))
        .collect()
    }
}

/// Copies the first `bytes` of `src` into `dst` (growing or shrinking the
/// node pool; with `host`, a host-visible `dst` the CPU reads next).
fn copy(gpu: &Gpu, src: &Buffer, dst: &Buffer, bytes: u64, host: bool) -> GpuResult<()> {
    if bytes == 0 {
        return Ok(());
    }
    let mut graph = Graph::new();
    let (s, d) = (src.raw, dst.raw);
    let pass = graph.pass("deep shadow map pool copy");
    pass.step(
        &[
            uses(src, Access::TransferSrc),
            overwrites(dst, Access::TransferDst),
        ],
        move |cmd| {
            gpu.copy_buffer(
                cmd,
                s,
                d,
                &[vk::BufferCopy {
                    src_offset: 0,
                    dst_offset: 0,
                    size: bytes,
                }],
            )
        },
    );
    if host {
        pass.step(&[uses(dst, Access::HostRead)], |_| {});
    }
    let mut ts = Timestamps::new(gpu, 1)?;
    graph.run(gpu, &mut ts, Submission::Once, "deep shadow map pool copy")?;
    Ok(())
}

impl Feature for DeepShadowMap {
    fn prepare(&mut self, cx: &Prepare, _board: &Board) -> GpuResult<()> {
        self.build = cx.dsm_build;
        Ok(())
    }
    /// Built (layer by layer, synchronously) before the frame when what
    /// it depends on changed.
    fn before_frame(&mut self, cx: &Prepare, io: &FrameIo, board: &Board) -> GpuResult<()> {
        let sc = cx.scattering();
        let pool = cx.plan.pool;
        let proxy = board.proxy_boxes.expect("ray setup's boxes on the board");
        self.ensure(io, cx.frame, sc, pool, board.occluders, board.tf(), proxy)?;
        Ok(())
    }
    fn publish<'a>(&'a self, board: &mut Board<'a>) {
        board.dsm = Some((&self.index, &self.nodes));
        board.light = Some((&self.index, &self.nodes));
    }
    fn record<'a>(&'a self, _: &mut Graph<'a>, _: &FrameIo<'a>, _: &Board<'a>) -> GpuResult<()> {
        Ok(())
    }
    fn memory(&self) -> Vec<(String, u64)> {
        DeepShadowMap::memory(self)
    }
    fn report(&self, m: &mut crate::residency::MemReport) {
        m.deep_shadow_map = Some(self.stats.clone());
    }
    fn describe(&self) -> Vec<String> {
        let d = &self.stats;
        let mib = |b: u64| b as f64 / (1 << 20) as f64;
        let mut lines = vec![format!(
            "deep shadow map: {} face(s) of {}^2 texels, {} of {} tiles of {}^2 built, {} node bricks of {} nodes per texel ({:.2} layers per tile), epsilon {}{} = {:.2} MiB nodes + {:.2} MiB index, built in {:.1} ms over {} layer passes and reused by camera moves",
            d.faces,
            d.resolution,
            d.tiles_built,
            d.tiles,
            d.tile,
            d.bricks_used,
            d.nodes_per_layer,
            d.mean_layers(),
            d.epsilon,
            if d.epsilon > d.epsilon_asked {
                format!(
                    " (raised from {}: the budget refused {} bricks)",
                    d.epsilon_asked, d.refused
                )
            } else {
                String::new()
            },
            mib(d.node_bytes),
            mib(d.index_bytes),
            d.build_ms,
            d.layer_passes
        )];
        if d.ray_setup {
            lines.push(format!(
                "deep shadow map's light rays: from the active bricks' faces, rasterized into each face in {:.1} ms ({:.2} MiB during the build)",
                d.setup_ms,
                mib(d.setup_bytes)
            ));
        }
        for g in &d.indirect {
            lines.push(format!(
                "deep shadow map's indirect light (multiple scattering) of light {}: {}x{} texels x {} slices = {:.2} MiB in the node pool",
                g.light + 1,
                g.n,
                g.n,
                g.slices,
                mib(g.bytes)
            ));
        }
        lines
    }
}
