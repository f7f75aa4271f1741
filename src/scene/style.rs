//! The `[style]` table: illustrative styles (`src/model/illustrate.rs`):
//! for deferred isosurfaces a curvature colour map, a 2D curvature TF,
//! tone shading, contours and a lit sphere map; for DVR and hybrid frames
//! a lit sphere map or a style TF, with style contours.

use super::Ctx;
use crate::model::illustrate::{
    ContourMode, Contours, CurvatureFlow, CurvatureMap, CurvatureMeasure, CurvatureRegion,
    CurvatureTf, SphereMap, Style, StyleTf, ToneShading, CURVATURE_TABLE,
};
use anyhow::{bail, Result};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

#[derive(Debug, Default, Deserialize, Serialize, Clone)]
#[serde(deny_unknown_fields)]
pub struct StyleSection {
    pub curvature_map: Option<CurvatureMeasure>,
    pub curvature_range: Option<[f64; 2]>,
    pub curvature_colormap: Option<String>,
    pub curvature_tf: Option<String>,
    pub curvature_tf_range: Option<f64>,
    pub curvature_tf_regions: Option<Vec<RegionSection>>,
    pub sphere_map: Option<String>,
    pub tone: Option<bool>,
    pub tone_warm: Option<[f64; 3]>,
    pub tone_cool: Option<[f64; 3]>,
    pub tone_alpha: Option<f64>,
    pub tone_beta: Option<f64>,
    pub contours: Option<String>,
    pub contour_thickness: Option<f64>,
    pub contour_threshold: Option<f64>,
    pub contour_color: Option<[f64; 3]>,
    pub curvature_flow: Option<String>,
    pub flow_blend: Option<f64>,
    pub flow_length: Option<f64>,
    pub flow_contrast: Option<f64>,
    pub flow_iterations: Option<usize>,
    pub style_tf: Option<Vec<StyleNodeSection>>,
    pub style_gradient: Option<f64>,
    pub style_contours: Option<bool>,
}

/// One rectangle of `curvature_tf_regions` (per world unit).
#[derive(Debug, Default, Deserialize, Serialize, Clone)]
#[serde(deny_unknown_fields)]
pub struct RegionSection {
    pub k1: [f64; 2],
    pub k2: [f64; 2],
    pub color: [f64; 3],
    pub opacity: Option<f64>,
}

/// One node of `style_tf`: a data value and the style (sphere map) there.
#[derive(Debug, Default, Deserialize, Serialize, Clone)]
#[serde(deny_unknown_fields)]
pub struct StyleNodeSection {
    pub value: f64,
    pub style: String,
}

/// The default range of a measure: +-1/4 per voxel of the smallest
/// spacing `h` (a radius of 4 voxels at the ends) for k1, k2 and the mean,
/// its square for the Gaussian, [0, 1/4] per voxel for the curvedness,
/// [-1, 1] for the shape index.
pub fn default_range(m: CurvatureMeasure, h: f64) -> (f64, f64) {
    let k = 0.25 / h;
    match m {
        CurvatureMeasure::K1 | CurvatureMeasure::K2 | CurvatureMeasure::Mean => (-k, k),
        CurvatureMeasure::Gaussian => (-k * k, k * k),
        CurvatureMeasure::Curvedness => (0.0, k),
        CurvatureMeasure::ShapeIndex => (-1.0, 1.0),
    }
}

/// A colour map by name (`coolwarm`, `grayscale`, `hot`) or a ParaView
/// JSON file (its colours over its own range), as `CURVATURE_TABLE`
/// entries.
pub fn colormap(
    name: &str,
    resolve: &dyn Fn(&str) -> Result<PathBuf>,
) -> Result<Vec<[f64; 3]>, String> {
    if let Some(t) = CurvatureMap::builtin(name) {
        return Ok(t);
    }
    if !name.ends_with(".json") {
        return Err(format!(
            "'{name}' is no colour map: coolwarm, grayscale, hot or a ParaView .json file"
        ));
    }
    let path = resolve(name).map_err(|e| e.to_string())?;
    let tf = crate::tf::TransferFunction::from_paraview_json(Path::new(&path), None, 1.0)?;
    let (lo, hi) = tf.domain();
    Ok((0..CURVATURE_TABLE)
        .map(|k| {
            tf.eval(lo + (hi - lo) * k as f64 / (CURVATURE_TABLE - 1) as f64)
                .0
        })
        .collect())
}

/// A 2D curvature TF by preset (`ridges`, `valleys`, `ridges-valleys`) or
/// from a PNG (x from k1 = -K at the
/// left to +K at the right, y from k2 = -K at the bottom to +K at the
/// top; sRGB colours to linear, alpha as stored; at most 1024 a side).
pub fn curvature_tf(
    name: &str,
    range: f64,
    resolve: &dyn Fn(&str) -> Result<PathBuf>,
) -> Result<CurvatureTf, String> {
    if let Some(t) = CurvatureTf::preset(name, range) {
        return Ok(t);
    }
    let lower = name.to_ascii_lowercase();
    if !lower.ends_with(".png") {
        return Err(format!(
            "'{name}' is no curvature TF: ridges, valleys, ridges-valleys or an image (.png)"
        ));
    }
    let (img, path) = read_image(name, resolve)?;
    let (w, h) = img.dimensions();
    if w < 2 || h < 2 || w > 1024 || h > 1024 {
        return Err(format!(
            "{}: {w}x{h} pixels: a curvature TF image needs 2 to 1024 pixels a side",
            path.display()
        ));
    }
    let mut table = Vec::with_capacity((w * h) as usize);
    for y in 0..h {
        for x in 0..w {
            // Row 0 of the table is k2 = -K: the image's bottom row.
            let p = img.get_pixel(x, h - 1 - y).0;
            table.push([
                srgb_linear(p[0]),
                srgb_linear(p[1]),
                srgb_linear(p[2]),
                p[3] as f64 / 255.0,
            ]);
        }
    }
    Ok(CurvatureTf {
        range,
        width: w as usize,
        height: h as usize,
        table,
        source: path.display().to_string(),
        regions: Vec::new(),
    })
}

/// A lit sphere map by name (`clay`, `metal`, `toon`) or from a square
/// PNG (8 to 2048 pixels a side, sRGB; the inscribed disc is the
/// sphere: what lies outside it is read only at grazing normals).
pub fn sphere_map(
    name: &str,
    resolve: &dyn Fn(&str) -> Result<PathBuf>,
) -> Result<SphereMap, String> {
    if let Some(m) = SphereMap::builtin(name) {
        return Ok(m);
    }
    let lower = name.to_ascii_lowercase();
    if !lower.ends_with(".png") {
        return Err(format!(
            "'{name}' is no sphere map: clay, metal, toon or an image (.png)"
        ));
    }
    let (img, path) = read_image(name, resolve)?;
    let (w, h) = img.dimensions();
    if w != h {
        return Err(format!(
            "{}: {w}x{h} pixels: a lit sphere map is square (the sphere's disc inscribed)",
            path.display()
        ));
    }
    if !(8..=2048).contains(&w) {
        return Err(format!(
            "{}: {w}x{h} pixels: a lit sphere map needs 8 to 2048 pixels a side",
            path.display()
        ));
    }
    let table = img
        .pixels()
        .map(|p| {
            [
                srgb_linear(p.0[0]),
                srgb_linear(p.0[1]),
                srgb_linear(p.0[2]),
            ]
        })
        .collect();
    Ok(SphereMap {
        size: w as usize,
        table,
        source: path.display().to_string(),
    })
}

/// An sRGB 8-bit component as linear.
fn srgb_linear(c: u8) -> f64 {
    let s = c as f64 / 255.0;
    if s <= 0.04045 {
        s / 12.92
    } else {
        ((s + 0.055) / 1.055).powf(2.4)
    }
}

/// The PNG `name` resolves to, as RGBA8, or an error naming the file.
fn read_image(
    name: &str,
    resolve: &dyn Fn(&str) -> Result<PathBuf>,
) -> Result<(image::RgbaImage, PathBuf), String> {
    let path = resolve(name).map_err(|e| e.to_string())?;
    let img = image::open(&path)
        .map_err(|e| format!("{}: cannot be read as an image: {e}", path.display()))?
        .to_rgba8();
    Ok((img, path))
}

fn color3(c: [f64; 3]) -> bool {
    c.iter().all(|x| x.is_finite() && *x >= 0.0)
}

/// `build` for the command line: errors name the option, paths are
/// relative to the working directory.
pub fn build_command_line(t: &StyleSection, h: f64) -> Result<Style> {
    let cx = Ctx {
        name: "command line",
        text: "",
        synthetic: true,
        patched: Vec::new(),
    };
    let resolve = |p: &str| -> Result<PathBuf> { Ok(PathBuf::from(p)) };
    build(t, &cx, &resolve, h)
}

pub(crate) fn build(
    t: &StyleSection,
    cx: &Ctx,
    resolve: &dyn Fn(&str) -> Result<PathBuf>,
    h: f64,
) -> Result<Style> {
    let mut st = Style {
        curvature_map: curvature_map_of(t, cx, resolve, h)?,
        curvature_tf: curvature_tf_of(t, cx, resolve, h)?,
        sphere_map: t
            .sphere_map
            .as_ref()
            .map(|name| sphere_map(name, resolve).map_err(|e| cx.err("style", "sphere_map", e)))
            .transpose()?,
        tone: tone_of(t, cx)?,
        contours: contours_of(t, cx)?,
        curvature_flow: flow_of(t, cx)?,
        style_tf: style_tf_of(t, cx, resolve)?,
        ..Style::default()
    };
    if let Some(g) = t.style_gradient {
        if !(g.is_finite() && g > 0.0) {
            bail!(cx.err(
                "style",
                "style_gradient",
                format!("{g} must be finite and > 0 (data units per voxel)")
            ));
        }
        st.style_gradient = Some(g);
    }
    if t.style_contours == Some(true) {
        if st.style_tf.is_none() && st.sphere_map.is_none() {
            bail!(cx.err(
                "style",
                "style_contours",
                "needs style_tf or sphere_map (the contours push the lit-sphere lookup out)"
            ));
        }
        st.style_contours = Some(contour_thickness(t, cx)?);
    }
    Ok(st)
}

/// `curvature_map`, `curvature_range` and `curvature_colormap`.
fn curvature_map_of(
    t: &StyleSection,
    cx: &Ctx,
    resolve: &dyn Fn(&str) -> Result<PathBuf>,
    h: f64,
) -> Result<Option<CurvatureMap>> {
    let Some(m) = t.curvature_map else {
        if t.curvature_range.is_some() || t.curvature_colormap.is_some() {
            let key = if t.curvature_range.is_some() {
                "curvature_range"
            } else {
                "curvature_colormap"
            };
            bail!(cx.err(
                "style",
                key,
                "needs curvature_map (k1, k2, mean, gaussian, curvedness, shape-index)"
            ));
        }
        return Ok(None);
    };
    {
        let range = match t.curvature_range {
            Some([a, b]) => {
                if !(a.is_finite() && b.is_finite() && a < b) {
                    bail!(cx.err(
                        "style",
                        "curvature_range",
                        format!("[{a}, {b}] must be finite with min < max")
                    ));
                }
                (a, b)
            }
            None => default_range(m, h),
        };
        let name = t.curvature_colormap.as_deref().unwrap_or("coolwarm");
        let table =
            colormap(name, resolve).map_err(|e| cx.err("style", "curvature_colormap", e))?;
        Ok(Some(CurvatureMap {
            measure: m,
            range,
            table,
            // A file by its resolved path (the scene written back reads
            // the same file from anywhere), a built-in map by name.
            source: match CurvatureMap::builtin(name) {
                Some(_) => name.to_string(),
                None => resolve(name)?.display().to_string(),
            },
        }))
    }
}

/// `curvature_tf`, `curvature_tf_regions` and `curvature_tf_range`.
fn curvature_tf_of(
    t: &StyleSection,
    cx: &Ctx,
    resolve: &dyn Fn(&str) -> Result<PathBuf>,
    h: f64,
) -> Result<Option<CurvatureTf>> {
    if let (Some(_), Some(_)) = (&t.curvature_tf, &t.curvature_tf_regions) {
        bail!(cx.err(
            "style",
            "curvature_tf_regions",
            "give curvature_tf or curvature_tf_regions, not both"
        ));
    }
    if let Some(regions) = &t.curvature_tf_regions {
        let k = t.curvature_tf_range.unwrap_or(0.25 / h);
        if !(k.is_finite() && k > 0.0) {
            bail!(cx.err(
                "style",
                "curvature_tf_range",
                format!("{k} must be finite and > 0 (per world unit)")
            ));
        }
        let mut rs = Vec::with_capacity(regions.len());
        for (i, r) in regions.iter().enumerate() {
            let ok_range = |a: [f64; 2]| a[0].is_finite() && a[1].is_finite() && a[0] <= a[1];
            let opacity = r.opacity.unwrap_or(1.0);
            let bad = if !ok_range(r.k1) {
                Some(format!(
                    "k1 [{}, {}] must be finite with min <= max",
                    r.k1[0], r.k1[1]
                ))
            } else if !ok_range(r.k2) {
                Some(format!(
                    "k2 [{}, {}] must be finite with min <= max",
                    r.k2[0], r.k2[1]
                ))
            } else if !color3(r.color) {
                Some("color components must be finite and >= 0".to_string())
            } else if !(0.0..=1.0).contains(&opacity) {
                Some(format!("opacity {opacity} must be in [0, 1]"))
            } else {
                None
            };
            if let Some(e) = bad {
                bail!(cx.err(
                    "style",
                    "curvature_tf_regions",
                    format!("region {}: {e}", i + 1)
                ));
            }
            rs.push(CurvatureRegion {
                k1: (r.k1[0], r.k1[1]),
                k2: (r.k2[0], r.k2[1]),
                color: r.color,
                opacity,
            });
        }
        return Ok(Some(CurvatureTf::from_regions(&rs, k)));
    } else if let Some(name) = &t.curvature_tf {
        let k = t.curvature_tf_range.unwrap_or(0.25 / h);
        if !(k.is_finite() && k > 0.0) {
            bail!(cx.err(
                "style",
                "curvature_tf_range",
                format!("{k} must be finite and > 0 (per world unit)")
            ));
        }
        return Ok(Some(
            curvature_tf(name, k, resolve).map_err(|e| cx.err("style", "curvature_tf", e))?,
        ));
    } else if t.curvature_tf_range.is_some() {
        bail!(cx.err(
            "style",
            "curvature_tf_range",
            "needs curvature_tf (ridges, valleys, ridges-valleys or an image)"
        ));
    }
    Ok(None)
}

/// `tone` and its colours and weights (tone shading, on when any is given).
fn tone_of(t: &StyleSection, cx: &Ctx) -> Result<Option<ToneShading>> {
    let tone_keys = t.tone_warm.is_some()
        || t.tone_cool.is_some()
        || t.tone_alpha.is_some()
        || t.tone_beta.is_some();
    if !t.tone.unwrap_or(tone_keys) {
        return Ok(None);
    }
    {
        let d = ToneShading::default();
        let tone = ToneShading {
            warm: t.tone_warm.unwrap_or(d.warm),
            cool: t.tone_cool.unwrap_or(d.cool),
            alpha: t.tone_alpha.unwrap_or(d.alpha),
            beta: t.tone_beta.unwrap_or(d.beta),
        };
        for (k, c) in [("tone_warm", tone.warm), ("tone_cool", tone.cool)] {
            if !color3(c) {
                bail!(cx.err("style", k, "components must be finite and >= 0"));
            }
        }
        for (k, v) in [("tone_alpha", tone.alpha), ("tone_beta", tone.beta)] {
            if !(v.is_finite() && v >= 0.0) {
                bail!(cx.err("style", k, format!("{v} must be finite and >= 0")));
            }
        }
        Ok(Some(tone))
    }
}

/// `contour_thickness` (default 1.5 pixels), for Kindlmann's contours and
/// the style contours alike.
fn contour_thickness(t: &StyleSection, cx: &Ctx) -> Result<f64> {
    let px = t.contour_thickness.unwrap_or(1.5);
    if !(px.is_finite() && px > 0.0 && px <= 1e4) {
        bail!(cx.err(
            "style",
            "contour_thickness",
            format!("{px} must be in (0, 1e4] pixels")
        ));
    }
    Ok(px)
}

/// `contours` with its thickness or threshold and colour.
fn contours_of(t: &StyleSection, cx: &Ctx) -> Result<Option<Contours>> {
    let mode = match t.contours.as_deref() {
        None | Some("none") => None,
        Some("kindlmann") => Some(ContourMode::Kindlmann {
            thickness: contour_thickness(t, cx)?,
        }),
        Some("plain") => {
            let th = t.contour_threshold.unwrap_or(0.25);
            if !(th.is_finite() && (0.0..=1.0).contains(&th)) {
                bail!(cx.err(
                    "style",
                    "contour_threshold",
                    format!("{th} must be in [0, 1] (|n.v|)")
                ));
            }
            Some(ContourMode::Plain { threshold: th })
        }
        Some(other) => bail!(cx.err(
            "style",
            "contours",
            format!("'{other}': expected none, kindlmann or plain")
        )),
    };
    let Some(mode) = mode else {
        return Ok(None);
    };
    {
        let color = t.contour_color.unwrap_or([0.0; 3]);
        if !color3(color) {
            bail!(cx.err(
                "style",
                "contour_color",
                "components must be finite and >= 0"
            ));
        }
        Ok(Some(Contours { mode, color }))
    }
}

/// `curvature_flow` and its `flow_*` keys.
fn flow_of(t: &StyleSection, cx: &Ctx) -> Result<Option<CurvatureFlow>> {
    let flow_keys = [
        ("flow_blend", t.flow_blend.is_some()),
        ("flow_length", t.flow_length.is_some()),
        ("flow_contrast", t.flow_contrast.is_some()),
        ("flow_iterations", t.flow_iterations.is_some()),
    ];
    Ok(match t.curvature_flow.as_deref() {
        None | Some("none") => {
            if let Some((k, _)) = flow_keys.iter().find(|k| k.1) {
                bail!(cx.err("style", k, "needs curvature_flow (k1 or k2)"));
            }
            None
        }
        Some(dir @ ("k1" | "k2")) => {
            let d = CurvatureFlow::default();
            let fl = CurvatureFlow {
                along_k2: dir == "k2",
                blend: t.flow_blend.unwrap_or(d.blend),
                length: t.flow_length.unwrap_or(d.length),
                contrast: t.flow_contrast.unwrap_or(d.contrast),
                iterations: t.flow_iterations.unwrap_or(d.iterations),
            };
            if !(fl.blend.is_finite() && fl.blend >= 1e-3 && fl.blend <= 1.0) {
                bail!(cx.err(
                    "style",
                    "flow_blend",
                    format!(
                        "{} must be in [0.001, 1] (the noise's weight per iteration)",
                        fl.blend
                    )
                ));
            }
            if !(fl.length.is_finite() && fl.length > 0.0 && fl.length <= 64.0) {
                bail!(cx.err(
                    "style",
                    "flow_length",
                    format!("{} must be in (0, 64] pixels", fl.length)
                ));
            }
            if !(fl.contrast.is_finite() && fl.contrast > 0.0 && fl.contrast <= 1e3) {
                bail!(cx.err(
                    "style",
                    "flow_contrast",
                    format!("{} must be in (0, 1000]", fl.contrast)
                ));
            }
            if !(1..=1024).contains(&fl.iterations) {
                bail!(cx.err(
                    "style",
                    "flow_iterations",
                    format!("{} must be in 1..=1024 (per frame)", fl.iterations)
                ));
            }
            Some(fl)
        }
        Some(other) => bail!(cx.err(
            "style",
            "curvature_flow",
            format!("'{other}': expected k1, k2 or none")
        )),
    })
}

/// `style_tf`: its nodes' sphere maps. The node count is checked before
/// any image is read, and an image named by several nodes is decoded once.
fn style_tf_of(
    t: &StyleSection,
    cx: &Ctx,
    resolve: &dyn Fn(&str) -> Result<PathBuf>,
) -> Result<Option<StyleTf>> {
    let Some(nodes) = &t.style_tf else {
        return Ok(None);
    };
    if nodes.len() > 256 {
        bail!(cx.err(
            "style",
            "style_tf",
            format!("{} nodes: at most 256", nodes.len())
        ));
    }
    let mut maps: Vec<SphereMap> = Vec::new();
    let mut indexed = Vec::with_capacity(nodes.len());
    for (i, n) in nodes.iter().enumerate() {
        let known = maps.iter().position(|m| {
            m.source == n.style
                || resolve(&n.style).is_ok_and(|p| m.source == p.display().to_string())
        });
        let k = match known {
            Some(k) => k,
            None => {
                maps.push(
                    sphere_map(&n.style, resolve)
                        .map_err(|e| cx.err("style", "style_tf", format!("node {}: {e}", i + 1)))?,
                );
                maps.len() - 1
            }
        };
        indexed.push((n.value, k));
    }
    Ok(Some(
        StyleTf::from_distinct(indexed, maps).map_err(|e| cx.err("style", "style_tf", e))?,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An image TF: x runs over k1 from the left, y over k2 from the
    /// bottom; sRGB to linear; alpha as stored.
    #[test]
    fn image_curvature_tf_orientation() {
        let dir = std::env::temp_dir().join(format!("rtvg-ctf-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("ctf.png");
        let mut img = image::RgbaImage::new(2, 2);
        img.put_pixel(0, 1, image::Rgba([255, 0, 0, 255])); // bottom left: (-K, -K)
        img.put_pixel(1, 0, image::Rgba([0, 0, 255, 128])); // top right: (K, K)
        img.save(&p).unwrap();
        let resolve = |s: &str| -> Result<PathBuf> { Ok(dir.join(s)) };
        let t = curvature_tf("ctf.png", 0.5, &resolve).unwrap();
        assert_eq!(t.lookup(-0.5, -0.5), [1.0, 0.0, 0.0, 1.0]);
        let q = t.lookup(0.5, 0.5);
        assert_eq!(&q[..3], &[0.0, 0.0, 1.0]);
        assert!((q[3] - 128.0 / 255.0).abs() < 1e-12);
        assert_eq!(t.lookup(0.5, -0.5), [0.0; 4]);
        std::fs::remove_dir_all(&dir).ok();
    }

    /// A style TF's node count is checked before any image is read, and
    /// nodes naming one image share one layer, read once.
    #[test]
    fn style_tf_nodes_share_their_images() {
        let dir = std::env::temp_dir().join(format!("rtvg-stf-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        image::RgbImage::new(8, 8).save(dir.join("m.png")).unwrap();
        let cx = Ctx {
            name: "s.toml",
            text: "",
            synthetic: true,
            patched: Vec::new(),
        };
        let resolve = |s: &str| -> Result<PathBuf> { Ok(dir.join(s)) };
        let nodes = |n: usize, style: &str| StyleSection {
            style_tf: Some(
                (0..n)
                    .map(|i| StyleNodeSection {
                        value: i as f64,
                        style: style.to_string(),
                    })
                    .collect(),
            ),
            ..Default::default()
        };
        let e = build(&nodes(300, "missing.png"), &cx, &resolve, 1.0).unwrap_err();
        assert!(format!("{e:#}").contains("300 nodes: at most 256"), "{e:#}");
        let st = build(&nodes(200, "m.png"), &cx, &resolve, 1.0).unwrap();
        let tf = st.style_tf.unwrap();
        assert_eq!((tf.nodes.len(), tf.layers.len()), (200, 1));
        std::fs::remove_dir_all(&dir).ok();
    }
}
