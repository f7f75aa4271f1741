//! Half-angle slicing [Kniss et al. 03] (lecture: "Half-angle slicing",
//! "Volumetric Shadows (2)"): replaces the ray cast pass of frames with
//! `[scattering] shadows = "half-angle"`. Slices perpendicular to the
//! half-angle vector s — the normalized sum of the view direction and the
//! light's travel when they make less than 90 degrees, else of the light's
//! travel and the reversed view — are processed from the light's side;
//! each is first composited into the eye buffer (the compositing buffer:
//! front to back where a pixel's ray meets the slices in increasing
//! distance, back to front otherwise), lit by the light buffer, then added
//! to the light buffer (`glsl/light/half_eye.comp`, `half_light.comp`), so
//! eye and light see the same samples once. The slices span only the
//! active bricks' boxes (their range along s), and each pixel samples a
//! slice only inside its ray's interval (the ray setup's start and length,
//! cut to the active bricks, the clip region and the near and far
//! planes), each light texel only inside the box and the clip region and
//! outside empty bricks. The light buffer holds optical depths (bilinear
//! lookups of depth, not of transmittance, as the shadow volume).
//!
//! Slice spacing: d = h |s . w_v| for the view step h along the central
//! view direction w_v (|s . w_v| >= cos 45 degrees), so the central ray's
//! samples are h apart; along the light the slab is d / (s . w_l).

use super::feature::{Board, Feature, Prepare};
use super::FrameIo;
use crate::gpu::spec_ids as ids;
use crate::gpu::{
    binding, Access, BindingDecl, BindingKind as BK, Buffer, Decl, Gpu, GpuError, GpuResult, Graph,
    PassPipeline, SetLayout, Stages,
};
use crate::model::plan::PoolForm;
use crate::model::scatter::{LightKind, Scattering, Shadows};
use crate::residency::Residency;
use crate::shaders;
use ash::vk;
use glam::{DVec3, Vec4};
use gpu_allocator::MemoryLocation;
use std::collections::HashMap;
use std::sync::Arc;

/// Set 2 of `glsl/light/half_light.comp`.
pub const HALF_LIGHT_BINDINGS: &[BindingDecl] = &[
    binding("Extinction", 0, BK::StorageBuffer),
    binding("TfTable", 1, BK::StorageBuffer),
    binding("LightBuffer", 2, BK::StorageBuffer),
    binding("IndirectA", 7, BK::StorageBuffer),
    binding("IndirectB", 8, BK::StorageBuffer),
    binding("MeshDepth", 9, BK::StorageBuffer),
];

/// Set 2 of `glsl/light/half_mesh.comp`.
pub const HALF_MESH_BINDINGS: &[BindingDecl] = &[
    binding("OccluderNodes", 0, BK::StorageBuffer),
    binding("OccluderTriangles", 1, BK::StorageBuffer),
    binding("MeshDepth", 9, BK::StorageBuffer),
];

/// Set 2 of `glsl/light/half_eye.comp`.
pub const HALF_EYE_BINDINGS: &[BindingDecl] = &[
    binding("Extinction", 0, BK::StorageBuffer),
    binding("TfTable", 1, BK::StorageBuffer),
    binding("LightBuffer", 2, BK::StorageBuffer),
    binding("ray_start_image", 3, BK::StorageImage),
    binding("ray_length_image", 4, BK::StorageImage),
    binding("compositing_buffer", 5, BK::StorageImage),
    binding("Samples", 6, BK::StorageBuffer),
    binding("IndirectA", 7, BK::StorageBuffer),
    binding("IndirectB", 8, BK::StorageBuffer),
    binding("MeshDepth", 9, BK::StorageBuffer),
];

/// Pool buffers, packing, the indirect light, surface shading, mesh shadows.
type PipelineKey = (u8, bool, bool, bool, bool);

/// Most light-buffer texels (64 Mi: 256 MiB of depths).
pub const MAX_LIGHT_TEXELS: u64 = 1 << 26;

/// The slices and the light buffer of one frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HalfAngleGeometry {
    /// Unit slice normal (s . w_l > 0).
    pub s: DVec3,
    /// Slice spacing (world).
    pub d: f64,
    /// Plane offset dot(s, x) of slice 0's front.
    pub c0: f64,
    pub slices: u32,
    /// Slab length along the light's travel.
    pub d_light: f64,
    /// Whether the view and the light make less than 90 degrees (the
    /// central ray composites front to back).
    pub front_to_back: bool,
    pub origin: DVec3,
    pub u: DVec3,
    pub v: DVec3,
    /// Texel edge (world).
    pub texel: f64,
    pub width: u32,
    pub height: u32,
    /// The active bricks' bounding box (world).
    pub lo: DVec3,
    pub hi: DVec3,
    /// World -> clip of the frame's camera and its image size (the
    /// slices' screen rectangles).
    pub view_proj: glam::DMat4,
    pub image: (u32, u32),
    /// With meshes: the ray parameter, from the light buffer's plane along
    /// the light's travel, of a plane before every mesh (their shadow
    /// rays start there).
    pub mesh_start: Option<f64>,
    /// The multiple-scattering approximation: the indirect light's blur
    /// radius per slab (texels) and the forward fraction of scattered
    /// light, (1 + <mu>) / 2.
    pub multiple: Option<(f64, f64)>,
}

/// A rectangle of pixels or texels: origin and size.
pub type Rect = [u32; 4];

impl HalfAngleGeometry {
    /// The points where slice k's centre plane cuts the active bricks'
    /// bounding box's edges.
    fn slice_polygon(&self, k: u32) -> Vec<DVec3> {
        let c = self.c0 + (k as f64 + 0.5) * self.d;
        let corner = |i: usize| {
            DVec3::new(
                if i & 1 == 0 { self.lo.x } else { self.hi.x },
                if i & 2 == 0 { self.lo.y } else { self.hi.y },
                if i & 4 == 0 { self.lo.z } else { self.hi.z },
            )
        };
        let mut pts = Vec::new();
        for a in 0..8usize {
            for bit in [1usize, 2, 4] {
                if a & bit != 0 {
                    continue;
                }
                let (p, q) = (corner(a), corner(a | bit));
                let (sp, sq) = (self.s.dot(p) - c, self.s.dot(q) - c);
                if (sp <= 0.0) != (sq <= 0.0) {
                    pts.push(p + (q - p) * (sp / (sp - sq)));
                }
            }
        }
        pts
    }

    /// The pixels and the light texels slice k can touch: the bounding
    /// rectangles of its polygon, a pixel or texel of margin each side;
    /// the whole image when a point lies at or behind the eye plane.
    pub fn slice_rects(&self, k: u32) -> (Rect, Rect) {
        let pts = self.slice_polygon(k);
        if pts.is_empty() {
            return ([0, 0, 0, 0], [0, 0, 0, 0]);
        }
        let clamp_rect = |x0: f64, y0: f64, x1: f64, y1: f64, w: u32, h: u32| -> Rect {
            let x0 = (x0.floor() - 1.0).clamp(0.0, w as f64) as u32;
            let y0 = (y0.floor() - 1.0).clamp(0.0, h as f64) as u32;
            let x1 = (x1.ceil() + 1.0).clamp(0.0, w as f64) as u32;
            let y1 = (y1.ceil() + 1.0).clamp(0.0, h as f64) as u32;
            [x0, y0, x1.saturating_sub(x0), y1.saturating_sub(y0)]
        };
        let (w, h) = self.image;
        let mut e = [
            f64::INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
        ];
        let mut behind = false;
        for p in &pts {
            let q = self.view_proj * p.extend(1.0);
            if q.w <= 1e-9 * q.truncate().length().max(1.0) {
                behind = true;
                break;
            }
            let (x, y) = (
                (q.x / q.w + 1.0) * 0.5 * w as f64,
                (q.y / q.w + 1.0) * 0.5 * h as f64,
            );
            e = [e[0].min(x), e[1].min(y), e[2].max(x), e[3].max(y)];
        }
        let eye = if behind {
            [0, 0, w, h]
        } else {
            clamp_rect(e[0], e[1], e[2], e[3], w, h)
        };
        let mut l = [
            f64::INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
        ];
        for p in &pts {
            let d = *p - self.origin;
            let (x, y) = (d.dot(self.u) / self.texel, d.dot(self.v) / self.texel);
            l = [l[0].min(x), l[1].min(y), l[2].max(x), l[3].max(y)];
        }
        (
            eye,
            clamp_rect(l[0], l[1], l[2], l[3], self.width, self.height),
        )
    }

    /// For frame `f` lit by `sc` (half-angle slicing, one directional
    /// light) over the active bricks' boxes.
    pub fn new(
        f: &super::Frame,
        sc: &Scattering,
        residency: &Residency,
        meshes: Option<&crate::geometry::Geometry>,
    ) -> GpuResult<Self> {
        let Shadows::HalfAngle { texel } = sc.shadows else {
            unreachable!("HalfAngleGeometry without half-angle slicing")
        };
        let Some(LightKind::Directional { toward }) = sc.lights.first().map(|l| l.kind) else {
            return Err(GpuError::Limit(
                "half-angle slicing needs one directional light".into(),
            ));
        };
        let wl = -toward.normalize();
        let wv = f.camera.basis().2;
        let front_to_back = wv.dot(wl) >= 0.0;
        let s = if front_to_back { wv + wl } else { wl - wv }.normalize();
        let h = f.settings.step_world(f.volume);
        let d = h * s.dot(wv).abs();
        let d_light = d / s.dot(wl);
        // Light-space axes perpendicular to the light's travel.
        let helper = if wl.x.abs() < 0.9 { DVec3::X } else { DVec3::Y };
        let u = wl.cross(helper).normalize();
        let v = wl.cross(u);
        let (mut cmin, mut cmax) = (f64::INFINITY, f64::NEG_INFINITY);
        let (mut umin, mut umax, mut vmin, mut vmax) = (
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        );
        for b in &residency.boxes {
            for k in 0..8 {
                let p = DVec3::new(
                    b[if k & 1 == 0 { 0 } else { 4 }] as f64,
                    b[if k & 2 == 0 { 1 } else { 5 }] as f64,
                    b[if k & 4 == 0 { 2 } else { 6 }] as f64,
                );
                cmin = cmin.min(s.dot(p));
                cmax = cmax.max(s.dot(p));
                umin = umin.min(u.dot(p));
                umax = umax.max(u.dot(p));
                vmin = vmin.min(v.dot(p));
                vmax = vmax.max(v.dot(p));
            }
        }
        let texel = texel * crate::model::min_spacing(f.volume);
        let (mut lo, mut hi) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
        for b in &residency.boxes {
            lo = lo.min(DVec3::new(b[0] as f64, b[1] as f64, b[2] as f64));
            hi = hi.max(DVec3::new(b[4] as f64, b[5] as f64, b[6] as f64));
        }
        let view_proj = f.camera.view_proj(f.settings.width, f.settings.height);
        let multiple = sc.multiple.map(|cone| {
            (
                d_light * cone.to_radians().tan() / texel,
                0.5 * (1.0 + sc.phase.mean_cosine()),
            )
        });
        let image = (f.settings.width, f.settings.height);
        let mesh_start = meshes.map(|g| {
            let (lo, hi) = g.bounds();
            let start = (0..8)
                .map(|k| {
                    let p = DVec3::new(
                        if k & 1 == 0 { lo.x } else { hi.x },
                        if k & 2 == 0 { lo.y } else { hi.y },
                        if k & 4 == 0 { lo.z } else { hi.z },
                    );
                    wl.dot(p)
                })
                .fold(f64::INFINITY, f64::min);
            // Relative to the light plane (origin u umin + v vmin: on the
            // plane through 0 perpendicular to the light), a little before
            // the nearest corner.
            start - 1e-3 * (hi - lo).max_element().max(texel)
        });
        if residency.boxes.is_empty() {
            return Ok(HalfAngleGeometry {
                s,
                d,
                c0: 0.0,
                slices: 0,
                d_light,
                front_to_back,
                origin: DVec3::ZERO,
                u,
                v,
                texel,
                width: 1,
                height: 1,
                lo: DVec3::ZERO,
                hi: DVec3::ZERO,
                view_proj,
                image,
                mesh_start,
                multiple,
            });
        }
        let slices = ((cmax - cmin) / d).ceil().max(1.0);
        let width = ((umax - umin) / texel).ceil().max(1.0);
        let height = ((vmax - vmin) / texel).ceil().max(1.0);
        if width * height > MAX_LIGHT_TEXELS as f64 || slices > 1e6 {
            return Err(GpuError::Limit(format!(
                "half-angle slicing would need a {width}x{height} light buffer and {slices} slices: raise [scattering] light_texel or the step"
            )));
        }
        Ok(HalfAngleGeometry {
            s,
            d,
            c0: cmin,
            slices: slices as u32,
            d_light,
            front_to_back,
            origin: u * umin + v * vmin,
            u,
            v,
            texel,
            width: width as u32,
            height: height as u32,
            lo,
            hi,
            view_proj,
            image,
            mesh_start,
            multiple,
        })
    }

    /// Sets the half-angle members of the frame uniforms.
    pub fn set_uniforms(&self, u: &mut super::uniforms::FrameUniforms) {
        let v4 = |v: DVec3, w: f64| Vec4::new(v.x as f32, v.y as f32, v.z as f32, w as f32);
        u.half_angle = v4(self.s, self.d);
        u.half_range = Vec4::new(self.c0 as f32, self.slices as f32, self.d_light as f32, 1.0);
        u.light_origin = v4(self.origin, self.texel);
        u.light_u = v4(self.u, self.width as f64);
        u.light_v = v4(self.v, self.height as f64);
        // A little beyond the box (f32 positions at its faces).
        let pad = DVec3::splat(1e-4 * (self.hi - self.lo).max_element().max(1e-30));
        u.half_lo = v4(self.lo - pad, 0.0);
        u.half_hi = v4(self.hi + pad, 0.0);
        if let Some((r, fwd)) = self.multiple {
            u.half_ms = Vec4::new(1.0, r as f32, fwd as f32, 0.0);
        }
    }

    pub fn light_bytes(&self) -> u64 {
        self.width as u64 * self.height as u64 * 4
    }
}

/// Reallocates `buf` (device-local storage) when it is not `bytes` long.
fn sized(gpu: &Gpu, buf: &mut Buffer, name: &str, bytes: u64) -> GpuResult<()> {
    if buf.size != bytes {
        *buf = Buffer::new(
            gpu,
            name,
            bytes,
            vk::BufferUsageFlags::STORAGE_BUFFER,
            MemoryLocation::GpuOnly,
        )?;
    }
    Ok(())
}

pub struct HalfAngle {
    dtype_code: u32,
    frame_layout: Arc<SetLayout>,
    volume_layout: Arc<SetLayout>,
    /// (eye, light) pipelines by pool buffers, packing, the indirect light
    /// and surface shading (specialization constants 10, 11).
    pipelines: HashMap<PipelineKey, (PassPipeline, PassPipeline)>,
    /// The meshes' first hits per light texel (`glsl/light/half_mesh.comp`),
    /// created for the first frame with meshes.
    mesh_pipeline: Option<PassPipeline>,
    pub light_buffer: Buffer,
    /// Per light texel, the ray parameter of the first mesh hit (16 bytes
    /// without meshes).
    pub mesh_depth: Buffer,
    /// The indirect light, ping-ponged (multiple scattering; 16 bytes
    /// otherwise).
    pub indirect: [Buffer; 2],
    extinction: Buffer,
    extinction_key: Option<(crate::tf::TransferFunction, usize, u64)>,
    pub geometry: Option<HalfAngleGeometry>,
    /// The pipelines this frame uses.
    key: Option<PipelineKey>,
}

impl HalfAngle {
    pub fn new(
        gpu: &Gpu,
        dtype_code: u32,
        frame: &Arc<SetLayout>,
        volume: &Arc<SetLayout>,
    ) -> GpuResult<Self> {
        let small = |name: &str| super::light::placeholder(gpu, name);
        Ok(HalfAngle {
            dtype_code,
            frame_layout: frame.clone(),
            volume_layout: volume.clone(),
            pipelines: HashMap::new(),
            mesh_pipeline: None,
            light_buffer: small("half_angle_light_buffer")?,
            mesh_depth: small("half_angle_mesh_depth")?,
            indirect: [
                small("half_angle_indirect_a")?,
                small("half_angle_indirect_b")?,
            ],
            extinction: small("half_angle_extinction")?,
            extinction_key: None,
            geometry: None,
            key: None,
        })
    }

    /// Pipelines, the slices' geometry, the light buffer and the
    /// extinction table for frame `f`.
    pub fn prepare(
        &mut self,
        gpu: &Gpu,
        f: &super::Frame,
        sc: &Scattering,
        residency: &Residency,
        pool: PoolForm,
        meshes: Option<&crate::geometry::Geometry>,
    ) -> GpuResult<()> {
        let (pools, packed) = (pool.buffers, pool.packed);
        if residency.classification.out_of_core {
            return Err(GpuError::Limit(
                "half-angle slicing needs every active brick resident (the volume is out of core here): raise --brick-budget, or use shadows = \"volume\"".into(),
            ));
        }
        let pools = pools.clamp(1, 4);
        let pkey = (
            pools,
            packed,
            sc.multiple.is_some(),
            sc.surface.is_some(),
            meshes.is_some(),
        );
        self.key = Some(pkey);
        if !self.pipelines.contains_key(&pkey) {
            let shared = [&self.frame_layout, &self.volume_layout];
            let spec = [
                (ids::DTYPE, self.dtype_code),
                (ids::PACKED, packed as u32),
                (ids::MULTIPLE, pkey.2 as u32),
                (ids::SURFACE, pkey.3 as u32),
                (ids::MESH, pkey.4 as u32),
            ];
            let name = |what: &str| {
                format!(
                    "half-angle {what} ({pools} pool buffer{}{}{})",
                    if pools > 1 { "s" } else { "" },
                    if packed { ", corner-packed" } else { "" },
                    if pkey.4 { ", mesh shadows" } else { "" }
                )
            };
            let eye = PassPipeline::compute(
                gpu,
                &name("eye"),
                [
                    shaders::LIGHT_HALF_EYE_COMP,
                    shaders::LIGHT_HALF_EYE_COMP_POOL_SPLIT,
                ][(pools > 1) as usize],
                &shared,
                HALF_EYE_BINDINGS,
                &spec,
            )?;
            let light = PassPipeline::compute(
                gpu,
                &name("light"),
                [
                    shaders::LIGHT_HALF_LIGHT_COMP,
                    shaders::LIGHT_HALF_LIGHT_COMP_POOL_SPLIT,
                ][(pools > 1) as usize],
                &shared,
                HALF_LIGHT_BINDINGS,
                &spec,
            )?;
            self.pipelines.insert(pkey, (eye, light));
        }
        if meshes.is_some() && self.mesh_pipeline.is_none() {
            self.mesh_pipeline = Some(PassPipeline::compute(
                gpu,
                "half-angle mesh depth",
                shaders::LIGHT_HALF_MESH_COMP,
                &[&self.frame_layout],
                HALF_MESH_BINDINGS,
                &[],
            )?);
        }
        let g = HalfAngleGeometry::new(f, sc, residency, meshes)?;
        let mb = if meshes.is_some() {
            g.light_bytes()
        } else {
            16
        };
        sized(gpu, &mut self.mesh_depth, "half_angle_mesh_depth", mb)?;
        sized(
            gpu,
            &mut self.light_buffer,
            "half_angle_light_buffer",
            g.light_bytes(),
        )?;
        let ib = if g.multiple.is_some() {
            g.light_bytes() * 4
        } else {
            16
        };
        let [a, b] = &mut self.indirect;
        sized(gpu, a, "half_angle_indirect_a", ib)?;
        sized(gpu, b, "half_angle_indirect_b", ib)?;
        let key = (
            f.tf.clone(),
            f.settings.tf_size,
            f.settings.unit(f.volume).to_bits(),
        );
        if self.extinction_key.as_ref() != Some(&key) {
            self.extinction = super::light::extinction_table(gpu, f, "half_angle_extinction")?;
            self.extinction_key = Some(key);
        }
        self.geometry = Some(g);
        Ok(())
    }

    /// Adds the pass: per slice the eye half, then the light half.
    pub fn add<'a>(
        &'a self,
        graph: &mut Graph<'a>,
        io: &FrameIo<'a>,
        tf: &'a Buffer,
        pool: PoolForm,
        occluders: Option<&'a super::light::Occluders>,
    ) -> GpuResult<()> {
        let (pools, packed) = (pool.buffers, pool.packed);
        let g = self.geometry.expect("HalfAngle::add before prepare");
        let key = self.key.expect("HalfAngle::add before prepare");
        debug_assert_eq!((key.0, key.1), (pools.clamp(1, 4), packed));
        let (eye, light) = self
            .pipelines
            .get(&key)
            .expect("half-angle pipelines before prepare");
        let t = io.targets;
        let c = Stages::Compute;
        let (read, write) = (Access::StorageRead(c), Access::StorageWrite(c));
        // What slice k's steps bind and access: the first overwrites what
        // it writes (it clears the buffers).
        let written = |d: &mut Decl<'a>, name, b: &'a Buffer, k: u32| {
            if k == 0 {
                d.buffer_overwritten(name, b, write)
            } else {
                d.buffer(name, b, write)
            };
        };
        let eye_decl = |k: u32| {
            let mut d = Decl::new();
            d.buffer("Extinction", &self.extinction, read)
                .buffer("TfTable", tf, read)
                .buffer("LightBuffer", &self.light_buffer, read)
                .image("ray_start_image", &t.ray_start, read)
                .image("ray_length_image", &t.ray_length, read)
                // The shaders pick the indirect buffer at run time (the
                // slice's parity; none without the approximation): both
                // are declared, as the descriptors bind both.
                .buffer("IndirectA", &self.indirect[0], read)
                .buffer("IndirectB", &self.indirect[1], read)
                .buffer("MeshDepth", &self.mesh_depth, read);
            if k == 0 {
                d.image_overwritten("compositing_buffer", &t.compositing, write);
            } else {
                d.image("compositing_buffer", &t.compositing, write);
            }
            written(&mut d, "Samples", &io.host.samples, k);
            d
        };
        let light_decl = |k: u32| {
            let mut d = Decl::new();
            d.buffer("Extinction", &self.extinction, read)
                .buffer("TfTable", tf, read)
                .buffer("MeshDepth", &self.mesh_depth, read);
            written(&mut d, "IndirectA", &self.indirect[0], k);
            written(&mut d, "IndirectB", &self.indirect[1], k);
            written(&mut d, "LightBuffer", &self.light_buffer, k);
            d
        };
        let eye_set = eye.set.get(&eye_decl(0).binds)?;
        let light_set = light.set.get(&light_decl(0).binds)?;
        let r = io.residency;
        let volume_uses = r.sampled_by(c, false);
        let (frame_set, volume_set) = (io.frame_set, r.volume_set(io.slot));
        let gpu = io.gpu;
        let (w, h) = (t.width, t.height);
        let pass = graph.pass("half-angle slicing");
        if let (Some(o), Some(mp), Some(start)) = (occluders, &self.mesh_pipeline, g.mesh_start) {
            let mut d = Decl::new();
            d.buffer("OccluderNodes", &o.nodes, read)
                .buffer("OccluderTriangles", &o.triangles, read)
                .buffer_overwritten("MeshDepth", &self.mesh_depth, write);
            let set = mp.set.get(&d.binds)?;
            let (p, lw, lh) = (&mp.pipeline, g.width, g.height);
            pass.step(&d.uses, move |cmd| {
                p.bind(cmd, &[frame_set, &*set]);
                p.push(cmd, [(start as f32).to_bits(), 0, 0, 0]);
                gpu.dispatch_8x8(cmd, lw, lh);
            });
        }
        // At least one eye slice: it clears the eye buffer and the counts.
        for k in 0..g.slices.max(1) {
            let first = (k == 0) as u32;
            // The first slice covers everything (it clears the buffers);
            // the others only their rectangles.
            let (mut er, mut lr) = g.slice_rects(k);
            // With the indirect light every light slice covers the whole
            // buffer: the ping-pong's destination must hold this slice's
            // light everywhere (the blur spreads it outside the slice too).
            if k == 0 || g.multiple.is_some() {
                lr = [0, 0, g.width, g.height];
            }
            if k == 0 {
                er = [0, 0, w, h];
            }
            let mut eu = volume_uses.clone();
            eu.extend(eye_decl(k).uses);
            let (ep, es) = (&eye.pipeline, eye_set.clone());
            if er[2] == 0 || er[3] == 0 {
                er = [0, 0, 0, 0];
            }
            pass.step(&eu, move |cmd| {
                ep.bind(cmd, &[frame_set, volume_set, &*es]);
                ep.push(cmd, [k, first, er[0] | (er[1] << 16), k % 2]);
                gpu.dispatch_8x8(cmd, er[2], er[3]);
            });
            if g.slices == 0 {
                break;
            }
            let mut lu = volume_uses.clone();
            lu.extend(light_decl(k).uses);
            let (lp, ls) = (&light.pipeline, light_set.clone());
            pass.step(&lu, move |cmd| {
                lp.bind(cmd, &[frame_set, volume_set, &*ls]);
                lp.push(cmd, [k, first, lr[0] | (lr[1] << 16), k % 2]);
                gpu.dispatch_8x8(cmd, lr[2], lr[3]);
            });
        }
        Ok(())
    }

    pub fn memory(&self) -> Vec<(String, u64)> {
        [
            &self.light_buffer,
            &self.indirect[0],
            &self.indirect[1],
            &self.mesh_depth,
            &self.extinction,
        ]
        .iter()
        .map(|b| (b.name.clone(), b.size))
        .collect()
    }
}

impl Feature for HalfAngle {
    fn prepare(&mut self, cx: &Prepare, _board: &Board) -> GpuResult<()> {
        let sc = cx.scattering();
        let pool = cx.plan.pool;
        // Meshes occlude the light.
        let meshes = cx.frame.geometry.filter(|_| cx.plan.has_meshes());
        self.prepare(cx.gpu, cx.frame, sc, cx.residency, pool, meshes)
    }
    fn uniforms(&self, u: &mut super::uniforms::FrameUniforms) {
        if let Some(g) = self.geometry {
            g.set_uniforms(u);
        }
    }
    fn record<'a>(
        &'a self,
        graph: &mut Graph<'a>,
        io: &FrameIo<'a>,
        board: &Board<'a>,
    ) -> GpuResult<()> {
        let pool = io.plan.pool;
        self.add(graph, io, board.tf(), pool, board.occluders)
    }
    fn memory(&self) -> Vec<(String, u64)> {
        HalfAngle::memory(self)
    }
    fn describe(&self) -> Vec<String> {
        let Some(g) = &self.geometry else {
            return Vec::new();
        };
        vec![format!(
            "half-angle slicing: {} slices {:.3} apart ({}), light buffer {}x{} texels of {:.3} = {:.2} MiB{}",
            g.slices,
            g.d,
            if g.front_to_back { "front to back" } else { "back to front" },
            g.width,
            g.height,
            g.texel,
            g.light_bytes() as f64 / (1 << 20) as f64,
            match (g.multiple.is_some(), g.mesh_start.is_some()) {
                (true, true) =>
                    " (+ 2 indirect-light buffers of 4x that, + the meshes' first hits, as large)",
                (true, false) => " (+ 2 indirect-light buffers of 4x that)",
                (false, true) => " (+ the meshes' first hits, as large)",
                (false, false) => "",
            }
        )]
    }
}
