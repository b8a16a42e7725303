//! Errors of a `process` result against the rendered truth: the renderer's motion evaluated
//! at the material point each DIC point tracks (no interpolation of truth grids).
//!
//! `process` reconstructs in its own specimen frame (fitted to the reference points, through
//! the calibrated cam0); the renderer's specimen frame is known through `truth/rig.json`.
//! A point's position is mapped through cam0, `X_true = R_tᵀ (R_s X + T_s − T_t)`, and truth
//! vectors are rotated back into the measured frame, so calibration errors count as errors.
//!
//! Used by the tests, the study-scale benchmark and (later) the closed-loop demo.

use std::path::Path;

use nalgebra::{Matrix3, Vector3};
use serde::Serialize;

use super::experiment::Experiment;
use crate::io::bundle::open_bundle;
use crate::metrics::{analyze, MetricsConfig, ShockMetrics};
use crate::{Error, Result};

/// Errors of one processed experiment.
#[derive(Debug, Clone, Serialize)]
pub struct ProcessErrors {
    /// RMS error of the per-point Vz on the plateau (frames where the point's true Vz is
    /// within 1 % of its maximum), m/s.
    pub vz_plateau_rms_mps: f64,
    /// RMS error of the per-point in-plane velocities on the plateau, m/s (per component).
    pub vxy_plateau_rms_mps: f64,
    /// RMS error of the filtered Vz on the plateau, m/s (NaN when not written).
    pub vz_filtered_plateau_rms_mps: f64,
    /// RMS error of W over all frames, m.
    pub w_rms_m: f64,
    /// RMS of the propagated σ(Vz) over the RMS actual Vz error, at rest.
    pub sigma_vz_ratio_at_rest: f64,
    /// Point-frames compared on the plateau.
    pub plateau_samples: usize,
    /// Points compared (valid in every frame).
    pub points: usize,
    /// Metrics of the true mean Vz over the same window points as the profile.
    pub truth_metrics: ShockMetrics,
    /// The measured metrics (report.json).
    pub measured_metrics: ShockMetrics,
}

impl ProcessErrors {
    /// Two lines for a terminal: the per-point errors, and the profile's metrics beside the
    /// truth's.
    pub fn report(&self) -> String {
        let (m, t) = (&self.measured_metrics, &self.truth_metrics);
        format!(
            "per point ({} points): Vz plateau RMS {:.2} m/s (filtered {:.2}), in-plane {:.2} m/s, \
             W RMS {:.3} µm, σ(Vz) predicted/actual at rest {:.2}\n\
             profile: plateau {:.2} m/s (truth {:.2}, {:+.2} %), rise {:.1} ns (truth {:.1}, \
             {:+.1} %), arrival {:.1} ns (truth {:.1}, {:+.1} ns)",
            self.points,
            self.vz_plateau_rms_mps,
            self.vz_filtered_plateau_rms_mps,
            self.vxy_plateau_rms_mps,
            self.w_rms_m * 1e6,
            self.sigma_vz_ratio_at_rest,
            m.hugoniot_ufs_mps,
            t.hugoniot_ufs_mps,
            100.0 * (m.hugoniot_ufs_mps / t.hugoniot_ufs_mps - 1.0),
            m.rise_time_s * 1e9,
            t.rise_time_s * 1e9,
            100.0 * (m.rise_time_s / t.rise_time_s - 1.0),
            m.arrival_time_s * 1e9,
            t.arrival_time_s * 1e9,
            (m.arrival_time_s - t.arrival_time_s) * 1e9
        )
    }
}

fn json(path: &Path) -> Result<serde_json::Value> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    serde_json::from_str(&text).map_err(|e| Error::format(path, e.to_string()))
}

fn mat(v: &serde_json::Value, path: &Path) -> Result<Matrix3<f64>> {
    let mut m = Matrix3::zeros();
    for i in 0..3 {
        for j in 0..3 {
            m[(i, j)] = v[i][j]
                .as_f64()
                .ok_or_else(|| Error::format(path, "rotation: expected a 3×3 array"))?;
        }
    }
    Ok(m)
}

fn vec3(v: &serde_json::Value, path: &Path) -> Result<Vector3<f64>> {
    let g = |i: usize| {
        v[i].as_f64()
            .ok_or_else(|| Error::format(path, "translation: expected 3 numbers"))
    };
    Ok(Vector3::new(g(0)?, g(1)?, g(2)?))
}

/// The truth at every point of a `process` output: `[frame][y][x]` arrays in the measured
/// specimen frame.
#[derive(Debug, Clone)]
pub struct TruthAtPoints {
    /// Frames, rows, points per row.
    pub shape: [usize; 3],
    /// True U, V, W relative to frame 0, m.
    pub displacement_m: [Vec<f64>; 3],
    /// True Vx, Vy, Vz, m/s.
    pub velocity_mps: [Vec<f64>; 3],
    /// Reference position of each point `[y][x]` in the measured specimen frame, m
    /// (NaN where not reconstructed).
    pub position_m: Vec<[f64; 3]>,
    /// Whether the point is valid (status 0) in every frame, `[y][x]`.
    pub valid: Vec<bool>,
}

/// Evaluate the renderer's motion at every point of the `process` output in `out`.
pub fn truth_at_points(
    experiment: &Experiment,
    expdir: &Path,
    out: &Path,
) -> Result<TruthAtPoints> {
    let summary_path = out.join("process.json");
    let summary = json(&summary_path)?;
    let rs = mat(&summary["specimen_to_cam0"]["R"], &summary_path)?;
    let ts = vec3(&summary["specimen_to_cam0"]["T"], &summary_path)?;
    let rig_path = expdir.join("truth").join("rig.json");
    let rig = json(&rig_path)?;
    let rt = mat(&rig["cameras"][0]["R"], &rig_path)?;
    let tt = vec3(&rig["cameras"][0]["T"], &rig_path)?;
    let to_measured = rs.transpose() * rt; // renderer's specimen vectors → measured frame
    let b = open_bundle(out.join("fields")).or_else(|_| open_bundle(out.join("fields.h5")))?;
    let t = b.read_f64("t")?;
    let nt = t.len();
    let xs = b.read_f64("x")?;
    let (ny, nx) = (xs.shape()[0], xs.shape()[1]);
    let ys = b.read_f64("y")?;
    let zs = b.read_f64("z")?;
    let st = b.read("status")?.to_f64();
    let np = nx * ny;
    let t_ref = experiment.times[0];
    let nan = || vec![f64::NAN; nt * np];
    let mut o = TruthAtPoints {
        shape: [nt, ny, nx],
        displacement_m: [nan(), nan(), nan()],
        velocity_mps: [nan(), nan(), nan()],
        position_m: vec![[f64::NAN; 3]; np],
        valid: vec![false; np],
    };
    for j in 0..ny {
        for i in 0..nx {
            let p = Vector3::new(xs[[j, i]], ys[[j, i]], zs[[j, i]]);
            let q = j * nx + i;
            o.position_m[q] = [p.x, p.y, p.z];
            o.valid[q] = (0..nt).all(|k| st[[k, j, i]] == 0.0);
            if !p.iter().all(|v| v.is_finite()) {
                continue;
            }
            let pt = rt.transpose() * (rs * p + ts - tt);
            for k in 0..nt {
                let (d, vel) = experiment.motion.relative(pt.x, pt.y, t[k], t_ref);
                let d = to_measured * Vector3::from(d);
                let vel = to_measured * Vector3::from(vel);
                for c in 0..3 {
                    o.displacement_m[c][k * np + q] = d[c];
                    o.velocity_mps[c][k * np + q] = vel[c];
                }
            }
        }
    }
    Ok(o)
}

/// Compare the `process` output in `out` with the truth of `experiment` (rendered into
/// `expdir`); `window_m` is the side of the profile's window, `metrics` the configuration
/// `process` used.
pub fn compare(
    experiment: &Experiment,
    expdir: &Path,
    out: &Path,
    window_m: f64,
    metrics: &MetricsConfig,
) -> Result<ProcessErrors> {
    let truth = truth_at_points(experiment, expdir, out)?;
    let [nt, ny, nx] = truth.shape;
    let np = nx * ny;
    let b = open_bundle(out.join("fields")).or_else(|_| open_bundle(out.join("fields.h5")))?;
    let t = b.read_f64("t")?;
    let flat = |name: &str| -> Result<Vec<f64>> { Ok(b.read_f64(name)?.into_iter().collect()) };
    let w = flat("W")?;
    let vx = flat("Vx")?;
    let vy = flat("Vy")?;
    let vz = flat("Vz")?;
    let vzf = flat("Vz_filtered").ok();
    let svz = flat("sigma_Vz")?;
    let half = window_m / 2.0;
    let mut truth_profile = vec![0.0; nt];
    let mut n_window = 0usize;
    let (mut e_vz, mut e_vzf, mut n_vz) = (0.0, 0.0, 0usize);
    let mut e_vxy = 0.0;
    let (mut e_w, mut n_w) = (0.0, 0usize);
    let (mut rest_e2, mut rest_s2, mut n_rest) = (0.0, 0.0, 0usize);
    let mut points = 0usize;
    for q in 0..np {
        if !truth.valid[q] {
            continue;
        }
        points += 1;
        let p = truth.position_m[q];
        let tv = |c: usize, k: usize| truth.velocity_mps[c][k * np + q];
        let vmax = (0..nt).map(|k| tv(2, k)).fold(0.0, f64::max);
        let in_window = p[0].abs() <= half && p[1].abs() <= half;
        n_window += usize::from(in_window);
        for (k, tp) in truth_profile.iter_mut().enumerate() {
            let i = k * np + q;
            if in_window {
                *tp += tv(2, k);
            }
            e_w += (w[i] - truth.displacement_m[2][i]).powi(2);
            n_w += 1;
            if vmax > 0.0 && tv(2, k) >= 0.99 * vmax {
                e_vz += (vz[i] - tv(2, k)).powi(2);
                if let Some(f) = &vzf {
                    e_vzf += (f[i] - tv(2, k)).powi(2);
                }
                e_vxy += (vx[i] - tv(0, k)).powi(2) + (vy[i] - tv(1, k)).powi(2);
                n_vz += 1;
            }
            if tv(2, k).abs() < 1e-3 * vmax.max(1.0) {
                rest_e2 += (vz[i] - tv(2, k)).powi(2);
                rest_s2 += svz[i].powi(2);
                n_rest += 1;
            }
        }
    }
    if n_window == 0 {
        return Err(Error::invalid(
            "truth comparison",
            "no valid point inside the window",
        ));
    }
    for x in &mut truth_profile {
        *x /= n_window as f64;
    }
    let rms = |e: f64, n: usize| {
        if n == 0 {
            f64::NAN
        } else {
            (e / n as f64).sqrt()
        }
    };
    let truth_metrics = analyze(
        t.as_slice()
            .ok_or_else(|| Error::invalid("t", "not contiguous"))?,
        &truth_profile,
        metrics,
    )?;
    let report_path = out.join("report.json");
    let text = std::fs::read_to_string(&report_path).map_err(|e| Error::io(&report_path, e))?;
    let measured_metrics = measured(&text, &report_path)?;
    Ok(ProcessErrors {
        vz_plateau_rms_mps: rms(e_vz, n_vz),
        vxy_plateau_rms_mps: rms(e_vxy, 2 * n_vz),
        vz_filtered_plateau_rms_mps: if vzf.is_some() {
            rms(e_vzf, n_vz)
        } else {
            f64::NAN
        },
        w_rms_m: rms(e_w, n_w),
        sigma_vz_ratio_at_rest: rms(rest_s2, n_rest) / rms(rest_e2, n_rest),
        plateau_samples: n_vz,
        points,
        truth_metrics,
        measured_metrics,
    })
}

fn measured(text: &str, path: &Path) -> Result<ShockMetrics> {
    serde_json::from_str(text).map_err(|e| Error::format(path, e.to_string()))
}

/// RMS errors of one velocity component in the two phases of the shock, raw and after the
/// non-local filter, m/s (NaN where no point-frame falls in the phase or the field is absent).
#[derive(Debug, Clone, Copy, Serialize)]
pub struct PhaseErrors {
    /// On the rise: point-frames whose true Vz lies between 10 % and 90 % of the point's
    /// maximum.
    pub rise_rms_mps: f64,
    /// On the plateau: true Vz at or above 90 % of the point's maximum.
    pub plateau_rms_mps: f64,
    /// The filtered field on the rise.
    pub rise_filtered_rms_mps: f64,
    /// The filtered field on the plateau.
    pub plateau_filtered_rms_mps: f64,
}

/// Per-component RMS errors of a `process` output against the truth at its points, over the
/// points valid in every frame (the same points [`compare`] uses).
#[derive(Debug, Clone, Serialize)]
pub struct FieldErrors {
    /// RMS error of U, V, W over every frame, m.
    pub displacement_rms_m: [f64; 3],
    /// Vx, Vy, Vz by phase.
    pub velocity: [PhaseErrors; 3],
    /// Point-frames on the rise and on the plateau.
    pub samples: [usize; 2],
    /// Points compared.
    pub points: usize,
}

/// Displacement and velocity errors of the `process` output in `out` against the truth of
/// `experiment` (rendered into `expdir`), split into rise and plateau by each point's own
/// true Vz: a solver-driven surface reaches its plateau at different times and heights
/// over the beads, so one global threshold would mix the phases.
pub fn field_errors(experiment: &Experiment, expdir: &Path, out: &Path) -> Result<FieldErrors> {
    let truth = truth_at_points(experiment, expdir, out)?;
    let [nt, ny, nx] = truth.shape;
    let np = nx * ny;
    let b = open_bundle(out.join("fields")).or_else(|_| open_bundle(out.join("fields.h5")))?;
    let flat = |name: &str| -> Result<Vec<f64>> { Ok(b.read_f64(name)?.into_iter().collect()) };
    let disp = [flat("U")?, flat("V")?, flat("W")?];
    let raw = [flat("Vx")?, flat("Vy")?, flat("Vz")?];
    let filtered = [
        flat("Vx_filtered").ok(),
        flat("Vy_filtered").ok(),
        flat("Vz_filtered").ok(),
    ];
    // Sums of squares: [component][phase][raw, filtered], and the displacement's.
    let mut e2 = [[[0.0f64; 2]; 2]; 3];
    let mut n = [0usize; 2];
    let (mut d2, mut nd) = ([0.0f64; 3], 0usize);
    let mut points = 0usize;
    for q in 0..np {
        if !truth.valid[q] {
            continue;
        }
        points += 1;
        let vmax = (0..nt)
            .map(|k| truth.velocity_mps[2][k * np + q])
            .fold(0.0, f64::max);
        for k in 0..nt {
            let i = k * np + q;
            for (c, d) in d2.iter_mut().enumerate() {
                *d += (disp[c][i] - truth.displacement_m[c][i]).powi(2);
            }
            nd += 1;
            if vmax <= 0.0 {
                continue;
            }
            let f = truth.velocity_mps[2][i] / vmax;
            let phase = if f >= 0.9 {
                1
            } else if f > 0.1 {
                0
            } else {
                continue;
            };
            n[phase] += 1;
            for c in 0..3 {
                let tv = truth.velocity_mps[c][i];
                e2[c][phase][0] += (raw[c][i] - tv).powi(2);
                if let Some(fv) = &filtered[c] {
                    e2[c][phase][1] += (fv[i] - tv).powi(2);
                }
            }
        }
    }
    if points == 0 {
        return Err(Error::format(
            out,
            "truth comparison: no point is valid in every frame",
        ));
    }
    let rms = |e: f64, n: usize| {
        if n == 0 {
            f64::NAN
        } else {
            (e / n as f64).sqrt()
        }
    };
    let velocity = std::array::from_fn(|c| {
        let fil = |phase: usize| {
            if filtered[c].is_some() {
                rms(e2[c][phase][1], n[phase])
            } else {
                f64::NAN
            }
        };
        PhaseErrors {
            rise_rms_mps: rms(e2[c][0][0], n[0]),
            plateau_rms_mps: rms(e2[c][1][0], n[1]),
            rise_filtered_rms_mps: fil(0),
            plateau_filtered_rms_mps: fil(1),
        }
    });
    Ok(FieldErrors {
        displacement_rms_m: d2.map(|d| rms(d, nd)),
        velocity,
        samples: n,
        points,
    })
}
