//! The whole measuring chain on a bundled scene, the same three steps as
//! `shockdic synth` → `shockdic calibrate` → `shockdic process` → `shockdic report --truth`:
//!
//! ```sh
//! cargo run --release --example pipeline                 # synthetic/small-plane-wave.toml
//! cargo run --release --example pipeline -- SCENE.toml OUT --target calib/targets/grid-9x9-2mm.toml
//! ```
//!
//! It renders the scene's frame stacks and calibration views (with their truth), calibrates
//! the cameras from the views, reduces the frames to fields, a profile and its shock metrics,
//! and prints those metrics beside those of the true mean profile over the whole common view
//! (`truth/profile.csv`; `--example validate` compares over the same window, point by point);
//! then writes the mesoscale report with its truth comparison (`OUT/process/report/`).
use std::path::PathBuf;

use shockdic::calibration::{calibrate_dir, CalibrationConfig, Target};
use shockdic::io::Table;
use shockdic::metrics::{analyze, MetricsConfig};
use shockdic::pipeline::{process, ProcessConfig};
use shockdic::synthetic::experiment::{synth_file, SynthOptions};

fn main() -> anyhow::Result<()> {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let args: Vec<String> = std::env::args().skip(1).collect();
    let scene = args
        .first()
        .map(PathBuf::from)
        .unwrap_or_else(|| root.join("synthetic/small-plane-wave.toml"));
    let out = args
        .get(1)
        .map(PathBuf::from)
        .unwrap_or_else(|| root.join("target/pipeline-example"));
    let target = match args.iter().position(|a| a == "--target") {
        Some(i) => PathBuf::from(
            args.get(i + 1)
                .ok_or_else(|| anyhow::anyhow!("--target needs a file"))?,
        ),
        None => root.join("calib/targets/grid-7x7-1mm.toml"),
    };
    let exp = out.join("experiment");
    let t0 = std::time::Instant::now();
    let s = synth_file(
        &scene,
        &exp,
        &SynthOptions {
            show_progress: true,
            ..SynthOptions::default()
        },
    )?;
    eprintln!(
        "synth: {} cameras × {} frames, {} calibration views in {:.1} s -> {}",
        s.cameras,
        s.frames,
        s.calibration_views,
        t0.elapsed().as_secs_f64(),
        exp.display()
    );
    // The study's narrow field of view (≈ 1.7°) cannot determine the principal point.
    let mut ccfg = CalibrationConfig::default();
    ccfg.bundle.fix_principal_point = true;
    let calib = calibrate_dir(&exp.join("calib"), &Target::load(&target)?, &ccfg)?;
    let calib_path = exp.join("calib.json");
    calib.save(&calib_path)?;
    eprintln!(
        "calibrate: RMS {:.4} px, stereo angle {:.3}° -> {}",
        calib.rms_px,
        calib.stereo_angle_deg.unwrap_or(f64::NAN),
        calib_path.display()
    );
    let cfg = ProcessConfig {
        progress: true,
        ..ProcessConfig::default()
    };
    let processed = out.join("process");
    let summary = process(&exp, &calib_path, &processed, &cfg, |st| {
        eprintln!("process: {:<14} {:>8.2} s", st.stage, st.seconds);
    })?;
    let m = summary.metrics.as_ref().ok_or_else(|| {
        anyhow::anyhow!("process wrote no metrics (see process.json: metrics_error)")
    })?;
    // The truth profile (mean over the renderer's whole common view) for comparison.
    let truth = Table::read(exp.join("truth/profile.csv"))?;
    let tm = analyze(
        &truth.column_f64("t")?,
        &truth.column_f64("ufs")?,
        &MetricsConfig {
            contact_time_s: cfg.contact_time_s,
            ..MetricsConfig::new(m.thickness_m, m.rho0_kgpm3)
        },
    )?;
    println!(
        "{} × {} points × {} frames, {:.1} % valid, window of {} points",
        summary.grid[0],
        summary.grid[1],
        summary.frames,
        100.0 * summary.valid_fraction,
        summary.window.points
    );
    println!("{:<28}{:>14}{:>14}", "", "measured", "truth");
    for (name, a, b) in [
        ("plateau ufs (m/s)", m.hugoniot_ufs_mps, tm.hugoniot_ufs_mps),
        (
            "10-90 rise time (ns)",
            m.rise_time_s * 1e9,
            tm.rise_time_s * 1e9,
        ),
        (
            "arrival (ns)",
            m.arrival_time_s * 1e9,
            tm.arrival_time_s * 1e9,
        ),
        (
            "strain rate (1/s)",
            m.strain_rate_per_s,
            tm.strain_rate_per_s,
        ),
    ] {
        println!("{name:<28}{a:>14.1}{b:>14.1}");
    }
    println!(
        "results: {} (fields/, profile.csv, report.json, process.json); peak memory {:.0} MB",
        processed.display(),
        summary.peak_memory_bytes as f64 / 1e6
    );
    let rep = shockdic::report::report(
        &[processed],
        &shockdic::report::ReportConfig {
            truth: shockdic::report::TruthChoice::Dir(exp.join("truth")),
            progress: true,
            ..Default::default()
        },
    )?;
    println!(
        "report: {} figures, stats.json and report.md in {}",
        rep.figures.len(),
        rep.dir.display()
    );
    Ok(())
}
