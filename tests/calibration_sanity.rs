//! Calibration sanity checks of `process` (issue 19, case 3), through the binary: a
//! calibration that does not fit the frames is refused with exit code 2 naming the check,
//! and process.json is written whenever the fields and the profile are.
//!
//! One tiny rendered experiment (the small plane-wave scene without calibration views, 18
//! frames) and two true calibrations: its own rig's (15.6°) and a 25° rig's rendered from
//! the same scene. The truth is the renderer's: which folder is which camera, the rig's
//! angle, and that the specimen is flat and moves towards the cameras.

use std::path::{Path, PathBuf};

use assert_cmd::Command;

fn bin() -> Command {
    Command::cargo_bin("shockdic").unwrap()
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// Render the small plane-wave scene (no calibration views, 18 frames) at `angle_deg`.
fn render(dir: &Path, name: &str, angle_deg: f64) -> PathBuf {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(root.join("synthetic/small-plane-wave.toml")).unwrap();
    let mut keep = String::new();
    let mut in_calib = false;
    for l in text.lines() {
        if l.starts_with('[') {
            in_calib = l.trim() == "[calibration]";
        }
        if !in_calib {
            let l = l.replace("count = 24", "count = 18").replace(
                "stereo_angle_deg = 15.6",
                &format!("stereo_angle_deg = {angle_deg}"),
            );
            keep += &format!("{l}\n");
        }
    }
    let scene = dir.join(format!("{name}.toml"));
    std::fs::write(&scene, keep).unwrap();
    let exp = dir.join(name);
    let o = bin()
        .args(["--quiet", "synth"])
        .arg(&scene)
        .arg("-o")
        .arg(&exp)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    exp
}

/// `process` on the window only (the reference's stereo match is on the whole grid, so
/// every reference check sees the whole field): (exit code, stderr).
fn process(exp: &Path, calib: &Path, out: &Path, extra: &[&str]) -> (i32, String) {
    let o = bin()
        .arg("--quiet")
        .args(extra)
        .arg("process")
        .arg(exp)
        .arg("--calib")
        .arg(calib)
        .args(["--step", "2", "--macro-only", "--window-m", "2e-3", "-o"])
        .arg(out)
        .output()
        .unwrap();
    (
        o.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        let t = to.join(e.file_name());
        if e.file_type().unwrap().is_dir() {
            copy_dir(&e.path(), &t);
        } else {
            std::fs::copy(e.path(), t).unwrap();
        }
    }
}

#[test]
fn a_calibration_that_does_not_fit_the_frames_is_refused_naming_the_check() {
    let d = tempfile::tempdir().unwrap();
    let exp = render(d.path(), "rig156", 15.6);
    let other = render(d.path(), "rig25", 25.0);
    let calib = exp.join("truth/calib.json");

    // The right calibration passes every check, and process.json says what they measured.
    let (code, err) = process(&exp, &calib, &d.path().join("ok"), &[]);
    assert_eq!(code, 0, "{err}");
    let ok = json(&d.path().join("ok/process.json"));
    // The unit-suffixed alias of the window's λ.
    assert_eq!(ok["window"]["lambda_m2s3"], ok["window"]["lambda"]);
    let checks = &ok["calibration_checks"];
    let checked: Vec<&str> = checks["checked"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    for c in [
        "stereo match",
        "flatness",
        "view angles",
        "stereo angle",
        "scale",
        "camera order",
    ] {
        assert!(checked.contains(&c), "{checked:?}");
    }
    assert!(checks["accepted"].as_array().unwrap().is_empty());
    // The rendered rig: 15.6° apart, each camera 7.8° off the specimen normal, 70 µm/px
    // (the 160 px view of 11.2 mm) — tolerances: 0.5° and 2 % (the grid's fit to noisy
    // points, and the foreshortening 1/cos 7.8° = 1.009 along x).
    let a = checks["view_angles_deg"].as_array().unwrap();
    for v in a {
        assert!((v.as_f64().unwrap() - 7.8).abs() < 0.5, "{a:?}");
    }
    let scale = checks["measured_scale_m_per_px"].as_f64().unwrap();
    assert!((scale / 70e-6 - 1.0).abs() < 0.02, "{scale}");

    // cam0 and cam1 swapped: the reference surface is not flat (6.5 × the noise here).
    let swapped = d.path().join("swapped");
    copy_dir(&exp, &swapped);
    let f = swapped.join("frames");
    std::fs::rename(f.join("cam0"), f.join("tmp")).unwrap();
    std::fs::rename(f.join("cam1"), f.join("cam0")).unwrap();
    std::fs::rename(f.join("tmp"), f.join("cam1")).unwrap();
    let (code, err) = process(&swapped, &calib, &d.path().join("sw"), &[]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("calibration check `flatness`"), "{err}");
    assert!(err.contains("swapped"), "{err}");
    assert!(err.contains("calib.json"), "{err}");
    // With --no-guards it runs on: the motion comes out away from the cameras (the
    // `camera order` check, accepted), there is no plateau (exit 2), and process.json is
    // written with `metrics: null` and the reason.
    let (code, err) = process(&swapped, &calib, &d.path().join("sw2"), &["--no-guards"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("never reaches a plateau"), "{err}");
    let p = json(&d.path().join("sw2/process.json"));
    assert!(p["metrics"].is_null());
    assert!(p["metrics_error"]
        .as_str()
        .unwrap()
        .contains("never reaches a plateau"));
    let accepted = p["calibration_checks"]["accepted"].to_string();
    assert!(accepted.contains("`camera order`"), "{accepted}");
    assert!(accepted.contains("swapped"), "{accepted}");
    assert!(d.path().join("sw2/profile.csv").exists());
    assert!(!d.path().join("sw2/report.json").exists());

    // The 25° rig's calibration on the 15.6° rig's frames: triangulates with a tiny
    // reprojection error but scales W by sin 15.6° / sin 25° (plateau 453 instead of 722
    // m/s); the angle experiment.toml states names it.
    let (code, err) = process(
        &exp,
        &other.join("truth/calib.json"),
        &d.path().join("r25"),
        &[],
    );
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("calibration check `stereo angle`"), "{err}");
    assert!(err.contains("25.0°") && err.contains("15.6"), "{err}");
    assert!(err.contains("rig25"), "{err}");

    // A stated scale that the calibration does not give (here: a calibration made at a
    // distance 1.25 times larger would give this mismatch).
    let scaled = d.path().join("scaled");
    copy_dir(&exp, &scaled);
    let toml = std::fs::read_to_string(scaled.join("experiment.toml")).unwrap();
    assert!(toml.contains("scale_m_per_px = 0.00007"), "{toml}");
    std::fs::write(
        scaled.join("experiment.toml"),
        toml.replace("scale_m_per_px = 0.00007", "scale_m_per_px = 8.75e-5"),
    )
    .unwrap();
    let (code, err) = process(&scaled, &calib, &d.path().join("sc"), &[]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("calibration check `scale`"), "{err}");

    // cam1's frames mirrored left–right: nothing matches between the cameras.
    let mirrored = d.path().join("mirrored");
    copy_dir(&exp, &mirrored);
    for e in std::fs::read_dir(mirrored.join("frames/cam1")).unwrap() {
        let p = e.unwrap().path();
        let mut f = shockdic::io::read_frame(&p).unwrap();
        let w = f.width;
        for row in f.data.chunks_mut(w) {
            row.reverse();
        }
        shockdic::io::write_frame_tiff(&p, &f).unwrap();
    }
    let (code, err) = process(&mirrored, &calib, &d.path().join("mi"), &[]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("calibration check `stereo match`"), "{err}");
    assert!(err.contains("mirrored"), "{err}");
}
