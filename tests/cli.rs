//! The real binary: fixed command names, flags, CSV columns and JSON keys, and exit code 2
//! with a clear message on bad input.
mod common;

use assert_cmd::Command;
use common::*;
use std::path::{Path, PathBuf};

fn bin() -> Command {
    Command::cargo_bin("shockdic").expect("binary built")
}

/// `metrics --json` with the Al-GPC sample's thickness, composite ρ0, C0 and S.
fn metrics_al_gpc(profile: &str) -> std::process::Output {
    bin()
        .args([
            "metrics",
            profile,
            "--thickness",
            "6.89e-3",
            "--rho0",
            "1483.62",
            "--c0",
            "2900",
            "--s",
            "1.49",
            "--json",
        ])
        .output()
        .unwrap()
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

fn profile_csv(t: &[f64], u: &[f64]) -> String {
    let mut s = String::from("t,ufs\n");
    for (a, b) in t.iter().zip(u) {
        s.push_str(&format!("{a:e},{b}\n"));
    }
    s
}

/// Run, expect exit code 2, no panic, and a message containing every `needle`.
fn fails_with(args: &[&str], needles: &[&str]) {
    let out = bin().args(args).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "args {args:?}: stderr {err}");
    assert!(!err.contains("panicked"), "{err}");
    for n in needles {
        assert!(err.contains(n), "args {args:?}: `{n}` not in: {err}");
    }
}

#[test]
fn spline_writes_t_value_rate() {
    let dir = tempfile::tempdir().unwrap();
    let t = times(128, 100e-9);
    let w = add_noise(&erf_displacement(&t, 746.0, 3e-6, 600e-9), 2e-6, 1);
    let mut s = String::from("value,t\n"); // columns by name, not position
    for (a, b) in t.iter().zip(&w) {
        s.push_str(&format!("{b:e},{a:e}\n"));
    }
    let input = write(dir.path(), "w.csv", &s);
    let output = dir.path().join("v.csv");
    bin()
        .args([
            "spline",
            input.to_str().unwrap(),
            "-o",
            output.to_str().unwrap(),
        ])
        .assert()
        .success();
    let table = shockdic::io::Table::read(&output).unwrap();
    assert_eq!(table.headers, ["t", "value", "rate", "rate_per_s"]);
    assert_eq!(
        table.column_f64("rate_per_s").unwrap(),
        table.column_f64("rate").unwrap()
    );
    let rate = table.column_f64("rate").unwrap();
    let truth = erf_profile(&t, 746.0, 3e-6, 600e-9);
    let rms = (rate
        .iter()
        .zip(&truth)
        .map(|(a, b)| (a - b).powi(2))
        .sum::<f64>()
        / 128.0)
        .sqrt();
    // Raw central differences of 2 µm noise at 100 ns give 14 m/s; the spline does better.
    assert!(rms < 14.0, "{rms}");
    // A fixed λ is honoured: a huge one gives the straight line (constant rate).
    bin()
        .args([
            "--quiet",
            "spline",
            input.to_str().unwrap(),
            "-o",
            output.to_str().unwrap(),
            "--lambda",
            "1e3",
        ])
        .assert()
        .success();
    let rate = shockdic::io::Table::read(&output)
        .unwrap()
        .column_f64("rate")
        .unwrap();
    assert!((rate[0] - rate[127]).abs() < 1e-3 * rate[0].abs());
}

#[test]
fn metrics_json_has_the_fixed_keys_and_right_numbers() {
    let dir = tempfile::tempdir().unwrap();
    let t = times(800, 10e-9);
    let (h, t10, rise, ufs) = (6.89e-3, 2.0e-6, 600e-9, 746.0);
    let p = write(
        dir.path(),
        "p.csv",
        &profile_csv(&t, &erf_profile(&t, ufs, t10, rise)),
    );
    let out = metrics_al_gpc(p.to_str().unwrap());
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for key in [
        "arrival_time_s",
        "rise_time_s",
        "hugoniot_ufs_mps",
        "up_mps",
        "shock_velocity_mps",
        "stress_pa",
        "strain",
        "strain_rate_per_s",
        "shock_viscosity_pa_s",
        "bland_min_thickness_m",
    ] {
        assert!(
            v.get(key).is_some_and(|x| x.is_number()),
            "key {key} in {v}"
        );
    }
    let us = h / t10;
    let sigma = 1483.62 * us * ufs / 2.0;
    let get = |k: &str| v[k].as_f64().unwrap();
    assert!((get("arrival_time_s") - t10).abs() < 0.5e-9);
    assert!((get("rise_time_s") - rise).abs() < 0.5e-9);
    assert!((get("stress_pa") - sigma).abs() < 1e-3 * sigma);
    // Without C0 and S the Bland thickness is null; the table output has units.
    let out = bin()
        .args([
            "metrics",
            p.to_str().unwrap(),
            "--thickness",
            "6.89e-3",
            "--rho0",
            "1483.62",
            "--json",
        ])
        .output()
        .unwrap();
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(v["bland_min_thickness_m"].is_null() && v["shock_viscosity_pa_s"].is_null());
    let out = bin()
        .args([
            "metrics",
            p.to_str().unwrap(),
            "--thickness",
            "6.89e-3",
            "--rho0",
            "1483.62",
        ])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("rise time") && text.contains("GPa") && text.contains("ns"),
        "{text}"
    );
}

#[test]
fn fit_json_has_the_fixed_keys() {
    let dir = tempfile::tempdir().unwrap();
    let p = write(
        dir.path(),
        "e.csv",
        "name,up_mps,shock_velocity_mps,stress_pa,rise_time_s,strain_rate_per_s\n\
         Mg-GPC-1,225,3220,1.1e9,1e-6,\nMg-GPC-2,250,3280,1.2e9,9e-7,\nAl-GPC,373,3470,1.9e9,6e-7,\nCu-GPC,575,3750,3.1e9,3.3e-7,\n",
    );
    let out = bin()
        .args(["fit", p.to_str().unwrap(), "--json"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for k in ["c0", "s", "c0_se", "s_se"] {
        assert!(v["us_up"][k].is_number(), "us_up.{k}");
    }
    for group in ["rise_time_vs_stress", "stress_vs_strain_rate"] {
        for k in ["a", "b", "a_se", "b_se"] {
            assert!(v[group][k].is_number(), "{group}.{k}");
        }
    }
    assert!(v["strain_rate_exponent"].is_number());
    // Us–up slope by hand from the two end points is close to the OLS slope here.
    let s = v["us_up"]["s"].as_f64().unwrap();
    assert!(
        (s - (3750.0 - 3220.0) / (575.0 - 225.0)).abs() < 0.05,
        "{s}"
    );
    let out = bin().args(["fit", p.to_str().unwrap()]).output().unwrap();
    assert!(String::from_utf8_lossy(&out.stdout).contains("C0 ="));
}

#[test]
fn bad_inputs_exit_2_with_a_clear_message() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let t = times(128, 100e-9);
    let good = erf_profile(&t, 746.0, 2e-6, 600e-9);
    let good_p = write(d, "good.csv", &profile_csv(&t, &good));
    let gp = good_p.to_str().unwrap();
    let m = |p: &Path| {
        vec![
            "metrics".to_owned(),
            p.to_str().unwrap().to_owned(),
            "--thickness".into(),
            "0.006".into(),
            "--rho0".into(),
            "1480".into(),
        ]
    };
    let run = |args: Vec<String>, needles: &[&str]| {
        let a: Vec<&str> = args.iter().map(String::as_str).collect();
        fails_with(&a, needles);
    };
    // Non-monotonic and repeated times.
    let mut tt = t.clone();
    tt.swap(10, 11);
    let p = write(d, "nonmono.csv", &profile_csv(&tt, &good));
    run(m(&p), &["nonmono.csv", "decreasing time"]);
    let mut tt = t.clone();
    tt[11] = tt[10];
    let p = write(d, "repeated.csv", &profile_csv(&tt, &good));
    run(m(&p), &["repeated.csv", "repeated time"]);
    // NaN.
    let mut u = good.clone();
    u[50] = f64::NAN;
    let p = write(d, "nan.csv", &profile_csv(&t, &u));
    run(m(&p), &["nan.csv", "not a finite number"]);
    // No plateau.
    let ramp: Vec<f64> = t.iter().map(|x| x * 1e8).collect();
    let p = write(d, "ramp.csv", &profile_csv(&t, &ramp));
    run(m(&p), &["ramp.csv", "never reaches a plateau"]);
    // h ≤ 0, ρ0 ≤ 0.
    fails_with(
        &["metrics", gp, "--thickness", "-1", "--rho0", "1480"],
        &["good.csv", "thickness"],
    );
    fails_with(
        &["metrics", gp, "--thickness", "0.006", "--rho0", "0"],
        &["good.csv", "rho0"],
    );
    // Missing column, empty file, missing file.
    let p = write(d, "cols.csv", "time,ufs\n0,1\n");
    run(m(&p), &["cols.csv", "missing column `t`"]);
    let p = write(d, "empty.csv", "");
    run(m(&p), &["empty.csv", "empty"]);
    fails_with(
        &[
            "metrics",
            "/nonexistent/p.csv",
            "--thickness",
            "1",
            "--rho0",
            "1",
        ],
        &["/nonexistent/p.csv"],
    );
    // Spline: repeated times and NaN name the file.
    let p = write(d, "rep.csv", "t,value\n0,1\n1,2\n1,3\n2,4\n");
    fails_with(
        &[
            "spline",
            p.to_str().unwrap(),
            "-o",
            d.join("o.csv").to_str().unwrap(),
        ],
        &["rep.csv", "repeated time"],
    );
    let p = write(d, "sp_nan.csv", "t,value\n0,1\n1,nan\n2,4\n");
    fails_with(
        &[
            "spline",
            p.to_str().unwrap(),
            "-o",
            d.join("o.csv").to_str().unwrap(),
        ],
        &["sp_nan.csv", "not a finite number"],
    );
    // Fit: too few experiments.
    let p = write(d, "one.csv", "name,up_mps,shock_velocity_mps,stress_pa,rise_time_s,strain_rate_per_s\nA,225,3220,1.1e9,1e-6,\n");
    fails_with(&["fit", p.to_str().unwrap()], &["one.csv", "at least two"]);
}

#[test]
fn bundled_example_runs() {
    let root = env!("CARGO_MANIFEST_DIR");
    let p = format!("{root}/examples/data/al-gpc-profile.csv");
    let out = metrics_al_gpc(&p);
    assert!(out.status.success());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    // The example was generated (examples/study_profiles.rs) with H = 746 m/s, Δt = 600 ns
    // and U_s = 3470 m/s plus a 3 % rounding bump and 1 % noise.
    let h = v["hugoniot_ufs_mps"].as_f64().unwrap();
    let rise = v["rise_time_s"].as_f64().unwrap();
    let us = v["shock_velocity_mps"].as_f64().unwrap();
    assert!((h - 746.0).abs() < 0.02 * 746.0, "{h}");
    assert!((rise - 600e-9).abs() < 0.1 * 600e-9, "{rise}");
    assert!((us - 3470.0).abs() < 0.02 * 3470.0, "{us}");
    let fit = format!("{root}/examples/data/table4.csv");
    bin().args(["fit", &fit]).assert().success();
}

/// `correlate --convergence-sigma K`: IC-GN also stops when its update is within K standard
/// uncertainties (default 1; 0 disables). On a noisy pair the default takes fewer iterations
/// than `0` and finds the same shift; a negative K exits 2 naming the setting.
#[test]
fn correlate_convergence_sigma_flag() {
    use shockdic::io::write_frame_tiff;
    use shockdic::synthetic::speckle::{add_noise, SpeckleConfig, SpecklePattern};
    let dir = tempfile::tempdir().unwrap();
    let (w, h) = (80, 64);
    let pat = SpecklePattern::new(w, h, &SpeckleConfig::default()).unwrap();
    let mut r = pat.render_translated(w, h, 0.0, 0.0);
    let mut d = pat.render_translated(w, h, 0.3, 0.7);
    add_noise(&mut r, 5.1, 1);
    add_noise(&mut d, 5.1, 2);
    let (rp, dp) = (dir.path().join("r.tif"), dir.path().join("d.tif"));
    write_frame_tiff(&rp, &r).unwrap();
    write_frame_tiff(&dp, &d).unwrap();
    let run = |k: &str, name: &str| -> (f64, f64, f64) {
        let out = dir.path().join(name);
        bin()
            .args(["--quiet", "correlate"])
            .arg(&rp)
            .arg(&dp)
            .args(["--convergence-sigma", k, "--threads", "1", "-o"])
            .arg(&out)
            .assert()
            .success();
        let text = std::fs::read_to_string(&out).unwrap();
        let mut lines = text.lines();
        let head: Vec<&str> = lines.next().unwrap().split(',').collect();
        let col = |n: &str| head.iter().position(|c| *c == n).unwrap();
        let (iu, iv, ist, iit) = (col("u"), col("v"), col("status"), col("iterations"));
        let (mut su, mut sv, mut si, mut n) = (0.0, 0.0, 0.0, 0.0);
        for l in lines {
            let f: Vec<&str> = l.split(',').collect();
            if f[ist] == "converged" {
                su += f[iu].parse::<f64>().unwrap();
                sv += f[iv].parse::<f64>().unwrap();
                si += f[iit].parse::<f64>().unwrap();
                n += 1.0;
            }
        }
        assert!(n > 100.0, "{name}: {n} valid points");
        (su / n, sv / n, si / n)
    };
    let (u1, v1, it1) = run("1", "default.csv");
    let (u0, v0, it0) = run("0", "off.csv");
    assert!(it1 < 0.75 * it0, "iterations {it1} vs {it0}");
    // The mean of ~1,300 points of σ ≈ 0.02 px: the two runs agree far inside that.
    assert!(
        (u1 - u0).abs() < 1e-3 && (v1 - v0).abs() < 1e-3,
        "{u1} {v1} vs {u0} {v0}"
    );
    assert!(
        (u1 - 0.3).abs() < 0.01 && (v1 - 0.7).abs() < 0.01,
        "shift {u1} {v1}"
    );
    let (rs, ds) = (rp.to_str().unwrap(), dp.to_str().unwrap());
    let o = dir.path().join("x.csv");
    fails_with(
        &[
            "correlate",
            rs,
            ds,
            "--convergence-sigma=-1",
            "-o",
            o.to_str().unwrap(),
        ],
        &["convergence_sigma"],
    );
}
