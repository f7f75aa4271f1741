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
//! bends away from, and reaches the optimum: see the exponential test.)
//!
//! The deep shadow map keeps the bound on V (equivalently on the
//! transmittance T = 1 - V) but stores the optical depth tau = -ln T at its
//! nodes (`compress_optical_depth`): each sample's band of depths whose T
//! lies within ε of the sample's. Lerping tau between nodes follows a
//! light that decays exponentially across a step (a dense medium); lerping
//! V does not (light lerped linearly to 0 over a step where it dies in a
//! tenth of it), and a constant medium takes two nodes. This is the CPU
//! twin of `glsl/light/dsm_build.comp` (which runs it in f32, one ray per
//! texel, and pauses whenever a layer of `NODES_PER_LAYER` nodes is full).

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

    /// The next sample (z strictly increasing), to be kept within eps.
    pub fn push(&mut self, z: f64, v: f64) {
        self.push_band(z, v - self.eps, v + self.eps);
    }

    /// The next sample as a band [lo, hi] the list must pass through at
    /// z (hi may be infinite).
    pub fn push_band(&mut self, z: f64, lo: f64, hi: f64) {
        let dz = z - self.z0;
        let (slo, shi) = ((lo - self.v0) / dz, (hi - self.v0) / dz);
        let (clo, chi) = (self.lo.max(slo), self.hi.min(shi));
        if clo <= chi {
            self.lo = clo;
            self.hi = chi;
        } else {
            // The sample leaves every segment that fits the samples since
            // the node: a node at the previous sample, on the cone's edge
            // away from the sample (the function bends toward the sample,
            // so the next segment starts eps off it on the other side and
            // spans the whole band).
            let mut s = if slo > self.hi { self.lo } else { self.hi };
            if !s.is_finite() {
                // An unbounded edge (every sample since the node is dark
                // to within eps): the other one.
                s = if slo > self.hi { self.hi } else { self.lo };
            }
            let nv = self.v0 + s * (self.zp - self.z0);
            self.nodes.push((self.zp, nv));
            self.z0 = self.zp;
            self.v0 = nv;
            let dz = z - self.z0;
            self.lo = (lo - self.v0) / dz;
            self.hi = (hi - self.v0) / dz;
        }
        self.zp = z;
    }

    /// Ends the ray: the last node at the last sample.
    pub fn finish(mut self) -> Vec<(f64, f64)> {
        if self.zp > self.z0 {
            let s = if self.hi.is_finite() {
                0.5 * (self.lo + self.hi)
            } else {
                self.lo
            };
            let nv = self.v0 + s * (self.zp - self.z0);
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

/// The band of optical depths whose transmittance lies within eps of
/// e^-tau (unbounded above where e^-tau <= eps): what the deep shadow map
/// keeps at every sample, so that |T - T~| = |V - V~| <= eps there.
pub fn depth_band(eps: f64, tau: f64) -> (f64, f64) {
    let t = (-tau).exp();
    let lo = -(t + eps).ln();
    let hi = if t > eps {
        -(t - eps).ln()
    } else {
        f64::INFINITY
    };
    (lo, hi)
}

/// Compresses optical depths `taus` at `zs` (the first is the ray's start,
/// tau 0) so that the transmittance e^-tau of the list lies within eps of
/// every sample's (the deep shadow map's rule, `glsl/light/dsm_build.comp`).
pub fn compress_optical_depth(eps: f64, zs: &[f64], taus: &[f64]) -> Vec<(f64, f64)> {
    let mut c = Compressor::new(eps, zs[0], taus[0]);
    for (&z, &tau) in zs.iter().zip(taus).skip(1) {
        let (lo, hi) = depth_band(eps, tau);
        c.push_band(z, lo, hi);
    }
    c.finish()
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
    fn optical_depth_lists_bound_the_transmittance() {
        // A constant medium: tau is linear, so two nodes hold it exactly
        // however dense (sigma up to 13.8 per unit, the opaque TF's), where
        // a list of V = 1 - e^-tau would need a node per few samples and
        // still lerp light across a step where it decays exponentially.
        for sigma in [0.03, 1.0, 13.8] {
            let zs: Vec<f64> = (0..=40).map(|k| k as f64 * 0.5).collect();
            let taus: Vec<f64> = zs.iter().map(|&z| sigma * z).collect();
            let nodes = compress_optical_depth(1e-3, &zs, &taus);
            assert_eq!(nodes.len(), 2, "sigma {sigma}: {nodes:?}");
        }
        // A varying medium: the transmittance bound holds at every sample,
        // with fewer nodes than V's list needs at the same eps (the band
        // widens as the light fades).
        let zs: Vec<f64> = (0..=400).map(|k| k as f64 * 0.25).collect();
        let sigma = |z: f64| 0.05 * (1.0 + (z / 7.0).sin());
        let mut taus = vec![0.0];
        for k in 1..zs.len() {
            let prev = taus[k - 1];
            taus.push(prev + sigma(zs[k] - 0.125) * 0.25);
        }
        for eps in [1e-2, 1e-3, 1e-4] {
            let nodes = compress_optical_depth(eps, &zs, &taus);
            for (&z, &tau) in zs.iter().zip(&taus) {
                let e = ((-eval(&nodes, z)).exp() - (-tau).exp()).abs();
                assert!(e <= eps * (1.0 + 1e-9), "eps {eps}, z {z}: {e:.3e}");
            }
            let vs: Vec<f64> = taus.iter().map(|t| 1.0 - (-t).exp()).collect();
            let v_nodes = compress(eps, &zs, &vs);
            assert!(
                nodes.len() <= v_nodes.len(),
                "eps {eps}: {} optical-depth nodes, {} opacity nodes",
                nodes.len(),
                v_nodes.len()
            );
        }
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
