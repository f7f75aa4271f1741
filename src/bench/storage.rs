//! `rtvg bench-storage`: the plain ray caster with the volume in a storage
//! buffer against a sampled 3D image.

use super::{median, read_vec4s, BenchKernel};
use crate::gpu::{binding, BindingDecl, BindingKind as BK, Gpu};
use crate::scene::Scene;

crate::gpu_block! {
    /// `Params` of `glsl/bench/storage.comp`.
    pub struct StorageBenchParams {
        pub eye: glam::Vec4,
        /// right * tan(fov/2) * aspect.
        pub cam_right: glam::Vec4,
        /// up * tan(fov/2).
        pub cam_up: glam::Vec4,
        /// w: near.
        pub cam_forward: glam::Vec4,
        pub box_min: glam::Vec4,
        pub box_max: glam::Vec4,
        pub spacing: glam::Vec4,
        pub dims: glam::IVec4,
        /// lo, 1/(hi-lo), table size, step h (world).
        pub tf_map: glam::Vec4,
        pub size: glam::UVec4,
    }
}

/// Set 0 of `glsl/bench/storage.comp`.
pub const STORAGE_BENCH_PARAMS: &[BindingDecl] = &[binding("Params", 0, BK::UniformBuffer)];
/// Set 2 of `glsl/bench/storage.comp`.
pub const STORAGE_BENCH_BINDINGS: &[BindingDecl] = &[
    binding("Voxels", 0, BK::StorageBuffer),
    binding("volume_tex", 1, BK::SampledImage),
    binding("Tf", 2, BK::StorageBuffer),
    binding("Out", 3, BK::StorageBuffer),
    binding("Samples", 4, BK::StorageBuffer),
];

/// One variant of `rtvg bench-storage`.
pub struct StorageBenchRow {
    pub name: String,
    /// Median ms per frame.
    pub ms: f64,
    /// Samples taken per frame.
    pub samples: u64,
}

impl StorageBenchRow {
    pub fn msamples_per_s(&self) -> f64 {
        self.samples as f64 / (self.ms * 1e-3) / 1e6
    }
}

/// `rtvg bench-storage`: the plain ray caster with the volume in a storage
/// buffer (filtered by hand) against a sampled 3D image (filtered by the
/// sampler), alternating `frames` runs of each. Returns each variant's
/// median ms and samples per frame, and the largest difference between
/// their images (the sampler's filter weight precision).
pub fn storage_bench(
    gpu: &Gpu,
    scene: &Scene,
    frames: usize,
) -> anyhow::Result<(Vec<StorageBenchRow>, f64)> {
    use crate::gpu::{Bind, Buffer, Image3D, Sampler};
    use ash::vk;
    use glam::{IVec4, UVec4, Vec4};
    use gpu_allocator::MemoryLocation;
    let v = &scene.volume;
    let crate::volume::VoxelData::U8(bytes) = &v.data else {
        anyhow::bail!(
            "{}: bench-storage measures u8 volumes (this one is {})",
            v.name,
            v.dtype()
        );
    };
    let s = &scene.settings;
    let mut words = bytes.clone();
    while words.len() % 4 != 0 {
        words.push(0);
    }
    let vox = Buffer::upload(
        gpu,
        "bench_voxels",
        &words,
        vk::BufferUsageFlags::STORAGE_BUFFER,
    )?;
    let dims = [v.dims[0] as u32, v.dims[1] as u32, v.dims[2] as u32];
    let tex = Image3D::upload(
        gpu,
        "bench_volume_texture",
        dims,
        vk::Format::R8_UNORM,
        bytes,
    )?;
    let sampler = Sampler::linear_clamp(gpu, "bench_sampler")?;
    let h = s.step_world(v);
    let unit = s.unit(v);
    // Raw values are the TF's data values here (value map not applied).
    let domain = scene.tf.domain();
    let n = 4096;
    let table: Vec<f32> = scene
        .tf
        .table(n, domain)
        .into_iter()
        .flat_map(|e| {
            [
                e[0],
                e[1],
                e[2],
                crate::tf::correct_opacity(e[3] as f64, h, unit) as f32,
            ]
        })
        .collect();
    let tf = Buffer::upload(
        gpu,
        "bench_tf",
        &crate::render::f32_bytes(&table),
        vk::BufferUsageFlags::STORAGE_BUFFER,
    )?;
    let px = (s.width * s.height) as u64;
    let out = Buffer::new(
        gpu,
        "bench_out",
        px * 16,
        vk::BufferUsageFlags::STORAGE_BUFFER,
        MemoryLocation::GpuToCpu,
    )?;
    let samples = Buffer::new(
        gpu,
        "bench_samples",
        px * 4,
        vk::BufferUsageFlags::STORAGE_BUFFER,
        MemoryLocation::GpuToCpu,
    )?;
    let cam = &scene.camera;
    let (r, u, f) = cam.basis();
    let tn = (0.5 * cam.fov_y.to_radians()).tan();
    let aspect = s.width as f64 / s.height as f64;
    let v4 = |a: [f64; 4]| Vec4::from_array(a.map(|x| x as f32));
    let (lo, hi) = (v.box_min(), v.box_max());
    let params = StorageBenchParams {
        eye: v4([cam.eye.x, cam.eye.y, cam.eye.z, 0.0]),
        cam_right: v4([r.x * tn * aspect, r.y * tn * aspect, r.z * tn * aspect, 0.0]),
        cam_up: v4([u.x * tn, u.y * tn, u.z * tn, 0.0]),
        cam_forward: v4([f.x, f.y, f.z, cam.near]),
        box_min: v4([lo.x, lo.y, lo.z, 0.0]),
        box_max: v4([hi.x, hi.y, hi.z, 0.0]),
        spacing: v4([v.spacing[0], v.spacing[1], v.spacing[2], 0.0]),
        dims: IVec4::new(dims[0] as i32, dims[1] as i32, dims[2] as i32, 0),
        tf_map: v4([domain.0, 1.0 / (domain.1 - domain.0), n as f64, h]),
        size: UVec4::new(s.width, s.height, 0, 0),
    };
    let names = [
        "storage buffer, trilinear by hand",
        "sampled 3D image, sampler trilinear",
    ];
    let kernel = BenchKernel::new(
        gpu,
        "bench_storage",
        ("Params", params.bytes(), STORAGE_BENCH_PARAMS),
        STORAGE_BENCH_BINDINGS,
        &[
            ("Voxels", Bind::Buffer(&vox)),
            ("volume_tex", Bind::Sampled(&tex, &sampler)),
            ("Tf", Bind::Buffer(&tf)),
            ("Out", Bind::Buffer(&out)),
            ("Samples", Bind::Buffer(&samples)),
        ],
        crate::shaders::BENCH_STORAGE_COMP,
        &[
            (names[0], vec![(crate::gpu::spec_ids::STORAGE, 0)]),
            (names[1], vec![(crate::gpu::spec_ids::STORAGE, 1)]),
        ],
    )?;
    let groups = [s.width.div_ceil(8), s.height.div_ceil(8), 1];
    let run = |k: usize| -> crate::gpu::GpuResult<(f64, Vec<[f32; 4]>, u64)> {
        let ms = kernel.run(gpu, k, groups)?;
        let img = read_vec4s(&out)?;
        let taken = samples
            .read()?
            .chunks_exact(4)
            .map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]]) as u64)
            .sum();
        Ok((ms, img, taken))
    };
    // Warm-up (pipelines compile at the first dispatch), then alternate.
    let (_, a0, na) = run(0)?;
    let (_, b0, nb) = run(1)?;
    let diff = a0
        .iter()
        .zip(&b0)
        .flat_map(|(x, y)| (0..4).map(move |i| (x[i] - y[i]).abs() as f64))
        .fold(0.0, f64::max);
    let mut times = [Vec::new(), Vec::new()];
    for _ in 0..frames.max(1) {
        for k in 0..2 {
            times[k].push(run(k)?.0);
        }
    }
    let res = (0..2)
        .map(|k| StorageBenchRow {
            name: names[k].to_string(),
            ms: median(&mut times[k]),
            samples: [na, nb][k],
        })
        .collect();
    Ok((res, diff))
}
