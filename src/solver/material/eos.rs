//! Mie-Grüneisen equation of state referenced to a linear `Us = C0 + S·up` Hugoniot.
//!
//! With the compression `η = 1 − ρ0/ρ` the Hugoniot pressure and energy are
//! (Meyers, *Dynamic Behavior of Materials*, 1994, eqs. 5.23–5.26; McQueen et al. 1970):
//!
//! ```text
//! p_H(η) = ρ0 C0² η / (1 − S η)²        (η ≥ 0; ρ0 C0² η in tension)
//! e_H(η) = p_H η / (2 ρ0)
//! p(ρ, e) = p_H + Γρ · (e − e_H),        Γρ = Γ0 ρ0 + b (ρ − ρ0)
//! ```
//!
//! the last being the usual `Γ(ρ) = Γ0 ρ0/ρ + b (1 − ρ0/ρ)` (Steinberg, *Equation of
//! state and strength properties of selected materials*, LLNL UCRL-MA-106439, 1996).
//! Because `p` is linear in `e` the energy equation of the zone update can be solved
//! exactly for the new energy (Wilkins 1964, section on the energy equation), see
//! [`MieGruneisen::linear_in_e`]. `e` is specific internal energy (J/kg), zero at the
//! reference state (ρ0, p = 0).

use crate::solver::lanes::Lane;

/// Parameters of a Mie-Grüneisen EOS with a linear `Us–up` Hugoniot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MieGruneisen {
    /// Reference density ρ0 (kg/m³).
    pub rho0_kgpm3: f64,
    /// Bulk sound speed C0 (m/s), the intercept of `Us = C0 + S·up`.
    pub c0_mps: f64,
    /// Slope S of `Us = C0 + S·up`.
    pub s: f64,
    /// Grüneisen parameter Γ0 at ρ0.
    pub gamma0: f64,
    /// First-order volume correction b of Γ (Steinberg's `b`; 0 gives Γρ = Γ0ρ0).
    pub b: f64,
}

/// Largest fraction of the EOS's limiting compression `η = 1/S` accepted before a
/// zone is declared out of the model's range.
const ETA_LIMIT_FRACTION: f64 = 0.95;

/// A [`MieGruneisen`] EOS with its derived constants precomputed
/// ([`MieGruneisen::kernel`]), so one evaluation in the zone kernel costs at most one
/// division.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EosKernel {
    /// ρ0 (kg/m³).
    pub r0: f64,
    /// ρ0 C0² (Pa).
    pub k0: f64,
    /// S.
    pub s: f64,
    /// Γ0 ρ0 (kg/m³).
    pub gr0: f64,
    /// Steinberg's b.
    pub b: f64,
    /// 1 / (2ρ0).
    pub half_inv_r0: f64,
    /// [`MieGruneisen::eta_max`].
    pub eta_max: f64,
    /// Floor of the squared bulk sound speed, C0²/10 (see
    /// [`MieGruneisen::bulk_sound_speed_sq`]).
    pub c2_floor: f64,
}

impl EosKernel {
    /// `(A, B, dA/dρ, dB/dρ)` of `p = A(ρ) + B(ρ)·e` at density `rho`, with
    /// `v = 1/rho` passed in (the caller has it without a division); `None` beyond the
    /// EOS range.
    #[inline]
    pub fn linear_in_e_with_slopes(&self, rho: f64, v: f64) -> Option<(f64, f64, f64, f64)> {
        let r0 = self.r0;
        let eta = 1.0 - r0 * v;
        if eta.is_nan() || eta >= self.eta_max {
            return None;
        }
        let (_, a, gr, da, b) = linear_in_e_lanes(&self.consts(), rho, v);
        Some((a, gr, da, b))
    }

    /// The constants of [`linear_in_e_lanes`].
    #[inline(always)]
    pub fn consts(&self) -> EosConsts<f64> {
        EosConsts {
            r0: self.r0,
            k0: self.k0,
            s: self.s,
            gr0: self.gr0,
            b: self.b,
            half_inv_r0: self.half_inv_r0,
        }
    }
}

/// [`EosKernel`]'s constants for [`linear_in_e_lanes`], per lane or for one zone.
#[derive(Debug, Clone, Copy)]
#[allow(missing_docs)] // the fields of [`EosKernel`]
pub struct EosConsts<T> {
    pub r0: T,
    pub k0: T,
    pub s: T,
    pub gr0: T,
    pub b: T,
    pub half_inv_r0: T,
}

/// `(η, A, B, dA/dρ, dB/dρ)` of `p = A(ρ) + B(ρ)·e` at density `rho` (`v = 1/rho`),
/// without a range check, branch-free: `η⁺ = max(η, 0)` turns the compression branch
/// into the tension branch `p_H = ρ0 C0² η` exactly (`1/(1 − S·0) = 1`), so one zone
/// ([`EosKernel::linear_in_e_with_slopes`]) and the kernel's lanes get the same bits.
#[inline(always)]
pub fn linear_in_e_lanes<T: Lane>(c: &EosConsts<T>, rho: T, v: T) -> (T, T, T, T, T) {
    let one = T::splat(1.0);
    let eta = one - c.r0 * v;
    let eta_c = eta.max(T::splat(0.0));
    let id = one / (one - c.s * eta_c);
    let id2 = id * id;
    let ph = c.k0 * eta * id2;
    let dph = c.k0 * (one + c.s * eta_c) * id2 * id;
    let eh = ph * eta * c.half_inv_r0;
    let deh = (dph * eta + ph) * c.half_inv_r0;
    let gr = c.gr0 + c.b * (rho - c.r0);
    let deta = c.r0 * v * v;
    let a = ph - gr * eh;
    let da = (dph - gr * deh) * deta - c.b * eh;
    (eta, a, gr, da, c.b)
}

impl MieGruneisen {
    /// Compression `η = 1 − ρ0/ρ` above which the EOS is declared invalid.
    pub fn eta_max(&self) -> f64 {
        if self.s > 1e-12 {
            ETA_LIMIT_FRACTION / self.s
        } else {
            0.9
        }
    }

    /// `(A, B)` with `p(ρ, e) = A + B·e` at density `rho` (returns `None` beyond the
    /// EOS range, see [`MieGruneisen::eta_max`]).
    #[inline]
    pub fn linear_in_e(&self, rho: f64) -> Option<(f64, f64)> {
        self.linear_in_e_with_slopes(rho).map(|(a, b, _, _)| (a, b))
    }

    /// `(A, B, dA/dρ, dB/dρ)` of `p = A(ρ) + B(ρ)·e`, so that the adiabatic sound speed
    /// is `c² = dA/dρ + e dB/dρ + p B/ρ²` without a second evaluation.
    #[inline]
    pub fn linear_in_e_with_slopes(&self, rho: f64) -> Option<(f64, f64, f64, f64)> {
        self.kernel().linear_in_e_with_slopes(rho, 1.0 / rho)
    }

    /// The coefficients precomputed for the zone kernel.
    pub fn kernel(&self) -> EosKernel {
        let r0 = self.rho0_kgpm3;
        EosKernel {
            r0,
            k0: r0 * self.c0_mps * self.c0_mps,
            s: self.s,
            gr0: self.gamma0 * r0,
            b: self.b,
            half_inv_r0: 0.5 / r0,
            eta_max: self.eta_max(),
            c2_floor: 0.1 * self.c0_mps * self.c0_mps,
        }
    }

    /// Pressure at density `rho` and specific energy `e`.
    pub fn pressure(&self, rho: f64, e: f64) -> Option<f64> {
        self.linear_in_e(rho).map(|(a, b)| a + b * e)
    }

    /// Squared adiabatic bulk sound speed `c² = ∂p/∂ρ|e + p/ρ² · ∂p/∂e|ρ`, floored at
    /// a tenth of `C0²` so a zone in deep tension keeps a usable signal speed.
    #[inline]
    pub fn bulk_sound_speed_sq(&self, rho: f64, e: f64, p: f64) -> f64 {
        let r0 = self.rho0_kgpm3;
        let eta = 1.0 - r0 / rho;
        let k0 = r0 * self.c0_mps * self.c0_mps;
        let (ph, dph) = if eta > 0.0 {
            let d = 1.0 - self.s * eta;
            (k0 * eta / (d * d), k0 * (1.0 + self.s * eta) / (d * d * d))
        } else {
            (k0 * eta, k0)
        };
        let eh = ph * eta / (2.0 * r0);
        let deh = (dph * eta + ph) / (2.0 * r0);
        let gr = self.gamma0 * r0 + self.b * (rho - r0);
        let deta_drho = r0 / (rho * rho);
        // ∂p/∂ρ at constant e.
        let dp_drho = (dph - gr * deh) * deta_drho + self.b * (e - eh);
        let c2 = dp_drho + p / (rho * rho) * gr;
        c2.max(0.1 * self.c0_mps * self.c0_mps)
    }

    /// Shock velocity `C0 + S·up` for particle velocity `up`.
    pub fn shock_velocity(&self, up_mps: f64) -> f64 {
        self.c0_mps + self.s * up_mps
    }

    /// Hugoniot stress `ρ0 (C0 + S·up) up` for particle velocity `up`.
    pub fn hugoniot_stress(&self, up_mps: f64) -> f64 {
        self.rho0_kgpm3 * self.shock_velocity(up_mps) * up_mps
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn pmma() -> MieGruneisen {
        MieGruneisen {
            rho0_kgpm3: 1186.0,
            c0_mps: 2600.0,
            s: 1.5,
            gamma0: 0.97,
            b: 0.3,
        }
    }

    #[test]
    fn reference_state_has_zero_pressure() {
        let m = pmma();
        let p = m.pressure(m.rho0_kgpm3, 0.0).unwrap();
        assert!(p.abs() < 1e-6);
    }

    #[test]
    fn hugoniot_state_matches_rankine_hugoniot() {
        // On the Hugoniot, p(ρ, e_H) must equal ρ0 Us up with η = up/Us.
        let m = pmma();
        let up = 400.0;
        let us = m.shock_velocity(up);
        let eta: f64 = up / us;
        let rho = m.rho0_kgpm3 / (1.0 - eta);
        let p_rh = m.hugoniot_stress(up);
        let e_h = 0.5 * up * up;
        let p = m.pressure(rho, e_h).unwrap();
        assert!((p - p_rh).abs() / p_rh < 1e-12, "{p} vs {p_rh}");
    }

    #[test]
    fn sound_speed_matches_finite_difference_along_isentrope() {
        // c² = dp/dρ along de = p/ρ² dρ; central finite difference.
        let m = pmma();
        let (rho, e) = (1400.0, 5.0e4);
        let p = m.pressure(rho, e).unwrap();
        let h = 1e-3;
        let pp = m.pressure(rho + h, e + p / (rho * rho) * h).unwrap();
        let pm = m.pressure(rho - h, e - p / (rho * rho) * h).unwrap();
        let fd = (pp - pm) / (2.0 * h);
        let c2 = m.bulk_sound_speed_sq(rho, e, p);
        assert!((fd - c2).abs() / c2 < 1e-6, "{fd} vs {c2}");
    }

    proptest::proptest! {
        /// c² against a central finite difference along the isentrope, over compressions
        /// from 5 % tension to η = 0.4 and energies up to 1 MJ/kg.
        #[test]
        fn sound_speed_is_the_isentropic_derivative(eta in -0.05f64..0.4, e in 0.0f64..1e6) {
            let m = pmma();
            let rho = m.rho0_kgpm3 / (1.0 - eta);
            let p = m.pressure(rho, e).unwrap();
            let h = 1e-6 * rho;
            let pp = m.pressure(rho + h, e + p / (rho * rho) * h).unwrap();
            let pm = m.pressure(rho - h, e - p / (rho * rho) * h).unwrap();
            let fd = (pp - pm) / (2.0 * h);
            let c2 = m.bulk_sound_speed_sq(rho, e, p);
            // Below the floor (0.1 C0²) the function is clamped on purpose.
            if fd > 0.1 * m.c0_mps * m.c0_mps && eta.abs() > 1e-4 {
                proptest::prop_assert!((fd - c2).abs() <= 1e-5 * c2, "{} vs {}", fd, c2);
            }
        }
    }

    #[test]
    fn slopes_give_the_same_sound_speed() {
        let m = pmma();
        for (eta, e) in [(0.1, 1e4), (0.3, 2e5), (-0.02, 5e3)] {
            let rho = m.rho0_kgpm3 / (1.0 - eta);
            let (a, b, da, db) = m.linear_in_e_with_slopes(rho).unwrap();
            let p = a + b * e;
            let c2 = da + db * e + p * b / (rho * rho);
            let reference = m.bulk_sound_speed_sq(rho, e, p);
            assert!(
                (c2 - reference).abs() <= 1e-12 * reference,
                "{c2} vs {reference}"
            );
        }
    }

    #[test]
    fn beyond_limit_compression_is_rejected() {
        let m = pmma();
        assert!(m.linear_in_e(m.rho0_kgpm3 / (1.0 - 0.99 / m.s)).is_none());
    }
}
