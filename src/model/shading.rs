//! Blinn-Phong on a volume sample or a mesh surface, the CPU twin of
//! `glsl/include/shading.glsl` (tests pin the two together through
//! GPU-vs-reference images).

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

/// Two-sided Blinn-Phong: unit normal `n` is flipped toward `view` (unit,
/// toward the eye); `l` points toward the light; `c` is the associated
/// colour with alpha `a`; k = (ambient, diffuse, specular, shininess).
pub fn blinn_phong(
    c: [f64; 3],
    a: f64,
    n: DVec3,
    view: DVec3,
    l: DVec3,
    intensity: f64,
    k: [f64; 4],
) -> [f64; 3] {
    let n = if n.dot(view) < 0.0 { -n } else { n };
    let ndl = n.dot(l);
    let diff = ndl.max(0.0);
    let hv = l + view;
    let spec = if ndl > 0.0 && hv.length_squared() > 1e-12 {
        n.dot(hv.normalize()).max(0.0).powf(k[3])
    } else {
        0.0
    };
    let kd = k[0] + k[1] * diff;
    let s = k[2] * a * spec;
    let i = intensity;
    [
        i * (c[0] * kd + s),
        i * (c[1] * kd + s),
        i * (c[2] * kd + s),
    ]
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
    let k = [
        light.ambient,
        light.diffuse,
        light.specular,
        light.shininess,
    ];
    blinn_phong(c, a, -grad / g, view, l, i, k)
}
