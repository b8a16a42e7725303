//! Velocities of a field of points: one smoothing spline per point and displacement
//! component, fitted to displacement vs time and differentiated analytically — the study's
//! section 2.4 applied to every DIC point.
//!
//! Layout: every per-frame array is `[frame][point]` (`a[k * points + p]`).
//!
//! Frames where a point failed (its `valid` flag false) are left out of that point's fit; the
//! velocity at those frames is the fitted spline's slope there (interpolated from the other
//! frames), and NaN outside the point's first…last valid frame. A point valid in fewer than
//! [`VelocityConfig::min_frames`] frames gets no velocity ([`PointVelocityStatus::TooFewFrames`]).
//!
//! **Uncertainty of the velocity.** For a fixed λ the spline is linear in the data, so its
//! slope at knot k is `v̇_k = Σ_i A_ki y_i` and, for independent noise of standard deviation σ
//! on every sample, `σ(v̇_k) = σ · ‖A_k·‖`. The gain `‖A_k·‖` depends only on the times and λ;
//! it is computed exactly (by fitting unit impulses) on a grid of 20 λ values per decade and
//! interpolated in log λ between them (the gain varies as ≈ λ^(−3/8), so the interpolation
//! error is below 0.1 %). σ is the point's RMS per-frame uncertainty of that component; a
//! constant error common to all frames (the reference position's) does not enter a velocity.

use std::collections::BTreeMap;
use std::sync::Mutex;

use rayon::prelude::*;

use super::spline::{
    smooth, smooth_into, smooth_many_into, Smoothing, SplineConfig, SplineInfo, SplineWorkspace,
};
use crate::{Error, Result};

/// How each record's smoothing parameter is chosen.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum VelocitySmoothing {
    /// Generalised cross-validation, per point and component (the default).
    Gcv,
    /// This λ for every record, m²·s³.
    Fixed(f64),
    /// The unbiased risk estimate with the point's own DIC uncertainty as the noise σ.
    FromUncertainty,
}

/// Settings of [`velocities`].
#[derive(Debug, Clone, PartialEq)]
pub struct VelocityConfig {
    /// How λ is chosen.
    pub smoothing: VelocitySmoothing,
    /// A point needs at least this many valid frames (≥ 3).
    pub min_frames: usize,
    /// λ search: grid points per decade before the golden-section refinement (see
    /// [`SplineConfig`]).
    pub grid_per_decade: usize,
    /// λ search: tolerance in log10 λ of the refinement.
    pub log10_tolerance: f64,
    /// Which components' velocity uncertainties to compute (the others' `sigma_mps` stay
    /// empty, which saves memory on large fields).
    pub sigma_for: [bool; 3],
    /// Worker threads; 0 uses all available.
    pub threads: usize,
    /// Show a progress bar on stderr.
    pub progress: bool,
}

impl Default for VelocityConfig {
    fn default() -> Self {
        VelocityConfig {
            smoothing: VelocitySmoothing::Gcv,
            min_frames: 5,
            grid_per_decade: SplineConfig::default().grid_per_decade,
            log10_tolerance: SplineConfig::default().log10_tolerance,
            sigma_for: [true; 3],
            threads: 0,
            progress: false,
        }
    }
}

impl VelocityConfig {
    /// Check the settings.
    pub fn validate(&self) -> Result<()> {
        if self.min_frames < 3 {
            return Err(Error::invalid(
                "min_frames",
                "a smoothing spline needs at least 3 frames",
            ));
        }
        SplineConfig {
            smoothing: Smoothing::Gcv,
            grid_per_decade: self.grid_per_decade,
            log10_tolerance: self.log10_tolerance,
        }
        .validate()?;
        if let VelocitySmoothing::Fixed(l) = self.smoothing {
            if !(l.is_finite() && l >= 0.0) {
                return Err(Error::invalid(
                    "smoothing parameter",
                    format!("lambda must be finite and ≥ 0, got {l}"),
                ));
            }
        }
        Ok(())
    }
}

/// The displacement records of a field of points.
#[derive(Debug, Clone, Copy)]
pub struct DisplacementSeries<'a> {
    /// Frame times, s (strictly increasing).
    pub t_s: &'a [f64],
    /// Number of points.
    pub points: usize,
    /// U, V, W, `[frame][point]`, m.
    pub components: [&'a [f64]; 3],
    /// Whether point p is valid in frame k, `[frame][point]`.
    pub valid: &'a [bool],
    /// Per point: RMS per-frame standard uncertainty of each component, m (NaN if unknown).
    pub sigma_m: &'a [[f64; 3]],
}

/// Outcome of one point.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PointVelocityStatus {
    /// Velocities computed.
    Ok,
    /// Fewer valid frames than [`VelocityConfig::min_frames`].
    TooFewFrames,
    /// A fit failed (e.g. the λ search did not converge).
    FitFailed,
}

/// Velocities of every point.
#[derive(Debug, Clone)]
pub struct Velocities {
    /// Vx, Vy, Vz, `[frame][point]`, m/s.
    pub v: [Vec<f64>; 3],
    /// Standard uncertainty of each velocity component, `[frame][point]`, m/s (NaN where the
    /// displacement σ is unknown; empty for components not in [`VelocityConfig::sigma_for`]).
    pub sigma_mps: [Vec<f64>; 3],
    /// λ used per point and component, m²·s³ (NaN where no fit).
    pub lambda: Vec<[f64; 3]>,
    /// Per-point outcome.
    pub status: Vec<PointVelocityStatus>,
}

/// Exact slope-noise gains `‖A_k·‖` of a fixed-λ spline on the times `t`.
pub fn slope_noise_gain(t: &[f64], lambda: f64) -> Result<Vec<f64>> {
    let n = t.len();
    let cfg = SplineConfig {
        smoothing: Smoothing::Fixed(lambda),
        ..SplineConfig::default()
    };
    let mut ws = SplineWorkspace::new();
    let mut e = vec![0.0; n];
    let mut value = vec![0.0; n];
    let mut rate = vec![0.0; n];
    let mut g2 = vec![0.0; n];
    for i in 0..n {
        e[i] = 1.0;
        smooth_into(t, &e, None, &cfg, &mut ws, &mut value, &mut rate)?;
        for (g, r) in g2.iter_mut().zip(&rate) {
            *g += r * r;
        }
        e[i] = 0.0;
    }
    Ok(g2.into_iter().map(f64::sqrt).collect())
}

/// Gains on a log-λ grid, filled on demand.
struct GainTable<'a> {
    t: &'a [f64],
    grid: Mutex<BTreeMap<i64, std::sync::Arc<Vec<f64>>>>,
}

const GAIN_STEPS_PER_DECADE: f64 = 20.0;

impl GainTable<'_> {
    fn at_key(&self, key: i64) -> Result<std::sync::Arc<Vec<f64>>> {
        if let Some(g) = self.grid.lock().map_err(poisoned)?.get(&key) {
            return Ok(g.clone());
        }
        let g = std::sync::Arc::new(slope_noise_gain(
            self.t,
            10f64.powf(key as f64 / GAIN_STEPS_PER_DECADE),
        )?);
        self.grid.lock().map_err(poisoned)?.insert(key, g.clone());
        Ok(g)
    }

    /// Gain at knot k for λ, interpolated in log λ.
    fn gains(&self, lambda: f64, out: &mut [f64]) -> Result<()> {
        if lambda <= 0.0 {
            let g = slope_noise_gain(self.t, 0.0)?;
            out.copy_from_slice(&g);
            return Ok(());
        }
        let x = lambda.log10() * GAIN_STEPS_PER_DECADE;
        let k0 = x.floor() as i64;
        let f = x - k0 as f64;
        let (a, b) = (self.at_key(k0)?, self.at_key(k0 + 1)?);
        for ((o, ga), gb) in out.iter_mut().zip(a.iter()).zip(b.iter()) {
            *o = ga * (1.0 - f) + gb * f;
        }
        Ok(())
    }
}

fn poisoned<T>(_: T) -> Error {
    Error::invalid("velocity gain table", "a worker thread panicked")
}

/// One point's result.
struct PointOut {
    v: [Vec<f64>; 3],
    s: [Vec<f64>; 3],
    lambda: [f64; 3],
    status: PointVelocityStatus,
}

/// Smooth every point's U, V, W and differentiate.
pub fn velocities(d: &DisplacementSeries<'_>, cfg: &VelocityConfig) -> Result<Velocities> {
    cfg.validate()?;
    let nt = d.t_s.len();
    let np = d.points;
    for (name, len) in [
        ("U", d.components[0].len()),
        ("V", d.components[1].len()),
        ("W", d.components[2].len()),
        ("valid", d.valid.len()),
    ] {
        if len != nt * np {
            return Err(Error::invalid(
                "displacement series",
                format!("{name} has {len} values for {nt} frames × {np} points"),
            ));
        }
    }
    if d.sigma_m.len() != np {
        return Err(Error::invalid(
            "displacement series",
            format!("{} uncertainties for {np} points", d.sigma_m.len()),
        ));
    }
    for (k, w) in d.t_s.windows(2).enumerate() {
        if !(w[0].is_finite() && w[1].is_finite() && w[1] > w[0]) {
            return Err(Error::invalid(
                "frame times",
                format!(
                    "not strictly increasing at frame {}: {} s then {} s",
                    k + 1,
                    w[0],
                    w[1]
                ),
            ));
        }
    }
    let table = GainTable {
        t: d.t_s,
        grid: Mutex::new(BTreeMap::new()),
    };
    let bar = if cfg.progress {
        indicatif::ProgressBar::new(np as u64).with_message("velocities")
    } else {
        indicatif::ProgressBar::hidden()
    };
    let go = || -> Result<Velocities> {
        let mut out = Velocities {
            v: std::array::from_fn(|_| vec![f64::NAN; nt * np]),
            sigma_mps: std::array::from_fn(|c| {
                if cfg.sigma_for[c] {
                    vec![f64::NAN; nt * np]
                } else {
                    Vec::new()
                }
            }),
            lambda: vec![[f64::NAN; 3]; np],
            status: vec![PointVelocityStatus::FitFailed; np],
        };
        const CHUNK: usize = 8192;
        for c0 in (0..np).step_by(CHUNK) {
            let c1 = (c0 + CHUNK).min(np);
            let res: Vec<Result<PointOut>> = (c0..c1)
                .into_par_iter()
                .map_init(
                    || {
                        let scratch = std::array::from_fn(|_| vec![0.0; nt]);
                        (SplineWorkspace::new(), scratch, vec![0.0; nt])
                    },
                    |(ws, value, gain), p| point(d, cfg, &table, p, ws, value, gain),
                )
                .collect();
            for (p, r) in (c0..c1).zip(res) {
                let r = r?;
                for c in 0..3 {
                    for k in 0..nt {
                        out.v[c][k * np + p] = r.v[c][k];
                    }
                    if cfg.sigma_for[c] {
                        for k in 0..nt {
                            out.sigma_mps[c][k * np + p] = r.s[c][k];
                        }
                    }
                }
                out.lambda[p] = r.lambda;
                out.status[p] = r.status;
            }
            bar.inc((c1 - c0) as u64);
        }
        bar.finish_and_clear();
        Ok(out)
    };
    crate::with_threads(cfg.threads, go)?
}

fn point(
    d: &DisplacementSeries<'_>,
    cfg: &VelocityConfig,
    table: &GainTable<'_>,
    p: usize,
    ws: &mut SplineWorkspace,
    value: &mut [Vec<f64>; 3],
    gain: &mut [f64],
) -> Result<PointOut> {
    let nt = d.t_s.len();
    let np = d.points;
    let nan = || vec![f64::NAN; nt];
    let mut out = PointOut {
        v: [nan(), nan(), nan()],
        s: [nan(), nan(), nan()],
        lambda: [f64::NAN; 3],
        status: PointVelocityStatus::Ok,
    };
    let frames: Vec<usize> = (0..nt)
        .filter(|&k| d.valid[k * np + p] && (0..3).all(|c| d.components[c][k * np + p].is_finite()))
        .collect();
    if frames.len() < cfg.min_frames {
        out.status = PointVelocityStatus::TooFewFrames;
        return Ok(out);
    }
    let complete = frames.len() == nt;
    let t: Vec<f64> = frames.iter().map(|&k| d.t_s[k]).collect();
    let ys: [Vec<f64>; 3] = std::array::from_fn(|c| {
        frames
            .iter()
            .map(|&k| d.components[c][k * np + p])
            .collect()
    });
    let scfgs: [SplineConfig; 3] = std::array::from_fn(|c| {
        let sigma = d.sigma_m[p][c];
        let smoothing = match cfg.smoothing {
            VelocitySmoothing::Gcv => Smoothing::Gcv,
            VelocitySmoothing::Fixed(l) => Smoothing::Fixed(l),
            VelocitySmoothing::FromUncertainty => {
                if sigma.is_finite() && sigma > 0.0 {
                    Smoothing::NoiseSigma(sigma)
                } else {
                    Smoothing::Gcv
                }
            }
        };
        SplineConfig {
            smoothing,
            grid_per_decade: cfg.grid_per_decade,
            log10_tolerance: cfg.log10_tolerance,
        }
    });
    // Complete records share their times: the three components' λ scans run side by side
    // (the same numbers as one by one, see `smooth_many_into`).
    let mut batch: [Option<Result<SplineInfo>>; 3] = [None, None, None];
    if complete && !matches!(cfg.smoothing, VelocitySmoothing::Fixed(_)) {
        let [v0, v1, v2] = &mut out.v;
        let [s0, s1, s2] = value;
        batch = smooth_many_into(
            &t,
            [&ys[0], &ys[1], &ys[2]],
            None,
            [&scfgs[0], &scfgs[1], &scfgs[2]],
            ws,
            [s0, s1, s2],
            [v0, v1, v2],
        )
        .map(Some);
    }
    for c in 0..3 {
        let y = &ys[c];
        let scfg = &scfgs[c];
        let sigma = d.sigma_m[p][c];
        let lambda;
        if complete {
            let rate = &mut out.v[c];
            let fitted = match batch[c].take() {
                Some(fit) => fit,
                None => smooth_into(&t, y, None, scfg, ws, &mut value[0], rate),
            };
            match fitted {
                Ok(info) => lambda = info.lambda,
                Err(_) => {
                    out.status = PointVelocityStatus::FitFailed;
                    out.v = [nan(), nan(), nan()];
                    return Ok(out);
                }
            }
        } else {
            let fit = match smooth(&t, y, None, scfg) {
                Ok(f) => f,
                Err(_) => {
                    out.status = PointVelocityStatus::FitFailed;
                    out.v = [nan(), nan(), nan()];
                    return Ok(out);
                }
            };
            lambda = fit.info.lambda;
            let (first, last) = (t[0], t[t.len() - 1]);
            for (k, vk) in out.v[c].iter_mut().enumerate() {
                let tk = d.t_s[k];
                *vk = if tk >= first && tk <= last {
                    fit.rate_at(tk)
                } else {
                    f64::NAN
                };
            }
        }
        out.lambda[c] = lambda;
        if sigma.is_finite() && cfg.sigma_for[c] {
            if complete {
                table.gains(lambda, gain)?;
                for (s, g) in out.s[c].iter_mut().zip(gain.iter()) {
                    *s = sigma * g;
                }
            } else {
                // Gains of this point's own times, spread back to the frames it has; frames
                // in a gap take the larger gain of their neighbours.
                let g = slope_noise_gain(&t, lambda)?;
                for k in 0..nt {
                    let tk = d.t_s[k];
                    if tk < t[0] || tk > t[t.len() - 1] {
                        continue;
                    }
                    let i = t.partition_point(|&x| x < tk);
                    let gk = if t.get(i) == Some(&tk) {
                        g[i]
                    } else {
                        g[i - 1].max(g[i])
                    };
                    out.s[c][k] = sigma * gk;
                }
            }
        }
    }
    Ok(out)
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn gain_matches_the_monte_carlo_scatter_of_the_slope() {
        // 64 samples at 100 ns, a fixed λ; the slope's scatter over many noise draws must
        // match σ·gain (Monte Carlo error of a std from 2000 draws ≈ 1.6 %).
        let t: Vec<f64> = (0..64).map(|k| k as f64 * 1e-7).collect();
        let lambda = 1e-21;
        let g = slope_noise_gain(&t, lambda).unwrap();
        let cfg = SplineConfig {
            smoothing: Smoothing::Fixed(lambda),
            ..SplineConfig::default()
        };
        let mut state = 12345u64;
        let mut gauss = || {
            // Box–Muller on a xorshift stream.
            let mut u = || {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                (state >> 11) as f64 / (1u64 << 53) as f64
            };
            let (a, b) = (u().max(1e-300), u());
            (-2.0 * a.ln()).sqrt() * (std::f64::consts::TAU * b).cos()
        };
        let draws = 2000;
        let mut s2 = vec![0.0; 64];
        let sigma = 2e-6;
        for _ in 0..draws {
            let y: Vec<f64> = t.iter().map(|_| sigma * gauss()).collect();
            let f = smooth(&t, &y, None, &cfg).unwrap();
            for (k, s) in s2.iter_mut().enumerate() {
                *s += f.rate_at(t[k]).powi(2);
            }
        }
        for k in [0, 10, 32, 63] {
            let mc = (s2[k] / draws as f64).sqrt();
            let rel = mc / (sigma * g[k]) - 1.0;
            assert!(
                rel.abs() < 0.06,
                "knot {k}: MC {mc}, predicted {}",
                sigma * g[k]
            );
        }
    }

    #[test]
    fn rate_at_knots_equals_the_fitted_rate() {
        let t: Vec<f64> = (0..20).map(|k| k as f64 * 1e-7).collect();
        let y: Vec<f64> = t.iter().map(|&x| (x * 3e6).sin() * 1e-5).collect();
        let cfg = SplineConfig {
            smoothing: Smoothing::Fixed(1e-22),
            ..SplineConfig::default()
        };
        let f = smooth(&t, &y, None, &cfg).unwrap();
        let mut ws = SplineWorkspace::new();
        let (mut v, mut r) = (vec![0.0; 20], vec![0.0; 20]);
        smooth_into(&t, &y, None, &cfg, &mut ws, &mut v, &mut r).unwrap();
        for k in 0..20 {
            assert!((f.rate_at(t[k]) - r[k]).abs() < 1e-9 * r[k].abs().max(1.0));
        }
    }

    #[test]
    fn a_gap_is_bridged_and_a_sparse_point_refused() {
        // Two points, 12 frames, W = 100 m/s · t; point 0 misses frame 5, point 1 has 3 frames.
        let nt = 12;
        let t: Vec<f64> = (0..nt).map(|k| k as f64 * 1e-7).collect();
        let mut w = vec![0.0; nt * 2];
        let mut valid = vec![true; nt * 2];
        for k in 0..nt {
            w[k * 2] = 100.0 * t[k];
            w[k * 2 + 1] = 100.0 * t[k];
            valid[k * 2 + 1] = k < 3;
        }
        valid[5 * 2] = false;
        let zero = vec![0.0; nt * 2];
        let sig = vec![[1e-7; 3]; 2];
        let d = DisplacementSeries {
            t_s: &t,
            points: 2,
            components: [&zero, &zero, &w],
            valid: &valid,
            sigma_m: &sig,
        };
        let r = velocities(&d, &VelocityConfig::default()).unwrap();
        assert_eq!(r.status[0], PointVelocityStatus::Ok);
        assert_eq!(r.status[1], PointVelocityStatus::TooFewFrames);
        for k in 0..nt {
            // A straight line is reproduced exactly by any λ.
            assert!((r.v[2][k * 2] - 100.0).abs() < 1e-6, "{}", r.v[2][k * 2]);
            assert!(r.sigma_mps[2][k * 2].is_finite());
            assert!(r.v[2][k * 2 + 1].is_nan());
        }
    }
}
