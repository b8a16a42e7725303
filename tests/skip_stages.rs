//! Each command runs only the stages its input asks for and says which it skipped (issue 16,
//! "Leave out what a scene does not need"), through the real binary:
//! - `synth` without `[calibration]`, with an analytic `[motion]`, with a homogeneous target;
//! - `process` of a single-camera experiment: 2-D DIC against the rendered motion;
//! - `process --macro-only` against a full `process` of the same experiment;
//! - `report` of a 2-D, a `--macro-only` and a Vx-less folder.
use std::path::{Path, PathBuf};
use std::process::Command;

use assert_cmd::prelude::*;
use shockdic::io::bundle::open_bundle;
use shockdic::synthetic::experiment::Experiment;

fn bin() -> Command {
    Command::cargo_bin("shockdic").unwrap()
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

fn synth(scene: &Path, out: &Path) -> String {
    let o = bin()
        .arg("synth")
        .arg(scene)
        .arg("-o")
        .arg(out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn stages(v: &serde_json::Value) -> Vec<String> {
    v["skipped"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| {
            assert!(!s["reason"].as_str().unwrap().is_empty());
            s["stage"].as_str().unwrap().to_owned()
        })
        .collect()
}

fn figures(v: &serde_json::Value) -> Vec<String> {
    v["skipped_figures"]
        .as_array()
        .map(|l| {
            l.iter()
                .map(|s| s["figure"].as_str().unwrap().to_owned())
                .collect()
        })
        .unwrap_or_default()
}

fn pngs(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

const SOLVER_SECTIONS: &str = r#"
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
"#;

const SMALL_CAMERA: &str = r#"
[cameras]
count = 1
width_px = 48
height_px = 32
stereo_angle_deg = 0.0
supersample = 2
[frames]
count = 12
interval_s = 100e-9
"#;

#[test]
fn synth_leaves_out_calibration_solver_and_microstructure_and_says_so() {
    let dir = tempfile::tempdir().unwrap();
    // The solver's sections are there, but the motion is analytic: no solver run.
    let analytic = format!(
        "{SOLVER_SECTIONS}{SMALL_CAMERA}[motion]\nsource = \"rigid\"\nvelocity_mps = [100.0, 0.0, 0.0]\n"
    );
    let p = write(dir.path(), "analytic.toml", &analytic);
    let out = dir.path().join("analytic");
    let err = synth(&p, &out);
    let s = json(&out.join("synth.json"));
    assert_eq!(s["solver"], false);
    assert_eq!(s["calibration_views"], 0);
    assert_eq!(
        stages(&s),
        ["calibration_views", "solver", "microstructure"],
        "{s}"
    );
    assert!(!out.join("calib").exists());
    assert!(!out.join("free_surface.npy").exists());
    for st in ["calibration_views", "solver", "microstructure"] {
        assert!(err.contains(&format!("synth: skipped {st}:")), "{err}");
    }
    // Truth: the rigid translation, not the solver's free surface (1 frame = 100 ns).
    let u = open_bundle(out.join("truth/fields"))
        .unwrap()
        .read_f64("U")
        .unwrap();
    assert!((u[[3, 2, 2]] - 100.0 * 300e-9).abs() < 1e-12);

    // The solver's motion on a homogeneous target: the solver runs, no microstructure.
    let solver = format!("{SOLVER_SECTIONS}{SMALL_CAMERA}[motion]\nsource = \"solver\"\n");
    let p = write(dir.path(), "solver.toml", &solver);
    let out = dir.path().join("solver");
    synth(&p, &out);
    let s = json(&out.join("synth.json"));
    assert_eq!(s["solver"], true);
    assert_eq!(stages(&s), ["calibration_views", "microstructure"], "{s}");
    assert!(s["skipped"][1]["reason"]
        .as_str()
        .unwrap()
        .contains("no inclusions"));

    // --quiet says nothing, the list is still written.
    let o = bin()
        .args(["--quiet", "synth"])
        .arg(&p)
        .arg("-o")
        .arg(dir.path().join("quiet"))
        .output()
        .unwrap();
    assert!(o.status.success());
    assert!(
        o.stderr.is_empty(),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert_eq!(
        stages(&json(&dir.path().join("quiet/synth.json"))),
        ["calibration_views", "microstructure"]
    );
}

/// A single fronto-parallel camera (no `[calibration]`) at 70 µm/px, 1 % noise.
fn planar_scene(motion: &str) -> String {
    format!(
        r#"
[cameras]
count = 1
width_px = 128
height_px = 96
scale_m_per_px = 70e-6
stereo_angle_deg = 0.0
noise_rel = 0.01
supersample = 3
[speckle]
size_px = 5.0
density = 0.03
seed = 4
[frames]
count = 12
interval_s = 100e-9
[motion]
{motion}
"#
    )
}

const SCALE_M_PER_PX: f64 = 70e-6;
/// Per-point U, V RMS error, px: the random error of 21 px subsets on 5 px speckles at 1 %
/// noise is ≈ 0.01–0.02 px (σ_u ≈ √2·σ_n / (√N·|∇I|), Pan et al. 2008), the cubic B-spline's
/// interpolation bias ≤ 0.01 px, and an affine subset's bias on a sinusoid of amplitude A and
/// wavenumber k is ≈ A·k²·h²/6 (h the half-subset): 0.016 px for A = 2 px, λ = 286 px
/// (the sinusoid reaches 2 px at the last frame)
/// (a 6 mm wavelength measured 0.09 px, as this predicts); 0.05 px leaves a factor ≈ 1.2 over
/// their sum.
const UV_RMS_TOL_PX: f64 = 0.05;
/// Per-point Vx, Vy RMS error, m/s: no worse than a finite difference of two frames with the
/// displacement tolerance each, √2 · 0.05 px · 70 µm/px / 100 ns ≈ 50 m/s, divided by the ≈ 5×
/// gain of a spline over 12 frames of a smooth motion.
const VXY_RMS_TOL_MPS: f64 = 10.0;

/// RMS over valid point-frames (k ≥ 1) of measured − truth for U, V, Vx, Vy, in px and m/s.
fn planar_errors(scene: &Path, proc_dir: &Path) -> ([f64; 2], [f64; 2], usize) {
    let (exp, _) = Experiment::from_file(scene, false).unwrap();
    let b = open_bundle(proc_dir.join("fields")).unwrap();
    for absent in ["W", "Vz", "Vz_filtered", "sigma_W"] {
        assert!(b.info(absent).is_err(), "{absent} must not be written");
    }
    let x = b.read_f64("x").unwrap();
    let y = b.read_f64("y").unwrap();
    let t = b.read_f64("t").unwrap();
    let f: Vec<_> = ["U", "V", "Vx", "Vy"]
        .iter()
        .map(|n| b.read_f64(n).unwrap())
        .collect();
    let status = b.read("status").unwrap().to_f64();
    let (ny, nx) = (x.shape()[0], x.shape()[1]);
    let (mut se, mut n) = ([0.0f64; 4], 0usize);
    for k in 1..t.len() {
        for j in 0..ny {
            for i in 0..nx {
                if status[[k, j, i]] != 0.0 {
                    continue;
                }
                // The material point's motion at its reference position (the displacement
                // is a small fraction of the sinusoid's wavelength).
                let (u, v) = exp.motion.relative(x[[j, i]], y[[j, i]], t[k], t[0]);
                let truth = [u[0], u[1], v[0], v[1]];
                for c in 0..4 {
                    se[c] += (f[c][[k, j, i]] - truth[c]).powi(2);
                }
                n += 1;
            }
        }
    }
    let r = se.map(|s| (s / n.max(1) as f64).sqrt());
    (
        [r[0] / SCALE_M_PER_PX, r[1] / SCALE_M_PER_PX],
        [r[2], r[3]],
        n,
    )
}

fn process_2d(exp: &Path) -> (PathBuf, String) {
    let out = exp.join("process");
    let o = bin()
        .arg("process")
        .arg(exp)
        .args(["--step", "3", "--window-m", "3e-3"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    (out, String::from_utf8_lossy(&o.stderr).into_owned())
}

#[test]
fn single_camera_process_is_2d_dic_against_the_rendered_motion() {
    let dir = tempfile::tempdir().unwrap();
    // U varies along y (checks U's sign, the y axis and the scale) …
    let sin = planar_scene(
        "source = \"sinusoid\"\ncomponent = \"x\"\nalong = \"y\"\namplitude_m = 280e-6\nwavelength_m = 20e-3\nduration_s = 2e-6",
    );
    let scene = write(dir.path(), "sinusoid.toml", &sin);
    let exp = dir.path().join("sinusoid");
    synth(&scene, &exp);
    assert!(!exp.join("frames/cam1").exists());
    let (out, err) = process_2d(&exp);
    let p = json(&out.join("process.json"));
    assert_eq!(p["mode"], "2d");
    assert_eq!(p["scale_m_per_px"], SCALE_M_PER_PX);
    assert!(p["metrics"].is_null());
    let st = stages(&p);
    for s in ["stereo match", "triangulation", "filtering", "metrics"] {
        assert!(st.contains(&s.to_owned()), "{st:?}");
        assert!(err.contains(&format!("process: skipped {s}:")), "{err}");
    }
    assert!(!out.join("report.json").exists());
    let (uv_px, vxy, n) = planar_errors(&scene, &out);
    eprintln!("sinusoid: U, V RMS {uv_px:?} px, Vx, Vy RMS {vxy:?} m/s over {n} point-frames");
    assert!(n > 1000, "{n}");
    assert!(
        uv_px[0] < UV_RMS_TOL_PX && uv_px[1] < UV_RMS_TOL_PX,
        "{uv_px:?}"
    );
    assert!(
        vxy[0] < VXY_RMS_TOL_MPS && vxy[1] < VXY_RMS_TOL_MPS,
        "{vxy:?}"
    );

    // … and a rigid in-plane translation (checks V's sign and both velocities).
    let rigid = planar_scene("source = \"rigid\"\nvelocity_mps = [300.0, -150.0, 0.0]");
    let scene = write(dir.path(), "rigid.toml", &rigid);
    let exp = dir.path().join("rigid");
    synth(&scene, &exp);
    let (out, _) = process_2d(&exp);
    let (uv_px, vxy, n) = planar_errors(&scene, &out);
    eprintln!("rigid: U, V RMS {uv_px:?} px, Vx, Vy RMS {vxy:?} m/s over {n} point-frames");
    assert!(
        uv_px[0] < UV_RMS_TOL_PX && uv_px[1] < UV_RMS_TOL_PX,
        "{uv_px:?}"
    );
    assert!(
        vxy[0] < VXY_RMS_TOL_MPS && vxy[1] < VXY_RMS_TOL_MPS,
        "{vxy:?}"
    );
    // The window's mean in-plane velocity: the translation itself.
    let prof = shockdic::io::Table::read(out.join("profile.csv")).unwrap();
    let vx = prof.column_f64("vx_mean_mps").unwrap();
    let vy = prof.column_f64("vy_mean_mps").unwrap();
    for k in 0..vx.len() {
        assert!((vx[k] - 300.0).abs() < VXY_RMS_TOL_MPS, "{k}: {}", vx[k]);
        assert!((vy[k] + 150.0).abs() < VXY_RMS_TOL_MPS, "{k}: {}", vy[k]);
    }

    // report: the in-plane figure only, every Vz figure left out and said.
    let o = bin().arg("report").arg(&out).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s = json(&out.join("report/stats.json"));
    assert_eq!(s["mode"], "2d");
    let skipped = figures(&s);
    for f in [
        "vz_maps_0.png",
        "histograms_0.png",
        "profile_0.png",
        "transverse_maps_0.png",
    ] {
        assert!(skipped.contains(&f.to_owned()), "{skipped:?}");
    }
    assert_eq!(pngs(&out.join("report/figures")), ["inplane_profile_0.png"]);
    let md = std::fs::read_to_string(out.join("report/report.md")).unwrap();
    assert!(md.contains("## Skipped figures") && md.contains("`vz_maps_0.png`"));

    // Without scale_m_per_px a single-camera run is refused, naming the file and the key.
    let etoml = exp.join("experiment.toml");
    let text = std::fs::read_to_string(&etoml).unwrap();
    let without: String = text
        .lines()
        .filter(|l| !l.starts_with("scale_m_per_px"))
        .map(|l| format!("{l}\n"))
        .collect();
    std::fs::write(&etoml, without).unwrap();
    let o = bin()
        .args(["--quiet", "process"])
        .arg(&exp)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let msg = String::from_utf8_lossy(&o.stderr);
    assert!(
        msg.contains("experiment.toml") && msg.contains("scale_m_per_px"),
        "{msg}"
    );
}

/// `--macro-only` against the full run: the same points, seeded the same way, so the
/// profile differs only where IC-GN stops within its convergence threshold (0.05 px) from a
/// slightly different first guess — measured ≈ 1e-5 of the level. Tolerances: 0.05 % of the
/// plateau for velocities, 1 ns (1 % of a frame interval) for times.
const MACRO_UFS_REL_TOL: f64 = 5e-4;
const MACRO_TIME_TOL_S: f64 = 1e-9;

#[test]
fn macro_only_matches_the_full_run_on_far_fewer_points() {
    let dir = tempfile::tempdir().unwrap();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    // The small plane-wave scene without its calibration views (the true calibration is
    // used: the calibration is not what is compared here) and with fewer frames.
    let text = std::fs::read_to_string(root.join("synthetic/small-plane-wave.toml")).unwrap();
    let mut keep = String::new();
    let mut in_calib = false;
    for l in text.lines() {
        if l.starts_with('[') {
            in_calib = l.trim() == "[calibration]";
        }
        if !in_calib {
            keep += &format!("{}\n", l.replace("count = 24", "count = 22"));
        }
    }
    let scene = write(dir.path(), "stereo.toml", &keep);
    let exp = dir.path().join("exp");
    synth(&scene, &exp);
    let calib = exp.join("truth/calib.json");
    let run = |out: &str, extra: &[&str]| -> (PathBuf, String) {
        let o = bin()
            .arg("process")
            .arg(&exp)
            .arg("--calib")
            .arg(&calib)
            .args(["--step", "2", "--window-m", "2e-3", "-o"])
            .arg(dir.path().join(out))
            .args(extra)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        (
            dir.path().join(out),
            String::from_utf8_lossy(&o.stderr).into_owned(),
        )
    };
    // A stereo experiment needs its calibration.
    let o = bin()
        .args(["--quiet", "process"])
        .arg(&exp)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--calib"));
    let (full, _) = run("full", &[]);
    let (mac, err) = run("macro", &["--macro-only"]);
    let pf = json(&full.join("process.json"));
    let pm = json(&mac.join("process.json"));
    assert_eq!(pf["mode"], "stereo");
    assert_eq!(pf["macro_only"], false);
    assert_eq!(pf["skipped"].as_array().unwrap().len(), 0);
    assert_eq!(pm["macro_only"], true);
    let st = stages(&pm);
    for s in ["correlation outside the window", "filtering", "fields"] {
        assert!(st.contains(&s.to_owned()), "{st:?}");
        assert!(err.contains(&format!("process: skipped {s}:")), "{err}");
    }
    assert!(!mac.join("fields").exists());
    // Far fewer points: the 2 mm window's box of the 11 × 8 mm view.
    let (nf, nm) = (
        pf["points_correlated"].as_u64().unwrap(),
        pm["points_correlated"].as_u64().unwrap(),
    );
    eprintln!(
        "points correlated: full {nf}, macro-only {nm}; subset correlations {} / {}",
        pf["subset_correlations"], pm["subset_correlations"]
    );
    assert!(nm * 5 < nf, "{nm} vs {nf}");
    assert_eq!(pm["window"]["points"], pf["window"]["points"]);
    // The profile and the metrics agree.
    let (mf, mm) = (
        json(&full.join("report.json")),
        json(&mac.join("report.json")),
    );
    let level = mf["hugoniot_ufs_mps"].as_f64().unwrap();
    let close = |key: &str, tol: f64| {
        let (a, b) = (mf[key].as_f64().unwrap(), mm[key].as_f64().unwrap());
        assert!((a - b).abs() <= tol, "{key}: full {a}, macro-only {b}");
    };
    close("hugoniot_ufs_mps", MACRO_UFS_REL_TOL * level);
    close("up_mps", MACRO_UFS_REL_TOL * level);
    close("arrival_time_s", MACRO_TIME_TOL_S);
    close("rise_time_s", MACRO_TIME_TOL_S);
    close("t90_s", MACRO_TIME_TOL_S);
    assert_eq!(pm["metrics"], mm);
    let read = |p: &Path| {
        shockdic::io::Table::read(p.join("profile.csv"))
            .unwrap()
            .column_f64("ufs")
            .unwrap()
    };
    let (uf, um) = (read(&full), read(&mac));
    assert_eq!(uf.len(), um.len());
    for (a, b) in uf.iter().zip(&um) {
        assert!((a - b).abs() <= MACRO_UFS_REL_TOL * level, "{a} vs {b}");
    }

    // report of the macro-only folder: the profile figure and the metrics only.
    let o = bin().arg("report").arg(&mac).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s = json(&mac.join("report/stats.json"));
    assert_eq!(s["mode"], "macro_only");
    assert_eq!(s["metrics"], mm);
    assert!(figures(&s).contains(&"vz_maps_0.png".to_owned()));
    assert_eq!(pngs(&mac.join("report/figures")), ["profile_0.png"]);
    // --truth needs fields: a clear refusal.
    let o = bin()
        .args(["--quiet", "report", "--truth"])
        .arg(exp.join("truth"))
        .arg(&mac)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("no Vz fields"));

    // A full folder whose fields lack Vx, Vy: no transverse figures, and said so.
    let manifest = full.join("fields/manifest.json");
    let mut m = json(&manifest);
    m["datasets"].as_array_mut().unwrap().retain(|d| {
        !d["name"].as_str().unwrap().starts_with("Vx")
            && !d["name"].as_str().unwrap().starts_with("Vy")
    });
    std::fs::write(&manifest, serde_json::to_string(&m).unwrap()).unwrap();
    let o = bin().arg("report").arg(&full).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s = json(&full.join("report/stats.json"));
    let skipped = figures(&s);
    assert_eq!(
        skipped,
        [
            "transverse_maps_0.png",
            "transverse_line_0.png",
            "transverse_mean_0.png"
        ]
    );
    let figs = pngs(&full.join("report/figures"));
    assert!(
        figs.iter().all(|f| !f.starts_with("transverse")),
        "{figs:?}"
    );
    assert!(figs.contains(&"vz_maps_0.png".to_owned()), "{figs:?}");
    let md = std::fs::read_to_string(full.join("report/report.md")).unwrap();
    assert!(md.contains("`transverse_maps_0.png`"));
    assert!(String::from_utf8_lossy(&o.stderr).contains("report: skipped transverse_maps_0.png"));
}
