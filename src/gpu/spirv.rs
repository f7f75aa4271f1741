//! A SPIR-V module's interface, read from its words: the (set, binding) of
//! every resource and the members (name, byte offset) of every block.
//! Plain std, no crate: build.rs includes this file (`#[path]`) to reflect
//! each module once at build time, then strips the names (`OpName`,
//! `OpMemberName`) from what the binary embeds (`strip_names`); the library
//! reads the table build.rs wrote (`reflect`), and this parser serves
//! modules that still carry their names (tests, `RTVG_SHADER_DEBUG=1`).

use std::collections::HashMap;

const OP_NAME: u32 = 5;
const OP_MEMBER_NAME: u32 = 6;
const OP_VARIABLE: u32 = 59;
const OP_DECORATE: u32 = 71;
const OP_MEMBER_DECORATE: u32 = 72;
const OP_TYPE_POINTER: u32 = 32;
const DECORATION_SPEC_ID: u32 = 1;
const DECORATION_BINDING: u32 = 33;
const DECORATION_DESCRIPTOR_SET: u32 = 34;
const DECORATION_OFFSET: u32 = 35;
const MAGIC: u32 = 0x0723_0203;

/// A block's members: (name, byte offset), in member order.
pub type Members = Vec<(String, u32)>;

/// What a module declares.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Interface {
    /// (name, set, binding), sorted by (set, binding): the block's type
    /// name for buffers (`BrickPool`), the variable's name for images
    /// (`ray_start_image`).
    pub bindings: Vec<(String, u32, u32)>,
    /// Every block type with explicit offsets (uniform, storage and push
    /// constant blocks), by name, sorted by name.
    pub blocks: Vec<(String, Members)>,
    /// Specialization constants: (name, SpecId), sorted by id.
    pub spec: Vec<(String, u32)>,
}

fn words(spv: &[u8]) -> Result<Vec<u32>, String> {
    if spv.len() % 4 != 0 || spv.len() < 20 {
        return Err(format!("not SPIR-V: {} bytes", spv.len()));
    }
    let w: Vec<u32> = spv
        .chunks_exact(4)
        .map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect();
    if w[0] != MAGIC {
        return Err(format!("not SPIR-V: magic {:#x}", w[0]));
    }
    Ok(w)
}

/// Each instruction after the header: (opcode, operands, word range).
fn instructions(
    w: &[u32],
) -> impl Iterator<Item = Result<(u32, &[u32], std::ops::Range<usize>), String>> {
    let mut i = 5;
    std::iter::from_fn(move || {
        if i >= w.len() {
            return None;
        }
        let count = (w[i] >> 16) as usize;
        let op = w[i] & 0xffff;
        if count == 0 || i + count > w.len() {
            let at = i;
            i = w.len();
            return Some(Err(format!("malformed SPIR-V instruction at word {at}")));
        }
        let r = i..i + count;
        let item = (op, &w[i + 1..i + count], r);
        i += count;
        Some(Ok(item))
    })
}

fn string(words: &[u32]) -> String {
    let bytes: Vec<u8> = words.iter().flat_map(|w| w.to_le_bytes()).collect();
    let end = bytes.iter().position(|&b| b == 0).unwrap_or(bytes.len());
    String::from_utf8_lossy(&bytes[..end]).into_owned()
}

/// The module's interface. `Err` for bytes that are not SPIR-V, or for a
/// module whose resources have no names (they were stripped).
pub fn interface(spv: &[u8]) -> Result<Interface, String> {
    let w = words(spv)?;
    let mut names: HashMap<u32, String> = HashMap::new();
    let mut member_names: HashMap<(u32, u32), String> = HashMap::new();
    let mut member_offsets: HashMap<(u32, u32), u32> = HashMap::new();
    let mut bindings: HashMap<u32, u32> = HashMap::new();
    let mut sets: HashMap<u32, u32> = HashMap::new();
    let mut spec_ids: Vec<(u32, u32)> = Vec::new();
    // Variable id -> pointer type id; pointer type id -> pointee type id.
    let mut variables: Vec<(u32, u32)> = Vec::new();
    let mut pointers: HashMap<u32, u32> = HashMap::new();
    for ins in instructions(&w) {
        let (op, a, _) = ins?;
        match op {
            OP_NAME if a.len() >= 2 => {
                names.insert(a[0], string(&a[1..]));
            }
            OP_MEMBER_NAME if a.len() >= 3 => {
                member_names.insert((a[0], a[1]), string(&a[2..]));
            }
            OP_MEMBER_DECORATE if a.len() >= 4 && a[2] == DECORATION_OFFSET => {
                member_offsets.insert((a[0], a[1]), a[3]);
            }
            OP_DECORATE if a.len() >= 3 && a[1] == DECORATION_BINDING => {
                bindings.insert(a[0], a[2]);
            }
            OP_DECORATE if a.len() >= 3 && a[1] == DECORATION_SPEC_ID => {
                spec_ids.push((a[0], a[2]));
            }
            OP_DECORATE if a.len() >= 3 && a[1] == DECORATION_DESCRIPTOR_SET => {
                sets.insert(a[0], a[2]);
            }
            OP_TYPE_POINTER if a.len() >= 3 => {
                pointers.insert(a[0], a[2]);
            }
            OP_VARIABLE if a.len() >= 3 => variables.push((a[1], a[0])),
            _ => {}
        }
    }
    let is_block = |t: &u32| member_offsets.keys().any(|(ty, _)| ty == t);
    let mut out = Interface::default();
    for &(var, ptr) in &variables {
        let Some(&binding) = bindings.get(&var) else {
            continue;
        };
        let set = sets.get(&var).copied().unwrap_or(0);
        let block_name = pointers
            .get(&ptr)
            .filter(|t| is_block(t))
            .and_then(|t| names.get(t));
        let Some(name) = block_name.or_else(|| names.get(&var)) else {
            return Err(format!(
                "the resource at set {set} binding {binding} has no name (OpName stripped)"
            ));
        };
        out.bindings.push((name.clone(), set, binding));
    }
    out.bindings.sort_by_key(|(_, s, b)| (*s, *b));
    let mut types: Vec<u32> = member_offsets.keys().map(|(t, _)| *t).collect();
    types.sort();
    types.dedup();
    for ty in types {
        let Some(name) = names.get(&ty) else {
            continue;
        };
        let mut members: Vec<(u32, String, u32)> = member_offsets
            .iter()
            .filter(|((t, _), _)| *t == ty)
            .map(|(&(_, k), &off)| {
                let n = member_names
                    .get(&(ty, k))
                    .cloned()
                    .unwrap_or_else(|| format!("<member {k}>"));
                (k, n, off)
            })
            .collect();
        members.sort();
        out.blocks.push((
            name.clone(),
            members.into_iter().map(|(_, n, o)| (n, o)).collect(),
        ));
    }
    out.blocks.sort();
    for (c, id) in spec_ids {
        let Some(name) = names.get(&c) else {
            return Err(format!(
                "the specialization constant {id} has no name (OpName stripped)"
            ));
        };
        out.spec.push((name.clone(), id));
    }
    out.spec.sort_by_key(|(n, id)| (*id, n.clone()));
    Ok(out)
}

/// The module without its `OpName` and `OpMemberName` instructions (the
/// ids stay; nothing else refers to a name, so the module means the same).
pub fn strip_names(spv: &[u8]) -> Result<Vec<u8>, String> {
    let w = words(spv)?;
    let mut out: Vec<u32> = w[..5].to_vec();
    for ins in instructions(&w) {
        let (op, _, r) = ins?;
        if op != OP_NAME && op != OP_MEMBER_NAME {
            out.extend_from_slice(&w[r]);
        }
    }
    Ok(out.iter().flat_map(|x| x.to_le_bytes()).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One instruction: the word count and opcode, then the operands.
    fn ins(op: u32, operands: &[u32]) -> Vec<u32> {
        let mut v = vec![((operands.len() as u32 + 1) << 16) | op];
        v.extend_from_slice(operands);
        v
    }

    /// A literal string's words (NUL-terminated, padded to 4 bytes).
    fn lit(s: &str) -> Vec<u32> {
        let mut b = s.as_bytes().to_vec();
        b.push(0);
        while b.len() % 4 != 0 {
            b.push(0);
        }
        b.chunks(4)
            .map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect()
    }

    /// A module with a uniform block `Frame { a at 0, b at 16 }` at set 0
    /// binding 3 (type %2, pointer %3, variable %4) and an image variable
    /// `img` (%6) at set 2 binding 1; ids are what matter here, not types.
    fn module() -> Vec<u8> {
        let mut w = vec![MAGIC, 0x0001_0600, 0, 10, 0];
        w.extend(ins(OP_NAME, &[&[2u32][..], &lit("Frame")].concat()));
        w.extend(ins(OP_MEMBER_NAME, &[&[2u32, 0][..], &lit("a")].concat()));
        w.extend(ins(OP_MEMBER_NAME, &[&[2u32, 1][..], &lit("b")].concat()));
        w.extend(ins(OP_NAME, &[&[6u32][..], &lit("img")].concat()));
        w.extend(ins(OP_DECORATE, &[4, DECORATION_DESCRIPTOR_SET, 0]));
        w.extend(ins(OP_DECORATE, &[4, DECORATION_BINDING, 3]));
        w.extend(ins(OP_DECORATE, &[6, DECORATION_DESCRIPTOR_SET, 2]));
        w.extend(ins(OP_DECORATE, &[6, DECORATION_BINDING, 1]));
        w.extend(ins(OP_MEMBER_DECORATE, &[2, 0, DECORATION_OFFSET, 0]));
        w.extend(ins(OP_MEMBER_DECORATE, &[2, 1, DECORATION_OFFSET, 16]));
        w.extend(ins(OP_TYPE_POINTER, &[3, 2, 2]));
        w.extend(ins(OP_TYPE_POINTER, &[5, 0, 7]));
        w.extend(ins(OP_VARIABLE, &[3, 4, 2]));
        w.extend(ins(OP_VARIABLE, &[5, 6, 0]));
        w.iter().flat_map(|x| x.to_le_bytes()).collect()
    }

    #[test]
    fn reads_bindings_and_blocks() {
        let i = interface(&module()).unwrap();
        assert_eq!(
            i.bindings,
            vec![("Frame".to_string(), 0, 3), ("img".to_string(), 2, 1)]
        );
        assert_eq!(
            i.blocks,
            vec![(
                "Frame".to_string(),
                vec![("a".to_string(), 0), ("b".to_string(), 16)]
            )]
        );
    }

    #[test]
    fn stripping_removes_the_names_and_nothing_else() {
        let m = module();
        let s = strip_names(&m).unwrap();
        // Four name instructions, in words: Frame (1 + 1 + 2), a and b
        // (1 + 2 + 1 each), img (1 + 1 + 1).
        assert_eq!(m.len() - s.len(), 4 * (4 + 4 + 4 + 3));
        let e = interface(&s).unwrap_err();
        assert!(e.contains("no name"), "{e}");
        // Every other instruction is kept, in order.
        let kept: Vec<u32> = words(&s).unwrap();
        let all: Vec<u32> = words(&m).unwrap();
        let mut it = all.iter();
        assert!(kept.iter().all(|k| it.any(|a| a == k)));
    }

    #[test]
    fn malformed_modules_are_errors() {
        assert!(interface(&[0u8; 7]).is_err());
        assert!(interface(&[0u8; 20]).unwrap_err().contains("magic"));
        let mut m = module();
        // The last instruction (OpVariable, 4 words) claiming 255.
        let n = m.len();
        m[n - 16 + 2] = 0xff;
        assert!(interface(&m).unwrap_err().contains("malformed"));
        assert!(strip_names(&m).is_err());
    }
}
