//! Fits across several experiments: the Hugoniot `U_s = C0 + S u_p` and the two power laws
//! of the reference study (section 3.2, Figure 3):
//!
//! - `log10 Δt[ns] = a + b·log10 σ[GPa]` (the study reports a = 3.03, b = −0.94);
//! - `log10 σ[GPa] = a + b·log10 ε̇[1/s]` (the study reports −4.4 and 0.49), and the
//!   strain-rate exponent `1/b` of `ε̇ ∝ σ^(1/b)` (the study: ≈ 2.04).
//!
//! Each is an ordinary least-squares straight line with the textbook standard errors
//! (e.g. Draper & Smith, *Applied Regression Analysis*, §1.4):
//! `s² = RSS/(n−2)`, `se(b) = s/√Sxx`, `se(a) = s·√(1/n + x̄²/Sxx)`; the standard error
//! of `1/b` is propagated to first order, `se(b)/b²`. With exactly two experiments the
//! lines pass through both points and the standard errors are undefined (null).
//!
//! Where a strain rate is not given it is computed from the others by the study's eq. 5,
//! `ε̇ = σ/(Δt ρ0 U_s²)`, with `ρ0 = σ/(U_s u_p)`: that is `ε̇ = u_p/(U_s Δt)`.
//!
//! The study's intercept −4.4 of the stress–strain-rate law cannot be reproduced from its
//! own Table 4 in any unit of stress (the slope can): see `tests/fit.rs`.

use serde::Serialize;

use crate::error::{Error, Result};

/// One experiment's reduced data (SI units).
#[derive(Debug, Clone, PartialEq)]
pub struct Experiment {
    /// Name, for messages.
    pub name: String,
    /// Particle velocity, m/s.
    pub up_mps: f64,
    /// Shock velocity, m/s.
    pub shock_velocity_mps: f64,
    /// Shock stress, Pa.
    pub stress_pa: f64,
    /// 10–90 rise time, s.
    pub rise_time_s: f64,
    /// Strain rate, 1/s; computed from the others when `None`.
    pub strain_rate_per_s: Option<f64>,
}

impl Experiment {
    /// The strain rate given, or `u_p/(U_s Δt)` (the study's eq. 5).
    pub fn strain_rate(&self) -> f64 {
        self.strain_rate_per_s
            .unwrap_or(self.up_mps / (self.shock_velocity_mps * self.rise_time_s))
    }

    fn validate(&self) -> Result<()> {
        let checks = [
            ("up_mps", self.up_mps),
            ("shock_velocity_mps", self.shock_velocity_mps),
            ("stress_pa", self.stress_pa),
            ("rise_time_s", self.rise_time_s),
        ];
        for (what, v) in checks {
            if !(v.is_finite() && v > 0.0) {
                return Err(Error::invalid(
                    format!("experiment `{}`", self.name),
                    format!("{what} must be a positive number, got {v}"),
                ));
            }
        }
        if let Some(r) = self.strain_rate_per_s {
            if !(r.is_finite() && r > 0.0) {
                return Err(Error::invalid(
                    format!("experiment `{}`", self.name),
                    format!("strain_rate_per_s must be positive, got {r}"),
                ));
            }
        }
        Ok(())
    }
}

/// A straight line `y = a + b x` fitted by ordinary least squares.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LineFit {
    /// Intercept.
    pub a: f64,
    /// Slope.
    pub b: f64,
    /// Standard error of the intercept (null with two points).
    pub a_se: Option<f64>,
    /// Standard error of the slope (null with two points).
    pub b_se: Option<f64>,
    /// Coefficient of determination.
    pub r_squared: f64,
    /// Number of points.
    pub n: usize,
}

/// The Hugoniot fit `U_s = C0 + S u_p` (JSON keys `c0, s, c0_se, s_se`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct UsUpFit {
    /// Intercept C0, m/s.
    pub c0: f64,
    /// Slope S.
    pub s: f64,
    /// Standard error of C0, m/s.
    pub c0_se: Option<f64>,
    /// Standard error of S.
    pub s_se: Option<f64>,
    /// Coefficient of determination.
    pub r_squared: f64,
}

/// All fits of `shockdic fit`. Field names are the JSON keys.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FitReport {
    /// `U_s = C0 + S u_p`.
    pub us_up: UsUpFit,
    /// `log10 Δt[ns] = a + b log10 σ[GPa]`.
    pub rise_time_vs_stress: LineFit,
    /// `log10 σ[GPa] = a + b log10 ε̇[1/s]`.
    pub stress_vs_strain_rate: LineFit,
    /// `1/b` of the stress–strain-rate law: `ε̇ ∝ σ^(1/b)`.
    pub strain_rate_exponent: f64,
    /// First-order standard error of the exponent.
    pub strain_rate_exponent_se: Option<f64>,
    /// Number of experiments.
    pub experiments: usize,
}

/// Ordinary least squares `y = a + b x`.
pub fn fit_line(x: &[f64], y: &[f64]) -> Result<LineFit> {
    let n = x.len();
    if n != y.len() {
        return Err(Error::invalid(
            "fit",
            format!("{n} x values but {} y values", y.len()),
        ));
    }
    if n < 2 {
        return Err(Error::invalid(
            "fit",
            format!("a straight line needs at least two points, got {n}"),
        ));
    }
    let nf = n as f64;
    let mx = x.iter().sum::<f64>() / nf;
    let my = y.iter().sum::<f64>() / nf;
    let sxx: f64 = x.iter().map(|v| (v - mx).powi(2)).sum();
    let syy: f64 = y.iter().map(|v| (v - my).powi(2)).sum();
    let sxy: f64 = x.iter().zip(y).map(|(a, b)| (a - mx) * (b - my)).sum();
    let scale = x
        .iter()
        .map(|v| v.abs())
        .fold(0.0, f64::max)
        .max(f64::MIN_POSITIVE);
    if sxx.is_nan() || sxx <= 1e-24 * scale * scale * nf {
        return Err(Error::invalid(
            "fit",
            "degenerate fit: all x values are equal, the slope is undetermined",
        ));
    }
    let b = sxy / sxx;
    let a = my - b * mx;
    let rss: f64 = x.iter().zip(y).map(|(u, v)| (v - a - b * u).powi(2)).sum();
    let (a_se, b_se) = if n > 2 {
        let s2 = rss / (nf - 2.0);
        (
            Some((s2 * (1.0 / nf + mx * mx / sxx)).sqrt()),
            Some((s2 / sxx).sqrt()),
        )
    } else {
        (None, None)
    };
    let r_squared = if syy > 0.0 { 1.0 - rss / syy } else { 1.0 };
    Ok(LineFit {
        a,
        b,
        a_se,
        b_se,
        r_squared,
        n,
    })
}

/// Plausibility guards on a table of experiments ([`crate::guards`]): particle and shock
/// velocities in m/s, stress in Pa, rise time in s, strain rate in 1/s. A value outside the
/// field's range is refused with the unit slip that would bring it in ("stress 2.6 Pa: did
/// you mean 2.6e9 Pa (2.6 GPa)?"), naming the experiment.
pub fn check_units(experiments: &[Experiment]) -> Result<()> {
    let obs: Vec<Observation> = experiments
        .iter()
        .map(|e| Observation {
            name: e.name.clone(),
            up_mps: Some(e.up_mps),
            shock_velocity_mps: Some(e.shock_velocity_mps),
            stress_pa: Some(e.stress_pa),
            rise_time_s: Some(e.rise_time_s),
            strain_rate_per_s: e.strain_rate_per_s,
        })
        .collect();
    check_observations(&obs)
}

/// [`check_units`] for observations whose quantities may be absent (each present one is
/// checked).
pub fn check_observations(obs: &[Observation]) -> Result<()> {
    use crate::guards;
    for e in obs {
        let checks = [
            (
                guards::Range {
                    name: "up_mps",
                    ..guards::VELOCITY
                },
                e.up_mps,
            ),
            (
                guards::Range {
                    name: "shock_velocity_mps",
                    ..guards::SHOCK_VELOCITY
                },
                e.shock_velocity_mps,
            ),
            (
                guards::Range {
                    name: "stress_pa",
                    ..guards::STRESS
                },
                e.stress_pa,
            ),
            (
                guards::Range {
                    name: "rise_time_s",
                    ..guards::RISE_TIME
                },
                e.rise_time_s,
            ),
            (
                guards::Range {
                    name: "strain_rate_per_s",
                    ..guards::STRAIN_RATE
                },
                e.strain_rate_per_s,
            ),
        ];
        for (range, v) in checks {
            if let Some(v) = v {
                range
                    .check(v)
                    .map_err(|m| Error::invalid(format!("experiment `{}`", e.name), m))?;
            }
        }
    }
    Ok(())
}

/// Fit the Hugoniot and the two power laws to a set of experiments.
pub fn fit_experiments(experiments: &[Experiment]) -> Result<FitReport> {
    if experiments.len() < 2 {
        return Err(Error::invalid(
            "experiments",
            format!(
                "fits need at least two experiments, got {}",
                experiments.len()
            ),
        ));
    }
    for e in experiments {
        e.validate()?;
    }
    let up: Vec<f64> = experiments.iter().map(|e| e.up_mps).collect();
    let us: Vec<f64> = experiments.iter().map(|e| e.shock_velocity_mps).collect();
    let log_sigma_gpa: Vec<f64> = experiments
        .iter()
        .map(|e| (e.stress_pa / 1e9).log10())
        .collect();
    let log_rise_ns: Vec<f64> = experiments
        .iter()
        .map(|e| (e.rise_time_s * 1e9).log10())
        .collect();
    let log_rate: Vec<f64> = experiments
        .iter()
        .map(|e| e.strain_rate().log10())
        .collect();

    let hug = fit_line(&up, &us).map_err(|e| context(e, "Us–up fit"))?;
    let rise =
        fit_line(&log_sigma_gpa, &log_rise_ns).map_err(|e| context(e, "rise time vs stress"))?;
    let rate =
        fit_line(&log_rate, &log_sigma_gpa).map_err(|e| context(e, "stress vs strain rate"))?;
    if rate.b == 0.0 {
        return Err(Error::invalid(
            "stress vs strain rate",
            "degenerate fit: the slope is zero, so the strain-rate exponent 1/b is undefined",
        ));
    }
    Ok(FitReport {
        us_up: UsUpFit {
            c0: hug.a,
            s: hug.b,
            c0_se: hug.a_se,
            s_se: hug.b_se,
            r_squared: hug.r_squared,
        },
        rise_time_vs_stress: rise,
        stress_vs_strain_rate: rate,
        strain_rate_exponent: 1.0 / rate.b,
        strain_rate_exponent_se: rate.b_se.map(|se| se / (rate.b * rate.b)),
        experiments: experiments.len(),
    })
}

/// One experiment's reduced data where any quantity may be absent (a table without that
/// column, a report without that key). SI units.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Observation {
    /// Name, for messages.
    pub name: String,
    /// Particle velocity, m/s.
    pub up_mps: Option<f64>,
    /// Shock velocity, m/s.
    pub shock_velocity_mps: Option<f64>,
    /// Shock stress, Pa.
    pub stress_pa: Option<f64>,
    /// 10–90 rise time, s.
    pub rise_time_s: Option<f64>,
    /// Strain rate, 1/s; from eq. 5 (`u_p/(U_s Δt)`) where absent and the three are known.
    pub strain_rate_per_s: Option<f64>,
}

impl Observation {
    fn rate(&self) -> Option<f64> {
        self.strain_rate_per_s
            .or_else(|| Some(self.up_mps? / (self.shock_velocity_mps? * self.rise_time_s?)))
    }
}

/// A fit left out because its inputs are absent.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SkippedFit {
    /// The fit's JSON key (`us_up`, `rise_time_vs_stress`, `stress_vs_strain_rate`).
    pub fit: String,
    /// Which quantities are missing, and from which experiment.
    pub reason: String,
}

/// The fits of [`fit_available`]: the keys of [`FitReport`], null where a fit was skipped,
/// plus the list of skipped fits.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PartialFitReport {
    /// `U_s = C0 + S u_p`.
    pub us_up: Option<UsUpFit>,
    /// `log10 Δt[ns] = a + b log10 σ[GPa]`.
    pub rise_time_vs_stress: Option<LineFit>,
    /// `log10 σ[GPa] = a + b log10 ε̇[1/s]`.
    pub stress_vs_strain_rate: Option<LineFit>,
    /// `1/b` of the stress–strain-rate law.
    pub strain_rate_exponent: Option<f64>,
    /// First-order standard error of the exponent.
    pub strain_rate_exponent_se: Option<f64>,
    /// Number of experiments.
    pub experiments: usize,
    /// Fits left out, with the reason.
    pub skipped: Vec<SkippedFit>,
}

/// Each fit that its quantities allow: the Us–up line needs `up` and `Us`; the rise-time law
/// needs stress and rise time; the strain-rate law needs stress and a strain rate (given, or
/// from eq. 5 with up, Us and the rise time). A fit whose quantities are absent in some
/// experiment is skipped and listed in `skipped`; a value present but not positive is an
/// error, as in [`fit_experiments`]. At least one fit must be possible.
pub fn fit_available(obs: &[Observation]) -> Result<PartialFitReport> {
    if obs.len() < 2 {
        return Err(Error::invalid(
            "experiments",
            format!("fits need at least two experiments, got {}", obs.len()),
        ));
    }
    for o in obs {
        for (what, v) in [
            ("up_mps", o.up_mps),
            ("shock_velocity_mps", o.shock_velocity_mps),
            ("stress_pa", o.stress_pa),
            ("rise_time_s", o.rise_time_s),
            ("strain_rate_per_s", o.strain_rate_per_s),
        ] {
            if let Some(v) = v {
                if !(v.is_finite() && v > 0.0) {
                    return Err(Error::invalid(
                        format!("experiment `{}`", o.name),
                        format!("{what} must be a positive number, got {v}"),
                    ));
                }
            }
        }
    }
    let mut skipped = Vec::new();
    // Gather one quantity across all experiments, or say which experiment lacks it.
    fn all(
        obs: &[Observation],
        what: &str,
        get: impl Fn(&Observation) -> Option<f64>,
    ) -> std::result::Result<Vec<f64>, String> {
        obs.iter()
            .map(|o| get(o).ok_or_else(|| format!("no {what} for `{}`", o.name)))
            .collect()
    }
    let mut pair = |key: &str,
                    x: std::result::Result<Vec<f64>, String>,
                    y: std::result::Result<Vec<f64>, String>|
     -> Option<(Vec<f64>, Vec<f64>)> {
        match (x, y) {
            (Ok(x), Ok(y)) => Some((x, y)),
            (x, y) => {
                let reason = [x.err(), y.err()]
                    .into_iter()
                    .flatten()
                    .collect::<Vec<_>>()
                    .join("; ");
                skipped.push(SkippedFit {
                    fit: key.to_owned(),
                    reason,
                });
                None
            }
        }
    };
    let gpa = |v: Vec<f64>| v.into_iter().map(|s| (s / 1e9).log10()).collect::<Vec<_>>();
    let ns = |v: Vec<f64>| v.into_iter().map(|s| (s * 1e9).log10()).collect::<Vec<_>>();
    let log = |v: Vec<f64>| v.into_iter().map(f64::log10).collect::<Vec<_>>();

    let us_up = match pair(
        "us_up",
        all(obs, "up_mps", |o| o.up_mps),
        all(obs, "shock_velocity_mps", |o| o.shock_velocity_mps),
    ) {
        Some((up, us)) => {
            let f = fit_line(&up, &us).map_err(|e| context(e, "Us–up fit"))?;
            Some(UsUpFit {
                c0: f.a,
                s: f.b,
                c0_se: f.a_se,
                s_se: f.b_se,
                r_squared: f.r_squared,
            })
        }
        None => None,
    };
    let rise = match pair(
        "rise_time_vs_stress",
        all(obs, "stress_pa", |o| o.stress_pa),
        all(obs, "rise_time_s", |o| o.rise_time_s),
    ) {
        Some((s, r)) => {
            Some(fit_line(&gpa(s), &ns(r)).map_err(|e| context(e, "rise time vs stress"))?)
        }
        None => None,
    };
    let rate = match pair(
        "stress_vs_strain_rate",
        all(
            obs,
            "strain_rate_per_s (nor up_mps, shock_velocity_mps and rise_time_s for eq. 5)",
            Observation::rate,
        ),
        all(obs, "stress_pa", |o| o.stress_pa),
    ) {
        Some((r, s)) => {
            let f = fit_line(&log(r), &gpa(s)).map_err(|e| context(e, "stress vs strain rate"))?;
            if f.b == 0.0 {
                return Err(Error::invalid(
                    "stress vs strain rate",
                    "degenerate fit: the slope is zero, so the strain-rate exponent 1/b is \
                     undefined",
                ));
            }
            Some(f)
        }
        None => None,
    };
    if us_up.is_none() && rise.is_none() && rate.is_none() {
        return Err(Error::invalid(
            "experiments",
            format!(
                "no fit is possible: {}; give up_mps and shock_velocity_mps for the Us–up fit, \
                 stress_pa and rise_time_s for the power laws",
                skipped
                    .iter()
                    .map(|s| format!("{}: {}", s.fit, s.reason))
                    .collect::<Vec<_>>()
                    .join("; ")
            ),
        ));
    }
    Ok(PartialFitReport {
        us_up,
        rise_time_vs_stress: rise,
        stress_vs_strain_rate: rate,
        strain_rate_exponent: rate.map(|f| 1.0 / f.b),
        strain_rate_exponent_se: rate.and_then(|f| f.b_se.map(|se| se / (f.b * f.b))),
        experiments: obs.len(),
        skipped,
    })
}

fn context(e: Error, what: &str) -> Error {
    match e {
        Error::Invalid { message, .. } => Error::invalid(what, message),
        other => other,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exact_line_has_zero_standard_error() {
        let x = [1.0, 2.0, 3.0, 4.0];
        let y: Vec<f64> = x.iter().map(|v| 2.0 - 0.5 * v).collect();
        let f = fit_line(&x, &y).unwrap();
        assert!((f.a - 2.0).abs() < 1e-12 && (f.b + 0.5).abs() < 1e-12);
        assert!(f.b_se.unwrap() < 1e-12);
    }

    #[test]
    fn degenerate_and_short_inputs_are_errors() {
        assert!(fit_line(&[1.0], &[2.0]).is_err());
        let e = fit_line(&[1.0, 1.0, 1.0], &[1.0, 2.0, 3.0]).unwrap_err();
        assert!(e.to_string().contains("degenerate"));
        let two = fit_line(&[1.0, 2.0], &[1.0, 3.0]).unwrap();
        assert_eq!(two.b_se, None);
        assert!((two.b - 2.0).abs() < 1e-12);
    }
}
