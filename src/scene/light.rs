//! The `[light]` table: Blinn-Phong light and material (a headlight without `direction`).

use super::Ctx;
use crate::model::Light;
use anyhow::{bail, Result};
use glam::DVec3;
use serde::{Deserialize, Serialize};

#[derive(Debug, Default, Deserialize, Serialize, Clone)]
#[serde(deny_unknown_fields)]
pub struct LightSection {
    pub direction: Option<[f64; 3]>,
    pub intensity: Option<f64>,
    pub ambient: Option<f64>,
    pub diffuse: Option<f64>,
    pub specular: Option<f64>,
    pub shininess: Option<f64>,
}

pub(crate) fn build(l: &LightSection, cx: &Ctx) -> Result<Light> {
    // Light.
    let dl = Light::default();
    let direction = match l.direction {
        Some(dv) => {
            let dv = DVec3::from(dv);
            if !dv.is_finite() || dv.length() < 1e-12 {
                bail!(cx.err("light", "direction", "must be a finite non-zero vector"));
            }
            Some(dv.normalize())
        }
        None => None,
    };
    let light = Light {
        direction,
        intensity: l.intensity.unwrap_or(dl.intensity),
        ambient: l.ambient.unwrap_or(dl.ambient),
        diffuse: l.diffuse.unwrap_or(dl.diffuse),
        specular: l.specular.unwrap_or(dl.specular),
        shininess: l.shininess.unwrap_or(dl.shininess),
    };
    for (k, x) in [
        ("intensity", light.intensity),
        ("ambient", light.ambient),
        ("diffuse", light.diffuse),
        ("specular", light.specular),
        ("shininess", light.shininess),
    ] {
        if !(x.is_finite() && x >= 0.0) {
            bail!(cx.err("light", k, format!("{x} must be finite and >= 0")));
        }
    }

    Ok(light)
}
