//! The `[transfer_function]` table: a preset, control points or a ParaView colour map, with an optional window/level.

use super::Ctx;
use crate::model::ValueMap;
use crate::tf::{ControlPoint, TransferFunction};
use crate::volume::Volume;
use anyhow::{anyhow, bail, Result};
use serde::Deserialize;
use std::path::PathBuf;

#[derive(Debug, Default, Deserialize, Clone)]
#[serde(deny_unknown_fields)]
pub struct TfSection {
    pub preset: Option<String>,
    pub points: Option<Vec<[f64; 5]>>,
    pub window: Option<f64>,
    pub level: Option<f64>,
    pub file: Option<String>,
    pub name: Option<String>,
    pub opacity: Option<f64>,
}

/// A CT preset (Hounsfield units) on data that cannot be HU: CT of a head
/// or body holds air near -1000 HU, so data (after slope/intercept) whose
/// minimum is above -200 is most likely stored with an offset (0..4095 for
/// -1024..3071) or rescaled (u8). Only for a preset at its own window.
pub(crate) fn hounsfield_note(
    t: &TfSection,
    cx: &Ctx,
    volume: &Volume,
    value_map: ValueMap,
) -> Option<String> {
    let p = t.preset.as_deref()?;
    if !p.starts_with("ct-") || t.window.is_some() {
        return None;
    }
    let a = value_map.slope * volume.range.0 + value_map.intercept;
    let b = value_map.slope * volume.range.1 + value_map.intercept;
    let (lo, hi) = (a.min(b), a.max(b));
    if lo <= -200.0 {
        return None;
    }
    let hint = if lo >= 0.0 && hi <= 255.0 {
        "data within 0..255 (8-bit or normalized) is not HU: use `points` with `window`/`level` over its range".to_string()
    } else if lo >= 0.0 {
        format!(
            "if it is CT stored with an offset, set `intercept = -1024` in [volume] (data {lo}..{hi} would become {}..{}); otherwise use `window`/`level`",
            lo - 1024.0,
            hi - 1024.0
        )
    } else {
        "use `window`/`level` to place the preset on this data".to_string()
    };
    Some(format!(
        "{}: [transfer_function] preset '{p}' is in Hounsfield units (air near -1000) but the data spans {lo}..{hi}: {hint}",
        cx.name
    ))
}

pub(crate) fn build(
    t: &TfSection,
    cx: &Ctx,
    resolve: &dyn Fn(&str) -> Result<PathBuf>,
    volume: &Volume,
    value_map: ValueMap,
) -> Result<TransferFunction> {
    let name = cx.name;
    let phys_range = {
        let a = value_map.slope * volume.range.0 + value_map.intercept;
        let b = value_map.slope * volume.range.1 + value_map.intercept;
        (a.min(b), a.max(b))
    };
    // Transfer function.
    let count = [t.preset.is_some(), t.points.is_some(), t.file.is_some()]
        .iter()
        .filter(|&&b| b)
        .count();
    if count > 1 {
        bail!("{name}: [transfer_function] give only one of `preset`, `points`, `file`");
    }
    let wl = match (t.window, t.level) {
        (Some(w), Some(l)) => Some((w, l)),
        (None, None) => None,
        _ => bail!(cx.err(
            "transfer_function",
            "window",
            "`window` and `level` go together"
        )),
    };
    let tf = if let Some(p) = &t.preset {
        let (pts, w0, l0) = TransferFunction::preset(p, phys_range).ok_or_else(|| {
            cx.err(
                "transfer_function",
                "preset",
                format!(
                    "unknown preset '{p}' (known: {})",
                    crate::tf::PRESETS.join(", ")
                ),
            )
        })?;
        let (w, l) = wl.unwrap_or((w0, l0));
        TransferFunction::windowed(&pts, w, l)
            .map_err(|e| cx.err("transfer_function", "window", e))?
    } else if let Some(points) = &t.points {
        let pts: Vec<ControlPoint> = points
            .iter()
            .map(|p| ControlPoint {
                value: p[0],
                color: [p[1], p[2], p[3]],
                opacity: p[4],
            })
            .collect();
        match wl {
            Some((w, l)) => TransferFunction::windowed(&pts, w, l),
            None => TransferFunction::new(pts),
        }
        .map_err(|e| cx.err("transfer_function", "points", e))?
    } else if let Some(f) = &t.file {
        let tfp = resolve(f)?;
        let opacity = t.opacity.unwrap_or(0.5);
        if !(0.0..=1.0).contains(&opacity) {
            return Err(cx.err(
                "transfer_function",
                "opacity",
                format!("opacity {opacity} must be in [0, 1]"),
            ));
        }
        let tf = TransferFunction::from_paraview_json(&tfp, t.name.as_deref(), opacity)
            .map_err(|e| cx.err("transfer_function", "file", e))?;
        match wl {
            // Re-map the colour map's own range onto the window, through
            // the same checks as presets and points (a map of one value
            // sits at the level).
            Some((w, l)) => {
                let (lo, hi) = tf.domain();
                let norm: Vec<ControlPoint> = tf
                    .points
                    .iter()
                    .map(|p| ControlPoint {
                        value: if hi > lo { (p.value - lo) / (hi - lo) } else { 0.5 },
                        ..*p
                    })
                    .collect();
                TransferFunction::windowed(&norm, w, l)
                    .map_err(|e| cx.err("transfer_function", "window", e))?
            }
            None => tf,
        }
    } else {
        let (pts, w, l) = TransferFunction::preset("grayscale", phys_range).unwrap();
        TransferFunction::windowed(&pts, w, l).map_err(|e| anyhow!("{name}: {e}"))?
    };

    Ok(tf)
}
