//! Times of interest: the frames at which the spatial statistics are taken.
//!
//! The reference study (section 3.3, Figure 5) takes its histograms at four instants: "the first
//! two time instances were on the shock front (rise portion of the shock profile), while for the
//! remaining two instances, one was during the rounding off region, and the other was at the
//! peak stress state"; its transverse maps (section 3.4, Figure 7) at the rise, the rounding-off
//! and the Hugoniot state. The study picks them by eye; here they are fixed fractions of the
//! macroscale profile `u_fs(t)`, so that every experiment is cut at the same phase:
//!
//! - `rise_30`, `rise_70`: the first times `u_fs` reaches 30 % and 70 % of the plateau
//!   `u_fs,H` (linear interpolation between the two samples around the crossing);
//! - `rounding_95`: the first time it reaches 95 % (the rounding-off below the Hugoniot state);
//! - `plateau_mid`: the middle of the plateau window `(start + end) / 2`.
//!
//! The profile may be sampled on other times than the fields; [`nearest_frame`] snaps a time to
//! the fields' frames and [`check_times`] validates user-given times against the record.

use serde::Serialize;

use crate::error::{Error, Result};
use crate::metrics::ShockMetrics;

/// Fractions of the plateau level at which the rise and rounding-off times are taken, with
/// their labels.
pub const LEVELS: [(&str, f64); 3] = [("rise_30", 0.30), ("rise_70", 0.70), ("rounding_95", 0.95)];

/// Label of the time in the middle of the plateau window.
pub const PLATEAU_LABEL: &str = "plateau_mid";

/// Label of a time given by the user.
pub const USER_LABEL: &str = "user";

/// One instant at which the fields are cut.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TimeOfInterest {
    /// What the instant is: `rise_30`, `rise_70`, `rounding_95`, `plateau_mid` or `user`.
    pub label: String,
    /// The instant, s.
    pub time_s: f64,
}

/// The four times of interest of the macroscale profile `ufs(t)` with metrics `m` (see the
/// module documentation). An error when the profile does not cross a level from below.
pub fn times_of_interest(t: &[f64], ufs: &[f64], m: &ShockMetrics) -> Result<Vec<TimeOfInterest>> {
    crate::metrics::check_profile(t, ufs)?;
    let h = m.hugoniot_ufs_mps;
    if !(h.is_finite() && h > 0.0) {
        return Err(Error::invalid(
            "shock metrics",
            format!("the plateau level is {h} m/s: times of interest need a positive plateau"),
        ));
    }
    let mut out = Vec::with_capacity(LEVELS.len() + 1);
    for (label, f) in LEVELS {
        out.push(TimeOfInterest {
            label: label.to_string(),
            time_s: first_crossing(t, ufs, f * h)?,
        });
    }
    let (a, b) = (m.plateau.start_s, m.plateau.end_s);
    if !(a.is_finite() && b.is_finite() && b >= a) {
        return Err(Error::invalid(
            "shock metrics",
            format!("the plateau window {a} … {b} s is not an interval"),
        ));
    }
    out.push(TimeOfInterest {
        label: PLATEAU_LABEL.to_string(),
        time_s: 0.5 * (a + b),
    });
    Ok(out)
}

/// First time `y(t)` reaches `level` from below, by linear interpolation.
fn first_crossing(t: &[f64], y: &[f64], level: f64) -> Result<f64> {
    match y.iter().position(|&v| v >= level) {
        Some(0) => Err(Error::invalid(
            "profile",
            format!(
                "the profile starts at {} m/s, already above {level:.4} m/s: no rise to cut; the record must start before the shock arrives",
                y[0]
            ),
        )),
        Some(k) => {
            let (y0, y1) = (y[k - 1], y[k]);
            Ok(t[k - 1] + (level - y0) / (y1 - y0) * (t[k] - t[k - 1]))
        }
        None => Err(Error::invalid(
            "profile",
            format!("the profile never reaches {level:.4} m/s"),
        )),
    }
}

/// Index of the frame of `t_s` (increasing) nearest to `time_s` (the earlier one on a tie).
pub fn nearest_frame(t_s: &[f64], time_s: f64) -> usize {
    let k = t_s.partition_point(|&x| x < time_s);
    if k == 0 {
        0
    } else if k == t_s.len() {
        t_s.len() - 1
    } else if (t_s[k] - time_s) < (time_s - t_s[k - 1]) {
        k
    } else {
        k - 1
    }
}

/// Check user-given times: finite and within the record `t_s[0] … t_s[last]` (inclusive).
pub fn check_times(t_s: &[f64], times_s: &[f64]) -> Result<()> {
    let (Some(&first), Some(&last)) = (t_s.first(), t_s.last()) else {
        return Err(Error::invalid("times", "the record has no frames"));
    };
    if times_s.is_empty() {
        return Err(Error::invalid(
            "times",
            "no times given: give at least one, or let them be chosen from the profile",
        ));
    }
    for &x in times_s {
        if !(x.is_finite() && x >= first && x <= last) {
            return Err(Error::invalid(
                "times",
                format!(
                    "{x:e} s is outside the record, which spans {first:e} … {last:e} s: give times within it"
                ),
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_frame_snaps_and_clamps() {
        let t = [0.0, 1.0, 2.0, 3.0];
        assert_eq!(nearest_frame(&t, -5.0), 0);
        assert_eq!(nearest_frame(&t, 0.4), 0);
        assert_eq!(nearest_frame(&t, 0.5), 0);
        assert_eq!(nearest_frame(&t, 0.6), 1);
        assert_eq!(nearest_frame(&t, 2.0), 2);
        assert_eq!(nearest_frame(&t, 9.0), 3);
    }

    #[test]
    fn first_crossing_interpolates() {
        let t = [0.0, 1.0, 2.0, 3.0];
        let y = [0.0, 0.0, 10.0, 10.0];
        assert!((first_crossing(&t, &y, 3.0).unwrap() - 1.3).abs() < 1e-12);
        assert!(first_crossing(&t, &y, 11.0).is_err());
        assert!(first_crossing(&t, &y, -1.0).is_err());
    }
}
