//! MetaImage reader (.mhd header with a detached file, or .mha with the data
//! attached after `ElementDataFile = LOCAL`): `NDims` 3, `DimSize`,
//! `ElementSpacing` (or `ElementSize`), `ElementType` MET_UCHAR / MET_USHORT /
//! MET_SHORT / MET_FLOAT, `BinaryDataByteOrderMSB`, `CompressedData` (zlib),
//! `HeaderSize`.

use super::{
    check_dims, invalid, read_exact_named, relative_to, DType, Volume, VolumeResult, VoxelData,
};
use std::collections::HashMap;
use std::io::{BufReader, Read};
use std::path::Path;

pub fn read(path: &Path) -> VolumeResult<Volume> {
    let file = super::open_regular(path)?;
    let mut r = BufReader::new(file);
    let mut fields: HashMap<String, String> = HashMap::new();
    let mut line_no = 0;
    loop {
        let Some(line) = super::read_header_line(&mut r, path, "MetaImage")? else {
            break;
        };
        line_no += 1;
        if line_no > 1000 {
            return Err(invalid(
                path,
                "header has more than 1000 lines without ElementDataFile",
            ));
        }
        let l = line.trim();
        if l.is_empty() {
            continue;
        }
        let Some((k, v)) = l.split_once('=') else {
            return Err(invalid(
                path,
                format!("line {line_no}: expected 'Key = Value', got '{l}'"),
            ));
        };
        let key = k.trim().to_string();
        fields.insert(key.to_ascii_lowercase(), v.trim().to_string());
        if key.eq_ignore_ascii_case("ElementDataFile") {
            break; // the data (or nothing, for .mhd) follows
        }
    }
    let get = |k: &str| fields.get(&k.to_ascii_lowercase()).map(|s| s.as_str());
    let req = |k: &str| get(k).ok_or_else(|| invalid(path, format!("missing required key '{k}'")));
    let ndims: usize = req("NDims")?
        .parse()
        .map_err(|_| invalid(path, "NDims is not an integer"))?;
    if ndims != 3 {
        return Err(invalid(
            path,
            format!("only 3D volumes are supported (NDims = {ndims})"),
        ));
    }
    let sizes: Vec<usize> = req("DimSize")?
        .split_whitespace()
        .map(|s| {
            s.parse::<usize>()
                .map_err(|_| invalid(path, format!("DimSize: '{s}' is not an integer")))
        })
        .collect::<VolumeResult<_>>()?;
    if sizes.len() != 3 {
        return Err(invalid(
            path,
            format!("DimSize must list 3 values, got {sizes:?}"),
        ));
    }
    let dims = [sizes[0], sizes[1], sizes[2]];
    let et = req("ElementType")?;
    let dtype = DType::parse(et).ok_or_else(|| {
        invalid(
            path,
            format!(
                "ElementType '{et}' is not supported (MET_UCHAR, MET_USHORT, MET_SHORT, MET_FLOAT)"
            ),
        )
    })?;
    if let Some(c) = get("ElementNumberOfChannels") {
        if c.trim() != "1" {
            return Err(invalid(
                path,
                format!("ElementNumberOfChannels = {c}: only scalar volumes are supported"),
            ));
        }
    }
    let n = check_dims(path, dims, dtype)?;
    let mut spacing = [1.0; 3];
    let spacing_given = get("ElementSpacing")
        .or_else(|| get("ElementSize"))
        .is_some();
    if let Some(s) = get("ElementSpacing").or_else(|| get("ElementSize")) {
        let v: Vec<f64> = s
            .split_whitespace()
            .map(|x| {
                x.parse::<f64>()
                    .map_err(|_| invalid(path, format!("ElementSpacing: '{x}' is not a number")))
            })
            .collect::<VolumeResult<_>>()?;
        if v.len() != 3 {
            return Err(invalid(
                path,
                format!("ElementSpacing must list 3 values, got '{s}'"),
            ));
        }
        spacing = [v[0], v[1], v[2]];
    }
    let truthy = |k: &str| {
        get(k)
            .map(|v| v.eq_ignore_ascii_case("true"))
            .unwrap_or(false)
    };
    let big_endian = truthy("BinaryDataByteOrderMSB") || truthy("ElementByteOrderMSB");
    let compressed = truthy("CompressedData");
    // Bytes before the data: a count, or -1 (the data are the file's last
    // bytes); junk is an error, not 0.
    let header_size: i64 = match get("HeaderSize") {
        None => 0,
        Some(v) => v
            .trim()
            .parse()
            .map_err(|_| invalid(path, format!("HeaderSize '{v}' is not an integer")))?,
    };
    if header_size < -1 {
        return Err(invalid(
            path,
            format!("HeaderSize {header_size}: must be -1 (data at the end) or >= 0"),
        ));
    }
    if header_size == -1 && compressed {
        return Err(invalid(
            path,
            "HeaderSize -1 needs uncompressed data (a compressed stream has no known end)",
        ));
    }
    let df = req("ElementDataFile")?;
    let local = df.eq_ignore_ascii_case("LOCAL");
    if !local && (df.starts_with("LIST") || df.contains('%')) {
        return Err(invalid(
            path,
            format!("ElementDataFile '{df}': multi-file data is not supported"),
        ));
    }
    let dp = if local {
        path.to_path_buf()
    } else {
        relative_to(path, df)
    };
    let nbytes = n * dtype.size();
    let mut reader: Box<dyn Read> = if header_size == -1 {
        Box::new(super::open_tail(path, &dp, nbytes)?)
    } else if local {
        Box::new(r)
    } else {
        let f = super::open_regular(&dp).map_err(|e| invalid(path, format!("data file: {e}")))?;
        Box::new(BufReader::new(f))
    };
    if header_size > 0 {
        super::skip_bytes(path, &mut reader, header_size as u64, "HeaderSize")?;
    }
    // Attached (LOCAL) data ends where the header says: more voxels than
    // DimSize describes is a mismatch, reported, not ignored.
    let trailing = |r: &mut dyn Read, what: &str| -> VolumeResult<()> {
        let mut b = [0u8; 1];
        match r.read(&mut b) {
            Ok(0) => Ok(()),
            Ok(_) | Err(_) => Err(invalid(
                path,
                format!("header/size mismatch: {what} continues past the {nbytes} bytes DimSize and ElementType describe"),
            )),
        }
    };
    let bytes = if compressed {
        let mut dec = flate2::read::ZlibDecoder::new(reader);
        let bytes = read_exact_named(path, &mut dec, nbytes).map_err(|e| match e {
            super::VolumeError::Io {
                path,
                error: source,
            } => super::VolumeError::Invalid {
                path,
                msg: format!("compressed data is corrupt or truncated: {source}"),
            },
            e => e,
        })?;
        trailing(&mut dec, "the decompressed data")?;
        bytes
    } else {
        let bytes = read_exact_named(path, &mut reader, nbytes)?;
        if local && header_size != -1 {
            trailing(&mut reader, "the attached data")?;
        }
        bytes
    };
    let mut v = Volume::new(
        path,
        dims,
        spacing,
        VoxelData::from_bytes(dtype, &bytes, big_endian),
    )?;
    if !spacing_given {
        v.notes.push(super::no_spacing_note(
            path,
            "no `ElementSpacing` or `ElementSize`",
        ));
    }
    Ok(v)
}
