//! The `[transfer_function]` table: a preset, control points or a ParaView colour map, with an optional window/level.

use super::Ctx;
use crate::model::ValueMap;
use crate::tf::{ControlPoint, TransferFunction};
use crate::volume::Volume;
use anyhow::{anyhow, bail, Result};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

#[derive(Debug, Default, Deserialize, Serialize, Clone)]
#[serde(deny_unknown_fields)]
pub struct TfSection {
    pub preset: Option<String>,
    /// `[value, r, g, b, opacity]` each (checked in `build`: a point of
    /// any other length is an error naming it).
    pub points: Option<Vec<Vec<f64>>>,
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

/// The automatic TF (`preset = "auto"`, the default without a TF), as
/// normalized control points and the (window, level) that places them, plus
/// a sentence saying what it chose. From a 1024-bin histogram of the data:
/// the background is the most common value if it holds more than 20 % of
/// the voxels (air in CT, empty space in simulations); the rest of the
/// voxels, on the far side of it, set the window from their 2nd to their
/// 99.5th percentile. Without such a peak, Otsu's threshold splits
/// background from structure and the window runs from it to the 99.5th
/// percentile above it; over it opacity ramps from 0 to 0.7 and colour from
/// a dark red-brown through beige to white, so the densest structures are
/// the brightest and most opaque (a background on the high side flips the
/// ramp). Volumes without stored voxels or a range fall back to the
/// grayscale preset.
pub(crate) fn auto(
    volume: &Volume,
    value_map: ValueMap,
    phys_range: (f64, f64),
) -> Option<(Vec<ControlPoint>, f64, f64, String)> {
    const BINS: usize = 1024;
    let (lo, hi) = volume.range;
    if !(hi > lo) {
        return None;
    }
    let h = volume.histogram(BINS).ok()?;
    let n: u64 = h.iter().sum();
    if n == 0 {
        return None;
    }
    // Data value at the centre and edges of stored bin i (slope may be < 0).
    let w = (hi - lo) / BINS as f64;
    let data = |x: f64| value_map.slope * x + value_map.intercept;
    let (peak, &pc) = h.iter().enumerate().max_by_key(|(_, &c)| c)?;
    let background = pc as f64 > 0.2 * n as f64;
    // Foreground bins: beyond the background peak (two bins of margin) on
    // the side holding more of the range, or every bin.
    let high_side = peak < BINS / 2;
    // Without a dominant background (noisy air, a scan cropped tight), the
    // background is the lower class of Otsu's threshold (the split that
    // maximizes the between-class variance of the histogram): a CT's air
    // and noise below, tissue above.
    let otsu = if background { None } else { otsu(&h) };
    let fg: Vec<usize> = if background {
        if high_side {
            (peak + 3..BINS).collect()
        } else {
            (0..peak.saturating_sub(2)).collect()
        }
    } else if let Some(t) = otsu {
        (t..BINS).collect()
    } else {
        (0..BINS).collect()
    };
    let total: u64 = fg.iter().map(|&i| h[i]).sum();
    let (mut a, mut b) = (phys_range.0, phys_range.1);
    if total > 0 {
        // Percentiles in stored order.
        let pick = |q: f64| -> f64 {
            let target = q * total as f64;
            let mut acc = 0f64;
            for &i in &fg {
                acc += h[i] as f64;
                if acc >= target {
                    return lo + w * (i as f64 + 0.5);
                }
            }
            lo + w * (*fg.last().unwrap() as f64 + 0.5)
        };
        // Above an Otsu threshold the ramp starts at the threshold itself.
        let s0 = match otsu {
            Some(t) => lo + w * t as f64,
            None => pick(0.02),
        };
        let s1 = pick(0.995);
        let (d0, d1) = (data(s0), data(s1));
        a = d0.min(d1);
        b = d0.max(d1);
    }
    // At least 1e-3 of the range wide (a narrow foreground stays visible).
    let min_w = 1e-3 * (phys_range.1 - phys_range.0);
    if b - a < min_w {
        let c = 0.5 * (a + b);
        a = c - 0.5 * min_w;
        b = c + 0.5 * min_w;
    }
    // Opacity rises away from the background (toward denser material when
    // the background is low in data units, as air in CT).
    let rising = !background || 0.5 * (a + b) >= data(lo + w * (peak as f64 + 0.5));
    let ramp: [(f64, [f64; 3], f64); 4] = [
        (0.0, [0.30, 0.10, 0.05], 0.0),
        (0.15, [0.55, 0.25, 0.15], 0.05),
        (0.6, [0.90, 0.75, 0.55], 0.35),
        (1.0, [1.0, 1.0, 1.0], 0.7),
    ];
    let pts: Vec<ControlPoint> = ramp
        .iter()
        .map(|&(x, c, o)| ControlPoint {
            value: if rising { x } else { 1.0 - x },
            color: c,
            opacity: o,
        })
        .collect();
    // Integer data: the peak bin's one stored value (bins are narrower
    // than 1 up to 1024 distinct values), not its centre.
    let integer = volume.dtype() != crate::volume::DType::F32;
    let peak_stored = if integer {
        (lo + w * peak as f64).ceil()
    } else {
        lo + w * (peak as f64 + 0.5)
    };
    let g = |x: f64| {
        let s = format!("{:.4e}", x);
        let v: f64 = s.parse().unwrap_or(x);
        if v != 0.0 && (v.abs() >= 1e6 || v.abs() < 1e-3) {
            s
        } else {
            format!("{v}")
        }
    };
    let what = if let Some(t) = otsu {
        format!(
            "no background peak; Otsu threshold {} ({:.1}% of the voxels below it)",
            g(data(lo + w * t as f64)),
            100.0 * h[..t].iter().sum::<u64>() as f64 / n as f64
        )
    } else if background {
        format!(
            "background peak at {} ({:.1}% of the voxels)",
            g(data(peak_stored)),
            100.0 * pc as f64 / n as f64
        )
    } else {
        "no background peak".to_string()
    };
    Some((
        pts,
        b - a,
        0.5 * (a + b),
        format!(
            "automatic TF: {what}; opacity 0 -> 0.7 over {} .. {} ({}); set [transfer_function] or --tf to choose another",
            g(a),
            g(b),
            if otsu.is_some() {
                "the threshold to the 99.5th percentile above it"
            } else {
                "2nd-99.5th percentiles of the other voxels"
            }
        ),
    ))
}

/// Otsu's threshold of a histogram: the first bin of the upper class that
/// maximizes the between-class variance; `None` for fewer than two
/// occupied bins.
fn otsu(h: &[u64]) -> Option<usize> {
    let n: f64 = h.iter().map(|&c| c as f64).sum();
    let sum: f64 = h
        .iter()
        .enumerate()
        .map(|(i, &c)| i as f64 * c as f64)
        .sum();
    let (mut w0, mut s0) = (0f64, 0f64);
    let mut best = (0f64, None);
    for (t, &c) in h.iter().enumerate().take(h.len() - 1) {
        w0 += c as f64;
        s0 += t as f64 * c as f64;
        let w1 = n - w0;
        if w0 == 0.0 || w1 == 0.0 {
            continue;
        }
        let d = s0 / w0 - (sum - s0) / w1;
        let v = w0 * w1 * d * d;
        if v > best.0 {
            best = (v, Some(t + 1));
        }
    }
    best.1
}

pub(crate) fn build(
    t: &TfSection,
    cx: &Ctx,
    resolve: &dyn Fn(&str) -> Result<PathBuf>,
    volume: &Volume,
    value_map: ValueMap,
) -> Result<(TransferFunction, Option<String>)> {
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
    let auto_wanted = t.preset.as_deref() == Some("auto") || count == 0;
    // A generated signed distance field says what it is: its surface is
    // the zero level, which the sdf-shell preset shows (the histogram rule
    // would make the far outside the densest material, a solid block).
    let sdf = volume.analytic.as_ref().filter(|g| {
        matches!(
            g.kind,
            crate::volume::GeneratedKind::Sphere { .. }
                | crate::volume::GeneratedKind::Torus { .. }
        )
    });
    if let (true, Some(g)) = (auto_wanted, sdf) {
        let (pts, w0, l0) = TransferFunction::preset("sdf-shell", phys_range).unwrap();
        let (w, l) = wl.unwrap_or((w0, l0));
        let tf = TransferFunction::windowed(&pts, w, l)
            .map_err(|e| cx.err("transfer_function", "preset", e))?;
        return Ok((
            tf,
            Some(format!(
                "automatic TF: a signed distance field (generated {}): the sdf-shell preset, an opaque shell at distance 0; set [transfer_function] or --tf to choose another",
                g.kind.name()
            )),
        ));
    }
    if auto_wanted {
        let (pts, w0, l0, what) = match auto(volume, value_map, phys_range) {
            Some((p, w, l, what)) => (p, w, l, Some(what)),
            None => {
                let (p, w, l) = TransferFunction::preset("grayscale", phys_range).unwrap();
                (p, w, l, None)
            }
        };
        let (w, l) = wl.unwrap_or((w0, l0));
        let tf = TransferFunction::windowed(&pts, w, l)
            .map_err(|e| cx.err("transfer_function", "preset", e))?;
        return Ok((tf, what));
    }
    let tf = if let Some(p) = &t.preset {
        let (pts, w0, l0) = TransferFunction::preset(p, phys_range).ok_or_else(|| {
            cx.err(
                "transfer_function",
                "preset",
                format!(
                    "unknown preset '{p}' (known: auto, {})",
                    crate::tf::PRESETS.join(", ")
                ),
            )
        })?;
        let (w, l) = wl.unwrap_or((w0, l0));
        TransferFunction::windowed(&pts, w, l)
            .map_err(|e| cx.err("transfer_function", "window", e))?
    } else if let Some(points) = &t.points {
        if let Some((i, p)) = points.iter().enumerate().find(|(_, p)| p.len() != 5) {
            return Err(cx.err(
                "transfer_function",
                "points",
                format!(
                    "point {}: {} numbers; a control point is [value, r, g, b, opacity]",
                    i + 1,
                    p.len()
                ),
            ));
        }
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
                        value: if hi > lo {
                            (p.value - lo) / (hi - lo)
                        } else {
                            0.5
                        },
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

    Ok((tf, None))
}
