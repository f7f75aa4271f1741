//! How a pass uses a resource, and what that means to Vulkan: one table from
//! an access kind to pipeline stages, access flags and image layout. The
//! frame graph (`graph.rs`) derives every barrier and layout transition from
//! these and from each resource's last access (`Tracked`).

use ash::vk;
use std::cell::Cell;

/// Shader stages that touch a storage or sampled resource.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Stages {
    Vertex,
    Fragment,
    /// Vertex and fragment shaders of one draw.
    Graphics,
    Compute,
}

impl Stages {
    fn flags(self) -> vk::PipelineStageFlags2 {
        use vk::PipelineStageFlags2 as S;
        match self {
            Stages::Vertex => S::VERTEX_SHADER,
            Stages::Fragment => S::FRAGMENT_SHADER,
            Stages::Graphics => S::VERTEX_SHADER | S::FRAGMENT_SHADER,
            Stages::Compute => S::COMPUTE_SHADER,
        }
    }
}

/// One use of a resource by a pass.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Access {
    /// Rendered as a colour attachment (dynamic rendering).
    ColorAttachment,
    /// Depth attachment, tested and written.
    DepthAttachment,
    /// Storage buffer or storage image, read only.
    StorageRead(Stages),
    /// Storage buffer or storage image, written (and possibly read).
    StorageWrite(Stages),
    /// Sampled image (combined image sampler).
    Sampled(Stages),
    /// Source of a copy.
    TransferSrc,
    /// Destination of a copy or fill.
    TransferDst,
    /// Read by the host after the submission completes.
    HostRead,
}

/// What an access means to Vulkan.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct AccessInfo {
    pub stage: vk::PipelineStageFlags2,
    pub access: vk::AccessFlags2,
    /// The layout an image must be in (ignored for buffers).
    pub layout: vk::ImageLayout,
    pub writes: bool,
}

impl Access {
    /// The table: access kind -> stages, access mask, layout.
    pub fn info(self) -> AccessInfo {
        use vk::AccessFlags2 as A;
        use vk::ImageLayout as L;
        use vk::PipelineStageFlags2 as S;
        let (stage, access, layout, writes) = match self {
            Access::ColorAttachment => (
                S::COLOR_ATTACHMENT_OUTPUT,
                A::COLOR_ATTACHMENT_WRITE | A::COLOR_ATTACHMENT_READ,
                // GENERAL, not COLOR_ATTACHMENT_OPTIMAL: the same images are
                // next read as storage images, and lavapipe gains nothing
                // from the optimal layout (no compression).
                L::GENERAL,
                true,
            ),
            Access::DepthAttachment => (
                S::EARLY_FRAGMENT_TESTS | S::LATE_FRAGMENT_TESTS,
                A::DEPTH_STENCIL_ATTACHMENT_WRITE | A::DEPTH_STENCIL_ATTACHMENT_READ,
                L::DEPTH_ATTACHMENT_OPTIMAL,
                true,
            ),
            Access::StorageRead(s) => (s.flags(), A::SHADER_STORAGE_READ, L::GENERAL, false),
            Access::StorageWrite(s) => (
                s.flags(),
                A::SHADER_STORAGE_READ | A::SHADER_STORAGE_WRITE,
                L::GENERAL,
                true,
            ),
            Access::Sampled(s) => (
                s.flags(),
                A::SHADER_SAMPLED_READ,
                L::SHADER_READ_ONLY_OPTIMAL,
                false,
            ),
            // The 1.3.239 validation layer reports vkCmdFillBuffer as a COPY
            // write; ALL_TRANSFER covers copies, fills and clears.
            Access::TransferSrc => (
                S::ALL_TRANSFER,
                A::TRANSFER_READ,
                L::TRANSFER_SRC_OPTIMAL,
                false,
            ),
            Access::TransferDst => (
                S::ALL_TRANSFER,
                A::TRANSFER_WRITE,
                L::TRANSFER_DST_OPTIMAL,
                true,
            ),
            Access::HostRead => (S::HOST, A::HOST_READ, L::GENERAL, false),
        };
        AccessInfo {
            stage,
            access,
            layout,
            writes,
        }
    }
}

/// A resource's synchronization state: what last wrote it, which stages
/// and accesses have seen that write since, who read it, and (images) its
/// layout. Resources carry it across passes, submissions and frames.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SyncState {
    pub layout: vk::ImageLayout,
    /// Stage and access of the last write (empty: none recorded).
    pub write_stage: vk::PipelineStageFlags2,
    pub write_access: vk::AccessFlags2,
    /// Stages and accesses the last write was made visible to.
    pub visible_stage: vk::PipelineStageFlags2,
    pub visible_access: vk::AccessFlags2,
    /// Stages that read the resource since the last write (a later write
    /// must wait for them).
    pub read_stage: vk::PipelineStageFlags2,
}

impl Default for SyncState {
    fn default() -> Self {
        SyncState {
            layout: vk::ImageLayout::UNDEFINED,
            write_stage: vk::PipelineStageFlags2::NONE,
            write_access: vk::AccessFlags2::NONE,
            visible_stage: vk::PipelineStageFlags2::NONE,
            visible_access: vk::AccessFlags2::NONE,
            read_stage: vk::PipelineStageFlags2::NONE,
        }
    }
}

/// The barrier one use needs, if any.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Transition {
    pub src_stage: vk::PipelineStageFlags2,
    pub src_access: vk::AccessFlags2,
    pub dst_stage: vk::PipelineStageFlags2,
    pub dst_access: vk::AccessFlags2,
    pub old_layout: vk::ImageLayout,
    pub new_layout: vk::ImageLayout,
}

impl SyncState {
    /// Moves the state to `use_` and returns the barrier that must come
    /// first. `discard`: the pass overwrites the whole resource, so an image
    /// may come from UNDEFINED. `image`: layouts matter.
    pub fn advance(&mut self, use_: Access, discard: bool, image: bool) -> Option<Transition> {
        let u = use_.info();
        let new_layout = if image {
            u.layout
        } else {
            vk::ImageLayout::UNDEFINED
        };
        let relayout = image && self.layout != new_layout;
        let old_layout = if discard {
            vk::ImageLayout::UNDEFINED
        } else {
            self.layout
        };
        let wrote = !self.write_stage.is_empty();
        let t = if u.writes || relayout {
            // Write after write / read (or a layout change, which writes):
            // wait for the last write and every read since. The last write
            // is in the source scope even when the contents are discarded:
            // two writes (a layout transition is one) must not reorder.
            let src_stage = self.write_stage | self.read_stage;
            let src_access = self.write_access;
            (!src_stage.is_empty() || relayout).then_some(Transition {
                src_stage,
                src_access,
                dst_stage: u.stage,
                dst_access: u.access,
                old_layout,
                new_layout,
            })
        } else if wrote
            && !(self.visible_stage.contains(u.stage) && self.visible_access.contains(u.access))
        {
            // Read after write not yet visible to this stage and access.
            Some(Transition {
                src_stage: self.write_stage,
                src_access: self.write_access,
                dst_stage: u.stage,
                dst_access: u.access,
                old_layout: self.layout,
                new_layout: self.layout,
            })
        } else {
            None
        };
        if u.writes {
            self.write_stage = u.stage;
            self.write_access = u.access
                & (vk::AccessFlags2::COLOR_ATTACHMENT_WRITE
                    | vk::AccessFlags2::DEPTH_STENCIL_ATTACHMENT_WRITE
                    | vk::AccessFlags2::SHADER_STORAGE_WRITE
                    | vk::AccessFlags2::TRANSFER_WRITE);
            // Not even the writing stage sees the write in a later command
            // without a barrier.
            self.visible_stage = vk::PipelineStageFlags2::NONE;
            self.visible_access = vk::AccessFlags2::NONE;
            self.read_stage = vk::PipelineStageFlags2::NONE;
        } else {
            if let Some(t) = &t {
                self.visible_stage |= t.dst_stage;
                self.visible_access |= t.dst_access;
            }
            if relayout {
                // A layout transition is a write: what it made visible is
                // exactly this use, and earlier readers are done.
                self.write_stage = u.stage;
                self.write_access = vk::AccessFlags2::NONE;
                self.visible_stage = u.stage;
                self.visible_access = u.access;
                self.read_stage = vk::PipelineStageFlags2::NONE;
            }
            self.read_stage |= u.stage;
        }
        if image {
            self.layout = new_layout;
        }
        t
    }
}

/// A resource's state cell: owned by the resource, so the state lives as
/// long as the resource does (across frames for persistent resources).
#[derive(Debug, Default)]
pub struct Tracked(Cell<SyncState>);

impl Tracked {
    pub fn get(&self) -> SyncState {
        self.0.get()
    }
    pub fn set(&self, s: SyncState) {
        self.0.set(s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use vk::PipelineStageFlags2 as S;

    #[test]
    fn read_after_write_waits_once_per_stage() {
        let mut s = SyncState::default();
        let w = s.advance(Access::StorageWrite(Stages::Compute), true, false);
        assert!(w.is_none(), "first write of a new buffer needs no barrier");
        let r = s
            .advance(Access::StorageRead(Stages::Fragment), false, false)
            .expect("read after write needs a barrier");
        let mut same = SyncState::default();
        same.advance(Access::StorageWrite(Stages::Compute), true, false);
        assert!(
            same.advance(Access::StorageRead(Stages::Compute), false, false)
                .is_some(),
            "a later dispatch of the writing stage needs a barrier too"
        );
        assert_eq!(r.src_stage, S::COMPUTE_SHADER);
        assert_eq!(r.dst_stage, S::FRAGMENT_SHADER);
        assert!(s
            .advance(Access::StorageRead(Stages::Fragment), false, false)
            .is_none());
        let h = s.advance(Access::HostRead, false, false).unwrap();
        assert_eq!(h.dst_stage, S::HOST);
        // Write after read waits for every reader.
        let w2 = s
            .advance(Access::StorageWrite(Stages::Compute), false, false)
            .unwrap();
        assert!(w2
            .src_stage
            .contains(S::FRAGMENT_SHADER | S::HOST | S::COMPUTE_SHADER));
    }

    #[test]
    fn images_change_layout() {
        let mut s = SyncState::default();
        let t = s.advance(Access::ColorAttachment, true, true).unwrap();
        assert_eq!(t.old_layout, vk::ImageLayout::UNDEFINED);
        assert_eq!(t.new_layout, vk::ImageLayout::GENERAL);
        let t = s.advance(Access::TransferSrc, false, true).unwrap();
        assert_eq!(t.old_layout, vk::ImageLayout::GENERAL);
        assert_eq!(t.new_layout, vk::ImageLayout::TRANSFER_SRC_OPTIMAL);
        assert_eq!(t.src_access, vk::AccessFlags2::COLOR_ATTACHMENT_WRITE);
        // Next frame: overwritten from scratch.
        let t = s.advance(Access::ColorAttachment, true, true).unwrap();
        assert_eq!(t.old_layout, vk::ImageLayout::UNDEFINED);
        assert!(t.src_stage.contains(S::ALL_TRANSFER));
    }
}
