//! Hollow-marker ("donut") dot-grid targets: rendered views, whole and running off every
//! edge, under uneven light, JPEG re-encoded, 16-bit, light-on-dark, calibrated and
//! compared with the rendered truth; a view without its markers refused by the binary.
#![allow(clippy::unwrap_used)]

use std::path::Path;

use assert_cmd::Command;
use nalgebra::Vector3;
use shockdic::calibration::{self, CalibrationConfig, CalibrationFile, Camera, Pose, Target};
use shockdic::io::Frame;
use shockdic::synthetic::dots::{self, DotsRenderConfig, PoseSampling, StereoRig};

/// A hollow-marker target written as TOML (through the unit-suffixed keys) and loaded.
fn target(dir: &Path, extra: &str, dark: bool) -> (Target, std::path::PathBuf) {
    let path = dir.join("hollow.toml");
    std::fs::write(
        &path,
        format!(
            "marker_style = \"hollow\"\nspacing_m = 0.002\ndot_diameter_m = 0.001\n\
             dark_dots = {dark}\nx_marker_offset = 4\ny_marker_offset = 3\n{extra}"
        ),
    )
    .unwrap();
    (Target::load(&path).unwrap(), path)
}

/// A small stereo rig (half the moderate rig's resolution): 512×384 px, fx ≈ 1200 px,
/// ≈ 58 µm/px at 70 mm (2 mm pitch ≈ 34 px), k1 = −0.25, 15.6° stereo angle.
fn rig(seed: u64) -> StereoRig {
    let d = 0.07;
    let cam = |fx: f64, cx: f64, cy: f64, k1: f64| Camera {
        fx,
        fy: fx - 1.0,
        cx,
        cy,
        skew: 0.0,
        dist: [k1, 0.05, 0.0, 0.0, 0.0],
        width: 512,
        height: 384,
    };
    StereoRig {
        cameras: vec![
            (cam(1200.0, 257.3, 190.1, -0.25), Pose::identity()),
            (
                cam(1206.0, 253.8, 193.4, -0.22),
                dots::converging_rig(d, 15.6),
            ),
        ],
        sampling: PoseSampling {
            max_tilt_deg: 35.0,
            min_tilt_deg: 10.0,
            max_roll_deg: 20.0,
            centre_m: Vector3::new(0.0, 0.0, d),
            jitter_m: Vector3::new(0.002, 0.002, 0.005),
            from_behind: false,
            margin_px: 20.0,
            seed,
        },
    }
}

/// Errors against the rendered truth.
#[derive(Debug)]
struct Errors {
    fx_rel: [f64; 2],
    pp_px: [f64; 2],
    t_rel: f64,
    rot_deg: f64,
    rms_px: f64,
}

fn errors(out: &CalibrationFile, rig: &StereoRig) -> Errors {
    let mut fx_rel = [0.0; 2];
    let mut pp_px = [0.0; 2];
    for c in 0..2 {
        let (t, e) = (&rig.cameras[c].0, &out.cameras[c]);
        fx_rel[c] = (e.fx / t.fx - 1.0).abs().max((e.fy / t.fy - 1.0).abs());
        pp_px[c] = (e.cx - t.cx).hypot(e.cy - t.cy);
    }
    let ts = rig.cameras[1].1;
    let es = out.stereo_pose().unwrap().unwrap();
    Errors {
        fx_rel,
        pp_px,
        t_rel: es.translation.norm() / ts.translation.norm() - 1.0,
        rot_deg: (es.rotation * ts.rotation.inverse()).angle().to_degrees(),
        rms_px: out.rms_px,
    }
}

// Today's tolerances of the filled grid on the moderate rig (tests/calibration.rs), as they
// are, although this rig has half its resolution (each pixel twice as large).
/// fx within 3e-4.
const FX_REL: f64 = 3e-4;
/// Principal point within 0.5 px.
const PP_PX: f64 = 0.5;
/// |T| within 3e-4.
const T_REL: f64 = 3e-4;
/// Relative rotation within 0.01° from 10 views or more (the moderate rig's 12)…
const ROT_DEG: f64 = 0.01;
/// …and within 0.015° from 8 views, as today's mirrored set of 8 views.
const ROT_DEG_8_VIEWS: f64 = 0.015;
/// RMS reprojection: 1 % noise on 17 px dots, as the filled grid's 0.02 px.
const RMS_PX: f64 = 0.02;
/// JPEG blocking adds ≈ 0.02 px of centring noise at quality 90.
const JPEG_RMS_PX: f64 = 0.05;
/// The spacing check of a rendered (perfectly printed) target: centring noise of ≈ 0.01 px
/// at 58 µm/px moves a 2 mm neighbour distance by ≈ √2 · 0.6 µm ≈ 0.04 % (observed
/// 0.047–0.057 %); 0.1 % RMS is twice that.
const SPACING_RMS: f64 = 1e-3;
/// …and no bias: the mean over ≈ 2000 pairs averages the noise down to ≈ 0.001 %; a scale
/// error of the calibration would show here (observed |mean| ≤ 0.0008 %).
const SPACING_MEAN: f64 = 5e-5;

fn render(
    t: &Target,
    rig: &StereoRig,
    n: usize,
    cfg: &DotsRenderConfig,
) -> Vec<calibration::ViewImages> {
    let poses = dots::random_poses(t, &rig.cameras, n, &rig.sampling).unwrap();
    dots::render_views(&rig.cameras, &poses, t, cfg).unwrap()
}

fn check(out: &CalibrationFile, rig: &StereoRig, rms_px: f64) -> Errors {
    let e = errors(out, rig);
    println!(
        "{e:?}\nspacing {:?}\nwarnings {:?}",
        out.spacing_check, out.warnings
    );
    for c in 0..2 {
        assert!(e.fx_rel[c] < FX_REL, "cam{c}: {e:?}");
        assert!(e.pp_px[c] < PP_PX, "cam{c}: {e:?}");
    }
    assert!(e.t_rel.abs() < T_REL, "{e:?}");
    let rot = if out.views.len() >= 10 {
        ROT_DEG
    } else {
        ROT_DEG_8_VIEWS
    };
    assert!(e.rot_deg < rot, "{e:?}");
    assert!(e.rms_px < rms_px, "{e:?}");
    let sc = out.spacing_check.unwrap();
    assert!(sc.rms_rel_error < SPACING_RMS && sc.pairs > 100, "{sc:?}");
    assert!(sc.mean_rel_error.abs() < SPACING_MEAN, "{sc:?}");
    assert_eq!(out.camera_rms_px.len(), 2);
    e
}

/// A printed 10 × 7 grid wholly in view, filling most of the field as a calibration grid
/// should.
#[test]
fn whole_grid_calibrates() {
    let tmp = tempfile::tempdir().unwrap();
    let (t, _) = target(tmp.path(), "cols = 10\nrows = 7\n", true);
    let rig = rig(3);
    let views = render(&t, &rig, 10, &DotsRenderConfig::default());
    // A small grid in the image centre does not determine k2: fixed as `--free-dist auto`
    // (the binary's default) does.
    let cfg = CalibrationConfig {
        auto_distortion: true,
        ..Default::default()
    };
    let out = calibration::calibrate(&views, &t, &cfg).unwrap();
    check(&out, &rig, RMS_PX);
    assert_eq!(out.views.len(), 10);
    // Every whole dot is numbered: 70 per image.
    assert!(out
        .views
        .iter()
        .all(|v| v.dots.iter().all(|d| d.len() == 70)));
}

/// The plate fills every view (the grid runs off every edge), the light falls by half
/// across the image, with vignetting; dots cut by the edge are left out.
#[test]
fn grid_off_the_image_under_uneven_light_calibrates() {
    let tmp = tempfile::tempdir().unwrap();
    let (t, _) = target(tmp.path(), "", true);
    let rig = rig(5);
    let cfg = DotsRenderConfig {
        light_gradient: 0.5,
        vignetting: 0.3,
        ..Default::default()
    };
    let views = render(&t, &rig, 8, &cfg);
    let out = calibration::calibrate(&views, &t, &CalibrationConfig::default()).unwrap();
    check(&out, &rig, RMS_PX);
    // More dots than a 8 × 6 grid, with negative indices: the grid runs off the image.
    let v = &out.views[0];
    assert!(v.dots[0].len() > 60, "{}", v.dots[0].len());
    assert!(v.dots[0].iter().any(|ij| ij[0] < 0 || ij[1] < 0));
}

/// JPEG re-encoding (quality 90: 8 × 8 blocking), encoded and decoded with the image crate.
#[test]
fn jpeg_reencoded_views_calibrate() {
    use image::codecs::jpeg::JpegEncoder;
    let tmp = tempfile::tempdir().unwrap();
    let (t, _) = target(tmp.path(), "", true);
    let rig = rig(7);
    let mut views = render(&t, &rig, 8, &DotsRenderConfig::default());
    for v in &mut views {
        for f in &mut v.frames {
            let bytes: Vec<u8> = f
                .data
                .iter()
                .map(|&x| x.round().clamp(0.0, 255.0) as u8)
                .collect();
            let mut jpg = Vec::new();
            JpegEncoder::new_with_quality(&mut jpg, 90)
                .encode(
                    &bytes,
                    f.width as u32,
                    f.height as u32,
                    image::ExtendedColorType::L8,
                )
                .unwrap();
            let back = image::load_from_memory(&jpg).unwrap().to_luma8();
            let mut g = Frame::zeros(f.width, f.height, 8);
            for (o, p) in g.data.iter_mut().zip(back.as_raw()) {
                *o = f32::from(*p);
            }
            *f = g;
        }
    }
    let out = calibration::calibrate(&views, &t, &CalibrationConfig::default()).unwrap();
    check(&out, &rig, JPEG_RMS_PX);
}

/// Bright dots on a dark plate, 16-bit images.
#[test]
fn light_on_dark_16_bit_calibrates() {
    let tmp = tempfile::tempdir().unwrap();
    let (t, _) = target(tmp.path(), "", false);
    let rig = rig(9);
    let cfg = DotsRenderConfig {
        bit_depth: 16,
        ..Default::default()
    };
    let views = render(&t, &rig, 8, &cfg);
    let out = calibration::calibrate(&views, &t, &CalibrationConfig::default()).unwrap();
    check(&out, &rig, RMS_PX);
}

/// Views in which the markers are out of sight are refused through the binary, each named
/// with its reason; with too few views left, exit 2. `--debug-images` still draws them.
#[test]
fn views_without_markers_are_refused_by_name() {
    let tmp = tempfile::tempdir().unwrap();
    let (t, path) = target(tmp.path(), "", true);
    // The same plate with its markers 40 pitches away: out of every view.
    let far = Target {
        x_marker_offset: Some(40),
        y_marker_offset: Some(30),
        ..t.clone()
    };
    let rig = rig(11);
    let poses = dots::random_poses(&t, &rig.cameras, 3, &rig.sampling).unwrap();
    let views =
        dots::render_views(&rig.cameras, &poses, &far, &DotsRenderConfig::default()).unwrap();
    let dir = tmp.path().join("views");
    for c in 0..2 {
        std::fs::create_dir_all(dir.join(format!("cam{c}"))).unwrap();
    }
    for v in &views {
        for (c, f) in v.frames.iter().enumerate() {
            shockdic::io::write_frame_tiff(dir.join(format!("cam{c}")).join(&v.name), f).unwrap();
        }
    }
    let dbg = tmp.path().join("debug");
    let out = Command::cargo_bin("shockdic")
        .unwrap()
        .args(["--quiet", "calibrate"])
        .arg(&dir)
        .arg("--target")
        .arg(&path)
        .arg("-o")
        .arg(tmp.path().join("calib.json"))
        .arg("--debug-images")
        .arg(&dbg)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("view_000.tif") && err.contains("hollow marker"),
        "{err}"
    );
    assert!(dbg.join("view_000_cam0.png").is_file());
    assert!(!tmp.path().join("calib.json").exists());
}
