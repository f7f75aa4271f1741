//! `rtvg bench-storage`: Measure volume storage on this device: storage buffer + trilinear by hand (rtvg's choice) vs sampled 3D image + sampler trilinear (u8 volumes).

#[allow(unused_imports)]
use super::*;

#[derive(Args)]
pub struct BenchStorageArgs {
    /// A scene file (.toml) or a volume file alone (default: the built-in scene).
    pub scene: Option<PathBuf>,
    /// Timed runs of each variant (alternating).
    #[arg(long, default_value_t = 5)]
    pub frames: usize,
    #[command(flatten)]
    pub over: Overrides,
}

pub fn run(gpu_args: &GpuArgs, args: BenchStorageArgs) -> Result<()> {
    let BenchStorageArgs {
        scene,
        frames,
        over,
    } = args;
    let scene = load_scene(scene.as_deref(), &over)?;
    let gpu = gpu_from(&gpu_args)?;
    let (rows, diff) = benchmarks::storage_bench(&gpu, &scene, frames)?;
    outln!(
            "volume storage on {} ({}x{}, step {} voxel, unshaded, no skipping, medians of {frames} alternating runs):",
            gpu.device_name, scene.settings.width, scene.settings.height, scene.settings.step
        );
    for r in &rows {
        outln!(
            "  {:40} {:8.1} ms per frame, {:.2} M samples, {:.1} M samples/s",
            r.name,
            r.ms,
            r.samples as f64 / 1e6,
            r.msamples_per_s()
        );
    }
    outln!("  largest difference between the two images: {diff:.5} (linear RGBA)");
    finish(gpu)
}
