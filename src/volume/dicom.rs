//! DICOM reader: a series of single-frame slices (a folder, a list of
//! files, or one slice whose folder holds the rest) or one multi-frame
//! file, assembled into a volume.
//!
//! - Files are recognised by the `DICM` magic after the 128-byte preamble;
//!   in a folder, other files (DICOMDIR, text, thumbnails) are skipped with
//!   a note counting them.
//! - Several series in one folder: the one with the most slices is read and
//!   a note names the others (put one in a folder of its own, or list its
//!   files in the scene's `files`, to read it).
//! - Slices are sorted by their ImagePositionPatient along the slice normal
//!   (the cross product of the ImageOrientationPatient row and column
//!   directions), or by InstanceNumber when positions are missing (with a
//!   note). The slice spacing is the median distance between neighbours;
//!   a gap (a step over 1.5× the median: missing slices) and uneven steps
//!   are notes, two slices at one position an error naming both files.
//! - In-plane spacing from PixelSpacing (row spacing is y, column spacing
//!   x); slice spacing from positions, else SpacingBetweenSlices, else
//!   SliceThickness, else 1 with a note.
//! - RescaleSlope/Intercept shared by all slices become the volume's value
//!   map (CT comes out in HU, as with NIfTI's scl_slope/scl_inter); slices
//!   with different rescales are rescaled each and stored as f32. RT dose:
//!   DoseGridScaling as the slope, GridFrameOffsetVector as the frames'
//!   spacing.
//! - Pixels: 8 or 16 bits allocated, signed or unsigned, any bits stored
//!   (masked and sign-extended), 32-bit integers converted to f32;
//!   transfer syntaxes native, deflated, RLE and JPEG (baseline and
//!   lossless). Others (JPEG 2000, JPEG-LS) are an error naming the
//!   syntax and a tool that converts it (`gdcmconv --raw`, `dcmdjpeg`).
//! - Orientation: the row, column and slice directions (LPS) become RAS
//!   directions for `Volume::reorient`.

use super::orient::Orientation;
use super::{check_dims, invalid, DType, Volume, VolumeResult, VoxelData};
use dicom_dictionary_std::tags;
use dicom_object::file::ReadPreamble;
use dicom_object::{DefaultDicomObject, OpenFileOptions, Tag};
use glam::DVec3;
use std::path::{Path, PathBuf};

/// At most this many files in a folder are looked at.
const MAX_FILES: usize = 100_000;

/// Whether `path` is a DICOM file (`DICM` after the 128-byte preamble).
pub fn is_dicom(path: &Path) -> bool {
    // Only regular files are opened: a FIFO would block the open, a device
    // never end.
    if !std::fs::metadata(path).is_ok_and(|m| m.is_file()) {
        return false;
    }
    let mut b = [0u8; 132];
    match std::fs::File::open(path) {
        Ok(mut f) => std::io::Read::read_exact(&mut f, &mut b).is_ok() && &b[128..132] == b"DICM",
        Err(_) => false,
    }
}

/// The header of one image file.
#[derive(Clone, Debug)]
struct Slice {
    path: PathBuf,
    series: String,
    description: String,
    rows: usize,
    cols: usize,
    frames: usize,
    position: Option<DVec3>,
    /// LPS directions of increasing column (x) and row (y) index.
    dirs: Option<(DVec3, DVec3)>,
    /// (column spacing = x, row spacing = y).
    pixel_spacing: Option<[f64; 2]>,
    between: Option<f64>,
    thickness: Option<f64>,
    rescale: (f64, f64),
    instance: Option<i64>,
    bits_allocated: u16,
    bits_stored: u16,
    signed: bool,
    samples: u16,
    photometric: String,
    transfer_syntax: String,
    /// Multi-frame RT dose: the frames' offsets along the normal
    /// (GridFrameOffsetVector).
    frame_offsets: Option<Vec<f64>>,
}

fn open(path: &Path, until_pixels: bool) -> VolumeResult<DefaultDicomObject> {
    let bytes = read_checked(path)?;
    let opts = OpenFileOptions::new().read_preamble(ReadPreamble::Never);
    let opts = if until_pixels {
        opts.read_until(tags::PIXEL_DATA)
    } else {
        opts
    };
    opts.from_reader(&bytes[128..]).map_err(|e| {
        invalid(
            path,
            format!("not a readable DICOM file (truncated or corrupt): {e}"),
        )
    })
}

/// The file's bytes, after `dicom_check` (every declared length fits).
fn read_checked(path: &Path) -> VolumeResult<Vec<u8>> {
    let f = super::open_regular(path)?;
    let len = f.metadata().map_err(super::io_err(path))?.len();
    let limit = super::memory_limit_bytes();
    if len > limit {
        return Err(invalid(
            path,
            format!("is {len} bytes, more than the memory limit of {limit} bytes"),
        ));
    }
    let mut bytes = Vec::with_capacity(len as usize);
    std::io::Read::read_to_end(&mut std::io::Read::take(f, len), &mut bytes)
        .map_err(super::io_err(path))?;
    if !(bytes.len() >= 132 && &bytes[128..132] == b"DICM") {
        return Err(invalid(
            path,
            "not a DICOM file: no DICM magic after a 128-byte preamble (a bare data set without the file meta group is not read; `dcmconv` or `gdcmconv` writes a proper file)",
        ));
    }
    super::dicom_check::check(path, &bytes)?;
    Ok(bytes)
}

fn get_str(o: &DefaultDicomObject, tag: Tag) -> Option<String> {
    let e = o.element_opt(tag).ok()??;
    let s = e.to_str().ok()?.trim().trim_end_matches('\0').to_string();
    (!s.is_empty()).then_some(s)
}

fn get_floats(o: &DefaultDicomObject, tag: Tag) -> Option<Vec<f64>> {
    let e = o.element_opt(tag).ok()??;
    let v = e.to_multi_float64().ok()?;
    (!v.is_empty() && v.iter().all(|x| x.is_finite())).then_some(v)
}

/// A number that must be usable where present: `Ok(None)` when absent,
/// the value when it reads as a finite number, else an error with what
/// the file holds.
fn present_float(o: &DefaultDicomObject, tag: Tag) -> Result<Option<f64>, String> {
    let Some(e) = o.element_opt(tag).ok().flatten() else {
        return Ok(None);
    };
    match e.to_multi_float64() {
        Ok(v) if v.is_empty() => Ok(None),
        Ok(v) if v[0].is_finite() => Ok(Some(v[0])),
        _ => Err(e
            .to_str()
            .map(|t| t.trim().to_string())
            .unwrap_or_else(|_| "(unreadable)".into())),
    }
}

fn get_int(o: &DefaultDicomObject, tag: Tag) -> Option<i64> {
    o.element_opt(tag).ok()??.to_int::<i64>().ok()
}

/// Reads the header of an image file (`None`: a DICOM file with no image,
/// such as a DICOMDIR or a report).
fn read_header(path: &Path) -> VolumeResult<Option<Slice>> {
    let o = open(path, true)?;
    let (Some(rows), Some(cols)) = (get_int(&o, tags::ROWS), get_int(&o, tags::COLUMNS)) else {
        return Ok(None);
    };
    if !(1..=65535).contains(&rows) || !(1..=65535).contains(&cols) {
        return Err(invalid(
            path,
            format!("Rows {rows} × Columns {cols} must be in 1..65535"),
        ));
    }
    let v3 = |v: &[f64]| DVec3::new(v[0], v[1], v[2]);
    let position = get_floats(&o, tags::IMAGE_POSITION_PATIENT)
        .filter(|v| v.len() == 3)
        .map(|v| v3(&v));
    // The row and column directions as unit vectors (writers that store
    // them unnormalized would otherwise scale the slice normal, and with
    // it the slice spacing, and fail the comparison between slices).
    let dirs = get_floats(&o, tags::IMAGE_ORIENTATION_PATIENT)
        .filter(|v| v.len() == 6 && v.iter().all(|x| x.is_finite()))
        .map(|v| (v3(&v[0..3]), v3(&v[3..6])))
        .filter(|(r, c)| r.length() > 1e-6 && c.length() > 1e-6)
        .map(|(r, c)| (r.normalize(), c.normalize()));
    let pixel_spacing = get_floats(&o, tags::PIXEL_SPACING)
        .filter(|v| v.len() == 2 && v[0] > 0.0 && v[1] > 0.0)
        .map(|v| [v[1], v[0]]);
    let positive = |t: Tag| {
        get_floats(&o, t)
            .and_then(|v| v.first().copied())
            .filter(|&x| x > 0.0)
    };
    // RT dose scales its integers by DoseGridScaling (to Gy) instead.
    let dose = get_floats(&o, tags::DOSE_GRID_SCALING)
        .and_then(|v| v.first().copied())
        .filter(|&s| s > 0.0);
    let number = |tag: Tag, name: &str| {
        present_float(&o, tag)
            .map_err(|raw| invalid(path, format!("{name} '{raw}' is not a finite number")))
    };
    let slope = match number(tags::RESCALE_SLOPE, "RescaleSlope")? {
        // RT dose scales by DoseGridScaling where a slope of 0 stands.
        Some(s) if s == 0.0 && dose.is_some() => dose,
        Some(s) => Some(s),
        None => dose,
    }
    .unwrap_or(1.0);
    let intercept = number(tags::RESCALE_INTERCEPT, "RescaleIntercept")?.unwrap_or(0.0);
    // A rescale that cannot map stored values to data values is an error,
    // never a volume of NaN, infinities or a silent 1.
    if !(slope.is_finite() && slope != 0.0) {
        return Err(invalid(
            path,
            format!("RescaleSlope {slope} must be finite and non-zero (remove or fix the tag, e.g. dcmodify -m \"(0028,1053)=1\")"),
        ));
    }
    if !intercept.is_finite() {
        return Err(invalid(
            path,
            format!("RescaleIntercept {intercept} must be finite"),
        ));
    }
    let bits_allocated = get_int(&o, tags::BITS_ALLOCATED).unwrap_or(16) as u16;
    let bits_stored = get_int(&o, tags::BITS_STORED).unwrap_or(bits_allocated as i64);
    if !(1..=bits_allocated as i64).contains(&bits_stored) {
        return Err(invalid(
            path,
            format!("BitsStored {bits_stored} must lie in 1..=BitsAllocated ({bits_allocated})"),
        ));
    }
    Ok(Some(Slice {
        path: path.to_path_buf(),
        series: get_str(&o, tags::SERIES_INSTANCE_UID).unwrap_or_default(),
        description: get_str(&o, tags::SERIES_DESCRIPTION).unwrap_or_default(),
        rows: rows as usize,
        cols: cols as usize,
        frames: get_int(&o, tags::NUMBER_OF_FRAMES).unwrap_or(1).max(1) as usize,
        position,
        dirs,
        pixel_spacing,
        between: positive(tags::SPACING_BETWEEN_SLICES),
        thickness: positive(tags::SLICE_THICKNESS),
        rescale: (slope, intercept),
        instance: get_int(&o, tags::INSTANCE_NUMBER),
        bits_allocated,
        bits_stored: bits_stored as u16,
        signed: get_int(&o, tags::PIXEL_REPRESENTATION) == Some(1),
        samples: get_int(&o, tags::SAMPLES_PER_PIXEL).unwrap_or(1) as u16,
        photometric: get_str(&o, tags::PHOTOMETRIC_INTERPRETATION).unwrap_or_default(),
        transfer_syntax: o
            .meta()
            .transfer_syntax()
            .trim_end_matches('\0')
            .to_string(),
        frame_offsets: get_floats(&o, tags::GRID_FRAME_OFFSET_VECTOR),
    }))
}

/// A volume from a folder of slices, or from one file: a multi-frame
/// volume, or a slice whose folder holds the rest of its series.
pub fn read(path: &Path) -> VolumeResult<Volume> {
    if path.is_dir() {
        return read_dir(path, None);
    }
    let Some(first) = read_header(path)? else {
        return Err(invalid(path, "a DICOM file with no image (Rows/Columns)"));
    };
    if first.frames > 1 {
        return read_series(path, vec![first], Vec::new());
    }
    let dir = path.parent().filter(|d| !d.as_os_str().is_empty());
    let dir = dir.unwrap_or(Path::new("."));
    let mut v = read_dir(dir, Some(&first))?;
    if v.dims[2] > 1 {
        v.notes.push(format!(
            "{}: one slice of a series: read its {} slices in {}",
            path.display(),
            v.dims[2],
            dir.display()
        ));
    }
    Ok(v)
}

/// A series from a list of files (the scene's `files`), named by `name`.
pub fn read_files(name: &Path, files: &[PathBuf]) -> VolumeResult<Volume> {
    if files.is_empty() {
        return Err(invalid(name, "`files` lists no DICOM files"));
    }
    let mut slices = Vec::new();
    for f in files {
        if !f.is_file() {
            return Err(invalid(f, "file not found (listed in `files`)"));
        }
        if !is_dicom(f) {
            return Err(invalid(
                f,
                "not a DICOM file (no DICM magic after the 128-byte preamble)",
            ));
        }
        match read_header(f)? {
            Some(s) => slices.push(s),
            None => return Err(invalid(f, "a DICOM file with no image (Rows/Columns)")),
        }
    }
    let (slices, notes) = pick_series(name, slices)?;
    read_series(name, slices, notes)
}

fn read_dir(dir: &Path, like: Option<&Slice>) -> VolumeResult<Volume> {
    let mut entries: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(super::io_err(dir))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .collect();
    entries.sort();
    if entries.len() > MAX_FILES {
        return Err(invalid(
            dir,
            format!(
                "holds {} entries, more than the {MAX_FILES} rtvg looks at",
                entries.len()
            ),
        ));
    }
    let (mut skipped, mut subdirs) = (0usize, Vec::new());
    let mut slices = Vec::new();
    let mut broken = Vec::new();
    for p in &entries {
        if p.is_dir() {
            subdirs.push(p.clone());
            continue;
        }
        if !is_dicom(p) {
            skipped += 1;
            continue;
        }
        // Reading the series of a named slice, a damaged file is skipped
        // with a note: it may belong to another series, and one bad file
        // does not spoil its neighbours (a slice missing inside the series
        // is still a gap error). Reading a whole folder, it is an error.
        match read_header(p) {
            Ok(Some(s)) => {
                if like.is_none_or(|l| l.series == s.series && s.frames == 1) {
                    slices.push(s)
                }
            }
            Ok(None) => skipped += 1,
            Err(e) if like.is_some() => broken.push(e),
            Err(e) => return Err(e),
        }
    }
    if slices.is_empty() {
        if let Some(e) = broken.into_iter().next() {
            return Err(e);
        }
        // What the folder is, or what it holds instead (a Zarr store, a
        // TIFF stack, VTK files).
        if let Some(kind) = super::sniff(dir) {
            return Err(invalid(
                dir,
                format!(
                    "{kind}, which rtvg does not read; rtvg reads {}",
                    super::READ_FORMATS
                ),
            ));
        }
        let mut kinds: Vec<(&str, usize)> = Vec::new();
        for p in entries.iter().filter(|p| !p.is_dir()).take(256) {
            if let Some(k) = super::sniff(p) {
                match kinds.iter_mut().find(|(n, _)| *n == k) {
                    Some((_, c)) => *c += 1,
                    None => kinds.push((k, 1)),
                }
            }
        }
        let mut msg = "no DICOM image files in this folder".to_string();
        if let Some((k, c)) = kinds.iter().max_by_key(|(_, c)| *c) {
            msg += &format!("; it holds {c} file(s) of another kind, e.g. {k}");
        }
        let with: Vec<String> = subdirs
            .iter()
            .filter(|d| {
                std::fs::read_dir(d)
                    .map(|r| {
                        r.filter_map(|e| e.ok())
                            .take(64)
                            .any(|e| is_dicom(&e.path()))
                    })
                    .unwrap_or(false)
            })
            .take(4)
            .map(|d| d.display().to_string())
            .collect();
        if !with.is_empty() {
            msg += &format!("; these subfolders hold some: {}", with.join(", "));
        }
        return Err(invalid(dir, msg));
    }
    let (slices, mut notes) = pick_series(dir, slices)?;
    if let Some(first) = broken.first() {
        notes.push(format!(
            "{}: skipped {} damaged DICOM file(s), the first: {first}",
            dir.display(),
            broken.len()
        ));
    }
    if skipped > 0 {
        notes.push(format!(
            "{}: skipped {skipped} file(s) that are not DICOM images",
            dir.display()
        ));
    }
    let mut v = read_series(dir, slices, notes)?;
    v.path = Some(dir.to_path_buf());
    Ok(v)
}

/// Keeps the series with the most slices; notes the others.
fn pick_series(name: &Path, slices: Vec<Slice>) -> VolumeResult<(Vec<Slice>, Vec<String>)> {
    let mut groups: Vec<(String, Vec<Slice>)> = Vec::new();
    for s in slices {
        match groups.iter_mut().find(|g| g.0 == s.series) {
            Some(g) => g.1.push(s),
            None => groups.push((s.series.clone(), vec![s])),
        }
    }
    groups.sort_by(|a, b| b.1.len().cmp(&a.1.len()).then(a.0.cmp(&b.0)));
    let mut notes = Vec::new();
    if groups.len() > 1 {
        let others: Vec<String> = groups[1..]
            .iter()
            .map(|(uid, s)| {
                let d = &s[0].description;
                if d.is_empty() {
                    format!("{uid} ({} slices)", s.len())
                } else {
                    format!("{uid} \"{d}\" ({} slices)", s.len())
                }
            })
            .collect();
        notes.push(format!(
            "{}: {} series here: read {} ({} slices); left out {} (give one its own folder, or list its files in the scene's `files`, to read it)",
            name.display(),
            groups.len(),
            groups[0].0,
            groups[0].1.len(),
            others.join(", ")
        ));
    }
    Ok((groups.swap_remove(0).1, notes))
}

fn read_series(
    name: &Path,
    mut slices: Vec<Slice>,
    mut notes: Vec<String>,
) -> VolumeResult<Volume> {
    let first = slices[0].clone();
    let multi = first.frames > 1;
    if multi && slices.len() > 1 {
        return Err(invalid(
            &slices[1].path,
            "a series mixing multi-frame files with others: give the multi-frame file alone",
        ));
    }
    // Every slice must match the first in size, pixel format, orientation
    // and pixel spacing.
    for s in &slices[1..] {
        let differ = |what: &str, a: String, b: String| {
            invalid(
                &s.path,
                format!(
                    "{what} {a} differs from {b} in {} (the series' first slice)",
                    first.path.display()
                ),
            )
        };
        if (s.cols, s.rows) != (first.cols, first.rows) {
            return Err(differ(
                "size",
                format!("{}×{}", s.cols, s.rows),
                format!("{}×{}", first.cols, first.rows),
            ));
        }
        if (s.bits_allocated, s.signed, s.samples)
            != (first.bits_allocated, first.signed, first.samples)
        {
            return Err(differ(
                "pixel format (bits allocated, signed, samples)",
                format!("{:?}", (s.bits_allocated, s.signed, s.samples)),
                format!("{:?}", (first.bits_allocated, first.signed, first.samples)),
            ));
        }
        if let (Some(a), Some(b)) = (s.dirs, first.dirs) {
            if a.0.dot(b.0) < 0.9999 || a.1.dot(b.1) < 0.9999 {
                return Err(differ(
                    "ImageOrientationPatient",
                    format!("{:?}", [a.0, a.1]),
                    format!("{:?}", [b.0, b.1]),
                ));
            }
        }
        if let (Some(a), Some(b)) = (s.pixel_spacing, first.pixel_spacing) {
            if (a[0] - b[0]).abs() > 1e-4 * b[0] || (a[1] - b[1]).abs() > 1e-4 * b[1] {
                return Err(differ("PixelSpacing", format!("{a:?}"), format!("{b:?}")));
            }
        }
    }
    if first.samples != 1 {
        return Err(invalid(
            &first.path,
            format!(
                "{} samples per pixel ({}): only greyscale images make a volume",
                first.samples, first.photometric
            ),
        ));
    }
    if !matches!(first.bits_allocated, 8 | 16 | 32) {
        return Err(invalid(
            &first.path,
            format!("BitsAllocated {} is not 8, 16 or 32", first.bits_allocated),
        ));
    }
    // The slice normal, and the order along it.
    let normal = first
        .dirs
        .map(|(r, c)| r.cross(c))
        .filter(|n| n.length() > 0.5);
    let mut z_spacing = None;
    // The slice axis's direction along the normal: reversed for frames at
    // decreasing offsets.
    let mut k_sign = 1.0;
    if multi {
        if let Some(off) = first
            .frame_offsets
            .as_ref()
            .filter(|o| o.len() == first.frames)
        {
            let mut d: Vec<f64> = off.windows(2).map(|w| (w[1] - w[0]).abs()).collect();
            d.sort_by(f64::total_cmp);
            if d[0] > 0.0 {
                z_spacing = Some(d[d.len() / 2]);
                if off[1] < off[0] {
                    k_sign = -1.0;
                }
            }
        }
    }
    if !multi {
        let all_pos = slices.iter().all(|s| s.position.is_some());
        if let (Some(n), true) = (normal, all_pos) {
            let key = |s: &Slice| s.position.unwrap().dot(n);
            slices.sort_by(|a, b| key(a).total_cmp(&key(b)));
            let z: Vec<f64> = slices.iter().map(key).collect();
            if slices.len() > 1 {
                let mut d: Vec<f64> = z.windows(2).map(|w| w[1] - w[0]).collect();
                let tol = 1e-3 * (z[z.len() - 1] - z[0]).abs().max(1e-6) / z.len() as f64;
                if let Some(k) = d.iter().position(|&x| x <= tol) {
                    return Err(invalid(
                        &slices[k + 1].path,
                        format!(
                            "at the same position ({:.4} along the slice normal) as {}: a duplicate slice, or two series with one SeriesInstanceUID",
                            z[k],
                            slices[k].path.display()
                        ),
                    ));
                }
                let steps = d.clone();
                d.sort_by(f64::total_cmp);
                let median = d[d.len() / 2];
                z_spacing = Some(median);
                let gaps: Vec<String> = steps
                    .iter()
                    .enumerate()
                    .filter(|(_, &x)| x > 1.5 * median)
                    .map(|(k, x)| format!("{:.3} → {:.3} ({x:.3})", z[k], z[k + 1]))
                    .collect();
                if !gaps.is_empty() {
                    notes.push(format!(
                        "{}: {} gap(s) in the slice positions (missing slices?): {}{}; slices are {median:.4} apart elsewhere and rtvg spaces all evenly, so what lies beyond a gap is shifted",
                        name.display(),
                        gaps.len(),
                        gaps.iter().take(4).cloned().collect::<Vec<_>>().join(", "),
                        if gaps.len() > 4 { ", …" } else { "" }
                    ));
                } else if d[d.len() - 1] - d[0] > 0.01 * median {
                    notes.push(format!(
                        "{}: slice spacing varies from {:.4} to {:.4}; the median {median:.4} is used",
                        name.display(),
                        d[0],
                        d[d.len() - 1]
                    ));
                }
            }
        } else {
            slices.sort_by_key(|s| s.instance.unwrap_or(i64::MAX));
            if slices.len() > 1 {
                notes.push(format!(
                    "{}: no ImagePositionPatient/ImageOrientationPatient on every slice: ordered by InstanceNumber, orientation unknown",
                    name.display()
                ));
            }
        }
    }
    let nz = if multi { first.frames } else { slices.len() };
    let z_spacing = match z_spacing.or(first.between).or(first.thickness) {
        Some(z) => z,
        None => {
            if nz > 1 {
                notes.push(super::no_spacing_note(
                    name,
                    "no slice positions, SpacingBetweenSlices or SliceThickness",
                ));
            }
            1.0
        }
    };
    let [sx, sy] = match first.pixel_spacing {
        Some(p) => p,
        None => {
            notes.push(super::no_spacing_note(name, "no PixelSpacing"));
            [1.0, 1.0]
        }
    };
    let dims = [first.cols, first.rows, nz];
    let rescales_agree = slices.iter().all(|s| s.rescale == first.rescale);
    let dtype = match (first.bits_allocated, first.signed) {
        _ if !rescales_agree => DType::F32,
        (8, false) => DType::U8,
        (8, true) | (16, true) => DType::I16,
        (16, false) => DType::U16,
        _ => DType::F32,
    };
    check_dims(name, dims, dtype)?;
    // Decode.
    let per = first.cols * first.rows;
    let mut store_u8 = Vec::new();
    let mut store_u16 = Vec::new();
    let mut store_i16 = Vec::new();
    let mut store_f32 = Vec::new();
    for s in &slices {
        let vals = decode(s, per * if multi { first.frames } else { 1 })?;
        match dtype {
            DType::U8 => store_u8.extend(vals.iter().map(|&v| v as u8)),
            DType::U16 => store_u16.extend(vals.iter().map(|&v| v as u16)),
            DType::I16 => store_i16.extend(vals.iter().map(|&v| v as i16)),
            DType::F32 if rescales_agree => store_f32.extend(vals.iter().map(|&v| v as f32)),
            DType::F32 => {
                let (a, b) = s.rescale;
                store_f32.extend(vals.iter().map(|&v| (a * v + b) as f32))
            }
        }
    }
    let data = match dtype {
        DType::U8 => VoxelData::U8(store_u8),
        DType::U16 => VoxelData::U16(store_u16),
        DType::I16 => VoxelData::I16(store_i16),
        DType::F32 => VoxelData::F32(store_f32),
    };
    let mut v = Volume::new(name, dims, [sx, sy, z_spacing], data)?;
    if rescales_agree {
        if first.rescale != (1.0, 0.0) {
            v.value_map = Some(first.rescale);
        }
    } else {
        notes.push(format!(
            "{}: RescaleSlope/Intercept differ between slices: each slice rescaled, stored as f32",
            name.display()
        ));
    }
    if !first.photometric.starts_with("MONOCHROME") && !first.photometric.is_empty() {
        notes.push(format!(
            "{}: PhotometricInterpretation {}: the stored values (e.g. palette indices) are rendered as they are",
            name.display(),
            first.photometric
        ));
    }
    if first.photometric == "MONOCHROME1" {
        notes.push(format!(
            "{}: MONOCHROME1 (low values display white): values are used as stored",
            name.display()
        ));
    }
    if let (Some((r, c)), Some(n)) = (first.dirs, normal) {
        // LPS → RAS: negate x and y.
        let ras = |d: DVec3| DVec3::new(-d.x, -d.y, d.z);
        v.orientation =
            Orientation::from_columns([ras(r), ras(c), ras(k_sign * n)], "ImageOrientationPatient");
        if let Some(o) = &v.orientation {
            if o.oblique_deg > 0.5 {
                notes.push(format!(
                    "{}: oblique slices: axes rounded to the nearest anatomical axis by up to {:.1}° (rtvg applies only axis permutations and flips)",
                    name.display(),
                    o.oblique_deg
                ));
            }
        }
    }
    v.notes.extend(notes);
    Ok(v)
}

/// A slice's (or a multi-frame file's) stored values, `n` of them,
/// masked to BitsStored and sign-extended.
fn decode(s: &Slice, n: usize) -> VolumeResult<Vec<f64>> {
    use dicom_pixeldata::PixelDecoder;
    let o = open(&s.path, false)?;
    let rle;
    let decoded;
    let bytes: &[u8] = if s.transfer_syntax == RLE_LOSSLESS {
        // rtvg's own RLE decoder: every length checked (the library's
        // indexed past a short segment on a fuzzed file).
        let frags = o
            .element(tags::PIXEL_DATA)
            .ok()
            .and_then(|e| e.value().fragments())
            .ok_or_else(|| invalid(&s.path, "RLE pixel data without fragments"))?;
        rle = decode_rle(s, frags)?;
        &rle
    } else {
        // A JPEG frame must be the image the header describes: a smaller
        // one would be padded into Rows x Columns by the decoder.
        if s.transfer_syntax.starts_with("1.2.840.10008.1.2.4.") {
            let frags = o
                .element(tags::PIXEL_DATA)
                .ok()
                .and_then(|e| e.value().fragments());
            for f in frags.into_iter().flatten() {
                if let Some((h, w)) = jpeg_frame_size(f) {
                    if (h as usize, w as usize) != (s.rows, s.cols) {
                        return Err(invalid(
                            &s.path,
                            format!(
                                "a JPEG frame of {w}x{h} pixels in an image of Columns x Rows {}x{}",
                                s.cols, s.rows
                            ),
                        ));
                    }
                }
            }
        }
        decoded = guarded(|| o.decode_pixel_data())
            .map_err(|p| {
                invalid(
                    &s.path,
                    format!("the pixel data decoder failed on this file ({p}): corrupt data?"),
                )
            })?
            .map_err(|e| {
                let ts = &s.transfer_syntax;
                let name = dicom_transfer_name(ts);
                invalid(
                    &s.path,
                    format!(
                        "cannot decode the pixel data ({e}); transfer syntax {ts}{name}: rtvg reads native, deflated, RLE and JPEG baseline/lossless; convert others with `gdcmconv --raw IN OUT` or `dcmdjpeg IN OUT`"
                    ),
                )
            })?;
        decoded.data()
    };

    let ba = s.bits_allocated as usize / 8;
    if bytes.len() < n * ba {
        return Err(invalid(
            &s.path,
            format!(
                "truncated pixel data: {} bytes for {n} pixels of {ba} bytes",
                bytes.len()
            ),
        ));
    }
    let bits = (s.bits_stored as u32).clamp(1, 8 * ba as u32);
    let mask: u64 = if bits >= 64 {
        u64::MAX
    } else {
        (1u64 << bits) - 1
    };
    let sign = 1u64 << (bits - 1);
    let val = |u: u64| -> f64 {
        let u = u & mask;
        if s.signed && u & sign != 0 {
            u as f64 - (mask as f64 + 1.0)
        } else {
            u as f64
        }
    };
    Ok(match ba {
        1 => bytes[..n].iter().map(|&b| val(b as u64)).collect(),
        2 => bytes[..2 * n]
            .chunks_exact(2)
            .map(|c| val(u16::from_ne_bytes([c[0], c[1]]) as u64))
            .collect(),
        // Explicit VR big endian: the parser swapped the OW words, not
        // the 32-bit values they make up.
        _ if s.transfer_syntax == "1.2.840.10008.1.2.2" => bytes[..4 * n]
            .chunks_exact(4)
            .map(|c| {
                let hi = u16::from_ne_bytes([c[0], c[1]]) as u64;
                let lo = u16::from_ne_bytes([c[2], c[3]]) as u64;
                val(hi << 16 | lo)
            })
            .collect(),
        _ => bytes[..4 * n]
            .chunks_exact(4)
            .map(|c| val(u32::from_ne_bytes([c[0], c[1], c[2], c[3]]) as u64))
            .collect(),
    })
}

/// The (height, width) of the first JPEG frame header (SOF0..SOF15, not
/// DHT, JPG or DAC) in a fragment that starts a JPEG stream; None for any
/// other fragment.
fn jpeg_frame_size(b: &[u8]) -> Option<(u16, u16)> {
    if b.len() < 4 || b[0] != 0xff || b[1] != 0xd8 {
        return None;
    }
    let mut i = 2;
    while i + 4 <= b.len() {
        if b[i] != 0xff {
            return None;
        }
        let m = b[i + 1];
        if m == 0xff {
            i += 1; // fill byte
            continue;
        }
        let len = u16::from_be_bytes([b[i + 2], b[i + 3]]) as usize;
        if (0xc0..=0xcf).contains(&m) && !matches!(m, 0xc4 | 0xc8 | 0xcc) {
            let f = b.get(i + 4..i + 9)?;
            return Some((
                u16::from_be_bytes([f[1], f[2]]),
                u16::from_be_bytes([f[3], f[4]]),
            ));
        }
        if m == 0xda || len < 2 {
            return None; // scan data before any frame header
        }
        i += 2 + len;
    }
    None
}

const RLE_LOSSLESS: &str = "1.2.840.10008.1.2.5";

/// RLE Lossless (PS3.5 annex G), one fragment per frame: a 64-byte header
/// (segment count, then 15 segment offsets) and one PackBits segment per
/// byte of a sample, most significant first. Returns the frames as
/// little-endian samples. Greyscale only (one sample per pixel: the caller
/// has checked).
fn decode_rle(s: &Slice, frags: &[Vec<u8>]) -> VolumeResult<Vec<u8>> {
    let ba = (s.bits_allocated / 8) as usize;
    let px = s.rows * s.cols;
    let bad = |f: usize, m: String| invalid(&s.path, format!("RLE frame {f}: {m}"));
    if frags.len() < s.frames {
        return Err(invalid(
            &s.path,
            format!(
                "RLE pixel data has {} fragments for {} frames",
                frags.len(),
                s.frames
            ),
        ));
    }
    let mut out = vec![0u8; s.frames * px * ba];
    let mut plane = vec![0u8; px];
    for f in 0..s.frames {
        let frag = &frags[f];
        if frag.len() < 64 {
            return Err(bad(
                f,
                format!("{} bytes, shorter than the 64-byte header", frag.len()),
            ));
        }
        let word = |i: usize| u32::from_le_bytes([frag[i], frag[i + 1], frag[i + 2], frag[i + 3]]);
        let nseg = word(0) as usize;
        if nseg != ba {
            return Err(bad(
                f,
                format!(
                    "{nseg} segments, expected {ba} (one per byte of a {}-bit sample)",
                    8 * ba
                ),
            ));
        }
        for k in 0..nseg {
            let start = word(4 + 4 * k) as usize;
            let end = if k + 1 < nseg {
                word(8 + 4 * k) as usize
            } else {
                frag.len()
            };
            if !(64 <= start && start <= end && end <= frag.len()) {
                return Err(bad(
                    f,
                    format!(
                        "segment {k} spans bytes {start}..{end} of a {}-byte fragment",
                        frag.len()
                    ),
                ));
            }
            // PackBits: n >= 0 copies n + 1 bytes, -127..-1 repeats the next
            // byte 1 - n times, -128 is a no-op.
            let seg = &frag[start..end];
            let (mut i, mut o) = (0usize, 0usize);
            while o < px && i < seg.len() {
                let n = seg[i] as i8;
                i += 1;
                if n >= 0 {
                    let c = (n as usize + 1).min(px - o).min(seg.len() - i);
                    plane[o..o + c].copy_from_slice(&seg[i..i + c]);
                    i += n as usize + 1;
                    o += c;
                } else if n != -128 {
                    let Some(&b) = seg.get(i) else { break };
                    i += 1;
                    let c = (1 - n as isize) as usize;
                    let c = c.min(px - o);
                    plane[o..o + c].fill(b);
                    o += c;
                }
            }
            if o < px {
                return Err(bad(
                    f,
                    format!("segment {k} decodes to {o} of {px} bytes (truncated?)"),
                ));
            }
            // Segment k holds byte ba - 1 - k (little-endian position).
            let byte = ba - 1 - k;
            let base = f * px * ba;
            for (p, &b) in plane.iter().enumerate() {
                out[base + p * ba + byte] = b;
            }
        }
    }
    Ok(out)
}

/// Runs a third-party decoder, turning a panic on malformed data into an
/// error (the panic's message) instead of a crash; the panic is not
/// printed.
fn guarded<T>(f: impl FnOnce() -> T) -> Result<T, String> {
    use std::cell::Cell;
    thread_local!(static QUIET: Cell<bool> = const { Cell::new(false) });
    static HOOK: std::sync::Once = std::sync::Once::new();
    HOOK.call_once(|| {
        let previous = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            if !QUIET.with(|q| q.get()) {
                previous(info)
            }
        }));
    });
    QUIET.with(|q| q.set(true));
    let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(f));
    QUIET.with(|q| q.set(false));
    r.map_err(|p| {
        p.downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| p.downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "a panic".to_string())
    })
}

fn dicom_transfer_name(uid: &str) -> &'static str {
    match uid {
        "1.2.840.10008.1.2.4.51" => " (JPEG extended, 12-bit)",
        "1.2.840.10008.1.2.4.90" => " (JPEG 2000 lossless)",
        "1.2.840.10008.1.2.4.91" => " (JPEG 2000)",
        "1.2.840.10008.1.2.4.80" => " (JPEG-LS lossless)",
        "1.2.840.10008.1.2.4.81" => " (JPEG-LS near-lossless)",
        "1.2.840.10008.1.2.4.201" | "1.2.840.10008.1.2.4.202" | "1.2.840.10008.1.2.4.203" => {
            " (HTJ2K)"
        }
        _ => "",
    }
}
