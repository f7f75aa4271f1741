//! The frame as passes: a caller's passes on the frame graph (more timed
//! passes than the timestamp pool had room for, a resource the graph must
//! transition), and frames in flight converging to the identical image.
//! Validation and synchronization validation on; every test ends clean.

use crate::common;

use ash::vk;
use common::*;
use rtvg::gpu::{overwrites, uses, Access, Buffer, GpuResult, Graph, Stages};
use rtvg::render::feature::{Board, Feature};
use rtvg::render::{FrameIo, Renderer, RendererOptions};
use rtvg::volume::generate::{Generated, GeneratedKind};
use std::rc::Rc;

/// Copies the tone-mapped output image into its own host-visible buffer
/// after blend + tone map: the graph must transition the output image
/// (storage write, GENERAL) to TRANSFER_SRC_OPTIMAL and make the copy
/// visible to the host; then ten empty timed passes.
struct CopyOutput {
    copy: Rc<Buffer>,
}

impl Feature for CopyOutput {
    fn record<'a>(
        &'a self,
        graph: &mut Graph<'a>,
        io: &FrameIo<'a>,
        _board: &Board<'a>,
    ) -> GpuResult<()> {
        let t = io.targets;
        let copy = &*self.copy;
        graph
            .pass("test: copy output")
            .step(
                &[
                    uses(&t.output, Access::TransferSrc),
                    overwrites(copy, Access::TransferDst),
                ],
                move |cmd| t.output.copy_to_buffer(cmd, copy),
            )
            .step(&[uses(copy, Access::HostRead)], |_| {});
        for k in 0..10 {
            // Reads the output image again as a storage image: another
            // layout transition back to GENERAL for a compute stage.
            graph.pass(&format!("test: empty pass {k}")).step(
                &[uses(&t.output, Access::StorageRead(Stages::Compute))],
                |_| {},
            );
        }
        Ok(())
    }
}

#[test]
fn extra_passes_get_timestamps_and_derived_barriers() {
    let gpu = gpu();
    let v = Generated {
        kind: GeneratedKind::MarschnerLobb,
        dims: [24; 3],
        spacing: [1.0; 3],
    }
    .build()
    .unwrap();
    let tf = smooth_tf(0.0, 1.0, 0.4);
    let mut r = Renderer::new(&gpu, &v).unwrap();
    let case = Case::new(&v, &tf, orbit(&v, 30.0, 20.0), settings(32, 24, 0.5));
    let plain = case.render(&mut r);
    let before = r.timestamp_capacity();
    let copy = Rc::new(
        Buffer::new(
            &gpu,
            "test_output_copy",
            32 * 24 * 4,
            vk::BufferUsageFlags::TRANSFER_DST,
            gpu_allocator::MemoryLocation::GpuToCpu,
        )
        .unwrap(),
    );
    r.push_pass(Box::new(CopyOutput { copy: copy.clone() }));
    // Two frames: the second starts from the states the first left (the
    // output image in TRANSFER_SRC, then GENERAL; the copy read by the host).
    for _ in 0..2 {
        let out = case.render(&mut r);
        assert_eq!(out.ldr, plain.ldr, "an extra pass changed the image");
        assert_eq!(
            copy.read().unwrap(),
            &out.ldr[..],
            "the extra pass's copy is not the output image"
        );
        let names: Vec<&str> = out.gpu_ms.iter().map(|(n, _)| n.as_str()).collect();
        eprintln!("timed passes: {names:?}");
        if !out.gpu_ms.is_empty() {
            // Timestamps supported: every pass is timed, none out of range.
            assert!(names.contains(&"test: empty pass 9"), "{names:?}");
            assert!(names.contains(&"readback"), "{names:?}");
        }
    }
    let after = r.timestamp_capacity();
    eprintln!("timestamp pairs: {before} before, {after} with the extra passes");
    assert!(
        after >= before + 11,
        "the query pool was not sized from the pass count"
    );
    drop(r);
    drop(copy);
    finish(gpu);
}

/// Renders until the out-of-core working set has converged: with one frame
/// in flight frame by frame; with two through `render_pipelined`, reading
/// feedback a frame late. The converged images must be identical (the same
/// bricks at the same levels are resident in the end; jitter is off).
#[test]
fn two_frames_in_flight_converge_to_the_identical_image() {
    let gpu = gpu();
    let v = Generated {
        kind: GeneratedKind::MarschnerLobb,
        dims: [64; 3],
        spacing: [1.0; 3],
    }
    .build()
    .unwrap();
    let tf = smooth_tf(0.0, 1.0, 0.3);
    let slot = 20usize.pow(3) * 4;
    let mut images = Vec::new();
    for frames_in_flight in [1, 2] {
        let opts = RendererOptions {
            brick_size: Some(16),
            brick_budget: (40 * slot) as u64,
            frames_in_flight,
            ..Default::default()
        };
        let mut r = Renderer::with_options(&gpu, &v, &opts).unwrap();
        // Two bricks per feedback update: convergence takes many frames,
        // so late feedback and uploads between frames in flight matter.
        r.residency.upload_limit = 2 * slot as u64;
        let mut s = settings(40, 40, 0.5);
        s.lod_bias = -64.0;
        let case = Case::new(&v, &tf, orbit(&v, 30.0, 20.0), s);
        let frame = || rtvg::model::Frame {
            volume: case.volume,
            tf: case.tf,
            value_map: case.value_map,
            camera: &case.camera,
            light: &case.light,
            settings: &case.settings,
            split_passes: false,
            geometry: None,
            readback_hdr: true,
            readback_aov: false,
        };
        let converged = |o: &rtvg::render::FrameOutput| o.feedback.map(|f| f.converged());
        let mut last;
        let mut frames = 0;
        if frames_in_flight == 1 {
            loop {
                let out = r.render(&frame()).unwrap();
                frames += 1;
                let done = converged(&out) == Some(true);
                last = Some(out);
                if done || frames > 32 {
                    break;
                }
            }
        } else {
            let mut pipelined = 0;
            loop {
                let out = r.render_pipelined(&frame()).unwrap();
                pipelined += 1;
                if let Some(out) = out {
                    frames += 1;
                    let done = converged(&out) == Some(true);
                    last = Some(out);
                    if done || frames > 32 {
                        break;
                    }
                }
            }
            assert!(pipelined > frames, "no frame was ever in flight");
            for out in r.flush().unwrap() {
                frames += 1;
                assert_eq!(
                    converged(&out),
                    Some(true),
                    "the frame in flight had not converged"
                );
                last = Some(out);
            }
        }
        let out = last.unwrap();
        assert!(
            out.feedback.is_some(),
            "the test volume must be out of core"
        );
        let c = r.residency.classification;
        eprintln!(
            "{frames_in_flight} in flight: {frames} frames, {} bricks resident, finest level {}",
            c.resident, c.level
        );
        assert!(frames > 4, "converged too fast to exercise late feedback");
        images.push(out.hdr);
        drop(r);
    }
    let diff = images[0]
        .iter()
        .zip(&images[1])
        .map(|(a, b)| (0..4).map(|c| (a[c] - b[c]).abs()).fold(0.0f32, f32::max))
        .fold(0.0f32, f32::max);
    assert_eq!(diff, 0.0, "frames in flight changed the converged image");
    finish(gpu);
}
