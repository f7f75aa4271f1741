//! The `[[mesh]]` tables: OBJ/PLY/glTF files or built-in shapes, their transforms and materials.

use super::Ctx;
use crate::geometry::{Geometry, Material, Mesh, MeshInstance};
use crate::model::Light;
use anyhow::{anyhow, bail, Result};
use glam::DVec3;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// A mesh scale: one factor or one per axis.
#[derive(Debug, Deserialize, Serialize, Clone, Copy)]
#[serde(untagged)]
pub enum Scale {
    Uniform(f64),
    Axes([f64; 3]),
}

#[derive(Debug, Default, Deserialize, Serialize, Clone)]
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

pub(crate) fn build(
    meshes: &[MeshSection],
    cx: &Ctx,
    resolve: &dyn Fn(&str) -> Result<PathBuf>,
    light: &Light,
) -> Result<Option<std::sync::Arc<Geometry>>> {
    let name = cx.name;
    // Meshes.
    let mut instances = Vec::new();
    for (k, m) in meshes.iter().enumerate() {
        let mesh = match (&m.file, &m.shape) {
            (Some(f), None) => {
                let path = resolve(f)?;
                crate::geometry::load_mesh(&path).map_err(|e| cx.table_err("mesh", k, e))?
            }
            (None, Some(sh)) => {
                let n = m.segments.unwrap_or(48);
                // 1024 segments make a sphere of 2 million triangles
                // (~200 MB with the reference's BVH); beyond that a shape
                // is a memory hazard, not a smoother mesh.
                if !(3..=1024).contains(&n) {
                    bail!(cx.table_err("mesh", k, format!("segments {n} must be in 3..=1024")));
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
                bail!(cx.table_err("mesh", k, "give either `matrix` or translate/rotate/scale"));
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
    Ok(geometry)
}
