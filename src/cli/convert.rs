//! `rtvg convert`: Convert a volume: OUT.rtvgb bricks it into a cache in one streaming pass (memory stays bounded; renders out of core, loads instantly); OUT.nrrd writes gzip NRRD; a closed mesh with --sdf becomes its exact signed distance field.

#[allow(unused_imports)]
use super::*;
use glam::DVec3;

#[derive(Args)]
pub struct ConvertArgs {
    pub input: PathBuf,
    pub output: PathBuf,
    /// Brick payload edge of the cache (power of two).
    #[arg(long, default_value_t = 32)]
    pub brick_size: usize,
    /// INPUT is a closed triangle mesh (.obj, .ply, .gltf, .glb): write its
    /// exact signed distance field (world units of the mesh, negative
    /// inside) as an f32 NRRD.
    #[arg(long)]
    pub sdf: bool,
    /// --sdf: voxels along the mesh's longest side (cubic voxels; the grid
    /// adds a margin of `--margin` voxels on every side).
    #[arg(long, default_value_t = 64)]
    pub dims: usize,
    /// --sdf: margin around the mesh's bounds, in voxels.
    #[arg(long, default_value_t = 3)]
    pub margin: usize,
}

fn is_mesh(p: &Path) -> bool {
    matches!(
        p.extension()
            .and_then(|e| e.to_str())
            .map(|e| e.to_ascii_lowercase())
            .as_deref(),
        Some("obj" | "ply" | "gltf" | "glb")
    )
}

/// `--sdf`: the mesh's signed distance at every voxel centre, on all cores.
fn convert_sdf(input: &Path, output: &Path, n: usize, margin: usize) -> Result<()> {
    if !(4..=1024).contains(&n) {
        bail!("--dims {n}: expected 4 ..= 1024 voxels along the mesh's longest side");
    }
    if 2 * margin >= n {
        bail!("--margin {margin}: must leave voxels for the mesh (--dims {n})");
    }
    let ext = output
        .extension()
        .and_then(|e| e.to_str())
        .map(|e| e.to_ascii_lowercase());
    if ext.as_deref() != Some("nrrd") {
        bail!("{}: --sdf writes an NRRD (.nrrd)", output.display());
    }
    let mesh = crate::geometry::load_mesh(input).map_err(|e| anyhow::anyhow!(e))?;
    let m = crate::geometry::sdf::SdfMesh::new(&mesh).map_err(|e| anyhow::anyhow!(e))?;
    for note in &m.notes {
        errln!("rtvg: note: {note}");
    }
    let (lo, hi) = m.bounds();
    let ext = hi - lo;
    let longest = ext.max_element();
    if !(longest > 0.0) || !longest.is_finite() {
        bail!("{}: the mesh has no extent", input.display());
    }
    let h = longest / (n - 2 * margin) as f64;
    let dims = [0, 1, 2].map(|a| ((ext[a] / h).ceil() as usize + 2 * margin).max(1));
    let centre = 0.5 * (lo + hi);
    let half = DVec3::new(dims[0] as f64, dims[1] as f64, dims[2] as f64) * (0.5 * h);
    let total = dims[0] * dims[1] * dims[2];
    let bar = Bar::new("signed distance (slices)", dims[2] as u64);
    let t0 = Instant::now();
    let done = std::sync::atomic::AtomicUsize::new(0);
    let threads = std::thread::available_parallelism()
        .map(|t| t.get())
        .unwrap_or(1);
    let slice = dims[0] * dims[1];
    let mut data = vec![0f32; total];
    let chunks: Vec<(usize, &mut [f32])> = data.chunks_mut(slice).enumerate().collect();
    let chunks = std::sync::Mutex::new(chunks);
    std::thread::scope(|sc| {
        for _ in 0..threads {
            sc.spawn(|| loop {
                let Some((k, out)) = chunks.lock().unwrap().pop() else {
                    break;
                };
                for j in 0..dims[1] {
                    for i in 0..dims[0] {
                        let p = centre - half
                            + DVec3::new(i as f64 + 0.5, j as f64 + 0.5, k as f64 + 0.5) * h;
                        out[i + dims[0] * j] = m.signed_distance(p) as f32;
                    }
                }
                let d = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
                bar.set(d as u64, dims[2] as u64);
            });
        }
    });
    bar.finish();
    let mut v = Volume::new(output, dims, [h; 3], crate::volume::VoxelData::F32(data))?;
    v.name = output.display().to_string();
    crate::output::write_atomic(output, |tmp| Ok(v.write_nrrd(tmp, true)?))?;
    outln!(
        "wrote {} ({:?} f32, voxel {h:.6}, signed distance to {} triangles of {} in {:.1} s; range {:.4} .. {:.4}; the volume is centred on the mesh's bounds centre {:?})",
        output.display(),
        dims,
        m.triangles.len(),
        input.display(),
        t0.elapsed().as_secs_f64(),
        v.range.0,
        v.range.1,
        centre.to_array()
    );
    Ok(())
}

pub fn run(args: ConvertArgs) -> Result<()> {
    let ConvertArgs {
        input,
        output,
        brick_size,
        sdf,
        dims,
        margin,
    } = args;
    crate::output::check_output(&output, &[&input])?;
    // The output's format by its extension: what convert writes, or an
    // error (never a gzip NRRD under another format's name).
    let ext = output
        .extension()
        .and_then(|e| e.to_str())
        .map(|e| e.to_ascii_lowercase());
    if !matches!(ext.as_deref(), Some("nrrd" | "rtvgb")) {
        bail!(
            "{}: convert writes gzip NRRD (.nrrd) or a brick cache (.rtvgb){}",
            output.display(),
            if sdf { "; --sdf writes .nrrd" } else { "" }
        );
    }
    if sdf && ext.as_deref() != Some("nrrd") {
        bail!(
            "{}: --sdf writes the distance field as NRRD (.nrrd)",
            output.display()
        );
    }
    let input_is_cache = input
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("rtvgb"));
    if input_is_cache && ext.as_deref() == Some("rtvgb") {
        bail!(
            "{}: already a brick cache; convert the volume it was made from (a cache is read as it is)",
            input.display()
        );
    }
    if sdf {
        return convert_sdf(&input, &output, dims, margin);
    }
    if is_mesh(&input) {
        bail!(
            "{}: a mesh; `rtvg convert MESH OUT.nrrd --sdf [--dims N]` writes its signed distance field",
            input.display()
        );
    }
    let is_cache = output
        .extension()
        .map(|e| e.eq_ignore_ascii_case("rtvgb"))
        .unwrap_or(false);
    if is_cache {
        if !(4..=256).contains(&brick_size) || !brick_size.is_power_of_two() {
            bail!("--brick-size {brick_size} must be a power of two in 4..=256");
        }
        let bar = Bar::new("bricking slices", 1);
        let t0 = Instant::now();
        let h = crate::output::write_atomic(&output, |tmp| {
            Ok(crate::volume::cache::convert(
                &input,
                tmp,
                None,
                brick_size,
                &|d, n| {
                    bar.set(d as u64, n as u64);
                },
            )?)
        })?;
        bar.finish();
        let size = std::fs::metadata(&output).map(|m| m.len()).unwrap_or(0);
        outln!(
            "wrote {} ({:?} {}, {} levels, bricks of {}^3, {:.1} MiB) in {:.1} s",
            output.display(),
            h.dims,
            h.dtype,
            h.level_offsets.len(),
            h.brick,
            size as f64 / (1 << 20) as f64,
            t0.elapsed().as_secs_f64()
        );
        return Ok(());
    }
    let pb = spinner(&format!("reading {}", input.display()));
    let v = Volume::open(&input, None)?;
    if v.cache.is_some() {
        bail!(
            "{}: a brick cache holds bricks, not a volume to write as NRRD; convert the volume it was made from",
            input.display()
        );
    }
    pb.set_message(format!("writing {}", output.display()));
    // NRRD has no rescale: the values are written as data values, and an
    // orientation applied at load is written as the RAS+ it made.
    let (slope, inter) = v.value_map.unwrap_or((1.0, 0.0));
    let w = v.with_rescale_applied()?;
    crate::output::write_atomic(&output, |tmp| Ok(w.write_nrrd_anatomical(tmp, true)?))?;
    pb.finish_and_clear();
    outln!("wrote {} ({:?} {})", output.display(), w.dims, w.dtype());
    if (slope, inter) != (1.0, 0.0) {
        outln!(
            "  the file's rescale (slope {slope}, intercept {inter}) is applied: the NRRD holds data values ({})",
            w.dtype()
        );
    }
    if let Some(o) = w.orientation.as_ref().filter(|o| o.applied) {
        outln!(
            "  oriented from the file's {} into RAS+: written as space right-anterior-superior",
            o.source
        );
    }
    Ok(())
}
