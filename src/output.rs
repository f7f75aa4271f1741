//! Output files. Images: PNG (8-bit sRGB, from the tone-map pass) and EXR
//! (linear float HDR: the compositing buffer over the background, before
//! exposure and tone mapping). Every output is checked before the work
//! starts (`check_output`: its directory exists, it is none of the inputs)
//! and written through a temporary file renamed over it (`write_atomic`),
//! so a failure never leaves a partial or truncated file behind.

use anyhow::{bail, Context, Result};
use std::path::{Path, PathBuf};

use crate::render::FrameOutput;

/// The output's directory exists and the output is not one of `inputs`
/// (by path or, for an existing file, by device and inode: a hard link or
/// another spelling of the same file).
pub fn check_output(path: &Path, inputs: &[&Path]) -> Result<()> {
    if path.as_os_str().is_empty() {
        bail!("the output path is empty");
    }
    if path.is_dir() {
        bail!("{}: the output is a directory", path.display());
    }
    if let Some(dir) = path.parent() {
        if !dir.as_os_str().is_empty() && !dir.is_dir() {
            bail!(
                "{}: output directory {} does not exist",
                path.display(),
                dir.display()
            );
        }
    }
    for input in inputs {
        if same_file(path, input) {
            bail!(
                "{}: the output is the input {} (it would be overwritten while being read)",
                path.display(),
                input.display()
            );
        }
    }
    Ok(())
}

fn same_file(a: &Path, b: &Path) -> bool {
    use std::os::unix::fs::MetadataExt;
    if let (Ok(ma), Ok(mb)) = (std::fs::metadata(a), std::fs::metadata(b)) {
        return ma.dev() == mb.dev() && ma.ino() == mb.ino();
    }
    // The output does not exist yet: compare the resolved paths.
    let resolve = |p: &Path| -> Option<PathBuf> {
        let dir = p
            .parent()
            .filter(|d| !d.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
        Some(dir.canonicalize().ok()?.join(p.file_name()?))
    };
    matches!((resolve(a), resolve(b)), (Some(x), Some(y)) if x == y)
}

/// Writes `path` through a temporary file beside it (same extension, so
/// format choice by extension still works), renamed over `path` only when
/// `write` succeeded; on failure the temporary file is removed and an
/// existing `path` is untouched.
pub fn write_atomic<T>(path: &Path, write: impl FnOnce(&Path) -> Result<T>) -> Result<T> {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tmp_name = match path.extension() {
        Some(ext) => format!(
            ".{name}.partial-{}.{}",
            std::process::id(),
            ext.to_string_lossy()
        ),
        None => format!(".{name}.partial-{}", std::process::id()),
    };
    let tmp = path.with_file_name(tmp_name);
    match write(&tmp) {
        Ok(v) => {
            std::fs::rename(&tmp, path).with_context(|| {
                let _ = std::fs::remove_file(&tmp);
                format!(
                    "{}: cannot move the finished file into place",
                    path.display()
                )
            })?;
            Ok(v)
        }
        Err(e) => {
            let _ = std::fs::remove_file(&tmp);
            Err(e)
        }
    }
}

/// Writes `frame` to `path`, choosing the format by extension.
pub fn write_image(path: &Path, frame: &FrameOutput, background: [f64; 4]) -> Result<()> {
    check_image_path(path)?;
    write_atomic(path, |tmp| {
        match path
            .extension()
            .and_then(|e| e.to_str())
            .map(|e| e.to_ascii_lowercase())
            .as_deref()
        {
            Some("png") => write_png(tmp, frame),
            Some("exr") => write_exr(tmp, frame, background),
            _ => unreachable!("extension checked"),
        }
    })
    .with_context(|| format!("{}: cannot write the image", path.display()))
}

/// An image output's extension is .png or .exr and its directory exists.
pub fn check_image_path(path: &Path) -> Result<()> {
    check_output(path, &[])?;
    match path
        .extension()
        .and_then(|e| e.to_str())
        .map(|e| e.to_ascii_lowercase())
        .as_deref()
    {
        Some("png" | "exr") => Ok(()),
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
