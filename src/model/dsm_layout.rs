//! The deep shadow map's layout on the CPU: the faces fitted to the
//! active bricks, the tiles each sees, the index buffer's header and face
//! records (`glsl/include/dsm.glsl`), the indirect grid's record, and the
//! map read back.

use crate::model::scatter::{LightKind, Scattering};
use glam::DVec3;

/// Nodes per texel per layer (a node brick holds T^2 texels x this).
pub const NODES_PER_LAYER: u32 = 4;
/// Layers per tile at most (the index table's depth): 256 nodes per texel.
pub const MAX_LAYERS: u32 = 64;
/// Index words before the faces (glsl/include/dsm.glsl).
pub(crate) const HEADER_WORDS: usize = 16;
pub(crate) const FACE_WORDS: usize = 16;
/// The second, low-resolution regular map of the multiple-scattering
/// approximation (`glsl/light/dsm_indirect.comp`), one per directional
/// light: N x N texels of its map plane, `slices` slabs along its travel,
/// cubic cells.
#[derive(Clone, Copy, Debug, serde::Serialize)]
pub struct Grid {
    /// The directional light it carries the indirect light of.
    pub light: usize,
    #[serde(skip)]
    pub origin: DVec3,
    #[serde(skip)]
    pub u: DVec3,
    #[serde(skip)]
    pub v: DVec3,
    #[serde(skip)]
    pub w: DVec3,
    pub n: u32,
    pub slices: u32,
    /// The blur's tap distance (texels) per slab: tan(cone).
    pub blur: f64,
    /// The forward fraction of out-scattered light, (1 + g) / 2.
    pub forward: f64,
    /// Where it starts in the node pool (floats).
    pub base: u32,
    pub bytes: u64,
}

/// One map face on the CPU (the index buffer's face record).
#[derive(Clone, Copy, Debug)]
pub struct Face {
    pub light: usize,
    /// Orthographic (a directional light's map) or a cube face.
    pub ortho: bool,
    pub origin: DVec3,
    pub u: DVec3,
    pub v: DVec3,
    pub w: DVec3,
    pub first_tile: u32,
    pub resolution: u32,
}

/// Unit vectors a, b completing unit w to a right-handed frame.
pub(crate) fn basis(w: DVec3) -> (DVec3, DVec3) {
    let helper = if w.x.abs() < 0.9 { DVec3::X } else { DVec3::Y };
    let a = w.cross(helper).normalize();
    (a, w.cross(a))
}

/// The faces of every light, fitted to the active bricks' boxes.
pub fn faces_for(sc: &Scattering, boxes: &[[DVec3; 2]], resolution: u32, tile: u32) -> Vec<Face> {
    let per = resolution / tile;
    let mut faces = Vec::new();
    let mut first = 0u32;
    let corners = |b: [DVec3; 2]| {
        (0..8).map(move |c| {
            DVec3::new(
                if c & 1 == 0 { b[0].x } else { b[1].x },
                if c & 2 == 0 { b[0].y } else { b[1].y },
                if c & 4 == 0 { b[0].z } else { b[1].z },
            )
        })
    };
    for (li, l) in sc.lights.iter().enumerate() {
        match l.kind {
            LightKind::Directional { toward } => {
                let w = -toward;
                let (a, b) = basis(w);
                let (mut x0, mut x1, mut y0, mut y1, mut d0) =
                    (f64::MAX, f64::MIN, f64::MAX, f64::MIN, f64::MAX);
                for bx in boxes {
                    for p in corners(*bx) {
                        x0 = x0.min(p.dot(a));
                        x1 = x1.max(p.dot(a));
                        y0 = y0.min(p.dot(b));
                        y1 = y1.max(p.dot(b));
                        d0 = d0.min(p.dot(w));
                    }
                }
                if boxes.is_empty() {
                    (x0, x1, y0, y1, d0) = (0.0, 1.0, 0.0, 1.0, 0.0);
                }
                // Square texels; one texel of margin on each side, so a
                // sample on a brick's face interpolates texels that saw it.
                let side = (x1 - x0).max(y1 - y0).max(1e-9);
                let texel = side / (resolution - 2) as f64;
                let half = 0.5 * resolution as f64 * texel;
                let (cx, cy) = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
                faces.push(Face {
                    light: li,
                    ortho: true,
                    origin: a * (cx - half) + b * (cy - half) + w * (d0 - texel),
                    u: a * texel,
                    v: b * texel,
                    w,
                    first_tile: first,
                    resolution,
                });
                first += per * per;
            }
            LightKind::Point { position } => {
                for f in 0..6 {
                    let axis = f / 2;
                    let sign = if f % 2 == 0 { 1.0 } else { -1.0 };
                    let e = |i: usize| DVec3::AXES[i % 3];
                    faces.push(Face {
                        light: li,
                        ortho: false,
                        origin: position,
                        u: e(axis + 1),
                        v: e(axis + 2),
                        w: e(axis) * sign,
                        first_tile: first,
                        resolution,
                    });
                    first += per * per;
                }
            }
        }
    }
    faces
}

/// Tiles of `f` (ids relative to the face) that see any of `boxes`:
/// the texel rectangle of each box's projected corners, widened by a
/// texel for the bilinear lookup. A box that reaches behind a cube face's
/// plane through the light covers the whole face (conservative).
pub fn tiles_seen(f: &Face, boxes: &[[DVec3; 2]], resolution: u32, tile: u32) -> Vec<bool> {
    let per = (resolution / tile) as usize;
    let r = resolution as f64;
    let mut seen = vec![false; per * per];
    let mut mark = |c0: [f64; 2], c1: [f64; 2]| {
        let lo = |c: f64| ((c - 1.0).floor().clamp(0.0, r - 1.0) as usize) / tile as usize;
        let hi = |c: f64| ((c + 1.0).ceil().clamp(0.0, r - 1.0) as usize) / tile as usize;
        for ty in lo(c0[1])..=hi(c1[1]) {
            for tx in lo(c0[0])..=hi(c1[0]) {
                seen[ty * per + tx] = true;
            }
        }
    };
    for b in boxes {
        let mut c0 = [f64::MAX; 2];
        let mut c1 = [f64::MIN; 2];
        let mut behind = 0;
        let mut front = 0;
        for c in 0..8 {
            let p = DVec3::new(
                if c & 1 == 0 { b[0].x } else { b[1].x },
                if c & 2 == 0 { b[0].y } else { b[1].y },
                if c & 4 == 0 { b[0].z } else { b[1].z },
            );
            let d = p - f.origin;
            let t = if f.ortho {
                [
                    d.dot(f.u) / f.u.length_squared(),
                    d.dot(f.v) / f.v.length_squared(),
                ]
            } else {
                let m = d.dot(f.w);
                if m <= 1e-9 * d.length().max(1e-30) {
                    behind += 1;
                    continue;
                }
                front += 1;
                [
                    (d.dot(f.u) / m * 0.5 + 0.5) * r,
                    (d.dot(f.v) / m * 0.5 + 0.5) * r,
                ]
            };
            for i in 0..2 {
                c0[i] = c0[i].min(t[i] - 0.5);
                c1[i] = c1[i].max(t[i] - 0.5);
            }
        }
        if !f.ortho && front == 0 {
            continue;
        }
        if behind > 0 {
            mark([0.0, 0.0], [r, r]);
        } else if c1[0] >= -1.0 && c1[1] >= -1.0 && c0[0] <= r && c0[1] <= r {
            mark(c0, c1);
        }
    }
    seen
}

/// A deep shadow map read back to the host.
pub struct DsmData {
    pub index: Vec<u32>,
    pub nodes: Vec<f32>,
    pub faces: Vec<Face>,
}

impl DsmData {
    /// Texel (x, y) of face `f`: its node list (z, V) up to the end
    /// marker, walking its layers as `glsl/include/dsm.glsl` does.
    pub fn texel_nodes(&self, f: usize, x: u32, y: u32) -> Vec<(f32, f32)> {
        let w = &self.index;
        let (tile, layers, table, k) = (w[4], w[5], w[6] as usize, w[7]);
        let face = &self.faces[f];
        let per = face.resolution / tile;
        let id = face.first_tile + (y / tile) * per + x / tile;
        let local = (y % tile) * tile + x % tile;
        let mut out = Vec::new();
        for l in 0..layers {
            let slot = w[table + (id * layers + l) as usize];
            if slot == u32::MAX {
                break;
            }
            let base = ((slot * tile * tile + local) * k * 2) as usize;
            for j in 0..k as usize {
                let (z, v) = (self.nodes[base + 2 * j], self.nodes[base + 2 * j + 1]);
                if z >= 3.4e38 {
                    return out;
                }
                out.push((z, v));
            }
        }
        out
    }
}

/// The index buffer's header and faces (glsl/include/dsm.glsl).
pub(crate) fn header_words(faces: &[Face], tile: u32, eps: f64, grids: &[Grid]) -> Vec<u32> {
    let records = faces.len() + 2 * grids.len();
    let mut w = vec![0u32; HEADER_WORDS + FACE_WORDS * records];
    let mut li = usize::MAX;
    for (i, f) in faces.iter().enumerate() {
        if f.light != li {
            li = f.light;
            w[li] = i as u32;
        }
    }
    w[4] = tile;
    w[5] = MAX_LAYERS;
    w[6] = (HEADER_WORDS + FACE_WORDS * records) as u32;
    w[7] = NODES_PER_LAYER;
    w[8] = (eps as f32).to_bits();
    w[9] = faces.len() as u32;
    w[10] = if grids.is_empty() {
        u32::MAX
    } else {
        faces.len() as u32
    };
    w[14] = grids.len() as u32;
    for (gi, g) in grids.iter().enumerate() {
        // Two records: the geometry (floats), then words.
        let b = HEADER_WORDS + FACE_WORDS * (faces.len() + 2 * gi);
        let rec = [
            g.origin.x, g.origin.y, g.origin.z, g.n as f64, g.u.x, g.u.y, g.u.z, g.blur, g.v.x,
            g.v.y, g.v.z, g.forward, g.w.x, g.w.y, g.w.z, 0.0,
        ];
        for (k, x) in rec.iter().enumerate() {
            w[b + k] = (*x as f32).to_bits();
        }
        w[b + FACE_WORDS] = g.base;
        w[b + FACE_WORDS + 1] = g.slices;
        w[b + FACE_WORDS + 2] = g.light as u32;
    }
    for (i, f) in faces.iter().enumerate() {
        let b = HEADER_WORDS + FACE_WORDS * i;
        let res = f.resolution;
        let rec = [
            f.origin.x,
            f.origin.y,
            f.origin.z,
            res as f64,
            f.u.x,
            f.u.y,
            f.u.z,
            (res / tile) as f64,
            f.v.x,
            f.v.y,
            f.v.z,
            f.first_tile as f64,
            f.w.x,
            f.w.y,
            f.w.z,
            if f.ortho { 0.0 } else { 1.0 },
        ];
        for (k, x) in rec.iter().enumerate() {
            w[b + k] = (*x as f32).to_bits();
        }
    }
    w
}

/// How the build finds the tiles that need another layer.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub enum LayerCount {
    /// A workgroup atomic counter in the build's dispatch, read back
    /// (the default: measured faster, docs/deep-shadow-maps.md).
    #[default]
    Atomic,
    /// An occlusion query per tile around a tile-sized draw whose
    /// fragments pass where a texel's ray goes on (`glsl/light/
    /// dsm_count.*`), as the lecture's GPU construction has it.
    OcclusionQuery,
}

/// What the last build made (`rtvg render`, `rtvg mem`).
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct DsmStats {
    pub lights: usize,
    pub faces: usize,
    pub resolution: u32,
    pub tile: u32,
    pub nodes_per_layer: u32,
    /// Tiles of every face, and those that see an active brick (the rest
    /// cost nothing).
    pub tiles: u32,
    pub tiles_built: u32,
    /// Tiles by layer count: `layer_histogram[l]` tiles have l + 1 layers.
    pub layer_histogram: Vec<u32>,
    /// Node bricks allocated on demand (one per built tile and layer).
    pub bricks_used: u32,
    /// Bricks the budget would still hold.
    pub bricks_free: u64,
    pub brick_bytes: u64,
    pub budget_bytes: u64,
    /// Bricks the budget refused in builds that were then redone with a
    /// larger epsilon.
    pub refused: u64,
    /// The scene's epsilon and the one the map was built with.
    pub epsilon_asked: f64,
    pub epsilon: f64,
    pub node_bytes: u64,
    pub index_bytes: u64,
    /// Layer dispatches of the last build (all its attempts).
    pub layer_passes: u32,
    /// The light's rays start and end at the active bricks' faces
    /// rasterized into every face (false: the volume box and clip
    /// region alone, on devices without fragment-stage atomics), the
    /// pass's milliseconds and its transient buffer's bytes.
    pub ray_setup: bool,
    pub setup_ms: f64,
    pub setup_bytes: u64,
    /// How the tiles that need another layer were found.
    pub layer_count: LayerCount,
    pub build_ms: f64,
    /// Times the map was built so far.
    pub builds: u64,
    /// The multiple-scattering approximation's second maps, one per
    /// directional light (frames with `multiple_scattering`).
    pub indirect: Vec<Grid>,
}

impl DsmStats {
    /// Node-list layers per built tile, on average.
    pub fn mean_layers(&self) -> f64 {
        if self.tiles_built == 0 {
            return 0.0;
        }
        self.bricks_used as f64 / self.tiles_built as f64
    }
}
