//! CPU-side volumes: `Volume` (dims, spacing, voxel type, value range), the
//! readers (NRRD, MHD/MHA, NIfTI-1/2, DICOM series, headerless raw with a
//! JSON sidecar), the orientation into RAS+ (`orient`), the brick cache
//! (`.rtvgb`, `cache`: bricks and their min/max written once, read on
//! demand), bricking (`brick`), the tri-cubic B-spline (`cubic`) and the
//! analytic generated fields used by tests and demos (`generate`, virtual
//! ones evaluated per brick).
//!
//! Conventions (shared with the GPU and the CPU reference): x fastest, then y,
//! then z; cell-centred samples — voxel (i, j, k) sits at the centre of its
//! cell, so the volume fills the world box of extent `dims * spacing` centred
//! on the origin; trilinear reconstruction clamps to the edge voxels.

pub mod brick;
pub mod cache;
pub mod cubic;
pub mod dicom;
mod dicom_check;
pub mod generate;
mod mhd;
mod nifti;
mod nrrd;
pub mod orient;
mod raw;

pub use generate::{Generated, GeneratedKind};
pub use orient::Orientation;
pub use raw::{read_sidecar, sidecar, RawSpec};

use glam::DVec3;
use std::path::{Path, PathBuf};

/// A voxel type rtvg reads and renders.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DType {
    U8,
    U16,
    I16,
    F32,
}

impl DType {
    pub fn size(self) -> usize {
        match self {
            DType::U8 => 1,
            DType::U16 | DType::I16 => 2,
            DType::F32 => 4,
        }
    }
    pub fn parse(s: &str) -> Option<DType> {
        Some(match s.trim().to_ascii_lowercase().as_str() {
            "u8" | "uint8" | "uchar" | "unsigned char" | "uint8_t" | "met_uchar" => DType::U8,
            "u16" | "uint16" | "ushort" | "unsigned short" | "uint16_t" | "unsigned short int"
            | "met_ushort" => DType::U16,
            "i16" | "int16" | "short" | "signed short" | "int16_t" | "short int"
            | "signed short int" | "met_short" => DType::I16,
            "f32" | "float" | "float32" | "met_float" => DType::F32,
            _ => return None,
        })
    }
    /// The shader's DTYPE specialization constant.
    pub fn gpu_code(self) -> u32 {
        match self {
            DType::U8 => 0,
            DType::U16 => 1,
            DType::I16 => 2,
            DType::F32 => 3,
        }
    }
}

impl std::fmt::Display for DType {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            DType::U8 => "u8",
            DType::U16 => "u16",
            DType::I16 => "i16",
            DType::F32 => "f32",
        })
    }
}

/// Voxel storage, in the file's type.
#[derive(Clone, Debug)]
pub enum VoxelData {
    U8(Vec<u8>),
    U16(Vec<u16>),
    I16(Vec<i16>),
    F32(Vec<f32>),
}

impl VoxelData {
    pub fn dtype(&self) -> DType {
        match self {
            VoxelData::U8(_) => DType::U8,
            VoxelData::U16(_) => DType::U16,
            VoxelData::I16(_) => DType::I16,
            VoxelData::F32(_) => DType::F32,
        }
    }
    pub fn len(&self) -> usize {
        match self {
            VoxelData::U8(v) => v.len(),
            VoxelData::U16(v) => v.len(),
            VoxelData::I16(v) => v.len(),
            VoxelData::F32(v) => v.len(),
        }
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    #[inline]
    pub fn get(&self, i: usize) -> f64 {
        match self {
            VoxelData::U8(v) => v[i] as f64,
            VoxelData::U16(v) => v[i] as f64,
            VoxelData::I16(v) => v[i] as f64,
            VoxelData::F32(v) => v[i] as f64,
        }
    }
    /// Little-endian bytes, padded to a multiple of 4 (the GPU reads words).
    pub fn to_gpu_bytes(&self) -> Vec<u8> {
        let mut out: Vec<u8> = match self {
            VoxelData::U8(v) => v.clone(),
            VoxelData::U16(v) => v.iter().flat_map(|x| x.to_le_bytes()).collect(),
            VoxelData::I16(v) => v.iter().flat_map(|x| x.to_le_bytes()).collect(),
            VoxelData::F32(v) => v.iter().flat_map(|x| x.to_le_bytes()).collect(),
        };
        while out.len() % 4 != 0 {
            out.push(0);
        }
        out
    }
    /// Decodes `bytes` (exactly n voxels of `dtype`) with the given byte order.
    pub fn from_bytes(dtype: DType, bytes: &[u8], big_endian: bool) -> VoxelData {
        match dtype {
            DType::U8 => VoxelData::U8(bytes.to_vec()),
            DType::U16 => VoxelData::U16(
                bytes
                    .chunks_exact(2)
                    .map(|c| {
                        if big_endian {
                            u16::from_be_bytes([c[0], c[1]])
                        } else {
                            u16::from_le_bytes([c[0], c[1]])
                        }
                    })
                    .collect(),
            ),
            DType::I16 => VoxelData::I16(
                bytes
                    .chunks_exact(2)
                    .map(|c| {
                        if big_endian {
                            i16::from_be_bytes([c[0], c[1]])
                        } else {
                            i16::from_le_bytes([c[0], c[1]])
                        }
                    })
                    .collect(),
            ),
            DType::F32 => VoxelData::F32(
                bytes
                    .chunks_exact(4)
                    .map(|c| {
                        let a = [c[0], c[1], c[2], c[3]];
                        if big_endian {
                            f32::from_be_bytes(a)
                        } else {
                            f32::from_le_bytes(a)
                        }
                    })
                    .collect(),
            ),
        }
    }
}

/// Errors reading or making a volume; each names the file and the problem.
#[derive(Debug, thiserror::Error)]
pub enum VolumeError {
    #[error("{path}: {msg}")]
    Invalid { path: String, msg: String },
    /// The OS error is part of the message, not a separate source: the CLI
    /// prints the whole chain, which would repeat it.
    #[error("{path}: {error}")]
    Io { path: String, error: std::io::Error },
}

pub type VolumeResult<T> = std::result::Result<T, VolumeError>;

pub(crate) fn invalid(path: &Path, msg: impl Into<String>) -> VolumeError {
    VolumeError::Invalid {
        path: path.display().to_string(),
        msg: msg.into(),
    }
}

pub(crate) fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> VolumeError + '_ {
    move |error| VolumeError::Io {
        path: path.display().to_string(),
        error,
    }
}

/// Longest header line a reader accepts: a file without newlines (a binary
/// file, /dev/zero) is rejected after this many bytes instead of being read
/// into one line.
pub const MAX_HEADER_LINE: usize = 64 << 10;

/// Opens `path` for reading if it is a regular file: a FIFO would block the
/// open, a device (/dev/zero) never ends, a directory is no volume.
/// The header of a NIfTI-1 / Analyze 7.5 pair that `path` (`X.hdr` or
/// `X.img`) belongs to: `X.hdr` when it is a regular file whose first word
/// is 348, the header size, in either byte order.
fn nifti_pair_header(path: &Path) -> Option<PathBuf> {
    let hdr = path.with_extension("hdr");
    let meta = std::fs::metadata(&hdr).ok()?;
    if !meta.is_file() || meta.len() < 348 {
        return None;
    }
    let mut first = [0u8; 4];
    use std::io::Read;
    std::fs::File::open(&hdr)
        .ok()?
        .read_exact(&mut first)
        .ok()?;
    (u32::from_le_bytes(first) == 348 || u32::from_be_bytes(first) == 348).then_some(hdr)
}

pub fn open_regular(path: &Path) -> VolumeResult<std::fs::File> {
    let meta = std::fs::metadata(path).map_err(io_err(path))?;
    if !meta.is_file() {
        let what = if meta.is_dir() {
            "a directory"
        } else {
            "not a regular file (a device, FIFO or socket)"
        };
        return Err(invalid(
            path,
            format!("is {what}; rtvg reads regular files"),
        ));
    }
    std::fs::File::open(path).map_err(io_err(path))
}

/// Reads a whole regular text file of at most `limit` bytes (scene files,
/// sidecars, colour maps), checked before reading.
pub fn read_text_bounded(path: &Path, limit: u64) -> VolumeResult<String> {
    let f = open_regular(path)?;
    let len = f.metadata().map_err(io_err(path))?.len();
    if len > limit {
        return Err(invalid(
            path,
            format!(
                "is {len} bytes, more than the {limit} bytes a text file of this kind may have"
            ),
        ));
    }
    let mut s = String::new();
    std::io::Read::read_to_string(&mut std::io::Read::take(f, limit + 1), &mut s).map_err(|e| {
        if e.kind() == std::io::ErrorKind::InvalidData {
            invalid(path, "is not UTF-8 text")
        } else {
            io_err(path)(e)
        }
    })?;
    Ok(s)
}

/// Reads one header line (without its newline) of at most MAX_HEADER_LINE
/// bytes; `None` at the end of the file. `what` names the format for the
/// error ("NRRD", "MetaImage").
pub(crate) fn read_header_line(
    r: &mut impl std::io::BufRead,
    path: &Path,
    what: &str,
) -> VolumeResult<Option<String>> {
    use std::io::{BufRead, Read};
    let mut buf = Vec::new();
    let n = Read::take(&mut *r, MAX_HEADER_LINE as u64 + 1)
        .read_until(b'\n', &mut buf)
        .map_err(io_err(path))?;
    if n == 0 {
        return Ok(None);
    }
    if buf.last() != Some(&b'\n') && n > MAX_HEADER_LINE {
        return Err(invalid(
            path,
            format!("a header line is longer than {MAX_HEADER_LINE} bytes: not a {what} file?"),
        ));
    }
    let s = String::from_utf8(buf)
        .map_err(|_| invalid(path, format!("not a {what} file (its header is not text)")))?;
    Ok(Some(s.trim_end_matches(['\n', '\r']).to_string()))
}

/// The data file `data` positioned at its last `nbytes` bytes, by seeking
/// (a header's "data at the end": NRRD `byte skip: -1`, MetaImage
/// `HeaderSize = -1`); errors name the header `path`.
pub(crate) fn open_tail(
    path: &Path,
    data: &Path,
    nbytes: usize,
) -> VolumeResult<std::io::BufReader<std::fs::File>> {
    use std::io::{Seek, SeekFrom};
    let mut f = open_regular(data).map_err(|e| invalid(path, format!("data file: {e}")))?;
    let len = f.metadata().map_err(io_err(data))?.len();
    if len < nbytes as u64 {
        return Err(invalid(
            path,
            format!(
                "truncated data: expected {nbytes} bytes, found {len} in {}",
                data.display()
            ),
        ));
    }
    f.seek(SeekFrom::Start(len - nbytes as u64))
        .map_err(io_err(data))?;
    Ok(std::io::BufReader::new(f))
}

/// Reads past `n` bytes before the data (`key`: the header's name for
/// them); the data ending first is an error.
pub(crate) fn skip_bytes(
    path: &Path,
    r: &mut dyn std::io::Read,
    n: u64,
    key: &str,
) -> VolumeResult<()> {
    let skipped = std::io::copy(&mut std::io::Read::take(r, n), &mut std::io::sink())
        .map_err(io_err(path))?;
    if skipped < n {
        return Err(invalid(
            path,
            format!("{key} {n}: the data ends after {skipped} bytes"),
        ));
    }
    Ok(())
}

/// The formats rtvg reads, for errors about the ones it does not.
pub const READ_FORMATS: &str =
    "NRRD (.nrrd, .nhdr), MetaImage (.mhd, .mha), NIfTI-1/2 (.nii, .nii.gz), \
     DICOM (files, a slice or its folder) and rtvg's brick caches (.rtvgb)";

/// What a file (or folder) rtvg does not read is, by its first bytes or
/// its layout: named in the error instead of a generic "unknown format".
pub fn sniff(path: &Path) -> Option<&'static str> {
    if path.is_dir() {
        let has = |n: &str| path.join(n).exists();
        if has(".zarray") || has(".zgroup") || has("zarr.json") || has(".zattrs") {
            return Some("a Zarr store");
        }
        return None;
    }
    let mut b = [0u8; 512];
    let n = {
        let mut f = open_regular(path).ok()?;
        let mut n = 0;
        while n < b.len() {
            match std::io::Read::read(&mut f, &mut b[n..]) {
                Ok(0) | Err(_) => break,
                Ok(k) => n += k,
            }
        }
        n
    };
    let b = &b[..n];
    let text = String::from_utf8_lossy(b);
    Some(match b {
        [b'I', b'I', 42, 0, ..]
        | [b'M', b'M', 0, 42, ..]
        | [b'I', b'I', 43, 0, ..]
        | [b'M', b'M', 0, 43, ..] => "a TIFF image",
        [0x89, b'P', b'N', b'G', ..] => "a PNG image",
        [0xff, 0xd8, 0xff, ..] => "a JPEG image",
        [0x89, b'H', b'D', b'F', ..] => "an HDF5 file",
        [0x1f, 0x8b, ..] => "a gzip-compressed file",
        [b'P', b'K', 3, 4, ..] => "a ZIP archive",
        _ if text.starts_with("# vtk DataFile") => "a legacy VTK file",
        _ if text.contains("<VTKFile") => "a VTK XML file",
        _ if text.starts_with("ply") => "a PLY mesh",
        _ if text.starts_with("solid")
            || path
                .extension()
                .is_some_and(|e| e.eq_ignore_ascii_case("stl")) =>
        {
            "an STL mesh"
        }
        _ => return None,
    })
}

/// Largest accepted extent along one axis (also bounded by the device).
pub const MAX_DIM: usize = 1 << 16;

/// Bytes of memory this process may use for one volume: MemAvailable from
/// /proc/meminfo where present (minus a margin), else 16 GiB.
pub fn memory_limit_bytes() -> u64 {
    if let Ok(s) = std::env::var("RTVG_MAX_VOLUME_BYTES") {
        if let Ok(v) = s.trim().parse::<u64>() {
            return v;
        }
    }
    if let Ok(info) = std::fs::read_to_string("/proc/meminfo") {
        for line in info.lines() {
            if let Some(rest) = line.strip_prefix("MemAvailable:") {
                let kb: u64 = rest
                    .trim()
                    .trim_end_matches("kB")
                    .trim()
                    .parse()
                    .unwrap_or(0);
                if kb > 0 {
                    return kb * 1024 / 10 * 8;
                }
            }
        }
    }
    16 << 30
}

/// Checks dims and returns the voxel count, or an error naming the file.
pub fn check_dims(path: &Path, dims: [usize; 3], dtype: DType) -> VolumeResult<usize> {
    check_dims_or(
        path,
        dims,
        dtype,
        "`rtvg convert IN OUT.rtvgb` bricks it in one streaming pass for out-of-core rendering",
    )
}

/// `check_dims` with the advice given when the volume exceeds memory.
pub(crate) fn check_dims_or(
    path: &Path,
    dims: [usize; 3],
    dtype: DType,
    advice: &str,
) -> VolumeResult<usize> {
    let n = check_dims_streamed(path, dims)?;
    let bytes = (n as u64).saturating_mul(dtype.size() as u64);
    let limit = memory_limit_bytes();
    if bytes > limit {
        return Err(invalid(
            path,
            format!(
                "volume of {dims:?} {dtype} needs {} MiB but only {} MiB of memory is available ({advice})",
                bytes >> 20,
                limit >> 20
            ),
        ));
    }
    Ok(n)
}

/// Checks dims for a volume that is streamed, not held in memory.
pub fn check_dims_streamed(path: &Path, dims: [usize; 3]) -> VolumeResult<usize> {
    for (axis, &d) in dims.iter().enumerate() {
        if d == 0 {
            return Err(invalid(
                path,
                format!("size along axis {axis} is zero (dims {dims:?})"),
            ));
        }
        if d > MAX_DIM {
            return Err(invalid(
                path,
                format!("size {d} along axis {axis} exceeds the maximum {MAX_DIM}"),
            ));
        }
    }
    let n = dims[0]
        .checked_mul(dims[1])
        .and_then(|v| v.checked_mul(dims[2]))
        .ok_or_else(|| invalid(path, format!("dims {dims:?} overflow")))?;
    Ok(n)
}

pub(crate) fn check_spacing(path: &Path, spacing: [f64; 3]) -> VolumeResult<()> {
    for (axis, &s) in spacing.iter().enumerate() {
        if !s.is_finite() || s <= 0.0 {
            return Err(invalid(
                path,
                format!("spacing {s} along axis {axis} must be a positive finite number"),
            ));
        }
    }
    Ok(())
}

/// A scalar volume on a regular grid.
#[derive(Clone, Debug)]
pub struct Volume {
    pub name: String,
    pub dims: [usize; 3],
    /// World units per voxel along x, y, z.
    pub spacing: [f64; 3],
    pub data: VoxelData,
    /// (min, max) of the stored values.
    pub range: (f64, f64),
    /// Present for generated volumes: the exact field the voxels sample.
    pub analytic: Option<Generated>,
    /// Present for volumes read from a brick cache (`.rtvgb`): the voxels
    /// stay on disk and bricks are read when uploaded.
    pub cache: Option<std::sync::Arc<cache::CacheBricks>>,
    /// What the reader assumed or ignored (no spacing in the file, unknown
    /// sidecar keys): the CLI prints each once as a note.
    pub notes: Vec<String>,
    /// The file it was read from (`Volume::open`).
    pub path: Option<std::path::PathBuf>,
    /// The file's own rescale (slope, intercept) to data units (NIfTI
    /// `scl_slope`/`scl_inter`): the scene's default value map.
    pub value_map: Option<(f64, f64)>,
    /// Anatomical orientation of the storage axes (NIfTI, DICOM), and
    /// whether the voxels were reordered into RAS+ (`Volume::open`).
    pub orientation: Option<Orientation>,
    /// The slice files of a DICOM series read from a list (`files`).
    pub sources: Vec<PathBuf>,
}

/// Whether `path` is read by a format with its own header (everything but
/// headerless raw, which needs dims and dtype from a sidecar or a scene).
pub fn has_header(path: &Path) -> bool {
    let lower = path.to_string_lossy().to_ascii_lowercase();
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    path.is_dir()
        || lower.ends_with(".nii")
        || lower.ends_with(".nii.gz")
        || matches!(
            ext.as_str(),
            "nrrd" | "nhdr" | "mhd" | "mha" | "rtvgb" | "dcm" | "dicom" | "ima"
        )
        || dicom::is_dicom(path)
}

/// The note for a file that gives no spacing.
pub(crate) fn no_spacing_note(path: &Path, looked_for: &str) -> String {
    format!(
        "{}: no spacing ({looked_for}): 1, 1, 1 assumed; set `spacing` in the scene's [volume] if the voxels are not cubes",
        path.display()
    )
}

impl Volume {
    /// Builds a volume, checking sizes and values; `path` names the source.
    pub fn new(
        path: &Path,
        dims: [usize; 3],
        spacing: [f64; 3],
        data: VoxelData,
    ) -> VolumeResult<Volume> {
        let n = check_dims(path, dims, data.dtype())?;
        check_spacing(path, spacing)?;
        if data.len() != n {
            return Err(invalid(
                path,
                format!("expected {n} voxels for dims {dims:?}, got {}", data.len()),
            ));
        }
        let range = value_range(path, &data)?;
        Ok(Volume {
            name: path
                .file_name()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default(),
            dims,
            spacing,
            data,
            range,
            analytic: None,
            cache: None,
            notes: Vec::new(),
            path: None,
            value_map: None,
            orientation: None,
            sources: Vec::new(),
        })
    }

    /// Reads a volume file, choosing the reader by extension
    /// (.nrrd/.nhdr, .mhd/.mha, otherwise raw with a JSON sidecar).
    pub fn open(path: &Path, raw: Option<&RawSpec>) -> VolumeResult<Volume> {
        Volume::open_oriented(path, raw, true)
    }

    /// `open`, choosing whether a file's anatomical orientation (NIfTI
    /// sform/qform, DICOM ImageOrientationPatient) reorders the voxels into
    /// RAS+ (`reorient`) or leaves them in storage order.
    pub fn open_oriented(
        path: &Path,
        raw: Option<&RawSpec>,
        reorient: bool,
    ) -> VolumeResult<Volume> {
        let mut v = Volume::open_storage(path, raw)?;
        if reorient {
            v.reorient();
        }
        Ok(v)
    }

    /// A DICOM series from a list of slice files (the scene's `files`).
    pub fn open_dicom_files(files: &[PathBuf], reorient: bool) -> VolumeResult<Volume> {
        let name = files
            .first()
            .and_then(|f| f.parent())
            .unwrap_or(Path::new("files"));
        let mut v = dicom::read_files(name, files)?;
        v.sources = files.to_vec();
        if reorient {
            v.reorient();
        }
        Ok(v)
    }

    fn open_storage(path: &Path, raw: Option<&RawSpec>) -> VolumeResult<Volume> {
        if !path.exists() {
            return Err(invalid(path, "file not found"));
        }
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .unwrap_or("")
            .to_ascii_lowercase();
        let lower = path.to_string_lossy().to_ascii_lowercase();
        let nii = lower.ends_with(".nii") || lower.ends_with(".nii.gz");
        let mut v = match ext.as_str() {
            _ if path.is_dir() => dicom::read(path),
            _ if nii => nifti::read(path),
            "dcm" | "dicom" | "ima" => dicom::read(path),
            "rtvgb" => Volume::from_cache(path),
            "nrrd" | "nhdr" => nrrd::read(path),
            "mhd" | "mha" => mhd::read(path),
            _ if dicom::is_dicom(path) => dicom::read(path),
            "hdr" | "img" if nifti_pair_header(path).is_some() => {
                let hdr = nifti_pair_header(path).unwrap_or_default();
                Err(invalid(
                    path,
                    format!(
                        "a NIfTI-1 (or Analyze 7.5) .hdr/.img pair (header {}): rtvg reads single-file NIfTI; \
                         convert the pair to .nii.gz, e.g. with nibabel: \
                         nibabel.save(nibabel.load(\"{}\"), \"out.nii.gz\")",
                        hdr.display(),
                        hdr.display()
                    ),
                ))
            }
            _ => raw::read(path, raw),
        }?;
        v.path = Some(path.to_path_buf());
        Ok(v)
    }

    pub fn dtype(&self) -> DType {
        match &self.cache {
            Some(c) => c.header.dtype,
            None => self.data.dtype(),
        }
    }

    pub fn voxel_count(&self) -> usize {
        self.dims[0] * self.dims[1] * self.dims[2]
    }

    /// World extent of the box the volume fills.
    pub fn extent(&self) -> DVec3 {
        DVec3::new(
            self.dims[0] as f64 * self.spacing[0],
            self.dims[1] as f64 * self.spacing[1],
            self.dims[2] as f64 * self.spacing[2],
        )
    }

    pub fn box_min(&self) -> DVec3 {
        -0.5 * self.extent()
    }

    pub fn box_max(&self) -> DVec3 {
        0.5 * self.extent()
    }

    #[inline]
    pub fn voxel(&self, i: usize, j: usize, k: usize) -> f64 {
        if self.data.is_empty() {
            if let Some(c) = &self.cache {
                return brick::BrickSource::voxel(c.as_ref(), 0, i, j, k);
            }
            if let Some(g) = &self.analytic {
                return g.level_voxel(0, i, j, k);
            }
        }
        self.data.get(i + self.dims[0] * (j + self.dims[1] * k))
    }

    /// A generated volume whose voxels are evaluated on access, never stored.
    pub fn is_virtual(&self) -> bool {
        self.data.is_empty() && (self.analytic.is_some() || self.cache.is_some())
    }

    /// A volume backed by a brick cache written by `rtvg convert`.
    pub fn from_cache(path: &Path) -> VolumeResult<Volume> {
        let c = cache::CacheBricks::open(path)?;
        let h = c.header.clone();
        check_dims_streamed(path, h.dims)?;
        check_spacing(path, h.spacing)?;
        Ok(Volume {
            name: path
                .file_name()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default(),
            dims: h.dims,
            spacing: h.spacing,
            data: VoxelData::F32(Vec::new()),
            range: h.range,
            analytic: None,
            cache: Some(std::sync::Arc::new(c)),
            notes: Vec::new(),
            path: None,
            value_map: h.value_map,
            orientation: None,
            sources: Vec::new(),
        })
    }

    /// Trilinear reconstruction at world position `p` (cell-centred,
    /// clamp-to-edge), in f64 — the GPU's convention exactly.
    pub fn sample(&self, p: DVec3) -> f64 {
        let e = self.extent();
        let u = (p + 0.5 * e) / e;
        let x = [
            u.x * self.dims[0] as f64 - 0.5,
            u.y * self.dims[1] as f64 - 0.5,
            u.z * self.dims[2] as f64 - 0.5,
        ];
        let mut i0 = [0usize; 3];
        let mut i1 = [0usize; 3];
        let mut f = [0f64; 3];
        for a in 0..3 {
            let max = (self.dims[a] - 1) as f64;
            let xa = x[a].clamp(0.0, max);
            let fl = xa.floor();
            i0[a] = fl as usize;
            i1[a] = (i0[a] + 1).min(self.dims[a] - 1);
            f[a] = xa - fl;
        }
        let v = |i: usize, j: usize, k: usize| self.voxel(i, j, k);
        let c00 = v(i0[0], i0[1], i0[2]) * (1.0 - f[0]) + v(i1[0], i0[1], i0[2]) * f[0];
        let c10 = v(i0[0], i1[1], i0[2]) * (1.0 - f[0]) + v(i1[0], i1[1], i0[2]) * f[0];
        let c01 = v(i0[0], i0[1], i1[2]) * (1.0 - f[0]) + v(i1[0], i0[1], i1[2]) * f[0];
        let c11 = v(i0[0], i1[1], i1[2]) * (1.0 - f[0]) + v(i1[0], i1[1], i1[2]) * f[0];
        let c0 = c00 * (1.0 - f[1]) + c10 * f[1];
        let c1 = c01 * (1.0 - f[1]) + c11 * f[1];
        c0 * (1.0 - f[2]) + c1 * f[2]
    }

    /// A histogram of `bins` bins over the value range, of every voxel:
    /// from memory, or streamed from a brick cache's full-resolution level.
    /// A virtual generated volume has no stored voxels: an error.
    pub fn histogram(&self, bins: usize) -> VolumeResult<Vec<u64>> {
        let bins = bins.max(1);
        let mut h = vec![0u64; bins];
        let (lo, hi) = self.range;
        let scale = if hi > lo {
            (bins as f64) / (hi - lo)
        } else {
            0.0
        };
        let mut add = |v: f64| {
            let b = ((v - lo) * scale).max(0.0) as usize;
            h[b.min(bins - 1)] += 1;
        };
        if let (true, Some(c)) = (self.data.is_empty(), &self.cache) {
            let path = Path::new(&self.name);
            c.for_each_voxel(&mut add).map_err(io_err(path))?;
        } else if self.is_virtual() {
            return Err(invalid(
                Path::new(&self.name),
                "a virtual generated volume stores no voxels to count",
            ));
        } else {
            for i in 0..self.data.len() {
                add(self.data.get(i));
            }
        }
        Ok(h)
    }

    /// Writes the volume as an NRRD file (raw or gzip); used by `rtvg convert`
    /// and by the tests to make files for the readers.
    pub fn write_nrrd(&self, path: &Path, gzip: bool) -> VolumeResult<()> {
        nrrd::write(self, path, gzip)
    }

    /// `write_nrrd`, with an orientation applied at load written as the
    /// RAS+ space it made (`rtvg convert`).
    pub fn write_nrrd_anatomical(&self, path: &Path, gzip: bool) -> VolumeResult<()> {
        nrrd::write_anatomical(self, path, gzip)
    }

    /// The volume with its file's own rescale (NIfTI scl_*, DICOM
    /// RescaleSlope/Intercept) applied to the voxels, so a format without
    /// a rescale keeps what the values mean: int16 where slope 1 and an
    /// integer intercept keep every value in range (CT in HU), float32
    /// otherwise. Unchanged without a rescale.
    pub fn with_rescale_applied(&self) -> VolumeResult<Volume> {
        let Some((slope, inter)) = self.value_map.filter(|&m| m != (1.0, 0.0)) else {
            return Ok(self.clone());
        };
        let n = self.data.len();
        let phys = |i: usize| slope * self.data.get(i) + inter;
        let (lo, hi) = (slope * self.range.0 + inter, slope * self.range.1 + inter);
        let (lo, hi) = (lo.min(hi), lo.max(hi));
        let int = slope == 1.0
            && inter.fract() == 0.0
            && self.dtype() != DType::F32
            && lo >= i16::MIN as f64
            && hi <= i16::MAX as f64;
        let data = if int {
            VoxelData::I16((0..n).map(|i| phys(i) as i16).collect())
        } else {
            VoxelData::F32((0..n).map(|i| phys(i) as f32).collect())
        };
        let path = self.path.clone().unwrap_or_default();
        let mut v = Volume::new(&path, self.dims, self.spacing, data)?;
        v.name = self.name.clone();
        v.orientation = self.orientation.clone();
        v.path = self.path.clone();
        Ok(v)
    }
}

fn value_range(path: &Path, data: &VoxelData) -> VolumeResult<(f64, f64)> {
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    if let VoxelData::F32(v) = data {
        if let Some(i) = v.iter().position(|x| !x.is_finite()) {
            let n = v.iter().filter(|x| !x.is_finite()).count();
            return Err(invalid(
                path,
                format!(
                    "{n} voxel(s) are NaN or infinite (first at linear index {i}, value {})",
                    v[i]
                ),
            ));
        }
    }
    for i in 0..data.len() {
        let x = data.get(i);
        lo = lo.min(x);
        hi = hi.max(x);
    }
    if data.is_empty() {
        lo = 0.0;
        hi = 0.0;
    }
    Ok((lo, hi))
}

/// Resolves a path relative to the directory of `base` (a header or scene).
pub(crate) fn relative_to(base: &Path, p: &str) -> PathBuf {
    let pp = Path::new(p);
    if pp.is_absolute() {
        pp.to_path_buf()
    } else {
        base.parent().unwrap_or(Path::new(".")).join(pp)
    }
}

/// Reads exactly `n` bytes from `r`, naming the file on a short read.
pub(crate) fn read_exact_named(
    path: &Path,
    r: &mut dyn std::io::Read,
    n: usize,
) -> VolumeResult<Vec<u8>> {
    let mut buf = Vec::new();
    buf.try_reserve_exact(n).map_err(|_| {
        invalid(
            path,
            format!("cannot allocate {n} bytes for the voxel data"),
        )
    })?;
    let got = std::io::Read::read_to_end(&mut std::io::Read::take(r, n as u64), &mut buf)
        .map_err(io_err(path))?;
    if got < n {
        return Err(invalid(
            path,
            format!("truncated data: expected {n} bytes of voxels, found {got}"),
        ));
    }
    Ok(buf)
}
