//! Tri-cubic B-spline reconstruction of the voxels [Sigg & Hadwiger 05]:
//! value, gradient and Hessian as the 64-tap tensor-product sum, in f64.
//! This is the CPU twin of `glsl/include/cubic.glsl` and the ground the GPU
//! variants are tested and benchmarked against.
//!
//! Conventions: voxel coordinates with voxel i centred at i (world position
//! p maps to x = (p - box_min) / spacing - 0.5); taps outside the grid
//! clamp to the edge voxels (what the bricks' aprons hold), so the GPU's
//! bricked fetch and this sum read the same 64 values.
//!
//! The uniform cubic B-spline approximates rather than interpolates: it
//! reproduces polynomials of degree <= 1 exactly, and on a smooth field f
//! it returns f smoothed by the kernel, f + (sigma^2 / 2) Laplacian(f) +
//! O(h^4), sigma^2 = 1/3 voxel^2 per axis (the kernel's variance). Its
//! first and second derivatives are the derivatives of that smoothed field
//! (the spline is C2), which is what makes curvature from it continuous.
//!
//! The Catmull-Rom spline (`catmull_rom_at`) interpolates instead: it
//! passes through the voxels and reproduces quadratics, so its error on a
//! smooth field is third order, per axis t (t - 1/2)(t - 1) f''' / 3 at
//! fraction t (at most 0.0481 / 3 = 0.016 |f'''| voxel^3), against the
//! trilinear's t (1 - t) f'' / 2 (at most |f''| / 8). The isosurface modes
//! polish their hits onto its level set (`IsoReconstruction::CatmullRom`);
//! it is only C1, so derivatives of second order (curvature) stay with the
//! B-spline.

use super::Volume;
use glam::{DMat3, DVec3};

/// Value, gradient and Hessian of the reconstruction at one point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CubicSample {
    pub value: f64,
    pub gradient: DVec3,
    /// Symmetric; column j holds d/dx_j of the gradient.
    pub hessian: DMat3,
}

/// The four B-spline weights of taps i-1 .. i+2 at fraction t in [0, 1)
/// (t = x - floor(x)), and their first and second derivatives in t.
pub fn bspline_weights(t: f64) -> [[f64; 4]; 3] {
    let (t2, t3) = (t * t, t * t * t);
    let s = 1.0 - t;
    [
        [
            s * s * s / 6.0,
            (3.0 * t3 - 6.0 * t2 + 4.0) / 6.0,
            (-3.0 * t3 + 3.0 * t2 + 3.0 * t + 1.0) / 6.0,
            t3 / 6.0,
        ],
        [
            -0.5 * s * s,
            1.5 * t2 - 2.0 * t,
            -1.5 * t2 + t + 0.5,
            0.5 * t2,
        ],
        [s, 3.0 * t - 2.0, 1.0 - 3.0 * t, t],
    ]
}

/// The 64-tap sum at voxel coordinate x (voxel i centred at i) over
/// `voxel(i, j, k)`, which must clamp (or otherwise define) indices
/// outside the grid. Derivatives are per voxel.
pub fn cubic_at(voxel: impl Fn(i64, i64, i64) -> f64, x: DVec3) -> CubicSample {
    let f = x.floor();
    let t = x - f;
    let (i, j, k) = (f.x as i64, f.y as i64, f.z as i64);
    let (wx, wy, wz) = (
        bspline_weights(t.x),
        bspline_weights(t.y),
        bspline_weights(t.z),
    );
    // [d][a]: derivative order d (0 value, 1 first, 2 second) along axis a
    // of the partial sums.
    let mut value = 0.0;
    let mut g = [0.0f64; 3];
    let mut h = [[0.0f64; 3]; 3];
    for c in 0..4 {
        for b in 0..4 {
            for a in 0..4 {
                let v = voxel(i - 1 + a as i64, j - 1 + b as i64, k - 1 + c as i64);
                let (x0, x1, x2) = (wx[0][a], wx[1][a], wx[2][a]);
                let (y0, y1, y2) = (wy[0][b], wy[1][b], wy[2][b]);
                let (z0, z1, z2) = (wz[0][c], wz[1][c], wz[2][c]);
                value += v * x0 * y0 * z0;
                g[0] += v * x1 * y0 * z0;
                g[1] += v * x0 * y1 * z0;
                g[2] += v * x0 * y0 * z1;
                h[0][0] += v * x2 * y0 * z0;
                h[1][1] += v * x0 * y2 * z0;
                h[2][2] += v * x0 * y0 * z2;
                h[0][1] += v * x1 * y1 * z0;
                h[0][2] += v * x1 * y0 * z1;
                h[1][2] += v * x0 * y1 * z1;
            }
        }
    }
    h[1][0] = h[0][1];
    h[2][0] = h[0][2];
    h[2][1] = h[1][2];
    CubicSample {
        value,
        gradient: DVec3::from(g),
        hessian: DMat3::from_cols_array_2d(&h),
    }
}

/// The four Catmull-Rom weights of taps i-1 .. i+2 at fraction t in
/// [0, 1), and their derivatives in t.
pub fn catmull_rom_weights(t: f64) -> [[f64; 4]; 2] {
    let (t2, t3) = (t * t, t * t * t);
    [
        [
            0.5 * (-t3 + 2.0 * t2 - t),
            0.5 * (3.0 * t3 - 5.0 * t2 + 2.0),
            0.5 * (-3.0 * t3 + 4.0 * t2 + t),
            0.5 * (t3 - t2),
        ],
        [
            0.5 * (-3.0 * t2 + 4.0 * t - 1.0),
            0.5 * (9.0 * t2 - 10.0 * t),
            0.5 * (-9.0 * t2 + 8.0 * t + 1.0),
            0.5 * (3.0 * t2 - 2.0 * t),
        ],
    ]
}

/// The tri-cubic Catmull-Rom interpolant at voxel coordinate x over
/// `voxel(i, j, k)` (64 taps, as `cubic_at`): value and gradient per voxel.
#[allow(clippy::needless_range_loop)]
pub fn catmull_rom_at(voxel: impl Fn(i64, i64, i64) -> f64, x: DVec3) -> (f64, DVec3) {
    let f = x.floor();
    let t = x - f;
    let (i, j, k) = (f.x as i64, f.y as i64, f.z as i64);
    let (wx, wy, wz) = (
        catmull_rom_weights(t.x),
        catmull_rom_weights(t.y),
        catmull_rom_weights(t.z),
    );
    let mut value = 0.0;
    let mut g = DVec3::ZERO;
    for c in 0..4 {
        for b in 0..4 {
            for a in 0..4 {
                let v = voxel(i - 1 + a as i64, j - 1 + b as i64, k - 1 + c as i64);
                value += v * wx[0][a] * wy[0][b] * wz[0][c];
                g += v * DVec3::new(
                    wx[1][a] * wy[0][b] * wz[0][c],
                    wx[0][a] * wy[1][b] * wz[0][c],
                    wx[0][a] * wy[0][b] * wz[1][c],
                );
            }
        }
    }
    (value, g)
}

impl Volume {
    /// The Catmull-Rom interpolant at voxel coordinate x, taps clamped to
    /// the grid (what the aprons hold): value and gradient per voxel.
    pub fn catmull_rom_voxel(&self, x: DVec3) -> (f64, DVec3) {
        let d = self.dims.map(|n| n as i64 - 1);
        catmull_rom_at(
            |i, j, k| {
                self.voxel(
                    i.clamp(0, d[0]) as usize,
                    j.clamp(0, d[1]) as usize,
                    k.clamp(0, d[2]) as usize,
                )
            },
            x,
        )
    }

    /// The reconstruction at voxel coordinate x (voxel i centred at i),
    /// taps clamped to the grid; derivatives per voxel.
    pub fn cubic_voxel(&self, x: DVec3) -> CubicSample {
        let d = self.dims.map(|n| n as i64 - 1);
        cubic_at(
            |i, j, k| {
                self.voxel(
                    i.clamp(0, d[0]) as usize,
                    j.clamp(0, d[1]) as usize,
                    k.clamp(0, d[2]) as usize,
                )
            },
            x,
        )
    }

    /// The tri-cubic B-spline reconstruction at world position `p`, with the
    /// gradient and Hessian in world units (stored value per world unit).
    pub fn cubic(&self, p: DVec3) -> CubicSample {
        let x = (p - self.box_min()) / DVec3::from(self.spacing) - 0.5;
        let s = self.cubic_voxel(x);
        let inv = DVec3::from(self.spacing).recip();
        let scale = DMat3::from_diagonal(inv);
        CubicSample {
            value: s.value,
            gradient: s.gradient * inv,
            hessian: scale * s.hessian * scale,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Catmull-Rom: unit partition, interpolation at the voxels, the
    /// derivative weights the derivative of the value weights, and
    /// quadratics reproduced exactly with their gradients.
    #[test]
    fn catmull_rom_interpolates_and_reproduces_quadratics() {
        for n in 0..=16 {
            let t = n as f64 / 16.0;
            let w = catmull_rom_weights(t);
            assert!((w[0].iter().sum::<f64>() - 1.0).abs() < 1e-15);
            assert!(w[1].iter().sum::<f64>().abs() < 1e-14);
            let e = 1e-6;
            let (a, b) = (catmull_rom_weights(t - e), catmull_rom_weights(t + e));
            for i in 0..4 {
                assert!(((b[0][i] - a[0][i]) / (2.0 * e) - w[1][i]).abs() < 1e-8);
            }
        }
        assert_eq!(catmull_rom_weights(0.0)[0], [0.0, 1.0, 0.0, 0.0]);
        let q = |x: f64, y: f64, z: f64| {
            0.3 * x * x - 0.2 * y * y + 0.1 * z * z + 0.5 * x * y - 0.7 * y * z
                + 0.4 * x * z
                + 2.0 * x
                - y
                + 3.0
        };
        for p in [DVec3::new(3.3, 4.7, 5.1), DVec3::new(2.99, 7.5, 4.01)] {
            let (v, g) = catmull_rom_at(|i, j, k| q(i as f64, j as f64, k as f64), p);
            assert!((v - q(p.x, p.y, p.z)).abs() < 1e-12, "{v}");
            let ge = DVec3::new(
                0.6 * p.x + 0.5 * p.y + 0.4 * p.z + 2.0,
                -0.4 * p.y + 0.5 * p.x - 0.7 * p.z - 1.0,
                0.2 * p.z - 0.7 * p.y + 0.4 * p.x,
            );
            assert!((g - ge).length() < 1e-12, "{g} vs {ge}");
        }
        // A cubic is not reproduced: the error is t (t - 1/2) (t - 1) f''' / 3.
        let t = 0.25;
        let (v, _) = catmull_rom_at(|i, _, _| (i as f64).powi(3), DVec3::new(3.0 + t, 0.0, 0.0));
        let expect = (3.0 + t).powi(3) + t * (t - 0.5) * (t - 1.0) * 6.0 / 3.0;
        assert!((v - expect).abs() < 1e-12, "{v} vs {expect}");
    }

    #[test]
    fn weights_partition_unity_and_derivatives_sum_to_zero() {
        for n in 0..=16 {
            let t = n as f64 / 16.0;
            let w = bspline_weights(t);
            assert!((w[0].iter().sum::<f64>() - 1.0).abs() < 1e-15);
            assert!(w[1].iter().sum::<f64>().abs() < 1e-15);
            assert!(w[2].iter().sum::<f64>().abs() < 1e-15);
            // Derivatives of the value weights, by central differences.
            let e = 1e-6;
            let (a, b) = (bspline_weights(t - e), bspline_weights(t + e));
            for i in 0..4 {
                assert!(((b[0][i] - a[0][i]) / (2.0 * e) - w[1][i]).abs() < 1e-8);
                assert!(((b[1][i] - a[1][i]) / (2.0 * e) - w[2][i]).abs() < 1e-8);
            }
        }
    }

    /// A quadratic field: the spline returns it plus sigma^2/2 times its
    /// Laplacian (sigma^2 = 1/3 per axis: the kernel's variance), its
    /// gradient and Hessian exactly (a kernel symmetric about 0 with unit
    /// mass shifts no derivative of a quadratic).
    #[test]
    fn quadratic_field_is_reproduced_up_to_the_kernel_variance() {
        let q = |x: f64, y: f64, z: f64| {
            0.3 * x * x - 0.2 * y * y + 0.1 * z * z + 0.5 * x * y - 0.7 * y * z
                + 0.4 * x * z
                + 2.0 * x
                - y
                + 3.0
        };
        let hq = DMat3::from_cols_array_2d(&[[0.6, 0.5, 0.4], [0.5, -0.4, -0.7], [0.4, -0.7, 0.2]]);
        for p in [
            DVec3::new(3.3, 4.7, 5.1),
            DVec3::new(6.0, 6.0, 6.0),
            DVec3::new(2.99, 7.5, 4.01),
        ] {
            let s = cubic_at(|i, j, k| q(i as f64, j as f64, k as f64), p);
            let lap = 0.6 - 0.4 + 0.2;
            let expect = q(p.x, p.y, p.z) + lap / 6.0;
            assert!((s.value - expect).abs() < 1e-12, "{} vs {expect}", s.value);
            let g = DVec3::new(
                0.6 * p.x + 0.5 * p.y + 0.4 * p.z + 2.0,
                -0.4 * p.y + 0.5 * p.x - 0.7 * p.z - 1.0,
                0.2 * p.z - 0.7 * p.y + 0.4 * p.x,
            );
            assert!((s.gradient - g).length() < 1e-12, "{} vs {g}", s.gradient);
            assert!((s.hessian - hq)
                .abs()
                .to_cols_array()
                .iter()
                .all(|d| *d < 1e-12));
        }
    }

    #[test]
    fn world_units_follow_the_spacing() {
        // f = 2 x_world^2 on an anisotropic grid: Hessian xx = 4 in world units.
        let dims = [12usize, 10, 8];
        let spacing = [0.5, 2.0, 1.5];
        let mut data = Vec::new();
        let e = DVec3::new(12.0 * 0.5, 10.0 * 2.0, 8.0 * 1.5);
        for k in 0..dims[2] {
            for j in 0..dims[1] {
                for i in 0..dims[0] {
                    let p = (DVec3::new(i as f64, j as f64, k as f64) + 0.5) * DVec3::from(spacing)
                        - 0.5 * e;
                    data.push((2.0 * p.x * p.x + 3.0 * p.z) as f32);
                }
            }
        }
        let vol = Volume::new(
            std::path::Path::new("quadratic"),
            dims,
            spacing,
            crate::volume::VoxelData::F32(data),
        )
        .unwrap();
        let s = vol.cubic(DVec3::new(0.3, -0.2, 0.4));
        // The voxels are f32: values up to 18 carry 2^-24 * 18 ~ 1e-6 of
        // rounding, and the 64 second-derivative weights (|w''| <= 1 per
        // axis, sum of magnitudes <= 4 * 1.5 * 1.5 world scaling 1/0.25)
        // amplify it to at most ~1e-4.
        assert!((s.hessian.x_axis.x - 4.0).abs() < 1e-4, "{}", s.hessian);
        assert!((s.gradient.x - 4.0 * 0.3).abs() < 1e-5);
        assert!((s.gradient.z - 3.0).abs() < 1e-5);
        assert!(s.hessian.y_axis.y.abs() < 1e-4 && s.hessian.z_axis.x.abs() < 1e-4);
    }
}
