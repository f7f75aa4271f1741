//! Isosurface hit error against the analytic surface, against the step,
//! the bisection steps and the reconstruction:
//! `cargo run --release --example hit_error [-- --size N]`.
//!
//! Sphere (radius 19.2 voxels, 64^3) and torus (minor radius 12, major
//! 26.4 voxels, 96^3) distance fields sampled at the voxel centres, the
//! zero level set hit by the deferred intersection pass (the ray caster
//! the one-pass isosurface runs) on lavapipe with validation on; every
//! hit's distance from the exact surface, in voxels: max and 99th
//! percentile, and the pixels hit.

use glam::DVec3;
use rtvg::gpu::{Gpu, GpuOptions};
use rtvg::model::{BlendMode, IsoReconstruction, IsoShading};
use rtvg::model::{Camera, Frame, Light, RenderSettings, ValueMap};
use rtvg::render::Renderer;
use rtvg::tf::{ControlPoint, TransferFunction};
use rtvg::volume::{Generated, GeneratedKind};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let size: u32 = match args.iter().position(|a| a == "--size") {
        Some(i) => args
            .get(i + 1)
            .and_then(|s| s.parse().ok())
            .unwrap_or_else(|| {
                eprintln!("--size needs a number of pixels");
                std::process::exit(2)
            }),
        None => 128,
    };
    let gpu = match Gpu::new(&GpuOptions {
        validate: true,
        ..Default::default()
    }) {
        Ok(g) => g,
        Err(e) => {
            eprintln!("hit_error: no Vulkan device: {e}");
            std::process::exit(1)
        }
    };
    let tf = TransferFunction::new(vec![
        ControlPoint {
            value: -1.0,
            color: [0.9, 0.8, 0.6],
            opacity: 1.0,
        },
        ControlPoint {
            value: 1.0,
            color: [0.9, 0.8, 0.6],
            opacity: 1.0,
        },
    ])
    .expect("TF");
    let shapes = [
        (
            "sphere r 19.2 (64^3)",
            GeneratedKind::Sphere { radius: 0.6 },
            64usize,
        ),
        (
            "torus r 12, R 26.4 (96^3)",
            GeneratedKind::Torus {
                major: 0.55,
                minor: 0.25,
            },
            96,
        ),
    ];
    println!(
        "{:<26} {:>11} {:>5} {:>9} {:>10} {:>10} {:>6}",
        "shape", "surface", "step", "bisect", "max vox", "p99 vox", "hits"
    );
    for (name, kind, n) in shapes {
        let v = Generated {
            kind,
            dims: [n, n, n],
            spacing: [1.0, 1.0, 1.0],
        }
        .build()
        .expect("volume");
        let half = 0.5 * n as f64;
        // Distance to the exact surface in voxels (world = voxels here).
        let exact = |p: DVec3| kind.eval(p / half).abs() * half;
        let mut r = Renderer::new(&gpu, &v).expect("renderer");
        let d = 0.5 * v.extent().length();
        let cam = Camera::orbit(
            DVec3::ZERO,
            30.0,
            35.0,
            1.1 * d / 15f64.to_radians().sin(),
            30.0,
        );
        for rec in [IsoReconstruction::Trilinear, IsoReconstruction::CatmullRom] {
            for step in [0.5, 1.0, 2.0, 4.0] {
                for bisect in [0u32, 2, 5, 10] {
                    let s = RenderSettings {
                        width: size,
                        height: size,
                        step,
                        blend: BlendMode::Iso,
                        iso_value: 0.0,
                        iso_refine: bisect,
                        iso_shading: IsoShading::Deferred,
                        iso_reconstruction: rec,
                        shading: false,
                        jitter: false,
                        ..Default::default()
                    };
                    let out = r
                        .render(&Frame {
                            volume: &v,
                            tf: &tf,
                            value_map: ValueMap::default(),
                            camera: &cam,
                            light: &Light::default(),
                            settings: &s,
                            split_passes: false,
                            geometry: None,
                            readback_hdr: false,
                            readback_aov: true,
                        })
                        .expect("frame");
                    let aov = out.aov.expect("aov");
                    let mut e: Vec<f64> = aov
                        .hit
                        .iter()
                        .filter(|h| h[3] != 0.0)
                        .map(|h| exact(DVec3::new(h[0] as f64, h[1] as f64, h[2] as f64)))
                        .collect();
                    e.sort_by(|a, b| a.total_cmp(b));
                    let (max, p99) = match e.len() {
                        0 => (f64::NAN, f64::NAN),
                        m => (e[m - 1], e[((m - 1) as f64 * 0.99).round() as usize]),
                    };
                    println!(
                        "{:<26} {:>11} {:>5} {:>9} {:>10.2e} {:>10.2e} {:>6}",
                        name,
                        match rec {
                            IsoReconstruction::Trilinear => "trilinear",
                            IsoReconstruction::CatmullRom => "catmull-rom",
                        },
                        step,
                        bisect,
                        max,
                        p99,
                        e.len()
                    );
                }
            }
        }
        drop(r);
    }
    let rep = gpu.validation_report();
    if !rep.is_clean() || !gpu.live_allocations().is_empty() {
        eprintln!(
            "hit_error: validation messages or leaks: {:#?}",
            rep.messages
        );
        std::process::exit(1)
    }
}
