//! Bricking: the volume split into fixed-size bricks with aprons, per brick
//! min/max, and a multi-resolution pyramid (each level a 2x box-filtered
//! downsample, bricks of the same voxel size).
//!
//! Lecture: "Single-Pass Octree Ray-Casting" [Gobbetti et al. 2008], min-max
//! blocks. Conventions: level-l voxel i covers level-0 voxels
//! [2^l i, 2^l (i + 1)), so its centre sits at level-0 coordinate
//! 2^l (i + 1/2) - 1/2, i.e. x_l = (x_0 + 1/2) / 2^l - 1/2. Brick b of level l
//! holds the payload voxels [b B, (b + 1) B) of that level plus an apron of
//! A voxels on every side (clamped to the volume, as the sampler clamps),
//! so trilinear filtering (needs 1) and central-difference gradients of
//! trilinear samples (needs 2) never leave the brick: seamless borders.

use super::{DType, Volume, VoxelData};

/// Apron width in voxels: trilinear (1) + central differences over one
/// voxel (1). Tri-cubic B-spline filtering will need 3.
pub const DEFAULT_APRON: usize = 2;

/// Geometry of one pyramid level.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LevelInfo {
    /// Voxels per axis at this level.
    pub dims: [usize; 3],
    /// Bricks per axis at this level.
    pub grid: [usize; 3],
}

/// Brick size, apron and the level geometry of a volume.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct BrickLayout {
    /// Payload edge in voxels.
    pub brick: usize,
    pub apron: usize,
    pub levels: Vec<LevelInfo>,
}

impl BrickLayout {
    pub fn new(dims: [usize; 3], brick: usize, apron: usize) -> BrickLayout {
        assert!(
            brick >= 2 && brick.is_power_of_two(),
            "brick size {brick} must be a power of two >= 2"
        );
        let mut levels = Vec::new();
        let mut d = dims;
        loop {
            let grid = [
                d[0].div_ceil(brick),
                d[1].div_ceil(brick),
                d[2].div_ceil(brick),
            ];
            levels.push(LevelInfo { dims: d, grid });
            if grid == [1, 1, 1] {
                break;
            }
            d = [d[0].div_ceil(2), d[1].div_ceil(2), d[2].div_ceil(2)];
        }
        BrickLayout {
            brick,
            apron,
            levels,
        }
    }

    /// Edge of a brick slot (payload + aprons).
    pub fn slot_edge(&self) -> usize {
        self.brick + 2 * self.apron
    }

    pub fn slot_voxels(&self) -> usize {
        self.slot_edge().pow(3)
    }

    /// Bricks at `level`.
    pub fn brick_count(&self, level: usize) -> usize {
        let g = self.levels[level].grid;
        g[0] * g[1] * g[2]
    }

    /// Linear index of brick b in its level's grid (x fastest).
    pub fn brick_index(&self, level: usize, b: [usize; 3]) -> usize {
        let g = self.levels[level].grid;
        b[0] + g[0] * (b[1] + g[1] * b[2])
    }

    pub fn brick_coords(&self, level: usize, i: usize) -> [usize; 3] {
        let g = self.levels[level].grid;
        [i % g[0], (i / g[0]) % g[1], i / (g[0] * g[1])]
    }

    /// Total bricks over all levels.
    pub fn total_bricks(&self) -> usize {
        (0..self.levels.len()).map(|l| self.brick_count(l)).sum()
    }
}

/// Per-level voxel data of an in-memory volume (level 0 is the volume).
#[derive(Clone, Debug)]
pub struct Pyramid {
    pub layout: BrickLayout,
    pub levels: Vec<VoxelData>,
    /// Per level, per brick: (min, max) of the stored values over the brick
    /// including its apron (every value a sample inside the brick can see).
    pub min_max: Vec<Vec<(f64, f64)>>,
    /// Edge in voxels of the empty-space-skipping cells (divides the brick).
    pub cell: usize,
    /// Cells per axis over level 0.
    pub cell_grid: [usize; 3],
    /// Per level-0 cell: (min, max) over the cell plus one voxel on every
    /// side (what a trilinear sample inside the cell reads).
    pub cell_min_max: Vec<(f64, f64)>,
    /// Per level-0 cell: the slope bound of `BrickSource::cell_slopes`,
    /// computed on first use (the isosurface modes).
    pub cell_slope: std::sync::OnceLock<Vec<f64>>,
}

/// Calls `f` with the index of every cell (edge `c`, grid `g`) whose
/// extended range, [c k - 1, c (k + 1)] per axis (the cell and a one-voxel
/// border), holds voxel `v`.
fn cells_holding(v: [usize; 3], c: usize, g: [usize; 3], mut f: impl FnMut(usize)) {
    let span = |i: usize, n: usize| {
        let hi = (i + 1) / c;
        let lo = if i >= 1 { (i - 1) / c } else { 0 };
        lo.min(hi)..=hi.max(lo).min(n - 1)
    };
    for cz in span(v[2], g[2]) {
        for cy in span(v[1], g[1]) {
            for cx in span(v[0], g[0]) {
                f(cx + g[0] * (cy + g[1] * cz));
            }
        }
    }
}

/// Edge of the skipping cells: 8 voxels (or the brick, if smaller). Finer
/// than the bricks, so storage keeps the low apron overhead of large bricks
/// (32^3 + 2 x 2: 1.42x) while skipping has the granularity of small ones
/// (measured on bonsai, 512x512, step 0.5: 8^3 bricks 371 ms, 32^3 510 ms
/// per frame before cells).
pub const SKIP_CELL: usize = 8;

fn downsample(src: &VoxelData, d: [usize; 3], nd: [usize; 3]) -> VoxelData {
    let n = nd[0] * nd[1] * nd[2];
    let avg = |i: usize, j: usize, k: usize, get: &dyn Fn(usize) -> f64| -> f64 {
        let mut s = 0.0;
        for dz in 0..2 {
            for dy in 0..2 {
                for dx in 0..2 {
                    let x = (2 * i + dx).min(d[0] - 1);
                    let y = (2 * j + dy).min(d[1] - 1);
                    let z = (2 * k + dz).min(d[2] - 1);
                    s += get(x + d[0] * (y + d[1] * z));
                }
            }
        }
        s / 8.0
    };
    let get = |i: usize| src.get(i);
    let mut vals = Vec::with_capacity(n);
    for k in 0..nd[2] {
        for j in 0..nd[1] {
            for i in 0..nd[0] {
                vals.push(avg(i, j, k, &get));
            }
        }
    }
    match src {
        VoxelData::U8(_) => VoxelData::U8(vals.iter().map(|v| v.round() as u8).collect()),
        VoxelData::U16(_) => VoxelData::U16(vals.iter().map(|v| v.round() as u16).collect()),
        VoxelData::I16(_) => VoxelData::I16(vals.iter().map(|v| v.round() as i16).collect()),
        VoxelData::F32(_) => VoxelData::F32(vals.iter().map(|&v| v as f32).collect()),
    }
}

/// Where the residency gets bricks from: an in-memory pyramid, or a field
/// evaluated brick by brick (generated volumes never materialized whole).
pub trait BrickSource: Send + Sync {
    fn layout(&self) -> &BrickLayout;
    fn dtype(&self) -> DType;
    /// Per level-0 brick: (min, max) over the brick and its apron
    /// (conservative bounds are allowed: a brick may be kept active).
    fn brick_min_max(&self) -> &[(f64, f64)];
    /// Edge of the skipping cells in voxels.
    fn cell(&self) -> usize;
    fn cell_grid(&self) -> [usize; 3];
    /// Per level-0 cell: (min, max) over the cell and a one-voxel border.
    fn cell_min_max(&self) -> &[(f64, f64)];
    /// Stored value of level-l voxel (x, y, z) (indices within the level).
    fn voxel(&self, l: usize, x: usize, y: usize, z: usize) -> f64;
    /// Per level-0 cell, where known: the largest |difference| of two
    /// voxels adjacent along an axis among those a trilinear sample inside
    /// the cell reads, which bounds the field's partial derivatives there
    /// (|df/dx_i| <= s / spacing_i: within a voxel cell df/dx_i is a
    /// bilinear blend of its four x_i edge differences). `None`: the
    /// isosurface modes use the cell's value range, a looser bound.
    fn cell_slopes(&self) -> Option<&[f64]> {
        None
    }

    /// The slot contents of brick b at level l: slot_edge^3 voxels, x
    /// fastest, little-endian in `dtype`; voxels outside the volume repeat
    /// the edge voxel (clamp to edge).
    fn brick_bytes(&self, l: usize, b: [usize; 3], out: &mut Vec<u8>) {
        out.clear();
        let lay = self.layout();
        let s = lay.slot_edge() as isize;
        let (bs, a) = (lay.brick as isize, lay.apron as isize);
        let d = lay.levels[l].dims;
        let dtype = self.dtype();
        out.reserve((s * s * s) as usize * dtype.size());
        for z in 0..s {
            let gz = (b[2] as isize * bs - a + z).clamp(0, d[2] as isize - 1) as usize;
            for y in 0..s {
                let gy = (b[1] as isize * bs - a + y).clamp(0, d[1] as isize - 1) as usize;
                for x in 0..s {
                    let gx = (b[0] as isize * bs - a + x).clamp(0, d[0] as isize - 1) as usize;
                    let v = self.voxel(l, gx, gy, gz);
                    match dtype {
                        DType::U8 => out.push(v as u8),
                        DType::U16 => out.extend_from_slice(&(v as u16).to_le_bytes()),
                        DType::I16 => out.extend_from_slice(&(v as i16).to_le_bytes()),
                        DType::F32 => out.extend_from_slice(&(v as f32).to_le_bytes()),
                    }
                }
            }
        }
    }

    /// Precomputed gradients of brick b at level l, for shading without six
    /// extra trilinear fetches per sample: per slot voxel (unclamped level
    /// index u), the central difference G(u) = (v(clamp(u+1)) -
    /// v(clamp(u-1))) / 2 per axis, in stored units per level voxel. Because
    /// a one-voxel shift moves the whole trilinear stencil, trilinear
    /// interpolation of G equals the central difference of the trilinear
    /// field over one voxel (the reference's gradient) exactly, up to the
    /// quantization of [`encode_gradients`] (one word per voxel; returns
    /// the slot's scale), slot_edge^3 voxels.
    fn gradient_bytes(&self, l: usize, b: [usize; 3], out: &mut Vec<u8>) -> f32 {
        out.clear();
        let lay = self.layout();
        let s = lay.slot_edge() as isize;
        let (bs, a) = (lay.brick as isize, lay.apron as isize);
        let d = lay.levels[l].dims;
        let at = |x: isize, y: isize, z: isize| -> f64 {
            let cx = x.clamp(0, d[0] as isize - 1) as usize;
            let cy = y.clamp(0, d[1] as isize - 1) as usize;
            let cz = z.clamp(0, d[2] as isize - 1) as usize;
            self.voxel(l, cx, cy, cz)
        };
        let n = (s * s * s) as usize;
        let mut g: Vec<[f64; 3]> = Vec::with_capacity(n);
        let mut scale = 0f64;
        for z in 0..s {
            let gz = b[2] as isize * bs - a + z;
            for y in 0..s {
                let gy = b[1] as isize * bs - a + y;
                for x in 0..s {
                    let gx = b[0] as isize * bs - a + x;
                    let v = [
                        0.5 * (at(gx + 1, gy, gz) - at(gx - 1, gy, gz)),
                        0.5 * (at(gx, gy + 1, gz) - at(gx, gy - 1, gz)),
                        0.5 * (at(gx, gy, gz + 1) - at(gx, gy, gz - 1)),
                    ];
                    scale = scale.max(v[0].abs()).max(v[1].abs()).max(v[2].abs());
                    g.push(v);
                }
            }
        }
        encode_gradients(&g, scale, out)
    }
}

/// Mantissa magnitude of the gradient encoding: components are 9-bit two's
/// complement in [-255, 255].
pub const GRADIENT_MANTISSA: f64 = 255.0;
/// Largest shared exponent (5 bits).
pub const GRADIENT_MAX_EXPONENT: i32 = 31;

/// Encodes a slot's gradients as one little-endian u32 per voxel, a shared
/// exponent format (`glsl/include/volume.glsl`, GRAD_VOXEL): bits 0-8, 9-17
/// and 18-26 hold x, y, z as 9-bit two's complement mantissas m, bits
/// 27-31 an exponent e, and a component is m * scale * 2^-e / 255 with
/// `scale` the slot's largest |component| (returned; `max_abs`, 1 if 0).
/// e is the largest exponent <= 31 with M 2^e <= scale, M the voxel's
/// largest |component|, so M 2^e > scale / 2 (below 2^-31 scale, e = 31):
/// the quantum scale 2^-e / 255 is < 2M / 255 and each component is off by
/// at most M / 255 (half a quantum), relative to the voxel's own gradient.
/// The previous format (i16 per component relative to the slot's scale,
/// 8 bytes per voxel) was off by up to scale / 65534: the same for voxels
/// with M = scale / 256, better above, far worse for the weak gradients of
/// a slot that also holds a strong edge. One word per voxel halves the
/// fetches and the gradient pool (measured in docs/vtk.md, "Where the time goes").
pub fn encode_gradients(g: &[[f64; 3]], max_abs: f64, out: &mut Vec<u8>) -> f32 {
    let scale = if max_abs > 0.0 && max_abs.is_finite() {
        max_abs
    } else {
        1.0
    };
    out.clear();
    out.reserve(g.len() * 4);
    for v in g {
        let m = v[0].abs().max(v[1].abs()).max(v[2].abs());
        let e = if m > 0.0 {
            // floor(log2(scale / m)), corrected for rounding in log2.
            let mut e = (scale / m)
                .log2()
                .floor()
                .clamp(0.0, GRADIENT_MAX_EXPONENT as f64) as i32;
            while e > 0 && m * f64::powi(2.0, e) > scale {
                e -= 1;
            }
            while e < GRADIENT_MAX_EXPONENT && m * f64::powi(2.0, e + 1) <= scale {
                e += 1;
            }
            e
        } else {
            GRADIENT_MAX_EXPONENT
        };
        let q = f64::powi(2.0, e) / scale * GRADIENT_MANTISSA;
        let mut w = (e as u32) << 27;
        for (i, c) in v.iter().enumerate() {
            let mi = (c * q).round().clamp(-GRADIENT_MANTISSA, GRADIENT_MANTISSA) as i32;
            w |= ((mi as u32) & 0x1ff) << (9 * i);
        }
        out.extend_from_slice(&w.to_le_bytes());
    }
    scale as f32
}

/// Decodes one voxel of [`encode_gradients`] (the shader's GRAD_VOXEL, in
/// f64), in units of the slot's scale.
pub fn decode_gradient(w: u32) -> [f64; 3] {
    let e = (w >> 27) as i32;
    let f = f64::powi(2.0, -e) / GRADIENT_MANTISSA;
    let c = |i: u32| (((w >> (9 * i)) & 0x1ff) as i32) << 23 >> 23;
    [c(0) as f64 * f, c(1) as f64 * f, c(2) as f64 * f]
}

impl BrickSource for Pyramid {
    fn layout(&self) -> &BrickLayout {
        &self.layout
    }
    fn dtype(&self) -> DType {
        self.levels[0].dtype()
    }
    fn brick_min_max(&self) -> &[(f64, f64)] {
        &self.min_max[0]
    }
    fn cell(&self) -> usize {
        self.cell
    }
    fn cell_grid(&self) -> [usize; 3] {
        self.cell_grid
    }
    fn cell_min_max(&self) -> &[(f64, f64)] {
        &self.cell_min_max
    }
    fn voxel(&self, l: usize, x: usize, y: usize, z: usize) -> f64 {
        let d = self.layout.levels[l].dims;
        self.levels[l].get(x + d[0] * (y + d[1] * z))
    }
    fn cell_slopes(&self) -> Option<&[f64]> {
        Some(self.cell_slope.get_or_init(|| self.cell_edge_differences()))
    }
    fn brick_bytes(&self, l: usize, b: [usize; 3], out: &mut Vec<u8>) {
        Pyramid::brick_bytes(self, l, b, out)
    }
}

impl Pyramid {
    /// Builds every level and the per-brick min/max of an in-memory volume.
    pub fn build(volume: &Volume, brick: usize, apron: usize) -> Pyramid {
        let layout = BrickLayout::new(volume.dims, brick, apron);
        let mut levels = vec![volume.data.clone()];
        for l in 1..layout.levels.len() {
            let prev = &levels[l - 1];
            let next = downsample(prev, layout.levels[l - 1].dims, layout.levels[l].dims);
            levels.push(next);
        }
        let cell = SKIP_CELL.min(brick);
        let d0 = layout.levels[0].dims;
        let cell_grid = [
            d0[0].div_ceil(cell),
            d0[1].div_ceil(cell),
            d0[2].div_ceil(cell),
        ];
        let mut p = Pyramid {
            layout,
            levels,
            min_max: Vec::new(),
            cell,
            cell_grid,
            cell_min_max: Vec::new(),
            cell_slope: std::sync::OnceLock::new(),
        };
        p.cell_min_max = p.cell_ranges();
        p.min_max = (0..p.layout.levels.len())
            .map(|l| {
                (0..p.layout.brick_count(l))
                    .map(|i| p.brick_range(l, p.layout.brick_coords(l, i)))
                    .collect()
            })
            .collect();
        p
    }

    /// Voxel range of brick b at level l including the apron, clamped.
    fn voxel_box(&self, l: usize, b: [usize; 3]) -> ([usize; 3], [usize; 3]) {
        let (bs, a) = (self.layout.brick as isize, self.layout.apron as isize);
        let d = self.layout.levels[l].dims;
        let mut lo = [0; 3];
        let mut hi = [0; 3];
        for ax in 0..3 {
            lo[ax] = (b[ax] as isize * bs - a).clamp(0, d[ax] as isize - 1) as usize;
            hi[ax] = ((b[ax] as isize + 1) * bs + a - 1).clamp(0, d[ax] as isize - 1) as usize;
        }
        (lo, hi)
    }

    /// Min/max of every level-0 cell (plus a one-voxel border), from
    /// per-slab z passes so each voxel is read a few times at most.
    fn cell_ranges(&self) -> Vec<(f64, f64)> {
        let (c, g) = (self.cell, self.cell_grid);
        let d = self.layout.levels[0].dims;
        let data = &self.levels[0];
        let mut out = vec![(f64::INFINITY, f64::NEG_INFINITY); g[0] * g[1] * g[2]];
        for z in 0..d[2] {
            for y in 0..d[1] {
                let row = d[0] * (y + d[1] * z);
                for x in 0..d[0] {
                    let v = data.get(row + x);
                    cells_holding([x, y, z], c, g, |i| {
                        let e = &mut out[i];
                        e.0 = e.0.min(v);
                        e.1 = e.1.max(v);
                    });
                }
            }
        }
        out
    }

    /// Per level-0 cell, the largest |v(x + e_a) - v(x)| over voxels x in
    /// the cell's extended range (the cell plus a one-voxel border, as in
    /// `cell_ranges`) and axes a: a superset of the edges the cell's
    /// trilinear samples read, so a valid bound.
    fn cell_edge_differences(&self) -> Vec<f64> {
        let (c, g) = (self.cell, self.cell_grid);
        let d = self.layout.levels[0].dims;
        let data = &self.levels[0];
        let at = |x: usize, y: usize, z: usize| data.get(x + d[0] * (y + d[1] * z));
        let mut out = vec![0f64; g[0] * g[1] * g[2]];
        for z in 0..d[2] {
            for y in 0..d[1] {
                for x in 0..d[0] {
                    let v = at(x, y, z);
                    let mut m = 0f64;
                    if x + 1 < d[0] {
                        m = m.max((at(x + 1, y, z) - v).abs());
                    }
                    if y + 1 < d[1] {
                        m = m.max((at(x, y + 1, z) - v).abs());
                    }
                    if z + 1 < d[2] {
                        m = m.max((at(x, y, z + 1) - v).abs());
                    }
                    if m > 0.0 {
                        cells_holding([x, y, z], c, g, |i| out[i] = out[i].max(m));
                    }
                }
            }
        }
        out
    }

    fn brick_range(&self, l: usize, b: [usize; 3]) -> (f64, f64) {
        let (lo, hi) = self.voxel_box(l, b);
        let d = self.layout.levels[l].dims;
        let data = &self.levels[l];
        let (mut mn, mut mx) = (f64::INFINITY, f64::NEG_INFINITY);
        for z in lo[2]..=hi[2] {
            for y in lo[1]..=hi[1] {
                for x in lo[0]..=hi[0] {
                    let v = data.get(x + d[0] * (y + d[1] * z));
                    mn = mn.min(v);
                    mx = mx.max(v);
                }
            }
        }
        (mn, mx)
    }

    /// The slot contents of brick b at level l: slot_edge^3 voxels, x
    /// fastest, little-endian in the volume's type; voxels outside the
    /// volume repeat the edge voxel (clamp to edge).
    pub fn brick_bytes(&self, l: usize, b: [usize; 3], out: &mut Vec<u8>) {
        out.clear();
        let s = self.layout.slot_edge() as isize;
        let (bs, a) = (self.layout.brick as isize, self.layout.apron as isize);
        let d = self.layout.levels[l].dims;
        let data = &self.levels[l];
        let sz = data.dtype().size();
        out.reserve((s * s * s) as usize * sz);
        for z in 0..s {
            let gz = (b[2] as isize * bs - a + z).clamp(0, d[2] as isize - 1) as usize;
            for y in 0..s {
                let gy = (b[1] as isize * bs - a + y).clamp(0, d[1] as isize - 1) as usize;
                let row = d[0] * (gy + d[1] * gz);
                for x in 0..s {
                    let gx = (b[0] as isize * bs - a + x).clamp(0, d[0] as isize - 1) as usize;
                    let i = row + gx;
                    match data {
                        VoxelData::U8(v) => out.push(v[i]),
                        VoxelData::U16(v) => out.extend_from_slice(&v[i].to_le_bytes()),
                        VoxelData::I16(v) => out.extend_from_slice(&v[i].to_le_bytes()),
                        VoxelData::F32(v) => out.extend_from_slice(&v[i].to_le_bytes()),
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    #[test]
    fn gradient_encoding_is_within_half_a_quantum_of_each_voxel() {
        // The bound of encode_gradients: each component within M / 255 of
        // the input (M the voxel's largest |component|), signs kept, zero
        // exact, and gradients down to 2^-31 of the slot scale kept
        // relative to themselves; below that, within scale 2^-31 / 510.
        let scale = 1000.0;
        let mut g = vec![
            [scale, -scale, 0.0],
            [0.0, 0.0, 0.0],
            [-scale, 0.3, 1e-3],
            [1e-7, -2e-7, 3e-7],
            [scale * 2f64.powi(-31), 0.0, -1e-20],
            [1e-30, -1e-30, 0.0],
            [scale / 2.0, scale / 2.0 - 1e-9, 0.0],
        ];
        // A deterministic spread of magnitudes and directions.
        let mut x = 12345u64;
        for _ in 0..2000 {
            let mut c = [0.0; 3];
            for v in &mut c {
                x = x
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                let u = (x >> 11) as f64 / (1u64 << 53) as f64;
                *v = (u - 0.5) * 2.0;
            }
            x = x
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let mag = scale * 2f64.powf(-((x >> 40) as f64 / 16777216.0) * 40.0);
            g.push(c.map(|v| v * mag));
        }
        let mut out = Vec::new();
        let s = encode_gradients(&g, scale, &mut out) as f64;
        assert_eq!(s, scale);
        assert_eq!(out.len(), g.len() * 4);
        for (i, v) in g.iter().enumerate() {
            let w = u32::from_le_bytes(out[4 * i..4 * i + 4].try_into().unwrap());
            let d = decode_gradient(w).map(|c| c * s);
            let m = v[0].abs().max(v[1].abs()).max(v[2].abs());
            // Half a quantum, f64 rounding aside.
            let bound = (m / 255.0).max(scale * 2f64.powi(-31) / 510.0) * (1.0 + 1e-12);
            for k in 0..3 {
                let err = (d[k] - v[k]).abs();
                assert!(
                    err <= bound,
                    "voxel {i} {v:?}: component {k} decoded {} (error {err:e} > {bound:e})",
                    d[k]
                );
                if v[k].abs() > bound {
                    assert_eq!(d[k].signum(), v[k].signum(), "voxel {i}: sign of {k}");
                }
            }
        }
        assert_eq!(
            decode_gradient(u32::from_le_bytes(out[4..8].try_into().unwrap())),
            [0.0; 3]
        );
        // A zero or non-finite slot maximum encodes against scale 1.
        assert_eq!(encode_gradients(&[[0.0; 3]], 0.0, &mut out), 1.0);
    }

    #[test]
    fn layout_levels_end_in_one_brick() {
        let l = BrickLayout::new([100, 37, 9], 16, 2);
        assert_eq!(l.levels[0].grid, [7, 3, 1]);
        assert_eq!(l.levels.len(), 4);
        assert_eq!(
            l.levels[2],
            LevelInfo {
                dims: [25, 10, 3],
                grid: [2, 1, 1]
            }
        );
        assert_eq!(
            l.levels[3],
            LevelInfo {
                dims: [13, 5, 2],
                grid: [1, 1, 1]
            }
        );
        for w in l.levels.windows(2) {
            assert_eq!(w[1].dims[0], w[0].dims[0].div_ceil(2));
        }
    }

    /// A 20 x 9 x 17 volume of scrambled values, bricked by 16 (cells of 8).
    fn scrambled_20x9x17() -> (Volume, Pyramid) {
        let data: Vec<f32> = (0..20 * 9 * 17)
            .map(|i| ((i * 7919) % 1000) as f32)
            .collect();
        let v = Volume::new(Path::new("t"), [20, 9, 17], [1.0; 3], VoxelData::F32(data)).unwrap();
        let p = Pyramid::build(&v, 16, 2);
        (v, p)
    }

    #[test]
    fn cell_slopes_bound_the_edges_each_cell_reads() {
        // Against brute force: every edge (x, x + e_a) with x in a cell's
        // extended range [8 c - 1, 8 (c + 1)] counts for that cell, so the
        // bound covers every edge a trilinear sample inside the cell reads
        // (lower corner index 8 c - 1 ..= 8 (c + 1) - 1).
        let (v, p) = scrambled_20x9x17();
        let slopes = p.cell_slopes().unwrap();
        let g = p.cell_grid;
        for cz in 0..g[2] {
            for cy in 0..g[1] {
                for cx in 0..g[0] {
                    let r =
                        |c: usize, n: usize| (c * 8).saturating_sub(1)..((c + 1) * 8 + 1).min(n);
                    let mut m = 0f64;
                    for z in r(cz, 17) {
                        for y in r(cy, 9) {
                            for x in r(cx, 20) {
                                let a = v.voxel(x, y, z);
                                for (nx, ny, nz) in [(x + 1, y, z), (x, y + 1, z), (x, y, z + 1)] {
                                    if nx < 20 && ny < 9 && nz < 17 {
                                        m = m.max((v.voxel(nx, ny, nz) - a).abs());
                                    }
                                }
                            }
                        }
                    }
                    assert_eq!(
                        slopes[cx + g[0] * (cy + g[1] * cz)],
                        m,
                        "cell {cx} {cy} {cz}"
                    );
                }
            }
        }
    }

    #[test]
    fn cell_ranges_cover_the_cell_and_a_one_voxel_border() {
        let (v, p) = scrambled_20x9x17();
        assert_eq!(p.cell, 8);
        for cz in 0..p.cell_grid[2] {
            for cy in 0..p.cell_grid[1] {
                for cx in 0..p.cell_grid[0] {
                    let (mut mn, mut mx) = (f64::INFINITY, f64::NEG_INFINITY);
                    let r =
                        |c: usize, n: usize| (c * 8).saturating_sub(1)..((c + 1) * 8 + 1).min(n);
                    for z in r(cz, 17) {
                        for y in r(cy, 9) {
                            for x in r(cx, 20) {
                                let val = v.voxel(x, y, z);
                                mn = mn.min(val);
                                mx = mx.max(val);
                            }
                        }
                    }
                    assert_eq!(
                        p.cell_min_max[cx + p.cell_grid[0] * (cy + p.cell_grid[1] * cz)],
                        (mn, mx)
                    );
                }
            }
        }
    }

    #[test]
    fn brick_bytes_hold_payload_and_clamped_apron() {
        let dims = [5, 4, 3];
        let data: Vec<f32> = (0..60).map(|i| i as f32).collect();
        let v = Volume::new(Path::new("t"), dims, [1.0; 3], VoxelData::F32(data)).unwrap();
        let p = Pyramid::build(&v, 2, 1);
        let mut out = Vec::new();
        p.brick_bytes(0, [1, 0, 0], &mut out);
        let s = p.layout.slot_edge();
        assert_eq!(s, 4);
        let f: Vec<f32> = out
            .chunks(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect();
        // Slot (x, y, z) = level voxel (2 - 1 + x, -1 + y, -1 + z), clamped.
        let at = |x: usize, y: usize, z: usize| f[x + s * (y + s * z)];
        // Value x + 5 y + 20 z at level voxel (2, 0, 0).
        assert_eq!(at(1, 1, 1), 2.0);
        assert_eq!(at(0, 0, 0), 1.0); // x=1, y,z clamped to 0
        assert_eq!(at(3, 2, 2), (4 + 5 + 20) as f32);
        // min/max include the apron: brick [1,0,0] spans x 1..=4, y 0..=2, z 0..=2.
        assert_eq!(
            p.min_max[0][p.layout.brick_index(0, [1, 0, 0])],
            (1.0, (4 + 5 * 2 + 20 * 2) as f64)
        );
    }
}
