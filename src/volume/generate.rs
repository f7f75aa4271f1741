//! Analytic volumes: exact fields for tests (ground truth) and demos.
//!
//! Each field is defined over normalized coordinates q in [-1, 1]^3, where
//! q = 2 p / extent for world position p (so the field fills the volume box
//! whatever the dims and spacing). The voxels sample the field at the cell
//! centres.

use super::{Volume, VolumeResult, VoxelData};
use glam::DVec3;
use std::f64::consts::PI;
use std::path::Path;

/// Which analytic field.
#[derive(Clone, Copy, Debug, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "kebab-case", tag = "kind", deny_unknown_fields)]
pub enum GeneratedKind {
    /// Signed distance to a sphere of radius `radius` (normalized units):
    /// negative inside.
    Sphere {
        #[serde(default = "default_radius")]
        radius: f64,
    },
    /// Signed distance to a torus in the xy plane, major radius `major`,
    /// minor radius `minor`.
    Torus {
        #[serde(default = "default_major")]
        major: f64,
        #[serde(default = "default_minor")]
        minor: f64,
    },
    /// A thin spherical shell: 1 - |(|q| - radius)| / thickness, at least
    /// 0 (a tent of half-width `thickness` around the sphere of radius
    /// `radius`, normalized units). With iso value 0.5 the surface is two
    /// spheres `thickness` apart: thickness 2 / dims is one voxel, the
    /// one-voxel feature point sampling misses at large steps.
    Shell {
        #[serde(default = "default_radius")]
        radius: f64,
        #[serde(default = "default_thickness")]
        thickness: f64,
    },
    /// The Marschner-Lobb test signal (fM = 6, alpha = 0.25), values in [0, 1].
    MarschnerLobb,
    /// Constant `density` everywhere: a slab whose transmittance along a ray
    /// of length d is exactly exp(-sigma d).
    Slab {
        #[serde(default = "one")]
        density: f64,
    },
    /// The 3D Shepp-Logan head phantom (modified contrast, Toft/Kak-Slaney
    /// ellipsoids; rotations about z only), values in [0, 1].
    SheppLogan,
}

fn default_radius() -> f64 {
    0.6
}
fn default_thickness() -> f64 {
    1.0 / 32.0
}
fn default_major() -> f64 {
    0.55
}
fn default_minor() -> f64 {
    0.25
}
fn one() -> f64 {
    1.0
}

/// A generated volume's description: the field, its grid and spacing.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Generated {
    pub kind: GeneratedKind,
    pub dims: [usize; 3],
    pub spacing: [f64; 3],
}

// (density, semi-axes a b c, centre x y z, rotation about z in degrees)
const SHEPP_LOGAN: [(f64, [f64; 3], [f64; 3], f64); 10] = [
    (1.0, [0.69, 0.92, 0.81], [0.0, 0.0, 0.0], 0.0),
    (-0.8, [0.6624, 0.874, 0.78], [0.0, -0.0184, 0.0], 0.0),
    (-0.2, [0.11, 0.31, 0.22], [0.22, 0.0, 0.0], -18.0),
    (-0.2, [0.16, 0.41, 0.28], [-0.22, 0.0, 0.0], 18.0),
    (0.1, [0.21, 0.25, 0.41], [0.0, 0.35, -0.15], 0.0),
    (0.1, [0.046, 0.046, 0.05], [0.0, 0.1, 0.25], 0.0),
    (0.1, [0.046, 0.046, 0.05], [0.0, -0.1, 0.25], 0.0),
    (0.1, [0.046, 0.023, 0.05], [-0.08, -0.605, 0.0], 0.0),
    (0.1, [0.023, 0.023, 0.02], [0.0, -0.606, 0.0], 0.0),
    (0.1, [0.023, 0.046, 0.02], [0.06, -0.605, 0.0], 0.0),
];

/// `SHEPP_LOGAN` with each rotation's sine and cosine, computed once (the
/// same values `eval` computed per ellipsoid and sample before).
#[allow(clippy::type_complexity)]
fn shepp_logan() -> &'static [(f64, [f64; 3], [f64; 3], f64, f64); 10] {
    static TABLE: std::sync::OnceLock<[(f64, [f64; 3], [f64; 3], f64, f64); 10]> =
        std::sync::OnceLock::new();
    TABLE.get_or_init(|| {
        SHEPP_LOGAN.map(|(rho, axes, c, phi)| {
            (rho, axes, c, phi.to_radians().sin(), phi.to_radians().cos())
        })
    })
}

impl GeneratedKind {
    /// The exact field at normalized position q.
    pub fn eval(&self, q: DVec3) -> f64 {
        match *self {
            GeneratedKind::Sphere { radius } => q.length() - radius,
            GeneratedKind::Torus { major, minor } => {
                let d = (q.x * q.x + q.y * q.y).sqrt() - major;
                (d * d + q.z * q.z).sqrt() - minor
            }
            GeneratedKind::Shell { radius, thickness } => {
                (1.0 - (q.length() - radius).abs() / thickness).max(0.0)
            }
            GeneratedKind::MarschnerLobb => {
                let (fm, alpha) = (6.0, 0.25);
                let r = (q.x * q.x + q.y * q.y).sqrt();
                let rho_r = (2.0 * PI * fm * (PI * r / 2.0).cos()).cos();
                (1.0 - (PI * q.z / 2.0).sin() + alpha * (1.0 + rho_r)) / (2.0 * (1.0 + alpha))
            }
            GeneratedKind::Slab { density } => density,
            GeneratedKind::SheppLogan => {
                let mut v = 0.0;
                for &(rho, axes, c, s, co) in shepp_logan() {
                    let d = q - DVec3::from(c);
                    let x = co * d.x + s * d.y;
                    let y = -s * d.x + co * d.y;
                    let e = (x / axes[0]).powi(2) + (y / axes[1]).powi(2) + (d.z / axes[2]).powi(2);
                    if e <= 1.0 {
                        v += rho;
                    }
                }
                v
            }
        }
    }

    /// The parameters' domain: finite radii, a positive shell thickness.
    pub fn check(&self) -> Result<(), String> {
        let finite = |name: &str, v: f64| {
            if v.is_finite() {
                Ok(())
            } else {
                Err(format!("{} {name} {v} must be finite", self.name()))
            }
        };
        match *self {
            GeneratedKind::Sphere { radius } => finite("radius", radius),
            GeneratedKind::Torus { major, minor } => {
                finite("major", major)?;
                finite("minor", minor)
            }
            GeneratedKind::Shell { radius, thickness } => {
                finite("radius", radius)?;
                if thickness > 0.0 && thickness.is_finite() {
                    Ok(())
                } else {
                    Err(format!(
                        "shell thickness {thickness} must be positive and finite"
                    ))
                }
            }
            GeneratedKind::Slab { density } => finite("density", density),
            GeneratedKind::MarschnerLobb | GeneratedKind::SheppLogan => Ok(()),
        }
    }

    pub fn name(&self) -> &'static str {
        match self {
            GeneratedKind::Sphere { .. } => "sphere",
            GeneratedKind::Torus { .. } => "torus",
            GeneratedKind::Shell { .. } => "shell",
            GeneratedKind::MarschnerLobb => "marschner-lobb",
            GeneratedKind::Slab { .. } => "slab",
            GeneratedKind::SheppLogan => "shepp-logan",
        }
    }
}

impl Generated {
    pub fn extent(&self) -> DVec3 {
        DVec3::new(
            self.dims[0] as f64 * self.spacing[0],
            self.dims[1] as f64 * self.spacing[1],
            self.dims[2] as f64 * self.spacing[2],
        )
    }

    /// The exact field at world position p.
    pub fn eval_world(&self, p: DVec3) -> f64 {
        self.kind.eval(2.0 * p / self.extent())
    }

    /// The voxel value at normalized centre q: the field there, except for
    /// the piecewise-constant Shepp-Logan phantom, whose voxels average 2^3
    /// sub-samples (a box prefilter, so edges are not staircases).
    fn voxel_value(&self, q: DVec3, n: [usize; 3]) -> f64 {
        if self.kind != GeneratedKind::SheppLogan {
            return self.kind.eval(q);
        }
        let h = DVec3::new(0.5 / n[0] as f64, 0.5 / n[1] as f64, 0.5 / n[2] as f64);
        let mut s = 0.0;
        for c in 0..8 {
            let o = DVec3::new(
                if c & 1 == 0 { -0.5 } else { 0.5 },
                if c & 2 == 0 { -0.5 } else { 0.5 },
                if c & 4 == 0 { -0.5 } else { 0.5 },
            );
            s += self.kind.eval(q + o * h);
        }
        s / 8.0
    }

    /// Samples the field at the voxel centres into an f32 volume.
    pub fn build(&self) -> VolumeResult<Volume> {
        let label = format!("generated:{}", self.kind.name());
        let path = Path::new(&label);
        let n = super::check_dims_or(
            path,
            self.dims,
            super::DType::F32,
            "set `virtual = true` in [volume]: bricks are then evaluated from the field when uploaded",
        )?;
        super::check_spacing(path, self.spacing)?;
        self.kind.check().map_err(|e| super::invalid(path, e))?;
        let [nx, ny, nz] = self.dims;
        let mut data = vec![0f32; n];
        // Slabs of slices on every core (each voxel is computed alone, so
        // the values do not depend on the split).
        let threads = std::thread::available_parallelism()
            .map(|t| t.get())
            .unwrap_or(1)
            .clamp(1, nz.max(1));
        let slice = nx * ny;
        let per = nz.div_ceil(threads).max(1);
        std::thread::scope(|scope| {
            for (t, chunk) in data.chunks_mut((per * slice).max(1)).enumerate() {
                scope.spawn(move || {
                    for (m, v) in chunk.iter_mut().enumerate() {
                        let (i, j, k) = (m % nx, (m / nx) % ny, t * per + m / slice);
                        let q = DVec3::new(
                            2.0 * (i as f64 + 0.5) / nx as f64 - 1.0,
                            2.0 * (j as f64 + 0.5) / ny as f64 - 1.0,
                            2.0 * (k as f64 + 0.5) / nz as f64 - 1.0,
                        );
                        *v = self.voxel_value(q, [nx, ny, nz]) as f32;
                    }
                });
            }
        });
        let mut v = Volume::new(path, self.dims, self.spacing, VoxelData::F32(data))?;
        v.name = label;
        v.analytic = Some(*self);
        Ok(v)
    }
}

impl GeneratedKind {
    /// A bound L on |grad_q f| (q the normalized coordinate), for
    /// conservative brick min/max from one evaluation per brick; `None` for
    /// fields with jumps (Shepp-Logan), whose bricks take the global range.
    /// Sphere and torus distances: 1. Marschner-Lobb: |d/dz| <= pi/4 / (1 +
    /// alpha) ... overall (pi/2 + alpha * 2 pi fM * pi/2) / (2 (1 + alpha)) <= 6.6.
    pub fn lipschitz(&self) -> Option<f64> {
        match self {
            GeneratedKind::Sphere { .. } | GeneratedKind::Torus { .. } => Some(1.0),
            GeneratedKind::Shell { thickness, .. } => Some(1.0 / thickness),
            GeneratedKind::MarschnerLobb => {
                let (fm, alpha) = (6.0, 0.25);
                Some((PI / 2.0 + alpha * 2.0 * PI * fm * PI / 2.0) / (2.0 * (1.0 + alpha)))
            }
            GeneratedKind::Slab { .. } => Some(0.0),
            GeneratedKind::SheppLogan => None,
        }
    }

    /// Bounds of the field over [-1, 1]^3.
    pub fn value_bounds(&self) -> (f64, f64) {
        match *self {
            GeneratedKind::Sphere { radius } => (-radius, 3f64.sqrt() - radius),
            GeneratedKind::Torus { major, minor } => {
                (-minor, (2.0f64.sqrt() + major).hypot(1.0) - minor)
            }
            GeneratedKind::MarschnerLobb | GeneratedKind::Shell { .. } => (0.0, 1.0),
            GeneratedKind::Slab { density } => (density, density),
            GeneratedKind::SheppLogan => (0.0, 1.0),
        }
    }
}

impl Generated {
    /// The field at the centre of level-l voxel (x, y, z) (level-l voxel i
    /// covers level-0 voxels [2^l i, 2^l (i + 1)); a point sample, not a
    /// box average).
    pub fn level_voxel(&self, l: usize, x: usize, y: usize, z: usize) -> f64 {
        let s = (1usize << l) as f64;
        let q = DVec3::new(
            2.0 * s * (x as f64 + 0.5) / self.dims[0] as f64 - 1.0,
            2.0 * s * (y as f64 + 0.5) / self.dims[1] as f64 - 1.0,
            2.0 * s * (z as f64 + 0.5) / self.dims[2] as f64 - 1.0,
        );
        self.kind.eval(q) as f32 as f64
    }

    /// A volume of these dims whose voxels are never stored: every access
    /// evaluates the field at the voxel centre (exactly the voxels `build`
    /// would store, without the shepp-logan prefilter). For out-of-core
    /// tests and demos far larger than memory.
    pub fn build_virtual(&self) -> VolumeResult<Volume> {
        let label = format!("generated:{} (virtual)", self.kind.name());
        let path = Path::new(&label);
        for (a, &d) in self.dims.iter().enumerate() {
            if d == 0 || d > super::MAX_DIM {
                return Err(super::invalid(
                    path,
                    format!("size {d} along axis {a} must be in 1..={}", super::MAX_DIM),
                ));
            }
        }
        super::check_spacing(path, self.spacing)?;
        self.kind.check().map_err(|e| super::invalid(path, e))?;
        Ok(Volume {
            name: label,
            dims: self.dims,
            spacing: self.spacing,
            data: VoxelData::F32(Vec::new()),
            range: self.kind.value_bounds(),
            analytic: Some(*self),
            cache: None,
            notes: Vec::new(),
            path: None,
            value_map: None,
            orientation: None,
            sources: Vec::new(),
        })
    }
}

/// Bricks of a generated field, evaluated when uploaded; min/max from the
/// field's Lipschitz bound (one evaluation per brick and per cell).
pub struct GeneratedBricks {
    generated: Generated,
    layout: super::brick::BrickLayout,
    cell: usize,
    cell_grid: [usize; 3],
    brick_mm: Vec<(f64, f64)>,
    cell_mm: Vec<(f64, f64)>,
}

impl GeneratedBricks {
    pub fn new(generated: Generated, brick: usize, apron: usize) -> GeneratedBricks {
        let layout = super::brick::BrickLayout::new(generated.dims, brick, apron);
        let cell = super::brick::SKIP_CELL.min(brick);
        let d = generated.dims;
        let cell_grid = [
            d[0].div_ceil(cell),
            d[1].div_ceil(cell),
            d[2].div_ceil(cell),
        ];
        // A box of level-0 voxels [lo, hi) (centres inclusive of a border
        // of `pad` voxels): the field at its centre +- L * half diagonal in q.
        let bound = |lo: [f64; 3], hi: [f64; 3]| -> (f64, f64) {
            let (gmin, gmax) = generated.kind.value_bounds();
            let Some(l) = generated.kind.lipschitz() else {
                return (gmin, gmax);
            };
            let mut c = DVec3::ZERO;
            let mut half = DVec3::ZERO;
            for a in 0..3 {
                let (a0, a1) = (
                    2.0 * lo[a] / d[a] as f64 - 1.0,
                    2.0 * hi[a] / d[a] as f64 - 1.0,
                );
                c[a] = 0.5 * (a0 + a1);
                half[a] = 0.5 * (a1 - a0);
            }
            let v = generated.kind.eval(c);
            let r = l * half.length();
            ((v - r).max(gmin), (v + r).min(gmax))
        };
        let g = layout.levels[0].grid;
        let (bs, ap) = (brick as f64, apron as f64);
        let mut brick_mm = Vec::with_capacity(g[0] * g[1] * g[2]);
        for z in 0..g[2] {
            for y in 0..g[1] {
                for x in 0..g[0] {
                    let b = [x, y, z];
                    let lo = [0, 1, 2].map(|a| (b[a] as f64 * bs - ap).max(0.0));
                    let hi = [0, 1, 2].map(|a| ((b[a] as f64 + 1.0) * bs + ap).min(d[a] as f64));
                    brick_mm.push(bound(lo, hi));
                }
            }
        }
        let c = cell as f64;
        let mut cell_mm = Vec::with_capacity(cell_grid.iter().product());
        for z in 0..cell_grid[2] {
            for y in 0..cell_grid[1] {
                for x in 0..cell_grid[0] {
                    let b = [x, y, z];
                    let lo = [0, 1, 2].map(|a| (b[a] as f64 * c - 1.0).max(0.0));
                    let hi = [0, 1, 2].map(|a| ((b[a] as f64 + 1.0) * c + 1.0).min(d[a] as f64));
                    cell_mm.push(bound(lo, hi));
                }
            }
        }
        GeneratedBricks {
            generated,
            layout,
            cell,
            cell_grid,
            brick_mm,
            cell_mm,
        }
    }
}

impl super::brick::BrickSource for GeneratedBricks {
    fn layout(&self) -> &super::brick::BrickLayout {
        &self.layout
    }
    fn dtype(&self) -> super::DType {
        super::DType::F32
    }
    fn brick_min_max(&self) -> &[(f64, f64)] {
        &self.brick_mm
    }
    fn cell(&self) -> usize {
        self.cell
    }
    fn cell_grid(&self) -> [usize; 3] {
        self.cell_grid
    }
    fn cell_min_max(&self) -> &[(f64, f64)] {
        &self.cell_mm
    }
    fn voxel(&self, l: usize, x: usize, y: usize, z: usize) -> f64 {
        self.generated.level_voxel(l, x, y, z)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The slabs on several threads give each voxel exactly the value of
    /// the voxel-by-voxel loop (odd dims: the last slab is short).
    #[test]
    fn build_matches_voxel_by_voxel() {
        for kind in [GeneratedKind::SheppLogan, GeneratedKind::MarschnerLobb] {
            let g = Generated {
                kind,
                dims: [17, 9, 7],
                spacing: [1.0; 3],
            };
            let v = g.build().unwrap();
            let VoxelData::F32(d) = &v.data else {
                unreachable!()
            };
            let [nx, ny, nz] = g.dims;
            let mut m = 0;
            for k in 0..nz {
                for j in 0..ny {
                    for i in 0..nx {
                        let q = DVec3::new(
                            2.0 * (i as f64 + 0.5) / nx as f64 - 1.0,
                            2.0 * (j as f64 + 0.5) / ny as f64 - 1.0,
                            2.0 * (k as f64 + 0.5) / nz as f64 - 1.0,
                        );
                        assert_eq!(d[m].to_bits(), (g.voxel_value(q, g.dims) as f32).to_bits());
                        m += 1;
                    }
                }
            }
        }
    }

    /// The hoisted rotation table is the one `eval` used to compute per
    /// sample.
    #[test]
    fn shepp_logan_table_is_the_rotations() {
        for (t, (_, _, _, phi)) in shepp_logan().iter().zip(SHEPP_LOGAN) {
            assert_eq!(t.3, phi.to_radians().sin());
            assert_eq!(t.4, phi.to_radians().cos());
        }
    }
}
