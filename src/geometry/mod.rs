//! Opaque polygonal geometry in the volume (lecture: "Enhancements (1)/(2)").
//!
//! Meshes are triangle lists loaded from OBJ (tobj) or PLY (ply-rs-bw), or
//! built-in shapes, each placed by a transform and given a Blinn-Phong
//! material. A scene's meshes are baked into one world-space triangle set
//! whose vertices are rounded to f32 once: the GPU rasterizes exactly these
//! triangles and the CPU reference intersects exactly these (in f64, through
//! a bounding-volume hierarchy), so the two see the same surfaces.

mod bvh;
mod load;
pub mod sdf;

pub use load::load_mesh;

use glam::{DMat3, DMat4, DVec3};

/// A triangle mesh in its own coordinates.
#[derive(Clone, Debug, Default)]
pub struct Mesh {
    /// Where it came from (file name or shape), for messages.
    pub name: String,
    pub positions: Vec<DVec3>,
    /// Per-vertex normals (same length as `positions`), if the file has them;
    /// otherwise triangles are shaded with their face normal.
    pub normals: Option<Vec<DVec3>>,
    pub triangles: Vec<[u32; 3]>,
}

impl Mesh {
    /// Checks indices, finiteness and degeneracy; names the first problem.
    pub fn validate(&self) -> Result<(), String> {
        if self.triangles.is_empty() {
            return Err(format!("{}: the mesh has no triangles", self.name));
        }
        if let Some(i) = self.positions.iter().position(|p| !p.is_finite()) {
            return Err(format!(
                "{}: vertex {} is not finite ({:?})",
                self.name,
                i + 1,
                self.positions[i].to_array()
            ));
        }
        if let Some(n) = &self.normals {
            if n.len() != self.positions.len() {
                return Err(format!(
                    "{}: {} normals for {} vertices",
                    self.name,
                    n.len(),
                    self.positions.len()
                ));
            }
            if let Some(i) = n.iter().position(|p| !p.is_finite()) {
                return Err(format!("{}: normal {} is not finite", self.name, i + 1));
            }
        }
        let nv = self.positions.len() as u32;
        for (k, t) in self.triangles.iter().enumerate() {
            if let Some(&i) = t.iter().find(|&&i| i >= nv) {
                return Err(format!(
                    "{}: triangle {} refers to vertex {} of {}",
                    self.name,
                    k + 1,
                    i as u64 + 1,
                    nv
                ));
            }
        }
        if self.positions.len() > 1 << 26 || self.triangles.len() > 1 << 26 {
            return Err(format!(
                "{}: {} vertices / {} triangles exceed the limit of 2^26",
                self.name,
                self.positions.len(),
                self.triangles.len()
            ));
        }
        Ok(())
    }

    /// The unit cube [-1/2, 1/2]^3, 12 outward counter-clockwise triangles.
    pub fn cube() -> Mesh {
        let positions = (0..8)
            .map(|c| DVec3::new((c & 1) as f64, ((c >> 1) & 1) as f64, ((c >> 2) & 1) as f64) - 0.5)
            .collect();
        // -x, +x, -y, +y, -z, +z (the proxy-box order of glsl/raysetup/box.vert).
        let q: [[u32; 4]; 6] = [
            [0, 4, 6, 2],
            [1, 3, 7, 5],
            [0, 1, 5, 4],
            [2, 6, 7, 3],
            [0, 2, 3, 1],
            [4, 5, 7, 6],
        ];
        let triangles = q
            .iter()
            .flat_map(|f| [[f[0], f[1], f[2]], [f[0], f[2], f[3]]])
            .collect();
        Mesh {
            name: "cube".into(),
            positions,
            normals: None,
            triangles,
        }
    }

    /// A UV sphere of radius 1/2 with smooth normals (`n` segments around).
    pub fn sphere(n: u32) -> Mesh {
        let n = n.max(3);
        let rings = (n / 2).max(2);
        let mut positions = Vec::new();
        let mut normals = Vec::new();
        for r in 0..=rings {
            let th = std::f64::consts::PI * r as f64 / rings as f64;
            for s in 0..=n {
                let ph = 2.0 * std::f64::consts::PI * s as f64 / n as f64;
                let d = DVec3::new(th.sin() * ph.cos(), th.sin() * ph.sin(), th.cos());
                positions.push(d * 0.5);
                normals.push(d);
            }
        }
        let mut triangles = Vec::new();
        let w = n + 1;
        for r in 0..rings {
            for s in 0..n {
                let (a, b) = (r * w + s, (r + 1) * w + s);
                if r > 0 {
                    triangles.push([a, b, a + 1]);
                }
                if r + 1 < rings {
                    triangles.push([a + 1, b, b + 1]);
                }
            }
        }
        Mesh {
            name: "sphere".into(),
            positions,
            normals: Some(normals),
            triangles,
        }
    }

    /// A closed cylinder of radius 1/2 and height 1 along z, centred.
    pub fn cylinder(n: u32) -> Mesh {
        let n = n.max(3);
        let mut positions = Vec::new();
        let mut triangles = Vec::new();
        for s in 0..n {
            let ph = 2.0 * std::f64::consts::PI * s as f64 / n as f64;
            for z in [-0.5, 0.5] {
                positions.push(DVec3::new(0.5 * ph.cos(), 0.5 * ph.sin(), z));
            }
        }
        let (c0, c1) = (positions.len() as u32, positions.len() as u32 + 1);
        positions.push(DVec3::new(0.0, 0.0, -0.5));
        positions.push(DVec3::new(0.0, 0.0, 0.5));
        for s in 0..n {
            let (a, b) = (2 * s, 2 * ((s + 1) % n));
            triangles.push([a, b, b + 1]);
            triangles.push([a, b + 1, a + 1]);
            triangles.push([c0, b, a]);
            triangles.push([c1, a + 1, b + 1]);
        }
        Mesh {
            name: "cylinder".into(),
            positions,
            normals: None,
            triangles,
        }
    }
}

/// Blinn-Phong surface parameters of a mesh (lit by the scene's light:
/// its direction and intensity).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Material {
    /// Linear RGB.
    pub color: [f64; 3],
    pub ambient: f64,
    pub diffuse: f64,
    pub specular: f64,
    pub shininess: f64,
}

impl Default for Material {
    fn default() -> Self {
        Material {
            color: [0.8, 0.8, 0.8],
            ambient: 0.25,
            diffuse: 0.7,
            specular: 0.3,
            shininess: 32.0,
        }
    }
}

/// A mesh placed in the world.
#[derive(Clone, Debug)]
pub struct MeshInstance {
    pub mesh: Mesh,
    /// Mesh coordinates -> world.
    pub transform: DMat4,
    pub material: Material,
}

/// The scene's meshes in world space, ready for the GPU and the reference.
#[derive(Clone, Debug, Default)]
pub struct Geometry {
    /// World positions (f32-exact), w: material index.
    pub positions: Vec<[f32; 4]>,
    /// World normals (unit, f32), one per position; zero when the mesh has
    /// none (face normals are used).
    pub normals: Vec<[f32; 4]>,
    pub triangles: Vec<[u32; 3]>,
    pub materials: Vec<Material>,
    bvh: bvh::Bvh,
    /// Hash of everything the GPU buffers hold (computed once, at baking),
    /// so a renderer re-uploads only when the geometry changed.
    hash: u64,
}

/// The nearest intersection of a ray with the geometry.
#[derive(Clone, Copy, Debug)]
pub struct Hit {
    /// Distance along the (unit) ray.
    pub t: f64,
    /// Unit shading normal (not yet flipped toward the viewer).
    pub normal: DVec3,
    pub material: usize,
    pub triangle: usize,
}

impl Geometry {
    /// Bakes the instances into world space (vertices rounded to f32).
    pub fn new(instances: &[MeshInstance]) -> Result<Geometry, String> {
        let mut g = Geometry::default();
        for (m, inst) in instances.iter().enumerate() {
            inst.mesh.validate()?;
            if !inst.transform.is_finite() || inst.transform.determinant().abs() < 1e-300 {
                return Err(format!(
                    "{}: the transform is singular or not finite",
                    inst.mesh.name
                ));
            }
            let base = g.positions.len() as u32;
            let nmat = DMat3::from_mat4(inst.transform).inverse().transpose();
            for (i, p) in inst.mesh.positions.iter().enumerate() {
                let w = inst.transform.transform_point3(*p);
                if !w.is_finite() || w.abs().max_element() > 1e30 {
                    return Err(format!(
                        "{}: vertex {} leaves the representable range",
                        inst.mesh.name,
                        i + 1
                    ));
                }
                g.positions
                    .push([w.x as f32, w.y as f32, w.z as f32, m as f32]);
                let n = match &inst.mesh.normals {
                    Some(ns) => {
                        let n = nmat * ns[i];
                        if n.length() > 0.0 {
                            n.normalize()
                        } else {
                            DVec3::ZERO
                        }
                    }
                    None => DVec3::ZERO,
                };
                g.normals.push([n.x as f32, n.y as f32, n.z as f32, 0.0]);
            }
            for t in &inst.mesh.triangles {
                g.triangles.push([t[0] + base, t[1] + base, t[2] + base]);
            }
            g.materials.push(inst.material);
        }
        if g.positions.len() > u32::MAX as usize / 4 {
            return Err("the scene's meshes have too many vertices".into());
        }
        g.bvh = bvh::Bvh::build(&g);
        g.hash = {
            use std::hash::{Hash, Hasher};
            let mut h = std::collections::hash_map::DefaultHasher::new();
            for p in g.positions.iter().chain(g.normals.iter()) {
                p.map(f32::to_bits).hash(&mut h);
            }
            g.triangles.hash(&mut h);
            for m in &g.materials {
                m.color.map(f64::to_bits).hash(&mut h);
                [m.ambient, m.diffuse, m.specular, m.shininess]
                    .map(f64::to_bits)
                    .hash(&mut h);
            }
            h.finish()
        };
        Ok(g)
    }

    pub fn is_empty(&self) -> bool {
        self.triangles.is_empty()
    }

    /// Hash of the baked vertices, triangles and materials.
    pub fn content_hash(&self) -> u64 {
        self.hash
    }

    pub fn vertex(&self, i: u32) -> DVec3 {
        let p = self.positions[i as usize];
        DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64)
    }

    pub fn triangle(&self, k: usize) -> [DVec3; 3] {
        let t = self.triangles[k];
        [self.vertex(t[0]), self.vertex(t[1]), self.vertex(t[2])]
    }

    /// World bounding box of all vertices.
    pub fn bounds(&self) -> (DVec3, DVec3) {
        let mut lo = DVec3::splat(f64::INFINITY);
        let mut hi = DVec3::splat(f64::NEG_INFINITY);
        for i in 0..self.positions.len() {
            let p = self.vertex(i as u32);
            lo = lo.min(p);
            hi = hi.max(p);
        }
        (lo, hi)
    }

    /// The nearest hit with t in [t_min, t_max] (f64, Moller-Trumbore).
    pub fn intersect(&self, origin: DVec3, dir: DVec3, t_min: f64, t_max: f64) -> Option<Hit> {
        let (k, t, u, v) = self.bvh.intersect(self, origin, dir, t_min, t_max)?;
        let tri = self.triangles[k];
        let [p0, p1, p2] = self.triangle(k);
        let face = (p1 - p0).cross(p2 - p0).normalize_or_zero();
        let nz = |i: u32| {
            let n = self.normals[i as usize];
            DVec3::new(n[0] as f64, n[1] as f64, n[2] as f64)
        };
        let interp = nz(tri[0]) * (1.0 - u - v) + nz(tri[1]) * u + nz(tri[2]) * v;
        let normal = if interp.length_squared() > 1e-12 {
            interp.normalize()
        } else {
            face
        };
        let material = self.positions[tri[0] as usize][3] as usize;
        Some(Hit {
            t,
            normal,
            material,
            triangle: k,
        })
    }

    /// The bounding-volume hierarchy and its triangles as the GPU's
    /// occlusion tests read them (`glsl/include/occluders.glsl`): node
    /// floats, triangle floats, and the tree's depth.
    pub fn occluder_arrays(&self) -> (Vec<f32>, Vec<f32>, usize) {
        self.bvh.flatten(self)
    }

    /// Whether any triangle meets the ray within [t_min, t_max] (the
    /// shadow rays of volume illumination: meshes are opaque).
    pub fn occludes(&self, origin: DVec3, dir: DVec3, t_min: f64, t_max: f64) -> bool {
        self.bvh
            .intersect(self, origin, dir, t_min, t_max)
            .is_some()
    }

    /// Device bytes of the geometry buffers (positions, normals, indices, materials).
    pub fn device_bytes(&self) -> u64 {
        (self.positions.len() * 32 + self.triangles.len() * 12 + self.materials.len() * 32) as u64
    }
}

/// A composed transform: translate * rotate_z * rotate_y * rotate_x * scale
/// (rotations in degrees).
pub fn transform(translate: DVec3, rotate_deg: DVec3, scale: DVec3) -> DMat4 {
    DMat4::from_translation(translate)
        * DMat4::from_rotation_z(rotate_deg.z.to_radians())
        * DMat4::from_rotation_y(rotate_deg.y.to_radians())
        * DMat4::from_rotation_x(rotate_deg.x.to_radians())
        * DMat4::from_scale(scale)
}

/// Moller-Trumbore: (t, u, v) of the hit of the ray with triangle p, if any.
pub fn ray_triangle(origin: DVec3, dir: DVec3, p: &[DVec3; 3]) -> Option<(f64, f64, f64)> {
    let e1 = p[1] - p[0];
    let e2 = p[2] - p[0];
    let q = dir.cross(e2);
    let det = e1.dot(q);
    if det.abs() < 1e-300 {
        return None;
    }
    let inv = 1.0 / det;
    let s = origin - p[0];
    let u = s.dot(q) * inv;
    if !(0.0..=1.0).contains(&u) {
        return None;
    }
    let r = s.cross(e1);
    let v = dir.dot(r) * inv;
    if v < 0.0 || u + v > 1.0 {
        return None;
    }
    Some((e2.dot(r) * inv, u, v))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bvh_equals_brute_force() {
        let inst = |mesh: Mesh, t: DVec3, s: f64| MeshInstance {
            mesh,
            transform: transform(t, DVec3::new(10.0, 20.0, 30.0), DVec3::splat(s)),
            material: Material::default(),
        };
        let g = Geometry::new(&[
            inst(Mesh::sphere(24), DVec3::ZERO, 2.0),
            inst(Mesh::cube(), DVec3::new(1.0, 0.5, 0.0), 1.0),
            inst(Mesh::cylinder(16), DVec3::new(-1.0, 0.0, 0.3), 0.7),
        ])
        .unwrap();
        let o = DVec3::new(0.3, -5.0, 0.2);
        for i in 0..400 {
            let a = i as f64 * 0.618;
            let d = DVec3::new(0.4 * a.sin(), 1.0, 0.4 * (1.7 * a).cos()).normalize();
            let mut best: Option<(f64, usize)> = None;
            for k in 0..g.triangles.len() {
                if let Some((t, _, _)) = ray_triangle(o, d, &g.triangle(k)) {
                    if t >= 0.0 && best.is_none_or(|b| t < b.0) {
                        best = Some((t, k));
                    }
                }
            }
            let h = g.intersect(o, d, 0.0, f64::INFINITY);
            match (best, h) {
                (None, None) => {}
                (Some((t, _)), Some(h)) => assert!((t - h.t).abs() < 1e-12, "{t} vs {}", h.t),
                (b, h) => panic!("ray {i}: brute force {b:?}, bvh {h:?}"),
            }
        }
    }
}
