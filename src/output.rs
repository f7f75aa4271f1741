//! Image output: PNG (8-bit sRGB, from the tone-map pass) and EXR (linear
//! float HDR: the compositing buffer over the background, before exposure
//! and tone mapping).

use anyhow::{bail, Context, Result};
use std::path::Path;

use crate::render::FrameOutput;

/// Writes `frame` to `path`, choosing the format by extension.
pub fn write_image(path: &Path, frame: &FrameOutput, background: [f64; 4]) -> Result<()> {
    if let Some(dir) = path.parent() {
        if !dir.as_os_str().is_empty() && !dir.exists() {
            bail!(
                "{}: output directory {} does not exist",
                path.display(),
                dir.display()
            );
        }
    }
    match path
        .extension()
        .and_then(|e| e.to_str())
        .map(|e| e.to_ascii_lowercase())
        .as_deref()
    {
        Some("png") => write_png(path, frame),
        Some("exr") => write_exr(path, frame, background),
        _ => bail!(
            "{}: unknown output format (use .png or .exr)",
            path.display()
        ),
    }
}

pub fn write_png(path: &Path, frame: &FrameOutput) -> Result<()> {
    let img = image::RgbaImage::from_raw(frame.width, frame.height, frame.ldr.clone())
        .context("output buffer size does not match the image size")?;
    img.save_with_format(path, image::ImageFormat::Png)
        .with_context(|| format!("{}: cannot write PNG", path.display()))
}

pub fn write_exr(path: &Path, frame: &FrameOutput, background: [f64; 4]) -> Result<()> {
    let px = frame.over_background(background);
    let w = frame.width as usize;
    use exr::prelude::*;
    let channels = SpecificChannels::rgba(|Vec2(x, y): Vec2<usize>| {
        let p = px[y * w + x];
        (p[0], p[1], p[2], p[3])
    });
    // Sequential: parallel compression writes the chunks in completion
    // order, so the same image gave different files.
    Image::from_channels((w, frame.height as usize), channels)
        .write()
        .non_parallel()
        .to_file(path)
        .with_context(|| format!("{}: cannot write EXR", path.display()))
}
