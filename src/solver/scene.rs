//! The scene file (TOML) shared by `shockdic simulate` and the synthetic renderer.
//!
//! ```toml
//! [impact]
//! flyer = "Al"                 # material name (built-in or [materials.NAME])
//! flyer_thickness_m = 9.806e-3
//! velocity_mps = 499.2
//!
//! [target]
//! material = "PMMA"
//! thickness_m = 6.89e-3
//! width_m = 4e-3
//!
//! [target.inclusions]          # optional; without it the target is homogeneous
//! material = "SLG"
//! diameter_m = 1e-3
//! volume_fraction = 0.23
//! seed = 1
//! min_gap_m = 0.0              # optional
//!
//! [solver]                     # every key optional
//! cell_m = 20e-6
//! end_time_s = 4e-6            # default: 1.5 × the time the target's C0 needs to cross it
//! cfl = 0.6                    # (0, 1]; larger is refused
//! strength = true              # false: hydrodynamic mode (no deviatoric stress)
//! output_interval_s = 5e-9     # free-surface output interval
//! snapshot_times_s = [2e-6]
//! lateral_boundary = "periodic"  # or "symmetric"
//! threads = 0                  # 0: all cores
//!
//! [materials.PMMA]             # optional overrides or new materials
//! gruneisen = 1.0
//! ```
//!
//! Unknown keys in these sections are rejected. The renderer's sections `[cameras]`,
//! `[speckle]`, `[frames]`, `[calibration]` and `[motion]` are accepted and kept opaque;
//! any other top-level key is an error.

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Serialize};

use super::material::MaterialSpec;
use crate::{Error, Result};

/// Fewest zones across the flyer or the target that [`Scene::validate`] accepts.
pub const MIN_PLATE_ZONES: f64 = 2.0;

/// A whole scene file.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    /// The flyer.
    pub impact: ImpactSection,
    /// The target (and its inclusions).
    pub target: TargetSection,
    /// Numerical settings.
    #[serde(default)]
    pub solver: SolverSection,
    /// Material overrides and new materials, by name.
    #[serde(default)]
    pub materials: BTreeMap<String, MaterialSpec>,
    /// Renderer section, opaque to the solver.
    pub cameras: Option<toml::Value>,
    /// Renderer section, opaque to the solver.
    pub speckle: Option<toml::Value>,
    /// Renderer section, opaque to the solver.
    pub frames: Option<toml::Value>,
    /// Renderer section, opaque to the solver.
    pub calibration: Option<toml::Value>,
    /// Renderer section, opaque to the solver.
    pub motion: Option<toml::Value>,
}

/// `[impact]`: the flyer plate, moving in +y into the target at rest.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImpactSection {
    /// Flyer material name.
    pub flyer: String,
    /// Flyer thickness (m).
    pub flyer_thickness_m: f64,
    /// Impact velocity (m/s).
    pub velocity_mps: f64,
}

/// `[target]`: the sample; its rear face (y = thickness) is the free surface.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TargetSection {
    /// Matrix material name.
    pub material: String,
    /// Thickness along the impact direction (m).
    pub thickness_m: f64,
    /// Lateral width of the simulated strip (m).
    pub width_m: f64,
    /// Optional circular inclusions.
    pub inclusions: Option<InclusionsSection>,
}

/// `[target.inclusions]`: random non-overlapping circles.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InclusionsSection {
    /// Inclusion material name.
    pub material: String,
    /// Circle diameter (m).
    pub diameter_m: f64,
    /// Target area (volume) fraction in (0, 0.5].
    pub volume_fraction: f64,
    /// Random seed of the placement.
    pub seed: u64,
    /// Minimum gap between circle edges (m).
    #[serde(default)]
    pub min_gap_m: f64,
}

/// Lateral boundary condition of the strip.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum LateralBoundary {
    /// Left and right edges are the same nodes (no edge release).
    #[default]
    Periodic,
    /// Mirror planes: zero lateral velocity on both edges.
    Symmetric,
}

/// `[solver]`: numerical settings.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SolverSection {
    /// Zone size (m), square zones.
    pub cell_m: f64,
    /// End time (m); `None` uses 1.5 × target thickness / C0 of the target matrix.
    pub end_time_s: Option<f64>,
    /// Courant number in (0, 1].
    pub cfl: f64,
    /// Deviatoric strength on (false: hydrodynamic mode).
    pub strength: bool,
    /// Free-surface output interval (s).
    pub output_interval_s: f64,
    /// Times of field snapshots (s).
    pub snapshot_times_s: Vec<f64>,
    /// Lateral boundary condition.
    pub lateral_boundary: LateralBoundary,
    /// Worker threads (0: all cores). Results do not depend on it.
    pub threads: usize,
    /// Quadratic artificial-viscosity coefficient (von Neumann–Richtmyer).
    pub viscosity_quadratic: f64,
    /// Linear artificial-viscosity coefficient (Landshoff).
    pub viscosity_linear: f64,
    /// Flanagan–Belytschko viscous hourglass coefficient.
    pub hourglass: f64,
    /// Run the full 2-D mesh even when the target is homogeneous (otherwise a
    /// one-zone-wide periodic column is used, which is exact for planar impact).
    pub force_2d: bool,
}

impl Default for SolverSection {
    fn default() -> Self {
        SolverSection {
            cell_m: 20e-6,
            end_time_s: None,
            cfl: 0.6,
            strength: true,
            output_interval_s: 5e-9,
            snapshot_times_s: Vec::new(),
            lateral_boundary: LateralBoundary::Periodic,
            threads: 0,
            viscosity_quadratic: 1.5,
            viscosity_linear: 0.1,
            hourglass: 0.1,
            force_2d: false,
        }
    }
}

fn positive(v: f64, what: &str) -> Result<()> {
    if v > 0.0 && v.is_finite() {
        Ok(())
    } else {
        Err(Error::invalid(
            what,
            format!("must be a finite number > 0, got {v}"),
        ))
    }
}

impl Scene {
    /// Parse a scene from TOML text.
    pub fn from_toml_str(text: &str) -> Result<Scene> {
        let scene: Scene =
            toml::from_str(text).map_err(|e| Error::invalid("scene", e.to_string()))?;
        scene.validate()?;
        Ok(scene)
    }

    /// Read and validate a scene file; errors name the file.
    pub fn load(path: &Path) -> Result<Scene> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        let scene: Scene = toml::from_str(&text).map_err(|e| Error::format(path, e.to_string()))?;
        scene.validate().map_err(|e| e.in_file(path))?;
        Ok(scene)
    }

    /// Check ranges (materials are checked when resolved, see [`super::material::resolve`]).
    pub fn validate(&self) -> Result<()> {
        positive(self.impact.flyer_thickness_m, "impact.flyer_thickness_m")?;
        if !(self.impact.velocity_mps.is_finite() && self.impact.velocity_mps >= 0.0) {
            return Err(Error::invalid(
                "impact.velocity_mps",
                "must be finite and >= 0",
            ));
        }
        positive(self.target.thickness_m, "target.thickness_m")?;
        positive(self.target.width_m, "target.width_m")?;
        let s = &self.solver;
        positive(s.cell_m, "solver.cell_m")?;
        if let Some(t) = s.end_time_s {
            positive(t, "solver.end_time_s")?;
        }
        if !(s.cfl > 0.0 && s.cfl <= 1.0) {
            return Err(Error::invalid(
                "solver.cfl",
                format!("{} is outside (0, 1]: an explicit step above the Courant limit is unstable; use e.g. 0.6", s.cfl),
            ));
        }
        positive(s.output_interval_s, "solver.output_interval_s")?;
        for &t in &s.snapshot_times_s {
            if !(t.is_finite() && t >= 0.0) {
                return Err(Error::invalid(
                    "solver.snapshot_times_s",
                    format!("{t} is not a time >= 0"),
                ));
            }
        }
        for (v, n) in [
            (s.viscosity_quadratic, "solver.viscosity_quadratic"),
            (s.viscosity_linear, "solver.viscosity_linear"),
            (s.hourglass, "solver.hourglass"),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(Error::invalid(n, "must be finite and >= 0"));
            }
        }
        // A plate of fewer than two zones cannot carry a pulse (the viscosity spreads a
        // front over 2–3 zones) and rounding it to whole zones changes its thickness by
        // up to a third: its free-surface record would be silently wrong.
        for (l, n) in [
            (self.impact.flyer_thickness_m, "impact.flyer_thickness_m"),
            (self.target.thickness_m, "target.thickness_m"),
        ] {
            let zones = l / s.cell_m;
            if zones < MIN_PLATE_ZONES {
                return Err(Error::invalid(
                    n,
                    format!(
                        "{l} m is {zones:.2} zones of solver.cell_m = {} m: a plate needs at least {MIN_PLATE_ZONES} zones; use solver.cell_m <= {} m",
                        s.cell_m,
                        l / MIN_PLATE_ZONES
                    ),
                ));
            }
        }
        if let Some(inc) = &self.target.inclusions {
            positive(inc.diameter_m, "target.inclusions.diameter_m")?;
            if !(inc.volume_fraction >= 0.0 && inc.volume_fraction <= 0.5) {
                return Err(Error::invalid(
                    "target.inclusions.volume_fraction",
                    "must be in [0, 0.5] (random sequential addition jams near 0.55)",
                ));
            }
            if !(inc.min_gap_m.is_finite() && inc.min_gap_m >= 0.0) {
                return Err(Error::invalid(
                    "target.inclusions.min_gap_m",
                    "must be >= 0",
                ));
            }
            if inc.diameter_m + inc.min_gap_m > self.target.width_m {
                return Err(Error::invalid(
                    "target.inclusions.diameter_m",
                    "diameter plus gap exceeds the target width",
                ));
            }
        }
        Ok(())
    }

    /// The end time to simulate (explicit or the default rule).
    pub fn end_time_s(&self, target_c0_mps: f64) -> f64 {
        self.solver
            .end_time_s
            .unwrap_or(1.5 * self.target.thickness_m / target_c0_mps)
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    const MIN: &str = r#"
[impact]
flyer = "Cu"
flyer_thickness_m = 2e-3
velocity_mps = 700.0
[target]
material = "PMMA"
thickness_m = 4e-3
width_m = 1e-3
"#;

    #[test]
    fn minimal_scene_parses_with_defaults() {
        let s = Scene::from_toml_str(MIN).unwrap();
        assert_eq!(s.solver.cfl, 0.6);
        assert!(s.target.inclusions.is_none());
    }

    #[test]
    fn renderer_sections_are_accepted_others_rejected() {
        let ok = format!(
            "{MIN}\n[cameras]\nfoo = 1\n[speckle]\nx = 2\n[motion]\n[frames]\n[calibration]\n"
        );
        assert!(Scene::from_toml_str(&ok).is_ok());
        let bad = format!("{MIN}\n[camera]\nfoo = 1\n");
        let e = Scene::from_toml_str(&bad).unwrap_err().to_string();
        assert!(e.contains("camera"), "{e}");
        let bad2 = MIN.replace("velocity_mps", "velocity_mps_typo = 1.0\nvelocity_mps");
        assert!(Scene::from_toml_str(&bad2).is_err());
    }

    #[test]
    fn cfl_above_one_is_refused() {
        let s = format!("{MIN}\n[solver]\ncfl = 1.5\n");
        let e = Scene::from_toml_str(&s).unwrap_err().to_string();
        assert!(e.contains("cfl"), "{e}");
    }
}
