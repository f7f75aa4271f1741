//! Everything about a frame except the volume, the TF and the camera:
//! blend mode, shading, steps, tone mapping, value map, and the helpers
//! that turn them into world units. Shared by the GPU passes, residency
//! (classification) and the CPU reference.

use super::{Camera, ClipState, Light};
use crate::volume::Volume;
use glam::DVec3;

/// How samples along a ray are combined.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum BlendMode {
    /// Front-to-back emission-absorption compositing.
    Dvr,
    /// Maximum intensity projection (the TF colours the maximum).
    Mip,
    /// The first crossing of `iso_value` along the ray, refined by
    /// bisection, opaque, coloured by the TF's colour at the iso value.
    Iso,
    /// Hybrid ray casting (lecture: "Hybrid Ray-Casting"): every crossing
    /// of one of `isosurfaces` along the ray is a surface, refined by
    /// bisection, shaded (with `shading`) in its colour and composited with
    /// its opacity; behind the first crossing the volume is composited by
    /// unshaded DVR with the TF, its transmittance starting at what the
    /// surfaces left (1 - iso opacity after one surface). In front of the
    /// first crossing only surfaces count.
    Hybrid,
}

/// One isosurface of `BlendMode::Hybrid`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Isosurface {
    /// Data value (after the value map).
    pub value: f64,
    /// Opacity of one crossing, in [0, 1].
    pub opacity: f64,
    /// Linear RGB; `None`: the TF's colour at `value`.
    pub color: Option<[f64; 3]>,
}

impl Isosurface {
    /// The rules for one surface: a finite value, opacity in [0, 1], colour
    /// finite within [0, 1e6] (the TF tables' rule).
    pub fn validate(&self) -> Result<(), String> {
        if !self.value.is_finite() {
            return Err(format!("value {} must be finite", self.value));
        }
        if !(0.0..=1.0).contains(&self.opacity) {
            return Err(format!("opacity {} must be within [0, 1]", self.opacity));
        }
        if let Some(c) = self.color {
            if c.iter()
                .any(|x| !(x.is_finite() && (0.0..=1e6).contains(x)))
            {
                return Err(format!("color {c:?} must be finite, within [0, 1e6]"));
            }
        }
        Ok(())
    }
}

/// Most isosurfaces in one hybrid frame (the frame uniforms hold four).
pub const MAX_ISOSURFACES: usize = 4;

/// Which shader stage runs the ray caster. Measured on lavapipe (2 cores,
/// bonsai 256^3 u8 at 512x512, step 0.5, unshaded; see the comment at
/// `RaycastStage::default`): the faster one is the default.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum RaycastStage {
    /// A compute shader in 8x8 tiles writing the compositing buffer as a storage image.
    Compute,
    /// A fragment shader on a full-screen triangle writing it as a colour attachment.
    Fragment,
}

/// Where the isosurface mode (`BlendMode::Iso`) shades its hit.
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, Hash, serde::Deserialize, serde::Serialize,
)]
#[serde(rename_all = "lowercase")]
pub enum IsoShading {
    /// In the ray caster, with central-difference gradients of the
    /// trilinear field (one pass).
    #[default]
    March,
    /// The lecture's deferred pipeline, three passes: the ray caster
    /// writes an intersection image (refined hit position, side); a
    /// full-screen pass evaluates gradient and Hessian of the tri-cubic
    /// B-spline there and the principal curvatures and directions; a
    /// full-screen pass shades from those images.
    Deferred,
}

/// Which reconstruction's level set the isosurface modes (`BlendMode::Iso`,
/// `BlendMode::Hybrid`) hit.
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, Hash, serde::Deserialize, serde::Serialize,
)]
#[serde(rename_all = "kebab-case")]
pub enum IsoReconstruction {
    /// The trilinear field's: the march's bracket refined by bisection and
    /// a secant step (error against a smooth field's surface at most
    /// |f''| / 8 voxel^2 per axis: 1.3e-2 voxel on a sphere of radius 19).
    Trilinear,
    /// The tri-cubic Catmull-Rom interpolant's (`src/volume/cubic.rs`):
    /// the trilinear hit polished by three Newton steps along the ray (on
    /// the head CT's bone two left 8.5e-4 voxel to the converged hit at
    /// the 99th percentile, three 4.3e-5), 64 taps each from the hit's
    /// brick (needs the 2-voxel apron). Third
    /// order: error at most 0.016 |f'''| voxel^3 per axis (1.6e-4 voxel on
    /// the same sphere).
    #[default]
    CatmullRom,
}

impl IsoReconstruction {
    /// Newton steps polishing a trilinear hit onto this level set.
    pub fn polish_steps(self) -> u32 {
        match self {
            IsoReconstruction::Trilinear => 0,
            IsoReconstruction::CatmullRom => 3,
        }
    }
}

/// Where shading gets its gradients.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Gradients {
    /// Central differences precomputed per voxel (one shared-exponent word) in a second pool
    /// and filtered trilinearly: one extra fetch group per sample instead
    /// of six trilinear samples; costs 4 bytes per voxel of the budget.
    Precomputed,
    /// Six extra trilinear samples per shaded sample; no extra memory.
    OnTheFly,
}

/// Tone-map operator applied to the HDR image before 8-bit output.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum ToneMap {
    Clamp,
    Reinhard,
    Aces,
}

impl ToneMap {
    pub(crate) fn code(self) -> f32 {
        match self {
            ToneMap::Clamp => 0.0,
            ToneMap::Reinhard => 1.0,
            ToneMap::Aces => 2.0,
        }
    }
}

/// Everything about a frame except the volume, the TF and the camera.
#[derive(Clone, Debug, PartialEq)]
pub struct RenderSettings {
    pub width: u32,
    pub height: u32,
    /// Sample distance in voxels (of the smallest spacing).
    pub step: f64,
    pub blend: BlendMode,
    pub shading: bool,
    pub preintegrated: bool,
    pub jitter: bool,
    /// Rays stop once their accumulated alpha reaches this.
    pub early_termination: f64,
    pub background: [f64; 4],
    pub exposure: f64,
    pub tonemap: ToneMap,
    /// World length the TF opacities refer to; `None` = smallest spacing.
    pub opacity_unit: Option<f64>,
    /// Seeds the jitter pattern (the bench varies it per frame).
    pub frame_index: u32,
    /// Entries of the 1D TF table.
    pub tf_size: usize,
    /// Side of the pre-integrated table.
    pub preint_size: usize,
    /// Shader stage of the ray caster.
    pub raycast_stage: RaycastStage,
    /// Out-of-core level bias in levels (negative: finer than one voxel per
    /// pixel; -64 asks for full resolution everywhere).
    pub lod_bias: f64,
    /// Gradient source for shading.
    pub gradients: Gradients,
    /// Out of core: test brick boxes against this frame's opaque depth with
    /// occlusion queries; hidden bricks are not requested and are evicted first.
    pub occlusion_culling: bool,
    /// Empty-space skipping (TF classification of bricks and cells). Off:
    /// the plain bounding-box ray caster, every sample taken.
    pub skipping: bool,
    /// Isosurface value in data units (`BlendMode::Iso`).
    pub iso_value: f64,
    /// Bisection steps refining an isosurface hit.
    pub iso_refine: u32,
    /// Isosurface modes: adaptive sampling between two samples where the
    /// field's slope bound (each cell's value range per voxel) lets it
    /// reach a surface although both samples lie on one side (a thin shell,
    /// a grazing ray): such intervals are halved down to this length in
    /// voxels (of the smallest spacing). 0: off (point sampling only).
    pub iso_min_step: f64,
    /// The surfaces of `BlendMode::Hybrid`, 1 to `MAX_ISOSURFACES`.
    pub isosurfaces: Vec<Isosurface>,
    /// Where `BlendMode::Iso` shades its hit.
    pub iso_shading: IsoShading,
    /// Which reconstruction's level set the isosurface modes hit.
    pub iso_reconstruction: IsoReconstruction,
    /// Illustrative styles of the deferred isosurface's shading pass
    /// (`[style]`; needs `iso_shading = "deferred"`).
    pub style: crate::model::illustrate::Style,
    /// The volume is a signed distance field (`[volume] sdf = true`): the
    /// isosurface mode sphere-traces it, each step max(h, |f - iso| / L)
    /// with L the trilinear field's slope bound along the ray (the largest
    /// difference of two adjacent voxels, per voxel edge), h =
    /// `iso_min_step` (`step` where that is 0).
    pub sphere_tracing: bool,
    /// Clip planes and crop box.
    pub clip: ClipState,
    /// Volume illumination (`[scattering]`, src/model/scatter.rs): DVR
    /// samples lit by lights through a phase function instead of
    /// Blinn-Phong; `None`: the emission-absorption model.
    pub scattering: Option<crate::model::scatter::Scattering>,
}

impl Default for RenderSettings {
    fn default() -> Self {
        RenderSettings {
            width: 512,
            height: 512,
            step: 0.5,
            blend: BlendMode::Dvr,
            shading: true,
            preintegrated: false,
            jitter: true,
            early_termination: 0.99,
            background: [0.0, 0.0, 0.0, 1.0],
            exposure: 1.0,
            tonemap: ToneMap::Clamp,
            opacity_unit: None,
            frame_index: 0,
            tf_size: 4096,
            preint_size: 256,
            raycast_stage: RaycastStage::default(),
            lod_bias: 0.0,
            gradients: Gradients::Precomputed,
            occlusion_culling: true,
            skipping: true,
            iso_value: 0.5,
            iso_refine: 10,
            iso_min_step: 0.125,
            isosurfaces: Vec::new(),
            iso_shading: IsoShading::March,
            iso_reconstruction: IsoReconstruction::CatmullRom,
            style: Default::default(),
            sphere_tracing: false,
            clip: ClipState::default(),
            scattering: None,
        }
    }
}

/// The mapping of stored voxel values to the TF's data values
/// (physical = slope * stored + intercept, e.g. DICOM rescale to HU).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ValueMap {
    pub slope: f64,
    pub intercept: f64,
}

/// Which side of a lit isosurface is solid (casts shadows): the side the
/// volume's eight corner voxels are not on, mostly (a CT's bone lies above
/// its iso value, a signed distance field's inside below); true: values
/// >= iso.
pub fn iso_solid_above(volume: &Volume, vm: ValueMap, iso: f64) -> bool {
    let [nx, ny, nz] = volume.dims;
    let mut below = 0;
    for c in 0..8 {
        let (i, j, k) = (
            if c & 1 == 0 { 0 } else { nx - 1 },
            if c & 2 == 0 { 0 } else { ny - 1 },
            if c & 4 == 0 { 0 } else { nz - 1 },
        );
        if vm.slope * volume.voxel(i, j, k) + vm.intercept < iso {
            below += 1;
        }
    }
    below >= 4
}

impl Default for ValueMap {
    fn default() -> Self {
        ValueMap {
            slope: 1.0,
            intercept: 0.0,
        }
    }
}

impl RenderSettings {
    /// The scattering model where it lights this frame: DVR samples, or
    /// (`iso_lit`) a one-pass isosurface through deep shadow maps.
    pub fn scatter_lit(&self) -> Option<&crate::model::scatter::Scattering> {
        self.scattering
            .as_ref()
            .filter(|_| self.blend == BlendMode::Dvr || self.iso_lit() || self.hybrid_lit())
    }

    /// Hybrid frames lit through deep shadow maps: DVR samples scatter the
    /// lights as in DVR frames, each surface is lit as the lit isosurface
    /// (`iso_lit`) times its opacity, and the light's rays take the TF's
    /// medium plus -ln(1 - opacity) at each surface they cross.
    pub fn hybrid_lit(&self) -> bool {
        self.blend == BlendMode::Hybrid && self.meshes_lit()
    }

    /// An isosurface lit by the scattering model's lights through deep
    /// shadow maps (`[scattering] shadows = "deep"` in the isosurface
    /// mode; one-pass, or deferred with the curvature pass's normal): Blinn-Phong per light source with the `[light]` table's
    /// coefficients, each light's diffuse and specular terms times its
    /// transmittance from the map at the hit (offset by `iso_shadow_bias`
    /// along the normal), the `[light]` ambient term unshadowed; the map
    /// holds the solid (the side `iso_solid_above` picks) as an opaque
    /// medium.
    pub fn iso_lit(&self) -> bool {
        self.blend == BlendMode::Iso
            && matches!(
                self.scattering.as_ref().map(|sc| sc.shadows),
                Some(crate::model::scatter::Shadows::Deep { .. })
            )
    }

    /// Meshes lit by the scattering model's lights, receiving the
    /// volume's shadows and each other's (frames lit through deep shadow
    /// maps; `glsl/geometry/mesh.frag` LIT): Blinn-Phong per light with
    /// the mesh's material, each light's diffuse and specular terms times
    /// its transmittance at the hit offset by `iso_shadow_bias` along the
    /// normal toward the viewer; the `[light]` ambient term unshadowed.
    pub fn meshes_lit(&self) -> bool {
        matches!(
            self.scattering.as_ref().map(|sc| sc.shadows),
            Some(crate::model::scatter::Shadows::Deep { .. })
        )
    }

    /// The normal offset of an isosurface hit's shadow lookup (world):
    /// 1.5 times the larger of the light step and the map's texel bound
    /// (the box's diagonal over the resolution), so a surface does not
    /// shadow itself where neighbouring texels' rays enter it earlier.
    pub fn iso_shadow_bias(&self, volume: &Volume) -> f64 {
        match self.scattering.as_ref().map(|sc| sc.shadows) {
            Some(crate::model::scatter::Shadows::Deep {
                resolution, step, ..
            }) => {
                1.5 * (step * min_spacing(volume)).max(volume.extent().length() / resolution as f64)
            }
            _ => 0.0,
        }
    }

    pub fn step_world(&self, volume: &Volume) -> f64 {
        self.step * min_spacing(volume)
    }
    pub fn unit(&self, volume: &Volume) -> f64 {
        self.opacity_unit.unwrap_or_else(|| min_spacing(volume))
    }
    pub fn validate(&self) -> Result<(), String> {
        if self.width == 0 || self.height == 0 || self.width > 16384 || self.height > 16384 {
            return Err(format!(
                "image size {}x{} must be within 1..=16384",
                self.width, self.height
            ));
        }
        if !(self.step > 0.0 && self.step.is_finite() && self.step >= 1e-3) {
            return Err(format!(
                "step {} must be a finite number >= 0.001 voxels",
                self.step
            ));
        }
        if !(self.early_termination > 0.0 && self.early_termination <= 1.0) {
            return Err(format!(
                "early_termination {} must be in (0, 1]",
                self.early_termination
            ));
        }
        if !(self.exposure.is_finite() && self.exposure > 0.0) {
            return Err(format!("exposure {} must be positive", self.exposure));
        }
        if let Some(u) = self.opacity_unit {
            if !(u > 0.0 && u.is_finite()) {
                return Err(format!("opacity_unit {u} must be positive"));
            }
        }
        if self.tf_size < 2 || self.preint_size < 2 {
            return Err("table sizes must be at least 2".into());
        }
        if !self.iso_value.is_finite() {
            return Err(format!("iso_value {} must be finite", self.iso_value));
        }
        let volume_blend = matches!(self.blend, BlendMode::Dvr | BlendMode::Hybrid);
        if let (Some(key), false) = (self.style.volume_only(), volume_blend) {
            return Err(format!("[style] {key} needs blend = \"dvr\" or \"hybrid\""));
        }
        let deferred = self.blend == BlendMode::Iso && self.iso_shading == IsoShading::Deferred;
        if (self.style.deferred_only() || (self.style.sphere_map.is_some() && !volume_blend))
            && !deferred
        {
            return Err(
                "[style] needs blend = \"iso\" with iso_shading = \"deferred\" (the styles read the curvature pass's images)"
                    .to_string(),
            );
        }
        if self.iso_refine > 40 {
            return Err(format!("iso_refine {} must be at most 40", self.iso_refine));
        }
        if !(self.iso_min_step >= 0.0 && self.iso_min_step.is_finite()) {
            return Err(format!(
                "iso_min_step {} must be finite and >= 0 (0: no adaptive sampling)",
                self.iso_min_step
            ));
        }
        if self.isosurfaces.len() > MAX_ISOSURFACES {
            return Err(format!(
                "isosurface: {} surfaces, at most {MAX_ISOSURFACES}",
                self.isosurfaces.len()
            ));
        }
        if self.blend == BlendMode::Hybrid && self.isosurfaces.is_empty() {
            return Err("isosurface: blend = \"hybrid\" needs at least one [[isosurface]]".into());
        }
        for (k, i) in self.isosurfaces.iter().enumerate() {
            i.validate()
                .map_err(|e| format!("isosurface {}: {e}", k + 1))?;
        }
        self.clip.validate()
    }
}

pub fn min_spacing(v: &Volume) -> f64 {
    v.spacing.iter().cloned().fold(f64::INFINITY, f64::min)
}

/// Farthest camera, in voxels of the smallest spacing from the volume's
/// centre. The GPU's rays start from their crossing of a plane through the
/// volume (`Camera::ray_anchor`, glsl/include/pixel_ray.glsl) and faces are
/// ordered by their exact ray parameters for far cameras
/// (`RaySetup::exact_order`), so no f32 quantity near the volume carries
/// the eye distance D's rounding; what remains is the f64 camera basis and
/// anchor, D 2^-53, 2^-13 voxel at this limit. Measured (48^3
/// Marschner-Lobb, bricks of 8, tests/robustness.rs): GPU against the
/// reference RMSE 9e-8 at 4.8e4 voxels away, 2.6e-7 at 4.8e6 (1e5
/// extents), 3.1e-7 at 4.8e10, 7.6e-6 at 4.8e12, 1.9e-2 at 4.8e15 (where
/// the f64 reference itself has lost 0.5 voxel). Beyond the limit rtvg
/// refuses the camera instead of rendering a wrong image.
pub const MAX_CAMERA_DISTANCE_VOXELS: f64 = (1u64 << 40) as f64;

/// Checks that `camera` is within `MAX_CAMERA_DISTANCE_VOXELS`.
/// A step (voxels of the smallest spacing) no longer than the volume's
/// diagonal: a longer one places a ray's first sample, half a step in,
/// past the volume (a blank frame where the reference, integrating the
/// continuous model, shows the volume).
pub fn check_step_fits(step: f64, v: &Volume) -> Result<(), String> {
    let diagonal = v.extent().length() / min_spacing(v);
    if step > diagonal {
        return Err(format!(
            "{step} voxels is longer than the volume's diagonal ({diagonal:.1} voxels): no ray would take a sample inside it"
        ));
    }
    Ok(())
}

/// A volume whose own extent, in voxels of its smallest spacing, reaches
/// past the camera's range (half its diagonal beyond 2^40): no camera can
/// resolve it, whatever its position; the spacing is the cause.
pub fn check_volume_extent(v: &Volume) -> Result<(), String> {
    let h = min_spacing(v);
    let half = 0.5 * v.extent().length() / h;
    if half > MAX_CAMERA_DISTANCE_VOXELS {
        return Err(format!(
            "the volume spans {:.3e} voxels of its smallest spacing ({h:e}; spacing {:?}): its far side lies beyond the {MAX_CAMERA_DISTANCE_VOXELS:.3e} (2^40) voxels within which ray positions resolve 1/8192 voxel from any camera; the spacing is extreme or its axes too unequal (check the file's spacing, or resample)",
            2.0 * half,
            v.spacing
        ));
    }
    Ok(())
}

pub fn check_camera_precision(camera: &Camera, v: &Volume) -> Result<(), String> {
    let centre = 0.5 * (v.box_min() + v.box_max());
    let d = (camera.eye - centre).length() / min_spacing(v);
    if d > MAX_CAMERA_DISTANCE_VOXELS {
        return Err(format!(
            "the camera is {d:.3e} voxels from the volume's centre, farther than the {MAX_CAMERA_DISTANCE_VOXELS:.3e} (2^40) within which its f64 position resolves the volume to 1/8192 voxel; move it closer and narrow the field of view instead"
        ));
    }
    Ok(())
}

/// Light direction toward the light for a camera (headlight when unset).
pub fn light_direction(light: &Light, camera: &Camera) -> DVec3 {
    light
        .direction
        .map(|d| d.normalize())
        .unwrap_or_else(|| -camera.basis().2)
}

/// Zero-gradient threshold: a gradient below 1e-6 of the value range per
/// voxel has no meaningful direction (f32 differences of equal values are
/// exactly zero; rounding noise of large values stays below this).
pub fn gradient_eps(v: &Volume) -> f64 {
    let r = (v.range.1 - v.range.0)
        .abs()
        .max(v.range.1.abs())
        .max(1e-30);
    1e-6 * r / min_spacing(v)
}

impl Default for RaycastStage {
    /// Fragment: on lavapipe (2 cores, bonsai 256^3 u8 bricked 32^3 with
    /// empty-space skipping, 512x512, step 0.5, unshaded, 31.8 M samples)
    /// the fragment stage took 485 / 485 ms per frame against 639 / 622 ms
    /// for the 8x8 compute shader (alternating runs), 1.3x faster; the
    /// project's lavapipe notes measured the same order without bricking
    /// (374 vs 423 ms). Both stages share glsl/include/raycast.glsl.
    fn default() -> Self {
        RaycastStage::Fragment
    }
}
