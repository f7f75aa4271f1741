//! The phase functions on the device (`glsl/bench/phase.comp`, which
//! evaluates `glsl/include/phase.glsl`) at given cosines, for the test
//! against the CPU twin (`crate::model::phase`).

use crate::gpu::{binding, Bind, BindingDecl, BindingKind as BK, Buffer, Gpu};
use crate::model::phase::PhaseFunction;

crate::gpu_block! {
    /// `PhaseParams` of `glsl/bench/phase.comp`.
    pub struct PhaseEvalParams {
        /// x: number of entries.
        pub count: glam::UVec4,
    }
}

/// Set 0 of `glsl/bench/phase.comp`.
pub const PHASE_EVAL_PARAMS: &[BindingDecl] = &[binding("PhaseParams", 0, BK::UniformBuffer)];
/// Set 2 of `glsl/bench/phase.comp`.
pub const PHASE_EVAL_BINDINGS: &[BindingDecl] = &[
    binding("Entries", 0, BK::StorageBuffer),
    binding("Out", 1, BK::StorageBuffer),
];

/// The device's density of each (phase function, cos theta), f32.
pub fn phase_on_device(gpu: &Gpu, entries: &[(PhaseFunction, f64)]) -> anyhow::Result<Vec<f64>> {
    use ash::vk;
    use gpu_allocator::MemoryLocation;
    let data: Vec<f32> = entries
        .iter()
        .flat_map(|(p, mu)| {
            let (kind, q) = p.gpu_params();
            [
                *mu as f32,
                kind as f32,
                0.0,
                0.0,
                q[0] as f32,
                q[1] as f32,
                q[2] as f32,
                0.0,
            ]
        })
        .collect();
    let n = entries.len().max(1);
    let ebuf = Buffer::upload(
        gpu,
        "phase_entries",
        &crate::render::f32_bytes(&data),
        vk::BufferUsageFlags::STORAGE_BUFFER,
    )?;
    let out = Buffer::new(
        gpu,
        "phase_out",
        (n * 16) as u64,
        vk::BufferUsageFlags::STORAGE_BUFFER,
        MemoryLocation::GpuToCpu,
    )?;
    let params = PhaseEvalParams {
        count: glam::UVec4::new(entries.len() as u32, 0, 0, 0),
    };
    let kernel = crate::bench::BenchKernel::new(
        gpu,
        "phase_eval",
        ("PhaseParams", params.bytes(), PHASE_EVAL_PARAMS),
        PHASE_EVAL_BINDINGS,
        &[
            ("Entries", Bind::Buffer(&ebuf)),
            ("Out", Bind::Buffer(&out)),
        ],
        crate::shaders::BENCH_PHASE_COMP,
        &[("phase", Vec::new())],
    )?;
    kernel.run(gpu, 0, [(n as u32).div_ceil(64), 1, 1])?;
    let v = crate::bench::read_vec4s(&out)?;
    Ok(v.iter().take(entries.len()).map(|q| q[0] as f64).collect())
}
