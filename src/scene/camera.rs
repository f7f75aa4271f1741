//! The `[camera]` table: an orbit around the target or a look-at camera.

use crate::model::Camera;
use crate::volume::Volume;
use glam::DVec3;
use serde::{Deserialize, Serialize};

#[derive(Debug, Default, Deserialize, Serialize, Clone)]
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

/// The world box of the bricks the transfer function makes active (a
/// brick's value range, apron included, reaches non-zero opacity: the DVR
/// classification of `residency`): bricks of 32 voxels for volumes in
/// memory, the cache's own bricks for brick caches (the same boxes at the
/// default brick size). `None` for virtual volumes (no stored voxels to
/// classify here), when nothing is visible, or when the active bricks span
/// nearly the whole volume (diagonal ≥ 90 %).
pub fn visible_box(
    volume: &Volume,
    tf: &crate::tf::TransferFunction,
    value_map: crate::model::ValueMap,
) -> Option<(DVec3, DVec3)> {
    use crate::volume::brick::{BrickSource, DEFAULT_APRON};
    let (brick, mm) = match &volume.cache {
        Some(c) => (c.layout().brick, c.brick_min_max().to_vec()),
        None if volume.data.is_empty() => return None,
        None => (32, brick_min_max(volume, 32, DEFAULT_APRON)),
    };
    let d = volume.dims;
    let g = [
        d[0].div_ceil(brick),
        d[1].div_ceil(brick),
        d[2].div_ceil(brick),
    ];
    let (mut bmin, mut bmax) = ([usize::MAX; 3], [0usize; 3]);
    for (i, &(mn, mx)) in mm.iter().enumerate() {
        let phys = |x: f64| value_map.slope * x + value_map.intercept;
        let (a, b) = (phys(mn), phys(mx));
        if tf.max_opacity(a.min(b), a.max(b)) > 0.0 {
            let c = [i % g[0], (i / g[0]) % g[1], i / (g[0] * g[1])];
            for k in 0..3 {
                bmin[k] = bmin[k].min(c[k]);
                bmax[k] = bmax[k].max(c[k]);
            }
        }
    }
    if bmin[0] == usize::MAX {
        return None;
    }
    let sp = DVec3::from(volume.spacing);
    let v0 = volume.box_min();
    let corner = |c: [usize; 3]| DVec3::new(c[0] as f64, c[1] as f64, c[2] as f64);
    let lo = v0 + corner(bmin.map(|b| b * brick)) * sp;
    let hi = v0 + corner([0, 1, 2].map(|k| ((bmax[k] + 1) * brick).min(d[k]))) * sp;
    if (hi - lo).length() >= 0.9 * volume.extent().length() {
        return None;
    }
    Some((lo, hi))
}

/// Per brick of `brick` voxels (x fastest): (min, max) of the stored values
/// over the brick and `apron` voxels around it, clamped to the volume (as
/// the pyramid's level 0 and a brick cache's table hold them).
fn brick_min_max(volume: &Volume, brick: usize, apron: usize) -> Vec<(f64, f64)> {
    let d = volume.dims;
    let g = [
        d[0].div_ceil(brick),
        d[1].div_ceil(brick),
        d[2].div_ceil(brick),
    ];
    let mut out = Vec::with_capacity(g[0] * g[1] * g[2]);
    let span =
        |b: usize, k: usize| (b * brick).saturating_sub(apron)..((b + 1) * brick + apron).min(d[k]);
    for bz in 0..g[2] {
        for by in 0..g[1] {
            for bx in 0..g[0] {
                let (mut mn, mut mx) = (f64::INFINITY, f64::NEG_INFINITY);
                for z in span(bz, 2) {
                    for y in span(by, 1) {
                        let row = d[0] * (y + d[1] * z);
                        for x in span(bx, 0) {
                            let v = volume.data.get(row + x);
                            mn = mn.min(v);
                            mx = mx.max(v);
                        }
                    }
                }
                out.push((mn, mx));
            }
        }
    }
    out
}

/// Builds the camera; errors name the key. `framing`: the box a default
/// orbit camera (no `target`, `distance` or `eye`) centres on and fits
/// instead of the whole volume (`visible_box`).
pub fn camera_from(
    c: &CameraSection,
    volume: &Volume,
    extra_azimuth: f64,
    framing: Option<(DVec3, DVec3)>,
) -> std::result::Result<Camera, (&'static str, String)> {
    let fov = c.fov.unwrap_or(30.0);
    if !(fov > 0.0 && fov < 179.0) {
        return Err(("fov", format!("{fov} must be in (0, 179) degrees")));
    }
    let radius = 0.5 * volume.extent().length();
    // The default near plane: 1/1000 of the eye's distance, at least 1e-4
    // voxel of the smallest spacing (a floor in world units would clip,
    // or hide, a volume of tiny spacing: 1e-4 is the whole of 100 voxels
    // of spacing 1e-6).
    let near_floor = 1e-4 * crate::model::min_spacing(volume);
    let framing = framing.filter(|_| c.target.is_none() && c.distance.is_none() && c.eye.is_none());
    let target = match (c.target, framing) {
        (Some(t), _) => DVec3::from(t),
        (None, Some((lo, hi))) => 0.5 * (lo + hi),
        (None, None) => DVec3::ZERO,
    };
    let fit_radius = framing.map_or(radius, |(lo, hi)| 0.5 * (hi - lo).length());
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
            near: (dist * 1e-3).max(near_floor),
            far: dist * 10.0 + 2.0 * radius + 1.0,
        }
    } else {
        if c.up.is_some() {
            return Err(("up", "`up` is only used with `eye` (look-at mode)".into()));
        }
        let dist = c
            .distance
            .unwrap_or_else(|| 1.05 * fit_radius / (0.5 * fov.to_radians()).sin());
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
        cam.near = (dist * 1e-3).max(near_floor);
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
