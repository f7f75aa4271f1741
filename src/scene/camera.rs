//! The `[camera]` table: an orbit around the target or a look-at camera.

use crate::model::Camera;
use crate::volume::Volume;
use glam::DVec3;
use serde::Deserialize;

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
