//! Deep-shadow-map compression (lecture: "DSM Compression (1)–(5)"): a
//! light ray's attenuation function V(z) = accumulated opacity, sampled
//! every step, becomes a piecewise-linear list of nodes (z, V) such that
//! the list's linear interpolation lies within ε of every sample.
//!
//! The rule is the lecture's (after Lokovic and Veach 2000): keep a running
//! segment from the last node; every new sample narrows the cone of slopes
//! that keep all samples since the node within ε; when a sample empties the
//! cone, a node goes at the previous sample, on the cone's edge away from
//! the sample that emptied it, and a new segment starts there. (The cone's
//! middle slope, the textbook choice, starts each segment on the
//! function: for a smooth bend that costs 4 / (2 + sqrt 2) = 1.17x the
//! optimal node count; the edge starts it ε off, on the side the function
//! bends away from, and reaches the optimum: see the exponential test.) This is the CPU twin of
//! `glsl/light/dsm_build.comp` (which runs it in f32, one ray per texel,
//! and pauses whenever a layer of `NODES_PER_LAYER` nodes is full).

/// Incremental compressor of one ray's samples.
#[derive(Clone, Debug)]
pub struct Compressor {
    eps: f64,
    /// The running segment's start (the last node).
    z0: f64,
    v0: f64,
    /// The cone of slopes from (z0, v0) that keeps every sample since
    /// within eps.
    lo: f64,
    hi: f64,
    /// The last sample taken.
    zp: f64,
    pub nodes: Vec<(f64, f64)>,
}

impl Compressor {
    /// A ray starting at depth `z` with value `v` (the first node).
    pub fn new(eps: f64, z: f64, v: f64) -> Self {
        Compressor {
            eps,
            z0: z,
            v0: v,
            lo: f64::NEG_INFINITY,
            hi: f64::INFINITY,
            zp: z,
            nodes: vec![(z, v)],
        }
    }

    /// The next sample (z strictly increasing).
    pub fn push(&mut self, z: f64, v: f64) {
        let dz = z - self.z0;
        let lo = self.lo.max((v - self.eps - self.v0) / dz);
        let hi = self.hi.min((v + self.eps - self.v0) / dz);
        if lo <= hi {
            self.lo = lo;
            self.hi = hi;
        } else {
            // The sample leaves every segment that fits the samples since
            // the node: a node at the previous sample, on the cone's edge
            // away from the sample (the function bends toward the sample,
            // so the next segment starts eps off it on the other side and
            // spans the whole band).
            let s = if (v - self.eps - self.v0) / dz > self.hi {
                self.lo
            } else {
                self.hi
            };
            let nv = self.v0 + s * (self.zp - self.z0);
            self.nodes.push((self.zp, nv));
            self.z0 = self.zp;
            self.v0 = nv;
            let dz = z - self.z0;
            self.lo = (v - self.eps - self.v0) / dz;
            self.hi = (v + self.eps - self.v0) / dz;
        }
        self.zp = z;
    }

    /// Ends the ray: the last node at the last sample.
    pub fn finish(mut self) -> Vec<(f64, f64)> {
        if self.zp > self.z0 {
            let nv = self.v0 + 0.5 * (self.lo + self.hi) * (self.zp - self.z0);
            self.nodes.push((self.zp, nv));
        }
        self.nodes
    }
}

/// The node list's value at depth z: linear between nodes, the first
/// node's value before it, the last's after it (the lookup of
/// `glsl/include/dsm.glsl`).
pub fn eval(nodes: &[(f64, f64)], z: f64) -> f64 {
    let Some(&(z_first, v_first)) = nodes.first() else {
        return 0.0;
    };
    if z <= z_first {
        return v_first;
    }
    for w in nodes.windows(2) {
        let ((za, va), (zb, vb)) = (w[0], w[1]);
        if z <= zb {
            return if zb > za {
                va + (vb - va) * (z - za) / (zb - za)
            } else {
                vb
            };
        }
    }
    nodes[nodes.len() - 1].1
}

/// Compresses samples `zs`, `vs` (the first is the ray's start).
pub fn compress(eps: f64, zs: &[f64], vs: &[f64]) -> Vec<(f64, f64)> {
    let mut c = Compressor::new(eps, zs[0], vs[0]);
    for (&z, &v) in zs.iter().zip(vs).skip(1) {
        c.push(z, v);
    }
    c.finish()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn samples(n: usize, f: impl Fn(f64) -> f64) -> (Vec<f64>, Vec<f64>) {
        let zs: Vec<f64> = (0..=n).map(|k| k as f64 * 0.5).collect();
        let vs = zs.iter().map(|&z| f(z)).collect();
        (zs, vs)
    }

    /// Every sample within eps of the list (plus f64 rounding of the
    /// slope arithmetic, 1e-12 here).
    fn check_bound(eps: f64, zs: &[f64], vs: &[f64], nodes: &[(f64, f64)]) -> f64 {
        let mut worst: f64 = 0.0;
        for (&z, &v) in zs.iter().zip(vs) {
            let e = (eval(nodes, z) - v).abs();
            assert!(e <= eps + 1e-12, "sample at z = {z}: error {e} > eps {eps}");
            worst = worst.max(e);
        }
        for w in nodes.windows(2) {
            assert!(w[1].0 > w[0].0, "nodes not increasing: {nodes:?}");
        }
        worst
    }

    #[test]
    fn a_step_takes_four_nodes() {
        // Transparent up to z = 20, opaque after: the optimum is the
        // start, the last 0 before the jump, the first 1 after it, the
        // end (the jump is steeper than any segment of the flat runs).
        for eps in [1e-3, 1e-2, 0.1] {
            let (zs, vs) = samples(80, |z| if z < 20.0 { 0.0 } else { 1.0 });
            let nodes = compress(eps, &zs, &vs);
            check_bound(eps, &zs, &vs, &nodes);
            assert_eq!(nodes.len(), 4, "eps {eps}: {nodes:?}");
            assert_eq!(nodes[1].0, 19.5);
            assert_eq!(nodes[2].0, 20.0);
        }
    }

    #[test]
    fn a_ramp_takes_four_nodes_and_a_line_two() {
        // 0 until 10, rising linearly to 1 at 30, 1 after: three linear
        // pieces, four nodes (the kinks fall on samples).
        let ramp = |z: f64| ((z - 10.0) / 20.0).clamp(0.0, 1.0);
        for eps in [1e-3, 1e-2] {
            let (zs, vs) = samples(80, ramp);
            let nodes = compress(eps, &zs, &vs);
            check_bound(eps, &zs, &vs, &nodes);
            assert_eq!(nodes.len(), 4, "eps {eps}: {nodes:?}");
        }
        // One linear piece: two nodes, exact.
        let (zs, vs) = samples(40, |z| z / 20.0);
        let nodes = compress(1e-3, &zs, &vs);
        assert_eq!(nodes.len(), 2);
        assert!(check_bound(1e-3, &zs, &vs, &nodes) < 1e-12);
    }

    #[test]
    fn exponential_attenuation_takes_the_optimal_number_of_nodes() {
        // V = 1 - exp(-sigma z). Locally V bends with curvature c = |V''|;
        // a segment within +-eps of it spans at most L = 4 sqrt(eps / c)
        // (the best line is eps off at both ends and in the middle:
        // c L^2 / 16 = eps), so the optimal count of segments tends to
        // int sqrt(c / (16 eps)) dz = (1 - exp(-sigma Z / 2)) /
        // (2 sqrt(eps)) over [0, Z] as eps -> 0 (c = sigma^2 exp(-sigma
        // z)): a lower bound up to one segment. The greedy segment that
        // starts eps off the curve on the side it bends away from (d =
        // eps) and ends where the cone empties spans (sqrt(2 c (d + eps))
        // + sqrt(4 c eps)) / c = L, the optimum, but for the samples'
        // spacing h (a node lands on the last sample that fits: at most h
        // early, a relative loss below h / L_min with L_min = 4 sqrt(eps)
        // / sigma), the first segment (it starts on the curve, d = 0) and
        // the last (cut by the ray's end): within optimum (1 + h / L_min)
        // + 2. With the cone's middle (d = 0 every time) the count would
        // be 1.17x the optimum, outside this for the cases with eps <= 1e-4.
        for (sigma, eps) in [
            (0.1, 1e-2),
            (0.1, 1e-3),
            (0.05, 1e-4),
            (0.5, 1e-4),
            (0.02, 1e-5),
            (0.2, 1e-3),
        ] {
            let z_end = 200.0;
            let h = 0.01;
            let n = (z_end / h) as usize;
            let zs: Vec<f64> = (0..=n).map(|k| k as f64 * h).collect();
            let vs: Vec<f64> = zs.iter().map(|&z| 1.0 - (-sigma * z).exp()).collect();
            let nodes = compress(eps, &zs, &vs);
            check_bound(eps, &zs, &vs, &nodes);
            let optimal = (1.0 - (-sigma * z_end / 2.0).exp()) / (2.0 * eps.sqrt());
            let segments = (nodes.len() - 1) as f64;
            let l_min = 4.0 * eps.sqrt() / sigma;
            assert!(
                segments >= optimal - 1.0 && segments <= optimal * (1.0 + h / l_min) + 2.0,
                "sigma {sigma} eps {eps}: {segments} segments, optimum {optimal:.1}"
            );
        }
        // At a renderer's spacing (h = 0.25, the bound's L_min down to
        // 0.08) the bound still holds at every sample.
        let zs: Vec<f64> = (0..=800).map(|k| k as f64 * 0.25).collect();
        let vs: Vec<f64> = zs.iter().map(|&z| 1.0 - (-0.5 * z).exp()).collect();
        check_bound(1e-4, &zs, &vs, &compress(1e-4, &zs, &vs));
    }

    #[test]
    fn constant_and_single_sample_rays() {
        let (zs, vs) = samples(100, |_| 0.0);
        assert_eq!(compress(1e-3, &zs, &vs), vec![(0.0, 0.0), (50.0, 0.0)]);
        assert_eq!(compress(1e-3, &[3.0], &[0.0]), vec![(3.0, 0.0)]);
        assert_eq!(eval(&[], 1.0), 0.0);
        assert_eq!(eval(&[(1.0, 0.5)], 0.0), 0.5);
        assert_eq!(eval(&[(1.0, 0.0), (2.0, 1.0)], 9.0), 1.0);
    }

    #[test]
    fn noisy_functions_hold_the_bound() {
        // A monotone staircase of random rises: the bound holds at every
        // sample whatever the data.
        let mut x: u64 = 12345;
        let mut v = 0.0;
        let mut vs = Vec::new();
        for _ in 0..2000 {
            x = x
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            v += ((x >> 33) as f64 / (1u64 << 31) as f64) * 1e-3 * (1.0 - v);
            vs.push(v);
        }
        let zs: Vec<f64> = (0..vs.len()).map(|k| k as f64).collect();
        for eps in [1e-4, 1e-3, 1e-2] {
            let nodes = compress(eps, &zs, &vs);
            check_bound(eps, &zs, &vs, &nodes);
        }
    }
}
