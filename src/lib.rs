//! rtvg: a Vulkan-native real-time volume renderer.
//!
//! Layers, lowest first (`src/layering_tests.rs` checks that no layer
//! names one above it): `gpu` (every Vulkan object, the only `unsafe`);
//! `volume` (voxels, readers, bricking), `tf` (transfer functions),
//! `geometry` (meshes) and `model` (the frame plan, camera, settings and
//! the optical models, shared by the GPU and the CPU); `residency` (the
//! brick pool, index texture and out of core); then beside each other
//! `render` (the frame's features on the GPU, over `residency`),
//! `reference` (the CPU renderer of the same optical model in f64) and
//! `scene` (the TOML scene file; it builds the model's values, never the
//! renderer's); `bench` and `cli` on top (the commands, in the library so
//! the tests run them in process). `output` writes PNG and EXR.

pub mod bench;
pub mod cli;
pub mod fuzzing;
pub mod geometry;
pub mod gpu;
pub mod model;
pub mod output;
pub mod reference;
pub mod render;
pub mod residency;
pub mod scene;
pub mod shaders;
pub mod tf;
pub mod volume;

#[cfg(test)]
mod layering_tests;
