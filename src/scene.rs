//! The TOML scene file. Every table rejects unknown keys (naming the key
//! and its line); values are checked after parsing and errors name the key
//! and its line. Paths are relative to the scene file.
//!
//! ```toml
//! [volume]                  # exactly one of `file` or `generate`
//! file = "bonsai.nrrd"      # .nrrd/.nhdr, .mhd/.mha, or raw (+ FILE.json or dims/dtype below)
//! # generate = { kind = "marschner-lobb" }   # sphere {radius}, torus {major, minor},
//! #                                          # marschner-lobb, slab {density}, shepp-logan
//! # dims = [128, 128, 128]  # generated grid, or a headerless raw file's dims
//! # dtype = "u8"            # headerless raw files: u8 | u16 | i16 | f32
//! # spacing = [1, 1, 1]     # overrides the file's spacing (world units per voxel)
//! # virtual = true          # generated only: never store voxels, evaluate bricks on upload
//! slope = 1.0               # data value = slope * stored + intercept (e.g. DICOM rescale to HU)
//! intercept = 0.0
//!
//! [transfer_function]       # one of `preset`, `points` or `file`
//! preset = "ct-bone"        # ct-bone, ct-soft-tissue, ct-lung, ct-skin, grayscale, hot, sdf-shell
//! # points = [[value, r, g, b, opacity], ...]   # data values (or window coordinates, see below)
//! # window = 2000.0        # with level: points/presets span [level - window/2, level + window/2]
//! # level = 800.0
//! # file = "map.json"       # ParaView colour-map JSON; `name` picks one from an array
//! # name = "Cool to Warm"
//! # opacity = 0.5           # ParaView maps without "Points": opacity ramp 0 -> this
//!
//! [camera]                  # orbit (default) or look-at when `eye` is given
//! azimuth = 30.0            # degrees about +z from +x
//! elevation = 20.0          # degrees above the xy plane
//! # distance = 400.0        # world units from the target; default: fits the volume
//! # target = [0, 0, 0]      # the volume is centred on the origin
//! # eye = [0, -300, 0]      # look-at mode
//! # up = [0, 0, 1]
//! fov = 30.0                # vertical, degrees
//! # near = 0.1              # default: distance / 1000
//! # far = 10000.0
//!
//! [light]                   # Blinn-Phong; omit `direction` for a headlight
//! # direction = [1, 1, 1]   # toward the light (world)
//! intensity = 1.0
//! ambient = 0.25
//! diffuse = 0.7
//! specular = 0.3
//! shininess = 32.0
//!
//! [render]
//! width = 512
//! height = 512
//! step = 0.5                # sample distance in voxels of the smallest spacing
//! blend = "dvr"             # dvr | mip
//! shading = true            # gradient + Blinn-Phong
//! preintegrated = false     # pre-integrated TF table (equal error at larger steps)
//! jitter = true             # interleaved-sampling ray start offsets
//! early_termination = 0.99  # stop a ray at this alpha
//! background = [0, 0, 0, 1] # linear RGBA
//! exposure = 1.0
//! tonemap = "clamp"         # clamp | reinhard | aces
//! # opacity_unit = 1.0      # world length TF opacities refer to (default: smallest spacing)
//! # raycast_stage = "fragment" # fragment | compute: the shader stage running the ray caster
//! # gradients = "precomputed"  # precomputed (16-bit pool, 8 B/voxel) | on-the-fly (6 extra samples)
//! # lod_bias = 0.0             # out of core: levels finer (<0) or coarser (>0) than 1 voxel/pixel
//! # iso_value = 0.5         # blend = "iso": the isosurface's data value
//! # iso_refine = 10         # bisection steps refining each isosurface hit
//!
//! [[mesh]]                  # opaque triangle meshes in the volume (any number)
//! file = "probe.obj"        # .obj, .ply (ASCII or binary), .gltf / .glb; or instead:
//! # shape = "cube"          # cube (edge 1), sphere (diameter 1), cylinder (diameter 1, height 1, along z)
//! # segments = 48           # sphere / cylinder tessellation
//! translate = [0, 0, 0]     # world units (the volume is centred on the origin)
//! rotate = [0, 0, 0]        # degrees about x, then y, then z
//! scale = 1.0               # or [sx, sy, sz]
//! # matrix = [[1,0,0,0], [0,1,0,0], [0,0,1,0], [0,0,0,1]]  # row-major, instead of the three above
//! color = [0.8, 0.8, 0.8]   # linear RGB
//! # ambient / diffuse / specular / shininess: default to [light]'s
//!
//! [[clip_plane]]            # up to 6; each keeps the side its normal points into
//! point = [0, 0, 0]         # world
//! normal = [1, 0, 0]
//!
//! [crop]                    # axis-aligned crop box (world coordinates)
//! min = [-50, -50, -50]
//! max = [50, 50, 50]
//! ```

use crate::geometry::{Geometry, Material, Mesh, MeshInstance};
use crate::render::{
    BlendMode, Camera, ClipPlane, ClipState, Gradients, Light, RaycastStage, RenderSettings,
    ToneMap, ValueMap,
};
use crate::tf::{ControlPoint, TransferFunction};
use crate::volume::{DType, Generated, GeneratedKind, RawSpec, Volume};
use anyhow::{anyhow, bail, Context, Result};
use glam::DVec3;
use serde::Deserialize;
use std::path::{Path, PathBuf};

#[derive(Debug, Default, Deserialize, Clone)]
#[serde(deny_unknown_fields)]
pub struct VolumeSection {
    pub file: Option<String>,
    pub generate: Option<GeneratedKind>,
    pub dims: Option<[usize; 3]>,
    pub dtype: Option<DType>,
    pub spacing: Option<[f64; 3]>,
    pub endian: Option<String>,
    pub offset: Option<u64>,
    pub slope: Option<f64>,
    pub intercept: Option<f64>,
    /// Generated volumes only: never store the voxels; bricks are evaluated
    /// from the field when uploaded (volumes far larger than memory).
    #[serde(rename = "virtual")]
    pub virtual_: Option<bool>,
}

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

#[derive(Debug, Default, Deserialize, Clone)]
#[serde(deny_unknown_fields)]
pub struct CameraSection {
    pub azimuth: Option<f64>,
    pub elevation: Option<f64>,
    pub distance: Option<f64>,
    pub target: Option<[f64; 3]>,
    pub eye: Option<[f64; 3]>,
    pub up: Option<[f64; 3]>,
    pub fov: Option<f64>,
    pub near: Option<f64>,
    pub far: Option<f64>,
}

#[derive(Debug, Default, Deserialize, Clone)]
#[serde(deny_unknown_fields)]
pub struct LightSection {
    pub direction: Option<[f64; 3]>,
    pub intensity: Option<f64>,
    pub ambient: Option<f64>,
    pub diffuse: Option<f64>,
    pub specular: Option<f64>,
    pub shininess: Option<f64>,
}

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

/// A mesh scale: one factor or one per axis.
#[derive(Debug, Deserialize, Clone, Copy)]
#[serde(untagged)]
pub enum Scale {
    Uniform(f64),
    Axes([f64; 3]),
}

#[derive(Debug, Default, Deserialize, Clone)]
#[serde(deny_unknown_fields)]
pub struct MeshSection {
    pub file: Option<String>,
    pub shape: Option<String>,
    pub segments: Option<u32>,
    pub translate: Option<[f64; 3]>,
    pub rotate: Option<[f64; 3]>,
    pub scale: Option<Scale>,
    /// Row-major 4x4 (mesh -> world), instead of translate/rotate/scale.
    pub matrix: Option<[[f64; 4]; 4]>,
    pub color: Option<[f64; 3]>,
    pub ambient: Option<f64>,
    pub diffuse: Option<f64>,
    pub specular: Option<f64>,
    pub shininess: Option<f64>,
}

#[derive(Debug, Deserialize, Clone)]
#[serde(deny_unknown_fields)]
pub struct ClipPlaneSection {
    pub point: [f64; 3],
    pub normal: [f64; 3],
}

#[derive(Debug, Deserialize, Clone)]
#[serde(deny_unknown_fields)]
pub struct CropSection {
    pub min: [f64; 3],
    pub max: [f64; 3],
}

/// The scene file as written.
#[derive(Debug, Default, Deserialize, Clone)]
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
    #[serde(default)]
    pub mesh: Vec<MeshSection>,
    #[serde(default)]
    pub clip_plane: Vec<ClipPlaneSection>,
    pub crop: Option<CropSection>,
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
    /// The camera section, to re-derive orbit cameras (bench).
    pub camera_spec: CameraSection,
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
fn expand_env(p: &str) -> std::result::Result<String, String> {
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

struct Ctx<'a> {
    name: &'a str,
    text: &'a str,
}

impl Ctx<'_> {
    /// An error about the k-th (0-based) `[[table]]`, naming its line.
    fn table_err(&self, table: &str, k: usize, msg: impl std::fmt::Display) -> anyhow::Error {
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

    fn err(&self, section: &str, key: &str, msg: impl std::fmt::Display) -> anyhow::Error {
        match line_of(self.text, section, key) {
            Some(l) => anyhow!("{}: line {l}: [{section}] {key}: {msg}", self.name),
            None => anyhow!("{}: [{section}] {key}: {msg}", self.name),
        }
    }
}

impl Scene {
    /// Loads a scene file.
    pub fn load(path: &Path) -> Result<Scene> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("{}: cannot read scene", path.display()))?;
        Self::parse(
            &text,
            &path.display().to_string(),
            path.parent().unwrap_or(Path::new(".")),
        )
    }

    /// The built-in default scene.
    pub fn default_scene() -> Result<Scene> {
        Self::parse(DEFAULT_SCENE, "built-in default scene", Path::new("."))
    }

    /// Parses a scene from text; `name` labels errors, `dir` resolves paths.
    pub fn parse(text: &str, name: &str, dir: &Path) -> Result<Scene> {
        let file: SceneFile = toml::from_str(text).map_err(|e| {
            // toml's message names the key, line and column.
            anyhow!("{name}: {}", e.to_string().trim_end())
        })?;
        let cx = Ctx { name, text };
        let resolve = |p: &str| -> Result<PathBuf> {
            let p = &expand_env(p).map_err(|e| anyhow!("{name}: {e}"))?;
            let pp = Path::new(p);
            Ok(if pp.is_absolute() {
                pp.to_path_buf()
            } else {
                dir.join(pp)
            })
        };

        // Volume.
        let v = &file.volume;
        let mut volume = match (&v.file, &v.generate) {
            (Some(_), Some(_)) => bail!(cx.err(
                "volume",
                "generate",
                "give either `file` or `generate`, not both"
            )),
            (None, None) => bail!("{name}: [volume] needs `file` or `generate`"),
            (None, Some(kind)) => {
                let dims = v.dims.unwrap_or([128, 128, 128]);
                let g = Generated {
                    kind: *kind,
                    dims,
                    spacing: v.spacing.unwrap_or([1.0; 3]),
                };
                g.build().map_err(|e| cx.err("volume", "dims", e))?
            }
            (Some(f), None) => {
                if v.virtual_.is_some() {
                    bail!(cx.err("volume", "virtual", "only generated volumes can be virtual"));
                }
                let path = resolve(f)?;
                let raw = match (v.dims, v.dtype) {
                    (Some(dims), Some(dtype)) => Some(RawSpec {
                        dims,
                        dtype,
                        spacing: v.spacing.unwrap_or([1.0; 3]),
                        endian: v.endian.clone().unwrap_or_else(|| "little".into()),
                        offset: v.offset.unwrap_or(0),
                    }),
                    (None, None) => None,
                    _ => bail!(cx.err(
                        "volume",
                        "dims",
                        "a headerless raw file needs both `dims` and `dtype`"
                    )),
                };
                let mut vol =
                    Volume::open(&path, raw.as_ref()).map_err(|e| cx.err("volume", "file", e))?;
                if let Some(sp) = v.spacing {
                    crate::volume::check_spacing(&path, sp)
                        .map_err(|e| cx.err("volume", "spacing", e))?;
                    vol.spacing = sp;
                }
                vol
            }
        };
        if volume.name.is_empty() {
            volume.name = name.to_string();
        }
        let value_map = ValueMap {
            slope: v.slope.unwrap_or(1.0),
            intercept: v.intercept.unwrap_or(0.0),
        };
        if !(value_map.slope.is_finite() && value_map.slope != 0.0) {
            bail!(cx.err("volume", "slope", "must be finite and non-zero"));
        }
        if !value_map.intercept.is_finite() {
            bail!(cx.err("volume", "intercept", "must be finite"));
        }
        let phys_range = {
            let a = value_map.slope * volume.range.0 + value_map.intercept;
            let b = value_map.slope * volume.range.1 + value_map.intercept;
            (a.min(b), a.max(b))
        };

        // Transfer function.
        let t = &file.transfer_function;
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
            let mut tf = TransferFunction::from_paraview_json(
                &tfp,
                t.name.as_deref(),
                t.opacity.unwrap_or(0.5),
            )
            .map_err(|e| cx.err("transfer_function", "file", e))?;
            if let Some((w, l)) = wl {
                // Re-map the colour map's own range onto the window.
                let (lo, hi) = tf.domain();
                for p in &mut tf.points {
                    p.value = l - 0.5 * w + (p.value - lo) / (hi - lo) * w;
                }
            }
            tf
        } else {
            let (pts, w, l) = TransferFunction::preset("grayscale", phys_range).unwrap();
            TransferFunction::windowed(&pts, w, l).map_err(|e| anyhow!("{name}: {e}"))?
        };

        // Render settings.
        let r = &file.render;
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

        // Light.
        let l = &file.light;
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

        let camera =
            camera_from(&file.camera, &volume, 0.0).map_err(|e| cx.err("camera", e.0, e.1))?;

        // Clip planes and crop box.
        let mut settings = settings;
        let mut clip = ClipState::default();
        for (k, c) in file.clip_plane.iter().enumerate() {
            let pl = ClipPlane::new(DVec3::from(c.point), DVec3::from(c.normal))
                .map_err(|e| cx.table_err("clip_plane", k, e))?;
            clip.planes.push(pl);
        }
        if let Some(c) = &file.crop {
            clip.crop = Some((DVec3::from(c.min), DVec3::from(c.max)));
        }
        if let Err(e) = clip.validate() {
            let k = if clip.planes.len() > crate::render::MAX_CLIP_PLANES {
                cx.table_err("clip_plane", crate::render::MAX_CLIP_PLANES, e)
            } else {
                cx.err("crop", "min", e)
            };
            bail!(k);
        }
        settings.clip = clip;

        // Meshes.
        let mut instances = Vec::new();
        for (k, m) in file.mesh.iter().enumerate() {
            let mesh = match (&m.file, &m.shape) {
                (Some(f), None) => {
                    let path = resolve(f)?;
                    crate::geometry::load_mesh(&path).map_err(|e| cx.table_err("mesh", k, e))?
                }
                (None, Some(sh)) => {
                    let n = m.segments.unwrap_or(48);
                    if !(3..=4096).contains(&n) {
                        bail!(cx.table_err("mesh", k, format!("segments {n} must be in 3..=4096")));
                    }
                    match sh.as_str() {
                        "cube" => Mesh::cube(),
                        "sphere" => Mesh::sphere(n),
                        "cylinder" => Mesh::cylinder(n),
                        other => bail!(cx.table_err(
                            "mesh",
                            k,
                            format!("unknown shape '{other}' (cube, sphere, cylinder)")
                        )),
                    }
                }
                _ => bail!(cx.table_err("mesh", k, "give exactly one of `file` or `shape`")),
            };
            let transform = if let Some(mx) = m.matrix {
                if m.translate.is_some() || m.rotate.is_some() || m.scale.is_some() {
                    bail!(cx.table_err(
                        "mesh",
                        k,
                        "give either `matrix` or translate/rotate/scale"
                    ));
                }
                glam::DMat4::from_cols_array_2d(&mx).transpose()
            } else {
                let sc = match m.scale {
                    None => DVec3::ONE,
                    Some(Scale::Uniform(x)) => DVec3::splat(x),
                    Some(Scale::Axes(a)) => DVec3::from(a),
                };
                crate::geometry::transform(
                    DVec3::from(m.translate.unwrap_or([0.0; 3])),
                    DVec3::from(m.rotate.unwrap_or([0.0; 3])),
                    sc,
                )
            };
            let material = Material {
                color: m.color.unwrap_or(Material::default().color),
                ambient: m.ambient.unwrap_or(light.ambient),
                diffuse: m.diffuse.unwrap_or(light.diffuse),
                specular: m.specular.unwrap_or(light.specular),
                shininess: m.shininess.unwrap_or(light.shininess),
            };
            let vals = material
                .color
                .iter()
                .chain(&[
                    material.ambient,
                    material.diffuse,
                    material.specular,
                    material.shininess,
                ])
                .copied()
                .collect::<Vec<f64>>();
            if vals.iter().any(|x| !x.is_finite() || *x < 0.0) {
                bail!(cx.table_err(
                    "mesh",
                    k,
                    "color and material parameters must be finite and >= 0"
                ));
            }
            instances.push(MeshInstance {
                mesh,
                transform,
                material,
            });
        }
        let geometry = if instances.is_empty() {
            None
        } else {
            Some(std::sync::Arc::new(
                Geometry::new(&instances).map_err(|e| anyhow!("{name}: [[mesh]]: {e}"))?,
            ))
        };
        Ok(Scene {
            geometry,
            name: name.to_string(),
            volume,
            tf,
            value_map,
            camera,
            light,
            settings,
            camera_spec: file.camera,
        })
    }

    /// A frame of this scene seen by `camera` with `settings` (one submission).
    pub fn frame<'a>(
        &'a self,
        camera: &'a Camera,
        settings: &'a RenderSettings,
    ) -> crate::render::Frame<'a> {
        crate::render::Frame {
            volume: &self.volume,
            tf: &self.tf,
            value_map: self.value_map,
            camera,
            light: &self.light,
            settings,
            split_passes: false,
            geometry: self.geometry.as_deref(),
            readback_hdr: true,
        }
    }

    /// The camera turned by `extra_azimuth` degrees (orbit cameras), for
    /// the bench's slowly orbiting camera.
    pub fn orbited(&self, extra_azimuth: f64) -> Camera {
        camera_from(&self.camera_spec, &self.volume, extra_azimuth).unwrap_or(self.camera)
    }
}

/// Builds the camera; errors name the key.
pub fn camera_from(
    c: &CameraSection,
    volume: &Volume,
    extra_azimuth: f64,
) -> std::result::Result<Camera, (&'static str, String)> {
    let fov = c.fov.unwrap_or(30.0);
    if !(fov > 0.0 && fov < 179.0) {
        return Err(("fov", format!("{fov} must be in (0, 179) degrees")));
    }
    let target = DVec3::from(c.target.unwrap_or([0.0; 3]));
    let radius = 0.5 * volume.extent().length();
    let mut cam = if let Some(eye) = c.eye {
        let eye = DVec3::from(eye);
        let dist = (target - eye).length();
        let up = DVec3::from(c.up.unwrap_or([0.0, 0.0, 1.0]));
        let rot = glam::DQuat::from_rotation_z(extra_azimuth.to_radians());
        Camera {
            eye: target + rot * (eye - target),
            target,
            up,
            fov_y: fov,
            near: (dist * 1e-3).max(1e-4),
            far: dist * 10.0 + 2.0 * radius + 1.0,
        }
    } else {
        if c.up.is_some() {
            return Err(("up", "`up` is only used with `eye` (look-at mode)".into()));
        }
        let dist = c
            .distance
            .unwrap_or_else(|| 1.05 * radius / (0.5 * fov.to_radians()).sin());
        if !(dist > 0.0 && dist.is_finite()) {
            return Err(("distance", format!("{dist} must be positive")));
        }
        let mut cam = Camera::orbit(
            target,
            c.azimuth.unwrap_or(30.0) + extra_azimuth,
            c.elevation.unwrap_or(20.0),
            dist,
            fov,
        );
        cam.far = dist * 10.0 + 2.0 * radius + 1.0;
        cam
    };
    if let Some(n) = c.near {
        cam.near = n;
    }
    if let Some(f) = c.far {
        cam.far = f;
    }
    cam.validate().map_err(|e| {
        let key = if e.contains("near") {
            "near"
        } else if e.contains("fov") {
            "fov"
        } else {
            "eye"
        };
        (key, e)
    })?;
    Ok(cam)
}
