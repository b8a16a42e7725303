//! `shockdic process` end to end on a rendered experiment with known truth: `synth` renders
//! `synthetic/small-plane-wave.toml`, `calibrate` calibrates its dot-grid views, `process`
//! reduces its frame stacks; every number is compared with the renderer's motion evaluated
//! at the material point each DIC point tracks.
use std::path::{Path, PathBuf};
use std::process::Command;

use assert_cmd::prelude::*;
use predicates::prelude::*;
use shockdic::io::bundle::open_bundle;
use shockdic::synthetic::experiment::Experiment;
use shockdic::synthetic::validate::compare;

fn repo(p: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(p)
}

fn bin() -> Command {
    Command::cargo_bin("shockdic").unwrap()
}

/// `shockdic synth SCENE -o DIR` through the binary.
fn synth(scene: &Path, dir: &Path) {
    bin()
        .args(["--quiet", "synth"])
        .arg(scene)
        .arg("-o")
        .arg(dir)
        .assert()
        .success();
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// Plateau ufs within 2 % of the truth (issue 7's goal).
const PLATEAU_REL_TOL: f64 = 0.02;
/// 10–90 rise time within 10 % of the truth (issue 7's goal).
const RISE_REL_TOL: f64 = 0.10;
/// Arrival (10 % crossing) within 30 ns of the truth (issue 7's goal).
const ARRIVAL_TOL_S: f64 = 30e-9;
/// Per-point Vz RMS error on the plateau (issue 7's goal; the study's workflow: 45 m/s).
const VZ_RMS_TOL_MPS: f64 = 30.0;
/// Per-point in-plane velocity RMS error on the plateau (issue 7's goal).
const VXY_RMS_TOL_MPS: f64 = 8.0;
/// The propagated σ(Vz) must describe the actual scatter at rest to within a factor 2
/// (first-order propagation of the IC-GN residual σ; neighbouring subsets are correlated).
const SIGMA_RATIO_RANGE: (f64, f64) = (0.5, 2.0);

#[test]
fn synth_calibrate_process_recovers_the_rendered_shock() {
    let dir = tempfile::tempdir().unwrap();
    let exp = dir.path().join("exp");
    let scene = repo("synthetic/small-plane-wave.toml");
    synth(&scene, &exp);
    let calib = exp.join("calib.json");
    // A 1.7° field of view cannot determine the principal point: fix it at the centre.
    bin()
        .args(["--quiet", "calibrate"])
        .arg(exp.join("calib"))
        .arg("--target")
        .arg(repo("calib/targets/grid-7x7-1mm.toml"))
        .arg("-o")
        .arg(&calib)
        .arg("--fix-principal-point")
        .assert()
        .success()
        // The README tutorial's calibration (12 views up to 35°): no weak-geometry warning.
        .stderr(predicate::str::contains("warning").not());
    let c = json(&calib);
    assert_eq!(c["warnings"], serde_json::json!([]), "{}", c["warnings"]);
    let out = dir.path().join("out");
    bin()
        .arg("process")
        .arg(&exp)
        .arg("--calib")
        .arg(&calib)
        .arg("-o")
        .arg(&out)
        .assert()
        .success()
        .stderr(predicate::str::contains("process: correlation"))
        .stderr(predicate::str::contains("process: velocity"));

    // The fixed output layout.
    for f in [
        "profile.csv",
        "report.json",
        "process.json",
        "fields/manifest.json",
    ] {
        assert!(out.join(f).exists(), "{f} missing");
    }
    let profile = std::fs::read_to_string(out.join("profile.csv")).unwrap();
    assert!(profile.starts_with("t,ufs"), "{}", &profile[..40]);
    // report.json has exactly the keys of `shockdic metrics --json` on the same profile.
    let report = json(&out.join("report.json"));
    let m = bin()
        .arg("metrics")
        .arg(out.join("profile.csv"))
        .args(["--thickness", "6.89e-3", "--rho0", "1186", "--json"])
        .output()
        .unwrap();
    assert!(m.status.success());
    let direct: serde_json::Value = serde_json::from_slice(&m.stdout).unwrap();
    let keys = |v: &serde_json::Value| {
        let mut k: Vec<String> = v.as_object().unwrap().keys().cloned().collect();
        k.sort();
        k
    };
    assert_eq!(keys(&report), keys(&direct));
    assert_eq!(report["rise_time_s"], direct["rise_time_s"]);
    // Issue 19, case 2: the README example's Us agrees with the Hugoniot its experiment.toml
    // states (it gave 5,850 m/s against 3,160 m/s before its arrival was derived from it).
    // 3 %: the scenes are held to that (tests/guards.rs).
    let info = shockdic::pipeline::ExperimentInfo::load(&exp).unwrap();
    let (us, up) = (
        report["shock_velocity_mps"].as_f64().unwrap(),
        report["up_mps"].as_f64().unwrap(),
    );
    let hugoniot = info.c0.unwrap() + info.s.unwrap() * up;
    eprintln!(
        "README example: Us {us:.0} m/s at up {up:.0} m/s; stated Hugoniot {hugoniot:.0} m/s"
    );
    assert!((us / hugoniot - 1.0).abs() < 0.03, "Us {us} vs {hugoniot}");

    let b = open_bundle(out.join("fields")).unwrap();
    let t = b.read_f64("t").unwrap();
    let nt = t.len();
    let xs = b.read_f64("x").unwrap();
    let (ny, nx) = (xs.shape()[0], xs.shape()[1]);
    for name in [
        "U", "V", "W", "Vx", "Vy", "Vz", "sigma_W", "sigma_Vz", "status",
    ] {
        assert_eq!(b.info(name).unwrap().shape, vec![nt, ny, nx], "{name}");
    }
    assert_eq!(b.unit("Vz").unwrap(), "m/s");
    // Issue 19, case 7: process.json's `grid` is [nx, ny] (columns first) and the arrays
    // are [ny, nx]; at a point-frame whose status is not ok, W and Vz are NaN (as the README
    // says: no bridged values), and at an ok one they are finite.
    let pj = json(&out.join("process.json"));
    assert_eq!(pj["grid"], serde_json::json!([nx, ny]));
    let (st, w, vz) = (
        b.read_f64("status").unwrap(),
        b.read_f64("W").unwrap(),
        b.read_f64("Vz").unwrap(),
    );
    for ((s, w), v) in st.iter().zip(w.iter()).zip(vz.iter()) {
        if *s == 0.0 {
            assert!(w.is_finite() && v.is_finite());
        } else {
            assert!(v.is_nan(), "status {s}, Vz {v}");
        }
    }

    let (experiment, _) = Experiment::from_file(&scene, false).unwrap();
    let cfg = shockdic::metrics::MetricsConfig::new(6.89e-3, 1186.0);
    let e = compare(&experiment, &exp, &out, 5e-3, &cfg).unwrap();
    eprintln!(
        "per-point errors: Vz plateau RMS {:.2} m/s ({} samples), filtered {:.2} m/s, in-plane \
         {:.2} m/s, W RMS {:.3} µm; σ(Vz) predicted/actual at rest {:.2}",
        e.vz_plateau_rms_mps,
        e.plateau_samples,
        e.vz_filtered_plateau_rms_mps,
        e.vxy_plateau_rms_mps,
        e.w_rms_m * 1e6,
        e.sigma_vz_ratio_at_rest
    );
    assert!(e.points > 5000 && e.plateau_samples > 1000);
    assert!(e.vz_plateau_rms_mps < VZ_RMS_TOL_MPS);
    assert!(e.vxy_plateau_rms_mps < VXY_RMS_TOL_MPS);
    let r = e.sigma_vz_ratio_at_rest;
    assert!(
        r > SIGMA_RATIO_RANGE.0 && r < SIGMA_RATIO_RANGE.1,
        "σ ratio {r}"
    );

    // Shock metrics against those of the true mean velocity over the same window.
    let (m, tm) = (&e.measured_metrics, &e.truth_metrics);
    eprintln!(
        "profile: plateau {:.1} (truth {:.1}) m/s, rise {:.1} (truth {:.1}) ns, arrival {:.1} \
         (truth {:.1}) ns",
        m.hugoniot_ufs_mps,
        tm.hugoniot_ufs_mps,
        m.rise_time_s * 1e9,
        tm.rise_time_s * 1e9,
        m.arrival_time_s * 1e9,
        tm.arrival_time_s * 1e9
    );
    assert!((m.hugoniot_ufs_mps / tm.hugoniot_ufs_mps - 1.0).abs() < PLATEAU_REL_TOL);
    assert!((m.rise_time_s / tm.rise_time_s - 1.0).abs() < RISE_REL_TOL);
    assert!((m.arrival_time_s - tm.arrival_time_s).abs() < ARRIVAL_TOL_S);
}

/// A tiny two-camera experiment (64×48 px, 12 frames) whose wave arrives at `arrival_s`.
fn tiny_experiment(dir: &Path, arrival_s: f64) -> PathBuf {
    tiny_experiment_frames(dir, arrival_s, 12)
}

fn tiny_experiment_frames(dir: &Path, arrival_s: f64, frames: usize) -> PathBuf {
    let scene = dir.join("tiny.toml");
    // The thickness at which PMMA's Hugoniot (2600 + 1.5 up, up = 250 m/s) gives this
    // arrival, so the metrics' plausibility guards see a consistent experiment.
    let thickness_m = arrival_s * (2600.0 + 1.5 * 250.0);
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
count = {frames}
interval_s = 100e-9
first_frame_time_s = 0.0
[target]
material = "PMMA"
thickness_m = {thickness_m}
[motion]
source = "plane_wave"
plateau_mps = 500.0
arrival_time_s = {arrival_s}
rise_time_s = 200e-9
"#
        ),
    )
    .unwrap();
    let exp = dir.join("exp");
    synth(&scene, &exp);
    exp
}

fn process_tiny(exp: &Path, out: &Path) -> assert_cmd::assert::Assert {
    bin()
        .args(["--quiet", "process"])
        .arg(exp)
        .arg("--calib")
        .arg(exp.join("truth/calib.json"))
        .arg("-o")
        .arg(out)
        .args(["--subset", "11", "--window-m", "0.01"])
        .assert()
}

#[test]
fn bad_experiment_folders_are_refused_with_the_file_named() {
    let dir = tempfile::tempdir().unwrap();
    let exp = tiny_experiment(dir.path(), 5e-6);
    let out = dir.path().join("out");
    let toml = exp.join("experiment.toml");
    let original = std::fs::read_to_string(&toml).unwrap();

    // A wave that never arrives: fields and profile are written, the metrics refuse.
    process_tiny(&exp, &out)
        .code(2)
        .stderr(predicate::str::contains("profile.csv"))
        .stderr(predicate::str::contains("never"));
    assert!(out.join("profile.csv").exists());

    // Frame times that do not increase.
    let edit = |key: &str, line: Option<&str>| -> String {
        original
            .lines()
            .filter_map(|l| {
                if l.starts_with(key) {
                    line.map(|x| format!("{x}\n"))
                } else {
                    Some(format!("{l}\n"))
                }
            })
            .collect()
    };
    std::fs::write(
        &toml,
        edit("frame_interval_s", Some("frame_interval_s = -1e-7")),
    )
    .unwrap();
    process_tiny(&exp, &out)
        .code(2)
        .stderr(predicate::str::contains("experiment.toml"))
        .stderr(predicate::str::contains("increase"));

    // No thickness anywhere.
    std::fs::write(&toml, edit("thickness_m", None)).unwrap();
    process_tiny(&exp, &out)
        .code(2)
        .stderr(predicate::str::contains("thickness"));
    std::fs::write(&toml, &original).unwrap();

    // A calibration of other cameras.
    let c = std::fs::read_to_string(exp.join("truth/calib.json")).unwrap();
    let wrong = dir.path().join("wrong.json");
    std::fs::write(&wrong, c.replace("\"width\": 64", "\"width\": 640")).unwrap();
    bin()
        .args(["--quiet", "process"])
        .arg(&exp)
        .arg("--calib")
        .arg(&wrong)
        .assert()
        .code(2)
        .stderr(predicate::str::contains("wrong.json"));

    // A frame missing from the middle of cam1's stack.
    let cam1 = exp.join("frames/cam1");
    std::fs::rename(cam1.join("frame_0003.tif"), dir.path().join("f3.tif")).unwrap();
    process_tiny(&exp, &out)
        .code(2)
        .stderr(predicate::str::contains("frame_0004.tif"))
        .stderr(predicate::str::contains("missing"));
    // … or from its end: the cameras' counts differ.
    std::fs::rename(dir.path().join("f3.tif"), cam1.join("frame_0003.tif")).unwrap();
    std::fs::remove_file(cam1.join("frame_0011.tif")).unwrap();
    process_tiny(&exp, &out)
        .code(2)
        .stderr(predicate::str::contains("same frame count"));
    // Both stacks one short: experiment.toml's frame_count disagrees.
    std::fs::remove_file(exp.join("frames/cam0/frame_0011.tif")).unwrap();
    process_tiny(&exp, &out)
        .code(2)
        .stderr(predicate::str::contains("frame_count"));
}

/// Plateau frames: the erf of `synthetic/small-beads.toml` (arrival 0.6 µs, rise 200 ns)
/// is within 1e-3 of its plateau everywhere after this time.
const BEADS_PLATEAU_FROM_S: f64 = 1.0e-6;
/// Half-width of the edge band compared, grid points: the filters' radius (5), so the band
/// holds every point whose window straddles a footprint's edge.
const EDGE: usize = 5;
/// The non-local filter must keep at least 2 % more of the DIC's edge contrast than the
/// Gaussian (measured: 98.3 % against 94.7 %; the edge band mean is over ~4·10⁴ point-frames
/// of ~10 m/s noise, so ~0.05 m/s of statistical scatter on a ~58 m/s contrast).
const CONTRAST_MARGIN: f64 = 0.02;

#[test]
fn the_non_local_filter_keeps_a_rendered_bead_contrast_better_than_a_gaussian() {
    use shockdic::filter::gaussian_filter;
    use shockdic::synthetic::validate::truth_at_points;
    let dir = tempfile::tempdir().unwrap();
    let exp = dir.path().join("exp");
    let scene = repo("synthetic/small-beads.toml");
    synth(&scene, &exp);
    let out = dir.path().join("out");
    // The true calibration: this test is about the filter, not the calibration.
    bin()
        .args(["--quiet", "process"])
        .arg(&exp)
        .arg("--calib")
        .arg(exp.join("truth/calib.json"))
        .arg("-o")
        .arg(&out)
        .args(["--subset", "17", "--filter-radius", "5"])
        .assert()
        .success();
    let (experiment, _) = Experiment::from_file(&scene, false).unwrap();
    let truth = truth_at_points(&experiment, &exp, &out).unwrap();
    let [nt, ny, nx] = truth.shape;
    let np = nx * ny;
    let b = open_bundle(out.join("fields")).unwrap();
    let t = b.read_f64("t").unwrap();
    let vz: Vec<f64> = b.read_f64("Vz").unwrap().into_iter().collect();
    let nlm: Vec<f64> = b.read_f64("Vz_filtered").unwrap().into_iter().collect();
    let (h, dh) = (500.0, 150.0);
    // [raw, non-local, Gaussian]: squared error sums at edges, and the means inside and
    // outside the footprints next to an edge.
    let mut e2 = [0.0f64; 3];
    let mut all2 = [0.0f64; 3];
    let mut n_all = 0usize;
    let mut inside = [0.0f64; 4];
    let mut outside = [0.0f64; 4];
    let (mut n_edge, mut n_in, mut n_out) = (0usize, 0usize, 0usize);
    for k in (0..nt).filter(|&k| t[k] >= BEADS_PLATEAU_FROM_S) {
        let r = k * np..(k + 1) * np;
        let valid = &truth.valid;
        let gauss = gaussian_filter(nx, ny, &vz[r.clone()], valid, 5).unwrap();
        let bead = |q: usize| (truth.velocity_mps[2][k * np + q] - h) / dh;
        for j in EDGE..ny - EDGE {
            for i in EDGE..nx - EDGE {
                let q = j * nx + i;
                if !valid[q] {
                    continue;
                }
                let truth_v = truth.velocity_mps[2][k * np + q];
                let m = [vz[k * np + q], nlm[k * np + q], gauss[q], truth_v];
                for c in 0..3 {
                    all2[c] += (m[c] - truth_v).powi(2);
                }
                n_all += 1;
                // An edge point: both sides of a footprint within EDGE points.
                let (mut lo, mut hi) = (false, false);
                for jj in j - EDGE..=j + EDGE {
                    for ii in i - EDGE..=i + EDGE {
                        let bq = bead(jj * nx + ii);
                        lo |= bq < 0.02;
                        hi |= bq > 0.98;
                    }
                }
                if !(lo && hi) {
                    continue;
                }
                for c in 0..3 {
                    e2[c] += (m[c] - truth_v).powi(2);
                }
                n_edge += 1;
                if bead(q) > 0.98 {
                    (0..4).for_each(|c| inside[c] += m[c]);
                    n_in += 1;
                } else if bead(q) < 0.02 {
                    (0..4).for_each(|c| outside[c] += m[c]);
                    n_out += 1;
                }
            }
        }
    }
    assert!(
        n_edge > 2000 && n_in > 500 && n_out > 500,
        "{n_edge} {n_in} {n_out}"
    );
    let rms: Vec<f64> = e2.iter().map(|e| (e / n_edge as f64).sqrt()).collect();
    let rms_all: Vec<f64> = all2.iter().map(|e| (e / n_all as f64).sqrt()).collect();
    let contrast: Vec<f64> = (0..4)
        .map(|c| inside[c] / n_in as f64 - outside[c] / n_out as f64)
        .collect();
    eprintln!(
        "plateau, all points: RMS error raw {:.1}, non-local {:.1}, Gaussian {:.1} m/s; bead \
         edges ({n_edge} point-frames): RMS error raw {:.1}, non-local {:.1}, Gaussian {:.1} m/s; \
         contrast across the edges raw {:.1}, non-local {:.1}, Gaussian {:.1}, truth {:.1} m/s",
        rms_all[0],
        rms_all[1],
        rms_all[2],
        rms[0],
        rms[1],
        rms[2],
        contrast[0],
        contrast[1],
        contrast[2],
        contrast[3]
    );
    // The comparison the issue asks for: of the contrast the DIC delivers, the non-local
    // filter keeps more than a Gaussian of the same radius. (The DIC's own subset already
    // blurs the edges, which dominates the error there: see the README.)
    assert!(
        contrast[1] / contrast[0] > contrast[2] / contrast[0] + CONTRAST_MARGIN,
        "contrast {contrast:?}"
    );
    // And it removes noise: less error than the raw field over the plateau.
    assert!(rms_all[1] < rms_all[0], "plateau RMS {rms_all:?}");
}

#[cfg(feature = "hdf5")]
#[test]
fn process_writes_an_h5_bundle_with_the_same_fields() {
    let dir = tempfile::tempdir().unwrap();
    let exp = tiny_experiment_frames(dir.path(), 0.4e-6, 24);
    let out = dir.path().join("out");
    bin()
        .args(["--quiet", "process"])
        .arg(&exp)
        .arg("--calib")
        .arg(exp.join("truth/calib.json"))
        .arg("-o")
        .arg(&out)
        .args(["--subset", "11", "--window-m", "0.01", "--format", "h5"])
        .assert()
        .success();
    let b = open_bundle(out.join("fields.h5")).unwrap();
    let nt = b.read_f64("t").unwrap().len();
    assert_eq!(nt, 24);
    for name in ["U", "W", "Vz", "Vz_filtered", "sigma_Vz", "status"] {
        assert_eq!(b.info(name).unwrap().shape[0], nt, "{name}");
    }
    assert_eq!(b.unit("W").unwrap(), "m");
}

#[test]
fn velocity_smoothing_choices_run_and_bad_ones_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let exp = tiny_experiment_frames(dir.path(), 0.4e-6, 24);
    let run = |out: &str, extra: &[&str]| {
        let mut c = bin();
        c.args(["--quiet", "process"])
            .arg(&exp)
            .arg("--calib")
            .arg(exp.join("truth/calib.json"))
            .arg("-o")
            .arg(dir.path().join(out))
            .args(["--subset", "11", "--window-m", "0.01"])
            .args(extra);
        c.assert()
    };
    let plateau = |out: &str| {
        json(&dir.path().join(out).join("report.json"))["hugoniot_ufs_mps"]
            .as_f64()
            .unwrap()
    };
    run("gcv", &[]).success();
    run("unc", &["--smoothing", "uncertainty"]).success();
    // λ = 1e-22 m²·s³: between interpolation and a straight line for 24 frames at 100 ns.
    run("fixed", &["--smoothing", "fixed", "--lambda", "1e-22"]).success();
    // The tiny scene's wave rises to 500 m/s; every smoothing choice must find it (the tiny
    // 64×48 frames at 11 px subsets give a few % of noise on the window mean).
    for out in ["gcv", "unc", "fixed"] {
        let p = plateau(out);
        assert!((p / 500.0 - 1.0).abs() < 0.05, "{out}: plateau {p}");
    }
    run("bad", &["--smoothing", "fixed"])
        .code(2)
        .stderr(predicate::str::contains("--lambda"));
    run("bad", &["--smoothing", "spline"])
        .code(2)
        .stderr(predicate::str::contains(
            "expected gcv, uncertainty or fixed",
        ));
}
