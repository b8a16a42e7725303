//! 2-D DIC of a single-camera experiment: cam0's frames only, in-plane U, V scaled by the
//! experiment's `scale_m_per_px`, and their velocities Vx, Vy.
//!
//! ```text
//! frames/cam0 ─► track (cam0 reference → cam0 frame k, seeded frame to frame)
//!   ─► × scale_m_per_px ─► velocities (spline per point) ─► macroscale window
//!   ─► fields/ (U, V, Vx, Vy), profile.csv (in-plane means), process.json
//! ```
//! A single camera sees no out-of-plane motion: W, Vz and the triangulation are not claimed,
//! nor anything built on Vz — the non-local filter (its weights come from Vz) and the shock
//! metrics (they need the normal free-surface velocity). Each is listed in `process.json`'s
//! `skipped` with its reason.
//!
//! The specimen frame of a 2-D run is the image's, scaled: x along the image columns,
//! y up the image (against the rows), z towards the camera, origin at the centre of the
//! grid of points — for a fronto-parallel camera the same axes as the stereo specimen frame.
//! The camera must look square-on at a flat specimen for the scale to hold everywhere; a
//! calibration is not used.

use std::path::Path;
use std::time::Instant;

use serde::Serialize;

use super::status;
use super::track::extrapolate;
use super::{cube, median, stage_clock, write_json, ProcessConfig, StageTime};
use crate::correlation::{correlate_prepared, CorrelationConfig, Field, PreparedReference};
use crate::io::bundle::{create_bundle, AttrValue, DataView};
use crate::kinematics::{velocities, DisplacementSeries, PointVelocityStatus, VelocityConfig};
use crate::skipped::Skipped;
use crate::{Error, Result};

/// The macroscale window of a 2-D run.
#[derive(Debug, Clone, Serialize)]
pub struct PlanarWindow {
    /// Requested side, m.
    pub side_m: f64,
    /// Points of the window valid in every frame (those averaged).
    pub points: usize,
    /// Points of the window.
    pub points_in_window: usize,
}

/// What [`process_2d`] did (written as `OUT/process.json`).
#[derive(Debug, Clone, Serialize)]
pub struct PlanarSummary {
    /// Always `"2d"`.
    pub mode: String,
    /// Image scale at the specimen used, m/px (`experiment.toml`'s `scale_m_per_px`).
    pub scale_m_per_px: f64,
    /// Points per row and rows of the grid.
    pub grid: [usize; 2],
    /// Frames.
    pub frames: usize,
    /// Grid points tracked through every frame.
    pub points_correlated: usize,
    /// Subset correlations run (point-frames of cam0).
    pub subset_correlations: usize,
    /// Fraction of point-frames with status `ok`.
    pub valid_fraction: f64,
    /// Count of point-frames per status name.
    pub status_counts: std::collections::BTreeMap<String, usize>,
    /// Mean IC-GN iterations per valid point (frames ≥ 1).
    pub mean_iterations: f64,
    /// Median correlation σ of U over the valid point-frames, m.
    pub median_sigma_u_m: f64,
    /// The macroscale window.
    pub window: PlanarWindow,
    /// Shock metrics: none in 2-D (they need Vz).
    pub metrics: Option<()>,
    /// Stages left out, with the reason.
    pub skipped: Vec<Skipped>,
    /// Wall time per stage.
    pub timing: Vec<StageTime>,
    /// Peak resident memory of the process, bytes (Linux; 0 where unknown).
    pub peak_memory_bytes: u64,
    /// Output files.
    pub outputs: Vec<String>,
}

/// The stages a 2-D run leaves out, with their reasons.
pub fn skipped_stages() -> Vec<Skipped> {
    let one = "a single-camera experiment (no frames/cam1, or cameras = 1)";
    vec![
        Skipped::new("stereo match", format!("{one}: no second camera to match")),
        Skipped::new(
            "triangulation",
            format!("{one}: in-plane U, V from cam0 × scale_m_per_px; no W"),
        ),
        Skipped::new(
            "filtering",
            "the non-local filter's weights come from Vz, which a single camera does not measure",
        ),
        Skipped::new(
            "metrics",
            "the shock metrics need the normal free-surface velocity Vz (no report.json)",
        ),
    ]
}

/// Run the 2-D pipeline on the cam0 frames of `expdir` (see the module docs).
pub fn process_2d(
    expdir: &Path,
    out: &Path,
    cfg: &ProcessConfig,
    on_stage: impl FnMut(&StageTime),
) -> Result<PlanarSummary> {
    cfg.validate()?;
    let start = Instant::now();
    let info = super::experiment::load_info(expdir, cfg.cam_suffix.as_ref())?;
    let epath = expdir.join("experiment.toml");
    if cfg.macro_only {
        return Err(Error::format(
            &epath,
            "--macro-only needs a stereo experiment: its profile and metrics come from Vz, \
             which a single camera does not measure",
        ));
    }
    let scale = info.scale_m_per_px.ok_or_else(|| {
        Error::format(
            &epath,
            "no scale_m_per_px: a single-camera (2-D) run needs the image scale at the \
             specimen in m/px (a scale in mm/px × 1e-3)",
        )
    })?;
    let stack = crate::io::camera_stack(&expdir.join("frames"), 0, info.cam_suffix.as_ref())?;
    let cam0 = stack.location();
    super::experiment::check_numbering(&stack)?;
    if let Some(n) = info.frame_count {
        if n != stack.len() {
            return Err(Error::format(
                &cam0,
                format!(
                    "{} frames, but experiment.toml says frame_count = {n} (a frame is missing?)",
                    stack.len()
                ),
            ));
        }
    }
    if stack.len() < 3 {
        return Err(Error::format(
            &cam0,
            format!("{} frames: at least 3 are needed", stack.len()),
        ));
    }
    std::fs::create_dir_all(out).map_err(|e| Error::io(out, e))?;
    let mut timing = Vec::new();
    let mut stage = stage_clock(on_stage);

    // 1. Tracking of cam0.
    let nt = stack.len();
    let quiet = CorrelationConfig {
        progress: false,
        ..cfg.correlation.clone()
    };
    let mut read_s = 0.0;
    let clock = Instant::now();
    let reference = stack.frame(0)?;
    read_s += clock.elapsed().as_secs_f64();
    let with_frame = |k: usize, e: Error| -> Error {
        match e {
            Error::Invalid { what, message } => Error::Invalid {
                what: format!("{}: {what}", stack.label(k)),
                message,
            },
            other => other,
        }
    };
    let prepared = PreparedReference::new(&reference, &quiet).map_err(|e| with_frame(0, e))?;
    let bar = if cfg.progress {
        indicatif::ProgressBar::new(nt as u64).with_message("tracking")
    } else {
        indicatif::ProgressBar::hidden()
    };
    let mut corr_s = 0.0;
    let (mut prev, mut prev2): (Option<Field>, Option<Field>) = (None, None);
    let mut grid: Option<(usize, usize, Vec<f64>, Vec<f64>)> = None;
    let (mut u, mut v, mut st, mut sig) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut iters = (0.0, 0usize);
    let mut sigma_rms: Vec<[f64; 2]> = Vec::new();
    for k in 0..nt {
        let clock = Instant::now();
        let f = if k == 0 {
            reference.clone()
        } else {
            stack.frame(k)?
        };
        read_s += clock.elapsed().as_secs_f64();
        let clock = Instant::now();
        let seed = match (&prev, &prev2) {
            (Some(p), Some(q)) => Some(extrapolate(p, q)),
            (Some(p), None) => Some(p.clone()),
            _ => None,
        };
        let field = correlate_prepared(&prepared, &f, &quiet, seed.as_ref())
            .map_err(|e| with_frame(k, e))?;
        corr_s += clock.elapsed().as_secs_f64();
        let np = field.points.len();
        if grid.is_none() {
            let px: Vec<f64> = field.points.iter().map(|p| p.x).collect();
            let py: Vec<f64> = field.points.iter().map(|p| p.y).collect();
            grid = Some((field.nx, field.ny, px, py));
            u = vec![f64::NAN; nt * np];
            v = vec![f64::NAN; nt * np];
            sig = vec![f64::NAN; nt * np];
            st = vec![status::CAM0_FAILED; nt * np];
            sigma_rms = vec![[0.0; 2]; np];
        }
        if k > 0 {
            let n = field.valid_count();
            iters.0 += field.mean_iterations() * n as f64;
            iters.1 += n;
        }
        for (p, fp) in field.points.iter().enumerate() {
            // Image y runs down, specimen y up.
            if fp.status.is_valid() {
                let i = k * np + p;
                u[i] = fp.u * scale;
                v[i] = -fp.v * scale;
                sig[i] = fp.sigma_u_px * scale;
                st[i] = status::OK;
                // Half the variance is the reference's, the same in every frame (see
                // `Tracked::sigma_rms_m`).
                sigma_rms[p][0] += 0.5 * (fp.sigma_u_px * scale).powi(2);
                sigma_rms[p][1] += 0.5 * (fp.sigma_v_px * scale).powi(2);
            }
        }
        prev2 = prev.replace(field);
        bar.inc(1);
    }
    bar.finish_and_clear();
    let (nx, ny, px, py) = grid.ok_or_else(|| Error::invalid("tracking", "no frames"))?;
    let np = nx * ny;
    stage("read frames", read_s, &mut timing);
    stage("correlation", corr_s, &mut timing);

    // 2. Specimen coordinates: the image's, scaled, origin at the grid's centre.
    let (cx, cy) = ((px[0] + px[np - 1]) * 0.5, (py[0] + py[np - 1]) * 0.5);
    let x: Vec<f64> = px.iter().map(|&a| (a - cx) * scale).collect();
    let y: Vec<f64> = py.iter().map(|&b| -(b - cy) * scale).collect();

    // 3. Velocities (U and V; the spline of the third component is V again and unused).
    let clock = Instant::now();
    let times = info.times(nt);
    let valid: Vec<bool> = st.iter().map(|&s| s == status::OK).collect();
    let sigma_m: Vec<[f64; 3]> = (0..np)
        .map(|p| {
            let n = (0..nt).filter(|&k| valid[k * np + p]).count().max(1) as f64;
            let a = (sigma_rms[p][0] / n).sqrt();
            let b = (sigma_rms[p][1] / n).sqrt();
            [a, b, b]
        })
        .collect();
    let vel = velocities(
        &DisplacementSeries {
            t_s: &times,
            points: np,
            components: [&u, &v, &v],
            valid: &valid,
            sigma_m: &sigma_m,
        },
        &VelocityConfig {
            progress: cfg.progress,
            threads: cfg.correlation.threads,
            sigma_for: [false, false, false],
            ..cfg.velocity.clone()
        },
    )?;
    for (p, s) in vel.status.iter().enumerate() {
        if *s != PointVelocityStatus::Ok {
            for k in 0..nt {
                if st[k * np + p] == status::OK {
                    st[k * np + p] = status::NO_VELOCITY;
                }
            }
        }
    }
    stage("velocity", clock.elapsed().as_secs_f64(), &mut timing);

    // 4. The macroscale window's in-plane means.
    let clock = Instant::now();
    let half = cfg.window_m / 2.0;
    let in_window: Vec<usize> = (0..np)
        .filter(|&p| x[p].abs() <= half && y[p].abs() <= half)
        .collect();
    let used: Vec<usize> = in_window
        .iter()
        .copied()
        .filter(|&p| (0..nt).all(|k| st[k * np + p] == status::OK))
        .collect();
    if used.is_empty() {
        return Err(Error::invalid(
            "macroscale window",
            format!(
                "none of the {} points of the {:.2} mm window at the image centre is valid in \
                 every frame; no profile (check the ROI, the window size and scale_m_per_px)",
                in_window.len(),
                cfg.window_m * 1e3
            ),
        ));
    }
    let mean = |f: &[f64]| -> Vec<f64> {
        (0..nt)
            .map(|k| used.iter().map(|&p| f[k * np + p]).sum::<f64>() / used.len() as f64)
            .collect()
    };
    let profile_path = out.join("profile.csv");
    crate::io::table::write_csv(
        &profile_path,
        &["t", "u_m", "v_m", "vx_mean_mps", "vy_mean_mps"],
        &[
            &times,
            &mean(&u),
            &mean(&v),
            &mean(&vel.v[0]),
            &mean(&vel.v[1]),
        ],
    )?;
    stage("profile", clock.elapsed().as_secs_f64(), &mut timing);

    // 5. Fields.
    let clock = Instant::now();
    let bundle_path = match cfg.format {
        crate::io::bundle::BundleFormat::Npy | crate::io::bundle::BundleFormat::Mat => {
            out.join("fields")
        }
        crate::io::bundle::BundleFormat::H5 => out.join("fields.h5"),
    };
    let median_sigma_u_m = median(
        (np..nt * np)
            .filter(|&i| st[i] == status::OK)
            .map(|i| sig[i])
            .collect(),
    );
    let mut w = create_bundle(&bundle_path, cfg.format)?;
    let shape_err = |e: ndarray::ShapeError| Error::invalid("fields", e.to_string());
    let grid2 = |v: Vec<f64>| ndarray::Array2::from_shape_vec((ny, nx), v).map_err(shape_err);
    for (name, data, unit, desc) in [
        ("px", px, "px", "cam0 reference pixel x of each point"),
        ("py", py, "px", "cam0 reference pixel y of each point"),
        (
            "x",
            x,
            "m",
            "specimen x of each point (image columns × scale)",
        ),
        (
            "y",
            y,
            "m",
            "specimen y of each point (up the image × scale)",
        ),
    ] {
        w.write_dataset(name, DataView::of(&grid2(data)?), unit, desc)?;
    }
    w.write_dataset("t", DataView::from(times.as_slice()), "s", "frame times")?;
    for (name, data, unit, desc) in [
        (
            "U",
            &u,
            "m",
            "in-plane displacement along specimen x (2-D DIC)",
        ),
        (
            "V",
            &v,
            "m",
            "in-plane displacement along specimen y (2-D DIC)",
        ),
        (
            "Vx",
            &vel.v[0],
            "m/s",
            "in-plane velocity x (spline per point)",
        ),
        (
            "Vy",
            &vel.v[1],
            "m/s",
            "in-plane velocity y (spline per point)",
        ),
    ] {
        w.write_dataset(name, DataView::of(&cube(data, nt, ny, nx)?), unit, desc)?;
    }
    w.write_dataset(
        "status",
        DataView::of(&ndarray::ArrayView3::from_shape((nt, ny, nx), &st[..]).map_err(shape_err)?),
        "",
        "0 ok, 1 cam0_failed, 6 no_velocity",
    )?;
    for (name, a) in [
        ("mode", AttrValue::Text("2d".into())),
        ("scale_m_per_px", AttrValue::Float(scale)),
        (
            "subset_px",
            AttrValue::Int(cfg.correlation.subset_px as i64),
        ),
        ("step_px", AttrValue::Int(cfg.correlation.step_px as i64)),
        ("window_m", AttrValue::Float(cfg.window_m)),
        ("experiment", AttrValue::Text(expdir.display().to_string())),
    ] {
        w.set_attribute(name, a)?;
    }
    w.finish()?;
    stage("write", clock.elapsed().as_secs_f64(), &mut timing);

    let counts = super::status_counts(&st);
    let ok = counts.get("ok").copied().unwrap_or(0);
    timing.push(StageTime {
        stage: "total".into(),
        seconds: start.elapsed().as_secs_f64(),
    });
    let summary = PlanarSummary {
        mode: "2d".into(),
        scale_m_per_px: scale,
        grid: [nx, ny],
        frames: nt,
        points_correlated: np,
        subset_correlations: np * nt,
        valid_fraction: ok as f64 / st.len().max(1) as f64,
        status_counts: counts,
        mean_iterations: iters.0 / iters.1.max(1) as f64,
        median_sigma_u_m,
        window: PlanarWindow {
            side_m: cfg.window_m,
            points: used.len(),
            points_in_window: in_window.len(),
        },
        metrics: None,
        skipped: skipped_stages(),
        timing,
        peak_memory_bytes: super::peak_memory_bytes(),
        outputs: [&bundle_path, &profile_path, &out.join("process.json")]
            .iter()
            .map(|p| p.display().to_string())
            .collect(),
    };
    write_json(&out.join("process.json"), &summary)?;
    Ok(summary)
}
