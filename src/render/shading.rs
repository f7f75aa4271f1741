//! Blinn-Phong on a volume sample, the CPU twin of `glsl/include/shading.glsl`
//! (a test pins the two together through GPU-vs-reference images).

use glam::DVec3;

/// Light and material, as in the scene file's `[light]`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Light {
    /// Unit vector toward the light (world); `None` = headlight (toward the camera).
    pub direction: Option<DVec3>,
    pub intensity: f64,
    pub ambient: f64,
    pub diffuse: f64,
    pub specular: f64,
    pub shininess: f64,
}

impl Default for Light {
    fn default() -> Self {
        Light {
            direction: None,
            intensity: 1.0,
            ambient: 0.25,
            diffuse: 0.7,
            specular: 0.3,
            shininess: 32.0,
        }
    }
}

/// Shades associated colour `c` with alpha `a` at a sample with gradient
/// `grad`; `view` points toward the eye, `l` toward the light;
/// gradients of length <= `eps` have no direction.
pub fn shade(
    c: [f64; 3],
    a: f64,
    grad: DVec3,
    view: DVec3,
    l: DVec3,
    light: &Light,
    eps: f64,
) -> [f64; 3] {
    let i = light.intensity;
    let g = grad.length();
    if g <= eps {
        let k = i * (light.ambient + light.diffuse);
        return [c[0] * k, c[1] * k, c[2] * k];
    }
    let mut n = -grad / g;
    if n.dot(view) < 0.0 {
        n = -n;
    }
    let ndl = n.dot(l);
    let diff = ndl.max(0.0);
    let hv = l + view;
    let spec = if ndl > 0.0 && hv.length_squared() > 1e-12 {
        n.dot(hv.normalize()).max(0.0).powf(light.shininess)
    } else {
        0.0
    };
    let k = light.ambient + light.diffuse * diff;
    let s = light.specular * a * spec;
    [i * (c[0] * k + s), i * (c[1] * k + s), i * (c[2] * k + s)]
}
