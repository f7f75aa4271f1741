//! Illustrative styles of the deferred isosurface's shading pass (lecture:
//! "Pipeline Stage #3", "Color Coding Scalar Curvature Measures",
//! thickness-controlled contours [Kindlmann et al. 03], tone shading
//! [Gooch et al. 98]), from the curvature pass's images: the unit normal,
//! k1 >= k2 and the k1 direction at each hit. The CPU twin of
//! `glsl/include/illustrate.glsl`; the reference shades with it from its
//! f64 curvature, so `rtvg bench` measures each style's error.

use glam::DVec3;

/// A scalar measure of the principal curvatures (per world unit).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum CurvatureMeasure {
    K1,
    K2,
    /// (k1 + k2) / 2.
    Mean,
    /// k1 k2.
    Gaussian,
    /// sqrt((k1^2 + k2^2) / 2) [Koenderink & van Doorn 92].
    Curvedness,
    /// (2 / pi) atan2(k1 + k2, k1 - k2) in [-1, 1]: 1 a cap (convex
    /// umbilic), 0.5 a ridge, 0 a saddle, -0.5 a valley (rut), -1 a cup;
    /// 0 on a plane.
    ShapeIndex,
}

impl CurvatureMeasure {
    pub fn code(self) -> u32 {
        match self {
            CurvatureMeasure::K1 => 1,
            CurvatureMeasure::K2 => 2,
            CurvatureMeasure::Mean => 3,
            CurvatureMeasure::Gaussian => 4,
            CurvatureMeasure::Curvedness => 5,
            CurvatureMeasure::ShapeIndex => 6,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            CurvatureMeasure::K1 => "k1",
            CurvatureMeasure::K2 => "k2",
            CurvatureMeasure::Mean => "mean",
            CurvatureMeasure::Gaussian => "gaussian",
            CurvatureMeasure::Curvedness => "curvedness",
            CurvatureMeasure::ShapeIndex => "shape-index",
        }
    }

    /// The measure of (k1, k2), k1 >= k2.
    pub fn eval(self, k1: f64, k2: f64) -> f64 {
        match self {
            CurvatureMeasure::K1 => k1,
            CurvatureMeasure::K2 => k2,
            CurvatureMeasure::Mean => 0.5 * (k1 + k2),
            CurvatureMeasure::Gaussian => k1 * k2,
            CurvatureMeasure::Curvedness => (0.5 * (k1 * k1 + k2 * k2)).sqrt(),
            CurvatureMeasure::ShapeIndex => {
                if k1 == 0.0 && k2 == 0.0 {
                    0.0
                } else {
                    std::f64::consts::FRAC_2_PI * (k1 + k2).atan2(k1 - k2)
                }
            }
        }
    }
}

/// Colour from a curvature measure through a colour map over `range`
/// (clamped at the ends); the colour replaces the surface's before
/// lighting.
#[derive(Clone, Debug, PartialEq)]
pub struct CurvatureMap {
    pub measure: CurvatureMeasure,
    pub range: (f64, f64),
    /// Linear RGB at `TABLE` evenly spaced points over `range`.
    pub table: Vec<[f64; 3]>,
    /// Where the colours come from (for messages and the scene dump).
    pub source: String,
}

/// Entries of a curvature colour table.
pub const CURVATURE_TABLE: usize = 256;

impl CurvatureMap {
    /// The colour at measure value m: linear interpolation of the table,
    /// the GPU's lookup (glsl/include/illustrate.glsl).
    pub fn color(&self, m: f64) -> [f64; 3] {
        let n = self.table.len();
        let (lo, hi) = self.range;
        let t = ((m - lo) / (hi - lo)).clamp(0.0, 1.0);
        let t = if t.is_nan() { 0.0 } else { t };
        let x = t * (n - 1) as f64;
        let i = (x.floor() as usize).min(n - 2);
        let f = x - i as f64;
        let (a, b) = (self.table[i], self.table[i + 1]);
        [
            a[0] + (b[0] - a[0]) * f,
            a[1] + (b[1] - a[1]) * f,
            a[2] + (b[2] - a[2]) * f,
        ]
    }

    /// A table sampled from colour control points (x in [0, 1], rgb).
    pub fn table_from(points: &[(f64, [f64; 3])]) -> Vec<[f64; 3]> {
        (0..CURVATURE_TABLE)
            .map(|k| {
                let x = k as f64 / (CURVATURE_TABLE - 1) as f64;
                let j = points
                    .windows(2)
                    .position(|w| x <= w[1].0)
                    .unwrap_or(points.len() - 2);
                let (a, b) = (points[j], points[j + 1]);
                let f = if b.0 > a.0 {
                    ((x - a.0) / (b.0 - a.0)).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                [
                    a.1[0] + (b.1[0] - a.1[0]) * f,
                    a.1[1] + (b.1[1] - a.1[1]) * f,
                    a.1[2] + (b.1[2] - a.1[2]) * f,
                ]
            })
            .collect()
    }

    /// Built-in colour maps: `coolwarm` (Moreland's diverging map: blue,
    /// grey, red: negative, zero, positive measures), `grayscale`, `hot`.
    pub fn builtin(name: &str) -> Option<Vec<[f64; 3]>> {
        let pts: &[(f64, [f64; 3])] = match name {
            "coolwarm" => &[
                (0.0, [0.2298, 0.2987, 0.7537]),
                (0.5, [0.8654, 0.8654, 0.8654]),
                (1.0, [0.7057, 0.0156, 0.1502]),
            ],
            "grayscale" => &[(0.0, [0.0; 3]), (1.0, [1.0; 3])],
            "hot" => &[
                (0.0, [0.0, 0.0, 0.0]),
                (0.4, [0.9, 0.0, 0.0]),
                (0.8, [1.0, 0.9, 0.0]),
                (1.0, [1.0, 1.0, 1.0]),
            ],
            _ => return None,
        };
        Some(Self::table_from(pts))
    }
}

/// A 2D transfer function over (k1, k2) [Hadwiger et al. 03, "Curvature
/// Transfer Functions"]: an RGBA table over [-K, K]^2 (k1 along x, k2
/// along y from -K), interpolated bilinearly and clamped at the edges;
/// its colour is blended over the lit surface by its alpha, so regions of
/// zero alpha keep the base shading.
#[derive(Clone, Debug, PartialEq)]
pub struct CurvatureTf {
    /// K: the table spans [-K, K] per world unit on both axes.
    pub range: f64,
    pub width: usize,
    pub height: usize,
    /// Row-major from (k1, k2) = (-K, -K); linear RGB, alpha.
    pub table: Vec<[f64; 4]>,
    pub source: String,
    /// The analytic regions it was painted from (`from_regions`; empty
    /// for presets and images).
    pub regions: Vec<CurvatureRegion>,
}

/// A rectangle of the (k1, k2) plane (per world unit, inclusive) painted
/// one colour with one opacity.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CurvatureRegion {
    pub k1: (f64, f64),
    pub k2: (f64, f64),
    pub color: [f64; 3],
    pub opacity: f64,
}

/// Edge of a table painted from regions.
pub const CURVATURE_REGION_TABLE: usize = 128;

/// Edge of a preset's table.
pub const CURVATURE_TF_SIZE: usize = 64;

impl CurvatureTf {
    /// The RGBA at (k1, k2): bilinear over the table (the GPU's lookup).
    pub fn lookup(&self, k1: f64, k2: f64) -> [f64; 4] {
        let coord = |k: f64, n: usize| {
            let t = ((k + self.range) / (2.0 * self.range)).clamp(0.0, 1.0);
            let x = if t.is_nan() { 0.5 } else { t } * (n - 1) as f64;
            let i = (x.floor() as usize).min(n.saturating_sub(2));
            (i, (x - i as f64).min(1.0))
        };
        let (i, fx) = coord(k1, self.width);
        let (j, fy) = coord(k2, self.height);
        let at = |x: usize, y: usize| {
            self.table[y.min(self.height - 1) * self.width + x.min(self.width - 1)]
        };
        let (a, b, c, d) = (at(i, j), at(i + 1, j), at(i, j + 1), at(i + 1, j + 1));
        let mut o = [0.0; 4];
        for k in 0..4 {
            let lo = a[k] + (b[k] - a[k]) * fx;
            let hi = c[k] + (d[k] - c[k]) * fx;
            o[k] = lo + (hi - lo) * fy;
        }
        o
    }

    /// Presets over [-K, K]^2: `ridges` (dark where k1 >= K/2: the
    /// surface bends sharply convex across a line), `valleys` (light
    /// where k2 <= -K/2: sharply concave), `ridges-valleys` (both); alpha
    /// ramps linearly from K/2 to 3K/4 (so the table's bilinear lookup
    /// reproduces it up to the table's spacing), zero elsewhere.
    pub fn preset(name: &str, range: f64) -> Option<CurvatureTf> {
        let (ridges, valleys) = match name {
            "ridges" => (true, false),
            "valleys" => (false, true),
            "ridges-valleys" => (true, true),
            _ => return None,
        };
        let n = CURVATURE_TF_SIZE;
        let ramp = |x: f64| ((x - 0.5) / 0.25).clamp(0.0, 1.0);
        let mut table = Vec::with_capacity(n * n);
        for j in 0..n {
            let k2 = -1.0 + 2.0 * j as f64 / (n - 1) as f64;
            for i in 0..n {
                let k1 = -1.0 + 2.0 * i as f64 / (n - 1) as f64;
                let r = if ridges { ramp(k1) } else { 0.0 };
                let v = if valleys { ramp(-k2) } else { 0.0 };
                table.push(if r >= v {
                    [0.05, 0.05, 0.05, r]
                } else {
                    [0.95, 0.95, 0.95, v]
                });
            }
        }
        Some(CurvatureTf {
            range,
            width: n,
            height: n,
            table,
            source: name.to_string(),
            regions: Vec::new(),
        })
    }

    /// A table over [-K, K]^2 painted from analytic regions: each entry
    /// (at the grid points the lookup interpolates between) takes the
    /// last region holding its (k1, k2), alpha 0 outside all (the base
    /// shading). Edges are as sharp as the table's spacing 2K / 127.
    pub fn from_regions(regions: &[CurvatureRegion], range: f64) -> CurvatureTf {
        let n = CURVATURE_REGION_TABLE;
        let mut table = Vec::with_capacity(n * n);
        for j in 0..n {
            let k2 = range * (-1.0 + 2.0 * j as f64 / (n - 1) as f64);
            for i in 0..n {
                let k1 = range * (-1.0 + 2.0 * i as f64 / (n - 1) as f64);
                let hit = regions
                    .iter()
                    .rev()
                    .find(|r| (r.k1.0..=r.k1.1).contains(&k1) && (r.k2.0..=r.k2.1).contains(&k2));
                table.push(match hit {
                    Some(r) => [r.color[0], r.color[1], r.color[2], r.opacity],
                    None => [0.0; 4],
                });
            }
        }
        CurvatureTf {
            range,
            width: n,
            height: n,
            table,
            source: "regions".to_string(),
            regions: regions.to_vec(),
        }
    }
}

/// A lit sphere map [Sloan et al. 01]: the picture of a shaded sphere,
/// indexed by the eye-space normal (x right, y up), so the light and the
/// material are what the picture shows and turn with the camera. The
/// square image's inscribed disc is used: pixel (x, y) (row 0 at the top)
/// holds the sphere's colour where its normal is ((x + 1/2) / size * 2 -
/// 1, 1 - (y + 1/2) / size * 2, ...). Looked up bilinearly, clamped to
/// the image; the colour replaces the lit one.
#[derive(Clone, Debug, PartialEq)]
pub struct SphereMap {
    pub size: usize,
    /// Row-major from the top-left, linear RGB.
    pub table: Vec<[f64; 3]>,
    pub source: String,
}

/// Edge of a built-in sphere map.
pub const SPHERE_MAP_SIZE: usize = 128;

impl SphereMap {
    /// The colour for eye-space normal components (nx, ny) (the normal
    /// flipped toward the viewer): bilinear at the pixel-centred position.
    pub fn lookup(&self, nx: f64, ny: f64) -> [f64; 3] {
        let n = self.size;
        let coord = |t: f64| {
            let x = (t * n as f64 - 0.5).clamp(0.0, (n - 1) as f64);
            let x = if x.is_nan() { 0.0 } else { x };
            let i = (x.floor() as usize).min(n - 2);
            (i, x - i as f64)
        };
        let (i, fx) = coord(0.5 + 0.5 * nx);
        let (j, fy) = coord(0.5 - 0.5 * ny);
        let at = |x: usize, y: usize| self.table[y * n + x];
        let (a, b, c, d) = (at(i, j), at(i + 1, j), at(i, j + 1), at(i + 1, j + 1));
        let mut o = [0.0; 3];
        for k in 0..3 {
            let lo = a[k] + (b[k] - a[k]) * fx;
            let hi = c[k] + (d[k] - c[k]) * fx;
            o[k] = lo + (hi - lo) * fy;
        }
        o
    }

    /// This map at `edge` pixels a side (bilinear at the new pixel
    /// centres; itself when the size matches).
    pub fn resampled(&self, edge: usize) -> SphereMap {
        if edge == self.size {
            return self.clone();
        }
        let mut table = Vec::with_capacity(edge * edge);
        for y in 0..edge {
            for x in 0..edge {
                let nx = (x as f64 + 0.5) / edge as f64 * 2.0 - 1.0;
                let ny = 1.0 - (y as f64 + 0.5) / edge as f64 * 2.0;
                table.push(self.lookup(nx, ny));
            }
        }
        SphereMap {
            size: edge,
            table,
            source: self.source.clone(),
        }
    }

    /// Built-in spheres, rendered here: `clay` (warm grey, soft
    /// Blinn-Phong, light from the upper left), `metal` (dark base, a
    /// sharp highlight and a bright rim), `toon` (three flat bands and a
    /// white highlight).
    pub fn builtin(name: &str) -> Option<SphereMap> {
        let n = SPHERE_MAP_SIZE;
        let l = DVec3::new(-0.4, 0.5, 0.77).normalize();
        let shade = |nn: DVec3| -> [f64; 3] {
            let ndl = nn.dot(l).max(0.0);
            let h = (l + DVec3::Z).normalize();
            let ndh = nn.dot(h).max(0.0);
            match name {
                "clay" => {
                    let c = [0.80, 0.70, 0.60];
                    let s = 0.15 * ndh.powf(16.0);
                    c.map(|x| x * (0.25 + 0.75 * ndl) + s)
                }
                "metal" => {
                    let rim = (1.0 - nn.z).powi(3);
                    let s = ndh.powf(64.0);
                    [0.15, 0.16, 0.18].map(|x| x + 0.35 * ndl * x / 0.15 * 0.4 + s + 0.5 * rim)
                }
                _ => {
                    let band: f64 = if ndl > 0.75 {
                        1.0
                    } else if ndl > 0.35 {
                        0.65
                    } else {
                        0.3
                    };
                    let s = if ndh > 0.97 { 1.0 } else { 0.0 };
                    [0.30f64, 0.55, 0.85].map(|x| (x * band).max(s))
                }
            }
        };
        if !matches!(name, "clay" | "metal" | "toon") {
            return None;
        }
        let mut table = Vec::with_capacity(n * n);
        for y in 0..n {
            for x in 0..n {
                let nx = (x as f64 + 0.5) / n as f64 * 2.0 - 1.0;
                let ny = 1.0 - (y as f64 + 0.5) / n as f64 * 2.0;
                // Outside the disc: the rim's normal (the lookup clamps
                // there only at grazing normals).
                let r2 = nx * nx + ny * ny;
                let (px, py) = if r2 > 1.0 {
                    (nx / r2.sqrt(), ny / r2.sqrt())
                } else {
                    (nx, ny)
                };
                let nz = (1.0 - px * px - py * py).max(0.0).sqrt();
                table.push(shade(DVec3::new(px, py, nz)));
            }
        }
        Some(SphereMap {
            size: n,
            table,
            source: name.to_string(),
        })
    }
}

/// Curvature flow (lecture: "Visualizing Curvature Directions" [van Wijk
/// 03, Laramee et al. 03]): a principal direction field projected into
/// screen space and a dense noise texture advected along it, iteration
/// after iteration, in a history image that persists across frames:
///   F_{i+1}(x) = (1 - a) / (2m) sum_{k=1..m} (F_i(x + k L/m d(x))
///                + F_i(x - k L/m d(x))) + a N(x)
/// with d the unit screen direction of the field at the pixel's hit, L
/// the advection length in pixels, m = ceil(L) taps a side (at most one
/// pixel apart: single taps L away would couple only pixels a multiple of
/// L apart along a field that runs along the pixel grid, three
/// interleaved textures for L = 3), N a fixed white noise and F_0 = N.
/// Advecting both ways makes the sign of the (sign-free) principal
/// direction irrelevant and leaves no net transport: the map is a
/// contraction by 1 - a, so F converges geometrically to the steady
/// texture F* = a sum_j (1 - a)^j K^j N (K the two-way advection), noise
/// smeared along the field lines (K's variance L^2 (m + 1)(2m + 1) /
/// (6 m^2) per iteration, over (1 - a) / a iterations on average: 6.5
/// pixels at the defaults), and does not drift. Taps are bilinear; one that reads a pixel without a hit (or
/// outside the image) is replaced by F_i(x). The shading pass multiplies
/// the lit colour by 2 clamp(1/2 + contrast (F - 1/2), 0, 1).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CurvatureFlow {
    /// Follow the k2 direction (along the least curvature: a cylinder's
    /// axis) instead of the k1 direction.
    pub along_k2: bool,
    /// a: the noise's weight per iteration.
    pub blend: f64,
    /// L, pixels.
    pub length: f64,
    pub contrast: f64,
    /// Iterations per frame (the history persists between frames).
    pub iterations: usize,
}

/// Distance to the steady texture below which the flow counts as
/// converged (a quarter of an 8-bit step).
pub const FLOW_TOLERANCE: f64 = 1.0 / 1024.0;

impl Default for CurvatureFlow {
    fn default() -> Self {
        CurvatureFlow {
            along_k2: false,
            blend: 0.1,
            length: 3.0,
            contrast: 4.0,
            iterations: 8,
        }
    }
}

impl CurvatureFlow {
    /// Iterations after which |F - F*| <= FLOW_TOLERANCE everywhere:
    /// |F_0 - F*| <= 1 (values in [0, 1]) shrinks by 1 - a per iteration.
    pub fn iterations_to_converge(&self) -> usize {
        (FLOW_TOLERANCE.ln() / (1.0 - self.blend).ln())
            .ceil()
            .max(1.0) as usize
    }

    /// Iterations one frame runs: `iterations` rounded up to an even
    /// count (the ping-pong history ends each frame in the same image).
    pub fn iterations_per_frame(&self) -> usize {
        self.iterations.max(1).div_ceil(2) * 2
    }

    /// Frames from a reset until converged.
    pub fn frames_to_converge(&self) -> usize {
        self.iterations_to_converge()
            .div_ceil(self.iterations_per_frame())
    }

    /// The shading pass's factor for texture value f.
    pub fn factor(&self, f: f64) -> f64 {
        2.0 * (0.5 + self.contrast * (f - 0.5)).clamp(0.0, 1.0)
    }
}

/// Taps a side of the flow's advection over L pixels: ceil(L), at most
/// one pixel apart.
pub fn flow_taps(length: f64) -> usize {
    (length.ceil() as usize).clamp(1, 64)
}

/// The flow's white noise at pixel (x, y) in [0, 1) (a pcg hash, as
/// glsl/deferred/flow.comp).
pub fn flow_noise(x: u32, y: u32) -> f64 {
    let mut v = x
        .wrapping_mul(1973)
        .wrapping_add(y.wrapping_mul(9277))
        .wrapping_add(0x9e37_79b9);
    v = v.wrapping_mul(747_796_405).wrapping_add(2_891_336_453);
    v = ((v >> ((v >> 28) + 4)) ^ v).wrapping_mul(277_803_737);
    v = (v >> 22) ^ v;
    (v >> 8) as f64 / 16_777_216.0
}

/// The unit screen direction (pixels, y down) of world direction e at
/// point p for a camera with eye, unit basis (right, up, forward) and
/// tan(fov/2) tn, image w x h: the derivative of the projection along e,
/// normalized; zero where e projects to (almost) nothing.
#[allow(clippy::too_many_arguments)]
pub fn screen_direction(
    p: DVec3,
    e: DVec3,
    eye: DVec3,
    basis: (DVec3, DVec3, DVec3),
    tn: f64,
    w: u32,
    h: u32,
) -> (f64, f64) {
    let (r, u, f) = basis;
    let q = p - eye;
    let (qr, qu, qf) = (q.dot(r), q.dot(u), q.dot(f));
    let (er, eu, ef) = (e.dot(r), e.dot(u), e.dot(f));
    let aspect = w as f64 / h as f64;
    // d(ndc) / d(eps) of q + eps e, then to pixels (y down).
    let dx = (er * qf - qr * ef) / (qf * qf) / (tn * aspect) * 0.5 * w as f64;
    let dy = -(eu * qf - qu * ef) / (qf * qf) / tn * 0.5 * h as f64;
    let l = (dx * dx + dy * dy).sqrt();
    // Less than 1e-3 pixel per unit of e at this depth's footprint scale:
    // the direction runs along the view.
    let pix = 2.0 * tn * qf / h as f64;
    if !(l * pix > 1e-3) {
        return (0.0, 0.0);
    }
    (dx / l, dy / l)
}

/// One flow iteration over a w x h image: `hit` marks pixels with a hit,
/// `dir` their screen directions, `f` the history (F_i, replaced by
/// F_{i+1}).
pub fn flow_iterate(
    flow: &CurvatureFlow,
    w: u32,
    h: u32,
    hit: &[bool],
    dir: &[(f64, f64)],
    f: &mut [f64],
) {
    let (wi, hi) = (w as i64, h as i64);
    let prev = f.to_vec();
    let tap = |x: i64, y: i64| -> Option<f64> {
        if x < 0 || y < 0 || x >= wi || y >= hi || !hit[(y * wi + x) as usize] {
            return None;
        }
        Some(prev[(y * wi + x) as usize])
    };
    // Bilinear, a tap without a hit read as `own` (continuous in the
    // position: a tap's weight goes to 0 where it stops counting).
    let bilinear = |cx: f64, cy: f64, own: f64| -> f64 {
        let (x0, y0) = (cx.floor(), cy.floor());
        let (fx, fy) = (cx - x0, cy - y0);
        let (x0, y0) = (x0 as i64, y0 as i64);
        let t = |x, y| tap(x, y).unwrap_or(own);
        let lo = t(x0, y0) + (t(x0 + 1, y0) - t(x0, y0)) * fx;
        let hi = t(x0, y0 + 1) + (t(x0 + 1, y0 + 1) - t(x0, y0 + 1)) * fx;
        lo + (hi - lo) * fy
    };
    for y in 0..h {
        for x in 0..w {
            let i = (y * w + x) as usize;
            if !hit[i] {
                f[i] = flow_noise(x, y);
                continue;
            }
            let (dx, dy) = dir[i];
            let own = prev[i];
            let m = flow_taps(flow.length);
            let mut sum = 0.0;
            for k in 1..=m {
                let s = k as f64 * flow.length / m as f64;
                let (cx, cy) = (x as f64, y as f64);
                sum += bilinear(cx + s * dx, cy + s * dy, own);
                sum += bilinear(cx - s * dx, cy - s * dy, own);
            }
            f[i] = (1.0 - flow.blend) * sum / (2 * m) as f64 + flow.blend * flow_noise(x, y);
        }
    }
}

/// A style transfer function [Bruckner & Groeller 07] for DVR and hybrid
/// frames: nodes over the data value, each naming a style (a lit sphere
/// map); a sample's colour is its two neighbouring nodes' styles looked
/// up at its eye-space normal and mixed linearly by its position between
/// them (constant beyond the end nodes). Opacity stays the 1D TF's.
/// Stored as the lecture's three textures (glsl/include/style.glsl): the
/// TF table holds each entry's node coordinate (node index plus the
/// fraction toward the next) beside its opacity, a 1D table maps nodes
/// to layers, and the layers (all `size` a side) form a 2D x N array.
#[derive(Clone, Debug, PartialEq)]
pub struct StyleTf {
    /// Node values (data units, strictly increasing) and their layers.
    pub nodes: Vec<(f64, usize)>,
    /// The distinct styles, all the same size.
    pub layers: Vec<SphereMap>,
}

impl StyleTf {
    /// Nodes (value, style) with styles deduplicated into layers, each
    /// resampled (bilinear at pixel centres) to the largest edge.
    pub fn new(nodes: Vec<(f64, SphereMap)>) -> Result<StyleTf, String> {
        let mut maps: Vec<SphereMap> = Vec::new();
        let mut indexed = Vec::with_capacity(nodes.len());
        for (v, m) in nodes {
            let i = match maps.iter().position(|l| l.source == m.source) {
                Some(i) => i,
                None => {
                    maps.push(m);
                    maps.len() - 1
                }
            };
            indexed.push((v, i));
        }
        Self::from_distinct(indexed, maps)
    }

    /// Nodes (value, index into `maps`) over distinct styles (one copy of
    /// each image however many nodes name it), each resampled to the
    /// largest edge.
    pub fn from_distinct(
        nodes: Vec<(f64, usize)>,
        maps: Vec<SphereMap>,
    ) -> Result<StyleTf, String> {
        if nodes.is_empty() {
            return Err("a style transfer function needs at least one node".into());
        }
        for w in nodes.windows(2) {
            if !(w[1].0 > w[0].0) {
                return Err(format!(
                    "node values must increase: {} then {}",
                    w[0].0, w[1].0
                ));
            }
        }
        if let Some((v, _)) = nodes.iter().find(|(v, _)| !v.is_finite()) {
            return Err(format!("node value {v} is not finite"));
        }
        let edge = maps.iter().map(|m| m.size).max().unwrap_or(2);
        let layers = maps.iter().map(|m| m.resampled(edge)).collect();
        Ok(StyleTf { nodes, layers })
    }

    /// One style everywhere (a sphere map in a DVR or hybrid frame).
    pub fn single(m: &SphereMap) -> StyleTf {
        StyleTf {
            nodes: vec![(0.0, 0)],
            layers: vec![m.clone()],
        }
    }

    /// The node coordinate of data value v: i + (v - v_i) / (v_{i+1} -
    /// v_i) between nodes i and i + 1, clamped to [0, nodes - 1].
    pub fn node_coord(&self, v: f64) -> f64 {
        node_coord(&self.nodes, v)
    }

    /// The blended style at node coordinate f and eye-space lookup
    /// position (x, y): layers of nodes floor(f) and floor(f) + 1 mixed
    /// by the fraction.
    pub fn color(&self, f: f64, x: f64, y: f64) -> [f64; 3] {
        let m = self.nodes.len();
        let f = f.clamp(0.0, (m - 1) as f64);
        let i = (f.floor() as usize).min(m - 1);
        let j = (i + 1).min(m - 1);
        let t = f - i as f64;
        let a = self.layers[self.nodes[i].1].lookup(x, y);
        let b = self.layers[self.nodes[j].1].lookup(x, y);
        [0, 1, 2].map(|k| a[k] + (b[k] - a[k]) * t)
    }
}

/// `StyleTf::node_coord` over nodes (value, layer).
pub fn node_coord(n: &[(f64, usize)], v: f64) -> f64 {
    if n.is_empty() || !(v > n[0].0) {
        return 0.0;
    }
    for (i, w) in n.windows(2).enumerate() {
        if v < w[1].0 {
            return i as f64 + (v - w[0].0) / (w[1].0 - w[0].0);
        }
    }
    (n.len() - 1) as f64
}

/// A DVR sample's lit-sphere lookup position: the eye-space normal
/// (x, y) of the unit normal flipped toward the viewer, its radius scaled
/// by w = min(1, |g| / g0) (weak gradients, whose direction is noise,
/// look up toward the map's centre, the view-facing colour; w = 0 at a
/// zero gradient), then, with style contours, pushed out toward the rim
/// by the lecture's rule: with s = sqrt(k(2 - k)), k = min(1, T k_v), T
/// the contour thickness in world units and k_v the view curvature
/// estimate, where |n.v| <= s, delta = 1 - min(1, (s - |n.v|) / s) and
/// r' = min(1, r / delta).
pub fn style_lookup_position(ne: (f64, f64), w: f64, ndv: f64, contour: Option<f64>) -> (f64, f64) {
    let (x, y) = (ne.0 * w, ne.1 * w);
    let Some(k) = contour else {
        return (x, y);
    };
    let k = k.clamp(0.0, 1.0);
    let s = (k * (2.0 - k)).sqrt();
    let r = (x * x + y * y).sqrt();
    if !(s > 0.0) || ndv > s || r == 0.0 {
        return (x, y);
    }
    let delta = 1.0 - ((s - ndv) / s).min(1.0);
    let r2 = if delta > 0.0 {
        (r / delta).min(1.0)
    } else {
        1.0
    };
    (x * r2 / r, y * r2 / r)
}

/// The style contours' view curvature estimate [Bruckner & Groeller 07]:
/// the angle between the gradients at two successive samples along the
/// ray divided by the step (per world unit); 0 where either vanishes.
pub fn angle_curvature(g_prev: DVec3, g: DVec3, step: f64) -> f64 {
    let c = g_prev.cross(g).length();
    let d = g_prev.dot(g);
    if c == 0.0 && d == 0.0 {
        return 0.0;
    }
    c.atan2(d) / step
}

/// The eye-space (x right, y up) components of unit normal n flipped
/// toward `view`, for a camera with unit right and up vectors.
pub fn eye_normal(n: DVec3, view: DVec3, right: DVec3, up: DVec3) -> (f64, f64) {
    let n = if n.dot(view) < 0.0 { -n } else { n };
    (n.dot(right), n.dot(up))
}

/// Tone shading [Gooch et al. 98]: with t = (1 + n.l) / 2 the colour is
/// t k_warm + (1 - t) k_cool, k_cool = cool + alpha c, k_warm = warm +
/// beta c (c the surface's colour), times the light's intensity; no
/// highlight. Hue, not darkness, shows the orientation, so the shadowed
/// side keeps its detail.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ToneShading {
    pub warm: [f64; 3],
    pub cool: [f64; 3],
    pub alpha: f64,
    pub beta: f64,
}

impl Default for ToneShading {
    fn default() -> Self {
        // Gooch et al.'s values: b = y = 0.4, alpha = 0.2, beta = 0.6.
        ToneShading {
            warm: [0.4, 0.4, 0.0],
            cool: [0.0, 0.0, 0.4],
            alpha: 0.2,
            beta: 0.6,
        }
    }
}

/// Contours at the silhouettes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ContourMode {
    /// Where |n.v| <= sqrt(T k_v (2 - T k_v)), T the thickness in world
    /// units at the hit (`thickness` pixels times the pixel's footprint
    /// there), k_v the normal curvature along the view direction's
    /// tangent part [Kindlmann et al. 03]: on a surface of radius 1/k_v
    /// at the silhouette, the band's projected width is exactly T, so
    /// contours keep `thickness` pixels whatever the curvature (T k_v
    /// clamped to 1; no contour where k_v <= 0, the surface there curving
    /// toward the viewer).
    Kindlmann { thickness: f64 },
    /// Where |n.v| <= threshold: bands that widen where the surface is
    /// flat along the view and vanish where it is sharply curved.
    Plain { threshold: f64 },
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Contours {
    pub mode: ContourMode,
    /// Linear RGB replacing the shaded colour on a contour.
    pub color: [f64; 3],
}

/// The styles of a deferred isosurface frame (`[style]`); all off by
/// default (Blinn-Phong).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Style {
    pub curvature_map: Option<CurvatureMap>,
    pub curvature_tf: Option<CurvatureTf>,
    pub sphere_map: Option<SphereMap>,
    pub tone: Option<ToneShading>,
    pub contours: Option<Contours>,
    /// Deferred isosurfaces: curvature flow.
    pub curvature_flow: Option<CurvatureFlow>,
    /// DVR and hybrid frames: a style TF (without one, `sphere_map` is
    /// the one style).
    pub style_tf: Option<StyleTf>,
    /// DVR and hybrid styles: the gradient magnitude (data units per voxel
    /// of the smallest spacing) from which a sample's lookup uses its full
    /// normal (`style_lookup_position`); None: 1 % of the TF's domain.
    pub style_gradient: Option<f64>,
    /// DVR and hybrid styles: style contours this many pixels thick.
    pub style_contours: Option<f64>,
}

impl Style {
    /// No style at all.
    pub fn is_plain(&self) -> bool {
        !self.deferred_only() && self.sphere_map.is_none() && self.volume_only().is_none()
    }

    /// Styles only the deferred isosurface pipeline has (they read its
    /// curvature images).
    pub fn deferred_only(&self) -> bool {
        self.curvature_map.is_some()
            || self.curvature_tf.is_some()
            || self.tone.is_some()
            || self.contours.is_some()
            || self.curvature_flow.is_some()
    }

    /// The key of a style only DVR and hybrid frames have, if any.
    pub fn volume_only(&self) -> Option<&'static str> {
        if self.style_tf.is_some() {
            Some("style_tf")
        } else if self.style_contours.is_some() {
            Some("style_contours")
        } else if self.style_gradient.is_some() {
            Some("style_gradient")
        } else {
            None
        }
    }

    /// `style_gradient`, or 1 % of the TF's domain (data units) per voxel.
    pub fn style_gradient_or(&self, domain: (f64, f64)) -> f64 {
        self.style_gradient
            .unwrap_or(0.01 * (domain.1 - domain.0).abs())
            .max(1e-300)
    }

    /// The nodes and layers of `volume_styles` without copying a map.
    pub fn volume_style_parts(&self) -> Option<(Vec<(f64, usize)>, Vec<&SphereMap>)> {
        match (&self.style_tf, &self.sphere_map) {
            (Some(t), _) => Some((t.nodes.clone(), t.layers.iter().collect())),
            (None, Some(m)) => Some((vec![(0.0, 0)], vec![m])),
            _ => None,
        }
    }

    /// (nodes, layer edge) of `volume_styles` without building it.
    pub fn volume_style_shape(&self) -> Option<(usize, usize)> {
        self.volume_style_parts()
            .map(|(nodes, layers)| (nodes.len(), layers[0].size))
    }

    /// The style TF of a DVR or hybrid frame: `style_tf`, or the sphere
    /// map as the one style.
    pub fn volume_styles(&self) -> Option<std::borrow::Cow<'_, StyleTf>> {
        match (&self.style_tf, &self.sphere_map) {
            (Some(t), _) => Some(std::borrow::Cow::Borrowed(t)),
            (None, Some(m)) => Some(std::borrow::Cow::Owned(StyleTf::single(m))),
            _ => None,
        }
    }
}

/// The normal curvature along the tangent part of `view` (unit, toward
/// the eye) at a point with unit normal n, k1 direction e1 (unit,
/// tangent) and principal curvatures k1, k2 (Euler's formula k1 cos^2 +
/// k2 sin^2 of the angle to e1); None where the view is along the normal
/// (no tangent part: no silhouette).
pub fn view_curvature(n: DVec3, e1: DVec3, k1: f64, k2: f64, view: DVec3) -> Option<f64> {
    let w = view - view.dot(n) * n;
    let l2 = w.length_squared();
    if l2 <= 1e-24 {
        return None;
    }
    let c = w.dot(e1);
    let c2 = (c * c / l2).min(1.0);
    Some(k1 * c2 + k2 * (1.0 - c2))
}

/// Whether a hit is on a contour: `ndv` = |n.v|, `kv` the view
/// curvature, `footprint` world units per pixel at the hit.
pub fn on_contour(c: &Contours, ndv: f64, kv: Option<f64>, footprint: f64) -> bool {
    match c.mode {
        ContourMode::Plain { threshold } => ndv <= threshold,
        ContourMode::Kindlmann { thickness } => match kv {
            Some(k) if k > 0.0 => {
                let tk = (thickness * footprint * k).min(1.0);
                ndv <= (tk * (2.0 - tk)).sqrt()
            }
            _ => false,
        },
    }
}

/// Tone shading of colour c with unit normal n (flipped toward `view`)
/// and light direction l.
pub fn tone_shade(
    t: &ToneShading,
    c: [f64; 3],
    n: DVec3,
    view: DVec3,
    l: DVec3,
    i: f64,
) -> [f64; 3] {
    let n = if n.dot(view) < 0.0 { -n } else { n };
    let s = 0.5 * (1.0 + n.dot(l));
    let mut o = [0.0; 3];
    for k in 0..3 {
        let cool = t.cool[k] + t.alpha * c[k];
        let warm = t.warm[k] + t.beta * c[k];
        o[k] = i * (s * warm + (1.0 - s) * cool);
    }
    o
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn measures_of_known_shapes() {
        let si = CurvatureMeasure::ShapeIndex;
        assert!((si.eval(1.0, 1.0) - 1.0).abs() < 1e-15, "cap");
        assert!((si.eval(-1.0, -1.0) + 1.0).abs() < 1e-15, "cup");
        assert!((si.eval(1.0, 0.0) - 0.5).abs() < 1e-15, "ridge");
        assert!((si.eval(0.0, -1.0) + 0.5).abs() < 1e-15, "valley");
        assert_eq!(si.eval(1.0, -1.0), 0.0, "saddle");
        assert_eq!(si.eval(0.0, 0.0), 0.0, "plane");
        assert_eq!(CurvatureMeasure::Gaussian.eval(0.5, -2.0), -1.0);
        assert_eq!(CurvatureMeasure::Mean.eval(0.5, -2.0), -0.75);
        assert!((CurvatureMeasure::Curvedness.eval(3.0, -4.0) - 12.5f64.sqrt()).abs() < 1e-15);
    }

    #[test]
    fn colour_table_ends_and_middle() {
        let m = CurvatureMap {
            measure: CurvatureMeasure::Mean,
            range: (-1.0, 1.0),
            table: CurvatureMap::builtin("grayscale").unwrap(),
            source: "grayscale".into(),
        };
        assert_eq!(m.color(-5.0), [0.0; 3]);
        assert_eq!(m.color(5.0), [1.0; 3]);
        let c = m.color(0.0);
        assert!((c[0] - 0.5).abs() < 1e-12, "{c:?}");
        assert_eq!(m.color(f64::NAN), [0.0; 3]);
    }

    /// A sphere of radius R seen at the silhouette: the band |n.v| <=
    /// sqrt(Tk(2 - Tk)) ends where the projected distance from the
    /// silhouette, R (1 - cos phi), equals T.
    #[test]
    fn kindlmann_band_projects_to_the_thickness() {
        let r = 10.0;
        let c = Contours {
            mode: ContourMode::Kindlmann { thickness: 2.0 },
            color: [0.0; 3],
        };
        // Points on the circle at angle phi from the silhouette (view +z).
        let view = DVec3::Z;
        let mut edge = None;
        for k in 0..100_000 {
            let phi = k as f64 * 1e-5;
            let n = DVec3::new(phi.cos(), 0.0, phi.sin());
            let kv = view_curvature(n, DVec3::Y, 1.0 / r, 1.0 / r, view);
            if !on_contour(&c, n.dot(view).abs(), kv, 1.0) {
                edge = Some(r * (1.0 - phi.cos()));
                break;
            }
        }
        let w = edge.expect("the band ends");
        assert!((w - 2.0).abs() < 1e-3, "projected width {w}");
    }

    #[test]
    fn curvature_tf_preset_marks_ridges_and_valleys() {
        let k = 0.2;
        let t = CurvatureTf::preset("ridges-valleys", k).unwrap();
        assert_eq!(t.lookup(0.0, 0.0)[3], 0.0, "a plane keeps its shading");
        assert_eq!(t.lookup(0.08, -0.08)[3], 0.0, "below K/2");
        let r = t.lookup(0.19, 0.0);
        assert!(r[3] == 1.0 && r[0] < 0.1, "ridge {r:?}");
        let v = t.lookup(0.0, -0.19);
        assert!(v[3] == 1.0 && v[0] > 0.9, "valley {v:?}");
        // Clamped beyond the range, finite for NaN.
        assert_eq!(t.lookup(5.0, 0.0), r);
        assert!(t.lookup(f64::NAN, f64::NAN).iter().all(|x| x.is_finite()));
        // The ramp between K/2 and 3K/4 within a table cell's
        // interpolation (cell 2K/63): at 5K/8 alpha 1/2 +- 0.05.
        let m = t.lookup(0.625 * k, 0.0)[3];
        assert!((m - 0.5).abs() < 0.05, "{m}");
    }

    #[test]
    fn curvature_regions_paint_their_rectangles() {
        let red = CurvatureRegion {
            k1: (0.1, 1.0),
            k2: (-1.0, 1.0),
            color: [1.0, 0.0, 0.0],
            opacity: 1.0,
        };
        let blue = CurvatureRegion {
            k1: (-1.0, 1.0),
            k2: (-1.0, -0.1),
            color: [0.0, 0.0, 1.0],
            opacity: 0.5,
        };
        let t = CurvatureTf::from_regions(&[red, blue], 0.2);
        assert_eq!(t.lookup(0.15, 0.0), [1.0, 0.0, 0.0, 1.0], "inside red only");
        assert_eq!(
            t.lookup(0.0, -0.15),
            [0.0, 0.0, 1.0, 0.5],
            "inside blue only"
        );
        assert_eq!(
            t.lookup(0.15, -0.15),
            [0.0, 0.0, 1.0, 0.5],
            "the later region wins"
        );
        assert_eq!(t.lookup(0.0, 0.0), [0.0; 4], "outside: the base shading");
        assert_eq!(
            t.lookup(5.0, 5.0),
            [1.0, 0.0, 0.0, 1.0],
            "clamped at the edge"
        );
    }

    #[test]
    fn sphere_map_lookup_at_pixel_centres() {
        let m = SphereMap::builtin("clay").unwrap();
        let n = m.size;
        // The centre of pixel (x, y) returns that pixel.
        for (x, y) in [(64usize, 64usize), (10, 70), (100, 20)] {
            let nx = (x as f64 + 0.5) / n as f64 * 2.0 - 1.0;
            let ny = 1.0 - (y as f64 + 0.5) / n as f64 * 2.0;
            let c = m.lookup(nx, ny);
            let e = m.table[y * n + x];
            assert!(
                (0..3).all(|k| (c[k] - e[k]).abs() < 1e-12),
                "{c:?} vs {e:?}"
            );
        }
        assert!(m.lookup(f64::NAN, 2.0).iter().all(|x| x.is_finite()));
        assert!(SphereMap::builtin("plastic").is_none());
    }

    #[test]
    fn tone_spans_cool_to_warm() {
        let t = ToneShading::default();
        let l = DVec3::X;
        let lit = tone_shade(&t, [1.0; 3], DVec3::X, DVec3::Z, l, 1.0);
        let dark = tone_shade(&t, [1.0; 3], -DVec3::X + DVec3::Z * 1e-9, DVec3::Z, l, 1.0);
        assert!(
            (lit[0] - 1.0).abs() < 1e-12 && (lit[2] - 0.6).abs() < 1e-12,
            "{lit:?}"
        );
        assert!(
            (dark[0] - 0.2).abs() < 1e-6 && (dark[2] - 0.6).abs() < 1e-6,
            "{dark:?}"
        );
    }
}
