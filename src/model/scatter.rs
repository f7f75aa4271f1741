//! The scattering model of volume illumination (lecture: "Physical Model
//! of Radiative Transfer", "Volume Rendering Equation", "Volume
//! Illumination – Attenuation", "Volumetric Shadows", "Volume Illumination
//! – Scattering"). Shared by the GPU passes (`glsl/include/scatter.glsl`,
//! `glsl/light/`) and the CPU reference.
//!
//! The optical model: the TF's opacity a per `unit` gives the extinction
//! sigma_t = -ln(1 - a) / unit (`tf::extinction`: the emission-absorption
//! model's attenuation, unchanged); the TF colour times `albedo` gives the
//! single-scattering albedo rho per RGB channel (sigma_s = rho sigma_t);
//! `emission` times the TF colour gives emitted radiance. Along a view ray
//! with unit direction w toward the eye the radiance is
//!
//!   L = int T_eye(t) sigma_t(x) S(x) dt,
//!   S(x) = e c(x) + rho(x) (A + sum_l E_l(x) T_l(x) p(-l . w)),
//!
//! with T_eye the transmittance from the eye to x, T_l the transmittance
//! from x toward light l (1 without shadows; the volume's extinction
//! inside the box and the clip region, up to a point light), E_l the
//! light's irradiance at x (a directional light's `intensity`, a point
//! light's intensity / r^2), p the phase function of the angle between the
//! light's direction of travel (-l) and w, and A an isotropic, unshadowed
//! ambient radiance. Discretized per step h exactly like emission and
//! absorption: a sample contributes alpha S with alpha = 1 - exp(-sigma_t
//! h), so `emission = 1` without lights is the emission-absorption model.

use super::phase::PhaseFunction;
use glam::DVec3;

/// Lights of one scene at most (the frame uniforms hold them).
pub const MAX_SCATTER_LIGHTS: usize = 4;

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LightKind {
    /// Parallel light arriving from `toward` (unit, pointing to the light).
    Directional { toward: DVec3 },
    /// Light from a point (world), falling off as 1 / r^2.
    Point { position: DVec3 },
}

/// A light of the scattering model with an HDR RGB intensity: a
/// directional light's irradiance, a point light's radiant intensity (per
/// steradian), as Mitsuba's `directional` and `point` emitters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LightSource {
    pub kind: LightKind,
    pub intensity: [f64; 3],
}

impl LightSource {
    /// At world position p: the unit direction toward the light, the
    /// irradiance factor (1 or 1 / r^2) and the distance to the light
    /// (infinite for a directional light).
    pub fn at(&self, p: DVec3) -> (DVec3, f64, f64) {
        match self.kind {
            LightKind::Directional { toward } => (toward, 1.0, f64::INFINITY),
            LightKind::Point { position } => {
                let d = position - p;
                let r = d.length();
                if r > 0.0 {
                    (d / r, 1.0 / (r * r), r)
                } else {
                    // At the light itself: no direction, no finite irradiance.
                    (DVec3::Z, 0.0, 0.0)
                }
            }
        }
    }
}

/// How light reaches a sample.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Shadows {
    /// Every point sees every light unattenuated.
    None,
    /// A shadow volume: the optical depth toward each light on a lattice
    /// of `cell` voxels over the active bricks (`glsl/light/shadow.comp`),
    /// marched with steps of `step` voxels, interpolated trilinearly.
    Volume { cell: u32, step: f64 },
    /// Half-angle slicing [Kniss et al. 03] (`glsl/light/half_eye.comp`,
    /// `half_light.comp`): slices perpendicular to the half-angle vector,
    /// each composited into the eye buffer and then into a light buffer
    /// of optical depths (`texel` voxels per texel), one directional
    /// light.
    HalfAngle { texel: f64 },
    /// A deep shadow map per light [Lokovic and Veach 00; the lecture's
    /// GPU deep shadow maps] (`glsl/light/dsm_build.comp`,
    /// `src/render/dsm/`): rays from the light per texel of a map of
    /// `resolution`^2 texels (six cube faces for a point light), marched
    /// with steps of `step` voxels, each ray's accumulated opacity
    /// compressed to a piecewise-linear node list within `epsilon` of
    /// every sample, stored in node bricks of one tile (`tile`^2 texels)
    /// and one layer each, allocated on demand within `budget` bytes.
    Deep {
        epsilon: f64,
        resolution: u32,
        tile: u32,
        step: f64,
        budget: u64,
    },
}

impl Shadows {
    /// The shadow volume's defaults: one lattice point per 2 voxels, half
    /// a voxel per step.
    pub const DEFAULT_CELL: u32 = 2;
    pub const DEFAULT_STEP: f64 = 0.5;
    /// The half-angle light buffer's default texel (voxels).
    pub const DEFAULT_TEXEL: f64 = 1.0;
    /// The deep shadow map's defaults: V within 0.01 of every sample (the
    /// shadow volume's accuracy target), 512^2 texels per map or cube
    /// face, tiles of 16^2 texels, half a voxel per step, 256 MiB of node
    /// bricks at most.
    pub const DEFAULT_EPSILON: f64 = 0.01;
    pub const DEFAULT_RESOLUTION: u32 = 512;
    pub const DEFAULT_TILE: u32 = 16;
    pub const DEFAULT_BUDGET: u64 = 256 << 20;

    /// The deep shadow map with every default.
    pub fn deep() -> Shadows {
        Shadows::Deep {
            epsilon: Self::DEFAULT_EPSILON,
            resolution: Self::DEFAULT_RESOLUTION,
            tile: Self::DEFAULT_TILE,
            step: Self::DEFAULT_STEP,
            budget: Self::DEFAULT_BUDGET,
        }
    }
}

#[derive(Clone, Debug, PartialEq)]
pub struct Scattering {
    pub lights: Vec<LightSource>,
    pub phase: PhaseFunction,
    /// Multiplies the TF colour into the albedo (each in [0, 1]).
    pub albedo: [f64; 3],
    /// Emitted radiance per unit TF colour.
    pub emission: f64,
    /// Isotropic ambient radiance (unshadowed), scattered by the albedo.
    pub ambient: f64,
    pub shadows: Shadows,
    /// The multiple-scattering approximation of half-angle slicing
    /// [Kniss et al. 03]: `Some(cone)` carries an indirect light in the
    /// light buffer, blurred slice by slice over a cone of half-angle
    /// `cone` degrees around the light's travel and attenuated per RGB
    /// channel by absorption alone (chromatic: light changes colour as it
    /// travels); see `glsl/light/half_light.comp`.
    pub multiple: Option<f64>,
    /// Surface shading on one TF range (lecture: "surface shading on the
    /// leaves only"): samples whose data value lies in [lo, hi] are lit
    /// by Blinn-Phong with the `[light]` table (gradient shading, as DVR
    /// without scattering), the rest by the scattering model.
    pub surface: Option<(f64, f64)>,
}

impl Default for Scattering {
    fn default() -> Self {
        Scattering {
            lights: Vec::new(),
            phase: PhaseFunction::Isotropic,
            albedo: [1.0; 3],
            emission: 0.0,
            ambient: 0.0,
            shadows: Shadows::Volume {
                cell: Shadows::DEFAULT_CELL,
                step: Shadows::DEFAULT_STEP,
            },
            multiple: None,
            surface: None,
        }
    }
}

impl Scattering {
    /// Checks every parameter; errors name the setting.
    pub fn validate(&self) -> Result<(), String> {
        if self.lights.len() > MAX_SCATTER_LIGHTS {
            return Err(format!(
                "{} lights: at most {MAX_SCATTER_LIGHTS}",
                self.lights.len()
            ));
        }
        self.phase.validate().map_err(|e| format!("phase: {e}"))?;
        for (i, l) in self.lights.iter().enumerate() {
            if !l
                .intensity
                .iter()
                .all(|x| x.is_finite() && *x >= 0.0 && *x <= 1e30)
            {
                return Err(format!(
                    "light {}: intensity {:?} must be finite, >= 0 and <= 1e30",
                    i + 1,
                    l.intensity
                ));
            }
            match l.kind {
                LightKind::Directional { toward } => {
                    if !(toward.is_finite() && (toward.length() - 1.0).abs() < 1e-9) {
                        return Err(format!("light {}: direction must be a unit vector", i + 1));
                    }
                }
                LightKind::Point { position } => {
                    if !position.is_finite() {
                        return Err(format!("light {}: position must be finite", i + 1));
                    }
                }
            }
        }
        if !self.albedo.iter().all(|x| (0.0..=1.0).contains(x)) {
            return Err(format!("albedo {:?} must lie in [0, 1]", self.albedo));
        }
        for (k, x) in [("emission", self.emission), ("ambient", self.ambient)] {
            if !(x.is_finite() && x >= 0.0 && x <= 1e30) {
                return Err(format!("{k} = {x} must be finite, >= 0 and <= 1e30"));
            }
        }
        if let Shadows::HalfAngle { texel } = self.shadows {
            if !(texel.is_finite() && (1.0 / 16.0..=64.0).contains(&texel)) {
                return Err(format!(
                    "light_texel = {texel} must lie in [1/16, 64] voxels"
                ));
            }
            if self.lights.len() != 1
                || !matches!(self.lights[0].kind, LightKind::Directional { .. })
            {
                return Err(
                    "half-angle slicing takes exactly one light, a directional one (shadows = \"volume\" takes up to four, point lights too)".into(),
                );
            }
        }
        if let Some((lo, hi)) = self.surface {
            if !(lo.is_finite() && hi.is_finite() && lo <= hi) {
                return Err(format!(
                    "surface_range [{lo}, {hi}] must be finite and increasing"
                ));
            }
        }
        if let Some(cone) = self.multiple {
            match self.shadows {
                Shadows::HalfAngle { .. } => {}
                Shadows::Deep { .. } => {
                    if let Some(i) = self
                        .lights
                        .iter()
                        .position(|l| matches!(l.kind, LightKind::Point { .. }))
                    {
                        return Err(format!("multiple_scattering with deep shadow maps carries the directional lights' indirect light (a grid along each one's travel), and light #{} is a point light: make it directional or turn multiple_scattering off", i + 1));
                    }
                }
                _ => {
                    return Err("multiple_scattering needs shadows = \"half-angle\" (the light buffer carries the indirect light) or \"deep\" (a second, low-resolution map carries it)".into());
                }
            }
            if !(cone.is_finite() && (0.0..=60.0).contains(&cone)) {
                return Err(format!(
                    "indirect_cone = {cone} must lie in [0, 60] degrees"
                ));
            }
        }
        if let Shadows::Deep {
            epsilon,
            resolution,
            tile,
            step,
            budget,
        } = self.shadows
        {
            if !(epsilon.is_finite() && (1e-5..=0.5).contains(&epsilon)) {
                return Err(format!("dsm_epsilon = {epsilon} must lie in [1e-5, 0.5]"));
            }
            if ![8, 16, 32].contains(&tile) {
                return Err(format!("dsm_tile = {tile} must be 8, 16 or 32 texels"));
            }
            if !(16..=8192).contains(&resolution) || resolution % tile != 0 {
                return Err(format!(
                    "dsm_resolution = {resolution} must lie in 16..=8192 and be a multiple of dsm_tile ({tile})"
                ));
            }
            if !(step.is_finite() && (1.0 / 64.0..=64.0).contains(&step)) {
                return Err(format!(
                    "shadow_step = {step} must lie in [1/64, 64] voxels"
                ));
            }
            if !(1 << 16..=1 << 40).contains(&budget) {
                return Err(format!(
                    "the deep shadow map's budget {budget} bytes must lie in 64 KiB..=1 TiB"
                ));
            }
        }
        if let Shadows::Volume { cell, step } = self.shadows {
            if !(cell.is_power_of_two() && cell <= 64) {
                return Err(format!(
                    "shadow_cell = {cell} must be a power of two in 1..=64 voxels"
                ));
            }
            if !(step.is_finite() && (1.0 / 64.0..=64.0).contains(&step)) {
                return Err(format!(
                    "shadow_step = {step} must lie in [1/64, 64] voxels"
                ));
            }
        }
        Ok(())
    }

    /// Whether a sample of data value v is surface-shaded.
    pub fn surface_shaded(&self, v: f64) -> bool {
        self.surface.is_some_and(|(lo, hi)| v >= lo && v <= hi)
    }

    /// The per-channel albedo of TF colour c.
    pub fn albedo_of(&self, c: [f64; 3]) -> [f64; 3] {
        [0, 1, 2].map(|i| (c[i] * self.albedo[i]).clamp(0.0, 1.0))
    }

    /// The source S(x) per unit extinction (see the module comment) of a
    /// sample with TF colour `c` at p, seen along `view` (unit, toward the
    /// eye), with `transmittance(light index, p)` toward each light.
    pub fn source(
        &self,
        c: [f64; 3],
        p: DVec3,
        view: DVec3,
        transmittance: impl Fn(usize) -> f64,
    ) -> [f64; 3] {
        let rho = self.albedo_of(c);
        let mut lin = [self.ambient; 3];
        for (i, l) in self.lights.iter().enumerate() {
            let (toward, e, _) = l.at(p);
            if e == 0.0 {
                continue;
            }
            let t = transmittance(i);
            if t == 0.0 {
                continue;
            }
            let f = e * t * self.phase.eval(-toward.dot(view));
            for (k, x) in lin.iter_mut().enumerate() {
                *x += f * l.intensity[k];
            }
        }
        [0, 1, 2].map(|k| self.emission * c[k].max(0.0) + rho[k] * lin[k])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn emission_alone_is_the_tf_colour_and_lights_add_through_the_phase() {
        let mut s = Scattering {
            emission: 1.0,
            shadows: Shadows::None,
            ..Default::default()
        };
        let c = [0.2, 0.5, 0.9];
        assert_eq!(s.source(c, DVec3::ZERO, DVec3::Z, |_| 1.0), c);
        s.emission = 0.0;
        s.phase = PhaseFunction::HenyeyGreenstein { g: 0.5 };
        s.lights.push(LightSource {
            kind: LightKind::Directional { toward: -DVec3::Z },
            intensity: [2.0; 3],
        });
        // Lit from behind the sample as seen from the eye (+z): light
        // travels along +z toward the eye, mu = 1, HG's forward peak.
        let peak = s.phase.eval(1.0);
        let got = s.source(c, DVec3::ZERO, DVec3::Z, |_| 0.5);
        for k in 0..3 {
            assert!((got[k] - c[k] * 2.0 * 0.5 * peak).abs() < 1e-12);
        }
        // A point light 2 away: 1 / r^2.
        s.lights[0].kind = LightKind::Point {
            position: DVec3::new(0.0, 0.0, -2.0),
        };
        let got = s.source(c, DVec3::ZERO, DVec3::Z, |_| 1.0);
        assert!((got[0] - c[0] * 2.0 * 0.25 * peak).abs() < 1e-12);
        assert!(s.validate().is_ok());
        s.albedo = [1.5, 0.0, 0.0];
        assert!(s.validate().unwrap_err().contains("albedo"));
    }
}
