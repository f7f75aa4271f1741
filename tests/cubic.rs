//! The tri-cubic B-spline on the device (`glsl/include/cubic.glsl`, via
//! `rtvg bench-cubic`'s kernel) against the CPU twin's f64 64-tap sum, for
//! each construction, on an f32 and a u8 volume, at random points and at
//! the hard ones: the volume's corners and faces (taps clamp to the edge
//! voxels), integer coordinates (fraction 0) and fractions just below 1.
//!
//! Tolerances (f32 arithmetic on the device, f64 on the CPU; M = the
//! largest |voxel|, D = the largest difference of two adjacent voxels):
//! - 64 taps and the hand-filtered construction: each result is a sum of
//!   at most 64 (92 x 8) products whose weights' magnitudes sum to 1
//!   (value), <= 1.5 (first derivative: |w0'| + .. + |w3'| = 2|w0' + w1'| =
//!   2|t^2 - t - 1/2| <= 1.5 per axis, times value weights), <= 4 (pure
//!   second derivative: |1-t| + |3t-2| + |1-3t| + |t| <= 4) and <= 2.25
//!   (mixed: 1.5^2), each product and addition rounding by 2^-24 relative:
//!   |error| <= S * c * 2^-24 * M with S that sum and c = 100 (operations
//!   on the longest path, generously).
//! - through the sampler: the device's filter weights have
//!   subTexelPrecisionBits b of fraction, so each trilinear fetch is off by
//!   at most 3 * 2^-(b+1) * D (one weight error per axis, each times an
//!   adjacent difference); the construction's fetch weights sum in
//!   magnitude to 1 (value), 1.5 (gradient), 4 (pure second: 1, -2, 1
//!   times value pairs), 2.25 (mixed) per result, plus
//!   the f32 bound above. A device may also return the filtered value at
//!   the format's own precision (lavapipe does for unorm8: value errors of
//!   0.99 stored units were measured, ten times the weight bound): one unit
//!   of an integer format (one stored unit) per fetch, times the same sums.

use crate::common;

use glam::DVec3;
use rtvg::bench::cubic::{bench_points, cpu_twin, cubic_bench, CubicOut};
use rtvg::volume::{Generated, GeneratedKind, Volume, VoxelData};

fn torus(dims: usize) -> Volume {
    Generated {
        kind: GeneratedKind::Torus {
            major: 0.5,
            minor: 0.25,
        },
        dims: [dims, dims + 3, dims - 5],
        spacing: [1.0, 1.0, 1.0],
    }
    .build()
    .unwrap()
}

fn to_u8(v: &Volume) -> Volume {
    let (lo, hi) = v.range;
    let data: Vec<u8> = (0..v.voxel_count())
        .map(|i| ((v.data.get(i) - lo) / (hi - lo) * 255.0).round() as u8)
        .collect();
    Volume::new(
        std::path::Path::new("torus-u8"),
        v.dims,
        v.spacing,
        VoxelData::U8(data),
    )
    .unwrap()
}

fn hard_points(dims: [usize; 3]) -> Vec<DVec3> {
    let m = DVec3::new(
        dims[0] as f64 - 1.0,
        dims[1] as f64 - 1.0,
        dims[2] as f64 - 1.0,
    );
    let just_below = 1.0 - 1.0 / 4096.0;
    let mut p = vec![
        DVec3::ZERO,
        m,
        DVec3::new(0.0, m.y, 0.0),
        DVec3::new(m.x, 0.0, m.z),
        DVec3::new(0.25, 0.5 * m.y, 0.5 * m.z),
        DVec3::new(m.x - 0.25, 0.5 * m.y, 0.5 * m.z),
        DVec3::new(7.0, 9.0, 11.0),
        DVec3::new(7.0 + just_below, 9.0 + just_below, 11.0 + just_below),
        DVec3::new(7.5, 9.0, 11.0 + just_below),
    ];
    p.extend(bench_points(dims, 4000));
    p
}

fn largest_difference(v: &Volume) -> f64 {
    let mut d = 0.0f64;
    let [nx, ny, nz] = v.dims;
    for k in 0..nz {
        for j in 0..ny {
            for i in 0..nx {
                let a = v.voxel(i, j, k);
                if i + 1 < nx {
                    d = d.max((v.voxel(i + 1, j, k) - a).abs());
                }
                if j + 1 < ny {
                    d = d.max((v.voxel(i, j + 1, k) - a).abs());
                }
                if k + 1 < nz {
                    d = d.max((v.voxel(i, j, k + 1) - a).abs());
                }
            }
        }
    }
    d
}

/// Largest error of each quantity: (value, gradient component, pure
/// Hessian entry, mixed Hessian entry).
fn worst(cpu: &CubicOut, gpu: &CubicOut) -> [f64; 4] {
    let mut w = [0.0f64; 4];
    for (c, g) in cpu.iter().zip(gpu) {
        w[0] = w[0].max((c.0 - g.0).abs());
        w[1] = w[1].max((c.1 - g.1).abs().max_element());
        let d = c.2 - g.2;
        w[2] = w[2].max(d.x_axis.x.abs().max(d.y_axis.y.abs()).max(d.z_axis.z.abs()));
        w[3] = w[3].max(d.y_axis.x.abs().max(d.z_axis.x.abs()).max(d.z_axis.y.abs()));
    }
    w
}

#[test]
fn every_construction_matches_the_cpu_64_tap_sum() {
    let gpu = common::gpu();
    let bits = gpu.limits().sub_texel_precision_bits;
    let f = torus(40);
    for v in [f.clone(), to_u8(&f)] {
        let pts = hard_points(v.dims);
        let (_, outs) = cubic_bench(&gpu, &v, &pts, 1).unwrap();
        let cpu = cpu_twin(&v, &pts);
        let m = v.range.0.abs().max(v.range.1.abs());
        let d = largest_difference(&v);
        let f32_bound = |s: f64| s * 100.0 * 2f64.powi(-24) * m;
        let unit = if v.dtype() == rtvg::volume::DType::F32 {
            0.0
        } else {
            1.0
        };
        let filt = 3.0 * 2f64.powi(-(bits as i32 + 1)) * d + unit;
        let sums = [1.0, 1.5, 4.0, 2.25];
        for (k, out) in outs.iter().enumerate() {
            assert!(
                out.iter()
                    .all(|o| o.0.is_finite() && o.1.is_finite() && o.2.is_finite()),
                "{}: construction {k}: a non-finite result",
                v.name
            );
            let w = worst(&cpu, out);
            for q in 0..4 {
                let bound = f32_bound(sums[q]) + if k == 2 { sums[q] * filt } else { 0.0 };
                assert!(
                    w[q] <= bound,
                    "{} ({} voxels), construction {k}, quantity {q} (value, gradient, pure, mixed): error {:.3e} > bound {:.3e} (M {m}, D {d}, {bits} sub-texel bits)",
                    v.name,
                    v.dtype(),
                    w[q],
                    bound
                );
            }
        }
    }
    common::finish(gpu);
}
