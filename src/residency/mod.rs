//! GPU-side bricks: the brick pool (fixed-size slots in one storage
//! buffer), the index texture (one entry per virtual brick of the finest
//! level: which pool slot and level represent it, or empty, or constant),
//! transfer-function classification from per-brick min/max, the proxy boxes
//! of the active bricks, and the memory report.
//!
//! Lecture: "Single-Pass Octree Ray-Casting" (index texture encodes the
//! active cut), "Moving Into The Volume (2)" (faces of active bricks). No
//! sparse residency: rtvg places every brick itself.
//!
//! The pool is a storage buffer rather than a 3D texture: on lavapipe buffer
//! loads with filtering by hand are faster than a sampled 3D image (423 vs
//! 451 ms for the same frame, see the project's lavapipe notes) and exact,
//! where lavapipe filters 8-bit textures with 8-bit weights. Its size is
//! bounded by maxStorageBufferRange (128 MiB on lavapipe) as well as by the
//! budget.

use crate::gpu::{Buffer, Gpu, GpuError, GpuResult};
use crate::render::{BlendMode, ValueMap};
use crate::tf::TransferFunction;
use crate::volume::brick::{BrickLayout, Pyramid};
use crate::volume::Volume;
use ash::vk;

pub mod report;
pub use report::MemReport;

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
pub fn max_opacity(tf: &TransferFunction, lo: f64, hi: f64) -> f64 {
    let mut m = tf.eval(lo).1.max(tf.eval(hi).1);
    for p in &tf.points {
        if p.value > lo && p.value < hi {
            m = m.max(p.opacity);
        }
    }
    m
}

/// Counts of a classification.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct Classification {
    pub bricks: usize,
    pub active: usize,
    pub empty: usize,
    pub constant: usize,
    pub resident: usize,
    /// Pyramid level the resident bricks use (0 = full resolution).
    pub level: usize,
}

/// Brick pool + index texture for one volume.
pub struct Residency {
    gpu: Gpu,
    pub pyramid: Pyramid,
    pub pool: Buffer,
    pub index: Buffer,
    pub index_values: Buffer,
    /// One u32 per skipping cell: 1 where a sample can be non-transparent.
    pub skip_grid: Buffer,
    pub slots: usize,
    /// Most slots the budget and the device allow.
    pub max_slots: usize,
    pub slot_bytes: usize,
    pub budget: u64,
    /// CPU copy of the index.
    pub entries: Vec<u32>,
    values: Vec<f32>,
    /// Which (level, brick) occupies each slot.
    slot_owner: Vec<Option<(usize, usize)>>,
    /// Active finest-level bricks as world boxes (min, max).
    pub boxes: Vec<[f32; 8]>,
    pub classification: Classification,
    pub uploaded_bytes: u64,
    pub last_upload_bytes: u64,
    classified_for: Option<(TransferFunction, ValueMap, BlendMode)>,
    /// Incremented by every classification that changed the index.
    pub generation: u64,
    /// Bricks evicted from the pool to make room.
    pub evictions: u64,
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

impl Residency {
    /// Bricks `volume` and creates the pool for at most `budget` bytes (also
    /// bounded by the device's storage-buffer range); nothing is uploaded
    /// until `classify`.
    pub fn new(gpu: &Gpu, volume: &Volume, brick: usize, budget: u64) -> GpuResult<Self> {
        let pyramid = Pyramid::build(volume, brick, crate::volume::brick::DEFAULT_APRON);
        let layout = &pyramid.layout;
        let slot_bytes = layout.slot_voxels() * volume.dtype().size();
        let range = gpu.limits().max_storage_buffer_range as u64;
        let cap = budget.min(range) / slot_bytes as u64;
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
        let slots = 1;
        let pool = Self::make_pool(gpu, slots, slot_bytes)?;
        let n = layout.brick_count(0);
        let index = Buffer::new(
            gpu,
            "index_texture",
            (n * 4) as u64,
            vk::BufferUsageFlags::STORAGE_BUFFER | vk::BufferUsageFlags::TRANSFER_DST,
            gpu_allocator::MemoryLocation::GpuOnly,
        )?;
        let index_values = Buffer::new(
            gpu,
            "index_constant_values",
            (n * 4) as u64,
            vk::BufferUsageFlags::STORAGE_BUFFER | vk::BufferUsageFlags::TRANSFER_DST,
            gpu_allocator::MemoryLocation::GpuOnly,
        )?;
        let cells = pyramid.cell_min_max.len();
        let skip_grid = Buffer::new(
            gpu,
            "skip_cells",
            (cells * 4) as u64,
            vk::BufferUsageFlags::STORAGE_BUFFER | vk::BufferUsageFlags::TRANSFER_DST,
            gpu_allocator::MemoryLocation::GpuOnly,
        )?;
        Ok(Residency {
            gpu: gpu.clone(),
            skip_grid,
            pool,
            index,
            index_values,
            slots,
            max_slots,
            slot_bytes,
            budget,
            entries: vec![ENTRY_EMPTY; n],
            values: vec![0.0; n],
            slot_owner: vec![None; slots],
            boxes: Vec::new(),
            classification: Classification::default(),
            uploaded_bytes: 0,
            last_upload_bytes: 0,
            classified_for: None,
            generation: 0,
            evictions: 0,
            pyramid,
        })
    }

    fn make_pool(gpu: &Gpu, slots: usize, slot_bytes: usize) -> GpuResult<Buffer> {
        Buffer::new(
            gpu,
            "brick_pool",
            (slots * slot_bytes) as u64,
            vk::BufferUsageFlags::STORAGE_BUFFER | vk::BufferUsageFlags::TRANSFER_DST,
            gpu_allocator::MemoryLocation::GpuOnly,
        )
    }

    pub fn layout(&self) -> &BrickLayout {
        &self.pyramid.layout
    }

    /// Classifies the finest bricks with the TF (from min/max, no file
    /// access), picks the finest pyramid level whose active bricks fit the
    /// pool, uploads missing bricks and rewrites the index. A no-op when the
    /// TF, value map and blend mode are unchanged.
    pub fn classify(
        &mut self,
        volume: &Volume,
        tf: &TransferFunction,
        vm: ValueMap,
        blend: BlendMode,
    ) -> GpuResult<()> {
        let key = (tf.clone(), vm, blend);
        if self.classified_for.as_ref() == Some(&key) {
            self.last_upload_bytes = 0;
            return Ok(());
        }
        let layout = self.pyramid.layout.clone();
        let n = layout.brick_count(0);
        let phys = |v: f64| vm.slope * v + vm.intercept;
        let mut active = vec![false; n];
        let mut constant = vec![None; n];
        for (i, &(mn, mx)) in self.pyramid.min_max[0].iter().enumerate() {
            let (a, b) = (phys(mn), phys(mx));
            let (lo, hi) = (a.min(b), a.max(b));
            // MIP takes the maximum along the ray before the TF: every brick
            // can hold it, so MIP skips nothing.
            active[i] = blend == BlendMode::Mip || max_opacity(tf, lo, hi) > 0.0;
            if mn == mx {
                constant[i] = Some(mn as f32);
            }
        }
        // The finest level at which the non-constant active bricks fit.
        let mut level = 0;
        let needed = |l: usize| -> Vec<usize> {
            let mut v: Vec<usize> = (0..n)
                .filter(|&i| active[i] && constant[i].is_none())
                .map(|i| {
                    let b = layout.brick_coords(0, i);
                    layout.brick_index(l, [b[0] >> l, b[1] >> l, b[2] >> l])
                })
                .collect();
            v.sort_unstable();
            v.dedup();
            v
        };
        let mut want = needed(0);
        while want.len() > self.max_slots && level + 1 < layout.levels.len() {
            level += 1;
            want = needed(level);
        }
        if want.len() > self.max_slots {
            return Err(GpuError::Limit(format!(
                "brick budget of {} slots cannot hold even the coarsest level's {} active bricks",
                self.max_slots,
                want.len()
            )));
        }
        if want.len() > self.slots {
            // Grow the pool to what this classification needs; its bricks
            // are uploaded again below.
            self.pool = Self::make_pool(&self.gpu, want.len(), self.slot_bytes)?;
            self.slots = want.len();
            self.slot_owner = vec![None; self.slots];
        }
        // Keep bricks already resident; place the rest in free slots.
        let mut slot_of = std::collections::HashMap::new();
        let mut free = Vec::new();
        for (s, owner) in self.slot_owner.iter_mut().enumerate() {
            match owner {
                Some((l, b)) if *l == level && want.binary_search(b).is_ok() => {
                    slot_of.insert(*b, s);
                }
                Some(_) => {
                    self.evictions += 1;
                    *owner = None;
                    free.push(s);
                }
                None => free.push(s),
            }
        }
        free.reverse();
        let mut uploads: Vec<(usize, usize)> = Vec::new();
        for &b in &want {
            if !slot_of.contains_key(&b) {
                let s = free
                    .pop()
                    .expect("free slot (checked against the pool size)");
                slot_of.insert(b, s);
                self.slot_owner[s] = Some((level, b));
                uploads.push((b, s));
            }
        }
        self.upload(level, &uploads)?;
        // Index and proxy boxes.
        let (lo, sp) = (volume.box_min(), volume.spacing);
        let dims = layout.levels[0].dims;
        let bs = layout.brick;
        self.boxes.clear();
        let mut c = Classification {
            bricks: n,
            level,
            resident: want.len(),
            ..Default::default()
        };
        for i in 0..n {
            let b = layout.brick_coords(0, i);
            self.entries[i] = if !active[i] {
                c.empty += 1;
                ENTRY_EMPTY
            } else if let Some(v) = constant[i] {
                c.constant += 1;
                self.values[i] = v;
                ENTRY_CONST
            } else {
                let cb = layout.brick_index(level, [b[0] >> level, b[1] >> level, b[2] >> level]);
                entry_resident(slot_of[&cb] as u32, level as u32)
            };
            if active[i] {
                c.active += 1;
            }
        }
        // Proxy boxes: runs of active bricks along x merge into one box, so
        // the ray setup rasterizes no faces between neighbours (measured on
        // bonsai with 8^3 bricks: 116 ms of ray setup with one box per brick).
        let g = layout.levels[0].grid;
        for z in 0..g[2] {
            for y in 0..g[1] {
                let mut x = 0;
                while x < g[0] {
                    if !active[layout.brick_index(0, [x, y, z])] {
                        x += 1;
                        continue;
                    }
                    let x0 = x;
                    while x < g[0] && active[layout.brick_index(0, [x, y, z])] {
                        x += 1;
                    }
                    let (b0, b1) = ([x0, y, z], [x, y + 1, z + 1]);
                    let mut bx = [0f32; 8];
                    for a in 0..3 {
                        bx[a] = (lo[a] + (b0[a] * bs) as f64 * sp[a]) as f32;
                        bx[4 + a] = (lo[a] + ((b1[a] * bs).min(dims[a])) as f64 * sp[a]) as f32;
                    }
                    self.boxes.push(bx);
                }
            }
        }
        let eb: Vec<u8> = self.entries.iter().flat_map(|e| e.to_le_bytes()).collect();
        self.index.fill_from(&eb)?;
        let vb: Vec<u8> = self.values.iter().flat_map(|e| e.to_le_bytes()).collect();
        self.index_values.fill_from(&vb)?;
        let cells: Vec<u8> = self
            .pyramid
            .cell_min_max
            .iter()
            .flat_map(|&(mn, mx)| {
                let (a, b) = (phys(mn), phys(mx));
                let on = blend == BlendMode::Mip || max_opacity(tf, a.min(b), a.max(b)) > 0.0;
                (on as u32).to_le_bytes()
            })
            .collect();
        self.skip_grid.fill_from(&cells)?;
        self.classification = c;
        self.classified_for = Some(key);
        self.generation += 1;
        Ok(())
    }

    /// Copies bricks (level, brick index) into their slots through one
    /// staging buffer per batch of at most 64 MiB.
    fn upload(&mut self, level: usize, uploads: &[(usize, usize)]) -> GpuResult<()> {
        self.last_upload_bytes = 0;
        if uploads.is_empty() {
            return Ok(());
        }
        let per_batch = ((64usize << 20) / self.slot_bytes).max(1);
        let mut bytes = Vec::new();
        for batch in uploads.chunks(per_batch) {
            let mut staging = Buffer::new(
                &self.gpu,
                "brick_upload_staging",
                (batch.len() * self.slot_bytes) as u64,
                vk::BufferUsageFlags::TRANSFER_SRC,
                gpu_allocator::MemoryLocation::CpuToGpu,
            )?;
            let mut regions = Vec::new();
            for (k, &(b, s)) in batch.iter().enumerate() {
                let coords = self.pyramid.layout.brick_coords(level, b);
                self.pyramid.brick_bytes(level, coords, &mut bytes);
                staging.write(k * self.slot_bytes, &bytes)?;
                regions.push(vk::BufferCopy {
                    src_offset: (k * self.slot_bytes) as u64,
                    dst_offset: (s * self.slot_bytes) as u64,
                    size: self.slot_bytes as u64,
                });
            }
            let (src, dst) = (staging.raw, self.pool.raw);
            self.gpu.submit("brick upload", |cmd| unsafe {
                self.gpu.device.cmd_copy_buffer(cmd, src, dst, &regions);
            })?;
            let n = (batch.len() * self.slot_bytes) as u64;
            self.last_upload_bytes += n;
            self.uploaded_bytes += n;
        }
        Ok(())
    }

    /// (level, brick index) of each slot's brick, or None for a free slot.
    pub fn slot_owners(&self) -> impl Iterator<Item = Option<(usize, usize)>> + '_ {
        self.slot_owner.iter().copied()
    }

    /// Bytes held on the device, by name.
    pub fn memory(&self) -> Vec<(String, u64)> {
        vec![
            (self.pool.name.clone(), self.pool.size),
            (self.index.name.clone(), self.index.size),
            (self.index_values.name.clone(), self.index_values.size),
            (self.skip_grid.name.clone(), self.skip_grid.size),
        ]
    }
}
