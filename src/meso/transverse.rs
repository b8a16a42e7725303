//! Transverse (in-plane) velocity `T = √(Vx² + Vy²)`: maps, the ripple along the centre line,
//! and the rise, peak and relaxation of its spatial mean (the reference study's section 3.4,
//! Figures 7–8).
//!
//! - **T**: the study's "resultant transverse particle velocity" `T_v = √(V_x² + V_y²)`; with
//!   one in-plane component (a 2-D simulation's free surface, or a field without `Vy`),
//!   `T = |Vx|`.
//! - **Ripple** along "a line at the center": the grid row whose mean `y` is nearest the middle
//!   of the points' `y` range (on a line, the line itself), ordered by `x`. Its amplitude at a
//!   time is the RMS of `T` about its running mean over a window of `ripple_window_m` (2 mm by
//!   default: a few bead diameters, so that the running mean follows the trend, not the
//!   ripples), taken only at points whose whole window lies within the line. The study quotes
//!   an "average amplitude of the ripples" without defining it; for a sinusoidal ripple of
//!   amplitude `A` this RMS is `A/√2`.
//! - **Mean T(t)** over the valid points: the peak is the largest value up to the end of the
//!   plateau window; `relaxed_mps` the mean of mean-T over the plateau window;
//!   `relaxation_slope_mps2` the least-squares slope of mean-T against t from the peak frame to
//!   the last frame at or before the plateau's start, **signed**: negative when T falls (the
//!   study quotes the magnitudes 7.0e6, 1.2e7 and 7.1e8 m/s² as a "deceleration").
//!   `peak_percent_of_plateau = 100 · peak / u_fs,H` (the study: 3.4–7.3 %).
//! - **Noise**: `T` is a magnitude, so noise biases it up. The per-point noise σ of `Vx` and
//!   `Vy` is measured where the true in-plane motion is zero — before the shock arrives: the
//!   leading frames whose mean `Vz` stays below [`PRE_ARRIVAL_FRACTION`] of `u_fs,H`, less the
//!   last of them (a margin for the earliest points). In those frames σ is the robust spatial
//!   scatter `1.4826 · MAD` of each component about its frame median (insensitive to the few
//!   points that may already move), pooled over the frames. For two Gaussian components of σ
//!   each, `T` is Rayleigh-distributed with `E[T] = σ √(π/2)`; for one, half-normal with
//!   `E[T] = σ √(2/π)` — the `noise_floor_mps` below which mean-T says nothing. The bias
//!   correction follows from the second moment, which noise shifts exactly:
//!   `E[T²] = |μ|² + σx² + σy²` (Rice 1944; with one component `E[Vx²] = μ² + σ²`), so
//!   `peak_corrected_mps = √(max(⟨T²⟩ − σx² − σy², 0))` at the peak frame is the RMS of the true
//!   in-plane speed there, to be compared with `peak_rms_mps = √⟨T²⟩` (and equal to the true
//!   mean speed when that speed is uniform over the points).
//!
//! Rice, S. O. (1944), "Mathematical analysis of random noise", Bell Syst. Tech. J. 23(3),
//! 282–332, doi:10.1002/j.1538-7305.1944.tb00874.x.

use rayon::prelude::*;
use serde::Serialize;

use super::stats::{ls_slope, mean, robust_sigma};
use super::times::{check_times, nearest_frame};
use super::Fields;
use crate::error::{Error, Result};

/// Frames whose mean `Vz` is below this fraction of the macroscale plateau count as before the
/// arrival for the noise estimate (a fifth of the 10 % arrival level).
pub const PRE_ARRIVAL_FRACTION: f64 = 0.02;

/// The transverse-velocity statistics. Field names are the `stats.json` keys.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TransverseStats {
    /// In-plane components in `T`: 2 (`Vx`, `Vy`) or 1 (`Vx` alone).
    pub components: usize,
    /// Frame times of the maps and line profiles, s.
    pub times_s: Vec<f64>,
    /// Grid row of the centre line.
    pub line_row: usize,
    /// Mean `y` of the centre line, m.
    pub line_y_m: f64,
    /// Running-mean window of the ripple, m.
    pub ripple_window_m: f64,
    /// Ripple RMS along the centre line, one per time, m/s (NaN when the line is shorter than
    /// the window).
    pub ripple_rms_mps: Vec<f64>,
    /// Mean `T` along the centre line, one per time, m/s.
    pub line_mean_mps: Vec<f64>,
    /// Frame times of the mean-T series, s.
    pub t_s: Vec<f64>,
    /// Mean `T` over the valid points at every frame, m/s.
    pub mean_t_mps: Vec<f64>,
    /// Largest mean-T up to the end of the plateau window, m/s.
    pub peak_mps: f64,
    /// Frame time of the peak, s.
    pub peak_time_s: f64,
    /// Mean of mean-T over the plateau window, m/s.
    pub relaxed_mps: f64,
    /// Least-squares slope of mean-T from the peak to the plateau's start, m/s² (negative when
    /// T relaxes; null with fewer than two frames between them).
    pub relaxation_slope_mps2: Option<f64>,
    /// `100 · peak / u_fs,H`.
    pub peak_percent_of_plateau: f64,
    /// Frames used for the noise estimate.
    pub noise_frames: usize,
    /// Noise σ of `Vx`, m/s (null without frames before arrival).
    pub noise_sigma_vx_mps: Option<f64>,
    /// Noise σ of `Vy`, m/s (null with one component or without frames before arrival).
    pub noise_sigma_vy_mps: Option<f64>,
    /// Expected mean `T` of noise alone, m/s.
    pub noise_floor_mps: Option<f64>,
    /// `√⟨T²⟩` over the valid points at the peak frame, m/s.
    pub peak_rms_mps: f64,
    /// Bias-corrected RMS in-plane speed at the peak frame `√(max(⟨T²⟩ − σx² − σy², 0))`, m/s.
    pub peak_corrected_mps: Option<f64>,
    /// `T` at every point at each time (NaN where invalid), m/s; not serialised.
    #[serde(skip)]
    pub maps_mps: Vec<Vec<f64>>,
    /// Point indices of the centre line, by increasing `x`; not serialised.
    #[serde(skip)]
    pub line_points: Vec<usize>,
    /// `x` of the centre-line points, m; not serialised.
    #[serde(skip)]
    pub line_x_m: Vec<f64>,
    /// `T` along the centre line at each time, m/s; not serialised.
    #[serde(skip)]
    pub line_t_mps: Vec<Vec<f64>>,
}

/// The transverse statistics of `fields` at `times_s` (snapped to the nearest frames), with the
/// macroscale plateau window `plateau_window_s = (start, end)` and level `plateau_ufs_mps`;
/// `None` without `Vx`. Runs on rayon's current pool.
pub fn transverse(
    fields: &Fields,
    times_s: &[f64],
    plateau_window_s: (f64, f64),
    plateau_ufs_mps: f64,
    ripple_window_m: f64,
) -> Result<Option<TransverseStats>> {
    fields.validate()?;
    let Some(vx) = fields.vx_mps.as_deref() else {
        return Ok(None);
    };
    let vy = if fields.is_line() {
        None
    } else {
        fields.vy_mps.as_deref()
    };
    check_times(&fields.t_s, times_s)?;
    let (p0, p1) = plateau_window_s;
    if !(p0.is_finite() && p1.is_finite() && p1 >= p0) {
        return Err(Error::invalid(
            "plateau window",
            format!("{p0} … {p1} s is not an interval"),
        ));
    }
    if !(plateau_ufs_mps.is_finite() && plateau_ufs_mps > 0.0) {
        return Err(Error::invalid(
            "macroscale plateau",
            format!("{plateau_ufs_mps} m/s: need a positive level"),
        ));
    }
    if !(ripple_window_m.is_finite() && ripple_window_m > 0.0) {
        return Err(Error::invalid(
            "ripple window",
            format!("{ripple_window_m} m: need a positive length"),
        ));
    }
    let (nt, np) = (fields.frames(), fields.points());
    let t_at = |k: usize| -> f64 {
        if !fields.valid[k] {
            return f64::NAN;
        }
        match vy {
            Some(vy) => (vx[k] * vx[k] + vy[k] * vy[k]).sqrt(),
            None => vx[k].abs(),
        }
    };

    // Per frame: mean T, mean T², mean Vz.
    let per_frame: Vec<(f64, f64, f64)> = (0..nt)
        .into_par_iter()
        .map(|f| {
            let (mut n, mut s1, mut s2) = (0usize, 0.0, 0.0);
            let (mut nz, mut sz) = (0usize, 0.0);
            for k in f * np..(f + 1) * np {
                let v = t_at(k);
                if v.is_finite() {
                    n += 1;
                    s1 += v;
                    s2 += v * v;
                }
                if fields.valid[k] && fields.vz_mps[k].is_finite() {
                    nz += 1;
                    sz += fields.vz_mps[k];
                }
            }
            let d = |s: f64, n: usize| if n > 0 { s / n as f64 } else { f64::NAN };
            (d(s1, n), d(s2, n), d(sz, nz))
        })
        .collect();
    let mean_t: Vec<f64> = per_frame.iter().map(|p| p.0).collect();

    // Peak up to the plateau's end, relaxed level over the plateau, slope in between.
    let t = &fields.t_s;
    let peak_frame = (0..nt)
        .filter(|&f| t[f] <= p1 && mean_t[f].is_finite())
        .max_by(|&a, &b| mean_t[a].total_cmp(&mean_t[b]));
    let (peak, peak_time, peak_rms) = match peak_frame {
        Some(f) => (mean_t[f], t[f], per_frame[f].1.sqrt()),
        None => (f64::NAN, f64::NAN, f64::NAN),
    };
    let plateau_vals: Vec<f64> = (0..nt)
        .filter(|&f| t[f] >= p0 && t[f] <= p1 && mean_t[f].is_finite())
        .map(|f| mean_t[f])
        .collect();
    let relaxed = mean(&plateau_vals);
    let slope = peak_frame.and_then(|f0| {
        let fs: Vec<usize> = (f0..nt)
            .filter(|&f| t[f] <= p0 && mean_t[f].is_finite())
            .collect();
        if fs.len() < 2 {
            return None;
        }
        let tt: Vec<f64> = fs.iter().map(|&f| t[f]).collect();
        let yy: Vec<f64> = fs.iter().map(|&f| mean_t[f]).collect();
        Some(ls_slope(&tt, &yy)).filter(|s| s.is_finite())
    });

    // Noise from the frames before arrival.
    let lead = per_frame
        .iter()
        .position(|p| p.2.is_nan() || p.2 >= PRE_ARRIVAL_FRACTION * plateau_ufs_mps)
        .unwrap_or(nt);
    let noise_frames = lead.saturating_sub(1);
    let sigma_of = |v: &[f64]| -> Option<f64> {
        let mut dev: Vec<f64> = Vec::new();
        for f in 0..noise_frames {
            let mut frame: Vec<f64> = (f * np..(f + 1) * np)
                .filter(|&k| fields.valid[k] && v[k].is_finite())
                .map(|k| v[k])
                .collect();
            if frame.is_empty() {
                continue;
            }
            let med = super::stats::select_median(&mut frame.clone());
            dev.extend(frame.iter_mut().map(|x| *x - med));
        }
        if dev.len() < 2 {
            return None;
        }
        // Deviations from each frame's median: their MAD about zero is the pooled scatter.
        Some(robust_sigma(&mut dev))
    };
    let sx = sigma_of(vx);
    let sy = match vy {
        Some(vy) => sigma_of(vy),
        None => None,
    };
    let components = if vy.is_some() { 2 } else { 1 };
    let noise_var = match (components, sx, sy) {
        (1, Some(a), _) => Some(a * a),
        (2, Some(a), Some(b)) => Some(a * a + b * b),
        _ => None,
    };
    let noise_floor = noise_var.map(|v2| {
        if components == 2 {
            // Rayleigh mean with the mean per-component variance.
            (0.5 * v2).sqrt() * (std::f64::consts::PI / 2.0).sqrt()
        } else {
            v2.sqrt() * (2.0 / std::f64::consts::PI).sqrt()
        }
    });
    let peak_corrected = noise_var
        .filter(|_| peak_rms.is_finite())
        .map(|v2| (peak_rms * peak_rms - v2).max(0.0).sqrt());

    // Maps and the centre line at the times.
    let frames: Vec<usize> = times_s.iter().map(|&x| nearest_frame(t, x)).collect();
    let maps: Vec<Vec<f64>> = frames
        .iter()
        .map(|&f| (f * np..(f + 1) * np).map(t_at).collect())
        .collect();
    let (row, line_y, line_points) = centre_line(fields);
    let line_x: Vec<f64> = line_points.iter().map(|&p| fields.x_m[p]).collect();
    let line_t: Vec<Vec<f64>> = maps
        .iter()
        .map(|m| line_points.iter().map(|&p| m[p]).collect())
        .collect();
    let ripple: Vec<f64> = line_t
        .iter()
        .map(|v| ripple_rms(&line_x, v, ripple_window_m))
        .collect();
    let line_mean: Vec<f64> = line_t
        .iter()
        .map(|v| {
            let f: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
            mean(&f)
        })
        .collect();

    Ok(Some(TransverseStats {
        components,
        times_s: frames.iter().map(|&f| t[f]).collect(),
        line_row: row,
        line_y_m: line_y,
        ripple_window_m,
        ripple_rms_mps: ripple,
        line_mean_mps: line_mean,
        t_s: t.clone(),
        mean_t_mps: mean_t,
        peak_mps: peak,
        peak_time_s: peak_time,
        relaxed_mps: relaxed,
        relaxation_slope_mps2: slope,
        peak_percent_of_plateau: 100.0 * peak / plateau_ufs_mps,
        noise_frames,
        noise_sigma_vx_mps: sx,
        noise_sigma_vy_mps: sy,
        noise_floor_mps: noise_floor,
        peak_rms_mps: peak_rms,
        peak_corrected_mps: peak_corrected,
        maps_mps: maps,
        line_points,
        line_x_m: line_x,
        line_t_mps: line_t,
    }))
}

/// The centre line: the row whose mean `y` is nearest the middle of the `y` range (row 0 on a
/// line), its mean `y`, and its points with finite `x` ordered by `x`.
fn centre_line(fields: &Fields) -> (usize, f64, Vec<usize>) {
    let [ny, nx] = fields.grid;
    let row_y: Vec<f64> = (0..ny)
        .map(|j| {
            let y: Vec<f64> = (j * nx..(j + 1) * nx)
                .map(|p| fields.y_m[p])
                .filter(|y| y.is_finite())
                .collect();
            mean(&y)
        })
        .collect();
    let finite = || row_y.iter().copied().filter(|y| y.is_finite());
    let lo = finite().fold(f64::INFINITY, f64::min);
    let hi = finite().fold(f64::NEG_INFINITY, f64::max);
    let mid = 0.5 * (lo + hi);
    let row = if ny == 1 {
        0
    } else {
        (0..ny)
            .filter(|&j| row_y[j].is_finite())
            .min_by(|&a, &b| (row_y[a] - mid).abs().total_cmp(&(row_y[b] - mid).abs()))
            .unwrap_or(ny / 2)
    };
    let mut pts: Vec<usize> = (row * nx..(row + 1) * nx)
        .filter(|&p| fields.x_m[p].is_finite())
        .collect();
    pts.sort_by(|&a, &b| fields.x_m[a].total_cmp(&fields.x_m[b]));
    (row, row_y[row], pts)
}

/// RMS of `v` about its running mean over `|x_j − x_i| ≤ w/2`, at the finite points whose whole
/// window lies within the finite points' extent; `x` ascending. NaN when no point qualifies.
fn ripple_rms(x: &[f64], v: &[f64], w: f64) -> f64 {
    let ok: Vec<usize> = (0..x.len()).filter(|&i| v[i].is_finite()).collect();
    let (Some(&first), Some(&last)) = (ok.first(), ok.last()) else {
        return f64::NAN;
    };
    let (x0, x1) = (x[first], x[last]);
    let h = 0.5 * w;
    // Tolerance for points placed exactly half a window from the ends.
    let eps = 1e-9 * w;
    let (mut a, mut b) = (0usize, 0usize);
    let (mut sum, mut cnt) = (0.0, 0usize);
    let (mut ss, mut n) = (0.0, 0usize);
    for &i in &ok {
        while b < ok.len() && x[ok[b]] <= x[i] + h + eps {
            sum += v[ok[b]];
            cnt += 1;
            b += 1;
        }
        while x[ok[a]] < x[i] - h - eps {
            sum -= v[ok[a]];
            cnt -= 1;
            a += 1;
        }
        if x[i] - h >= x0 - eps && x[i] + h <= x1 + eps && cnt > 0 {
            let r = v[i] - sum / cnt as f64;
            ss += r * r;
            n += 1;
        }
    }
    if n == 0 {
        f64::NAN
    } else {
        (ss / n as f64).sqrt()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ripple_of_a_sinusoid() {
        // λ = 0.5 mm sampled every 25 µm over 20 mm; the 2 mm window spans 4 periods.
        let x: Vec<f64> = (0..=800).map(|i| i as f64 * 25e-6).collect();
        let v: Vec<f64> = x
            .iter()
            .map(|&x| 10.0 + 3.0 * (2.0 * std::f64::consts::PI * x / 0.5e-3).sin())
            .collect();
        let r = ripple_rms(&x, &v, 2e-3);
        // 81 samples in a window of 4 periods plus one: the running mean errs by ≤ 3/81.
        assert!((r - 3.0 / 2f64.sqrt()).abs() < 0.05, "{r}");
        assert!(ripple_rms(&x[..10], &v[..10], 2e-3).is_nan());
    }
}
