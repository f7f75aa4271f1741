//! NIfTI reader (`.nii`, `.nii.gz`; single file): NIfTI-1 (348-byte
//! header, `n+1`) and NIfTI-2 (540-byte header, `n+2`), in either byte
//! order (told apart by `sizeof_hdr`); `dim` 3 (or more with extra axes of
//! 1), `datatype` uint8 / int16 / uint16 / float32, `pixdim` 1–3 as the
//! spacing, `vox_offset`, and `scl_slope` / `scl_inter` as the volume's
//! value map (so CT comes out in Hounsfield units unless the scene sets
//! slope/intercept). Orientation: the sform (if `sform_code` > 0) or the
//! qform (if `qform_code` > 0) gives each storage axis's RAS direction,
//! which `Volume::open` applies as axis permutations and flips
//! (`orient.rs`). The `.hdr`/`.img` pair is an error naming what to do.

use super::orient::Orientation;
use super::{check_dims, invalid, read_exact_named, DType, Volume, VolumeResult, VoxelData};
use glam::DVec3;
use std::io::Read;
use std::path::Path;

/// Field offsets of the two header versions.
struct Layout {
    size: usize,
    version: u8,
    dim: usize,
    datatype: usize,
    pixdim: usize,
    vox_offset: usize,
    scl: usize,
    qform_code: usize,
    sform_code: usize,
    quatern: usize,
    srow: usize,
    magic: usize,
}

const NIFTI1: Layout = Layout {
    size: 348,
    version: 1,
    dim: 40,
    datatype: 70,
    pixdim: 76,
    vox_offset: 108,
    scl: 112,
    qform_code: 252,
    sform_code: 254,
    quatern: 256,
    srow: 280,
    magic: 344,
};

const NIFTI2: Layout = Layout {
    size: 540,
    version: 2,
    dim: 16,
    datatype: 12,
    pixdim: 104,
    vox_offset: 168,
    scl: 176,
    qform_code: 344,
    sform_code: 348,
    quatern: 352,
    srow: 400,
    magic: 4,
};

/// The header bytes with typed, byte-order-aware field access.
struct Header<'a> {
    h: &'a [u8],
    big: bool,
    l: &'a Layout,
}

impl Header<'_> {
    fn bytes<const N: usize>(&self, o: usize) -> [u8; N] {
        let mut b = [0u8; N];
        b.copy_from_slice(&self.h[o..o + N]);
        if self.big {
            b.reverse();
        }
        b
    }
    fn i16(&self, o: usize) -> i16 {
        i16::from_le_bytes(self.bytes(o))
    }
    fn i32(&self, o: usize) -> i32 {
        i32::from_le_bytes(self.bytes(o))
    }
    /// An integer field: i16 in NIfTI-1, i64 in NIfTI-2.
    fn int(&self, o: usize, k: usize) -> i64 {
        match self.l.version {
            1 => self.i16(o + 2 * k) as i64,
            _ => i64::from_le_bytes(self.bytes(o + 8 * k)),
        }
    }
    /// A real field: f32 in NIfTI-1, f64 in NIfTI-2.
    fn real(&self, o: usize, k: usize) -> f64 {
        match self.l.version {
            1 => f32::from_le_bytes(self.bytes(o + 4 * k)) as f64,
            _ => f64::from_le_bytes(self.bytes(o + 8 * k)),
        }
    }
    /// The xform codes: i16 in NIfTI-1, i32 in NIfTI-2.
    fn code(&self, o: usize) -> i32 {
        match self.l.version {
            1 => self.i16(o) as i32,
            _ => self.i32(o),
        }
    }
    fn vox_offset(&self) -> f64 {
        match self.l.version {
            1 => self.real(self.l.vox_offset, 0),
            _ => i64::from_le_bytes(self.bytes(self.l.vox_offset)) as f64,
        }
    }
}

pub fn read(path: &Path) -> VolumeResult<Volume> {
    let mut file = super::open_regular(path)?;
    // Compressed or not by the gzip magic, not the name: a plain .nii
    // named .nii.gz (and the reverse) reads as what it is.
    let mut magic = [0u8; 2];
    let got = std::io::Read::read(&mut file, &mut magic).map_err(super::io_err(path))?;
    {
        use std::io::{Seek, SeekFrom};
        file.seek(SeekFrom::Start(0)).map_err(super::io_err(path))?;
    }
    let gz = got == 2 && magic == [0x1f, 0x8b];
    let mut r: Box<dyn Read> = if gz {
        Box::new(flate2::read::MultiGzDecoder::new(std::io::BufReader::new(
            file,
        )))
    } else {
        Box::new(std::io::BufReader::new(file))
    };
    let mut h = read_exact_named(path, &mut r, NIFTI1.size).map_err(|_| {
        invalid(
            path,
            "not a NIfTI file: shorter than the 348-byte NIfTI-1 header",
        )
    })?;
    let le = i32::from_le_bytes([h[0], h[1], h[2], h[3]]);
    let be = i32::from_be_bytes([h[0], h[1], h[2], h[3]]);
    let (l, big) = match (le, be) {
        (348, _) => (&NIFTI1, false),
        (_, 348) => (&NIFTI1, true),
        (540, _) => (&NIFTI2, false),
        (_, 540) => (&NIFTI2, true),
        _ => {
            return Err(invalid(
                path,
                "not a NIfTI file (sizeof_hdr is neither 348 nor 540)",
            ))
        }
    };
    if l.size > h.len() {
        let rest = read_exact_named(path, &mut r, l.size - h.len())
            .map_err(|_| invalid(path, "truncated NIfTI-2 header (shorter than 540 bytes)"))?;
        h.extend_from_slice(&rest);
    }
    let hd = Header { h: &h, big, l };
    let v = l.version;
    let magic = &h[l.magic..l.magic + 4];
    if magic == format!("ni{v}\0").as_bytes() {
        return Err(invalid(
            path,
            "a .hdr/.img NIfTI pair is not supported: save it as a single .nii file",
        ));
    }
    if magic != format!("n+{v}\0").as_bytes() {
        return Err(invalid(
            path,
            format!("not a NIfTI-{v} file (magic is not n+{v})"),
        ));
    }
    let ndim = hd.int(l.dim, 0);
    let dim: Vec<i64> = (1..=7).map(|k| hd.int(l.dim, k)).collect();
    let extra = dim[3..(ndim.clamp(3, 7) as usize)].iter().all(|&d| d == 1);
    if !(3..=7).contains(&ndim) || !extra {
        return Err(invalid(
            path,
            format!(
                "only 3D scalar volumes are supported (dim[0] = {ndim}, dims {:?})",
                &dim[..ndim.clamp(0, 7) as usize]
            ),
        ));
    }
    if dim[..3]
        .iter()
        .any(|&d| d <= 0 || d > super::MAX_DIM as i64)
    {
        return Err(invalid(
            path,
            format!(
                "dims {:?}: each must lie in 1..={} voxels",
                &dim[..3],
                super::MAX_DIM
            ),
        ));
    }
    let dims = [dim[0] as usize, dim[1] as usize, dim[2] as usize];
    let dtype = match hd.i16(l.datatype) {
        2 => DType::U8,
        4 => DType::I16,
        512 => DType::U16,
        16 => DType::F32,
        t => {
            // The NIfTI-1 codes by their names (nifti1.h).
            let name = match t {
                1 => "binary (1 bit)",
                8 => "int32",
                32 => "complex64",
                64 => "float64",
                128 => "rgb24",
                256 => "int8",
                768 => "uint32",
                1024 => "int64",
                1280 => "uint64",
                1536 => "float128",
                1792 => "complex128",
                2048 => "complex256",
                2304 => "rgba32",
                _ => "not a NIfTI type",
            };
            return Err(invalid(
                path,
                format!(
                    "datatype {t} ({name}) is not supported: uint8, int16, uint16 and float32 are (`fslmaths IN OUT -odt float` or nibabel converts)"
                ),
            ));
        }
    };
    let mut spacing = [1.0f64; 3];
    let mut spacing_given = true;
    for (a, s) in spacing.iter_mut().enumerate() {
        let p = hd.real(l.pixdim, a + 1).abs();
        if p.is_finite() && p > 0.0 {
            *s = p;
        } else {
            spacing_given = false;
        }
    }
    super::check_spacing(path, spacing)?;
    let vox_offset = hd.vox_offset();
    if !(vox_offset.is_finite() && vox_offset >= l.size as f64 && vox_offset < 1e9) {
        return Err(invalid(
            path,
            format!(
                "vox_offset {vox_offset} must lie in {}..1e9 (the header's size to a billion bytes of extensions)",
                l.size
            ),
        ));
    }
    let n = check_dims(path, dims, dtype)?;
    // Extensions between the header and the data: skipped, bounded.
    // Streamed past, never held (a gzip stream can inflate to any size).
    let skip = (vox_offset as usize - l.size) as u64;
    let skipped = std::io::copy(&mut r.by_ref().take(skip), &mut std::io::sink())
        .map_err(|e| invalid(path, format!("corrupt before vox_offset {vox_offset}: {e}")))?;
    if skipped < skip {
        return Err(invalid(
            path,
            format!("truncated before vox_offset {vox_offset}"),
        ));
    }
    let nbytes = n * dtype.size();
    let bytes = read_exact_named(path, &mut r, nbytes).map_err(|_| {
        invalid(
            path,
            format!("truncated data: expected {nbytes} bytes after vox_offset"),
        )
    })?;
    let mut vol = Volume::new(
        path,
        dims,
        spacing,
        VoxelData::from_bytes(dtype, &bytes, big),
    )?;
    let (slope, inter) = (hd.real(l.scl, 0), hd.real(l.scl, 1));
    if slope.is_finite() && slope != 0.0 && inter.is_finite() && (slope != 1.0 || inter != 0.0) {
        vol.value_map = Some((slope, inter));
    }
    if !spacing_given {
        vol.notes
            .push(super::no_spacing_note(path, "pixdim[1..3] missing or zero"));
    }
    vol.orientation = orientation(&hd);
    if let Some(o) = &vol.orientation {
        if o.oblique_deg > 0.5 {
            vol.notes.push(format!(
                "{}: the {} is oblique: axes rounded to the nearest anatomical axis by up to {:.1}° (rtvg applies only axis permutations and flips)",
                path.display(),
                o.source,
                o.oblique_deg
            ));
        }
    } else if hd.code(l.sform_code) > 0 || hd.code(l.qform_code) > 0 {
        vol.notes.push(format!(
            "{}: the sform/qform is degenerate (zero or parallel axes): shown in storage order",
            path.display()
        ));
    }
    Ok(vol)
}

/// The RAS directions of the storage axes: the sform's columns when
/// `sform_code` > 0, else the qform's rotation (quaternion b, c, d with
/// a = sqrt(1 - b² - c² - d²), k reversed when qfac = pixdim[0] < 0).
fn orientation(hd: &Header) -> Option<Orientation> {
    let l = hd.l;
    if hd.code(l.sform_code) > 0 {
        let m = |r: usize, c: usize| hd.real(l.srow, 4 * r + c);
        let col = |c: usize| DVec3::new(m(0, c), m(1, c), m(2, c));
        return Orientation::from_columns([col(0), col(1), col(2)], "sform");
    }
    if hd.code(l.qform_code) > 0 {
        let (b, c, d) = (
            hd.real(l.quatern, 0),
            hd.real(l.quatern, 1),
            hd.real(l.quatern, 2),
        );
        if !(b.is_finite() && c.is_finite() && d.is_finite()) {
            return None;
        }
        let a = (1.0 - (b * b + c * c + d * d)).max(0.0).sqrt();
        let r = [
            [
                a * a + b * b - c * c - d * d,
                2.0 * (b * c - a * d),
                2.0 * (b * d + a * c),
            ],
            [
                2.0 * (b * c + a * d),
                a * a + c * c - b * b - d * d,
                2.0 * (c * d - a * b),
            ],
            [
                2.0 * (b * d - a * c),
                2.0 * (c * d + a * b),
                a * a + d * d - c * c - b * b,
            ],
        ];
        let qfac = if hd.real(l.pixdim, 0) < 0.0 {
            -1.0
        } else {
            1.0
        };
        let col = |k: usize| DVec3::new(r[0][k], r[1][k], r[2][k]);
        return Orientation::from_columns([col(0), col(1), qfac * col(2)], "qform");
    }
    None
}
