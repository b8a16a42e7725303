//! `shockdic process EXP1 EXP2 …` / `--list FILE`: a batch through the real binary. One tiny
//! two-camera experiment is rendered (a plane wave of known plateau and shock velocity) and
//! copied; one copy is broken (cam1 one frame short). The batch goes on past it, exits 1,
//! and its table and batch.json say which failed and why; the others' metrics match the
//! rendered wave and their own process.json. Usage errors exit 2.
use std::path::{Path, PathBuf};
use std::process::Command;

use assert_cmd::prelude::*;
use predicates::prelude::*;

fn bin() -> Command {
    Command::cargo_bin("shockdic").unwrap()
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// The rendered wave: plateau of the free-surface velocity, m/s.
const PLATEAU_MPS: f64 = 500.0;
/// PMMA's Hugoniot at up = PLATEAU / 2: Us = 2600 + 1.5 · 250 m/s (the scene's thickness
/// is chosen from it, so h / t_arrival recovers it).
const US_MPS: f64 = 2600.0 + 1.5 * 250.0;
/// Window-mean plateau of the tiny 64×48 frames at 11 px subsets: a few % of noise (as in
/// tests/process.rs).
const PLATEAU_REL_TOL: f64 = 0.05;
/// Us from the arrival time: ±1 frame interval (100 ns) of arrival in ≈ 0.4 µs is 25 %;
/// the 10 % crossing is interpolated to well under half a frame.
const US_REL_TOL: f64 = 0.10;

/// Render the tiny experiment of tests/process.rs (64×48 px, 24 frames at 100 ns, arrival
/// 0.4 µs) into `dir/name`.
fn render(dir: &Path, name: &str) -> PathBuf {
    let arrival_s = 0.4e-6;
    let thickness_m = arrival_s * US_MPS;
    let scene = dir.join("tiny.toml");
    std::fs::write(
        &scene,
        format!(
            r#"
[cameras]
count = 2
width_px = 64
height_px = 48
scale_m_per_px = 70e-6
stereo_angle_deg = 15.6
supersample = 2
[speckle]
size_px = 5.0
density = 0.03
seed = 7
[frames]
count = 24
interval_s = 100e-9
first_frame_time_s = 0.0
[target]
material = "PMMA"
thickness_m = {thickness_m}
[motion]
source = "plane_wave"
plateau_mps = {PLATEAU_MPS}
arrival_time_s = {arrival_s}
rise_time_s = 200e-9
"#
        ),
    )
    .unwrap();
    let exp = dir.join(name);
    bin()
        .args(["--quiet", "synth"])
        .arg(&scene)
        .arg("-o")
        .arg(&exp)
        .assert()
        .success();
    exp
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        let target = to.join(e.file_name());
        if e.file_type().unwrap().is_dir() {
            copy_dir(&e.path(), &target);
        } else {
            std::fs::copy(e.path(), target).unwrap();
        }
    }
}

/// `shockdic --quiet process ARGS… --calib shot-1/truth/calib.json` in `cwd`.
fn process(cwd: &Path, args: &[&str]) -> assert_cmd::assert::Assert {
    bin()
        .current_dir(cwd)
        .args(["--quiet", "process"])
        .args(args)
        .args(["--calib", "shot-1/truth/calib.json"])
        .args(["--subset", "11", "--window-m", "0.01"])
        .assert()
}

fn f64_of(v: &serde_json::Value, key: &str) -> f64 {
    v[key]
        .as_f64()
        .unwrap_or_else(|| panic!("{key} is not a number in {v}"))
}

#[test]
fn a_batch_goes_on_past_a_broken_experiment_and_summarises() {
    let d = tempfile::tempdir().unwrap();
    let root = d.path();
    let shot1 = render(root, "shot-1");
    copy_dir(&shot1, &root.join("shot-2"));
    copy_dir(&shot1, &root.join("shot-3"));
    // shot-3: cam1 one frame short of cam0.
    std::fs::remove_file(root.join("shot-3/frames/cam1/frame_0023.tif")).unwrap();
    std::fs::write(
        root.join("list.txt"),
        "# campaign: the second and third shot\n\nshot-2\n  shot-3   # cam1 short\n",
    )
    .unwrap();

    // An EXPDIR plus a list, no -o: EXPDIR/process each, batch.json in the current folder.
    let a = process(root, &["shot-1", "--list", "list.txt"]).code(1);
    let stdout = String::from_utf8(a.get_output().stdout.clone()).unwrap();
    let stderr = String::from_utf8(a.get_output().stderr.clone()).unwrap();
    assert!(stderr.contains("1 of 3 experiment(s) failed"), "{stderr}");
    let header = stdout.lines().next().unwrap();
    for col in [
        "experiment",
        "status",
        "ufs (m/s)",
        "Us (m/s)",
        "rise time (ns)",
        "strain rate (1/s)",
        "wall time (s)",
        "reason",
    ] {
        assert!(header.contains(col), "{header}");
    }
    let line = |name: &str| {
        stdout
            .lines()
            .find(|l| l.starts_with(name))
            .unwrap_or_else(|| panic!("no row {name} in\n{stdout}"))
            .to_string()
    };
    assert!(line("shot-1").contains(" ok "), "{stdout}");
    assert!(line("shot-2").contains(" ok "), "{stdout}");
    let broken = line("shot-3");
    assert!(broken.contains(" failed "), "{broken}");
    assert!(broken.contains("same frame count"), "{broken}");
    assert!(
        stdout.contains("2 of 3 experiment(s) reduced, 1 failed"),
        "{stdout}"
    );

    let b = json(&root.join("batch.json"));
    assert_eq!(b["experiments"], 3);
    assert_eq!(b["succeeded"], 2);
    assert_eq!(b["failed"], 1);
    let rows = b["rows"].as_array().unwrap();
    let names: Vec<&str> = rows
        .iter()
        .map(|r| r["experiment"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["shot-1", "shot-2", "shot-3"]);
    for (r, name) in rows[..2].iter().zip(["shot-1", "shot-2"]) {
        assert_eq!(r["status"], "ok");
        assert_eq!(r["mode"], "stereo");
        assert!(r["error"].is_null());
        assert_eq!(r["output"], format!("{name}/process"));
        // The rendered wave…
        let ufs = f64_of(r, "hugoniot_ufs_mps");
        let us = f64_of(r, "shock_velocity_mps");
        assert!(
            (ufs / PLATEAU_MPS - 1.0).abs() < PLATEAU_REL_TOL,
            "{name}: {ufs}"
        );
        assert!((us / US_MPS - 1.0).abs() < US_REL_TOL, "{name}: {us}");
        assert!(f64_of(r, "wall_time_s") > 0.0);
        // … and exactly the experiment's own process.json.
        let p = json(&root.join(name).join("process/process.json"));
        for key in [
            "hugoniot_ufs_mps",
            "shock_velocity_mps",
            "rise_time_s",
            "strain_rate_per_s",
        ] {
            assert_eq!(r[key], p["metrics"][key], "{name}: {key}");
        }
    }
    let r = &rows[2];
    assert_eq!(r["status"], "failed");
    assert!(r["error"].as_str().unwrap().contains("same frame count"));
    for key in [
        "hugoniot_ufs_mps",
        "shock_velocity_mps",
        "rise_time_s",
        "strain_rate_per_s",
        "mode",
    ] {
        assert!(r[key].is_null(), "{key}: {r}");
    }
    assert!(!root.join("shot-3/process/profile.csv").exists());

    // -o PARENT: PARENT/NAME per experiment and PARENT/batch.json; all ok: exit 0. A list
    // always runs as a batch, even of one experiment.
    std::fs::write(root.join("one.txt"), "shot-2\n").unwrap();
    process(root, &["--list", "one.txt", "-o", "results"])
        .success()
        .stdout(predicate::str::contains(
            "1 of 1 experiment(s) reduced, 0 failed",
        ));
    assert!(root.join("results/shot-2/profile.csv").exists());
    let b = json(&root.join("results/batch.json"));
    assert_eq!(b["rows"][0]["output"], "results/shot-2");
    assert_eq!(b["rows"][0]["status"], "ok");
}

#[test]
fn bad_batch_usage_exits_2() {
    let d = tempfile::tempdir().unwrap();
    let root = d.path();
    for dir in ["a/shot", "b/shot"] {
        std::fs::create_dir_all(root.join(dir)).unwrap();
    }
    std::fs::write(root.join("empty.txt"), "# nothing yet\n\n").unwrap();
    let run = |args: &[&str]| {
        bin()
            .current_dir(root)
            .args(["--quiet", "process"])
            .args(args)
            .assert()
    };
    // No experiment at all.
    run(&[]).code(2).stderr(predicate::str::contains("EXPDIR"));
    // A list file that is not there, or lists nothing.
    run(&["--list", "missing.txt"])
        .code(2)
        .stderr(predicate::str::contains("missing.txt"));
    run(&["--list", "empty.txt"])
        .code(2)
        .stderr(predicate::str::contains("empty.txt"))
        .stderr(predicate::str::contains("no experiment"));
    // Two folders of one name under one -o parent, or one folder twice.
    run(&["a/shot", "b/shot", "-o", "out"])
        .code(2)
        .stderr(predicate::str::contains("share the name shot"));
    run(&["a/shot", "a/../a/shot"])
        .code(2)
        .stderr(predicate::str::contains("given twice"));
    assert!(!root.join("out").exists() && !root.join("batch.json").exists());
}
