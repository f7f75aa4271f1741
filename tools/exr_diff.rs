//! Compares two folders of EXR images written by `tools/frame_regress.sh`:
//! for every file present in both, the RMSE and the largest absolute
//! difference over linear RGBA.
//!
//!   cargo run --release --example exr_diff -- target/regress-before target/regress-after

use std::path::Path;

fn read(p: &Path) -> Result<(usize, usize, Vec<[f32; 4]>), String> {
    let img = exr::prelude::read_first_rgba_layer_from_file(
        p,
        |res, _| {
            (
                res.width(),
                res.height(),
                vec![[0f32; 4]; res.width() * res.height()],
            )
        },
        |px: &mut (usize, usize, Vec<[f32; 4]>), pos, (r, g, b, a): (f32, f32, f32, f32)| {
            let w = px.0;
            px.2[pos.y() * w + pos.x()] = [r, g, b, a]
        },
    )
    .map_err(|e| format!("{}: {e}", p.display()))?;
    Ok(img.layer_data.channel_data.pixels)
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.len() != 3 {
        eprintln!("usage: exr_diff DIR_A DIR_B");
        std::process::exit(2);
    }
    let (a, b) = (Path::new(&args[1]), Path::new(&args[2]));
    let mut names: Vec<_> = std::fs::read_dir(a)
        .unwrap_or_else(|e| panic!("{}: {e}", a.display()))
        .filter_map(|e| e.ok())
        .map(|e| e.file_name())
        .filter(|n| n.to_string_lossy().ends_with(".exr"))
        .collect();
    names.sort();
    let mut worst = 0f64;
    for n in names {
        let (pa, pb) = (a.join(&n), b.join(&n));
        if !pb.exists() {
            continue;
        }
        match (read(&pa), read(&pb)) {
            (Ok(x), Ok(y)) if x.0 == y.0 && x.1 == y.1 => {
                let (mut se, mut max, mut k, mut at) = (0f64, 0f64, 0usize, 0usize);
                let mut over = 0usize;
                for (i, (p, q)) in x.2.iter().zip(&y.2).enumerate() {
                    let mut pixel_max = 0f64;
                    for c in 0..4 {
                        let d = (p[c] as f64 - q[c] as f64).abs();
                        se += d * d;
                        pixel_max = pixel_max.max(d);
                        k += 1;
                    }
                    if pixel_max > max {
                        max = pixel_max;
                        at = i;
                    }
                    over += (pixel_max > 1e-3) as usize;
                }
                let rmse = (se / k.max(1) as f64).sqrt();
                worst = worst.max(max);
                let w = x.0.max(1);
                println!(
                    "{:32} rmse {rmse:.2e}  max {max:.2e} at ({}, {})  {over} px > 1e-3",
                    n.to_string_lossy(),
                    at % w,
                    at / w
                );
            }
            (Ok(_), Ok(_)) => println!("{:32} sizes differ", n.to_string_lossy()),
            (Err(e), _) | (_, Err(e)) => println!("{e}"),
        }
    }
    println!("largest difference: {worst:.2e}");
}
