//! Mesh files: Wavefront OBJ (tobj), PLY, ASCII or binary (ply-rs-bw), and
//! glTF 2.0 (`.gltf` + buffers or `.glb`, the gltf crate: the default
//! scene's triangle primitives with their node transforms).
//! Polygons are fanned into triangles; faces with fewer than three
//! vertices, indices out of range, non-finite coordinates and empty meshes
//! are errors that name the file.

use super::Mesh;
use glam::DVec3;
use std::path::Path;

/// Loads an `.obj` or `.ply` file.
pub fn load_mesh(path: &Path) -> Result<Mesh, String> {
    let name = path.display().to_string();
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(|e| e.to_ascii_lowercase());
    if !path.exists() {
        return Err(format!("{name}: no such mesh file"));
    }
    // A FIFO would block, a device never ends.
    if !path.is_file() {
        return Err(format!("{name}: not a regular file"));
    }
    let mesh = match ext.as_deref() {
        Some("obj") => load_obj(path, &name)?,
        Some("ply") => load_ply(path, &name)?,
        Some("gltf" | "glb") => load_gltf(path, &name)?,
        _ => {
            return Err(format!(
                "{name}: unknown mesh format (expected .obj, .ply, .gltf or .glb)"
            ))
        }
    };
    mesh.validate()?;
    Ok(mesh)
}

/// Fans polygon `face` (vertex indices) into triangles.
fn fan(name: &str, face_no: usize, face: &[u32], out: &mut Vec<[u32; 3]>) -> Result<(), String> {
    if face.len() < 3 {
        return Err(format!(
            "{name}: face {face_no} has {} vertices; faces need at least 3 (points and lines are not surfaces)",
            face.len()
        ));
    }
    for k in 1..face.len() - 1 {
        out.push([face[0], face[k], face[k + 1]]);
    }
    Ok(())
}

fn load_obj(path: &Path, name: &str) -> Result<Mesh, String> {
    let text = std::fs::read(path).map_err(|e| format!("{name}: {e}"))?;
    // Faces with fewer than three vertices are an error here; tobj would
    // silently keep them as points or lines.
    for (ln, line) in text.split(|&b| b == b'\n').enumerate() {
        let line = String::from_utf8_lossy(line);
        let mut it = line.split_whitespace();
        match it.next() {
            Some("f") => {
                let n = it.count();
                if n < 3 {
                    return Err(format!(
                        "{name}: line {}: a face with {n} vertices; faces need at least 3",
                        ln + 1
                    ));
                }
            }
            Some("l") | Some("p") => {
                return Err(format!(
                    "{name}: line {}: points and lines are not surfaces (only faces are rendered)",
                    ln + 1
                ))
            }
            _ => {}
        }
    }
    let opts = tobj::LoadOptions {
        single_index: true,
        triangulate: false,
        ignore_points: false,
        ignore_lines: false,
    };
    let mut reader = std::io::BufReader::new(&text[..]);
    let (models, _) = tobj::load_obj_buf(&mut reader, &opts, |_| {
        // Materials come from the scene file, not from .mtl files.
        Ok(Default::default())
    })
    .map_err(|e| format!("{name}: OBJ: {e}"))?;
    let mut mesh = Mesh {
        name: name.to_string(),
        ..Default::default()
    };
    let mut normals: Vec<DVec3> = Vec::new();
    let mut all_normals = true;
    let mut face_no = 0;
    for m in &models {
        let m = &m.mesh;
        let base = mesh.positions.len() as u32;
        let np = m.positions.len() / 3;
        for k in 0..np {
            mesh.positions.push(DVec3::new(
                m.positions[3 * k] as f64,
                m.positions[3 * k + 1] as f64,
                m.positions[3 * k + 2] as f64,
            ));
        }
        if m.normals.len() == m.positions.len() && !m.normals.is_empty() {
            for k in 0..np {
                normals.push(DVec3::new(
                    m.normals[3 * k] as f64,
                    m.normals[3 * k + 1] as f64,
                    m.normals[3 * k + 2] as f64,
                ));
            }
        } else {
            all_normals = false;
        }
        let arities: Vec<u32> = if m.face_arities.is_empty() {
            vec![3; m.indices.len() / 3]
        } else {
            m.face_arities.clone()
        };
        let mut at = 0usize;
        for a in arities {
            face_no += 1;
            let a = a as usize;
            if at + a > m.indices.len() {
                return Err(format!("{name}: face {face_no} is truncated"));
            }
            let face: Vec<u32> = m.indices[at..at + a].iter().map(|&i| i + base).collect();
            fan(name, face_no, &face, &mut mesh.triangles)?;
            at += a;
        }
    }
    if all_normals && !normals.is_empty() && normals.len() == mesh.positions.len() {
        mesh.normals = Some(normals);
    }
    Ok(mesh)
}

/// Element counts in a PLY header, checked against the file's size before
/// the parser allocates for them: every element occupies at least one byte
/// (fuzzing found `element vertex 8155555555` with no properties making the
/// parser push 8e9 empty records).
fn check_ply_header(path: &Path, name: &str) -> Result<(), String> {
    use std::io::{BufRead, Read};
    let f = std::fs::File::open(path).map_err(|e| format!("{name}: {e}"))?;
    let len = f.metadata().map_err(|e| format!("{name}: {e}"))?.len();
    let mut r = std::io::BufReader::new(f.take(64 << 10));
    let mut line = Vec::new();
    loop {
        line.clear();
        if r.read_until(b'\n', &mut line)
            .map_err(|e| format!("{name}: {e}"))?
            == 0
        {
            return Err(format!(
                "{name}: PLY header without end_header in its first 64 KiB"
            ));
        }
        let text = String::from_utf8_lossy(&line);
        let mut it = text.split_whitespace();
        match it.next() {
            Some("end_header") => return Ok(()),
            Some("element") => {
                let count = it
                    .nth(1)
                    .and_then(|c| c.parse::<u64>().ok())
                    .ok_or_else(|| {
                        format!(
                            "{name}: PLY '{}': expected 'element NAME COUNT'",
                            text.trim()
                        )
                    })?;
                if count > len {
                    return Err(format!(
                        "{name}: PLY '{}' declares more elements than the file has bytes ({len})",
                        text.trim()
                    ));
                }
            }
            _ => {}
        }
    }
}

fn load_ply(path: &Path, name: &str) -> Result<Mesh, String> {
    check_ply_header(path, name)?;
    use ply_rs_bw::parser::Parser;
    use ply_rs_bw::ply::{DefaultElement, Property};
    let f = std::fs::File::open(path).map_err(|e| format!("{name}: {e}"))?;
    let mut r = std::io::BufReader::new(f);
    let p = Parser::<DefaultElement>::new();
    let ply = p
        .read_ply(&mut r)
        .map_err(|e| format!("{name}: PLY: {e} (truncated or malformed?)"))?;
    for (el, decl) in &ply.header.elements {
        let got = ply.payload.get(el).map(|v| v.len()).unwrap_or(0);
        if got != decl.count {
            return Err(format!(
                "{name}: PLY element '{el}': header declares {} but the file holds {got} (truncated?)",
                decl.count
            ));
        }
    }
    let scalar = |p: &Property| -> Option<f64> {
        Some(match *p {
            Property::Char(v) => v as f64,
            Property::UChar(v) => v as f64,
            Property::Short(v) => v as f64,
            Property::UShort(v) => v as f64,
            Property::Int(v) => v as f64,
            Property::UInt(v) => v as f64,
            Property::Float(v) => v as f64,
            Property::Double(v) => v,
            _ => return None,
        })
    };
    let list = |p: &Property| -> Option<Vec<i64>> {
        Some(match p {
            Property::ListChar(v) => v.iter().map(|&x| x as i64).collect(),
            Property::ListUChar(v) => v.iter().map(|&x| x as i64).collect(),
            Property::ListShort(v) => v.iter().map(|&x| x as i64).collect(),
            Property::ListUShort(v) => v.iter().map(|&x| x as i64).collect(),
            Property::ListInt(v) => v.iter().map(|&x| x as i64).collect(),
            Property::ListUInt(v) => v.iter().map(|&x| x as i64).collect(),
            _ => return None,
        })
    };
    let verts = ply
        .payload
        .get("vertex")
        .ok_or_else(|| format!("{name}: PLY has no 'vertex' element"))?;
    let mut mesh = Mesh {
        name: name.to_string(),
        ..Default::default()
    };
    let has_normals = verts
        .first()
        .map(|v| v.contains_key("nx") && v.contains_key("ny") && v.contains_key("nz"))
        .unwrap_or(false);
    let mut normals = Vec::new();
    for (i, v) in verts.iter().enumerate() {
        let get = |k: &str| -> Result<f64, String> {
            v.get(k)
                .and_then(scalar)
                .ok_or_else(|| format!("{name}: PLY vertex {} has no scalar property '{k}'", i + 1))
        };
        mesh.positions
            .push(DVec3::new(get("x")?, get("y")?, get("z")?));
        if has_normals {
            normals.push(DVec3::new(get("nx")?, get("ny")?, get("nz")?));
        }
    }
    if has_normals {
        mesh.normals = Some(normals);
    }
    let faces = ply.payload.get("face").ok_or_else(|| {
        format!("{name}: PLY has no 'face' element (point clouds are not surfaces)")
    })?;
    for (k, f) in faces.iter().enumerate() {
        let idx = f
            .get("vertex_indices")
            .or_else(|| f.get("vertex_index"))
            .and_then(list)
            .ok_or_else(|| format!("{name}: PLY face {} has no 'vertex_indices' list", k + 1))?;
        let mut face = Vec::with_capacity(idx.len());
        for i in idx {
            if i < 0 || i >= mesh.positions.len() as i64 {
                return Err(format!(
                    "{name}: PLY face {} refers to vertex {i} of {}",
                    k + 1,
                    mesh.positions.len()
                ));
            }
            face.push(i as u32);
        }
        fan(name, k + 1, &face, &mut mesh.triangles)?;
    }
    Ok(mesh)
}

/// Checks every index a glTF's JSON makes into its arrays before the gltf
/// crate sees it: its validation indexes accessors unchecked (found by
/// fuzzing: a POSITION attribute naming a missing accessor panicked).
fn check_gltf_indices(name: &str, bytes: &[u8], base: &Path) -> Result<(), String> {
    // The JSON chunk of a .glb, or the whole file.
    let json: &[u8] = if bytes.starts_with(b"glTF") {
        let len = bytes
            .get(12..16)
            .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize)
            .ok_or_else(|| format!("{name}: truncated glb header"))?;
        bytes
            .get(20..20usize.saturating_add(len))
            .ok_or_else(|| format!("{name}: truncated glb JSON chunk"))?
    } else {
        bytes
    };
    let v: serde_json::Value =
        serde_json::from_slice(json).map_err(|e| format!("{name}: glTF: not valid JSON: {e}"))?;
    let count = |k: &str| {
        v.get(k)
            .and_then(|a| a.as_array())
            .map(|a| a.len())
            .unwrap_or(0)
    };
    let check = |what: &str, idx: &serde_json::Value, array: &str| -> Result<(), String> {
        match idx.as_u64() {
            Some(i) if (i as usize) < count(array) => Ok(()),
            _ => Err(format!(
                "{name}: glTF {what} refers to {array}[{idx}], which does not exist ({} {array})",
                count(array)
            )),
        }
    };
    let items = |k: &str| -> Vec<&serde_json::Value> {
        v.get(k)
            .and_then(|a| a.as_array())
            .map(|a| a.iter().collect())
            .unwrap_or_default()
    };
    for m in items("meshes") {
        for p in m
            .get("primitives")
            .and_then(|p| p.as_array())
            .into_iter()
            .flatten()
        {
            if let Some(attrs) = p.get("attributes").and_then(|a| a.as_object()) {
                for a in attrs.values() {
                    check("primitive attribute", a, "accessors")?;
                }
            }
            if let Some(i) = p.get("indices") {
                check("primitive indices", i, "accessors")?;
                // The readers assume integer scalars (a float index
                // accessor hit an unreachable!() in the gltf crate).
                let acc = &v["accessors"][i.as_u64().unwrap_or(0) as usize];
                let ct = acc.get("componentType").and_then(|c| c.as_u64());
                let ty = acc.get("type").and_then(|t| t.as_str());
                if !matches!(ct, Some(5121 | 5123 | 5125)) || ty != Some("SCALAR") {
                    return Err(format!(
                        "{name}: glTF primitive indices must be an unsigned-integer SCALAR accessor (componentType {ct:?}, type {ty:?})"
                    ));
                }
            }
            for (sem, want) in [("POSITION", "VEC3"), ("NORMAL", "VEC3")] {
                if let Some(a) = p.get("attributes").and_then(|a| a.get(sem)) {
                    let acc = &v["accessors"][a.as_u64().unwrap_or(0) as usize];
                    let ct = acc.get("componentType").and_then(|c| c.as_u64());
                    let ty = acc.get("type").and_then(|t| t.as_str());
                    if ct != Some(5126) || ty != Some(want) {
                        return Err(format!(
                            "{name}: glTF {sem} must be a float {want} accessor (componentType {ct:?}, type {ty:?})"
                        ));
                    }
                }
            }
            for t in p
                .get("targets")
                .and_then(|t| t.as_array())
                .into_iter()
                .flatten()
            {
                for a in t.as_object().into_iter().flat_map(|o| o.values()) {
                    check("morph target", a, "accessors")?;
                }
            }
        }
    }
    for a in items("accessors") {
        if let Some(b) = a.get("bufferView") {
            check("accessor", b, "bufferViews")?;
        }
    }
    for b in items("bufferViews") {
        if let Some(i) = b.get("buffer") {
            check("bufferView", i, "buffers")?;
        }
    }
    for n in items("nodes") {
        if let Some(m) = n.get("mesh") {
            check("node", m, "meshes")?;
        }
        for c in n
            .get("children")
            .and_then(|c| c.as_array())
            .into_iter()
            .flatten()
        {
            check("node child", c, "nodes")?;
        }
    }
    for s in items("scenes") {
        for n in s
            .get("nodes")
            .and_then(|c| c.as_array())
            .into_iter()
            .flatten()
        {
            check("scene", n, "nodes")?;
        }
    }
    if let Some(s) = v.get("scene") {
        check("default scene", s, "scenes")?;
    }
    // Buffer URIs: data URIs, or files beside the glTF that are regular
    // and of a bounded size. The crate unwraps its percent-decoding (a
    // '%ca' panicked) and reads a file to its end (/dev/zero never ends).
    for b in items("buffers") {
        let Some(uri) = b.get("uri").and_then(|u| u.as_str()) else {
            continue;
        };
        if uri.starts_with("data:") {
            continue;
        }
        let decoded = percent_decode(uri).ok_or_else(|| {
            format!("{name}: glTF buffer uri '{uri}' is not valid percent-encoded UTF-8")
        })?;
        let rel = decoded
            .strip_prefix("file://")
            .or_else(|| decoded.strip_prefix("file:"))
            .unwrap_or(&decoded);
        if decoded.contains("://") && !decoded.starts_with("file:") {
            return Err(format!(
                "{name}: glTF buffer uri '{uri}': only data URIs and files are read"
            ));
        }
        let p = base.join(rel);
        let meta = std::fs::metadata(&p)
            .map_err(|e| format!("{name}: glTF buffer '{}': {e}", p.display()))?;
        if !meta.is_file() || meta.len() > 1 << 30 {
            return Err(format!(
                "{name}: glTF buffer '{}' is not a regular file of at most 1 GiB",
                p.display()
            ));
        }
    }
    Ok(())
}

/// Decodes %XX escapes; `None` for a malformed escape or non-UTF-8 result.
fn percent_decode(s: &str) -> Option<String> {
    let b = s.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        if b[i] == b'%' {
            let hex = std::str::from_utf8(b.get(i + 1..i + 3)?).ok()?;
            out.push(u8::from_str_radix(hex, 16).ok()?);
            i += 3;
        } else {
            out.push(b[i]);
            i += 1;
        }
    }
    String::from_utf8(out).ok()
}

fn load_gltf(path: &Path, name: &str) -> Result<Mesh, String> {
    let bytes = std::fs::read(path).map_err(|e| format!("{name}: {e}"))?;
    check_gltf_indices(name, &bytes, path.parent().unwrap_or(Path::new(".")))?;
    // The parser is a dependency: any panic left in it becomes an error.
    let gltf::Gltf { document, blob } = std::panic::catch_unwind(|| gltf::Gltf::from_slice(&bytes))
        .map_err(|_| format!("{name}: malformed glTF (the glTF parser failed)"))?
        .map_err(|e| format!("{name}: glTF: {e}"))?;
    // Buffers only: materials and textures come from the scene file.
    let buffers = gltf::import_buffers(&document, path.parent(), blob)
        .map_err(|e| format!("{name}: glTF buffers: {e} (missing or truncated .bin?)"))?;
    let scene = document
        .default_scene()
        .or_else(|| document.scenes().next())
        .ok_or_else(|| format!("{name}: glTF has no scene"))?;
    let mut mesh = Mesh {
        name: name.to_string(),
        ..Default::default()
    };
    let mut normals: Vec<glam::DVec3> = Vec::new();
    let mut all_normals = true;
    // The accessor readers index the buffers; a malformed file must not
    // take the process down, so any panic inside becomes an error.
    let read = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| -> Result<(), String> {
        // The node graph is walked with its depth: a node that is its own
        // ancestor (a cycle) would otherwise be walked forever.
        const MAX_DEPTH: usize = 256;
        let mut stack: Vec<(gltf::Node, glam::DMat4, usize)> = scene
            .nodes()
            .map(|n| (n, glam::DMat4::IDENTITY, 0))
            .collect();
        let mut visited = 0usize;
        while let Some((node, parent, depth)) = stack.pop() {
            visited += 1;
            if depth > MAX_DEPTH || visited > 1_000_000 {
                return Err(format!(
                    "{name}: glTF node hierarchy deeper than {MAX_DEPTH} or over a million node instances (a cycle?)"
                ));
            }
            let m = node.transform().matrix();
            let local = glam::DMat4::from_cols_array_2d(&m.map(|c| c.map(|x| x as f64)));
            let world = parent * local;
            for child in node.children() {
                stack.push((child, world, depth + 1));
            }
            let Some(gm) = node.mesh() else { continue };
            let nmat = glam::DMat3::from_mat4(world).inverse().transpose();
            for prim in gm.primitives() {
                if prim.mode() != gltf::mesh::Mode::Triangles {
                    return Err(format!(
                        "{name}: glTF mesh {} has a {:?} primitive; only triangle lists are surfaces",
                        gm.index(),
                        prim.mode()
                    ));
                }
                // Every accessor the primitive uses lies inside its view and
                // buffer: one that does not is named as such (the reader
                // would only say it found nothing).
                let Some(position) = prim.get(&gltf::Semantic::Positions) else {
                    return Err(format!("{name}: glTF primitive without POSITION"));
                };
                let used = std::iter::once(("POSITION", Some(position)))
                    .chain(std::iter::once((
                        "NORMAL",
                        prim.get(&gltf::Semantic::Normals),
                    )))
                    .chain(std::iter::once(("indices", prim.indices())));
                for (what, a) in used {
                    if let Some(a) = a {
                        accessor_in_bounds(&a, &buffers).map_err(|e| {
                            format!("{name}: glTF {what} accessor {}: {e}", a.index())
                        })?;
                    }
                }
                let reader = prim.reader(|b| buffers.get(b.index()).map(|d| &d.0[..]));
                let pos: Vec<[f32; 3]> = reader
                    .read_positions()
                    .ok_or_else(|| format!("{name}: glTF primitive without POSITION"))?
                    .collect();
                let base = mesh.positions.len() as u32;
                for p in &pos {
                    let v = glam::DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64);
                    mesh.positions.push(world.transform_point3(v));
                }
                match reader.read_normals() {
                    Some(ns) => {
                        for n in ns {
                            let v = glam::DVec3::new(n[0] as f64, n[1] as f64, n[2] as f64);
                            normals.push(nmat * v);
                        }
                    }
                    None => all_normals = false,
                }
                let idx: Vec<u32> = match reader.read_indices() {
                    Some(i) => i.into_u32().collect(),
                    None => (0..pos.len() as u32).collect(),
                };
                if let Some(&i) = idx.iter().find(|&&i| i as usize >= pos.len()) {
                    return Err(format!(
                        "{name}: glTF primitive refers to vertex {i} of {}",
                        pos.len()
                    ));
                }
                if idx.len() % 3 != 0 {
                    return Err(format!(
                        "{name}: glTF triangle list with {} indices (not a multiple of 3)",
                        idx.len()
                    ));
                }
                for t in idx.chunks_exact(3) {
                    mesh.triangles.push([t[0] + base, t[1] + base, t[2] + base]);
                }
            }
        }
        Ok(())
    }));
    match read {
        Ok(r) => r?,
        Err(_) => {
            return Err(format!(
                "{name}: glTF accessors point outside their buffers"
            ))
        }
    }
    if all_normals && normals.len() == mesh.positions.len() && !normals.is_empty() {
        mesh.normals = Some(normals);
    }
    Ok(mesh)
}

/// Whether an accessor's elements lie inside its buffer view and the view
/// inside its buffer (glTF: offset + stride * (count - 1) + element size
/// <= view length; view offset + length <= buffer length).
fn accessor_in_bounds(a: &gltf::Accessor, buffers: &[gltf::buffer::Data]) -> Result<(), String> {
    let Some(view) = a.view() else {
        return Ok(()); // sparse only: the reader checks its own
    };
    let blen = buffers
        .get(view.buffer().index())
        .map(|d| d.0.len())
        .ok_or_else(|| format!("its buffer {} is missing", view.buffer().index()))?;
    let (voff, vlen) = (view.offset(), view.length());
    if voff.checked_add(vlen).is_none_or(|end| end > blen) {
        return Err(format!(
            "its buffer view {} ({vlen} bytes at {voff}) runs past the end of buffer {} ({blen} bytes)",
            view.index(),
            view.buffer().index()
        ));
    }
    let size = a.size();
    let stride = view.stride().unwrap_or(size);
    let count = a.count();
    if count == 0 {
        return Ok(());
    }
    let need = (count - 1)
        .checked_mul(stride)
        .and_then(|x| x.checked_add(size))
        .and_then(|x| x.checked_add(a.offset()));
    if need.is_none_or(|n| n > vlen) {
        return Err(format!(
            "{count} elements of {size} bytes (stride {stride}) at offset {} run past its buffer view {} ({vlen} bytes)",
            a.offset(),
            view.index()
        ));
    }
    Ok(())
}
