//! `rtvg bench-cubic`: the tri-cubic B-spline's value, gradient and Hessian
//! on the device by three constructions (`glsl/bench/cubic.comp`), each
//! timed and compared with the CPU twin's 64-tap f64 sum
//! (`crate::volume::cubic`) at the same points, including the principal
//! curvatures of the level set through each point.

use crate::gpu::{binding, BindingDecl, BindingKind as BK, Gpu};
use crate::model::curvature::curvature;
use crate::volume::{DType, Volume};
use glam::{DMat3, DVec3};

crate::gpu_block! {
    /// `CubicParams` of `glsl/bench/cubic.comp`.
    pub struct CubicBenchParams {
        /// Volume dims, w: number of points.
        pub dims: glam::IVec4,
        /// x: stored units per normalized texel value of the image.
        pub scale: glam::Vec4,
    }
}

/// Set 0 of `glsl/bench/cubic.comp`.
pub const CUBIC_BENCH_PARAMS: &[BindingDecl] = &[binding("CubicParams", 0, BK::UniformBuffer)];
/// Set 2 of `glsl/bench/cubic.comp`.
pub const CUBIC_BENCH_BINDINGS: &[BindingDecl] = &[
    binding("Voxels", 0, BK::StorageBuffer),
    binding("volume_tex", 1, BK::SampledImage),
    binding("Points", 2, BK::StorageBuffer),
    binding("Out", 3, BK::StorageBuffer),
];

/// The constructions, in VARIANT order.
pub const CUBIC_VARIANTS: [&str; 3] = [
    "64 taps, storage buffer",
    "8+ trilinear by hand (92 fetches)",
    "8+ trilinear, sampler (92 fetches)",
];

/// One construction's speed and error against the CPU twin.
#[derive(Clone, Debug)]
pub struct CubicBenchRow {
    pub name: &'static str,
    /// Median ms for all points.
    pub ms: f64,
    pub points: usize,
    /// Largest |value - cpu| relative to the volume's value range.
    pub value_err: f64,
    /// Largest |g - g_cpu| / max(|g_cpu|, floor), floor = 1e-3 of the
    /// value range per voxel.
    pub gradient_err: f64,
    /// RMS over points of |H - H_cpu|_F / max(|H_cpu|_F, floor).
    pub hessian_err: f64,
    /// Median and 99th percentile of |k - k_cpu| / (|k_cpu|max + 1/64) over
    /// both curvatures, points with |g_cpu| above the floor:
    /// curvature error relative to the local curvature, floored at a
    /// radius of 64 voxels so flat regions do not divide by ~0.
    pub curvature_p50: f64,
    pub curvature_p99: f64,
}

impl CubicBenchRow {
    pub fn mevals_per_s(&self) -> f64 {
        self.points as f64 / (self.ms * 1e-3) / 1e6
    }
}

/// The sampled image's format for a voxel type, and the stored units per
/// normalized texel value.
pub fn image_format(dtype: DType) -> (ash::vk::Format, f32) {
    use ash::vk::Format;
    match dtype {
        DType::U8 => (Format::R8_UNORM, 255.0),
        DType::U16 => (Format::R16_UNORM, 65535.0),
        // -32768 reads as -1.0 like -32767: one unit off at that extreme.
        DType::I16 => (Format::R16_SNORM, 32767.0),
        DType::F32 => (Format::R32_SFLOAT, 1.0),
    }
}

/// The points: `n` voxel coordinates, deterministic (a fixed LCG), uniform
/// over the volume inside its outermost half voxel.
pub fn bench_points(dims: [usize; 3], n: usize) -> Vec<DVec3> {
    let mut s: u64 = 0x9E37_79B9_7F4A_7C15;
    let mut next = || {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (s >> 11) as f64 / (1u64 << 53) as f64
    };
    (0..n)
        .map(|_| {
            DVec3::new(
                next() * (dims[0] as f64 - 1.0),
                next() * (dims[1] as f64 - 1.0),
                next() * (dims[2] as f64 - 1.0),
            )
        })
        .collect()
}

/// The device's answer at each point: value, gradient, Hessian (voxel units).
pub type CubicOut = Vec<(f64, DVec3, DMat3)>;

/// Runs each construction `frames` times (alternating, after a warm-up) at
/// `points` (voxel coordinates) of `volume` (held in memory). Returns the
/// rows and each construction's output of the warm-up run.
pub fn cubic_bench(
    gpu: &Gpu,
    volume: &Volume,
    points: &[DVec3],
    frames: usize,
) -> anyhow::Result<(Vec<CubicBenchRow>, Vec<CubicOut>)> {
    use crate::gpu::{Bind, Buffer, Image3D, Sampler};
    use ash::vk;
    use gpu_allocator::MemoryLocation;
    if volume.is_virtual() {
        anyhow::bail!(
            "{}: bench-cubic needs the volume in memory (not a brick cache or a virtual generated volume)",
            volume.name
        );
    }
    let dims = volume.dims;
    let dtype = volume.dtype();
    let bytes = volume.data.to_gpu_bytes();
    let (format, scale) = image_format(dtype);
    let props = gpu.format_properties(format);
    if !props
        .optimal_tiling_features
        .contains(vk::FormatFeatureFlags::SAMPLED_IMAGE_FILTER_LINEAR)
    {
        anyhow::bail!(
            "{}: this device cannot filter {format:?} images linearly (the sampler construction needs it)",
            gpu.device_name
        );
    }
    let vox = Buffer::upload(
        gpu,
        "cubic_voxels",
        &bytes,
        vk::BufferUsageFlags::STORAGE_BUFFER,
    )?;
    let d32 = [dims[0] as u32, dims[1] as u32, dims[2] as u32];
    let texels = &bytes[..volume.voxel_count() * dtype.size()];
    let tex = Image3D::upload(gpu, "cubic_volume_texture", d32, format, texels)?;
    let sampler = Sampler::linear_clamp(gpu, "cubic_sampler")?;
    let pts: Vec<f32> = points
        .iter()
        .flat_map(|p| [p.x as f32, p.y as f32, p.z as f32, 0.0])
        .collect();
    let pbuf = Buffer::upload(
        gpu,
        "cubic_points",
        &crate::render::f32_bytes(&pts),
        vk::BufferUsageFlags::STORAGE_BUFFER,
    )?;
    let out = Buffer::new(
        gpu,
        "cubic_out",
        (points.len().max(1) * 48) as u64,
        vk::BufferUsageFlags::STORAGE_BUFFER,
        MemoryLocation::GpuToCpu,
    )?;
    let params = CubicBenchParams {
        dims: glam::IVec4::new(
            d32[0] as i32,
            d32[1] as i32,
            d32[2] as i32,
            points.len() as i32,
        ),
        scale: glam::Vec4::new(scale, 0.0, 0.0, 0.0),
    };
    use crate::gpu::spec_ids as ids;
    let variants: Vec<(&str, Vec<crate::gpu::Spec>)> = (0..3u32)
        .map(|k| {
            (
                CUBIC_VARIANTS[k as usize],
                vec![(ids::VARIANT, k), (ids::DTYPE, dtype.gpu_code())],
            )
        })
        .collect();
    let kernel = crate::bench::BenchKernel::new(
        gpu,
        "bench_cubic",
        ("CubicParams", params.bytes(), CUBIC_BENCH_PARAMS),
        CUBIC_BENCH_BINDINGS,
        &[
            ("Voxels", Bind::Buffer(&vox)),
            ("volume_tex", Bind::Sampled(&tex, &sampler)),
            ("Points", Bind::Buffer(&pbuf)),
            ("Out", Bind::Buffer(&out)),
        ],
        crate::shaders::BENCH_CUBIC_COMP,
        &variants,
    )?;
    let groups = [(points.len() as u32).div_ceil(64), 1, 1];
    let run = |k: usize| kernel.run(gpu, k, groups);
    let read = || -> crate::gpu::GpuResult<CubicOut> {
        let v = crate::bench::read_vec4s(&out)?;
        let f = |q: [f32; 4]| q.map(|x| x as f64);
        Ok((0..points.len())
            .map(|p| {
                let (a, b, c) = (f(v[3 * p]), f(v[3 * p + 1]), f(v[3 * p + 2]));
                let (xx, yy, zz, xy, xz, yz) = (b[0], b[1], b[2], c[0], c[1], c[2]);
                (
                    a[0],
                    DVec3::new(a[1], a[2], a[3]),
                    DMat3::from_cols(
                        DVec3::new(xx, xy, xz),
                        DVec3::new(xy, yy, yz),
                        DVec3::new(xz, yz, zz),
                    ),
                )
            })
            .collect())
    };
    let mut outs = Vec::new();
    for k in 0..3 {
        run(k)?;
        outs.push(read()?);
    }
    let mut times = [Vec::new(), Vec::new(), Vec::new()];
    for _ in 0..frames.max(1) {
        for (k, t) in times.iter_mut().enumerate() {
            t.push(run(k)?);
        }
    }
    let cpu = cpu_twin(volume, points);
    let range = (volume.range.1 - volume.range.0).max(f64::MIN_POSITIVE);
    let rows = (0..3)
        .map(|k| {
            let mut t = times[k].clone();
            let mut e = errors(&cpu, &outs[k], range);
            e.name = CUBIC_VARIANTS[k];
            e.ms = crate::bench::median(&mut t);
            e.points = points.len();
            e
        })
        .collect();
    Ok((rows, outs))
}

/// The CPU twin (f64, 64 taps, clamped taps) at each point.
pub fn cpu_twin(volume: &Volume, points: &[DVec3]) -> CubicOut {
    points
        .iter()
        .map(|&x| {
            let s = volume.cubic_voxel(x);
            (s.value, s.gradient, s.hessian)
        })
        .collect()
}

/// Errors of `gpu` against `cpu` (see `CubicBenchRow`).
pub fn errors(cpu: &CubicOut, gpu: &CubicOut, range: f64) -> CubicBenchRow {
    let mut value_err = 0.0f64;
    let mut gradient_err = 0.0f64;
    let mut hsq = 0.0;
    let mut hn = 0usize;
    // Floors: a gradient or Hessian below 1e-3 of the value range per voxel
    // is flat at f32 precision (constant regions of a CT: the device's
    // rounding over a zero reference is not a relative error).
    let floor = 1e-3 * range;
    let mut k = Vec::new();
    for (c, g) in cpu.iter().zip(gpu) {
        value_err = value_err.max((c.0 - g.0).abs() / range);
        let gl = c.1.length();
        gradient_err = gradient_err.max((c.1 - g.1).length() / gl.max(floor));
        hsq += (frob(c.2 - g.2) / frob(c.2).max(floor)).powi(2);
        hn += 1;
        if gl > floor {
            let a = curvature(c.1, c.2, true);
            let b = curvature(g.1, g.2, true);
            if let (Some(a), Some(b)) = (a, b) {
                let scale = a.k1.abs().max(a.k2.abs()) + 1.0 / 64.0;
                k.push((a.k1 - b.k1).abs() / scale);
                k.push((a.k2 - b.k2).abs() / scale);
            } else if a.is_some() != b.is_some() {
                k.push(f64::INFINITY);
            }
        }
    }
    k.sort_by(|a, b| a.total_cmp(b));
    let pct = |q: f64| {
        if k.is_empty() {
            0.0
        } else {
            k[((k.len() - 1) as f64 * q).round() as usize]
        }
    };
    CubicBenchRow {
        name: "",
        ms: 0.0,
        points: cpu.len(),
        value_err,
        gradient_err,
        hessian_err: (hsq / hn.max(1) as f64).sqrt(),
        curvature_p50: pct(0.5),
        curvature_p99: pct(0.99),
    }
}

fn frob(m: DMat3) -> f64 {
    m.to_cols_array().iter().map(|x| x * x).sum::<f64>().sqrt()
}
