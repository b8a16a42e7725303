//! Dot-grid calibration targets (`calib/targets/*.toml`).
//!
//! A target is a planar `rows × cols` grid of circular dots at pitch `spacing` (metres).
//! Target frame: origin at dot (row 0, col 0), x along the columns, y along the rows,
//! z = 0 on the plane; dot `(r, c)` is at `(c · spacing, r · spacing, 0)`. Dots are numbered
//! row-major, `index = r · cols + c`.
//!
//! Optional marker dots (larger, of `marker_diameter`) at listed `[row, col]` positions fix
//! the orientation: a square grid has eight symmetries (four rotations, each with or without
//! a mirror), a rectangular one four, and [`Target::validate`] checks that the markers are
//! invariant under none but the identity — then every camera numbers the dots the same way,
//! whatever the in-plane rotation or handedness (mirror) of its image.
//!
//! **Hollow-marker form** (`marker_style = "hollow"`, the Vic-3D / DICe convention): a grid
//! of equal dots, larger than any view, with three hollow ("donut") markers forming an L.
//! The corner of the L is the origin marker; the +x marker sits `x_marker_offset` pitches
//! from it along +x, the +y marker `y_marker_offset` pitches along +y. Dot `(i, j)` is at
//! `(i · spacing, j · spacing, 0)`, with `i, j` counted from the origin marker (negative on
//! the other side). `rows`/`cols` are optional (informational) for this form: each view
//! numbers the dots it sees from the markers.

use std::path::Path;

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// A dot-grid target definition, as read from TOML.
/// How the target's orientation markers look.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum MarkerStyle {
    /// Larger filled dots at `markers` positions of a whole `rows × cols` grid.
    #[default]
    Filled,
    /// Three hollow (ring) markers forming an L; the grid may run off every view.
    Hollow,
}

/// A dot-grid target definition, as read from TOML.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Target {
    /// Number of dot rows (optional for the hollow form: 0 = not given).
    #[serde(default)]
    pub rows: usize,
    /// Number of dot columns (optional for the hollow form: 0 = not given).
    #[serde(default)]
    pub cols: usize,
    /// Marker style: `"filled"` (default) or `"hollow"`.
    #[serde(default)]
    pub marker_style: MarkerStyle,
    /// Hollow form: grid pitches from the origin marker to the +x marker.
    #[serde(default)]
    pub x_marker_offset: Option<i64>,
    /// Hollow form: grid pitches from the origin marker to the +y marker.
    #[serde(default)]
    pub y_marker_offset: Option<i64>,
    /// Hollow form: diameter of the hole of a hollow marker, metres (key
    /// `marker_hole_diameter` or `marker_hole_diameter_m`; default half the marker's outer
    /// diameter). Only the renderer uses it; detection finds the hole by itself.
    #[serde(default, alias = "marker_hole_diameter_m")]
    pub marker_hole_diameter: Option<f64>,
    /// Dot pitch, metres (key `spacing`, or `spacing_m`).
    #[serde(alias = "spacing_m")]
    pub spacing: f64,
    /// Dot diameter, metres (key `dot_diameter`, or `dot_diameter_m`).
    #[serde(alias = "dot_diameter_m")]
    pub dot_diameter: f64,
    /// Dark dots on a bright background (`true`) or bright dots on a dark one.
    pub dark_dots: bool,
    /// Diameter of the marker dots, metres (required when `markers` is not empty; key
    /// `marker_diameter`, or `marker_diameter_m`). Hollow form: the rings' outer diameter,
    /// optional (default `dot_diameter`).
    #[serde(default, alias = "marker_diameter_m")]
    pub marker_diameter: Option<f64>,
    /// Marker dot positions, `[row, col]`.
    #[serde(default)]
    pub markers: Vec<[usize; 2]>,
}

/// Largest `rows` or `cols` of a target.
pub const MAX_DOTS_PER_SIDE: usize = 1_000;

impl Target {
    /// Read and validate a target file.
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        Self::parse(&text, path)
    }

    /// Parse and validate target TOML text; `path` names the source in error messages.
    pub fn parse(text: &str, path: &Path) -> Result<Self> {
        let t: Target = toml::from_str(text)
            .map_err(|e| Error::format(path, format!("not a dot-grid target: {e}")))?;
        t.validate().map_err(|e| e.in_file(path))?;
        // A printed target's pitch and dots lie between 10 µm and 100 mm: a value outside is
        // a unit slip (a pitch of 2 "m" meant as 2 mm would scale every length by 1000).
        for (name, v) in [("spacing", t.spacing), ("dot_diameter", t.dot_diameter)] {
            crate::guards::Range {
                name,
                unit: "m",
                min: 1e-5,
                max: 0.1,
                range_text: "10 µm – 100 mm",
                slips: &[(1e-3, "mm"), (1e-6, "µm")],
            }
            .check(v)
            .map_err(|m| Error::format(path, m))?;
        }
        Ok(t)
    }

    /// Whether this is the hollow-marker form.
    pub fn is_hollow(&self) -> bool {
        self.marker_style == MarkerStyle::Hollow
    }

    /// Hollow form: `(x_marker_offset, y_marker_offset)` (0 for the filled form).
    pub fn marker_offsets(&self) -> (i64, i64) {
        (
            self.x_marker_offset.unwrap_or(0),
            self.y_marker_offset.unwrap_or(0),
        )
    }

    /// Hollow form: outer and hole diameters of the markers, metres.
    pub fn hollow_marker_diameters(&self) -> (f64, f64) {
        let outer = self.marker_diameter.unwrap_or(self.dot_diameter);
        (outer, self.marker_hole_diameter.unwrap_or(0.5 * outer))
    }

    /// The spacing and the dot diameter (both marker styles).
    fn validate_pitch(&self) -> Result<()> {
        if !(self.spacing > 0.0 && self.spacing.is_finite()) {
            return Err(Error::invalid("target.spacing", "must be > 0 (metres)"));
        }
        if !(self.dot_diameter > 0.0 && self.dot_diameter < self.spacing) {
            return Err(Error::invalid(
                "target.dot_diameter",
                "must be > 0 and smaller than the spacing (metres)",
            ));
        }
        Ok(())
    }

    fn validate_hollow(&self) -> Result<()> {
        self.validate_pitch()?;
        let (Some(xo), Some(yo)) = (self.x_marker_offset, self.y_marker_offset) else {
            return Err(Error::invalid(
                "target",
                "marker_style = \"hollow\" needs x_marker_offset and y_marker_offset (grid \
                 pitches from the origin marker to the +x and the +y marker)",
            ));
        };
        if xo < 1 || yo < 1 || xo == yo {
            return Err(Error::invalid(
                "target.x_marker_offset",
                format!(
                    "x_marker_offset = {xo}, y_marker_offset = {yo}: both must be at least 1 and \
                     differ (equal offsets leave x and y indistinguishable)"
                ),
            ));
        }
        if !self.markers.is_empty() {
            return Err(Error::invalid(
                "target.markers",
                "not used by marker_style = \"hollow\" (the markers are found from their holes)",
            ));
        }
        let (outer, hole) = self.hollow_marker_diameters();
        if !(outer > 0.0 && outer < self.spacing && hole > 0.0 && hole < 0.9 * outer) {
            return Err(Error::invalid(
                "target.marker_hole_diameter",
                "the marker's outer diameter must be below the spacing and its hole between 0 and \
                 90 % of the outer diameter",
            ));
        }
        if (self.rows != 0 || self.cols != 0)
            && ((self.cols as i64) <= xo || (self.rows as i64) <= yo)
        {
            return Err(Error::invalid(
                "target",
                "rows/cols are smaller than the marker offsets (rows and cols count dots)",
            ));
        }
        Ok(())
    }

    /// Check sizes, units and that the markers (if any) fix the orientation uniquely.
    pub fn validate(&self) -> Result<()> {
        if self.is_hollow() {
            return self.validate_hollow();
        }
        if self.x_marker_offset.is_some() || self.y_marker_offset.is_some() {
            return Err(Error::invalid(
                "target.x_marker_offset",
                "marker offsets need marker_style = \"hollow\"",
            ));
        }
        if self.rows < 3 || self.cols < 3 {
            return Err(Error::invalid("target", "rows and cols must be at least 3"));
        }
        // A printed grid has tens to hundreds of dots a side; beyond this the dot list
        // (rows × cols) would overflow or not fit in memory.
        if self.rows > MAX_DOTS_PER_SIDE || self.cols > MAX_DOTS_PER_SIDE {
            return Err(Error::invalid(
                "target",
                format!(
                    "rows = {}, cols = {}: at most {MAX_DOTS_PER_SIDE} dots a side",
                    self.rows, self.cols
                ),
            ));
        }
        self.validate_pitch()?;
        if !self.markers.is_empty() {
            let Some(md) = self.marker_diameter else {
                return Err(Error::invalid(
                    "target.marker_diameter",
                    "markers are listed but marker_diameter is missing",
                ));
            };
            if !(md > self.dot_diameter * 1.15 && md < self.spacing) {
                return Err(Error::invalid(
                    "target.marker_diameter",
                    "must be at least 15% larger than dot_diameter and smaller than the spacing",
                ));
            }
            for m in &self.markers {
                if m[0] >= self.rows || m[1] >= self.cols {
                    return Err(Error::invalid(
                        "target.markers",
                        format!("[{}, {}] is outside the grid", m[0], m[1]),
                    ));
                }
            }
            let set = self.marker_set();
            for s in self.symmetries().iter().skip(1) {
                let mapped: Vec<bool> = (0..self.len()).map(|i| set[s[i]]).collect();
                if mapped == set {
                    return Err(Error::invalid(
                        "target.markers",
                        "the marker pattern is symmetric: it does not fix the grid's orientation \
                         (place the markers asymmetrically, e.g. [[3,3],[3,5],[6,3]])",
                    ));
                }
            }
        }
        Ok(())
    }

    /// Number of dots.
    pub fn len(&self) -> usize {
        self.rows * self.cols
    }

    /// Whether the grid is empty (never, for a validated target).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Dot centres in the target frame, metres, row-major.
    pub fn points(&self) -> Vec<Vector3<f64>> {
        (0..self.rows)
            .flat_map(|r| {
                (0..self.cols).map(move |c| {
                    Vector3::new(c as f64 * self.spacing, r as f64 * self.spacing, 0.0)
                })
            })
            .collect()
    }

    /// `true` for each dot (row-major) that is a marker.
    pub fn marker_set(&self) -> Vec<bool> {
        let mut s = vec![false; self.len()];
        for m in &self.markers {
            s[m[0] * self.cols + m[1]] = true;
        }
        s
    }

    /// Diameter of dot `index` (row-major), metres.
    pub fn diameter_of(&self, index: usize) -> f64 {
        let r = index / self.cols;
        let c = index % self.cols;
        if self.markers.iter().any(|m| m[0] == r && m[1] == c) {
            self.marker_diameter.unwrap_or(self.dot_diameter)
        } else {
            self.dot_diameter
        }
    }

    /// The grid's symmetries as index permutations `perm[i]` (row-major); the identity first.
    /// Each maps dot `i` to the dot that takes its place after the symmetry.
    pub fn symmetries(&self) -> Vec<Vec<usize>> {
        let (rows, cols) = (self.rows, self.cols);
        let mut out = Vec::new();
        // (transpose?, flip rows?, flip cols?) — transposes only for square grids.
        let transposes: &[bool] = if rows == cols {
            &[false, true]
        } else {
            &[false]
        };
        for &tr in transposes {
            for &fr in &[false, true] {
                for &fc in &[false, true] {
                    let perm = (0..rows * cols)
                        .map(|i| {
                            let (mut r, mut c) = (i / cols, i % cols);
                            if tr {
                                std::mem::swap(&mut r, &mut c);
                            }
                            if fr {
                                r = rows - 1 - r;
                            }
                            if fc {
                                c = cols - 1 - c;
                            }
                            r * cols + c
                        })
                        .collect();
                    out.push(perm);
                }
            }
        }
        out
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn shipped_target_loads() {
        let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("calib/targets/grid-9x9-2mm.toml");
        let t = Target::load(&p).unwrap();
        assert_eq!((t.rows, t.cols), (9, 9));
        assert_eq!(t.spacing, 0.002);
        assert_eq!(t.dot_diameter, 0.001);
        assert!(t.dark_dots);
        assert_eq!(t.points()[10], Vector3::new(0.002, 0.002, 0.0));
    }

    #[test]
    fn symmetric_markers_are_rejected() {
        let mut t = Target {
            rows: 9,
            cols: 9,
            spacing: 0.002,
            dot_diameter: 0.001,
            dark_dots: true,
            marker_diameter: Some(0.0014),
            markers: vec![[3, 3], [3, 5], [5, 3]],
            ..Default::default()
        };
        assert!(t.validate().is_err(), "symmetric about the diagonal");
        t.markers = vec![[3, 3], [3, 5], [6, 3]];
        t.validate().unwrap();
        assert_eq!(t.symmetries().len(), 8);
    }

    #[test]
    fn hollow_target_loads_and_is_checked() {
        let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("calib/targets/hollow-7mm.toml");
        let t = Target::load(&p).unwrap();
        assert!(t.is_hollow());
        assert_eq!(t.marker_offsets(), (9, 5));
        assert_eq!(t.spacing, 0.007);
        assert_eq!(t.hollow_marker_diameters(), (0.0035, 0.00175));
        let text = "marker_style = \"hollow\"\nspacing = 0.002\ndot_diameter = 0.001\n\
                    dark_dots = true\nx_marker_offset = 4\ny_marker_offset = 4\n";
        let t: Target = toml::from_str(text).unwrap();
        assert!(
            t.validate().is_err(),
            "equal offsets leave x and y indistinguishable"
        );
        let t: Target = toml::from_str(&text.replace("y_marker_offset = 4", "")).unwrap();
        assert!(t.validate().is_err(), "an offset is missing");
    }
}
