//! The pinhole camera shared by the GPU passes and the CPU reference.
//!
//! Right-handed world; the camera looks along -z of its own frame. Pixel
//! (x, y) (row 0 at the top) has its centre at NDC
//! ((2(x + 0.5)/W - 1), (2(y + 0.5)/H - 1)) with NDC y pointing down, as in
//! Vulkan; `fov_y` is the vertical field of view.

use glam::{DMat4, DVec3, DVec4};

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    pub eye: DVec3,
    pub target: DVec3,
    pub up: DVec3,
    /// Vertical field of view in degrees.
    pub fov_y: f64,
    pub near: f64,
    pub far: f64,
}

impl Camera {
    /// A camera on a sphere around `target`: azimuth about +z from +x,
    /// elevation above the xy plane, both in degrees; up is +z.
    pub fn orbit(target: DVec3, azimuth: f64, elevation: f64, distance: f64, fov_y: f64) -> Camera {
        let (az, el) = (azimuth.to_radians(), elevation.to_radians());
        let dir = DVec3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin());
        let eye = target + dir * distance;
        let up = if el.cos().abs() < 1e-6 {
            DVec3::new(-az.cos(), -az.sin(), 0.0) * el.sin().signum()
        } else {
            DVec3::Z
        };
        Camera {
            eye,
            target,
            up,
            fov_y,
            near: (distance * 1e-3).max(1e-4),
            far: distance * 10.0 + 1.0,
        }
    }

    /// Orthonormal (right, up, forward) frame.
    pub fn basis(&self) -> (DVec3, DVec3, DVec3) {
        let f = (self.target - self.eye).normalize();
        let mut r = f.cross(self.up);
        if r.length_squared() < 1e-20 {
            r = f.cross(if f.z.abs() < 0.9 { DVec3::Z } else { DVec3::X });
        }
        let r = r.normalize();
        let u = r.cross(f);
        (r, u, f)
    }

    /// The anchor plane of the GPU's pixel rays (`glsl/include/pixel_ray.glsl`):
    /// through `centre`, perpendicular to the view direction. Returns the
    /// eye's foot on it and its signed distance ahead of the eye; rays are
    /// parameterized from their crossing of this plane, so positions near
    /// the volume stay exact in f32 however far the eye is.
    pub fn ray_anchor(&self, centre: DVec3) -> (DVec3, f64) {
        let f = self.basis().2;
        let d = (centre - self.eye).dot(f);
        (self.eye + f * d, d)
    }

    /// Eye distance at which the ray through pixel (x, y) crosses the
    /// anchor plane `d` ahead of the eye (`ray_anchor`).
    pub fn anchor_distance(&self, d: f64, x: f64, y: f64, width: u32, height: u32) -> f64 {
        d / self.ray_dir(x, y, width, height).dot(self.basis().2)
    }

    /// Unit direction of the ray through the centre of pixel (x, y).
    pub fn ray_dir(&self, x: f64, y: f64, width: u32, height: u32) -> DVec3 {
        let (r, u, f) = self.basis();
        let t = (0.5 * self.fov_y.to_radians()).tan();
        let aspect = width as f64 / height as f64;
        let nx = 2.0 * (x + 0.5) / width as f64 - 1.0;
        let ny = 2.0 * (y + 0.5) / height as f64 - 1.0;
        (f + r * (nx * t * aspect) - u * (ny * t)).normalize()
    }

    pub fn view(&self) -> DMat4 {
        let (r, u, f) = self.basis();
        let e = self.eye;
        DMat4::from_cols(
            DVec4::new(r.x, u.x, -f.x, 0.0),
            DVec4::new(r.y, u.y, -f.y, 0.0),
            DVec4::new(r.z, u.z, -f.z, 0.0),
            DVec4::new(-r.dot(e), -u.dot(e), f.dot(e), 1.0),
        )
    }

    /// Vulkan projection: clip y down, reversed depth: 1 at `near`, 0 at
    /// `far` (depth = n (f - d) / ((f - n) d) at eye distance d along the
    /// view axis). Floating-point depth is densest near 0, so reversed Z
    /// resolves faces at any distance however small the near plane: with
    /// the conventional mapping, near = 1e-7 of a distance of 130 put every
    /// face at depth 1 - 8e-10, which rounds to 1.0 in D32 (holes).
    pub fn proj(&self, aspect: f64) -> DMat4 {
        let t = 1.0 / (0.5 * self.fov_y.to_radians()).tan();
        let (n, f) = (self.near, self.far);
        DMat4::from_cols(
            DVec4::new(t / aspect, 0.0, 0.0, 0.0),
            DVec4::new(0.0, -t, 0.0, 0.0),
            DVec4::new(0.0, 0.0, n / (f - n), -1.0),
            DVec4::new(0.0, 0.0, n * f / (f - n), 0.0),
        )
    }

    pub fn view_proj(&self, width: u32, height: u32) -> DMat4 {
        self.proj(width as f64 / height as f64) * self.view()
    }

    /// Checks the camera is usable; names the problem otherwise.
    pub fn validate(&self) -> Result<(), String> {
        let vals = [self.eye, self.target, self.up];
        if vals.iter().any(|v| !v.is_finite()) {
            return Err("camera eye, target and up must be finite".into());
        }
        if (self.target - self.eye).length() < 1e-12 {
            return Err("camera eye and target coincide".into());
        }
        if !(self.fov_y > 0.0 && self.fov_y < 179.0) {
            return Err(format!(
                "camera fov {} must be in (0, 179) degrees",
                self.fov_y
            ));
        }
        if !(self.near > 0.0 && self.far > self.near && self.far.is_finite()) {
            return Err(format!(
                "camera near {} and far {} must satisfy 0 < near < far",
                self.near, self.far
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn projection_matches_ray_dir() {
        // A point along a pixel's ray projects back onto that pixel centre.
        let c = Camera::orbit(DVec3::ZERO, 30.0, 20.0, 5.0, 40.0);
        let (w, h) = (64, 48);
        let vp = c.view_proj(w, h);
        for &(x, y) in &[(0.0, 0.0), (31.0, 20.0), (63.0, 47.0)] {
            let p = c.eye + c.ray_dir(x, y, w, h) * 3.0;
            let q = vp * p.extend(1.0);
            let (nx, ny) = (q.x / q.w, q.y / q.w);
            assert!((nx - (2.0 * (x + 0.5) / w as f64 - 1.0)).abs() < 1e-12);
            assert!((ny - (2.0 * (y + 0.5) / h as f64 - 1.0)).abs() < 1e-12);
            assert!(q.z / q.w > 0.0 && q.z / q.w < 1.0);
            // Reversed depth: nearer points have larger depth.
            let q2 = vp * (c.eye + c.ray_dir(x, y, w, h) * 4.0).extend(1.0);
            assert!(q2.z / q2.w < q.z / q.w);
        }
    }
}
