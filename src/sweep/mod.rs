//! `shockdic sweep`: what each processing choice costs and buys, on one rendered scene.
//!
//! ```text
//! scene ─► experiment (solver once) ─► render once ─► calibrate once (defaults)
//!       ─► baseline process (defaults) ─► one run per setting, all else at defaults
//!       ─► errors against truth + wall time ─► sweep.csv, sweep.md, pareto_FAMILY.png
//! ```
//! Families and their parameters (values overridable with [`SweepConfig::values`]):
//!
//! - **dic**: `subset_px` 11–41, `step_px` 1/2/4, `interpolation` (bspline3, bilinear),
//!   `shape_function` (translation = order 0, affine = order 1), `convergence_px`
//!   0.001–0.1. Each setting is a full `process`; cost is the correlation stage's wall time,
//!   points/s the subset correlations per second (grid points × frames × 2 cameras).
//! - **spline**: `smoothing` (gcv, uncertainty = the unbiased risk with each point's DIC
//!   σ) and `lambda_fixed` (fixed λ, m²·s³ as `kinematics` defines it, over three decades
//!   around the baseline profile's GCV λ times the points it averages). The tracking of the baseline is reused; cost is
//!   the velocity stage, points/s the point records smoothed per second.
//! - **filter**: `radius` 0–10 points (0 = no filter: the raw field, zero cost),
//!   `patch_radius`, `h_factor` (h = h_factor · σ). Tracking reused; cost is the filtering
//!   stage, points/s the point-frames filtered per second.
//! - **calibration**: `views` 6–30 (the first N rendered views; the scene's own count is
//!   the default) and `free_distortion` (`none`, `k1`, `k1+k2`, `k1+k2+p1+p2`,
//!   `k1+k2+p1+p2+k3`), each calibrated as `demo` does (principal point held) and then
//!   processed with defaults; cost is the calibration's wall time.
//! - **solver**: `cell_m` 80–10 µm and `cfl` 0.3–0.9 of the scene's `[solver]`, no
//!   rendering. Errors against the finest mesh at the default CFL (the reference row):
//!   the RMS difference of the mean free-surface velocity over the common times
//!   (`profile_rms_mps`) and the profile metrics' differences; and the plateau against the
//!   impedance match of the flyer on the target matrix with their linear Us–up Hugoniots
//!   (`ufs_impedance_error_mps`; for a target with inclusions this is the matrix alone, so
//!   it includes the inclusions' effect). Cost is the run time, points/s the zone-steps/s.
//!
//! Errors against truth ([`validate::field_errors`], [`validate::compare`]): U, V, W RMS
//! over every frame and point valid in every frame; Vz RMS on the rise and the plateau
//! (each point's own true Vz at 10–90 % and ≥ 90 % of its maximum) and both together, raw
//! and filtered; the macroscale profile's metrics minus those of the true mean Vz over the
//! same points. The recommendation of a family is the cheapest setting whose primary error
//! ([`Family::primary`]) is within 10 % of the family's best.
//!
//! Runs are independent: a setting that fails is a row with status `failed` and the
//! error's message.

mod output;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use indicatif::{ProgressBar, ProgressStyle};
use serde::Serialize;

use crate::calibration::camera::CalibrationFile;
use crate::calibration::{calibrate_dir, CalibrationConfig, Target};
use crate::correlation::{Interpolation, ShapeFunction};
use crate::demo::{loop_calibration_config, mkdir, render_experiment, scene_target};
use crate::kinematics::VelocitySmoothing;
use crate::metrics::{MetricsConfig, ShockMetrics};
use crate::pipeline::{process_reusing, ExperimentInfo, ProcessConfig, ProcessSummary, Tracked};
use crate::synthetic::experiment::Experiment;
use crate::synthetic::scene::RenderScene;
use crate::synthetic::validate;
use crate::{Error, Result};

pub use output::{recommend, Recommendation, ERROR_COLUMNS};

/// A family of processing choices.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Family {
    /// Subset correlation settings.
    Dic,
    /// Velocity spline smoothing.
    Spline,
    /// Non-local filter.
    Filter,
    /// Shock solver mesh and time step.
    Solver,
    /// Calibration views and distortion model.
    Calibration,
}

impl Family {
    /// Every family, in the order they run.
    pub const ALL: [Family; 5] = [
        Family::Dic,
        Family::Spline,
        Family::Filter,
        Family::Calibration,
        Family::Solver,
    ];

    /// The name used on the command line and in the files.
    pub fn name(self) -> &'static str {
        match self {
            Family::Dic => "dic",
            Family::Spline => "spline",
            Family::Filter => "filter",
            Family::Solver => "solver",
            Family::Calibration => "calibration",
        }
    }

    /// Parse a comma-separated list of family names (`all` for every family).
    pub fn parse_list(text: &str) -> Result<Vec<Family>> {
        let mut out = Vec::new();
        for w in text.split(',').map(str::trim).filter(|w| !w.is_empty()) {
            if w == "all" {
                out.extend(Family::ALL);
                continue;
            }
            let f = Family::ALL
                .into_iter()
                .find(|f| f.name() == w)
                .ok_or_else(|| {
                    Error::invalid(
                        "--what",
                        format!("unknown family {w:?}: expected dic, spline, filter, solver, calibration or all (comma-separated)"),
                    )
                })?;
            out.push(f);
        }
        if out.is_empty() {
            return Err(Error::invalid("--what", "no family given"));
        }
        out.sort();
        out.dedup();
        out.sort_by_key(|f| Family::ALL.iter().position(|g| g == f));
        Ok(out)
    }

    /// The error column the recommendation minimises, and why.
    pub fn primary(self) -> (&'static str, &'static str) {
        match self {
            Family::Dic => (
                "displacement_rms_m",
                "3-D displacement RMS √(U²+V²+W²) against the truth",
            ),
            Family::Spline => (
                "vz_rms_mps",
                "raw Vz RMS against the truth, rise and plateau together",
            ),
            Family::Filter => (
                "vz_filtered_rms_mps",
                "filtered Vz RMS against the truth, rise and plateau together",
            ),
            Family::Calibration => (
                "displacement_rms_m",
                "3-D displacement RMS of the processed scene against the truth",
            ),
            Family::Solver => (
                "profile_rms_mps",
                "RMS difference of the mean free-surface velocity from the finest mesh's",
            ),
        }
    }

    /// Parameters of the family and their default values (as text).
    fn parameters(self, scene: &SceneInfo) -> Vec<(&'static str, Vec<String>)> {
        let s = |v: &[&str]| v.iter().map(|x| x.to_string()).collect::<Vec<_>>();
        match self {
            Family::Dic => vec![
                ("subset_px", s(&["11", "15", "17", "21", "25", "31", "41"])),
                ("step_px", s(&["1", "2", "4"])),
                ("interpolation", s(&["bspline3", "bilinear"])),
                ("shape_function", s(&["affine", "translation"])),
                (
                    "convergence_px",
                    s(&["0.001", "0.003", "0.01", "0.03", "0.05", "0.1"]),
                ),
            ],
            // lambda_fixed's defaults come from the baseline run (see `spline_values`).
            Family::Spline => vec![
                ("smoothing", s(&["gcv", "uncertainty"])),
                ("lambda_fixed", Vec::new()),
            ],
            Family::Filter => vec![
                ("radius", s(&["0", "1", "2", "3", "5", "7", "10"])),
                ("patch_radius", s(&["0", "1", "2", "3"])),
                ("h_factor", s(&["0.2", "0.4", "0.8", "1.2", "1.6"])),
            ],
            Family::Calibration => {
                let mut views: Vec<usize> = vec![6, 10, 15, 20, 30];
                views.push(scene.views);
                views.sort_unstable();
                views.dedup();
                vec![
                    ("views", views.iter().map(|v| v.to_string()).collect()),
                    (
                        "free_distortion",
                        s(&["none", "k1", "k1+k2", "k1+k2+p1+p2", "k1+k2+p1+p2+k3"]),
                    ),
                ]
            }
            Family::Solver => vec![
                ("cell_m", s(&["8e-5", "6e-5", "4e-5", "2e-5", "1e-5"])),
                ("cfl", s(&["0.3", "0.45", "0.6", "0.75", "0.9"])),
            ],
        }
    }
}

/// Configuration of [`sweep`].
#[derive(Debug, Clone)]
pub struct SweepConfig {
    /// Scene file (TOML) with a `[calibration]` block and two cameras.
    pub scene: PathBuf,
    /// Output folder (created).
    pub output: PathBuf,
    /// Families to run.
    pub families: Vec<Family>,
    /// Values replacing a parameter's defaults, by parameter name (as text, as in the
    /// `value` column; e.g. `subset_px → ["11", "21"]`).
    pub values: BTreeMap<String, Vec<String>>,
    /// Run only these parameters of the chosen families (`None`: all).
    pub only: Option<Vec<String>>,
    /// Worker threads of every stage; 0 uses all available.
    pub threads: usize,
    /// Progress bar over the runs on stderr.
    pub progress: bool,
}

impl Default for SweepConfig {
    fn default() -> Self {
        SweepConfig {
            scene: PathBuf::from("synthetic/demo-quick.toml"),
            output: PathBuf::from("target/sweep"),
            families: Family::ALL.to_vec(),
            values: BTreeMap::new(),
            only: None,
            threads: 0,
            progress: false,
        }
    }
}

/// What the sweep needs to know of the scene before running.
#[derive(Debug, Clone)]
struct SceneInfo {
    scene: RenderScene,
    views: usize,
    solver: bool,
}

impl SweepConfig {
    /// Check the scene and the parameter names and values before anything runs.
    fn validate(&self) -> Result<SceneInfo> {
        if !self.scene.is_file() {
            return Err(Error::io(
                &self.scene,
                std::io::Error::new(std::io::ErrorKind::NotFound, "scene file not found"),
            ));
        }
        let (scene, _) = RenderScene::load(&self.scene)?;
        let solver = scene.impact.is_some();
        let needs_images = self.families.iter().any(|f| *f != Family::Solver);
        let mut views = 0;
        if needs_images {
            let cal = scene.calibration.as_ref().ok_or_else(|| {
                Error::format(
                    &self.scene,
                    "the sweep calibrates from rendered dot-grid views: add a [calibration] block (target, views, max_tilt_deg, seed)",
                )
            })?;
            views = cal.views;
            if scene.cameras.count != 2 {
                return Err(Error::format(
                    &self.scene,
                    format!(
                        "the sweep needs a stereo rig: [cameras] count = {}, expected 2",
                        scene.cameras.count
                    ),
                ));
            }
        }
        if self.families.contains(&Family::Solver) && !solver && self.families.len() == 1 {
            return Err(Error::format(
                &self.scene,
                "--what solver needs a solver scene ([impact], [target], [solver]); this one has an analytic [motion]",
            ));
        }
        if self.families.is_empty() {
            return Err(Error::invalid("--what", "no family given"));
        }
        let info = SceneInfo {
            scene,
            views,
            solver,
        };
        let known: Vec<&str> = self
            .families
            .iter()
            .flat_map(|f| f.parameters(&info).into_iter().map(|(p, _)| p))
            .collect();
        for name in self
            .values
            .keys()
            .map(String::as_str)
            .chain(self.only.iter().flatten().map(String::as_str))
        {
            if !known.contains(&name) {
                return Err(Error::invalid(
                    "sweep parameter",
                    format!(
                        "{name:?} is not a parameter of the chosen families (known: {})",
                        known.join(", ")
                    ),
                ));
            }
        }
        for (name, vals) in &self.values {
            if vals.is_empty() {
                return Err(Error::invalid(
                    "sweep parameter",
                    format!("{name}: no values given"),
                ));
            }
            for v in vals {
                check_value(name, v)?;
            }
        }
        Ok(info)
    }
}

/// Whether `value` is a well-formed value of `parameter` (its range is checked by the run).
fn check_value(parameter: &str, value: &str) -> Result<()> {
    let bad = |what: &str| {
        Err(Error::invalid(
            "sweep parameter",
            format!("{parameter} = {value:?}: expected {what}"),
        ))
    };
    let whole = || value.parse::<usize>().is_ok();
    let number = || value.parse::<f64>().is_ok_and(f64::is_finite);
    match parameter {
        "subset_px" | "step_px" | "radius" | "patch_radius" | "views" if !whole() => {
            bad("a whole number")
        }
        "convergence_px" | "h_factor" | "lambda_fixed" | "cell_m" | "cfl" if !number() => {
            bad("a number")
        }
        "interpolation" if !["bspline3", "bilinear"].contains(&value) => {
            bad("bspline3 or bilinear")
        }
        "shape_function" if !["affine", "translation"].contains(&value) => {
            bad("affine or translation")
        }
        "smoothing" if !["gcv", "uncertainty"].contains(&value) => bad("gcv or uncertainty"),
        "free_distortion" if distortion_mask(value).is_none() => {
            bad("none or terms of k1, k2, p1, p2, k3 joined by +")
        }
        _ => Ok(()),
    }
}

fn distortion_mask(value: &str) -> Option<[bool; 5]> {
    let mut m = [false; 5];
    if value == "none" {
        return Some(m);
    }
    for t in value.split('+') {
        let i = ["k1", "k2", "p1", "p2", "k3"]
            .iter()
            .position(|n| *n == t.trim())?;
        m[i] = true;
    }
    Some(m)
}

fn distortion_name(m: [bool; 5]) -> String {
    let names: Vec<&str> = ["k1", "k2", "p1", "p2", "k3"]
        .iter()
        .zip(m)
        .filter(|(_, on)| *on)
        .map(|(n, _)| *n)
        .collect();
    if names.is_empty() {
        "none".into()
    } else {
        names.join("+")
    }
}

/// Status of one run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum RunStatus {
    /// Ran; its errors are in the row.
    Ok,
    /// Failed; the message says why.
    Failed,
}

impl RunStatus {
    /// `ok` or `failed`.
    pub fn name(self) -> &'static str {
        match self {
            RunStatus::Ok => "ok",
            RunStatus::Failed => "failed",
        }
    }
}

/// One setting's run.
#[derive(Debug, Clone, Serialize)]
pub struct SweepRow {
    /// Family.
    pub family: Family,
    /// Parameter varied.
    pub parameter: String,
    /// Its value (text, SI where dimensioned).
    pub value: String,
    /// Whether the value is the default (every other row's setting).
    pub default: bool,
    /// Whether the value is one of the study's settings (subset 17 and 21, step 1, filter
    /// radius 5).
    pub study: bool,
    /// Outcome.
    pub status: RunStatus,
    /// Why it failed, or a note (empty when none).
    pub message: String,
    /// Wall time of the stage the parameter belongs to, s.
    pub wall_time_s: f64,
    /// Throughput of that stage (see the module docs for each family's unit; NaN where it
    /// does not apply).
    pub points_per_s: f64,
    /// Errors by [`ERROR_COLUMNS`] name (absent: not applicable or not computed).
    pub errors: BTreeMap<String, f64>,
}

impl SweepRow {
    /// The value of error column `name` (NaN when absent).
    pub fn error(&self, name: &str) -> f64 {
        self.errors.get(name).copied().unwrap_or(f64::NAN)
    }
}

/// What [`sweep`] did.
#[derive(Debug, Clone, Serialize)]
pub struct SweepSummary {
    /// Every run, in order.
    pub rows: Vec<SweepRow>,
    /// The recommendation of each family that has one.
    pub recommendations: Vec<Recommendation>,
    /// Families requested but not run, with the reason.
    pub skipped: Vec<(Family, String)>,
    /// Wall time of the whole sweep, s.
    pub total_s: f64,
    /// Files written.
    pub outputs: Vec<PathBuf>,
}

fn is_study(parameter: &str, value: &str) -> bool {
    matches!(
        (parameter, value),
        ("subset_px", "17") | ("subset_px", "21") | ("step_px", "1") | ("radius", "5")
    )
}

/// The default value of each parameter as text, as the value lists spell it.
fn default_value(
    parameter: &str,
    base: &ProcessConfig,
    views: usize,
    solver: &Solverish,
) -> String {
    match parameter {
        "subset_px" => base.correlation.subset_px.to_string(),
        "step_px" => base.correlation.step_px.to_string(),
        "interpolation" => interp_name(base.correlation.interpolation).into(),
        "shape_function" => shape_name(base.correlation.shape).into(),
        "convergence_px" => fmt_num(base.correlation.convergence_px),
        "smoothing" => "gcv".into(),
        "radius" => base.filter.radius.to_string(),
        "patch_radius" => base.filter.patch_radius.to_string(),
        "h_factor" => fmt_num(base.filter.h_factor),
        "views" => views.to_string(),
        "free_distortion" => distortion_name(CalibrationConfig::default().bundle.free_distortion),
        "cfl" => fmt_num(solver.cfl),
        "cell_m" => fmt_num(solver.cell_m),
        _ => String::new(),
    }
}

/// The scene's solver settings, or NaN without a solver.
struct Solverish {
    cell_m: f64,
    cfl: f64,
}

fn fmt_num(x: f64) -> String {
    format!("{x}")
}

fn same_value(a: &str, b: &str) -> bool {
    a == b
        || matches!((a.parse::<f64>(), b.parse::<f64>()), (Ok(x), Ok(y)) if (x - y).abs() <= 1e-12 * x.abs().max(y.abs()))
}

fn interp_name(i: Interpolation) -> &'static str {
    match i {
        Interpolation::BSpline3 => "bspline3",
        Interpolation::Bilinear => "bilinear",
    }
}

fn shape_name(s: ShapeFunction) -> &'static str {
    match s {
        ShapeFunction::Affine => "affine",
        ShapeFunction::Translation => "translation",
    }
}

/// A run's status, message, wall time, points/s and errors.
type Outcome = (RunStatus, String, f64, f64, BTreeMap<String, f64>);

/// The rendered scene and what every run shares.
struct Shared {
    exp: Experiment,
    expdir: PathBuf,
    calib_path: PathBuf,
    base: ProcessConfig,
    mcfg: MetricsConfig,
    baseline: Option<(ProcessSummary, Tracked, BTreeMap<String, f64>)>,
    /// Why the baseline failed (it is not tried again).
    baseline_error: Option<String>,
    scale: f64,
}

/// Run the sweep of `cfg` (see the module docs) and write `sweep.csv`, `sweep.md` and one
/// `pareto_FAMILY.png` per family with a successful run.
pub fn sweep(cfg: &SweepConfig) -> Result<SweepSummary> {
    let info = cfg.validate()?;
    let start = Instant::now();
    let out = &cfg.output;
    mkdir(out)?;
    let runs_dir = out.join("runs");
    mkdir(&runs_dir)?;
    let mut skipped = Vec::new();
    let families: Vec<Family> = cfg
        .families
        .iter()
        .copied()
        .filter(|f| {
            if *f == Family::Solver && !info.solver {
                skipped.push((
                    *f,
                    "the scene has an analytic [motion], no solver to sweep".to_string(),
                ));
                false
            } else {
                true
            }
        })
        .collect();
    let mut base = ProcessConfig::default();
    base.correlation.threads = cfg.threads;
    base.filter.threads = cfg.threads;
    let solverish = solver_defaults(&cfg.scene, info.solver)?;

    // The plan: (family, parameter, values).
    let mut plan: Vec<(Family, &'static str, Vec<String>)> = Vec::new();
    for &f in &families {
        for (p, vals) in f.parameters(&info) {
            if let Some(only) = &cfg.only {
                if !only.iter().any(|o| o == p) {
                    continue;
                }
            }
            let vals = cfg.values.get(p).cloned().unwrap_or(vals);
            plan.push((f, p, vals));
        }
    }
    let image_families = plan.iter().any(|(f, _, _)| *f != Family::Solver);
    let max_views = plan
        .iter()
        .filter(|(_, p, _)| *p == "views")
        .flat_map(|(_, _, v)| v.iter().filter_map(|x| x.parse::<usize>().ok()))
        .max()
        .unwrap_or(0);

    // Render once, calibrate once.
    let mut shared = None;
    if image_families {
        shared = Some(prepare(cfg, &info, max_views, base.clone())?);
    }

    let total_runs: usize = plan
        .iter()
        .map(|(_, p, v)| {
            if *p == "lambda_fixed" && v.is_empty() {
                7
            } else {
                v.len()
            }
        })
        .sum();
    let bar = if cfg.progress {
        let b = ProgressBar::new(total_runs as u64);
        if let Ok(s) = ProgressStyle::with_template("{msg:>28} [{bar:40}] {pos}/{len} ({eta})") {
            b.set_style(s.progress_chars("=> "));
        }
        b
    } else {
        ProgressBar::hidden()
    };

    let mut rows: Vec<SweepRow> = Vec::new();
    // Results of identical settings are shared (each parameter's list holds the default).
    let mut cache: BTreeMap<String, Outcome> = BTreeMap::new();
    let mut solver_runs: Vec<(usize, Option<crate::solver::SimulationResult>)> = Vec::new();
    for (family, parameter, mut values) in plan {
        if parameter == "lambda_fixed" && values.is_empty() {
            match lambda_defaults(shared.as_mut(), cfg) {
                Ok(v) => values = v,
                Err(e) => {
                    rows.push(SweepRow {
                        family,
                        parameter: parameter.to_string(),
                        value: String::new(),
                        default: false,
                        study: false,
                        status: RunStatus::Failed,
                        message: format!("no λ values: {e}"),
                        wall_time_s: f64::NAN,
                        points_per_s: f64::NAN,
                        errors: BTreeMap::new(),
                    });
                    bar.inc(7);
                    continue;
                }
            }
        }
        for value in values {
            bar.set_message(format!("{} {parameter}={value}", family.name()));
            let default = same_value(
                &value,
                &default_value(parameter, &base, info.views, &solverish),
            );
            let mut row = SweepRow {
                family,
                parameter: parameter.to_string(),
                value: value.clone(),
                default,
                study: is_study(parameter, &value),
                status: RunStatus::Ok,
                message: String::new(),
                wall_time_s: f64::NAN,
                points_per_s: f64::NAN,
                errors: BTreeMap::new(),
            };
            if family == Family::Solver {
                let r = run_solver(cfg, parameter, &value);
                match r {
                    Ok((res, wall, rate)) => {
                        row.wall_time_s = wall;
                        row.points_per_s = rate;
                        solver_runs.push((rows.len(), Some(res)));
                    }
                    Err(e) => {
                        row.status = RunStatus::Failed;
                        row.message = e.to_string();
                        solver_runs.push((rows.len(), None));
                    }
                }
                rows.push(row);
                bar.inc(1);
                continue;
            }
            let Some(sh) = shared.as_mut() else {
                return Err(Error::invalid(
                    "sweep",
                    "no rendered scene for an image family",
                ));
            };
            let setting = match setting(family, parameter, &value, &sh.base, info.views) {
                Ok(st) => st,
                Err(e) => {
                    row.status = RunStatus::Failed;
                    row.message = e.to_string();
                    rows.push(row);
                    bar.inc(1);
                    continue;
                }
            };
            // The cost is the row family's stage, so the key names the family too.
            let key = format!("{}:{setting:?}", family.name());
            if let Some((st, msg, wall, rate, errs)) = cache.get(&key) {
                row.status = *st;
                row.message = msg.clone();
                row.wall_time_s = *wall;
                row.points_per_s = *rate;
                row.errors = errs.clone();
            } else {
                let dir = runs_dir.join(format!(
                    "{}-{parameter}-{}",
                    family.name(),
                    value.replace(['/', '+'], "_")
                ));
                match run_image(sh, cfg, &info, family, &setting, &dir) {
                    Ok((wall, rate, errs, note)) => {
                        row.wall_time_s = wall;
                        row.points_per_s = rate;
                        row.errors = errs;
                        row.message = note;
                    }
                    Err(e) => {
                        row.status = RunStatus::Failed;
                        row.message = e.to_string();
                    }
                }
                cache.insert(
                    key,
                    (
                        row.status,
                        row.message.clone(),
                        row.wall_time_s,
                        row.points_per_s,
                        row.errors.clone(),
                    ),
                );
            }
            rows.push(row);
            bar.inc(1);
        }
    }
    bar.finish_and_clear();
    if !solver_runs.is_empty() {
        solver_errors(cfg, &mut rows, &solver_runs)?;
    }
    let recommendations: Vec<Recommendation> = families
        .iter()
        .filter_map(|f| recommend(*f, &rows))
        .collect();
    let mut summary = SweepSummary {
        rows,
        recommendations,
        skipped,
        total_s: 0.0,
        outputs: Vec::new(),
    };
    summary.outputs = output::write_all(
        cfg,
        &families,
        &summary,
        shared.as_ref().map_or(f64::NAN, |s| s.scale),
    )?;
    summary.total_s = start.elapsed().as_secs_f64();
    Ok(summary)
}

fn solver_defaults(scene: &Path, solver: bool) -> Result<Solverish> {
    if !solver {
        return Ok(Solverish {
            cell_m: f64::NAN,
            cfl: f64::NAN,
        });
    }
    let sc = crate::solver::scene::Scene::load(scene)?;
    Ok(Solverish {
        cell_m: sc.solver.cell_m,
        cfl: sc.solver.cfl,
    })
}

/// Build the experiment (the solver runs here), render it once, calibrate with the
/// defaults and run the baseline `process`.
fn prepare(
    cfg: &SweepConfig,
    info: &SceneInfo,
    max_views: usize,
    base: ProcessConfig,
) -> Result<Shared> {
    let (mut exp, text) = Experiment::from_file(&cfg.scene, cfg.progress)?;
    let expdir = cfg.output.join("experiment");
    if let Some(cal) = exp.scene.calibration.as_mut() {
        cal.views = cal.views.max(max_views);
    }
    let synth = render_experiment(&exp, &text, &cfg.scene, &expdir, cfg.progress)?;
    if synth.calibration_views < info.views {
        return Err(Error::format(
            &cfg.scene,
            format!(
                "{} calibration views rendered, {} expected",
                synth.calibration_views, info.views
            ),
        ));
    }
    let calib_dir = views_dir(&cfg.output, &expdir, info.views, synth.calibration_views)?;
    let ccfg = calibration_config(None);
    let target = load_target(cfg, info)?;
    let calib = calibrate_dir(&calib_dir, &target, &ccfg)?;
    let calib_path = expdir.join("calib.json");
    calib.save(&calib_path)?;
    let einfo = ExperimentInfo::load(&expdir)?;
    let epath = expdir.join("experiment.toml");
    let mcfg = MetricsConfig {
        c0_mps: einfo.c0,
        s: einfo.s,
        ..MetricsConfig::new(
            einfo
                .thickness_m
                .ok_or_else(|| Error::format(&epath, "no thickness_m"))?,
            einfo.rho0.ok_or_else(|| Error::format(&epath, "no rho0"))?,
        )
    };
    let scale = info.scene.cameras.scale_m_per_px;
    exp.scene = info.scene.clone();
    Ok(Shared {
        exp,
        expdir,
        calib_path,
        base,
        mcfg,
        baseline: None,
        baseline_error: None,
        scale,
    })
}

fn load_target(cfg: &SweepConfig, info: &SceneInfo) -> Result<Target> {
    scene_target(&cfg.scene, &info.scene)
}

/// The demo's calibration settings (principal point fixed), without a progress bar.
fn calibration_config(free_distortion: Option<[bool; 5]>) -> CalibrationConfig {
    let mut c = loop_calibration_config(false);
    if let Some(m) = free_distortion {
        c.bundle.free_distortion = m;
    }
    c
}

/// A folder of the first `n` calibration views (copies), or the rendered folder itself
/// when it holds exactly `n`.
fn views_dir(out: &Path, expdir: &Path, n: usize, rendered: usize) -> Result<PathBuf> {
    let src = expdir.join("calib");
    if n == rendered {
        return Ok(src);
    }
    if n > rendered {
        return Err(Error::invalid(
            "views",
            format!("{n} views asked, {rendered} rendered"),
        ));
    }
    let dst = out.join("calibration").join(format!("views_{n}"));
    for c in 0..2 {
        let from = src.join(format!("cam{c}"));
        let to = dst.join(format!("cam{c}"));
        mkdir(&to)?;
        let mut names: Vec<PathBuf> = std::fs::read_dir(&from)
            .map_err(|e| Error::io(&from, e))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "tif" || x == "tiff"))
            .collect();
        names.sort();
        for p in names.iter().take(n) {
            let name = p.file_name().unwrap_or_default();
            std::fs::copy(p, to.join(name)).map_err(|e| Error::io(p, e))?;
        }
    }
    Ok(dst)
}

/// The baseline run (defaults), made once.
fn baseline<'a>(
    sh: &'a mut Shared,
    cfg: &SweepConfig,
) -> Result<&'a (ProcessSummary, Tracked, BTreeMap<String, f64>)> {
    if let Some(e) = &sh.baseline_error {
        return Err(Error::invalid("baseline run (all defaults)", e.clone()));
    }
    if sh.baseline.is_none() {
        let dir = cfg.output.join("runs").join("baseline");
        let run = process_reusing(&sh.expdir, &sh.calib_path, &dir, &sh.base, None, |_| {})
            .and_then(|(summary, tracked)| Ok((summary, tracked, errors_of(sh, &dir)?)));
        match run {
            Ok(b) => sh.baseline = Some(b),
            Err(e) => {
                sh.baseline_error = Some(e.to_string());
                return Err(Error::invalid("baseline run (all defaults)", e.to_string()));
            }
        }
    }
    sh.baseline
        .as_ref()
        .ok_or_else(|| Error::invalid("sweep", "no baseline run"))
}

/// Fixed λ over three decades (half-decade steps) around the baseline profile's GCV λ
/// times the number of points the profile averages: the GCV λ grows with the noise
/// variance, which a single point's record has that many times the mean's.
fn lambda_defaults(sh: Option<&mut Shared>, cfg: &SweepConfig) -> Result<Vec<String>> {
    let sh = sh.ok_or_else(|| Error::invalid("sweep", "no rendered scene"))?;
    let (summary, _, _) = baseline(sh, cfg)?;
    let l = summary.window.lambda * summary.window.points.max(1) as f64;
    if !(l.is_finite() && l > 0.0) {
        return Err(Error::invalid(
            "lambda_fixed",
            format!("the baseline profile's λ is {l}; give --values lambda_fixed=..."),
        ));
    }
    Ok([-1.5, -1.0, -0.5, 0.0, 0.5, 1.0, 1.5]
        .iter()
        .map(|k: &f64| format!("{:.3e}", l * 10f64.powf(*k)))
        .collect())
}

fn stage_seconds(s: &ProcessSummary, name: &str) -> f64 {
    s.timing
        .iter()
        .find(|t| t.stage == name)
        .map_or(f64::NAN, |t| t.seconds)
}

/// Errors of the `process` output in `dir` against the truth.
fn errors_of(sh: &Shared, dir: &Path) -> Result<BTreeMap<String, f64>> {
    let fe = validate::field_errors(&sh.exp, &sh.expdir, dir)?;
    let pe = validate::compare(&sh.exp, &sh.expdir, dir, sh.base.window_m, &sh.mcfg)?;
    let mut e = BTreeMap::new();
    let [u, v, w] = fe.displacement_rms_m;
    e.insert("u_rms_m".into(), u);
    e.insert("v_rms_m".into(), v);
    e.insert("w_rms_m".into(), w);
    e.insert("displacement_rms_m".into(), (u * u + v * v + w * w).sqrt());
    let vz = fe.velocity[2];
    let [nr, np] = fe.samples;
    let both = |a: f64, b: f64| {
        let n = (nr + np) as f64;
        if n == 0.0 {
            f64::NAN
        } else {
            ((nr as f64 * a * a + np as f64 * b * b) / n).sqrt()
        }
    };
    e.insert("vz_rise_rms_mps".into(), vz.rise_rms_mps);
    e.insert("vz_plateau_rms_mps".into(), vz.plateau_rms_mps);
    e.insert(
        "vz_rms_mps".into(),
        both(vz.rise_rms_mps, vz.plateau_rms_mps),
    );
    e.insert(
        "vz_filtered_rms_mps".into(),
        both(vz.rise_filtered_rms_mps, vz.plateau_filtered_rms_mps),
    );
    metric_errors(&mut e, &pe.measured_metrics, &pe.truth_metrics);
    // Keep the summaries, drop the field arrays (many runs of a sweep).
    let _ = std::fs::remove_dir_all(dir.join("fields"));
    Ok(e)
}

fn metric_errors(e: &mut BTreeMap<String, f64>, m: &ShockMetrics, t: &ShockMetrics) {
    for (k, a, b) in [
        ("arrival_error_s", m.arrival_time_s, t.arrival_time_s),
        ("rise_time_error_s", m.rise_time_s, t.rise_time_s),
        ("ufs_error_mps", m.hugoniot_ufs_mps, t.hugoniot_ufs_mps),
        (
            "shock_velocity_error_mps",
            m.shock_velocity_mps,
            t.shock_velocity_mps,
        ),
        ("stress_error_pa", m.stress_pa, t.stress_pa),
        (
            "strain_rate_error_per_s",
            m.strain_rate_per_s,
            t.strain_rate_per_s,
        ),
    ] {
        e.insert(k.into(), a - b);
    }
}

/// The effective setting of an image run; equal settings (the default met under several
/// parameters) run once.
#[derive(Debug, Clone, PartialEq)]
enum Setting {
    /// A `process` with these settings; `retrack` when the correlation differs from the
    /// baseline's.
    Process {
        family: Family,
        config: Box<ProcessConfig>,
        retrack: bool,
    },
    /// Filter radius 0: the raw field.
    NoFilter,
    /// Calibrate from the first `views` views with these free distortion terms, then
    /// process with the defaults.
    Calibration { views: usize, mask: [bool; 5] },
}

fn setting(
    family: Family,
    parameter: &str,
    value: &str,
    base: &ProcessConfig,
    views: usize,
) -> Result<Setting> {
    let mut pc = base.clone();
    let num = || {
        value.parse::<f64>().map_err(|_| {
            Error::invalid(parameter.to_string(), format!("{value:?} is not a number"))
        })
    };
    let int = || {
        value.parse::<usize>().map_err(|_| {
            Error::invalid(
                parameter.to_string(),
                format!("{value:?} is not a whole number"),
            )
        })
    };
    match (family, parameter) {
        (Family::Dic, "subset_px") => pc.correlation.subset_px = int()?,
        (Family::Dic, "step_px") => pc.correlation.step_px = int()?,
        (Family::Dic, "interpolation") => {
            pc.correlation.interpolation = if value == "bilinear" {
                Interpolation::Bilinear
            } else {
                Interpolation::BSpline3
            }
        }
        (Family::Dic, "shape_function") => {
            pc.correlation.shape = if value == "translation" {
                ShapeFunction::Translation
            } else {
                ShapeFunction::Affine
            }
        }
        (Family::Dic, "convergence_px") => pc.correlation.convergence_px = num()?,
        (Family::Spline, "smoothing") => {
            pc.velocity.smoothing = if value == "uncertainty" {
                VelocitySmoothing::FromUncertainty
            } else {
                VelocitySmoothing::Gcv
            }
        }
        (Family::Spline, "lambda_fixed") => {
            pc.velocity.smoothing = VelocitySmoothing::Fixed(num()?)
        }
        (Family::Filter, "radius") => {
            pc.filter.radius = int()?;
            if pc.filter.radius == 0 {
                return Ok(Setting::NoFilter);
            }
        }
        (Family::Filter, "patch_radius") => pc.filter.patch_radius = int()?,
        (Family::Filter, "h_factor") => pc.filter.h_factor = num()?,
        (Family::Calibration, "views") => {
            return Ok(Setting::Calibration {
                views: int()?,
                mask: CalibrationConfig::default().bundle.free_distortion,
            })
        }
        (Family::Calibration, "free_distortion") => {
            return Ok(Setting::Calibration {
                views,
                mask: distortion_mask(value).ok_or_else(|| {
                    Error::invalid("free_distortion", format!("{value:?}: unknown terms"))
                })?,
            })
        }
        _ => {
            return Err(Error::invalid(
                "sweep parameter",
                format!("{parameter} is not a parameter of {}", family.name()),
            ))
        }
    }
    pc.validate()?;
    let retrack = pc.correlation != base.correlation;
    // Every default is the one baseline run, whichever family names it.
    let family = if pc == *base { Family::Dic } else { family };
    Ok(Setting::Process {
        family,
        config: Box::new(pc),
        retrack,
    })
}

/// One image-side run: (wall s, points/s, errors, note).
fn run_image(
    sh: &mut Shared,
    cfg: &SweepConfig,
    info: &SceneInfo,
    family: Family,
    setting: &Setting,
    dir: &Path,
) -> Result<(f64, f64, BTreeMap<String, f64>, String)> {
    match setting {
        Setting::NoFilter => {
            let (_, _, e) = baseline(sh, cfg)?;
            let mut e = e.clone();
            let raw = e.get("vz_rms_mps").copied().unwrap_or(f64::NAN);
            e.insert("vz_filtered_rms_mps".into(), raw);
            Ok((0.0, f64::NAN, e, "no filter: the raw field".into()))
        }
        Setting::Process {
            config, retrack, ..
        } => {
            let (s, e) = if **config == sh.base {
                let (s, _, e) = baseline(sh, cfg)?;
                (s.clone(), e.clone())
            } else if *retrack {
                let (s, _) =
                    process_reusing(&sh.expdir, &sh.calib_path, dir, config, None, |_| {})?;
                (s, errors_of(sh, dir)?)
            } else {
                let tracked = baseline(sh, cfg)?.1.clone();
                let (s, _) = process_reusing(
                    &sh.expdir,
                    &sh.calib_path,
                    dir,
                    config,
                    Some(&tracked),
                    |_| {},
                )?;
                (s, errors_of(sh, dir)?)
            };
            Ok(cost(family, &s, e))
        }
        Setting::Calibration { views, mask } => {
            let rendered = count_views(&sh.expdir.join("calib").join("cam0"))?;
            let vdir = views_dir(&cfg.output, &sh.expdir, *views, rendered)?;
            let target = load_target(cfg, info)?;
            let t = Instant::now();
            let calib = calibrate_dir(&vdir, &target, &calibration_config(Some(*mask)))?;
            let wall = t.elapsed().as_secs_f64();
            mkdir(dir)?;
            let cpath = dir.join("calib.json");
            calib.save(&cpath)?;
            let truth_path = sh.expdir.join("truth").join("calib.json");
            let truth = CalibrationFile::load(&truth_path)?;
            let ce = crate::demo::calibration_errors(&calib, &truth, &truth_path)?;
            let pdir = dir.join("process");
            process_reusing(&sh.expdir, &cpath, &pdir, &sh.base, None, |_| {})?;
            let mut e = errors_of(sh, &pdir)?;
            e.insert("fx_error_percent".into(), ce.fx_error_percent);
            e.insert("baseline_error_percent".into(), ce.baseline_error_percent);
            e.insert(
                "stereo_rotation_error_deg".into(),
                ce.stereo_rotation_error_deg,
            );
            e.insert("rms_reprojection_px".into(), ce.rms_reprojection_px);
            // The warnings themselves are in the run's calib.json.
            let note = match calib.warnings.len() {
                0 => String::new(),
                n => format!(
                    "{n} calibration warning(s), the first: {}",
                    calib.warnings[0]
                ),
            };
            Ok((wall, f64::NAN, e, note))
        }
    }
}

fn count_views(dir: &Path) -> Result<usize> {
    Ok(std::fs::read_dir(dir)
        .map_err(|e| Error::io(dir, e))?
        .filter_map(|e| e.ok())
        .filter(|e| {
            e.path()
                .extension()
                .is_some_and(|x| x == "tif" || x == "tiff")
        })
        .count())
}

/// The wall time of the stage `family` varies, its throughput, the errors and a note.
fn cost(
    family: Family,
    s: &ProcessSummary,
    e: BTreeMap<String, f64>,
) -> (f64, f64, BTreeMap<String, f64>, String) {
    let points = (s.grid[0] * s.grid[1]) as f64;
    let (wall, n) = match family {
        Family::Spline => (stage_seconds(s, "velocity"), points),
        Family::Filter => (stage_seconds(s, "filtering"), points * s.frames as f64),
        _ => (
            stage_seconds(s, "correlation"),
            points * s.frames as f64 * 2.0,
        ),
    };
    (wall, n / wall, e, String::new())
}

/// One solver run: the result, its wall time and zone-steps per second.
fn run_solver(
    cfg: &SweepConfig,
    parameter: &str,
    value: &str,
) -> Result<(crate::solver::SimulationResult, f64, f64)> {
    let mut sc = crate::solver::scene::Scene::load(&cfg.scene)?;
    let x: f64 = value
        .parse()
        .map_err(|_| Error::invalid(parameter.to_string(), format!("{value:?} is not a number")))?;
    match parameter {
        "cell_m" => sc.solver.cell_m = x,
        "cfl" => sc.solver.cfl = x,
        _ => {}
    }
    sc.solver.snapshot_times_s.clear();
    sc.validate()?;
    let t = Instant::now();
    let res = crate::solver::simulate(
        &sc,
        &crate::solver::RunOptions {
            show_progress: false,
            threads: Some(cfg.threads),
        },
    )?;
    let wall = t.elapsed().as_secs_f64();
    let s = &res.summary;
    let zone_steps = (s.nx * (s.flyer_rows + s.target_rows) * s.steps) as f64;
    Ok((res, wall, zone_steps / wall))
}

/// Particle velocity of the impact of `flyer` on `target` at `v`, m/s, from their linear
/// Us–up Hugoniots: ρf (C0f + Sf (v − u)) (v − u) = ρt (C0t + St u) u, by bisection.
pub fn impedance_match_up(flyer: (f64, f64, f64), target: (f64, f64, f64), v: f64) -> f64 {
    let (cf, sf, rf) = flyer;
    let (ct, st, rt) = target;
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

/// Errors of the solver rows against the finest mesh at the default CFL and the impedance
/// match.
fn solver_errors(
    cfg: &SweepConfig,
    rows: &mut [SweepRow],
    runs: &[(usize, Option<crate::solver::SimulationResult>)],
) -> Result<()> {
    use crate::solver::material::resolve;
    let sc = crate::solver::scene::Scene::load(&cfg.scene)?;
    let fl = resolve(&sc.impact.flyer, &sc.materials)?;
    let tg = resolve(&sc.target.material, &sc.materials)?;
    let up = impedance_match_up(
        (fl.eos.c0_mps, fl.eos.s, fl.eos.rho0_kgpm3),
        (tg.eos.c0_mps, tg.eos.s, tg.eos.rho0_kgpm3),
        sc.impact.velocity_mps,
    );
    // The reference: the finest cell of the cell_m runs (at the default CFL).
    let reference = runs
        .iter()
        .filter_map(|(i, r)| r.as_ref().map(|r| (*i, r)))
        .filter(|(i, _)| rows[*i].parameter == "cell_m")
        .min_by(|a, b| a.1.summary.cell_m.total_cmp(&b.1.summary.cell_m));
    let ref_metrics = reference.and_then(|(_, r)| crate::solver::profile_metrics(&sc, r).ok());
    for (i, r) in runs {
        let Some(r) = r else { continue };
        let row = &mut rows[*i];
        let m = match crate::solver::profile_metrics(&sc, r) {
            Ok(m) => m,
            Err(e) => {
                row.message = format!("metrics: {e}");
                continue;
            }
        };
        row.errors.insert(
            "ufs_impedance_error_mps".into(),
            m.hugoniot_ufs_mps - 2.0 * up,
        );
        match (reference, &ref_metrics) {
            (Some((ri, rr)), Some(rm)) => {
                if ri == *i {
                    row.message = "reference: the finest mesh".into();
                    continue;
                }
                row.errors.insert(
                    "profile_rms_mps".into(),
                    profile_rms(&r.times_s, &r.ufs_mps, &rr.times_s, &rr.ufs_mps),
                );
                metric_errors(&mut row.errors, &m, rm);
            }
            _ => {
                row.message =
                    "no reference: no cell_m run succeeded, so no error against the finest mesh"
                        .into();
            }
        }
    }
    Ok(())
}

/// RMS of `a(t) − b(t)` over `a`'s times inside `b`'s span (`b` linearly interpolated).
fn profile_rms(ta: &[f64], a: &[f64], tb: &[f64], b: &[f64]) -> f64 {
    let (mut s, mut n) = (0.0, 0usize);
    for (&t, &x) in ta.iter().zip(a) {
        let k = tb.partition_point(|&u| u < t);
        if k == 0 || k >= tb.len() {
            if k < tb.len() && (tb[k] - t).abs() < 1e-15 {
                s += (x - b[k]).powi(2);
                n += 1;
            }
            continue;
        }
        let f = (t - tb[k - 1]) / (tb[k] - tb[k - 1]);
        let y = b[k - 1] + f * (b[k] - b[k - 1]);
        s += (x - y).powi(2);
        n += 1;
    }
    if n == 0 {
        f64::NAN
    } else {
        (s / n as f64).sqrt()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn impedance_match_of_like_plates_is_half_the_velocity() {
        // Symmetric impact: up = v / 2 exactly.
        let up = impedance_match_up((2600.0, 1.5, 1186.0), (2600.0, 1.5, 1186.0), 500.0);
        assert!((up - 250.0).abs() < 1e-9);
    }

    #[test]
    fn profile_rms_of_a_shifted_copy_is_the_shift() {
        let t: Vec<f64> = (0..50).map(|k| k as f64 * 1e-9).collect();
        let a: Vec<f64> = t.iter().map(|x| 1e9 * x).collect();
        let b: Vec<f64> = a.iter().map(|x| x + 3.0).collect();
        assert!((profile_rms(&t, &a, &t, &b) - 3.0).abs() < 1e-9);
    }

    #[test]
    fn families_and_distortion_names_parse() {
        assert_eq!(
            Family::parse_list("filter,dic").unwrap(),
            vec![Family::Dic, Family::Filter]
        );
        assert_eq!(Family::parse_list("all").unwrap().len(), 5);
        assert!(Family::parse_list("dics").is_err());
        assert_eq!(
            distortion_mask("k1+p2"),
            Some([true, false, false, true, false])
        );
        assert_eq!(
            distortion_name([true, true, true, true, false]),
            "k1+k2+p1+p2"
        );
        assert!(distortion_mask("k4").is_none());
    }
}
