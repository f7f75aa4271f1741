//! SPIR-V of every shader under `glsl/`, compiled by build.rs (shaderc),
//! and each module's interface as build.rs reflected it (the embedded
//! modules carry no names unless built with `RTVG_SHADER_DEBUG=1`).

/// A module's interface as build.rs recorded it (`gpu::spirv::Interface`
/// in static form).
pub struct StaticInterface {
    /// The module it describes (the same static as `shaders::NAME`).
    pub spv: &'static [u8],
    /// (name, set, binding), sorted by (set, binding).
    pub bindings: &'static [(&'static str, u32, u32)],
    /// (block name, [(member name, byte offset)]), sorted by name.
    pub blocks: &'static [(&'static str, &'static [(&'static str, u32)])],
    /// Specialization constants (name, id), sorted by id.
    pub spec: &'static [(&'static str, u32)],
}

impl StaticInterface {
    pub fn to_interface(&self) -> crate::gpu::spirv::Interface {
        crate::gpu::spirv::Interface {
            bindings: self
                .bindings
                .iter()
                .map(|&(n, s, b)| (n.to_string(), s, b))
                .collect(),
            blocks: self
                .blocks
                .iter()
                .map(|&(n, m)| {
                    (
                        n.to_string(),
                        m.iter().map(|&(k, o)| (k.to_string(), o)).collect(),
                    )
                })
                .collect(),
            spec: self
                .spec
                .iter()
                .map(|&(n, id)| (n.to_string(), id))
                .collect(),
        }
    }
}

/// The recorded interface of an embedded module (`spv` holds the same
/// bytes as one of the `shaders::NAME` statics: the same address, or
/// else the same length and contents); `None` for any other bytes.
pub fn interface(spv: &[u8]) -> Option<crate::gpu::spirv::Interface> {
    INTERFACES
        .iter()
        .find(|i| {
            i.spv.len() == spv.len() && (std::ptr::eq(i.spv.as_ptr(), spv.as_ptr()) || i.spv == spv)
        })
        .map(StaticInterface::to_interface)
}

include!(concat!(env!("OUT_DIR"), "/shaders.rs"));
