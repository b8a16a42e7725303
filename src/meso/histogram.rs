//! Heterogeneity of the normal velocity: histograms of `Vz / ⟨Vz⟩` at one frame and the
//! spread of that ratio over every frame (the reference study's section 3.3, Figure 5).
//!
//! The study plots "the particle velocity (normalized with respect to the mean)" against the
//! frequency of observations at four instants, and reads the width of the bell curve as the
//! degree of heterogeneity. Here the normalisation is by the **spatial mean of the same frame**
//! over the valid, finite points, `v_i / v̄(t)`, so that a histogram on the rise is as wide as
//! the field is heterogeneous there, not as low as the rise is early (the study's Figure 5
//! caption speaks of the Hugoniot-state mean; dividing every frame by one constant would only
//! rescale each histogram's axis by `v̄(t)/u_H`, and the `mean_mps` key keeps that factor).
//!
//! Statistics of the normalised values: sample standard deviation (`n − 1`), skewness and
//! excess kurtosis from the central moments (Joanes & Gill 1998, `g1`, `g2`), percentiles by
//! Hyndman & Fan (1996) definition 7.
//!
//! Bins: [`Bins::FreedmanDiaconis`] by default — width `2 · IQR · n^{-1/3}` (Freedman &
//! Diaconis 1981), the count clipped to 20–100, edges evenly from the smallest to the largest
//! normalised value so that every point is counted; or [`Bins::Fixed`] common edges in
//! normalised units, for histograms that overlay bin for bin across times (values outside are
//! counted in `outside_range`).
//!
//! A mean near zero (before arrival) makes the ratio meaningless: [`histogram`] refuses a set
//! whose mean is not positive or whose standard deviation exceeds its mean
//! ([`MAX_COEFFICIENT_OF_VARIATION`]); [`heterogeneity`] gives NaN at frames whose mean is below
//! [`MIN_MEAN_FRACTION`] of the highest frame mean.
//!
//! Freedman, D. & Diaconis, P. (1981), "On the histogram as a density estimator: L2 theory",
//! Z. Wahrscheinlichkeitstheorie verw. Gebiete 57, 453–476, doi:10.1007/BF01025868.

use rayon::prelude::*;
use serde::Serialize;

use super::stats::{moments, quantile_sorted};
use super::Fields;
use crate::error::{Error, Result};

/// Largest spread-to-mean ratio of a frame still normalised by its mean: beyond it the mean is
/// within one spread of zero (the frame is before arrival or at the very foot of the rise) and
/// `v / v̄` is dominated by the noise of `v̄`.
pub const MAX_COEFFICIENT_OF_VARIATION: f64 = 1.0;

/// Frames whose spatial mean is below this fraction of the highest frame mean get NaN in
/// [`heterogeneity`]: below 10 % of the Hugoniot level (the study's arrival level) the shock has
/// not arrived on average.
pub const MIN_MEAN_FRACTION: f64 = 0.1;

/// Which normal-velocity field a statistic is taken on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum VelocityField {
    /// The measured normal velocity `Vz`.
    #[serde(rename = "Vz")]
    Vz,
    /// The non-locally filtered normal velocity.
    #[serde(rename = "Vz_filtered")]
    VzFiltered,
}

impl VelocityField {
    /// The name used in `stats.json`: `Vz` or `Vz_filtered`.
    pub fn name(self) -> &'static str {
        match self {
            VelocityField::Vz => "Vz",
            VelocityField::VzFiltered => "Vz_filtered",
        }
    }

    /// The field's values `[frame][point]`, or an error when the fields lack it.
    pub fn data(self, fields: &Fields) -> Result<&[f64]> {
        match self {
            VelocityField::Vz => Ok(&fields.vz_mps),
            VelocityField::VzFiltered => fields.vz_filtered_mps.as_deref().ok_or_else(|| {
                Error::invalid(
                    "fields",
                    "no filtered Vz in the input: filter the fields first or ask for Vz",
                )
            }),
        }
    }
}

/// How histogram bins are chosen.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Bins {
    /// Freedman–Diaconis width `2 · IQR · n^{-1/3}`, the count clipped to
    /// `min_bins … max_bins`, edges from the smallest to the largest value.
    FreedmanDiaconis {
        /// Fewest bins.
        min_bins: usize,
        /// Most bins.
        max_bins: usize,
    },
    /// `bins` equal bins from `min_normalized` to `max_normalized` (of `v / v̄`), the same at
    /// every time.
    Fixed {
        /// Number of bins.
        bins: usize,
        /// Lower edge of the first bin.
        min_normalized: f64,
        /// Upper edge of the last bin.
        max_normalized: f64,
    },
}

impl Default for Bins {
    fn default() -> Self {
        Bins::FreedmanDiaconis {
            min_bins: 20,
            max_bins: 100,
        }
    }
}

impl Bins {
    /// Check the bin settings.
    pub fn validate(&self) -> Result<()> {
        match *self {
            Bins::FreedmanDiaconis { min_bins, max_bins } => {
                if min_bins == 0 || max_bins < min_bins {
                    return Err(Error::invalid(
                        "bins",
                        format!("need 1 ≤ min_bins ≤ max_bins, got {min_bins} and {max_bins}"),
                    ));
                }
            }
            Bins::Fixed {
                bins,
                min_normalized,
                max_normalized,
            } => {
                if bins == 0
                    || !(min_normalized.is_finite()
                        && max_normalized.is_finite()
                        && max_normalized > min_normalized)
                {
                    return Err(Error::invalid(
                        "bins",
                        format!(
                            "need at least one bin over an interval, got {bins} bins over {min_normalized} … {max_normalized}"
                        ),
                    ));
                }
            }
        }
        Ok(())
    }
}

/// Statistics of `v / v̄` at one frame. Field names are the `stats.json` keys.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct HistogramStats {
    /// Frame time, s.
    pub time_s: f64,
    /// Which field: `Vz` or `Vz_filtered`.
    pub field: VelocityField,
    /// Points counted (valid and finite).
    pub n_points: usize,
    /// Spatial mean `v̄` the values are divided by, m/s.
    pub mean_mps: f64,
    /// Sample standard deviation of `v / v̄` (the study's "width of the bell curve").
    pub std_normalized: f64,
    /// Skewness `g1` of `v / v̄`.
    pub skewness: f64,
    /// Excess kurtosis `g2` of `v / v̄` (0 for a normal distribution).
    pub kurtosis_excess: f64,
    /// 1st percentile of `v / v̄`.
    pub p01: f64,
    /// 5th percentile of `v / v̄`.
    pub p05: f64,
    /// Median of `v / v̄`.
    pub p50: f64,
    /// 95th percentile of `v / v̄`.
    pub p95: f64,
    /// 99th percentile of `v / v̄`.
    pub p99: f64,
    /// Smallest `v / v̄`.
    pub min_normalized: f64,
    /// Largest `v / v̄`.
    pub max_normalized: f64,
    /// Points per bin.
    pub counts: Vec<u64>,
    /// Bin edges in units of `v̄` (one more than the bins).
    pub bin_edges: Vec<f64>,
    /// Points outside the edges (only with [`Bins::Fixed`]).
    pub outside_range: u64,
    /// How the bins were chosen, in words.
    pub bin_rule: String,
}

/// Histogram and moments of `values / mean(values)` over the finite values (see the module
/// documentation); `field` and `time_s` label the result. An error when fewer than two values
/// are finite or the mean is too close to zero to normalise by.
pub fn histogram(
    values: &[f64],
    field: VelocityField,
    time_s: f64,
    bins: &Bins,
) -> Result<HistogramStats> {
    bins.validate()?;
    let mut x: Vec<f64> = values.iter().copied().filter(|v| v.is_finite()).collect();
    if x.len() < 2 {
        return Err(Error::invalid(
            "histogram",
            format!(
                "{} at t = {time_s:e} s has {} finite values: need at least 2",
                field.name(),
                x.len()
            ),
        ));
    }
    let raw = moments(&x);
    if !(raw.mean > 0.0 && raw.std <= MAX_COEFFICIENT_OF_VARIATION * raw.mean) {
        return Err(Error::invalid(
            "histogram",
            format!(
                "{} at t = {time_s:e} s has mean {:.4} m/s and spread {:.4} m/s: a mean this close to zero (before the shock arrives) cannot normalise the field; pick a time on the rise or later",
                field.name(),
                raw.mean,
                raw.std
            ),
        ));
    }
    let mean = raw.mean;
    for v in x.iter_mut() {
        *v /= mean;
    }
    let m = moments(&x);
    x.sort_unstable_by(f64::total_cmp);
    let n = x.len();
    let (lo_v, hi_v) = (x[0], x[n - 1]);
    let q = |p: f64| quantile_sorted(&x, p);
    let (edges, rule) = match *bins {
        Bins::FreedmanDiaconis { min_bins, max_bins } => {
            let iqr = q(0.75) - q(0.25);
            let (lo, hi) = if hi_v > lo_v {
                (lo_v, hi_v)
            } else {
                // All values equal: a narrow window around them.
                (lo_v - 0.005, hi_v + 0.005)
            };
            let width = 2.0 * iqr * (n as f64).powf(-1.0 / 3.0);
            let k = if width > 0.0 {
                ((hi - lo) / width).ceil() as usize
            } else {
                min_bins
            };
            let k = k.clamp(min_bins, max_bins);
            (
                linspace(lo, hi, k),
                format!(
                    "Freedman–Diaconis (2·IQR·n^(-1/3)), clipped to {min_bins}–{max_bins} bins, from the smallest to the largest value"
                ),
            )
        }
        Bins::Fixed {
            bins,
            min_normalized,
            max_normalized,
        } => (
            linspace(min_normalized, max_normalized, bins),
            format!("fixed: {bins} bins from {min_normalized} to {max_normalized}"),
        ),
    };
    let k = edges.len() - 1;
    let (lo, hi) = (edges[0], edges[k]);
    let w = (hi - lo) / k as f64;
    let mut counts = vec![0u64; k];
    let mut outside = 0u64;
    for &v in &x {
        if v < lo || v > hi {
            outside += 1;
        } else {
            counts[(((v - lo) / w) as usize).min(k - 1)] += 1;
        }
    }
    Ok(HistogramStats {
        time_s,
        field,
        n_points: n,
        mean_mps: mean,
        std_normalized: m.std,
        skewness: m.skewness,
        kurtosis_excess: m.kurtosis_excess,
        p01: q(0.01),
        p05: q(0.05),
        p50: q(0.50),
        p95: q(0.95),
        p99: q(0.99),
        min_normalized: lo_v,
        max_normalized: hi_v,
        counts,
        bin_edges: edges,
        outside_range: outside,
        bin_rule: rule,
    })
}

/// `k + 1` evenly spaced edges from `lo` to `hi` (the last exactly `hi`).
fn linspace(lo: f64, hi: f64, k: usize) -> Vec<f64> {
    let mut e: Vec<f64> = (0..=k)
        .map(|i| lo + (hi - lo) * i as f64 / k as f64)
        .collect();
    e[k] = hi;
    e
}

/// The valid, finite values of `field` at frame `frame`.
pub fn frame_values(fields: &Fields, field: VelocityField, frame: usize) -> Result<Vec<f64>> {
    let data = field.data(fields)?;
    let np = fields.points();
    if frame >= fields.frames() {
        return Err(Error::invalid(
            "frame",
            format!("frame {frame} of a record of {} frames", fields.frames()),
        ));
    }
    let a = frame * np;
    Ok(data[a..a + np]
        .iter()
        .zip(&fields.valid[a..a + np])
        .filter(|(v, &ok)| ok && v.is_finite())
        .map(|(&v, _)| v)
        .collect())
}

/// [`histogram`] of `field` at frame `frame` over its valid points.
pub fn frame_histogram(
    fields: &Fields,
    field: VelocityField,
    frame: usize,
    bins: &Bins,
) -> Result<HistogramStats> {
    let v = frame_values(fields, field, frame)?;
    histogram(&v, field, fields.t_s[frame], bins)
}

/// The heterogeneity of one field over every frame.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Heterogeneity {
    /// Frame times, s.
    pub t_s: Vec<f64>,
    /// Spatial mean over the valid points, m/s (NaN with no valid point).
    pub mean_mps: Vec<f64>,
    /// Standard deviation of `v / v̄` per frame; NaN where `v̄` is below
    /// [`MIN_MEAN_FRACTION`] of the highest frame mean (before arrival) or fewer than two points
    /// are valid.
    pub std_normalized: Vec<f64>,
}

/// The standard deviation of `v / v̄` at every frame of `field` (see [`Heterogeneity`]).
pub fn heterogeneity(fields: &Fields, field: VelocityField) -> Result<Heterogeneity> {
    let data = field.data(fields)?;
    let np = fields.points();
    let per_frame: Vec<(f64, f64)> = (0..fields.frames())
        .into_par_iter()
        .map(|f| {
            let a = f * np;
            let (mut n, mut s) = (0usize, 0.0);
            for (v, &ok) in data[a..a + np].iter().zip(&fields.valid[a..a + np]) {
                if ok && v.is_finite() {
                    n += 1;
                    s += v;
                }
            }
            if n == 0 {
                return (f64::NAN, f64::NAN);
            }
            let m = s / n as f64;
            let mut ss = 0.0;
            for (v, &ok) in data[a..a + np].iter().zip(&fields.valid[a..a + np]) {
                if ok && v.is_finite() {
                    ss += (v - m).powi(2);
                }
            }
            let std = if n > 1 {
                (ss / (n - 1) as f64).sqrt()
            } else {
                f64::NAN
            };
            (m, std)
        })
        .collect();
    let peak = per_frame
        .iter()
        .map(|p| p.0)
        .filter(|m| m.is_finite())
        .fold(f64::NEG_INFINITY, f64::max);
    let std_normalized = per_frame
        .iter()
        .map(|&(m, s)| {
            if peak > 0.0 && m >= MIN_MEAN_FRACTION * peak {
                s / m
            } else {
                f64::NAN
            }
        })
        .collect();
    Ok(Heterogeneity {
        t_s: fields.t_s.clone(),
        mean_mps: per_frame.iter().map(|p| p.0).collect(),
        std_normalized,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn histogram_counts_every_value() {
        let v: Vec<f64> = (0..1000).map(|i| 100.0 + (i % 37) as f64).collect();
        let h = histogram(&v, VelocityField::Vz, 1e-6, &Bins::default()).unwrap();
        assert_eq!(h.counts.iter().sum::<u64>(), 1000);
        assert_eq!(h.bin_edges.len(), h.counts.len() + 1);
        assert!((20..=100).contains(&h.counts.len()));
        assert_eq!(h.bin_edges[0], h.min_normalized);
        assert_eq!(*h.bin_edges.last().unwrap(), h.max_normalized);
        assert_eq!(h.outside_range, 0);
    }

    #[test]
    fn histogram_refuses_a_mean_near_zero() {
        let v: Vec<f64> = (0..100)
            .map(|i| if i % 2 == 0 { 1.0 } else { -0.9 })
            .collect();
        assert!(histogram(&v, VelocityField::Vz, 0.0, &Bins::default()).is_err());
        let v = vec![-3.0; 10];
        assert!(histogram(&v, VelocityField::Vz, 0.0, &Bins::default()).is_err());
    }

    #[test]
    fn fixed_bins_count_outside() {
        let v = [1.0, 2.0, 3.0, 6.0];
        let b = Bins::Fixed {
            bins: 4,
            min_normalized: 0.0,
            max_normalized: 1.5,
        };
        let h = histogram(&v, VelocityField::Vz, 0.0, &b).unwrap();
        // Mean 3: 1/3, 2/3 and 1 in bins of 0.375; 2 outside.
        assert_eq!(h.counts, vec![1, 1, 1, 0]);
        assert_eq!(h.outside_range, 1);
    }
}
