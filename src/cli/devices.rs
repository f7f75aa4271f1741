//! `rtvg devices`: List Vulkan devices and whether rtvg can use them.

#[allow(unused_imports)]
use super::*;

pub fn run() -> Result<()> {
    let devs = crate::gpu::list_devices()?;
    if devs.is_empty() {
        outln!("no Vulkan devices (install mesa-vulkan-drivers: tools/setup.sh)");
    }
    for d in devs {
        outln!(
            "[{}] {} ({}, Vulkan {}) maxImageDimension3D {} maxStorageBufferRange {} MiB: {}",
            d.index,
            d.name,
            d.kind,
            d.api_version,
            d.max_image_dimension_3d,
            d.max_storage_buffer_range >> 20,
            match d.supported {
                Ok(()) => "usable".to_string(),
                Err(f) => format!("not usable (lacks {f})"),
            }
        );
    }
    Ok(())
}
