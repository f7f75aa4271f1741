//! The `[volume]` table: a file (NRRD, MHD/MHA, raw + sidecar or dims/dtype) or a generated field, its spacing and value map.

use super::Ctx;
use crate::model::ValueMap;
use crate::volume::{DType, Generated, GeneratedKind, RawSpec, Volume};
use anyhow::{bail, Result};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

#[derive(Debug, Default, Deserialize, Serialize, Clone)]
#[serde(deny_unknown_fields)]
pub struct VolumeSection {
    pub file: Option<String>,
    /// A DICOM series as a list of slice files (sorted by position when
    /// read; the order given does not matter).
    pub files: Option<Vec<String>>,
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
    /// "anatomical" (default): a file's orientation (NIfTI sform/qform,
    /// DICOM ImageOrientationPatient) reorders the voxels into RAS+;
    /// "storage": voxels as stored.
    pub orientation: Option<String>,
    /// The voxels are a signed distance field: `blend = "iso"` sphere-traces
    /// it (steps of max(step, |f - iso| / L)).
    pub sdf: Option<bool>,
}

pub(crate) fn build(
    v: &VolumeSection,
    cx: &Ctx,
    resolve: &dyn Fn(&str) -> Result<PathBuf>,
) -> Result<(Volume, ValueMap)> {
    let name = cx.name;
    let reorient = match v.orientation.as_deref() {
        None | Some("anatomical") => true,
        Some("storage") => false,
        Some(o) => bail!(cx.err(
            "volume",
            "orientation",
            format!("{o:?} is not \"anatomical\" or \"storage\"")
        )),
    };
    // Volume.
    let mut volume = if let Some(list) = &v.files {
        if v.file.is_some() || v.generate.is_some() {
            bail!(cx.err(
                "volume",
                "files",
                "give one of `file`, `files` or `generate`"
            ));
        }
        let paths = list
            .iter()
            .map(|f| resolve(f))
            .collect::<Result<Vec<_>>>()?;
        let mut vol =
            Volume::open_dicom_files(&paths, reorient).map_err(|e| cx.err("volume", "files", e))?;
        if let Some(sp) = v.spacing {
            crate::volume::check_spacing(Path::new(name), sp)
                .map_err(|e| cx.err("volume", "spacing", e))?;
            vol.spacing = sp;
            vol.notes.retain(|m| !m.contains("no spacing"));
        }
        vol
    } else {
        match (&v.file, &v.generate) {
            (Some(_), Some(_)) => bail!(cx.err(
                "volume",
                "generate",
                "give either `file` or `generate`, not both"
            )),
            (None, None) => bail!("{name}: [volume] needs `file`, `files` or `generate`"),
            (None, Some(kind)) => {
                let dims = v.dims.unwrap_or([128, 128, 128]);
                let g = Generated {
                    kind: *kind,
                    dims,
                    spacing: v.spacing.unwrap_or([1.0; 3]),
                };
                // Each error under its own key: the spacing, the field's
                // parameters, then the grid.
                crate::volume::check_spacing(
                    Path::new(&format!("generated:{}", kind.name())),
                    g.spacing,
                )
                .map_err(|e| cx.err("volume", "spacing", e))?;
                kind.check().map_err(|e| cx.err("volume", "generate", e))?;
                // Virtual: never stored, bricks evaluated from the field when
                // uploaded (volumes far larger than memory).
                if v.virtual_ == Some(true) {
                    g.build_virtual()
                } else {
                    g.build()
                }
                .map_err(|e| cx.err("volume", "dims", e))?
            }
            (Some(f), None) => {
                if v.virtual_.is_some() {
                    bail!(cx.err("volume", "virtual", "only generated volumes can be virtual"));
                }
                let path = resolve(f)?;
                // With dims and dtype in the scene, a sidecar beside the file
                // still supplies what the scene leaves out (spacing, endian,
                // offset), rather than 1, 1, 1 silently replacing its spacing.
                let mut notes = Vec::new();
                let raw = match (v.dims, v.dtype) {
                    (Some(dims), Some(dtype)) => {
                        let side = match crate::volume::sidecar(&path) {
                            Some(sc) => {
                                let (spec, n) = crate::volume::read_sidecar(&sc)
                                    .map_err(|e| cx.err("volume", "file", e))?;
                                if spec.dims != dims || spec.dtype != dtype {
                                    notes.push(format!(
                                    "{}: the scene's dims {dims:?} / dtype {dtype} override the sidecar's {:?} / {}",
                                    sc.display(),
                                    spec.dims,
                                    spec.dtype
                                ));
                                }
                                notes.extend(n.into_iter().filter(|m| {
                                    !(v.spacing.is_some() && m.contains("no spacing"))
                                }));
                                Some(spec)
                            }
                            None => {
                                if v.spacing.is_none() {
                                    notes.push(crate::volume::no_spacing_note(
                                        &path,
                                        "headerless, no sidecar and no `spacing` in the scene",
                                    ));
                                }
                                None
                            }
                        };
                        Some(RawSpec {
                            dims,
                            dtype,
                            spacing: v
                                .spacing
                                .or(side.as_ref().map(|s| s.spacing))
                                .unwrap_or([1.0; 3]),
                            endian: v
                                .endian
                                .clone()
                                .or(side.as_ref().map(|s| s.endian.clone()))
                                .unwrap_or_else(|| "little".into()),
                            offset: v.offset.or(side.as_ref().map(|s| s.offset)).unwrap_or(0),
                        })
                    }
                    (None, None) => None,
                    _ => bail!(cx.err(
                        "volume",
                        "dims",
                        "a headerless raw file needs both `dims` and `dtype`"
                    )),
                };
                let mut vol = Volume::open_oriented(&path, raw.as_ref(), reorient)
                    .map_err(|e| cx.err("volume", "file", e))?;
                vol.notes.extend(notes);
                if let Some(sp) = v.spacing {
                    crate::volume::check_spacing(&path, sp)
                        .map_err(|e| cx.err("volume", "spacing", e))?;
                    vol.spacing = sp;
                    // The scene's spacing answers a missing one.
                    vol.notes.retain(|m| !m.contains("no spacing"));
                }
                vol
            }
        }
    };
    if volume.name.is_empty() {
        volume.name = name.to_string();
    }
    // The scene's slope/intercept, else the file's own rescale (NIfTI).
    let (fs, fi) = volume.value_map.unwrap_or((1.0, 0.0));
    let value_map = ValueMap {
        slope: v.slope.unwrap_or(fs),
        intercept: v.intercept.unwrap_or(fi),
    };
    if !(value_map.slope.is_finite() && value_map.slope != 0.0) {
        bail!(cx.err("volume", "slope", "must be finite and non-zero"));
    }
    if !value_map.intercept.is_finite() {
        bail!(cx.err("volume", "intercept", "must be finite"));
    }
    Ok((volume, value_map))
}
