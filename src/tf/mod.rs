//! 1D transfer functions: piecewise-linear colour + opacity over the data
//! value, CT presets in Hounsfield units with window/level, ParaView JSON
//! colour maps, the opacity correction for the step size, and the
//! pre-integrated table [Engel et al. 2001].
//!
//! Optical model (shared with the GPU and the CPU reference): a TF opacity
//! `a` is the opacity of a slab `opacity_unit` world units thick, so the
//! extinction is tau = -ln(1 - a) / unit and a segment of length h has
//! alpha = 1 - (1 - a)^(h / unit). Emission is colour * extinction
//! (associated colour): a point sample contributes `colour * alpha`.

use std::path::Path;

/// One control point: data value, colour (linear RGB in [0, 1]), opacity.
/// Narrowest TF domain relative to its magnitude that the GPU's f32 table
/// lookup resolves to better than 1 % (`TransferFunction::new`).
pub const MIN_RELATIVE_WIDTH: f64 = 1e-5;

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ControlPoint {
    pub value: f64,
    pub color: [f64; 3],
    pub opacity: f64,
}

/// A piecewise-linear 1D transfer function; constant beyond its end points.
#[derive(Clone, Debug, PartialEq)]
pub struct TransferFunction {
    pub points: Vec<ControlPoint>,
}

/// Largest opacity used in the extinction formulas: `a = 1` is an infinite
/// extinction; 1 - 1e-6 keeps tau finite (tau * unit = 13.8) and is opaque
/// to well below 8-bit precision within one unit.
pub const MAX_OPACITY: f64 = 1.0 - 1e-6;

/// Opacity of a segment of length `step` for TF opacity `a` per `unit`.
pub fn correct_opacity(a: f64, step: f64, unit: f64) -> f64 {
    let a = a.clamp(0.0, 1.0);
    if a >= 1.0 {
        return 1.0;
    }
    1.0 - (1.0 - a).powf(step / unit)
}

/// Extinction coefficient (per world unit) for TF opacity `a` per `unit`.
pub fn extinction(a: f64, unit: f64) -> f64 {
    -(1.0 - a.clamp(0.0, MAX_OPACITY)).ln() / unit
}

/// The names `preset` accepts.
pub const PRESETS: &[&str] = &[
    "ct-bone",
    "ct-soft-tissue",
    "ct-lung",
    "ct-skin",
    "grayscale",
    "hot",
    "sdf-shell",
];

impl TransferFunction {
    /// The largest opacity over the data range [lo, hi]: at its ends and
    /// at every control point inside (the TF is piecewise linear).
    pub fn max_opacity(&self, lo: f64, hi: f64) -> f64 {
        let mut m = self.eval(lo).1.max(self.eval(hi).1);
        for p in &self.points {
            if p.value > lo && p.value < hi {
                m = m.max(p.opacity);
            }
        }
        m
    }

    pub fn new(mut points: Vec<ControlPoint>) -> Result<Self, String> {
        if points.is_empty() {
            return Err("a transfer function needs at least one control point".into());
        }
        for p in &points {
            if !p.value.is_finite() {
                return Err(format!("control point value {} is not finite", p.value));
            }
            for c in p.color {
                if !(0.0..=1e6).contains(&c) || !c.is_finite() {
                    return Err(format!(
                        "control point at {}: colour component {c} must be in [0, 1e6]",
                        p.value
                    ));
                }
            }
            if !(0.0..=1.0).contains(&p.opacity) {
                return Err(format!(
                    "control point at {}: opacity {} must be in [0, 1]",
                    p.value, p.opacity
                ));
            }
        }
        points.sort_by(|a, b| a.value.partial_cmp(&b.value).unwrap());
        let (lo, hi) = (points[0].value, points[points.len() - 1].value);
        // The GPU maps data values to table coordinates in f32: (v - lo) /
        // (hi - lo) carries an error of ~6e-8 |v| / (hi - lo) of the table,
        // so a domain narrower than MIN_RELATIVE_WIDTH of its magnitude
        // would be resolved worse than 1 % (1e-5 -> 0.6 %).
        let width = hi - lo;
        let magnitude = lo.abs().max(hi.abs());
        if width > 0.0 && width < MIN_RELATIVE_WIDTH * magnitude {
            return Err(format!(
                "control points span [{lo}, {hi}], narrower than {MIN_RELATIVE_WIDTH:e} of their magnitude: the GPU's f32 table lookup cannot resolve it (widen the points or rescale the data with slope/intercept)"
            ));
        }
        Ok(Self { points })
    }

    /// Points given at normalized positions x in [0, 1] of the window
    /// [level - window/2, level + window/2].
    pub fn windowed(norm: &[ControlPoint], window: f64, level: f64) -> Result<Self, String> {
        if !(window > 0.0) || !window.is_finite() || !level.is_finite() {
            return Err(format!(
                "window {window} must be positive and level {level} finite"
            ));
        }
        Self::new(
            norm.iter()
                .map(|p| ControlPoint {
                    value: level - 0.5 * window + p.value * window,
                    ..*p
                })
                .collect(),
        )
    }

    /// A preset: control points in normalized window coordinates and the
    /// default (window, level). CT presets are in Hounsfield units; the
    /// others default to the volume's value range.
    pub fn preset(name: &str, range: (f64, f64)) -> Option<(Vec<ControlPoint>, f64, f64)> {
        let cp = |x: f64, r: f64, g: f64, b: f64, a: f64| ControlPoint {
            value: x,
            color: [r, g, b],
            opacity: a,
        };
        // The volume's range; for a constant volume (a 1x1x1 one, say) a
        // window around its value wide enough for the f32 lookup
        // (MIN_RELATIVE_WIDTH), so the value sits mid-window and shows.
        let mid = 0.5 * (range.0 + range.1);
        let full = ((range.1 - range.0).max(mid.abs() * 1e-3).max(1e-6), mid);
        Some(match name {
            // Window [-200, 1800] HU: soft tissue transparent, bone opaque white.
            "ct-bone" => (
                vec![
                    cp(0.0, 0.0, 0.0, 0.0, 0.0),
                    cp(0.175, 0.55, 0.25, 0.15, 0.0),
                    cp(0.25, 0.9, 0.82, 0.7, 0.25),
                    cp(0.6, 1.0, 0.97, 0.92, 0.8),
                    cp(1.0, 1.0, 1.0, 1.0, 0.95),
                ],
                2000.0,
                800.0,
            ),
            // Window [-400, 600] HU: fat/muscle translucent red, bone white.
            "ct-soft-tissue" => (
                vec![
                    cp(0.0, 0.0, 0.0, 0.0, 0.0),
                    cp(0.25, 0.7, 0.35, 0.25, 0.0),
                    cp(0.42, 0.85, 0.45, 0.35, 0.08),
                    cp(0.48, 0.9, 0.55, 0.45, 0.15),
                    cp(0.75, 1.0, 0.95, 0.85, 0.6),
                    cp(1.0, 1.0, 1.0, 1.0, 0.9),
                ],
                1000.0,
                100.0,
            ),
            // Window [-1000, 0] HU: airways and lung parenchyma.
            "ct-lung" => (
                vec![
                    cp(0.0, 0.0, 0.0, 0.0, 0.0),
                    cp(0.1, 0.3, 0.5, 0.9, 0.0),
                    cp(0.3, 0.6, 0.8, 1.0, 0.05),
                    cp(0.6, 0.9, 0.6, 0.5, 0.02),
                    cp(1.0, 1.0, 0.9, 0.8, 0.0),
                ],
                1000.0,
                -500.0,
            ),
            // Window [-600, 400] HU: the skin surface.
            "ct-skin" => (
                vec![
                    cp(0.0, 0.0, 0.0, 0.0, 0.0),
                    cp(0.45, 0.9, 0.7, 0.6, 0.0),
                    cp(0.52, 0.95, 0.75, 0.65, 0.6),
                    cp(1.0, 1.0, 1.0, 1.0, 0.9),
                ],
                1000.0,
                -100.0,
            ),
            "grayscale" => (
                vec![cp(0.0, 0.0, 0.0, 0.0, 0.0), cp(1.0, 1.0, 1.0, 1.0, 0.5)],
                full.0,
                full.1,
            ),
            "hot" => (
                vec![
                    cp(0.0, 0.0, 0.0, 0.0, 0.0),
                    cp(0.1, 0.2, 0.0, 0.0, 0.0),
                    cp(0.4, 0.9, 0.2, 0.0, 0.1),
                    cp(0.7, 1.0, 0.8, 0.1, 0.3),
                    cp(1.0, 1.0, 1.0, 0.9, 0.6),
                ],
                full.0,
                full.1,
            ),
            // A thin opaque shell at the zero level of a signed distance
            // field in normalized units: window [-0.1, 0.1].
            "sdf-shell" => (
                vec![
                    cp(0.0, 0.9, 0.6, 0.3, 0.0),
                    cp(0.4, 0.9, 0.6, 0.3, 0.0),
                    cp(0.5, 0.95, 0.75, 0.4, 0.8),
                    cp(0.6, 0.9, 0.6, 0.3, 0.0),
                    cp(1.0, 0.9, 0.6, 0.3, 0.0),
                ],
                0.2,
                0.0,
            ),
            _ => return None,
        })
    }

    /// Reads a ParaView colour-map JSON (an array of presets, or one): colour
    /// from `RGBPoints` (x r g b ...), opacity from `Points` (x o mid sharp
    /// ...) when present, otherwise a 0 -> `default_opacity` ramp over the
    /// colour map's range. `name` picks a preset from an array.
    pub fn from_paraview_json(
        path: &Path,
        name: Option<&str>,
        default_opacity: f64,
    ) -> Result<Self, String> {
        let text = crate::volume::read_text_bounded(path, 64 << 20).map_err(|e| e.to_string())?;
        let json: serde_json::Value = serde_json::from_str(&text)
            .map_err(|e| format!("{}: not valid JSON: {e}", path.display()))?;
        let entries: Vec<&serde_json::Value> = match &json {
            serde_json::Value::Array(a) => a.iter().collect(),
            v => vec![v],
        };
        let entry = match name {
            Some(n) => entries
                .iter()
                .find(|e| e.get("Name").and_then(|v| v.as_str()) == Some(n))
                .copied()
                .ok_or_else(|| format!("{}: no colour map named '{n}'", path.display()))?,
            None => entries
                .iter()
                .find(|e| e.get("RGBPoints").is_some())
                .copied()
                .ok_or_else(|| {
                    format!(
                        "{}: no entry with RGBPoints (not a ParaView colour map)",
                        path.display()
                    )
                })?,
        };
        let nums = |key: &str| -> Result<Option<Vec<f64>>, String> {
            match entry.get(key) {
                None => Ok(None),
                Some(serde_json::Value::Array(a)) => a
                    .iter()
                    .map(|v| {
                        v.as_f64()
                            .ok_or_else(|| format!("{}: {key} holds a non-number", path.display()))
                    })
                    .collect::<Result<Vec<_>, _>>()
                    .map(Some),
                Some(_) => Err(format!("{}: {key} is not an array", path.display())),
            }
        };
        let rgb =
            nums("RGBPoints")?.ok_or_else(|| format!("{}: missing RGBPoints", path.display()))?;
        if rgb.len() < 4 || rgb.len() % 4 != 0 {
            return Err(format!(
                "{}: RGBPoints must hold x r g b quadruples ({} numbers)",
                path.display(),
                rgb.len()
            ));
        }
        let mut colors: Vec<(f64, [f64; 3])> =
            rgb.chunks(4).map(|c| (c[0], [c[1], c[2], c[3]])).collect();
        // The same rules as a scene's control points, checked on the map's
        // own points (before interpolation merges them).
        for (x, c) in &colors {
            if !x.is_finite() || c.iter().any(|v| !(0.0..=1e6).contains(v)) {
                return Err(format!(
                    "{}: RGBPoints at {x}: colour {c:?} must be finite, in [0, 1e6]",
                    path.display()
                ));
            }
        }
        // In x order, as ParaView's transfer functions keep their points
        // (a map written from high to low reads the same; a stable sort
        // keeps the order of equal x, a step).
        colors.sort_by(|a, b| a.0.total_cmp(&b.0));
        let (x0, x1) = (colors[0].0, colors[colors.len() - 1].0);
        let mut opac: Vec<(f64, f64)> = match nums("Points")? {
            Some(p) if p.len() >= 4 && p.len() % 4 == 0 => {
                p.chunks(4).map(|c| (c[0], c[1])).collect()
            }
            Some(p) if p.len() >= 2 && p.len() % 2 == 0 => {
                p.chunks(2).map(|c| (c[0], c[1])).collect()
            }
            Some(_) => {
                return Err(format!(
                    "{}: Points must hold x o mid sharp quadruples",
                    path.display()
                ))
            }
            None => vec![(x0, 0.0), (x1, default_opacity)],
        };
        for &(x, o) in &opac {
            if !x.is_finite() || !(0.0..=1.0).contains(&o) {
                return Err(format!(
                    "{}: Points at {x}: opacity {o} must be in [0, 1]",
                    path.display()
                ));
            }
        }
        opac.sort_by(|a, b| a.0.total_cmp(&b.0));
        let lerp_c = |x: f64| -> [f64; 3] { lerp_table(&colors, x) };
        let lerp_o = |x: f64| -> f64 {
            lerp_table(
                &opac
                    .iter()
                    .map(|&(x, o)| (x, [o, 0.0, 0.0]))
                    .collect::<Vec<_>>(),
                x,
            )[0]
        };
        let mut xs: Vec<f64> = colors
            .iter()
            .map(|c| c.0)
            .chain(opac.iter().map(|o| o.0))
            .collect();
        xs.sort_by(|a, b| a.partial_cmp(b).unwrap());
        xs.dedup();
        Self::new(
            xs.into_iter()
                .map(|x| ControlPoint {
                    value: x,
                    color: lerp_c(x),
                    // Interpolated from values in [0, 1]: the clamp only
                    // removes rounding.
                    opacity: lerp_o(x).clamp(0.0, 1.0),
                })
                .collect(),
        )
        .map_err(|e| format!("{}: {e}", path.display()))
    }

    /// Colour and opacity at data value v (piecewise linear, clamped).
    pub fn eval(&self, v: f64) -> ([f64; 3], f64) {
        let p = &self.points;
        if v <= p[0].value {
            return (p[0].color, p[0].opacity);
        }
        let last = p[p.len() - 1];
        if v >= last.value {
            return (last.color, last.opacity);
        }
        let i = p.partition_point(|c| c.value <= v);
        let (a, b) = (p[i - 1], p[i]);
        let t = if b.value > a.value {
            (v - a.value) / (b.value - a.value)
        } else {
            1.0
        };
        (
            [
                a.color[0] + t * (b.color[0] - a.color[0]),
                a.color[1] + t * (b.color[1] - a.color[1]),
                a.color[2] + t * (b.color[2] - a.color[2]),
            ],
            a.opacity + t * (b.opacity - a.opacity),
        )
    }

    /// The value range the control points span.
    pub fn domain(&self) -> (f64, f64) {
        let lo = self.points[0].value;
        let hi = self.points[self.points.len() - 1].value;
        if hi > lo {
            (lo, hi)
        } else {
            (lo - 0.5, lo + 0.5)
        }
    }

    /// Uniform table of `n` entries over `domain` (entry i at
    /// lo + i (hi - lo) / (n - 1)), RGBA with A the TF opacity.
    pub fn table(&self, n: usize, domain: (f64, f64)) -> Vec<[f32; 4]> {
        (0..n)
            .map(|i| {
                let v = domain.0 + (domain.1 - domain.0) * i as f64 / (n - 1) as f64;
                let (c, a) = self.eval(v);
                [c[0] as f32, c[1] as f32, c[2] as f32, a as f32]
            })
            .collect()
    }

    /// Pre-integrated table [Engel et al. 2001] for segments of length
    /// `step`: entry (front i, back j) on an n x n grid over `domain` holds
    /// the associated colour and alpha of a segment along which the value
    /// goes linearly from s_i to s_j, integrated with `sub` midpoint
    /// sub-steps of the same optical model (alpha_k = 1 - exp(-tau h/sub),
    /// C += T c alpha_k). Row-major by back value: index = j * n + i.
    pub fn preintegrated(
        &self,
        n: usize,
        domain: (f64, f64),
        step: f64,
        unit: f64,
        sub: usize,
    ) -> Vec<[f32; 4]> {
        let h = step / sub as f64;
        let mut out = vec![[0f32; 4]; n * n];
        let val = |i: usize| domain.0 + (domain.1 - domain.0) * i as f64 / (n - 1) as f64;
        for j in 0..n {
            for i in 0..n {
                let (sf, sb) = (val(i), val(j));
                let mut c = [0f64; 3];
                let mut t = 1.0f64;
                for k in 0..sub {
                    let s = sf + (sb - sf) * (k as f64 + 0.5) / sub as f64;
                    let (col, a) = self.eval(s);
                    let alpha = 1.0 - (-extinction(a, unit) * h).exp();
                    let alpha = if a >= 1.0 { 1.0 } else { alpha };
                    for ch in 0..3 {
                        c[ch] += t * col[ch] * alpha;
                    }
                    t *= 1.0 - alpha;
                }
                out[j * n + i] = [c[0] as f32, c[1] as f32, c[2] as f32, (1.0 - t) as f32];
            }
        }
        out
    }
}

fn lerp_table(t: &[(f64, [f64; 3])], x: f64) -> [f64; 3] {
    if x <= t[0].0 {
        return t[0].1;
    }
    if x >= t[t.len() - 1].0 {
        return t[t.len() - 1].1;
    }
    let i = t.partition_point(|p| p.0 <= x);
    let (a, b) = (t[i - 1], t[i]);
    let f = if b.0 > a.0 {
        (x - a.0) / (b.0 - a.0)
    } else {
        1.0
    };
    [
        a.1[0] + f * (b.1[0] - a.1[0]),
        a.1[1] + f * (b.1[1] - a.1[1]),
        a.1[2] + f * (b.1[2] - a.1[2]),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn opacity_correction_composes() {
        // Two half steps must equal one full step: 1-(1-a)^(1/2) twice.
        let a = 0.3;
        let half = correct_opacity(a, 0.5, 1.0);
        let two = 1.0 - (1.0 - half) * (1.0 - half);
        assert!((two - a).abs() < 1e-12);
        assert!((correct_opacity(a, 1.0, 1.0) - a).abs() < 1e-15);
    }

    #[test]
    fn eval_is_piecewise_linear_and_clamped() {
        let tf = TransferFunction::new(vec![
            ControlPoint {
                value: 0.0,
                color: [0.0; 3],
                opacity: 0.0,
            },
            ControlPoint {
                value: 10.0,
                color: [1.0; 3],
                opacity: 1.0,
            },
        ])
        .unwrap();
        assert_eq!(tf.eval(-5.0).1, 0.0);
        assert_eq!(tf.eval(15.0).1, 1.0);
        assert!((tf.eval(2.5).1 - 0.25).abs() < 1e-15);
    }

    #[test]
    fn preintegrated_constant_segment_matches_closed_form() {
        // For sf == sb the segment is homogeneous: alpha = 1-(1-a)^(h/unit),
        // colour = c * alpha exactly, whatever the sub-step count.
        let tf = TransferFunction::new(vec![
            ControlPoint {
                value: 0.0,
                color: [0.5, 0.2, 0.1],
                opacity: 0.4,
            },
            ControlPoint {
                value: 1.0,
                color: [0.5, 0.2, 0.1],
                opacity: 0.4,
            },
        ])
        .unwrap();
        let t = tf.preintegrated(8, (0.0, 1.0), 2.0, 1.0, 16);
        let alpha = correct_opacity(0.4, 2.0, 1.0);
        let e = t[3 * 8 + 3];
        assert!((e[3] as f64 - alpha).abs() < 1e-6);
        assert!((e[0] as f64 - 0.5 * alpha).abs() < 1e-6);
    }
}
