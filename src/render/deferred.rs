//! The deferred isosurface pipeline (lecture: "Shading is expensive",
//! "Pipeline Stages #1-#3"), for `blend = "iso"` with `iso_shading =
//! "deferred"`: the ray caster writes an intersection image instead of
//! shading (`glsl/deferred/intersect.comp`, added by `Raycast`); the
//! curvature pass evaluates the tri-cubic B-spline's gradient and Hessian
//! at each hit from the brick pool and writes the normal, principal
//! curvatures and k1 direction (`glsl/deferred/curvature.comp`); the
//! shading pass lights the hits from those images
//! (`glsl/deferred/shade.comp`). The images exist only in such frames.

use super::feature::{Board, Feature, Prepare};
use super::FrameIo;
use crate::gpu::spec_ids as ids;
use crate::gpu::{
    binding, overwrites, uses, Access, BindingDecl, BindingKind as BK, Buffer, Decl, Gpu,
    GpuResult, Graph, Image, PassPipeline, SetLayout, Stages,
};
use crate::model::plan::PoolForm;
use crate::shaders;
use ash::vk;
use gpu_allocator::MemoryLocation;
use std::sync::Arc;

/// Set 2 of `glsl/deferred/curvature.comp`.
pub const CURVATURE_BINDINGS: &[BindingDecl] = &[
    binding("hit_image", 0, BK::StorageImage),
    binding("normal_image", 1, BK::StorageImage),
    binding("direction_image", 2, BK::StorageImage),
];

/// Set 2 of `glsl/deferred/shade.comp`.
pub const SHADE_BINDINGS: &[BindingDecl] = &[
    binding("hit_image", 0, BK::StorageImage),
    binding("normal_image", 1, BK::StorageImage),
    binding("compositing_buffer", 2, BK::StorageImage),
    binding("direction_image", 3, BK::StorageImage),
    binding("CurvatureTable", 4, BK::StorageBuffer),
    binding("CurvatureTf", 5, BK::StorageBuffer),
    binding("SphereMap", 6, BK::StorageBuffer),
    binding("flow_image", 7, BK::StorageImage),
    // The LIT variant's deep shadow map.
    binding("DsmIndex", 8, BK::StorageBuffer),
    binding("DsmNodes", 9, BK::StorageBuffer),
];

/// Set 2 of `glsl/deferred/flow.comp`.
pub const FLOW_BINDINGS: &[BindingDecl] = &[
    binding("hit_image", 0, BK::StorageImage),
    binding("normal_image", 1, BK::StorageImage),
    binding("direction_image", 2, BK::StorageImage),
    binding("flow_prev", 3, BK::StorageImage),
    binding("flow_next", 4, BK::StorageImage),
];

/// The curvature flow's history (`CurvatureFlow`): two images the
/// iterations ping-pong between (`a` holds the texture after each frame's
/// even number of iterations), kept across frames while the view and the
/// flow's parameters stay the same.
pub struct FlowState {
    pub a: Image,
    pub b: Image,
    /// What the history was built for: the camera, the image size and the
    /// flow's parameters (bit patterns).
    key: Vec<u64>,
    /// Iterations the history holds.
    pub iterations: usize,
}

/// The curvature pass by split pool (`POOL_SPLIT`: more than one pool
/// buffer).
static CURVATURE_COMP: [&&[u8]; 2] = [
    &shaders::DEFERRED_CURVATURE_COMP,
    &shaders::DEFERRED_CURVATURE_COMP_POOL_SPLIT,
];

/// The intersection pass by gradient pool (the probe of shaded one-pass
/// frames), then split pool.
pub(crate) static INTERSECT_COMP: [[&&[u8]; 2]; 2] = [
    [
        &shaders::DEFERRED_INTERSECT_COMP,
        &shaders::DEFERRED_INTERSECT_COMP_POOL_SPLIT,
    ],
    [
        &shaders::DEFERRED_INTERSECT_COMP_GRAD_POOL,
        &shaders::DEFERRED_INTERSECT_COMP_GRAD_POOL_POOL_SPLIT,
    ],
];

/// The images between the stages (rgba32f each):
/// hit (world xyz, side: +1 / -1, 0 = no hit), normal (outward unit
/// normal, k1 per world unit), direction (k1 direction, k2).
pub struct DeferredTargets {
    pub width: u32,
    pub height: u32,
    pub hit: Image,
    pub normal: Image,
    pub direction: Image,
}

/// Bytes per pixel of the deferred images.
pub const DEFERRED_BYTES_PER_PIXEL: u64 = 48;

pub struct Deferred {
    dtype_code: u32,
    frame_layout: Arc<SetLayout>,
    volume_layout: Arc<SetLayout>,
    /// By pool buffers and corner packing.
    curvature: std::collections::HashMap<(u8, bool), PassPipeline>,
    shade: PassPipeline,
    /// Only for isosurfaces lit through deep shadow maps.
    shade_lit: Option<PassPipeline>,
    /// The flow iteration, and its variant reading the noise as history.
    flow_pass: Option<[PassPipeline; 2]>,
    /// The b -> a iteration's set (the pipelines' own sets serve a -> b:
    /// each cache always sees the same images, so no set is rewritten
    /// while a frame uses it).
    flow_back_set: Option<crate::gpu::CachedSet>,
    pub flow: Option<FlowState>,
    /// This frame's flow iterations and whether it resets the history.
    flow_frame: (usize, bool),
    pub targets: Option<DeferredTargets>,
    /// The curvature colour map's table (only while a style uses one)
    /// and the colours it holds.
    curvature_table: Option<(Buffer, Vec<[f64; 3]>)>,
    /// The 2D curvature TF's table (only while a style uses one).
    curvature_tf: Option<(Buffer, Vec<[f64; 4]>)>,
    /// The lit sphere map (only while a style uses one).
    sphere_map: Option<(Buffer, Vec<[f64; 3]>)>,
    /// Per frame slot, only once a frame asked for them: host copies of
    /// the three images (hit, normal + k1, direction + k2).
    aov: Vec<Option<[Buffer; 3]>>,
    /// This frame's choices (set by `prepare`).
    frame: DeferredFrame,
}

/// What one frame asks of the deferred pipeline.
#[derive(Clone, Copy, Default)]
struct DeferredFrame {
    /// Read the images back.
    aov: bool,
    /// The intersection pass was a one-pass frame's probe.
    probe: bool,
    /// The shading pass shades (`FramePlan::deferred_shades`).
    shades: bool,
    /// The shading pass reads the deep shadow map.
    lit: bool,
}

/// The deferred images of one frame on the host (`Frame::readback_aov`),
/// row-major from the top-left pixel.
#[derive(Clone, Debug, Default)]
pub struct Aov {
    /// World hit position, side (+1 / -1; 0: no hit).
    pub hit: Vec<[f32; 4]>,
    /// Outward unit normal, k1 (per world unit); zero without a gradient.
    pub normal_k1: Vec<[f32; 4]>,
    /// Unit k1 direction, k2 (per world unit).
    pub direction_k2: Vec<[f32; 4]>,
}

impl Deferred {
    pub fn new(
        gpu: &Gpu,
        dtype_code: u32,
        frame: &Arc<SetLayout>,
        volume: &Arc<SetLayout>,
    ) -> GpuResult<Self> {
        Ok(Deferred {
            dtype_code,
            frame_layout: frame.clone(),
            volume_layout: volume.clone(),
            curvature: Default::default(),
            shade: PassPipeline::compute(
                gpu,
                "deferred shading",
                shaders::DEFERRED_SHADE_COMP,
                &[frame],
                SHADE_BINDINGS,
                &[],
            )?,
            shade_lit: None,
            flow_pass: None,
            flow_back_set: None,
            flow: None,
            flow_frame: (0, false),
            targets: None,
            curvature_table: None,
            curvature_tf: None,
            sphere_map: None,
            aov: Vec::new(),
            frame: DeferredFrame::default(),
        })
    }

    /// The shading pass lit through deep shadow maps (`lit`), made only
    /// for such frames.
    pub fn ensure_lit(&mut self, gpu: &Gpu, lit: bool) -> GpuResult<()> {
        if !lit {
            self.shade_lit = None;
        } else if self.shade_lit.is_none() {
            self.shade_lit = Some(PassPipeline::compute(
                gpu,
                "deferred shading (lit through the deep shadow map)",
                shaders::DEFERRED_SHADE_COMP_LIT,
                &[&self.frame_layout],
                SHADE_BINDINGS,
                &[],
            )?);
        }
        Ok(())
    }

    /// The style's tables on the device (curvature colour map, 2D
    /// curvature TF, lit sphere map): each exists only while the style
    /// uses it and is uploaded again only when its entries change (with
    /// the scene, not per frame).
    pub fn ensure_style(
        &mut self,
        gpu: &Gpu,
        style: &crate::model::illustrate::Style,
    ) -> GpuResult<()> {
        let rgb = |c: &[f64; 3]| [c[0] as f32, c[1] as f32, c[2] as f32, 1.0];
        ensure_table(
            &mut self.curvature_table,
            gpu,
            "curvature_table",
            style.curvature_map.as_ref().map(|m| &m.table[..]),
            rgb,
        )?;
        ensure_table(
            &mut self.curvature_tf,
            gpu,
            "curvature_tf_table",
            style.curvature_tf.as_ref().map(|t| &t.table[..]),
            |c: &[f64; 4]| c.map(|x| x as f32),
        )?;
        ensure_table(
            &mut self.sphere_map,
            gpu,
            "sphere_map",
            style.sphere_map.as_ref().map(|m| &m.table[..]),
            rgb,
        )
    }

    /// The curvature flow's pipeline and history for this frame (none
    /// without a flow): `key` identifies the view; a new one resets the
    /// history. Returns whether this frame resets it.
    pub fn ensure_flow(
        &mut self,
        gpu: &Gpu,
        flow: Option<&crate::model::illustrate::CurvatureFlow>,
        key: impl FnOnce() -> Vec<u64>,
    ) -> GpuResult<()> {
        let Some(fl) = flow else {
            self.flow = None;
            self.flow_frame = (0, false);
            return Ok(());
        };
        let key = key();
        if self.flow_pass.is_none() {
            let p = |name: &str, reset: bool| {
                PassPipeline::compute(
                    gpu,
                    name,
                    shaders::DEFERRED_FLOW_COMP,
                    &[&self.frame_layout],
                    FLOW_BINDINGS,
                    &[(ids::RESET, reset as u32)],
                )
            };
            let pair = [
                p("curvature flow", false)?,
                p("curvature flow (reset)", true)?,
            ];
            self.flow_back_set = Some(crate::gpu::CachedSet::new(
                gpu,
                pair[0].set.layout(),
                "curvature flow (b -> a)",
            ));
            self.flow_pass = Some(pair);
        }
        let t = self.targets.as_ref().expect("ensure_flow before ensure");
        let (w, h) = (t.width, t.height);
        if self
            .flow
            .as_ref()
            .is_none_or(|f| f.a.width != w || f.a.height != h)
        {
            self.flow = None;
            let usage = vk::ImageUsageFlags::STORAGE;
            let f = vk::Format::R32G32B32A32_SFLOAT;
            self.flow = Some(FlowState {
                a: Image::new_2d(gpu, "flow_history_a", w, h, f, usage)?,
                b: Image::new_2d(gpu, "flow_history_b", w, h, f, usage)?,
                key: Vec::new(),
                iterations: 0,
            });
        }
        let n = fl.iterations_per_frame();
        let mut reset = false;
        if let Some(f) = self.flow.as_mut() {
            // New images hold no history (iterations 0); a new view
            // starts one.
            reset = f.iterations == 0 || f.key != key;
            if reset {
                f.key = key;
                f.iterations = 0;
            }
            f.iterations += n;
        }
        self.flow_frame = (n, reset);
        Ok(())
    }

    /// Iterations the curvature flow's history holds (0 without one).
    pub fn flow_iterations(&self) -> usize {
        self.flow.as_ref().map_or(0, |f| f.iterations)
    }

    /// Creates slot `slot`'s host buffers for the images (once).
    pub fn ensure_aov(&mut self, gpu: &Gpu, slot: usize) -> GpuResult<()> {
        let t = self.targets.as_ref().expect("ensure_aov before ensure");
        let bytes = t.width as u64 * t.height as u64 * 16;
        if self.aov.len() <= slot {
            self.aov.resize_with(slot + 1, || None);
        }
        if self.aov[slot].as_ref().map(|b| b[0].size) != Some(bytes) {
            let b = |name: &str| {
                Buffer::new(
                    gpu,
                    &format!("{name} (frame {slot})"),
                    bytes,
                    vk::BufferUsageFlags::TRANSFER_DST,
                    MemoryLocation::GpuToCpu,
                )
            };
            self.aov[slot] = Some([
                b("aov_hit_readback")?,
                b("aov_normal_readback")?,
                b("aov_direction_readback")?,
            ]);
        }
        Ok(())
    }

    /// Decodes slot `slot`'s AOV readback (after its frame completed).
    /// `probe`: only hit and normal were copied (direction: zeros).
    pub fn read_aov(&self, slot: usize, probe: bool) -> GpuResult<Aov> {
        let b = self.aov[slot]
            .as_ref()
            .expect("read_aov without ensure_aov");
        let dec = |buf: &Buffer| -> GpuResult<Vec<[f32; 4]>> {
            Ok(buf
                .read()?
                .chunks_exact(16)
                .map(|c| {
                    let f = |k: usize| {
                        f32::from_le_bytes([c[4 * k], c[4 * k + 1], c[4 * k + 2], c[4 * k + 3]])
                    };
                    [f(0), f(1), f(2), f(3)]
                })
                .collect())
        };
        let hit = dec(&b[0])?;
        Ok(Aov {
            normal_k1: dec(&b[1])?,
            direction_k2: if probe {
                vec![[0.0; 4]; hit.len()]
            } else {
                dec(&b[2])?
            },
            hit,
        })
    }

    /// Bytes held on the device, by name.
    pub fn memory(&self) -> Vec<(String, u64)> {
        let mut v = Vec::new();
        if let Some(t) = &self.targets {
            let b = t.width as u64 * t.height as u64 * 16;
            for n in [
                "deferred_hit",
                "deferred_normal_k1",
                "deferred_direction_k2",
            ] {
                v.push((n.to_string(), b));
            }
        }
        if let Some((b, _)) = &self.curvature_table {
            v.push((b.name.clone(), b.size));
        }
        if let Some((b, _)) = &self.curvature_tf {
            v.push((b.name.clone(), b.size));
        }
        if let Some((b, _)) = &self.sphere_map {
            v.push((b.name.clone(), b.size));
        }
        if let Some(f) = &self.flow {
            let b = f.a.width as u64 * f.a.height as u64 * 16;
            v.push(("flow_history_a".to_string(), b));
            v.push(("flow_history_b".to_string(), b));
        }
        for b in self.aov.iter().flatten().flatten() {
            v.push((b.name.clone(), b.size));
        }
        v
    }

    /// Creates the curvature pipeline and the images this frame needs.
    pub fn ensure(&mut self, gpu: &Gpu, width: u32, height: u32, pool: PoolForm) -> GpuResult<()> {
        let (pools, packed) = (pool.buffers, pool.packed);
        let pools = pools.clamp(1, 4);
        if !self.curvature.contains_key(&(pools, packed)) {
            let shared = [
                &self.frame_layout,
                // Without the gradient pool's module (deferred frames
                // shade from the curvature pass's normals).
                &self.volume_layout,
            ];
            let p = PassPipeline::compute(
                gpu,
                &format!(
                    "deferred curvature ({} pool buffer{}{})",
                    pools,
                    if pools > 1 { "s" } else { "" },
                    if packed { ", corner-packed" } else { "" }
                ),
                CURVATURE_COMP[(pools > 1) as usize],
                &shared,
                CURVATURE_BINDINGS,
                &[(ids::DTYPE, self.dtype_code), (ids::PACKED, packed as u32)],
            )?;
            self.curvature.insert((pools, packed), p);
        }
        if self.targets.as_ref().map(|t| (t.width, t.height)) != Some((width, height)) {
            self.targets = None;
            let usage = vk::ImageUsageFlags::STORAGE | vk::ImageUsageFlags::TRANSFER_SRC;
            let f = vk::Format::R32G32B32A32_SFLOAT;
            let img = |name: &str| Image::new_2d(gpu, name, width, height, f, usage);
            self.targets = Some(DeferredTargets {
                width,
                height,
                hit: img("deferred_hit")?,
                normal: img("deferred_normal_k1")?,
                direction: img("deferred_direction_k2")?,
            });
        }
        Ok(())
    }

    /// Adds the curvature and shading passes (after the intersection pass);
    /// `probe`: neither (the intersection pass was a one-pass frame's
    /// probe), only the hit and normal images' readback; `lit`: the
    /// shading pass runs (shading on, or a style: unshaded frames without
    /// one keep the intersection pass's flat colour, as the reference).
    #[allow(clippy::too_many_arguments)]
    pub fn add<'a>(
        &'a self,
        graph: &mut Graph<'a>,
        io: &FrameIo<'a>,
        pool: PoolForm,
        aov: bool,
        probe: bool,
        lit: bool,
        tf_table: &'a Buffer,
        dsm: Option<(&'a Buffer, &'a Buffer)>,
    ) -> GpuResult<()> {
        let (pools, packed) = (pool.buffers, pool.packed);
        let d = self
            .targets
            .as_ref()
            .expect("Deferred::add before Deferred::ensure");
        if probe {
            return self.add_readback(graph, io, d, 2);
        }
        let curv = self
            .curvature
            .get(&(pools.clamp(1, 4), packed))
            .expect("curvature pipeline before Deferred::ensure");
        let r = io.residency;
        let c = Stages::Compute;
        let (read, write) = (Access::StorageRead(c), Access::StorageWrite(c));
        let mut cd = Decl::new();
        cd.image("hit_image", &d.hit, read)
            .image_overwritten("normal_image", &d.normal, write)
            .image_overwritten("direction_image", &d.direction, write)
            .uses_all(r.sampled_by(c, false));
        let set = curv.set.get(&cd.binds)?;
        let cu = cd.uses;
        let (frame_set, volume_set) = (io.frame_set, r.volume_set(io.slot));
        let gpu = io.gpu;
        let (w, h) = (d.width, d.height);
        let pipeline = &curv.pipeline;
        graph.pass("curvature").step(&cu, move |cmd| {
            pipeline.bind(cmd, &[frame_set, volume_set, &*set]);
            gpu.dispatch_8x8(cmd, w, h);
        });
        // Curvature flow: the frame's iterations, a -> b -> a ...
        if let (Some(fs), Some(fp), (n, _)) = (&self.flow, &self.flow_pass, self.flow_frame) {
            // One iteration reads the curvature images and src, writes dst.
            let decl = |src: &'a Image, dst: &'a Image| {
                let mut fd = Decl::new();
                fd.image("hit_image", &d.hit, read)
                    .image("normal_image", &d.normal, read)
                    .image("direction_image", &d.direction, read)
                    .image("flow_prev", src, read)
                    .image_overwritten("flow_next", dst, write);
                fd
            };
            let pass = graph.pass("curvature flow");
            for i in 0..n {
                let (src, dst) = if i % 2 == 0 {
                    (&fs.a, &fs.b)
                } else {
                    (&fs.b, &fs.a)
                };
                // The first iteration after a reset reads the noise.
                let p = &fp[(i == 0 && self.flow_frame.1) as usize];
                let cache = match (i % 2, &self.flow_back_set) {
                    (1, Some(b)) => b,
                    _ => &p.set,
                };
                let fd = decl(src, dst);
                let set = cache.get(&fd.binds)?;
                let pipe = &p.pipeline;
                pass.step(&fd.uses, move |cmd| {
                    pipe.bind(cmd, &[frame_set, &*set]);
                    gpu.dispatch_8x8(cmd, w, h);
                });
            }
        }
        let shade_pass = match (dsm, self.shade_lit.as_ref()) {
            (Some(_), Some(p)) => p,
            (None, _) => &self.shade,
            (Some(_), None) => panic!("lit deferred shading without its pipeline"),
        };
        let mut sd = Decl::new();
        sd.image("hit_image", &d.hit, read)
            .image("normal_image", &d.normal, read)
            .image("direction_image", &d.direction, read)
            .image("compositing_buffer", &io.targets.compositing, write);
        // A style's table, or the TF table filling the binding where the
        // frame has no such style (the shader reads no table then).
        for (name, table) in [
            ("CurvatureTable", &self.curvature_table),
            ("SphereMap", &self.sphere_map),
        ] {
            match table {
                Some((b, _)) => sd.buffer(name, b, read),
                None => sd.filler(name, tf_table, read),
            };
        }
        match &self.curvature_tf {
            Some((b, _)) => sd.buffer("CurvatureTf", b, read),
            None => sd.filler("CurvatureTf", tf_table, read),
        };
        match &self.flow {
            Some(f) => sd.image("flow_image", &f.a, read),
            None => sd.filler_image("flow_image", &d.hit, read),
        };
        if let Some((index, nodes)) = dsm {
            sd.buffer("DsmIndex", index, read)
                .buffer("DsmNodes", nodes, read);
        }
        let sset = shade_pass.set.get(&sd.binds)?;
        let su = sd.uses;
        let shade = &shade_pass.pipeline;
        if lit {
            graph.pass("shade").step(&su, move |cmd| {
                shade.bind(cmd, &[frame_set, &*sset]);
                gpu.dispatch_8x8(cmd, w, h);
            });
        }
        if aov {
            self.add_readback(graph, io, d, 3)?;
        }
        Ok(())
    }

    /// The first `n` images (hit, normal, direction) to the frame slot's
    /// host buffers.
    fn add_readback<'a>(
        &'a self,
        graph: &mut Graph<'a>,
        io: &FrameIo<'a>,
        d: &'a DeferredTargets,
        n: usize,
    ) -> GpuResult<()> {
        let b = self.aov[io.slot]
            .as_ref()
            .expect("AOV readback before Deferred::ensure_aov");
        let imgs = [&d.hit, &d.normal, &d.direction];
        let mut copy = Vec::new();
        let mut host = Vec::new();
        for (img, buf) in imgs.iter().zip(b).take(n) {
            copy.push(uses(*img, Access::TransferSrc));
            copy.push(overwrites(buf, Access::TransferDst));
            host.push(uses(buf, Access::HostRead));
        }
        graph
            .pass("aov readback")
            .step(&copy, move |cmd| {
                for (img, buf) in imgs.iter().zip(b).take(n) {
                    img.copy_to_buffer(cmd, buf);
                }
            })
            .step(&host, |_| {});
        Ok(())
    }
}

/// A style table in `slot`: none without `table`; uploaded (rgba32f per
/// entry) when `table` differs from the entries it holds.
fn ensure_table<T: Clone + PartialEq>(
    slot: &mut Option<(Buffer, Vec<T>)>,
    gpu: &Gpu,
    name: &str,
    table: Option<&[T]>,
    rgba: impl Fn(&T) -> [f32; 4],
) -> GpuResult<()> {
    let Some(table) = table else {
        *slot = None;
        return Ok(());
    };
    if slot.as_ref().is_some_and(|s| s.1 == table) {
        return Ok(());
    }
    let bytes: Vec<u8> = table
        .iter()
        .flat_map(&rgba)
        .flat_map(|x| x.to_le_bytes())
        .collect();
    let buf = Buffer::upload(gpu, name, &bytes, vk::BufferUsageFlags::STORAGE_BUFFER)?;
    *slot = Some((buf, table.to_vec()));
    Ok(())
}

/// The curvature flow's history holds for one view of one surface: the
/// camera, the surface, the step, the value map, the volume and the flow.
fn flow_key(f: &super::Frame, fl: &crate::model::illustrate::CurvatureFlow) -> Vec<u64> {
    let (c, s) = (f.camera, f.settings);
    let mut key: Vec<u64> = [c.eye, c.target, c.up]
        .iter()
        .flat_map(|v| v.to_array())
        .chain([
            c.fov_y,
            s.iso_value,
            s.step,
            f.value_map.slope,
            f.value_map.intercept,
        ])
        .chain(f.volume.spacing)
        .chain([f.volume.range.0, f.volume.range.1])
        .map(f64::to_bits)
        .collect();
    key.extend(f.volume.dims.map(|x| x as u64));
    key.extend([fl.blend.to_bits(), fl.length.to_bits(), fl.along_k2 as u64]);
    key
}

impl Feature for Deferred {
    fn prepare(&mut self, cx: &Prepare, _board: &Board) -> GpuResult<()> {
        let (f, plan, s) = (cx.frame, cx.plan, cx.frame.settings);
        let deferred = plan.deferred();
        self.ensure(cx.gpu, s.width, s.height, plan.pool)?;
        self.ensure_style(cx.gpu, &s.style)?;
        self.ensure_lit(cx.gpu, deferred && plan.lit_surfaces())?;
        let flow = s.style.curvature_flow.as_ref().filter(|_| deferred);
        self.ensure_flow(cx.gpu, flow, || {
            flow.map_or(Vec::new(), |fl| flow_key(f, fl))
        })?;
        if plan.read_aov {
            self.ensure_aov(cx.gpu, cx.slot)?;
        }
        self.frame = DeferredFrame {
            aov: plan.read_aov,
            probe: plan.probe,
            shades: plan.deferred_shades(s),
            lit: plan.lit_surfaces() && !plan.probe,
        };
        Ok(())
    }
    fn publish<'a>(&'a self, board: &mut Board<'a>) {
        board.hit = self.targets.as_ref().map(|t| (&t.hit, &t.normal));
    }
    fn record<'a>(
        &'a self,
        graph: &mut Graph<'a>,
        io: &FrameIo<'a>,
        board: &Board<'a>,
    ) -> GpuResult<()> {
        let d = self.frame;
        let pool = io.plan.pool;
        let dsm = board.dsm.filter(|_| d.lit);
        self.add(graph, io, pool, d.aov, d.probe, d.shades, board.tf(), dsm)
    }
    fn memory(&self) -> Vec<(String, u64)> {
        Deferred::memory(self)
    }
}
