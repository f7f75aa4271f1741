//! Replays the fuzz targets' committed seed corpora (tools/fuzz/corpus/)
//! and every input a fuzzer ever crashed on (tools/fuzz/regressions/)
//! through the same entry points (rtvg::fuzzing): each must return — with
//! or without an error — without a panic and within a time bound.

use std::path::Path;
use std::time::{Duration, Instant};

#[test]
fn corpora_and_regressions_replay_without_panics() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("tools/fuzz");
    let mut total = 0;
    for (name, run) in rtvg::fuzzing::TARGETS {
        let mut n = 0;
        for dir in ["corpus", "regressions"] {
            let d = root.join(dir).join(name);
            let Ok(entries) = std::fs::read_dir(&d) else {
                continue;
            };
            let mut files: Vec<_> = entries.filter_map(|e| e.ok()).map(|e| e.path()).collect();
            files.sort();
            for f in files {
                let data = std::fs::read(&f).unwrap();
                let t0 = Instant::now();
                let r = std::panic::catch_unwind(|| run(&data));
                assert!(r.is_ok(), "{name}: {} panicked", f.display());
                assert!(
                    t0.elapsed() < Duration::from_secs(20),
                    "{name}: {} took {:?}",
                    f.display(),
                    t0.elapsed()
                );
                n += 1;
            }
        }
        assert!(n > 0, "{name}: no seed corpus in tools/fuzz/corpus/{name}");
        eprintln!("{name}: {n} inputs replayed");
        total += n;
    }
    eprintln!("{total} fuzz inputs replayed");
}
