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
