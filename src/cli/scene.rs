//! `rtvg scene`: the scene as rtvg resolves it — volume, value map, the
//! transfer function's control points in data units (whatever form the
//! file gave: points, a preset, window/level, ParaView JSON), the camera,
//! the light's direction, the render settings — as a commented scene file
//! on standard output (`rtvg scene VOLUME > s.toml` starts a scene from a
//! bare volume), or as JSON (`--json`) for tools that set up another
//! renderer with the same scene (`tools/vtk_compare.py`).

#[allow(unused_imports)]
use super::*;
use crate::model::light_direction;
use serde_json::json;

#[derive(Args)]
pub struct SceneArgs {
    /// A scene file (.toml) or a volume file alone (default: the built-in scene).
    pub scene: Option<PathBuf>,
    /// Write the resolved scene as JSON here (instead of the scene file on
    /// standard output).
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Also write the volume as the scene resolved it (stored values, the
    /// scene's spacing) to this gzip NRRD file, whatever format it came
    /// from (not for brick caches or virtual volumes, which hold no voxels).
    #[arg(long)]
    pub write_volume: Option<PathBuf>,
    #[command(flatten)]
    pub over: Overrides,
}

pub fn run(args: SceneArgs) -> Result<()> {
    let SceneArgs {
        scene,
        json,
        write_volume,
        over,
    } = args;
    let inputs: Vec<&Path> = scene.iter().map(|p| p.as_path()).collect();
    for out in json.iter().chain(&write_volume) {
        crate::output::check_output(out, &inputs)?;
    }
    if let Some(out) = &write_volume {
        let ext = out.extension().and_then(|e| e.to_str()).unwrap_or("");
        if ext != "nrrd" {
            bail!("{}: --write-volume writes NRRD (.nrrd)", out.display());
        }
    }
    let s = load_scene(scene.as_deref(), &over)?;
    if let Some(out) = &write_volume {
        if s.volume.cache.is_some() || s.volume.is_virtual() {
            bail!(
                "{}: the scene's volume ({}) is a brick cache or virtual and holds no voxels to write",
                out.display(),
                s.volume.name
            );
        }
        crate::output::write_atomic(out, |tmp| Ok(s.volume.write_nrrd(tmp, true)?))?;
        errln!("wrote {}", out.display());
    }
    let v = &s.volume;
    let c = &s.camera;
    let st = &s.settings;
    let l = &s.light;
    let v3 = |d: glam::DVec3| [d.x, d.y, d.z];
    let value = json!({
        "name": s.name,
        "volume": {
            "name": v.name,
            "dims": v.dims,
            "dtype": v.dtype().to_string(),
            "spacing": v.spacing,
            "stored_range": [v.range.0, v.range.1],
            "box_min": v3(v.box_min()),
            "box_max": v3(v.box_max()),
            "virtual": v.is_virtual(),
            "slope": s.value_map.slope,
            "intercept": s.value_map.intercept,
        },
        "transfer_function": {
            "points": s.tf.points.iter()
                .map(|p| [p.value, p.color[0], p.color[1], p.color[2], p.opacity])
                .collect::<Vec<_>>(),
            "domain": [s.tf.domain().0, s.tf.domain().1],
        },
        "camera": {
            "eye": v3(c.eye),
            "target": v3(c.target),
            "up": v3(c.up),
            "fov_y": c.fov_y,
            "near": c.near,
            "far": c.far,
            // The visible content's box a default orbit camera frames
            // (null: the whole volume).
            "framing": s.framing.map(|(lo, hi)| [v3(lo), v3(hi)]),
        },
        "light": {
            "direction": v3(light_direction(l, c)),
            "headlight": l.direction.is_none(),
            "intensity": l.intensity,
            "ambient": l.ambient,
            "diffuse": l.diffuse,
            "specular": l.specular,
            "shininess": l.shininess,
        },
        "render": {
            "width": st.width,
            "height": st.height,
            "step_voxels": st.step,
            "step_world": st.step_world(v),
            "opacity_unit_world": st.unit(v),
            "blend": format!("{:?}", st.blend).to_lowercase(),
            "shading": st.shading,
            "preintegrated": st.preintegrated,
            "jitter": st.jitter,
            "early_termination": st.early_termination,
            "background": st.background,
            "exposure": st.exposure,
            "tonemap": format!("{:?}", st.tonemap).to_lowercase(),
            "gradients": format!("{:?}", st.gradients).to_lowercase(),
            "iso_value": st.iso_value,
            "isosurfaces": st.isosurfaces.iter().map(|i| serde_json::json!({
                "value": i.value,
                "opacity": i.opacity,
                "color": i.color.unwrap_or_else(|| s.tf.eval(i.value).0),
            })).collect::<Vec<_>>(),
            "clip_planes": st.clip.planes.len(),
            "crop": st.clip.crop.is_some(),
        },
        "meshes": s.geometry.as_ref().map_or(0, |g| g.triangles.len()),
    });
    match json {
        Some(out) => write_json(&out, &value)?,
        None => out!("{}", scene_toml(&s, scene.as_deref())),
    }
    Ok(())
}

/// The resolved scene as a scene file, every value explicit and commented.
fn scene_toml(s: &Scene, from: Option<&Path>) -> String {
    let v = &s.volume;
    let c = &s.camera;
    let l = &s.light;
    let st = &s.settings;
    let f3 = |a: [f64; 3]| format!("[{}, {}, {}]", a[0], a[1], a[2]);
    let d3 = |d: glam::DVec3| f3([d.x, d.y, d.z]);
    let q = |p: &Path| toml_str(&p.display().to_string());
    let mut t = String::new();
    t += &format!(
        "# Written by `rtvg scene {}`: the scene as rtvg resolved it, every value\n# explicit. Edit freely; docs/scene-keys.md lists every key.\n\n",
        from.map_or("(default scene)".to_string(), |p| p.display().to_string())
    );
    t += "[volume]\n";
    match (&v.path, &v.analytic) {
        _ if !v.sources.is_empty() => {
            t += "files = [                # a DICOM series, slice by slice\n";
            for f in &v.sources {
                t += &format!("  {},\n", q(f));
            }
            t += "]\n";
        }
        (Some(p), _) => {
            t += &format!("file = {}\n", q(p));
            if !crate::volume::has_header(p) {
                t += &format!(
                    "dims = [{}, {}, {}]       # headerless raw\ndtype = \"{}\"\n",
                    v.dims[0],
                    v.dims[1],
                    v.dims[2],
                    v.dtype()
                );
            }
        }
        (None, Some(g)) => {
            t += &format!(
                "# a generated field ({}); copy `generate = {{ ... }}` from the original scene\ngenerate = {{ kind = \"{}\" }}\ndims = [{}, {}, {}]\n",
                g.kind.name(),
                g.kind.name(),
                v.dims[0],
                v.dims[1],
                v.dims[2]
            );
            if v.is_virtual() {
                t += "virtual = true\n";
            }
        }
        (None, None) => t += "# (a volume with no file)\n",
    }
    if let Some(o) = &v.orientation {
        t += &format!(
            "orientation = {}   # \"anatomical\": RAS+ from the file's axes; \"storage\": as stored. File axes: {}\n",
            if o.applied { "\"anatomical\"" } else { "\"storage\"" },
            o.describe()
        );
    }
    t += &format!("spacing = {}     # world units per voxel\n", f3(v.spacing));
    if s.settings.sphere_tracing {
        t += "sdf = true        # a signed distance field: blend = \"iso\" sphere-traces it\n";
    }
    let (a, b) = (
        s.value_map.slope * v.range.0 + s.value_map.intercept,
        s.value_map.slope * v.range.1 + s.value_map.intercept,
    );
    t += &format!(
        "slope = {}                # data = slope * stored + intercept (stored {}..{}, data {}..{})\nintercept = {}\n\n",
        s.value_map.slope, v.range.0, v.range.1, a.min(b), a.max(b), s.value_map.intercept
    );
    t += "[transfer_function]      # [value (data units), r, g, b, opacity], resolved from the scene's TF\npoints = [\n";
    for p in &s.tf.points {
        t += &format!(
            "  [{}, {}, {}, {}, {}],\n",
            p.value, p.color[0], p.color[1], p.color[2], p.opacity
        );
    }
    t += "]\n\n";
    t += &format!(
        "[camera]                 # look-at, as resolved (an orbit scene can use azimuth/elevation/distance instead)\neye = {}\ntarget = {}\nup = {}\nfov = {}                # vertical, degrees\nnear = {}\nfar = {}\n\n",
        d3(c.eye), d3(c.target), d3(c.up), c.fov_y, c.near, c.far
    );
    t += "[light]                  # Blinn-Phong\n";
    match l.direction {
        Some(d) => t += &format!("direction = {}   # toward the light (world)\n", d3(d)),
        None => t += "# direction = [1, 1, 1]  # omitted: a headlight\n",
    }
    t += &format!(
        "intensity = {}\nambient = {}\ndiffuse = {}\nspecular = {}\nshininess = {}\n\n",
        l.intensity, l.ambient, l.diffuse, l.specular, l.shininess
    );
    let lower = |x: String| x.to_lowercase();
    t += &format!(
        "[render]\nwidth = {}\nheight = {}\nstep = {}               # voxels of the smallest spacing\nblend = \"{}\"\nshading = {}\npreintegrated = {}\njitter = {}\nearly_termination = {}\nbackground = [{}, {}, {}, {}]\nexposure = {}\ntonemap = \"{}\"\ngradients = \"{}\"\n",
        st.width,
        st.height,
        st.step,
        lower(format!("{:?}", st.blend)),
        st.shading,
        st.preintegrated,
        st.jitter,
        st.early_termination,
        st.background[0],
        st.background[1],
        st.background[2],
        st.background[3],
        st.exposure,
        lower(format!("{:?}", st.tonemap)),
        if st.gradients == crate::model::Gradients::OnTheFly { "on-the-fly" } else { "precomputed" },
    );
    if st.blend == BlendMode::Iso || st.blend == BlendMode::Hybrid {
        t += &format!(
            "iso_value = {}\niso_refine = {}\niso_min_step = {}\niso_reconstruction = \"{}\"\n",
            st.iso_value,
            st.iso_refine,
            st.iso_min_step,
            match st.iso_reconstruction {
                crate::model::IsoReconstruction::CatmullRom => "catmull-rom",
                crate::model::IsoReconstruction::Trilinear => "trilinear",
            }
        );
        if st.blend == BlendMode::Iso {
            t += &format!(
                "iso_shading = \"{}\"\n",
                lower(format!("{:?}", st.iso_shading))
            );
        }
    }
    for i in &st.isosurfaces {
        t += &format!(
            "\n[[isosurface]]\nvalue = {}\nopacity = {}\n",
            i.value, i.opacity
        );
        if let Some(c) = i.color {
            t += &format!("color = [{}, {}, {}]\n", c[0], c[1], c[2]);
        }
    }
    let sty = &st.style;
    if !sty.is_plain() {
        t += "\n[style]\n";
        if let Some(m) = &sty.curvature_map {
            t += &format!(
                "curvature_map = \"{}\"\ncurvature_range = [{}, {}]\ncurvature_colormap = {}\n",
                m.measure.name(),
                m.range.0,
                m.range.1,
                toml_str(&m.source)
            );
        }
        if let Some(x) = &sty.curvature_tf {
            if x.regions.is_empty() {
                t += &format!("curvature_tf = {}\n", toml_str(&x.source));
            } else {
                t += "curvature_tf_regions = [\n";
                for r in &x.regions {
                    t += &format!(
                        "    {{ k1 = [{}, {}], k2 = [{}, {}], color = [{}, {}, {}], opacity = {} }},\n",
                        r.k1.0, r.k1.1, r.k2.0, r.k2.1, r.color[0], r.color[1], r.color[2], r.opacity
                    );
                }
                t += "]\n";
            }
            t += &format!("curvature_tf_range = {}\n", x.range);
        }
        if let Some(x) = &sty.sphere_map {
            t += &format!("sphere_map = {}\n", toml_str(&x.source));
        }
        if let Some(x) = &sty.tone {
            t += &format!(
                "tone = true\ntone_warm = [{}, {}, {}]\ntone_cool = [{}, {}, {}]\ntone_alpha = {}\ntone_beta = {}\n",
                x.warm[0], x.warm[1], x.warm[2], x.cool[0], x.cool[1], x.cool[2], x.alpha, x.beta
            );
        }
        if let Some(f) = &sty.curvature_flow {
            t += &format!(
                "curvature_flow = \"{}\"\nflow_blend = {}\nflow_length = {}\nflow_contrast = {}\nflow_iterations = {}\n",
                if f.along_k2 { "k2" } else { "k1" },
                f.blend,
                f.length,
                f.contrast,
                f.iterations
            );
        }
        if let Some(x) = &sty.style_tf {
            t += "style_tf = [\n";
            for &(value, l) in &x.nodes {
                t += &format!(
                    "    {{ value = {value}, style = {} }},\n",
                    toml_str(&x.layers[l].source)
                );
            }
            t += "]\n";
        }
        if let Some(g) = sty.style_gradient {
            t += &format!("style_gradient = {g}\n");
        }
        if let Some(px) = sty.style_contours {
            t += &format!("style_contours = true\ncontour_thickness = {px}\n");
        }
        if let Some(c) = &sty.contours {
            t += &match c.mode {
                crate::model::illustrate::ContourMode::Kindlmann { thickness } => {
                    format!("contours = \"kindlmann\"\ncontour_thickness = {thickness}\n")
                }
                crate::model::illustrate::ContourMode::Plain { threshold } => {
                    format!("contours = \"plain\"\ncontour_threshold = {threshold}\n")
                }
            };
            t += &format!(
                "contour_color = [{}, {}, {}]\n",
                c.color[0], c.color[1], c.color[2]
            );
        }
    }
    let more = resolved_tables(s);
    if !more.is_empty() {
        t += "\n";
        t += &more;
    }
    if s.geometry.is_some() {
        t += "\n# The original scene's [[mesh]] tables (files and transforms) are not repeated here.\n";
    }
    t
}

/// The clip planes, crop box, scattering and light sources as resolved,
/// serialized as TOML tables (their keys are the scene's: `scene::keys`).
fn resolved_tables(s: &Scene) -> String {
    use crate::model::phase::PhaseFunction;
    use crate::model::scatter::{LightKind, Shadows};
    use toml::{Table, Value};
    let num = |x: f64| Value::Float(x);
    let arr = |v: &[f64]| Value::Array(v.iter().map(|&x| Value::Float(x)).collect());
    let vec3 = |d: glam::DVec3| arr(&d.to_array());
    let mut doc = Table::new();
    let clip = &s.settings.clip;
    if !clip.planes.is_empty() {
        let planes = clip
            .planes
            .iter()
            .map(|p| {
                let mut t = Table::new();
                // dot(normal, x) + offset = 0 through point -offset * normal.
                t.insert("point".into(), vec3(-p.offset * p.normal));
                t.insert("normal".into(), vec3(p.normal));
                Value::Table(t)
            })
            .collect();
        doc.insert("clip_plane".into(), Value::Array(planes));
    }
    if let Some((lo, hi)) = clip.crop {
        let mut t = Table::new();
        t.insert("min".into(), vec3(lo));
        t.insert("max".into(), vec3(hi));
        doc.insert("crop".into(), Value::Table(t));
    }
    if let Some(sc) = &s.settings.scattering {
        let mut t = Table::new();
        let mut put = |k: &str, v: Value| {
            t.insert(k.to_string(), v);
        };
        let phase = match sc.phase {
            PhaseFunction::Isotropic => "isotropic",
            PhaseFunction::HenyeyGreenstein { g } => {
                put("g", num(g));
                "hg"
            }
            PhaseFunction::TwoTermHg { g1, g2, w } => {
                put("g", num(g1));
                put("g2", num(g2));
                put("weight", num(w));
                "two-term-hg"
            }
            PhaseFunction::CornetteShanks { g } => {
                put("g", num(g));
                "cornette-shanks"
            }
        };
        put("phase", Value::String(phase.into()));
        put("albedo", arr(&sc.albedo));
        put("emission", num(sc.emission));
        put("ambient", num(sc.ambient));
        let shadows = match sc.shadows {
            Shadows::None => "none",
            Shadows::Volume { cell, step } => {
                put("shadow_cell", Value::Integer(cell as i64));
                put("shadow_step", num(step));
                "volume"
            }
            Shadows::HalfAngle { texel } => {
                put("light_texel", num(texel));
                "half-angle"
            }
            Shadows::Deep {
                epsilon,
                resolution,
                tile,
                step,
                budget,
            } => {
                put("dsm_epsilon", num(epsilon));
                put("dsm_resolution", Value::Integer(resolution as i64));
                put("dsm_tile", Value::Integer(tile as i64));
                put("shadow_step", num(step));
                put("dsm_budget_mib", num(budget as f64 / 1048576.0));
                "deep"
            }
        };
        put("shadows", Value::String(shadows.into()));
        if let Some(cone) = sc.multiple {
            put("multiple_scattering", Value::Boolean(true));
            put("indirect_cone", num(cone));
        }
        if let Some((lo, hi)) = sc.surface {
            put("surface_range", arr(&[lo, hi]));
        }
        doc.insert("scattering".into(), Value::Table(t));
        let lights = sc
            .lights
            .iter()
            .map(|l| {
                let mut t = Table::new();
                match l.kind {
                    LightKind::Directional { toward } => t.insert("direction".into(), vec3(toward)),
                    LightKind::Point { position } => t.insert("position".into(), vec3(position)),
                };
                t.insert("intensity".into(), arr(&l.intensity));
                Value::Table(t)
            })
            .collect();
        doc.insert("light_source".into(), Value::Array(lights));
    }
    if doc.is_empty() {
        return String::new();
    }
    toml::to_string(&doc).unwrap_or_else(|e| format!("# (the tables could not be written: {e})\n"))
}

fn toml_str(s: &str) -> String {
    toml::Value::String(s.to_string()).to_string()
}
