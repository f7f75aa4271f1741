//! What one frame renders: the volume, its TF and value map, the camera,
//! the light, the settings and the meshes, by reference (the renderer and
//! the scene both speak of it; it lives here, below both).

use super::{Camera, Light, RenderSettings, ValueMap};
use crate::tf::TransferFunction;
use crate::volume::Volume;

/// What one frame renders.
pub struct Frame<'a> {
    pub volume: &'a Volume,
    pub tf: &'a TransferFunction,
    pub value_map: ValueMap,
    pub camera: &'a Camera,
    pub light: &'a Light,
    pub settings: &'a RenderSettings,
    /// Submit each pass separately and time it by wall clock (benchmarks).
    pub split_passes: bool,
    /// Opaque meshes in the volume (`None` or empty: no geometry pass).
    pub geometry: Option<&'a crate::geometry::Geometry>,
    /// Read the HDR compositing buffer (and with meshes the geometry ray
    /// parameters) back into `FrameOutput` (off: only the 8-bit image and
    /// the sample counts come back, as a viewer or VTK's timed frames do;
    /// `hdr` is then empty).
    pub readback_hdr: bool,
    /// Deferred isosurface frames: read the hit, normal and curvature
    /// images back into `FrameOutput::aov`. One-pass `iso` and `hybrid`
    /// frames: run the ray caster as the probe (the intersection pass,
    /// compute, with the frame's blend and shading) and read back its
    /// first hit and shading gradient. Ignored otherwise.
    pub readback_aov: bool,
}
