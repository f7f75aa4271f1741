//! Writing a scene back (`rtvg scene`): the resolved scene as a
//! [`SceneFile`], every value explicit and every path absolute, serialized
//! by serde as TOML. Read back, it builds the same scene (the round-trip
//! test below compares every resolved value on every shipped scene).

use super::camera::CameraSection;
use super::light::LightSection;
use super::render::{IsosurfaceSection, RenderSection};
use super::scatter::{Intensity, ScatteringSection};
use super::style::{RegionSection, StyleNodeSection, StyleSection};
use super::tf::TfSection;
use super::{Scene, SceneFile};
use crate::model::illustrate::{ContourMode, Style};
use crate::model::phase::PhaseFunction;
use crate::model::scatter::{Scattering, Shadows};
use crate::model::{BlendMode, RenderSettings};
use anyhow::Result;
use std::path::{Path, PathBuf};

/// The scene file with its paths resolved (the scene's directory joined,
/// `${VAR}` expanded, made absolute where the file exists), kept in
/// `Scene::spec`: written back, it reads the same files from anywhere.
pub(crate) fn with_resolved_paths(
    mut f: SceneFile,
    resolve: &dyn Fn(&str) -> Result<PathBuf>,
) -> SceneFile {
    let abs = |p: &mut String| {
        if let Ok(r) = resolve(p) {
            *p = std::fs::canonicalize(&r).unwrap_or(r).display().to_string();
        }
    };
    if let Some(p) = &mut f.volume.file {
        abs(p);
    }
    for p in f.volume.files.iter_mut().flatten() {
        abs(p);
    }
    if let Some(p) = &mut f.transfer_function.file {
        abs(p);
    }
    for m in &mut f.mesh {
        if let Some(p) = &mut m.file {
            abs(p);
        }
    }
    f
}

impl Scene {
    /// The scene as rtvg resolved it, as a scene file: the TF as control
    /// points in data units, the camera as look-at, the light, the render
    /// settings, styles, clipping and illumination with every default
    /// spelled out; the volume and the meshes as the scene gave them
    /// (paths resolved) with the resolved spacing, value map and
    /// orientation.
    pub fn to_file(&self) -> SceneFile {
        let mut f = self.spec.clone();
        let v = &self.volume;
        let vs = &mut f.volume;
        vs.spacing = Some(v.spacing);
        vs.slope = Some(self.value_map.slope);
        vs.intercept = Some(self.value_map.intercept);
        if let Some(o) = &v.orientation {
            vs.orientation = Some(if o.applied { "anatomical" } else { "storage" }.into());
        }
        if vs.generate.is_some() {
            vs.dims = Some(v.dims);
        }
        vs.sdf = self.settings.sphere_tracing.then_some(true);
        f.transfer_function = TfSection {
            points: Some(
                self.tf
                    .points
                    .iter()
                    .map(|p| vec![p.value, p.color[0], p.color[1], p.color[2], p.opacity])
                    .collect(),
            ),
            ..Default::default()
        };
        let c = &self.camera;
        f.camera = CameraSection {
            eye: Some(c.eye.to_array()),
            target: Some(c.target.to_array()),
            up: Some(c.up.to_array()),
            fov: Some(c.fov_y),
            near: Some(c.near),
            far: Some(c.far),
            ..Default::default()
        };
        let l = &self.light;
        f.light = LightSection {
            // As given: the light normalizes it (normalized again, the
            // last bit could move).
            direction: self.spec.light.direction,
            intensity: Some(l.intensity),
            ambient: Some(l.ambient),
            diffuse: Some(l.diffuse),
            specular: Some(l.specular),
            shininess: Some(l.shininess),
        };
        let st = &self.settings;
        f.render = render_section(st);
        f.isosurface = st
            .isosurfaces
            .iter()
            .map(|i| IsosurfaceSection {
                value: i.value,
                opacity: Some(i.opacity),
                color: i.color,
            })
            .collect();
        f.style = (!st.style.is_plain()).then(|| style_section(&st.style));
        // The clip planes, the crop box and the light sources' directions
        // stay as given (they have no defaults, and a normal normalized
        // again could move in its last bit); the light sources'
        // intensities are resolved.
        f.scattering = st.scattering.as_ref().map(scattering_section);
        let lights = st.scattering.iter().flat_map(|sc| &sc.lights);
        for (t, l) in f.light_source.iter_mut().zip(lights) {
            t.intensity = Some(Intensity::Rgb(l.intensity));
        }
        f
    }

    /// Every file the scene reads: the volume (its slices), the TF's colour
    /// map, the style images and colour maps, the meshes (an output must
    /// be none of them).
    pub fn input_files(&self) -> Vec<PathBuf> {
        let f = &self.spec;
        let mut v: Vec<PathBuf> = self.volume.sources.clone();
        v.extend(self.volume.path.clone());
        let named = f
            .volume
            .file
            .iter()
            .chain(f.volume.files.iter().flatten())
            .chain(&f.transfer_function.file)
            .chain(f.mesh.iter().filter_map(|m| m.file.as_ref()));
        v.extend(named.map(PathBuf::from));
        let st = &self.settings.style;
        let styles = st
            .curvature_map
            .iter()
            .map(|m| &m.source)
            .chain(st.curvature_tf.iter().map(|t| &t.source))
            .chain(st.sphere_map.iter().map(|m| &m.source))
            .chain(
                st.style_tf
                    .iter()
                    .flat_map(|t| t.layers.iter().map(|l| &l.source)),
            );
        // Built-in maps are names, files are resolved paths.
        v.extend(styles.map(PathBuf::from).filter(|p| p.is_absolute()));
        v
    }

    /// `to_file` as TOML, under a comment saying where it came from.
    pub fn to_toml(&self, from: Option<&Path>) -> Result<String> {
        let body = toml::to_string(&self.to_file()).map_err(|e| {
            anyhow::anyhow!("{}: the scene cannot be written as TOML: {e}", self.name)
        })?;
        // The TF's control points one to a line, as people write them.
        let body = body
            .lines()
            .map(|l| match l.strip_prefix("points = [[") {
                Some(rest) => format!(
                    "points = [\n    [{},\n]",
                    rest.trim_end_matches("]]").replace("], [", "],\n    [") + "]"
                ),
                None => l.to_string(),
            })
            .collect::<Vec<_>>()
            .join("\n");
        Ok(format!(
            "# Written by `rtvg scene`{}: the scene as rtvg\n\
             # resolved it, every value explicit, paths absolute. Edit freely;\n\
             # docs/scene-keys.md lists every key.\n\n{body}\n",
            from.map_or(" (the built-in scene)".to_string(), |p| format!(
                " from {}",
                p.display()
            ))
        ))
    }
}

fn render_section(st: &RenderSettings) -> RenderSection {
    let iso = matches!(st.blend, BlendMode::Iso | BlendMode::Hybrid);
    RenderSection {
        width: Some(st.width),
        height: Some(st.height),
        step: Some(st.step),
        blend: Some(st.blend),
        shading: Some(st.shading),
        preintegrated: Some(st.preintegrated),
        jitter: Some(st.jitter),
        early_termination: Some(st.early_termination),
        background: Some(st.background),
        exposure: Some(st.exposure),
        tonemap: Some(st.tonemap),
        opacity_unit: st.opacity_unit,
        raycast_stage: Some(st.raycast_stage),
        gradients: Some(st.gradients),
        lod_bias: Some(st.lod_bias),
        // The isosurface keys only where the blend mode reads them.
        iso_value: iso.then_some(st.iso_value),
        iso_refine: iso.then_some(st.iso_refine),
        iso_min_step: iso.then_some(st.iso_min_step),
        iso_shading: (st.blend == BlendMode::Iso).then_some(st.iso_shading),
        iso_reconstruction: iso.then_some(st.iso_reconstruction),
    }
}

/// The resolved style as a `[style]` table (built-in maps by name, files
/// by their resolved path).
fn style_section(st: &Style) -> StyleSection {
    let kindlmann = |c: &crate::model::illustrate::Contours| match c.mode {
        ContourMode::Kindlmann { thickness } => Some(thickness),
        ContourMode::Plain { .. } => None,
    };
    let curvature_tf = st.curvature_tf.as_ref();
    StyleSection {
        curvature_map: st.curvature_map.as_ref().map(|m| m.measure),
        curvature_range: st.curvature_map.as_ref().map(|m| [m.range.0, m.range.1]),
        curvature_colormap: st.curvature_map.as_ref().map(|m| m.source.clone()),
        curvature_tf: curvature_tf
            .filter(|t| t.regions.is_empty())
            .map(|t| t.source.clone()),
        curvature_tf_regions: curvature_tf.filter(|t| !t.regions.is_empty()).map(|t| {
            t.regions
                .iter()
                .map(|r| RegionSection {
                    k1: [r.k1.0, r.k1.1],
                    k2: [r.k2.0, r.k2.1],
                    color: r.color,
                    opacity: Some(r.opacity),
                })
                .collect()
        }),
        curvature_tf_range: curvature_tf.map(|t| t.range),
        sphere_map: st.sphere_map.as_ref().map(|m| m.source.clone()),
        tone: st.tone.map(|_| true),
        tone_warm: st.tone.map(|x| x.warm),
        tone_cool: st.tone.map(|x| x.cool),
        tone_alpha: st.tone.map(|x| x.alpha),
        tone_beta: st.tone.map(|x| x.beta),
        contours: st.contours.map(|c| match c.mode {
            ContourMode::Kindlmann { .. } => "kindlmann".to_string(),
            ContourMode::Plain { .. } => "plain".to_string(),
        }),
        // One key for both: the style contours' width, else Kindlmann's.
        contour_thickness: st
            .style_contours
            .or_else(|| st.contours.as_ref().and_then(kindlmann)),
        contour_threshold: st.contours.and_then(|c| match c.mode {
            ContourMode::Plain { threshold } => Some(threshold),
            ContourMode::Kindlmann { .. } => None,
        }),
        contour_color: st.contours.map(|c| c.color),
        curvature_flow: st
            .curvature_flow
            .map(|f| if f.along_k2 { "k2" } else { "k1" }.to_string()),
        flow_blend: st.curvature_flow.map(|f| f.blend),
        flow_length: st.curvature_flow.map(|f| f.length),
        flow_contrast: st.curvature_flow.map(|f| f.contrast),
        flow_iterations: st.curvature_flow.map(|f| f.iterations),
        style_tf: st.style_tf.as_ref().map(|t| {
            t.nodes
                .iter()
                .map(|&(value, l)| StyleNodeSection {
                    value,
                    style: t.layers[l].source.clone(),
                })
                .collect()
        }),
        style_gradient: st.style_gradient,
        style_contours: st.style_contours.map(|_| true),
    }
}

fn scattering_section(sc: &Scattering) -> ScatteringSection {
    let mut t = ScatteringSection {
        albedo: Some(sc.albedo),
        emission: Some(sc.emission),
        ambient: Some(sc.ambient),
        surface_range: sc.surface.map(|(lo, hi)| [lo, hi]),
        ..Default::default()
    };
    t.phase = Some(
        match sc.phase {
            PhaseFunction::Isotropic => "isotropic",
            PhaseFunction::HenyeyGreenstein { g } => {
                t.g = Some(g);
                "hg"
            }
            PhaseFunction::TwoTermHg { g1, g2, w } => {
                (t.g, t.g2, t.weight) = (Some(g1), Some(g2), Some(w));
                "two-term-hg"
            }
            PhaseFunction::CornetteShanks { g } => {
                t.g = Some(g);
                "cornette-shanks"
            }
        }
        .into(),
    );
    t.shadows = Some(
        match sc.shadows {
            Shadows::None => "none",
            Shadows::Volume { cell, step } => {
                (t.shadow_cell, t.shadow_step) = (Some(cell), Some(step));
                "volume"
            }
            Shadows::HalfAngle { texel } => {
                t.light_texel = Some(texel);
                "half-angle"
            }
            Shadows::Deep {
                epsilon,
                resolution,
                tile,
                step,
                budget,
            } => {
                t.dsm_epsilon = Some(epsilon);
                t.dsm_resolution = Some(resolution);
                t.dsm_tile = Some(tile);
                t.shadow_step = Some(step);
                t.dsm_budget_mib = Some(budget as f64 / 1048576.0);
                "deep"
            }
        }
        .into(),
    );
    if let Some(cone) = sc.multiple {
        t.multiple_scattering = Some(true);
        t.indirect_cone = Some(cone);
    }
    t
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Everything a scene resolves to that a frame reads, as text (f64s by
    /// Debug, which prints the shortest string that reads back exactly).
    /// Not the framing box: it derives a default orbit camera, and the
    /// written camera is that camera, explicit.
    fn resolved(s: &Scene) -> String {
        let v = &s.volume;
        format!(
            "{:?}\n{:?} {:?} {:?} {:?} {:?}\n{:?}\n{:?}\n{:?}\n{:?}\n{:?}",
            s.tf.points,
            v.dims,
            v.spacing,
            v.range,
            v.dtype(),
            v.analytic,
            s.value_map,
            s.camera,
            s.light,
            s.settings,
            s.geometry
                .as_ref()
                .map(|g| (&g.positions, &g.triangles, format!("{:?}", g.materials))),
        )
    }

    fn round_trip(s: &Scene, dir: &Path) {
        let text = s.to_toml(None).unwrap();
        let back = Scene::parse(&text, "written", dir).unwrap_or_else(|e| {
            panic!(
                "{}: the written scene does not read back: {e:#}\n{text}",
                s.name
            )
        });
        let (a, b) = (resolved(s), resolved(&back));
        if let Some((x, y)) = a.lines().zip(b.lines()).find(|(x, y)| x != y) {
            panic!(
                "{}: the written scene resolves differently:\n  {x}\n  {y}\n{text}",
                s.name
            );
        }
        assert_eq!(a, b, "{}", s.name);
        // Written again, it is the same text: nothing drifts.
        assert_eq!(text, back.to_toml(None).unwrap(), "{}", s.name);
    }

    /// Every shipped scene (those on shared data where it is present), the
    /// built-in default and a scene with every table: written and read
    /// back, they resolve to the same values, byte for byte. The written
    /// scene is read from another directory, so a relative path would fail.
    #[test]
    fn written_scenes_read_back_the_same() {
        let elsewhere = std::env::temp_dir();
        round_trip(&Scene::default_scene().unwrap(), &elsewhere);
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tools/scenes");
        let mut done = 0;
        let mut entries: Vec<_> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.extension().is_some_and(|e| e == "toml"))
            .collect();
        entries.sort();
        for p in &entries {
            let text = std::fs::read_to_string(p).unwrap();
            // Scenes on shared or fetched data (tools/fetch-data.sh).
            let on_data = text.contains("${RTVG_DATA}") || text.contains("target/data");
            if text.contains("${RTVG_DATA}") && std::env::var_os("RTVG_DATA").is_none() {
                eprintln!("{}: skipped (RTVG_DATA is not set)", p.display());
                continue;
            }
            let s = match Scene::load(p) {
                Ok(s) => s,
                Err(e) if on_data && format!("{e:#}").contains("not found") => {
                    eprintln!("{}: skipped (its data is not here: {e:#})", p.display());
                    continue;
                }
                Err(e) => panic!("{}: {e:#}", p.display()),
            };
            round_trip(&s, &elsewhere);
            done += 1;
        }
        assert!(done >= 10, "only {done} shipped scenes were written back");
    }

    /// A scene with the tables the shipped ones leave out: a headerless raw
    /// file by a relative path, a mesh, clip planes, a crop box, hybrid
    /// isosurfaces and a point light.
    #[test]
    fn every_table_reads_back_the_same() {
        let dir = std::env::temp_dir().join(format!("rtvg-write-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let raw: Vec<u8> = (0..8 * 8 * 8).map(|i| (i * 7 % 251) as u8).collect();
        std::fs::write(dir.join("v.raw"), &raw).unwrap();
        let text = r#"
[volume]
file = "v.raw"
dims = [8, 8, 8]
dtype = "u8"
spacing = [1, 1, 2]
slope = 2
[transfer_function]
preset = "hot"
window = 300
level = 200
[camera]
azimuth = 10
elevation = 70
[light]
direction = [0, 1, 1]
shininess = 30
[render]
width = 16
height = 16
blend = "hybrid"
lod_bias = 0.5
opacity_unit = 2
[[isosurface]]
value = 100
[[isosurface]]
value = 300
opacity = 0.5
color = [1, 0, 0]
[[mesh]]
shape = "sphere"
segments = 8
scale = 2
translate = [1, 2, 3]
[[clip_plane]]
point = [0, 0, 1]
normal = [0, 0.3, 1]
[crop]
min = [-3, -3, -3]
max = [3, 2, 3]
"#;
        let s = Scene::parse(text, "every-table", &dir).unwrap();
        round_trip(&s, &std::env::temp_dir());
        let written = s.to_toml(None).unwrap();
        assert!(
            written.contains("[[mesh]]") && written.contains("[[clip_plane]]"),
            "{written}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
