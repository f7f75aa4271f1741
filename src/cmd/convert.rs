//! `rtvg convert`: Convert a volume: OUT.rtvgb bricks it into a cache in one streaming pass (memory stays bounded; renders out of core, loads instantly); OUT.nrrd writes gzip NRRD.

#[allow(unused_imports)]
use super::*;

#[derive(Args)]
pub struct ConvertArgs {
    pub input: PathBuf,
    pub output: PathBuf,
    /// Brick payload edge of the cache (power of two).
    #[arg(long, default_value_t = 32)]
    pub brick_size: usize,
}

pub fn run(args: ConvertArgs) -> Result<()> {
    let ConvertArgs {
        input,
        output,
        brick_size,
    } = args;
    rtvg::output::check_output(&output, &[&input])?;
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
        let h = rtvg::output::write_atomic(&output, |tmp| {
            Ok(rtvg::volume::cache::convert(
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
        println!(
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
    rtvg::output::write_atomic(&output, |tmp| Ok(v.write_nrrd(tmp, true)?))?;
    pb.finish_and_clear();
    println!("wrote {} ({:?} {})", output.display(), v.dims, v.dtype());
    Ok(())
}
