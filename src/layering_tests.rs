//! The crate's layering, read from its source: which modules a module may
//! name (`crate::...` paths outside comments), and where `unsafe` may be
//! (only under `src/gpu/`). A lower layer never stores or builds a higher
//! layer's type; a change that makes it do so fails here, naming the line.

use std::path::{Path, PathBuf};

/// Each top-level module, and the modules it must not name.
const RULES: &[(&str, &[&str])] = &[
    (
        "gpu",
        &[
            "volume",
            "tf",
            "model",
            "geometry",
            "residency",
            "reference",
            "scene",
            "render",
            "bench",
            "cli",
        ],
    ),
    (
        "volume",
        &["residency", "reference", "scene", "render", "bench", "cli"],
    ),
    (
        "tf",
        &["residency", "reference", "scene", "render", "bench", "cli"],
    ),
    (
        "model",
        &["residency", "reference", "scene", "render", "bench", "cli"],
    ),
    (
        "geometry",
        &["residency", "reference", "scene", "render", "bench", "cli"],
    ),
    (
        "residency",
        &["reference", "scene", "render", "bench", "cli"],
    ),
    (
        "reference",
        &["residency", "scene", "render", "bench", "cli"],
    ),
    ("scene", &["residency", "render", "bench", "cli"]),
    ("render", &["scene", "bench", "cli"]),
    ("bench", &["cli"]),
];

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap().flatten() {
        let p = e.path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// The top-level module a file under src/ belongs to (`render` for
/// src/render/dsm/mod.rs and for src/render.rs).
fn module_of(src: &Path, file: &Path) -> String {
    let rel = file.strip_prefix(src).unwrap();
    let first = rel
        .components()
        .next()
        .unwrap()
        .as_os_str()
        .to_string_lossy();
    first.trim_end_matches(".rs").to_string()
}

/// The file's lines without their `//` comments (doc comments included).
fn code_lines(text: &str) -> Vec<(usize, String)> {
    text.lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.split("//").next().unwrap_or("").to_string()))
        .collect()
}

#[test]
fn lower_layers_never_name_higher_ones_and_unsafe_stays_in_gpu() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    files.sort();
    let mut errors = Vec::new();
    for f in &files {
        let module = module_of(&src, f);
        // Test modules may reach any layer (the interface tests check the
        // bench's shaders too).
        if f.file_name()
            .is_some_and(|n| n.to_string_lossy().ends_with("_tests.rs"))
        {
            continue;
        }
        let text = std::fs::read_to_string(f).unwrap();
        let rel = f.strip_prefix(&src).unwrap().display().to_string();
        let banned = RULES
            .iter()
            .find(|(m, _)| *m == module)
            .map(|(_, b)| *b)
            .unwrap_or(&[]);
        for (n, line) in code_lines(&text) {
            for b in banned {
                if line.contains(&format!("crate::{b}::"))
                    || line.contains(&format!("crate::{b}}}"))
                    || line.contains(&format!("crate::{b};"))
                {
                    errors.push(format!(
                        "src/{rel}:{n}: `{module}` names `{b}`: {}",
                        line.trim()
                    ));
                }
            }
            // One path per type: a layer uses the types of those below
            // it but never re-exports them as its own.
            let t = line.trim_start();
            if t.starts_with("pub use crate::")
                && !t.starts_with(&format!("pub use crate::{module}::"))
            {
                errors.push(format!(
                    "src/{rel}:{n}: `{module}` re-exports another layer's items: {}",
                    line.trim()
                ));
            }
            if module != "gpu" && line.contains("unsafe") {
                errors.push(format!(
                    "src/{rel}:{n}: `unsafe` outside src/gpu/: {}",
                    line.trim()
                ));
            }
        }
    }
    assert!(errors.is_empty(), "layering:\n{}", errors.join("\n"));
}
