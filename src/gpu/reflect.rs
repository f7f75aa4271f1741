//! What a compiled shader says about its interface, read from the SPIR-V
//! (build.rs keeps the names, `OpName`, in every shader build): the member
//! names and byte offsets of a uniform or push-constant block, and the
//! (set, binding) of every named resource. Tests compare them with the Rust
//! side (`gpu_block!` structs, binding constants), so a layout that drifts
//! is a failing test, not a wrong image.

use std::collections::HashMap;

const OP_NAME: u32 = 5;
const OP_MEMBER_NAME: u32 = 6;
const OP_VARIABLE: u32 = 59;
const OP_DECORATE: u32 = 71;
const OP_MEMBER_DECORATE: u32 = 72;
const OP_TYPE_POINTER: u32 = 32;
const DECORATION_BINDING: u32 = 33;
const DECORATION_DESCRIPTOR_SET: u32 = 34;
const DECORATION_OFFSET: u32 = 35;

struct Module {
    names: HashMap<u32, String>,
    member_names: HashMap<(u32, u32), String>,
    member_offsets: HashMap<(u32, u32), u32>,
    bindings: HashMap<u32, u32>,
    sets: HashMap<u32, u32>,
    /// Variable id -> pointer type id.
    variables: Vec<(u32, u32)>,
    /// Pointer type id -> pointee type id.
    pointers: HashMap<u32, u32>,
}

fn string(words: &[u32]) -> String {
    let bytes: Vec<u8> = words.iter().flat_map(|w| w.to_le_bytes()).collect();
    let end = bytes.iter().position(|&b| b == 0).unwrap_or(bytes.len());
    String::from_utf8_lossy(&bytes[..end]).into_owned()
}

fn parse(spv: &[u8]) -> Result<Module, String> {
    if spv.len() % 4 != 0 || spv.len() < 20 {
        return Err(format!("not SPIR-V: {} bytes", spv.len()));
    }
    let words: Vec<u32> = spv
        .chunks_exact(4)
        .map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect();
    if words[0] != 0x0723_0203 {
        return Err(format!("not SPIR-V: magic {:#x}", words[0]));
    }
    let mut m = Module {
        names: HashMap::new(),
        member_names: HashMap::new(),
        member_offsets: HashMap::new(),
        bindings: HashMap::new(),
        sets: HashMap::new(),
        variables: Vec::new(),
        pointers: HashMap::new(),
    };
    let mut i = 5;
    while i < words.len() {
        let count = (words[i] >> 16) as usize;
        let op = words[i] & 0xffff;
        if count == 0 || i + count > words.len() {
            return Err(format!("malformed SPIR-V instruction at word {i}"));
        }
        let a = &words[i + 1..i + count];
        match op {
            OP_NAME if a.len() >= 2 => {
                m.names.insert(a[0], string(&a[1..]));
            }
            OP_MEMBER_NAME if a.len() >= 3 => {
                m.member_names.insert((a[0], a[1]), string(&a[2..]));
            }
            OP_MEMBER_DECORATE if a.len() >= 4 && a[2] == DECORATION_OFFSET => {
                m.member_offsets.insert((a[0], a[1]), a[3]);
            }
            OP_DECORATE if a.len() >= 3 && a[1] == DECORATION_BINDING => {
                m.bindings.insert(a[0], a[2]);
            }
            OP_DECORATE if a.len() >= 3 && a[1] == DECORATION_DESCRIPTOR_SET => {
                m.sets.insert(a[0], a[2]);
            }
            OP_TYPE_POINTER if a.len() >= 3 => {
                m.pointers.insert(a[0], a[2]);
            }
            OP_VARIABLE if a.len() >= 3 => m.variables.push((a[1], a[0])),
            _ => {}
        }
        i += count;
    }
    Ok(m)
}

/// The members (name, byte offset) of the block type named `block`, in
/// member order; `None` when the module has no such block (unused blocks
/// are removed by the compiler).
pub fn block_members(spv: &[u8], block: &str) -> Result<Option<Vec<(String, u32)>>, String> {
    let m = parse(spv)?;
    let Some((&ty, _)) = m
        .names
        .iter()
        .find(|(id, n)| n.as_str() == block && m.member_offsets.keys().any(|(t, _)| t == *id))
    else {
        return Ok(None);
    };
    let mut members: Vec<(u32, String, u32)> = m
        .member_offsets
        .iter()
        .filter(|((t, _), _)| *t == ty)
        .map(|(&(_, k), &off)| {
            let name = m
                .member_names
                .get(&(ty, k))
                .cloned()
                .unwrap_or_else(|| format!("<member {k}>"));
            (k, name, off)
        })
        .collect();
    members.sort();
    Ok(Some(members.into_iter().map(|(_, n, o)| (n, o)).collect()))
}

/// Every resource with a binding: (name, set, binding), where the name is
/// the block's type name for buffers (`BrickPool`) and the variable's name
/// for images (`ray_start_image`); sorted by (set, binding).
pub fn bindings(spv: &[u8]) -> Result<Vec<(String, u32, u32)>, String> {
    let m = parse(spv)?;
    let mut out = Vec::new();
    for &(var, ptr) in &m.variables {
        let Some(&binding) = m.bindings.get(&var) else {
            continue;
        };
        let set = m.sets.get(&var).copied().unwrap_or(0);
        let pointee = m.pointers.get(&ptr).copied();
        let block_name = pointee
            .filter(|t| m.member_offsets.keys().any(|(ty, _)| ty == t))
            .and_then(|t| m.names.get(&t));
        let name = block_name
            .or_else(|| m.names.get(&var))
            .cloned()
            .unwrap_or_else(|| format!("<id {var}>"));
        out.push((name, set, binding));
    }
    out.sort_by_key(|(_, s, b)| (*s, *b));
    Ok(out)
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
