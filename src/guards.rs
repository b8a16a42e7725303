//! Plausibility guards: the field's ranges for physical inputs and results, and the unit slip
//! a value outside them most likely is.
//!
//! A plate-impact experiment lives in a narrow corner of the SI scales: samples of 0.1–100
//! mm, densities of 100–25,000 kg/m³, frames 1 ns–1 ms apart, records shorter than a
//! millisecond, free-surface velocities of 1 m/s–20 km/s. A number outside is far more often
//! a value in mm, µs, g/cm³ or GPa than a real outlier, and the chain would turn it into a
//! confident wrong result (a 6.89 "m" sample gives Us = 3.5 × 10⁶ m/s). Each check here
//! returns `Err` with a message naming the quantity, its range and the unit slip that would
//! bring it into range ("did you mean 6.89e-3 m (mm)?"); callers refuse the input with it
//! (exit code 2) unless the user passed `--no-guards`. Checks of a result that can be
//! legitimate (a shock velocity 12 % off the stated Hugoniot) are warnings instead
//! ([`hugoniot_consistency`]).

use crate::{Error, Result};

/// One plausible range of a quantity in SI units, with the usual unit slips.
#[derive(Debug, Clone, Copy)]
pub struct Range {
    /// Name as the user wrote it (flag or key).
    pub name: &'static str,
    /// SI unit symbol.
    pub unit: &'static str,
    /// Smallest plausible value.
    pub min: f64,
    /// Largest plausible value.
    pub max: f64,
    /// Human form of the range, e.g. "0.1 mm – 100 mm".
    pub range_text: &'static str,
    /// Unit slips: (factor from the slipped unit to SI, the slipped unit's name).
    pub slips: &'static [(f64, &'static str)],
}

/// Sample thickness.
pub const THICKNESS: Range = Range {
    name: "thickness",
    unit: "m",
    min: 1e-4,
    max: 0.1,
    range_text: "0.1 mm – 100 mm",
    slips: &[(1e-3, "mm"), (1e-6, "µm"), (1e-2, "cm")],
};

/// Initial density.
pub const DENSITY: Range = Range {
    name: "rho0",
    unit: "kg/m³",
    min: 100.0,
    max: 25_000.0,
    range_text: "100 – 25,000 kg/m³",
    slips: &[(1e3, "g/cm³")],
};

/// Time between frames.
pub const FRAME_INTERVAL: Range = Range {
    name: "frame_interval_s",
    unit: "s",
    min: 1e-9,
    max: 1e-3,
    range_text: "1 ns – 1 ms",
    slips: &[(1e-6, "µs"), (1e-9, "ns"), (1e-3, "ms")],
};

/// Duration of a velocity or displacement record (last time − first time): the range and
/// slips of [`FRAME_INTERVAL`].
pub const RECORD_SPAN: Range = Range {
    name: "record duration",
    ..FRAME_INTERVAL
};

/// Plateau free-surface (or particle) velocity.
pub const VELOCITY: Range = Range {
    name: "velocity",
    unit: "m/s",
    min: 1.0,
    max: 20_000.0,
    range_text: "1 m/s – 20 km/s",
    slips: &[(1e3, "km/s or mm/µs"), (1e-3, "mm/s")],
};

/// Shock velocity.
pub const SHOCK_VELOCITY: Range = Range {
    name: "shock velocity",
    unit: "m/s",
    min: 100.0,
    max: 30_000.0,
    range_text: "100 m/s – 30 km/s",
    slips: &[(1e3, "km/s or mm/µs")],
};

/// Shock stress.
pub const STRESS: Range = Range {
    name: "stress",
    unit: "Pa",
    min: 1e5,
    max: 1e12,
    range_text: "0.1 MPa – 1 TPa",
    slips: &[(1e9, "GPa"), (1e6, "MPa")],
};

/// Rise time.
pub const RISE_TIME: Range = Range {
    name: "rise time",
    unit: "s",
    min: 1e-12,
    max: 1e-3,
    range_text: "1 ps – 1 ms",
    slips: &[(1e-9, "ns"), (1e-6, "µs")],
};

/// Strain rate.
pub const STRAIN_RATE: Range = Range {
    name: "strain rate",
    unit: "1/s",
    min: 1.0,
    max: 1e11,
    range_text: "1 – 10¹¹ 1/s",
    slips: &[(1e6, "1/µs")],
};

/// Side of the macroscale averaging window.
pub const WINDOW: Range = Range {
    name: "window_m",
    unit: "m",
    min: 1e-5,
    max: 0.2,
    range_text: "10 µm – 200 mm",
    slips: &[(1e-3, "mm"), (1e-6, "µm")],
};

impl Range {
    /// `Ok` when `value` lies in the range; otherwise the message, with the unit slip that
    /// brings it into range when there is one.
    pub fn check(&self, value: f64) -> std::result::Result<(), String> {
        self.detail(value)
            .map_err(|d| format!("{} = {d}", self.name))
    }

    /// [`Range::check`] as the crate's error: "invalid NAME: VALUE UNIT is outside …".
    pub fn require(&self, value: f64) -> Result<()> {
        self.detail(value)
            .map_err(|d| Error::invalid(self.name.to_string(), d))
    }

    /// The message without the quantity's name.
    fn detail(&self, value: f64) -> std::result::Result<(), String> {
        if !value.is_finite() {
            return Err(format!("{value} is not a finite number"));
        }
        let mag = value.abs();
        if mag >= self.min && mag <= self.max {
            return Ok(());
        }
        let mut msg = format!(
            "{} {} is outside the plausible range {}",
            fmt_g(value),
            self.unit,
            self.range_text
        );
        if let Some((f, u)) = self
            .slips
            .iter()
            .find(|(f, _)| (mag * f) >= self.min && (mag * f) <= self.max)
        {
            msg.push_str(&format!(
                ": did you mean {} {} ({} {u})?",
                fmt_g(value * f),
                self.unit,
                fmt_g(value)
            ));
        }
        msg.push_str(" (values are in SI units; --no-guards accepts it as it is)");
        Err(msg)
    }
}

/// A number in the shortest of plain or scientific notation (`6.89`, `6.89e-3`, `3.5e6`).
pub fn fmt_g(v: f64) -> String {
    if v == 0.0 || !v.is_finite() {
        return format!("{v}");
    }
    let a = v.abs();
    if (1e-2..1e5).contains(&a) {
        let s = format!("{:.6}", v);
        let s = s.trim_end_matches('0').trim_end_matches('.');
        s.to_string()
    } else {
        let s = format!("{:.6e}", v);
        // 6.890000e-3 → 6.89e-3
        match s.split_once('e') {
            Some((m, e)) => {
                let m = m.trim_end_matches('0').trim_end_matches('.');
                format!("{m}e{e}")
            }
            None => s,
        }
    }
}

/// The measured shock velocity against the Hugoniot `C0 + S·up` the user stated.
///
/// Returns `Err` (a refusal) when they differ by more than a factor 1.5 — a thickness,
/// contact time or frame time off by far more than any material's scatter — and `Ok(Some)`
/// (a warning) beyond 10 %. Both name the likely causes.
pub fn hugoniot_consistency(
    us_mps: f64,
    up_mps: f64,
    c0_mps: f64,
    s: f64,
) -> std::result::Result<Option<String>, String> {
    let expected = c0_mps + s * up_mps;
    if !(us_mps.is_finite() && expected > 0.0) {
        return Ok(None);
    }
    let ratio = us_mps / expected;
    let text = format!(
        "shock velocity {:.0} m/s is {:+.0} % from the stated Hugoniot C0 + S·up = {:.0} + {}·{:.1} = {:.0} m/s",
        us_mps,
        (ratio - 1.0) * 100.0,
        c0_mps,
        fmt_g(s),
        up_mps,
        expected
    );
    let causes = "check the thickness, the contact time (--contact-time) and the time of frame 0 \
                  (first_frame_time_s), or the C0 and S given";
    if !(1.0 / 1.5..=1.5).contains(&ratio) {
        Err(format!("{text}: {causes} (--no-guards accepts it)"))
    } else if (ratio - 1.0).abs() > 0.10 {
        Ok(Some(format!("{text}: {causes}")))
    } else {
        Ok(None)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_name_the_slip() {
        let e = THICKNESS.check(6.89).unwrap_err();
        assert!(e.contains("did you mean 6.89e-3 m (6.89 mm)?"), "{e}");
        assert!(THICKNESS.check(6.89e-3).is_ok());
        let e = DENSITY.check(1.48).unwrap_err();
        assert!(e.contains("did you mean 1480 kg/m³ (1.48 g/cm³)?"), "{e}");
        let e = FRAME_INTERVAL.check(0.1).unwrap_err();
        assert!(e.contains("did you mean 1e-7 s (0.1 µs)?"), "{e}");
        let e = STRESS.check(2.6).unwrap_err();
        assert!(e.contains("(2.6 GPa)"), "{e}");
        let e = RISE_TIME.check(250.0).unwrap_err();
        assert!(e.contains("did you mean 2.5e-7 s (250 ns)?"), "{e}");
        assert!(VELOCITY.check(f64::NAN).is_err());
        // Out of range with no slip that fits: the range alone.
        let e = THICKNESS.check(1e9).unwrap_err();
        assert!(!e.contains("did you mean"), "{e}");
    }

    #[test]
    fn hugoniot_thresholds() {
        // C0 = 2600, S = 1.5, up = 372: expected 3158 m/s.
        assert_eq!(hugoniot_consistency(3200.0, 372.0, 2600.0, 1.5), Ok(None));
        assert!(matches!(
            hugoniot_consistency(3600.0, 372.0, 2600.0, 1.5),
            Ok(Some(_))
        ));
        assert!(hugoniot_consistency(5850.0, 372.0, 2600.0, 1.5).is_err());
        assert!(hugoniot_consistency(2000.0, 372.0, 2600.0, 1.5).is_err());
    }

    #[test]
    fn fmt_g_is_short() {
        assert_eq!(fmt_g(6.89e-3), "6.89e-3");
        assert_eq!(fmt_g(1480.0), "1480");
        assert_eq!(fmt_g(3.5e6), "3.5e6");
        assert_eq!(fmt_g(0.1), "0.1");
    }
}
