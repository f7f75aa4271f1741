//! The memory report of `rtvg mem` and `--mem-report`: where every device
//! byte goes, with the brick pool broken down by level, the last frame's
//! plan (`FramePlan::summary`, as text), and what each feature adds
//! (`Feature::report`: the shadow volume, the deep shadow map).

use super::Residency;
use crate::gpu::Gpu;

#[derive(Clone, Debug, serde::Serialize)]
pub struct LevelReport {
    pub level: usize,
    pub dims: [usize; 3],
    pub bricks: [usize; 3],
    /// Pool slots holding bricks of this level.
    pub resident: usize,
}

/// The pool after one frame of a camera path.
#[derive(Clone, Debug, serde::Serialize)]
pub struct PathFrame {
    pub frame: usize,
    pub azimuth_offset: f64,
    pub occupied_slots: usize,
    /// Occupied slots per pyramid level.
    pub by_level: Vec<usize>,
    pub uploaded_bytes: u64,
    pub evicted: usize,
    pub frame_ms: f64,
}

impl PathFrame {
    pub fn new(
        r: &Residency,
        frame: usize,
        azimuth_offset: f64,
        uploaded_bytes: u64,
        evicted: usize,
        frame_ms: f64,
    ) -> Self {
        let mut by_level = vec![0; r.layout().levels.len()];
        for (l, _) in r.slot_owners().flatten() {
            by_level[l] += 1;
        }
        PathFrame {
            frame,
            azimuth_offset,
            occupied_slots: by_level.iter().sum(),
            by_level,
            uploaded_bytes,
            evicted,
            frame_ms,
        }
    }
}

#[derive(Clone, Debug, serde::Serialize)]
pub struct Allocation {
    pub name: String,
    pub bytes: u64,
}

#[derive(Clone, Debug, serde::Serialize)]
pub struct MemReport {
    pub device: String,
    /// The last frame's plan (`FramePlan::summary`): what it computed and
    /// which passes ran.
    #[serde(skip_serializing_if = "String::is_empty")]
    pub plan: String,
    pub volume_dims: [usize; 3],
    pub volume_dtype: String,
    /// Bytes of the volume's voxels at full resolution.
    pub volume_bytes: u64,
    pub brick_size: usize,
    pub apron: usize,
    pub slot_edge: usize,
    pub slot_bytes: usize,
    /// Slots are corner-packed (each voxel with its +x, +y, +x+y
    /// neighbours) rather than in storage order.
    pub corner_packed: bool,
    /// Storage buffers the pool spans.
    pub pool_buffers: usize,
    pub budget_bytes: u64,
    pub pool_slots: usize,
    pub pool_bytes: u64,
    pub occupied_slots: usize,
    /// Bytes of the bricks resident in the pool (occupied slots).
    pub resident_bytes: u64,
    pub levels: Vec<LevelReport>,
    pub virtual_bricks: usize,
    pub active_bricks: usize,
    pub empty_bricks: usize,
    pub constant_bricks: usize,
    pub index_texture_bytes: u64,
    pub uploaded_bytes_total: u64,
    pub uploaded_bytes_last_frame: u64,
    pub evictions: u64,
    /// Per frame of a camera path (`rtvg mem --path N`).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub path: Vec<PathFrame>,
    /// Volume illumination: the shadow volume's pool (frames with one).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub shadow_volume: Option<ShadowVolumeReport>,
    /// Volume illumination: the deep shadow map (frames with one).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub deep_shadow_map: Option<crate::model::dsm_layout::DsmStats>,
    /// Per light position of a light path (`rtvg mem --light-path N`):
    /// the deep shadow map each built.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub light_path: Vec<LightPathFrame>,
    /// Every live device allocation (gpu-allocator), by name.
    pub allocations: Vec<Allocation>,
    pub allocated_bytes_total: u64,
}

/// One light position of `rtvg mem --light-path`.
#[derive(Clone, Debug, serde::Serialize)]
pub struct LightPathFrame {
    pub index: usize,
    /// The lights turned by this many degrees.
    pub degrees: f64,
    pub tiles_built: u32,
    pub bricks_used: u32,
    pub node_bytes: u64,
    pub mean_layers: f64,
    pub epsilon: f64,
    pub refused: u64,
    pub build_ms: f64,
}

/// The shadow volume's pool (src/render/light.rs).
#[derive(Clone, Debug, serde::Serialize)]
pub struct ShadowVolumeReport {
    /// Lattice spacing (voxels).
    pub cell: u32,
    pub points_per_slot: u32,
    /// One slot per active brick.
    pub slots: u32,
    pub lights: u32,
    /// Each point's visibility past the scene's meshes follows the depths.
    pub mesh_visibility: bool,
    pub pool_bytes: u64,
    /// Times it was computed so far.
    pub computed: u64,
}

impl MemReport {
    pub fn new(gpu: &Gpu, r: &Residency, volume_bytes: u64) -> MemReport {
        let lay = r.layout();
        let mut levels: Vec<LevelReport> = lay
            .levels
            .iter()
            .enumerate()
            .map(|(level, l)| LevelReport {
                level,
                dims: l.dims,
                bricks: l.grid,
                resident: 0,
            })
            .collect();
        let mut occupied = 0;
        for (l, _) in r.slot_owners().flatten() {
            levels[l].resident += 1;
            occupied += 1;
        }
        let mut allocations: Vec<Allocation> = gpu
            .live_allocations()
            .into_iter()
            .map(|(name, bytes)| Allocation { name, bytes })
            .collect();
        allocations.sort_by(|a, b| b.bytes.cmp(&a.bytes).then(a.name.cmp(&b.name)));
        let c = r.classification;
        MemReport {
            device: gpu.device_name.clone(),
            plan: String::new(),
            volume_dims: lay.levels[0].dims,
            volume_dtype: r.source.dtype().to_string(),
            volume_bytes,
            brick_size: lay.brick,
            apron: lay.apron,
            slot_edge: lay.slot_edge(),
            slot_bytes: r.slot_bytes,
            corner_packed: r.packed,
            pool_buffers: r.pool.len(),
            budget_bytes: r.budget,
            pool_slots: r.slots,
            pool_bytes: r.pool_bytes(),
            occupied_slots: occupied,
            resident_bytes: (occupied * r.slot_bytes) as u64,
            levels,
            virtual_bricks: c.bricks,
            active_bricks: c.active,
            empty_bricks: c.empty,
            constant_bricks: c.constant,
            index_texture_bytes: r.index.size + r.index_values.size,
            uploaded_bytes_total: r.uploaded_bytes,
            uploaded_bytes_last_frame: r.last_upload_bytes,
            evictions: r.evictions(),
            shadow_volume: None,
            deep_shadow_map: None,
            light_path: Vec::new(),
            allocated_bytes_total: allocations.iter().map(|a| a.bytes).sum(),
            allocations,
            path: Vec::new(),
        }
    }

    /// The occupancy and upload plot of the camera path.
    /// The light path's deep shadow maps (the camera path plot's twin):
    /// node bricks and tiles built, node MiB and layers per tile, build ms.
    pub fn plot_light_path(&self, path: &std::path::Path) -> image::ImageResult<()> {
        use super::plot::{plot_png, Panel};
        let f = &self.light_path;
        let col = |g: &dyn Fn(&LightPathFrame) -> f64| f.iter().map(g).collect::<Vec<f64>>();
        let last = f.last().map_or(0.0, |x| x.degrees);
        let x = Some(("LIGHT DEGREES", 0.0, last));
        let panels = [
            Panel {
                title: "NODE BRICKS AND TILES BUILT",
                series: vec![
                    ("BRICKS", col(&|x| x.bricks_used as f64)),
                    ("TILES", col(&|x| x.tiles_built as f64)),
                ],
                x,
            },
            Panel {
                title: "NODE MIB AND LAYERS PER TILE",
                series: vec![
                    ("MIB", col(&|x| x.node_bytes as f64 / (1 << 20) as f64)),
                    ("LAYERS", col(&|x| x.mean_layers)),
                ],
                x,
            },
            Panel {
                title: "BUILD MS",
                series: vec![("BUILD MS", col(&|x| x.build_ms))],
                x,
            },
        ];
        let title = match &self.deep_shadow_map {
            Some(d) => format!(
                "DEEP SHADOW MAP: {} FACE(S) {}X{}, {} KIB BRICKS, BUDGET {:.0} MIB",
                d.faces,
                d.resolution,
                d.resolution,
                d.brick_bytes / 1024,
                d.budget_bytes as f64 / (1 << 20) as f64
            ),
            None => "DEEP SHADOW MAP".to_string(),
        };
        plot_png(path, &title, &panels)
    }

    pub fn plot(&self, path: &std::path::Path) -> image::ImageResult<()> {
        use super::plot::{plot_png, Panel};
        let levels = self.levels.len();
        let mut occ = vec![(
            "TOTAL",
            self.path
                .iter()
                .map(|f| f.occupied_slots as f64)
                .collect::<Vec<_>>(),
        )];
        let names: Vec<String> = (0..levels).map(|l| format!("LEVEL {l}")).collect();
        for (l, name) in names.iter().enumerate() {
            let v: Vec<f64> = self.path.iter().map(|f| f.by_level[l] as f64).collect();
            if v.iter().any(|&x| x > 0.0) {
                occ.push((name.as_str(), v));
            }
        }
        let mib = |b: u64| b as f64 / (1 << 20) as f64;
        let uploads = vec![
            (
                "UPLOAD MIB",
                self.path.iter().map(|f| mib(f.uploaded_bytes)).collect(),
            ),
            (
                "EVICTED",
                self.path.iter().map(|f| f.evicted as f64).collect(),
            ),
        ];
        let title = format!(
            "BRICK POOL: {} SLOTS OF {} KIB, BUDGET {:.0} MIB",
            self.pool_slots,
            self.slot_bytes / 1024,
            mib(self.budget_bytes)
        );
        plot_png(
            path,
            &title,
            &[
                Panel {
                    title: "OCCUPIED SLOTS BY LEVEL",
                    series: occ,
                    x: None,
                },
                Panel {
                    title: "UPLOADED MIB AND EVICTED BRICKS PER FRAME",
                    series: uploads,
                    x: None,
                },
            ],
        )
    }

    pub fn text(&self) -> String {
        let mib = |b: u64| b as f64 / (1 << 20) as f64;
        let mut s = format!(
            "memory on {}\n{}  volume          {:?} {} = {:.2} MiB\n  bricks          {}^3 payload + {} apron = {}^3 slots of {} bytes{}\n",
            self.device,
            if self.plan.is_empty() {
                String::new()
            } else {
                format!("  plan            {}\n", self.plan)
            },
            self.volume_dims,
            self.volume_dtype,
            mib(self.volume_bytes),
            self.brick_size,
            self.apron,
            self.slot_edge,
            self.slot_bytes,
            if self.corner_packed {
                ", corner-packed (each voxel with its +x, +y, +x+y neighbours: 4x the bytes, 2 or 4 reads per sample instead of 8)"
            } else {
                ""
            }
        );
        s += &format!(
            "  brick pool      {} slots = {:.2} MiB{} (budget {:.2} MiB), {} occupied = {:.2} MiB resident ({:.1}% of the volume's bytes)\n",
            self.pool_slots,
            mib(self.pool_bytes),
            if self.pool_buffers > 1 {
                format!(" in {} buffers", self.pool_buffers)
            } else {
                String::new()
            },
            mib(self.budget_bytes),
            self.occupied_slots,
            mib(self.resident_bytes),
            100.0 * self.resident_bytes as f64 / self.volume_bytes.max(1) as f64
        );
        s += &format!(
            "  classification  {} virtual bricks: {} active, {} empty (skipped), {} constant\n",
            self.virtual_bricks, self.active_bricks, self.empty_bricks, self.constant_bricks
        );
        s += "  levels          level  dims              bricks        resident\n";
        for l in &self.levels {
            s += &format!(
                "                  {:>5}  {:<16}  {:<12}  {:>8}\n",
                l.level,
                format!("{}x{}x{}", l.dims[0], l.dims[1], l.dims[2]),
                format!("{}x{}x{}", l.bricks[0], l.bricks[1], l.bricks[2]),
                l.resident
            );
        }
        s += &format!(
            "  index texture   {:.3} MiB\n  uploads         {:.2} MiB total, {:.2} MiB last frame, {} evictions\n",
            mib(self.index_texture_bytes),
            mib(self.uploaded_bytes_total),
            mib(self.uploaded_bytes_last_frame),
            self.evictions
        );
        if let Some(d) = &self.deep_shadow_map {
            s += &format!(
                "  deep shadow map {} face(s) x {}^2 texels, tiles of {}^2: {} of {} built (the rest see no active brick), layers per tile {}\n                  node bricks: {} used ({} B each, {} nodes per texel), {} free in the budget of {:.2} MiB, {} refused{}\n                  {:.2} MiB nodes + {:.3} MiB index, epsilon {}, built {} time{} ({:.1} ms, {} layer passes)\n",
                d.faces,
                d.resolution,
                d.tile,
                d.tiles_built,
                d.tiles,
                d.layer_histogram
                    .iter()
                    .enumerate()
                    .filter(|(_, &n)| n > 0)
                    .map(|(l, n)| format!("{}: {n} tiles", l + 1))
                    .collect::<Vec<_>>()
                    .join(", "),
                d.bricks_used,
                d.brick_bytes,
                d.nodes_per_layer,
                d.bricks_free,
                mib(d.budget_bytes),
                d.refused,
                if d.epsilon > d.epsilon_asked {
                    format!(" (epsilon raised from {})", d.epsilon_asked)
                } else {
                    String::new()
                },
                mib(d.node_bytes),
                mib(d.index_bytes),
                d.epsilon,
                d.builds,
                if d.builds == 1 { "" } else { "s" },
                d.build_ms,
                d.layer_passes
            );
            s += &if d.ray_setup {
                format!(
                    "                  light rays set up from the active bricks' faces ({:.1} ms, {:.2} MiB during the build)\n",
                    d.setup_ms,
                    mib(d.setup_bytes)
                )
            } else {
                "                  light rays set up by the volume box (no fragment-stage atomics, or turned off)\n"
                    .to_string()
            };
            for g in &d.indirect {
                s += &format!(
                    "                  indirect light (multiple scattering) of light {}: {}x{} texels x {} slices = {:.2} MiB, in the node pool after the bricks\n",
                    g.light + 1,
                    g.n,
                    g.n,
                    g.slices,
                    mib(g.bytes)
                );
            }
        }
        if let Some(sv) = &self.shadow_volume {
            s += &format!(
                "  shadow volume   {} slots (one per active brick) x {} points (lattice every {} voxels) x {} light{}{} = {:.2} MiB, computed {} time{}\n",
                sv.slots,
                sv.points_per_slot,
                sv.cell,
                sv.lights,
                if sv.lights == 1 { "" } else { "s" },
                if sv.mesh_visibility {
                    " x (depth, mesh visibility)"
                } else {
                    ""
                },
                mib(sv.pool_bytes),
                sv.computed,
                if sv.computed == 1 { "" } else { "s" }
            );
        }
        s += &format!(
            "  device allocations ({:.2} MiB):\n",
            mib(self.allocated_bytes_total)
        );
        for a in &self.allocations {
            s += &format!("    {:>10.3} MiB  {}\n", mib(a.bytes), a.name);
        }
        s
    }
}
