//! Mesoscale statistics of a velocity field: histograms of the normal velocity, point traces
//! and arrival-time spread, transverse-velocity statistics (the reference study's sections
//! 3.3–3.4, Figures 5–8).
//!
//! Everything here works on a plain [`Fields`] value — measured (a `process` results bundle)
//! or simulated (the solver's free surface) alike, so that both are reduced the same way. No
//! file formats and no plotting: `report` reads the files and draws the figures.
//!
//! [`analyze`] runs it all and returns [`MesoStats`], whose field names are the keys of
//! `stats.json`:
//!
//! - [`times`](mod@times): the instants the fields are cut at (30 %, 70 %, 95 % of the plateau on the
//!   macroscale profile's rise, the middle of its plateau), or the user's;
//! - [`histogram`](mod@histogram): `Vz / ⟨Vz⟩` histograms and moments at those instants (Figure 5) and the
//!   normalised spread at every frame;
//! - [`traces`](mod@traces): every point's own rise (Figure 6): arrival-time spread, shock trains,
//!   overshoot, and a reproducible sample of points for the figure of traces;
//! - [`transverse`](mod@transverse): `T = √(Vx² + Vy²)` maps, centre-line ripple, and the peak and relaxation
//!   of mean-T with its noise floor (Figures 7–8).
//!
//! Big per-point arrays (maps, traces) travel in the result structs for the figures but are
//! not serialised.

pub mod histogram;
mod stats;
pub mod times;
pub mod traces;
pub mod transverse;

pub use histogram::{
    frame_histogram, heterogeneity, histogram, Bins, Heterogeneity, HistogramStats, VelocityField,
};
pub use times::{check_times, nearest_frame, times_of_interest, TimeOfInterest};
pub use traces::{
    point_traces, MultiFront, Overshoot, PointCounts, PointMaps, PointSample, PointStatus,
    PointTraces, TimeSpread,
};
pub use transverse::{transverse, TransverseStats};

use serde::Serialize;

use crate::error::{Error, Result};
use crate::metrics::{MetricsConfig, PlateauConfig, ShockMetrics};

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

/// Settings of [`analyze`].
#[derive(Debug, Clone, PartialEq)]
pub struct MesoConfig {
    /// Times to cut the fields at, s (within the record); `None`: the times of interest of the
    /// macroscale profile ([`times_of_interest`]).
    pub times_s: Option<Vec<f64>>,
    /// Points in the sample for the figure of traces (at least 1).
    pub points: usize,
    /// Seed of that sample.
    pub seed: u64,
    /// Histogram bins.
    pub bins: Bins,
    /// Take the point traces (and overshoot) on the filtered `Vz` when the fields have it, as
    /// the study does (its mesoscale fields are non-locally filtered); the raw `Vz` otherwise.
    pub traces_on_filtered: bool,
    /// A point enters the traces when valid in at least this fraction of the frames.
    pub min_valid_fraction: f64,
    /// Overshoot threshold, as a fraction of the macroscale plateau (0.1 = 10 %).
    pub overshoot_threshold: f64,
    /// Running-mean window of the transverse ripple, m.
    pub ripple_window_m: f64,
    /// Plateau search of every point's record.
    pub plateau: PlateauConfig,
    /// Worker threads (0: rayon's global pool).
    pub threads: usize,
}

impl Default for MesoConfig {
    fn default() -> Self {
        MesoConfig {
            times_s: None,
            points: 100,
            seed: 0,
            bins: Bins::default(),
            traces_on_filtered: true,
            min_valid_fraction: 0.9,
            overshoot_threshold: 0.1,
            ripple_window_m: 2e-3,
            plateau: PlateauConfig::default(),
            threads: 0,
        }
    }
}

impl MesoConfig {
    /// Check the settings (the times against the record are checked by [`analyze`]).
    pub fn validate(&self) -> Result<()> {
        if self.points == 0 {
            return Err(Error::invalid(
                "points",
                "0 points asked for the figure of traces: ask for at least 1 (default 100)",
            ));
        }
        if let Some(t) = &self.times_s {
            if t.is_empty() || t.iter().any(|x| !x.is_finite()) {
                return Err(Error::invalid(
                    "times",
                    format!("{t:?}: give at least one finite time, in s"),
                ));
            }
        }
        self.bins.validate()?;
        if !(self.min_valid_fraction > 0.0 && self.min_valid_fraction <= 1.0) {
            return Err(Error::invalid(
                "min_valid_fraction",
                format!("{}: need a fraction in (0, 1]", self.min_valid_fraction),
            ));
        }
        if !(self.overshoot_threshold.is_finite() && self.overshoot_threshold > 0.0) {
            return Err(Error::invalid(
                "overshoot_threshold",
                format!(
                    "{}: need a positive fraction of the plateau (0.1 = 10 %)",
                    self.overshoot_threshold
                ),
            ));
        }
        if !(self.ripple_window_m.is_finite() && self.ripple_window_m > 0.0) {
            return Err(Error::invalid(
                "ripple_window_m",
                format!("{} m: need a positive length", self.ripple_window_m),
            ));
        }
        MetricsConfig {
            plateau: self.plateau.clone(),
            ..MetricsConfig::new(1.0, 1.0)
        }
        .validate()
    }
}

/// A histogram that was not computed, and why.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SkippedHistogram {
    /// Frame time, s.
    pub time_s: f64,
    /// Which field.
    pub field: VelocityField,
    /// Why, in words.
    pub reason: String,
}

/// The normalised spread over every frame, raw and filtered.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct HeterogeneitySeries {
    /// Frame times, s.
    pub t_s: Vec<f64>,
    /// Standard deviation of `Vz / ⟨Vz⟩` per frame (NaN before arrival; see
    /// [`histogram::MIN_MEAN_FRACTION`]).
    pub std_normalized: Vec<f64>,
    /// The same for the filtered `Vz` (null without it).
    pub std_normalized_filtered: Option<Vec<f64>>,
    /// Spatial mean of `Vz` per frame, m/s.
    pub mean_mps: Vec<f64>,
    /// Frames whose mean is below this fraction of the highest frame mean are NaN.
    pub min_mean_fraction: f64,
}

/// All mesoscale statistics of one field. Field names are the `stats.json` keys.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MesoStats {
    /// The instants the fields are cut at, snapped to frames, s.
    pub times_s: Vec<f64>,
    /// The same instants as chosen (before snapping), with what they are.
    pub times: Vec<TimeOfInterest>,
    /// Histograms at the times, `Vz` then `Vz_filtered` at each.
    pub histograms: Vec<HistogramStats>,
    /// Histograms not computed (mean too close to zero), and why.
    pub histograms_skipped: Vec<SkippedHistogram>,
    /// Normalised spread over every frame.
    pub heterogeneity: HeterogeneitySeries,
    /// Field of the point traces: `Vz` or `Vz_filtered`.
    pub traces_field: VelocityField,
    /// Spread of arrival times over the estimated points.
    pub arrival: TimeSpread,
    /// Spread of rise times over the estimated points.
    pub rise_time: TimeSpread,
    /// Fraction of the estimated points with several fronts ([`MultiFront`]).
    pub multi_front_fraction: f64,
    /// Points overshooting the macroscale plateau.
    pub overshoot: Overshoot,
    /// The sample of points for the figure of traces.
    pub points: Vec<PointSample>,
    /// How many points ended how.
    pub point_counts: PointCounts,
    /// Transverse statistics (null without `Vx`).
    pub transverse: Option<TransverseStats>,
    /// Per-point arrays for the maps; not serialised.
    #[serde(skip)]
    pub maps: PointMaps,
}

/// All mesoscale statistics of `fields`, with the macroscale profile `profile_ufs(profile_t)`
/// and its metrics (see the module documentation).
pub fn analyze(
    fields: &Fields,
    profile_t: &[f64],
    profile_ufs: &[f64],
    metrics: &ShockMetrics,
    cfg: &MesoConfig,
) -> Result<MesoStats> {
    cfg.validate()?;
    fields.validate()?;
    let times = match &cfg.times_s {
        Some(t) => {
            check_times(&fields.t_s, t)?;
            t.iter()
                .map(|&x| TimeOfInterest {
                    label: times::USER_LABEL.to_string(),
                    time_s: x,
                })
                .collect()
        }
        None => {
            let t = times_of_interest(profile_t, profile_ufs, metrics)?;
            let x: Vec<f64> = t.iter().map(|t| t.time_s).collect();
            check_times(&fields.t_s, &x).map_err(|e| {
                Error::invalid(
                    "times",
                    format!("the times of interest of the profile do not fit the fields: {e}"),
                )
            })?;
            t
        }
    };
    let frames: Vec<usize> = times
        .iter()
        .map(|t| nearest_frame(&fields.t_s, t.time_s))
        .collect();
    let times_s: Vec<f64> = frames.iter().map(|&f| fields.t_s[f]).collect();
    crate::with_threads(cfg.threads, || {
        analyze_in_pool(fields, metrics, cfg, times, frames, times_s)
    })?
}

fn analyze_in_pool(
    fields: &Fields,
    metrics: &ShockMetrics,
    cfg: &MesoConfig,
    times: Vec<TimeOfInterest>,
    frames: Vec<usize>,
    times_s: Vec<f64>,
) -> Result<MesoStats> {
    let mut kinds = vec![VelocityField::Vz];
    if fields.vz_filtered_mps.is_some() {
        kinds.push(VelocityField::VzFiltered);
    }
    let het: Vec<Heterogeneity> = kinds
        .iter()
        .map(|&k| heterogeneity(fields, k))
        .collect::<Result<_>>()?;

    let mut histograms = Vec::new();
    let mut skipped = Vec::new();
    for (&f, &time_s) in frames.iter().zip(&times_s) {
        for (&kind, h) in kinds.iter().zip(&het) {
            let peak = h
                .mean_mps
                .iter()
                .copied()
                .filter(|m| m.is_finite())
                .fold(f64::NEG_INFINITY, f64::max);
            let m = h.mean_mps[f];
            if !(m >= histogram::MIN_MEAN_FRACTION * peak && peak > 0.0) {
                skipped.push(SkippedHistogram {
                    time_s,
                    field: kind,
                    reason: format!(
                        "spatial mean {m:.4} m/s is below {:.0}% of the highest frame mean {peak:.4} m/s: before the shock arrives the normalised histogram is meaningless",
                        100.0 * histogram::MIN_MEAN_FRACTION
                    ),
                });
                continue;
            }
            match frame_histogram(fields, kind, f, &cfg.bins) {
                Ok(h) => histograms.push(h),
                Err(e) => skipped.push(SkippedHistogram {
                    time_s,
                    field: kind,
                    reason: e.to_string(),
                }),
            }
        }
    }

    let traces_field = if cfg.traces_on_filtered && fields.vz_filtered_mps.is_some() {
        VelocityField::VzFiltered
    } else {
        VelocityField::Vz
    };
    let tr = point_traces(fields, traces_field, metrics.hugoniot_ufs_mps, cfg)?;
    let transverse = transverse(
        fields,
        &times_s,
        (metrics.plateau.start_s, metrics.plateau.end_s),
        metrics.hugoniot_ufs_mps,
        cfg.ripple_window_m,
    )?;
    let mut het = het.into_iter();
    let raw = het
        .next()
        .ok_or_else(|| Error::invalid("fields", "no Vz"))?;
    let filtered = het.next();
    Ok(MesoStats {
        times_s,
        times,
        histograms,
        histograms_skipped: skipped,
        heterogeneity: HeterogeneitySeries {
            t_s: raw.t_s,
            std_normalized: raw.std_normalized,
            std_normalized_filtered: filtered.map(|h| h.std_normalized),
            mean_mps: raw.mean_mps,
            min_mean_fraction: histogram::MIN_MEAN_FRACTION,
        },
        traces_field: tr.field,
        arrival: tr.arrival,
        rise_time: tr.rise_time,
        multi_front_fraction: tr.multi_front_fraction,
        overshoot: tr.overshoot,
        points: tr.points,
        point_counts: tr.counts,
        transverse,
        maps: tr.maps,
    })
}
