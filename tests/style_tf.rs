//! Style transfer functions and lit sphere maps in DVR and hybrid frames
//! [Bruckner & Groeller 07] (`[style] style_tf`, `sphere_map`,
//! `style_contours`): blending between nodes against its formula on a
//! ramp whose every ray sees one value, and every mode against the CPU
//! reference (the f64 twin in src/reference/mod.rs).

use crate::common;

use common::{diffs, discrete, finish, gpu, orbit, stats, Case};
use rtvg::model::illustrate::{SphereMap, Style, StyleTf};
use rtvg::model::Camera;
use rtvg::model::{BlendMode, Gradients, Isosurface};
use rtvg::render::Renderer;
use rtvg::tf::{ControlPoint, TransferFunction};
use rtvg::volume::{Generated, GeneratedKind, Volume, VoxelData};
use std::path::Path;

/// A test style: colour c (1 - 0.8 |nx|), symmetric in x and linear in
/// |nx| on either side of 0, so bilinear lookups at pixel centres on one
/// side are exact.
fn rim_map(name: &str, c: [f64; 3]) -> SphereMap {
    let n = 64;
    let mut table = Vec::with_capacity(n * n);
    for _y in 0..n {
        for x in 0..n {
            let nx = (x as f64 + 0.5) / n as f64 * 2.0 - 1.0;
            table.push(c.map(|k| k * (1.0 - 0.8 * nx.abs())));
        }
    }
    SphereMap {
        size: n,
        table,
        source: name.into(),
    }
}

fn flat_tf(lo: f64, hi: f64, opacity: f64) -> TransferFunction {
    let cp = |value| ControlPoint {
        value,
        color: [1.0; 3],
        opacity,
    };
    TransferFunction::new(vec![cp(lo), cp(hi)]).unwrap()
}

/// A slab 64 x 64 x 4 voxels whose value is the x index, seen down -z by
/// a camera 1 degree wide and far away (rays within 0.5 degrees of the
/// axis): each ray meets one value (to 4 tan(0.5 deg) = 0.035 voxel) and
/// the gradient (1 per voxel along +x) gives every sample the eye-space
/// normal (+-1, 0). With style_gradient 2 the lookup radius is 1/2, where
/// the styles are c (1 - 0.4) = 0.6 c. Nodes at 16 (A), 32 (B), 48 (A):
/// the pixel's colour over its alpha is the style mix at its value.
///
/// Tolerance, per channel of colour / alpha: the TF table (4096 entries
/// over the domain [0, 63]) interpolates the node coordinate exactly but
/// in the entries holding a node, off by at most bin / 4 / 16 = 2.4e-5;
/// the value's spread along a ray, 0.035 voxel, moves the coordinate by at
/// most 0.035 / 16 = 2.2e-3 where the ray straddles a node (elsewhere the
/// mix is linear along the ray and averages to the mid-value); times the
/// styles' largest difference (0.6 * 0.8 = 0.48): 1.1e-3, plus f32
/// rounding over the 8 samples (~1e-6). Bound 1.5e-3.
#[test]
fn style_tf_blends_linearly_between_nodes() {
    let gpu = gpu();
    let (nx, ny, nz) = (64usize, 64usize, 4usize);
    let mut d = Vec::with_capacity(nx * ny * nz);
    for _z in 0..nz {
        for _y in 0..ny {
            for x in 0..nx {
                d.push(x as f32);
            }
        }
    }
    let v = Volume::new(Path::new("ramp"), [nx, ny, nz], [1.0; 3], VoxelData::F32(d)).unwrap();
    let tf = flat_tf(0.0, 63.0, 0.3);
    let a = rim_map("a", [0.9, 0.5, 0.1]);
    let b = rim_map("b", [0.1, 0.4, 0.9]);
    let st = StyleTf::new(vec![
        (16.0, a.clone()),
        (32.0, b.clone()),
        (48.0, a.clone()),
    ])
    .unwrap();
    assert_eq!(st.layers.len(), 2, "node styles share layers");
    let mut s = common::settings(64, 64, 0.5);
    s.style = Style {
        style_tf: Some(st.clone()),
        style_gradient: Some(2.0),
        ..Default::default()
    };
    // Looking down -z with +x to the right and +y up (azimuth -90).
    let centre = 0.5 * (v.box_min() + v.box_max());
    // One voxel per pixel at the slab's middle plane: column i sees value
    // i, so nodes and half-way points fall on pixel centres.
    let mut cam = Camera::orbit(centre, -90.0, 90.0, 32.0 / 0.5f64.to_radians().tan(), 1.0);
    cam.far = cam.far.max(1e5);
    let (right, up, _) = cam.basis();
    assert!((right - glam::DVec3::X).length() < 1e-9 && (up - glam::DVec3::Y).length() < 1e-9);
    let mut r = Renderer::new(&gpu, &v).unwrap();
    let case = Case::new(&v, &tf, cam, s.clone());
    let out = case.render(&mut r);
    let (mut worst_node, mut worst_mid, mut worst) = (0f64, 0f64, 0f64);
    let (mut nodes_seen, mut mids_seen, mut measured) = (0, 0, 0);
    for y in 8..56u32 {
        for x in 0..64u32 {
            let p = out.hdr[(y * 64 + x) as usize];
            if p[3] < 0.1 {
                continue;
            }
            // The ray's value where it crosses the slab's middle plane.
            let dir = cam.ray_dir(x as f64, y as f64, 64, 64);
            let t = (centre.z - cam.eye.z) / dir.z;
            let val = v.sample(cam.eye + dir * t);
            if !(8.0..=56.0).contains(&val) {
                continue;
            }
            let want = st.color(st.node_coord(val), 0.5, 0.0);
            let e = (0..3)
                .map(|k| (p[k] as f64 / p[3] as f64 - want[k]).abs())
                .fold(0.0, f64::max);
            measured += 1;
            worst = worst.max(e);
            // At a node: the pure style; half way: the even mix.
            let f = st.node_coord(val);
            if (f - f.round()).abs() * 16.0 < 0.05 {
                nodes_seen += 1;
                // The pure style, within the node coordinate's distance
                // from the node times the styles' largest difference.
                let pure = if f.round() as usize == 1 { &b } else { &a };
                let q = pure.lookup(0.5, 0.0);
                let ep = (0..3)
                    .map(|k| (p[k] as f64 / p[3] as f64 - q[k]).abs())
                    .fold(0.0, f64::max);
                worst_node = worst_node.max(ep);
                assert!(
                    ep < 1.5e-3 + 0.48 * (f - f.round()).abs(),
                    "at a node: {ep:.2e}"
                );
            } else if ((f - f.floor()) - 0.5).abs() * 16.0 < 0.05 {
                mids_seen += 1;
                worst_mid = worst_mid.max(e);
            }
        }
    }
    println!(
        "style TF on a ramp: {measured} px, colour / alpha vs the formula max {worst:.2e}; at nodes ({nodes_seen} px) vs the pure style {worst_node:.2e}; half way ({mids_seen} px) vs the even mix {worst_mid:.2e}"
    );
    assert!(
        measured > 1000 && nodes_seen > 100 && mids_seen > 50,
        "{measured} px, {nodes_seen} at nodes, {mids_seen} half way"
    );
    assert!(worst < 1.5e-3, "max {worst:.2e}");
    drop(r);
    finish(gpu);
}

fn ml(n: usize) -> Volume {
    Generated {
        kind: GeneratedKind::MarschnerLobb,
        dims: [n, n, n],
        spacing: [1.0; 3],
    }
    .build()
    .unwrap()
}

/// Every DVR and hybrid style mode on the Marschner-Lobb field against
/// the reference sampling the same positions.
///
/// Tolerances: those of the shaded DVR parity test (tests/gpu.rs: RMSE
/// 2e-3, p99 5e-3 from f32 compositing, the TF table's bins and the
/// positions), with the style replacing Blinn-Phong: the styles' colours
/// (at most 1.7 for metal's highlight and rim, against Blinn-Phong's 1.25)
/// move with the normal by the map's slope, at most 0.5 per map pixel
/// (toon's bands) = 32 per unit of n, times the f32 normal's ~1e-6: 3e-5.
/// Style contours divide the radius by delta = |n.v| / s with s from the
/// angle between two f32 gradients 0.5 voxel apart (relative error
/// ~1e-6 / angle, angles >= 1e-3 where s matters): 1e-3 relative on the
/// pushed radius at worst, 1e-4 typical. So RMSE < 2e-3 * 1.7 / 1.25 and
/// p99 < 5e-3 * 1.7 / 1.25 + 1e-3: 2.7e-3 and 7.8e-3.
#[test]
fn dvr_and_hybrid_styles_match_the_reference() {
    let gpu = gpu();
    let v = ml(41);
    let tf = common::smooth_tf(0.0, 1.0, 0.3);
    let mut r = Renderer::new(&gpu, &v).unwrap();
    let two = || {
        StyleTf::new(vec![
            (0.3, SphereMap::builtin("toon").unwrap()),
            (0.7, SphereMap::builtin("metal").unwrap()),
        ])
        .unwrap()
    };
    let cases: Vec<(&str, BlendMode, Style)> = vec![
        (
            "dvr clay sphere map",
            BlendMode::Dvr,
            Style {
                sphere_map: SphereMap::builtin("clay"),
                ..Default::default()
            },
        ),
        (
            "dvr style TF toon-metal",
            BlendMode::Dvr,
            Style {
                style_tf: Some(two()),
                ..Default::default()
            },
        ),
        (
            "dvr style TF + style contours",
            BlendMode::Dvr,
            Style {
                style_tf: Some(two()),
                style_contours: Some(2.0),
                style_gradient: Some(0.05),
                ..Default::default()
            },
        ),
        (
            "hybrid clay",
            BlendMode::Hybrid,
            Style {
                sphere_map: SphereMap::builtin("clay"),
                ..Default::default()
            },
        ),
        (
            "hybrid style TF + style contours",
            BlendMode::Hybrid,
            Style {
                style_tf: Some(two()),
                style_contours: Some(2.0),
                ..Default::default()
            },
        ),
    ];
    for (name, blend, style) in cases {
        let mut s = common::settings(64, 64, 0.5);
        s.blend = blend;
        s.gradients = Gradients::OnTheFly;
        s.style = style;
        if blend == BlendMode::Hybrid {
            // Parity with the reference's point sampling: no adaptive sampling.
            s.iso_min_step = 0.0;
            // The surfaces' hits as the trilinear bisection leaves them:
            // the Catmull-Rom polish's three Newton steps (against the
            // reference's converged ones) are tests/deferred.rs's subject.
            s.iso_reconstruction = rtvg::model::IsoReconstruction::Trilinear;
            s.isosurfaces = vec![Isosurface {
                value: 0.5,
                opacity: 0.6,
                color: None,
            }];
        }
        s.validate().unwrap();
        let case = Case::new(&v, &tf, orbit(&v, 30.0, 20.0), s);
        let out = case.render(&mut r);
        let st = stats(diffs(&out, &case.reference(&discrete(0.5))));
        println!(
            "{name}: rmse {:.2e} p99 {:.2e} max {:.2e}",
            st.rmse, st.p99, st.max
        );
        assert!(out.hdr.iter().any(|p| p[3] > 0.2), "{name}: image is empty");
        assert!(
            st.rmse < 2.7e-3 && st.p99 < 7.8e-3,
            "{name}: rmse {:.2e} p99 {:.2e}",
            st.rmse,
            st.p99
        );
    }
    drop(r);
    finish(gpu);
}

/// A lit sphere map whose colour is the lookup radius (grey r, clamped
/// to 1): a styled pixel's colour over its alpha is the radius its
/// samples looked up at.
fn radius_map() -> SphereMap {
    let n = 128;
    let mut table = Vec::with_capacity(n * n);
    for y in 0..n {
        for x in 0..n {
            let nx = (x as f64 + 0.5) / n as f64 * 2.0 - 1.0;
            let ny = 1.0 - (y as f64 + 0.5) / n as f64 * 2.0;
            let r = (nx * nx + ny * ny).sqrt().min(1.0);
            table.push([r; 3]);
        }
    }
    SphereMap {
        size: n,
        table,
        source: "radius".into(),
    }
}

/// Style contours against Kindlmann's (item 3) on a sphere seen from two
/// distances (silhouette radius 40 and 20 pixels): DVR of an opaque
/// sphere (opacity 1 inside the distance field's zero level set) styled
/// by `radius_map`, so each pixel's colour is its pushed lookup radius r'.
/// The rule pushes r' to 1 where r s >= |n.v| (r = sqrt(1 - (n.v)^2),
/// s = sqrt(k (2 - k)), k = T k_v): Kindlmann's band |n.v| <= s narrowed
/// by the factor r, so with the angle estimate k_v ~ 1/R (the gradients
/// of a sphere's distance field are radial: two samples h apart near the
/// silhouette differ by h / R) its projected width is R (1 - r_edge) with
/// |n.v| = s r at its edge, ~T (1 - 2.5 T / R) pixels: 2.6 and 2.3 for
/// T = 3 at R = 40 and 20, whatever the radius as Kindlmann's. A pixel
/// counts as rim where r' >= 0.985 (the map's outermost texel centres lie
/// at radius 1 - 1/128 along the axes, so r' = 1 reads 0.992 there; the
/// 1.5 % margin widens the band by as much); without contours that needs
/// r >= 0.985, |n.v| <= 0.17, a band of R (1 - 0.985) <= 0.6 pixels: at
/// most 1 pixel counted. Widths along the centre row and
/// column (4 crossings), +-1 pixel of quantization, plus the first
/// opaque sample's offset inside the surface (up to one step, 0.5 voxel
/// = 0.7 to 1.4 pixels here, moves where a row meets the sphere):
/// within 2 pixels of the prediction.
#[test]
fn style_contours_keep_their_thickness_like_kindlmanns() {
    use rtvg::model::illustrate::{ContourMode, Contours};
    let gpu = gpu();
    let v = common::sdf(GeneratedKind::Sphere { radius: 0.6 }, 48);
    let radius = 0.6 * 24.0;
    let mut r = Renderer::new(&gpu, &v).unwrap();
    let cp = |value, opacity| ControlPoint {
        value,
        color: [1.0; 3],
        opacity,
    };
    let tf = TransferFunction::new(vec![
        cp(-1.0, 1.0),
        cp(0.0, 1.0),
        cp(0.01, 0.0),
        cp(1.0, 0.0),
    ])
    .unwrap();
    let w = 128u32;
    let fov = 30.0f64;
    let cam_at = |px: f64| {
        let tan_half = (0.5 * fov.to_radians()).tan();
        let alpha = (px / (0.5 * w as f64) * tan_half).atan();
        Camera::orbit(glam::DVec3::ZERO, 20.0, 10.0, radius / alpha.sin(), fov)
    };
    let widths = |at: &dyn Fn(u32, u32) -> bool| -> Vec<usize> {
        let (c, n) = (w / 2, w);
        let mut out = Vec::new();
        for pts in [
            (0..n).map(|x| (x, c)).collect::<Vec<_>>(),
            (0..n).rev().map(|x| (x, c)).collect(),
            (0..n).map(|y| (c, y)).collect(),
            (0..n).rev().map(|y| (c, y)).collect(),
        ] {
            let start = pts.iter().take_while(|&&(x, y)| !at(x, y)).count();
            out.push(pts[start..].iter().take_while(|&&(x, y)| at(x, y)).count());
        }
        out
    };
    let t = 3.0;
    let mut report = Vec::new();
    for px in [40.0, 20.0] {
        let cam = cam_at(px);
        let expect = t * (1.0 - 2.5 * t / px);
        for contours in [true, false] {
            let mut s = common::settings(w, w, 0.5);
            s.style = Style {
                sphere_map: Some(radius_map()),
                style_contours: contours.then_some(t),
                ..Default::default()
            };
            let out = Case::new(&v, &tf, cam, s).render(&mut r);
            let rim = |x: u32, y: u32| {
                let p = out.hdr[(y * w + x) as usize];
                p[3] > 0.5 && p[0] / p[3] >= 0.985
            };
            let ws = widths(&rim);
            report.push(format!(
                "style contours {contours} at {px} px: widths {ws:?}, expected {}",
                if contours {
                    format!("{expect:.2}")
                } else {
                    "0".into()
                }
            ));
            for &wd in &ws {
                if contours {
                    assert!(
                        (wd as f64 - expect).abs() <= 2.0,
                        "{}",
                        report.last().unwrap()
                    );
                } else {
                    assert!(wd <= 1, "{}", report.last().unwrap());
                }
            }
        }
        // Kindlmann's contours on the deferred isosurface, same view.
        let mut s = common::settings(w, w, 0.5);
        s.blend = BlendMode::Iso;
        s.iso_value = 0.0;
        s.shading = true;
        s.iso_shading = rtvg::model::IsoShading::Deferred;
        s.iso_min_step = 0.0;
        s.style = Style {
            contours: Some(Contours {
                mode: ContourMode::Kindlmann { thickness: t },
                color: [0.0, 1.0, 0.0],
            }),
            ..Default::default()
        };
        let out = Case::new(&v, &common::shell_tf(), cam, s).render(&mut r);
        let green = |x: u32, y: u32| out.hdr[(y * w + x) as usize][..3] == [0.0, 1.0, 0.0];
        report.push(format!(
            "kindlmann at {px} px: widths {:?}, expected {t}",
            widths(&green)
        ));
    }
    println!("{}", report.join("\n"));
    drop(r);
    finish(gpu);
}
