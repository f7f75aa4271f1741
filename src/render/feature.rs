//! Passes as features. Every part of a frame — the meshes' occluders, the
//! deep shadow map, the geometry pass, ray setup, the shadow volume, the
//! ray caster or half-angle slicing, the deferred pipeline, occlusion
//! culling, blend + tone map and readback — is one `Feature`. The renderer
//! keeps the features the frame plan wants (`FramePlan::passes`), in the
//! plan's order, creates the missing ones (`create`) and drops the rest;
//! then a frame is the same loop for all of them:
//!
//! 1. `prepare`: pipelines, images, uploads for this frame (in order; a
//!    feature reads what the others published on the board);
//! 2. `uniforms`: its part of the frame uniforms;
//! 3. `before_frame`: work that must finish before the frame's graph runs
//!    (the deep shadow map's build);
//! 4. `publish` then `record`: every feature puts the resources others
//!    read on the board, then each adds its passes to the frame graph.
//!
//! A caller's own passes (tests; later the viewer's overlays) are
//! features too (`Renderer::push_pass`), recorded after blend + tone map
//! and before readback; they only need `record`.
//!
//! To add a pass: a `PassKind` and its `wants` rule in `src/model/plan.rs`,
//! a struct implementing `Feature` beside its shaders, and its case in
//! `create` (docs/frame.md).

use super::tables::TfTables;
use super::{FrameIo, FramePlan, PassKind};
use crate::gpu::{Buffer, Gpu, GpuResult, Graph, Image, SetLayout};
use crate::model::Frame;
use crate::residency::{MemReport, Residency};
use std::any::Any;
use std::sync::Arc;

/// What a feature reads while it prepares.
pub struct Prepare<'p> {
    pub gpu: &'p Gpu,
    pub frame: &'p Frame<'p>,
    pub plan: &'p FramePlan,
    pub frame_layout: &'p Arc<SetLayout>,
    pub residency: &'p Residency,
    pub tables: &'p TfTables,
    /// This frame's slot and the number of slots (frames in flight).
    pub slot: usize,
    pub slots: usize,
    /// How deep shadow maps are built.
    pub dsm_build: super::dsm::BuildOptions,
    /// Out of core with culling: the bricks the occlusion queries test.
    pub candidates: Option<&'p [usize]>,
}

impl Prepare<'_> {
    /// The scattering model of a frame lit by it (the light features'
    /// frames; `FramePlan::light`).
    pub fn scattering(&self) -> &crate::model::scatter::Scattering {
        self.frame
            .settings
            .scatter_lit()
            .expect("a light feature in a frame without scattering")
    }
}

/// The resources features hand each other within one frame: each is set
/// by the feature that owns it (`publish`) and read by those after it.
#[derive(Clone, Copy, Default)]
pub struct Board<'a> {
    /// The TF, pre-integration and style tables (always).
    pub tables: Option<&'a TfTables>,
    /// Ray setup: the active bricks' boxes and their count.
    pub proxy_boxes: Option<(&'a Buffer, u32)>,
    /// The meshes as occluders of the light.
    pub occluders: Option<&'a super::light::Occluders>,
    /// What the ray caster reads the light's attenuation from: the shadow
    /// volume's index and pool, or the deep shadow map's index and nodes.
    pub light: Option<(&'a Buffer, &'a Buffer)>,
    /// The deep shadow map's index and nodes (meshes and deferred
    /// isosurfaces lit through it).
    pub dsm: Option<(&'a Buffer, &'a Buffer)>,
    /// The deferred pipeline's hit and normal images (the intersection
    /// pass writes them).
    pub hit: Option<(&'a Image, &'a Image)>,
}

impl<'a> Board<'a> {
    /// The TF table (the renderer puts the tables on every board).
    pub fn tf(&self) -> &'a Buffer {
        self.tables
            .and_then(|t| t.tf())
            .expect("the TF table is on the board")
    }
}

/// One feature of the frame.
pub trait Feature: Any {
    /// Brings pipelines and resources up to date for this frame.
    fn prepare(&mut self, _cx: &Prepare, _board: &Board) -> GpuResult<()> {
        Ok(())
    }
    /// Writes its part of the frame uniforms.
    fn uniforms(&self, _u: &mut super::uniforms::FrameUniforms) {}
    /// Work that finishes before the frame's graph is submitted (the frame
    /// uniforms and volume set are written by then).
    fn before_frame(&mut self, _cx: &Prepare, _io: &FrameIo, _board: &Board) -> GpuResult<()> {
        Ok(())
    }
    /// Puts the resources other features read on the board.
    fn publish<'a>(&'a self, _board: &mut Board<'a>) {}
    /// Adds its passes to the frame graph.
    fn record<'a>(
        &'a self,
        graph: &mut Graph<'a>,
        io: &FrameIo<'a>,
        board: &Board<'a>,
    ) -> GpuResult<()>;
    /// Device bytes it holds, by name.
    fn memory(&self) -> Vec<(String, u64)> {
        Vec::new()
    }
    /// Its part of the memory report.
    fn report(&self, _m: &mut MemReport) {}
    /// What it holds and made for the last frame, a line each, as `rtvg
    /// render` prints it (none for passes with nothing to say).
    fn describe(&self) -> Vec<String> {
        Vec::new()
    }
}

/// Creates the feature for `kind`.
pub fn create(
    kind: PassKind,
    gpu: &Gpu,
    frame_layout: &Arc<SetLayout>,
    residency: &Residency,
    slots: usize,
) -> GpuResult<Box<dyn Feature>> {
    let dtype = residency.source.dtype().gpu_code();
    let volume = residency.volume_layout();
    Ok(match kind {
        PassKind::Occluders => Box::new(super::light::MeshOccluders::default()),
        PassKind::DeepShadowMap => Box::new(super::dsm::DeepShadowMap::new(
            gpu,
            dtype,
            frame_layout,
            volume,
        )?),
        PassKind::Geometry => Box::new(super::geometry::GeometryPass::new(gpu, frame_layout)?),
        PassKind::RaySetup => Box::new(super::raysetup::RaySetup::new(gpu, frame_layout)?),
        PassKind::ShadowVolume => Box::new(super::light::ShadowVolume::new(
            gpu,
            dtype,
            frame_layout,
            volume,
        )?),
        PassKind::RayCast => Box::new(super::raycast::Raycast::new(dtype, frame_layout, volume)?),
        PassKind::HalfAngle => Box::new(super::halfangle::HalfAngle::new(
            gpu,
            dtype,
            frame_layout,
            volume,
        )?),
        PassKind::Deferred => Box::new(super::deferred::Deferred::new(
            gpu,
            dtype,
            frame_layout,
            volume,
        )?),
        PassKind::Occlusion => {
            Box::new(super::occlusion::Occlusion::new(gpu, frame_layout, slots)?)
        }
        PassKind::Post => Box::new(super::post::Post::new(gpu, frame_layout)?),
        PassKind::Readback => Box::new(super::readback::Readback),
    })
}

/// The board of `features` (all but the one being prepared, which holds
/// its own resources) over the tables.
pub fn board<'a>(
    tables: &'a TfTables,
    features: impl IntoIterator<Item = &'a (PassKind, Box<dyn Feature>)>,
) -> Board<'a> {
    let mut b = Board {
        tables: Some(tables),
        ..Board::default()
    };
    for (_, f) in features {
        f.publish(&mut b);
    }
    b
}

/// Calls `f` on each feature in turn, mutably, with the board of all the
/// others.
pub fn each(
    features: &mut [(PassKind, Box<dyn Feature>)],
    tables: &TfTables,
    mut f: impl FnMut(&mut dyn Feature, &Board) -> GpuResult<()>,
) -> GpuResult<()> {
    for i in 0..features.len() {
        let (before, rest) = features.split_at_mut(i);
        let (me, after) = rest.split_first_mut().expect("feature i exists");
        let board = board(tables, before.iter().chain(after.iter()));
        f(me.1.as_mut(), &board)?;
    }
    Ok(())
}

/// The feature of type `T` among `features`.
pub fn find<T: Feature>(features: &[(PassKind, Box<dyn Feature>)]) -> Option<&T> {
    features
        .iter()
        .find_map(|(_, f)| (f.as_ref() as &dyn Any).downcast_ref::<T>())
}
