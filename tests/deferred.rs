//! The deferred isosurface pipeline (intersection, tri-cubic curvature,
//! shading passes) against closed forms, the CPU twin and the one-pass
//! caster, with the hard cases: umbilic points (a sphere), the camera
//! inside the surface, a plane, no hit at all, a hit exactly on a brick
//! face (bricks of 8 voxels: many faces on screen).

use crate::common;

use common::{finish, gpu, orbit, sdf, settings, shell_tf};
use glam::DVec3;
use rtvg::model::curvature::curvature;
use rtvg::model::{BlendMode, IsoReconstruction, IsoShading};
use rtvg::model::{Camera, Frame, Light, ValueMap};
use rtvg::render::{FrameOutput, Renderer};
use rtvg::volume::{GeneratedKind, Volume};

fn render(
    r: &mut Renderer,
    v: &Volume,
    cam: &Camera,
    s: &rtvg::model::RenderSettings,
) -> FrameOutput {
    let tf = shell_tf();
    r.render(&Frame {
        volume: v,
        tf: &tf,
        value_map: ValueMap::default(),
        camera: cam,
        light: &Light::default(),
        settings: s,
        split_passes: false,
        geometry: None,
        readback_hdr: true,
        readback_aov: true,
    })
    .unwrap()
}

fn iso_settings(w: u32, shading: IsoShading) -> rtvg::model::RenderSettings {
    let mut s = settings(w, w, 0.5);
    s.blend = BlendMode::Iso;
    s.iso_value = 0.0;
    s.shading = true;
    s.iso_shading = shading;
    s
}

/// Torus (major 26.4, minor 12 voxels at 96^3): every hit's curvature
/// against the closed form at the hit, the CPU twin at the same point, and
/// the hit against the trilinear field's level set.
///
/// Tolerances:
/// - closed form: the tri-cubic B-spline's curvature error on a torus of
///   minor radius 12 is 0.1-0.5 % of 1/minor (tools/curvature_error.rs:
///   r 8 0.48 %, r 16 0.07 % max), plus the hit's distance from the exact
///   surface (the trilinear level set is within (1/8) h^2 |phi''| = 0.01
///   voxel of it: a curvature change of 0.01 / 12^2 per voxel, 0.1 %);
///   the target, 1 % of 1/minor, bounds both;
/// - CPU twin at the GPU's hit: f32 rounding of 64 taps of |phi| <= 4
///   (within two voxels of the surface) with Hessian weights summing to
///   <= 4 in magnitude: 4 * 100 * 2^-24 * 4 ~ 1e-4 per Hessian entry and
///   about as much on k (|g| ~ 1): 2e-4 per voxel;
/// - hit (the default, Catmull-Rom): Newton steps from the trilinear hit
///   (within 0.019 voxel, below) leave (|f''| / 2|f'|) e^2 <= (1/24)
///   0.019^2 = 1.5e-5 voxel after the first and nothing after the
///   second and third; f32 rounding adds the position's (ulp 7.6e-6 at
///   coordinates <= 96, sqrt(3) of it) and the 64-tap sum's (64 * 2^-24 *
///   sum|w| 1.5 * |phi| <= 3 voxels: 1.7e-5): within 1e-4 voxel of the
///   Catmull-Rom level set (|f_CR| / |grad f_CR|);
/// - hit vs the analytic torus: the Catmull-Rom error, at most 0.016 *
///   sum_a |d3 phi / dx_a^3| (src/volume/cubic.rs), and a distance
///   field's third derivatives at its surface are products of its
///   curvatures: per axis <= 1.155 k_t^2 (the tube's cylinder-like part,
///   max of 3 cos sin^2) + 2 k_t k_r (the ring's turn), k_t = 1/12, |k_r|
///   <= 1/14.4: 0.016 * 3 * (0.00802 + 0.01157) = 9.4e-4 voxel, the
///   issue's 1e-3 target;
/// - hit with `iso_reconstruction = "trilinear"`: 10 bisection steps of a
///   0.5-voxel bracket and a secant step put it within 5e-4 voxel of the
///   trilinear level set; against the analytic torus the trilinear error
///   (1/8) sum_a |d2 phi / dx_a^2| <= (1/8)(1/12 + 1/14.4) = 0.019 voxel;
/// - direction of k1 (around the tube) within 2 degrees where k1 - k2 >=
///   1/30: the direction's error is |dG12| / (k1 - k2) <= 1e-3 / (1/30)
///   radians ~ 1.7 degrees.
#[test]
fn torus_curvature_at_every_hit() {
    let gpu = gpu();
    let (major, minor) = (0.55 * 48.0, 0.25 * 48.0);
    let v = sdf(
        GeneratedKind::Torus {
            major: 0.55,
            minor: 0.25,
        },
        96,
    );
    let mut r = common::bricked(&gpu, &v, 16);
    let cam = orbit(&v, 30.0, 35.0);
    let out = render(&mut r, &v, &cam, &iso_settings(96, IsoShading::Deferred));
    let aov = out.aov.as_ref().expect("aov");
    // The distance (voxels = world units here) from p to the level set of
    // a reconstruction with value and world gradient (v, g): |v| / |g|.
    let off = |(f, g): (f64, DVec3)| f.abs() / g.length();
    let tube_off = |p: DVec3| {
        let rho = (p.x * p.x + p.y * p.y).sqrt();
        ((rho - major).hypot(p.z) - minor).abs()
    };
    let mut hits = 0;
    let (mut worst_exact, mut worst_twin, mut worst_hit, mut worst_dir) =
        (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    let mut worst_surface = 0.0f64;
    let mut worst_normal = 0.0f64;
    for i in 0..aov.hit.len() {
        let h = aov.hit[i];
        if h[3] == 0.0 {
            continue;
        }
        hits += 1;
        assert_eq!(h[3], -1.0, "the ray comes from the SDF's positive side");
        let p = DVec3::new(h[0] as f64, h[1] as f64, h[2] as f64);
        let nk = aov.normal_k1[i];
        let dk = aov.direction_k2[i];
        let (k1, k2) = (nk[3] as f64, dk[3] as f64);
        assert!(nk.iter().chain(&dk).all(|x| x.is_finite()));
        // Closed form at the torus point nearest p.
        let rho = (p.x * p.x + p.y * p.y).sqrt();
        let (cb, sb) = ((rho - major), p.z);
        let tube = (cb * cb + sb * sb).sqrt();
        let cosb = cb / tube;
        let (kt, kr) = (1.0 / minor, cosb / (major + minor * cosb));
        let (e1, e2) = if kt >= kr { (kt, kr) } else { (kr, kt) };
        worst_exact = worst_exact.max((k1 - e1).abs().max((k2 - e2).abs()) * minor);
        // The CPU twin at the same point.
        let c = v.cubic(p);
        let cc = curvature(c.gradient, c.hessian, false).unwrap();
        worst_twin = worst_twin.max((k1 - cc.k1).abs().max((k2 - cc.k2).abs()));
        let gn = DVec3::new(nk[0] as f64, nk[1] as f64, nk[2] as f64);
        // atan2 of the cross and dot products: acos of a dot product
        // near 1 turns the f32 normal's length error (6e-8) into 0.02 deg.
        let ang = gn
            .cross(cc.normal)
            .length()
            .atan2(gn.dot(cc.normal))
            .to_degrees();
        worst_normal = worst_normal.max(ang);
        worst_hit = worst_hit.max(off(v.catmull_rom_voxel(p - v.box_min() - 0.5)));
        worst_surface = worst_surface.max(tube_off(p));
        // k1 is around the tube: its direction is normal to the ring
        // direction (-y, x, 0) / rho.
        if e1 - e2 >= 1.0 / 30.0 {
            let ring = DVec3::new(-p.y, p.x, 0.0) / rho;
            let d1 = DVec3::new(dk[0] as f64, dk[1] as f64, dk[2] as f64);
            worst_dir = worst_dir.max(d1.dot(ring).abs().min(1.0).asin().to_degrees());
        }
    }
    println!(
        "torus: {hits} hits; curvature vs closed form {:.3} % of 1/minor, vs CPU twin {worst_twin:.2e} per voxel; hit off the Catmull-Rom level set {worst_hit:.2e} voxel; k1 direction {worst_dir:.3} degrees",
        100.0 * worst_exact
    );
    assert!(hits > 600, "{hits} hits");
    assert!(
        worst_exact < 0.01,
        "curvature vs closed form: {:.3} % of 1/minor",
        100.0 * worst_exact
    );
    assert!(
        worst_twin < 2e-4,
        "curvature vs CPU twin: {worst_twin:.2e} per voxel"
    );
    assert!(
        worst_hit < 1e-4,
        "hit off the Catmull-Rom level set by {worst_hit:.2e} voxel"
    );
    println!("torus: hit vs the analytic surface {worst_surface:.2e} voxel; normal vs CPU twin {worst_normal:.2e} degrees");
    // The gradient's f32 error (tests/cubic.rs: 1.5 * 100 * 2^-24 * M with
    // M <= 0.1, the field's magnitude within two voxels of the surface in
    // these normalized units) against |g| ~ 0.02 per voxel: 4.5e-5 rad,
    // 0.0026 degrees.
    assert!(
        worst_normal < 0.0026,
        "normal vs CPU twin {worst_normal:.2e} degrees"
    );
    assert!(
        worst_surface < 9.4e-4,
        "hit off the analytic torus by {worst_surface:.3e} voxel"
    );
    // The trilinear level set.
    let mut s = iso_settings(96, IsoShading::Deferred);
    s.iso_reconstruction = IsoReconstruction::Trilinear;
    let out = render(&mut r, &v, &cam, &s);
    let aov = out.aov.as_ref().expect("aov");
    let (mut lin_hit, mut lin_surface) = (0.0f64, 0.0f64);
    for h in aov.hit.iter().filter(|h| h[3] != 0.0) {
        let p = DVec3::new(h[0] as f64, h[1] as f64, h[2] as f64);
        let c = v.cubic(p); // only for the gradient's length ~ |grad trilinear|
        lin_hit = lin_hit.max(v.sample(p).abs() / c.gradient.length());
        lin_surface = lin_surface.max(tube_off(p));
    }
    println!("torus, trilinear: hit off the trilinear level set {lin_hit:.2e} voxel, vs the analytic surface {lin_surface:.2e} voxel");
    assert!(
        lin_hit < 5e-4,
        "hit off the trilinear level set by {lin_hit:.2e}"
    );
    assert!(
        lin_surface < 0.019,
        "hit off the analytic torus by {lin_surface:.3e}"
    );
    assert!(
        worst_dir < 2.0,
        "k1 direction off by {worst_dir:.2} degrees"
    );
    drop(r);
    finish(gpu);
}

/// Sphere SDF (radius 0.6 of the half extent: 19.2 voxels at 64^3): every
/// point umbilic (k1 = k2 = 1/r, directions arbitrary but finite), from
/// outside and with the camera at the centre (inside the surface: the rays
/// come from the negative side, the surface is concave from there: k =
/// -1/r). Tolerance: 1 % (tools/curvature_error.rs: sphere r 16 0.09 %).
#[test]
fn sphere_umbilic_from_outside_and_inside() {
    let gpu = gpu();
    let v = sdf(GeneratedKind::Sphere { radius: 0.6 }, 64);
    let radius = 0.6 * 32.0;
    let mut r = common::bricked(&gpu, &v, 8);
    let outside = orbit(&v, 20.0, 10.0);
    let inside = Camera {
        eye: DVec3::new(0.3, -0.2, 0.1),
        target: DVec3::new(10.0, 3.0, 2.0),
        up: DVec3::Z,
        fov_y: 60.0,
        near: 0.01,
        far: 1000.0,
    };
    for (cam, side, k) in [(outside, -1.0, 1.0 / radius), (inside, 1.0, -1.0 / radius)] {
        let out = render(&mut r, &v, &cam, &iso_settings(48, IsoShading::Deferred));
        let aov = out.aov.unwrap();
        let mut hits = 0;
        for i in 0..aov.hit.len() {
            if aov.hit[i][3] == 0.0 {
                continue;
            }
            hits += 1;
            assert_eq!(aov.hit[i][3], side);
            let (k1, k2) = (aov.normal_k1[i][3] as f64, aov.direction_k2[i][3] as f64);
            assert!(
                (k1 - k).abs() < 0.01 / radius && (k2 - k).abs() < 0.01 / radius,
                "k1 {k1} k2 {k2} vs {k}"
            );
            let d = aov.direction_k2[i];
            let n = aov.normal_k1[i];
            let len = |a: [f32; 4]| (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
            assert!((len(d) - 1.0).abs() < 1e-4 && (len(n) - 1.0).abs() < 1e-4);
            // The normal points out of the surface toward the camera side.
            let p = DVec3::new(
                aov.hit[i][0] as f64,
                aov.hit[i][1] as f64,
                aov.hit[i][2] as f64,
            );
            let to_eye = (cam.eye - p).normalize();
            let nn = DVec3::new(n[0] as f64, n[1] as f64, n[2] as f64);
            assert!(nn.dot(to_eye) > -0.05, "normal away from the camera side");
        }
        let expect = if side > 0.0 { 48 * 48 } else { 100 };
        assert!(hits >= expect, "{hits} hits");
    }
    drop(r);
    finish(gpu);
}

/// The deferred image against the one-pass caster and the CPU reference
/// (which shades the deferred mode with the tri-cubic gradient): the same
/// hits, colours within the normal models' difference. A plane (zero
/// curvature exactly up to f32), a view with no hit (every image zero).
#[test]
fn deferred_image_matches_reference_plane_and_empty_view() {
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
    let mut s = iso_settings(64, IsoShading::Deferred);
    s.iso_min_step = 0.0;
    let d = render(&mut r, &v, &cam, &s);
    let m = render(&mut r, &v, &cam, &iso_settings(64, IsoShading::March));
    let case = common::Case::new(&v, &tf, cam, s.clone());
    let reference = case.reference(&common::discrete(0.5));
    let st = common::stats(common::diffs(&d, &reference));
    // The reference evaluates the same tri-cubic gradient in f64 at its
    // own f64 hit, so only the hit and f32 rounding differ. A colour moves
    // with the normal's angle by at most I (kd + ks shininess) = 0.7 + 0.3
    // * 32 ~ 10.3 per radian (default light); the normal's f32 error is
    // <= 2.4e-5 rad (the gradient bound of tests/cubic.rs over |phi| <= 4,
    // |g| ~ 1), and a hit within 5e-4 voxel (torus_curvature_at_every_hit)
    // turns it by k * 5e-4 <= 1e-4 rad (minor radius 6 voxels): 10.3 *
    // 1.24e-4 = 1.3e-3 per channel. (Measured: max 1.6e-6.)
    println!(
        "deferred vs reference: rmse {:.2e} p99 {:.2e} max {:.2e}",
        st.rmse, st.p99, st.max
    );
    assert!(
        st.max < 1.3e-3,
        "deferred vs reference: rmse {:.2e} p99 {:.2e} max {:.2e}",
        st.rmse,
        st.p99,
        st.max
    );
    let hits = |o: &FrameOutput| o.hdr.iter().filter(|p| p[3] == 1.0).count();
    assert_eq!(hits(&d), hits(&m), "deferred and one-pass hits");
    // The normal models (tri-cubic vs central differences of the
    // trilinear field) differ by a few degrees at most on this smooth
    // surface: colours within 0.1.
    let dm = d
        .hdr
        .iter()
        .zip(&m.hdr)
        .map(|(a, b)| (0..4).map(|c| (a[c] - b[c]).abs()).fold(0.0, f32::max))
        .fold(0.0, f32::max);
    assert!(dm < 0.1, "deferred vs one-pass: {dm}");

    // A plane x = 0.1 (an SDF of a half space is a linear field): k = 0 up
    // to f32 rounding of a linear reconstruction (64 taps of |phi| <= 30
    // with weights summing to 0: ~4 * 100 * 2^-24 * 30 = 7e-4 on the
    // Hessian entries, far below the 1e-3 asserted... per voxel).
    let n = 32;
    let data: Vec<f32> = (0..n * n * n)
        .map(|i| ((i % n) as f32 + 0.5) - 16.1)
        .collect();
    let plane = Volume::new(
        std::path::Path::new("plane"),
        [n, n, n],
        [1.0, 1.0, 1.0],
        rtvg::volume::VoxelData::F32(data),
    )
    .unwrap();
    let mut rp = Renderer::new(&gpu, &plane).unwrap();
    let out = render(
        &mut rp,
        &plane,
        &orbit(&plane, 60.0, 20.0),
        &iso_settings(32, IsoShading::Deferred),
    );
    let aov = out.aov.unwrap();
    let mut hits = 0;
    for i in 0..aov.hit.len() {
        if aov.hit[i][3] != 0.0 {
            hits += 1;
            assert!(aov.normal_k1[i][3].abs() < 1e-3 && aov.direction_k2[i][3].abs() < 1e-3);
            assert!(
                (aov.normal_k1[i][0].abs() - 1.0).abs() < 1e-4,
                "normal along x"
            );
        }
    }
    assert!(hits > 100, "{hits} plane hits");
    // Looking away from the volume: no hit, every image zero.
    let away = Camera::orbit(DVec3::new(0.0, 500.0, 0.0), 0.0, 90.0, 10.0, 20.0);
    let out = render(
        &mut rp,
        &plane,
        &away,
        &iso_settings(32, IsoShading::Deferred),
    );
    let aov = out.aov.unwrap();
    assert!(aov
        .hit
        .iter()
        .chain(&aov.normal_k1)
        .chain(&aov.direction_k2)
        .all(|p| *p == [0.0; 4]));
    drop(rp);
    drop(r);
    finish(gpu);
}

/// A zero gradient on the surface: the double cone x^2 + y^2 - z^2 = 0,
/// whose apex is a critical point of the field, seen head on and from the
/// side. Every image stays finite; at the apex the curvature pass finds
/// no gradient (or a tiny one) and writes a zero normal or a finite one,
/// never a NaN.
#[test]
fn zero_gradient_at_a_cone_apex_stays_finite() {
    let gpu = gpu();
    let n = 33;
    let c = (n as f64 - 1.0) / 2.0;
    let data: Vec<f32> = (0..n * n * n)
        .map(|i| {
            let (x, y, z) = (
                (i % n) as f64 - c,
                ((i / n) % n) as f64 - c,
                (i / (n * n)) as f64 - c,
            );
            (x * x + y * y - z * z) as f32
        })
        .collect();
    let v = Volume::new(
        std::path::Path::new("cone"),
        [n, n, n],
        [1.0, 1.0, 1.0],
        rtvg::volume::VoxelData::F32(data),
    )
    .unwrap();
    let mut r = Renderer::new(&gpu, &v).unwrap();
    for (az, el) in [(0.0, 89.0), (30.0, 0.0), (45.0, 45.0)] {
        let out = render(
            &mut r,
            &v,
            &orbit(&v, az, el),
            &iso_settings(48, IsoShading::Deferred),
        );
        let aov = out.aov.unwrap();
        assert!(
            aov.hit
                .iter()
                .chain(&aov.normal_k1)
                .chain(&aov.direction_k2)
                .all(|p| p.iter().all(|x| x.is_finite())),
            "a non-finite AOV at azimuth {az}, elevation {el}"
        );
        assert!(out.hdr.iter().all(|p| p.iter().all(|x| x.is_finite())));
        assert!(aov.hit.iter().filter(|h| h[3] != 0.0).count() > 100);
    }
    drop(r);
    finish(gpu);
}

/// The probe (`Frame::readback_aov` on a one-pass `iso` or `hybrid`
/// frame, what `rtvg bench` measures those rows with): its image is the
/// one-pass frame's, its hits are the deferred intersection pass's, and
/// its gradient is the march's central differences at the hit.
///
/// Tolerances:
/// - image: the same cast_ray compiled as the compute probe and as the
///   fragment-stage ray caster: equal up to f32 rounding of the shading
///   (1e-6 of colours <= 1);
/// - hit: the same march and refinement: bit-identical to the deferred
///   intersection pass's (shading does not enter the march);
/// - gradient: against f64 central differences of the trilinear field at
///   the same (f32) point, the six trilinear samples' f32 rounding: the
///   sample positions p +- s carry half an ulp at coordinates <= 64
///   (3.8e-6 voxel) times the slope 1/32 per voxel, 1.2e-7 per sample,
///   over the difference's 2 voxels against |g| = 1/32: 4e-6 rad, 2.2e-4
///   degrees; asserted 1e-3 degrees;
/// - hybrid: each first crossing within 1e-4 voxel of the Catmull-Rom
///   level set (the torus test's derivation), and the crossings found on
///   the same pixels as the iso mode's (the same adaptive sampling).
#[test]
fn probe_reports_the_one_pass_hit_and_shading_gradient() {
    let gpu = gpu();
    let v = sdf(
        GeneratedKind::Torus {
            major: 0.55,
            minor: 0.25,
        },
        64,
    );
    let mut r = common::bricked(&gpu, &v, 16);
    let cam = orbit(&v, 30.0, 35.0);
    let tf = shell_tf();
    let mut frame = |s: &rtvg::model::RenderSettings, aov: bool| {
        r.render(&Frame {
            volume: &v,
            tf: &tf,
            value_map: ValueMap::default(),
            camera: &cam,
            light: &Light::default(),
            settings: s,
            split_passes: false,
            geometry: None,
            readback_hdr: true,
            readback_aov: aov,
        })
        .unwrap()
    };
    let mut s = iso_settings(64, IsoShading::March);
    s.gradients = rtvg::model::Gradients::OnTheFly;
    let plain = frame(&s, false);
    assert!(plain.aov.is_none());
    let probe = frame(&s, true);
    let deferred = frame(&iso_settings(64, IsoShading::Deferred), true);
    let worst_image = plain
        .hdr
        .iter()
        .zip(&probe.hdr)
        .flat_map(|(a, b)| a.iter().zip(b).map(|(x, y)| (x - y).abs()))
        .fold(0.0f32, f32::max);
    let pa = probe.aov.as_ref().expect("probe aov");
    let da = deferred.aov.as_ref().expect("deferred aov");
    assert_eq!(
        pa.hit, da.hit,
        "probe hits differ from the intersection pass's"
    );
    let field = |p: DVec3| v.sample(p);
    let (mut hits, mut worst_angle) = (0, 0.0f64);
    for (h, n) in pa.hit.iter().zip(&pa.normal_k1) {
        if h[3] == 0.0 {
            continue;
        }
        hits += 1;
        let p = DVec3::new(h[0] as f64, h[1] as f64, h[2] as f64);
        let g = DVec3::new(n[0] as f64, n[1] as f64, n[2] as f64);
        let c = rtvg::reference::central_gradient(&field, v.spacing, p);
        worst_angle = worst_angle.max(c.cross(g).length().atan2(c.dot(g)).to_degrees());
    }
    assert!(pa.direction_k2.iter().all(|d| *d == [0.0; 4]));
    // Hybrid: one surface at the zero level.
    let mut hs = settings(64, 64, 0.5);
    hs.blend = BlendMode::Hybrid;
    hs.isosurfaces = vec![rtvg::model::Isosurface {
        value: 0.0,
        opacity: 0.6,
        color: Some([0.9, 0.5, 0.2]),
    }];
    let hybrid = frame(&hs, true);
    let ha = hybrid.aov.as_ref().expect("hybrid probe aov");
    let (mut hybrid_hits, mut worst_level, mut differ) = (0, 0.0f64, 0);
    for (h, d) in ha.hit.iter().zip(&da.hit) {
        differ += ((h[3] == 0.0) != (d[3] == 0.0)) as usize;
        if h[3] == 0.0 {
            continue;
        }
        hybrid_hits += 1;
        assert_eq!(h[3], -1.0, "from the positive side");
        let p = DVec3::new(h[0] as f64, h[1] as f64, h[2] as f64);
        let (f, g) = v.catmull_rom_voxel(p - v.box_min() - 0.5);
        worst_level = worst_level.max(f.abs() / g.length());
    }
    println!(
        "probe: {hits} hits; image vs one-pass {worst_image:.2e}; gradient vs CPU central differences {worst_angle:.2e} degrees; hybrid: {hybrid_hits} first crossings, off the Catmull-Rom level set {worst_level:.2e} voxel, {differ} pixels differ from iso"
    );
    assert!(hits > 300, "{hits} hits");
    assert!(
        worst_image < 1e-6,
        "probe image differs by {worst_image:.2e}"
    );
    assert!(
        worst_angle < 1e-3,
        "gradient off by {worst_angle:.2e} degrees"
    );
    assert!(
        worst_level < 1e-4,
        "hybrid crossing off by {worst_level:.2e} voxel"
    );
    assert_eq!(differ, 0, "hybrid and iso hit different pixels");
    drop(r);
    finish(gpu);
}
