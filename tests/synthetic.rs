//! The synthetic renderer against independent truths: the projected image of a circle, a
//! rendered rigid translation, the sensor statistics, determinism, and bad scenes.
use std::path::{Path, PathBuf};

use nalgebra::{Matrix3, Vector2, Vector3};
use shockdic::calibration::camera::{Camera, Pose};
use shockdic::calibration::target::Target;
use shockdic::synthetic::dots::{render_view, DotsRenderConfig};
use shockdic::synthetic::experiment::{synth_file, Experiment, SynthOptions};
use shockdic::synthetic::photometry::{expose, SensorConfig};
use shockdic::synthetic::render::CameraRays;

fn scene_file(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

/// A tiny one-camera, fronto-parallel scene moving rigidly in-plane.
fn rigid_scene(shift_px: f64, noise: f64) -> String {
    // 70 µm/px; velocity chosen so that frame k is shifted by k·shift_px pixels.
    let v = shift_px * 70e-6 / 100e-9;
    format!(
        r#"
[cameras]
count = 1
width_px = 64
height_px = 48
scale_m_per_px = 70e-6
stereo_angle_deg = 0.0
noise_rel = {noise}
psf_sigma_px = 0.0
supersample = 3
[speckle]
size_px = 5.0
density = 0.03
seed = 4
[frames]
count = 3
interval_s = 100e-9
[motion]
source = "rigid"
velocity_mps = [{v}, 0.0, 0.0]
start_s = 0.0
"#
    )
}

#[test]
fn rendered_rigid_translation_is_the_reference_shifted() {
    let dir = tempfile::tempdir().unwrap();
    let p = scene_file(dir.path(), "rigid.toml", &rigid_scene(2.0, 0.0));
    let (exp, _) = Experiment::from_file(&p, false).unwrap();
    // Truth: the image displacement of a material point is the translation over the scale.
    let cam = &exp.rig[0];
    for &(x, y) in &[(0.0, 0.0), (1e-3, -0.5e-3), (-1.5e-3, 1e-3)] {
        let (u, _) = exp.motion.relative(x, y, exp.times[1], exp.times[0]);
        let a = cam.project(&Vector3::new(x, y, 0.0)).unwrap();
        let b = cam
            .project(&Vector3::new(x + u[0], y + u[1], u[2]))
            .unwrap();
        // Fronto-parallel pinhole: Δu = U·fx/D = U/scale exactly; 0.001 px is the issue's bound.
        assert!(((b.x - a.x) - u[0] / 70e-6).abs() < 1e-3, "{}", b.x - a.x);
        assert!((b.y - a.y).abs() < 1e-3);
    }
    // Rendering: frame 1 (2 px shift, noise-free, no PSF, exact quantisation off by ≤ 0.5 grey
    // level) equals frame 0 moved 2 px to the right.
    let rays = CameraRays::new(cam, 3).unwrap();
    let f0 = rays
        .render(&exp.surface, &exp.motion, &[exp.times[0]], exp.times[0])
        .unwrap();
    let f1 = rays
        .render(&exp.surface, &exp.motion, &[exp.times[1]], exp.times[0])
        .unwrap();
    let mut worst = 0.0f64;
    for y in 0..48 {
        for x in 2..64 {
            worst = worst.max((f1[y * 64 + x] - f0[y * 64 + x - 2]).abs());
        }
    }
    // The same subsample points see the same material points: equal to rounding.
    assert!(worst < 1e-6, "largest difference {worst} grey levels");
    // And it is textured: a 2 px shift changes the image.
    let diff: f64 = f0.iter().zip(&f1).map(|(a, b)| (a - b).abs()).sum::<f64>() / f0.len() as f64;
    assert!(diff > 10.0, "{diff}");
}

#[test]
fn sensor_mean_and_noise_match_the_configuration() {
    let cfg = SensorConfig {
        bit_depth: 10,
        psf_sigma_px: 0.0,
        vignetting: 0.0,
        noise_rel: 0.01,
        read_noise_fraction: 0.3,
    };
    let (w, h) = (200, 200);
    for level in [200.0, 511.5, 800.0] {
        let f = expose(&vec![level; w * h], w, h, &cfg, 9).unwrap();
        let n = f.data.len() as f64;
        let mean = f.data.iter().map(|&v| v as f64).sum::<f64>() / n;
        let var = f
            .data
            .iter()
            .map(|&v| (v as f64 - mean).powi(2))
            .sum::<f64>()
            / (n - 1.0);
        let (a, b) = cfg.noise_model();
        // Expected: shot + read noise, plus 1/12 grey level² of rounding.
        let expect = (a * level + b + 1.0 / 12.0).sqrt();
        // Mean: 3 standard errors; std: 40 000 samples estimate σ to ≈ 0.4 %, allow 2 %.
        assert!(
            (mean - level).abs() < 3.0 * expect / n.sqrt() + 0.01,
            "mean {mean} vs {level}"
        );
        assert!(
            (var.sqrt() / expect - 1.0).abs() < 0.02,
            "σ {} vs {expect}",
            var.sqrt()
        );
    }
    // At mid-scale the noise is noise_rel of full scale.
    let mid = 0.5 * 1023.0;
    let (a, b) = cfg.noise_model();
    assert!(((a * mid + b).sqrt() - 0.01 * 1023.0).abs() < 1e-9);
    // A uniform surface rendered through the whole chain has the configured paint level.
    let dir = tempfile::tempdir().unwrap();
    let text = rigid_scene(0.0, 0.0).replace(
        "density = 0.03",
        "density = 0.03\ncontrast = 0.0\nbackground = 0.4",
    );
    let p = scene_file(dir.path(), "flat.toml", &text);
    let (exp, _) = Experiment::from_file(&p, false).unwrap();
    let rays = CameraRays::new(&exp.rig[0], 2).unwrap();
    let f = exp.render_frame(&rays, 0, 1).unwrap();
    assert!(f
        .data
        .iter()
        .all(|&v| (v as f64 - (0.4 * 1023.0f64).round()).abs() < 0.51));
}

#[test]
fn calibration_dot_centroids_match_the_projected_ellipse_centres() {
    let target = Target::load(Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/calib/targets/grid-7x7-1mm.toml"
    )))
    .unwrap();
    let cfg = DotsRenderConfig {
        supersample: 16,
        blur_sigma_px: 0.0,
        vignetting: 0.0,
        light_gradient: 0.0,
        noise_sigma: 0.0,
        bit_depth: 16,
        ..DotsRenderConfig::default()
    };
    let cam = Camera::pinhole(3000.0, 3000.0, 200, 160);
    for (k, tilt) in [0.0f64, 0.3, -0.45].iter().enumerate() {
        // Target centred 0.15 m in front of the camera, tilted about x and y.
        let r = nalgebra::Rotation3::from_euler_angles(*tilt, 0.6 * tilt, 0.1 * k as f64);
        let centre = Vector3::new(3e-3, 3e-3, 0.0);
        let pose = Pose {
            rotation: r,
            translation: Vector3::new(0.0, 0.0, 0.15) - r * centre,
        };
        let f = render_view(&cam, &pose, &target, &cfg, 1).unwrap();
        let fs = 65535.0;
        let bg = cfg.background * fs;
        // Homography of the target plane and the image ellipse of each circle.
        let kmat = cam.k_matrix();
        let rm = pose.rotation.matrix();
        let hmat = kmat
            * Matrix3::from_columns(&[
                rm.column(0).into_owned(),
                rm.column(1).into_owned(),
                pose.translation,
            ]);
        let hinv = hmat.try_inverse().unwrap();
        let mut worst = 0.0f64;
        for (i, p) in target.points().iter().enumerate() {
            let rad = target.diameter_of(i) / 2.0;
            // Circle conic in target coordinates, mapped: C' = H⁻ᵀ C H⁻¹.
            let c = Matrix3::new(
                1.0,
                0.0,
                -p.x,
                0.0,
                1.0,
                -p.y,
                -p.x,
                -p.y,
                p.x * p.x + p.y * p.y - rad * rad,
            );
            let q = hinv.transpose() * c * hinv;
            // Centre of the conic: solve [a b; b c][x y] = −[d e].
            let m2 = nalgebra::Matrix2::new(q[(0, 0)], q[(0, 1)], q[(1, 0)], q[(1, 1)]);
            let ctr = -(m2.try_inverse().unwrap() * Vector2::new(q[(0, 2)], q[(1, 2)]));
            // Intensity-weighted centroid of the dot's darkness in a window around it.
            let half = 9i64;
            let (mut sw, mut sx, mut sy) = (0.0, 0.0, 0.0);
            for y in (ctr.y.round() as i64 - half)..=(ctr.y.round() as i64 + half) {
                for x in (ctr.x.round() as i64 - half)..=(ctr.x.round() as i64 + half) {
                    let wgt = (bg - f.data[(y as usize) * 200 + x as usize] as f64).max(0.0);
                    sw += wgt;
                    sx += wgt * x as f64;
                    sy += wgt * y as f64;
                }
            }
            let d = ((sx / sw - ctr.x).powi(2) + (sy / sw - ctr.y).powi(2)).sqrt();
            worst = worst.max(d);
        }
        // The issue's bound; 16×16 supersampling and 16-bit levels leave ≈ 1e-3 px.
        assert!(worst < 0.01, "tilt {tilt}: worst centroid error {worst} px");
        println!("tilt {tilt:.2} rad: worst dot centroid vs ellipse centre {worst:.5} px");
    }
}

#[test]
fn same_scene_same_images_and_the_layout() {
    let dir = tempfile::tempdir().unwrap();
    let p = scene_file(dir.path(), "rigid.toml", &rigid_scene(1.3, 0.01));
    let a = dir.path().join("a");
    let b = dir.path().join("b");
    synth_file(&p, &a, &SynthOptions::default()).unwrap();
    synth_file(&p, &b, &SynthOptions::default()).unwrap();
    for k in 0..3 {
        let f = format!("frames/cam0/frame_{k:04}.tif");
        assert_eq!(
            std::fs::read(a.join(&f)).unwrap(),
            std::fs::read(b.join(&f)).unwrap(),
            "{f}"
        );
    }
    for f in [
        "experiment.toml",
        "truth/calib.json",
        "truth/rig.json",
        "truth/profile.csv",
        "truth/scene.toml",
        "truth/fields/manifest.json",
        "truth/fields/W.npy",
    ] {
        assert!(a.join(f).exists(), "{f}");
    }
    let stack = shockdic::io::tiff::FrameStack::open(a.join("frames/cam0")).unwrap();
    assert_eq!(
        (
            stack.len(),
            stack.width(),
            stack.height(),
            stack.bit_depth()
        ),
        (3, 64, 48, 10)
    );
    let truth = shockdic::io::bundle::open_bundle(a.join("truth/fields")).unwrap();
    let u = truth.read_f64("U").unwrap();
    // Frame 2 is shifted by 2·1.3 px = 2.6 px·70 µm.
    assert!((u[[2, 5, 5]] - 2.6 * 70e-6).abs() < 1e-12);
}

#[test]
fn bad_scenes_are_rejected_with_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let base = rigid_scene(1.0, 0.01);
    let cases: Vec<(String, &str)> = vec![
        (base.replace("count = 1\n", "count = 1\nzoom = 2\n"), "zoom"),
        (base.replace("width_px = 64", "width_px = -64"), "width_px"),
        (
            base.replace("interval_s = 100e-9", "interval_s = -1e-7"),
            "interval_s",
        ),
        (base.replace("size_px = 5.0", "size_px = 0.0"), "size_px"),
        (base.replace("[motion]", "[motion]\nfoo = 1"), "foo"),
        (
            format!(
                "{base}\n[calibration]\ntarget = \"{}\"\nviews = 3\n",
                concat!(
                    env!("CARGO_MANIFEST_DIR"),
                    "/calib/targets/grid-9x9-2mm.toml"
                )
            ),
            "does not fit",
        ),
        (
            base.replace("source = \"rigid\"", "source = \"solver\""),
            "[impact]",
        ),
    ];
    for (i, (text, needle)) in cases.iter().enumerate() {
        let p = scene_file(d, &format!("bad{i}.toml"), text);
        let e = synth_file(&p, &d.join(format!("out{i}")), &SynthOptions::default()).unwrap_err();
        let msg = format!("{e}");
        assert!(
            msg.contains(&format!("bad{i}.toml")) && msg.contains(needle),
            "case {i}: {msg}"
        );
    }
}

/// A homogeneous solver scene on a coarse mesh (the solver's one-zone column: fast).
fn solver_scene(frames: usize) -> String {
    format!(
        r#"
[impact]
flyer = "Cu"
flyer_thickness_m = 2e-3
velocity_mps = 700.0
[target]
material = "PMMA"
thickness_m = 3e-3
width_m = 1e-3
[solver]
cell_m = 50e-6
end_time_s = 3e-6
[cameras]
count = 1
width_px = 48
height_px = 32
stereo_angle_deg = 0.0
supersample = 2
[frames]
count = {frames}
interval_s = 100e-9
[motion]
source = "solver"
"#
    )
}

#[test]
fn solver_motion_is_rendered_and_frames_past_its_end_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let p = scene_file(dir.path(), "late.toml", &solver_scene(40));
    let e = synth_file(&p, &dir.path().join("late"), &SynthOptions::default()).unwrap_err();
    let msg = e.to_string();
    assert!(
        msg.contains("late.toml") && msg.contains("end_time_s"),
        "{msg}"
    );
    let p = scene_file(dir.path(), "ok.toml", &solver_scene(30));
    let out = dir.path().join("ok");
    let s = synth_file(&p, &out, &SynthOptions::default()).unwrap();
    assert!(s.solver);
    // The truth follows the solver: its peak free-surface velocity is ≈ 2·up of the
    // impedance match Cu → PMMA at 700 m/s, solved here by bisection on the two Hugoniots
    // ρ(C0 + S·u)·u (Table 3 of the study), before the release from the flyer's rear arrives.
    let p_pmma = |u: f64| 1186.0 * (2600.0 + 1.5 * u) * u;
    let p_cu = |u: f64| 8950.0 * (3933.0 + 1.52 * (700.0 - u)) * (700.0 - u);
    let (mut lo, mut hi) = (0.0, 700.0);
    for _ in 0..100 {
        let mid = 0.5 * (lo + hi);
        if p_pmma(mid) < p_cu(mid) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let up = 0.5 * (lo + hi);
    let prof = shockdic::io::Table::read(out.join("truth/profile.csv")).unwrap();
    let ufs = prof.column_f64("ufs").unwrap();
    let peak = ufs.iter().copied().fold(0.0, f64::max);
    // ufs ≈ 2·up holds to a few per cent for PMMA at this stress; 50 µm cells add ringing.
    assert!(
        (peak / (2.0 * up) - 1.0).abs() < 0.05,
        "peak {peak} vs 2·up {}",
        2.0 * up
    );
    let exp = std::fs::read_to_string(out.join("experiment.toml")).unwrap();
    assert!(
        exp.contains("thickness_m = 0.003") && exp.contains("rho0 = 1186"),
        "{exp}"
    );
}

#[test]
fn synth_command_writes_the_fixed_layout() {
    let dir = tempfile::tempdir().unwrap();
    let text = rigid_scene(0.5, 0.01)
        .replace("count = 1\n", "count = 2\n")
        .replace("stereo_angle_deg = 0.0", "stereo_angle_deg = 15.6");
    let p = scene_file(dir.path(), "two.toml", &text);
    let out = dir.path().join("out");
    let status = assert_cmd::Command::cargo_bin("shockdic")
        .unwrap()
        .args([
            "--quiet",
            "synth",
            p.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
        ])
        .output()
        .unwrap()
        .status;
    assert!(status.success());
    for c in 0..2 {
        for k in 0..3 {
            assert!(out.join(format!("frames/cam{c}/frame_{k:04}.tif")).exists());
        }
    }
    let calib = shockdic::calibration::camera::CalibrationFile::load(&out.join("truth/calib.json"))
        .unwrap();
    assert_eq!(calib.cameras.len(), 2);
    // The true baseline of two cameras at distance D with angle θ between them: 2 D sin(θ/2).
    let d = calib.cameras[0].fx * 70e-6;
    let b = calib.stereo.unwrap().baseline_m();
    assert!(
        (b - 2.0 * d * (7.8f64.to_radians()).sin()).abs() < 1e-9 * d,
        "{b}"
    );
    // Bad input: exit 2 with the file named.
    let bad = scene_file(
        dir.path(),
        "bad.toml",
        "[frames]\ncount = 0\ninterval_s = 1e-7\n[motion]\nsource = \"rigid\"\n",
    );
    let o = assert_cmd::Command::cargo_bin("shockdic")
        .unwrap()
        .args(["synth", bad.to_str().unwrap(), "-o", out.to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("bad.toml"));
}
