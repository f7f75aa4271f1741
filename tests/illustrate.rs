//! Illustrative styles of the deferred shading pass (`[style]`): each
//! against the CPU reference (which shades with the f64 tri-cubic
//! curvature at its own hit), and the contours' thickness against the
//! Kindlmann prediction.

use crate::common;

use common::{finish, gpu, orbit, sdf, shell_tf};
use glam::DVec3;
use rtvg::model::illustrate::{
    ContourMode, Contours, CurvatureMap, CurvatureMeasure, CurvatureTf, SphereMap, Style,
    ToneShading,
};
use rtvg::model::{BlendMode, IsoShading};
use rtvg::model::{Camera, RenderSettings};
use rtvg::render::{FrameOutput, Renderer};
use rtvg::volume::{GeneratedKind, Volume};

fn styled(w: u32, style: Style) -> RenderSettings {
    let mut s = common::settings(w, w, 0.5);
    s.blend = BlendMode::Iso;
    s.iso_value = 0.0;
    s.shading = true;
    s.iso_shading = IsoShading::Deferred;
    s.iso_min_step = 0.0;
    s.style = style;
    s
}

const GREEN: [f64; 3] = [0.0, 1.0, 0.0];

fn is_contour(p: &[f32; 4]) -> bool {
    p[0] == 0.0 && p[1] == 1.0 && p[2] == 0.0
}

/// Every style on the torus against the reference.
///
/// Tolerances: the smooth styles move with the normal as Blinn-Phong does
/// (tests/deferred.rs: 1.3e-3 per channel from the normal's f32 error and
/// the hit's offset), and a colour map's colour with the measure by the
/// table's slope (<= 2.6 per unit of the range for coolwarm) times the
/// measure's error over the range: curvature within 2e-7 per voxel of the
/// reference's (the CPU twin's 1.3e-7 and a hit 1e-5 voxel away on a
/// surface whose curvature changes by 1/144 per voxel), 3e-6 for a range
/// of 0.2 per voxel: 1.3e-3 in all. Contours are a threshold: a pixel
/// flips only where |n.v| lies within the normal's error (~1e-4 rad) of
/// the band's edge, about one pixel in 10^4 of the image: at most 2 of
/// 4096.
#[test]
fn styles_match_the_reference() {
    let gpu = gpu();
    let v = sdf(
        GeneratedKind::Torus {
            major: 0.55,
            minor: 0.25,
        },
        48,
    );
    let mut r = Renderer::new(&gpu, &v).unwrap();
    let tf = shell_tf();
    let cam = orbit(&v, 30.0, 35.0);
    let map = |m: CurvatureMeasure, range| {
        Some(CurvatureMap {
            measure: m,
            range,
            table: CurvatureMap::builtin("coolwarm").unwrap(),
            source: "coolwarm".into(),
        })
    };
    let cases: Vec<(&str, Style)> = vec![
        (
            "metal sphere map + contours",
            Style {
                sphere_map: SphereMap::builtin("metal"),
                contours: Some(Contours {
                    mode: ContourMode::Kindlmann { thickness: 1.5 },
                    color: GREEN,
                }),
                ..Default::default()
            },
        ),
        (
            "ridges-valleys curvature TF",
            Style {
                curvature_tf: CurvatureTf::preset("ridges-valleys", 0.15),
                ..Default::default()
            },
        ),
        (
            "mean curvature map",
            Style {
                curvature_map: map(CurvatureMeasure::Mean, (-0.1, 0.1)),
                ..Default::default()
            },
        ),
        (
            "shape index map + tone",
            Style {
                curvature_map: map(CurvatureMeasure::ShapeIndex, (-1.0, 1.0)),
                tone: Some(ToneShading::default()),
                ..Default::default()
            },
        ),
        (
            "tone + kindlmann contours",
            Style {
                tone: Some(ToneShading::default()),
                contours: Some(Contours {
                    mode: ContourMode::Kindlmann { thickness: 2.0 },
                    color: GREEN,
                }),
                ..Default::default()
            },
        ),
        (
            "plain contours",
            Style {
                contours: Some(Contours {
                    mode: ContourMode::Plain { threshold: 0.3 },
                    color: GREEN,
                }),
                ..Default::default()
            },
        ),
    ];
    for (name, style) in cases {
        let contours = style.contours.is_some();
        let s = styled(64, style);
        let case = common::Case::new(&v, &tf, cam, s);
        let out = case.render(&mut r);
        let reference = case.reference(&common::discrete(0.5));
        let d = common::diffs(&out, &reference);
        let flipped = d
            .chunks(4)
            .filter(|px| px.iter().any(|x| *x > 1.3e-3))
            .count();
        let contour_px = out.hdr.iter().filter(|p| is_contour(p)).count();
        let smooth: Vec<f64> = d
            .chunks(4)
            .zip(&out.hdr)
            .filter(|(_, p)| !is_contour(p))
            .flat_map(|(px, _)| px.iter().copied())
            .collect();
        let st = common::stats(smooth);
        println!(
            "{name}: max {:.2e} rmse {:.2e} off the contours; {contour_px} contour px, {flipped} px beyond 1.3e-3",
            st.max, st.rmse
        );
        if contours {
            assert!(contour_px > 20, "{name}: {contour_px} contour pixels");
            assert!(flipped <= 2, "{name}: {flipped} pixels differ");
        } else {
            assert_eq!(contour_px, 0);
            assert!(st.max < 1.3e-3, "{name}: max {:.2e}", st.max);
        }
    }
    drop(r);
    finish(gpu);
}

/// Contour widths on a sphere seen from two distances (radius 40 and 20
/// pixels on screen): Kindlmann's band projects to `thickness` pixels
/// whatever the radius (src/model/illustrate.rs: R (1 - cos phi) = T at
/// its edge), the plain band |n.v| <= t to R (1 - sqrt(1 - t^2)) pixels,
/// proportional to the radius. Widths are measured along the image's
/// centre row and column (4 crossings), so quantization is +-1 pixel.
#[test]
fn kindlmann_contours_keep_their_thickness() {
    let gpu = gpu();
    let v = sdf(GeneratedKind::Sphere { radius: 0.6 }, 48);
    let radius = 0.6 * 24.0;
    let mut r = Renderer::new(&gpu, &v).unwrap();
    let tf = shell_tf();
    let w = 128u32;
    let fov = 30.0f64;
    // Distance at which the sphere's silhouette has radius `px` pixels.
    let cam_at = |px: f64| {
        let tan_half = (0.5 * fov.to_radians()).tan();
        let sin_a = px / (0.5 * w as f64) * tan_half;
        let alpha = sin_a.atan();
        Camera::orbit(DVec3::ZERO, 20.0, 10.0, radius / alpha.sin(), fov)
    };
    let widths = |out: &FrameOutput| -> Vec<usize> {
        let at = |x: u32, y: u32| is_contour(&out.hdr[(y * w + x) as usize]);
        let run = |pts: Vec<(u32, u32)>| pts.iter().take_while(|&&(x, y)| !at(x, y)).count();
        let (c, n) = (w / 2, w);
        let mut v = Vec::new();
        for pts in [
            (0..n).map(|x| (x, c)).collect::<Vec<_>>(),
            (0..n).rev().map(|x| (x, c)).collect(),
            (0..n).map(|y| (c, y)).collect(),
            (0..n).rev().map(|y| (c, y)).collect(),
        ] {
            let start = run(pts.clone());
            let len = pts[start..].iter().take_while(|&&(x, y)| at(x, y)).count();
            v.push(len);
        }
        v
    };
    let t = 3.0;
    let mut report = Vec::new();
    for px in [40.0, 20.0] {
        let cam = cam_at(px);
        for (mode, expect) in [
            (ContourMode::Kindlmann { thickness: t }, t),
            (
                ContourMode::Plain { threshold: 0.5 },
                px * (1.0 - (1.0f64 - 0.25).sqrt()),
            ),
        ] {
            let s = styled(
                w,
                Style {
                    contours: Some(Contours { mode, color: GREEN }),
                    ..Default::default()
                },
            );
            let case = common::Case::new(&v, &tf, cam, s);
            let ws = widths(&case.render(&mut r));
            report.push(format!(
                "{mode:?} at {px} px: widths {ws:?}, expected {expect:.2}"
            ));
            for &wd in &ws {
                assert!(
                    (wd as f64 - expect).abs() <= 1.0,
                    "{mode:?} at radius {px} px: widths {ws:?}, expected {expect:.2}"
                );
            }
        }
    }
    println!("{}", report.join("\n"));
    drop(r);
    finish(gpu);
}

/// The `ridges` 2D curvature TF on a rounded cube (half size 12, edges and
/// corners rounded with radius 4 voxels: k1 = 1/4 on the edges and
/// corners, 0 on the faces) and on a torus (96^3, minor radius 12: k1 =
/// 1/12 everywhere, no ridge at K = 0.3, whose ramp starts at K/2 = 0.15).
///
/// Classified by the analytic feature at each device hit (an axis with
/// |p_a| > 8 is "out"; one out: a face, two: an edge, three: a corner):
/// edges and corners must show the ridge colour exactly (k1 = 0.25 >=
/// 3K/4 = 0.225 where the alpha ramp reaches 1, against the tri-cubic
/// curvature's 1.4 % error at radius 4, tools/curvature_error.rs), faces
/// must keep their shading bit for bit (k1 = 0 <= K/2: alpha 0). The
/// exact curvature jumps from 0 to 1/4 where a face meets an edge and the
/// B-spline (support +-2 voxels) smooths the jump (k2 jumps where an edge
/// meets a corner), so hits within 2 voxels of a junction (|p_a| within
/// 2 of 8 on any axis) are counted, not asserted.
#[test]
fn ridges_on_a_rounded_cube_and_none_on_a_torus() {
    let gpu = gpu();
    let n = 40usize;
    let (b, rr) = (12.0f64, 4.0f64);
    let c = b - rr;
    let field = |p: DVec3| {
        let q = p.abs() - DVec3::splat(c);
        q.max(DVec3::ZERO).length() + q.max_element().min(0.0) - rr
    };
    let cube = common::field_volume("rounded cube", n, field);
    let tf = shell_tf();
    let ridges = Style {
        curvature_tf: CurvatureTf::preset("ridges", 0.3),
        ..Default::default()
    };
    let frame = |r: &mut Renderer, v: &Volume, s: &RenderSettings, cam: Camera| {
        r.render(&rtvg::model::Frame {
            volume: v,
            tf: &tf,
            value_map: rtvg::model::ValueMap::default(),
            camera: &cam,
            light: &rtvg::model::Light::default(),
            settings: s,
            split_passes: false,
            geometry: None,
            readback_hdr: true,
            readback_aov: true,
        })
        .unwrap()
    };
    let mut r = Renderer::new(&gpu, &cube).unwrap();
    let cam = orbit(&cube, 30.0, 25.0);
    let styled_out = frame(&mut r, &cube, &styled(128, ridges.clone()), cam);
    let plain_out = frame(&mut r, &cube, &styled(128, Style::default()), cam);
    let aov = styled_out.aov.as_ref().unwrap();
    // mix(lit, ridge, 1) may round: within 1e-6 of the ridge colour.
    let ridge_px = |p: &[f32; 4]| (0..3).all(|k| (p[k] - 0.05).abs() < 1e-6);
    let (mut edges, mut faces, mut missed, mut false_px, mut near) = (0, 0, 0, 0, 0);
    for i in 0..aov.hit.len() {
        let h = aov.hit[i];
        if h[3] == 0.0 {
            continue;
        }
        let p = DVec3::new(h[0] as f64, h[1] as f64, h[2] as f64).abs();
        let out = (0..3).filter(|&a| p[a] > c).count();
        // Distance (along the coordinate) to the nearest face/edge junction.
        let junction = (0..3)
            .map(|a| (p[a] - c).abs())
            .fold(f64::INFINITY, f64::min);
        let (sty, pl) = (&styled_out.hdr[i], &plain_out.hdr[i]);
        if junction < 2.0 {
            near += 1;
            continue;
        }
        if out >= 2 {
            edges += 1;
            missed += (!ridge_px(sty)) as usize;
        } else {
            faces += 1;
            false_px += (sty != pl) as usize;
        }
    }
    drop(r);
    // The torus: no ridge pixel at all.
    let torus = sdf(
        GeneratedKind::Torus {
            major: 0.55,
            minor: 0.25,
        },
        96,
    );
    let mut r = Renderer::new(&gpu, &torus).unwrap();
    let tcam = orbit(&torus, 30.0, 35.0);
    let ts = frame(&mut r, &torus, &styled(64, ridges), tcam);
    let tp = frame(&mut r, &torus, &styled(64, Style::default()), tcam);
    let torus_hits = ts.hdr.iter().filter(|p| p[3] > 0.0).count();
    let torus_changed = ts.hdr.iter().zip(&tp.hdr).filter(|(a, b)| a != b).count();

    println!(
        "rounded cube: {edges} edge/corner hits ({missed} missed), {faces} face hits ({false_px} false), {near} within 2 voxels of a junction; torus: {torus_hits} hits, {torus_changed} changed"
    );
    assert!(
        edges > 150 && faces > 500,
        "{edges} edge, {faces} face hits"
    );
    assert_eq!(missed, 0, "ridge pixels missed on the edges");
    assert_eq!(false_px, 0, "faces marked");
    assert_eq!(torus_changed, 0, "ridges on a torus");
    drop(r);
    finish(gpu);
}

/// A sphere seen from 200 radii away (nearly orthographic) with the clay
/// lit sphere map reproduces the map: the pixel at disc coordinates (sx,
/// sy) (units of the projected radius, y up) shows the map's bilinear
/// colour at (sx, sy), the orthographic sphere's eye-space normal there.
///
/// Tolerance: the perspective rays diverge by up to alpha = asin(1/200) =
/// 5e-3 rad from the orthographic ones, which moves the eye-space normal
/// at a pixel by at most alpha; the clay map's colour changes by at most
/// 2.4 per unit of normal (diffuse 0.75 * 0.8 plus the highlight 0.15 *
/// 16 at its steepest), so 0.012; the tri-cubic normal of a sphere of
/// radius 19 voxels (1e-4) and the bilinear lookup's f32 rounding add
/// well under 1e-3: 0.013.
#[test]
fn sphere_map_on_a_far_sphere_reproduces_the_map() {
    let gpu = gpu();
    let v = sdf(GeneratedKind::Sphere { radius: 0.6 }, 64);
    let radius: f64 = 0.6 * 32.0;
    let mut r = Renderer::new(&gpu, &v).unwrap();
    let tf = shell_tf();
    let w = 96u32;
    let d = 200.0 * radius;
    let alpha = (radius / d).asin();
    let rho = 0.4 * w as f64; // the disc's radius in pixels
    let fov = 2.0 * (alpha.tan() * 0.5 * w as f64 / rho).atan().to_degrees();
    let cam = Camera::orbit(DVec3::ZERO, 20.0, 10.0, d, fov);
    let map = SphereMap::builtin("clay").unwrap();
    let s = styled(
        w,
        Style {
            sphere_map: Some(map.clone()),
            ..Default::default()
        },
    );
    let case = common::Case::new(&v, &tf, cam, s);
    let out = case.render(&mut r);
    let (mut worst, mut n) = (0.0f64, 0);
    for y in 0..w {
        for x in 0..w {
            let p = out.hdr[(y * w + x) as usize];
            let sx = (x as f64 + 0.5 - 0.5 * w as f64) / rho;
            let sy = -(y as f64 + 0.5 - 0.5 * w as f64) / rho;
            if sx * sx + sy * sy > 0.95 * 0.95 {
                continue;
            }
            assert_eq!(p[3], 1.0, "a hit inside the disc at ({x}, {y}): {p:?}");
            let e = map.lookup(sx, sy);
            worst = worst.max(
                (0..3)
                    .map(|k| (p[k] as f64 - e[k]).abs())
                    .fold(0.0, f64::max),
            );
            n += 1;
        }
    }
    println!("far sphere with the clay map: {n} pixels, worst {worst:.2e} against the map");
    assert!(n > 4000, "{n} pixels");
    assert!(worst < 0.013, "worst {worst:.3e}");
    drop(r);
    finish(gpu);
}

/// Kindlmann contours on a torus (96^3, tube radius 12, ring 26.4 voxels)
/// seen from 35 degrees above its plane: along the rows through the
/// middle of the image the outer silhouette is nearly vertical, so a
/// row's run of contour pixels from the background inward is the band's
/// width. There the view's tangent part runs across the tube and the ring
/// at once, so k_v lies between the ring's and the tube's curvature and
/// changes along the silhouette; the prediction (src/model/illustrate.rs)
/// is a width of `thickness` pixels wherever k_v is locally constant
/// across the band, +-1 pixel of quantization (and the band's slant over
/// the rows used, under 1/2 pixel).
#[test]
fn kindlmann_contours_on_a_torus_keep_their_thickness() {
    let gpu = gpu();
    let v = sdf(
        GeneratedKind::Torus {
            major: 0.55,
            minor: 0.25,
        },
        96,
    );
    let mut r = Renderer::new(&gpu, &v).unwrap();
    let tf = shell_tf();
    let w = 128u32;
    let cam = orbit(&v, 30.0, 35.0);
    let t = 3.0;
    let s = styled(
        w,
        Style {
            contours: Some(Contours {
                mode: ContourMode::Kindlmann { thickness: t },
                color: GREEN,
            }),
            ..Default::default()
        },
    );
    let out = common::Case::new(&v, &tf, cam, s).render(&mut r);
    let at = |x: u32, y: u32| out.hdr[(y * w + x) as usize];
    // The rows where the torus's left and right extremes lie: those with
    // hits reaching within 1 pixel of the leftmost (rightmost) hit column.
    let rows: Vec<(u32, u32, u32)> = (0..w)
        .filter_map(|y| {
            let xs: Vec<u32> = (0..w).filter(|&x| at(x, y)[3] > 0.0).collect();
            Some((y, *xs.first()?, *xs.last()?))
        })
        .collect();
    let left = rows.iter().map(|r| r.1).min().unwrap();
    let right = rows.iter().map(|r| r.2).max().unwrap();
    let mut widths = Vec::new();
    for &(y, x0, x1) in &rows {
        if x0 <= left + 1 {
            widths.push(
                (0..)
                    .take_while(|&k| x0 + k < w && is_contour(&at(x0 + k, y)))
                    .count(),
            );
        }
        if x1 + 1 >= right {
            widths.push(
                (0..)
                    .take_while(|&k| k <= x1 && is_contour(&at(x1 - k, y)))
                    .count(),
            );
        }
    }
    println!("torus outer silhouette: Kindlmann {t} px widths {widths:?}");
    assert!(widths.len() >= 4, "{widths:?}");
    for &wd in &widths {
        assert!(
            (wd as f64 - t).abs() <= 1.0,
            "widths {widths:?}, expected {t}"
        );
    }
    drop(r);
    finish(gpu);
}

fn flow_settings(w: u32, fl: rtvg::model::illustrate::CurvatureFlow) -> RenderSettings {
    let mut s = styled(
        w,
        Style {
            curvature_flow: Some(fl),
            ..Default::default()
        },
    );
    // Unlit: the image is the TF colour times the flow's factor.
    s.shading = false;
    s
}

/// Renders frames until the flow's history holds at least `need`
/// iterations; returns the last frame and the iterations.
fn render_flow(r: &mut Renderer, case: &common::Case, need: usize) -> (FrameOutput, usize) {
    let mut out = case.render(r);
    while r.flow_iterations() < need {
        out = case.render(r);
    }
    (out, r.flow_iterations())
}

/// The curvature flow on the torus against the reference's twin
/// (f64 curvature, the same iteration count from the same noise).
///
/// Tolerance: the flow is a contraction by 1 - a per iteration, so a
/// per-iteration perturbation e leaves at most e / a in F. The GPU's
/// directions differ from the reference's by its normal's and
/// directions' f32 error (~1e-4 rad, tests/deferred.rs) and its hits by
/// 1e-5 voxel: taps move by L 1e-4 = 3e-4 pixel, F changes by |grad F| <=
/// ~0.5 per pixel (white noise smoothed) times that, 1.5e-4 per
/// iteration, 1.5e-3 in F, times 2 contrast = 8 in the factor and the
/// colour <= 0.9: 1.1e-2 at a pixel at worst; typically far less. Where
/// the two disagree on a hit (silhouette pixels, within rounding of the
/// surface's edge) taps fall back differently and the difference spreads
/// along the field lines: those are counted, not bounded. Asserted: RMSE
/// < 2e-3 and p99 < 1.1e-2 over the image.
#[test]
fn curvature_flow_matches_the_reference() {
    use rtvg::model::illustrate::CurvatureFlow;
    let gpu = gpu();
    let v = sdf(
        GeneratedKind::Torus {
            major: 0.55,
            minor: 0.25,
        },
        48,
    );
    let mut r = Renderer::new(&gpu, &v).unwrap();
    let tf = shell_tf();
    let fl = CurvatureFlow::default();
    let case = common::Case::new(&v, &tf, orbit(&v, 30.0, 35.0), flow_settings(64, fl));
    let (out, n) = render_flow(&mut r, &case, fl.iterations_to_converge());
    let reference = case.reference(&rtvg::reference::ReferenceOptions {
        flow_iterations: Some(n),
        ..common::discrete(0.5)
    });
    let st = common::stats(common::diffs(&out, &reference));
    println!(
        "curvature flow ({n} iterations): rmse {:.2e} p99 {:.2e} max {:.2e}",
        st.rmse, st.p99, st.max
    );
    assert!(
        st.rmse < 2e-3 && st.p99 < 1.1e-2,
        "rmse {:.2e} p99 {:.2e}",
        st.rmse,
        st.p99
    );
    drop(r);
    finish(gpu);
}

/// A cylinder (radius 10 voxels, axis along z, seen from the side with z
/// up) with the flow along the k2 direction (k2 = 0: the axis): the
/// steady texture is streaked along the axis (image columns) and white
/// across. The two-way advection's kernel after j iterations is a random
/// walk of j steps of variance 4.67 pixels^2 (taps at 1, 2, 3 pixels
/// either way), j geometric with mean (1 - a) / a = 9: spread 6.5 pixels
/// along the axis, none across (the taps lie on the pixel's column where
/// the axis projects vertically: the centre columns). So the normalized
/// autocorrelation over a central window is high along the axis at lag 4
/// and near 0 across at lag 1. Asserted: above 0.5 along, below 0.2 in
/// magnitude across. Once converged, frames do not drift: after
/// n iterations |F_n - F*| <= (1 - a)^n, so 24 more iterations change F
/// by at most 2 (1 - a)^n, the colour by that times 2 contrast 0.9.
#[test]
fn curvature_flow_on_a_cylinder_streaks_along_the_axis_and_holds_still() {
    use rtvg::model::illustrate::CurvatureFlow;
    let gpu = gpu();
    let v = common::field_volume("cylinder", 48, |p| (p.x * p.x + p.y * p.y).sqrt() - 10.0);
    let mut r = Renderer::new(&gpu, &v).unwrap();
    let cp = |value| rtvg::tf::ControlPoint {
        value,
        color: [0.9, 0.8, 0.6],
        opacity: 1.0,
    };
    let tf = rtvg::tf::TransferFunction::new(vec![cp(-20.0), cp(20.0)]).unwrap();
    let fl = CurvatureFlow {
        along_k2: true,
        ..Default::default()
    };
    let w = 96u32;
    let cam = orbit(&v, 0.0, 0.0);
    let case = common::Case::new(&v, &tf, cam, flow_settings(w, fl));
    let (out, iters) = render_flow(&mut r, &case, fl.iterations_to_converge());
    // The factor 2 clamp(...) over the TF colour's red.
    let g = |x: u32, y: u32| out.hdr[(y * w + x) as usize][0] as f64 / 0.9;
    // A central window on the cylinder's front (its silhouette lies at
    // ~10 / (distance tan 15) of the half width).
    let (x0, x1, y0, y1) = (w / 2 - 8, w / 2 + 8, w / 2 - 20, w / 2 + 20);
    let mut vals = Vec::new();
    for y in y0..y1 {
        for x in x0..x1 {
            assert!(
                out.hdr[(y * w + x) as usize][3] == 1.0,
                "pixel {x} {y} misses the cylinder"
            );
            vals.push(g(x, y));
        }
    }
    let mean = vals.iter().sum::<f64>() / vals.len() as f64;
    let corr = |dx: u32, dy: u32| -> f64 {
        let (mut num, mut den) = (0.0, 0.0);
        for y in y0..y1 - dy {
            for x in x0..x1 - dx {
                let a = g(x, y) - mean;
                num += a * (g(x + dx, y + dy) - mean);
                den += a * a;
            }
        }
        num / den
    };
    let along = corr(0, 4);
    let across = corr(1, 0);
    println!(
        "cylinder, flow along the axis ({iters} iterations): autocorrelation along the axis at lag 4 {along:.3}, across at lag 1 {across:.3}; lags 1..8 along {:?}",
        (1..=8).map(|k| format!("{:.2}", corr(0, k))).collect::<Vec<_>>()
    );
    assert!(along > 0.5, "along {along}");
    assert!(across.abs() < 0.2, "across {across}");
    // No drift: 24 more iterations.
    let before = out.hdr.clone();
    let (after, iters2) = render_flow(&mut r, &case, iters + 24);
    let change = before
        .iter()
        .zip(&after.hdr)
        .flat_map(|(a, b)| (0..3).map(move |k| (a[k] - b[k]).abs() as f64))
        .fold(0.0, f64::max);
    let bound = 2.0 * (1.0 - fl.blend).powi(iters as i32) * 2.0 * fl.contrast * 0.9 + 1e-5;
    println!("after {iters2} iterations: largest change {change:.2e} (bound {bound:.2e})");
    assert!(change <= bound, "drift {change:.2e} > {bound:.2e}");
    drop(r);
    finish(gpu);
}
