//! Readers on files the tests write, and every bad-input case: each must be
//! a clear error naming the file and the problem (no panic, no hang).

use crate::common;

use common::dicom::{dcm_value, write_dcm, write_series, DcmSlice};

use rtvg::volume::{DType, Generated, GeneratedKind, RawSpec, Volume, VoxelData};
use std::io::Write;
use std::path::{Path, PathBuf};

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("rtvg-test-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

fn sample() -> Volume {
    // Distinct values per voxel so any axis or byte-order mix-up shows.
    let dims = [5, 4, 3];
    let data: Vec<i16> = (0..60).map(|i| (i * 523 - 15000) as i16).collect();
    Volume::new(
        Path::new("sample"),
        dims,
        [0.5, 1.5, 2.0],
        VoxelData::I16(data),
    )
    .unwrap()
}

fn same(a: &Volume, b: &Volume) {
    assert_eq!(a.dims, b.dims);
    assert_eq!(a.spacing, b.spacing);
    assert_eq!(a.dtype(), b.dtype());
    for i in 0..a.voxel_count() {
        assert_eq!(a.data.get(i), b.data.get(i), "voxel {i}");
    }
}

fn err_of(path: &Path) -> String {
    match Volume::open(path, None) {
        Ok(_) => panic!("{} should fail", path.display()),
        Err(e) => e.to_string(),
    }
}

fn bytes_le(v: &Volume) -> Vec<u8> {
    let mut b = v.data.to_gpu_bytes();
    b.truncate(v.voxel_count() * v.dtype().size());
    b
}

#[test]
fn nrrd_raw_and_gzip_roundtrip() {
    let v = sample();
    for gz in [false, true] {
        let p = tmp(&format!("rt{gz}.nrrd"));
        v.write_nrrd(&p, gz).unwrap();
        same(&v, &Volume::open(&p, None).unwrap());
    }
}

#[test]
fn nrrd_detached_big_endian_space_directions() {
    let v = sample();
    let raw = tmp("det.raw");
    let be: Vec<u8> = (0..60)
        .map(|i| v.data.get(i) as i16)
        .flat_map(|x| x.to_be_bytes())
        .collect();
    std::fs::write(&raw, be).unwrap();
    let hdr = tmp("det.nhdr");
    std::fs::write(
        &hdr,
        "NRRD0005\n# a comment\ntype: short\ndimension: 3\nsizes: 5 4 3\nspace: left-posterior-superior\n\
         space directions: (0.5,0,0) (0,1.5,0) (0,0,2)\nendian: big\nencoding: raw\ndata file: det.raw\n",
    )
    .unwrap();
    // LPS: shown as RAS+, i and j reversed; storage order on request.
    let o = Volume::open(&hdr, None).unwrap();
    assert_eq!(o.orientation.as_ref().unwrap().codes(), "LPS");
    for k in 0..3 {
        for j in 0..4 {
            for i in 0..5 {
                assert_eq!(o.voxel(4 - i, 3 - j, k), v.voxel(i, j, k));
            }
        }
    }
    same(&v, &Volume::open_oriented(&hdr, None, false).unwrap());
    // A non-anatomical space keeps storage order.
    std::fs::write(
        &hdr,
        "NRRD0005\ntype: short\ndimension: 3\nsizes: 5 4 3\nspace: 3D-right-handed\n\
         space directions: (0.5,0,0) (0,1.5,0) (0,0,2)\nendian: big\nencoding: raw\ndata file: det.raw\n",
    )
    .unwrap();
    same(&v, &Volume::open(&hdr, None).unwrap());
}

#[test]
fn mhd_mha_and_compressed() {
    let v = sample();
    let raw = tmp("m.raw");
    std::fs::write(&raw, bytes_le(&v)).unwrap();
    let mhd = tmp("m.mhd");
    std::fs::write(
        &mhd,
        "ObjectType = Image\nNDims = 3\nDimSize = 5 4 3\nElementSpacing = 0.5 1.5 2\nElementType = MET_SHORT\n\
         BinaryDataByteOrderMSB = False\nElementDataFile = m.raw\n",
    )
    .unwrap();
    same(&v, &Volume::open(&mhd, None).unwrap());
    let mha = tmp("m.mha");
    let mut f = std::fs::File::create(&mha).unwrap();
    f.write_all(b"ObjectType = Image\nNDims = 3\nDimSize = 5 4 3\nElementSpacing = 0.5 1.5 2\nElementType = MET_SHORT\nCompressedData = True\nElementDataFile = LOCAL\n").unwrap();
    let mut enc = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::default());
    enc.write_all(&bytes_le(&v)).unwrap();
    f.write_all(&enc.finish().unwrap()).unwrap();
    drop(f);
    same(&v, &Volume::open(&mha, None).unwrap());
}

#[test]
fn raw_with_sidecar_and_cli_spec_all_types() {
    let dims = [3, 2, 2];
    let n = 12;
    for (dtype, data) in [
        (
            DType::U8,
            VoxelData::U8((0..n).map(|i| (i * 20) as u8).collect()),
        ),
        (
            DType::U16,
            VoxelData::U16((0..n).map(|i| (i * 5000) as u16).collect()),
        ),
        (
            DType::I16,
            VoxelData::I16((0..n).map(|i| (i * 3000 - 20000) as i16).collect()),
        ),
        (
            DType::F32,
            VoxelData::F32((0..n).map(|i| i as f32 * 0.25 - 1.0).collect()),
        ),
    ] {
        let v = Volume::new(Path::new("x"), dims, [1.0, 2.0, 3.0], data).unwrap();
        let p = tmp(&format!("r_{dtype}.raw"));
        std::fs::write(&p, bytes_le(&v)).unwrap();
        std::fs::write(
            format!("{}.json", p.display()),
            format!(r#"{{"dims": [3, 2, 2], "dtype": "{dtype}", "spacing": [1, 2, 3]}}"#),
        )
        .unwrap();
        same(&v, &Volume::open(&p, None).unwrap());
        let spec = RawSpec {
            dims,
            dtype,
            spacing: [1.0, 2.0, 3.0],
            endian: "little".into(),
            offset: 0,
        };
        same(&v, &Volume::open(&p, Some(&spec)).unwrap());
    }
}

#[test]
fn bad_inputs_give_clear_errors() {
    let v = sample();
    let good = tmp("good.nrrd");
    v.write_nrrd(&good, false).unwrap();
    let full = std::fs::read(&good).unwrap();

    // Truncated data.
    let p = tmp("trunc.nrrd");
    std::fs::write(&p, &full[..full.len() - 7]).unwrap();
    let e = err_of(&p);
    assert!(e.contains("trunc.nrrd") && e.contains("truncated"), "{e}");

    // Extra bytes after the voxels: header/size mismatch.
    let p = tmp("long.nrrd");
    let mut long = full.clone();
    long.extend_from_slice(&[1, 2, 3, 4]);
    std::fs::write(&p, long).unwrap();
    let e = err_of(&p);
    assert!(e.contains("long.nrrd") && e.contains("mismatch"), "{e}");

    // Truncated gzip.
    let p = tmp("gz.nrrd");
    v.write_nrrd(&p, true).unwrap();
    let g = std::fs::read(&p).unwrap();
    std::fs::write(&p, &g[..g.len() - 20]).unwrap();
    let e = err_of(&p);
    assert!(
        e.contains("gz.nrrd") && (e.contains("truncated") || e.contains("corrupt")),
        "{e}"
    );

    let header = |name: &str, body: &str| {
        let p = tmp(name);
        std::fs::write(&p, format!("NRRD0004\n{body}\n\n")).unwrap();
        p
    };
    let e = err_of(&header(
        "type.nrrd",
        "type: double\ndimension: 3\nsizes: 2 2 2\nencoding: raw",
    ));
    assert!(e.contains("type.nrrd") && e.contains("double"), "{e}");
    let e = err_of(&header(
        "zero.nrrd",
        "type: uchar\ndimension: 3\nsizes: 4 0 4\nencoding: raw",
    ));
    assert!(e.contains("zero.nrrd") && e.contains("zero"), "{e}");
    let e = err_of(&header(
        "absurd.nrrd",
        "type: uchar\ndimension: 3\nsizes: 100000 2 2\nencoding: raw",
    ));
    assert!(e.contains("absurd.nrrd") && e.contains("exceeds"), "{e}");
    let e = err_of(&header(
        "huge.nrrd",
        "type: float\ndimension: 3\nsizes: 65536 65536 65536\nencoding: raw",
    ));
    assert!(e.contains("huge.nrrd") && e.contains("memory"), "{e}");
    let e = err_of(&header(
        "enc.nrrd",
        "type: uchar\ndimension: 3\nsizes: 2 2 2\nencoding: bzip2",
    ));
    assert!(e.contains("enc.nrrd") && e.contains("bzip2"), "{e}");
    let e = err_of(&header(
        "sp.nrrd",
        "type: uchar\ndimension: 3\nsizes: 2 2 2\nspacings: 1 -2 1\nencoding: raw",
    ));
    assert!(e.contains("sp.nrrd") && e.contains("spacing"), "{e}");
    let e = err_of(&header(
        "dim2.nrrd",
        "type: uchar\ndimension: 2\nsizes: 2 2\nencoding: raw",
    ));
    assert!(e.contains("dim2.nrrd") && e.contains("3D"), "{e}");
    let p = tmp("magic.nrrd");
    std::fs::write(&p, "hello\n").unwrap();
    assert!(err_of(&p).contains("not an NRRD"));

    // NaN / Inf voxels.
    let p = tmp("nan.nrrd");
    let mut f = std::fs::File::create(&p).unwrap();
    f.write_all(b"NRRD0004\ntype: float\ndimension: 3\nsizes: 2 1 1\nencoding: raw\n\n")
        .unwrap();
    f.write_all(&1.0f32.to_le_bytes()).unwrap();
    f.write_all(&f32::NAN.to_le_bytes()).unwrap();
    drop(f);
    let e = err_of(&p);
    assert!(e.contains("nan.nrrd") && e.contains("NaN"), "{e}");

    // Missing file, unknown format, raw size mismatch.
    assert!(err_of(&tmp("missing.nrrd")).contains("not found"));
    let p = tmp("what.bin");
    std::fs::write(&p, [0u8; 8]).unwrap();
    assert!(err_of(&p).contains("--dims"));
    let spec = RawSpec {
        dims: [3, 3, 3],
        dtype: DType::U8,
        spacing: [1.0; 3],
        endian: "little".into(),
        offset: 0,
    };
    let e = Volume::open(&p, Some(&spec)).unwrap_err().to_string();
    assert!(e.contains("what.bin") && e.contains("size mismatch"), "{e}");

    // MHD with a missing data file and a bad ElementType.
    let p = tmp("bad.mhd");
    std::fs::write(
        &p,
        "NDims = 3\nDimSize = 2 2 2\nElementType = MET_DOUBLE\nElementDataFile = nothere.raw\n",
    )
    .unwrap();
    assert!(err_of(&p).contains("MET_DOUBLE"));
    std::fs::write(
        &p,
        "NDims = 3\nDimSize = 2 2 2\nElementType = MET_UCHAR\nElementDataFile = nothere.raw\n",
    )
    .unwrap();
    assert!(err_of(&p).contains("nothere.raw"));
}

#[test]
fn generated_fields_are_exact_at_voxel_centres() {
    let g = Generated {
        kind: GeneratedKind::Sphere { radius: 0.5 },
        dims: [8, 8, 8],
        spacing: [1.0; 3],
    };
    let v = g.build().unwrap();
    // Voxel (4,4,4) centre is at world (0.5, 0.5, 0.5): q = 2p/8 = 0.125.
    let q = (3.0f64 * 0.125 * 0.125).sqrt();
    assert!((v.voxel(4, 4, 4) - (q - 0.5)).abs() < 1e-6);
    // Trilinear at a voxel centre returns the voxel.
    let p = glam::DVec3::new(0.5, 0.5, 0.5);
    assert!((v.sample(p) - v.voxel(4, 4, 4)).abs() < 1e-12);
    let ml = Generated {
        kind: GeneratedKind::MarschnerLobb,
        dims: [16; 3],
        spacing: [1.0; 3],
    }
    .build()
    .unwrap();
    assert!(ml.range.0 >= 0.0 && ml.range.1 <= 1.0);
    let sl = Generated {
        kind: GeneratedKind::SheppLogan,
        dims: [32; 3],
        spacing: [1.0; 3],
    }
    .build()
    .unwrap();
    assert!(sl.range.1 > 0.9 && sl.range.0 >= -1e-6);
}

#[test]
fn shared_data_volumes_load_when_present() {
    // An absent file is a loud skip (common::skip), never a silent pass.
    let dir = common::shared_data_dir();
    let p = dir.join("ironprot.nrrd");
    if !p.exists() {
        common::skip(
            "shared_data_volumes_load_when_present",
            &p,
            " (the same reader paths are covered on generated files above)",
        );
        return;
    }
    let v = Volume::open(&p, None).unwrap();
    assert_eq!(v.dims, [68, 68, 68]);
    assert_eq!(v.dtype(), DType::U8);
    let h = Volume::open(&dir.join("headsq.nrrd"), None).unwrap();
    assert_eq!(h.dims, [64, 64, 93]);
    assert_eq!(h.spacing, [3.2, 3.2, 1.5]);
}

/// Sidecars: descriptive keys (`source`, `license`) are ignored with a note
/// naming them, known keys with bad values are errors naming the key; a
/// missing spacing is a note that 1, 1, 1 is assumed (sidecar, NRRD, MHD),
/// and none when the file gives one.
#[test]
fn sidecar_extra_keys_and_missing_spacing_are_notes() {
    let v = Volume::new(
        Path::new("x"),
        [2, 2, 2],
        [1.4, 1.4, 2.5],
        VoxelData::U8(vec![7; 8]),
    )
    .unwrap();
    let p = tmp("extra.raw");
    std::fs::write(&p, bytes_le(&v)).unwrap();
    let side = format!("{}.json", p.display());
    std::fs::write(
        &side,
        r#"{"dims": [2, 2, 2], "dtype": "u8", "spacing": [1.4, 1.4, 2.5], "source": "a scanner", "license": "CC0"}"#,
    )
    .unwrap();
    let r = Volume::open(&p, None).unwrap();
    same(&v, &r);
    assert_eq!(r.notes.len(), 1, "{:?}", r.notes);
    assert!(
        r.notes[0].contains("source")
            && r.notes[0].contains("license")
            && r.notes[0].contains("ignored"),
        "{:?}",
        r.notes
    );
    // A known key with a bad value is still an error naming it.
    std::fs::write(
        &side,
        r#"{"dims": [2, 2, 2], "dtype": "u9", "source": "x"}"#,
    )
    .unwrap();
    let e = Volume::open(&p, None).unwrap_err().to_string();
    assert!(e.contains("extra.raw.json") && e.contains("u9"), "{e}");
    // Every key's error names the key: a wrong length, a wrong type, a
    // negative offset, a missing key.
    for (json, key) in [
        (r#"{"dims": [2, 2], "dtype": "u8"}"#, "`dims`"),
        (r#"{"dims": [2, 2, 2], "dtype": 8}"#, "`dtype`"),
        (
            r#"{"dims": [2, 2, 2], "dtype": "u8", "offset": -4}"#,
            "`offset`",
        ),
        (
            r#"{"dims": [2, 2, 2], "dtype": "u8", "spacing": "1"}"#,
            "`spacing`",
        ),
        (
            r#"{"dims": [2, 2, 2], "dtype": "u8", "endian": 1}"#,
            "`endian`",
        ),
        (r#"{"dtype": "u8"}"#, "`dims`"),
        (r#"{"dims": [2, 2, 2]}"#, "`dtype`"),
    ] {
        std::fs::write(&side, json).unwrap();
        let e = Volume::open(&p, None).unwrap_err().to_string();
        assert!(
            e.contains("extra.raw.json") && e.contains(key),
            "{json}: {e}"
        );
    }
    // No spacing: a note, 1, 1, 1.
    std::fs::write(&side, r#"{"dims": [2, 2, 2], "dtype": "u8"}"#).unwrap();
    let r = Volume::open(&p, None).unwrap();
    assert_eq!(r.spacing, [1.0; 3]);
    assert!(
        r.notes.len() == 1 && r.notes[0].contains("1, 1, 1 assumed"),
        "{:?}",
        r.notes
    );
    // NRRD without spacings: a note; with them: none.
    let nrrd = tmp("nospacing.nrrd");
    let mut f = std::fs::File::create(&nrrd).unwrap();
    f.write_all(b"NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nencoding: raw\n\n")
        .unwrap();
    f.write_all(&[7u8; 8]).unwrap();
    drop(f);
    let r = Volume::open(&nrrd, None).unwrap();
    assert!(
        r.notes.len() == 1 && r.notes[0].contains("spacings"),
        "{:?}",
        r.notes
    );
    let with = tmp("withspacing.nrrd");
    v.write_nrrd(&with, false).unwrap();
    assert!(Volume::open(&with, None).unwrap().notes.is_empty());
    // MHD without ElementSpacing.
    let mhd = tmp("nospacing.mha");
    let mut f = std::fs::File::create(&mhd).unwrap();
    f.write_all(b"ObjectType = Image\nNDims = 3\nDimSize = 2 2 2\nElementType = MET_UCHAR\nElementDataFile = LOCAL\n").unwrap();
    f.write_all(&[7u8; 8]).unwrap();
    drop(f);
    let r = Volume::open(&mhd, None).unwrap();
    assert!(
        r.notes.len() == 1 && r.notes[0].contains("ElementSpacing"),
        "{:?}",
        r.notes
    );
}

/// `dims`/`dtype` in the scene for a file that also has a sidecar: the
/// sidecar's spacing is kept (a 1.41 x 1.41 x 2.5 CT rendered squashed when
/// the scene's spec silently replaced it with 1, 1, 1), and a dims conflict
/// is a note.
#[test]
fn scene_raw_spec_keeps_the_sidecar_spacing() {
    let dir = std::env::temp_dir().join(format!("rtvg-raw-scene-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("ct.raw"), [3u8; 2 * 2 * 4]).unwrap();
    std::fs::write(
        dir.join("ct.raw.json"),
        r#"{"dims": [2, 2, 4], "dtype": "u8", "spacing": [1.41, 1.41, 2.5], "source": "x"}"#,
    )
    .unwrap();
    let text = "[volume]\nfile = \"ct.raw\"\ndims = [2, 2, 4]\ndtype = \"u8\"\n";
    let s = rtvg::scene::Scene::parse(text, "s.toml", &dir).unwrap();
    assert_eq!(s.volume.spacing, [1.41, 1.41, 2.5]);
    assert!(
        s.volume.notes.iter().any(|n| n.contains("source")),
        "{:?}",
        s.volume.notes
    );
    // The scene's own spacing wins, and answers a missing one.
    let text2 = format!("{text}spacing = [1, 1, 2]\n");
    let s = rtvg::scene::Scene::parse(&text2, "s.toml", &dir).unwrap();
    assert_eq!(s.volume.spacing, [1.0, 1.0, 2.0]);
    // Scene dims that differ from the sidecar's: a note says which won.
    std::fs::write(
        dir.join("ct.raw.json"),
        r#"{"dims": [4, 2, 2], "dtype": "u8", "spacing": [1, 1, 1]}"#,
    )
    .unwrap();
    let s = rtvg::scene::Scene::parse(text, "s.toml", &dir).unwrap();
    assert_eq!(s.volume.dims, [2, 2, 4]);
    assert!(
        s.volume.notes.iter().any(|n| n.contains("override")),
        "{:?}",
        s.volume.notes
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A CT preset on data that cannot be Hounsfield units (no air near -1000)
/// is a note with the likely fix; HU data, or a preset placed by
/// window/level, gets none.
#[test]
fn ct_preset_on_non_hu_data_is_a_note() {
    let dir = std::env::temp_dir().join(format!("rtvg-hu-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let vals: Vec<u8> = [0u16, 1000, 2000, 4000]
        .iter()
        .flat_map(|v| v.to_le_bytes())
        .collect();
    std::fs::write(dir.join("ct.raw"), &vals).unwrap();
    std::fs::write(
        dir.join("ct.raw.json"),
        r#"{"dims": [2, 2, 1], "dtype": "u16", "spacing": [1, 1, 1]}"#,
    )
    .unwrap();
    let scene = |extra: &str| {
        let text = format!(
            "[volume]\nfile = \"ct.raw\"\n{extra}[transfer_function]\npreset = \"ct-bone\"\n"
        );
        rtvg::scene::Scene::parse(&text, "ct.toml", &dir)
            .unwrap()
            .volume
            .notes
    };
    let n = scene("");
    assert!(
        n.iter()
            .any(|m| m.contains("Hounsfield") && m.contains("intercept = -1024")),
        "{n:?}"
    );
    assert!(scene("intercept = -1024\n").is_empty());
    let text = "[volume]\nfile = \"ct.raw\"\n[transfer_function]\npreset = \"ct-bone\"\nwindow = 2000\nlevel = 1500\n";
    assert!(rtvg::scene::Scene::parse(text, "ct.toml", &dir)
        .unwrap()
        .volume
        .notes
        .is_empty());
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The default orbit camera frames the bricks the TF makes active: a small
/// object in a corner of a large empty volume is centred and its brick
/// fills the view; giving `distance` (or `target`/`eye`) keeps the
/// whole-volume framing; a TF that shows everything frames the whole
/// volume.
#[test]
fn default_camera_frames_the_active_bricks() {
    let dir = std::env::temp_dir().join(format!("rtvg-frame-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let n = 128usize;
    let mut v = vec![0u8; n * n * n];
    // A 4^3 object at voxels 100..104 on every axis: only brick 3 (voxels
    // 96..128, apron 94..) holds it.
    for z in 100..104 {
        for y in 100..104 {
            for x in 100..104 {
                v[x + n * (y + n * z)] = 200;
            }
        }
    }
    std::fs::write(dir.join("obj.raw"), &v).unwrap();
    std::fs::write(
        dir.join("obj.raw.json"),
        r#"{"dims": [128, 128, 128], "dtype": "u8", "spacing": [1, 1, 1]}"#,
    )
    .unwrap();
    let tf =
        "[transfer_function]\npoints = [[0, 0, 0, 0, 0], [100, 1, 1, 1, 0], [200, 1, 1, 1, 0.8]]\n";
    let parse = |cam: &str| {
        let text = format!("[volume]\nfile = \"obj.raw\"\n{tf}[camera]\nfov = 30\n{cam}");
        rtvg::scene::Scene::parse(&text, "obj.toml", &dir).unwrap()
    };
    let s = parse("");
    // Box min -64: brick 3 spans world 32..64, centre 48.
    let t = s.camera.target;
    assert!((t - glam::DVec3::splat(48.0)).length() < 1e-9, "{t:?}");
    let fit = 1.05 * 0.5 * (32.0f64 * 3f64.sqrt()) / 15f64.to_radians().sin();
    let d = (s.camera.eye - t).length();
    assert!((d - fit).abs() < 1e-9, "distance {d}, expected {fit}");
    // The whole-volume framing when the scene places the camera.
    let s = parse("distance = 500\n");
    assert_eq!(s.camera.target, glam::DVec3::ZERO);
    // A TF with opacity everywhere frames the whole volume.
    let text = "[volume]\nfile = \"obj.raw\"\n[transfer_function]\npoints = [[0, 1, 1, 1, 0.1], [200, 1, 1, 1, 0.8]]\n";
    let s = rtvg::scene::Scene::parse(text, "obj.toml", &dir).unwrap();
    assert_eq!(s.camera.target, glam::DVec3::ZERO);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Writes a NIfTI-1 single file: dims, datatype code, pixdim, rescale,
/// optional sform rows, the voxels as little- or big-endian bytes.
fn write_nifti(
    path: &Path,
    dims: [i16; 3],
    datatype: i16,
    pixdim: [f32; 3],
    scl: (f32, f32),
    sform: Option<[[f32; 4]; 3]>,
    voxels: &[u8],
    big: bool,
) {
    let mut h = vec![0u8; 352];
    let put_i32 = |h: &mut Vec<u8>, o: usize, v: i32| {
        h[o..o + 4].copy_from_slice(&if big {
            v.to_be_bytes()
        } else {
            v.to_le_bytes()
        })
    };
    let put_i16 = |h: &mut Vec<u8>, o: usize, v: i16| {
        h[o..o + 2].copy_from_slice(&if big {
            v.to_be_bytes()
        } else {
            v.to_le_bytes()
        })
    };
    let put_f32 = |h: &mut Vec<u8>, o: usize, v: f32| {
        h[o..o + 4].copy_from_slice(&if big {
            v.to_be_bytes()
        } else {
            v.to_le_bytes()
        })
    };
    put_i32(&mut h, 0, 348);
    put_i16(&mut h, 40, 3);
    for (k, d) in dims.iter().enumerate() {
        put_i16(&mut h, 42 + 2 * k, *d);
    }
    for k in 3..7 {
        put_i16(&mut h, 42 + 2 * k, 1);
    }
    put_i16(&mut h, 70, datatype);
    put_f32(&mut h, 76, 1.0);
    for (k, p) in pixdim.iter().enumerate() {
        put_f32(&mut h, 80 + 4 * k, *p);
    }
    put_f32(&mut h, 108, 352.0);
    put_f32(&mut h, 112, scl.0);
    put_f32(&mut h, 116, scl.1);
    if let Some(rows) = sform {
        put_i16(&mut h, 254, 1);
        for (r, row) in rows.iter().enumerate() {
            for (c, v) in row.iter().enumerate() {
                put_f32(&mut h, 280 + 16 * r + 4 * c, *v);
            }
        }
    }
    h[344..348].copy_from_slice(b"n+1\0");
    h.extend_from_slice(voxels);
    if path.to_string_lossy().ends_with(".gz") {
        let mut e = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
        e.write_all(&h).unwrap();
        std::fs::write(path, e.finish().unwrap()).unwrap();
    } else {
        std::fs::write(path, h).unwrap();
    }
}

/// NIfTI-1 (`.nii`, `.nii.gz`, either byte order): dims, spacing from
/// pixdim, voxels, and scl_slope/scl_inter as the scene's default value
/// map (CT in HU: a ct preset then needs no intercept); an sform that flips
/// an axis is applied (shown RAS+); bad files are errors naming the file.
#[test]
fn nifti_reads_with_rescale_and_orientation_note() {
    let vals: Vec<i16> = (0..24).map(|i| i * 100).collect();
    for (name, big) in [("ct.nii", false), ("ct_be.nii", true), ("ct.nii.gz", false)] {
        let p = tmp(name);
        let bytes: Vec<u8> = vals
            .iter()
            .flat_map(|v| {
                if big {
                    v.to_be_bytes()
                } else {
                    v.to_le_bytes()
                }
            })
            .collect();
        let flip = [
            [-0.7, 0.0, 0.0, 0.0],
            [0.0, 0.7, 0.0, 0.0],
            [0.0, 0.0, 2.5, 0.0],
        ];
        write_nifti(
            &p,
            [4, 3, 2],
            4,
            [0.7, 0.7, 2.5],
            (1.0, -1024.0),
            Some(flip),
            &bytes,
            big,
        );
        let v = Volume::open(&p, None).unwrap();
        assert_eq!(v.dims, [4, 3, 2]);
        assert_eq!(v.spacing, [0.7f32 as f64, 0.7f32 as f64, 2.5]);
        assert_eq!(v.value_map, Some((1.0, -1024.0)));
        assert_eq!(v.range, (0.0, 2300.0));
        // The sform's x axis runs toward Left: shown flipped (RAS+).
        let o = v.orientation.as_ref().unwrap();
        assert_eq!((o.codes().as_str(), o.applied), ("LAS", true), "{name}");
        assert_eq!(v.voxel(0, 2, 1), 2300.0);
        assert_eq!(v.voxel(3, 0, 0), 0.0);
        assert!(v.notes.is_empty(), "{name}: {:?}", v.notes);
    }
    // A plain file named .nii.gz and a gzipped one named .nii read as what
    // they are (by the gzip magic), the same volume.
    std::fs::copy(tmp("ct.nii"), tmp("plain.nii.gz")).unwrap();
    std::fs::copy(tmp("ct.nii.gz"), tmp("packed.nii")).unwrap();
    let v0 = Volume::open(&tmp("ct.nii"), None).unwrap();
    for name in ["plain.nii.gz", "packed.nii"] {
        let v = Volume::open(&tmp(name), None).unwrap_or_else(|e| panic!("{name}: {e}"));
        same(&v, &v0);
    }
    // The rescale becomes the scene's value map: a CT preset sees HU.
    let dir = tmp("").parent().unwrap().to_path_buf();
    let text = format!(
        "[volume]\nfile = {:?}\n[transfer_function]\npreset = \"ct-bone\"\n",
        tmp("ct.nii").display().to_string()
    );
    let s = rtvg::scene::Scene::parse(&text, "nii.toml", &dir).unwrap();
    assert_eq!((s.value_map.slope, s.value_map.intercept), (1.0, -1024.0));
    assert!(
        !s.volume.notes.iter().any(|n| n.contains("Hounsfield")),
        "{:?}",
        s.volume.notes
    );
    // Errors: a bad magic, NIfTI-2, an unsupported datatype, truncation.
    let bad = tmp("bad.nii");
    let mut b = vec![0u8; 400];
    b[0..4].copy_from_slice(&348i32.to_le_bytes());
    std::fs::write(&bad, &b).unwrap();
    assert!(err_of(&bad).contains("magic"), "{}", err_of(&bad));
    b[0..4].copy_from_slice(&540i32.to_le_bytes());
    std::fs::write(&bad, &b).unwrap();
    assert!(
        err_of(&bad).contains("truncated NIfTI-2 header"),
        "{}",
        err_of(&bad)
    );
    b.resize(600, 0);
    std::fs::write(&bad, &b).unwrap();
    assert!(
        err_of(&bad).contains("magic is not n+2"),
        "{}",
        err_of(&bad)
    );
    write_nifti(
        &bad,
        [2, 2, 2],
        64,
        [1.0; 3],
        (0.0, 0.0),
        None,
        &[0; 64],
        false,
    );
    // The type by its name, not only its code.
    assert!(
        err_of(&bad).contains("datatype 64 (float64)"),
        "{}",
        err_of(&bad)
    );
    write_nifti(
        &bad,
        [2, 2, 2],
        2,
        [1.0; 3],
        (0.0, 0.0),
        None,
        &[0; 5],
        false,
    );
    assert!(err_of(&bad).contains("truncated"), "{}", err_of(&bad));
    std::fs::write(&bad, b"tiny").unwrap();
    assert!(err_of(&bad).contains("NIfTI"), "{}", err_of(&bad));
}

/// Writes a NIfTI-2 single file (540-byte header, little-endian): f32
/// voxels, pixdim, and a qform (quaternion b, c, d and qfac).
fn write_nifti2(
    path: &Path,
    dims: [i64; 3],
    pixdim: [f64; 3],
    quat: [f64; 3],
    qfac: f64,
    vals: &[f32],
) {
    let mut h = vec![0u8; 544];
    h[0..4].copy_from_slice(&540i32.to_le_bytes());
    h[4..12].copy_from_slice(b"n+2\0\r\n\x1a\n");
    h[12..14].copy_from_slice(&16i16.to_le_bytes());
    h[14..16].copy_from_slice(&32i16.to_le_bytes());
    let put_i64 = |h: &mut Vec<u8>, o: usize, v: i64| h[o..o + 8].copy_from_slice(&v.to_le_bytes());
    let put_f64 = |h: &mut Vec<u8>, o: usize, v: f64| h[o..o + 8].copy_from_slice(&v.to_le_bytes());
    put_i64(&mut h, 16, 3);
    for k in 0..7 {
        put_i64(&mut h, 24 + 8 * k, if k < 3 { dims[k] } else { 1 });
    }
    put_f64(&mut h, 104, qfac);
    for k in 0..3 {
        put_f64(&mut h, 112 + 8 * k, pixdim[k]);
    }
    put_i64(&mut h, 168, 544);
    put_f64(&mut h, 176, 1.0);
    h[344..348].copy_from_slice(&1i32.to_le_bytes()); // qform_code
    for k in 0..3 {
        put_f64(&mut h, 352 + 8 * k, quat[k]);
    }
    for v in vals {
        h.extend_from_slice(&v.to_le_bytes());
    }
    std::fs::write(path, h).unwrap();
}

/// NIfTI-2's 64-bit dims and offsets out of range are errors that say the
/// range, not "must be positive" or "at least 348".
#[test]
fn nifti2_huge_dims_and_offsets_say_their_range() {
    let p = tmp("huge.nii");
    write_nifti2(&p, [1 << 40, 2, 2], [1.0; 3], [0.0; 3], 1.0, &[0.0; 8]);
    let e = err_of(&p);
    assert!(
        e.contains("1099511627776") && e.contains("1..=65536"),
        "{e}"
    );
    write_nifti2(&p, [2, 2, 2], [1.0; 3], [0.0; 3], 1.0, &[0.0; 8]);
    let mut b = std::fs::read(&p).unwrap();
    b[168..176].copy_from_slice(&(1i64 << 40).to_le_bytes());
    std::fs::write(&p, &b).unwrap();
    let e = err_of(&p);
    assert!(
        e.contains("vox_offset 1099511627776") && e.contains("540..1e9"),
        "{e}"
    );
}

/// NIfTI-2 with a qform: a 90° turn about z (quaternion d = sin 45°)
/// makes storage i point Anterior and j Left, so the volume is shown with
/// x = reversed j, y = i; qfac -1 reverses k as well. Every voxel is
/// checked at its display position, and spacing follows its axis.
#[test]
fn nifti2_qform_is_applied_as_permutation_and_flips() {
    let dims = [4usize, 3, 2];
    let vals: Vec<f32> = (0..24).map(|v| v as f32).collect();
    let s = std::f64::consts::FRAC_1_SQRT_2;
    for (name, qfac) in [("q.nii", 1.0), ("qneg.nii", -1.0)] {
        let p = tmp(name);
        write_nifti2(&p, [4, 3, 2], [0.5, 0.75, 2.0], [0.0, 0.0, s], qfac, &vals);
        let v = Volume::open(&p, None).unwrap();
        let o = v.orientation.as_ref().unwrap();
        let codes = if qfac > 0.0 { "ALS" } else { "ALI" };
        assert_eq!(o.codes(), codes);
        assert!(o.oblique_deg < 1e-6, "{}", o.oblique_deg);
        assert_eq!(v.dims, [3, 4, 2]);
        assert_eq!(v.spacing, [0.75, 0.5, 2.0]);
        for k in 0..dims[2] {
            for j in 0..dims[1] {
                for i in 0..dims[0] {
                    let old = (i + 4 * (j + 3 * k)) as f64;
                    let z = if qfac > 0.0 { k } else { 1 - k };
                    assert_eq!(v.voxel(2 - j, i, z), old, "{name} ({i}, {j}, {k})");
                }
            }
        }
        // `orientation = "storage"` keeps the file's order.
        let text = format!(
            "[volume]\nfile = {:?}\norientation = \"storage\"\n",
            p.display().to_string()
        );
        let sc = rtvg::scene::Scene::parse(&text, "s.toml", Path::new("/")).unwrap();
        assert_eq!(sc.volume.dims, [4, 3, 2]);
        assert_eq!(sc.volume.voxel(3, 2, 1), 23.0);
        assert!(!sc.volume.orientation.as_ref().unwrap().applied);
    }
    // A typo in the key's value is an error naming it.
    let text = format!(
        "[volume]\nfile = {:?}\norientation = \"ras\"\n",
        tmp("q.nii").display().to_string()
    );
    let e = format!(
        "{:#}",
        rtvg::scene::Scene::parse(&text, "s.toml", Path::new("/")).unwrap_err()
    );
    assert!(e.contains("orientation") && e.contains("\"ras\""), "{e}");
    // An oblique sform (20° about x) is rounded, with a note giving the angle.
    let t = 20f32.to_radians();
    let p = tmp("oblique.nii");
    write_nifti(
        &p,
        [2, 2, 2],
        2,
        [1.0; 3],
        (1.0, 0.0),
        Some([
            [1.0, 0.0, 0.0, 0.0],
            [0.0, t.cos(), -t.sin(), 0.0],
            [0.0, t.sin(), t.cos(), 0.0],
        ]),
        &[0, 1, 2, 3, 4, 5, 6, 7],
        false,
    );
    let v = Volume::open(&p, None).unwrap();
    assert!(
        v.notes
            .iter()
            .any(|n| n.contains("oblique") && n.contains("20.0°")),
        "{:?}",
        v.notes
    );
}

/// A DICOM series from a folder: slices sorted by position (not by file
/// name), PixelSpacing as (row = y, column = x), slice spacing from the
/// positions, 12-bit signed pixels masked and sign-extended, the shared
/// rescale as the value map (HU), LPS shown as RAS+ (i and j flipped);
/// other files and another series skipped with notes naming them.
#[test]
fn dicom_series_from_a_folder() {
    let dir = tmp("dcm-series");
    let _ = std::fs::remove_dir_all(&dir);
    write_series(&dir, "1.2.3.1", &[0, 1, 2, 3, 4, 5], |_| (1.0, -1024.0));
    write_series(&dir.join("other"), "1.2.3.9", &[0], |_| (1.0, 0.0));
    std::fs::rename(dir.join("other").join("IM0100"), dir.join("scout")).unwrap();
    std::fs::write(dir.join("README.txt"), "not an image").unwrap();
    let v = Volume::open(&dir, None).unwrap();
    assert_eq!(v.dims, [5, 4, 6]);
    assert_eq!(v.spacing, [0.7, 0.5, 2.5]);
    assert_eq!(v.dtype(), DType::I16);
    assert_eq!(v.value_map, Some((1.0, -1024.0)));
    let o = v.orientation.as_ref().unwrap();
    assert_eq!((o.codes().as_str(), o.applied), ("LPS", true));
    for k in 0..6 {
        for j in 0..4 {
            for i in 0..5 {
                assert_eq!(
                    v.voxel(4 - i, 3 - j, k),
                    dcm_value(i, j, k) as f64,
                    "({i}, {j}, {k})"
                );
            }
        }
    }
    let notes = v.notes.join("\n");
    assert!(notes.contains("skipped 1 file"), "{notes}");
    assert!(
        notes.contains("2 series") && notes.contains("1.2.3.9 (1 slices)"),
        "{notes}"
    );
    assert!(!notes.contains("gap"), "{notes}");
    // One slice given: its folder's series is read, with a note.
    let one = Volume::open(&dir.join("IM0098"), None).unwrap();
    assert_eq!(one.dims, [5, 4, 6]);
    assert!(
        one.notes
            .iter()
            .any(|n| n.contains("one slice of a series")),
        "{:?}",
        one.notes
    );
    // The scene's `files` list, in any order; orientation "storage".
    let files: Vec<String> = [3, 0, 5, 1, 4, 2]
        .iter()
        .map(|k| {
            format!(
                "{:?}",
                dir.join(format!("IM{:04}", 100 - k)).display().to_string()
            )
        })
        .collect();
    let text = format!(
        "[volume]\nfiles = [{}]\norientation = \"storage\"\n",
        files.join(", ")
    );
    let s = rtvg::scene::Scene::parse(&text, "d.toml", Path::new("/")).unwrap();
    assert_eq!(s.volume.dims, [5, 4, 6]);
    assert_eq!(s.volume.voxel(1, 2, 3), dcm_value(1, 2, 3) as f64);
    assert_eq!((s.value_map.slope, s.value_map.intercept), (1.0, -1024.0));
    assert_eq!(s.volume.sources.len(), 6);
    // A brick cache of the series keeps the orientation applied and the
    // rescale (a converted CT stays in HU).
    let cache = tmp("dcm-series.rtvgb");
    rtvg::volume::cache::convert(&dir, &cache, None, 4, &|_, _| {}).unwrap();
    let c = Volume::open(&cache, None).unwrap();
    assert_eq!(c.dims, [5, 4, 6]);
    assert_eq!(c.value_map, Some((1.0, -1024.0)));
    assert_eq!(c.voxel(4 - 1, 3 - 2, 3), dcm_value(1, 2, 3) as f64);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Hard series: a gap (a missing slice) and slices with their own rescale
/// are notes (values rescaled per slice into f32); a duplicate position,
/// a slice of another size, a truncated file and a folder without images
/// are errors naming the file.
#[test]
fn dicom_series_gaps_rescales_and_errors() {
    let dir = tmp("dcm-gap");
    let _ = std::fs::remove_dir_all(&dir);
    write_series(&dir, "1.2.3.2", &[0, 1, 2, 4, 5], |k| {
        (1.0 + k as f64, -10.0 * k as f64)
    });
    let v = Volume::open(&dir, None).unwrap();
    assert_eq!(v.dims, [5, 4, 5]);
    assert_eq!(v.spacing[2], 2.5);
    assert_eq!(v.dtype(), DType::F32);
    assert_eq!(v.value_map, None);
    let notes = v.notes.join("\n");
    assert!(
        notes.contains("1 gap(s)") && notes.contains("35.000 → 40.000 (5.000)"),
        "{notes}"
    );
    assert!(notes.contains("differ between slices"), "{notes}");
    // Slice 3 of the volume is file k = 4: rescaled by its own slope 5, intercept -40.
    assert_eq!(v.voxel(4, 3, 3), 5.0 * dcm_value(0, 0, 4) as f64 - 40.0);
    // A duplicate position.
    write_series(&dir.join("dup"), "1.2.3.3", &[0, 1], |_| (1.0, 0.0));
    std::fs::copy(dir.join("dup/IM0099"), dir.join("dup/copy")).unwrap();
    let e = err_of(&dir.join("dup"));
    assert!(e.contains("same position") && e.contains("IM0099"), "{e}");
    // A slice of another size.
    let odd = dir.join("odd");
    write_series(&odd, "1.2.3.4", &[0, 1], |_| (1.0, 0.0));
    write_dcm(
        &odd.join("small"),
        &DcmSlice {
            series: "1.2.3.4",
            position: Some([-10.0, 20.0, 40.0]),
            iop: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0],
            rescale: (1.0, 0.0),
            instance: 9,
            cols: 2,
            rows: 2,
            values: vec![0; 4],
        },
    );
    let e = err_of(&odd);
    assert!(
        e.contains("small") && e.contains("size 2×2 differs from 5×4"),
        "{e}"
    );
    // A truncated slice.
    let tr = dir.join("trunc");
    write_series(&tr, "1.2.3.5", &[0, 1], |_| (1.0, 0.0));
    let f = tr.join("IM0100");
    let b = std::fs::read(&f).unwrap();
    std::fs::write(&f, &b[..b.len() - 11]).unwrap();
    let e = err_of(&tr);
    assert!(e.contains("IM0100"), "{e}");
    // Naming one slice of a series in a folder that also holds a damaged
    // file of another series: the series reads, with a note naming the
    // damaged file (a folder read whole still fails on it, above).
    let mixed = dir.join("mixed");
    write_series(&mixed, "1.2.3.6", &[0, 1, 2], |_| (1.0, 0.0));
    std::fs::write(mixed.join("broken.dcm"), &b[..b.len() - 11]).unwrap();
    let v = Volume::open(&mixed.join("IM0100"), None).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(v.dims, [5, 4, 3]);
    assert!(
        v.notes
            .iter()
            .any(|n| n.contains("skipped 1 damaged DICOM file") && n.contains("broken.dcm")),
        "{:?}",
        v.notes
    );
    // A rescale that cannot map values is an error naming the tag and what
    // the file holds, never NaN voxels or a silent slope of 1.
    for (k, (slope, inter, expect)) in [
        (f64::NAN, 0.0, "RescaleSlope 'NaN'"),
        (f64::INFINITY, 0.0, "RescaleSlope 'inf'"),
        (0.0, 0.0, "RescaleSlope 0 must be finite and non-zero"),
        (1.0, f64::NAN, "RescaleIntercept 'NaN'"),
    ]
    .into_iter()
    .enumerate()
    {
        let bad = dir.join(format!("bad-rescale-{k}"));
        write_series(&bad, "1.2.3.9", &[0, 1], |_| (slope, inter));
        let e = err_of(&bad);
        assert!(e.contains(expect), "{expect}: {e}");
    }
    // ImageOrientationPatient stored unnormalized (ten times too long):
    // read as the unit directions, the same volume and slice spacing as
    // the series written with unit vectors.
    let long = dir.join("long-iop");
    std::fs::create_dir_all(&long).unwrap();
    for k in 0..3usize {
        write_dcm(
            &long.join(format!("IM{:04}", 100 - k)),
            &DcmSlice {
                series: "1.2.3.7",
                position: Some([-10.0, 20.0, 30.0 + 2.5 * k as f64]),
                iop: [10.0, 0.0, 0.0, 0.0, 10.0, 0.0],
                rescale: (1.0, 0.0),
                instance: k as i32 + 1,
                cols: 5,
                rows: 4,
                values: (0..20).map(|n| dcm_value(n % 5, n / 5, k)).collect(),
            },
        );
    }
    let unit = dir.join("unit-iop");
    write_series(&unit, "1.2.3.8", &[0, 1, 2], |_| (1.0, 0.0));
    let (a, b) = (
        Volume::open(&long, None).unwrap(),
        Volume::open(&unit, None).unwrap(),
    );
    assert_eq!(a.spacing[2], 2.5, "slice spacing from unnormalized IOP");
    same(&a, &b);
    // No images, with a subfolder that has some.
    let empty = dir.join("empty");
    std::fs::create_dir_all(empty.join("series1")).unwrap();
    std::fs::copy(odd.join("small"), empty.join("series1/a")).unwrap();
    let e = err_of(&empty);
    assert!(
        e.contains("no DICOM image files") && e.contains("series1"),
        "{e}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// DICOM files written by another implementation (pydicom, the seeds of
/// the `dicom` fuzz target): explicit and implicit VR little endian and RLE
/// lossless single slices, and an 8-bit multi-frame file, each checked
/// voxel by voxel against the formula that made it (LPS: shown with i and
/// j reversed).
#[test]
fn dicom_files_from_another_writer() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tools/fuzz/corpus/dicom");
    for name in ["i16_explicit.dcm", "i16_implicit.dcm", "i16_rle.dcm"] {
        let v = Volume::open(&dir.join(name), None).unwrap();
        assert_eq!((v.dims, v.dtype()), ([5, 4, 1], DType::I16), "{name}");
        assert_eq!(v.spacing, [0.7, 0.5, 2.0], "{name}");
        assert_eq!(v.value_map, Some((1.0, -1024.0)), "{name}");
        for j in 0..4 {
            for i in 0..5 {
                let want = ((5 * j + i) * 37) as f64 - 300.0;
                assert_eq!(v.voxel(4 - i, 3 - j, 0), want, "{name} ({i}, {j})");
            }
        }
    }
    let v = Volume::open(&dir.join("u8_multiframe.dcm"), None).unwrap();
    assert_eq!((v.dims, v.dtype()), ([5, 4, 3], DType::U8));
    for f in 0..3 {
        for j in 0..4 {
            for i in 0..5 {
                assert_eq!(v.voxel(4 - i, 3 - j, f), (20 * f + 5 * j + i) as f64);
            }
        }
    }
}

/// DICOM files whose declared lengths lie: a pixel data element declaring
/// almost 4 GiB in a 1 kB file, and sequences nested 40 deep, are errors
/// naming the file and the byte, before the parser allocates what a length
/// says (it would zero-fill 4 GiB) or recurses per level.
#[test]
fn dicom_lying_lengths_and_deep_nesting_are_errors() {
    let dir = tmp("dcm-lies");
    let _ = std::fs::remove_dir_all(&dir);
    write_series(&dir, "1.2.3.8", &[0], |_| (1.0, 0.0));
    let good = std::fs::read(dir.join("IM0100")).unwrap();
    // Pixel data: (7FE0,0010) OW, 2 reserved bytes, 4-byte length.
    let at = good
        .windows(8)
        .position(|w| w == [0xE0, 0x7F, 0x10, 0x00, b'O', b'W', 0, 0])
        .unwrap();
    let mut lie = good.clone();
    lie[at + 8..at + 12].copy_from_slice(&0xFFFF_FFF0u32.to_le_bytes());
    let p = dir.join("lie.dcm");
    std::fs::write(&p, &lie).unwrap();
    let e = err_of(&p);
    assert!(
        e.contains("lie.dcm") && e.contains("(7FE0,0010) declares 4294967280 bytes"),
        "{e}"
    );
    // The end of the meta group (explicit VR LE, group 0002).
    let mut m = 132;
    while good[m..m + 2] == [2, 0] {
        let long = &good[m + 4..m + 6] == b"OB";
        m += if long {
            12 + u32::from_le_bytes(good[m + 8..m + 12].try_into().unwrap()) as usize
        } else {
            8 + u16::from_le_bytes(good[m + 6..m + 8].try_into().unwrap()) as usize
        };
    }
    let mut deep = good[..m].to_vec();
    for _ in 0..40 {
        deep.extend_from_slice(&[
            0x08, 0x00, 0x15, 0x11, b'S', b'Q', 0, 0, 0xFF, 0xFF, 0xFF, 0xFF,
        ]);
        deep.extend_from_slice(&[0xFE, 0xFF, 0x00, 0xE0, 0xFF, 0xFF, 0xFF, 0xFF]);
    }
    let p = dir.join("deep.dcm");
    std::fs::write(&p, &deep).unwrap();
    let e = err_of(&p);
    assert!(
        e.contains("deep.dcm") && e.contains("nested deeper than 32"),
        "{e}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The automatic TF on a generated signed distance field is the sdf-shell
/// preset (an opaque shell at distance 0, clear inside and far outside),
/// not the histogram rule, which would make the far outside the densest
/// material (a solid block); other generated fields keep the rule.
#[test]
fn auto_tf_on_a_generated_sdf_is_a_shell_at_zero() {
    for kind in ["sphere", "torus"] {
        let text = format!("[volume]\ngenerate = {{ kind = \"{kind}\" }}\ndims = [32, 32, 32]\n");
        let s = rtvg::scene::Scene::parse(&text, "sdf.toml", Path::new("/")).unwrap();
        assert!(s.tf.eval(0.0).1 > 0.5, "{kind}: opaque at distance 0");
        assert_eq!(s.tf.eval(0.3).1, 0.0, "{kind}: clear outside");
        assert_eq!(s.tf.eval(-0.3).1, 0.0, "{kind}: clear inside");
        assert!(
            s.volume
                .notes
                .iter()
                .any(|n| n.contains("signed distance field")),
            "{:?}",
            s.volume.notes
        );
    }
    let text = "[volume]\ngenerate = { kind = \"marschner-lobb\" }\ndims = [32, 32, 32]\n";
    let s = rtvg::scene::Scene::parse(text, "ml.toml", Path::new("/")).unwrap();
    assert!(s
        .volume
        .notes
        .iter()
        .any(|n| n.contains("Otsu") || n.contains("background peak")));
}

/// A NIfTI-1 .hdr/.img pair (and an Analyze 7.5 one, big-endian) is an
/// error that says so and how to convert it, whichever half is named; a
/// .img beside no such header is read as raw and fails for want of dims.
#[test]
fn nifti_pairs_are_an_error_saying_so() {
    for (name, big) in [("pair-le", false), ("pair-be", true)] {
        let hdr = tmp(&format!("{name}.hdr"));
        let img = tmp(&format!("{name}.img"));
        let mut h = vec![0u8; 348];
        let size = if big {
            348u32.to_be_bytes()
        } else {
            348u32.to_le_bytes()
        };
        h[..4].copy_from_slice(&size);
        h[344..348].copy_from_slice(b"ni1\0");
        std::fs::write(&hdr, &h).unwrap();
        std::fs::write(&img, [0u8; 64]).unwrap();
        for p in [&hdr, &img] {
            let e = Volume::open(p, None).unwrap_err().to_string();
            assert!(
                e.contains(".hdr/.img pair")
                    && e.contains(".nii.gz")
                    && e.contains(&*p.to_string_lossy()),
                "{e}"
            );
        }
    }
    let lone = tmp("lone.img");
    std::fs::write(&lone, [0u8; 64]).unwrap();
    let e = Volume::open(&lone, None).unwrap_err().to_string();
    assert!(!e.contains(".hdr/.img pair"), "{e}");
}

/// A JPEG frame must be the image the header describes: a 5x4 frame in a
/// DICOM whose Rows x Columns say 8 x 10 is an error naming both sizes
/// (the decoder would pad it into the larger image).
#[test]
fn dicom_jpeg_frame_of_another_size_is_an_error() {
    use dicom_core::value::{PixelFragmentSequence, Value};
    use dicom_core::{dicom_value, DataElement, VR};
    use dicom_dictionary_std::{tags, uids};
    use dicom_object::{meta::FileMetaTableBuilder, InMemDicomObject};
    // SOI, then a baseline frame header: precision 8, height 4, width 5,
    // one component; then end of image (the size check comes first).
    let jpeg = vec![
        0xff, 0xd8, 0xff, 0xc0, 0x00, 0x0b, 0x08, 0x00, 0x04, 0x00, 0x05, 0x01, 0x01, 0x11, 0x00,
        0xff, 0xd9,
    ];
    let el = vec![
        DataElement::new(tags::SOP_CLASS_UID, VR::UI, uids::CT_IMAGE_STORAGE),
        DataElement::new(tags::SOP_INSTANCE_UID, VR::UI, "1.2.826.0.1.3680043.9.77.1"),
        DataElement::new(
            tags::SERIES_INSTANCE_UID,
            VR::UI,
            "1.2.826.0.1.3680043.9.77",
        ),
        DataElement::new(tags::SAMPLES_PER_PIXEL, VR::US, dicom_value!(U16, 1)),
        DataElement::new(tags::PHOTOMETRIC_INTERPRETATION, VR::CS, "MONOCHROME2"),
        DataElement::new(tags::ROWS, VR::US, dicom_value!(U16, 8)),
        DataElement::new(tags::COLUMNS, VR::US, dicom_value!(U16, 10)),
        DataElement::new(tags::BITS_ALLOCATED, VR::US, dicom_value!(U16, 8)),
        DataElement::new(tags::BITS_STORED, VR::US, dicom_value!(U16, 8)),
        DataElement::new(tags::HIGH_BIT, VR::US, dicom_value!(U16, 7)),
        DataElement::new(tags::PIXEL_REPRESENTATION, VR::US, dicom_value!(U16, 0)),
        DataElement::new(
            tags::PIXEL_DATA,
            VR::OB,
            Value::from(PixelFragmentSequence::new(vec![], vec![jpeg])),
        ),
    ];
    let dir = tmp("jpeg-size");
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join("small.dcm");
    InMemDicomObject::from_element_iter(el)
        .with_meta(FileMetaTableBuilder::new().transfer_syntax(uids::JPEG_BASELINE8_BIT))
        .unwrap()
        .write_to_file(&p)
        .unwrap();
    let e = err_of(&p);
    assert!(
        e.contains("small.dcm") && e.contains("a JPEG frame of 5x4 pixels") && e.contains("10x8"),
        "{e}"
    );
}

/// `rtvg convert IN OUT.nrrd` keeps what the values mean and where they
/// are: a NIfTI CT's rescale (intercept -1024) is applied (int16 HU; a
/// fractional slope gives float32) and its orientation, applied at load,
/// is written as RAS space; read back, every voxel is the source's data
/// value at the same display position.
#[test]
fn convert_to_nrrd_keeps_rescale_and_orientation() {
    let vals: Vec<i16> = (0..24).map(|i| i * 100).collect();
    let bytes: Vec<u8> = vals.iter().flat_map(|v| v.to_le_bytes()).collect();
    let flip = [
        [-0.7, 0.0, 0.0, 0.0],
        [0.0, 0.7, 0.0, 0.0],
        [0.0, 0.0, 2.5, 0.0],
    ];
    for (name, scl, dtype) in [
        ("hu.nii", (1.0, -1024.0), DType::I16),
        ("frac.nii", (2.5, 0.5), DType::F32),
    ] {
        let src = tmp(name);
        write_nifti(
            &src,
            [4, 3, 2],
            4,
            [0.7, 0.7, 2.5],
            scl,
            Some(flip),
            &bytes,
            false,
        );
        let out = tmp(&format!("{name}.nrrd"));
        let c = rtvg::cli::run_captured([
            "rtvg",
            "convert",
            src.to_str().unwrap(),
            out.to_str().unwrap(),
        ]);
        assert!(c.result.is_ok(), "{:?} {}", c.result, c.stderr);
        assert!(
            c.stdout.contains("rescale") && c.stdout.contains("RAS+"),
            "{}",
            c.stdout
        );
        let a = Volume::open(&src, None).unwrap();
        let b = Volume::open(&out, None).unwrap();
        assert_eq!(
            (b.dims, b.dtype(), b.value_map),
            (a.dims, dtype, None),
            "{name}"
        );
        assert_eq!(b.spacing, a.spacing);
        let o = b.orientation.as_ref().expect("written as RAS space");
        assert_eq!(o.codes(), "RAS", "{name}");
        let (s, i) = a.value_map.unwrap();
        for k in 0..a.voxel_count() {
            assert_eq!(b.data.get(k), s * a.data.get(k) + i, "{name} voxel {k}");
        }
    }
}
