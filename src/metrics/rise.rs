//! The rise of one velocity record: arrival (10 % crossing), 90 % crossing, 10–90 rise time and
//! plateau level, each with a standard error.
//!
//! One estimator serves the macroscale profile ([`super::analyze`]) and every per-point record
//! of the mesoscale statistics ([`crate::meso`]), so that both are reduced the same way.
//!
//! Method: the crossing of the level `f·u_H` taken is the last upward crossing before the
//! plateau window (robust against baseline noise), by linear interpolation between the two
//! samples around it. Its standard error is `σ_t(f) = √(σ_b² + (f σ_H)²) / |du/dt|`, with σ_b
//! the baseline noise before arrival (or the first-difference noise when the baseline is
//! short), σ_H the plateau mean's standard error and du/dt the slope of the bracketing samples;
//! `σ_Δt = √(σ_t10² + σ_t90²)`.

use serde::{Deserialize, Serialize};

use super::{difference_noise, std_dev, Plateau};
use crate::error::{Error, Result};

/// Crossing times of one record and their standard errors.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RiseEstimate {
    /// Arrival time: the 10 % crossing of the plateau level, s.
    pub arrival_time_s: f64,
    /// Standard error of the arrival time, s.
    pub arrival_time_se_s: f64,
    /// The 90 % crossing, s.
    pub t90_s: f64,
    /// Standard error of the 90 % crossing, s.
    pub t90_se_s: f64,
    /// 10–90 rise time, s.
    pub rise_time_s: f64,
    /// Standard error of the rise time, s.
    pub rise_time_se_s: f64,
    /// Plateau level the crossings refer to, m/s.
    pub plateau_mps: f64,
    /// Standard error of the plateau level, m/s.
    pub plateau_se_mps: f64,
    /// Noise standard deviation of the record (baseline before arrival), m/s.
    pub baseline_noise_mps: f64,
}

/// Estimate the crossings of `v(t)` at 10 % and 90 % of the plateau `plateau` (found by
/// [`super::find_plateau`] on the same record). The record must have passed
/// [`super::check_profile`].
pub fn estimate_rise(t: &[f64], v: &[f64], plateau: &Plateau) -> Result<RiseEstimate> {
    let n = t.len();
    let h_level = plateau.mean_mps;
    let p_start = t
        .iter()
        .position(|&ti| ti >= plateau.start_s)
        .unwrap_or(n - 1);
    let crossing = |f: f64| -> Result<(f64, usize)> {
        let level = f * h_level;
        let k = (0..p_start).rev().find(|&k| v[k] < level).ok_or_else(|| {
            Error::invalid(
                "profile",
                format!(
                    "the profile never lies below {:.0}% of the Hugoniot level ({level:.4} m/s) before the plateau: no arrival in the record",
                    f * 100.0
                ),
            )
        })?;
        let (y0, y1) = (v[k], v[k + 1]);
        let tc = t[k] + (level - y0) / (y1 - y0) * (t[k + 1] - t[k]);
        Ok((tc, k))
    };
    let (t10, k10) = crossing(0.1)?;
    let (t90, k90) = crossing(0.9)?;
    if t90 < t10 {
        return Err(Error::invalid(
            "profile",
            "the 90% crossing comes before the 10% crossing: the rise is not monotonic enough to define a rise time",
        ));
    }
    // Baseline noise: samples well before the 10 % crossing (two samples of margin).
    let base_end = k10.saturating_sub(2);
    let baseline_noise = if base_end >= 3 {
        std_dev(&v[..base_end])
    } else {
        difference_noise(v)
    };
    let slope = |k: usize| ((v[k + 1] - v[k]) / (t[k + 1] - t[k])).abs();
    let se_h = plateau.mean_se_mps;
    let se_t10 = (baseline_noise.powi(2) + (0.1 * se_h).powi(2)).sqrt() / slope(k10);
    let se_t90 = (baseline_noise.powi(2) + (0.9 * se_h).powi(2)).sqrt() / slope(k90);
    Ok(RiseEstimate {
        arrival_time_s: t10,
        arrival_time_se_s: se_t10,
        t90_s: t90,
        t90_se_s: se_t90,
        rise_time_s: t90 - t10,
        rise_time_se_s: (se_t10 * se_t10 + se_t90 * se_t90).sqrt(),
        plateau_mps: h_level,
        plateau_se_mps: se_h,
        baseline_noise_mps: baseline_noise,
    })
}
