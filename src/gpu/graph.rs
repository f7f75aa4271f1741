//! The frame graph: an ordered list of passes, each a list of steps that
//! declare the resources they read and write (`Use`) and record commands
//! with no barriers of their own. Running the graph derives every barrier
//! and image layout transition from each resource's last access (the
//! resource carries it in its `Tracked` state, so persistent resources
//! remember it across frames), writes a timestamp pair around each pass
//! (the query pool is sized from the pass count), and submits the frame
//! once or pass by pass (the bench's per-pass wall times).
//!
//! Not a framework: no resource aliasing, no reordering, no culling of
//! passes — the caller builds only the passes a frame uses.

use super::access::{Access, Tracked, Transition};
use super::{Buffer, Gpu, GpuResult, Image, Timestamps};
use ash::vk;

/// A resource a pass uses.
#[derive(Clone, Copy)]
pub enum Res<'a> {
    Image(&'a Image),
    Buffer(&'a Buffer),
}

impl<'a> From<&'a Image> for Res<'a> {
    fn from(i: &'a Image) -> Self {
        Res::Image(i)
    }
}

impl<'a> From<&'a Buffer> for Res<'a> {
    fn from(b: &'a Buffer) -> Self {
        Res::Buffer(b)
    }
}

impl Res<'_> {
    fn tracked(&self) -> &Tracked {
        match self {
            Res::Image(i) => &i.tracked,
            Res::Buffer(b) => &b.tracked,
        }
    }
    pub fn name(&self) -> &str {
        match self {
            Res::Image(i) => &i.name,
            Res::Buffer(b) => &b.name,
        }
    }
}

/// One declared use: a resource, how it is accessed, and whether the step
/// overwrites all of it (its earlier contents may be discarded).
#[derive(Clone, Copy)]
pub struct Use<'a> {
    pub res: Res<'a>,
    pub access: Access,
    pub discard: bool,
}

/// `res` is accessed as `access`; its contents are kept.
pub fn uses<'a>(res: impl Into<Res<'a>>, access: Access) -> Use<'a> {
    Use {
        res: res.into(),
        access,
        discard: false,
    }
}

/// `res` is entirely overwritten as `access` (cleared or every texel
/// written): earlier contents are discarded.
pub fn overwrites<'a>(res: impl Into<Res<'a>>, access: Access) -> Use<'a> {
    Use {
        res: res.into(),
        access,
        discard: true,
    }
}

type Record<'a> = Box<dyn FnOnce(vk::CommandBuffer) + 'a>;

struct Step<'a> {
    uses: Vec<Use<'a>>,
    record: Record<'a>,
}

/// A pass: named (timestamps, per-pass submissions, error messages), made
/// of steps.
pub struct Pass<'a> {
    pub name: String,
    steps: Vec<Step<'a>>,
}

impl<'a> Pass<'a> {
    /// Adds a step: its barriers are derived from `uses`, then `record`
    /// records its commands.
    pub fn step(
        &mut self,
        uses: &[Use<'a>],
        record: impl FnOnce(vk::CommandBuffer) + 'a,
    ) -> &mut Self {
        self.steps.push(Step {
            uses: uses.to_vec(),
            record: Box::new(record),
        });
        self
    }
}

/// How a graph is submitted.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Submission {
    /// One command buffer for the whole frame.
    Once,
    /// One submission per pass, each timed by wall clock (benchmarks).
    PerPass,
}

/// What running a graph measured.
#[derive(Clone, Debug, Default)]
pub struct GraphTimes {
    /// Wall milliseconds per pass (submit to fence), `Submission::PerPass` only.
    pub pass_ms: Vec<(String, f64)>,
    /// GPU timestamp milliseconds per pass, `Submission::Once` only.
    pub gpu_ms: Vec<(String, f64)>,
}

/// An ordered list of passes.
#[derive(Default)]
pub struct Graph<'a> {
    passes: Vec<Pass<'a>>,
}

impl<'a> Graph<'a> {
    pub fn new() -> Self {
        Graph { passes: Vec::new() }
    }

    /// Appends a pass and returns it for its steps.
    pub fn pass(&mut self, name: &str) -> &mut Pass<'a> {
        self.passes.push(Pass {
            name: name.to_string(),
            steps: Vec::new(),
        });
        self.passes.last_mut().unwrap()
    }

    pub fn pass_names(&self) -> Vec<&str> {
        self.passes.iter().map(|p| p.name.as_str()).collect()
    }

    /// Records every pass in order into one command buffer and submits it
    /// without waiting (frames in flight); read the timestamps after
    /// `Gpu::wait` on the ticket.
    pub fn submit(
        self,
        gpu: &Gpu,
        timestamps: &mut Timestamps,
        frame_label: &str,
    ) -> GpuResult<super::Ticket> {
        timestamps.ensure(self.passes.len() as u32)?;
        let passes = self.passes;
        gpu.submit_async(frame_label, |cmd| {
            timestamps.reset(cmd);
            for p in passes {
                record_pass(gpu, cmd, timestamps, p);
            }
        })
    }

    /// Records and submits every pass in order (waiting for completion),
    /// with the barriers derived from the declared uses.
    pub fn run(
        self,
        gpu: &Gpu,
        timestamps: &mut Timestamps,
        submission: Submission,
        frame_label: &str,
    ) -> GpuResult<GraphTimes> {
        let mut times = GraphTimes::default();
        match submission {
            Submission::Once => {
                // The asynchronous path, waited for at once.
                gpu.wait_all()?;
                let ticket = self.submit(gpu, timestamps, frame_label)?;
                gpu.wait(ticket)?;
                times.gpu_ms = timestamps.read_ms();
            }
            Submission::PerPass => {
                timestamps.ensure(self.passes.len() as u32)?;
                for p in self.passes {
                    let name = p.name.clone();
                    let dt = gpu.submit(&name, |cmd| {
                        timestamps.reset(cmd);
                        record_pass(gpu, cmd, timestamps, p);
                    })?;
                    times.pass_ms.push((name, dt.as_secs_f64() * 1e3));
                }
            }
        }
        Ok(times)
    }
}

fn record_pass(gpu: &Gpu, cmd: vk::CommandBuffer, ts: &mut Timestamps, pass: Pass) {
    ts.write(cmd, &pass.name, false);
    for step in pass.steps {
        barriers(gpu, cmd, &step.uses);
        (step.record)(cmd);
    }
    ts.write(cmd, &pass.name, true);
}

/// Advances each used resource's state and records the barriers that
/// requires, in one vkCmdPipelineBarrier2.
fn barriers(gpu: &Gpu, cmd: vk::CommandBuffer, uses: &[Use]) {
    let mut images = Vec::new();
    let mut buffers = Vec::new();
    for u in uses {
        let tracked = u.res.tracked();
        let mut state = tracked.get();
        let is_image = matches!(u.res, Res::Image(_));
        let t = state.advance(u.access, u.discard, is_image);
        tracked.set(state);
        let Some(t) = t else { continue };
        match u.res {
            Res::Image(img) => images.push(image_barrier(img, &t)),
            Res::Buffer(buf) => buffers.push(
                vk::BufferMemoryBarrier2::default()
                    .src_stage_mask(t.src_stage)
                    .src_access_mask(t.src_access)
                    .dst_stage_mask(t.dst_stage)
                    .dst_access_mask(t.dst_access)
                    .src_queue_family_index(vk::QUEUE_FAMILY_IGNORED)
                    .dst_queue_family_index(vk::QUEUE_FAMILY_IGNORED)
                    .buffer(buf.raw)
                    .offset(0)
                    .size(vk::WHOLE_SIZE),
            ),
        }
    }
    if images.is_empty() && buffers.is_empty() {
        return;
    }
    unsafe {
        gpu.device.cmd_pipeline_barrier2(
            cmd,
            &vk::DependencyInfo::default()
                .image_memory_barriers(&images)
                .buffer_memory_barriers(&buffers),
        )
    };
}

fn image_barrier<'b>(img: &Image, t: &Transition) -> vk::ImageMemoryBarrier2<'b> {
    vk::ImageMemoryBarrier2::default()
        .src_stage_mask(t.src_stage)
        .src_access_mask(t.src_access)
        .dst_stage_mask(t.dst_stage)
        .dst_access_mask(t.dst_access)
        .old_layout(t.old_layout)
        .new_layout(t.new_layout)
        .src_queue_family_index(vk::QUEUE_FAMILY_IGNORED)
        .dst_queue_family_index(vk::QUEUE_FAMILY_IGNORED)
        .image(img.raw)
        .subresource_range(super::subresource(img.aspect))
}
