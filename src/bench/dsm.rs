//! The deep shadow map's bench columns: light moves (each rebuilds the
//! map) with the default build and with its alternatives.

use super::{median, turn_lights, BenchOptions};
use crate::gpu::GpuResult;
use crate::model::dsm_layout::LayerCount;
use crate::model::Frame;
use crate::model::RenderSettings;
use crate::render::dsm::BuildOptions;
use crate::render::Renderer;
use crate::scene::Scene;

/// A deep shadow map's bench columns.
#[derive(Clone, Copy, Debug, serde::Serialize)]
pub struct DsmRow {
    /// The epsilon asked and the one built (raised when the budget refused).
    pub epsilon: f64,
    pub epsilon_built: f64,
    pub resolution: u32,
    pub tile: u32,
    /// Median build time over light moves (each rebuilds the map).
    pub build_ms: f64,
    pub light_move_ms: f64,
    pub node_bytes: u64,
    pub bricks: u32,
    pub mean_layers: f64,
    /// The light's ray setup's share of a build (from the active bricks'
    /// faces), and the median build time of the alternatives: the rays
    /// from the volume box alone, and the layer count by occlusion
    /// queries instead of the atomic counter (the same map).
    pub setup_ms: f64,
    pub build_box_ms: f64,
    pub build_query_ms: f64,
}

/// Light moves with the build `b`: each light-move frame's ms and each
/// build's ms.
fn light_moves(
    renderer: &mut Renderer,
    scene: &Scene,
    settings: &RenderSettings,
    opts: &BenchOptions,
    b: BuildOptions,
) -> GpuResult<(Vec<f64>, Vec<f64>)> {
    renderer.dsm_build = b;
    let (mut frames, mut builds) = (Vec::new(), Vec::new());
    for i in 0..opts.frames.clamp(1, 3) {
        let mut s = settings.clone();
        turn_lights(&mut s, 0.5 * (i + 1) as f64);
        let cam = scene.orbited(0.0);
        let out = renderer.render(&Frame {
            readback_hdr: false,
            ..scene.frame(&cam, &s)
        })?;
        frames.push(out.frame_ms);
        if let Some(d) = renderer.deep_shadow_map() {
            builds.push(d.build_ms);
        }
    }
    renderer.dsm_build = BuildOptions::default();
    Ok((frames, builds))
}

/// The row's deep-shadow-map columns (None: the frame has no map), after
/// the renderer rendered `settings` once.
pub(super) fn row(
    renderer: &mut Renderer,
    scene: &Scene,
    settings: &RenderSettings,
    opts: &BenchOptions,
) -> GpuResult<Option<DsmRow>> {
    let Some(first_build) = renderer.deep_shadow_map().cloned() else {
        return Ok(None);
    };
    let (mut lm, mut bm) = light_moves(renderer, scene, settings, opts, BuildOptions::default())?;
    let setup_ms = renderer.deep_shadow_map().map_or(f64::NAN, |d| d.setup_ms);
    // The build's alternatives, over the same light moves.
    let (_, mut bb) = light_moves(
        renderer,
        scene,
        settings,
        opts,
        BuildOptions {
            ray_setup: false,
            ..Default::default()
        },
    )?;
    let (_, mut bq) = light_moves(
        renderer,
        scene,
        settings,
        opts,
        BuildOptions {
            layer_count: LayerCount::OcclusionQuery,
            ..Default::default()
        },
    )?;
    let (e, r, t) = match settings.scattering.as_ref().map(|sc| sc.shadows) {
        Some(crate::model::scatter::Shadows::Deep {
            epsilon,
            resolution,
            tile,
            ..
        }) => (epsilon, resolution, tile),
        _ => (f64::NAN, 0, 0),
    };
    Ok(Some(DsmRow {
        epsilon: e,
        epsilon_built: first_build.epsilon,
        resolution: r,
        tile: t,
        build_ms: median(&mut bm),
        light_move_ms: median(&mut lm),
        node_bytes: first_build.node_bytes,
        bricks: first_build.bricks_used,
        mean_layers: first_build.mean_layers(),
        setup_ms,
        build_box_ms: median(&mut bb),
        build_query_ms: median(&mut bq),
    }))
}
