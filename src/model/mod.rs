//! CPU definitions shared by the GPU passes, residency and the CPU
//! reference: the frame plan (`plan`: what a frame computes, as enums), the
//! frame and its settings (blend mode, value map, tone map), the camera,
//! the clip state, the shading and scattering models, phase functions,
//! curvature and illustrative styles, and the deep shadow map's layout. No
//! GPU types, so every layer above can use them without import cycles.

pub mod camera;
pub mod clip;
pub mod curvature;
pub mod dsm;
pub mod dsm_layout;
pub mod frame;
pub mod illustrate;
pub mod phase;
pub mod plan;
pub mod scatter;
pub mod settings;
pub mod shading;
pub mod tonemap;

pub use camera::Camera;
pub use clip::{ClipPlane, ClipState, MAX_CLIP_PLANES};
pub use frame::Frame;
pub use plan::{FramePlan, PassKind};
pub use settings::*;
pub use shading::Light;
