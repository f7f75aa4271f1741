//! Readback: the 8-bit output image, and on request the HDR compositing
//! buffer and the geometry ray parameters, copied into host-visible
//! buffers; the sample counts and (out of core) the brick feedback are
//! made visible to the host. After the frame, `read` decodes them.

use super::FrameIo;
use crate::gpu::{overwrites, uses, Access, GpuResult, Graph, Use};

/// What comes back to the host.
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
    let gt = t.geometry.as_ref().filter(|_| mode.geometry && mode.hdr);
    let mut copy_uses = vec![
        uses(&t.output, Access::TransferSrc),
        overwrites(&t.readback_ldr, Access::TransferDst),
    ];
    if mode.hdr {
        copy_uses.push(uses(&t.compositing, Access::TransferSrc));
        copy_uses.push(overwrites(&t.readback_hdr, Access::TransferDst));
    }
    if let Some(gt) = gt {
        copy_uses.push(uses(&gt.t, Access::TransferSrc));
        copy_uses.push(overwrites(&gt.readback_t, Access::TransferDst));
    }
    let mut host: Vec<Use> = vec![
        uses(&t.readback_ldr, Access::HostRead),
        uses(&t.samples, Access::HostRead),
    ];
    if mode.hdr {
        host.push(uses(&t.readback_hdr, Access::HostRead));
    }
    if let Some(gt) = gt {
        host.push(uses(&gt.readback_t, Access::HostRead));
    }
    if mode.feedback {
        host.push(uses(&io.residency.feedback, Access::HostRead));
    }
    let want_hdr = mode.hdr;
    graph
        .pass("readback")
        .step(&copy_uses, move |cmd| {
            if want_hdr {
                t.compositing.copy_to_buffer(cmd, &t.readback_hdr);
            }
            t.output.copy_to_buffer(cmd, &t.readback_ldr);
            if let Some(gt) = gt {
                gt.t.copy_to_buffer(cmd, &gt.readback_t);
            }
        })
        // Barriers only: everything the host reads after the fence.
        .step(&host, |_| {});
}

/// Decodes what the frame read back.
pub fn read(io: &FrameIo, mode: &ReadbackMode) -> GpuResult<ReadbackData> {
    let t = io.targets;
    let px = t.width as usize * t.height as usize;
    let f32s = |b: &[u8]| -> Vec<f32> {
        b.chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect()
    };
    let hdr = if mode.hdr {
        f32s(t.readback_hdr.read()?)
            .chunks_exact(4)
            .map(|c| [c[0], c[1], c[2], c[3]])
            .collect()
    } else {
        Vec::new()
    };
    let geometry_t = match t.geometry.as_ref() {
        Some(gt) if mode.geometry && mode.hdr => Some(f32s(&gt.readback_t.read()?[..px * 4])),
        _ => None,
    };
    let samples = t.samples.read()?[..px * 4]
        .chunks_exact(4)
        .map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect();
    Ok(ReadbackData {
        hdr,
        ldr: t.readback_ldr.read()?.to_vec(),
        samples,
        geometry_t,
    })
}
