//! Shock metrics of one free-surface velocity profile, following the reference study's
//! definitions (sections 3.1–3.2 of "Mesoscale shock structure in particulate composites").
//!
//! Given `u_fs(t)` (free-surface normal velocity, m/s, `t` in s with `t = 0` at
//! flyer–target contact unless `contact_time_s` says otherwise), the sample thickness `h`
//! and initial density `ρ0`:
//!
//! - **Hugoniot free-surface velocity** `u_fs,H`: the mean over the plateau that follows
//!   the rise (see [`Plateau`] for how it is found and reported);
//! - **arrival time** `t_a`: when `u_fs` reaches 10 % of `u_fs,H`, from a least-squares fit of
//!   a split-normal rise to the record (see [`rise`] for the model, its fallbacks to an erf and
//!   to the crossing of the samples, and the sources);
//! - **rise time** `Δt = t_90 − t_10` (10–90 %, same fit);
//! - `u_p = u_fs,H / 2`; `U_s = h / (t_a − t_contact)`; stress `σ = ρ0 U_s u_p`;
//!   strain `ε = u_p / U_s`; strain rate `ε̇ = σ / (Δt ρ0 U_s²)` (study eq. 5, after
//!   Vogler et al. 2012), which equals `ε / Δt`;
//! - shock viscosity `η = 0.25 S σ Δt` (Grady 2010) and Bland's minimum thickness for a
//!   steady shock `Δh = 3 C0 U_s Δt / (8 S u_p)` (Bland 1965; study eq. 3), both when the
//!   Hugoniot `U_s = C0 + S u_p` of the material is given; the sample is thick enough when
//!   `h ≥ Δh`;
//! - uncertainties of arrival and rise time by the delta method from the fit's parameter
//!   covariance (in the crossing fallback: `σ_t(f) = √(σ_b² + (f σ_H)²) / |du_fs/dt|` from the
//!   baseline noise σ_b and the plateau mean's standard error σ_H, `σ_Δt = √(σ_t10² + σ_t90²)`).
//!
//! The study's Table 4 strain-rate column does not follow its own eq. 5 (it is 23–66 %
//! higher than `σ / (Δt ρ0 U_s²)` computed from the same table); this module follows the
//! equation, and `tests/metrics.rs` documents the difference row by row.

pub mod fit;
pub mod rise;

pub use rise::{
    estimate_rise, estimate_rise_with, FitFailure, RiseConfig, RiseEstimate, RiseMethod,
};

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::guards;

/// How the plateau (Hugoniot state) is searched for.
///
/// Windows of `window` samples are slid along the record after the rough half-height
/// crossing; only windows whose mean is at least `min_level_fraction` of the highest
/// (median-filtered) level are candidates, so a late release or spall signal is never taken
/// for the Hugoniot state. Among them, the spread (standard deviation about the window mean)
/// is minimised; the earliest window whose spread is within `spread_factor` of that minimum
/// (or below `flat_fraction` of the level) is chosen, so a slowly rounding "lazy S" top or an
/// overshoot is passed over and the first steady part is taken. The chosen window then grows
/// forward and backward while samples stay within `band_sigmas` spreads of the mean. A window
/// whose linear drift exceeds `max_drift_fraction` of the level (beyond what noise explains)
/// is retried with a window of `min_samples` (a short plateau cut by an early release:
/// a short window fits inside it, and its narrow growth band stops at the release); when
/// that drifts too, the profile never reaches a plateau: an error.
#[derive(Debug, Clone, PartialEq)]
pub struct PlateauConfig {
    /// Smallest window, in samples.
    pub min_samples: usize,
    /// Window length as a fraction of the samples after the half-height crossing
    /// (used when larger than `min_samples`).
    pub window_fraction: f64,
    /// Candidate windows must have a mean of at least this fraction of the peak level.
    pub min_level_fraction: f64,
    /// A window whose spread is within this factor of the smallest spread is acceptable.
    pub spread_factor: f64,
    /// A window whose spread is below this fraction of the level is acceptable regardless.
    pub flat_fraction: f64,
    /// Growth band half-width, in spreads.
    pub band_sigmas: f64,
    /// Largest drift across the window (fraction of the level) still called a plateau.
    pub max_drift_fraction: f64,
}

impl Default for PlateauConfig {
    fn default() -> Self {
        PlateauConfig {
            min_samples: 5,
            window_fraction: 0.2,
            min_level_fraction: 0.7,
            spread_factor: 1.5,
            flat_fraction: 0.0005,
            band_sigmas: 3.0,
            max_drift_fraction: 0.03,
        }
    }
}

/// Inputs of [`analyze`] besides the profile itself.
#[derive(Debug, Clone, PartialEq)]
pub struct MetricsConfig {
    /// Sample thickness `h`, m.
    pub thickness_m: f64,
    /// Initial density of the sample `ρ0`, kg/m³.
    pub rho0_kgpm3: f64,
    /// Bulk sound speed `C0` of the sample's linear Hugoniot, m/s (for Bland and η).
    pub c0_mps: Option<f64>,
    /// Slope `S` of the sample's linear Hugoniot (for Bland and η).
    pub s: Option<f64>,
    /// Time of flyer–target contact, s.
    pub contact_time_s: f64,
    /// Plateau search settings.
    pub plateau: PlateauConfig,
    /// Plausibility guards ([`crate::guards`]): refuse a thickness, density, record
    /// duration, velocity or shock velocity outside the field's ranges, and a shock velocity
    /// more than a factor 1.5 off the stated Hugoniot (warn beyond 10 %). `false` is
    /// `--no-guards`.
    pub guards: bool,
}

impl MetricsConfig {
    /// A configuration with the required physical inputs and defaults elsewhere.
    pub fn new(thickness_m: f64, rho0_kgpm3: f64) -> Self {
        MetricsConfig {
            thickness_m,
            rho0_kgpm3,
            c0_mps: None,
            s: None,
            contact_time_s: 0.0,
            plateau: PlateauConfig::default(),
            guards: true,
        }
    }

    /// Check the physical inputs.
    pub fn validate(&self) -> Result<()> {
        if !(self.thickness_m.is_finite() && self.thickness_m > 0.0) {
            return Err(Error::invalid(
                "thickness",
                format!(
                    "h must be a positive length in metres, got {}",
                    self.thickness_m
                ),
            ));
        }
        if !(self.rho0_kgpm3.is_finite() && self.rho0_kgpm3 > 0.0) {
            return Err(Error::invalid(
                "rho0",
                format!(
                    "ρ0 must be a positive density in kg/m³, got {}",
                    self.rho0_kgpm3
                ),
            ));
        }
        if let Some(c0) = self.c0_mps {
            if !(c0.is_finite() && c0 > 0.0) {
                return Err(Error::invalid(
                    "c0",
                    format!("C0 must be > 0 m/s, got {c0}"),
                ));
            }
        }
        if let Some(s) = self.s {
            if !(s.is_finite() && s > 0.0) {
                return Err(Error::invalid("s", format!("S must be > 0, got {s}")));
            }
        }
        if !self.contact_time_s.is_finite() {
            return Err(Error::invalid("contact time", "must be finite"));
        }
        let p = &self.plateau;
        if p.min_samples < 3
            || !(p.window_fraction > 0.0 && p.window_fraction < 1.0)
            || !(p.min_level_fraction > 0.0 && p.min_level_fraction < 1.0)
            || p.spread_factor < 1.0
            || p.flat_fraction < 0.0
            || p.band_sigmas <= 0.0
            || p.max_drift_fraction <= 0.0
        {
            return Err(Error::invalid("plateau settings", format!("{p:?}")));
        }
        Ok(())
    }
}

/// The plateau taken as the Hugoniot state, and how it was chosen.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Plateau {
    /// First sample time of the plateau, s.
    pub start_s: f64,
    /// Last sample time of the plateau, s.
    pub end_s: f64,
    /// Number of samples averaged.
    pub samples: usize,
    /// Mean free-surface velocity over the plateau, m/s.
    pub mean_mps: f64,
    /// Standard deviation over the plateau, m/s.
    pub spread_mps: f64,
    /// Standard error of the mean, m/s.
    pub mean_se_mps: f64,
    /// Linear drift across the plateau (slope × duration), m/s.
    pub drift_mps: f64,
    /// Highest level of the median-filtered profile, m/s (above the plateau for an overshoot).
    pub peak_mps: f64,
    /// How the plateau was chosen, in words.
    pub method: String,
}

/// Fewest samples strictly between the 10 % and 90 % crossings for a resolved rise
/// ([`ShockMetrics::rise_resolved`]): with fewer the two crossings fall in adjacent sample
/// intervals and their difference reflects the sampling, not the rise.
pub const MIN_RISE_SAMPLES: usize = 2;

fn resolved_by_default() -> bool {
    true
}

/// The shock metrics of one profile. Field names are the JSON keys of `shockdic metrics
/// --json` and of `report.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ShockMetrics {
    /// Arrival time (10 % crossing), s.
    pub arrival_time_s: f64,
    /// Standard uncertainty of the arrival time, s.
    pub arrival_time_se_s: f64,
    /// 90 % crossing time, s.
    pub t90_s: f64,
    /// 10–90 % rise time, s.
    pub rise_time_s: f64,
    /// Standard uncertainty of the rise time, s.
    pub rise_time_se_s: f64,
    /// Whether the rise is resolved by the samples: at least [`MIN_RISE_SAMPLES`] samples lie
    /// between the 10 % and 90 % crossings. When false the rise happened within about one
    /// sample interval: `rise_time_s` is an upper bound (interpolated crossings of a step
    /// give ≈ 0.8 interval whatever the true rise), the strain rate a lower bound and the
    /// shock width and viscosity upper bounds.
    #[serde(default = "resolved_by_default")]
    pub rise_resolved: bool,
    /// Hugoniot (plateau) free-surface velocity, m/s.
    pub hugoniot_ufs_mps: f64,
    /// Particle velocity `u_fs,H / 2`, m/s.
    pub up_mps: f64,
    /// Shock velocity `h / (t_a − t_contact)`, m/s.
    pub shock_velocity_mps: f64,
    /// Standard uncertainty of the shock velocity from the arrival time, m/s.
    pub shock_velocity_se_mps: f64,
    /// Shock stress `ρ0 U_s u_p`, Pa.
    pub stress_pa: f64,
    /// Shock strain `u_p / U_s`.
    pub strain: f64,
    /// Strain rate `σ / (Δt ρ0 U_s²)`, 1/s.
    pub strain_rate_per_s: f64,
    /// Shock width `U_s Δt`, m.
    pub shock_width_m: f64,
    /// Shock viscosity `0.25 S σ Δt`, Pa·s (null without S).
    pub shock_viscosity_pa_s: Option<f64>,
    /// Bland's minimum thickness `3 C0 U_s Δt / (8 S u_p)`, m (null without C0 and S).
    pub bland_min_thickness_m: Option<f64>,
    /// Whether `h ≥ Δh` (null without C0 and S).
    pub thick_enough: Option<bool>,
    /// Noise standard deviation measured on the baseline before arrival, m/s.
    pub baseline_noise_mps: f64,
    /// Sample thickness used, m.
    pub thickness_m: f64,
    /// Initial density used, kg/m³.
    pub rho0_kgpm3: f64,
    /// Contact time used, s.
    pub contact_time_s: f64,
    /// The plateau taken as the Hugoniot state.
    pub plateau: Plateau,
    /// Plausibility warnings (a result that can be legitimate but deserves a look, e.g. a
    /// shock velocity more than 10 % off the stated Hugoniot); empty when there are none.
    #[serde(default)]
    pub warnings: Vec<String>,
}

/// Compute the shock metrics of the profile `ufs(t)`.
pub fn analyze(t: &[f64], ufs: &[f64], cfg: &MetricsConfig) -> Result<ShockMetrics> {
    cfg.validate()?;
    check_profile(t, ufs)?;
    if cfg.guards {
        guards::THICKNESS.require(cfg.thickness_m)?;
        guards::DENSITY.require(cfg.rho0_kgpm3)?;
        guards::RECORD_SPAN
            .check(t[t.len() - 1] - t[0])
            .map_err(|m| {
                Error::invalid(
                    "profile times",
                    format!("{m}; the column t must be in seconds"),
                )
            })?;
    }
    let plateau = find_plateau(t, ufs, &cfg.plateau)?;
    let h_level = plateau.mean_mps;
    if cfg.guards {
        guards::VELOCITY
            .check(h_level)
            .map_err(|m| Error::invalid("profile", format!("plateau free-surface {m}")))?;
    }

    let rise_est = rise::estimate_rise(t, ufs, &plateau)?;
    let (t10, t90, rise) = (
        rise_est.arrival_time_s,
        rise_est.t90_s,
        rise_est.rise_time_s,
    );
    let (se_t10, baseline_noise) = (rise_est.arrival_time_se_s, rise_est.baseline_noise_mps);

    let transit = t10 - cfg.contact_time_s;
    if transit <= 0.0 {
        return Err(Error::invalid(
            "profile",
            format!(
                "the arrival time {t10:e} s is not after the contact time {:e} s",
                cfg.contact_time_s
            ),
        ));
    }
    let up = 0.5 * h_level;
    let us = cfg.thickness_m / transit;
    let stress = cfg.rho0_kgpm3 * us * up;
    let strain = up / us;
    let strain_rate = stress / (rise * cfg.rho0_kgpm3 * us * us);
    let viscosity = cfg.s.map(|s| 0.25 * s * stress * rise);
    let bland = match (cfg.c0_mps, cfg.s) {
        (Some(c0), Some(s)) => Some(3.0 * c0 * us * rise / (8.0 * s * up)),
        _ => None,
    };
    let mut warnings = Vec::new();
    if cfg.guards {
        guards::SHOCK_VELOCITY.check(us).map_err(|m| {
            Error::invalid(
                "shock velocity",
                format!(
                    "{m}; Us = thickness / (arrival − contact) = {} m / {} s: check the \
                     thickness, the contact time and the time of frame 0",
                    guards::fmt_g(cfg.thickness_m),
                    guards::fmt_g(transit)
                ),
            )
        })?;
        if us <= up {
            return Err(Error::invalid(
                "shock velocity",
                format!(
                    "Us = {us:.1} m/s is not above up = {up:.1} m/s (a strain ≥ 1): check the \
                     thickness and the times"
                ),
            ));
        }
        if let (Some(c0), Some(s)) = (cfg.c0_mps, cfg.s) {
            match guards::hugoniot_consistency(us, up, c0, s) {
                Err(m) => return Err(Error::invalid("shock velocity", m)),
                Ok(Some(w)) => warnings.push(w),
                Ok(None) => {}
            }
        }
    }
    Ok(ShockMetrics {
        arrival_time_s: t10,
        arrival_time_se_s: se_t10,
        t90_s: t90,
        rise_time_s: rise,
        rise_time_se_s: rise_est.rise_time_se_s,
        rise_resolved: t.iter().filter(|&&x| x > t10 && x < t90).count() >= MIN_RISE_SAMPLES,
        hugoniot_ufs_mps: h_level,
        up_mps: up,
        shock_velocity_mps: us,
        shock_velocity_se_mps: us * se_t10 / transit,
        stress_pa: stress,
        strain,
        strain_rate_per_s: strain_rate,
        shock_width_m: us * rise,
        shock_viscosity_pa_s: viscosity,
        bland_min_thickness_m: bland,
        thick_enough: bland.map(|d| cfg.thickness_m >= d),
        baseline_noise_mps: baseline_noise,
        thickness_m: cfg.thickness_m,
        rho0_kgpm3: cfg.rho0_kgpm3,
        contact_time_s: cfg.contact_time_s,
        plateau,
        warnings,
    })
}

/// Check a record: equal lengths, at least 8 samples, finite values, strictly increasing times.
pub fn check_profile(t: &[f64], ufs: &[f64]) -> Result<()> {
    if t.len() != ufs.len() {
        return Err(Error::invalid(
            "profile",
            format!("{} times but {} velocities", t.len(), ufs.len()),
        ));
    }
    if t.len() < 8 {
        return Err(Error::invalid(
            "profile",
            format!(
                "{} samples is too few: need a baseline, a rise and a plateau (at least 8)",
                t.len()
            ),
        ));
    }
    for i in 0..t.len() {
        if !t[i].is_finite() {
            return Err(Error::invalid(
                "profile",
                format!("sample {i}: t is {}", t[i]),
            ));
        }
        if !ufs[i].is_finite() {
            return Err(Error::invalid(
                "profile",
                format!("sample {i} (t = {}): ufs is {}", t[i], ufs[i]),
            ));
        }
        if i > 0 && t[i] <= t[i - 1] {
            let what = if t[i] == t[i - 1] {
                "repeated"
            } else {
                "decreasing"
            };
            return Err(Error::invalid(
                "profile",
                format!(
                    "samples {} and {i}: {what} time ({} then {}); t must increase",
                    i - 1,
                    t[i - 1],
                    t[i]
                ),
            ));
        }
    }
    Ok(())
}

pub(crate) fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len() as f64
}

pub(crate) fn std_dev(v: &[f64]) -> f64 {
    let m = mean(v);
    (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (v.len().max(2) - 1) as f64).sqrt()
}

/// Median of `v` (sorted in place; the mean of the middle two for an even count).
pub(crate) fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    let k = v.len();
    if k % 2 == 1 {
        v[k / 2]
    } else {
        0.5 * (v[k / 2 - 1] + v[k / 2])
    }
}

/// Robust noise level from first differences: 1.4826·MAD(Δy)/√2 (insensitive to the few
/// large differences of the rise).
pub(crate) fn difference_noise(y: &[f64]) -> f64 {
    let mut d: Vec<f64> = y.windows(2).map(|w| w[1] - w[0]).collect();
    let med = median(&mut d.clone());
    for x in d.iter_mut() {
        *x = (*x - med).abs();
    }
    1.4826 * median(&mut d) / std::f64::consts::SQRT_2
}

/// Least-squares slope of `y` against `t`.
fn slope(t: &[f64], y: &[f64]) -> f64 {
    let (mt, my) = (mean(t), mean(y));
    let sxx: f64 = t.iter().map(|x| (x - mt).powi(2)).sum();
    let sxy: f64 = t.iter().zip(y).map(|(x, v)| (x - mt) * (v - my)).sum();
    sxy / sxx
}

/// Find the plateau (Hugoniot state) of a record, as [`PlateauConfig`] describes; an error when
/// the record never reaches one.
pub fn find_plateau(t: &[f64], y: &[f64], cfg: &PlateauConfig) -> Result<Plateau> {
    let n = y.len();
    // Median of 5 removes isolated spikes before the rough level and half-height crossing.
    let smooth: Vec<f64> = (0..n)
        .map(|i| {
            let (a, b) = (i.saturating_sub(2), (i + 3).min(n));
            let mut w = y[a..b].to_vec();
            median(&mut w)
        })
        .collect();
    let peak = smooth.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let base = smooth[0].min(smooth[1]);
    if peak.is_nan() || peak <= 0.0 || peak - base <= 0.0 {
        return Err(Error::invalid(
            "profile",
            "the free-surface velocity never rises above zero: no shock in the record",
        ));
    }
    let i50 = smooth
        .iter()
        .position(|&v| v >= 0.5 * peak)
        .unwrap_or(n - 1);
    let n_post = n - i50;
    let window = cfg
        .min_samples
        .max((cfg.window_fraction * n_post as f64).round() as usize);
    if n_post < window {
        return Err(Error::invalid(
            "profile",
            format!(
                "the record ends {n_post} samples after the half-height crossing; a plateau needs at least {window}: the profile never reaches a plateau"
            ),
        ));
    }
    let noise = difference_noise(y);
    // A plateau shorter than the window (an early release) makes every window drift: try
    // the shortest window before calling the record plateau-free.
    let first = match plateau_with_window(t, y, cfg, i50, peak, noise, window) {
        Ok(p) => return Ok(p),
        Err(e) => e,
    };
    if window > cfg.min_samples {
        if let Ok(p) = plateau_with_window(t, y, cfg, i50, peak, noise, cfg.min_samples) {
            return Ok(p);
        }
    }
    Err(first)
}

/// [`find_plateau`] with one window length.
fn plateau_with_window(
    t: &[f64],
    y: &[f64],
    cfg: &PlateauConfig,
    i50: usize,
    peak: f64,
    noise: f64,
    window: usize,
) -> Result<Plateau> {
    let n = y.len();
    // Spread of every candidate window.
    let mut spreads: Vec<(usize, f64, f64)> = Vec::new(); // (start, mean, spread)
    for s in i50..=n - window {
        let w = &y[s..s + window];
        let m = mean(w);
        if m < cfg.min_level_fraction * peak {
            continue;
        }
        spreads.push((s, m, std_dev(w)));
    }
    let best = spreads.iter().map(|c| c.2).fold(f64::INFINITY, f64::min);
    if !best.is_finite() {
        return Err(Error::invalid(
            "profile",
            format!(
                "no window of {window} samples after the rise stays above {:.0}% of the peak level: the profile never reaches a plateau",
                cfg.min_level_fraction * 100.0
            ),
        ));
    }
    let &(s0, m0, sp0) = spreads
        .iter()
        .find(|c| c.2 <= cfg.spread_factor * best || c.2 <= cfg.flat_fraction * c.1.abs())
        .unwrap_or(&spreads[0]);
    // Grow forward and backward while samples stay in the band.
    let band = cfg.band_sigmas * sp0.max(noise).max(cfg.flat_fraction * m0.abs());
    let mut a = s0;
    let mut b = s0 + window; // exclusive
    let mut misses = 0;
    let mut k = b;
    while k < n {
        if (y[k] - m0).abs() <= band {
            b = k + 1;
            misses = 0;
        } else {
            misses += 1;
            if misses > 2 {
                break;
            }
        }
        k += 1;
    }
    while a > i50 && (y[a - 1] - m0).abs() <= band.min(0.05 * m0.abs()) {
        a -= 1;
    }
    let w = &y[a..b];
    let tw = &t[a..b];
    let m = mean(w);
    let spread = std_dev(w);
    let duration = tw[tw.len() - 1] - tw[0];
    let b_fit = slope(tw, w);
    let drift = b_fit * duration;
    // Drift uncertainty from noise alone: σ_r·√(12/N) for an evenly sampled window, with σ_r
    // the scatter about the fitted line (a ramp has none, a noisy plateau its noise).
    let mt = mean(tw);
    let resid: Vec<f64> = tw
        .iter()
        .zip(w)
        .map(|(x, v)| v - m - b_fit * (x - mt))
        .collect();
    let drift_noise = std_dev(&resid) * (12.0 / w.len() as f64).sqrt();
    if drift.abs() > cfg.max_drift_fraction * m.abs() + 3.0 * drift_noise {
        return Err(Error::invalid(
            "profile",
            format!(
                "the flattest part after the rise ({:e} … {:e} s) still drifts by {drift:.3} m/s ({:.1}% of its mean {m:.3} m/s): the profile never reaches a plateau",
                tw[0],
                tw[tw.len() - 1],
                100.0 * drift.abs() / m.abs()
            ),
        ));
    }
    Ok(Plateau {
        start_s: tw[0],
        end_s: tw[tw.len() - 1],
        samples: w.len(),
        mean_mps: m,
        spread_mps: spread,
        mean_se_mps: spread / (w.len() as f64).sqrt(),
        drift_mps: drift,
        peak_mps: peak,
        method: format!(
            "earliest {window}-sample window after the half-height crossing with spread within {}x of the flattest (or below {}% of its level), grown while samples stay within {:.4} m/s of its mean",
            cfg.spread_factor,
            cfg.flat_fraction * 100.0,
            band
        ),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn difference_noise_of_white_noise() {
        // Alternating ±1: first differences are ±2, MAD = 0 around median... use a
        // deterministic pseudo-random sequence instead.
        let mut s = 12345u64;
        let y: Vec<f64> = (0..4000)
            .map(|_| {
                // Sum of 12 uniforms − 6 ≈ N(0,1).
                (0..12)
                    .map(|_| {
                        s = s
                            .wrapping_mul(6364136223846793005)
                            .wrapping_add(1442695040888963407);
                        (s >> 11) as f64 / (1u64 << 53) as f64
                    })
                    .sum::<f64>()
                    - 6.0
            })
            .collect();
        let sigma = difference_noise(&y);
        assert!((sigma - 1.0).abs() < 0.06, "{sigma}");
    }
}
