//! `rtvg reference`: Render a scene with the CPU reference renderer (f64, fine steps) to PNG or EXR.

#[allow(unused_imports)]
use super::*;

#[derive(Args)]
pub struct ReferenceArgs {
    /// A scene file (.toml) or a volume file alone (default: the built-in scene).
    pub scene: Option<PathBuf>,
    #[arg(short, long, default_value = "rtvg-reference.png")]
    pub output: PathBuf,
    /// Reference step in voxels.
    #[arg(long, default_value_t = 1.0 / 16.0)]
    pub ref_step: f64,
    /// Field: trilinear (the voxels) or analytic (generated volumes only).
    #[arg(long, default_value = "trilinear")]
    pub ref_field: String,
    #[command(flatten)]
    pub over: Overrides,
}

pub fn run(args: ReferenceArgs) -> Result<()> {
    let ReferenceArgs {
        scene,
        output,
        ref_step,
        ref_field,
        over,
    } = args;
    crate::output::check_image_path(&output)?;
    let inputs: Vec<&Path> = scene.iter().map(|p| p.as_path()).collect();
    crate::output::check_output(&output, &inputs)?;
    let scene = load_scene(scene.as_deref(), &over)?;
    check_scene_outputs(&scene, &[&output])?;
    let field = match ref_field.as_str() {
        "trilinear" => FieldSource::Trilinear,
        "analytic" => FieldSource::Analytic,
        f => bail!("--ref-field '{f}': use trilinear or analytic"),
    };
    if !(ref_step > 0.0) {
        bail!("--ref-step must be positive");
    }
    let opts = ReferenceOptions {
        step: ref_step,
        field,
        ..Default::default()
    };
    let rows = scene.settings.height as u64;
    let pb = Bar::new("CPU reference rows", rows);
    let t0 = Instant::now();
    let img = crate::reference::render(
        &scene.volume,
        &scene.tf,
        scene.value_map,
        &scene.camera,
        &scene.light,
        &scene.settings,
        scene.geometry.as_deref(),
        &opts,
        &|n| pb.set(n as u64, rows),
    )
    .map_err(anyhow::Error::msg)?;
    pb.finish();
    let s = &scene.settings;
    let hdr: Vec<[f32; 4]> = img
        .pixels
        .iter()
        .map(|p| [p[0] as f32, p[1] as f32, p[2] as f32, p[3] as f32])
        .collect();
    let bg = s.background;
    let ldr: Vec<u8> = hdr
        .iter()
        .flat_map(|p| {
            let t = 1.0 - p[3] as f64;
            let enc = |c: f64, b: f64| {
                (crate::model::tonemap::srgb_encode((c + t * b) * s.exposure) * 255.0).round() as u8
            };
            [
                enc(p[0] as f64, bg[0]),
                enc(p[1] as f64, bg[1]),
                enc(p[2] as f64, bg[2]),
                ((p[3] as f64 + t * bg[3]).clamp(0.0, 1.0) * 255.0).round() as u8,
            ]
        })
        .collect();
    let frame = crate::render::FrameOutput {
        width: s.width,
        height: s.height,
        hdr,
        ldr,
        ..Default::default()
    };
    crate::output::write_image(&output, &frame, bg)?;
    outln!(
        "reference of {} at {}x{}, step {} voxel: {:.1} s; wrote {}",
        scene.name,
        s.width,
        s.height,
        ref_step,
        t0.elapsed().as_secs_f64(),
        output.display()
    );
    Ok(())
}
