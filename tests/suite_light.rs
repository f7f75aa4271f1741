//! GPU tests, first half: volume illumination, bricks and residency, the
//! frame graph, the tri-cubic and phase kernels. Every test takes a
//! validated lavapipe (or RTVG_DEVICE) context from a small pool and gives
//! it back when it checks out clean (`common::finish`: no validation
//! message, no live allocation), so pipelines are compiled once per
//! context, not once per test. Each module is one of the former test
//! binaries.

mod common;

mod bricks;
mod cubic;
mod frame_graph;
mod phase;
mod scatter;
