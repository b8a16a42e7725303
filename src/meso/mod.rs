//! Mesoscale statistics of a velocity field: histograms of the normal velocity, point traces
//! and arrival-time spread, transverse-velocity statistics (the reference study's sections
//! 3.3–3.4, Figures 5–8).
//!
//! Everything here works on a plain [`Fields`] value — measured (a `process` results bundle)
//! or simulated (the solver's free surface) alike, so that both are reduced the same way. No
//! file formats and no plotting: `report` reads the files and draws the figures.

use crate::error::{Error, Result};

/// Velocity fields on a set of material points, `[frame][point]` row-major.
///
/// Points are either a grid of `ny × nx` (a `process` bundle, row `j`, column `i` at
/// `j·nx + i`) or a line (`ny = 1`: the solver's free surface). A value is NaN where the point
/// was not measured in that frame (`valid` is false there).
#[derive(Debug, Clone, PartialEq)]
pub struct Fields {
    /// Frame times, s (strictly increasing).
    pub t_s: Vec<f64>,
    /// Rows and points per row of the point set: `[ny, nx]`.
    pub grid: [usize; 2],
    /// Reference position of each point along specimen x, m (NaN where not reconstructed).
    pub x_m: Vec<f64>,
    /// Reference position of each point along specimen y, m (0 on a line).
    pub y_m: Vec<f64>,
    /// Normal velocity Vz, m/s, `[frame][point]`.
    pub vz_mps: Vec<f64>,
    /// Non-locally filtered Vz, m/s, when the input has it.
    pub vz_filtered_mps: Option<Vec<f64>>,
    /// In-plane velocity along x, m/s (the transverse velocity of a 2-D line), when present.
    pub vx_mps: Option<Vec<f64>>,
    /// In-plane velocity along y, m/s, when present (absent on a line).
    pub vy_mps: Option<Vec<f64>>,
    /// Whether the point is measured in the frame, `[frame][point]`.
    pub valid: Vec<bool>,
}

impl Fields {
    /// Number of frames.
    pub fn frames(&self) -> usize {
        self.t_s.len()
    }

    /// Number of points (`ny · nx`).
    pub fn points(&self) -> usize {
        self.grid[0] * self.grid[1]
    }

    /// Whether the points form a single line (a 2-D simulation's free surface).
    pub fn is_line(&self) -> bool {
        self.grid[0] == 1
    }

    /// Check shapes, times and that NaN appears only where `valid` is false.
    pub fn validate(&self) -> Result<()> {
        let nt = self.frames();
        let np = self.points();
        if nt < 2 || np == 0 {
            return Err(Error::invalid(
                "fields",
                format!("{nt} frames of {np} points: need at least 2 frames and 1 point"),
            ));
        }
        for w in self.t_s.windows(2) {
            if w[1].partial_cmp(&w[0]) != Some(std::cmp::Ordering::Greater) {
                return Err(Error::invalid(
                    "fields",
                    format!("frame times must increase: {} then {}", w[0], w[1]),
                ));
            }
        }
        if self.x_m.len() != np || self.y_m.len() != np {
            return Err(Error::invalid(
                "fields",
                format!(
                    "{} x and {} y positions for {np} points",
                    self.x_m.len(),
                    self.y_m.len()
                ),
            ));
        }
        let check = |name: &str, v: &[f64]| -> Result<()> {
            if v.len() != nt * np {
                return Err(Error::invalid(
                    "fields",
                    format!("{name} has {} values, expected {nt} × {np}", v.len()),
                ));
            }
            Ok(())
        };
        check("Vz", &self.vz_mps)?;
        if self.valid.len() != nt * np {
            return Err(Error::invalid(
                "fields",
                format!("valid has {} flags, expected {nt} × {np}", self.valid.len()),
            ));
        }
        for (name, f) in [
            ("Vz_filtered", &self.vz_filtered_mps),
            ("Vx", &self.vx_mps),
            ("Vy", &self.vy_mps),
        ] {
            if let Some(v) = f {
                check(name, v)?;
            }
        }
        if let Some(k) = (0..nt * np).find(|&k| self.valid[k] && !self.vz_mps[k].is_finite()) {
            return Err(Error::invalid(
                "fields",
                format!(
                    "Vz is {} at frame {}, point {} although the point is marked valid",
                    self.vz_mps[k],
                    k / np,
                    k % np
                ),
            ));
        }
        Ok(())
    }
}
