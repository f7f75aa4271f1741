//! The shader interfaces against the Rust declarations, without a GPU:
//! every compiled module's descriptor bindings (by name, set and number)
//! and its uniform blocks (by member name and offset).

use crate::gpu::descriptors::check_bindings;
use crate::gpu::reflect::{block_members, check_block};
use crate::gpu::BindingDecl;
use crate::residency::VOLUME_BINDINGS;
use crate::shaders::ALL;

/// The set layouts a shader is used with, by its path under glsl/.
fn sets_of(path: &str) -> Vec<(u32, &'static [BindingDecl])> {
    let frame = (0, super::uniforms::FRAME_BINDINGS);
    let volume = (1, VOLUME_BINDINGS);
    let pass = |d| vec![frame, volume, (2, d)];
    let file = path.split(' ').next().unwrap_or(path);
    match file {
        f if f.starts_with("raysetup/") => pass(super::raysetup::RAYSETUP_BINDINGS),
        f if f.starts_with("geometry/") => pass(super::geometry::GEOMETRY_BINDINGS),
        f if f.starts_with("raycast/") => pass(super::raycast::RAYCAST_BINDINGS),
        "occlusion/depth.frag" => pass(super::occlusion::OPAQUE_DEPTH_BINDINGS),
        f if f.starts_with("occlusion/boxes.") => pass(super::occlusion::BRICK_BOX_BINDINGS),
        f if f.starts_with("post/") => pass(super::post::POST_BINDINGS),
        "bench/storage.comp" => vec![
            (0, crate::bench::STORAGE_BENCH_PARAMS),
            (2, crate::bench::STORAGE_BENCH_BINDINGS),
        ],
        "deferred/intersect.comp" => pass(super::raycast::RAYCAST_BINDINGS),
        "deferred/curvature.comp" => pass(super::deferred::CURVATURE_BINDINGS),
        "deferred/shade.comp" => vec![frame, (2, super::deferred::SHADE_BINDINGS)],
        "deferred/flow.comp" => vec![frame, (2, super::deferred::FLOW_BINDINGS)],
        "light/shadow.comp" => pass(super::light::SHADOW_BINDINGS),
        "light/dsm_build.comp" => pass(super::dsm::DSM_BUILD_BINDINGS),
        "light/dsm_indirect.comp" => pass(super::dsm::DSM_INDIRECT_BINDINGS),
        f if f.starts_with("light/dsm_setup.") => vec![(2, super::dsm::DSM_SETUP_BINDINGS)],
        f if f.starts_with("light/dsm_count.") => vec![(2, super::dsm::DSM_COUNT_BINDINGS)],
        "light/half_eye.comp" => pass(super::halfangle::HALF_EYE_BINDINGS),
        "light/half_light.comp" => pass(super::halfangle::HALF_LIGHT_BINDINGS),
        "light/half_mesh.comp" => vec![frame, (2, super::halfangle::HALF_MESH_BINDINGS)],
        "bench/phase.comp" => vec![
            (0, crate::bench::phase::PHASE_EVAL_PARAMS),
            (2, crate::bench::phase::PHASE_EVAL_BINDINGS),
        ],
        "bench/cubic.comp" => vec![
            (0, crate::bench::cubic::CUBIC_BENCH_PARAMS),
            (2, crate::bench::cubic::CUBIC_BENCH_BINDINGS),
        ],
        _ => panic!("glsl/{path}: no set layouts declared for this shader (add it here)"),
    }
}

#[test]
fn every_shader_binding_matches_its_declaration() {
    let mut errors = Vec::new();
    for (path, spv) in ALL {
        if let Err(e) = check_bindings(spv, path, &sets_of(path)) {
            errors.push(e);
        }
    }
    assert!(errors.is_empty(), "{}", errors.join("\n"));
    assert!(ALL.len() >= 25, "only {} shaders compiled", ALL.len());
}

#[test]
fn a_misnumbered_binding_is_caught() {
    let mut wrong = super::raycast::RAYCAST_BINDINGS.to_vec();
    wrong.swap(2, 3);
    let (a, b) = (wrong[2].binding, wrong[3].binding);
    wrong[2].binding = b;
    wrong[3].binding = a;
    let wrong: &'static [BindingDecl] = Box::leak(wrong.into_boxed_slice());
    let sets = [
        (0, super::uniforms::FRAME_BINDINGS),
        (1, VOLUME_BINDINGS),
        (2, wrong),
    ];
    let e = check_bindings(crate::shaders::RAYCAST_RAYCAST_FRAG, "raycast.frag", &sets);
    assert!(
        e.is_err(),
        "swapped ray start / ray length bindings not caught"
    );
    // A resource no layout declares.
    let e = check_bindings(
        crate::shaders::RAYCAST_RAYCAST_FRAG,
        "raycast.frag",
        &sets[..2],
    );
    assert!(e.is_err());
}

#[test]
fn every_uniform_block_matches_its_struct() {
    let mut checked = 0;
    for (path, spv) in ALL {
        if block_members(spv, "Frame").unwrap().is_some() {
            check_block(spv, path, "Frame", super::uniforms::FrameUniforms::MEMBERS).unwrap();
            checked += 1;
        }
        if block_members(spv, "CubicParams").unwrap().is_some() {
            check_block(
                spv,
                path,
                "CubicParams",
                crate::bench::cubic::CubicBenchParams::MEMBERS,
            )
            .unwrap();
            checked += 1;
        }
        if block_members(spv, "PhaseParams").unwrap().is_some() {
            check_block(
                spv,
                path,
                "PhaseParams",
                crate::bench::phase::PhaseEvalParams::MEMBERS,
            )
            .unwrap();
            checked += 1;
        }
        if block_members(spv, "Params").unwrap().is_some() {
            check_block(
                spv,
                path,
                "Params",
                crate::bench::StorageBenchParams::MEMBERS,
            )
            .unwrap();
            checked += 1;
        }
    }
    // Every pass's shaders but the full-screen vertex shader and the
    // empty fragment shader of the occlusion boxes use the frame block.
    assert!(checked >= 20, "only {checked} blocks found");
}

#[test]
fn every_module_has_its_build_time_interface_and_no_names() {
    assert_eq!(crate::shaders::INTERFACES.len(), ALL.len());
    for (path, spv) in ALL {
        assert!(
            crate::shaders::interface(spv).is_some(),
            "glsl/{path}: no interface recorded by build.rs"
        );
        // The names were read at build time and left out of the binary
        // (kept only with RTVG_SHADER_DEBUG=1).
        let stripped = crate::gpu::spirv::strip_names(spv).unwrap();
        assert_eq!(
            stripped.len() == spv.len(),
            !crate::shaders::DEBUG_INFO,
            "glsl/{path}: OpName present = {}",
            stripped.len() != spv.len()
        );
    }
}

#[test]
fn every_specialization_constant_has_its_tables_id() {
    let mut errors = Vec::new();
    let mut seen = 0;
    for (path, spv) in ALL {
        let iface = crate::shaders::interface(spv).unwrap();
        for (name, id) in &iface.spec {
            seen += 1;
            match crate::gpu::spec_ids::ALL.iter().find(|(n, _)| n == name) {
                Some((_, want)) if want == id => {}
                Some((_, want)) => errors.push(format!(
                    "glsl/{path}: {name} is id {id}, the table says {want}"
                )),
                None => errors.push(format!(
                    "glsl/{path}: {name} (id {id}) is not in src/gpu/spec_ids.rs"
                )),
            }
        }
    }
    assert!(seen > 20, "only {seen} specialization constants found");
    assert!(errors.is_empty(), "{}", errors.join("\n"));
    // One name per id.
    let mut ids: Vec<u32> = crate::gpu::spec_ids::ALL
        .iter()
        .map(|(_, id)| *id)
        .collect();
    ids.sort();
    ids.dedup();
    assert_eq!(ids.len(), crate::gpu::spec_ids::ALL.len());
}
