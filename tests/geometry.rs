//! Opaque meshes, clipping and the full ray-setup pipeline against the CPU
//! reference extended with the same meshes and clip state (lavapipe or
//! RTVG_DEVICE, validation on), and mesh-file errors.

use crate::common;

use common::*;
use glam::{DMat4, DVec3};
use rtvg::geometry::{load_mesh, transform, Geometry, Material, Mesh, MeshInstance};
use rtvg::model::{BlendMode, Camera, ClipPlane, ClipState};
use rtvg::render::{FrameOutput, Renderer, RendererOptions, NO_GEOMETRY_T};
use rtvg::volume::{Generated, GeneratedKind, Volume};
use std::path::PathBuf;

// Parity bounds, as derived in tests/gpu.rs (GPU vs the reference sampling
// the same positions): f32 compositing ~1e-4, the 4096-entry TF table ~1e-3
// per ray at worst; geometry adds the mesh colour, computed in f32 from the
// same f32 vertices with the same formula (relative error ~1e-6). Pixels
// whose centre lies within the rasterizer's sub-pixel precision (1/256 px
// here) of a mesh silhouette may be covered by one and not the other; there
// are about (silhouette length in px) / 128 of them, far below 1% of the
// pixels, so they move the max, not the p99.
const PARITY_RMSE: f64 = 2e-3;
const PARITY_P99: f64 = 5e-3;
/// Coverage mismatches allowed per image: ~(silhouette px) / 128 expected,
/// silhouettes here are < 400 px long: 3; allowed 8.
const MAX_SILHOUETTE_MISMATCH: usize = 8;

fn ml(n: usize) -> Volume {
    Generated {
        kind: GeneratedKind::MarschnerLobb,
        dims: [n; 3],
        spacing: [1.0; 3],
    }
    .build()
    .unwrap()
}

fn placed(mesh: Mesh, t: DMat4, color: [f64; 3]) -> MeshInstance {
    MeshInstance {
        mesh,
        transform: t,
        material: Material {
            color,
            ..Default::default()
        },
    }
}

/// An axis-aligned cube mesh with centre c and edge e.
fn cube(c: DVec3, e: f64) -> MeshInstance {
    placed(
        Mesh::cube(),
        transform(c, DVec3::ZERO, DVec3::splat(e)),
        [0.9, 0.3, 0.2],
    )
}

/// A square quad centred at c spanning u and v (half-extents).
fn quad(c: DVec3, u: DVec3, v: DVec3) -> MeshInstance {
    let mesh = Mesh {
        name: "quad".into(),
        positions: vec![c - u - v, c + u - v, c + u + v, c - u + v],
        normals: None,
        triangles: vec![[0, 1, 2], [0, 2, 3]],
    };
    placed(mesh, DMat4::IDENTITY, [0.2, 0.5, 0.9])
}

fn check(name: &str, case: &Case, out: &FrameOutput, step: f64) -> Stats {
    let r = case.reference(&discrete(step));
    // Pixels where the rasterizer and the exact intersection disagree about
    // mesh coverage (centres within sub-pixel precision of a silhouette)
    // are compared by count, everything else by the parity bounds.
    let (w, cam) = (case.settings.width, &case.camera);
    let fwd = cam.basis().2;
    let mut d = Vec::new();
    let mut mismatch = 0;
    for row in 0..r.rows() {
        for col in 0..r.cols() {
            let (x, y) = (col * r.stride, row * r.stride);
            if let (Some(g), Some(gt)) = (case.geometry, out.geometry_t.as_ref()) {
                let dir = cam.ray_dir(x as f64, y as f64, w, case.settings.height);
                let (tn, tf) = (cam.near / dir.dot(fwd), cam.far / dir.dot(fwd));
                let exact = g.intersect(cam.eye, dir, tn, tf).is_some();
                if exact != (gt[(y * w + x) as usize] < NO_GEOMETRY_T) {
                    mismatch += 1;
                    continue;
                }
            }
            let gp = out.hdr[(y * w + x) as usize];
            let rf = r.pixels[(row * r.cols() + col) as usize];
            for c in 0..4 {
                d.push((gp[c] as f64 - rf[c]).abs());
            }
        }
    }
    let st = stats(d);
    eprintln!(
        "{name}: rmse {:.2e} p99 {:.2e} max {:.2e}, {mismatch} silhouette pixels",
        st.rmse, st.p99, st.max
    );
    assert!(
        st.rmse < PARITY_RMSE && st.p99 < PARITY_P99,
        "{name}: rmse {} p99 {}",
        st.rmse,
        st.p99
    );
    assert!(
        mismatch <= MAX_SILHOUETTE_MISMATCH,
        "{name}: {mismatch} pixels differ in mesh coverage"
    );
    st
}

/// Pixels where the GPU's geometry image shows a surface.
fn covered(out: &FrameOutput) -> usize {
    out.geometry_t
        .as_ref()
        .expect("geometry image")
        .iter()
        .filter(|&&t| t < NO_GEOMETRY_T)
        .count()
}

/// Largest |t_gpu - t_exact| over pixels where both see the mesh, and the
/// number of pixels where only one does.
fn depth_error(case: &Case, g: &Geometry, out: &FrameOutput) -> (f64, usize) {
    let s = &case.settings;
    let cam = &case.camera;
    let fwd = cam.basis().2;
    let gt = out.geometry_t.as_ref().unwrap();
    let (mut worst, mut mismatch) = (0.0f64, 0);
    for y in 0..s.height {
        for x in 0..s.width {
            let d = cam.ray_dir(x as f64, y as f64, s.width, s.height);
            let (tn, tf) = (cam.near / d.dot(fwd), cam.far / d.dot(fwd));
            let exact = g.intersect(cam.eye, d, tn, tf).map(|h| h.t);
            let gpu = gt[(y * s.width + x) as usize];
            match (exact, gpu < NO_GEOMETRY_T) {
                (Some(t), true) => worst = worst.max((gpu as f64 - t).abs()),
                (None, false) => {}
                _ => mismatch += 1,
            }
        }
    }
    (worst, mismatch)
}

#[test]
fn cube_half_inside_the_volume_camera_outside_and_inside() {
    let gpu = gpu();
    let v = ml(40);
    let tf = smooth_tf(0.0, 1.0, 0.3);
    // Box [-20, 20]^3; the cube spans x in [12, 28]: half inside.
    let g = Geometry::new(&[cube(DVec3::new(20.0, 0.0, 0.0), 16.0)]).unwrap();
    let mut r = Renderer::new(&gpu, &v).unwrap();
    let inside = Camera {
        eye: DVec3::new(-12.0, -6.0, 3.0),
        target: DVec3::new(20.0, 0.0, 0.0),
        up: DVec3::Z,
        fov_y: 60.0,
        near: 0.05,
        far: 500.0,
    };
    for (label, cam) in [("outside", orbit(&v, 20.0, 15.0)), ("inside", inside)] {
        for shading in [false, true] {
            let mut s = settings(64, 64, 0.5);
            s.shading = shading;
            let mut case = Case::new(&v, &tf, cam, s);
            case.geometry = Some(&g);
            let out = case.render(&mut r);
            let n = covered(&out);
            assert!(n > 200, "{label}: the cube covers only {n} pixels");
            check(&format!("cube {label} shading={shading}"), &case, &out, 0.5);
            // Depth conversion: the GPU's ray parameter is the exact ray-plane
            // distance in f32 from the same f32 vertices: |t| <= ~150 world
            // units, a dozen roundings of ulp(150) = 1.5e-5 -> < 2e-4,
            // under 1e-3 of the step (0.5 world units) by construction of
            // the bound: 5e-4.
            let (worst, mismatch) = depth_error(&case, &g, &out);
            eprintln!("cube {label}: depth error {worst:.2e}, {mismatch} coverage mismatches");
            assert!(worst < 1e-3 * 0.5, "{label}: depth error {worst}");
            assert!(
                mismatch <= MAX_SILHOUETTE_MISMATCH,
                "{label}: {mismatch} silhouette mismatches"
            );
            // The geometry must change the picture where it is (a test that
            // cannot pass without the geometry pass).
            let mut plain = Case::new(&v, &tf, cam, case.settings.clone());
            plain.geometry = None;
            let p = plain.render(&mut r);
            let changed = out
                .hdr
                .iter()
                .zip(&p.hdr)
                .filter(|(a, b)| (a[0] - b[0]).abs() > 0.05)
                .count();
            assert!(
                changed > 100,
                "{label}: the cube changes only {changed} pixels"
            );
        }
    }
    drop(r);
    finish(gpu);
}

#[test]
fn mesh_on_a_brick_face_covering_the_view_and_behind_the_volume() {
    let gpu = gpu();
    let v = ml(32);
    let tf = smooth_tf(0.0, 1.0, 0.4);
    let mut r = Renderer::with_options(
        &gpu,
        &v,
        &RendererOptions {
            brick_size: Some(8),
            ..Default::default()
        },
    )
    .unwrap();
    let cam = orbit(&v, 35.0, 25.0);
    let s = settings(48, 48, 0.5);

    // A quad exactly on the brick face x = -16 + 16 = 0 (bricks of 8).
    let on_face = Geometry::new(&[quad(DVec3::ZERO, DVec3::Y * 10.0, DVec3::Z * 10.0)]).unwrap();
    let mut case = Case::new(&v, &tf, cam, s.clone());
    case.geometry = Some(&on_face);
    let out = case.render(&mut r);
    assert!(covered(&out) > 100);
    check("quad on a brick face", &case, &out, 0.5);

    // A quad between the camera and the volume, larger than the view: every
    // ray has length zero and the image is the lit quad.
    let f = cam.basis().2;
    let (right, up, _) = cam.basis();
    let wall = cam.eye + f * 5.0;
    let front = Geometry::new(&[quad(wall, right * 100.0, up * 100.0)]).unwrap();
    case.geometry = Some(&front);
    let out = case.render(&mut r);
    assert_eq!(covered(&out), 48 * 48);
    assert_eq!(out.total_samples(), 0, "rays of length zero took samples");
    assert!(out.hdr.iter().all(|p| p[3] == 1.0));
    check("quad covering the view", &case, &out, 0.5);

    // A quad behind the volume: the volume composites over it.
    let back =
        Geometry::new(&[quad(-cam.eye.normalize() * 40.0, right * 100.0, up * 100.0)]).unwrap();
    case.geometry = Some(&back);
    let out = case.render(&mut r);
    assert_eq!(covered(&out), 48 * 48);
    let st = check("quad behind the volume", &case, &out, 0.5);
    assert!(st.rmse.is_finite());
    assert!(out.total_samples() > 0);
    drop(r);
    finish(gpu);
}

#[test]
fn clip_plane_through_the_camera_and_crop_box_inside_one_brick() {
    let gpu = gpu();
    let v = ml(40);
    let tf = smooth_tf(0.0, 1.0, 0.5);
    let mut r = Renderer::with_options(
        &gpu,
        &v,
        &RendererOptions {
            brick_size: Some(16),
            ..Default::default()
        },
    )
    .unwrap();
    let cam = orbit(&v, 25.0, 20.0);
    let s = settings(64, 64, 0.5);
    let full = Case::new(&v, &tf, cam, s.clone()).render(&mut r);
    let visible = |o: &FrameOutput| o.hdr.iter().filter(|p| p[3] > 0.05).count();

    // A plane containing the eye: rays on its kept side are unclipped (the
    // interval starts at t ~ 0 behind the volume entry), rays on the other
    // side are clipped away entirely.
    let (right, up, _) = cam.basis();
    let mut case = Case::new(&v, &tf, cam, s.clone());
    case.settings.clip = ClipState {
        planes: vec![ClipPlane::new(cam.eye, right * 0.8 + up * 0.6).unwrap()],
        crop: None,
    };
    let out = case.render(&mut r);
    check("clip plane through the eye", &case, &out, 0.5);
    let (a, b) = (visible(&full), visible(&out));
    eprintln!("visible pixels: {a} unclipped, {b} with the plane");
    assert!(
        b > a / 4 && b < 3 * a / 4,
        "the plane should hide about half: {b} of {a}"
    );

    // A clip plane through the volume with a mesh and with the camera inside.
    let mut case = Case::new(&v, &tf, cam, s.clone());
    case.settings.clip = ClipState {
        planes: vec![
            ClipPlane::new(DVec3::new(2.0, 0.0, 0.0), DVec3::new(-1.0, 0.2, 0.1)).unwrap(),
        ],
        crop: None,
    };
    let g = Geometry::new(&[cube(DVec3::new(5.0, 5.0, 0.0), 10.0)]).unwrap();
    case.geometry = Some(&g);
    let out = case.render(&mut r);
    check(
        "clip plane through the volume, with a mesh",
        &case,
        &out,
        0.5,
    );
    case.camera = Camera {
        eye: DVec3::new(-8.0, -15.0, 2.0),
        target: DVec3::new(0.0, 5.0, 0.0),
        up: DVec3::Z,
        fov_y: 70.0,
        near: 0.05,
        far: 400.0,
    };
    let out = case.render(&mut r);
    check("clip plane, camera inside", &case, &out, 0.5);

    // A crop box of 6^3 voxels inside the brick [-4, 12)^3: one active brick,
    // one proxy box equal to the crop box, and the image equals the reference.
    let mut case = Case::new(&v, &tf, cam, s.clone());
    let crop = (DVec3::splat(-3.0), DVec3::splat(3.0));
    case.settings.clip = ClipState {
        planes: vec![],
        crop: Some(crop),
    };
    let out = case.render(&mut r);
    assert_eq!(r.residency.classification.active, 1);
    assert_eq!(r.residency.boxes.len(), 1);
    assert_eq!(
        r.residency.boxes[0],
        [-3.0, -3.0, -3.0, 0.0, 3.0, 3.0, 3.0, 0.0]
    );
    assert!(visible(&out) > 20, "the crop box shows nothing");
    check("crop box inside one brick", &case, &out, 0.5);
    drop(r);
    finish(gpu);
}

#[test]
fn isosurface_and_mip_with_geometry() {
    let gpu = gpu();
    let v = ml(40);
    let tf = smooth_tf(0.0, 1.0, 0.5);
    let g = Geometry::new(&[
        cube(DVec3::new(18.0, 0.0, 0.0), 14.0),
        placed(
            Mesh::sphere(32),
            transform(DVec3::new(-5.0, 5.0, 0.0), DVec3::ZERO, DVec3::splat(12.0)),
            [0.8, 0.8, 0.3],
        ),
    ])
    .unwrap();
    let mut r = Renderer::new(&gpu, &v).unwrap();
    for blend in [BlendMode::Iso, BlendMode::Mip] {
        for shading in [false, true] {
            if blend == BlendMode::Mip && shading {
                continue;
            }
            let mut s = settings(64, 64, 0.5);
            s.blend = blend;
            s.shading = shading;
            s.iso_value = 0.5;
            // Parity with the reference's point sampling: no adaptive sampling.
            s.iso_min_step = 0.0;
            let mut case = Case::new(&v, &tf, orbit(&v, 40.0, 30.0), s);
            case.geometry = Some(&g);
            let out = case.render(&mut r);
            assert!(covered(&out) > 100);
            check(
                &format!("{blend:?} shading={shading} with meshes"),
                &case,
                &out,
                0.5,
            );
            if blend == BlendMode::Iso {
                // Opaque surfaces: alpha 1 where the isosurface or a mesh is hit.
                let hits = out.hdr.iter().filter(|p| p[3] == 1.0).count();
                let meshes = covered(&out);
                assert!(
                    hits > meshes + 200,
                    "isosurface adds {} pixels",
                    hits - meshes
                );
            }
        }
    }
    drop(r);
    finish(gpu);
}

// ---- mesh files ----

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("rtvg-geometry-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

const CUBE_OBJ: &str = "# unit cube, quads\n\
v -0.5 -0.5 -0.5\nv 0.5 -0.5 -0.5\nv -0.5 0.5 -0.5\nv 0.5 0.5 -0.5\n\
v -0.5 -0.5 0.5\nv 0.5 -0.5 0.5\nv -0.5 0.5 0.5\nv 0.5 0.5 0.5\n\
f 1 5 7 3\nf 2 4 8 6\nf 1 2 6 5\nf 3 7 8 4\nf 1 3 4 2\nf 5 6 8 7\n";

fn ply_header(format: &str, nv: usize, nf: usize, normals: bool) -> String {
    let mut h = format!("ply\nformat {format} 1.0\nelement vertex {nv}\nproperty float x\nproperty float y\nproperty float z\n");
    if normals {
        h += "property float nx\nproperty float ny\nproperty float nz\n";
    }
    h += &format!("element face {nf}\nproperty list uchar int vertex_indices\nend_header\n");
    h
}

fn cube_ply_binary() -> Vec<u8> {
    let c = Mesh::cube();
    let mut b = ply_header("binary_little_endian", 8, 12, true).into_bytes();
    for p in &c.positions {
        for x in [p.x, p.y, p.z] {
            b.extend((x as f32).to_le_bytes());
        }
        let n = p.normalize();
        for x in [n.x, n.y, n.z] {
            b.extend((x as f32).to_le_bytes());
        }
    }
    for t in &c.triangles {
        b.push(3);
        for i in t {
            b.extend((*i as i32).to_le_bytes());
        }
    }
    b
}

/// Both meshes hit rays at the same distances (same surface).
fn same_surface(a: &Mesh, b: &Mesh) {
    let ga = Geometry::new(&[placed(a.clone(), DMat4::IDENTITY, [1.0; 3])]).unwrap();
    let gb = Geometry::new(&[placed(b.clone(), DMat4::IDENTITY, [1.0; 3])]).unwrap();
    for i in 0..50 {
        let k = i as f64 * 0.7;
        let o = DVec3::new(3.0 * k.cos(), 3.0 * k.sin(), 0.7 * (2.0 * k).sin());
        let d = (DVec3::new(0.1 * k.sin(), 0.05, 0.0) - o).normalize();
        let ta = ga.intersect(o, d, 0.0, 1e9).map(|h| h.t);
        let tb = gb.intersect(o, d, 0.0, 1e9).map(|h| h.t);
        assert_eq!(ta.is_some(), tb.is_some());
        if let (Some(x), Some(y)) = (ta, tb) {
            assert!((x - y).abs() < 1e-6);
        }
    }
}

#[test]
fn obj_and_ply_load_the_same_cube() {
    let obj = tmp("cube.obj");
    std::fs::write(&obj, CUBE_OBJ).unwrap();
    let m = load_mesh(&obj).unwrap();
    assert_eq!(m.triangles.len(), 12, "six quads fan into twelve triangles");
    same_surface(&m, &Mesh::cube());

    let ply = tmp("cube.ply");
    std::fs::write(&ply, cube_ply_binary()).unwrap();
    let m = load_mesh(&ply).unwrap();
    assert_eq!(m.triangles.len(), 12);
    assert!(m.normals.is_some());
    same_surface(&m, &Mesh::cube());

    let c = Mesh::cube();
    let mut a = ply_header("ascii", 8, 12, false);
    for p in &c.positions {
        a += &format!("{} {} {}\n", p.x, p.y, p.z);
    }
    for t in &c.triangles {
        a += &format!("3 {} {} {}\n", t[0], t[1], t[2]);
    }
    let ascii = tmp("cube_ascii.ply");
    std::fs::write(&ascii, a).unwrap();
    same_surface(&load_mesh(&ascii).unwrap(), &Mesh::cube());
}

/// A glTF cube (external .bin: 8 f32 positions, 36 u16 indices) under a
/// node scaled by 2 whose child is translated by 0.25 in x; `mode` 4 =
/// triangles.
fn gltf_cube(name: &str, mode: u32, truncate: usize) -> PathBuf {
    let c = Mesh::cube();
    let mut bin = Vec::new();
    for p in &c.positions {
        for x in [p.x, p.y, p.z] {
            bin.extend((x as f32).to_le_bytes());
        }
    }
    for t in &c.triangles {
        for &i in t {
            bin.extend((i as u16).to_le_bytes());
        }
    }
    let len = bin.len();
    bin.truncate(len - truncate);
    let bin_name = format!("{name}.bin");
    std::fs::write(tmp(&bin_name), &bin).unwrap();
    let json = format!(
        r#"{{"asset": {{"version": "2.0"}}, "scene": 0,
  "scenes": [{{"nodes": [0]}}],
  "nodes": [{{"scale": [2, 2, 2], "children": [1]}}, {{"translation": [0.25, 0, 0], "mesh": 0}}],
  "meshes": [{{"primitives": [{{"attributes": {{"POSITION": 0}}, "indices": 1, "mode": {mode}}}]}}],
  "buffers": [{{"uri": "{bin_name}", "byteLength": {len}}}],
  "bufferViews": [{{"buffer": 0, "byteOffset": 0, "byteLength": 96}}, {{"buffer": 0, "byteOffset": 96, "byteLength": 72}}],
  "accessors": [
    {{"bufferView": 0, "componentType": 5126, "count": 8, "type": "VEC3", "min": [-0.5, -0.5, -0.5], "max": [0.5, 0.5, 0.5]}},
    {{"bufferView": 1, "componentType": 5123, "count": 36, "type": "SCALAR"}}]}}"#
    );
    let p = tmp(&format!("{name}.gltf"));
    std::fs::write(&p, json).unwrap();
    p
}

#[test]
fn gltf_loads_with_node_transforms() {
    let m = load_mesh(&gltf_cube("cube", 4, 0)).unwrap();
    assert_eq!(m.triangles.len(), 12);
    let g = Geometry::new(&[placed(m, DMat4::IDENTITY, [1.0; 3])]).unwrap();
    let (lo, hi) = g.bounds();
    // world = scale(2) * translate(0.25 x): x in [-0.5, 1.5], y, z in [-1, 1].
    assert!((lo - DVec3::new(-0.5, -1.0, -1.0)).length() < 1e-6, "{lo}");
    assert!((hi - DVec3::new(1.5, 1.0, 1.0)).length() < 1e-6, "{hi}");
    let e = load_mesh(&gltf_cube("lines", 1, 0)).unwrap_err();
    assert!(
        e.contains("lines.gltf") && e.contains("only triangle lists"),
        "{e}"
    );
    let e = load_mesh(&gltf_cube("short", 4, 10)).unwrap_err();
    assert!(e.contains("short.gltf") && e.contains("buffers"), "{e}");
}

#[test]
fn bad_mesh_files_give_clear_errors() {
    let case = |name: &str, bytes: &[u8], expect: &str| {
        let p = tmp(name);
        std::fs::write(&p, bytes).unwrap();
        let e = load_mesh(&p).expect_err(name);
        eprintln!("{name}: {e}");
        assert!(
            e.contains(name),
            "{name}: the error does not name the file: {e}"
        );
        assert!(
            e.to_lowercase().contains(expect),
            "{name}: expected '{expect}' in: {e}"
        );
    };
    // Truncated binary PLY: the faces stop half-way.
    let b = cube_ply_binary();
    case("truncated.ply", &b[..b.len() - 30], "ply");
    // Truncated ASCII PLY: fewer vertex lines than the header declares.
    let mut a = ply_header("ascii", 8, 12, false);
    a += "0 0 0\n1 0 0\n";
    case("truncated_ascii.ply", a.as_bytes(), "ply");
    // Truncated OBJ: the last face line is cut to two vertices.
    let cut = &CUBE_OBJ[..CUBE_OBJ.len() - 6];
    case("truncated.obj", cut.as_bytes(), "face");
    // Non-triangles: lines and points are not surfaces.
    case(
        "lines.obj",
        b"v 0 0 0\nv 1 0 0\nv 0 1 0\nl 1 2\n",
        "not surfaces",
    );
    let points = ply_header("ascii", 1, 0, false).replace(
        "element face 0\nproperty list uchar int vertex_indices\n",
        "",
    ) + "0 0 0\n";
    case("points.ply", points.as_bytes(), "no 'face' element");
    let mut two = ply_header("ascii", 3, 1, false);
    two += "0 0 0\n1 0 0\n0 1 0\n2 0 1\n";
    case("two_vertex_face.ply", two.as_bytes(), "at least 3");
    // NaN and infinite vertices.
    case(
        "nan.obj",
        b"v 0 0 0\nv nan 0 0\nv 0 1 0\nf 1 2 3\n",
        "not finite",
    );
    let mut b = cube_ply_binary();
    let at = b.len() - 12 * 13 - 6 * 4 * 4; // x of the 5th vertex
    b[at..at + 4].copy_from_slice(&f32::NAN.to_le_bytes());
    case("nan_binary.ply", &b, "vertex 5 is not finite");
    // Indices out of range, empty meshes, unknown formats.
    case("range.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n", "obj");
    let mut range = ply_header("ascii", 3, 1, false);
    range += "0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n";
    case("range.ply", range.as_bytes(), "vertex 7");
    case("empty.obj", b"# nothing\n", "no triangles");
    case("mesh.stl", b"solid x\n", "unknown mesh format");
    let missing = tmp("missing.obj");
    let e = load_mesh(&missing).unwrap_err();
    assert!(e.contains("missing.obj") && e.contains("no such"), "{e}");
}

#[test]
fn scene_mesh_and_clip_errors_name_the_table_and_line() {
    let dir = std::env::temp_dir();
    let base = "[volume]\ngenerate = { kind = \"sphere\" }\ndims = [16, 16, 16]\n";
    let bad = |extra: &str, expect: &str| {
        let text = format!("{base}{extra}");
        let e = rtvg::scene::Scene::parse(&text, "s.toml", &dir)
            .expect_err(extra)
            .to_string();
        eprintln!("{e}");
        assert!(
            e.contains("s.toml") && e.contains(expect),
            "expected '{expect}' in: {e}"
        );
    };
    bad(
        "\n[[mesh]]\nshape = \"cube\"\ncolour = [1, 0, 0]\n",
        "colour",
    );
    bad(
        "\n[[mesh]]\nshape = \"cone\"\n",
        "line 5: [[mesh]] #1: unknown shape 'cone'",
    );
    bad("\n[[mesh]]\nfile = \"nowhere.obj\"\n", "no such mesh file");
    bad("\n[[mesh]]\nshape = \"cube\"\nscale = 0.0\n", "singular");
    bad(
        "\n[[mesh]]\nshape = \"cube\"\nfile = \"a.obj\"\n",
        "exactly one",
    );
    bad(
        "\n[[clip_plane]]\npoint = [0, 0, 0]\nnormal = [0, 0, 0]\n",
        "non-zero",
    );
    bad("\n[crop]\nmin = [1, 1, 1]\nmax = [0, 2, 2]\n", "min <= max");
    let seven = "\n[[clip_plane]]\npoint = [0, 0, 0]\nnormal = [1, 0, 0]\n".repeat(7);
    bad(&seven, "at most 6");
    // A good scene with all of it parses.
    let good = format!(
        "{base}\n[[mesh]]\nshape = \"sphere\"\nscale = [4, 4, 8]\nrotate = [0, 30, 0]\n\
         [[mesh]]\nshape = \"cube\"\nmatrix = [[2,0,0,10],[0,2,0,0],[0,0,2,0],[0,0,0,1]]\n\
         [[clip_plane]]\npoint = [0, 0, 0]\nnormal = [0, 0, 1]\n[crop]\nmin = [-4, -4, -4]\nmax = [4, 4, 4]\n"
    );
    let s = rtvg::scene::Scene::parse(&good, "good.toml", &dir).unwrap();
    assert_eq!(s.geometry.as_ref().unwrap().materials.len(), 2);
    assert_eq!(s.settings.clip.planes.len(), 1);
    assert!(s.settings.clip.crop.is_some());
    // The matrix is row-major: translation in the last column.
    let (lo, hi) = s.geometry.as_ref().unwrap().bounds();
    assert!(
        (hi.x - 11.0).abs() < 1e-6 && lo.x < -2.0,
        "bounds {lo} {hi}"
    );
}
