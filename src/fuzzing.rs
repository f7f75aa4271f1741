//! Entry points for the fuzz targets (`tools/fuzz/`) and for the suite's
//! replay of their corpora (`tests/fuzz_corpus.rs`): each takes arbitrary
//! bytes as one kind of input file and parses it, discarding the result.
//! A parser may return any error; it must not panic, hang or allocate
//! without bound. Files are written to a per-thread scratch folder (under
//! /dev/shm when it exists) because the readers take paths (detached data
//! files, sidecars and glTF buffers are resolved next to them).

use std::path::{Path, PathBuf};

fn scratch() -> PathBuf {
    let base = if Path::new("/dev/shm").is_dir() {
        PathBuf::from("/dev/shm")
    } else {
        std::env::temp_dir()
    };
    let d = base
        .join(format!(
            "rtvg-fuzz-{}-{:?}",
            std::process::id(),
            std::thread::current().id()
        ))
        .to_path_buf();
    let _ = std::fs::create_dir_all(&d);
    d
}

fn with_file(name: &str, data: &[u8], f: impl FnOnce(&Path)) {
    let p = scratch().join(name);
    if std::fs::write(&p, data).is_ok() {
        f(&p);
    }
    let _ = std::fs::remove_file(&p);
}

/// Keeps a fuzz run's memory bounded: volumes above 64 MiB are refused
/// (the same check users get, with a lower limit).
fn limit_memory() {
    if std::env::var_os("RTVG_MAX_VOLUME_BYTES").is_none() {
        std::env::set_var("RTVG_MAX_VOLUME_BYTES", (64u64 << 20).to_string());
    }
}

/// The targets, by name.
pub const TARGETS: &[(&str, fn(&[u8]))] = &[
    ("nrrd", nrrd),
    ("mhd", mhd),
    ("nifti", nifti),
    ("dicom", dicom),
    ("raw_sidecar", raw_sidecar),
    ("brick_cache", brick_cache),
    ("scene", scene),
    ("paraview_json", paraview_json),
    ("obj", obj),
    ("ply", ply),
    ("gltf", gltf),
];

pub fn nrrd(data: &[u8]) {
    limit_memory();
    with_file("fuzz.nrrd", data, |p| {
        let _ = crate::volume::Volume::open(p, None);
    });
}

pub fn mhd(data: &[u8]) {
    limit_memory();
    with_file("fuzz.mha", data, |p| {
        let _ = crate::volume::Volume::open(p, None);
    });
}

pub fn nifti(data: &[u8]) {
    limit_memory();
    with_file("fuzz.nii", data, |p| {
        let _ = crate::volume::Volume::open(p, None);
    });
}

/// One DICOM file (a slice, whose folder holds only it, or a multi-frame
/// file).
pub fn dicom(data: &[u8]) {
    limit_memory();
    with_file("fuzz.dcm", data, |p| {
        let _ = crate::volume::Volume::open(p, None);
    });
}

/// A raw file's JSON sidecar (the raw payload is 64 bytes of a ramp).
pub fn raw_sidecar(data: &[u8]) {
    limit_memory();
    let raw: Vec<u8> = (0..64u8).collect();
    with_file("fuzz.raw", &raw, |p| {
        with_file("fuzz.raw.json", data, |_| {
            let _ = crate::volume::Volume::open(p, None);
        });
    });
}

pub fn brick_cache(data: &[u8]) {
    limit_memory();
    with_file("fuzz.rtvgb", data, |p| {
        if let Ok(v) = crate::volume::Volume::open(p, None) {
            // Reading bricks goes through the validated offsets.
            if let Some(c) = &v.cache {
                use crate::volume::brick::BrickSource;
                let mut out = Vec::new();
                c.brick_bytes(0, [0, 0, 0], &mut out);
                let _ = v.histogram(8);
            }
        }
    });
}

pub fn scene(data: &[u8]) {
    limit_memory();
    if let Ok(text) = std::str::from_utf8(data) {
        let _ = crate::scene::Scene::parse(text, "fuzz.toml", &scratch());
    }
}

pub fn paraview_json(data: &[u8]) {
    with_file("fuzz.json", data, |p| {
        let _ = crate::tf::TransferFunction::from_paraview_json(p, None, 0.5);
    });
}

pub fn obj(data: &[u8]) {
    with_file("fuzz.obj", data, |p| {
        let _ = crate::geometry::load_mesh(p);
    });
}

pub fn ply(data: &[u8]) {
    with_file("fuzz.ply", data, |p| {
        let _ = crate::geometry::load_mesh(p);
    });
}

/// A glTF: JSON, or binary when the bytes start with the glTF magic.
pub fn gltf(data: &[u8]) {
    let name = if data.starts_with(b"glTF") {
        "fuzz.glb"
    } else {
        "fuzz.gltf"
    };
    with_file(name, data, |p| {
        let _ = crate::geometry::load_mesh(p);
    });
}
