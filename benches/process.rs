//! Issue 7's study-scale run: `synthetic/study-plane-wave.toml` (2 × 128 frames of 400×250
//! px) rendered, calibrated from its 20 dot-grid views, processed at subset 21, step 1 by the
//! real binary (so the peak memory in `process.json` is the process stage's alone), and
//! compared with the rendered truth. Prints the wall time per stage, the peak memory and the
//! accuracy figures. The rendered experiment is kept in `target/bench-process/` and reused
//! when its scene has not changed (`rm -r target/bench-process` to re-render). Extra flags for
//! `process` (for an A/B of one setting) come from `SHOCKDIC_BENCH_ARGS`, split at white space,
//! e.g. `SHOCKDIC_BENCH_ARGS="--convergence-sigma 0" cargo bench --bench process`.
use std::path::PathBuf;
use std::process::Command;

use shockdic::calibration::{calibrate_dir, CalibrationConfig, Target};
use shockdic::metrics::MetricsConfig;
use shockdic::synthetic::experiment::{synth_file, Experiment, SynthOptions};
use shockdic::synthetic::validate::compare;

fn main() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let scene = root.join("synthetic/study-plane-wave.toml");
    let work = root.join("target/bench-process");
    let exp = work.join("experiment");
    let text = std::fs::read_to_string(&scene).expect("scene");
    let stamp = work.join("scene.toml");
    if std::fs::read_to_string(&stamp).ok().as_deref() != Some(text.as_str()) {
        std::fs::remove_dir_all(&work).ok();
        let t0 = std::time::Instant::now();
        synth_file(&scene, &exp, &SynthOptions::default()).expect("synth");
        println!("synth: {:.1} s", t0.elapsed().as_secs_f64());
        let mut cfg = CalibrationConfig::default();
        cfg.bundle.fix_principal_point = true;
        let target = Target::load(&root.join("calib/targets/grid-9x9-2mm.toml")).expect("target");
        let c = calibrate_dir(&exp.join("calib"), &target, &cfg).expect("calibrate");
        c.save(&exp.join("calib.json")).expect("save");
        println!(
            "calibrate: RMS {:.4} px, stereo angle {:.3}°",
            c.rms_px,
            c.stereo_angle_deg.unwrap_or(f64::NAN)
        );
        std::fs::write(&stamp, &text).expect("stamp");
    }
    let out = work.join("out");
    std::fs::remove_dir_all(&out).ok();
    let t0 = std::time::Instant::now();
    let run = Command::new(env!("CARGO_BIN_EXE_shockdic"))
        .arg("process")
        .arg(&exp)
        .arg("--calib")
        .arg(exp.join("calib.json"))
        .arg("-o")
        .arg(&out)
        .args(["--subset", "21", "--step", "1"])
        .args(
            std::env::var("SHOCKDIC_BENCH_ARGS")
                .unwrap_or_default()
                .split_whitespace(),
        )
        .status()
        .expect("run shockdic process");
    assert!(run.success(), "process failed");
    let wall = t0.elapsed().as_secs_f64();
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("process.json")).expect("json"))
            .expect("json");
    println!(
        "process: {:.1} s wall on {} threads, peak memory {:.0} MB, grid {}",
        wall,
        rayon::current_num_threads(),
        summary["peak_memory_bytes"].as_f64().unwrap_or(0.0) / 1e6,
        summary["grid"]
    );
    let (experiment, _) = Experiment::from_file(&scene, false).expect("experiment");
    let e = compare(
        &experiment,
        &exp,
        &out,
        5e-3,
        &MetricsConfig::new(6.89e-3, 1186.0),
    )
    .expect("compare");
    println!("{}", e.report());
}
