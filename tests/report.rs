//! `shockdic report` through the real binary: a solver-driven composite scene with beads
//! (`synthetic/small-solver.toml`) is rendered, processed with its true calibration and
//! reported with `--truth`; its simulation alone is reported as a line of points; both
//! together are fitted. Every figure is decoded, `stats.json`'s keys are held to a golden
//! file (`REGENERATE=1` rewrites it) and bad input is refused with exit code 2.
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

use assert_cmd::prelude::*;
use predicates::prelude::*;
use serde_json::Value;

fn repo(p: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(p)
}

fn bin() -> Command {
    Command::cargo_bin("shockdic").unwrap()
}

fn json(path: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

struct Fixture {
    _dir: tempfile::TempDir,
    exp: PathBuf,
    processed: PathBuf,
    simulated: PathBuf,
}

/// Rendered, processed and simulated once for every test of this file.
fn fixture() -> &'static Fixture {
    static F: OnceLock<Fixture> = OnceLock::new();
    F.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let exp = dir.path().join("exp");
        let scene = repo("synthetic/small-solver.toml");
        bin()
            .args(["--quiet", "synth"])
            .arg(&scene)
            .arg("-o")
            .arg(&exp)
            .assert()
            .success();
        let processed = exp.join("process");
        bin()
            .args(["--quiet", "process"])
            .arg(&exp)
            .arg("--calib")
            .arg(exp.join("truth/calib.json"))
            .arg("-o")
            .arg(&processed)
            // The composite's Hugoniot (Table 4's fit), for Bland's thickness and η.
            .args(["--c0", "2900", "--s", "1.49"])
            .assert()
            .success();
        let simulated = dir.path().join("sim");
        bin()
            .args(["--quiet", "simulate"])
            .arg(&scene)
            .arg("-o")
            .arg(&simulated)
            .assert()
            .success();
        Fixture {
            _dir: dir,
            exp,
            processed,
            simulated,
        }
    })
}

/// Every key path of a JSON value (array elements collapsed to `[]`), for the golden file.
fn key_paths(v: &Value, prefix: &str, out: &mut BTreeSet<String>) {
    match v {
        Value::Object(m) => {
            for (k, x) in m {
                let p = format!("{prefix}.{k}");
                out.insert(p.clone());
                key_paths(x, &p, out);
            }
        }
        Value::Array(a) => {
            for x in a.iter().filter(|x| x.is_object()) {
                key_paths(x, &format!("{prefix}[]"), out);
            }
        }
        _ => {}
    }
}

fn check_golden(name: &str, v: &Value) {
    let mut keys = BTreeSet::new();
    key_paths(v, "", &mut keys);
    // The metrics' plateau method text and the like are free; only the key structure is fixed.
    let text: String = keys.iter().map(|k| format!("{k}\n")).collect();
    let path = repo(&format!("tests/golden/{name}"));
    if std::env::var_os("REGENERATE").is_some() {
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(&path, &text).unwrap();
    }
    let golden = std::fs::read_to_string(&path)
        .unwrap_or_else(|_| panic!("{} missing: run with REGENERATE=1", path.display()));
    let want: BTreeSet<&str> = golden.lines().collect();
    let got: BTreeSet<&str> = text.lines().collect();
    let missing: Vec<_> = want.difference(&got).collect();
    let extra: Vec<_> = got.difference(&want).collect();
    assert!(
        missing.is_empty() && extra.is_empty(),
        "stats.json keys differ from {}: missing {missing:?}, new {extra:?} (REGENERATE=1 to accept)",
        path.display()
    );
}

/// Each PNG decodes, has a plausible size and is not blank; returns the file names.
fn check_figures(dir: &Path) -> Vec<String> {
    let mut names = Vec::new();
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        let name = p.file_name().unwrap().to_string_lossy().into_owned();
        assert!(name.ends_with(".png"), "{name}");
        let img = image::open(&p).unwrap().to_rgb8();
        assert!(
            img.width() >= 400 && img.height() >= 300,
            "{name}: {:?}",
            img.dimensions()
        );
        let colours: BTreeSet<[u8; 3]> = img.pixels().step_by(7).map(|p| p.0).collect();
        assert!(
            colours.len() > 8,
            "{name} looks blank ({} colours)",
            colours.len()
        );
        names.push(name);
    }
    names.sort();
    names
}

#[test]
fn a_processed_composite_is_reported_with_its_truth() {
    let f = fixture();
    let out = f.exp.join("report-truth");
    let assert = bin()
        .args(["--quiet", "report"])
        .arg(&f.processed)
        .arg("--truth")
        .arg("-o")
        .arg(&out)
        .assert()
        .success();
    // The terminal table: a header with units and one row.
    let stdout = String::from_utf8(assert.get_output().stdout.clone()).unwrap();
    assert!(
        stdout.contains("ufs (m/s)") && stdout.contains("σ (GPa)"),
        "{stdout}"
    );
    assert_eq!(stdout.lines().count(), 2, "{stdout}");

    let stats = json(&out.join("stats.json"));
    check_golden("report_process_keys.txt", &stats);
    let report = json(&f.processed.join("report.json"));
    assert_eq!(
        stats["metrics"], report,
        "metrics is report.json as written"
    );
    // Four times of interest inside the record, in increasing order.
    let times: Vec<f64> = stats["times_s"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    assert_eq!(times.len(), 4);
    assert!(times.windows(2).all(|w| w[1] >= w[0]), "{times:?}");
    // Histograms of both fields at every time.
    let hs = stats["histograms"].as_array().unwrap();
    assert_eq!(hs.len(), 8);
    for h in hs {
        let counts: u64 = h["counts"]
            .as_array()
            .unwrap()
            .iter()
            .map(|c| c.as_u64().unwrap())
            .sum();
        assert!(counts > 100, "{h}");
        assert_eq!(
            h["bin_edges"].as_array().unwrap().len(),
            h["counts"].as_array().unwrap().len() + 1
        );
    }
    assert_eq!(stats["points"].as_array().unwrap().len(), 100);
    // The error block is measured − truth, key by key.
    let (m, t, e) = (&stats, &stats["truth"], &stats["error"]);
    for path in [
        ["arrival", "p05_p95_s"],
        ["transverse", "peak_mps"],
        ["metrics", "hugoniot_ufs_mps"],
    ] {
        let get = |v: &Value| v[path[0]][path[1]].as_f64().unwrap();
        let want = get(m) - get(t);
        assert!(
            (get(e) - want).abs() <= 1e-9 * want.abs().max(1e-12),
            "{path:?}"
        );
    }
    // The truth's plateau is the solver's, seen through the same window: the measured one
    // lies within 15 % of it (16 frames of 100 ns around a 0.75 µs rise, 1 mm beads).
    let (mp, tp) = (
        m["metrics"]["hugoniot_ufs_mps"].as_f64().unwrap(),
        t["metrics"]["hugoniot_ufs_mps"].as_f64().unwrap(),
    );
    assert!((mp / tp - 1.0).abs() < 0.15, "measured {mp}, truth {tp}");

    let figs = check_figures(&out.join("figures"));
    for family in [
        "profile_0.png",
        "vz_maps_0.png",
        "histograms_0.png",
        "heterogeneity_0.png",
        "traces_0.png",
        "arrival_map_0.png",
        "arrival_hist_0.png",
        "transverse_maps_0.png",
        "transverse_line_0.png",
        "transverse_mean_0.png",
    ] {
        assert!(
            figs.iter().any(|n| n == family),
            "{family} missing from {figs:?}"
        );
    }
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    for name in &figs {
        assert!(
            md.contains(&format!("(figures/{name})")),
            "report.md does not show {name}"
        );
    }
    assert!(md.contains("Measured against the truth"));
}

#[test]
fn a_simulation_is_reported_along_its_line() {
    let f = fixture();
    let out = f.simulated.join("report");
    bin()
        .args(["--quiet", "report"])
        .arg(&f.simulated)
        .assert()
        .success();
    let stats = json(&out.join("stats.json"));
    check_golden("report_simulate_keys.txt", &stats);
    // No filtered field in a simulation: one histogram per time.
    assert_eq!(stats["histograms"].as_array().unwrap().len(), 4);
    let summary = json(&f.simulated.join("summary.json"));
    assert_eq!(stats["metrics"], summary["metrics"]);
    assert!(stats["transverse"]["peak_mps"].as_f64().unwrap() > 0.0);
    let figs = check_figures(&out.join("figures"));
    assert!(figs.iter().any(|n| n == "vz_maps_0.png"), "{figs:?}");
}

#[test]
fn several_folders_are_fitted_together() {
    let f = fixture();
    let out = f.exp.join("report-both");
    let assert = bin()
        .args(["--quiet", "report"])
        .arg(&f.processed)
        .arg(&f.simulated)
        .arg("-o")
        .arg(&out)
        .args(["--points", "20", "--json"])
        .assert()
        .success();
    let printed: Value = serde_json::from_slice(&assert.get_output().stdout).unwrap();
    let stats = json(&out.join("stats.json"));
    assert_eq!(printed, stats, "--json prints stats.json");
    let exps = stats["experiments"].as_array().unwrap();
    assert_eq!(exps.len(), 2);
    assert_eq!(exps[0]["points"].as_array().unwrap().len(), 20);
    // The Us–up line through two points, by hand.
    let up = |e: &Value| e["metrics"]["up_mps"].as_f64().unwrap();
    let us = |e: &Value| e["metrics"]["shock_velocity_mps"].as_f64().unwrap();
    let s = (us(&exps[1]) - us(&exps[0])) / (up(&exps[1]) - up(&exps[0]));
    let c0 = us(&exps[0]) - s * up(&exps[0]);
    let fit = &stats["fit"]["us_up"];
    assert!((fit["s"].as_f64().unwrap() - s).abs() < 1e-9 * s.abs().max(1.0));
    assert!((fit["c0"].as_f64().unwrap() - c0).abs() < 1e-6 * c0.abs().max(1.0));
    let figs = check_figures(&out.join("figures"));
    for family in [
        "us_up.png",
        "rise_vs_stress.png",
        "stress_vs_strain_rate.png",
        "viscosity_vs_stress.png",
        "profile_1.png",
    ] {
        assert!(
            figs.iter().any(|n| n == family),
            "{family} missing from {figs:?}"
        );
    }
}

#[test]
fn bad_input_is_refused_with_the_file_named() {
    let f = fixture();
    let tmp = tempfile::tempdir().unwrap();
    // Not a results folder.
    bin()
        .args(["--quiet", "report"])
        .arg(tmp.path())
        .assert()
        .code(2)
        .stderr(predicate::str::contains(
            tmp.path().to_string_lossy().as_ref(),
        ))
        .stderr(predicate::str::contains("results folder"));
    // --points 0.
    bin()
        .args(["--quiet", "report"])
        .arg(&f.processed)
        .args(["--points", "0", "-o"])
        .arg(tmp.path().join("r0"))
        .assert()
        .code(2)
        .stderr(predicate::str::contains("points"));
    // A time outside the record.
    bin()
        .args(["--quiet", "report"])
        .arg(&f.processed)
        .args(["--times", "0.9e-6,5e-6", "-o"])
        .arg(tmp.path().join("r1"))
        .assert()
        .code(2)
        .stderr(predicate::str::contains("5e-6").or(predicate::str::contains("0.000005")));
    // A bundle with a missing array: copy the processed folder and drop Vz from it.
    let broken = tmp.path().join("broken");
    std::fs::create_dir_all(broken.join("fields")).unwrap();
    for e in std::fs::read_dir(f.processed.join("fields")).unwrap() {
        let p = e.unwrap().path();
        if p.file_name().unwrap() != "Vz.npy" {
            std::fs::copy(&p, broken.join("fields").join(p.file_name().unwrap())).unwrap();
        }
    }
    for name in ["profile.csv", "report.json", "process.json"] {
        std::fs::copy(f.processed.join(name), broken.join(name)).unwrap();
    }
    bin()
        .args(["--quiet", "report"])
        .arg(&broken)
        .assert()
        .code(2)
        .stderr(predicate::str::contains("Vz"));
    // --truth where there is none.
    bin()
        .args(["--quiet", "report"])
        .arg(&f.simulated)
        .arg("--truth")
        .arg("-o")
        .arg(tmp.path().join("r2"))
        .assert()
        .code(2)
        .stderr(predicate::str::contains("truth"));
}

/// The same folder with its fields as one `.h5` file reports the same statistics.
#[cfg(feature = "hdf5")]
#[test]
fn an_h5_results_folder_reports_the_same_statistics() {
    let f = fixture();
    let h5 = f.exp.join("process-h5");
    bin()
        .args(["--quiet", "process"])
        .arg(&f.exp)
        .arg("--calib")
        .arg(f.exp.join("truth/calib.json"))
        .arg("-o")
        .arg(&h5)
        .args(["--c0", "2900", "--s", "1.49", "--format", "h5"])
        .assert()
        .success();
    assert!(h5.join("fields.h5").is_file());
    let (a, b) = (f.exp.join("report-npy"), f.exp.join("report-h5"));
    for (dir, out) in [(&f.processed, &a), (&h5, &b)] {
        bin()
            .args(["--quiet", "report"])
            .arg(dir)
            .arg("-o")
            .arg(out)
            .assert()
            .success();
    }
    let (sa, sb) = (json(&a.join("stats.json")), json(&b.join("stats.json")));
    // Same data, same statistics: every key but the folder's own name and path.
    for key in [
        "times_s",
        "histograms",
        "arrival",
        "points",
        "transverse",
        "metrics",
    ] {
        assert_eq!(sa[key], sb[key], "{key}");
    }
}
