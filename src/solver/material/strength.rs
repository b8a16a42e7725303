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

    /// Rate factor and its derivative with respect to the rate.
    #[inline]
    fn rate_factor(&self, rate: f64) -> (f64, f64) {
        match *self {
            StrengthModel::None | StrengthModel::ElasticPerfectlyPlastic { .. } => (1.0, 0.0),
            StrengthModel::JohnsonCook {
                c, ref_rate_per_s, ..
            } => {
                if rate > ref_rate_per_s {
                    (1.0 + c * (rate / ref_rate_per_s).ln(), c / rate)
                } else {
                    (1.0, 0.0)
                }
            }
            StrengthModel::CowperSymonds {
                d,
                p,
                ref_rate_per_s,
                ..
            } => {
                let k = d * ref_rate_per_s;
                let r = (rate / k).max(0.0);
                if r <= 0.0 {
                    (1.0, 0.0)
                } else if p == 2.0 {
                    let q = r.sqrt();
                    (1.0 + q, 0.5 / (q * k))
                } else {
                    let q = r.powf(1.0 / p);
                    (1.0 + q, q / (p * r * k))
                }
            }
        }
    }

    /// Plastic increment `Δεp ≥ 0` that returns a trial stress `seq_trial` (von Mises,
    /// Pa) to the rate-dependent yield surface over a step `dt`, for shear modulus `g`:
    /// the root of `seq_trial − 3GΔ − Y_h(εp) R(Δ/dt)`, with the strain hardening `Y_h`
    /// taken at the start of the step and the rate factor `R` implicit. Newton runs in
    /// `x = ln Δ`, where the residual is concave and decreasing for both rate laws, so
    /// starting from the rate-independent increment (the right of the root) it converges
    /// monotonically, typically in 2–6 iterations. Returns 0 for an elastic trial.
    pub fn return_map(&self, seq_trial: f64, eps_p: f64, g: f64, dt: f64) -> f64 {
        self.return_map_from(seq_trial, eps_p, g, dt, 0.0)
    }

    /// [`StrengthModel::return_map`] with a starting guess (e.g. the previous step's
    /// plastic rate × dt): Newton on a concave function overshoots at most once from the
    /// left, then converges monotonically, so any positive guess is safe.
    pub fn return_map_from(&self, seq_trial: f64, eps_p: f64, g: f64, dt: f64, guess: f64) -> f64 {
        // Cheap elastic test first: A bounds the hardening from below.
        let a = match *self {
            StrengthModel::None => 0.0,
            StrengthModel::ElasticPerfectlyPlastic { yield_pa } => yield_pa,
            StrengthModel::JohnsonCook { a_pa, .. } | StrengthModel::CowperSymonds { a_pa, .. } => {
                a_pa
            }
        };
        if seq_trial <= a {
            return 0.0;
        }
        let h = self.hardening(eps_p);
        if seq_trial <= h || g <= 0.0 {
            return 0.0;
        }
        let hi = (seq_trial - h) / (3.0 * g);
        if matches!(self, StrengthModel::ElasticPerfectlyPlastic { .. }) {
            return hi;
        }
        let tol = 1e-9 * seq_trial;
        let x_hi = hi.ln();
        let mut d = if guess > 0.0 && guess < hi { guess } else { hi };
        let mut x = d.ln();
        for _ in 0..50 {
            let rate = d / dt;
            let (rf, drf) = self.rate_factor(rate);
            let r = seq_trial - 3.0 * g * d - h * rf;
            if r.abs() <= tol || (d == hi && r >= 0.0) {
                return d;
            }
            let dr = -3.0 * g * d - h * drf * rate;
            let step = r / dr;
            x = (x - step).min(x_hi);
            d = if x == x_hi { hi } else { x.exp() };
            if step.abs() < 1e-12 {
                break;
            }
        }
        d.min(hi)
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
        let d = m.return_map(trial, eps, g, dt);
        // Hardening at the start of the step, rate factor at the end.
        let yh = m.flow_stress(eps, 0.0);
        let resid = trial - 3.0 * g * d - yh * m.flow_stress(eps, d / dt) / yh;
        assert!(d > 0.0 && resid.abs() < 1e-6 * trial, "d {d} resid {resid}");
        assert_eq!(m.return_map(100e6, eps, g, dt), 0.0);
        // Any starting guess converges to the same root.
        for guess in [1e-12, 1e-6, d, 1e-2, 1.0] {
            let dg = m.return_map_from(trial, eps, g, dt, guess);
            assert!((dg - d).abs() <= 1e-6 * d, "guess {guess}: {dg} vs {d}");
        }
    }

    #[test]
    fn negative_parameters_are_rejected() {
        let m = StrengthModel::ElasticPerfectlyPlastic { yield_pa: -1.0 };
        assert!(m.validate("X").is_err());
    }
}
