//! Headerless raw volumes described by a JSON sidecar (`FILE.json` or
//! `FILE.raw.json` beside `FILE.raw`) or by the command line:
//! `{"dims": [x, y, z], "dtype": "u8|u16|i16|f32", "spacing": [sx, sy, sz],
//!   "endian": "little|big", "offset": 0}`.

use super::{
    check_dims, invalid, io_err, read_exact_named, DType, Volume, VolumeResult, VoxelData,
};
use std::io::{Seek, SeekFrom};
use std::path::{Path, PathBuf};

/// How to interpret a headerless file.
#[derive(Clone, Debug, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct RawSpec {
    pub dims: [usize; 3],
    pub dtype: DType,
    #[serde(default = "one3")]
    pub spacing: [f64; 3],
    #[serde(default = "little")]
    pub endian: String,
    /// Bytes to skip at the start of the file.
    #[serde(default)]
    pub offset: u64,
}

fn one3() -> [f64; 3] {
    [1.0; 3]
}
fn little() -> String {
    "little".into()
}

/// The keys a sidecar may set; others (`source`, `license`, ...) are
/// descriptive and ignored with a note.
const SIDECAR_KEYS: [&str; 5] = ["dims", "dtype", "spacing", "endian", "offset"];

/// Reads a sidecar: the spec from its known keys (bad values are errors
/// naming the key), and notes for the unknown keys ignored and a missing
/// spacing.
pub fn read_sidecar(sc: &Path) -> VolumeResult<(RawSpec, Vec<String>)> {
    let text = super::read_text_bounded(sc, 1 << 20)?;
    let value: serde_json::Value = serde_json::from_str(&text)
        .map_err(|e| invalid(sc, format!("bad raw sidecar: not valid JSON: {e}")))?;
    let serde_json::Value::Object(mut map) = value else {
        return Err(invalid(sc, "bad raw sidecar: expected a JSON object"));
    };
    let mut notes = Vec::new();
    let unknown: Vec<String> = map
        .keys()
        .filter(|k| !SIDECAR_KEYS.contains(&k.as_str()))
        .cloned()
        .collect();
    if !unknown.is_empty() {
        for k in &unknown {
            map.remove(k);
        }
        notes.push(format!(
            "{}: ignored the sidecar keys {} (rtvg reads {})",
            sc.display(),
            unknown.join(", "),
            SIDECAR_KEYS.join(", ")
        ));
    }
    if !map.contains_key("spacing") {
        notes.push(super::no_spacing_note(sc, "no `spacing` key"));
    }
    // Each key on its own, so an error names it.
    fn key<T: serde::de::DeserializeOwned>(
        sc: &Path,
        map: &serde_json::Map<String, serde_json::Value>,
        k: &str,
    ) -> VolumeResult<Option<T>> {
        map.get(k)
            .map(|v| serde_json::from_value::<T>(v.clone()))
            .transpose()
            .map_err(|e| invalid(sc, format!("bad raw sidecar: `{k}`: {e}")))
    }
    let missing = |k: &str| {
        invalid(
            sc,
            format!(
                "bad raw sidecar: no `{k}` key (rtvg reads {})",
                SIDECAR_KEYS.join(", ")
            ),
        )
    };
    let spec = RawSpec {
        dims: key(sc, &map, "dims")?.ok_or_else(|| missing("dims"))?,
        dtype: key(sc, &map, "dtype")?.ok_or_else(|| missing("dtype"))?,
        spacing: key(sc, &map, "spacing")?.unwrap_or_else(one3),
        endian: key(sc, &map, "endian")?.unwrap_or_else(little),
        offset: key(sc, &map, "offset")?.unwrap_or(0),
    };
    Ok((spec, notes))
}

/// The sidecar of a headerless file, if there is one.
pub fn sidecar(path: &Path) -> Option<PathBuf> {
    let a = PathBuf::from(format!("{}.json", path.display()));
    if a.exists() {
        return Some(a);
    }
    let b = path.with_extension("json");
    b.exists().then_some(b)
}

/// Opens a headerless raw file for streaming, if it has a sidecar or `spec`.
pub fn open_stream(
    path: &Path,
    spec: Option<&RawSpec>,
) -> VolumeResult<Option<super::nrrd::Stream>> {
    let owned;
    let spec = match spec {
        Some(s) => s,
        None => match sidecar(path) {
            None => return Ok(None),
            Some(sc) => {
                owned = read_sidecar(&sc)?.0;
                &owned
            }
        },
    };
    let big = match spec.endian.to_ascii_lowercase().as_str() {
        "little" => false,
        "big" => true,
        e => {
            return Err(invalid(
                path,
                format!("endian '{e}' must be 'little' or 'big'"),
            ))
        }
    };
    let n = super::check_dims_streamed(path, spec.dims)?;
    let mut f = super::open_regular(path)?;
    let len = f.metadata().map_err(io_err(path))?.len();
    let need = (n as u64)
        .checked_mul(spec.dtype.size() as u64)
        .and_then(|b| b.checked_add(spec.offset))
        .ok_or_else(|| invalid(path, "the header's size overflows 64 bits"))?;
    if len != need {
        return Err(invalid(
            path,
            format!("size mismatch: the header needs {need} bytes, the file has {len}"),
        ));
    }
    f.seek(SeekFrom::Start(spec.offset)).map_err(io_err(path))?;
    Ok(Some(super::nrrd::Stream {
        dims: spec.dims,
        spacing: spec.spacing,
        dtype: spec.dtype,
        big_endian: big,
        reader: Box::new(std::io::BufReader::new(f)),
        orientation: None,
    }))
}

pub fn read(path: &Path, spec: Option<&RawSpec>) -> VolumeResult<Volume> {
    let mut st = open_stream(path, spec)?.ok_or_else(|| {
        let what = match super::sniff(path) {
            Some(kind) => format!("{kind}, which rtvg does not read"),
            None => "unknown format".to_string(),
        };
        invalid(
            path,
            format!(
                "{what}: rtvg reads {}; a headerless raw file needs a JSON sidecar (FILE.json) \
                 or --dims X,Y,Z --dtype u8|u16|i16|f32",
                super::READ_FORMATS
            ),
        )
    })?;
    let nbytes = check_dims(path, st.dims, st.dtype)? * st.dtype.size();
    let bytes = read_exact_named(path, &mut st.reader, nbytes)?;
    let mut v = Volume::new(
        path,
        st.dims,
        st.spacing,
        VoxelData::from_bytes(st.dtype, &bytes, st.big_endian),
    )?;
    if spec.is_none() {
        if let Some(sc) = sidecar(path) {
            v.notes = read_sidecar(&sc)?.1;
        }
    }
    Ok(v)
}
