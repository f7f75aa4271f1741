//! The out-of-core step after a frame: the ray caster's feedback (and the
//! occlusion queries' verdict) decide which bricks to upload and which to
//! evict; uploads go through staging buffers, gradients beside them.

use super::*;

impl Residency {
    /// Out-of-core step after a frame: reads which (brick, level) the rays
    /// wanted, uploads missing bricks (coarse first, at most `upload_limit`
    /// bytes), evicting the least recently used unpinned bricks that the
    /// frame did not use, and rewrites the index.
    /// `visible`: per finest brick, the occlusion queries' verdict.
    /// `slot`: the frame slot whose feedback buffer holds the requests.
    pub fn update_from_feedback(
        &mut self,
        slot: usize,
        visible: Option<&[bool]>,
    ) -> GpuResult<FeedbackStats> {
        let mut st = FeedbackStats::default();
        if !self.classification.out_of_core {
            return Ok(st);
        }
        self.slot_pool.next_frame();
        let mut fb: Vec<u32> = self.feedback[slot]
            .read()?
            .chunks_exact(4)
            .map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect();
        if let Some(vis) = visible {
            // Hidden bricks are neither requested nor kept in preference to
            // visible ones: drop their requests and age their slots.
            let mut used_by_visible = vec![false; self.slots];
            for (i, e) in self.entries.iter().enumerate() {
                if vis[i] && *e != ENTRY_EMPTY && e & ENTRY_CONST == 0 {
                    used_by_visible[(e & ((1 << SLOT_BITS) - 1)) as usize] = true;
                }
            }
            for i in 0..self.entries.len() {
                let e = self.entries[i];
                if !vis[i] && self.active[i] && self.constant[i].is_none() {
                    st.culled += 1;
                    fb[i] = u32::MAX;
                    if e != ENTRY_EMPTY && e & ENTRY_CONST == 0 {
                        let s = (e & ((1 << SLOT_BITS) - 1)) as usize;
                        if !used_by_visible[s] && !self.slot_pool.is_pinned(s) {
                            self.slot_pool.age(s);
                        }
                    }
                }
            }
        }
        let top = self.source.layout().levels.len() - 1;
        let mut requested: Vec<(usize, usize)> = fb
            .iter()
            .enumerate()
            .filter(|&(i, &l)| l != u32::MAX && self.active[i] && self.constant[i].is_none())
            .map(|(i, &l)| {
                let l = (l as usize).min(top);
                (l, self.coarse(i, l))
            })
            .collect();
        requested.sort_unstable();
        requested.dedup();
        // More than the pool holds: coarsen the finest requests a level at a
        // time until the set fits beside the pinned bricks, so the view
        // converges at uniform quality within the budget.
        let pinned = self.slot_pool.pinned_count();
        let capacity = self.slots.saturating_sub(pinned).max(1);
        st.wanted = requested.len();
        st.pinned = pinned;
        while requested.len() > capacity {
            let finest = requested.iter().map(|r| r.0).min().unwrap_or(top);
            if finest >= top {
                break;
            }
            let lay = self.source.layout().clone();
            requested = requested
                .into_iter()
                .map(|(l, b)| {
                    if l == finest {
                        let c = lay.brick_coords(l, b);
                        (
                            l + 1,
                            lay.brick_index(l + 1, [c[0] >> 1, c[1] >> 1, c[2] >> 1]),
                        )
                    } else {
                        (l, b)
                    }
                })
                .collect();
            requested.sort_unstable();
            requested.dedup();
            st.coarsened += 1;
        }
        st.requested = requested.len();
        // Everything a ray reads this frame counts as used: the requested
        // bricks and the finer resident ones the index points at instead.
        for &(l, b) in &requested {
            if let Some(s) = self.slot_pool.slot_of(&(l, b)) {
                self.slot_pool.touch(s);
            }
        }
        for (i, &l) in fb.iter().enumerate() {
            if l != u32::MAX && self.entries[i] != ENTRY_EMPTY && self.entries[i] & ENTRY_CONST == 0
            {
                let s = (self.entries[i] & ((1 << SLOT_BITS) - 1)) as usize;
                if s < self.slots {
                    self.slot_pool.touch(s);
                }
            }
        }
        // Coarse levels first: each frame sharpens the whole view a little.
        let mut missing: Vec<(usize, usize)> = requested
            .iter()
            .copied()
            .filter(|k| !self.slot_pool.contains(k))
            .collect();
        missing.sort_by(|a, b| b.0.cmp(&a.0).then(a.1.cmp(&b.1)));
        let evictions_before = self.slot_pool.evictions();
        let mut uploads = Vec::new();
        let per_frame = (self.upload_limit / self.slot_bytes as u64).max(1) as usize;
        for &(l, b) in &missing {
            if uploads.len() >= per_frame {
                break;
            }
            let Some(s) = self.slot_pool.take_slot() else {
                break;
            };
            self.slot_pool.place(s, (l, b), false);
            uploads.push((l, b, s));
        }
        st.uploaded_bricks = uploads.len();
        st.missing = missing.len() - uploads.len();
        st.evicted = (self.slot_pool.evictions() - evictions_before) as usize;
        self.upload(&uploads)?;
        st.uploaded_bytes = self.last_upload_bytes;
        if !uploads.is_empty() {
            self.write_index()?;
        }
        Ok(st)
    }

    /// Copies bricks (level, brick index, slot) into the pool through one
    /// staging buffer per batch of at most 64 MiB.
    pub(super) fn upload(&mut self, uploads: &[(usize, usize, usize)]) -> GpuResult<()> {
        self.last_upload_bytes = 0;
        if uploads.is_empty() {
            return Ok(());
        }
        let per_batch = ((64usize << 20) / self.slot_bytes).max(1);
        let mut bytes = Vec::new();
        let mut packed = Vec::new();
        let (edge, dtype) = (self.source.layout().slot_edge(), self.source.dtype());
        let value_scale = self.value_scale;
        for batch in uploads.chunks(per_batch) {
            let mut staging = Buffer::new(
                &self.gpu,
                "brick_upload_staging",
                (batch.len() * self.slot_bytes) as u64,
                vk::BufferUsageFlags::TRANSFER_SRC,
                gpu_allocator::MemoryLocation::CpuToGpu,
            )?;
            // Regions per destination pool buffer.
            let spb = self.slots_per_buffer;
            let mut regions = vec![Vec::new(); self.pool.len()];
            for (k, &(l, b, s)) in batch.iter().enumerate() {
                let coords = self.source.layout().brick_coords(l, b);
                self.source.brick_bytes(l, coords, &mut bytes);
                if self.value_scale != 1.0 {
                    scale_f32_words(&mut bytes, self.value_scale);
                }
                if self.packed {
                    super::pack_corners(&bytes, edge, dtype, &mut packed);
                    staging.write(k * self.slot_bytes, &packed)?;
                } else {
                    staging.write(k * self.slot_bytes, &bytes)?;
                }
                regions[s / spb].push(vk::BufferCopy {
                    src_offset: (k * self.slot_bytes) as u64,
                    dst_offset: ((s % spb) * self.slot_bytes) as u64,
                    size: self.slot_bytes as u64,
                });
            }
            let src = staging.raw;
            let dsts: Vec<vk::Buffer> = self.pool.iter().map(|b| b.raw).collect();
            self.gpu.submit("brick upload", |cmd| {
                for (dst, r) in dsts.iter().zip(&regions) {
                    if !r.is_empty() {
                        self.gpu.copy_buffer(cmd, src, *dst, r);
                    }
                }
            })?;
            let mut n = (batch.len() * self.slot_bytes) as u64;
            let gb = self.gradient_slot_bytes();
            if let Some(g) = self.gradient_pool.as_mut() {
                let mut gstaging = Buffer::new(
                    &self.gpu,
                    "gradient_upload_staging",
                    (batch.len() * gb) as u64,
                    vk::BufferUsageFlags::TRANSFER_SRC,
                    gpu_allocator::MemoryLocation::CpuToGpu,
                )?;
                let mut gregions = vec![Vec::new(); g.pool.len()];
                for (k, &(l, b, s)) in batch.iter().enumerate() {
                    let coords = self.source.layout().brick_coords(l, b);
                    let scale = self.source.gradient_bytes(l, coords, &mut bytes) * value_scale;
                    gstaging.write(k * gb, &bytes)?;
                    g.scales.write(s * 4, &scale.to_le_bytes())?;
                    gregions[s / spb].push(vk::BufferCopy {
                        src_offset: (k * gb) as u64,
                        dst_offset: ((s % spb) * gb) as u64,
                        size: gb as u64,
                    });
                }
                let gsrc = gstaging.raw;
                let gdsts: Vec<vk::Buffer> = g.pool.iter().map(|b| b.raw).collect();
                self.gpu.submit("gradient upload", |cmd| {
                    for (dst, r) in gdsts.iter().zip(&gregions) {
                        if !r.is_empty() {
                            self.gpu.copy_buffer(cmd, gsrc, *dst, r);
                        }
                    }
                })?;
                n += (batch.len() * gb) as u64;
            }
            self.last_upload_bytes += n;
            self.uploaded_bytes += n;
        }
        Ok(())
    }
}
