//! Axis scales and tick choice: 1–2–5 steps on linear axes, decades on log axes, with as
//! many labels as fit without touching.

use crate::error::Result;

/// Maps data values to pixels along one axis.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Scale {
    /// Value at pixel `p0`.
    pub lo: f64,
    /// Value at pixel `p1`.
    pub hi: f64,
    pub log: bool,
    pub p0: f64,
    pub p1: f64,
}

impl Scale {
    fn t(&self, v: f64) -> f64 {
        if self.log {
            (v.log10() - self.lo.log10()) / (self.hi.log10() - self.lo.log10())
        } else {
            (v - self.lo) / (self.hi - self.lo)
        }
    }
    /// Pixel of value `v` (NaN for non-positive values on a log scale).
    pub fn px(&self, v: f64) -> f64 {
        self.p0 + self.t(v) * (self.p1 - self.p0)
    }
    /// The smaller and larger value of the scale.
    pub fn bounds(&self) -> (f64, f64) {
        (self.lo.min(self.hi), self.lo.max(self.hi))
    }
}

/// One tick: labelled ticks are major and get a grid line.
#[derive(Debug, Clone)]
pub(crate) struct Tick {
    pub value: f64,
    pub label: Option<String>,
    pub major: bool,
}

/// Replace ASCII minus by the typographic minus sign.
fn minus(s: String) -> String {
    if let Some(rest) = s.strip_prefix('-') {
        format!("\u{2212}{rest}")
    } else {
        s
    }
}

fn superscript(n: i32) -> String {
    n.to_string()
        .chars()
        .map(|c| match c {
            '-' => '⁻',
            '0' => '⁰',
            '1' => '¹',
            '2' => '²',
            '3' => '³',
            '4' => '⁴',
            '5' => '⁵',
            '6' => '⁶',
            '7' => '⁷',
            '8' => '⁸',
            _ => '⁹',
        })
        .collect()
}

/// `m×10ⁿ`, or `10ⁿ` when the mantissa is one.
fn power_label(mantissa: &str, exp: i32) -> String {
    if mantissa == "1" {
        format!("10{}", superscript(exp))
    } else {
        minus(format!("{mantissa}×10{}", superscript(exp)))
    }
}

/// Labels of linear ticks `values` spaced `step` apart.
fn linear_labels(values: &[f64], step: f64) -> Vec<String> {
    let max_abs = values.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
    let step_exp = step.log10().floor() as i32;
    if max_abs >= 1e5 || (max_abs > 0.0 && max_abs < 1e-3) {
        // Shared power of ten, each label written out: 1.5×10⁶.
        let exp = max_abs.log10().floor() as i32;
        let decimals = (exp - step_exp).max(0) as usize;
        values
            .iter()
            .map(|&v| {
                if v.abs() < step * 1e-6 {
                    "0".to_string()
                } else {
                    let m = v / 10f64.powi(exp);
                    power_label(&format!("{m:.decimals$}"), exp)
                }
            })
            .collect()
    } else {
        let decimals = (-step_exp).max(0) as usize;
        values
            .iter()
            .map(|&v| {
                let v = if v.abs() < step * 1e-6 { 0.0 } else { v };
                minus(format!("{v:.decimals$}"))
            })
            .collect()
    }
}

/// Ticks of a linear axis from `lo` to `hi` drawn over `len` px. `extent` gives the size
/// of the widest label along the axis; labels keep at least `gap` px apart.
pub(crate) fn linear(
    lo: f64,
    hi: f64,
    len: f64,
    gap: f64,
    extent: &dyn Fn(&[String]) -> Result<f64>,
) -> Result<Vec<Tick>> {
    const MAX_TICKS: usize = 10;
    let span = hi - lo;
    let base = 10f64.powf((span / 40.0).log10().floor());
    let mut fallback: Option<(Vec<f64>, f64)> = None;
    for k in 0..12 {
        let step = base * [1.0, 2.0, 5.0][k % 3] * 10f64.powi((k / 3) as i32);
        let first = (lo / step - 1e-9).ceil();
        let last = (hi / step + 1e-9).floor();
        if last < first {
            continue;
        }
        let values: Vec<f64> = (0..=((last - first) as usize))
            .map(|i| (first + i as f64) * step)
            .collect();
        if values.len() > MAX_TICKS * 3 {
            continue;
        }
        let spacing = step / span * len;
        let labels = linear_labels(&values, step);
        if values.len() >= 2 {
            fallback = Some((values.clone(), step));
        }
        if values.len() <= MAX_TICKS && spacing >= extent(&labels)? + gap {
            if values.len() >= 2 || fallback.is_none() {
                return Ok(to_ticks(values, labels));
            }
            break;
        }
    }
    let (values, step) = fallback.unwrap_or((vec![lo, hi], span));
    let labels = linear_labels(&values, step);
    Ok(to_ticks(values, labels))
}

fn to_ticks(values: Vec<f64>, labels: Vec<String>) -> Vec<Tick> {
    values
        .into_iter()
        .zip(labels)
        .map(|(value, l)| Tick {
            value,
            label: Some(l),
            major: true,
        })
        .collect()
}

/// Ticks of a log axis from `lo` to `hi` (both > 0) drawn over `len` px.
pub(crate) fn log(
    lo: f64,
    hi: f64,
    len: f64,
    gap: f64,
    extent: &dyn Fn(&[String]) -> Result<f64>,
) -> Result<Vec<Tick>> {
    let (l0, l1) = (lo.log10(), hi.log10());
    let px_per_decade = len / (l1 - l0);
    let d_lo = (l0 - 1e-9).ceil() as i32;
    let d_hi = (l1 + 1e-9).floor() as i32;
    let inside = |v: f64| v >= lo * (1.0 - 1e-9) && v <= hi * (1.0 + 1e-9);
    let mut ticks = Vec::new();
    let mut candidates: Vec<(f64, i32, u32)> = Vec::new(); // value, decade, mantissa
    for d in (d_lo - 1)..=d_hi {
        for m in 1..=9u32 {
            let v = f64::from(m) * 10f64.powi(d);
            if inside(v) {
                candidates.push((v, d, m));
            }
        }
    }
    // Which mantissas carry labels: decades when two or more are visible, else 1-2-5,
    // else every integer mantissa.
    let decades = candidates.iter().filter(|c| c.2 == 1).count();
    let sets: [&[u32]; 3] = [&[1], &[1, 2, 5], &[1, 2, 3, 4, 5, 6, 7, 8, 9]];
    let start = if decades >= 2 {
        0
    } else if candidates
        .iter()
        .filter(|c| [1, 2, 5].contains(&c.2))
        .count()
        >= 2
    {
        1
    } else {
        2
    };
    let set = sets[start];
    let labelled: Vec<(f64, i32, u32)> = candidates
        .iter()
        .copied()
        .filter(|c| set.contains(&c.2))
        .collect();
    let plain = labelled.iter().all(|c| c.0 >= 1e-2 && c.0 < 1e4);
    let label_of = |c: &(f64, i32, u32)| -> String {
        if plain {
            let decimals = (-c.1).max(0) as usize;
            format!("{:.decimals$}", c.0)
        } else {
            power_label(&c.2.to_string(), c.1)
        }
    };
    let labels: Vec<String> = labelled.iter().map(label_of).collect();
    // Thin the labels (every k-th) until they fit; the smallest spacing between labelled
    // ticks is the one that counts.
    let min_gap_px = labelled
        .windows(2)
        .map(|w| (w[1].0.log10() - w[0].0.log10()) * px_per_decade)
        .fold(f64::INFINITY, f64::min);
    let need = extent(&labels)? + gap;
    let mut every = 1usize;
    while labelled.len() > 1 && min_gap_px * (every as f64) < need && every < labelled.len() {
        every += 1;
    }
    for c in &candidates {
        if let Some(i) = labelled.iter().position(|l| l.0 == c.0) {
            let show = i % every == 0;
            ticks.push(Tick {
                value: c.0,
                label: show.then(|| labels[i].clone()),
                major: show || c.2 == 1,
            });
        } else {
            ticks.push(Tick {
                value: c.0,
                label: None,
                major: false,
            });
        }
    }
    Ok(ticks)
}

/// Ticks for a scale, labels measured by `extent`.
pub(crate) fn for_scale(
    s: &Scale,
    gap: f64,
    extent: &dyn Fn(&[String]) -> Result<f64>,
) -> Result<Vec<Tick>> {
    let (lo, hi) = s.bounds();
    let len = (s.p1 - s.p0).abs().max(1.0);
    if s.log {
        log(lo, hi, len, gap, extent)
    } else {
        linear(lo, hi, len, gap, extent)
    }
}

/// Range of the finite values (positive ones only on a log axis).
pub(crate) fn finite_range(values: impl Iterator<Item = f64>, log: bool) -> Option<(f64, f64)> {
    let mut r: Option<(f64, f64)> = None;
    for v in values {
        if !v.is_finite() || (log && v <= 0.0) {
            continue;
        }
        r = Some(match r {
            None => (v, v),
            Some((a, b)) => (a.min(v), b.max(v)),
        });
    }
    r
}

/// Widen a data range by `frac` of its span on each side (in log space on log axes); a
/// single value gets a range around it.
pub(crate) fn pad_range(lo: f64, hi: f64, log: bool, frac: f64) -> (f64, f64) {
    if log {
        let (a, b) = (lo.log10(), hi.log10());
        if b - a < 1e-12 {
            return (lo / 2.0, hi * 2.0);
        }
        let d = (b - a) * frac;
        (10f64.powf(a - d), 10f64.powf(b + d))
    } else {
        if hi - lo <= 1e-12 * lo.abs().max(hi.abs()) {
            if lo == 0.0 {
                return (-1.0, 1.0);
            }
            let d = 0.1 * lo.abs();
            return (lo - d, hi + d);
        }
        let d = (hi - lo) * frac;
        (lo - d, hi + d)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn five_px(labels: &[String]) -> Result<f64> {
        Ok(labels
            .iter()
            .map(|l| 10.0 * l.chars().count() as f64)
            .fold(0.0, f64::max))
    }

    #[test]
    fn linear_ticks_are_nice() {
        let t = linear(0.0, 2000.0, 800.0, 20.0, &five_px).unwrap_or_default();
        let v: Vec<f64> = t.iter().map(|t| t.value).collect();
        assert!(v.len() >= 4 && v.len() <= 10, "{v:?}");
        let labels: Vec<String> = t.iter().filter_map(|t| t.label.clone()).collect();
        assert!(labels.contains(&"1000".to_string()), "{labels:?}");
    }

    #[test]
    fn negative_labels_use_minus_sign() {
        let t = linear(-1.0, 1.0, 400.0, 20.0, &five_px).unwrap_or_default();
        assert!(t.iter().any(|t| t.label.as_deref() == Some("\u{2212}1.0")));
    }

    #[test]
    fn log_ticks_at_decades() {
        let t = log(1e5, 1e8, 600.0, 20.0, &five_px).unwrap_or_default();
        let labels: Vec<String> = t.iter().filter_map(|t| t.label.clone()).collect();
        assert_eq!(labels, vec!["10⁵", "10⁶", "10⁷", "10⁸"]);
        let t = log(1.0, 100.0, 600.0, 20.0, &five_px).unwrap_or_default();
        let labels: Vec<String> = t.iter().filter_map(|t| t.label.clone()).collect();
        assert_eq!(labels, vec!["1", "10", "100"]);
        let t = log(2.0e9, 9.0e9, 600.0, 20.0, &five_px).unwrap_or_default();
        let labels: Vec<String> = t.iter().filter_map(|t| t.label.clone()).collect();
        assert_eq!(labels, vec!["2×10⁹", "5×10⁹"]);
    }
}
