//! The rise of one velocity record: arrival (10 % point), 90 % point, 10–90 rise time and
//! plateau level, each with a standard error.
//!
//! One estimator serves the macroscale profile ([`super::analyze`]) and every per-point record
//! of the mesoscale statistics ([`crate::meso`]), so that both are reduced the same way.
//!
//! # Method: a least-squares fit of a split-normal rise
//!
//! The samples from the start of the record to the end of the plateau window found by
//! [`super::find_plateau`] are fitted with
//!
//! ```text
//! u(t) = b + A·F(t; t0, s1, s2)
//! F = 2 s1/(s1+s2) · Φ((t − t0)/s1)              t < t0
//! F = 1 − 2 s2/(s1+s2) · (1 − Φ((t − t0)/s2))    t ≥ t0
//! ```
//!
//! the CDF of the split normal (two-piece normal) distribution — an erf rise whose foot has the
//! width `s1` and whose top the width `s2`, continuous with its first derivative at `t0`, so
//! that both a symmetric erf rise and a "lazy S" whose top rounds off slowly are described.
//! The parameters `(b, A, t0, s1, s2)` are found by Levenberg–Marquardt with Marquardt's
//! diagonal scaling and the analytic Jacobian, in time units of the starting width and
//! velocity units of the plateau level, starting from the crossing method below. The 10 % and
//! 90 % points are where the model reaches `b + f·A` (`f` of the jump from the fitted baseline
//! to the fitted plateau: the study's "10 % of `u_fs,H`" for a free surface at rest), in
//! closed form through Φ⁻¹. Their standard errors follow by the delta method from the
//! parameter covariance `σ̂² (JᵀJ)⁻¹`, `σ̂² = RSS/(n − 5)`, with the gradient of a level time
//! `∂t_f/∂θ = −(∂F/∂θ)/(∂F/∂t)` (implicit function theorem); the rise time's error uses the
//! full covariance of `t_10` and `t_90`.
//!
//! The fit is used only when it can be trusted; [`RiseEstimate::method`] says which fit was
//! taken, or that none was and why ([`FitFailure`]). When the split normal's iteration does not
//! converge, or the fitted model puts its 10 % point before the first sample or its 90 % point
//! after the plateau window (a width collapsing or running away: with only a few samples on
//! the rise the asymmetry is not determined), the symmetric erf (`s1 = s2`, one parameter
//! fewer) is fitted instead. When that fails too, or when the residuals show that the model
//! does not describe the record within its noise, the crossing method below is taken. The
//! lack-of-fit test: a Durbin–Watson statistic of the time-ordered residuals more than
//! [`RiseConfig::lack_of_fit_sigmas`] standard deviations (`2/√n`) below its white-noise value
//! 2, while the residual RMS exceeds [`RiseConfig::misfit_floor_fraction`] of the amplitude.
//! Densely sampled noise-free records of other shapes (tanh, piecewise linear) therefore keep
//! the crossing, which is exact for them up to interpolation (at coarse sampling only a few
//! residuals are non-zero, the test cannot see the misfit, and the fit, which is then the
//! closer of the two, is kept: `tests/rise.rs`); so do records whose noise is
//! strongly correlated in time (velocities differentiated from a smoothing spline), for which
//! neither the white-noise covariance nor the test holds.
//!
//! Measured on 500 white-noise draws per case (`tests/rise.rs`: erf and lazy-S rises of
//! 300–1000 ns, 20 and 100 ns sampling, 1–3 % noise): the arrival's mean bias is below 0.13 of
//! its scatter, the scatter 1.21–1.35 times that of a least-squares fit of the true shape, and
//! the stated errors of arrival and rise time within 12 % of the scatter.
//!
//! # Fallback: the crossing method
//!
//! The crossing of the level `f·u_H` taken is the last upward crossing before the plateau
//! window (robust against baseline noise), by linear interpolation between the two samples
//! around it. Its standard error is `σ_t(f) = √(σ_b² + (f σ_H)²) / |du/dt|`, with σ_b the
//! baseline noise before arrival (or the first-difference noise when the baseline is short),
//! σ_H the plateau mean's standard error and du/dt the slope of the bracketing samples;
//! `σ_Δt = √(σ_t10² + σ_t90²)`. Under noise it is biased late and its error too small: the
//! fit is preferred.
//!
//! ## References
//! - Split normal distribution: Gibbons, J. F. & Mylroie, S. (1973), "Estimation of impurity
//!   profiles in ion-implanted amorphous targets using joined half-Gaussian distributions",
//!   Appl. Phys. Lett. 22, 568, doi:10.1063/1.1654511; John, S. (1982), "The three-parameter
//!   two-piece normal family of distributions and its fitting", Commun. Stat. Theory Methods
//!   11, 879, doi:10.1080/03610928208828279.
//! - Levenberg–Marquardt: Moré, J. J. (1978), "The Levenberg–Marquardt algorithm:
//!   implementation and theory", Numerical Analysis, Lecture Notes in Mathematics 630, 105,
//!   doi:10.1007/BFb0067700.
//! - Delta method and the covariance `σ̂² (JᵀJ)⁻¹`: Seber, G. A. F. & Wild, C. J. (1989),
//!   Nonlinear Regression, Wiley, sections 2.1 and 5.1.
//! - Lack of fit from serial correlation of residuals: Durbin, J. & Watson, G. S. (1950),
//!   "Testing for serial correlation in least squares regression I", Biometrika 37, 409,
//!   doi:10.2307/2332391.
//! - Φ⁻¹: Acklam, P. J. (2003), "An algorithm for computing the inverse normal cumulative
//!   distribution function", refined by one Halley step.

use nalgebra::{Matrix5, Vector3, Vector5};
use serde::{Deserialize, Serialize};

use super::{difference_noise, std_dev, Plateau};
use crate::error::{Error, Result};

/// How the rise was measured.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RiseMethod {
    /// The least-squares fit of the split-normal rise (the module's main method).
    SplitNormalFit,
    /// The least-squares fit of a symmetric erf rise (`s1 = s2`), because the split normal's
    /// fit failed for this reason.
    ErfFit(FitFailure),
    /// The crossing of the samples, because the fit could not be trusted for this reason.
    Crossing(FitFailure),
}

/// Why the model fit was not used.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FitFailure {
    /// The iteration did not converge within [`RiseConfig::max_iterations`].
    NotConverged,
    /// The fitted 10 % point lies before the first sample or the 90 % point after the plateau
    /// window, or a width collapsed: the data do not determine the model.
    OutsideData,
    /// The residuals are serially correlated: the model does not describe the record within
    /// its noise.
    LackOfFit,
    /// The fit was not attempted ([`RiseConfig::model_fit`] is off, or too few samples).
    NotAttempted,
}

/// Settings of [`estimate_rise_with`].
#[derive(Debug, Clone, PartialEq)]
pub struct RiseConfig {
    /// Fit the split-normal model (otherwise the crossing method only).
    pub model_fit: bool,
    /// Levenberg–Marquardt iterations (trial steps) allowed.
    pub max_iterations: usize,
    /// Residuals whose Durbin–Watson statistic lies this many standard deviations below 2 mean
    /// the model does not fit (`f64::INFINITY` disables the test).
    pub lack_of_fit_sigmas: f64,
    /// A residual RMS below this fraction of the amplitude is a fit regardless of the test
    /// (noise-free records of the model's own shape).
    pub misfit_floor_fraction: f64,
}

impl Default for RiseConfig {
    fn default() -> Self {
        RiseConfig {
            model_fit: true,
            max_iterations: 60,
            // 4 σ: a false alarm on white noise is rarer than 1 in 10⁴ records.
            lack_of_fit_sigmas: 4.0,
            misfit_floor_fraction: 1e-4,
        }
    }
}

impl RiseConfig {
    /// Check the settings.
    pub fn validate(&self) -> Result<()> {
        if self.max_iterations == 0
            || self.lack_of_fit_sigmas.is_nan()
            || self.lack_of_fit_sigmas <= 0.0
            || self.misfit_floor_fraction.is_nan()
            || self.misfit_floor_fraction < 0.0
        {
            return Err(Error::invalid(
                "rise settings",
                format!("{self:?}: need max_iterations ≥ 1, lack_of_fit_sigmas > 0, misfit_floor_fraction ≥ 0"),
            ));
        }
        Ok(())
    }
}

/// Crossing times of one record and their standard errors.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RiseEstimate {
    /// Arrival time: the 10 % point of the rise, s.
    pub arrival_time_s: f64,
    /// Standard error of the arrival time, s.
    pub arrival_time_se_s: f64,
    /// The 90 % point, s.
    pub t90_s: f64,
    /// Standard error of the 90 % point, s.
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
    /// How the times were measured: the model fit, or the crossing and why.
    pub method: RiseMethod,
    /// Levenberg–Marquardt trial steps spent (0 when no fit was attempted).
    pub fit_iterations: usize,
}

/// Estimate the 10 % and 90 % points of `v(t)` on the plateau `plateau` (found by
/// [`super::find_plateau`] on the same record) with the default [`RiseConfig`]. The record must
/// have passed [`super::check_profile`].
pub fn estimate_rise(t: &[f64], v: &[f64], plateau: &Plateau) -> Result<RiseEstimate> {
    estimate_rise_with(t, v, plateau, &RiseConfig::default())
}

/// [`estimate_rise`] with explicit settings.
pub fn estimate_rise_with(
    t: &[f64],
    v: &[f64],
    plateau: &Plateau,
    cfg: &RiseConfig,
) -> Result<RiseEstimate> {
    cfg.validate()?;
    let cross = crossing_estimate(t, v, plateau)?;
    if !cfg.model_fit {
        return Ok(cross.into_estimate(plateau, FitFailure::NotAttempted, 0));
    }
    let fit = match fit_split_normal(t, v, plateau, &cross, cfg, false) {
        Ok(fit) => Ok((fit, RiseMethod::SplitNormalFit)),
        // A lack of fit of the split normal is a lack of fit of the erf too; a failure to
        // converge or to stay in the data usually means the asymmetry is not determined (few
        // samples on the rise): the erf has one parameter fewer.
        Err((FitFailure::LackOfFit, it)) => Err((FitFailure::LackOfFit, it)),
        Err((why, it)) => match fit_split_normal(t, v, plateau, &cross, cfg, true) {
            Ok(mut fit) => {
                fit.iterations += it;
                Ok((fit, RiseMethod::ErfFit(why)))
            }
            Err((why2, it2)) => Err((why2, it + it2)),
        },
    };
    match fit {
        Ok((fit, method)) => Ok(RiseEstimate {
            arrival_time_s: fit.t10,
            arrival_time_se_s: fit.se_t10,
            t90_s: fit.t90,
            t90_se_s: fit.se_t90,
            rise_time_s: fit.t90 - fit.t10,
            rise_time_se_s: fit.se_rise,
            plateau_mps: plateau.mean_mps,
            plateau_se_mps: plateau.mean_se_mps,
            baseline_noise_mps: cross.baseline_noise,
            method,
            fit_iterations: fit.iterations,
        }),
        Err((why, iterations)) => Ok(cross.into_estimate(plateau, why, iterations)),
    }
}

/// The crossing method's result (also the fit's starting point).
struct Crossing {
    t10: f64,
    t90: f64,
    se_t10: f64,
    se_t90: f64,
    /// Sample index just below the 10 % crossing.
    k10: usize,
    baseline_noise: f64,
}

impl Crossing {
    fn into_estimate(self, plateau: &Plateau, why: FitFailure, iterations: usize) -> RiseEstimate {
        RiseEstimate {
            arrival_time_s: self.t10,
            arrival_time_se_s: self.se_t10,
            t90_s: self.t90,
            t90_se_s: self.se_t90,
            rise_time_s: self.t90 - self.t10,
            rise_time_se_s: self.se_t10.hypot(self.se_t90),
            plateau_mps: plateau.mean_mps,
            plateau_se_mps: plateau.mean_se_mps,
            baseline_noise_mps: self.baseline_noise,
            method: RiseMethod::Crossing(why),
            fit_iterations: iterations,
        }
    }
}

fn crossing_estimate(t: &[f64], v: &[f64], plateau: &Plateau) -> Result<Crossing> {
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
    Ok(Crossing {
        t10,
        t90,
        se_t10,
        se_t90,
        k10,
        baseline_noise,
    })
}

/// `Φ⁻¹(0.9)`: the 10 % and 90 % points of an erf lie `∓Z90·s` from its centre.
const Z90: f64 = 1.281_551_565_544_600_4;
/// Beyond this many widths from the centre the model is taken as its baseline or plateau
/// (Φ(−6) ≈ 1e-9 of the amplitude, far below any record's noise) and no erfc is evaluated.
const TAIL_Z: f64 = 6.0;
const FRAC_1_SQRT_2PI: f64 = 0.398_942_280_401_432_7;

/// Upper tail `Q(x) = 1 − Φ(x)` and density `φ(x)` for `0 ≤ x ≤ 7` (absolute error of `Q`
/// below 2e-16), sharing one exponential:
/// Hart's (1968) rational approximation in the double-precision form given by West (2005),
/// "Better approximations to cumulative normal functions", Wilmott Magazine, 70–76.
#[inline]
fn upper_tail(x: f64) -> (f64, f64) {
    const NUM: [f64; 7] = [
        3.526_249_659_989_11e-2,
        0.700_383_064_443_688,
        6.373_962_203_531_65,
        33.912_866_078_383,
        112.079_291_497_871,
        221.213_596_169_931,
        220.206_867_912_376,
    ];
    const DEN: [f64; 8] = [
        8.838_834_764_831_84e-2,
        1.755_667_163_182_64,
        16.064_177_579_207,
        86.780_732_202_946_1,
        296.564_248_779_674,
        637.333_633_378_831,
        793.826_512_519_948,
        440.413_735_824_752,
    ];
    let e = (-0.5 * x * x).exp();
    let num = NUM.iter().fold(0.0, |acc, &c| acc * x + c);
    let den = DEN.iter().fold(0.0, |acc, &c| acc * x + c);
    (e * num / den, FRAC_1_SQRT_2PI * e)
}

/// The split-normal CDF with its constants precomputed for one parameter vector (the fit
/// evaluates it on every rise sample of every pass: no division per sample).
struct SplitNormal {
    t0: f64,
    inv_s1: f64,
    inv_s2: f64,
    /// `2 s1/(s1+s2)` and `2 s2/(s1+s2)`: the weights of the two halves.
    k1: f64,
    k2: f64,
    /// `2/(s1+s2)`.
    two_inv_s: f64,
    /// `2 s2/(s1+s2)²` and `2 s1/(s1+s2)²`.
    a1: f64,
    a2: f64,
}

impl SplitNormal {
    fn new(t0: f64, s1: f64, s2: f64) -> Self {
        let s = s1 + s2;
        let inv_s = 1.0 / s;
        SplitNormal {
            t0,
            inv_s1: 1.0 / s1,
            inv_s2: 1.0 / s2,
            k1: 2.0 * s1 * inv_s,
            k2: 2.0 * s2 * inv_s,
            two_inv_s: 2.0 * inv_s,
            a1: 2.0 * s2 * inv_s * inv_s,
            a2: 2.0 * s1 * inv_s * inv_s,
        }
    }

    /// `(F, ∂F/∂t0, ∂F/∂s1, ∂F/∂s2, ∂F/∂t)` at time `u`.
    #[inline]
    fn eval(&self, u: f64) -> (f64, f64, f64, f64, f64) {
        let d = u - self.t0;
        if d < 0.0 {
            let z = d * self.inv_s1;
            if z < -TAIL_Z {
                return (0.0, 0.0, 0.0, 0.0, 0.0);
            }
            let (cdf, pdf) = upper_tail(-z);
            let dt0 = -self.two_inv_s * pdf;
            let ds1 = self.a1 * cdf + dt0 * z;
            (self.k1 * cdf, dt0, ds1, -self.a2 * cdf, -dt0)
        } else {
            let z = d * self.inv_s2;
            if z > TAIL_Z {
                return (1.0, 0.0, 0.0, 0.0, 0.0);
            }
            let (q, pdf) = upper_tail(z);
            let dt0 = -self.two_inv_s * pdf;
            let ds2 = -self.a2 * q + dt0 * z;
            (1.0 - self.k2 * q, dt0, self.a1 * q, ds2, -dt0)
        }
    }
}

/// The split-normal CDF and its derivatives at time `u` (all in the same units):
/// `(F, ∂F/∂t0, ∂F/∂s1, ∂F/∂s2, ∂F/∂t)`.
fn split_normal(u: f64, t0: f64, s1: f64, s2: f64) -> (f64, f64, f64, f64, f64) {
    SplitNormal::new(t0, s1, s2).eval(u)
}

/// Inverse standard normal CDF: Acklam's rational approximation (relative error < 1.2e-9)
/// refined by one Halley step to full precision; `p` in (0, 1).
fn inv_phi(p: f64) -> f64 {
    const A: [f64; 6] = [
        -3.969_683_028_665_376e1,
        2.209_460_984_245_205e2,
        -2.759_285_104_469_687e2,
        1.383_577_518_672_69e2,
        -3.066_479_806_614_716e1,
        2.506_628_277_459_239,
    ];
    const B: [f64; 5] = [
        -5.447_609_879_822_406e1,
        1.615_858_368_580_409e2,
        -1.556_989_798_598_866e2,
        6.680_131_188_771_972e1,
        -1.328_068_155_288_572e1,
    ];
    const C: [f64; 6] = [
        -7.784_894_002_430_293e-3,
        -3.223_964_580_411_365e-1,
        -2.400_758_277_161_838,
        -2.549_732_539_343_734,
        4.374_664_141_464_968,
        2.938_163_982_698_783,
    ];
    const D: [f64; 4] = [
        7.784_695_709_041_462e-3,
        3.224_671_290_700_398e-1,
        2.445_134_137_142_996,
        3.754_408_661_907_416,
    ];
    const P_LOW: f64 = 0.024_25;
    let x = if p < P_LOW {
        let q = (-2.0 * p.ln()).sqrt();
        (((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    } else if p <= 1.0 - P_LOW {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    } else {
        let q = (-2.0 * (1.0 - p).ln()).sqrt();
        -(((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    };
    // Halley step on Φ(x) − p.
    let e = 0.5 * libm::erfc(-x * std::f64::consts::FRAC_1_SQRT_2) - p;
    let u = e * (2.0 * std::f64::consts::PI).sqrt() * (0.5 * x * x).exp();
    x - u / (1.0 + 0.5 * x * u)
}

/// The time where the split-normal CDF equals `p` (closed form in each half).
fn level_time(p: f64, t0: f64, s1: f64, s2: f64) -> f64 {
    let s = s1 + s2;
    if p < s1 / s {
        t0 + s1 * inv_phi(p * s / (2.0 * s1))
    } else {
        t0 + s2 * inv_phi(1.0 - (1.0 - p) * s / (2.0 * s2))
    }
}

/// The fit's result, in seconds.
struct Fit {
    t10: f64,
    t90: f64,
    se_t10: f64,
    se_t90: f64,
    se_rise: f64,
    iterations: usize,
}

/// Sums over the fit window at one parameter vector (normalised units).
struct Pass {
    jtj: Matrix5<f64>,
    jtr: Vector5<f64>,
    rss: f64,
    /// Σ (r_i − r_{i−1})², the Durbin–Watson numerator.
    dw_num: f64,
}

/// One pass over the window: residuals, normal equations, serial-correlation sum. Parameters
/// `p = (b, A, t0, s1, s2)` in units of `y_scale` and `t_scale` about `t_ref`.
fn pass(
    t: &[f64],
    v: &[f64],
    t_ref: f64,
    t_scale: f64,
    y_scale: f64,
    p: &Vector5<f64>,
    symmetric: bool,
) -> Pass {
    let (b, a, t0, s1, s2) = (p[0], p[1], p[2], p[3], p[4]);
    let (inv_t, inv_y) = (1.0 / t_scale, 1.0 / y_scale);
    // Samples in the tails (baseline, plateau) have the Jacobian row (1, F, 0, 0, 0) with F = 0
    // or 1: their sums are kept as scalars and only the rise's samples evaluate Φ.
    let (lo, hi) = (t0 - TAIL_Z * s1, t0 + TAIL_Z * s2);
    let model = SplitNormal::new(t0, s1, s2);
    let (mut n_hi, mut sum_r, mut sum_r_hi) = (0.0, 0.0, 0.0);
    // Upper triangle of JᵀJ of the rise samples, row-major, and Jᵀr.
    let mut acc = [0.0; 15];
    let mut jr = [0.0; 5];
    let (mut rss, mut dw_num, mut r_prev) = (0.0, 0.0, f64::NAN);
    for (&ti, &vi) in t.iter().zip(v) {
        let u = (ti - t_ref) * inv_t;
        let y = vi * inv_y;
        let r = if u < lo {
            y - b
        } else if u > hi {
            let r = y - b - a;
            n_hi += 1.0;
            sum_r_hi += r;
            r
        } else {
            let (f, d0, d1, d2, _) = model.eval(u);
            let r = y - (b + a * f);
            // Symmetric (erf): one width, `s1 = s2`, whose column is the sum; no s2 column.
            let j = if symmetric {
                [1.0, f, a * d0, a * (d1 + d2), 0.0]
            } else {
                [1.0, f, a * d0, a * d1, a * d2]
            };
            let mut k = 0;
            for row in 0..5 {
                for col in row..5 {
                    acc[k] += j[row] * j[col];
                    k += 1;
                }
                jr[row] += j[row] * r;
            }
            // The tails' (1, …) column sums are added below; keep only the rise's here.
            r
        };
        sum_r += r;
        rss += r * r;
        if !r_prev.is_nan() {
            let dr = r - r_prev;
            dw_num += dr * dr;
        }
        r_prev = r;
    }
    let mut jtj = Matrix5::zeros();
    let mut k = 0;
    for row in 0..5 {
        for col in row..5 {
            jtj[(row, col)] = acc[k];
            k += 1;
        }
    }
    // Tail samples: (1, 0, …) below, (1, 1, 0, …) above.
    let n_tail = t.len() as f64 - acc[0];
    jtj[(0, 0)] += n_tail;
    jtj[(0, 1)] += n_hi;
    jtj[(1, 1)] += n_hi;
    let mut jtr = Vector5::from(jr);
    jtr[0] = sum_r;
    jtr[1] += sum_r_hi;
    if symmetric {
        jtj[(4, 4)] = 1.0;
    }
    jtj.fill_lower_triangle_with_upper_triangle();
    Pass {
        jtj,
        jtr,
        rss,
        dw_num,
    }
}

/// Levenberg–Marquardt fit of the split normal (or, `symmetric`, of the erf: `s1 = s2`); on
/// failure the reason and the trial steps spent.
fn fit_split_normal(
    t: &[f64],
    v: &[f64],
    plateau: &Plateau,
    cross: &Crossing,
    cfg: &RiseConfig,
    symmetric: bool,
) -> std::result::Result<Fit, (FitFailure, usize)> {
    let n_end = t
        .iter()
        .rposition(|&ti| ti <= plateau.end_s)
        .map_or(0, |k| k + 1);
    let (t, v) = (&t[..n_end], &v[..n_end]);
    let n = t.len();
    if n < 8 {
        return Err((FitFailure::NotAttempted, 0));
    }
    let dt_mean = (t[n - 1] - t[0]) / (n - 1) as f64;
    // Start: an erf through the two crossings, on the baseline before the 10 % crossing.
    let width0 = ((cross.t90 - cross.t10) / (2.0 * Z90)).max(0.5 * dt_mean);
    let t_ref = 0.5 * (cross.t10 + cross.t90);
    let base_end = cross.k10.saturating_sub(1).max(1);
    let y_scale = if plateau.mean_mps.abs() > 0.0 {
        plateau.mean_mps.abs()
    } else {
        1.0
    };
    let b0 = v[..base_end].iter().sum::<f64>() / base_end as f64 / y_scale;
    let a0 = plateau.mean_mps / y_scale - b0;
    let mut p = Vector5::new(b0, a0, 0.0, 1.0, 1.0);
    let mut cur = pass(t, v, t_ref, width0, y_scale, &p, symmetric);
    let mut lambda = 1e-3;
    let mut converged = false;
    let mut iterations = 0;
    while iterations < cfg.max_iterations {
        iterations += 1;
        let mut m = cur.jtj;
        for k in 0..5 {
            m[(k, k)] += lambda * cur.jtj[(k, k)].max(1e-12);
        }
        let Some(chol) = m.cholesky() else {
            lambda *= 10.0;
            continue;
        };
        let step = chol.solve(&cur.jtr);
        let small = step.amax() < 1e-10 * (1.0 + p.amax());
        let mut trial = p + step;
        if symmetric {
            trial[4] = trial[3];
        }
        if trial[3] > 0.0 && trial[4] > 0.0 {
            let next = pass(t, v, t_ref, width0, y_scale, &trial, symmetric);
            if next.rss <= cur.rss {
                let gain = cur.rss - next.rss;
                p = trial;
                cur = next;
                lambda = (lambda * 0.1).max(1e-12);
                if small || gain <= 1e-8 * cur.rss {
                    converged = true;
                    break;
                }
                continue;
            }
        }
        if small {
            converged = true;
            break;
        }
        lambda *= 10.0;
        if lambda > 1e12 {
            break;
        }
    }
    if !converged {
        return Err((FitFailure::NotConverged, iterations));
    }
    let (a, t0, s1, s2) = (p[1], p[2], p[3], p[4]);
    let (u_first, u_last) = ((t[0] - t_ref) / width0, (t[n - 1] - t_ref) / width0);
    let degenerate = !(a > 0.0 && s1 > 1e-6 && s2 > 1e-6);
    let u10 = level_time(0.1, t0, s1, s2);
    let u90 = level_time(0.9, t0, s1, s2);
    if degenerate || !(u10 >= u_first && u90 <= u_last) {
        return Err((FitFailure::OutsideData, iterations));
    }
    // Lack of fit: serially correlated residuals beyond what white noise gives.
    let nf = n as f64;
    let rms = (cur.rss / nf).sqrt();
    if rms > cfg.misfit_floor_fraction * a && cur.rss > 0.0 {
        let dw = cur.dw_num / cur.rss;
        if dw < 2.0 - cfg.lack_of_fit_sigmas * 2.0 / nf.sqrt() {
            return Err((FitFailure::LackOfFit, iterations));
        }
    }
    let Some(inv) = cur.jtj.try_inverse() else {
        return Err((FitFailure::OutsideData, iterations));
    };
    let n_par = if symmetric { 4.0 } else { 5.0 };
    let sigma2 = cur.rss / (nf - n_par);
    // Gradient of a level time with respect to (t0, s1, s2): −(∂F/∂θ)/(∂F/∂t).
    let grad = |u: f64| {
        let (_, d0, d1, d2, du) = split_normal(u, t0, s1, s2);
        if symmetric {
            // The s2 entry of the covariance belongs to the dummy row: zero weight.
            Vector3::new(-d0 / du, -(d1 + d2) / du, 0.0)
        } else {
            Vector3::new(-d0 / du, -d1 / du, -d2 / du)
        }
    };
    let (g10, g90) = (grad(u10), grad(u90));
    let cov = inv.fixed_view::<3, 3>(2, 2) * sigma2;
    let var = |g: &Vector3<f64>| (g.transpose() * cov * g)[(0, 0)].max(0.0);
    let gr = g90 - g10;
    Ok(Fit {
        t10: t_ref + width0 * u10,
        t90: t_ref + width0 * u90,
        se_t10: width0 * var(&g10).sqrt(),
        se_t90: width0 * var(&g90).sqrt(),
        se_rise: width0 * var(&gr).sqrt(),
        iterations,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn split_normal_jacobian_matches_finite_differences() {
        // Points on both halves, near the centre and in the tails.
        let (t0, s1, s2) = (0.3, 0.7, 1.9);
        for &u in &[-2.5, -0.9, -0.05, 0.0, 0.04, 0.8, 3.0, 6.0] {
            let (f, d0, d1, d2, du) = split_normal(u, t0, s1, s2);
            assert!((0.0..=1.0).contains(&f));
            let h = 1e-6;
            let fd = |g: &dyn Fn(f64) -> f64| (g(h) - g(-h)) / (2.0 * h);
            let n0 = fd(&|e| split_normal(u, t0 + e, s1, s2).0);
            let n1 = fd(&|e| split_normal(u, t0, s1 + e, s2).0);
            let n2 = fd(&|e| split_normal(u, t0, s1, s2 + e).0);
            let nu = fd(&|e| split_normal(u + e, t0, s1, s2).0);
            // Central differences with h = 1e-6 on O(1) functions: truncation ~1e-12,
            // round-off ~1e-10; a kink at t0 would show as an O(1) error.
            const TOL: f64 = 1e-7;
            for (a, b) in [(d0, n0), (d1, n1), (d2, n2), (du, nu)] {
                assert!((a - b).abs() < TOL, "u = {u}: analytic {a}, numeric {b}");
            }
        }
    }

    #[test]
    fn split_normal_is_continuous_at_the_centre_and_erf_when_symmetric() {
        let (t0, s1, s2) = (1.0, 0.5, 2.0);
        let below = split_normal(t0 - 1e-12, t0, s1, s2).0;
        let above = split_normal(t0, t0, s1, s2).0;
        assert!((below - above).abs() < 1e-11);
        assert!((above - s1 / (s1 + s2)).abs() < 1e-15);
        let s = 0.8;
        for &u in &[-1.0, 0.2, 1.5, 2.7] {
            let erf = 0.5 * (1.0 + libm::erf((u - t0) / (s * std::f64::consts::SQRT_2)));
            assert!((split_normal(u, t0, s, s).0 - erf).abs() < 1e-15);
        }
    }

    #[test]
    fn hart_tail_matches_erfc() {
        for k in 0..=700 {
            let x = k as f64 * 0.01;
            let (q, pdf) = upper_tail(x);
            let want = 0.5 * libm::erfc(x * std::f64::consts::FRAC_1_SQRT_2);
            // Hart's approximation is good to 2e-16 absolute (measured; its relative error grows
            // to 3e-9 at x = 7): the model is in units of the amplitude, whose records carry
            // noise of 1e-3 or more, so the absolute error is what counts.
            assert!((q - want).abs() <= 1e-15, "x = {x}: {q} vs {want}");
            assert!((q - want).abs() <= 1e-8 * want, "x = {x}: {q} vs {want}");
            let phi = FRAC_1_SQRT_2PI * (-0.5 * x * x).exp();
            assert!((pdf - phi).abs() <= 1e-15 * phi);
        }
    }

    #[test]
    fn inverse_normal_cdf_round_trips() {
        for &p in &[
            1e-12,
            1e-4,
            0.01,
            0.05,
            0.1,
            0.3,
            0.5,
            0.77,
            0.9,
            0.99,
            1.0 - 1e-9,
        ] {
            let x = inv_phi(p);
            let back = 0.5 * libm::erfc(-x * std::f64::consts::FRAC_1_SQRT_2);
            // One Halley step from 1e-9 leaves ~1e-16 relative.
            assert!((back - p).abs() < 1e-14 * p.max(1e-3), "{p}: {back}");
        }
        assert!((inv_phi(0.9) - Z90).abs() < 1e-14);
    }

    #[test]
    fn level_times_solve_the_cdf_on_both_halves() {
        let (t0, s1, s2) = (0.0, 0.4, 3.0);
        for &p in &[0.02, 0.1, 0.5, 0.9, 0.98] {
            let u = level_time(p, t0, s1, s2);
            assert!((split_normal(u, t0, s1, s2).0 - p).abs() < 1e-13, "{p}");
        }
    }
}
