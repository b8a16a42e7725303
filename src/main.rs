//! The `shockdic` command line: clap derive → validated options → one library call.
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "shockdic",
    version,
    about = "Stereo DIC and shock metrics for plate-impact experiments"
)]
struct Cli {
    /// Silence progress bars and timing lines.
    #[arg(long, global = true)]
    quiet: bool,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Calibrate one or two cameras from dot-grid images (DIR/cam0/*.tif, DIR/cam1/*.tif).
    Calibrate(CalibrateArgs),
}

#[derive(clap::Args)]
struct CalibrateArgs {
    /// Folder holding cam0/*.tif (and cam1/*.tif), paired by sorted file name.
    dir: PathBuf,
    /// Target definition (TOML), e.g. calib/targets/grid-9x9-2mm.toml.
    #[arg(long)]
    target: PathBuf,
    /// Output calib.json.
    #[arg(short = 'o', long = "output")]
    output: PathBuf,
    /// Number of cameras (1 or 2).
    #[arg(long, default_value_t = 2)]
    cameras: usize,
    /// Free distortion terms, a comma-separated subset of k1,k2,p1,p2,k3 ("none" for none).
    #[arg(long, default_value = "k1,k2,p1,p2")]
    free_dist: String,
    /// Also adjust the skew.
    #[arg(long)]
    free_skew: bool,
    /// Initial focal length in pixels (0: estimate from the views).
    #[arg(long, default_value_t = 0.0)]
    focal_guess_px: f64,
}

fn calibrate(a: CalibrateArgs, quiet: bool) -> anyhow::Result<()> {
    use shockdic::calibration::{calibrate_dir, CalibrationConfig, Target};
    let target = Target::load(&a.target)?;
    let mut cfg = CalibrationConfig {
        cameras: a.cameras,
        ..Default::default()
    };
    let mut free = [false; 5];
    for t in a
        .free_dist
        .split(',')
        .map(str::trim)
        .filter(|t| !t.is_empty() && *t != "none")
    {
        let k = ["k1", "k2", "p1", "p2", "k3"]
            .iter()
            .position(|n| *n == t)
            .with_context(|| format!("--free-dist: unknown term `{t}` (use k1,k2,p1,p2,k3)"))?;
        free[k] = true;
    }
    cfg.bundle.free_distortion = free;
    cfg.bundle.free_skew = a.free_skew;
    cfg.bundle.focal_guess_px = a.focal_guess_px;
    let t0 = std::time::Instant::now();
    let out = calibrate_dir(&a.dir, &target, &cfg)
        .with_context(|| format!("calibrating {}", a.dir.display()))?;
    for s in &out.skipped {
        eprintln!("warning: {s}");
    }
    for w in &out.warnings {
        eprintln!("warning: {w}");
    }
    out.save(&a.output)?;
    if !quiet {
        eprintln!(
            "calibrate: {} views, RMS {:.4} px, {}{} in {:.1} s -> {}",
            out.views.len(),
            out.rms_px,
            out.cameras
                .iter()
                .enumerate()
                .map(|(i, c)| format!("cam{i} fx {:.1} fy {:.1}; ", c.fx, c.fy))
                .collect::<String>(),
            out.stereo
                .as_ref()
                .map(|s| format!(
                    "|T| {:.6} m, angle {:.3}°",
                    s.baseline_m(),
                    out.stereo_angle_deg.unwrap_or(0.0)
                ))
                .unwrap_or_default(),
            t0.elapsed().as_secs_f64(),
            a.output.display()
        );
    }
    Ok(())
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Calibrate(a) => calibrate(a, cli.quiet),
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
    }
}
