//! Readback: the 8-bit output image, and on request the HDR compositing
//! buffer and the geometry ray parameters, copied into host-visible
//! buffers; the sample counts and (out of core) the brick feedback are
//! made visible to the host. After the frame, `read` decodes them.

use super::feature::{Board, Feature};
use super::targets::{HostTargets, Targets};
use super::FrameIo;
use crate::gpu::{overwrites, uses, Access, GpuResult, Graph, Use};

/// What comes back to the host.
#[derive(Clone, Copy, Debug)]
pub struct ReadbackMode {
    /// The HDR compositing buffer (and with meshes the geometry ray
    /// parameters); off, only the 8-bit image and the sample counts.
    pub hdr: bool,
    pub geometry: bool,
    /// Out of core: the brick feedback is read by residency.
    pub feedback: bool,
}

/// What `read` returns.
pub struct ReadbackData {
    pub hdr: Vec<[f32; 4]>,
    pub ldr: Vec<u8>,
    pub samples: Vec<u32>,
    pub geometry_t: Option<Vec<f32>>,
}

pub fn add<'a>(graph: &mut Graph<'a>, io: &FrameIo<'a>, mode: &ReadbackMode) {
    let t = io.targets;
    let h = io.host;
    let gt = t
        .geometry
        .as_ref()
        .zip(h.readback_t.as_ref())
        .filter(|_| mode.geometry && mode.hdr);
    let mut copy_uses = vec![
        uses(&t.output, Access::TransferSrc),
        overwrites(&h.readback_ldr, Access::TransferDst),
    ];
    if mode.hdr {
        copy_uses.push(uses(&t.compositing, Access::TransferSrc));
        copy_uses.push(overwrites(&h.readback_hdr, Access::TransferDst));
    }
    if let Some((gt, rt)) = gt {
        copy_uses.push(uses(&gt.t, Access::TransferSrc));
        copy_uses.push(overwrites(rt, Access::TransferDst));
    }
    let mut host: Vec<Use> = vec![
        uses(&h.readback_ldr, Access::HostRead),
        uses(&h.samples, Access::HostRead),
    ];
    if mode.hdr {
        host.push(uses(&h.readback_hdr, Access::HostRead));
    }
    if let Some((_, rt)) = gt {
        host.push(uses(rt, Access::HostRead));
    }
    if mode.feedback {
        host.push(uses(&io.residency.feedback[io.slot], Access::HostRead));
    }
    let want_hdr = mode.hdr;
    graph
        .pass("readback")
        .step(&copy_uses, move |cmd| {
            if want_hdr {
                t.compositing.copy_to_buffer(cmd, &h.readback_hdr);
            }
            t.output.copy_to_buffer(cmd, &h.readback_ldr);
            if let Some((gt, rt)) = gt {
                gt.t.copy_to_buffer(cmd, rt);
            }
        })
        // Barriers only: everything the host reads after the fence.
        .step(&host, |_| {});
}

/// Decodes what a completed frame read back into its slot's buffers.
pub fn read(t: &Targets, h: &HostTargets, mode: &ReadbackMode) -> GpuResult<ReadbackData> {
    let px = t.width as usize * t.height as usize;
    let f32s = |b: &[u8]| -> Vec<f32> {
        b.chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect()
    };
    let hdr = if mode.hdr {
        f32s(h.readback_hdr.read()?)
            .chunks_exact(4)
            .map(|c| [c[0], c[1], c[2], c[3]])
            .collect()
    } else {
        Vec::new()
    };
    let geometry_t = match h.readback_t.as_ref() {
        Some(rt) if mode.geometry && mode.hdr => Some(f32s(&rt.read()?[..px * 4])),
        _ => None,
    };
    let samples = h.samples.read()?[..px * 4]
        .chunks_exact(4)
        .map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect();
    Ok(ReadbackData {
        hdr,
        ldr: h.readback_ldr.read()?.to_vec(),
        samples,
        geometry_t,
    })
}

/// Readback as the frame's last feature.
pub struct Readback;

impl Feature for Readback {
    fn record<'a>(
        &'a self,
        graph: &mut Graph<'a>,
        io: &FrameIo<'a>,
        _board: &Board<'a>,
    ) -> GpuResult<()> {
        add(graph, io, &io.readback);
        Ok(())
    }
}
