//! Plausibility guards through the real binary: the unit slips a newcomer makes are refused
//! with exit code 2 and a message naming the likely slip, never turned into a confident wrong
//! number; `--no-guards` accepts them; the bundled analytic scenes agree with the Hugoniot
//! their experiment.toml states.
mod common;

use assert_cmd::Command;
use common::*;
use predicates::prelude::*;
use std::path::{Path, PathBuf};

fn bin() -> Command {
    Command::cargo_bin("shockdic").expect("binary built")
}

fn repo(p: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(p)
}

/// An erf profile (746 m/s, 10 % point at 2.0 µs, 600 ns rise) every 100 ns over 6 µs,
/// with times multiplied by `time_scale` (1 for seconds, 1e6 for a file written in µs).
fn profile(dir: &Path, time_scale: f64) -> PathBuf {
    let t: Vec<f64> = (0..60).map(|k| k as f64 * 100e-9).collect();
    let v = erf_profile(&t, 746.0, 2.0e-6, 600e-9);
    let mut s = String::from("t,ufs\n");
    for (a, b) in t.iter().zip(&v) {
        s.push_str(&format!("{:e},{b}\n", a * time_scale));
    }
    let p = dir.join(format!("profile_{time_scale}.csv"));
    std::fs::write(&p, s).unwrap();
    p
}

fn metrics(p: &Path, thickness: &str, rho0: &str) -> assert_cmd::assert::Assert {
    bin()
        .arg("metrics")
        .arg(p)
        .args(["--thickness", thickness, "--rho0", rho0])
        .assert()
}

#[test]
fn a_thickness_in_mm_is_refused_and_named() {
    let d = tempfile::tempdir().unwrap();
    let p = profile(d.path(), 1.0);
    metrics(&p, "6.89", "1483.62")
        .code(2)
        .stderr(predicate::str::contains("--thickness"))
        .stderr(predicate::str::contains(
            "did you mean 6.89e-3 m (6.89 mm)?",
        ));
    // The same in metres is accepted: Us = h / t10 = 6.89e-3 / 2.0e-6 = 3445 m/s.
    let out = bin()
        .arg("metrics")
        .arg(&p)
        .args(["--thickness", "6.89e-3", "--rho0", "1483.62", "--json"])
        .output()
        .unwrap();
    assert!(out.status.success());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let us = v["shock_velocity_mps"].as_f64().unwrap();
    assert!((us - 3445.0).abs() < 0.01 * 3445.0, "Us {us}");
    assert!(v["warnings"].as_array().unwrap().is_empty());
}

#[test]
fn a_density_in_g_per_cm3_is_refused() {
    let d = tempfile::tempdir().unwrap();
    let p = profile(d.path(), 1.0);
    metrics(&p, "6.89e-3", "1.48")
        .code(2)
        .stderr(predicate::str::contains("--rho0"))
        .stderr(predicate::str::contains("g/cm³"));
}

#[test]
fn times_in_microseconds_are_refused() {
    let d = tempfile::tempdir().unwrap();
    let p = profile(d.path(), 1e6);
    metrics(&p, "6.89e-3", "1483.62")
        .code(2)
        .stderr(predicate::str::contains(
            p.file_name().unwrap().to_str().unwrap(),
        ))
        .stderr(predicate::str::contains("µs"))
        .stderr(predicate::str::contains("seconds"));
}

#[test]
fn no_guards_accepts_the_value_as_given() {
    let d = tempfile::tempdir().unwrap();
    let p = profile(d.path(), 1.0);
    let out = bin()
        .args(["--no-guards", "metrics"])
        .arg(&p)
        .args(["--thickness", "6.89", "--rho0", "1483.62", "--json"])
        .output()
        .unwrap();
    assert!(out.status.success());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    // 6.89 m / 2.0 µs, exactly what was asked for.
    let us = v["shock_velocity_mps"].as_f64().unwrap();
    assert!((us / 3.445e6 - 1.0).abs() < 0.01, "Us {us}");
}

#[test]
fn a_shock_velocity_far_off_the_stated_hugoniot_is_refused_and_a_near_one_warned() {
    let d = tempfile::tempdir().unwrap();
    let p = profile(d.path(), 1.0);
    // Us = 3445 m/s at up = 373 m/s. C0 = 2600, S = 1.5 gives 3159.5: +9 %, no warning.
    let run = |c0: &str, s: &str| {
        bin()
            .arg("metrics")
            .arg(&p)
            .args(["--thickness", "6.89e-3", "--rho0", "1483.62"])
            .args(["--c0", c0, "--s", s, "--json"])
            .output()
            .unwrap()
    };
    let ok = run("2600", "1.5");
    assert!(ok.status.success());
    let v: serde_json::Value = serde_json::from_slice(&ok.stdout).unwrap();
    assert!(v["warnings"].as_array().unwrap().is_empty());
    // C0 = 2400: 2959.5 m/s expected, Us is +16 %: a warning, on stderr and in the JSON.
    let warn = run("2400", "1.5");
    assert!(warn.status.success());
    let v: serde_json::Value = serde_json::from_slice(&warn.stdout).unwrap();
    let w = v["warnings"].as_array().unwrap();
    assert_eq!(w.len(), 1, "{w:?}");
    assert!(w[0].as_str().unwrap().contains("Hugoniot"));
    assert!(String::from_utf8_lossy(&warn.stderr).contains("warning"));
    // C0 = 1500: 2059.5 m/s expected, Us is +67 %: refused.
    let bad = run("1500", "1.5");
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("first_frame_time_s"));
}

#[test]
fn fit_refuses_stress_in_gpa_and_rise_in_ns() {
    let d = tempfile::tempdir().unwrap();
    let p = d.path().join("t4.csv");
    // Table 4's Al-GPC and Cu-GPC rows with the stress in GPa.
    std::fs::write(
        &p,
        "name,up_mps,shock_velocity_mps,stress_pa,rise_time_s,strain_rate_per_s\n\
         Al-GPC,373.4,3457.5,1.915,2.4e-7,\n\
         Cu-GPC,597.0,3780.0,3.348,1.1e-7,\n",
    )
    .unwrap();
    bin()
        .arg("fit")
        .arg(&p)
        .assert()
        .code(2)
        .stderr(predicate::str::contains("t4.csv"))
        .stderr(predicate::str::contains("Al-GPC"))
        .stderr(predicate::str::contains("GPa"));
    std::fs::write(
        &p,
        "name,up_mps,shock_velocity_mps,stress_pa,rise_time_s,strain_rate_per_s\n\
         Al-GPC,373.4,3457.5,1.915e9,240,\n\
         Cu-GPC,597.0,3780.0,3.348e9,110,\n",
    )
    .unwrap();
    bin()
        .arg("fit")
        .arg(&p)
        .assert()
        .code(2)
        .stderr(predicate::str::contains("rise_time_s"))
        .stderr(predicate::str::contains("ns"));
}

/// An experiment folder with only `experiment.toml` (the guards run before any frame is
/// read).
fn experiment(dir: &Path, toml: &str) -> PathBuf {
    let e = dir.join("exp");
    std::fs::create_dir_all(e.join("frames/cam0")).unwrap();
    std::fs::create_dir_all(e.join("frames/cam1")).unwrap();
    std::fs::write(e.join("experiment.toml"), toml).unwrap();
    e
}

fn process(e: &Path, extra: &[&str]) -> assert_cmd::assert::Assert {
    bin()
        .arg("process")
        .arg(e)
        .arg("--calib")
        .arg(e.join("calib.json"))
        .args(extra)
        .assert()
}

#[test]
fn experiment_toml_slips_are_refused_before_any_work() {
    let d = tempfile::tempdir().unwrap();
    let good = "frame_interval_s = 100e-9\nfirst_frame_time_s = 0.0\nthickness_m = 6.89e-3\nrho0 = 1483.62\n";
    // (experiment.toml, extra flags, the flag or file named, the message expected)
    let cases: [(String, &[&str], &str, &str); 4] = [
        (
            good.replace("frame_interval_s = 100e-9", "frame_interval_s = 0.1"),
            &[],
            "experiment.toml",
            "did you mean 1e-7 s (0.1 µs)?",
        ),
        (
            good.replace("first_frame_time_s = 0.0\n", ""),
            &[],
            "experiment.toml",
            "first_frame_time_s is missing",
        ),
        (
            good.replace("thickness_m = 6.89e-3", "thickness_m = 6.89"),
            &[],
            "experiment.toml",
            "6.89e-3 m",
        ),
        (
            good.to_string(),
            &["--window-m", "5"],
            "--window-m",
            "did you mean 5e-3 m (5 mm)?",
        ),
    ];
    for (toml, extra, named, message) in cases {
        let e = experiment(d.path(), &toml);
        process(&e, extra)
            .code(2)
            .stderr(predicate::str::contains(named))
            .stderr(predicate::str::contains(message));
    }
}

/// Every bundled analytic plane-wave scene arrives when the Hugoniot its experiment.toml
/// states says it should: `h / t_arrival` within 3 % of `C0 + S·up`, with `up` half the
/// mean plateau (the matrix plateau raised by the bead contrast over the bead fraction).
#[test]
fn bundled_analytic_scenes_agree_with_their_hugoniot() {
    use shockdic::synthetic::experiment::derived_arrival;
    use shockdic::synthetic::scene::RenderScene;
    let mut checked = 0;
    for entry in std::fs::read_dir(repo("synthetic")).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().and_then(|e| e.to_str()) != Some("toml") {
            continue;
        }
        let text = std::fs::read_to_string(&path).unwrap();
        if !text.contains("[motion]") {
            continue; // a solver-only scene (simulate, bench)
        }
        let (scene, _) = RenderScene::load(&path).unwrap();
        if scene.motion.source != "plane_wave" {
            continue;
        }
        let target = scene.target.as_ref().expect("a [target]");
        let h = target["thickness_m"].as_float().unwrap();
        let material = target["material"].as_str().unwrap();
        // The built-in materials' Hugoniots (the study's Table 3), written here by hand.
        let (c0, s) = match material {
            "PMMA" => (2600.0, 1.5),
            other => panic!("{}: add {other}'s Hugoniot to this test", path.display()),
        };
        let m = derived_arrival(&scene.motion, Some(h), Some((c0, s)));
        let arrival = m.arrival_time_s.unwrap();
        let plateau = m.plateau_mps.unwrap() + m.bead_contrast_mps * m.bead_fraction.unwrap_or(0.0);
        let up = plateau / 2.0;
        let us = h / arrival;
        let hugoniot = c0 + s * up;
        assert!(
            (us / hugoniot - 1.0).abs() < 0.03,
            "{}: Us = {us:.0} m/s against the Hugoniot's {hugoniot:.0} m/s",
            path.display()
        );
        checked += 1;
    }
    assert!(checked >= 3, "only {checked} analytic scenes found");
}

/// Keys that carry their unit are accepted beside the short ones (add, never rename).
#[test]
fn unit_suffixed_aliases_read_as_the_short_keys() {
    let d = tempfile::tempdir().unwrap();
    let short = d.path().join("a");
    let long = d.path().join("b");
    for (dir, keys) in [
        (&short, "rho0 = 1483.62\nc0 = 2900.0\ns = 1.49\n"),
        (
            &long,
            "rho0_kgpm3 = 1483.62\nc0_mps = 2900.0\nhugoniot_slope = 1.49\n",
        ),
    ] {
        std::fs::create_dir_all(dir).unwrap();
        std::fs::write(
            dir.join("experiment.toml"),
            format!("frame_interval_s = 100e-9\nfirst_frame_time_s = 0.0\n{keys}"),
        )
        .unwrap();
    }
    let a = shockdic::pipeline::ExperimentInfo::load(&short).unwrap();
    let b = shockdic::pipeline::ExperimentInfo::load(&long).unwrap();
    assert_eq!(a, b);
    assert_eq!(
        (b.rho0, b.c0, b.s),
        (Some(1483.62), Some(2900.0), Some(1.49))
    );

    let grid = "rows = 5\ncols = 5\ndark_dots = true\n";
    let t1 = d.path().join("t1.toml");
    let t2 = d.path().join("t2.toml");
    std::fs::write(
        &t1,
        format!("{grid}spacing = 0.002\ndot_diameter = 0.001\n"),
    )
    .unwrap();
    std::fs::write(
        &t2,
        format!("{grid}spacing_m = 0.002\ndot_diameter_m = 0.001\n"),
    )
    .unwrap();
    let a = shockdic::calibration::Target::load(&t1).unwrap();
    let b = shockdic::calibration::Target::load(&t2).unwrap();
    assert_eq!(a, b);
    // A pitch in mm is refused, naming the file and the slip.
    let t3 = d.path().join("t3.toml");
    std::fs::write(&t3, format!("{grid}spacing = 2\ndot_diameter = 1\n")).unwrap();
    let e = shockdic::calibration::Target::load(&t3)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("t3.toml") && e.contains("did you mean 2e-3 m (2 mm)?"),
        "{e}"
    );
}

/// An operating-system error is printed once, after the file it concerns.
#[test]
fn an_os_error_is_printed_once() {
    let d = tempfile::tempdir().unwrap();
    let missing = d.path().join("nowhere.csv");
    let out = bin()
        .arg("metrics")
        .arg(&missing)
        .args(["--thickness", "6.89e-3", "--rho0", "1483.62"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("nowhere.csv"), "{err}");
    assert_eq!(err.matches("os error").count(), 1, "{err}");
}

/// Every solver-driven scene states in its experiment.toml the Hugoniot its solver gives: the
/// truth profile synth writes (the solver's mean free-surface velocity at the frame times)
/// has a Us within 3 % of the stated `c0 + s·up`. A composite has no tabulated Hugoniot, so
/// synth states the line of the matrix's slope through the solver's own (up, Us); this test
/// measures (up, Us) again from the rendered truth at the frame times, with `shockdic
/// metrics`. `demo.toml` (study scale, minutes of solver) takes the same path as
/// `demo-quick.toml` and is not run here.
#[test]
fn solver_scenes_state_the_hugoniot_their_solver_gives() {
    const CHEAP: [&str; 2] = ["small-solver.toml", "demo-quick.toml"];
    const STUDY_SCALE: [&str; 1] = ["demo.toml"];
    let d = tempfile::tempdir().unwrap();
    let mut found = Vec::new();
    for entry in std::fs::read_dir(repo("synthetic")).unwrap() {
        let path = entry.unwrap().path();
        let text = std::fs::read_to_string(&path).unwrap_or_default();
        if path.extension().and_then(|e| e.to_str()) == Some("toml")
            && text.contains("source = \"solver\"")
        {
            found.push(path.file_name().unwrap().to_string_lossy().into_owned());
        }
    }
    for f in &found {
        assert!(
            CHEAP.contains(&f.as_str()) || STUDY_SCALE.contains(&f.as_str()),
            "{f}: a new solver scene: add it to this test"
        );
    }
    for name in CHEAP {
        // Without its calibration views (not what is checked here).
        let text = std::fs::read_to_string(repo("synthetic").join(name)).unwrap();
        let mut keep = String::new();
        let mut in_calib = false;
        for l in text.lines() {
            if l.starts_with('[') {
                in_calib = l.trim() == "[calibration]";
            }
            if !in_calib {
                keep += &format!("{l}\n");
            }
        }
        let scene = d.path().join(name);
        std::fs::write(&scene, keep).unwrap();
        let exp = d.path().join(name.replace(".toml", ""));
        bin()
            .args(["--quiet", "synth"])
            .arg(&scene)
            .arg("-o")
            .arg(&exp)
            .assert()
            .success();
        let info = shockdic::pipeline::ExperimentInfo::load(&exp).unwrap();
        let (c0, s) = (
            info.c0
                .unwrap_or_else(|| panic!("{name}: no c0 in experiment.toml")),
            info.s
                .unwrap_or_else(|| panic!("{name}: no s in experiment.toml")),
        );
        let out = bin()
            .args(["--quiet", "metrics"])
            .arg(exp.join("truth/profile.csv"))
            .args(["--thickness", &info.thickness_m.unwrap().to_string()])
            .args(["--rho0", &info.rho0.unwrap().to_string(), "--json"])
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let m: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        let (us, up) = (
            m["shock_velocity_mps"].as_f64().unwrap(),
            m["up_mps"].as_f64().unwrap(),
        );
        let hugoniot = c0 + s * up;
        eprintln!("{name}: stated c0 = {c0:.0} m/s, s = {s}; truth Us = {us:.0} m/s at up = {up:.0} m/s, Hugoniot {hugoniot:.0} m/s");
        assert!(
            (us / hugoniot - 1.0).abs() < 0.03,
            "{name}: Us = {us:.0} m/s against the stated Hugoniot's {hugoniot:.0} m/s"
        );
    }
}
