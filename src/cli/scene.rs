//! `rtvg scene`: the scene as rtvg resolves it — the volume and its value
//! map, the transfer function's control points in data units (whatever
//! form the file gave: points, a preset, window/level, ParaView JSON), the
//! camera as look-at, the light, the render settings, styles, clipping,
//! illumination and meshes, every default explicit — serialized as a
//! scene file on standard output (`Scene::to_toml`; `rtvg scene VOLUME >
//! s.toml` starts a scene from a bare volume), or as JSON (`--json`) for
//! tools that set up another renderer with the same scene
//! (`tools/vtk_compare.py`).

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
    let outs: Vec<&Path> = json
        .iter()
        .chain(&write_volume)
        .map(|p| p.as_path())
        .collect();
    check_scene_outputs(&s, &outs)?;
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
        None => out!("{}", s.to_toml(scene.as_deref())?),
    }
    Ok(())
}
