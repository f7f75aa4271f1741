//! GPU tests, second half: ray casting against the reference, meshes,
//! isosurfaces (one-pass, deferred, hybrid), illustrative styles, signed
//! distance fields, properties and robustness. Contexts come from a pool
//! as in `suite_light.rs` (`common::gpu`, `common::finish`).

mod common;

mod deferred;
mod geometry;
mod gpu;
mod hybrid;
mod illustrate;
mod property;
mod robustness;
mod sdf;
mod style_tf;
