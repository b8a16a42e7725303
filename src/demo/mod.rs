//! The closed loop, `shockdic demo`: a scene file through every stage and back to its truth.
//!
//! ```text
//! scene ─► synth (solver when `source = "solver"`, render) ─► calibrate (dot-grid views)
//!       ─► process (pipeline) ─► report --truth ─► one table of wall times and errors
//! ```
//! This is the only module that uses both sides: it builds the [`Experiment`] once (running
//! the solver once), renders it, then runs the measuring side exactly as the commands do —
//! `calibrate` sees only the rendered views, `process` only the frames and the calibration
//! it was given — and compares each stage's output with the truth:
//!
//! - **calibration** against `EXPDIR/truth/calib.json`: fx (%, the larger of the two cameras),
//!   the baseline |T| (%), the stereo rotation (the angle of `R_measured · R_trueᵀ`, °), and the
//!   RMS reprojection error (px);
//! - **displacement and velocity** against the renderer's motion at each point's material
//!   position ([`validate::field_errors`]): U, V, W RMS (µm and px through the scene's scale)
//!   and Vz, Vx, Vy RMS on the rise (true Vz between 10 % and 90 % of the point's maximum)
//!   and on the plateau (≥ 90 %), raw and filtered;
//! - **metrics** of the measured macroscale profile (`OUT/report.json`) against those of the
//!   truth sampled at the same points (`stats.json`'s `truth.metrics`);
//! - **mesoscale**: the normalised histogram width at each time of interest, the arrival
//!   spread (P5–P95) and the mean transverse peak, measured against truth (`stats.json`).
//!
//! Output: `DIR/experiment/` (synth), `DIR/experiment/calib.json`, `DIR/process/`,
//! `DIR/process/report/`, and the table as `DIR/demo.json` (unit-suffixed keys) and
//! `DIR/demo.md`.

use std::path::{Path, PathBuf};
use std::time::Instant;

use nalgebra::Matrix3;
use serde::Serialize;
use serde_json::Value;

use crate::calibration::camera::CalibrationFile;
use crate::calibration::{calibrate_dir, CalibrationConfig, Target};
use crate::pipeline::{process, ProcessConfig};
use crate::report::{report, ReportConfig, TruthChoice};
use crate::synthetic::experiment::{synth_experiment, Experiment, SynthOptions, SynthSummary};
use crate::synthetic::scene::RenderScene;
use crate::synthetic::validate::{self, FieldErrors};
use crate::{Error, Result};

/// Configuration of [`demo`].
#[derive(Debug, Clone)]
pub struct DemoConfig {
    /// Scene file (TOML) with a `[calibration]` block and two cameras.
    pub scene: PathBuf,
    /// Output folder (created).
    pub output: PathBuf,
    /// Progress bars on stderr.
    pub progress: bool,
}

impl Default for DemoConfig {
    fn default() -> Self {
        DemoConfig {
            scene: PathBuf::from("synthetic/demo.toml"),
            output: PathBuf::from("target/demo"),
            progress: false,
        }
    }
}

impl DemoConfig {
    /// Check the scene before anything runs: it exists, parses, has a `[calibration]` block
    /// and two cameras. Returns the parsed scene.
    pub fn validate(&self) -> Result<RenderScene> {
        if !self.scene.is_file() {
            return Err(Error::io(
                &self.scene,
                std::io::Error::new(
                    std::io::ErrorKind::NotFound,
                    "scene file not found (the bundled ones are synthetic/demo.toml and synthetic/demo-quick.toml)",
                ),
            ));
        }
        let (scene, _) = RenderScene::load(&self.scene)?;
        if scene.calibration.is_none() {
            return Err(Error::format(
                &self.scene,
                "the demo calibrates from rendered dot-grid views: add a [calibration] block (target, views, max_tilt_deg, seed)",
            ));
        }
        if scene.cameras.count != 2 {
            return Err(Error::format(
                &self.scene,
                format!(
                    "the demo needs a stereo rig: [cameras] count = {}, expected 2",
                    scene.cameras.count
                ),
            ));
        }
        Ok(scene)
    }
}

/// A measured value beside its truth; `error` is measured − truth.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Compared {
    /// Measured.
    pub measured: f64,
    /// Truth.
    pub truth: f64,
    /// Measured − truth.
    pub error: f64,
}

impl Compared {
    fn new(measured: f64, truth: f64) -> Self {
        Compared {
            measured,
            truth,
            error: measured - truth,
        }
    }
}

/// Wall time of each stage, s.
#[derive(Debug, Clone, Serialize)]
pub struct StageTimes {
    /// Solver (when the scene runs it) and scene set-up.
    pub solver_s: f64,
    /// Rendering of frames, calibration views and truth.
    pub render_s: f64,
    /// Calibration from the rendered views.
    pub calibrate_s: f64,
    /// `process`.
    pub process_s: f64,
    /// Displacement and velocity comparison with the truth (the renderer's motion
    /// evaluated at every point and frame).
    pub compare_s: f64,
    /// `report --truth`.
    pub report_s: f64,
    /// The whole loop.
    pub total_s: f64,
}

/// Calibration against the true cameras.
#[derive(Debug, Clone, Serialize)]
pub struct CalibrationErrors {
    /// fx error of each camera, %.
    pub fx_error_percent_per_camera: Vec<f64>,
    /// The larger |fx error| of the cameras, %.
    pub fx_error_percent: f64,
    /// Baseline |T| error, %.
    pub baseline_error_percent: f64,
    /// Angle of the rotation between the measured and the true stereo rotation, degrees.
    pub stereo_rotation_error_deg: f64,
    /// Stereo angle, measured and true, degrees.
    pub stereo_angle_deg: Compared,
    /// RMS reprojection error of the bundle adjustment, px.
    pub rms_reprojection_px: f64,
    /// Views used and skipped.
    pub views: usize,
    /// Views skipped by detection.
    pub skipped: usize,
}

/// Displacement errors, each in metres-derived µm and in pixels through the scene's scale.
#[derive(Debug, Clone, Serialize)]
pub struct DisplacementErrors {
    /// U RMS error, µm.
    pub u_rms_um: f64,
    /// V RMS error, µm.
    pub v_rms_um: f64,
    /// W RMS error, µm.
    pub w_rms_um: f64,
    /// U RMS error, px.
    pub u_rms_px: f64,
    /// V RMS error, px.
    pub v_rms_px: f64,
    /// W RMS error, px.
    pub w_rms_px: f64,
    /// Points compared (valid in every frame).
    pub points: usize,
}

/// Velocity errors by component (`vz`, `vx`, `vy`), phase and filtering, m/s.
#[derive(Debug, Clone, Serialize)]
pub struct VelocityErrors {
    /// Normal velocity.
    pub vz: validate::PhaseErrors,
    /// In-plane x.
    pub vx: validate::PhaseErrors,
    /// In-plane y.
    pub vy: validate::PhaseErrors,
    /// Point-frames on the rise.
    pub rise_samples: usize,
    /// Point-frames on the plateau.
    pub plateau_samples: usize,
}

/// Shock metrics of the measured profile against the truth's.
#[derive(Debug, Clone, Serialize)]
pub struct MetricsErrors {
    /// Arrival time, s.
    pub arrival_time_s: Compared,
    /// 10–90 rise time, s.
    pub rise_time_s: Compared,
    /// Plateau free-surface velocity, m/s.
    pub ufs_mps: Compared,
    /// Shock velocity, m/s.
    pub shock_velocity_mps: Compared,
    /// Hugoniot stress, Pa.
    pub stress_pa: Compared,
    /// Strain rate, 1/s.
    pub strain_rate_per_s: Compared,
}

/// The normalised histogram width at one time of interest.
#[derive(Debug, Clone, Serialize)]
pub struct HistogramWidth {
    /// Time, s.
    pub time_s: f64,
    /// Raw Vz against the truth's Vz (std / mean).
    pub raw: Compared,
    /// Filtered Vz against the truth's Vz.
    pub filtered: Compared,
}

/// Mesoscale statistics against the truth's.
#[derive(Debug, Clone, Serialize)]
pub struct MesoErrors {
    /// Histogram widths at the times of interest where both the measured and the true
    /// histogram exist.
    pub histogram_std_normalized: Vec<HistogramWidth>,
    /// Times of interest left out: a histogram was skipped (its mean too close to zero,
    /// before the shock arrives), s.
    pub histogram_skipped_s: Vec<f64>,
    /// P5–P95 spread of the point arrival times, s.
    pub arrival_p05_p95_s: Compared,
    /// Peak of the mean transverse velocity, m/s.
    pub transverse_peak_mps: Compared,
}

/// Everything the demo measured: `DIR/demo.json`.
#[derive(Debug, Clone, Serialize)]
pub struct DemoReport {
    /// The scene file.
    pub scene: PathBuf,
    /// The output folder.
    pub output: PathBuf,
    /// Frames per camera, image size, points × frames processed.
    pub frames: usize,
    /// Image size, px.
    pub image_px: [usize; 2],
    /// Scale at the specimen, m/px.
    pub scale_m_per_px: f64,
    /// DIC grid `[x, y]` points.
    pub grid: [usize; 2],
    /// Fraction of point-frames valid.
    pub valid_fraction: f64,
    /// Whether the motion came from the solver.
    pub solver: bool,
    /// Wall times.
    pub wall: StageTimes,
    /// Calibration.
    pub calibration: CalibrationErrors,
    /// Displacement.
    pub displacement: DisplacementErrors,
    /// Velocity.
    pub velocity: VelocityErrors,
    /// Shock metrics.
    pub metrics: MetricsErrors,
    /// Mesoscale statistics.
    pub mesoscale: MesoErrors,
}

fn rotation(s: &[[f64; 3]; 3]) -> Matrix3<f64> {
    Matrix3::from_fn(|i, j| s[i][j])
}

pub(crate) fn calibration_errors(
    measured: &CalibrationFile,
    truth: &CalibrationFile,
    truth_path: &Path,
) -> Result<CalibrationErrors> {
    let (ms, ts) = match (&measured.stereo, &truth.stereo) {
        (Some(m), Some(t)) => (m, t),
        _ => {
            return Err(Error::format(
                truth_path,
                "the demo compares a stereo calibration: no `stereo` block",
            ))
        }
    };
    let fx: Vec<f64> = measured
        .cameras
        .iter()
        .zip(&truth.cameras)
        .map(|(m, t)| 100.0 * (m.fx / t.fx - 1.0))
        .collect();
    let norm = |t: &[f64; 3]| t.iter().map(|x| x * x).sum::<f64>().sqrt();
    let dr = rotation(&ms.r) * rotation(&ts.r).transpose();
    let cos = ((dr.trace() - 1.0) / 2.0).clamp(-1.0, 1.0);
    Ok(CalibrationErrors {
        fx_error_percent: fx.iter().fold(0.0, |a: f64, b| a.max(b.abs())),
        fx_error_percent_per_camera: fx,
        baseline_error_percent: 100.0 * (norm(&ms.t) / norm(&ts.t) - 1.0),
        stereo_rotation_error_deg: cos.acos().to_degrees(),
        stereo_angle_deg: Compared::new(
            measured.stereo_angle_deg.unwrap_or(f64::NAN),
            truth.stereo_angle_deg.unwrap_or(f64::NAN),
        ),
        rms_reprojection_px: measured.rms_px,
        views: measured.views.len(),
        skipped: measured.skipped.len(),
    })
}

fn num(v: &Value) -> f64 {
    v.as_f64().unwrap_or(f64::NAN)
}

fn metrics_errors(stats: &Value) -> MetricsErrors {
    let (m, t) = (&stats["metrics"], &stats["truth"]["metrics"]);
    let c = |k: &str| Compared::new(num(&m[k]), num(&t[k]));
    MetricsErrors {
        arrival_time_s: c("arrival_time_s"),
        rise_time_s: c("rise_time_s"),
        ufs_mps: c("hugoniot_ufs_mps"),
        shock_velocity_mps: c("shock_velocity_mps"),
        stress_pa: c("stress_pa"),
        strain_rate_per_s: c("strain_rate_per_s"),
    }
}

fn meso_errors(stats: &Value) -> MesoErrors {
    let truth = &stats["truth"];
    let empty = Vec::new();
    let hist = |s: &Value| s["histograms"].as_array().cloned().unwrap_or_default();
    let (mh, th) = (hist(stats), hist(truth));
    let width = |list: &[Value], t: f64, field: &str| {
        list.iter()
            .find(|h| num(&h["time_s"]) == t && h["field"].as_str() == Some(field))
            .map_or(f64::NAN, |h| num(&h["std_normalized"]))
    };
    let times: Vec<f64> = stats["times_s"]
        .as_array()
        .unwrap_or(&empty)
        .iter()
        .map(num)
        .collect();
    let (mut histogram_std_normalized, mut histogram_skipped_s) = (Vec::new(), Vec::new());
    for &t in &times {
        let tw = width(&th, t, "Vz");
        let h = HistogramWidth {
            time_s: t,
            raw: Compared::new(width(&mh, t, "Vz"), tw),
            filtered: Compared::new(width(&mh, t, "Vz_filtered"), tw),
        };
        if h.raw.error.is_finite() && h.filtered.error.is_finite() {
            histogram_std_normalized.push(h);
        } else {
            histogram_skipped_s.push(t);
        }
    }
    MesoErrors {
        histogram_std_normalized,
        histogram_skipped_s,
        arrival_p05_p95_s: Compared::new(
            num(&stats["arrival"]["p05_p95_s"]),
            num(&truth["arrival"]["p05_p95_s"]),
        ),
        transverse_peak_mps: Compared::new(
            num(&stats["transverse"]["peak_mps"]),
            num(&truth["transverse"]["peak_mps"]),
        ),
    }
}

pub(crate) fn mkdir(p: &Path) -> Result<()> {
    std::fs::create_dir_all(p).map_err(|e| Error::io(p, e))
}

/// Render the experiment `exp` (read from the scene file `scene`, whose text is `text`) into
/// `expdir` once, with the default synth options; shared with `sweep`.
pub(crate) fn render_experiment(
    exp: &Experiment,
    text: &str,
    scene: &Path,
    expdir: &Path,
    progress: bool,
) -> Result<SynthSummary> {
    synth_experiment(
        exp,
        text,
        scene,
        expdir,
        &SynthOptions {
            show_progress: progress,
            ..SynthOptions::default()
        },
    )
}

/// The dot-grid target the scene's `[calibration]` block names (relative to the scene
/// file's folder); shared with `sweep`.
pub(crate) fn scene_target(scene_path: &Path, scene: &RenderScene) -> Result<Target> {
    scene
        .calibration
        .as_ref()
        .ok_or_else(|| Error::format(scene_path, "no [calibration] block"))?
        .load_target(scene_path)
}

/// The closed loop's calibration settings: the defaults, as `shockdic calibrate
/// --fix-principal-point`; shared with `sweep`.
pub(crate) fn loop_calibration_config(progress: bool) -> CalibrationConfig {
    let mut ccfg = CalibrationConfig {
        show_progress: progress,
        ..CalibrationConfig::default()
    };
    // The study's narrow field of view (≈ 1.7°) cannot determine the principal point.
    ccfg.bundle.fix_principal_point = true;
    ccfg
}

/// Run the closed loop of `cfg` (see the module docs) and write `demo.json` and `demo.md`.
pub fn demo(cfg: &DemoConfig) -> Result<DemoReport> {
    let scene = cfg.validate()?;
    let start = Instant::now();
    let out = &cfg.output;
    mkdir(out)?;
    let expdir = out.join("experiment");
    let procdir = out.join("process");

    // synth: the experiment once (the solver runs here), then its rendering.
    let t = Instant::now();
    let (exp, text) = Experiment::from_file(&cfg.scene, cfg.progress)?;
    let solver_s = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let synth = render_experiment(&exp, &text, &cfg.scene, &expdir, cfg.progress)?;
    let render_s = t.elapsed().as_secs_f64();

    // calibrate: from the rendered views only, as `shockdic calibrate --fix-principal-point`.
    let t = Instant::now();
    let target = scene_target(&cfg.scene, &scene)?;
    let ccfg = loop_calibration_config(cfg.progress);
    let calib = calibrate_dir(&expdir.join("calib"), &target, &ccfg)?;
    let calib_path = expdir.join("calib.json");
    calib.save(&calib_path)?;
    let calibrate_s = t.elapsed().as_secs_f64();
    let truth_calib_path = expdir.join("truth").join("calib.json");
    let truth_calib = CalibrationFile::load(&truth_calib_path)?;
    let calibration = calibration_errors(&calib, &truth_calib, &truth_calib_path)?;

    // process.
    let t = Instant::now();
    let pcfg = ProcessConfig {
        progress: cfg.progress,
        ..ProcessConfig::default()
    };
    let summary = process(&expdir, &calib_path, &procdir, &pcfg, |_| {})?;
    let process_s = t.elapsed().as_secs_f64();

    // displacement and velocity against the motion at each point.
    let t = Instant::now();
    let fe: FieldErrors = validate::field_errors(&exp, &expdir, &procdir)?;
    let compare_s = t.elapsed().as_secs_f64();
    let scale = scene.cameras.scale_m_per_px;
    let [u, v, w] = fe.displacement_rms_m;
    let displacement = DisplacementErrors {
        u_rms_um: u * 1e6,
        v_rms_um: v * 1e6,
        w_rms_um: w * 1e6,
        u_rms_px: u / scale,
        v_rms_px: v / scale,
        w_rms_px: w / scale,
        points: fe.points,
    };
    let [vx, vy, vz] = fe.velocity;
    let velocity = VelocityErrors {
        vz,
        vx,
        vy,
        rise_samples: fe.samples[0],
        plateau_samples: fe.samples[1],
    };

    // report with truth.
    let t = Instant::now();
    let rep = report(
        std::slice::from_ref(&procdir),
        &ReportConfig {
            truth: TruthChoice::Dir(expdir.join("truth")),
            progress: cfg.progress,
            ..ReportConfig::default()
        },
    )?;
    let report_s = t.elapsed().as_secs_f64();

    let r = DemoReport {
        scene: cfg.scene.clone(),
        output: out.clone(),
        frames: synth.frames,
        image_px: [scene.cameras.width_px, scene.cameras.height_px],
        scale_m_per_px: scale,
        grid: summary.grid,
        valid_fraction: summary.valid_fraction,
        solver: synth.solver,
        wall: StageTimes {
            solver_s,
            render_s,
            calibrate_s,
            process_s,
            compare_s,
            report_s,
            total_s: start.elapsed().as_secs_f64(),
        },
        calibration,
        displacement,
        velocity,
        metrics: metrics_errors(&rep.stats),
        mesoscale: meso_errors(&rep.stats),
    };
    let json_path = out.join("demo.json");
    let text =
        serde_json::to_string_pretty(&r).map_err(|e| Error::invalid("demo.json", e.to_string()))?;
    crate::io::write_atomic(&json_path, text)?;
    let md_path = out.join("demo.md");
    let md = format!(
        "# shockdic demo: {}\n\n{}\n",
        cfg.scene.display(),
        r.table()
    );
    crate::io::write_atomic(&md_path, md)?;
    Ok(r)
}

/// One row of the table.
struct Row {
    stage: &'static str,
    wall: String,
    quantity: String,
    measured: String,
    truth: String,
    error: String,
}

fn f(x: f64, digits: usize) -> String {
    if x.is_finite() {
        format!("{x:.digits$}")
    } else {
        "—".into()
    }
}

fn signed(x: f64, digits: usize) -> String {
    if x.is_finite() {
        format!("{x:+.digits$}")
    } else {
        "—".into()
    }
}

impl DemoReport {
    /// The table (Markdown, aligned for a terminal): per stage its wall time and its errors
    /// against truth; units in each row's quantity.
    pub fn table(&self) -> String {
        let mut rows: Vec<Row> = Vec::new();
        let mut push = |stage: &'static str,
                        wall: Option<f64>,
                        quantity: String,
                        measured: String,
                        truth: String,
                        error: String| {
            rows.push(Row {
                stage,
                wall: wall.map_or(String::new(), |w| f(w, 1)),
                quantity,
                measured,
                truth,
                error,
            });
        };
        let w = &self.wall;
        push(
            "solver",
            Some(w.solver_s),
            if self.solver {
                "2-D free surface".into()
            } else {
                "analytic motion (no solver)".into()
            },
            String::new(),
            String::new(),
            String::new(),
        );
        push(
            "synth",
            Some(w.render_s),
            format!(
                "2 × {} frames of {}×{} px, views, truth",
                self.frames, self.image_px[0], self.image_px[1]
            ),
            String::new(),
            String::new(),
            String::new(),
        );
        let c = &self.calibration;
        let cw = Some(w.calibrate_s);
        push(
            "calibration",
            cw,
            "fx error, worse camera (%)".into(),
            String::new(),
            String::new(),
            f(c.fx_error_percent, 3),
        );
        push(
            "calibration",
            None,
            "baseline ‖T‖ error (%)".into(),
            String::new(),
            String::new(),
            signed(c.baseline_error_percent, 3),
        );
        push(
            "calibration",
            None,
            "stereo rotation error (°)".into(),
            String::new(),
            String::new(),
            f(c.stereo_rotation_error_deg, 3),
        );
        push(
            "calibration",
            None,
            "stereo angle (°)".into(),
            f(c.stereo_angle_deg.measured, 3),
            f(c.stereo_angle_deg.truth, 3),
            signed(c.stereo_angle_deg.error, 3),
        );
        push(
            "calibration",
            None,
            "RMS reprojection (px)".into(),
            f(c.rms_reprojection_px, 4),
            String::new(),
            String::new(),
        );
        push(
            "process",
            Some(w.process_s),
            format!(
                "{}×{} points × {} frames, {:.1} % valid",
                self.grid[0],
                self.grid[1],
                self.frames,
                100.0 * self.valid_fraction
            ),
            String::new(),
            String::new(),
            String::new(),
        );
        let d = &self.displacement;
        let mut first = Some(w.compare_s);
        for (name, um, px) in [
            ("U", d.u_rms_um, d.u_rms_px),
            ("V", d.v_rms_um, d.v_rms_px),
            ("W", d.w_rms_um, d.w_rms_px),
        ] {
            push(
                "displacement",
                first.take(),
                format!("{name} RMS error (µm / px)"),
                String::new(),
                String::new(),
                format!("{} / {}", f(um, 2), f(px, 4)),
            );
        }
        let v = &self.velocity;
        for (name, p) in [("Vz", &v.vz), ("Vx", &v.vx), ("Vy", &v.vy)] {
            for (phase, raw, fil) in [
                ("rise", p.rise_rms_mps, p.rise_filtered_rms_mps),
                ("plateau", p.plateau_rms_mps, p.plateau_filtered_rms_mps),
            ] {
                push(
                    "velocity",
                    None,
                    format!("{name} RMS error on the {phase}, raw / filtered (m/s)"),
                    String::new(),
                    String::new(),
                    format!("{} / {}", f(raw, 2), f(fil, 2)),
                );
            }
        }
        push(
            "report",
            Some(w.report_s),
            "mesoscale statistics and figures, with truth".into(),
            String::new(),
            String::new(),
            String::new(),
        );
        let m = &self.metrics;
        for (name, x, k, dg) in [
            ("arrival (ns)", &m.arrival_time_s, 1e9, 1),
            ("10–90 rise time (ns)", &m.rise_time_s, 1e9, 1),
            ("plateau ufs (m/s)", &m.ufs_mps, 1.0, 1),
            ("shock velocity Us (m/s)", &m.shock_velocity_mps, 1.0, 0),
            ("stress σ (GPa)", &m.stress_pa, 1e-9, 4),
            ("strain rate (1/µs)", &m.strain_rate_per_s, 1e-6, 4),
        ] {
            push(
                "metrics",
                None,
                name.into(),
                f(x.measured * k, dg),
                f(x.truth * k, dg),
                signed(x.error * k, dg),
            );
        }
        let me = &self.mesoscale;
        for h in &me.histogram_std_normalized {
            push(
                "mesoscale",
                None,
                format!(
                    "Vz histogram std/mean at {:.0} ns, raw / filtered",
                    h.time_s * 1e9
                ),
                format!("{} / {}", f(h.raw.measured, 4), f(h.filtered.measured, 4)),
                f(h.raw.truth, 4),
                format!(
                    "{} / {}",
                    signed(h.raw.error, 4),
                    signed(h.filtered.error, 4)
                ),
            );
        }
        push(
            "mesoscale",
            None,
            "arrival spread P5–P95 (ns)".into(),
            f(me.arrival_p05_p95_s.measured * 1e9, 1),
            f(me.arrival_p05_p95_s.truth * 1e9, 1),
            signed(me.arrival_p05_p95_s.error * 1e9, 1),
        );
        push(
            "mesoscale",
            None,
            "mean transverse peak (m/s)".into(),
            f(me.transverse_peak_mps.measured, 2),
            f(me.transverse_peak_mps.truth, 2),
            signed(me.transverse_peak_mps.error, 2),
        );
        push(
            "total",
            Some(w.total_s),
            "the whole loop".into(),
            String::new(),
            String::new(),
            String::new(),
        );
        let header = [
            "stage",
            "wall (s)",
            "quantity",
            "measured",
            "truth",
            "error (measured − truth)",
        ];
        let cells: Vec<[String; 6]> = rows
            .into_iter()
            .map(|r| {
                [
                    r.stage.into(),
                    r.wall,
                    r.quantity,
                    r.measured,
                    r.truth,
                    r.error,
                ]
            })
            .collect();
        let mut width = header.map(|h| h.chars().count());
        for r in &cells {
            for (wd, c) in width.iter_mut().zip(r) {
                *wd = (*wd).max(c.chars().count());
            }
        }
        let line = |cols: [&str; 6]| {
            let mut s = String::from("|");
            for (i, c) in cols.iter().enumerate() {
                let pad = width[i] - c.chars().count();
                if i == 1 || i >= 3 {
                    s.push_str(&format!(" {}{} |", " ".repeat(pad), c));
                } else {
                    s.push_str(&format!(" {}{} |", c, " ".repeat(pad)));
                }
            }
            s.push('\n');
            s
        };
        let mut s = line(header);
        let mut sep = String::from("|");
        for (i, wd) in width.iter().enumerate() {
            let dashes = "-".repeat(*wd);
            if i == 1 || i >= 3 {
                sep.push_str(&format!("-{dashes}:|"));
            } else {
                sep.push_str(&format!(" {dashes} |"));
            }
        }
        s.push_str(&sep);
        s.push('\n');
        for r in &cells {
            s.push_str(&line([&r[0], &r[1], &r[2], &r[3], &r[4], &r[5]]));
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::calibration::camera::{Camera, Pose, StereoExtrinsics};
    use nalgebra::Vector3;

    fn rig(fx: f64, angle_deg: f64, baseline_m: f64) -> CalibrationFile {
        let pose = Pose::from_rvec(
            Vector3::new(0.0, angle_deg.to_radians(), 0.0),
            Vector3::new(-baseline_m, 0.0, 0.0),
        );
        CalibrationFile {
            cameras: vec![Camera::pinhole(fx, fx, 200, 150); 2],
            stereo: Some(StereoExtrinsics::from_pose(&pose)),
            rms_px: 0.01,
            camera_rms_px: Vec::new(),
            spacing_check: None,
            views: Vec::new(),
            std: Default::default(),
            stereo_angle_deg: Some(angle_deg),
            skipped: Vec::new(),
            warnings: Vec::new(),
            solver: String::new(),
            free_distortion: Vec::new(),
            notes: Vec::new(),
        }
    }

    /// Rounding of the rotation angle through `acos` near 1, degrees.
    const ANGLE_TOL_DEG: f64 = 1e-6;

    #[test]
    fn calibration_errors_are_the_known_offsets() {
        let truth = rig(13_660.0, 15.6, 0.26);
        let measured = rig(13_660.0 * 1.002, 15.7, 0.26 * 0.999);
        let e = calibration_errors(&measured, &truth, Path::new("truth.json")).unwrap();
        assert!((e.fx_error_percent - 0.2).abs() < 1e-9);
        assert!((e.baseline_error_percent + 0.1).abs() < 1e-9);
        assert!((e.stereo_rotation_error_deg - 0.1).abs() < ANGLE_TOL_DEG);
        assert!((e.stereo_angle_deg.error - 0.1).abs() < 1e-12);
        let same = calibration_errors(&truth, &truth, Path::new("truth.json")).unwrap();
        assert!(same.stereo_rotation_error_deg < ANGLE_TOL_DEG);
    }

    #[test]
    fn meso_rows_skip_times_without_a_truth_histogram() {
        let h = |t: f64, field: &str, w: f64| json_hist(t, field, w);
        let stats = serde_json::json!({
            "times_s": [1e-6, 2e-6],
            "histograms": [h(1e-6, "Vz", 0.5), h(1e-6, "Vz_filtered", 0.4),
                           h(2e-6, "Vz", 0.1), h(2e-6, "Vz_filtered", 0.08)],
            "arrival": {"p05_p95_s": 3e-7},
            "transverse": {"peak_mps": 50.0},
            "truth": {
                "histograms": [h(2e-6, "Vz", 0.2)],
                "arrival": {"p05_p95_s": 4e-7},
                "transverse": {"peak_mps": 80.0},
            },
        });
        let m = meso_errors(&stats);
        assert_eq!(m.histogram_skipped_s, vec![1e-6]);
        assert_eq!(m.histogram_std_normalized.len(), 1);
        assert!((m.histogram_std_normalized[0].raw.error + 0.1).abs() < 1e-12);
        assert!((m.histogram_std_normalized[0].filtered.error + 0.12).abs() < 1e-12);
        assert!((m.transverse_peak_mps.error + 30.0).abs() < 1e-12);
    }

    fn json_hist(t: f64, field: &str, w: f64) -> Value {
        serde_json::json!({"time_s": t, "field": field, "std_normalized": w})
    }
}
