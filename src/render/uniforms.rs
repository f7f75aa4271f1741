//! The frame uniform block, `Frame` in `glsl/include/frame.glsl`: camera,
//! volume box, TF mapping, march parameters, light, tone map, brick and
//! cell grids, level-of-detail terms, the clip state and the isosurface.
//! One `#[repr(C)]` struct with the GLSL block's member names; the test
//! below reads the names and offsets from the compiled SPIR-V of every
//! shader that uses the block and fails on any difference.

use super::Frame;
use crate::gpu::{binding, BindingDecl, BindingKind};
use crate::model::scatter::{LightKind, Shadows, MAX_SCATTER_LIGHTS};
use crate::model::{
    gradient_eps, light_direction, min_spacing, BlendMode, ClipState, MAX_CLIP_PLANES,
    MAX_ISOSURFACES,
};
use crate::residency::Residency;
use glam::{DVec3, IVec4, Mat4, UVec4, Vec4};

/// Set 0, the frame (owned by the renderer).
pub const FRAME_BINDINGS: &[BindingDecl] = &[binding("Frame", 0, BindingKind::UniformBuffer)];

crate::gpu_block! {
    /// Per-frame parameters shared by every pass (std140).
    pub struct FrameUniforms {
        /// World -> Vulkan clip space.
        pub view_proj: Mat4,
        /// Clip -> world.
        pub inv_view_proj: Mat4,
        /// xyz: camera position (world); w: near distance.
        pub eye: Vec4,
        /// xyz: world min corner of the volume box.
        pub box_min: Vec4,
        /// xyz: world max corner.
        pub box_max: Vec4,
        /// xyz: voxel spacing (world); w: zero-gradient threshold (uploaded
        /// units per smallest voxel spacing).
        pub spacing: Vec4,
        /// xyz: voxel dims; w: TF table size.
        pub dims: IVec4,
        /// The TF table coordinate in [0, 1] of an uploaded voxel value v:
        /// x v + y (the value map, the TF domain and the upload's
        /// `value_scale` folded together, so no intermediate leaves the
        /// f32 range); z, w unused.
        pub tf_map: Vec4,
        /// x: step h (world), y: opacity unit (world), z: early-termination
        /// alpha, w: max steps.
        pub march: Vec4,
        /// xyz: unit vector toward the light (world); w: intensity.
        pub light_dir: Vec4,
        /// x: ambient, y: diffuse, z: specular, w: shininess.
        pub light_k: Vec4,
        /// rgba, linear.
        pub background: Vec4,
        /// x: exposure, y: tone-map operator, z: pre-integration table
        /// size, w: frame index.
        pub post: Vec4,
        /// x: width, y: height.
        pub size: UVec4,
        /// xyz: virtual bricks per axis (finest level); w: brick payload edge.
        pub bricks: IVec4,
        /// x: apron A; y: slot edge S = B + 2A; z: S^3.
        pub slots: IVec4,
        /// xyz: camera right * tan(fov/2) * aspect; w: the camera's far
        /// distance (rays and meshes end there).
        pub cam_right: Vec4,
        /// xyz: camera up * tan(fov/2).
        pub cam_up: Vec4,
        /// xyz: unit view direction; w: near distance.
        pub cam_forward: Vec4,
        /// xyz: empty-space-skipping cells per axis; w: cell edge (voxels).
        pub cells: IVec4,
        /// x: pixel footprint per unit distance (2 tan(fov/2) / height);
        /// y: level bias; z: coarsest level; w: smallest spacing.
        pub lod: Vec4,
        /// x: number of clip planes; y: crop box on.
        pub clip_info: IVec4,
        /// xyz: unit normal; w: offset (planes keep dot(n, p) + w >= 0).
        pub clip_planes: [Vec4; MAX_CLIP_PLANES],
        /// xyz: crop box min (world); w: 1 if on.
        pub crop_min: Vec4,
        /// xyz: crop box max.
        pub crop_max: Vec4,
        /// x: isosurface value (uploaded units); y: refinement iterations;
        /// z: number of hybrid surfaces; w: adaptive sampling's shortest
        /// interval (world; 0: off).
        pub iso: Vec4,
        /// xyz: the eye's foot on the anchor plane (through the volume's
        /// centre, perpendicular to the view); w: the plane's signed
        /// distance ahead of the eye (`Camera::ray_anchor`; rays are
        /// parameterized from their crossing of it, pixel_ray.glsl).
        pub ray_anchor: Vec4,
        /// x: 0.25 / R, R bounding |t| of every point of the volume box on
        /// every pixel ray: exact face ordering writes depth 0.5 - x t
        /// (pixel_ray.glsl `face_depth`).
        pub face_order: Vec4,
        /// Hybrid surfaces (`iso.z` of them): values in uploaded units.
        pub hybrid_values: Vec4,
        /// Opacity of one crossing of each surface.
        pub hybrid_opacity: Vec4,
        /// Linear RGB of each surface.
        pub hybrid_colors: [Vec4; MAX_ISOSURFACES],
        /// Sphere tracing (`RenderSettings::sphere_tracing`): x: bound on
        /// the difference of two adjacent voxels (uploaded units); y: 1 on.
        pub sdf: Vec4,
        /// x: Newton steps polishing isosurface hits onto the Catmull-Rom
        /// interpolant (`IsoReconstruction::polish_steps`; 0: off).
        pub iso_polish: Vec4,
        /// Deferred styles (`RenderSettings::style`): x: curvature
        /// measure code (0: no map); y: contours (0 off, 1 Kindlmann, 2
        /// plain); z: contour pixels or |n.v| threshold; w: tone on.
        pub style: Vec4,
        /// x, y: the measure's range; z: colour table entries; w: 1
        /// unlit (`shading` off).
        pub style_range: Vec4,
        /// rgb: contour colour.
        pub contour_color: Vec4,
        /// rgb: warm colour; w: beta.
        pub tone_warm: Vec4,
        /// rgb: cool colour; w: alpha.
        pub tone_cool: Vec4,
        /// x: 1 on; y: K (the 2D table spans [-K, K]^2); z, w: width,
        /// height.
        pub curvature_tf: Vec4,
        /// x: 1 on (a lit sphere map); y: its edge in pixels.
        pub sphere_map: Vec4,
        /// Curvature flow: x: 0 off, 1 k1 direction, 2 k2; y: blend a;
        /// z: advection length (pixels).
        pub flow: Vec4,
        /// x: the flow's contrast in the shading pass.
        pub flow_shade: Vec4,
        /// Style TFs (DVR, hybrid): x: nodes (0 off); y: layer edge;
        /// z: gradient magnitude of a full-normal lookup (uploaded units
        /// per smallest spacing); w: style contour pixels (0 off).
        pub style_tf: Vec4,
        /// Volume illumination (`RenderSettings::scattering`): x: lights
        /// (0: off); y: shadows (0 none, 1 shadow volume); z: emission;
        /// w: ambient radiance.
        pub scatter: Vec4,
        /// rgb: the albedo's multiplier of the TF colour; w: phase kind.
        pub scatter_albedo: Vec4,
        /// xyz: phase parameters (`PhaseFunction::gpu_params`).
        pub scatter_phase: Vec4,
        /// xyz: toward a directional light or a point light's position;
        /// w: 0 directional, 1 point.
        pub light_pos: [Vec4; MAX_SCATTER_LIGHTS],
        /// rgb: HDR intensity.
        pub light_rgb: [Vec4; MAX_SCATTER_LIGHTS],
        /// The shadow volume's layout (`light::ShadowVolume`): x: lattice
        /// spacing (voxels); y: points per brick edge; z: points per
        /// brick; w: slots per light.
        pub shadow: Vec4,
        /// x: shadow-ray step (world); y: most steps; z: extinction table
        /// entries; w: the lit isosurface's shadow lookup offset (world,
        /// `RenderSettings::iso_shadow_bias`).
        pub shadow_march: Vec4,
        /// Half-angle slicing (`halfangle::HalfAngleGeometry`): xyz:
        /// unit slice normal; w: slice spacing (world).
        pub half_angle: Vec4,
        /// x: slice 0's front plane offset; y: slices; z: spacing along
        /// the light's travel; w: 1 on.
        pub half_range: Vec4,
        /// xyz: the light buffer's corner; w: texel edge (world).
        pub light_origin: Vec4,
        /// xyz: the buffer's x axis; w: width (texels).
        pub light_u: Vec4,
        /// xyz: its y axis; w: height (texels).
        pub light_v: Vec4,
        /// xyz: the active bricks' bounding box min (world).
        pub half_lo: Vec4,
        /// xyz: its max.
        pub half_hi: Vec4,
        /// Surface shading on a TF range (`Scattering::surface`): x, y: its
        /// TF table coordinates; z: 1 on.
        pub scatter_surface: Vec4,
        /// Multiple-scattering approximation: x: 1 on; y: blur radius per
        /// slab (texels); z: forward fraction of scattered light.
        pub half_ms: Vec4,
    }
}

fn v4(v: DVec3, w: f64) -> Vec4 {
    Vec4::new(v.x as f32, v.y as f32, v.z as f32, w as f32)
}

fn f4(a: [f64; 4]) -> Vec4 {
    Vec4::from_array(a.map(|x| x as f32))
}

fn i4(a: [usize; 3], w: usize) -> IVec4 {
    IVec4::new(a[0] as i32, a[1] as i32, a[2] as i32, w as i32)
}

impl FrameUniforms {
    /// The block for frame `f`.
    pub fn new(f: &Frame, residency: &Residency) -> Self {
        let s = f.settings;
        let v = f.volume;
        let cam = f.camera;
        let (d0, d1) = f.tf.domain();
        let h = s.step_world(v);
        let max_steps = (v.extent().length() / h).ceil() + 2.0;
        let l = light_direction(f.light, cam);
        let lt = f.light;
        let lay = residency.layout();
        let src = &residency.source;
        let (right, up, forward) = cam.basis();
        let tn = (0.5 * cam.fov_y.to_radians()).tan();
        let aspect = s.width as f64 / s.height as f64;
        let top = (src.layout().levels.len() - 1) as f64;
        let pix = 2.0 * tn / s.height as f64;
        // The iso value in stored units (the ray caster compares raw samples).
        let iso_raw = (s.iso_value - f.value_map.intercept) / f.value_map.slope;
        let centre = 0.5 * (v.box_min() + v.box_max());
        let (foot, d) = cam.ray_anchor(centre);
        // A box point p on a pixel ray lies at t = dot(p - c, forward) /
        // dot(dir, forward) from the anchor plane; the corner pixel's ray
        // has the smallest dot(dir, forward).
        let half = 0.5 * (v.box_max() - v.box_min());
        let depth_extent = half.dot(forward.abs());
        let cos_min = 1.0 / (1.0 + tn * tn * (1.0 + aspect * aspect)).sqrt();
        let r_order = (depth_extent / cos_min * 1.001).max(f64::MIN_POSITIVE.sqrt());
        // Rasterized passes use a far plane beyond the volume box: a
        // camera far plane that cuts the box would clip the back faces and
        // leave those rays without a length. The camera's far plane ends
        // rays in the ray caster and meshes in their fragment shader
        // (cam_right.w), as it ends them in the reference.
        let mut raster = *cam;
        let box_far = (centre - cam.eye).dot(forward) + depth_extent;
        raster.far = cam.far.max(box_far * 1.001 + cam.near);
        let vp = raster.view_proj(s.width, s.height);
        // Uploaded voxels are the stored ones times this power of two.
        let vs = residency.value_scale as f64;
        let mut u = FrameUniforms {
            view_proj: vp.as_mat4(),
            inv_view_proj: vp.inverse().as_mat4(),
            eye: v4(cam.eye, cam.near),
            box_min: v4(v.box_min(), 0.0),
            box_max: v4(v.box_max(), 0.0),
            // The threshold in the shaders' gradient units: uploaded values
            // per smallest voxel spacing (glsl/include/volume.glsl).
            spacing: v4(
                DVec3::from_array(v.spacing),
                gradient_eps(v) * min_spacing(v) * vs,
            ),
            dims: i4(v.dims, s.tf_size),
            // coordinate = (slope raw + intercept - d0) / (d1 - d0), raw =
            // uploaded / vs.
            tf_map: f4([
                f.value_map.slope / (vs * (d1 - d0)),
                (f.value_map.intercept - d0) / (d1 - d0),
                0.0,
                0.0,
            ]),
            march: f4([h, s.unit(v), s.early_termination, max_steps]),
            light_dir: v4(l, lt.intensity),
            light_k: f4([lt.ambient, lt.diffuse, lt.specular, lt.shininess]),
            background: f4(s.background),
            post: f4([
                s.exposure,
                s.tonemap.code() as f64,
                s.preint_size as f64,
                s.frame_index as f64,
            ]),
            size: UVec4::new(s.width, s.height, 0, 0),
            bricks: i4(lay.levels[0].grid, lay.brick),
            slots: IVec4::new(
                lay.apron as i32,
                lay.slot_edge() as i32,
                lay.slot_voxels() as i32,
                residency.slots_per_buffer as i32,
            ),
            cam_right: v4(right * (tn * aspect), cam.far),
            cam_up: v4(up * tn, 0.0),
            cam_forward: v4(forward, cam.near),
            cells: i4(src.cell_grid(), src.cell()),
            lod: f4([pix, s.lod_bias, top, min_spacing(v)]),
            iso: f4([
                iso_raw * vs,
                s.iso_refine as f64,
                if s.blend == BlendMode::Hybrid {
                    s.isosurfaces.len().min(MAX_ISOSURFACES) as f64
                } else {
                    0.0
                },
                s.iso_min_step * min_spacing(v),
            ]),
            ray_anchor: v4(foot, d),
            face_order: f4([0.25 / r_order, 0.0, 0.0, 0.0]),
            sdf: f4([
                residency.max_cell_slope,
                (s.sphere_tracing && s.blend == BlendMode::Iso) as u8 as f64,
                0.0,
                0.0,
            ]),
            iso_polish: f4([
                if matches!(s.blend, BlendMode::Iso | BlendMode::Hybrid) {
                    s.iso_reconstruction.polish_steps() as f64
                } else {
                    0.0
                },
                0.0,
                0.0,
                0.0,
            ]),
            ..Default::default()
        };
        u.set_style(&s.style);
        u.style_range.w = (!s.shading) as u8 as f32;
        if let (true, Some(t)) = (
            matches!(s.blend, BlendMode::Dvr | BlendMode::Hybrid),
            s.style.volume_style_shape(),
        ) {
            // Data units per voxel -> uploaded units per smallest spacing.
            let g0 = s.style.style_gradient_or(f.tf.domain()) / f.value_map.slope.abs() * vs;
            u.style_tf = f4([
                t.0 as f64,
                t.1 as f64,
                g0,
                s.style.style_contours.unwrap_or(0.0),
            ]);
        }
        u.set_clip(&s.clip);
        if let Some(sc) = s.scatter_lit() {
            let shadowed = matches!(sc.shadows, Shadows::Volume { .. });
            u.scatter = f4([
                sc.lights.len().min(MAX_SCATTER_LIGHTS) as f64,
                shadowed as u8 as f64,
                sc.emission,
                sc.ambient,
            ]);
            if let Some((lo, hi)) = sc.surface {
                u.scatter_surface = f4([(lo - d0) / (d1 - d0), (hi - d0) / (d1 - d0), 1.0, 0.0]);
            }
            let (kind, q) = sc.phase.gpu_params();
            u.scatter_albedo = f4([sc.albedo[0], sc.albedo[1], sc.albedo[2], kind as f64]);
            u.scatter_phase = f4([q[0], q[1], q[2], 0.0]);
            for (k, l) in sc.lights.iter().take(MAX_SCATTER_LIGHTS).enumerate() {
                u.light_pos[k] = match l.kind {
                    LightKind::Directional { toward } => v4(toward, 0.0),
                    LightKind::Point { position } => v4(position, 1.0),
                };
                u.light_rgb[k] = f4([l.intensity[0], l.intensity[1], l.intensity[2], 0.0]);
            }
            match sc.shadows {
                Shadows::Volume { step, .. } | Shadows::Deep { step, .. } => {
                    let hs = step * min_spacing(v);
                    u.shadow_march = f4([
                        hs,
                        (v.extent().length() / hs).ceil() + 2.0,
                        s.tf_size as f64,
                        // The lit isosurface's shadow lookup offset.
                        s.iso_shadow_bias(v),
                    ]);
                }
                // The extinction table's entries (half-angle slicing).
                Shadows::HalfAngle { .. } => u.shadow_march.z = s.tf_size as f32,
                Shadows::None => {}
            }
        }
        for (k, i) in s.isosurfaces.iter().take(MAX_ISOSURFACES).enumerate() {
            let raw = (i.value - f.value_map.intercept) / f.value_map.slope;
            u.hybrid_values[k] = raw as f32 * vs as f32;
            u.hybrid_opacity[k] = i.opacity as f32;
            let c = i.color.unwrap_or_else(|| f.tf.eval(i.value).0);
            u.hybrid_colors[k] = f4([c[0], c[1], c[2], 0.0]);
        }
        u
    }

    /// The clip state's members (`glsl/include/clip.glsl`).
    fn set_style(&mut self, st: &crate::model::illustrate::Style) {
        use crate::model::illustrate::ContourMode;
        let (mode, param) = match st.contours.map(|c| c.mode) {
            None => (0.0, 0.0),
            Some(ContourMode::Kindlmann { thickness }) => (1.0, thickness),
            Some(ContourMode::Plain { threshold }) => (2.0, threshold),
        };
        let map = st.curvature_map.as_ref();
        self.style = f4([
            map.map_or(0.0, |m| m.measure.code() as f64),
            mode,
            param,
            st.tone.is_some() as u8 as f64,
        ]);
        if let Some(m) = map {
            self.style_range = f4([m.range.0, m.range.1, m.table.len() as f64, 0.0]);
        }
        if let Some(c) = st.contours {
            self.contour_color = f4([c.color[0], c.color[1], c.color[2], 0.0]);
        }
        if let Some(t) = &st.curvature_tf {
            self.curvature_tf = f4([1.0, t.range, t.width as f64, t.height as f64]);
        }
        if let Some(m) = &st.sphere_map {
            self.sphere_map = f4([1.0, m.size as f64, 0.0, 0.0]);
        }
        if let Some(c) = st.curvature_flow {
            self.flow = f4([1.0 + c.along_k2 as u8 as f64, c.blend, c.length, 0.0]);
            self.flow_shade = f4([c.contrast, 0.0, 0.0, 0.0]);
        }
        if let Some(t) = st.tone {
            self.tone_warm = f4([t.warm[0], t.warm[1], t.warm[2], t.beta]);
            self.tone_cool = f4([t.cool[0], t.cool[1], t.cool[2], t.alpha]);
        }
    }

    fn set_clip(&mut self, c: &ClipState) {
        self.clip_info = IVec4::new(c.planes.len() as i32, c.crop.is_some() as i32, 0, 0);
        for (dst, p) in self.clip_planes.iter_mut().zip(&c.planes) {
            *dst = v4(p.normal, p.offset);
        }
        if let Some((lo, hi)) = c.crop {
            self.crop_min = v4(lo, 1.0);
            self.crop_max = v4(hi, 0.0);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::FrameUniforms;
    use crate::gpu::reflect::check_block;
    use crate::shaders;

    #[test]
    fn frame_block_size() {
        assert_eq!(std::mem::size_of::<FrameUniforms>(), 316 * 4);
    }

    #[test]
    fn a_moved_member_is_caught() {
        // The check itself must be able to fail: swap two members.
        let mut m = FrameUniforms::MEMBERS.to_vec();
        m.swap(2, 3);
        assert!(check_block(shaders::RAYCAST_RAYCAST_FRAG, "raycast.frag", "Frame", &m).is_err());
    }
}
