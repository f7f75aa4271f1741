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
//! Optimization (`RTVG_SHADER_OPT`, docs/build.md):
//! - `lean` (the default): glslang's SPIR-V, then spirv-opt's per-function
//!   clean-up passes (`LEAN_PASSES`: no inlining, no loop unrolling). The
//!   drivers inline, unroll and optimize again when they build a pipeline
//!   (lavapipe through NIR and LLVM), after the specialization constants
//!   are known; exhaustive inlining here only multiplied every
//!   specialized branch into each call site.
//! - `performance`: shaderc's `-O` (spirv-opt's performance passes with
//!   exhaustive inlining); modules several times larger and minutes of
//!   build.
//! - `zero`: glslang's output as it is.
//!
//! Modules are cached under `target/<profile>/shader-cache/` (or
//! `RTVG_SHADER_CACHE`) by a hash of the preprocessed source (the file, its
//! includes and defines), the stage, the mode and the pass list: an edit
//! recompiles only the modules whose preprocessed text changed. The jobs run
//! on every core, slowest first, one shaderc compiler per thread. Each
//! module's compile time goes to `OUT_DIR/shader-times.txt` (and to build
//! warnings with `RTVG_SHADER_TIMES=1`), with the cache's hits and misses.
//!
//! Reflection happens here: each module's bindings and block layouts are
//! read once (`src/gpu/spirv.rs`, included below) into `INTERFACES`, which
//! the runtime checks and the interface tests read. The embedded modules
//! then carry no names (`OpName`/`OpMemberName` stripped) and no debug
//! information (`OpSource`/`OpLine`), unless `RTVG_SHADER_DEBUG=1` keeps
//! both for a GPU debugger (RenderDoc, Nsight), the one tool that reads
//! them.

use std::path::{Path, PathBuf};

#[path = "src/gpu/spirv.rs"]
#[allow(dead_code)]
mod spirv;

#[path = "src/gpu/spec_ids.rs"]
#[allow(dead_code)]
mod spec_ids;

/// spirv-opt's passes for `lean`: each works within a function, so no
/// call site is duplicated (measured in docs/build.md).
const LEAN_PASSES: &[&str] = &[
    "--eliminate-dead-functions",
    "--private-to-local",
    "--eliminate-local-single-block",
    "--eliminate-local-single-store",
    "--scalar-replacement=100",
    "--convert-local-access-chains",
    "--ssa-rewrite",
    "--ccp",
    "--simplify-instructions",
    "--eliminate-dead-branches",
    "--merge-blocks",
    "--redundancy-elimination",
    "--eliminate-dead-code-aggressive",
    "--cfg-cleanup",
    "--eliminate-dead-functions",
];

/// Bumped when the build's compilation changes in a way the key does not
/// see (a new shaderc, a fixed pass).
const CACHE_VERSION: u32 = 1;

#[derive(Clone, Copy, PartialEq, Eq)]
enum Mode {
    Lean,
    Performance,
    Zero,
}

impl Mode {
    fn from_env() -> Mode {
        match std::env::var("RTVG_SHADER_OPT").as_deref() {
            Ok("") | Ok("lean") | Err(_) => Mode::Lean,
            Ok("performance") => Mode::Performance,
            Ok("zero") => Mode::Zero,
            Ok(v) => panic!("RTVG_SHADER_OPT={v}: expected lean, performance or zero"),
        }
    }
    fn name(self) -> &'static str {
        match self {
            Mode::Lean => "lean",
            Mode::Performance => "performance",
            Mode::Zero => "zero",
        }
    }
}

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

/// 128-bit FNV-1a: a cache key, not a security boundary (a collision
/// would reuse a wrong module; at 2^-64 odds per pair it is not a concern).
fn fnv128(parts: &[&[u8]]) -> String {
    let mut h: u128 = 0x6c62272e07bb014262b821756295c58d;
    for p in parts {
        for &b in p.iter().chain((p.len() as u64).to_le_bytes().iter()) {
            h ^= b as u128;
            h = h.wrapping_mul(0x0000000001000000000000000000013B);
        }
    }
    format!("{h:032x}")
}

struct Job {
    path: PathBuf,
    rel: PathBuf,
    kind: shaderc::ShaderKind,
    source: std::sync::Arc<String>,
    name: String,
    define: Option<String>,
}

/// How one job went: the module, or the compiler's message; whether the
/// cache had it; seconds.
struct Done {
    spv: Result<Vec<u8>, String>,
    hit: bool,
    seconds: f64,
}

fn main() {
    let root = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").unwrap());
    let glsl = root.join("glsl");
    let out_dir = PathBuf::from(std::env::var("OUT_DIR").unwrap());
    println!("cargo:rerun-if-changed=glsl");
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo:rerun-if-changed=src/gpu/spirv.rs");
    println!("cargo:rerun-if-changed=src/gpu/spec_ids.rs");
    for v in [
        "RTVG_SHADER_OPT",
        "RTVG_SHADER_CACHE",
        "RTVG_SHADER_DEBUG",
        "RTVG_SHADER_TIMES",
        "SPIRV_OPT",
    ] {
        println!("cargo:rerun-if-env-changed={v}");
    }
    let mode = Mode::from_env();
    let debug = std::env::var("RTVG_SHADER_DEBUG")
        .map(|v| v == "1")
        .unwrap_or(false);

    let mut files = Vec::new();
    collect(&glsl, &mut files);
    // Every file (includes too) retriggers the build when it changes.
    let mut all = Vec::new();
    walk_all(&glsl, &mut all);
    for p in &all {
        println!("cargo:rerun-if-changed={}", p.display());
    }

    // OUT_DIR is target/<profile>/build/rtvg-<hash>/out: the cache sits in
    // target/<profile>/shader-cache, shared by every build of the profile.
    let cache = std::env::var_os("RTVG_SHADER_CACHE")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            out_dir
                .ancestors()
                .nth(3)
                .map(|p| p.join("shader-cache"))
                .unwrap_or_else(|| out_dir.join("shader-cache"))
        });
    std::fs::create_dir_all(&cache)
        .unwrap_or_else(|e| panic!("cannot create the shader cache {}: {e}", cache.display()));
    let spirv_opt = std::env::var("SPIRV_OPT").unwrap_or_else(|_| "spirv-opt".into());
    let opt_version = if mode == Mode::Lean {
        match std::process::Command::new(&spirv_opt)
            .arg("--version")
            .output()
        {
            Ok(o) if o.status.success() => String::from_utf8_lossy(&o.stdout).into_owned(),
            _ => panic!(
                "{spirv_opt} not found: the lean shader build runs spirv-opt \
                 (Debian package spirv-tools; tools/setup.sh installs it), \
                 or set RTVG_SHADER_OPT=zero"
            ),
        }
    } else {
        String::new()
    };
    let options_key = format!(
        "v{CACHE_VERSION} mode={} debug={debug} passes={} spirv-opt={opt_version}",
        mode.name(),
        LEAN_PASSES.join(" ")
    );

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
    // Largest sources first (the ray casters), so that the last job to
    // finish is a small one.
    let mut order: Vec<usize> = (0..jobs.len()).collect();
    order.sort_by_key(|&i| std::cmp::Reverse(jobs[i].source.len()));

    let threads = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1)
        .min(jobs.len().max(1));
    let next = std::sync::atomic::AtomicUsize::new(0);
    let mut results: Vec<Option<Done>> = (0..jobs.len()).map(|_| None).collect();
    let t_all = std::time::Instant::now();
    std::thread::scope(|scope| {
        let handles: Vec<_> = (0..threads)
            .map(|_| {
                let (jobs, next, glsl, order) = (&jobs, &next, &glsl, &order);
                let (cache, options_key, spirv_opt) = (&cache, &options_key, &spirv_opt);
                scope.spawn(move || {
                    let compiler = shaderc::Compiler::new().expect("shaderc compiler");
                    let mut done = Vec::new();
                    loop {
                        let k = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                        let Some(&i) = order.get(k) else { break };
                        let j = &jobs[i];
                        let t0 = std::time::Instant::now();
                        let r = build_module(
                            &compiler,
                            j,
                            glsl,
                            mode,
                            debug,
                            cache,
                            options_key,
                            spirv_opt,
                        );
                        let (spv, hit) = match r {
                            Ok((s, hit)) => (Ok(s), hit),
                            Err(e) => (Err(e), false),
                        };
                        done.push((
                            i,
                            Done {
                                spv,
                                hit,
                                seconds: t0.elapsed().as_secs_f64(),
                            },
                        ));
                    }
                    done
                })
            })
            .collect();
        for h in handles {
            for (i, d) in h.join().expect("shader compile thread") {
                results[i] = Some(d);
            }
        }
    });
    let results: Vec<Done> = results
        .into_iter()
        .map(|r| r.expect("every job ran"))
        .collect();
    // Each module's compile time, slowest first: where the build's time goes.
    {
        let mut order: Vec<usize> = (0..jobs.len()).collect();
        order.sort_by(|&a, &b| results[b].seconds.total_cmp(&results[a].seconds));
        let total: f64 = results.iter().map(|r| r.seconds).sum();
        let hits = results.iter().filter(|r| r.hit).count();
        let bytes: usize = results
            .iter()
            .map(|r| r.spv.as_ref().map(|s| s.len()).unwrap_or(0))
            .sum();
        let mut txt = format!(
            "{total:.1} CPU-s in {} modules ({} compiled, {hits} from the cache), {:.1} s wall on {threads} threads, mode {}, {:.2} MB of SPIR-V\n",
            jobs.len(),
            jobs.len() - hits,
            t_all.elapsed().as_secs_f64(),
            mode.name(),
            bytes as f64 / 1e6
        );
        for &i in &order {
            txt.push_str(&format!(
                "{:8.2} s {:>9} B{}  {}\n",
                results[i].seconds,
                results[i].spv.as_ref().map(|s| s.len()).unwrap_or(0),
                if results[i].hit { " (cached)" } else { "" },
                jobs[i].name
            ));
        }
        std::fs::write(out_dir.join("shader-times.txt"), &txt).unwrap();
        if std::env::var_os("RTVG_SHADER_TIMES").is_some() {
            for l in txt.lines().take(25) {
                println!("cargo:warning={l}");
            }
        }
    }
    let mut out_rs = String::new();
    let mut all = String::new();
    let mut interfaces = String::new();
    let mut errors = Vec::new();
    let mut embedded_bytes = 0usize;
    for (j, r) in jobs.iter().zip(results) {
        let (name, define, rel) = (&j.name, &j.define, &j.rel);
        let module = r.spv.and_then(|spv| {
            let tag = |e: String| format!("glsl/{}: {e}", rel.display());
            let iface = spirv::interface(&spv).map_err(tag)?;
            let embedded = if debug {
                spv
            } else {
                spirv::strip_names(&spv).map_err(tag)?
            };
            Ok((iface, embedded))
        });
        match module {
            Ok((iface, spv_bytes)) => {
                embedded_bytes += spv_bytes.len();
                let spv = out_dir.join(format!("{}.spv", name.to_lowercase()));
                // Rewritten only when it changed (its time stamp stays).
                if std::fs::read(&spv).ok().as_deref() != Some(&spv_bytes[..]) {
                    std::fs::write(&spv, &spv_bytes).unwrap();
                }
                all.push_str(&format!(
                    "    (\"{}{}\", {name}),\n",
                    rel.display(),
                    define
                        .as_deref()
                        .map(|d| format!(" #define {d}"))
                        .unwrap_or_default()
                ));
                out_rs.push_str(&format!(
                    "/// SPIR-V of `glsl/{}`{}.\npub static {}: &[u8] = include_bytes!(\"{}\");\n",
                    rel.display(),
                    define
                        .as_deref()
                        .map(|d| format!(" with `#define {}`", d.replace('+', "`, `#define ")))
                        .unwrap_or_default(),
                    name,
                    spv.display()
                ));
                interfaces.push_str(&format!(
                    "    StaticInterface {{\n        spv: {name},\n        bindings: &{:?},\n        blocks: &[{}],\n        spec: &{:?},\n    }},\n",
                    iface.bindings,
                    iface
                        .blocks
                        .iter()
                        .map(|(b, m)| format!("({b:?}, &{m:?})"))
                        .collect::<Vec<_>>()
                        .join(", "),
                    iface.spec
                ));
            }
            Err(e) => errors.push(e),
        }
    }
    {
        use std::io::Write;
        if let Ok(mut f) = std::fs::OpenOptions::new()
            .append(true)
            .open(out_dir.join("shader-times.txt"))
        {
            let _ = writeln!(
                f,
                "embedded: {:.2} MB of SPIR-V, names {}",
                embedded_bytes as f64 / 1e6,
                if debug {
                    "kept (RTVG_SHADER_DEBUG)"
                } else {
                    "stripped (reflected at build time)"
                }
            );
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
        "/// Every compiled module: (path under glsl/ [#define NAME], SPIR-V).\npub static ALL: &[(&str, &[u8])] = &[\n{all}];\n"
    ));
    out_rs.push_str(&format!(
        "/// Each module's interface, reflected at build time.\npub static INTERFACES: &[StaticInterface] = &[\n{interfaces}];\n"
    ));
    out_rs.push_str(&format!(
        "/// Bytes of SPIR-V embedded (names {}).\npub const EMBEDDED_BYTES: usize = {embedded_bytes};\n",
        if debug { "kept" } else { "stripped" }
    ));
    out_rs.push_str(&format!(
        "/// Whether the modules keep their names and debug information (`RTVG_SHADER_DEBUG=1`).\npub const DEBUG_INFO: bool = {debug};\n"
    ));
    out_rs.push_str(&format!(
        "/// How the modules were optimized (`RTVG_SHADER_OPT`: lean, performance or zero).\npub const OPT_MODE: &str = \"{}\";\n",
        mode.name()
    ));
    out_rs.push_str(&format!(
        "/// Whether the modules had the product's optimization (`RTVG_SHADER_OPT` unset or `lean`).\npub const OPTIMIZED: bool = {};\n",
        mode == Mode::Lean
    ));
    let out = out_dir.join("shaders.rs");
    if std::fs::read_to_string(&out).ok().as_deref() != Some(out_rs.as_str()) {
        std::fs::write(out, out_rs).unwrap();
    }
}

fn options<'a>(
    glsl: &Path,
    define: Option<&str>,
    mode: Mode,
    debug: bool,
) -> shaderc::CompileOptions<'a> {
    let include_dir = glsl.join("include");
    let mut opts = shaderc::CompileOptions::new().unwrap();
    opts.set_target_env(
        shaderc::TargetEnv::Vulkan,
        shaderc::EnvVersion::Vulkan1_3 as u32,
    );
    opts.set_optimization_level(match mode {
        Mode::Performance => shaderc::OptimizationLevel::Performance,
        Mode::Lean | Mode::Zero => shaderc::OptimizationLevel::Zero,
    });
    // -O strips the names the interface checks read: keep them with the
    // debug information.
    if debug || mode == Mode::Performance {
        opts.set_generate_debug_info();
    }
    for d in define.iter().flat_map(|d| d.split('+')) {
        opts.add_macro_definition(d, Some("1"));
    }
    // The specialization constants' ids, one table for Rust and GLSL.
    for (name, id) in spec_ids::ALL {
        opts.add_macro_definition(&format!("SPEC_{name}"), Some(&id.to_string()));
    }
    for (name, v) in spec_ids::VALUES {
        opts.add_macro_definition(name, Some(&format!("{v}u")));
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
    opts
}

/// One module: from the cache when its key is there, else compiled (and
/// optimized) and stored. Returns the module and whether it was a hit.
#[allow(clippy::too_many_arguments)]
fn build_module(
    compiler: &shaderc::Compiler,
    j: &Job,
    glsl: &Path,
    mode: Mode,
    debug: bool,
    cache: &Path,
    options_key: &str,
    spirv_opt: &str,
) -> Result<(Vec<u8>, bool), String> {
    let tag = |e: String| match &j.define {
        Some(d) => format!("{e} (with #define {d})"),
        None => e,
    };
    let file = j.path.display().to_string();
    let opts = options(glsl, j.define.as_deref(), mode, debug);
    // The preprocessed text holds the includes and the defines' effect.
    let pre = compiler
        .preprocess(&j.source, &file, "main", Some(&opts))
        .map_err(|e| tag(format!("{e}")))?;
    let key = fnv128(&[
        pre.as_text().as_bytes(),
        format!("{:?}", j.kind).as_bytes(),
        j.define.as_deref().unwrap_or("").as_bytes(),
        options_key.as_bytes(),
    ]);
    let cached = cache.join(format!("{}-{key}.spv", j.name.to_lowercase()));
    if let Ok(spv) = std::fs::read(&cached) {
        if spv.len() >= 20 && spv.len() % 4 == 0 && spv[..4] == 0x0723_0203u32.to_le_bytes() {
            return Ok((spv, true));
        }
    }
    let mut spv = compiler
        .compile_into_spirv(&j.source, j.kind, &file, "main", Some(&opts))
        .map(|a| a.as_binary_u8().to_vec())
        .map_err(|e| tag(format!("{e}")))?;
    if mode == Mode::Lean {
        spv = lean(&spv, spirv_opt, &cached).map_err(|e| tag(format!("{file}: {e}")))?;
    }
    // Written under a temporary name, then renamed: a build stopped midway
    // leaves no half module under the key.
    let tmp = cached.with_extension(format!("tmp{}", std::process::id()));
    std::fs::write(&tmp, &spv).map_err(|e| format!("writing {}: {e}", tmp.display()))?;
    std::fs::rename(&tmp, &cached).map_err(|e| format!("writing {}: {e}", cached.display()))?;
    Ok((spv, false))
}

/// spirv-opt's `LEAN_PASSES` over a module (through files beside the cache
/// entry).
fn lean(spv: &[u8], spirv_opt: &str, cached: &Path) -> Result<Vec<u8>, String> {
    let input = cached.with_extension(format!("in{}", std::process::id()));
    let output = cached.with_extension(format!("out{}", std::process::id()));
    std::fs::write(&input, spv).map_err(|e| format!("writing {}: {e}", input.display()))?;
    let run = std::process::Command::new(spirv_opt)
        .args(LEAN_PASSES)
        .arg("--target-env=vulkan1.3")
        .arg(&input)
        .arg("-o")
        .arg(&output)
        .output();
    let _ = std::fs::remove_file(&input);
    let run = run.map_err(|e| format!("running {spirv_opt}: {e}"))?;
    if !run.status.success() {
        let _ = std::fs::remove_file(&output);
        return Err(format!(
            "{spirv_opt} failed: {}",
            String::from_utf8_lossy(&run.stderr)
        ));
    }
    let out = std::fs::read(&output).map_err(|e| format!("reading {}: {e}", output.display()));
    let _ = std::fs::remove_file(&output);
    out
}
