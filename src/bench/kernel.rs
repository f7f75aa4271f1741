//! The bench kernels' shared harness: a compute kernel's uniform block,
//! resources and pipelines (`rtvg bench-storage`, `rtvg bench-cubic`, the
//! phase evaluation), run and read back.

use crate::gpu::{BindingDecl, Gpu, GpuResult};

/// A bench kernel's uniform block (set 0) and resources (set 2), and its
/// pipelines (one per specialization): what `rtvg bench-storage` and
/// `rtvg bench-cubic` share.
pub(crate) struct BenchKernel {
    _ubo: crate::gpu::Buffer,
    params_set: crate::gpu::DescriptorSet,
    set: crate::gpu::DescriptorSet,
    pub pipelines: Vec<crate::gpu::Pipeline>,
}

impl BenchKernel {
    /// `block`: the uniform block's name and bytes with its layout;
    /// `binds`: set 2's resources; one pipeline of `spv` per `(name, spec)`.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn new(
        gpu: &Gpu,
        label: &str,
        block: (&str, &[u8], &[BindingDecl]),
        bindings: &[BindingDecl],
        binds: &[(&str, crate::gpu::Bind)],
        spv: &[u8],
        variants: &[(&str, Vec<crate::gpu::Spec>)],
    ) -> GpuResult<BenchKernel> {
        use crate::gpu::{Bind, Buffer, DescriptorSet, Pipeline, SetLayout, SET_FRAME, SET_PASS};
        let (name, bytes, decls) = block;
        let mut ubo = Buffer::new(
            gpu,
            &format!("{label}_params"),
            bytes.len() as u64,
            ash::vk::BufferUsageFlags::UNIFORM_BUFFER,
            gpu_allocator::MemoryLocation::CpuToGpu,
        )?;
        ubo.write(0, bytes)?;
        let params_layout = SetLayout::new(gpu, &format!("{label}_params"), SET_FRAME, decls)?;
        let layout = SetLayout::new(gpu, label, SET_PASS, bindings)?;
        let params_set = DescriptorSet::new(gpu, &params_layout, &format!("{label}_params"))?;
        params_set.write(&[(name, Bind::Buffer(&ubo))]);
        let set = DescriptorSet::new(gpu, &layout, label)?;
        set.write(binds);
        let pipelines = variants
            .iter()
            .map(|(n, spec)| Pipeline::compute(gpu, n, spv, &[&params_layout, &layout], spec))
            .collect::<GpuResult<Vec<_>>>()?;
        Ok(BenchKernel {
            _ubo: ubo,
            params_set,
            set,
            pipelines,
        })
    }

    /// Runs pipeline `k` over `groups` workgroups, its writes made visible
    /// to the host; returns the wall time.
    pub(crate) fn run(&self, gpu: &Gpu, k: usize, groups: [u32; 3]) -> GpuResult<f64> {
        use ash::vk;
        let pl = &self.pipelines[k];
        let dt = gpu.submit("bench kernel", |cmd| {
            pl.bind(cmd, &[&self.params_set, &self.set]);
            gpu.dispatch(cmd, groups[0], groups[1], groups[2]);
            crate::gpu::memory_barrier(
                gpu,
                cmd,
                vk::PipelineStageFlags2::COMPUTE_SHADER,
                vk::AccessFlags2::SHADER_STORAGE_WRITE,
                vk::PipelineStageFlags2::HOST,
                vk::AccessFlags2::HOST_READ,
            );
        })?;
        Ok(dt.as_secs_f64() * 1e3)
    }
}

/// A host-visible buffer's contents as vec4s of f32.
pub(crate) fn read_vec4s(b: &crate::gpu::Buffer) -> GpuResult<Vec<[f32; 4]>> {
    Ok(b.read()?
        .chunks_exact(16)
        .map(|c| {
            let g =
                |k: usize| f32::from_le_bytes([c[4 * k], c[4 * k + 1], c[4 * k + 2], c[4 * k + 3]]);
            [g(0), g(1), g(2), g(3)]
        })
        .collect())
}
