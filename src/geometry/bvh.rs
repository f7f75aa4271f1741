//! Bounding-volume hierarchy over the scene's triangles for the CPU
//! reference: median split of centroids along the longest axis, leaves of
//! at most 4 triangles, nearest-hit traversal with an explicit stack.

use super::{ray_triangle, Geometry};
use glam::DVec3;

#[derive(Clone, Debug, Default)]
struct Node {
    lo: DVec3,
    hi: DVec3,
    /// Leaf: first triangle in `order`; inner: index of the left child (right = left + 1).
    first: u32,
    /// Triangles in a leaf; 0 for inner nodes.
    count: u32,
}

#[derive(Clone, Debug, Default)]
pub(super) struct Bvh {
    nodes: Vec<Node>,
    order: Vec<u32>,
}

const LEAF: usize = 4;

impl Bvh {
    pub(super) fn build(g: &Geometry) -> Bvh {
        let tris: Vec<[DVec3; 3]> = (0..g.triangles.len()).map(|k| g.triangle(k)).collect();
        Bvh::over(&tris)
    }

    /// The hierarchy over triangles `tris` (indices into it).
    pub(super) fn over(tris: &[[DVec3; 3]]) -> Bvh {
        let n = tris.len();
        if n == 0 {
            return Bvh::default();
        }
        let cent: Vec<DVec3> = tris.iter().map(|t| (t[0] + t[1] + t[2]) / 3.0).collect();
        let mut b = Bvh {
            nodes: vec![Node::default()],
            order: (0..n as u32).collect(),
        };
        // (node, start, end) to split.
        let mut work = vec![(0usize, 0usize, n)];
        while let Some((ni, s, e)) = work.pop() {
            let (mut lo, mut hi) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
            let (mut clo, mut chi) = (lo, hi);
            for &k in &b.order[s..e] {
                for p in &tris[k as usize] {
                    lo = lo.min(*p);
                    hi = hi.max(*p);
                }
                clo = clo.min(cent[k as usize]);
                chi = chi.max(cent[k as usize]);
            }
            b.nodes[ni].lo = lo;
            b.nodes[ni].hi = hi;
            let ext = chi - clo;
            if e - s <= LEAF || ext.max_element() <= 0.0 {
                b.nodes[ni].first = s as u32;
                b.nodes[ni].count = (e - s) as u32;
                continue;
            }
            let axis = if ext.x >= ext.y && ext.x >= ext.z {
                0
            } else if ext.y >= ext.z {
                1
            } else {
                2
            };
            let mid = (s + e) / 2;
            b.order[s..e].select_nth_unstable_by(mid - s, |&a, &c| {
                cent[a as usize][axis].total_cmp(&cent[c as usize][axis])
            });
            let left = b.nodes.len();
            b.nodes.push(Node::default());
            b.nodes.push(Node::default());
            b.nodes[ni].first = left as u32;
            b.nodes[ni].count = 0;
            work.push((left, s, mid));
            work.push((left + 1, mid, e));
        }
        b
    }

    /// The triangle nearest p by `dist_sq(k)` (squared distance from p to
    /// triangle k), nearest boxes first, pruned by box distance; with what
    /// `dist_sq` returned beside the distance.
    pub(super) fn nearest<T>(
        &self,
        p: DVec3,
        mut dist_sq: impl FnMut(usize) -> (f64, T),
    ) -> Option<(usize, f64, T)> {
        if self.nodes.is_empty() {
            return None;
        }
        let box_sq = |n: &Node| (n.lo - p).max(DVec3::ZERO).max(p - n.hi).length_squared();
        let mut best: Option<(usize, f64, T)> = None;
        let mut stack = vec![0usize];
        while let Some(ni) = stack.pop() {
            let n = &self.nodes[ni];
            if best.as_ref().is_some_and(|b| box_sq(n) >= b.1) {
                continue;
            }
            if n.count > 0 {
                for &k in &self.order[n.first as usize..(n.first + n.count) as usize] {
                    let (d, extra) = dist_sq(k as usize);
                    if best.as_ref().is_none_or(|b| d < b.1) {
                        best = Some((k as usize, d, extra));
                    }
                }
            } else {
                let (a, b) = (n.first as usize, n.first as usize + 1);
                // The nearer child last: popped first.
                if box_sq(&self.nodes[a]) < box_sq(&self.nodes[b]) {
                    stack.push(b);
                    stack.push(a);
                } else {
                    stack.push(a);
                    stack.push(b);
                }
            }
        }
        best
    }

    /// Nearest (triangle, t, u, v) with t in [t_min, t_max].
    pub(super) fn intersect(
        &self,
        g: &Geometry,
        o: DVec3,
        d: DVec3,
        t_min: f64,
        t_max: f64,
    ) -> Option<(usize, f64, f64, f64)> {
        if self.nodes.is_empty() {
            return None;
        }
        let inv = d.recip();
        let mut best: Option<(usize, f64, f64, f64)> = None;
        let mut far = t_max;
        let mut stack = vec![0usize];
        while let Some(ni) = stack.pop() {
            let n = &self.nodes[ni];
            if !slab(o, inv, n.lo, n.hi, t_min, far) {
                continue;
            }
            if n.count > 0 {
                for &k in &self.order[n.first as usize..(n.first + n.count) as usize] {
                    if let Some((t, u, v)) = ray_triangle(o, d, &g.triangle(k as usize)) {
                        if t >= t_min && t <= far {
                            far = t;
                            best = Some((k as usize, t, u, v));
                        }
                    }
                }
            } else {
                stack.push(n.first as usize);
                stack.push(n.first as usize + 1);
            }
        }
        best
    }
}

impl Bvh {
    /// The hierarchy for the GPU's occlusion tests (`glsl/include/occluders.glsl`):
    /// per node two vec4s, (lo, first) and (hi, count) with `first` and
    /// `count` as u32 bits (inner nodes: count 0, children first and
    /// first + 1); per triangle, in leaf order, three vec4s (its vertices).
    /// Boxes are padded outward by 1e-5 of the scene's extent (covering
    /// the f32 slab test's rounding); vertices are the baked f32 ones.
    pub(super) fn flatten(&self, g: &Geometry) -> (Vec<f32>, Vec<f32>, usize) {
        let Some(root) = self.nodes.first() else {
            return (Vec::new(), Vec::new(), 0);
        };
        let pad = 1e-5 * (root.hi - root.lo).max_element().max(1e-30);
        let mut nodes = Vec::with_capacity(self.nodes.len() * 8);
        for n in &self.nodes {
            let (lo, hi) = (n.lo - pad, n.hi + pad);
            nodes.extend([
                lo.x as f32,
                lo.y as f32,
                lo.z as f32,
                f32::from_bits(n.first),
            ]);
            nodes.extend([
                hi.x as f32,
                hi.y as f32,
                hi.z as f32,
                f32::from_bits(n.count),
            ]);
        }
        let mut tris = Vec::with_capacity(self.order.len() * 12);
        for &k in &self.order {
            let t = g.triangles[k as usize];
            for i in t {
                let p = g.positions[i as usize];
                tris.extend([p[0], p[1], p[2], 0.0]);
            }
        }
        // The deepest leaf (the GPU traversal's stack holds depth + 1).
        let mut depth = 0;
        let mut work = vec![(0usize, 0usize)];
        while let Some((ni, d)) = work.pop() {
            depth = depth.max(d);
            let n = &self.nodes[ni];
            if n.count == 0 {
                work.push((n.first as usize, d + 1));
                work.push((n.first as usize + 1, d + 1));
            }
        }
        (nodes, tris, depth)
    }
}

/// Whether the ray meets box [lo, hi] within [t0, t1] (inclusive, padded
/// by a relative 1e-9 so hits on a face of a flat box are not lost).
fn slab(o: DVec3, inv: DVec3, lo: DVec3, hi: DVec3, t0: f64, t1: f64) -> bool {
    let pad = 1e-9 * (hi - lo).max_element().max(1e-300);
    let (mut a, mut b) = (t0, t1);
    for k in 0..3 {
        let (l, h) = (lo[k] - pad, hi[k] + pad);
        if inv[k].is_infinite() {
            if o[k] < l || o[k] > h {
                return false;
            }
            continue;
        }
        let (mut ta, mut tb) = ((l - o[k]) * inv[k], (h - o[k]) * inv[k]);
        if ta > tb {
            std::mem::swap(&mut ta, &mut tb);
        }
        a = a.max(ta);
        b = b.min(tb);
        if a > b {
            return false;
        }
    }
    true
}
