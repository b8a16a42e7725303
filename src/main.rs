//! The `shockdic` command line: clap derive → validated options → one library call.
//! Every error is reported with its causes and exits with code 2.
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context;
use clap::{Parser, Subcommand};

use shockdic::io::{refuse_overwrite, write_csv, Table};
use shockdic::kinematics::{smooth_into, Smoothing, SplineConfig, SplineWorkspace};
use shockdic::metrics::fit::{fit_available, LineFit, Observation, PartialFitReport};
use shockdic::metrics::{analyze, MetricsConfig, ShockMetrics};

/// Write to stdout; a closed stdout (`shockdic fit t.csv --json | head -1`) ends the program
/// quietly with exit code 0 instead of a panic.
fn emit(text: &str) {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    if let Err(e) = out.write_all(text.as_bytes()).and_then(|()| out.flush()) {
        if e.kind() == std::io::ErrorKind::BrokenPipe {
            std::process::exit(0);
        }
        eprintln!("error: cannot write to stdout: {e}");
        std::process::exit(2);
    }
}

/// `print!` through [`emit`].
macro_rules! out {
    ($($a:tt)*) => { emit(&format!($($a)*)) };
}

/// `println!` through [`emit`].
macro_rules! outln {
    ($($a:tt)*) => { emit(&format!("{}\n", format_args!($($a)*))) };
}

#[derive(Parser)]
#[command(
    name = "shockdic",
    version,
    about = "Stereo DIC and shock metrics for plate-impact experiments"
)]
struct Cli {
    /// Silence progress bars, timing lines and notes on stderr.
    #[arg(long, global = true)]
    quiet: bool,
    /// Accept physical inputs and results outside the field's plausible ranges (thickness
    /// 0.1–100 mm, ρ0 100–25,000 kg/m³, frames 1 ns–1 ms apart, …) instead of refusing them
    /// as a likely unit slip.
    #[arg(long, global = true)]
    no_guards: bool,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Smooth a record value(t) with a cubic smoothing spline and differentiate it.
    ///
    /// IN has columns `t` (s) and `value` (or the column --column names; a table of `t` and
    /// one other column uses that one); OUT gets `t,value,rate`.
    #[command(allow_negative_numbers = true)]
    Spline {
        /// Input table with columns t and value (any delimiter; units in headers are read).
        input: PathBuf,
        /// Output CSV (t,value,rate).
        #[arg(short, long)]
        output: PathBuf,
        /// The column to smooth (default: `value`, or the only column besides `t`).
        #[arg(long, value_name = "NAME")]
        column: Option<String>,
        /// Fixed smoothing parameter λ (units value²·s³); default: chosen by GCV.
        #[arg(long, conflicts_with = "sigma")]
        lambda: Option<f64>,
        /// Known noise standard deviation of `value` (its units); λ by unbiased risk.
        #[arg(long)]
        sigma: Option<f64>,
    },
    /// Shock metrics of one free-surface velocity profile (columns t, ufs).
    #[command(allow_negative_numbers = true)]
    Metrics {
        /// Profile CSV with columns t (s) and ufs (m/s).
        profile: PathBuf,
        /// Sample thickness h, m.
        #[arg(long)]
        thickness: f64,
        /// Initial density ρ0, kg/m³.
        #[arg(long)]
        rho0: f64,
        /// Bulk sound speed C0 of the sample's Hugoniot, m/s (Bland, viscosity).
        #[arg(long)]
        c0: Option<f64>,
        /// Slope S of the sample's Hugoniot (Bland, viscosity).
        #[arg(long)]
        s: Option<f64>,
        /// Flyer–target contact time, s.
        #[arg(long, default_value_t = 0.0)]
        contact_time: f64,
        /// Print one JSON object instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Calibrate one or two cameras from dot-grid images (DIR/cam0/, DIR/cam1/, or one folder
    /// with camera suffixes).
    Calibrate(CalibrateArgs),
    /// Run the 2-D shock solver on a scene file (plate impact) and write the free-surface
    /// record, snapshots and a summary.
    Simulate(SimulateArgs),
    /// Grind time of the shock solver: one-thread and parallel runs of a scene,
    /// interleaved in pairs (the speed-up is the median of the pairs' ratios).
    Bench(BenchArgs),
    /// Subset DIC of a deformed frame against a reference frame (IC-GN, ZNSSD, B-spline).
    ///
    /// Writes a CSV with header x,y,u,v,cc,status,sigma_u,sigma_v,du_dx,du_dy,dv_dx,dv_dy,iterations
    /// (px; failed points have NaN u, v and a status saying why), then the pixel columns again
    /// as x_px,y_px,u_px,v_px,sigma_u_px,sigma_v_px. `-o field.npy` writes the same first 13
    /// columns as one NumPy structured array of shape (ny, nx), status as integer codes.
    Correlate(CorrelateArgs),
    /// Stereo DIC of an experiment folder: tracking, triangulation, velocities, filtering,
    /// the macroscale profile and its shock metrics.
    ///
    /// EXPDIR holds frames/cam0, frames/cam1 and experiment.toml (as `synth` writes them).
    /// Writes OUT/fields/ (or fields.h5), OUT/profile.csv, OUT/report.json, OUT/process.json.
    Process(ProcessArgs),
    /// Render a synthetic experiment (frame stacks, calibration views, truth) from a scene.
    Synth(SynthArgs),
    /// Mesoscale statistics, figures and a report of one or more results folders
    /// (`process` or `simulate` output).
    ///
    /// Writes DIR/stats.json, DIR/report.md and DIR/figures/*.png (DIR: OUT/report/ of the
    /// first folder unless -o) and prints one row of shock metrics per folder.
    Report(ReportArgs),
    /// The closed loop on a bundled scene: synth (the solver when the scene's motion is
    /// `source = "solver"`) → calibrate → process → report --truth, then one table of each
    /// stage's wall time and its errors against the truth.
    ///
    /// Writes DIR/experiment/ (with calib.json), DIR/process/ (with report/), DIR/demo.json
    /// and DIR/demo.md; prints the table.
    Demo(DemoArgs),
    /// Write EXPDIR/experiment.toml as a commented template and create EXPDIR/frames/cam0,
    /// EXPDIR/frames/cam1 (an existing experiment.toml is never overwritten).
    Init {
        /// Experiment folder (created if missing).
        expdir: PathBuf,
    },
    /// Export a `process` results folder for other tools: one CSV per frame
    /// (x_m,y_m,z_m,U_m,V_m,W_m,Vx_mps,Vy_mps,Vz_mps,status), as Vic-3D exports them.
    Export {
        /// `shockdic process` output folder (fields/ or fields.h5).
        results: PathBuf,
        /// Folder for frame_0000.csv, frame_0001.csv, … (created).
        #[arg(long, value_name = "DIR", required = true)]
        csv_per_frame: Option<PathBuf>,
    },
    /// Error against run time of each processing choice on one rendered scene: every
    /// setting of a family run with all others at their defaults, against the truth.
    ///
    /// Writes DIR/sweep.csv (one row per run), DIR/sweep.md (a table and a recommendation
    /// per family), DIR/pareto_FAMILY.png, and the runs' summaries under DIR/runs/.
    Sweep(SweepArgs),
    /// Us–up and power-law fits across several experiments.
    ///
    /// Each input is a table (one experiment per row) or a `process` results folder (its
    /// report.json; a report.json file also works). Each fit runs where its quantities are
    /// present and is reported as skipped otherwise.
    Fit {
        /// Tables with columns name, up_mps, shock_velocity_mps, stress_pa, rise_time_s,
        /// strain_rate_per_s (each optional), or results folders with report.json.
        #[arg(required = true)]
        experiments: Vec<PathBuf>,
        /// Print one JSON object instead of a table.
        #[arg(long)]
        json: bool,
    },
}

#[derive(clap::Args)]
struct ReportArgs {
    /// Results folders: `shockdic process` outputs (fields/, profile.csv, report.json) or
    /// `shockdic simulate` outputs (free_surface.npy, profile.csv, summary.json).
    #[arg(required = true)]
    folders: Vec<PathBuf>,
    /// Output folder (default: OUT/report/ of the first folder).
    #[arg(short = 'o', long = "output")]
    output: Option<PathBuf>,
    /// Times of interest, s, comma-separated (default: 30 % and 70 % of the plateau on the
    /// rise, the first 95 %, the middle of the plateau window).
    #[arg(long, value_delimiter = ',', allow_negative_numbers = true)]
    times: Option<Vec<f64>>,
    /// Number of point traces drawn and listed.
    #[arg(long, default_value_t = 100)]
    points: usize,
    /// Seed of the reproducible choice of the point traces.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Compare with the truth of a rendered experiment: its truth/ folder found beside the
    /// results (no value) or the folder given.
    #[arg(long, num_args = 0..=1, value_name = "DIR")]
    truth: Option<Option<PathBuf>>,
    /// Print stats.json on stdout instead of the table.
    #[arg(long)]
    json: bool,
}

#[derive(clap::Args)]
struct CalibrateArgs {
    /// Folder holding cam0/ (and cam1/) image files, paired by sorted file name, or both
    /// cameras' files with a camera suffix (NAME_0.tif, NAME_1.tif; see --cam-suffix).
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
    /// Free distortion terms: "auto" (k1,k2,p1,p2, then every term these views do not
    /// determine fixed at 0, said on stderr), a comma-separated subset of k1,k2,p1,p2,k3, or
    /// "none".
    #[arg(long, default_value = "auto")]
    free_dist: String,
    /// Also adjust the skew.
    #[arg(long)]
    free_skew: bool,
    /// Hold the principal point at the image centre (narrow-field cameras).
    #[arg(long)]
    fix_principal_point: bool,
    /// Initial focal length in pixels (0: estimate from the views).
    #[arg(long, default_value_t = 0.0)]
    focal_guess_px: f64,
    /// Both cameras' images in DIR itself, told apart by these file-name suffixes, e.g.
    /// `_0,_1` for Cal-0001_0.tif / Cal-0001_1.tif (detected when there is no DIR/cam0).
    #[arg(long, value_name = "A,B")]
    cam_suffix: Option<String>,
    /// Write a PNG per view and camera into DIR: detected dots, their indices, residuals
    /// drawn ×100, or why the view was refused.
    #[arg(long, value_name = "DIR")]
    debug_images: Option<PathBuf>,
}

fn calibrate(a: CalibrateArgs, quiet: bool) -> anyhow::Result<()> {
    use shockdic::calibration::{
        calibrate as calibrate_views, read_views_in, CalibrationConfig, Target,
    };
    refuse_overwrite(&a.output, &[&a.target])?;
    let target = Target::load(&a.target)?;
    let mut cfg = CalibrationConfig {
        cameras: a.cameras,
        ..Default::default()
    };
    let mut free = [false; 5];
    let auto = a.free_dist.trim() == "auto";
    let terms = if auto {
        "k1,k2,p1,p2"
    } else {
        a.free_dist.as_str()
    };
    cfg.auto_distortion = auto;
    for t in terms
        .split(',')
        .map(str::trim)
        .filter(|t| !t.is_empty() && *t != "none")
    {
        let k = ["k1", "k2", "p1", "p2", "k3"]
            .iter()
            .position(|n| *n == t)
            .with_context(|| {
                format!(
                    "--free-dist: unknown term `{t}` (use auto, none, or terms of k1,k2,p1,p2,k3)"
                )
            })?;
        free[k] = true;
    }
    cfg.bundle.free_distortion = free;
    cfg.bundle.free_skew = a.free_skew;
    cfg.bundle.fix_principal_point = a.fix_principal_point;
    cfg.bundle.focal_guess_px = a.focal_guess_px;
    cfg.debug_images = a.debug_images.clone();
    cfg.show_progress = !quiet;
    let t0 = std::time::Instant::now();
    let suffix = a
        .cam_suffix
        .as_deref()
        .map(shockdic::io::layout::parse_suffixes)
        .transpose()?;
    let out = read_views_in(&a.dir, cfg.cameras, suffix.as_ref())
        .and_then(|views| calibrate_views(&views, &target, &cfg))
        .with_context(|| format!("calibrating {}", a.dir.display()))?;
    for s in &out.skipped {
        eprintln!("warning: {s}");
    }
    for w in &out.warnings {
        eprintln!("warning: {w}");
    }
    if !quiet {
        for n in &out.notes {
            eprintln!("calibrate: {n}");
        }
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
        if let Some(sc) = &out.spacing_check {
            eprintln!(
                "calibrate: spacing check: neighbour distances {:+.4} % mean, {:.4} % RMS over {} pairs",
                100.0 * sc.mean_rel_error,
                100.0 * sc.rms_rel_error,
                sc.pairs
            );
        }
    }
    Ok(())
}

#[derive(clap::Args)]
struct CorrelateArgs {
    /// Reference frame (TIFF, JPEG, PNG or BMP).
    reference: PathBuf,
    /// Deformed frame (TIFF, JPEG, PNG or BMP), same size.
    deformed: PathBuf,
    /// Subset side, px (odd).
    #[arg(long, default_value_t = 21)]
    subset: usize,
    /// Grid spacing, px.
    #[arg(long, default_value_t = 1)]
    step: usize,
    /// Subset centres to correlate, x0,y0,x1,y1 (inclusive, px); default: the whole frame.
    #[arg(long)]
    roi: Option<String>,
    /// FFT-CC search radius for the initial guess, px (≥ the largest displacement).
    #[arg(long, default_value_t = 32)]
    search: usize,
    /// Minimum ZNCC of a valid point.
    #[arg(long, default_value_t = 0.9)]
    min_cc: f64,
    /// Image noise σ, grey levels, for the low-texture test (default: estimated from REF).
    #[arg(long)]
    noise_sigma: Option<f64>,
    /// IC-GN convergence: largest pixel motion of the last update, px.
    #[arg(long, default_value_t = 1e-3)]
    convergence_px: f64,
    /// IC-GN also converges when its update is within this many standard uncertainties of
    /// the solution (0 disables; noise-free images never trigger it).
    #[arg(long, default_value_t = 1.0)]
    convergence_sigma: f64,
    /// Subset shape function: affine (first order) or translation (zero order, only for
    /// pure translations).
    #[arg(long, default_value = "affine")]
    shape: String,
    /// Worker threads (0 = all cores).
    #[arg(long, default_value_t = 0)]
    threads: usize,
    /// Stereo: REF is cam0, DEF is cam1 of this calib.json; matches farther than
    /// --epipolar-px from their epipolar line are flagged off_epipolar.
    #[arg(long)]
    calib: Option<PathBuf>,
    /// Largest allowed epipolar distance with --calib, px.
    #[arg(long, default_value_t = 0.5)]
    epipolar_px: f64,
    /// Output field: .csv (text), .npy (NumPy structured array) or .h5 (built with the
    /// hdf5 feature), chosen by the extension.
    #[arg(short = 'o', long = "output")]
    output: PathBuf,
}

fn correlate(a: CorrelateArgs, quiet: bool) -> anyhow::Result<()> {
    use shockdic::correlation::{correlate, CorrelationConfig, Roi};
    let mut inputs = vec![a.reference.as_path(), a.deformed.as_path()];
    inputs.extend(a.calib.as_deref());
    refuse_overwrite(&a.output, &inputs)?;
    // A bad output name fails before the correlation runs.
    shockdic::correlation::FieldFormat::from_path(&a.output)?;
    let reference = shockdic::io::read_frame(&a.reference)?;
    let deformed = shockdic::io::read_frame(&a.deformed)?;
    let roi = a
        .roi
        .as_deref()
        .map(str::parse::<Roi>)
        .transpose()
        .context("--roi")?;
    let cfg = CorrelationConfig {
        subset_px: a.subset,
        step_px: a.step,
        roi,
        search_px: a.search,
        min_cc: a.min_cc,
        noise_sigma: a.noise_sigma,
        convergence_px: a.convergence_px,
        convergence_sigma: a.convergence_sigma,
        threads: a.threads,
        shape: match a.shape.as_str() {
            "affine" => shockdic::correlation::ShapeFunction::Affine,
            "translation" => shockdic::correlation::ShapeFunction::Translation,
            other => anyhow::bail!("--shape {other}: expected affine or translation"),
        },
        progress: !quiet,
        ..CorrelationConfig::default()
    };
    let stereo = match &a.calib {
        None => None,
        Some(path) => {
            let c = shockdic::calibration::CalibrationFile::load(path)?;
            let pose = c
                .stereo_pose()
                .map_err(|e| e.in_file(path))?
                .with_context(|| format!("{}: not a stereo calibration", path.display()))?;
            Some((c.cameras[0], c.cameras[1], pose))
        }
    };
    let t0 = std::time::Instant::now();
    let mut field = correlate(&reference, &deformed, &cfg).with_context(|| {
        format!(
            "correlating {} against {}",
            a.deformed.display(),
            a.reference.display()
        )
    })?;
    let secs = t0.elapsed().as_secs_f64();
    if let Some((cam0, cam1, pose)) = stereo {
        let rep = shockdic::correlation::epipolar::epipolar_check(
            &mut field,
            &cam0,
            &cam1,
            &pose,
            a.epipolar_px,
        )?;
        if !quiet {
            eprintln!(
                "epipolar check: {} of {} matches off by more than {} px; RMS distance of the rest {:.3} px",
                rep.flagged, rep.checked, a.epipolar_px, rep.rms_px
            );
        }
    }
    field.write(&a.output)?;
    if !quiet {
        let n = field.points.len();
        eprintln!(
            "correlate: {} of {n} points valid ({:.1} %), {:.2} iterations/point, {:.2} s ({:.0} points/s) -> {}",
            field.valid_count(),
            100.0 * field.valid_count() as f64 / n.max(1) as f64,
            field.mean_iterations(),
            secs,
            n as f64 / secs.max(1e-9),
            a.output.display()
        );
    }
    Ok(())
}

#[derive(clap::Args)]
struct SimulateArgs {
    /// Scene file (TOML).
    scene: PathBuf,
    /// Output folder (created).
    #[arg(short, long)]
    output: PathBuf,
    /// Worker threads (overrides `solver.threads`; 0 = all cores).
    #[arg(long)]
    threads: Option<usize>,
}

fn simulate(a: SimulateArgs, quiet: bool) -> anyhow::Result<()> {
    let opts = shockdic::solver::RunOptions {
        show_progress: !quiet,
        threads: a.threads,
    };
    let s = shockdic::solver::simulate_file(&a.scene, &a.output, &opts)
        .with_context(|| format!("simulate {}", a.scene.display()))?;
    if !quiet {
        eprintln!(
            "simulated {:.2} µs in {} steps ({:.1} s, {:.0} ns/zone-step); energy drift {:.3e}; results in {}",
            s.end_time_s * 1e6,
            s.steps,
            s.run_time_s,
            s.grind_ns_per_zone_step,
            s.energy.drift_relative,
            a.output.display()
        );
    }
    Ok(())
}

#[derive(clap::Args)]
struct BenchArgs {
    /// Scene file (TOML); default: the benchmark scene of `cargo bench --bench solver`
    /// (`synthetic/bench.toml`).
    scene: Option<PathBuf>,
    /// Pairs of runs (one thread, then `--threads`, the order alternating).
    #[arg(long, default_value_t = 10)]
    pairs: usize,
    /// Threads of the parallel runs.
    #[arg(long, default_value_t = 2)]
    threads: usize,
    /// Print the report as one JSON object.
    #[arg(long)]
    json: bool,
}

fn bench(a: BenchArgs, quiet: bool) -> anyhow::Result<()> {
    use shockdic::solver::bench;
    let (scene, name) = match &a.scene {
        Some(p) => (
            shockdic::solver::scene::Scene::load(p)?,
            p.display().to_string(),
        ),
        None => (
            shockdic::solver::scene::Scene::from_toml_str(bench::DEFAULT_SCENE)?,
            "synthetic/bench.toml (built in)".to_string(),
        ),
    };
    let r = bench::bench(&scene, a.pairs, a.threads, !quiet)
        .with_context(|| format!("bench {name}"))?;
    if a.json {
        outln!("{}", serde_json::to_string_pretty(&r)?);
    } else {
        outln!(
            "{name}: {} zones x {} steps, {} pairs\n\
             1 thread:   median {:.1} ns/zone-step, fastest {:.1}\n\
             {} threads:  median {:.1} ns/zone-step, fastest {:.1}\n\
             speed-up: median of pairs {:.2}x, of the fastest runs {:.2}x; results {}",
            r.zones,
            r.steps,
            r.pairs,
            r.one_thread_median_ns_per_zone_step,
            r.one_thread_min_ns_per_zone_step,
            r.threads,
            r.parallel_median_ns_per_zone_step,
            r.parallel_min_ns_per_zone_step,
            r.speedup_median,
            r.speedup_of_minima,
            if r.identical_results {
                "bit-identical"
            } else {
                "DIFFER between thread counts"
            }
        );
    }
    if !r.identical_results {
        anyhow::bail!(
            "bench {name}: the runs on 1 and {} threads differ",
            r.threads
        );
    }
    Ok(())
}

#[derive(clap::Args)]
#[command(allow_negative_numbers = true)]
struct ProcessArgs {
    /// Experiment folder (frames/cam0, frames/cam1, experiment.toml; frames/cam0 alone for
    /// 2-D DIC). Several folders (or --list) run a batch: each is reduced in turn, a failing
    /// one does not stop the others, and a summary table and batch.json end the run.
    #[arg(value_name = "EXPDIR", required_unless_present = "list")]
    expdirs: Vec<PathBuf>,
    /// A file listing experiment folders for a batch, one per line (`#` comments and blank
    /// lines ignored; relative paths from the current folder); adds to any EXPDIR given.
    #[arg(long, value_name = "FILE")]
    list: Option<PathBuf>,
    /// Stereo calibration (calib.json from `shockdic calibrate`); not used by a 2-D run
    /// (a single-camera experiment: no frames/cam1, or cameras = 1 in experiment.toml).
    /// In a batch it serves every experiment.
    #[arg(long)]
    calib: Option<PathBuf>,
    /// Correlate only the macroscale window's points and write profile.csv, report.json and
    /// process.json (no fields): a first look in seconds.
    #[arg(long)]
    macro_only: bool,
    /// Output folder (default: EXPDIR/process). In a batch: the parent folder of one results
    /// folder per experiment, named after the experiment folder, and of batch.json (default:
    /// EXPDIR/process each, batch.json in the current folder).
    #[arg(short, long)]
    output: Option<PathBuf>,
    /// Subset side, px (odd).
    #[arg(long, default_value_t = 21)]
    subset: usize,
    /// Grid step, px.
    #[arg(long, default_value_t = 1)]
    step: usize,
    /// Subset centres to use in cam0's reference: x0,y0,x1,y1 (inclusive, px).
    #[arg(long)]
    roi: Option<String>,
    /// Radius of the non-local filter's search window, grid points.
    #[arg(long, default_value_t = 5)]
    filter_radius: usize,
    /// Patch radius of the non-local filter, grid points (1: 3×3 patches).
    #[arg(long, default_value_t = 1)]
    patch_radius: usize,
    /// Strength of the non-local filter: h = FILTER_H × σ(Vz).
    #[arg(long, default_value_t = 0.8)]
    filter_h: f64,
    /// Side of the square macroscale averaging window at the specimen origin, m.
    #[arg(long, default_value_t = 0.005)]
    window_m: f64,
    /// Velocity smoothing: gcv (per point), uncertainty (λ from the point's DIC σ), or a
    /// fixed λ via --lambda.
    #[arg(long, default_value = "gcv")]
    smoothing: String,
    /// Fixed smoothing parameter λ, m²·s³ (with --smoothing fixed).
    #[arg(long)]
    lambda: Option<f64>,
    /// Points below this ZNCC fail.
    #[arg(long, default_value_t = 0.9)]
    min_cc: f64,
    /// IC-GN convergence: largest subset-pixel update, px (0.01 for ~2 % less random error
    /// at a quarter more correlation time).
    #[arg(long, default_value_t = 5e-2)]
    convergence_px: f64,
    /// IC-GN also converges when its update is within this many standard uncertainties of
    /// the solution (0 disables).
    #[arg(long, default_value_t = 1.0)]
    convergence_sigma: f64,
    /// FFT-CC search radius of the frame-to-frame seeds, px.
    #[arg(long, default_value_t = 32)]
    search: usize,
    /// FFT-CC search radius of the stereo match (largest disparity), px.
    #[arg(long, default_value_t = 48)]
    stereo_search: usize,
    /// Points whose RMS reprojection error exceeds this fail, px.
    #[arg(long, default_value_t = 0.5)]
    max_reprojection_px: f64,
    /// Sample thickness, m (default: experiment.toml's thickness_m).
    #[arg(long)]
    thickness: Option<f64>,
    /// Initial density, kg/m³ (default: experiment.toml's rho0).
    #[arg(long)]
    rho0: Option<f64>,
    /// Hugoniot C0, m/s (default: experiment.toml's c0).
    #[arg(long)]
    c0: Option<f64>,
    /// Hugoniot S (default: experiment.toml's s).
    #[arg(long)]
    s: Option<f64>,
    /// Flyer–target contact time, s.
    #[arg(long, default_value_t = 0.0)]
    contact_time: f64,
    /// Fields format: npy (folder), h5 (needs the hdf5 feature) or mat (the npy folder plus
    /// OUT/fields.mat, MATLAB v5).
    #[arg(long, default_value = "npy")]
    format: String,
    /// Worker threads (0: all cores).
    #[arg(long, default_value_t = 0)]
    threads: usize,
    /// Both cameras' frames in EXPDIR/frames itself, told apart by these file-name
    /// suffixes, e.g. `_0,_1` (overrides experiment.toml's cam_suffix; detected when there
    /// is no frames/cam0).
    #[arg(long, value_name = "A,B")]
    cam_suffix: Option<String>,
}

/// `process` with several experiments failed on some of them (exit code 1; the table and
/// batch.json say which and why).
#[derive(Debug)]
struct BatchFailed {
    failed: usize,
    total: usize,
    json: PathBuf,
}

impl std::fmt::Display for BatchFailed {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} of {} experiment(s) failed (reasons in the table above and in {})",
            self.failed,
            self.total,
            self.json.display()
        )
    }
}

impl std::error::Error for BatchFailed {}

/// The experiment folders of `process`: EXPDIR arguments, then the --list file's.
fn process_expdirs(a: &ProcessArgs) -> anyhow::Result<Vec<PathBuf>> {
    let mut dirs = a.expdirs.clone();
    if let Some(list) = &a.list {
        dirs.extend(shockdic::pipeline::batch::read_list(list).context("--list")?);
    }
    Ok(dirs)
}

fn process(a: ProcessArgs, quiet: bool, no_guards: bool) -> anyhow::Result<()> {
    let expdirs = process_expdirs(&a)?;
    let cfg = process_config(&a, quiet, no_guards)?;
    if a.list.is_none() && expdirs.len() == 1 {
        process_single(&a, &expdirs[0], &cfg, quiet)
    } else {
        process_batch(&a, &expdirs, cfg, quiet)
    }
}

fn process_batch(
    a: &ProcessArgs,
    expdirs: &[PathBuf],
    mut cfg: shockdic::pipeline::ProcessConfig,
    quiet: bool,
) -> anyhow::Result<()> {
    use shockdic::pipeline::batch::{self, BatchStatus};
    let items = batch::plan(expdirs, a.output.as_deref())?;
    let json = match &a.output {
        Some(parent) => {
            std::fs::create_dir_all(parent)
                .with_context(|| format!("cannot create {}", parent.display()))?;
            parent.join(batch::BATCH_JSON)
        }
        None => PathBuf::from(batch::BATCH_JSON),
    };
    // One bar for the batch; the stages' own bars would fight with it.
    cfg.progress = false;
    let bar = if quiet {
        indicatif::ProgressBar::hidden()
    } else {
        indicatif::ProgressBar::new(items.len() as u64)
    };
    bar.set_style(
        indicatif::ProgressStyle::with_template("process {bar:30} {pos}/{len} {msg}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let n = items.len();
    let report = batch::run_batch(
        &items,
        a.calib.as_deref(),
        &cfg,
        |_, item| bar.set_message(item.expdir.display().to_string()),
        |i, row| {
            bar.inc(1);
            if !quiet {
                let what = match (&row.status, &row.error) {
                    (BatchStatus::Failed, Some(e)) => format!("failed: {e}"),
                    _ => format!("ok -> {}", row.output),
                };
                bar.println(format!(
                    "process: [{}/{n}] {} {what} ({:.1} s)",
                    i + 1,
                    row.experiment,
                    row.wall_time_s
                ));
                for w in &row.warnings {
                    bar.println(format!("warning: {}: {w}", row.experiment));
                }
            }
        },
    );
    bar.finish_and_clear();
    batch::write_report(&json, &report)?;
    out!("{}", batch::table(&report));
    if report.failed > 0 {
        return Err(BatchFailed {
            failed: report.failed,
            total: report.experiments,
            json,
        }
        .into());
    }
    if !quiet {
        eprintln!("process: summary in {}", json.display());
    }
    Ok(())
}

fn process_config(
    a: &ProcessArgs,
    quiet: bool,
    no_guards: bool,
) -> anyhow::Result<shockdic::pipeline::ProcessConfig> {
    use shockdic::kinematics::VelocitySmoothing;
    use shockdic::pipeline::ProcessConfig;
    let roi = a
        .roi
        .as_deref()
        .map(str::parse::<shockdic::correlation::Roi>)
        .transpose()
        .context("--roi")?;
    let smoothing = match (a.smoothing.as_str(), a.lambda) {
        ("gcv", None) => VelocitySmoothing::Gcv,
        ("uncertainty", None) => VelocitySmoothing::FromUncertainty,
        ("fixed", Some(l)) => VelocitySmoothing::Fixed(l),
        ("fixed", None) => anyhow::bail!("--smoothing fixed needs --lambda"),
        (_, Some(_)) => anyhow::bail!("--lambda goes with --smoothing fixed"),
        (other, None) => {
            anyhow::bail!("--smoothing {other}: expected gcv, uncertainty or fixed")
        }
    };
    let d = ProcessConfig::default();
    let cfg = ProcessConfig {
        correlation: shockdic::correlation::CorrelationConfig {
            subset_px: a.subset,
            step_px: a.step,
            roi,
            min_cc: a.min_cc,
            convergence_px: a.convergence_px,
            convergence_sigma: a.convergence_sigma,
            search_px: a.search,
            threads: a.threads,
            ..d.correlation.clone()
        },
        stereo_search_px: a.stereo_search,
        triangulation: shockdic::triangulation::TriangulationConfig {
            max_reprojection_px: a.max_reprojection_px,
            ..d.triangulation.clone()
        },
        velocity: shockdic::kinematics::VelocityConfig {
            smoothing,
            ..d.velocity.clone()
        },
        window_m: a.window_m,
        format: a.format.parse()?,
        thickness_m: a.thickness,
        rho0_kgpm3: a.rho0,
        c0_mps: a.c0,
        s: a.s,
        contact_time_s: a.contact_time,
        macro_only: a.macro_only,
        filter: shockdic::filter::NonLocalConfig {
            radius: a.filter_radius,
            patch_radius: a.patch_radius,
            h_factor: a.filter_h,
            threads: a.threads,
        },
        progress: !quiet,
        guards: !no_guards,
        cam_suffix: a
            .cam_suffix
            .as_deref()
            .map(shockdic::io::layout::parse_suffixes)
            .transpose()?,
    };
    Ok(cfg)
}

fn process_single(
    a: &ProcessArgs,
    expdir: &Path,
    cfg: &shockdic::pipeline::ProcessConfig,
    quiet: bool,
) -> anyhow::Result<()> {
    use shockdic::pipeline::{run, ProcessOutcome};
    let out = a.output.clone().unwrap_or_else(|| expdir.join("process"));
    shockdic::pipeline::batch::check_outputs(expdir, a.calib.as_deref(), &out)?;
    let outcome = run(expdir, a.calib.as_deref(), &out, cfg, |s| {
        if !quiet {
            eprintln!("process: {:<14} {:>8.2} s", s.stage, s.seconds);
        }
    })
    .with_context(|| format!("process {}", expdir.display()))?;
    let summary = match outcome {
        ProcessOutcome::Stereo(s) => s,
        ProcessOutcome::Planar(s) => {
            if !quiet {
                if a.calib.is_some() {
                    eprintln!(
                        "process: note: 2-D run, --calib not used (the scale is experiment.toml's scale_m_per_px)"
                    );
                }
                for k in &s.skipped {
                    eprintln!("process: skipped {}: {}", k.stage, k.reason);
                }
                eprintln!(
                    "process: 2-D, {}x{} points × {} frames at {:.2} µm/px, {:.1} % valid; window {} points; U, V, Vx, Vy only; total {:.1} s -> {}",
                    s.grid[0],
                    s.grid[1],
                    s.frames,
                    s.scale_m_per_px * 1e6,
                    100.0 * s.valid_fraction,
                    s.window.points,
                    s.timing.last().map_or(0.0, |t| t.seconds),
                    out.display()
                );
            }
            return Ok(());
        }
    };
    let Some(m) = &summary.metrics else {
        return Ok(());
    };
    for w in &m.warnings {
        eprintln!("warning: {w}");
    }
    for w in &summary.calibration_checks.accepted {
        eprintln!("warning: {w} (accepted: --no-guards)");
    }
    if !quiet {
        for k in &summary.skipped {
            eprintln!("process: skipped {}: {}", k.stage, k.reason);
        }
        eprintln!(
            "process: {}x{} points × {} frames, {:.1} % valid; window {} points; plateau {:.1} m/s, rise {:.0} ns, peak memory {:.0} MB, total {:.1} s -> {}",
            summary.grid[0],
            summary.grid[1],
            summary.frames,
            100.0 * summary.valid_fraction,
            summary.window.points,
            m.hugoniot_ufs_mps,
            m.rise_time_s * 1e9,
            summary.peak_memory_bytes as f64 / 1e6,
            summary.timing.last().map_or(0.0, |t| t.seconds),
            out.display()
        );
    }
    Ok(())
}

#[derive(clap::Args)]
struct SynthArgs {
    /// Scene file (TOML).
    scene: PathBuf,
    /// Output folder (created).
    #[arg(short, long)]
    output: PathBuf,
    /// Format of the truth fields: npy (folder), h5 (needs the hdf5 feature) or mat (the npy
    /// folder plus truth/fields.mat, MATLAB v5).
    #[arg(long, default_value = "npy")]
    format: String,
}

fn synth(a: SynthArgs, quiet: bool) -> anyhow::Result<()> {
    let format: shockdic::io::bundle::BundleFormat = a.format.parse()?;
    for name in [
        "experiment.toml",
        "truth/scene.toml",
        "truth/calib.json",
        "truth/profile.csv",
    ] {
        refuse_overwrite(&a.output.join(name), &[&a.scene])?;
    }
    let opts = shockdic::synthetic::experiment::SynthOptions {
        show_progress: !quiet,
        format,
    };
    let s = shockdic::synthetic::experiment::synth_file(&a.scene, &a.output, &opts)
        .with_context(|| format!("synth {}", a.scene.display()))?;
    if !quiet {
        eprintln!(
            "synth: {} camera(s) × {} frames rendered in {:.1} s, {} calibration views, fx {:.0} px at {:.3} m{}; results in {}",
            s.cameras,
            s.frames,
            s.render_time_s,
            s.calibration_views,
            s.fx_px,
            s.distance_m,
            if s.solver { ", motion from the solver" } else { "" },
            a.output.display()
        );
        for k in &s.skipped {
            eprintln!("synth: skipped {}: {}", k.stage, k.reason);
        }
    }
    Ok(())
}

fn run(cli: Cli) -> anyhow::Result<()> {
    let quiet = cli.quiet;
    // The readers' notes (colour converted to grey, …) go to stderr unless --quiet.
    shockdic::io::set_notes(!quiet);
    match cli.command {
        Command::Calibrate(a) => calibrate(a, quiet),
        Command::Simulate(a) => simulate(a, quiet),
        Command::Bench(a) => bench(a, quiet),
        Command::Synth(a) => synth(a, quiet),
        Command::Process(a) => process(a, quiet, cli.no_guards),
        Command::Correlate(a) => correlate(a, quiet),
        Command::Report(a) => report(a, quiet),
        Command::Demo(a) => demo(a, quiet),
        Command::Init { expdir } => {
            let path = shockdic::pipeline::experiment::init(&expdir)?;
            if !quiet {
                eprintln!(
                    "init: wrote {} (uncomment and fill frame_interval_s at least) and \
                     created {}/frames/cam0, frames/cam1",
                    path.display(),
                    expdir.display()
                );
            }
            Ok(())
        }
        Command::Export {
            results,
            csv_per_frame,
        } => export(&results, csv_per_frame.as_deref(), quiet),
        Command::Sweep(a) => sweep(a, quiet),
        Command::Spline {
            input,
            output,
            column,
            lambda,
            sigma,
        } => spline(&input, &output, column.as_deref(), lambda, sigma, quiet),
        Command::Metrics {
            profile,
            thickness,
            rho0,
            c0,
            s,
            contact_time,
            json,
        } => {
            let table = read_table(&profile, quiet)?;
            let t = table.column_f64("t")?;
            let ufs = table.column_f64("ufs")?;
            // Non-positive values are refused by the metrics' own checks, naming the file.
            if !cli.no_guards {
                use shockdic::guards::{Range, DENSITY, THICKNESS};
                if thickness > 0.0 {
                    Range {
                        name: "--thickness",
                        ..THICKNESS
                    }
                    .require(thickness)?;
                }
                if rho0 > 0.0 {
                    Range {
                        name: "--rho0",
                        ..DENSITY
                    }
                    .require(rho0)?;
                }
            }
            let cfg = MetricsConfig {
                c0_mps: c0,
                s,
                contact_time_s: contact_time,
                guards: !cli.no_guards,
                ..MetricsConfig::new(thickness, rho0)
            };
            let m = analyze(&t, &ufs, &cfg).map_err(|e| e.in_file(&profile))?;
            for w in &m.warnings {
                eprintln!("warning: {w}");
            }
            if json {
                outln!("{}", serde_json::to_string_pretty(&m)?);
            } else {
                out!("{}", metrics_table(&m));
            }
            Ok(())
        }
        Command::Fit { experiments, json } => {
            let mut list = Vec::new();
            for input in &experiments {
                list.extend(observations(input, quiet)?);
            }
            let named = |p: &PathBuf| p.display().to_string();
            let sources = experiments.iter().map(named).collect::<Vec<_>>().join(", ");
            if !cli.no_guards {
                shockdic::metrics::fit::check_observations(&list)
                    .with_context(|| format!("fit of {sources}"))?;
            }
            let report = fit_available(&list).with_context(|| format!("fit of {sources}"))?;
            if json {
                outln!("{}", serde_json::to_string_pretty(&report)?);
            } else {
                out!("{}", fit_table(&report));
            }
            Ok(())
        }
    }
}

/// Read a table and print its unit conversions on stderr (unless quiet).
fn read_table(path: &Path, quiet: bool) -> anyhow::Result<Table> {
    let table = Table::read(path)?;
    if !quiet {
        for n in &table.notes {
            eprintln!("note: {}: {n}", path.display());
        }
    }
    Ok(table)
}

/// The experiments of one `fit` input: a table's rows, or one results folder's report.json.
fn observations(input: &Path, quiet: bool) -> anyhow::Result<Vec<Observation>> {
    let report = if input.is_dir() {
        Some(input.join("report.json"))
    } else if input.extension().is_some_and(|e| e == "json") {
        Some(input.to_path_buf())
    } else {
        None
    };
    if let Some(path) = report {
        let text = std::fs::read_to_string(&path).map_err(|e| {
            if input.is_dir() && e.kind() == std::io::ErrorKind::NotFound {
                anyhow::anyhow!(
                    "{}: no report.json: not a `shockdic process` results folder (give the \
                     folder `process -o` wrote, or a table)",
                    input.display()
                )
            } else {
                shockdic::Error::io(&path, e).into()
            }
        })?;
        let v: serde_json::Value = serde_json::from_str(&text)
            .map_err(|e| shockdic::Error::format(&path, format!("not valid JSON: {e}")))?;
        let get = |k: &str| v.get(k).and_then(serde_json::Value::as_f64);
        let up = get("up_mps").or_else(|| get("hugoniot_ufs_mps").map(|u| u / 2.0));
        let name = if input.is_dir() {
            input
        } else {
            path.parent().unwrap_or(input)
        };
        let o = Observation {
            name: name.file_name().map_or_else(
                || input.display().to_string(),
                |n| n.to_string_lossy().into_owned(),
            ),
            up_mps: up,
            shock_velocity_mps: get("shock_velocity_mps"),
            stress_pa: get("stress_pa"),
            rise_time_s: get("rise_time_s"),
            strain_rate_per_s: get("strain_rate_per_s"),
        };
        if [o.up_mps, o.shock_velocity_mps, o.stress_pa, o.rise_time_s]
            .iter()
            .all(Option::is_none)
        {
            anyhow::bail!(
                "{}: none of up_mps, hugoniot_ufs_mps, shock_velocity_mps, stress_pa, \
                 rise_time_s: not the report.json of `shockdic process` or `metrics --json`",
                path.display()
            );
        }
        return Ok(vec![o]);
    }
    let table = read_table(input, quiet)?;
    let col = |k: &str| -> anyhow::Result<Vec<Option<f64>>> {
        Ok(if table.has(k) {
            table.column_opt_f64(k)?
        } else {
            vec![None; table.len()]
        })
    };
    let (up, us, sigma, rise, rate) = (
        col("up_mps")?,
        col("shock_velocity_mps")?,
        col("stress_pa")?,
        col("rise_time_s")?,
        col("strain_rate_per_s")?,
    );
    if [&up, &us, &sigma, &rise]
        .iter()
        .all(|c| c.iter().all(Option::is_none))
    {
        anyhow::bail!(
            "{}: no column up_mps, shock_velocity_mps, stress_pa or rise_time_s (found: {}); \
             name the columns so, or give units in the headers (`Up (m/s)`, `Us (km/s)`, \
             `Stress (GPa)`, `Rise time (ns)`)",
            input.display(),
            table.raw_headers.join(",")
        );
    }
    let names: Vec<String> = if table.has("name") {
        table
            .column_str("name")?
            .into_iter()
            .map(str::to_owned)
            .collect()
    } else {
        table
            .lines
            .iter()
            .map(|l| format!("{} line {l}", input.display()))
            .collect()
    };
    Ok((0..table.len())
        .map(|i| Observation {
            name: names[i].clone(),
            up_mps: up[i],
            shock_velocity_mps: us[i],
            stress_pa: sigma[i],
            rise_time_s: rise[i],
            strain_rate_per_s: rate[i],
        })
        .collect())
}

fn spline(
    input: &Path,
    output: &Path,
    column: Option<&str>,
    lambda: Option<f64>,
    sigma: Option<f64>,
    quiet: bool,
) -> anyhow::Result<()> {
    refuse_overwrite(output, &[input])?;
    let table = read_table(input, quiet)?;
    let t = table.column_f64("t")?;
    let others: Vec<&String> = table.headers.iter().filter(|h| *h != "t").collect();
    let name = match column {
        Some(c) => c,
        None if table.has("value") => "value",
        None if others.len() == 1 && table.has("t") => others[0].as_str(),
        None => anyhow::bail!(
            "{}: no column `value` (found: {}); say which column to smooth with --column NAME",
            input.display(),
            table.raw_headers.join(",")
        ),
    };
    let y = table.column_f64(name)?;
    let smoothing = match (lambda, sigma) {
        (Some(l), _) => Smoothing::Fixed(l),
        (None, Some(s)) => Smoothing::NoiseSigma(s),
        (None, None) => Smoothing::Gcv,
    };
    let cfg = SplineConfig {
        smoothing,
        ..SplineConfig::default()
    };
    let mut ws = SplineWorkspace::new();
    let (mut value, mut rate) = (vec![0.0; t.len()], vec![0.0; t.len()]);
    let info = smooth_into(&t, &y, None, &cfg, &mut ws, &mut value, &mut rate)
        .map_err(|e| e.in_file(input))?;
    // `rate_per_s`: `rate` under a unit-suffixed name (the value's unit per second).
    write_csv(
        output,
        &["t", "value", "rate", "rate_per_s"],
        &[&t, &value, &rate, &rate],
    )?;
    if !quiet {
        eprintln!(
            "spline: n = {}, lambda = {:.6e}, edf = {:.3}, rss = {:.6e}{}",
            t.len(),
            info.lambda,
            info.edf,
            info.rss,
            if info.at_bound {
                " (note: the criterion's optimum is at the end of the scanned range)"
            } else {
                ""
            }
        );
    }
    Ok(())
}

fn export(results: &Path, dir: Option<&Path>, quiet: bool) -> anyhow::Result<()> {
    let Some(dir) = dir else {
        anyhow::bail!("export: say what to write, e.g. --csv-per-frame DIR");
    };
    let bundle = shockdic::report::input::process_bundle(results)?;
    if shockdic::io::safe::same_path(dir, results)
        || shockdic::io::safe::same_path(dir, bundle.path())
    {
        anyhow::bail!(
            "--csv-per-frame {}: that is the results folder {}; choose a folder of its own",
            dir.display(),
            results.display()
        );
    }
    let bar = if quiet {
        indicatif::ProgressBar::hidden()
    } else {
        indicatif::ProgressBar::new(0).with_message("export")
    };
    let files = shockdic::io::export::csv_per_frame(&bundle, dir, |k, n| {
        bar.set_length(n as u64);
        bar.set_position(k as u64);
    })?;
    bar.finish_and_clear();
    if !quiet {
        eprintln!(
            "export: {} frame tables ({}) in {}",
            files.len(),
            shockdic::io::export::FRAME_CSV_HEADER,
            dir.display()
        );
    }
    Ok(())
}

fn opt(v: Option<f64>, scale: f64, prec: usize) -> String {
    v.map_or("—".to_owned(), |x| format!("{:.*}", prec, x * scale))
}

fn metrics_table(m: &ShockMetrics) -> String {
    let p = &m.plateau;
    let mut s = String::new();
    let mut row = |k: &str, v: String, u: &str| s.push_str(&format!("{k:<28} {v:>14} {u}\n"));
    row(
        "Hugoniot free-surface vel.",
        format!("{:.1}", m.hugoniot_ufs_mps),
        "m/s",
    );
    row(
        "  plateau",
        format!("{:.3}–{:.3}", p.start_s * 1e6, p.end_s * 1e6),
        &format!("µs ({} samples, spread {:.1} m/s)", p.samples, p.spread_mps),
    );
    row(
        "arrival time (10%)",
        format!(
            "{:.1} ± {:.1}",
            m.arrival_time_s * 1e9,
            m.arrival_time_se_s * 1e9
        ),
        "ns",
    );
    row(
        "rise time (10–90%)",
        format!("{:.1} ± {:.1}", m.rise_time_s * 1e9, m.rise_time_se_s * 1e9),
        "ns",
    );
    row("particle velocity up", format!("{:.1}", m.up_mps), "m/s");
    row(
        "shock velocity Us",
        format!(
            "{:.1} ± {:.1}",
            m.shock_velocity_mps, m.shock_velocity_se_mps
        ),
        "m/s",
    );
    row("stress", format!("{:.4}", m.stress_pa / 1e9), "GPa");
    row("strain", format!("{:.4}", m.strain), "");
    row("strain rate", format!("{:.4e}", m.strain_rate_per_s), "1/s");
    if !m.rise_resolved {
        row(
            "rise resolved",
            "no".into(),
            "(within ~1 sample interval: rise time and width are upper bounds, strain rate a lower bound)",
        );
    }
    row(
        "shock width Us·Δt",
        format!("{:.1}", m.shock_width_m * 1e6),
        "µm",
    );
    row(
        "shock viscosity",
        opt(m.shock_viscosity_pa_s, 1.0, 1),
        "Pa·s",
    );
    row(
        "Bland minimum thickness",
        opt(m.bland_min_thickness_m, 1e3, 3),
        "mm",
    );
    row(
        "thick enough (h ≥ Δh)",
        m.thick_enough
            .map_or("—".into(), |b| if b { "yes".into() } else { "no".into() }),
        &format!("(h = {:.3} mm)", m.thickness_m * 1e3),
    );
    row(
        "baseline noise",
        format!("{:.2}", m.baseline_noise_mps),
        "m/s",
    );
    s
}

fn fit_table(r: &PartialFitReport) -> String {
    let line = |name: &str, f: &LineFit| {
        format!(
            "{name:<44} a = {:.4} ± {}   b = {:.4} ± {}   R² = {:.4}\n",
            f.a,
            opt(f.a_se, 1.0, 4),
            f.b,
            opt(f.b_se, 1.0, 4),
            f.r_squared
        )
    };
    let skipped = |key: &str, name: &str| {
        let why = r
            .skipped
            .iter()
            .find(|s| s.fit == key)
            .map_or(String::new(), |s| s.reason.clone());
        format!("{name:<44} skipped: {why}\n")
    };
    let mut s = match &r.us_up {
        Some(h) => format!(
            "{:<44} C0 = {:.1} ± {} m/s   S = {:.4} ± {}   R² = {:.4}\n",
            "Us = C0 + S·up",
            h.c0,
            opt(h.c0_se, 1.0, 1),
            h.s,
            opt(h.s_se, 1.0, 4),
            h.r_squared
        ),
        None => skipped("us_up", "Us = C0 + S·up"),
    };
    let rise_name = "log10 Δt[ns] = a + b·log10 σ[GPa]";
    s += &match &r.rise_time_vs_stress {
        Some(f) => line(rise_name, f),
        None => skipped("rise_time_vs_stress", rise_name),
    };
    let rate_name = "log10 σ[GPa] = a + b·log10 ε̇[1/s]";
    s += &match &r.stress_vs_strain_rate {
        Some(f) => line(rate_name, f),
        None => skipped("stress_vs_strain_rate", rate_name),
    };
    if let Some(e) = r.strain_rate_exponent {
        s += &format!(
            "{:<44} {:.3} ± {}   ({} experiments)\n",
            "strain-rate exponent 1/b (ε̇ ∝ σ^(1/b))",
            e,
            opt(r.strain_rate_exponent_se, 1.0, 3),
            r.experiments
        );
    } else {
        s += &format!("{:<44} {}\n", "experiments", r.experiments);
    }
    s
}

fn report(a: ReportArgs, quiet: bool) -> anyhow::Result<()> {
    use shockdic::report::{ReportConfig, TruthChoice};
    let cfg = ReportConfig {
        output: a.output,
        meso: shockdic::meso::MesoConfig {
            times_s: a.times,
            points: a.points,
            seed: a.seed,
            ..Default::default()
        },
        truth: match a.truth {
            None => TruthChoice::Off,
            Some(None) => TruthChoice::Auto,
            Some(Some(p)) => TruthChoice::Dir(p),
        },
        progress: !quiet,
    };
    let out = shockdic::report::report(&a.folders, &cfg)?;
    if a.json {
        outln!("{}", serde_json::to_string_pretty(&out.stats)?);
    } else {
        out!("{}", out.table);
    }
    if !quiet {
        for k in &out.skipped_figures {
            eprintln!("report: skipped {}: {}", k.stage, k.reason);
        }
        eprintln!(
            "report: {} figures, stats.json and report.md in {}",
            out.figures.len(),
            out.dir.display()
        );
    }
    Ok(())
}

#[derive(clap::Args)]
struct DemoArgs {
    /// Output folder (created; default target/demo).
    #[arg(short, long, default_value = "target/demo")]
    output: PathBuf,
    /// Scene file (default synthetic/demo.toml, or synthetic/demo-quick.toml with --quick).
    #[arg(long)]
    scene: Option<PathBuf>,
    /// The quick scene: fewer frames, a coarser solver, smaller cameras, fewer calibration
    /// views (under 30 s on two cores).
    #[arg(long)]
    quick: bool,
}

fn demo(a: DemoArgs, quiet: bool) -> anyhow::Result<()> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let scene = a.scene.unwrap_or_else(|| {
        root.join("synthetic").join(if a.quick {
            "demo-quick.toml"
        } else {
            "demo.toml"
        })
    });
    let cfg = shockdic::demo::DemoConfig {
        scene: scene.clone(),
        output: a.output,
        progress: !quiet,
    };
    let r = shockdic::demo::demo(&cfg).with_context(|| format!("demo {}", scene.display()))?;
    out!("{}", r.table());
    if !quiet {
        eprintln!(
            "demo: {:.1} s in all; demo.json, demo.md and every stage's output in {}",
            r.wall.total_s,
            cfg.output.display()
        );
    }
    Ok(())
}

#[derive(clap::Args)]
struct SweepArgs {
    /// Scene file with a [calibration] block and two cameras (the solver family also needs
    /// [impact]), e.g. synthetic/demo-quick.toml.
    scene: PathBuf,
    /// Families, comma-separated: dic, spline, filter, solver, calibration, or all.
    #[arg(long, default_value = "all")]
    what: String,
    /// Output folder (created).
    #[arg(short, long, default_value = "target/sweep")]
    output: PathBuf,
    /// Replace a parameter's values, e.g. `--values subset_px=11,21` (repeatable; values as
    /// in sweep.csv's value column, SI where dimensioned).
    #[arg(long = "values", value_name = "PARAM=V1,V2,...")]
    values: Vec<String>,
    /// Run only these parameters of the chosen families, comma-separated.
    #[arg(long, value_delimiter = ',')]
    only: Option<Vec<String>>,
    /// Worker threads of every stage (0: all cores).
    #[arg(long, default_value_t = 0)]
    threads: usize,
}

fn sweep(a: SweepArgs, quiet: bool) -> anyhow::Result<()> {
    use shockdic::sweep::{Family, SweepConfig};
    let families = Family::parse_list(&a.what)?;
    let mut values = std::collections::BTreeMap::new();
    for v in &a.values {
        let (name, list) = v.split_once('=').ok_or_else(|| {
            anyhow::anyhow!("--values {v:?}: expected PARAM=V1,V2,... (e.g. subset_px=11,21)")
        })?;
        let list: Vec<String> = list
            .split(',')
            .map(|x| x.trim().to_string())
            .filter(|x| !x.is_empty())
            .collect();
        values.insert(name.trim().to_string(), list);
    }
    let cfg = SweepConfig {
        scene: a.scene.clone(),
        output: a.output,
        families,
        values,
        only: a.only,
        threads: a.threads,
        progress: !quiet,
    };
    let s = shockdic::sweep::sweep(&cfg).with_context(|| format!("sweep {}", a.scene.display()))?;
    for r in &s.recommendations {
        outln!(
            "{}: {} = {} (cheapest within 10 % of the best {}: {:.4e} in {:.3} s)",
            r.family.name(),
            r.parameter,
            r.value,
            r.error_column,
            r.error,
            r.wall_time_s
        );
    }
    if !quiet {
        let failed = s
            .rows
            .iter()
            .filter(|r| r.status == shockdic::sweep::RunStatus::Failed)
            .count();
        eprintln!(
            "sweep: {} runs ({failed} failed) in {:.1} s; sweep.csv, sweep.md and the Pareto plots in {}",
            s.rows.len(),
            s.total_s,
            cfg.output.display()
        );
    }
    Ok(())
}

/// The error and its causes on one line, each cause once: an I/O error already quoted by
/// the message that wraps it (`PATH: No such file…`) is not repeated.
fn error_chain(e: &anyhow::Error) -> String {
    let mut msg = e.to_string();
    for cause in e.chain().skip(1) {
        let c = cause.to_string();
        if !msg.ends_with(&c) {
            msg.push_str(": ");
            msg.push_str(&c);
        }
    }
    msg
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", error_chain(&e));
            // A batch where some experiments failed is not a usage error.
            if e.downcast_ref::<BatchFailed>().is_some() {
                ExitCode::from(1)
            } else {
                ExitCode::from(2)
            }
        }
    }
}
