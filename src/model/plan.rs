//! The frame plan: every decision about what a frame computes, made once
//! from its settings and scene, as enums. The GPU renderer keeps the
//! passes the plan lists (in its order) and derives its pipeline keys from
//! it; the CPU reference, `rtvg bench`, `rtvg mem` and the CLI read the
//! same value. An invalid combination is an error here, from
//! `FramePlan::new`, and nowhere else.
//!
//! Two facts only the renderer knows once the volume is classified — the
//! brick pool's form and whether the volume is out of core — are set by
//! `FramePlan::place`; until then the plan says in core, one buffer.

use super::scatter::{Scattering, Shadows};
use super::settings::{BlendMode, Gradients, IsoReconstruction, IsoShading, RenderSettings};
use super::Frame;

/// What the ray caster computes along each ray.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum RayCast {
    /// Emission-absorption compositing ("Direct Volume Rendering").
    Dvr { opacity: Opacity },
    /// Maximum intensity projection.
    Mip,
    /// The first crossing of one isosurface.
    Iso(IsoPlan),
    /// Every crossing of up to four semi-transparent isosurfaces, DVR
    /// behind the first ("Hybrid Ray-Casting").
    Hybrid { surfaces: usize },
}

/// How DVR integrates a segment's opacity.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Opacity {
    /// The TF table at each sample, corrected to the step.
    PerSample,
    /// The pre-integrated table of (front, back) values.
    PreIntegrated,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct IsoPlan {
    pub path: IsoPath,
    pub march: IsoMarch,
    pub reconstruction: IsoReconstruction,
}

/// Where an isosurface hit is shaded.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum IsoPath {
    /// In the ray caster (one pass).
    OnePass,
    /// The deferred pipeline: intersection, curvature and shading passes.
    Deferred,
}

/// How the isosurface modes find a crossing.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum IsoMarch {
    /// Point samples at the step.
    Sampled,
    /// Point samples, intervals the slope bound admits halved down to
    /// `iso_min_step`.
    Adaptive,
    /// Sphere tracing of a signed distance field.
    SphereTraced,
}

/// How samples (or surfaces) are lit.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Light {
    /// Emission and absorption only (or MIP's colour).
    Unlit,
    /// Blinn-Phong from the gradient, one `[light]`.
    BlinnPhong,
    /// The scattering model's lights through a phase function.
    Scattering(ScatterPlan),
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct ScatterPlan {
    pub shadows: ShadowMethod,
    /// Samples in the TF range `[scattering] surface` are shaded as
    /// surfaces (they need gradients).
    pub surface: bool,
    /// The isosurfaces (iso or hybrid) are lit by the lights through the
    /// deep shadow map.
    pub lit_surfaces: bool,
}

/// How the light reaching a sample is attenuated.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ShadowMethod {
    /// Not at all: every light arrives unattenuated.
    None,
    /// A shadow volume of optical depths per light.
    ShadowVolume,
    /// Half-angle slicing (its own passes replace the ray caster).
    HalfAngle,
    /// Deep shadow maps, built before the frame.
    DeepShadowMap,
}

impl ShadowMethod {
    /// The volume attenuates the light (and so do meshes).
    pub fn shadowed(self) -> bool {
        self != ShadowMethod::None
    }
}

/// Where the ray caster's gradients come from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum GradientSource {
    /// No sample needs a gradient.
    None,
    /// The precomputed gradient pool.
    Pool,
    /// Central differences of six trilinear samples.
    OnTheFly,
}

/// Which illustrative styles run, and where.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum StylePath {
    None,
    /// A style TF (or one lit sphere map) colours DVR samples and hybrid
    /// surfaces in the ray caster.
    VolumeTf,
    /// Curvature styles, tone shading, contours or flow in the deferred
    /// isosurface's shading pass.
    DeferredIso,
}

/// What the scene's meshes do.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Meshes {
    None,
    /// Opaque, Blinn-Phong lit, ending rays (geometry pass).
    Opaque,
    /// Also occluding the light of a lit volume (shadow volume or
    /// half-angle slicing).
    Occluding,
    /// Lit by the scattering lights, receiving and casting deep shadows.
    Lit,
}

/// Where the volume lives.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Residence {
    /// Every brick resident.
    InCore,
    /// Levels chosen by feedback; hidden bricks found by occlusion queries
    /// when `culling`.
    OutOfCore { culling: bool },
}

/// The brick pool's form.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct PoolForm {
    /// Storage buffers the pool spans (1..=4); past one, the shaders read
    /// the others through device addresses (`POOL_SPLIT`).
    pub buffers: u8,
    /// Corner-packed slots (integer volumes).
    pub packed: bool,
}

impl PoolForm {
    pub fn split(self) -> bool {
        self.buffers > 1
    }
}

/// One feature of the frame, in the order the frame runs them.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum PassKind {
    /// The meshes' bounding volume hierarchy for shadow rays (no pass of
    /// its own; used by the light passes).
    Occluders,
    /// Deep shadow maps (built before the frame when stale).
    DeepShadowMap,
    Geometry,
    RaySetup,
    ShadowVolume,
    RayCast,
    HalfAngle,
    Deferred,
    Occlusion,
    Post,
    Readback,
}

/// Every decision of one frame.
#[derive(Clone, Debug, PartialEq)]
pub struct FramePlan {
    pub cast: RayCast,
    pub light: Light,
    /// The ray caster shades samples or hits from gradients (Blinn-Phong,
    /// lit surfaces, surface shading); the deferred pipeline's own
    /// shading pass is not counted.
    pub ray_shading: bool,
    pub gradients: GradientSource,
    pub style: StylePath,
    pub meshes: Meshes,
    /// Clip planes or a crop box bound the volume.
    pub clipped: bool,
    /// Empty-space skipping (brick and cell classification).
    pub skipping: bool,
    pub jitter: bool,
    /// A one-pass iso or hybrid frame runs its ray caster as the probe
    /// (the intersection pass with its own blend and shading) to read the
    /// first hit and its gradient back.
    pub probe: bool,
    /// The deferred isosurface pipeline's targets are read back.
    pub read_aov: bool,
    /// Apron voxels the bricks need (1: trilinear only; 2: central
    /// differences on the fly, the tri-cubic filter, Catmull-Rom hits).
    pub apron: usize,
    pub residence: Residence,
    pub pool: PoolForm,
}

impl FramePlan {
    /// The plan of frame `f`: its settings validated, then every decision.
    pub fn new(f: &Frame) -> Result<FramePlan, String> {
        let s = f.settings;
        s.validate()?;
        super::check_camera_precision(f.camera, f.volume)?;
        let meshes = f.geometry.is_some_and(|g| !g.is_empty());
        Ok(Self::of(s, meshes, f.readback_aov))
    }

    /// The plan of settings `s` (validated by the caller), with or without
    /// meshes, reading the AOVs back or not.
    pub fn of(s: &RenderSettings, meshes: bool, readback_aov: bool) -> FramePlan {
        let scatter = s.scatter_lit();
        let deferred = s.blend == BlendMode::Iso && s.iso_shading == IsoShading::Deferred;
        let lit_surfaces = s.iso_lit() || s.hybrid_lit();
        let shadows = scatter.map(|sc| match sc.shadows {
            Shadows::None => ShadowMethod::None,
            Shadows::Volume { .. } => ShadowMethod::ShadowVolume,
            Shadows::HalfAngle { .. } => ShadowMethod::HalfAngle,
            Shadows::Deep { .. } => ShadowMethod::DeepShadowMap,
        });
        let light = match (scatter, shadows) {
            (Some(sc), Some(shadows)) => Light::Scattering(ScatterPlan {
                shadows,
                surface: sc.surface.is_some(),
                lit_surfaces,
            }),
            _ if s.shading && s.blend != BlendMode::Mip => Light::BlinnPhong,
            _ => Light::Unlit,
        };
        let ray_shading = Self::ray_shading(s, scatter, deferred, lit_surfaces);
        let volume_blend = matches!(s.blend, BlendMode::Dvr | BlendMode::Hybrid);
        let style = if volume_blend && s.style.volume_style_parts().is_some() && scatter.is_none() {
            StylePath::VolumeTf
        } else if deferred && !s.style.is_plain() {
            StylePath::DeferredIso
        } else {
            StylePath::None
        };
        let gradients = match (ray_shading || style == StylePath::VolumeTf, s.gradients) {
            (false, _) => GradientSource::None,
            (true, Gradients::Precomputed) => GradientSource::Pool,
            (true, Gradients::OnTheFly) => GradientSource::OnTheFly,
        };
        let cast = match s.blend {
            BlendMode::Dvr => RayCast::Dvr {
                opacity: if s.preintegrated && style == StylePath::None && scatter.is_none() {
                    Opacity::PreIntegrated
                } else {
                    Opacity::PerSample
                },
            },
            BlendMode::Mip => RayCast::Mip,
            BlendMode::Iso => RayCast::Iso(IsoPlan {
                path: if deferred {
                    IsoPath::Deferred
                } else {
                    IsoPath::OnePass
                },
                march: if s.sphere_tracing {
                    IsoMarch::SphereTraced
                } else if s.iso_min_step > 0.0 {
                    IsoMarch::Adaptive
                } else {
                    IsoMarch::Sampled
                },
                reconstruction: s.iso_reconstruction,
            }),
            BlendMode::Hybrid => RayCast::Hybrid {
                surfaces: s.isosurfaces.len(),
            },
        };
        let meshes = match (meshes, shadows) {
            (false, _) => Meshes::None,
            (true, Some(ShadowMethod::DeepShadowMap)) => Meshes::Lit,
            (true, Some(m)) if m.shadowed() => Meshes::Occluding,
            (true, _) => Meshes::Opaque,
        };
        let probe =
            readback_aov && !deferred && matches!(s.blend, BlendMode::Iso | BlendMode::Hybrid);
        let polished = matches!(s.blend, BlendMode::Iso | BlendMode::Hybrid)
            && s.iso_reconstruction.polish_steps() > 0;
        let apron = if deferred || polished || gradients == GradientSource::OnTheFly {
            2
        } else {
            1
        };
        FramePlan {
            cast,
            light,
            ray_shading,
            gradients,
            style,
            meshes,
            clipped: !s.clip.is_empty(),
            skipping: s.skipping,
            jitter: s.jitter,
            probe,
            read_aov: readback_aov && (deferred || probe),
            apron,
            residence: Residence::InCore,
            pool: PoolForm {
                buffers: 1,
                packed: false,
            },
        }
    }

    /// Whether the ray caster shades from gradients: Blinn-Phong unless
    /// MIP or deferred (the deferred pipeline shades in its own pass from
    /// the curvature pass's normals); under the scattering model, lit
    /// isosurfaces (one-pass) and samples in the surface range (half-angle
    /// slicing takes its own central differences).
    fn ray_shading(
        s: &RenderSettings,
        scatter: Option<&Scattering>,
        deferred: bool,
        lit_surfaces: bool,
    ) -> bool {
        match scatter {
            None => s.shading && s.blend != BlendMode::Mip && !deferred,
            Some(_) if lit_surfaces => !deferred,
            Some(sc) => sc.surface.is_some() && !matches!(sc.shadows, Shadows::HalfAngle { .. }),
        }
    }

    /// Sets what the renderer decided when it classified the volume.
    pub fn place(&mut self, pool: PoolForm, out_of_core: bool, culling: bool) {
        self.pool = pool;
        self.residence = if out_of_core {
            Residence::OutOfCore { culling }
        } else {
            Residence::InCore
        };
    }

    /// The frame has meshes (a geometry pass).
    pub fn has_meshes(&self) -> bool {
        self.meshes != Meshes::None
    }

    /// The ray caster's blend mode.
    pub fn blend(&self) -> BlendMode {
        match self.cast {
            RayCast::Dvr { .. } => BlendMode::Dvr,
            RayCast::Mip => BlendMode::Mip,
            RayCast::Iso(_) => BlendMode::Iso,
            RayCast::Hybrid { .. } => BlendMode::Hybrid,
        }
    }

    /// The shadow method of a frame lit by the scattering model.
    pub fn shadows(&self) -> Option<ShadowMethod> {
        match self.light {
            Light::Scattering(sc) => Some(sc.shadows),
            _ => None,
        }
    }

    /// The isosurface frame's deferred pipeline.
    pub fn deferred(&self) -> bool {
        matches!(
            self.cast,
            RayCast::Iso(IsoPlan {
                path: IsoPath::Deferred,
                ..
            })
        )
    }

    /// The intersection pass runs (deferred, or the one-pass probe).
    pub fn intersection(&self) -> bool {
        self.deferred() || self.probe
    }

    /// Isosurfaces lit through the deep shadow map.
    pub fn lit_surfaces(&self) -> bool {
        matches!(self.light, Light::Scattering(sc) if sc.lit_surfaces)
    }

    /// The TF table is opacity-corrected to the step (DVR and hybrid).
    pub fn corrected(&self) -> bool {
        matches!(self.cast, RayCast::Dvr { .. } | RayCast::Hybrid { .. })
    }

    pub fn preintegrated(&self) -> bool {
        self.cast
            == RayCast::Dvr {
                opacity: Opacity::PreIntegrated,
            }
    }

    pub fn out_of_core(&self) -> bool {
        matches!(self.residence, Residence::OutOfCore { .. })
    }

    pub fn culling(&self) -> bool {
        matches!(self.residence, Residence::OutOfCore { culling: true })
    }

    /// The deferred shading pass shades (the style's or the light's
    /// terms); otherwise it writes the TF colour.
    pub fn deferred_shades(&self, s: &RenderSettings) -> bool {
        s.shading || !s.style.is_plain() || self.lit_surfaces()
    }

    /// Whether feature `k` runs in this frame.
    pub fn wants(&self, k: PassKind) -> bool {
        let shadows = self.shadows();
        match k {
            PassKind::Occluders => matches!(self.meshes, Meshes::Occluding | Meshes::Lit),
            PassKind::DeepShadowMap => shadows == Some(ShadowMethod::DeepShadowMap),
            PassKind::Geometry => self.meshes != Meshes::None,
            PassKind::ShadowVolume => shadows == Some(ShadowMethod::ShadowVolume),
            PassKind::HalfAngle => shadows == Some(ShadowMethod::HalfAngle),
            PassKind::RayCast => shadows != Some(ShadowMethod::HalfAngle),
            PassKind::Deferred => self.intersection(),
            PassKind::Occlusion => self.culling(),
            PassKind::RaySetup | PassKind::Post | PassKind::Readback => true,
        }
    }

    /// The features of this frame, in the order they run.
    pub fn passes(&self) -> Vec<PassKind> {
        PassKind::ALL
            .into_iter()
            .filter(|&k| self.wants(k))
            .collect()
    }

    /// One line for logs and reports, e.g. `dvr, blinn-phong, gradients
    /// pool, in core, 1 buffer: ray-setup ray-cast post readback`.
    pub fn summary(&self) -> String {
        let cast = match self.cast {
            RayCast::Dvr {
                opacity: Opacity::PerSample,
            } => "dvr".to_string(),
            RayCast::Dvr {
                opacity: Opacity::PreIntegrated,
            } => "dvr pre-integrated".to_string(),
            RayCast::Mip => "mip".to_string(),
            RayCast::Iso(i) => format!(
                "iso {} {}",
                match i.path {
                    IsoPath::OnePass => "one-pass",
                    IsoPath::Deferred => "deferred",
                },
                match i.march {
                    IsoMarch::Sampled => "sampled",
                    IsoMarch::Adaptive => "adaptive",
                    IsoMarch::SphereTraced => "sphere-traced",
                }
            ),
            RayCast::Hybrid { surfaces } => format!("hybrid ({surfaces} surfaces)"),
        };
        let light = match self.light {
            Light::Unlit => "unlit".to_string(),
            Light::BlinnPhong => "blinn-phong".to_string(),
            Light::Scattering(sc) => format!(
                "scattering, shadows {}",
                match sc.shadows {
                    ShadowMethod::None => "none",
                    ShadowMethod::ShadowVolume => "volume",
                    ShadowMethod::HalfAngle => "half-angle",
                    ShadowMethod::DeepShadowMap => "deep",
                }
            ),
        };
        let mut parts = vec![cast, light];
        parts.push(
            match self.gradients {
                GradientSource::None => "no gradients",
                GradientSource::Pool => "gradients pool",
                GradientSource::OnTheFly => "gradients on the fly",
            }
            .to_string(),
        );
        match self.style {
            StylePath::None => {}
            StylePath::VolumeTf => parts.push("style tf".into()),
            StylePath::DeferredIso => parts.push("deferred styles".into()),
        }
        match self.meshes {
            Meshes::None => {}
            Meshes::Opaque => parts.push("meshes".into()),
            Meshes::Occluding => parts.push("meshes occluding".into()),
            Meshes::Lit => parts.push("meshes lit".into()),
        }
        if self.clipped {
            parts.push("clipped".into());
        }
        parts.push(
            match self.residence {
                Residence::InCore => "in core",
                Residence::OutOfCore { culling: false } => "out of core",
                Residence::OutOfCore { culling: true } => "out of core, culling",
            }
            .to_string(),
        );
        parts.push(format!(
            "{} buffer{}{}",
            self.pool.buffers,
            if self.pool.buffers > 1 { "s" } else { "" },
            if self.pool.packed { " packed" } else { "" }
        ));
        let passes: Vec<&str> = self.passes().iter().map(|k| k.name()).collect();
        format!("{}: {}", parts.join(", "), passes.join(" "))
    }
}

impl PassKind {
    /// Every feature, in the order a frame runs them (the enum's order).
    pub const ALL: [PassKind; 11] = [
        PassKind::Occluders,
        PassKind::DeepShadowMap,
        PassKind::Geometry,
        PassKind::RaySetup,
        PassKind::ShadowVolume,
        PassKind::RayCast,
        PassKind::HalfAngle,
        PassKind::Deferred,
        PassKind::Occlusion,
        PassKind::Post,
        PassKind::Readback,
    ];

    pub fn name(self) -> &'static str {
        match self {
            PassKind::Occluders => "occluders",
            PassKind::DeepShadowMap => "deep-shadow-map",
            PassKind::Geometry => "geometry",
            PassKind::RaySetup => "ray-setup",
            PassKind::ShadowVolume => "shadow-volume",
            PassKind::RayCast => "ray-cast",
            PassKind::HalfAngle => "half-angle",
            PassKind::Deferred => "deferred",
            PassKind::Occlusion => "occlusion",
            PassKind::Post => "post",
            PassKind::Readback => "readback",
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::scatter::Scattering;

    fn plan(f: impl FnOnce(&mut RenderSettings)) -> FramePlan {
        let mut s = RenderSettings::default();
        f(&mut s);
        FramePlan::of(&s, false, false)
    }

    #[test]
    fn every_feature_is_listed_once_in_order() {
        let mut sorted = PassKind::ALL;
        sorted.sort();
        assert_eq!(sorted, PassKind::ALL, "ALL follows the enum's order");
        let names: std::collections::HashSet<_> = PassKind::ALL.iter().map(|k| k.name()).collect();
        assert_eq!(names.len(), PassKind::ALL.len());
    }

    #[test]
    fn default_is_shaded_dvr_from_the_gradient_pool() {
        let p = plan(|_| {});
        assert_eq!(
            p.cast,
            RayCast::Dvr {
                opacity: Opacity::PerSample
            }
        );
        assert_eq!(p.light, Light::BlinnPhong);
        assert_eq!(p.gradients, GradientSource::Pool);
        assert_eq!(p.apron, 1);
        let k = [
            PassKind::RaySetup,
            PassKind::RayCast,
            PassKind::Post,
            PassKind::Readback,
        ];
        assert_eq!(p.passes(), k);
    }

    #[test]
    fn mip_needs_no_gradients_and_deferred_iso_shades_in_its_own_pass() {
        let p = plan(|s| s.blend = BlendMode::Mip);
        assert_eq!((p.light, p.gradients), (Light::Unlit, GradientSource::None));
        let p = plan(|s| {
            s.blend = BlendMode::Iso;
            s.iso_shading = IsoShading::Deferred;
        });
        assert!(p.deferred() && !p.ray_shading);
        assert_eq!(p.gradients, GradientSource::None);
        assert_eq!(p.apron, 2);
        assert!(p.passes().contains(&PassKind::Deferred));
    }

    #[test]
    fn half_angle_replaces_the_ray_caster_and_meshes_occlude_it() {
        let mut s = RenderSettings::default();
        s.scattering = Some(Scattering {
            shadows: Shadows::HalfAngle { texel: 1.0 },
            ..Scattering::default()
        });
        let p = FramePlan::of(&s, true, false);
        assert_eq!(p.meshes, Meshes::Occluding);
        let k = p.passes();
        assert!(k.contains(&PassKind::HalfAngle) && !k.contains(&PassKind::RayCast));
        assert!(k.contains(&PassKind::Occluders) && k.contains(&PassKind::Geometry));
        assert!(!p.ray_shading);
    }

    #[test]
    fn pre_integration_only_without_styles_or_scattering() {
        let p = plan(|s| s.preintegrated = true);
        assert!(p.preintegrated());
        let p = plan(|s| {
            s.preintegrated = true;
            s.scattering = Some(Scattering::default());
        });
        assert!(!p.preintegrated());
        assert_eq!(p.shadows(), Some(ShadowMethod::ShadowVolume));
    }
}
