//! Calibration on rendered dot-grid views with known truth (`shockdic::synthetic::dots`).
//!
//! Each test renders a stereo rig's views from exact geometry (supersampled ray casting
//! through the true camera model), calibrates, and compares the estimate with the rig that
//! rendered it. Errors are printed (`cargo test --release --test calibration -- --nocapture`).
#![allow(clippy::unwrap_used)]

use nalgebra::{Matrix3, Vector2, Vector3};
use shockdic::calibration::{
    self, detect, CalibrationConfig, CalibrationFile, Camera, Pose, Target,
};
use shockdic::synthetic::dots::{self, DotsRenderConfig, StereoRig};

fn target() -> Target {
    Target::load(
        &std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("calib/targets/grid-9x9-2mm.toml"),
    )
    .unwrap()
}

#[derive(Debug)]
struct Errors {
    fx_rel: [f64; 2],
    fy_rel: [f64; 2],
    pp_px: [f64; 2],
    t_rel: f64,
    rot_deg: f64,
    rms_px: f64,
    /// Rigid-aligned RMS error of a triangulated held-out grid, metres.
    shape_m: f64,
}

/// Midpoint triangulation of one point seen at `uv0`, `uv1` (cam0 frame).
fn triangulate(
    c0: &Camera,
    c1: &Camera,
    s: &Pose,
    uv0: Vector2<f64>,
    uv1: Vector2<f64>,
) -> Vector3<f64> {
    let d0 = c0.ray(uv0).unwrap();
    let inv = s.inverse();
    let o1 = inv.translation;
    let d1 = inv.rotation * c1.ray(uv1).unwrap();
    // Closest points of o0 + a d0 and o1 + b d1 (o0 = 0).
    let w = -o1;
    let (a, b, c, d, e) = (
        d0.dot(&d0),
        d0.dot(&d1),
        d1.dot(&d1),
        d0.dot(&w),
        d1.dot(&w),
    );
    let den = a * c - b * b;
    let sa = (b * e - c * d) / den;
    let sb = (a * e - b * d) / den;
    ((d0 * sa) + (o1 + d1 * sb)) / 2.0
}

/// RMS distance after the best rigid alignment (Kabsch) of `a` onto `b`.
fn aligned_rms(a: &[Vector3<f64>], b: &[Vector3<f64>]) -> f64 {
    let n = a.len() as f64;
    let ca = a.iter().sum::<Vector3<f64>>() / n;
    let cb = b.iter().sum::<Vector3<f64>>() / n;
    let mut h = Matrix3::zeros();
    for (p, q) in a.iter().zip(b) {
        h += (p - ca) * (q - cb).transpose();
    }
    let svd = h.svd(true, true);
    let (u, vt) = (svd.u.unwrap(), svd.v_t.unwrap());
    let mut d = Matrix3::identity();
    if (vt.transpose() * u.transpose()).determinant() < 0.0 {
        d[(2, 2)] = -1.0;
    }
    let r = vt.transpose() * d * u.transpose();
    (a.iter()
        .zip(b)
        .map(|(p, q)| (r * (p - ca) + cb - q).norm_squared())
        .sum::<f64>()
        / n)
        .sqrt()
}

fn errors(out: &CalibrationFile, rig: &StereoRig, t: &Target) -> Errors {
    let mut fx_rel = [0.0; 2];
    let mut fy_rel = [0.0; 2];
    let mut pp_px = [0.0; 2];
    for c in 0..2 {
        let (tc, e) = (&rig.cameras[c].0, &out.cameras[c]);
        fx_rel[c] = e.fx / tc.fx - 1.0;
        fy_rel[c] = e.fy / tc.fy - 1.0;
        pp_px[c] = ((e.cx - tc.cx).powi(2) + (e.cy - tc.cy).powi(2)).sqrt();
    }
    let ts = rig.cameras[1].1;
    let es = out.stereo_pose().unwrap().unwrap();
    // A held-out pose, triangulated from exact projections with the estimated calibration.
    let mut sampling = rig.sampling.clone();
    sampling.seed ^= 0xdead_beef;
    let hold = dots::random_poses(t, &rig.cameras, 1, &sampling).unwrap()[0];
    let truth: Vec<Vector3<f64>> = t.points().iter().map(|p| hold.apply(p)).collect();
    let rec: Vec<Vector3<f64>> = truth
        .iter()
        .map(|x| {
            let uv0 = rig.cameras[0].0.project(x).unwrap();
            let uv1 = rig.cameras[1].0.project(&ts.apply(x)).unwrap();
            triangulate(&out.cameras[0], &out.cameras[1], &es, uv0, uv1)
        })
        .collect();
    Errors {
        fx_rel,
        fy_rel,
        pp_px,
        t_rel: es.translation.norm() / ts.translation.norm() - 1.0,
        rot_deg: (es.rotation * ts.rotation.inverse()).angle().to_degrees(),
        rms_px: out.rms_px,
        shape_m: aligned_rms(&rec, &truth),
    }
}

fn run(rig: &StereoRig, n: usize, cfg: &CalibrationConfig) -> (CalibrationFile, Errors) {
    let t = target();
    let poses = dots::random_poses(&t, &rig.cameras, n, &rig.sampling).unwrap();
    let views = dots::render_views(&rig.cameras, &poses, &t, &DotsRenderConfig::default()).unwrap();
    let out = calibration::calibrate(&views, &t, cfg).unwrap();
    let e = errors(&out, rig, &t);
    println!(
        "{e:?}\nwarnings: {:?}\nsolver: {}",
        out.warnings, out.solver
    );
    (out, e)
}

/// The goal on the study-like rig: fx and |T| within 0.1 %.
const STUDY_FX_REL: f64 = 1e-3;
const STUDY_T_REL: f64 = 1e-3;
/// The relative rotation is bounded by the principal point, which a 1.7° field of view
/// hardly determines (σ(cx) ≈ 4–15 px ⇒ σ(R) ≈ 0.06°): the check is that the error stays
/// within 3 of the reported standard deviations, not the 0.01° goal (not reached).
const STUDY_ROT_SIGMAS: f64 = 3.0;
/// 1 % noise on 8-bit images gives ≈ 0.012 px centroid noise on ≈ 10 px dots.
const STUDY_RMS_PX: f64 = 0.03;
/// Triangulated grid shape error (after rigid alignment): 2 µm is 0.02 px at 95 µm/px.
const STUDY_SHAPE_M: f64 = 2e-6;

#[test]
fn study_like_rig() {
    let rig = dots::study_like_rig(7);
    let mut cfg = CalibrationConfig::default();
    // At r_max = 0.017 (normalised) only k1 has any effect (≈ 0.007 px per 0.1 of k1).
    cfg.bundle.free_distortion = [true, false, false, false, false];
    let (out, e) = run(&rig, 20, &cfg);
    for c in 0..2 {
        assert!(e.fx_rel[c].abs() < STUDY_FX_REL, "cam{c} fx: {e:?}");
        assert!(e.fy_rel[c].abs() < STUDY_FX_REL, "cam{c} fy: {e:?}");
    }
    assert!(e.t_rel.abs() < STUDY_T_REL, "{e:?}");
    let sr = out.std.stereo.unwrap().rvec_rad;
    let sigma_deg = (sr[0].powi(2) + sr[1].powi(2) + sr[2].powi(2))
        .sqrt()
        .to_degrees();
    assert!(
        e.rot_deg < STUDY_ROT_SIGMAS * sigma_deg,
        "{e:?}, σ = {sigma_deg}°"
    );
    assert!(e.rms_px < STUDY_RMS_PX, "{e:?}");
    assert!(e.shape_m < STUDY_SHAPE_M, "{e:?}");
    assert!((out.stereo_angle_deg.unwrap() - 15.6).abs() < 0.5);
    assert_eq!(out.views.len(), 20);
}

/// Moderate rig: the wide field determines everything well; observed errors are 3–10×
/// smaller than these bounds (seed 11: fx 6e-5, pp 0.15 px, |T| 3e-5, R 0.0018°).
const MOD_FX_REL: f64 = 3e-4;
const MOD_PP_PX: f64 = 0.5;
const MOD_T_REL: f64 = 3e-4;
const MOD_ROT_DEG: f64 = 0.01;
/// The mirrored set has 8 views instead of 12: a ≈ 1.5× looser rotation bound.
const MIRROR_ROT_DEG: f64 = 0.015;
const MOD_RMS_PX: f64 = 0.02;
/// Distortion coefficient error (k1 ≈ −0.25; 0.005 is ≈ 0.2 px at the image corner).
const MOD_K1_ABS: f64 = 5e-3;

#[test]
fn moderate_rig() {
    let rig = dots::moderate_rig(11);
    let (out, e) = run(&rig, 12, &CalibrationConfig::default());
    for c in 0..2 {
        assert!(e.fx_rel[c].abs() < MOD_FX_REL, "cam{c}: {e:?}");
        assert!(e.fy_rel[c].abs() < MOD_FX_REL, "cam{c}: {e:?}");
        assert!(e.pp_px[c] < MOD_PP_PX, "cam{c}: {e:?}");
        assert!((out.cameras[c].dist[0] - rig.cameras[c].0.dist[0]).abs() < MOD_K1_ABS);
    }
    assert!(e.t_rel.abs() < MOD_T_REL, "{e:?}");
    assert!(e.rot_deg < MOD_ROT_DEG, "{e:?}");
    assert!(e.rms_px < MOD_RMS_PX, "{e:?}");
    // Good geometry: no weak-geometry warning about views, tilts or conditioning.
    assert!(
        !out.warnings
            .iter()
            .any(|w| w.contains("views") || w.contains("tilted") || w.contains("near-singular")),
        "{:?}",
        out.warnings
    );
}

#[test]
fn mirrored_rig_calibrates() {
    // The study looked at the target through a 45° mirror: every image is mirrored, as if
    // the (transparent) target were seen from behind. The markers keep the numbering
    // physical, so the rig is recovered as well as without the mirror.
    let mut rig = dots::moderate_rig(5);
    rig.sampling.from_behind = true;
    let t = target();
    let poses = dots::random_poses(&t, &rig.cameras, 8, &rig.sampling).unwrap();
    let views = dots::render_views(&rig.cameras, &poses, &t, &DotsRenderConfig::default()).unwrap();
    let g = detect::detect_grid(&views[0].frames[1], &t, &Default::default()).unwrap();
    assert!(g.mirrored);
    let out = calibration::calibrate(&views, &t, &CalibrationConfig::default()).unwrap();
    let e = errors(&out, &rig, &t);
    println!("mirrored: {e:?}");
    for c in 0..2 {
        assert!(e.fx_rel[c].abs() < MOD_FX_REL, "{e:?}");
        assert!(e.pp_px[c] < MOD_PP_PX, "{e:?}");
    }
    assert!(
        e.t_rel.abs() < MOD_T_REL && e.rot_deg < MIRROR_ROT_DEG,
        "{e:?}"
    );
}

#[test]
fn three_views_are_flagged_weak() {
    let rig = dots::study_like_rig(3);
    let mut cfg = CalibrationConfig::default();
    cfg.bundle.free_distortion = [true, false, false, false, false];
    let (out, _) = run(&rig, 3, &cfg);
    assert!(
        out.warnings.iter().any(|w| w.contains("only 3 views")),
        "{:?}",
        out.warnings
    );
}

/// "Not confident nonsense": the focal-length error of a weak set stays within this many
/// reported standard deviations.
const WEAK_FX_SIGMAS: f64 = 4.0;

#[test]
fn fronto_parallel_views_are_flagged_weak() {
    let mut rig = dots::moderate_rig(9);
    rig.sampling.max_tilt_deg = 2.0;
    let (out, e) = run(&rig, 6, &CalibrationConfig::default());
    assert!(
        out.warnings.iter().any(|w| w.contains("tilted by")),
        "{:?}",
        out.warnings
    );
    assert!(
        out.warnings.iter().any(|w| w.contains("near-singular")),
        "{:?}",
        out.warnings
    );
    for c in 0..2 {
        let sigma_rel = out.std.cameras[c].fx / out.cameras[c].fx;
        assert!(
            e.fx_rel[c].abs() < WEAK_FX_SIGMAS * sigma_rel,
            "cam{c}: {e:?}, σ/f = {sigma_rel}"
        );
    }
}

/// Centroid accuracy of the detector alone: detected centres, corrected for the
/// perspective bias with the true camera and pose, against the true projections.
/// 1 % noise on ≈ 35 px dots gives ≈ 0.007 px; systematic pixelisation error < 0.005 px.
const DETECT_RMS_PX: f64 = 0.015;

#[test]
fn detected_centres_match_projections() {
    let rig = dots::moderate_rig(21);
    let t = target();
    let pose = dots::random_poses(&t, &rig.cameras[..1], 1, &rig.sampling).unwrap()[0];
    let cam = rig.cameras[0].0;
    let frame = dots::render_view(&cam, &pose, &t, &DotsRenderConfig::default(), 3).unwrap();
    let g = detect::detect_grid(&frame, &t, &Default::default()).unwrap();
    let (mut s_raw, mut s_cor) = (0.0, 0.0);
    for (i, p) in t.points().iter().enumerate() {
        let truth = cam.project(&pose.apply(p)).unwrap();
        let bias = detect::centroid_bias_px(&cam, &pose, p, t.diameter_of(i) / 2.0).unwrap();
        s_raw += (g.centres_px[i] - truth).norm_squared();
        s_cor += (g.centres_px[i] - bias - truth).norm_squared();
    }
    let n = t.len() as f64;
    let (raw, cor) = ((s_raw / n).sqrt(), (s_cor / n).sqrt());
    println!("detection RMS: raw centroids {raw:.4} px, bias-corrected {cor:.4} px");
    assert!(cor < DETECT_RMS_PX, "{cor}");
    assert!(
        cor < raw,
        "the bias correction must help at this magnification"
    );
}

/// Numbering on rendered images: at any in-plane rotation, mirrored or not, with bright or
/// dark dots, detected dot i is within a fraction of a pixel of the true projection of dot i.
const NUMBERING_TOL_PX: f64 = 0.2;

#[test]
fn numbering_on_rendered_images_survives_rotation_mirror_and_polarity() {
    let mut t = target();
    let base = dots::moderate_rig(31);
    for (k, &(roll, behind, dark)) in [
        (170.0, false, true),
        (100.0, true, true),
        (60.0, false, false),
    ]
    .iter()
    .enumerate()
    {
        t.dark_dots = dark;
        let mut s = base.sampling.clone();
        s.max_roll_deg = 180.0;
        s.from_behind = behind;
        s.seed = k as u64;
        // Draw until the roll is near the wanted one (cheap: only projections).
        let pose = (0..)
            .map(|i| {
                s.seed = 1000 * k as u64 + i;
                dots::random_poses(&t, &base.cameras[..1], 1, &s).unwrap()[0]
            })
            .find(|p| {
                let x = p.rotation * Vector3::x();
                let ang = x.y.atan2(x.x).to_degrees().abs();
                (ang - roll).abs() < 25.0
            })
            .unwrap();
        let cam = base.cameras[0].0;
        let frame = dots::render_view(&cam, &pose, &t, &DotsRenderConfig::default(), 5).unwrap();
        let g = detect::detect_grid(&frame, &t, &Default::default()).unwrap();
        assert_eq!(g.mirrored, behind);
        for (i, p) in t.points().iter().enumerate() {
            let truth = cam.project(&pose.apply(p)).unwrap();
            let e = (g.centres_px[i] - truth).norm();
            assert!(
                e < NUMBERING_TOL_PX,
                "roll {roll} behind {behind} dark {dark}: dot {i} off by {e} px"
            );
        }
    }
}

#[test]
fn too_few_views_is_an_error() {
    let rig = dots::study_like_rig(1);
    let t = target();
    let poses = dots::random_poses(&t, &rig.cameras, 2, &rig.sampling).unwrap();
    let views = dots::render_views(&rig.cameras, &poses, &t, &DotsRenderConfig::default()).unwrap();
    let e = calibration::calibrate(&views, &t, &CalibrationConfig::default()).unwrap_err();
    assert!(e.to_string().contains("usable view"), "{e}");
}

/// Dots large against the automatic threshold window (≈ 60 px dots, 73 px window) are still
/// found, numbered and centred.
#[test]
fn large_dots_are_found() {
    let t = Target {
        rows: 4,
        cols: 5,
        spacing: 0.002,
        dot_diameter: 0.0015,
        dark_dots: true,
        marker_diameter: None,
        markers: vec![],
        ..Default::default()
    };
    let cam = Camera::pinhole(1600.0, 1600.0, 460, 360);
    let pose = Pose::from_rvec(
        Vector3::new(0.1, -0.15, 0.05),
        Vector3::new(-0.004, -0.003, 0.04),
    );
    let frame = dots::render_view(&cam, &pose, &t, &DotsRenderConfig::default(), 1).unwrap();
    let g = detect::detect_grid(&frame, &t, &Default::default()).unwrap();
    for (i, p) in t.points().iter().enumerate() {
        let truth = cam.project(&pose.apply(p)).unwrap();
        assert!(
            (g.centres_px[i] - truth).norm() < NUMBERING_TOL_PX,
            "dot {i}"
        );
    }
}

/// One camera behind a mirror (its images flipped left–right, a left-handed camera) cannot
/// be a rigid transform of the other: refused with a clear message instead of a bad fit.
#[test]
fn one_mirrored_camera_is_refused() {
    let t = target();
    let rig = dots::study_like_rig(2);
    let poses = dots::random_poses(&t, &rig.cameras, 6, &rig.sampling).unwrap();
    let views: Vec<calibration::ViewPoints> = poses
        .iter()
        .enumerate()
        .map(|(v, pose)| calibration::ViewPoints {
            name: format!("view_{v:03}.tif"),
            points: rig
                .cameras
                .iter()
                .enumerate()
                .map(|(c, (cam, rel))| {
                    Ok(t.points()
                        .iter()
                        .map(|p| {
                            let uv = cam.project(&rel.compose(pose).apply(p)).unwrap();
                            // cam1's images flipped left-right.
                            if c == 1 {
                                Vector2::new(cam.width as f64 - 1.0 - uv.x, uv.y)
                            } else {
                                uv
                            }
                        })
                        .collect())
                })
                .collect(),
        })
        .collect();
    let e = calibration::calibrate_points(
        &views,
        &[(400, 250), (400, 250)],
        &t,
        &CalibrationConfig::default(),
    )
    .unwrap_err();
    assert!(e.to_string().contains("mirrored relative to cam0"), "{e}");
}
