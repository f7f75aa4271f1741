//! The `[render]` table: image size, step, blend mode, shading, tone mapping and the other frame settings.

use super::Ctx;
use crate::model::{BlendMode, Gradients, RaycastStage, RenderSettings, ToneMap};
use anyhow::{bail, Result};
use serde::Deserialize;

#[derive(Debug, Default, Deserialize, Clone)]
#[serde(deny_unknown_fields)]
pub struct RenderSection {
    pub width: Option<u32>,
    pub height: Option<u32>,
    pub step: Option<f64>,
    pub blend: Option<BlendMode>,
    pub shading: Option<bool>,
    pub preintegrated: Option<bool>,
    pub jitter: Option<bool>,
    pub early_termination: Option<f64>,
    pub background: Option<[f64; 4]>,
    pub exposure: Option<f64>,
    pub tonemap: Option<ToneMap>,
    pub opacity_unit: Option<f64>,
    pub raycast_stage: Option<RaycastStage>,
    pub gradients: Option<Gradients>,
    pub lod_bias: Option<f64>,
    pub iso_value: Option<f64>,
    pub iso_refine: Option<u32>,
}

pub(crate) fn build(r: &RenderSection, cx: &Ctx) -> Result<RenderSettings> {
    // Render settings.
    let d = RenderSettings::default();
    let settings = RenderSettings {
        width: r.width.unwrap_or(d.width),
        height: r.height.unwrap_or(d.height),
        step: r.step.unwrap_or(d.step),
        blend: r.blend.unwrap_or(d.blend),
        shading: r.shading.unwrap_or(d.shading),
        preintegrated: r.preintegrated.unwrap_or(d.preintegrated),
        jitter: r.jitter.unwrap_or(d.jitter),
        early_termination: r.early_termination.unwrap_or(d.early_termination),
        background: r.background.unwrap_or(d.background),
        exposure: r.exposure.unwrap_or(d.exposure),
        tonemap: r.tonemap.unwrap_or(d.tonemap),
        opacity_unit: r.opacity_unit,
        raycast_stage: r.raycast_stage.unwrap_or(d.raycast_stage),
        gradients: r.gradients.unwrap_or(d.gradients),
        lod_bias: r.lod_bias.unwrap_or(d.lod_bias),
        iso_value: r.iso_value.unwrap_or(d.iso_value),
        iso_refine: r.iso_refine.unwrap_or(d.iso_refine),
        ..d
    };
    if let Err(e) = settings.validate() {
        let key = [
            "width",
            "height",
            "step",
            "early_termination",
            "exposure",
            "opacity_unit",
            "iso_value",
            "iso_refine",
        ]
        .into_iter()
        .find(|k| e.contains(k))
        .unwrap_or("width");
        bail!(cx.err("render", key, e));
    }
    if settings
        .background
        .iter()
        .any(|c| !c.is_finite() || *c < 0.0)
    {
        bail!(cx.err("render", "background", "components must be finite and >= 0"));
    }

    Ok(settings)
}
