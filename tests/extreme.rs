//! Stiff and extreme cases (`synthetic/extreme/*.toml`, documented in
//! `synthetic/extreme/README.md`) held to the behaviour each file's header states: a correct
//! answer within a stated tolerance, or a clear refusal. Every case runs through the real
//! binary (`simulate`, `synth`, `process`, `correlate`, `calibrate`, `spline`, `metrics`);
//! the truths are independent of the code under test: impedance matching and the release
//! isentrope of the materials' Mie–Grüneisen EOS computed here by hand, the renderer's motion
//! at each tracked material point (`synthetic::validate`), the rigid motion projected through
//! the true camera, and analytic velocity profiles.
//!
//! Rule checked everywhere: no NaN reaches an output without a status that explains it, and
//! nothing panics (a panic exits 101, which every exit-code check here rejects).
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use assert_cmd::prelude::*;
use nalgebra::{Matrix3, Vector2, Vector3};
use shockdic::calibration::camera::CalibrationFile;
use shockdic::io::bundle::open_bundle;
use shockdic::io::tiff::{read_frame, write_frame_tiff};
use shockdic::synthetic::experiment::Experiment;
use shockdic::synthetic::validate::field_errors;

fn repo(p: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(p)
}

fn case(name: &str) -> PathBuf {
    repo(&format!("synthetic/extreme/{name}.toml"))
}

fn bin() -> Command {
    Command::cargo_bin("shockdic").expect("binary built")
}

fn run(cmd: &mut Command) -> Output {
    let o = cmd.output().expect("run shockdic");
    assert!(
        matches!(o.status.code(), Some(0) | Some(2)),
        "exit {:?} (a panic?): {}",
        o.status.code(),
        String::from_utf8_lossy(&o.stderr)
    );
    o
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).expect("read json")).expect("json")
}

// ---------------------------------------------------------------------------------------
// Solver
// ---------------------------------------------------------------------------------------

/// Plateau and shock-velocity tolerance of the uniform cases: the solver's acceptance
/// tolerance (tests/solver.rs, 2 %).
const TOL_HUGONIOT: f64 = 0.02;
/// The very fine mesh must do better: its front is 3–4 zones (≈ 10 µm) wide, so only the
/// arrival's reading from a 2 ns record remains (0.3 %); 1 % leaves room.
const TOL_FINE: f64 = 0.01;
/// The very coarse mesh (16 zones) smears the front over ≈ 3 zones = 0.75 mm of a 4 mm
/// target: the 50 % crossing, which sits mid-front, moves by a fraction of that; 5 %.
const TOL_COARSE_US: f64 = 0.05;
/// The strong shock's free-surface velocity against the release isentrope integrated here
/// (not the 2u doubling, which is 4.8 % low at 35 GPa): the viscosity's entropy and the
/// plateau reading leave a few tenths of a per cent; 1 %.
const TOL_RELEASE: f64 = 0.01;
/// Energy drift allowed by the solver's issue (0.5 %).
const TOL_ENERGY: f64 = 0.005;
/// Energy drift of the tungsten-bead case: 0.61 % measured at 40 µm zones, 10 per bead
/// (above the 0.5 % goal; README: open). Held to 1 % so a regression shows.
const TOL_ENERGY_W_BEADS: f64 = 0.01;

/// (C0, S, ρ0, Γ0) of the built-in library (the study's Table 3, Γ0 from Marsh / Steinberg).
fn mat(name: &str) -> (f64, f64, f64, f64) {
    match name {
        "PMMA" => (2600.0, 1.5, 1186.0, 0.97),
        "Cu" => (3933.0, 1.52, 8950.0, 2.02),
        "Al" => (5200.0, 1.36, 2804.0, 2.20),
        "W" => (4029.0, 1.237, 19300.0, 1.67),
        "SLG" => (4212.0, 1.0, 2480.0, 1.0),
        _ => unreachable!("{name}"),
    }
}

/// Impedance match: solve ρf (Cf + Sf (v − u)) (v − u) = ρt (Ct + St u) u for u by bisection.
fn impedance_match(flyer: &str, target: &str, v: f64) -> f64 {
    let (cf, sf, rf, _) = mat(flyer);
    let (ct, st, rt, _) = mat(target);
    let f = |u: f64| rf * (cf + sf * (v - u)) * (v - u) - rt * (ct + st * u) * u;
    let (mut lo, mut hi) = (0.0, v);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if f(mid) > 0.0 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// Free-surface velocity after a shock of particle velocity `u` reflects at the free surface:
/// `u + ∫ c/ρ dρ` along the isentrope from the Hugoniot state down to p = 0 (the Riemann
/// invariant of the release fan; Zel'dovich & Raizer 1967, ch. XI §2), for the Mie–Grüneisen
/// EOS `p = p_H(η) + Γ0 ρ0 (e − e_H(η))` with `p_H = ρ0 C0² η/(1 − Sη)²`, `e_H = p_H η/(2ρ0)`
/// (linear `p_H = ρ0 C0² η` in tension). Integrated in ρ with RK2 and a numerical ∂p/∂ρ.
fn release_ufs(name: &str, u: f64) -> f64 {
    let (c0, s, r0, g0) = mat(name);
    let ph = |eta: f64| {
        if eta > 0.0 {
            r0 * c0 * c0 * eta / (1.0 - s * eta).powi(2)
        } else {
            r0 * c0 * c0 * eta
        }
    };
    let p = |rho: f64, e: f64| {
        let eta = 1.0 - r0 / rho;
        let h = ph(eta);
        h + g0 * r0 * (e - h * eta / (2.0 * r0))
    };
    // c² = ∂p/∂ρ|e + p/ρ² ∂p/∂e|ρ, with ∂p/∂e = Γ0 ρ0.
    let c = |rho: f64, e: f64| {
        let h = 1e-7 * rho;
        let dp = (p(rho + h, e) - p(rho - h, e)) / (2.0 * h);
        (dp + p(rho, e) / (rho * rho) * g0 * r0).max(0.0).sqrt()
    };
    let us = c0 + s * u;
    let (mut rho, mut e, mut ufs) = (r0 * us / (us - u), 0.5 * u * u, u);
    let d = (rho - 0.5 * r0) / 40_000.0;
    // de = (p/ρ²) dρ, du = −(c/ρ) dρ, ρ decreasing.
    let f = |rho: f64, e: f64| (p(rho, e) / (rho * rho), c(rho, e) / rho);
    loop {
        let (a1, b1) = f(rho, e);
        let (a2, b2) = f(rho - d, e - a1 * d);
        let (e2, u2) = (e - 0.5 * (a1 + a2) * d, ufs + 0.5 * (b1 + b2) * d);
        let (p1, p2) = (p(rho, e), p(rho - d, e2));
        if p2 <= 0.0 {
            return ufs + p1 / (p1 - p2) * (u2 - ufs);
        }
        rho -= d;
        e = e2;
        ufs = u2;
    }
}

struct SimRun {
    code: i32,
    stderr: String,
    t: Vec<f64>,
    ufs: Vec<f64>,
    summary: serde_json::Value,
}

fn simulate(name: &str) -> SimRun {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("out");
    let o = run(bin()
        .args(["--quiet", "simulate"])
        .arg(case(name))
        .arg("-o")
        .arg(&out));
    let code = o.status.code().unwrap_or(-1);
    let (mut t, mut ufs) = (Vec::new(), Vec::new());
    let mut summary = serde_json::Value::Null;
    if code == 0 {
        let text = std::fs::read_to_string(out.join("profile.csv")).expect("profile.csv");
        for line in text.lines().skip(1) {
            let mut it = line.split(',').map(|x| x.parse::<f64>().expect("number"));
            t.push(it.next().expect("t"));
            ufs.push(it.next().expect("ufs"));
        }
        summary = json(&out.join("summary.json"));
        // Every free-surface value finite (the solver's record has no status: none may be NaN).
        let b = open_bundle(&out).expect("bundle");
        let fs = b.read_f64("free_surface").expect("free_surface");
        assert!(
            fs.iter().all(|x| x.is_finite()),
            "{name}: non-finite free surface"
        );
    }
    SimRun {
        code,
        stderr: stderr(&o),
        t,
        ufs,
        summary,
    }
}

fn crossing(t: &[f64], u: &[f64], level: f64) -> f64 {
    for k in 1..u.len() {
        if u[k] >= level && u[k - 1] < level {
            let f = (level - u[k - 1]) / (u[k] - u[k - 1]);
            return t[k - 1] + f * (t[k] - t[k - 1]);
        }
    }
    f64::NAN
}

fn mean_between(t: &[f64], u: &[f64], t0: f64, t1: f64) -> f64 {
    let v: Vec<f64> = t
        .iter()
        .zip(u)
        .filter(|(&tt, _)| tt >= t0 && tt <= t1)
        .map(|(_, &x)| x)
        .collect();
    assert!(!v.is_empty(), "no samples in [{t0}, {t1}]");
    v.iter().sum::<f64>() / v.len() as f64
}

fn energy_drift(r: &SimRun) -> f64 {
    r.summary["energy"]["max_abs_drift_relative"]
        .as_f64()
        .expect("drift")
}

/// A uniform plate impact against impedance matching: (plateau, Us) relative errors.
/// `ht` target thickness; the plateau is read between 1.1 and 1.4 arrival times (before the
/// flyer's release, which every uniform case's flyer holds off past 1.5).
fn uniform_case(name: &str, flyer: &str, v: f64, ht: f64, truth_ufs: f64) -> (f64, f64) {
    let r = simulate(name);
    assert_eq!(r.code, 0, "{name}: {}", r.stderr);
    let up = impedance_match(flyer, "PMMA", v);
    let us = mat("PMMA").0 + mat("PMMA").1 * up;
    let t_arr = ht / us;
    let plateau = mean_between(&r.t, &r.ufs, 1.1 * t_arr, 1.4 * t_arr);
    let us_sim = ht / crossing(&r.t, &r.ufs, 0.5 * plateau);
    let (e_p, e_us) = (plateau / truth_ufs - 1.0, us_sim / us - 1.0);
    eprintln!(
        "{name}: u {up:.1} m/s; ufs {plateau:.1} vs {truth_ufs:.1} ({:+.3} %), 2u {:.1}; Us {us_sim:.0} vs {us:.0} ({:+.3} %); energy drift {:.2e}",
        100.0 * e_p,
        2.0 * up,
        100.0 * e_us,
        energy_drift(&r)
    );
    assert!(energy_drift(&r) < TOL_ENERGY, "{name}: energy drift");
    (e_p, e_us)
}

#[test]
fn solver_tungsten_on_pmma_at_1500_mps_matches_impedance() {
    let up = impedance_match("W", "PMMA", 1500.0);
    // At 3.5 GPa the doubling 2u is within 0.5 % of the release isentrope: hold both.
    let (e_p, e_us) = uniform_case("solver-w-pmma-1500", "W", 1500.0, 4e-3, 2.0 * up);
    assert!(e_p.abs() < TOL_HUGONIOT && e_us.abs() < TOL_HUGONIOT);
    let rel = release_ufs("PMMA", up);
    assert!(((1.0 + e_p) * 2.0 * up / rel - 1.0).abs() < TOL_RELEASE);
}

#[test]
fn solver_copper_on_pmma_at_5_kmps_follows_the_release_isentrope() {
    let up = impedance_match("Cu", "PMMA", 5000.0);
    let rel = release_ufs("PMMA", up);
    // The hand integration itself: 2u underestimates the strong shock's free surface.
    assert!(rel / (2.0 * up) > 1.03, "release {rel} vs 2u {}", 2.0 * up);
    let (e_p, e_us) = uniform_case("solver-cu-pmma-5000", "Cu", 5000.0, 4e-3, rel);
    assert!(e_p.abs() < TOL_RELEASE, "ufs vs release isentrope {e_p}");
    assert!(e_us.abs() < TOL_HUGONIOT, "Us {e_us}");
}

#[test]
fn solver_very_fine_mesh_matches_impedance() {
    let up = impedance_match("Al", "PMMA", 499.2);
    let (e_p, e_us) = uniform_case("solver-fine-mesh", "Al", 499.2, 1e-3, 2.0 * up);
    assert!(
        e_p.abs() < TOL_FINE && e_us.abs() < TOL_FINE,
        "{e_p} {e_us}"
    );
}

#[test]
fn solver_very_coarse_mesh_keeps_the_plateau() {
    let up = impedance_match("Al", "PMMA", 499.2);
    let (e_p, e_us) = uniform_case("solver-coarse-mesh", "Al", 499.2, 4e-3, 2.0 * up);
    assert!(e_p.abs() < TOL_HUGONIOT, "plateau {e_p}");
    assert!(e_us.abs() < TOL_COARSE_US, "Us {e_us}");
}

/// A heterogeneous target: completes, finite, energy within `tol`, and the plateau of the
/// width-averaged free-surface velocity (the solver summary's metrics) between the two
/// impedance-matching bounds.
fn mixture_case(name: &str, flyer: &str, v: f64, inclusion: &str, tol: f64) {
    let r = simulate(name);
    assert_eq!(r.code, 0, "{name}: {}", r.stderr);
    let a = 2.0 * impedance_match(flyer, "PMMA", v);
    let b = 2.0 * impedance_match(flyer, inclusion, v);
    let (lo, hi) = (a.min(b), a.max(b));
    let late = r.summary["metrics"]["hugoniot_ufs_mps"]
        .as_f64()
        .unwrap_or_else(|| panic!("{name}: no plateau: {}", r.summary["metrics_error"]));
    eprintln!(
        "{name}: plateau ufs {late:.1} m/s in [{lo:.1}, {hi:.1}]; energy drift {:.2e}",
        energy_drift(&r)
    );
    assert!(energy_drift(&r) < tol, "{name}: energy drift");
    assert!(late > lo && late < hi, "{name}: plateau ufs {late}");
}

#[test]
fn solver_tungsten_beads_in_pmma_stay_finite_and_bounded() {
    mixture_case("solver-w-beads", "Al", 500.0, "W", TOL_ENERGY_W_BEADS);
}

#[test]
fn solver_one_zone_ligaments_stay_finite_and_bounded() {
    mixture_case("solver-ligaments", "Al", 500.0, "SLG", TOL_ENERGY);
}

#[test]
fn solver_refuses_plates_thinner_than_two_zones_and_impossible_steps() {
    for (name, key) in [
        ("solver-thin-flyer", "impact.flyer_thickness_m"),
        ("solver-one-zone-target", "target.thickness_m"),
        ("solver-cfl-above-one", "solver.cfl"),
    ] {
        let r = simulate(name);
        assert_eq!(r.code, 2, "{name} must be refused");
        assert!(
            r.stderr.contains(key) && r.stderr.contains(&format!("{name}.toml")),
            "{name}: {}",
            r.stderr
        );
        eprintln!("{name}: {}", r.stderr.trim());
    }
    let r = simulate("solver-thin-flyer");
    assert!(r.stderr.contains("at least 2 zones"), "{}", r.stderr);
}

// ---------------------------------------------------------------------------------------
// Imaging
// ---------------------------------------------------------------------------------------

/// Displacement error allowed, in units of the propagated uncertainty: the RMS error of
/// U, V, W against the rendered truth must not exceed this many times the RMS σ_W that
/// `process` states (first-order propagation of the IC-GN residual; tests/process.rs holds
/// its ratio at rest to 0.5–2), plus [`IMG_FLOOR_M`].
const IMG_SIGMA_FACTOR: f64 = 2.0;
/// The same for the two degraded cases where first-order propagation is known to understate
/// the error: 12 px speckles (≈ 2 speckles per 21 px subset, the residual is no longer
/// Gaussian-small) and the decorrelating patch (subsets straddling its edge stay above the
/// ZNCC threshold with a biased match). Measured 2.2× and 2.4×; held to 3× (README: the
/// stated σ_W understates these by about 2×).
const IMG_SIGMA_FACTOR_DEGRADED: f64 = 3.0;
/// Floor of the displacement tolerance: 1/50 px at 70 µm/px (the interpolation bias of a
/// B-spline DIC on a 5 px speckle, which σ does not describe).
const IMG_FLOOR_M: f64 = 1.4e-6;
/// 2-D DIC of the 20 px jump against the projected truth, px RMS: the IC-GN's random error
/// at 1 % noise on a 21 px subset is ≈ 0.01–0.02 px; 0.05 px leaves room and would catch a
/// wrong FFT-CC peak (an error of ≥ 1 px).
const IMG_JUMP_TOL_PX: f64 = 0.05;

struct ImgRun {
    exp: PathBuf,
    out: PathBuf,
    code: i32,
    stderr: String,
    _dir: tempfile::TempDir,
}

fn synth(name: &str, dir: &Path) -> PathBuf {
    let exp = dir.join("exp");
    let o = run(bin()
        .args(["--quiet", "synth"])
        .arg(case(name))
        .arg("-o")
        .arg(&exp));
    assert!(o.status.success(), "{name} synth: {}", stderr(&o));
    exp
}

/// synth, then `edit` the rendered experiment, then process it with the true calibration
/// (subset 21, step 2: a coarse grid keeps the case cheap).
fn process_case(name: &str, edit: impl FnOnce(&Path)) -> ImgRun {
    let dir = tempfile::tempdir().expect("tempdir");
    let exp = synth(name, dir.path());
    edit(&exp);
    let out = dir.path().join("out");
    let o = run(bin()
        .args(["--quiet", "process"])
        .arg(&exp)
        .arg("--calib")
        .arg(exp.join("truth").join("calib.json"))
        .args(["--step", "2", "--stereo-search", "24", "-o"])
        .arg(&out));
    ImgRun {
        exp,
        out,
        code: o.status.code().unwrap_or(-1),
        stderr: stderr(&o),
        _dir: dir,
    }
}

/// Every value of the written fields that is NaN must sit on a point-frame with a failure
/// status; returns the status array and its shape `[nt, ny, nx]`.
fn check_nan_has_status(out: &Path) -> (Vec<u8>, [usize; 3]) {
    let b = open_bundle(out.join("fields")).expect("fields");
    let st: Vec<f64> = b.read_f64("status").expect("status").into_iter().collect();
    let shape = b.info("status").expect("status").shape.clone();
    let shape = [shape[0], shape[1], shape[2]];
    for name in ["U", "V", "W", "Vx", "Vy", "Vz", "sigma_W", "sigma_Vz"] {
        let f: Vec<f64> = b.read_f64(name).expect(name).into_iter().collect();
        let bad = f
            .iter()
            .zip(&st)
            .filter(|(v, &s)| !v.is_finite() && s == 0.0)
            .count();
        assert_eq!(bad, 0, "{name}: {bad} non-finite values with status ok");
    }
    (st.iter().map(|&s| s as u8).collect(), shape)
}

/// Paths of the null (NaN when serialised) values of a JSON document.
fn nulls(v: &serde_json::Value, path: &str, out: &mut Vec<String>) {
    match v {
        serde_json::Value::Null => out.push(path.to_string()),
        serde_json::Value::Object(m) => {
            for (k, x) in m {
                nulls(x, &format!("{path}.{k}"), out);
            }
        }
        serde_json::Value::Array(a) => {
            for (i, x) in a.iter().enumerate() {
                nulls(x, &format!("{path}[{i}]"), out);
            }
        }
        _ => {}
    }
}

/// `process`'s summaries and profile carry no NaN: report.json and process.json have no
/// null (serde writes NaN as null), profile.csv only finite numbers.
fn check_summaries_finite(name: &str, out: &Path) {
    for f in ["report.json", "process.json"] {
        let mut bad = Vec::new();
        nulls(&json(&out.join(f)), "", &mut bad);
        assert!(bad.is_empty(), "{name}: {f} has null values at {bad:?}");
    }
    let profile = std::fs::read_to_string(out.join("profile.csv")).expect("profile.csv");
    for line in profile.lines().skip(1) {
        assert!(
            line.split(',')
                .all(|x| x.parse::<f64>().is_ok_and(f64::is_finite)),
            "{name}: profile.csv row {line}"
        );
    }
}

/// Error RMS (m, the worst of U, V, W) and its tolerance from the stated σ_W.
fn displacement_check(name: &str, r: &ImgRun) -> (f64, f64) {
    displacement_check_with(name, r, IMG_SIGMA_FACTOR)
}

fn displacement_check_with(name: &str, r: &ImgRun, factor: f64) -> (f64, f64) {
    assert_eq!(r.code, 0, "{name}: {}", r.stderr);
    let (st, _) = check_nan_has_status(&r.out);
    check_summaries_finite(name, &r.out);
    let (experiment, _) = Experiment::from_file(&case(name), false).expect("scene");
    let e = field_errors(&experiment, &r.exp, &r.out).expect("truth comparison");
    let b = open_bundle(r.out.join("fields")).expect("fields");
    let sw: Vec<f64> = b
        .read_f64("sigma_W")
        .expect("sigma_W")
        .into_iter()
        .collect();
    let ok: Vec<f64> = sw
        .iter()
        .zip(&st)
        .filter(|(_, &s)| s == 0)
        .map(|(&x, _)| x * x)
        .collect();
    let sigma = (ok.iter().sum::<f64>() / ok.len() as f64).sqrt();
    let worst = e.displacement_rms_m.iter().cloned().fold(0.0, f64::max);
    let tol = factor * sigma + IMG_FLOOR_M;
    let failed = st.iter().filter(|&&s| s != 0).count();
    eprintln!(
        "{name}: U, V, W RMS {:.2}, {:.2}, {:.2} µm (tolerance {:.2} µm = {factor}·σ_W {:.2} + floor); Vz plateau RMS {:.1} m/s; {} points; {failed} of {} point-frames failed",
        e.displacement_rms_m[0] * 1e6,
        e.displacement_rms_m[1] * 1e6,
        e.displacement_rms_m[2] * 1e6,
        tol * 1e6,
        sigma * 1e6,
        e.velocity[2].plateau_rms_mps,
        e.points,
        st.len()
    );
    assert!(e.points > 100, "{name}: only {} points", e.points);
    assert!(worst <= tol, "{name}: displacement RMS {worst} > {tol}");
    (worst, tol)
}

#[test]
fn imaging_reference_case() {
    displacement_check("img-reference", &process_case("img-reference", |_| {}));
}

#[test]
fn imaging_8_bit_saturated_speckles() {
    displacement_check(
        "img-saturation-8bit",
        &process_case("img-saturation-8bit", |_| {}),
    );
}

#[test]
fn imaging_low_and_high_noise() {
    let (lo, _) = displacement_check(
        "img-noise-0.2pct",
        &process_case("img-noise-0.2pct", |_| {}),
    );
    let (hi, _) = displacement_check("img-noise-5pct", &process_case("img-noise-5pct", |_| {}));
    // 25× the noise must show as a larger error (the comparison sees the noise at all).
    assert!(hi > 3.0 * lo, "5 % noise {hi} vs 0.2 % {lo}");
}

#[test]
fn imaging_2_px_and_12_px_speckles() {
    displacement_check("img-speckle-2px", &process_case("img-speckle-2px", |_| {}));
    displacement_check_with(
        "img-speckle-12px",
        &process_case("img-speckle-12px", |_| {}),
        IMG_SIGMA_FACTOR_DEGRADED,
    );
}

#[test]
fn imaging_low_contrast() {
    displacement_check(
        "img-low-contrast",
        &process_case("img-low-contrast", |_| {}),
    );
}

#[test]
fn imaging_strong_lens_distortion() {
    displacement_check(
        "img-lens-distortion",
        &process_case("img-lens-distortion", |_| {}),
    );
}

/// Side of the decorrelated patch and the first frame it appears in.
const PATCH_PX: usize = 30;
const PATCH_FIRST_FRAME: usize = 6;

#[test]
fn imaging_a_decorrelating_region_fails_with_a_status() {
    let name = "img-decorrelation";
    let r = process_case(name, |exp| {
        // Fresh texture (a seeded LCG, 5 px blocks of random grey) in the patch of both cameras.
        let mut state = 12345u64;
        for cam in ["cam0", "cam1"] {
            for k in PATCH_FIRST_FRAME..10 {
                let p = exp.join(format!("frames/{cam}/frame_{k:04}.tif"));
                let mut f = read_frame(&p).expect("frame");
                let full = ((1u32 << f.bit_depth) - 1) as f32;
                let (x0, y0) = ((f.width - PATCH_PX) / 2, (f.height - PATCH_PX) / 2);
                let mut blocks = [0f32; 36];
                for b in blocks.iter_mut() {
                    state = state
                        .wrapping_mul(6364136223846793005)
                        .wrapping_add(1442695040888963407);
                    *b = full * (0.15 + 0.7 * ((state >> 33) as f32 / (1u64 << 31) as f32));
                }
                for y in y0..y0 + PATCH_PX {
                    for x in x0..x0 + PATCH_PX {
                        f.data[y * f.width + x] = blocks[((y - y0) / 5) * 6 + (x - x0) / 5];
                    }
                }
                write_frame_tiff(&p, &f).expect("write frame");
            }
        }
    });
    displacement_check_with(name, &r, IMG_SIGMA_FACTOR_DEGRADED);
    let (st, [nt, ny, nx]) = check_nan_has_status(&r.out);
    let b = open_bundle(r.out.join("fields")).expect("fields");
    let px: Vec<f64> = b.read_f64("px").expect("px").into_iter().collect();
    let py: Vec<f64> = b.read_f64("py").expect("py").into_iter().collect();
    let (cx, cy) = (60.0, 40.0);
    let half = PATCH_PX as f64 / 2.0;
    let (mut inside, mut failed) = (0, 0);
    for k in PATCH_FIRST_FRAME..nt {
        for q in 0..nx * ny {
            if (px[q] - cx).abs() < half && (py[q] - cy).abs() < half {
                inside += 1;
                failed += usize::from(st[k * nx * ny + q] != 0);
            }
        }
    }
    eprintln!("{name}: {failed} of {inside} point-frames in the patch failed");
    assert!(inside > 0 && failed as f64 >= 0.9 * inside as f64);
}

fn mat3(v: &serde_json::Value) -> Matrix3<f64> {
    Matrix3::from_fn(|i, j| v[i][j].as_f64().expect("number"))
}

#[test]
fn imaging_a_20_px_jump_is_found_or_flagged() {
    let name = "img-jump-20px";
    let dir = tempfile::tempdir().expect("tempdir");
    let exp = synth(name, dir.path());
    let out = dir.path().join("dic.csv");
    let o = run(bin()
        .args(["--quiet", "correlate"])
        .arg(exp.join("frames/cam0/frame_0004.tif"))
        .arg(exp.join("frames/cam0/frame_0005.tif"))
        .args(["--step", "2", "--output"])
        .arg(&out));
    assert!(o.status.success(), "{}", stderr(&o));
    // Truth: the pixel's ray through the true cam0 meets the specimen plane z = 0, the point
    // moves by v (t5 − start) = 14 km/s · 0.1 µs, and projects again.
    let calib = CalibrationFile::load(&exp.join("truth/calib.json")).expect("calib");
    let cam = &calib.cameras[0];
    let rig = json(&exp.join("truth/rig.json"));
    let r = mat3(&rig["cameras"][0]["R"]);
    let tv = &rig["cameras"][0]["T"];
    let t = Vector3::from_fn(|i, _| tv[i].as_f64().expect("T"));
    let dt = 0.5e-6 - 0.4e-6;
    let disp = Vector3::new(14000.0, 0.0, 300.0) * dt;
    let text = std::fs::read_to_string(&out).expect("csv");
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().expect("header").split(',').collect();
    let col = |n: &str| header.iter().position(|h| *h == n).expect(n);
    let (ix, iy, iu, iv, ist) = (col("x"), col("y"), col("u"), col("v"), col("status"));
    let (mut e2, mut n, mut failed, mut total) = (0.0, 0usize, 0usize, 0usize);
    for line in lines {
        let f: Vec<&str> = line.split(',').collect();
        let num = |i: usize| f[i].parse::<f64>().unwrap_or(f64::NAN);
        total += 1;
        let (u, v) = (num(iu), num(iv));
        if f[ist] != "converged" && f[ist] != "0" {
            failed += 1;
            continue;
        }
        assert!(u.is_finite() && v.is_finite(), "NaN with status {}", f[ist]);
        let uv = Vector2::new(num(ix), num(iy));
        let ray = cam.ray(uv).expect("ray");
        let (rt_ray, rt_t) = (r.transpose() * ray, r.transpose() * t);
        let s = rt_t.z / rt_ray.z;
        let xs = r.transpose() * (ray * s - t) + disp;
        let p = cam.project(&(r * xs + t)).expect("projects");
        e2 += (u - (p.x - uv.x)).powi(2) + (v - (p.y - uv.y)).powi(2);
        n += 1;
    }
    let rms = (e2 / (2 * n) as f64).sqrt();
    eprintln!("{name}: {n} points tracked through the 20 px jump, RMS error {rms:.4} px; {failed} of {total} flagged");
    assert!(n > total / 2, "too few tracked");
    assert!(failed > 0, "points that leave the view must be flagged");
    assert!(rms < IMG_JUMP_TOL_PX, "RMS {rms} px");
}

// ---------------------------------------------------------------------------------------
// Calibration
// ---------------------------------------------------------------------------------------

fn calibrate(name: &str) -> (Output, tempfile::TempDir) {
    let dir = tempfile::tempdir().expect("tempdir");
    let exp = synth(name, dir.path());
    let o = run(bin()
        .args(["--quiet", "calibrate"])
        .arg(exp.join("calib"))
        .arg("--target")
        .arg(repo("calib/targets/grid-7x7-1mm.toml"))
        .arg("-o")
        .arg(dir.path().join("calib.json"))
        .arg("--fix-principal-point"));
    (o, dir)
}

#[test]
fn calibration_refuses_a_mirrored_camera() {
    let (o, _dir) = calibrate("calib-mirrored");
    assert_eq!(o.status.code(), Some(2));
    let e = stderr(&o);
    eprintln!("calib-mirrored: {}", e.trim());
    assert!(e.contains("mirrored") && e.contains("flip"), "{e}");
}

#[test]
fn calibration_of_a_fronto_parallel_set_is_refused_or_flagged() {
    let (o, dir) = calibrate("calib-fronto-parallel");
    let e = stderr(&o);
    if o.status.code() == Some(2) {
        assert!(e.contains("fronto-parallel"), "{e}");
        return;
    }
    let cal = json(&dir.path().join("calib.json"));
    let warnings: Vec<String> = cal["warnings"]
        .as_array()
        .expect("warnings")
        .iter()
        .map(|w| w.as_str().unwrap_or_default().to_string())
        .collect();
    assert!(
        warnings.iter().any(|w| w.contains("weak geometry")),
        "{warnings:?}"
    );
    // The stated focal-length uncertainty must cover the actual error (3σ).
    let truth = json(&dir.path().join("exp/truth/calib.json"));
    for c in 0..2 {
        let fx = cal["cameras"][c]["fx"].as_f64().expect("fx");
        let sd = cal["std"]["cameras"][c]["fx"].as_f64().expect("σ fx");
        let ft = truth["cameras"][c]["fx"].as_f64().expect("true fx");
        eprintln!("calib-fronto-parallel cam{c}: fx {fx:.0} ± {sd:.0} vs {ft:.0}");
        assert!((fx - ft).abs() < 3.0 * sd, "cam{c}: |{fx} − {ft}| > 3·{sd}");
    }
}

// ---------------------------------------------------------------------------------------
// Splines and metrics
// ---------------------------------------------------------------------------------------

/// Φ⁻¹(0.9): the 10 % and 90 % points of an erf rise lie ±Z90·s from its centre.
const Z90: f64 = 1.281_551_565_544_600_4;
/// The study's macroscale profile noise: the baseline scatter of examples/data's Al-GPC
/// record (7.6 m/s), rounded up.
const STUDY_NOISE_MPS: f64 = 8.0;
/// A stated standard error must cover the truth within this many of itself.
const SE_COVER: f64 = 3.0;

/// An erf rise of height `h` whose 10 % point is `t10` and 10–90 time `rise`.
fn erf_profile(t: &[f64], h: f64, t10: f64, rise: f64) -> Vec<f64> {
    let s = rise / (2.0 * Z90);
    let tm = t10 + Z90 * s;
    t.iter()
        .map(|&x| 0.5 * h * (1.0 + erf((x - tm) / (s * std::f64::consts::SQRT_2))))
        .collect()
}

/// erf by Abramowitz & Stegun 7.1.26 (|error| < 1.5e-7).
fn erf(x: f64) -> f64 {
    let s = x.signum();
    let x = x.abs();
    let t = 1.0 / (1.0 + 0.327_591_1 * x);
    let y = 1.0
        - (((((1.061_405_429 * t - 1.453_152_027) * t) + 1.421_413_741) * t - 0.284_496_736) * t
            + 0.254_829_592)
            * t
            * (-x * x).exp();
    s * y
}

/// Seeded N(0, σ) noise (an LCG and Box–Muller).
fn add_noise(u: &[f64], sigma: f64, seed: u64) -> Vec<f64> {
    let mut s = seed;
    let mut uni = || {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((s >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    };
    u.iter()
        .map(|&x| {
            let (a, b) = (uni(), uni());
            x + sigma * (-2.0 * a.ln()).sqrt() * (2.0 * std::f64::consts::PI * b).cos()
        })
        .collect()
}

/// `shockdic metrics --json` of a profile written to a temporary CSV.
fn metrics(t: &[f64], u: &[f64]) -> (Output, serde_json::Value) {
    let dir = tempfile::tempdir().expect("tempdir");
    let p = dir.path().join("profile.csv");
    let mut text = String::from("t,ufs\n");
    for (a, b) in t.iter().zip(u) {
        text.push_str(&format!("{a:e},{b:e}\n"));
    }
    std::fs::write(&p, text).expect("write");
    let o = run(bin().arg("metrics").arg(&p).args([
        "--thickness",
        "6.89e-3",
        "--rho0",
        "1500",
        "--json",
    ]));
    let v = if o.status.success() {
        serde_json::from_slice(&o.stdout).expect("json")
    } else {
        serde_json::Value::Null
    };
    (o, v)
}

fn num(v: &serde_json::Value, k: &str) -> f64 {
    v.pointer(k).and_then(|x| x.as_f64()).unwrap_or(f64::NAN)
}

fn times(n: usize, dt: f64) -> Vec<f64> {
    (0..n).map(|k| k as f64 * dt).collect()
}

#[test]
fn metrics_rise_within_one_frame_interval_is_covered_by_its_uncertainty() {
    // A 20 ns rise sampled every 100 ns (the study's HPV-X2 interval): at most one sample on
    // the rise.
    let (h, t10, rise) = (500.0, 1.23e-6, 20e-9);
    let t = times(40, 100e-9);
    let (o, m) = metrics(&t, &erf_profile(&t, h, t10, rise));
    assert!(o.status.success(), "{}", stderr(&o));
    let (r, se) = (num(&m, "/rise_time_s"), num(&m, "/rise_time_se_s"));
    let resolved = m["rise_resolved"].as_bool().expect("rise_resolved");
    eprintln!(
        "rise within one frame: {:.1} ± {:.1} ns (truth {:.0} ns), rise_resolved = {resolved}; arrival {:.1} ns (truth {:.1})",
        r * 1e9,
        se * 1e9,
        rise * 1e9,
        num(&m, "/arrival_time_s") * 1e9,
        t10 * 1e9
    );
    assert!(r.is_finite() && se.is_finite());
    // Flagged unresolved, and then the reported rise is an upper bound of the true one.
    assert!(
        !resolved,
        "a 20 ns rise at 100 ns sampling claimed resolved"
    );
    assert!(r >= rise, "upper bound {r} below the true rise {rise}");
    assert!(r <= 100e-9, "more than one interval: {r}");
    // The table says so too.
    let dir = tempfile::tempdir().expect("tempdir");
    let p = dir.path().join("step.csv");
    let mut text = String::from("t,ufs\n");
    for (a, b) in t.iter().zip(erf_profile(&t, h, t10, rise)) {
        text.push_str(&format!("{a:e},{b:e}\n"));
    }
    std::fs::write(&p, text).expect("write");
    let o = run(bin()
        .arg("metrics")
        .arg(&p)
        .args(["--thickness", "6.89e-3", "--rho0", "1500"]));
    let table = String::from_utf8_lossy(&o.stdout);
    assert!(
        table.contains("rise resolved") && table.contains("upper bound"),
        "{table}"
    );
    assert!((num(&m, "/hugoniot_ufs_mps") - h).abs() < 0.005 * h);
}

#[test]
fn metrics_ten_times_the_study_noise_widens_the_uncertainty_and_covers_truth() {
    // Al-GPC-like: 746 m/s, 600 ns rise, 128 samples at 100 ns.
    let (h, t10, rise) = (746.0, 3e-6, 600e-9);
    let t = times(128, 100e-9);
    let clean = erf_profile(&t, h, t10, rise);
    let (_, study) = metrics(&t, &add_noise(&clean, STUDY_NOISE_MPS, 1));
    let (o, m) = metrics(&t, &add_noise(&clean, 10.0 * STUDY_NOISE_MPS, 1));
    assert!(o.status.success(), "{}", stderr(&o));
    for (key, se_key, truth) in [
        ("/hugoniot_ufs_mps", "/plateau/mean_se_mps", h),
        ("/arrival_time_s", "/arrival_time_se_s", t10),
        ("/rise_time_s", "/rise_time_se_s", rise),
    ] {
        let (v, se, se_study) = (num(&m, key), num(&m, se_key), num(&study, se_key));
        eprintln!("10× noise {key}: {v:.4e} ± {se:.2e} (truth {truth:.4e}; at the study's noise ± {se_study:.2e})");
        assert!(
            (v - truth).abs() <= SE_COVER * se,
            "{key}: {v} ± {se} vs {truth}"
        );
        assert!(
            se > 3.0 * se_study,
            "{key}: σ {se} not larger than {se_study}"
        );
    }
}

#[test]
fn metrics_without_a_plateau_exit_2_with_the_message() {
    let t = times(100, 100e-9);
    let ramp: Vec<f64> = t.iter().map(|&x| 1e8 * x).collect();
    let (o, _) = metrics(&t, &ramp);
    assert_eq!(o.status.code(), Some(2));
    let e = stderr(&o);
    eprintln!("no plateau: {}", e.trim());
    assert!(
        e.contains("never reaches a plateau") && e.contains("profile.csv"),
        "{e}"
    );
}

#[test]
fn metrics_early_release_keeps_the_short_plateau() {
    // A 300 ns rise to 500 m/s at 1.5 µs, a plateau of ≈ 400 ns (8 samples at 50 ns), then a
    // release to 40 %: the plateau is shorter than the default window (20 % of the record
    // after the rise, 26 samples).
    let (h, t10, rise, t_rel) = (500.0, 1.5e-6, 300e-9, 2.2e-6);
    let t = times(160, 50e-9);
    let u: Vec<f64> = erf_profile(&t, h, t10, rise)
        .iter()
        .zip(&t)
        .map(|(&u, &x)| {
            if x > t_rel {
                u * (0.4 + 0.6 * (-(x - t_rel) / 0.3e-6).exp())
            } else {
                u
            }
        })
        .collect();
    let (o, m) = metrics(&t, &add_noise(&u, 2.0, 5));
    assert!(o.status.success(), "{}", stderr(&o));
    let (ufs, end) = (num(&m, "/hugoniot_ufs_mps"), num(&m, "/plateau/end_s"));
    eprintln!(
        "early release: ufs {ufs:.1} (truth {h}), plateau {:.0}–{:.0} ns (release at {:.0} ns)",
        num(&m, "/plateau/start_s") * 1e9,
        end * 1e9,
        t_rel * 1e9
    );
    assert!((ufs - h).abs() < 0.01 * h, "ufs {ufs}");
    assert!(
        end <= t_rel + 100e-9,
        "plateau runs into the release: {end}"
    );
    let rt = num(&m, "/rise_time_s");
    assert!((rt - rise).abs() < 0.15 * rise, "rise {rt}");
}
