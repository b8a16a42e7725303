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

/// A strain-hardening law `A + B εp^n`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HardeningLaw {
    /// A (Pa).
    pub a_pa: f64,
    /// B (Pa).
    pub b_pa: f64,
    /// n.
    pub n: f64,
}

/// Relative plastic-strain increment below which [`HardeningLaw::advance_pow`] updates
/// `εp^n` by its binomial series to `x⁴`: the first omitted term, `C(n,5) x⁵`, is below
/// `1e-11` of it for `0 < n ≤ 1` (`|C(n,5)| ≤ 0.04`), so even ten thousand such steps
/// in one zone stay within `1e-7` of the exact power.
const SERIES_INCREMENT: f64 = 1e-2;

impl HardeningLaw {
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

    /// `(εp + Δ)^n` from `eps_pow = εp^n`: for `Δ < 10⁻² εp` by the binomial series
    /// `εp^n Σ_{k≤4} C(n,k) x^k`, `x = Δ/εp` (a zone flowing steadily behind a shock
    /// takes many such steps, and this saves a `pow` in each), else directly. 0 without
    /// hardening.
    #[inline]
    pub fn advance_pow(&self, eps_p: f64, eps_pow: f64, dep: f64) -> f64 {
        if self.b_pa == 0.0 {
            0.0
        } else if eps_p > 0.0 && dep < SERIES_INCREMENT * eps_p {
            let x = dep / eps_p;
            let n = self.n;
            let t3 = 1.0 + 0.25 * (n - 3.0) * x;
            let t2 = 1.0 + (n - 2.0) / 3.0 * x * t3;
            eps_pow * (1.0 + n * x * (1.0 + 0.5 * (n - 1.0) * x * t2))
        } else {
            (eps_p + dep).powf(self.n)
        }
    }
}

/// Newton step in ξ below which the iteration stops: the error after it is of order
/// its square, ~1e-10 in ξ, i.e. a relative error of 1e-10 in `Δεp`.
const FINAL_STEP: f64 = 1e-5;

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
            StrengthModel::None => HardeningLaw {
                a_pa: 0.0,
                b_pa: 0.0,
                n: 1.0,
            },
            StrengthModel::ElasticPerfectlyPlastic { yield_pa } => HardeningLaw {
                a_pa: yield_pa,
                b_pa: 0.0,
                n: 1.0,
            },
            StrengthModel::JohnsonCook { a_pa, b_pa, n, .. }
            | StrengthModel::CowperSymonds { a_pa, b_pa, n, .. } => HardeningLaw { a_pa, b_pa, n },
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
    /// [`HardeningLaw::advance_pow`]).
    pub fn return_map_hardened(
        &self,
        seq_trial: f64,
        h: f64,
        g: f64,
        dt: f64,
        warm: WarmStart,
    ) -> Option<ReturnMap> {
        const ELASTIC: ReturnMap = ReturnMap {
            dep: 0.0,
            log_rate: f64::NAN,
            rate_ratio: f64::NAN,
            iterations: 0,
        };
        // Cheap elastic test first: A bounds the hardening from below.
        if matches!(self, StrengthModel::None)
            || seq_trial <= self.lowest_flow_stress_pa()
            || g <= 0.0
        {
            return Some(ELASTIC);
        }
        if seq_trial <= h {
            return Some(ELASTIC);
        }
        let g3 = 3.0 * g;
        let hi = (seq_trial - h) / g3;
        let rate_independent = ReturnMap { dep: hi, ..ELASTIC };
        // (reference rate of ξ, Johnson–Cook C or 0, Cowper–Symonds 1/p or 0)
        let (rate0, c_jc, inv_p) = match *self {
            StrengthModel::None | StrengthModel::ElasticPerfectlyPlastic { .. } => {
                return Some(rate_independent)
            }
            StrengthModel::JohnsonCook {
                c, ref_rate_per_s, ..
            } => {
                // Below the reference rate R = 1, so if even Δ = hi is that slow, hi is
                // the root.
                if hi <= ref_rate_per_s * dt || c == 0.0 {
                    return Some(rate_independent);
                }
                (ref_rate_per_s, c, 0.0)
            }
            StrengthModel::CowperSymonds {
                d,
                p,
                ref_rate_per_s,
                ..
            } => {
                let k = d * ref_rate_per_s;
                if p == 2.0 {
                    let a2 = g3 * dt * k;
                    let rhs = seq_trial - h;
                    let q = 2.0 * rhs / (h + (h * h + 4.0 * a2 * rhs).sqrt());
                    let dep = (dt * k * q * q).min(hi);
                    return Some(ReturnMap { dep, ..ELASTIC });
                }
                (k, 0.0, 1.0 / p)
            }
        };
        let scale = dt * rate0; // Δ = scale · e^ξ
        let tol = 1e-9 * seq_trial;
        // The iterate is (ξ, e^ξ); the warm start carries both, so no exp is needed to
        // begin.
        let (mut xi, mut ratio) = if warm.log_rate.is_finite() && warm.rate_ratio > 0.0 {
            if c_jc > 0.0 && warm.log_rate < 0.0 {
                // Johnson–Cook's root lies at ξ > 0 (R = 1 + Cξ only holds there).
                (0.0, 1.0)
            } else {
                (warm.log_rate, warm.rate_ratio)
            }
        } else {
            let r = hi / scale;
            (r.ln(), r)
        };
        let mut dep = scale * ratio;
        if dep.is_nan() || dep >= hi {
            ratio = hi / scale;
            xi = ratio.ln();
            dep = hi;
        }
        for it in 1..=MAX_RETURN_ITERATIONS {
            let (r, dr) = if c_jc > 0.0 {
                (
                    seq_trial - g3 * dep - h * (1.0 + c_jc * xi),
                    -g3 * dep - h * c_jc,
                )
            } else {
                let q = (inv_p * xi).exp();
                (
                    seq_trial - g3 * dep - h * (1.0 + q),
                    -g3 * dep - h * inv_p * q,
                )
            };
            if r.abs() <= tol {
                return Some(ReturnMap {
                    dep,
                    log_rate: xi,
                    rate_ratio: ratio,
                    iterations: it,
                });
            }
            let step = r / dr;
            xi -= step;
            if step.abs() < FINAL_STEP {
                // Quadratic convergence: the next residual is ~|step|² of this one, far
                // below `tol`; e^−step to second order is exact to rounding here.
                ratio *= 1.0 - step * (1.0 - 0.5 * step);
                return Some(ReturnMap {
                    dep: (scale * ratio).min(hi),
                    log_rate: xi,
                    rate_ratio: ratio,
                    iterations: it,
                });
            }
            ratio = xi.exp();
            dep = scale * ratio;
            if dep.is_nan() {
                return None;
            }
            if dep >= hi {
                ratio = hi / scale;
                xi = ratio.ln();
                dep = hi;
            }
        }
        None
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
        // Per series step the omitted term is C(0.4, 5) x⁵ ≈ 0.03 x⁵; at x = 1e-4 that
        // is rounding, so after 2000 steps the power must agree to 1e-12.
        let law = StrengthModel::JohnsonCook {
            a_pa: 357e6,
            b_pa: 90e6,
            n: 0.40,
            c: 0.077,
            ref_rate_per_s: 1.0,
        }
        .hardening_law();
        let (mut eps, mut pow) = (0.0f64, 0.0f64);
        for k in 0..2100 {
            let dep = if k < 2000 { 1e-4 * eps.max(1e-3) } else { 0.01 };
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
        // At the series' limit, x just below 1e-2, one step is within 0.03·1e-10.
        let (e0, x) = (0.05f64, 0.0099);
        let one = law.advance_pow(e0, e0.powf(0.4), x * e0);
        let exact = (e0 * (1.0 + x)).powf(0.4);
        assert!((one - exact).abs() < 4e-12 * exact, "{one} vs {exact}");
    }

    #[test]
    fn negative_parameters_are_rejected() {
        let m = StrengthModel::ElasticPerfectlyPlastic { yield_pa: -1.0 };
        assert!(m.validate("X").is_err());
    }
}
