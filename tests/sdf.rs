//! Signed distance fields: sphere tracing against marching and the CPU
//! reference, its Lipschitz bound on a field that is no distance field,
//! and exact distance fields of closed meshes (`rtvg convert --sdf`).

use crate::common;

use common::{finish, gpu, orbit, settings};
use glam::DVec3;
use rtvg::geometry::sdf::SdfMesh;
use rtvg::geometry::Mesh;
use rtvg::model::BlendMode;
use rtvg::model::{Frame, Light, ValueMap};
use rtvg::reference::compare;
use rtvg::render::{FrameOutput, Renderer};
use rtvg::tf::{ControlPoint, TransferFunction};
use rtvg::volume::{Generated, GeneratedKind, Volume, VoxelData};

fn tf() -> TransferFunction {
    let cp = |value: f64| ControlPoint {
        value,
        color: [0.9, 0.8, 0.6],
        opacity: 1.0,
    };
    TransferFunction::new(vec![cp(-1.0), cp(1.0)]).unwrap()
}

fn iso(w: u32, step: f64, tracing: bool, value: f64) -> rtvg::model::RenderSettings {
    let mut s = settings(w, w, step);
    s.blend = BlendMode::Iso;
    s.iso_value = value;
    s.shading = true;
    s.sphere_tracing = tracing;
    s
}

fn render(
    r: &mut Renderer,
    v: &Volume,
    tf: &TransferFunction,
    s: &rtvg::model::RenderSettings,
    aov: bool,
) -> FrameOutput {
    let cam = orbit(v, 30.0, 35.0);
    let mut s = s.clone();
    if aov {
        s.iso_shading = rtvg::model::IsoShading::Deferred;
    }
    r.render(&Frame {
        volume: v,
        tf,
        value_map: ValueMap::default(),
        camera: &cam,
        light: &Light::default(),
        settings: &s,
        split_passes: false,
        geometry: None,
        readback_hdr: true,
        readback_aov: aov,
    })
    .unwrap()
}

fn hits(o: &FrameOutput) -> Vec<bool> {
    o.hdr.iter().map(|p| p[3] == 1.0).collect()
}

/// Sphere tracing finds the marching hits (every pixel the same, none
/// missed against the reference's fine march) with fewer samples; the
/// step does not matter to it (its smallest step is iso_min_step).
#[test]
fn sphere_tracing_matches_marching_with_fewer_samples() {
    let gpu = gpu();
    let v = Generated {
        kind: GeneratedKind::Torus {
            major: 0.55,
            minor: 0.25,
        },
        dims: [64, 64, 64],
        spacing: [1.0, 1.0, 1.0],
    }
    .build()
    .unwrap();
    let tf = tf();
    let mut r = common::bricked(&gpu, &v, 16);
    let marched = render(&mut r, &v, &tf, &iso(128, 0.5, false, 0.0), false);
    let case = common::Case::new(&v, &tf, orbit(&v, 30.0, 35.0), iso(128, 0.5, false, 0.0));
    let reference = case.reference(&rtvg::reference::ReferenceOptions {
        stride: 1,
        threads: 2,
        ..Default::default()
    });
    for step in [0.5, 2.0, 4.0] {
        let traced = render(&mut r, &v, &tf, &iso(128, step, true, 0.0), false);
        assert_eq!(
            hits(&traced),
            hits(&marched),
            "step {step}: hit pixels differ"
        );
        let e = compare(&traced.hdr, traced.width, &reference, [0.0; 4]);
        assert_eq!(e.missed + e.extra, 0, "step {step}: {e:?}");
        // Same hits refined to the same crossing: the colours agree to
        // f32 rounding of the refinement (both bisect 10 times and take a
        // secant step, from different brackets: the hit differs by at
        // most the final bracket, 0.5 / 1024 voxel, moving a colour by
        // 10.3 per radian of normal (default light) times the normal's
        // turn, k * 5e-4 <= 1e-4: 1e-3).
        let d = traced
            .hdr
            .iter()
            .zip(&marched.hdr)
            .map(|(a, b)| (0..4).map(|c| (a[c] - b[c]).abs()).fold(0.0, f32::max))
            .fold(0.0, f32::max);
        assert!(d < 1e-3, "step {step}: colours differ by {d}");
        assert!(
            traced.total_samples() < marched.total_samples(),
            "step {step}: {} samples traced vs {} marched",
            traced.total_samples(),
            marched.total_samples()
        );
    }
    drop(r);
    finish(gpu);
}

/// The bound comes from the data (the largest difference of adjacent
/// voxels), so a field that is no distance field traces correctly too:
/// Marschner-Lobb flagged as an SDF hits where marching hits.
#[test]
fn sphere_tracing_a_field_that_is_no_distance_field() {
    let gpu = gpu();
    let v = Generated {
        kind: GeneratedKind::MarschnerLobb,
        dims: [40, 40, 40],
        spacing: [1.0, 1.0, 1.0],
    }
    .build()
    .unwrap();
    let tf = tf();
    let mut r = Renderer::new(&gpu, &v).unwrap();
    // On the trilinear level set: what is checked is which crossing the
    // tracer finds (the Catmull-Rom polish moves hits off it).
    let trilinear = |sdf: bool| rtvg::model::RenderSettings {
        iso_reconstruction: rtvg::model::IsoReconstruction::Trilinear,
        ..iso(64, 0.25, sdf, 0.5)
    };
    let marched = render(&mut r, &v, &tf, &trilinear(false), false);
    let traced = render(&mut r, &v, &tf, &trilinear(true), true);
    let case = common::Case::new(&v, &tf, orbit(&v, 30.0, 35.0), trilinear(false));
    let reference = case.reference(&rtvg::reference::ReferenceOptions {
        stride: 1,
        threads: 2,
        ..Default::default()
    });
    let (em, et) = (
        compare(&marched.hdr, 64, &reference, [0.0; 4]),
        compare(&traced.hdr, 64, &reference, [0.0; 4]),
    );
    println!("Marschner-Lobb at 0.5: marched {em:?}, traced {et:?}");
    // Every traced hit is a crossing of the trilinear field: the
    // refinement (10 bisections of a bracket of at most a few voxels and a
    // secant step) leaves |f - iso| <= slope * 5e-3 voxel, the field's
    // slope here below 0.25 per voxel (6.6 per unit of the normalized
    // coordinate, 20 voxels per unit): 1.25e-3. (The reference, a march at
    // 1/16 voxel, can miss a sliver that a traced ray meets: such a pixel
    // counts as extra against it.)
    let aov = traced.aov.as_ref().unwrap();
    let mut worst = 0.0f64;
    for h in aov.hit.iter().filter(|h| h[3] != 0.0) {
        let p = DVec3::new(h[0] as f64, h[1] as f64, h[2] as f64);
        worst = worst.max((v.sample(p) - 0.5).abs());
    }
    assert!(worst < 1.25e-3, "a traced hit off the level set by {worst}");
    // Misses: crossings that enter and leave the surface within the
    // smallest step (0.125 voxel, iso_min_step: the floor of marching's
    // adaptive sampling too) can be missed by both; sphere tracing must
    // not miss more than 1 % of the covered pixels beyond marching, nor
    // add more than 1 % the reference misses.
    assert!(em.covered > 500, "{em:?}");
    assert!(
        et.missed <= em.missed + em.covered / 100 && et.extra <= em.covered / 100,
        "traced {et:?} vs marched {em:?}"
    );
    drop(r);
    finish(gpu);
}

/// A cube mesh's distance field (exact at every voxel centre), sphere
/// traced: hits on the box's faces, normals along the axes away from the
/// edges.
#[test]
fn mesh_distance_field_is_exact_and_renders() {
    let m = SdfMesh::new(&Mesh::cube()).unwrap();
    let n = 24usize;
    let h = 1.6 / n as f64;
    let mut data = Vec::new();
    for k in 0..n {
        for j in 0..n {
            for i in 0..n {
                let p = (DVec3::new(i as f64, j as f64, k as f64) + 0.5) * h - 0.8;
                let d = m.signed_distance(p);
                let q = p.abs() - DVec3::splat(0.5);
                let exact = q.max(DVec3::ZERO).length() + q.max_element().min(0.0);
                assert!((d - exact).abs() < 1e-12, "{p}: {d} vs {exact}");
                data.push(d as f32);
            }
        }
    }
    let v = Volume::new(
        std::path::Path::new("cube-sdf"),
        [n; 3],
        [h; 3],
        VoxelData::F32(data),
    )
    .unwrap();
    let gpu = gpu();
    let tf = tf();
    let mut r = Renderer::new(&gpu, &v).unwrap();
    let out = render(&mut r, &v, &tf, &iso(48, 0.5, true, 0.0), true);
    let aov = out.aov.unwrap();
    let mut face_hits = 0;
    for i in 0..aov.hit.len() {
        if aov.hit[i][3] == 0.0 {
            continue;
        }
        let p = DVec3::new(
            aov.hit[i][0] as f64,
            aov.hit[i][1] as f64,
            aov.hit[i][2] as f64,
        );
        // On a face away from the edges (two coordinates inside 0.5 - 3
        // voxels), the distance field is linear across the face's voxels,
        // so trilinear reconstruction is exact: the hit lies on the face to
        // f32 rounding (1e-6 of the 0.8 extent), the normal along its axis.
        let a = p.abs();
        let axis = if a.x >= a.y && a.x >= a.z {
            0
        } else if a.y >= a.z {
            1
        } else {
            2
        };
        let others = (0..3).filter(|&k| k != axis).all(|k| a[k] < 0.5 - 3.0 * h);
        if others {
            face_hits += 1;
            assert!((a[axis] - 0.5).abs() < 1e-5, "{p} off the face");
            assert!(
                (aov.normal_k1[i][axis].abs() - 1.0).abs() < 1e-4,
                "normal {:?}",
                aov.normal_k1[i]
            );
        }
    }
    assert!(face_hits > 100, "{face_hits} face hits");
    drop(r);
    finish(gpu);
}
