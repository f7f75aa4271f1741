//! Work in flight and deferred destruction (Granite's habit): submissions
//! that return before the GPU finishes, each numbered by a serial; objects
//! dropped while work may still use them are destroyed only once every
//! submission made before the drop has completed. A synchronous submission
//! (`Gpu::submit`: uploads, per-pass benchmarks) first waits for all work
//! in flight, so uploads never overlap a frame that reads what they write.

use super::{vk_err, GpuError, GpuResult};
use ash::vk;
use gpu_allocator::vulkan::Allocation;
use std::collections::VecDeque;
use std::time::{Duration, Instant};

/// A Vulkan object whose destruction waits for the work in flight.
pub(crate) enum Deferred {
    Buffer(vk::Buffer, Allocation),
    Image(vk::Image, vk::ImageView, Allocation),
    DescriptorPool(vk::DescriptorPool),
}

struct InFlight {
    serial: u64,
    cmd: vk::CommandBuffer,
    fence: vk::Fence,
    label: String,
    submitted_at: Instant,
}

/// Serials of submitted and completed work, the submissions still in
/// flight, and the objects waiting for them.
#[derive(Default)]
pub(crate) struct SubmitState {
    submitted: u64,
    completed: u64,
    in_flight: VecDeque<InFlight>,
    deferred: Vec<(u64, Deferred)>,
}

/// A submission still in flight: wait for it with `Gpu::wait`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[must_use = "a submission in flight must be waited for to read its results"]
pub struct Ticket(pub u64);

impl Ticket {
    /// Work that already completed (a synchronous submission).
    pub const COMPLETE: Ticket = Ticket(0);
}

/// How long one fence wait may take before the device counts as hung.
const FENCE_TIMEOUT_NS: u64 = 600_000_000_000;

impl super::Gpu {
    /// Records commands with `record` and submits them without waiting.
    pub fn submit_async<F>(&self, label: &str, record: F) -> GpuResult<Ticket>
    where
        F: FnOnce(vk::CommandBuffer),
    {
        let d = &self.device;
        let pool = self.command_pool.lock().unwrap();
        unsafe {
            let cmd = d
                .allocate_command_buffers(
                    &vk::CommandBufferAllocateInfo::default()
                        .command_pool(*pool)
                        .level(vk::CommandBufferLevel::PRIMARY)
                        .command_buffer_count(1),
                )
                .map_err(vk_err(format!("allocating a command buffer for {label}")))?[0];
            let fence = match d.create_fence(&vk::FenceCreateInfo::default(), None) {
                Ok(f) => f,
                Err(e) => {
                    d.free_command_buffers(*pool, &[cmd]);
                    return Err(vk_err(format!("creating a fence for {label}"))(e));
                }
            };
            self.set_name(cmd, &format!("commands: {label}"));
            self.set_name(fence, &format!("fence: {label}"));
            let result = (|| {
                d.begin_command_buffer(
                    cmd,
                    &vk::CommandBufferBeginInfo::default()
                        .flags(vk::CommandBufferUsageFlags::ONE_TIME_SUBMIT),
                )
                .map_err(vk_err(label))?;
                record(cmd);
                d.end_command_buffer(cmd).map_err(vk_err(label))?;
                let cmds = [vk::CommandBufferSubmitInfo::default().command_buffer(cmd)];
                let submit = [vk::SubmitInfo2::default().command_buffer_infos(&cmds)];
                let t0 = Instant::now();
                d.queue_submit2(self.queue, &submit, fence)
                    .map_err(vk_err(label))
                    .map(|_| t0)
            })();
            let submitted_at = match result {
                Ok(t0) => t0,
                Err(e) => {
                    d.destroy_fence(fence, None);
                    d.free_command_buffers(*pool, &[cmd]);
                    return Err(e);
                }
            };
            let mut st = self.submits.lock().unwrap();
            st.submitted += 1;
            let serial = st.submitted;
            st.in_flight.push_back(InFlight {
                serial,
                cmd,
                fence,
                label: label.to_string(),
                submitted_at,
            });
            Ok(Ticket(serial))
        }
    }

    /// Waits until the submission `t` (and everything before it) completed;
    /// returns the wall time from its submission to the end of the wait.
    pub fn wait(&self, t: Ticket) -> GpuResult<Duration> {
        let mut elapsed = Duration::ZERO;
        loop {
            let next = {
                let st = self.submits.lock().unwrap();
                match st.in_flight.front() {
                    Some(f) if f.serial <= t.0 => Some((f.fence, f.label.clone(), f.submitted_at)),
                    _ => None,
                }
            };
            let Some((fence, label, at)) = next else {
                break;
            };
            let waited = unsafe {
                self.device
                    .wait_for_fences(&[fence], true, FENCE_TIMEOUT_NS)
            };
            match waited {
                Ok(()) => {}
                Err(vk::Result::TIMEOUT) => {
                    return Err(GpuError::DeviceLost {
                        pass: format!("{label} (no completion after 600 s)"),
                    })
                }
                Err(e) => return Err(vk_err(label)(e)),
            }
            elapsed = at.elapsed();
            self.retire_front();
        }
        Ok(elapsed)
    }

    /// Waits for every submission in flight.
    pub fn wait_all(&self) -> GpuResult<()> {
        let last = self.submits.lock().unwrap().submitted;
        self.wait(Ticket(last)).map(|_| ())
    }

    /// Submissions not yet waited for.
    pub fn in_flight(&self) -> usize {
        self.submits.lock().unwrap().in_flight.len()
    }
}

impl super::GpuShared {
    /// The oldest submission completed: free its command buffer and fence
    /// and every deferred object that only it could still use.
    fn retire_front(&self) {
        let pool = self.command_pool.lock().unwrap();
        let mut st = self.submits.lock().unwrap();
        let Some(f) = st.in_flight.pop_front() else {
            return;
        };
        unsafe {
            self.device.destroy_fence(f.fence, None);
            self.device.free_command_buffers(*pool, &[f.cmd]);
        }
        st.completed = f.serial;
        let done = st.completed;
        let (free, keep): (Vec<_>, Vec<_>) = st.deferred.drain(..).partition(|(s, _)| *s <= done);
        st.deferred = keep;
        drop(st);
        drop(pool);
        for (_, obj) in free {
            self.destroy_now(obj);
        }
    }

    /// Destroys `obj` now if nothing is in flight, else once everything
    /// submitted so far has completed.
    pub(crate) fn destroy_later(&self, obj: Deferred) {
        let mut st = self.submits.lock().unwrap();
        if st.in_flight.is_empty() {
            drop(st);
            self.destroy_now(obj);
        } else {
            let serial = st.submitted;
            st.deferred.push((serial, obj));
        }
    }

    pub(crate) fn destroy_now(&self, obj: Deferred) {
        unsafe {
            match obj {
                Deferred::Buffer(b, a) => {
                    self.device.destroy_buffer(b, None);
                    let _ = self.allocator.lock().unwrap().free(a);
                }
                Deferred::Image(i, v, a) => {
                    self.device.destroy_image_view(v, None);
                    self.device.destroy_image(i, None);
                    let _ = self.allocator.lock().unwrap().free(a);
                }
                Deferred::DescriptorPool(p) => self.device.destroy_descriptor_pool(p, None),
            }
        }
    }

    /// At teardown (device idle): frees whatever is still deferred.
    pub(crate) fn drain_deferred(&self) {
        let pool = *self.command_pool.lock().unwrap();
        let mut st = self.submits.lock().unwrap();
        for f in st.in_flight.drain(..) {
            unsafe {
                self.device.destroy_fence(f.fence, None);
                self.device.free_command_buffers(pool, &[f.cmd]);
            }
        }
        let objs: Vec<_> = st.deferred.drain(..).map(|(_, o)| o).collect();
        drop(st);
        for o in objs {
            self.destroy_now(o);
        }
    }
}
