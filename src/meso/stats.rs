//! Small sample statistics shared by the mesoscale submodules.

/// Quantile `p ∈ [0, 1]` of sorted finite values by linear interpolation between order
/// statistics: Hyndman & Fan (1996) definition 7, `h = (n − 1) p`,
/// `Q = x[⌊h⌋] + (h − ⌊h⌋)(x[⌊h⌋+1] − x[⌊h⌋])` (the default of R and NumPy).
/// NaN for an empty slice.
///
/// Hyndman, R. J. & Fan, Y. (1996), "Sample quantiles in statistical packages",
/// The American Statistician 50(4), 361–365, doi:10.1080/00031305.1996.10473566.
pub(crate) fn quantile_sorted(sorted: &[f64], p: f64) -> f64 {
    let n = sorted.len();
    if n == 0 {
        return f64::NAN;
    }
    let h = (n - 1) as f64 * p.clamp(0.0, 1.0);
    let lo = h.floor() as usize;
    let hi = (lo + 1).min(n - 1);
    sorted[lo] + (h - lo as f64) * (sorted[hi] - sorted[lo])
}

/// Mean of finite values (NaN when empty).
pub(crate) fn mean(v: &[f64]) -> f64 {
    if v.is_empty() {
        f64::NAN
    } else {
        v.iter().sum::<f64>() / v.len() as f64
    }
}

/// Sample moments of a set of values: mean, standard deviation (n − 1), skewness
/// `g1 = m3 / m2^{3/2}` and excess kurtosis `g2 = m4 / m2² − 3` from the central moments
/// `m_k = Σ (x − x̄)^k / n` (the moment estimators of Joanes & Gill 1998, "Comparing measures
/// of sample skewness and kurtosis", J. R. Stat. Soc. D 47(1), 183–189,
/// doi:10.1111/1467-9884.00122; their sampling errors for a normal sample are √(6/n) and
/// √(24/n)).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Moments {
    pub mean: f64,
    pub std: f64,
    pub skewness: f64,
    pub kurtosis_excess: f64,
}

/// Two-pass moments (numerically stable for values far from zero).
pub(crate) fn moments(v: &[f64]) -> Moments {
    let n = v.len() as f64;
    let m = mean(v);
    let (mut m2, mut m3, mut m4) = (0.0, 0.0, 0.0);
    for &x in v {
        let d = x - m;
        let d2 = d * d;
        m2 += d2;
        m3 += d2 * d;
        m4 += d2 * d2;
    }
    let std = if v.len() > 1 {
        (m2 / (n - 1.0)).sqrt()
    } else {
        f64::NAN
    };
    let (m2, m3, m4) = (m2 / n, m3 / n, m4 / n);
    let (skewness, kurtosis_excess) = if m2 > 0.0 {
        (m3 / m2.powf(1.5), m4 / (m2 * m2) - 3.0)
    } else {
        (f64::NAN, f64::NAN)
    };
    Moments {
        mean: m,
        std,
        skewness,
        kurtosis_excess,
    }
}

/// Least-squares slope of `y` against `t` (NaN with fewer than two distinct times).
pub(crate) fn ls_slope(t: &[f64], y: &[f64]) -> f64 {
    let (mt, my) = (mean(t), mean(y));
    let sxx: f64 = t.iter().map(|x| (x - mt).powi(2)).sum();
    let sxy: f64 = t.iter().zip(y).map(|(x, v)| (x - mt) * (v - my)).sum();
    if sxx > 0.0 {
        sxy / sxx
    } else {
        f64::NAN
    }
}

/// Robust standard deviation `1.4826 · MAD` of values about their median (consistent for a
/// normal sample, and unmoved by a minority of outliers: Rousseeuw & Croux 1993, "Alternatives
/// to the median absolute deviation", JASA 88(424), 1273–1283, doi:10.2307/2291267).
/// Reorders `v`; NaN when empty.
pub(crate) fn robust_sigma(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    let med = select_median(v);
    for x in v.iter_mut() {
        *x = (*x - med).abs();
    }
    1.4826 * select_median(v)
}

/// Median by selection, O(n) (reorders `v`; the mean of the middle two for an even count).
pub(crate) fn select_median(v: &mut [f64]) -> f64 {
    let n = v.len();
    if n == 0 {
        return f64::NAN;
    }
    let k = n / 2;
    let (lower, mid, _) = v.select_nth_unstable_by(k, f64::total_cmp);
    let hi = *mid;
    if n % 2 == 1 {
        hi
    } else {
        let lo = lower.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        0.5 * (lo + hi)
    }
}

/// Centred 3-point moving average (the two ends average their two samples): the light
/// smoothing under the per-point shape tests, which divides white noise by √3 inside.
pub(crate) fn smooth3(v: &[f64], out: &mut Vec<f64>) {
    out.clear();
    let n = v.len();
    for i in 0..n {
        let a = i.saturating_sub(1);
        let b = (i + 2).min(n);
        out.push(v[a..b].iter().sum::<f64>() / (b - a) as f64);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantile_type_7() {
        let x = [1.0, 2.0, 3.0, 4.0];
        assert_eq!(quantile_sorted(&x, 0.0), 1.0);
        assert_eq!(quantile_sorted(&x, 1.0), 4.0);
        assert!((quantile_sorted(&x, 0.5) - 2.5).abs() < 1e-12);
        // h = 3 · 0.1 = 0.3.
        assert!((quantile_sorted(&x, 0.1) - 1.3).abs() < 1e-12);
        assert!(quantile_sorted(&[], 0.5).is_nan());
    }

    #[test]
    fn moments_of_a_small_set() {
        let m = moments(&[1.0, 2.0, 3.0, 4.0, 10.0]);
        assert!((m.mean - 4.0).abs() < 1e-12);
        // Σd² = 9+4+1+0+36 = 50 → std = √(50/4).
        assert!((m.std - 12.5f64.sqrt()).abs() < 1e-12);
        // m2 = 10, m3 = (−27−8−1+0+216)/5 = 36, m4 = (81+16+1+0+1296)/5 = 278.8.
        assert!((m.skewness - 36.0 / 10f64.powf(1.5)).abs() < 1e-12);
        assert!((m.kurtosis_excess - (278.8 / 100.0 - 3.0)).abs() < 1e-12);
    }

    #[test]
    fn medians_and_mad() {
        assert_eq!(select_median(&mut [3.0, 1.0, 2.0]), 2.0);
        assert_eq!(select_median(&mut [4.0, 1.0, 3.0, 2.0]), 2.5);
        // |x − 3| = 2,1,0,1,97 → MAD 1.
        let s = robust_sigma(&mut [1.0, 2.0, 3.0, 4.0, 100.0]);
        assert!((s - 1.4826).abs() < 1e-12);
    }

    #[test]
    fn smooth3_averages() {
        let mut out = Vec::new();
        smooth3(&[0.0, 3.0, 6.0, 0.0], &mut out);
        assert_eq!(out, vec![1.5, 3.0, 3.0, 3.0]);
    }
}
