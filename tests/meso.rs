//! Mesoscale statistics on constructed fields with known answers: a Gaussian field (moments
//! and percentiles), erf point traces with drawn arrival times (arrival spread), double fronts
//! (shock trains), overshoot, transverse fields with a known peak, relaxation and noise, times
//! of interest on an analytic profile, and the configuration errors.
mod common;

use common::*;
use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, Normal, StandardNormal};
use rand_xoshiro::Xoshiro256PlusPlus;
use shockdic::meso::{
    self, analyze, check_times, frame_histogram, heterogeneity, nearest_frame, point_traces,
    times_of_interest, transverse, Bins, Fields, MesoConfig, MultiFront, PointStatus,
    VelocityField,
};
use shockdic::metrics::{self, MetricsConfig, ShockMetrics};

/// Standard normal quantiles Φ⁻¹(p) (to 10 digits).
const Z01: f64 = -2.326_347_874_0;
const Z05: f64 = -1.644_853_627_0;
const Z30: f64 = -0.524_400_512_7;
const Z95: f64 = 1.644_853_627_0;

/// Sampling errors are allowed up to this many standard errors: a false failure is a ~6e-5
/// event per comparison.
const SIGMAS: f64 = 4.0;

fn phi(z: f64) -> f64 {
    (-0.5 * z * z).exp() / (2.0 * std::f64::consts::PI).sqrt()
}

/// An `nx × ny` grid, spacing `dx_m`, all points valid, with `vz[frame][point]`.
fn grid_fields(nx: usize, ny: usize, dx_m: f64, t_s: Vec<f64>, vz: Vec<f64>) -> Fields {
    let np = nx * ny;
    Fields {
        valid: vec![true; t_s.len() * np],
        t_s,
        grid: [ny, nx],
        x_m: (0..np).map(|p| (p % nx) as f64 * dx_m).collect(),
        y_m: (0..np).map(|p| (p / nx) as f64 * dx_m).collect(),
        vz_mps: vz,
        vz_filtered_mps: None,
        vx_mps: None,
        vy_mps: None,
    }
}

/// `H/2 (1 + erf(...))` with 10 % point `t10` and 10–90 time `rise`, at time `x`.
fn erf_at(x: f64, h: f64, t10: f64, rise: f64) -> f64 {
    let s = rise / (2.0 * Z90);
    let tm = t10 + Z90 * s;
    0.5 * h * (1.0 + libm::erf((x - tm) / (std::f64::consts::SQRT_2 * s)))
}

/// `[frame][point]` from one record per point.
fn frames_from_points(records: &[Vec<f64>]) -> Vec<f64> {
    let (np, nt) = (records.len(), records[0].len());
    let mut v = vec![0.0; nt * np];
    for (p, r) in records.iter().enumerate() {
        for (f, x) in r.iter().enumerate() {
            v[f * np + p] = *x;
        }
    }
    v
}

/// Shock metrics of the spatial-mean profile of `fields` (the macroscale profile).
fn macro_metrics(fields: &Fields) -> (Vec<f64>, ShockMetrics) {
    let np = fields.points();
    let mean: Vec<f64> = (0..fields.frames())
        .map(|f| fields.vz_mps[f * np..(f + 1) * np].iter().sum::<f64>() / np as f64)
        .collect();
    let m = metrics::analyze(
        &fields.t_s,
        &mean,
        &MetricsConfig::new(7e-3, RHO0_COMPOSITE),
    )
    .expect("macroscale metrics");
    (mean, m)
}

#[test]
fn gaussian_field_moments_and_percentiles() {
    let (nx, ny) = (200, 200);
    let n = nx * ny;
    let (mu, s) = (450.0, 0.1);
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(11);
    let mut vz: Vec<f64> = (0..n)
        .map(|_| 2.0 * rng.sample::<f64, _>(StandardNormal))
        .collect(); // frame 0: noise about zero, before arrival
    vz.extend((0..n).map(|_| mu * (1.0 + s * rng.sample::<f64, _>(StandardNormal))));
    let fields = grid_fields(nx, ny, 68e-6, vec![0.0, 1e-6], vz);
    let h = frame_histogram(&fields, VelocityField::Vz, 1, &Bins::default()).unwrap();
    let nf = n as f64;

    assert_eq!(h.n_points, n);
    assert_eq!(h.counts.iter().sum::<u64>(), n as u64);
    assert_eq!(h.bin_edges.len(), h.counts.len() + 1);
    assert!((20..=100).contains(&h.counts.len()));
    // Mean of n normal values: standard error μ s / √n.
    assert!((h.mean_mps - mu).abs() < SIGMAS * mu * s / nf.sqrt());
    // Sample standard deviation of a normal sample: standard error σ / √(2n).
    assert!(
        (h.std_normalized - s).abs() < SIGMAS * s / (2.0 * nf).sqrt(),
        "{}",
        h.std_normalized
    );
    // Skewness and excess kurtosis of a normal sample: standard errors √(6/n), √(24/n).
    assert!(
        h.skewness.abs() < SIGMAS * (6.0 / nf).sqrt(),
        "{}",
        h.skewness
    );
    assert!(
        h.kurtosis_excess.abs() < SIGMAS * (24.0 / nf).sqrt(),
        "{}",
        h.kurtosis_excess
    );
    // Percentiles of v / v̄ ≈ 1 + s z_p. Standard error of a sample quantile:
    // √(p(1−p)/n) / f(q_p), f the density; in units of v̄ that is s √(p(1−p)/n) / φ(z_p),
    // plus s/√n from dividing by the sample mean.
    for (p, z, got) in [
        (0.01, Z01, h.p01),
        (0.05, Z05, h.p05),
        (0.50, 0.0, h.p50),
        (0.95, Z95, h.p95),
        (0.99, -Z01, h.p99),
    ] {
        let se_q = s * (p * (1.0 - p) / nf).sqrt() / phi(z);
        let se = (se_q * se_q + s * s / nf).sqrt();
        assert!(
            (got - (1.0 + s * z)).abs() < SIGMAS * se,
            "p{p}: {got} vs {}",
            1.0 + s * z
        );
    }
    // The frame before arrival is NaN in the heterogeneity series, the other ≈ s.
    let het = heterogeneity(&fields, VelocityField::Vz).unwrap();
    assert!(het.std_normalized[0].is_nan());
    assert!((het.std_normalized[1] - h.std_normalized).abs() < 1e-12);
    // ... and refused as a histogram.
    assert!(frame_histogram(&fields, VelocityField::Vz, 0, &Bins::default()).is_err());
    assert!(frame_histogram(&fields, VelocityField::VzFiltered, 1, &Bins::default()).is_err());
}

#[test]
fn times_of_interest_on_an_erf_profile() {
    // u = H/2 (1 + erf((t − tm)/(√2 s))) reaches f·H at tm + s Φ⁻¹(f).
    let t = times(800, 10e-9);
    let (h, t10, rise) = (746.0, 2.0e-6, 600e-9);
    let u = erf_profile(&t, h, t10, rise);
    let mut m = metrics::analyze(&t, &u, &MetricsConfig::new(7e-3, RHO0_COMPOSITE)).unwrap();
    // Hand-set plateau so the expected times are exact.
    m.hugoniot_ufs_mps = h;
    m.plateau.start_s = 3.5e-6;
    m.plateau.end_s = 7.5e-6;
    let s = rise / (2.0 * Z90);
    let tm = t10 + Z90 * s;
    let got = times_of_interest(&t, &u, &m).unwrap();
    let want = [
        ("rise_30", tm + s * Z30),
        ("rise_70", tm - s * Z30),
        ("rounding_95", tm + s * Z95),
        ("plateau_mid", 5.5e-6),
    ];
    // Linear interpolation between samples dt apart errs by ≤ dt²/8·|u''/u'| = dt²|z|/(8 s)
    // < 0.1 ns here.
    const TIME_TOL_S: f64 = 0.5e-9;
    assert_eq!(got.len(), 4);
    for (g, (label, tw)) in got.iter().zip(want) {
        assert_eq!(g.label, label);
        assert!(
            (g.time_s - tw).abs() < TIME_TOL_S,
            "{label}: {} vs {tw}",
            g.time_s
        );
    }
    // Snapping to a coarser frame set.
    let frames: Vec<f64> = (0..80).map(|i| i as f64 * 100e-9).collect();
    // rise_30 is at 2.177 µs.
    assert_eq!(nearest_frame(&frames, got[0].time_s), 22);
    // A profile already above 30 % at its start has no rise to cut.
    assert!(times_of_interest(&t[300..], &u[300..], &m).is_err());
}

#[test]
fn arrival_spread_of_drawn_arrival_times() {
    // 10 000 erf rises (400 m/s, 10–90 in 500 ns = 10 frames) whose arrivals are drawn from
    // N(2.5 µs, 60 ns).
    let (nx, ny) = (100, 100);
    let n = nx * ny;
    let t = times(128, 50e-9);
    let (h, rise, sd) = (400.0, 500e-9, 60e-9);
    let drawn = Normal::new(2.5e-6, sd).unwrap();
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(5);
    let t10: Vec<f64> = (0..n).map(|_| drawn.sample(&mut rng)).collect();
    let records: Vec<Vec<f64>> = t10
        .iter()
        .map(|&a| t.iter().map(|&x| erf_at(x, h, a, rise)).collect())
        .collect();
    let fields = grid_fields(nx, ny, 68e-6, t.clone(), frames_from_points(&records));
    let cfg = MesoConfig::default();
    let tr = point_traces(&fields, VelocityField::Vz, h, &cfg).unwrap();

    assert_eq!(tr.counts.estimated, n, "{:?}", tr.counts);
    assert_eq!(tr.arrival.points, n);
    // Per point, the interpolated 10 % crossing errs by ≤ dt²/8·|z|/s = 2.1 ns (z = 1.28,
    // s = 195 ns); a width of two percentiles by at most twice that.
    const INTERP_S: f64 = 2.1e-9;
    let mut sorted = t10.clone();
    sorted.sort_by(f64::total_cmp);
    let q = |p: f64| {
        let hh = (n - 1) as f64 * p;
        let k = hh.floor() as usize;
        sorted[k] + (hh - k as f64) * (sorted[k + 1] - sorted[k])
    };
    let a = &tr.arrival;
    assert!((a.p05_p95_s - (q(0.95) - q(0.05))).abs() < 2.0 * INTERP_S);
    assert!((a.p10_p90_s - (q(0.90) - q(0.10))).abs() < 2.0 * INTERP_S);
    assert!((a.min_max_s - (sorted[n - 1] - sorted[0])).abs() < 2.0 * INTERP_S);
    assert!((a.median_s - q(0.5)).abs() < INTERP_S);
    // Against the distribution: the p05–p95 width of N(·, sd) is 2·1.645·sd; a sample
    // quantile has standard error √(p(1−p)/n)/f(q_p), and the two ends are nearly independent.
    let se_q = (0.05f64 * 0.95 / n as f64).sqrt() / (phi(Z95) / sd);
    let se_w = std::f64::consts::SQRT_2 * se_q;
    assert!(
        (a.p05_p95_s - 2.0 * Z95 * sd).abs() < SIGMAS * se_w + 2.0 * INTERP_S,
        "{} vs {}",
        a.p05_p95_s,
        2.0 * Z95 * sd
    );
    // Single noise-free fronts: no trains, no overshoot; the rise times are the erf's.
    assert_eq!(tr.multi_front_fraction, 0.0);
    assert_eq!(tr.overshoot.fraction, 0.0);
    assert!(tr.overshoot.median_time_s.is_nan());
    assert!((tr.rise_time.median_s - rise).abs() < 2.0 * INTERP_S);
    // Per-point maps carry the same numbers.
    let k = 4321;
    assert!((tr.maps.arrival_time_s[k] - t10[k]).abs() < INTERP_S);
    assert_eq!(tr.maps.status[k], PointStatus::Estimated);

    // The sample of points: 100, reproducible, different for another seed.
    assert_eq!(tr.points.len(), 100);
    let again = point_traces(&fields, VelocityField::Vz, h, &cfg).unwrap();
    let idx = |p: &meso::PointTraces| p.points.iter().map(|s| s.index).collect::<Vec<_>>();
    assert_eq!(idx(&tr), idx(&again));
    let other = point_traces(
        &fields,
        VelocityField::Vz,
        h,
        &MesoConfig {
            seed: 1,
            ..cfg.clone()
        },
    )
    .unwrap();
    assert_ne!(idx(&tr), idx(&other));
    let p = &tr.points[17];
    assert_eq!(p.vz_mps.len(), t.len());
    assert_eq!(p.vz_mps[60], records[p.index][60]);
    assert!((p.arrival_time_s - t10[p.index]).abs() < INTERP_S);
}

/// `n` erf records (`h`, 10–90 `rise`) with arrivals from N(2.5 µs, 60 ns), noise `sigma`; the
/// points in `double` get two half-height fronts 800 ns apart instead.
fn front_records(n: usize, double: &[bool], sigma: f64, seed: u64) -> (Vec<f64>, Vec<Vec<f64>>) {
    let t = times(128, 50e-9);
    let h = 400.0;
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let arrive = Normal::new(2.5e-6, 60e-9).unwrap();
    let noise = Normal::new(0.0, sigma).unwrap();
    let records = (0..n)
        .map(|p| {
            let a = arrive.sample(&mut rng);
            let rise = rng.random_range(300e-9..800e-9);
            t.iter()
                .map(|&x| {
                    let clean = if double[p] {
                        erf_at(x, 0.5 * h, a, 200e-9) + erf_at(x, 0.5 * h, a + 800e-9, 200e-9)
                    } else {
                        erf_at(x, h, a, rise)
                    };
                    clean + noise.sample(&mut rng)
                })
                .collect()
        })
        .collect();
    (t, records)
}

#[test]
fn double_fronts_give_the_multi_front_fraction() {
    let (nx, ny) = (100, 60);
    let n = nx * ny;
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(9);
    let double: Vec<bool> = (0..n).map(|_| rng.random_bool(0.3)).collect();
    let k = double.iter().filter(|&&d| d).count();
    // 1 % noise: a stall is a ≥ 5 σ event on a single front, a missed one as rare.
    let (t, records) = front_records(n, &double, 4.0, 21);
    let fields = grid_fields(nx, ny, 68e-6, t, frames_from_points(&records));
    let tr = point_traces(&fields, VelocityField::Vz, 400.0, &MesoConfig::default()).unwrap();
    assert_eq!(tr.counts.estimated, n, "{:?}", tr.counts);
    assert_eq!(tr.counts.multi_front_undetermined, 0);
    // No point misclassified: at this noise either error is a > 5 σ event per point.
    let wrong = (0..n)
        .filter(|&p| (tr.maps.multi_front[p] == MultiFront::Several) != double[p])
        .count();
    assert_eq!(wrong, 0, "{wrong} points misclassified");
    assert_eq!(tr.counts.multi_front, k);
    assert!((tr.multi_front_fraction - k as f64 / n as f64).abs() < 1e-12);

    // Single fronts with noise: none.
    let single = vec![false; n];
    let (t, records) = front_records(n, &single, 4.0, 22);
    let fields = grid_fields(nx, ny, 68e-6, t, frames_from_points(&records));
    let tr = point_traces(&fields, VelocityField::Vz, 400.0, &MesoConfig::default()).unwrap();
    assert_eq!(tr.counts.estimated, n, "{:?}", tr.counts);
    assert_eq!(tr.multi_front_fraction, 0.0);
}

#[test]
fn overshoot_fraction_and_time() {
    // A fifth of the points rise to 1.25 H and stay there 1 µs before settling at H.
    let (nx, ny) = (80, 50);
    let n = nx * ny;
    let t = times(128, 50e-9);
    let (h, rise) = (400.0, 500e-9);
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(31);
    let arrive = Normal::new(2.5e-6, 60e-9).unwrap();
    let noise = Normal::new(0.0, 4.0).unwrap();
    let mut expected_times = Vec::new();
    let mut over = vec![false; n];
    let records: Vec<Vec<f64>> = (0..n)
        .map(|p| {
            let a = arrive.sample(&mut rng);
            over[p] = rng.random_bool(0.2);
            let top = if over[p] { 1.25 * h } else { h };
            if over[p] {
                // 1.1 H = 0.88 of the rise to 1.25 H: tm + s Φ⁻¹(0.88).
                let s = rise / (2.0 * Z90);
                expected_times.push(a + Z90 * s + s * 1.174_986_792_3);
            }
            t.iter()
                .map(|&x| {
                    let up = erf_at(x, top, a, rise);
                    let settle = if over[p] {
                        -erf_at(x, top - h, a + 1.0e-6, rise)
                    } else {
                        0.0
                    };
                    up + settle + noise.sample(&mut rng)
                })
                .collect()
        })
        .collect();
    let k = over.iter().filter(|&&o| o).count();
    let fields = grid_fields(nx, ny, 68e-6, t, frames_from_points(&records));
    let tr = point_traces(&fields, VelocityField::Vz, h, &MesoConfig::default()).unwrap();
    // The level is 40 m/s (> 15 smoothed-noise σ) from both populations' plateaus: no point is
    // mistaken.
    assert_eq!(tr.overshoot.points, k);
    assert!((tr.overshoot.fraction - k as f64 / n as f64).abs() < 1e-12);
    assert!((tr.overshoot.level_mps - 1.1 * h).abs() < 1e-9);
    expected_times.sort_by(f64::total_cmp);
    let want = expected_times[expected_times.len() / 2];
    // The 3-point mean moves a crossing on the curved rise by dt²/3·|z|/s ≈ 5 ns; noise adds
    // ≈ 5 ns per point, ≪ 1 ns on the median.
    const OVERSHOOT_TIME_TOL_S: f64 = 10e-9;
    assert!(
        (tr.overshoot.median_time_s - want).abs() < OVERSHOOT_TIME_TOL_S,
        "{} vs {want}",
        tr.overshoot.median_time_s
    );
}

/// Transverse field: Vz an erf rise (500 m/s at 2 µs); in-plane speed `speed(t) · f_p` in a
/// random direction per point, plus Gaussian noise `sigma` in each component.
fn transverse_fields(
    nx: usize,
    ny: usize,
    speed: impl Fn(f64) -> f64,
    factor: impl Fn(usize) -> f64,
    sigma: f64,
    seed: u64,
) -> Fields {
    let t = times(128, 50e-9);
    let np = nx * ny;
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let theta: Vec<f64> = (0..np)
        .map(|_| rng.random_range(0.0..std::f64::consts::TAU))
        .collect();
    let noise = Normal::new(0.0, sigma.max(1e-300)).unwrap();
    let mut noisy = |v: f64| {
        if sigma > 0.0 {
            v + noise.sample(&mut rng)
        } else {
            v
        }
    };
    let (mut vz, mut vx, mut vy) = (vec![], vec![], vec![]);
    for &x in &t {
        let a = speed(x);
        for (p, th) in theta.iter().enumerate() {
            vz.push(erf_at(x, 500.0, 2.0e-6, 300e-9));
            vx.push(noisy(a * factor(p) * th.cos()));
            vy.push(noisy(a * factor(p) * th.sin()));
        }
    }
    let mut f = grid_fields(nx, ny, 0.1e-3, t, vz);
    f.vx_mps = Some(vx);
    if ny > 1 {
        f.vy_mps = Some(vy);
    }
    f
}

#[test]
fn transverse_peak_and_linear_relaxation() {
    // Mean speed 0 until 2.0 µs, up to 20 m/s at 2.5 µs, down at 2e7 m/s² to 10 m/s at the
    // plateau's start (3.0 µs), then flat. Point factors 1 ± 0.3 in a checkerboard (mean 1).
    let (peak, t_peak, slope, t_start) = (20.0, 2.5e-6, -2e7, 3.0e-6);
    let relaxed = peak + slope * (t_start - t_peak);
    let speed = |x: f64| {
        if x < 2.0e-6 {
            0.0
        } else if x < t_peak {
            peak * (x - 2.0e-6) / (t_peak - 2.0e-6)
        } else if x < t_start {
            peak + slope * (x - t_peak)
        } else {
            relaxed
        }
    };
    let (nx, ny) = (60, 60);
    let checker = move |p: usize| if (p % nx + p / nx) % 2 == 0 { 1.3 } else { 0.7 };
    let fields = transverse_fields(nx, ny, speed, checker, 0.0, 3);
    let times_s = [2.25e-6, 2.5e-6, 4.0e-6];
    let tr = transverse(&fields, &times_s, (t_start, 6.0e-6), 500.0, 2e-3)
        .unwrap()
        .unwrap();
    // Noise-free and exactly piecewise linear on the frames: only rounding remains.
    const EXACT_REL: f64 = 1e-9;
    let close = |a: f64, b: f64| (a - b).abs() <= EXACT_REL * b.abs().max(1.0);
    assert_eq!(tr.components, 2);
    assert!(close(tr.peak_mps, peak), "{}", tr.peak_mps);
    assert!(close(tr.peak_time_s, t_peak), "{}", tr.peak_time_s);
    assert!(close(tr.relaxed_mps, relaxed), "{}", tr.relaxed_mps);
    let s = tr.relaxation_slope_mps2.unwrap();
    // Least squares over 11 collinear points: rounding of t and T only.
    assert!((s - slope).abs() < 1e-6 * slope.abs(), "{s}");
    assert!(close(tr.peak_percent_of_plateau, 100.0 * peak / 500.0));
    // No noise: zero floor, and the corrected RMS is the raw one, √(1 + 0.3²) × the mean.
    assert_eq!(tr.noise_sigma_vx_mps, Some(0.0));
    assert_eq!(tr.noise_floor_mps, Some(0.0));
    assert!(close(tr.peak_rms_mps, peak * (1.09f64).sqrt()));
    assert!(close(tr.peak_corrected_mps.unwrap(), tr.peak_rms_mps));
    // Maps and line at the times; the checkerboard ripple along the centre row is 0.3 × the
    // local mean speed less 1/21 of it (the 21-point running mean holds one more point of the
    // centre's kind).
    assert_eq!(tr.maps_mps.len(), 3);
    // Rows 29 and 30 are equally near the middle (2.95 mm).
    assert!([29, 30].contains(&tr.line_row), "{}", tr.line_row);
    assert_eq!(tr.line_points.len(), nx);
    for (i, &x) in times_s.iter().enumerate() {
        let r = tr.ripple_rms_mps[i];
        let want = 0.3 * speed(x);
        assert!(
            (r - want * 20.0 / 21.0).abs() <= EXACT_REL * want,
            "{x}: {r} vs {want}"
        );
    }
    let p = 61;
    assert!(close(tr.maps_mps[1][p], peak * checker(p)));
}

#[test]
fn transverse_noise_floor_and_bias_correction() {
    // True in-plane speed 10 m/s in a random direction everywhere after 2.3 µs; noise
    // σ = 3 m/s in Vx and Vy at every frame.
    let (nx, ny, sigma, mu) = (200, 200, 3.0, 10.0);
    let n = (nx * ny) as f64;
    let speed = |x: f64| if x < 2.3e-6 { 0.0 } else { mu };
    let fields = transverse_fields(nx, ny, speed, |_| 1.0, sigma, 4);
    let tr = transverse(&fields, &[4.0e-6], (3.0e-6, 6.0e-6), 500.0, 2e-3)
        .unwrap()
        .unwrap();
    // The frames before the mean Vz reaches 2 % of 500 m/s (erf at 2 µs, 10–90 in 300 ns).
    assert!(tr.noise_frames >= 30, "{}", tr.noise_frames);
    let samples = n * tr.noise_frames as f64;
    // 1.4826·MAD of a normal sample: standard error ≈ 1.166 σ / √N.
    let se_sigma = 1.166 * sigma / samples.sqrt();
    for s in [
        tr.noise_sigma_vx_mps.unwrap(),
        tr.noise_sigma_vy_mps.unwrap(),
    ] {
        assert!((s - sigma).abs() < SIGMAS * se_sigma, "{s}");
    }
    let floor = sigma * (std::f64::consts::PI / 2.0).sqrt();
    let got = tr.noise_floor_mps.unwrap();
    assert!(
        (got - floor).abs() < SIGMAS * se_sigma * 1.26,
        "{got} vs {floor}"
    );
    // Before arrival mean-T is the Rayleigh mean (sd of T: σ √(2 − π/2)).
    let se_t = sigma * (2.0 - std::f64::consts::PI / 2.0).sqrt() / n.sqrt();
    assert!((tr.mean_t_mps[10] - floor).abs() < SIGMAS * se_t);
    // The raw peak is biased up (Rice: ≈ μ + σ²/2μ); the corrected one is μ. Its error:
    // ⟨T²⟩ has sd √(4μ²σ² + 4σ⁴)/√n, halved by μ through the square root; taking the largest
    // of ~60 equal frames adds < 3 standard errors of mean-T.
    let se_corr =
        (4.0 * mu * mu * sigma * sigma + 4.0 * sigma.powi(4)).sqrt() / n.sqrt() / (2.0 * mu);
    let pick = 3.0 * sigma / n.sqrt();
    let c = tr.peak_corrected_mps.unwrap();
    assert!((c - mu).abs() < SIGMAS * se_corr + pick, "{c}");
    assert!(tr.peak_mps - mu > 0.3, "{}", tr.peak_mps);
}

#[test]
fn transverse_on_a_line_has_one_component() {
    // A 2-D free surface: |Vx| alone; noise σ = 2 m/s, no true motion.
    let fields = transverse_fields(20_000, 1, |_| 0.0, |_| 1.0, 2.0, 5);
    let tr = transverse(&fields, &[4.0e-6], (3.0e-6, 6.0e-6), 500.0, 2e-3)
        .unwrap()
        .unwrap();
    assert_eq!(tr.components, 1);
    assert_eq!(tr.noise_sigma_vy_mps, None);
    let samples = 20_000.0 * tr.noise_frames as f64;
    let se_sigma = 1.166 * 2.0 / samples.sqrt();
    let floor = 2.0 * (2.0 / std::f64::consts::PI).sqrt();
    assert!((tr.noise_floor_mps.unwrap() - floor).abs() < SIGMAS * se_sigma);
    // Half-normal mean of the noise, everywhere (sd of |Vx|: σ √(1 − 2/π)).
    let se_t = 2.0 * (1.0 - 2.0 / std::f64::consts::PI).sqrt() / 20_000f64.sqrt();
    assert!((tr.mean_t_mps[100] - floor).abs() < SIGMAS * se_t);
    assert_eq!(tr.line_row, 0);
    assert_eq!(tr.line_points.len(), 20_000);
    // Without Vx: no transverse statistics.
    let mut none = fields.clone();
    none.vx_mps = None;
    assert!(transverse(&none, &[4.0e-6], (3.0e-6, 6.0e-6), 500.0, 2e-3)
        .unwrap()
        .is_none());
}

/// A study-like field: erf rises with spread arrivals and plateaus, noise, a filtered copy, and
/// in-plane motion after the arrival.
fn study_like(nx: usize, ny: usize, seed: u64) -> Fields {
    let t = times(128, 50e-9);
    let np = nx * ny;
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let arrive = Normal::new(2.5e-6, 60e-9).unwrap();
    let level = Normal::new(450.0, 30.0).unwrap();
    let noise = Normal::new(0.0, 5.0).unwrap();
    let pts: Vec<(f64, f64, f64)> = (0..np)
        .map(|_| {
            (
                arrive.sample(&mut rng),
                level.sample(&mut rng),
                rng.random_range(0.0..std::f64::consts::TAU),
            )
        })
        .collect();
    let (mut vz, mut vzf, mut vx, mut vy) = (vec![], vec![], vec![], vec![]);
    for &x in &t {
        for &(a, h, th) in &pts {
            let clean = erf_at(x, h, a, 500e-9);
            vz.push(clean + noise.sample(&mut rng));
            vzf.push(clean + 0.3 * noise.sample(&mut rng));
            let s = 0.03 * clean;
            vx.push(s * th.cos() + 0.3 * noise.sample(&mut rng));
            vy.push(s * th.sin() + 0.3 * noise.sample(&mut rng));
        }
    }
    let mut f = grid_fields(nx, ny, 68e-6, t, vz);
    f.vz_filtered_mps = Some(vzf);
    f.vx_mps = Some(vx);
    f.vy_mps = Some(vy);
    f
}

#[test]
fn analyze_runs_everything_and_serialises_the_keys() {
    let fields = study_like(40, 30, 8);
    let (profile, m) = macro_metrics(&fields);
    let cfg = MesoConfig {
        threads: 1,
        ..MesoConfig::default()
    };
    let stats = analyze(&fields, &fields.t_s, &profile, &m, &cfg).unwrap();
    assert_eq!(stats.times.len(), 4);
    assert_eq!(stats.histograms.len() + stats.histograms_skipped.len(), 8);
    assert!(
        stats.histograms_skipped.is_empty(),
        "{:?}",
        stats.histograms_skipped
    );
    assert_eq!(stats.traces_field, VelocityField::VzFiltered);
    assert_eq!(stats.points.len(), 100);
    assert_eq!(stats.maps.arrival_time_s.len(), fields.points());
    // The heterogeneity falls from the rise to the plateau (spread arrivals, then 30/450).
    let h = &stats.histograms;
    assert!(h[0].std_normalized > h[6].std_normalized);
    assert!((h[7].std_normalized - 30.0 / 450.0).abs() < 0.01);
    // Parallel equals serial.
    let par = analyze(
        &fields,
        &fields.t_s,
        &profile,
        &m,
        &MesoConfig {
            threads: 2,
            ..MesoConfig::default()
        },
    )
    .unwrap();
    assert_eq!(format!("{stats:?}"), format!("{par:?}"));

    let json = serde_json::to_value(&stats).unwrap();
    for key in [
        "times_s",
        "histograms",
        "heterogeneity",
        "arrival",
        "multi_front_fraction",
        "overshoot",
        "points",
        "transverse",
    ] {
        assert!(json.get(key).is_some(), "missing key {key}");
    }
    assert!(json.get("maps").is_none());
    let hist = &json["histograms"][1];
    for key in [
        "time_s",
        "field",
        "mean_mps",
        "std_normalized",
        "skewness",
        "kurtosis_excess",
        "p01",
        "p05",
        "p50",
        "p95",
        "p99",
        "min_normalized",
        "max_normalized",
        "counts",
        "bin_edges",
    ] {
        assert!(hist.get(key).is_some(), "missing histogram key {key}");
    }
    assert_eq!(hist["field"], "Vz_filtered");
    for key in ["t_s", "std_normalized", "std_normalized_filtered"] {
        assert!(json["heterogeneity"].get(key).is_some(), "{key}");
    }
    for key in ["p05_p95_s", "p10_p90_s", "min_max_s", "median_s", "points"] {
        assert!(json["arrival"].get(key).is_some(), "{key}");
    }
    for key in ["fraction", "threshold", "median_time_s"] {
        assert!(json["overshoot"].get(key).is_some(), "{key}");
    }
    let p = &json["points"][0];
    for key in [
        "index",
        "x_m",
        "y_m",
        "arrival_time_s",
        "arrival_time_se_s",
        "rise_time_s",
        "rise_time_se_s",
        "plateau_mps",
    ] {
        assert!(p.get(key).is_some(), "{key}");
    }
    assert!(p.get("vz_mps").is_none());
    for key in [
        "ripple_rms_mps",
        "peak_mps",
        "peak_time_s",
        "relaxed_mps",
        "relaxation_slope_mps2",
        "peak_percent_of_plateau",
        "noise_floor_mps",
        "peak_corrected_mps",
        "t_s",
        "mean_t_mps",
    ] {
        assert!(json["transverse"].get(key).is_some(), "{key}");
    }
    assert!(json["transverse"].get("maps_mps").is_none());

    // Without Vx: transverse is null.
    let mut plain = fields.clone();
    plain.vx_mps = None;
    let s = analyze(&plain, &fields.t_s, &profile, &m, &cfg).unwrap();
    assert!(serde_json::to_value(&s).unwrap()["transverse"].is_null());
}

#[test]
fn configuration_errors() {
    let fields = study_like(10, 10, 2);
    let (profile, m) = macro_metrics(&fields);
    let zero = MesoConfig {
        points: 0,
        ..MesoConfig::default()
    };
    assert!(zero.validate().is_err());
    assert!(analyze(&fields, &fields.t_s, &profile, &m, &zero).is_err());

    let last = *fields.t_s.last().unwrap();
    let outside = MesoConfig {
        times_s: Some(vec![3e-6, last + 1e-6]),
        ..MesoConfig::default()
    };
    let e = analyze(&fields, &fields.t_s, &profile, &m, &outside)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("outside the record") && e.contains("spans"),
        "{e}"
    );
    assert!(check_times(&fields.t_s, &[-1e-9]).is_err());
    assert!(check_times(&fields.t_s, &[0.0, last]).is_ok());

    // User times inside the record are used as given, snapped to frames.
    let user = MesoConfig {
        times_s: Some(vec![3.01e-6]),
        ..MesoConfig::default()
    };
    let s = analyze(&fields, &fields.t_s, &profile, &m, &user).unwrap();
    assert_eq!(s.times[0].label, "user");
    assert!((s.times_s[0] - 3.0e-6).abs() < 1e-15);
}

#[test]
fn gaps_and_short_records_are_counted_not_fatal() {
    // A 2-D free surface of 1000 points: 10 miss a frame inside their rise, 10 one on their
    // plateau, 10 a fifth of the record; one has no rise at all.
    let n = 1000;
    let t = times(128, 50e-9);
    let (h, t10, rise) = (400.0, 2.5e-6, 500e-9);
    let mut records: Vec<Vec<f64>> = (0..n)
        .map(|_| t.iter().map(|&x| erf_at(x, h, t10, rise)).collect())
        .collect();
    records[999] = vec![0.0; t.len()];
    let mut fields = Fields {
        grid: [1, n],
        y_m: vec![0.0; n],
        ..grid_fields(n, 1, 20e-6, t.clone(), frames_from_points(&records))
    };
    let rise_frame = nearest_frame(&t, t10 + 0.5 * rise);
    let plateau_frame = 100;
    let mut drop = |p: usize, f: usize| {
        fields.valid[f * n + p] = false;
        fields.vz_mps[f * n + p] = f64::NAN;
    };
    for p in 0..10 {
        drop(p, rise_frame);
    }
    for p in 10..20 {
        drop(p, plateau_frame);
    }
    for p in 20..30 {
        for f in (0..128).step_by(5) {
            drop(p, f);
        }
    }
    let tr = point_traces(&fields, VelocityField::Vz, h, &MesoConfig::default()).unwrap();
    let c = &tr.counts;
    assert_eq!(c.total, n);
    assert_eq!(c.gap_in_rise, 10, "{c:?}");
    assert_eq!(c.too_few_valid_frames, 10, "{c:?}");
    assert_eq!(c.no_plateau + c.no_rise, 1, "{c:?}");
    assert_eq!(c.estimated, n - 21, "{c:?}");
    assert_eq!(c.usable, n - 10);
    assert_eq!(tr.maps.status[3], PointStatus::GapInRise);
    assert!(tr.maps.arrival_time_s[3].is_nan());
    assert_eq!(tr.maps.status[15], PointStatus::Estimated);
    assert_eq!(tr.maps.status[25], PointStatus::TooFewValidFrames);
    // The sample spreads along the line and never holds an unusable point.
    assert_eq!(tr.points.len(), 100);
    assert!(tr.points.iter().all(|p| !(20..30).contains(&p.index)));
    let (lo, hi) = (tr.points[0].index, tr.points[99].index);
    assert!(lo < 30 && hi > 970, "{lo} … {hi}");
}
