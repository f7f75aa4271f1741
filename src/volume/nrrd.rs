//! NRRD reader and writer (teem's format): `type`, `dimension` 3, `sizes`,
//! `spacings` or `space directions` (axis lengths), `endian`, `encoding`
//! raw or gzip, attached data or a detached `data file`, `byte skip`,
//! `line skip`.

use super::{
    check_dims, invalid, io_err, read_exact_named, relative_to, DType, Volume, VolumeResult,
    VoxelData,
};
use std::collections::HashMap;
use std::io::{BufReader, Read, Write};
use std::path::Path;

/// A volume file opened for streaming: its geometry and a reader positioned
/// at the first voxel (decoded stream for gzip).
pub struct Stream {
    pub dims: [usize; 3],
    pub spacing: [f64; 3],
    pub dtype: DType,
    pub big_endian: bool,
    pub reader: Box<dyn Read>,
    /// The anatomical orientation the header gives (not applied: a stream
    /// is read in storage order).
    pub orientation: Option<super::orient::Orientation>,
}

/// Opens an NRRD for streaming (raw or gzip, attached or detached data).
pub fn open_stream(path: &Path) -> VolumeResult<Stream> {
    let (dims, spacing, dtype, big_endian, reader, _, orientation, _) = parse(path)?;
    Ok(Stream {
        dims,
        spacing: spacing.unwrap_or([1.0; 3]),
        dtype,
        big_endian,
        reader,
        orientation,
    })
}

/// dims, spacing (None: the header gives none), dtype, big endian, the data
/// reader, whether trailing data must be checked, the anatomical
/// orientation, notes on what the header says that rtvg does not apply.
type Parsed = (
    [usize; 3],
    Option<[f64; 3]>,
    DType,
    bool,
    Box<dyn Read>,
    bool,
    Option<super::orient::Orientation>,
    Vec<String>,
);

/// Reads through the next newline; false when the stream ended first
/// with nothing read.
fn skip_line(r: &mut dyn Read) -> std::io::Result<bool> {
    let mut b = [0u8; 1];
    let mut any = false;
    loop {
        if r.read(&mut b)? == 0 {
            return Ok(any);
        }
        any = true;
        if b[0] == b'\n' {
            return Ok(true);
        }
    }
}

/// The reader positioned at the first voxel: the attached data after the
/// header (`r`) or the detached `data file`, past `line skip` lines and
/// `byte skip` bytes (of the decompressed stream with gzip; -1: the last
/// bytes, by seeking), decoded for gzip; and whether trailing data must be
/// checked (attached data, raw or gzip).
fn data_reader<'a>(
    path: &Path,
    r: BufReader<std::fs::File>,
    get: &dyn Fn(&str) -> Option<&'a str>,
    n: usize,
    dtype: DType,
) -> VolumeResult<(Box<dyn Read>, bool)> {
    let encoding = get("encoding").unwrap_or("raw").to_ascii_lowercase();
    // Skips are counts: junk is an error, not 0.
    let skip = |key: &str| -> VolumeResult<i64> {
        match get(key) {
            None => Ok(0),
            Some(v) => v
                .trim()
                .parse::<i64>()
                .map_err(|_| invalid(path, format!("{key} '{}' is not an integer", v))),
        }
    };
    let byte_skip = skip("byte skip")?;
    let line_skip = skip("line skip")?;
    if byte_skip < -1 {
        return Err(invalid(
            path,
            format!("byte skip {byte_skip}: must be -1 (data at the end) or >= 0"),
        ));
    }
    if line_skip < 0 {
        return Err(invalid(
            path,
            format!("line skip {line_skip}: must be >= 0"),
        ));
    }
    let nbytes = n * dtype.size();

    let data_file = get("data file").or_else(|| get("datafile"));
    let data_path = match data_file {
        Some(df) => {
            if df.starts_with("LIST") || df.contains('%') {
                return Err(invalid(
                    path,
                    format!("data file '{}': multi-file data is not supported", df),
                ));
            }
            Some(relative_to(path, df))
        }
        None => None,
    };
    let gzip = match encoding.as_str() {
        "raw" => false,
        "gzip" | "gz" => true,
        other => {
            return Err(invalid(
                path,
                format!(
                    "encoding '{}' is not supported (supported: raw, gzip)",
                    other
                ),
            ));
        }
    };
    if byte_skip == -1 {
        // The data are the file's last bytes (raw only, per the format):
        // seek there, without reading what comes before.
        if gzip {
            return Err(invalid(
                path,
                "byte skip -1 needs encoding raw (a compressed stream has no known end)",
            ));
        }
        let dp = data_path.as_deref().unwrap_or(path);
        return Ok((Box::new(super::open_tail(path, dp, nbytes)?), false));
    }
    let mut reader: Box<dyn Read> = match &data_path {
        Some(dp) => {
            let f = super::open_regular(dp)
                .map_err(|e| invalid(path, format!("detached data file: {e}")))?;
            Box::new(BufReader::new(f))
        }
        None => Box::new(r),
    };
    // Lines before the data (of the file as stored); the data ending first
    // is an error, not a loop over end-of-file.
    for done in 0..line_skip {
        if !skip_line(&mut reader).map_err(io_err(path))? {
            return Err(invalid(
                path,
                format!("line skip {line_skip}: the data ends after {done} lines"),
            ));
        }
    }
    let attached = data_path.is_none();
    let mut reader: Box<dyn Read> = if gzip {
        Box::new(flate2::read::MultiGzDecoder::new(reader))
    } else {
        reader
    };
    // Bytes before the data: of the decompressed stream with gzip (the
    // format's rule), of the file with raw.
    if byte_skip > 0 {
        super::skip_bytes(path, &mut reader, byte_skip as u64, "byte skip")?;
    }
    // Attached data, raw or decompressed, ends where the header says.
    Ok((reader, attached))
}

fn parse(path: &Path) -> VolumeResult<Parsed> {
    let file = super::open_regular(path)?;
    let mut r = BufReader::new(file);
    // The magic is checked on raw bytes: a binary file is "not an NRRD
    // file", not a UTF-8 complaint or a search for a newline.
    let mut magic = Vec::new();
    Read::take(&mut r, 7)
        .read_to_end(&mut magic)
        .map_err(io_err(path))?;
    if magic != b"NRRD000" {
        return Err(invalid(
            path,
            "not an NRRD file (first line must start with NRRD000)",
        ));
    }
    let first = super::read_header_line(&mut r, path, "NRRD")?.unwrap_or_default();
    if first.len() > 8 {
        return Err(invalid(
            path,
            "not an NRRD file (first line must start with NRRD000)",
        ));
    }
    let mut fields: HashMap<String, (String, usize)> = HashMap::new();
    let mut line_no = 1;
    loop {
        let Some(line) = super::read_header_line(&mut r, path, "NRRD")? else {
            break; // end of file: detached header
        };
        line_no += 1;
        let line = line.as_str();
        if line.is_empty() {
            break;
        }
        if line.starts_with('#') || line.contains(":=") {
            continue;
        }
        let Some((k, v)) = line.split_once(": ") else {
            return Err(invalid(
                path,
                format!("line {line_no}: expected 'field: value', got '{line}'"),
            ));
        };
        fields.insert(
            k.trim().to_ascii_lowercase(),
            (v.trim().to_string(), line_no),
        );
        if line_no > 10_000 {
            return Err(invalid(path, "header has more than 10000 lines"));
        }
    }
    let get = |k: &str| fields.get(k).map(|(v, _)| v.as_str());
    let req =
        |k: &str| get(k).ok_or_else(|| invalid(path, format!("missing required field '{k}'")));

    let ty = req("type")?;
    let dtype = DType::parse(ty).ok_or_else(|| {
        invalid(
            path,
            format!("type '{ty}' is not supported (supported: uint8, uint16, int16, float)"),
        )
    })?;
    let dim: usize = req("dimension")?
        .parse()
        .map_err(|_| invalid(path, "field 'dimension' is not an integer"))?;
    let sizes: Vec<usize> = req("sizes")?
        .split_whitespace()
        .map(|s| {
            s.parse::<usize>()
                .map_err(|_| invalid(path, format!("sizes: '{s}' is not a non-negative integer")))
        })
        .collect::<VolumeResult<_>>()?;
    if sizes.len() != dim {
        return Err(invalid(
            path,
            format!("dimension is {dim} but sizes lists {} values", sizes.len()),
        ));
    }
    // A leading axis of size 1 (a scalar "channel" axis) is accepted.
    let (sizes, skip_axis) = if dim == 4 && sizes[0] == 1 {
        (sizes[1..].to_vec(), 1)
    } else if dim == 3 {
        (sizes, 0)
    } else {
        return Err(invalid(
            path,
            format!("only 3D scalar volumes are supported (dimension {dim}, sizes {sizes:?})"),
        ));
    };
    let dims = [sizes[0], sizes[1], sizes[2]];
    let n = super::check_dims_streamed(path, dims)?;

    let mut spacing = [1.0f64; 3];
    // The axis vectors of `space directions`, for the orientation.
    let mut axes: Vec<glam::DVec3> = Vec::new();
    let given = get("spacings").is_some() || get("space directions").is_some();
    if let Some(s) = get("spacings") {
        let vals: Vec<&str> = s.split_whitespace().skip(skip_axis).collect();
        if vals.len() != 3 {
            return Err(invalid(
                path,
                format!("spacings: expected 3 values, got '{s}'"),
            ));
        }
        for (a, v) in vals.iter().enumerate() {
            spacing[a] = if v.eq_ignore_ascii_case("nan") {
                1.0
            } else {
                v.parse()
                    .map_err(|_| invalid(path, format!("spacings: '{v}' is not a number")))?
            };
        }
    } else if let Some(s) = get("space directions") {
        let mut vecs = Vec::new();
        let mut rest = s;
        while let Some(start) = rest.find(['(', 'n']) {
            if rest[start..].starts_with("none") {
                rest = &rest[start + 4..];
                continue;
            }
            let end = rest[start..].find(')').ok_or_else(|| {
                invalid(path, format!("space directions: unbalanced '(' in '{s}'"))
            })?;
            let inner = &rest[start + 1..start + end];
            let comps: Vec<f64> = inner
                .split(',')
                .map(|c| {
                    c.trim().parse::<f64>().map_err(|_| {
                        invalid(path, format!("space directions: '{c}' is not a number"))
                    })
                })
                .collect::<VolumeResult<_>>()?;
            vecs.push(comps.iter().map(|c| c * c).sum::<f64>().sqrt());
            if comps.len() == 3 {
                axes.push(glam::DVec3::new(comps[0], comps[1], comps[2]));
            }
            rest = &rest[start + end + 1..];
        }
        if vecs.len() != 3 {
            return Err(invalid(
                path,
                format!(
                    "space directions: expected 3 vectors, got {} in '{s}'",
                    vecs.len()
                ),
            ));
        }
        spacing = [vecs[0], vecs[1], vecs[2]];
    }
    super::check_spacing(path, spacing)?;
    let spacing = given.then_some(spacing);
    // An anatomical `space` makes the directions RAS directions (LPS and
    // LAS negate x and y, or x); other spaces (scanner-xyz,
    // 3D-right-handed) give no orientation.
    let sign = match get("space").map(|s| s.trim().to_ascii_lowercase()) {
        Some(s) if s == "right-anterior-superior" || s == "ras" => Some([1.0, 1.0, 1.0]),
        Some(s) if s == "left-posterior-superior" || s == "lps" => Some([-1.0, -1.0, 1.0]),
        Some(s) if s == "left-anterior-superior" || s == "las" => Some([-1.0, 1.0, 1.0]),
        _ => None,
    };
    let orientation = match (sign, axes.len()) {
        (Some(sg), 3) => {
            let ras = |d: glam::DVec3| d * glam::DVec3::from_array(sg);
            super::orient::Orientation::from_columns(
                [ras(axes[0]), ras(axes[1]), ras(axes[2])],
                "NRRD space directions",
            )
        }
        _ => None,
    };

    let big_endian = match get("endian") {
        None => false,
        Some(e) if e.eq_ignore_ascii_case("little") => false,
        Some(e) if e.eq_ignore_ascii_case("big") => true,
        Some(e) => {
            return Err(invalid(
                path,
                format!("endian '{e}' must be 'little' or 'big'"),
            ))
        }
    };
    // Axes that are not at right angles: rtvg's voxels are boxes, so the
    // volume is sheared back to one; said, with the angle.
    let mut notes = Vec::new();
    if axes.len() == 3 {
        let mut worst = 0.0f64;
        for (a, b) in [(0, 1), (0, 2), (1, 2)] {
            let (u, v) = (axes[a].normalize_or_zero(), axes[b].normalize_or_zero());
            worst = worst.max(90.0 - u.dot(v).abs().clamp(0.0, 1.0).acos().to_degrees());
        }
        if worst > 0.01 {
            notes.push(format!(
                "{}: the space directions are not orthogonal (two axes {:.2}° off a right angle): rendered as a box with the axes' lengths as spacing, the shear not applied",
                path.display(),
                worst
            ));
        }
    }
    let (reader, check_tail) = data_reader(path, r, &get, n, dtype)?;
    Ok((
        dims,
        spacing,
        dtype,
        big_endian,
        reader,
        check_tail,
        orientation,
        notes,
    ))
}

pub fn read(path: &Path) -> VolumeResult<Volume> {
    let (dims, spacing, dtype, big_endian, mut reader, check_tail, orientation, notes) =
        parse(path)?;
    let nbytes = check_dims(path, dims, dtype)? * dtype.size();
    let bytes = read_exact_named(path, &mut reader, nbytes).map_err(|e| match e {
        super::VolumeError::Io {
            path,
            error: source,
        } => super::VolumeError::Invalid {
            path,
            msg: format!("data is corrupt or truncated: {source}"),
        },
        e => e,
    })?;
    if check_tail {
        check_trailing(path, &mut reader, true)?;
    }
    let mut v = Volume::new(
        path,
        dims,
        spacing.unwrap_or([1.0; 3]),
        VoxelData::from_bytes(dtype, &bytes, big_endian),
    )?;
    if spacing.is_none() {
        v.notes.push(super::no_spacing_note(
            path,
            "no `spacings` or `space directions`",
        ));
    }
    v.orientation = orientation;
    v.notes.extend(notes);
    if let Some(o) = v.orientation.as_ref().filter(|o| o.oblique_deg > 0.5) {
        v.notes.push(format!(
            "{}: the space directions are oblique: axes rounded to the nearest anatomical axis by up to {:.1}° (rtvg applies only axis permutations and flips)",
            path.display(),
            o.oblique_deg
        ));
    }
    Ok(v)
}

/// Raw attached data must not be longer than the header says (a size
/// mismatch): reports the excess instead of silently ignoring it.
fn check_trailing(path: &Path, r: &mut dyn Read, attached: bool) -> VolumeResult<()> {
    let mut extra = [0u8; 1];
    // With gzip, bytes after the compressed stream that are not another
    // gzip member fail to decode: trailing junk, reported as such.
    let more_data = |e: std::io::Error| {
        invalid(
            path,
            format!("data after the voxels the header describes ({e})"),
        )
    };
    if attached && r.read(&mut extra).map_err(more_data)? > 0 {
        // Counted up to 1 MiB: the excess is reported, not read.
        let more = std::io::copy(&mut r.take(1 << 20), &mut std::io::sink()).unwrap_or(0);
        return Err(invalid(
            path,
            format!(
                "header/size mismatch: {}{} bytes follow the voxels the header describes",
                if more >= 1 << 20 { "more than " } else { "" },
                more + 1
            ),
        ));
    }
    Ok(())
}

/// Writes `v` as NRRD with `spacings` (the stored voxels, storage order).
pub fn write(v: &Volume, path: &Path, gzip: bool) -> VolumeResult<()> {
    write_with(v, path, gzip, false)
}

/// `write`, and a volume shown in RAS+ (its orientation applied at load:
/// voxels reordered into right, anterior, superior) says so: `space:
/// right-anterior-superior` with axis-aligned `space directions`, which
/// rtvg and other readers take as that orientation.
pub fn write_anatomical(v: &Volume, path: &Path, gzip: bool) -> VolumeResult<()> {
    write_with(
        v,
        path,
        gzip,
        v.orientation.as_ref().is_some_and(|o| o.applied),
    )
}

fn write_with(v: &Volume, path: &Path, gzip: bool, ras: bool) -> VolumeResult<()> {
    let ty = match v.dtype() {
        DType::U8 => "uint8",
        DType::U16 => "uint16",
        DType::I16 => "int16",
        DType::F32 => "float",
    };
    let mut f = std::io::BufWriter::new(std::fs::File::create(path).map_err(io_err(path))?);
    let [sx, sy, sz] = v.spacing;
    let geometry = if ras {
        format!(
            "space: right-anterior-superior\nspace directions: ({sx},0,0) (0,{sy},0) (0,0,{sz})\n"
        )
    } else {
        format!("spacings: {sx} {sy} {sz}\n")
    };
    let header = format!(
        "NRRD0004\n# written by rtvg\ntype: {ty}\ndimension: 3\nsizes: {} {} {}\n{geometry}endian: little\nencoding: {}\n\n",
        v.dims[0],
        v.dims[1],
        v.dims[2],
        if gzip { "gzip" } else { "raw" }
    );
    f.write_all(header.as_bytes()).map_err(io_err(path))?;
    let mut bytes = v.data.to_gpu_bytes();
    bytes.truncate(v.voxel_count() * v.dtype().size());
    if gzip {
        let mut enc = flate2::write::GzEncoder::new(f, flate2::Compression::fast());
        enc.write_all(&bytes).map_err(io_err(path))?;
        enc.finish().map_err(io_err(path))?;
    } else {
        f.write_all(&bytes).map_err(io_err(path))?;
    }
    Ok(())
}
