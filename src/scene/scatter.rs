//! The `[scattering]` table and the `[[light_source]]` tables: volume
//! illumination (`src/model/scatter.rs`).

use super::Ctx;
use crate::model::phase::PhaseFunction;
use crate::model::scatter::{LightKind, LightSource, Scattering, Shadows, MAX_SCATTER_LIGHTS};
use anyhow::{bail, Result};
use glam::DVec3;
use serde::{Deserialize, Serialize};

#[derive(Debug, Default, Deserialize, Serialize, Clone)]
#[serde(deny_unknown_fields)]
pub struct ScatteringSection {
    pub phase: Option<String>,
    pub g: Option<f64>,
    pub g2: Option<f64>,
    pub weight: Option<f64>,
    pub albedo: Option<[f64; 3]>,
    pub emission: Option<f64>,
    pub ambient: Option<f64>,
    pub shadows: Option<String>,
    pub shadow_cell: Option<u32>,
    pub shadow_step: Option<f64>,
    pub light_texel: Option<f64>,
    pub dsm_epsilon: Option<f64>,
    pub dsm_resolution: Option<u32>,
    pub dsm_tile: Option<u32>,
    pub dsm_budget_mib: Option<f64>,
    pub multiple_scattering: Option<bool>,
    pub indirect_cone: Option<f64>,
    pub surface_range: Option<[f64; 2]>,
}

#[derive(Debug, Default, Deserialize, Serialize, Clone)]
#[serde(deny_unknown_fields)]
pub struct LightSourceSection {
    pub direction: Option<[f64; 3]>,
    pub position: Option<[f64; 3]>,
    pub intensity: Option<Intensity>,
}

/// An RGB intensity or one value for all three channels.
#[derive(Debug, Deserialize, Serialize, Clone, Copy)]
#[serde(untagged)]
pub enum Intensity {
    Gray(f64),
    Rgb([f64; 3]),
}

impl Intensity {
    pub fn rgb(self) -> [f64; 3] {
        match self {
            Intensity::Gray(x) => [x; 3],
            Intensity::Rgb(c) => c,
        }
    }
}

/// The phase function from `phase` and its parameters.
pub fn phase(
    name: &str,
    g: Option<f64>,
    g2: Option<f64>,
    w: Option<f64>,
) -> Result<PhaseFunction, String> {
    let p = match name {
        "isotropic" => PhaseFunction::Isotropic,
        "hg" | "henyey-greenstein" => PhaseFunction::HenyeyGreenstein {
            g: g.unwrap_or(0.0),
        },
        "two-term-hg" => PhaseFunction::TwoTermHg {
            g1: g.unwrap_or(0.8),
            g2: g2.unwrap_or(-0.3),
            w: w.unwrap_or(0.8),
        },
        "cornette-shanks" => PhaseFunction::CornetteShanks {
            g: g.unwrap_or(0.0),
        },
        other => {
            return Err(format!(
                "unknown phase function {other:?} (isotropic, hg, two-term-hg, cornette-shanks)"
            ))
        }
    };
    p.validate()?;
    Ok(p)
}

/// The indirect light's default cone half-angle (degrees).
pub const DEFAULT_CONE: f64 = 15.0;

pub(crate) fn build(
    s: &ScatteringSection,
    lights: &[LightSourceSection],
    cx: &Ctx,
) -> Result<Scattering> {
    let name = s
        .phase
        .as_deref()
        .unwrap_or(if s.g.is_some() { "hg" } else { "isotropic" });
    if name == "isotropic" && s.g.is_some() {
        bail!(cx.err(
            "scattering",
            "g",
            "the isotropic phase function takes no g (phase = \"hg\")"
        ));
    }
    if name != "two-term-hg" {
        for (k, v) in [("g2", s.g2), ("weight", s.weight)] {
            if v.is_some() {
                bail!(cx.err("scattering", k, "only phase = \"two-term-hg\" takes it"));
            }
        }
    }
    let phase = phase(name, s.g, s.g2, s.weight).map_err(|e| {
        let key = if s.phase.is_some() && e.starts_with("unknown") {
            "phase"
        } else if e.starts_with("w ") {
            "weight"
        } else {
            "g"
        };
        cx.err("scattering", key, e)
    })?;
    let d = Scattering::default();
    let shadows = match s.shadows.as_deref().unwrap_or("volume") {
        "none" => Shadows::None,
        "volume" => Shadows::Volume {
            cell: s.shadow_cell.unwrap_or(Shadows::DEFAULT_CELL),
            step: s.shadow_step.unwrap_or(Shadows::DEFAULT_STEP),
        },
        "half-angle" => Shadows::HalfAngle {
            texel: s.light_texel.unwrap_or(Shadows::DEFAULT_TEXEL),
        },
        "deep" => {
            let budget = match s.dsm_budget_mib {
                None => Shadows::DEFAULT_BUDGET,
                Some(m) if m.is_finite() && (0.0625..=1048576.0).contains(&m) => {
                    (m * 1048576.0) as u64
                }
                Some(m) => bail!(cx.err(
                    "scattering",
                    "dsm_budget_mib",
                    format!("{m} must lie in [1/16, 1048576] MiB")
                )),
            };
            Shadows::Deep {
                epsilon: s.dsm_epsilon.unwrap_or(Shadows::DEFAULT_EPSILON),
                resolution: s.dsm_resolution.unwrap_or(Shadows::DEFAULT_RESOLUTION),
                tile: s.dsm_tile.unwrap_or(Shadows::DEFAULT_TILE),
                step: s.shadow_step.unwrap_or(Shadows::DEFAULT_STEP),
                budget,
            }
        }
        other => bail!(cx.err(
            "scattering",
            "shadows",
            format!("unknown shadow method {other:?} (none, volume, half-angle, deep)")
        )),
    };
    if !matches!(shadows, Shadows::Deep { .. }) {
        for (k, set) in [
            ("dsm_epsilon", s.dsm_epsilon.is_some()),
            ("dsm_resolution", s.dsm_resolution.is_some()),
            ("dsm_tile", s.dsm_tile.is_some()),
            ("dsm_budget_mib", s.dsm_budget_mib.is_some()),
        ] {
            if set {
                bail!(cx.err("scattering", k, "only shadows = \"deep\" takes it"));
            }
        }
    }
    if s.light_texel.is_some() && !matches!(shadows, Shadows::HalfAngle { .. }) {
        bail!(cx.err(
            "scattering",
            "light_texel",
            "only shadows = \"half-angle\" takes it"
        ));
    }
    if !matches!(shadows, Shadows::Volume { .. }) && s.shadow_cell.is_some() {
        bail!(cx.err(
            "scattering",
            "shadow_cell",
            "only shadows = \"volume\" takes it"
        ));
    }
    if !matches!(shadows, Shadows::Volume { .. } | Shadows::Deep { .. }) && s.shadow_step.is_some()
    {
        bail!(cx.err(
            "scattering",
            "shadow_step",
            "only shadows = \"volume\" or \"deep\" takes it"
        ));
    }
    if lights.len() > MAX_SCATTER_LIGHTS {
        bail!(cx.table_err(
            "light_source",
            MAX_SCATTER_LIGHTS,
            format!("at most {MAX_SCATTER_LIGHTS} light sources")
        ));
    }
    let mut out = Vec::new();
    for (k, l) in lights.iter().enumerate() {
        let kind = match (l.direction, l.position) {
            (Some(dv), None) => {
                let dv = DVec3::from(dv);
                if !dv.is_finite() || dv.length() < 1e-12 {
                    bail!(cx.table_err("light_source", k, "direction must be a finite non-zero vector (toward the light)"));
                }
                LightKind::Directional { toward: dv.normalize() }
            }
            (None, Some(p)) => {
                let p = DVec3::from(p);
                if !p.is_finite() {
                    bail!(cx.table_err("light_source", k, "position must be finite"));
                }
                LightKind::Point { position: p }
            }
            _ => bail!(cx.table_err(
                "light_source",
                k,
                "give exactly one of direction (a directional light, toward it) and position (a point light)"
            )),
        };
        let intensity = l.intensity.map(Intensity::rgb).unwrap_or([1.0; 3]);
        out.push(LightSource { kind, intensity });
        let one = Scattering {
            lights: out.clone(),
            ..d.clone()
        };
        if let Err(e) = one.validate() {
            bail!(cx.table_err(
                "light_source",
                k,
                e.trim_start_matches(&format!("light {}: ", k + 1))
            ));
        }
    }
    let sc = Scattering {
        lights: out,
        phase,
        albedo: s.albedo.unwrap_or(d.albedo),
        emission: s.emission.unwrap_or(d.emission),
        ambient: s.ambient.unwrap_or(d.ambient),
        shadows,
        multiple: match (s.multiple_scattering, s.indirect_cone) {
            (Some(true), c) => Some(c.unwrap_or(DEFAULT_CONE)),
            (_, Some(_)) => bail!(cx.err(
                "scattering",
                "indirect_cone",
                "only multiple_scattering = true takes it"
            )),
            _ => None,
        },
        surface: s.surface_range.map(|r| (r[0], r[1])),
    };
    if let Err(e) = sc.validate() {
        let key = [
            "albedo",
            "emission",
            "ambient",
            "shadow_cell",
            "shadow_step",
            "light_texel",
            "indirect_cone",
            "surface_range",
            "dsm_epsilon",
            "dsm_tile",
            "dsm_resolution",
        ]
        .into_iter()
        .find(|k| e.starts_with(k))
        .unwrap_or(if e.starts_with("half-angle") {
            "shadows"
        } else if e.starts_with("the deep shadow map's budget") {
            "dsm_budget_mib"
        } else if e.starts_with("multiple") {
            "multiple_scattering"
        } else {
            "phase"
        });
        bail!(cx.err("scattering", key, e));
    }
    Ok(sc)
}
