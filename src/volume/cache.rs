//! The bricking cache (`.rtvgb`): every pyramid level as a raw array plus
//! the per-brick and per-cell min/max tables, written by `rtvg convert IN
//! OUT.rtvgb` in one streaming pass over the input (z slices in, memory
//! bounded by a few slices per level, not by the volume), and read brick by
//! brick when the renderer uploads (`CacheBricks`), so a volume far larger
//! than memory loads in milliseconds and renders out of core.
//!
//! Layout: the line `RTVGB001`, one line of JSON (`CacheHeader`), then at
//! the offsets it names: level arrays (x fastest, little-endian, the
//! volume's type), the brick table and the cell table ((min, max) f64 pairs).
//! Levels are the same 2x box-filtered pyramid `Pyramid::build` makes (same
//! rounding), so cached and in-memory bricks are byte-identical.

use super::brick::{BrickLayout, BrickSource, SKIP_CELL};
use super::{invalid, io_err, DType, VolumeResult};
use std::io::{Read, Seek, SeekFrom, Write};
use std::os::unix::fs::FileExt;
use std::path::Path;

const MAGIC: &str = "RTVGB001";

#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct CacheHeader {
    pub dims: [usize; 3],
    pub spacing: [f64; 3],
    pub dtype: DType,
    pub brick: usize,
    pub apron: usize,
    pub range: (f64, f64),
    /// Byte offset of each level's array.
    pub level_offsets: Vec<u64>,
    pub brick_table: u64,
    pub cell_table: u64,
    /// The source file's own rescale (slope, intercept) to data units
    /// (NIfTI scl_*, DICOM RescaleSlope/Intercept), kept so a converted CT
    /// stays in HU; absent in caches written before it existed.
    #[serde(default)]
    pub value_map: Option<(f64, f64)>,
    /// FNV-1a over the brick table's then the cell table's f64 words:
    /// damage that leaves every field valid (a zeroed table, every brick
    /// marked constant) is found when the cache is opened. Absent in
    /// caches written before it existed.
    #[serde(default)]
    pub table_checksum: Option<u64>,
}

/// FNV-1a over 64-bit words (the tables' f64 bits).
fn checksum<'a>(tables: impl IntoIterator<Item = &'a (f64, f64)>) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &(a, b) in tables {
        for w in [a.to_bits(), b.to_bits()] {
            h = (h ^ w).wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
    h
}

/// Min/max of the bricks (apron A) or cells (border 1) whose extended
/// ranges hold each streamed voxel.
struct RangeTable {
    edge: usize,
    pad: usize,
    grid: [usize; 3],
    mm: Vec<(f64, f64)>,
}

impl RangeTable {
    fn new(dims: [usize; 3], edge: usize, pad: usize) -> Self {
        let grid = [
            dims[0].div_ceil(edge),
            dims[1].div_ceil(edge),
            dims[2].div_ceil(edge),
        ];
        RangeTable {
            edge,
            pad,
            grid,
            mm: vec![(f64::INFINITY, f64::NEG_INFINITY); grid[0] * grid[1] * grid[2]],
        }
    }
    /// Blocks b with b*edge - pad <= i < (b+1)*edge + pad.
    fn span(&self, i: usize, axis: usize) -> (usize, usize) {
        let (e, p) = (self.edge, self.pad);
        // b e - p <= i <= (b + 1) e + p - 1
        let lo = if i + 1 > e + p {
            (i + 1 - e - p).div_ceil(e)
        } else {
            0
        };
        let hi = ((i + p) / e).min(self.grid[axis] - 1);
        (lo, hi)
    }
    fn slice(&mut self, z: usize, dims: [usize; 3], v: &[f64]) {
        let (z0, z1) = self.span(z, 2);
        for y in 0..dims[1] {
            let (y0, y1) = self.span(y, 1);
            for x in 0..dims[0] {
                let val = v[x + dims[0] * y];
                let (x0, x1) = self.span(x, 0);
                for bz in z0..=z1 {
                    for by in y0..=y1 {
                        for bx in x0..=x1 {
                            let e = &mut self.mm[bx + self.grid[0] * (by + self.grid[1] * bz)];
                            e.0 = e.0.min(val);
                            e.1 = e.1.max(val);
                        }
                    }
                }
            }
        }
    }
}

fn encode(dtype: DType, v: f64, out: &mut Vec<u8>) {
    match dtype {
        DType::U8 => out.push(v as u8),
        DType::U16 => out.extend_from_slice(&(v as u16).to_le_bytes()),
        DType::I16 => out.extend_from_slice(&(v as i16).to_le_bytes()),
        DType::F32 => out.extend_from_slice(&(v as f32).to_le_bytes()),
    }
}

fn round_to(dtype: DType, v: f64) -> f64 {
    match dtype {
        DType::F32 => v as f32 as f64,
        _ => v.round(),
    }
}

/// Streams z slices into the level arrays of the cache file.
struct LevelWriter {
    dims: [usize; 3],
    offset: u64,
    z: usize,
    pending: Option<Vec<f64>>,
}

/// Writes a cache from a stream of voxels (x fastest, then y, then z):
/// `next_slice` fills one z slice of `dims[0] * dims[1]` stored values and
/// returns false at the end. `progress(z)` reports slices done. Errors
/// about the voxels name `input` (the volume they came from), errors
/// writing name `path`.
#[allow(clippy::too_many_arguments)]
pub fn write_cache(
    input: &Path,
    path: &Path,
    dims: [usize; 3],
    spacing: [f64; 3],
    dtype: DType,
    brick: usize,
    apron: usize,
    value_map: Option<(f64, f64)>,
    next_slice: &mut dyn FnMut(&mut Vec<f64>) -> VolumeResult<bool>,
    progress: &dyn Fn(usize),
) -> VolumeResult<CacheHeader> {
    // What the cache's reader checks, checked before it is written (a
    // streamed source, e.g. a raw file's sidecar, is not checked whole).
    super::check_spacing(input, spacing)?;
    let layout = BrickLayout::new(dims, brick, apron);
    let f = std::fs::File::create(path).map_err(io_err(path))?;
    // Reserve room for the header line (rewritten at the end).
    let header_room = 4096u64;
    let mut offsets = Vec::new();
    let mut off = header_room;
    for l in &layout.levels {
        offsets.push(off);
        off += (l.dims[0] * l.dims[1] * l.dims[2] * dtype.size()) as u64;
    }
    let mut writers: Vec<LevelWriter> = layout
        .levels
        .iter()
        .zip(&offsets)
        .map(|(l, &o)| LevelWriter {
            dims: l.dims,
            offset: o,
            z: 0,
            pending: None,
        })
        .collect();
    let mut bricks = RangeTable::new(dims, brick, apron);
    let mut cells = RangeTable::new(dims, SKIP_CELL.min(brick), 1);
    let mut range = (f64::INFINITY, f64::NEG_INFINITY);
    let mut buf = Vec::new();
    let mut slice = Vec::new();
    // Pushes a slice into level l, cascading 2x downsamples to the coarser levels.
    fn push(
        f: &std::fs::File,
        path: &Path,
        writers: &mut [LevelWriter],
        l: usize,
        slice: Vec<f64>,
        dtype: DType,
        buf: &mut Vec<u8>,
    ) -> VolumeResult<()> {
        let w = &mut writers[l];
        if w.z >= w.dims[2] {
            return Ok(());
        }
        buf.clear();
        for &v in &slice {
            encode(dtype, v, buf);
        }
        let slice_bytes = (w.dims[0] * w.dims[1] * dtype.size()) as u64;
        f.write_all_at(buf, w.offset + w.z as u64 * slice_bytes)
            .map_err(io_err(path))?;
        w.z += 1;
        if l + 1 >= writers.len() {
            return Ok(());
        }
        let last = writers[l].z == writers[l].dims[2];
        let pending = writers[l].pending.take();
        let (a, b) = match pending {
            None if !last => {
                writers[l].pending = Some(slice);
                return Ok(());
            }
            None => (slice.clone(), slice),
            Some(p) => (p, slice),
        };
        let (d, nd) = (writers[l].dims, writers[l + 1].dims);
        let mut down = Vec::with_capacity(nd[0] * nd[1]);
        for j in 0..nd[1] {
            for i in 0..nd[0] {
                let mut s = 0.0;
                for src in [&a, &b] {
                    for dy in 0..2 {
                        for dx in 0..2 {
                            let x = (2 * i + dx).min(d[0] - 1);
                            let y = (2 * j + dy).min(d[1] - 1);
                            s += src[x + d[0] * y];
                        }
                    }
                }
                down.push(round_to(dtype, s / 8.0));
            }
        }
        push(f, path, writers, l + 1, down, dtype, buf)
    }
    for z in 0..dims[2] {
        if !next_slice(&mut slice)? {
            return Err(invalid(
                input,
                format!("the data ended after {z} of {} slices", dims[2]),
            ));
        }
        if slice.len() != dims[0] * dims[1] {
            return Err(invalid(input, "slice size mismatch"));
        }
        if let Some(i) = slice.iter().position(|v| !v.is_finite()) {
            return Err(invalid(
                input,
                format!(
                    "voxel ({}, {}, {z}) is {} (NaN or infinite voxels are not rendered)",
                    i % dims[0],
                    i / dims[0],
                    slice[i]
                ),
            ));
        }
        for &v in &slice {
            range.0 = range.0.min(v);
            range.1 = range.1.max(v);
        }
        bricks.slice(z, dims, &slice);
        cells.slice(z, dims, &slice);
        push(
            &f,
            path,
            &mut writers,
            0,
            std::mem::take(&mut slice),
            dtype,
            &mut buf,
        )?;
        progress(z + 1);
    }
    let table = |t: &RangeTable| -> Vec<u8> {
        t.mm.iter()
            .flat_map(|&(a, b)| a.to_le_bytes().into_iter().chain(b.to_le_bytes()))
            .collect()
    };
    let bt = table(&bricks);
    let ct = table(&cells);
    f.write_all_at(&bt, off).map_err(io_err(path))?;
    f.write_all_at(&ct, off + bt.len() as u64)
        .map_err(io_err(path))?;
    let header = CacheHeader {
        dims,
        spacing,
        dtype,
        brick,
        apron,
        range,
        level_offsets: offsets,
        brick_table: off,
        cell_table: off + bt.len() as u64,
        value_map,
        table_checksum: Some(checksum(bricks.mm.iter().chain(&cells.mm))),
    };
    let mut line = format!("{MAGIC}\n{}\n", serde_json::to_string(&header).unwrap());
    if line.len() as u64 > header_room {
        return Err(invalid(path, "cache header too long"));
    }
    while (line.len() as u64) < header_room {
        line.push(' ');
    }
    f.write_all_at(line.as_bytes(), 0).map_err(io_err(path))?;
    let mut f = f;
    f.flush().map_err(io_err(path))?;
    Ok(header)
}

/// Reads a cache's header.
pub fn read_header(path: &Path) -> VolumeResult<CacheHeader> {
    let f = super::open_regular(path)?;
    let mut r = std::io::BufReader::new(f);
    let magic = super::read_header_line(&mut r, path, "brick cache")?.unwrap_or_default();
    if magic.trim_end() != MAGIC {
        return Err(invalid(path, "not an rtvg brick cache (bad magic)"));
    }
    let json = super::read_header_line(&mut r, path, "brick cache")?.unwrap_or_default();
    let h: CacheHeader = serde_json::from_str(json.trim())
        .map_err(|e| invalid(path, format!("bad cache header: {e}")))?;
    let header_end = r.stream_position().map_err(io_err(path))?;
    let len = r.get_mut().seek(SeekFrom::End(0)).map_err(io_err(path))?;
    validate_header(path, &h, header_end, len)?;
    Ok(h)
}

/// Every header field of a cache against what it implies and the file's
/// size: a foreign or damaged file is an error naming the field, never a
/// panic, a huge allocation or a read past the end.
fn validate_header(path: &Path, h: &CacheHeader, header_end: u64, len: u64) -> VolumeResult<()> {
    super::check_dims_streamed(path, h.dims)?;
    super::check_spacing(path, h.spacing)?;
    if !(2..=256).contains(&h.brick) || !h.brick.is_power_of_two() {
        return Err(invalid(
            path,
            format!(
                "cache header: brick {} is not a power of two in 2..=256",
                h.brick
            ),
        ));
    }
    if h.apron > h.brick {
        return Err(invalid(
            path,
            format!(
                "cache header: apron {} exceeds the brick {}",
                h.apron, h.brick
            ),
        ));
    }
    if !(h.range.0.is_finite() && h.range.1.is_finite() && h.range.0 <= h.range.1) {
        return Err(invalid(
            path,
            format!(
                "cache header: value range {:?} is not finite and ordered",
                h.range
            ),
        ));
    }
    let lay = BrickLayout::new(h.dims, h.brick, h.apron);
    if h.level_offsets.len() != lay.levels.len() {
        return Err(invalid(
            path,
            format!(
                "cache header: {} level offsets, but dims {:?} in bricks of {} make {} levels",
                h.level_offsets.len(),
                h.dims,
                h.brick,
                lay.levels.len()
            ),
        ));
    }
    // Each table must lie inside the file after the header, in order and
    // without overlap: the levels' voxel arrays, then the brick and cell
    // min/max tables.
    let size = h.dtype.size() as u64;
    let mut spans: Vec<(String, u64, u64)> = lay
        .levels
        .iter()
        .zip(&h.level_offsets)
        .enumerate()
        .map(|(l, (info, &off))| {
            let n = info.dims.iter().map(|&d| d as u64).product::<u64>();
            (format!("level {l}"), off, n.saturating_mul(size))
        })
        .collect();
    let cells: u64 = h
        .dims
        .iter()
        .map(|d| d.div_ceil(SKIP_CELL.min(h.brick)) as u64)
        .product();
    spans.push((
        "brick table".into(),
        h.brick_table,
        lay.brick_count(0) as u64 * 16,
    ));
    spans.push(("cell table".into(), h.cell_table, cells * 16));
    let mut at = header_end;
    for (what, off, bytes) in spans {
        let end = off.checked_add(bytes);
        match end {
            Some(end) if off >= at && end <= len => at = end,
            _ => {
                return Err(invalid(
                    path,
                    format!(
                        "truncated or inconsistent cache: the {what} ({bytes} bytes at offset {off}) does not fit a file of {len} bytes after the data before it (ends at {at})"
                    ),
                ))
            }
        }
    }
    Ok(())
}

/// Bricks read from a cache file on demand.
#[derive(Debug)]
pub struct CacheBricks {
    file: std::fs::File,
    pub header: CacheHeader,
    layout: BrickLayout,
    cell: usize,
    cell_grid: [usize; 3],
    brick_mm: Vec<(f64, f64)>,
    cell_mm: Vec<(f64, f64)>,
}

impl CacheBricks {
    pub fn open(path: &Path) -> VolumeResult<CacheBricks> {
        let header = read_header(path)?;
        let mut file = super::open_regular(path)?;
        let layout = BrickLayout::new(header.dims, header.brick, header.apron);
        let cell = SKIP_CELL.min(header.brick);
        let d = header.dims;
        let cell_grid = [
            d[0].div_ceil(cell),
            d[1].div_ceil(cell),
            d[2].div_ceil(cell),
        ];
        let read_table =
            |file: &mut std::fs::File, off: u64, n: usize| -> VolumeResult<Vec<(f64, f64)>> {
                let mut b = vec![0u8; n * 16];
                file.seek(SeekFrom::Start(off)).map_err(io_err(path))?;
                file.read_exact(&mut b).map_err(io_err(path))?;
                Ok(b.chunks_exact(16)
                    .map(|c| {
                        let a = f64::from_le_bytes(c[0..8].try_into().unwrap());
                        let z = f64::from_le_bytes(c[8..16].try_into().unwrap());
                        (a, z)
                    })
                    .collect())
            };
        let brick_mm = read_table(&mut file, header.brick_table, layout.brick_count(0))?;
        let cell_mm = read_table(&mut file, header.cell_table, cell_grid.iter().product())?;
        for (what, t) in [("brick", &brick_mm), ("cell", &cell_mm)] {
            if let Some((i, r)) = t
                .iter()
                .enumerate()
                .find(|(_, (a, z))| !(a.is_finite() && z.is_finite() && a <= z))
            {
                return Err(invalid(
                    path,
                    format!("damaged cache: {what} {i} has the range {r:?}"),
                ));
            }
        }
        if let Some(want) = header.table_checksum {
            let got = checksum(brick_mm.iter().chain(&cell_mm));
            if got != want {
                return Err(invalid(
                    path,
                    format!("damaged cache: the brick and cell tables' checksum is {got:#018x}, the header says {want:#018x} (convert the volume again)"),
                ));
            }
        }
        // The bricks cover every voxel: their ranges span the header's.
        let lo = brick_mm.iter().map(|r| r.0).fold(f64::INFINITY, f64::min);
        let hi = brick_mm
            .iter()
            .map(|r| r.1)
            .fold(f64::NEG_INFINITY, f64::max);
        if (lo, hi) != header.range {
            return Err(invalid(
                path,
                format!(
                    "damaged cache: the brick table spans {lo}..{hi}, the header's range is {}..{} (convert the volume again)",
                    header.range.0, header.range.1
                ),
            ));
        }
        Ok(CacheBricks {
            file,
            header,
            layout,
            cell,
            cell_grid,
            brick_mm,
            cell_mm,
        })
    }

    /// Calls `f` with every full-resolution voxel value, reading the level-0
    /// array in chunks of 16 MiB (memory stays bounded).
    pub fn for_each_voxel(&self, mut f: impl FnMut(f64)) -> std::io::Result<()> {
        let sz = self.header.dtype.size();
        let d = self.layout.levels[0].dims;
        let total = (d[0] * d[1] * d[2] * sz) as u64;
        let off = self.header.level_offsets[0];
        let chunk = (16usize << 20) / sz * sz;
        let mut buf = vec![0u8; chunk];
        let mut at = 0u64;
        while at < total {
            let n = ((total - at) as usize).min(chunk);
            self.file.read_exact_at(&mut buf[..n], off + at)?;
            for c in buf[..n].chunks_exact(sz) {
                f(match self.header.dtype {
                    DType::U8 => c[0] as f64,
                    DType::U16 => u16::from_le_bytes([c[0], c[1]]) as f64,
                    DType::I16 => i16::from_le_bytes([c[0], c[1]]) as f64,
                    DType::F32 => f32::from_le_bytes([c[0], c[1], c[2], c[3]]) as f64,
                });
            }
            at += n as u64;
        }
        Ok(())
    }

    /// Level-l voxels of the box [lo, lo + n) (indices may lie outside the
    /// level: they clamp to the edge), as f64, x fastest.
    fn region(&self, l: usize, lo: [isize; 3], n: [usize; 3]) -> Vec<f64> {
        let d = self.layout.levels[l].dims;
        let sz = self.header.dtype.size();
        let off = self.header.level_offsets[l];
        let mut out = Vec::with_capacity(n[0] * n[1] * n[2]);
        // Rows of the clamped x range are read once each.
        let x0 = lo[0].clamp(0, d[0] as isize - 1) as usize;
        let x1 = (lo[0] + n[0] as isize - 1).clamp(0, d[0] as isize - 1) as usize;
        let mut row = vec![0u8; (x1 - x0 + 1) * sz];
        for z in 0..n[2] {
            let gz = (lo[2] + z as isize).clamp(0, d[2] as isize - 1) as usize;
            for y in 0..n[1] {
                let gy = (lo[1] + y as isize).clamp(0, d[1] as isize - 1) as usize;
                let start = off + (((gz * d[1] + gy) * d[0] + x0) * sz) as u64;
                if self.file.read_exact_at(&mut row, start).is_err() {
                    row.iter_mut().for_each(|b| *b = 0);
                }
                for x in 0..n[0] {
                    let gx = (lo[0] + x as isize).clamp(0, d[0] as isize - 1) as usize - x0;
                    let c = &row[gx * sz..gx * sz + sz];
                    out.push(match self.header.dtype {
                        DType::U8 => c[0] as f64,
                        DType::U16 => u16::from_le_bytes([c[0], c[1]]) as f64,
                        DType::I16 => i16::from_le_bytes([c[0], c[1]]) as f64,
                        DType::F32 => f32::from_le_bytes([c[0], c[1], c[2], c[3]]) as f64,
                    });
                }
            }
        }
        out
    }
}

impl BrickSource for CacheBricks {
    fn layout(&self) -> &BrickLayout {
        &self.layout
    }
    fn dtype(&self) -> DType {
        self.header.dtype
    }
    fn brick_min_max(&self) -> &[(f64, f64)] {
        &self.brick_mm
    }
    fn cell(&self) -> usize {
        self.cell
    }
    fn cell_grid(&self) -> [usize; 3] {
        self.cell_grid
    }
    fn cell_min_max(&self) -> &[(f64, f64)] {
        &self.cell_mm
    }
    fn voxel(&self, l: usize, x: usize, y: usize, z: usize) -> f64 {
        self.region(l, [x as isize, y as isize, z as isize], [1, 1, 1])[0]
    }
    fn brick_bytes(&self, l: usize, b: [usize; 3], out: &mut Vec<u8>) {
        let s = self.layout.slot_edge();
        let (bs, a) = (self.layout.brick as isize, self.layout.apron as isize);
        let lo = [
            b[0] as isize * bs - a,
            b[1] as isize * bs - a,
            b[2] as isize * bs - a,
        ];
        let v = self.region(l, lo, [s, s, s]);
        out.clear();
        for x in v {
            encode(self.header.dtype, x, out);
        }
    }
    fn gradient_bytes(&self, l: usize, b: [usize; 3], out: &mut Vec<u8>) -> f32 {
        // Read the slot plus one voxel on every side once, then difference.
        let s = self.layout.slot_edge();
        let (bs, a) = (self.layout.brick as isize, self.layout.apron as isize);
        let lo = [
            b[0] as isize * bs - a - 1,
            b[1] as isize * bs - a - 1,
            b[2] as isize * bs - a - 1,
        ];
        let e = s + 2;
        let v = self.region(l, lo, [e, e, e]);
        let at = |x: usize, y: usize, z: usize| v[x + e * (y + e * z)];
        let mut g = Vec::with_capacity(s * s * s);
        let mut scale = 0f64;
        for z in 1..=s {
            for y in 1..=s {
                for x in 1..=s {
                    let c = [
                        0.5 * (at(x + 1, y, z) - at(x - 1, y, z)),
                        0.5 * (at(x, y + 1, z) - at(x, y - 1, z)),
                        0.5 * (at(x, y, z + 1) - at(x, y, z - 1)),
                    ];
                    scale = scale.max(c[0].abs()).max(c[1].abs()).max(c[2].abs());
                    g.push(c);
                }
            }
        }
        super::brick::encode_gradients(&g, scale, out)
    }
}

/// Converts `input` (any reader; NRRD and headerless raw stream slice by
/// slice without loading the volume, other formats are loaded first) into a
/// brick cache at `output`. `progress(done, total)` reports z slices.
pub fn convert(
    input: &Path,
    output: &Path,
    raw: Option<&super::RawSpec>,
    brick: usize,
    progress: &dyn Fn(usize, usize),
) -> VolumeResult<CacheHeader> {
    let ext = input
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    let apron = super::brick::DEFAULT_APRON;
    let stream: Option<(super::nrrd::Stream, bool)> = match ext.as_str() {
        // An NRRD whose anatomical orientation reorders the voxels is read
        // whole (and reoriented) when it fits in memory; larger ones stream
        // in storage order.
        "nrrd" | "nhdr" => {
            let st = super::nrrd::open_stream(input)?;
            let reorders = st.orientation.as_ref().is_some_and(|o| !o.is_identity());
            let bytes = (st.dims[0] * st.dims[1] * st.dims[2] * st.dtype.size()) as u64;
            if reorders && bytes <= super::memory_limit_bytes() {
                None
            } else {
                Some((st, true))
            }
        }
        "mhd" | "mha" | "rtvgb" => None,
        _ => super::raw::open_stream(input, raw)?.map(|s| (s, true)),
    };
    match stream {
        Some((mut st, _)) => {
            let (dims, dtype, be) = (st.dims, st.dtype, st.big_endian);
            super::check_dims_streamed(input, dims)?;
            let slice_bytes = dims[0] * dims[1] * dtype.size();
            let mut bytes = vec![0u8; slice_bytes];
            let mut z = 0usize;
            let mut next = |out: &mut Vec<f64>| -> VolumeResult<bool> {
                if z >= dims[2] {
                    return Ok(false);
                }
                st.reader.read_exact(&mut bytes).map_err(|e| {
                    invalid(
                        input,
                        format!(
                            "data is truncated or corrupt at slice {z} of {}: {e}",
                            dims[2]
                        ),
                    )
                })?;
                let v = super::VoxelData::from_bytes(dtype, &bytes, be);
                out.clear();
                out.extend((0..v.len()).map(|i| v.get(i)));
                z += 1;
                Ok(true)
            };
            write_cache(
                input,
                output,
                dims,
                st.spacing,
                dtype,
                brick,
                apron,
                None,
                &mut next,
                &|d| progress(d, dims[2]),
            )
        }
        None => {
            let v = super::Volume::open(input, raw)?;
            let (dims, n) = (v.dims, v.dims[0] * v.dims[1]);
            let mut z = 0usize;
            let mut next = |out: &mut Vec<f64>| -> VolumeResult<bool> {
                if z >= dims[2] {
                    return Ok(false);
                }
                out.clear();
                out.extend((0..n).map(|i| v.data.get(z * n + i)));
                z += 1;
                Ok(true)
            };
            write_cache(
                input,
                output,
                dims,
                v.spacing,
                v.dtype(),
                brick,
                apron,
                v.value_map,
                &mut next,
                &|d| progress(d, dims[2]),
            )
        }
    }
}
