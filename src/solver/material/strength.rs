//! Flow-stress models for the radial-return deviatoric update.
//!
//! All models give the von Mises flow stress `Y(εp, ε̇)` with the thermal factor left
//! out, as in the reference study (section 2.5, "the temperature term in the yield
//! function were ignored"):
//!
//! - elastic–perfectly plastic: `Y = Y0`;
//! - Johnson–Cook (Johnson & Cook 1983, *Proc. 7th Int. Symp. Ballistics*; study eq. 1):
//!   `Y = (A + B εp^n)(1 + C ln(ε̇/ε̇ref))`, the rate factor floored at 1 (ε̇ < ε̇ref);
//! - power-law hardening with Cowper–Symonds rate hardening (Cowper & Symonds 1957,
//!   Brown Univ. Tech. Rep. 28; study eq. 2): `Y = (A + B εp^n)(1 + (ε̇/(D ε̇ref))^(1/p))`.
//!   The study prints the exponent as `p`; the Cowper–Symonds law and ABAQUS's
//!   implementation that the study used take `1/p`, which is what is coded here.
//!
//! `ε̇` is the equivalent plastic strain rate. The radial return solves the consistency
//! condition `σ_trial − 3G Δεp = Y(εp, Δεp/Δt)` for the plastic increment (hardening
//! at the start of the step, the rate term implicit)
//! (the elasto-viscoplastic return of Ponthot 2002, *Int. J. Plasticity* 18, 91, eqs.
//! 40–45), see [`StrengthModel::return_map`]. Evaluating the rate term explicitly with
//! the total or the lagged strain rate instead makes the rate-hardening feed back on
//! itself and excites a growing mesh-scale shear mode behind the shock; the implicit
//! scalar solve is unconditionally stable.

use serde::{Deserialize, Serialize};

use crate::solver::lanes::{each, Lanes, Mask, LANES, V};

/// Strength model of a material, chosen in the scene (`model = "..."`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "model", rename_all = "snake_case", deny_unknown_fields)]
pub enum StrengthModel {
    /// No deviatoric stress (a fluid).
    None,
    /// Constant flow stress.
    ElasticPerfectlyPlastic {
        /// Flow stress Y0 (Pa).
        yield_pa: f64,
    },
    /// Johnson–Cook without the thermal term.
    JohnsonCook {
        /// Initial yield stress A (Pa).
        a_pa: f64,
        /// Hardening coefficient B (Pa).
        b_pa: f64,
        /// Hardening exponent n.
        n: f64,
        /// Rate coefficient C.
        c: f64,
        /// Reference strain rate (1/s).
        ref_rate_per_s: f64,
    },
    /// Power-law hardening with Cowper–Symonds rate hardening.
    CowperSymonds {
        /// Initial yield stress A (Pa).
        a_pa: f64,
        /// Hardening coefficient B (Pa).
        b_pa: f64,
        /// Hardening exponent n.
        n: f64,
        /// Rate constant D (dimensionless multiple of the reference rate).
        d: f64,
        /// Rate exponent p (the law uses 1/p).
        p: f64,
        /// Reference strain rate (1/s).
        ref_rate_per_s: f64,
    },
}

/// Newton iterations allowed in the radial return before the step is declared failed
/// (a converging solve from a warm start takes 1–3).
pub const MAX_RETURN_ITERATIONS: u32 = 50;

/// Outcome of a radial return ([`StrengthModel::return_map`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReturnMap {
    /// Plastic strain increment `Δεp ≥ 0` (0 for an elastic step).
    pub dep: f64,
    /// `ξ = ln(ε̇p/ε̇0)` at the solution, with `ε̇0` the model's reference rate
    /// (Johnson–Cook `ε̇ref`, Cowper–Symonds `D ε̇ref`): the warm start of the next step.
    /// NaN for an elastic, rate-independent or closed-form step.
    pub log_rate: f64,
    /// `e^ξ` (NaN where `log_rate` is).
    pub rate_ratio: f64,
    /// Newton iterations used (0 for a closed-form return).
    pub iterations: u32,
}

impl ReturnMap {
    /// The warm start this result gives the next step of the same zone.
    pub fn warm_start(&self) -> WarmStart {
        WarmStart {
            log_rate: self.log_rate,
            rate_ratio: self.rate_ratio,
        }
    }
}

/// A strain-hardening law `A + B εp^n`, with the coefficients of the binomial series
/// that [`HardeningLaw::advance_pow`] uses.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HardeningLaw {
    /// A (Pa).
    pub a_pa: f64,
    /// B (Pa).
    pub b_pa: f64,
    /// n.
    pub n: f64,
    /// `C(n, k)` for `k = 1..=SERIES_TERMS`.
    series: [f64; SERIES_TERMS],
    /// Largest relative increment `x = Δ/εp` taken by the series.
    series_max_x: f64,
}

/// Terms of the binomial series `(1 + x)^n = 1 + Σ_{k≤K} C(n,k) x^k` that
/// [`HardeningLaw::advance_pow`] sums.
pub const SERIES_TERMS: usize = 10;

/// Bound on the series' relative truncation error per step: the tail
/// `Σ_{k>K} |C(n,k)| x^k ≤ |C(n,K+1)| x^{K+1}/(1 − x)` (the `|C(n,k)|` do not grow
/// once `k > n`) is kept below it, so even ten thousand steps of one zone stay within
/// `1e-9` of the exact power.
pub const SERIES_TOLERANCE: f64 = 1e-13;

/// Upper limit of the series' relative increment, whatever `n`.
const SERIES_MAX_X: f64 = 0.1;

/// `Σ_{k=1..K} c_k x^k / x = c_1 + x(c_2 + x(… + x c_K))` by Horner's rule, for `f64`
/// or lanes (the same operations in the same order, so the same bits per lane).
#[inline(always)]
fn binomial_tail<T>(c: &[f64; SERIES_TERMS], x: T) -> T
where
    T: Copy + std::ops::Mul<T, Output = T> + std::ops::Mul<f64, Output = T>,
    T: std::ops::Add<f64, Output = T>,
{
    let mut acc = x * c[SERIES_TERMS - 1] + c[SERIES_TERMS - 2];
    for &ck in c[..SERIES_TERMS - 2].iter().rev() {
        acc = acc * x + ck;
    }
    acc
}

impl HardeningLaw {
    /// `A + B εp^n`, with its series coefficients.
    pub fn new(a_pa: f64, b_pa: f64, n: f64) -> HardeningLaw {
        let mut series = [0.0; SERIES_TERMS];
        let mut c = 1.0;
        for (k, ck) in series.iter_mut().enumerate() {
            c *= (n - k as f64) / (k + 1) as f64;
            *ck = c;
        }
        let next = (c * (n - SERIES_TERMS as f64) / (SERIES_TERMS + 1) as f64).abs();
        // |C(n,K+1)| x^{K+1} ≤ tol (1 − x), with 1 − x ≥ 0.9 below the upper limit.
        let series_max_x = if next > 0.0 {
            (0.9 * SERIES_TOLERANCE / next)
                .powf(1.0 / (SERIES_TERMS + 1) as f64)
                .min(SERIES_MAX_X)
        } else {
            SERIES_MAX_X
        };
        HardeningLaw {
            a_pa,
            b_pa,
            n,
            series,
            series_max_x,
        }
    }

    /// Largest relative increment `Δ/εp` that [`HardeningLaw::advance_pow`] takes by the
    /// series.
    pub fn series_max_x(&self) -> f64 {
        self.series_max_x
    }

    /// `A + B εp^n` from `eps_pow = εp^n` (A alone at εp = 0 or without hardening, as
    /// [`StrengthModel::flow_stress`]).
    #[inline]
    pub fn stress(&self, eps_p: f64, eps_pow: f64) -> f64 {
        if self.b_pa == 0.0 || eps_p <= 0.0 {
            self.a_pa
        } else {
            self.a_pa + self.b_pa * eps_pow
        }
    }

    /// `(εp + Δ)^n` from `eps_pow = εp^n`: for small relative increments
    /// `x = Δ/εp < series_max_x` (≤ 0.1) by the binomial series
    /// `εp^n (1 + Σ_{k≤10} C(n,k) x^k)`, truncated within [`SERIES_TOLERANCE`] (a zone
    /// flowing behind a shock takes many such steps, and this saves a `pow` in each),
    /// else directly. 0 without hardening.
    #[inline]
    pub fn advance_pow(&self, eps_p: f64, eps_pow: f64, dep: f64) -> f64 {
        if self.b_pa == 0.0 {
            0.0
        } else if eps_p > 0.0 && dep < self.series_max_x * eps_p {
            let x = dep / eps_p;
            eps_pow * (x * binomial_tail(&self.series, x) + 1.0)
        } else {
            (eps_p + dep).powf(self.n)
        }
    }

    /// [`HardeningLaw::advance_pow`] for lanes of one material: the series in every
    /// lane, and the mask of the lanes that need the direct power instead (which the
    /// caller takes from [`HardeningLaw::advance_pow`]; every lane is its bits).
    #[inline(always)]
    pub fn advance_pow_lanes(&self, eps_p: V, eps_pow: V, dep: V) -> (V, Mask) {
        let zero = V::splat(0.0);
        if self.b_pa == 0.0 {
            return (zero, [false; LANES]);
        }
        let x = dep / eps_p;
        let by_series = eps_pow * (x * binomial_tail(&self.series, x) + 1.0);
        let (pos, small) = (eps_p.gt(zero), dep.lt(self.series_max_x * eps_p));
        (by_series, each(|k| !(pos[k] && small[k])))
    }
}

/// Newton step in ξ below which the iteration stops: the error after it is of order
/// its square, ~1e-10 in ξ, i.e. a relative error of 1e-10 in `Δεp`.
pub const FINAL_STEP: f64 = 1e-5;

/// Halley step in ξ below which the iteration stops: the error after it is of order
/// its cube, `|f'''/6f' − (f''/2f')²| δ³ ≤ 0.42 δ³ ≈ 1e-11` (for these residuals
/// `|f''| ≤ |f'|` and `|f'''| ≤ |f'|`).
pub const FINAL_HALLEY_STEP: f64 = 3e-4;

/// Newton step in ξ below which the iteration takes Halley's step instead (near the
/// root, where its cubic convergence holds).
pub const HALLEY_NEAR: f64 = 0.1;

/// A starting point for the radial return's Newton iteration: `ξ = ln(ε̇p/ε̇0)` of an
/// earlier step and `e^ξ`. Any value converges; [`WarmStart::NONE`] starts at the
/// rate-independent increment.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WarmStart {
    /// ξ.
    pub log_rate: f64,
    /// e^ξ.
    pub rate_ratio: f64,
}

impl WarmStart {
    /// No guess.
    pub const NONE: WarmStart = WarmStart {
        log_rate: f64::NAN,
        rate_ratio: f64::NAN,
    };

    /// The start at plastic rate `rate_ratio = ε̇p/ε̇0`.
    pub fn at_ratio(rate_ratio: f64) -> WarmStart {
        WarmStart {
            log_rate: rate_ratio.ln(),
            rate_ratio,
        }
    }
}

impl StrengthModel {
    /// Flow stress (Pa) at plastic strain `eps_p` and effective strain rate `rate_per_s`.
    #[inline]
    pub fn flow_stress(&self, eps_p: f64, rate_per_s: f64) -> f64 {
        match *self {
            StrengthModel::None => 0.0,
            StrengthModel::ElasticPerfectlyPlastic { yield_pa } => yield_pa,
            StrengthModel::JohnsonCook {
                a_pa,
                b_pa,
                n,
                c,
                ref_rate_per_s,
            } => {
                let hard = a_pa
                    + if b_pa != 0.0 {
                        b_pa * eps_p.powf(n)
                    } else {
                        0.0
                    };
                let r = rate_per_s / ref_rate_per_s;
                let rate = if r > 1.0 { 1.0 + c * r.ln() } else { 1.0 };
                hard * rate
            }
            StrengthModel::CowperSymonds {
                a_pa,
                b_pa,
                n,
                d,
                p,
                ref_rate_per_s,
            } => {
                let hard = a_pa
                    + if b_pa != 0.0 {
                        b_pa * eps_p.powf(n)
                    } else {
                        0.0
                    };
                let r = rate_per_s / (d * ref_rate_per_s);
                hard * (1.0 + r.max(0.0).powf(1.0 / p))
            }
        }
    }

    /// The strain-hardening law `A + B εp^n` of the model (`B = 0` for elastic–perfectly
    /// plastic and `None`).
    pub fn hardening_law(&self) -> HardeningLaw {
        match *self {
            StrengthModel::None => HardeningLaw::new(0.0, 0.0, 1.0),
            StrengthModel::ElasticPerfectlyPlastic { yield_pa } => {
                HardeningLaw::new(yield_pa, 0.0, 1.0)
            }
            StrengthModel::JohnsonCook { a_pa, b_pa, n, .. }
            | StrengthModel::CowperSymonds { a_pa, b_pa, n, .. } => {
                HardeningLaw::new(a_pa, b_pa, n)
            }
        }
    }

    /// Strain hardening `A + B εp^n` (the flow stress at a quasi-static rate).
    #[inline]
    fn hardening(&self, eps_p: f64) -> f64 {
        match *self {
            StrengthModel::None => 0.0,
            StrengthModel::ElasticPerfectlyPlastic { yield_pa } => yield_pa,
            StrengthModel::JohnsonCook { a_pa, b_pa, n, .. }
            | StrengthModel::CowperSymonds { a_pa, b_pa, n, .. } => {
                if b_pa == 0.0 || eps_p <= 0.0 {
                    a_pa
                } else {
                    a_pa + b_pa * eps_p.powf(n)
                }
            }
        }
    }

    /// Plastic increment that returns a trial stress `seq_trial` (von Mises, Pa) to the
    /// rate-dependent yield surface over a step `dt`, for shear modulus `g`: the root of
    /// `seq_trial − 3GΔ − Y_h(εp) R(Δ/dt)`, with the strain hardening `Y_h` taken at the
    /// start of the step and the rate factor `R` implicit. `None` when the iteration did
    /// not converge (the caller stops the run).
    pub fn return_map(&self, seq_trial: f64, eps_p: f64, g: f64, dt: f64) -> Option<ReturnMap> {
        self.return_map_from(seq_trial, eps_p, g, dt, WarmStart::NONE)
    }

    /// [`StrengthModel::return_map`] warm-started from an earlier step's rate
    /// ([`ReturnMap::warm_start`]).
    ///
    /// - Elastic–perfectly plastic: `Δ = (σ_trial − Y0)/3G` directly.
    /// - Cowper–Symonds with `p = 2`: in `q = (ε̇/Dε̇ref)^½` the consistency condition is
    ///   the quadratic `3G dt Dε̇ref q² + Y_h q − (σ_trial − Y_h) = 0`, solved in closed form
    ///   (the cancellation-free root).
    /// - Johnson–Cook and general Cowper–Symonds: Newton in `ξ = ln(ε̇/ε̇0)`, where the
    ///   residual is concave and decreasing; from the right of the root it converges
    ///   monotonically, from the left one step crosses to the right. Iterates are kept at
    ///   or left of the rate-independent increment. In ξ the Johnson–Cook factor is
    ///   `1 + Cξ`, so each iteration costs one `exp` (Cowper–Symonds two).
    pub fn return_map_from(
        &self,
        seq_trial: f64,
        eps_p: f64,
        g: f64,
        dt: f64,
        warm: WarmStart,
    ) -> Option<ReturnMap> {
        self.return_map_hardened(seq_trial, self.hardening(eps_p), g, dt, warm)
    }

    /// [`StrengthModel::return_map_from`] given the strain hardening `h = A + B εp^n`
    /// at the start of the step (the zone kernel keeps `εp^n` per zone, see
    /// [`HardeningLaw::advance_pow`]): one lane of [`return_map_lanes`].
    pub fn return_map_hardened(
        &self,
        seq_trial: f64,
        h: f64,
        g: f64,
        dt: f64,
        warm: WarmStart,
    ) -> Option<ReturnMap> {
        let rc = self.return_constants();
        let r = return_map_lanes(
            &[&rc; LANES],
            true,
            [true; LANES],
            ReturnTrial {
                seq: V::splat(seq_trial),
                h: V::splat(h),
                g: V::splat(g),
                dt,
                log_rate: V::splat(warm.log_rate),
                rate_ratio: V::splat(warm.rate_ratio),
            },
        );
        (!r.failed[0]).then_some(ReturnMap {
            dep: r.dep.0[0],
            log_rate: r.log_rate.0[0],
            rate_ratio: r.rate_ratio.0[0],
            iterations: r.iterations[0],
        })
    }

    /// The model's constants as [`return_map_lanes`] takes them.
    pub fn return_constants(&self) -> ReturnConstants {
        let (kind, rate0, c_jc, inv_p) = match *self {
            StrengthModel::None => (RateKind::NoStrength, 1.0, 0.0, 0.0),
            StrengthModel::ElasticPerfectlyPlastic { .. } => (RateKind::Independent, 1.0, 0.0, 0.0),
            StrengthModel::JohnsonCook {
                c, ref_rate_per_s, ..
            } => {
                if c == 0.0 {
                    (RateKind::Independent, ref_rate_per_s, 0.0, 0.0)
                } else {
                    (RateKind::JohnsonCook, ref_rate_per_s, c, 0.0)
                }
            }
            StrengthModel::CowperSymonds {
                d,
                p,
                ref_rate_per_s,
                ..
            } => {
                let kind = if p == 2.0 {
                    RateKind::CowperSymondsSquare
                } else {
                    RateKind::CowperSymonds
                };
                (kind, d * ref_rate_per_s, 0.0, 1.0 / p)
            }
        };
        ReturnConstants {
            kind,
            lowest: self.lowest_flow_stress_pa(),
            rate0,
            c_jc,
            inv_p,
        }
    }

    /// The lowest flow stress the model can give (`A`, or `Y0`; 0 for `None`): trial
    /// stresses at or below it are elastic whatever the plastic strain and rate.
    pub fn lowest_flow_stress_pa(&self) -> f64 {
        match *self {
            StrengthModel::None => 0.0,
            StrengthModel::ElasticPerfectlyPlastic { yield_pa } => yield_pa,
            StrengthModel::JohnsonCook { a_pa, .. } | StrengthModel::CowperSymonds { a_pa, .. } => {
                a_pa
            }
        }
    }

    /// Flow stress at zero plastic strain and a quasi-static rate.
    pub fn initial_yield_pa(&self) -> f64 {
        self.flow_stress(0.0, 0.0)
    }

    /// Check the parameters; `what` names the material in the message.
    pub fn validate(&self, what: &str) -> crate::Result<()> {
        let bad = |m: &str| {
            Err(crate::Error::invalid(
                format!("strength of {what}"),
                m.to_string(),
            ))
        };
        let finite_nonneg = |v: f64| v.is_finite() && v >= 0.0;
        match *self {
            StrengthModel::None => Ok(()),
            StrengthModel::ElasticPerfectlyPlastic { yield_pa } => {
                if finite_nonneg(yield_pa) {
                    Ok(())
                } else {
                    bad("yield_pa must be finite and >= 0")
                }
            }
            StrengthModel::JohnsonCook {
                a_pa,
                b_pa,
                n,
                c,
                ref_rate_per_s,
            } => {
                if !(finite_nonneg(a_pa)
                    && finite_nonneg(b_pa)
                    && finite_nonneg(n)
                    && finite_nonneg(c))
                {
                    bad("a_pa, b_pa, n and c must be finite and >= 0")
                } else if !(ref_rate_per_s > 0.0 && ref_rate_per_s.is_finite()) {
                    bad("ref_rate_per_s must be > 0")
                } else {
                    Ok(())
                }
            }
            StrengthModel::CowperSymonds {
                a_pa,
                b_pa,
                n,
                d,
                p,
                ref_rate_per_s,
            } => {
                if !(finite_nonneg(a_pa) && finite_nonneg(b_pa) && finite_nonneg(n)) {
                    bad("a_pa, b_pa and n must be finite and >= 0")
                } else if !(d > 0.0
                    && p > 0.0
                    && ref_rate_per_s > 0.0
                    && d.is_finite()
                    && p.is_finite())
                {
                    bad("d, p and ref_rate_per_s must be finite and > 0")
                } else {
                    Ok(())
                }
            }
        }
    }
}

/// How a strength model's flow stress depends on the plastic rate, as the radial return
/// solves it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RateKind {
    /// No deviatoric stress: never plastic.
    NoStrength,
    /// Rate-independent (elastic–perfectly plastic, Johnson–Cook with C = 0):
    /// `Δ = (σ_trial − Y_h)/3G`.
    Independent,
    /// Johnson–Cook: Newton in ξ, `R = 1 + Cξ`.
    JohnsonCook,
    /// Cowper–Symonds with p = 2: closed form.
    CowperSymondsSquare,
    /// Cowper–Symonds with another p: Newton in ξ, `R = 1 + e^{ξ/p}`.
    CowperSymonds,
}

/// A strength model's constants for [`return_map_lanes`]
/// ([`StrengthModel::return_constants`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReturnConstants {
    /// The rate law.
    pub kind: RateKind,
    /// The lowest flow stress (Pa, [`StrengthModel::lowest_flow_stress_pa`]).
    pub lowest: f64,
    /// Reference rate of ξ = ln(ε̇/rate0) (1/s): Johnson–Cook's ε̇ref, Cowper–Symonds'
    /// D ε̇ref.
    pub rate0: f64,
    /// Johnson–Cook's C (0 otherwise).
    pub c_jc: f64,
    /// Cowper–Symonds' 1/p (0 otherwise).
    pub inv_p: f64,
}

/// The trial state of [`return_map_lanes`], per lane.
#[derive(Debug, Clone, Copy)]
pub struct ReturnTrial {
    /// Von Mises trial stress (Pa).
    pub seq: V,
    /// Strain hardening `A + B εp^n` at the start of the step (Pa).
    pub h: V,
    /// Shear modulus (Pa).
    pub g: V,
    /// Time step (s).
    pub dt: f64,
    /// Warm start ξ (NaN: none).
    pub log_rate: V,
    /// Warm start e^ξ (0 or NaN: none).
    pub rate_ratio: V,
}

/// The outcome of [`return_map_lanes`], per lane (as [`ReturnMap`]).
#[derive(Debug, Clone, Copy)]
pub struct ReturnLanes {
    /// Plastic increment (0: elastic).
    pub dep: V,
    /// ξ of the solution (NaN unless a rate-dependent Newton solve gave it).
    pub log_rate: V,
    /// e^ξ.
    pub rate_ratio: V,
    /// Newton iterations.
    pub iterations: [u32; LANES],
    /// The Newton iteration did not converge (a NaN appeared, or the iteration limit).
    pub failed: Mask,
}

/// The radial return of [`StrengthModel::return_map_from`] for [`LANES`] zones at once:
/// lane `k` with the material constants `rc[k]` (`same`: all lanes share `rc[0]`), for
/// the lanes in `active` (the others come out elastic).
///
/// - Elastic where `σ_trial ≤ max(lowest, Y_h)` or `G ≤ 0`. Rate-independent
///   `Δ = hi = (σ_trial − Y_h)/3G` for elastic–perfectly plastic, and for Johnson–Cook
///   when even `Δ = hi` is slower than the reference rate (R = 1 there).
/// - Cowper–Symonds with `p = 2`: in `q = (ε̇/Dε̇ref)^½` the consistency condition is
///   the quadratic `3G dt Dε̇ref q² + Y_h q − (σ_trial − Y_h) = 0`, solved in closed
///   form (the cancellation-free root).
/// - Johnson–Cook and general Cowper–Symonds: Newton in `ξ = ln(ε̇/ε̇0)`, where the
///   residual is concave and decreasing; from the right of the root it converges
///   monotonically, from the left one step crosses to the right. Iterates are kept at
///   or left of the rate-independent increment. In ξ the Johnson–Cook factor is
///   `1 + Cξ`, so each iteration costs one `exp` ([`V::exp`], all lanes at once;
///   Cowper–Symonds two). Once the Newton step is below [`HALLEY_NEAR`] the iteration
///   takes Halley's step `2ff'/(2f'² − ff'')` instead (cubic; f'' comes free). A lane
///   stops when its residual is within `1e-9 σ_trial`, or its step is below
///   [`FINAL_STEP`] (Newton) or [`FINAL_HALLEY_STEP`] (Halley), finished then by a
///   third-order `e^−step`; the call iterates while any lane runs.
#[inline(always)]
pub fn return_map_lanes(
    rc: &[&ReturnConstants; LANES],
    same: bool,
    active: Mask,
    t: ReturnTrial,
) -> ReturnLanes {
    return_map_in::<V>(rc, same, active, t)
}

/// [`return_map_lanes`] in the lane arithmetic `W` (the AVX2 zone kernel's is
/// [`crate::solver::lanes::avx::Y`]); every lane type gives the same bits. Scalars
/// stand right of the lanes (`x * 2.0`): IEEE addition and multiplication commute.
#[inline(always)]
#[allow(clippy::needless_range_loop)] // lanes are indexed alike across arrays
pub fn return_map_in<W: Lanes>(
    rc: &[&ReturnConstants; LANES],
    same: bool,
    active: Mask,
    t: ReturnTrial,
) -> ReturnLanes {
    let zero = W::splat(0.0);
    let nan = W::splat(f64::NAN);
    let cv = |f: fn(&ReturnConstants) -> f64| {
        if same {
            W::splat(f(rc[0]))
        } else {
            W::from_v(V::from_fn(|k| f(rc[k])))
        }
    };
    let kind: [RateKind; LANES] = each(|k| rc[if same { 0 } else { k }].kind);
    let is = |want: RateKind| W::from_mask(each(|k| kind[k] == want));
    let (seq, h, g, dt) = (W::from_v(t.seq), W::from_v(t.h), W::from_v(t.g), t.dt);
    let lowest = cv(|c| c.lowest);
    let act = W::and(
        W::and(W::from_mask(active), W::not(is(RateKind::NoStrength))),
        W::and(W::and(seq.gt(lowest), seq.gt(h)), g.gt(zero)),
    );
    let mut out_dep = zero;
    let mut out_log_rate = nan;
    let mut out_rate_ratio = nan;
    let mut iterations = [0u32; LANES];
    let mut failed = W::from_mask([false; LANES]);
    let finish = |dep: W, log_rate: W, rate_ratio: W, iterations, failed| ReturnLanes {
        dep: dep.to_v(),
        log_rate: log_rate.to_v(),
        rate_ratio: rate_ratio.to_v(),
        iterations,
        failed: W::mask(failed),
    };
    if !W::any(act) {
        return finish(out_dep, out_log_rate, out_rate_ratio, iterations, failed);
    }
    let g3 = g * 3.0;
    let hi = (seq - h) / g3;
    let rate0 = cv(|c| c.rate0);
    let scale = rate0 * dt; // Δ = scale · e^ξ
    let (jc, cs2, csn) = (
        is(RateKind::JohnsonCook),
        is(RateKind::CowperSymondsSquare),
        is(RateKind::CowperSymonds),
    );
    // Johnson–Cook below the reference rate even at Δ = hi: R = 1, hi is the root.
    let slow = hi.le(scale);
    let newton = W::and(act, W::or(W::and(jc, W::not(slow)), csn));
    out_dep = W::select(act, hi, zero);
    let square = W::and(act, cs2);
    if W::any(square) {
        let a2 = g3 * dt * rate0;
        let rhs = seq - h;
        let q = rhs * 2.0 / (h + (h * h + a2 * 4.0 * rhs).sqrt());
        out_dep = W::select(square, (scale * q * q).min(hi), out_dep);
    }
    if !W::any(newton) {
        return finish(out_dep, out_log_rate, out_rate_ratio, iterations, failed);
    }
    let (c_jc, inv_p) = (cv(|c| c.c_jc), cv(|c| c.inv_p));
    let any_csn = W::any(W::and(newton, csn));
    let tol = seq * 1e-9;
    // The iterate is (ξ, e^ξ); a warm start carries both, so no exp is needed to
    // begin. Johnson–Cook's root lies at ξ > 0 (R = 1 + Cξ only holds there).
    let (wl, wr) = (W::from_v(t.log_rate), W::from_v(t.rate_ratio));
    let warm = W::and(wl.is_finite(), wr.gt(zero));
    let to_zero = W::and(jc, wl.lt(zero));
    let ratio_hi = hi / scale;
    // ξ = ln(ratio_hi) in the lanes `m` (the library's `ln`, lane by lane, each lane's
    // computed once per call and kept in `cache`).
    #[inline(always)]
    fn ln_in<W: Lanes>(xi: W, m: W::M, of: W, cache: &mut [f64; LANES]) -> W {
        let (m, of) = (W::mask(m), of.to_v());
        let mut x = xi.to_v();
        for k in 0..LANES {
            if m[k] {
                if cache[k].is_nan() {
                    cache[k] = of.0[k].ln();
                }
                x.0[k] = cache[k];
            }
        }
        W::from_v(x)
    }
    let mut ln_hi = [f64::NAN; LANES];
    let mut xi = W::select(to_zero, zero, wl);
    let mut ratio = W::select(warm, W::select(to_zero, W::splat(1.0), wr), ratio_hi);
    let mut dep = scale * ratio;
    // Cold lanes start at the rate-independent increment, as do warm ones beyond it.
    let beyond = W::or(dep.is_nan(), hi.le(dep));
    xi = ln_in(
        xi,
        W::and(newton, W::or(W::not(warm), beyond)),
        ratio_hi,
        &mut ln_hi,
    );
    ratio = W::select(beyond, ratio_hi, ratio);
    dep = W::select(beyond, hi, dep);
    let mut live = newton;
    for it in 1..=MAX_RETURN_ITERATIONS {
        // Residual f and its first two derivatives in ξ.
        let g3dep = g3 * dep;
        let mh = -h;
        let (r_jc, dr_jc) = (
            mh.mul_add(c_jc.mul_add(xi, W::splat(1.0)), seq - g3dep),
            mh.mul_add(c_jc, -g3dep),
        );
        let (r, dr, d2r) = if any_csn {
            let q = (inv_p * xi).exp();
            let hq = h * q;
            let (r_cs, dr_cs) = (seq - g3dep - (h + hq), (-inv_p).mul_add(hq, -g3dep));
            let d2r_cs = (-(inv_p * inv_p)).mul_add(hq, -g3dep);
            (
                W::select(jc, r_jc, r_cs),
                W::select(jc, dr_jc, dr_cs),
                W::select(jc, -g3dep, d2r_cs),
            )
        } else {
            (r_jc, dr_jc, -g3dep)
        };
        let small = r.abs().le(tol);
        // Newton's step far from the root, Halley's near it.
        let newton_step = r / dr;
        let near = newton_step.abs().lt(W::splat(HALLEY_NEAR));
        let halley_step = r * 2.0 * dr / (dr * 2.0).mul_add(dr, -(r * d2r));
        let step = W::select(near, halley_step, newton_step);
        let xi_next = xi - step;
        let last_n = newton_step.abs().lt(W::splat(FINAL_STEP));
        let last_h = halley_step.abs().lt(W::splat(FINAL_HALLEY_STEP));
        let last = W::or(W::and(near, last_h), W::and(W::not(near), last_n));
        // After the last step the error is far below `tol` (quadratic or cubic
        // convergence); e^−step to third order is exact to rounding there.
        let one = W::splat(1.0);
        let ms = -step;
        let ratio_last = ratio
            * ms.mul_add(
                ms.mul_add(ms.mul_add(W::splat(1.0 / 6.0), W::splat(0.5)), one),
                one,
            );
        let dep_last = (scale * ratio_last).min(hi);
        let done_small = W::and(live, small);
        let done_last = W::and(W::and(live, W::not(small)), last);
        let pick = |at_small: W, at_last: W, old: W| {
            W::select(done_small, at_small, W::select(done_last, at_last, old))
        };
        out_dep = pick(dep, dep_last, out_dep);
        out_log_rate = pick(xi, xi_next, out_log_rate);
        out_rate_ratio = pick(ratio, ratio_last, out_rate_ratio);
        let done = W::or(done_small, done_last);
        let done_k = W::mask(done);
        for k in 0..LANES {
            if done_k[k] {
                iterations[k] = it;
            }
        }
        live = W::and(live, W::not(done));
        if !W::any(live) {
            return finish(out_dep, out_log_rate, out_rate_ratio, iterations, failed);
        }
        xi = xi_next;
        ratio = xi.exp();
        dep = scale * ratio;
        let broke = W::and(live, dep.is_nan());
        live = W::and(live, W::not(broke));
        failed = W::or(failed, broke);
        let beyond = W::and(live, hi.le(dep));
        if W::any(beyond) {
            xi = ln_in(xi, beyond, ratio_hi, &mut ln_hi);
            ratio = W::select(beyond, ratio_hi, ratio);
            dep = W::select(beyond, hi, dep);
        }
    }
    failed = W::or(failed, live);
    finish(out_dep, out_log_rate, out_rate_ratio, iterations, failed)
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn johnson_cook_matches_hand_calculation() {
        // PMMA row of the study's Table 2 at εp = 0.1, ε̇ = 1e5/s.
        let m = StrengthModel::JohnsonCook {
            a_pa: 357e6,
            b_pa: 90e6,
            n: 0.40,
            c: 0.077,
            ref_rate_per_s: 1.0,
        };
        let hand = (357e6 + 90e6 * 0.1f64.powf(0.4)) * (1.0 + 0.077 * (1e5f64).ln());
        assert!((m.flow_stress(0.1, 1e5) - hand).abs() < 1.0);
        // Below the reference rate the rate factor is 1.
        assert!((m.flow_stress(0.0, 0.1) - 357e6).abs() < 1e-6);
    }

    #[test]
    fn cowper_symonds_uses_inverse_exponent() {
        let m = StrengthModel::CowperSymonds {
            a_pa: 250e6,
            b_pa: 100e6,
            n: 0.24,
            d: 500e3,
            p: 2.0,
            ref_rate_per_s: 1.0,
        };
        let hand = (250e6 + 100e6 * 0.2f64.powf(0.24)) * (1.0 + (2e6f64 / 5e5).sqrt());
        assert!((m.flow_stress(0.2, 2e6) - hand).abs() < 1.0);
    }

    #[test]
    fn return_map_satisfies_consistency() {
        let m = StrengthModel::JohnsonCook {
            a_pa: 546e6,
            b_pa: 678e6,
            n: 0.71,
            c: 0.024,
            ref_rate_per_s: 1.0,
        };
        let (g, dt, eps) = (26.9e9, 1e-9, 0.01);
        let trial = 1.5e9;
        let d = m.return_map(trial, eps, g, dt).unwrap().dep;
        // Hardening at the start of the step, rate factor at the end.
        let yh = m.flow_stress(eps, 0.0);
        let resid = trial - 3.0 * g * d - yh * m.flow_stress(eps, d / dt) / yh;
        assert!(d > 0.0 && resid.abs() < 1e-6 * trial, "d {d} resid {resid}");
        assert_eq!(m.return_map(100e6, eps, g, dt).unwrap().dep, 0.0);
        // Any starting guess (as a plastic rate) converges to the same root.
        for rate in [1e-3, 1.0, 1e3, d / dt, 1e7, 1e9, 1e15] {
            let r = m
                .return_map_from(trial, eps, g, dt, WarmStart::at_ratio(rate))
                .unwrap();
            assert!(
                (r.dep - d).abs() <= 1e-6 * d,
                "guess {rate}: {} vs {d}",
                r.dep
            );
            assert!(
                r.iterations <= 12,
                "guess {rate}: {} iterations",
                r.iterations
            );
        }
    }

    #[test]
    fn cowper_symonds_returns_satisfy_consistency() {
        // p = 2 takes the closed form, p = 3 the Newton iteration; both must satisfy
        // σ_trial − 3GΔ = Y_h (1 + (Δ/(dt D ε̇ref))^(1/p)).
        for p in [2.0, 3.0] {
            let m = StrengthModel::CowperSymonds {
                a_pa: 250e6,
                b_pa: 100e6,
                n: 0.24,
                d: 500e3,
                p,
                ref_rate_per_s: 1.0,
            };
            let (g, dt, eps) = (47.7e9, 2e-9, 0.05);
            let trial = 900e6;
            let r = m.return_map(trial, eps, g, dt).unwrap();
            let yh = m.flow_stress(eps, 0.0); // the rate factor is 1 at zero rate
            let want = yh * (1.0 + (r.dep / dt / 500e3).powf(1.0 / p));
            let got = trial - 3.0 * g * r.dep;
            assert!(
                r.dep > 0.0 && (got - want).abs() < 1e-6 * trial,
                "p {p}: {got} vs {want}"
            );
            let warm = m
                .return_map_from(trial, eps, g, dt, r.warm_start())
                .unwrap();
            assert!((warm.dep - r.dep).abs() <= 1e-9 * r.dep);
            // Started from a nearby rate (the next step's typical case).
            let near = m
                .return_map_from(trial * 1.01, eps, g, dt, r.warm_start())
                .unwrap();
            let cold = m.return_map(trial * 1.01, eps, g, dt).unwrap();
            assert!((near.dep - cold.dep).abs() <= 1e-8 * cold.dep);
        }
    }

    #[test]
    fn hardening_power_kept_incrementally_matches_pow() {
        // PMMA's n = 0.4: 2000 small increments (series), then large ones (pow).
        // Per series step the truncation is below 1e-13 relative (SERIES_TOLERANCE),
        // so after 2000 steps the power must agree to 1e-12 (rounding included).
        let law = StrengthModel::JohnsonCook {
            a_pa: 357e6,
            b_pa: 90e6,
            n: 0.40,
            c: 0.077,
            ref_rate_per_s: 1.0,
        }
        .hardening_law();
        // |C(0.4, 11)| = 0.0096: (0.9e-13/0.0096)^(1/11) = 0.0994.
        assert!((law.series_max_x() - 0.0994).abs() < 1e-4);
        let (mut eps, mut pow) = (0.0f64, 0.0f64);
        for k in 0..2100 {
            let dep = if k < 2000 {
                1e-3 * eps.max(1e-3)
            } else {
                0.2 * eps
            };
            if k == 0 {
                pow = law.advance_pow(eps, pow, 1e-3);
                eps = 1e-3;
                continue;
            }
            pow = law.advance_pow(eps, pow, dep);
            eps += dep;
            assert!(
                (pow - eps.powf(0.4)).abs() < 1e-12 * eps.powf(0.4),
                "step {k}"
            );
        }
        assert!((law.stress(eps, pow) - (357e6 + 90e6 * eps.powf(0.4))).abs() < 1e-3);
        // At the series' limit one step is within the tolerance (plus rounding), for
        // each built-in exponent.
        for n in [0.24, 0.40, 0.71, 1.0, 1.5] {
            let law = HardeningLaw::new(1.0, 1.0, n);
            let (e0, x) = (0.05f64, law.series_max_x() * 0.999);
            let one = law.advance_pow(e0, e0.powf(n), x * e0);
            let exact = (e0 * (1.0 + x)).powf(n);
            assert!(
                (one - exact).abs() < 1e-13 * exact + 4.0 * f64::EPSILON * exact,
                "n {n}: {one} vs {exact}"
            );
        }
        // Lanes give the scalar bits, and ask for the power where the series stops.
        let eps_l = V([0.05, 0.05, 0.0, 0.05]);
        let dep_l = V([1e-4, 4e-3, 1e-3, 0.01]);
        let pow_l = V::from_fn(|k| eps_l.0[k].powf(0.4));
        let (series, direct) = law.advance_pow_lanes(eps_l, pow_l, dep_l);
        assert_eq!(direct, [false, false, true, true]);
        for k in 0..2 {
            assert_eq!(
                series.0[k],
                law.advance_pow(eps_l.0[k], pow_l.0[k], dep_l.0[k])
            );
        }
    }

    #[test]
    fn lanes_of_mixed_models_match_one_zone_returns() {
        // Four materials in the four lanes (Johnson–Cook, Cowper–Symonds p = 2 and
        // p = 3, elastic–perfectly plastic), warm and cold starts, one lane inactive:
        // each lane must be the one-zone return bit for bit.
        let cowper_symonds = |p: f64| StrengthModel::CowperSymonds {
            a_pa: 250e6,
            b_pa: 100e6,
            n: 0.24,
            d: 5e5,
            p,
            ref_rate_per_s: 1.0,
        };
        let models = [
            StrengthModel::JohnsonCook {
                a_pa: 357e6,
                b_pa: 90e6,
                n: 0.40,
                c: 0.077,
                ref_rate_per_s: 1.0,
            },
            cowper_symonds(2.0),
            cowper_symonds(3.0),
            StrengthModel::ElasticPerfectlyPlastic { yield_pa: 300e6 },
        ];
        let rc = models.map(|m| m.return_constants());
        let (g, dt) = (2.2e9, 2e-9);
        for warm_ratio in [f64::NAN, 1e3, 1e6] {
            for active in [[true; LANES], [true, false, true, true]] {
                let seq = V([0.9e9, 0.8e9, 0.7e9, 0.5e9]);
                let h = V([380e6, 270e6, 260e6, 300e6]);
                let warm = WarmStart::at_ratio(warm_ratio);
                let trial = ReturnTrial {
                    seq,
                    h,
                    g: V::splat(g),
                    dt,
                    log_rate: V::splat(warm.log_rate),
                    rate_ratio: V::splat(warm.rate_ratio),
                };
                let lanes = return_map_lanes(&each(|k| &rc[k]), false, active, trial);
                // The AVX lanes give the same bits.
                #[cfg(target_arch = "x86_64")]
                if crate::solver::lanes::avx2_fma() {
                    let y = return_map_in::<crate::solver::lanes::avx::Y>(
                        &each(|k| &rc[k]),
                        false,
                        active,
                        trial,
                    );
                    let bits = |r: &ReturnLanes| {
                        (
                            [r.dep, r.log_rate, r.rate_ratio].map(|v| v.0.map(f64::to_bits)),
                            r.iterations,
                            r.failed,
                        )
                    };
                    assert_eq!(bits(&y), bits(&lanes));
                }
                for k in 0..LANES {
                    let one = models[k]
                        .return_map_hardened(seq.0[k], h.0[k], g, dt, warm)
                        .unwrap();
                    assert!(!lanes.failed[k]);
                    let want = if active[k] { one.dep } else { 0.0 };
                    assert_eq!(lanes.dep.0[k], want, "lane {k}");
                    assert!(want > 0.0 || !active[k], "lane {k} flows");
                    if active[k] {
                        assert_eq!(lanes.iterations[k], one.iterations, "lane {k}");
                        assert_eq!(
                            lanes.log_rate.0[k].to_bits(),
                            one.log_rate.to_bits(),
                            "lane {k}"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn negative_parameters_are_rejected() {
        let m = StrengthModel::ElasticPerfectlyPlastic { yield_pa: -1.0 };
        assert!(m.validate("X").is_err());
    }
}
