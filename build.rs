//! Compiles every shader under `glsl/` (except `glsl/include/`) to SPIR-V with
//! shaderc (glslang) and writes `shaders.rs` into OUT_DIR, which embeds each
//! module as `pub const NAME: &[u8]` (NAME = path with separators replaced).
//! A compile error fails the build and names the file and line.
//!
//! A shader whose first lines contain `// variants: NAME [NAME ...]` is also
//! compiled once per NAME with `#define NAME`, as `IDENT_NAME` (for bindings
//! that exist only in some frames: a pipeline never declares a resource the
//! scene does not use); `A+B` defines both, as `IDENT_A_B`.
//!
//! The modules compile on every core, one shaderc compiler per thread;
//! spirv-opt's performance passes take most of the time (about 5 s per ray
//! caster variant). `RTVG_SHADER_OPT=zero cargo build` skips them for quick
//! development builds (seconds instead of minutes); such a build sets
//! `shaders::OPTIMIZED = false` and `rtvg bench` says so in its header, as
//! its timings are not the product's.

use std::path::{Path, PathBuf};

fn collect(dir: &Path, out: &mut Vec<PathBuf>) {
    let mut entries: Vec<_> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", dir.display()))
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .collect();
    entries.sort();
    for p in entries {
        if p.is_dir() {
            if p.file_name().map(|n| n == "include").unwrap_or(false) {
                continue;
            }
            collect(&p, out);
        } else if matches!(
            p.extension().and_then(|e| e.to_str()),
            Some("comp" | "vert" | "frag")
        ) {
            out.push(p);
        }
    }
}

fn main() {
    let root = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").unwrap());
    let glsl = root.join("glsl");
    println!("cargo:rerun-if-changed=glsl");
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo:rerun-if-env-changed=RTVG_SHADER_OPT");

    let mut files = Vec::new();
    collect(&glsl, &mut files);
    // Every file (includes too) retriggers the build when it changes.
    let mut all = Vec::new();
    fn walk_all(dir: &Path, out: &mut Vec<PathBuf>) {
        for e in std::fs::read_dir(dir).unwrap().flatten() {
            let p = e.path();
            if p.is_dir() {
                walk_all(&p, out);
            } else {
                out.push(p);
            }
        }
    }
    walk_all(&glsl, &mut all);
    for p in &all {
        println!("cargo:rerun-if-changed={}", p.display());
    }

    // Every (module, define) pair is one job; the jobs compile on as many
    // threads as there are cores, one shaderc compiler per thread (the
    // optimizer dominates: the ray caster's variants took minutes in turn).
    struct Job {
        path: PathBuf,
        rel: PathBuf,
        kind: shaderc::ShaderKind,
        source: std::sync::Arc<String>,
        name: String,
        define: Option<String>,
    }
    let mut jobs = Vec::new();
    for path in &files {
        let rel = path.strip_prefix(&glsl).unwrap().to_path_buf();
        let kind = match path.extension().and_then(|e| e.to_str()).unwrap() {
            "comp" => shaderc::ShaderKind::Compute,
            "vert" => shaderc::ShaderKind::Vertex,
            "frag" => shaderc::ShaderKind::Fragment,
            _ => unreachable!(),
        };
        let source = std::sync::Arc::new(std::fs::read_to_string(path).expect("read shader"));
        let ident = rel
            .to_string_lossy()
            .replace(['/', '\\', '.', '-'], "_")
            .to_uppercase();
        let variants: Vec<String> = source
            .lines()
            .take(8)
            .filter_map(|l| l.trim().strip_prefix("// variants:"))
            .flat_map(|v| v.split_whitespace().map(str::to_string))
            .collect();
        let mut builds = vec![(ident.clone(), None)];
        for v in &variants {
            builds.push((format!("{ident}_{}", v.replace('+', "_")), Some(v.clone())));
        }
        for (name, define) in builds {
            jobs.push(Job {
                path: path.clone(),
                rel: rel.clone(),
                kind,
                source: source.clone(),
                name,
                define,
            });
        }
    }
    let threads = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1)
        .min(jobs.len().max(1));
    let next = std::sync::atomic::AtomicUsize::new(0);
    let mut results: Vec<Option<Result<Vec<u8>, String>>> = (0..jobs.len()).map(|_| None).collect();
    let mut seconds = vec![0.0f64; jobs.len()];
    std::thread::scope(|scope| {
        let handles: Vec<_> = (0..threads)
            .map(|_| {
                let (jobs, next, glsl) = (&jobs, &next, &glsl);
                scope.spawn(move || {
                    let compiler = shaderc::Compiler::new().expect("shaderc compiler");
                    let mut done = Vec::new();
                    loop {
                        let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                        let Some(j) = jobs.get(i) else { break };
                        let t0 = std::time::Instant::now();
                        let r = compile(
                            &compiler,
                            &j.source,
                            j.kind,
                            &j.path,
                            glsl,
                            j.define.as_deref(),
                        );
                        done.push((i, r, t0.elapsed().as_secs_f64()));
                    }
                    done
                })
            })
            .collect();
        for h in handles {
            for (i, r, t) in h.join().expect("shader compile thread") {
                results[i] = Some(r);
                seconds[i] = t;
            }
        }
    });
    // Each module's compile time, slowest first, in OUT_DIR/shader-times.txt
    // (and as build warnings with RTVG_SHADER_TIMES=1): where the build's
    // minutes go.
    {
        let mut order: Vec<usize> = (0..jobs.len()).collect();
        order.sort_by(|&a, &b| seconds[b].total_cmp(&seconds[a]));
        let total: f64 = seconds.iter().sum();
        let mut txt = format!("{total:.1} s in {} modules\n", jobs.len());
        for &i in &order {
            txt.push_str(&format!("{:8.2} s  {}\n", seconds[i], jobs[i].name));
        }
        let dir = PathBuf::from(std::env::var("OUT_DIR").unwrap());
        std::fs::write(dir.join("shader-times.txt"), &txt).unwrap();
        println!("cargo:rerun-if-env-changed=RTVG_SHADER_TIMES");
        if std::env::var_os("RTVG_SHADER_TIMES").is_some() {
            for l in txt.lines().take(25) {
                println!("cargo:warning={l}");
            }
        }
    }
    let mut out_rs = String::new();
    let mut all = String::new();
    let mut errors = Vec::new();
    for (j, r) in jobs.iter().zip(results) {
        let (name, define, rel) = (&j.name, &j.define, &j.rel);
        match r.expect("every job ran") {
            Ok(spv_bytes) => {
                let spv = PathBuf::from(std::env::var("OUT_DIR").unwrap())
                    .join(format!("{}.spv", name.to_lowercase()));
                std::fs::write(&spv, spv_bytes).unwrap();
                all.push_str(&format!(
                    "    (\"{}{}\", {name}),\n",
                    rel.display(),
                    define
                        .as_deref()
                        .map(|d| format!(" #define {d}"))
                        .unwrap_or_default()
                ));
                out_rs.push_str(&format!(
                    "/// SPIR-V of `glsl/{}`{}.\npub const {}: &[u8] = include_bytes!(\"{}\");\n",
                    rel.display(),
                    define
                        .as_deref()
                        .map(|d| format!(" with `#define {}`", d.replace('+', "`, `#define ")))
                        .unwrap_or_default(),
                    name,
                    spv.display()
                ));
            }
            Err(e) => errors.push(e),
        }
    }
    if !errors.is_empty() {
        for e in &errors {
            // glslang messages are "file:line: error: ...": print as-is so the
            // build log names the file and line.
            eprintln!("{e}");
            println!(
                "cargo:warning=shader compile error: {}",
                e.lines().next().unwrap_or("")
            );
        }
        panic!(
            "{} shader(s) failed to compile:\n{}",
            errors.len(),
            errors.join("\n")
        );
    }
    // Every module by its source path (and define): the interface tests
    // check each one against the Rust declarations.
    out_rs.push_str(&format!(
        "/// Every compiled module: (path under glsl/ [#define NAME], SPIR-V).\npub const ALL: &[(&str, &[u8])] = &[\n{all}];\n"
    ));
    out_rs.push_str(&format!(
        "/// Whether spirv-opt's performance passes ran (`RTVG_SHADER_OPT` unset).\npub const OPTIMIZED: bool = {};\n",
        !unoptimized()
    ));
    let out = PathBuf::from(std::env::var("OUT_DIR").unwrap()).join("shaders.rs");
    std::fs::write(out, out_rs).unwrap();
}

fn unoptimized() -> bool {
    match std::env::var("RTVG_SHADER_OPT") {
        Ok(v) if v == "zero" => true,
        Ok(v) if v.is_empty() || v == "performance" => false,
        Ok(v) => panic!("RTVG_SHADER_OPT={v}: expected zero or performance"),
        Err(_) => false,
    }
}

fn compile(
    compiler: &shaderc::Compiler,
    source: &str,
    kind: shaderc::ShaderKind,
    path: &Path,
    glsl: &Path,
    define: Option<&str>,
) -> Result<Vec<u8>, String> {
    let include_dir = glsl.join("include");
    let mut opts = shaderc::CompileOptions::new().unwrap();
    opts.set_target_env(
        shaderc::TargetEnv::Vulkan,
        shaderc::EnvVersion::Vulkan1_3 as u32,
    );
    if unoptimized() {
        opts.set_optimization_level(shaderc::OptimizationLevel::Zero);
    } else {
        opts.set_optimization_level(shaderc::OptimizationLevel::Performance);
    }
    opts.set_generate_debug_info();
    for d in define.iter().flat_map(|d| d.split('+')) {
        opts.add_macro_definition(d, Some("1"));
    }
    let inc_dir = include_dir.clone();
    let glsl_dir = glsl.to_path_buf();
    opts.set_include_callback(move |name, ty, from, _depth| {
        let candidates = match ty {
            shaderc::IncludeType::Relative => vec![
                Path::new(from)
                    .parent()
                    .map(|p| p.join(name))
                    .unwrap_or_default(),
                inc_dir.join(name),
            ],
            shaderc::IncludeType::Standard => vec![inc_dir.join(name), glsl_dir.join(name)],
        };
        for c in candidates {
            if let Ok(content) = std::fs::read_to_string(&c) {
                return Ok(shaderc::ResolvedInclude {
                    resolved_name: c.display().to_string(),
                    content,
                });
            }
        }
        Err(format!(
            "#include \"{name}\" not found (searched glsl/include/)"
        ))
    });
    compiler
        .compile_into_spirv(
            source,
            kind,
            &path.display().to_string(),
            "main",
            Some(&opts),
        )
        .map(|a| a.as_binary_u8().to_vec())
        .map_err(|e| match define {
            Some(d) => format!("{e} (with #define {d})"),
            None => format!("{e}"),
        })
}
