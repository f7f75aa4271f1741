//! `rtvg bench-cubic`: the tri-cubic B-spline's value, gradient and Hessian by three constructions (64 taps from a storage buffer, the 92-fetch linear construction filtered by hand, the same through the sampler), timed and compared with the CPU twin's f64 64-tap sum.

#[allow(unused_imports)]
use super::*;

#[derive(Args)]
pub struct BenchCubicArgs {
    /// A scene file (.toml) or a volume file alone (default: the built-in scene).
    pub scene: Option<PathBuf>,
    /// Points evaluated per run (uniform over the volume, fixed seed).
    #[arg(long, default_value_t = 262144)]
    pub points: usize,
    /// Timed runs of each construction (alternating).
    #[arg(long, default_value_t = 5)]
    pub frames: usize,
    #[command(flatten)]
    pub over: Overrides,
}

pub fn run(gpu_args: &GpuArgs, args: BenchCubicArgs) -> Result<()> {
    let BenchCubicArgs {
        scene,
        points,
        frames,
        over,
    } = args;
    if points == 0 || points > 1 << 24 {
        bail!("--points {points}: expected 1 ..= 16777216");
    }
    let scene = load_scene(scene.as_deref(), &over)?;
    let gpu = gpu_from(gpu_args)?;
    let v = &scene.volume;
    let pts = benchmarks::cubic::bench_points(v.dims, points);
    let (rows, _) = benchmarks::cubic::cubic_bench(&gpu, v, &pts, frames)?;
    if !crate::shaders::OPTIMIZED {
        outln!(
            "note: shaders built with RTVG_SHADER_OPT={}, not the product's lean build: timings are not the product's",
            crate::shaders::OPT_MODE
        );
    }
    outln!(
        "tri-cubic B-spline value + gradient + Hessian on {} ({}, {}x{}x{} {} voxels, image {:?}, {} points, medians of {frames} alternating runs; errors against the CPU twin's f64 64-tap sum):",
        gpu.device_name, v.name, v.dims[0], v.dims[1], v.dims[2], v.dtype(),
        benchmarks::cubic::image_format(v.dtype()).0, points
    );
    outln!(
        "  {:36} {:>9} {:>10} {:>11} {:>11} {:>11} {:>13} {:>13}",
        "construction",
        "ms",
        "M evals/s",
        "value err",
        "grad err",
        "Hessian err",
        "curv err p50",
        "curv err p99"
    );
    for r in &rows {
        outln!(
            "  {:36} {:9.2} {:10.2} {:11.2e} {:11.2e} {:11.2e} {:13.2e} {:13.2e}",
            r.name,
            r.ms,
            r.mevals_per_s(),
            r.value_err,
            r.gradient_err,
            r.hessian_err,
            r.curvature_p50,
            r.curvature_p99
        );
    }
    outln!("  (value err: max, relative to the value range; grad err: max relative; Hessian err: RMS relative, Frobenius; curv err: |dk| / (|k| + 1/64 per voxel))");
    finish(gpu)
}
