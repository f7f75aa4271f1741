//! The specialization constants of every shader: one id per name, shared
//! by Rust and GLSL. build.rs includes this file (`#[path]`) and defines
//! `SPEC_NAME` to its id for every module (`layout(constant_id =
//! SPEC_DTYPE) const uint DTYPE = 0;`), records each module's constants
//! (name, id) in `shaders::INTERFACES`, and a test checks every module
//! against this table by name, as it does the bindings. Rust sets them
//! as `(spec_ids::DTYPE, value)`. The values of the mode constants
//! (`BLEND_*`, `SCATTER_*`) come from here too: build.rs defines each as a
//! GLSL `uint` (`SCATTER == SCATTER_DEEP`). Plain std: no crate.

macro_rules! spec_ids {
    ($($(#[doc = $doc:literal])* $name:ident = $id:literal,)*) => {
        $($(#[doc = $doc])* pub const $name: u32 = $id;)*
        /// Every constant: (GLSL name, id).
        pub const ALL: &[(&str, u32)] = &[$((stringify!($name), $id)),*];
    };
}

spec_ids! {
    /// The volume's voxel type: 0 u8, 1 u16, 2 i16, 3 f32.
    DTYPE = 0,
    /// The ray caster's blend: 0 DVR, 1 MIP, 2 iso, 3 hybrid.
    BLEND = 1,
    /// Blinn-Phong shading of the samples.
    SHADING = 2,
    /// Interleaved-sampling ray start offsets.
    JITTER = 4,
    /// The ray caster writes the bricks' desired levels (out of core).
    FEEDBACK = 5,
    /// Corner-packed brick slots.
    PACKED = 6,
    /// The deferred intersection pass runs as the one-pass probe.
    PROBE = 7,
    /// Style transfer functions.
    STYLE = 8,
    /// Volume illumination: 0 off, 1 unattenuated, 2 shadow volume, 4 deep
    /// shadow map (glsl/include/scatter.glsl).
    SCATTER = 9,
    /// Half-angle slicing: the multiple-scattering approximation.
    MULTIPLE = 10,
    /// Half-angle slicing: surface shading on the TF's range.
    SURFACE = 11,
    /// The scene's meshes shadow the volume (light passes and the ray
    /// caster's shadow lookups).
    MESH = 12,
    /// Ray setup: which faces of the proxy geometry (0 front, 1 back).
    FACE = 13,
    /// Curvature flow: start from the noise.
    RESET = 14,
    /// `rtvg bench-storage`: 0 storage buffer, 1 sampled image.
    STORAGE = 15,
    /// `rtvg bench-cubic`: the construction.
    VARIANT = 16,
}

macro_rules! mode_values {
    ($($(#[doc = $doc:literal])* $name:ident = $v:literal,)*) => {
        $($(#[doc = $doc])* pub const $name: u32 = $v;)*
        /// Every mode value: (GLSL name, value).
        pub const VALUES: &[(&str, u32)] = &[$((stringify!($name), $v)),*];
    };
}

mode_values! {
    /// `BLEND`: emission-absorption compositing.
    BLEND_DVR = 0,
    /// `BLEND`: maximum intensity projection.
    BLEND_MIP = 1,
    /// `BLEND`: the first isosurface hit.
    BLEND_ISO = 2,
    /// `BLEND`: isosurfaces with DVR behind them.
    BLEND_HYBRID = 3,
    /// `SCATTER`: no volume illumination.
    SCATTER_OFF = 0,
    /// `SCATTER`: every light unattenuated.
    SCATTER_UNSHADOWED = 1,
    /// `SCATTER`: through the shadow volume.
    SCATTER_SHADOW_VOLUME = 2,
    /// `SCATTER`: half-angle slicing (its own passes; the ray caster does
    /// not run).
    SCATTER_HALF_ANGLE = 3,
    /// `SCATTER`: through deep shadow maps.
    SCATTER_DEEP = 4,
}
