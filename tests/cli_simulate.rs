//! `shockdic simulate` through the real binary.

use std::path::Path;

use assert_cmd::Command;
use predicates::prelude::*;
use shockdic::io::open_bundle;

fn bin() -> Command {
    Command::cargo_bin("shockdic").expect("binary built")
}

const SCENE: &str = r#"
[impact]
flyer = "Cu"
flyer_thickness_m = 1e-3
velocity_mps = 697.8
[target]
material = "PMMA"
thickness_m = 1.6e-3
width_m = 1.6e-3
[target.inclusions]
material = "SLG"
diameter_m = 0.4e-3
volume_fraction = 0.23
seed = 2
[solver]
cell_m = 80e-6
end_time_s = 0.9e-6
snapshot_times_s = [0.3e-6]
[cameras]
anything = "ignored by the solver"
"#;

fn write(dir: &Path, name: &str, text: &str) -> std::path::PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).expect("write scene");
    p
}

#[test]
fn simulate_writes_profile_bundle_and_summary() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let scene = write(tmp.path(), "scene.toml", SCENE);
    let out = tmp.path().join("out");
    bin()
        .args(["--quiet", "simulate"])
        .arg(&scene)
        .arg("-o")
        .arg(&out)
        .assert()
        .success();
    let profile = std::fs::read_to_string(out.join("profile.csv")).expect("profile.csv");
    assert!(
        profile.starts_with("t,ufs\n"),
        "{}",
        &profile[..20.min(profile.len())]
    );
    let rows = profile.lines().count() - 1;
    // Output every 5 ns from 0 to 0.9 µs inclusive.
    assert_eq!(rows, 181);
    let b = open_bundle(&out).expect("bundle");
    let fs = b.read_f64("free_surface").expect("free_surface");
    assert_eq!(fs.shape(), &[181, 20, 4]);
    assert!(b.read_f64("snapshot_000").is_ok());
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).expect("summary"))
            .expect("json");
    for key in [
        "run_time_s",
        "steps",
        "energy",
        "achieved_volume_fraction",
        "metrics",
    ] {
        assert!(summary.get(key).is_some(), "summary lacks {key}");
    }
    let f = summary["achieved_volume_fraction"]
        .as_f64()
        .expect("fraction");
    assert!(f > 0.1 && f < 0.35, "{f}");
    assert!(
        summary["metrics"]["hugoniot_ufs_mps"].as_f64().is_some(),
        "{}",
        summary["metrics"]
    );
}

#[test]
fn bad_scenes_exit_2_naming_file_and_problem() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let cases = [
        (SCENE.replace("[cameras]", "[camera]"), "camera"),
        (SCENE.replace("seed = 2", "seed = 2\nsed = 3"), "sed"),
        (
            SCENE.replace("cell_m = 80e-6", "cell_m = 80e-6\ncfl = 1.5"),
            "cfl",
        ),
        (SCENE.replace("flyer = \"Cu\"", "flyer = \"Cuu\""), "Cuu"),
    ];
    for (k, (text, needle)) in cases.iter().enumerate() {
        let scene = write(tmp.path(), &format!("bad{k}.toml"), text);
        bin()
            .args(["--quiet", "simulate"])
            .arg(&scene)
            .arg("-o")
            .arg(tmp.path().join(format!("o{k}")))
            .assert()
            .code(2)
            .stderr(
                predicate::str::contains(*needle)
                    .and(predicate::str::contains(format!("bad{k}.toml"))),
            );
    }
}

#[test]
fn failed_run_exits_2_and_keeps_its_record() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let text = r#"
[impact]
flyer = "Cu"
flyer_thickness_m = 1e-3
velocity_mps = 30000
[target]
material = "PMMA"
thickness_m = 1e-3
width_m = 1e-3
[solver]
cell_m = 20e-6
end_time_s = 0.5e-6
strength = false
[materials.PMMA]
s = 3.0
"#;
    let scene = write(tmp.path(), "fails.toml", text);
    let out = tmp.path().join("out");
    bin()
        .args(["--quiet", "simulate"])
        .arg(&scene)
        .arg("-o")
        .arg(&out)
        .assert()
        .code(2)
        .stderr(predicate::str::contains("PMMA").and(predicate::str::contains("zone")));
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).expect("summary"))
            .expect("json");
    let err = summary["error"].as_str().expect("error recorded");
    assert!(err.contains("PMMA"), "{err}");
    assert!(summary["reached_time_s"].as_f64().expect("time") < 0.5e-6);
    assert!(out.join("profile.csv").exists());
}

#[test]
fn bench_pairs_one_and_two_thread_runs() {
    // 20 × (13 + 20) = 660 zones at 80 µm (the 1 mm flyer, 12.5 cells, rounds to 13).
    let tmp = tempfile::tempdir().expect("tempdir");
    let text = SCENE
        .replace("end_time_s = 0.9e-6", "end_time_s = 0.1e-6")
        .replace("snapshot_times_s = [0.3e-6]", "");
    let scene = write(tmp.path(), "scene.toml", &text);
    let out = bin()
        .args(["--quiet", "bench"])
        .arg(&scene)
        .args(["--pairs", "3", "--threads", "2", "--json"])
        .output()
        .expect("run");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).expect("json");
    let f = |k: &str| r[k].as_f64().unwrap_or_else(|| panic!("key {k}"));
    let zones = r["zones"].as_u64().expect("zones");
    let steps = r["steps"].as_u64().expect("steps") as f64;
    assert_eq!(zones, 20 * (13 + 20));
    assert!(steps > 10.0, "{steps}");
    assert_eq!(r["pairs"], 3);
    assert_eq!(r["threads"], 2);
    assert_eq!(r["identical_results"], true);
    let runs = |k: &str| -> Vec<f64> {
        r[k].as_array()
            .expect(k)
            .iter()
            .map(|v| v.as_f64().expect("number"))
            .collect()
    };
    let (one, par) = (runs("one_thread_run_s"), runs("parallel_run_s"));
    assert_eq!((one.len(), par.len()), (3, 3));
    // The summaries, by hand: medians of three are the middle values.
    let mid = |v: &[f64]| {
        let mut s = v.to_vec();
        s.sort_by(f64::total_cmp);
        s[1]
    };
    let per = 1e9 / (zones as f64 * steps);
    let close = |a: f64, b: f64| (a - b).abs() <= 1e-12 * b.abs();
    assert!(close(
        f("one_thread_median_ns_per_zone_step"),
        mid(&one) * per
    ));
    assert!(close(
        f("parallel_median_ns_per_zone_step"),
        mid(&par) * per
    ));
    let ratios: Vec<f64> = one.iter().zip(&par).map(|(a, b)| a / b).collect();
    assert!(close(f("speedup_median"), mid(&ratios)));
    let min = |v: &[f64]| v.iter().copied().fold(f64::INFINITY, f64::min);
    assert!(close(f("speedup_of_minima"), min(&one) / min(&par)));
    assert!(close(f("one_thread_min_ns_per_zone_step"), min(&one) * per));
}

#[test]
fn bench_refuses_zero_pairs_and_one_thread() {
    for (flag, value) in [("--pairs", "0"), ("--threads", "1")] {
        bin()
            .args(["--quiet", "bench", flag, value])
            .assert()
            .code(2)
            .stderr(predicate::str::contains(flag));
    }
}
