//! The `[[clip_plane]]` tables and the `[crop]` box.

use super::Ctx;
use crate::model::{ClipPlane, ClipState, MAX_CLIP_PLANES};
use anyhow::{bail, Result};
use glam::DVec3;
use serde::{Deserialize, Serialize};

#[derive(Debug, Deserialize, Serialize, Clone)]
#[serde(deny_unknown_fields)]
pub struct ClipPlaneSection {
    pub point: [f64; 3],
    pub normal: [f64; 3],
}

#[derive(Debug, Deserialize, Serialize, Clone)]
#[serde(deny_unknown_fields)]
pub struct CropSection {
    pub min: [f64; 3],
    pub max: [f64; 3],
}

pub(crate) fn build(
    planes: &[ClipPlaneSection],
    crop: Option<&CropSection>,
    cx: &Ctx,
) -> Result<ClipState> {
    // Clip planes and crop box.
    let mut clip = ClipState::default();
    for (k, c) in planes.iter().enumerate() {
        let pl = ClipPlane::new(DVec3::from(c.point), DVec3::from(c.normal))
            .map_err(|e| cx.table_err("clip_plane", k, e))?;
        clip.planes.push(pl);
    }
    if let Some(c) = crop {
        clip.crop = Some((DVec3::from(c.min), DVec3::from(c.max)));
    }
    if let Err(e) = clip.validate() {
        let k = if clip.planes.len() > MAX_CLIP_PLANES {
            cx.table_err("clip_plane", MAX_CLIP_PLANES, e)
        } else {
            cx.err("crop", "min", e)
        };
        bail!(k);
    }

    Ok(clip)
}
