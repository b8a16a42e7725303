//! Materials: a Mie-Grüneisen EOS ([`eos`]), a flow-stress model ([`strength`]), the
//! shear modulus and a tensile pressure cutoff, plus the built-in library named as in the
//! reference study.
//!
//! # Built-in library and sources
//! | name | ρ0 kg/m³ | C0 m/s | S | Γ0 | G GPa | strength | spall GPa |
//! |------|---------:|-------:|--:|---:|------:|----------|----------:|
//! | PMMA | 1186 | 2600 | 1.5 | 0.97 | 2.2 | JC A 357 MPa, B 90 MPa, n 0.40, C 0.077 | 0.2 |
//! | SLG  | 2480 | 4212 | 1.0 | 1.0 | 30.5 | EPP 6.1 GPa + Cowper–Symonds D 5e5, p 2 | 1.0 |
//! | Cu   | 8950 | 3933 | 1.52 | 2.02 | 47.7 | power law A 250, B 100 MPa, n 0.24 + CS D 5e5, p 2 | 1.5 |
//! | Al   | 2804 | 5200 | 1.36 | 2.20 | 26.9 | JC A 546, B 678 MPa, n 0.71, C 0.024 | 1.5 |
//! | Mg   | 1770 | 4520 | 1.242 | 1.54 | 17 | JC A 225, B 168 MPa, n 0.242, C 0.013, ε̇ref 1e-3 | 0.8 |
//! | W    | 19300 | 4029 | 1.237 | 1.67 | 160 | EPP 2.2 GPa | 2.0 |
//!
//! ρ0, C0, S, G and the strength parameters of PMMA, SLG, Cu, Al (7075) and Mg (AZ31B)
//! are the study's Tables 2 and 3. What the study omits:
//! - Γ0 of Cu, Al-7075 and Mg AZ31B from Steinberg (LLNL UCRL-MA-106439, 1996); PMMA
//!   0.97 (LASL Shock Hugoniot Data, Marsh 1980, usual hydrocode value); W from Steinberg
//!   (ρ0, C0, S, Γ0, G, Y0 of the Steinberg–Guinan tungsten set).
//! - SLG: the study used a tabular EOS (Joshi et al. 2021). Below its HEL (~5 GPa) the
//!   glass is modelled here as an elastic solid with the study's G = 30.5 GPa and Y =
//!   6.1 GPa and a bulk modulus K ≈ 44 GPa, i.e. C0 = sqrt(K/ρ0) = 4212 m/s; the slope
//!   S = 1.0 and Γ0 = 1.0 are this crate's choice (glass is nearly linear in this range);
//!   `tests/solver.rs` checks that the solver reproduces `Us = 4212 + 1.0·up` for SLG.
//! - PMMA's C0 and S in Table 3 are its measured Hugoniot (Rauls 2020), i.e. the total
//!   normal stress, strength included. Taken as the hydrostat under Table 2's strength they
//!   count the shear stiffness twice (the wave in plain PMMA runs 8–13 % faster than
//!   `Us = 2600 + 1.5 up` at 0.9–2.5 GPa), so the study scenes in `synthetic/` override the
//!   matrix's hydrostat with C0 = 2100 m/s, S = 1.8, with which the strength model gives
//!   Table 3's Hugoniot within 1 % for up = 0.24–0.61 km/s (`tests/solver.rs`). The built-in
//!   `PMMA` keeps Table 3's values: they are exact in hydrodynamic mode.
//! - Spall (tensile cutoff) pressures are order-of-magnitude values (Kanel, Razorenov &
//!   Fortov, *Shock-Wave Phenomena and the Properties of Condensed Matter*, 2004); they only
//!   bound tension in release waves.

pub mod eos;
pub mod strength;

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

pub use eos::{EosKernel, MieGruneisen};
pub use strength::StrengthModel;

use crate::{Error, Result};

/// A fully specified material.
#[derive(Debug, Clone, PartialEq)]
pub struct Material {
    /// Name as used in the scene.
    pub name: String,
    /// Volumetric response.
    pub eos: MieGruneisen,
    /// Shear modulus G (Pa).
    pub shear_modulus_pa: f64,
    /// Flow-stress model.
    pub strength: StrengthModel,
    /// Tensile pressure cutoff (Pa, positive): the pressure never goes below `−spall_pa`.
    pub spall_pa: f64,
}

impl Material {
    /// Poisson's ratio from the bulk modulus `ρ0 C0²` and G.
    pub fn poisson_ratio(&self) -> f64 {
        let k = self.bulk_modulus_pa();
        let g = self.shear_modulus_pa;
        (3.0 * k - 2.0 * g) / (2.0 * (3.0 * k + g))
    }

    /// Bulk modulus at the reference state, `ρ0 C0²` (Pa).
    pub fn bulk_modulus_pa(&self) -> f64 {
        self.eos.rho0_kgpm3 * self.eos.c0_mps * self.eos.c0_mps
    }

    /// Longitudinal (elastic) sound speed at the reference state, `sqrt((K + 4G/3)/ρ0)`.
    pub fn longitudinal_speed_mps(&self) -> f64 {
        ((self.bulk_modulus_pa() + 4.0 / 3.0 * self.shear_modulus_pa) / self.eos.rho0_kgpm3).sqrt()
    }

    /// Reject unphysical parameters with a message naming the material.
    pub fn validate(&self) -> Result<()> {
        let n = &self.name;
        let e = &self.eos;
        let check = |ok: bool, field: &str, msg: &str| {
            if ok {
                Ok(())
            } else {
                Err(Error::invalid(
                    format!("material {n}: {field}"),
                    msg.to_string(),
                ))
            }
        };
        check(
            e.rho0_kgpm3 > 0.0 && e.rho0_kgpm3.is_finite(),
            "density_kgpm3",
            "must be > 0",
        )?;
        check(
            e.c0_mps > 0.0 && e.c0_mps.is_finite(),
            "c0_mps",
            "must be > 0",
        )?;
        check(e.s >= 0.0 && e.s.is_finite(), "s", "must be >= 0")?;
        check(
            e.gamma0 >= 0.0 && e.gamma0.is_finite(),
            "gruneisen",
            "must be >= 0",
        )?;
        check(e.b.is_finite(), "gruneisen_b", "must be finite")?;
        check(
            self.shear_modulus_pa >= 0.0 && self.shear_modulus_pa.is_finite(),
            "shear_modulus_pa",
            "must be >= 0",
        )?;
        check(
            self.spall_pa >= 0.0 && self.spall_pa.is_finite(),
            "spall_pa",
            "must be >= 0",
        )?;
        if !matches!(self.strength, StrengthModel::None) && self.shear_modulus_pa <= 0.0 {
            return Err(Error::invalid(
                format!("material {n}"),
                "a strength model needs shear_modulus_pa > 0",
            ));
        }
        self.strength.validate(n)
    }
}

/// A material entry of the scene's `[materials.NAME]` table: every field optional, laid
/// over the built-in material of that name (or, for a new name, all of
/// `density_kgpm3`, `c0_mps`, `s` are required).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MaterialSpec {
    /// Reference density (kg/m³).
    pub density_kgpm3: Option<f64>,
    /// Bulk sound speed C0 (m/s).
    pub c0_mps: Option<f64>,
    /// Hugoniot slope S.
    pub s: Option<f64>,
    /// Grüneisen Γ0 (default 1.0 for new materials).
    pub gruneisen: Option<f64>,
    /// Grüneisen volume correction b (default 0).
    pub gruneisen_b: Option<f64>,
    /// Shear modulus (Pa; default 0 for new materials).
    pub shear_modulus_pa: Option<f64>,
    /// Strength model (default `none` for new materials).
    pub strength: Option<StrengthModel>,
    /// Tensile cutoff pressure (Pa, positive; default 1 GPa for new materials).
    pub spall_pa: Option<f64>,
}

#[allow(clippy::too_many_arguments)]
fn mat(
    name: &str,
    rho: f64,
    c0: f64,
    s: f64,
    gamma0: f64,
    g_gpa: f64,
    strength: StrengthModel,
    spall_gpa: f64,
) -> Material {
    Material {
        name: name.to_string(),
        eos: MieGruneisen {
            rho0_kgpm3: rho,
            c0_mps: c0,
            s,
            gamma0,
            b: 0.0,
        },
        shear_modulus_pa: g_gpa * 1e9,
        strength,
        spall_pa: spall_gpa * 1e9,
    }
}

/// The built-in library (see the module docs for values and sources).
pub fn builtin(name: &str) -> Option<Material> {
    use StrengthModel::*;
    let m = match name {
        "PMMA" => mat(
            name,
            1186.0,
            2600.0,
            1.5,
            0.97,
            2.2,
            JohnsonCook {
                a_pa: 357e6,
                b_pa: 90e6,
                n: 0.40,
                c: 0.077,
                ref_rate_per_s: 1.0,
            },
            0.2,
        ),
        "SLG" => mat(
            name,
            2480.0,
            4212.0,
            1.0,
            1.0,
            30.5,
            CowperSymonds {
                a_pa: 6.1e9,
                b_pa: 0.0,
                n: 1.0,
                d: 500e3,
                p: 2.0,
                ref_rate_per_s: 1.0,
            },
            1.0,
        ),
        "Cu" => mat(
            name,
            8950.0,
            3933.0,
            1.52,
            2.02,
            47.7,
            CowperSymonds {
                a_pa: 250e6,
                b_pa: 100e6,
                n: 0.24,
                d: 500e3,
                p: 2.0,
                ref_rate_per_s: 1.0,
            },
            1.5,
        ),
        "Al" => mat(
            name,
            2804.0,
            5200.0,
            1.36,
            2.20,
            26.9,
            JohnsonCook {
                a_pa: 546e6,
                b_pa: 678e6,
                n: 0.71,
                c: 0.024,
                ref_rate_per_s: 1.0,
            },
            1.5,
        ),
        "Mg" => mat(
            name,
            1770.0,
            4520.0,
            1.242,
            1.54,
            17.0,
            JohnsonCook {
                a_pa: 225e6,
                b_pa: 168e6,
                n: 0.242,
                c: 0.013,
                ref_rate_per_s: 0.001,
            },
            0.8,
        ),
        "W" => mat(
            name,
            19300.0,
            4029.0,
            1.237,
            1.67,
            160.0,
            ElasticPerfectlyPlastic { yield_pa: 2.2e9 },
            2.0,
        ),
        _ => return Option::None,
    };
    Some(m)
}

/// Names of the built-in materials.
pub const BUILTIN_NAMES: [&str; 6] = ["PMMA", "SLG", "Cu", "Al", "Mg", "W"];

/// Resolve a material by name: the built-in entry with the scene's overrides laid over
/// it, or a new material defined entirely in the scene. The result is validated.
pub fn resolve(name: &str, overrides: &BTreeMap<String, MaterialSpec>) -> Result<Material> {
    let spec = overrides.get(name);
    let mut m = match (builtin(name), spec) {
        (Some(m), _) => m,
        (None, Some(s)) => {
            let need = |v: Option<f64>, f: &str| {
                v.ok_or_else(|| {
                    Error::invalid(
                        format!("material {name}"),
                        format!(
                            "not built in ({}), so `{f}` is required",
                            BUILTIN_NAMES.join(", ")
                        ),
                    )
                })
            };
            Material {
                name: name.to_string(),
                eos: MieGruneisen {
                    rho0_kgpm3: need(s.density_kgpm3, "density_kgpm3")?,
                    c0_mps: need(s.c0_mps, "c0_mps")?,
                    s: need(s.s, "s")?,
                    gamma0: 1.0,
                    b: 0.0,
                },
                shear_modulus_pa: 0.0,
                strength: StrengthModel::None,
                spall_pa: 1e9,
            }
        }
        (None, None) => {
            return Err(Error::invalid(
                format!("material {name}"),
                format!(
                    "unknown; built-in materials are {}, or define it under [materials.{name}]",
                    BUILTIN_NAMES.join(", ")
                ),
            ))
        }
    };
    if let Some(s) = spec {
        if let Some(v) = s.density_kgpm3 {
            m.eos.rho0_kgpm3 = v;
        }
        if let Some(v) = s.c0_mps {
            m.eos.c0_mps = v;
        }
        if let Some(v) = s.s {
            m.eos.s = v;
        }
        if let Some(v) = s.gruneisen {
            m.eos.gamma0 = v;
        }
        if let Some(v) = s.gruneisen_b {
            m.eos.b = v;
        }
        if let Some(v) = s.shear_modulus_pa {
            m.shear_modulus_pa = v;
        }
        if let Some(v) = s.strength {
            m.strength = v;
        }
        if let Some(v) = s.spall_pa {
            m.spall_pa = v;
        }
    }
    m.validate()?;
    Ok(m)
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn builtins_are_valid() {
        for n in BUILTIN_NAMES {
            builtin(n).unwrap().validate().unwrap();
        }
    }

    #[test]
    fn override_and_rejection() {
        let mut o = BTreeMap::new();
        o.insert(
            "PMMA".to_string(),
            MaterialSpec {
                c0_mps: Some(-1.0),
                ..Default::default()
            },
        );
        let err = resolve("PMMA", &o).unwrap_err().to_string();
        assert!(err.contains("c0_mps"), "{err}");
        assert!(resolve("Unobtainium", &BTreeMap::new()).is_err());
    }
}
