//! Hostile input never hangs, never grows memory without bound and never
//! crashes: devices, FIFOs, endless or binary headers, node cycles. Every
//! case must come back with an error naming the file within a few seconds
//! (a watchdog thread turns a hang into a failure).

use rtvg::volume::Volume;
use std::path::{Path, PathBuf};
use std::time::Duration;

fn dir() -> PathBuf {
    let d = std::env::temp_dir().join(format!("rtvg-hostile-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Runs `f` on another thread; fails if it takes longer than 20 s.
fn within<T: Send + 'static>(what: &str, f: impl FnOnce() -> T + Send + 'static) -> T {
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let _ = tx.send(f());
    });
    match rx.recv_timeout(Duration::from_secs(20)) {
        Ok(v) => v,
        Err(_) => panic!("{what}: no answer after 20 s (a hang or an unbounded read)"),
    }
}

fn open_err(what: &str, p: &Path) -> String {
    let p = p.to_path_buf();
    let r = within(what, move || {
        Volume::open(&p, None)
            .map(|_| ())
            .map_err(|e| e.to_string())
    });
    let e = r.expect_err(&format!("{what}: opened"));
    eprintln!("{what}: {e}");
    e
}

fn symlink(target: &str, link: &Path) {
    let _ = std::fs::remove_file(link);
    std::os::unix::fs::symlink(target, link).unwrap();
}

#[test]
fn devices_fifos_and_endless_headers_are_errors() {
    let d = dir();
    // /dev/zero under every reader's extension.
    for ext in ["nrrd", "nhdr", "mhd", "mha", "raw", "rtvgb"] {
        let p = d.join(format!("zero.{ext}"));
        symlink("/dev/zero", &p);
        let e = open_err(&format!("/dev/zero as .{ext}"), &p);
        assert!(e.contains("zero"), "{e}");
    }
    // A FIFO nobody writes to: opening it would block forever.
    let fifo = d.join("fifo.nrrd");
    let _ = std::fs::remove_file(&fifo);
    let ok = std::process::Command::new("mkfifo")
        .arg(&fifo)
        .status()
        .unwrap();
    assert!(ok.success());
    let e = open_err("FIFO", &fifo);
    assert!(e.contains("regular"), "{e}");
    // A detached NRRD whose data file is /dev/zero.
    let hdr = d.join("detached.nhdr");
    std::fs::write(
        &hdr,
        "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 4 4 4\nencoding: raw\ndata file: /dev/zero\n",
    )
    .unwrap();
    let e = open_err("data file /dev/zero", &hdr);
    assert!(e.contains("regular"), "{e}");
    // Binary garbage without a newline (10 MB), as NRRD and MetaImage.
    let junk: Vec<u8> = (0..10_000_000u32)
        .map(|i| (i.wrapping_mul(2654435761) >> 24) as u8 | 1)
        .collect();
    let junk: Vec<u8> = junk
        .into_iter()
        .map(|b| if b == b'\n' { b'x' } else { b })
        .collect();
    for (name, prefix) in [
        ("junk.nrrd", &b""[..]),
        ("long.nrrd", &b"NRRD0004\ntype: "[..]),
        ("junk.mhd", &b"NDims = "[..]),
    ] {
        let p = d.join(name);
        let mut bytes = prefix.to_vec();
        bytes.extend(&junk);
        std::fs::write(&p, bytes).unwrap();
        let e = open_err(name, &p);
        assert!(e.contains(name), "the error does not name the file: {e}");
    }
}

#[test]
fn scene_and_mesh_files_that_never_end_are_errors() {
    let d = dir();
    let scene = d.join("zero.toml");
    symlink("/dev/zero", &scene);
    let s = scene.clone();
    let e = within("scene /dev/zero", move || {
        rtvg::scene::Scene::load(&s).map(|_| ())
    })
    .expect_err("loaded")
    .to_string();
    assert!(e.contains("regular") || e.contains("zero"), "{e:#}");
    for ext in ["obj", "ply", "gltf", "glb"] {
        let p = d.join(format!("zero.{ext}"));
        symlink("/dev/zero", &p);
        let pp = p.clone();
        let e = within(&format!("/dev/zero as .{ext}"), move || {
            rtvg::geometry::load_mesh(&pp).map(|_| ())
        })
        .expect_err("loaded");
        assert!(e.contains("regular"), "{e}");
    }
}

#[test]
fn gltf_node_cycles_are_errors() {
    let d = dir();
    let p = d.join("cycle.gltf");
    // Two nodes, each the other's child.
    std::fs::write(
        &p,
        r#"{"asset":{"version":"2.0"},"scene":0,"scenes":[{"nodes":[0]}],
            "nodes":[{"children":[1]},{"children":[0]}]}"#,
    )
    .unwrap();
    let pp = p.clone();
    let e = within("glTF cycle", move || {
        rtvg::geometry::load_mesh(&pp).map(|_| ())
    })
    .expect_err("a cyclic glTF loaded");
    eprintln!("glTF cycle: {e}");
    assert!(e.contains("cycle.gltf"), "{e}");
}

/// Brick caches are validated like any foreign file: every damaged header
/// field and a truncated file are errors naming the problem, never a panic
/// or a read past the end; a good cache's histogram is the source's.
#[test]
fn damaged_brick_caches_are_errors() {
    let d = dir();
    let nrrd = d.join("src.nrrd");
    let mut bytes =
        b"NRRD0004\ntype: uint16\ndimension: 3\nsizes: 20 12 9\nendian: little\nencoding: raw\n\n"
            .to_vec();
    bytes.extend((0..20 * 12 * 9u32).flat_map(|i| (((i * 37) % 4000) as u16).to_le_bytes()));
    std::fs::write(&nrrd, &bytes).unwrap();
    let cache = d.join("good.rtvgb");
    rtvg::volume::cache::convert(&nrrd, &cache, None, 8, &|_, _| {}).unwrap();
    let good = std::fs::read(&cache).unwrap();
    // The real histogram, streamed from the cache.
    let hc = Volume::open(&cache, None).unwrap().histogram(32).unwrap();
    let hn = Volume::open(&nrrd, None).unwrap().histogram(32).unwrap();
    assert_eq!(hc, hn, "the cache's histogram differs from its source's");
    assert_eq!(hc.iter().sum::<u64>(), 20 * 12 * 9);
    // The header: magic line, JSON line, spaces up to the first array.
    let nl1 = good.iter().position(|&b| b == b'\n').unwrap();
    let nl2 = nl1 + 1 + good[nl1 + 1..].iter().position(|&b| b == b'\n').unwrap();
    let room = nl2 + 1 + good[nl2 + 1..].iter().take_while(|&&b| b == b' ').count();
    let header: serde_json::Value = serde_json::from_slice(&good[nl1 + 1..nl2]).unwrap();
    let with = |edit: &dyn Fn(&mut serde_json::Value)| -> Vec<u8> {
        let mut h = header.clone();
        edit(&mut h);
        let json = serde_json::to_string(&h).unwrap();
        let mut out = good[..nl1 + 1].to_vec();
        out.extend(json.as_bytes());
        out.push(b'\n');
        assert!(out.len() <= room, "edited header does not fit");
        out.resize(room, b' ');
        out.extend(&good[room..]);
        out
    };
    let cases: Vec<(&str, Vec<u8>)> = vec![
        ("brick 0", with(&|h| h["brick"] = 0.into())),
        ("brick 3", with(&|h| h["brick"] = 3.into())),
        ("apron 99", with(&|h| h["apron"] = 99.into())),
        ("dims 0", with(&|h| h["dims"][1] = 0.into())),
        ("dims huge", with(&|h| h["dims"][0] = (1u64 << 40).into())),
        ("spacing 0", with(&|h| h["spacing"][2] = 0.0.into())),
        (
            "range reversed",
            with(&|h| h["range"] = serde_json::json!([5.0, 1.0])),
        ),
        (
            "one level offset missing",
            with(&|h| {
                h["level_offsets"].as_array_mut().unwrap().pop();
            }),
        ),
        (
            "level offset into the header",
            with(&|h| h["level_offsets"][0] = 3.into()),
        ),
        (
            "level offset past the end",
            with(&|h| h["level_offsets"][1] = (1u64 << 50).into()),
        ),
        (
            "brick table overflow",
            with(&|h| h["brick_table"] = u64::MAX.into()),
        ),
        (
            "cell table past the end",
            with(&|h| {
                let off = h["cell_table"].as_u64().unwrap();
                h["cell_table"] = (off + 64).into()
            }),
        ),
        ("truncated", good[..good.len() - 100].to_vec()),
        ("header only", good[..room].to_vec()),
        ("bad magic", {
            let mut b = good.clone();
            b[0] = b'X';
            b
        }),
    ];
    // Damage every field check passes: the brick table zeroed, every brick
    // marked constant (min = max), the cell table zeroed; with the
    // checksum, and without it (a cache written before it existed: the
    // bricks' span against the header's range).
    let table = |name: &str| header[name].as_u64().unwrap() as usize;
    let (bt, ct) = (table("brick_table"), table("cell_table"));
    let zeroed =
        |b: &mut Vec<u8>, from: usize, to: usize| b[from..to].iter_mut().for_each(|x| *x = 0);
    let mut quiet: Vec<(&str, Vec<u8>, &str)> = Vec::new();
    let mut b = good.clone();
    zeroed(&mut b, bt, ct);
    quiet.push(("brick table zeroed", b, "checksum"));
    let mut b = good.clone();
    for i in (bt..ct).step_by(16) {
        let lo: [u8; 8] = b[i..i + 8].try_into().unwrap();
        b[i + 8..i + 16].copy_from_slice(&lo);
    }
    quiet.push(("every brick constant", b, "checksum"));
    let mut b = good.clone();
    let end = ct + (ct - bt).min(good.len() - ct);
    zeroed(&mut b, ct, end.min(good.len()));
    quiet.push(("cell table zeroed", b, "checksum"));
    let old = with(&|h| {
        h.as_object_mut().unwrap().remove("table_checksum");
    });
    let mut b = old.clone();
    zeroed(&mut b, bt, ct);
    quiet.push(("brick table zeroed, no checksum", b, "spans"));
    for (what, bytes, expect) in quiet {
        let p = d.join("quiet.rtvgb");
        std::fs::write(&p, &bytes).unwrap();
        let e = open_err(&format!("cache: {what}"), &p);
        assert!(
            e.contains("quiet.rtvgb") && e.contains("damaged cache") && e.contains(expect),
            "{what}: {e}"
        );
    }
    let p = d.join("old.rtvgb");
    std::fs::write(&p, &old).unwrap();
    Volume::open(&p, None).expect("a cache without a checksum still reads");
    for (what, bytes) in cases {
        let p = d.join("bad.rtvgb");
        std::fs::write(&p, &bytes).unwrap();
        let e = open_err(&format!("cache: {what}"), &p);
        assert!(
            e.contains("bad.rtvgb"),
            "{what}: the error does not name the file: {e}"
        );
    }
}

fn voxels(p: &Path) -> Vec<u8> {
    let v = Volume::open(p, None).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    (0..v.data.len()).map(|i| v.data.get(i) as u8).collect()
}

/// Third round, the readers: skips that run past the data are errors (not
/// a loop over end-of-file), junk in a skip is an error (not 0), `byte
/// skip` applies to the decompressed stream with gzip, and `byte skip: -1`
/// / `HeaderSize = -1` seek to the file's last bytes.
#[test]
fn skips_are_bounded_checked_and_applied() {
    let d = dir().join("skips");
    std::fs::create_dir_all(&d).unwrap();
    let data: Vec<u8> = (1..=8).collect();
    let head =
        |extra: &str| format!("NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\n{extra}\n\n");
    // line skip 1e12 over a file of two lines: an error at once.
    let p = d.join("lines.nrrd");
    let mut b = head("encoding: raw\nline skip: 1000000000000").into_bytes();
    b.extend(b"one\ntwo\n");
    std::fs::write(&p, b).unwrap();
    let e = open_err("line skip 1e12", &p);
    assert!(
        e.contains("line skip") && e.contains("ends after 2 lines"),
        "{e}"
    );
    // Junk skips.
    for (key, val) in [
        ("byte skip", "12x"),
        ("line skip", "two"),
        ("byte skip", "-7"),
    ] {
        let p = d.join("junk.nrrd");
        let mut b = head(&format!("encoding: raw\n{key}: {val}")).into_bytes();
        b.extend(&data);
        std::fs::write(&p, b).unwrap();
        let e = open_err(&format!("{key}: {val}"), &p);
        assert!(e.contains(key) && e.contains(val), "{e}");
    }
    // byte skip with gzip: skipped in the decompressed stream.
    let p = d.join("gz.nrrd");
    let mut b = head("encoding: gzip\nbyte skip: 3").into_bytes();
    let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
    std::io::Write::write_all(&mut gz, &[9, 9, 9]).unwrap();
    std::io::Write::write_all(&mut gz, &data).unwrap();
    b.extend(gz.finish().unwrap());
    std::fs::write(&p, b).unwrap();
    assert_eq!(voxels(&p), data, "gzip byte skip");
    // byte skip -1 on a detached file: its last 8 bytes, however long.
    let raw = d.join("tail.raw");
    let mut big = vec![7u8; 1 << 20];
    big.extend(&data);
    std::fs::write(&raw, &big).unwrap();
    let p = d.join("tail.nhdr");
    std::fs::write(
        &p,
        head("encoding: raw\nbyte skip: -1\ndata file: tail.raw"),
    )
    .unwrap();
    assert_eq!(voxels(&p), data, "byte skip -1");
    std::fs::write(&raw, &data[..5]).unwrap();
    let e = open_err("byte skip -1, 5 bytes", &p);
    assert!(e.contains("truncated") && e.contains("found 5"), "{e}");
    let p = d.join("gz-tail.nhdr");
    std::fs::write(
        &p,
        head("encoding: gzip\nbyte skip: -1\ndata file: tail.raw"),
    )
    .unwrap();
    let e = open_err("byte skip -1 with gzip", &p);
    assert!(e.contains("byte skip -1") && e.contains("raw"), "{e}");
    // MetaImage HeaderSize -1: the detached file's last bytes.
    std::fs::write(&raw, &big).unwrap();
    let mhd = |hs: &str| {
        format!("NDims = 3\nDimSize = 2 2 2\nElementType = MET_UCHAR\nHeaderSize = {hs}\nElementDataFile = tail.raw\n")
    };
    let p = d.join("tail.mhd");
    std::fs::write(&p, mhd("-1")).unwrap();
    assert_eq!(voxels(&p), data, "HeaderSize -1");
    std::fs::write(&p, mhd("1048576")).unwrap();
    assert_eq!(voxels(&p), data, "HeaderSize 1048576");
    for bad in ["x12", "-3"] {
        std::fs::write(&p, mhd(bad)).unwrap();
        let e = open_err(&format!("HeaderSize {bad}"), &p);
        assert!(e.contains("HeaderSize") && e.contains(bad), "{e}");
    }
    std::fs::write(&p, mhd("2000000")).unwrap();
    let e = open_err("HeaderSize past the end", &p);
    assert!(e.contains("HeaderSize 2000000"), "{e}");
}

/// A FIFO in a folder read as a DICOM series is not opened (opening it
/// would block); a damaged file of another series is skipped with a note.
#[test]
fn dicom_folders_skip_fifos() {
    let d = dir().join("dicom-fifo");
    std::fs::create_dir_all(&d).unwrap();
    let fifo = d.join("pipe.dcm");
    let _ = std::fs::remove_file(&fifo);
    assert!(std::process::Command::new("mkfifo")
        .arg(&fifo)
        .status()
        .unwrap()
        .success());
    std::fs::write(d.join("notes.txt"), b"not an image").unwrap();
    let e = open_err("a folder with a FIFO", &d);
    assert!(e.contains("no DICOM image files"), "{e}");
}

/// Control characters a file puts into an error (ESC, BEL) reach the
/// terminal escaped: a file cannot drive it.
#[test]
fn errors_quote_control_characters_escaped() {
    let d = dir();
    let p = d.join("escape.nrrd");
    std::fs::write(
        &p,
        b"NRRD0004\ntype: \x1b[2J\x1b]0;owned\x07\ndimension: 3\nsizes: 2 2 2\nencoding: raw\n\n",
    )
    .unwrap();
    let c = rtvg::cli::run_captured(["rtvg", "info", p.to_str().unwrap()]);
    assert!(c.result.is_err(), "read a type of escapes");
    assert!(
        !c.stderr.contains('\x1b') && !c.stderr.contains('\x07'),
        "{:?}",
        c.stderr
    );
    assert!(c.stderr.contains("\\u{1b}[2J"), "{:?}", c.stderr);
    let scene = d.join("escape.toml");
    std::fs::write(
        &scene,
        "[volume]\ngenerate = { kind = \"sphere\" }\n\x1b[31m = 1\n",
    )
    .unwrap();
    let c = rtvg::cli::run_captured(["rtvg", "scene", scene.to_str().unwrap()]);
    assert!(c.result.is_err());
    assert!(!c.stderr.contains('\x1b'), "{:?}", c.stderr);
    let msg = rtvg::cli::console::printable("a\x1bb\tc\nd\x07");
    assert_eq!(msg, "a\\u{1b}b\tc\nd\\u{7}");
}

/// The command line's bad values of this round: a reference stride of 0,
/// an output format convert does not write, a cache converted into a
/// cache, and an output that is a file the scene reads (a style image).
/// Each is an error before any work, naming the option or the file.
#[test]
fn command_line_outputs_and_strides_are_checked() {
    let d = dir().join("cli3");
    std::fs::create_dir_all(&d).unwrap();
    let run = |args: &[&str]| {
        let mut a = vec!["rtvg"];
        a.extend(args);
        rtvg::cli::run_captured(a)
    };
    let e = run(&["bench", "--ref-stride", "0"])
        .result
        .unwrap_err()
        .to_string();
    assert!(e.contains("--ref-stride") && e.contains('0'), "{e}");
    let nrrd = d.join("v.nrrd");
    std::fs::write(
        &nrrd,
        b"NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nencoding: raw\n\n\x01\x02\x03\x04\x05\x06\x07\x08",
    )
    .unwrap();
    let zarr = d.join("v.zarr");
    let e = run(&["convert", nrrd.to_str().unwrap(), zarr.to_str().unwrap()])
        .result
        .unwrap_err();
    let e = format!("{e:#}");
    assert!(
        e.contains(".nrrd") && e.contains(".rtvgb") && !zarr.exists(),
        "{e}"
    );
    let cache = d.join("v.rtvgb");
    assert!(
        run(&["convert", nrrd.to_str().unwrap(), cache.to_str().unwrap()])
            .result
            .is_ok()
    );
    let again = d.join("w.rtvgb");
    let e = run(&["convert", cache.to_str().unwrap(), again.to_str().unwrap()])
        .result
        .unwrap_err();
    assert!(
        format!("{e:#}").contains("already a brick cache") && !again.exists(),
        "{e:#}"
    );
    let leftovers: Vec<_> = std::fs::read_dir(&d)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
        .filter(|n| n.starts_with('.'))
        .collect();
    assert!(leftovers.is_empty(), "partial files left: {leftovers:?}");
    // -o naming the scene's sphere map: refused, the image untouched.
    let png = d.join("map.png");
    image::RgbImage::from_pixel(8, 8, image::Rgb([200, 100, 50]))
        .save(&png)
        .unwrap();
    let before = std::fs::read(&png).unwrap();
    let scene = d.join("styled.toml");
    std::fs::write(
        &scene,
        "[volume]\ngenerate = { kind = \"torus\" }\ndims = [8, 8, 8]\n[render]\nwidth = 8\nheight = 8\nblend = \"iso\"\niso_value = 0.0\n[style]\nsphere_map = \"map.png\"\n",
    )
    .unwrap();
    for cmd in ["render", "reference"] {
        let c = run(&[cmd, scene.to_str().unwrap(), "-o", png.to_str().unwrap()]);
        let e = format!("{:#}", c.result.unwrap_err());
        assert!(
            e.contains("is the input") && e.contains("map.png"),
            "{cmd}: {e}"
        );
        assert_eq!(
            std::fs::read(&png).unwrap(),
            before,
            "{cmd} overwrote the sphere map"
        );
    }
}

/// Transfer functions: a control point of 6 numbers is an error naming
/// it; a ParaView map written from high to low values reads as the same
/// map written from low to high.
#[test]
fn tf_points_and_paraview_order_are_checked() {
    let d = dir();
    let text = "[volume]\ngenerate = { kind = \"sphere\" }\ndims = [8, 8, 8]\n[transfer_function]\npoints = [[-1, 0, 0, 0, 0], [1, 1, 1, 1, 1, 9]]\n";
    let e = rtvg::scene::Scene::parse(text, "six.toml", &d).unwrap_err();
    let e = format!("{e:#}");
    assert!(
        e.contains("points") && e.contains("point 2: 6 numbers"),
        "{e}"
    );
    let write = |name: &str, rgb: &str, pts: &str| {
        let p = d.join(name);
        std::fs::write(
            &p,
            format!("[{{\"Name\": \"m\", \"RGBPoints\": [{rgb}], \"Points\": [{pts}]}}]"),
        )
        .unwrap();
        rtvg::tf::TransferFunction::from_paraview_json(&p, None, 0.5).unwrap()
    };
    let up = write(
        "up.json",
        "0, 0, 0, 1, 0.5, 0, 1, 0, 1, 1, 0, 0",
        "0, 0, 0.5, 0, 1, 0.8, 0.5, 0",
    );
    let down = write(
        "down.json",
        "1, 1, 0, 0, 0.5, 0, 1, 0, 0, 0, 0, 1",
        "1, 0.8, 0.5, 0, 0, 0, 0.5, 0",
    );
    assert_eq!(format!("{:?}", up.points), format!("{:?}", down.points));
    assert!(up.points.iter().any(|p| p.opacity > 0.5), "{:?}", up.points);
}

/// Files and folders rtvg does not read are named by what they are (a
/// TIFF stack, a Zarr store, a VTK file), and the error lists every format
/// it does read, NIfTI and DICOM included.
#[test]
fn unread_formats_are_named() {
    let d = dir().join("formats");
    let tiffs = d.join("stack");
    std::fs::create_dir_all(&tiffs).unwrap();
    for i in 0..3 {
        std::fs::write(tiffs.join(format!("z{i}.tif")), b"II*\0\x08\0\0\0rest").unwrap();
    }
    let e = open_err("a TIFF stack", &tiffs);
    assert!(e.contains("3 file(s)") && e.contains("TIFF"), "{e}");
    let zarr = d.join("v.zarr");
    std::fs::create_dir_all(&zarr).unwrap();
    std::fs::write(zarr.join(".zgroup"), b"{\"zarr_format\": 2}").unwrap();
    let e = open_err("a Zarr store", &zarr);
    assert!(
        e.contains("Zarr store") && e.contains("NIfTI") && e.contains("DICOM"),
        "{e}"
    );
    let vtk = d.join("v.vtk");
    std::fs::write(&vtk, b"# vtk DataFile Version 3.0\nvolume\nBINARY\n").unwrap();
    let e = open_err("a legacy VTK file", &vtk);
    assert!(e.contains("legacy VTK") && e.contains(".nii.gz"), "{e}");
    let other = d.join("v.dat");
    std::fs::write(&other, b"\x01\x02\x03 nothing known").unwrap();
    let e = open_err("an unknown file", &other);
    assert!(
        e.contains("unknown format") && e.contains("NIfTI") && e.contains("DICOM"),
        "{e}"
    );
}

/// Data past what the header describes is a mismatch, for compressed and
/// attached MetaImage data as for raw NRRD: more decompressed voxels,
/// junk after a gzip stream, bytes after LOCAL data. Axes of `space
/// directions` off a right angle are rendered as a box, with a note
/// giving the angle.
#[test]
fn trailing_data_and_sheared_axes_are_reported() {
    let d = dir().join("trailing");
    std::fs::create_dir_all(&d).unwrap();
    let gz = |bytes: &[u8]| {
        let mut e = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
        std::io::Write::write_all(&mut e, bytes).unwrap();
        e.finish().unwrap()
    };
    let head = "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nencoding: gzip\n\n";
    let p = d.join("more.nrrd");
    let mut b = head.as_bytes().to_vec();
    b.extend(gz(&[1u8; 9]));
    std::fs::write(&p, &b).unwrap();
    let e = open_err("9 voxels for 8", &p);
    assert!(
        e.contains("mismatch") && e.contains("follow the voxels"),
        "{e}"
    );
    let mut b = head.as_bytes().to_vec();
    b.extend(gz(&[1u8; 8]));
    b.extend(b"junk after the stream");
    std::fs::write(&p, &b).unwrap();
    let e = open_err("junk after gzip", &p);
    assert!(e.contains("data after the voxels"), "{e}");
    let mha = |extra: &[u8]| {
        let mut b =
            b"NDims = 3\nDimSize = 2 2 2\nElementType = MET_UCHAR\nElementDataFile = LOCAL\n"
                .to_vec();
        b.extend([2u8; 8]);
        b.extend(extra);
        b
    };
    let p = d.join("local.mha");
    std::fs::write(&p, mha(b"")).unwrap();
    assert_eq!(voxels(&p), vec![2u8; 8]);
    std::fs::write(&p, mha(b"\x05\x05")).unwrap();
    let e = open_err("attached data past DimSize", &p);
    assert!(
        e.contains("mismatch") && e.contains("the attached data"),
        "{e}"
    );
    // Sheared axes: a note with the angle, the volume still read.
    let p = d.join("shear.nrrd");
    let mut b = b"NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nspace: RAS\nspace directions: (1,0,0) (0.5,1,0) (0,0,1)\nencoding: raw\n\n".to_vec();
    b.extend([3u8; 8]);
    std::fs::write(&p, &b).unwrap();
    let v = Volume::open(&p, None).unwrap();
    assert!(
        v.notes
            .iter()
            .any(|n| n.contains("not orthogonal") && n.contains("26.57°")),
        "{:?}",
        v.notes
    );
    let p = d.join("square.nrrd");
    let mut b = b"NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nspace: RAS\nspace directions: (0,2,0) (1,0,0) (0,0,1)\nencoding: raw\n\n".to_vec();
    b.extend([3u8; 8]);
    std::fs::write(&p, &b).unwrap();
    let v = Volume::open(&p, None).unwrap();
    assert!(
        !v.notes.iter().any(|n| n.contains("orthogonal")),
        "{:?}",
        v.notes
    );
}

/// `rtvg convert IN OUT.rtvgb` checks what the cache's reader would: a
/// NaN voxel or a spacing of 0 is an error naming the input (not the
/// cache's temporary file), and no cache is left behind.
#[test]
fn convert_names_the_input_for_its_content() {
    let d = dir().join("convert-content");
    std::fs::create_dir_all(&d).unwrap();
    let nan = d.join("nan.nrrd");
    let mut b =
        b"NRRD0004\ntype: float\ndimension: 3\nsizes: 2 2 2\nendian: little\nencoding: raw\n\n"
            .to_vec();
    for v in [1.0f32, 2.0, 3.0, f32::NAN, 5.0, 6.0, 7.0, 8.0] {
        b.extend(v.to_le_bytes());
    }
    std::fs::write(&nan, &b).unwrap();
    let raw = d.join("zero.raw");
    std::fs::write(&raw, [1u8; 8]).unwrap();
    std::fs::write(
        d.join("zero.json"),
        r#"{"dims": [2, 2, 2], "dtype": "u8", "spacing": [0, 1, 1]}"#,
    )
    .unwrap();
    for (input, expect) in [
        (&nan, "voxel (1, 1, 0) is NaN"),
        (&raw, "spacing 0 along axis 0"),
    ] {
        let out = d.join("out.rtvgb");
        let c = rtvg::cli::run_captured([
            "rtvg",
            "convert",
            input.to_str().unwrap(),
            out.to_str().unwrap(),
        ]);
        let e = format!("{:#}", c.result.unwrap_err());
        assert!(
            e.starts_with(&input.display().to_string()) && e.contains(expect),
            "{e}"
        );
        assert!(!out.exists() && !e.contains("partial"), "{e}");
    }
}

/// Spacing so unequal that no camera can resolve the volume (slices 1e15
/// apart with 0.5 mm pixels) is blamed on the spacing, not the camera.
#[test]
fn extreme_anisotropy_names_the_spacing() {
    let d = dir();
    let p = d.join("aniso.nrrd");
    let mut b = b"NRRD0004\ntype: uint8\ndimension: 3\nsizes: 4 4 4\nspacings: 0.5 0.5 1e15\nencoding: raw\n\n".to_vec();
    b.extend([9u8; 64]);
    std::fs::write(&p, &b).unwrap();
    let e = format!(
        "{:#}",
        rtvg::scene::Scene::for_volume(&p, Default::default()).unwrap_err()
    );
    assert!(
        e.contains("aniso.nrrd") && e.contains("spacing") && !e.contains("camera is"),
        "{e}"
    );
    let text = format!(
        "[volume]\nfile = {:?}\nspacing = [1, 1, 1e14]\n",
        p.display().to_string()
    );
    let e = format!(
        "{:#}",
        rtvg::scene::Scene::parse(&text, "s.toml", &d).unwrap_err()
    );
    assert!(
        e.contains("line 3: [volume] spacing") && e.contains("too unequal"),
        "{e}"
    );
    // Inside the range, nothing changes.
    let text = format!(
        "[volume]\nfile = {:?}\nspacing = [1, 1, 1e9]\n",
        p.display().to_string()
    );
    rtvg::scene::Scene::parse(&text, "s.toml", &d).unwrap();
}

/// A glTF accessor that runs past its buffer view, or a view past its
/// buffer, is an error naming the accessor and the sizes, not "a
/// primitive without POSITION"; the same file with a buffer long enough
/// loads.
#[test]
fn gltf_accessors_past_their_buffers_are_named() {
    let d = dir();
    // One triangle: 3 positions of 12 bytes in a 36-byte buffer.
    let tri: Vec<u8> = [[0f32, 0., 0.], [1., 0., 0.], [0., 1., 0.]]
        .iter()
        .flat_map(|p| p.iter().flat_map(|c| c.to_le_bytes()))
        .collect();
    std::fs::write(d.join("tri.bin"), &tri).unwrap();
    let gltf = |count: usize, view_len: usize| {
        format!(
            r#"{{"asset":{{"version":"2.0"}},"scene":0,"scenes":[{{"nodes":[0]}}],"nodes":[{{"mesh":0}}],
            "meshes":[{{"primitives":[{{"attributes":{{"POSITION":0}}}}]}}],
            "accessors":[{{"bufferView":0,"componentType":5126,"count":{count},"type":"VEC3","min":[0,0,0],"max":[1,1,0]}}],
            "bufferViews":[{{"buffer":0,"byteLength":{view_len}}}],
            "buffers":[{{"uri":"tri.bin","byteLength":36}}]}}"#
        )
    };
    let p = d.join("acc.gltf");
    std::fs::write(&p, gltf(3, 36)).unwrap();
    rtvg::geometry::load_mesh(&p).expect("a good triangle");
    for (count, view, expect) in [
        (10, 36, "10 elements of 12 bytes"),
        (3, 120, "runs past the end of buffer 0"),
    ] {
        std::fs::write(&p, gltf(count, view)).unwrap();
        let pp = p.clone();
        let e = within("glTF accessor", move || {
            rtvg::geometry::load_mesh(&pp).map(|_| ())
        })
        .expect_err("loaded");
        assert!(
            e.contains("acc.gltf") && e.contains("POSITION accessor 0") && e.contains(expect),
            "{count} {view}: {e}"
        );
    }
}

/// Tiny spacings: the default near plane scales with the volume (1e-4
/// voxel of its smallest spacing at least, 1/1000 of the eye's distance),
/// so a volume of spacing 1e-7 lies beyond it, for orbit and look-at
/// cameras, and far volumes keep the near plane a thousandth of the way.
#[test]
fn default_near_plane_scales_with_the_volume() {
    let d = dir();
    for spacing in [1e-7, 1e-4, 1.0, 1e6] {
        for camera in ["", "eye = [EYE, 0, 0]\ntarget = [0, 0, 0]\n"] {
            let camera = camera.replace("EYE", &format!("{}", 60.0 * spacing));
            let text = format!(
                "[volume]\ngenerate = {{ kind = \"sphere\" }}\ndims = [16, 16, 16]\nspacing = [{spacing:e}, {spacing:e}, {spacing:e}]\n[camera]\n{camera}"
            );
            let s = rtvg::scene::Scene::parse(&text, "tiny.toml", &d).unwrap();
            let c = s.camera;
            let dist = (c.eye - s.volume.box_min().lerp(s.volume.box_max(), 0.5)).length();
            let front = dist - 0.5 * s.volume.extent().length();
            assert!(
                c.near > 0.0 && c.near <= 1e-3 * dist * (1.0 + 1e-12) && c.near < front,
                "spacing {spacing}: near {} against the volume's front at {front}",
                c.near
            );
        }
    }
}

/// A step longer than the volume's diagonal would put every ray's first
/// sample past the volume (a blank frame on the device only): an error
/// naming `step` and the diagonal; a step up to the diagonal is accepted.
#[test]
fn steps_past_the_volume_are_errors() {
    let d = dir();
    let scene = |step: &str| {
        format!("[volume]\ngenerate = {{ kind = \"sphere\" }}\ndims = [8, 8, 8]\n[render]\nstep = {step}\n")
    };
    let e = format!(
        "{:#}",
        rtvg::scene::Scene::parse(&scene("1e9"), "far.toml", &d).unwrap_err()
    );
    assert!(
        e.contains("line 5: [render] step") && e.contains("diagonal (13.9 voxels)"),
        "{e}"
    );
    rtvg::scene::Scene::parse(&scene("13.8"), "far.toml", &d).unwrap();
}
