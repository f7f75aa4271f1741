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

impl GeneratedKind {
    /// The exact field at normalized position q.
    pub fn eval(&self, q: DVec3) -> f64 {
        match *self {
            GeneratedKind::Sphere { radius } => q.length() - radius,
            GeneratedKind::Torus { major, minor } => {
                let d = (q.x * q.x + q.y * q.y).sqrt() - major;
                (d * d + q.z * q.z).sqrt() - minor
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
                for (rho, axes, c, phi) in SHEPP_LOGAN {
                    let (s, co) = (phi.to_radians().sin(), phi.to_radians().cos());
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

    pub fn name(&self) -> &'static str {
        match self {
            GeneratedKind::Sphere { .. } => "sphere",
            GeneratedKind::Torus { .. } => "torus",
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
        let n = super::check_dims(path, self.dims, super::DType::F32)?;
        super::check_spacing(path, self.spacing)?;
        let [nx, ny, nz] = self.dims;
        let mut data = Vec::with_capacity(n);
        for k in 0..nz {
            for j in 0..ny {
                for i in 0..nx {
                    let q = DVec3::new(
                        2.0 * (i as f64 + 0.5) / nx as f64 - 1.0,
                        2.0 * (j as f64 + 0.5) / ny as f64 - 1.0,
                        2.0 * (k as f64 + 0.5) / nz as f64 - 1.0,
                    );
                    data.push(self.voxel_value(q, [nx, ny, nz]) as f32);
                }
            }
        }
        let mut v = Volume::new(path, self.dims, self.spacing, VoxelData::F32(data))?;
        v.name = label;
        v.analytic = Some(*self);
        Ok(v)
    }
}
