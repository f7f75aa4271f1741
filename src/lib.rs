//! rtvg: a Vulkan-native real-time volume renderer.
//!
//! Modules follow the frame's data flow: `volume` (CPU data and readers) ->
//! `tf` (transfer functions) -> `render` (ray setup, ray casting, tone
//! mapping on the GPU through `gpu`) -> `output` (PNG/EXR). `reference` is
//! the CPU renderer of the same optical model in f64, used by tests and
//! `rtvg bench` for error; `scene` is the TOML scene format.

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
