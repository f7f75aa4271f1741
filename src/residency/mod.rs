//! GPU-side bricks: the brick pool (fixed-size slots in up to four storage
//! buffers), the index texture (one entry per virtual brick of the finest
//! level: which pool slot and level represent it, or empty, or constant),
//! transfer-function classification from per-brick min/max, the proxy boxes
//! of the active bricks, and the memory report.
//!
//! Lecture: "Single-Pass Octree Ray-Casting" (index texture encodes the
//! active cut), "Moving Into The Volume (2)" (faces of active bricks). No
//! sparse residency: rtvg places every brick itself.
//!
//! The pool is a storage buffer rather than a 3D texture, filtered by hand
//! with exact weights: lavapipe's sampler filters 8-bit textures with 8-bit
//! weights (up to 0.030 of difference in the image), for 3-7% of speed
//! (`rtvg bench-storage`; figures in glsl/include/volume.glsl). One
//! binding holds at most maxStorageBufferRange bytes (128 MiB on
//! lavapipe): a larger pool spans up to `MAX_POOL_BINDINGS` buffers, slot s
//! in buffer s / slots_per_buffer. The first is bound; the shaders reach
//! the others through their device addresses (`PoolAddresses`, in each
//! shader's `POOL_SPLIT` variant, a `#define` compiled as its own module;
//! one buffer, the usual case, runs the variant without that code).

use crate::gpu::{
    binding, Bind, BindingDecl, BindingKind as BK, Buffer, DescriptorSet, Gpu, GpuError, GpuResult,
    SetLayout, SET_VOLUME,
};
use crate::model::{BlendMode, ClipState, ValueMap};
use crate::tf::TransferFunction;
use crate::volume::brick::{BrickLayout, BrickSource, Pyramid};
use crate::volume::Volume;
use ash::vk;
use glam::DVec3;

mod classify;
mod feedback;
pub mod plot;
pub mod report;
pub mod slots;
pub use report::{LightPathFrame, MemReport, PathFrame};
use slots::SlotPool;

/// Index entry of a virtual brick no sample needs (TF opacity zero over its
/// value range): rays skip it in one step.
pub const ENTRY_EMPTY: u32 = 0xFFFF_FFFF;
/// Flag of an entry whose brick holds one value (in `index_values`).
pub const ENTRY_CONST: u32 = 0x8000_0000;
const SLOT_BITS: u32 = 24;

/// Encodes a resident entry: pool slot and pyramid level.
pub fn entry_resident(slot: u32, level: u32) -> u32 {
    assert!(
        slot < (1 << SLOT_BITS) && level < 64,
        "index entry out of range"
    );
    slot | (level << SLOT_BITS)
}

/// Maximum TF opacity over data values [lo, hi] (piecewise linear: the
/// end points and the control points between them).
/// What a classification depends on.
#[derive(Clone, Debug, PartialEq)]
struct ClassifyKey {
    tf: TransferFunction,
    vm: ValueMap,
    blend: BlendMode,
    skipping: bool,
    iso: Vec<u64>,
    clip: ClipState,
}

/// How bricks and cells are classified.
#[derive(Clone, Copy, Debug)]
pub struct ClassifyMode<'a> {
    pub blend: BlendMode,
    /// Off: every brick in the clip region is active (the plain ray caster).
    pub skipping: bool,
    /// Isosurface value (data units) for `BlendMode::Iso`.
    pub iso_value: f64,
    /// The surfaces' values (data units) for `BlendMode::Hybrid`.
    pub iso_values: &'a [f64],
    pub clip: &'a ClipState,
}

/// The TF's largest opacity over [lo, hi] (`TransferFunction::max_opacity`).
pub fn max_opacity(tf: &TransferFunction, lo: f64, hi: f64) -> f64 {
    tf.max_opacity(lo, hi)
}

/// Counts of a classification.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct Classification {
    pub bricks: usize,
    pub active: usize,
    pub empty: usize,
    pub constant: usize,
    pub resident: usize,
    /// Finest pyramid level in use (0 = full resolution).
    pub level: usize,
    /// True when the active bricks do not all fit at level 0: the working
    /// set follows the ray caster's feedback (view-dependent levels, LRU).
    pub out_of_core: bool,
}

/// What one feedback update did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct FeedbackStats {
    /// (level, brick) pairs the last frame asked for.
    pub requested: usize,
    pub uploaded_bricks: usize,
    pub uploaded_bytes: u64,
    pub evicted: usize,
    /// Requested bricks still not resident after this update.
    pub missing: usize,
    /// Active bricks the occlusion queries found hidden behind opaque content.
    pub culled: usize,
    /// (level, brick) pairs the view asked for before coarsening to fit.
    pub wanted: usize,
    /// Pinned (always resident) bricks beside them.
    pub pinned: usize,
    /// Levels the requests were coarsened by to fit the pool (0: the view
    /// got the levels it asked for).
    pub coarsened: usize,
}

impl FeedbackStats {
    /// Nothing was missing and nothing moved: the image is final.
    pub fn converged(&self) -> bool {
        self.missing == 0 && self.uploaded_bricks == 0
    }
}

/// Set 1, the volume, as the ray caster reads it (`glsl/include/volume.glsl`,
/// `glsl/include/raycast.glsl`): written when residency replaces one of
/// these buffers, not per frame.
pub const VOLUME_BINDINGS: &[BindingDecl] = &[
    // The pool's first buffer is bound; the others are reached through
    // their device addresses (PoolAddresses, read with POOL_SPLIT in
    // glsl/include/volume.glsl): one module serves any number of buffers.
    binding("BrickPool", 0, BK::StorageBuffer),
    binding("PoolAddresses", 7, BK::StorageBuffer),
    binding("IndexTexture", 1, BK::StorageBuffer),
    binding("IndexValues", 2, BK::StorageBuffer),
    binding("SkipCells", 3, BK::StorageBuffer),
    // One layout with or without gradients: without them the brick
    // pool and the index values fill these (GRAD_POOL in volume.glsl
    // reads them).
    binding("GradientPool", 4, BK::StorageBuffer),
    binding("GradientScales", 5, BK::StorageBuffer),
    binding("BrickFeedback", 6, BK::StorageBuffer),
];

/// Bytes of one `PoolAddresses` block: the brick pool's and the gradient
/// pool's buffer addresses (4 + 4 u64) and the slot count (u32), padded.
const POOL_ADDRESSES_BYTES: usize = 8 * 8 + 16;

/// Most storage buffers one pool spans (bindings BrickPool, BrickPool1..3).
pub const MAX_POOL_BINDINGS: usize = 4;

/// Precomputed gradients (shading): a second pool with the same slots (and
/// the same split into buffers), 4 bytes per voxel (a shared-exponent
/// word, `crate::volume::brick::encode_gradients`), and one f32 scale per slot.
pub struct GradientPool {
    pub pool: Vec<Buffer>,
    pub scales: Buffer,
}

/// Brick pool + index texture for one volume.
pub struct Residency {
    gpu: Gpu,
    /// Where bricks come from (in-memory pyramid or a generated field).
    pub source: std::sync::Arc<dyn BrickSource>,
    /// The pool's buffers: slot s in `pool[s / slots_per_buffer]`.
    pub pool: Vec<Buffer>,
    pub slots_per_buffer: usize,
    /// Corner-packed slots (`glsl/include/volume.glsl`, PACKED): each voxel
    /// stored with its +x, +y, +x+y neighbours, 4 (u8) or 8 (16-bit) bytes
    /// per voxel, so a sample reads 2 or 4 words instead of 8 voxels.
    /// Chosen by `classify` when the working set fits the budget so.
    pub packed: bool,
    /// Whether `classify` may choose packed slots (`RendererOptions::packing`).
    pub allow_packing: bool,
    /// Bytes one pool binding may hold (maxStorageBufferRange, or less for
    /// tests: `RendererOptions::pool_binding_bytes`).
    pub pool_binding_bytes: u64,
    pub index: Buffer,
    pub index_values: Buffer,
    /// One u32 per skipping cell: 1 where a sample can be non-transparent.
    pub skip_grid: Buffer,
    /// Desired level per finest brick, written by the ray caster
    /// (atomicMin; u32::MAX = not visited) in out-of-core mode; one per
    /// frame in flight, read when that frame completes.
    pub feedback: Vec<Buffer>,
    /// Per frame in flight, for a pool of more than one buffer: the pools'
    /// buffer addresses and slot count (`PoolAddresses` in
    /// glsl/include/volume.glsl, read by the POOL_SPLIT variants), written
    /// when that frame's set 1 is made; none for a pool of one buffer.
    pub pool_addresses: Vec<Option<Buffer>>,
    pub slots: usize,
    /// Most slots the budget and the device allow.
    pub max_slots: usize,
    pub slot_bytes: usize,
    /// Precomputed gradients (shading): a second pool with the same slots,
    /// 4 bytes per voxel, and one f32 scale per slot.
    pub gradients: bool,
    pub gradient_pool: Option<GradientPool>,
    pub budget: u64,
    /// Bytes uploaded at most per feedback update (out-of-core mode).
    pub upload_limit: u64,
    /// The power of two f32 voxels are multiplied by on upload, bringing
    /// the largest |value| into [1, 2): the GPU flushes subnormals to zero
    /// and overflows on differences of values near 3e38, so a field of
    /// 1e-40 or 1e30 is uploaded as one near 1. Exact (a power of two);
    /// the TF mapping, iso value and zero-gradient threshold in the frame
    /// uniforms carry the same factor. 1 for integer voxel types.
    pub value_scale: f32,
    /// CPU copy of the index.
    pub entries: Vec<u32>,
    values: Vec<f32>,
    active: Vec<bool>,
    constant: Vec<Option<f32>>,
    /// Which (level, brick) occupies each slot, when it was last used, and
    /// whether it may be evicted.
    slot_pool: SlotPool<(usize, usize)>,
    /// Active finest-level bricks as world boxes (min, max).
    pub boxes: Vec<[f32; 8]>,
    pub classification: Classification,
    /// The largest bound on the difference of two adjacent voxels over
    /// every skipping cell (uploaded units; isosurface modes only, else
    /// 0): sphere tracing's Lipschitz bound.
    pub max_cell_slope: f64,
    pub uploaded_bytes: u64,
    pub last_upload_bytes: u64,
    classified_for: Option<ClassifyKey>,
    /// Incremented by every classification that changed the index.
    pub generation: u64,
    /// Set 1's layout, one for every variant (`VOLUME_BINDINGS`).
    volume_layout: std::sync::Arc<SetLayout>,
    /// Set 1 per frame in flight and the buffers it was written with.
    volume_sets: Vec<Option<(DescriptorSet, Vec<u64>)>>,
}

/// The power of two that brings the largest |value| of an f32 volume with
/// range `range` into [1, 2) (`Residency::value_scale`); 1 for other types
/// and for an all-zero volume.
pub fn value_scale(dtype: crate::volume::DType, range: (f64, f64)) -> f32 {
    let m = range.0.abs().max(range.1.abs());
    if dtype != crate::volume::DType::F32 || !(m > 0.0 && m.is_finite()) {
        return 1.0;
    }
    // 2^-floor(log2 m), computed from the exponent to stay exact.
    let e = m.log2().floor() as i32;
    (2f64).powi(-e.clamp(-126, 126)) as f32
}

/// A slot's voxels (`bytes`, S^3 little-endian values of `dtype`) in the
/// corner-packed layout: per voxel (x, y, z) the values at (x, y), (x+1, y),
/// (x, y+1), (x+1, y+1) of its z-plane, clamped at the slot's edge (never a
/// cell's base corner there): u8 one word of four bytes, u16/i16 two words
/// of two halves.
pub fn pack_corners(bytes: &[u8], s: usize, dtype: crate::volume::DType, out: &mut Vec<u8>) {
    use crate::volume::DType;
    out.clear();
    let at = |x: usize, y: usize, z: usize| x.min(s - 1) + s * (y.min(s - 1) + s * z);
    match dtype {
        DType::U8 => {
            out.reserve(4 * s * s * s);
            for z in 0..s {
                for y in 0..s {
                    for x in 0..s {
                        out.extend_from_slice(&[
                            bytes[at(x, y, z)],
                            bytes[at(x + 1, y, z)],
                            bytes[at(x, y + 1, z)],
                            bytes[at(x + 1, y + 1, z)],
                        ]);
                    }
                }
            }
        }
        DType::U16 | DType::I16 => {
            out.reserve(8 * s * s * s);
            let v = |i: usize| [bytes[2 * i], bytes[2 * i + 1]];
            for z in 0..s {
                for y in 0..s {
                    for x in 0..s {
                        for i in [
                            at(x, y, z),
                            at(x + 1, y, z),
                            at(x, y + 1, z),
                            at(x + 1, y + 1, z),
                        ] {
                            out.extend_from_slice(&v(i));
                        }
                    }
                }
            }
        }
        DType::F32 => out.extend_from_slice(bytes),
    }
}

fn scale_f32_words(bytes: &mut [u8], s: f32) {
    for w in bytes.chunks_exact_mut(4) {
        let v = f32::from_le_bytes([w[0], w[1], w[2], w[3]]) * s;
        w.copy_from_slice(&v.to_le_bytes());
    }
}

/// Picks the brick edge: 32, or the volume's largest dimension rounded up
/// to a power of two if smaller (at least 4). Measured on bonsai (512x512,
/// step 0.5, unshaded, lavapipe, skipping by 8^3 cells): bricks of 8 / 16 /
/// 32 took 316 / 313 / 335 ms per frame, but their slots cost 3.4x / 1.95x /
/// 1.42x the payload (apron 2): 32 keeps the pool small for 7% of speed.
pub fn default_brick_size(dims: [usize; 3]) -> usize {
    let m = dims.iter().cloned().max().unwrap_or(1).next_power_of_two();
    m.clamp(4, 32)
}

fn storage(
    gpu: &Gpu,
    name: &str,
    bytes: usize,
    location: gpu_allocator::MemoryLocation,
) -> GpuResult<Buffer> {
    Buffer::new(
        gpu,
        name,
        bytes as u64,
        vk::BufferUsageFlags::STORAGE_BUFFER | vk::BufferUsageFlags::TRANSFER_DST,
        location,
    )
}

/// A pool buffer: read by the shaders through its device address.
fn pool_storage(gpu: &Gpu, name: &str, bytes: usize) -> GpuResult<Buffer> {
    Buffer::new(
        gpu,
        name,
        bytes as u64,
        vk::BufferUsageFlags::STORAGE_BUFFER
            | vk::BufferUsageFlags::TRANSFER_DST
            | vk::BufferUsageFlags::SHADER_DEVICE_ADDRESS,
        gpu_allocator::MemoryLocation::GpuOnly,
    )
}

/// One frame slot's `PoolAddresses` block (host-written when its set is
/// made).
fn pool_addresses(gpu: &Gpu, frame: usize) -> GpuResult<Buffer> {
    let name = if frame == 0 {
        "pool_addresses".to_string()
    } else {
        format!("pool_addresses (frame {frame})")
    };
    storage(
        gpu,
        &name,
        POOL_ADDRESSES_BYTES,
        gpu_allocator::MemoryLocation::CpuToGpu,
    )
}

impl Residency {
    /// Bricks `volume` and creates the pool for at most `budget` bytes (also
    /// bounded by the device's storage-buffer range); nothing is uploaded
    /// until `classify`.
    /// Checks, before anything is allocated, that the per-brick and
    /// per-cell tables of `volume` bricked by `brick` fit: on the host
    /// (brick and cell min/max, the index and residency state: ~45 bytes
    /// per brick, 16 per 8^3 cell, within the memory limit, `RTVG_MAX_VOLUME_BYTES`)
    /// and on the device (index, constant values, feedback and skip cells,
    /// 4 bytes per brick or cell, each within maxStorageBufferRange). A
    /// virtual 65 536^3 volume would otherwise allocate 137 GB of cell
    /// tables before any error.
    fn check_tables(gpu: &Gpu, volume: &Volume, brick: usize, apron: usize) -> GpuResult<()> {
        let layout = crate::volume::brick::BrickLayout::new(volume.dims, brick, apron);
        let cell = crate::volume::brick::SKIP_CELL.min(brick);
        let bricks = layout.brick_count(0) as u64;
        let cells: u64 = volume
            .dims
            .iter()
            .map(|&d| d.div_ceil(cell) as u64)
            .product();
        let range = gpu.limits().max_storage_buffer_range as u64;
        let dims = volume.dims;
        let advice = [
            "use larger bricks (--brick-size) or a smaller volume",
            "its 8^3 skipping cells do not depend on the brick size: use a smaller volume or a device with a larger limit",
        ];
        for ((what, n), advice) in [("brick index", bricks), ("skip-cell grid", cells)]
            .into_iter()
            .zip(advice)
        {
            if n * 4 > range {
                return Err(GpuError::Limit(format!(
                    "a {}x{}x{} volume in bricks of {brick} needs a {what} of {n} entries ({} MiB), more than this device binds as one storage buffer ({} MiB, maxStorageBufferRange); {advice}",
                    dims[0], dims[1], dims[2], (n * 4) >> 20, range >> 20
                )));
            }
        }
        let host = bricks * 45 + cells * 16;
        let limit = crate::volume::memory_limit_bytes();
        if host > limit {
            return Err(GpuError::Limit(format!(
                "a {}x{}x{} volume in bricks of {brick} needs {:.1} GiB of brick and cell tables, more than the {:.1} GiB of memory available (RTVG_MAX_VOLUME_BYTES)",
                dims[0], dims[1], dims[2], host as f64 / (1u64 << 30) as f64, limit as f64 / (1u64 << 30) as f64
            )));
        }
        Ok(())
    }

    pub fn new(
        gpu: &Gpu,
        volume: &Volume,
        brick: usize,
        apron: usize,
        budget: u64,
        pool_binding_bytes: Option<u64>,
    ) -> GpuResult<Self> {
        let brick = volume.cache.as_ref().map_or(brick, |c| c.layout().brick);
        Self::check_tables(gpu, volume, brick, apron)?;
        let source: std::sync::Arc<dyn BrickSource> = match (&volume.cache, &volume.analytic) {
            // A cache keeps its own brick size: bricks are read from disk.
            (Some(c), _) => c.clone(),
            // A virtual generated volume has no voxels in memory: its bricks
            // are evaluated from the field when uploaded.
            (None, Some(g)) if volume.is_virtual() => std::sync::Arc::new(
                crate::volume::generate::GeneratedBricks::new(*g, brick, apron),
            ),
            _ => std::sync::Arc::new(Pyramid::build(volume, brick, apron)),
        };
        let layout = source.layout();
        let slot_bytes = layout.slot_voxels() * source.dtype().size();
        let device_range = gpu.limits().max_storage_buffer_range as u64;
        let range = pool_binding_bytes.unwrap_or(device_range).min(device_range);
        // Up to MAX_POOL_BINDINGS buffers of whole slots within the range.
        let per_binding = range / slot_bytes as u64;
        let cap = (slots::slots_for_budget(budget, slot_bytes) as u64)
            .min(per_binding * MAX_POOL_BINDINGS as u64);
        if cap == 0 {
            return Err(GpuError::Limit(format!(
                "brick budget {} bytes holds no {}^3 brick slot of {slot_bytes} bytes",
                budget.min(range),
                layout.slot_edge()
            )));
        }
        // No slot exists unless the scene uses it: the pool starts with one
        // slot and grows to what the classification needs, up to the cap.
        let max_slots = (cap as usize).min(layout.brick_count(0));
        let n = layout.brick_count(0);
        use gpu_allocator::MemoryLocation::{GpuOnly, GpuToCpu};
        let volume_layout = SetLayout::new(gpu, "volume", SET_VOLUME, VOLUME_BINDINGS)?;
        Ok(Residency {
            pool: vec![Self::make_pool(gpu, 0, 1, slot_bytes)?],
            slots_per_buffer: 1,
            packed: false,
            allow_packing: true,
            pool_binding_bytes: range,
            index: storage(gpu, "index_texture", n * 4, GpuOnly)?,
            index_values: storage(gpu, "index_constant_values", n * 4, GpuOnly)?,
            skip_grid: storage(gpu, "skip_cells", source.cell_min_max().len() * 4, GpuOnly)?,
            feedback: vec![storage(gpu, "brick_feedback", n * 4, GpuToCpu)?],
            pool_addresses: vec![None],
            gpu: gpu.clone(),
            slots: 1,
            max_slots,
            slot_bytes,
            gradients: false,
            gradient_pool: None,
            budget,
            upload_limit: 32 << 20,
            value_scale: value_scale(source.dtype(), volume.range),
            entries: vec![ENTRY_EMPTY; n],
            values: vec![0.0; n],
            active: vec![false; n],
            constant: vec![None; n],
            slot_pool: SlotPool::new(1),
            boxes: Vec::new(),
            classification: Classification::default(),
            max_cell_slope: 0.0,
            uploaded_bytes: 0,
            last_upload_bytes: 0,
            classified_for: None,
            generation: 0,
            volume_layout,
            volume_sets: vec![None],
            source,
        })
    }

    fn make_pool(gpu: &Gpu, b: usize, slots: usize, slot_bytes: usize) -> GpuResult<Buffer> {
        let name = if b == 0 {
            "brick_pool".to_string()
        } else {
            format!("brick_pool[{b}]")
        };
        pool_storage(gpu, &name, slots * slot_bytes)
    }

    /// Slots one pool buffer holds: whole slots within the binding range,
    /// for the brick pool and (with gradients) the gradient pool.
    fn slots_per_binding(&self) -> usize {
        self.slots_per_binding_for(self.slot_bytes).max(1)
    }

    /// Slots of `slot_bytes` (and their gradient slots when on) one pool
    /// buffer holds.
    fn slots_per_binding_for(&self, slot_bytes: usize) -> usize {
        let by = |b: usize| (self.pool_binding_bytes / b as u64) as usize;
        let mut n = by(slot_bytes);
        if self.gradients {
            n = n.min(by(self.gradient_slot_bytes()));
        }
        n
    }

    /// When the pool spans several buffers: how many, why, what it costs
    /// and the cheaper option, as one sentence for the user.
    pub fn pool_note(&self) -> Option<String> {
        let n = self.pool.len();
        if n < 2 {
            return None;
        }
        let mib = |b: u64| b as f64 / (1u64 << 20) as f64;
        let mut s = format!(
            "the brick pool spans {n} storage buffers ({:.0} MiB{}; one binding holds at most {:.0} MiB on this device): every sample picks its buffer, and the buffers past the first are read through device addresses, at a cost on lavapipe (measured on the engine CT shaded with precomputed gradients, step 1: +22% per frame with 2 buffers, +11% with 4)",
            mib(self.pool_bytes()),
            self.gradient_pool.as_ref().map_or(String::new(), |g| format!(
                " and {:.0} MiB of gradients",
                mib(g.pool.iter().map(|b| b.size).sum())
            )),
            mib(self.pool_binding_bytes)
        );
        if self.gradients {
            let plain = ((self.slots * self.slot_bytes) as u64).div_ceil(self.pool_binding_bytes);
            s += &format!(
                "; --gradients on-the-fly needs {plain} buffer(s) but computes every gradient from 6 extra fetches"
            );
        }
        Some(s)
    }

    /// Bytes of one slot in storage order (the voxels' own type).
    pub fn plain_slot_bytes(&self) -> usize {
        self.source.layout().slot_voxels() * self.source.dtype().size()
    }

    /// Bytes of one corner-packed slot, for the types that pack.
    pub fn packed_slot_bytes(&self) -> Option<usize> {
        use crate::volume::DType;
        let v = self.source.layout().slot_voxels();
        match self.source.dtype() {
            DType::U8 => Some(4 * v),
            DType::U16 | DType::I16 => Some(8 * v),
            DType::F32 => None,
        }
    }

    /// Most slots of `slot_bytes` (plus their gradient slots when on)
    /// that the budget and four pool bindings hold, and no more than the
    /// bricks there are.
    fn max_slots_for(&self, slot_bytes: usize) -> usize {
        let grad = if self.gradients {
            self.gradient_slot_bytes()
        } else {
            0
        };
        let by_range = self.slots_per_binding_for(slot_bytes) * MAX_POOL_BINDINGS;
        let by_budget = slots::slots_for_budget(self.budget, slot_bytes + grad);
        by_budget
            .min(by_range)
            .min(self.source.layout().brick_count(0))
    }

    /// Picks corner-packed slots when `want` level-0 bricks fit the budget
    /// packed (integer types), storage order otherwise; a change rebuilds
    /// the pool (everything is uploaded again).
    pub(crate) fn choose_packing(&mut self, want: usize) -> GpuResult<()> {
        let packed = self.allow_packing
            && self
                .packed_slot_bytes()
                .is_some_and(|pb| want <= self.max_slots_for(pb));
        if packed == self.packed {
            return Ok(());
        }
        self.packed = packed;
        self.slot_bytes = if packed {
            self.packed_slot_bytes().unwrap()
        } else {
            self.plain_slot_bytes()
        };
        self.max_slots = self.max_slots_for(self.slot_bytes).max(1);
        self.resize_pool(1)
    }

    /// Bytes held by the brick pool's buffers together.
    pub fn pool_bytes(&self) -> u64 {
        self.pool.iter().map(|b| b.size).sum()
    }

    /// Bytes of one gradient slot.
    /// When the view's requests were coarsened to fit (`st.coarsened > 0`):
    /// what it asked for, the budget that would have held it, and the
    /// cheaper option where there is one, as one sentence for the user.
    pub fn coarsening_note(&self, st: &FeedbackStats) -> Option<String> {
        if st.coarsened == 0 {
            return None;
        }
        // MiB rounded up, to two decimals below 10 MiB.
        let mib = |b: u64| {
            let m = b as f64 / (1u64 << 20) as f64;
            if m < 10.0 {
                format!("{:.2}", (m * 100.0).ceil() / 100.0)
            } else {
                format!("{:.0}", m.ceil())
            }
        };
        let grad = if self.gradients {
            self.gradient_slot_bytes() as u64
        } else {
            0
        };
        let per_slot = self.slot_bytes as u64 + grad;
        let need_slots = (st.wanted + st.pinned) as u64;
        let need = need_slots * per_slot;
        let range = self.pool_binding_bytes * MAX_POOL_BINDINGS as u64;
        let mut s = format!(
            "the view converged {} level(s) coarser than it asks for: it wants {} bricks, the pool holds {} within the {} MiB budget; --brick-budget {}MiB would hold them",
            st.coarsened,
            need_slots,
            self.slots,
            mib(self.budget),
            mib(need)
        );
        if need_slots * self.slot_bytes as u64 > range || (grad > 0 && need_slots * grad > range) {
            s += &format!(
                ", but the pool is limited to {MAX_POOL_BINDINGS} bindings of {} MiB on this device (maxStorageBufferRange), so no budget reaches it here",
                mib(self.pool_binding_bytes)
            );
        }
        if grad > 0 && need_slots * self.slot_bytes as u64 <= self.budget.min(range) {
            s +=
                "; --gradients on-the-fly (4 bytes per voxel less) fits them in the current budget";
        } else if grad > 0 {
            s += &format!(
                "; with --gradients on-the-fly {}MiB would",
                mib(need_slots * self.slot_bytes as u64)
            );
        }
        Some(s)
    }

    pub fn gradient_slot_bytes(&self) -> usize {
        self.source.layout().slot_voxels() * 4
    }

    /// Switches precomputed gradients on or off. The budget covers both
    /// pools, so this changes how many slots fit; the pool is rebuilt and
    /// the next `classify` uploads again.
    pub fn set_gradients(&mut self, on: bool) -> GpuResult<()> {
        if on == self.gradients {
            return Ok(());
        }
        self.gradients = on;
        let cap = self.max_slots_for(self.slot_bytes);
        if cap == 0 {
            let per_slot = self.slot_bytes + if on { self.gradient_slot_bytes() } else { 0 };
            return Err(GpuError::Limit(format!(
                "brick budget {} bytes holds no brick slot with gradients ({per_slot} bytes)",
                self.budget
            )));
        }
        self.max_slots = cap;
        self.classified_for = None;
        self.resize_pool(1)
    }

    fn resize_pool(&mut self, slots: usize) -> GpuResult<()> {
        // Whole buffers of `per` slots, the last holding the rest: never an
        // empty buffer.
        let per = self.slots_per_binding();
        let buffers = slots.div_ceil(per);
        assert!(
            buffers <= MAX_POOL_BINDINGS,
            "pool of {slots} slots needs {buffers} buffers (max_slots caps it)"
        );
        let spb = if buffers == 1 { slots } else { per };
        let sizes: Vec<usize> = (0..buffers).map(|b| spb.min(slots - b * spb)).collect();
        self.pool = Vec::new();
        self.gradient_pool = None;
        for (b, &n) in sizes.iter().enumerate() {
            self.pool
                .push(Self::make_pool(&self.gpu, b, n, self.slot_bytes)?);
        }
        self.slots_per_buffer = spb;
        if self.gradients {
            let mut pool = Vec::new();
            for (b, &n) in sizes.iter().enumerate() {
                let name = if b == 0 {
                    "gradient_pool".to_string()
                } else {
                    format!("gradient_pool[{b}]")
                };
                pool.push(pool_storage(
                    &self.gpu,
                    &name,
                    n * self.gradient_slot_bytes(),
                )?);
            }
            self.gradient_pool = Some(GradientPool {
                pool,
                scales: storage(
                    &self.gpu,
                    "gradient_scales",
                    slots * 4,
                    gpu_allocator::MemoryLocation::CpuToGpu,
                )?,
            });
        }
        self.slots = slots;
        self.slot_pool.reset(slots);
        Ok(())
    }

    /// What a pass that samples the volume reads (set 1): the index, the
    /// constant bricks' values, every pool buffer and, with `cells`, the
    /// skipping cells, for the frame graph's barriers.
    pub fn sampled_by(&self, stages: crate::gpu::Stages, cells: bool) -> Vec<crate::gpu::Use<'_>> {
        use crate::gpu::{uses, Access};
        let mut u = vec![
            uses(&self.index, Access::StorageRead(stages)),
            uses(&self.index_values, Access::StorageRead(stages)),
        ];
        if cells {
            u.push(uses(&self.skip_grid, Access::StorageRead(stages)));
        }
        u.extend(
            self.pool
                .iter()
                .map(|b| uses(b, Access::StorageRead(stages))),
        );
        u
    }

    /// The active finest-level bricks (those whose samples can be
    /// non-transparent, constant ones included), by virtual index.
    pub fn active_bricks(&self) -> Vec<u32> {
        (0..self.active.len())
            .filter(|&i| self.active[i])
            .map(|i| i as u32)
            .collect()
    }

    pub fn layout(&self) -> &BrickLayout {
        self.source.layout()
    }

    /// Room for `n` frames in flight: one feedback buffer and one set 1
    /// each.
    pub fn set_frames_in_flight(&mut self, n: usize) -> GpuResult<()> {
        let n = n.max(1);
        let bricks = self.source.layout().brick_count(0);
        while self.feedback.len() < n {
            let name = format!("brick_feedback (frame {})", self.feedback.len());
            self.feedback.push(storage(
                &self.gpu,
                &name,
                bricks * 4,
                gpu_allocator::MemoryLocation::GpuToCpu,
            )?);
            self.pool_addresses.push(None);
            self.volume_sets.push(None);
        }
        self.feedback.truncate(n);
        self.pool_addresses.truncate(n);
        self.volume_sets.truncate(n);
        Ok(())
    }

    /// Frames in flight residency has room for.
    pub fn frames_in_flight(&self) -> usize {
        self.feedback.len()
    }

    /// The volume's descriptor set (set 1) of frame slot `slot`, made anew
    /// only when one of its buffers was replaced (pool resized, gradients
    /// switched).
    pub fn update_volume_set(&mut self, slot: usize) -> GpuResult<()> {
        let split = self.pool.len() > 1;
        if split && self.pool_addresses[slot].is_none() {
            self.pool_addresses[slot] = Some(pool_addresses(&self.gpu, slot)?);
        }
        // The set is made anew when a bound buffer or a pool buffer (whose
        // address the block holds) changed.
        let gradient_buffers = self.gradient_pool.as_ref().map_or(&[][..], |g| &g.pool[..]);
        let handles: Vec<u64> = self
            .volume_binds(slot)
            .iter()
            .map(|(_, b)| b.id)
            .chain(self.pool.iter().chain(gradient_buffers).map(|b| b.id))
            .collect();
        if self.volume_sets[slot].as_ref().map(|(_, h)| h) == Some(&handles) {
            return Ok(());
        }
        if split {
            let block = self.pool_address_block();
            // This frame slot's previous frame has completed (its fence),
            // so nothing reads the block being written.
            if let Some(b) = self.pool_addresses[slot].as_mut() {
                b.write(0, &block)?;
            }
        }
        // A new set rather than a rewrite: bindings left out must not keep
        // pointing at destroyed buffers.
        let set = DescriptorSet::new(&self.gpu, &self.volume_layout, "volume")?;
        let writes: Vec<(&str, Bind)> = self
            .volume_binds(slot)
            .iter()
            .map(|(n, b)| (*n, Bind::Buffer(b)))
            .collect();
        set.write(&writes);
        self.volume_sets[slot] = Some((set, handles));
        Ok(())
    }

    /// Set 1's buffers for frame slot `slot`. Bindings a volume has no
    /// buffer for hold one the set has anyway: without gradients the brick
    /// pool and the index values fill the gradient bindings, and without a
    /// split the index values fill `PoolAddresses` (only the POOL_SPLIT
    /// variants declare it).
    fn volume_binds(&self, slot: usize) -> [(&'static str, &Buffer); 8] {
        let g = self.gradient_pool.as_ref();
        let addresses = match &self.pool_addresses[slot] {
            Some(b) if self.pool.len() > 1 => b,
            _ => &self.index_values,
        };
        [
            ("BrickPool", &self.pool[0]),
            ("GradientPool", g.map_or(&self.pool[0], |g| &g.pool[0])),
            ("PoolAddresses", addresses),
            ("IndexTexture", &self.index),
            ("IndexValues", &self.index_values),
            ("SkipCells", &self.skip_grid),
            ("BrickFeedback", &self.feedback[slot]),
            (
                "GradientScales",
                g.map_or(&self.index_values, |g| &g.scales),
            ),
        ]
    }

    /// The `PoolAddresses` block: the brick and gradient pools' buffer
    /// addresses and the slot count. Entries past the pool's buffers
    /// repeat the first (never read: the shaders clamp the slot to the
    /// pool).
    fn pool_address_block(&self) -> [u8; POOL_ADDRESSES_BYTES] {
        let mut block = [0u8; POOL_ADDRESSES_BYTES];
        let gradient_buffers = self.gradient_pool.as_ref().map_or(&[][..], |g| &g.pool[..]);
        let addr = |bufs: &[Buffer], k: usize| {
            bufs.get(k)
                .or(bufs.first())
                .map_or(0, |b| b.device_address())
        };
        for k in 0..MAX_POOL_BINDINGS {
            block[8 * k..8 * k + 8].copy_from_slice(&addr(&self.pool, k).to_le_bytes());
            block[32 + 8 * k..40 + 8 * k].copy_from_slice(&addr(gradient_buffers, k).to_le_bytes());
        }
        block[64..68].copy_from_slice(&(self.slots as u32).to_le_bytes());
        block
    }

    /// Set 1's layout (one for every pool size, with or without
    /// gradients: `VOLUME_BINDINGS`).
    pub fn volume_layout(&self) -> &std::sync::Arc<SetLayout> {
        &self.volume_layout
    }

    /// Set 1 of frame slot `slot` as last made by `update_volume_set`.
    pub fn volume_set(&self, slot: usize) -> &DescriptorSet {
        &self.volume_sets[slot]
            .as_ref()
            .expect("Residency::volume_set before update_volume_set")
            .0
    }

    /// World box (min, max) of finest-level brick i.
    pub fn brick_box(&self, volume: &Volume, i: usize) -> [f32; 8] {
        let lay = self.source.layout();
        let b = lay.brick_coords(0, i);
        let (lo, sp, d) = (volume.box_min(), volume.spacing, lay.levels[0].dims);
        let mut bx = [0f32; 8];
        for a in 0..3 {
            bx[a] = (lo[a] + (b[a] * lay.brick) as f64 * sp[a]) as f32;
            bx[4 + a] = (lo[a] + (((b[a] + 1) * lay.brick).min(d[a])) as f64 * sp[a]) as f32;
        }
        bx
    }

    /// Bricks evicted from the pool so far (to make room or released).
    pub fn evictions(&self) -> u64 {
        self.slot_pool.evictions()
    }

    /// (level, brick index) of each slot's brick, or None for a free slot.
    pub fn slot_owners(&self) -> impl Iterator<Item = Option<(usize, usize)>> + '_ {
        self.slot_pool.owners()
    }

    /// Bytes held on the device, by name.
    pub fn memory(&self) -> Vec<(String, u64)> {
        let mut v: Vec<(String, u64)> =
            self.pool.iter().map(|b| (b.name.clone(), b.size)).collect();
        v.extend([
            (self.index.name.clone(), self.index.size),
            (self.index_values.name.clone(), self.index_values.size),
            (self.skip_grid.name.clone(), self.skip_grid.size),
        ]);
        v.extend(self.feedback.iter().map(|b| (b.name.clone(), b.size)));
        if let Some(g) = &self.gradient_pool {
            for b in g.pool.iter().chain([&g.scales]) {
                v.push((b.name.clone(), b.size));
            }
        }
        v
    }
}

/// Chessboard distance (in cells) from every cell to the nearest occupied
/// cell, 0 for occupied ones: a cell with distance d is the centre of a
/// (2d - 1)^3 block of empty cells, which a ray crosses in one step (space
/// leaping). Cells outside the grid count as empty. Exact for the
/// chessboard metric with the two-pass 3x3x3 chamfer; capped at 255.
pub fn empty_distance(occupied: &[bool], g: [usize; 3]) -> Vec<u32> {
    const CAP: u32 = 255;
    let idx = |x: usize, y: usize, z: usize| x + g[0] * (y + g[1] * z);
    let mut d: Vec<u32> = occupied.iter().map(|&o| if o { 0 } else { CAP }).collect();
    let pass = |d: &mut Vec<u32>, forward: bool| {
        let order = |n: usize, i: usize| if forward { i } else { n - 1 - i };
        for zi in 0..g[2] {
            let z = order(g[2], zi);
            for yi in 0..g[1] {
                let y = order(g[1], yi);
                for xi in 0..g[0] {
                    let x = order(g[0], xi);
                    let mut best = d[idx(x, y, z)];
                    if best == 0 {
                        continue;
                    }
                    for dz in -1i64..=1 {
                        for dy in -1i64..=1 {
                            for dx in -1i64..=1 {
                                // Only neighbours already visited in this pass.
                                let lin = dx + 3 * (dy + 3 * dz);
                                if (forward && lin >= 0) || (!forward && lin <= 0) {
                                    continue;
                                }
                                let (nx, ny, nz) = (x as i64 + dx, y as i64 + dy, z as i64 + dz);
                                if nx < 0
                                    || ny < 0
                                    || nz < 0
                                    || nx >= g[0] as i64
                                    || ny >= g[1] as i64
                                    || nz >= g[2] as i64
                                {
                                    continue;
                                }
                                let v = d[idx(nx as usize, ny as usize, nz as usize)];
                                best = best.min(v.saturating_add(1));
                            }
                        }
                    }
                    d[idx(x, y, z)] = best.min(CAP);
                }
            }
        }
    };
    pass(&mut d, true);
    pass(&mut d, false);
    d
}

fn v3(f: impl Fn(usize) -> f64) -> DVec3 {
    DVec3::new(f(0), f(1), f(2))
}

#[cfg(test)]
mod distance_tests {
    use super::empty_distance;

    #[test]
    fn empty_distance_is_the_chessboard_distance() {
        let g = [7, 5, 6];
        let n = g[0] * g[1] * g[2];
        let occ: Vec<bool> = (0..n).map(|i| (i * 7919 + 13) % 37 == 0).collect();
        let d = empty_distance(&occ, g);
        let at = |i: usize| [i % g[0], (i / g[0]) % g[1], i / (g[0] * g[1])];
        for i in 0..n {
            let a = at(i);
            let brute = (0..n)
                .filter(|&j| occ[j])
                .map(|j| {
                    let b = at(j);
                    (0..3).map(|k| a[k].abs_diff(b[k])).max().unwrap() as u32
                })
                .min()
                .unwrap_or(255)
                .min(255);
            assert_eq!(d[i], brute, "cell {a:?}");
        }
    }
}
