//! SPIR-V of every shader under `glsl/`, compiled by build.rs (shaderc).
include!(concat!(env!("OUT_DIR"), "/shaders.rs"));
