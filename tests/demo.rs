//! `shockdic demo` through the real binary: the closed loop on the quick scene
//! (`synthetic/demo-quick.toml`), its table and `demo.json`, and bad input.
use assert_cmd::Command;
use serde_json::Value;

fn bin() -> Command {
    Command::cargo_bin("shockdic").expect("binary built")
}

/// Calibration fx error allowed, %: the quick scene's 6 views of a 6 mm grid through a
/// ≈ 1.3° field of view leave σ(fx)/fx ≈ 0.3 % (the calibration's own weak-geometry warning
/// on this rig), and the error is a single draw of that spread: 5 σ.
const FX_TOL_PERCENT: f64 = 1.5;

/// Plateau ufs error allowed, relative: the measurement's goal at the study's scale (2 %).
/// The quick scene meets it with room (≈ 0.8 %): the 5 mm window averages ≈ 5000 points over
/// five beads across, and the plateau spans 4–5 frames at 100 ns, so the window mean is
/// limited by the 1.5 mm subsets' blur of the 40 µm-zone bead field, not by noise.
const UFS_TOL_REL: f64 = 0.02;

/// Every key named `error` or ending in `_error…` holds finite numbers.
fn errors_finite(v: &Value, path: &str, bad: &mut Vec<String>) {
    match v {
        Value::Object(m) => {
            for (k, x) in m {
                let p = format!("{path}.{k}");
                if k == "error" || k.contains("_error") {
                    let ok = match x {
                        Value::Number(n) => n.as_f64().is_some_and(f64::is_finite),
                        Value::Array(a) => a.iter().all(|n| n.as_f64().is_some_and(f64::is_finite)),
                        _ => false,
                    };
                    if !ok {
                        bad.push(format!("{p} = {x}"));
                    }
                }
                errors_finite(x, &p, bad);
            }
        }
        Value::Array(a) => {
            for (i, x) in a.iter().enumerate() {
                errors_finite(x, &format!("{path}[{i}]"), bad);
            }
        }
        _ => {}
    }
}

#[test]
fn quick_demo_closes_the_loop() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("demo");
    let o = bin()
        .args(["--quiet", "demo", "--quick", "-o"])
        .arg(&out)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{}\n{stdout}",
        String::from_utf8_lossy(&o.stderr)
    );
    for stage in [
        "solver",
        "synth",
        "calibration",
        "process",
        "displacement",
        "velocity",
        "report",
        "metrics",
        "mesoscale",
        "total",
    ] {
        assert!(
            stdout
                .lines()
                .any(|l| l.starts_with(&format!("| {stage} "))),
            "no {stage} row in\n{stdout}"
        );
    }
    for f in [
        "demo.json",
        "demo.md",
        "experiment/calib.json",
        "experiment/truth/calib.json",
        "process/report.json",
        "process/report/stats.json",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    let v: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("demo.json")).unwrap()).unwrap();
    for key in [
        "wall",
        "calibration",
        "displacement",
        "velocity",
        "metrics",
        "mesoscale",
    ] {
        assert!(v[key].is_object(), "demo.json lacks {key}");
    }
    for (block, key) in [
        ("wall", "total_s"),
        ("calibration", "fx_error_percent"),
        ("calibration", "baseline_error_percent"),
        ("calibration", "stereo_rotation_error_deg"),
        ("calibration", "rms_reprojection_px"),
        ("displacement", "w_rms_um"),
        ("displacement", "w_rms_px"),
        ("metrics", "ufs_mps"),
        ("metrics", "arrival_time_s"),
        ("mesoscale", "arrival_p05_p95_s"),
        ("mesoscale", "transverse_peak_mps"),
    ] {
        assert!(!v[block][key].is_null(), "demo.json lacks {block}.{key}");
    }
    let mut bad = Vec::new();
    errors_finite(&v, "", &mut bad);
    assert!(bad.is_empty(), "non-finite errors: {bad:?}");
    for (c, p) in [("vz", "plateau"), ("vx", "rise"), ("vy", "plateau")] {
        for k in [format!("{p}_rms_mps"), format!("{p}_filtered_rms_mps")] {
            let x = v["velocity"][c][&k].as_f64().unwrap_or(f64::NAN);
            assert!(x.is_finite(), "velocity.{c}.{k} = {x}");
        }
    }
    assert!(!v["mesoscale"]["histogram_std_normalized"]
        .as_array()
        .unwrap()
        .is_empty());
    let fx = v["calibration"]["fx_error_percent"].as_f64().unwrap();
    assert!(fx.abs() < FX_TOL_PERCENT, "fx error {fx} %");
    let ufs = &v["metrics"]["ufs_mps"];
    let (m, t) = (
        ufs["measured"].as_f64().unwrap(),
        ufs["truth"].as_f64().unwrap(),
    );
    assert!(
        (m / t - 1.0).abs() < UFS_TOL_REL,
        "ufs {m} m/s against truth {t} m/s"
    );
}

#[test]
fn missing_scene_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let o = bin()
        .args(["demo", "--scene", "no/such-scene.toml", "-o"])
        .arg(dir.path().join("d"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("no/such-scene.toml"), "{err}");
    assert!(err.contains("not found"), "{err}");
}

#[test]
fn scene_without_calibration_or_stereo_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(root.join("synthetic/demo-quick.toml")).unwrap();
    let target = root.join("calib/targets/grid-7x7-1mm.toml");
    let text = text.replace(
        "../calib/targets/grid-7x7-1mm.toml",
        &target.display().to_string(),
    );
    let no_calib: String = {
        let start = text.find("[calibration]").unwrap();
        let end = text.find("[motion]").unwrap();
        format!("{}{}", &text[..start], &text[end..])
    };
    let one_cam = text.replace("count = 2\n", "count = 1\n");
    for (name, scene, what) in [
        ("no-calib.toml", no_calib, "[calibration]"),
        ("one-cam.toml", one_cam, "count = 1"),
    ] {
        let p = dir.path().join(name);
        std::fs::write(&p, scene).unwrap();
        let o = bin()
            .args(["--quiet", "demo", "--scene"])
            .arg(&p)
            .arg("-o")
            .arg(dir.path().join("out"))
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(2), "{name}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(name) && err.contains(what), "{name}: {err}");
    }
}
