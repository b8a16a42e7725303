//! The stage sequence of `shockdic process`: the one place that knows the order.
//!
//! ```text
//! frames/cam0, frames/cam1 ─► track (correlation, seeded frame to frame)
//!   ─► triangulate (specimen frame) ─► velocities (spline per point)
//!   ─► non-local filter ─► macroscale window ─► profile.csv, report.json
//! ```
//! The output layout is fixed (README, "`shockdic process`"): `OUT/fields/` (or
//! `OUT/fields.h5`), `OUT/profile.csv`, `OUT/report.json`, `OUT/process.json`.

pub mod batch;
pub mod experiment;
pub mod planar;
pub mod sanity;
pub mod track;

use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::Serialize;

use crate::calibration::CalibrationFile;
use crate::correlation::CorrelationConfig;
use crate::filter::{non_local_means, NonLocalConfig};
use crate::io::bundle::{create_bundle, AttrValue, BundleFormat, DataView, ResultsWriter};
use crate::kinematics::{
    smooth_into, velocities, DisplacementSeries, PointVelocityStatus, Smoothing, SplineConfig,
    SplineWorkspace, VelocityConfig,
};
use crate::metrics::{analyze, MetricsConfig, ShockMetrics};
use crate::skipped::Skipped;
use crate::triangulation::{TriangulationConfig, Triangulator};
use crate::{Error, Result};

pub use experiment::ExperimentInfo;
pub use planar::{process_2d, PlanarSummary};
pub use track::{TrackOptions, Tracked};

/// Status codes of the `status` field (`[frame][y][x]`, u8).
pub mod status {
    /// Valid: tracked in both cameras and triangulated.
    pub const OK: u8 = 0;
    /// cam0 reference → cam0 frame: correlation failed.
    pub const CAM0_FAILED: u8 = 1;
    /// cam0 reference → cam1 frame (the stereo match): correlation failed.
    pub const CAM1_FAILED: u8 = 2;
    /// Triangulation failed (undistortion, geometry or Gauss–Newton).
    pub const TRIANGULATION_FAILED: u8 = 3;
    /// RMS reprojection error above the limit (an inconsistent stereo match).
    pub const REPROJECTION: u8 = 4;
    /// The point was not reconstructed in the reference frame.
    pub const NO_REFERENCE: u8 = 5;
    /// Too few valid frames for the point's velocity spline, or its fit failed.
    pub const NO_VELOCITY: u8 = 6;
    /// Names of the codes, for files and reports.
    pub const NAMES: [&str; 7] = [
        "ok",
        "cam0_failed",
        "cam1_failed",
        "triangulation_failed",
        "reprojection",
        "no_reference",
        "no_velocity",
    ];
}

/// Configuration of [`process`].
#[derive(Debug, Clone, PartialEq)]
pub struct ProcessConfig {
    /// Subset correlation (subset, step, ROI, thresholds, threads) for both cameras.
    pub correlation: CorrelationConfig,
    /// FFT-CC search radius for the stereo match of the reference frames, px.
    pub stereo_search_px: usize,
    /// Triangulation settings.
    pub triangulation: TriangulationConfig,
    /// Velocity (spline) settings.
    pub velocity: VelocityConfig,
    /// Non-local filter of the velocity fields.
    pub filter: NonLocalConfig,
    /// Side of the square macroscale window at the specimen origin, m.
    pub window_m: f64,
    /// Results bundle format.
    pub format: BundleFormat,
    /// Sample thickness, m (overrides `experiment.toml`).
    pub thickness_m: Option<f64>,
    /// Initial density, kg/m³ (overrides `experiment.toml`).
    pub rho0_kgpm3: Option<f64>,
    /// Hugoniot C0, m/s (overrides `experiment.toml`).
    pub c0_mps: Option<f64>,
    /// Hugoniot S (overrides `experiment.toml`).
    pub s: Option<f64>,
    /// Flyer–target contact time, s.
    pub contact_time_s: f64,
    /// Correlate only the points of the macroscale window (after the reference's stereo
    /// match on the whole grid, which fixes the specimen frame) and write the profile and
    /// the metrics, not the fields (`--macro-only`).
    pub macro_only: bool,
    /// Progress bars on stderr.
    pub progress: bool,
    /// Plausibility guards ([`crate::guards`]) on experiment.toml, the sample's
    /// properties, the window and the metrics; `false` is `--no-guards`.
    pub guards: bool,
    /// File-name suffixes of the two cameras in a one-folder layout (`--cam-suffix`;
    /// overrides experiment.toml's `cam_suffix`; see [`crate::io::layout`]).
    pub cam_suffix: Option<[String; 2]>,
}

impl Default for ProcessConfig {
    fn default() -> Self {
        ProcessConfig {
            correlation: CorrelationConfig {
                // Every frame is seeded from the last two, so IC-GN starts within the noise
                // and the update criterion (subset-corner motion, gradients × half-width)
                // only polishes at the noise level. Measured on synthetic/small-plane-wave:
                // 0.01 / 0.03 / 0.05 px give 2.00 / 1.86 / 1.43 iterations per point and a
                // per-point Vz plateau error of 15.41 / 15.45 / 15.68 m/s, identical profile
                // metrics; 0.05 cuts the correlation time by a fifth.
                convergence_px: 5e-2,
                ..CorrelationConfig::default()
            },
            stereo_search_px: 48,
            triangulation: TriangulationConfig::default(),
            velocity: VelocityConfig {
                // σ of Vz only: two more full-size fields would cost 2 × 86 MB at study scale.
                sigma_for: [false, false, true],
                // One grid point per decade and 0.01-decade refinement: 2.3× fewer spline
                // solves than the defaults (≈ 26 instead of ≈ 60 per record of 128 frames);
                // the GCV curve of these records is smooth over decades and a 2 % change of
                // λ hardly changes a velocity (tests/process.rs: per-point Vz RMS error
                // 15.37 instead of 15.32 m/s).
                grid_per_decade: 1,
                log10_tolerance: 1e-2,
                ..VelocityConfig::default()
            },
            filter: NonLocalConfig::default(),
            window_m: 5e-3,
            format: BundleFormat::Npy,
            thickness_m: None,
            rho0_kgpm3: None,
            c0_mps: None,
            s: None,
            contact_time_s: 0.0,
            macro_only: false,
            progress: false,
            guards: true,
            cam_suffix: None,
        }
    }
}

impl ProcessConfig {
    /// Check the configuration on its own.
    pub fn validate(&self) -> Result<()> {
        self.correlation.validate()?;
        self.triangulation.validate()?;
        self.velocity.validate()?;
        self.filter.validate()?;
        self.format.ensure_available()?;
        if !(self.window_m.is_finite() && self.window_m > 0.0) {
            return Err(Error::invalid("window_m", "must be a positive length in m"));
        }
        if !self.contact_time_s.is_finite() {
            return Err(Error::invalid("contact_time_s", "must be finite"));
        }
        Ok(())
    }
}

/// Wall time of one stage.
#[derive(Debug, Clone, Serialize)]
pub struct StageTime {
    /// Stage name.
    pub stage: String,
    /// Wall time, s.
    pub seconds: f64,
}

/// The stage log of a run: `stage(name, seconds, &mut timing)` appends a [`StageTime`] and
/// reports it through `on_stage` (the CLI prints the timing lines from it).
fn stage_clock(mut on_stage: impl FnMut(&StageTime)) -> impl FnMut(&str, f64, &mut Vec<StageTime>) {
    move |name: &str, seconds: f64, timing: &mut Vec<StageTime>| {
        let s = StageTime {
            stage: name.into(),
            seconds,
        };
        on_stage(&s);
        timing.push(s);
    }
}

/// The macroscale window.
#[derive(Debug, Clone, Serialize)]
pub struct WindowInfo {
    /// Requested side, m.
    pub side_m: f64,
    /// Points of the window valid in every frame (those averaged).
    pub points: usize,
    /// Points of the window (reconstructed in the reference).
    pub points_in_window: usize,
    /// Extent of the points used, m: `[x0, x1, y0, y1]`.
    pub extent_m: [f64; 4],
    /// λ of the profile's spline, m²·s³.
    pub lambda: f64,
    /// The same λ under a unit-suffixed key, m²·s³.
    pub lambda_m2s3: f64,
}

/// What [`process`] did (also written as `OUT/process.json`).
#[derive(Debug, Clone, Serialize)]
pub struct ProcessSummary {
    /// `"stereo"` (this summary) or `"2d"` ([`PlanarSummary`]).
    pub mode: String,
    /// Whether only the macroscale window was correlated (`--macro-only`).
    pub macro_only: bool,
    /// Grid points tracked through every frame.
    pub points_correlated: usize,
    /// Subset correlations run: point-frames of both cameras, plus the whole grid's
    /// reference stereo match of a `--macro-only` run.
    pub subset_correlations: usize,
    /// Stages left out, with the reason.
    pub skipped: Vec<Skipped>,
    /// Points per row and rows of the grid.
    pub grid: [usize; 2],
    /// Frames.
    pub frames: usize,
    /// Fraction of point-frames with status `ok`.
    pub valid_fraction: f64,
    /// Count of point-frames per status name.
    pub status_counts: std::collections::BTreeMap<String, usize>,
    /// Specimen → cam0: rotation (rows) and origin, m.
    pub specimen_to_cam0: SpecimenPose,
    /// RMS distance of the reference points from the specimen plane, m.
    pub plane_rms_m: f64,
    /// Median RMS reprojection error of the valid point-frames, px.
    pub median_reprojection_px: f64,
    /// Mean IC-GN iterations per valid point (cam0, cam1).
    pub mean_iterations: [f64; 2],
    /// Median over the plateau-free… all valid point-frames of σ(W), m.
    pub median_sigma_w_m: f64,
    /// Median σ(Vz), m/s.
    pub median_sigma_vz_mps: f64,
    /// The macroscale window.
    pub window: WindowInfo,
    /// Wall time per stage.
    pub timing: Vec<StageTime>,
    /// Peak resident memory of the process, bytes (Linux; 0 where unknown).
    pub peak_memory_bytes: u64,
    /// The calibration sanity checks ([`sanity`]): what they measured, which ran, and
    /// which failed but were accepted (`--no-guards`).
    pub calibration_checks: sanity::CalibrationChecks,
    /// The metrics written to report.json; `null` when they failed (see `metrics_error`).
    pub metrics: Option<ShockMetrics>,
    /// Why there are no metrics (the profile and the fields are still written).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub metrics_error: Option<String>,
    /// Output files.
    pub outputs: Vec<String>,
}

/// Specimen → cam0 transform `X_cam0 = R · X_spec + T`.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct SpecimenPose {
    /// Rotation, rows.
    #[serde(rename = "R")]
    pub r: [[f64; 3]; 3],
    /// Origin in cam0's frame, m.
    #[serde(rename = "T")]
    pub t: [f64; 3],
}

/// What [`run`] did: a stereo or a 2-D run.
#[derive(Debug, Clone)]
pub enum ProcessOutcome {
    /// Two cameras ([`process`]).
    Stereo(Box<ProcessSummary>),
    /// One camera ([`process_2d`]).
    Planar(Box<PlanarSummary>),
}

/// `shockdic process`: a single-camera experiment (no `frames/cam1`, or `cameras = 1`)
/// runs [`process_2d`], which needs no calibration; a stereo one runs [`process`] with the
/// calibration `calib_path`.
pub fn run(
    expdir: &Path,
    calib_path: Option<&Path>,
    out: &Path,
    cfg: &ProcessConfig,
    on_stage: impl FnMut(&StageTime),
) -> Result<ProcessOutcome> {
    let info = experiment::load_info(expdir, cfg.cam_suffix.as_ref())?;
    if experiment::camera_count(expdir, &info) == 1 {
        return Ok(ProcessOutcome::Planar(Box::new(process_2d(
            expdir, out, cfg, on_stage,
        )?)));
    }
    let calib = calib_path.ok_or_else(|| {
        Error::format(
            expdir.join("frames"),
            "a stereo experiment (frames/cam1, or two camera suffixes in frames/) needs its calibration: give --calib calib.json (from `shockdic calibrate`)",
        )
    })?;
    Ok(ProcessOutcome::Stereo(Box::new(process(
        expdir, calib, out, cfg, on_stage,
    )?)))
}

/// Run the whole pipeline on an experiment folder.
///
/// `on_stage` is called as each stage ends (the CLI prints the timing lines from it).
pub fn process(
    expdir: &Path,
    calib_path: &Path,
    out: &Path,
    cfg: &ProcessConfig,
    on_stage: impl FnMut(&StageTime),
) -> Result<ProcessSummary> {
    process_inner(expdir, calib_path, out, cfg, None, false, on_stage).map(|(s, _)| s)
}

/// [`process`] that returns the tracking (correlation and triangulation) it used, and
/// takes one from an earlier run instead of correlating again. A reused tracking must come
/// from the same frames, calibration and `cfg.correlation`; only the stages after it
/// (velocities, filter, profile, metrics) then follow `cfg`, and the timing keeps the
/// original tracking's seconds. For studies of the later stages' settings (`sweep`).
pub fn process_reusing(
    expdir: &Path,
    calib_path: &Path,
    out: &Path,
    cfg: &ProcessConfig,
    reuse: Option<&Tracked>,
    on_stage: impl FnMut(&StageTime),
) -> Result<(ProcessSummary, Tracked)> {
    let (summary, kept) = process_inner(expdir, calib_path, out, cfg, reuse, true, on_stage)?;
    let kept = kept.ok_or_else(|| Error::invalid("process", "the tracking was not kept"))?;
    Ok((summary, kept))
}

/// [`process`], keeping a copy of the tracking when `keep` (it doubles the displacement
/// arrays' memory, so `process` itself does not).
fn process_inner(
    expdir: &Path,
    calib_path: &Path,
    out: &Path,
    cfg: &ProcessConfig,
    reuse: Option<&Tracked>,
    keep: bool,
    on_stage: impl FnMut(&StageTime),
) -> Result<(ProcessSummary, Option<Tracked>)> {
    cfg.validate()?;
    let start = Instant::now();
    let info = experiment::load_info(expdir, cfg.cam_suffix.as_ref())?;
    let epath = expdir.join("experiment.toml");
    let thickness = cfg.thickness_m.or(info.thickness_m).ok_or_else(|| {
        Error::format(
            &epath,
            "no thickness_m: give the sample thickness here or with --thickness",
        )
    })?;
    let rho0 = cfg.rho0_kgpm3.or(info.rho0).ok_or_else(|| {
        Error::format(
            &epath,
            "no rho0: give the sample density (kg/m³) here or with --rho0",
        )
    })?;
    let mcfg = MetricsConfig {
        c0_mps: cfg.c0_mps.or(info.c0),
        s: cfg.s.or(info.s),
        contact_time_s: cfg.contact_time_s,
        guards: cfg.guards,
        ..MetricsConfig::new(thickness, rho0)
    };
    mcfg.validate().map_err(|e| e.in_file(&epath))?;
    if cfg.guards {
        // Before any correlation: a unit slip is refused in a second, not after minutes.
        info.check_plausible(&epath)?;
        let from = |flag: &str, given: bool| {
            if given {
                format!("--{flag}")
            } else {
                epath.display().to_string()
            }
        };
        crate::guards::THICKNESS
            .check(thickness)
            .map_err(|m| Error::invalid(from("thickness", cfg.thickness_m.is_some()), m))?;
        crate::guards::DENSITY
            .check(rho0)
            .map_err(|m| Error::invalid(from("rho0", cfg.rho0_kgpm3.is_some()), m))?;
        crate::guards::WINDOW
            .check(cfg.window_m)
            .map_err(|m| Error::invalid("--window-m", m))?;
    }
    let calib = CalibrationFile::load(calib_path)?;
    if calib.cameras.len() != 2 {
        return Err(Error::format(
            calib_path,
            format!(
                "{} camera(s): stereo processing needs a two-camera calibration",
                calib.cameras.len()
            ),
        ));
    }
    let pose = calib
        .stereo_pose()
        .map_err(|e| e.in_file(calib_path))?
        .ok_or_else(|| Error::format(calib_path, "no stereo block (R, T)"))?;
    let tri = Triangulator::new(
        calib.cameras[0],
        calib.cameras[1],
        pose,
        cfg.triangulation.clone(),
    )
    .map_err(|e| e.in_file(calib_path))?;
    let stacks = experiment::open_stacks(expdir, &info)?;
    for (c, cam) in calib.cameras.iter().enumerate() {
        if cam.width != stacks[c].width() || cam.height != stacks[c].height() {
            return Err(Error::format(
                calib_path,
                format!(
                    "camera {c} is calibrated for {}x{} px but its frames are {}x{} px",
                    cam.width,
                    cam.height,
                    stacks[c].width(),
                    stacks[c].height()
                ),
            ));
        }
    }
    std::fs::create_dir_all(out).map_err(|e| Error::io(out, e))?;
    let mut timing = Vec::new();
    let mut stage = stage_clock(on_stage);

    // 1–2. Tracking and triangulation (of the window's points only with --macro-only).
    let mut skipped = Vec::new();
    let mut reference_checks = None;
    // The field of view, from the whole grid's reference (a --macro-only run tracks only
    // the window's points).
    let mut full_grid: Option<Vec<[f64; 3]>> = None;
    let (mut tracked, reference_pass) = if let Some(t) = reuse {
        if t.status.len() != t.px.len() * stacks[0].len() {
            return Err(Error::invalid(
                "reused tracking",
                "its frame count differs from the experiment's; track again",
            ));
        }
        (t.clone(), 0)
    } else if cfg.macro_only {
        let first = track::track(
            &stacks,
            &tri,
            &cfg.correlation,
            cfg.stereo_search_px,
            false,
            &TrackOptions {
                frames: Some(1),
                frame: None,
            },
        )?;
        reference_checks = Some(sanity::check_reference(
            &first, &tri, &info, calib_path, cfg.guards,
        )?);
        let roi = window_roi(&first, cfg.window_m)?;
        full_grid = Some(first.reference_m.clone());
        let mut t = track::track(
            &stacks,
            &tri,
            &CorrelationConfig {
                roi: Some(roi),
                ..cfg.correlation.clone()
            },
            cfg.stereo_search_px,
            cfg.progress,
            &TrackOptions {
                frames: None,
                frame: Some(first.frame),
            },
        )?;
        for (a, b) in t.seconds.iter_mut().zip(first.seconds) {
            *a += b;
        }
        let why = format!(
            "--macro-only: only the {} points of the {:.2} mm window's bounding box are \
             correlated after the reference's stereo match",
            t.px.len(),
            cfg.window_m * 1e3
        );
        skipped.push(Skipped::new("correlation outside the window", why));
        for stage in ["filtering", "fields"] {
            skipped.push(Skipped::new(
                stage,
                "--macro-only: the profile and the metrics only, no field maps",
            ));
        }
        (t, first.px.len())
    } else {
        let t = track::track(
            &stacks,
            &tri,
            &cfg.correlation,
            cfg.stereo_search_px,
            cfg.progress,
            &TrackOptions::default(),
        )?;
        (t, 0)
    };
    let mut calibration_checks = match reference_checks {
        Some(c) => c,
        None => sanity::check_reference(&tracked, &tri, &info, calib_path, cfg.guards)?,
    };
    let kept = keep.then(|| tracked.clone());
    stage("read frames", tracked.seconds[0], &mut timing);
    stage("correlation", tracked.seconds[1], &mut timing);
    stage("triangulation", tracked.seconds[2], &mut timing);
    let nt = stacks[0].len();
    let np = tracked.px.len();
    let times = info.times(nt);

    // 3. Velocities.
    let clock = Instant::now();
    let valid: Vec<bool> = tracked.status.iter().map(|&s| s == status::OK).collect();
    let vel = velocities(
        &DisplacementSeries {
            t_s: &times,
            points: np,
            components: [
                &tracked.displacement_m[0],
                &tracked.displacement_m[1],
                &tracked.displacement_m[2],
            ],
            valid: &valid,
            sigma_m: &tracked.sigma_rms_m,
        },
        &VelocityConfig {
            progress: cfg.progress,
            threads: cfg.correlation.threads,
            ..cfg.velocity.clone()
        },
    )?;
    drop(valid);
    let mut status_field = tracked.status.clone();
    for (p, st) in vel.status.iter().enumerate() {
        if *st != PointVelocityStatus::Ok {
            for k in 0..nt {
                let s = &mut status_field[k * np + p];
                if *s == status::OK {
                    *s = status::NO_VELOCITY;
                }
            }
        }
    }
    stage("velocity", clock.elapsed().as_secs_f64(), &mut timing);

    // 5. Macroscale profile.
    let clock = Instant::now();
    let half = cfg.window_m / 2.0;
    let mut window_warning = None;
    if cfg.guards {
        // The window against the field of view: a window far larger than the field
        // averages everything (a 5 "m" window meant as 5 mm), which is refused; one larger
        // than the field in either direction is a warning.
        let (mut ex, mut ey) = (0.0f64, 0.0f64);
        for r in full_grid.as_ref().unwrap_or(&tracked.reference_m) {
            if r[0].is_finite() && r[1].is_finite() {
                ex = ex.max(r[0].abs());
                ey = ey.max(r[1].abs());
            }
        }
        let fov = format!("{:.2} mm × {:.2} mm", 2e3 * ex, 2e3 * ey);
        let field = 2.0 * ex.max(ey);
        if ex > 0.0 && ey > 0.0 && cfg.window_m > 10.0 * field {
            let mut m = format!(
                "the {} m window is more than ten times the {fov} field of view: it would \
                 average the whole field",
                crate::guards::fmt_g(cfg.window_m)
            );
            let mm = cfg.window_m * 1e-3;
            if (0.05 * field..=10.0 * field).contains(&mm) {
                m.push_str(&format!(
                    "; did you mean {} m ({} mm)?",
                    crate::guards::fmt_g(mm),
                    crate::guards::fmt_g(cfg.window_m)
                ));
            }
            m.push_str(" (--no-guards accepts it)");
            return Err(Error::invalid("--window-m", m));
        } else if half > ex || half > ey {
            window_warning = Some(format!(
                "the {:.2} mm window is larger than the {fov} field of view: the profile \
                 averages the whole field in that direction",
                cfg.window_m * 1e3
            ));
        }
    }
    let in_window: Vec<usize> = (0..np)
        .filter(|&p| {
            let r = tracked.reference_m[p];
            r[0].abs() <= half && r[1].abs() <= half
        })
        .collect();
    let used: Vec<usize> = in_window
        .iter()
        .copied()
        .filter(|&p| (0..nt).all(|k| status_field[k * np + p] == status::OK))
        .collect();
    let profile_path = out.join("profile.csv");
    if used.len() < 3 {
        return Err(Error::invalid(
            "macroscale window",
            format!(
                "{} of {} points of the {:.2} mm window at the specimen origin are valid in \
                 every frame; no profile (check the ROI, the window size and the \
                 correlation's failures in process.json)",
                used.len(),
                in_window.len(),
                cfg.window_m * 1e3
            ),
        ));
    }
    let mut w_mean = vec![0.0; nt];
    let mut vz_mean = vec![0.0; nt];
    for k in 0..nt {
        for &p in &used {
            w_mean[k] += tracked.displacement_m[2][k * np + p];
            vz_mean[k] += vel.v[2][k * np + p];
        }
        w_mean[k] /= used.len() as f64;
        vz_mean[k] /= used.len() as f64;
    }
    let mut extent = [
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    ];
    for &p in &used {
        let r = tracked.reference_m[p];
        extent[0] = extent[0].min(r[0]);
        extent[1] = extent[1].max(r[0]);
        extent[2] = extent[2].min(r[1]);
        extent[3] = extent[3].max(r[1]);
    }
    let mut ufs = vec![0.0; nt];
    let mut w_smooth = vec![0.0; nt];
    let pinfo = smooth_into(
        &times,
        &w_mean,
        None,
        &SplineConfig {
            smoothing: match cfg.velocity.smoothing {
                crate::kinematics::VelocitySmoothing::Fixed(l) => Smoothing::Fixed(l),
                _ => Smoothing::Gcv,
            },
            ..SplineConfig::default()
        },
        &mut SplineWorkspace::new(),
        &mut w_smooth,
        &mut ufs,
    )
    .map_err(|e| e.in_file(&profile_path))?;
    crate::io::table::write_csv(
        &profile_path,
        &["t", "ufs", "w_m", "vz_mean_mps"],
        &[&times, &ufs, &w_mean, &vz_mean],
    )?;
    let window = WindowInfo {
        side_m: cfg.window_m,
        points: used.len(),
        points_in_window: in_window.len(),
        extent_m: extent,
        lambda: pinfo.lambda,
        lambda_m2s3: pinfo.lambda,
    };
    stage("profile", clock.elapsed().as_secs_f64(), &mut timing);

    // 6. Results bundle: the displacement side first, so its arrays can be dropped before
    // the filtered fields are made (peak memory).
    let clock = Instant::now();
    let bundle_path = match cfg.format {
        BundleFormat::Npy | BundleFormat::Mat => out.join("fields"),
        BundleFormat::H5 => out.join("fields.h5"),
    };
    let (nx, ny) = (tracked.nx, tracked.ny);
    let mut w = if cfg.macro_only {
        None
    } else {
        let mut w = create_bundle(&bundle_path, cfg.format)?;
        write_displacements(&mut *w, &tracked, &times)?;
        Some(w)
    };
    let okv = |k: usize| status_field[k] == status::OK;
    let median_reprojection_px = median(
        (0..nt * np)
            .filter(|&i| okv(i))
            .map(|i| tracked.reprojection_px[i] as f64)
            .collect(),
    );
    let median_sigma_w_m = median(
        (np..nt * np)
            .filter(|&i| okv(i))
            .map(|i| tracked.sigma_w_m[i])
            .collect(),
    );
    tracked.displacement_m = [Vec::new(), Vec::new(), Vec::new()];
    tracked.sigma_w_m = Vec::new();
    tracked.reprojection_px = Vec::new();
    let mut write_s = clock.elapsed().as_secs_f64();

    if let Some(mut w) = w.take() {
        // 4. Non-local filter of the velocity fields, frame by frame.
        let clock = Instant::now();
        let filtered =
            filter_velocities(&vel, &status_field, nt, nx, ny, &cfg.filter, cfg.progress)?;
        stage("filtering", clock.elapsed().as_secs_f64(), &mut timing);

        let clock = Instant::now();
        write_velocities(&mut *w, &vel, &filtered, &status_field, nt, nx, ny)?;
        drop(filtered);
        finish_bundle(&mut *w, cfg, expdir, calib_path)?;
        write_s += clock.elapsed().as_secs_f64();
    }
    stage("write", write_s, &mut timing);

    // 7. Metrics of the profile, after the camera-order check (the fields and the profile
    // are written first, so a refused run can be inspected; process.json always is).
    let report_path = out.join("report.json");
    let metrics = sanity::check_camera_order(
        &w_mean,
        median_sigma_w_m,
        calib_path,
        &mut calibration_checks,
        cfg.guards,
    )
    .and_then(|()| analyze(&times, &ufs, &mcfg).map_err(|e| e.in_file(&profile_path)))
    .and_then(|mut m| {
        m.warnings.extend(window_warning);
        write_json(&report_path, &m)?;
        Ok(m)
    });
    let (metrics, metrics_error) = match metrics {
        Ok(m) => (Ok(m), None),
        Err(e) => {
            let text = e.to_string();
            (Err(e), Some(text))
        }
    };

    let counts = status_counts(&status_field);
    let ok = counts.get("ok").copied().unwrap_or(0);
    let m = tracked.frame.to_cam0.rotation.matrix();
    let tr = tracked.frame.to_cam0.translation;
    let summary = ProcessSummary {
        mode: "stereo".into(),
        macro_only: cfg.macro_only,
        points_correlated: np,
        subset_correlations: 2 * (np * nt + reference_pass),
        skipped,
        grid: [nx, ny],
        frames: nt,
        valid_fraction: ok as f64 / status_field.len().max(1) as f64,
        status_counts: counts,
        specimen_to_cam0: SpecimenPose {
            r: [0, 1, 2].map(|i| [m[(i, 0)], m[(i, 1)], m[(i, 2)]]),
            t: [tr.x, tr.y, tr.z],
        },
        plane_rms_m: tracked.frame.plane_rms_m,
        median_reprojection_px,
        mean_iterations: tracked.mean_iterations,
        median_sigma_w_m,
        median_sigma_vz_mps: median(
            (0..nt * np)
                .filter(|&i| okv(i))
                .map(|i| vel.sigma_mps[2].get(i).copied().unwrap_or(f64::NAN))
                .collect(),
        ),
        window,
        timing: {
            let mut t = timing;
            t.push(StageTime {
                stage: "total".into(),
                seconds: start.elapsed().as_secs_f64(),
            });
            t
        },
        peak_memory_bytes: peak_memory_bytes(),
        calibration_checks,
        metrics: metrics.as_ref().ok().cloned(),
        metrics_error,
        outputs: [
            bundle_path.clone(),
            profile_path.clone(),
            report_path.clone(),
            out.join("process.json"),
        ]
        .iter()
        .filter(|p| !(cfg.macro_only && **p == bundle_path))
        .filter(|p| metrics.is_ok() || **p != report_path)
        .map(|p: &PathBuf| p.display().to_string())
        .collect(),
    };
    write_json(&out.join("process.json"), &summary)?;
    metrics?;
    Ok((summary, kept))
}

fn finish_bundle(
    w: &mut dyn ResultsWriter,
    cfg: &ProcessConfig,
    expdir: &Path,
    calib_path: &Path,
) -> Result<()> {
    for (name, v) in [
        (
            "subset_px",
            AttrValue::Int(cfg.correlation.subset_px as i64),
        ),
        ("step_px", AttrValue::Int(cfg.correlation.step_px as i64)),
        ("filter_radius", AttrValue::Int(cfg.filter.radius as i64)),
        ("filter_h_factor", AttrValue::Float(cfg.filter.h_factor)),
        ("window_m", AttrValue::Float(cfg.window_m)),
        ("experiment", AttrValue::Text(expdir.display().to_string())),
        (
            "calibration",
            AttrValue::Text(calib_path.display().to_string()),
        ),
    ] {
        w.set_attribute(name, v)?;
    }
    w.finish()
}

/// The pixel box of the grid points whose reference lies in the macroscale window (a box of
/// grid points, so a run on it correlates exactly those pixels of the whole grid).
fn window_roi(first: &Tracked, window_m: f64) -> Result<crate::correlation::Roi> {
    let half = window_m / 2.0;
    let mut b = [
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    ];
    let mut n = 0;
    for (p, r) in first.reference_m.iter().enumerate() {
        if r[0].abs() <= half && r[1].abs() <= half {
            b = [
                b[0].min(first.px[p]),
                b[1].max(first.px[p]),
                b[2].min(first.py[p]),
                b[3].max(first.py[p]),
            ];
            n += 1;
        }
    }
    if n < 3 {
        return Err(Error::invalid(
            "macroscale window",
            format!(
                "{n} points of the {:.2} mm window at the specimen origin were matched between \
                 the cameras in the reference; no profile (check the ROI and the window size)",
                window_m * 1e3
            ),
        ));
    }
    Ok(crate::correlation::Roi {
        x0: b[0].round() as usize,
        x1: b[1].round() as usize,
        y0: b[2].round() as usize,
        y1: b[3].round() as usize,
    })
}

pub(crate) fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<()> {
    let text = serde_json::to_string_pretty(value)
        .map_err(|e| Error::invalid("JSON output", e.to_string()))?;
    crate::io::write_atomic(path, text + "\n")
}

/// Point-frames per status name (`ok`, `cam0_failed`, …), as process.json lists them.
pub(crate) fn status_counts(status_field: &[u8]) -> std::collections::BTreeMap<String, usize> {
    let mut counts = std::collections::BTreeMap::new();
    for &s in status_field {
        *counts
            .entry(
                status::NAMES
                    .get(s as usize)
                    .unwrap_or(&"unknown")
                    .to_string(),
            )
            .or_insert(0usize) += 1;
    }
    counts
}

pub(crate) fn median(v: Vec<f64>) -> f64 {
    let mut v: Vec<f64> = v.into_iter().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return f64::NAN;
    }
    let mid = v.len() / 2;
    *v.select_nth_unstable_by(mid, f64::total_cmp).1
}

pub(crate) fn cube(
    v: &[f64],
    nt: usize,
    ny: usize,
    nx: usize,
) -> Result<ndarray::ArrayView3<'_, f64>> {
    ndarray::ArrayView3::from_shape((nt, ny, nx), v)
        .map_err(|e| Error::invalid("fields", e.to_string()))
}

/// Non-local means of Vx, Vy, Vz in every frame, weights from Vz, with the frame's median
/// propagated σ(Vz) as the noise level (DIC noise is spatially correlated over a subset, so
/// an estimate from the field itself would be far too low).
fn filter_velocities(
    vel: &crate::kinematics::Velocities,
    status_field: &[u8],
    nt: usize,
    nx: usize,
    ny: usize,
    cfg: &NonLocalConfig,
    progress: bool,
) -> Result<[Vec<f64>; 3]> {
    let np = nx * ny;
    let mut out = [
        vec![f64::NAN; nt * np],
        vec![f64::NAN; nt * np],
        vec![f64::NAN; nt * np],
    ];
    let bar = if progress {
        indicatif::ProgressBar::new(nt as u64).with_message("filtering")
    } else {
        indicatif::ProgressBar::hidden()
    };
    for k in 0..nt {
        let r = k * np..(k + 1) * np;
        let valid: Vec<bool> = (r.clone())
            .map(|i| status_field[i] == status::OK && vel.v[2][i].is_finite())
            .collect();
        if !valid.iter().any(|&v| v) {
            bar.inc(1);
            continue;
        }
        let sigma = median(
            r.clone()
                .filter(|&i| valid[i - k * np])
                .map(|i| vel.sigma_mps[2].get(i).copied().unwrap_or(f64::NAN))
                .collect(),
        );
        let sigma = if sigma.is_finite() && sigma > 0.0 {
            sigma
        } else {
            crate::filter::estimate_field_noise(nx, ny, &vel.v[2][r.clone()], &valid)?
        };
        if !(sigma.is_finite() && sigma > 0.0) {
            // A noise-free field: nothing to filter.
            for (o, v) in out.iter_mut().zip(&vel.v) {
                o[r.clone()].copy_from_slice(&v[r.clone()]);
            }
            bar.inc(1);
            continue;
        }
        let f = non_local_means(
            nx,
            ny,
            &vel.v[2][r.clone()],
            &[
                &vel.v[0][r.clone()],
                &vel.v[1][r.clone()],
                &vel.v[2][r.clone()],
            ],
            &valid,
            sigma,
            cfg,
        )?;
        for (c, fc) in f.into_iter().enumerate() {
            out[c][r.clone()].copy_from_slice(&fc);
        }
        bar.inc(1);
    }
    bar.finish_and_clear();
    Ok(out)
}

fn write_displacements(w: &mut dyn ResultsWriter, tr: &Tracked, times: &[f64]) -> Result<()> {
    let (nx, ny, nt) = (tr.nx, tr.ny, times.len());
    let shape_err = |e: ndarray::ShapeError| Error::invalid("fields", e.to_string());
    let grid = |v: Vec<f64>| ndarray::Array2::from_shape_vec((ny, nx), v).map_err(shape_err);
    let spec = |c: usize| tr.reference_m.iter().map(|r| r[c]).collect::<Vec<f64>>();
    for (name, data, unit, desc) in [
        (
            "px",
            tr.px.clone(),
            "px",
            "cam0 reference pixel x of each point",
        ),
        (
            "py",
            tr.py.clone(),
            "px",
            "cam0 reference pixel y of each point",
        ),
        (
            "x",
            spec(0),
            "m",
            "specimen x of each point in the reference",
        ),
        (
            "y",
            spec(1),
            "m",
            "specimen y of each point in the reference",
        ),
        (
            "z",
            spec(2),
            "m",
            "reference distance from the fitted specimen plane",
        ),
    ] {
        w.write_dataset(name, DataView::of(&grid(data)?), unit, desc)?;
    }
    w.write_dataset("t", DataView::from(times), "s", "frame times")?;
    let comps = [
        ("U", "in-plane displacement along specimen x"),
        ("V", "in-plane displacement along specimen y"),
        ("W", "out-of-plane displacement (towards the cameras)"),
    ];
    for (c, (name, desc)) in comps.iter().enumerate() {
        w.write_dataset(
            name,
            DataView::of(&cube(&tr.displacement_m[c], nt, ny, nx)?),
            "m",
            desc,
        )?;
    }
    w.write_dataset(
        "sigma_W",
        DataView::of(&cube(&tr.sigma_w_m, nt, ny, nx)?),
        "m",
        "standard uncertainty of W (propagated from the correlation)",
    )?;
    w.write_dataset(
        "reprojection_px",
        DataView::of(
            &ndarray::ArrayView3::from_shape((nt, ny, nx), &tr.reprojection_px[..])
                .map_err(shape_err)?,
        ),
        "px",
        "RMS reprojection error of the triangulated point",
    )
}

fn write_velocities(
    w: &mut dyn ResultsWriter,
    vel: &crate::kinematics::Velocities,
    filtered: &[Vec<f64>; 3],
    status_field: &[u8],
    nt: usize,
    nx: usize,
    ny: usize,
) -> Result<()> {
    let vnames = [
        ("Vx", "in-plane velocity x (spline per point)"),
        ("Vy", "in-plane velocity y (spline per point)"),
        ("Vz", "normal free-surface velocity (spline per point)"),
    ];
    for (c, (name, desc)) in vnames.iter().enumerate() {
        w.write_dataset(
            name,
            DataView::of(&cube(&vel.v[c], nt, ny, nx)?),
            "m/s",
            desc,
        )?;
    }
    for (c, (name, _)) in vnames.iter().enumerate() {
        w.write_dataset(
            &format!("{name}_filtered"),
            DataView::of(&cube(&filtered[c], nt, ny, nx)?),
            "m/s",
            "non-local means of the velocity (weights from Vz)",
        )?;
    }
    for (c, name) in ["sigma_Vx", "sigma_Vy", "sigma_Vz"].iter().enumerate() {
        if !vel.sigma_mps[c].is_empty() {
            w.write_dataset(
                name,
                DataView::of(&cube(&vel.sigma_mps[c], nt, ny, nx)?),
                "m/s",
                "standard uncertainty of the velocity (propagated through the spline)",
            )?;
        }
    }
    w.write_dataset(
        "status",
        DataView::of(
            &ndarray::ArrayView3::from_shape((nt, ny, nx), status_field)
                .map_err(|e| Error::invalid("fields", e.to_string()))?,
        ),
        "",
        "0 ok, 1 cam0_failed, 2 cam1_failed, 3 triangulation_failed, 4 reprojection, \
         5 no_reference, 6 no_velocity",
    )
}

/// Peak resident set size (`VmHWM` of /proc/self/status), bytes; 0 where unavailable.
pub fn peak_memory_bytes() -> u64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM:"))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|v| v.parse::<u64>().ok())
        })
        .map_or(0, |kb| kb * 1024)
}
