//! NIfTI-1 reader (`.nii`, `.nii.gz`; single file, `n+1` magic): the
//! 348-byte header in either byte order (told apart by `sizeof_hdr`),
//! `dim` 3 (or 4 with a fourth axis of 1), `datatype` uint8 / int16 /
//! uint16 / float32, `pixdim` 1–3 as the spacing, `vox_offset`, and
//! `scl_slope` / `scl_inter` as the volume's value map (so CT comes out in
//! Hounsfield units unless the scene sets slope/intercept). Orientation:
//! voxels are taken in storage order (x fastest); the qform/sform affine
//! is not applied (a note says so when it flips or permutes the axes).
//! NIfTI-2 and the `.hdr`/`.img` pair are errors naming what to do.

use super::{check_dims, invalid, read_exact_named, DType, Volume, VolumeResult, VoxelData};
use std::io::Read;
use std::path::Path;

const HEADER: usize = 348;

pub fn read(path: &Path) -> VolumeResult<Volume> {
    let file = super::open_regular(path)?;
    let gz = path.to_string_lossy().to_ascii_lowercase().ends_with(".gz");
    let mut r: Box<dyn Read> = if gz {
        Box::new(flate2::read::MultiGzDecoder::new(std::io::BufReader::new(
            file,
        )))
    } else {
        Box::new(std::io::BufReader::new(file))
    };
    let h = read_exact_named(path, &mut r, HEADER).map_err(|_| {
        invalid(
            path,
            "not a NIfTI file: shorter than the 348-byte NIfTI-1 header",
        )
    })?;
    let le = i32::from_le_bytes([h[0], h[1], h[2], h[3]]);
    let be = i32::from_be_bytes([h[0], h[1], h[2], h[3]]);
    let big = match (le, be) {
        (348, _) => false,
        (_, 348) => true,
        (540, _) | (_, 540) => {
            return Err(invalid(
                path,
                "NIfTI-2 is not supported (convert it to NIfTI-1 or NRRD)",
            ))
        }
        _ => return Err(invalid(path, "not a NIfTI-1 file (sizeof_hdr is not 348)")),
    };
    let i16_at = |o: usize| {
        let b = [h[o], h[o + 1]];
        if big {
            i16::from_be_bytes(b)
        } else {
            i16::from_le_bytes(b)
        }
    };
    let f32_at = |o: usize| {
        let b = [h[o], h[o + 1], h[o + 2], h[o + 3]];
        if big {
            f32::from_be_bytes(b)
        } else {
            f32::from_le_bytes(b)
        }
    };
    let magic = &h[344..348];
    if magic == b"ni1\0" {
        return Err(invalid(
            path,
            "a .hdr/.img NIfTI pair is not supported: save it as a single .nii file",
        ));
    }
    if magic != b"n+1\0" {
        return Err(invalid(path, "not a NIfTI-1 file (magic is not n+1)"));
    }
    let ndim = i16_at(40);
    let dim: Vec<i64> = (1..=7).map(|k| i16_at(40 + 2 * k) as i64).collect();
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
    if dim[..3].iter().any(|&d| d <= 0) {
        return Err(invalid(
            path,
            format!("dims {:?} must be positive", &dim[..3]),
        ));
    }
    let dims = [dim[0] as usize, dim[1] as usize, dim[2] as usize];
    let dtype = match i16_at(70) {
        2 => DType::U8,
        4 => DType::I16,
        512 => DType::U16,
        16 => DType::F32,
        t => {
            return Err(invalid(
                path,
                format!(
                "datatype {t} is not supported (uint8 = 2, int16 = 4, uint16 = 512, float32 = 16)"
            ),
            ))
        }
    };
    let mut spacing = [1.0f64; 3];
    let mut spacing_given = true;
    for a in 0..3 {
        let p = f32_at(80 + 4 * a).abs() as f64;
        if p.is_finite() && p > 0.0 {
            spacing[a] = p;
        } else {
            spacing_given = false;
        }
    }
    super::check_spacing(path, spacing)?;
    let vox_offset = f32_at(108);
    if !(vox_offset.is_finite() && vox_offset >= HEADER as f32 && vox_offset < 1e9) {
        return Err(invalid(
            path,
            format!("vox_offset {vox_offset} must be at least 348"),
        ));
    }
    let n = check_dims(path, dims, dtype)?;
    // Extensions between the header and the data: skipped, bounded.
    let skip = vox_offset as usize - HEADER;
    read_exact_named(path, &mut r, skip)
        .map_err(|_| invalid(path, format!("truncated before vox_offset {vox_offset}")))?;
    let nbytes = n * dtype.size();
    let bytes = read_exact_named(path, &mut r, nbytes).map_err(|_| {
        invalid(
            path,
            format!("truncated data: expected {nbytes} bytes after vox_offset"),
        )
    })?;
    let mut v = Volume::new(
        path,
        dims,
        spacing,
        VoxelData::from_bytes(dtype, &bytes, big),
    )?;
    let (slope, inter) = (f32_at(112) as f64, f32_at(116) as f64);
    if slope.is_finite() && slope != 0.0 && inter.is_finite() && (slope != 1.0 || inter != 0.0) {
        v.value_map = Some((slope, inter));
    }
    if !spacing_given {
        v.notes
            .push(super::no_spacing_note(path, "pixdim[1..3] missing or zero"));
    }
    // The sform (or qform) axes: a note when they flip or permute storage
    // order, which rtvg does not apply.
    let (qform, sform) = (i16_at(252), i16_at(254));
    if sform > 0 {
        let row = |o: usize| [f32_at(o), f32_at(o + 4), f32_at(o + 8)];
        let m = [row(280), row(296), row(312)];
        let diag_positive = (0..3).all(|k| m[k][k] > 0.0)
            && (0..3)
                .all(|i| (0..3).all(|j| i == j || m[i][j].abs() < 1e-6 * m[i][i].abs().max(1e-30)));
        if !diag_positive {
            v.notes.push(format!(
                "{}: the sform maps voxel axes to world axes {:?} (rows); rtvg shows the voxels in storage order (x fastest), without that rotation or flip",
                path.display(),
                m
            ));
        }
    } else if qform > 0 {
        let (b, c, d) = (f32_at(256), f32_at(260), f32_at(264));
        let qfac = f32_at(76);
        if b.abs() > 1e-6 || c.abs() > 1e-6 || d.abs() > 1e-6 || qfac < 0.0 {
            v.notes.push(format!(
                "{}: the qform rotates or flips the voxel axes (quaternion {b}, {c}, {d}, qfac {qfac}); rtvg shows the voxels in storage order",
                path.display()
            ));
        }
    }
    Ok(v)
}
