//! The TOML scene file. Every table rejects unknown keys (naming the key
//! and its line); values are checked after parsing and errors name the key
//! and its line. Paths are relative to the scene file. One file per table
//! (`volume`, `tf`, `camera`, `light`, `render`, `style`, `scatter`,
//! `clip`, `mesh`) turns its section into the model's types.
//!
//! The command line's overrides are a `Patch` of the parsed file, applied
//! before anything is built, so the same checks validate them; an error
//! from a patched key names the flag and the key it set. A built scene
//! keeps its file (`Scene::spec`, paths resolved), and `write` serializes
//! the resolved scene back as a scene file (`rtvg scene`).
//!
//! Every key of every table, annotated: `keys::ANNOTATED` (and
//! docs/scene-keys.md, generated from it; its tests check it against the
//! tables' structs).

mod camera;
mod clip;
pub mod keys;
mod light;
mod mesh;
mod render;
pub mod scatter;
pub mod style;
mod tf;
mod volume;
mod write;

pub use camera::{camera_from, CameraSection};
pub use clip::{ClipPlaneSection, CropSection};
pub use light::LightSection;
pub use mesh::{MeshSection, Scale};
pub use render::{IsosurfaceSection, RenderSection};
pub use tf::TfSection;
pub use volume::VolumeSection;

use crate::geometry::Geometry;
use crate::model::{BlendMode, Camera, Light, RenderSettings, ValueMap};
use crate::tf::TransferFunction;
use crate::volume::Volume;
use anyhow::{anyhow, bail, Result};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The scene file as written.
#[derive(Debug, Default, Deserialize, Serialize, Clone)]
#[serde(deny_unknown_fields)]
pub struct SceneFile {
    #[serde(default)]
    pub volume: VolumeSection,
    #[serde(default)]
    pub transfer_function: TfSection,
    #[serde(default)]
    pub camera: CameraSection,
    #[serde(default)]
    pub light: LightSection,
    #[serde(default)]
    pub render: RenderSection,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub mesh: Vec<MeshSection>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub clip_plane: Vec<ClipPlaneSection>,
    pub crop: Option<CropSection>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub isosurface: Vec<IsosurfaceSection>,
    pub style: Option<style::StyleSection>,
    pub scattering: Option<scatter::ScatteringSection>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub light_source: Vec<scatter::LightSourceSection>,
}

/// A scene ready to render.
#[derive(Clone, Debug)]
pub struct Scene {
    pub name: String,
    pub volume: Volume,
    pub tf: TransferFunction,
    pub value_map: ValueMap,
    pub camera: Camera,
    pub light: Light,
    pub settings: RenderSettings,
    /// The scene file as built: the command line's patch applied and every
    /// file path resolved (absolute, `${VAR}` expanded). `rtvg scene`
    /// writes it back with the resolved values (`Scene::to_file`); the
    /// bench re-derives orbit cameras from its `[camera]`.
    pub spec: SceneFile,
    /// The box of visible content a default orbit camera frames
    /// (`camera::visible_box`; `None`: the whole volume).
    pub framing: Option<(glam::DVec3, glam::DVec3)>,
    /// The scene's opaque meshes in world space (`None`: no geometry pass).
    pub geometry: Option<std::sync::Arc<Geometry>>,
}

/// The built-in default scene: a generated 3D Shepp-Logan phantom.
pub const DEFAULT_SCENE: &str = r#"
[volume]
generate = { kind = "shepp-logan" }
dims = [128, 128, 128]

[transfer_function]
points = [
  [0.00, 0.0, 0.0, 0.0, 0.000],
  [0.18, 0.9, 0.5, 0.3, 0.000],
  [0.22, 0.9, 0.5, 0.3, 0.000],
  [0.26, 0.3, 0.7, 1.0, 0.010],
  [0.30, 0.3, 1.0, 0.5, 0.400],
  [0.34, 1.0, 0.8, 0.3, 0.400],
  [0.45, 1.0, 0.9, 0.6, 0.000],
  [0.90, 1.0, 1.0, 1.0, 0.000],
  [1.00, 1.0, 1.0, 1.0, 0.060],
]

[camera]
azimuth = 35.0
elevation = 25.0
fov = 30.0

[render]
width = 512
height = 512
step = 0.5
shading = true
background = [0.02, 0.02, 0.03, 1.0]
"#;

/// Expands `${NAME}` from the environment (scenes for shared data use
/// `${RTVG_DATA}`); an unset variable is an error naming it.
pub(crate) fn expand_env(p: &str) -> std::result::Result<String, String> {
    let mut out = String::new();
    let mut rest = p;
    while let Some(i) = rest.find("${") {
        out.push_str(&rest[..i]);
        let end = rest[i..]
            .find('}')
            .ok_or_else(|| format!("unclosed '${{' in path '{p}'"))?;
        let var = &rest[i + 2..i + end];
        let val = std::env::var(var).map_err(|_| {
            format!("path '{p}' uses ${{{var}}}, which is not set (e.g. export {var}=/path/to/volumes; see tools/fetch-data.sh)")
        })?;
        out.push_str(&val);
        rest = &rest[i + end + 1..];
    }
    out.push_str(rest);
    Ok(out)
}

/// Finds the 1-based line of `key` inside `[section]` of a TOML text.
fn line_of(text: &str, section: &str, key: &str) -> Option<usize> {
    let mut in_section = section.is_empty();
    for (i, line) in text.lines().enumerate() {
        let t = line.trim();
        if t.starts_with('[') {
            in_section = t.trim_matches(|c| c == '[' || c == ']').trim() == section;
            continue;
        }
        if in_section {
            if let Some((k, _)) = t.split_once('=') {
                if k.trim() == key {
                    return Some(i + 1);
                }
            }
        }
    }
    None
}

/// Where errors point: the scene's name and text (for line numbers).
pub(crate) struct Ctx<'a> {
    pub name: &'a str,
    pub text: &'a str,
    /// The text was made by rtvg (`Scene::for_volume`), not written by the
    /// user: errors name no line, and the volume's own errors (which name
    /// the file) stand alone.
    pub synthetic: bool,
    /// The keys a command-line patch set, with the flag that set each.
    pub patched: Vec<(&'static str, &'static str, String)>,
}

impl Ctx<'_> {
    /// An error about the k-th (0-based) `[[table]]`, naming its line.
    pub(crate) fn table_err(
        &self,
        table: &str,
        k: usize,
        msg: impl std::fmt::Display,
    ) -> anyhow::Error {
        let header = format!("[[{table}]]");
        let line = self
            .text
            .lines()
            .enumerate()
            .filter(|(_, l)| l.trim().starts_with(&header))
            .nth(k)
            .map(|(i, _)| i + 1);
        match line {
            Some(l) => anyhow!("{}: line {l}: [[{table}]] #{}: {msg}", self.name, k + 1),
            None => anyhow!("{}: [[{table}]] #{}: {msg}", self.name, k + 1),
        }
    }

    pub(crate) fn err(
        &self,
        section: &str,
        key: &str,
        msg: impl std::fmt::Display,
    ) -> anyhow::Error {
        if let Some((_, _, flag)) = self
            .patched
            .iter()
            .find(|(t, k, _)| *t == section && *k == key)
        {
            return anyhow!("{flag} (sets [{section}] {key} of {}): {msg}", self.name);
        }
        if self.synthetic {
            return if section == "volume" {
                anyhow!("{msg}")
            } else {
                anyhow!("{}: {key}: {msg}", self.name)
            };
        }
        match line_of(self.text, section, key) {
            Some(l) => anyhow!("{}: line {l}: [{section}] {key}: {msg}", self.name),
            None => anyhow!("{}: [{section}] {key}: {msg}", self.name),
        }
    }
}

/// Command-line overrides as a patch on the scene file as written: the
/// edits are applied to its tables before the scene is built, so the
/// scene's own checks validate the values, and an error about a patched
/// key names the flag that set it (each flag is an alias of a scene key).
#[derive(Default)]
pub struct Patch<'a> {
    edits: Vec<Box<dyn FnOnce(&mut SceneFile) + 'a>>,
    keys: Vec<(&'static str, &'static str, String)>,
}

impl<'a> Patch<'a> {
    /// `flag` (as the user gave it, e.g. `--blend hybrid`) sets `[table]
    /// key` through `edit`.
    pub fn set(
        &mut self,
        table: &'static str,
        key: &'static str,
        flag: String,
        edit: impl FnOnce(&mut SceneFile) + 'a,
    ) {
        self.keys.push((table, key, flag));
        self.edits.push(Box::new(edit));
    }

    /// An edit of whole tables (dropping the meshes or the clip planes).
    pub fn edit(&mut self, edit: impl FnOnce(&mut SceneFile) + 'a) {
        self.edits.push(Box::new(edit));
    }
}

impl Scene {
    /// Loads a scene file.
    pub fn load(path: &Path) -> Result<Scene> {
        Self::load_patched(path, Patch::default())
    }

    /// `load` with a command line's patch applied first (`Patch`).
    pub fn load_patched(path: &Path, patch: Patch) -> Result<Scene> {
        // The error names the file and what is wrong with it.
        let text = crate::volume::read_text_bounded(path, 16 << 20)?;
        Self::parse_patched(
            &text,
            &path.display().to_string(),
            path.parent().unwrap_or(Path::new(".")),
            patch,
        )
    }

    /// A scene made from a volume file alone (`rtvg render VOLUME`): the
    /// file with every other table at its default (the default TF, the
    /// camera framing the active bricks), then `patch`.
    pub fn for_volume(path: &Path, patch: Patch) -> Result<Scene> {
        let abs = std::fs::canonicalize(path).map_err(|e| anyhow!("{}: {e}", path.display()))?;
        let text = format!(
            "[volume]\nfile = {}\n",
            toml::Value::String(abs.display().to_string())
        );
        Self::parse_inner(&text, "command line", Path::new("/"), patch, true)
    }

    /// The built-in default scene.
    pub fn default_scene() -> Result<Scene> {
        Self::parse(DEFAULT_SCENE, "built-in default scene", Path::new("."))
    }

    /// Parses a scene from text; `name` labels errors, `dir` resolves paths.
    pub fn parse(text: &str, name: &str, dir: &Path) -> Result<Scene> {
        Self::parse_patched(text, name, dir, Patch::default())
    }

    /// `parse` with a command line's patch applied first.
    pub fn parse_patched(text: &str, name: &str, dir: &Path, patch: Patch) -> Result<Scene> {
        Self::parse_inner(text, name, dir, patch, false)
    }

    fn parse_inner(
        text: &str,
        name: &str,
        dir: &Path,
        patch: Patch,
        synthetic: bool,
    ) -> Result<Scene> {
        let mut file: SceneFile = toml::from_str(text).map_err(|e| {
            // toml's message names the key, line and column.
            anyhow!("{name}: {}", e.to_string().trim_end())
        })?;
        for edit in patch.edits {
            edit(&mut file);
        }
        let cx = Ctx {
            name,
            text,
            synthetic,
            patched: patch.keys,
        };
        let resolve = |p: &str| -> Result<PathBuf> {
            let p = &expand_env(p).map_err(|e| anyhow!("{name}: {e}"))?;
            let pp = Path::new(p);
            Ok(if pp.is_absolute() {
                pp.to_path_buf()
            } else {
                dir.join(pp)
            })
        };

        let (mut volume, value_map) = volume::build(&file.volume, &cx, &resolve)?;
        let (tf, auto_note) =
            tf::build(&file.transfer_function, &cx, &resolve, &volume, value_map)?;
        if let Some(n) = auto_note {
            volume.notes.push(format!("{name}: {n}"));
        }
        if let Some(n) = tf::hounsfield_note(&file.transfer_function, &cx, &volume, value_map) {
            volume.notes.push(n);
        }
        let mut settings = render::build(&file.render, &cx)?;
        settings.sphere_tracing = file.volume.sdf.unwrap_or(false);
        crate::model::check_step_fits(settings.step, &volume)
            .map_err(|e| cx.err("render", "step", e))?;
        settings.isosurfaces = render::isosurfaces(&file.isosurface, settings.blend, &cx)?;
        if let Some(t) = &file.style {
            settings.style = style::build(t, &cx, &resolve, crate::model::min_spacing(&volume))?;
            let st = &settings.style;
            let volume_blend = matches!(settings.blend, BlendMode::Dvr | BlendMode::Hybrid);
            if let (Some(key), false) = (st.volume_only(), volume_blend) {
                bail!(cx.err(
                    "style",
                    key,
                    "needs blend = \"dvr\" or \"hybrid\" (style TFs colour the volume's samples; deferred isosurfaces take sphere_map)"
                ));
            }
            if st.sphere_map.is_some() && settings.blend == BlendMode::Mip {
                bail!(cx.err(
                    "style",
                    "sphere_map",
                    "needs blend = \"dvr\", \"hybrid\" or \"iso\" (a maximum intensity projection has no normal)"
                ));
            }
            if st.deferred_only() || (st.sphere_map.is_some() && settings.blend == BlendMode::Iso) {
                // The styles read the deferred pipeline's curvature images.
                if settings.blend != BlendMode::Iso {
                    bail!(cx.err(
                        "render",
                        "blend",
                        "[style] needs blend = \"iso\" (the deferred isosurface pipeline)"
                    ));
                }
                if file.render.iso_shading == Some(crate::model::IsoShading::March) {
                    bail!(cx.err("render", "iso_shading", "[style] needs iso_shading = \"deferred\" (the styles read the curvature pass's images)"));
                }
                settings.iso_shading = crate::model::IsoShading::Deferred;
            }
        }
        if file.scattering.is_some() || !file.light_source.is_empty() {
            let sc = scatter::build(
                &file.scattering.clone().unwrap_or_default(),
                &file.light_source,
                &cx,
            )?;
            let deep = matches!(sc.shadows, crate::model::scatter::Shadows::Deep { .. });
            if settings.blend != BlendMode::Dvr
                && !(deep && matches!(settings.blend, BlendMode::Iso | BlendMode::Hybrid))
            {
                bail!(cx.err(
                    "render",
                    "blend",
                    "[scattering] lights DVR samples (blend = \"dvr\"), or isosurfaces through deep shadow maps (blend = \"iso\" or \"hybrid\" with shadows = \"deep\")"
                ));
            }
            if file.style.is_some() {
                bail!(
                    "{name}: [style] and [scattering] do not combine (both light the volume's samples)"
                );
            }
            if settings.preintegrated {
                bail!(cx.err(
                    "render",
                    "preintegrated",
                    "pre-integrated tables hold TF colours, not scattered light: set preintegrated = false with [scattering]"
                ));
            }
            settings.scattering = Some(sc);
        }
        let light = light::build(&file.light, &cx)?;
        // A volume no camera can resolve is the spacing's fault, said so
        // before any camera is placed.
        crate::model::check_volume_extent(&volume).map_err(|e| {
            if file.volume.spacing.is_some() {
                cx.err("volume", "spacing", e)
            } else {
                anyhow!(
                    "{}: {e}",
                    volume
                        .path
                        .as_ref()
                        .map_or(name.to_string(), |p| p.display().to_string())
                )
            }
        })?;
        let framing = if file.camera.eye.is_none()
            && file.camera.target.is_none()
            && file.camera.distance.is_none()
        {
            camera::visible_box(&volume, &tf, value_map)
        } else {
            None
        };
        let camera = camera_from(&file.camera, &volume, 0.0, framing)
            .map_err(|e| cx.err("camera", e.0, e.1))?;
        crate::model::check_camera_precision(&camera, &volume).map_err(|e| {
            let key = if file.camera.eye.is_some() {
                "eye"
            } else {
                "distance"
            };
            cx.err("camera", key, e)
        })?;
        settings.clip = clip::build(&file.clip_plane, file.crop.as_ref(), &cx)?;
        let geometry = mesh::build(&file.mesh, &cx, &resolve, &light)?;

        Ok(Scene {
            geometry,
            name: name.to_string(),
            volume,
            tf,
            value_map,
            camera,
            light,
            settings,
            spec: write::with_resolved_paths(file, &resolve),
            framing,
        })
    }

    /// A frame of this scene seen by `camera` with `settings` (one submission).
    pub fn frame<'a>(
        &'a self,
        camera: &'a Camera,
        settings: &'a RenderSettings,
    ) -> crate::model::Frame<'a> {
        crate::model::Frame {
            volume: &self.volume,
            tf: &self.tf,
            value_map: self.value_map,
            camera,
            light: &self.light,
            settings,
            split_passes: false,
            geometry: self.geometry.as_deref(),
            readback_hdr: true,
            readback_aov: false,
        }
    }

    /// The camera turned by `extra_azimuth` degrees (orbit cameras), for
    /// the bench's slowly orbiting camera.
    pub fn orbited(&self, extra_azimuth: f64) -> Camera {
        camera_from(&self.spec.camera, &self.volume, extra_azimuth, self.framing)
            .unwrap_or(self.camera)
    }
}
