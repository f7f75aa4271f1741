//! The `[render]` table: image size, step, blend mode, shading, tone mapping and the other frame settings.

use super::Ctx;
use crate::model::{
    BlendMode, Gradients, IsoReconstruction, IsoShading, Isosurface, RaycastStage, RenderSettings,
    ToneMap, MAX_ISOSURFACES,
};
use anyhow::{bail, Result};
use serde::{Deserialize, Serialize};

#[derive(Debug, Default, Deserialize, Serialize, Clone)]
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
    pub iso_min_step: Option<f64>,
    pub iso_shading: Option<IsoShading>,
    pub iso_reconstruction: Option<IsoReconstruction>,
}

/// One `[[isosurface]]` table (`blend = "hybrid"`).
#[derive(Debug, Deserialize, Serialize, Clone)]
#[serde(deny_unknown_fields)]
pub struct IsosurfaceSection {
    /// Data value (after the value map).
    pub value: f64,
    /// Opacity of each crossing (default 1: opaque).
    pub opacity: Option<f64>,
    /// Linear RGB (default: the TF's colour at `value`).
    pub color: Option<[f64; 3]>,
}

/// The `[[isosurface]]` tables: each checked on its own (the error names
/// its table), then against the blend mode.
pub(crate) fn isosurfaces(
    t: &[IsosurfaceSection],
    blend: BlendMode,
    cx: &Ctx,
) -> Result<Vec<Isosurface>> {
    if t.len() > MAX_ISOSURFACES {
        bail!(cx.table_err(
            "isosurface",
            MAX_ISOSURFACES,
            format!("at most {MAX_ISOSURFACES} isosurfaces")
        ));
    }
    let mut out = Vec::new();
    for (k, i) in t.iter().enumerate() {
        let iso = Isosurface {
            value: i.value,
            opacity: i.opacity.unwrap_or(1.0),
            color: i.color,
        };
        iso.validate()
            .map_err(|e| cx.table_err("isosurface", k, e))?;
        out.push(iso);
    }
    if blend == BlendMode::Hybrid && out.is_empty() {
        bail!(cx.err(
            "render",
            "blend",
            "blend = \"hybrid\" needs at least one [[isosurface]] table (value, opacity, color)"
        ));
    }
    Ok(out)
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
        iso_min_step: r.iso_min_step.unwrap_or(d.iso_min_step),
        iso_shading: r.iso_shading.unwrap_or(d.iso_shading),
        iso_reconstruction: r.iso_reconstruction.unwrap_or(d.iso_reconstruction),
        ..d
    };
    // The isosurfaces come from their own tables (checked by `isosurfaces`).
    let without_surfaces = RenderSettings {
        blend: if settings.blend == BlendMode::Hybrid {
            BlendMode::Dvr
        } else {
            settings.blend
        },
        ..settings.clone()
    };
    if let Err(e) = without_surfaces.validate() {
        let key = [
            "width",
            "height",
            "step",
            "early_termination",
            "exposure",
            "opacity_unit",
            "iso_value",
            "iso_refine",
            "iso_min_step",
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
