//! What a compiled shader says about its interface: the member names and
//! byte offsets of a uniform or push-constant block, and the (set, binding)
//! of every named resource. build.rs reflects every module once
//! (`spirv::interface`) and writes the table `shaders::INTERFACES`; the
//! embedded modules carry no names (`OpName` is stripped unless
//! `RTVG_SHADER_DEBUG=1`). A module that is not one of the embedded ones
//! is parsed here, and must still have its names. Tests compare the
//! interfaces with the Rust side (`gpu_block!` structs, binding
//! constants), so a layout that drifts is a failing test, not a wrong
//! image.

use super::spirv::{self, Interface, Members};

/// The interface build.rs recorded for an embedded module (found by
/// address: each `shaders::NAME` is one static), else the module's own.
fn interface_of(spv: &[u8]) -> Result<Interface, String> {
    match crate::shaders::interface(spv) {
        Some(i) => Ok(i),
        None => spirv::interface(spv),
    }
}

/// The members (name, byte offset) of the block type named `block`, in
/// member order; `None` when the module has no such block (unused blocks
/// are removed by the compiler).
pub fn block_members(spv: &[u8], block: &str) -> Result<Option<Members>, String> {
    let i = interface_of(spv)?;
    Ok(i.blocks
        .into_iter()
        .find(|(n, _)| n == block)
        .map(|(_, m)| m))
}

/// Every resource with a binding: (name, set, binding), where the name is
/// the block's type name for buffers (`BrickPool`) and the variable's name
/// for images (`ray_start_image`); sorted by (set, binding).
pub fn bindings(spv: &[u8]) -> Result<Vec<(String, u32, u32)>, String> {
    Ok(interface_of(spv)?.bindings)
}

/// Declares a `#[repr(C)]` uniform or push-constant block (std140-compatible
/// when every member is a glam `Vec4`/`IVec4`/`UVec4`/`Mat4` or an array of
/// them) with `MEMBERS`, the (name, byte offset) list a test compares with
/// the SPIR-V's (`block_members`), and `bytes()` for the upload.
#[macro_export]
macro_rules! gpu_block {
    ($(#[$meta:meta])* pub struct $name:ident { $($(#[$fmeta:meta])* pub $field:ident : $ty:ty,)* }) => {
        $(#[$meta])*
        #[repr(C)]
        #[derive(Clone, Copy, Debug, Default, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
        pub struct $name {
            $($(#[$fmeta])* pub $field: $ty,)*
        }
        impl $name {
            /// Member names and byte offsets, in declaration order.
            pub const MEMBERS: &'static [(&'static str, usize)] =
                &[$((stringify!($field), std::mem::offset_of!($name, $field)),)*];
            /// The block's bytes as the shader reads them.
            pub fn bytes(&self) -> &[u8] {
                bytemuck::bytes_of(self)
            }
        }
    };
}

/// Compares a Rust block with the one in a shader: `Err` names every
/// member whose name or offset differs.
pub fn check_block(
    spv: &[u8],
    shader: &str,
    block: &str,
    rust: &[(&str, usize)],
) -> Result<(), String> {
    let Some(members) = block_members(spv, block)? else {
        return Err(format!("{shader}: no block '{block}'"));
    };
    let mut errors = Vec::new();
    for k in 0..members.len().max(rust.len()) {
        let g = members.get(k);
        let r = rust.get(k);
        let same = match (g, r) {
            (Some((gn, go)), Some((rn, ro))) => gn == rn && *go as usize == *ro,
            _ => false,
        };
        if !same {
            errors.push(format!(
                "member {k}: GLSL {} vs Rust {}",
                g.map(|(n, o)| format!("{n} at {o}"))
                    .unwrap_or_else(|| "none".into()),
                r.map(|(n, o)| format!("{n} at {o}"))
                    .unwrap_or_else(|| "none".into())
            ));
        }
    }
    if errors.is_empty() {
        Ok(())
    } else {
        Err(format!(
            "{shader}: block '{block}' differs from the Rust struct:\n  {}",
            errors.join("\n  ")
        ))
    }
}
