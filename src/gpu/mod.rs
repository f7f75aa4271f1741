//! The GPU layer: the only module that creates or destroys Vulkan objects.
//!
//! `Gpu` owns the instance, the device, one universal queue, the
//! gpu-allocator `Allocator` and (with validation on) the debug-utils
//! messenger that counts validation errors and warnings. Resources
//! (`Buffer`, `Image`, pipelines) hold an `Arc` of the shared context and free
//! what they own on drop, so every object has exactly one owner and teardown
//! order is enforced by reference counting: the device goes last.

pub mod access;
mod commands;
mod context;
pub mod declare;
pub mod descriptors;
mod frames;
pub mod graph;
pub mod os;
mod pipeline;
mod pipeline_store;
pub mod reflect;
mod resources;
pub mod spec_ids;
pub mod spirv;

pub use access::{Access, Stages};
pub use context::*;
pub use declare::Decl;
pub use descriptors::{
    binding, optional, Bind, BindingDecl, BindingKind, CachedSet, DescriptorSet, SetLayout,
    SET_FRAME, SET_PASS, SET_VOLUME,
};
pub use frames::Ticket;
pub use graph::{overwrites, uses, Graph, GraphTimes, Submission, Use};
pub use pipeline::*;
pub use pipeline_store::PipelineStats;
pub use resources::*;

/// Errors the caller cannot foresee: the driver, the device or its memory.
#[derive(Debug, thiserror::Error)]
pub enum GpuError {
    #[error(
        "Vulkan loader not found: {0} (install libvulkan1 and mesa-vulkan-drivers: tools/setup.sh)"
    )]
    Loader(String),
    #[error("no Vulkan device found (install mesa-vulkan-drivers for lavapipe: tools/setup.sh)")]
    NoDevice,
    #[error("device selection '{0}' matches no device; `rtvg devices` lists them")]
    NoSuchDevice(String),
    #[error("device '{device}' lacks a required feature: {feature}")]
    Unsupported { device: String, feature: String },
    #[error("validation requested but VK_LAYER_KHRONOS_validation is not installed (apt-get install vulkan-validationlayers)")]
    NoValidationLayer,
    #[error("the GPU device was lost while running {pass}")]
    DeviceLost { pass: String },
    #[error("out of GPU memory while {what}")]
    OutOfMemory { what: String },
    #[error("{what}: {result}")]
    Vk {
        what: String,
        result: ash::vk::Result,
    },
    #[error("gpu-allocator failed while allocating '{what}': {error}")]
    Alloc {
        what: String,
        error: gpu_allocator::AllocationError,
    },
    #[error("{0}")]
    Limit(String),
}

pub type GpuResult<T> = std::result::Result<T, GpuError>;

/// Turns a `vk::Result` into a `GpuError` that names what was being done.
pub(crate) fn vk_err(what: impl Into<String>) -> impl FnOnce(ash::vk::Result) -> GpuError {
    let what = what.into();
    move |result| match result {
        ash::vk::Result::ERROR_DEVICE_LOST => GpuError::DeviceLost { pass: what },
        ash::vk::Result::ERROR_OUT_OF_DEVICE_MEMORY | ash::vk::Result::ERROR_OUT_OF_HOST_MEMORY => {
            GpuError::OutOfMemory { what }
        }
        result => GpuError::Vk { what, result },
    }
}
